"""Figures of merit of a closed-loop run: the one metrics path of safl.

:func:`compute_metrics` turns a :class:`~safl.analysis.runs.simulation.SimulationResult` into
the metrics dictionary that ``safl simulate --json`` prints, that ``safl reproduce`` puts
in Table II and that ``safl montecarlo`` writes per seed; nothing else computes metrics.

- ``int_e2`` [m^2 s] and ``int_tau2`` [N^2 m^2 s] are integrated by the simulator itself
  (an ``Integrator`` on ``[|e|^2, |tau|^2]`` inside the diagram, under the same error
  control as the closed loop).
- ``max_e_norm_after_10s`` [m] is the peak of the true task error after 10 s on a 10 ms
  grid reconstructed between the integrator steps (cubic Hermite in q, see
  :func:`safl.analysis.runs.simulation.true_task_error_on_grid`), so it does not depend on the
  step size; ``max_e_norm_after_10s_logged`` is the same peak over the logged steps only.
  Both are ``None`` for a run of 10 s or less.
- ``max_e_norm_after_transient`` and ``rms_e_after_transient`` [m] use the transient
  ``min(10 s, duration / 2)`` (defined for short Monte Carlo runs too); the RMS is the
  trapezoid rule over the reconstructed grid (the logged steps where no grid exists).
- ``min_joint_limit_margin_rad`` [rad]: the smallest distance of any driven joint to its
  position limit (from the model file) over the run, ``min_k,i min(q_i - lo_i, hi_i - q_i)``,
  negative when a limit is crossed (the continuous plant does not enforce the limits);
  taken over the logged steps *and* the reconstructed 10 ms grid of joint positions (the
  same cubic Hermite reconstruction as the task error), so a crossing between two long
  integrator steps is not missed. ``None`` when no driven joint has a finite limit.
- Other peaks (torques, estimates) are over the logged steps. Undefined figures are
  ``None`` (JSON ``null``), never NaN.
- Law-specific figures: the redundant law's subtask signals ``y_s``, ``psi`` (61) and the
  uncertain law's link-length estimates ``Phi_hat_J``, recomputed here from the log.
"""

from __future__ import annotations

import numpy as np
from safl.analysis.runs.excitation import excitation_metrics, link_length_estimates
from safl.analysis.runs.simulation import SimulationResult
from safl.models.robots.registry import make_robot_plant
from safl.systems.control.subtasks import make_objective
from safl.systems.tasks.kinematics import EndEffectorKinematics
from safl.systems.tasks.pose import pose_error_parts

from safl.jsonio import json_safe

#: The metrics that measure the machine, not the run (they differ between repeated runs).
TIMING_FIELDS = ("wall_time_s", "realtime_factor")

#: Transient [s] after which the steady-state figures are taken (the paper's Figs. 2-5).
TRANSIENT_S = 10.0


def boundary_layer_time(
    t: np.ndarray, estimates: np.ndarray, lower: np.ndarray | None, upper: np.ndarray | None, layer: np.ndarray | None
) -> float:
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


def _position_part(res: SimulationResult):
    """The columns of ``e`` that the ``*_e_*`` metrics measure: all of them, or on a pose task
    (``e = [e_p; L eps_e]``) the position part ``[:3]`` (a slice bound)."""
    return 3 if res.scenario.robot.task == "pose" else None


def task_error_series(res: SimulationResult) -> tuple[np.ndarray, np.ndarray]:
    """``(t, |e(t)|)``: on the reconstructed 10 ms grid when the run has one, else at the
    logged steps. Shapes ``(N,)``, ``(N,)`` [s], [m]."""
    k = _position_part(res)
    if res.e_fine is not None:
        return res.t_fine, np.linalg.norm(res.e_fine[:, :k], axis=1)
    return res.t, np.linalg.norm(res.e[:, :k], axis=1)


def _integral(t: np.ndarray, values: np.ndarray) -> float:
    """Trapezoidal ``int values dt``."""
    return float(np.sum(0.5 * (values[1:] + values[:-1]) * np.diff(t))) if len(t) > 1 else 0.0


