"""Plant-only faults: each one's effect on M, G, the applied forces, against oracles."""

import numpy as np
import pytest

from safl.models.robot import REFLECTED_INERTIA
from safl.models.scenario import load_scenario
from safl.analysis.simulation import build_closed_loop, simulate
from safl.systems.faults import PAYLOAD_RADIUS_M, JointFriction
from safl.systems.config import FaultConfig, validate_faults

Q = np.array([0.3, 1.1])
L = (0.30, 0.25)
G = 9.81


def _loop(**faults):
    s = load_scenario("known-jacobian")
    for k, v in faults.items():
        setattr(s.faults, k, v)
    loop = build_closed_loop(s)
    ctx = loop.diagram.CreateDefaultContext()
    for action in loop.initial_actions:
        action(ctx)
    pc = loop.plant.GetMyMutableContextFromRoot(ctx)
    loop.plant.SetPositions(pc, Q)
    return loop, ctx, pc


def _M_G(loop, pc):
    return loop.plant.CalcMassMatrix(pc), loop.plant.CalcGravityGeneralizedForces(pc)


def _tip_jacobian(q):
    a, b = q[0], q[0] + q[1]
    return np.array([[-L[0] * np.sin(a) - L[1] * np.sin(b), -L[1] * np.sin(b)],
                     [L[0] * np.cos(a) + L[1] * np.cos(b), L[1] * np.cos(b)]])


def _payload_oracle(m):
    """Point mass at the tip plus a sphere turning with link 3 (absolute angle q1 + q2)."""
    J = _tip_jacobian(Q)
    I_s = 0.4 * m * PAYLOAD_RADIUS_M ** 2
    dM = m * J.T @ J + I_s * np.ones((2, 2))
    dG = -m * G * J[1]  # force on the system from gravity along -z (Drake's sign)
    return dM, dG


def test_payload_from_start():
    nominal, _, pc0 = _loop()
    M0, G0 = _M_G(nominal, pc0)
    loop, _, pc = _loop(payload_kg=0.5)
    M, Gf = _M_G(loop, pc)
    dM, dG = _payload_oracle(0.5)
    np.testing.assert_allclose(M - M0, dM, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(Gf - G0, dG, rtol=1e-10, atol=1e-12)
    assert not np.allclose(M - M0, _payload_oracle(0.4)[0], rtol=1e-3)  # negative control


def test_payload_picked_up_at_t0():
    nominal, _, pc0 = _loop()
    M0, G0 = _M_G(nominal, pc0)
    loop, ctx, pc = _loop(payload_kg=0.5, payload_time_s=1.0)
    M, Gf = _M_G(loop, pc)
    np.testing.assert_allclose(M, M0, rtol=1e-12, atol=1e-14)  # absent before t0
    np.testing.assert_allclose(Gf, G0, rtol=1e-12, atol=1e-14)
    (t0, pick_up), = loop.timed_actions
    assert t0 == 1.0
    pick_up(ctx)
    M1, G1 = _M_G(loop, pc)
    dM, dG = _payload_oracle(0.5)
    np.testing.assert_allclose(M1 - M0, dM, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(G1 - G0, dG, rtol=1e-10, atol=1e-12)


def test_payload_pickup_in_simulation():
    """Identical to the nominal run until t0, different after it."""
    def run(**faults):
        s = load_scenario("known-jacobian")
        s.duration_s = 1.0
        for k, v in faults.items():
            setattr(s.faults, k, v)
        return simulate(s)

    nom = run()
    late = run(payload_kg=0.5, payload_time_s=0.5)
    before_n, before_l = nom.t <= 0.5, late.t <= 0.5
    # before t0 the runs differ only by the integrator's step sequence (accuracy 1e-3)
    def diff(mask):
        return max(np.max(np.abs(np.interp(nom.t[mask], late.t, late.q[:, j]) - nom.q[mask, j])) for j in (0, 1))

    diff_before, diff_after = diff(before_n), diff(~before_n)
    assert diff_before < 2e-5
    assert diff_after > 5 * 2e-5, (diff_before, diff_after)
    assert np.sum(before_l) > 0


@pytest.mark.parametrize("scale", [0.7, 1.3])
def test_scaled_link_masses(scale):
    nominal, _, pc0 = _loop()
    M0, G0 = _M_G(nominal, pc0)
    loop, _, pc = _loop(link_mass_scale=scale)
    M, Gs = _M_G(loop, pc)
    R = REFLECTED_INERTIA * np.eye(2)  # the rotors' reflected inertia is not scaled
    np.testing.assert_allclose(M - R, scale * (M0 - R), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(Gs, scale * G0, rtol=1e-10, atol=1e-12)
    assert not np.allclose(M, scale * M0, rtol=1e-6)  # negative control: scaling R too is wrong


def test_coulomb_friction_oracle():
    c = FaultConfig(coulomb_Nm=0.5, coulomb_smoothing_rad_s=0.02)
    fr = JointFriction(2, 2, [0, 1], c)
    ctx = fr.CreateDefaultContext()
    v = np.array([0.01, -0.3])
    fr.get_input_port_state().FixValue(ctx, np.concatenate([Q, v]))
    out = fr.get_output_port_generalized_force().Eval(ctx)
    np.testing.assert_allclose(out, -0.5 * np.tanh(v / 0.02), rtol=1e-12)
    assert not np.allclose(out, -0.5 * np.sign(v), rtol=1e-3)  # smoothed, not the discontinuous sign


def test_coulomb_friction_reaches_plant_dynamics():
    """The plant's acceleration changes by M^-1 tau_f."""
    v = np.array([0.2, -0.4])

    def vdot(**faults):
        loop, ctx, pc = _loop(**faults)
        loop.plant.SetVelocities(pc, v)
        return loop.plant.EvalTimeDerivatives(pc).CopyToVector()[2:], loop.plant.CalcMassMatrix(pc)

    a0, M = vdot()
    a1, _ = vdot(coulomb_Nm=0.5)
    tau_f = -0.5 * np.tanh(v / 0.01)
    np.testing.assert_allclose(a1 - a0, np.linalg.solve(M, tau_f), rtol=1e-8, atol=1e-10)


def test_friction_step():
    c = FaultConfig(friction_step_time_s=2.0, friction_step_coulomb_Nm=0.3, friction_step_viscous=0.5)
    fr = JointFriction(2, 2, [0, 1], c)
    v = np.array([0.4, -0.2])
    np.testing.assert_array_equal(fr.friction(v, 1.999), 0.0)
    np.testing.assert_allclose(fr.friction(v, 2.0), -0.3 * np.tanh(v / 0.01) - 0.5 * v, rtol=1e-12)
    assert c.has_friction() and not FaultConfig(friction_step_viscous=0.5).has_friction()  # no time -> off


def test_faults_do_not_touch_controller():
    nominal, _, _ = _loop()
    loop, _, _ = _loop(payload_kg=0.5, link_mass_scale=1.3, coulomb_Nm=0.5)
    np.testing.assert_array_equal(loop.controller.K_r, nominal.controller.K_r)
    np.testing.assert_array_equal(loop.controller.initial_estimates(), nominal.controller.initial_estimates())


@pytest.mark.parametrize("field, value", [("payload_kg", -1.0), ("link_mass_scale", 0.0),
                                          ("coulomb_smoothing_rad_s", 0.0), ("coulomb_Nm", np.nan)])
def test_validation(field, value):
    c = FaultConfig()
    setattr(c, field, value)
    with pytest.raises(ValueError, match=field):
        validate_faults(c)
