"""The task-space AFL controller as a Drake ``LeafSystem``, scalar-convertible.

``TaskSpaceController`` composes a task-space law (``laws.py``: how e, r and the Jacobian
of ``J^T e`` are formed, with optional kinematic estimates) and a compensator
(``compensators.py``: the adaptive term). Its continuous state is
``[compensator state (w_hat, p_hat, Delta_hat); law state (Phi_hat_J)]``, integrated by
the simulator's integrator. The torque is (15) / (42) / (58):

.. math::  \\tau = J_e^T e + K_r r + u_{\\mathrm{comp}}.

Scalar types: ``TaskSpaceController_[T]`` for ``T`` in ``float``, ``AutoDiffXd``
(pydrake's ``TemplateSystem``; ``TaskSpaceController`` is the ``float`` one), so
``diagram.ToAutoDiffXd()``, ``Linearize`` and ``FirstOrderTaylorApproximation`` of a closed
loop work, and an implicit integrator can use the automatic Jacobian. The ``float``
instance runs the laws' and compensators' compiled fast paths
(:meth:`TaskLaw.evaluate_float`, :meth:`Compensator.torque_float`); the ``AutoDiffXd``
instance their numpy paths, with the kinematics of ``plant.ToAutoDiffXd()``
(:meth:`EndEffectorKinematics.to_autodiff`). ``symbolic::Expression`` is not offered: the
fuzzy MFs (67) are piecewise polynomials whose branch ``|u| < 1`` a symbolic value cannot
decide, and the singularity guard needs the numeric ``sigma_min(J)``
(:meth:`ToSymbolic` raises saying so).

Parameters (Drake numeric parameters, read from the context at every evaluation):
``K_r`` (index :attr:`K_r_parameter_index`), the law's (e.g. ``alpha``) and the
compensator's (``Gamma_w, Gamma_Delta, Gamma_p, k_w, k_Delta, k_p``); see
:meth:`get_parameter_names`. Initial estimates: the default state is drawn from ``seed``
with numpy at construction (as before); :meth:`set_random_estimates` draws them from a
Drake ``RandomGenerator`` (see :func:`safl.systems.ports.set_random_context`).

Ports (all vector-valued; the interface of :mod:`safl.systems.ports`):

- input ``estimated_state``: the plant's full state ``[q; v]`` (``num_multibody_states``).
- input ``desired_trajectory``: ``[x_d; xdot_d; xddot_d]``, shape ``(3 m,)``.
- optional input ``measured_task_state`` (declared only with ``measured_task_input=True``):
  ``[x; xdot]`` ``(2 m,)`` from an external sensor
  (:class:`~safl.systems.sensors.TaskSpaceSensor`); it replaces the ``x`` and ``xdot`` of
  the controller's kinematics in the law (``e``, (7)) and in the fuzzy input ``chi``.
- output ``actuation``: joint torques of the driven joints, in the order given [N m].
- output ``task_error``: ``e = x_d - x`` [m]; ``r``: auxiliary error [rad/s];
  ``task_position``: measured ``x`` [m]; ``estimates``: the continuous state;
  ``squared_norms``: ``[|e|^2, |tau|^2]`` (fed to an integrator for the figures of merit);
  ``sigma_min``: smallest singular value of the inverted Jacobian.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector_, LeafSystem_, ValueProducer
from pydrake.systems.scalar_conversion import TemplateSystem
from safl.systems.compensators import Compensator
from safl.systems.fuzzy_kernels import STATUS_OK
from safl.systems.kinematics import EndEffectorKinematics, TaskMeasurement
from safl.systems.laws import TaskLaw, scalar_value, task_space_torque, values
from safl.systems.ports import LawCompensatorPorts

#: the scalar types of the controllers (see the module docstring for why not Expression).
SCALAR_TYPES = [float, AutoDiffXd]


@dataclass
class ControlSolution:
    """Everything computed once per evaluation (the cache entry's value)."""

    tau: np.ndarray
    e: np.ndarray
    r: np.ndarray
    x: np.ndarray
    state_dot: np.ndarray
    sigma_min: float
    squared_norms: np.ndarray


class FusedSolution:
    """:class:`ControlSolution`'s fields as views of the buffer filled by
    :func:`safl.systems.fuzzy_kernels.known_afl_controller` (layout there): no copies,
    no per-field allocation at construction."""

    __slots__ = ("out", "n", "m")

    def __init__(self, out: np.ndarray, n: int, m: int):
        self.out, self.n, self.m = out, n, m

    @property
    def tau(self) -> np.ndarray:
        """Torque ``(n,)`` [N m]."""
        return self.out[: self.n]

    @property
    def e(self) -> np.ndarray:
        """Task error ``(m,)`` [m]."""
        return self.out[self.n : self.n + self.m]

    @property
    def r(self) -> np.ndarray:
        """Auxiliary error ``(n,)`` [rad/s]."""
        return self.out[self.n + self.m : 2 * self.n + self.m]

    @property
    def x(self) -> np.ndarray:
        """Measured task position ``(m,)`` [m]."""
        return self.out[2 * self.n + self.m : 2 * self.n + 2 * self.m]

    @property
    def squared_norms(self) -> np.ndarray:
        """``[|e|^2, |tau|^2]``."""
        o = 2 * (self.n + self.m)
        return self.out[o : o + 2]

    @property
    def sigma_min(self) -> float:
        """``sigma_min(J)``."""
        return float(self.out[2 * (self.n + self.m) + 2])

    @property
    def state_dot(self) -> np.ndarray:
        """Derivative of the compensator state."""
        return self.out[2 * (self.n + self.m) + 4 :]


def fused_arguments(controller) -> tuple | None:
    """The constant arguments of the one-call ``float`` path
    (:func:`safl.systems.fuzzy_kernels.known_afl_controller`) of ``controller``, or ``None``
    when it does not apply: it needs the known-Jacobian law and the AFL compensator on their
    compiled kernels, a serial chain of revolute / prismatic joints
    (:meth:`EndEffectorKinematics.chain_arrays`) and no ``measured_task_state`` input.
    The parts then run their own fast paths (``evaluate_float``, ``torque_float``)."""
    from safl.systems import fuzzy_kernels as fk
    from safl.systems.compensators import SelfAdjustingFuzzy
    from safl.systems.laws import KnownJacobianLaw

    law, comp = controller.law, controller.compensator
    if (
        controller._task_port is not None
        or type(law) is not KnownJacobianLaw
        or law._kernel is None
        or type(comp) is not SelfAdjustingFuzzy
        or comp.kernel_params is None
    ):
        return None
    chain = controller.kinematics.chain_arrays()
    if chain is None:
        return None
    n, m = controller.num_joints, controller.num_task
    kp = comp.kernel_params
    controller._status_index = 2 * (n + m) + 3
    return (
        fk.known_afl_controller,
        chain[0],
        chain[1],
        kp.iparams,
        kp.fparams,
        kp.bounds,
        kp.fixed,
        float(law.min_sigma),
        2 * (n + m) + 4 + comp.num_states,
    )


def with_task_state(meas: TaskMeasurement, task_state: np.ndarray, m: int) -> TaskMeasurement:
    """``meas`` with ``x``, ``xdot`` replaced by ``task_state = [x; xdot]`` (``(2 m,)``); ``q``,
    ``v`` and ``J`` are kept. Any scalar type."""
    y = np.asarray(task_state)
    if y.dtype != object:
        y = y.astype(float)
    return replace(meas, x=y[:m].copy(), xdot=y[m : 2 * m].copy())


def no_symbolic(system) -> None:
    """Raises the error that explains why a safl controller has no ``Expression`` form."""
    raise RuntimeError(
        f"{system.get_name()}: scalar conversion to symbolic::Expression is not supported: the fuzzy "
        f"membership functions (67) and the projection are piecewise (branches on |u| < 1 and on the "
        f"sign of the update), and the singularity guard needs the numeric sigma_min(J); a symbolic "
        f"value cannot decide those branches. Use ToAutoDiffXd() for derivatives."
    )


def refuse_symbolic(template) -> None:
    """Makes ``ToSymbolic`` of every instantiation of ``template`` raise
    :func:`no_symbolic`'s explanation (``TemplateSystem`` installs its own, which only says
    "does not support")."""
    for T in SCALAR_TYPES:
        template[T].ToSymbolic = no_symbolic


@TemplateSystem.define("TaskSpaceController_", T_list=SCALAR_TYPES)
def TaskSpaceController_(T):
    """``TaskSpaceController_[T]``: the task-space controller for scalar type ``T``."""

    class Impl(LawCompensatorPorts, LeafSystem_[T]):
        """Task-space controller ``tau = J_e^T e + K_r r + u_comp`` (see module docstring).

        Args:
            kinematics: where x, xdot, J and the joint states are read from the plant
                state (a ``float`` plant; the ``AutoDiffXd`` instance uses its
                :meth:`~EndEffectorKinematics.to_autodiff`).
            law: the task-space law (e.g. :class:`~safl.systems.laws.KnownJacobianLaw`).
            compensator: the adaptive term (e.g. :class:`~safl.systems.compensators.SelfAdjustingFuzzy`).
            K_r: diagonal of ``K_r``, shape ``(n,)`` [N m s / rad] (the parameter's default).
            seed: seed of the initial estimates drawn by the compensator (default state).
            initial_estimates: ``theta_0`` (``(num_estimates,)``); if given, ``seed`` is not used.
            measured_task_input: declare the input port ``measured_task_state`` (module
                docstring); off by default.
        """

        def _construct(
            self,
            kinematics: EndEffectorKinematics,
            law: TaskLaw,
            compensator: Compensator,
            K_r,
            seed: int = 0,
            *,
            initial_estimates: np.ndarray | None = None,
            measured_task_input: bool = False,
            converter=None,
        ):
            LeafSystem_[T].__init__(self, converter)
            for part in (law, compensator):
                if T not in part.scalar_types:
                    raise RuntimeError(
                        f"TaskSpaceController: {type(part).__name__} supports the scalar types "
                        f"{[t.__name__ for t in part.scalar_types]}, not {T.__name__} (its numpy path is "
                        f"float-only), so this controller cannot be converted to {T.__name__}"
                    )
            self._set_up_parts(kinematics, law, compensator, K_r, seed, initial_estimates)
            n, m = self.num_joints, self.num_task
            self.has_measured_task_input = bool(measured_task_input)
            self._is_float = T is float
            self._kin = kinematics if self._is_float else kinematics.to_autodiff()

            self._state_port = self.DeclareVectorInputPort("estimated_state", kinematics.num_plant_states)
            self._desired_port = self.DeclareVectorInputPort("desired_trajectory", 3 * m)
            self._task_port = self.DeclareVectorInputPort("measured_task_state", 2 * m) if measured_task_input else None
            self._declare_gain_parameters(BasicVector_[T])
            if self.num_estimates > 0:
                self.DeclareContinuousState(BasicVector_[T](self._x0))
            self._fused = fused_arguments(self) if self._is_float else None
            if self._fused is not None:  # the gains packed for the kernel, once per parameter change
                self._gains_cache = self.DeclareCacheEntry(
                    "kernel_gains",
                    ValueProducer(allocate=lambda: AbstractValue.Make(None), calc=self._calc_gains),
                    {self.all_parameters_ticket()},
                )
            self._cache = cache = self.DeclareCacheEntry(
                "control_solution",
                ValueProducer(
                    allocate=lambda: AbstractValue.Make(None),
                    calc=self._calc_fused if self._fused is not None else self._calc_solution,
                ),
                {self.all_sources_ticket()},
            )
            # (the port calcs read the cache entry directly: they run at every evaluation)
            self._actuation_port = self.DeclareVectorOutputPort(
                "actuation", n, lambda c, o: o.SetFromVector(cache.Eval(c).tau)
            )
            self._error_port = self.DeclareVectorOutputPort(
                "task_error", m, lambda c, o: o.SetFromVector(cache.Eval(c).e)
            )
            self._r_port = self.DeclareVectorOutputPort("r", n, lambda c, o: o.SetFromVector(cache.Eval(c).r))
            self._x_port = self.DeclareVectorOutputPort(
                "task_position", m, lambda c, o: o.SetFromVector(cache.Eval(c).x)
            )
            self._estimates_port = self.DeclareVectorOutputPort(
                "estimates", max(self.num_estimates, 0), self._calc_estimates, {self.all_state_ticket()}
            )
            self._norms_port = self.DeclareVectorOutputPort(
                "squared_norms", 2, lambda c, o: o.SetFromVector(cache.Eval(c).squared_norms)
            )
            self._sigma_port = self.DeclareVectorOutputPort(
                "sigma_min", 1, lambda c, o: o.SetAtIndex(0, cache.Eval(c).sigma_min)
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self,
                other.kinematics,
                other.law,
                other.compensator,
                other.K_r,
                initial_estimates=other.initial_estimates(),
                measured_task_input=other.has_measured_task_input,
                converter=converter,
            )

        # -------------------------------------------------------------- calc
        def _solution(self, context) -> ControlSolution:
            return self._cache.Eval(context)

        def _calc_estimates(self, context, output):
            if self.num_estimates:
                output.SetFromVector(context.get_continuous_state_vector().CopyToVector())

        def _calc_gains(self, context, abstract_value):
            K_r, law_params, comp_params = self._gain_parameters(context)
            abstract_value.set_value(
                (
                    np.array(K_r, dtype=float),
                    np.array(law_params, dtype=float),
                    np.array(self.compensator.kernel_gains(comp_params), dtype=float),
                )
            )

        def _calc_fused(self, context, abstract_value):
            """The whole evaluation in one compiled call
            (:func:`~safl.systems.fuzzy_kernels.known_afl_controller`); near a singularity,
            or with a non-finite result, :meth:`_calc_solution` (which raises the
            informative error)."""
            kernel, ci, cf, iparams, fparams, bounds, fixed, min_sigma, size = self._fused
            K_r, alpha, gains = self._gains_cache.Eval(context)
            out = np.empty(size)
            kernel(
                self._state_port.Eval(context),
                self._desired_port.Eval(context),
                context.get_continuous_state_vector().get_value(),
                K_r,
                alpha,
                gains,
                ci,
                cf,
                iparams,
                fparams,
                bounds,
                fixed,
                min_sigma,
                out,
            )
            if out[self._status_index] != STATUS_OK:
                return self._calc_solution(context, abstract_value)
            abstract_value.set_value(FusedSolution(out, self.num_joints, self.num_task))

        def _calc_solution(self, context, abstract_value):
            t = context.get_time() if self._is_float else scalar_value(context.get_time())
            plant_state = self._state_port.Eval(context)
            desired = self._desired_port.Eval(context)
            m, nc = self.num_task, self._nc
            theta = context.get_continuous_state_vector().CopyToVector() if self.num_estimates else self._x0
            meas = self._kin.measure(plant_state)
            if self._task_port is not None:  # x, xdot from the external sensor
                meas = with_task_state(meas, self._task_port.Eval(context), m)
            K_r, law_params, comp_params = self._gain_parameters(context)
            theta_c, theta_l = theta[:nc], theta[nc:]
            if self._is_float:
                law = self.law.evaluate_float(meas, desired, theta_l, t, law_params)
                if law is None:  # the law's numpy path (raises the informative errors)
                    law = self.law.evaluate(meas, desired[:m], desired[m : 2 * m], theta_l, t, law_params)
                tau, comp_dot, norms, finite = self.compensator.torque_float(
                    theta_c, meas, desired, law, K_r, comp_params
                )
                state_dot = comp_dot if self._nl == 0 else np.concatenate([comp_dot, law.theta_dot])
                finite = finite and (self._nl == 0 or bool(np.all(np.isfinite(law.theta_dot))))
            else:
                law = self.law.evaluate(meas, desired[:m], desired[m : 2 * m], theta_l, t, law_params)
                chi = np.concatenate([meas.x, meas.xdot, desired])
                u, comp_dot = self.compensator.evaluate(theta_c, chi, law.r, comp_params)
                tau = task_space_torque(law.J_e, law.e, K_r, law.r, u)  # (15), (42), (58)
                state_dot = np.concatenate([comp_dot, law.theta_dot])
                norms = np.array([law.e @ law.e, tau @ tau])
                finite = bool(np.all(np.isfinite(values(tau))) and np.all(np.isfinite(values(state_dot))))
            if not finite:
                bad = "torque" if not np.all(np.isfinite(values(tau))) else "estimate derivative"
                raise RuntimeError(
                    f"controller diverged at t = {t:.6g} s: non-finite {bad} "
                    f"(q = {values(meas.q)}, |e| = {np.linalg.norm(values(law.e)):.3g} m)"
                )
            abstract_value.set_value(
                ControlSolution(
                    tau=tau,
                    e=law.e,
                    r=law.r,
                    x=meas.x,
                    state_dot=state_dot,
                    sigma_min=law.sigma_min,
                    squared_norms=norms,
                )
            )

        def DoCalcTimeDerivatives(self, context, derivatives):
            """Writes the estimates' derivative (the compensator's and the law's) from the cache entry."""
            if not self.num_estimates:  # Drake calls a Python override even without continuous state
                return
            derivatives.SetFromVector(self._cache.Eval(context).state_dot)

    return Impl


#: the ``float`` task-space controller (``TaskSpaceController_[float]``).
TaskSpaceController = TaskSpaceController_[None]
refuse_symbolic(TaskSpaceController_)
