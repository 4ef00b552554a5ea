"""The paper's arm (Fig. 1) as Drake plants, against analytic planar-arm formulas.

Convention (paper): M(q) qdd + C(q, qd) qd + G(q) + F qd = tau. Drake's
``CalcGravityGeneralizedForces`` returns -G; ``CalcBiasTerm`` is C qd; the viscous
friction F qd is measured from the forward dynamics with zero actuation.
"""

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from safl.models.robots.planar import (
    GRAVITY,
    LINK_LENGTHS,
    LINK_MASSES,
    REFLECTED_INERTIA,
    ROTOR_INERTIA,
    VISCOUS_FRICTION,
    add_planar_arm,
    make_planar_arm_plant,
    model_path,
)
from safl.systems.sim_to_real.config import GEAR_RATIO
from safl.systems.tasks.kinematics import EndEffectorKinematics

# reference parameters written out here (not imported) so a change in the model is caught
L3 = (0.35, 0.30, 0.25)
M3 = (1.0, 0.8, 0.5)
F3 = (0.2, 0.2, 0.1)
RHO = 1e-6 * 100.0**2  # reflected rotor inertia 0.01 kg m^2
G0 = 9.81

VARIANTS = {
    # variant: (lengths, masses, friction, base of first driven joint, driven joint names)
    "2dof": (L3[1:], M3[1:], F3[1:], (0.35, 0.0), ["joint2", "joint3"]),
    "3dof": (L3, M3, F3, (0.0, 0.0), ["joint1", "joint2", "joint3"]),
}


def random_q(rng, n, size):
    return rng.uniform(-np.pi, np.pi, (size, n))


@pytest.fixture(params=["2dof", "3dof"])
def arm(request):
    plant, model = make_planar_arm_plant(request.param)
    ctx = plant.CreateDefaultContext()
    return request.param, plant, model, ctx


def set_state(plant, model, ctx, q, v=None):
    for k, j in enumerate(model.joints):
        j.set_angle(ctx, q[k])
        j.set_angular_rate(ctx, 0.0 if v is None else v[k])


def test_reference_parameters_and_loader(arm):
    variant, plant, model, ctx = arm
    lengths, masses, friction, base, names = VARIANTS[variant]
    assert (LINK_LENGTHS, LINK_MASSES, VISCOUS_FRICTION) == (L3, M3, F3)
    assert ROTOR_INERTIA * GEAR_RATIO**2 == pytest.approx(RHO, rel=1e-15) == REFLECTED_INERTIA
    assert GRAVITY == G0
    assert [j.name() for j in model.joints] == names
    assert plant.num_positions() == len(names) == plant.num_velocities() == plant.num_actuated_dofs()
    assert model.end_effector_frame.name() == "end_effector"
    assert tuple(model.task_axes) == (0, 2)
    np.testing.assert_allclose(model.link_lengths, lengths, rtol=0, atol=0)
    np.testing.assert_allclose(model.base_position, base, rtol=0, atol=0)
    np.testing.assert_allclose(plant.gravity_field().gravity_vector(), [0, 0, -G0], rtol=0, atol=0)
    for j in model.joints:
        lo, hi = j.position_lower_limits()[0], j.position_upper_limits()[0]
        assert -np.pi < lo < 0 < hi < np.pi  # nominal limits are in the model file


def test_end_effector_at_paper_initial_configuration():
    plant, model = make_planar_arm_plant("2dof")
    ctx = plant.CreateDefaultContext()
    set_state(plant, model, ctx, [0.0, np.pi / 2])
    p = model.end_effector_frame.CalcPoseInWorld(ctx).translation()
    np.testing.assert_allclose(p[[0, 2]], [0.65, 0.25], rtol=0, atol=1e-12)
    assert abs(p[1]) < 1e-15


