"""Comparison controllers of Section VI (Table II) and the model-based reference.

All of them have the ports of :class:`~safl.systems.control.controller.TaskSpaceController`, so a
scenario swaps them with its ``controller`` field (registered in
:data:`safl.systems.control.factory.CONTROLLERS`):

``afl-fixed`` -- the paper's fixed-MF fuzzy compensator ``w_hat^T phi(p_c, Delta_c, chi)``
    with every entry of ``p_c`` and ``Delta_c`` equal to 1 (Section VI). Only ``w_hat`` is
    adapted, by (16) without the p/Delta terms (constant MFs have no estimation error):
    ``w_hat_dot = Gamma_w (phi r^T - k_w |r| w_hat)``, projected as in the core. With
    ``p = Delta = 1`` every MF of an input is the same function ``phi(1 - x)``, centred at
    ``x = 1`` with half-width 1, so for the small velocity signals ``mu = phi(1 - x) ~ 0``:
    the baseline is weak by construction (the paper's setting, reproduced as given).

``afl-fixed-fair`` -- beyond the paper: the same fixed-MF compensator with MFs placed
    from the reference trajectory. Rule (:func:`fair_mf_parameters`): for each signal ``s``
    of ``chi = [x, xdot, x_d, xdot_d, xddot_d]`` and task coordinate ``i``, take the range
    ``[lo, hi]`` that signal covers on the reference trajectory (the desired trajectory
    sampled over one period, 2001 samples; on it ``x = x_d`` and ``xdot = xdot_d``); put
    the ``Lambda_i`` centres uniformly at ``lo + j (hi - lo) / (Lambda_i - 1)`` and give
    every MF the half-width of the spacing, ``h = (hi - lo) / (Lambda_i - 1)``. Then
    neighbouring cubic MFs sum to one on ``[lo, hi]`` (``phi(u) + phi(1 - u) = 1``), and
    ``Delta = 1 / h``, ``p = centre / h`` (centre ``p / Delta``, half-width ``1 / Delta``,
    see :mod:`safl.systems.control.fuzzy`). A degenerate range (``hi - lo < 1e-9``) is widened to
    ``[lo - 1e-3, hi + 1e-3]``. Ranges are in the network's (scaled) input units.

``nn`` -- the adaptive one-layer neural network ``w_nn^T psi(chi)`` of Section VI
    (Lewis, Jagannathan & Yesildirek, eq. (4.2.9)): ``psi(chi) = [tanh(chi); 1]`` (tanh
    elementwise on the 5 m entries of ``chi``, plus a constant bias entry, so that the
    first-layer thresholds of Lewis et al. are part of the weights), and
    ``w_nn_dot = Gamma_nn psi(chi) r^T`` with ``Gamma_nn = 20``, no projection and no
    leakage (as the paper states it). Weights live in the controller's continuous state;
    their initial values follow the same rule as the fuzzy ``w_hat(0)`` (uniform in
    ``w0_range``, or 0 with ``w0_zero``), so ``--seeds`` varies them alike. The torque
    structure is the core's ``J_e^T e + K r + w_nn^T psi`` (``J_hat`` with the
    uncertain-Jacobian law); the paper's ``K_a``/``K_b`` are set through ``K_r``.

``computed-torque`` -- the ideal model-based reference (:class:`ComputedTorqueController`):
    it knows the true M, C, G, F and the true kinematics (through the plant and Drake's
    inverse dynamics), which no adaptive controller here is allowed to know, so no
    adaptive controller is expected to beat it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.tree import MultibodyForces_
from pydrake.systems.framework import BasicVector_, LeafSystem_, ValueProducer
from pydrake.systems.scalar_conversion import TemplateSystem
from safl.systems.control.compensators import CompensatorBase, SelfAdjustingFuzzy
from safl.systems.control.config import AflConfig, validate_afl_config, validate_gains
from safl.systems.control.controller import SCALAR_TYPES, refuse_symbolic
from safl.systems.control.fuzzy import NUM_SIGNALS
from safl.systems.control.laws import (
    check_singularity,
    damped_right_inverse,
    dls_lambda2,
    scalar_value,
    smallest_singular_value,
    solve_small,
)
from safl.systems.control.ports import GainParameters, TaskSpacePorts
from safl.systems.control.projection import BoxBounds
from safl.systems.tasks.kinematics import EndEffectorKinematics
from safl.systems.tasks.trajectories import CircleTrajectory, PaperTrajectory

#: adaptation gain of the NN weights, Section VI ("Gamma_nn = 20").
GAMMA_NN = 20.0
#: number of samples of the reference trajectory used by the fair MF rule.
REFERENCE_SAMPLES = 2001
#: half-range added on either side of a degenerate (constant) signal range.
DEGENERATE_HALF_RANGE = 1e-3


# ============================================================== fixed-MF fuzzy compensators
def paper_fixed_mf(config: AflConfig, num_joints: int, num_task: int) -> SelfAdjustingFuzzy:
    """The paper's fixed-MF compensator: every entry of ``p_c`` and ``Delta_c`` is 1."""
    return SelfAdjustingFuzzy(config, num_joints, num_task, adapt_mfs=False, fixed_p=1.0, fixed_delta=1.0)


