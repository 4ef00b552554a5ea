"""Scalar conversion of the controllers (float -> AutoDiffXd), linearization of the closed
loop, gains as numeric parameters and random initial estimates from a RandomGenerator.

Oracles: the float closed loop itself (central finite differences of its time
derivatives; the compiled float path against the numpy AutoDiffXd path at the same
context), and the formulas of (9), (15) for the parameter checks.
"""

import dataclasses as dc
import itertools

import numpy as np
import pytest
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.primitives import FirstOrderTaylorApproximation
from safl.models.assembly.closed_loop import build_closed_loop
from safl.models.scenarios.io import load_scenario
from safl.systems.control.factory import CONTROLLERS, LAWS
from safl.systems.control.names import PEER_CONTROLLER_NAMES
from safl.systems.control.ports import set_random_context

BASE = {"known": "known-jacobian", "redundant": "redundant", "uncertain": "uncertain-jacobian"}


def _loop(law, controller, **changes):
    sc = dc.replace(load_scenario(BASE[law]), controller=controller, **changes)
    return sc, build_closed_loop(sc)


def _set_q0(loop, sc, context):
    pc = loop.plant.GetMyMutableContextFromRoot(context)
    for k, j in enumerate(loop.arm.joints):
        j.set_angle(pc, sc.robot.q0[k])


COMBOS = [
    (law, c)
    for law, c in itertools.product(LAWS, CONTROLLERS)
    if not (law == "redundant" and c == "computed-torque") and c not in PEER_CONTROLLER_NAMES
]  # the peers are float-only (tests/test_peers.py)  # n != m: rejected at build


@pytest.mark.parametrize("law,controller", COMBOS)
def test_to_autodiff_for_every_cli_combination(law, controller):
    """``diagram.ToAutoDiffXd()`` works and its derivatives' values equal the float
    diagram's (the numpy path against the compiled one); the uncertain-Jacobian law,
    float-only, raises an error that names it and says why."""
    sc, loop = _loop(law, controller)
    ctx = loop.diagram.CreateDefaultContext()
    _set_q0(loop, sc, ctx)
    ctx.SetContinuousState(
        ctx.get_continuous_state_vector().CopyToVector() + 0.01 * np.sin(np.arange(ctx.num_continuous_states()))
    )  # off the default
    if law == "uncertain" and controller != "computed-torque":
        with pytest.raises(RuntimeError, match="UncertainJacobianLaw supports the scalar types.*not AutoDiffXd"):
            loop.diagram.ToAutoDiffXd()
        return
    d_ad = loop.diagram.ToAutoDiffXd()
    ctx_ad = d_ad.CreateDefaultContext()
    ctx_ad.SetTimeStateAndParametersFrom(ctx)
    der, der_ad = loop.diagram.AllocateTimeDerivatives(), d_ad.AllocateTimeDerivatives()
    loop.diagram.CalcTimeDerivatives(ctx, der)
    d_ad.CalcTimeDerivatives(ctx_ad, der_ad)
    f = der.CopyToVector()
    f_ad = np.array([v.value() for v in der_ad.CopyToVector()])
    np.testing.assert_allclose(f_ad, f, rtol=1e-9, atol=1e-9 * max(1.0, np.abs(f).max()))


def test_symbolic_conversion_raises_saying_why():
    _, loop = _loop("known", "afl")
    with pytest.raises(RuntimeError, match="piecewise"):
        loop.controller.ToSymbolic()


