"""``safl study peers``: the AFL against the field's task-space controllers under model error.

``safl study peers --scenario S --conditions a,b --seeds N --out DIR [--json] [--workers K]
[--backend local|dask] [--controllers A,B] [--duration T]``

Every controller of :data:`PEER_CONTROLLERS` (the AFL; ``afl-frozen``, the AFL with its
adaptation switched off after learning on the exact model, :func:`frozen_metrics`; the peers of
:mod:`safl.systems.control.peers`; computed torque on the controller's plant) runs the scenario in
every condition of :data:`CONDITIONS` for seeds ``0 .. N-1``. The controller side always builds
the *nominal* arm (``models/assembly/controller_side.py``); a condition changes the simulated
arm only (``scenario.faults``), so every model-based peer carries the model error. A condition's
random draw is seeded by ``(seed, condition)`` alone, so every controller meets the same draws;
the seed also draws the AFL's initial estimates. A peer has no random initial state, so in a
condition without a draw it runs seed 0 only and that run stands for every seed (std 0).

Files in ``DIR``: ``runs.jsonl`` (one JSON record per finished run, appended: rerunning the
same command resumes; a run that raised is run again), ``study.json`` (the settings), ``table.md``, ``summary.json``,
``error_by_condition.png``. A row per controller × condition: mean ± std and worst over the
seeds of the position error after 10 s, the orientation error after 10 s (pose tasks), the RMS
error after the transient, ``∫‖τ‖²``, the peak torque, the joint-limit margin and the real-time
factor; and the line "where each controller wins".
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses as dc
import json
import multiprocessing as mp
import os
import zlib
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_load_typed
from safl.analysis.runs.metrics import compute_metrics
from safl.analysis.runs.simulation import SimulationDivergedError, simulate
from safl.models.assembly.controller_side import scenario_controller
from safl.models.scenarios.io import dump_scenario, validate_scenario
from safl.models.scenarios.own_arm import resolve_robot
from safl.models.scenarios.schema import Scenario
from safl.systems.control.controller import TaskSpaceController
from safl.systems.control.names import PEER_CONTROLLER_NAMES

from safl.jsonio import dumps

#: the controllers compared (the factory's names), in table order
PEER_CONTROLLERS = ("afl", "afl-frozen", "computed-torque", *PEER_CONTROLLER_NAMES)
#: table order of the controllers (plots)
PEER_ORDER = {c: k for k, c in enumerate(PEER_CONTROLLERS)}
#: the study's controllers that are not in the factory's registry
STUDY_ONLY_CONTROLLERS = ("afl-frozen",)
#: controllers whose run depends on the seed (random initial estimates)
SEEDED_CONTROLLERS = ("afl", "afl-frozen", "pd", "afl-fixed", "afl-fixed-fair", "nn")
#: simulated time of a run [s] (the figures are taken after 10 s)
STUDY_DURATION_S = 20.0
#: when a payload is picked up [s]
PICKUP_TIME_S = 10.0
#: sampling of the pick-up trace of a run [s] (:func:`pickup_trace`)
TRACE_PERIOD_S = 0.02

#: a drawn value that is an integer seed (``faults.link_mass_seed``), not a uniform draw
SEED_DRAW = "seed"
#: condition -> (fixed fault values, drawn fault values {field: (low, high)}); frozen before any run
CONDITIONS: dict[str, tuple[dict, dict]] = {
    "exact": ({}, {}),
    "payload-0.5kg": ({"payload_kg": 0.5}, {}),
    "payload-1kg": ({"payload_kg": 1.0}, {}),
    "payload-2kg": ({"payload_kg": 2.0}, {}),
    "payload-0.5kg-pickup": ({"payload_kg": 0.5, "payload_time_s": PICKUP_TIME_S}, {}),
    "payload-1kg-pickup": ({"payload_kg": 1.0, "payload_time_s": PICKUP_TIME_S}, {}),
    "payload-2kg-pickup": ({"payload_kg": 2.0, "payload_time_s": PICKUP_TIME_S}, {}),
    # one factor on every link's mass and rotational inertia, drawn uniformly in +-20 %
    "mass-20pct": ({}, {"link_mass_scale": (0.8, 1.2)}),
    # unmodelled smoothed Coulomb friction 1 N m on every joint and viscous 0.5 N m s/rad
    # (the faults' friction step, switched on at 1 ms)
    "friction": (
        {"coulomb_Nm": 1.0, "friction_step_time_s": 1e-3, "friction_step_viscous": 0.5},
        {},
    ),
    # added after the first tables (the entries above are unchanged):
    # every link's mass and rotational inertia by its own factor drawn uniformly in +-20 %
    # (faults.link_mass_spread; the per-link factors drawn from link_mass_seed, which the seed draws)
    "mass-20pct-per-link": ({"link_mass_spread": 0.2}, {"link_mass_seed": SEED_DRAW}),
    # unmodelled rotor inertia: 0.1 kg m^2 of reflected inertia added to every driven joint (the
    # size of the model's own large drives, 1e-5 kg m^2 at ratio 100: docs/peers.md)
    "rotor-inertia": ({"rotor_inertia_added_kgm2": 0.1}, {}),
    # the paper's sensor chain (Section VI): controller sampled at 1 kHz with one sample of
    # delay, 12-bit encoders, the filtered-difference velocity estimator (SENSOR_CHAIN)
    "sensor-chain": ({}, {}),
    # link lengths off: every joint offset of the simulated arm 3 % longer (faults.link_length_scale,
    # a kinematic error: every controller here computes x from the nominal kinematics)
    "link-lengths-3pct": ({"link_length_scale": 1.03}, {}),
}
#: condition -> the ``sim_to_real`` values it sets (the same for every controller)
SIM_TO_REAL_CONDITIONS: dict[str, dict] = {
    "sensor-chain": {
        "period_s": 1e-3,
        "delay_samples": 1,
        "encoder": True,
        "encoder_bits": 12,
        "velocity_estimator": True,
        "velocity_cutoff_hz": 50.0,
    },
}

#: the figures of a row, and whether larger is worse
FIGURES = {
    "max_e_norm_after_10s": True,
    "max_orientation_error_after_10s_rad": True,
    "rms_e_after_transient": True,
    "int_tau2": True,
    "max_tau_abs": True,
    "min_joint_limit_margin_rad": False,
    "realtime_factor": False,
}
RUNS_FILE = "runs.jsonl"
STUDY_FILE = "study.json"
BACKENDS = ("local", "dask")


def parse_conditions(text: str) -> tuple[str, ...]:
    """``--conditions a,b``: names of :data:`CONDITIONS`; raises ``ValueError`` naming the bad ones."""
    names = tuple(n.strip() for n in str(text).split(",") if n.strip())
    bad = [n for n in names if n not in CONDITIONS]
    if bad or not names:
        raise ValueError(f"--conditions: unknown {bad}; expected names of {list(CONDITIONS)}")
    return names


def condition_faults(condition: str, seed: int) -> dict:
    """The fault values of ``condition`` for ``seed`` (draws seeded by ``(seed, condition)``: the
    same for every controller)."""
    fixed, drawn = CONDITIONS[condition]
    values = dict(fixed)
    for name, spec in sorted(drawn.items()):
        g = np.random.default_rng([int(seed), zlib.crc32(f"{condition}/{name}".encode())])
        values[name] = int(g.integers(0, 2**31)) if spec == SEED_DRAW else float(g.uniform(*spec))
    return values


def run_scenario(base: Scenario, controller: str, condition: str, seed: int, duration_s: float) -> Scenario:
    """The scenario of one run: ``base`` with ``controller``, ``seed``, the duration and the
    condition's faults (validated)."""
    s = dc.replace(base, controller=controller, seed=int(seed), duration_s=float(duration_s))
    s.faults = dc.replace(base.faults, **condition_faults(condition, seed))
    if condition in SIM_TO_REAL_CONDITIONS:
        s.sim_to_real = dc.replace(base.sim_to_real, **SIM_TO_REAL_CONDITIONS[condition])
    validate_scenario(s)
    return s


