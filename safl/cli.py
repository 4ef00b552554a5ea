"""The ``safl`` command line: simulate, reproduce, montecarlo, check-lyapunov, show-config.

Every command checks its whole input first (scenario fields, ``--config`` file, ``--out``
folder, cost of the run) and stops with one line naming the bad field and exit code 2
before any work starts. A run stopped by a guard (task error beyond
``max_task_error_m``, a non-finite state, a singular Jacobian) prints one line with the
time, the signal and the threshold, and exits with code 1. Ctrl-C exits with code 130
(``montecarlo`` keeps the finished seeds and says so). The reusable functions are
:func:`run_simulate` & co.; :func:`main` is the thin argument layer.
"""

from __future__ import annotations

import argparse
import functools
import json
import re
import sys
import time
import warnings
from pathlib import Path

from safl import interrupts
from safl.args import Parser, add_controller_arg, add_scenario_args, integer, number, one_line
from safl.exit_codes import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK
from safl.jsonio import dumps
from safl.models.scenarios.catalog import available_scenarios, describe_scenario
from safl.systems.control.names import CONTROLLER_NAMES
from safl.systems.engines import ENGINES


class _Lazy:
    """A module imported on first use: ``safl --help`` and a bad argument answer before pydrake
    is loaded (main() parses the arguments first)."""

    def __init__(self, name: str):
        self._name = name

    def __getattr__(self, attr: str):
        import importlib

        return getattr(importlib.import_module(self._name), attr)


_validation = _Lazy("safl.models.scenarios.validation")
_scenario_io = _Lazy("safl.models.scenarios.io")
_schema = _Lazy("safl.models.scenarios.schema")

#: optional packages -> the extra of safl that installs them (a missing one: one line, exit 2)
EXTRAS = {
    "mujoco": "mujoco",
    "pinocchio": "oracle",
    "example-robot-data": "robots",
    "example_robot_data": "robots",
    "trimesh": "robots",
    "dask": "dask",
    "distributed": "dask",
    "ruckig": "peers",
}


class _Stopped(Exception):
    """A command's own clean stop with an exit code and one line."""

    def __init__(self, code: int, line: str):
        super().__init__(line)
        self.code = code


def _guard_line(err) -> str:
    """Drake's 'Simulator stopped at time ... because ... failed with message: "..."' -> the
    guard's own message (time, signal, threshold)."""
    text = one_line(err)
    m = re.search(r'failed with message: "(.*)"', text)
    head = text.split(": Simulator stopped")[0] if "Simulator stopped" in text else ""
    if m:
        return f"{m.group(1)} ({head.strip()})" if head else m.group(1)
    return text


def _scenario_from_args(args):
    """The scenario named by ``--scenario`` with ``--config`` and the flags applied, fully
    validated (fields, cost, trajectory start) before any work."""
    scenario = _scenario_io.load_scenario(args.scenario, overrides=getattr(args, "config", None), validate=False)
    if getattr(args, "controller", None):
        scenario.controller = args.controller
    if getattr(args, "duration", None) is not None:
        scenario.duration_s = args.duration
    if getattr(args, "seed", None) is not None:
        scenario.seed = args.seed
    if getattr(args, "engine", None) is not None:
        scenario.engine = args.engine
    if getattr(args, "sampled", None) is not None:
        _schema.use_sampled_loop(scenario, args.sampled)
    scenario = _schema.engine_rule(scenario)  # the scenario package's rule: MuJoCo samples a continuous controller
    _validation.validate_scenario(scenario)  # once per run (the builder's call finds it validated)
    if scenario.engine == "mujoco":  # the viewers draw the Drake plant's scene graph, absent then
        for flag in ("meshcat", "html"):
            if getattr(args, flag, None):
                raise _validation.ConfigError(f"--{flag}: not supported with engine mujoco (yet); use engine drake")
    _validation.check_cost(scenario, force=getattr(args, "force", False))
    offset = _validation.initial_offset(scenario)
    if offset > _validation.START_OFFSET_WARN_M:
        print(
            f"safl: warning: the trajectory starts {offset * 1e3:.3g} mm from the arm's initial end effector "
            f"(robot.q0); the run begins with that error and a torque spike",
            file=sys.stderr,
        )
    return scenario


