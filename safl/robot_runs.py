"""The robot interface's processes: the drive and the simulated station, assembled from a scenario
and run (``safl drive``, ``safl station``; a station and a drive in lock step for the tests).

The drive takes the controller side of the one builder
(:func:`safl.models.assembly.controller_side.build_controller_side`), the station its plant side
(:func:`safl.models.assembly.plant_side.build_plant_side`); the per-status work is in
:mod:`safl.systems.robot_interface` (:class:`~safl.systems.robot_interface.drive.PandaDrive`,
:class:`~safl.systems.robot_interface.station.PandaStation`), the blocking loops here.
"""

from __future__ import annotations

import time
from dataclasses import replace

from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from safl.exit_codes import EXIT_FAILED as EXIT_STOPPED
from safl.exit_codes import EXIT_INTERRUPTED
from safl.models.assembly.controller_side import build_controller_side, initial_state, scenario_arm
from safl.models.assembly.plant_side import build_plant_side
from safl.models.scenarios.schema import Scenario
from safl.systems.control.feedback_gain import gain_diagonal
from safl.systems.robot_interface.drive import PandaDrive, Stop
from safl.systems.robot_interface.lcm import (
    PANDA_PERIOD_S,
    REPORT_REQUEST_CHANNEL,
    BridgeTransport,
    LcmTransport,
    Transport,
    message_set,
)
from safl.systems.robot_interface.realtime import paused_gc
from safl.systems.robot_interface.station import PandaStation
from safl.systems.robot_interface.targets import attach_targets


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
    # (the engine is the station's: with engine mujoco it simulates the arm on MuJoCo; the drive has no plant)
    return replace(scenario, sim_to_real=replace(s, period_s=PANDA_PERIOD_S, delay_samples=0))


def make_drive(
    scenario: Scenario,
    transport: Transport,
    duration_s: float | None = None,
    print_line=None,
    *,
    lean: bool = True,
    targets_transport: Transport | None = None,
    target_clock=None,
) -> PandaDrive:
    """The drive of ``scenario`` (:func:`drive_scenario`) on ``transport``: the controller side of
    the one builder, the scenario's ``robot_interface``; ``duration_s`` of robot time (default:
    the scenario's); ``lean=False``: the cycle before the lean one (the reference of the tests
    and benchmarks). With ``robot_interface.target_channel`` set, streamed targets replace the
    trajectory (:mod:`safl.systems.robot_interface.targets`), heard on ``targets_transport``
    (default: ``transport``) with their expiry on ``target_clock`` [s] (default ``time.time``)."""
    sc = drive_scenario(scenario)
    side = build_controller_side(sc)
    drive = PandaDrive(
        side, sc.robot_interface, transport, sc.duration_s if duration_s is None else duration_s, print_line, lean
    )
    if sc.robot_interface.target_channel:
        attach_targets(drive, targets_transport or transport, target_clock)
    return drive


def make_station(scenario: Scenario, transport: Transport, print_line=None, meshcat=None) -> PandaStation:
    """The simulated Panda of ``scenario`` on ``transport``: the plant side at the Panda's 1 ms with
    the scenario's faults, the robot's nominal model for its gravity compensation, ``robot.q0`` /
    ``v0`` as the initial state; ``meshcat``: show the arm there (32 frames per second)."""
    builder = DiagramBuilder()
    t_pick = scenario.faults.payload_time_s if scenario.faults.payload_kg > 0 else 0.0
    plant_scenario = scenario
    if t_pick > 0:  # a pick-up on the 1 ms plant: the payload's mass changes between two steps
        plant_scenario = replace(scenario, faults=replace(scenario.faults, payload_time_s=0.0))
    world = build_plant_side(builder, plant_scenario, time_step=PANDA_PERIOD_S, scene_graph=meshcat is not None)
    pickup = (world.faults.payload, scenario.faults.payload_kg, t_pick) if t_pick > 0 else None
    nominal = MultibodyPlant(0.0)
    nominal_arm = scenario_arm(nominal, scenario)
    nominal.Finalize()
    hook = None
    if meshcat is not None:
        from safl.analysis.views.visualize import add_meshcat_visualizer

        def hook(b, scene_graph):
            add_meshcat_visualizer(b, scene_graph, meshcat, 1.0 / 32)

    q0, v0 = initial_state(scenario, world.arm)
    cfg = scenario.robot_interface
    names = tuple(j.name() for j in world.arm.joints)
    damping = None  # the Panda's driver's k_d
    if message_set(cfg.messages, names).name != "panda" and not len(cfg.damping_kd):
        damping = gain_diagonal(scenario.gains.K_r, len(names))  # any arm: the controller's K_r,ii (as the drive)
    return PandaStation(
        builder, world, (nominal, nominal_arm), cfg, q0, v0, transport, print_line, hook, damping=damping, pickup=pickup
    )


