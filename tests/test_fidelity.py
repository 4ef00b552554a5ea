"""Excitation of the link lengths, the persistently exciting scenario, Fig. 6, effort beyond
gravity, the paper-ordering lines and the hand-written scipy reference.

Oracles: closed-form integrals, Drake's own MultibodyPlant (Jacobian, M, C, G), the arm's
gravity torque written by hand from the URDF's masses and centres of mass, and synthetic
records with known orderings. Each check has a negative control that must fail.
"""

import dataclasses as dc
import re
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from pydrake.multibody.tree import JacobianWrtVariable
from safl.analysis.runs.excitation import (
    desired_path_gramian,
    excitation_gramian,
    excitation_measure,
    excitation_metrics,
    fig6_caption,
    gramian,
    link_length_error_final,
    plot_fig6,
    predicted_convergence_exponent,
    regressor_series,
)
from safl.analysis.runs.metrics import compute_metrics
from safl.analysis.runs.simulation import simulate
from safl.models.robots.planar import make_planar_arm_plant
from safl.models.scenarios.io import load_scenario

ROOT = Path(__file__).resolve().parents[1]
G0 = 9.81
# the 2-DOF arm's moving links (models/robots/planar_2dof_locked.urdf): masses [kg], lengths and COMs [m]
M2, M3 = 0.8, 0.5
L2, L3 = 0.30, 0.25
C2, C3 = 0.15, 0.125


def hand_gravity(q):
    """g(q) = dV/dq, V = g (m2 c2 sin th1 + m3 (l2 sin th1 + c3 sin th2)), th1 = q1, th2 = q1 + q2
    (positive q turns +x towards +z, gravity -z)."""
    th1, th2 = q[0], q[0] + q[1]
    g2 = G0 * M3 * C3 * np.cos(th2)
    return np.array([G0 * (M2 * C2 + M3 * L2) * np.cos(th1) + g2, g2])


# ----------------------------------------------------------------------------- runs (shared)
@pytest.fixture(scope="module")
def pe_run():
    return simulate(load_scenario("uncertain-jacobian-pe"))


@pytest.fixture(scope="module")
def paper_run():
    return simulate(load_scenario("uncertain-jacobian"))


# ----------------------------------------------------------------------------- excitation
def test_gramian_matches_closed_form():
    # W(t) = [[cos t, 0], [0, 2 sin t]] (one row per task coordinate): int_0^T W^T W = diag(
    # T/2 + sin 2T / 4, 4 (T/2 - sin 2T / 4)).
    T = 3.0
    t = np.linspace(0.0, T, 20001)
    W = np.zeros((t.size, 2, 2))
    W[:, 0, 0] = np.cos(t)
    W[:, 1, 1] = 2 * np.sin(t)
    expected = np.diag([T / 2 + np.sin(2 * T) / 4, 4 * (T / 2 - np.sin(2 * T) / 4)])
    G = gramian(t, W)
    np.testing.assert_allclose(G, expected, rtol=1e-7, atol=1e-9)
    # negative control: the gramian of W^T (columns swapped into rows) is a different matrix
    W_bad = W.copy()
    W_bad[:, 1, 1] = np.sin(t)
    assert not np.allclose(gramian(t, W_bad), expected, rtol=1e-3)


def test_gramian_rejects_bad_input():
    with pytest.raises(ValueError, match="W: expected shape"):
        gramian(np.zeros(3), np.zeros((4, 2, 2)))
    with pytest.raises(ValueError, match="t: need at least 2"):
        gramian(np.zeros(1), np.zeros((1, 2, 2)))
    with pytest.raises(ValueError, match="non-decreasing"):
        gramian(np.array([0.0, 1.0, 0.5]), np.zeros((3, 2, 2)))


