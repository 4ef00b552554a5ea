"""The controller side of a run: what the controller is given, never the true plant's M, C, G, F.

:func:`build_controller_side` makes, from a scenario, the controller's nominal plant (the
arm's model as shipped, with no fault), the controller the scenario names (sampled when
``sim_to_real.period_s > 0``), the desired trajectory placed at the arm's hand at ``q0``,
and the initial state. ``safl simulate`` joins it with the plant side
(:mod:`safl.models.assembly.closed_loop`); ``safl drive`` runs it on its own.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from safl.models.robots.model import ArmModel
from safl.models.robots.registry import add_robot
from safl.models.scenarios.schema import Scenario
from safl.systems.closed_loop import make_sampled, with_measured_task_input
from safl.systems.control.factory import ControllerOptions, make_task_space_controller
from safl.systems.tasks.pose_trajectories import make_pose_trajectory
from safl.systems.tasks.trajectories import make_trajectory


def with_tool_offset(arm: ArmModel, scenario: Scenario) -> ArmModel:
    """``arm`` with ``scenario.robot.tool_offset`` (in ``E`` [m]) added to its task point ``p_EP``
    (unchanged when the offset is empty)."""
    offset = scenario.robot.tool_offset
    if not len(offset):
        return arm
    return dataclasses.replace(arm, p_EP=np.asarray(arm.p_EP, float) + np.asarray(offset, float))


def scenario_arm(plant: MultibodyPlant, scenario: Scenario, link_mass_scale: float = 1.0) -> ArmModel:
    """Adds the scenario's robot to the un-finalized ``plant`` (``link_mass_scale``: the fault
    of the true plant; 1 = nominal) and returns its model with the scenario's tool offset."""
    return with_tool_offset(add_robot(plant, scenario.robot.variant, link_mass_scale=link_mass_scale), scenario)


def initial_state(scenario: Scenario, arm: ArmModel) -> tuple[np.ndarray, np.ndarray]:
    """``(q0, v0)`` of the driven joints [rad], [rad/s]: the scenario's ``robot.q0``/``v0``,
    or the arm's nominal ``q0`` / rest where they are empty."""
    q0 = np.asarray(scenario.robot.q0 if len(scenario.robot.q0) else arm.q0, dtype=float)
    v0 = np.asarray(scenario.robot.v0, dtype=float) if len(scenario.robot.v0) else np.zeros(len(arm.joints))
    return q0, v0


def _context_at(plant: MultibodyPlant, arm: ArmModel, q0: np.ndarray):
    """A default context of ``plant`` with the driven joints at ``q0`` [rad] (the others at their defaults)."""
    ctx = plant.CreateDefaultContext()
    for k, j in enumerate(arm.joints):
        j.set_angle(ctx, q0[k]) if j.type_name() == "revolute" else j.set_translation(ctx, q0[k])
    return ctx