def _check_mode(args, scenario) -> bool:
    """``--check``: print the work estimate and stop (nothing is simulated or written)."""
    if not getattr(args, "check", False):
        return False
    c = _validation.estimate_cost(scenario)
    head = f"ok: scenario '{scenario.name}' ({scenario.controller}, {scenario.law.name}), {scenario.duration_s:g} s; "
    if c["discrete"]:
        print(
            f"{head}{c['rules']} rules, {c['states']} discrete states, the discrete loop: "
            f"{c['discrete_updates']:.3g} updates (plant steps and controller samples), 0 derivative evaluations"
        )
    else:
        print(
            f"{head}{c['rules']} rules, {c['states']} continuous states, >= {c['min_steps']:.3g} integrator steps, "
            f"~{c['expected_evaluations']:.3g} derivative evaluations"
        )
    return True


def _progress_line(duration_s: float):
    """A ``progress(t)`` that rewrites one stderr line: simulated time, elapsed, time left."""
    t_wall = time.perf_counter()

    def progress(t):
        elapsed = time.perf_counter() - t_wall
        left = elapsed * (duration_s - t) / t if t > 0 else float("nan")
        print(
            f"\r  simulated {t:7.2f} / {duration_s:g} s, {elapsed:5.0f} s elapsed, ~{left:5.0f} s left",
            end="",
            file=sys.stderr,
            flush=True,
        )

    return progress


def run_simulate(args) -> int:
    """``safl simulate``: one run -> log, figures and ``metrics.json`` in ``--out``."""
    from safl.analysis.runs.metrics import compute_metrics
    from safl.analysis.runs.report import write_run_outputs
    from safl.analysis.runs.simulation import SimulationDivergedError, simulate

    out = _validation.check_output_dir(args.out)
    html = _validation.check_output_file(args.html, "--html") if args.html else None
    scenario = _scenario_from_args(args)
    if _check_mode(args, scenario):
        return EXIT_OK
    progress = (lambda t: None) if args.json else _progress_line(scenario.duration_s)

    try:
        if args.meshcat:
            from safl.analysis.views.visualize import simulate_live

            res, _ = simulate_live(scenario, print_url=lambda s: print(s, file=sys.stderr), progress=progress)
        else:
            res = simulate(scenario, progress=progress, keep_diagram=html is not None)
    except SimulationDivergedError as err:
        if not args.json:
            print(file=sys.stderr)
        raise _Stopped(EXIT_FAILED, f"safl: run stopped: {_guard_line(err)}; nothing written") from None
    except KeyboardInterrupt:  # outside the integration (building, writing): nothing to keep
        interrupts.clear()
        raise _Stopped(EXIT_INTERRUPTED, "safl: interrupted; nothing written") from None
    if not args.json:
        print(file=sys.stderr)
    metrics = compute_metrics(res)
    out.mkdir(parents=True, exist_ok=True)
    paths = write_run_outputs(res, out, metrics=metrics, figures=not args.no_plots)
    (out / "metrics.json").write_text(dumps(metrics, indent=2) + "\n")
    if html is not None:
        from safl.analysis.views.visualize import write_html_replay

        paths["replay"] = write_html_replay(res, html)
    if args.json:
        print(dumps(metrics))
    else:
        for k, v in metrics.items():
            print(f"{k:>28}: {v}")
        print(f"wrote {', '.join(str(p) for p in paths.values())}, {out / 'metrics.json'}")
    if res.interrupted:
        raise _Stopped(
            EXIT_INTERRUPTED,
            f"safl: interrupted at t = {res.sim_time_s:.6g} s of {scenario.duration_s:g} s; "
            f"the partial run is written to {out}",
        )
    return EXIT_OK


def run_reproduce(args) -> int:
    """``safl reproduce``: Table II + Figs. 2-7 of Section VI (:mod:`safl.analysis.studies.reproduce`)."""
    from safl.analysis.studies.reproduce import reproduce

    out = _validation.check_output_dir(args.out)
    if args.duration is not None and args.duration > _validation.MAX_DURATION_S and not args.force:
        raise _validation.ConfigError(
            f"--duration: {args.duration:g} s per run is beyond the supported "
            f"{_validation.MAX_DURATION_S:g} s; pass --force to run anyway"
        )
    result = reproduce(out, duration=args.duration, seeds=args.seeds, mode=args.mode)
    per_run = (
        f"{args.duration if args.duration is not None else _scenario_io.load_scenario('known-jacobian').duration_s:g} s"
    )
    print(f"Table II: {len(result.rows)} rows x {args.seeds} seed(s), {per_run} per run; the paper's orderings:")
    print("\n".join(result.orderings))
    print(
        f"wrote {Path(out) / 'index.md'} (the table, these lines, Figs. 2-7 and the replays); "
        f"table2.md, table2.csv, runs.csv in {Path(out)}"
    )
    failed = [r for r in result.runs if r.status != "ok"]
    if failed:
        for r in failed:
            print(f"safl: run stopped: row {r.row} seed {r.seed}: {_guard_line(r.status)}", file=sys.stderr)
        raise _Stopped(
            EXIT_FAILED,
            f"safl: {len(failed)} of {len(result.runs)} runs stopped by a guard (status in {Path(out) / 'runs.csv'})",
        )
    return EXIT_OK