def test_linearization_matches_central_differences():
    """FirstOrderTaylorApproximation of the closed loop (AutoDiffXd) at t = 1 s of the
    paper run against central differences of the float closed loop's derivatives."""
    sc, loop = _loop("known", "afl")
    sim = Simulator(loop.diagram)
    ApplySimulatorConfig(sc.simulator, sim)
    ctx = sim.get_mutable_context()
    _set_q0(loop, sc, ctx)
    sim.AdvanceTo(1.0)
    lin = FirstOrderTaylorApproximation(loop.diagram, ctx)
    A = lin.A()
    x0 = ctx.get_continuous_state_vector().CopyToVector()
    work = ctx.Clone()
    der = loop.diagram.AllocateTimeDerivatives()

    def f(x):
        work.SetContinuousState(x)
        loop.diagram.CalcTimeDerivatives(work, der)
        return der.CopyToVector()

    A_fd = np.empty_like(A)
    for k in range(len(x0)):
        h = 1e-6 * max(1.0, abs(x0[k]))
        xp, xm = x0.copy(), x0.copy()
        xp[k] += h
        xm[k] -= h
        A_fd[:, k] = (f(xp) - f(xm)) / (2 * h)
    scale = np.abs(A).max()
    assert np.abs(A - A_fd).max() <= 1e-6 * scale
    # negative control: a flipped sign of one column is seen
    A_bad = A.copy()
    A_bad[:, 0] *= -1
    assert np.abs(A_bad - A_fd).max() > 1e-6 * scale


