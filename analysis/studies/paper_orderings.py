"""Is the paper's ordering of Table II reproduced, comparison by comparison, seed by seed?

The simulation and the paper's experiment differ in scale (the paper does not state its
horizon; its plant is the real arm), so the comparable statements are orderings: within one
Jacobian case, the paper's values order its rows (e.g. ``int_e2``: AFL 0.0870 < NN 0.3315 <
fixed-MF AFL 0.5828 with the known Jacobian). :func:`paper_orderings` checks every pair of
the paper's rows of a case, per figure of merit, on every seed of a set of Table II records,
and :func:`paper_ordering_lines` writes one line per comparison for ``results/index.md``.

When the paper's two values are within ``tie_rtol`` of each other (``int_tau2`` of the AFL and
NN rows: 5758 vs 5811, the "similar amount of control effort" the NN gains were chosen for),
the paper claims *comparable*, not an ordering; such a pair counts as reproduced on a seed
when the simulated values are within ``tie_rtol`` of each other too.

A strict ordering ``a < b`` counts as reproduced on a seed only when the simulated ``b``
exceeds ``a`` by more than ``order_rtol`` of ``b`` (2 %: a difference of 0.3 % is no
ordering), and, over several seeds, only when the difference of the rows' means also exceeds
the seeds' spread (the sum of the two rows' sample standard deviations); otherwise the verdict
is ``"no"`` or ``"partly"``, never ``"yes"``.
"""

from __future__ import annotations

import itertools
import math
from typing import Iterable, Sequence

#: figures of merit for which the paper gives values (``RowSpec.paper_<metric>``).
PAPER_METRICS = ("int_e2", "int_tau2")


#: a strict ordering needs a simulated difference beyond this share of the larger value
ORDER_RTOL = 0.02


