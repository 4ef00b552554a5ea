"""The scenario's controller behind Drake's LCM Panda interface (``safl drive``), with its safety layer.

The controller is the scenario's sampled controller (:class:`~safl.systems.control.sampled.SampledTaskSpaceController`
at ``period_s = 1 ms``, what ``safl simulate`` runs with ``sim_to_real.period_s = 1e-3``),
with ``delay_samples = 0``: the one-cycle delay is the robot's (the command answering
status ``k`` is applied from ``t_{k+1}``; :mod:`safl.systems.robot_interface.station`). It is stepped
by each arriving status, on the robot's clock: ``t = (utime - utime_0)`` of the first
status; per status one periodic update of the controller's own context (the same event
``safl simulate`` runs, the compiled Euler step of :mod:`safl.systems.control.plans` when the law
has one), the inputs fixed to the status' ``[q; qdot]`` and the desired trajectory at ``t``.
The trajectory starts from the first measured pose (its smooth start blends from there).
Every command carries the ``utime`` of the status it answers.

The newest status: the transport hands the drive every status it received (:meth:`PandaDrive.receive`);
after each batch (a drain hook of the transport) the drive answers only the newest and counts
the older ones it skipped (``skipped_statuses`` in the metrics, with those refused for not being
newer). The controller then advances by the robot time elapsed since the status it answered
before, ``(utime - utime_last) * 1e-6`` s (one period when none was skipped; one period also
for the first status and after a status it did not step on, e.g. a robot mode that accepts no
commands): the explicit Euler step of the adaptation over that interval
(:meth:`~safl.systems.control.sampled.SampledTaskSpaceController.compiled_update`).

The lean cycle (default; ``lean=False`` runs the cycle before it, the reference of the tests and
of ``benchmarks/drive_cycle.py``): per status, decode from the bytes
(:mod:`safl.systems.robot_interface.wire`, compiled), the desired sample, one compiled task error
of the controller's chain (:mod:`safl.systems.control.kernels.kinematics` / ``pose``) that gives
the task point for the guards and ``e`` for after the update, the guards' check compiled, the
compiled controller update on the drive's own state, the premises' array checks, ``|e|^2`` and
the torque limits in one compiled pass (:func:`finish_cycle`), the command encoded into a
preformatted buffer. The desired sample of the next status (``utime`` one period on) is
computed after the command is sent (outside the timed cycle, while the robot moves); a status
at another ``utime`` computes its own. (The first status, and streamed targets, take the task
point from the compiled forward kinematics before the desired sample.) Both
cycles answer every status with the same bytes (tests/test_robot_lean.py) and write their log
rows into the same preallocated arrays, after the command (outside the timed cycle).

Safety layer (``robot_interface`` fields of the scenario, :mod:`safl.systems.robot_interface.config`):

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
from dataclasses import dataclass

import numpy as np
from drake import lcmt_panda_status
from safl.systems.control.feedback_gain import gain_diagonal
from safl.systems.control.kernels import jit
from safl.systems.control.kernels.kinematics import chain_kinematics, chain_task_error
from safl.systems.control.kernels.pose import chain_pose_kinematics, pose_task_error
from safl.systems.control.plans import STATUS_OK
from safl.systems.monitors.premises import PremiseMonitor, premise_arrays
from safl.systems.robot_interface.config import damping_gains, torque_limits, validate_robot_interface
from safl.systems.robot_interface.lcm import (
    PANDA_PERIOD_S,
    REPORT_CHANNEL,
    BadStatus,
    Transport,
    WrongJointCount,
    channels,
    message_set,
)
from safl.systems.robot_interface.realtime import limit_rate
from safl.systems.robot_interface.wire import lean_codec

from safl.exit_codes import EXIT_BAD_INPUT, EXIT_OK
from safl.exit_codes import EXIT_FAILED as EXIT_STOPPED

#: the names of ``lcmt_panda_status.robot_mode`` values
MODE_NAMES = {getattr(lcmt_panda_status, k): k for k in dir(lcmt_panda_status) if k.startswith("k")}
#: the stages of one answered status, in order (``PandaDrive.stage_us``)
STAGES = ("decode", "guards", "controller", "send")


class _Log:
    """Per-cycle arrays (the estimates as float32), doubled in size when full."""

    def __init__(self, widths: dict[str, int], chunk: int = 4096):
        self.widths, self.chunk, self.n = widths, chunk, 0
        self.data = {
            k: np.empty((chunk, w), dtype=np.float32 if k == "estimates" else float) for k, w in widths.items()
        }

    def get(self, name: str) -> np.ndarray:
        return self.data[name][: self.n]

    def row(self) -> int:
        """The index of a new row (the arrays doubled when full: amortized O(1) per row); the
        caller writes ``data[name][row]`` itself (no keyword dictionary per cycle)."""
        if self.n == len(next(iter(self.data.values()))):
            for k, a in self.data.items():
                self.data[k] = np.concatenate([a, np.empty_like(a)])
        self.n += 1
        return self.n - 1


@jit
def guards_clear(q, lower, upper, margin, x, x_start, radius):
    """``True`` when no guard of :meth:`PandaDrive._guards` can fire: every joint more than
    ``margin`` (+ 1e-12 rad) inside its limits and ``x`` closer to ``x_start`` than ``radius``
    (- a relative 1e-9): the lean cycle's check; otherwise ``_guards`` decides and words the stop."""
    for i in range(q.shape[0]):
        if q[i] - lower[i] < margin + 1e-12 or upper[i] - q[i] < margin + 1e-12:
            return False
    d2 = 0.0
    for i in range(x.shape[0]):
        d = x[i] - x_start[i]
        d2 += d * d
    return d2 < radius * radius * (1.0 - 1e-9)


