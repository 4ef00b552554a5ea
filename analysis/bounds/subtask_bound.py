"""The subtask stability analysis of Appendix A, eqs. (63)-(66), evaluated numerically.

Along the closed loop (56), (60)-(62), with ``N = I_n - J^+ J`` (symmetric, idempotent):

.. math::

    \\dot y_s = -k_s \\|J_s N\\|^2 y_s + J_s J^+ (\\dot x_d + \\alpha e) - J_s r   \\quad (63)

so with ``V_s = y_s^2 / 2`` (64) and Young's inequality
``y_s a <= (delta/2) y_s^2 + a^2 / (2 delta)``, ``delta = k_s beta^2``:

.. math::

    \\dot V_s \\le -c\\, y_s^2 + \\kappa,\\quad c = \\tfrac12 k_s \\beta^2,\\quad
    \\kappa = \\frac{B^2}{2 k_s \\beta^2}  \\quad (65)

    |y_s(t)| \\le \\sqrt{y_s^2(0)\\, e^{-2ct} + \\kappa / c}   \\quad (66)

where, over the set ``Q`` of configurations the analysis admits,
``beta^2 = inf_Q |J_s N|^2`` and
``B = sup_Q (|J_s J^+| (xdot_d_bar + alpha_max e_bar) + |J_s| r_bar)``.
(This choice of ``delta`` minimises the ultimate bound ``sqrt(kappa / c) = B / (k_s beta^2)``.)

A priori (not fitted to the run it bounds):

- ``Q``: configurations in the nominal joint-limit box (the model file's limits) whose end
  effector lies within ``e_bar`` of the desired path (50), with
  ``sigma_min(J) >= min_sigma_J`` (the law aborts below: Remark 3); sampled by pulling
  uniform draws of the box onto the self-motion manifolds of uniform points of that tube.
- ``xdot_d_bar``: the largest ``|xdot_d|`` of the trajectory (closed form, sampled densely).
- ``e_bar``, ``r_bar``: bounds of ``|e|`` and ``|r|``. The paper's UUB result gives no
  number for them without ``epsilon_bar`` and the ideal weights, so they are taken from a
  *different* run (the same scenario with ``k_s = 0``), and passed in explicitly.
  The projection bounds of the compensator keep ``w_hat`` bounded (``|w_hat_ij| <= w_max``)
  but do not, by themselves, bound ``r`` without ``f_bar`` of (57); they do not enter
  ``c`` or ``kappa`` here.

Because ``J_s = -c_s y_s grad psi``, ``|J_s N| = c_s y_s |N grad psi|`` vanishes wherever
the gradient of ``psi`` has no null-space component: at every constrained optimum of
``psi`` on a self-motion manifold, i.e. exactly where the subtask drives the arm. So
``beta^2`` over any ``Q`` that contains those configurations is ~0, ``c`` ~0 and (66) is
vacuous; :func:`evaluate_bound` reports by how much (ratio to the observed ``|y_s|`` and to
the trivial bound ``sup_Q y_s``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from safl.analysis.runs.metrics import scenario_kinematics
from safl.systems.control.redundant import pseudoinverse
from safl.systems.control.subtasks import make_objective, subtask_function
from safl.systems.tasks.trajectories import make_trajectory


@dataclass
class SubtaskBoundConstants:
    """The constants of (65), fixed a priori (module docstring); norms are 2-norms."""

    k_s: float
    c_s: float
    objective: str
    e_bar: float  # [m]
    r_bar: float  # [rad/s]
    xdot_d_bar: float  # [m/s]
    num_drawn: int
    num_kept: int
    beta2: float  # inf_Q |J_s N|^2 [1/rad^2]
    beta2_q01: float  # 1 % quantile over Q (how much of Q is near beta2 = 0)
    beta2_median: float
    B: float  # sup_Q of the forcing term of (63) [1/s]
    c: float  # (65) [1/s]
    kappa: float  # (65) [1/s]
    ultimate: float  # sqrt(kappa / c), the limit of (66) [-]
    trivial_bound: float  # sup_Q y_s = exp(-c_s inf_Q psi) [-]

    def as_dict(self) -> dict:
        """The constants as a JSON-ready dict."""
        return asdict(self)


def trajectory_samples(scenario, num: int = 6001) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(t, x_d (num, m), xdot_d (num, m))`` of the scenario's trajectory on ``[0, duration_s]``."""
    traj = make_trajectory(scenario.trajectory)
    t = np.linspace(0.0, scenario.duration_s, num)
    vals = [traj.evaluate(tk) for tk in t]
    return t, np.array([v[0] for v in vals]), np.array([v[1] for v in vals])


