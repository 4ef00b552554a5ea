"""Typed scenarios: the frozen description of one simulation, loaded from YAML.

Loaded with ``pydrake.common.yaml.yaml_load_typed`` so that an unknown or misspelt key
is an error. Committed scenarios live in ``models/scenarios/NAME.yaml``; they freeze the
plant, gains, input scaling, projection bounds and integrator settings before any
comparison is made (changes are logged in CHANGELOG.md).

The law is a tagged union (``systems/control/config.py:LawConfig``): the file holds only the chosen
law's options, ``law: !Known {}``, ``law: !Redundant {subtask: {...}}`` or
``law: !Uncertain {kinematic_adaptation: {...}}``. Files in the old form (``law: redundant``
with top-level ``subtask:`` / ``kinematic_adaptation:`` blocks) load converted
(:func:`convert_old_law_format`). The one scenario-level check is
:func:`safl.models.scenarios.validation.validate_scenario` (re-exported here).
"""

import copy
import functools
import re
import typing
import warnings
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from safl.models.scenarios import own_arm, validation
from safl.models.scenarios.catalog import (  # noqa: F401 (the catalog's names, also importable from here)
    available_scenarios,
    config_path,
    describe_scenario,
    own_arm_example_path,
    own_arm_examples,
    scenario_path,
)
from safl.models.scenarios.schema import Scenario
from safl.models.scenarios.validation import validate_scenario
from safl.systems.control.config import LAW_CONFIGS, LawConfig

__all__ = [
    "apply_sim_to_real",
    "available_scenarios",
    "convert_old_law_format",
    "describe_scenario",
    "dump_scenario",
    "load_scenario",
    "scenario_path",
    "validate_scenario",
]


def load_scenario(
    name: str | None = None,
    *,
    filename: str | Path | None = None,
    overrides: str | Path | None = None,
    validate: bool = True,
) -> Scenario:
    """Loads a committed scenario by ``name`` or a YAML ``filename``; ``overrides`` (a YAML
    file, or ``own-arm:NAME`` for a packaged own-arm example) is applied on top; the result is
    validated (:func:`validate_scenario`) unless ``validate`` is False (a caller that changes
    fields first and validates once after).

    Raises:
        ValueError: (:class:`~safl.models.scenarios.validation.ConfigError`) one line naming the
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
        scenario = _load(config_path(overrides), scenario, label="--config", override=True)
    own_arm.resolve_robot(scenario)  # a URDF robot: registered, its q0 and gains derived
    if validate:
        validate_scenario(scenario)
    return scenario


@functools.lru_cache(maxsize=16)
def _committed(name: str, mtime_ns: int) -> Scenario:
    """The committed scenario ``name`` as loaded from its file (cached per file version;
    callers get a deep copy)."""
    return _load(scenario_path(name), Scenario(), label="scenario")


def _load(path: Path, defaults: Scenario, label: str = "scenario file", override: bool = False) -> Scenario:
    """``defaults`` updated by the YAML file ``path``, after the file checks of
    :func:`~safl.models.scenarios.validation.read_yaml_mapping`, the conversion of the old law format
    (:func:`convert_old_law_format`) and the type checks of
    :func:`~safl.models.scenarios.validation.check_yaml_types` (Drake's loader reports neither the
    field nor the line of a wrong type, and keeps the last of duplicated keys). An
    ``override`` file (``--config``) may write the law's block without its tag
    (``law: {subtask: {k_s: 3.0}}``): it then updates the scenario's law."""
    data = validation.read_yaml_mapping(path, label=label)
    text = None
    prepared = own_arm.prepare_raw_robot_block(data, label=f"{label} {str(path)!r}")
    if prepared is not data:  # a URDF robot: the fields this file leaves out are derived (models/scenarios/own_arm.py)
        data, text = prepared, _yaml_text(prepared)
    converted = convert_old_law_format(data, defaults, label=f"{label} {str(path)!r}", override=override)
    if converted is not data:
        data, text = converted, _yaml_text(converted)
    law = data.get("law")
    if override and isinstance(law, dict) and "_tag" not in law:
        data = {**data, "law": {"_tag": _tag(type(defaults.law)), **law}}  # the scenario's law, updated
        text = _yaml_text(data)
    validation.check_yaml_types(data, Scenario)
    try:
        text = path.read_text(encoding="utf-8") if text is None else text
        return yaml_load_typed(schema=Scenario, data=text, defaults=defaults)
    except (RuntimeError, ValueError, TypeError, AssertionError) as err:  # not expected after the checks above
        raise validation.ConfigError(f"{label} {str(path)!r}: {' '.join(str(err).split())}") from None


# ----------------------------------------------------------------------------- the old law format
#: top-level blocks of the old format -> the law that reads each (now inside that law's block)
OLD_LAW_BLOCKS = {"subtask": "redundant", "kinematic_adaptation": "uncertain"}