def _engine_scenarios(text: str) -> tuple:
    """``--scenarios`` of the engines study: committed scenario names or ``own-arm:NAME``."""
    from safl.analysis.studies.named import OWN_ARM_EXAMPLES

    names = tuple(n.strip() for n in text.split(",") if n.strip())
    valid = set(available_scenarios()) | {f"own-arm:{n}" for n in OWN_ARM_EXAMPLES}
    bad = [n for n in names if n not in valid]
    if bad or not names:
        raise _validation.ConfigError(f"--scenarios: unknown {bad}; expected names of {sorted(valid)}")
    return names


def run_peers_command(args) -> int:
    """``safl study peers``: the AFL against the field's controllers under model error
    (:mod:`safl.analysis.studies.peers`)."""
    from safl.analysis.studies.peers import (
        PEER_CONTROLLERS,
        RUNS_FILE,
        STUDY_DURATION_S,
        STUDY_ONLY_CONTROLLERS,
        headline,
        headline_markdown,
        markdown,
        parse_conditions,
        plot_error_by_condition,
        plot_pickup,
        read_runs,
        run_peers_study,
        wins_lines,
    )

    for flag in ("scenarios", "periods", "delays"):
        if getattr(args, flag):
            raise _validation.ConfigError(f"--{flag}: not an option of the 'peers' study")
    if args.headline:  # the headline of finished studies: no runs
        summaries = []
        for folder in (f.strip() for f in args.headline.split(",") if f.strip()):
            path = Path(folder) / "summary.json"
            try:
                summaries.append(json.loads(path.read_text()))
            except (OSError, ValueError) as err:
                raise _validation.ConfigError(
                    f"--headline: {path}: not a readable summary.json of safl study peers ({type(err).__name__})"
                ) from None
        try:
            table = headline(summaries)
        except (ValueError, KeyError, TypeError) as err:
            raise _validation.ConfigError(f"--headline: {err}") from None
        print(dumps(table) if args.json else headline_markdown(table))
        return 0
    try:
        conditions = parse_conditions(args.conditions or "exact")
    except ValueError as err:
        raise _validation.ConfigError(str(err)) from None
    if not 1 <= args.seeds <= 1000:
        raise _validation.ConfigError(f"--seeds: must be in [1, 1000], got {args.seeds}")
    if not 1 <= args.workers <= 256:
        raise _validation.ConfigError(f"--workers: must be in [1, 256], got {args.workers}")
    duration = STUDY_DURATION_S if args.duration is None else args.duration
    if not 10.0 < duration <= _validation.MAX_DURATION_S:
        raise _validation.ConfigError(
            f"--duration: must be in (10, {_validation.MAX_DURATION_S:g}] s (the figures are taken after 10 s), "
            f"got {duration:g}"
        )
    controllers = PEER_CONTROLLERS
    if args.controllers:
        controllers = tuple(c.strip() for c in args.controllers.split(","))
        valid = (*CONTROLLER_NAMES, *STUDY_ONLY_CONTROLLERS)
        bad = [c for c in controllers if c not in valid]
        if bad:
            raise _validation.ConfigError(f"--controllers: unknown {bad}; expected names of {sorted(valid)}")
    scenario = _scenario_io.load_scenario(args.scenario, overrides=args.config, validate=False)
    scenario.duration_s = duration
    _validation.validate_scenario(scenario)
    out = _validation.check_output_dir(args.out)
    log = None if args.json else (lambda line: print(line, file=sys.stderr, flush=True))
    summary = run_peers_study(
        scenario,
        out,
        conditions=conditions,
        seeds=args.seeds,
        controllers=controllers,
        duration_s=duration,
        workers=args.workers,
        backend=args.backend,
        log=log,
    )
    plot_error_by_condition(summary, out / "error_by_condition.png")
    plot_pickup(read_runs(out / RUNS_FILE), out / "payload_pickup.png", summary["scenario"])
    if args.json:
        print(dumps(summary))
    else:
        print(markdown(summary))
        print(
            f"wrote {out / 'runs.jsonl'}, {out / 'table.md'}, {out / 'summary.json'}, {out / 'error_by_condition.png'}"
        )
    print("\n".join(["where each controller wins:", *wins_lines(summary)]), file=sys.stderr)
    return EXIT_OK


