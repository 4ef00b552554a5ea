"""safl drive / safl station (issue 22): the controller behind Drake's LCM Panda interface.

- In-process (``memq://``, lock step): station + drive reproduce ``safl simulate``'s 1 kHz
  sampled run with ``delay_samples: 1`` (robot-side gravity compensation, filter and limits
  off, so the physics are the same); the negative control is the run with ``delay_samples: 0``.
- Two processes over the UDP loopback bridge: a station subprocess answered by a drive here;
  the station killed mid-run -> the drive stops on its watchdog, one line.
- Faults: non-finite status refused; a wrong joint count -> exit 2; stale commands -> the
  station damps and holds; the messages decode with pydrake's own Panda systems.

No wall-clock threshold is asserted except the issue's "stops within 100 ms" after the
station dies, measured on the drive's own clock (from the arrival of the last status to its
watchdog's decision; the watchdog fires at 50 ms, checked every 10 ms: 40 ms of margin).
"""

from __future__ import annotations

import copy
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from safl.analysis.runs.robot_run import drive_metrics, drive_result
from safl.analysis.runs.simulation import simulate
from safl.models.scenarios.io import load_scenario
from safl.systems.robot_interface.lcm import (
    BridgeTransport,
    LcmTransport,
    decode_packet,
    encode_packet,
    make_command,
    make_status,
    parse_bridge,
)
from safl.systems.robot_interface.realtime import limit_rate
from safl.systems.robot_interface.station import lowpass

from safl.exit_codes import EXIT_BAD_INPUT
from safl.exit_codes import EXIT_FAILED as EXIT_STOPPED
from safl.robot_runs import make_drive, make_station, run_drive, run_in_process

DURATION_S = 2.0
#: |e| of the drive within this of simulate's at every sample (the peak |e| is ~86 mm)
E_ATOL_M = 2e-4
#: int |e|^2 within this relative difference
INT_E2_RTOL = 1e-3


def _plain(scenario):
    """No robot-side gravity compensation, no filter, no limits: the physics of ``safl simulate``."""
    ri = scenario.robot_interface
    ri.robot_gravity_compensation = False
    ri.station_torque_cutoff_hz = 0.0
    ri.station_torque_rate_limit = False
    ri.torque_rate_limit_Nm_s = 1e6
    ri.torque_limits_Nm = [1e4] * 7
    return scenario


@pytest.fixture(scope="module")
def lockstep():
    sc = _plain(load_scenario("panda-redundant"))
    sc.duration_s = DURATION_S
    drive, station = run_in_process(sc, DURATION_S)
    return sc, drive, station


def _reference(sc, delay):
    ref = copy.deepcopy(sc)
    ref.robot.time_step = 1e-3
    ref.sim_to_real.period_s = 1e-3
    ref.sim_to_real.delay_samples = delay
    ref.log_period_s = 0.0  # every 1 ms step, as the drive logs every status
    return simulate(ref)


def _differences(drive, res):
    r = drive_result(drive)
    # simulate's log at t_k holds the plant after its step at t_k: the drive's status k + 1
    n = min(len(r.t) - 1, len(res.t))
    e_drive = np.linalg.norm(r.e[1 : n + 1], axis=1)
    e_sim = np.linalg.norm(res.e[:n], axis=1)
    return float(np.abs(e_drive - e_sim).max()), abs(r.int_e2 - res.int_e2) / res.int_e2


def test_in_process_matches_simulate_with_one_sample_delay(lockstep):
    sc, drive, station = lockstep
    assert drive.stop.cause.startswith("duration reached")
    assert drive.log.n == int(DURATION_S / 1e-3)
    rep = station.report()
    assert rep["stale_command_cycles"] == 0 and rep["command_cycles"] > drive.log.n  # lock step: every cycle fresh
    de, dint = _differences(drive, _reference(sc, 1))
    assert de <= E_ATOL_M and dint <= INT_E2_RTOL, (de, dint)
    # negative control: a loop without the cycle of delay is told apart by the same check
    de0, dint0 = _differences(drive, _reference(sc, 0))
    assert de0 > E_ATOL_M and dint0 > INT_E2_RTOL, (de0, dint0)


