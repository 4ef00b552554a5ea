"""Numeric Lyapunov checks: Vdot (a) through Drake vs (b) the proof's closed form, the
uncertain term f of (11)/(12) against Drake's accelerations, the a-priori bounds, and the
three negative controls of issue 6 (each must make a check fail).

Runs are short (a few simulated seconds) and the fit of (13) uses a reduced sample
(:data:`SMALL`) so the default suite stays fast; the full figures come from
``safl check-lyapunov``.
"""

import copy

import numpy as np
import pytest
from safl.analysis.bounds.error_dynamics import case_for_scenario
from safl.analysis.bounds.ideal_network import SampleSpec, ideal_parameters
from safl.analysis.bounds.lyapunov import VDOT_TOL, AssumedDesign, _DiagramProbe, analyse_run
from safl.analysis.bounds.model_facts import PlantModel
from safl.analysis.bounds.uub import a_priori_constants, check_bounds, check_lyapunov, public_report, subtask_check
from safl.analysis.runs.simulation import simulate
from safl.models.scenarios.io import load_scenario

SMALL = SampleSpec(num_fit=150, num_validation=60, max_nfev=8)
DURATION = 3.0


def _run(name, duration=DURATION, mutate=None, factory=None):
    sc = load_scenario(name)
    sc.duration_s = duration
    if mutate is not None:
        mutate(sc)
    return simulate(sc, keep_diagram=True, controller_factory=factory)


@pytest.fixture(scope="module")
def known_run():
    return _run("known-jacobian")


@pytest.fixture(scope="module")
def uncertain_run():
    return _run("uncertain-jacobian")


def _trace(res, design=None, spec=SMALL, gains=None):
    model = PlantModel(res.closed_loop.plant, res.closed_loop.arm)
    g = gains or (design.gains if design is not None else res.scenario.gains)
    fit, _, _ = ideal_parameters(res.scenario, model, spec=spec, gains=g)
    return analyse_run(res, fit=fit, design=design, model=model), fit, model


def test_vdot_a_equals_b_known_jacobian(known_run):
    tr, fit, model = _trace(known_run)
    comp = tr.comparison(VDOT_TOL)
    assert comp["passed"], comp
    assert comp["max_mismatch_over_term_scale"] < 1e-10  # measured ~1e-14: every term is exact
    # the terms that vanish by construction / Property 2 do vanish
    assert np.max(np.abs(tr.terms["e'(edot coupling) - r'A'e"])) < 1e-12 * np.max(tr.term_scale)
    assert np.max(np.abs(tr.terms["r'(Mdot/2 - C)r"])) < 1e-12 * np.max(tr.term_scale)
    # V is the sum of its parts and the sandwich (22) holds with the a-priori constants
    net_model = ideal_parameters(known_run.scenario, model, spec=SMALL)[1]
    const = a_priori_constants(known_run.scenario, fit, net_model, model)
    rep = check_bounds(tr, const, fit, transient_s=1.0)
    assert rep["sandwich_violations"] == 0
    assert rep["samples_violated_34"] == 0 and rep["samples_checked"] == len(tr.t)


