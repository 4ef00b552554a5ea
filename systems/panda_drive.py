"""The scenario's controller behind Drake's LCM Panda interface (``safl drive``), with its safety layer.

The controller is the scenario's sampled controller (:class:`~safl.systems.sampled.SampledTaskSpaceController`
at ``period_s = 1 ms``, what ``safl simulate`` runs with ``sim_to_real.period_s = 1e-3``),
with ``delay_samples = 0``: the one-cycle delay is the robot's (the command answering
status ``k`` is applied from ``t_{k+1}``; :mod:`safl.systems.panda_station`). It is stepped
by each arriving status, on the robot's clock: ``t = (utime - utime_0)`` of the first
status; per status one periodic update of the controller's own context (the same event
``safl simulate`` runs, the compiled Euler step of :mod:`safl.systems.plans` when the law
has one), the inputs fixed to the status' ``[q; qdot]`` and the desired trajectory at ``t``.
The trajectory starts from the first measured pose (its smooth start blends from there).
Every command carries the ``utime`` of the status it answers.

Safety layer (``robot_interface`` fields of the scenario, :mod:`safl.systems.robot_interface_config`):

- nothing is commanded before a finite status arrived; a malformed or non-finite status is
  refused (never integrated) and stops the run; a status with another joint count is bad
  input (exit 2); commands only while ``robot_mode`` accepts them (``kMove``);
- the command is clipped to ``torque_limits_Nm`` and rate limited to ``torque_rate_limit_Nm_s``;
- stops: watchdog (a ``utime`` gap above ``watchdog_utime_gap_s``; no status for
  ``watchdog_timeout_s`` of wall clock), joint limits (closer than
  ``joint_limit_margin_rad``), workspace (the task point beyond ``workspace_radius_m`` of
  the first measured one), task error beyond ``max_task_error_m``, Ctrl-C, the end of
  ``duration_s``. A stop prints one line naming its cause, then answers statuses with the
  damping command ``-k_d qdot`` (plus the model's gravity torque when the robot does not
  compensate gravity) for ``stop_damping_s`` of robot time, then sends nothing.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, replace

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from safl.systems.config import Scenario
from safl.systems.panda_lcm import (
    ACCEPTING_MODES,
    PANDA_MESSAGE_JOINTS,
    REPORT_CHANNEL,
    REPORT_REQUEST_CHANNEL,
    BadStatus,
    BridgeTransport,
    Transport,
    WrongJointCount,
    make_command,
    parse_status,
)
from safl.systems.panda_station import PANDA_PERIOD_S, paused_gc
from safl.systems.robot_interface_config import damping_gains, torque_limits, validate_robot_interface

#: exit codes of a drive run (as the CLI's): done, stopped by a guard, bad input, Ctrl-C
EXIT_OK, EXIT_STOPPED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


class _Log:
    """Per-cycle arrays (the estimates as float32), doubled in size when full."""

    def __init__(self, widths: dict[str, int], chunk: int = 4096):
        self.widths, self.chunk, self.n = widths, chunk, 0
        self.data = {
            k: np.empty((chunk, w), dtype=np.float32 if k == "estimates" else float) for k, w in widths.items()
        }

    def append(self, **rows) -> None:
        if self.n == len(next(iter(self.data.values()))):  # doubled: amortized O(1) per row
            for k, a in self.data.items():
                self.data[k] = np.concatenate([a, np.empty_like(a)])
        for k, v in rows.items():
            self.data[k][self.n] = v
        self.n += 1

    def get(self, name: str) -> np.ndarray:
        return self.data[name][: self.n]


@dataclass
class Stop:
    """Why and when a drive run stopped."""

    cause: str
    code: int
    #: robot time of the stop [s] (``None``: before any status)
    t: float | None
    #: wall time from the last status' arrival to the stop decision [s] (watchdog stops)
    since_last_status_s: float | None = None


def drive_scenario(scenario: Scenario) -> Scenario:
    """``scenario`` as the drive runs it: sampled at the Panda's 1 ms, no computation delay
    inside the controller (the robot adds the cycle); refuses sim-to-real sensor models and
    another sampling period (one line naming the field)."""
    s = scenario.sim_to_real
    if s.any_sensor() or s.task_sensor:
        raise ValueError(
            "sim_to_real: encoder, velocity_estimator, torque_saturation and task_sensor are simulation models; "
            "on the robot interface the robot's own sensors and limits replace them (switch them off)"
        )
    if s.period_s not in (0.0, PANDA_PERIOD_S):
        raise ValueError(
            f"sim_to_real.period_s: the Panda's status arrives every {PANDA_PERIOD_S:g} s; expected 0 or "
            f"{PANDA_PERIOD_S:g}, got {s.period_s:g}"
        )
    if getattr(scenario.robot, "task", "position") != "position":
        raise ValueError(
            f"robot.task: safl drive runs the position task (the task point's path), got {scenario.robot.task!r}"
        )
    if scenario.engine != "drake":
        raise ValueError(f"engine: safl drive / station use the Drake plant, got {scenario.engine!r}")
    return replace(scenario, sim_to_real=replace(s, period_s=PANDA_PERIOD_S, delay_samples=0))


class PandaDrive:
    """The drive (module docstring): :meth:`on_status` answers one status; :func:`run_drive`
    is the blocking loop.

    Args:
        scenario: the scenario (robot ``panda``); see :func:`drive_scenario`.
        transport: the LCM transport (:mod:`safl.systems.panda_lcm`).
        duration_s: robot time to control [s] after the first status (default: the
            scenario's ``duration_s``).
        print_line: where the one-line stop causes go (default: stderr).
    """

    def __init__(self, scenario: Scenario, transport: Transport, duration_s: float | None = None, print_line=None):
        from safl.analysis.simulation import initial_state, initial_task_position, joint_limits, scenario_controller
        from safl.models.robot import add_robot
        from safl.systems.closed_loop import make_sampled
        from safl.systems.trajectories import make_trajectory

        self.scenario = sc = drive_scenario(scenario)
        self.cfg = cfg = sc.robot_interface
        self.transport = transport
        self.duration_s = float(sc.duration_s if duration_s is None else duration_s)
        self.print_line = print_line or (lambda s: print(s, file=sys.stderr, flush=True))
        self.plant = plant = MultibodyPlant(0.0)
        self.arm = arm = add_robot(plant, sc.robot.variant)
        plant.Finalize()
        names = [j.name() for j in arm.joints]
        missing = [nm for nm in names if nm not in PANDA_MESSAGE_JOINTS]
        if missing:
            raise ValueError(
                f"robot.variant: the Panda messages carry joints {', '.join(PANDA_MESSAGE_JOINTS)}; "
                f"{sc.robot.variant!r} drives {', '.join(missing)} that are not among them"
            )
        self.n = n = len(names)
        validate_robot_interface(cfg, n)
        #: message index of each controlled joint (joints mapped by name)
        self.index = np.array([PANDA_MESSAGE_JOINTS.index(nm) for nm in names])
        self.num_message_joints = len(PANDA_MESSAGE_JOINTS)
        self._ctx = plant.CreateDefaultContext()
        self._qi = np.array([j.position_start() for j in arm.joints])
        self._p_EP = np.asarray(arm.p_EP, float).reshape(3, 1)
        self._axes = list(arm.task_axes)
        self.q_lower, self.q_upper = joint_limits(arm)
        q0, _ = initial_state(sc, arm)
        # the controller ``safl simulate`` builds (its fuzzy sets placed on the scenario's path)
        reference = make_trajectory(sc.trajectory, x_start=initial_task_position(plant, arm, q0))
        continuous = scenario_controller(plant, arm, sc, reference)
        self.controller = ctrl = make_sampled(continuous, sc.sim_to_real)
        if not hasattr(ctrl, "state_layout"):
            raise ValueError(f"controller: {sc.controller!r} has no adaptive law to run on the robot interface")
        self._cc = ctrl.CreateDefaultContext()
        self._state_in = ctrl.get_input_port_estimated_state()
        self._desired_in = ctrl.get_input_port_desired_trajectory()
        L = ctrl.state_layout
        self._theta, self._tau, self._sigma = L.theta, L.tau_applied, L.sigma
        self.kd = damping_gains(cfg)
        self.tau_max = torque_limits(cfg)
        self._rate_step = PANDA_PERIOD_S * cfg.torque_rate_limit_Nm_s  # [N m] per cycle
        self.m = ctrl.num_task
        self._warm_up(np.concatenate([q0, np.zeros(n)]), reference)
        # per run
        self.trajectory = None
        self.utime0 = None
        self.last_utime = None
        self.last_status_wall = None
        self.x_start = None
        self.tau_last = np.zeros(n)
        self.stop: Stop | None = None
        self.stop_utime = None
        self.done = False
        self.not_accepting = False
        self.skipped = 0
        self.station_report = None
        rows = int(self.duration_s / PANDA_PERIOD_S) + 16  # preallocated: no copy while the robot runs
        self.log = _Log(
            {"t": 1, "q": n, "v": n, "tau": n, "tau_commanded": n, "x_d": 3 * self.m, "sigma": 1, "utime": 1}, rows
        )
        self.estimates = _Log({"estimates": ctrl.num_estimates}, rows)
        self.compute_us = _Log({"us": 1}, rows)
        self.latency_us = _Log({"us": 1}, rows)
        self.success_rate = _Log({"r": 1}, rows)
        self.wall_start = None
        transport.subscribe(cfg.status_channel, self.on_status)
        transport.subscribe(REPORT_CHANNEL, self._on_report)

    def _warm_up(self, x: np.ndarray, trajectory) -> None:
        """One update on a scratch context: the compiled kernels are loaded before the first status."""
        ctx = self.controller.CreateDefaultContext()
        self._state_in.FixValue(ctx, x)
        self._desired_in.FixValue(ctx, np.concatenate(trajectory.evaluate(0.0)))
        self.controller.EvalUniquePeriodicDiscreteUpdate(ctx)

    def _on_report(self, payload: bytes) -> None:
        import json

        try:
            self.station_report = json.loads(payload.decode())
        except ValueError:
            self.station_report = None

    # ------------------------------------------------------------------ geometry
    def task_position(self, q: np.ndarray) -> np.ndarray:
        """``x(q)`` [m] of the task point (``q`` in controller joint order)."""
        self.plant.SetPositions(self._ctx, self._positions(q))
        p = self.plant.CalcPointsPositions(self._ctx, self.arm.end_effector_frame, self._p_EP, self.plant.world_frame())
        return p[self._axes, 0]

    def _positions(self, q: np.ndarray) -> np.ndarray:
        out = np.zeros(self.plant.num_positions())
        out[self._qi] = q
        return out

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """The model's gravity-holding torque ``g(q)`` [N m] (controller joint order)."""
        self.plant.SetPositions(self._ctx, self._positions(q))
        return -self.plant.CalcGravityGeneralizedForces(self._ctx)[self._qi]

    # ------------------------------------------------------------------ stops
    def request_stop(self, cause: str, code: int, since_last_status_s: float | None = None) -> None:
        """Starts a stop (one line naming ``cause``); the first cause wins."""
        if self.stop is not None:
            return
        t = None if self.last_utime is None else (self.last_utime - self.utime0) * 1e-6
        self.stop = Stop(cause, code, t, since_last_status_s)
        self.stop_utime = self.last_utime
        where = "" if t is None else f" at t = {t:.3f} s"
        tail = "" if code == EXIT_OK else "; damping -k_d qdot, then silence"
        if code == EXIT_BAD_INPUT or self.last_utime is None:
            tail = "; nothing commanded"
        self.print_line(f"safl drive: stop{where}: {cause}{tail}")
        if code == EXIT_BAD_INPUT or self.last_utime is None:
            self.done = True

    def check_watchdog(self) -> None:
        """The wall-clock watchdog: a stop when no status arrived for ``watchdog_timeout_s``."""
        if self.last_status_wall is None or self.done:
            return
        gap = time.perf_counter() - self.last_status_wall
        if gap > self.cfg.watchdog_timeout_s:
            if self.stop is None:
                self.request_stop(
                    f"watchdog: no status for {gap * 1e3:.0f} ms (> watchdog_timeout_s = "
                    f"{self.cfg.watchdog_timeout_s * 1e3:g} ms)",
                    EXIT_STOPPED,
                    since_last_status_s=gap,
                )
            self.done = True  # nobody to answer: silence

    # ------------------------------------------------------------------ one status
    def on_status(self, payload: bytes) -> None:
        """Answers one status (module docstring)."""
        arrival = time.perf_counter()
        if self.done:
            return
        try:
            s = parse_status(payload, self.num_message_joints)
        except WrongJointCount as err:
            self.request_stop(
                f"{err}; the joints are mapped by name to {self.num_message_joints} joints", EXIT_BAD_INPUT
            )
            return
        except BadStatus as err:
            self.request_stop(f"status refused: {err}", EXIT_STOPPED)
            return
        if self.last_utime is not None and s.utime <= self.last_utime:
            self.skipped += 1  # not newer (a duplicate or out of order): not integrated
            return
        cfg = self.cfg
        if self.last_utime is not None and (s.utime - self.last_utime) * 1e-6 > cfg.watchdog_utime_gap_s:
            gap = (s.utime - self.last_utime) * 1e-6
            self.request_stop(
                f"watchdog: status utime jumped {gap * 1e3:.1f} ms (> watchdog_utime_gap_s = "
                f"{cfg.watchdog_utime_gap_s * 1e3:g} ms)",
                EXIT_STOPPED,
            )
        if self.utime0 is None:
            self.utime0 = s.utime
            self.wall_start = arrival
        self.last_utime, self.last_status_wall = s.utime, arrival
        q = np.asarray(s.joint_position, dtype=float)[self.index]
        v = np.asarray(s.joint_velocity, dtype=float)[self.index]
        if s.robot_mode not in ACCEPTING_MODES:
            if not self.not_accepting:
                self.print_line(f"safl drive: robot_mode = {s.robot_mode} does not accept commands; waiting")
            self.not_accepting = True
            return
        self.not_accepting = False
        if self.stop is not None:
            self._answer_stopping(s.utime, q, v, arrival)
            return
        t = (s.utime - self.utime0) * 1e-6
        if t >= self.duration_s:
            self.request_stop(f"duration reached ({self.duration_s:g} s)", EXIT_OK)
            self._answer_stopping(s.utime, q, v, arrival)
            return
        x = self.task_position(q)
        if self.trajectory is None:  # the path starts from the first measured pose
            from safl.systems.trajectories import make_trajectory

            self.x_start = x
            self.trajectory = make_trajectory(self.scenario.trajectory, x_start=x)
        cause = self._guards(q, x, t)
        if cause is not None:
            self.request_stop(cause, EXIT_STOPPED)
            self._answer_stopping(s.utime, q, v, arrival)
            return
        c0 = time.perf_counter()
        desired = np.concatenate(self.trajectory.evaluate(t))
        tau_c, state = self.step_controller(t, np.concatenate([q, v]), desired)
        c1 = time.perf_counter()
        e = desired[: self.m] - x
        if not float(e @ e) <= self.scenario.max_task_error_m**2:
            self.request_stop(
                f"task error |e| = {np.sqrt(e @ e):.3g} m exceeded max_task_error_m = "
                f"{self.scenario.max_task_error_m:g} m",
                EXIT_STOPPED,
            )
            self._answer_stopping(s.utime, q, v, arrival)
            return
        tau = self.limit(tau_c)
        self.send(s.utime, tau)
        self.latency_us.append(us=(time.perf_counter() - arrival) * 1e6)
        self.compute_us.append(us=(c1 - c0) * 1e6)
        self.success_rate.append(r=s.control_command_success_rate)
        self.log.append(
            t=t, q=q, v=v, tau=tau, tau_commanded=tau_c, x_d=desired, sigma=state[self._sigma], utime=s.utime
        )
        self.estimates.append(estimates=state[self._theta])

    def step_controller(self, t: float, x: np.ndarray, desired: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One periodic update of the sampled controller at robot time ``t``: returns the
        torque to apply now (``delay_samples = 0``) and the controller's new discrete state."""
        ctx = self._cc
        ctx.SetTime(t)
        self._state_in.FixValue(ctx, x)
        self._desired_in.FixValue(ctx, desired)
        ds = self.controller.EvalUniquePeriodicDiscreteUpdate(ctx)  # the periodic event simulate runs
        ctx.SetDiscreteState(ds)
        state = ctx.get_discrete_state(0).get_value()  # the first group: [theta; tau_applied; ...] (systems/sampled.py)
        return np.array(state[self._tau]), state

    def limit(self, tau: np.ndarray) -> np.ndarray:
        """``tau`` clipped to ``torque_limits_Nm``, then rate limited against the last command."""
        tau = np.minimum(np.maximum(tau, -self.tau_max), self.tau_max)
        step = self._rate_step
        return self.tau_last + np.minimum(np.maximum(tau - self.tau_last, -step), step)

    def send(self, utime: int, tau: np.ndarray) -> None:
        """Publishes the command answering the status of ``utime`` (message joint order)."""
        out = np.zeros(self.num_message_joints)
        out[self.index] = tau
        self.transport.publish(self.cfg.command_channel, make_command(utime, out))
        self.tau_last = tau

    def _guards(self, q: np.ndarray, x: np.ndarray, t: float) -> str | None:
        cfg = self.cfg
        margin = np.minimum(q - self.q_lower, self.q_upper - q)
        i = int(margin.argmin())
        if margin[i] < cfg.joint_limit_margin_rad:
            return (
                f"joint limit: {self.arm.joints[i].name()} at {q[i]:.4f} rad is {margin[i]:.4f} rad from its limit "
                f"[{self.q_lower[i]:.4f}, {self.q_upper[i]:.4f}] (< joint_limit_margin_rad = "
                f"{cfg.joint_limit_margin_rad:g})"
            )
        dx = x - self.x_start
        d = math.sqrt(float(dx @ dx))
        if d > cfg.workspace_radius_m:
            return (
                f"workspace: the task point is {d:.3f} m from the first measured one "
                f"(> workspace_radius_m = {cfg.workspace_radius_m:g} m)"
            )
        return None

    def _answer_stopping(self, utime: int, q: np.ndarray, v: np.ndarray, arrival: float) -> None:
        if (utime - self.stop_utime) * 1e-6 >= self.cfg.stop_damping_s:
            self.done = True  # silence: the robot's brakes and its own controller take over
            return
        tau = -self.kd * v
        if not self.cfg.robot_gravity_compensation:
            tau = tau + self.gravity(q)
        tau = np.clip(tau, -self.tau_max, self.tau_max)
        self.send(utime, tau)


def run_drive(drive: PandaDrive, *, report_timeout_s: float = 0.5) -> Stop:
    """Blocks on the statuses until the drive is done (the end of its duration, a stop, no
    status at all for ``first_status_timeout_s``); a Ctrl-C starts a stop (cause
    ``interrupted``, exit 130). Then asks the station for its report (its counts; waits up
    to ``report_timeout_s``). Returns the stop."""
    with paused_gc():
        return _run_drive(drive, report_timeout_s)


def _run_drive(drive: PandaDrive, report_timeout_s: float) -> Stop:
    tr, cfg = drive.transport, drive.cfg
    started = time.perf_counter()
    while not drive.done:
        try:
            if isinstance(tr, BridgeTransport) and drive.last_utime is None:
                tr.register()
            wait = cfg.watchdog_timeout_s if drive.last_status_wall is None else cfg.watchdog_timeout_s / 5
            tr.handle(wait)
            drive.check_watchdog()
            if drive.last_utime is None and time.perf_counter() - started > cfg.first_status_timeout_s:
                drive.request_stop(
                    f"no status on {cfg.status_channel!r} within first_status_timeout_s = "
                    f"{cfg.first_status_timeout_s:g} s",
                    EXIT_STOPPED,
                )
        except KeyboardInterrupt:
            if drive.stop is not None:  # a second Ctrl-C: leave now
                drive.done = True
                break
            drive.request_stop("interrupted (Ctrl-C)", EXIT_INTERRUPTED)
    if drive.last_utime is not None:
        tr.publish(REPORT_REQUEST_CHANNEL, b"")
        until = time.perf_counter() + report_timeout_s
        while drive.station_report is None and time.perf_counter() < until:
            tr.handle(0.01)
    return drive.stop
