"""Monte Carlo studies: N independent closed-loop runs in parallel worker processes.

``safl montecarlo --scenario S --seeds N [--workers K] [--out DIR]``

Run ``k`` uses seed ``k`` (``0 <= k < N``) for the controller's initial estimates (drawn
in the scenario's ranges, i.e. the paper's), and optionally draws plant faults from
ranges given with ``--vary FIELD=LO:HI`` (e.g. ``--vary link_mass_scale=0.7:1.3``), from
an independent generator seeded by ``(k, FIELD)``. Each worker process builds its own
diagram (Drake's ``MonteCarloSimulation`` runs serially from Python).

Files in ``DIR``:

- ``study.json``: the full scenario YAML, the ``vary`` ranges, the Drake version.
- ``runs.jsonl``: one JSON object per finished run, appended (and fsync'ed) by the parent
  as each run finishes, in completion order. Rerunning the same command resumes: finished
  seeds are read back and not recomputed; a partial last line (a kill mid-write) is
  dropped. A different scenario in the same ``DIR`` is an error.
- ``summary.json``: count, count bounded, and mean / std / min / max / worst of the
  metrics over the bounded runs (rewritten at the end of every invocation).

A run is **bounded** when it completes its duration without tripping the closed loop's
divergence guard (``|e| <= max_task_error_m``, finite state, non-singular Jacobian).
Per-seed results do not depend on the number of workers (each run is a deterministic
function of the scenario and its seed); ``wall_time_s`` is the only field that varies.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses as dc
import json
import multiprocessing as mp
import os
import sys
import time
import zlib
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_load_typed
from safl.analysis.runs.metrics import TRANSIENT_S, compute_metrics
from safl.analysis.runs.simulation import SimulationDivergedError, loop_structure, reusable_across_seeds, simulate
from safl.models.assembly.closed_loop import build_closed_loop
from safl.models.scenarios.io import dump_scenario, validate_scenario
from safl.models.scenarios.schema import Scenario
from safl.systems.sim_to_real.config import FaultConfig

from safl.versions import drake_version

#: file names in a study's output folder: one JSON record per finished seed (appended: resumable)
RUNS_FILE = "runs.jsonl"
#: the study's definition (scenario, seeds, variations), to resume it
STUDY_FILE = "study.json"
#: the per-metric statistics over the seeds
SUMMARY_FILE = "summary.json"
#: metrics summarised, and whether larger is worse
SUMMARY_METRICS = {
    "int_e2": True,
    "int_tau2": True,
    "rms_e_after_transient": True,
    "max_e_norm_after_transient": True,
    "e_final_norm": True,
    "boundary_layer_time_s": True,
    "outer_set_violation": True,
    "max_tau_abs": True,
    # a pose task's position [m] and orientation [rad] errors (absent on position tasks: skipped)
    "max_position_error_after_10s_m": True,
    "max_orientation_error_after_10s_rad": True,
}


def parse_vary(items) -> dict:
    """``["FIELD=LO:HI", ...]`` -> ``{FIELD: (LO, HI)}`` for fields of ``FaultConfig``."""
    names = {f.name for f in dc.fields(FaultConfig)}
    out = {}
    for item in items or []:
        try:
            name, rng = item.split("=")
            lo, hi = (float(x) for x in rng.split(":"))
        except ValueError:
            raise ValueError(f"--vary: expected FIELD=LO:HI, got {item!r}") from None
        if name not in names:
            raise ValueError(f"--vary: unknown fault field {name!r}; valid: {sorted(names)}")
        if not hi >= lo:
            raise ValueError(f"--vary {name}: need LO <= HI, got {lo}, {hi}")
        out[name] = (lo, hi)
    return out


def seeded_scenario(scenario_yaml: str, seed: int, vary: dict):
    """The scenario of run ``seed``: the study's scenario with ``seed`` and drawn faults."""
    s = yaml_load_typed(schema=Scenario, data=scenario_yaml)
    s.seed = int(seed)
    drawn = {}
    for name, (lo, hi) in sorted(vary.items()):
        g = np.random.default_rng([int(seed), zlib.crc32(name.encode())])
        value = float(g.uniform(lo, hi))
        setattr(s.faults, name, value)
        drawn[name] = value
    validate_scenario(s)
    return s, drawn


