"""Typed scenarios: the frozen description of one simulation, loaded from YAML.

Loaded with ``pydrake.common.yaml.yaml_load_typed`` so that an unknown or misspelt key
is an error. Committed scenarios live in ``models/scenarios/NAME.yaml``; they freeze the
plant, gains, input scaling, projection bounds and integrator settings before any
comparison is made (changes are logged in CHANGELOG.md).
"""

import copy
import functools
from importlib import resources
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from safl.models import validation
from safl.models.robot import robot_sizes
from safl.systems.config import Scenario


def scenario_path(name: str) -> Path:
    """Path of a committed scenario file."""
    if not isinstance(name, str) or not name or "/" in name or "\\" in name:
        raise ValueError(
            f"scenario: expected the name of a committed scenario ({', '.join(available_scenarios())}), got {name!r}"
        )
    path = Path(str(resources.files("safl.models").joinpath("scenarios", f"{name}.yaml")))
    if not path.exists():
        raise ValueError(f"scenario: unknown name {name!r}; available: {available_scenarios()}")
    return path


def available_scenarios() -> list[str]:
    """Names of the committed scenarios (``models/scenarios/*.yaml``), sorted."""
    folder = Path(str(resources.files("safl.models").joinpath("scenarios")))
    return sorted(p.stem for p in folder.glob("*.yaml"))


#: longest summary :func:`describe_scenario` returns [characters]
SUMMARY_MAX_CHARS = 80
#: how :func:`describe_scenario` names a law the summary does not mention
_LAW_NAMES = {"known": "known-Jacobian law", "uncertain": "uncertain-Jacobian law", "redundant": "redundant law"}


def describe_scenario(name: str) -> str:
    """One complete short summary of a committed scenario, from its header comment: the
    first paragraph without its parenthetical remarks, up to the first ``": "`` or ``". "``
    (at most :data:`SUMMARY_MAX_CHARS` characters, cut after a whole clause), followed by
    ``"; <law> law"`` when it does not name the scenario's law (two UR5 headers begin alike)."""
    words = []
    for line in scenario_path(name).read_text(encoding="utf-8").splitlines():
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
    law = _committed(name, scenario_path(name).stat().st_mtime_ns).law
    if law in _LAW_NAMES and law not in summary.lower():
        summary += f"; {_LAW_NAMES[law]}"
    return summary


def load_scenario(
    name: str | None = None, *, filename: str | Path | None = None, overrides: str | Path | None = None
) -> Scenario:
    """Loads a committed scenario by ``name`` or a YAML ``filename``; ``overrides`` (a YAML
    file) is applied on top; the result is validated (:func:`validate_scenario`).

    Raises:
        ValueError: (:class:`~safl.models.validation.ConfigError`) one line naming the
            field: an unknown or misspelt key, a duplicated key, a value of the wrong type,
            a YAML syntax error (with line and column), a missing, binary or unreadable
            file, a directory, or a value out of its range.
    """
    if (name is None) == (filename is None):
        raise ValueError("load_scenario: give exactly one of name or filename")
    if name is not None:
        path = scenario_path(name)
        scenario = copy.deepcopy(_committed(name, path.stat().st_mtime_ns))
    else:
        scenario = _load(Path(filename), Scenario(), label="scenario file")
    if overrides is not None:
        scenario = _load(Path(overrides), scenario, label="--config")
    validate_scenario(scenario)
    return scenario


@functools.lru_cache(maxsize=16)
def _committed(name: str, mtime_ns: int) -> Scenario:
    """The committed scenario ``name`` as loaded from its file (cached per file version;
    callers get a deep copy)."""
    return _load(scenario_path(name), Scenario(), label="scenario")


