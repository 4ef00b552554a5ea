"""General serial-chain regressor (systems/tasks/serial_chain.py) against Drake's MultibodyPlant:
finite differences of the plant's forward kinematics, ``CalcJacobianTranslationalVelocity``,
and the planar regressor (51) as a special case."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    JacobianWrtVariable,
    PrismaticJoint,
    RevoluteJoint,
    SpatialInertia,
    WeldJoint,
)
from safl.models.robots.planar import make_planar_arm_plant
from safl.systems.control.config import KinematicAdaptationConfig
from safl.systems.control.uncertain import planar_chain_from_plant
from safl.systems.tasks.serial_chain import serial_chain_from_plant, true_offset_parameters

arms = pytest.importorskip("safl.models.robots.arms")
from safl.models.robots import registry  # noqa: E402

FD_H = 1e-6
FD_ATOL = 1e-8  # [m/s] central differences of FK, O(h^2) truncation + round-off
J_ATOL = 1e-12  # [m/rad]
VARIANTS = ("panda", "ur5", "ur5-wrist-locked")


@pytest.fixture(scope="module")
def loaded():
    return {v: registry.make_robot_plant(v) for v in VARIANTS}


def plant_position(plant, ctx, frame, p_EP, q, idx):
    qa = plant.GetPositions(ctx).copy()
    qa[idx] = q
    plant.SetPositions(ctx, qa)
    return plant.CalcPointsPositions(ctx, frame, np.reshape(p_EP, (3, 1)), plant.world_frame())[:, 0]


def plant_jacobian(plant, ctx, frame, p_EP, q, idx):
    plant_position(plant, ctx, frame, p_EP, q, idx)
    J = plant.CalcJacobianTranslationalVelocity(
        ctx, JacobianWrtVariable.kV, frame, np.asarray(p_EP, float), plant.world_frame(), plant.world_frame()
    )
    return J[:, idx]


def check_chain(plant, joints, frame, p_EP, rng, parameterization, trials=20):
    """Max errors (FK, J, regressor vs FD) of the chain with the true offsets."""
    chain = serial_chain_from_plant(plant, joints, frame, p_EP, (0, 1, 2), parameterization=parameterization)
    phi = true_offset_parameters(plant, joints, frame, p_EP, parameterization=parameterization)
    assert phi.shape == (chain.num_links,)
    idx = [j.position_start() for j in joints]
    ctx = plant.CreateDefaultContext()
    err = dict(fk=0.0, J=0.0, W=0.0, lin=0.0)
    for _ in range(trials):
        q, qd = rng.uniform(-2.5, 2.5, len(joints)), rng.uniform(-1.5, 1.5, len(joints))
        x = plant_position(plant, ctx, frame, p_EP, q, idx)
        fd = (
            plant_position(plant, ctx, frame, p_EP, q + FD_H * qd, idx)
            - plant_position(plant, ctx, frame, p_EP, q - FD_H * qd, idx)
        ) / (2 * FD_H)
        J = plant_jacobian(plant, ctx, frame, p_EP, q, idx)
        W = chain.regressor(q, qd)
        J0 = chain.known_jacobian(q)
        err["fk"] = max(err["fk"], np.abs(chain.forward_kinematics(q, phi) - x).max())
        err["J"] = max(err["J"], np.abs(chain.jacobian(q, phi) - J).max())
        err["W"] = max(err["W"], np.abs(W @ phi + J0 @ qd - fd).max())  # xdot = W_J Phi_J + J_0 qdot
        other = phi + rng.normal(0, 0.05, phi.shape)  # J_hat qdot = W_J Phi_hat + J_0 qdot for any Phi_hat (38)
        err["lin"] = max(err["lin"], np.abs(chain.jacobian(q, other) @ qd - W @ other - J0 @ qd).max())
    return chain, phi, err


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("parameterization", ["vectors", "lengths"])
def test_regressor_and_jacobian_on_the_arms(loaded, variant, parameterization, rng):
    plant, arm = loaded[variant]
    chain, phi, err = check_chain(plant, arm.joints, arm.end_effector_frame, arm.p_EP, rng, parameterization)
    assert err["fk"] <= 1e-12 and err["J"] <= J_ATOL and err["W"] <= FD_ATOL and err["lin"] <= 1e-12, err
    expected = {"vectors": 3 * arm.num_joints, "lengths": {"panda": 5, "ur5": 6, "ur5-wrist-locked": 3}[variant]}
    assert chain.num_links == expected[parameterization]
    # negative control: wrong offsets (10 % longer) give the wrong velocity
    q, qd = arm.q0, np.ones(arm.num_joints)
    ctx = plant.CreateDefaultContext()
    J = plant_jacobian(plant, ctx, arm.end_effector_frame, arm.p_EP, q, [j.position_start() for j in arm.joints])
    assert np.abs(chain.regressor(q, qd) @ (1.1 * phi) - J @ qd).max() > 1e-3


def test_ur5_wrist_locked_lengths_are_positive_and_square(loaded):
    plant, arm = loaded["ur5-wrist-locked"]
    phi = true_offset_parameters(plant, arm.joints, arm.end_effector_frame, arm.p_EP, parameterization="lengths")
    # the shoulder offset, the upper arm (with its elbow offset) and the forearm (with the wrist-1 offset)
    np.testing.assert_allclose(phi, [0.13585, np.hypot(0.1197, 0.425), np.hypot(0.093, 0.39225)], atol=1e-12)
    chain = serial_chain_from_plant(plant, arm.joints, arm.end_effector_frame, arm.p_EP, parameterization="lengths")
    assert chain.jacobian(arm.q0, phi).shape == (3, 3)


def mixed_chain_plant():
    """Revolute - weld - prismatic - revolute - revolute with tilted axes, offset joint frames
    on both sides, an offset base; task point off the last body's origin."""
    plant = MultibodyPlant(0.0)
    inertia = SpatialInertia.SolidSphereWithMass(1.0, 0.05)
    rng = np.random.default_rng(7)

    def pose():
        return RigidTransform(RollPitchYaw(rng.uniform(-1, 1, 3)), rng.uniform(-0.3, 0.3, 3))

    parent = plant.world_body()
    joints = []
    kinds = ["revolute", "weld", "prismatic", "revolute", "revolute"]
    for i, kind in enumerate(kinds):
        body = plant.AddRigidBody(f"body{i}", inertia)
        F = plant.AddFrame(FixedOffsetFrame(f"F{i}", parent.body_frame(), pose()))
        M = plant.AddFrame(FixedOffsetFrame(f"M{i}", body.body_frame(), pose()))
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        if kind == "revolute":
            joints.append(plant.AddJoint(RevoluteJoint(f"j{i}", F, M, axis)))
        elif kind == "prismatic":
            joints.append(plant.AddJoint(PrismaticJoint(f"j{i}", F, M, axis)))
        else:
            plant.AddJoint(WeldJoint(f"j{i}", F, M, pose()))
        parent = body
    plant.Finalize()
    return plant, joints, parent.body_frame(), np.array([0.05, -0.1, 0.2])


