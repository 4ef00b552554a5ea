"""Spatial arms loaded from example-robot-data, against the vendors' published DH parameters.

Oracles written here by hand from the published tables (not from the URDF files):

- Panda: Craig's modified DH convention from Franka's documentation
  (``T_i = RotX(alpha_{i-1}) TransX(a_{i-1}) RotZ(theta_i) TransZ(d_i)``), flange row
  ``d = 0.107`` m.
- UR5: standard DH from Universal Robots (``T_i = RotZ(theta_i) TransZ(d_i) TransX(a_i)
  RotX(alpha_i)``), in UR's base frame (the URDF's ``base`` link).
"""

import numpy as np
import pytest
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import JacobianWrtVariable, MultibodyForces
from pydrake.systems.framework import DiagramBuilder

pytest.importorskip("pydrake")
arms = pytest.importorskip("safl.models.robots.arms")
from safl.models.robots import registry, urdf  # noqa: E402

FK_ATOL = 1e-6  # [m]

# (a_{i-1} [m], d_i [m], alpha_{i-1} [rad]) for joints 1..7 and the flange, Franka's table
PANDA_MDH = [
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -np.pi / 2),
    (0.0, 0.316, np.pi / 2),
    (0.0825, 0.0, np.pi / 2),
    (-0.0825, 0.384, -np.pi / 2),
    (0.0, 0.0, np.pi / 2),
    (0.088, 0.0, np.pi / 2),
    (0.0, 0.107, 0.0),
]
# (d_i, a_i, alpha_i) for joints 1..6, Universal Robots' table for the UR5
UR5_DH = [
    (0.089159, 0.0, np.pi / 2),
    (0.0, -0.425, 0.0),
    (0.0, -0.39225, 0.0),
    (0.10915, 0.0, np.pi / 2),
    (0.09465, 0.0, -np.pi / 2),
    (0.0823, 0.0, 0.0),
]


def rot_x(a):
    c, s = np.cos(a), np.sin(a)
    T = np.eye(4)
    T[1:3, 1:3] = [[c, -s], [s, c]]
    return T


def rot_z(a):
    c, s = np.cos(a), np.sin(a)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def trans(x, y, z):
    T = np.eye(4)
    T[:3, 3] = [x, y, z]
    return T


def panda_flange_mdh(q):
    T = np.eye(4)
    for (a, d, alpha), th in zip(PANDA_MDH, list(q) + [0.0]):
        T = T @ rot_x(alpha) @ trans(a, 0, 0) @ rot_z(th) @ trans(0, 0, d)
    return T[:3, 3]


def ur5_dh(q, upto=6):
    T = np.eye(4)
    for (d, a, alpha), th in list(zip(UR5_DH, q))[:upto]:
        T = T @ rot_z(th) @ trans(0, 0, d) @ trans(a, 0, 0) @ rot_x(alpha)
    return T


def random_q(rng, arm, size):
    lo, hi = np.maximum(arm.q_lower, -np.pi), np.minimum(arm.q_upper, np.pi)
    return rng.uniform(lo, hi, size=(size, arm.num_joints))


def position_in(plant, ctx, frame, p, base):
    return plant.CalcPointsPositions(ctx, frame, np.reshape(p, (3, 1)), base)[:, 0]


@pytest.fixture(scope="module")
def loaded():
    return {v: registry.make_robot_plant(v) for v in ("panda", "ur5", "ur5-wrist-locked")}


def test_panda_flange_matches_franka_modified_dh(loaded, rng):
    plant, arm = loaded["panda"]
    ctx = plant.CreateDefaultContext()
    errs = []
    for q in random_q(rng, arm, 50):
        plant.SetPositions(ctx, q)
        x = position_in(plant, ctx, arm.end_effector_frame, arm.p_EP, plant.world_frame())
        errs.append(np.linalg.norm(x - panda_flange_mdh(q)))
    assert max(errs) <= FK_ATOL
    # negative control: a wrong offset in the table (a_3 = +0.0825 -> 0) is detected
    PANDA_MDH[3] = (0.0, 0.0, np.pi / 2)
    try:
        plant.SetPositions(ctx, arm.q0)
        x = position_in(plant, ctx, arm.end_effector_frame, arm.p_EP, plant.world_frame())
        assert np.linalg.norm(x - panda_flange_mdh(arm.q0)) > 1e-2
    finally:
        PANDA_MDH[3] = (0.0825, 0.0, np.pi / 2)


def test_ur5_tool0_matches_universal_robots_dh(loaded, rng):
    plant, arm = loaded["ur5"]
    ctx = plant.CreateDefaultContext()
    base = plant.GetFrameByName("base", arm.model_instance)  # UR's base frame (URDF base_link turned by pi)
    errs = []
    for q in random_q(rng, arm, 50):
        plant.SetPositions(ctx, q)
        x = position_in(plant, ctx, arm.end_effector_frame, arm.p_EP, base)
        errs.append(np.linalg.norm(x - ur5_dh(q)[:3, 3]))
    assert max(errs) <= FK_ATOL
    q = arm.q0.copy()
    plant.SetPositions(ctx, q)
    x = position_in(plant, ctx, arm.end_effector_frame, arm.p_EP, base)
    q[1] += 0.01  # negative control: the oracle at a different q disagrees
    assert np.linalg.norm(x - ur5_dh(q)[:3, 3]) > 1e-3