def run_one(scenario_yaml: str, seed: int, vary: dict) -> dict:
    """One run -> its JSON record (in a worker process): the seed, the drawn faults and the
    figures of :func:`safl.analysis.runs.metrics.compute_metrics` (the same numbers as
    ``safl simulate`` for the same scenario and seed). Never raises:

    ``status`` is ``ok`` (bounded), ``stopped`` (a guard tripped: ``reason`` names the
    time, the signal and the threshold) or ``error`` (any other exception: ``reason`` is
    its one-line message); ``bounded`` is ``status == "ok"``.
    """
    t0 = time.perf_counter()
    rec = {"seed": int(seed), "faults": {}}
    try:
        scenario, drawn = seeded_scenario(scenario_yaml, seed, vary)
        rec["faults"] = drawn
        rec.update(run_metrics(scenario))
    except Exception as err:  # noqa: BLE001 -- recorded, so the other seeds finish
        rec.update(status="error", bounded=False, reason=f"{type(err).__name__}: {_reason(err)}")
    else:
        if rec["bounded"]:
            rec["status"] = "ok"
        else:
            rec.update(status="stopped", reason=rec.pop("error"))
    rec["seed"] = int(seed)
    rec["wall_time_s"] = time.perf_counter() - t0
    return rec


def _reason(err) -> str:
    """One line: the guard's own message (time, signal, threshold) out of Drake's text."""
    import re

    text = " ".join(str(err).split())
    m = re.search(r'failed with message: "(.*)"', text)
    return m.group(1) if m else text


def read_runs(path: Path) -> list[dict]:
    """Finished records in ``runs.jsonl``; a partial last line is dropped from the file."""
    if not path.exists():
        return []
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):  # killed mid-write: keep whole lines only
        data = data[: data.rfind(b"\n") + 1]
        with open(path, "r+b") as f:
            f.truncate(len(data))
    by_seed = {}
    for line in data.decode().splitlines():
        if line.strip():
            rec = json.loads(line)
            by_seed[rec["seed"]] = rec  # a retried seed (status "crashed") supersedes its old line
    return list(by_seed.values())


def summarize(records: list[dict], num_seeds: int) -> dict:
    """Count, count bounded and statistics over the bounded runs."""
    bounded = [r for r in records if r.get("bounded")]
    out = {
        "num_seeds": num_seeds,
        "count": len(records),
        "count_bounded": len(bounded),
        "unbounded_seeds": sorted(r["seed"] for r in records if not r.get("bounded")),
        "failed": {
            str(r["seed"]): {"status": r.get("status", "stopped"), "reason": r.get("reason", r.get("error"))}
            for r in sorted(records, key=lambda r: r["seed"])
            if not r.get("bounded")
        },
    }
    stats = {}
    for name, larger_worse in SUMMARY_METRICS.items():
        vals = [(r[name], r["seed"]) for r in bounded if r.get(name) is not None]
        if not vals:
            continue
        x = np.array([v for v, _ in vals])
        worst = max(vals) if larger_worse else min(vals)
        stats[name] = {
            "mean": float(x.mean()),
            "std": float(x.std(ddof=1)) if len(x) > 1 else 0.0,
            "min": float(x.min()),
            "median": float(np.median(x)),
            "p95": float(np.percentile(x, 95)),
            "max": float(x.max()),
            "worst": float(worst[0]),
            "worst_seed": int(worst[1]),
        }
    out["metrics"] = stats
    return out


class ProgressBar:
    """A one-line text progress bar on ``stream`` (no dependency)."""

    def __init__(self, total: int, done: int = 0, stream=sys.stderr, width: int = 30, enabled: bool = True):
        self.total, self.done, self.stream, self.width, self.enabled = total, done, stream, width, enabled
        self.start_done = done
        self.t0 = time.perf_counter()
        self.bad = 0

    def update(self, bounded: bool):
        """Counts one finished seed (``bounded``: whether it stayed bounded) and redraws the bar."""
        self.done += 1
        self.bad += 0 if bounded else 1
        if not self.enabled:
            return
        frac = self.done / max(self.total, 1)
        fill = int(round(frac * self.width))
        rate = (self.done - self.start_done) / max(time.perf_counter() - self.t0, 1e-9)
        eta = (self.total - self.done) / rate if rate > 0 else float("inf")
        elapsed = time.perf_counter() - self.t0
        self.stream.write(
            f"\r[{'#' * fill}{'.' * (self.width - fill)}] {self.done}/{self.total} seeds, "
            f"failed {self.bad}, {elapsed:5.0f} s elapsed, ~{eta:5.0f} s left"
        )
        self.stream.flush()

    def close(self):
        """Ends the bar's line (when it is shown)."""
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