def test_regressor_times_true_lengths_is_plant_tip_velocity(pe_run):
    # J(q) qdot from Drake's MultibodyPlant must equal W_J(q, qdot) Phi_J (eq. (36)).
    plant, arm = make_planar_arm_plant("2dof")
    ctx = plant.CreateDefaultContext()
    W = regressor_series(pe_run)
    idx = np.linspace(0, len(pe_run.t) - 1, 25).astype(int)
    true = np.array(arm.link_lengths)
    for k in idx:
        plant.SetPositions(ctx, pe_run.q[k])
        J = plant.CalcJacobianTranslationalVelocity(
            ctx, JacobianWrtVariable.kV, arm.end_effector_frame, np.zeros(3), plant.world_frame(), plant.world_frame()
        )[list(arm.task_axes)]
        xdot = J @ pe_run.v[k]
        np.testing.assert_allclose(W[k] @ true, xdot, rtol=1e-9, atol=1e-12)
        if np.linalg.norm(xdot) > 1e-3:  # negative control: the wrong (initial-estimate) lengths
            assert not np.allclose(W[k] @ np.array([0.5, 0.5]), xdot, rtol=1e-3, atol=1e-6)


def test_desired_path_gramian_predicts_the_measured_excitation(pe_run, paper_run):
    for res in (pe_run, paper_run):
        measured = np.linalg.eigvalsh(excitation_gramian(res))
        planned = np.linalg.eigvalsh(desired_path_gramian(res.scenario))
        np.testing.assert_allclose(measured, planned, rtol=0.02)
    # the two scenarios differ in excitation by far more than that tolerance (negative control)
    assert excitation_measure(pe_run) > 50 * excitation_measure(paper_run)


def test_desired_path_gramian_rejects_an_unreachable_path():
    sc = load_scenario("uncertain-jacobian-pe")
    sc.trajectory.center = [0.35, 0.0]  # about the first driven joint's axis
    sc.trajectory.radius = 0.6  # beyond the 0.55 m reach of the two links
    with pytest.raises(ValueError, match="outside the reachable"):
        desired_path_gramian(sc)


def test_pe_scenario_estimates_converge_and_tracking_stays_bounded(pe_run):
    m = compute_metrics(pe_run)
    x = excitation_metrics(pe_run)
    assert x["link_length_error_final"] < 0.05
    assert m["max_e_norm_after_10s"] < 0.01  # 10 mm, against a 0.1 m circle
    assert m["min_sigma_J"] > 0.05
    assert x["excitation_lambda_min"] > 3.0
    # the frozen Gamma_J was chosen for a predicted exponent >= 4 on the desired path
    assert (
        predicted_convergence_exponent(
            pe_run.scenario.law.kinematic_adaptation.Gamma_J,
            pe_run.scenario.gains.alpha,
            desired_path_gramian(pe_run.scenario),
        )
        >= 4.0
    )


def test_paper_scenario_estimates_do_not_converge(paper_run):
    # negative control of the convergence claim: same law, same Gamma_J-per-excitation logic,
    # but lambda_min ~ 0.05 rad^2/s and Gamma_J = I: exponent ~ 0.007, the estimates stay near 0.5 m
    x = excitation_metrics(paper_run)
    assert x["predicted_convergence_exponent"] < 0.01
    assert x["link_length_error_final"] > 0.9


def test_link_length_error_final_formula(pe_run):
    est = pe_run.estimates.copy()
    est[-1, -2:] = [0.33, 0.25]  # 10 % on link 1, exact on link 2
    res = dc.replace(pe_run, estimates=est)
    assert link_length_error_final(res) == pytest.approx(0.1, rel=1e-12)
    est[-1, -2:] = [0.30, 0.20]  # exact on link 1, 20 % on link 2
    assert link_length_error_final(dc.replace(pe_run, estimates=est)) == pytest.approx(0.2, rel=1e-12)
    with pytest.raises(ValueError, match="law 'uncertain'"):
        link_length_error_final(dc.replace(pe_run, scenario=load_scenario("known-jacobian")))


def test_predicted_convergence_exponent_checks_input():
    with pytest.raises(ValueError, match="alpha"):
        predicted_convergence_exponent([1.0, 1.0], [0.0, 1.0], np.eye(2))
    assert predicted_convergence_exponent([2.0, 3.0], [4.0, 8.0], np.diag([5.0, 1.0])) == pytest.approx(0.25)


def test_fig6_is_drawn_with_a_caption_of_the_measured_numbers(pe_run, tmp_path):
    path, caption = plot_fig6(pe_run, tmp_path / "fig6.png")
    assert path.exists() and path.stat().st_size > 10_000
    x = excitation_metrics(pe_run)
    assert f"{x['excitation_lambda_min']:.3g}" in caption
    assert f"{x['link_length_error_final']:.3g}" in caption
    assert "converge to the true lengths" in caption
    assert caption == fig6_caption(pe_run)


