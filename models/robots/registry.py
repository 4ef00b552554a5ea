"""The robot registry: every robot a scenario can name.

Every robot a scenario's ``robot.variant`` can name is one :class:`RobotSpec` entry of
one registry (:func:`register_robot`, :func:`get_robot`, :func:`robot_names`): its
builder ``(plant, **options) -> ArmModel``, its nominal configuration ``q0`` (whose
length is the number ``n`` of driven joints) and its task axes (whose number is ``m``),
known without loading a model file, and a one-line description. The validators, the
simulation and the command line read sizes, names and ``q0`` from it only; adding an arm
is one :func:`register_robot` call (docs/extending.md). The built-in entries: the planar
``2dof`` and ``3dof`` arms of :mod:`safl.models.robots.planar`, the spatial ``panda``, ``ur5`` and ``ur5-wrist-locked``
of :mod:`safl.models.robots.arms` (registered on first use).
"""

from __future__ import annotations

import functools

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from safl.models.robots import arms, planar
from safl.models.robots.model import ArmModel, RobotSpec

# ------------------------------------------------------------------ the registry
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
    """Registers the spatial arms of :mod:`safl.models.robots.arms` (once; the planar entries are
    registered at the end of this module)."""
    for spec in arms.SPECS:
        _register(spec)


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


for _spec in planar.SPECS:
    _register(_spec)
del _spec
