"""Secondary objectives for the redundant controller, Appendix A, eqs. (60)-(62).

A secondary objective is a scalar ``psi(q)`` to be *increased* by self-motion: the subtask
function ``y_s = exp(-c_s psi(q))`` (61) is driven down by the subtask controller
``g = -k_s [J_s (I_n - J^+ J)]^T y_s`` (60) with ``J_s = d y_s / d q`` (62), so

.. math::  J_s = -c_s\\, y_s\\, \\nabla\\psi(q)^T.

(docs/paper-corrections.md §13: the constant of (61) is called ``c_s`` here; the ``c`` of (65)-(66)
is a different constant, see ``safl.analysis.bounds.subtask_bound``.)

Objectives shipped (each with an exact gradient, checked against finite differences in
``tests/test_redundant.py``):

- ``joint_limits``: ``psi = (1/n) sum_i 4 (q_i - lo_i)(hi_i - q_i) / (hi_i - lo_i)^2``,
  1 at the centre of every joint range, 0 on a limit, negative outside (the nominal limits
  of the model file; a continuous plant does not enforce them). Gradient in closed form.
- ``posture``: ``psi = (1/n) sum_i (1 - ((q_i - q_p,i) / h)^2)``, ``h`` = :data:`POSTURE_HALF_WIDTH_RAD`:
  1 at the posture ``q_p`` (a URDF arm's ``q0``), 0 at an RMS distance ``h`` from it. It is the
  joint-limit objective of the range ``[q_p - h, q_p + h]`` (the same quadratic, the same code,
  the same compiled twin), so ``g`` of (60) is the null-space spring
  ``g = -k_s c_s y_s^2 (2 / (n h^2)) N (q - q_p)``; with a small ``c_s`` (``y_s^2`` within a few
  per cent of ``exp(-2 c_s)`` near ``q_p``) its stiffness is ``kappa = 2 k_s c_s e^{-2 c_s} / (n h^2)``
  [1/s] (:func:`posture_gain` gives the ``k_s`` of a chosen ``kappa``). docs/own-arm.md says why.
- ``manipulability``: ``psi = sqrt(det(J J^T))`` (Yoshikawa's measure, 0 at a kinematic
  singularity), ``J`` the ``m x n`` task Jacobian from the plant. Its gradient needs
  ``dJ/dq``, taken exactly with Drake's autodiff of the plant (``ToAutoDiffXd``):
  ``d psi / d q_k = (psi / 2) tr((J J^T)^{-1} (dJ_k J^T + J dJ_k^T))``.

NOTE: no ``from __future__ import annotations`` here: :class:`SubtaskConfig` is read by
``yaml_load_typed`` as a field of the scenario.
"""

from typing import Optional, Tuple

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.multibody.tree import JacobianWrtVariable
from safl.systems.control.config import OBJECTIVES


class JointLimitObjective:
    """Joint-limit avoidance ``psi(q)`` (module docstring), limits per driven joint [rad].

    Args:
        lower, upper: joint position limits, shape ``(n,)`` [rad], finite, ``upper > lower``.
    """

    name = "joint_limits"

    def __init__(self, lower, upper):
        lo = np.asarray(lower, dtype=float).reshape(-1)
        hi = np.asarray(upper, dtype=float).reshape(-1)
        if lo.shape != hi.shape or lo.size == 0:
            raise ValueError(f"joint limits: lower and upper need the same non-zero size, got {lo} / {hi}")
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise ValueError(
                f"joint limits: the joint_limits objective needs finite position limits in the "
                f"model file, got lower={lo}, upper={hi}"
            )
        if np.any(hi <= lo):
            raise ValueError(f"joint limits: need upper > lower, got lower={lo}, upper={hi}")
        self.lower, self.upper = lo, hi
        self._scale = 4.0 / ((hi - lo) ** 2 * lo.size)

    @staticmethod
    def from_kinematics(kin) -> "JointLimitObjective":
        """Limits of the driven joints of ``kin`` (an ``EndEffectorKinematics``), read from
        the plant's joints (``position_lower_limits()`` / ``position_upper_limits()``)."""
        lo = np.array([j.position_lower_limits()[0] for j in kin.joints])
        hi = np.array([j.position_upper_limits()[0] for j in kin.joints])
        return JointLimitObjective(lo, hi)

    def value(self, q: np.ndarray, J: Optional[np.ndarray] = None) -> float:
        """``psi(q)`` (module docstring); ``J`` is unused."""
        q = np.asarray(q, dtype=float)
        return float(np.sum(self._scale * (q - self.lower) * (self.upper - q)))

    def value_and_gradient(self, q: np.ndarray, J: Optional[np.ndarray] = None) -> Tuple[float, np.ndarray]:
        """``(psi, d psi / d q)``; ``J`` is unused (accepted for a common signature)."""
        q = np.asarray(q, dtype=float)
        psi = float(np.sum(self._scale * (q - self.lower) * (self.upper - q)))
        grad = self._scale * (self.upper + self.lower - 2.0 * q)
        return psi, grad


