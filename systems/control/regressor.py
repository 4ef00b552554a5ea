"""The inertial-parameter regressor of a ``MultibodyPlant`` arm, for Slotine & Li's adaptive law.

The rigid-body torque of a tree is linear in the inertial parameters of its bodies. For body
``B`` (frame ``B``, origin ``Bo``), ``π_B = [m, h_x, h_y, h_z, I_xx, I_yy, I_zz, I_xy, I_xz, I_yz]``
(``h = m p_BoBcm`` [kg m], ``I`` the rotational inertia about ``Bo`` expressed in ``B`` [kg m²]).
With ``ω, ω̇`` the angular velocity and acceleration of ``B`` and ``a`` the acceleration of
``Bo`` minus gravity, all expressed in ``B``, the Newton–Euler wrench on ``B`` about ``Bo`` is

.. math::

    f = m a + \\dot\\omega \\times h + \\omega \\times (\\omega \\times h), \\qquad
    n = I \\dot\\omega + \\omega \\times (I \\omega) + h \\times a,

and the generalized force is ``τ = Σ_B J_Bᵀ [R_WB n; R_WB f]`` (``J_B``: the spatial-velocity
Jacobian of ``Bo``, rows ``[ω; v]`` in world). :meth:`ArmRegressor.links` returns the
``nv × 10 N_B`` matrix ``Y(q, v, a)`` with ``Y π = M_links(q) a + C(q, v) v + g(q)``, the regressor
Pinocchio's ``computeJointTorqueRegressor(q, v, a)`` computes. The kinematic quantities
(``J_B``, ``J̇_B v``, ``R_WB``) are Drake's own (``CalcJacobianSpatialVelocity``,
``CalcBiasSpatialAcceleration``), so the regressor needs no model other than the plant.

**Slotine–Li's term by polarization.** Slotine & Li (1987) need ``M q̈_r + C(q, q̇) q̇_r + g``
with the Christoffel ``C``, for which ``Ṁ − 2C`` is skew-symmetric. One call with
``(q, q̇_r, q̈_r)`` gives ``C(q, q̇_r) q̇_r`` instead. With ``c(v) = C(q, v) v``, quadratic in ``v``
and ``C(q, u) w = C(q, w) u`` (Christoffel symbols are symmetric in their last two indices),

.. math::

    C(q, \\dot q)\\, \\dot q_r = \\tfrac14 \\left[c(\\dot q + \\dot q_r) - c(\\dot q - \\dot q_r)\\right],

so (:meth:`ArmRegressor.slotine_li`)
``Y_SL = Y(q, 0, q̈_r) + ¼ [Y(q, q̇ + q̇_r, 0) − Y(q, q̇ − q̇_r, 0)]`` (the gravity columns cancel in
the difference), followed by the drive columns: ``diag(q̈_r)`` (reflected rotor inertia,
``ρ G²`` of each joint's actuator) and ``diag(q̇)`` (viscous joint damping). The nominal
parameters :meth:`ArmRegressor.nominal_parameters` reproduce the plant's inverse dynamics.
``tests/test_peers.py`` checks ``Y`` against Drake's ``M``, the Christoffel ``C`` of finite
differences of ``M`` and ``g``, with the naive one-call regressor as the negative control.
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.tree import BodyIndex, JacobianWrtVariable

#: inertial parameters per body: m, h (3), I about Bo (xx, yy, zz, xy, xz, yz)
PARAMETERS_PER_BODY = 10


def skew(w: np.ndarray) -> np.ndarray:
    """``[w]×`` (3 × 3): ``skew(w) @ u = w × u``."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def inertia_operator(w: np.ndarray) -> np.ndarray:
    """``L(w)`` (3 × 6) with ``I w = L(w) [I_xx, I_yy, I_zz, I_xy, I_xz, I_yz]``."""
    x, y, z = w
    return np.array([[x, 0.0, 0.0, y, z, 0.0], [0.0, y, 0.0, x, 0.0, z], [0.0, 0.0, z, 0.0, x, y]])


