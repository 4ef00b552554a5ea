"""The loaded dynamics against an independent engine: Drake's ``MultibodyPlant`` against
Pinocchio (PyPI ``pin``), which parses the same URDF files itself.

For every shipped arm and for two users' arms that are not presets (the UFactory xArm7 and
the Unitree Z1 of ``example-robot-data``, loaded as shipped by
:func:`safl.models.robots.urdf.load_arm`), at 1 000 random configurations inside the joint
limits:

- the mass matrix: ``|M_drake - M_pin|_F <= 1e-9 |M_drake|_F``;
- the gravity torques: ``|g_drake - g_pin| <= 1e-9 max(|g_drake|, 1 N m)``.

Pinocchio ignores ``<transmission>`` and Drake's rotor-inertia extension, so its
``model.armature`` is set to the reflected rotor inertia ``rho G^2`` that safl gives each
driven joint (the planar files' ``drake:rotor_inertia`` x ``drake:gear_ratio``; the spatial
arms' assumption of ``models/robots/arms.py``). Joints that safl's loaders weld (the Panda's
fingers, the UR5's wrist in the locked variant, the Z1's gripper) are locked at 0 in Pinocchio with
``buildReducedModel`` on the unedited package file, not by the loaders' text edits.
Pinocchio's ``crba`` fills the upper triangle only; the lower is mirrored here. Drake's
``CalcGravityGeneralizedForces`` is the force *on* the system (``-g``); Pinocchio's
``computeGeneralizedGravity`` is ``g`` of ``M qdd + C qd + g = tau``.

Negative controls: Pinocchio without the armature, and with two joints' columns swapped,
must violate the tolerance.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin  # the test extra installs it (PyPI `pin`)
import pytest
from pydrake.multibody.plant import MultibodyPlant
from safl.models.robots.planar import REFLECTED_INERTIA, model_path
from safl.models.robots.registry import make_robot_plant
from safl.models.robots.urdf import load_arm, package_root, resolve_urdf

SAMPLES = 1000
RTOL = 1e-9


def _robots_dir() -> Path:
    return package_root() / "robots"


#: arm -> (URDF for Pinocchio, joints Pinocchio locks at 0 to match the loader's welds)
PIN_SOURCES = {
    "2dof": (lambda: model_path("2dof"), ()),
    "3dof": (lambda: model_path("3dof"), ()),
    "panda": (
        lambda: _robots_dir() / "panda_description/urdf/panda.urdf",
        ("panda_finger_joint1", "panda_finger_joint2"),
    ),
    "ur5": (lambda: _robots_dir() / "ur_description/urdf/ur5_joint_limited_robot.urdf", ()),
    "ur5-wrist-locked": (
        lambda: _robots_dir() / "ur_description/urdf/ur5_joint_limited_robot.urdf",
        ("wrist_1_joint", "wrist_2_joint", "wrist_3_joint"),
    ),
}

#: users' arms (not presets): URDF URL, end-effector link, joints off the chain
USER_ARMS = {
    "xarm7": ("package://example-robot-data/robots/xarm_description/urdf/xarm7.urdf", "link7", ()),
    "z1": ("package://example-robot-data/robots/z1_description/urdf/z1.urdf", "link06", ("jointGripper",)),
}


def _pin_model(urdf: Path, locked: tuple[str, ...]):
    model = pin.buildModelFromUrdf(str(urdf))
    if locked:
        ids = [model.getJointId(name) for name in locked]
        assert all(i < model.njoints for i in ids), f"{urdf.name}: a locked joint is missing"
        model = pin.buildReducedModel(model, ids, pin.neutral(model))
    return model


def _drake_arm(name: str):
    """``(plant, driven joint names, reflected inertia per joint)`` for a shipped arm or a user's arm."""
    if name in USER_ARMS:
        plant = MultibodyPlant(0.0)
        arm = load_arm(plant, USER_ARMS[name][0], USER_ARMS[name][1])  # as shipped: no rotor inertia
        plant.Finalize()
        return plant, [j.name() for j in arm.joints], arm.rotor_inertia
    plant, arm = make_robot_plant(name)
    names = [j.name() for j in arm.joints]
    if hasattr(arm, "reflected_inertia"):
        rho = arm.reflected_inertia()
    else:  # the planar files: drake:rotor_inertia x drake:gear_ratio on every joint
        rho = np.full(len(names), REFLECTED_INERTIA)
    return plant, names, np.asarray(rho, dtype=float)