# ------------------------------------------------------------------ parameters
def test_gain_parameters_change_the_torque_as_the_formulas_say():
    """K_r (15) and alpha (9) from the context: tau(K_r') - tau(K_r) = (K_r' - K_r) r and
    r(alpha') - r(alpha) = J^{-1} (alpha' - alpha) e; Gamma_w scales w_hat_dot."""
    sc, loop = _loop("known", "afl")
    c = loop.controller
    assert c._plan is not None  # the gains reach the one-call float path
    ctx = c.CreateDefaultContext()
    rng = np.random.default_rng(5)
    c.get_input_port_estimated_state().FixValue(ctx, [0.1, 1.4, 0.2, -0.1])
    c.get_input_port_desired_trajectory().FixValue(ctx, [0.6, 0.3] + list(rng.normal(scale=0.01, size=4)))
    tau0 = c.get_output_port_actuation().Eval(ctx).copy()
    r0 = c.get_output_port_r().Eval(ctx).copy()
    e0 = c.get_output_port_task_error().Eval(ctx).copy()
    dot0 = c.EvalTimeDerivatives(ctx).CopyToVector()
    c.set_gain(ctx, "K_r[1]", 35.0)
    tau1 = c.get_output_port_actuation().Eval(ctx)
    np.testing.assert_allclose(tau1 - tau0, [0.0, (35.0 - sc.gains.K_r[1]) * r0[1]], rtol=1e-12, atol=1e-12)
    c.set_gain(ctx, "alpha[0]", 3.0)
    r2 = c.get_output_port_r().Eval(ctx)
    J = c.kinematics.measure(np.array([0.1, 1.4, 0.2, -0.1])).J
    np.testing.assert_allclose(
        r2 - r0, np.linalg.solve(J, [(3.0 - sc.gains.alpha[0]) * e0[0], 0.0]), rtol=1e-10, atol=1e-13
    )
    c.set_gain(ctx, "alpha[0]", sc.gains.alpha[0])
    c.set_gain(ctx, "K_r[1]", sc.gains.K_r[1])
    c.set_gain(ctx, "Gamma_w", 2.0 * sc.gains.Gamma_w)
    dot3 = c.EvalTimeDerivatives(ctx).CopyToVector()
    nw = c.compensator.num_w
    w = ctx.get_continuous_state_vector().CopyToVector()[:nw]
    inner = c.compensator.w_bounds.in_inner_set(w)  # the projection is the identity there
    np.testing.assert_allclose(dot3[:nw][inner], 2.0 * dot0[:nw][inner], rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(dot3[nw:], dot0[nw:])  # (17), (18) do not see Gamma_w
    with pytest.raises(ValueError, match="name: expected one of"):
        c.set_gain(ctx, "K_x", 1.0)


@pytest.mark.parametrize("law", ["redundant", "uncertain"])
def test_law_parameters_reach_the_float_controller(law):
    """alpha from the context changes r for the laws without a compiled path too: the
    redundant law's r (56) by J^+ (alpha' - alpha) e, the uncertain law's (37) by
    J_hat^{-1} (alpha' - alpha) e (a float controller that ignored its parameters would
    leave r unchanged)."""
    sc, loop = _loop(law, "afl")
    c = loop.controller
    names = [nm for group in c.get_parameter_names().values() for nm in group]
    assert "alpha[0]" in names
    ctx = c.CreateDefaultContext()
    n = c.num_joints
    q0 = np.asarray(sc.robot.q0, float) + 0.1
    state = np.concatenate([q0, np.full(n, 0.05)])
    c.get_input_port_estimated_state().FixValue(ctx, state)
    c.get_input_port_desired_trajectory().FixValue(ctx, [0.6, 0.3, 0.01, 0.0, 0.0, 0.0])
    r0 = c.get_output_port_r().Eval(ctx).copy()
    e0 = c.get_output_port_task_error().Eval(ctx).copy()
    c.set_gain(ctx, "alpha[0]", sc.gains.alpha[0] + 5.0)
    dr = c.get_output_port_r().Eval(ctx) - r0
    assert np.linalg.norm(dr) > 1e-6
    if law == "redundant":
        J = c.kinematics.measure(state).J
        expected = J.T @ np.linalg.solve(J @ J.T, [5.0 * e0[0], 0.0])  # J^+ (alpha' - alpha) e
    else:
        phi_hat = ctx.get_continuous_state_vector().CopyToVector()[-c.law.num_states :]
        J_hat = c.law.estimated_jacobian(c.kinematics.measure(state).q, phi_hat)
        expected = np.linalg.solve(J_hat, [5.0 * e0[0], 0.0])  # J_hat^{-1} (alpha' - alpha) e
        # Gamma_J from the context scales (43) in the projection's inner set
        d0 = c.EvalTimeDerivatives(ctx).CopyToVector()[-c.law.num_states :]
        c.set_gain(ctx, "Gamma_J[0]", 3.0 * sc.law.kinematic_adaptation.Gamma_J[0])
        d1 = c.EvalTimeDerivatives(ctx).CopyToVector()[-c.law.num_states :]
        assert c.law.bounds().in_inner_set(phi_hat).all()
        np.testing.assert_allclose(d1, [3.0 * d0[0], d0[1]], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(dr, expected, rtol=1e-9, atol=1e-12)


def test_random_context_reproduces_estimates_for_a_seed():
    sc, loop = _loop("known", "afl")
    d = loop.diagram
    contexts = [d.CreateDefaultContext() for _ in range(3)]
    for ctx, seed in zip(contexts, (7, 7, 8)):
        set_random_context(d, ctx, RandomGenerator(seed))
    est = [loop.controller.GetMyContextFromRoot(c).get_continuous_state_vector().CopyToVector() for c in contexts]
    np.testing.assert_array_equal(est[0], est[1])
    assert not np.allclose(est[0], est[2])
    default = loop.controller.initial_estimates()
    assert not np.allclose(est[0], default)
    b = loop.controller.estimate_bounds()
    assert b.contains(est[0]) and b.contains(est[2])
    # the default context keeps today's default (drawn from the scenario seed)
    np.testing.assert_array_equal(
        loop.controller.GetMyContextFromRoot(d.CreateDefaultContext()).get_continuous_state_vector().CopyToVector(),
        default,
    )


@pytest.mark.parametrize("name", ["known-jacobian-sim-to-real", "known-jacobian-discrete"])
def test_sampled_controller_refuses_autodiff_naming_the_system(name):
    """The sampled controller (sim-to-real and discrete-plant scenarios) is float-only: its
    periodic update is one compiled call. Converting its closed loop fails with Drake's
    message naming the system that cannot convert, not with a crash or a wrong result."""
    sc = load_scenario(name)
    loop = build_closed_loop(sc)
    with pytest.raises(RuntimeError, match="SampledTaskSpaceController does not support scalar conversion"):
        loop.diagram.ToAutoDiffXd()
    # negative control: the same scenario with the continuous controller converts
    sc.sim_to_real = type(sc.sim_to_real)()
    sc.robot.time_step = 0.0
    sc.simulator = load_scenario("known-jacobian").simulator
    build_closed_loop(sc).diagram.ToAutoDiffXd()
