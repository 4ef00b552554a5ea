"""Gains derived from the loaded arm, for a scenario that leaves them empty.

The rule reads the plant once, at design time and offline (``M(q0)``, ``g(q0)``, the joint
damping and the URDF's effort and velocity limits); the controller never reads ``M``,
``C``, ``G`` or ``F`` at run time. Per joint ``i`` (docs/own-arm.md derives it):

1. **Bandwidth.** ``K_bw,i = omega_b M_ii(q0)``: the r-loop ``M r' = -K_r r`` of each joint
   gets the same bandwidth ``omega_b`` [1/s] whatever the arm weighs.
2. **Hold before learning.** At rest at ``q0`` with ``x_d = x(q0)`` and the network's output
   still 0, the torque ``J^T e + K_r r`` with ``r = J^+ alpha e`` must carry ``g(q0)``. With
   ``e ~ -J dq`` this is ``(J^T J + alpha K_r) dq = -g`` (``n = m``), so the joint sag is at
   most ``|g_i| / (alpha K_r,i)`` when ``J^T J`` is neglected (it only stiffens). The rule
   takes ``K_hold,i = |g_i(q0)| / (alpha theta_s)``: the sag bound ``|dq_i| <= theta_s``
   (0.1 rad) on every joint that no cap below limits.
3. **A floor** of ``floor_ratio`` times the largest of these over the joints (light wrists
   keep a share of the heaviest joint's gain, as the old rule's ``K_min = 2`` of 20).
4. **Sampled stability with the one-cycle delay.** On the robot the torque ``K_r r`` is
   computed every ``T`` and applied one period late (``delay_samples: 1``, the drive's
   case). For one joint of inertia ``M`` and damping ``b`` under ``u_k = -K v_{k-1}`` held
   over a period, ``v_{k+1} = p v_k - c v_{k-1}`` with ``p = e^{-a}``, ``a = bT/M``,
   ``c = (1 - e^{-a}) K / b``. Its poles ``z^2 - p z + c = 0`` lie in the unit disc iff
   ``c < 1`` (Jury: ``1 - p + c > 0`` and ``1 + p + c > 0`` always hold), i.e. (with
   ``M`` the inertia the joint feels with the others free, ``1 / (M^-1)_ii <= M_ii``: two
   joints about one line, such as a wrist roll beside a forearm roll, share the light
   inertia, which ``M_ii`` alone overstates)

   .. math::  K < K_{d} = b / (1 - e^{-bT/M}) \\quad (\\to M/T \\text{ as } b \\to 0),

   half of the limit without delay ``b coth(a/2)`` (``2M/T``). The rule keeps
   ``stability_margin`` (1/2) of ``K_d``: the old bound, half of ``2M/T``, sat exactly on
   ``K_d`` (no margin with the delay on inertia-dominated joints).
5. **Effort and velocity limits.** ``K_r,i <= tau_max,i / v_max,i``: the feedback torque
   reaches the effort limit only when the velocity error exceeds the velocity limit
   (skipped for a joint whose file gives no finite positive limits).

``K_r,i = min(caps, max(K_bw, K_hold, floor))``. Last, the joints together: the sampled,
delayed loop of the coupled joints ``M v' = -B v - K_r v_{k-1}`` (exact discretization,
:func:`coupled_gain_margin`) must keep the same gain margin, ``1 / stability_margin``; where
it does not (a strongly coupled shoulder and elbow, where ``M_ii`` overstates the inertia a
mode feels) every ``K_r,i`` is scaled by one factor into it. Where a cap binds below ``K_hold`` the
sag bound is not met on that joint; :func:`derive_gains` reports the predicted sag. ``T``
is the controller's period when it is sampled, else 1 ms (the robot interface's rate).

**Where no diagonal holds the arm: the full matrix.** Joints about parallel or coaxial axes
can move against each other with a light inertia (``1 / (M^-1)_ii`` 30-200x below ``M_ii``);
the delayed limit caps every joint of that mode, and the heavy common mode of the same joints
is left nearly undamped. The rule checks its own result with the linear PD loop about ``q0``
(:func:`pd_damping_ratio`: ``M q'' + (K_r + B) q' + alpha K_r q = 0``): where a mode's damping
ratio is below ``min_damping_ratio`` (0.25, about half the ``1/2 sqrt(omega_b / alpha) = 0.48``
the bandwidth term alone designs per joint) or a joint's predicted sag exceeds
``sag_excess`` (2) times ``theta_s``, it takes ``K_r = omega M(q0)`` with
``omega T = matrix_bandwidth_T`` (0.25), a symmetric positive definite matrix
(:func:`matrix_gain`): every mode of ``M^-1 K_r`` then has the rate ``omega`` and the delayed
limit ``omega T < 1`` holds for all of them with a gain margin of 4. The paper's proof needs
only ``r^T K_r r >= lambda_min(K_r) |r|^2`` ((26), (35)), which any such matrix keeps. The
thresholds were chosen on two generated families (seeds 29 and 30, the first 0.2, then 0.25
from both) and checked on a third the rule had not seen (seed 31; benchmarks/README.md gives the
tables, docs/own-arm.md the reasons).

``alpha = 32`` 1/s on every task axis (``alpha T = 0.032`` at 1 kHz): the tracking error the
unlearned remainder leaves scales as ``1 / (alpha K_r)``.

**Adaptation scaled with the arm.** The network's loop ``u' = Gamma_w phi phi^T r`` closes
through ``M r' = ... - u``: its frequency is ``sqrt(Gamma_w |phi|^2 / M)``. The paper's
``Gamma_w = 1`` belongs to its arm (the r-loop gain ``K_ref = 20`` N m s/rad on its second
joint); the rule keeps that ratio, ``Gamma_w = Gamma_ref max_i K_r,i / K_ref``, so a 5 kg
arm does not learn a hundred times faster than its inertia allows (and oscillate) and a
heavy one not a hundred times slower (``max_i K_r,i`` over the revolute joints only: a
prismatic joint's gain, in N s/m, is not comparable with the paper's ``K_ref``; TIAGo's torso
lift, 340 N s/m, gave ``Gamma_w = 17`` for wrist joints of ``K_r`` 0.4-11 and the run
diverged). The centres' and widths' rates (17)-(18), ``p' = Gamma_p (d phi/d p)^T w_hat r``,
scale with ``w_hat`` (a torque): for the same motion of the membership functions on an arm
``s`` times the paper's torque scale, ``Gamma_p`` and ``Gamma_Delta`` scale as ``1/s``;
:func:`membership_rates` takes ``min(1, K_ref / max_i K_r,i)`` of the paper's 0.07 and 0.02
(never faster than the paper's). The outer set of the weights grows with the gravity
torque the network must represent: ``w_max = max(100, 4 max_i |g_i(q0)|)`` N m,
``w_layer = w_max / 20``; the network starts from ``w_hat(0) = 0`` (the hold above is the
state before learning). The fuzzy network's input scaling stays 1.

:data:`OLD_RULE` is the rule the committed spatial scenarios (``ur5-redundant``,
``panda-redundant``) were designed with (``K_r = max(2, 20 M_ii / max_j M_jj)``, half the
undelayed limit); their YAML keeps those numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from safl.systems.control.feedback_gain import gain_diagonal, gain_matrix

#: the robot interface's period, used for the sampling bound of a continuous controller [s]
ROBOT_PERIOD_S = 1e-3


@dataclass(frozen=True)
class GainRule:
    """The constants of the rule (module docstring).

    Attributes:
        bandwidth: ``omega_b`` [1/s].
        sag_rad: ``theta_s``, the joint sag bound before learning [rad].
        floor_ratio: the floor as a fraction of the largest uncapped gain.
        stability_margin: the fraction of the delayed sampled stability limit kept (0, 1).
        delay_samples: 1 (the limit with the one-cycle delay) or 0 (without).
        alpha: task-error gain on every task axis [1/s].
        use_effort_limits: cap by ``tau_max / v_max``.
        Gamma_ref, K_ref: ``Gamma_w = Gamma_ref max K_r / K_ref`` [-], [N m s/rad].
        legacy_K_max: not 0: the old rule, ``max(2, K_max M_ii / max M_jj)`` (for the committed
            scenarios and as a negative control), with no hold term and no effort cap.
        min_damping_ratio, sag_excess: when the diagonal gains leave a mode of the PD loop
            with a damping ratio below ``min_damping_ratio``, or a joint's predicted sag above
            ``sag_excess * sag_rad``, the rule takes the full matrix ``K_r = omega M(q0)``
            (:func:`matrix_gain`; ``min_damping_ratio = 0`` and ``sag_excess = inf``: never).
        matrix_bandwidth_T: ``omega T`` of that matrix (0.25: a gain margin of 4 with the delay).
    """

    bandwidth: float = 30.0
    sag_rad: float = 0.1
    floor_ratio: float = 0.1
    stability_margin: float = 0.5
    delay_samples: int = 1
    alpha: float = 32.0
    use_effort_limits: bool = True
    legacy_K_max: float = 0.0
    Gamma_ref: float = 1.0
    K_ref: float = 20.0
    min_damping_ratio: float = 0.25
    sag_excess: float = 2.0
    matrix_bandwidth_T: float = 0.25


#: the rule the committed spatial scenarios were designed with (K_max = 20, no delay)
OLD_RULE = GainRule(delay_samples=0, legacy_K_max=20.0, use_effort_limits=False)


def sampled_velocity_limit(M_ii: np.ndarray, b: np.ndarray, period_s: float, delay_samples: int = 0) -> np.ndarray:
    """The largest held velocity-feedback gain for which the sampled joint is stable
    [N m s/rad], per joint: ``b coth(b T / 2M)`` (``2 M / T`` where ``b = 0``) without delay,
    ``b / (1 - exp(-b T / M))`` (``M / T``) with a one-cycle delay."""
    M_ii = np.asarray(M_ii, dtype=float)
    b = np.asarray(b, dtype=float)
    a = b * period_s / M_ii
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if delay_samples:
            lim = np.where(a > 1e-8, b / -np.expm1(-a), M_ii / period_s)
        else:
            lim = np.where(a > 1e-8, b / np.tanh(0.5 * a), 2.0 * M_ii / period_s)
    return lim


def sampled_pole(M_ii: float, b: float, K_r: float, period_s: float, delay_samples: int = 0) -> float:
    """The largest pole magnitude of one joint under held velocity feedback (module
    docstring): ``|lambda|`` without delay, the larger root of ``z^2 - p z + c`` with it."""
    a = b * period_s / M_ii
    if a < 1e-8:  # b -> 0
        p, c = 1.0, K_r * period_s / M_ii
    else:
        p, c = float(np.exp(-a)), float(-np.expm1(-a) * K_r / b)
    if not delay_samples:
        return abs(p - c)
    return float(max(abs(np.roots([1.0, -p, c]))))


def derive_K_r(
    M_diag: np.ndarray,
    damping: np.ndarray,
    period_s: float = 0.0,
    rule: GainRule = GainRule(),
    g: np.ndarray | None = None,
    effort: np.ndarray | None = None,
    velocity: np.ndarray | None = None,
    M_eff: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``(K_r, limit)``: the rule's ``K_r`` per joint and its stability cap
    (``stability_margin`` times the sampled limit).

    Args:
        M_diag: ``M_ii(q0)``, shape ``(n,)`` [kg m^2], > 0.
        damping: joint viscous damping ``b_i``, shape ``(n,)`` [N m s/rad], >= 0.
        period_s: the controller's period (0: continuous, bounded at :data:`ROBOT_PERIOD_S`).
        rule: the constants.
        g: the holding torque ``g(q0)``, shape ``(n,)`` [N m] (``None``: zeros).
        effort, velocity: the URDF's limits per joint [N m], [rad/s] (``None`` or non-finite
            entries: no cap).
        M_eff: ``1 / (M^-1)_ii(q0)``, the inertia each joint feels with the others free
            (``<= M_ii``), used in the stability cap (``None``: ``M_diag``).

    Raises:
        ValueError: non-positive inertias, negative damping, mismatched shapes.
    """
    M_diag = np.asarray(M_diag, dtype=float)
    damping = np.asarray(damping, dtype=float)
    n = M_diag.shape
    if M_diag.ndim != 1 or damping.shape != n:
        raise ValueError(f"damping: expected {n} entries (one per joint), got {damping.shape}")
    if not np.all(np.isfinite(M_diag) & (M_diag > 0)):
        raise ValueError(f"M_diag: expected positive finite inertias, got {M_diag}")
    if not np.all(np.isfinite(damping) & (damping >= 0)):
        raise ValueError(f"damping: expected finite values >= 0, got {damping}")
    g = np.zeros(n) if g is None else np.abs(np.asarray(g, dtype=float))
    if g.shape != n or not np.all(np.isfinite(g)):
        raise ValueError(f"g: expected {n} finite holding torques, got {g}")
    T = period_s if period_s > 0 else ROBOT_PERIOD_S
    M_cap = M_diag if M_eff is None or rule.legacy_K_max else np.minimum(np.asarray(M_eff, dtype=float), M_diag)
    limit = rule.stability_margin * sampled_velocity_limit(M_cap, damping, T, rule.delay_samples)
    if rule.legacy_K_max:
        K = np.maximum(2.0, rule.legacy_K_max * M_diag / M_diag.max())
        return np.minimum(K, limit), limit
    K = np.maximum(rule.bandwidth * M_diag, g / (rule.alpha * rule.sag_rad))
    K = np.maximum(K, rule.floor_ratio * K.max())
    cap = limit.copy()
    if rule.use_effort_limits and effort is not None and velocity is not None:
        effort = np.asarray(effort, dtype=float)
        velocity = np.asarray(velocity, dtype=float)
        ok = np.isfinite(effort) & np.isfinite(velocity) & (effort > 0) & (velocity > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            cap = np.where(ok, np.minimum(cap, effort / velocity), cap)
    return np.minimum(K, cap), limit


def _reference_gain(K_r, revolute=None) -> float:
    """``max_i K_r,ii`` over the revolute joints (``revolute``: a mask, which also gives ``n``
    for a full matrix ``K_r``; ``None`` or none revolute: over every joint): ``K_ref`` is a
    revolute joint's gain [N m s/rad], a prismatic joint's [N s/m] is not comparable with it."""
    K = np.asarray(K_r, dtype=float).reshape(-1)
    if revolute is not None:
        K = gain_diagonal(K, len(revolute))
    mask = np.ones(K.shape, bool) if revolute is None else np.asarray(revolute, dtype=bool)
    return float(np.max(K[mask])) if mask.any() else float(np.max(K))


def adaptation_gain(K_r, rule: GainRule = GainRule(), revolute=None) -> float:
    """``Gamma_w = Gamma_ref max_i K_r,i / K_ref`` over the revolute joints (module docstring;
    ``revolute``: the joints' mask, ``None``: all), rounded to 1e-6."""
    return float(round(rule.Gamma_ref * _reference_gain(K_r, revolute) / rule.K_ref, 6))


#: the paper's rates of the membership functions' centres and widths, (17)-(18)
PAPER_GAMMA_P = 0.07
PAPER_GAMMA_DELTA = 0.02


def membership_rates(K_r, rule: GainRule = GainRule(), revolute=None) -> tuple[float, float]:
    """``(Gamma_p, Gamma_Delta)``: the paper's 0.07 and 0.02 times ``min(1, K_ref / max_i K_r,i)``
    (revolute joints; module docstring), rounded to 1e-6."""
    f = min(1.0, rule.K_ref / _reference_gain(K_r, revolute))
    return float(round(PAPER_GAMMA_P * f, 6)), float(round(PAPER_GAMMA_DELTA * f, 6))


def coupled_gain_margin(
    M: np.ndarray, b: np.ndarray, K_r: np.ndarray, period_s: float, delay_samples: int = 1
) -> float:
    """The factor ``c`` by which ``K_r`` can grow before the sampled coupled joints go
    unstable: ``M v' = -diag(b) v + u``, ``u`` held over ``T`` and ``u_k = -c K v_{k-d}``,
    discretized exactly (``[[Phi, Gamma], [0, I]] = expm([[-M^-1 B, M^-1], [0, 0]] T)``);
    ``c`` is where the spectral radius of ``[[Phi, -c Gamma K], [I, 0]]`` (``d = 1``, or
    ``Phi - c Gamma K`` for ``d = 0``) reaches 1 (bisection, 1e-4 relative). For a diagonal ``M``
    it is ``min_i`` of the one-joint limit over ``K_r,i``."""
    from scipy.linalg import expm

    M = np.asarray(M, dtype=float)
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    A = np.zeros((2 * n, 2 * n))
    A[:n, :n] = -Minv * np.asarray(b, dtype=float)[None, :]
    A[:n, n:] = Minv
    E = expm(A * period_s)
    Phi, Gam = E[:n, :n], E[:n, n:]
    K = gain_matrix(np.asarray(K_r, dtype=float), n)

    def radius(c: float) -> float:
        if not delay_samples:
            return float(np.max(np.abs(np.linalg.eigvals(Phi - c * Gam @ K))))
        big = np.block([[Phi, -c * Gam @ K], [np.eye(n), np.zeros((n, n))]])
        return float(np.max(np.abs(np.linalg.eigvals(big))))

    lo, hi = 0.0, 1.0
    while radius(hi) < 1.0 and hi < 1e9:
        lo, hi = hi, 2.0 * hi
    if hi >= 1e9:
        return float("inf")
    while hi - lo > 1e-4 * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if radius(mid) < 1.0 else (lo, mid)
    return lo


def pd_damping_ratio(M: np.ndarray, K_r, damping, alpha: float) -> float:
    """The smallest damping ratio of the PD loop before learning about a configuration:
    ``M q'' + (K_r + B) q' + alpha K_r q = 0`` (``r = q' + alpha dq`` in joint coordinates; the
    ``J^T e`` term, which only stiffens, left out), over the ``2 n`` eigenvalues ``s``
    (``-Re s / |s|``; 1 for a real one).

    Args:
        M: ``M(q0)``, ``(n, n)`` [kg m^2]; K_r: the diagonal or the flat full matrix
            [N m s/rad]; damping: ``b_i``, ``(n,)`` [N m s/rad]; alpha: [1/s].
    """
    M = np.asarray(M, dtype=float)
    n = M.shape[0]
    K = gain_matrix(np.asarray(K_r, dtype=float), n)
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-alpha * Minv @ K, -Minv @ (K + np.diag(damping))]])
    s = np.linalg.eigvals(A)
    return float(np.min(-s.real / np.maximum(np.abs(s), 1e-300)))


