"""``safl reproduce``: Section VI in one command -- Table II and Figs. 2-7.

Runs the six rows of Table II (known Jacobian: AFL, NN with ``K_a``, fixed-MF; uncertain
Jacobian: AFL, NN with ``K_b``, fixed-MF) on the frozen scenarios ``known-jacobian`` and
``uncertain-jacobian``, plus rows beyond the paper: the fair fixed-MF compensator, the NN
with its ``K`` effort-matched automatically to the AFL run of the same seed
(:func:`safl.analysis.studies.effort_matching.match_effort`), the PD-only baseline, and the
computed-torque controller that knows the true model (the ideal reference). The scenarios
are used as committed; only ``controller``, ``gains.K_r`` (NN rows), ``seed`` and, with
``--duration``, ``duration_s`` are set per run, so every row's ``int_e2``, ``int_tau2`` and
``e_final_norm`` are bit for bit what ``safl simulate`` prints for the same scenario, controller,
gains, seed and duration.

The ``int_tau_minus_g2`` column (``int |tau - g(q)|^2 dt``, the figure the effort-matched NN
rows match) comes from a second run of the row with ``effort_beyond_gravity: true``: the
meter's integrator state enters the simulator's error control and changes its steps (by
6.5e-5 relative in row 1's int_e2 over 60 s), so it is kept out of the run whose figures the
table shows. That second run is ``safl simulate`` with ``--config`` ``effort_beyond_gravity:
true`` (the same ``int_tau_minus_g2``, bit for bit).

Outputs in ``out_dir``:

- ``table2.csv``: one line per row (mean and sample std over seeds, ``ddof = 1``), with
  the paper's values beside the six paper rows and the ratio to the AFL row of the same
  Jacobian case (the paper's experiment and this simulation differ in scale, so ratios
  and orderings are the comparable quantities);
- ``runs.csv``: every simulation (row, seed, gains, figures of merit, status);
- ``table2.md``: the table, the gains used by each row, and the measured rankings;
- ``fig2_known_error.png`` ... ``fig7_membership.png`` (Figs. 2-7 of the paper, from the
  first seed) and ``fig_compare_known.png``/``fig_compare_uncertain.png`` (|e(t)| of
  every controller);
- ``index.md``: the table and all figures.
"""

from __future__ import annotations

import csv
import math
import sys
import time as _time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
from safl.analysis.runs.excitation import fig6_caption, link_length_estimates, true_link_lengths
from safl.analysis.runs.metrics import compute_metrics, task_error_series
from safl.analysis.runs.simulation import SimulationDivergedError, simulate
from safl.analysis.studies.effort_matching import DEFAULT_BRACKET, EFFORT_RTOL, match_effort
from safl.analysis.studies.paper_orderings import paper_ordering_lines
from safl.analysis.views import plots
from safl.analysis.views.visualize import replay_links_markdown, write_replays
from safl.models.scenarios.io import apply_sim_to_real, load_scenario, validate_scenario

from safl.versions import drake_version

#: the paper's K_a (known J) and K_b (uncertain J) of the NN rows, Section VI.
K_A = (55.0, 22.0)
#: the paper's K_b of the NN row with the uncertain Jacobian (row 5)
K_B = (65.0, 26.0)
#: Jacobian case of a row -> committed scenario
SCENARIOS = {"known": "known-jacobian", "uncertain": "uncertain-jacobian"}
#: ``--mode``: ``sim-to-real`` runs every row with the 1 kHz / 12-bit encoder / estimated
#: velocity / torque-limit settings of :func:`safl.models.scenarios.io.apply_sim_to_real`.
MODES = ("ideal", "sim-to-real")


@dataclass(frozen=True)
class RowSpec:
    """One row of the reproduced Table II.

    Attributes:
        row: row number (1-6 are the paper's rows in the paper's order).
        jacobian: ``known`` or ``uncertain`` (the scenario; ``true`` labels computed torque).
        controller: name in :data:`safl.systems.control.factory.CONTROLLERS`.
        gains: ``K_r`` (scenario), ``K_a``/``K_b`` (paper), ``matched`` (effort matching).
        label: the controller's formula as in Table II.
        paper_int_e2, paper_int_tau2: the paper's values (paper rows only).
        note: where the row comes from.
    """

    row: int
    jacobian: str
    controller: str
    gains: str
    label: str
    paper_int_e2: float | None = None
    paper_int_tau2: float | None = None
    note: str = "paper"

    @property
    def scenario_name(self) -> str:
        """The committed scenario the row runs (``known-jacobian`` or ``uncertain-jacobian``)."""
        return SCENARIOS["known" if self.jacobian == "true" else self.jacobian]

    @property
    def in_paper(self) -> bool:
        """Whether the row is one of the paper's Table II (it has the paper's numbers)."""
        return self.paper_int_e2 is not None


