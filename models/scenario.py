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

from safl.models.robot import robot_sizes, robot_variants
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
    variants = robot_variants()
    if s.robot.variant not in variants:
        raise ValueError(f"robot.variant: expected one of {variants}, got {s.robot.variant!r}")
    n, m = robot_sizes(s.robot.variant)
    _check_sizes(s, n, m)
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


def _size(field: str, value, size: int, what: str, allow_empty: str = "") -> None:
    """One-line size check: ``field`` must have ``size`` entries (or none, if ``allow_empty``
    says what empty means)."""
    k = len(value)
    if k == size or (allow_empty and k == 0):
        return
    empty = f" or none ({allow_empty})" if allow_empty else ""
    raise ValueError(f"{field}: expected {size} entries ({what}){empty}, got {k}: {list(value)}")


def _check_sizes(s: Scenario, n: int, m: int) -> None:
    """Every per-joint and per-task-coordinate field against the robot's ``n`` driven joints
    and ``m`` task coordinates (before any model is loaded)."""
    arm = f"robot.variant {s.robot.variant!r}"
    joints, task = f"one per driven joint of {arm}", f"one per task coordinate of {arm}"
    if s.law == "redundant" and not n > m:
        raise ValueError(f"law: 'redundant' needs more driven joints than task coordinates, {arm} has n = {n}, "
                         f"m = {m} (use law 'known' or 'uncertain')")
    if s.law in ("known", "uncertain") and n != m:
        raise ValueError(f"law: {s.law!r} needs a square Jacobian, {arm} has n = {n} joints and m = {m} task "
                         f"coordinates (use law 'redundant')")
    _size("robot.q0", s.robot.q0, n, joints, "the arm's nominal configuration")
    _size("robot.v0", s.robot.v0, n, joints, "at rest")
    g = s.gains
    _size("gains.K_r", g.K_r, n, joints)
    _size("gains.alpha", g.alpha, m, task)
    _size("gains.rules_per_input", g.rules_per_input, m, task)
    tr = s.trajectory
    if tr.kind == "paper":
        if m != 2:
            raise ValueError(f"trajectory.kind: 'paper' (eq. (50)) is 2-D, {arm} has m = {m} task coordinates")
        _size("trajectory.x0", tr.x0, m, task)
    else:
        _size("trajectory.center", tr.center, m, task)
    if tr.kind in ("figure_eight", "circle") and (tr.kind == "figure_eight" or tr.axis_u or tr.axis_v):
        _size("trajectory.axis_u", tr.axis_u, m, task)
        _size("trajectory.axis_v", tr.axis_v, m, task)
    if tr.kind == "lissajous":
        _size("trajectory.amplitude", tr.amplitude, m, task)
        _size("trajectory.frequency", tr.frequency, m, task)
        _size("trajectory.phases", tr.phases, m, task, "all 0")
    if not (np.isfinite(tr.smooth_start_s) and tr.smooth_start_s >= 0):
        raise ValueError(f"trajectory.smooth_start_s: must be a finite time >= 0 s (0 = off), got {tr.smooth_start_s}")
    if s.law == "uncertain":  # one link length per joint (planar chains, the wrist-locked UR5)
        links = f"one link length per driven joint of {arm}"
        _size("kinematic_adaptation.Gamma_J", s.kinematic_adaptation.Gamma_J, n, links)
        _size("kinematic_adaptation.l_hat0", s.kinematic_adaptation.l_hat0, n, links)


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
