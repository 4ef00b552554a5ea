"""A simulated Franka Panda behind Drake's LCM Panda interface (``safl station``).

The arm is a discrete ``MultibodyPlant`` at 1 ms (the Panda of :mod:`safl.models.robots.arms`, with
the scenario's faults: payload and joint friction, :mod:`safl.systems.sim_to_real.faults`), or with
``engine: mujoco`` (``safl station --engine mujoco``) MuJoCo's ``mj_step`` at 1 ms on the model built
from the same plant (:class:`~safl.systems.engines.mujoco_plant.MujocoPlant`, with Drake's
discrete-plant event order; no faults). Every cycle
``k`` (``t_k = k`` ms, the status' ``utime``):

1. the last command received is taken the way drake-franka-driver's torque mode takes it:
   it is held until a newer one arrives, and dropped when its ``utime`` is further than
   ``robot_interface.station_expire_s`` from the current status (0.1 s, the driver's
   ``--expire_sec``); with no command the torque is the damping ``-k_d qdot`` (the
   driver's ``k_d``). A command is *fresh* in cycle ``k`` when it arrived since cycle
   ``k - 1`` and answers the status of cycle ``k - 1``; every other cycle counts in
   ``stale_command_cycles``;
2. as libfranka does in its control loop, the torque (without gravity) is low-pass filtered
   against the last applied one, ``tau_f = a tau + (1 - a) tau_prev`` with
   ``a = T / (T + 1 / (2 pi f_c))`` (``lowpassFilter``, ``f_c`` =
   ``station_torque_cutoff_hz``, 100 Hz = libfranka's default), then rate limited to
   ``|tau_f - tau_prev| <= T torque_rate_limit_Nm_s`` (``limitRate``: 1000 N m/s);
3. the robot adds its own gravity compensation ``g_nominal(q)`` (the nominal arm: a payload
   is unknown to it) when ``robot_gravity_compensation`` (the default, as on the real arm);
   with it off the command is the whole joint torque (drake-franka-driver's
   ``--remove_gravity_compensation``), except while damping (the driver then still lets
   the robot compensate gravity);
   libfranka's rule (``station_max_stale_cycles``, default 20): that many consecutive stale
   cycles stop the robot, as its ``communication_constraints_violation`` reflex does: one line,
   damping ``-k_d qdot`` from then on, commands ignored until the next drive's run (its report
   request), the Panda status' ``robot_mode`` ``kReflex`` (the drive stops when it sees it);
4. the status of ``t_k`` is published (``q``, ``qdot``, ``tau_J_d``, the success rate of the
   last 100 cycles, ``robot_mode = kMove``), then the plant steps to ``t_{k+1}`` with the
   torque of 1-3. The command answering status ``k`` is therefore applied over
   ``[t_{k+1}, t_{k+2}]``: one cycle late, as ``safl simulate`` with ``delay_samples: 1``.

:func:`safl.robot_runs.run_station` paces the cycles to real time (1 ms of wall clock per cycle); tests step
:meth:`PandaStation.cycle` directly (lock-step, no wall clock).
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from drake import lcmt_panda_status
from pydrake.systems.analysis import Simulator
from pydrake.systems.primitives import MatrixGain
from safl.systems.closed_loop import actuation_selector
from safl.systems.robot_interface.config import damping_gains
from safl.systems.robot_interface.lcm import (
    PANDA_MESSAGE_JOINTS,
    PANDA_PERIOD_S,
    REPORT_CHANNEL,
    REPORT_REQUEST_CHANNEL,
    Transport,
    channels,
    message_set,
)
from safl.systems.robot_interface.realtime import limit_rate

#: the Panda status' mode after a stop (libfranka's reflex); the iiwa messages have none
REFLEX = {"mode": lcmt_panda_status.kReflex}
#: window of ``control_command_success_rate`` [cycles] (libfranka: the last 100 commands)
SUCCESS_WINDOW = 100


def lowpass(T: float, y: np.ndarray, y_last: np.ndarray, cutoff_hz: float) -> np.ndarray:
    """libfranka's ``lowpassFilter``: ``a y + (1 - a) y_last``, ``a = T / (T + 1 / (2 pi f_c))``."""
    a = T / (T + 1.0 / (2.0 * math.pi * cutoff_hz))
    return a * y + (1.0 - a) * y_last


