"""Typed YAML scenarios and the ``safl`` command line."""

import json
from pathlib import Path

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed

from safl.cli import main
from safl.systems.config import Scenario
from safl.models.scenario import available_scenarios, dump_scenario, load_scenario, scenario_path
from safl.systems.config import AflConfig

REQUIRED_KEYS = ("int_e2", "int_tau2", "e_final_norm", "max_e_norm_after_10s", "max_estimate_abs",
                 "boundary_layer_time_s", "sim_time_s", "wall_time_s", "realtime_factor", "derivative_evaluations")


def test_committed_scenario_is_the_paper_setup():
    assert "known-jacobian" in available_scenarios()
    s = load_scenario("known-jacobian")
    assert (s.law, s.controller, s.duration_s, s.seed) == ("known", "afl", 60.0, 0)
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


@pytest.mark.parametrize("text, key", [
    ("bogus_key: 1\n", "bogus_key"),
    ("gains:\n  K_rr: [1.0, 2.0]\n", "K_rr"),
    ("gains:\n  projection:\n    wmax: 3.0\n", "wmax"),
    ("robot:\n  q_0: [0.0, 0.0]\n", "q_0"),
])
def test_unknown_yaml_key_rejected(tmp_path, text, key):
    path = write(tmp_path, "bad.yaml", text)
    with pytest.raises(ValueError, match=key):
        load_scenario(filename=path)
    with pytest.raises(ValueError, match=key):
        load_scenario("known-jacobian", overrides=path)


def test_overrides_file_changes_only_its_keys(tmp_path):
    path = write(tmp_path, "over.yaml", "duration_s: 5.0\ngains:\n  K_r: [40.0, 10.0]\n  projection:\n"
                                        "    w_max: 50.0\nsimulator:\n  accuracy: 1.0e-4\n")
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
    assert main(["simulate", "--controller", "pd", "--config", str(cfg), "--duration", "1", "--seed", "4",
                 "--json", "--out", str(tmp_path / "pd")]) == 0
    metrics = json.loads(capsys.readouterr().out)
    assert metrics["controller"] == "pd" and metrics["seed"] == 4  # the command line wins over the file
    assert metrics["max_estimate_abs"] == 0.0 and metrics["boundary_layer_time_s"] == 0.0


@pytest.mark.parametrize("argv, message", [
    (["simulate", "--duration", "-1"], "duration_s"),
    (["simulate", "--duration", "0"], "duration_s"),
    (["simulate", "--seed", "-2", "--duration", "0.1"], "seed"),
    (["simulate", "--config", "/nonexistent/over.yaml"], "does not exist"),
])
def test_bad_cli_input_returns_nonzero_with_message(tmp_path, capsys, argv, message):
    code = main(argv + ["--out", str(tmp_path / "x"), "--json"])
    err = capsys.readouterr().err
    assert code != 0
    assert "safl: error" in err and message in err
    assert not (tmp_path / "x" / "log.npz").exists()  # nothing was simulated


def test_cli_unknown_key_in_config_names_the_key(tmp_path, capsys):
    cfg = write(tmp_path, "bad.yaml", "gains:\n  Kr: [1.0, 1.0]\n")
    assert main(["simulate", "--config", str(cfg), "--out", str(tmp_path / "x")]) != 0
    assert "Kr" in capsys.readouterr().err


def test_cli_bad_gain_in_config_is_rejected_before_simulating(tmp_path, capsys):
    cfg = write(tmp_path, "bad.yaml", "gains:\n  K_r: [50.0, -20.0]\n")
    assert main(["simulate", "--config", str(cfg), "--out", str(tmp_path / "x")]) == 2
    assert "K_r" in capsys.readouterr().err
    assert not (tmp_path / "x" / "log.npz").exists()


@pytest.mark.parametrize("argv", [["simulate", "--controller", "nonsense"], ["simulate", "--scenario", "nope"],
                                  ["simulate", "--duration", "abc"], ["frobnicate"], []])
def test_argparse_errors_exit_nonzero(capsys, argv):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code != 0
    assert "usage: safl" in capsys.readouterr().err


def test_scenario_path_points_to_package_data():
    p = scenario_path("known-jacobian")
    assert isinstance(p, Path) and p.suffix == ".yaml" and p.is_file()