def run_study_command(args) -> int:
    """``safl study NAME``: one named study (:mod:`safl.analysis.studies.named`)."""
    if args.name == "peers":
        return run_peers_command(args)
    from safl.analysis.studies.named import run_named_study

    for flag in ("conditions", "config"):
        if getattr(args, flag):
            raise _validation.ConfigError(f"--{flag}: only for the 'peers' study, not {args.name!r}")

    out = _validation.check_output_dir(args.out)
    kw = {}
    if args.duration is not None:
        if args.duration > _validation.MAX_DURATION_S:
            raise _validation.ConfigError(
                f"--duration: {args.duration:g} s per run is beyond the supported {_validation.MAX_DURATION_S:g} s"
            )
        kw["duration"] = args.duration
    if args.controllers:
        names = tuple(c.strip() for c in args.controllers.split(","))
        bad = [c for c in names if c not in CONTROLLER_NAMES]
        if bad:
            raise _validation.ConfigError(f"--controllers: unknown {bad}; expected names of {sorted(CONTROLLER_NAMES)}")
        kw["controllers"] = names
    if args.scenarios:
        if args.name != "engines":
            raise _validation.ConfigError(f"--scenarios: only for the 'engines' study, not {args.name!r}")
        kw["scenarios"] = _engine_scenarios(args.scenarios)
    if args.name != "stability" and (args.periods or args.delays):
        raise _validation.ConfigError(f"--periods / --delays: only for the 'stability' study, not {args.name!r}")
    try:
        if args.periods:
            kw["periods"] = tuple(float(v) for v in args.periods.split(","))
        if args.delays:
            kw["delays"] = tuple(int(v) for v in args.delays.split(","))
    except ValueError:
        raise _validation.ConfigError(
            "--periods / --delays: expected comma-separated numbers, e.g. 1e-3,2e-3 and 0,1"
        ) from None
    if any(not (0 < v <= 0.1) for v in kw.get("periods", ())):
        raise _validation.ConfigError(f"--periods: each period must be in (0, 0.1] s, got {kw['periods']}")
    if any(d not in (0, 1) for d in kw.get("delays", ())):
        raise _validation.ConfigError(f"--delays: each delay must be 0 or 1 samples, got {kw['delays']}")
    rows, table = run_named_study(args.name, out, **kw)
    print(table.read_text())
    print(f"wrote {out / 'rows.jsonl'}, {table}")
    return EXIT_OK


def run_montecarlo(args) -> int:
    """``safl montecarlo``: seeds in K worker processes, resumable (:mod:`safl.analysis.runs.montecarlo`)."""
    from safl.analysis.runs.montecarlo import StudyInterrupted, format_summary, parse_vary, run_study

    seeds = _validation.parse_seeds(args.seeds)
    out = _validation.check_output_dir(args.out)
    vary = parse_vary(args.vary)
    scenario = _scenario_from_args(args)
    if _check_mode(args, scenario):
        return EXIT_OK
    try:
        summary = run_study(
            scenario,
            seeds,
            workers=args.workers,
            out=out,
            vary=vary,
            progress=not args.no_progress,
            backend=args.backend,
            scheduler=args.scheduler,
        )
    except StudyInterrupted as err:
        raise _Stopped(EXIT_INTERRUPTED, f"safl: {err}") from None
    print(format_summary(summary))
    print(f"wrote {out / 'runs.jsonl'}, {out / 'summary.json'}")
    bad = summary["count"] - summary["count_bounded"]
    if bad:
        raise _Stopped(
            EXIT_FAILED,
            f"safl: {bad} of {summary['count']} seeds failed "
            f"(seeds {summary['unbounded_seeds']}; status and reason in {out / 'runs.jsonl'})",
        )
    return EXIT_OK