def matrix_gain(M: np.ndarray, period_s: float, rule: GainRule = GainRule()) -> np.ndarray:
    """The full ``K_r = omega M(q0)`` with ``omega T = matrix_bandwidth_T`` (docs/own-arm.md):
    every mode of ``M^-1 K_r`` gets the rate ``omega``, so the delayed limit ``K < M/T`` of one
    mode becomes ``omega T < 1`` for all at once. Flat (row by row), symmetric, rounded to 1e-6.
    It is not capped by ``tau_max / v_max`` as the diagonal is (on the arms that need it that
    cap takes ``omega`` back to where the diagonal failed; docs/own-arm.md): the actuators'
    effort limits clip the torque (Drake's discrete plant, the drive's clip on a robot), and
    :func:`effort_velocity` reports the velocity error at which they start to."""
    M = np.asarray(M, dtype=float)
    T = period_s if period_s > 0 else ROBOT_PERIOD_S
    return np.round((rule.matrix_bandwidth_T / T) * 0.5 * (M + M.T), 6).reshape(-1)


def effort_velocity(K_r, effort, n: int) -> float:
    """The largest ``v`` [rad/s] such that ``|K_r r|`` stays within every finite effort limit
    for all ``|r_j| <= v``: ``min_i tau_max,i / sum_j |K_ij|`` (inf: no finite limit)."""
    K = np.abs(gain_matrix(np.asarray(K_r, dtype=float), n))
    effort = np.asarray(effort, dtype=float)
    ok = np.isfinite(effort) & (effort > 0)
    rows = K.sum(axis=1)
    return float(np.min(effort[ok] / rows[ok])) if ok.any() else float("inf")