#: the rows of Table II (1-6 the paper's, in its order) and the rows beyond the paper
ROWS: tuple[RowSpec, ...] = (
    RowSpec(1, "known", "afl", "K_r", "J^T e + K_r r + w^T phi(p_hat, Delta_hat, chi)", 0.0870, 5.758e3),
    RowSpec(2, "known", "nn", "K_a", "J^T e + K_a r + w_nn^T psi(chi)", 0.3315, 5.811e3),
    RowSpec(3, "known", "afl-fixed", "K_r", "J^T e + K_r r + w^T phi(p_c, Delta_c, chi)", 0.5828, 1.399e4),
    RowSpec(4, "uncertain", "afl", "K_r", "J_hat^T e + K_r r + w^T phi(p_hat, Delta_hat, chi)", 0.5423, 4.183e3),
    RowSpec(5, "uncertain", "nn", "K_b", "J_hat^T e + K_b r + w_nn^T psi(chi)", 1.2020, 4.250e3),
    RowSpec(6, "uncertain", "afl-fixed", "K_r", "J_hat^T e + K_r r + w^T phi(p_c, Delta_c, chi)", 0.6859, 7.285e3),
    RowSpec(
        7,
        "known",
        "afl-fixed-fair",
        "K_r",
        "J^T e + K_r r + w^T phi(p_fair, Delta_fair, chi)",
        note="beyond the paper: fixed MFs placed from the reference ranges",
    ),
    RowSpec(
        8,
        "known",
        "nn",
        "matched",
        "J^T e + K r + w_nn^T psi(chi), K effort-matched to row 1",
        note="beyond the paper: K = s K_r effort-matched to row 1 on int_tau_minus_g2",
    ),
    RowSpec(9, "known", "pd", "K_r", "J^T e + K_r r", note="baseline: no adaptive term"),
    RowSpec(
        10,
        "uncertain",
        "afl-fixed-fair",
        "K_r",
        "J_hat^T e + K_r r + w^T phi(p_fair, Delta_fair, chi)",
        note="beyond the paper: fixed MFs placed from the reference ranges",
    ),
    RowSpec(
        11,
        "uncertain",
        "nn",
        "matched",
        "J_hat^T e + K r + w_nn^T psi(chi), K effort-matched to row 4",
        note="beyond the paper: K = s K_r effort-matched to row 4 on int_tau_minus_g2",
    ),
    RowSpec(12, "uncertain", "pd", "K_r", "J_hat^T e + K_r r", note="baseline: no adaptive term"),
    RowSpec(
        13,
        "true",
        "computed-torque",
        "alpha",
        "M J^-1 (xdd_d + 2 alpha e_dot + alpha^2 e - Jdot qdot) + C qdot + G + F qdot",
        note="ideal reference: knows the true M, C, G, F and J (not adaptive)",
    ),
)
#: which AFL row an effort-matched row (or a ratio) refers to.
AFL_ROW = {"known": 1, "uncertain": 4, "true": 1}
#: the rows whose first-seed run is replayed in Meshcat (one per Jacobian case)
REPLAY_ROWS = {"known-jacobian": 1, "uncertain-jacobian": 4}
#: the persistently exciting uncertain-Jacobian scenario whose Fig. 6 stands beside row 4's
PE_SCENARIO = "uncertain-jacobian-pe"


@dataclass
class RunRecord:
    """One simulation of one row and seed."""

    row: int
    seed: int
    K_r: list
    int_e2: float
    int_tau2: float
    e_final_norm: float
    max_e_after_10s: float
    wall_time_s: float
    status: str = "ok"
    #: ``int |tau - g(q)|^2 dt`` [N^2 m^2 s] (NaN when the scenario does not integrate it)
    int_tau_minus_g2: float = math.nan
    #: everything :func:`safl.analysis.runs.metrics.compute_metrics` reported (empty on failure)
    metrics: dict = field(default_factory=dict)
    match: str = ""
    match_scale: float = math.nan
    match_range: tuple = (math.nan, math.nan)


@dataclass
class ReproduceResult:
    """Everything :func:`reproduce` produced."""

    rows: tuple
    runs: list
    summary: list
    rankings: list
    paths: dict = field(default_factory=dict)
    table_markdown: str = ""
    #: one line per paper comparison: is the paper's ordering reproduced (as in ``index.md``)
    orderings: list = field(default_factory=list)


def _fmt(v: float, digits: int = 4) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "--"
    return f"{v:.{digits}g}"


