"""One metrics path: ``safl simulate``, ``safl reproduce`` and ``safl montecarlo`` report the
same figures for the same run (scenario, seed, duration), because all three take them from
:func:`safl.analysis.runs.metrics.compute_metrics`."""

import dataclasses as dc
import io
import json
from contextlib import redirect_stdout

import pytest
from safl.analysis.runs import montecarlo
from safl.analysis.runs.metrics import TIMING_FIELDS
from safl.analysis.studies import reproduce
from safl.models.scenarios.io import dump_scenario, load_scenario

from safl import cli
from safl.jsonio import dumps

DURATION_S = 12.0  # > 10 s, so that the after-10-s peak is defined


def _simulate_json(out, *extra) -> dict:
    """``safl simulate --scenario known-jacobian --duration DURATION_S --json EXTRA``: its metrics."""
    buf = io.StringIO()
    with redirect_stdout(buf):
        code = cli.main(
            ["simulate", "--scenario", "known-jacobian", "--duration", str(DURATION_S), "--json", "--out", str(out)]
            + list(extra)
        )
    assert code == 0
    return json.loads(buf.getvalue().strip().splitlines()[-1])


@pytest.fixture(scope="module")
def three_paths(tmp_path_factory):
    """``safl simulate`` as committed and with the effort meter on, reproduce's row 1 and a
    Monte Carlo seed (metered) of known-jacobian, seed 0, DURATION_S."""
    out = tmp_path_factory.mktemp("simulate")
    config = out / "table2.yaml"  # what reproduce's second, metered run of a row switches on
    config.write_text("effort_beyond_gravity: true\n")
    plain = _simulate_json(out / "plain")
    metered = _simulate_json(out / "metered", "--config", str(config))
    records, _ = reproduce.run_rows([0], duration=DURATION_S, rows=[reproduce.ROWS[0]])
    scenario = dc.replace(load_scenario("known-jacobian"), duration_s=DURATION_S, effort_beyond_gravity=True)
    mc_record = montecarlo.run_one(dump_scenario(scenario), 0, {})
    return (plain, metered), records[0], mc_record


def _run_figures(metrics: dict) -> dict:
    """Every figure that does not measure the machine."""
    return {k: v for k, v in metrics.items() if k not in set(TIMING_FIELDS) | {"scenario"}}


def test_reproduce_row_1_is_safl_simulate_bit_for_bit(three_paths):
    """Table II row 1 is the run ``safl simulate --scenario known-jacobian`` makes: every
    figure equal (==, not approx), only int_tau_minus_g2 (which plain simulate does not
    integrate) taken from the metered run, also bit for bit."""
    (plain, metered), rec, _ = three_paths
    assert rec.row == 1 and rec.status == "ok"
    assert (rec.int_e2, rec.int_tau2, rec.e_final_norm) == (plain["int_e2"], plain["int_tau2"], plain["e_final_norm"])
    assert rec.max_e_after_10s == plain["max_e_norm_after_10s"]
    assert plain["int_tau_minus_g2"] is None
    assert (
        rec.int_tau_minus_g2 == metered["int_tau_minus_g2"] and rec.metrics["int_tau_minus_g2"] == rec.int_tau_minus_g2
    )
    expected = {**_run_figures(plain), "int_tau_minus_g2": metered["int_tau_minus_g2"]}
    assert _run_figures(json.loads(dumps(rec.metrics))) == expected


def test_the_metered_run_would_not_be_row_1(three_paths):
    """Negative control: the meter's integrator state changes the steps, so a row 1 taken
    from the metered run (what reproduce did) fails the bit-for-bit test above."""
    (plain, metered), _, _ = three_paths
    assert metered["int_e2"] != plain["int_e2"]
    assert metered["derivative_evaluations"] != plain["derivative_evaluations"]


def test_the_three_commands_agree(three_paths):
    """The metered simulate and a metered Monte Carlo seed give the same figures, and row 1
    has the metered run's int_tau_minus_g2."""
    (_, simulated), rec, mc_record = three_paths
    assert mc_record["bounded"]
    for name in ("int_e2", "int_tau2", "int_tau_minus_g2", "max_e_norm_after_10s", "e_final_norm", "max_tau_abs"):
        assert simulated[name] == pytest.approx(mc_record[name], rel=1e-12, abs=0), name
    assert simulated["int_tau_minus_g2"] == rec.metrics["int_tau_minus_g2"]
    # every figure that does not measure the machine agrees, not only the ones above
    assert _run_figures(simulated) == {k: mc_record[k] for k in _run_figures(simulated)}


def test_the_peak_from_the_logged_steps_would_not_agree(three_paths):
    """Negative control: the peak over the logged steps (what reproduce and montecarlo used
    to report) differs from the grid peak by more than the tolerance above, so a path that
    computed its own peak would fail the agreement test."""
    (simulated, _), _, _ = three_paths
    grid, logged = simulated["max_e_norm_after_10s"], simulated["max_e_norm_after_10s_logged"]
    assert abs(grid - logged) > 1e-6 * grid


def test_effort_beyond_gravity_is_integrated_in_the_diagram():
    """int |tau - g(q)|^2 dt from the diagram's quadrature against the trapezoid rule over a
    densely logged run (max step 2 ms, accuracy 1e-6), with g = -CalcGravityGeneralizedForces
    of the plant at the logged q (Drake's convention: the force on the system is -G)."""
    import numpy as np
    from pydrake.multibody.plant import MultibodyPlant
    from safl.analysis.runs.simulation import simulate
    from safl.models.robots.planar import add_planar_arm

    sc = load_scenario("known-jacobian")
    sc.effort_beyond_gravity = True
    sc.duration_s, sc.simulator.accuracy, sc.simulator.max_step_size = 2.0, 1e-6, 2e-3
    res = simulate(sc)
    plant = MultibodyPlant(0.0)
    add_planar_arm(plant, "2dof")
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    f = []
    for q, tau in zip(res.q, res.tau):
        plant.SetPositions(ctx, q)
        d = tau + plant.CalcGravityGeneralizedForces(ctx)  # tau - G(q)
        f.append(d @ d)
    f = np.array(f)
    oracle = float(np.sum(np.diff(res.t) * 0.5 * (f[1:] + f[:-1])))
    assert res.int_tau_minus_g2 == pytest.approx(oracle, rel=1e-2)
    # negative control: without subtracting gravity the figure is int_tau2, 4 orders larger
    assert res.int_tau2 > 1e3 * res.int_tau_minus_g2
    # and a scenario that does not ask for it reports None
    sc.effort_beyond_gravity, sc.duration_s = False, 0.2
    assert simulate(sc).int_tau_minus_g2 is None