def _constants_from(k_s: float, beta2: float, B: float) -> tuple[float, float, float]:
    if not k_s * beta2 > 0.0:
        return 0.0, float("inf"), float("inf")
    c = 0.5 * k_s * beta2  # (65), delta = k_s beta^2
    kappa = B * B / (2.0 * k_s * beta2)  # (65)
    return c, kappa, float(np.sqrt(kappa / c))


def a_priori_constants(
    scenario,
    *,
    e_bar: float,
    r_bar: float,
    num_samples: int = 4000,
    seed: int = 0,
    k_s: float | None = None,
    newton_steps: int = 30,
) -> SubtaskBoundConstants:
    """``c`` and ``kappa`` of (65) from a workspace sample (module docstring).

    Args:
        scenario: a redundant scenario (its arm, trajectory, ``alpha``, ``min_sigma_J``,
            ``subtask``).
        e_bar: a priori bound of ``|e|`` [m] (> 0).
        r_bar: a priori bound of ``|r|`` [rad/s] (>= 0).
        num_samples: configurations drawn uniformly in the joint-limit box, each pulled
            by ``newton_steps`` Newton steps onto the self-motion manifold of a uniform
            point of the ``e_bar``-tube around the path (kept if it converged inside the
            box with ``sigma_min(J) >= min_sigma_J``).
        seed: seed of the sample.
        k_s: overrides ``scenario.law.subtask.k_s`` (e.g. for a gain sweep).
    """
    if not (np.isfinite(e_bar) and e_bar > 0):
        raise ValueError(f"e_bar: must be a finite bound > 0 [m], got {e_bar}")
    if not (np.isfinite(r_bar) and r_bar >= 0):
        raise ValueError(f"r_bar: must be a finite bound >= 0 [rad/s], got {r_bar}")
    if int(num_samples) < 1:
        raise ValueError(f"num_samples: must be >= 1, got {num_samples}")
    sub = scenario.law.subtask
    k_s = float(sub.k_s if k_s is None else k_s)
    c_s = float(sub.c_s)
    kin = scenario_kinematics(scenario)
    objective = make_objective(sub.objective, kin, sub.posture)
    lo = np.array([j.position_lower_limits()[0] for j in kin.joints])
    hi = np.array([j.position_upper_limits()[0] for j in kin.joints])
    rng = np.random.default_rng(seed)
    Q = rng.uniform(lo, hi, size=(int(num_samples), kin.num_joints))
    _, path, xdot_d = trajectory_samples(scenario)
    xdot_d_bar = float(np.linalg.norm(xdot_d, axis=1).max())
    alpha_max = float(np.max(scenario.gains.alpha))
    v_bar = xdot_d_bar + alpha_max * e_bar
    zeros = np.zeros(kin.num_joints)
    beta2, forcing, y_vals = [], [], []
    # Targets: uniform points of the e_bar-tube around the path; each random q is pulled
    # onto its target's self-motion manifold by Newton steps q <- q + J^+ (x* - x(q)).
    idx = rng.integers(0, len(path), size=len(Q))
    radius = e_bar * np.sqrt(rng.uniform(0.0, 1.0, size=len(Q)))
    angle = rng.uniform(0.0, 2.0 * np.pi, size=len(Q))
    targets = path[idx] + radius[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    for q, x_star in zip(Q, targets):
        for _ in range(newton_steps):
            meas = kin.measure(np.concatenate([q, zeros]))
            dx = x_star - meas.x
            if np.linalg.norm(dx) < 1e-10:
                break
            q = q + pseudoinverse(meas.J)[0] @ dx
        meas = kin.measure(np.concatenate([q, zeros]))
        J_pinv, s = pseudoinverse(meas.J)  # (54)
        if not s >= scenario.gains.min_sigma_J or np.any(q < lo) or np.any(q > hi):
            continue
        if np.min(np.linalg.norm(path - meas.x, axis=1)) > e_bar * (1.0 + 1e-9):
            continue
        N = np.eye(kin.num_joints) - J_pinv @ meas.J
        y_s, J_s, _, _ = subtask_function(objective, c_s, q, meas.J)  # (61), (62)
        beta2.append(float(np.sum((J_s @ N) ** 2)))
        forcing.append(float(np.linalg.norm(J_s @ J_pinv) * v_bar + np.linalg.norm(J_s) * r_bar))
        y_vals.append(y_s)
    if not beta2:
        raise ValueError(
            "workspace sample: no configuration passed the sigma_min / distance filters; increase num_samples or e_bar"
        )
    beta2 = np.array(beta2)
    B = float(np.max(forcing))
    c, kappa, ultimate = _constants_from(k_s, float(beta2.min()), B)
    return SubtaskBoundConstants(
        k_s=k_s,
        c_s=c_s,
        objective=sub.objective,
        e_bar=float(e_bar),
        r_bar=float(r_bar),
        xdot_d_bar=xdot_d_bar,
        num_drawn=int(num_samples),
        num_kept=int(beta2.size),
        beta2=float(beta2.min()),
        beta2_q01=float(np.quantile(beta2, 0.01)),
        beta2_median=float(np.median(beta2)),
        B=B,
        c=c,
        kappa=kappa,
        ultimate=ultimate,
        trivial_bound=float(np.max(y_vals)),
    )


def bound_66(t: np.ndarray, y0: float, c: float, kappa: float) -> np.ndarray:
    """Right-hand side of (66) at times ``t`` [s] (``inf`` when ``c = 0``)."""
    t = np.asarray(t, float)
    if not c > 0.0:
        return np.full(t.shape, np.inf)
    return np.sqrt(y0 * y0 * np.exp(-2.0 * c * t) + kappa / c)  # (66)


def run_signals(res) -> dict:
    """Along a logged run: ``y_s``, ``|J_s N|^2`` and the forcing ``|J_s J^+ v - J_s r|`` of (63)."""
    s = res.scenario
    kin = scenario_kinematics(s)
    objective = make_objective(s.law.subtask.objective, kin, s.law.subtask.posture)
    traj = make_trajectory(s.trajectory)
    alpha = np.asarray(s.gains.alpha, float)
    y, b2, forcing = [], [], []
    for k, tk in enumerate(res.t):
        meas = kin.measure(np.concatenate([res.q[k], res.v[k]]))
        J_pinv, _ = pseudoinverse(meas.J)
        N = np.eye(kin.num_joints) - J_pinv @ meas.J
        y_s, J_s, _, _ = subtask_function(objective, float(s.law.subtask.c_s), res.q[k], meas.J)
        _, xdot_d, _ = traj.evaluate(float(tk))
        v = xdot_d + alpha * res.e[k]
        y.append(y_s)
        b2.append(float(np.sum((J_s @ N) ** 2)))
        forcing.append(abs(float(J_s @ J_pinv @ v - J_s @ res.r[k])))
    return {"y_s": np.array(y), "beta2": np.array(b2), "forcing": np.array(forcing)}


def evaluate_bound(res, constants: SubtaskBoundConstants) -> dict:
    """The bound (66) along ``res`` with the a-priori ``constants``, beside the observed ``|y_s|``.

    Also reports, for diagnosis only, the constants of (65) refitted a posteriori to the
    same run (``beta^2`` and ``B`` taken along the run), which is what (66) could give at
    best with this Young split.

    Returns a dict: observed max / final ``|y_s|``; the a-priori bound's value at ``t = 0``
    and at the end, its limit, ``vacuous`` (the bound never gets below the trivial
    ``sup_Q y_s``, or is infinite), ``looseness`` (min over the run of bound / observed;
    >= 1 if the bound holds), ``violated`` (bound < observed anywhere), and the a posteriori
    counterparts.
    """
    sig = run_signals(res)
    y = np.abs(sig["y_s"])
    t = res.t
    k_s = constants.k_s
    b_prior = bound_66(t, y[0], constants.c, constants.kappa)
    c_post, kappa_post, ult_post = _constants_from(k_s, float(sig["beta2"].min()), float(sig["forcing"].max()))
    b_post = bound_66(t, y[0], c_post, kappa_post)
    return {
        "observed_y_s_max": float(y.max()),
        "observed_y_s_final": float(y[-1]),
        "a_priori_c": constants.c,
        "a_priori_kappa": constants.kappa,
        "a_priori_bound_final": float(b_prior[-1]),
        "a_priori_ultimate": constants.ultimate,
        "a_priori_bound_over_observed_min": float(np.min(b_prior / y)),
        "a_priori_bound_over_observed_final": float(b_prior[-1] / y[-1]),
        "trivial_bound": constants.trivial_bound,
        "a_priori_vacuous": bool(not np.all(np.isfinite(b_prior)) or np.min(b_prior) >= constants.trivial_bound),
        "a_priori_violated": bool(np.any(b_prior < y)),
        "run_beta2_min": float(sig["beta2"].min()),
        "run_beta2_final": float(sig["beta2"][-1]),
        "run_forcing_max": float(sig["forcing"].max()),
        "a_posteriori_c": c_post,
        "a_posteriori_kappa": kappa_post,
        "a_posteriori_ultimate": ult_post,
        "a_posteriori_bound_over_observed_final": float(b_post[-1] / y[-1]),
        "a_posteriori_violated": bool(np.any(b_post < y)),
        "t": t,
        "bound_a_priori": b_prior,
        "bound_a_posteriori": b_post,
        "y_s": y,
    }