# ----------------------------------------------------------------------------- effort beyond gravity
def test_effort_system_gravity_matches_hand_written_oracle(rng):
    from safl.systems.monitors.effort import EffortBeyondGravity

    plant, arm = make_planar_arm_plant("2dof")
    meter = EffortBeyondGravity(plant, arm.joints)
    ctx = meter.CreateDefaultContext()
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 2)
        v = rng.uniform(-2, 2, 2)
        tau = rng.uniform(-5, 5, 2)
        meter.get_input_port_plant_state().FixValue(ctx, np.concatenate([q, v]))
        meter.get_input_port_applied_torque().FixValue(ctx, tau)
        g = meter.get_output_port_gravity_torque().Eval(ctx)
        np.testing.assert_allclose(g, hand_gravity(q), rtol=1e-12, atol=1e-12)
        sq = meter.get_output_port_squared_effort_beyond_gravity().Eval(ctx)[0]
        d = tau - hand_gravity(q)
        assert sq == pytest.approx(d @ d, rel=1e-12, abs=1e-12)
        # negative control: Drake's sign (the force ON the system) is the opposite one
        if np.linalg.norm(hand_gravity(q)) > 0.1:
            d_wrong = tau + hand_gravity(q)
            assert abs(sq - d_wrong @ d_wrong) > 1e-6


def test_effort_system_rejects_bad_input():
    from pydrake.multibody.plant import MultibodyPlant
    from safl.systems.monitors.effort import EffortBeyondGravity

    plant, arm = make_planar_arm_plant("2dof")
    with pytest.raises(ValueError, match="joints: need at least one"):
        EffortBeyondGravity(plant, [])
    with pytest.raises(ValueError, match="finalized"):
        EffortBeyondGravity(MultibodyPlant(0.0), arm.joints)


def test_effort_quadrature_in_a_diagram_matches_dense_trapezoid():
    # constant torque, the arm swings under gravity; the in-diagram integral against the
    # hand-written g(q) on a fine log
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, Integrator, LogVectorOutput
    from safl.models.robots.planar import add_planar_arm
    from safl.systems.monitors.effort import connect_effort_beyond_gravity

    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    arm = add_planar_arm(plant, "2dof")
    plant.Finalize()
    tau0 = np.array([1.5, 0.2])
    src = builder.AddSystem(ConstantVectorSource(tau0))
    builder.Connect(src.get_output_port(), plant.get_actuation_input_port())
    meter = connect_effort_beyond_gravity(builder, plant, arm.joints, src.get_output_port())
    quad = builder.AddSystem(Integrator(1))
    builder.Connect(meter.get_output_port_squared_effort_beyond_gravity(), quad.get_input_port())
    log = LogVectorOutput(plant.get_state_output_port(), builder)
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.get_mutable_integrator().set_maximum_step_size(1e-3)
    sim.get_mutable_integrator().set_fixed_step_mode(True)
    ctx = sim.get_mutable_context()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(ctx), [0.0, np.pi / 2])
    sim.AdvanceTo(1.0)
    value = quad.GetMyContextFromRoot(ctx).get_continuous_state_vector()[0]
    data = log.FindLog(ctx)
    t, X = data.sample_times(), data.data().T
    assert np.ptp(X[:, 0]) > 0.1  # the arm really moved
    f = np.array([np.sum((tau0 - hand_gravity(x[:2])) ** 2) for x in X])
    oracle = float(np.sum(np.diff(t) * 0.5 * (f[1:] + f[:-1])))
    assert value == pytest.approx(oracle, rel=1e-4)
    f_plain = np.sum(tau0**2) * t[-1]  # negative control: without removing gravity
    assert abs(value - f_plain) > 0.1 * abs(f_plain)