def _compare(name: str, rng: np.random.Generator, *, armature: bool = True, swap: bool = False):
    """Worst relative differences ``(max |dM|_F / |M|_F, max |dg| / max(|g|, 1))`` over the samples."""
    plant, names, rho = _drake_arm(name)
    if name in USER_ARMS:
        model = _pin_model(resolve_urdf(USER_ARMS[name][0]), USER_ARMS[name][2])
    else:
        urdf, locked = PIN_SOURCES[name]
        model = _pin_model(urdf(), locked)
    assert plant.num_velocities() == model.nv == len(names), (plant.num_velocities(), model.nv, names)
    # Drake position / velocity index of each Pinocchio coordinate (revolute joints: nq = nv = 1)
    perm = []
    for i in range(1, model.njoints):
        assert model.nqs[i] == 1 and model.nvs[i] == 1, f"{name}: joint {model.names[i]} is not 1-DOF"
        perm.append(plant.GetJointByName(model.names[i]).velocity_start())
    perm = np.array(perm)
    if armature:
        arm_by_name = dict(zip(names, rho))
        model.armature = np.array([arm_by_name[model.names[i]] for i in range(1, model.njoints)])
    if swap:
        perm[[0, 1]] = perm[[1, 0]]
    data = model.createData()
    lo = np.clip(model.lowerPositionLimit, -np.pi, np.pi)
    hi = np.clip(model.upperPositionLimit, -np.pi, np.pi)
    ctx = plant.CreateDefaultContext()
    worst_M = worst_g = 0.0
    for _ in range(SAMPLES):
        q_pin = rng.uniform(lo, hi)
        q = np.zeros(plant.num_positions())
        q[perm] = q_pin
        plant.SetPositions(ctx, q)
        M = plant.CalcMassMatrix(ctx)[np.ix_(perm, perm)]
        g = -plant.CalcGravityGeneralizedForces(ctx)[perm]  # Drake: the force on the system
        Mp = pin.crba(model, data, q_pin).copy()
        Mp = np.triu(Mp) + np.triu(Mp, 1).T  # crba fills the upper triangle
        gp = pin.computeGeneralizedGravity(model, data, q_pin)
        worst_M = max(worst_M, np.linalg.norm(M - Mp) / np.linalg.norm(M))
        worst_g = max(worst_g, np.linalg.norm(g - gp) / max(np.linalg.norm(g), 1.0))
    return worst_M, worst_g


@pytest.mark.parametrize("name", [*PIN_SOURCES, *USER_ARMS])
def test_mass_matrix_and_gravity_agree_with_pinocchio(name, rng):
    worst_M, worst_g = _compare(name, rng)
    assert worst_M <= RTOL, f"{name}: |dM|_F / |M|_F = {worst_M:.3g}"
    assert worst_g <= RTOL, f"{name}: |dg| / max(|g|, 1) = {worst_g:.3g}"


@pytest.mark.parametrize("name", ["2dof", "panda"])
def test_negative_controls_are_caught(name, rng):
    """Without the reflected rotor inertia, or with two joints swapped, the check fails."""
    worst_M, _ = _compare(name, rng, armature=False)
    assert worst_M > 1e3 * RTOL
    worst_M, worst_g = _compare(name, rng, swap=True)
    assert max(worst_M, worst_g) > 1e3 * RTOL
