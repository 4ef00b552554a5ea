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
import math
import re
import sys
import time
import warnings
from pathlib import Path

from safl import interrupts

# Ctrl-C while the imports below load pydrake is latched, not raised inside an extension
# module's initialization (an ImportError, or lost): main() honours it (safl.interrupts)
interrupts.install(defer=True)
from safl.jsonio import dumps  # noqa: E402
from safl.models import validation  # noqa: E402
from safl.models.scenario import (  # noqa: E402
    available_scenarios,
    describe_scenario,
    dump_scenario,
    load_scenario,
    validate_scenario,
)
from safl.systems.config import ENGINES, engine_step_s, use_sampled_loop  # noqa: E402

interrupts.arm(raise_pending=False)  # raising again (a latched one stays pending for main())

#: exit codes: success, a run stopped by a guard or a failed check, bad input, Ctrl-C
EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (``safl simulate: error: ...; see safl simulate --help``)."""

    def error(self, message):
        message = " ".join(message.split())
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class _Stopped(Exception):
    """A command's own clean stop with an exit code and one line."""

    def __init__(self, code: int, line: str):
        super().__init__(line)
        self.code = code


def _number(field: str, lo: float = 0.0, lo_open: bool = True):
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not (math.isfinite(v) and (v > lo if lo_open else v >= lo)):
            raise argparse.ArgumentTypeError(
                f"expected a finite number {'>' if lo_open else '>='} {lo:g}, got {text!r}"
            )
        return v

    return parse


def _integer(field: str, lo: int, hi: int = validation.MAX_SEED):
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer in [{lo}, {hi}], got {text!r}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"expected an integer in [{lo}, {hi}], got {text!r}")
        return v

    return parse


def _one_line(err) -> str:
    return " ".join(str(err).split())


def _guard_line(err) -> str:
    """Drake's 'Simulator stopped at time ... because ... failed with message: "..."' -> the
    guard's own message (time, signal, threshold)."""
    text = _one_line(err)
    m = re.search(r'failed with message: "(.*)"', text)
    head = text.split(": Simulator stopped")[0] if "Simulator stopped" in text else ""
    if m:
        return f"{m.group(1)} ({head.strip()})" if head else m.group(1)
    return text


