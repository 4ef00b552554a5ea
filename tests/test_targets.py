"""Streamed targets on the drive (systems/robot_interface/targets.py, target_client.py): the message,
the jerk-limited interpolation, the clip, the expiry (hold, then the damped stop), the client with
no pydrake, the streamed circle against the same circle at 1 kHz, and a sender in a second process."""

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
from safl.analysis.runs.robot_run import drive_metrics
from safl.models.assembly.controller_side import build_controller_side
from safl.models.scenarios.io import load_scenario
from safl.systems.robot_interface.lcm import BridgeTransport
from safl.systems.robot_interface.target_client import (
    TARGET_SIZE,
    TargetRefused,
    decode_target,
    encode_target,
)
from safl.systems.robot_interface.targets import JerkLimitedFollower, TargetSource, q_exp, q_log
from safl.systems.tasks.pose import quaternion_conjugate, quaternion_multiply, rotation_to_quaternion

from safl.exit_codes import EXIT_FAILED as EXIT_STOPPED
from safl.robot_runs import make_drive, run_drive, run_in_process

T = 1e-3
ROOT = Path(__file__).resolve().parents[1]


def _follow(follower, goals):
    n = follower.n
    x, v, a = np.zeros(n), np.zeros(n), np.zeros(n)
    X, V, A = [], [], []
    for g in goals:
        x, v, a = follower.step(x, v, a, g)
        X.append(x)
        V.append(v)
        A.append(a)
    return np.array(X), np.array(V), np.array(A)


