"""The paper's planar arm (Fig. 1) as a Drake ``MultibodyPlant``.

Two model files, both in the world x-z plane (task coordinates ``(x, z)`` = the paper's
horizontal ``x`` and vertical ``y``; gravity is Drake's default ``-z``):

- ``planar_3dof.urdf``: the 3-DOF arm, all joints free (redundant for a 2-D task).
- ``planar_2dof_locked.urdf``: joint 1 welded at 0 rad, as in the Section VI experiment;
  the driven joints are ``joint2`` and ``joint3`` (the paper's ``q_1``, ``q_2``), and the
  end effector at ``q = [0, pi/2]`` is at ``(0.65, 0.25)`` m.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from safl.models.robots.model import PlanarArmModel, RobotSpec
from safl.systems.sim_to_real.config import GEAR_RATIO  # Table I; the model files' drake:gear_ratio

#: Reference parameters of the model files (also the hand-written test oracles' inputs).
LINK_LENGTHS = (0.35, 0.30, 0.25)  # [m]
LINK_MASSES = (1.0, 0.8, 0.5)  # [kg]
VISCOUS_FRICTION = (0.2, 0.2, 0.1)  # [N m s / rad]
ROTOR_INERTIA = 1e-6  # [kg m^2]
REFLECTED_INERTIA = ROTOR_INERTIA * GEAR_RATIO**2  # 0.01 kg m^2
GRAVITY = 9.81  # [m / s^2]
TASK_AXES = (0, 2)  # world x and z


@dataclass(frozen=True)
class PlanarVariant:
    """The data of one planar arm (its registry entry is made from it, at the end of the module):
    model file, driven joints, the links they move [m], the base position [m], the nominal
    configuration [rad] (the end effector at (0.65, 0.25) m for both) and a description."""

    file: str
    joint_names: tuple[str, ...]
    link_lengths: tuple[float, ...]
    base_position: tuple[float, float]
    q0: tuple[float, ...]
    description: str


#: robot.variant -> the planar arm (one row per arm)
_PLANAR = {
    "2dof": PlanarVariant(
        "planar_2dof_locked.urdf",
        ("joint2", "joint3"),
        LINK_LENGTHS[1:],
        (LINK_LENGTHS[0], 0.0),
        (0.0, np.pi / 2),
        "the paper's planar arm (Fig. 1) with joint 1 welded: 2 joints, task (x, z)",
    ),
    "3dof": PlanarVariant(
        "planar_3dof.urdf",
        ("joint1", "joint2", "joint3"),
        LINK_LENGTHS,
        (0.0, 0.0),
        (0.0, 0.0, np.pi / 2),
        "the paper's planar arm (Fig. 1), all 3 joints free: redundant for the task (x, z)",
    ),
}


def model_path(variant: str) -> Path:
    """File path of a planar model variant (``"2dof"`` or ``"3dof"``)."""
    if variant not in _PLANAR:
        raise ValueError(f"robot variant: expected one of the planar arms {', '.join(_PLANAR)}, got {variant!r}")
    return Path(str(resources.files("safl.models.robots").joinpath(_PLANAR[variant].file)))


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
) -> PlanarArmModel:
    """Adds the planar arm ``variant`` to an un-finalized ``plant`` (gravity ``-gravity``
    along world z); ``link_mass_scale`` multiplies every link's mass and inertia
    (model-mismatch fault, :mod:`safl.systems.sim_to_real.faults`) in the plant's default parameters."""
    path = model_path(variant)
    data = _PLANAR[variant]
    if plant.is_finalized():
        raise ValueError("plant: must not be finalized yet (call before plant.Finalize())")
    if not (np.isfinite(link_mass_scale) and link_mass_scale > 0):
        raise ValueError(f"link_mass_scale: must be > 0, got {link_mass_scale}")
    if link_mass_scale == 1.0:
        (instance,) = Parser(plant).AddModels(str(path))
    else:
        (instance,) = Parser(plant).AddModelsFromString(scale_link_inertias(path.read_text(), link_mass_scale), "urdf")
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, -float(gravity)])
    return PlanarArmModel(
        variant=variant,
        model_instance=instance,
        joints=[plant.GetJointByName(nm, instance) for nm in data.joint_names],
        end_effector_frame=plant.GetFrameByName("end_effector", instance),
        p_EP=np.zeros(3),
        task_axes=TASK_AXES,
        link_lengths=tuple(data.link_lengths),
        base_position=np.array(data.base_position, dtype=float),
        q0=np.array(data.q0, dtype=float),
    )


def make_planar_arm_plant(variant: str = "2dof", time_step: float = 0.0) -> tuple[MultibodyPlant, PlanarArmModel]:
    """A finalized stand-alone plant holding only the planar arm (for analysis and tests)."""
    plant = MultibodyPlant(time_step)
    arm = add_planar_arm(plant, variant)
    plant.Finalize()
    return plant, arm


#: the registry entries of the planar arms (registered by :mod:`safl.models.robots.registry`)
SPECS = tuple(
    RobotSpec(
        name=_name,
        build=functools.partial(add_planar_arm, variant=_name),
        q0=_arm.q0,
        task_axes=TASK_AXES,
        description=_arm.description,
        options=("link_mass_scale",),
    )
    for _name, _arm in _PLANAR.items()
)