def trajectory_period(trajectory) -> float:
    """One period [s] of a committed desired trajectory (the fair rule's horizon).

    ``PaperTrajectory`` (50): ``lcm(2 pi / 0.1, 2 pi / 0.2) = 20 pi`` s;
    ``CircleTrajectory``: ``2 pi / |rate|`` (a constant point for ``rate = 0``: 1 s).
    """
    if isinstance(trajectory, PaperTrajectory):
        return 20.0 * np.pi
    if isinstance(trajectory, CircleTrajectory):
        return 2.0 * np.pi / abs(trajectory.rate) if trajectory.rate != 0 else 1.0
    raise TypeError(f"trajectory: no known period for {type(trajectory).__name__}; pass the chi ranges explicitly")


def reference_chi_ranges(
    trajectory, horizon_s: float | None = None, num_samples: int = REFERENCE_SAMPLES
) -> np.ndarray:
    """Range of each signal of ``chi`` on the reference trajectory, shape ``(5, m, 2)``.

    The reference is the desired trajectory itself: ``x = x_d``, ``xdot = xdot_d`` (perfect
    tracking), sampled uniformly on ``[0, horizon_s]`` (default: one period). Units: m,
    m/s, m, m/s, m/s^2 for the signals ``x, xdot, x_d, xdot_d, xddot_d``.
    """
    T = trajectory_period(trajectory) if horizon_s is None else float(horizon_s)
    if not (np.isfinite(T) and T > 0):
        raise ValueError(f"horizon_s: must be > 0, got {horizon_s}")
    if int(num_samples) < 2:
        raise ValueError(f"num_samples: need at least 2, got {num_samples}")
    samples = [trajectory.evaluate(t) for t in np.linspace(0.0, T, int(num_samples))]
    xd = np.array([s[0] for s in samples])
    vd = np.array([s[1] for s in samples])
    ad = np.array([s[2] for s in samples])
    signals = [xd, vd, xd, vd, ad]  # chi = [x, xdot, x_d, xdot_d, xddot_d] with x = x_d
    return np.stack([np.stack([s.min(axis=0), s.max(axis=0)], axis=-1) for s in signals])


def fair_mf_parameters(ranges: np.ndarray, rules_per_input, input_scaling=None) -> tuple[np.ndarray, np.ndarray]:
    """``(p_c, Delta_c)`` of the fair rule (module docstring) from ``ranges`` ``(5, m, 2)``.

    Returns arrays of shape ``(b,)`` in the layout of :class:`~safl.systems.control.fuzzy.FuzzyNetwork`
    (MF fastest, then input, then signal). ``input_scaling`` (5 factors or None) converts
    the ranges to the network's scaled input units.
    """
    rules = [int(k) for k in rules_per_input]
    m = len(rules)
    ranges = np.asarray(ranges, dtype=float)
    if ranges.shape != (NUM_SIGNALS, m, 2):
        raise ValueError(f"ranges: expected shape ({NUM_SIGNALS}, {m}, 2), got {ranges.shape}")
    if not np.all(np.isfinite(ranges)) or np.any(ranges[..., 1] < ranges[..., 0]):
        raise ValueError("ranges: need finite [low, high] pairs with low <= high")
    scale = (
        np.ones(NUM_SIGNALS)
        if input_scaling is None or len(input_scaling) == 0
        else np.asarray(input_scaling, dtype=float)
    )
    p, d = [], []
    for s in range(NUM_SIGNALS):
        for i in range(m):
            lo, hi = sorted(scale[s] * ranges[s, i])
            if hi - lo < 1e-9:
                lo, hi = lo - DEGENERATE_HALF_RANGE, hi + DEGENERATE_HALF_RANGE
            h = (hi - lo) / (rules[i] - 1)  # half-width = centre spacing
            centres = lo + h * np.arange(rules[i])
            d.extend([1.0 / h] * rules[i])  # Delta = 1 / half-width
            p.extend(centres / h)  # centre = p / Delta
    return np.array(p), np.array(d)