def _mean_std(values: Sequence[float]) -> tuple[float, float, int]:
    vals = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if len(vals) == 0:
        return math.nan, math.nan, 0
    std = float(np.std(vals, ddof=1)) if len(vals) > 1 else 0.0
    return float(np.mean(vals)), std, len(vals)


def _gains_text(spec: RowSpec, K_r: Sequence[float], runs: list[RunRecord]) -> str:
    if spec.gains == "K_a":
        return f"K_a = diag{{{K_A[0]:g}, {K_A[1]:g}}} (paper)"
    if spec.gains == "K_b":
        return f"K_b = diag{{{K_B[0]:g}, {K_B[1]:g}}} (paper)"
    if spec.gains == "matched":
        scales = [r.match_scale for r in runs if math.isfinite(r.match_scale)]
        n_ok = sum(1 for r in runs if r.match.startswith("matched"))
        if not scales:
            return "matched: no run"
        return (
            f"matched (auto): s K_r, s in [{min(scales):.3g}, {max(scales):.3g}], {n_ok}/{len(runs)} seeds "
            f"within {100 * EFFORT_RTOL:g} %"
        )
    if spec.gains == "alpha":
        return "K_p = alpha^2, K_v = 2 alpha (true model)"
    return f"K_r = diag{{{K_r[0]:g}, {K_r[1]:g}}}"


def _match_note(spec: RowSpec, runs: list[RunRecord]) -> str:
    """The note of an effort-matched row: what the search found, from its runs (``spec.note``
    and whether each seed's int_tau_minus_g2 came within the tolerance of the AFL row's, or
    no scale of the bracket reached it)."""
    n_ok = sum(1 for r in runs if r.match.startswith("matched"))
    a, b = DEFAULT_BRACKET
    tol, n = f"{100 * EFFORT_RTOL:g} %", len(runs)
    if runs and n_ok == n:
        return f"{spec.note}: within {tol} in {n_ok}/{n} seeds"
    if n_ok == 0:
        return (
            f"{spec.note}: no s in [{a:g}, {b:g}] brings it within {tol} (0/{n} seeds; the closest s is shown, "
            f"table 'Effort matching')"
        )
    return (
        f"{spec.note}: within {tol} in {n_ok}/{n} seeds; in the other {n - n_ok} no s in [{a:g}, {b:g}] "
        f"reaches it (the closest s is shown, table 'Effort matching')"
    )


def _scenario_for(spec: RowSpec, seed: int, duration: float | None, mode: str = "ideal"):
    sc = load_scenario(spec.scenario_name)
    if mode == "sim-to-real":
        apply_sim_to_real(sc)
    sc.controller = spec.controller
    sc.seed = int(seed)
    if duration is not None:
        sc.duration_s = float(duration)
    if spec.gains == "K_a":
        sc.gains.K_r = list(K_A)
    elif spec.gains == "K_b":
        sc.gains.K_r = list(K_B)
    sc.name = f"row{spec.row}-{spec.jacobian}-{spec.controller}"
    validate_scenario(sc)
    return sc


def _metered(sc):
    """``sc`` with the effort-beyond-gravity meter on (``effort_beyond_gravity: true``): the
    run that gives a row's ``int_tau_minus_g2`` (module docstring); ``sc`` is not modified."""
    return replace(sc, effort_beyond_gravity=True)


def _effort_beyond_gravity(sc) -> float:
    """``int |tau - g(q)|^2 dt`` [N^2 m^2 s] of ``sc``'s metered run (NaN if it stopped)."""
    try:
        value = simulate(_metered(sc)).int_tau_minus_g2
    except SimulationDivergedError:
        return math.nan
    return math.nan if value is None else float(value)


def _record(spec: RowSpec, seed: int, res, K_r, wall: float, effort: float | None = None) -> RunRecord:
    """The record of a finished run; its figures are those of :func:`compute_metrics` (the
    same numbers ``safl simulate`` prints for the same run). ``effort``: the row's
    ``int_tau_minus_g2`` from its metered run (:func:`_effort_beyond_gravity`), put into the
    record and its metrics."""
    m = compute_metrics(res)
    peak = m["max_e_norm_after_10s"]
    if effort is not None:
        m["int_tau_minus_g2"] = None if not math.isfinite(effort) else float(effort)
    effort = m["int_tau_minus_g2"]
    return RunRecord(
        row=spec.row,
        seed=seed,
        K_r=[float(k) for k in K_r],
        int_e2=m["int_e2"],
        int_tau2=m["int_tau2"],
        e_final_norm=m["e_final_norm"],
        max_e_after_10s=math.nan if peak is None else peak,
        wall_time_s=wall,
        metrics=m,
        int_tau_minus_g2=math.nan if effort is None else effort,
    )