def _tag(cls) -> str:
    return "!" + cls.__name__


def _new_form(cls) -> str:
    """How the law ``cls`` is written, for messages: ``law: !Redundant {subtask: {...}}``."""
    blocks = [k for k, law in OLD_LAW_BLOCKS.items() if LAW_CONFIGS[law] is cls]
    return f"law: {_tag(cls)} {{{', '.join(f'{k}: {{...}}' for k in blocks)}}}"


def convert_old_law_format(
    data: dict, defaults: Scenario, label: str = "scenario file", override: bool = False
) -> dict:
    """The raw YAML mapping ``data`` in the current law format: the old form (``law:`` a
    name, ``known``/``redundant``/``uncertain``, with the laws' options in the top-level
    blocks ``subtask:`` and ``kinematic_adaptation:``) becomes ``law: !Redundant {subtask:
    ...}`` etc.; the result loads to the same scenario as before (a block the chosen law does
    not read is dropped: the old format ignored it). In an ``override`` file without ``law:``
    a top-level block updates the scenario's own law (``defaults.law``) if that law reads it.
    Returns ``data`` itself when it is already in the current format; warns
    (``FutureWarning``, one line saying how to write the file) when it converts.

    Raises:
        ConfigError: one line: an unknown law name; an old top-level block beside a tagged
            ``law:``; in an override, a block the scenario's law does not read.
    """
    law = data.get("law")
    blocks = [k for k in OLD_LAW_BLOCKS if k in data]
    if not isinstance(law, str) and not blocks:
        return data
    forms = ", ".join(_new_form(c) for c in LAW_CONFIGS.values())
    if isinstance(law, str):
        if law not in LAW_CONFIGS:
            raise validation.ConfigError(f"law: expected one of {forms}, got {law!r}")
        cls = LAW_CONFIGS[law]
    elif law is None and override:
        cls = type(defaults.law)
        for k in blocks:
            if LAW_CONFIGS[OLD_LAW_BLOCKS[k]] is not cls:
                raise validation.ConfigError(
                    f"{k}: the scenario's law is {_tag(cls)}, which has no {k}; choose the law that reads it "
                    f"({_new_form(LAW_CONFIGS[OLD_LAW_BLOCKS[k]])})"
                )
    else:
        k = blocks[0]
        raise validation.ConfigError(
            f"{k}: a top-level {k} block is the old format; write it inside the law's block "
            f"({_new_form(LAW_CONFIGS[OLD_LAW_BLOCKS[k]])})"
        )
    new_law = {"_tag": _tag(cls)}
    for k in blocks:
        if LAW_CONFIGS[OLD_LAW_BLOCKS[k]] is cls:
            new_law[k] = data[k]
    out = {k: v for k, v in data.items() if k not in OLD_LAW_BLOCKS and k != "law"}
    out["law"] = new_law
    if isinstance(law, str):
        blocks_text = f" with a top-level {' and '.join(blocks)} block" if blocks else ", a name"
        message = f"the old law format (law: {law}{blocks_text}) was converted; write {_new_form(cls)}"
    else:
        inner = ", ".join(f"{k}: {{...}}" for k in blocks)
        message = (
            f"a top-level {' and '.join(blocks)} block is the old law format (applied to the scenario's law "
            f"{_tag(cls)}); write law: {{{inner}}}"
        )
    warnings.warn(
        f"{label}: {message}",
        FutureWarning,
        stacklevel=3,
    )
    return out


class _TaggedDumper(yaml.SafeDumper):
    """Writes a mapping with a ``"_tag"`` entry as a tagged YAML mapping (``!Redundant {...}``)."""


def _represent_mapping(dumper, data):
    plain = {str(k): v for k, v in data.items() if k != "_tag"}
    if "_tag" in data:
        return dumper.represent_mapping(data["_tag"], plain)
    return dumper.represent_dict(plain)


_TaggedDumper.add_representer(dict, _represent_mapping)


def _plain(value):
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return value


def _yaml_text(data: dict) -> str:
    """YAML text of the raw mapping ``data`` (tags kept; floats written exactly)."""
    return yaml.dump(_plain(data), Dumper=_TaggedDumper, sort_keys=False)


def dump_scenario(scenario: Scenario) -> str:
    """The full scenario as YAML (every field, defaults included; the law with its tag),
    loadable by :func:`load_scenario` and ``yaml_load_typed``."""
    text = yaml_dump_typed(scenario)
    first = typing.get_args(LawConfig)[0]
    if type(scenario.law) is first:  # Drake writes the first alternative of a union untagged
        text = re.sub(r"^law:( |$)", lambda m: f"law: {_tag(first)}{m.group(1)}", text, count=1, flags=re.M)
    return text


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
