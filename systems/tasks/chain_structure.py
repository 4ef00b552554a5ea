"""The structure of a serial chain read from a ``MultibodyPlant``: the joints on the path world ->
``frame_E``, the check that the driven joints are exactly those, and the constant poses and
axes between them (the input of the regressor of (36) and of the compiled chain kinematics).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, Joint


def path_joints(plant: MultibodyPlant, frame_E: Frame) -> list:
    """Joints from the world to the body of ``frame_E``, base to tip."""
    inbound = {int(plant.get_joint(ji).child_body().index()): plant.get_joint(ji) for ji in plant.GetJointIndices()}
    world = int(plant.world_body().index())
    body = int(frame_E.body().index())
    path = []
    while body != world:
        if body not in inbound:
            raise ValueError(f"frame_E: body '{frame_E.body().name()}' is not connected to the world by joints")
        path.append(inbound[body])
        body = int(inbound[body].parent_body().index())
    return path[::-1]


def check_serial_path(plant: MultibodyPlant, joints: Sequence[Joint], frame_E: Frame) -> None:
    """Raises ``ValueError`` unless ``joints`` are exactly the movable joints on the path
    world -> ``frame_E``, base to tip (a serial chain with every DOF on it driven)."""
    path = path_joints(plant, frame_E)
    movable = [j for j in path if j.num_velocities() > 0]
    if [int(j.index()) for j in movable] != [int(j.index()) for j in joints]:
        raise ValueError(
            f"joints: the driven joints {[j.name() for j in joints]} must be exactly the movable "
            f"joints on the serial path world -> '{frame_E.name()}', base to tip: "
            f"{[j.name() for j in movable]}"
        )


def serial_structure(plant: MultibodyPlant, joints: Sequence[Joint], frame_E: Frame, p_EP, task_axes):
    """Checks the arguments; returns (joints, axes, prismatic, R_WF1, p_WF1, R_c, offsets (n, 3))."""
    if not isinstance(plant, MultibodyPlant) or not plant.is_finalized():
        raise ValueError("plant: need a finalized MultibodyPlant")
    axes_t = tuple(int(a) for a in task_axes)
    if not axes_t or len(set(axes_t)) != len(axes_t) or any(a not in (0, 1, 2) for a in axes_t):
        raise ValueError(f"task_axes: distinct world axes among 0, 1, 2, got {list(task_axes)}")
    p_EP = np.asarray(p_EP, dtype=float).reshape(-1)
    if p_EP.shape != (3,) or not np.all(np.isfinite(p_EP)):
        raise ValueError(f"p_EP: expected 3 finite coordinates [m], got {p_EP}")
    joints = list(joints)
    if not joints:
        raise ValueError("joints: need at least one driven joint")
    for j in joints:
        if j.type_name() not in ("revolute", "prismatic"):
            raise ValueError(
                f"joints: '{j.name()}' is a {j.type_name()} joint; a serial chain needs revolute or prismatic joints"
            )
    check_serial_path(plant, joints, frame_E)
    ctx = plant.CreateDefaultContext()  # the constant poses below do not depend on q
    axes = np.array(
        [
            np.asarray(j.revolute_axis() if j.type_name() == "revolute" else j.translation_axis(), dtype=float)
            for j in joints
        ]
    )
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    prismatic = np.array([j.type_name() == "prismatic" for j in joints])
    X_WF1 = joints[0].frame_on_parent().CalcPoseInWorld(ctx)
    R_c, offsets = [], []
    for k, j in enumerate(joints):
        M = j.frame_on_child()
        if k + 1 < len(joints):
            X_MF = joints[k + 1].frame_on_parent().CalcPose(ctx, M)
            R_c.append(X_MF.rotation().matrix())
            offsets.append(X_MF.translation())
        else:
            offsets.append(frame_E.CalcPose(ctx, M).multiply(p_EP))
    R_c = np.array(R_c).reshape(len(joints) - 1, 3, 3)
    return (joints, axes, prismatic, X_WF1.rotation().matrix(), X_WF1.translation(), R_c, np.array(offsets), axes_t)