def run_check_lyapunov(args) -> int:
    """``safl check-lyapunov``: the Lyapunov/UUB analysis of one run."""
    from safl.analysis.bounds.uub import check_lyapunov, format_report, public_report

    scenario = _scenario_io.load_scenario(args.scenario, overrides=args.config, validate=False)
    if args.duration is not None:
        scenario.duration_s = args.duration
    _validation.validate_scenario(scenario)
    _validation.check_cost(scenario)
    if scenario.robot.task == "pose":  # V_e = |e_p|^2/2 + 2 L^2 (1 - eta_e) (analysis/bounds/pose_lyapunov.py)
        from safl.analysis.bounds.pose_lyapunov import check_pose_lyapunov, format_pose_report

        report = check_pose_lyapunov(scenario, progress=None if args.json else _progress_line(scenario.duration_s))
        if not args.json:
            print(file=sys.stderr)
        print(dumps(public_report(report)) if args.json else format_pose_report(report))
        return EXIT_OK if report["passed"] else EXIT_FAILED
    report = check_lyapunov(
        scenario, duration_s=args.duration, progress=None if args.json else _progress_line(scenario.duration_s)
    )
    if not args.json:
        print(file=sys.stderr)
    print(dumps(public_report(report)) if args.json else format_report(report))
    return EXIT_OK if report["passed"] else EXIT_FAILED


def run_arm(args) -> int:
    """``safl arm``: what safl derives for your arm and a short AFL and PD-only run
    (:mod:`safl.analysis.studies.arm_check`); exit 0 when the AFL tracks, 1 when not."""
    from safl.analysis.studies.arm_check import arm_report, format_arm_report

    if args.duration is not None and not args.duration > 10.0:
        raise ValueError(
            f"--duration: expected more than 10 s (the error is measured after 10 s), got {args.duration:g}"
        )
    report = arm_report(args.urdf, args.frame, duration_s=args.duration or 12.0, run=not args.no_run)
    print(dumps(report) if args.json else format_arm_report(report))
    return EXIT_OK if args.no_run or report.get("verdict") == "tracks" else EXIT_FAILED


def run_show_config(args) -> int:
    """``safl show-config``: the full scenario YAML (every field, defaults included)."""
    print(_scenario_io.dump_scenario(_scenario_io.load_scenario(args.scenario, overrides=args.config)), end="")
    return EXIT_OK


@functools.lru_cache(maxsize=1)
def _scenario_list() -> str:
    names = available_scenarios()
    width = max(len(n) for n in names)
    return "\n".join(f"  {n:<{width}}  {describe_scenario(n)}" for n in names)


#: the text of ``safl --help`` above the commands
DESCRIPTION = """\
Self-adjusting fuzzy task-space control of robot manipulators (Yilmaz et al., IEEE TIE
2021), simulated with Drake. Each command runs a frozen scenario (a YAML file shipped with
safl); change fields with --config FILE.yaml (only the keys you give are changed)."""

#: the text of ``safl --help`` below the commands (``{scenarios}``: the committed scenarios)
EPILOG_TEMPLATE = """\
scenarios (--scenario NAME; print one in full with `safl show-config --scenario NAME`):
{scenarios}

examples:
  safl simulate --scenario known-jacobian --duration 10
  safl simulate --scenario known-jacobian-sim-to-real --json
  safl montecarlo --scenario known-jacobian --seeds 100:120 --workers 2 --duration 10
  safl reproduce --duration 10 --out table2

exit codes: 0 done, 1 a run stopped by a guard (one line: time, signal, threshold),
2 bad input (one line naming the field and its valid range; nothing is run or written),
130 interrupted (Ctrl-C)."""


def _add_engine_args(p) -> None:
    """``--engine`` and ``--sampled`` (simulate, montecarlo)."""
    p.add_argument(
        "--engine",
        choices=ENGINES,
        metavar="NAME",
        help=f"replace the scenario's physics engine: {', '.join(ENGINES)} (mujoco: mj_step, implicitfast, "
        "at robot.time_step or 1 ms when that is 0; a continuous controller is then sampled at that step, "
        "as --sampled does)",
    )
    p.add_argument(
        "--sampled",
        type=number("--sampled"),
        metavar="PERIOD",
        help="run the discrete loop of a real arm: the plant stepped and the controller sampled every PERIOD "
        "seconds (sets robot.time_step and sim_to_real.period_s, e.g. 1e-3); the same sampled controller and "
        "event order on either --engine",
    )


