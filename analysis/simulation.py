"""Running a scenario: the whole closed-loop diagram and its simulation.

:func:`build_closed_loop` builds plant + controller + trajectory + loggers (and the
sim-to-real systems and faults a scenario switches on) from a
:class:`~safl.systems.config.Scenario`; :func:`simulate` runs it with the scenario's
integrator settings and returns the logged time series; the figures of merit of a run are
computed from its result by :func:`safl.analysis.metrics.compute_metrics`, the one metrics
path of ``safl simulate``, ``safl reproduce`` and ``safl montecarlo``.
"""

from __future__ import annotations

import dataclasses
import math
import time as _time
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder, EventStatus, LeafSystem
from pydrake.systems.primitives import Gain, Integrator, LogVectorOutput, MatrixGain
from safl.models.own_arm import resolve_robot
from safl.models.robot import ArmModel, add_robot
from safl.models.scenario import validate_scenario
from safl.systems.closed_loop import (
    actuation_selector,
    connect_task_sensor,
    connect_task_space_controller,
    connect_with_sensors,
    make_sampled,
    with_measured_task_input,
)
from safl.systems.config import Scenario, engine_step_s
from safl.systems.controller import TaskSpaceController
from safl.systems.effort import connect_effort_beyond_gravity
from safl.systems.factory import ControllerOptions, make_task_space_controller
from safl.systems.faults import PlantFaults, fault_structure
from safl.systems.mujoco_plant import MujocoPlant
from safl.systems.pose import orientation_error
from safl.systems.pose_trajectories import make_pose_trajectory
from safl.systems.trajectories import make_trajectory

from safl import interrupts


class SimulationDivergedError(RuntimeError):
    """A closed-loop run left the region where its results mean anything."""


@dataclass
class ClosedLoop:
    """Handles into a built closed-loop diagram.

    ``quadrature`` is the ``Integrator`` of ``[|e|^2, |tau|^2]``, or ``None`` when the
    sampled controller beside a discrete plant keeps the running integrals itself (its
    ``quadrature`` output: the loop then has no continuous state); read them with
    :meth:`quadrature_values` either way.
    """

    diagram: Diagram
    plant: MultibodyPlant
    arm: ArmModel  # or a SpatialArmModel (models/arms.py)
    controller: TaskSpaceController
    trajectory: object
    quadrature: Integrator | None
    loggers: dict = field(default_factory=dict)
    #: sim-to-real systems inserted (encoder, velocity_estimator, torque_saturation, ...)
    sim_to_real: dict = field(default_factory=dict)
    #: the integrator of ``EFFORT_METER_SCALE |tau - g(q)|^2`` (``scenario.effort_beyond_gravity``)
    effort_quadrature: Integrator | None = None
    #: the faults' systems and bodies (``None`` without faults); their values are context
    #: values (:meth:`~safl.systems.faults.PlantFaults.write`)
    faults: PlantFaults | None = None
    #: the divergence guard inside the diagram (:class:`DivergenceGuard`), in a loop without
    #: continuous state (else ``None``: :func:`simulate` guards with the simulator's monitor)
    guard: "DivergenceGuard | None" = None
    #: the :class:`~safl.systems.mujoco_plant.MujocoPlant` that moves the arm (``scenario.engine =
    #: "mujoco"``; :attr:`plant` is then the controller's kinematic model only, not in the diagram),
    #: else ``None`` (:attr:`plant` is simulated)
    engine_plant: "MujocoPlant | None" = None

    def quadrature_values(self, root_context) -> tuple[float, float]:
        """``(int |e|^2 dt, int |tau|^2 dt)`` [m^2 s, N^2 m^2 s] up to the time of
        ``root_context`` (a context of :attr:`diagram`)."""
        if self.quadrature is None:
            port = self.controller.get_output_port_quadrature()
            v = port.Eval(self.controller.GetMyContextFromRoot(root_context))
        else:
            v = self.quadrature.GetMyContextFromRoot(root_context).get_continuous_state_vector().CopyToVector()
        return float(v[0]), float(v[1])


#: Factor on ``|tau - g(q)|^2`` before its integrator. The integral is small (~5e-3 N^2 m^2 s
#: over the 60 s paper run) and the integrator's error control is absolute for small states,
#: so unscaled it came out 17.5 % off a 1e-7-accuracy run at the scenario's accuracy 1e-3;
#: scaled by 100 it is within 0.4 % (AFL) / 0.9 % (PD) at +6 % / +17 % derivative
#: evaluations (scaled by 1e4: 0.006 % at 2.4x the evaluations).
EFFORT_METER_SCALE = 100.0


