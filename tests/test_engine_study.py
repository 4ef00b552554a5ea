"""``safl study engines`` and ``safl simulate --sampled``: the same sampled controller on
Drake's and MuJoCo's 1 ms plant through the user's routes.

- ``--sampled 1e-3`` on both engines gives the same figures (the loops are equal to
  round-off, tests/test_mujoco_sampled.py: ``rtol 1e-9``), and so does ``--engine mujoco``
  alone (the command line samples the controller at MuJoCo's step); negative control: the
  continuous controller beside MuJoCo's 1 ms plant (Python API) is another loop (``int_e2``
  more than 1e-4 relative away);
- the study's rows: one per loop, MuJoCo / Drake-discrete ratios computed from the rows, the
  side-by-side table, the row count announced beforehand; the continuous reference row
  differs from the discrete ones (the study does tell the loops apart).
"""

from __future__ import annotations

import json

import pytest
from safl.analysis.studies.named import ENGINE_FIGURES, _num_rows, run_named_study
from safl.models.scenarios.io import load_scenario
from safl.models.scenarios.schema import use_sampled_loop
from safl.systems.checks import ConfigError

from safl import cli

pytest.importorskip("mujoco")

DURATION = "0.3"


def _simulate(tmp_path, capsys, *flags) -> dict:
    args = ["simulate", "--scenario", "ur5-known-jacobian", "--duration", DURATION, "--json", "--no-plots"]
    assert cli.main([*args, "--out", str(tmp_path / "o"), *flags]) == 0
    return json.loads(capsys.readouterr().out)


def test_sampled_flag_runs_the_same_loop_on_both_engines(tmp_path, capsys):
    drake = _simulate(tmp_path, capsys, "--engine", "drake", "--sampled", "1e-3")
    mj = _simulate(tmp_path, capsys, "--engine", "mujoco", "--sampled", "1e-3")
    for name in ("int_e2", "int_tau2", "max_tau_abs", "e_final_norm"):
        assert mj[name] == pytest.approx(drake[name], rel=1e-9), name
    # the command line samples the controller on MuJoCo by default (the loop of --sampled at 1 ms)
    default = _simulate(tmp_path, capsys, "--engine", "mujoco")
    for name in ("int_e2", "int_tau2", "max_tau_abs", "e_final_norm"):
        assert default[name] == pytest.approx(drake[name], rel=1e-9), name
    # the Python API applies the same engine rule (models/scenarios/schema.py:engine_rule): the same loop
    from safl.analysis.runs.metrics import compute_metrics
    from safl.analysis.runs.simulation import simulate

    sc = load_scenario("ur5-known-jacobian")
    sc.engine, sc.duration_s = "mujoco", float(DURATION)
    api = compute_metrics(simulate(sc))
    for name in ("int_e2", "int_tau2", "max_tau_abs", "e_final_norm"):
        assert api[name] == pytest.approx(default[name], rel=1e-12), name
    # negative control: the continuous controller beside Drake's continuous plant is another loop
    sc = load_scenario("ur5-known-jacobian")
    sc.duration_s = float(DURATION)
    continuous = compute_metrics(simulate(sc))
    assert abs(continuous["int_e2"] / drake["int_e2"] - 1) > 1e-4


def test_use_sampled_loop_sets_both_periods_and_refuses_zero(capsys):
    s = use_sampled_loop(load_scenario("panda-redundant"), 2e-3)
    assert (s.robot.time_step, s.sim_to_real.period_s) == (2e-3, 2e-3)
    with pytest.raises(ConfigError, match=r"^sampled period: must be a finite value > 0 s, got 0"):
        use_sampled_loop(s, 0.0)
    assert cli.main(["simulate", "--sampled", "-1", "--duration", "1"]) == 2
    assert "--sampled: expected a finite number > 0" in capsys.readouterr().err


def test_engine_study_rows_ratios_and_table(tmp_path, capsys):
    kw = {"scenarios": ("ur5-known-jacobian",), "controllers": ("pd",), "duration": float(DURATION)}
    rows, table = run_named_study("engines", tmp_path, **kw)
    assert _num_rows("engines", kw) == len(rows) == 3
    assert [r["loop"] for r in rows] == ["drake continuous", "drake discrete", "mujoco"]
    assert all(r["bounded"] and r["scenario"] == "ur5-known-jacobian" for r in rows)
    cont, drake, mj = rows
    for fig in ENGINE_FIGURES[1:3]:  # int_e2, int_tau2 (the peak after 10 s is undefined in 0.3 s)
        assert mj[f"{fig}_ratio"] == pytest.approx(mj[fig] / drake[fig], rel=1e-12)
        assert mj[f"{fig}_ratio"] == pytest.approx(1.0, rel=1e-9)
    assert abs(cont["int_e2"] / drake["int_e2"] - 1) > 1e-4  # negative control: another loop
    assert len((tmp_path / "rows.jsonl").read_text().splitlines()) == 3
    text = table.read_text()
    assert "mujoco" in text.splitlines()[0] and "| ur5-known-jacobian | pd |" in text
    assert cli.main(["study", "robustness", "--scenarios", "panda-redundant", "--out", str(tmp_path / "x")]) == 2
    assert "--scenarios: only for the 'engines' study" in capsys.readouterr().err
    assert cli.main(["study", "engines", "--scenarios", "own-arm:nope", "--out", str(tmp_path / "y")]) == 2
    assert "--scenarios: unknown ['own-arm:nope']" in capsys.readouterr().err


def test_montecarlo_takes_engine_and_sampled(tmp_path, capsys):
    """Two seeds on one reused loop per engine: the same figures on both engines per seed;
    negative control: the two seeds differ."""
    runs = {}
    for engine in ("drake", "mujoco"):
        out = tmp_path / engine
        args = ["montecarlo", "--scenario", "ur5-known-jacobian", "--engine", engine, "--sampled", "1e-3"]
        assert cli.main([*args, "--seeds", "2", "--duration", DURATION, "--out", str(out), "--no-progress"]) == 0
        lines = (out / "runs.jsonl").read_text().splitlines()
        runs[engine] = {r["seed"]: r for r in map(json.loads, lines)}
    capsys.readouterr()
    for seed in (0, 1):
        assert runs["mujoco"][seed]["int_tau2"] == pytest.approx(runs["drake"][seed]["int_tau2"], rel=1e-9)
    assert abs(runs["mujoco"][1]["int_tau2"] / runs["mujoco"][0]["int_tau2"] - 1) > 1e-4
