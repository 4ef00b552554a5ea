"""A MuJoCo model of a loaded arm, built in code from the finalized Drake plant.

:func:`mujoco_model` translates the kinematic tree and the inertias that Drake parsed (by
:func:`safl.models.robots.urdf.load_arm` for the spatial arms, or the planar arms' own files)
into an ``mujoco.MjSpec`` and compiles it. It is not built by MuJoCo's URDF importer: that
importer keeps only the file name of a ``package://`` path, cannot read ``.dae`` meshes and
ignores ``<transmission>`` and mimic joints. Any arm that ``load_arm`` loads therefore has a
MuJoCo model too (the optional extra ``mujoco``).

The translation, body by body from the world along the joints:

- **Bodies**: one MuJoCo body per Drake body, placed in its parent at ``q = 0`` by
  ``X_PC = X_PF X_FM(0) X_MC`` (``X_PF``, ``X_CM``: the joint's frames on the parent and the
  child; ``X_FM(0) = I`` for a revolute or prismatic joint, the weld's pose for a weld).
  The inertia is explicit: mass, centre of mass ``p_BoBcm_B`` and the full rotational
  inertia about the centre of mass in the body frame (``fullinertia``), from
  ``CalcSpatialInertiaInBodyFrame`` at the default context.
- **Joints**: a revolute joint is a ``hinge``, a prismatic joint a ``slide``, both at the
  origin of the child's frame ``M`` with the axis expressed in the child's frame
  (``R_CM a_M``); a weld is a body without a joint (static, not fused into its parent).
  Joint ``damping`` is Drake's ``default_damping()``; ``armature`` is the reflected rotor
  inertia ``rho G^2`` of the joint's actuator (``default_rotor_inertia() *
  default_gear_ratio()**2``), the term Drake adds to the diagonal of ``M``. Joint limits are
  recorded with ``limited`` off (the continuous Drake plant does not enforce them either).
- **Actuators**: one ``motor`` (gear 1, no control or force limit) per actuated joint, in
  Drake's actuator order; ``ctrl`` is the joint torque [N m] (force [N] for a slide).
- **Task frames**: a site ``task_point`` at the task point ``P`` (``arm.p_EP`` in
  ``arm.end_effector_frame``), oriented as that frame, and a site ``end_effector`` at the
  frame's origin.
- **Geometry**: none (the model carries no geoms, so there are no contacts); the contact
  constraint is also disabled in ``option.disableflags``.
- **Options**: gravity from the plant's gravity field; integrator ``implicitfast``,
  timestep ``timestep`` (1 ms by default; recorded for simulations, unused by ``M``/``g``).

Because the model is built from Drake's parsed plant, an agreement test
(``tests/test_mujoco_oracle.py``) checks this translation (frames, axes, inertias, armature,
gravity), not Drake's URDF parser; the Pinocchio check (``tests/test_dynamics_oracle.py``)
covers the parser, and the MuJoCo test also compares one planar arm with MuJoCo's own
URDF importer as an independent path.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, PrismaticJoint, RevoluteJoint, WeldJoint

TASK_SITE = "task_point"  #: the site at the task point P (``arm.p_EP`` in ``arm.end_effector_frame``)
EE_SITE = "end_effector"  #: the site at the end-effector frame's origin, oriented as the frame


@dataclass(frozen=True)
class MujocoInfo:
    """How the MuJoCo model's coordinates map to the Drake plant's.

    Attributes:
        joint_names: MuJoCo's joints in its order (``qpos``/``qvel``), the Drake joint names.
        drake_position_index: ``q_mujoco = q_drake[drake_position_index]``, shape ``(nq,)``.
        drake_velocity_index: ``v_mujoco = v_drake[drake_velocity_index]``, shape ``(nv,)``.
        actuator_joints: the joint of each MuJoCo actuator (``ctrl`` order, Drake's actuator order).
        armature: reflected rotor inertia per MuJoCo dof [kg m^2], shape ``(nv,)``.
        damping: joint damping per MuJoCo dof [N m s/rad], shape ``(nv,)``.
        task_site: name of the site at the task point.
    """

    joint_names: tuple[str, ...]
    drake_position_index: np.ndarray
    drake_velocity_index: np.ndarray
    actuator_joints: tuple[str, ...]
    armature: np.ndarray
    damping: np.ndarray
    task_site: str = TASK_SITE


def _quat(X: RigidTransform) -> list[float]:
    """MuJoCo's (w, x, y, z) of the rotation of ``X``."""
    q = X.rotation().ToQuaternion()
    return [q.w(), q.x(), q.y(), q.z()]


def mujoco_spec(plant: MultibodyPlant, arm, *, timestep: float = 1e-3, armature: bool = True):
    """The uncompiled ``mujoco.MjSpec`` of :func:`mujoco_model` and its :class:`MujocoInfo`.

    Args:
        plant: a finalized ``MultibodyPlant`` holding the arm (a tree rooted at the world).
        arm: the arm's model (``end_effector_frame``, ``p_EP``), e.g. from ``make_robot_plant``.
        timestep: the model's integration step [s] (> 0).
        armature: give each joint its reflected rotor inertia (``False``: a negative control).

    Returns:
        ``(spec, info)``.

    Raises:
        ValueError: one line naming the argument (unfinalized plant, bad timestep, a joint
            type other than revolute, prismatic or weld, duplicate body names).
    """
    import mujoco

    if not isinstance(plant, MultibodyPlant) or not plant.is_finalized():
        raise ValueError("plant: expected a finalized MultibodyPlant")
    if not (np.isfinite(timestep) and timestep > 0):
        raise ValueError(f"timestep: expected a finite value > 0 s, got {timestep}")
    ctx = plant.CreateDefaultContext()
    joints = [plant.get_joint(i) for i in plant.GetJointIndices()]
    by_parent: dict[int, list] = {}
    for j in joints:
        if not isinstance(j, (RevoluteJoint, PrismaticJoint, WeldJoint)):
            raise ValueError(f"plant: joint '{j.name()}' is a {j.type_name()} (expected revolute, prismatic or weld)")
        by_parent.setdefault(int(j.parent_body().index()), []).append(j)
    names = [plant.get_body(BodyIndex(i)).name() for i in range(plant.num_bodies())]
    if len(set(names)) != len(names):
        raise ValueError("plant: body names must be unique for a MuJoCo model")
    reflected = {}
    for a in plant.GetJointActuatorIndices():
        act = plant.get_joint_actuator(a)
        reflected[act.joint().name()] = act.default_rotor_inertia() * act.default_gear_ratio() ** 2

    spec = mujoco.MjSpec()
    spec.modelname = "safl_arm"
    spec.compiler.fusestatic = False
    spec.option.gravity = np.asarray(plant.gravity_field().gravity_vector(), dtype=float)
    spec.option.timestep = float(timestep)
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    mj_bodies = {int(plant.world_body().index()): spec.worldbody}
    order: list = []  # MuJoCo's joint order: depth first, as added

    def add_children(parent_index: int) -> None:
        for j in by_parent.get(parent_index, []):
            child = j.child_body()
            X_PF = j.frame_on_parent().GetFixedPoseInBodyFrame()
            X_CM = j.frame_on_child().GetFixedPoseInBodyFrame()
            X_FM = j.X_FM() if isinstance(j, WeldJoint) else RigidTransform()
            X_PC = X_PF @ X_FM @ X_CM.inverse()
            si = child.CalcSpatialInertiaInBodyFrame(ctx)
            mass = si.get_mass()
            p_com = np.asarray(si.get_com(), dtype=float)
            I = si.Shift(p_com).CalcRotationalInertia().CopyToFullMatrix3()  # about Bcm, in B
            body = mj_bodies[parent_index].add_body(name=child.name(), pos=X_PC.translation(), quat=_quat(X_PC))
            body.explicitinertial = True
            body.mass = mass
            body.ipos = p_com
            if np.count_nonzero(I - np.diag(np.diag(I))) == 0:  # principal axes = body axes (incl. a point mass)
                body.iquat = [1.0, 0.0, 0.0, 0.0]
                body.inertia = np.diag(I)
            else:
                body.fullinertia = [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]
            if not isinstance(j, WeldJoint):
                axis_M = j.revolute_axis() if isinstance(j, RevoluteJoint) else j.translation_axis()
                jt = body.add_joint(
                    name=j.name(),
                    type=mujoco.mjtJoint.mjJNT_HINGE if isinstance(j, RevoluteJoint) else mujoco.mjtJoint.mjJNT_SLIDE,
                    pos=X_CM.translation(),
                    axis=X_CM.rotation().matrix() @ np.asarray(axis_M, dtype=float),
                    damping=float(j.default_damping()),
                    armature=float(reflected.get(j.name(), 0.0)) if armature else 0.0,
                )
                jt.range = [float(j.position_lower_limits()[0]), float(j.position_upper_limits()[0])]
                jt.limited = mujoco.mjtLimited.mjLIMITED_FALSE
                order.append(j)
            mj_bodies[int(child.index())] = body
            add_children(int(child.index()))

    add_children(int(plant.world_body().index()))
    if len(mj_bodies) != plant.num_bodies():
        raise ValueError("plant: not every body is connected to the world by a joint (expected a tree)")

    E = arm.end_effector_frame
    X_BE = E.GetFixedPoseInBodyFrame()
    site_body = mj_bodies[int(E.body().index())]
    site_body.add_site(name=EE_SITE, pos=X_BE.translation(), quat=_quat(X_BE))
    site_body.add_site(name=TASK_SITE, pos=X_BE @ np.asarray(arm.p_EP, dtype=float), quat=_quat(X_BE))

    actuator_joints = []
    for a in plant.GetJointActuatorIndices():
        jname = plant.get_joint_actuator(a).joint().name()
        act = spec.add_actuator(name=f"{jname}_motor", target=jname, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        if hasattr(act, "set_to_motor"):  # the spec's defaults are a motor already (older MuJoCo has no setter)
            act.set_to_motor()
        act.gear = [1.0, 0, 0, 0, 0, 0]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
        actuator_joints.append(jname)

    info = MujocoInfo(
        joint_names=tuple(j.name() for j in order),
        drake_position_index=np.array([j.position_start() for j in order], dtype=int),
        drake_velocity_index=np.array([j.velocity_start() for j in order], dtype=int),
        actuator_joints=tuple(actuator_joints),
        armature=np.array([reflected.get(j.name(), 0.0) if armature else 0.0 for j in order]),
        damping=np.array([j.default_damping() for j in order]),
    )
    return spec, info


def mujoco_model(plant: MultibodyPlant, arm, *, timestep: float = 1e-3, armature: bool = True):
    """A compiled MuJoCo model of the arm in the finalized ``plant`` (module docstring).

    Args:
        plant: a finalized ``MultibodyPlant`` holding the arm, e.g. from
            :func:`safl.models.robots.registry.make_robot_plant` or a plant :func:`~safl.models.robots.urdf.load_arm`
            filled.
        arm: the arm's model (``end_effector_frame`` and ``p_EP`` give the task site).
        timestep: the model's integration step [s].
        armature: give each joint its reflected rotor inertia ``rho G^2`` (default).

    Returns:
        ``(model, info)``: the ``mujoco.MjModel`` and the :class:`MujocoInfo` mapping its
        ``qpos``/``qvel`` to Drake's ``q``/``v``.

    Raises:
        ValueError: see :func:`mujoco_spec`.
    """
    spec, info = mujoco_spec(plant, arm, timestep=timestep, armature=armature)
    return spec.compile(), info


def mass_matrix(model, data) -> np.ndarray:
    """The dense ``M(q)`` of ``data`` (after ``mj_forward`` or ``mj_crb``), armature included
    [kg m^2], shape ``(nv, nv)``; ``mj_fullM`` of MuJoCo 4 (``(m, d, dst)``) or 3.x
    (``(m, dst, d.qM)``)."""
    import mujoco

    M = np.zeros((model.nv, model.nv))
    if hasattr(data, "qM"):
        mujoco.mj_fullM(model, M, data.qM)
    else:
        mujoco.mj_fullM(model, data, M)
    return M
