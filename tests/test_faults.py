"""Plant-only faults: each one's effect on M, G, the applied forces, against oracles."""

import numpy as np
import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder
from safl.analysis.runs.simulation import simulate
from safl.models.assembly.closed_loop import build_closed_loop
from safl.models.robots.planar import REFLECTED_INERTIA
from safl.models.scenarios.io import load_scenario
from safl.systems.sim_to_real.config import FaultConfig, validate_faults
from safl.systems.sim_to_real.faults import PAYLOAD_RADIUS_M, JointFriction

Q = np.array([0.3, 1.1])
L = (0.30, 0.25)
G = 9.81


def _loop(**faults):
    s = load_scenario("known-jacobian")
    for k, v in faults.items():
        setattr(s.faults, k, v)
    loop = build_closed_loop(s)
    ctx = loop.diagram.CreateDefaultContext()
    pc = loop.plant.GetMyMutableContextFromRoot(ctx)
    loop.plant.SetPositions(pc, Q)
    return loop, ctx, pc


def _M_G(loop, pc):
    return loop.plant.CalcMassMatrix(pc), loop.plant.CalcGravityGeneralizedForces(pc)


def _tip_jacobian(q):
    a, b = q[0], q[0] + q[1]
    return np.array(
        [
            [-L[0] * np.sin(a) - L[1] * np.sin(b), -L[1] * np.sin(b)],
            [L[0] * np.cos(a) + L[1] * np.cos(b), L[1] * np.cos(b)],
        ]
    )


def _payload_oracle(m):
    """Point mass at the tip plus a sphere turning with link 3 (absolute angle q1 + q2)."""
    J = _tip_jacobian(Q)
    I_s = 0.4 * m * PAYLOAD_RADIUS_M**2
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


def _plant_vdot(loop, ctx, x):
    """The plant's acceleration in the closed loop's context at plant state ``x`` (all its
    inputs, the controller torque and the fault forces, as wired in the diagram)."""
    pc = loop.plant.GetMyMutableContextFromRoot(ctx)
    loop.plant.SetPositionsAndVelocities(pc, x)
    return loop.plant.EvalTimeDerivatives(pc).CopyToVector()[2:]


def _set_switch(loop, ctx, name, value):
    system = loop.diagram.GetSubsystemByName(name)
    system.GetMyMutableContextFromRoot(ctx).get_mutable_discrete_state(0).SetAtIndex(0, value)


X = np.concatenate([Q, [0.2, -0.4]])


@pytest.mark.parametrize("friction", [0.0, 0.5])
def test_payload_pickup_cancels_exactly(friction):
    """Before t0 the plant moves as the arm without payload, from t0 on as the arm with it
    (oracles: the plant's own dynamics in the nominal and payload-from-start loops)."""
    nominal, ctx0, _ = _loop(coulomb_Nm=friction)
    held, ctx1, _ = _loop(payload_kg=0.5, coulomb_Nm=friction)
    loop, ctx, _ = _loop(payload_kg=0.5, payload_time_s=1.0, coulomb_Nm=friction)
    a_nominal, a_held = _plant_vdot(nominal, ctx0, X), _plant_vdot(held, ctx1, X)
    np.testing.assert_allclose(_plant_vdot(loop, ctx, X), a_nominal, rtol=1e-10, atol=1e-10)
    _set_switch(loop, ctx, "payload_pickup", 1.0)
    np.testing.assert_allclose(_plant_vdot(loop, ctx, X), a_held, rtol=1e-10, atol=1e-10)
    assert not np.allclose(a_held, a_nominal, rtol=1e-3)  # negative control: the payload matters


def test_payload_pickup_needs_continuous_plant():
    s = load_scenario("known-jacobian")
    s.robot.time_step = 1e-3
    s.faults.payload_kg, s.faults.payload_time_s = 0.5, 1.0
    with pytest.raises(ValueError, match="payload_time_s"):
        build_closed_loop(s)


def test_switch_flips_at_its_time():
    """The one-shot event flips the switch at t0 (Drake applies an update due at t0 when the
    run continues from t0, so the step that starts at t0 sees it); a run started after t0
    starts switched."""
    fr = JointFriction(2, 2, [0, 1], FaultConfig(friction_step_time_s=2.0, friction_step_viscous=0.5))
    sim = Simulator(fr)
    ctx = sim.get_mutable_context()
    fr.get_input_port_state().FixValue(ctx, X)
    sim.AdvanceTo(1.999)
    assert not fr.is_stepped(ctx)
    sim.AdvanceTo(2.0)
    assert not fr.is_stepped(ctx) and ctx.get_time() == 2.0
    sim.AdvanceTo(2.0 + 1e-9)
    assert fr.is_stepped(ctx)
    late = Simulator(fr)
    late.get_mutable_context().SetTime(3.0)
    fr.get_input_port_state().FixValue(late.get_mutable_context(), X)
    late.Initialize()
    assert fr.is_stepped(late.get_context())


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
    np.testing.assert_array_equal(fr.friction(v, False), 0.0)
    np.testing.assert_allclose(fr.friction(v, True), -0.3 * np.tanh(v / 0.01) - 0.5 * v, rtol=1e-12)
    assert c.has_friction() and not FaultConfig(friction_step_viscous=0.5).has_friction()  # no time -> off


def test_faults_do_not_touch_controller():
    nominal, _, _ = _loop()
    loop, _, _ = _loop(payload_kg=0.5, link_mass_scale=1.3, coulomb_Nm=0.5)
    np.testing.assert_array_equal(loop.controller.K_r, nominal.controller.K_r)
    np.testing.assert_array_equal(loop.controller.initial_estimates(), nominal.controller.initial_estimates())