def _scenario_from_args(args):
    """The scenario named by ``--scenario`` with ``--config`` and the flags applied, fully
    validated (fields, cost, trajectory start) before any work."""
    scenario = load_scenario(args.scenario, overrides=getattr(args, "config", None))
    if getattr(args, "controller", None):
        scenario.controller = args.controller
    if getattr(args, "duration", None) is not None:
        scenario.duration_s = args.duration
    if getattr(args, "seed", None) is not None:
        scenario.seed = args.seed
    if getattr(args, "engine", None) is not None:
        scenario.engine = args.engine
    if getattr(args, "sampled", None) is not None:
        use_sampled_loop(scenario, args.sampled)
    elif scenario.engine == "mujoco" and scenario.sim_to_real.period_s == 0:
        # MuJoCo steps in discrete time: its loop samples the controller at the engine's step (zero-order
        # hold), as a MuJoCo user's loop does and as Drake's 1 ms discrete plant does with --sampled
        # (a continuous controller beside a 1 ms plant restarts the integrator at every step)
        use_sampled_loop(scenario, engine_step_s(scenario))
    validate_scenario(scenario)
    if scenario.engine == "mujoco":  # the viewers draw the Drake plant's scene graph, absent then
        for flag in ("meshcat", "html"):
            if getattr(args, flag, None):
                raise validation.ConfigError(f"--{flag}: not supported with engine mujoco (yet); use engine drake")
    validation.check_cost(scenario, force=getattr(args, "force", False))
    offset = validation.initial_offset(scenario)
    if offset > validation.START_OFFSET_WARN_M:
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
    c = validation.estimate_cost(scenario)
    print(
        f"ok: scenario '{scenario.name}' ({scenario.controller}, {scenario.law.name}), {scenario.duration_s:g} s; "
        f"{c['rules']} rules, {c['states']} continuous states, >= {c['min_steps']:.3g} integrator steps, "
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
    from safl.analysis.metrics import compute_metrics
    from safl.analysis.report import write_run_outputs
    from safl.analysis.simulation import SimulationDivergedError, simulate

    out = validation.check_output_dir(args.out)
    html = validation.check_output_file(args.html, "--html") if args.html else None
    scenario = _scenario_from_args(args)
    if _check_mode(args, scenario):
        return EXIT_OK
    progress = (lambda t: None) if args.json else _progress_line(scenario.duration_s)

    try:
        if args.meshcat:
            from safl.analysis.visualize import simulate_live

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
        from safl.analysis.visualize import write_html_replay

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
    """``safl reproduce``: Table II + Figs. 2-7 of Section VI (:mod:`safl.analysis.reproduce`)."""
    from safl.analysis.reproduce import reproduce

    out = validation.check_output_dir(args.out)
    if args.duration is not None and args.duration > validation.MAX_DURATION_S and not args.force:
        raise validation.ConfigError(
            f"--duration: {args.duration:g} s per run is beyond the supported "
            f"{validation.MAX_DURATION_S:g} s; pass --force to run anyway"
        )
    result = reproduce(out, duration=args.duration, seeds=args.seeds, mode=args.mode)
    per_run = f"{args.duration if args.duration is not None else load_scenario('known-jacobian').duration_s:g} s"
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
    from safl.analysis.studies import OWN_ARM_EXAMPLES

    names = tuple(n.strip() for n in text.split(",") if n.strip())
    valid = set(available_scenarios()) | {f"own-arm:{n}" for n in OWN_ARM_EXAMPLES}
    bad = [n for n in names if n not in valid]
    if bad or not names:
        raise validation.ConfigError(f"--scenarios: unknown {bad}; expected names of {sorted(valid)}")
    return names


def run_study_command(args) -> int:
    """``safl study NAME``: one named study (:mod:`safl.analysis.studies`)."""
    from safl.analysis.studies import run_named_study
    from safl.systems.factory import CONTROLLERS

    out = validation.check_output_dir(args.out)
    kw = {}
    if args.duration is not None:
        if args.duration > validation.MAX_DURATION_S:
            raise validation.ConfigError(
                f"--duration: {args.duration:g} s per run is beyond the supported {validation.MAX_DURATION_S:g} s"
            )
        kw["duration"] = args.duration
    if args.controllers:
        names = tuple(c.strip() for c in args.controllers.split(","))
        bad = [c for c in names if c not in CONTROLLERS]
        if bad:
            raise validation.ConfigError(f"--controllers: unknown {bad}; expected names of {sorted(CONTROLLERS)}")
        kw["controllers"] = names
    if args.scenarios:
        if args.name != "engines":
            raise validation.ConfigError(f"--scenarios: only for the 'engines' study, not {args.name!r}")
        kw["scenarios"] = _engine_scenarios(args.scenarios)
    if args.name != "stability" and (args.periods or args.delays):
        raise validation.ConfigError(f"--periods / --delays: only for the 'stability' study, not {args.name!r}")
    try:
        if args.periods:
            kw["periods"] = tuple(float(v) for v in args.periods.split(","))
        if args.delays:
            kw["delays"] = tuple(int(v) for v in args.delays.split(","))
    except ValueError:
        raise validation.ConfigError(
            "--periods / --delays: expected comma-separated numbers, e.g. 1e-3,2e-3 and 0,1"
        ) from None
    if any(not (0 < v <= 0.1) for v in kw.get("periods", ())):
        raise validation.ConfigError(f"--periods: each period must be in (0, 0.1] s, got {kw['periods']}")
    if any(d not in (0, 1) for d in kw.get("delays", ())):
        raise validation.ConfigError(f"--delays: each delay must be 0 or 1 samples, got {kw['delays']}")
    rows, table = run_named_study(args.name, out, **kw)
    print(table.read_text())
    print(f"wrote {out / 'rows.jsonl'}, {table}")
    return EXIT_OK


def run_montecarlo(args) -> int:
    """``safl montecarlo``: seeds in K worker processes, resumable (:mod:`safl.analysis.montecarlo`)."""
    from safl.analysis.montecarlo import StudyInterrupted, format_summary, parse_vary, run_study

    seeds = validation.parse_seeds(args.seeds)
    out = validation.check_output_dir(args.out)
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
    from safl.analysis.uub import check_lyapunov, format_report, public_report

    scenario = load_scenario(args.scenario)
    if args.duration is not None:
        scenario.duration_s = args.duration
    validation.check_cost(scenario)
    if scenario.robot.task == "pose":  # V_e = |e_p|^2/2 + 2 L^2 (1 - eta_e) (analysis/pose_lyapunov.py)
        from safl.analysis.pose_lyapunov import check_pose_lyapunov, format_pose_report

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


def run_show_config(args) -> int:
    """``safl show-config``: the full scenario YAML (every field, defaults included)."""
    print(dump_scenario(load_scenario(args.scenario, overrides=args.config)), end="")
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


def _add_scenario_args(p, names, with_overrides: bool = True):
    p.add_argument(
        "--scenario",
        default="known-jacobian",
        choices=names,
        metavar="NAME",
        help=f"frozen scenario to run: {', '.join(names)} (default: %(default)s)",
    )
    if with_overrides:
        p.add_argument(
            "--config",
            metavar="FILE.yaml",
            help="YAML file whose keys replace the scenario's (e.g. 'duration_s: 5' or "
            "'gains: {K_r: [40, 10]}'); unknown keys are an error",
        )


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
        type=_number("--sampled"),
        metavar="PERIOD",
        help="run the discrete loop of a real arm: the plant stepped and the controller sampled every PERIOD "
        "seconds (sets robot.time_step and sim_to_real.period_s, e.g. 1e-3); the same sampled controller and "
        "event order on either --engine",
    )