def test_the_pose_task_on_the_drive_matches_simulate_with_one_sample_delay():
    """panda-pose (position and orientation, 2 070 estimates) through the station and the drive in
    lock step: the same loop as safl simulate's 1 kHz sampled controller with one sample of delay
    (position and orientation errors); negative control: the loop without the delay differs."""
    from safl.systems.tasks.pose import pose_error_parts

    sc = _plain(load_scenario("panda-pose"))
    sc.duration_s = 1.0
    drive, _ = run_in_process(sc, 1.0)
    assert drive.stop.cause.startswith("duration reached") and drive.log.n == 1000
    r = drive_result(drive)
    assert r.e.shape == (1000, 6) and r.x_d.shape == (1000, 7)

    def differences(res):
        n = min(len(r.t) - 1, len(res.t))
        pd, ad = pose_error_parts(r.e[1 : n + 1])
        ps, as_ = pose_error_parts(res.e[:n])
        return float(np.abs(pd - ps).max()), float(np.abs(ad - as_).max())

    dp, da = differences(_reference(sc, 1))
    assert dp <= E_ATOL_M and da <= 1e-3, (dp, da)
    dp0, da0 = differences(_reference(sc, 0))
    assert dp0 > E_ATOL_M and da0 > 1e-3, (dp0, da0)
    m = drive_metrics(drive)  # the pose's figures, as safl simulate reports them
    pos, ang = pose_error_parts(r.e)
    assert m["orientation_error_final_rad"] == pytest.approx(ang[-1], rel=1e-12)
    assert m["position_error_final_m"] == pytest.approx(pos[-1], rel=1e-12)


def test_any_arm_over_drakes_iiwa_messages_matches_simulate_with_one_sample_delay():
    """The xArm7 own-arm example (7 joints that are not the Panda's) through the station and the
    drive on lcmt_iiwa_status / lcmt_iiwa_command (torque only, the scenario's joint order), in
    lock step: the loop of safl simulate with one sample of delay; negative control: without it."""
    from drake import lcmt_iiwa_command, lcmt_iiwa_status

    sc = load_scenario("known-jacobian", overrides="own-arm:xarm7")
    _plain(sc)
    sc.duration_s = 1.0
    tr = LcmTransport("memq://")
    seen = {"IIWA_STATUS": 0, "IIWA_COMMAND": 0}
    for channel in seen:
        tr.subscribe(channel, lambda payload, c=channel: seen.__setitem__(c, seen[c] + 1))
    station = make_station(sc, tr, print_line=lambda s: None)
    drive = make_drive(sc, tr, duration_s=1.0, print_line=lambda s: None)
    assert drive.messages.name == station.messages.name == "iiwa" and drive.messages.joints[0] == "joint1"
    while not drive.done:
        station.cycle()
        tr.handle(0.0)
    assert seen["IIWA_STATUS"] >= 1000 and seen["IIWA_COMMAND"] >= 1000  # Drake's generic messages
    assert drive.stop.cause.startswith("duration reached") and drive.log.n == 1000
    de, dint = _differences(drive, _reference(sc, 1))
    assert de <= E_ATOL_M and dint <= INT_E2_RTOL, (de, dint)
    de0, dint0 = _differences(drive, _reference(sc, 0))
    assert de0 > E_ATOL_M or dint0 > INT_E2_RTOL, (de0, dint0)
    status = lcmt_iiwa_status.decode(make_station_status(station))
    assert status.num_joints == 7 and len(status.joint_position_measured) == 7
    assert lcmt_iiwa_command.decode(drive.messages.make_command(0, np.zeros(7))).num_torques == 7


def make_station_status(station) -> bytes:
    q, v = station.positions(), station.velocities()
    return station.messages.make_status(station.utime(), q, v, station.tau_J_d, station.tau_applied, 1.0)


