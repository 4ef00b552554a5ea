"""Task-space error laws: how ``e``, ``r`` and the Jacobian in ``J^T e`` are formed.

A law may own continuous state (the kinematic estimates of Section V); the
known-Jacobian law of Section III owns none. The protocol every law follows is
:class:`TaskLaw`; :class:`TaskLawBase` gives the defaults of its optional members.

Equations in this module:

- (7) ``e = x_d - x`` and (9) ``r = J^{-1}(xdot_d + alpha e) - qdot``:
  :meth:`KnownJacobianLaw.evaluate` (any scalar type: ``float``, ``AutoDiffXd``) and its
  compiled ``float`` twin :func:`safl.systems.control.kernels.laws.known_jacobian_law` (run by the
  plan ``("known", "afl")`` of :mod:`safl.systems.control.plans`). Both exist because the numpy
  one has a runtime role: it is the path of the controller's non-``float`` instances
  (scalar conversion, linearization) and of every combination without a plan, and the
  oracle of the compiled one in the tests.
- the PD part and the torque (15), (42), (58) ``tau = J_e^T e + K_r r + u``:
  :func:`task_space_torque` (any scalar type; its compiled ``float`` twin is
  :func:`safl.systems.control.kernels.fuzzy.afl_torque_step`, which adds the AFL term in the
  same call).

A law's compiled part is declared by :meth:`TaskLaw.compiled` (a
:class:`~safl.systems.control.plans.CompiledSpec` or ``None``); :mod:`safl.systems.control.plans` chooses
the route.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from safl.systems.control.config import AflConfig
from safl.systems.control.feedback_gain import apply_gain
from safl.systems.control.kernels.laws import python_form, sigma_min_2x2, solve_in_place
from safl.systems.control.plans import CompiledSpec
from safl.systems.control.projection import BoxBounds
from safl.systems.tasks.kinematics import SingularConfigurationError, TaskMeasurement


@dataclass
class LawOutput:
    """Result of a law at one evaluation.

    Attributes:
        e: task error ``x_d - x``, shape ``(m,)`` (7).
        r: auxiliary error, shape ``(n,)``.
        J_e: the matrix whose transpose multiplies ``e`` in the torque (``J`` in (15),
            ``J_hat`` in (42)), shape ``(m, n)``.
        theta_dot: derivative of the law's own state, shape ``(num_states,)``.
        sigma_min: smallest singular value of the Jacobian the law inverts (a ``float``
            for every scalar type: it is a monitored quantity, not differentiated).
    """

    e: np.ndarray
    r: np.ndarray
    J_e: np.ndarray
    theta_dot: np.ndarray
    sigma_min: float


class TaskLaw(Protocol):
    """What a task-space law offers the controllers (:class:`TaskLawBase` has the defaults).

    Attributes:
        num_states: number of continuous states the law owns (its slice of the
            controller's state follows the compensator's).
        parameter_names: names of the entries of the law's numeric parameter vector
            (declared by the controller as a Drake numeric parameter, so they can be
            changed in the context); ``()`` when it has none.
        scalar_types: the scalar types :meth:`evaluate` supports (``float`` always;
            ``AutoDiffXd`` lets the controller be scalar-converted).
    """

    num_states: int
    parameter_names: tuple[str, ...]
    scalar_types: tuple[type, ...]

    def default_parameters(self) -> np.ndarray:
        """The parameter vector the law was built with, shape ``(len(parameter_names),)``."""
        ...

    def initial_state(self) -> np.ndarray:
        """Default value of the law's state, shape ``(num_states,)``."""
        ...

    def bounds(self) -> BoxBounds | None:
        """Projection box of the law's state (``None``: no bounded state)."""
        ...

    def evaluate(
        self,
        meas: TaskMeasurement,
        x_d: np.ndarray,
        xdot_d: np.ndarray,
        theta: np.ndarray,
        time: float,
        params: np.ndarray | None = None,
    ) -> LawOutput:
        """``e``, ``r``, ``J_e`` and the law-state derivative at one evaluation.

        Written in numpy operations that work for every scalar type the controller is
        instantiated with (``float``; ``AutoDiffXd`` for the linearization), so
        ``meas``, ``x_d``, ``xdot_d``, ``theta`` and ``params`` may be object arrays.
        ``params`` (``None``: :meth:`default_parameters`) are the gains read from the
        context. Raises :class:`SingularConfigurationError` near a singularity.
        """
        ...

    def compiled(self):
        """The law's compiled part for :func:`safl.systems.control.plans.plan_for` (a
        :class:`~safl.systems.control.plans.CompiledSpec`), or ``None``: no compiled part."""
        ...


