"""Linearizing the closed loop at a point of the paper trajectory with Drake's AutoDiff.

The plant + controller diagram (the desired trajectory as its input) is converted with
``diagram.ToAutoDiffXd()``; ``FirstOrderTaylorApproximation`` at the state reached at time
``t`` (simulated with the ``float`` diagram of :mod:`embed_controller`) and the input
``x_d(t), xdot_d(t), xddot_d(t)`` gives ``A = df/dx``. It is checked against central
finite differences of the ``float`` diagram's time derivatives, and its eigenvalues are
printed: the fast plant/PD modes (set by ``K_r``, ``alpha`` and the rotor inertia) and the
slow adaptation modes (set by the adaptation gains and leakages).

Run: ``python examples/linearize.py [--time 5]``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import FirstOrderTaylorApproximation

from safl.models.robot import add_planar_arm
from safl.systems.closed_loop import connect_task_space_controller
from safl.systems.config import AflConfig
from safl.systems.factory import make_task_space_controller
from safl.systems.trajectories import PaperTrajectory

sys.path.insert(0, str(Path(__file__).resolve().parent))
from embed_controller import build_diagram  # noqa: E402


def closed_loop_state_at(t: float) -> np.ndarray:
    """The root continuous state of the float closed loop after ``t`` s (from q0 = [0, pi/2])."""
    diagram, plant, ctrl, _ = build_diagram()
    sim = Simulator(diagram)
    ApplySimulatorConfig(SimulatorConfig(integration_scheme="radau3", accuracy=1e-3, max_step_size=0.5), sim)
    sim.AdvanceTo(t)
    pc = plant.GetMyContextFromRoot(sim.get_context())
    cc = ctrl.GetMyContextFromRoot(sim.get_context())
    return np.concatenate([plant.GetPositionsAndVelocities(pc), cc.get_continuous_state_vector().CopyToVector()])


def linearization_diagram():
    """``(diagram, plant, controller)``: plant and controller, ``desired_trajectory`` the input."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    arm = add_planar_arm(plant, "2dof")
    plant.Finalize()
    ctrl = builder.AddSystem(make_task_space_controller(
        plant, arm.joints, arm.end_effector_frame, task_axes=(0, 2),
        law="known", controller="afl", config=AflConfig(), seed=0))
    from pydrake.systems.primitives import PassThrough

    desired = builder.AddSystem(PassThrough(ctrl.get_input_port_desired_trajectory().size()))
    builder.ExportInput(desired.get_input_port(), "desired_trajectory")
    connect_task_space_controller(builder, plant, ctrl, desired.get_output_port(), arm.joints)
    return builder.Build(), plant, ctrl


def central_differences(diagram, context, h: float = 1e-6) -> np.ndarray:
    """``df/dx`` of ``diagram``'s time derivatives at ``context`` by central differences
    (step ``h * max(1, |x_i|)``)."""
    x0 = context.get_continuous_state_vector().CopyToVector()
    A = np.empty((len(x0), len(x0)))
    work = context.Clone()
    for i in range(len(x0)):
        step = h * max(1.0, abs(x0[i]))
        cols = []
        for sgn in (1.0, -1.0):
            x = x0.copy()
            x[i] += sgn * step
            work.SetContinuousState(x)
            cols.append(diagram.EvalTimeDerivatives(work).CopyToVector())
        A[:, i] = (cols[0] - cols[1]) / (2 * step)
    return A


def linearize(t: float = 5.0) -> dict:
    """Linearizes at the closed loop's state at time ``t`` [s, >= 0]. Returns ``A`` (AutoDiff),
    ``A_fd`` (central differences), their max relative difference and the eigenvalues."""
    if not (np.isfinite(t) and t >= 0):
        raise ValueError(f"t: must be a finite time >= 0 s, got {t}")
    diagram, plant, ctrl = linearization_diagram()
    context = diagram.CreateDefaultContext()
    context.SetTime(t)
    context.SetContinuousState(closed_loop_state_at(t))
    x_d = PaperTrajectory()
    desired = np.concatenate(x_d.evaluate(t))
    diagram.get_input_port(0).FixValue(context, desired)
    diagram.ToAutoDiffXd()  # raises if a system does not support AutoDiffXd
    taylor = FirstOrderTaylorApproximation(diagram, context)
    A = taylor.A()
    A_fd = central_differences(diagram, context)
    rel = float(np.max(np.abs(A - A_fd)) / np.max(np.abs(A)))
    eig = np.linalg.eigvals(A)
    return {"A": A, "A_fd": A_fd, "max_rel_diff": rel, "eigenvalues": eig[np.argsort(eig.real)]}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--time", type=float, default=5.0, help="time on the trajectory [s] (default 5)")
    out = linearize(parser.parse_args(argv).time)
    eig = out["eigenvalues"]
    print(f"A: {out['A'].shape}, AutoDiff vs central differences: max rel diff {out['max_rel_diff']:.2e}")
    print("fastest modes [1/s]:", np.array2string(eig[:4], precision=4))
    print("slowest modes [1/s]:", np.array2string(eig[-4:], precision=4))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
