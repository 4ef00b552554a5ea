"""A run's whole diagram: the plant side and the controller side joined, with the sim-to-real
systems, the loggers and the integrals of the figures of merit (:func:`build_closed_loop`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Gain, Integrator, LogVectorOutput, MatrixGain
from safl.models.assembly.controller_side import build_controller_side
from safl.models.assembly.plant_side import build_plant_side
from safl.models.robots.model import ArmModel
from safl.models.scenarios.own_arm import resolve_robot
from safl.models.scenarios.schema import Scenario, engine_rule
from safl.models.scenarios.validation import validate_scenario
from safl.systems.closed_loop import (
    actuation_selector,
    connect_task_sensor,
    connect_task_space_controller,
    connect_with_sensors,
)
from safl.systems.control.controller import TaskSpaceController
from safl.systems.engines.mujoco_plant import MujocoPlant
from safl.systems.monitors.effort import connect_effort_beyond_gravity
from safl.systems.monitors.guard import DivergenceGuard
from safl.systems.sim_to_real.faults import PlantFaults


@dataclass
class ClosedLoop:
    """Handles into a built closed-loop diagram.

    ``quadrature`` is the ``Integrator`` of ``[|e|^2, |tau|^2]``, or ``None`` when the
    sampled controller beside a discrete plant keeps the running integrals itself (its
    ``quadrature`` output: the loop then has no continuous state); read them with
    :meth:`quadrature_values` either way.
    """

    diagram: Diagram
    plant: MultibodyPlant
    arm: ArmModel  # or a SpatialArmModel (models/robots/model.py)
    controller: TaskSpaceController
    trajectory: object
    quadrature: Integrator | None
    loggers: dict = field(default_factory=dict)
    #: sim-to-real systems inserted (encoder, velocity_estimator, torque_saturation, ...)
    sim_to_real: dict = field(default_factory=dict)
    #: the integrator of ``EFFORT_METER_SCALE |tau - g(q)|^2`` (``scenario.effort_beyond_gravity``)
    effort_quadrature: Integrator | None = None
    #: the faults' systems and bodies (``None`` without faults); their values are context
    #: values (:meth:`~safl.systems.sim_to_real.faults.PlantFaults.write`)
    faults: PlantFaults | None = None
    #: the divergence guard inside the diagram (:class:`~safl.systems.monitors.guard.DivergenceGuard`),
    #: in a loop without continuous state (else ``None``: ``simulate`` guards with the simulator's monitor)
    guard: DivergenceGuard | None = None
    #: the :class:`~safl.systems.engines.mujoco_plant.MujocoPlant` that moves the arm (``scenario.engine =
    #: "mujoco"``; :attr:`plant` is then the controller's kinematic model only, not in the diagram),
    #: else ``None`` (:attr:`plant` is simulated)
    engine_plant: MujocoPlant | None = None
    #: the controller's nominal plant (:attr:`plant` itself when the true plant has no fault)
    controller_plant: MultibodyPlant | None = None

    def quadrature_values(self, root_context) -> tuple[float, float]:
        """``(int |e|^2 dt, int |tau|^2 dt)`` [m^2 s, N^2 m^2 s] up to the time of
        ``root_context`` (a context of :attr:`diagram`)."""
        if self.quadrature is None:
            port = self.controller.get_output_port_quadrature()
            v = port.Eval(self.controller.GetMyContextFromRoot(root_context))
        else:
            v = self.quadrature.GetMyContextFromRoot(root_context).get_continuous_state_vector().CopyToVector()
        return float(v[0]), float(v[1])


#: Factor on ``|tau - g(q)|^2`` before its integrator. The integral is small (~5e-3 N^2 m^2 s
#: over the 60 s paper run) and the integrator's error control is absolute for small states,
#: so unscaled it came out 17.5 % off a 1e-7-accuracy run at the scenario's accuracy 1e-3;
#: scaled by 100 it is within 0.4 % (AFL) / 0.9 % (PD) at +6 % / +17 % derivative
#: evaluations (scaled by 1e4: 0.006 % at 2.4x the evaluations).
EFFORT_METER_SCALE = 100.0


class LogSlice:
    """Some rows of a ``VectorLogSink``'s log, with the accessors of one: ``FindLog(context)``
    gives an object with ``num_samples()``, ``sample_times()`` and ``data()`` (shape ``(rows,
    num_samples)``) of the rows ``rows`` (a slice) of ``sink``'s log in ``context``."""

    def __init__(self, sink, rows: slice):
        self.sink, self.rows = sink, rows

    def FindLog(self, context) -> "_RowsOfLog":  # noqa: N802 (Drake's name)
        return _RowsOfLog(self.sink.FindLog(context), self.rows)


