"""Using the safl controller in your own Drake diagram (the README's example, complete).

Builds plant + task-space AFL controller + the paper's trajectory in a plain
``DiagramBuilder``, starts the arm at ``q0 = [0, pi/2]`` (the default ``q = 0`` puts the
2-DOF arm's elbow straight: ``sigma_min(J) = 0``, a singular Jacobian the controller
refuses), simulates 5 s with Drake's ``Simulator`` and reads the controller's
``actuation`` (joint torque) and ``task_error`` output ports.

Run: ``python examples/embed_controller.py [--duration 5]``.
"""

from __future__ import annotations

import argparse

import numpy as np
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput
from safl.models.robots.planar import add_planar_arm
from safl.systems.closed_loop import connect_task_space_controller
from safl.systems.control.config import AflConfig
from safl.systems.control.factory import make_task_space_controller
from safl.systems.tasks.trajectories import PaperTrajectory


def build_diagram(q0=(0.0, np.pi / 2)):
    """Returns ``(diagram, plant, controller, loggers)``; the default context starts at ``q0``."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    arm = add_planar_arm(plant, "2dof")  # or your own model
    for joint, q in zip(arm.joints, q0):  # q = 0 is singular for this arm
        joint.set_default_angle(q)
    plant.Finalize()
    ctrl = builder.AddSystem(
        make_task_space_controller(
            plant,
            arm.joints,
            arm.end_effector_frame,
            task_axes=(0, 2),
            law="known",
            controller="afl",
            config=AflConfig(),
            seed=0,
        )
    )
    traj = builder.AddSystem(PaperTrajectory())
    connect_task_space_controller(builder, plant, ctrl, traj.get_output_port_desired_trajectory(), arm.joints)
    loggers = {
        "tau": LogVectorOutput(ctrl.get_output_port_actuation(), builder),
        "e": LogVectorOutput(ctrl.get_output_port_task_error(), builder),
    }
    diagram = builder.Build()
    return diagram, plant, ctrl, loggers


def run(duration: float = 5.0) -> dict:
    """Simulates ``duration`` s [> 0]; returns the final torque and error read from the
    ports and the logged peaks."""
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration: must be a finite value > 0 s, got {duration}")
    diagram, plant, ctrl, loggers = build_diagram()
    simulator = Simulator(diagram)
    # the closed loop is stiff (rotor inertia, K_r): an implicit integrator, as safl's scenarios use
    ApplySimulatorConfig(SimulatorConfig(integration_scheme="radau3", accuracy=1e-3, max_step_size=0.5), simulator)
    simulator.AdvanceTo(duration)
    context = simulator.get_context()
    cc = ctrl.GetMyContextFromRoot(context)
    tau = ctrl.get_output_port_actuation().Eval(cc)
    e = ctrl.get_output_port_task_error().Eval(cc)
    e_log = loggers["e"].FindLog(context).data()
    tau_log = loggers["tau"].FindLog(context).data()
    return {
        "t": context.get_time(),
        "tau": np.array(tau),
        "e": np.array(e),
        "max_abs_e": float(np.max(np.linalg.norm(e_log, axis=0))),
        "max_abs_tau": float(np.max(np.abs(tau_log))),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=5.0, help="simulated time [s] (default 5)")
    out = run(parser.parse_args(argv).duration)
    print(f"t = {out['t']:g} s")
    print(f"tau (actuation port) = {out['tau']} N m   (max |tau_i| over the run {out['max_abs_tau']:.3g} N m)")
    print(f"e (task_error port)  = {out['e']} m   (max |e| over the run {out['max_abs_e']:.3g} m)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