def _pose_metrics(res: SimulationResult) -> dict:
    """Position [m] and orientation [rad] errors of a pose task separately (on the 10 ms grid
    when the run has one), and the peak joint speed."""
    t, e = (res.t_fine, res.e_fine) if res.e_fine is not None else (res.t, res.e)
    pos, ang = pose_error_parts(e, res.scenario.robot.characteristic_length_m)
    return {
        "max_position_error_after_10s_m": _peak_after(t, pos, TRANSIENT_S),
        "max_orientation_error_after_10s_rad": _peak_after(t, ang, TRANSIENT_S),
        "int_position_error2_m2s": _integral(t, pos**2),
        "int_orientation_error2_rad2s": _integral(t, ang**2),
        "position_error_final_m": float(pos[-1]),
        "orientation_error_final_rad": float(ang[-1]),
        "max_joint_speed_rad_s": float(np.abs(res.v).max()),
        "characteristic_length_m": float(res.scenario.robot.characteristic_length_m),
    }


def _peak_after(t: np.ndarray, values: np.ndarray, t0: float) -> float | None:
    after = t >= t0
    return float(values[after].max()) if np.any(after) else None


def _rms_after(t: np.ndarray, values: np.ndarray, t0: float) -> float | None:
    after = t >= t0
    ta, va = t[after], values[after]
    if len(ta) < 2 or ta[-1] <= ta[0]:
        return None
    sq = va**2
    return float(np.sqrt(np.sum(0.5 * (sq[1:] + sq[:-1]) * np.diff(ta)) / (ta[-1] - ta[0])))


def _finite_min(values: np.ndarray) -> float | None:
    """Smallest finite entry (a sampled controller's held output is NaN before its first
    update), ``None`` when there is none."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(v.min()) if v.size else None


# ------------------------------------------------------------------ law-specific signals
def scenario_kinematics(scenario) -> EndEffectorKinematics:
    """A stand-alone ``EndEffectorKinematics`` of the scenario's arm."""
    plant, arm = make_robot_plant(scenario.robot.variant)
    return EndEffectorKinematics(plant, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes)


