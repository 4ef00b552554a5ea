"""Section VI closed loop (known Jacobian): the 60 s paper scenario for AFL and PD, the
accuracy convergence of the figures of merit, and (slow) 600 s soaks."""

import numpy as np
import pytest
import safl.systems.monitors.guard as guard_module
from safl.analysis.runs.metrics import boundary_layer_time, compute_metrics, outer_set_violation
from safl.analysis.runs.simulation import SimulationDivergedError, simulate
from safl.models.scenarios.io import load_scenario


def run(controller="afl", duration=None, accuracy=None, scheme=None):
    s = load_scenario("known-jacobian")
    s.controller = controller
    if duration is not None:
        s.duration_s = duration
    if accuracy is not None:
        s.simulator.accuracy = accuracy
    if scheme is not None:
        s.simulator.integration_scheme = scheme
    res = simulate(s)
    return res, compute_metrics(res)


@pytest.fixture(scope="module")
def paper_runs():
    """The committed 60 s scenario (default seed, Radau3 at 1e-3) for both controllers."""
    return {c: run(c) for c in ("afl", "pd")}


def check_estimates_in_outer_set(res):
    lo, hi = res.estimate_lower, res.estimate_upper
    assert res.estimates.shape[1] == lo.size == 45 * 2 + 2 * 30
    assert np.all(res.estimates >= lo) and np.all(res.estimates <= hi)
    assert outer_set_violation(res.estimates, lo, hi) == 0.0


def test_paper_scenario_afl_tracks_below_1mm_and_quarter_of_pd(paper_runs):
    (ra, ma), (_, mp) = paper_runs["afl"], paper_runs["pd"]
    assert ma["sim_time_s"] == pytest.approx(60.0, abs=1e-9) and mp["sim_time_s"] == pytest.approx(60.0, abs=1e-9)
    assert ma["max_e_norm_after_10s"] < 1e-3
    assert ma["max_e_norm_after_10s"] <= 0.25 * mp["max_e_norm_after_10s"]
    assert ma["int_e2"] < mp["int_e2"]
    # independent recomputation of the logged-sample peak
    en = np.linalg.norm(ra.e, axis=1)
    assert ma["max_e_norm_after_10s_logged"] == pytest.approx(en[ra.t >= 10.0].max(), rel=1e-12)
    # the peak on the reconstructed 10 ms grid cannot be (much) below the sampled one
    assert ma["max_e_norm_after_10s"] >= ma["max_e_norm_after_10s_logged"] * (1 - 1e-6)
    # same trajectory, same plant: the two runs track the same x_d
    np.testing.assert_allclose(ra.x_d[0], [0.65, 0.25], rtol=0, atol=1e-15)
    # the torque stays in a physical range (Table I: 7.82 N m nominal at the joint)
    assert ma["max_tau_abs"] < 7.82


def test_paper_scenario_estimates_stay_in_outer_set(paper_runs):
    ra, ma = paper_runs["afl"]
    check_estimates_in_outer_set(ra)
    # the projection never acts in the paper run: every estimate stays in its inner set
    # (measured: max |estimate| 1.28, the inner bound of w_hat is w_max - w_layer = 95), so no
    # time is spent in a boundary layer
    pc = ra.scenario.gains.projection
    assert ma["max_estimate_abs"] < pc.w_max - pc.w_layer
    assert ma["boundary_layer_time_s"] == 0.0
    # the metric counts layer time where there is some: a box tightened to |w_hat| <= 1.25 with a
    # 0.1 layer, against a loop over the logged steps (left-point rule)
    lo, hi, layer = ra.estimate_lower.copy(), ra.estimate_upper.copy(), ra.estimate_layer.copy()
    nw = 45 * 2
    lo[:nw], hi[:nw], layer[:nw] = -1.25, 1.25, 0.1
    expected = sum(ra.t[k + 1] - ra.t[k] for k in range(len(ra.t) - 1) if np.any(np.abs(ra.estimates[k, :nw]) > 1.15))
    assert expected > 1.0  # measured: some w_hat entry is above 1.15 for part of the run
    assert boundary_layer_time(ra.t, ra.estimates, lo, hi, layer) == pytest.approx(expected, rel=1e-12)
    rp, mp = paper_runs["pd"]
    assert rp.estimates.shape[1] == 0 and mp["max_estimate_abs"] == 0.0


