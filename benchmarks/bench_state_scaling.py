"""Cost of a closed-loop run against the number of continuous states.

The committed scenario (default ``panda-redundant``: 7 joints, m = 3 task coordinates, AFL)
is run with ``Lambda`` = 2, 3, 4 rules per task input (``gains.rules_per_input = [Lambda] * 3``;
the fuzzy network's ``a = Lambda^3`` rules make ``w_hat`` ``a x n`` and ``p_hat``,
``Delta_hat`` ``5 m Lambda`` each), every other setting as committed (integrator included).
Printed per ``Lambda``: the continuous-state count, wall time per simulated second (median
of ``--repeats`` runs), derivative evaluations per simulated second and wall time per
derivative evaluation; then the log-log slopes of the wall time per simulated second and
per evaluation against the state count (slope 1 = cost linear in the states).

Usage::

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_state_scaling.py [--scenario panda-redundant]
        [--duration 3] [--repeats 3] [--lambdas 2 3 4]

The machine may be shared: the median over repeats is reported, and the per-evaluation
time is the better figure for the scaling (the step count changes a little with Lambda).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy is imported

import argparse  # noqa: E402
import copy  # noqa: E402
import statistics  # noqa: E402

import numpy as np  # noqa: E402
from safl.analysis.runs.simulation import simulate
from safl.models.assembly.closed_loop import build_closed_loop  # noqa: E402
from safl.models.scenarios.io import load_scenario  # noqa: E402


def measure(scenario, repeats: int) -> dict:
    """Median wall time per simulated second and per derivative evaluation of ``repeats`` runs."""
    states = build_closed_loop(scenario).diagram.CreateDefaultContext().num_continuous_states()
    walls, evals = [], []
    for _ in range(repeats):
        res = simulate(scenario)
        walls.append(res.wall_time_s / res.sim_time_s)
        evals.append(res.derivative_evaluations / res.sim_time_s)
    wall = statistics.median(walls)
    ev = statistics.median(evals)
    per_eval = statistics.median([w / e for w, e in zip(walls, evals)])
    return {
        "states": states,
        "wall_per_sim_s": wall,
        "evals_per_sim_s": ev,
        "us_per_eval": 1e6 * per_eval,
        "walls": walls,
    }


def loglog_slope(x, y) -> float:
    """Least-squares slope of ``log y`` against ``log x``."""
    return float(np.polyfit(np.log(np.asarray(x, float)), np.log(np.asarray(y, float)), 1)[0])


def run(scenario_name: str, duration: float, repeats: int, lambdas) -> list[dict]:
    base = load_scenario(scenario_name)
    base.duration_s = duration
    rows = []
    for lam in lambdas:
        s = copy.deepcopy(base)
        s.gains.rules_per_input = [int(lam)] * len(s.gains.alpha)
        row = measure(s, repeats)
        row["Lambda"] = int(lam)
        rows.append(row)
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="panda-redundant")
    ap.add_argument("--duration", type=float, default=3.0, help="simulated time per run [s]")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--lambdas", type=int, nargs="+", default=[2, 3, 4])
    args = ap.parse_args()
    s = load_scenario(args.scenario)
    print(
        f"# {args.scenario}: {s.simulator.integration_scheme} accuracy {s.simulator.accuracy:g} max step "
        f"{s.simulator.max_step_size:g} s; {args.duration:g} s per run, median of {args.repeats}; "
        f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}"
    )
    rows = run(args.scenario, args.duration, args.repeats, args.lambdas)
    print(f"{'Lambda':>6s} {'states':>7s} {'wall s / sim s':>15s} {'evals / sim s':>14s} {'us / eval':>10s}  runs")
    for r in rows:
        print(
            f"{r['Lambda']:6d} {r['states']:7d} {r['wall_per_sim_s']:15.4f} {r['evals_per_sim_s']:14.1f} "
            f"{r['us_per_eval']:10.1f}  {[round(w, 4) for w in r['walls']]}"
        )
    x = [r["states"] for r in rows]
    print(
        "log-log slope, wall per simulated second vs states: "
        f"{loglog_slope(x, [r['wall_per_sim_s'] for r in rows]):.3f}"
    )
    print(
        f"log-log slope, wall per derivative evaluation vs states: "
        f"{loglog_slope(x, [r['us_per_eval'] for r in rows]):.3f}"
    )


if __name__ == "__main__":
    main()
