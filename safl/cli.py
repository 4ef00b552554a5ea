"""Command line: ``safl simulate``, ``safl reproduce``, ``safl show-config``.

Examples are reusable functions (:func:`run_simulate`) plus this thin argument layer.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from safl.models.scenario import available_scenarios, dump_scenario, load_scenario, validate_scenario


def _scenario_from_args(args):
    scenario = load_scenario(args.scenario, overrides=getattr(args, "config", None))
    if getattr(args, "controller", None):
        scenario.controller = args.controller
    if getattr(args, "duration", None) is not None:
        scenario.duration_s = args.duration
    if getattr(args, "seed", None) is not None:
        scenario.seed = args.seed
    validate_scenario(scenario)
    return scenario


def run_simulate(args) -> int:
    from safl.analysis.metrics import compute_metrics
    from safl.analysis.report import write_run_outputs
    from safl.analysis.simulation import simulate
    from safl.systems.factory import CONTROLLERS

    scenario = _scenario_from_args(args)
    if scenario.controller not in CONTROLLERS:
        raise ValueError(f"controller: expected one of {sorted(CONTROLLERS)}, got {scenario.controller!r}")

    def progress(t):
        if not args.json:
            print(f"\r  simulated {t:7.2f} / {scenario.duration_s:g} s", end="", file=sys.stderr, flush=True)

    res = simulate(scenario, progress=progress)
    if not args.json:
        print(file=sys.stderr)
    metrics = compute_metrics(res)
    out = Path(args.out)
    paths = write_run_outputs(res, out, metrics=metrics)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, allow_nan=False))
    if args.json:
        print(json.dumps(metrics, allow_nan=False))
    else:
        for k, v in metrics.items():
            print(f"{k:>24}: {v}")
        print(f"wrote {', '.join(str(p) for p in paths.values())}")
    return 0


def run_reproduce(args) -> int:
    """Table II + Figs. 2-7 of Section VI (:mod:`safl.analysis.reproduce`)."""
    from safl.analysis.reproduce import reproduce

    result = reproduce(args.out, duration=args.duration, seeds=args.seeds, mode=args.mode)
    print(result.table_markdown)
    print(f"wrote {Path(args.out) / 'index.md'} (table2.csv, table2.md, runs.csv, Figs. 2-7)")
    return 0


def run_montecarlo(args) -> int:
    """N seeds in K worker processes, resumable (:mod:`safl.analysis.montecarlo`)."""
    from safl.analysis.montecarlo import format_summary, parse_vary, run_study

    summary = run_study(_scenario_from_args(args), args.seeds, workers=args.workers, out=args.out,
                        vary=parse_vary(args.vary), progress=not args.no_progress, backend=args.backend,
                        scheduler=args.scheduler)
    print(format_summary(summary))
    print(f"wrote {Path(args.out) / 'runs.jsonl'}, {Path(args.out) / 'summary.json'}")
    return 0


def run_check_lyapunov(args) -> int:
    from safl.analysis.uub import check_lyapunov, format_report, public_report

    scenario = load_scenario(args.scenario)
    report = check_lyapunov(scenario, duration_s=args.duration)
    print(json.dumps(public_report(report)) if args.json else format_report(report))
    return 0 if report["passed"] else 1


def run_show_config(args) -> int:
    print(dump_scenario(load_scenario(args.scenario)), end="")
    return 0


def make_parser() -> argparse.ArgumentParser:
    from safl.systems.factory import CONTROLLERS

    parser = argparse.ArgumentParser(prog="safl", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    names = available_scenarios()

    p = sub.add_parser("simulate", help="simulate one scenario, write the log, figures and metrics")
    p.add_argument("--scenario", default="known-jacobian", choices=names)
    p.add_argument("--controller", choices=sorted(CONTROLLERS), help="override the scenario's controller")
    p.add_argument("--config", help="YAML file whose keys override the scenario's")
    p.add_argument("--duration", type=float, help="simulated time [s]")
    p.add_argument("--seed", type=int, help="seed of the initial estimates")
    p.add_argument("--out", default="safl-out", help="output folder")
    p.add_argument("--json", action="store_true", help="print one JSON object of metrics")
    p.set_defaults(func=run_simulate)

    p = sub.add_parser("reproduce", help="Section VI: Table II (+ extra rows) and Figs. 2-7 in one folder")
    p.add_argument("--out", default="safl-reproduce", help="output folder")
    p.add_argument("--duration", type=float, help="simulated time per run [s] (default: the scenarios' 60 s)")
    p.add_argument("--seeds", type=int, default=1, help="initial-estimate seeds 0..N-1 (mean ± std)")
    p.add_argument("--mode", choices=["ideal", "sim-to-real"], default="ideal",
                   help="sim-to-real: 1 kHz sampled controller, 12-bit encoders, estimated velocity, torque limit")
    p.set_defaults(func=run_reproduce)

    p = sub.add_parser("montecarlo", help="N seeds in parallel worker processes; resumable; summary")
    p.add_argument("--scenario", default="known-jacobian", choices=names)
    p.add_argument("--seeds", type=int, required=True, help="number of seeds N (seeds 0..N-1)")
    p.add_argument("--workers", type=int, default=1, help="worker processes K")
    p.add_argument("--out", default="safl-montecarlo", help="output folder (rerun to resume)")
    p.add_argument("--controller", choices=sorted(CONTROLLERS), help="override the scenario's controller")
    p.add_argument("--config", help="YAML file whose keys override the scenario's")
    p.add_argument("--duration", type=float, help="simulated time per run [s]")
    p.add_argument("--vary", action="append", metavar="FIELD=LO:HI", help="draw a fault field per seed")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--backend", choices=["local", "dask"], default="local",
                   help="local process pool, or Dask (optional extra safl[dask])")
    p.add_argument("--scheduler", help="dask: scheduler address (default: a LocalCluster of --workers)")
    p.set_defaults(func=run_montecarlo)

    p = sub.add_parser("check-lyapunov", help="Lyapunov/UUB analysis (V1, V2, V_s) of a run: proof vs simulation")
    p.add_argument("--scenario", default="known-jacobian", choices=["known-jacobian", "uncertain-jacobian", "redundant"])
    p.add_argument("--duration", type=float, help="simulated time [s] (default: the scenario's)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_check_lyapunov)

    p = sub.add_parser("show-config", help="print the full scenario YAML")
    p.add_argument("--scenario", default="known-jacobian", choices=names)
    p.set_defaults(func=run_show_config)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = make_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, TypeError) as err:
        print(f"safl: error: {err}", file=sys.stderr)
        return 2
    except RuntimeError as err:
        print(f"safl: simulation failed: {err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