@pytest.mark.parametrize("parameterization", ["vectors", "lengths"])
def test_mixed_revolute_prismatic_chain(parameterization, rng):
    plant, joints, E, p_EP = mixed_chain_plant()
    chain, phi, err = check_chain(plant, joints, E, p_EP, rng, parameterization)
    assert list(chain.prismatic) == [False, True, False, False]
    assert err["fk"] <= 1e-12 and err["J"] <= J_ATOL and err["W"] <= FD_ATOL and err["lin"] <= 1e-12, err
    assert np.abs(chain.known_jacobian(np.zeros(4))[:, 1]).max() > 0.1  # the prismatic column is known


@pytest.mark.parametrize("variant", ["2dof", "3dof"])
def test_planar_regressor_51_is_a_special_case(variant, rng):
    plant, arm = make_planar_arm_plant(variant)
    planar = planar_chain_from_plant(plant, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes)
    chain = serial_chain_from_plant(
        plant, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes, parameterization="lengths"
    )
    phi = true_offset_parameters(plant, arm.joints, arm.end_effector_frame, arm.p_EP, parameterization="lengths")
    np.testing.assert_allclose(phi, arm.link_lengths, atol=1e-12)
    np.testing.assert_allclose(chain.base, planar.base, atol=1e-15)
    for _ in range(20):
        q, qd = rng.uniform(-3, 3, len(arm.joints)), rng.uniform(-2, 2, len(arm.joints))
        np.testing.assert_allclose(chain.regressor(q, qd), planar.regressor(q, qd), rtol=0, atol=1e-14)
        np.testing.assert_allclose(chain.jacobian(q, phi), planar.jacobian(q, phi), rtol=0, atol=1e-14)
        np.testing.assert_allclose(chain.forward_kinematics(q, phi), planar.forward_kinematics(q, phi), atol=1e-14)
    # negative control: a flipped joint sign is a different regressor
    assert np.abs(chain.regressor(q, -qd) - planar.regressor(q, qd)).max() > 1e-3