@pytest.mark.parametrize(
    "name, rtol", [("known-jacobian", 1e-10), ("uncertain-jacobian", 1e-10), ("redundant", 1e-7)]
)  # (57): d/dt[(I - J^+J) g] is a 4th-order FD
def test_open_loop_identity_11_against_drake_accelerations(name, rtol, known_run, uncertain_run):
    """M rdot = -C r - tau + f (11) with rdot from Drake's qddot and f of (12)/(41)/(57) from
    the plant and this package's formulas (Phi_hat_dot from (43) computed here)."""
    res = {"known-jacobian": known_run, "uncertain-jacobian": uncertain_run}.get(name) or _run(name, duration=1.0)
    loop = res.closed_loop
    model = PlantModel(loop.plant, loop.arm)
    case = case_for_scenario(res.scenario, model)
    probe = _DiagramProbe(loop)
    nl = len(res.estimates[0]) - loop.controller.compensator.num_states
    for k in range(0, len(res.t), max(1, len(res.t) // 15)):
        t = res.t[k]
        x_d, xd, xdd = loop.trajectory.evaluate(t)
        _, vdot, th_dot = probe.derivatives(t, res.q[k], res.v[k], res.estimates[k])
        law_state = res.estimates[k][len(res.estimates[k]) - nl :] if nl else None
        st = case.state(res.q[k], res.v[k], x_d, xd, xdd, law_state)
        if nl:  # our (43) is what the controller integrates
            np.testing.assert_allclose(st.extra["phi_hat_dot"], th_dot[-nl:], rtol=0, atol=1e-14)
        lhs = st.M @ (st.sdot - vdot)
        rhs = -st.C @ st.r - res.tau[k] + st.f
        scale = 1 + np.abs(st.f).max() + np.abs(res.tau[k]).max()
        np.testing.assert_allclose(lhs, rhs, rtol=0, atol=rtol * scale)
        np.testing.assert_allclose(st.r, res.r[k], rtol=0, atol=1e-12)  # our r == the logged r


def test_vdot_a_equals_b_uncertain_jacobian(uncertain_run):
    tr, _, _ = _trace(uncertain_run)
    comp = tr.comparison(VDOT_TOL)
    assert comp["passed"] and comp["max_mismatch_over_term_scale"] < 1e-10, comp
    # the J~ qdot term of (40) and the update (43) cancel exactly (unprojected)
    s = tr.terms["-e'W_J Phi~ (J~qdot of (40))"] + tr.terms["-Phi~'Gamma_J^-1 raw (43)"]
    assert np.max(np.abs(s)) < 1e-12 * np.max(tr.term_scale)


def test_negative_control_flipped_sign_of_43(uncertain_run):
    """The controller integrates Phi_hat_dot = +Gamma_J W_J^T e; the analysis assumes (43)."""

    def flipped(plant, arm, scenario):
        from safl.models.assembly.controller_side import scenario_controller

        ctrl = scenario_controller(plant, arm, scenario)
        raw = ctrl.law.raw_update  # the sign of (43) flipped (Gamma_J itself is a context parameter)
        ctrl.law.raw_update = lambda W_J, e, Gamma_J=None: -raw(W_J, e, Gamma_J)
        return ctrl

    bad = _run("uncertain-jacobian", factory=flipped)
    design = AssumedDesign(gains=bad.scenario.gains, kinematic=bad.scenario.law.kinematic_adaptation)
    tr, _, _ = _trace(bad, design)
    comp = tr.comparison(VDOT_TOL)
    assert not comp["passed"], comp
    # measured 7.7e-6 on this 3 s run, vs ~1e-15 when the analysis matches the controller
    assert comp["max_mismatch_over_term_scale"] > 3 * VDOT_TOL
    # ... and an analysis that assumes the flipped law agrees again (the mismatch is the sign)
    tr2, _, _ = _trace(
        bad,
        AssumedDesign(gains=bad.scenario.gains, kinematic=bad.scenario.law.kinematic_adaptation, phi_update_sign=-1.0),
    )
    assert tr2.comparison(VDOT_TOL)["passed"]


def test_negative_control_misprinted_minus_J_hat_r_of_40(uncertain_run):
    sc = uncertain_run.scenario
    tr, _, _ = _trace(
        uncertain_run, AssumedDesign(gains=sc.gains, kinematic=sc.law.kinematic_adaptation, e_dot_sign=-1.0)
    )
    comp = tr.comparison(VDOT_TOL)
    assert not comp["passed"], comp
    assert comp["max_mismatch_over_term_scale"] > 10 * VDOT_TOL


def test_negative_control_gamma_w_zero_with_analysis_assuming_16():
    def no_w_adaptation(sc):
        sc.gains.Gamma_w = 0.0

    bad = _run("known-jacobian", mutate=no_w_adaptation)
    paper = load_scenario("known-jacobian").gains  # the analysis still assumes (16) with Gamma_w = I
    tr, _, _ = _trace(bad, AssumedDesign(gains=paper), gains=paper)
    comp = tr.comparison(VDOT_TOL)
    assert not comp["passed"], comp
    assert comp["max_mismatch_over_term_scale"] > 10 * VDOT_TOL


def test_analysis_rejects_zero_adaptation_gain_in_v(known_run):
    g = copy.deepcopy(known_run.scenario.gains)
    g.Gamma_p = 0.0
    with pytest.raises(ValueError, match="Gamma_p"):
        analyse_run(known_run, design=AssumedDesign(gains=g))


def test_analysis_needs_kept_diagram():
    sc = load_scenario("known-jacobian")
    sc.duration_s = 0.2
    res = simulate(sc)
    with pytest.raises(ValueError, match="keep_diagram"):
        analyse_run(res)


def test_a_priori_constants_do_not_depend_on_the_run(known_run):
    """Constants come from the design, the plant sample and the fit only."""
    model = PlantModel(known_run.closed_loop.plant, known_run.closed_loop.arm)
    fit, net, _ = ideal_parameters(known_run.scenario, model, spec=SMALL)
    c1 = a_priori_constants(known_run.scenario, fit, net, model)
    other = load_scenario("known-jacobian")
    other.duration_s = 123.0
    other.seed = 7
    fit2, net2, _ = ideal_parameters(other, PlantModel.from_variant("2dof"), spec=SMALL)
    c2 = a_priori_constants(other, fit2, net2, PlantModel.from_variant("2dof"))
    assert c1.as_dict() == c2.as_dict()
    assert c1.beta == pytest.approx(min(7.6, 20.0 - c1.delta))  # (35)
    assert c1.ultimate_bound_z > 0 and np.isfinite(c1.ultimate_bound_z)
    # ideal parameters lie in the projection's inner set (needed for the projection property)
    th = fit.theta()
    assert np.all(th >= fit.lower - 1e-12) and np.all(th <= fit.upper + 1e-12)
    # the fit is a fit: the refinement does not increase the cost, eps_bar covers both samples
    assert fit.cost_final <= fit.cost_initial
    assert fit.eps_bar >= max(fit.eps_max_fit, fit.eps_max_validation)
    assert fit.eps_rms_fit < 0.2 * fit.f_rms  # the network explains most of f (measured ~1.5 % rms)


def test_check_lyapunov_report_and_cli_exit_status(monkeypatch, known_run, capsys):
    rep = check_lyapunov(known_run.scenario, result=known_run, spec=SMALL)
    assert rep["passed"] and rep["property_2_passed"]
    pub = public_report(rep)
    assert "_trace" not in pub and pub["bounds"]["samples_checked"] == len(known_run.t)

    import safl.analysis.bounds.uub as uub

    from safl.cli import main

    def failing(scenario, duration_s=None, progress=None):
        out = dict(rep)
        out["passed"] = False
        return out

    monkeypatch.setattr(uub, "check_lyapunov", failing)
    assert main(["check-lyapunov", "--scenario", "known-jacobian", "--json"]) == 1
    monkeypatch.setattr(uub, "check_lyapunov", lambda scenario, duration_s=None, progress=None: rep)
    assert main(["check-lyapunov", "--scenario", "known-jacobian"]) == 0
    assert "PASSED" in capsys.readouterr().out


def test_redundant_vdot_and_vs():
    res = _run("redundant", duration=1.5)
    tr, _, _ = _trace(res, spec=SampleSpec(num_fit=100, num_validation=40, max_nfev=5))
    comp = tr.comparison(VDOT_TOL)
    assert comp["passed"], comp
    assert comp["Vs_passed"], comp
    np.testing.assert_allclose(tr.Vs, 0.5 * tr.ys**2)


def test_redundant_report_65_66_and_wrong_subtask_gain_is_caught():
    res = _run("redundant", duration=1.5)
    spec = SampleSpec(num_fit=100, num_validation=40, max_nfev=5)
    rep = check_lyapunov(res.scenario, result=res, spec=spec, subtask_samples=200)
    sub = rep["subtask_a_priori"]
    assert sub["samples_checked"] == len(res.t)
    # the counts and margins are the run's: recomputed here from the trace with the report's c, kappa
    tr = rep["_trace"]
    c, kappa = sub["c"], sub["kappa"]
    assert c > 0 and kappa > 0
    margin_65 = -c * tr.ys**2 + kappa - tr.Vsdot_a  # (65)
    bound_66 = np.sqrt(tr.ys[0] ** 2 * np.exp(-2 * c * (tr.t - tr.t[0])) + kappa / c)  # (66)
    assert sub["samples_violated_65"] == np.sum(margin_65 < 0) == 0
    assert sub["worst_margin_65"] == pytest.approx(margin_65.min(), rel=1e-9)
    assert sub["samples_violated_66"] == np.sum(bound_66 < np.abs(tr.ys)) == 0
    assert sub["worst_margin_66"] == pytest.approx(np.min(bound_66 - np.abs(tr.ys)), rel=1e-9)
    assert sub["ultimate_bound_y_s"] == pytest.approx(np.sqrt(kappa / c), rel=1e-12)
    assert sub["observed_max_y_s_after_transient"] == pytest.approx(np.abs(tr.ys).max(), rel=1e-12)  # 1.5 s run
    assert sub["passed"] and rep["passed"]
    # negative control: a trace in which (65) fails at 3 samples and (66) at 2 is reported so
    bad = copy.copy(tr)
    bad.Vsdot_a, bad.ys = tr.Vsdot_a.copy(), tr.ys.copy()
    bad.Vsdot_a[[3, 5, 7]] = 2 * kappa
    bad.ys[[-1, -2]] = 2 * sub["ultimate_bound_y_s"] + 2 * abs(tr.ys[0])
    bad_sub = subtask_check(bad, res.scenario, e_bar=sub["e_bar"], r_bar=sub["r_bar"], num_samples=200)
    # (the raised y_s also breaks (65) at its 2 samples: c y_s^2 > 4 kappa there)
    assert bad_sub["samples_violated_65"] == 5 and bad_sub["samples_violated_66"] == 2 and not bad_sub["passed"]
    assert rep["vdot_comparison"]["Vs_passed"]
    # negative control: the analysis assumes k_s = 5 while the controller runs k_s = 10
    wrong = copy.deepcopy(res.scenario.law.subtask)
    wrong.k_s = 0.5 * res.scenario.law.subtask.k_s
    tr, _, _ = _trace(res, AssumedDesign(gains=res.scenario.gains, subtask=wrong), spec=spec)
    comp = tr.comparison(VDOT_TOL)
    assert not comp["Vs_passed"] and not comp["passed"], comp


def test_analysis_rejects_sampled_controller_before_simulating(known_run):
    res = copy.copy(known_run)
    res.scenario = copy.deepcopy(known_run.scenario)
    res.scenario.sim_to_real.period_s = 1e-3
    with pytest.raises(ValueError, match="sim_to_real"):
        analyse_run(res)