@dataclass
class StationCounters:
    """What the station counts (its report; :meth:`PandaStation.report`)."""

    cycles: int = 0
    #: cycles with a fresh command (until a drive asked for the report)
    fresh: int = 0
    #: the current and the longest run of consecutive stale cycles after the first command
    #: (libfranka stops the robot after 20 in a row)
    stale_run: int = 0
    longest_stale_run: int = 0
    first_command_cycle: int | None = None
    last_command_cycle: int | None = None
    expired_episodes: int = 0
    damping_cycles: int = 0
    bad_commands: int = 0
    #: cycles that started more than one period late (the schedule slips by the lateness)
    late_cycles: int = 0
    #: stops after ``station_max_stale_cycles`` consecutive stale cycles (libfranka's rule)
    stale_stops: int = 0
    #: the schedule's total slip [s]: how much robot time fell behind the wall clock
    slip_s: float = 0.0
    step_us: list = field(default_factory=list)
    #: status published -> the command answering it received [us], per answered status
    round_trip_us: list = field(default_factory=list)
    #: how late each paced cycle started [us] (the wake-up jitter)
    wake_late_us: list = field(default_factory=list)


class PandaStation:
    """The simulated Panda (module docstring).

    Args:
        builder: a ``DiagramBuilder`` holding the true plant (``world.plant``, discrete at
            :data:`~safl.systems.robot_interface.lcm.PANDA_PERIOD_S`, finalized); the station
            adds the actuation input and the faults' systems and builds it.
        world: the plant side (``safl.models.assembly.plant_side.PlantSide``: ``plant``, ``arm``,
            ``scene_graph``, ``connect_faults(builder)``).
        gravity_model: ``(plant, arm)`` of the robot's own nominal model (no payload, nominal
            masses; finalized), for its gravity compensation.
        interface: the ``robot_interface`` config (:mod:`safl.systems.robot_interface.config`).
        q0, v0: the initial state of the driven joints [rad], [rad/s].
        transport: where the status goes and the commands come from
            (:mod:`safl.systems.robot_interface.lcm`).
        print_line: where the station's one-line notices go (default: stderr).
        builder_hook: ``builder_hook(builder, scene_graph)`` just before ``Build()`` (a viewer), or ``None``.
        damping: ``k_d`` of the expired-command damping [N m s/rad] (default: ``robot_interface.damping_kd``,
            else drake-franka-driver's).
        pickup: ``(body, mass_kg, t_s)``: a payload body welded to the hand, massless until robot time
            ``t_s``, then of ``mass_kg`` (a pick-up on the discrete plant: its mass is a parameter of the
            plant's context, changed between two steps); ``None``: none.
    """

    def __init__(
        self,
        builder,
        world,
        gravity_model,
        interface,
        q0: np.ndarray,
        v0: np.ndarray,
        transport: Transport,
        print_line=None,
        builder_hook=None,
        damping=None,
        pickup=None,
    ):
        b = builder
        self.transport = transport
        self.cfg = cfg = interface
        self.print_line = print_line or (lambda s: print(s, file=sys.stderr, flush=True))
        self.T = PANDA_PERIOD_S
        self.plant = plant = world.plant
        self.arm = arm = world.arm
        if plant.time_step() != self.T:
            raise ValueError(
                f"plant: the station steps at {self.T:g} s, got a plant with time_step {plant.time_step():g}"
            )
        names = tuple(j.name() for j in arm.joints)
        #: the message set (the Panda's, or Drake's iiwa messages for any arm: robot_interface.messages)
        self.messages = messages = message_set(cfg.messages, names)
        if messages.name == "panda" and names != PANDA_MESSAGE_JOINTS:
            raise ValueError(
                "robot.variant: the Panda messages need the Panda's joints in order "
                f"({', '.join(PANDA_MESSAGE_JOINTS)}); "
                f"{arm.variant!r} has {', '.join(names)} (use robot_interface.messages: iiwa)"
            )
        self._status_channel, self._command_channel = channels(cfg, messages)
        self.n = n = len(arm.joints)
        self._qi = np.array([j.position_start() for j in arm.joints])
        self._vi = np.array([j.velocity_start() for j in arm.joints])
        #: the arm on MuJoCo (``engine: mujoco``; systems/engines/mujoco_plant.py), else None: Drake's plant
        self.engine_plant = world.add_engine(b) if getattr(world, "engine", "drake") == "mujoco" else None
        if self.engine_plant is not None and pickup is not None:
            raise ValueError("faults.payload_time_s: a payload pick-up is not supported with engine mujoco (yet)")
        B = b.AddSystem(MatrixGain(actuation_selector(plant, arm.joints)))
        if self.engine_plant is None:
            b.Connect(B.get_output_port(), plant.get_actuation_input_port())
        else:
            b.Connect(B.get_output_port(), self.engine_plant.get_input_port_actuation())
        b.ExportInput(B.get_input_port(), "joint_torque")
        world.connect_faults(b)
        if builder_hook is not None:
            builder_hook(b, world.scene_graph)
        self.diagram = b.Build()
        self.simulator = Simulator(self.diagram)
        self.context = self.simulator.get_mutable_context()
        self._u = self.diagram.get_input_port(0)
        if self.engine_plant is None:
            self.plant_context = plant.GetMyMutableContextFromRoot(self.context)
            for k, j in enumerate(arm.joints):
                j.set_angle(self.plant_context, q0[k])
                j.set_angular_rate(self.plant_context, v0[k])
        else:  # the state is the MuJoCo system's [q; v] (Drake's order)
            self._engine_context = self.engine_plant.GetMyMutableContextFromRoot(self.context)
            q, v = plant.GetDefaultPositions(), np.zeros(plant.num_velocities())
            q[self._qi], v[self._vi] = q0, v0
            self.engine_plant.set_state(self._engine_context, q, v)
            self._nq = plant.num_positions()
        self._u.FixValue(self.context, np.zeros(n))
        self._pickup = pickup
        if pickup is not None:
            pickup[0].SetMass(self.plant_context, 0.0)  # not yet picked up
        self.simulator.Initialize()
        # the robot's own (nominal) model for its gravity compensation: no payload, nominal masses
        self._g_plant, self._g_arm = gravity_model
        self._g_context = self._g_plant.CreateDefaultContext()
        self.kd = damping_gains(cfg) if damping is None else np.asarray(damping, dtype=float)
        self.k = 0
        self.tau_J_d = np.zeros(n)  # the last applied torque without gravity (libfranka's tau_J_d)
        self.tau_applied = np.zeros(n)
        self._command = None  # (utime, tau) held, as the driver's command_
        self._new_command = False
        self._fresh_window = deque(maxlen=SUCCESS_WINDOW)
        self._expired = False
        #: libfranka's stop after station_max_stale_cycles consecutive stale cycles: (utime, run) or None
        self.stale_stop = None
        self.counters = StationCounters()
        self._report_requested = False
        self._warned = set()
        self._sent: dict[int, float] = {}  # utime -> wall time of the status' publication (the last 100)
        transport.subscribe(self._command_channel, self._on_command)
        transport.subscribe(REPORT_REQUEST_CHANNEL, self._on_report_request)

    # ------------------------------------------------------------------ messages
    def _on_command(self, payload: bytes) -> None:
        try:
            c = self.messages.parse_command(payload, self.n)
        except ValueError as err:
            self.counters.bad_commands += 1
            self._warn_once("bad", f"safl station: command refused: {err}")
            return
        if self._report_requested:  # a new drive's run: new counts (and the robot recovered from a stop)
            self._report_requested = False
            self.counters = StationCounters()
            self.stale_stop = None
        self._command = (int(c.utime), np.asarray(c.joint_torque, dtype=float))
        self._new_command = True
        sent = self._sent.get(int(c.utime))
        if sent is not None:  # status published -> its command received, on this process' clock
            self.counters.round_trip_us.append((time.perf_counter() - sent) * 1e6)

    def _on_report_request(self, payload: bytes) -> None:
        self._report_requested = True
        self.transport.publish(REPORT_CHANNEL, json.dumps(self.report()).encode())

    def _warn_once(self, key: str, line: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.print_line(line)

    # ------------------------------------------------------------------ state
    def utime(self, k: int | None = None) -> int:
        """The status ``utime`` of cycle ``k`` (default: the current one) [us]."""
        return int(round((self.k if k is None else k) * self.T * 1e6))

    def positions(self) -> np.ndarray:
        """The joint positions now [rad], message order."""
        if self.engine_plant is not None:
            return self._engine_context.get_discrete_state_vector().get_value()[self._qi]
        return self.plant.GetPositions(self.plant_context)[self._qi]

    def velocities(self) -> np.ndarray:
        """The joint velocities now [rad/s], message order."""
        if self.engine_plant is not None:
            return self._engine_context.get_discrete_state_vector().get_value()[self._nq + self._vi]
        return self.plant.GetVelocities(self.plant_context)[self._vi]

    def gravity_compensation(self, q: np.ndarray) -> np.ndarray:
        """``g_nominal(q)`` [N m]: the torque that holds the nominal arm (no payload) at ``q``."""
        self._g_plant.SetPositions(self._g_context, q)
        return -self._g_plant.CalcGravityGeneralizedForces(self._g_context)

    # ------------------------------------------------------------------ one cycle
    def choose_torque(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, bool, bool]:
        """``(tau without gravity, fresh, damping)`` for this cycle (module docstring, step 1)."""
        cfg, c = self.cfg, self.counters
        now = self.utime()
        fresh = False
        if self.stale_stop is not None:  # stopped (libfranka's reflex): damping, commands ignored
            self._new_command = False
            c.damping_cycles += 1
            return -self.kd * v, False, True
        if self._command is not None and abs(now - self._command[0]) > cfg.station_expire_s * 1e6:
            self._command = None
            if not self._expired:
                c.expired_episodes += 1
                self.print_line(
                    f"safl station: command expired at t = {now * 1e-6:.3f} s (utime older than "
                    f"{cfg.station_expire_s:g} s): damping -k_d qdot"
                )
            self._expired = True
        if self._command is None:
            c.damping_cycles += 1
            return -self.kd * v, False, True
        self._expired = False
        utime, tau = self._command
        fresh = self._new_command and utime == self.utime(self.k - 1)
        self._new_command = False
        if not cfg.robot_gravity_compensation:  # the driver removes the robot's gravity compensation
            tau = tau - self.gravity_compensation(q)
        return tau, fresh, False

    def cycle(self) -> None:
        """One cycle: take the command, publish the status of ``t_k``, step to ``t_{k+1}``."""
        cfg, c, T = self.cfg, self.counters, self.T
        q, v = self.positions(), self.velocities()
        tau, fresh, _ = self.choose_torque(q, v)
        if self._command is not None and c.first_command_cycle is None:
            c.first_command_cycle = self.k
        if fresh and not self._report_requested:
            c.fresh += 1
            c.last_command_cycle = self.k
        counting = self.stale_stop is None and not self._report_requested
        if c.first_command_cycle is not None and counting and self.k > c.first_command_cycle:
            c.stale_run = 0 if fresh else c.stale_run + 1
            c.longest_stale_run = max(c.longest_stale_run, c.stale_run)
            limit = cfg.station_max_stale_cycles
            if limit and c.stale_run >= limit and self.stale_stop is None:
                self._stop_stale(limit)
                tau = -self.kd * v
        self._fresh_window.append(fresh)
        if cfg.station_torque_cutoff_hz > 0:
            tau = lowpass(T, tau, self.tau_J_d, cfg.station_torque_cutoff_hz)
        if cfg.station_torque_rate_limit:
            tau = limit_rate(T * cfg.torque_rate_limit_Nm_s, tau, self.tau_J_d)
        self.tau_J_d = tau
        self.tau_applied = tau + self.gravity_compensation(q)
        rate = sum(self._fresh_window) / len(self._fresh_window)
        self._sent[self.utime()] = time.perf_counter()
        self._sent.pop(self.utime(self.k - SUCCESS_WINDOW), None)
        if self.stale_stop is None:
            status = self.messages.make_status(self.utime(), q, v, self.tau_J_d, self.tau_applied, rate)
        else:  # the Panda's status says the robot stopped (the iiwa messages have no mode)
            status = self.messages.make_status(self.utime(), q, v, self.tau_J_d, self.tau_applied, rate, **REFLEX)
        self.transport.publish(self._status_channel, status)
        if self._pickup is not None and self.k * T >= self._pickup[2]:
            body, mass, t_pick = self._pickup
            body.SetMass(self.plant_context, mass)
            self._pickup = None
            self.print_line(f"safl station: payload of {mass:g} kg picked up at t = {self.k * T:.3f} s")
        t0 = time.perf_counter()
        self._u.FixValue(self.context, self.tau_applied)
        self.k += 1
        self.simulator.AdvanceTo(self.k * T)
        c.step_us.append((time.perf_counter() - t0) * 1e6)
        c.cycles += 1
        if not (np.all(np.isfinite(self.positions())) and np.all(np.isfinite(self.velocities()))):
            raise RuntimeError(f"safl station: the simulated arm's state became non-finite at t = {self.k * T:.3f} s")

    def _stop_stale(self, limit: int) -> None:
        """libfranka's rule: ``limit`` consecutive cycles without a fresh command stop the robot
        (its ``communication_constraints_violation`` reflex): damping from now on, commands
        ignored until the next drive's run, the Panda status in ``kReflex``; one line."""
        self.stale_stop = (self.utime(), limit)
        self.counters.stale_stops += 1
        self.print_line(
            f"safl station: stop at t = {self.k * self.T:.3f} s: {limit} consecutive cycles without a fresh command "
            f"(station_max_stale_cycles = {limit}, libfranka's communication_constraints_violation); "
            f"damping -k_d qdot, robot_mode kReflex"
        )

    def report(self) -> dict:
        """The station's counts: ``stale_command_cycles`` (cycles without a fresh command
        between the first command and the last fresh one), their share, and the rest."""
        c = self.counters
        window = 0
        stale = 0
        if c.first_command_cycle is not None and c.last_command_cycle is not None:
            window = c.last_command_cycle - c.first_command_cycle + 1
            stale = window - c.fresh  # (every fresh cycle counted is inside the window)
        steps = np.asarray(c.step_us) if c.step_us else np.zeros(1)
        return {
            "station_cycles": c.cycles,
            "command_cycles": window,
            "stale_command_cycles": int(stale),
            "stale_command_fraction": float(stale / window) if window else None,
            "stale_command_longest_run": int(c.longest_stale_run),
            "stale_stops": int(c.stale_stops),
            "max_stale_cycles": int(self.cfg.station_max_stale_cycles),
            "expired_episodes": c.expired_episodes,
            "damping_cycles": c.damping_cycles,
            "bad_commands": c.bad_commands,
            "late_cycles": c.late_cycles,
            "schedule_slip_s": float(c.slip_s),
            "station_step_us_p50": float(np.percentile(steps, 50)),
            "station_step_us_p99": float(np.percentile(steps, 99)),
            "round_trip_us_p50": float(np.percentile(c.round_trip_us, 50)) if c.round_trip_us else None,
            "round_trip_us_p99": float(np.percentile(c.round_trip_us, 99)) if c.round_trip_us else None,
            "round_trip_us_max": float(np.max(c.round_trip_us)) if c.round_trip_us else None,
            "station_wake_late_us_p99": float(np.percentile(c.wake_late_us, 99)) if c.wake_late_us else None,
            "station_wake_late_us_max": float(np.max(c.wake_late_us)) if c.wake_late_us else None,
            "engine": "drake" if self.engine_plant is None else "mujoco",
            "robot_gravity_compensation": bool(self.cfg.robot_gravity_compensation),
            "torque_cutoff_hz": float(self.cfg.station_torque_cutoff_hz),
            "torque_rate_limit": bool(self.cfg.station_torque_rate_limit),
        }