def test_the_torque_limits_of_an_arm_on_the_iiwa_messages_come_from_its_urdf():
    """Without robot_interface.torque_limits_Nm, the xArm7's drive clips to its URDF's effort
    limits (not the Panda's 87/12 N m); the stop's damping is the controller's K_r."""
    import xml.etree.ElementTree as ET

    sc = load_scenario("known-jacobian", overrides="own-arm:xarm7")
    drive = make_drive(sc, LcmTransport("memq://"), duration_s=0.1, print_line=lambda s: None)
    limits = drive.arm.effort_limits
    np.testing.assert_array_equal(drive.tau_max, limits)
    assert not np.array_equal(drive.tau_max, [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
    np.testing.assert_array_equal(drive.kd, sc.gains.K_r)
    from safl.models.robots.urdf import resolve_urdf

    root = ET.parse(resolve_urdf(sc.robot.urdf)).getroot()  # the file itself, read with ElementTree
    by_name = {
        j.get("name"): float(j.find("limit").get("effort")) for j in root.iter("joint") if j.find("limit") is not None
    }
    np.testing.assert_array_equal(limits, [by_name[j.name()] for j in drive.arm.joints])


def test_metrics_have_the_timing_keys(lockstep):
    _, drive, _ = lockstep
    m = drive_metrics(drive)
    for key in (
        "cycle_compute_us_p50",
        "cycle_compute_us_p99",
        "cycle_compute_us_max",
        "latency_us_p99",
        "stale_command_cycles",
        "stale_command_fraction",
    ):
        assert isinstance(m[key], (int, float)) and np.isfinite(m[key]), key
    assert m["stale_command_source"] == "station_report" and m["stale_command_cycles"] == 0
    assert m["cycle_compute_us_p50"] <= m["cycle_compute_us_p99"] <= m["cycle_compute_us_max"]
    assert m["num_samples"] == drive.log.n
    from safl.analysis.runs.robot_run import TIMING_STATS

    for stage in ("decode", "guards", "controller", "send"):
        v = drive.stage_us.get(stage)[:, 0]
        assert m[f"stage_{stage}_us_mean"] == pytest.approx(v.mean(), rel=1e-12)
        assert m[f"stage_{stage}_us_p99.9"] == pytest.approx(np.percentile(v, 99.9), rel=1e-12)
        assert all(m[f"stage_{stage}_us_{s}"] is not None for s in TIMING_STATS)
    # the stages partition the cycle: their sum is the status-to-command latency of each status
    total = sum(drive.stage_us.get(s)[:, 0] for s in ("decode", "guards", "controller", "send"))
    np.testing.assert_allclose(total, drive.latency_us.get("us")[:, 0], rtol=1e-9)
    np.testing.assert_array_equal(drive.stage_us.get("controller"), drive.compute_us.get("us"))
    assert m["stale_command_longest_run"] == 0  # lock step: never stale


def test_the_station_counts_the_longest_run_of_stale_cycles():
    """Commands answer every status except 7 in a row: the longest stale run is 7 (libfranka's
    rule stops the robot at 20); negative control: no gap, 0."""

    def longest(gap):
        station = make_station(load_scenario("panda-redundant"), LcmTransport("memq://"), print_line=lambda s: None)
        for k in range(60):
            if k > 0 and k not in gap:  # the command answering the status of cycle k - 1
                station._on_command(make_command(station.utime(k - 1), np.zeros(7)))
            station.cycle()
        return station.report()

    rep = longest(range(20, 27))
    assert rep["stale_command_longest_run"] == 7 and rep["stale_command_cycles"] == 7
    assert longest(())["stale_command_longest_run"] == 0


def test_torque_filters_are_libfranka_formulas():
    T, f = 1e-3, 100.0
    a = T / (T + 1 / (2 * np.pi * f))
    y, y0 = np.array([1.0, -2.0]), np.array([0.0, 0.0])
    np.testing.assert_allclose(lowpass(T, y, y0, f), a * y, rtol=1e-12)
    np.testing.assert_allclose(limit_rate(T * 1000.0, np.array([5.0, -0.5]), y0), [1.0, -0.5], rtol=1e-12)
    assert not np.allclose(lowpass(T, y, y0, 30.0), a * y)  # negative control: another cut-off


def test_bridge_packets_and_addresses():
    channel, payload = decode_packet(encode_packet(7, "PANDA_STATUS", b"\x00\x01abc"))
    assert (channel, payload) == ("PANDA_STATUS", b"\x00\x01abc")
    assert decode_packet(b"XXXX" + bytes(10)) is None  # not an LCM packet
    assert parse_bridge("127.0.0.1:7667") == ("127.0.0.1", 7667)
    for bad in ("239.255.76.67:7667", "10.0.0.1:7667", "127.0.0.1:0", "localhost:7667", "127.0.0.1"):
        with pytest.raises(ValueError, match="--bridge"):
            parse_bridge(bad)
    with pytest.raises(ValueError, match="unicast"):
        LcmTransport("udp://127.0.0.1:7667")


def test_messages_interoperate_with_pydrakes_panda_systems():
    """The station's status as pydrake's PandaStatusReceiver reads it (C++ serializer), and a
    command of pydrake's PandaCommandSender (torque mode) as the station reads it."""
    from drake import lcmt_panda_command, lcmt_panda_status
    from pydrake.lcm import DrakeLcm
    from pydrake.manipulation import PandaCommandSender, PandaControlMode, PandaStatusReceiver
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.lcm import LcmPublisherSystem, LcmSubscriberSystem
    from safl.systems.robot_interface.lcm import parse_command

    q, v, tau = np.linspace(-1, 1, 7), np.linspace(0.1, 0.7, 7), np.linspace(-3, 3, 7)
    lcm = DrakeLcm("memq://")
    b = DiagramBuilder()
    sub = b.AddSystem(LcmSubscriberSystem.Make("PANDA_STATUS", lcmt_panda_status, lcm, use_cpp_serializer=True))
    rx = b.AddSystem(PandaStatusReceiver(7))
    b.Connect(sub.get_output_port(), rx.get_input_port())
    tx = b.AddSystem(PandaCommandSender(7, PandaControlMode.kTorque))
    pub = b.AddSystem(
        LcmPublisherSystem.Make("PANDA_COMMAND", lcmt_panda_command, lcm, publish_period=1e-3, use_cpp_serializer=True)
    )
    b.Connect(tx.get_output_port(), pub.get_input_port())
    diagram = b.Build()
    got = []
    lcm.Subscribe("PANDA_COMMAND", got.append)
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    tx.get_torque_input_port().FixValue(tx.GetMyMutableContextFromRoot(ctx), tau)
    lcm.Publish("PANDA_STATUS", make_status(5000, q, v, tau, tau, 1.0))
    lcm.HandleSubscriptions(0)
    sim.AdvanceTo(2e-3)
    lcm.HandleSubscriptions(0)
    rctx = rx.GetMyContextFromRoot(ctx)
    np.testing.assert_array_equal(rx.get_position_measured_output_port().Eval(rctx), q)
    np.testing.assert_array_equal(rx.get_velocity_measured_output_port().Eval(rctx), v)
    assert got, "pydrake's command sender published nothing"
    np.testing.assert_array_equal(parse_command(got[-1], 7).joint_torque, tau)
    with pytest.raises(ValueError, match="6 torques"):  # negative control: another joint count
        parse_command(make_command(0, tau[:6]), 7)


@pytest.fixture(scope="module")
def drive_parts():
    """A scenario and a drive on memq:// with its command log (fresh per test: reset())."""
    sc = load_scenario("panda-redundant")
    return sc


def _drive(sc):
    tr = LcmTransport("memq://")
    lines, commands = [], []
    tr.subscribe(sc.robot_interface.command_channel, commands.append)
    drive = make_drive(sc, tr, duration_s=1.0, print_line=lines.append)
    return drive, tr, lines, commands


def test_non_finite_status_is_refused_with_one_line(drive_parts):
    drive, tr, lines, commands = _drive(drive_parts)
    q0 = np.array(drive.arm.q0)
    theta0 = drive._cc.get_discrete_state(0).get_value().copy()
    v = np.zeros(7)
    v[3] = np.nan
    drive.on_status(make_status(0, q0, v, np.zeros(7), np.zeros(7), 1.0))
    tr.handle(0.0)
    assert commands == [] and len(lines) == 1 and "non-finite joint_velocity[3]" in lines[0], lines
    assert drive.stop.code == EXIT_STOPPED and drive.log.n == 0
    np.testing.assert_array_equal(drive._cc.get_discrete_state(0).get_value(), theta0)  # never integrated
    # negative control: the same status, finite, is answered with a command carrying its utime
    drive2, tr2, lines2, commands2 = _drive(drive_parts)
    drive2.on_status(make_status(3000, q0, np.zeros(7), np.zeros(7), np.zeros(7), 1.0))
    tr2.handle(0.0)
    from drake import lcmt_panda_command

    assert len(commands2) == 1 and lcmt_panda_command.decode(commands2[0]).utime == 3000 and lines2 == []


def test_wrong_joint_count_is_bad_input(drive_parts):
    drive, tr, lines, commands = _drive(drive_parts)
    tr.publish(drive.cfg.status_channel, make_status(0, np.zeros(6), np.zeros(6), np.zeros(6), np.zeros(6), 1.0))
    stop = run_drive(drive, report_timeout_s=0.0)
    assert stop.code == EXIT_BAD_INPUT and commands == []
    assert len(lines) == 1 and "num_joints = 6" in lines[0], lines


def _hold_run(expire_s):
    """A station given one command (+2 N m on joint 1), then none, for 0.4 s: drake-franka-driver's
    hold and expiry (libfranka's 20-cycle rule off: the driver answers libfranka every cycle)."""
    sc = load_scenario("panda-redundant")
    sc.robot_interface.station_expire_s = expire_s
    sc.robot_interface.station_max_stale_cycles = 0
    tr = LcmTransport("memq://")
    lines = []
    station = make_station(sc, tr, print_line=lines.append)
    q0 = station.positions()
    station.cycle()
    tr.publish(sc.robot_interface.command_channel, make_command(station.utime(0), [2.0, 0, 0, 0, 0, 0, 0]))
    tr.handle(0.0)
    for _ in range(400):
        station.cycle()
    return station, q0, lines


def test_stale_commands_the_station_damps_and_holds():
    station, q0, lines = _hold_run(0.1)
    rep = station.report()
    assert rep["expired_episodes"] == 1 and len(lines) == 1 and "expired" in lines[0]
    assert rep["damping_cycles"] >= 300
    assert np.abs(station.velocities()).max() < 1e-3  # damped: at rest, gravity compensated by the robot
    moved = np.abs(station.positions() - q0).max()
    # negative control: the command held for the whole run (no expiry) keeps driving joint 1
    held, q0h, _ = _hold_run(10.0)
    assert held.report()["expired_episodes"] == 0
    assert np.abs(held.velocities()).max() > 10 * max(np.abs(station.velocities()).max(), 1e-6)
    assert np.abs(held.positions() - q0h).max() > 3 * moved


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_processes_over_the_bridge_and_the_station_killed(drive_parts, tmp_path):
    """A station subprocess; a drive here for 0.3 s (its report arrives), then a second drive
    (default watchdog) whose station is killed after 300 answered statuses: it stops on its
    watchdog, within 100 ms of the last status on its own clock."""
    port = _free_port()
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    cfg = tmp_path / "station.yaml"  # this checks the bridge: a loaded machine's stall must not stop the robot
    cfg.write_text("robot_interface: {station_max_stale_cycles: 0}\n")
    proc = subprocess.Popen(
        [sys.executable, "-m", "safl.cli", "station", "--scenario", "panda-redundant", "--config", str(cfg)]
        + ["--bridge", f"127.0.0.1:{port}"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env=env,
    )
    try:
        sc = copy.deepcopy(drive_parts)
        sc.robot_interface.first_status_timeout_s = 60.0
        relaxed = copy.deepcopy(sc)  # this part checks the bridge, not the watchdog: no stop on a loaded machine
        relaxed.robot_interface.watchdog_timeout_s = relaxed.robot_interface.watchdog_utime_gap_s = 5.0
        tr = BridgeTransport("127.0.0.1", port, "drive")
        lines = []
        drive = make_drive(relaxed, tr, duration_s=0.3, print_line=lines.append)
        stop = run_drive(drive, report_timeout_s=2.0)
        tr.close()
        # each status of the 0.3 s answered, or skipped for a newer one of its batch (the drive answers the newest)
        answered, skipped = drive.log.n, drive.skipped_statuses
        assert stop.cause.startswith("duration reached") and answered <= 300 <= answered + skipped, (stop, answered)
        m = drive_metrics(drive)
        assert m["stale_command_source"] == "station_report" and m["station"]["command_cycles"] >= 300
        assert isinstance(m["stale_command_fraction"], float)
        # the station killed mid-run
        tr = BridgeTransport("127.0.0.1", port, "drive")
        lines = []
        drive = make_drive(sc, tr, duration_s=30.0, print_line=lines.append)

        def kill_after_300():
            while drive.log.n < 300 and proc.poll() is None and not drive.done:
                time.sleep(0.005)
            proc.kill()

        killer = threading.Thread(target=kill_after_300, daemon=True)
        killer.start()
        stop = run_drive(drive, report_timeout_s=0.0)
        killer.join()
        tr.close()
        assert proc.poll() is not None and drive.log.n >= 1
        # (on a loaded machine the watchdog may fire before the kill: a stop by the same rule)
        assert stop.code == EXIT_STOPPED and stop.cause.startswith("watchdog: no status"), stop
        assert len(lines) == 1 and "watchdog" in lines[0], lines
        assert stop.since_last_status_s <= 0.1, stop  # the bound, on the drive's clock
    finally:
        proc.kill()
        proc.wait(timeout=10)


def test_guards_and_limits_of_the_safety_layer(drive_parts):
    drive, _, _, _ = _drive(drive_parts)
    q0 = np.array(drive.arm.q0)
    drive.x_start = drive.task_position(q0)
    assert drive._guards(q0, drive.x_start, 0.0) is None  # negative control: the nominal pose passes
    q = q0.copy()
    q[3] = drive.q_upper[3] - 0.5 * drive.cfg.joint_limit_margin_rad
    assert drive._guards(q, drive.task_position(q), 0.0).startswith("joint limit: panda_joint4")
    far = drive.x_start + np.array([0.0, 0.0, 1.01 * drive.cfg.workspace_radius_m])
    assert drive._guards(q0, far, 0.0).startswith("workspace:")
    # torque limit (87 / 12 N m), then 1 N m per cycle from the last command (zero)
    np.testing.assert_allclose(drive.limit(np.array([100.0, -0.5, 0, 0, -50.0, 0, 0])), [1.0, -0.5, 0, 0, -1.0, 0, 0])
    drive.tau_last = np.array([86.5, 0, 0, 0, -11.8, 0, 0])
    np.testing.assert_allclose(drive.limit(np.array([100.0, 0, 0, 0, -50.0, 0, 0])), [87.0, 0, 0, 0, -12.0, 0, 0])


def test_commands_only_while_the_robot_accepts_them(drive_parts):
    from drake import lcmt_panda_status

    drive, tr, lines, commands = _drive(drive_parts)
    q0 = np.array(drive.arm.q0)
    z = np.zeros(7)
    drive.on_status(make_status(0, q0, z, z, z, 1.0, mode=lcmt_panda_status.kIdle))
    drive.on_status(make_status(1000, q0, z, z, z, 1.0, mode=lcmt_panda_status.kReflex))
    tr.handle(0.0)
    assert commands == [] and len(lines) == 1 and "does not accept" in lines[0], lines
    drive.on_status(make_status(2000, q0, z, z, z, 1.0))  # kMove: answered (negative control)
    tr.handle(0.0)
    assert len(commands) == 1 and drive.stop is None


class _SteppedBus(LcmTransport):
    """memq:// whose every wait runs one station cycle first (lock step inside run_drive);
    raises KeyboardInterrupt once at cycle ``interrupt_at`` (a Ctrl-C), if given."""

    def __init__(self, sc, interrupt_at=None):
        super().__init__("memq://")
        self.station = make_station(sc, self, print_line=lambda s: None)
        self.interrupt_at = interrupt_at
        self.commands, self.statuses = [], []
        self.subscribe(sc.robot_interface.command_channel, self.commands.append)
        self.subscribe(sc.robot_interface.status_channel, self.statuses.append)

    def handle(self, timeout_s):
        if self.interrupt_at is not None and self.station.k == self.interrupt_at:
            self.interrupt_at = None
            raise KeyboardInterrupt
        self.station.cycle()
        return super().handle(0.0)


def test_ctrl_c_stops_with_damping_then_silence(drive_parts):
    from drake import lcmt_panda_command

    sc = copy.deepcopy(drive_parts)
    bus = _SteppedBus(sc, interrupt_at=400)
    lines = []
    drive = make_drive(sc, bus, duration_s=5.0, print_line=lines.append)
    stop = run_drive(drive, report_timeout_s=0.0)
    assert stop.code == 130 and len(lines) == 1 and "interrupted (Ctrl-C)" in lines[0], (stop, lines)
    sent = [lcmt_panda_command.decode(c) for c in bus.commands]
    stop_utime = int(round(stop.t * 1e6))
    after = [c for c in sent if c.utime > stop_utime]
    # damping for stop_damping_s of robot time (one command per status), then nothing
    assert len(after) == int(round(sc.robot_interface.stop_damping_s / 1e-3)) - 1, len(after)
    assert max(c.utime for c in sent) - stop_utime < sc.robot_interface.stop_damping_s * 1e6
    from drake import lcmt_panda_status

    kd = np.array([37.5, 50.0, 37.5, 25.0, 5.0, 3.75, 2.5])  # drake-franka-driver's k_d
    v_of = {st.utime: np.array(st.joint_velocity) for st in map(lcmt_panda_status.decode, bus.statuses)}
    for c in after:  # exactly -k_d qdot of the status each answers (the robot compensates gravity)
        np.testing.assert_allclose(c.joint_torque, -kd * v_of[c.utime], rtol=1e-12, atol=1e-12)
    assert np.abs(after[0].joint_torque).max() > 1e-3  # the arm was moving: not an all-zero command
    # negative control: no interrupt -> the duration's end (exit 0), a different line
    bus2 = _SteppedBus(sc)
    drive2 = make_drive(sc, bus2, duration_s=0.3, print_line=(lines2 := []).append)
    assert run_drive(drive2, report_timeout_s=0.0).code == 0 and "duration reached" in lines2[0]


def test_station_faults_are_unknown_to_the_robots_gravity_compensation():
    """A 2 kg payload (scenario faults) sags the arm under the robot's gravity compensation
    and damping (its model has no payload); without the payload the same station holds."""

    def sag(payload_kg):
        sc = load_scenario("panda-redundant")
        sc.faults.payload_kg = payload_kg
        station = make_station(sc, LcmTransport("memq://"), print_line=lambda s: None)
        q0 = station.positions()
        for _ in range(200):
            station.cycle()
        return np.abs(station.positions() - q0).max()

    held, sagged = sag(0.0), sag(2.0)
    assert held < 1e-6, held
    assert sagged > 1e-2, sagged  # 2 kg at the flange against damping only


def test_the_lean_route_answers_every_status_as_the_controllers_event():
    """The drive's compiled update on its own state (the lean route) and the controller's
    periodic event on its context answer 300 recorded statuses with the same bytes; negative
    control: the same statuses to a controller with other initial estimates (seed) differ."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    try:
        from drive_cycle import record, replay
    finally:
        sys.path.pop(0)
    sc = load_scenario("panda-redundant")
    statuses = record(copy.deepcopy(sc), 0.3)
    lean, c_lean = replay(copy.deepcopy(sc), statuses, lean=True)
    event, c_event = replay(copy.deepcopy(sc), statuses, lean=False)
    assert lean._update is not None and event._update is None and len(c_lean) == len(statuses) >= 300
    assert c_lean == c_event
    other = copy.deepcopy(sc)
    other.seed = 7
    _, c_other = replay(other, statuses, lean=True)
    assert c_other != c_lean