#: the learned estimates of the frozen AFL, per (scenario, seed, duration), in this process
_LEARNED: dict = {}


def learned_estimates(base: Scenario, seed: int, duration_s: float) -> np.ndarray:
    """The AFL's estimates at the end of its run on the exact model (``seed``, ``duration_s``):
    what the frozen AFL starts from."""
    key = (dump_scenario(base), int(seed), float(duration_s))
    if key not in _LEARNED:
        res = simulate(run_scenario(base, "afl", "exact", seed, duration_s))
        _LEARNED[key] = np.array(res.estimates[-1], float)
    return _LEARNED[key]


def frozen_metrics(base: Scenario, condition: str, seed: int, duration_s: float) -> dict:
    """``afl-frozen``: the AFL with its adaptation gains ``Γ_w = Γ_Δ = Γ_p = 0`` (every update
    (16)–(18) is scaled by them), started from :func:`learned_estimates`, in ``condition``."""
    theta = learned_estimates(base, seed, duration_s)
    s = run_scenario(base, "afl", condition, seed, duration_s)
    s.gains = dc.replace(s.gains, Gamma_w=0.0, Gamma_delta=0.0, Gamma_p=0.0)

    def factory(plant, arm, scenario):
        c = scenario_controller(plant, arm, scenario)
        frozen = TaskSpaceController(c.kinematics, c.law, c.compensator, c.K_r, initial_estimates=theta)
        frozen.set_name("afl-frozen_controller")
        return frozen

    try:
        res = simulate(s, controller_factory=factory)
    except SimulationDivergedError as err:
        return {"bounded": False, "error": " ".join(str(err).split())[:300]}
    return {"bounded": True, **compute_metrics(res), **pickup_trace(res, condition)}


