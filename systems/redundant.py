"""Kinematically redundant task-space law, Appendix A, eqs. (52)-(62).

For ``n > m`` the task Jacobian ``J (m x n)`` has the right pseudoinverse

.. math::  J^+ = J^T (J J^T)^{-1} \\quad (54), \\qquad J J^+ = I_m \\quad (55),

and the auxiliary error becomes

.. math::  r = J^+(\\dot x_d + \\alpha e) + (I_n - J^+ J) g - \\dot q \\quad (56)

with the subtask controller (60)-(62)

.. math::  g = -k_s [J_s (I_n - J^+ J)]^T y_s,\\quad y_s = e^{-c_s \\psi(q)},\\quad J_s = \\partial y_s/\\partial q.

The torque is (58), ``tau = J^T e + K_r r + w_hat^T phi_hat``: the law returns
``J_e = J``; the compensator (``SelfAdjustingFuzzy`` with ``n`` outputs and the 5 m
task-space inputs of ``chi``) is the core's, unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from safl.systems.config import AflConfig
from safl.systems.kinematics import SingularConfigurationError, TaskMeasurement
from safl.systems.laws import LawOutput
from safl.systems.projection import BoxBounds
from safl.systems.config import SubtaskConfig, validate_subtask_config
from safl.systems.subtasks import make_objective, subtask_function


@dataclass
class RedundantTerms:
    """Intermediate quantities of one evaluation (for tests and analysis).

    Attributes:
        J_pinv: ``J^+`` (54), shape ``(n, m)``.
        N: null-space projector ``I_n - J^+ J``, shape ``(n, n)``.
        g: subtask controller (60), shape ``(n,)`` [rad/s].
        y_s: subtask function (61) [-].
        J_s: ``d y_s / d q`` (62), shape ``(n,)`` [1/rad].
        psi: the secondary objective ``psi(q)``.
    """

    J_pinv: np.ndarray
    N: np.ndarray
    g: np.ndarray
    y_s: float
    J_s: np.ndarray
    psi: float


def pseudoinverse(J: np.ndarray) -> tuple[np.ndarray, float]:
    """``(J^+ = J^T (J J^T)^{-1}, sigma_min(J))`` for a full-row-rank ``J (m x n)``, ``m <= n`` (54)."""
    A = J @ J.T
    if A.shape == (2, 2):
        a, b, d = A[0, 0], A[0, 1], A[1, 1]
        det = a * d - b * b
        tr = a + d
        lam_min = 0.5 * (tr - np.sqrt(max(tr * tr - 4.0 * det, 0.0)))
        A_inv = np.array([[d, -b], [-b, a]]) / det if det != 0.0 else np.full((2, 2), np.inf)
    else:
        lam_min = float(np.linalg.eigvalsh(A)[0])
        A_inv = np.linalg.inv(A)
    return J.T @ A_inv, float(np.sqrt(max(lam_min, 0.0)))  # (54)


class RedundantLaw:
    """Redundant known-Jacobian law of Appendix A: ``r`` of (56) with the subtask (60)-(62).

    Args:
        config: gains (uses ``alpha`` (m entries) and ``min_sigma_J``).
        kinematics: the ``EndEffectorKinematics`` (the objective reads joint limits and, for
            manipulability, the plant's kinematics from it).
        subtask: ``k_s``, ``c_s`` and the objective name.

    Raises:
        ValueError: ``n <= m`` (not redundant: use the ``known`` law), invalid subtask
            settings, or an objective that the model does not support (e.g. infinite limits).
    """

    num_states = 0

    def __init__(self, config: AflConfig, kinematics, subtask: SubtaskConfig | None = None):
        n, m = kinematics.num_joints, kinematics.num_task
        if not n > m:
            raise ValueError(f"law 'redundant': needs more driven joints than task coordinates (n > m, Appendix A), "
                             f"got n = {n} joints and m = {m} task coordinates (use law 'known' for n == m)")
        subtask = SubtaskConfig() if subtask is None else subtask
        validate_subtask_config(subtask)
        alpha = np.asarray(config.alpha, dtype=float)
        if alpha.shape != (m,) or np.any(~np.isfinite(alpha)) or np.any(alpha <= 0):
            raise ValueError(f"alpha: expected {m} positive diagonal entries, got {list(np.atleast_1d(config.alpha))}")
        self.alpha = alpha
        self.min_sigma = float(config.min_sigma_J)
        self.k_s = float(subtask.k_s)
        self.c_s = float(subtask.c_s)
        self.subtask = subtask
        self.objective = make_objective(subtask.objective, kinematics)
        self.n, self.m = n, m
        self._I = np.eye(n)

    def initial_state(self) -> np.ndarray:
        return np.zeros(0)

    def bounds(self) -> BoxBounds | None:
        return None

    def terms(self, q: np.ndarray, J: np.ndarray) -> RedundantTerms:
        """Pseudoinverse, projector and subtask quantities at ``(q, J)`` (no singularity check)."""
        J_pinv, _ = pseudoinverse(J)
        N = self._I - J_pinv @ J
        if self.k_s > 0.0:
            y_s, J_s, psi, _ = subtask_function(self.objective, self.c_s, q, J)
            g = -self.k_s * (N @ J_s) * y_s  # (60): [J_s N]^T y_s, N symmetric
        else:  # k_s = 0 switches the subtask off; y_s is still reported
            psi = self.objective.value(q, J)
            y_s = float(np.exp(-self.c_s * psi))
            J_s = np.full(self.n, np.nan)
            g = np.zeros(self.n)
        return RedundantTerms(J_pinv=J_pinv, N=N, g=g, y_s=y_s, J_s=J_s, psi=psi)

    def evaluate(self, meas: TaskMeasurement, x_d: np.ndarray, xdot_d: np.ndarray, theta: np.ndarray,
                 time: float) -> LawOutput:
        J = meas.J
        J_pinv, s = pseudoinverse(J)  # (54)
        if not s >= self.min_sigma:
            raise SingularConfigurationError(
                f"sigma_min(J) = {s:.3g} fell below min_sigma_J = {self.min_sigma:g} at t = {time:.6g} s, "
                f"q = {np.array2string(np.asarray(meas.q), precision=4)} rad (near a kinematic singularity)")
        e = x_d - meas.x  # (7)
        N = self._I - J_pinv @ J
        if self.k_s > 0.0:
            y_s, J_s, _, _ = subtask_function(self.objective, self.c_s, meas.q, J)  # (61), (62)
            g = -self.k_s * (N @ J_s) * y_s  # (60)
            r = J_pinv @ (xdot_d + self.alpha * e) + N @ g - meas.v  # (56)
        else:
            r = J_pinv @ (xdot_d + self.alpha * e) - meas.v  # (56) with g = 0
        return LawOutput(e=e, r=r, J_e=J, theta_dot=np.zeros(0), sigma_min=s)  # J_e = J in (58)


def make_redundant_law(config: AflConfig, kinematics, options) -> RedundantLaw:
    """``LAWS['redundant']`` builder: the subtask settings are ``options.subtask``
    (:class:`~safl.systems.factory.ControllerOptions`; ``None``: the subtask is off, ``k_s = 0``)."""
    return RedundantLaw(config, kinematics, options.subtask)