def test_forward_kinematics_and_translational_jacobian(arm, rng, planar_arm):
    variant, plant, model, ctx = arm
    lengths, _, _, base, _ = VARIANTS[variant]
    n = len(lengths)
    kin = EndEffectorKinematics(plant, model.joints, model.end_effector_frame, model.p_EP, model.task_axes)
    for q in random_q(rng, n, 20):
        v = rng.normal(size=n)
        set_state(plant, model, ctx, q, v)
        p = plant.CalcPointsPositions(ctx, model.end_effector_frame, np.zeros(3), plant.world_frame())[:, 0]
        np.testing.assert_allclose(p[[0, 2]], planar_arm.fk(q, lengths, base), rtol=0, atol=1e-12)
        Jv = plant.CalcJacobianTranslationalVelocity(
            ctx, JacobianWrtVariable.kV, model.end_effector_frame, np.zeros(3), plant.world_frame(), plant.world_frame()
        )
        assert Jv.shape == (3, n)
        J = planar_arm.jacobian(q, lengths)
        np.testing.assert_allclose(Jv[[0, 2]], J, rtol=0, atol=1e-12)
        np.testing.assert_allclose(Jv[1], 0.0, rtol=0, atol=1e-15)  # planar: no motion along y
        if n == 2:
            np.testing.assert_allclose(Jv[[0, 2]], planar_arm.jacobian_eq49(q, lengths), rtol=0, atol=1e-12)
        # the controller's measurement layer agrees
        meas = kin.measure(plant.GetPositionsAndVelocities(ctx))
        np.testing.assert_allclose(meas.x, planar_arm.fk(q, lengths, base), rtol=0, atol=1e-12)
        np.testing.assert_allclose(meas.J, J, rtol=0, atol=1e-12)
        np.testing.assert_allclose(meas.xdot, J @ v, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(meas.q, q)
        np.testing.assert_array_equal(meas.v, v)
    # negative control: the Jacobian with the columns swapped does not match
    assert not np.allclose(Jv[[0, 2]][:, ::-1], J, rtol=0, atol=1e-6)


def test_mass_matrix_with_reflected_rotor_inertia(arm, rng, planar_arm):
    variant, plant, model, ctx = arm
    lengths, masses, _, _, _ = VARIANTS[variant]
    n = len(lengths)
    for q in random_q(rng, n, 20):
        set_state(plant, model, ctx, q)
        M = plant.CalcMassMatrix(ctx)
        M_ref = planar_arm.mass_matrix(q, lengths, masses, reflected=RHO)
        # the URDF writes the rod inertias with 10 significant digits (0.002604166667, 0.01020833333):
        # up to 3.3e-12 per link
        np.testing.assert_allclose(M, M_ref, rtol=1e-10, atol=1e-11)
        if n == 2:
            np.testing.assert_allclose(M, planar_arm.mass_matrix_2link(q, lengths, masses, RHO), rtol=1e-10, atol=1e-11)
        # reflected inertia is 0.01 on the diagonal, nowhere else
        np.testing.assert_allclose(M - planar_arm.mass_matrix(q, lengths, masses), RHO * np.eye(n), rtol=0, atol=1e-11)
        # negative control: without the rotor inertia the formula does not match
        assert not np.allclose(M, planar_arm.mass_matrix(q, lengths, masses), rtol=1e-6, atol=1e-6)
    for idx in plant.GetJointActuatorIndices():
        act = plant.get_joint_actuator(idx)
        assert act.default_rotor_inertia() * act.default_gear_ratio() ** 2 == pytest.approx(RHO, rel=1e-12)


def test_gravity_generalized_forces(arm, rng, planar_arm):
    variant, plant, model, ctx = arm
    lengths, masses, _, _, _ = VARIANTS[variant]
    n = len(lengths)
    for q in random_q(rng, n, 20):
        set_state(plant, model, ctx, q)
        G = planar_arm.gravity(q, lengths, masses, G0)
        np.testing.assert_allclose(-plant.CalcGravityGeneralizedForces(ctx), G, rtol=1e-12, atol=1e-12)
    # q = 0: all links horizontal along +x; joint-1 torque = g sum m_k x_ck
    set_state(plant, model, ctx, np.zeros(n))
    x_c = np.cumsum(np.concatenate([[0], lengths[:-1]])) + 0.5 * np.asarray(lengths)
    assert -plant.CalcGravityGeneralizedForces(ctx)[0] == pytest.approx(G0 * np.dot(masses, x_c), rel=1e-12)


def test_viscous_friction_and_coriolis_from_forward_dynamics(arm, rng, planar_arm):
    """With zero actuation: M vdot = -C qd - G - F qd, so F qd = -(M vdot + C qd + G)."""
    variant, plant, model, ctx = arm
    lengths, masses, friction, _, _ = VARIANTS[variant]
    n = len(lengths)
    plant.get_actuation_input_port().FixValue(ctx, np.zeros(n))
    derivs = plant.AllocateTimeDerivatives()
    for q in random_q(rng, n, 10):
        v = rng.normal(scale=2.0, size=n)
        set_state(plant, model, ctx, q, v)
        plant.CalcTimeDerivatives(ctx, derivs)
        vdot = derivs.CopyToVector()[n:]
        M = planar_arm.mass_matrix(q, lengths, masses, RHO)
        G = planar_arm.gravity(q, lengths, masses, G0)
        Cv = plant.CalcBiasTerm(ctx)
        if n == 2:
            np.testing.assert_allclose(Cv, planar_arm.coriolis_2link(q, v, lengths, masses), rtol=1e-12, atol=1e-12)
        Fv = -(M @ vdot + Cv + G)
        np.testing.assert_allclose(Fv, np.asarray(friction) * v, rtol=1e-9, atol=1e-8)  # M rounding x |vdot|
        # negative control: a frictionless model would not match
        assert not np.allclose(Fv, 0.0, rtol=0, atol=1e-4)
    for j, f in zip(model.joints, friction):
        assert j.default_damping() == pytest.approx(f, rel=1e-15)


def test_loader_errors():
    with pytest.raises(ValueError, match="variant"):
        model_path("4dof")
    plant = MultibodyPlant(0.0)
    plant.Finalize()
    with pytest.raises(ValueError, match="finalized"):
        add_planar_arm(plant, "2dof")


def test_discrete_plant_loads_with_same_mass_matrix(rng, planar_arm):
    plant, model = make_planar_arm_plant("2dof", time_step=1e-3)
    assert plant.time_step() == 1e-3
    ctx = plant.CreateDefaultContext()
    q = rng.uniform(-1, 1, 2)
    set_state(plant, model, ctx, q)
    np.testing.assert_allclose(
        plant.CalcMassMatrix(ctx), planar_arm.mass_matrix(q, L3[1:], M3[1:], RHO), rtol=1e-10, atol=1e-11
    )
