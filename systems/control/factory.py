"""Builds the task-space controllers by name, around any ``MultibodyPlant``.

``law`` selects how e, r and the Jacobian are formed (``known``: Sections III-IV);
``controller`` selects the compensator (``afl``: self-adjusting fuzzy, (15)-(18);
``pd``: PD-only baseline ``J^T e + K_r r``). Every controller has the same ports.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable, Sequence

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, Joint
from pydrake.systems.framework import Diagram, LeafSystem
from safl.systems.control.baselines import (
    GAMMA_NN,
    build_afl_fixed,
    build_afl_fixed_fair,
    build_computed_torque,
    build_nn,
)
from safl.systems.control.compensators import NoCompensator, SelfAdjustingFuzzy
from safl.systems.control.config import (
    LAW_CONFIGS,
    AflConfig,
    KinematicAdaptationConfig,
    LawConfig,
    SubtaskConfig,
    validate_afl_config,
    validate_gains,
)
from safl.systems.control.controller import TaskSpaceController
from safl.systems.control.laws import KnownJacobianLaw
from safl.systems.control.peers import (
    build_diffik_idc,
    build_impedance,
    build_impedance_matched,
    build_osc,
    build_osc_matched,
    build_slotine_li,
)
from safl.systems.control.redundant import make_redundant_law
from safl.systems.control.uncertain import make_uncertain_law
from safl.systems.tasks.kinematics import EndEffectorKinematics
from safl.systems.tasks.pose import PoseKinematics


@dataclass
class ControllerOptions:
    """Settings a law or compensator needs beyond :class:`~safl.systems.control.config.AflConfig`.

    Attributes:
        subtask: the redundant law's subtask (60)-(61); ``None``: off.
        kinematic_adaptation: the uncertain law's (43) settings; ``None``: the paper's.
        reference_trajectory: the desired-trajectory system (with ``evaluate(t)``) whose
            signal ranges place the MFs of ``afl-fixed-fair``.
        chi_ranges: those ranges given directly, shape ``(5, m, 2)`` (instead of the trajectory).
        gamma_nn: adaptation gain of the ``nn`` comparison controller.
        posture: ``q_0`` of the peers' null-space posture terms (the run's initial joint
            positions; ``None``: the plant's defaults).
    """

    subtask: SubtaskConfig | None = None
    kinematic_adaptation: KinematicAdaptationConfig | None = None
    reference_trajectory: object | None = None
    chi_ranges: np.ndarray | None = None
    gamma_nn: float = GAMMA_NN
    posture: np.ndarray | None = None


#: law name -> builder(config, kinematics, options) returning a TaskLaw (the one registry of law
#: builders; a scenario's law configuration, :data:`~safl.systems.control.config.LAW_CONFIGS`, reaches its
#: builder through its ``name`` and hands it its options, ``controller_options()``)
LAWS: dict[str, Callable] = {
    "known": lambda config, kin, options: KnownJacobianLaw(config, kin.num_joints, kin.num_task),
    "redundant": make_redundant_law,  # Appendix A, (54)-(62)
    "uncertain": make_uncertain_law,  # Section V, (37), (42), (43)
}


def _afl(config, kin, options):
    validate_afl_config(config, kin.num_joints, kin.num_task)
    return SelfAdjustingFuzzy(config, kin.num_joints, kin.num_task)


def _pd(config, kin, options):
    validate_gains(config, kin.num_joints, kin.num_task)
    return NoCompensator(kin.num_joints)


#: controller name -> builder(config, kinematics, options) returning a Compensator (or, for a
#: model-based reference such as ``computed-torque``, a whole controller LeafSystem with the
#: ports of TaskSpaceController; see systems/control/baselines.py)
CONTROLLERS: dict[str, Callable] = {
    "afl": _afl,
    "pd": _pd,
    "afl-fixed": build_afl_fixed,  # Section VI: fixed MFs, p_c = Delta_c = 1
    "afl-fixed-fair": build_afl_fixed_fair,  # beyond the paper: fixed MFs from the reference ranges
    "nn": build_nn,  # Section VI: one-layer tanh NN, Gamma_nn = 20
    "computed-torque": build_computed_torque,  # model-based reference: M, C, G, F of its plant
    # the field's peers on the controller's nominal plant (systems/control/peers.py, docs/peers.md)
    "osc": build_osc,  # operational-space control, robosuite's defaults
    "osc-matched": build_osc_matched,  # the same, gains matched to the AFL's alpha
    "impedance": build_impedance,  # Cartesian impedance, franka_ros's example defaults
    "impedance-matched": build_impedance_matched,  # the same, K = alpha^2 Lambda(q0)
    "slotine-li": build_slotine_li,  # Slotine & Li's adaptive law, polarization regressor
    "diffik-idc": build_diffik_idc,  # Drake's DifferentialInverseKinematicsIntegrator + InverseDynamicsController
}


def make_task_space_controller(
    plant: MultibodyPlant,
    joints: Sequence[Joint],
    frame_E: Frame,
    *,
    p_EP: Sequence[float] = (0.0, 0.0, 0.0),
    task_axes: Sequence[int] = (0, 2),
    law: str | LawConfig = "known",
    controller: str = "afl",
    config: AflConfig | None = None,
    seed: int = 0,
    options: ControllerOptions | None = None,
    task: str = "position",
    characteristic_length: float = 1.0,
) -> TaskSpaceController:
    """A :class:`TaskSpaceController` for ``plant`` driving ``joints``, tracking point ``P``
    (``p_EP`` in ``frame_E``) in the world coordinates ``task_axes`` (``task="pose"``: the
    position and orientation of the task frame at ``P`` with the axes of ``frame_E``, 6
    coordinates, :mod:`safl.systems.tasks.pose`, with the characteristic length
    ``characteristic_length`` [m]); ``options`` carries
    the settings of the redundant/uncertain laws and the comparison controllers. ``law`` is
    a name of :data:`LAWS` or a scenario's law configuration (``scenario.law``, e.g.
    :class:`~safl.systems.control.config.Redundant`), whose options then replace those of ``options``.

    Raises:
        ValueError: unknown ``law``/``controller`` (the message lists the valid names),
            a joint or frame not in ``plant``, wrong gain shapes or ranges, a non-square
            Jacobian for the known-Jacobian law.
    """
    law_config = law if isinstance(law, tuple(LAW_CONFIGS.values())) else None
    if law_config is not None:
        law = law_config.name
    if not isinstance(law, str) or law not in LAWS:
        raise ValueError(f"law: expected one of {sorted(LAWS)}, got {law!r}")
    if controller not in CONTROLLERS:
        raise ValueError(f"controller: expected one of {sorted(CONTROLLERS)}, got {controller!r}")
    config = AflConfig() if config is None else config
    if not isinstance(config, AflConfig):
        raise TypeError(f"config: expected AflConfig, got {type(config).__name__}")
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed: expected a non-negative integer, got {seed!r}")
    if task == "position":
        kin = EndEffectorKinematics(plant, joints, frame_E, p_EP, task_axes)
    elif task == "pose":  # position and orientation of the task frame (systems/tasks/pose.py); task_axes unused
        kin = PoseKinematics(plant, joints, frame_E, p_EP, characteristic_length)
    else:
        raise ValueError(f"task: expected 'position' or 'pose', got {task!r}")
    options = ControllerOptions() if options is None else options
    if not isinstance(options, ControllerOptions):
        raise TypeError(f"options: expected ControllerOptions, got {type(options).__name__}")
    if law_config is not None:
        options = replace(options, **law_config.controller_options())
    task_law = LAWS[law](config, kin, options)
    compensator = CONTROLLERS[controller](config, kin, options)
    if isinstance(compensator, (LeafSystem, Diagram)):  # a complete controller system (computed-torque, the peers)
        compensator.set_name(f"{controller}_controller")
        return compensator
    system = TaskSpaceController(kin, task_law, compensator, config.K_r, seed=int(seed))
    system.set_name(f"{controller}_{law}_controller")
    return system
