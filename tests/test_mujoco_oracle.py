"""The MuJoCo model of each arm (:func:`safl.systems.engines.mujoco_model.mujoco_model`) against the
Drake plant it is built from.

For every shipped arm and the two users' arms of ``tests/test_dynamics_oracle.py`` (the
xArm7 and the Unitree Z1, loaded by :func:`safl.models.robots.urdf.load_arm` as shipped), at
1 000 random configurations inside the joint limits (clipped to ``+-pi``):

- the mass matrix (``mj_fullM`` after ``mj_forward``, armature included, through
  :func:`~safl.systems.engines.mujoco_model.mass_matrix`):
  ``|M_drake - M_mj|_F <= 1e-9 |M_drake|_F``;
- the gravity torques (``qfrc_bias`` at zero velocity; Drake's
  ``CalcGravityGeneralizedForces`` is the force *on* the system, ``-g``):
  ``|g_drake - g_mj| <= 1e-9 max(|g_drake|, 1 N m)``;
- the task point (the ``task_point`` site against ``CalcPointsPositions``): ``|dx| <= 1e-9 m``,
  and the orientation of the end-effector frame: ``|R_WE,drake - R_WE,mj|_F <= 1e-9``.

The joints are matched by name. The MuJoCo model is built from Drake's parsed plant, so this
checks the translation (frames, axes, inertias, armature, gravity), not the URDF parser; as
an independent path the planar 3-DOF arm is also compared with MuJoCo's own URDF importer.

Negative controls: the model without the armature, and with two joints' coordinates
swapped, must violate the tolerance.
"""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant
from safl.models.robots.planar import REFLECTED_INERTIA, model_path
from safl.models.robots.registry import make_robot_plant
from safl.models.robots.urdf import load_arm

mujoco = pytest.importorskip("mujoco")
from safl.systems.engines.mujoco_model import TASK_SITE, mass_matrix, mujoco_model  # noqa: E402

SAMPLES = 1000
RTOL = 1e-9
FK_TOL = 1e-9  # m

SHIPPED = ("2dof", "3dof", "panda", "ur5", "ur5-wrist-locked")
#: users' arms (not presets): URDF URL and end-effector link
USER_ARMS = {
    "xarm7": ("package://example-robot-data/robots/xarm_description/urdf/xarm7.urdf", "link7"),
    "z1": ("package://example-robot-data/robots/z1_description/urdf/z1.urdf", "link06"),
}


def _drake_arm(name: str):
    if name == "xarm7-geared":  # a rotor inertia and a gear ratio != 1: armature = rho G^2 = 0.01 kg m^2
        plant = MultibodyPlant(0.0)
        arm = load_arm(plant, *USER_ARMS["xarm7"], rotor_inertia=1e-4, gear_ratio=10.0)
        plant.Finalize()
        return plant, arm
    if name in USER_ARMS:
        plant = MultibodyPlant(0.0)
        arm = load_arm(plant, *USER_ARMS[name])
        plant.Finalize()
        return plant, arm
    return make_robot_plant(name)


def _compare(plant, arm, model, perm, rng, samples=SAMPLES):
    """Worst ``(|dM|_F / |M|_F, |dg| / max(|g|, 1), |dx| [m], |dR_WE|_F)`` over ``samples`` configurations;
    ``perm``: the Drake coordinate of each MuJoCo coordinate."""
    data = mujoco.MjData(model)
    site = model.site(TASK_SITE).id
    joints = [plant.get_joint(i) for i in plant.GetJointIndices() if plant.get_joint(i).num_positions() == 1]
    lo = np.zeros(plant.num_positions())
    hi = np.zeros(plant.num_positions())
    for j in joints:
        lo[j.position_start()] = max(j.position_lower_limits()[0], -np.pi)
        hi[j.position_start()] = min(j.position_upper_limits()[0], np.pi)
    ctx = plant.CreateDefaultContext()
    E = arm.end_effector_frame
    p_EP = np.asarray(arm.p_EP, dtype=float).reshape(3, 1)
    worst = np.zeros(4)
    for _ in range(samples):
        q = rng.uniform(lo, hi)
        plant.SetPositions(ctx, q)
        M = plant.CalcMassMatrix(ctx)[np.ix_(perm, perm)]
        g = -plant.CalcGravityGeneralizedForces(ctx)[perm]
        x = plant.CalcPointsPositions(ctx, E, p_EP, plant.world_frame())[:, 0]
        R_WE = E.CalcRotationMatrixInWorld(ctx).matrix()
        data.qpos[:] = q[perm]
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        Mmj = mass_matrix(model, data)
        worst = np.maximum(
            worst,
            [
                np.linalg.norm(M - Mmj) / np.linalg.norm(M),
                np.linalg.norm(g - data.qfrc_bias) / max(np.linalg.norm(g), 1.0),
                np.linalg.norm(x - data.site_xpos[site]),
                np.linalg.norm(R_WE - data.site_xmat[site].reshape(3, 3)),
            ],
        )
    return worst


