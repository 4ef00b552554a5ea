"""Uncertain-Jacobian extension (Section V): adaptive link lengths ``Phi_hat_J``.

The kinematic parameters of a planar serial chain of revolute joints (the link lengths
``Phi_J = [l_1, ..., l_s]``, ``s`` = number of joints) are unknown to the controller. It
measures ``q, qdot`` and, as Section V allows ("available via alternative sensing"), the
task position ``x`` and velocity ``xdot``; it never evaluates the plant's Jacobian.

Planar chain and regressor (Property 3, eq. (36)). With the task plane spanned by the
world axes ``(a, b) = task_axes`` and normal ``n = e_a x e_b``, joint ``k`` turns about
``s_k n`` (``s_k = +-1``, read from the joint axis). Link ``k`` runs from the axis of joint
``k`` to the axis of joint ``k + 1`` (the last one to the task point ``P``); its absolute
angle in the plane, measured from ``e_a`` towards ``e_b``, is

.. math::  \\theta_k(q) = \\theta_k^0 + \\sum_{j \\le k} s_j q_j ,
           \\qquad \\omega_k = \\dot\\theta_k = \\sum_{j \\le k} s_j \\dot q_j ,

so that ``xdot = sum_k l_k [-sin theta_k, cos theta_k]^T omega_k = W_J(q, qdot) Phi_J`` with
column ``k`` of ``W_J`` equal to ``[-sin theta_k, cos theta_k]^T omega_k``. For the 2-DOF
arm (``s = (1, 1)``, ``theta^0 = 0``) this is eq. (51). ``J_hat(q, Phi_hat_J)`` is the same
expression with the estimates: column ``j`` is ``s_j sum_{k >= j} l_hat_k [-sin theta_k,
cos theta_k]^T`` (so ``J_hat qdot = W_J Phi_hat_J``, eq. (38)).

The chain's structure (signs ``s_k``, zero-configuration angles ``theta_k^0``, base) is read
from the plant's joint frames and axes by :func:`planar_chain_from_plant`; the in-plane
distances between the joint axes (the true ``Phi_J``) are *not* kept.

The law (:class:`UncertainJacobianLaw`):

- ``r = J_hat^{-1}(xdot_d + alpha e) - qdot``  (37)
- the torque term ``J_hat^T e`` (``J_e = J_hat``), eq. (42)
- ``Phi_hat_J_dot = Proj(-Gamma_J W_J^T e)``  (43), with ``Gamma_J`` an ``s x s``
  diagonal (docs/paper-corrections.md §3) and the smooth box projection of ``projection.py``.

Sign of (43): from (37), ``edot = J_hat r - alpha e - J_tilde qdot`` (docs/paper-corrections.md §1: the
text prints ``-J_hat r``), and ``J_tilde qdot = W_J Phi_tilde_J`` (39). In ``V_2`` (45) the
term ``-e^T W_J Phi_tilde_J`` cancels against ``Phi_tilde_J^T Gamma_J^{-1} Phi_tilde_J_dot =
-Phi_tilde_J^T Gamma_J^{-1} Phi_hat_J_dot`` exactly when ``Phi_hat_J_dot = -Gamma_J W_J^T e``.

Invertibility margin. The box ``[l_min, l_max]`` (``l_min > 0``) keeps every estimate
positive. For two links ``det J_hat = s_1 s_2 l_hat_1 l_hat_2 sin(theta_2 - theta_1)``, so with
positive estimates ``J_hat`` is singular *only* where the true ``J`` is (the configuration
itself is at a singularity, ``sin(theta_2 - theta_1) = 0``: arm stretched or folded); the
estimator cannot cause a singularity. Parameter projection cannot keep a configuration away
from its singularities, so the law enforces ``sigma_min(J_hat) >= min_sigma_J_hat`` at every
evaluation and raises :class:`~safl.systems.tasks.kinematics.SingularConfigurationError` (naming
``t``, ``q``, ``Phi_hat_J`` and the bound) when it is violated: a clear error, never a NaN
from the solve. :func:`sigma_min_lower_bound` gives the guaranteed margin over the box at a
given elbow angle.

Numbers for the frozen scenario (box ``[0.1, 1.0]`` m, ``min_sigma_J_hat = 0.01``): along
trajectory (50) the elbow stays in ``q_2 in [1.49, 2.40]`` rad, where ``sigma_min(J_hat) >=
0.049`` for *every* ``Phi_hat_J`` in the box (grid over the box), five times the guard, so
the guard cannot trip there whatever the estimates do. It trips only near the stretched or
folded arm: at ``Phi_hat_J = (0.5, 0.5)`` m for ``|sin q_2| < ~0.045``; somewhere in the box
for ``|sin q_2| < ~0.22``.
"""

from __future__ import annotations