class _RowsOfLog:
    def __init__(self, log, rows: slice):
        self._log, self._rows = log, rows

    def num_samples(self) -> int:
        return self._log.num_samples()

    def sample_times(self) -> np.ndarray:
        return self._log.sample_times()

    def data(self) -> np.ndarray:
        return self._log.data()[self._rows]


def build_closed_loop(
    scenario: Scenario,
    *,
    controller_factory: Callable | None = None,
    builder_hook: Callable | None = None,
    log_period_s: float | None = None,
) -> ClosedLoop:
    """Builds plant + controller + trajectory + loggers for ``scenario``.

    ``controller_factory(plant, arm, scenario)`` may replace the default
    :func:`~safl.systems.control.factory.make_task_space_controller` call (it must return a system
    with the same ports). ``builder_hook(builder, plant, scene_graph)`` runs just before
    ``Build()`` (e.g. to add a Meshcat visualizer, :mod:`safl.analysis.views.visualize`).
    ``log_period_s``: the loggers record every integrator step (``None``, default) or
    every ``log_period_s`` seconds.

    The controller side (:func:`~safl.models.assembly.controller_side.build_controller_side`)
    shares the simulated plant when it has no fault (the same model as the nominal one),
    else builds its own nominal plant: the controller never sees the faults. With
    ``scenario.engine = "mujoco"`` the engine rule applies
    (:func:`~safl.models.scenarios.schema.engine_rule`) and the arm is moved by a
    :class:`~safl.systems.engines.mujoco_plant.MujocoPlant` (``ClosedLoop.engine_plant``): the
    Drake plant is still built and finalized (the controller's kinematic model and the source
    of the MuJoCo model) but not added to the diagram; ``plant_state`` logs the MuJoCo state
    and ``builder_hook`` receives ``scene_graph = None``.
    """
    if log_period_s is not None and not (math.isfinite(log_period_s) and log_period_s > 0):
        raise ValueError(f"log_period_s: must be a finite value > 0 s (or None: every step), got {log_period_s}")

    def log(port):
        if log_period_s is None:
            return LogVectorOutput(port, builder)
        return LogVectorOutput(port, builder, publish_period=log_period_s)

    resolve_robot(scenario)  # a URDF robot (models/scenarios/own_arm.py): its registry entry in this process
    scenario = engine_rule(scenario)  # MuJoCo samples a continuous controller at its step
    validate_scenario(scenario)
    builder = DiagramBuilder()
    world = build_plant_side(builder, scenario)
    plant, arm = world.plant, world.arm
    # beside a discrete plant the sampled controller keeps the running integrals (no continuous
    # state left in the loop: the simulator steps from event to event)
    shared = (plant, arm) if world.is_nominal else (None, None)
    side = build_controller_side(
        scenario,
        plant=shared[0],
        arm=shared[1],
        controller_factory=controller_factory,
        quadrature=world.engine_step_s > 0,
    )
    controller, trajectory = side.controller, side.trajectory
    own_quadrature = bool(getattr(controller, "has_quadrature", False))
    builder.AddSystem(controller)
    builder.AddNamedSystem("trajectory", trajectory)
    inserted = {}
    engine_plant = world.add_engine(builder)
    if engine_plant is not None:  # validate_scenario refused the sensors, the faults and the effort meter
        B = builder.AddNamedSystem("actuation_selector", MatrixGain(actuation_selector(plant, arm.joints)))
        builder.Connect(engine_plant.get_output_port_state(), controller.get_input_port_estimated_state())
        builder.Connect(trajectory.get_output_port_desired_trajectory(), controller.get_input_port_desired_trajectory())
        builder.Connect(controller.get_output_port_actuation(), B.get_input_port())
        builder.Connect(B.get_output_port(), engine_plant.get_input_port_actuation())
    elif scenario.sim_to_real.any_sensor():
        inserted = connect_with_sensors(
            builder,
            plant,
            controller,
            trajectory.get_output_port_desired_trajectory(),
            actuation_selector(plant, arm.joints),
            scenario.sim_to_real,
        )
    else:
        connect_task_space_controller(
            builder, plant, controller, trajectory.get_output_port_desired_trajectory(), arm.joints
        )
    if scenario.sim_to_real.task_sensor:
        inserted["task_sensor"] = connect_task_sensor(
            builder, plant, arm, controller, scenario.sim_to_real, scenario.seed
        )
    world.connect_faults(builder)
    guard = None
    if own_quadrature and not scenario.effort_beyond_gravity:  # a loop without continuous state
        guard = builder.AddNamedSystem(
            "divergence_guard", DivergenceGuard(controller.num_task, scenario.max_task_error_m)
        )
        builder.Connect(controller.get_output_port_task_error(), guard.get_input_port_task_error())
    quad = None
    if not own_quadrature:
        quad = builder.AddNamedSystem("quadrature", Integrator(2))  # [int |e|^2, int |tau|^2]
        builder.Connect(controller.get_output_port_squared_norms(), quad.get_input_port())
    loggers = {
        "plant_state": log(world.state_output_port()),
        "tau": log(controller.get_output_port_actuation()),
        "desired": log(trajectory.get_output_port_desired_trajectory()),
    }
    if hasattr(controller, "get_output_port_controller_state"):
        # the sampled controller: two loggers for the five series below (each logged port costs
        # a publish per step, and a Python callback unless it is a state port: benchmarks/README.md)
        m, L = controller.num_task, controller.state_layout
        pair, state = (
            log(controller.get_output_port_task_error_and_position()),
            log(controller.get_output_port_controller_state()),
        )
        loggers.update(
            e=LogSlice(pair, slice(0, m)),
            r=LogSlice(state, L.r),
            x=LogSlice(pair, slice(m, 2 * m)),
            sigma_min=LogSlice(state, slice(L.sigma, L.sigma + 1)),
        )
        if controller.num_estimates:
            loggers["estimates"] = LogSlice(state, L.theta)
    else:
        loggers.update(
            e=log(controller.get_output_port_task_error()),
            r=log(controller.get_output_port_r()),
            x=log(controller.get_output_port_task_position()),
            sigma_min=log(controller.get_output_port_sigma_min()),
        )
        if controller.num_estimates:
            loggers["estimates"] = log(controller.get_output_port_estimates())
    if "torque_saturation" in inserted:  # log the torque applied after the limit; commanded under its own name
        loggers["tau_commanded"] = loggers["tau"]
        loggers["tau"] = log(inserted["torque_saturation"].get_output_port_applied_torque())
    effort_quad = None
    if scenario.effort_beyond_gravity:  # applied torque: after the saturation when there is one
        applied = (
            inserted["torque_saturation"].get_output_port_applied_torque()
            if "torque_saturation" in inserted
            else controller.get_output_port_actuation()
        )
        meter = connect_effort_beyond_gravity(builder, plant, arm.joints, applied)
        gain = builder.AddNamedSystem("effort_meter_scale", Gain(EFFORT_METER_SCALE, 1))
        effort_quad = builder.AddNamedSystem("effort_quadrature", Integrator(1))
        builder.Connect(meter.GetOutputPort("squared_effort_beyond_gravity"), gain.get_input_port())
        builder.Connect(gain.get_output_port(), effort_quad.get_input_port())
    if builder_hook is not None:
        builder_hook(builder, plant, world.scene_graph)
    diagram = builder.Build()
    diagram.set_name(scenario.name)
    return ClosedLoop(
        diagram,
        plant,
        arm,
        controller,
        trajectory,
        quad,
        loggers,
        inserted,
        effort_quad,
        world.faults,
        guard,
        engine_plant,
        side.plant,
    )
