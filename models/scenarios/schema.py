"""The scenario's schema: :class:`Scenario`, the frozen description of one run, and its blocks.

A scenario composes the systems' own configs (``safl.systems.control.config``,
``safl.systems.sim_to_real.config``, ``safl.systems.robot_interface.config``) with the
robot, the trajectory, the integrator and the engine. Read from YAML by
``pydrake.common.yaml.yaml_load_typed`` (``safl.models.scenarios.io``): an unknown or misspelt
key is an error. The engine rule (:func:`apply_engine_rule`) lives here so that the Python
API and the command line behave the same.

NOTE: no ``from __future__ import annotations`` here: ``yaml_load_typed`` reads the field
types of these dataclasses at run time.
"""

import dataclasses as dc
import math
from typing import List

import numpy as np
from pydrake.systems.analysis import SimulatorConfig
from safl.systems.checks import ConfigError
from safl.systems.control.config import AflConfig, Known, LawConfig
from safl.systems.engines import ENGINES  # noqa: F401 (the schema's engines, also importable from here)
from safl.systems.robot_interface.config import RobotInterfaceConfig
from safl.systems.sim_to_real.config import FaultConfig, SimToRealConfig


# ---------------------------------------------------------------- the scenario
@dc.dataclass
class RobotScenario:
    """The plant: model variant, initial state, plant time step (0 = continuous).

    Attributes:
        variant: a name of the robot registry (``safl.models.robots.registry.robot_names()``: the planar
            ``2dof``, ``3dof``, the spatial ``panda``, ``ur5``, ``ur5-wrist-locked``, and any
            registered arm).
        q0, v0: initial joint positions [rad] and rates [rad/s], one entry per driven joint;
            an empty ``q0`` is the arm's nominal configuration, an empty ``v0`` is rest.
        time_step: plant time step [s]; 0 = continuous plant.
        urdf: your arm's URDF (a path or a ``package://`` URL) instead of a registered
            ``variant``; with ``end_effector_frame`` (the link carrying the task point) it
            is all a scenario needs (``safl.models.scenarios.own_arm``: the rest is derived).
        end_effector_frame: the task link of ``urdf``.
        p_EP: the task point in that link [m] (none: its origin); ``urdf`` only.
        reflected_inertia: reflected rotor inertia ``rho G^2`` per driven joint [kg m^2],
            added to ``M``'s diagonal (none: 0, the file as shipped; one value: every
            joint); ``urdf`` only.
        task_axes: the world axes of the task coordinates (none: ``[0, 1, 2]``, the 3-D
            position); ``urdf`` only.
        task: ``position`` (the task point's coordinates ``task_axes``) or ``pose`` (its position
            and the orientation of the end-effector frame: 6 task coordinates,
            ``safl.systems.tasks.pose``; the task point ``p_EP`` is the tool offset).
        characteristic_length_m: ``L`` [m] > 0 of a pose task: the orientation coordinates are
            ``L eps_e`` and the singularity measure is ``sigma_min(diag(I, L I) J)``.
        tool_offset: a tool's centre point in the end-effector frame ``E`` [m], added to the arm's
            task point (3 entries, or none: the arm's own), on any robot and either task.
    """

    variant: str = "2dof"
    q0: List[float] = dc.field(default_factory=lambda: [0.0, float(np.pi / 2)])
    v0: List[float] = dc.field(default_factory=lambda: [0.0, 0.0])
    time_step: float = 0.0
    urdf: str = ""
    end_effector_frame: str = ""
    p_EP: List[float] = dc.field(default_factory=list)
    reflected_inertia: List[float] = dc.field(default_factory=list)
    task_axes: List[int] = dc.field(default_factory=list)
    task: str = "position"
    characteristic_length_m: float = 1.0
    tool_offset: List[float] = dc.field(default_factory=list)