#: the posture objective's half-width ``h`` [rad] (``psi = 0`` at this RMS distance from ``q_p``)
POSTURE_HALF_WIDTH_RAD = 1.0


class PostureObjective(JointLimitObjective):
    """Posture ``psi(q) = (1/n) sum_i (1 - ((q_i - q_p,i) / h)^2)`` (module docstring): the
    joint-limit objective of the virtual range ``[q_p - h, q_p + h]``.

    Args:
        posture: ``q_p``, shape ``(n,)`` [rad], finite.
        half_width: ``h`` [rad], > 0.
    """

    name = "posture"

    def __init__(self, posture, half_width: float = POSTURE_HALF_WIDTH_RAD):
        q_p = np.asarray(posture, dtype=float).reshape(-1)
        if q_p.size == 0 or not np.all(np.isfinite(q_p)):
            raise ValueError(f"subtask.posture: expected finite joint positions [rad], got {list(q_p)}")
        if not half_width > 0:
            raise ValueError(f"posture half-width: expected > 0 rad, got {half_width}")
        super().__init__(q_p - half_width, q_p + half_width)
        self.posture = q_p
        self.half_width = float(half_width)


def posture_gain(kappa: float, n: int, c_s: float, half_width: float = POSTURE_HALF_WIDTH_RAD) -> float:
    """The ``k_s`` of (60) that gives the posture objective the null-space stiffness ``kappa``
    [1/s] at ``q_p``: ``k_s = kappa n h^2 e^{2 c_s} / (2 c_s)`` (module docstring)."""
    return float(kappa * n * half_width**2 * np.exp(2.0 * c_s) / (2.0 * c_s))


