"""What a robot builder returns (:class:`ArmModel`, :class:`PlanarArmModel`,
:class:`SpatialArmModel`) and what the registry holds of a robot (:class:`RobotSpec`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from pydrake.multibody.tree import Frame, Joint, ModelInstanceIndex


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


@dataclass(kw_only=True)
class SpatialArmModel(ArmModel):
    """What a spatial-arm builder returns: an :class:`~safl.models.robots.model.ArmModel` (``variant``,
    ``model_instance``, ``joints``, ``end_effector_frame``, ``p_EP``, ``task_axes``, ``q0``,
    ``q_lower``, ``q_upper``) with its drive data.

    Attributes:
        effort_limits: URDF effort limits [N m], shape ``(n,)`` (not enforced by the plant).
        viscous_friction: joint damping set on the plant [N m s/rad], shape ``(n,)``.
        rotor_inertia: actuator rotor inertias [kg m^2], shape ``(n,)``.
        gear_ratio: actuator gear ratios, shape ``(n,)``.
    """

    effort_limits: np.ndarray = field(default_factory=lambda: np.array([]))
    viscous_friction: np.ndarray = field(default_factory=lambda: np.array([]))
    rotor_inertia: np.ndarray = field(default_factory=lambda: np.array([]))
    gear_ratio: np.ndarray = field(default_factory=lambda: np.array([]))

    def reflected_inertia(self) -> np.ndarray:
        """``rho G^2`` per driven joint [kg m^2] (added to the diagonal of ``M``)."""
        return self.rotor_inertia * self.gear_ratio**2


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
