r"""The pose task: position and orientation of a task frame, in the form the laws take.

Task frame ``T``: origin at point ``P`` fixed in the end-effector frame ``E`` (``p_EP``, the
tool offset), orientation that of ``E``. Measured: ``p = p_WP`` [m], the unit quaternion
``Q = Q_WE`` (``[w, x, y, z]``, Drake's order), the spatial velocity ``[v; omega]`` of ``T``
in the world (``v`` [m/s], ``omega`` [rad/s]) and the geometric Jacobian
``J = [J_v; J_omega]`` (``6 x n``) with ``[v; omega] = J qdot``.

Desired (the ``desired_trajectory`` port of a pose task, 19 entries)::

    [p_d (3), Q_d (4, w x y z); v_d (3), omega_d (3); a_d (3), alpha_d (3)]

(world frame; ``omega_d``, ``alpha_d`` are the desired angular velocity and acceleration).

Orientation error (unit quaternions, ``\otimes`` the Hamilton product, ``\bar Q`` the
conjugate):

.. math::  Q_e = (\eta_e, \epsilon_e) = \pm\, Q_d \otimes \bar Q,
           \qquad \text{sign chosen so that } \eta_e \ge 0,

the quaternion of ``R_e = R_d R^T``; its angle is ``2 atan2(|eps_e|, |eta_e|)``.

The reduction. With the characteristic length ``L`` [m] and ``S = diag(I_3, L I_3)`` the
laws see the 6-D task coordinates

.. math::  x = [p;\ -L\epsilon_e],\quad x_d = [p_d;\ 0],\quad
           \dot x = [v;\ L\omega],\quad \dot x_d = [v_d;\ L\omega_d],\quad
           \ddot x_d = [a_d;\ L\alpha_d],\quad J_x = S J,

so that ``e = x_d - x = [p_d - p; L eps_e]`` and every law of the package, written for
``e = x_d - x`` and ``r = J^{-1}(xdot_d + alpha e) - qdot``, is the pose law: ``J_x r =
S(nu_d - nu) + alpha e``. (``xdot`` is not the time derivative of ``x``: the orientation
error's rate is ``eps_e' = 1/2 (eta_e I - S(eps_e)) (omega_d - R_e omega)``; the proof needs
only ``d/dt [2 L^2 (1 - eta_e)] = L^2 eps_e^T (omega_d - omega)``, docs/pose.md.)
``sigma_min(J_x)`` is the singularity measure of ``diag(I, L I) J`` (metres and radians not
mixed), and ``J_x^T e = J_v^T e_p + L^2 J_omega^T eps_e``.

Any scalar type: ``float`` or object arrays of ``AutoDiffXd`` (the sign choice reads the
value of ``eta_e``).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from safl.systems.tasks.kinematics import EndEffectorKinematics, TaskMeasurement, _pack_chain

#: size of a pose task (position and orientation coordinates of the laws)
POSE_TASK_SIZE = 6
#: size of a pose task's ``desired_trajectory`` port: [p (3), Q (4); v (3), w (3); a (3), alpha (3)]
POSE_DESIRED_SIZE = 19
#: default characteristic length L [m] of the pose task
DEFAULT_CHARACTERISTIC_LENGTH_M = 1.0


def _value(s) -> float:
    v = getattr(s, "value", None)
    return float(v()) if v is not None else float(s)


def quaternion_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a (x) b`` of quaternions ``[w, x, y, z]`` (any scalar type)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def quaternion_conjugate(q: np.ndarray) -> np.ndarray:
    """``[w, -x, -y, -z]``."""
    return np.array([q[0], -q[1], -q[2], -q[3]])


def orientation_error(Q_d: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, object]:
    """``(eps_e (3,), eta_e)`` of ``Q_e = +-Q_d (x) conj(Q)`` with ``eta_e >= 0`` (any scalar type;
    ``Q_d`` is normalized here, ``Q`` is a measured unit quaternion)."""
    Q_d = np.asarray(Q_d)
    Q_d = Q_d / np.sqrt(Q_d @ Q_d)
    Q_e = quaternion_multiply(Q_d, quaternion_conjugate(np.asarray(Q)))
    if _value(Q_e[0]) < 0.0:
        Q_e = -Q_e
    return Q_e[1:], Q_e[0]


def orientation_error_angle(eps_norm) -> np.ndarray:
    """Rotation angle [rad] of an error quaternion with ``eta >= 0`` from ``|eps_e|``:
    ``2 asin(|eps_e|)`` = ``2 atan2(|eps_e|, |eta_e|)`` (vectorized, ``float``)."""
    return 2.0 * np.arcsin(np.clip(np.asarray(eps_norm, dtype=float), 0.0, 1.0))


def rotation_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Unit quaternion ``[w, x, y, z]`` with ``w >= 0`` of a rotation matrix (``float``)."""
    from pydrake.math import RotationMatrix

    q = RotationMatrix(np.asarray(R, dtype=float)).ToQuaternion().wxyz()
    return q if q[0] >= 0 else -q


