"""Model facts of Section II taken from the plant itself: Property 1 (eq. (5)) and
Property 2 (eq. (6)).

Everything here reads the *plant* (the simulation's ``MultibodyPlant``), never the
controller. The analysis modules (:mod:`safl.analysis.bounds.error_dynamics`,
:mod:`safl.analysis.bounds.lyapunov`, :mod:`safl.analysis.bounds.uub`) get M, C, G, F, x, J and
``Jdot`` through :class:`PlantModel`.

Coriolis matrix (Property 2)
----------------------------
Drake gives ``C(q, qdot) qdot`` (``CalcBiasTerm``) but not the matrix. We build it from
the Christoffel symbols of the first kind,

.. math::  C_{ij} = \\sum_k \\tfrac12 \\big(\\partial_k M_{ij} + \\partial_j M_{ik}
           - \\partial_i M_{jk}\\big) \\dot q_k ,

with ``dM/dq`` from forward-mode autodiff of ``CalcMassMatrix`` on
``plant.ToAutoDiffXd()`` (exact to round-off, nothing hand-written). With this choice
``Mdot - 2C`` is skew-symmetric (6); both ``C qdot = CalcBiasTerm`` and the skew symmetry
are checked by :func:`check_property_2`.

Sign conventions: the paper's model is ``M qddot + C qdot + G + F qdot = tau`` (4). Drake's
``CalcGravityGeneralizedForces`` returns the generalized force *on* the system, so
``G = -CalcGravityGeneralizedForces``; ``F`` is the diagonal of the joints' viscous
damping. The reflected rotor inertia is part of ``CalcMassMatrix``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from safl.models.robots.model import ArmModel
from safl.models.robots.planar import make_planar_arm_plant
from safl.systems.tasks.kinematics import EndEffectorKinematics


def _ad_vector(values: np.ndarray, derivatives: np.ndarray) -> np.ndarray:
    """Object array of ``AutoDiffXd`` with ``values[i]`` and derivative row ``derivatives[i]``."""
    values = np.asarray(values, float)
    derivatives = np.asarray(derivatives, float).reshape(len(values), -1)
    return np.array([AutoDiffXd(float(v), d) for v, d in zip(values, derivatives)], dtype=object)


def ad_values(a) -> np.ndarray:
    """Values of an ``AutoDiffXd`` array (any shape)."""
    a = np.asarray(a, dtype=object)
    return np.vectorize(lambda z: z.value() if isinstance(z, AutoDiffXd) else float(z), otypes=[float])(a)


def ad_derivatives(a, num: int) -> np.ndarray:
    """Derivatives of an ``AutoDiffXd`` array, shape ``a.shape + (num,)`` (zeros where empty)."""
    a = np.asarray(a, dtype=object)
    out = np.zeros(a.shape + (num,))
    for idx in np.ndindex(a.shape):
        z = a[idx]
        if isinstance(z, AutoDiffXd):
            d = np.asarray(z.derivatives(), float)
            if d.size:
                out[idx][: d.size] = d
    return out


class PlantModel:
    """Dynamics and task kinematics of the analysed arm, read from a ``MultibodyPlant``.

    All vectors are in the order of ``arm.joints`` (the controller's joints); the plant's
    generalized coordinates must be exactly those joints (true for the safl arms: the
    locked joint of the 2-DOF variant is a weld).

    Args:
        plant: a finalized continuous ``MultibodyPlant``.
        arm: the loader's :class:`~safl.models.robots.model.ArmModel` for ``plant``.
    """

    def __init__(self, plant: MultibodyPlant, arm: ArmModel):
        if not plant.is_finalized():
            raise ValueError("plant: must be finalized")
        n = len(arm.joints)
        if plant.num_positions() != n or plant.num_velocities() != n:
            raise ValueError(
                f"plant: expected exactly the {n} driven joints as generalized coordinates, "
                f"got nq = {plant.num_positions()}, nv = {plant.num_velocities()}"
            )
        self.plant = plant
        self.arm = arm
        self.n = n
        self.m = len(arm.task_axes)
        self.task_axes = np.asarray(arm.task_axes, int)
        self.q_index = np.array([j.position_start() for j in arm.joints])
        self.v_index = np.array([j.velocity_start() for j in arm.joints])
        self.context = plant.CreateDefaultContext()
        self.plant_ad = plant.ToAutoDiffXd()
        self.context_ad = self.plant_ad.CreateDefaultContext()
        self.frame = arm.end_effector_frame
        self.frame_ad = self.plant_ad.get_frame(arm.end_effector_frame.index())
        self.p_EP = np.asarray(arm.p_EP, float).reshape(3, 1)
        self.F = np.diag([j.default_damping() for j in arm.joints])  # viscous friction of (4)
        self.lower_limits = np.array([j.position_lower_limits()[0] for j in arm.joints])
        self.upper_limits = np.array([j.position_upper_limits()[0] for j in arm.joints])

    @classmethod
    def from_variant(cls, variant: str = "2dof") -> "PlantModel":
        """A stand-alone plant of the given model variant (same URDF as the simulation)."""
        plant, arm = make_planar_arm_plant(variant)
        return cls(plant, arm)

    # ---------------------------------------------------------------- state helpers
    def _full(self, x_ordered, template):
        out = np.array(template, dtype=object if template.dtype == object else float)
        out[self.q_index] = x_ordered
        return out

    def _set(self, q, v=None):
        qq = np.zeros(self.n)
        qq[self.q_index] = q
        self.plant.SetPositions(self.context, qq)
        if v is not None:
            vv = np.zeros(self.n)
            vv[self.v_index] = v
            self.plant.SetVelocities(self.context, vv)

    def _set_ad(self, q_ad, v_ad=None):
        qq = np.empty(self.n, dtype=object)
        qq[self.q_index] = q_ad
        self.plant_ad.SetPositions(self.context_ad, qq)
        if v_ad is not None:
            vv = np.empty(self.n, dtype=object)
            vv[self.v_index] = v_ad
            self.plant_ad.SetVelocities(self.context_ad, vv)

    def _reorder(self, Mfull: np.ndarray) -> np.ndarray:
        return Mfull[np.ix_(self.v_index, self.v_index)]

    # ---------------------------------------------------------------- dynamics
    def mass_matrix(self, q) -> np.ndarray:
        """``M(q)``, shape ``(n, n)`` [kg m^2]."""
        self._set(q)
        return self._reorder(self.plant.CalcMassMatrix(self.context))

    def mass_matrix_partials(self, q) -> tuple[np.ndarray, np.ndarray]:
        """``M(q)`` and ``dM[:, :, k] = dM/dq_k`` (autodiff of the plant), shapes ``(n, n)``, ``(n, n, n)``."""
        q = np.asarray(q, float)
        self._set_ad(_ad_vector(q, np.eye(self.n)))
        Mad = self._reorder(self.plant_ad.CalcMassMatrix(self.context_ad))
        return ad_values(Mad), ad_derivatives(Mad, self.n)

    def coriolis_matrix(self, q, v) -> np.ndarray:
        """``C(q, qdot)`` from the Christoffel symbols of the first kind (Property 2)."""
        _, dM = self.mass_matrix_partials(q)
        return christoffel_coriolis(dM, np.asarray(v, float))

    def mass_matrix_dot(self, q, v) -> np.ndarray:
        """``Mdot = sum_k dM/dq_k qdot_k``."""
        _, dM = self.mass_matrix_partials(q)
        return dM @ np.asarray(v, float)

    def bias_term(self, q, v) -> np.ndarray:
        """Drake's ``CalcBiasTerm``: ``C(q, qdot) qdot`` [N m]."""
        self._set(q, v)
        return self.plant.CalcBiasTerm(self.context)[self.v_index]

    def gravity(self, q) -> np.ndarray:
        """The paper's ``G(q)`` (4), i.e. minus Drake's generalized gravity force [N m]."""
        self._set(q)
        return -self.plant.CalcGravityGeneralizedForces(self.context)[self.v_index]

    def friction(self, v) -> np.ndarray:
        """``F qdot`` [N m]."""
        return self.F @ np.asarray(v, float)

    # ---------------------------------------------------------------- kinematics
    def task_position(self, q) -> np.ndarray:
        """``x = f(q)``, the task coordinates of the end-effector point [m] (1)."""
        self._set(q)
        p = self.plant.CalcPointsPositions(self.context, self.frame, self.p_EP, self.plant.world_frame())[:, 0]
        return p[self.task_axes]

    def jacobian(self, q) -> np.ndarray:
        """``J(q) = dx/dq``, shape ``(m, n)`` [m/rad] (3)."""
        self._set(q)
        Jv = self.plant.CalcJacobianTranslationalVelocity(
            self.context,
            JacobianWrtVariable.kV,
            self.frame,
            self.p_EP,
            self.plant.world_frame(),
            self.plant.world_frame(),
        )
        return Jv[self.task_axes][:, self.v_index]

    def jacobian_and_dot(self, q, v) -> tuple[np.ndarray, np.ndarray]:
        """``J(q)`` and ``Jdot = sum_k dJ/dq_k qdot_k`` by forward-mode autodiff along ``qdot``."""
        q = np.asarray(q, float)
        v = np.asarray(v, float)
        self._set_ad(_ad_vector(q, v.reshape(-1, 1)))
        Jad = self.plant_ad.CalcJacobianTranslationalVelocity(
            self.context_ad,
            JacobianWrtVariable.kV,
            self.frame_ad,
            self.p_EP,
            self.plant_ad.world_frame(),
            self.plant_ad.world_frame(),
        )
        Jad = Jad[self.task_axes][:, self.v_index]
        return ad_values(Jad), ad_derivatives(Jad, 1)[..., 0]

    def jacobian_dot_times_v(self, q, v) -> np.ndarray:
        """Drake's ``CalcBiasTranslationalAcceleration``: ``Jdot qdot`` [m/s^2] (an oracle for
        :meth:`jacobian_and_dot`)."""
        self._set(q, v)
        a = self.plant.CalcBiasTranslationalAcceleration(
            self.context,
            JacobianWrtVariable.kV,
            self.frame,
            self.p_EP,
            self.plant.world_frame(),
            self.plant.world_frame(),
        )[:, 0]
        return a[self.task_axes]

    def inverse_kinematics(self, x_target, q_guess, tol: float = 1e-13, max_iter: int = 50) -> np.ndarray:
        """Newton (square J) / minimum-norm Gauss-Newton (redundant) solution of ``f(q) = x``
        from ``q_guess`` (stays on the guess's elbow branch for small steps)."""
        q = np.array(q_guess, float)
        for _ in range(max_iter):
            dx = np.asarray(x_target, float) - self.task_position(q)
            if np.linalg.norm(dx) < tol:
                return q
            q = q + np.linalg.pinv(self.jacobian(q)) @ dx
        raise ValueError(f"inverse_kinematics: no convergence to x = {x_target} from q = {q_guess}")

    # ---------------------------------------------------------------- autodiff pieces
    def ad_mass_and_kinematics(self, q_ad):
        """``M(q)``, ``x(q)``, ``J(q)`` as ``AutoDiffXd`` arrays for an autodiff ``q``."""
        self._set_ad(q_ad)
        M = self._reorder(self.plant_ad.CalcMassMatrix(self.context_ad))
        W = self.plant_ad.world_frame()
        p = self.plant_ad.CalcPointsPositions(self.context_ad, self.frame_ad, self.p_EP, W)[:, 0]
        Jv = self.plant_ad.CalcJacobianTranslationalVelocity(
            self.context_ad, JacobianWrtVariable.kV, self.frame_ad, self.p_EP, W, W
        )
        return M, p[self.task_axes], Jv[self.task_axes][:, self.v_index]


def christoffel_coriolis(dM: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``C_ij = sum_k 0.5 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) v_k`` for ``dM[i, j, k] = dM_ij/dq_k``."""
    term1 = np.einsum("ijk,k->ij", dM, v)  # dM_ij/dq_k v_k
    term2 = np.einsum("ikj,k->ij", dM, v)  # dM_ik/dq_j v_k
    term3 = np.einsum("jki,k->ij", dM, v)  # dM_jk/dq_i v_k
    return 0.5 * (term1 + term2 - term3)


# ====================================================================== Property 1
@dataclass
class InertiaBounds:
    """Property 1 (5): ``m1 |eta|^2 <= eta^T M(q) eta <= m2 |eta|^2`` on the joint box.

    Attributes:
        m1, m2: the reported bounds, sampled extremes widened by ``margin``.
        lambda_min_sampled, lambda_max_sampled: extremes of eig(M) over the grid.
        margin: the Lipschitz margin of :func:`inertia_bounds`.
        lipschitz: the largest sampled ``||dM/dq_k||_2``.
        lower, upper: the joint box sampled [rad] (the URDF's position limits).
        points_per_axis, num_samples: the grid.
    """

    m1: float
    m2: float
    lambda_min_sampled: float
    lambda_max_sampled: float
    margin: float
    lipschitz: float
    lower: np.ndarray
    upper: np.ndarray
    points_per_axis: int
    num_samples: int

    def as_dict(self) -> dict:
        """The bounds and how they were sampled, as a JSON-ready dict."""
        return {
            "m1": self.m1,
            "m2": self.m2,
            "lambda_min_sampled": self.lambda_min_sampled,
            "lambda_max_sampled": self.lambda_max_sampled,
            "margin": self.margin,
            "lipschitz_dM": self.lipschitz,
            "joint_box_lower": self.lower.tolist(),
            "joint_box_upper": self.upper.tolist(),
            "points_per_axis": self.points_per_axis,
            "num_samples": self.num_samples,
        }


def inertia_bounds(
    model: PlantModel, points_per_axis: int | None = None, probe_samples: int = 50, seed: int = 0
) -> InertiaBounds:
    """Samples ``M(q)`` on a regular grid of the joint box (URDF limits) and returns
    Property 1's ``m1``, ``m2`` with a Lipschitz margin.

    First ``probe_samples`` random configurations find the coordinates ``M`` depends on
    (``dM/dq_k`` is exactly zero by autodiff for the others, e.g. the first joint of a
    planar arm); those axes get ``points_per_axis`` grid points, the others 3. The margin is
    ``1.25 * sum_k L_k h_k / 2`` with ``L_k`` the largest sampled ``||dM/dq_k||_2`` and
    ``h_k`` the grid spacing: a point of the box is within ``h_k / 2`` of a node in every
    coordinate and ``|lambda(M(q)) - lambda(M(q'))| <= ||M(q) - M(q')||_2``; ``L_k`` is
    sampled (autodiff) on a coarser grid of up to 21 points per axis and the factor 1.25
    covers what that sampling misses. Default: 81 points per axis for n = 2, 201 for n = 3.
    """
    n = model.n
    if points_per_axis is None:
        points_per_axis = 81 if n <= 2 else 201
    if points_per_axis < 2:
        raise ValueError(f"points_per_axis: need >= 2, got {points_per_axis}")
    lo, hi = model.lower_limits, model.upper_limits
    rng = np.random.default_rng(seed)
    depends = np.zeros(n, bool)
    for _ in range(probe_samples):
        _, dM = model.mass_matrix_partials(rng.uniform(lo, hi))
        depends |= np.max(np.abs(dM), axis=(0, 1)) > 0.0
    counts = np.where(depends, points_per_axis, 3)
    axes = [np.linspace(lo[i], hi[i], counts[i]) for i in range(n)]
    h = (hi - lo) / (counts - 1)
    grid = np.array(np.meshgrid(*axes, indexing="ij")).reshape(n, -1).T
    Ms = np.array([model.mass_matrix(q) for q in grid])  # the plant's M on the fine grid
    ev = np.linalg.eigvalsh(0.5 * (Ms + np.transpose(Ms, (0, 2, 1))))
    lam_min, lam_max = float(ev[:, 0].min()), float(ev[:, -1].max())
    count = len(grid)
    # Lipschitz constants from autodiff partials on a coarser grid of the same box
    coarse = [np.linspace(lo[i], hi[i], min(counts[i], 21)) for i in range(n)]
    L = np.zeros(n)
    for q in np.array(np.meshgrid(*coarse, indexing="ij")).reshape(n, -1).T:
        _, dM = model.mass_matrix_partials(q)
        L = np.maximum(L, [np.linalg.norm(dM[:, :, k], 2) for k in range(n)])
    margin = float(1.25 * np.sum(L * h) / 2.0)
    return InertiaBounds(
        m1=float(lam_min - margin),
        m2=float(lam_max + margin),
        lambda_min_sampled=float(lam_min),
        lambda_max_sampled=float(lam_max),
        margin=margin,
        lipschitz=float(np.max(L)),
        lower=lo.copy(),
        upper=hi.copy(),
        points_per_axis=points_per_axis,
        num_samples=count,
    )


# ====================================================================== Property 2
@dataclass
class Property2Check:
    """Result of :func:`check_property_2` over random states.

    ``bias_error``: max over samples of ``|C qdot - CalcBiasTerm|_inf / (|CalcBiasTerm|_inf + tiny)``
    (relative); ``bias_abs_error`` the absolute max [N m]; ``skew_error``: max of
    ``|S + S^T|_max / |S|_max`` for ``S = Mdot - 2C``; ``symmetry_error``: ``|M - M^T|``.
    """

    num_samples: int
    bias_error: float
    bias_abs_error: float
    skew_error: float
    symmetry_error: float
    samples: list = field(default_factory=list, repr=False)

    def as_dict(self) -> dict:
        """The check's figures as a JSON-ready dict."""
        return {
            "num_samples": self.num_samples,
            "bias_rel_error": self.bias_error,
            "bias_abs_error": self.bias_abs_error,
            "skew_rel_error": self.skew_error,
            "mass_symmetry_error": self.symmetry_error,
        }


def check_property_2(model: PlantModel, num_samples: int = 50, seed: int = 0, v_scale: float = 3.0) -> Property2Check:
    """``C qdot`` vs Drake's ``CalcBiasTerm`` and skew symmetry of ``Mdot - 2C`` at random
    states (``q`` uniform in the joint box, ``qdot`` uniform in ``[-v_scale, v_scale]``)."""
    rng = np.random.default_rng(seed)
    bias_rel = bias_abs = skew = sym = 0.0
    for _ in range(num_samples):
        q = rng.uniform(model.lower_limits, model.upper_limits)
        v = rng.uniform(-v_scale, v_scale, model.n)
        M, dM = model.mass_matrix_partials(q)
        C = christoffel_coriolis(dM, v)
        b = model.bias_term(q, v)
        err = np.max(np.abs(C @ v - b))
        bias_abs = max(bias_abs, float(err))
        bias_rel = max(bias_rel, float(err / (np.max(np.abs(b)) + 1e-300)))
        S = dM @ v - 2.0 * C
        skew = max(skew, float(np.max(np.abs(S + S.T)) / (np.max(np.abs(S)) + 1e-300)))
        sym = max(sym, float(np.max(np.abs(M - M.T))))
    return Property2Check(num_samples, bias_rel, bias_abs, skew, sym)


# ------------------------------------------------------ f depends on q, not only on chi (Appendix A)
def gravity_torque(kin: EndEffectorKinematics, q: np.ndarray) -> np.ndarray:
    """``G(q)`` of the paper's convention (``M qdd + C qd + G + F qd = tau``) for the driven
    joints [N m]; Drake's ``CalcGravityGeneralizedForces`` is the force *on* the system, ``-G``."""
    plant = kin.plant
    ctx = plant.CreateDefaultContext()
    q_all = plant.GetPositions(ctx)
    q_all[kin.q_index] = q
    plant.SetPositions(ctx, q_all)
    return -plant.CalcGravityGeneralizedForces(ctx)[kin.v_index]


def self_motion_manifold(
    kin: EndEffectorKinematics, x: np.ndarray, q_start: np.ndarray, num: int = 201, tol: float = 1e-12
) -> np.ndarray:
    """Configurations ``(K, n)`` with task position ``x`` on the self-motion branch through
    ``q_start`` (which must reach ``x``): the first joint is swept over its nominal range
    in ``num`` steps, the others follow by Newton continuation; points leaving the joint box
    or failing to converge end the sweep in that direction."""
    lo = np.array([j.position_lower_limits()[0] for j in kin.joints])
    hi = np.array([j.position_upper_limits()[0] for j in kin.joints])
    zeros = np.zeros(kin.num_joints)
    x = np.asarray(x, float)
    grid = np.linspace(lo[0], hi[0], num)
    out = []
    for direction in (grid[grid >= q_start[0]], grid[grid < q_start[0]][::-1]):
        q = np.asarray(q_start, float).copy()
        for q1 in direction:
            q[0] = q1
            for _ in range(50):
                meas = kin.measure(np.concatenate([q, zeros]))
                dx = x - meas.x
                if np.linalg.norm(dx) < tol:
                    break
                q[1:] += np.linalg.lstsq(meas.J[:, 1:], dx, rcond=None)[0]
            if np.linalg.norm(x - kin.measure(np.concatenate([q, zeros])).x) > 1e-9 or np.any(q < lo) or np.any(q > hi):
                break
            out.append(q.copy())
    return np.array(sorted(out, key=lambda v: v[0]))
