"""Linearization of the closed loop at a point of its trajectory, with Drake's AutoDiff.

The plant + controller of a scenario (the desired trajectory as the diagram's input) is
converted with ``diagram.ToAutoDiffXd()``, and ``FirstOrderTaylorApproximation`` at the
state the closed loop reaches at time ``t`` (simulated with the ``float`` diagram) and the
input ``[x_d(t); xdot_d(t); xddot_d(t)]`` gives ``A = df/dx``. :func:`linearize_closed_loop`
checks it against central finite differences of the ``float`` diagram's time derivatives.

Frozen-time eigenvalues of an adaptive loop are not a stability proof (the loop is
time-varying and nonlinear), but they show its time scales side by side with the gains
that set them (:func:`predicted_modes`):

- the joint-space PD modes: with ``r`` the fast variable, ``M rdot ~ -K_r r`` (11), (15),
  so ``lambda ~ -eig(M(q)^{-1} K_r)`` (the reflected rotor inertia is part of ``M``);
- the task-space modes: ``edot = -alpha e + J r`` (10), so ``lambda ~ -alpha_i``;
- the adaptation modes, orders of magnitude slower; their scale is set by the adaptation
  gains and the leakages ``Gamma k |r|`` of (16)-(18), reported at the linearization point.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import FirstOrderTaylorApproximation, PassThrough
from safl.analysis.runs.simulation import simulate
from safl.models.assembly.controller_side import scenario_controller
from safl.models.robots.planar import add_planar_arm
from safl.models.scenarios.schema import Scenario
from safl.systems.closed_loop import connect_task_space_controller
from safl.systems.control.feedback_gain import gain_matrix
from safl.systems.tasks.trajectories import make_trajectory


@dataclass
class Linearization:
    """The closed loop's linearization at time ``t``.

    Attributes:
        t: the time on the trajectory [s].
        x: the state linearized about ``[q; v; controller estimates]``.
        A: ``df/dx`` from AutoDiffXd, shape ``(N, N)`` [1/s].
        A_fd: the same by central differences of the ``float`` diagram.
        max_rel_diff: ``max |A - A_fd| / max |A|``.
        eigenvalues: of ``A``, sorted by real part (fastest first) [1/s].
        predicted: :func:`predicted_modes` at the point.
    """

    t: float
    x: np.ndarray
    A: np.ndarray
    A_fd: np.ndarray
    max_rel_diff: float
    eigenvalues: np.ndarray
    predicted: list = field(default_factory=list)


def linearization_diagram(scenario: Scenario):
    """``(diagram, plant, controller, arm)``: the scenario's plant and controller with the
    controller's ``desired_trajectory`` as the diagram's only input."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    arm = add_planar_arm(plant, scenario.robot.variant)
    plant.Finalize()
    ctrl = builder.AddSystem(scenario_controller(plant, arm, scenario, make_trajectory(scenario.trajectory)))
    desired = builder.AddSystem(PassThrough(ctrl.get_input_port_desired_trajectory().size()))
    builder.ExportInput(desired.get_input_port(), "desired_trajectory")
    connect_task_space_controller(builder, plant, ctrl, desired.get_output_port(), arm.joints)
    return builder.Build(), plant, ctrl, arm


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


def predicted_modes(scenario: Scenario, plant, joints, context, r: np.ndarray) -> list[dict]:
    """The time scales the gains set at the linearization point (module docstring): one
    dict per predicted mode with ``mode``, ``predicted`` [1/s] and ``set_by``."""
    g = scenario.gains
    vi = [j.velocity_start() for j in joints]
    M = plant.CalcMassMatrix(plant.GetMyContextFromRoot(context))[np.ix_(vi, vi)]
    pd = np.sort(scipy.linalg.eigvals(gain_matrix(g.K_r, len(vi)), M).real)[::-1]
    rn = float(np.linalg.norm(r))
    out = [
        {"mode": f"joint-space PD {k + 1}", "predicted": -float(v), "set_by": "K_r, M(q) (rotor inertia)"}
        for k, v in enumerate(pd)
    ]
    out += [
        {"mode": f"task-space {k + 1}", "predicted": -float(a), "set_by": f"alpha_{k + 1}"}
        for k, a in enumerate(g.alpha)
    ]
    out += [
        {"mode": "leakage of w_hat (16)", "predicted": -g.Gamma_w * g.k_w * rn, "set_by": "Gamma_w k_w |r|"},
        {
            "mode": "leakage of Delta_hat (17)",
            "predicted": -g.Gamma_delta * g.k_delta * rn,
            "set_by": "Gamma_Delta k_Delta |r|",
        },
        {"mode": "leakage of p_hat (18)", "predicted": -g.Gamma_p * g.k_p * rn, "set_by": "Gamma_p k_p |r|"},
    ]
    return out


