"""The tightened a-priori bound (analysis/bounds/uub_tight.py) and the a-posteriori certificate
(analysis/bounds/certificate.py), docs/bounds.md: every sampling check has 0 violations on >= 2e4
states and its negative control is caught; the constants against independent oracles; the
certificate on a short run, with a wrong assumed design (must fail) and with a payload step
(must say why it does not hold)."""

import copy

import numpy as np
import pytest
from safl.analysis.bounds import uub_tight
from safl.analysis.bounds.certificate import IDENTITY_TOL, certificate, certify_run
from safl.analysis.bounds.ideal_network import SampleSpec, ideal_parameters
from safl.analysis.bounds.lyapunov import AssumedDesign, analyse_run
from safl.analysis.bounds.model_facts import PlantModel
from safl.analysis.bounds.uub import cached_inertia_bounds
from safl.analysis.runs.simulation import simulate
from safl.models.scenarios.io import load_scenario

SMALL = SampleSpec(num_fit=150, num_validation=60, max_nfev=8)
NUM = 20000


@pytest.fixture(scope="module")
def design():
    sc = load_scenario("known-jacobian")
    model = PlantModel.from_variant(sc.robot.variant)
    fit, net, _ = ideal_parameters(sc, model, spec=SMALL)
    inertia = cached_inertia_bounds(model)
    const, sup = uub_tight.tight_constants(sc, fit, net, inertia)
    return sc, model, fit, net, inertia, const, sup


def _caught(chk):
    assert chk["samples"] >= NUM
    assert chk["violations"] == 0 and chk["worst_margin"] >= 0, chk
    assert chk["negative_control_violations"] > 0, chk  # the constant x 0.9 is caught
    assert set(chk["samples_by_kind"]) == {"uniform", "adversarial", "near_maximiser"}


def test_ideal_network_sup_T1(design, rng, fuzzy_oracle):
    sc, model, fit, net, inertia, const, sup = design
    _caught(uub_tight.check_ideal_output_sup(net, fit, sup, rng, NUM))
    # the maximiser found attains grid_max (oracle network, loop over rules), and B >= it
    for k in range(fit.w.shape[1]):
        chi = uub_tight._chi_at_argmax(net, sup, k)
        phi = fuzzy_oracle.network(sc.gains.rules_per_input, fit.p, fit.delta, chi)[0]
        val = abs(float(fit.w[:, k] @ phi))
        assert val == pytest.approx(sup.grid_max[k], rel=1e-9)
        assert sup.B[k] >= val and sup.B[k] <= 3.0 * val  # the branch and bound stops at its cell budget
    # a deliberately small constant (x 0.5) fails the same check
    bad = uub_tight.check_ideal_output_sup(net, fit, sup, rng, NUM, scale=0.5)
    assert bad["violations"] > 0


def test_estimate_box_T2(design, rng, fuzzy_oracle):
    sc, model, fit, net, inertia, const, sup = design
    _caught(uub_tight.check_estimate_box(net, fit, sup, sc.gains, rng, NUM))
    # the w_hat part is attained: all MFs at 1 (p_hat = 0, chi = 0), w_hat = w_max
    pc = sc.gains.projection
    phi = fuzzy_oracle.network(sc.gains.rules_per_input, np.zeros(net.b), np.full(net.b, 1.0), np.zeros(10))[0]
    assert float(np.full(net.a, pc.w_max) @ phi) == pytest.approx(pc.w_max * net.a, rel=1e-12)
    assert const.U_hat == pytest.approx(pc.w_max * net.a)
    assert const.gamma == pytest.approx(const.eps_bar + np.linalg.norm(np.asarray(const.B) + pc.w_max * net.a))


def test_last_step_T3_against_closed_form(design, rng):
    sc, model, fit, net, inertia, const, sup = design
    g, k, a_e, m2 = const.gamma, const.K_r_min, const.alpha_min, const.m2
    # h = 0 and k >= 2 m2 a_e: max over rho of (g rho - k rho^2)/(2 a_e) + m2 rho^2 / 2 at rho = g / (2 (k - m2 a_e))
    assert k >= 2 * m2 * a_e
    oracle = g**2 / (8 * a_e * (k - m2 * a_e))
    assert const.V_star == pytest.approx(oracle, rel=1e-4) and const.V_star >= oracle  # grid margin
    ls = uub_tight.last_step(g, k, a_e, m2)
    _caught(uub_tight.check_last_step(ls, g, k, a_e, m2, rng, num=NUM))
    # with an |e| term h > 0 the sampled maximum stays below V*
    ls_h = uub_tight.last_step(1.0, k, a_e, m2, h=0.7)
    _caught(uub_tight.check_last_step(ls_h, 1.0, k, a_e, m2, rng, h=0.7, num=NUM))
    assert const.ultimate_bound_z == pytest.approx(np.sqrt(2 * const.V_star / min(1.0, inertia.m1)))
    assert const.ultimate_bound_z <= 2e4


def test_property_1_T4(design, rng):
    sc, model, fit, net, inertia, const, sup = design
    _caught(uub_tight.check_property_1(model, inertia, rng, NUM))


@pytest.fixture(scope="module")
def short_run():
    sc = load_scenario("known-jacobian")
    sc.duration_s = 4.0
    return simulate(sc, keep_diagram=True)


