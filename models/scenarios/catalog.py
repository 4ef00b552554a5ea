"""The committed scenario files and the packaged own-arm examples: names, paths, one-line
summaries. Light on purpose (no pydrake, no YAML parser): the command line's help and its
argument choices read this before anything heavy is imported."""

from __future__ import annotations

import re
from importlib import resources
from pathlib import Path

#: longest summary :func:`describe_scenario` returns [characters]
SUMMARY_MAX_CHARS = 80
#: how :func:`describe_scenario` names a law the summary does not mention
_LAW_NAMES = {"known": "known-Jacobian law", "uncertain": "uncertain-Jacobian law", "redundant": "redundant law"}
#: a scenario file's law line: the tagged form (``law: !Redundant``) or the old one (``law: redundant``)
_LAW_LINE = re.compile(r"^law:\s*(?:!(?P<tag>\w+)|(?P<old>[a-z]+)\b)", re.M)


def _folder() -> Path:
    return Path(str(resources.files("safl.models.scenarios")))


def available_scenarios() -> list[str]:
    """Names of the committed scenarios (``models/scenarios/*.yaml``), sorted."""
    return sorted(p.stem for p in _folder().glob("*.yaml"))


def scenario_path(name: str) -> Path:
    """Path of a committed scenario file.

    Raises:
        ValueError: not the name of a committed scenario (the message lists them).
    """
    if not isinstance(name, str) or not name or "/" in name or "\\" in name:
        raise ValueError(
            f"scenario: expected the name of a committed scenario ({', '.join(available_scenarios())}), got {name!r}"
        )
    path = _folder() / f"{name}.yaml"
    if not path.exists():
        raise ValueError(f"scenario: unknown name {name!r}; available: {available_scenarios()}")
    return path


def own_arm_examples() -> list[str]:
    """Names of the packaged own-arm example files (``models/scenarios/own-arm/*.yaml``), sorted."""
    return sorted(p.stem for p in (_folder() / "own-arm").glob("*.yaml"))


def own_arm_example_path(name: str) -> Path:
    """Path of the packaged own-arm example ``name`` (a ``--config`` file: the robot block, the
    law and the circle), installed with safl (``examples/own_arm/`` in a checkout links here).

    Raises:
        ValueError: an unknown name (the message lists the examples).
    """
    path = _folder() / "own-arm" / f"{name}.yaml"
    if not isinstance(name, str) or "/" in name or not path.is_file():
        raise ValueError(f"own-arm example: unknown name {name!r}; available: {', '.join(own_arm_examples())}")
    return path


def scenario_law_name(text: str) -> str | None:
    """The law a scenario file's text names (``known``, ``redundant``, ``uncertain``), read from
    its ``law:`` line without parsing the YAML; ``None`` without one (the default law)."""
    m = _LAW_LINE.search(text)
    if m is None:
        return None
    return (m.group("tag") or m.group("old")).lower()


def describe_scenario(name: str) -> str:
    """One complete short summary of a committed scenario, from its header comment: the
    first paragraph without its parenthetical remarks, up to the first ``": "`` or ``". "``
    (at most :data:`SUMMARY_MAX_CHARS` characters, cut after a whole clause), followed by
    ``"; <law> law"`` when it does not name the scenario's law (two UR5 headers begin alike)."""
    text_all = scenario_path(name).read_text(encoding="utf-8")
    words = []
    for line in text_all.splitlines():
        if not line.startswith("#") or not line.lstrip("#").strip():
            break  # the first paragraph of the header
        words += line.lstrip("#").split()
    text, depth = "", 0
    for ch in " ".join(words):  # drop (possibly nested) parentheses with their content
        depth += ch == "("
        if depth == 0:
            text += ch
        depth -= ch == ")" and depth > 0
    text = " ".join(text.split())
    for mark in ",:.;":
        text = text.replace(f" {mark}", mark)
    ends = [i for i in (text.find(": "), text.find(". ")) if i >= 0]
    summary = text[: min(ends)] if ends else text.rstrip(".")
    while len(summary) > SUMMARY_MAX_CHARS and ", " in summary:
        summary = summary.rsplit(", ", 1)[0]
    law = scenario_law_name(text_all) or "known"
    if law in _LAW_NAMES and law not in summary.lower():
        summary += f"; {_LAW_NAMES[law]}"
    return summary


#: the prefix that names a packaged own-arm example where a ``--config`` file is expected
OWN_ARM_PREFIX = "own-arm:"


def config_path(config: str | Path) -> Path:
    """The file of a ``--config`` argument: a path, or ``own-arm:NAME`` for a packaged own-arm
    example (:func:`own_arm_example_path`; works from a wheel as from a checkout)."""
    text = str(config)
    if text.startswith(OWN_ARM_PREFIX):
        return own_arm_example_path(text[len(OWN_ARM_PREFIX) :])
    return Path(config)