def _context_at(plant, arm, q0):
    ctx = plant.CreateDefaultContext()
    q = plant.GetPositions(ctx)
    for j, qj in zip(arm.joints, q0):
        q[j.position_start()] = qj
    plant.SetPositions(ctx, q)
    return ctx


def predicted_sag(J: np.ndarray, K_r: np.ndarray, g: np.ndarray, alpha: float) -> tuple[np.ndarray, float]:
    """``(dq, |J dq|)``: the static sag before learning, ``(J^T J + alpha K_r P) dq = -g``
    with ``P = J^+ J`` (``= I`` for ``n = m``), least squares (the null-space part is the
    subtask's) [rad], [m]; ``K_r`` the diagonal or the flat full matrix."""
    P = np.linalg.pinv(J) @ J
    A = J.T @ J + alpha * gain_matrix(np.asarray(K_r, dtype=float), J.shape[1]) @ P
    dq = np.linalg.lstsq(A, -np.asarray(g, dtype=float), rcond=None)[0]
    return dq, float(np.linalg.norm(J @ dq))


def revolute_mask(arm) -> np.ndarray:
    """``(n,)`` bool: which driven joints of ``arm`` are revolute (the others prismatic)."""
    from pydrake.multibody.tree import PrismaticJoint

    return np.array([not isinstance(j, PrismaticJoint) for j in arm.joints])