def pickup_trace(res, condition: str) -> dict:
    """``{"trace": {"t": [s], "e_mm": [mm]}}``: the position error norm every
    :data:`TRACE_PERIOD_S` of a run in a pick-up condition (``payload_time_s > 0``), for
    :func:`plot_pickup`; ``{}`` in any other condition."""
    if not CONDITIONS[condition][0].get("payload_time_s", 0.0) > 0:
        return {}
    t = np.asarray(res.t, float)
    e = np.asarray(res.e, float)
    e_pos = np.linalg.norm(e[:, : min(3, e.shape[1])], axis=1)
    grid = np.arange(0.0, t[-1] + 1e-12, TRACE_PERIOD_S)
    return {"trace": {"t": [round(x, 6) for x in grid], "e_mm": list(np.interp(grid, t, e_pos) * 1e3)}}


def _run_metrics(scenario: Scenario, condition: str) -> dict:
    """:func:`~safl.analysis.runs.montecarlo.run_metrics` on a new loop, with the pick-up trace."""
    try:
        res = simulate(scenario)
    except SimulationDivergedError as err:
        return {"bounded": False, "error": " ".join(str(err).split())[:300]}
    return {"bounded": True, **compute_metrics(res), **pickup_trace(res, condition)}


def run_one(scenario_yaml: str, controller: str, condition: str, seed: int, duration_s: float) -> dict:
    """One run -> its record (never raises: ``status`` ok / stopped / error)."""
    rec = {"controller": controller, "condition": condition, "seed": int(seed)}
    try:
        base = yaml_load_typed(schema=Scenario, data=scenario_yaml)
        resolve_robot(base)  # an own arm (robot.urdf): its registry entry in this worker process
        rec["faults"] = condition_faults(condition, seed)
        if controller == "afl-frozen":
            m = frozen_metrics(base, condition, seed, duration_s)
        else:
            m = _run_metrics(run_scenario(base, controller, condition, seed, duration_s), condition)
    except Exception as err:  # noqa: BLE001 -- recorded, so the other runs finish
        rec.update(status="error", reason=f"{type(err).__name__}: {' '.join(str(err).split())[:300]}")
        return rec
    rec["status"] = "ok" if m.get("bounded") else "stopped"
    if not m.get("bounded"):
        rec["reason"] = m.get("error")
    rec.update({k: m.get(k) for k in FIGURES})
    if "trace" in m:
        rec["trace"] = m["trace"]
    return rec


