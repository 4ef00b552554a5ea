"""Comparison controllers of Section VI (systems/control/baselines.py) and effort matching.

Oracles written here or in conftest: the brute-force fuzzy network (``fuzzy_oracle``), the
analytic planar-arm formulas (``planar_arm``: FK, eq. (49), M, C q_dot, G), the reference
trajectory (50) in closed form, and Drake's own forward dynamics. Every check has a
negative control that must fail.
"""

import copy
import dataclasses as dc
import types

import numpy as np
import pytest
from pydrake.systems.framework import LeafSystem
from safl.analysis.runs.simulation import simulate
from safl.analysis.studies.effort_matching import match_effort
from safl.models.assembly.closed_loop import build_closed_loop
from safl.models.robots.planar import (
    LINK_LENGTHS,
    LINK_MASSES,
    REFLECTED_INERTIA,
    VISCOUS_FRICTION,
    make_planar_arm_plant,
)
from safl.models.scenarios.io import load_scenario
from safl.systems.control.baselines import (
    GAMMA_NN,
    ComputedTorqueController,
    NeuralNetworkCompensator,
    fair_mf_parameters,
    paper_fixed_mf,
    reference_chi_ranges,
)
from safl.systems.control.compensators import SelfAdjustingFuzzy
from safl.systems.control.config import AflConfig
from safl.systems.control.factory import CONTROLLERS, ControllerOptions, make_task_space_controller
from safl.systems.control.fuzzy import FuzzyNetwork
from safl.systems.tasks.kinematics import EndEffectorKinematics
from safl.systems.tasks.trajectories import PaperTrajectory, make_trajectory

from safl.cli import main as cli_main

N, M = 2, 2
LENGTHS = LINK_LENGTHS[1:]  # driven links of the 2-DOF variant
MASSES = LINK_MASSES[1:]
FRICTION = np.array(VISCOUS_FRICTION[1:])
BASE = (LINK_LENGTHS[0], 0.0)
G0 = 9.81
COMPARISON = ("afl-fixed", "afl-fixed-fair", "nn", "computed-torque")


def random_chi(rng):
    """A chi near the paper's operating point: x, x_d ~ (0.6, 0.25) m, small rates."""
    x = np.array([0.6, 0.25]) + rng.uniform(-0.05, 0.05, 2)
    xd = x + rng.uniform(-0.01, 0.01, 2)
    return np.concatenate(
        [x, rng.uniform(-0.02, 0.02, 2), xd, rng.uniform(-0.02, 0.02, 2), rng.uniform(-0.002, 0.002, 2)]
    )


# ------------------------------------------------------------------ fixed-MF, paper setting
def test_paper_fixed_mf_update_law_matches_oracle(rng, fuzzy_oracle):
    cfg = AflConfig()
    comp = paper_fixed_mf(cfg, N, M)
    net = FuzzyNetwork(cfg.rules_per_input)
    assert comp.num_states == net.a * N  # only w_hat is state
    np.testing.assert_array_equal(comp.fixed_p, np.ones(net.b))
    np.testing.assert_array_equal(comp.fixed_delta, np.ones(net.b))
    chi = random_chi(rng)
    r = rng.uniform(-0.1, 0.1, N)
    w = rng.uniform(-1, 1, (net.a, N))  # inside the projection's inner set (|w| <= 95)
    u, w_dot = comp.evaluate(w.reshape(-1), chi, r)
    phi, _, _ = fuzzy_oracle.network(cfg.rules_per_input, np.ones(net.b), np.ones(net.b), chi)
    np.testing.assert_allclose(u, w.T @ phi, rtol=1e-12, atol=1e-14)
    oracle = cfg.Gamma_w * (np.outer(phi, r) - cfg.k_w * np.linalg.norm(r) * w)  # (16), p/Delta terms absent
    np.testing.assert_allclose(w_dot, oracle.reshape(-1), rtol=1e-12, atol=1e-15)
    # p_c = Delta_c = 1: every MF of an input is the same function, so the 9 rules of a
    # signal's grid share one value
    np.testing.assert_allclose(phi.reshape(5, 9), phi.reshape(5, 9)[:, :1] * np.ones((1, 9)), rtol=1e-14)
    # negative control: the self-adjusting law at the same p, Delta has the extra
    # -(dphi/dtheta) theta r^T term of (16)
    sa = SelfAdjustingFuzzy(cfg, N, M)
    theta = np.concatenate([w.reshape(-1), np.ones(net.b), np.ones(net.b)])
    _, sa_dot = sa.evaluate(theta, chi, r)
    assert not np.allclose(sa_dot[: net.a * N], oracle.reshape(-1), rtol=1e-6, atol=1e-9)