def linearize_closed_loop(scenario: Scenario, t: float = 5.0) -> Linearization:
    """Linearizes the closed loop of ``scenario`` at the state it reaches at time ``t``
    (``t > 0`` [s]; the continuous, ideal loop: ``sim_to_real`` and ``faults`` off).

    Raises:
        ValueError: ``t`` not a finite time > 0, or a scenario that is sampled or has faults.
        RuntimeError: a system of the diagram does not support AutoDiffXd (the message names it).
    """
    if not (np.isfinite(t) and t > 0):
        raise ValueError(f"t: must be a finite time > 0 s, got {t}")
    for name, cfg in (("sim_to_real", scenario.sim_to_real), ("faults", scenario.faults)):
        if cfg != type(cfg)():
            raise ValueError(
                f"scenario.{name}: the linearization needs the ideal continuous loop (all {name} "
                f"settings at their defaults)"
            )
    sc = copy.deepcopy(scenario)
    sc.duration_s = float(t)
    run = simulate(sc)
    diagram, plant, ctrl, arm = linearization_diagram(sc)
    context = diagram.CreateDefaultContext()
    context.SetTime(float(t))
    pc = plant.GetMyMutableContextFromRoot(context)
    for k, joint in enumerate(arm.joints):
        joint.set_angle(pc, float(run.q[-1, k]))
        joint.set_angular_rate(pc, float(run.v[-1, k]))
    ctrl.GetMyMutableContextFromRoot(context).SetContinuousState(run.estimates[-1])
    desired = np.concatenate(make_trajectory(sc.trajectory).evaluate(float(t)))
    diagram.get_input_port(0).FixValue(context, desired)
    diagram.ToAutoDiffXd()  # raises, naming the system, if one does not support AutoDiffXd
    A = FirstOrderTaylorApproximation(diagram, context).A()
    A_fd = central_differences(diagram, context)
    rel = float(np.max(np.abs(A - A_fd)) / np.max(np.abs(A)))
    eig = np.linalg.eigvals(A)
    r = ctrl.get_output_port_r().Eval(ctrl.GetMyContextFromRoot(context))
    return Linearization(
        t=float(t),
        x=context.get_continuous_state_vector().CopyToVector(),
        A=A,
        A_fd=A_fd,
        max_rel_diff=rel,
        eigenvalues=eig[np.argsort(eig.real)],
        predicted=predicted_modes(sc, plant, arm.joints, context, r),
    )


def mode_table(lin: Linearization, num_slow: int = 4) -> str:
    """Markdown: each predicted mode beside the nearest eigenvalue of ``A``, and the slowest
    ``num_slow`` eigenvalues (the adaptation's time scale)."""
    eig = lin.eigenvalues
    lines = ["| mode | predicted [1/s] | set by | nearest eigenvalue of A [1/s] |", "|---|---|---|---|"]
    for p in lin.predicted:
        near = eig[np.argmin(np.abs(eig - p["predicted"]))]
        lines.append(
            f"| {p['mode']} | {p['predicted']:.4g} | {p['set_by']} | {near.real:.4g}"
            f"{'' if abs(near.imag) < 1e-12 else f' {near.imag:+.3g}j'} |"
        )
    slow = eig[np.argsort(np.abs(eig.real))][:num_slow]
    lines += ["", f"slowest {num_slow} eigenvalues [1/s]: " + ", ".join(f"{v.real:.3g}" for v in slow)]
    return "\n".join(lines)
