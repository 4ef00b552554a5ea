"""Effort beyond gravity compensation, int ||tau - g(q)||^2 dt, for the known-Jacobian rows.

For each controller (AFL, PD, computed torque, and the NN with the paper's K_a) and each
duration, one run of the frozen ``known-jacobian`` scenario (seed 0); printed per run:

- ``int tau2``: int ||tau||^2 dt integrated inside the diagram (the paper's figure);
- ``int (tau-g)2``: int ||tau - g(q)||^2 dt integrated inside the diagram (the scenario
  field ``effort_beyond_gravity``, as the second, metered run of every ``safl reproduce``
  row does), under the same error control as the closed loop (so its steps, and its int e2,
  differ slightly from a run without the meter);
- ``(log)``: the same integral by the trapezoid rule over the logged integrator steps
  (:func:`safl.systems.monitors.effort.effort_beyond_gravity_from_log`). It is *not* accurate enough:
  most of the effort beyond gravity is spent in the first second, where the steps are
  coarse against the transient, and the log-based value is off by 15-20 % at 10 s (enough
  to swap AFL and PD). Use the in-diagram quadrature;
- ``share``: int ||tau - g||^2 / int ||tau||^2.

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


def run_one(controller: str, duration: float, seed: int = 0) -> dict:
    """One known-Jacobian run; returns the effort figures (see the module docstring)."""
    from pydrake.multibody.plant import MultibodyPlant
    from safl.analysis.runs.simulation import simulate
    from safl.models.robots.planar import add_planar_arm
    from safl.models.scenarios.io import load_scenario
    from safl.systems.monitors.effort import effort_beyond_gravity_from_log

    sc = load_scenario("known-jacobian")
    sc.effort_beyond_gravity = True
    sc.controller = controller
    sc.duration_s = float(duration)
    sc.seed = int(seed)
    if controller == "nn":
        sc.gains.K_r = list(K_A)
    r = simulate(sc)
    plant = MultibodyPlant(0.0)  # the 2-DOF arm: its positions are the driven joints'
    arm = add_planar_arm(plant, sc.robot.variant)
    plant.Finalize()
    log_value = effort_beyond_gravity_from_log(plant, arm.joints, r.t, r.q, r.tau)
    return {
        "controller": controller,
        "duration_s": float(duration),
        "seed": int(seed),
        "int_e2": r.int_e2,
        "int_tau2": r.int_tau2,
        "int_effort_beyond_gravity": r.int_tau_minus_g2,
        "int_effort_beyond_gravity_log": log_value,
        "share": r.int_tau_minus_g2 / r.int_tau2,
        "num_samples": int(len(r.t)),
        "derivative_evaluations": r.derivative_evaluations,
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--durations", type=float, nargs="+", default=[10.0, 60.0], help="simulated times [s]")
    p.add_argument("--controllers", nargs="+", default=list(CONTROLLERS), choices=CONTROLLERS)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", help="write the rows to this JSON file")
    args = p.parse_args(argv)
    rows = []
    print(
        f"{'controller':<16} {'T [s]':>6} {'int e2':>10} {'int tau2':>10} {'int (tau-g)2':>12} "
        f"{'(log)':>10} {'share':>8}"
    )
    for T in args.durations:
        for c in args.controllers:
            r = run_one(c, T, args.seed)
            rows.append(r)
            print(
                f"{c:<16} {T:>6g} {r['int_e2']:>10.4g} {r['int_tau2']:>10.5g} "
                f"{r['int_effort_beyond_gravity']:>12.5g} {r['int_effort_beyond_gravity_log']:>10.4g} "
                f"{100 * r['share']:>7.4f}%",
                flush=True,
            )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