def initial_pose(plant: MultibodyPlant, arm: ArmModel, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(p_WP (3,), R_WE (3, 3))`` of the task frame at the driven joints' ``q0``."""
    ctx = _context_at(plant, arm, q0)
    X_WE = plant.CalcRelativeTransform(ctx, plant.world_frame(), arm.end_effector_frame)
    return X_WE.multiply(np.asarray(arm.p_EP, float).reshape(3)), X_WE.rotation().matrix()


def initial_task_position(plant: MultibodyPlant, arm: ArmModel, q0: np.ndarray) -> np.ndarray:
    """``x(q0)``: the task point in the task coordinates at the driven joints' ``q0`` (the
    other positions at their defaults) [m], shape ``(m,)``."""
    ctx = _context_at(plant, arm, q0)
    p = plant.CalcPointsPositions(
        ctx, arm.end_effector_frame, np.asarray(arm.p_EP, float).reshape(3, 1), plant.world_frame()
    )
    return p[list(arm.task_axes), 0].copy()


def joint_limits(arm: ArmModel) -> tuple[np.ndarray, np.ndarray]:
    """Position limits ``(lower, upper)`` of the driven joints from the model [rad] (inf where none)."""
    return (
        np.array([j.position_lower_limits()[0] for j in arm.joints]),
        np.array([j.position_upper_limits()[0] for j in arm.joints]),
    )


def scenario_trajectory(plant: MultibodyPlant, arm: ArmModel, scenario: Scenario, q0: np.ndarray):
    """The desired-trajectory source of ``scenario`` from the arm at ``q0``: the position path
    (smooth start from ``x(q0)``), or on a pose task (``robot.task: pose``) the
    :class:`~safl.systems.tasks.pose_trajectories.PoseTrajectory` from the hand's pose at ``q0``
    (in floats, one Python call per sample, beside a sampled controller: ``sim_to_real.period_s > 0``)."""
    if scenario.robot.task != "pose":
        return make_trajectory(scenario.trajectory, x_start=initial_task_position(plant, arm, q0))
    p_start, R_start = initial_pose(plant, arm, q0)
    return make_pose_trajectory(scenario.trajectory, p_start, R_start, in_floats=scenario.sim_to_real.period_s > 0)


def scenario_controller(
    plant: MultibodyPlant, arm: ArmModel, scenario: Scenario, reference_trajectory=None, posture=None
):
    """The continuous controller ``scenario`` names for ``arm`` in ``plant`` (its law with the
    law's own options, its compensator, gains and seed); ``reference_trajectory`` places the
    MFs of ``afl-fixed-fair``; ``posture`` (the run's ``q0``) is the peers' null-space posture."""
    return make_task_space_controller(
        plant,
        arm.joints,
        arm.end_effector_frame,
        p_EP=arm.p_EP,
        task_axes=arm.task_axes,
        law=scenario.law,
        controller=scenario.controller,
        config=scenario.gains,
        seed=scenario.seed,
        options=ControllerOptions(reference_trajectory=reference_trajectory, posture=posture),
        task=scenario.robot.task,
        characteristic_length=scenario.robot.characteristic_length_m,
    )


@dataclass
class ControllerSide:
    """What the controller of a run is made of (:func:`build_controller_side`).

    Attributes:
        plant: the controller's nominal plant (finalized); the controller takes ``x``,
            ``xdot`` and ``J`` from it at the measured state (and computed torque its model).
        arm: the arm in :attr:`plant` (driven joints, task frame, limits).
        controller: the controller system (sampled when ``sim_to_real.period_s > 0``), with
            the ports of :class:`~safl.systems.control.controller.TaskSpaceController`.
        trajectory: the desired-trajectory source, placed from the hand at :attr:`q0`.
        q0, v0: the initial state of the driven joints [rad], [rad/s].
        max_task_error_m: the guard's limit on ``|e|`` [m].
        scenario: the scenario it was built from.
    """

    plant: MultibodyPlant
    arm: ArmModel
    controller: object
    trajectory: object
    q0: np.ndarray
    v0: np.ndarray
    max_task_error_m: float
    scenario: Scenario

    @property
    def min_sigma_J(self) -> float:
        """The singularity guard on ``sigma_min(J)`` [m/rad] (``gains.min_sigma_J``)."""
        return float(self.scenario.gains.min_sigma_J)

    def trajectory_at(self, q: np.ndarray):
        """The scenario's desired trajectory placed from the hand at the driven joints' ``q``
        [rad]: the position path with its smooth start there, or on a pose task the pose path
        from the hand's pose there (the drive starts it from the first measured state)."""
        return scenario_trajectory(self.plant, self.arm, self.scenario, np.asarray(q, float))


def build_controller_side(
    scenario: Scenario,
    *,
    plant: MultibodyPlant | None = None,
    arm: ArmModel | None = None,
    controller_factory: Callable | None = None,
    quadrature: bool = False,
) -> ControllerSide:
    """The controller side of ``scenario`` (module docstring).

    Args:
        scenario: a validated scenario.
        plant, arm: a finalized plant holding the nominal arm to take the kinematics from
            (``safl simulate`` passes the simulated plant when it has no fault: the same
            model); default: a new plant (``MultibodyPlant(0)``) with the nominal arm.
        controller_factory: ``controller_factory(plant, arm, scenario)`` replaces the
            scenario's controller (a system with the same ports).
        quadrature: the sampled controller keeps the running integrals of ``|e|^2`` and
            ``|tau|^2`` (beside a discrete plant: the loop then has no continuous state).
    """
    if (plant is None) != (arm is None):
        raise ValueError("build_controller_side: give both plant and arm, or neither")
    if plant is None:
        plant = MultibodyPlant(0.0)
        arm = scenario_arm(plant, scenario)
        plant.Finalize()
    q0, v0 = initial_state(scenario, arm)
    trajectory = scenario_trajectory(plant, arm, scenario, q0)
    if controller_factory is None:
        controller = scenario_controller(plant, arm, scenario, trajectory, q0)
    else:
        controller = controller_factory(plant, arm, scenario)
    if scenario.sim_to_real.task_sensor:  # x, xdot from the external sensor (declares the input port)
        controller = with_measured_task_input(controller)
    # itself unless sim_to_real.period_s > 0
    controller = make_sampled(controller, scenario.sim_to_real, quadrature=quadrature)
    return ControllerSide(plant, arm, controller, trajectory, q0, v0, float(scenario.max_task_error_m), scenario)
