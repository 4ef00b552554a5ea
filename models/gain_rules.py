"""Gains derived from the loaded arm, for a scenario that leaves them empty.

The rule is the one the committed spatial scenarios were designed with (their header
comments), written as code so that any arm gets it, plus a bound that keeps the sampled
controller stable on light wrists:

1. **r-loop gain in proportion to inertia.** The designer sizes ``K_r`` joint by joint from
   the mass matrix at the nominal pose (evaluated once, offline, from the published model;
   the controller never reads ``M``):

   .. math::  K_{r,i} = \\max\\big(K_{\\min},\\; K_{\\max}\\, M_{ii}(q_0) / \\max_j M_{jj}(q_0)\\big)

   with ``K_max = 20`` N m s/rad on the heaviest joint (the paper's second joint) and the
   floor ``K_min = 2``.

2. **The sampling bound.** On the robot the torque ``K_r r`` is computed every ``T`` and
   held. For one joint of inertia ``M`` and viscous damping ``b`` driven by the held
   velocity feedback ``u_k = K_r (v_ref - v_k)``, the exact sampled velocity is
   ``v_{k+1} = lambda v_k + ...`` with the pole

   .. math::  \\lambda = e^{-a} - (1 - e^{-a}) K_r / b, \\qquad a = b T / M,

   stable for ``K_r < b \\coth(a / 2)`` (``-> 2 M / T`` without damping, ``-> b`` when the
   joint's time constant ``M / b`` is much shorter than ``T``: a light wrist without rotor
   inertia, such as the xArm7's, ``M_77 = 1.4e-4`` kg m^2 and ``b = 2`` N m s/rad). The
   rule keeps half of that limit:

   .. math::  K_{r,i} \\le \\tfrac12\\, b_i \\coth\\big(b_i T / (2 M_{ii}(q_0))\\big).

   ``T`` is the controller's period when it is sampled, else 1 ms (the rate of the robot
   interface), so that the same gains run on the robot. The bound is per joint and
   neglects the coupling through ``M``'s off-diagonal terms and the ``J^T e`` and adaptive
   terms; it is a design rule, checked by simulation (tests/test_gain_rules.py).

3. **Task-error bandwidth** ``alpha = 8`` 1/s on every task axis (the spatial scenarios'
   value); ``alpha T = 0.008`` at 1 kHz.

The fuzzy network's input scaling stays 1 on every signal (the shipped scenarios' choice).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: the robot interface's period, used for the sampling bound of a continuous controller [s]
ROBOT_PERIOD_S = 1e-3


@dataclass(frozen=True)
class GainRule:
    """The constants of the rule (module docstring).

    Attributes:
        K_r_max: ``K_r`` of the heaviest joint at ``q0`` [N m s/rad].
        K_r_min: the floor of ``K_r`` before the sampling bound [N m s/rad].
        sampling_margin: the fraction of the sampled stability limit kept (0, 1).
        alpha: task-error gain on every task axis [1/s].
    """

    K_r_max: float = 20.0
    K_r_min: float = 2.0
    sampling_margin: float = 0.5
    alpha: float = 8.0


def sampled_velocity_limit(M_ii: np.ndarray, b: np.ndarray, period_s: float) -> np.ndarray:
    """``b coth(b T / (2 M))`` per joint, the largest held velocity-feedback gain for which
    the sampled joint is stable (``2 M / T`` where ``b = 0``) [N m s/rad]."""
    M_ii = np.asarray(M_ii, dtype=float)
    b = np.asarray(b, dtype=float)
    a = b * period_s / M_ii
    with np.errstate(divide="ignore", invalid="ignore"):
        lim = np.where(a > 1e-8, b / np.tanh(0.5 * a), 2.0 * M_ii / period_s)
    return lim


def sampled_pole(M_ii: float, b: float, K_r: float, period_s: float) -> float:
    """The pole ``lambda`` of one joint under held velocity feedback (module docstring)."""
    a = b * period_s / M_ii
    if a < 1e-8:  # b -> 0: v_{k+1} = v_k - (T / M) K_r v_k
        return 1.0 - K_r * period_s / M_ii
    return float(np.exp(-a) - (1.0 - np.exp(-a)) * K_r / b)


def derive_K_r(
    M_diag: np.ndarray, damping: np.ndarray, period_s: float = 0.0, rule: GainRule = GainRule()
) -> tuple[np.ndarray, np.ndarray]:
    """``(K_r, limit)``: the rule's ``K_r`` per joint and the sampling bound that capped it.

    Args:
        M_diag: ``M_ii(q0)``, shape ``(n,)`` [kg m^2], > 0.
        damping: joint viscous damping ``b_i``, shape ``(n,)`` [N m s/rad], >= 0.
        period_s: the controller's period (0: continuous, bounded at :data:`ROBOT_PERIOD_S`).
        rule: the constants.

    Raises:
        ValueError: non-positive inertias, negative damping, mismatched shapes.
    """
    M_diag = np.asarray(M_diag, dtype=float)
    damping = np.asarray(damping, dtype=float)
    if M_diag.ndim != 1 or damping.shape != M_diag.shape:
        raise ValueError(f"damping: expected {M_diag.shape} entries (one per joint), got {damping.shape}")
    if not np.all(np.isfinite(M_diag) & (M_diag > 0)):
        raise ValueError(f"M_diag: expected positive finite inertias, got {M_diag}")
    if not np.all(np.isfinite(damping) & (damping >= 0)):
        raise ValueError(f"damping: expected finite values >= 0, got {damping}")
    T = period_s if period_s > 0 else ROBOT_PERIOD_S
    K_r = np.maximum(rule.K_r_min, rule.K_r_max * M_diag / M_diag.max())
    limit = rule.sampling_margin * sampled_velocity_limit(M_diag, damping, T)
    return np.minimum(K_r, limit), limit


def derive_gains(plant, arm, q0: np.ndarray, period_s: float = 0.0, rule: GainRule = GainRule()) -> dict:
    """The gains of the rule for ``arm`` in the finalized ``plant`` at ``q0``.

    Returns:
        ``{"K_r": (n,), "alpha": (m,), "M_diag_q0": (n,), "sampling_limit": (n,),
        "period_s": T}`` (lists of floats, ready for the frozen YAML and the JSON).
    """
    ctx = plant.CreateDefaultContext()
    q = plant.GetPositions(ctx)
    for j, qj in zip(arm.joints, q0):
        q[j.position_start()] = qj
    plant.SetPositions(ctx, q)
    M = plant.CalcMassMatrix(ctx)
    cols = [j.velocity_start() for j in arm.joints]
    M_diag = np.diag(M)[cols]
    damping = np.array([j.default_damping() for j in arm.joints])
    K_r, limit = derive_K_r(M_diag, damping, period_s, rule)
    return {
        "K_r": [float(round(k, 6)) for k in K_r],
        "alpha": [float(rule.alpha)] * len(arm.task_axes),
        "M_diag_q0": [float(v) for v in M_diag],
        "sampling_limit": [float(v) for v in limit],
        "period_s": float(period_s if period_s > 0 else ROBOT_PERIOD_S),
    }