def paper_orderings(
    records: Iterable,
    rows: Sequence,
    metrics: Sequence[str] = PAPER_METRICS,
    tie_rtol: float = 0.02,
    order_rtol: float = ORDER_RTOL,
) -> list[dict]:
    """Per case, metric and pair of the paper's rows: on how many seeds the simulated
    ordering agrees with the paper's.

    Args:
        records: Table II runs with attributes ``row``, ``seed``, ``status`` (``"ok"`` for a
            finished run) and the metrics (e.g. :class:`safl.analysis.studies.reproduce.RunRecord`).
        rows: row specifications with ``row``, ``jacobian``, ``controller``, ``in_paper`` and
            ``paper_<metric>`` (default :data:`safl.analysis.studies.reproduce.ROWS`).
        metrics: the figures of merit to compare; each needs the paper's values.
        tie_rtol: relative difference below which two paper values count as comparable.
        order_rtol: relative difference a simulated strict ordering must exceed (module docstring).

    Returns:
        one dict per comparison: ``case``, ``metric``, ``lower_row``/``higher_row`` (the paper's
        smaller and larger value), their controllers, ``paper_lower``/``paper_higher``,
        ``claim`` (``"<"`` or ``"~"``), ``seeds`` (seeds with both runs finished),
        ``seeds_reproduced``, ``reproduced`` (``"yes"``: every seed, ``"no"``: none,
        ``"partly"``, ``"no runs"``), ``median_ratio`` (simulated higher / lower),
        ``mean_difference`` (mean of the higher row minus mean of the lower row) and
        ``seed_spread`` (the sum of their sample standard deviations; 0 with one seed).

    Raises:
        ValueError: a metric without paper values, or ``tie_rtol`` not in [0, 1).
    """
    if not (0.0 <= tie_rtol < 1.0):
        raise ValueError(f"tie_rtol: must be in [0, 1), got {tie_rtol}")
    if not (0.0 <= order_rtol < 1.0):
        raise ValueError(f"order_rtol: must be in [0, 1), got {order_rtol}")
    for m in metrics:
        if not any(getattr(s, f"paper_{m}", None) is not None for s in rows):
            raise ValueError(f"metrics: the paper gives no values for {m!r}; valid: {list(PAPER_METRICS)}")
    by = {(r.row, r.seed): r for r in records}
    seeds = sorted({s for _, s in by})
    out = []
    for case in sorted({s.jacobian for s in rows if s.in_paper}):
        paper_rows = [s for s in rows if s.in_paper and s.jacobian == case]
        for m in metrics:
            for a, b in itertools.combinations(paper_rows, 2):
                pa, pb = getattr(a, f"paper_{m}"), getattr(b, f"paper_{m}")
                if pa is None or pb is None:
                    continue
                lo, hi = (a, b) if pa <= pb else (b, a)
                plo, phi = min(pa, pb), max(pa, pb)
                tie = (phi - plo) <= tie_rtol * phi
                n = ok = 0
                ratios, lows, highs = [], [], []
                for seed in seeds:
                    rl, rh = by.get((lo.row, seed)), by.get((hi.row, seed))
                    if rl is None or rh is None or rl.status != "ok" or rh.status != "ok":
                        continue
                    vl, vh = float(getattr(rl, m)), float(getattr(rh, m))
                    if not (math.isfinite(vl) and math.isfinite(vh)) or vl <= 0:
                        continue
                    n += 1
                    ratios.append(vh / vl)
                    lows.append(vl)
                    highs.append(vh)
                    ok += (abs(vh - vl) <= tie_rtol * max(abs(vh), abs(vl))) if tie else (vh - vl > order_rtol * vh)
                diff = (sum(highs) - sum(lows)) / n if n else math.nan
                spread = _std(highs) + _std(lows)
                if not tie and n > 1 and ok == n and not diff > spread:
                    ok = n - 1  # every seed, but within the seeds' spread: not reproduced on all of them
                ratios.sort()
                median = 0.5 * (ratios[(len(ratios) - 1) // 2] + ratios[len(ratios) // 2]) if ratios else math.nan
                out.append(
                    {
                        "case": case,
                        "metric": m,
                        "lower_row": lo.row,
                        "higher_row": hi.row,
                        "lower_controller": lo.controller,
                        "higher_controller": hi.controller,
                        "paper_lower": plo,
                        "paper_higher": phi,
                        "claim": "~" if tie else "<",
                        "seeds": n,
                        "seeds_reproduced": int(ok),
                        "reproduced": ("no runs" if n == 0 else "yes" if ok == n else "no" if ok == 0 else "partly"),
                        "median_ratio": median,
                        "mean_difference": diff,
                        "seed_spread": spread,
                    }
                )
    return out


def _std(values: list[float]) -> float:
    """Sample standard deviation (0 for fewer than two values)."""
    if len(values) < 2:
        return 0.0
    mean = sum(values) / len(values)
    return math.sqrt(sum((v - mean) ** 2 for v in values) / (len(values) - 1))


def paper_ordering_lines(
    records: Iterable,
    rows: Sequence,
    metrics: Sequence[str] = PAPER_METRICS,
    tie_rtol: float = 0.02,
    order_rtol: float = ORDER_RTOL,
) -> list[str]:
    """One Markdown bullet per comparison of :func:`paper_orderings`, e.g. ``- known, int_e2:
    paper row 1 (afl) 0.087 < row 2 (nn) 0.3315; reproduced: partly, 1 of 3 seeds (median
    simulated ratio row 2 / row 1 = 0.52)``."""
    lines = []
    for c in paper_orderings(records, rows, metrics, tie_rtol, order_rtol):
        rel = f"< (by more than {100 * order_rtol:g} %)" if c["claim"] == "<" else f"~ (within {100 * tie_rtol:g} %)"
        spread = f", seeds' spread {c['seed_spread']:.3g}" if c["seeds"] > 1 and c["claim"] == "<" else ""
        lines.append(
            f"- {c['case']}, {c['metric']}: paper row {c['lower_row']} ({c['lower_controller']}) "
            f"{c['paper_lower']:.4g} {rel} row {c['higher_row']} ({c['higher_controller']}) {c['paper_higher']:.4g}; "
            f"reproduced: {c['reproduced']}, {c['seeds_reproduced']} of {c['seeds']} seeds "
            f"(median simulated ratio row {c['higher_row']} / row {c['lower_row']} = {c['median_ratio']:.3g}"
            f"{spread})"
        )
    return lines