def test_uncertain_law_runs_on_ur5_wrist_locked(loaded):
    from safl.systems.control.config import AflConfig
    from safl.systems.control.factory import ControllerOptions, make_task_space_controller

    plant, arm = loaded["ur5-wrist-locked"]
    kin_cfg = KinematicAdaptationConfig(Gamma_J=[1.0] * 3, l_hat0=[0.2, 0.5, 0.5])
    cfg = AflConfig(K_r=[20.0] * 3, alpha=[8.0] * 3, rules_per_input=[3] * 3)
    ctrl = make_task_space_controller(
        plant,
        arm.joints,
        arm.end_effector_frame,
        p_EP=arm.p_EP,
        task_axes=(0, 1, 2),
        law="uncertain",
        controller="pd",
        config=cfg,
        options=ControllerOptions(kinematic_adaptation=kin_cfg),
    )
    law = ctrl.law if hasattr(ctrl, "law") else ctrl._law
    phi = true_offset_parameters(plant, arm.joints, arm.end_effector_frame, arm.p_EP, parameterization="lengths")
    ctx = plant.CreateDefaultContext()
    J = plant_jacobian(plant, ctx, arm.end_effector_frame, arm.p_EP, arm.q0, [0, 1, 2])
    np.testing.assert_allclose(law.estimated_jacobian(arm.q0, phi), J, atol=J_ATOL)
    assert law.num_states == 3
    with pytest.raises(ValueError, match="Gamma_J"):
        make_task_space_controller(
            plant,
            arm.joints,
            arm.end_effector_frame,
            p_EP=arm.p_EP,
            task_axes=(0, 1, 2),
            law="uncertain",
            controller="pd",
            config=cfg,
            options=ControllerOptions(kinematic_adaptation=KinematicAdaptationConfig()),
        )


def test_bad_inputs(loaded):
    plant, arm = loaded["ur5"]
    with pytest.raises(ValueError, match="parameterization"):
        serial_chain_from_plant(plant, arm.joints, arm.end_effector_frame, parameterization="dh")
    with pytest.raises(ValueError, match="joints"):
        serial_chain_from_plant(plant, arm.joints[:5], arm.end_effector_frame)  # wrist 3 missing
    with pytest.raises(ValueError, match="task_axes"):
        serial_chain_from_plant(plant, arm.joints, arm.end_effector_frame, task_axes=(0, 0))
    with pytest.raises(ValueError, match="p_EP"):
        serial_chain_from_plant(plant, arm.joints, arm.end_effector_frame, p_EP=(0, 1))
