"""Effort matching: scale a controller's ``K_r`` so that its effort matches a target.

Section VI retunes the NN controller's gain (``K_a = diag{55, 22}``, ``K_b = diag{65, 26}``)
"so that similar amount of control efforts were obtained". :func:`match_effort` does it
automatically: ``K_r = s * K_base`` with the scalar ``s`` found by a bracketed 1-D search on
``g(s) = int_tau2(s) - target`` (each evaluation a full closed-loop simulation):

1. ``s = 1`` (the base gains) and the bracket ends ``a``, ``b`` are evaluated (the ends are
   always run, so the achieved range of ``int_tau2`` over ``[a, b]`` is reported);
2. the first of them within ``rtol`` of the target (in that order) is the match;
3. otherwise, if ``g`` changes sign between two evaluated scales, the Illinois variant of
   regula falsi on ``log s`` narrows that bracket until ``|g| <= rtol * target`` or
   ``max_evaluations`` is reached;
4. without a sign change, :data:`GRID_POINTS` log-spaced interior scales are tried (the
   figure need not be monotonic in ``s``: the NN's effort beyond gravity has a minimum
   inside the bracket), then step 3 if one of them brackets the target;
5. if no sign change exists, the result is "no match in [a, b]" with the achieved range,
   and the closest evaluated scale is the one reported.

The matched figure is ``metric``: ``int_tau2`` (``int |tau|^2 dt``, the paper's) or
``int_tau_minus_g2`` (``int |tau - g(q)|^2 dt``, the effort beyond gravity compensation; the
scenario needs ``effort_beyond_gravity: true``). ``int_tau2`` may be dominated by gravity and
barely depend on ``K`` (it does on the paper's arm: see the range in the result), in which
case any scale matches and the base gains are kept; the effort beyond gravity does not have
that degeneracy. A run that diverges counts as an evaluation without a value (reported, never matched).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from safl.analysis.runs.simulation import SimulationDivergedError, SimulationResult, simulate
from safl.models.scenarios.schema import Scenario

#: the figures that can be matched (module docstring).
METRICS = ("int_tau2", "int_tau_minus_g2")
#: interior scales tried (log-spaced in the bracket) when the ends show no sign change.
GRID_POINTS = 5
#: relative tolerance of the match (2 %).
EFFORT_RTOL = 0.02
#: default scale bracket [a, b] for K = s * K_base.
DEFAULT_BRACKET = (0.25, 4.0)


@dataclass
class EffortEvaluation:
    """One simulation of the search: scale ``s``, gains, and its two figures of merit
    (``None`` when the run diverged; ``error`` holds the message)."""

    scale: float
    K_r: list
    int_tau2: float | None
    int_e2: float | None
    error: str | None = None
    #: the matched figure (``metric`` of :func:`match_effort`) at this scale
    value: float | None = None


@dataclass
class EffortMatch:
    """Result of :func:`match_effort`.

    Attributes:
        matched: whether a scale within ``rtol`` of the target was found.
        scale: the matched scale (or, without a match, the scale closest to the target).
        K_r: ``scale * K_base``.
        target: the target value of ``metric`` [N^2 m^2 s].
        int_tau2, int_e2: the figures of merit at ``scale``.
        bracket: ``(a, b)``.
        achieved_range: ``(min, max)`` of ``metric`` over the evaluated scales.
        evaluations: every simulation, in the order run.
        message: one line for tables and logs.
        result: the simulation at ``scale`` (None if it diverged).
    """

    matched: bool
    scale: float
    K_r: list
    target: float
    int_tau2: float | None
    int_e2: float | None
    bracket: tuple
    rtol: float
    achieved_range: tuple
    evaluations: list = field(default_factory=list)
    message: str = ""
    result: SimulationResult | None = None
    #: the matched figure's name and its value at ``scale``
    metric: str = "int_tau2"
    value: float | None = None


def _validate(target: float, bracket, rtol: float, max_evaluations: int):
    if not (isinstance(target, (int, float, np.floating)) and np.isfinite(target) and target > 0):
        raise ValueError(f"target: the AFL run's effort must be finite and > 0, got {target!r}")
    a, b = (float(v) for v in bracket)
    if not (np.isfinite(a) and np.isfinite(b) and 0 < a < 1 < b):
        raise ValueError(f"bracket: need 0 < a < 1 < b (scales of K_base), got {tuple(bracket)}")
    if not (0 < rtol < 1):
        raise ValueError(f"rtol: must be in (0, 1), got {rtol}")
    if int(max_evaluations) < 3:
        raise ValueError(f"max_evaluations: need at least 3 (s = 1, a, b), got {max_evaluations}")
    return a, b


def match_effort(
    scenario: Scenario,
    target: float,
    *,
    bracket=DEFAULT_BRACKET,
    rtol: float = EFFORT_RTOL,
    max_evaluations: int = 12,
    progress: Callable[[EffortEvaluation], None] | None = None,
    run: Callable[[Scenario], SimulationResult] = simulate,
    metric: str = "int_tau2",
) -> EffortMatch:
    """Finds ``s`` in ``bracket`` with ``|metric(s K_base) - target| <= rtol * target``.

    Args:
        scenario: the controller to retune (e.g. ``controller: nn``); ``gains.K_r`` is
            ``K_base``. Not modified.
        target: the value of ``metric`` to match, e.g. the AFL run's [N^2 m^2 s].
        bracket: ``(a, b)`` with ``0 < a < 1 < b``.
        rtol: relative tolerance (default 2 %).
        max_evaluations: cap on simulations (>= 3).
        progress: called after every simulation with its :class:`EffortEvaluation`.
        run: the simulation function (``simulate``).
        metric: ``int_tau2`` or ``int_tau_minus_g2`` (module docstring).

    Returns:
        :class:`EffortMatch`; ``matched`` is False with message
        ``"no match in [a, b]: <metric> in [lo, hi], target T"`` when no scale matches.

    Raises:
        ValueError: bad ``target``, ``bracket``, ``rtol``, ``max_evaluations`` or ``metric``
            (also when the scenario does not integrate ``int_tau_minus_g2``).
    """
    a, b = _validate(target, bracket, rtol, max_evaluations)
    if metric not in METRICS:
        raise ValueError(f"metric: expected one of {list(METRICS)}, got {metric!r}")
    if metric == "int_tau_minus_g2" and not scenario.effort_beyond_gravity:
        raise ValueError("metric: int_tau_minus_g2 needs the scenario's effort_beyond_gravity: true")
    K_base = np.asarray(scenario.gains.K_r, dtype=float)
    evals: list[EffortEvaluation] = []
    results: dict[float, SimulationResult] = {}

    def evaluate(s: float) -> EffortEvaluation:
        sc = copy.deepcopy(scenario)
        sc.gains.K_r = [float(v) for v in s * K_base]
        try:
            res = run(sc)
            ev = EffortEvaluation(
                s, list(sc.gains.K_r), float(res.int_tau2), float(res.int_e2), value=float(getattr(res, metric))
            )
            results[s] = res
        except SimulationDivergedError as err:
            ev = EffortEvaluation(s, list(sc.gains.K_r), None, None, str(err))
        evals.append(ev)
        if progress is not None:
            progress(ev)
        return ev

    def ok(ev: EffortEvaluation) -> bool:
        return ev.value is not None and abs(ev.value - target) <= rtol * target

    def finish(ev: EffortEvaluation | None, matched: bool) -> EffortMatch:
        valid = [e for e in evals if e.value is not None]
        rng = (min(e.value for e in valid), max(e.value for e in valid)) if valid else (math.nan, math.nan)
        if ev is None:  # no match: report the closest
            ev = min(valid, key=lambda e: abs(e.value - target)) if valid else evals[0]
        if matched:
            msg = (
                f"matched at K = {ev.scale:.4g} x K_base ({metric} {ev.value:.6g} vs target {target:.6g}, "
                f"{100 * (ev.value / target - 1):+.2f} %; range over [{a:g}, {b:g}]: "
                f"[{rng[0]:.6g}, {rng[1]:.6g}])"
            )
        else:
            msg = (
                f"no match in [{a:g}, {b:g}]: {metric} in [{rng[0]:.6g}, {rng[1]:.6g}], target {target:.6g} "
                f"(rtol {100 * rtol:g} %)"
            )
            failed = [e for e in evals if e.error]
            if failed:
                msg += f"; {len(failed)} run(s) diverged"
        return EffortMatch(
            matched=matched,
            scale=ev.scale,
            K_r=ev.K_r,
            target=float(target),
            int_tau2=ev.int_tau2,
            int_e2=ev.int_e2,
            bracket=(a, b),
            rtol=rtol,
            achieved_range=rng,
            evaluations=evals,
            message=msg,
            result=results.get(ev.scale),
            metric=metric,
            value=ev.value,
        )

    def sign_change():
        pts = sorted((e for e in evals if e.value is not None), key=lambda e: e.scale)
        for e0, e1 in zip(pts, pts[1:]):
            if (e0.value - target) * (e1.value - target) < 0:
                return e0, e1
        return None, None

    first = [evaluate(s) for s in (1.0, a, b)]
    for ev in first:
        if ok(ev):
            return finish(ev, True)
    # a sign change of g between neighbouring evaluated scales brackets a root; the figure
    # need not be monotonic in s, so without one a log-spaced grid of GRID_POINTS interior
    # scales is tried before giving up (the closest evaluated scale is then reported)
    lo, hi = sign_change()
    grid = [a * (b / a) ** (k / (GRID_POINTS + 1)) for k in range(1, GRID_POINTS + 1)]
    for s in (g for g in grid if abs(math.log(g)) > 1e-9):
        if lo is not None or len(evals) >= max_evaluations:
            break
        ev = evaluate(s)
        if ok(ev):
            return finish(ev, True)
        lo, hi = sign_change()
    if lo is None:
        return finish(None, False)
    x0, g0 = math.log(lo.scale), lo.value - target
    x1, g1 = math.log(hi.scale), hi.value - target
    while len(evals) < max_evaluations:
        x = x1 - g1 * (x1 - x0) / (g1 - g0)  # regula falsi on log s
        ev = evaluate(math.exp(x))
        if ev.value is None:
            return finish(None, False)
        if ok(ev):
            return finish(ev, True)
        g = ev.value - target
        if g * g1 < 0:  # root between x1 and x: x1 becomes the retained end
            x0, g0 = x1, g1
        else:  # root between x0 and x: x0 retained again, Illinois halves its value
            g0 *= 0.5
        x1, g1 = x, g
    return finish(None, False)