import dataclasses as dc
from typing import Optional, Sequence

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, Joint
from safl.systems.control.config import AflConfig, KinematicAdaptationConfig, validate_kinematic_adaptation
from safl.systems.control.laws import LawOutput, TaskLawBase, smallest_singular_value
from safl.systems.control.projection import BoxBounds, project
from safl.systems.tasks.chain_structure import check_serial_path
from safl.systems.tasks.kinematics import SingularConfigurationError, TaskMeasurement


# --------------------------------------------------------------------------- planar chain
@dc.dataclass(frozen=True)
class PlanarChain:
    """Structure of a planar serial chain of revolute joints with parallel axes.

    Attributes:
        signs: ``s_k = +-1``, joint ``k`` turns about ``s_k n`` (``n = e_a x e_b``), shape ``(s,)``.
        theta0: absolute angle of link ``k`` in the task plane at ``q = 0`` [rad], shape ``(s,)``.
        base: task-plane position of the first joint's axis [m], shape ``(2,)``.
        task_axes: the world axes ``(a, b)`` spanning the task plane.
    """

    signs: np.ndarray
    theta0: np.ndarray
    base: np.ndarray
    task_axes: tuple

    @property
    def num_joints(self) -> int:
        """Number of driven joints (one link length per joint for the planar chain)."""
        return len(self.signs)

    @property
    def num_links(self) -> int:
        """Number of links ``s`` (= joints = unknown link lengths)."""
        return len(self.signs)

    def angles(self, q: np.ndarray) -> np.ndarray:
        """Absolute link angles ``theta_k(q)`` [rad], shape ``(s,)``."""
        return self.theta0 + np.cumsum(self.signs * q)

    def regressor(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """``W_J(q, qdot)`` with ``J qdot = W_J Phi_J`` (36), shape ``(2, s)`` [rad/s]."""
        th = self.angles(q)
        om = np.cumsum(self.signs * qdot)
        return np.vstack([-np.sin(th) * om, np.cos(th) * om])  # (36), (51)

    def jacobian(self, q: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """``J(q; phi)`` for link lengths ``phi`` (``J_hat`` for ``phi = Phi_hat_J``), shape ``(2, s)``."""
        th = self.angles(q)
        cols = np.vstack([-np.sin(th), np.cos(th)]) * phi
        tail = np.cumsum(cols[:, ::-1], axis=1)[:, ::-1]  # sum over k >= j
        return tail * self.signs  # (38): J_hat qdot = W_J Phi_hat_J

    def forward_kinematics(self, q: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """Task-plane position of the tip for link lengths ``phi`` [m], shape ``(2,)``."""
        th = self.angles(q)
        return self.base + np.array([np.sum(phi * np.cos(th)), np.sum(phi * np.sin(th))])


def planar_chain_from_plant(
    plant: MultibodyPlant,
    joints: Sequence[Joint],
    frame_E: Frame,
    p_EP: Sequence[float] = (0.0, 0.0, 0.0),
    task_axes: Sequence[int] = (0, 2),
    *,
    parallel_tol: float = 1e-9,
    min_link: float = 1e-9,
) -> PlanarChain:
    """Reads the planar-chain structure (:class:`PlanarChain`) of ``joints`` from ``plant``.

    Only the signs of the joint axes, the link directions at ``q = 0`` and the base are kept;
    the in-plane link lengths (the unknown ``Phi_J``) are discarded.

    Raises:
        ValueError: not two task axes; a joint that is not revolute (e.g. prismatic); the
            driven joints are not exactly the movable joints on the path world -> ``frame_E``
            in base-to-tip order (a non-serial chain or an undriven DOF in it); a joint axis
            not parallel to the task-plane normal (not planar); a link of zero length in
            the plane.
    """
    if not isinstance(plant, MultibodyPlant) or not plant.is_finalized():
        raise ValueError("plant: need a finalized MultibodyPlant")
    axes = tuple(int(a) for a in task_axes)
    if len(axes) != 2 or len(set(axes)) != 2 or any(a not in (0, 1, 2) for a in axes):
        raise ValueError(
            f"task_axes: a planar chain needs two distinct world axes spanning its plane, got {list(task_axes)}"
        )
    joints = list(joints)
    for j in joints:
        if j.type_name() != "revolute":
            raise ValueError(
                f"joints: '{j.name()}' is a {j.type_name()} joint; the uncertain-Jacobian law needs "
                f"a planar serial chain of revolute joints"
            )
    check_serial_path(plant, joints, frame_E)
    ctx = plant.CreateDefaultContext()
    for j in joints:
        j.set_angle(ctx, 0.0)
    e = np.eye(3)
    normal = np.cross(e[axes[0]], e[axes[1]])
    signs = []
    points = []
    for j in joints:
        R_WF = j.frame_on_parent().CalcPoseInWorld(ctx).rotation().matrix()
        a_W = R_WF @ np.asarray(j.revolute_axis(), dtype=float)
        a_W = a_W / np.linalg.norm(a_W)
        c = float(a_W @ normal)
        if abs(c) < 1.0 - parallel_tol:
            raise ValueError(
                f"joints: axis of '{j.name()}' is {np.round(a_W, 6).tolist()} in world, not parallel "
                f"to the task-plane normal {normal.tolist()}: not a planar chain in world axes "
                f"{list(axes)}"
            )
        signs.append(1.0 if c > 0 else -1.0)
        points.append(j.frame_on_child().CalcPoseInWorld(ctx).translation())
    X_WE = frame_E.CalcPoseInWorld(ctx)
    points.append(X_WE.multiply(np.asarray(p_EP, dtype=float).reshape(3)))
    P = np.array(points)[:, list(axes)]
    d = np.diff(P, axis=0)
    theta0 = np.arctan2(d[:, 1], d[:, 0])
    short = np.where(np.hypot(d[:, 0], d[:, 1]) < min_link)[0]
    if short.size:
        raise ValueError(
            f"joints: link {int(short[0]) + 1} of the chain has zero length in the task plane "
            f"(consecutive axes coincide)"
        )
    return PlanarChain(signs=np.array(signs), theta0=theta0, base=P[0].copy(), task_axes=axes)


def sigma_min_lower_bound(q2_rel: float, l_min: float, l_max: float) -> float:
    """Guaranteed ``min sigma_min(J_hat)`` over the box ``[l_min, l_max]^2`` for a 2-link
    chain at relative link angle ``theta_2 - theta_1 = q2_rel``.

    Uses ``sigma_min = |det| / sigma_max`` with ``|det| = l_1 l_2 |sin q2_rel| >= l_min^2
    |sin q2_rel|`` and ``sigma_max <= ||J_hat||_F = sqrt(l_1^2 + l_2^2 + 2 l_1 l_2 cos q2_rel
    + l_2^2) <= sqrt(l_max^2 (3 + 2 |cos q2_rel|))``.
    """
    s = abs(np.sin(q2_rel))
    return float(l_min**2 * s / (l_max * np.sqrt(3.0 + 2.0 * abs(np.cos(q2_rel)))))


# --------------------------------------------------------------------------- the law
class UncertainJacobianLaw(TaskLawBase):
    """Uncertain-Jacobian law of Section V with state ``Phi_hat_J`` (``s`` link lengths).

    ``e = x_d - x`` (7) from the measured ``x``; ``r = J_hat^{-1}(xdot_d + alpha e) - qdot`` (37);
    ``J_e = J_hat`` in the torque (42); ``Phi_hat_J_dot = Proj(-Gamma_J W_J^T e)`` (43).

    Args:
        config: the controller gains (only ``alpha`` is used here).
        chain: the chain's structure, a ``PlanarChain`` or a ``serial_chain.SerialChain`` (no offsets).
        kinematic: ``Gamma_J``, initial estimates, box, margin.
        num_task: number of task coordinates ``m`` (must equal ``s``: ``J_hat`` is inverted).

    Raises:
        ValueError: non-square ``J_hat`` (``s != m``), bad ``alpha`` or ``kinematic`` fields.
    """

    def __init__(self, config: AflConfig, chain: PlanarChain, kinematic: KinematicAdaptationConfig, num_task: int = 2):
        s = chain.num_links
        n_joints = chain.num_joints
        if n_joints != num_task:
            raise ValueError(
                f"uncertain-Jacobian law: J_hat must be square: {num_task} task coordinates but "
                f"{n_joints} driven joints (a redundant chain needs the redundant controller)"
            )
        alpha = np.asarray(config.alpha, dtype=float)
        if alpha.shape != (num_task,) or not np.all(np.isfinite(alpha)) or np.any(alpha <= 0):
            raise ValueError(f"alpha: expected {num_task} positive diagonal entries, got {config.alpha}")
        validate_kinematic_adaptation(kinematic, s)
        self.alpha = alpha
        self.chain = chain
        self.kinematic = kinematic
        self.num_states = s
        self.Gamma_J = np.asarray(kinematic.Gamma_J, dtype=float)
        self.min_sigma = float(kinematic.min_sigma_J_hat)
        self._bounds = BoxBounds.make(kinematic.l_min, kinematic.l_max, kinematic.layer, s, "kinematic_adaptation")
        self._phi0 = np.asarray(kinematic.l_hat0, dtype=float).copy()
        self.parameter_names = tuple(f"alpha[{i}]" for i in range(num_task)) + tuple(f"Gamma_J[{k}]" for k in range(s))

    def default_parameters(self) -> np.ndarray:
        """``[alpha (m), Gamma_J (s)]`` (the context's numeric parameters of this law)."""
        return np.concatenate([self.alpha, self.Gamma_J])

    def initial_state(self) -> np.ndarray:
        """``Phi_hat_J(0) = l_hat0`` [m], shape ``(s,)``."""
        return self._phi0.copy()

    def bounds(self) -> Optional[BoxBounds]:
        """The projection box ``[l_min, l_max]`` of every link-length estimate."""
        return self._bounds

    def raw_update(self, W_J: np.ndarray, e: np.ndarray, Gamma_J: np.ndarray | None = None) -> np.ndarray:
        """Unprojected right-hand side of (43), ``-Gamma_J W_J^T e``, shape ``(s,)``
        (``Gamma_J``: the diagonal to use; default the configured one)."""
        G = self.Gamma_J if Gamma_J is None else Gamma_J
        return -G * (W_J.T @ e)  # (43)

    def estimated_jacobian(self, q: np.ndarray, phi_hat: np.ndarray) -> np.ndarray:
        """``J_hat(q, Phi_hat_J)``, shape ``(2, s)``."""
        return self.chain.jacobian(q, phi_hat)

    def evaluate(
        self, meas: TaskMeasurement, x_d: np.ndarray, xdot_d: np.ndarray, theta: np.ndarray, time: float, params=None
    ) -> LawOutput:
        """(7), (37), (42), (43) at one evaluation (class docstring). Raises
        :class:`~safl.systems.tasks.kinematics.SingularConfigurationError` when ``sigma_min(J_hat) <
        min_sigma_J_hat``."""
        phi_hat = theta
        m = len(self.alpha)
        alpha, Gamma_J = (self.alpha, self.Gamma_J) if params is None else (params[:m], params[m:])
        if not np.all(np.isfinite(phi_hat)):
            raise RuntimeError(f"uncertain-Jacobian law: non-finite Phi_hat_J = {phi_hat} at t = {time:.6g} s")
        q, qdot = meas.q, meas.v  # meas.J (the plant's true Jacobian) is never read here
        J_hat = self.chain.jacobian(q, phi_hat)  # J_hat(q, Phi_hat_J)
        s = smallest_singular_value(J_hat)
        if not s >= self.min_sigma:
            raise SingularConfigurationError(
                f"sigma_min(J_hat) = {s:.3g} fell below min_sigma_J_hat = {self.min_sigma:g} at t = {time:.6g} s, "
                f"q = {np.array2string(np.asarray(q), precision=4)} rad, Phi_hat_J = "
                f"{np.array2string(phi_hat, precision=4)} m (the configuration is near a kinematic singularity; "
                f"the estimates are kept >= l_min = {self.kinematic.l_min:g} m by the projection)"
            )
        e = x_d - meas.x  # (7), x measured
        r = np.linalg.solve(J_hat, xdot_d + alpha * e) - qdot  # (37)
        W_J = self.chain.regressor(q, qdot)  # (36), (51)
        phi_dot = project(phi_hat, self.raw_update(W_J, e, Gamma_J), self._bounds)  # Proj of (43)
        return LawOutput(e=e, r=r, J_e=J_hat, theta_dot=phi_dot, sigma_min=s)  # J_e = J_hat: (42)


#: why the uncertain-Jacobian law refuses a pose task (one line)
POSE_REFUSAL = (
    "law 'uncertain': not available on a pose task (robot.task: pose): its regressor (36) estimates the "
    "position rows of J from link lengths, and the orientation rows (joint axes only) would need a law of their own "
    "that the proof of Theorem 2 does not cover; use law 'known' or 'redundant' for the pose, or robot.task: position"
)


def make_uncertain_law(config: AflConfig, kin, options) -> UncertainJacobianLaw:
    """``LAWS["uncertain"]`` builder: the chain from the plant, the adaptation config
    ``options.kinematic_adaptation`` (:class:`~safl.systems.control.factory.ControllerOptions`;
    ``None``: the defaults, the paper's values)."""
    if kin.task == "pose":
        raise ValueError(POSE_REFUSAL)
    cfg = options.kinematic_adaptation
    if cfg is None:
        cfg = KinematicAdaptationConfig()
    if kin.num_task == 2:
        chain = planar_chain_from_plant(
            kin.plant, kin.joints, kin.frame_E, np.asarray(kin.p_EP).reshape(3), kin.task_axes
        )
    else:  # any serial chain; positive link lengths, so the box [l_min, l_max] applies (serial_chain.py)
        from safl.systems.tasks.serial_chain import serial_chain_from_plant

        chain = serial_chain_from_plant(
            kin.plant,
            kin.joints,
            kin.frame_E,
            np.asarray(kin.p_EP).reshape(3),
            kin.task_axes,
            parameterization="lengths",
        )
    return UncertainJacobianLaw(config, chain, cfg, kin.num_task)