def _key(controller: str, condition: str, seed: int) -> str:
    return f"{controller}|{condition}|{seed}"


def _runs_needed(controllers, conditions, seeds) -> list[tuple[str, str, int]]:
    todo = []
    for c in controllers:
        for cond in conditions:
            seeded = c in SEEDED_CONTROLLERS or bool(CONDITIONS[cond][1])
            for k in range(seeds) if seeded else range(1):
                todo.append((c, cond, k))
    return todo


def read_runs(path: Path) -> dict:
    """The finished runs of ``path`` by key (a partial last line is dropped)."""
    runs = {}
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                r = json.loads(line)
            except json.JSONDecodeError:
                continue
            runs[_key(r["controller"], r["condition"], r["seed"])] = r
    return runs


def same_study(stored: dict, study: dict) -> bool:
    """Whether a folder's ``study.json`` (``stored``) is the study ``study``: the same duration and
    the same scenario once the stored text is loaded and dumped again by this code (a field the
    schema gained since, at its default, is the same scenario)."""
    if stored.get("duration_s") != study["duration_s"]:
        return False
    try:
        again = dump_scenario(yaml_load_typed(schema=Scenario, data=stored["scenario"]))
    except Exception:  # noqa: BLE001 -- an unreadable or foreign study.json is another study
        return False
    return again == study["scenario"]


def run_peers_study(
    scenario: Scenario,
    out: str | Path,
    *,
    conditions=("exact",),
    seeds: int = 3,
    controllers=PEER_CONTROLLERS,
    duration_s: float = STUDY_DURATION_S,
    workers: int = 1,
    backend: str = "local",
    log=None,
) -> dict:
    """Runs the study (module docstring); returns the summary (also written to ``out``)."""
    if backend not in BACKENDS:
        raise ValueError(f"--backend: expected one of {list(BACKENDS)}, got {backend!r}")
    if not (isinstance(seeds, int) and 1 <= seeds <= 1000):
        raise ValueError(f"--seeds: expected an integer in [1, 1000], got {seeds!r}")
    if not (np.isfinite(duration_s) and duration_s > 10.0):
        raise ValueError(f"--duration: the figures are taken after 10 s: need > 10 s, got {duration_s}")
    conditions = tuple(conditions)
    for c in conditions:
        if c not in CONDITIONS:
            raise ValueError(f"--conditions: unknown {c!r}; expected names of {list(CONDITIONS)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    text = dump_scenario(scenario)
    study = {"scenario": text, "duration_s": float(duration_s)}
    study_path = out / STUDY_FILE
    if study_path.exists() and not same_study(json.loads(study_path.read_text()), study):
        raise ValueError(f"--out: {out} holds a study of another scenario or duration; use a new folder")
    study_path.write_text(json.dumps(study))
    runs_path = out / RUNS_FILE
    runs = read_runs(runs_path)
    # finished runs are kept; a run that raised (status "error") is tried again
    todo = [
        t
        for t in _runs_needed(controllers, conditions, seeds)
        if runs.get(_key(*t), {}).get("status") not in ("ok", "stopped")
    ]
    with open(runs_path, "a") as f:

        def write(rec):
            f.write(dumps(rec) + "\n")
            f.flush()
            os.fsync(f.fileno())
            runs[_key(rec["controller"], rec["condition"], rec["seed"])] = rec
            if log is not None:
                log(f"{rec['controller']} / {rec['condition']} / seed {rec['seed']}: {rec['status']}")

        if backend == "dask":
            try:
                from dask.distributed import Client, LocalCluster, as_completed
            except ImportError:
                raise ValueError("backend 'dask': needs the optional extra (pip install 'safl[dask]')") from None
            cluster = LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True, dashboard_address=None)
            client = Client(cluster)
            try:
                futs = [client.submit(run_one, text, c, cond, k, duration_s, pure=False) for c, cond, k in todo]
                for fut in as_completed(futs):
                    write(fut.result())
            finally:
                client.close()
                cluster.close()
        elif workers == 1:
            for c, cond, k in todo:
                write(run_one(text, c, cond, k, duration_s))
        else:
            pool = cf.ProcessPoolExecutor(max_workers=int(workers), mp_context=mp.get_context("spawn"))
            try:
                futs = [pool.submit(run_one, text, c, cond, k, duration_s) for c, cond, k in todo]
                for fut in cf.as_completed(futs):
                    write(fut.result())
            finally:
                pool.shutdown(wait=True, cancel_futures=True)
    summary = summarize(runs, scenario.name, controllers, conditions, seeds, duration_s)
    (out / "summary.json").write_text(dumps(summary, indent=2))
    (out / "table.md").write_text(markdown(summary) + "\n")
    return summary


