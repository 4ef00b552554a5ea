"""Figures of merit of a closed-loop run (Table II and the `--json` output of the CLI).

``int_e2`` and ``int_tau2`` are integrated by the simulator itself (an ``Integrator`` on
``[|e|^2, |tau|^2]`` inside the diagram, under the same error control as the closed
loop), in m^2 s and N^2 m^2 s. ``max_e_norm_after_10s`` is the peak of the true task
error on a 10 ms grid reconstructed between the integrator steps (cubic Hermite in q, see
``closed_loop.true_task_error_on_grid``), so it does not depend on the step size;
``max_e_norm_after_10s_logged`` is the same peak over the logged steps only. Other peaks
(``max_tau_abs``, estimates) are over the logged steps.
"""

from __future__ import annotations

import numpy as np

from safl.systems.closed_loop import SimulationResult

TRANSIENT_S = 10.0


def boundary_layer_time(t: np.ndarray, estimates: np.ndarray, lower: np.ndarray | None,
                        upper: np.ndarray | None, layer: np.ndarray | None) -> float:
    """Time [s] during which at least one estimate is in its projection boundary layer
    (left-point rule over the logged steps)."""
    if lower is None or estimates.shape[1] == 0 or len(t) < 2:
        return 0.0
    inner = (estimates >= lower + layer) & (estimates <= upper - layer)
    any_in_layer = ~np.all(inner, axis=1)
    return float(np.sum(np.diff(t) * any_in_layer[:-1]))


def outer_set_violation(estimates: np.ndarray, lower: np.ndarray | None, upper: np.ndarray | None) -> float:
    """Largest distance [estimate units] by which any logged estimate left its outer set."""
    if lower is None or estimates.shape[1] == 0:
        return 0.0
    return float(max(0.0, np.max(lower - estimates), np.max(estimates - upper)))


def _max_after(res: SimulationResult, transient_s: float) -> float | None:
    """Peak true task error after the transient: on the 10 ms grid reconstructed between
    integrator steps (``SimulationResult.e_fine``) when available, else over the logged
    steps."""
    if res.e_fine is not None:
        after = res.t_fine >= transient_s
        return float(np.linalg.norm(res.e_fine[after], axis=1).max()) if np.any(after) else None
    after = res.t >= transient_s
    return float(np.linalg.norm(res.e[after], axis=1).max()) if np.any(after) else None


def _min_defined(x: np.ndarray) -> float | None:
    """Minimum over the defined (finite) samples; ``None`` if there is none. A sampled
    controller's held outputs are undefined (NaN) before its first sample at t = 0."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(x.min()) if x.size else None


def compute_metrics(res: SimulationResult, transient_s: float = TRANSIENT_S) -> dict:
    """The metrics dictionary printed by ``safl simulate --json``."""
    e_norm = np.linalg.norm(res.e, axis=1)
    after = res.t >= transient_s
    out = {
        "scenario": res.scenario.name,
        "controller": res.scenario.controller,
        "law": res.scenario.law,
        "seed": res.scenario.seed,
        "int_e2": res.int_e2,
        "int_tau2": res.int_tau2,
        "e_final_norm": float(np.linalg.norm(res.e_final)),
        "max_e_norm_after_10s": _max_after(res, transient_s),
        "max_e_norm_after_10s_logged": float(e_norm[after].max()) if np.any(after) else None,
        "max_tau_abs": float(np.abs(res.tau).max()),  # applied (after any torque saturation)
        "max_tau_commanded_abs": float(np.abs(res.tau if res.tau_commanded is None else res.tau_commanded).max()),
        "max_estimate_abs": float(np.abs(res.estimates).max()) if res.estimates.size else 0.0,
        "boundary_layer_time_s": boundary_layer_time(res.t, res.estimates, res.estimate_lower,
                                                     res.estimate_upper, res.estimate_layer),
        "outer_set_violation": outer_set_violation(res.estimates, res.estimate_lower, res.estimate_upper),
        "min_sigma_J": _min_defined(res.sigma_min),
        "sim_time_s": res.sim_time_s,
        "wall_time_s": res.wall_time_s,
        "realtime_factor": res.sim_time_s / res.wall_time_s if res.wall_time_s > 0 else None,
        "derivative_evaluations": res.derivative_evaluations,
        "num_samples": int(len(res.t)),
    }
    if res.scenario.law == "redundant":  # Appendix A subtask signals, from the logged q
        from safl.analysis.redundant_outputs import redundant_metrics
        out.update(redundant_metrics(res, transient_s))
    if res.scenario.law == "uncertain" and res.estimates.shape[1]:  # Section V (none: computed-torque)
        from safl.analysis.uncertain_report import uncertain_metrics
        out.update(uncertain_metrics(res))
    return out
