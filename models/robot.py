"""Loaders for the paper's planar arm (Fig. 1) as a Drake ``MultibodyPlant``.

Two model files, both in the world x-z plane (task coordinates ``(x, z)`` = the paper's
horizontal ``x`` and vertical ``y``; gravity is Drake's default ``-z``):

- ``planar_3dof.urdf``: the 3-DOF arm, all joints free (redundant for a 2-D task).
- ``planar_2dof_locked.urdf``: joint 1 welded at 0 rad, as in the Section VI experiment;
  the driven joints are ``joint2`` and ``joint3`` (the paper's ``q_1``, ``q_2``), and the
  end effector at ``q = [0, pi/2]`` is at ``(0.65, 0.25)`` m.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, Joint, ModelInstanceIndex
from safl.systems.config import GEAR_RATIO  # Table I; the model files' drake:gear_ratio

#: Reference parameters of the model files (also the hand-written test oracles' inputs).
LINK_LENGTHS = (0.35, 0.30, 0.25)  # [m]
LINK_MASSES = (1.0, 0.8, 0.5)  # [kg]
VISCOUS_FRICTION = (0.2, 0.2, 0.1)  # [N m s / rad]
ROTOR_INERTIA = 1e-6  # [kg m^2]
REFLECTED_INERTIA = ROTOR_INERTIA * GEAR_RATIO**2  # 0.01 kg m^2
GRAVITY = 9.81  # [m / s^2]
TASK_AXES = (0, 2)  # world x and z

#: robot.variant of a scenario -> model file of the planar arm
VARIANTS = {"2dof": "planar_2dof_locked.urdf", "3dof": "planar_3dof.urdf"}
#: nominal initial configuration of each planar variant [rad] (end effector at (0.65, 0.25) m)
PLANAR_Q0 = {"2dof": (0.0, np.pi / 2), "3dof": (0.0, 0.0, np.pi / 2)}


@dataclass
class ArmModel:
    """What a loader returns.

    Attributes:
        model_instance: the arm's model instance in the plant.
        joints: the driven revolute joints, in torque order.
        end_effector_frame: frame ``E`` at the tip of the last link.
        p_EP: the task point in ``E`` (its origin) [m].
        task_axes: world axes of the task coordinates.
        link_lengths: lengths of the links moved by ``joints`` [m] (the true Phi_J).
        base_position: task-space position of the first driven joint [m].
        q0: nominal initial configuration [rad], shape ``(n,)`` (:data:`PLANAR_Q0`).
    """

    model_instance: ModelInstanceIndex
    joints: list[Joint]
    end_effector_frame: Frame
    p_EP: np.ndarray
    task_axes: tuple[int, int]
    link_lengths: tuple[float, ...]
    base_position: np.ndarray
    q0: np.ndarray = field(default_factory=lambda: np.zeros(0))


def model_path(variant: str) -> Path:
    """File path of a model variant (``"2dof"`` or ``"3dof"``)."""
    if variant not in VARIANTS:
        raise ValueError(f"robot variant: expected one of {sorted(VARIANTS)}, got {variant!r}")
    return Path(str(resources.files("safl.models").joinpath(VARIANTS[variant])))


def scale_link_inertias(urdf: str, scale: float) -> str:
    """The URDF text ``urdf`` with every link's mass and rotational inertia times ``scale``
    (centres of mass unchanged: a denser link of the same shape)."""
    import xml.etree.ElementTree as ET

    ET.register_namespace("drake", "http://drake.mit.edu")  # keeps `drake:rotor_inertia` spelt so
    root = ET.fromstring(urdf)
    for inertial in root.iter("inertial"):
        mass = inertial.find("mass")
        mass.set("value", repr(scale * float(mass.get("value"))))
        inertia = inertial.find("inertia")
        for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
            inertia.set(key, repr(scale * float(inertia.get(key, "0"))))
    return ET.tostring(root, encoding="unicode")


def add_planar_arm(
    plant: MultibodyPlant, variant: str = "2dof", gravity: float = GRAVITY, link_mass_scale: float = 1.0
) -> ArmModel:
    """Adds the arm to an un-finalized ``plant`` (gravity ``-gravity`` along world z);
    ``link_mass_scale`` multiplies every link's mass and inertia (model-mismatch fault,
    :mod:`safl.systems.faults`) in the plant's default parameters."""
    path = model_path(variant)
    if plant.is_finalized():
        raise ValueError("plant: must not be finalized yet (call before plant.Finalize())")
    if not (np.isfinite(link_mass_scale) and link_mass_scale > 0):
        raise ValueError(f"link_mass_scale: must be > 0, got {link_mass_scale}")
    if link_mass_scale == 1.0:
        (instance,) = Parser(plant).AddModels(str(path))
    else:
        (instance,) = Parser(plant).AddModelsFromString(scale_link_inertias(path.read_text(), link_mass_scale), "urdf")
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, -float(gravity)])
    names = ["joint2", "joint3"] if variant == "2dof" else ["joint1", "joint2", "joint3"]
    joints = [plant.GetJointByName(nm, instance) for nm in names]
    lengths = LINK_LENGTHS[1:] if variant == "2dof" else LINK_LENGTHS
    base = np.array([LINK_LENGTHS[0], 0.0]) if variant == "2dof" else np.zeros(2)
    return ArmModel(
        model_instance=instance,
        joints=joints,
        end_effector_frame=plant.GetFrameByName("end_effector", instance),
        p_EP=np.zeros(3),
        task_axes=TASK_AXES,
        link_lengths=tuple(lengths),
        base_position=base,
        q0=np.array(PLANAR_Q0[variant], dtype=float),
    )


