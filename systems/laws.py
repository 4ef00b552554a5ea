"""Task-space error laws: how ``e``, ``r`` and the Jacobian in ``J^T e`` are formed.

A law may own continuous state (the kinematic estimates of Section V); the
known-Jacobian law of Section III owns none.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from safl.systems.config import AflConfig
from safl.systems.kinematics import SingularConfigurationError, TaskMeasurement
from safl.systems.projection import BoxBounds


@dataclass
class LawOutput:
    """Result of a law at one evaluation.

    Attributes:
        e: task error ``x_d - x``, shape ``(m,)`` (7).
        r: auxiliary error, shape ``(n,)``.
        J_e: the matrix whose transpose multiplies ``e`` in the torque (``J`` in (15),
            ``J_hat`` in (42)), shape ``(m, n)``.
        theta_dot: derivative of the law's own state, shape ``(num_states,)``.
        sigma_min: smallest singular value of the Jacobian the law inverts.
    """

    e: np.ndarray
    r: np.ndarray
    J_e: np.ndarray
    theta_dot: np.ndarray
    sigma_min: float


class TaskLaw(Protocol):
    num_states: int

    def initial_state(self) -> np.ndarray: ...

    def bounds(self) -> BoxBounds | None: ...

    def evaluate(self, meas: TaskMeasurement, x_d: np.ndarray, xdot_d: np.ndarray, theta: np.ndarray,
                 time: float) -> LawOutput: ...


def solve_2x2(J: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``J^{-1} b`` for a 2 x 2 ``J`` by Cramer's rule (same result as ``np.linalg.solve`` to
    round-off for a well-conditioned ``J``; callers check ``sigma_min`` first)."""
    j00, j01, j10, j11 = float(J[0, 0]), float(J[0, 1]), float(J[1, 0]), float(J[1, 1])
    b0, b1 = float(b[0]), float(b[1])
    det = j00 * j11 - j01 * j10
    return np.array([(j11 * b0 - j01 * b1) / det, (j00 * b1 - j10 * b0) / det])


def sigma_min_2x2(J: np.ndarray) -> float:
    """Smallest singular value of a 2 x 2 matrix in closed form."""
    a, b, c, d = J[0, 0], J[0, 1], J[1, 0], J[1, 1]
    s = a * a + b * b + c * c + d * d
    det = abs(a * d - b * c)
    disc = max(s * s - 4.0 * det * det, 0.0)
    return float(np.sqrt(max(0.5 * (s - np.sqrt(disc)), 0.0)))


def smallest_singular_value(J: np.ndarray) -> float:
    if J.shape == (2, 2):
        return sigma_min_2x2(J)
    return float(np.linalg.svd(J, compute_uv=False)[-1])


def check_singularity(J: np.ndarray, threshold: float, time: float, q: np.ndarray, name: str = "J") -> float:
    """Raises :class:`SingularConfigurationError` when ``sigma_min(J) < threshold``."""
    s = smallest_singular_value(J)
    if not s >= threshold:
        raise SingularConfigurationError(
            f"sigma_min({name}) = {s:.3g} fell below min_sigma_J = {threshold:g} at t = {time:.6g} s, "
            f"q = {np.array2string(np.asarray(q), precision=4)} rad (configuration near a kinematic singularity)")
    return s


class KnownJacobianLaw:
    """Known-Jacobian law, eqs. (7)-(10): ``e = x_d - x``, ``r = J^{-1}(xdot_d + alpha e) - qdot``.

    Requires a square task Jacobian (``m == n``); the redundant case is Appendix A.
    """

    num_states = 0

    def __init__(self, config: AflConfig, num_joints: int, num_task: int):
        if num_joints != num_task:
            raise ValueError(f"task Jacobian must be square for the known-Jacobian controller: {num_task} task "
                             f"coordinates but {num_joints} driven joints (use the redundant controller)")
        self.alpha = np.asarray(config.alpha, dtype=float)
        self.min_sigma = float(config.min_sigma_J)

    def initial_state(self) -> np.ndarray:
        return np.zeros(0)

    def bounds(self) -> BoxBounds | None:
        return None

    def evaluate(self, meas: TaskMeasurement, x_d: np.ndarray, xdot_d: np.ndarray, theta: np.ndarray,
                 time: float) -> LawOutput:
        J = meas.J
        s = check_singularity(J, self.min_sigma, time, meas.q)
        e = x_d - meas.x  # (7)
        rhs = xdot_d + self.alpha * e
        if J.shape == (2, 2):  # closed form: np.linalg.solve costs ~10 us on a 2 x 2
            r = solve_2x2(J, rhs) - meas.v  # (9)
        else:
            r = np.linalg.solve(J, rhs) - meas.v  # (9)
        return LawOutput(e=e, r=r, J_e=J, theta_dot=np.zeros(0), sigma_min=s)