def run_drive(drive: PandaDrive, *, report_timeout_s: float = 0.5, targets_transport: Transport | None = None) -> Stop:
    """Blocks on the statuses until the drive is done (the end of its duration, a stop, no
    status at all for ``first_status_timeout_s``); a Ctrl-C starts a stop (cause
    ``interrupted``, exit 130). Then asks the station for its report (its counts; waits up
    to ``report_timeout_s``). Returns the stop. ``targets_transport``: a transport of its own
    for streamed targets (polled after each wait on the statuses)."""
    with paused_gc():
        return _run_drive(drive, report_timeout_s, targets_transport)


def _run_drive(drive: PandaDrive, report_timeout_s: float, targets_transport=None) -> Stop:
    tr, cfg = drive.transport, drive.cfg
    started = time.perf_counter()
    while not drive.done:
        try:
            if isinstance(tr, BridgeTransport) and drive.last_utime is None:
                tr.register()
            wait = cfg.watchdog_timeout_s if drive.last_status_wall is None else cfg.watchdog_timeout_s / 5
            if targets_transport is not None:
                targets_transport.handle(0.0)
            tr.handle(wait)
            drive.check_watchdog()
            if drive.last_utime is None and time.perf_counter() - started > cfg.first_status_timeout_s:
                drive.request_stop(
                    f"no status on {drive._status_channel!r} ({drive.messages.name} messages) within "
                    f"first_status_timeout_s = "
                    f"{cfg.first_status_timeout_s:g} s (listened on {tr.describe()}; start safl station, or the "
                    f"robot's driver, with the same transport and robot_interface.status_channel)",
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


def run_station(
    station: PandaStation,
    duration_s: float | None = None,
    *,
    pace: bool = True,
    once: bool = False,
    stop_after_report_s: float = 0.5,
) -> dict:
    """Runs ``station`` cycle after cycle, each at its 1 ms slot of wall clock (``pace``),
    handling commands in between, until ``duration_s`` of robot time (``None``: until
    Ctrl-C) or, with ``once``, ``stop_after_report_s`` after a drive asked for the report.
    Returns the report. A cycle that starts more than one period late counts in
    ``late_cycles`` and slips the schedule by its lateness (``schedule_slip_s``): the
    simulated robot waits for its own simulation instead of running the missed cycles back
    to back, each of which would leave the drive no time to answer (a lateness of less
    than a period is caught up by the next cycle)."""
    T, tr = station.T, station.transport
    with paused_gc():
        return _run_station(station, duration_s, pace, once, stop_after_report_s, T, tr)


def _run_station(station, duration_s, pace, once, stop_after_report_s, T, tr) -> dict:
    t0 = time.perf_counter()
    report_at = None
    while duration_s is None or station.k * T < duration_s:
        deadline = t0 + station.k * T
        if pace:
            while (remaining := deadline - time.perf_counter()) > 0:
                tr.handle(remaining)
            late = time.perf_counter() - deadline
            station.counters.wake_late_us.append(late * 1e6)
            if late > T:  # the simulation itself fell behind: slip the schedule (robot time waits)
                station.counters.late_cycles += 1
                station.counters.slip_s += late
                t0 += late
        tr.handle(0.0)
        station.cycle()
        if once and station._report_requested:
            report_at = report_at or time.perf_counter()
            if time.perf_counter() - report_at > stop_after_report_s:
                break
    return station.report()


def run_in_process(
    scenario,
    duration_s: float,
    *,
    station_scenario=None,
    max_cycles: int | None = None,
    before_cycle=None,
    target_clock=None,
    print_line=None,
    on_drive=None,
):
    """A station and a drive on one ``memq://`` bus in lock step: station cycle, the drive
    answers, the station takes the command next cycle, until the drive is done (its
    ``duration_s``, then its stop's damping). ``station_scenario``: the station's scenario
    (default: ``scenario``; e.g. another ``robot_interface``). ``before_cycle(station, transport)``:
    called before each station cycle (e.g. a target sender on the same bus); ``target_clock``: the
    streamed targets' clock (default: the station's robot time, deterministic); ``print_line``: the
    drive's one-line notices; ``on_drive(drive)``: called once the drive is built. Returns ``(drive, station)``."""
    tr = LcmTransport("memq://")
    station = make_station(station_scenario or scenario, tr)
    clock = target_clock or (lambda: station.k * station.T)
    drive = make_drive(scenario, tr, duration_s=duration_s, print_line=print_line, target_clock=clock)
    if on_drive is not None:
        on_drive(drive)
    limit = max_cycles if max_cycles is not None else int(round(duration_s / PANDA_PERIOD_S)) + 2000
    with paused_gc():  # as the two processes run (the timing figures are comparable)
        for _ in range(limit):
            if drive.done:
                break
            if before_cycle is not None:
                before_cycle(station, tr)
            station.cycle()
            tr.handle(0.0)
    tr.publish(REPORT_REQUEST_CHANNEL, b"")
    tr.handle(0.0)
    return drive, station