def make_parser() -> argparse.ArgumentParser:
    """The ``safl`` argument parser (subcommands with user-facing help)."""
    import safl
    from safl.systems.factory import CONTROLLERS

    names = available_scenarios()
    fmt = argparse.RawDescriptionHelpFormatter
    parser = _Parser(
        prog="safl",
        description=DESCRIPTION,
        formatter_class=fmt,
        epilog=EPILOG_TEMPLATE.format(scenarios=_scenario_list()),
    )
    parser.add_argument("--version", action="version", version=f"safl {safl.__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=_Parser)
    controllers = sorted(CONTROLLERS)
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
    _add_scenario_args(p, names)
    p.add_argument(
        "--controller",
        choices=controllers,
        metavar="NAME",
        help=f"replace the scenario's compensator: {', '.join(controllers)}",
    )
    p.add_argument("--duration", type=_number("--duration"), metavar="SECONDS", help="simulated time [s], > 0")
    p.add_argument(
        "--seed", type=_integer("--seed", 0), metavar="N", help="seed of the random initial estimates (integer >= 0)"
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
        type=_number("--duration"),
        metavar="SECONDS",
        help="simulated time per run [s] (default: the scenarios' 60 s)",
    )
    p.add_argument(
        "--seeds",
        type=_integer("--seeds", 1, 10**6),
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
    _add_scenario_args(p, names)
    _add_engine_args(p)
    p.add_argument(
        "--seeds",
        required=True,
        metavar="SPEC",
        help="N (seeds 0..N-1), A:B (seeds A..B-1, e.g. 100:120) or a list a,b,c (e.g. 3,7,11)",
    )
    p.add_argument(
        "--workers", type=_integer("--workers", 1, 1024), default=1, metavar="K", help="worker processes (default: 1)"
    )
    p.add_argument(
        "--out",
        default="safl-montecarlo",
        metavar="DIR",
        help="output folder; rerun the same command to resume (default: %(default)s)",
    )
    p.add_argument(
        "--controller",
        choices=controllers,
        metavar="NAME",
        help=f"replace the scenario's compensator: {', '.join(controllers)}",
    )
    p.add_argument("--duration", type=_number("--duration"), metavar="SECONDS", help="simulated time per run [s]")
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
        description="Run one named study (analysis/studies.py): 'stability' sweeps the sampled controller's "
        "period and delay; 'sim-to-real' switches each sim-to-real effect on alone, then all; "
        "'robustness' adds plant faults (payload, link masses, friction); 'engines' runs every spatial "
        "scenario and the own-arm examples on Drake's and MuJoCo's 1 ms plant with the same sampled "
        "controller (and Drake's continuous loop for reference). Rows go to DIR/rows.jsonl "
        "as they finish, the table to DIR/table.md.",
    )
    p.add_argument(
        "name",
        choices=["stability", "sim-to-real", "robustness", "engines"],
        metavar="STUDY",
        help="stability, sim-to-real, robustness or engines",
    )
    p.add_argument("--out", default="safl-study", metavar="DIR", help="output folder (default: %(default)s)")
    p.add_argument("--duration", type=_number("--duration"), metavar="SECONDS", help="simulated time per run [s]")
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
    p.add_argument(
        "--scenario",
        default="known-jacobian",
        choices=lyap,
        metavar="NAME",
        help=f"one of {', '.join(lyap)} (default: %(default)s)",
    )
    p.add_argument(
        "--duration", type=_number("--duration"), metavar="SECONDS", help="simulated time [s] (default: the scenario's)"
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
    _add_scenario_args(p, names)
    p.set_defaults(func=run_show_config)

    from safl.robot_cli import add_robot_commands  # safl drive, safl station (docs/robot.md)

    add_robot_commands(sub, names)
    return parser


def _warning_line(message, category, filename, lineno, line=None) -> str:
    """Python warnings (e.g. an old scenario format converted on load) as one line on stderr."""
    return f"safl: warning: {message}\n"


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
        from safl.analysis.simulation import SimulationDivergedError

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
    except (ValueError, TypeError) as err:
        print(f"safl: error: {_one_line(err)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except RuntimeError as err:
        print(f"safl: run failed: {_guard_line(err)}", file=sys.stderr)
        return EXIT_FAILED
    except OSError as err:
        name = f" {err.filename!r}" if getattr(err, "filename", None) else ""
        print(f"safl: error: cannot write{name}: {err.strerror or _one_line(err)}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        interrupts.clear()
        print("safl: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
