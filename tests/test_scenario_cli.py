"""Typed YAML scenarios and the ``safl`` command line."""

import json
import re
from pathlib import Path

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed
from safl.models.scenarios.io import available_scenarios, dump_scenario, load_scenario, scenario_path
from safl.models.scenarios.schema import Scenario
from safl.systems.control.config import AflConfig

from safl.cli import main

REQUIRED_KEYS = (
    "int_e2",
    "int_tau2",
    "e_final_norm",
    "max_e_norm_after_10s",
    "max_estimate_abs",
    "boundary_layer_time_s",
    "sim_time_s",
    "wall_time_s",
    "realtime_factor",
    "derivative_evaluations",
)


def test_committed_scenario_is_the_paper_setup():
    assert "known-jacobian" in available_scenarios()
    s = load_scenario("known-jacobian")
    assert (s.law.name, s.controller, s.duration_s, s.seed) == ("known", "afl", 60.0, 0)
    assert s.robot.variant == "2dof" and s.robot.time_step == 0.0
    np.testing.assert_allclose(s.robot.q0, [0.0, np.pi / 2], rtol=0, atol=1e-15)
    assert s.trajectory.kind == "paper" and s.trajectory.x0 == [0.65, 0.25]
    g = s.gains
    assert g.K_r == [50.0, 20.0] and g.alpha == [8.0, 7.6]  # Section VI
    assert (g.Gamma_w, g.Gamma_delta, g.Gamma_p, g.k_w, g.k_delta, g.k_p) == (1.0, 0.02, 0.07, 0.002, 0.8, 0.5)
    assert g.rules_per_input == [3, 3] and g.input_scaling == []
    assert g.projection.delta_min > 0
    assert s.simulator.integration_scheme == "radau3" and s.simulator.accuracy == 1e-3
    assert s.simulator.use_error_control
    # the committed file and the dataclass defaults agree (the file freezes the defaults)
    assert dump_scenario(s) == dump_scenario(Scenario())


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    "text, key",
    [
        ("bogus_key: 1\n", "bogus_key"),
        ("gains:\n  K_rr: [1.0, 2.0]\n", "K_rr"),
        ("gains:\n  projection:\n    wmax: 3.0\n", "wmax"),
        ("robot:\n  q_0: [0.0, 0.0]\n", "q_0"),
    ],
)
def test_unknown_yaml_key_rejected(tmp_path, text, key):
    path = write(tmp_path, "bad.yaml", text)
    with pytest.raises(ValueError, match=key):
        load_scenario(filename=path)
    with pytest.raises(ValueError, match=key):
        load_scenario("known-jacobian", overrides=path)


def test_overrides_file_changes_only_its_keys(tmp_path):
    path = write(
        tmp_path,
        "over.yaml",
        "duration_s: 5.0\ngains:\n  K_r: [40.0, 10.0]\n  projection:\n"
        "    w_max: 50.0\nsimulator:\n  accuracy: 1.0e-4\n",
    )
    base = load_scenario("known-jacobian")
    s = load_scenario("known-jacobian", overrides=path)
    assert s.duration_s == 5.0 and s.gains.K_r == [40.0, 10.0] and s.gains.projection.w_max == 50.0
    assert s.simulator.accuracy == 1e-4
    # untouched keys keep the committed values (nested dataclasses merged, not reset)
    assert s.gains.alpha == base.gains.alpha and s.gains.Gamma_p == base.gains.Gamma_p
    assert s.gains.projection.p_max == base.gains.projection.p_max
    assert s.simulator.integration_scheme == "radau3" and s.trajectory.x0 == base.trajectory.x0
    # negative control: without the override the values are the committed ones
    assert base.duration_s == 60.0 and base.gains.K_r == [50.0, 20.0]