def build_closed_loop(
    scenario: Scenario,
    *,
    controller_factory: Callable | None = None,
    builder_hook: Callable | None = None,
    log_period_s: float | None = None,
) -> ClosedLoop:
    """Builds plant + controller + trajectory + loggers for ``scenario``.

    ``controller_factory(plant, arm, scenario)`` may replace the default
    :func:`~safl.systems.factory.make_task_space_controller` call (it must return a system
    with the same ports). ``builder_hook(builder, plant, scene_graph)`` runs just before
    ``Build()`` (e.g. to add a Meshcat visualizer, :mod:`safl.analysis.visualize`).
    ``log_period_s``: the loggers record every integrator step (``None``, default) or
    every ``log_period_s`` seconds (see :func:`simulate`).

    With ``scenario.engine = "mujoco"`` the arm is moved by a
    :class:`~safl.systems.mujoco_plant.MujocoPlant` (``ClosedLoop.engine_plant``) at
    :func:`~safl.systems.config.engine_step_s`: the Drake plant is still built and
    finalized (the controller's kinematic model and the source of the MuJoCo model) but not
    added to the diagram, so nothing integrates it; ``plant_state`` logs the MuJoCo state and
    ``builder_hook`` receives ``scene_graph = None``.
    """
    if log_period_s is not None and not (math.isfinite(log_period_s) and log_period_s > 0):
        raise ValueError(f"log_period_s: must be a finite value > 0 s (or None: every step), got {log_period_s}")

    def log(port):
        if log_period_s is None:
            return LogVectorOutput(port, builder)
        return LogVectorOutput(port, builder, publish_period=log_period_s)

    resolve_robot(scenario)  # a URDF robot (models/own_arm.py): its registry entry in this process
    validate_scenario(scenario)
    builder = DiagramBuilder()
    mujoco = scenario.engine == "mujoco"
    if mujoco:  # the controller's kinematic model and the source of the MuJoCo model, not simulated
        plant, scene_graph = MultibodyPlant(engine_step_s(scenario)), None
    else:
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=scenario.robot.time_step)
    # a planar arm or a spatial arm (models/arms.py)
    arm = with_tool_offset(
        add_robot(plant, scenario.robot.variant, link_mass_scale=scenario.faults.link_mass_scale), scenario
    )
    faults = PlantFaults(scenario.faults) if scenario.faults.any() else None
    if faults is not None:
        faults.add_bodies(plant, arm)
    plant.Finalize()
    q0, _ = initial_state(scenario, arm)
    trajectory = scenario_trajectory(plant, arm, scenario, q0)
    if controller_factory is None:
        controller = scenario_controller(plant, arm, scenario, trajectory)
    else:
        controller = controller_factory(plant, arm, scenario)
    if scenario.sim_to_real.task_sensor:  # x, xdot from the external sensor (declares the input port)
        controller = with_measured_task_input(controller)
    # itself unless sim_to_real.period_s > 0; beside a discrete plant the sampled controller keeps the
    # running integrals (no continuous state left in the loop: the simulator steps event to event)
    discrete_plant = engine_step_s(scenario) > 0
    controller = make_sampled(controller, scenario.sim_to_real, quadrature=discrete_plant)
    own_quadrature = bool(getattr(controller, "has_quadrature", False))
    builder.AddSystem(controller)
    builder.AddNamedSystem("trajectory", trajectory)
    inserted = {}
    engine_plant = None
    if mujoco:  # validate_scenario refused the sensors, the faults and the effort meter
        engine_plant = builder.AddNamedSystem(
            "mujoco_plant", MujocoPlant.from_plant(plant, arm, timestep=engine_step_s(scenario))
        )
        B = builder.AddNamedSystem("actuation_selector", MatrixGain(actuation_selector(plant, arm.joints)))
        builder.Connect(engine_plant.get_output_port_state(), controller.get_input_port_estimated_state())
        builder.Connect(trajectory.get_output_port_desired_trajectory(), controller.get_input_port_desired_trajectory())
        builder.Connect(controller.get_output_port_actuation(), B.get_input_port())
        builder.Connect(B.get_output_port(), engine_plant.get_input_port_actuation())
    elif scenario.sim_to_real.any_sensor():
        inserted = connect_with_sensors(
            builder,
            plant,
            controller,
            trajectory.get_output_port_desired_trajectory(),
            actuation_selector(plant, arm.joints),
            scenario.sim_to_real,
        )
    else:
        connect_task_space_controller(
            builder, plant, controller, trajectory.get_output_port_desired_trajectory(), arm.joints
        )
    if scenario.sim_to_real.task_sensor:
        inserted["task_sensor"] = connect_task_sensor(
            builder, plant, arm, controller, scenario.sim_to_real, scenario.seed
        )
    if faults is not None:
        faults.connect(builder, plant, arm)
    guard = None
    if own_quadrature and not scenario.effort_beyond_gravity:  # a loop without continuous state
        guard = builder.AddNamedSystem(
            "divergence_guard", DivergenceGuard(controller.num_task, scenario.max_task_error_m)
        )
        builder.Connect(controller.get_output_port_task_error(), guard.get_input_port_task_error())
    quad = None
    if not own_quadrature:
        quad = builder.AddNamedSystem("quadrature", Integrator(2))  # [int |e|^2, int |tau|^2]
        builder.Connect(controller.get_output_port_squared_norms(), quad.get_input_port())
    loggers = {
        "plant_state": log(
            plant.get_state_output_port() if engine_plant is None else engine_plant.get_output_port_state()
        ),
        "tau": log(controller.get_output_port_actuation()),
        "e": log(controller.get_output_port_task_error()),
        "r": log(controller.get_output_port_r()),
        "x": log(controller.get_output_port_task_position()),
        "desired": log(trajectory.get_output_port_desired_trajectory()),
        "sigma_min": log(controller.get_output_port_sigma_min()),
    }
    if "torque_saturation" in inserted:  # log the torque applied after the limit; commanded under its own name
        loggers["tau_commanded"] = loggers["tau"]
        loggers["tau"] = log(inserted["torque_saturation"].get_output_port_applied_torque())
    if controller.num_estimates:
        loggers["estimates"] = log(controller.get_output_port_estimates())
    effort_quad = None
    if scenario.effort_beyond_gravity:  # applied torque: after the saturation when there is one
        applied = (
            inserted["torque_saturation"].get_output_port_applied_torque()
            if "torque_saturation" in inserted
            else controller.get_output_port_actuation()
        )
        meter = connect_effort_beyond_gravity(builder, plant, arm.joints, applied)
        gain = builder.AddNamedSystem("effort_meter_scale", Gain(EFFORT_METER_SCALE, 1))
        effort_quad = builder.AddNamedSystem("effort_quadrature", Integrator(1))
        builder.Connect(meter.GetOutputPort("squared_effort_beyond_gravity"), gain.get_input_port())
        builder.Connect(gain.get_output_port(), effort_quad.get_input_port())
    if builder_hook is not None:
        builder_hook(builder, plant, scene_graph)
    diagram = builder.Build()
    diagram.set_name(scenario.name)
    return ClosedLoop(
        diagram, plant, arm, controller, trajectory, quad, loggers, inserted, effort_quad, faults, guard, engine_plant
    )


