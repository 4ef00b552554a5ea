"""The pose scenarios: network groupings and the controllers side by side.

Prints two Markdown tables computed by the committed code (``safl.analysis.runs.simulation.simulate``
and ``safl.analysis.runs.metrics.compute_metrics``, the path of ``safl simulate --json``):

1. ``--groupings``: on ``panda-pose`` (and ``ur5-pose``), the fuzzy network's input groups and
   rules per input against states, rules, the position and orientation errors after 10 s and
   the real-time factor (AFL, seed 0). Each variant changes only ``gains.input_groups`` /
   ``gains.rules_per_input`` of the frozen scenario.
2. ``--controllers``: every pose scenario with AFL, PD-only and computed torque.

Usage::

    .venv/bin/python benchmarks/bench_pose.py [--groupings] [--controllers] [--duration S] [--paper-grouping]

``--paper-grouping`` adds the paper's single group (5 * 3^6 = 3 645 rules, beyond the CLI's cost
guard: run here directly). Timings depend on the machine's load: the load average is printed.
"""

from __future__ import annotations

import argparse
import copy
import os

from safl.analysis.runs.metrics import compute_metrics
from safl.analysis.runs.simulation import simulate
from safl.models.scenarios.io import load_scenario

#: (label, input_groups, rules_per_input) of the grouping study
GROUPINGS = [
    ("position + orientation groups, Lambda = 3 (the scenarios')", [3, 3], [3] * 6),
    ("per axis, Lambda = 3", [1] * 6, [3] * 6),
    ("one group (the paper's (13)), Lambda = 2", [], [2] * 6),
]
PAPER = ("one group (the paper's (13)), Lambda = 3", [], [3] * 6)


def run(name: str, duration: float | None = None, controller: str | None = None, groups=None, rules=None) -> dict:
    sc = copy.deepcopy(load_scenario(name))
    if duration is not None:
        sc.duration_s = float(duration)
    if controller is not None:
        sc.controller = controller
    if groups is not None:
        sc.gains.input_groups = list(groups)
        sc.gains.rules_per_input = list(rules)
    res = simulate(sc)
    m = compute_metrics(res)
    ctrl_states = res.estimates.shape[1]
    m["num_estimates"] = int(ctrl_states)
    return m


def _fmt(v, spec):
    return "n/a" if v is None else format(v, spec)


def groupings(duration, paper: bool) -> None:
    rows = GROUPINGS + ([PAPER] if paper else [])
    print("| scenario | grouping | rules | estimates | max position error after 10 s [mm] | "
          "max orientation error after 10 s [mrad] | real-time factor |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for name in ("panda-pose", "ur5-pose"):
        for label, groups, rules in rows:
            m = run(name, duration, groups=groups, rules=rules)
            a, lo = 0, 0
            for g in groups or [len(rules)]:
                grid = 1
                for k in rules[lo : lo + g]:
                    grid *= k
                a, lo = a + 5 * grid, lo + g
            print(
                f"| {name} | {label} | {a} | {m['num_estimates']} | "
                f"{_fmt(1e3 * m['max_position_error_after_10s_m'], '.3f')} | "
                f"{_fmt(1e3 * m['max_orientation_error_after_10s_rad'], '.3f')} | {m['realtime_factor']:.1f} |",
                flush=True,
            )


def controllers(duration) -> None:
    print("| scenario | controller | max position error after 10 s [mm] | max orientation error after 10 s [mrad] | "
          "min sigma_J | max abs tau [N m] | min joint-limit margin [rad] | real-time factor |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for name in ("panda-pose", "ur5-pose", "ur5-pose-near-singular"):
        for c in ("afl", "pd", "computed-torque"):
            try:
                m = run(name, duration, controller=c)
            except Exception as err:  # a guard that stops the run (one line)
                print(f"| {name} | {c} | stopped: {str(err).splitlines()[0][:150]} | | | | | |", flush=True)
                continue
            print(
                f"| {name} | {c} | {1e3 * m['max_position_error_after_10s_m']:.4f} | "
                f"{1e3 * m['max_orientation_error_after_10s_rad']:.4f} | {_fmt(m['min_sigma_J'], '.3g')} | "
                f"{m['max_tau_abs']:.1f} | {_fmt(m['min_joint_limit_margin_rad'], '.3f')} | "
                f"{m['realtime_factor']:.1f} |",
                flush=True,
            )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--groupings", action="store_true")
    ap.add_argument("--controllers", action="store_true")
    ap.add_argument("--paper-grouping", action="store_true")
    ap.add_argument("--duration", type=float, default=None, help="simulated time [s] (default: the scenarios')")
    args = ap.parse_args()
    print(f"load average at start: {os.getloadavg()[0]:.2f} (2 cores)")
    if args.groupings or not args.controllers:
        groupings(args.duration, args.paper_grouping)
    if args.controllers or not args.groupings:
        controllers(args.duration)


if __name__ == "__main__":
    main()