def test_load_scenario_errors(tmp_path):
    with pytest.raises(ValueError, match="unknown name"):
        load_scenario("no-such-scenario")
    with pytest.raises(ValueError, match="exactly one"):
        load_scenario()
    with pytest.raises(ValueError, match="does not exist"):
        load_scenario(filename=tmp_path / "missing.yaml")
    with pytest.raises(ValueError, match="duration_s"):
        load_scenario("known-jacobian", overrides=write(tmp_path, "d.yaml", "duration_s: -1.0\n"))
    with pytest.raises(ValueError, match="law"):
        load_scenario("known-jacobian", overrides=write(tmp_path, "l.yaml", "law: psychic\n"))
    with pytest.raises(ValueError, match="trajectory.kind"):
        load_scenario("known-jacobian", overrides=write(tmp_path, "t.yaml", "trajectory:\n  kind: spiral\n"))


def test_show_config_round_trips(capsys):
    assert main(["show-config", "--scenario", "known-jacobian"]) == 0
    out = capsys.readouterr().out
    loaded = yaml_load_typed(schema=Scenario, data=out)
    committed = load_scenario("known-jacobian")
    assert dump_scenario(loaded) == out == dump_scenario(committed)
    assert loaded.gains == committed.gains and loaded.robot == committed.robot
    assert loaded.trajectory == committed.trajectory
    assert isinstance(loaded.gains, AflConfig)


def test_simulate_json_and_outputs(tmp_path, capsys):
    out_dir = tmp_path / "run"
    assert main(["simulate", "--scenario", "known-jacobian", "--duration", "2", "--json", "--out", str(out_dir)]) == 0
    stdout = capsys.readouterr().out
    metrics = json.loads(stdout)  # exactly one JSON object on stdout
    for key in REQUIRED_KEYS:
        assert key in metrics, key
    assert metrics["sim_time_s"] == pytest.approx(2.0, abs=1e-9)
    assert metrics["controller"] == "afl"
    assert metrics["int_e2"] > 0 and metrics["int_tau2"] > 0 and metrics["derivative_evaluations"] > 0
    assert metrics["realtime_factor"] == pytest.approx(metrics["sim_time_s"] / metrics["wall_time_s"], rel=1e-9)
    assert metrics["max_e_norm_after_10s"] is None  # nothing after 10 s in a 2 s run
    for name in ("log.npz", "task_error.png", "torque.png", "membership_function.png", "metrics.json"):
        assert (out_dir / name).is_file() and (out_dir / name).stat().st_size > 0, name
    assert json.loads((out_dir / "metrics.json").read_text()) == metrics
    log = np.load(out_dir / "log.npz")
    versions = json.loads(str(log["versions_json"]))
    assert "safl" in versions and "drake" in versions
    s = yaml_load_typed(schema=Scenario, data=str(log["scenario_yaml"]))
    assert s.duration_s == 2.0
    # the in-diagram quadrature agrees with the logged samples (trapezoid, per-step samples)
    e2 = np.sum(log["e"] ** 2, axis=1)
    assert metrics["int_e2"] == pytest.approx(np.trapezoid(e2, log["t"]), rel=0.05)
    tau2 = np.sum(log["tau"] ** 2, axis=1)
    assert metrics["int_tau2"] == pytest.approx(np.trapezoid(tau2, log["t"]), rel=0.01)
    assert metrics["e_final_norm"] == pytest.approx(np.linalg.norm(log["e"][-1]), rel=1e-9, abs=1e-15)


def test_simulate_pd_with_overrides(tmp_path, capsys):
    cfg = write(tmp_path, "o.yaml", "seed: 3\n")
    assert (
        main(
            [
                "simulate",
                "--controller",
                "pd",
                "--config",
                str(cfg),
                "--duration",
                "1",
                "--seed",
                "4",
                "--json",
                "--out",
                str(tmp_path / "pd"),
            ]
        )
        == 0
    )
    metrics = json.loads(capsys.readouterr().out)
    assert metrics["controller"] == "pd" and metrics["seed"] == 4  # the command line wins over the file
    assert metrics["max_estimate_abs"] == 0.0 and metrics["boundary_layer_time_s"] == 0.0