def _failed(spec: RowSpec, seed: int, K_r, wall: float, err: Exception) -> RunRecord:
    return RunRecord(
        row=spec.row,
        seed=seed,
        K_r=[float(k) for k in K_r],
        int_e2=math.nan,
        int_tau2=math.nan,
        e_final_norm=math.nan,
        max_e_after_10s=math.nan,
        wall_time_s=wall,
        status=f"diverged: {err}".replace("\n", " "),
    )


def run_rows(
    seeds: Sequence[int],
    duration: float | None = None,
    rows: Sequence[RowSpec] = ROWS,
    log: Callable[[str], None] | None = None,
    mode: str = "ideal",
) -> tuple[list[RunRecord], dict]:
    """Runs every row for every seed. Returns the records and the first seed's results
    (for the figures), keyed by row number."""
    log = log or (lambda s: None)
    records: list[RunRecord] = []
    first: dict[int, object] = {}
    by_key: dict[tuple[int, int], RunRecord] = {}
    total = len(rows) * len(seeds)
    k = 0
    t_start = _time.perf_counter()
    for seed in seeds:
        for spec in rows:
            k += 1
            sc = _scenario_for(spec, seed, duration, mode)
            prefix = f"[{k:3d}/{total}] row {spec.row:2d} {spec.jacobian:9s} {spec.controller:15s} seed {seed}"
            t0 = _time.perf_counter()
            res = None
            if spec.gains == "matched":
                target_rec = by_key.get((AFL_ROW[spec.jacobian], seed))
                metric = "int_tau_minus_g2"
                target = None if target_rec is None else getattr(target_rec, metric)
                if target is None or not math.isfinite(target):
                    rec = _failed(spec, seed, sc.gains.K_r, 0.0, RuntimeError("no AFL run to match"))
                else:

                    def prog(ev, prefix=prefix):
                        val = "diverged" if ev.value is None else f"{metric} = {ev.value:.6g}"
                        log(f"{prefix}   effort search: K = {ev.scale:.4g} K_r -> {val}")

                    # the search runs metered; the row's own figures come from the plain run at the found K
                    m = match_effort(_metered(sc), target, progress=prog, metric=metric)
                    if m.result is not None:
                        sc.gains.K_r = [float(k) for k in m.K_r]
                        try:
                            res = simulate(sc)
                            rec = _record(spec, seed, res, m.K_r, _time.perf_counter() - t0, effort=m.value)
                        except SimulationDivergedError as err:
                            rec = _failed(spec, seed, m.K_r, _time.perf_counter() - t0, err)
                    else:
                        rec = _failed(spec, seed, m.K_r, _time.perf_counter() - t0, RuntimeError(m.message))
                    rec.match = m.message
                    rec.match_scale = float(m.scale)
                    rec.match_range = tuple(float(v) for v in m.achieved_range)
            else:
                try:
                    res = simulate(sc, keep_diagram=seed == seeds[0] and spec.row in REPLAY_ROWS.values())
                    effort = _effort_beyond_gravity(sc)
                    rec = _record(spec, seed, res, sc.gains.K_r, _time.perf_counter() - t0, effort=effort)
                except SimulationDivergedError as err:
                    rec = _failed(spec, seed, sc.gains.K_r, _time.perf_counter() - t0, err)
            records.append(rec)
            by_key[(spec.row, seed)] = rec
            if seed == seeds[0] and res is not None:
                first[spec.row] = res
            status = (
                f"int_e2 = {rec.int_e2:.4g} m^2 s, int_tau2 = {rec.int_tau2:.6g} N^2 m^2 s"
                if rec.status == "ok"
                else rec.status[:120]
            )
            elapsed = _time.perf_counter() - t_start
            log(
                f"{prefix}: {status}  ({rec.wall_time_s:.1f} s; {elapsed:.0f} s elapsed, "
                f"~{elapsed * (total - k) / k:.0f} s left)"
            )
    return records, first