@dc.dataclass
class OrientationScenario:
    """The orientation path of a pose task (``safl.systems.tasks.pose_trajectories``): the hand turns
    from its measured start orientation about one axis.

    Attributes:
        kind: ``none`` (a position task), ``hold`` (the start orientation), ``target`` (slerp to
            ``quaternion_wxyz`` from ``start_s`` over ``duration_s``, quintic in time) or
            ``tool_axis`` (``A sin(rate t + phase)`` about ``axis_E``, an axis of the hand,
            blended in over ``trajectory.smooth_start_s``).
        quaternion_wxyz: the target orientation ``Q_WE`` (unit, ``[w, x, y, z]``).
        start_s, duration_s: the slerp's start [s] (>= 0) and duration [s] (> 0).
        axis_E: unit axis in the hand frame; amplitude_rad [rad]; rate [rad/s]; phase [rad].
    """

    kind: str = "none"
    quaternion_wxyz: List[float] = dc.field(default_factory=list)
    start_s: float = 0.0
    duration_s: float = 0.0
    axis_E: List[float] = dc.field(default_factory=list)
    amplitude_rad: float = 0.0
    rate: float = 0.0
    phase: float = 0.0


@dc.dataclass
class TrajectoryScenario:
    """The desired trajectory (``safl.systems.tasks.trajectories.TRAJECTORY_KINDS``).

    Kinds and the fields they read (every length in world task coordinates [m], rates
    [rad/s], phases [rad]; ``m`` entries where a vector):

    - ``paper``: eq. (50) from ``x0`` (``m = 2``).
    - ``circle``: ``center``, ``radius``, ``rate``, ``phase``; with ``axis_u``/``axis_v``
      empty the circle of the task plane ``(m = 2)``, else the circle
      ``c + R (cos(w t + phase) u + sin(w t + phase) v)`` in the plane of the orthonormal
      ``axis_u``, ``axis_v`` (any ``m >= 2``).
    - ``lissajous``: ``x_i = center_i + amplitude_i sin(frequency_i t + phases_i)``
      (``phases`` empty = zeros).
    - ``figure_eight``: ``center + half_width sin(th) u + half_height sin(2 th) v``,
      ``th = rate t + phase``, in the plane of ``axis_u``, ``axis_v``.

    ``smooth_start_s``: 0 = off; ``> 0`` blends from the arm's actual ``x(q0)`` (at rest)
    into the trajectory over that many seconds (quintic, ``SmoothStart``), so a trajectory
    that does not begin at ``x(q0)`` does not make a torque spike.

    ``orientation``: the orientation path of a pose task (``robot.task: pose``,
    :class:`OrientationScenario`); the fields above then give the 3-D position path.
    """

    kind: str = "paper"
    x0: List[float] = dc.field(default_factory=lambda: [0.65, 0.25])
    center: List[float] = dc.field(default_factory=lambda: [0.6, 0.25])
    radius: float = 0.05
    rate: float = 0.2
    phase: float = 0.0
    axis_u: List[float] = dc.field(default_factory=list)
    axis_v: List[float] = dc.field(default_factory=list)
    amplitude: List[float] = dc.field(default_factory=list)
    frequency: List[float] = dc.field(default_factory=list)
    phases: List[float] = dc.field(default_factory=list)
    half_width: float = 0.05
    half_height: float = 0.025
    smooth_start_s: float = 0.0
    orientation: OrientationScenario = dc.field(default_factory=OrientationScenario)


def default_simulator_config() -> SimulatorConfig:
    """The default integrator: Radau3, accuracy 1e-3, error control, step cap 0.5 s."""
    return SimulatorConfig(integration_scheme="radau3", accuracy=1e-3, max_step_size=0.5, use_error_control=True)