@pytest.mark.parametrize(
    "argv, message",
    [
        (["simulate", "--duration", "-1"], "--duration"),
        (["simulate", "--duration", "0"], "--duration"),
        (["simulate", "--seed", "-2", "--duration", "0.1"], "--seed"),
        (["simulate", "--config", "/nonexistent/over.yaml"], "does not exist"),
    ],
)
def test_bad_cli_input_returns_nonzero_with_message(tmp_path, capsys, argv, message):
    code = main(argv + ["--out", str(tmp_path / "x"), "--json"])
    err = capsys.readouterr().err
    assert code == 2
    assert "error" in err and message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()  # nothing was simulated or written


def test_cli_unknown_key_in_config_names_the_key(tmp_path, capsys):
    cfg = write(tmp_path, "bad.yaml", "gains:\n  Kr: [1.0, 1.0]\n")
    assert main(["simulate", "--config", str(cfg), "--out", str(tmp_path / "x")]) != 0
    assert "Kr" in capsys.readouterr().err


def test_cli_bad_gain_in_config_is_rejected_before_simulating(tmp_path, capsys):
    cfg = write(tmp_path, "bad.yaml", "gains:\n  K_r: [50.0, -20.0]\n")
    assert main(["simulate", "--config", str(cfg), "--out", str(tmp_path / "x")]) == 2
    assert "K_r" in capsys.readouterr().err
    assert not (tmp_path / "x" / "log.npz").exists()


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--controller", "nonsense"],
        ["simulate", "--scenario", "nope"],
        ["simulate", "--duration", "abc"],
        ["frobnicate"],
        [],
    ],
)
def test_argparse_errors_exit_nonzero(capsys, argv):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("safl") and "error" in err and len(err.strip().splitlines()) == 1


def test_scenario_path_points_to_package_data():
    p = scenario_path("known-jacobian")
    assert isinstance(p, Path) and p.suffix == ".yaml" and p.is_file()


# ----------------------------------------------------------------------------- user-facing CLI
def test_help_lists_scenarios_and_documents_flags(capsys):
    assert main(["--help"]) == 0
    top = capsys.readouterr().out
    for name in available_scenarios():
        assert name in top
    assert "exit codes" in top and ":func:" not in top
    assert main(["simulate", "--help"]) == 0
    sim = capsys.readouterr().out
    assert "--scenario NAME" in sim and "frozen scenario to run" in sim and "--force" in sim and "--check" in sim
    assert main(["montecarlo", "--help"]) == 0
    assert "100:120" in capsys.readouterr().out


def test_help_summaries_are_whole_clauses(capsys):
    """Each scenario's summary in ``safl --help`` is one whole clause of its header (balanced
    parentheses, no dangling ':' or ',', at most SUMMARY_MAX_CHARS plus the law), the
    summaries tell the scenarios apart, and each is printed on its scenario's line."""
    from safl.models.scenarios.catalog import SUMMARY_MAX_CHARS, describe_scenario

    names = available_scenarios()
    summaries = {n: describe_scenario(n) for n in names}
    assert main(["--help"]) == 0
    top = capsys.readouterr().out
    for name, text in summaries.items():
        assert text.count("(") == text.count(")") == 0, (name, text)
        assert text and text[-1] not in ":,;(" and "  " not in text, (name, text)
        assert len(text.split("; ")[0]) <= SUMMARY_MAX_CHARS, (name, text)
        assert re.search(rf"^  {re.escape(name)} +{re.escape(text)}$", top, re.M), name
    assert len(set(summaries.values())) == len(names)
    assert summaries["known-jacobian-discrete"] == "The known-Jacobian case with a discrete plant"
    # negative control: the old rule (the header up to its first ': ', else its first 80
    # characters) cut this header inside a parenthesis
    header = " ".join(scenario_path("known-jacobian-discrete").read_text().split("\n")[0].lstrip("#").split())
    old = header.split(": ", 1)[0]
    assert old.count("(") != old.count(")")


