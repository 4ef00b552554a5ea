"""Typed scenarios: the frozen description of one simulation, loaded from YAML.

Loaded with ``pydrake.common.yaml.yaml_load_typed`` so that an unknown or misspelt key
is an error. Committed scenarios live in ``models/scenarios/NAME.yaml``; they freeze the
plant, gains, input scaling, projection bounds and integrator settings before any
comparison is made (changes are logged in CHANGELOG.md).
"""


import dataclasses as dc
from importlib import resources
from pathlib import Path
from typing import List

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.systems.analysis import SimulatorConfig

from safl.systems.config import AflConfig
from safl.systems.faults import FaultConfig, validate_faults
from safl.systems.sensors import SimToRealConfig, validate_sim_to_real
from safl.systems.subtasks import SubtaskConfig, validate_subtask_config
from safl.systems.uncertain import KinematicAdaptationConfig

LAWS = ("known", "uncertain", "redundant")
TRAJECTORIES = ("paper", "circle")


@dc.dataclass
class RobotScenario:
    """The plant: model variant, initial state, plant time step (0 = continuous)."""

    variant: str = "2dof"
    q0: List[float] = dc.field(default_factory=lambda: [0.0, float(np.pi / 2)])
    v0: List[float] = dc.field(default_factory=lambda: [0.0, 0.0])
    time_step: float = 0.0


@dc.dataclass
class TrajectoryScenario:
    """``kind: paper`` is eq. (50) from ``x0``; ``kind: circle`` uses center/radius/rate/phase."""

    kind: str = "paper"
    x0: List[float] = dc.field(default_factory=lambda: [0.65, 0.25])
    center: List[float] = dc.field(default_factory=lambda: [0.6, 0.25])
    radius: float = 0.05
    rate: float = 0.2
    phase: float = 0.0


def default_simulator_config() -> SimulatorConfig:
    return SimulatorConfig(integration_scheme="radau3", accuracy=1e-3, max_step_size=0.5,
                           use_error_control=True)


@dc.dataclass
class Scenario:
    """One closed-loop simulation.

    Attributes:
        name: scenario name (informational).
        law: ``known`` (Sections III-IV), ``uncertain`` (Section V), ``redundant`` (App. A).
        controller: compensator choice (see :data:`safl.systems.factory.CONTROLLERS`).
        duration_s: simulated time [s].
        seed: seed of the initial estimates.
        robot, trajectory: plant and desired trajectory.
        gains: controller gains, rules, projection, initial-estimate ranges.
        simulator: Drake ``SimulatorConfig`` (integration scheme, accuracy, max step).
        max_task_error_m: divergence guard: the run stops with an error when ``|e|``
            exceeds it or any signal becomes non-finite.
        subtask: ``k_s``, ``c_s``, objective of the redundant law's subtask (60)-(61).
        sim_to_real: controller sampling/delay, encoder, velocity estimator, torque limit
            (:mod:`safl.systems.sensors`); all off by default (the ideal simulation).
        faults: plant-only model mismatch (:mod:`safl.systems.faults`); off by default.
        kinematic_adaptation: ``Gamma_J``, ``l_hat(0)``, box and ``sigma_min(J_hat)`` margin of
            the uncertain-Jacobian law (43) (see :mod:`safl.systems.uncertain`).
    """

    name: str = "known-jacobian"
    law: str = "known"
    controller: str = "afl"
    duration_s: float = 60.0
    seed: int = 0
    robot: RobotScenario = dc.field(default_factory=RobotScenario)
    trajectory: TrajectoryScenario = dc.field(default_factory=TrajectoryScenario)
    gains: AflConfig = dc.field(default_factory=AflConfig)
    simulator: SimulatorConfig = dc.field(default_factory=default_simulator_config)
    max_task_error_m: float = 0.5
    subtask: SubtaskConfig = dc.field(default_factory=SubtaskConfig)  # App. A (60)-(61); law redundant
    sim_to_real: SimToRealConfig = dc.field(default_factory=SimToRealConfig)  # Sec. VI hardware
    faults: FaultConfig = dc.field(default_factory=FaultConfig)  # plant-only mismatch
    kinematic_adaptation: KinematicAdaptationConfig = dc.field(  # Sec. V (43); law uncertain
        default_factory=KinematicAdaptationConfig)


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
    if not (np.isfinite(s.duration_s) and s.duration_s > 0):
        raise ValueError(f"duration_s: must be > 0, got {s.duration_s}")
    if s.robot.variant not in ("2dof", "3dof"):
        raise ValueError(f"robot.variant: expected '2dof' or '3dof', got {s.robot.variant!r}")
    n = 2 if s.robot.variant == "2dof" else 3
    if len(s.robot.q0) != n or len(s.robot.v0) != n:
        raise ValueError(f"robot.q0 / robot.v0: need {n} entries for variant {s.robot.variant}, "
                         f"got {s.robot.q0} / {s.robot.v0}")
    if s.robot.time_step < 0:
        raise ValueError(f"robot.time_step: must be >= 0 (0 = continuous plant), got {s.robot.time_step}")
    if s.trajectory.kind not in TRAJECTORIES:
        raise ValueError(f"trajectory.kind: expected one of {list(TRAJECTORIES)}, got {s.trajectory.kind!r}")
    if not s.max_task_error_m > 0:
        raise ValueError(f"max_task_error_m: must be > 0, got {s.max_task_error_m}")
    validate_sim_to_real(s.sim_to_real)
    validate_faults(s.faults)
    validate_subtask_config(s.subtask)
    if not s.simulator.accuracy > 0 and s.simulator.use_error_control:
        raise ValueError(f"simulator.accuracy: must be > 0 with error control, got {s.simulator.accuracy}")