def test_the_follower_keeps_its_bounds_and_its_derivatives_consistent(rng):
    """Random steps and a jittery stream: |v| <= V, |a| <= A, |j| <= J at every sample; the
    finite differences of x and v are the logged v and a (exact integration of a constant jerk:
    (x_{k+1} - x_k) / T = (v_k + v_{k+1}) / 2 - J_k T^2 / 12 and (v_{k+1} - v_k) / T = (a_k + a_{k+1}) / 2)."""
    V, A, J = np.array([0.25, 0.5, 0.1]), np.array([2.5, 1.0, 5.0]), np.array([100.0, 30.0, 500.0])
    f = JerkLimitedFollower(V, A, J, 20.0, T, 3)
    goals, g = [], np.zeros(3)
    for k in range(12000):
        if k % 50 == 0:
            g = rng.uniform(-0.1, 0.1, 3) if (k // 1000) % 2 == 0 else g + rng.normal(0.0, 0.003, 3)
        goals.append(g.copy())
    X, Vs, As = _follow(f, goals)
    jerk = np.diff(As, axis=0) / T
    assert np.all(np.abs(Vs) <= V * (1 + 1e-12)) and np.all(np.abs(As) <= A * (1 + 1e-12))
    assert np.all(np.abs(jerk) <= J * (1 + 1e-9))
    # the bounds are reached (so the checks above can fail): every one on some coordinate
    for b, limit in ((Vs, V), (As, A), (jerk, J)):
        assert np.any(np.abs(b).max(axis=0) > 0.999 * limit), (np.abs(b).max(axis=0), limit)
    np.testing.assert_allclose(np.diff(Vs, axis=0) / T, 0.5 * (As[1:] + As[:-1]), rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.diff(X, axis=0) / T, 0.5 * (Vs[1:] + Vs[:-1]) - jerk * T * T / 12, rtol=0, atol=1e-12)
    # it settles on a held goal without overshoot beyond its lag
    X2, V2, _ = _follow(f, [np.array([0.01, -0.02, 0.005])] * 3000)
    np.testing.assert_allclose(X2[-1], [0.01, -0.02, 0.005], atol=1e-6)
    # negative control: the same stream without the jerk clamp breaks the jerk bound
    loose = JerkLimitedFollower(V, A, J * 1e3, 20.0, T, 3)
    _, _, A3 = _follow(loose, goals)
    assert np.any(np.abs(np.diff(A3, axis=0) / T) > J * 2)


def test_quaternion_chart_and_sign():
    """log/exp invert each other, ``q`` and ``-q`` give the same rotation vector, and the quaternion
    of a rotation matrix agrees with Drake's."""
    from pydrake.math import RotationMatrix

    phi = np.array([0.3, -1.2, 0.7])
    q = q_exp(phi)
    np.testing.assert_allclose(q_log(q), phi, atol=1e-12)
    np.testing.assert_allclose(q_log(-q), phi, atol=1e-12)
    R = RotationMatrix(_drake_quaternion(q)).matrix()
    np.testing.assert_allclose(rotation_to_quaternion(R), q if q[0] >= 0 else -q, atol=1e-12)
    # the short way: a rotation of 3 rad about k is returned as 3 rad, of 3.5 rad as 2 pi - 3.5 the other way
    k = np.array([0.0, 0.6, 0.8])
    np.testing.assert_allclose(q_log(q_exp(3.5 * k)), -(2 * np.pi - 3.5) * k, atol=1e-12)


def _drake_quaternion(q):
    from pydrake.common.eigen_geometry import Quaternion

    return Quaternion(q[0], q[1], q[2], q[3])


class _Cfg:
    target_max_distance_m = 0.05
    target_max_angle_rad = 0.3
    target_max_speed_m_s = 0.25
    target_max_acceleration_m_s2 = 2.5
    target_max_jerk_m_s3 = 100.0
    target_max_rate_rad_s = 0.5
    target_max_angular_acceleration_rad_s2 = 5.0
    target_max_angular_jerk_rad_s3 = 200.0
    target_bandwidth_rad_s = 20.0
    target_hold_s = 0.5


def _source(pose: bool, x0, Q0=None):
    clock = [0.0]
    lines = []
    src = TargetSource(_Cfg(), lambda q: (np.array(x0, float), Q0), [0, 1, 2], pose, T, lambda: clock[0], lines.append)
    return src, clock, lines


def test_pose_targets_orientation_is_consistent_and_clipped():
    """A pose target 0.2 rad away (given as -Q: the sign must not matter): omega_d is the finite
    difference of Q_d on the chart (log(Q_{k+1} Q_k^*) / T, as x's of the follower: exact for this
    fixed axis), alpha_d that of omega_d; the hand ends at the target.
    A target 1 rad away is clipped to target_max_angle_rad."""
    Q0 = np.array([1.0, 0.0, 0.0, 0.0])
    src, clock, _ = _source(True, [0.3, 0.0, 0.5], Q0)
    Qt = q_exp(np.array([0.0, 0.0, 0.2]))
    src.on_message(encode_target([0.3, 0.0, 0.5], 0, 10_000_000, -Qt, 1))
    Qs, W, AL = [], [], []
    for k in range(3000):
        clock[0] = k * T
        x, v, a = src.evaluate(k * T, None)
        Qs.append(x[3:])
        W.append(v[3:])
        AL.append(a[3:])
    Qs, W, AL = np.array(Qs), np.array(W), np.array(AL)
    fd = np.array([q_log(quaternion_multiply(Qs[k + 1], quaternion_conjugate(Qs[k]))) / T for k in range(len(Qs) - 1)])
    jerk = np.diff(AL, axis=0) / T  # the chart's step is phi_k = T (w_k + w_{k+1}) / 2 - j_k T^3 / 12
    np.testing.assert_allclose(fd, 0.5 * (W[1:] + W[:-1]) - jerk * T * T / 12, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.diff(W, axis=0) / T, 0.5 * (AL[1:] + AL[:-1]), atol=1e-9)
    assert np.abs(W).max() <= 0.5 + 1e-12
    assert np.abs(q_log(quaternion_multiply(Qs[-1], quaternion_conjugate(Qt)))).max() < 1e-5
    assert src.clipped == 0
    # clipped: 1 rad asked, 0.3 rad from the measured orientation taken
    src2, clock2, _ = _source(True, [0.3, 0.0, 0.5], Q0)
    src2.on_message(encode_target([0.3, 0.0, 0.5], 0, 10_000_000, q_exp(np.array([1.0, 0.0, 0.0])), 1))
    for k in range(4000):
        x, _, _ = src2.evaluate(k * T, None)
    assert src2.clipped == 1
    np.testing.assert_allclose(q_log(x[3:]), [0.3, 0.0, 0.0], atol=1e-5)


def test_position_targets_are_clipped_to_the_measured_point():
    src, clock, _ = _source(False, [0.3, 0.0, 0.5])
    src.on_message(encode_target([0.3, 0.2, 0.5], 0, 10_000_000, None, 1))  # 0.2 m away: clipped to 0.05
    for k in range(3000):
        x, _, _ = src.evaluate(k * T, None)
    assert src.clipped == 1
    np.testing.assert_allclose(x, [0.3, 0.05, 0.5], atol=1e-6)


def test_bad_target_messages_are_refused_counted_with_one_line_each():
    src, clock, lines = _source(False, [0.3, 0.0, 0.5])
    clock[0] = 1.0
    now = 1_000_000
    good = encode_target([0.3, 0.0, 0.5], now, now + 100_000, None, 1)
    bad = {
        "size": good[:-1],
        "magic": b"XXXX" + good[4:],
        "non_finite": encode_target([0.3, float("nan"), 0.5], now, now + 100_000),
        "quaternion": encode_target([0.3, 0.0, 0.5], now, now + 100_000, [1.0, 0.1, 0.0, 0.0]),  # also the kind
        "expired": encode_target([0.3, 0.0, 0.5], now - 200_000, now - 100_000),
        "expiry": encode_target([0.3, 0.0, 0.5], now, now),
    }
    for payload in bad.values():
        src.on_message(payload)
        src.on_message(payload)
    src.on_message(good)
    src.on_message(good)  # not newer: refused ("order")
    rep = src.report()
    assert rep["targets_received"] == 2 * len(bad) + 2 and rep["targets_accepted"] == 1
    assert rep["targets_refused"] == {k: 2 for k in bad} | {"order": 1}, rep
    assert len(lines) == len(bad) + 1 and all(ln.startswith("safl drive: target refused") for ln in lines)
    assert all("\n" not in ln for ln in lines)
    with pytest.raises(TargetRefused, match="unit quaternion"):
        decode_target(encode_target([0, 0, 0], 0, 1, [0.5, 0.5, 0.5, 0.6]))
    assert len(good) == TARGET_SIZE == 84
    # a pose target to a position task is refused by kind
    src.on_message(encode_target([0.3, 0.0, 0.5], now + 1, now + 100_000, [1.0, 0.0, 0.0, 0.0]))
    assert src.report()["targets_refused"]["kind"] == 1


def test_the_client_imports_no_pydrake():
    code = (
        "import sys; import safl.systems.robot_interface.target_client as c; "
        "c.encode_target([0, 0, 0], 0, 1); print('pydrake' in sys.modules, 'drake' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "False"], out
    # negative control: the same check sees the drive's side load them
    code2 = "import sys; import safl.robot_runs; print('pydrake' in sys.modules, 'drake' in sys.modules)"
    out2 = subprocess.run([sys.executable, "-c", code2], capture_output=True, text=True, check=True).stdout.split()
    assert out2 == ["True", "True"], out2


# ------------------------------------------------------------------ on the drive, in lock step
def _streamed(sc, duration_s, hz=20.0, interpolate=True, print_line=lambda s: None):
    """The lock-step run of ``sc`` with its own circle streamed at ``hz`` (its samples, 0.2 s expiry)."""
    sc = copy.deepcopy(sc)
    sc.robot_interface.target_channel = "SAFL_TARGET"
    side = build_controller_side(sc)
    traj = side.trajectory_at(side.q0)
    every = int(round(1.0 / (hz * T)))

    def sender(station, tr):
        if station.k % every == 0:
            t = station.k * station.T
            x = traj.evaluate(t)[0]
            p, Q = (x[:3], x[3:7]) if len(x) == 7 else (x, None)
            tr.publish("SAFL_TARGET", encode_target(p, int(t * 1e6), int(t * 1e6) + 200_000, Q, station.k))

    class _Step:  # negative control: the staircase of samples as x_d, with zero derivatives
        n = 3

        def step(self, x, v, a, goal, goal_v=None):
            return goal.copy(), 0 * v, 0 * a

    def no_interpolation(drive):
        drive.targets.follower = _Step()

    hook = None if interpolate else no_interpolation
    return run_in_process(sc, duration_s, before_cycle=sender, on_drive=hook, print_line=print_line)


def _max_e_after(drive, t0):
    m = drive_metrics(drive)
    from safl.analysis.runs.robot_run import drive_result

    r = drive_result(drive)
    return float(np.linalg.norm(r.e[r.t >= t0], axis=1).max()), m


def test_streamed_circle_tracks_as_the_circle_at_1_khz_short():
    """Lock step, 2 s: the circle of panda-redundant sampled at 20 Hz and streamed; max |e| after
    1.5 s within 2x of the same circle given at 1 kHz (measured 1.33x; 1.26x for 3 s / after 2 s,
    the test's first form, 8 s of the suite instead of 5.5). Negative control: the samples as a
    staircase (no interpolation: x_d jumps, zero xdot_d, xddot_d) is far outside it (3.1x)."""
    sc = load_scenario("panda-redundant")
    base, _ = run_in_process(sc, 2.0, print_line=lambda s: None)
    e_base, _ = _max_e_after(base, 1.5)
    drive, _ = _streamed(sc, 2.0)
    e_str, m = _max_e_after(drive, 1.5)
    assert drive.stop.cause.startswith("duration reached"), drive.stop
    # 20 Hz over the 2 s and the 0.5 s of the stop's damping (the sender goes on), every one taken
    assert m["targets_accepted"] == 51 and m["targets_refused"] == {} and m["targets_clipped"] == 0, m
    assert e_str <= 2.0 * e_base, (e_str, e_base)
    raw, _ = _streamed(sc, 2.0, interpolate=False)
    e_raw, _ = _max_e_after(raw, 1.5)
    assert e_raw > 2.0 * e_base, (e_raw, e_base)


@pytest.mark.slow
def test_streamed_pose_tracks_as_the_pose_path_at_1_khz():
    """Opt-in, lock step, panda-pose 3 s (the circle with the hand turning about its axis, 0.3 rad):
    its pose samples streamed at 20 Hz (unit quaternions); after 1.5 s the position and orientation
    errors within 2x of the same path at 1 kHz (measured 1.83 mm / 3.60 mrad against 1.71 / 4.06)."""
    sc = load_scenario("panda-pose")
    base, _ = run_in_process(sc, 3.0, print_line=lambda s: None)
    drive, _ = _streamed(sc, 3.0)
    assert drive.targets.report()["targets_refused"] == {} and drive.stop.cause.startswith("duration reached")

    def parts(d):
        from safl.analysis.runs.robot_run import drive_result

        r = drive_result(d)
        e = r.e[r.t >= 1.5]
        return np.linalg.norm(e[:, :3], axis=1).max(), np.linalg.norm(e[:, 3:], axis=1).max()

    (p0, o0), (p1, o1) = parts(base), parts(drive)
    assert p1 <= 2 * p0 and o1 <= 2 * o0, (p1, p0, o1, o0)
    Q = drive.log.get("x_d")[:, 3:7]
    np.testing.assert_allclose(np.linalg.norm(Q, axis=1), 1.0, atol=1e-12)


@pytest.mark.slow
def test_streamed_circle_max_e_norm_after_10s_within_2x_of_1_khz():
    """The issue's figure, lock step: ``max_e_norm_after_10s`` of the streamed circle (20 Hz) within 2x
    of the same circle at 1 kHz (measured: 0.168 mm against 0.157 mm)."""
    sc = load_scenario("panda-redundant")
    base, _ = run_in_process(sc, 12.0)
    drive, _ = _streamed(sc, 12.0)
    m0, m1 = drive_metrics(base), drive_metrics(drive)
    assert m1["max_e_norm_after_10s"] <= 2.0 * m0["max_e_norm_after_10s"], (m1, m0)


def test_expiry_holds_then_stops_damped_with_one_line():
    """Lock step: targets for 1 s, then none. The last one expires 0.2 s after it was sent; x_d holds
    (its velocity decays to zero), and target_hold_s = 0.5 s later the drive stops with its damping."""
    sc = load_scenario("panda-redundant")
    sc.robot_interface.target_channel = "SAFL_TARGET"
    side = build_controller_side(sc)
    traj = side.trajectory_at(side.q0)
    lines = []

    def sender(station, tr):
        if station.k % 50 == 0 and station.k <= 1000:
            t = station.k * station.T
            tr.publish("SAFL_TARGET", encode_target(traj.evaluate(t)[0], int(t * 1e6), int(t * 1e6) + 200_000))

    drive, station = run_in_process(sc, 5.0, before_cycle=sender, print_line=lines.append)
    stop = drive.stop
    assert stop.code == EXIT_STOPPED and stop.cause.startswith("targets:"), stop
    assert abs(stop.t - 1.7) < 0.005, stop  # expiry at 1.2 s, then 0.5 s of hold
    assert len(lines) == 1 and "damping" in lines[0], lines
    t = drive.log.get("t")[:, 0]
    xdot = drive.log.get("x_d")[:, 3:6]
    held = (t > 1.65) & (t <= 1.7)  # the follower comes to rest on the held goal (triple pole, 20 rad/s)
    assert np.abs(xdot[held]).max() < 1e-4 and np.abs(xdot[(t > 0.5) & (t < 1.0)]).max() > 1e-3
    assert drive.targets.report()["target_holds"] == 1


# ------------------------------------------------------------------ a sender in a second process
def _example_stream_in_lock_step(sc, stream_s: float) -> float:
    """max |e| of the lock-step run with ``examples/stream_targets.py``'s circle streamed at 20 Hz
    for ``stream_s``, then none (hold, stop)."""
    sys.path.insert(0, str(ROOT / "examples"))
    try:
        from stream_targets import circle_point
    finally:
        sys.path.pop(0)
    circle = dict(center=[0.3069, 0.0, 0.5903], u=[0.0, 1.0, 0.0], v=[0.0, 0.0, 1.0], radius=0.05, rate=0.5)

    def sender(station, tr):
        t = station.k * station.T
        if station.k % 50 == 0 and t < stream_s:
            p = circle_point(t, ramp_s=1.0, **circle)
            tr.publish("SAFL_TARGET", encode_target(p, int(t * 1e6), int(t * 1e6) + 200_000))

    drive, _ = run_in_process(sc, 20.0, before_cycle=sender, print_line=lambda s: None)
    assert drive.stop.cause.startswith("targets:"), drive.stop
    return _max_e_after(drive, 0.0)[0]


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_targets_streamed_from_a_second_process_over_the_bridge(tmp_path):
    """A station subprocess, the drive here, the example script streaming the circle at 20 Hz for
    1.5 s from a third process: the drive tracks the streamed x_d, then (the stream stopped) holds and
    stops damped with one line naming the targets."""
    port, tport = _free_port(), _free_port()
    env = dict(os.environ, PYTHONUNBUFFERED="1", OPENBLAS_NUM_THREADS="1")
    cfg = tmp_path / "station.yaml"  # a loaded machine's stall of the drive must not stop the robot here
    cfg.write_text("robot_interface: {station_max_stale_cycles: 0}\n")
    station = subprocess.Popen(
        [sys.executable, "-m", "safl.cli", "station", "--scenario", "panda-redundant", "--config", str(cfg)]
        + ["--bridge", f"127.0.0.1:{port}"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
    )
    sender = None
    try:
        sc = load_scenario("panda-redundant")
        ri = sc.robot_interface
        ri.target_channel = "SAFL_TARGET"
        ri.first_status_timeout_s = 60.0
        ri.watchdog_timeout_s = ri.watchdog_utime_gap_s = 5.0  # a loaded machine must not stop it
        tr = BridgeTransport("127.0.0.1", port, "drive")
        ttr = BridgeTransport("127.0.0.1", tport, "station")
        lines = []
        drive = make_drive(sc, tr, duration_s=20.0, print_line=lines.append, targets_transport=ttr)
        started = []

        def start_sender():  # once the drive answers statuses (targets sent before would be void on arrival)
            while drive.log.n == 0 and not drive.done:
                time.sleep(0.01)
            args = [sys.executable, str(ROOT / "examples" / "stream_targets.py"), "--port", str(tport)]
            started.append(
                subprocess.Popen(
                    args + ["--duration", "1.5"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
                )
            )

        thread = threading.Thread(target=start_sender, daemon=True)
        thread.start()
        stop = run_drive(drive, report_timeout_s=1.0, targets_transport=ttr)
        tr.close()
        ttr.close()
        thread.join(timeout=10)
        sender = started[0]
        out, err = sender.communicate(timeout=30)
        assert "sent 30 targets" in out, (out, err)
        rep = drive.targets.report()
        assert rep["targets_accepted"] >= 25 and rep["targets_refused"] == {} and rep["targets_clipped"] == 0, rep
        assert stop.code == EXIT_STOPPED and stop.cause.startswith("targets:"), stop
        assert len(lines) == 1 and "damping" in lines[0], lines
        # tracked as in lock step: the same stream (the example's circle, 20 Hz for 1.5 s) in one process
        e, _ = _max_e_after(drive, 0.0)
        e_lock = _example_stream_in_lock_step(sc, 1.5)
        assert e <= 1.5 * e_lock + 1e-3 and e < 0.05, (e, e_lock)  # (both: the AFL's start from zero estimates)
        x_d = drive.log.get("x_d")
        assert np.linalg.norm(x_d[-1, :3] - x_d[0, :3]) > 5e-3  # it moved with the stream
        assert np.abs(x_d[-50:, 3:6]).max() < 0.05 * np.abs(x_d[:, 3:6]).max()  # held: coming to rest
    finally:
        for p in (station, sender):
            if p is not None:
                p.kill()
                p.wait(timeout=10)


@pytest.mark.slow
def test_ruckig_backend_keeps_the_bounds_of_the_same_config(rng):
    """Opt-in (the extra safl[ruckig]): ruckig's online generator behind the same interface keeps
    |v| <= V, |a| <= A, |j| <= J on the jittery stream of the follower's test (it is time-optimal:
    bang-bang jerk, so its (v_{k+1} - v_k) / T differs from (a_k + a_{k+1}) / 2 by up to J T / 4,
    where the jerk-limited follower's is exact; benchmarks/bench_targets.py has the figures)."""
    pytest.importorskip("ruckig")
    from safl.systems.robot_interface.targets import RuckigFollower

    V, A, J = np.array([0.25, 0.5, 0.1]), np.array([2.5, 1.0, 5.0]), np.array([100.0, 30.0, 500.0])
    f = RuckigFollower(V, A, J, 20.0, T, 3)
    goals, g = [], np.zeros(3)
    for k in range(6000):
        if k % 50 == 0:
            g = rng.uniform(-0.1, 0.1, 3) if (k // 1000) % 2 == 0 else g + rng.normal(0.0, 0.003, 3)
        goals.append(g.copy())
    X, Vs, As = _follow(f, goals)
    jerk = np.diff(As, axis=0) / T
    assert np.all(np.abs(Vs) <= V * (1 + 1e-9)) and np.all(np.abs(As) <= A * (1 + 1e-9))
    assert np.all(np.abs(jerk) <= J * (1 + 1e-6))
    fd = np.abs(np.diff(Vs, axis=0) / T - 0.5 * (As[1:] + As[:-1]))
    assert np.all(fd <= J * T / 4 * (1 + 1e-6)) and fd.max() > 0.1 * J.min() * T  # not exact: the control