def make_parser() -> argparse.ArgumentParser:
    """The ``safl`` argument parser (subcommands with user-facing help)."""
    import safl

    names = available_scenarios()
    fmt = argparse.RawDescriptionHelpFormatter
    parser = Parser(
        prog="safl",
        description=DESCRIPTION,
        formatter_class=fmt,
        epilog=EPILOG_TEMPLATE.format(scenarios=_scenario_list()),
    )
    parser.add_argument("--version", action="version", version=f"safl {safl.__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=Parser)
    controllers = sorted(CONTROLLER_NAMES)
    force_help = (
        "run even when the work estimate is beyond the supported limits (e.g. > 2000 rules, "
        "> 1e4 s simulated, > 2e7 integrator steps, adaptation gains > 1e4)"
    )

    p = sub.add_parser(
        "simulate",
        help="run one scenario; write the log, figures and metrics",
        formatter_class=fmt,
        description="Simulate one scenario and write its time series (log.npz), figures and metrics.json "
        "to --out. Prints the metrics (or one JSON object with --json).",
        epilog="scenarios:\n" + _scenario_list(),
    )
    add_scenario_args(p, names)
    add_controller_arg(p, controllers)
    p.add_argument("--duration", type=number("--duration"), metavar="SECONDS", help="simulated time [s], > 0")
    p.add_argument(
        "--seed", type=integer("--seed", 0), metavar="N", help="seed of the random initial estimates (integer >= 0)"
    )
    _add_engine_args(p)
    p.add_argument("--out", default="safl-out", metavar="DIR", help="output folder (default: %(default)s)")
    p.add_argument("--json", action="store_true", help="print one JSON object of metrics (null = undefined)")
    p.add_argument(
        "--no-plots",
        action="store_true",
        help="write the log and metrics only, no figures (faster: matplotlib is not imported)",
    )
    p.add_argument(
        "--meshcat",
        action="store_true",
        help="show the run live in Meshcat (prints the URL; the viewer's publish events cap the "
        "integrator step, so figures may differ from a plain run at the integrator tolerance)",
    )
    p.add_argument(
        "--html",
        metavar="FILE",
        help="also write a self-contained HTML replay of the run (arm, desired and actual path)",
    )
    p.add_argument(
        "--check", action="store_true", help="only validate the input and print the work estimate; simulate nothing"
    )
    p.add_argument("--force", action="store_true", help=force_help)
    p.set_defaults(func=run_simulate)

    p = sub.add_parser(
        "reproduce",
        help="Section VI: Table II and Figs. 2-7 in one folder",
        formatter_class=fmt,
        description="Run the paper's Table II rows (and extra rows: effort-matched NN, PD, computed torque) "
        "on the known-jacobian and uncertain-jacobian scenarios; write table2.csv/.md, runs.csv, "
        "Figs. 2-7 and index.md to --out.",
    )
    p.add_argument("--out", default="safl-reproduce", metavar="DIR", help="output folder (default: %(default)s)")
    p.add_argument(
        "--duration",
        type=number("--duration"),
        metavar="SECONDS",
        help="simulated time per run [s] (default: the scenarios' 60 s)",
    )
    p.add_argument(
        "--seeds",
        type=integer("--seeds", 1, 10**6),
        default=1,
        metavar="N",
        help="number of initial-estimate seeds 0..N-1; the table shows mean and std (default: 1)",
    )
    p.add_argument(
        "--mode",
        choices=["ideal", "sim-to-real"],
        default="ideal",
        help="sim-to-real: 1 kHz sampled controller, 12-bit encoders, estimated velocity, torque limit",
    )
    p.add_argument("--force", action="store_true", help="allow a --duration beyond the supported 1e4 s")
    p.set_defaults(func=run_reproduce)

    p = sub.add_parser(
        "montecarlo",
        help="many seeds in parallel worker processes; resumable; summary",
        formatter_class=fmt,
        description="Run one scenario for many initial-estimate seeds (optionally drawing plant faults per "
        "seed) in worker processes. Each finished seed is appended to DIR/runs.jsonl (a failed "
        "seed with its status and reason); rerunning the same command resumes. The summary "
        "(mean, std, worst) goes to DIR/summary.json.",
        epilog="scenarios:\n" + _scenario_list(),
    )
    add_scenario_args(p, names)
    _add_engine_args(p)
    p.add_argument(
        "--seeds",
        required=True,
        metavar="SPEC",
        help="N (seeds 0..N-1), A:B (seeds A..B-1, e.g. 100:120) or a list a,b,c (e.g. 3,7,11)",
    )
    p.add_argument(
        "--workers", type=integer("--workers", 1, 1024), default=1, metavar="K", help="worker processes (default: 1)"
    )
    p.add_argument(
        "--out",
        default="safl-montecarlo",
        metavar="DIR",
        help="output folder; rerun the same command to resume (default: %(default)s)",
    )
    add_controller_arg(p, controllers)
    p.add_argument("--duration", type=number("--duration"), metavar="SECONDS", help="simulated time per run [s]")
    p.add_argument(
        "--vary",
        action="append",
        metavar="FIELD=LO:HI",
        help="draw the fault field FIELD uniformly in [LO, HI] per seed (e.g. link_mass_scale=0.7:1.3); repeatable",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--backend",
        choices=["local", "dask"],
        default="local",
        help="local process pool (default), or Dask (needs the optional extra safl[dask])",
    )
    p.add_argument("--scheduler", metavar="ADDRESS", help="dask: scheduler address (default: a local cluster)")
    p.add_argument("--check", action="store_true", help="only validate the input and print the work estimate")
    p.add_argument("--force", action="store_true", help=force_help)
    p.set_defaults(func=run_montecarlo)

    p = sub.add_parser(
        "study",
        help="named studies: sampling stability, sim-to-real effects, robustness to plant faults",
        formatter_class=fmt,
        description="Run one named study (analysis/studies/named.py): 'stability' sweeps the sampled controller's "
        "period and delay; 'sim-to-real' switches each sim-to-real effect on alone, then all; "
        "'robustness' adds plant faults (payload, link masses, friction); 'engines' runs every spatial "
        "scenario and the own-arm examples on Drake's and MuJoCo's 1 ms plant with the same sampled "
        "controller (and Drake's continuous loop for reference). Rows go to DIR/rows.jsonl "
        "as they finish, the table to DIR/table.md. 'peers' runs the AFL and the field's task-space "
        "controllers (OSC, Cartesian impedance, Slotine-Li, computed torque on the nominal model) "
        "in conditions of model error (analysis/studies/peers.py, docs/peers.md); resumable.",
    )
    p.add_argument(
        "name",
        choices=["stability", "sim-to-real", "robustness", "engines", "peers"],
        metavar="STUDY",
        help="stability, sim-to-real, robustness, engines or peers",
    )
    add_scenario_args(p, names, default="panda-pose")  # peers: the scenario (and --config, e.g. own-arm:z1)
    p.add_argument(
        "--conditions",
        metavar="A,B",
        help="peers: exact, payload-0.5kg, payload-1kg, payload-2kg, payload-0.5kg-pickup, payload-1kg-pickup, "
        "payload-2kg-pickup, mass-20pct, friction, mass-20pct-per-link, rotor-inertia, sensor-chain (default: exact)",
    )
    p.add_argument(
        "--seeds", type=integer("--seeds", 1, 10**6), default=3, metavar="N", help="peers: seeds 0..N-1 (default: 3)"
    )
    p.add_argument(
        "--workers",
        type=integer("--workers", 1, 1024),
        default=1,
        metavar="K",
        help="peers: worker processes (default: 1)",
    )
    p.add_argument("--backend", choices=["local", "dask"], default="local", help="peers: where the runs go")
    p.add_argument("--json", action="store_true", help="peers: print one JSON object (the summary)")
    p.add_argument(
        "--headline",
        metavar="DIR1,DIR2",
        help="peers: print the headline (per condition the best controller and the AFL's ratio to it) of "
        "finished studies' folders (their summary.json); runs nothing",
    )
    p.add_argument("--out", default="safl-study", metavar="DIR", help="output folder (default: %(default)s)")
    p.add_argument("--duration", type=number("--duration"), metavar="SECONDS", help="simulated time per run [s]")
    p.add_argument("--controllers", metavar="A,B", help=f"comma-separated, of: {', '.join(controllers)}")
    p.add_argument("--periods", metavar="T1,T2", help="stability: sampling periods [s], e.g. 1e-3,2e-3")
    p.add_argument("--delays", metavar="D1,D2", help="stability: delays [samples], 0 and/or 1")
    p.add_argument(
        "--scenarios",
        metavar="A,B",
        help="engines: comma-separated scenarios (committed names, or own-arm:xarm7 / own-arm:z1 for "
        "examples/own_arm; default: all spatial scenarios and both examples)",
    )
    p.set_defaults(func=run_study_command)

    lyap = ["known-jacobian", "uncertain-jacobian", "redundant", "panda-pose", "ur5-pose"]
    p = sub.add_parser(
        "check-lyapunov",
        help="Lyapunov/UUB analysis of a run: the proofs' bounds vs simulation",
        description="Simulate a scenario and check the Lyapunov functions V1, V2, V_s and the "
        "ultimate bounds of the proofs against the run (exit code 1 if a check fails).",
    )
    add_scenario_args(p, lyap)
    p.add_argument(
        "--duration", type=number("--duration"), metavar="SECONDS", help="simulated time [s] (default: the scenario's)"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_check_lyapunov)

    p = sub.add_parser(
        "show-config",
        help="print a scenario's full YAML (every field)",
        description="Print the full YAML of a scenario (with --config applied): a starting "
        "point for your own --config file.",
        formatter_class=fmt,
        epilog="scenarios:\n" + _scenario_list(),
    )
    add_scenario_args(p, names)
    p.set_defaults(func=run_show_config)

    p = sub.add_parser(
        "arm",
        help="check your arm: what safl derives from its URDF and a short AFL / PD-only run",
        description="Load your arm from its URDF and the end-effector link alone and print what safl "
        "derives (joints and limits, masses, reach, q0 and its sigma_min, the gains with their stability "
        "margins, the predicted sag before learning), then run the AFL and PD only on the default circle "
        "and print the verdict. Exit 0: the AFL tracks; 1: it does not; 2: the file cannot be used.",
        formatter_class=fmt,
    )
    p.add_argument("--urdf", required=True, metavar="FILE", help="your arm's URDF (a path or a package:// URL)")
    p.add_argument("--frame", required=True, metavar="LINK", help="the link that carries the task point")
    p.add_argument("--duration", type=number("--duration"), metavar="SECONDS", help="simulated time (default 12 s)")
    p.add_argument("--no-run", action="store_true", help="only the derived figures, no simulation")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_arm)

    from safl.robot_cli import add_robot_commands  # safl drive, safl station (docs/robot.md)

    add_robot_commands(sub, names)
    return parser