class StudyInterrupted(RuntimeError):
    """Ctrl-C during :func:`run_study`; the finished seeds are kept (message says where)."""


def run_study(
    scenario,
    num_seeds,
    *,
    workers: int = 1,
    out: str | Path = "safl-montecarlo",
    vary: dict | None = None,
    progress: bool = True,
    first_seed: int = 0,
    backend: str = "local",
    scheduler: str | None = None,
) -> dict:
    """Runs (or resumes) the study; returns the summary (also written to ``summary.json``).

    Args:
        scenario: a :class:`~safl.models.scenarios.io.Scenario` (its ``seed`` is replaced).
        num_seeds: ``N`` > 0 (seeds ``first_seed .. first_seed + N - 1``), or the seeds
            themselves as a sequence of distinct integers >= 0 (e.g. ``range(100, 120)``).
        workers: ``K`` >= 1 worker processes (``spawn``ed; each builds its own diagram).
        out: output folder.
        vary: ``{fault field: (lo, hi)}`` drawn per seed (:func:`parse_vary`).
        backend: ``local`` (a process pool of ``workers``) or ``dask`` (the optional extra
            ``safl[dask]``: runs are submitted to the Dask scheduler at ``scheduler``, e.g.
            ``tcp://host:8786``; without one, a ``LocalCluster`` of ``workers`` single-threaded
            worker processes is started). Records are written by this process in both cases.

    A seed whose run fails (a guard trips, or any exception) is recorded with its
    ``status`` and ``reason`` and the other seeds go on. A worker process that dies is
    recorded as ``crashed`` (retried on the next invocation).

    Raises:
        ValueError: bad ``num_seeds`` / ``workers``, or ``out`` holds a different study.
        StudyInterrupted: Ctrl-C; the finished seeds stay in ``runs.jsonl`` and the
            partial summary is written.
    """
    if isinstance(num_seeds, (int, np.integer)) and not isinstance(num_seeds, bool):
        if not num_seeds > 0:
            raise ValueError(f"seeds: expected a positive integer, got {num_seeds!r}")
        seeds = list(range(first_seed, first_seed + int(num_seeds)))
    else:
        try:
            seeds = [int(k) for k in num_seeds]
        except (TypeError, ValueError):
            raise ValueError(f"seeds: expected a count N > 0 or a sequence of integers, got {num_seeds!r}") from None
        if (
            not seeds
            or len(set(seeds)) != len(seeds)
            or min(seeds) < 0
            or any(k != v for k, v in zip(seeds, num_seeds))
        ):
            raise ValueError(f"seeds: expected distinct integers >= 0, got {list(num_seeds)!r}")
    if not (isinstance(workers, (int, np.integer)) and workers >= 1):
        raise ValueError(f"workers: expected an integer >= 1, got {workers!r}")
    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {list(BACKENDS)}, got {backend!r}")
    validate_scenario(scenario)
    vary = dict(vary or {})
    scenario = dc.replace(scenario, seed=0)
    text = dump_scenario(scenario)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    study = {"scenario_yaml": text, "vary": {k: list(v) for k, v in sorted(vary.items())}, "transient_s": TRANSIENT_S}
    study_path = out / STUDY_FILE
    from safl.jsonio import dumps

    if study_path.exists():
        old = json.loads(study_path.read_text())
        if old.get("scenario_yaml") != text or old.get("vary") != study["vary"]:
            raise ValueError(f"out: {out} holds a different study (scenario or --vary differ); use another --out")
    else:
        study_path.write_text(dumps({**study, "drake_version": drake_version()}, indent=2))
    runs_path = out / RUNS_FILE
    records = {r["seed"]: r for r in read_runs(runs_path)}
    todo = [k for k in seeds if k not in records or records[k].get("status") == "crashed"]
    bar = ProgressBar(len(seeds), len(seeds) - len(todo), enabled=progress)
    interrupted = False
    if todo:
        with open(runs_path, "a") as f:

            def write(rec):
                f.write(dumps(rec) + "\n")
                f.flush()
                os.fsync(f.fileno())
                records[rec["seed"]] = rec
                bar.update(rec.get("bounded", False))

            try:
                if backend == "dask":
                    _run_dask(text, todo, vary, workers, scheduler, write)
                elif workers == 1:
                    for k in todo:
                        write(run_one(text, k, vary))
                else:
                    ctx = mp.get_context("spawn")
                    pool = cf.ProcessPoolExecutor(max_workers=int(workers), mp_context=ctx)
                    try:
                        futures = {pool.submit(run_one, text, k, vary): k for k in todo}
                        for fut in cf.as_completed(futures):
                            try:
                                rec = fut.result()
                            except Exception as err:  # noqa: BLE001 -- a worker died (e.g. a signal)
                                rec = {
                                    "seed": futures[fut],
                                    "faults": {},
                                    "status": "crashed",
                                    "bounded": False,
                                    "reason": f"worker process failed: {type(err).__name__}: {_reason(err)}",
                                }
                            write(rec)
                    finally:
                        pool.shutdown(wait=True, cancel_futures=True)
            except KeyboardInterrupt:
                interrupted = True
    bar.close()
    summary = summarize([records[k] for k in seeds if k in records], len(seeds))
    summary.update(
        scenario=scenario.name,
        controller=scenario.controller,
        law=scenario.law.name,
        duration_s=scenario.duration_s,
        vary=study["vary"],
        drake_version=drake_version(),
        complete=not interrupted,
    )
    (out / SUMMARY_FILE).write_text(dumps(summary, indent=2))
    if interrupted:
        raise StudyInterrupted(
            f"interrupted: {summary['count']} of {len(seeds)} seeds finished and are kept in "
            f"{runs_path}; partial summary in {out / SUMMARY_FILE}; rerun the same command "
            f"to resume"
        )
    return summary


