"""Typed scenarios: the frozen description of one simulation, loaded from YAML.

Loaded with ``pydrake.common.yaml.yaml_load_typed`` so that an unknown or misspelt key
is an error. Committed scenarios live in ``models/scenarios/NAME.yaml``; they freeze the
plant, gains, input scaling, projection bounds and integrator settings before any
comparison is made (changes are logged in CHANGELOG.md).
"""


import copy
import dataclasses as dc
import functools
from importlib import resources
from pathlib import Path
from typing import List

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.systems.analysis import SimulatorConfig

from safl.models import validation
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
    if not isinstance(name, str) or not name or "/" in name or "\\" in name:
        raise ValueError(f"scenario: expected the name of a committed scenario ({', '.join(available_scenarios())}), "
                         f"got {name!r}")
    path = Path(str(resources.files("safl.models").joinpath("scenarios", f"{name}.yaml")))
    if not path.exists():
        raise ValueError(f"scenario: unknown name {name!r}; available: {available_scenarios()}")
    return path


def available_scenarios() -> list[str]:
    folder = Path(str(resources.files("safl.models").joinpath("scenarios")))
    return sorted(p.stem for p in folder.glob("*.yaml"))


def describe_scenario(name: str) -> str:
    """The first sentence of the committed scenario's header comment (its summary)."""
    words = []
    for line in scenario_path(name).read_text(encoding="utf-8").splitlines():
        if not line.startswith("#"):
            break
        words += line.lstrip("#").split()
    text = " ".join(words)
    return text.split(": ", 1)[0] if ": " in text[:80] else text[:80]


def load_scenario(name: str | None = None, *, filename: str | Path | None = None,
                  overrides: str | Path | None = None) -> Scenario:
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
    :func:`safl.models.validation.validate_scenario`), then the subsystems' own checks.

    Raises:
        ValueError: one line naming the first bad field and its valid range.
    """
    validation.validate_scenario(s)
    validate_sim_to_real(s.sim_to_real)
    validate_faults(s.faults)
    validate_subtask_config(s.subtask)