def test_version(capsys):
    import safl

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"safl {safl.__version__}"


def test_check_prints_the_work_estimate_and_writes_nothing(tmp_path, capsys):
    assert main(["simulate", "--check", "--out", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    assert "156 continuous states" in out and "45 rules" in out
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("name", ["known-jacobian", "uncertain-jacobian", "redundant"])
@pytest.mark.parametrize("controller", ["afl", "pd"])
def test_state_estimate_matches_the_built_diagram(name, controller):
    """Oracle: Drake's own count of the diagram's continuous states."""
    from safl.models.assembly.closed_loop import build_closed_loop
    from safl.models.scenarios.validation import estimate_cost

    s = load_scenario(name)
    s.controller = controller
    ctx = build_closed_loop(s).diagram.CreateDefaultContext()
    assert estimate_cost(s)["states"] == ctx.num_continuous_states()
    s.gains.rules_per_input = [4, 3]  # negative control: a different network changes both
    assert estimate_cost(s)["states"] != ctx.num_continuous_states() or controller == "pd"


@pytest.mark.parametrize(
    "text, field",
    [
        ("gains:\n  rules_per_input: [50, 50]\n", "gains.rules_per_input"),
        ("gains:\n  Gamma_w: 1.0e12\n", "gains.Gamma_w"),
        ("simulator:\n  max_step_size: 1.0e-9\n", "simulator.max_step_size"),
        ("duration_s: 1.0e9\n", "duration_s"),
        ("sim_to_real:\n  period_s: 1.0e-9\n", "sim_to_real.period_s"),
    ],
)
def test_cost_guard_refuses_absurd_work_unless_forced(tmp_path, capsys, text, field):
    cfg = write(tmp_path, "c.yaml", text)
    assert main(["simulate", "--config", str(cfg), "--check", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert field in err and "--force" in err and len(err.strip().splitlines()) == 1
    assert main(["simulate", "--config", str(cfg), "--check", "--force", "--out", str(tmp_path / "o")]) == 0


def test_yaml_errors_name_field_and_position(tmp_path):
    from safl.models.scenarios.validation import ConfigError

    cases = [
        ("duration_s: 1\nduration_s: 2\n", "duration_s: duplicated key", "line 2"),
        ("gains:\n  Gamma_w: 1\n  Gamma_w: 3\n", "gains.Gamma_w: duplicated key", "line 3"),
        ("gains:\n  K_r: [1, 2\n  alpha: 3\n", "gains.alpha: YAML syntax error", "line 3"),
        ("gains:\n\tK_r: [1, 2]\n", "gains.K_r: YAML syntax error", "line 2"),
        ("duration_s: sixty\n", "duration_s: expected a number", "line 1"),
        ("gains:\n  K_r: abc\n", "gains.K_r: expected a list of numbers", "line 2"),
        ("gains:\n  rules_per_input: [3.5, 3]\n", "gains.rules_per_input[0]: expected an integer", "line 2"),
        ("gains: 5\n", "gains: expected a mapping", ""),
        ("robot: ~\n", "robot: expected a mapping", ""),
    ]
    for text, message, where in cases:
        with pytest.raises(ConfigError) as err:
            load_scenario("known-jacobian", overrides=write(tmp_path, "e.yaml", text))
        assert message in str(err.value) and where in str(err.value), str(err.value)
    # negative control: the same keys, well-formed, load
    s = load_scenario("known-jacobian", overrides=write(tmp_path, "ok.yaml", "duration_s: 2\ngains:\n  Gamma_w: 3\n"))
    assert (s.duration_s, s.gains.Gamma_w) == (2.0, 3.0)


def test_trajectory_far_from_the_arm_warns(tmp_path, capsys):
    cfg = write(tmp_path, "c.yaml", "trajectory:\n  kind: circle\n  center: [0.6, 0.3]\n")  # start 64 mm away
    assert main(["simulate", "--config", str(cfg), "--check", "--out", str(tmp_path / "o")]) == 0
    err = capsys.readouterr().err
    assert "warning" in err and "mm from the arm's initial end effector" in err
    assert main(["simulate", "--check", "--out", str(tmp_path / "o")]) == 0  # negative control: starts on the arm
    assert "warning" not in capsys.readouterr().err


def test_seed_specs():
    from safl.models.scenarios.validation import ConfigError, parse_seeds

    assert parse_seeds("3") == [0, 1, 2]
    assert parse_seeds("100:103") == [100, 101, 102]
    assert parse_seeds("3,7,11") == [3, 7, 11]
    for bad in ("0", "-1", "5:2", "a:b", "1.5", "3,3", "1,-2", ""):
        with pytest.raises(ConfigError, match="--seeds"):
            parse_seeds(bad)


# ----------------------------------------------------------------------------- guards mid-run
def _strict_json(text):
    def no_constant(name):
        raise AssertionError(f"non-JSON constant {name}")

    return json.loads(text, parse_constant=no_constant)


ERROR_GUARD = r"task error \|e\| = ([0-9.e+-]+) m exceeded max_task_error_m = ([0-9.e+-]+) m at t = ([0-9.e+-]+) s"
SINGULAR_GUARD = r"sigma_min\(J\) = ([0-9.e+-]+) fell below min_sigma_J = ([0-9.e+-]+) at t = ([0-9.e+-]+) s"


@pytest.mark.parametrize(
    "text, pattern, sign",
    [
        ("max_task_error_m: 0.001\n", ERROR_GUARD, 1),  # continuous controller: |e| trips at t ~ 0.1 s
        ("sim_to_real:\n  period_s: 0.4\n", ERROR_GUARD, 1),  # sampled controller: a 0.4 s hold diverges
        ("gains:\n  min_sigma_J: 0.172\n", SINGULAR_GUARD, -1),  # sigma_min(J) starts at 0.173, falls at t ~ 1 s
    ],
)
def test_guard_tripping_mid_run_exits_1_with_one_line(tmp_path, capsys, text, pattern, sign):
    cfg = write(tmp_path, "g.yaml", text)
    code = main(["simulate", "--config", str(cfg), "--duration", "2", "--json", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1, err
    m = re.search(pattern, err[0])
    assert m, err[0]
    value, limit, t = (float(g) for g in m.groups())
    assert sign * (value - limit) >= 0 and 0 < t < 2  # the signal beyond its threshold, mid-run (not t = 0)
    assert not (tmp_path / "o").exists()


def test_sim_to_real_json_is_strict_and_torque_is_applied(tmp_path, capsys):
    """Sampled mode: min_sigma_J a number (not the NaN held before the first sample), the
    applied torque within the limit, the commanded one beyond it (limit lowered to 3 N m so
    it saturates within 0.5 s)."""
    cfg = write(tmp_path, "t.yaml", "sim_to_real:\n  motor_nominal_torque_Nm: 0.03\n")
    assert (
        main(
            [
                "simulate",
                "--scenario",
                "known-jacobian-sim-to-real",
                "--config",
                str(cfg),
                "--duration",
                "0.5",
                "--json",
                "--out",
                str(tmp_path / "o"),
            ]
        )
        == 0
    )
    m = _strict_json(capsys.readouterr().out)
    assert isinstance(m["min_sigma_J"], float) and 0 < m["min_sigma_J"] < 1
    assert m["max_tau_abs"] <= 3.0 + 1e-12
    assert m["max_tau_commanded_abs"] > 3.0  # negative control: logging the commanded torque would fail above
    log = np.load(tmp_path / "o" / "log.npz")
    assert np.abs(log["tau"]).max() == pytest.approx(m["max_tau_abs"], rel=0, abs=0)
    assert m["max_e_norm_after_10s"] is None  # undefined in a 0.5 s run: null, not NaN
    _strict_json((tmp_path / "o" / "metrics.json").read_text())


def _mc_scenario_with_failing_seed(monkeypatch, failing_seed):
    import safl.analysis.runs.montecarlo as mc

    orig = mc.seeded_scenario

    def seeded(text, seed, vary):
        s, drawn = orig(text, seed, vary)
        if seed == failing_seed:
            s.max_task_error_m = 1e-3  # the real guard trips mid-run for this seed only
        return s, drawn

    monkeypatch.setattr(mc, "seeded_scenario", seeded)


def test_montecarlo_records_a_failed_seed_and_finishes_the_others(tmp_path, capsys, monkeypatch):
    _mc_scenario_with_failing_seed(monkeypatch, 7)
    out = tmp_path / "mc"
    code = main(
        [
            "montecarlo",
            "--seeds",
            "3,7,11",
            "--duration",
            "0.5",
            "--controller",
            "pd",
            "--no-progress",
            "--out",
            str(out),
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1 and "1 of 3 seeds failed" in err[0] and "[7]" in err[0]
    lines = (out / "runs.jsonl").read_text().splitlines()
    recs = {r["seed"]: r for r in map(_strict_json, lines)}
    assert set(recs) == {3, 7, 11}
    assert recs[7]["status"] == "stopped" and not recs[7]["bounded"]
    assert "max_task_error_m = 0.001 m at t = " in recs[7]["reason"]
    assert recs[3]["status"] == recs[11]["status"] == "ok" and recs[3]["int_e2"] > 0
    summary = _strict_json((out / "summary.json").read_text())
    assert summary["count"] == 3 and summary["count_bounded"] == 2 and summary["failed"]["7"]["status"] == "stopped"


def test_montecarlo_ctrl_c_keeps_the_partial_result(tmp_path, capsys, monkeypatch):
    import safl.analysis.runs.montecarlo as mc

    orig = mc.run_one

    def run_one(text, seed, vary):
        if seed == 2:
            raise KeyboardInterrupt
        return orig(text, seed, vary)

    monkeypatch.setattr(mc, "run_one", run_one)
    out = tmp_path / "mc"
    code = main(
        ["montecarlo", "--seeds", "4", "--duration", "0.3", "--controller", "pd", "--no-progress", "--out", str(out)]
    )
    err = capsys.readouterr().err
    assert code == 130 and "interrupted: 2 of 4 seeds finished" in err and "resume" in err
    assert sorted(r["seed"] for r in mc.read_runs(out / "runs.jsonl")) == [0, 1]
    assert _strict_json((out / "summary.json").read_text())["complete"] is False
    monkeypatch.setattr(mc, "run_one", orig)  # rerun resumes: only seeds 2, 3 are computed
    assert (
        main(
            [
                "montecarlo",
                "--seeds",
                "4",
                "--duration",
                "0.3",
                "--controller",
                "pd",
                "--no-progress",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert sorted(r["seed"] for r in mc.read_runs(out / "runs.jsonl")) == [0, 1, 2, 3]


def test_reproduce_guard_trip_exits_1_and_keeps_the_table(tmp_path, capsys, monkeypatch):
    import functools

    import safl.analysis.studies.reproduce as rp

    orig_for = rp._scenario_for

    def scenario_for(spec, seed, duration, mode):
        s = orig_for(spec, seed, duration, mode)
        if spec.controller == "afl":
            s.max_task_error_m = 1e-3
        return s

    monkeypatch.setattr(rp, "_scenario_for", scenario_for)
    rows = [r for r in rp.ROWS if r.controller in ("afl", "pd")][:2]
    monkeypatch.setattr(rp, "reproduce", functools.partial(rp.reproduce, rows=rows))
    code = main(["reproduce", "--duration", "0.5", "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err.strip().splitlines()
    stopped = [ln for ln in err if ln.startswith("safl: run stopped")]
    assert code == 1 and stopped and all("max_task_error_m = 0.001 m at t = " in ln for ln in stopped)
    assert err[-1].startswith("safl: ") and "stopped by a guard" in err[-1]
    assert (tmp_path / "r" / "runs.csv").is_file()
