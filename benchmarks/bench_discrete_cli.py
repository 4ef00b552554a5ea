"""Real-time factor of ``known-jacobian-discrete`` (60 s, plant time step 1 ms, sampled
controller at 1 kHz) through the CLI: ``safl simulate --scenario known-jacobian-discrete
--no-plots --json`` run as a subprocess ``--runs`` times, each followed by the Drake floor
(the same discrete plant with a constant torque and nothing in Python, timed in this
process), so that a slow run can be told apart from a slow phase of the shared machine.
Prints each run's ``realtime_factor`` (simulated time / wall time of ``AdvanceTo``, as
the CLI reports it), the floor beside it, and the figures of merit against the continuous
plant's (``known-jacobian``, in this process).

Usage::

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_discrete_cli.py [--runs 5]
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

from safl.analysis.runs.simulation import simulate  # noqa: E402
from safl.models.scenarios.io import load_scenario  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_discrete_speed import drake_floor, load_average  # noqa: E402

SCENARIO = "known-jacobian-discrete"


def cli_run() -> dict:
    """One ``safl simulate ... --json`` in a fresh interpreter; its metrics."""
    safl = Path(sys.executable).with_name("safl")
    out = subprocess.run(
        [str(safl), "simulate", "--scenario", SCENARIO, "--no-plots", "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args(argv)
    if args.runs < 1:
        ap.error(f"--runs: must be >= 1, got {args.runs}")
    print(f"load average before: {load_average()}  (2 cores, shared)")
    sc = load_scenario(SCENARIO)
    steps = round(sc.duration_s / sc.robot.time_step)
    cli_run()  # numba's on-disk cache, first-run effects
    rows = []
    for k in range(args.runs):
        m = cli_run()
        floor = drake_floor(sc, 5.0) / round(5.0 / sc.robot.time_step) * 1e6
        rows.append((m, floor))
        print(
            f"run {k + 1}: realtime_factor {m['realtime_factor']:.1f}, wall {m['wall_time_s']:.2f} s "
            f"({m['wall_time_s'] / steps * 1e6:.1f} us per plant step); Drake floor {floor:.1f} us per step"
        )
    rts = [m["realtime_factor"] for m, _ in rows]
    print(
        f"\n{sc.duration_s:g} s, {steps} plant steps; realtime_factor over {args.runs} CLI runs: "
        f"min {min(rts):.1f}, median {statistics.median(rts):.1f}, max {max(rts):.1f}"
    )
    m = rows[-1][0]
    cont = simulate(load_scenario("known-jacobian"))
    print("\n| figure | discrete plant (CLI) | continuous plant | relative |")
    print("|---|---|---|---|")
    for name, c in (("int_e2", cont.int_e2), ("int_tau2", cont.int_tau2)):
        print(f"| {name} | {m[name]:.9e} | {c:.9e} | {m[name] / c - 1:+.4%} |")
    print(f"| derivative_evaluations | {m['derivative_evaluations']} | {cont.derivative_evaluations} | |")
    print(f"\nload average after: {load_average()}")


if __name__ == "__main__":
    main()
