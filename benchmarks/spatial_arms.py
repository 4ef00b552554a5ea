"""Prototype: the task-space controllers on the spatial arms of ``safl.models.robots.arms`` tracking a
3-D circle entered through a smooth start; AFL against PD-only. Prints, per run, the largest
task error after the transient, the smallest joint-limit margin and the real-time factor.

Usage::

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/spatial_arms.py [--arms panda ur5 ur5-wrist-locked]
        [--duration 4] [--scheme runge_kutta3] [--accuracy 1e-3] [--k-r-rule inertia]

Set-up of every run (fixed before any comparison): a circle of radius 5 cm at 0.5 rad/s in the
world y-z plane whose start point is 5 cm (along +y) from the hand at ``q0``; the hand is
blended onto it over ``T_blend = 1 s`` (``SmoothStart``); task = 3-D position of the arm's
task point. The error is measured after ``t_transient = 2 s``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput
from safl.models.robots.registry import add_robot
from safl.systems.closed_loop import connect_task_space_controller
from safl.systems.control.config import AflConfig, KinematicAdaptationConfig, SubtaskConfig
from safl.systems.control.factory import ControllerOptions, make_task_space_controller
from safl.systems.tasks.trajectories import PlaneCircleTrajectory, SmoothStart

RADIUS, RATE, T_BLEND, T_TRANSIENT = 0.05, 0.5, 1.0, 2.0
ALPHA = 8.0  # [1/s], the paper's first-axis value, on all three task axes
RULES = 3  # Lambda per input
OMEGA_R = 4 * ALPHA  # [1/s] joint-space bandwidth of the r-loop for the "inertia" K_r rule
K_R_UNIFORM = 20.0  # [N m s/rad]
K_R_MIN = 2.0  # [N m s/rad], floor of the "inertia" rule (light wrist joints)
#: arm -> list of (law, controllers)
RUNS = {
    "panda": [("redundant", ("afl", "pd"))],
    "ur5": [("redundant", ("afl", "pd"))],
    "ur5-wrist-locked": [("known", ("afl", "pd")), ("uncertain", ("afl", "pd"))],
}
#: a-priori knowledge of the UR5's link lengths for the uncertain law (the true values are
#: 0.136, 0.442, 0.403 m): every length in [0.1, 1.0] m, estimates start at 0.2, 0.5, 0.5 m
UR5_KINEMATIC = KinematicAdaptationConfig(Gamma_J=[1.0, 1.0, 1.0], l_hat0=[0.2, 0.5, 0.5], l_min=0.1, l_max=1.0)


def k_r_gains(plant, arm, rule: str) -> np.ndarray:
    """``K_r`` diagonal: ``"uniform"`` (K_R_UNIFORM on every joint), ``"inertia"``
    (``OMEGA_R * M_ii(q0)``) or ``"scaled"`` (``K_R_UNIFORM * M_ii(q0) / max_j M_jj(q0)``), the
    last two floored at K_R_MIN: the designer's sizing from the published model at the
    nominal pose; the controller itself never reads ``M``."""
    if rule == "uniform":
        return np.full(arm.num_joints, K_R_UNIFORM)
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, arm.q0)
    M_ii = np.diag(plant.CalcMassMatrix(ctx))
    if rule == "scaled":
        return np.maximum(K_R_UNIFORM * M_ii / M_ii.max(), K_R_MIN)
    return np.maximum(OMEGA_R * M_ii, K_R_MIN)


def build(variant: str, law: str, controller: str, k_r_rule: str, k_s: float):
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.0)
    arm = add_robot(plant, variant)
    plant.Finalize()
    K_r = k_r_gains(plant, arm, k_r_rule)
    config = AflConfig(K_r=K_r.tolist(), alpha=[ALPHA] * 3, rules_per_input=[RULES] * 3)
    options = ControllerOptions(subtask=SubtaskConfig(k_s=k_s, c_s=1.0), kinematic_adaptation=UR5_KINEMATIC)
    ctrl = builder.AddSystem(
        make_task_space_controller(
            plant,
            arm.joints,
            arm.end_effector_frame,
            p_EP=arm.p_EP,
            task_axes=(0, 1, 2),
            law=law,
            controller=controller,
            config=config,
            seed=0,
            options=options,
        )
    )
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, arm.q0)
    x0 = plant.CalcPointsPositions(ctx, arm.end_effector_frame, arm.p_EP.reshape(3, 1), plant.world_frame())[:, 0]
    u, v = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    circle = PlaneCircleTrajectory(x0, u, v, RADIUS, RATE)  # starts at x0 + R u: 5 cm from the hand
    traj = builder.AddSystem(SmoothStart(circle, x0, T_BLEND))
    connect_task_space_controller(builder, plant, ctrl, traj.get_output_port_desired_trajectory(), arm.joints)
    log_x = LogVectorOutput(plant.get_state_output_port(), builder)
    log_e = LogVectorOutput(ctrl.get_output_port_task_error(), builder)
    diagram = builder.Build()
    return diagram, plant, arm, ctrl, log_x, log_e, K_r


def run(variant, law, controller, duration, scheme, accuracy, k_r_rule, k_s=0.0) -> dict:
    diagram, plant, arm, ctrl, log_x, log_e, K_r = build(variant, law, controller, k_r_rule, k_s)
    sim = Simulator(diagram)
    ApplySimulatorConfig(SimulatorConfig(integration_scheme=scheme, accuracy=accuracy, max_step_size=0.01), sim)
    root = sim.get_mutable_context()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(root), arm.q0)
    sim.Initialize()
    t0 = time.perf_counter()
    status = "ok"
    try:
        sim.AdvanceTo(duration)
    except Exception as err:  # report a diverged or singular run instead of stopping the table
        status = f"stopped at t = {root.get_time():.3g} s: {type(err).__name__}: {str(err)[:120]}"
    wall = time.perf_counter() - t0
    t_end = root.get_time()
    le, lx = log_e.FindLog(root), log_x.FindLog(root)
    e = np.linalg.norm(le.data(), axis=0)
    after = le.sample_times() >= T_TRANSIENT
    q = lx.data()[: plant.num_positions()].T
    idx = [j.position_start() for j in arm.joints]
    margin = np.minimum(q[:, idx] - arm.q_lower, arm.q_upper - q[:, idx]).min()
    return {
        "arm": variant,
        "law": law,
        "controller": controller,
        "K_r": K_r,
        "status": status,
        "max_e_after_mm": 1e3 * float(e[after].max()) if after.any() else float("nan"),
        "e_final_mm": 1e3 * float(e[-1]),
        "min_margin_rad": float(margin),
        "rt_factor": t_end / wall,
        "wall_s": wall,
        "states": diagram.CreateDefaultContext().num_continuous_states(),
        "steps": sim.get_integrator().get_num_steps_taken(),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arms", nargs="+", default=list(RUNS), choices=list(RUNS))
    ap.add_argument("--laws", nargs="+", default=None, help="restrict to these laws")
    ap.add_argument("--controllers", nargs="+", default=None, help="restrict to these controllers")
    ap.add_argument("--duration", type=float, default=4.0)
    ap.add_argument("--scheme", default="runge_kutta3")
    ap.add_argument("--accuracy", type=float, default=1e-3)
    ap.add_argument("--k-r-rule", default="inertia", choices=["inertia", "uniform", "scaled"])
    ap.add_argument("--k-s", type=float, default=0.0, help="subtask gain of the redundant law")
    args = ap.parse_args()
    print(
        f"# {args.scheme} accuracy {args.accuracy:g}, {args.duration:g} s, K_r rule {args.k_r_rule}, "
        f"alpha {ALPHA:g}, Lambda {RULES}, k_s {args.k_s:g}; error after {T_TRANSIENT:g} s"
    )
    print(
        f"{'arm':17s} {'law':10s} {'ctrl':4s} {'states':>6s} {'max|e| mm':>9s} {'|e(T)| mm':>9s} "
        f"{'margin rad':>10s} {'RT x':>6s} {'wall s':>6s}  K_r / status"
    )
    for variant in args.arms:
        for law, controllers in RUNS[variant]:
            if args.laws and law not in args.laws:
                continue
            for c in controllers:
                if args.controllers and c not in args.controllers:
                    continue
                r = run(variant, law, c, args.duration, args.scheme, args.accuracy, args.k_r_rule, args.k_s)
                print(
                    f"{r['arm']:17s} {r['law']:10s} {r['controller']:4s} {r['states']:6d} {r['max_e_after_mm']:9.3f} "
                    f"{r['e_final_mm']:9.3f} {r['min_margin_rad']:10.3f} {r['rt_factor']:6.2f} {r['wall_s']:6.1f}  "
                    f"{np.round(r['K_r'], 2).tolist()} {'' if r['status'] == 'ok' else r['status']}",
                    flush=True,
                )


if __name__ == "__main__":
    main()