def summarize(records: list[RunRecord], rows: Sequence[RowSpec] = ROWS) -> list[dict]:
    """Per-row mean/std over seeds, the paper's values and ratios to the AFL row."""
    out = []
    means = {}
    for spec in rows:
        runs = [r for r in records if r.row == spec.row]
        e_m, e_s, n_ok = _mean_std([r.int_e2 for r in runs])
        t_m, t_s, _ = _mean_std([r.int_tau2 for r in runs])
        g_m, g_s, _ = _mean_std([r.int_tau_minus_g2 for r in runs])
        means[spec.row] = (e_m, t_m)
        K = runs[0].K_r if runs else []
        out.append(
            {
                "row": spec.row,
                "jacobian": spec.jacobian,
                "controller": spec.controller,
                "gains": _gains_text(spec, K, runs),
                "label": spec.label,
                "in_paper": spec.in_paper,
                "int_e2": e_m,
                "int_e2_std": e_s,
                "int_tau2": t_m,
                "int_tau2_std": t_s,
                "int_tau_minus_g2": g_m,
                "int_tau_minus_g2_std": g_s,
                "paper_int_e2": spec.paper_int_e2,
                "paper_int_tau2": spec.paper_int_tau2,
                "n_seeds": len(runs),
                "n_ok": n_ok,
                "note": _match_note(spec, runs) if spec.gains == "matched" else spec.note,
                "max_e_after_10s": _mean_std([r.max_e_after_10s for r in runs])[0],
            }
        )
    for row in out:
        ref = AFL_ROW[row["jacobian"]]
        ref_spec = next((s for s in rows if s.row == ref), None)
        e_ref = means.get(ref, (math.nan, math.nan))[0]
        row["int_e2_ratio_to_afl"] = row["int_e2"] / e_ref if e_ref and math.isfinite(e_ref) else math.nan
        row["paper_int_e2_ratio_to_afl"] = (
            row["paper_int_e2"] / ref_spec.paper_int_e2
            if row["paper_int_e2"] is not None and ref_spec is not None and ref_spec.paper_int_e2
            else None
        )
    return out


def rankings(records: list[RunRecord], rows: Sequence[RowSpec] = ROWS) -> list[dict]:
    """Seed-by-seed comparisons of int_e2 (the AFL row against the others of its case)."""
    by = {(r.row, r.seed): r for r in records}
    seeds = sorted({r.seed for r in records})
    out = []
    for case in ("known", "uncertain"):
        afl = AFL_ROW[case]
        for spec in rows:
            if spec.row == afl or spec.jacobian not in (case, "true"):
                continue
            wins = n = 0
            ratios = []
            for s in seeds:
                a, o = by.get((afl, s)), by.get((spec.row, s))
                if a is None or o is None or not (math.isfinite(a.int_e2) and math.isfinite(o.int_e2)):
                    continue
                n += 1
                wins += a.int_e2 < o.int_e2
                ratios.append(o.int_e2 / a.int_e2)
            out.append(
                {
                    "case": case,
                    "afl_row": afl,
                    "other_row": spec.row,
                    "other": spec.controller,
                    "other_gains": spec.gains,
                    "afl_wins": wins,
                    "seeds": n,
                    "median_ratio": float(np.median(ratios)) if ratios else math.nan,
                    "min_ratio": float(np.min(ratios)) if ratios else math.nan,
                    "max_ratio": float(np.max(ratios)) if ratios else math.nan,
                }
            )
    return out


# ------------------------------------------------------------------------------- writing
#: columns of ``table2.csv``
CSV_FIELDS = (
    "row",
    "jacobian",
    "controller",
    "gains",
    "int_e2",
    "int_e2_std",
    "int_tau2",
    "int_tau2_std",
    "int_tau_minus_g2",
    "int_tau_minus_g2_std",
    "paper_int_e2",
    "paper_int_tau2",
    "int_e2_ratio_to_afl",
    "paper_int_e2_ratio_to_afl",
    "max_e_after_10s",
    "n_seeds",
    "n_ok",
    "in_paper",
    "label",
    "note",
)


def write_csv(summary: list[dict], path: Path) -> Path:
    """Writes the per-row summary to ``path`` (columns :data:`CSV_FIELDS`); returns ``path``."""
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_FIELDS, extrasaction="ignore")
        w.writeheader()
        for row in summary:
            w.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in CSV_FIELDS})
    return path


def write_runs_csv(records: list[RunRecord], path: Path) -> Path:
    """Writes one line per simulation (row, seed, gains, figures of merit, status) to ``path``; returns ``path``."""
    fields = (
        "row",
        "seed",
        "K_r",
        "int_e2",
        "int_tau2",
        "int_tau_minus_g2",
        "e_final_norm",
        "max_e_after_10s",
        "wall_time_s",
        "status",
        "match",
        "match_scale",
    )
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(fields)
        for r in records:
            w.writerow(
                [
                    r.row,
                    r.seed,
                    " ".join(f"{k:g}" for k in r.K_r),
                    r.int_e2,
                    r.int_tau2,
                    r.int_tau_minus_g2,
                    r.e_final_norm,
                    r.max_e_after_10s,
                    f"{r.wall_time_s:.2f}",
                    r.status,
                    r.match,
                    r.match_scale,
                ]
            )
    return path


def _pm(mean: float, std: float, n: int, digits: int = 4) -> str:
    if not math.isfinite(mean):
        return "diverged"
    return _fmt(mean, digits) if n <= 1 else f"{_fmt(mean, digits)} ± {_fmt(std, 2)}"


