"""A Monte Carlo over seeds that builds the closed-loop diagram once and reuses it.

Each run resets the same context instead of rebuilding: time back to 0 and
``SetDefaultContext``, which puts the plant state, the quadrature and every fault switch
back to their defaults (the initial joint angles are the plant's default positions; the
rates ``v0`` are set after it), then the controller's initial estimates for the seed
are written into its state. They are drawn exactly as a diagram built with that seed
draws them (``numpy.random.default_rng(seed)`` through the compensator), so seed
``k`` here gives the run ``safl simulate --seed k`` gives.

Run: ``python examples/montecarlo_context.py [--seeds 4] [--duration 10]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from safl.models.assembly.closed_loop import build_closed_loop
from safl.models.scenarios.io import load_scenario


def initial_estimates_for_seed(controller, seed: int) -> np.ndarray:
    """The initial estimates a controller built with ``seed`` starts from."""
    rng = np.random.default_rng(seed)
    return np.concatenate([controller.compensator.initial_state(rng), controller.law.initial_state()])


def run_seeds(seeds, duration: float = 10.0, scenario_name: str = "known-jacobian") -> dict[int, float]:
    """``{seed: int_e2}`` for each seed, all on one diagram and one ``Simulator``."""
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration: must be a finite value > 0 s, got {duration}")
    scenario = load_scenario(scenario_name)
    scenario.duration_s = duration
    loop = build_closed_loop(scenario)  # once
    for joint, q in zip(loop.arm.joints, scenario.robot.q0):
        joint.set_default_angle(q)
    simulator = Simulator(loop.diagram)
    context = simulator.get_mutable_context()
    ctrl = loop.controller
    out = {}
    for seed in seeds:
        context.SetTime(0.0)  # SetDefaultContext resets state and parameters, not time
        loop.diagram.SetDefaultContext(context)  # q0, quadrature 0, fault switches off
        pc = loop.plant.GetMyMutableContextFromRoot(context)
        for joint, v in zip(loop.arm.joints, scenario.robot.v0):
            joint.set_angular_rate(pc, v)
        ctrl.GetMyMutableContextFromRoot(context).SetContinuousState(initial_estimates_for_seed(ctrl, seed))
        # a fresh integrator per run: the implicit one keeps its Jacobian and step size from the
        # last run otherwise, which moves results by about the integrator's tolerance
        ApplySimulatorConfig(scenario.simulator, simulator)
        simulator.Initialize()
        simulator.AdvanceTo(duration)
        out[seed] = loop.quadrature_values(context)[0]
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=4, help="number of seeds 0..N-1 (default 4)")
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time per run [s] (default 10)")
    args = parser.parse_args(argv)
    if args.seeds < 1:
        raise ValueError(f"--seeds: must be >= 1, got {args.seeds}")
    t0 = time.perf_counter()
    results = run_seeds(range(args.seeds), args.duration)
    wall = time.perf_counter() - t0
    for seed, int_e2 in results.items():
        print(f"seed {seed}: int_e2 = {int_e2:.6e} m^2 s")
    vals = np.array(list(results.values()))
    print(
        f"mean {vals.mean():.6e}, std {vals.std(ddof=1) if len(vals) > 1 else 0.0:.3e} "
        f"({len(vals)} seeds, one diagram, {wall:.2f} s wall)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
