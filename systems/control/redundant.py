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

The compiled ``float`` twin of :meth:`RedundantLaw.evaluate` (joint-limit or posture objective, or the
subtask off) is :func:`safl.systems.control.kernels.laws.redundant_law`, run by the plan
``("redundant", "afl")`` of :mod:`safl.systems.control.plans` (:meth:`RedundantLaw.compiled`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from safl.systems.control.config import AflConfig, SubtaskConfig, validate_subtask_config
from safl.systems.control.laws import (
    LawOutput,
    SingularityRobustInverse,
    TaskLawBase,
    damped_right_inverse,
    float_copy,
    solve_small,
    values,
)
from safl.systems.control.plans import CompiledSpec
from safl.systems.control.subtasks import JointLimitObjective, make_objective, subtask_function
from safl.systems.tasks.kinematics import SingularConfigurationError, TaskMeasurement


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
    """``(J^+ = J^T (J J^T)^{-1}, sigma_min(J))`` for a full-row-rank ``J (m x n)``, ``m <= n`` (54).

    Any scalar type: object arrays (``AutoDiffXd``) use :func:`~safl.systems.control.laws.solve_small`
    on ``J J^T``; ``sigma_min`` is always the ``float`` of the values.
    """
    A = J @ J.T
    if A.dtype == object:
        Av = values(A)
        lam_min = float(np.linalg.eigvalsh(Av)[0])
        m = A.shape[0]
        A_inv = np.column_stack([solve_small(A, np.eye(m)[:, k]) for k in range(m)])
        return J.T @ A_inv, float(np.sqrt(max(lam_min, 0.0)))  # (54)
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


class RedundantLaw(TaskLawBase):
    """Redundant known-Jacobian law of Appendix A: ``r`` of (56) with the subtask (60)-(62).

    Args:
        config: gains (uses ``alpha`` (m entries) and ``min_sigma_J``).
        kinematics: the ``EndEffectorKinematics`` (the objective reads joint limits and, for
            manipulability, the plant's kinematics from it).
        subtask: ``k_s``, ``c_s`` and the objective name.

    Parameters (context): ``alpha`` (``m`` entries) and ``k_s``. Any scalar type with the
    ``joint_limits`` and ``posture`` objectives (one quadratic, its gradient written here
    generically); the
    ``manipulability`` objective is ``float`` only (its gradient needs second derivatives
    of the kinematics).

    Raises:
        ValueError: ``n <= m`` (not redundant: use the ``known`` law), invalid subtask
            settings, or an objective that the model does not support (e.g. infinite limits).
    """

    num_states = 0
    scalar_types = (float, AutoDiffXd)

    def __init__(self, config: AflConfig, kinematics, subtask: SubtaskConfig | None = None):
        n, m = kinematics.num_joints, kinematics.num_task
        if not n > m:
            raise ValueError(
                f"law 'redundant': needs more driven joints than task coordinates (n > m, Appendix A), "
                f"got n = {n} joints and m = {m} task coordinates (use law 'known' for n == m)"
            )
        subtask = SubtaskConfig() if subtask is None else subtask
        validate_subtask_config(subtask)
        alpha = np.asarray(config.alpha, dtype=float)
        if alpha.shape != (m,) or np.any(~np.isfinite(alpha)) or np.any(alpha <= 0):
            raise ValueError(f"alpha: expected {m} positive diagonal entries, got {list(np.atleast_1d(config.alpha))}")
        self.alpha = alpha
        self.min_sigma = float(config.min_sigma_J)
        self.dls = SingularityRobustInverse(config)
        self.k_s = float(subtask.k_s)
        self.c_s = float(subtask.c_s)
        self.subtask = subtask
        self.objective = make_objective(subtask.objective, kinematics, subtask.posture)
        self.n, self.m = n, m
        self._I = np.eye(n)
        self.parameter_names = tuple(f"alpha[{i}]" for i in range(m)) + ("k_s",)

    def default_parameters(self) -> np.ndarray:
        """``[alpha (m), k_s]``."""
        return np.concatenate([self.alpha, [self.k_s]])

    def compiled(self) -> CompiledSpec | None:
        """Kind ``"redundant"`` with the constants ``(min_sigma_J, subtask on, c_s, limits)``
        of :func:`~safl.systems.control.kernels.laws.redundant_law` (``limits``: rows lower, upper,
        scale of the joint-limit objective), parameters ``[alpha, k_s]``; ``None`` with the
        subtask on and an objective other than ``joint_limits`` (no compiled gradient)."""
        on = self.k_s > 0.0
        if (on and not isinstance(self.objective, JointLimitObjective)) or self.dls.on:
            return None
        limits = np.zeros((3, self.n))
        if isinstance(self.objective, JointLimitObjective):
            limits = np.ascontiguousarray(
                np.vstack([self.objective.lower, self.objective.upper, self.objective._scale])
            )
        return CompiledSpec("redundant", (self.min_sigma, int(on), self.c_s, limits), float_copy)

    def _subtask_terms(self, q, J):
        """``(y_s, J_s)`` of (61), (62): the objective's own ``float`` code, or for other
        scalar types the joint-limit objective written here generically."""
        if np.asarray(q).dtype != object:
            y_s, J_s, _, _ = subtask_function(self.objective, self.c_s, q, J)  # (61), (62)
            return y_s, J_s
        if not isinstance(self.objective, JointLimitObjective):
            raise ValueError(
                f"law 'redundant': the subtask objective '{self.objective.name}' supports only float "
                f"(its gradient needs second derivatives of the kinematics); use 'joint_limits' or "
                f"k_s = 0 for AutoDiffXd"
            )
        lo, hi, scale = self.objective.lower, self.objective.upper, self.objective._scale
        psi = np.sum(scale * (q - lo) * (hi - q))
        grad = scale * (hi + lo - 2.0 * q)
        y_s = np.exp(-self.c_s * psi)  # (61)
        return y_s, -self.c_s * y_s * grad  # (62)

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

    def evaluate(
        self,
        meas: TaskMeasurement,
        x_d: np.ndarray,
        xdot_d: np.ndarray,
        theta: np.ndarray,
        time: float,
        params: np.ndarray | None = None,
    ) -> LawOutput:
        """(54), (56), (60)-(62) in numpy (any scalar type; see the class docstring)."""
        alpha, k_s = (self.alpha, self.k_s) if params is None else (params[: self.m], params[self.m])
        J = meas.J
        J_pinv, s = pseudoinverse(J)  # (54)
        if self.dls.on:  # singularity-robust inverse: no guard (outside the proof)
            lam2 = self.dls.lam2(s)
            if lam2 > 0.0:
                J_pinv = damped_right_inverse(J, lam2)
        elif not s >= self.min_sigma:
            raise SingularConfigurationError(
                f"sigma_min(J) = {s:.3g} fell below min_sigma_J = {self.min_sigma:g} at t = {time:.6g} s, "
                f"q = {np.array2string(values(meas.q), precision=4)} rad (near a kinematic singularity)"
            )
        e = x_d - meas.x  # (7)
        N = self._I - J_pinv @ J
        if self.k_s > 0.0:  # k_s > 0 at construction declares the subtask on (its value may change)
            y_s, J_s = self._subtask_terms(meas.q, J)  # (61), (62)
            g = -k_s * (N @ J_s) * y_s  # (60)
            r = J_pinv @ (xdot_d + alpha * e) + N @ g - meas.v  # (56)
        else:
            r = J_pinv @ (xdot_d + alpha * e) - meas.v  # (56) with g = 0
        return LawOutput(e=e, r=r, J_e=J, theta_dot=np.zeros(0), sigma_min=s)  # J_e = J in (58)


def make_redundant_law(config: AflConfig, kinematics, options) -> RedundantLaw:
    """``LAWS['redundant']`` builder: the subtask settings are ``options.subtask``
    (:class:`~safl.systems.control.factory.ControllerOptions`; ``None``: the subtask is off, ``k_s = 0``)."""
    return RedundantLaw(config, kinematics, options.subtask)
