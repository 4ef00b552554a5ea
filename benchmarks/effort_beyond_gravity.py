"""Effort beyond gravity compensation, int ||tau - g(q)||^2 dt, for the known-Jacobian rows.

For each controller (AFL, PD, computed torque, and the NN with the paper's K_a) and each
duration, one run of the frozen ``known-jacobian`` scenario (seed 0); printed per run:

- ``int tau2``: int ||tau||^2 dt integrated inside the diagram (the paper's figure);
- ``int (tau-g)2``: int ||tau - g(q)||^2 dt integrated inside the diagram
  (:func:`safl.systems.effort.connect_effort_beyond_gravity` into an ``Integrator``), under the
  same error control as the closed loop;
- ``(log)``: the same integral by the trapezoid rule over the logged integrator steps
  (:func:`safl.systems.effort.effort_beyond_gravity_from_log`). It is *not* accurate enough:
  most of the effort beyond gravity is spent in the first second, where the steps are
  coarse against the transient, and the log-based value is off by 15-20 % at 10 s (enough
  to swap AFL and PD). Use the in-diagram quadrature;
- ``share``: int ||tau - g||^2 / int ||tau||^2.

The closed loop does not integrate the effort beyond gravity yet, so :func:`simulate_with_effort`
builds the ideal closed loop (no sensors, no faults) from the same public pieces as
``build_closed_loop`` plus the effort meter and its integrator. (The extra integrator state
joins the simulator's error norm, so the step sequence, and the derivative-evaluation count,
differ slightly from ``simulate``: about 6 % more evaluations for the AFL.)

Usage::

    .venv/bin/python benchmarks/effort_beyond_gravity.py                # 10 s and 60 s
    .venv/bin/python benchmarks/effort_beyond_gravity.py --durations 60 --json out.json
"""

from __future__ import annotations

import argparse
import json
import sys

CONTROLLERS = ("afl", "pd", "computed-torque", "nn")
K_A = (55.0, 22.0)  # the paper's NN gains, known Jacobian (Section VI)


def simulate_with_effort(scenario) -> dict:
    """Simulates the ideal closed loop of ``scenario`` (no sim-to-real sensors, no faults)
    with ``[int |e|^2, int |tau|^2]`` and ``int ||tau - g(q)||^2`` integrated in the diagram.
    Returns those integrals, the logged ``t, q, tau`` and the evaluation count."""
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import Integrator, LogVectorOutput

    from safl.models.robot import add_planar_arm
    from safl.systems.closed_loop import connect_task_space_controller
    from safl.systems.effort import connect_effort_beyond_gravity
    from safl.systems.factory import ControllerOptions, make_task_space_controller
    from safl.systems.trajectories import make_trajectory

    if scenario.sim_to_real.any_sensor() or scenario.sim_to_real.period_s > 0 or scenario.faults.any():
        raise ValueError("scenario: simulate_with_effort builds the ideal closed loop only (no sim_to_real, "
                         "no faults)")
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=scenario.robot.time_step)
    arm = add_planar_arm(plant, scenario.robot.variant)
    plant.Finalize()
    traj = make_trajectory(scenario.trajectory)
    options = ControllerOptions(subtask=scenario.subtask, kinematic_adaptation=scenario.kinematic_adaptation,
                                reference_trajectory=traj)
    ctrl = builder.AddSystem(make_task_space_controller(
        plant, arm.joints, arm.end_effector_frame, p_EP=arm.p_EP, task_axes=arm.task_axes, law=scenario.law,
        controller=scenario.controller, config=scenario.gains, seed=scenario.seed, options=options))
    builder.AddNamedSystem("trajectory", traj)
    connect_task_space_controller(builder, plant, ctrl, traj.get_output_port_desired_trajectory(), arm.joints)
    quad = builder.AddNamedSystem("quadrature", Integrator(2))
    builder.Connect(ctrl.get_output_port_squared_norms(), quad.get_input_port())
    meter = connect_effort_beyond_gravity(builder, plant, arm.joints, ctrl.get_output_port_actuation())
    effort_quad = builder.AddNamedSystem("effort_quadrature", Integrator(1))
    builder.Connect(meter.get_output_port_squared_effort_beyond_gravity(), effort_quad.get_input_port())
    state_log = LogVectorOutput(plant.get_state_output_port(), builder)
    tau_log = LogVectorOutput(ctrl.get_output_port_actuation(), builder)
    diagram = builder.Build()
    sim = Simulator(diagram)
    ApplySimulatorConfig(scenario.simulator, sim)
    ctx = sim.get_mutable_context()
    pc = plant.GetMyMutableContextFromRoot(ctx)
    for k, j in enumerate(arm.joints):
        j.set_angle(pc, scenario.robot.q0[k])
        j.set_angular_rate(pc, scenario.robot.v0[k])
    sim.Initialize()
    sim.AdvanceTo(scenario.duration_s)
    q2 = quad.GetMyContextFromRoot(ctx).get_continuous_state_vector().CopyToVector()
    eff = effort_quad.GetMyContextFromRoot(ctx).get_continuous_state_vector().CopyToVector()
    slog = state_log.FindLog(ctx)
    return {"int_e2": float(q2[0]), "int_tau2": float(q2[1]), "int_effort_beyond_gravity": float(eff[0]),
            "t": slog.sample_times(), "q_full": slog.data().T[:, :plant.num_positions()],
            "tau": tau_log.FindLog(ctx).data().T, "plant": plant, "joints": arm.joints,
            "derivative_evaluations": int(sim.get_integrator().get_num_derivative_evaluations())}


def run_one(controller: str, duration: float, seed: int = 0) -> dict:
    """One known-Jacobian run; returns the effort figures (see the module docstring)."""
    from safl.models.scenario import load_scenario
    from safl.systems.effort import effort_beyond_gravity_from_log

    sc = load_scenario("known-jacobian")
    sc.controller = controller
    sc.duration_s = float(duration)
    sc.seed = int(seed)
    if controller == "nn":
        sc.gains.K_r = list(K_A)
    r = simulate_with_effort(sc)
    log_value = effort_beyond_gravity_from_log(r["plant"], r["joints"], r["t"], r["q_full"], r["tau"])
    return {"controller": controller, "duration_s": float(duration), "seed": int(seed),
            "int_e2": r["int_e2"], "int_tau2": r["int_tau2"],
            "int_effort_beyond_gravity": r["int_effort_beyond_gravity"], "int_effort_beyond_gravity_log": log_value,
            "share": r["int_effort_beyond_gravity"] / r["int_tau2"], "num_samples": int(len(r["t"])),
            "derivative_evaluations": r["derivative_evaluations"]}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--durations", type=float, nargs="+", default=[10.0, 60.0], help="simulated times [s]")
    p.add_argument("--controllers", nargs="+", default=list(CONTROLLERS), choices=CONTROLLERS)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", help="write the rows to this JSON file")
    args = p.parse_args(argv)
    rows = []
    print(f"{'controller':<16} {'T [s]':>6} {'int e2':>10} {'int tau2':>10} {'int (tau-g)2':>12} "
          f"{'(log)':>10} {'share':>8}")
    for T in args.durations:
        for c in args.controllers:
            r = run_one(c, T, args.seed)
            rows.append(r)
            print(f"{c:<16} {T:>6g} {r['int_e2']:>10.4g} {r['int_tau2']:>10.5g} "
                  f"{r['int_effort_beyond_gravity']:>12.5g} {r['int_effort_beyond_gravity_log']:>10.4g} "
                  f"{100 * r['share']:>7.4f}%", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