def test_effort_from_log_matches_hand_written_oracle(rng):
    from safl.systems.monitors.effort import effort_beyond_gravity_from_log

    plant, arm = make_planar_arm_plant("2dof")
    t = np.linspace(0, 2, 401)
    q = np.stack([0.3 * np.sin(t), 1.5 + 0.2 * np.cos(2 * t)], 1)
    tau = rng.uniform(-3, 3, (t.size, 2))
    f = np.array([np.sum((tau[k] - hand_gravity(q[k])) ** 2) for k in range(t.size)])
    oracle = float(np.sum(np.diff(t) * 0.5 * (f[1:] + f[:-1])))
    assert effort_beyond_gravity_from_log(plant, arm.joints, t, q, tau) == pytest.approx(oracle, rel=1e-12)
    with pytest.raises(ValueError, match="q_full, tau"):
        effort_beyond_gravity_from_log(plant, arm.joints, t, q[:-1], tau)


# ----------------------------------------------------------------------------- paper orderings
def _spec(row, jac, ctrl, e2, tau2):
    return SimpleNamespace(row=row, jacobian=jac, controller=ctrl, in_paper=True, paper_int_e2=e2, paper_int_tau2=tau2)


def _rec(row, seed, e2, tau2, status="ok"):
    return SimpleNamespace(row=row, seed=seed, int_e2=e2, int_tau2=tau2, status=status)


def test_paper_orderings_counts_seeds():
    from safl.analysis.studies.paper_orderings import paper_ordering_lines, paper_orderings

    rows = [
        _spec(1, "known", "afl", 0.087, 5758.0),
        _spec(2, "known", "nn", 0.33, 5811.0),
        _spec(3, "known", "afl-fixed", 0.58, 13990.0),
    ]
    recs = [
        _rec(1, 0, 1.0, 100.0),
        _rec(2, 0, 2.0, 100.5),
        _rec(3, 0, 3.0, 300.0),
        _rec(1, 1, 1.0, 100.0),
        _rec(2, 1, 0.5, 110.0),
        _rec(3, 1, 3.0, 300.0),
        _rec(1, 2, 1.0, 100.0),
        _rec(2, 2, 0.9, 100.0),
        _rec(3, 2, float("nan"), 300.0, status="diverged: x"),
    ]
    out = {(c["metric"], c["lower_row"], c["higher_row"]): c for c in paper_orderings(recs, rows)}
    c12 = out[("int_e2", 1, 2)]
    assert (c12["seeds_reproduced"], c12["seeds"], c12["reproduced"]) == (1, 3, "partly")
    c13 = out[("int_e2", 1, 3)]
    assert (c13["seeds_reproduced"], c13["seeds"], c13["reproduced"]) == (2, 2, "yes")
    t12 = out[("int_tau2", 1, 2)]  # 5758 vs 5811 is within 2 %: "comparable"
    assert t12["claim"] == "~" and (t12["seeds_reproduced"], t12["seeds"]) == (2, 3)
    lines = paper_ordering_lines(recs, rows)
    assert len(lines) == 6 and all(line.startswith("- known, ") for line in lines)
    # negative control: reversing the simulated AFL/NN values turns "partly" into the complement
    recs_rev = [
        _rec(r.row, r.seed, 1.0 / r.int_e2 if r.row in (1, 2) else r.int_e2, r.int_tau2, r.status) for r in recs
    ]
    c12r = {(c["metric"], c["lower_row"], c["higher_row"]): c for c in paper_orderings(recs_rev, rows)}
    assert c12r[("int_e2", 1, 2)]["seeds_reproduced"] == 2
    with pytest.raises(ValueError, match="no values"):
        paper_orderings(recs, rows, metrics=("int_effort_beyond_gravity",))


def test_a_strict_ordering_needs_a_difference_beyond_the_tolerance_and_the_seeds_spread():
    """A new user saw "reproduced: yes" beside a ratio of 1.003 (294.398 vs 293.589): a strict
    ordering now needs more than ORDER_RTOL (2 %), and over seeds a mean difference beyond the
    seeds' spread. Negative controls: a clear ordering is "yes"; the same seeds with a small
    spread are "yes" again."""
    from safl.analysis.studies.paper_orderings import ORDER_RTOL, paper_ordering_lines, paper_orderings

    rows = [_spec(1, "known", "afl", 0.087, 5758.0), _spec(3, "known", "afl-fixed", 0.58, 13990.0)]

    def verdict(pairs):
        recs = [r for s, (lo, hi) in enumerate(pairs) for r in (_rec(1, s, lo, 1.0), _rec(3, s, hi, 3.0))]
        return {c["metric"]: c for c in paper_orderings(recs, rows)}["int_e2"]

    assert ORDER_RTOL == 0.02
    assert verdict([(293.589, 294.398)])["reproduced"] == "no"  # 0.3 %: no ordering
    assert verdict([(200.0, 294.398)])["reproduced"] == "yes"  # negative control
    wide = verdict([(100.0, 103.0), (10.0, 300.0), (100.0, 103.0)])  # every seed > 2 %, mean diff < spread
    assert wide["reproduced"] == "partly" and wide["mean_difference"] < wide["seed_spread"]
    assert verdict([(100.0, 150.0), (101.0, 152.0), (99.0, 149.0)])["reproduced"] == "yes"
    recs = [_rec(1, 0, 293.589, 1.0), _rec(3, 0, 294.398, 3.0)]
    assert "< (by more than 2 %)" in paper_ordering_lines(recs, rows)[0]