class ArmRegressor:
    """The regressor of the arm in ``plant`` (module docstring).

    Args:
        plant: a finalized ``float`` ``MultibodyPlant``; every body not welded to the world
            carries 10 parameters; the drive columns cover every velocity of the plant.
    """

    def __init__(self, plant):
        self.plant = plant
        welded = {b.index() for b in plant.GetBodiesWeldedTo(plant.world_body())}
        self.bodies = [plant.get_body(BodyIndex(k)) for k in range(plant.num_bodies()) if BodyIndex(k) not in welded]
        self.nv = plant.num_velocities()
        self.num_link_parameters = PARAMETERS_PER_BODY * len(self.bodies)
        self.num_parameters = self.num_link_parameters + 2 * self.nv
        self._world = plant.world_frame()
        self._g = np.asarray(plant.gravity_field().gravity_vector(), float)
        self._context = plant.CreateDefaultContext()

    def nominal_parameters(self, context=None) -> np.ndarray:
        """``θ`` of the plant's model: ``[π_B for each body; reflected rotor inertia (nv);
        joint damping (nv)]``; ``context`` (of :attr:`plant`): the parameters in it (default:
        the plant's defaults)."""
        plant = self.plant
        ctx = self._context if context is None else context
        parts = []
        for body in self.bodies:
            M = body.CalcSpatialInertiaInBodyFrame(ctx)
            m = M.get_mass()
            h = m * np.asarray(M.get_com(), float)
            I = M.CalcRotationalInertia().CopyToFullMatrix3()
            parts.append([m, *h, I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]])
        rotor = np.zeros(self.nv)
        damping = np.zeros(self.nv)
        for k in range(plant.num_actuators()):
            actuator = plant.get_joint_actuator(plant.GetJointActuatorIndices()[k])
            rotor[actuator.joint().velocity_start()] = actuator.default_reflected_inertia()
        for k in plant.GetJointIndices():
            joint = plant.get_joint(k)
            if joint.num_velocities() == 1:
                damping[joint.velocity_start()] = joint.default_damping_vector()[0]
        return np.concatenate([np.ravel(parts), rotor, damping])

    def _body_terms(self, q: np.ndarray, v: np.ndarray):
        """Per body ``(R_WB, J_B, J̇_B v)`` at ``(q, v)``."""
        plant, ctx = self.plant, self._context
        plant.SetPositions(ctx, q)
        plant.SetVelocities(ctx, v)
        out = []
        for body in self.bodies:
            F = body.body_frame()
            R = plant.EvalBodyPoseInWorld(ctx, body).rotation().matrix()
            J = plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, F, np.zeros(3), self._world, self._world)
            A = plant.CalcBiasSpatialAcceleration(ctx, JacobianWrtVariable.kV, F, np.zeros(3), self._world, self._world)
            out.append((R, J, np.concatenate([A.rotational(), A.translational()])))
        return out

    def links(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """``Y(q, v, a)`` (``nv × 10 N_B``): ``Y π = M_links a + C(q, v) v + g`` (no drive terms)."""
        q, v, a = (np.asarray(z, float) for z in (q, v, a))
        Y = np.zeros((self.nv, self.num_link_parameters))
        for k, (R, J, bias) in enumerate(self._body_terms(q, v)):
            V = J @ v  # [ω; v_Bo] in world
            A = J @ a + bias  # [ω̇; a_Bo] in world
            w, wd = R.T @ V[:3], R.T @ A[:3]
            acc = R.T @ (A[3:] - self._g)  # a_Bo - gravity, in B
            Yf = np.zeros((3, PARAMETERS_PER_BODY))
            Yn = np.zeros((3, PARAMETERS_PER_BODY))
            Yf[:, 0] = acc  # f = m a + ω̇ × h + ω × (ω × h)
            Yf[:, 1:4] = skew(wd) + skew(w) @ skew(w)
            Yn[:, 1:4] = -skew(acc)  # n = I ω̇ + ω × (I ω) + h × a
            Yn[:, 4:] = inertia_operator(wd) + skew(w) @ inertia_operator(w)
            Y[:, PARAMETERS_PER_BODY * k : PARAMETERS_PER_BODY * (k + 1)] = J.T @ np.vstack([R @ Yn, R @ Yf])
        return Y

    def slotine_li(self, q: np.ndarray, qdot: np.ndarray, qdot_r: np.ndarray, qddot_r: np.ndarray) -> np.ndarray:
        """``Y_SL`` (``nv × num_parameters``): ``Y_SL θ = M q̈_r + C(q, q̇) q̇_r + g + D q̇`` with
        the Christoffel ``C`` (polarization, module docstring) and ``M`` including the rotor
        inertia."""
        qdot, qdot_r, qddot_r = (np.asarray(z, float) for z in (qdot, qdot_r, qddot_r))
        zero = np.zeros(self.nv)
        Y = self.links(q, zero, qddot_r) + 0.25 * (
            self.links(q, qdot + qdot_r, zero) - self.links(q, qdot - qdot_r, zero)
        )  # M a + g + C(q, q̇) q̇_r
        return np.hstack([Y, np.diag(qddot_r), np.diag(qdot)])

    def naive(self, q: np.ndarray, qdot_r: np.ndarray, qddot_r: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """The one-call regressor ``Y(q, q̇_r, q̈_r)`` (``C(q, q̇_r) q̇_r``): the negative control
        of the tests, not used by any controller."""
        return np.hstack([self.links(q, qdot_r, qddot_r), np.diag(qddot_r), np.diag(qdot)])