def _warning_line(message, category, filename, lineno, line=None) -> str:
    """Python warnings (e.g. an old scenario format converted on load) as one line on stderr."""
    return f"safl: warning: {message}\n"


def _missing_package_line(err: ModuleNotFoundError) -> str:
    """One line for a missing optional package: which, and the extra of safl that installs it."""
    name = (err.name or "").split(".")[0]
    extra = EXTRAS.get(name) or next((x for key, x in EXTRAS.items() if key in str(err)), None)
    if extra is None:
        return f"a required package is missing: {name or one_line(err)} (reinstall safl: pip install safl)"
    return f"this needs the optional package '{name}'; install it with pip install 'safl[{extra}]'"


def main(argv: list[str] | None = None) -> int:
    """Runs ``safl ARGV``; returns the exit code (0 done, 1 stopped by a guard or failed,
    2 bad input, 130 interrupted). Every error is one line on stderr."""
    # Ctrl-C from here to the start of the work (importing pydrake, numba) is latched and
    # honoured by arm() in one line; from then on it raises at once, and one that a callback
    # swallows (numba loading a kernel) stops a simulation after its next step (safl.interrupts)
    interrupts.install(defer=True)
    try:
        parser = make_parser()
        args = parser.parse_args(argv)
        from safl.analysis.runs.simulation import SimulationDivergedError

        interrupts.arm()
    except SystemExit as stop:  # --help, --version, or a usage error (already printed)
        interrupts.arm(raise_pending=False)
        return int(stop.code or 0) if not isinstance(stop.code, str) else EXIT_BAD_INPUT
    except KeyboardInterrupt:
        interrupts.clear()
        print("safl: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED

    warnings.formatwarning = _warning_line
    try:
        return args.func(args)
    except _Stopped as stop:
        print(str(stop), file=sys.stderr)
        return stop.code
    except SimulationDivergedError as err:
        print(f"safl: run stopped: {_guard_line(err)}", file=sys.stderr)
        return EXIT_FAILED
    except ModuleNotFoundError as err:
        print(f"safl: error: {_missing_package_line(err)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (ValueError, TypeError) as err:
        print(f"safl: error: {one_line(err)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except RuntimeError as err:
        print(f"safl: run failed: {_guard_line(err)}", file=sys.stderr)
        return EXIT_FAILED
    except OSError as err:
        name = f" {err.filename!r}" if getattr(err, "filename", None) else ""
        print(f"safl: error: cannot write{name}: {err.strerror or one_line(err)}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        interrupts.clear()
        print("safl: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