def test_paper_scenario_error_decreases_after_transient(paper_runs):
    ra, _ = paper_runs["afl"]
    en = np.linalg.norm(ra.e, axis=1)
    early = en[(ra.t >= 0.0) & (ra.t < 10.0)].max()
    late = en[ra.t >= 50.0].max()
    assert late < 0.5 * early


# accuracy sweep: int_e2 and int_tau2 of a 20 s AFL run at decreasing accuracy (Radau3)
SWEEP = (1e-2, 1e-3, 1e-4, 1e-5)


@pytest.fixture(scope="module")
def accuracy_sweep():
    return {acc: run("afl", duration=20.0, accuracy=acc, scheme="radau3")[1] for acc in SWEEP}


@pytest.mark.parametrize("key", ["int_e2", "int_tau2"])
def test_metrics_converge_as_accuracy_is_tightened(accuracy_sweep, key):
    ref = accuracy_sweep[SWEEP[-1]][key]
    dev = {acc: abs(accuracy_sweep[acc][key] - ref) / ref for acc in SWEEP[:-1]}
    # the default 1e-3 is within 1 % of the tightest run
    assert dev[1e-3] < 0.01
    # every looser run is within 1 %, and the deviation does not grow as accuracy tightens
    # (measured: all of 1e-2..1e-4 are within ~4e-5 of 1e-5, so their order is round-off
    # level; the factor 2 keeps the check about growth, not about that order)
    assert all(d < 0.01 for d in dev.values())
    assert dev[1e-4] <= 2.0 * max(dev[1e-2], dev[1e-3])


@pytest.mark.slow
@pytest.mark.parametrize("key", ["int_e2", "int_tau2"])
def test_metrics_converge_to_tightest_accuracy_slow(key):
    """Adds 1e-6: the deviation of 1e-5 from it is far below that of the looser runs."""
    vals = {acc: run("afl", duration=20.0, accuracy=acc)[1][key] for acc in (1e-2, 1e-3, 1e-4, 1e-5, 1e-6)}
    dev = {acc: abs(v - vals[1e-6]) / vals[1e-6] for acc, v in vals.items() if acc != 1e-6}
    assert dev[1e-3] < 0.01
    assert dev[1e-5] < 0.2 * max(dev[1e-2], dev[1e-3], dev[1e-4])


@pytest.mark.slow
def test_600s_soak_is_stable():
    (ra, ma), (_, mp) = run("afl", duration=600.0), run("pd", duration=600.0)
    assert ma["sim_time_s"] == pytest.approx(600.0, abs=1e-9)
    assert ma["max_e_norm_after_10s"] < 1e-3
    assert ma["max_e_norm_after_10s"] <= 0.25 * mp["max_e_norm_after_10s"]
    check_estimates_in_outer_set(ra)
    # no slow drift: the last 60 s are no worse than the first 60 s after the transient
    en = np.linalg.norm(ra.e, axis=1)
    assert en[ra.t >= 540.0].max() <= 1.1 * en[(ra.t >= 10.0) & (ra.t < 70.0)].max()


