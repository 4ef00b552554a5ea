"""Real-time factor of the discrete-plant scenario ``known-jacobian-discrete`` (plant
time step 1 ms, sampled controller at 1 kHz keeping the running integrals, no continuous
state), with the
time series logged at every plant step (as ``safl simulate`` does) and at a decimated
rate (``simulate(..., log_period_s=...)``), interleaved; the figures of merit must be the
same (they come from the running integrals, not from the logs).

Also: the Drake floor, the same discrete plant with a constant torque and nothing in
Python (what no change in safl's code can go below).

Usage::

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_discrete_speed.py [--duration 20] [--runs 3]
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph  # noqa: E402
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator  # noqa: E402
from pydrake.systems.framework import DiagramBuilder  # noqa: E402
from pydrake.systems.primitives import ConstantVectorSource  # noqa: E402
from safl.analysis.runs.simulation import simulate  # noqa: E402
from safl.models.robots.planar import add_planar_arm  # noqa: E402
from safl.models.scenarios.io import load_scenario  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cpu_timing import ADVANCE_CPU as _ADVANCE_CPU  # noqa: E402
from cpu_timing import install as _install_cpu_timing  # noqa: E402


def load_average() -> str:
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


def drake_floor(scenario, duration: float) -> float:
    """CPU seconds of the bare discrete plant (constant zero torque, no loggers) over ``duration``."""
    b = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(b, time_step=scenario.robot.time_step)
    add_planar_arm(plant, scenario.robot.variant)
    plant.Finalize()
    src = b.AddSystem(ConstantVectorSource(np.zeros(plant.num_actuated_dofs())))
    b.Connect(src.get_output_port(), plant.get_actuation_input_port())
    sim = Simulator(b.Build())
    ApplySimulatorConfig(scenario.simulator, sim)
    sim.Initialize()
    c0 = time.process_time()
    sim.AdvanceTo(duration)
    return time.process_time() - c0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument(
        "--log-periods",
        type=float,
        nargs="*",
        default=[0.01, 0.1],
        help="decimated logging periods [s] to compare with per-step logging",
    )
    args = ap.parse_args(argv)
    print(f"load average before: {load_average()}  (2 cores, shared)")
    sc = load_scenario("known-jacobian-discrete")
    sc.duration_s = args.duration
    simulate(sc)  # JIT cache, first-run effects
    variants = [None] + list(args.log_periods)
    walls = {v: [] for v in variants}
    cpus = {v: [] for v in variants}
    res = {}
    _install_cpu_timing()
    for _ in range(max(1, args.runs)):
        for v in variants:
            r = simulate(sc, log_period_s=v)
            walls[v].append(r.wall_time_s)
            cpus[v].append(_ADVANCE_CPU[-1])
            res[v] = r
    floor = min(drake_floor(sc, args.duration) for _ in range(3))
    steps = round(args.duration / sc.robot.time_step)
    print(f"\n{args.duration:g} s simulated, {steps} plant steps; medians of {args.runs} runs\n")
    print(
        "| logging | samples | wall s (median) | RT factor (median wall) | CPU s (min) | RT factor (min CPU) | "
        "us per plant step (min CPU) | int_e2 | int_tau2 |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for v in variants:
        w = statistics.median(walls[v])
        c = min(cpus[v])
        r = res[v]
        print(
            f"| {'every step' if v is None else f'every {v:g} s'} | {len(r.t)} | {w:.3f} | {args.duration / w:.1f} | "
            f"{c:.3f} | {args.duration / c:.1f} | {c / steps * 1e6:.1f} | {r.int_e2:.9e} | {r.int_tau2:.9e} |"
        )
    print(
        f"| Drake floor (bare plant) | | | | {floor:.3f} | {args.duration / floor:.1f} | {floor / steps * 1e6:.1f} "
        f"| | |"
    )
    print(f"\nload average after: {load_average()}")


if __name__ == "__main__":
    main()