def scenario_controller(plant: MultibodyPlant, arm, scenario: Scenario, reference_trajectory=None):
    """The controller ``scenario`` names for ``arm`` in ``plant`` (its law with the law's own
    options, its compensator, gains and seed); ``reference_trajectory`` places the MFs of
    ``afl-fixed-fair``."""
    return make_task_space_controller(
        plant,
        arm.joints,
        arm.end_effector_frame,
        p_EP=arm.p_EP,
        task_axes=arm.task_axes,
        law=scenario.law,
        controller=scenario.controller,
        config=scenario.gains,
        seed=scenario.seed,
        options=ControllerOptions(reference_trajectory=reference_trajectory),
        task=scenario.robot.task,
        characteristic_length=scenario.robot.characteristic_length_m,
    )


def with_tool_offset(arm, scenario: Scenario):
    """``arm`` with ``scenario.robot.tool_offset`` (in ``E`` [m]) added to its task point ``p_EP``
    (unchanged when the offset is empty)."""
    offset = scenario.robot.tool_offset
    if not len(offset):
        return arm
    return dataclasses.replace(arm, p_EP=np.asarray(arm.p_EP, float) + np.asarray(offset, float))


def scenario_trajectory(plant: MultibodyPlant, arm, scenario: Scenario, q0: np.ndarray):
    """The desired-trajectory source of ``scenario`` from the arm at ``q0``: the position path
    (smooth start from ``x(q0)``), or on a pose task (``robot.task: pose``) the
    :class:`~safl.systems.pose_trajectories.PoseTrajectory` from the hand's pose at ``q0``."""
    if scenario.robot.task != "pose":
        return make_trajectory(scenario.trajectory, x_start=initial_task_position(plant, arm, q0))
    p_start, R_start = initial_pose(plant, arm, q0)
    return make_pose_trajectory(scenario.trajectory, p_start, R_start)