def _stats(values: list, larger_is_worse: bool) -> dict | None:
    v = [x for x in values if x is not None]
    if not v:
        return None
    a = np.asarray(v, float)
    return {"mean": float(a.mean()), "std": float(a.std()), "worst": float(a.max() if larger_is_worse else a.min())}


def summarize(runs: dict, scenario: str, controllers, conditions, seeds: int, duration_s: float) -> dict:
    """One row per controller × condition (mean, std, worst over the seeds of :data:`FIGURES`;
    a deterministic run counts once per seed) and, per condition, the best controller by the
    mean position error after 10 s and the AFL's ratio to it."""
    rows = []
    for c in controllers:
        for cond in conditions:
            seeded = c in SEEDED_CONTROLLERS or bool(CONDITIONS[cond][1])
            recs = [runs.get(_key(c, cond, k if seeded else 0)) for k in range(seeds)]
            recs = [r for r in recs if r is not None]
            ok = [r for r in recs if r.get("status") == "ok"]
            row = {"controller": c, "condition": cond, "runs": len(recs), "bounded": len(ok)}
            for name, worse in FIGURES.items():
                row[name] = _stats([r.get(name) for r in ok], worse)
            failed = [r.get("reason") for r in recs if r.get("status") != "ok"]
            if failed:
                row["failures"] = failed[:3]
            rows.append(row)
    return {"scenario": scenario, "duration_s": duration_s, "seeds": seeds, "rows": rows, "wins": wins_of(rows)}


def wins_of(rows: list[dict]) -> dict:
    """Per condition of ``rows`` (the rows of a summary): the controller of smallest mean position
    error after 10 s among those whose every run stayed bounded, its error, and the AFL's ratio
    to it (``None`` when the AFL has no such row); a pose task: the same for the orientation."""
    wins = {}
    for cond in dict.fromkeys(r["condition"] for r in rows):
        cand = [
            r
            for r in rows
            if r["condition"] == cond and r["bounded"] == r["runs"] and r["runs"] and r["max_e_norm_after_10s"]
        ]
        if not cand:
            continue
        best = min(cand, key=lambda r: r["max_e_norm_after_10s"]["mean"])
        afl = next((r for r in cand if r["controller"] == "afl"), None)
        wins[cond] = {
            "best": best["controller"],
            "best_error_m": best["max_e_norm_after_10s"]["mean"],
            "afl_ratio": None
            if afl is None
            else afl["max_e_norm_after_10s"]["mean"] / max(best["max_e_norm_after_10s"]["mean"], 1e-300),
        }
        key = "max_orientation_error_after_10s_rad"
        oriented = [r for r in cand if r[key]]
        if oriented:  # a pose task: the same for the orientation error
            best_o = min(oriented, key=lambda r: r[key]["mean"])
            wins[cond].update(
                best_orientation=best_o["controller"],
                best_orientation_error_rad=best_o[key]["mean"],
                afl_orientation_ratio=None
                if afl is None or not afl[key]
                else afl[key]["mean"] / max(best_o[key]["mean"], 1e-300),
            )
    return wins


