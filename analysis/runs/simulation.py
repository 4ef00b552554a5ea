"""Running a scenario: the simulation of its closed-loop diagram.

:func:`~safl.models.assembly.closed_loop.build_closed_loop` builds plant + controller +
trajectory + loggers (and the sim-to-real systems and faults a scenario switches on) from a
:class:`~safl.models.scenarios.schema.Scenario`; :func:`simulate` runs it with the scenario's
integrator settings and returns the logged time series; the figures of merit of a run are
computed from its result by :func:`safl.analysis.runs.metrics.compute_metrics`, the one metrics
path of ``safl simulate``, ``safl reproduce`` and ``safl montecarlo``.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import EventStatus
from safl.models.assembly.closed_loop import EFFORT_METER_SCALE, ClosedLoop, build_closed_loop
from safl.models.assembly.controller_side import initial_state, joint_limits
from safl.models.scenarios.schema import Scenario, engine_rule
from safl.models.scenarios.validation import validate_scenario
from safl.systems.monitors.guard import MONITOR_PERIOD_S, PROGRESS_PERIOD_S, task_error_message
from safl.systems.sim_to_real.faults import fault_structure
from safl.systems.tasks.pose import orientation_error

from safl import interrupts


class SimulationDivergedError(RuntimeError):
    """A closed-loop run left the region where its results mean anything."""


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
    loop: ClosedLoop,
    t: np.ndarray,
    X: np.ndarray,
    dt: float = FINE_GRID_S,
    return_positions: bool = False,
    faults=None,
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
    ``faults``: the run's fault values, written into the plant's context first when the loop
    keeps them there (``needs_write``: e.g. ``link_length_scale`` changes ``x(q)``).
    """
    plant = loop.plant
    nq, nv = plant.num_positions(), plant.num_velocities()
    if plant.time_step() > 0 or nq != nv or len(t) < 2 or not hasattr(loop.trajectory, "evaluate"):
        return (None, None, None) if return_positions else (None, None)
    t_grid = np.arange(t[0], t[-1], dt)
    t_grid = np.append(t_grid, t[-1])
    Q = hermite_positions(t, X[:, :nq], X[:, nq:], t_grid)
    ctx = plant.CreateDefaultContext()
    if faults is not None and loop.faults is not None and loop.faults.needs_write:
        root = loop.diagram.CreateDefaultContext()
        loop.faults.write(root, plant, faults)
        ctx = plant.GetMyMutableContextFromRoot(root)
    frame_E, world = loop.arm.end_effector_frame, plant.world_frame()
    p_EP = np.asarray(loop.arm.p_EP, float).reshape(3, 1)
    axes = list(loop.arm.task_axes)
    kin = getattr(loop.controller, "kinematics", None)
    pose = getattr(kin, "task", "position") == "pose"
    e = np.empty((len(t_grid), 6 if pose else len(axes)))
    for i, (ti, qi) in enumerate(zip(t_grid, Q)):
        plant.SetPositions(ctx, qi)
        if pose:  # [p_d - p; L eps_e] (systems/tasks/pose.py)
            X_WE = plant.CalcRelativeTransform(ctx, world, frame_E)
            x_d = loop.trajectory.evaluate(ti)[0]
            eps, _ = orientation_error(x_d[3:7], X_WE.rotation().ToQuaternion().wxyz())
            e[i, :3] = x_d[:3] - X_WE.multiply(p_EP.reshape(3))
            e[i, 3:] = kin.characteristic_length * eps
            continue
        x = plant.CalcPointsPositions(ctx, frame_E, p_EP, world)[axes, 0]
        e[i] = loop.trajectory.evaluate(ti)[0] - x
    return (t_grid, e, Q) if return_positions else (t_grid, e)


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
        return task_error_message(error_port.Eval(ctrl.GetMyContextFromRoot(root_context)), limit, t)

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
    (:func:`~safl.systems.sim_to_real.faults.fault_structure`). Scenarios with equal structures can run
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
    scenario = engine_rule(scenario)  # MuJoCo samples a continuous controller at its step (as the CLI)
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
        if j.type_name() == "prismatic":  # a torso lift on the path (TIAGo)
            j.set_translation(pc, q0[k])
            j.set_translation_rate(pc, v0[k])
        else:
            j.set_angle(pc, q0[k])
            j.set_angular_rate(pc, v0[k])
    if loop.engine_plant is not None:
        loop.engine_plant.set_state(
            loop.engine_plant.GetMyMutableContextFromRoot(context), plant.GetPositions(pc), plant.GetVelocities(pc)
        )
    if reused and ctrl.num_estimates:
        ctrl.write_estimates(ctrl.GetMyMutableContextFromRoot(context), ctrl.estimates_for_seed(scenario.seed))
    if loop.faults is not None and (reused or loop.faults.needs_write):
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
    t_fine, e_fine, Q_fine = true_task_error_on_grid(loop, t, X, return_positions=True, faults=scenario.faults)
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