@pytest.mark.parametrize("name", [*SHIPPED, *USER_ARMS, "xarm7-geared"])
def test_mass_matrix_gravity_and_fk_agree_with_mujoco(name, rng):
    plant, arm = _drake_arm(name)
    model, info = mujoco_model(plant, arm)
    assert model.nv == plant.num_velocities() == len(arm.joints) and model.nu == len(arm.joints)
    assert [model.joint(k).name for k in range(model.njnt)] == list(info.joint_names)
    assert sorted(info.joint_names) == sorted(j.name() for j in arm.joints)
    perm = np.array([plant.GetJointByName(model.joint(k).name).velocity_start() for k in range(model.njnt)])
    np.testing.assert_array_equal(perm, info.drake_velocity_index)
    # the drive data: damping and armature as the plant has them
    by_name = {j.name(): j for j in arm.joints}
    np.testing.assert_array_equal(model.dof_damping, [by_name[n].default_damping() for n in info.joint_names])
    if hasattr(arm, "reflected_inertia"):
        rho = dict(zip([j.name() for j in arm.joints], arm.reflected_inertia()))
        np.testing.assert_allclose(model.dof_armature, [rho[n] for n in info.joint_names], rtol=1e-15)
    if name == "xarm7-geared":
        np.testing.assert_allclose(model.dof_armature, 1e-4 * 10.0**2, rtol=1e-15)
    np.testing.assert_array_equal(model.opt.gravity, plant.gravity_field().gravity_vector())
    worst_M, worst_g, worst_x, worst_R = _compare(plant, arm, model, perm, rng)
    print(
        f"{name}: |dM|_F/|M|_F = {worst_M:.3g}, |dg|/max(|g|,1) = {worst_g:.3g}, "
        f"|dx| = {worst_x:.3g} m, |dR| = {worst_R:.3g}"
    )
    assert worst_M <= RTOL, f"{name}: |dM|_F / |M|_F = {worst_M:.3g}"
    assert worst_g <= RTOL, f"{name}: |dg| / max(|g|, 1) = {worst_g:.3g}"
    assert worst_x <= FK_TOL, f"{name}: |dx| = {worst_x:.3g} m"
    assert worst_R <= RTOL, f"{name}: |dR_WE|_F = {worst_R:.3g}"


@pytest.mark.parametrize("name", ["2dof", "panda"])
def test_negative_controls_are_caught(name, rng):
    """Without the reflected rotor inertia, or with two joints swapped, the check fails."""
    plant, arm = _drake_arm(name)
    model, info = mujoco_model(plant, arm, armature=False)
    worst_M, *_ = _compare(plant, arm, model, info.drake_velocity_index, rng, samples=100)
    print(f"{name} without armature: |dM|_F/|M|_F = {worst_M:.3g}")
    assert worst_M > 1e3 * RTOL
    model, info = mujoco_model(plant, arm)
    perm = info.drake_velocity_index.copy()
    perm[[0, 1]] = perm[[1, 0]]
    worst = _compare(plant, arm, model, perm, rng, samples=100)
    print(f"{name} two joints swapped: {worst}")
    assert max(worst[0], worst[1]) > 1e3 * RTOL


def test_planar_arm_agrees_with_mujocos_own_urdf_importer(rng):
    """An independent path: MuJoCo parses the planar 3-DOF file itself (no Drake in between).

    MuJoCo's importer ignores ``<transmission>`` and its ``drake:`` elements (no actuators, no
    armature: the armature is set here to the file's ``rho G^2``), fuses static bodies unless
    told otherwise (``fusestatic="false"`` keeps the ``end_effector`` link for the site), and
    reads ``<dynamics damping=>``."""
    text = model_path("3dof").read_text()
    text = text.replace(
        '<robot name="planar_3dof" xmlns:drake="http://drake.mit.edu">',
        '<robot name="planar_3dof" xmlns:drake="http://drake.mit.edu">'
        '<mujoco><compiler fusestatic="false" discardvisual="true" balanceinertia="false"/></mujoco>',
    )
    spec = mujoco.MjSpec.from_string(text)
    for j in spec.joints:
        j.armature = REFLECTED_INERTIA  # the file's drake:rotor_inertia x drake:gear_ratio^2
    spec.option.gravity = [0.0, 0.0, -9.81]
    plant, arm = make_robot_plant("3dof")
    # the task point: a site on the end-effector link (MuJoCo's importer makes none)
    X_BE = arm.end_effector_frame.GetFixedPoseInBodyFrame()
    spec.body(arm.end_effector_frame.body().name()).add_site(name=TASK_SITE, pos=X_BE @ arm.p_EP)
    model = spec.compile()
    names = [model.joint(k).name for k in range(model.njnt)]
    assert names == ["joint1", "joint2", "joint3"]
    np.testing.assert_array_equal(model.dof_damping, [0.2, 0.2, 0.1])
    perm = np.array([plant.GetJointByName(n).velocity_start() for n in names])
    worst_M, worst_g, worst_x, _ = _compare(plant, arm, model, perm, rng, samples=SAMPLES)
    print(f"3dof, MuJoCo's URDF importer: {worst_M:.3g} {worst_g:.3g} {worst_x:.3g}")
    assert worst_M <= RTOL and worst_g <= RTOL and worst_x <= FK_TOL, (worst_M, worst_g, worst_x)


def test_bad_inputs_name_the_argument():
    plant, arm = make_robot_plant("2dof")
    with pytest.raises(ValueError, match="^timestep:"):
        mujoco_model(plant, arm, timestep=0.0)
    with pytest.raises(ValueError, match="^plant:"):
        mujoco_model(MultibodyPlant(0.0), arm)


def test_model_options():
    """Contacts off, no geoms, implicitfast at 1 ms, one gear-1 motor per driven joint."""
    plant, arm = make_robot_plant("panda")
    model, info = mujoco_model(plant, arm)
    assert model.ngeom == 0 and model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST and model.opt.timestep == 1e-3
    assert info.actuator_joints == tuple(j.name() for j in arm.joints)
    np.testing.assert_array_equal(model.actuator_gear[:, 0], 1.0)
    assert not model.actuator_ctrllimited.any() and not model.jnt_limited.any()