@jit
def clip_and_limit_rate(tau, lower, upper, step, tau_last, out):
    """The lean cycle's :meth:`PandaDrive.limit` in one pass: ``tau`` clipped to ``[lower,
    upper]`` [N m], then moved at most ``step`` [N m] from ``tau_last`` (libfranka's ``limitRate``,
    :func:`~safl.systems.robot_interface.realtime.limit_rate`), into ``out``. The comparisons are
    numpy's ``maximum``/``minimum`` (the first operand kept when equal or NaN, the second when it
    is NaN): the same floats as the numpy route (tests/test_robot_lean.py)."""
    neg = -step
    for i in range(tau.shape[0]):
        a, b = tau[i], lower[i]
        a = a if (a >= b or a != a) else b  # np.maximum(tau, -tau_max)
        b = upper[i]
        a = a if (a <= b or a != a) else b  # np.minimum(., tau_max)
        last = tau_last[i]
        d = a - last
        d = d if (d >= neg or d != d) else neg  # np.maximum(y - y_last, -step)
        d = d if (d <= step or d != d) else step  # np.minimum(., step)
        out[i] = last + d
    return out


@jit
def finish_cycle(state, theta_end, tau_start, r_start, n, e, tau_max, neg_tau_max, lower, upper, step, tau_last, out):
    """The lean cycle after the controller's update in one compiled pass, on its new state
    (the layout of :class:`~safl.systems.control.plans.SampledLayout`: the estimates
    ``state[:theta_end]``, the command ``tau_c = state[tau_start:tau_start + n]``, ``r`` at
    ``r_start``): writes ``out = [tau (n); |e|^2; |z|]``, ``tau`` the command after
    :func:`clip_and_limit_rate`, ``|z|`` of :func:`~safl.systems.monitors.premises.premise_arrays`;
    returns that function's mask (saturation, projection)."""
    tau_c = state[tau_start : tau_start + n]
    mask, z = premise_arrays(tau_c, tau_max, state[:theta_end], lower, upper, e, state[r_start : r_start + n])
    clip_and_limit_rate(tau_c, neg_tau_max, tau_max, step, tau_last, out)
    ee = 0.0
    for i in range(e.shape[0]):
        ee += e[i] * e[i]
    out[n] = ee
    out[n + 1] = z
    return mask


@dataclass
class Stop:
    """Why and when a drive run stopped."""

    cause: str
    code: int
    #: robot time of the stop [s] (``None``: before any status)
    t: float | None
    #: wall time from the last status' arrival to the stop decision [s] (watchdog stops)
    since_last_status_s: float | None = None