def _load(path: Path, defaults: Scenario, label: str = "scenario file") -> Scenario:
    """``defaults`` updated by the YAML file ``path``, after the file checks of
    :func:`~safl.models.validation.read_yaml_mapping` and the type checks of
    :func:`~safl.models.validation.check_yaml_types` (Drake's loader reports neither the
    field nor the line of a wrong type, and keeps the last of duplicated keys)."""
    data = validation.read_yaml_mapping(path, label=label)
    validation.check_yaml_types(data, Scenario)
    try:
        return yaml_load_typed(schema=Scenario, data=path.read_text(encoding="utf-8"), defaults=defaults)
    except (RuntimeError, ValueError, TypeError, AssertionError) as err:  # not expected after the checks above
        raise validation.ConfigError(f"{label} {str(path)!r}: {' '.join(str(err).split())}") from None


def dump_scenario(scenario: Scenario) -> str:
    """The full scenario as YAML (every field, defaults included)."""
    return yaml_dump_typed(scenario)


def validate_scenario(s: Scenario) -> None:
    """Every field of ``s`` (type, finiteness, range, length, cross-field checks; see
    :func:`safl.models.validation.validate_scenario`), the trajectory fields that depend on
    the robot's size.

    Raises:
        ValueError: one line naming the first bad field and its valid range.
    """
    validation.validate_scenario(s)  # every field, once (the rules live in systems/config.py)
    _check_sizes(s, *robot_sizes(s.robot.variant))


def _size(field: str, value, size: int, what: str, allow_empty: str = "") -> None:
    """One-line size check: ``field`` must have ``size`` entries (or none, if ``allow_empty``
    says what empty means)."""
    k = len(value)
    if k == size or (allow_empty and k == 0):
        return
    empty = f" or none ({allow_empty})" if allow_empty else ""
    raise ValueError(f"{field}: expected {size} entries ({what}){empty}, got {k}: {list(value)}")


def _check_sizes(s: Scenario, n: int, m: int) -> None:
    """The trajectory fields against the robot's ``m`` task coordinates (before any model is
    loaded); the gains, ``q0``, ``v0``, ``center`` and the kinematic adaptation are checked
    against ``n`` and ``m`` by :func:`safl.models.validation.validate_scenario`."""
    arm = f"robot.variant {s.robot.variant!r}"
    task = f"one per task coordinate of {arm}"
    tr = s.trajectory
    if tr.kind == "paper" and m != 2:
        raise ValueError(f"trajectory.kind: 'paper' (eq. (50)) is 2-D, {arm} has m = {m} task coordinates")
    if tr.kind == "figure_eight" or (tr.kind == "circle" and (tr.axis_u or tr.axis_v or m != 2)):
        _size("trajectory.axis_u", tr.axis_u, m, task)
        _size("trajectory.axis_v", tr.axis_v, m, task)
    if tr.kind == "lissajous":
        _size("trajectory.amplitude", tr.amplitude, m, task)
        _size("trajectory.frequency", tr.frequency, m, task)
        _size("trajectory.phases", tr.phases, m, task, "all 0")
    if not (np.isfinite(tr.smooth_start_s) and tr.smooth_start_s >= 0):
        raise ValueError(f"trajectory.smooth_start_s: must be a finite time >= 0 s (0 = off), got {tr.smooth_start_s}")


#: the committed scenario whose ``sim_to_real`` and ``simulator`` blocks define sim-to-real mode
SIM_TO_REAL_TEMPLATE = "known-jacobian-sim-to-real"


def apply_sim_to_real(scenario, template: str = SIM_TO_REAL_TEMPLATE):
    """Puts ``scenario`` in sim-to-real mode in place (and returns it): its ``sim_to_real``
    and ``simulator`` blocks are replaced by those of the committed ``template`` scenario
    (1 kHz, 12-bit encoders, estimated velocity, torque limit; RK3 between samples).
    Everything else (plant, law, gains, seed, duration) is kept."""
    t = load_scenario(template)
    scenario.sim_to_real = copy.deepcopy(t.sim_to_real)
    scenario.simulator = copy.deepcopy(t.simulator)
    return scenario