#: where the seeds of a study run: this process's workers or a dask cluster
BACKENDS = ("local", "dask")


def _run_dask(text: str, seeds: list, vary: dict, workers: int, scheduler: str | None, write) -> None:
    """Submits the runs to Dask; ``write`` is called in this process as each finishes."""
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise ValueError("backend 'dask': needs the optional extra (pip install 'safl[dask]')") from None
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(scheduler if scheduler is not None else cluster)
    try:
        futures = [client.submit(run_one, text, k, vary, pure=False, key=f"safl-seed-{k}") for k in seeds]
        for fut in as_completed(futures):
            write(fut.result())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def format_summary(summary: dict) -> str:
    """A study summary (:func:`summarize`'s dict) as text: bounded count and per-metric statistics."""
    lines = [
        f"{summary['scenario']} ({summary['controller']}, {summary['law']}): "
        f"{summary['count_bounded']}/{summary['count']} bounded of {summary['num_seeds']} seeds"
    ]
    for name, st in summary["metrics"].items():
        lines.append(
            f"  {name:>24}: mean {st['mean']:.4g}  std {st['std']:.3g}  min {st['min']:.4g}  "
            f"max {st['max']:.4g}  worst {st['worst']:.4g} (seed {st['worst_seed']})"
        )
    return "\n".join(lines)


#: this worker process's closed loops, by the YAML of their
#: :func:`~safl.analysis.runs.simulation.loop_structure` (built once, reused for every seed and
#: every drawn fault value of a study: :func:`~safl.analysis.runs.simulation.reusable_across_seeds`)
_LOOPS: dict = {}


def _loop_for(scenario):
    """The cached closed loop for ``scenario`` (any seed, any fault values of the same
    structure), or ``None`` when it cannot be reused."""
    if not reusable_across_seeds(scenario):
        return None
    key = dump_scenario(loop_structure(scenario))
    if key not in _LOOPS:
        _LOOPS.clear()  # one study at a time per worker
        _LOOPS[key] = build_closed_loop(scenario)
    return _LOOPS[key]


def run_metrics(scenario, reuse: bool = True) -> dict:
    """Runs ``scenario`` once -> ``bounded`` and the figures of
    :func:`~safl.analysis.runs.metrics.compute_metrics` (``bounded: False`` and the error's
    message when the run diverged; no exception). ``reuse``: run on this process's cached
    closed loop for the scenario (built on first use), not a new one."""
    t0 = time.perf_counter()
    try:
        res = simulate(scenario, loop=_loop_for(scenario) if reuse else None)
    except SimulationDivergedError as err:
        return {"bounded": False, "error": _reason(err), "wall_time_s": time.perf_counter() - t0}
    return {"bounded": True, **compute_metrics(res), "wall_time_s": time.perf_counter() - t0}