def make_planar_arm_plant(variant: str = "2dof", time_step: float = 0.0) -> tuple[MultibodyPlant, ArmModel]:
    """A finalized stand-alone plant holding only the arm (for analysis and tests)."""
    plant = MultibodyPlant(time_step)
    arm = add_planar_arm(plant, variant)
    plant.Finalize()
    return plant, arm


# ------------------------------------------------------------------ every robot variant
def _spatial_arms() -> dict:
    from safl.models.arms import ARMS  # the spatial arms of example-robot-data (models/arms.py)

    return ARMS


def robot_variants() -> list[str]:
    """Every valid ``robot.variant``: the planar :data:`VARIANTS` and the spatial
    :data:`safl.models.arms.ARMS` (the one registry of robot names)."""
    return list(VARIANTS) + list(_spatial_arms())


def robot_sizes(variant: str) -> tuple[int, int]:
    """``(n, m)``: driven joints and task coordinates of ``variant``, without loading a model.

    Raises:
        ValueError: unknown ``variant`` (the message lists the valid names).
    """
    if variant in VARIANTS:
        return len(PLANAR_Q0[variant]), len(TASK_AXES)
    from safl.models.arms import ARM_SIZES

    if variant in ARM_SIZES:
        return ARM_SIZES[variant]
    raise ValueError(f"robot.variant: expected one of {robot_variants()}, got {variant!r}")


def add_robot(plant: MultibodyPlant, variant: str, link_mass_scale: float = 1.0):
    """Adds the robot ``variant`` (any name of :func:`robot_variants`) to an un-finalized
    ``plant``; returns its :class:`ArmModel` (planar) or
    :class:`~safl.models.arms.SpatialArmModel` (both have ``joints``,
    ``end_effector_frame``, ``p_EP``, ``task_axes`` and ``q0``). ``link_mass_scale``
    (the model-mismatch fault) is supported on the planar arms only.

    Raises:
        ValueError: unknown ``variant``; ``link_mass_scale != 1`` on a spatial arm.
        ModuleNotFoundError: a spatial arm without the ``example-robot-data`` package.
    """
    if variant in VARIANTS:
        return add_planar_arm(plant, variant, link_mass_scale=link_mass_scale)
    arms = _spatial_arms()
    if variant not in arms:
        raise ValueError(f"robot.variant: expected one of {robot_variants()}, got {variant!r}")
    if link_mass_scale != 1.0:
        raise ValueError(
            f"faults.link_mass_scale: supported on the planar arms {list(VARIANTS)} only, got "
            f"{link_mass_scale} for robot.variant {variant!r}"
        )
    return arms[variant](plant)


def make_robot_plant(variant: str, time_step: float = 0.0):
    """A finalized stand-alone plant holding only the robot ``variant`` (analysis, tests)."""
    plant = MultibodyPlant(time_step)
    arm = add_robot(plant, variant)
    plant.Finalize()
    return plant, arm
