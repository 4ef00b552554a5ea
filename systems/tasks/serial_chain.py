"""Uncertain-Jacobian regressor of a general serial chain of revolute and prismatic joints.

The chain's *structure* (joint types, joint axes, the orientations of the frames between
joints, the base) is read from the plant; the *constant link offset vectors* are the
unknowns ``Phi_J`` of Section V.

Kinematics. Driven joint ``k`` (``k = 1..n``, base to tip) connects its frame ``F_k``
(fixed in the parent body) to its frame ``M_k`` (fixed in the child body): a rotation by
``q_k`` about the unit axis ``a_k`` (revolute) or a translation ``q_k a_k`` (prismatic).
Between ``M_k`` and the next joint's ``F_{k+1}`` there is a constant pose (through any
welds) with rotation ``R_k^c = R_{M_k F_{k+1}}`` (structure, known) and translation ``p_k =
p_{M_k F_{k+1}}`` expressed in ``M_k`` (unknown); the last offset ``p_n = p_{M_n P}`` runs to the
task point ``P``. With ``R_k(q) = R_{W M_k}(q)`` and the base ``p_0 = p_{W F_1}`` (known, as
the planar chain's base),

.. math::  x_{WP}(q) = p_0 + \\sum_{k=1}^{n} R_k(q)\\, p_k
           + \\sum_{k\\ \\mathrm{prismatic}} q_k\\, R_{W F_k}(q)\\, a_k ,

linear (affine with prismatic joints) in the offsets. Each offset is ``p_k = B_k phi_k``
with a constant basis ``B_k``:

- ``parameterization="vectors"``: ``B_k = I_3``, ``Phi_J = [p_1; ...; p_n]`` (``3 n`` unknowns;
  entries are signed);
- ``parameterization="lengths"``: ``B_k = u_k``, the offset's unit direction in ``M_k``
  (structure), ``phi_k = |p_k|`` (DH-like link lengths, positive; offsets shorter than
  ``min_link`` are structural zeros and get no parameter). On a planar chain whose offsets
  lie in the plane this is exactly the planar regressor (51) of ``PlanarChain``.

Differentiating with ``d/dt R_k b = omega_k x (R_k b)``, ``omega_k = sum_{i <= k, revolute}
qdot_i R_{W F_i} a_i``:

.. math::  \\dot x = W_J(q, \\dot q)\\, \\Phi_J + J_0(q)\\, \\dot q , \\qquad
           W_J[:, (k, j)] = \\omega_k \\times (R_k B_k[:, j]) \\quad (36)

where ``J_0(q) = J(q; 0)`` is the Jacobian of the prismatic displacements ``q_k R_{W F_k} a_k``
(known: no offsets in them; zero for an all-revolute chain). ``J(q; phi)`` column ``j`` is
``(R_{W F_j} a_j) x (x_P - o_j)`` (revolute;
``x_P - o_j = sum_{k >= j} R_k p_k + sum_{i > j, prismatic} q_i R_{W F_i} a_i``) or
``R_{W F_j} a_j`` (prismatic), so ``(J(q; Phi_J) - J(q; Phi_hat_J)) qdot = W_J (Phi_J -
Phi_hat_J)``, which is all the adaptation (43) and its Lyapunov argument (39), (45) use.

The rows are the world axes ``task_axes``. The class offers the interface of
``PlanarChain`` (``num_links`` = the number of unknowns, ``regressor``, ``jacobian``,
``forward_kinematics``) so that ``UncertainJacobianLaw`` takes either.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, Joint
from safl.systems.tasks.chain_structure import serial_structure

#: unknowns of a serial chain: offset vectors (3 per link) or link lengths (1 per link)
PARAMETERIZATIONS = ("vectors", "lengths")


def _hat(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


@dataclass(frozen=True, eq=False)
class SerialChain:
    """Structure of a serial chain (no offsets; see the module docstring).

    Attributes:
        prismatic: ``True`` where joint ``k`` is prismatic, shape ``(n,)``.
        axes: joint axes ``a_k`` in ``F_k`` (= in ``M_k``), unit, shape ``(n, 3)``.
        R_WF1: orientation of the first joint's frame ``F_1`` in the world, ``(3, 3)``.
        R_c: constant rotations ``R_{M_k F_{k+1}}``, shape ``(n - 1, 3, 3)``.
        bases: per joint ``k``, the basis ``B_k`` of its offset, shape ``(3, d_k)`` (``d_k``
            is 3, 1 or 0).
        base: ``p_0 = p_{W F_1}`` restricted to ``task_axes`` [m], shape ``(m,)``.
        base_W: ``p_0`` in 3-D [m], shape ``(3,)``.
        task_axes: the world axes of the task coordinates.
        parameterization: ``"vectors"`` or ``"lengths"``.
    """

    prismatic: np.ndarray
    axes: np.ndarray
    R_WF1: np.ndarray
    R_c: np.ndarray
    bases: tuple
    base: np.ndarray
    base_W: np.ndarray
    task_axes: tuple
    parameterization: str

    def __post_init__(self):
        B = np.zeros((3 * self.num_joints, self.num_links))
        col = 0
        for k, Bk in enumerate(self.bases):
            B[3 * k : 3 * k + 3, col : col + Bk.shape[1]] = Bk
            col += Bk.shape[1]
        object.__setattr__(self, "_B", B)  # block-diagonal stack of the B_k, (3 n, p)
        object.__setattr__(self, "_rows", list(self.task_axes))
        object.__setattr__(self, "_memo", [(None, None)])  # [(key, frames)]: replaced whole, never in parts

    @property
    def num_joints(self) -> int:
        """Number of driven joints ``n``."""
        return len(self.prismatic)

    @property
    def num_links(self) -> int:
        """Number of unknowns ``p = dim Phi_J`` (the ``s`` of the law: ``Gamma_J`` is ``p x p``)."""
        return int(sum(Bk.shape[1] for Bk in self.bases))

    num_parameters = num_links

    def offsets(self, phi: np.ndarray) -> np.ndarray:
        """The offset vectors ``p_k = B_k phi_k`` [m], shape ``(n, 3)``."""
        return (self._B @ np.asarray(phi, dtype=float)).reshape(self.num_joints, 3)

    def _frames(self, q: np.ndarray):
        """``(R_k, R_{W F_k}, a_k^W)`` for all joints, shapes ``(n, 3, 3)``, ``(n, 3, 3)``, ``(n, 3)``
        (memoised on ``q``: the law evaluates the regressor and the Jacobian at the same ``q``;
        keyed by the value of ``q`` and replaced as one tuple, so two contexts or two threads
        can only miss, never read another ``q``'s frames)."""
        q = np.asarray(q, dtype=float)
        key = q.tobytes()
        memo_key, memo_frames = self._memo[0]
        if memo_key == key:
            return memo_frames
        n = self.num_joints
        R_M = np.empty((n, 3, 3))
        R_F = np.empty((n, 3, 3))
        R = self.R_WF1
        for k in range(n):
            if k > 0:
                R = R @ self.R_c[k - 1]
            R_F[k] = R
            if not self.prismatic[k]:
                K = _hat(self.axes[k])
                R = R @ (np.eye(3) + np.sin(q[k]) * K + (1.0 - np.cos(q[k])) * (K @ K))  # Rodrigues
            R_M[k] = R
        a_W = np.einsum("kij,kj->ki", R_F, self.axes)
        out = (R_M, R_F, a_W)
        self._memo[0] = (key, out)
        return out

    def position_W(self, q: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """``x_WP(q; phi)`` in 3-D [m], shape ``(3,)``."""
        q = np.asarray(q, dtype=float)
        R_M, _, a_W = self._frames(q)
        p = self.offsets(phi)
        x = self.base_W + np.einsum("kij,kj->i", R_M, p)
        return x + (q[self.prismatic, None] * a_W[self.prismatic]).sum(axis=0)

    def forward_kinematics(self, q: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """Task position of ``P`` for the offsets ``phi`` [m], shape ``(m,)``."""
        return self.position_W(q, phi)[self._rows]

    def regressor(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """``W_J(q, qdot)`` with ``xdot = W_J Phi_J + J_0 qdot`` (36), shape ``(m, p)`` [rad/s]."""
        R_M, _, a_W = self._frames(q)
        qdot = np.asarray(qdot, dtype=float)
        w = np.where(self.prismatic, 0.0, qdot)[:, None] * a_W
        omega = np.cumsum(w, axis=0)  # omega_k = sum_{i <= k} qdot_i a_i^W (revolute), (n, 3)
        cols = []
        for k, Bk in enumerate(self.bases):
            if Bk.shape[1]:
                cols.append(np.cross(omega[k], (R_M[k] @ Bk).T).T)  # omega_k x (R_k b)  (36)
        W = np.hstack(cols) if cols else np.zeros((3, 0))
        return W[self._rows]

    def jacobian(self, q: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """``J(q; phi)`` (``J_hat`` for ``phi = Phi_hat_J``), shape ``(m, n)`` [m/rad or -]."""
        q = np.asarray(q, dtype=float)
        R_M, _, a_W = self._frames(q)
        p = self.offsets(phi)
        terms = np.einsum("kij,kj->ki", R_M, p)  # R_k p_k
        terms[self.prismatic] += q[self.prismatic, None] * a_W[self.prismatic]
        # lever x_P - o_j of a revolute joint j: sum over k >= j of R_k p_k (+ q_k a_k, prismatic k > j)
        lever = np.cumsum(terms[::-1], axis=0)[::-1]
        J = np.where(self.prismatic[:, None], a_W, np.cross(a_W, lever)).T
        return J[self._rows]

    def known_jacobian(self, q: np.ndarray) -> np.ndarray:
        """``J_0(q) = J(q; 0)``, the Jacobian of the known prismatic displacements ``sum q_k R_{W F_k} a_k``,
        shape ``(m, n)`` (zero for an all-revolute chain)."""
        return self.jacobian(q, np.zeros(self.num_links))


def serial_chain_from_plant(
    plant: MultibodyPlant,
    joints: Sequence[Joint],
    frame_E: Frame,
    p_EP: Sequence[float] = (0.0, 0.0, 0.0),
    task_axes: Sequence[int] = (0, 1, 2),
    *,
    parameterization: str = "vectors",
    min_link: float = 1e-9,
) -> SerialChain:
    """Reads the structure (:class:`SerialChain`) of the chain ``joints`` from ``plant``.

    The offsets themselves (the unknown ``Phi_J``) are not kept; in the ``"lengths"``
    parameterization only their directions are.

    Raises:
        ValueError: ``parameterization`` not one of :data:`PARAMETERIZATIONS`; bad
            ``task_axes`` or ``p_EP``; a joint that is neither revolute nor prismatic; the
            driven joints are not exactly the movable joints on the path world -> ``frame_E``
            in base-to-tip order.
    """
    if parameterization not in PARAMETERIZATIONS:
        raise ValueError(f"parameterization: expected one of {list(PARAMETERIZATIONS)}, got {parameterization!r}")
    joints, axes, prismatic, R_WF1, p_WF1, R_c, offsets, axes_t = serial_structure(
        plant, joints, frame_E, p_EP, task_axes
    )
    if parameterization == "vectors":
        bases = tuple(np.eye(3) for _ in joints)
    else:
        norms = np.linalg.norm(offsets, axis=1)
        bases = tuple(
            (off / nrm).reshape(3, 1) if nrm >= min_link else np.zeros((3, 0)) for off, nrm in zip(offsets, norms)
        )
    return SerialChain(
        prismatic=prismatic,
        axes=axes,
        R_WF1=R_WF1,
        R_c=R_c,
        bases=bases,
        base=p_WF1[list(axes_t)].copy(),
        base_W=p_WF1.copy(),
        task_axes=axes_t,
        parameterization=parameterization,
    )


def true_offset_parameters(
    plant: MultibodyPlant,
    joints: Sequence[Joint],
    frame_E: Frame,
    p_EP: Sequence[float] = (0.0, 0.0, 0.0),
    *,
    parameterization: str = "vectors",
    min_link: float = 1e-9,
) -> np.ndarray:
    """The true ``Phi_J`` of the chain in ``plant`` (for tests and analysis; the controller
    never calls this), shape ``(p,)`` [m], in the order of :class:`SerialChain`."""
    if parameterization not in PARAMETERIZATIONS:
        raise ValueError(f"parameterization: expected one of {list(PARAMETERIZATIONS)}, got {parameterization!r}")
    offsets = serial_structure(plant, joints, frame_E, p_EP, (0, 1, 2))[6]
    if parameterization == "vectors":
        return offsets.reshape(-1).copy()
    norms = np.linalg.norm(offsets, axis=1)
    return norms[norms >= min_link].copy()