def fair_fixed_mf(config: AflConfig, num_joints: int, num_task: int, ranges: np.ndarray) -> SelfAdjustingFuzzy:
    """Fixed-MF compensator with the fair MFs of :func:`fair_mf_parameters`."""
    p, d = fair_mf_parameters(ranges, config.rules_per_input, config.input_scaling or None)
    return SelfAdjustingFuzzy(config, num_joints, num_task, adapt_mfs=False, fixed_p=p, fixed_delta=d)


# ============================================================== neural network compensator
class NeuralNetworkCompensator(CompensatorBase):
    """One-layer NN ``u = w_nn^T psi(chi)``, ``w_nn_dot = Gamma_nn psi(chi) r^T`` (Section VI).

    ``psi(chi) = [tanh(s * chi); 1]`` (``N = 5 m + 1`` entries with the bias, ``5 m``
    without); ``s`` is the optional per-signal ``input_scaling`` of the config (SI units by
    default). Parameter (context): ``Gamma_nn``. Any scalar type (numpy only: the law is
    a handful of array operations). State layout: ``vec(w_nn)`` row-major, ``w_nn[k, j]`` at ``k * n + j``
    (shape ``(N, n)``), so ``num_states = N n``.

    Args:
        config: ``w0_range``/``w0_zero`` (initial weights) and ``input_scaling``.
        num_joints: ``n`` (outputs).
        num_task: ``m`` (``chi`` has ``5 m`` entries).
        gamma_nn: ``Gamma_nn`` (scalar times identity), >= 0; 0 freezes the weights.
        bias: append the constant entry 1 to ``psi``.
    """

    def __init__(
        self, config: AflConfig, num_joints: int, num_task: int, *, gamma_nn: float = GAMMA_NN, bias: bool = True
    ):
        gamma_nn = float(gamma_nn)
        if not (np.isfinite(gamma_nn) and gamma_nn >= 0):
            raise ValueError(f"Gamma_nn: must be finite and >= 0, got {gamma_nn}")
        self.config = config
        self.n = int(num_joints)
        self.m = int(num_task)
        self.gamma_nn = gamma_nn
        self.parameter_names = ("Gamma_nn",)
        self.bias = bool(bias)
        self.num_features = NUM_SIGNALS * self.m + (1 if self.bias else 0)
        self.num_states = self.num_features * self.n
        scale = np.asarray(config.input_scaling, dtype=float) if config.input_scaling else np.ones(NUM_SIGNALS)
        self._scale = np.repeat(scale, self.m)

    def default_parameters(self) -> np.ndarray:
        """``[Gamma_nn]``."""
        return np.array([self.gamma_nn])

    def features(self, chi: np.ndarray) -> np.ndarray:
        """``psi(chi)``, shape ``(N,)``."""
        chi = np.asarray(chi)
        if chi.dtype != object:
            chi = chi.astype(float)
        if chi.shape != (NUM_SIGNALS * self.m,):
            raise ValueError(f"chi: expected shape ({NUM_SIGNALS * self.m},), got {chi.shape}")
        psi = np.tanh(self._scale * chi)
        return np.append(psi, 1.0) if self.bias else psi

    def initial_state(self, rng: np.random.Generator) -> np.ndarray:
        """Uniform in ``w0_range`` (or 0 with ``w0_zero``), like the fuzzy ``w_hat(0)``."""
        c = self.config
        if c.w0_zero:
            return np.zeros(self.num_states)
        return rng.uniform(c.w0_range[0], c.w0_range[1], self.num_states)

    def evaluate(
        self, theta: np.ndarray, chi: np.ndarray, r: np.ndarray, params: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(w_nn^T psi, vec(Gamma_nn psi r^T))``; ``params = [Gamma_nn]`` (context)."""
        gamma_nn = self.gamma_nn if params is None else params[0]
        W = np.asarray(theta).reshape(self.num_features, self.n)
        psi = self.features(chi)
        u = W.T @ psi
        W_dot = gamma_nn * np.outer(psi, r)  # Lewis et al. (4.2.9), Section VI
        return u, W_dot.reshape(-1)

    def bounds(self) -> BoxBounds:
        """No projection (the paper's law): an infinite box with zero layer, so that the
        controller's concatenated estimate bounds keep one entry per state."""
        inf = np.full(self.num_states, np.inf)
        return BoxBounds(-inf, inf.copy(), np.zeros(self.num_states))


# ============================================================== computed-torque reference
@dataclass
class _CtSolution:
    tau: np.ndarray
    e: np.ndarray
    r: np.ndarray
    x: np.ndarray
    sigma_min: float


@TemplateSystem.define("ComputedTorqueController_", T_list=SCALAR_TYPES)
def ComputedTorqueController_(T):
    """``ComputedTorqueController_[T]`` for ``T`` in ``float``, ``AutoDiffXd``."""

    class Impl(GainParameters, TaskSpacePorts, LeafSystem_[T]):
        """Task-space computed torque with the true model: the ideal reference (not adaptive).

        .. math::

            \\ddot x_{ref} = \\ddot x_d + K_v \\dot e + K_p e, \\quad
            \\ddot q_{ref} = J^{-1}(\\ddot x_{ref} - \\dot J \\dot q), \\quad
            \\tau = M \\ddot q_{ref} + C \\dot q + G + F \\dot q

        The last line is Drake's ``CalcInverseDynamics`` on a plant context of its own, with
        the plant's force elements (gravity, joint damping) from
        ``CalcForceElementsContribution``; ``J`` and ``J_dot q_dot`` are the plant's true
        kinematics. The closed loop is ``e_ddot + K_v e_dot + K_p e = 0``; the gains are
        ``K_p = alpha^2``, ``K_v = 2 alpha`` (both poles at ``-alpha``, the rate of the AFL's
        outer loop ``e_dot = -alpha e + J r``), not tuned. The ``r`` output is (9) for
        comparison with the other controllers. It has no estimates (``estimates`` is size 0).

        Redundant arms (``n > m``): ``qddot_ref = J^+ (xddot_ref - Jdot qdot) - (I_n - J^+ J) K_N qdot``
        with ``J^+ = J^T (J J^T)^{-1}`` (54): the task part is the same, the self-motion is
        damped at ``K_N = 2 mean(alpha)`` [1/s] (the task's velocity gain, not tuned); ``r`` is
        then (56) with ``g = 0``.

        Ports and accessors are those of :class:`~safl.systems.control.controller.TaskSpaceController`;
        scalar types ``float`` and ``AutoDiffXd`` (the latter on ``plant.ToAutoDiffXd()``).

        Args:
            kinematics: where x, xdot, J are read; its plant provides the inverse dynamics. The
                driven joints must be all of the plant's velocities and ``n >= m``.
            alpha: diagonal of ``alpha``, shape ``(m,)`` [1/s].
            min_sigma_J: singularity guard on ``sigma_min(J)`` (as the known-Jacobian law).
        """

        def _construct(
            self,
            kinematics: EndEffectorKinematics,
            alpha,
            min_sigma_J: float = 1e-2,
            dls: tuple[float, float] = (0.0, 0.0),
            converter=None,
        ):
            LeafSystem_[T].__init__(self, converter)
            plant = kinematics.plant
            n, m = kinematics.num_joints, kinematics.num_task
            if n < m:
                raise ValueError(
                    f"computed-torque: needs at least as many driven joints as task coordinates, "
                    f"got {m} task coordinates and {n} driven joints"
                )
            if n != plant.num_velocities():
                raise ValueError(
                    f"computed-torque: the driven joints ({n}) must be all of the plant's "
                    f"{plant.num_velocities()} velocities"
                )
            alpha = np.asarray(alpha, dtype=float)
            if alpha.shape != (m,) or not np.all(np.isfinite(alpha)) or np.any(alpha <= 0):
                raise ValueError(f"alpha: need {m} positive entries, got {alpha}")
            self.kinematics = kinematics
            self._kin = kinematics if T is float else kinematics.to_autodiff()
            plant = self._kin.plant  # the controller's own model (AutoDiffXd copy for T = AutoDiffXd)
            self.plant = plant
            self.num_joints, self.num_task = n, m
            self.num_estimates = 0
            self.alpha = alpha
            self.min_sigma = float(min_sigma_J)
            self.dls = (float(dls[0]), float(dls[1]))  # (dls_epsilon, dls_lambda_max): 0 = off
            self.alpha_parameter_index = self.DeclareNumericParameter(BasicVector_[T](alpha))
            self._forces = MultibodyForces_[T](plant)
            self._world = plant.world_frame()

            self._state_port = self.DeclareVectorInputPort("estimated_state", kinematics.num_plant_states)
            self._desired_port = self.DeclareVectorInputPort("desired_trajectory", kinematics.desired_size)
            self._cache = self.DeclareCacheEntry(
                "control_solution",
                ValueProducer(allocate=lambda: AbstractValue.Make(None), calc=self._calc),
                {self.all_sources_ticket()},
            )
            self._declare_solution_outputs(self._sol, n, m)
            self._estimates_port = self.DeclareVectorOutputPort("estimates", 0, lambda c, o: None)
            self._norms_port = self.DeclareVectorOutputPort(
                "squared_norms",
                2,
                lambda c, o: o.SetFromVector([self._sol(c).e @ self._sol(c).e, self._sol(c).tau @ self._sol(c).tau]),
            )
            self._sigma_port = self.DeclareVectorOutputPort(
                "sigma_min", 1, lambda c, o: o.SetAtIndex(0, self._sol(c).sigma_min)
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.kinematics, other.alpha, other.min_sigma, other.dls, converter=converter)

        def get_parameter_names(self) -> dict[int, tuple[str, ...]]:
            """Numeric parameter index -> names: ``alpha[i]`` (the gains ``K_p = alpha^2``,
            ``K_v = 2 alpha``, ``K_N = 2 mean(alpha)`` follow it)."""
            return {self.alpha_parameter_index: tuple(f"alpha[{i}]" for i in range(self.num_task))}

        def initial_estimates(self) -> np.ndarray:
            """No estimates: an empty vector (the interface of the adaptive controllers)."""
            return np.zeros(0)

        def estimate_bounds(self) -> BoxBounds | None:
            """No estimates, no projection box: ``None``."""
            return None

        def _sol(self, context) -> _CtSolution:
            return self._cache.Eval(context)

        def torque(
            self, plant_state: np.ndarray, x_d, xdot_d, xddot_d, time: float = 0.0, alpha: np.ndarray | None = None
        ) -> _CtSolution:
            """The control law at one plant state (also used by the tests); ``alpha`` (the
            context's parameter; ``None``: the constructor's) sets ``K_p = alpha^2``,
            ``K_v = 2 alpha``, ``K_N = 2 mean(alpha)``."""
            alpha = self.alpha if alpha is None else alpha
            K_p, K_v, K_N = alpha * alpha, 2.0 * alpha, 2.0 * np.mean(alpha)
            kin, plant = self._kin, self.plant
            meas = kin.measure(plant_state)
            # the laws' coordinates (a pose task: [p; orientation error], systems/tasks/pose.py)
            m = self.num_task
            meas, desired = kin.reduce(meas, np.concatenate([np.asarray(x_d), np.asarray(xdot_d), np.asarray(xddot_d)]))
            x_d, xdot_d, xddot_d = desired[:m], desired[m : 2 * m], desired[2 * m :]
            ctx = kin.scratch_context()  # (after measure: both set the whole state first)
            if self.dls[0] > 0:  # singularity-robust inverse (AflConfig.dls_epsilon): no guard
                s = smallest_singular_value(meas.J)
                lam2 = dls_lambda2(s, *self.dls)
            else:
                s, lam2 = check_singularity(meas.J, self.min_sigma, time, meas.q), 0.0
            plant.SetPositionsAndVelocities(ctx, plant_state)
            Jdot_v = kin.task_bias_acceleration(ctx)
            e = np.asarray(x_d) - meas.x
            edot = np.asarray(xdot_d) - meas.xdot
            xdd_ref = np.asarray(xddot_d) + K_v * edot + K_p * e
            vdot = np.zeros(plant.num_velocities(), dtype=meas.J.dtype)
            J = meas.J
            if lam2 > 0.0:  # J^T (J J^T + lambda^2 I)^{-1} in place of J^{-1} / J^+
                Jd = damped_right_inverse(J, lam2)
                pinv = lambda b: Jd @ b  # noqa: E731
                v = np.asarray(meas.v)
                vdot[kin.v_index] = pinv(xdd_ref - Jdot_v) - (
                    K_N * (v - pinv(J @ v)) if self.num_joints > self.num_task else 0.0
                )
            elif self.num_joints == self.num_task:
                vdot[kin.v_index] = solve_small(J, xdd_ref - Jdot_v)
            else:  # redundant: pseudoinverse (54) and damped self-motion (class docstring)
                JJt = J @ J.T
                pinv = lambda b: J.T @ solve_small(JJt, b)  # noqa: E731  J^+ b
                v = np.asarray(meas.v)
                Nv = v - pinv(J @ v)
                vdot[kin.v_index] = pinv(xdd_ref - Jdot_v) - K_N * Nv
            plant.CalcForceElementsContribution(ctx, self._forces)
            tau_all = plant.CalcInverseDynamics(ctx, vdot, self._forces)  # M qdd + C qd + G + F qd
            tau = tau_all[kin.v_index]
            xr = np.asarray(xdot_d) + alpha * e
            square = self.num_joints == self.num_task and lam2 == 0.0
            r = (solve_small(J, xr) if square else pinv(xr)) - meas.v  # (9)/(56), reported
            return _CtSolution(tau=tau, e=e, r=r, x=meas.x, sigma_min=s)

        def _calc(self, context, abstract_value):
            m = self.num_task
            desired = self._desired_port.Eval(context)
            k = desired.shape[0] - 2 * m  # entries of x_d (7 on a pose task: p_d, Q_d)
            t = context.get_time()
            sol = self.torque(
                self._state_port.Eval(context),
                desired[:k],
                desired[k : k + m],
                desired[k + m :],
                t if T is float else scalar_value(t),
                context.get_numeric_parameter(self.alpha_parameter_index).CopyToVector(),
            )
            abstract_value.set_value(sol)

    return Impl


#: the ``float`` computed-torque controller.
ComputedTorqueController = ComputedTorqueController_[None]
refuse_symbolic(ComputedTorqueController_)


# ============================================================== registry builders
def _fair_ranges(options) -> np.ndarray:
    if options.chi_ranges is not None:
        return np.asarray(options.chi_ranges, dtype=float)
    if options.reference_trajectory is None:
        raise ValueError(
            "afl-fixed-fair: needs the reference trajectory: pass reference_trajectory (a "
            "trajectory system with evaluate(t)) or chi_ranges of shape (5, m, 2)"
        )
    return reference_chi_ranges(options.reference_trajectory)


def build_afl_fixed(config: AflConfig, kin, options):
    """``CONTROLLERS["afl-fixed"]``: the paper's ``p_c = Delta_c = 1``."""
    validate_afl_config(config, kin.num_joints, kin.num_task)
    return paper_fixed_mf(config, kin.num_joints, kin.num_task)


def build_afl_fixed_fair(config: AflConfig, kin, options):
    """``CONTROLLERS["afl-fixed-fair"]``: MFs from the reference trajectory's ranges."""
    validate_afl_config(config, kin.num_joints, kin.num_task)
    return fair_fixed_mf(config, kin.num_joints, kin.num_task, _fair_ranges(options))


def build_nn(config: AflConfig, kin, options):
    """``CONTROLLERS["nn"]``: ``Gamma_nn`` from ``options.gamma_nn`` (default 20)."""
    validate_afl_config(config, kin.num_joints, kin.num_task)
    return NeuralNetworkCompensator(config, kin.num_joints, kin.num_task, gamma_nn=options.gamma_nn)


def build_computed_torque(config: AflConfig, kin, options) -> ComputedTorqueController:
    """``CONTROLLERS["computed-torque"]``: returns a whole controller system (not a compensator)."""
    validate_gains(config, kin.num_joints, kin.num_task)
    return ComputedTorqueController(kin, config.alpha, config.min_sigma_J, (config.dls_epsilon, config.dls_lambda_max))