def test_ur5_wrist_centre_matches_dh_frame_4(loaded, rng):
    plant, arm = loaded["ur5-wrist-locked"]
    ctx = plant.CreateDefaultContext()
    base = plant.GetFrameByName("base", arm.model_instance)
    errs = []
    for q in random_q(rng, arm, 50):
        plant.SetPositions(ctx, q)
        x = position_in(plant, ctx, arm.end_effector_frame, arm.p_EP, base)
        q6 = np.concatenate([q, rng.uniform(-np.pi, np.pi, 3)])  # the wrist angles do not move the centre
        errs.append(np.linalg.norm(x - ur5_dh(q6, upto=4)[:3, 3]))
    assert max(errs) <= FK_ATOL
    # negative control: DH frame 3 (before d_4) is 0.109 m away
    assert np.linalg.norm(x - ur5_dh(q6, upto=3)[:3, 3]) > 0.1


@pytest.mark.parametrize(
    "variant, n, frame", [("panda", 7, "panda_link8"), ("ur5", 6, "tool0"), ("ur5-wrist-locked", 3, "wrist_2_link")]
)
def test_loads_with_scene_graph_actuators_limits_mass_matrix(variant, n, frame, rng):
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    arm = registry.add_robot(plant, variant)
    plant.Finalize()
    assert scene_graph.model_inspector().num_geometries() > 0  # the visual meshes are kept
    assert plant.num_positions() == plant.num_velocities() == plant.num_actuators() == arm.num_joints == n
    assert arm.end_effector_frame.name() == frame and arm.task_axes == (0, 1, 2)
    assert np.all(arm.q_lower < arm.q0) and np.all(arm.q0 < arm.q_upper)
    assert np.all(np.isfinite(arm.q_lower)) and np.all(np.isfinite(arm.q_upper))
    B = plant.MakeActuationMatrix()
    np.testing.assert_array_equal(B, np.eye(n))  # one actuator per joint, in joint order
    ctx = plant.CreateDefaultContext()
    lam = []
    for q in random_q(rng, arm, 20):
        plant.SetPositions(ctx, q)
        lam.append(np.linalg.eigvalsh(plant.CalcMassMatrix(ctx))[0])
    assert min(lam) > 0
    # the reflected rotor inertia rho G^2 is on the diagonal of M: M(with) - M(without) = diag(rho G^2)
    plant2, arm2 = registry.make_robot_plant(variant)
    c2 = plant2.CreateDefaultContext()
    for a in plant2.GetJointActuatorIndices():
        plant2.get_joint_actuator(a).SetRotorInertia(c2, 0.0)
    plant.SetPositions(ctx, arm.q0)
    plant2.SetPositions(c2, arm.q0)
    np.testing.assert_allclose(
        plant.CalcMassMatrix(ctx) - plant2.CalcMassMatrix(c2), np.diag(arm.reflected_inertia()), atol=1e-12
    )
    # away from singularities at q0: the 3-D position Jacobian has full rank
    J = plant.CalcJacobianTranslationalVelocity(
        ctx, JacobianWrtVariable.kV, arm.end_effector_frame, arm.p_EP, plant.world_frame(), plant.world_frame()
    )
    assert np.linalg.svd(J, compute_uv=False)[-1] > 0.1


def test_joint_damping_is_the_documented_friction(loaded):
    plant, arm = loaded["panda"]
    np.testing.assert_allclose([j.default_damping() for j in arm.joints], arm.viscous_friction, rtol=0, atol=0)
    # slope at rest of Gaz et al.'s sigmoid, by central differences (independent of the closed form)
    phi1, phi2, phi3 = (np.array(v) for v in arms.PANDA_FRICTION_PHI)
    f = lambda v: phi1 / (1 + np.exp(-phi2 * (v + phi3)))  # noqa: E731
    h = 1e-6
    np.testing.assert_allclose(arm.viscous_friction, (f(h) - f(-h)) / (2 * h), rtol=1e-7)
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, arm.q0)
    v = np.linspace(0.1, 0.7, 7)
    plant.SetVelocities(ctx, v)
    # the plant's forward dynamics contain -b v: M vdot + C v - tau_g = -b v with zero actuation
    plant.get_actuation_input_port().FixValue(ctx, np.zeros(arm.num_joints))
    vdot = plant.EvalTimeDerivatives(ctx).get_vector().CopyToVector()[arm.num_joints :]
    forces = MultibodyForces(plant)
    residual = plant.CalcInverseDynamics(ctx, vdot, forces) - plant.CalcGravityGeneralizedForces(ctx)
    np.testing.assert_allclose(residual, -arm.viscous_friction * v, atol=1e-9)
    assert np.linalg.norm(residual + 0.5 * arm.viscous_friction * v) > 0.1  # negative control: half the friction


def test_welded_joints_and_edits():
    from safl.models.robots.urdf import edited_text, load_arm

    path = urdf.package_root() / "robots/panda_description/urdf/panda.urdf"
    text, _ = edited_text(path.read_text(), path.parent, ("panda_finger_joint1", "panda_finger_joint2"))
    assert "<collision" not in text and "<mimic" not in text and 'type="prismatic"' not in text
    from pydrake.multibody.plant import MultibodyPlant

    with pytest.raises(ValueError, match="^fixed_joints: no joint 'no_such_joint'"):
        load_arm(MultibodyPlant(0.0), path, "panda_link8", fixed_joints=("no_such_joint",))


def test_bad_variant_names_the_field():
    with pytest.raises(ValueError, match=r"robot\.variant.*panda"):
        registry.make_robot_plant("kuka")
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(0.0)
    with pytest.raises(ValueError, match=r"robot\.variant"):
        registry.add_robot(plant, "UR5")
    plant.Finalize()
    with pytest.raises(ValueError, match="plant"):
        registry.add_robot(plant, "ur5")