# ------------------------------------------------------------------ fixed-MF, fair setting
def test_reference_ranges_of_trajectory_50():
    ranges = reference_chi_ranges(PaperTrajectory((0.65, 0.25)))
    x = [[0.35, 0.65], [0.20, 0.30]]  # 0.65 + 0.15 (cos(0.1 t) - 1), 0.25 + 0.05 sin(0.2 t)
    v = [[-0.015, 0.015], [-0.01, 0.01]]  # (50)
    a = [[-0.0015, 0.0015], [-0.002, 0.002]]
    np.testing.assert_allclose(ranges, np.array([x, v, x, v, a]), rtol=0, atol=1e-12)
    # negative control: a horizon of half a period misses part of the x_1 range
    half = reference_chi_ranges(PaperTrajectory((0.65, 0.25)), horizon_s=5 * np.pi)
    assert not np.allclose(half, ranges, atol=1e-3)


def test_fair_mfs_are_uniform_partitions_of_unity(fuzzy_oracle):
    ranges = reference_chi_ranges(PaperTrajectory((0.65, 0.25)))
    p, d = fair_mf_parameters(ranges, [3, 3])
    centres, half = p / d, 1.0 / d
    for s in range(5):
        for i in range(2):
            idx = [fuzzy_oracle.param_index([3, 3], s, i, j) for j in range(3)]
            lo, hi = ranges[s, i]
            np.testing.assert_allclose(centres[idx], [lo, 0.5 * (lo + hi), hi], rtol=1e-12, atol=1e-15)
            np.testing.assert_allclose(half[idx], 0.5 * (hi - lo), rtol=1e-12)
            for x in np.linspace(lo, hi, 17):
                total = sum(fuzzy_oracle.mf(p[k] - d[k] * x) for k in idx)
                assert total == pytest.approx(1.0, abs=1e-12)
    # negative control: the paper's p = Delta = 1 is not a partition of unity
    x = 0.5
    assert abs(3 * fuzzy_oracle.mf(1.0 - x) - 1.0) > 0.1


