"""The plant side of a run: the true arm the controller acts on.

:func:`build_plant_side` adds to a ``DiagramBuilder`` the scenario's plant -- Drake's
``MultibodyPlant`` (continuous, or discrete at ``robot.time_step``) with the scenario's
faults (scaled link masses, a payload, friction), or, with ``engine: mujoco``, a Drake plant
kept out of the diagram as the source of the MuJoCo model that moves the arm. The faults'
systems and the engine are added by :meth:`PlantSide.connect_faults` and
:meth:`PlantSide.add_engine` when the caller's diagram is ready for them (the order in which
systems enter a diagram orders its state vector, and with it the integrator's arithmetic).
"""

from __future__ import annotations

from dataclasses import dataclass

from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import DiagramBuilder
from safl.models.assembly.controller_side import scenario_arm
from safl.models.robots.model import ArmModel
from safl.models.robots.registry import get_robot
from safl.models.scenarios.schema import Scenario, engine_step_s
from safl.systems.engines.mujoco_plant import MujocoPlant
from safl.systems.sim_to_real.faults import PlantFaults


@dataclass
class PlantSide:
    """The true plant of a run (:func:`build_plant_side`).

    Attributes:
        plant: the Drake plant (finalized): simulated, or with ``engine: mujoco`` the source
            of the MuJoCo model (not in the diagram).
        scene_graph: its ``SceneGraph`` (``None`` without one).
        arm: the arm in :attr:`plant`.
        faults: the faults' systems and bodies (``None`` without faults).
        engine: ``"drake"`` or ``"mujoco"``.
        engine_step_s: the plant's step [s] (0: continuous).
        engine_plant: the :class:`~safl.systems.engines.mujoco_plant.MujocoPlant` once
            :meth:`add_engine` added it (MuJoCo only).
    """

    plant: MultibodyPlant
    scene_graph: object
    arm: ArmModel
    faults: PlantFaults | None
    engine: str
    engine_step_s: float
    engine_plant: MujocoPlant | None = None

    @property
    def is_nominal(self) -> bool:
        """Whether the plant is the arm as shipped (no fault): the controller may share it."""
        return self.faults is None

    def connect_faults(self, builder: DiagramBuilder) -> None:
        """Adds and connects the faults' systems (friction, a payload's pick-up), if any."""
        if self.faults is not None:
            self.faults.connect(builder, self.plant, self.arm)

    def add_engine(self, builder: DiagramBuilder) -> MujocoPlant | None:
        """With ``engine: mujoco``: adds the MuJoCo system (named ``mujoco_plant``) and returns it."""
        if self.engine != "mujoco":
            return None
        self.engine_plant = builder.AddNamedSystem(
            "mujoco_plant", MujocoPlant.from_plant(self.plant, self.arm, timestep=self.engine_step_s)
        )
        return self.engine_plant

    def state_output_port(self):
        """The port of the arm's ``[q; v]`` (Drake's order): the plant's or the MuJoCo system's."""
        if self.engine_plant is not None:
            return self.engine_plant.get_output_port_state()
        return self.plant.get_state_output_port()


def build_plant_side(
    builder: DiagramBuilder, scenario: Scenario, *, time_step: float | None = None, scene_graph: bool = True
) -> PlantSide:
    """Adds the scenario's true plant to ``builder`` and finalizes it (module docstring).

    Args:
        builder: the diagram's builder.
        scenario: a validated scenario.
        time_step: the plant's step [s] (default: the engine's, :func:`engine_step_s`).
        scene_graph: add a ``SceneGraph`` beside a Drake plant (the viewers need it).
    """
    step = engine_step_s(scenario) if time_step is None else float(time_step)
    if scenario.engine == "mujoco":  # the source of the MuJoCo model and its kinematics, not simulated
        plant, sg = MultibodyPlant(step), None
    elif scene_graph:
        plant, sg = AddMultibodyPlantSceneGraph(builder, time_step=step)
    else:
        plant, sg = builder.AddSystem(MultibodyPlant(step)), None
    # the planar arms scale their file's masses; an arm loaded as shipped gets them in the context
    in_file = "link_mass_scale" in get_robot(scenario.robot.variant).options
    scale = scenario.faults.link_mass_scale
    arm = scenario_arm(plant, scenario, link_mass_scale=scale if in_file else 1.0)
    faults = PlantFaults(scenario.faults, None if in_file else 1.0) if scenario.faults.any() else None
    if faults is not None:
        faults.add_bodies(plant, arm)
    plant.Finalize()
    return PlantSide(plant, sg, arm, faults, scenario.engine, step)
