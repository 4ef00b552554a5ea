"""The robot registry, and the paper's planar arm (Fig. 1) as a Drake ``MultibodyPlant``.

Every robot a scenario's ``robot.variant`` can name is one :class:`RobotSpec` entry of
one registry (:func:`register_robot`, :func:`get_robot`, :func:`robot_names`): its
builder ``(plant, **options) -> ArmModel``, its nominal configuration ``q0`` (whose
length is the number ``n`` of driven joints) and its task axes (whose number is ``m``),
known without loading a model file, and a one-line description. The validators, the
simulation and the command line read sizes, names and ``q0`` from it only; adding an arm
is one :func:`register_robot` call (docs/extending.md). The built-in entries: the planar
``2dof`` and ``3dof`` arms here, the spatial ``panda``, ``ur5`` and ``ur5-wrist-locked``
of :mod:`safl.models.arms` (registered when that module is imported, which the registry
does on first use).

The planar arm: two model files, both in the world x-z plane (task coordinates ``(x, z)``
= the paper's horizontal ``x`` and vertical ``y``; gravity is Drake's default ``-z``):

- ``planar_3dof.urdf``: the 3-DOF arm, all joints free (redundant for a 2-D task).
- ``planar_2dof_locked.urdf``: joint 1 welded at 0 rad, as in the Section VI experiment;
  the driven joints are ``joint2`` and ``joint3`` (the paper's ``q_1``, ``q_2``), and the
  end effector at ``q = [0, pi/2]`` is at ``(0.65, 0.25)`` m.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Callable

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


# ------------------------------------------------------------------ what a builder returns
@dataclass(kw_only=True)
class ArmModel:
    """What every robot builder returns (the fields the controllers and the simulation read).

    Attributes:
        variant: the registry name of the robot.
        model_instance: the arm's model instance in the plant.
        joints: the driven revolute joints, base to tip (torque order), ``n`` of them.
        end_effector_frame: frame ``E`` carrying the task point.
        p_EP: the task point in ``E`` [m], shape ``(3,)``.
        task_axes: world axes of the task coordinates, ``m`` of them.
        q0: nominal initial configuration [rad], shape ``(n,)`` (:func:`add_robot` sets the
            registry entry's ``q0``).
        q_lower, q_upper: joint position limits from the model file [rad], shape ``(n,)``
            (empty: :func:`add_robot` reads them from ``joints``).
    """

    variant: str = ""
    model_instance: ModelInstanceIndex
    joints: list[Joint]
    end_effector_frame: Frame
    p_EP: np.ndarray = field(default_factory=lambda: np.zeros(3))
    task_axes: tuple[int, ...]
    q0: np.ndarray = field(default_factory=lambda: np.zeros(0))
    q_lower: np.ndarray = field(default_factory=lambda: np.zeros(0))
    q_upper: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def num_joints(self) -> int:
        """Number of driven joints ``n``."""
        return len(self.joints)

    @property
    def num_task(self) -> int:
        """Number of task coordinates ``m``."""
        return len(self.task_axes)


@dataclass(kw_only=True)
class PlanarArmModel(ArmModel):
    """The planar arm's :class:`ArmModel`, with its kinematic data.

    Attributes:
        link_lengths: lengths of the links moved by ``joints`` [m] (the true Phi_J).
        base_position: task-space position of the first driven joint [m], shape ``(2,)``.
    """

    link_lengths: tuple[float, ...] = ()
    base_position: np.ndarray = field(default_factory=lambda: np.zeros(2))


# ------------------------------------------------------------------ the registry
@dataclass(frozen=True)
class RobotSpec:
    """One robot of the registry (one entry per robot; everything a scenario needs of it).

    Attributes:
        name: the ``robot.variant`` that selects it.
        build: ``build(plant, **options) -> ArmModel``: adds the robot to an un-finalized
            ``plant`` (its actuators, gravity, damping included) and returns its model.
        q0: nominal initial configuration [rad] (an empty ``robot.q0`` starts here); its
            length is the number ``n`` of driven joints.
        task_axes: world axes of the task coordinates (``(0, 2)``: the x-z plane; ``(0, 1, 2)``:
            3-D position); their number is ``m``.
        description: one line saying what the robot is (for listings and documentation).
        options: keyword options ``build`` accepts beyond ``plant`` (e.g. ``link_mass_scale``,
            the model-mismatch fault); :func:`add_robot` refuses the others.
    """

    name: str
    build: Callable[..., ArmModel]
    q0: tuple[float, ...]
    task_axes: tuple[int, ...] = (0, 1, 2)
    description: str = ""
    options: tuple[str, ...] = ()

    @property
    def num_joints(self) -> int:
        """``n``: driven joints."""
        return len(self.q0)

    @property
    def num_task(self) -> int:
        """``m``: task coordinates."""
        return len(self.task_axes)


_REGISTRY: dict[str, RobotSpec] = {}


def register_robot(spec: RobotSpec, *, replace: bool = False) -> RobotSpec:
    """Adds ``spec`` to the registry (``replace``: overwrite an entry of the same name);
    returns it.

    Raises:
        TypeError: ``spec`` is not a :class:`RobotSpec` or its ``build`` is not callable.
        ValueError: an empty name, a name already registered (without ``replace``), an empty
            or non-finite ``q0``, or task axes that are not distinct world axes 0-2.
    """
    if not isinstance(spec, RobotSpec):
        raise TypeError(f"register_robot: expected a RobotSpec, got {type(spec).__name__}")
    if not isinstance(spec.name, str) or not spec.name.strip():
        raise ValueError(f"register_robot: name must be a non-empty string, got {spec.name!r}")
    if not callable(spec.build):
        raise TypeError(f"register_robot: build of {spec.name!r} must be callable, got {type(spec.build).__name__}")
    q0 = np.asarray(spec.q0, dtype=float)
    if q0.ndim != 1 or q0.size == 0 or not np.all(np.isfinite(q0)):
        raise ValueError(f"register_robot: q0 of {spec.name!r} must be non-empty finite angles, got {spec.q0}")
    axes = tuple(spec.task_axes)
    if not axes or len(set(axes)) != len(axes) or not set(axes) <= {0, 1, 2}:
        raise ValueError(f"register_robot: task_axes of {spec.name!r} must be distinct world axes 0-2, got {axes}")
    _builtins()
    return _register(spec, replace)


def _register(spec: RobotSpec, replace: bool = False) -> RobotSpec:
    if spec.name in _REGISTRY and not replace:
        raise ValueError(f"register_robot: {spec.name!r} is already registered (pass replace=True to overwrite)")
    _REGISTRY[spec.name] = spec
    return spec


def unregister_robot(name: str) -> None:
    """Removes the entry ``name`` (e.g. a user's arm at the end of a test); a missing name is
    an error naming the registered ones."""
    get_robot(name)
    del _REGISTRY[name]


def robot_names() -> list[str]:
    """Every registered robot name, in registration order (built-ins first)."""
    _builtins()
    return list(_REGISTRY)


def get_robot(name: str) -> RobotSpec:
    """The registry entry ``name``.

    Raises:
        ValueError: unknown ``name``: one line listing the registered names.
    """
    _builtins()
    spec = _REGISTRY.get(name) if isinstance(name, str) else None
    if spec is None:
        raise ValueError(f"robot.variant: expected one of {', '.join(_REGISTRY)}, got {name!r}")
    return spec


@functools.cache
def _builtins() -> None:
    """Registers the spatial arms of :mod:`safl.models.arms` (once; the planar entries are
    registered at the end of this module)."""
    import safl.models.arms  # noqa: F401  (registers panda, ur5, ur5-wrist-locked)


def robot_variants() -> list[str]:
    """Every valid ``robot.variant`` (the same as :func:`robot_names`)."""
    return robot_names()


def robot_sizes(variant: str) -> tuple[int, int]:
    """``(n, m)``: driven joints and task coordinates of ``variant``, without loading a model.

    Raises:
        ValueError: unknown ``variant`` (the message lists the registered names).
    """
    spec = get_robot(variant)
    return spec.num_joints, spec.num_task


def add_robot(plant: MultibodyPlant, variant: str, **options) -> ArmModel:
    """Adds the registered robot ``variant`` to an un-finalized ``plant`` and returns its
    :class:`ArmModel` (``q0`` set to the entry's, the joint limits read from the joints where
    its builder left them empty). ``options`` go to the builder; an option at its neutral
    value (``link_mass_scale = 1``) is dropped for builders that do not take it.

    Raises:
        ValueError: unknown ``variant``; an option the entry does not take; a model that does
            not match its entry (number of joints, task axes, ``q0`` outside the limits).
        ModuleNotFoundError: a spatial arm without the ``example-robot-data`` package.
    """
    spec = get_robot(variant)
    if options.get("link_mass_scale", 1.0) == 1.0 and "link_mass_scale" not in spec.options:
        options.pop("link_mass_scale", None)
    unknown = sorted(set(options) - set(spec.options))
    if unknown:
        key = unknown[0]
        field_name = "faults.link_mass_scale" if key == "link_mass_scale" else key
        supported = [n for n in robot_names() if key in get_robot(n).options]
        raise ValueError(
            f"{field_name}: supported on {', '.join(supported) or 'no robot'} only, got {options[key]} for "
            f"robot.variant {variant!r}"
        )
    arm = spec.build(plant, **options)
    if not isinstance(arm, ArmModel):
        raise TypeError(f"robot {variant!r}: build must return an ArmModel, got {type(arm).__name__}")
    arm.variant = variant
    if len(arm.joints) != spec.num_joints or tuple(arm.task_axes) != tuple(spec.task_axes):
        raise ValueError(
            f"robot {variant!r}: the built model has {len(arm.joints)} joints and task axes {tuple(arm.task_axes)}, "
            f"its registry entry says {spec.num_joints} (len(q0)) and {tuple(spec.task_axes)}"
        )
    arm.q0 = np.asarray(spec.q0, dtype=float)  # the entry's q0 is the robot's nominal configuration
    if len(arm.q_lower) == 0:
        arm.q_lower = np.array([j.position_lower_limits()[0] for j in arm.joints])
        arm.q_upper = np.array([j.position_upper_limits()[0] for j in arm.joints])
    if not np.all((arm.q0 >= arm.q_lower) & (arm.q0 <= arm.q_upper)):
        raise ValueError(
            f"robot {variant!r}: q0 {arm.q0.tolist()} outside the joint limits "
            f"[{arm.q_lower.tolist()}, {arm.q_upper.tolist()}] [rad]"
        )
    return arm


def make_robot_plant(variant: str, time_step: float = 0.0) -> tuple[MultibodyPlant, ArmModel]:
    """A finalized stand-alone plant holding only the robot ``variant`` (analysis, tests)."""
    plant = MultibodyPlant(time_step)
    arm = add_robot(plant, variant)
    plant.Finalize()
    return plant, arm


# ------------------------------------------------------------------ the planar arm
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
    return Path(str(resources.files("safl.models").joinpath(_PLANAR[variant].file)))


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
    (model-mismatch fault, :mod:`safl.systems.faults`) in the plant's default parameters."""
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


for _name, _arm in _PLANAR.items():
    _register(
        RobotSpec(
            name=_name,
            build=functools.partial(add_planar_arm, variant=_name),
            q0=_arm.q0,
            task_axes=TASK_AXES,
            description=_arm.description,
            options=("link_mass_scale",),
        )
    )
del _name, _arm
