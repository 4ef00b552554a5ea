"""The field's task-space controllers, as Drake systems with the AFL's ports and a nominal model.

Each peer is given a *nominal* ``MultibodyPlant`` (the arm's file as shipped: the controller
side's plant of :func:`safl.models.assembly.controller_side.build_controller_side`, which never
holds the plant-only faults) and reads ``M``, ``C q̇``, ``g``, ``J``, ``J̇ q̇`` from it at the
measured state. Ports (by name, as :class:`~safl.systems.control.controller.TaskSpaceController`):
inputs ``estimated_state`` (``[q; v]``), ``desired_trajectory`` (``[x_d; ẋ_d; ẍ_d]``); outputs
``actuation``, ``task_error``, ``r``, ``task_position``, ``estimates``, ``squared_norms``,
``sigma_min``. All coordinates are the laws' (a pose task: ``[p; L ε]``, ``J = diag(I, L I) J``,
:mod:`safl.systems.tasks.pose`); ``e = x_d − x``, ``ė = ẋ_d − ẋ``.

:class:`OperationalSpaceController` -- Khatib (1987), as robosuite's ``OperationalSpaceController``
runs it (``robosuite/controllers/osc.py``, ``opspace_matrices``), with the feedforward
``ẍ_d − J̇ q̇`` of the full law:

.. math::

    \\Lambda = (J M^{-1} J^T)^{-1}, \\quad
    \\tau = J^T \\Lambda (\\ddot x_d + K_p e + K_d \\dot e - \\dot J \\dot q) + C(q,\\dot q)\\dot q + g(q) + D \\dot q
    + N^T M (k_n (q_0 - q) - d_n \\dot q), \\quad N = I - \\bar J J,\\ \\bar J = M^{-1} J^T \\Lambda.

:class:`CartesianImpedanceController` -- franka_ros's ``cartesian_impedance_example_controller``:
no inertial feedforward; the nominal Coriolis term and nominal gravity (the robot's own
compensation uses its model, not the truth):

.. math::

    \\tau = J^T (K e + D \\dot e) + C(q,\\dot q)\\dot q + g(q)
    + (I - J^T \\bar J^T) (k_n (q_0 - q) - 2 \\sqrt{k_n} \\dot q).

:class:`SlotineLiController` -- Slotine & Li (1987), "On the adaptive control of robot
manipulators", in task space: ``q̇_r = J⁺ (ẋ_d + α e) + (I − J⁺ J) k_0 (q_0 − q)``,
``s = q̇ − q̇_r``,

.. math::

    \\tau = Y(q, \\dot q, \\dot q_r, \\ddot q_r)\\, \\hat\\theta - K_D s, \\qquad
    \\dot{\\hat\\theta} = -\\Gamma Y^T s,

with ``Y`` the polarization regressor of :mod:`safl.systems.control.regressor` (links, rotor
inertia, viscous damping), ``θ̂(0)`` the nominal model's parameters and ``q̈_r = d q̇_r / dt``
by a central difference along the motion (``q ± h q̇``, the desired signals ``± h`` their
derivatives, ``h = 1e-6`` s).

Every peer inverts ``J`` where the laws do: ``J⁻¹``/``J⁺`` guarded by ``min_sigma_J``, or with
``dls_epsilon > 0`` the damped least squares ``Jᵀ (J Jᵀ + λ² I)⁻¹``
(:func:`~safl.systems.control.laws.damped_right_inverse`; OSC: ``Λ = (J M⁻¹ Jᵀ + λ² I)⁻¹``).
The ``r`` output is (9), ``J⁺ (ẋ_d + α e) − q̇``, for comparison with the AFL.
Gains: docs/peers.md (the published defaults, and a setting matched to the AFL's ``α``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.tree import MultibodyForces
from pydrake.systems.framework import BasicVector, Diagram, LeafSystem, ValueProducer
from safl.systems.control.feedback_gain import apply_gain, gain_problem, is_matrix
from safl.systems.control.laws import (
    check_singularity,
    damped_right_inverse,
    dls_lambda2,
    smallest_singular_value,
)
from safl.systems.control.ports import PORTS, TaskSpacePorts
from safl.systems.control.regressor import ArmRegressor
from safl.systems.tasks.kinematics import EndEffectorKinematics
from safl.systems.tasks.pose import quaternion_multiply

#: robosuite's OSC defaults (``osc.py``: ``kp=150``, ``damping_ratio=1``, null-space ``kp=10``)
ROBOSUITE_OSC_KP = 150.0
ROBOSUITE_NULLSPACE_KP = 10.0
#: franka_ros's cartesian_impedance_example_controller (translational 200 N/m, rotational
#: 10 N m/rad, damping 2 sqrt(K), null-space stiffness 20)
FRANKA_TRANSLATIONAL_STIFFNESS = 200.0
FRANKA_ROTATIONAL_STIFFNESS = 10.0
FRANKA_NULLSPACE_STIFFNESS = 20.0
#: Slotine-Li: adaptation gain (Gamma = gamma I), posture gain k_0 [1/s] of the null space
SLOTINE_LI_GAMMA = 0.5
SLOTINE_LI_POSTURE_GAIN = 1.0
#: time step of the central difference of q_dot_r [s]
QDDOT_R_STEP_S = 1e-6


@dataclass
class PeerSolution:
    """One evaluation of a peer: torque ``tau`` (n) [N m], ``e`` (m), ``r`` (n), ``x`` (m),
    ``sigma_min``, and the estimates' rate ``theta_dot`` (Slotine–Li; else size 0)."""

    tau: np.ndarray
    e: np.ndarray
    r: np.ndarray
    x: np.ndarray
    sigma_min: float
    theta_dot: np.ndarray