def _context_at(plant: MultibodyPlant, arm, q0: np.ndarray):
    """A default context of ``plant`` with the driven joints at ``q0`` [rad] (the others at their defaults)."""
    ctx = plant.CreateDefaultContext()
    for k, j in enumerate(arm.joints):
        j.set_angle(ctx, q0[k])
    return ctx


def initial_pose(plant: MultibodyPlant, arm, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(p_WP (3,), R_WE (3, 3))`` of the task frame at the driven joints' ``q0``."""
    ctx = _context_at(plant, arm, q0)
    X_WE = plant.CalcRelativeTransform(ctx, plant.world_frame(), arm.end_effector_frame)
    return X_WE.multiply(np.asarray(arm.p_EP, float).reshape(3)), X_WE.rotation().matrix()


def initial_state(scenario: Scenario, arm) -> tuple[np.ndarray, np.ndarray]:
    """``(q0, v0)`` of the driven joints [rad], [rad/s]: the scenario's ``robot.q0``/``v0``,
    or the arm's nominal ``q0`` / rest where they are empty."""
    q0 = np.asarray(scenario.robot.q0 if len(scenario.robot.q0) else arm.q0, dtype=float)
    v0 = np.asarray(scenario.robot.v0, dtype=float) if len(scenario.robot.v0) else np.zeros(len(arm.joints))
    return q0, v0


def initial_task_position(plant: MultibodyPlant, arm, q0: np.ndarray) -> np.ndarray:
    """``x(q0)``: the task point in the task coordinates at the driven joints' ``q0`` (the
    other positions at their defaults) [m], shape ``(m,)``."""
    ctx = _context_at(plant, arm, q0)
    p = plant.CalcPointsPositions(
        ctx, arm.end_effector_frame, np.asarray(arm.p_EP, float).reshape(3, 1), plant.world_frame()
    )
    return p[list(arm.task_axes), 0].copy()


def joint_limits(arm) -> tuple[np.ndarray, np.ndarray]:
    """Position limits ``(lower, upper)`` of the driven joints from the model [rad] (inf where none)."""
    return (
        np.array([j.position_lower_limits()[0] for j in arm.joints]),
        np.array([j.position_upper_limits()[0] for j in arm.joints]),
    )


@dataclass
class SimulationResult:
    """Logged time series of one run (per integrator step) and run statistics.

    Arrays are ``(num_samples, size)``; ``t`` is ``(num_samples,)`` [s].
    """

    scenario: Scenario
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    e: np.ndarray
    r: np.ndarray
    x: np.ndarray
    x_d: np.ndarray
    sigma_min: np.ndarray
    estimates: np.ndarray
    int_e2: float
    int_tau2: float
    e_final: np.ndarray
    sim_time_s: float
    wall_time_s: float
    derivative_evaluations: int
    estimate_lower: np.ndarray | None
    estimate_upper: np.ndarray | None
    estimate_layer: np.ndarray | None
    closed_loop: ClosedLoop | None = None
    t_fine: np.ndarray | None = None
    e_fine: np.ndarray | None = None
    #: the controller's torque before the saturation (``None`` without one: then ``tau`` is it)
    tau_commanded: np.ndarray | None = None
    #: driven-joint positions on the grid ``t_fine`` [rad], ``(K, n)`` (cubic Hermite)
    q_fine: np.ndarray | None = None
    #: the run was stopped by Ctrl-C before ``duration_s`` (the logs end at the last step)
    interrupted: bool = False
    #: ``int |tau - g(q)|^2 dt`` [N^2 m^2 s] (``scenario.effort_beyond_gravity``; else ``None``)
    int_tau_minus_g2: float | None = None
    #: the driven joints' position limits from the model [rad], ``(n,)`` each
    q_lower: np.ndarray | None = None
    q_upper: np.ndarray | None = None


#: Grid [s] on which the true task error is reconstructed between integrator steps.
FINE_GRID_S = 0.01


def hermite_positions(t: np.ndarray, q: np.ndarray, v: np.ndarray, t_query: np.ndarray) -> np.ndarray:
    """Cubic Hermite interpolation of positions ``q`` (``(N, nq)``) with their exact time
    derivatives ``v`` at the sample times ``t``, evaluated at ``t_query`` (``(K,)``)."""
    k = np.clip(np.searchsorted(t, t_query, side="right") - 1, 0, len(t) - 2)
    h = (t[k + 1] - t[k])[:, None]
    s = np.where(h > 0, (t_query[:, None] - t[k][:, None]) / np.where(h > 0, h, 1.0), 0.0)
    h00 = 2 * s**3 - 3 * s**2 + 1
    h10 = s**3 - 2 * s**2 + s
    h01 = -2 * s**3 + 3 * s**2
    h11 = s**3 - s**2
    return h00 * q[k] + h10 * h * v[k] + h01 * q[k + 1] + h11 * h * v[k + 1]


def true_task_error_on_grid(
    loop: ClosedLoop, t: np.ndarray, X: np.ndarray, dt: float = FINE_GRID_S, return_positions: bool = False
):
    """The true task error ``x_d(t) - x(q(t))`` on a uniform grid of step ``dt``.

    The per-step log misses what happens between integrator steps (with a 0.5 s step a
    peak can fall between samples); the joint positions are reconstructed there by cubic
    Hermite interpolation of the logged ``q`` and ``qdot`` (exact derivatives, so the
    interpolation error is fourth order in the step), and ``x`` by the plant's forward
    kinematics (any task axes: the planar arms' ``(x, z)``, the spatial arms' ``(x, y, z)``).
    Returns ``(t_grid, e_grid)`` or ``(None, None)`` when the plant's state is not
    continuous or its positions are not integrals of its velocities; with
    ``return_positions``, ``(t_grid, e_grid, Q_grid)`` (all plant positions on the grid).
    """
    plant = loop.plant
    nq, nv = plant.num_positions(), plant.num_velocities()
    if plant.time_step() > 0 or nq != nv or len(t) < 2 or not hasattr(loop.trajectory, "evaluate"):
        return (None, None, None) if return_positions else (None, None)
    t_grid = np.arange(t[0], t[-1], dt)
    t_grid = np.append(t_grid, t[-1])
    Q = hermite_positions(t, X[:, :nq], X[:, nq:], t_grid)
    ctx = plant.CreateDefaultContext()
    frame_E, world = loop.arm.end_effector_frame, plant.world_frame()
    p_EP = np.asarray(loop.arm.p_EP, float).reshape(3, 1)
    axes = list(loop.arm.task_axes)
    kin = getattr(loop.controller, "kinematics", None)
    pose = getattr(kin, "task", "position") == "pose"
    e = np.empty((len(t_grid), 6 if pose else len(axes)))
    for i, (ti, qi) in enumerate(zip(t_grid, Q)):
        plant.SetPositions(ctx, qi)
        if pose:  # [p_d - p; L eps_e] (systems/pose.py)
            X_WE = plant.CalcRelativeTransform(ctx, world, frame_E)
            x_d = loop.trajectory.evaluate(ti)[0]
            eps, _ = orientation_error(x_d[3:7], X_WE.rotation().ToQuaternion().wxyz())
            e[i, :3] = x_d[:3] - X_WE.multiply(p_EP.reshape(3))
            e[i, 3:] = kin.characteristic_length * eps
            continue
        x = plant.CalcPointsPositions(ctx, frame_E, p_EP, world)[axes, 0]
        e[i] = loop.trajectory.evaluate(ti)[0] - x
    return (t_grid, e, Q) if return_positions else (t_grid, e)


#: Wall time [s] between two calls of a run's ``progress`` callback.
PROGRESS_PERIOD_S = 0.5

#: Simulated time [s] between two divergence checks of the monitor: a step that ends less
#: than this after the last checked one is not checked (every step of the continuous
#: scenarios is longer), and the end of the run always is. A diverging run stops at most
#: this much later, with the same message. A loop without continuous state (a 1 ms discrete
#: plant) is checked at this period by its :class:`DivergenceGuard` (every 10th step).
MONITOR_PERIOD_S = 0.01


def _task_error_message(e: np.ndarray, limit: float, t: float) -> str | None:
    """The guard's message when ``|e| > limit`` (or ``e`` is not finite) at time ``t``, else ``None``."""
    ne = math.sqrt(float(e @ e))  # = np.linalg.norm(e)
    if not ne <= limit:
        return f"task error |e| = {ne:.3g} m exceeded max_task_error_m = {limit:g} m at t = {t:.6g} s"
    return None


class DivergenceGuard(LeafSystem):
    """The divergence guard of a closed loop without continuous state, inside its diagram.

    Beside a discrete plant every simulator step is one 1 ms sample, and a simulator monitor
    (a Python call after every step) cost 7-17 % of each step (benchmarks/README.md). This
    system instead checks ``|e| <= max_task_error_m`` in a periodic publish event every
    :data:`MONITOR_PERIOD_S` (the monitor's own rate: every 10th plant step) and raises a
    ``RuntimeError`` naming the time, the signal and the threshold, which ends
    ``AdvanceTo`` (in :func:`simulate`, or in any larger diagram that embeds the loop). It
    also calls :attr:`progress` (throttled to :data:`PROGRESS_PERIOD_S` of wall time).

    Ports: input ``task_error`` (``(m,)`` [m]); no outputs.
    """

    def __init__(self, num_task: int, max_task_error_m: float):
        LeafSystem.__init__(self)
        if not (math.isfinite(max_task_error_m) and max_task_error_m > 0):
            raise ValueError(f"max_task_error_m: must be a finite value > 0 m, got {max_task_error_m}")
        self.max_task_error_m = float(max_task_error_m)
        #: ``progress(t)`` or ``None``; :func:`simulate` sets it for the length of a run
        self.progress: Callable[[float], None] | None = None
        self._last_report = -math.inf
        self._e = self.DeclareVectorInputPort("task_error", int(num_task))
        self.DeclarePeriodicPublishEvent(MONITOR_PERIOD_S, 0.0, self._check)

    def get_input_port_task_error(self):
        """Input: the controller's task error ``e`` [m]."""
        return self._e

    def _check(self, context):
        interrupts.check()  # a Ctrl-C that a callback swallowed (safl.interrupts)
        t = context.get_time()
        message = _task_error_message(self._e.Eval(context), self.max_task_error_m, t)
        if message is not None:
            raise RuntimeError(message)
        if self.progress is not None and _time.perf_counter() - self._last_report >= PROGRESS_PERIOD_S:
            self._last_report = _time.perf_counter()
            self.progress(t)
        return EventStatus.Succeeded()


def _monitor(loop: ClosedLoop, scenario: Scenario, progress: Callable[[float], None] | None = None):
    """The simulator monitor: the divergence guard, checked after integrator steps at most
    every :data:`MONITOR_PERIOD_S` of simulated time, and the (throttled) progress report.
    Reporting progress from the monitor, rather than by splitting the run into several
    ``AdvanceTo`` calls, leaves the integrator's steps, and hence every figure of merit,
    identical with and without a progress display. ``monitor.check(root_context)`` runs
    the guard now and returns its message (``None``: fine)."""
    # The failure is reported against the diagram, not the (Python) controller: under
    # pydrake 1.51 an EventStatus.Failed naming a Python LeafSystem after t = 0 crashes the
    # process inside AdvanceTo, while one naming the diagram raises a RuntimeError.
    ctrl, diagram = loop.controller, loop.diagram
    limit = scenario.max_task_error_m
    error_port = ctrl.get_output_port_task_error()
    last_report = [_time.perf_counter()]
    next_check = [-math.inf]
    succeeded = EventStatus.Succeeded()

    def check(root_context) -> str | None:
        t = root_context.get_time()
        x = root_context.get_continuous_state_vector().CopyToVector()
        if not math.isfinite(x.sum()) and not np.all(np.isfinite(x)):  # a finite sum: all finite
            return f"state became non-finite at t = {t:.6g} s"
        return _task_error_message(error_port.Eval(ctrl.GetMyContextFromRoot(root_context)), limit, t)

    def monitor(root_context):
        interrupts.check()  # a Ctrl-C that a callback swallowed (safl.interrupts) stops the run here
        t = root_context.get_time()
        if t < next_check[0]:
            return succeeded
        next_check[0] = t + MONITOR_PERIOD_S
        message = check(root_context)
        if message is not None:
            return EventStatus.Failed(diagram, message)
        if progress is not None and _time.perf_counter() - last_report[0] >= PROGRESS_PERIOD_S:
            last_report[0] = _time.perf_counter()
            progress(t)
        return succeeded

    monitor.check = check
    return monitor


class _Log:
    """The first ``num`` samples of a Drake ``VectorLog`` (same accessors)."""

    def __init__(self, log, num: int):
        self._log, self._num = log, num

    def sample_times(self) -> np.ndarray:
        return self._log.sample_times()[: self._num]

    def data(self) -> np.ndarray:
        return self._log.data()[:, : self._num]


def reusable_across_seeds(scenario: Scenario) -> bool:
    """Whether a closed loop built for ``scenario`` serves every seed (:func:`simulate`'s
    ``loop``): the seed enters only through the controller's initial estimates, unless an
    external task sensor draws its noise from it."""
    return not scenario.sim_to_real.task_sensor


def loop_structure(scenario: Scenario) -> Scenario:
    """What a closed loop built for ``scenario`` fixes, as a scenario: ``scenario`` with
    seed 0 and the fault values that are context values replaced by placeholders
    (:func:`~safl.systems.faults.fault_structure`). Scenarios with equal structures can run
    on one loop (:func:`simulate`'s ``loop``), if :func:`reusable_across_seeds`. With
    ``effort_beyond_gravity`` the masses stay (the meter's gravity model is the loop's
    default one)."""
    faults = fault_structure(scenario.faults)
    if scenario.effort_beyond_gravity:
        faults.payload_kg, faults.link_mass_scale = scenario.faults.payload_kg, scenario.faults.link_mass_scale
    return replace(scenario, seed=0, faults=faults)


def simulate(
    scenario: Scenario,
    *,
    keep_diagram: bool = False,
    controller_factory: Callable | None = None,
    progress: Callable[[float], None] | None = None,
    builder_hook: Callable | None = None,
    log_period_s: float | None = None,
    loop: ClosedLoop | None = None,
) -> SimulationResult:
    """Builds and simulates ``scenario`` for ``duration_s``.

    ``log_period_s`` (``None``: every integrator step) makes the time series periodic
    samples instead; ``int_e2``, ``int_tau2`` (the quadrature) and ``e_final`` do not
    depend on it, the sampled series and what is computed from them (maxima, plots) do.
    Beside a 1 ms discrete plant, logging every 10th step saves most of the per-step
    Python port evaluations of the loggers (benchmarks/README.md). With a continuous plant
    the publish times also end integrator steps, so the run itself changes: there, keep
    the default. A reused ``loop`` keeps the logging it was built with.

    ``loop``: a closed loop built earlier by :func:`build_closed_loop` for a scenario with
    the same :func:`loop_structure` (possibly another seed and other fault values;
    :func:`reusable_across_seeds`), reused instead of building a new one (a Monte Carlo
    worker builds once); the controller then starts from the estimates of
    ``scenario.seed`` (``estimates_for_seed``) and the faults take ``scenario.faults``'
    values, exactly as in a loop built for that scenario.

    A ``KeyboardInterrupt`` (Ctrl-C) stops the run early without losing it: the result then
    holds the logs up to the last completed step and ``interrupted`` is True (the quadratures
    are their values at the interruption). With the latching handler of
    :mod:`safl.interrupts` (``safl`` installs it), a Ctrl-C that a callback swallowed (numba
    loading a kernel) stops the run after the next step; one latched before the
    integration starts raises ``KeyboardInterrupt`` out of this function.

    Raises:
        SimulationDivergedError: non-finite state, ``|e| > max_task_error_m``, or a
            singular Jacobian; the message names the time and the signal.
    """
    reused = loop is not None
    if reused:
        if controller_factory is not None or builder_hook is not None:
            raise ValueError("loop: a reused closed loop takes no controller_factory or builder_hook")
        if not reusable_across_seeds(scenario):
            raise ValueError(
                "loop: a scenario with sim_to_real.task_sensor draws its sensor noise from the seed; "
                "build its closed loop per seed"
            )
        validate_scenario(scenario)
    else:
        if log_period_s is None and scenario.log_period_s > 0:
            log_period_s = scenario.log_period_s
        loop = build_closed_loop(
            scenario, controller_factory=controller_factory, builder_hook=builder_hook, log_period_s=log_period_s
        )
    plant, diagram, ctrl = loop.plant, loop.diagram, loop.controller
    simulator = Simulator(diagram)
    ApplySimulatorConfig(scenario.simulator, simulator)
    context = simulator.get_mutable_context()
    q0, v0 = initial_state(scenario, loop.arm)
    if loop.engine_plant is None:
        pc = plant.GetMyMutableContextFromRoot(context)
    else:  # the Drake plant's own context orders the state; the MuJoCo system holds it
        pc = plant.CreateDefaultContext()
    for k, j in enumerate(loop.arm.joints):
        j.set_angle(pc, q0[k])
        j.set_angular_rate(pc, v0[k])
    if loop.engine_plant is not None:
        loop.engine_plant.set_state(
            loop.engine_plant.GetMyMutableContextFromRoot(context), plant.GetPositions(pc), plant.GetVelocities(pc)
        )
    if reused and ctrl.num_estimates:
        ctrl.write_estimates(ctrl.GetMyMutableContextFromRoot(context), ctrl.estimates_for_seed(scenario.seed))
    if reused and loop.faults is not None:
        loop.faults.write(context, plant, scenario.faults)
    elif reused and scenario.faults.any():
        raise ValueError("loop: built without faults; scenario.faults switches some on (build a new closed loop)")
    monitor = _monitor(loop, scenario, progress)
    guard = loop.guard if loop.diagram.num_continuous_states() == 0 else None
    if guard is None:
        simulator.set_monitor(monitor)
    else:  # the guard in the diagram checks (and reports progress) every MONITOR_PERIOD_S
        guard.max_task_error_m = scenario.max_task_error_m
        guard.progress, guard._last_report = progress, _time.perf_counter()
    simulator.Initialize()
    t0 = _time.perf_counter()
    interrupted = False
    try:
        simulator.AdvanceTo(scenario.duration_s)
        interrupts.check()  # one swallowed after the last monitor call
        message = monitor.check(context)  # the last step, whether or not the monitor checked it
        if message is not None:
            raise RuntimeError(message)
        if progress is not None:
            progress(float(context.get_time()))
    except KeyboardInterrupt:
        interrupted = True
        interrupts.clear()
    except RuntimeError as err:
        raise SimulationDivergedError(
            f"scenario '{scenario.name}' ({scenario.controller}, {scenario.law.name}): {err}"
        ) from err
    finally:
        if guard is not None:
            guard.progress = None
    wall = _time.perf_counter() - t0
    integ = simulator.get_integrator()
    quad = loop.quadrature_values(context)
    cc = ctrl.GetMyContextFromRoot(context)

    # an interruption inside a step's publish can leave one logger a sample ahead of another
    num = min(loop.loggers[name].FindLog(context).num_samples() for name in loop.loggers)

    def log(name):
        return _Log(loop.loggers[name].FindLog(context), num)

    state_log = log("plant_state")
    t = state_log.sample_times()
    X = state_log.data().T
    nq = plant.num_positions()
    qi = [j.position_start() for j in loop.arm.joints]
    vi = [nq + j.velocity_start() for j in loop.arm.joints]
    m = ctrl.num_task
    desired = log("desired").data().T
    bounds = ctrl.estimate_bounds()
    t_fine, e_fine, Q_fine = true_task_error_on_grid(loop, t, X, return_positions=True)
    q_lower, q_upper = joint_limits(loop.arm)
    return SimulationResult(
        scenario=scenario,
        t=t,
        q=X[:, qi],
        v=X[:, vi],
        tau=log("tau").data().T,
        e=log("e").data().T,
        r=log("r").data().T,
        x=log("x").data().T,
        x_d=desired[:, : desired.shape[1] - 2 * m],  # (a pose task: [p_d, Q_d], 7 entries)
        sigma_min=log("sigma_min").data().T[:, 0],
        estimates=log("estimates").data().T if "estimates" in loop.loggers else np.zeros((len(t), 0)),
        int_e2=float(quad[0]),
        int_tau2=float(quad[1]),
        int_tau_minus_g2=None
        if loop.effort_quadrature is None
        else float(loop.effort_quadrature.GetMyContextFromRoot(context).get_continuous_state_vector()[0])
        / EFFORT_METER_SCALE,
        e_final=log("e").data()[:, -1].copy() if interrupted else ctrl.get_output_port_task_error().Eval(cc).copy(),
        sim_time_s=float(t[-1]) if interrupted else float(context.get_time()),
        wall_time_s=wall,
        derivative_evaluations=int(integ.get_num_derivative_evaluations()),
        estimate_lower=None if bounds is None else bounds.lower,
        estimate_upper=None if bounds is None else bounds.upper,
        estimate_layer=None if bounds is None else bounds.layer,
        closed_loop=loop if keep_diagram else None,
        tau_commanded=log("tau_commanded").data().T if "tau_commanded" in loop.loggers else None,
        t_fine=t_fine,
        e_fine=e_fine,
        q_fine=None if Q_fine is None else Q_fine[:, qi],
        q_lower=q_lower,
        q_upper=q_upper,
        interrupted=interrupted,
    )