def test_certificate_short_run_and_wrong_design(short_run):
    res = short_run
    sc = res.scenario
    model = PlantModel(res.closed_loop.plant, res.closed_loop.arm)
    fit, net, _ = ideal_parameters(sc, model, spec=SMALL)
    tr = analyse_run(res, fit=fit, model=model)
    cert = certificate(res, tr, sc, model, net, T=1.0)
    assert cert["certificate_holds"], cert["reason"]
    assert cert["identity_rel_error"] <= IDENTITY_TOL
    obs = cert["observed"]
    # observed: max |z| on the 10 ms grid, never below the logged samples' max after T
    after = tr.t >= 1.0
    assert obs["max_z_after_T"] >= tr.z_norm[after].max() * (1 - 1e-9)
    assert obs["grid_points_after_T"] >= 290
    assert cert["ultimate_bound_z"] >= obs["max_z_after_T"]
    # the certified bound from the definitions: g_T from the logged residual is a lower bound of the grid's
    d = np.linalg.norm(tr.f - tr.u_hat, axis=1)
    assert cert["g_T_max_residual"] >= d[after].max() * (1 - 1e-9)
    # negative control: the certificate assuming a wrong K_r (x 1.5) fails its identity
    wrong = copy.deepcopy(sc.gains)
    wrong.K_r = [1.5 * x for x in sc.gains.K_r]
    tr_bad = analyse_run(res, fit=fit, model=model, design=AssumedDesign(gains=wrong))
    bad = certificate(res, tr_bad, sc, model, net, gains=wrong, T=1.0)
    assert not bad["certificate_holds"] and "identity fails" in bad["reason"]


def test_the_certified_radius_is_its_formula_with_an_independent_lambda_1(short_run):
    """``ultimate_bound_z = sqrt(2 V* / lambda_1)`` with ``lambda_1 = min(1, min_t eig M(q(t)))``
    over the grid after T, M taken here from Drake's plant at the interpolated q (not from the
    certificate's own case). Negative control: the radius without lambda_1 is far from it (an
    injected bug that dropped lambda_1 made it 7.4x smaller and every other test passed)."""
    from safl.analysis.runs.simulation import FINE_GRID_S, hermite_positions

    res = short_run
    sc = res.scenario
    model = PlantModel(res.closed_loop.plant, res.closed_loop.arm)
    fit, net, _ = ideal_parameters(sc, model, spec=SMALL)
    cert = certificate(res, analyse_run(res, fit=fit, model=model), sc, model, net, T=1.0)
    plant, arm = res.closed_loop.plant, res.closed_loop.arm
    tg = np.append(np.arange(res.t[0], res.t[-1], FINE_GRID_S), res.t[-1])
    Q = hermite_positions(res.t, res.q, res.v, tg)[tg >= cert["T_s"]]
    ctx = plant.CreateDefaultContext()
    cols = [j.velocity_start() for j in arm.joints]
    eig_min = []
    for q in Q:
        for j, qj in zip(arm.joints, q):
            j.set_angle(ctx, qj)
        M = plant.CalcMassMatrix(ctx)[np.ix_(cols, cols)]
        eig_min.append(np.linalg.eigvalsh(M)[0])
    lam1 = min(1.0, min(eig_min))
    assert cert["lambda1_run"] == pytest.approx(lam1, rel=1e-9)
    assert cert["ultimate_bound_z"] == pytest.approx(np.sqrt(2.0 * cert["V_star"] / lam1), rel=1e-12)
    assert lam1 < 0.5  # the check is informative: lambda_1 changes the radius by > sqrt(2)
    assert abs(np.sqrt(2.0 * cert["V_star"]) / cert["ultimate_bound_z"] - 1) > 0.3  # negative control


def test_certificate_with_a_payload_step_says_why_not():
    sc = load_scenario("known-jacobian")
    sc.duration_s = 3.0
    sc.faults.payload_kg = 1.0
    sc.faults.payload_time_s = 1.5
    cert = certify_run(sc, T=1.0, spec=SMALL)
    assert not cert["certificate_holds"]
    assert "identity fails from t = 1.5" in cert["reason"] and "payload_kg=1.0" in cert["reason"]
    assert cert["identity_rel_error"] > 1e-3


def test_check_lyapunov_reports_the_bounds(short_run):
    """The report's keys (``safl check-lyapunov --json``), and the ratios from their parts."""
    from safl.analysis.bounds.uub import check_lyapunov, public_report

    rep = public_report(check_lyapunov(short_run.scenario, result=short_run, spec=SMALL, check_samples=NUM))
    b = rep["bounds"]
    obs = b["observed"]["max_z_after_T"]
    assert b["observed"]["T_s"] == pytest.approx(2.0)  # capped at half the 4 s run
    t, p = b["a_priori_tight"], b["a_posteriori"]
    assert t["bound_over_observed"] == pytest.approx(t["ultimate_bound_z"] / obs)
    assert p["bound_over_observed"] == pytest.approx(p["ultimate_bound_z"] / obs)
    assert t["ultimate_bound_z"] * 1000 <= b["paper_chain"]["ultimate_bound_z"]
    assert p["certificate_holds"] is True and p["identity_rel_error"] <= IDENTITY_TOL
    assert set(b["sampling_checks"]) == {
        "T1_ideal_network_sup",
        "T2_estimate_box",
        "T3_last_step_exact",
        "T4_property_1",
    }
    for chk in b["sampling_checks"].values():
        assert {"samples", "violations", "worst_margin"} <= set(chk) and chk["violations"] == 0
    assert sum(t["gamma_shares"].values()) == pytest.approx(1.0)
    assert sum(b["paper_chain"]["gamma_shares"].values()) == pytest.approx(1.0)
    assert sum(b["paper_chain"]["c_shares"].values()) == pytest.approx(1.0)
    assert "_grid" not in b and rep["passed"] is True