def quaternion_to_rotation(q: Sequence[float]) -> np.ndarray:
    """Rotation matrix of a (normalized here) quaternion ``[w, x, y, z]`` (``float``)."""
    from pydrake.common.eigen_geometry import Quaternion
    from pydrake.math import RotationMatrix

    q = np.asarray(q, dtype=float)
    return RotationMatrix(Quaternion(q / np.linalg.norm(q))).matrix()


class PoseKinematics(EndEffectorKinematics):
    """The pose of the task frame (origin ``P`` at ``p_EP`` in ``E``, axes of ``E``) from a
    ``MultibodyPlant``: :meth:`measure` returns ``x = [p_WP (3); Q_WE (4)]``, ``xdot = [v; omega]``
    (6) and ``J = [J_v; J_omega]`` (``6 x n``, geometric); :meth:`reduce` turns a measurement and
    the 19-entry desired vector into the 6-D coordinates of the laws (module docstring).

    Args:
        plant, joints, frame_E, p_EP: as :class:`~safl.systems.tasks.kinematics.EndEffectorKinematics`.
        characteristic_length: ``L`` [m] > 0, the length that weighs orientation against
            position (default 1 m).
    """

    task = "pose"

    def __init__(
        self,
        plant,
        joints,
        frame_E,
        p_EP: Sequence[float] = (0.0, 0.0, 0.0),
        characteristic_length: float = DEFAULT_CHARACTERISTIC_LENGTH_M,
    ):
        super().__init__(plant, joints, frame_E, p_EP, (0, 1, 2))
        L = float(characteristic_length)
        if not (np.isfinite(L) and L > 0):
            raise ValueError(f"characteristic_length: must be a finite length > 0 m, got {characteristic_length}")
        self.characteristic_length = L
        self.num_task = POSE_TASK_SIZE
        self.desired_size = POSE_DESIRED_SIZE
        self._S = np.concatenate([np.ones(3), np.full(3, L)])
        self._pose_chain: tuple | None = None

    def to_autodiff(self) -> "PoseKinematics":
        """The same pose kinematics on ``plant.ToAutoDiffXd()`` (made once and kept)."""
        if not self._is_float:
            return self
        if self._autodiff is None:
            plant_ad = self.plant.ToAutoDiffXd()
            joints = [plant_ad.get_joint(j.index()) for j in self.joints]
            self._autodiff = PoseKinematics(
                plant_ad,
                joints,
                plant_ad.get_frame(self.frame_E.index()),
                self.p_EP.reshape(3),
                self.characteristic_length,
            )
        return self._autodiff

    def chain_arrays(self):
        """``None``: the position chain's kernels do not apply to the pose (its compiled route
        packs :meth:`pose_chain_arrays`)."""
        return None

    def pose_chain_arrays(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The packed pose chain ``(ci, cf)`` of :mod:`safl.systems.control.kernels.pose` (the
        compiled twin of :meth:`measure` and :meth:`reduce`): the position chain of
        :meth:`~safl.systems.tasks.kinematics.EndEffectorKinematics.chain_arrays` with ``m = 6``,
        ``cf`` extended by ``R_{M_n E}`` (row-major) and ``L``; ``None`` where the position
        chain does not apply. Read once from the plant, then kept."""
        if self._pose_chain is None:
            self._pose_chain = (self._pack_pose_chain(),)
        return self._pose_chain[0]

    def _pack_pose_chain(self):
        chain = _pack_chain(self)
        if chain is None:
            return None
        ci, cf = chain
        ci = ci.copy()
        ci[1] = POSE_TASK_SIZE
        n = int(ci[0])
        last = next(j for j in self.joints if j.position_start() == ci[3 + n - 1])  # the chain's tip joint
        R_ME = self.frame_E.CalcPose(self.plant.CreateDefaultContext(), last.frame_on_child()).rotation().matrix()
        return ci, np.ascontiguousarray(np.concatenate([cf, R_ME.reshape(-1), [self.characteristic_length]]))

    def measure(self, plant_state: np.ndarray) -> TaskMeasurement:
        """``x = [p (3); Q (4)]``, ``xdot = [v; omega]``, ``J = [J_v; J_omega]`` at ``[q; v]``."""
        plant = self.plant
        generic = np.asarray(plant_state).dtype == object or not self._is_float
        plant_state = np.asarray(plant_state) if generic else np.asarray(plant_state, dtype=float)
        ctx = self.scratch_context()
        plant.SetPositionsAndVelocities(ctx, plant_state)
        X_WE = plant.CalcRelativeTransform(ctx, self._world, self.frame_E)
        p_WP = X_WE.multiply(self.p_EP)[:, 0]
        Q = X_WE.rotation().ToQuaternion().wxyz()
        Jw_v = plant.CalcJacobianSpatialVelocity(
            ctx, JacobianWrtVariable.kV, self.frame_E, self.p_EP, self._world, self._world
        )  # rows [omega; v]
        J_all = np.vstack([Jw_v[3:], Jw_v[:3]])
        v_all = plant_state[self._nq :]
        return TaskMeasurement(
            q=plant_state[self.q_index],
            v=v_all[self.v_index],
            x=np.concatenate([p_WP, Q]),
            xdot=J_all @ v_all,
            J=J_all[:, self.v_index],
        )

    def reduce(self, meas: TaskMeasurement, desired: np.ndarray) -> tuple[TaskMeasurement, np.ndarray]:
        """``(measurement, desired)`` in the laws' 6-D coordinates (module docstring): ``x =
        [p; -L eps_e]``, ``xdot = [v; L omega]``, ``J = diag(I, L I) J``, desired ``[p_d; 0; v_d;
        L omega_d; a_d; L alpha_d]`` (18 entries)."""
        d = np.asarray(desired)
        L = self.characteristic_length
        eps, _ = orientation_error(d[3:7], meas.x[3:7])
        zeros = np.zeros(3, dtype=d.dtype)
        x = np.concatenate([meas.x[:3], -L * eps])
        xdot = np.concatenate([meas.xdot[:3], L * meas.xdot[3:]])
        J = self._S[:, None] * meas.J
        reduced = np.concatenate([d[:3], zeros, d[7:10], L * d[10:13], d[13:16], L * d[16:19]])
        return TaskMeasurement(q=meas.q, v=meas.v, x=x, xdot=xdot, J=J), reduced

    def task_bias_acceleration(self, context) -> np.ndarray:
        """``S Jdot qdot`` (6): the spatial bias acceleration ``[a_bias; L alpha_bias]`` of the task
        frame at the state in ``context`` (for computed torque)."""
        A = self.plant.CalcBiasSpatialAcceleration(
            context, JacobianWrtVariable.kV, self.frame_E, self.p_EP, self._world, self._world
        )
        return np.concatenate([A.translational(), self.characteristic_length * A.rotational()])


def pose_error_parts(e: np.ndarray, characteristic_length: float = DEFAULT_CHARACTERISTIC_LENGTH_M):
    """``(position error norm [m], orientation error angle [rad])`` per row of logged pose errors
    ``e = [e_p (3); L eps_e (3)]``, shape ``(N, 6)`` (``float``)."""
    e = np.atleast_2d(np.asarray(e, dtype=float))
    return np.linalg.norm(e[:, :3], axis=1), orientation_error_angle(
        np.linalg.norm(e[:, 3:6], axis=1) / characteristic_length
    )