def table_markdown(
    summary: list[dict], ranks: list[dict], seeds: Sequence[int], duration_text: str, records: Sequence[RunRecord] = ()
) -> str:
    """Table II as Markdown: the per-row means (and std over seeds) beside the paper's numbers, the orderings, and
    the runs."""
    n = len(seeds)
    lines = [
        f"# Table II, reproduced in simulation ({duration_text}, "
        f"{'seed ' + str(seeds[0]) if n == 1 else f'{n} seeds {seeds[0]}-{seeds[-1]}, mean ± std (ddof 1)'})",
        "",
        "int_e2 = ∫‖e‖² dt [m² s], int_tau2 = ∫‖τ‖² dt [N² m² s] (the paper's effort figure; on this arm it is "
        "dominated by gravity, ≈ 293 N² m² s in every row), int_tau_minus_g2 = ∫‖τ − g(q)‖² dt [N² m² s] (the "
        "effort beyond gravity compensation, g from the plant at the true q; the figure the effort-matched NN "
        "rows match). Rows 1-6 are the paper's, in its order; "
        "the paper's values are its experiment's (different scale: compare ratios and orderings, "
        "docs/paper-corrections.md §8). 'ratio' = int_e2 / int_e2 of the AFL row of the same case (row 1 or 4).",
        "",
        "| row | jacobian | controller | gains | int_e2 | int_tau2 | int_tau_minus_g2 | ratio | paper int_e2 "
        "| paper int_tau2 | paper ratio | seeds ok | note |",
        "|---:|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in summary:
        seeds_ok = f"{r['n_ok']}/{r['n_seeds']}"
        lines.append(
            f"| {r['row']} | {r['jacobian']} | `{r['controller']}` | {r['gains']} | "
            f"{_pm(r['int_e2'], r['int_e2_std'], r['n_ok'])} | {_pm(r['int_tau2'], r['int_tau2_std'], r['n_ok'], 6)} | "
            f"{_pm(r['int_tau_minus_g2'], r['int_tau_minus_g2_std'], r['n_ok'])} | "
            f"{_fmt(r['int_e2_ratio_to_afl'], 3)} | {_fmt(r['paper_int_e2'])} | {_fmt(r['paper_int_tau2'])} | "
            f"{_fmt(r['paper_int_e2_ratio_to_afl'], 3)} | {seeds_ok} | {r['note']} |"
        )
    lines += [
        "",
        "## Rankings in int_e2 (seed by seed)",
        "",
        "| case | AFL row | vs row | controller (gains) | AFL lower in | median ratio other/AFL | range |",
        "|---|---:|---:|---|---:|---:|---|",
    ]
    for k in ranks:
        lines.append(
            f"| {k['case']} | {k['afl_row']} | {k['other_row']} | `{k['other']}` ({k['other_gains']}) | "
            f"{k['afl_wins']}/{k['seeds']} | {_fmt(k['median_ratio'], 3)} | "
            f"[{_fmt(k['min_ratio'], 3)}, {_fmt(k['max_ratio'], 3)}] |"
        )
    matched = [r for r in records if r.match]
    if matched:
        lines += [
            "",
            "## Effort matching (rows 8 and 11)",
            "",
            "| row | seed | result | (max - min) of the matched figure over the bracket, relative |",
            "|---:|---:|---|---:|",
        ]
        for r in matched:
            value = r.int_tau_minus_g2 if math.isfinite(r.int_tau_minus_g2) else r.int_tau2
            target = value if math.isfinite(value) else math.nan
            spread = (r.match_range[1] - r.match_range[0]) / target if target else math.nan
            lines.append(f"| {r.row} | {r.seed} | {r.match} | {_fmt(100 * spread, 3)} % |")
    lines += [
        "",
        "Gains: rows with `K_r` use the scenario's K_r = diag{50, 20}; rows 2 and 5 use the paper's "
        "K_a and K_b as given; rows 8 and 11 scale K_r by s found per seed by "
        "`safl.analysis.studies.effort_matching.match_effort` on int_tau_minus_g2 (bracket "
        f"[{DEFAULT_BRACKET[0]:g}, {DEFAULT_BRACKET[1]:g}], {100 * EFFORT_RTOL:g} %); "
        "row 13 uses its own "
        "task-space PD gains on the true model. The uncertain-Jacobian case has no separate "
        "computed-torque row: that controller uses the true kinematics, so its row would be identical.",
        "",
    ]
    return "\n".join(lines)


def _fig6(res, title: str, path: Path) -> Path:
    """Fig. 6 of ``res`` with its caption (the measured excitation and outcome) under the axes."""
    fig = plots.link_lengths_figure(
        res.t, link_length_estimates(res), true_link_lengths(res), title, caption=fig6_caption(res)
    )
    return plots.save(fig, path)


def write_figures(first: dict, out: Path, summary: list[dict]) -> dict[str, Path]:
    """Figs. 2-7 (paper style) from the first seed's runs, plus two comparison figures."""
    paths: dict[str, Path] = {}
    afl_k, afl_u = first.get(1), first.get(4)
    if afl_k is not None:
        paths["fig2"] = plots.save(
            plots.task_error_figure(afl_k.t, afl_k.e, "Fig. 2: known Jacobian, tracking error e(t) (AFL)"),
            out / "fig2_known_error.png",
        )
        paths["fig3"] = plots.save(
            plots.torque_figure(afl_k.t, afl_k.tau, "Fig. 3: known Jacobian, control torque τ(t) (AFL)"),
            out / "fig3_known_torque.png",
        )
    if afl_u is not None:
        paths["fig4"] = plots.save(
            plots.task_error_figure(afl_u.t, afl_u.e, "Fig. 4: uncertain Jacobian, tracking error e(t) (AFL)"),
            out / "fig4_uncertain_error.png",
        )
        paths["fig5"] = plots.save(
            plots.torque_figure(afl_u.t, afl_u.tau, "Fig. 5: uncertain Jacobian, control torque τ(t) (AFL)"),
            out / "fig5_uncertain_torque.png",
        )
        paths["fig6"] = _fig6(
            afl_u, "Fig. 6: uncertain Jacobian, estimates of link lengths (AFL)", out / "fig6_link_lengths.png"
        )
    paths["fig7"] = plots.save(
        plots.membership_figure(0.0, 2.0, "Fig. 7: 1-D MF for $\\Delta = 2$, $p = 0$"), out / "fig7_membership.png"
    )
    labels = {r["row"]: f"{r['row']}: {r['controller']} ({r['gains'].split(' (')[0].split(':')[0]})" for r in summary}
    for case, rows in (("known", (1, 2, 3, 7, 8, 9, 13)), ("uncertain", (4, 5, 6, 10, 11, 12))):
        curves = [(labels[row], *task_error_series(first[row])) for row in rows if first.get(row) is not None]
        fig = plots.error_norm_comparison_figure(curves, f"{case} Jacobian: all controllers (first seed)")
        paths[f"compare_{case}"] = plots.save(fig, out / f"fig_compare_{case}.png")
    return paths


#: (file stem, caption) of Figs. 2-7
FIGURE_CAPTIONS = (
    ("fig2", "Fig. 2. Known Jacobian case: task-space tracking error e(t) (row 1, AFL)."),
    ("fig3", "Fig. 3. Known Jacobian case: control input torque τ(t) (row 1)."),
    ("fig4", "Fig. 4. Uncertain Jacobian case: task-space tracking error e(t) (row 4, AFL)."),
    ("fig5", "Fig. 5. Uncertain Jacobian case: control input torque τ(t) (row 4)."),
    ("fig6", "Fig. 6. Uncertain Jacobian case: estimates of the link lengths (row 4; dashed: true lengths)."),
    ("fig6_pe", "Fig. 6 on the persistently exciting path (scenario uncertain-jacobian-pe, AFL)."),
    ("fig7", "Fig. 7. 1-D MF for Δ = 2, p = 0."),
    ("compare_known", "Beyond the paper: ‖e(t)‖ of every known-Jacobian row (log scale)."),
    ("compare_uncertain", "Beyond the paper: ‖e(t)‖ of every uncertain-Jacobian row (log scale)."),
)


def write_index(
    out: Path,
    table_md: str,
    fig_paths: dict[str, Path],
    header: str,
    orderings: Sequence[str] = (),
    captions: dict[str, str] | None = None,
    extra: str = "",
) -> Path:
    """``index.md``: the header, the table, one line per paper comparison (is the paper's
    ordering reproduced, over how many seeds), every figure with its caption
    (``captions`` replaces a default caption of :data:`FIGURE_CAPTIONS`), and ``extra``."""
    captions = {**dict(FIGURE_CAPTIONS), **(captions or {})}
    lines = [header, "", table_md, ""]
    if orderings:
        lines += [
            "## Is the paper's ordering reproduced?",
            "",
            "One line per pair of the paper's rows of a Jacobian case and figure of merit (the paper's "
            "values give the claimed order; 'reproduced' counts the seeds whose simulated values are in "
            "that order).",
            "",
            *orderings,
            "",
        ]
    lines += ["## Figures", ""]
    for key in [k for k, _ in FIGURE_CAPTIONS] + [k for k in captions if k not in dict(FIGURE_CAPTIONS)]:
        if key in fig_paths:
            lines += [f"![{captions[key]}]({fig_paths[key].name})", "", f"*{captions[key]}*", ""]
    if extra:
        lines += [extra, ""]
    lines += ["Files: `table2.csv` (per row), `runs.csv` (per simulation), `table2.md`.", ""]
    path = out / "index.md"
    path.write_text("\n".join(lines))
    return path


def _pe_run(seed: int, duration: float | None, mode: str, log):
    """The AFL run of :data:`PE_SCENARIO` (for the second Fig. 6), or ``None`` if it stopped."""
    sc = load_scenario(PE_SCENARIO)
    if mode == "sim-to-real":
        apply_sim_to_real(sc)
    sc.seed = int(seed)
    if duration is not None:
        sc.duration_s = float(duration)
    try:
        res = simulate(sc)
    except SimulationDivergedError as err:
        log(f"{PE_SCENARIO}: {err}")
        return None
    log(f"{PE_SCENARIO}: int_e2 = {res.int_e2:.4g} m^2 s ({res.wall_time_s:.1f} s)")
    return res


def reproduce(
    out_dir: str | Path,
    *,
    duration: float | None = None,
    seeds: int = 1,
    log: Callable[[str], None] | None = None,
    rows: Sequence[RowSpec] = ROWS,
    mode: str = "ideal",
) -> ReproduceResult:
    """Runs Table II (+ extra rows) and writes every output (module docstring).

    Args:
        out_dir: output folder (created).
        duration: simulated time per run [s]; ``None`` keeps each scenario's (60 s).
        seeds: number of initial-estimate seeds (``0 .. seeds - 1``), >= 1.
        log: progress sink (one line per simulation); ``None`` prints to stderr.
        rows: the rows to run (default :data:`ROWS`).
        mode: ``ideal`` or ``sim-to-real`` (:data:`MODES`).

    Raises:
        ValueError: ``seeds < 1`` or a non-positive ``duration``.
    """
    if not isinstance(seeds, (int, np.integer)) or seeds < 1:
        raise ValueError(f"seeds: expected an integer >= 1, got {seeds!r}")
    if mode not in MODES:
        raise ValueError(f"mode: expected one of {list(MODES)}, got {mode!r}")
    if duration is not None and not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration: must be > 0 s, got {duration}")
    if log is None:

        def log(s):
            print(s, file=sys.stderr, flush=True)

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    seed_list = list(range(int(seeds)))
    t0 = _time.perf_counter()
    records, first = run_rows(seed_list, duration, rows, log, mode)
    summary = summarize(records, rows)
    ranks = rankings(records, rows)
    duration_text = f"{duration:g} s per run" if duration is not None else "scenario duration (60 s) per run"
    table_md = table_markdown(summary, ranks, seed_list, duration_text, records)
    paths = {
        "table2_csv": write_csv(summary, out / "table2.csv"),
        "runs_csv": write_runs_csv(records, out / "runs.csv"),
    }
    (out / "table2.md").write_text(table_md + "\n")
    paths["table2_md"] = out / "table2.md"
    figs = write_figures(first, out, summary)
    captions = {}
    if first.get(4) is not None:
        captions["fig6"] = fig6_caption(first[4])
    pe = _pe_run(seed_list[0], duration, mode, log or (lambda s: None))
    if pe is not None:
        figs["fig6_pe"] = _fig6(
            pe, "Fig. 6 (persistently exciting path): estimates of link lengths (AFL)", out / "fig6_link_lengths_pe.png"
        )
        captions["fig6_pe"] = fig6_caption(pe)
    paths.update(figs)
    replays = {name: first[row] for name, row in REPLAY_ROWS.items() if first.get(row) is not None}
    replay_md = ""
    if replays:
        replay_paths = write_replays(replays, out)
        paths.update({f"replay_{k}": v for k, v in replay_paths.items()})
        replay_md = replay_links_markdown(replay_paths, out)
    import safl

    header = (
        f"# safl reproduce: Section VI of Yilmaz et al. (IEEE TIE 2021) in simulation\n\n"
        f"safl {safl.__version__}, drake {drake_version()}; "
        f"mode {mode}; {len(records)} simulations, {_time.perf_counter() - t0:.0f} s wall. Scenarios "
        f"`known-jacobian` and `uncertain-jacobian` as committed (`safl show-config`)."
    )
    orderings = paper_ordering_lines(records, rows)
    paths["index"] = write_index(out, table_md, figs, header, orderings, captions, replay_md)
    return ReproduceResult(
        rows=tuple(rows),
        runs=records,
        summary=summary,
        rankings=ranks,
        paths=paths,
        table_markdown=table_md,
        orderings=orderings,
    )