def derive_gains(plant, arm, q0: np.ndarray, period_s: float = 0.0, rule: GainRule = GainRule()) -> dict:
    """The gains of the rule for ``arm`` in the finalized ``plant`` at ``q0``.

    Returns:
        ``{"K_r": (n,) or (n * n,) (flat, :mod:`~safl.systems.control.feedback_gain`), "K_r_form"
        ("diagonal" or "matrix"), "damping_ratio", "damping_ratio_diagonal"
        (:func:`pd_damping_ratio` of the result and of the diagonal rule), "sag_rad_diagonal" (the
        diagonal's largest predicted joint sag), "alpha": (m,), "Gamma_w",
        "w_max", "M_diag_q0": (n,), "M_eff_q0": (n,), "coupled_margin" (:func:`coupled_gain_margin`
        of the result), "g_q0": (n,), "sampling_limit": (n,) (the stability cap), "stability_margin":
        (n,) (limit without the margin over ``K_r,ii``), "effort_cap": (n,) (inf: none),
        "effort_velocity" (:func:`effort_velocity`), "sag_rad": (n,) (predicted), "sag_m",
        "period_s"}`` (lists of floats, ready for the frozen YAML and the JSON).
    """
    from pydrake.multibody.tree import JacobianWrtVariable

    ctx = _context_at(plant, arm, q0)
    M = plant.CalcMassMatrix(ctx)
    cols = [j.velocity_start() for j in arm.joints]
    M_diag = np.diag(M)[cols]
    M_eff = 1.0 / np.diag(np.linalg.inv(M[np.ix_(cols, cols)]))  # the inertia a joint feels with the others free
    g = -plant.CalcGravityGeneralizedForces(ctx)[cols]
    damping = np.array([j.default_damping() for j in arm.joints])
    effort = np.asarray(getattr(arm, "effort_limits", np.full(len(cols), np.inf)), dtype=float)
    velocity = np.array([j.velocity_upper_limits()[0] for j in arm.joints])
    K_r, limit = derive_K_r(M_diag, damping, period_s, rule, g=g, effort=effort, velocity=velocity, M_eff=M_eff)
    T_ = period_s if period_s > 0 else ROBOT_PERIOD_S
    M_nn = M[np.ix_(cols, cols)]
    c = coupled_gain_margin(M_nn, damping, K_r, T_, rule.delay_samples)
    if not rule.legacy_K_max and c * rule.stability_margin < 1.0:  # the coupled joints: scale into the margin
        K_r = K_r * c * rule.stability_margin
    K_r = np.round(K_r, 6)
    Jv = plant.CalcJacobianTranslationalVelocity(
        ctx, JacobianWrtVariable.kV, arm.end_effector_frame, arm.p_EP, plant.world_frame(), plant.world_frame()
    )[list(arm.task_axes)][:, cols]
    dq, sag_m = predicted_sag(Jv, K_r, g, rule.alpha)
    zeta_diag = pd_damping_ratio(M_nn, K_r, damping, rule.alpha)
    sag_diag = float(np.max(np.abs(dq)))
    form = "diagonal"
    if not rule.legacy_K_max and (
        zeta_diag < rule.min_damping_ratio or sag_diag > rule.sag_excess * rule.sag_rad
    ):  # the diagonal gains miss the rule's damping or hold: the full matrix (docs/own-arm.md)
        form = "matrix"
        K_r = matrix_gain(M_nn, period_s, rule)
        c = coupled_gain_margin(M_nn, damping, K_r, T_, rule.delay_samples)
        if c * rule.stability_margin < 1.0:
            K_r = np.round(K_r * c * rule.stability_margin, 6)
        dq, sag_m = predicted_sag(Jv, K_r, g, rule.alpha)
    c = coupled_gain_margin(M_nn, damping, K_r, T_, rule.delay_samples)
    K_diag = gain_diagonal(K_r, len(cols))
    with np.errstate(divide="ignore", invalid="ignore"):
        cap = np.where(np.isfinite(effort) & (effort > 0) & (velocity > 0), effort / velocity, np.inf)
    T = period_s if period_s > 0 else ROBOT_PERIOD_S
    return {
        "K_r": [float(k) for k in K_r],
        "K_r_form": form,
        "damping_ratio": zeta_diag if form == "diagonal" else pd_damping_ratio(M_nn, K_r, damping, rule.alpha),
        "damping_ratio_diagonal": zeta_diag,
        "sag_rad_diagonal": sag_diag,
        "alpha": [float(rule.alpha)] * len(arm.task_axes),
        "Gamma_w": adaptation_gain(K_r, rule, revolute_mask(arm)),
        "w_max": float(round(max(100.0, 4.0 * np.abs(g).max()), 3)),
        "M_diag_q0": [float(v) for v in M_diag],
        "g_q0": [float(v) for v in g],
        "sampling_limit": [float(v) for v in limit],
        "stability_margin": [float(v) for v in limit / rule.stability_margin / K_diag],
        "M_eff_q0": [float(v) for v in M_eff],
        "coupled_margin": c,
        "effort_cap": [float(v) for v in cap],
        "effort_velocity": effort_velocity(K_r, effort, len(cols)),
        "sag_rad": [float(v) for v in dq],
        "sag_m": sag_m,
        "period_s": float(T),
    }