def test_benchmark_script_runs_and_reports_every_field():
    """Smoke test of benchmarks/bench_paper_scenario.py (structure only, no timing limits)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_paper_scenario.py"
    spec = importlib.util.spec_from_file_location("bench_paper_scenario", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    result = bench.run_benchmark(repeats=1, duration=1.0, calls=10)
    table = bench.format_table(result)
    for label in (
        "real-time factor",
        "derivative evaluations",
        "controller Eval + CalcTimeDerivatives",
        "law + compensator + torque (15)",
    ):
        assert label in table
    afl = result["closed_loop"][0]
    assert afl["controller"] == "afl" and afl["sim_time_s"] == pytest.approx(1.0, abs=1e-9)
    assert afl["derivative_evaluations"] > 0 and afl["wall_time_s_median"] > 0
    for row in result["per_call"]:
        for key in (
            "system_eval_plus_derivatives_us",
            "law_evaluate_us",
            "compensator_evaluate_us",
            "law_plus_compensator_us",
        ):
            assert np.isfinite(row[key]) and row[key] > 0


def test_fine_grid_error_reconstruction_matches_logged_error_at_the_steps(paper_runs):
    """Hermite interpolation is exact at the nodes: the true error rebuilt at the logged
    step times equals the controller's logged e (an independent path: plant FK + x_d)."""
    from safl.analysis.runs.simulation import hermite_positions

    ra, _ = paper_runs["afl"]
    q_nodes = hermite_positions(ra.t, ra.q, ra.v, ra.t[:-1])
    np.testing.assert_allclose(q_nodes, ra.q[:-1], rtol=0, atol=1e-12)
    # between the nodes, the grid error stays within the neighbouring samples' envelope
    # up to the variation of e over one step (a smoothness check of the reconstruction)
    en_fine = np.linalg.norm(ra.e_fine, axis=1)
    en = np.linalg.norm(ra.e, axis=1)
    assert ra.t_fine[0] == ra.t[0] and ra.t_fine[-1] == pytest.approx(ra.t[-1])
    assert np.max(en_fine[ra.t_fine >= 10]) <= 1.05 * np.max(en[ra.t >= 10])
    # negative control: a reconstruction with zero velocities (linear-in-nothing, piecewise
    # constant derivative) is measurably different from the Hermite one mid-step
    mid = 0.5 * (ra.t[:-1] + ra.t[1:])
    q_h = hermite_positions(ra.t, ra.q, ra.v, mid)
    q_0 = hermite_positions(ra.t, ra.q, np.zeros_like(ra.v), mid)
    assert np.max(np.abs(q_h - q_0)) > 1e-6


def test_peak_metric_does_not_depend_on_the_step_cap(paper_runs):
    """The reconstructed-grid peak at the default 0.5 s step cap agrees with a run capped
    at 0.02 s (where the per-step samples are dense) to 0.5 %."""
    _, ma = paper_runs["afl"]
    s = load_scenario("known-jacobian")
    s.simulator.max_step_size = 0.02
    dense = compute_metrics(simulate(s))
    assert ma["max_e_norm_after_10s"] == pytest.approx(dense["max_e_norm_after_10s"], rel=5e-3)
    assert dense["max_e_norm_after_10s_logged"] == pytest.approx(dense["max_e_norm_after_10s"], rel=5e-3)


def test_divergence_guard_on_a_discrete_plant_and_at_the_end(monkeypatch):
    """The guard checks every MONITOR_PERIOD_S of simulated time (every 10th step of a 1 ms
    discrete plant): a run whose error passes a 1 mm limit still stops mid-run with the
    one-line message; with checks disabled during the run (period 1e9 s), the check after
    the last step still reports it. Negative control: the scenario's own limit completes."""
    import safl.analysis.runs.simulation as sim

    sc = load_scenario("known-jacobian-discrete")
    sc.duration_s = 0.5
    sc.max_task_error_m = 1e-3
    with pytest.raises(SimulationDivergedError, match=r"exceeded max_task_error_m = 0.001 m at t = ") as info:
        simulate(sc)
    t_trip = float(str(info.value).split("at t = ")[-1].split(" s")[0])
    assert 0.0 < t_trip < 0.5 and "\n" not in str(info.value)
    monkeypatch.setattr(sim, "MONITOR_PERIOD_S", 1e9)
    monkeypatch.setattr(guard_module, "MONITOR_PERIOD_S", 1e9)  # the discrete loop's guard
    with pytest.raises(SimulationDivergedError, match=r"at t = 0.5 s"):
        simulate(sc)
    sc.max_task_error_m = load_scenario("known-jacobian-discrete").max_task_error_m
    assert simulate(sc).sim_time_s == pytest.approx(0.5)


