"""The drive's lean cycle (systems/robot_interface/wire.py, PandaDrive(lean=True)) against the cycle
before it (lcm message objects, Drake's kinematics, the controller's periodic event), and the
newest-status rule: a batch of queued statuses answered by its newest, the controller advanced
by the elapsed robot time (against the numpy path of the sampled controller)."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from safl.models.scenarios.io import load_scenario
from safl.systems.control.sampled import SampledTaskSpaceController
from safl.systems.robot_interface.drive import finish_cycle
from safl.systems.robot_interface.lcm import (
    BadStatus,
    IiwaMessages,
    LcmTransport,
    PandaMessages,
    WrongJointCount,
    make_iiwa_status,
    make_status,
)
from safl.systems.robot_interface.realtime import limit_rate
from safl.systems.robot_interface.wire import lean_codec

from safl.robot_runs import make_drive, make_station


@pytest.mark.parametrize("kind", ["panda", "iiwa"])
def test_lean_codec_equals_the_lcm_messages(rng, kind):
    """Decoded from the bytes: utime, [q; v] in controller order (a shuffled joint map), mode and
    success rate equal to the lcm objects' at random statuses; every malformed status raises the
    full parser's error (same type, same line); the encoder's bytes are make_command's. Negative
    control: one flipped byte of q is seen."""
    if kind == "panda":
        msgs, make = PandaMessages(), make_status
    else:
        msgs, make = IiwaMessages(tuple(f"joint{i}" for i in range(1, 7))), make_iiwa_status
    n = len(msgs.joints)
    index = rng.permutation(n)
    dec, enc = lean_codec(msgs, index)
    for _ in range(20):
        q, v, tau = rng.normal(size=n), rng.normal(size=n), rng.normal(size=n)
        utime = int(rng.integers(0, 2**40))
        data = make(utime, q, v, tau, tau, float(rng.random()))
        s = msgs.parse_status(data, n)
        u, x, mode, rate = dec.decode(data)
        want = np.concatenate([np.asarray(msgs.positions(s))[index], np.asarray(msgs.velocities(s))[index]])
        assert u == s.utime and mode == msgs.mode(s)
        np.testing.assert_array_equal(x, want)
        assert rate == msgs.success_rate(s) or (np.isnan(rate) and np.isnan(msgs.success_rate(s)))
        assert enc.encode(utime, tau) == msgs.make_command(utime, tau)
    flipped = bytearray(data)
    flipped[dec._q + 3] ^= 0x10
    assert not np.array_equal(dec.decode(bytes(flipped))[1], x)  # negative control
    q[2] = np.nan
    bad = {
        "non-finite": make(5, q, v, tau, tau, 1.0),
        "negative utime": make(-1, np.zeros(n), v, tau, tau, 1.0),
        "short": data[:-3],
        "joint count": make(5, np.zeros(n + 1), np.zeros(n + 1), np.zeros(n + 1), np.zeros(n + 1), 1.0),
        "fingerprint": b"\0" * 8 + data[8:],
    }
    for name, payload in bad.items():
        with pytest.raises(BadStatus) as full:
            msgs.parse_status(payload, n)
        with pytest.raises(BadStatus) as lean:
            dec.decode(payload)
        assert type(lean.value) is type(full.value) and str(lean.value) == str(full.value), name
    assert isinstance(full.value, BadStatus) and not isinstance(full.value, WrongJointCount)
    if kind == "panda":  # a mode that does not accept commands is reported
        from drake import lcmt_panda_status

        data = make_status(7, np.zeros(n), v, tau, tau, 1.0, mode=lcmt_panda_status.kReflex)
        assert dec.decode(data)[2] == msgs.mode(msgs.parse_status(data, n)) == lcmt_panda_status.kReflex


def _recorded(scenario, seconds):
    """Statuses of a lock-step station + drive run of ``seconds``."""
    tr = LcmTransport("memq://")
    statuses = []
    station = make_station(scenario, tr, print_line=lambda s: None)
    drive = make_drive(scenario, tr, duration_s=seconds, print_line=lambda s: None)
    tr.subscribe(drive._status_channel, statuses.append)
    while not drive.done:
        station.cycle()
        tr.handle(0.0)
    return statuses


class _Sink:
    def __init__(self):
        self.commands = []

    def subscribe(self, channel, handler):
        pass

    def publish(self, channel, payload):
        self.commands.append(payload)


def _with_full_K_r(sc):
    """``sc`` with ``K_r = diag(K_r) + c 1 1^T`` (``c`` a fifth of its smallest entry): a full
    symmetric positive definite matrix, row by row (systems/control/feedback_gain.py)."""
    K = np.asarray(sc.gains.K_r, dtype=float)
    sc.gains.K_r = [float(v) for v in (np.diag(K) + 0.2 * K.min() * np.ones((K.size, K.size))).reshape(-1)]
    return sc


@pytest.mark.parametrize("scenario", ["panda-redundant", "panda-pose", "panda-redundant, full K_r"])
def test_lean_cycle_answers_as_the_cycle_before(scenario):
    """0.3 s of recorded statuses replayed through a lean drive and a drive on the cycle before:
    the same command bytes for every status, the same logs (t, q, v, tau, x_d, |z|, premises;
    |z| to round-off: the compiled pose error against Drake's). Negative control: one status
    moved by 1 mrad changes the answers. With a full ``K_r`` the same, and the commands differ
    from those of its diagonal alone."""
    sc = load_scenario(scenario.split(",")[0])
    if scenario.endswith("full K_r"):
        sc = _with_full_K_r(sc)
    statuses = _recorded(copy.deepcopy(sc), 0.3)
    runs = {}
    for lean in (True, False):
        sink = _Sink()
        drive = make_drive(copy.deepcopy(sc), sink, duration_s=0.3, print_line=lambda s: None, lean=lean)
        assert (drive._decoder is not None) == lean and (drive._chain is not None) == lean
        for payload in statuses:
            drive.on_status(payload)
        runs[lean] = drive, sink.commands
    (lean, c_lean), (ref, c_ref) = runs[True], runs[False]
    assert len(c_lean) >= 300 and c_lean == c_ref  # (the run, then the stop's damping commands)
    for name in ("t", "q", "v", "tau", "tau_commanded", "x_d", "utime", "premises"):
        np.testing.assert_array_equal(lean.log.get(name), ref.log.get(name), err_msg=name)
    np.testing.assert_allclose(lean.log.get("z"), ref.log.get("z"), rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(lean.estimates.get("estimates"), ref.estimates.get("estimates"))
    # negative control: a status 1 mrad off changes the command that answers it
    msgs = lean.messages
    s = msgs.parse_status(statuses[10], lean.num_message_joints)
    q = np.asarray(msgs.positions(s)) + 1e-3
    moved = make_status(s.utime, q, msgs.velocities(s), s.joint_torque_desired, s.joint_torque, 1.0)
    sink = _Sink()
    other = make_drive(copy.deepcopy(sc), sink, duration_s=0.3, print_line=lambda s: None)
    for payload in statuses[:10] + [moved]:
        other.on_status(payload)
    assert sink.commands[:10] == c_lean[:10] and sink.commands[10] != c_lean[10]
    if scenario.endswith("full K_r"):  # the coupling is in the commands
        diag = load_scenario(scenario.split(",")[0])
        sink = _Sink()
        other = make_drive(diag, sink, duration_s=0.3, print_line=lambda s: None)
        for payload in statuses[:10]:
            other.on_status(payload)
        assert sink.commands[:10] != c_lean[:10]


def test_newest_status_of_a_batch_and_the_elapsed_step():
    """Statuses 2 and 3 queued with 4 on the transport: the drive answers only 4 (two counted in
    skipped_queued, one command; unanswered_longest_run 2), and the controller advances by the
    elapsed 3 ms: the numpy path of the sampled controller (compiled=False) stepped with period
    = 3 T from the state after status 1 gives the drive's state to 1e-12. Negative control: one
    period is not it."""
    sc = load_scenario("panda-redundant")
    tr = LcmTransport("memq://")
    commands = []
    drive = make_drive(copy.deepcopy(sc), tr, duration_s=1.0, print_line=lambda s: None)
    tr.subscribe(drive._command_channel, commands.append)
    q0, z = np.asarray(drive.side.q0, float), np.zeros(7)
    rng = np.random.default_rng(3)

    payloads = [make_status(1000 * k, q0 + 1e-3 * k, rng.normal(scale=0.05, size=7), z, z, 1.0) for k in range(5)]
    for k in (0, 1):
        tr.publish(drive._status_channel, payloads[k])
        tr.handle(0.0)
    assert len(commands) == 2 and drive.skipped_queued == 0
    from safl.analysis.runs.robot_run import unanswered_longest_run

    assert unanswered_longest_run(drive) == 0  # negative control: every status answered
    state1 = drive._state.copy()
    for payload in payloads[2:]:
        tr.publish(drive._status_channel, payload)
    tr.handle(0.0)
    assert len(commands) == 3 and drive.skipped_queued == 2 and drive.skipped_statuses == 2 and drive.log.n == 3
    # the two unanswered statuses are the drive's longest run without a command (0 before them)
    from safl.analysis.runs.robot_run import unanswered_longest_run

    assert unanswered_longest_run(drive) == 2
    assert drive.log.get("utime")[-1, 0] == 4000
    s4 = PandaMessages.parse_status(payloads[4], 7)
    x4 = np.concatenate([s4.joint_position, s4.joint_velocity])
    c = drive.controller
    T = c.period_s
    desired = np.concatenate(drive.trajectory.evaluate(4e-3))
    oracle = SampledTaskSpaceController(
        c.kinematics, c.law, c.compensator, c.K_r, period_s=T, initial_estimates=c.initial_estimates(), compiled=False
    )
    want = oracle.step(state1, x4, desired, 4e-3, period=3 * T)
    np.testing.assert_allclose(drive._state, want, rtol=1e-12, atol=1e-12)
    one = oracle.step(state1, x4, desired, 4e-3)
    theta = c.state_layout.theta
    assert not np.allclose(drive._state[theta], one[theta], rtol=1e-12, atol=1e-12)  # negative control
    # the cycle before (the controller's own step off the event) answers the same batch alike
    tr2, commands2 = LcmTransport("memq://"), []
    ref = make_drive(copy.deepcopy(sc), tr2, duration_s=1.0, print_line=lambda s: None, lean=False)
    tr2.subscribe(ref._command_channel, commands2.append)
    for batch in (payloads[:1], payloads[1:2], payloads[2:]):
        for payload in batch:
            tr2.publish(ref._status_channel, payload)
        tr2.handle(0.0)
    assert ref.skipped_queued == 2 and len(commands2) == 3
    np.testing.assert_allclose(ref._cc.get_discrete_state(0).get_value(), want, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("guard", ["joint limit", "workspace"])
def test_lean_guards_stop_with_the_words_of_the_cycle_before(guard):
    """A status near a joint limit (or a task point beyond the workspace radius) stops the lean
    drive with the same one line as the cycle before (the compiled check hands over to the
    worded guard); negative control: the status before it is answered by both."""
    sc = load_scenario("panda-redundant")
    causes = []
    for lean in (True, False):
        sink = _Sink()
        drive = make_drive(copy.deepcopy(sc), sink, duration_s=1.0, print_line=lambda s: None, lean=lean)
        q0, z = np.asarray(drive.side.q0, float), np.zeros(7)
        q = q0.copy()
        if guard == "joint limit":
            q[3] = drive.q_upper[3] - 0.5 * drive.cfg.joint_limit_margin_rad
        else:
            drive.cfg.workspace_radius_m = 1e-3
            q[0] += 0.05  # about 1.5 cm at the hand
        drive.on_status(make_status(0, q0, z, z, z, 1.0))
        assert drive.stop is None and len(sink.commands) == 1  # negative control: answered
        drive.on_status(make_status(1000, q, z, z, z, 1.0))
        assert drive.stop is not None
        causes.append(drive.stop.cause)
    assert causes[0] == causes[1] and causes[0].startswith(f"{guard}:"), causes


def test_the_compiled_limit_equals_the_numpy_clip_and_rate_limit(rng):
    """``clip_and_limit_rate`` against ``np.minimum(np.maximum(...))`` + ``limit_rate`` bit for
    bit: random torques beyond the limits and the rate step, equal operands, signed zeros and
    NaN; negative control: without the rate limit the result differs."""
    from safl.systems.robot_interface.drive import clip_and_limit_rate
    from safl.systems.robot_interface.realtime import limit_rate

    tau_max = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
    step = 1e-3 * 1000.0
    for k in range(200):
        tau = rng.normal(0.0, 60.0, 7)
        last = rng.normal(0.0, 5.0, 7)
        if k % 4 == 1:
            tau[:3] = tau_max[:3]  # at the limit
            last[3:5] = [-0.0, 0.0]
            tau[3:5] = [0.0, -0.0]  # signed zeros
        if k % 4 == 2:
            tau[rng.integers(7)] = np.nan
        want = limit_rate(step, np.minimum(np.maximum(tau, -tau_max), tau_max), last)
        got = clip_and_limit_rate(tau, -tau_max, tau_max, step, last, np.empty(7))
        assert got.tobytes() == want.tobytes(), (tau, last, got, want)
    tau, last = np.full(7, 10.0), np.zeros(7)
    loose = clip_and_limit_rate(tau, -tau_max, tau_max, 1e9, last, np.empty(7))  # the negative control
    assert loose.tobytes() != limit_rate(step, np.minimum(np.maximum(tau, -tau_max), tau_max), last).tobytes()


@pytest.mark.parametrize("failing", [(), ("saturation",), ("projection",), ("saturation", "projection")])
def test_finish_cycle_is_the_premises_and_the_limits(rng, failing):
    """The lean cycle's compiled pass after the update (finish_cycle) against its parts done
    independently in numpy, on a state of the sampled controller's layout [theta; tau_applied;
    tau_pending; r; sigma]: the command clipped to the limits then rate limited
    (realtime.limit_rate), |e|^2, |z| = sqrt(|e|^2 + |r|^2), and the mask of a torque beyond its
    limit (bit 0) and an estimate outside its box (bit 1). Negative control: the premise that
    is made to fail is seen, and the mask of the state without it differs."""
    n, ne, m = 7, 40, 3
    theta = rng.uniform(-1.0, 1.0, ne)
    lower, upper = np.full(ne, -2.0), np.full(ne, 2.0)
    tau_max = rng.uniform(20.0, 80.0, n)
    tau_c = rng.uniform(-0.5, 0.5, n) * tau_max
    if "saturation" in failing:
        tau_c[2] = 1.5 * tau_max[2]
    if "projection" in failing:
        theta[17] = upper[17] + 0.1
    r, e = rng.normal(size=n), rng.normal(scale=1e-3, size=m)
    state = np.concatenate([theta, tau_c, rng.normal(size=n), r, [0.3]])
    tau_last, step = rng.uniform(-0.5, 0.5, n) * tau_max, 1.0
    out = np.empty(n + 2)
    mask = finish_cycle(state, ne, ne, ne + 2 * n, n, e, tau_max, -tau_max, lower, upper, step, tau_last, out)
    want_tau = limit_rate(step, np.minimum(np.maximum(tau_c, -tau_max), tau_max), tau_last)
    np.testing.assert_array_equal(out[:n], want_tau)
    np.testing.assert_allclose(out[n], float(np.sum(e**2)), rtol=1e-15)
    np.testing.assert_allclose(out[n + 1], float(np.sqrt(np.sum(e**2) + np.sum(r**2))), rtol=1e-15)
    want_mask = int(np.any(np.abs(tau_c) > tau_max)) | 2 * int(np.any((theta < lower) | (theta > upper)))
    assert mask == want_mask == ("saturation" in failing) | 2 * ("projection" in failing)
    # no bounded estimates (an empty box): bit 1 never set
    assert finish_cycle(
        state, ne, ne, ne + 2 * n, n, e, tau_max, -tau_max, np.zeros(0), np.zeros(0), step, tau_last, out
    ) == int("saturation" in failing)