# ----------------------------------------------------------------------------- scipy reference
def _reference_module():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import scipy_reference
    finally:
        sys.path.pop(0)
    return scipy_reference


SAFL_IMPORT = re.compile(r"^\s*(from\s+safl[\s.]|import\s+safl\b)", re.M)


def test_scipy_reference_does_not_import_safl():
    src = (ROOT / "benchmarks" / "scipy_reference.py").read_text()
    assert SAFL_IMPORT.search(src) is None
    assert SAFL_IMPORT.search("import numpy\nfrom safl.systems.control.fuzzy import membership\n")  # negative control
    code = (
        "import sys; sys.path.insert(0, %r); import scipy_reference; "
        "print(any(m == 'safl' or m.startswith('safl.') for m in sys.modules))" % str(ROOT / "benchmarks")
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_scipy_reference_dynamics_match_drake(rng):
    ref = _reference_module()
    plant, arm = make_planar_arm_plant("2dof")
    ctx = plant.CreateDefaultContext()
    for _ in range(20):
        q, v, tau = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-3, 3, 2), rng.uniform(-5, 5, 2)
        plant.SetPositions(ctx, q)
        plant.SetVelocities(ctx, v)
        np.testing.assert_allclose(
            ref.mass_matrix(q), plant.CalcMassMatrix(ctx), rtol=1e-9, atol=1e-12
        )  # URDF: 10 digits
        np.testing.assert_allclose(ref.coriolis(q, v), plant.CalcBiasTerm(ctx), rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(ref.gravity(q), -plant.CalcGravityGeneralizedForces(ctx), rtol=1e-12, atol=1e-12)
        # friction and the whole forward dynamics: Drake's qdd under tau
        plant.get_actuation_input_port().FixValue(ctx, tau)
        qdd = plant.EvalTimeDerivatives(ctx).CopyToVector()[2:]
        mine = np.linalg.solve(ref.mass_matrix(q), tau - ref.coriolis(q, v) - ref.gravity(q) - ref.FRICTION * v)
        np.testing.assert_allclose(mine, qdd, rtol=1e-8, atol=1e-8)
        wrong = np.linalg.solve(ref.mass_matrix(q), tau - ref.coriolis(q, v) + ref.gravity(q) - ref.FRICTION * v)
        assert not np.allclose(wrong, qdd, rtol=1e-3, atol=1e-6)  # negative control: Drake's gravity sign


def _random_loop_state(ref_mod, loop, rng, near_bounds: bool):
    y = loop.y0.copy()
    y[0:2] = [rng.uniform(-0.5, 0.5), rng.uniform(1.0, 2.2)]
    y[2:4] = rng.uniform(-1, 1, 2)
    th = y[4 : 4 + ref_mod.NTH]
    th[:] += rng.uniform(-0.5, 0.5, th.size)
    if near_bounds:  # inside the boundary layers and beyond the outer set
        nw, nb = ref_mod.NW, ref_mod.NB
        th[:6] = [98.0, -97.0, 101.0, -100.5, 96.0, -99.9]
        th[nw : nw + 3] = [9.8, -9.7, 10.2]
        th[nw + nb : nw + nb + 3] = [0.06, 0.04, 9.99]
    return y


def test_scipy_reference_law_matches_safl(rng):
    from pydrake.multibody.tree import JacobianWrtVariable as JW
    from safl.systems.control.compensators import SelfAdjustingFuzzy
    from safl.systems.tasks.trajectories import PaperTrajectory

    ref = _reference_module()
    sc = load_scenario("known-jacobian")
    loop = ref.ReferenceClosedLoop(sc.gains, seed=7)
    comp = SelfAdjustingFuzzy(sc.gains, 2, 2, backend="numpy")
    np.testing.assert_array_equal(loop.y0[4 : 4 + ref.NTH], comp.initial_state(np.random.default_rng(7)))
    plant, arm = make_planar_arm_plant("2dof")
    ctx = plant.CreateDefaultContext()
    traj = PaperTrajectory(sc.trajectory.x0)
    alpha, K_r = np.array(sc.gains.alpha), np.array(sc.gains.K_r)
    for k in range(12):
        y = _random_loop_state(ref, loop, rng, near_bounds=k % 2 == 1)
        t = float(rng.uniform(0, 60))
        q, v, th = y[0:2], y[2:4], y[4 : 4 + ref.NTH]
        plant.SetPositions(ctx, q)
        plant.SetVelocities(ctx, v)
        x = plant.CalcPointsPositions(ctx, arm.end_effector_frame, np.zeros(3), plant.world_frame())[[0, 2], 0]
        J = plant.CalcJacobianTranslationalVelocity(
            ctx, JW.kV, arm.end_effector_frame, np.zeros(3), plant.world_frame(), plant.world_frame()
        )[[0, 2]]
        x_d, xdot_d, xddot_d = traj.evaluate(t)
        e = x_d - x
        r = np.linalg.solve(J, xdot_d + alpha * e) - v
        u, th_dot = comp.evaluate_numpy(th, np.concatenate([x, J @ v, x_d, xdot_d, xddot_d]), r)
        tau = J.T @ e + K_r * r + u
        plant.get_actuation_input_port().FixValue(ctx, tau)
        qdd = plant.EvalTimeDerivatives(ctx).CopyToVector()[2:]
        dy = loop.rhs(t, y)
        np.testing.assert_allclose(dy[4 : 4 + ref.NTH], th_dot, rtol=1e-9, atol=1e-11)
        np.testing.assert_allclose(dy[2:4], qdd, rtol=1e-8, atol=1e-8)
        assert dy[-2] == pytest.approx(e @ e, rel=1e-10)
        assert dy[-1] == pytest.approx(tau @ tau, rel=1e-10)
        np.testing.assert_allclose(loop.rhs_batch(t, y[:, None])[:, 0], dy, rtol=1e-12, atol=1e-14)
    # negative control: another Gamma_p changes the p-rows of the law
    bad = ref.ReferenceClosedLoop(dc.replace(sc.gains, Gamma_p=0.7), seed=7)
    nw, nb = ref.NW, ref.NB
    assert not np.allclose(bad.rhs(t, y)[4 + nw : 4 + nw + nb], th_dot[nw : nw + nb], rtol=1e-6, atol=1e-9)


def test_scipy_reference_batch_equals_single(rng):
    ref = _reference_module()
    loop = ref.ReferenceClosedLoop(seed=3)
    Y = np.stack([_random_loop_state(ref, loop, rng, near_bounds=k % 2 == 0) for k in range(5)], axis=1)
    batch = loop.rhs(12.5, Y)
    for k in range(Y.shape[1]):
        np.testing.assert_allclose(batch[:, k], loop.rhs_single(12.5, Y[:, k]), rtol=1e-12, atol=1e-14)


def test_scipy_reference_rejects_a_network_it_does_not_implement():
    ref = _reference_module()
    g = load_scenario("known-jacobian").gains
    with pytest.raises(ValueError, match="rules_per_input"):
        ref.Gains.from_config(dc.replace(g, rules_per_input=[5, 5]))


def test_uncertain_metrics_json_carries_excitation_and_error(pe_run):
    m = compute_metrics(pe_run)
    for key in (
        "excitation_lambda_min",
        "excitation_eigs",
        "link_length_error_final",
        "predicted_convergence_exponent",
    ):
        assert key in m
    assert m["link_length_error_final"] == pytest.approx(link_length_error_final(pe_run), rel=1e-12)
    assert "link_length_error_final" not in compute_metrics(
        dc.replace(pe_run, scenario=load_scenario("known-jacobian"))
    )  # negative control: not for the known-Jacobian law