@pytest.mark.parametrize("name", ["known-jacobian", "known-jacobian-discrete"])
def test_divergence_guard_tripping_mid_run_raises_with_time_and_threshold(name):
    """The guard trips after t = 0 (|e| grows past a 1 mm limit during the transient) and the
    run stops with SimulationDivergedError naming the signal, the threshold and the time; a
    guard that named the Python controller instead of the diagram would crash the process
    here (the test would not report at all). The discrete loop's guard is the
    DivergenceGuard inside its diagram, the continuous loop's the simulator's monitor."""
    sc = load_scenario(name)
    sc.duration_s = 5.0
    sc.max_task_error_m = 1e-3
    with pytest.raises(SimulationDivergedError) as info:
        simulate(sc)
    msg = str(info.value)
    assert "exceeded max_task_error_m = 0.001 m" in msg and "\n" not in msg
    t_trip = float(msg.split("at t = ")[-1].split(" s")[0])
    assert 0.0 < t_trip < 5.0
    # negative control: with the scenario's own limit the same run completes
    sc.max_task_error_m = load_scenario(name).max_task_error_m
    assert simulate(sc).sim_time_s == pytest.approx(5.0)


def test_discrete_loop_carries_its_guard():
    """The loop without continuous state holds a DivergenceGuard: embedded in a larger
    diagram and run by a plain Simulator (no monitor, no runner code) it still stops with
    the guard's one-line message; the guard reports progress every 10 ms of simulated time
    (throttled by wall time); a continuous loop has no guard system (its monitor guards)."""
    import safl.analysis.runs.simulation as simulation
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
    from pydrake.systems.framework import DiagramBuilder

    sc = load_scenario("known-jacobian-discrete")
    sc.duration_s, sc.max_task_error_m = 1.0, 1e-3
    loop = simulation.build_closed_loop(sc)
    assert loop.guard is not None and loop.diagram.num_continuous_states() == 0
    outer = DiagramBuilder()
    outer.AddNamedSystem("closed_loop", loop.diagram)
    sim = Simulator(outer.Build())
    ApplySimulatorConfig(sc.simulator, sim)
    pc = loop.plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    for k, j in enumerate(loop.arm.joints):
        j.set_angle(pc, sc.robot.q0[k])
    with pytest.raises(RuntimeError, match=r"exceeded max_task_error_m = 0.001 m at t = 0\.0\d+ s"):
        sim.AdvanceTo(sc.duration_s)
    assert sim.get_context().get_time() < 0.1  # stopped at the trip, not at the end
    seen = []
    period = simulation.PROGRESS_PERIOD_S
    simulation.PROGRESS_PERIOD_S = guard_module.PROGRESS_PERIOD_S = 0.0
    try:
        sc.max_task_error_m = 0.5
        simulate(sc, progress=seen.append)
    finally:
        simulation.PROGRESS_PERIOD_S = guard_module.PROGRESS_PERIOD_S = period
    assert len(seen) >= 100 and seen == sorted(seen) and seen[-1] == pytest.approx(1.0)
    np.testing.assert_allclose(np.diff(seen[:-1]), 0.01, atol=1e-9)
    assert simulation.build_closed_loop(load_scenario("known-jacobian")).guard is None


def test_decimated_logging_keeps_the_figures_of_merit_of_a_discrete_plant():
    """log_period_s = 10 ms beside the 1 ms discrete plant: the quadrature (int_e2, int_tau2)
    and the final error are the same numbers, the logs hold every 10th sample; a bad
    period is refused by name before anything runs."""
    sc = load_scenario("known-jacobian-discrete")
    assert sc.log_period_s == 0.01  # the committed scenario logs every 10 ms (CHANGELOG)
    sc.duration_s, sc.log_period_s = 0.2, 0.0
    every, decimated = simulate(sc), simulate(sc, log_period_s=0.01)
    assert decimated.int_e2 == every.int_e2 and decimated.int_tau2 == every.int_tau2
    np.testing.assert_array_equal(decimated.e_final, every.e_final)
    assert len(every.t) == 201 and len(decimated.t) == 21  # negative control: the logs do differ
    np.testing.assert_allclose(decimated.t, every.t[::10], rtol=0, atol=1e-12)
    np.testing.assert_allclose(decimated.e, every.e[::10], rtol=0, atol=1e-15)
    for bad in (0.0, -1e-3, float("nan")):
        with pytest.raises(ValueError, match="log_period_s"):
            simulate(sc, log_period_s=bad)