class PeerController(TaskSpacePorts, LeafSystem):
    """Base of the peers: the AFL's ports, one cache entry ``control_solution``, the nominal
    dynamics. A subclass implements :meth:`law`.

    Args:
        kinematics: the task kinematics on the nominal plant; the driven joints must be all of
            its velocities.
        alpha: the AFL's ``α`` (m,) [1/s], for the reported ``r`` (and Slotine–Li's ``q̇_r``).
        posture: ``q_0`` (n) [rad] of the null-space posture terms (redundant arms).
        min_sigma_J: the singularity guard on ``σ_min(J)`` (as the laws).
        dls: ``(dls_epsilon, dls_lambda_max)``: the damped least squares (0 = off).
        initial_estimates: the default continuous state (Slotine–Li's ``θ̂(0)``; empty: none).
    """

    def __init__(
        self,
        kinematics: EndEffectorKinematics,
        alpha,
        posture=None,
        min_sigma_J=1e-2,
        dls=(0.0, 0.0),
        initial_estimates=(),
    ):
        LeafSystem.__init__(self)
        plant = kinematics.plant
        n, m = kinematics.num_joints, kinematics.num_task
        name = type(self).__name__
        if n < m:
            raise ValueError(f"{name}: needs n >= m driven joints, got m = {m} task coordinates and n = {n} joints")
        if n != plant.num_velocities():
            raise ValueError(
                f"{name}: the driven joints ({n}) must be all of the plant's {plant.num_velocities()} velocities"
            )
        alpha = np.asarray(alpha, dtype=float)
        if alpha.shape != (m,) or not np.all(np.isfinite(alpha)) or np.any(alpha <= 0):
            raise ValueError(f"alpha: need {m} positive entries, got {alpha}")
        self.kinematics = kinematics
        self.plant = plant
        self.num_joints, self.num_task = n, m
        self.alpha = alpha
        self.posture = np.zeros(n) if posture is None else np.asarray(posture, float).reshape(n)
        self.min_sigma = float(min_sigma_J)
        self.dls = (float(dls[0]), float(dls[1]))
        self._x0 = np.asarray(initial_estimates, float).reshape(-1).copy()
        self.num_estimates = self._x0.size
        self._state_port = self.DeclareVectorInputPort("estimated_state", kinematics.num_plant_states)
        self._desired_port = self.DeclareVectorInputPort("desired_trajectory", kinematics.desired_size)
        if self.num_estimates:
            self.DeclareContinuousState(BasicVector(self._x0), 0, 0, self.num_estimates)
        self._cache = self.DeclareCacheEntry(
            "control_solution",
            ValueProducer(allocate=lambda: AbstractValue.Make(None), calc=self._calc),
            {self.all_sources_ticket()},
        )
        sol = self._sol
        self._actuation_port = self.DeclareVectorOutputPort("actuation", n, lambda c, o: o.SetFromVector(sol(c).tau))
        self._error_port = self.DeclareVectorOutputPort("task_error", m, lambda c, o: o.SetFromVector(sol(c).e))
        self._r_port = self.DeclareVectorOutputPort("r", n, lambda c, o: o.SetFromVector(sol(c).r))
        self._x_port = self.DeclareVectorOutputPort("task_position", m, lambda c, o: o.SetFromVector(sol(c).x))
        self._estimates_port = self.DeclareVectorOutputPort(
            "estimates",
            self.num_estimates,
            lambda c, o: (
                o.SetFromVector(c.get_continuous_state_vector().CopyToVector()) if self.num_estimates else None
            ),
        )
        self._norms_port = self.DeclareVectorOutputPort(
            "squared_norms", 2, lambda c, o: o.SetFromVector([sol(c).e @ sol(c).e, sol(c).tau @ sol(c).tau])
        )
        self._sigma_port = self.DeclareVectorOutputPort("sigma_min", 1, lambda c, o: o.SetAtIndex(0, sol(c).sigma_min))

    # ------------------------------------------------------------ the interface of the adaptive controllers
    def initial_estimates(self) -> np.ndarray:
        """The default estimates (size :attr:`num_estimates`; the same for every seed)."""
        return self._x0.copy()

    def estimates_for_seed(self, seed: int) -> np.ndarray:
        """The estimates a run with ``seed`` starts from: :meth:`initial_estimates` (no random draw)."""
        return self._x0.copy()

    def write_estimates(self, context, theta: np.ndarray) -> None:
        """Sets the estimates in this controller's ``context``."""
        context.SetContinuousState(theta)

    def estimate_bounds(self):
        """No projection box: ``None``."""
        return None

    # ------------------------------------------------------------ shared math
    def _sol(self, context) -> PeerSolution:
        return self._cache.Eval(context)

    def _calc(self, context, value) -> None:
        theta = context.get_continuous_state_vector().CopyToVector() if self.num_estimates else np.zeros(0)
        value.set_value(
            self.torque(self._state_port.Eval(context), self._desired_port.Eval(context), theta, context.get_time())
        )

    def DoCalcTimeDerivatives(self, context, derivatives):  # noqa: N802 (Drake's name)
        derivatives.get_mutable_vector().SetFromVector(self._sol(context).theta_dot)

    def inverse(self, J: np.ndarray, time: float, q) -> tuple[np.ndarray, float, float]:
        """``(J⁻¹ or J⁺ or the damped Jᵀ (J Jᵀ + λ² I)⁻¹, σ_min(J), λ²)`` (the laws' rule)."""
        if self.dls[0] > 0:
            s = smallest_singular_value(J)
            lam2 = dls_lambda2(s, *self.dls)
        else:
            s, lam2 = check_singularity(J, self.min_sigma, time, q), 0.0
        return damped_right_inverse(J, lam2), s, lam2

    def dynamics(self, plant_state: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(M, C(q, q̇) q̇, g)`` of the nominal plant at ``[q; v]`` (``M`` with the reflected
        rotor inertia; ``g = −CalcGravityGeneralizedForces``, the torque that holds the arm)."""
        plant, ctx = self.plant, self.kinematics.scratch_context()
        plant.SetPositionsAndVelocities(ctx, plant_state)
        M = plant.CalcMassMatrix(ctx)
        return M, plant.CalcBiasTerm(ctx), -plant.CalcGravityGeneralizedForces(ctx)

    def nominal_bias(self, plant_state: np.ndarray) -> np.ndarray:
        """``h = C(q, q̇) q̇ + g(q) + D q̇`` of the nominal plant (Drake's inverse dynamics at zero
        acceleration with its force elements: gravity and the joints' viscous damping)."""
        plant, ctx = self.plant, self.kinematics.scratch_context()
        plant.SetPositionsAndVelocities(ctx, plant_state)
        forces = MultibodyForces(plant)
        plant.CalcForceElementsContribution(ctx, forces)
        return plant.CalcInverseDynamics(ctx, np.zeros(plant.num_velocities()), forces)

    def bias_acceleration(self, plant_state: np.ndarray) -> np.ndarray:
        """``J̇ q̇`` (m) in the laws' coordinates at ``[q; v]``."""
        ctx = self.kinematics.scratch_context()
        self.plant.SetPositionsAndVelocities(ctx, plant_state)
        return self.kinematics.task_bias_acceleration(ctx)

    def measure(self, plant_state: np.ndarray, desired: np.ndarray):
        """``(measurement, x_d, ẋ_d, ẍ_d)`` in the laws' coordinates."""
        kin, m = self.kinematics, self.num_task
        meas, d = kin.reduce(kin.measure(plant_state), np.asarray(desired, float))
        return meas, d[:m], d[m : 2 * m], d[2 * m :]

    def torque(self, plant_state, desired, theta=None, time: float = 0.0) -> PeerSolution:
        """The law at one plant state and desired vector (also used by the tests)."""
        plant_state = np.asarray(plant_state, float)
        theta = np.zeros(0) if theta is None else np.asarray(theta, float)
        meas, x_d, xdot_d, xddot_d = self.measure(plant_state, desired)
        Jinv, s, lam2 = self.inverse(meas.J, time, meas.q)
        e = x_d - meas.x
        edot = xdot_d - meas.xdot
        tau, theta_dot = self.law(plant_state, meas, e, edot, x_d, xdot_d, xddot_d, Jinv, lam2, theta, desired)
        r = Jinv @ (xdot_d + self.alpha * e) - meas.v  # (9), reported
        return PeerSolution(tau=tau, e=e, r=r, x=np.array(meas.x), sigma_min=s, theta_dot=theta_dot)

    def law(self, plant_state, meas, e, edot, x_d, xdot_d, xddot_d, Jinv, lam2, theta, desired):  # pragma: no cover
        """``(tau, theta_dot)``; implemented by each peer."""
        raise NotImplementedError


def _gain_vector(value, m: int, name: str) -> np.ndarray:
    k = np.broadcast_to(np.asarray(value, dtype=float), (m,)).copy() if np.ndim(value) < 2 else None
    if k is None or not np.all(np.isfinite(k)) or np.any(k < 0):
        raise ValueError(f"{name}: need {m} finite entries >= 0, got {value}")
    return k


class OperationalSpaceController(PeerController):
    """Operational-space control (module docstring), position or pose.

    Args:
        kinematics, alpha, posture, min_sigma_J, dls: as :class:`PeerController`.
        kp: ``K_p`` (scalar or (m,)) [1/s²]; kd: ``K_d`` [1/s], default ``2 sqrt(kp)`` (critical
            damping); kp_null: the null-space posture stiffness ``k_n`` [1/s²] (``d_n = 2 sqrt(k_n)``).
        feedforward: include ``ẍ_d − J̇ q̇`` (``False``: robosuite's form, ``ẍ_d = 0``, no ``J̇ q̇``).
    """

    def __init__(
        self, kinematics, alpha, *, kp=ROBOSUITE_OSC_KP, kd=None, kp_null=ROBOSUITE_NULLSPACE_KP, feedforward=True, **kw
    ):
        super().__init__(kinematics, alpha, **kw)
        m = self.num_task
        self.kp = _gain_vector(kp, m, "kp")
        self.kd = 2.0 * np.sqrt(self.kp) if kd is None else _gain_vector(kd, m, "kd")
        self.kp_null = float(kp_null)
        self.feedforward = bool(feedforward)

    def task_inertia(self, M: np.ndarray, J: np.ndarray, lam2: float = 0.0) -> np.ndarray:
        """``Λ = (J M⁻¹ Jᵀ + λ² I)⁻¹`` (m × m) [kg, kg m²]."""
        JMinvJt = J @ np.linalg.solve(M, J.T)  # J M⁻¹ Jᵀ
        return np.linalg.inv(JMinvJt + lam2 * np.eye(J.shape[0]))

    def law(self, plant_state, meas, e, edot, x_d, xdot_d, xddot_d, Jinv, lam2, theta, desired):
        M, _, _ = self.dynamics(plant_state)
        h = self.nominal_bias(plant_state)
        J = meas.J
        Lam = self.task_inertia(M, J, lam2)  # OSC: Λ = (J M⁻¹ Jᵀ)⁻¹
        a = self.kp * e + self.kd * edot
        if self.feedforward:
            a = a + xddot_d - self.bias_acceleration(plant_state)  # ẍ_d − J̇ q̇
        tau = J.T @ (Lam @ a) + h  # τ = Jᵀ Λ a + C q̇ + g + D q̇
        if self.num_joints > self.num_task:
            Jbar = np.linalg.solve(M, J.T) @ Lam  # J̄ = M⁻¹ Jᵀ Λ
            N = np.eye(self.num_joints) - Jbar @ J  # N = I − J̄ J
            posture = M @ (self.kp_null * (self.posture - meas.q) - 2.0 * np.sqrt(self.kp_null) * meas.v)
            tau = tau + N.T @ posture  # + Nᵀ M (k_n (q_0 − q) − d_n q̇)
        return tau, np.zeros(0)


class CartesianImpedanceController(PeerController):
    """Cartesian impedance (franka_ros's example; module docstring), position or pose.

    Args:
        kinematics, alpha, posture, min_sigma_J, dls: as :class:`PeerController`.
        stiffness: ``K`` (m,) or (m, m) [N/m, N m/rad in the laws' coordinates]; damping: ``D``,
            default ``2 sqrt(K)`` entrywise (franka_ros); nullspace_stiffness: ``k_n`` [N m/rad].
    """

    def __init__(
        self, kinematics, alpha, *, stiffness, damping=None, nullspace_stiffness=FRANKA_NULLSPACE_STIFFNESS, **kw
    ):
        super().__init__(kinematics, alpha, **kw)
        m = self.num_task
        K = np.asarray(stiffness, float)
        K = np.diag(_gain_vector(K, m, "stiffness")) if K.ndim < 2 else K
        if K.shape != (m, m) or not np.all(np.isfinite(K)):
            raise ValueError(f"stiffness: need ({m}, {m}) finite entries, got shape {K.shape}")
        D = 2.0 * np.sqrt(np.clip(K, 0.0, None)) * np.eye(m) if damping is None else np.asarray(damping, float)
        D = np.diag(_gain_vector(D, m, "damping")) if D.ndim < 2 else D
        self.K, self.D = K, D
        self.nullspace_stiffness = float(nullspace_stiffness)

    def law(self, plant_state, meas, e, edot, x_d, xdot_d, xddot_d, Jinv, lam2, theta, desired):
        M, Cv, g = self.dynamics(plant_state)
        J = meas.J
        tau = J.T @ (self.K @ e + self.D @ edot) + Cv + g  # τ = Jᵀ (K e + D ė) + C q̇ + g
        if self.num_joints > self.num_task:
            MinvJt = np.linalg.solve(M, J.T)
            Lam = np.linalg.inv(J @ MinvJt + lam2 * np.eye(self.num_task))
            JbarT = Lam @ MinvJt.T  # J^{T#} = Λ J M⁻¹
            kn = self.nullspace_stiffness
            tau = tau + (np.eye(self.num_joints) - J.T @ JbarT) @ (
                kn * (self.posture - meas.q) - 2.0 * np.sqrt(kn) * meas.v
            )
        return tau, np.zeros(0)


def matched_impedance(kinematics, alpha, q0) -> tuple[np.ndarray, np.ndarray]:
    """The AFL-matched impedance ``(K, D) = (α² Λ(q_0), 2 α Λ(q_0))`` (``α`` per coordinate,
    ``Λ`` of the nominal model at rest at ``q_0``): task bandwidth ``α``, damping ratio 1 about
    ``q_0``."""
    plant = kinematics.plant
    ctx = plant.CreateDefaultContext()
    q_all = plant.GetPositions(ctx)
    q_all[kinematics.q_index] = q0
    plant.SetPositions(ctx, q_all)
    state = plant.GetPositionsAndVelocities(ctx)
    meas, _ = kinematics.reduce(kinematics.measure(state), np.zeros(kinematics.desired_size))
    M = plant.CalcMassMatrix(ctx)
    Lam = np.linalg.inv(meas.J @ np.linalg.solve(M, meas.J.T))
    a = np.sqrt(np.asarray(alpha, float))
    A2 = np.outer(a, a)  # α_i^(1/2) α_j^(1/2): α² Λ for equal α
    return A2 * A2 * Lam, 2.0 * A2 * Lam


class SlotineLiController(PeerController):
    """Slotine–Li adaptive control in task space (module docstring).

    Args:
        kinematics, alpha, posture, min_sigma_J, dls: as :class:`PeerController`.
        K_D: ``K_D`` (n,) [N m s/rad], or a full symmetric positive definite ``(n * n,)``
            (the AFL's ``K_r``, :mod:`~safl.systems.control.feedback_gain`); gamma: ``Γ = γ I``;
        posture_gain: ``k_0`` [1/s] of the null-space reference velocity.
    """

    def __init__(self, kinematics, alpha, *, K_D, gamma=SLOTINE_LI_GAMMA, posture_gain=SLOTINE_LI_POSTURE_GAIN, **kw):
        regressor = ArmRegressor(kinematics.plant)
        super().__init__(kinematics, alpha, initial_estimates=regressor.nominal_parameters(), **kw)
        self.regressor = regressor
        n = self.num_joints
        if is_matrix(K_D, n):
            problem = gain_problem(K_D, n)
            if problem:
                raise ValueError(f"K_D: {problem}")
            self.K_D = np.asarray(K_D, dtype=float).reshape(-1).copy()
        else:
            self.K_D = _gain_vector(K_D, n, "K_D")
        self.gamma = float(gamma)
        if not (np.isfinite(self.gamma) and self.gamma >= 0):
            raise ValueError(f"gamma: must be finite and >= 0, got {gamma}")
        self.posture_gain = float(posture_gain)

    def reference_velocity(self, q_all: np.ndarray, desired: np.ndarray, time: float = 0.0) -> np.ndarray:
        """``q̇_r = J⁺ (ẋ_d + α e) + (I − J⁺ J) k_0 (q_0 − q)`` at positions ``q_all`` (n)."""
        nq = self.plant.num_positions()
        state = np.concatenate([q_all, np.zeros(self.plant.num_velocities())])
        meas, x_d, xdot_d, _ = self.measure(state, desired)
        Jinv, _, _ = self.inverse(meas.J, time, meas.q)
        qr = Jinv @ (xdot_d + self.alpha * (x_d - meas.x))
        if self.num_joints > self.num_task:
            nu = self.posture_gain * (self.posture - q_all[:nq][self.kinematics.q_index])
            qr = qr + nu - Jinv @ (meas.J @ nu)
        return qr

    def desired_rate(self, desired: np.ndarray) -> np.ndarray:
        """The time derivative of the parts of ``desired`` that ``q̇_r`` reads (``x_d``, ``ẋ_d``;
        a pose's quaternion by ``Q̇ = ½ [0; ω_d] ⊗ Q``); the ``ẍ_d`` block gets 0."""
        d = np.asarray(desired, float)
        rate = np.zeros_like(d)
        if self.kinematics.desired_size == 3 * self.num_task:  # position: [x_d; ẋ_d; ẍ_d]
            m = self.num_task
            rate[: 2 * m] = d[m:]
        else:  # pose: [p_d (3), Q_d (4), v_d (3), ω_d (3), a_d (3), α_d (3)]
            rate[:3] = d[7:10]
            rate[3:7] = 0.5 * quaternion_multiply(np.concatenate([[0.0], d[10:13]]), d[3:7])
            rate[7:13] = d[13:19]
        return rate

    def law(self, plant_state, meas, e, edot, x_d, xdot_d, xddot_d, Jinv, lam2, theta, desired):
        nq = self.plant.num_positions()
        q_all, v_all = plant_state[:nq], plant_state[nq:]
        desired = np.asarray(desired, float)
        h = QDDOT_R_STEP_S
        qr = self.reference_velocity(q_all, desired)
        drate = self.desired_rate(desired)

        def shifted(sign):
            d = desired + sign * h * drate
            if self.kinematics.desired_size != 3 * self.num_task:
                d[3:7] /= np.linalg.norm(d[3:7])
            return self.reference_velocity(q_all + sign * h * v_all, d)

        qddot_r = (shifted(1.0) - shifted(-1.0)) / (2.0 * h)  # q̈_r = d q̇_r / dt (central difference)
        s = v_all - qr  # s = q̇ − q̇_r
        Y = self.regressor.slotine_li(q_all, v_all, qr, qddot_r)
        tau = Y @ theta - apply_gain(self.K_D, s)  # τ = Y θ̂ − K_D s
        theta_dot = -self.gamma * (Y.T @ s)  # θ̂̇ = −Γ Yᵀ s
        return tau, theta_dot


# ============================================================== registry builders
def _posture(kin, options) -> np.ndarray:
    """``q_0`` of the null-space terms: ``options.posture`` (the run's initial joint positions),
    else the plant's default positions of the driven joints."""
    posture = getattr(options, "posture", None)
    if posture is not None:
        return np.asarray(posture, float)
    plant = kin.plant
    return plant.GetPositions(plant.CreateDefaultContext())[kin.q_index]


def _common(config, kin, options) -> dict:
    return dict(
        posture=_posture(kin, options),
        min_sigma_J=config.min_sigma_J,
        dls=(config.dls_epsilon, config.dls_lambda_max),
    )


def build_osc(config, kin, options) -> OperationalSpaceController:
    """``CONTROLLERS["osc"]``: robosuite's defaults ``kp = 150``, critical damping, null-space ``kp = 10``."""
    return OperationalSpaceController(kin, config.alpha, kp=ROBOSUITE_OSC_KP, **_common(config, kin, options))


def build_osc_matched(config, kin, options) -> OperationalSpaceController:
    """``CONTROLLERS["osc-matched"]``: ``K_p = α²``, ``K_d = 2 α`` (the AFL's task bandwidth, damping ratio 1)."""
    a = np.asarray(config.alpha, float)
    return OperationalSpaceController(kin, a, kp=a * a, kd=2.0 * a, **_common(config, kin, options))


def _franka_stiffness(kin) -> np.ndarray:
    m = kin.num_task
    if m == 6:  # pose: [p; L ε]: K_rot / L² in the laws' coordinates is K_rot in N m/rad
        L = kin.characteristic_length
        return np.array([FRANKA_TRANSLATIONAL_STIFFNESS] * 3 + [FRANKA_ROTATIONAL_STIFFNESS / (L * L)] * 3)
    return np.full(m, FRANKA_TRANSLATIONAL_STIFFNESS)


def build_impedance(config, kin, options) -> CartesianImpedanceController:
    """``CONTROLLERS["impedance"]``: franka_ros's example, 200 N/m, 10 N m/rad, ``D = 2 sqrt(K)``, null space 20."""
    return CartesianImpedanceController(
        kin, config.alpha, stiffness=_franka_stiffness(kin), **_common(config, kin, options)
    )


def build_impedance_matched(config, kin, options) -> CartesianImpedanceController:
    """``CONTROLLERS["impedance-matched"]``: ``K = α² Λ(q_0)``, ``D = 2 α Λ(q_0)`` (:func:`matched_impedance`)."""
    common = _common(config, kin, options)
    K, D = matched_impedance(kin, config.alpha, common["posture"])
    return CartesianImpedanceController(kin, config.alpha, stiffness=K, damping=D, **common)


def build_slotine_li(config, kin, options) -> SlotineLiController:
    """``CONTROLLERS["slotine-li"]``: ``α`` and ``K_D = K_r`` of the AFL, ``Γ = 0.5 I``, ``θ̂(0)`` nominal."""
    return SlotineLiController(kin, config.alpha, K_D=config.K_r, **_common(config, kin, options))


# ============================================================== Drake's DiffIK + InverseDynamicsController
#: the step of the differential-IK integrator and of the desired joint state's derivatives [s]
DIFFIK_TIME_STEP_S = 1e-3
#: the IDC's integral gain ``ki`` [N m/(rad s)] (scaled by ``M`` inside the IDC, as ``kp``, ``kd``):
#: Drake's ManipulationStation runs its iiwa's IDC with ``ki = 1``
IDC_KI = 1.0


class _TaskMonitor(PeerController):
    """The AFL's outputs of a controller whose torque comes from elsewhere: ``tau`` (input) is
    passed through to ``actuation``; ``e``, ``r``, ``x``, ``σ_min`` as every peer."""

    def __init__(self, kinematics, alpha, **kw):
        super().__init__(kinematics, alpha, **kw)
        self._tau_port = self.DeclareVectorInputPort("tau", self.num_joints)

    def _calc(self, context, value) -> None:
        sol = self.torque(self._state_port.Eval(context), self._desired_port.Eval(context), None, context.get_time())
        sol.tau = np.array(self._tau_port.Eval(context), float)
        value.set_value(sol)

    def law(self, plant_state, meas, e, edot, x_d, xdot_d, xddot_d, Jinv, lam2, theta, desired):
        return np.zeros(self.num_joints), np.zeros(0)


class _DesiredHandPose(LeafSystem):
    """``desired_trajectory`` -> ``X_WE`` desired (abstract ``RigidTransform``) for Drake's
    differential IK: the desired task point ``P`` moved back to ``E`` by ``p_EP``; on a position
    task the orientation is the measured one (its velocity flags are off)."""

    def __init__(self, kinematics):
        LeafSystem.__init__(self)
        from pydrake.math import RigidTransform

        self._kin = kinematics
        self._pose = kinematics.desired_size != 3 * kinematics.num_task
        self._state = self.DeclareVectorInputPort("estimated_state", kinematics.num_plant_states)
        self._desired = self.DeclareVectorInputPort("desired_trajectory", kinematics.desired_size)
        self.DeclareAbstractOutputPort("X_WE_desired", lambda: AbstractValue.Make(RigidTransform()), self._calc)

    def _calc(self, context, output) -> None:
        from pydrake.common.eigen_geometry import Quaternion
        from pydrake.math import RigidTransform, RotationMatrix

        kin, d = self._kin, np.asarray(self._desired.Eval(context), float)
        if self._pose:
            R = RotationMatrix(Quaternion(d[3:7] / np.linalg.norm(d[3:7])))
        else:
            plant, ctx = kin.plant, kin.scratch_context()
            plant.SetPositionsAndVelocities(ctx, self._state.Eval(context))
            R = plant.CalcRelativeTransform(ctx, plant.world_frame(), kin.frame_E).rotation()
            p_axes = plant.CalcPointsPositions(ctx, kin.frame_E, kin.p_EP, plant.world_frame())[:, 0]
            p_axes[list(kin.task_axes)] = d[: kin.num_task]
            d = p_axes
        p_WP = d[:3]
        p_WE = p_WP - R.matrix() @ np.asarray(kin.p_EP, float).reshape(3)  # X_WE = X_WP X_PE
        output.set_value(RigidTransform(R, p_WE))


class DiffIkIdcController(TaskSpacePorts, Diagram):
    """Drake's own pair, as a Drake user wires it: ``DifferentialInverseKinematicsIntegrator``
    (the desired hand pose -> joint positions, step ``time_step``) feeding
    ``InverseDynamicsController`` (``τ = M(q)(q̈_d + k_p (q_d − q) + k_d (q̇_d − q̇) + k_i ∫(q_d − q)) +
    C q̇ + g + D q̇`` on the nominal plant) through a ``StateInterpolatorWithDiscreteDerivative``
    (``[q_d; q̇_d]``) and a ``DiscreteDerivative`` (``q̈_d``). The integrator starts from the
    measured state (its ``robot_state`` input). On a position task only the translational
    velocity is asked of the IK (``end_effector_velocity_flag``). The AFL's other outputs come
    from :class:`_TaskMonitor`.

    Args:
        kinematics: the task kinematics on the nominal plant.
        alpha: the AFL's ``α`` (m,); ``k_p = ᾱ²``, ``k_d = 2 ᾱ`` (``ᾱ`` the mean), ``k_i`` = ``ki``.
        posture: the nominal joint position of the IK's joint centering (redundant arms; gain 1 /s).
        ki: the IDC's integral gain (default :data:`IDC_KI`); time_step: the IK's step [s].
    """

    def __init__(self, kinematics, alpha, *, posture=None, ki=IDC_KI, time_step=DIFFIK_TIME_STEP_S, **kw):
        Diagram.__init__(self)
        from pydrake.multibody.inverse_kinematics import (
            DifferentialInverseKinematicsIntegrator,
            DifferentialInverseKinematicsParameters,
        )
        from pydrake.systems.controllers import InverseDynamicsController
        from pydrake.systems.framework import DiagramBuilder
        from pydrake.systems.primitives import (
            Demultiplexer,
            DiscreteDerivative,
            StateInterpolatorWithDiscreteDerivative,
        )

        plant = kinematics.plant
        nq, nv = plant.num_positions(), plant.num_velocities()
        b = DiagramBuilder()
        monitor = b.AddNamedSystem("task_monitor", _TaskMonitor(kinematics, alpha, posture=posture, **kw))
        for name in ("kinematics", "num_joints", "num_task", "num_estimates", "alpha"):
            setattr(self, name, getattr(monitor, name))
        a = float(np.mean(alpha))
        self.kp, self.kd, self.ki, self.time_step = a * a, 2.0 * a, float(ki), float(time_step)
        params = DifferentialInverseKinematicsParameters(nq, nv)
        if kinematics.desired_size == 3 * kinematics.num_task:  # position task: no angular velocity asked
            params.set_end_effector_velocity_flag([False, False, False, True, True, True])
        if monitor.num_joints > monitor.num_task:
            params.set_nominal_joint_position(monitor.posture)
            params.set_joint_centering_gain(np.eye(nv))
        hand = b.AddNamedSystem("desired_hand_pose", _DesiredHandPose(kinematics))
        ik = b.AddNamedSystem(
            "diff_ik",
            DifferentialInverseKinematicsIntegrator(plant, kinematics.frame_E, self.time_step, params),
        )
        interp = b.AddNamedSystem(
            "desired_state",
            StateInterpolatorWithDiscreteDerivative(nq, self.time_step, suppress_initial_transient=True),
        )
        demux = b.AddNamedSystem("split_desired_state", Demultiplexer([nq, nv]))
        accel = b.AddNamedSystem(
            "desired_acceleration", DiscreteDerivative(nv, self.time_step, suppress_initial_transient=True)
        )
        idc = b.AddNamedSystem(
            "idc",
            InverseDynamicsController(plant, np.full(nq, self.kp), np.full(nq, self.ki), np.full(nv, self.kd), True),
        )
        b.Connect(hand.get_output_port(), ik.GetInputPort("X_AE_desired"))
        b.Connect(ik.GetOutputPort("joint_positions"), interp.get_input_port())
        b.Connect(interp.get_output_port(), demux.get_input_port())
        b.Connect(demux.get_output_port(1), accel.get_input_port())
        b.Connect(interp.get_output_port(), idc.get_input_port_desired_state())
        b.Connect(accel.get_output_port(), idc.get_input_port_desired_acceleration())
        b.Connect(idc.get_output_port_control(), monitor.GetInputPort("tau"))
        state = b.ExportInput(idc.get_input_port_estimated_state(), "estimated_state")
        b.ConnectInput(state, ik.GetInputPort("robot_state"))
        b.ConnectInput(state, hand.GetInputPort("estimated_state"))
        b.ConnectInput(state, monitor.get_input_port_estimated_state())
        desired = b.ExportInput(monitor.get_input_port_desired_trajectory(), "desired_trajectory")
        b.ConnectInput(desired, hand.GetInputPort("desired_trajectory"))
        for _, name, is_input in PORTS:
            if not is_input:
                b.ExportOutput(monitor.GetOutputPort(name), name)
        b.BuildInto(self)
        self._keep_port_handles_by_name()
        self.monitor = monitor

    def initial_estimates(self) -> np.ndarray:
        """No estimates."""
        return np.zeros(0)

    def estimate_bounds(self):
        """No projection box."""
        return None


def build_diffik_idc(config, kin, options) -> DiffIkIdcController:
    """``CONTROLLERS["diffik-idc"]``: Drake's DiffIK integrator (1 ms) + IDC, ``k_p = ᾱ²``,
    ``k_d = 2 ᾱ``, ``k_i = 1``."""
    return DiffIkIdcController(kin, config.alpha, **_common(config, kin, options))
