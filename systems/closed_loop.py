"""Wiring a task-space controller into a Drake diagram.

:func:`connect_task_space_controller` wires any safl controller between a
``MultibodyPlant`` and a trajectory source in a user's ``DiagramBuilder``;
:func:`connect_with_sensors` inserts the sim-to-real sensor and actuator models
(:mod:`safl.systems.sim_to_real.sensors`) on the way; :func:`make_sampled` and
:func:`with_measured_task_input` give the controller variants those wirings need. The
whole closed loop of a scenario is built by :func:`safl.models.assembly.closed_loop.build_closed_loop`.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Joint
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import MatrixGain
from safl.systems.control.controller import TaskSpaceController
from safl.systems.control.sampled import SampledStatelessController, SampledTaskSpaceController
from safl.systems.sim_to_real.config import SimToRealConfig
from safl.systems.sim_to_real.sensors import EncoderQuantizer, TaskSpaceSensor, TorqueSaturation, VelocityEstimator


def actuation_selector(plant: MultibodyPlant, joints: Sequence[Joint]) -> np.ndarray:
    """Matrix ``B`` (num_actuated_dofs x n) with ``u_plant = B tau``: torque ``k`` of the
    controller drives the actuator of ``joints[k]``; other actuators get 0."""
    B = np.zeros((plant.num_actuated_dofs(), len(joints)))
    found = set()
    for idx in plant.GetJointActuatorIndices():
        act = plant.get_joint_actuator(idx)
        for k, j in enumerate(joints):
            if act.joint().index() == j.index():
                B[act.input_start(), k] = 1.0
                found.add(k)
    missing = [joints[k].name() for k in range(len(joints)) if k not in found]
    if missing:
        raise ValueError(f"joints: no actuator drives {missing}")
    return B


def connect_task_space_controller(
    builder: DiagramBuilder,
    plant: MultibodyPlant,
    controller: TaskSpaceController,
    trajectory_port,
    joints: Sequence[Joint],
):
    """Connects plant state -> controller -> plant actuation, and ``trajectory_port`` ->
    ``desired_trajectory``. Returns the actuation selector system."""
    B = builder.AddNamedSystem("actuation_selector", MatrixGain(actuation_selector(plant, joints)))
    builder.Connect(plant.get_state_output_port(), controller.get_input_port_estimated_state())
    builder.Connect(trajectory_port, controller.get_input_port_desired_trajectory())
    builder.Connect(controller.get_output_port_actuation(), B.get_input_port())
    builder.Connect(B.get_output_port(), plant.get_actuation_input_port())
    return B


def with_measured_task_input(controller):
    """A copy of ``controller`` (a continuous ``TaskSpaceController``) with the optional
    input port ``measured_task_state`` declared: same kinematics, law, compensator, gains,
    initial estimates and name.

    Raises:
        ValueError: ``controller`` has no law/compensator (e.g. ``computed-torque``).
    """
    if type(controller) is not TaskSpaceController:
        raise ValueError(
            f"sim_to_real.task_sensor: needs a TaskSpaceController (law + compensator); "
            f"controller '{controller.get_name()}' is a {type(controller).__name__}"
        )
    c = TaskSpaceController(
        controller.kinematics,
        controller.law,
        controller.compensator,
        controller.K_r,
        initial_estimates=controller.initial_estimates(),
        measured_task_input=True,
    )
    c.set_name(controller.get_name())
    return c


def connect_task_sensor(builder, plant, arm, controller, config: SimToRealConfig, seed: int = 0) -> TaskSpaceSensor:
    """Adds a :class:`TaskSpaceSensor` on the plant's true state (configured by the
    ``task_sensor_*`` fields, noise seeded by ``(seed, task_sensor_seed)``) and connects it
    to the controller's ``measured_task_state`` input."""
    sensor = builder.AddNamedSystem(
        "task_sensor",
        TaskSpaceSensor(
            plant,
            arm.end_effector_frame,
            arm.p_EP,
            arm.task_axes,
            rate_hz=config.task_sensor_rate_hz,
            noise_std_x=config.task_sensor_noise_x_m,
            noise_std_xdot=config.task_sensor_noise_xdot_mps,
            bias_x=config.task_sensor_bias_m,
            seed=(int(seed), int(config.task_sensor_seed)),
            continuous=config.task_sensor_continuous,
        ),
    )
    builder.Connect(plant.get_state_output_port(), sensor.get_input_port_plant_state())
    builder.Connect(sensor.get_output_port_measured_task_state(), controller.get_input_port_measured_task_state())
    return sensor


def make_sampled(controller, config: SimToRealConfig, *, quadrature: bool = False):
    """The controller to put in the diagram: ``controller`` itself when ``period_s == 0``,
    else its :class:`~safl.systems.control.sampled.SampledTaskSpaceController` twin (or, for a
    controller system without law/compensator such as ``computed-torque``, a
    :class:`~safl.systems.control.sampled.SampledStatelessController`). ``quadrature``: the
    sampled twin keeps the running integrals in its discrete state (its ``quadrature``
    output); ignored for the other two."""
    if config.period_s == 0:
        return controller
    if not (hasattr(controller, "law") and hasattr(controller, "compensator")):
        return SampledStatelessController(controller, period_s=config.period_s, delay_samples=config.delay_samples)

    return SampledTaskSpaceController.from_continuous(
        controller,
        period_s=config.period_s,
        delay_samples=config.delay_samples,
        scheme=config.adaptation_scheme,
        quadrature=quadrature,
    )


def connect_with_sensors(
    builder, plant, controller, trajectory_port, actuation_selector_matrix, config: SimToRealConfig
) -> dict:
    """Wires plant -> [quantizer] -> [velocity estimator] -> controller -> [saturation] ->
    actuation selector -> plant. Returns the inserted systems by name."""
    nq, nv = plant.num_positions(), plant.num_velocities()
    if config.velocity_estimator and nq != nv:
        raise ValueError(f"velocity_estimator: needs nq == nv, the plant has {nq} and {nv}")
    added = {}
    state_port = plant.get_state_output_port()
    if config.encoder:
        enc = builder.AddNamedSystem("encoder", EncoderQuantizer(nq, nv, config.encoder_bits))
        builder.Connect(state_port, enc.get_input_port_state())
        state_port = enc.get_output_port_measured_state()
        added["encoder"] = enc
    if config.velocity_estimator:
        est = builder.AddNamedSystem(
            "velocity_estimator", VelocityEstimator(nq, config.period_s, config.velocity_cutoff_hz)
        )
        builder.Connect(state_port, est.get_input_port_measured_state())
        state_port = est.get_output_port_estimated_state()
        added["velocity_estimator"] = est
    builder.Connect(state_port, controller.get_input_port_estimated_state())
    builder.Connect(trajectory_port, controller.get_input_port_desired_trajectory())
    tau_port = controller.get_output_port_actuation()
    if config.torque_saturation:
        sat = builder.AddNamedSystem(
            "torque_saturation", TorqueSaturation(controller.num_joints, config.torque_limit())
        )
        builder.Connect(tau_port, sat.get_input_port_commanded_torque())
        tau_port = sat.get_output_port_applied_torque()
        added["torque_saturation"] = sat
    B = builder.AddNamedSystem("actuation_selector", MatrixGain(actuation_selector_matrix))
    builder.Connect(tau_port, B.get_input_port())
    builder.Connect(B.get_output_port(), plant.get_actuation_input_port())
    added["actuation_selector"] = B
    return added