class TaskLawBase:
    """Defaults of the optional :class:`TaskLaw` members: no parameters, no compiled part."""

    num_states = 0
    parameter_names: tuple[str, ...] = ()
    scalar_types: tuple[type, ...] = (float,)

    def default_parameters(self) -> np.ndarray:
        """No parameters: an empty vector."""
        return np.zeros(0)

    def initial_state(self) -> np.ndarray:
        """No state: an empty vector."""
        return np.zeros(0)

    def bounds(self) -> BoxBounds | None:
        """No bounded state."""
        return None

    def compiled(self):
        """No compiled part (the numpy :meth:`evaluate` runs, with a compiled compensator
        if it has one)."""
        return None


def task_space_torque(J_e: np.ndarray, e: np.ndarray, K_r: np.ndarray, r: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The torque (15) / (42) / (58), any scalar type.

    .. math::  \\tau = J_e^T e + K_r r + u

    Args:
        J_e: ``(m, n)``; e: ``(m,)``; K_r: flat ``K_r``, its diagonal ``(n,)`` or the full
            symmetric matrix row by row ``(n * n,)`` (:mod:`safl.systems.control.feedback_gain`);
        r: ``(n,)``; u: the compensator's term, ``(n,)``.

    Returns:
        ``tau``, shape ``(n,)`` [N m]. Its compiled twin (with the AFL term) is
        :func:`safl.systems.control.kernels.fuzzy.afl_torque_step`.
    """
    return J_e.T @ e + apply_gain(K_r, r) + u  # (15), (42), (58)


def _is_float_array(a: np.ndarray) -> bool:
    return np.asarray(a).dtype != object


def solve_2x2(J: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``J^{-1} b`` for a 2 x 2 ``J`` by Cramer's rule (same result as ``np.linalg.solve`` to
    round-off for a well-conditioned ``J``; callers check ``sigma_min`` first). Any scalar
    type."""
    j00, j01, j10, j11 = J[0, 0], J[0, 1], J[1, 0], J[1, 1]
    b0, b1 = b[0], b[1]
    det = j00 * j11 - j01 * j10
    return np.array([(j11 * b0 - j01 * b1) / det, (j00 * b1 - j10 * b0) / det])


def solve_small(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``A^{-1} b`` for a small square ``A`` of any scalar type (``np.linalg.solve`` does
    not take object arrays): Cramer's rule for 2 x 2, else Gaussian elimination with
    partial pivoting (:func:`safl.systems.control.kernels.laws.solve_in_place`, its plain-Python
    form). ``float`` arrays go to ``np.linalg.solve``."""
    n = A.shape[0]
    if n == 2:
        return solve_2x2(A, b)
    if _is_float_array(A) and _is_float_array(b):
        return np.linalg.solve(A, b)
    M = np.array(A, dtype=object)
    y = np.array(b, dtype=object)
    python_form(solve_in_place)(M, y)  # the one Gaussian elimination, here on object arrays
    return y


def scalar_value(s) -> float:
    """The ``float`` value of a scalar of any type (``AutoDiffXd.value()``; ``float`` of an
    ``Expression`` that is a constant)."""
    v = getattr(s, "value", None)
    if v is not None:
        return float(v())
    return float(s)


def values(a: np.ndarray) -> np.ndarray:
    """``a`` as a ``float`` array (the values of an ``AutoDiffXd`` array)."""
    a = np.asarray(a)
    if a.dtype != object:
        return a.astype(float, copy=False)
    return np.vectorize(scalar_value, otypes=[float])(a) if a.size else np.zeros(a.shape)


def smallest_singular_value(J: np.ndarray) -> float:
    """``sigma_min(J)`` of the values of ``J`` (any scalar type; a ``float``)."""
    J = values(J)
    if J.shape == (2, 2):
        return float(sigma_min_2x2(J[0, 0], J[0, 1], J[1, 0], J[1, 1]))  # closed form
    return float(np.linalg.svd(J, compute_uv=False)[-1])


def check_singularity(J: np.ndarray, threshold: float, time: float, q: np.ndarray, name: str = "J") -> float:
    """Raises :class:`SingularConfigurationError` when ``sigma_min(J) < threshold``."""
    s = smallest_singular_value(J)
    if not s >= threshold:
        raise SingularConfigurationError(
            f"sigma_min({name}) = {s:.3g} fell below min_sigma_J = {threshold:g} at t = {time:.6g} s, "
            f"q = {np.array2string(values(q), precision=4)} rad (configuration near a kinematic singularity)"
        )
    return s


def dls_lambda2(sigma: float, epsilon: float, lambda_max: float) -> float:
    """``lambda^2`` of the singularity-robust inverse: ``lambda_max^2 (1 - (sigma / epsilon)^2)`` for
    ``sigma < epsilon``, else 0 (continuous in ``sigma``; outside the proof, docs/pose.md)."""
    if not sigma < epsilon:
        return 0.0
    return lambda_max * lambda_max * (1.0 - (sigma / epsilon) ** 2)


def damped_right_inverse(J: np.ndarray, lam2: float) -> np.ndarray:
    """``J^T (J J^T + lambda^2 I)^{-1}`` (``n x m``), any scalar type (``lam2`` a ``float``)."""
    m = J.shape[0]
    A = J @ J.T + lam2 * np.eye(m)
    if _is_float_array(A):
        return J.T @ np.linalg.inv(A)
    return J.T @ np.column_stack([solve_small(A, np.eye(m)[:, k]) for k in range(m)])


class SingularityRobustInverse:
    """The damped-least-squares option of a law (``AflConfig.dls_epsilon``, ``dls_lambda_max``):
    ``on`` when ``dls_epsilon > 0``."""

    def __init__(self, config: AflConfig):
        self.epsilon = float(getattr(config, "dls_epsilon", 0.0))
        self.lambda_max = float(getattr(config, "dls_lambda_max", 0.0))
        self.on = self.epsilon > 0.0

    def lam2(self, sigma: float) -> float:
        """``lambda^2`` at ``sigma_min = sigma``."""
        return dls_lambda2(sigma, self.epsilon, self.lambda_max)


class KnownJacobianLaw(TaskLawBase):
    """Known-Jacobian law, eqs. (7)-(10): ``e = x_d - x``, ``r = J^{-1}(xdot_d + alpha e) - qdot``.

    Requires a square task Jacobian (``m == n``); the redundant case is Appendix A.
    Parameters (context): ``alpha`` (``m`` entries) [1/s]. Scalar types: ``float``,
    ``AutoDiffXd``.
    """

    num_states = 0
    scalar_types = (float, AutoDiffXd)

    def __init__(self, config: AflConfig, num_joints: int, num_task: int):
        if num_joints != num_task:
            raise ValueError(
                f"task Jacobian must be square for the known-Jacobian controller: {num_task} task "
                f"coordinates but {num_joints} driven joints (use the redundant controller)"
            )
        self.alpha = np.asarray(config.alpha, dtype=float)
        self.min_sigma = float(config.min_sigma_J)
        self.dls = SingularityRobustInverse(config)
        self.parameter_names = tuple(f"alpha[{i}]" for i in range(num_task))

    def default_parameters(self) -> np.ndarray:
        """``alpha``, shape ``(m,)``."""
        return self.alpha.copy()

    def evaluate(
        self,
        meas: TaskMeasurement,
        x_d: np.ndarray,
        xdot_d: np.ndarray,
        theta: np.ndarray,
        time: float,
        params: np.ndarray | None = None,
    ) -> LawOutput:
        """(7), (9) in numpy, any scalar type (see :class:`TaskLaw`)."""
        alpha = self.alpha if params is None else params
        J = meas.J
        if self.dls.on:  # singularity-robust inverse: no guard (outside the proof)
            s = smallest_singular_value(J)
            lam2 = self.dls.lam2(s)
        else:
            s, lam2 = check_singularity(J, self.min_sigma, time, meas.q), 0.0
        e = x_d - meas.x  # (7)
        rhs = xdot_d + alpha * e
        if lam2 > 0.0:
            r = damped_right_inverse(J, lam2) @ rhs - meas.v  # (9) with J^{-1} -> J^T (J J^T + lambda^2 I)^{-1}
        else:
            r = solve_small(J, rhs) - meas.v  # (9); Cramer's rule for 2 x 2
        return LawOutput(e=e, r=r, J_e=J, theta_dot=np.zeros(0), sigma_min=s)

    def compiled(self):
        """Kind ``"known"`` (the plan ``("known", "afl")``): constants ``(min_sigma_J,)``,
        parameters ``alpha``; ``None`` with the damped inverse on (the numpy law runs)."""
        if self.dls.on:
            return None
        return CompiledSpec("known", (self.min_sigma,), float_copy)


def float_copy(params) -> np.ndarray:
    """``params`` as a new float64 array (the ``pack_params`` of the laws' specs)."""
    return np.array(params, dtype=float)