def interface_messages(cfg, names):
    """The message set of ``robot_interface`` for an arm driving the joints ``names`` (in order),
    with ``joint_names`` checked against them (one line naming the field)."""
    if len(cfg.joint_names) and list(cfg.joint_names) != list(names):
        raise ValueError(
            f"robot_interface.joint_names: the message order must be the arm's driven joints, base to tip "
            f"({', '.join(names)}), got {list(cfg.joint_names)}"
        )
    return message_set(cfg.messages, tuple(names))


def urdf_effort_limits(arm, field: str) -> np.ndarray:
    """The effort limits of ``arm``'s driven joints from its model file [N m]; one line naming
    ``field`` when the file gives none (a positive finite limit per joint is needed)."""
    limits = np.asarray(getattr(arm, "effort_limits", np.zeros(0)), dtype=float)
    if limits.shape != (len(arm.joints),) or not np.all(np.isfinite(limits) & (limits > 0)):
        raise ValueError(f"{field}: the arm's file gives no effort limit for every joint; give one per joint [N m]")
    return limits


class PandaDrive:
    """The drive (module docstring): :meth:`on_status` answers one status; the blocking loop is
    ``safl.robot_runs.run_drive``.

    Args:
        side: the built controller side (``safl.models.assembly.controller_side.ControllerSide``:
            ``plant``, ``arm``, the sampled ``controller`` at the Panda's period with no delay,
            the reference ``trajectory``, ``q0``, ``trajectory_at(q)``,
            ``max_task_error_m``).
        interface: the ``robot_interface`` config (:mod:`safl.systems.robot_interface.config`).
        transport: the LCM transport (:mod:`safl.systems.robot_interface.lcm`).
        duration_s: robot time to control [s] after the first status.
        print_line: where the one-line stop causes go (default: stderr).
        lean: the lean cycle (module docstring); ``False``: the cycle before it (lcm message
            objects, Drake's kinematics for the guards, the controller's periodic event).
    """

    def __init__(self, side, interface, transport: Transport, duration_s: float, print_line=None, lean: bool = True):
        self.side = side
        self.scenario = getattr(side, "scenario", None)
        self.cfg = cfg = interface
        self.transport = transport
        self.duration_s = float(duration_s)
        self.print_line = print_line or (lambda s: print(s, file=sys.stderr, flush=True))
        self.plant = plant = side.plant
        self.arm = arm = side.arm
        names = [j.name() for j in arm.joints]
        self.n = n = len(names)
        validate_robot_interface(cfg, n)
        #: the message set (the Panda's, or Drake's iiwa messages for any arm)
        self.messages = messages = interface_messages(cfg, names)
        self._status_channel, self._command_channel = channels(cfg, messages)
        #: message index of each controlled joint (joints mapped by name)
        self.index = np.array([messages.joints.index(nm) for nm in names])
        self.num_message_joints = len(messages.joints)
        self._ctx = plant.CreateDefaultContext()
        self._qi = np.array([j.position_start() for j in arm.joints])
        self._vi = np.array([j.velocity_start() for j in arm.joints])
        self._p_EP = np.asarray(arm.p_EP, float).reshape(3, 1)
        self._axes = list(arm.task_axes)
        self.q_lower = np.array([j.position_lower_limits()[0] for j in arm.joints])
        self.q_upper = np.array([j.position_upper_limits()[0] for j in arm.joints])
        self.controller = ctrl = side.controller
        if not hasattr(ctrl, "state_layout"):
            raise ValueError(f"controller: {ctrl.get_name()!r} has no adaptive law to run on the robot interface")
        self._cc = ctrl.CreateDefaultContext()
        #: the lean route: the compiled update on the drive's own state (None: the event only)
        self._update = ctrl.compiled_update() if lean and hasattr(ctrl, "compiled_update") else None
        self.lean = bool(lean)
        self._state = np.array(self._cc.get_discrete_state(0).get_value(), dtype=float)
        self._next = np.empty_like(self._state)
        self._state_in = ctrl.get_input_port_estimated_state()
        self._desired_in = ctrl.get_input_port_desired_trajectory()
        L = ctrl.state_layout
        self._theta, self._tau, self._sigma, self._r = L.theta, L.tau_applied, L.sigma, L.r
        if messages.name == "panda":
            self.kd, self.tau_max = damping_gains(cfg), torque_limits(cfg)
        else:  # any arm: its URDF's effort limits, the controller's own K_r as the stop's damping
            self.kd = damping_gains(cfg, default=gain_diagonal(side.scenario.gains.K_r, arm.num_joints))
            self.tau_max = torque_limits(cfg, default=urdf_effort_limits(arm, "robot_interface.torque_limits_Nm"))
        self._neg_tau_max = -self.tau_max
        bounds = ctrl.estimate_bounds()
        #: the proof's premises, cycle by cycle (systems/monitors/premises.py)
        self.monitor = PremiseMonitor(
            self.tau_max,
            None if bounds is None else bounds.lower,
            None if bounds is None else bounds.upper,
            side.min_sigma_J,
            cfg.certified_radius_m,
            cfg.certified_after_s,
            cfg.monitor_stop_after_s,
        )
        self._rate_step = PANDA_PERIOD_S * cfg.torque_rate_limit_Nm_s  # [N m] per cycle
        self.m = ctrl.num_task
        self._kin = ctrl.kinematics  # the controller's own (e, and the pose's reduction)
        self._pose = side.scenario.robot.task == "pose"
        self.desired_size = ctrl.get_input_port_desired_trajectory().size()
        self._set_up_lean(lean)
        self._warm_up(np.concatenate([side.q0, np.zeros(n)]), side.trajectory)
        #: streamed targets (systems/robot_interface/targets.py:TargetSource) replacing the trajectory, or None
        self.targets = None
        # per run
        self.trajectory = None
        self.utime0 = None
        self.last_utime = None
        self.last_status_wall = None
        self.x_start = None
        self.tau_last = np.zeros(n)
        self.stop: Stop | None = None
        self.stop_utime = None
        self._step_utime = None  # utime of the status the controller last stepped on
        self.done = False
        self.not_accepting = False
        #: statuses not answered: not newer than the last answered one (duplicates, out of order)
        self.skipped = 0
        #: statuses not answered: an older one of a batch the transport delivered (the newest answered)
        self.skipped_queued = 0
        self._pending: bytes | None = None
        self.station_report = None
        rows = int(self.duration_s / PANDA_PERIOD_S) + 16  # preallocated: no copy while the robot runs
        self.log = _Log(
            {
                "t": 1,
                "q": n,
                "v": n,
                "tau": n,
                "tau_commanded": n,
                "x_d": self.desired_size,
                "sigma": 1,
                "utime": 1,
                "z": 1,  # |[e; r]| [m, rad/s]
                "premises": 1,  # the monitor's mask of failed premises
            },
            rows,
        )
        self.estimates = _Log({"estimates": ctrl.num_estimates}, rows)
        self.compute_us = _Log({"us": 1}, rows)
        self.latency_us = _Log({"us": 1}, rows)
        #: per answered status, the stages of the cycle [us]: decode (parse, checks, joint
        #: mapping), guards (the lean cycle: the desired sample, prefetched or computed, and the
        #: task error, which gives the task point; else the forward kinematics; then limits and
        #: workspace), controller (the controller's update; the desired sample when not sampled
        #: above), send (task error, premises, limits, encode, publish)
        self.stage_us = _Log({name: 1 for name in STAGES}, rows)
        self.success_rate = _Log({"r": 1}, rows)
        self.wall_start = None
        if hasattr(transport, "add_drain_hook"):  # the newest of each batch (module docstring)
            transport.subscribe(self._status_channel, self.receive)
            transport.add_drain_hook(self.answer_newest)
        else:  # a transport without batches: each status in order
            transport.subscribe(self._status_channel, self.on_status)
        transport.subscribe(REPORT_CHANNEL, self._on_report)

    def _set_up_lean(self, lean: bool) -> None:
        """The lean cycle's codec, packed chain and buffers (``lean=False``: none)."""
        self._decoder = self._encoder = self._chain = self._finish = None
        #: the utime whose desired sample :attr:`_desired_next` holds (the lean cycle's prefetch)
        self._prefetched_utime = None
        self._period_us = round(self.controller.period_s * 1e6)
        if not lean:
            return
        self._decoder, self._encoder = lean_codec(self.messages, self.index)
        kin = self._kin
        n = self.n
        self._chain = kin.pose_chain_arrays() if self._pose else kin.chain_arrays()
        if self._chain is not None and self.plant.num_positions() != n:
            self._chain = None  # the controller's state is [q; v] of the driven joints only
        self._fk = (np.empty(3), np.empty(4), np.empty(6), np.empty((6, n)), np.empty(n), np.empty(n))
        if not self._pose and self._chain is not None:
            m = int(self._chain[0][1])
            self._fk = (np.empty(m), np.empty(m), np.empty((m, n)), np.empty(n), np.empty(n))
        self._e_buf = np.empty(12)
        L, mon = self.controller.state_layout, self.monitor
        # (finish_cycle's layout and bounds; the torque command is the state's own tau_applied)
        self._finish = (L.theta.stop, L.tau_applied.start, L.r.start, mon._lower, mon._upper)
        self._desired_buf = np.empty(self._desired_in.size())
        self._desired_next = np.empty(self._desired_in.size())
        self._command_buf = np.zeros(self.num_message_joints)

    def receive(self, payload: bytes) -> None:
        """A status from the transport: kept as the newest of the batch (the one it replaces
        counts in :attr:`skipped_queued`); :meth:`answer_newest` answers it."""
        if self._pending is not None:
            self.skipped_queued += 1
        self._pending = payload

    def answer_newest(self) -> None:
        """Answers the newest status received since the last call (the transport's drain hook)."""
        payload, self._pending = self._pending, None
        if payload is not None:
            self.on_status(payload)

    @property
    def skipped_statuses(self) -> int:
        """Statuses not answered: older ones of a batch and those not newer than the last answered."""
        return self.skipped + self.skipped_queued

    def _warm_up(self, x: np.ndarray, trajectory) -> None:
        """One update on a scratch context (and of the lean route on scratch arrays): the
        compiled kernels are loaded before the first status."""
        ctx = self.controller.CreateDefaultContext()
        desired = np.concatenate(trajectory.evaluate(0.0))
        self._state_in.FixValue(ctx, x)
        self._desired_in.FixValue(ctx, desired)
        self.controller.EvalUniquePeriodicDiscreteUpdate(ctx)
        if self._update is not None:
            self._update(self._state.copy(), x, desired, np.empty_like(self._state), self.controller.period_s)
        if self.lean:
            if hasattr(trajectory, "evaluate_into"):  # (the compiled float path of the desired sample)
                trajectory.evaluate_into(0.0, np.empty(desired.size))
            guards_clear(x[: self.n], self.q_lower, self.q_upper, 0.0, self.q_lower, self.q_lower, 1.0)
            z = np.zeros(self.n)
            clip_and_limit_rate(z, self._neg_tau_max, self.tau_max, self._rate_step, z, np.empty(self.n))
            finish_cycle(
                self._state, *self._finish[:3], self.n, np.zeros(self.m), self.tau_max, self._neg_tau_max,
                *self._finish[3:], self._rate_step, z, np.empty(self.n + 2),
            )  # fmt: skip
        if self._chain is not None:
            self._forward_kinematics(x)
            (pose_task_error if self._pose else chain_task_error)(x, desired, *self._chain, self._e_buf)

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

    def _forward_kinematics(self, x: np.ndarray) -> np.ndarray:
        """``x(q)`` [m] of the task point by the compiled kinematics of the controller's chain at
        the plant state ``x = [q; v]`` (the lean cycle's :meth:`task_position`)."""
        ci, cf = self._chain
        if self._pose:
            chain_pose_kinematics(x, ci, cf, *self._fk)
            return self._fk[0][self._axes]
        chain_kinematics(x, ci, cf, *self._fk)
        return self._fk[0].copy()

    def task_error(self, q: np.ndarray, v: np.ndarray, desired: np.ndarray) -> np.ndarray:
        """``e`` of the controller's law at the measured ``q``, ``v`` and ``desired`` (the
        controller's own kinematics: ``x_d - x``, or on a pose task ``[p_d - p; L eps_e]``), shape ``(m,)``."""
        state = np.zeros(self.plant.num_multibody_states())
        state[self._qi] = q
        state[self.plant.num_positions() + self._vi] = v
        meas, reduced = self._kin.reduce(self._kin.measure(state), desired)
        return reduced[: self.m] - meas.x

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

    def _robot_stopped(self, mode: int) -> None:
        """The status left ``kMove`` after commands went out (libfranka's reflex, e.g. after
        20 consecutive stale cycles: the station's ``station_max_stale_cycles``): the robot
        accepts no command and damps itself; one line (none during a stop of the drive's own), then silence."""
        self.done = True
        if self.stop is not None:
            return
        t = (self.last_utime - self.utime0) * 1e-6
        cause = f"the robot stopped: robot_mode = {mode} ({MODE_NAMES.get(mode, '?')}) does not accept commands"
        self.stop = Stop(cause, EXIT_STOPPED, t)
        self.stop_utime = self.last_utime
        self.print_line(f"safl drive: stop at t = {t:.3f} s: {cause}; the robot damps, silence")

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
            if self._decoder is not None:  # the lean cycle: from the bytes
                utime, xs, mode, rate = self._decoder.decode(payload)
                if xs is None:  # not a plain status: the full parser's (checked) message object
                    utime, xs, mode, rate = self._fields(utime)
            else:
                utime, xs, mode, rate = self._fields(self.messages.parse_status(payload, self.num_message_joints))
        except WrongJointCount as err:
            self.request_stop(
                f"{err}; the joints are mapped by name to {self.num_message_joints} joints", EXIT_BAD_INPUT
            )
            return
        except BadStatus as err:
            self.request_stop(f"status refused: {err}", EXIT_STOPPED)
            return
        previous = self.last_utime
        if previous is not None and utime <= previous:
            self.skipped += 1  # not newer (a duplicate or out of order): not integrated
            return
        cfg = self.cfg
        if previous is not None and (utime - previous) * 1e-6 > cfg.watchdog_utime_gap_s:
            gap = (utime - previous) * 1e-6
            self.request_stop(
                f"watchdog: status utime jumped {gap * 1e3:.1f} ms (> watchdog_utime_gap_s = "
                f"{cfg.watchdog_utime_gap_s * 1e3:g} ms)",
                EXIT_STOPPED,
            )
        if self.utime0 is None:
            self.utime0 = utime
            self.wall_start = arrival
        self.last_utime, self.last_status_wall = utime, arrival
        n = self.n
        q, v = xs[:n], xs[n:]
        if mode is not None:
            if self.log.n:  # the robot stopped under the running controller (a reflex)
                self._robot_stopped(mode)
                return
            if not self.not_accepting:
                self.print_line(f"safl drive: robot_mode = {mode} does not accept commands; waiting")
            self.not_accepting = True
            return
        self.not_accepting = False
        if self.stop is not None:
            self._answer_stopping(utime, q, v, arrival)
            return
        t = (utime - self.utime0) * 1e-6
        if t >= self.duration_s:
            self.request_stop(f"duration reached ({self.duration_s:g} s)", EXIT_OK)
            self._answer_stopping(utime, q, v, arrival)
            return
        # the controller's step: the robot time since the status it answered before (module docstring)
        dt = self.controller.period_s
        if previous is not None and previous == self._step_utime:
            dt = (utime - previous) * 1e-6
        g0 = time.perf_counter()
        # the lean cycle on its own path: the desired sample first, then one compiled task error
        # gives e (after the update) and the task point x (for the guards): no forward kinematics
        front = self.lean and self._chain is not None and self.targets is None and self.trajectory is not None
        if front:
            desired = self._desired_sample(utime, t)
            (pose_task_error if self._pose else chain_task_error)(xs, desired, *self._chain, self._e_buf)
            m = 6 if self._pose else self.m
            e, x = self._e_buf[:m], self._e_buf[m : m + 3][self._axes] if self._pose else self._e_buf[m : 2 * m]
        else:
            x = self._forward_kinematics(xs) if self._chain is not None else self.task_position(q)
        if self.trajectory is None:  # the path starts from the first measured pose
            self.x_start = x
            self.trajectory = self.side.trajectory_at(q) if self.targets is None else self.targets
        cfg_margin, cfg_radius = cfg.joint_limit_margin_rad, cfg.workspace_radius_m
        if self.lean and guards_clear(q, self.q_lower, self.q_upper, cfg_margin, x, self.x_start, cfg_radius):
            cause = None  # (the compiled check: no guard is near)
        else:
            cause = self._guards(q, x, t)
        if cause is not None:
            self.request_stop(cause, EXIT_STOPPED)
            self._answer_stopping(utime, q, v, arrival)
            return
        c0 = time.perf_counter()
        if not front:  # (the front path sampled it above)
            if self.targets is None and self.lean:  # in floats into the drive's buffer (the same values)
                desired = self._desired_sample(utime, t)
            elif self.targets is None:
                desired = np.concatenate(self.trajectory.evaluate(t))
            else:  # streamed targets, interpolated; their expiry ends in the damped stop
                desired = np.concatenate(self.targets.evaluate(t, q))
                if self.targets.stop_cause is not None:
                    self.request_stop(self.targets.stop_cause, EXIT_STOPPED)
                    self._answer_stopping(utime, q, v, arrival)
                    return
        tau_c, state = self.step_controller(t, xs, desired, dt)
        self._step_utime = utime
        c1 = time.perf_counter()
        if not front:  # (the front path has e from its task error above)
            if self._pose and self._chain is not None:
                pose_task_error(xs, desired, *self._chain, self._e_buf)
                e = self._e_buf[:6]
            elif self._pose:
                e = self.task_error(q, v, desired)
            else:
                e = desired[: self.m] - x
        if self._finish is not None:  # the premises' arrays, |e|^2 and the limits in one compiled pass
            theta_end, tau_start, r_start, lower, upper = self._finish
            post = np.empty(n + 2)
            mask = finish_cycle(
                state, theta_end, tau_start, r_start, n, e, self.tau_max, self._neg_tau_max, lower, upper,
                self._rate_step, self.tau_last, post,
            )  # fmt: skip
            ee, tau = post[n], post[:n]
        else:
            ee = float(e @ e)
        if not ee <= self.side.max_task_error_m**2:  # the whole e, as safl simulate's guard
            self.request_stop(
                f"task error |e| = {math.sqrt(ee):.3g} m exceeded max_task_error_m = {self.side.max_task_error_m:g} m",
                EXIT_STOPPED,
            )
            self._answer_stopping(utime, q, v, arrival)
            return
        if self._finish is not None:
            premises = self.monitor.account(t, mask, state[self._sigma], post[n + 1])
        else:
            premises = self.monitor.check(t, tau_c, state[self._theta], state[self._sigma], e, state[self._r])
        cause = self.monitor.stop_cause(t, premises) if premises else None
        if cause is not None:
            self.request_stop(cause, EXIT_STOPPED)
            self._answer_stopping(utime, q, v, arrival)
            return
        if self._finish is None:
            tau = self.limit(tau_c)
        self.send(utime, tau)
        done = time.perf_counter()
        # the rows written into the preallocated arrays (after the command: outside the timed cycle)
        k = self.stage_us.row()
        st = self.stage_us.data
        st["decode"][k] = (g0 - arrival) * 1e6
        st["guards"][k] = (c0 - g0) * 1e6
        st["controller"][k] = (c1 - c0) * 1e6
        st["send"][k] = (done - c1) * 1e6
        self.latency_us.data["us"][self.latency_us.row()] = (done - arrival) * 1e6
        self.compute_us.data["us"][self.compute_us.row()] = (c1 - c0) * 1e6
        self.success_rate.data["r"][self.success_rate.row()] = rate
        k = self.log.row()
        lg = self.log.data
        lg["t"][k] = t
        lg["q"][k] = q
        lg["v"][k] = v
        lg["tau"][k] = tau
        lg["tau_commanded"][k] = tau_c
        lg["x_d"][k] = desired
        lg["sigma"][k] = state[self._sigma]
        lg["utime"][k] = utime
        lg["z"][k] = self.monitor.last_z
        lg["premises"][k] = premises
        self.estimates.data["estimates"][self.estimates.row()] = state[self._theta]
        if self.targets is None and self.lean:  # the next status' desired sample, while the robot moves
            self._prefetched_utime = nxt = utime + self._period_us
            self.trajectory.evaluate_into((nxt - self.utime0) * 1e-6, self._desired_next)

    def _desired_sample(self, utime: int, t: float) -> np.ndarray:
        """The desired sample at robot time ``t`` of the status ``utime`` in the drive's buffer:
        the one computed after the previous command when it was for this ``utime``, else
        computed now (the trajectory's float path, the values of its ``evaluate``)."""
        if utime == self._prefetched_utime:
            desired, self._desired_next = self._desired_next, self._desired_buf
            self._desired_buf = desired
            return desired
        self.trajectory.evaluate_into(t, self._desired_buf)
        return self._desired_buf

    def _fields(self, s) -> tuple:
        """``(utime, [q; v] in controller joint order, mode, success rate)`` of a parsed status."""
        m = self.messages
        q = np.asarray(m.positions(s), dtype=float)[self.index]
        v = np.asarray(m.velocities(s), dtype=float)[self.index]
        return s.utime, np.concatenate([q, v]), m.mode(s), m.success_rate(s)

    def step_controller(
        self, t: float, x: np.ndarray, desired: np.ndarray, period: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """One update of the sampled controller at robot time ``t``, the adaptation advanced by
        ``period`` [s] (``None``: the controller's ``period_s``; module docstring): returns the
        torque to apply now (``delay_samples = 0``) and the controller's new discrete state.
        The lean route calls the compiled update on the drive's own copy of the state (no
        context, no ports); without one, or when it reports a problem, the controller's
        periodic event runs on its context (the event ``safl simulate`` runs, which raises the
        errors with their messages), or, for a step other than ``period_s``, the controller's
        :meth:`~safl.systems.control.sampled.SampledTaskSpaceController.step` with that period."""
        T = self.controller.period_s if period is None else period
        if self._update is not None:
            status = self._update(self._state, x, desired, self._next, T)
            if status == STATUS_OK:
                self._state, self._next = self._next, self._state
                return self._state[self._tau].copy(), self._state
            self._cc.SetDiscreteState(0, self._state)  # the event continues from the same state
        ctx = self._cc
        ctx.SetTime(t)
        if T != self.controller.period_s:  # skipped statuses: the pure step over the elapsed time
            state = self.controller.step(ctx.get_discrete_state(0).get_value(), x, desired, t, period=T)
            ctx.SetDiscreteState(0, state)
        else:
            self._state_in.FixValue(ctx, x)
            self._desired_in.FixValue(ctx, desired)
            ds = self.controller.EvalUniquePeriodicDiscreteUpdate(ctx)  # the periodic event simulate runs
            ctx.SetDiscreteState(ds)
        state = ctx.get_discrete_state(0).get_value()  # [theta; tau_applied; ...] (systems/control/sampled.py)
        if self._update is not None:
            self._state[:] = state
        return np.array(state[self._tau]), state

    def limit(self, tau: np.ndarray) -> np.ndarray:
        """``tau`` clipped to ``torque_limits_Nm``, then rate limited against the last command."""
        if self.lean:  # (the compiled twin of the two lines below)
            return clip_and_limit_rate(
                tau, self._neg_tau_max, self.tau_max, self._rate_step, self.tau_last, np.empty(self.n)
            )
        tau = np.minimum(np.maximum(tau, self._neg_tau_max), self.tau_max)
        return limit_rate(self._rate_step, tau, self.tau_last)

    def send(self, utime: int, tau: np.ndarray) -> None:
        """Publishes the command answering the status of ``utime`` (message joint order; the
        lean cycle encodes into its preformatted buffer, the same bytes)."""
        if self._encoder is not None:
            out = self._command_buf
            out[self.index] = tau
            payload = self._encoder.encode(utime, out)
        else:
            out = np.zeros(self.num_message_joints)
            out[self.index] = tau
            payload = self.messages.make_command(utime, out)
        self.transport.publish(self._command_channel, payload)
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
