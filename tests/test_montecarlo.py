"""Monte Carlo studies: reproducible by seed, independent of the worker count, resumable
after a kill without recomputing or losing finished seeds."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import safl.analysis.runs.montecarlo as mc
from safl.analysis.runs.metrics import TIMING_FIELDS
from safl.models.scenarios.io import dump_scenario, load_scenario

DURATION = 0.4


def _scenario(duration=DURATION):
    s = load_scenario("known-jacobian")
    s.duration_s = duration
    return s


def _strip(rec):
    return {k: v for k, v in rec.items() if k not in TIMING_FIELDS}


def test_reproducible_by_seed():
    text = dump_scenario(_scenario())
    a = mc.run_one(text, 3, {})
    b = mc.run_one(text, 3, {})
    c = mc.run_one(text, 4, {})
    assert _strip(a) == _strip(b)
    assert a["bounded"] and a["int_e2"] > 0
    assert c["int_e2"] != a["int_e2"]  # negative control: another seed, other initial estimates


def test_vary_draws_are_per_seed_and_in_range():
    text = dump_scenario(_scenario())
    vary = mc.parse_vary(["link_mass_scale=0.7:1.3", "payload_kg=0:0.5"])
    draws = [mc.seeded_scenario(text, k, vary)[1] for k in range(20)]
    for d in draws:
        assert 0.7 <= d["link_mass_scale"] <= 1.3 and 0.0 <= d["payload_kg"] <= 0.5
    assert draws[5] == mc.seeded_scenario(text, 5, vary)[1]
    assert len({d["link_mass_scale"] for d in draws}) == 20
    # a field's draw does not depend on which other fields vary
    only = mc.seeded_scenario(text, 5, mc.parse_vary(["link_mass_scale=0.7:1.3"]))[1]
    assert only["link_mass_scale"] == draws[5]["link_mass_scale"]
    with pytest.raises(ValueError, match="unknown fault field"):
        mc.parse_vary(["mass=1:2"])
    with pytest.raises(ValueError, match="FIELD=LO:HI"):
        mc.parse_vary(["payload_kg"])


def test_summary_oracle():
    recs = [
        {"seed": 0, "bounded": True, "int_e2": 1.0},
        {"seed": 1, "bounded": True, "int_e2": 3.0},
        {"seed": 2, "bounded": False, "error": "x"},
        {"seed": 3, "bounded": True, "int_e2": 8.0},
    ]
    s = mc.summarize(recs, 5)
    assert (s["num_seeds"], s["count"], s["count_bounded"], s["unbounded_seeds"]) == (5, 4, 3, [2])
    st = s["metrics"]["int_e2"]
    assert st["mean"] == pytest.approx(4.0) and st["std"] == pytest.approx(np.std([1, 3, 8], ddof=1))
    assert (st["worst"], st["worst_seed"]) == (8.0, 3)


def test_results_independent_of_workers(tmp_path):
    s1 = mc.run_study(_scenario(), 3, workers=1, out=tmp_path / "w1", progress=False)
    s2 = mc.run_study(_scenario(), 3, workers=2, out=tmp_path / "w2", progress=False)
    r1 = {r["seed"]: _strip(r) for r in mc.read_runs(tmp_path / "w1" / mc.RUNS_FILE)}
    r2 = {r["seed"]: _strip(r) for r in mc.read_runs(tmp_path / "w2" / mc.RUNS_FILE)}
    assert r1 == r2 and sorted(r1) == [0, 1, 2]
    assert s1["metrics"]["int_e2"] == s2["metrics"]["int_e2"]


def test_other_study_in_same_folder_is_an_error(tmp_path):
    mc.run_study(_scenario(), 1, out=tmp_path, progress=False)
    with pytest.raises(ValueError, match="different study"):
        mc.run_study(_scenario(duration=0.3), 1, out=tmp_path, progress=False)


def test_resume_after_kill(tmp_path, monkeypatch):
    out = tmp_path / "study"
    runs = out / mc.RUNS_FILE
    n = 6
    cmd = [
        sys.executable,
        "-m",
        "safl.cli",
        "montecarlo",
        "--seeds",
        str(n),
        "--duration",
        str(DURATION),
        "--workers",
        "1",
        "--out",
        str(out),
        "--no-progress",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline:
            if runs.exists() and runs.read_text().count("\n") >= 2:
                break
            if proc.poll() is not None:
                break
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # kill the study mid-run (its own process group only)
        proc.wait()
    finished = mc.read_runs(runs)
    assert 2 <= len(finished) < n, "the study must be killed part-way"
    before = runs.read_text()
    with open(runs, "a") as f:
        f.write('{"seed": 5, "bounded": tr')  # a line cut by the kill
    calls = []
    original = mc.run_one

    def counting(text, seed, vary):
        calls.append(seed)
        return original(text, seed, vary)

    monkeypatch.setattr(mc, "run_one", counting)
    summary = mc.run_study(_scenario(), n, workers=1, out=out, progress=False)
    done = {r["seed"] for r in finished}
    assert sorted(calls) == sorted(set(range(n)) - done)  # nothing finished is recomputed
    after = runs.read_text()
    assert after.startswith(before)  # finished lines kept byte for byte
    recs = mc.read_runs(runs)
    assert sorted(r["seed"] for r in recs) == list(range(n))  # each seed exactly once
    assert summary["count"] == n
    # the resumed records equal those of an uninterrupted run
    text = dump_scenario(_scenario())
    for r in recs:
        if r["seed"] in (min(done), max(calls)):
            assert _strip(r) == _strip(original(text, r["seed"], {}))
    assert json.loads((out / mc.SUMMARY_FILE).read_text())["count_bounded"] == n


@pytest.mark.slow  # the optional backend's local cluster starts in 5 s; test_results_independent_of_workers stays
def test_dask_local_cluster_same_results(tmp_path):
    pytest.importorskip("dask.distributed")
    mc.run_study(_scenario(), 3, workers=1, out=tmp_path / "local", progress=False)
    mc.run_study(_scenario(), 3, workers=2, out=tmp_path / "dask", progress=False, backend="dask")
    r1 = {r["seed"]: _strip(r) for r in mc.read_runs(tmp_path / "local" / mc.RUNS_FILE)}
    r2 = {r["seed"]: _strip(r) for r in mc.read_runs(tmp_path / "dask" / mc.RUNS_FILE)}
    assert r1 == r2 and sorted(r2) == [0, 1, 2]


def test_an_unknown_backend_is_refused(tmp_path):
    with pytest.raises(ValueError, match="backend"):
        mc.run_study(_scenario(), 1, out=tmp_path / "x", progress=False, backend="ray")


@pytest.mark.parametrize("name", ["known-jacobian", "known-jacobian-sim-to-real", "uncertain-jacobian"])
def test_reused_closed_loop_gives_the_runs_of_fresh_builds(name):
    """One diagram for every seed (a Monte Carlo worker's cache): seeds 3, 0, 3 on the same
    closed loop give, figure for figure, what closed loops built for each seed give (the
    sampled controller's estimates live in its discrete state, the continuous one's in its
    continuous state)."""
    from safl.analysis.runs.simulation import simulate
    from safl.models.assembly.closed_loop import build_closed_loop

    sc = load_scenario(name)
    sc.duration_s = 1.0
    loop = build_closed_loop(sc)
    for seed in (3, 0, 3):
        sc.seed = seed
        fresh, reused = simulate(sc), simulate(sc, loop=loop)
        assert reused.int_e2 == fresh.int_e2 and reused.int_tau2 == fresh.int_tau2
        np.testing.assert_array_equal(reused.estimates[0], fresh.estimates[0])
    # negative control: a different seed on the same loop gives a different run
    sc.seed = 4
    assert simulate(sc, loop=loop).int_e2 != fresh.int_e2


def test_one_build_for_every_seed_and_vary_value(monkeypatch):
    """With --vary of fault values a worker builds its closed loop once (the values are
    context values), and every record equals the one of a loop built for that seed and
    those values; a varied switch time is structure and rebuilds (negative control)."""
    builds = []
    original = mc.build_closed_loop
    monkeypatch.setattr(mc, "build_closed_loop", lambda s: builds.append(1) or original(s))
    monkeypatch.setattr(mc, "_LOOPS", {})
    text = dump_scenario(_scenario())
    vary = mc.parse_vary(["coulomb_Nm=0.05:0.3", "link_mass_scale=0.8:1.2", "payload_kg=0.1:0.5"])
    seeds = (0, 1, 2)
    reused = [mc.run_one(text, k, vary) for k in seeds]
    assert len(builds) == 1
    assert len({json.dumps(r["faults"], sort_keys=True) for r in reused}) == 3
    for k, rec in zip(seeds, reused):
        scenario, _ = mc.seeded_scenario(text, k, vary)
        fresh = mc.run_metrics(scenario, reuse=False)
        np.testing.assert_allclose([rec["int_e2"], rec["int_tau2"]], [fresh["int_e2"], fresh["int_tau2"]], rtol=1e-9)
    builds.clear()
    for k in seeds:
        mc.run_one(text, k, mc.parse_vary(["friction_step_time_s=0.1:0.3"]))
    assert len(builds) == 3