@pytest.mark.parametrize(
    "field, value",
    [("payload_kg", -1.0), ("link_mass_scale", 0.0), ("coulomb_smoothing_rad_s", 0.0), ("coulomb_Nm", np.nan)],
)
def test_validation(field, value):
    c = FaultConfig()
    setattr(c, field, value)
    with pytest.raises(ValueError, match=field):
        validate_faults(c)


EMBED_FAULTS = {
    "payload_from_start": {"payload_kg": 0.5},
    "payload_pickup": {"payload_kg": 0.5, "payload_time_s": 1.0},
    "link_mass_scale": {"link_mass_scale": 1.3},
    "coulomb": {"coulomb_Nm": 0.5},
    "friction_step": {"friction_step_time_s": 1.0, "friction_step_coulomb_Nm": 0.3, "friction_step_viscous": 0.2},
}


def _fault_scenario(**faults):
    s = load_scenario("known-jacobian")
    s.duration_s = 2.0
    for k, v in faults.items():
        setattr(s.faults, k, v)
    return s


def _embedded_int_e2(s) -> float:
    """The closed loop as one block of a larger diagram, run by a plain Simulator (no
    runner code: only the initial joint state is set, as a user would)."""
    loop = build_closed_loop(s)
    outer = DiagramBuilder()
    outer.AddNamedSystem("closed_loop", loop.diagram)
    diagram = outer.Build()
    sim = Simulator(diagram)
    ApplySimulatorConfig(s.simulator, sim)
    pc = loop.plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    for k, j in enumerate(loop.arm.joints):
        j.set_angle(pc, s.robot.q0[k])
        j.set_angular_rate(pc, s.robot.v0[k])
    sim.AdvanceTo(s.duration_s)
    return loop.quadrature_values(sim.get_context())[0]


@pytest.fixture(scope="module")
def nominal_int_e2():
    return simulate(_fault_scenario()).int_e2


@pytest.mark.parametrize("name", list(EMBED_FAULTS))
def test_fault_survives_embedding(name, nominal_int_e2):
    """Embedded in a larger diagram, the closed loop keeps every fault: the same int_e2 as
    the runner with the same faults, and (negative control) not the nominal int_e2."""
    s = _fault_scenario(**EMBED_FAULTS[name])
    runner = simulate(s).int_e2
    embedded = _embedded_int_e2(s)
    np.testing.assert_allclose(embedded, runner, rtol=1e-9)
    assert abs(runner - nominal_int_e2) > 1e-3 * nominal_int_e2, (name, runner, nominal_int_e2)


#: each context-valued fault: (the value the loop is built with, the value written per run)
REUSE_FAULTS = {
    "payload_from_start": ({"payload_kg": 0.5}, {"payload_kg": 0.9}),
    "payload_pickup": ({"payload_kg": 0.5, "payload_time_s": 1.0}, {"payload_kg": 0.2, "payload_time_s": 1.0}),
    "link_mass_scale": ({"link_mass_scale": 1.3}, {"link_mass_scale": 0.8}),
    "coulomb": ({"coulomb_Nm": 0.5}, {"coulomb_Nm": 0.15, "coulomb_smoothing_rad_s": 0.05}),
    "friction_step": (
        {"friction_step_time_s": 1.0, "friction_step_coulomb_Nm": 0.3, "friction_step_viscous": 0.2},
        {"friction_step_time_s": 1.0, "friction_step_coulomb_Nm": 0.1, "friction_step_viscous": 0.6},
    ),
}


@pytest.mark.parametrize("name", list(REUSE_FAULTS))
def test_fault_values_are_context_values(name):
    """A closed loop built with one fault value and run with another (written into the
    context by PlantFaults.write, as a Monte Carlo worker does) gives the run of a loop
    built with the other value; negative control: the built value's own run differs."""
    built, wanted = REUSE_FAULTS[name]
    s_built, s_wanted = _fault_scenario(**built), _fault_scenario(**wanted)
    loop = build_closed_loop(s_built)
    fresh = simulate(s_wanted)
    reused = simulate(s_wanted, loop=loop)
    np.testing.assert_allclose([reused.int_e2, reused.int_tau2], [fresh.int_e2, fresh.int_tau2], rtol=1e-9)
    own = simulate(s_built)
    assert abs(own.int_e2 / fresh.int_e2 - 1) > 1e-4 or abs(own.int_tau2 / fresh.int_tau2 - 1) > 1e-4
    # and back: the loop is not left with the last values
    np.testing.assert_allclose(simulate(s_built, loop=loop).int_e2, own.int_e2, rtol=1e-9)


def test_fault_structure_needs_a_new_loop():
    """A switch time, or a fault switched on or off, is the loop's structure: running it
    with another one is an error naming the field."""
    loop = build_closed_loop(_fault_scenario(friction_step_time_s=1.0, friction_step_coulomb_Nm=0.3))
    with pytest.raises(ValueError, match="faults.friction_step_time_s"):
        simulate(_fault_scenario(friction_step_time_s=1.5, friction_step_coulomb_Nm=0.3), loop=loop)
    with pytest.raises(ValueError, match="faults.payload_kg"):
        simulate(_fault_scenario(friction_step_time_s=1.0, friction_step_coulomb_Nm=0.3, payload_kg=0.5), loop=loop)
    with pytest.raises(ValueError, match="built without faults"):
        simulate(_fault_scenario(coulomb_Nm=0.2), loop=build_closed_loop(_fault_scenario()))