@pytest.mark.parametrize("name", ["known-jacobian-discrete", "panda-pose"])
def test_sampled_loop_logs_five_series_from_two_loggers(monkeypatch, name):
    """The sampled controller's loop logs e, x from its [e; x] port and r, sigma_min and the
    estimates as rows of its state port (two loggers in place of five Python-evaluated ones,
    models/assembly/closed_loop.py): the series are bit for bit those of Drake's loggers on the
    five ports themselves (the loop built without the two ports). Negative control: rows off
    by one (an injected slicing bug) are caught."""
    from safl.models.assembly.closed_loop import LogSlice
    from safl.systems.control.sampled import SampledTaskSpaceController

    sc = load_scenario(name)
    sc.duration_s, sc.log_period_s = 0.2, 0.0
    sc.sim_to_real.period_s = sc.sim_to_real.period_s or 1e-3
    sliced = simulate(sc, keep_diagram=True)
    assert isinstance(sliced.closed_loop.loggers["r"], LogSlice)
    with monkeypatch.context() as mp:
        mp.delattr(SampledTaskSpaceController, "get_output_port_controller_state")
        ported = simulate(sc, keep_diagram=True)
    assert not isinstance(ported.closed_loop.loggers["r"], LogSlice)
    for field in ("t", "e", "x", "r", "sigma_min", "estimates"):
        np.testing.assert_array_equal(getattr(sliced, field), getattr(ported, field), err_msg=field)
    original = LogSlice.__init__

    def off_by_one(self, sink, rows):  # (the slices that start at row 0 kept)
        original(self, sink, slice(max(rows.start - 1, 0), rows.stop - 1) if rows.start else rows)

    with monkeypatch.context() as mp:
        mp.setattr(LogSlice, "__init__", off_by_one)
        shifted = simulate(sc)
    assert not np.array_equal(shifted.r, ported.r) and not np.array_equal(shifted.x, ported.x)


@pytest.mark.parametrize("name", ["known-jacobian", "known-jacobian-discrete"])
def test_ctrl_c_keeps_the_partial_run(name):
    """A KeyboardInterrupt during the integration (here raised from the progress callback at
    t >= 1 s: the monitor's, or the discrete loop's guard's) ends the run early with its logs
    up to the last step and ``interrupted``."""
    sc = load_scenario(name)
    sc.duration_s = 5.0
    seen = []

    def progress(t):
        seen.append(t)
        if t >= 1.0:
            raise KeyboardInterrupt

    import safl.analysis.runs.simulation as simulation

    period = simulation.PROGRESS_PERIOD_S
    simulation.PROGRESS_PERIOD_S = guard_module.PROGRESS_PERIOD_S = 0.0  # report after every step
    try:
        res = simulate(sc, progress=progress)
    finally:
        simulation.PROGRESS_PERIOD_S = guard_module.PROGRESS_PERIOD_S = period
    # (the logs end at the last logged sample: with 10 ms logging, up to 10 ms before the interruption)
    assert res.interrupted and 1.0 - sc.log_period_s - 1e-9 <= res.sim_time_s < 5.0
    assert res.t[-1] == res.sim_time_s and len(res.t) == len(res.tau) == len(res.e) == len(res.estimates)
    m = compute_metrics(res)
    assert m["interrupted"] is True and m["sim_time_s"] == res.sim_time_s
    # negative control: without the interruption the run is complete
    full = simulate(sc)
    assert not full.interrupted and full.sim_time_s == pytest.approx(5.0)


def _swallowing_ctypes_callback():
    """A ctypes callback that sends this process SIGINT and returns: the KeyboardInterrupt the
    handler raises inside it is printed as 'Exception ignored' and dropped, as in llvmlite's
    object-cache callback while numba loads a kernel (safl.interrupts)."""
    import ctypes
    import signal

    callback = ctypes.CFUNCTYPE(None)(lambda: signal.raise_signal(signal.SIGINT))
    return callback