@dc.dataclass
class Scenario:
    """One closed-loop simulation.

    Attributes:
        name: scenario name (informational).
        law: the task-space law and its options, one of :data:`LawConfig`: ``!Known {}``
            (Sections III-IV), ``!Uncertain {kinematic_adaptation: ...}`` (Section V),
            ``!Redundant {subtask: ...}`` (Appendix A); ``law.name`` is its name.
        controller: compensator choice (see :data:`safl.systems.control.factory.CONTROLLERS`).
        duration_s: simulated time [s].
        seed: seed of the initial estimates.
        robot, trajectory: plant and desired trajectory.
        gains: controller gains, rules, projection, initial-estimate ranges.
        simulator: Drake ``SimulatorConfig`` (integration scheme, accuracy, max step).
        max_task_error_m: divergence guard: the run stops with an error when ``|e|``
            exceeds it or any signal becomes non-finite.
        sim_to_real: controller sampling/delay, encoder, velocity estimator, torque limit
            (:mod:`safl.systems.sim_to_real.sensors`); all off by default (the ideal simulation).
        faults: plant-only model mismatch (:mod:`safl.systems.sim_to_real.faults`); off by default.
        effort_beyond_gravity: also integrate ``int |tau - g(q)|^2 dt`` inside the diagram
            (the effort beyond gravity compensation, ``g`` from the plant at the true ``q``;
            an analysis signal, never seen by the controller), reported as
            ``int_tau_minus_g2`` [N^2 m^2 s]. Off by default (it adds one state to the
            integrator's error control).
        log_period_s: the time series are logged every ``log_period_s`` seconds, or after
            every integrator step when 0 (the default). Meant for discrete plants, whose
            1 ms steps make per-step logging the main cost; the integrated figures do not
            depend on it, the peaks are taken over the logged samples (with a continuous
            plant, periodic logging also stops the integrator at the logging times).
        robot_interface: ``safl drive`` / ``safl station`` only: the safety layer and the
            simulated station (:mod:`safl.systems.robot_interface.config`); unused by ``simulate``.
    """

    name: str = "known-jacobian"
    law: LawConfig = dc.field(default_factory=Known)
    controller: str = "afl"
    duration_s: float = 60.0
    seed: int = 0
    robot: RobotScenario = dc.field(default_factory=RobotScenario)
    trajectory: TrajectoryScenario = dc.field(default_factory=TrajectoryScenario)
    gains: AflConfig = dc.field(default_factory=AflConfig)
    simulator: SimulatorConfig = dc.field(default_factory=default_simulator_config)
    max_task_error_m: float = 0.5
    sim_to_real: SimToRealConfig = dc.field(default_factory=SimToRealConfig)  # Sec. VI hardware
    faults: FaultConfig = dc.field(default_factory=FaultConfig)  # plant-only mismatch
    effort_beyond_gravity: bool = False  # int |tau - g(q)|^2 dt in the diagram (Table II column)
    log_period_s: float = 0.0  # 0: log after every integrator step
    engine: str = "drake"  # "drake" | "mujoco" (ENGINES)
    robot_interface: RobotInterfaceConfig = dc.field(default_factory=RobotInterfaceConfig)  # safl drive / station


#: MuJoCo's step [s] when ``robot.time_step`` is 0 (MuJoCo has no continuous mode)
MUJOCO_DEFAULT_STEP_S = 1e-3


def engine_step_s(s: Scenario) -> float:
    """The plant's step [s]: ``robot.time_step``, except :data:`MUJOCO_DEFAULT_STEP_S` for
    ``engine = "mujoco"`` with ``robot.time_step = 0`` (0 = a continuous Drake plant)."""
    if s.engine == "mujoco" and s.robot.time_step == 0:
        return MUJOCO_DEFAULT_STEP_S
    return float(s.robot.time_step)


def use_sampled_loop(s: Scenario, period_s: float) -> Scenario:
    """Makes ``s`` the discrete loop of a real arm's controller, on either engine: the plant
    stepped every ``period_s`` (``robot.time_step``: Drake's discrete plant, or MuJoCo's step)
    and the sampled controller at the same period (``sim_to_real.period_s``; its delay and
    adaptation scheme unchanged). Beside a discrete plant the sampled controller keeps the
    running integrals, so the loop has no continuous state and the integrator settings do
    not matter. With the same ``period_s`` the two engines then run the same controller with
    the same event order (systems/engines/mujoco_plant.py). ``safl simulate --sampled PERIOD``.
    Returns ``s`` (changed in place)."""
    if not (math.isfinite(period_s) and period_s > 0):
        raise ConfigError(f"sampled period: must be a finite value > 0 s, got {period_s}")
    s.robot.time_step = float(period_s)
    s.sim_to_real.period_s = float(period_s)
    return s


def engine_rule(s: Scenario) -> Scenario:
    """The engine rule, the same for the Python API and the command line: MuJoCo steps in
    discrete time, so a continuous controller (``sim_to_real.period_s = 0``) beside it is
    sampled at the engine's step (:func:`use_sampled_loop` with :func:`engine_step_s`: the
    zero-order hold a MuJoCo user's loop runs, and the event order of Drake's discrete plant).
    Returns ``s`` itself when the rule changes nothing, else a changed copy."""
    if s.engine == "mujoco" and s.sim_to_real.period_s == 0:
        import copy

        return use_sampled_loop(copy.deepcopy(s), engine_step_s(s))
    return s