def headline(summaries: list[dict]) -> dict:
    """The note's headline from study summaries (``summary.json`` of each table): for each
    condition (in order of first appearance) and each summary's scenario, the best controller by
    the mean position error after 10 s and the AFL's ratio to it (:func:`wins_of`, recomputed from
    the rows, not read from the stored ``wins``).

    Returns:
        ``{"scenarios": [names], "conditions": [names], "cells": {condition: {scenario: win}}}``
        with ``win`` as :func:`wins_of` gives it (a condition a table does not hold: no cell).
        Summaries of one scenario (a study run in parts, e.g. one condition added later) fill one
        column; a condition of one scenario in two summaries raises ``ValueError``.
    """
    if not summaries:
        raise ValueError("headline: needs at least one summary")
    scenarios, conditions, cells = [], [], {}
    for s in summaries:
        if "rows" not in s or "scenario" not in s:
            raise ValueError("headline: a summary needs 'scenario' and 'rows' (a summary.json of safl study peers)")
        if s["scenario"] not in scenarios:  # folders of one scenario fill one column
            scenarios.append(s["scenario"])
        for cond, w in wins_of(s["rows"]).items():
            if cond not in cells:
                conditions.append(cond)
                cells[cond] = {}
            if s["scenario"] in cells[cond]:
                raise ValueError(f"headline: condition {cond!r} of {s['scenario']!r} is in two of the summaries")
            cells[cond][s["scenario"]] = w
    return {"scenarios": scenarios, "conditions": conditions, "cells": cells}


def _headline_cell(w: dict | None, orientation: bool = False) -> str:
    if w is None or (orientation and "best_orientation" not in w):
        return ""
    best, err, ratio, unit, scale = (
        (w["best_orientation"], w["best_orientation_error_rad"], w["afl_orientation_ratio"], "mrad", 1e3)
        if orientation
        else (w["best"], w["best_error_m"], w["afl_ratio"], "mm", 1e3)
    )
    if best == "afl":
        return f"**afl** {err * scale:.3g} {unit}"
    return (
        f"{best} {err * scale:.3g} {unit}; AFL ×{ratio:.3g}"
        if ratio is not None
        else f"{best} {err * scale:.3g} {unit}"
    )


def headline_markdown(table: dict) -> str:
    """:func:`headline` as a markdown table: a row per condition, a column per scenario (and one
    for the orientation of each pose scenario): ``best error; AFL ×ratio``."""
    cols = []
    for sc in table["scenarios"]:
        cols.append((sc, False))
        if any("best_orientation" in table["cells"][c].get(sc, {}) for c in table["conditions"]):
            cols.append((sc, True))
    head = " | ".join(f"{sc} (orientation)" if o else f"{sc} (position)" for sc, o in cols)
    lines = [f"| condition | {head} |", "|---|" + "---|" * len(cols)]
    for cond in table["conditions"]:
        cells = " | ".join(_headline_cell(table["cells"][cond].get(sc), o) for sc, o in cols)
        lines.append(f"| {cond} | {cells} |")
    return "\n".join(lines)


def _cell(stat: dict | None, scale: float = 1.0, fmt: str = "{:.3g}") -> str:
    if stat is None:
        return ""
    return (
        f"{fmt.format(stat['mean'] * scale)} ± {fmt.format(stat['std'] * scale)} ({fmt.format(stat['worst'] * scale)})"
    )


def wins_lines(summary: dict) -> list[str]:
    """ "Where each controller wins": per condition the best controller and the AFL's ratio to it."""
    lines = []
    for cond, w in summary["wins"].items():
        ratio = "" if w["afl_ratio"] is None else f"; AFL / best = {w['afl_ratio']:.3g}"
        line = f"- {cond}: best {w['best']} ({w['best_error_m'] * 1e3:.3g} mm){ratio}"
        if "best_orientation" in w:
            ratio_o = "" if w["afl_orientation_ratio"] is None else f"; AFL / best = {w['afl_orientation_ratio']:.3g}"
            line += (
                f"; orientation: best {w['best_orientation']} ({w['best_orientation_error_rad'] * 1e3:.3g} mrad)"
                f"{ratio_o}"
            )
        lines.append(line)
    return lines