@pytest.mark.parametrize("name", ["known-jacobian", "known-jacobian-discrete"])
def test_a_ctrl_c_swallowed_by_a_callback_still_stops_the_run(name, monkeypatch):
    """SIGINT delivered inside a ctypes callback (which drops the KeyboardInterrupt) at
    t >= 1 s: with the latching handler of safl.interrupts the run stops at the next step
    (the monitor's, or the discrete guard's, check); with Python's default handler the
    same Ctrl-C is lost and the run goes to its end (the bug)."""
    import signal
    import sys

    import safl.analysis.runs.simulation as simulation

    from safl import interrupts

    dropped = []  # what the ctypes callbacks dropped ("Exception ignored ...")
    monkeypatch.setattr(sys, "unraisablehook", lambda u: dropped.append(u.exc_type))
    sc = load_scenario(name)
    sc.duration_s = 3.0
    callback = _swallowing_ctypes_callback()

    def run(handler):
        sent = []

        def progress(t):
            if t >= 1.0 and not sent:
                sent.append(t)
                callback()  # the KeyboardInterrupt dies inside the callback

        previous = signal.getsignal(signal.SIGINT)
        period = simulation.PROGRESS_PERIOD_S
        simulation.PROGRESS_PERIOD_S = guard_module.PROGRESS_PERIOD_S = 0.0
        signal.signal(signal.SIGINT, handler)
        try:
            return simulate(sc, progress=progress), sent
        finally:
            signal.signal(signal.SIGINT, previous)
            simulation.PROGRESS_PERIOD_S = guard_module.PROGRESS_PERIOD_S = period
            interrupts.clear()

    res, sent = run(interrupts._handler)
    assert sent and dropped == [KeyboardInterrupt]  # the callback did drop it
    # stopped at the end of the next step (at most max_step_size = 0.5 s on), far before 3 s
    assert res.interrupted and sent[0] <= res.sim_time_s <= sent[0] + 0.5 + 1e-9
    assert not interrupts.pending()  # consumed by the run
    # negative control: Python's default handler loses the same Ctrl-C
    res, sent = run(signal.default_int_handler)
    assert sent and dropped == [KeyboardInterrupt, KeyboardInterrupt]
    assert not res.interrupted and res.sim_time_s == pytest.approx(3.0)


@pytest.mark.parametrize("name", ["uncertain-jacobian", "known-jacobian-discrete"])
def test_ctrl_c_in_safl_simulate_writes_the_partial_run(tmp_path, name):
    """SIGINT to a running ``safl simulate``: exit code 130, one line saying so, and the
    partial log and metrics written (the discrete loop: the signal lands in a Python
    callback of the diagram, there being no monitor). The signal is sent once the progress
    line shows simulated time > 0 (read from the child's stderr as it comes); a child that
    never shows it fails the test after a bounded wait instead of receiving the signal at an
    arbitrary point."""
    import json
    import re
    import signal
    import subprocess
    import sys
    import threading

    out = tmp_path / "run"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys; from safl.cli import main; sys.exit(main())",
            "simulate",
            "--scenario",
            name,
            "--duration",
            "3000",
            "--no-plots",
            "--out",
            str(out),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    chunks = []
    started = threading.Event()
    # the progress line shows simulated time > 0 (the integration has taken steps)
    progress = re.compile(r"simulated\s+(?!0\.00\b)\d+\.\d\d")

    def read():  # one character at a time ('\r' ends a progress line; text mode reads it as '\n')
        for ch in iter(lambda: proc.stderr.read(1), ""):
            chunks.append(ch)
            if ch == "\n" and progress.search("".join(chunks[-200:])):
                started.set()
        started.set()  # end of stream: stop waiting

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        assert started.wait(timeout=300), "no progress line within 300 s"
        assert proc.poll() is None, "".join(chunks)  # still running: the signal lands in the integration
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    reader.join(timeout=10)
    stderr = "".join(chunks)
    assert proc.returncode == 130, stderr
    last = stderr.strip().replace("\r", "\n").splitlines()[-1]
    assert last.startswith("safl: interrupted at t = ") and "partial run is written" in last
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["interrupted"] is True and 0 < metrics["sim_time_s"] < 3000
    assert (out / "log.npz").exists() and "Traceback" not in stderr
