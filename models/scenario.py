"""Typed scenarios: the frozen description of one simulation, loaded from YAML.

Loaded with ``pydrake.common.yaml.yaml_load_typed`` so that an unknown or misspelt key
is an error. Committed scenarios live in ``models/scenarios/NAME.yaml``; they freeze the
plant, gains, input scaling, projection bounds and integrator settings before any
comparison is made (changes are logged in CHANGELOG.md).
"""


import copy
from importlib import resources
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from safl.models.robot import VARIANTS
from safl.systems.config import Scenario, validate_faults, validate_sim_to_real, validate_subtask_config
from safl.systems.factory import CONTROLLERS, LAWS
from safl.systems.trajectories import TRAJECTORY_KINDS

def scenario_path(name: str) -> Path:
    """Path of a committed scenario file."""
    path = Path(str(resources.files("safl.models").joinpath("scenarios", f"{name}.yaml")))
    if not path.exists():
        raise ValueError(f"scenario: unknown name {name!r}; available: {available_scenarios()}")
    return path


def available_scenarios() -> list[str]:
    folder = Path(str(resources.files("safl.models").joinpath("scenarios")))
    return sorted(p.stem for p in folder.glob("*.yaml"))


def load_scenario(name: str | None = None, *, filename: str | Path | None = None,
                  overrides: str | Path | None = None) -> Scenario:
    """Loads a committed scenario by ``name`` or a YAML ``filename``; ``overrides`` (a YAML
    file) is applied on top. Unknown keys raise ``ValueError``."""
    if (name is None) == (filename is None):
        raise ValueError("load_scenario: give exactly one of name or filename")
    path = scenario_path(name) if name is not None else Path(filename)
    scenario = _load(path, Scenario())
    if overrides is not None:
        scenario = _load(Path(overrides), scenario)
    validate_scenario(scenario)
    return scenario


def _load(path: Path, defaults: Scenario) -> Scenario:
    if not path.exists():
        raise ValueError(f"scenario file {str(path)!r} does not exist")
    try:
        return yaml_load_typed(schema=Scenario, filename=str(path), defaults=defaults)
    except RuntimeError as err:
        raise ValueError(f"scenario file {path}: {err}") from None


def dump_scenario(scenario: Scenario) -> str:
    """The full scenario as YAML (every field, defaults included)."""
    return yaml_dump_typed(scenario)


def validate_scenario(s: Scenario) -> None:
    """Scenario-level checks (sizes are checked again when the controller is built)."""
    if s.law not in LAWS:
        raise ValueError(f"law: expected one of {list(LAWS)}, got {s.law!r}")
    if s.controller not in CONTROLLERS:
        raise ValueError(f"controller: expected one of {list(CONTROLLERS)}, got {s.controller!r}")
    if not (np.isfinite(s.duration_s) and s.duration_s > 0):
        raise ValueError(f"duration_s: must be > 0, got {s.duration_s}")
    if s.robot.variant not in VARIANTS:
        raise ValueError(f"robot.variant: expected one of {list(VARIANTS)}, got {s.robot.variant!r}")
    n = 2 if s.robot.variant == "2dof" else 3
    if len(s.robot.q0) != n or len(s.robot.v0) != n:
        raise ValueError(f"robot.q0 / robot.v0: need {n} entries for variant {s.robot.variant}, "
                         f"got {s.robot.q0} / {s.robot.v0}")
    if s.robot.time_step < 0:
        raise ValueError(f"robot.time_step: must be >= 0 (0 = continuous plant), got {s.robot.time_step}")
    if s.trajectory.kind not in TRAJECTORY_KINDS:
        raise ValueError(f"trajectory.kind: expected one of {list(TRAJECTORY_KINDS)}, got {s.trajectory.kind!r}")
    if not s.max_task_error_m > 0:
        raise ValueError(f"max_task_error_m: must be > 0, got {s.max_task_error_m}")
    validate_sim_to_real(s.sim_to_real)
    validate_faults(s.faults)
    validate_subtask_config(s.subtask)
    if not s.simulator.accuracy > 0 and s.simulator.use_error_control:
        raise ValueError(f"simulator.accuracy: must be > 0 with error control, got {s.simulator.accuracy}")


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