def test_fair_fixed_mf_update_law_matches_oracle(rng, fuzzy_oracle):
    cfg = AflConfig()
    sc = load_scenario("known-jacobian")
    plant, arm = make_planar_arm_plant("2dof")
    kin = EndEffectorKinematics(plant, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes)
    comp = CONTROLLERS["afl-fixed-fair"](
        cfg, kin, ControllerOptions(reference_trajectory=make_trajectory(sc.trajectory))
    )
    p, d = fair_mf_parameters(reference_chi_ranges(PaperTrajectory(sc.trajectory.x0)), [3, 3])
    np.testing.assert_allclose(comp.fixed_p, p, rtol=1e-14)
    np.testing.assert_allclose(comp.fixed_delta, d, rtol=1e-14)
    chi = random_chi(rng)
    r = rng.uniform(-0.1, 0.1, N)
    w = rng.uniform(-1, 1, (45, N))
    u, w_dot = comp.evaluate(w.reshape(-1), chi, r)
    phi, _, _ = fuzzy_oracle.network([3, 3], p, d, chi)
    np.testing.assert_allclose(u, w.T @ phi, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(
        w_dot, (np.outer(phi, r) - cfg.k_w * np.linalg.norm(r) * w).reshape(-1), rtol=1e-12, atol=1e-15
    )
    # inside the reference ranges each signal's grid sums to one
    chi_in = np.array([0.5, 0.25, 0.0, 0.0, 0.5, 0.25, 0.0, 0.0, 0.0, 0.0])
    phi_in, _, _ = fuzzy_oracle.network([3, 3], p, d, chi_in)
    np.testing.assert_allclose(phi_in.reshape(5, 9).sum(axis=1), np.ones(5), rtol=1e-12)
    # negative control: without a reference trajectory the builder refuses
    with pytest.raises(ValueError, match="afl-fixed-fair"):
        CONTROLLERS["afl-fixed-fair"](cfg, kin, ControllerOptions())


# ------------------------------------------------------------------ neural network
def test_nn_update_law_matches_hand_computation(rng):
    cfg = AflConfig()
    nn = NeuralNetworkCompensator(cfg, N, M)
    assert GAMMA_NN == 20.0 and nn.num_features == 11 and nn.num_states == 22
    chi = random_chi(rng)
    r = rng.uniform(-0.1, 0.1, N)
    W = rng.uniform(-1, 1, (11, N))
    u, W_dot = nn.evaluate(W.reshape(-1), chi, r)
    psi = [np.tanh(c) for c in chi] + [1.0]  # elementwise tanh + bias entry
    for j in range(N):
        assert u[j] == pytest.approx(sum(W[k, j] * psi[k] for k in range(11)), rel=1e-13)
        for k in range(11):
            assert W_dot[k * N + j] == pytest.approx(20.0 * psi[k] * r[j], rel=1e-13, abs=1e-16)
    # initial weights follow the fuzzy w_hat(0) rule
    assert np.all(np.abs(nn.initial_state(np.random.default_rng(0))) <= 1.0)
    assert not np.any(NeuralNetworkCompensator(dc.replace(cfg, w0_zero=True), N, M).initial_state(rng))
    # negative control: without the bias entry the last weight row does not exist and u differs
    nb = NeuralNetworkCompensator(cfg, N, M, bias=False)
    u_nb, _ = nb.evaluate(W[:10].reshape(-1), chi, r)
    assert not np.allclose(u_nb, u, rtol=1e-6)
    with pytest.raises(ValueError, match="Gamma_nn"):
        NeuralNetworkCompensator(cfg, N, M, gamma_nn=-1.0)


def _context_at(loop, q, v, theta, t):
    ctx = loop.diagram.CreateDefaultContext()
    ctx.SetTime(t)
    pc = loop.plant.GetMyMutableContextFromRoot(ctx)
    for k, j in enumerate(loop.arm.joints):
        j.set_angle(pc, q[k])
        j.set_angular_rate(pc, v[k])
    if theta is not None:
        loop.controller.GetMyMutableContextFromRoot(ctx).SetContinuousState(theta)
    return ctx


def test_nn_in_diagram_torque_and_state_derivative(rng, planar_arm):
    """Full pipeline at a fixed state: kinematics, (9), (15) and the NN law, against the
    analytic arm formulas and the hand-written NN law."""
    sc = load_scenario("known-jacobian")
    sc.controller = "nn"
    sc.gains.K_r = [55.0, 22.0]
    loop = build_closed_loop(sc)
    q = np.array([0.2, 1.4]) + rng.uniform(-0.1, 0.1, 2)
    v = rng.uniform(-0.2, 0.2, 2)
    W = rng.uniform(-1, 1, (11, N))
    t = 3.7
    ctx = _context_at(loop, q, v, W.reshape(-1), t)
    cc = loop.controller.GetMyContextFromRoot(ctx)
    x_d, xd_d, xdd_d = PaperTrajectory(sc.trajectory.x0).evaluate(t)
    J = planar_arm.jacobian_eq49(q, LENGTHS)
    x = planar_arm.fk(q, LENGTHS, BASE)
    xdot = J @ v
    e = x_d - x
    r = np.linalg.solve(J, xd_d + np.array(sc.gains.alpha) * e) - v  # (9)
    psi = np.append(np.tanh(np.concatenate([x, xdot, x_d, xd_d, xdd_d])), 1.0)
    tau = J.T @ e + np.array([55.0, 22.0]) * r + W.T @ psi  # (15) with K_a
    np.testing.assert_allclose(loop.controller.get_output_port_actuation().Eval(cc), tau, rtol=1e-9, atol=1e-12)
    deriv = loop.controller.AllocateTimeDerivatives()
    loop.controller.CalcTimeDerivatives(cc, deriv)
    np.testing.assert_allclose(deriv.CopyToVector(), (GAMMA_NN * np.outer(psi, r)).reshape(-1), rtol=1e-9, atol=1e-13)
    # negative control: the law with the AFL's K_r instead of K_a
    tau_kr = J.T @ e + np.array([50.0, 20.0]) * r + W.T @ psi
    assert not np.allclose(loop.controller.get_output_port_actuation().Eval(cc), tau_kr, rtol=1e-6, atol=1e-9)


# ------------------------------------------------------------------ computed torque
def _numeric_jdot_qdot(planar_arm, q, v, h=1e-6):
    return (planar_arm.jacobian(q + h * v, LENGTHS) - planar_arm.jacobian(q - h * v, LENGTHS)) / (2 * h) @ v


def test_computed_torque_matches_analytic_model(rng, planar_arm):
    plant, arm = make_planar_arm_plant("2dof")
    kin = EndEffectorKinematics(plant, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes)
    alpha = np.array([8.0, 7.6])
    ct = ComputedTorqueController(kin, alpha)
    ctx = plant.CreateDefaultContext()
    for _ in range(5):
        q = np.array([0.1, 1.5]) + rng.uniform(-0.4, 0.4, 2)
        v = rng.uniform(-0.5, 0.5, 2)
        x_d = planar_arm.fk(q, LENGTHS, BASE) + rng.uniform(-0.01, 0.01, 2)
        xd_d, xdd_d = rng.uniform(-0.02, 0.02, 2), rng.uniform(-0.01, 0.01, 2)
        plant.SetPositions(ctx, q)
        plant.SetVelocities(ctx, v)
        sol = ct.torque(plant.GetPositionsAndVelocities(ctx), x_d, xd_d, xdd_d)
        J = planar_arm.jacobian_eq49(q, LENGTHS)
        e = x_d - planar_arm.fk(q, LENGTHS, BASE)
        edot = xd_d - J @ v
        xdd_ref = xdd_d + 2 * alpha * edot + alpha**2 * e
        qdd = np.linalg.solve(J, xdd_ref - _numeric_jdot_qdot(planar_arm, q, v))
        Mq = planar_arm.mass_matrix_2link(q, LENGTHS, MASSES, REFLECTED_INERTIA)
        Cv = planar_arm.coriolis_2link(q, v, LENGTHS, MASSES)
        G = planar_arm.gravity(q, LENGTHS, MASSES, G0)
        tau = Mq @ qdd + Cv + G + FRICTION * v
        np.testing.assert_allclose(sol.tau, tau, rtol=1e-7, atol=1e-8)
        # Drake's forward dynamics under this torque realises x_dd = x_dd_ref
        plant.get_actuation_input_port().FixValue(ctx, sol.tau)
        vdot = plant.EvalTimeDerivatives(ctx).get_vector().CopyToVector()[2:]
        np.testing.assert_allclose(J @ vdot + _numeric_jdot_qdot(planar_arm, q, v), xdd_ref, rtol=1e-6, atol=1e-8)
        # negative control: the same law without the friction term misses F qdot
        assert not np.allclose(sol.tau, tau - FRICTION * v, rtol=1e-6, atol=1e-6)
    with pytest.raises(ValueError, match="alpha"):
        ComputedTorqueController(kin, [8.0, -1.0])


def test_computed_torque_closed_loop_is_linear_error_dynamics():
    """e_dd + 2 alpha e_d + alpha^2 e = 0 from e(0) = 0, e_dot(0) = xdot_d(0) = (0, 0.01):
    e_2(t) = 0.01 t exp(-alpha_2 t) (the x_d transient is zero in coordinate 1)."""
    sc = load_scenario("known-jacobian")
    sc.controller = "computed-torque"
    sc.duration_s = 1.0
    sc.simulator.accuracy = 1e-7
    res = simulate(sc)
    alpha2 = sc.gains.alpha[1]
    e2 = 0.01 * res.t * np.exp(-alpha2 * res.t)
    np.testing.assert_allclose(res.e[:, 1], e2, rtol=0, atol=2e-6)
    assert np.max(np.abs(res.e[:, 1])) > 3e-4  # the transient is resolved (peak 0.01 / (e alpha_2))
    # negative control: the same response with poles at -2 alpha_2 is far off
    assert np.max(np.abs(res.e[:, 1] - 0.01 * res.t * np.exp(-2 * alpha2 * res.t))) > 1e-4


# ------------------------------------------------------------------ ports and names
def _port_signature(system):
    ins = [
        (system.get_input_port(i).get_name(), system.get_input_port(i).size()) for i in range(system.num_input_ports())
    ]
    outs = [
        (system.get_output_port(i).get_name(), system.get_output_port(i).size())
        for i in range(system.num_output_ports())
    ]
    return sorted(ins), sorted(o for o in outs if o[0] != "estimates"), {o[0] for o in outs}


@pytest.mark.parametrize("law", ["known", "uncertain"])
def test_every_controller_drops_into_the_same_diagram(law):
    sc = load_scenario("known-jacobian" if law == "known" else "uncertain-jacobian")
    sc.duration_s = 0.3
    ref = build_closed_loop(sc).controller
    ref_in, ref_out, ref_names = _port_signature(ref)
    accessors = ["get_input_port_estimated_state", "get_input_port_desired_trajectory"] + [
        f"get_output_port_{p}"
        for p in ("actuation", "task_error", "r", "task_position", "estimates", "squared_norms", "sigma_min")
    ]
    for name in COMPARISON + ("pd",):
        s = copy.deepcopy(sc)
        s.controller = name
        loop = build_closed_loop(s)
        c = loop.controller
        ins, outs, names = _port_signature(c)
        assert ins == ref_in and outs == ref_out and names == ref_names, name
        for a in accessors:
            getattr(c, a)()  # same accessors
        res = simulate(s)
        assert np.isfinite(res.int_e2) and res.int_tau2 > 0
        assert res.estimates.shape[1] == c.num_estimates
    # negative control: a system with only the actuation path (no task_error, squared_norms,
    # ... ports) cannot be dropped in
    with pytest.raises(AttributeError, match="get_output_port_squared_norms"):
        build_closed_loop(sc, controller_factory=lambda plant, arm, scn: _ActuationOnly(plant))


class _ActuationOnly(LeafSystem):
    def __init__(self, plant):
        LeafSystem.__init__(self)
        self._s = self.DeclareVectorInputPort("estimated_state", plant.num_multibody_states())
        self._d = self.DeclareVectorInputPort("desired_trajectory", 6)
        self._a = self.DeclareVectorOutputPort("actuation", 2, lambda c, o: o.SetFromVector(np.zeros(2)))

    def get_input_port_estimated_state(self):
        return self._s

    def get_input_port_desired_trajectory(self):
        return self._d

    def get_output_port_actuation(self):
        return self._a


def test_bad_controller_names_are_rejected_with_the_valid_list(capsys):
    plant, arm = make_planar_arm_plant("2dof")
    with pytest.raises(ValueError) as err:
        make_task_space_controller(plant, arm.joints, arm.end_effector_frame, controller="fuzzy-fixed")
    for name in CONTROLLERS:
        assert repr(name) in str(err.value) or name in str(err.value)
    sc = load_scenario("known-jacobian")
    sc.controller = "NN"
    with pytest.raises(ValueError, match="afl-fixed-fair"):
        build_closed_loop(sc)
    assert cli_main(["simulate", "--controller", "bogus", "--duration", "0.1"]) == 2
    msg = capsys.readouterr().err
    assert "invalid choice" in msg and all(name in msg for name in COMPARISON)
    # negative control: a valid name is accepted
    make_task_space_controller(plant, arm.joints, arm.end_effector_frame, controller="nn")


# ------------------------------------------------------------------ effort matching
def _fake_run(fn):
    def run(sc):
        return types.SimpleNamespace(int_tau2=fn(sc.gains.K_r[0] / 50.0), int_e2=1.0 / sc.gains.K_r[0])

    return run


def test_effort_search_logic_on_a_known_function():
    calls = []

    def f(s):
        calls.append(s)
        return 100.0 * s**2  # int_tau2 = 100 s^2: the match of 300 is s = sqrt(3)

    m = match_effort(load_scenario("known-jacobian"), 300.0, run=_fake_run(f))
    assert m.matched and abs(m.int_tau2 / 300.0 - 1) <= 0.02
    assert m.scale == pytest.approx(np.sqrt(3), rel=0.011)
    assert calls[:3] == [1.0, 0.25, 4.0] and len(calls) <= 12
    assert m.achieved_range == (pytest.approx(6.25), pytest.approx(1600.0))
    np.testing.assert_allclose(m.K_r, m.scale * np.array([50.0, 20.0]))
    # s = 1 already within 2 %: kept, no search
    m1 = match_effort(load_scenario("known-jacobian"), 101.0, run=_fake_run(lambda s: 100.0 * s**2))
    assert m1.matched and m1.scale == 1.0 and len(m1.evaluations) == 3
    # negative control: a flat function (effort independent of K) outside the tolerance
    m2 = match_effort(load_scenario("known-jacobian"), 150.0, run=_fake_run(lambda s: 100.0))
    assert not m2.matched
    assert m2.message.startswith("no match in [0.25, 4]") and "[100, 100]" in m2.message
    with pytest.raises(ValueError, match="bracket"):
        match_effort(load_scenario("known-jacobian"), 100.0, bracket=(2.0, 4.0), run=_fake_run(f))
    with pytest.raises(ValueError, match="target"):
        match_effort(load_scenario("known-jacobian"), -1.0, run=_fake_run(f))


def test_effort_matching_on_a_short_run():
    """NN against the AFL's int_tau2 over 1 s: it matches (measured: at K = 1 x K_base,
    +0.31 %, 3 evaluations), and the matched run is the one reported."""
    afl = load_scenario("known-jacobian")
    afl.duration_s = 1.0
    target = simulate(afl).int_tau2
    nn = copy.deepcopy(afl)
    nn.controller = "nn"
    m = match_effort(nn, target)
    lo, hi = m.achieved_range
    assert lo <= hi and len(m.evaluations) >= 3
    assert m.matched, m.message
    assert m.message.startswith("matched at K") and f"vs target {target:.6g}" in m.message
    assert abs(m.int_tau2 - target) <= 0.02 * target
    assert m.result is not None and m.result.int_tau2 == m.int_tau2
    # negative control: ten times the AFL's effort is out of reach -> no match, with the range
    far = match_effort(nn, 10.0 * target)
    assert not far.matched and f"{far.achieved_range[1]:.6g}" in far.message
    assert far.achieved_range[1] < 10.0 * target