def subtask_series(scenario, q: np.ndarray, kin: EndEffectorKinematics | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(y_s (N,), psi (N,))`` of the redundant law's subtask along logged joint positions
    ``q (N, n)`` [rad], with the controller's objective and ``c_s`` (61)."""
    kin = scenario_kinematics(scenario) if kin is None else kin
    objective = make_objective(scenario.law.subtask.objective, kin, scenario.law.subtask.posture)
    psi = np.array([objective.value(qk) for qk in np.asarray(q, float)])
    y_s = np.exp(-float(scenario.law.subtask.c_s) * psi)  # (61)
    return y_s, psi


def joint_limit_margin(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> float | None:
    """``min over samples and joints of min(q - lower, upper - q)`` [rad] for positions
    ``q (N, n)`` and limits ``(n,)``; negative when a limit is crossed; joints without a
    finite limit are ignored (``None`` when none has one)."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    margin = np.minimum(q - np.asarray(lower, float), np.asarray(upper, float) - q)
    margin = margin[:, np.all(np.isfinite(margin), axis=0)]
    return float(margin.min()) if margin.size else None


def _min_joint_limit_margin(res: SimulationResult) -> float | None:
    if res.q_lower is None:
        return None
    q = res.q if res.q_fine is None else np.vstack([res.q, res.q_fine])  # logged steps + reconstructed grid
    return joint_limit_margin(q, res.q_lower, res.q_upper)


def _redundant_metrics(res: SimulationResult) -> dict:
    y_s, psi = subtask_series(res.scenario, res.q)
    st = res.scenario.law.subtask
    return {
        "subtask_objective": st.objective,
        "k_s": float(st.k_s),
        "c_s": float(st.c_s),
        "y_s_final": float(y_s[-1]),
        "y_s_max_after_10s": _peak_after(res.t, y_s, TRANSIENT_S),
        "psi_min": float(psi.min()),
        "psi_final": float(psi[-1]),
    }


def _uncertain_metrics(res: SimulationResult) -> dict:
    est = link_length_estimates(res)
    # the law's inverted Jacobian is J_hat, so the logged sigma_min is sigma_min(J_hat)
    return {"link_length_estimates_final": [float(v) for v in est[-1]], "min_sigma_J_hat": _finite_min(res.sigma_min)}


# ------------------------------------------------------------------ the one metrics path
def compute_metrics(res: SimulationResult) -> dict:
    """The figures of merit of one run (module docstring): a flat dict of JSON-ready values
    (floats, ints, strings, lists; ``None`` where undefined)."""
    sc = res.scenario
    t_e, e_norm = task_error_series(res)
    k = _position_part(res)
    e_norm_logged = np.linalg.norm(res.e[:, :k], axis=1)
    transient = min(TRANSIENT_S, 0.5 * sc.duration_s)
    out = {
        "scenario": sc.name,
        "controller": sc.controller,
        "law": sc.law.name,
        "seed": int(sc.seed),
        "int_e2": float(res.int_e2),
        "int_tau2": float(res.int_tau2),
        "int_tau_minus_g2": res.int_tau_minus_g2,
        "e_final_norm": float(np.linalg.norm(res.e_final[:k])),
        "max_e_norm_after_10s": _peak_after(t_e, e_norm, TRANSIENT_S),
        "max_e_norm_after_10s_logged": _peak_after(res.t, e_norm_logged, TRANSIENT_S),
        "transient_s": transient,
        "max_e_norm_after_transient": _peak_after(t_e, e_norm, transient),
        "rms_e_after_transient": _rms_after(t_e, e_norm, transient),
        "max_tau_abs": float(np.abs(res.tau).max()),  # applied (after any torque saturation)
        "max_tau_abs_per_joint": [float(v) for v in np.abs(res.tau).max(axis=0)],
        "max_tau_commanded_abs": float(np.abs(res.tau if res.tau_commanded is None else res.tau_commanded).max()),
        "max_estimate_abs": float(np.abs(res.estimates).max()) if res.estimates.size else 0.0,
        "boundary_layer_time_s": boundary_layer_time(
            res.t, res.estimates, res.estimate_lower, res.estimate_upper, res.estimate_layer
        ),
        "outer_set_violation": outer_set_violation(res.estimates, res.estimate_lower, res.estimate_upper),
        "min_sigma_J": _finite_min(res.sigma_min),
        "min_joint_limit_margin_rad": _min_joint_limit_margin(res),
        "sim_time_s": float(res.sim_time_s),
        "interrupted": bool(res.interrupted),
        "wall_time_s": float(res.wall_time_s),
        "realtime_factor": res.sim_time_s / res.wall_time_s if res.wall_time_s > 0 else None,
        "derivative_evaluations": int(res.derivative_evaluations),
        "num_samples": int(len(res.t)),
        # what the run used (derived from the plant for a URDF robot that leaves them out: models/scenarios/own_arm.py)
        "gains_K_r": [float(k) for k in sc.gains.K_r],
        "gains_alpha": [float(a) for a in sc.gains.alpha],
        "robot_variant": sc.robot.variant,
        "reflected_inertia_kg_m2": [float(v) for v in sc.robot.reflected_inertia] if sc.robot.urdf else None,
    }
    if sc.robot.task == "pose":  # position and orientation separately (max_e_norm_* is the position part)
        out.update(_pose_metrics(res))
    if sc.law.name == "redundant":  # Appendix A subtask signals, from the logged q
        out.update(_redundant_metrics(res))
    if sc.law.name == "uncertain" and res.estimates.shape[1]:  # Section V (none: computed-torque)
        out.update(_uncertain_metrics(res))
    if sc.law.name == "uncertain":  # excitation lambda_min(int W_J^T W_J dt), link_length_error_final
        out.update(excitation_metrics(res))
    return json_safe(out)