class ManipulabilityObjective:
    """Singularity avoidance ``psi = sqrt(det(J J^T))`` (module docstring).

    Args:
        kin: an ``EndEffectorKinematics``; its plant is scalar-converted to AutoDiffXd
            once. Positions of the plant that are not driven joints are held at the plant's
            default values (the arms here have no others).
    """

    name = "manipulability"

    def __init__(self, kin):
        plant = kin.plant
        self.kin = kin
        self.plant_ad = plant.ToAutoDiffXd()
        self.context_ad = self.plant_ad.CreateDefaultContext()
        self.frame_ad = self.plant_ad.get_frame(kin.frame_E.index())
        self.world_ad = self.plant_ad.world_frame()
        self.p_EP = kin.p_EP.astype(float)
        self.q_default = plant.GetPositions(plant.CreateDefaultContext())
        self.n = kin.num_joints
        self._context = plant.CreateDefaultContext()

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Task Jacobian ``m x n`` at driven positions ``q`` (double)."""
        plant = self.kin.plant
        q_all = self.q_default.copy()
        q_all[self.kin.q_index] = q
        plant.SetPositions(self._context, q_all)
        Jv = plant.CalcJacobianTranslationalVelocity(
            self._context,
            JacobianWrtVariable.kV,
            self.kin.frame_E,
            self.kin.p_EP,
            plant.world_frame(),
            plant.world_frame(),
        )
        return Jv[self.kin.task_axes][:, self.kin.v_index]

    def jacobian_and_derivative(self, q: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """``(J (m, n), dJ (n, m, n))`` with ``dJ[k] = dJ / dq_k``, exact (autodiff)."""
        q = np.asarray(q, dtype=float)
        q_all = InitializeAutoDiff(self.q_default.reshape(-1, 1)).reshape(-1)
        q_driven = InitializeAutoDiff(q.reshape(-1, 1)).reshape(-1)
        for k, idx in enumerate(self.kin.q_index):
            q_all[idx] = q_driven[k]
        # Non-driven positions (if any) carry a zero gradient.
        for idx in range(len(q_all)):
            if idx not in self.kin.q_index:
                q_all[idx] = AutoDiffXd(q_all[idx].value(), np.zeros(self.n))
        self.plant_ad.SetPositions(self.context_ad, q_all)
        p_EP = np.array([AutoDiffXd(float(v), np.zeros(self.n)) for v in self.p_EP.reshape(-1)]).reshape(3, 1)
        Jv = self.plant_ad.CalcJacobianTranslationalVelocity(
            self.context_ad, JacobianWrtVariable.kV, self.frame_ad, p_EP, self.world_ad, self.world_ad
        )
        J_ad = Jv[self.kin.task_axes][:, self.kin.v_index]
        J = ExtractValue(J_ad)
        m, n = J.shape
        G = ExtractGradient(J_ad.reshape(-1))  # (m*n, n), row-major over J
        dJ = np.transpose(G.reshape(m, n, self.n), (2, 0, 1))
        return J, dJ

    def value(self, q: np.ndarray, J: Optional[np.ndarray] = None) -> float:
        """``psi = sqrt(det(J J^T))`` at ``q`` (``J``: the task Jacobian there, computed if not given)."""
        J = self.jacobian(q) if J is None else np.asarray(J, float)
        return float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0)))

    def value_and_gradient(self, q: np.ndarray, J: Optional[np.ndarray] = None) -> Tuple[float, np.ndarray]:
        """``(psi, d psi / d q)``; ``J`` is recomputed with its derivative (autodiff)."""
        J, dJ = self.jacobian_and_derivative(q)
        A = J @ J.T
        det = float(np.linalg.det(A))
        psi = float(np.sqrt(max(det, 0.0)))
        A_inv = np.linalg.inv(A)
        grad = np.array([0.5 * psi * np.trace(A_inv @ (dJ[k] @ J.T + J @ dJ[k].T)) for k in range(self.n)])
        return psi, grad


def make_objective(name: str, kin, posture=()):
    """The objective ``name`` (one of :data:`OBJECTIVES`) for the kinematics ``kin``
    (``posture``: ``q_p`` of the ``posture`` objective, one entry per driven joint)."""
    if name == "joint_limits":
        return JointLimitObjective.from_kinematics(kin)
    if name == "posture":
        if len(posture) != kin.num_joints:
            raise ValueError(
                f"subtask.posture: the posture objective needs {kin.num_joints} joint positions [rad] "
                f"(one per driven joint), got {list(posture)}"
            )
        return PostureObjective(posture)
    if name == "manipulability":
        return ManipulabilityObjective(kin)
    raise ValueError(f"subtask.objective: expected one of {list(OBJECTIVES)}, got {name!r}")


def subtask_function(
    objective, c_s: float, q: np.ndarray, J: Optional[np.ndarray] = None
) -> Tuple[float, np.ndarray, float, np.ndarray]:
    """``(y_s, J_s, psi, grad psi)`` at ``q``: ``y_s = exp(-c_s psi)`` (61) and
    ``J_s = d y_s / d q = -c_s y_s grad psi`` (62), ``J_s`` of shape ``(n,)`` (the row)."""
    psi, grad = objective.value_and_gradient(q, J)
    y_s = float(np.exp(-c_s * psi))  # (61)
    J_s = -c_s * y_s * grad  # (62)
    return y_s, J_s, psi, grad