def markdown(summary: dict) -> str:
    """The table: mean ± std (worst) over the seeds; errors in mm and mrad."""
    head = (
        "| controller | condition | runs ok | pos. error after 10 s [mm] | orient. error after 10 s [mrad] "
        "| RMS error [mm] | ∫‖τ‖² [N²m²s] | peak torque [N m] | joint-limit margin [rad] | real-time factor |"
    )
    lines = [
        f"{summary['scenario']}, {summary['duration_s']:g} s, seeds {summary['seeds']}: mean ± std (worst)",
        "",
        head,
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in summary["rows"]:
        missing = "" if r["runs"] >= summary["seeds"] else f" of {summary['seeds']}"  # seeds not run (yet)
        lines.append(
            f"| {r['controller']} | {r['condition']} | {r['bounded']}/{r['runs']}{missing} "
            f"| {_cell(r['max_e_norm_after_10s'], 1e3)} | {_cell(r['max_orientation_error_after_10s_rad'], 1e3)} "
            f"| {_cell(r['rms_e_after_transient'], 1e3)} | {_cell(r['int_tau2'], 1, '{:.4g}')} "
            f"| {_cell(r['max_tau_abs'])} | {_cell(r['min_joint_limit_margin_rad'])} | {_cell(r['realtime_factor'])} |"
        )
    lines += ["", "Where each controller wins (mean error after 10 s):", *wins_lines(summary)]
    return "\n".join(lines)


def plot_error_by_condition(summary: dict, path: Path) -> Path:
    """Position error after 10 s against condition, one line per controller (log scale)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    conds = list(dict.fromkeys(r["condition"] for r in summary["rows"]))
    fig, ax = plt.subplots(figsize=(max(5, 1.2 * len(conds)) + 1.8, 3.5))
    for c in dict.fromkeys(r["controller"] for r in summary["rows"]):
        ys = []
        for cond in conds:
            r = next(x for x in summary["rows"] if x["controller"] == c and x["condition"] == cond)
            ys.append(np.nan if r["max_e_norm_after_10s"] is None else r["max_e_norm_after_10s"]["mean"] * 1e3)
        ax.plot(conds, ys, marker="o", label=c)
    ax.set_yscale("log")
    ax.set_ylabel("position error after 10 s [mm]")
    ax.set_title(summary["scenario"])
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.autofmt_xdate()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_pickup(runs: dict, path: Path, scenario: str = "") -> Path | None:
    """The time plot of the payload pick-up: the position error norm against time, one line per
    controller (seed 0 of each pick-up condition of ``runs`` that recorded a trace; log scale);
    ``None`` (no figure) when no run has a trace."""
    traced = [r for r in runs.values() if r.get("trace") and r.get("seed") == 0]
    if not traced:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    conds = list(dict.fromkeys(r["condition"] for r in traced))
    fig, axes = plt.subplots(len(conds), 1, figsize=(8, 3.2 * len(conds)), squeeze=False)
    for ax, cond in zip(axes[:, 0], conds):
        for r in sorted(
            (r for r in traced if r["condition"] == cond), key=lambda r: PEER_ORDER.get(r["controller"], 99)
        ):
            ax.plot(r["trace"]["t"], np.maximum(r["trace"]["e_mm"], 1e-6), label=r["controller"], lw=1)
        t_pick = CONDITIONS[cond][0]["payload_time_s"]
        ax.axvline(t_pick, color="k", ls=":", lw=0.8)
        ax.set_yscale("log")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("position error [mm]")
        ax.set_title(f"{scenario}: {cond} (picked up at {t_pick:g} s)")
        ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
