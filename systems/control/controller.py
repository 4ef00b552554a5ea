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
instance runs the compiled plan that :func:`safl.systems.control.plans.plan_for` chooses for its
law and compensator (one kernel call per evaluation), or, without one or with
``compiled=False``, the numpy path (:func:`numpy_evaluation`); the ``AutoDiffXd``
instance always runs the numpy path, with the kinematics of ``plant.ToAutoDiffXd()``
(:meth:`EndEffectorKinematics.to_autodiff`). Both fill the same named buffer
(:class:`~safl.systems.control.plans.Layout`). ``symbolic::Expression`` is not offered: the
fuzzy MFs (67) are piecewise polynomials whose branch ``|u| < 1`` a symbolic value cannot
decide, and the singularity guard needs the numeric ``sigma_min(J)``
(:meth:`ToSymbolic` raises saying so).

Parameters (Drake numeric parameters, read from the context at every evaluation):
``K_r`` (index :attr:`K_r_parameter_index`), the law's (e.g. ``alpha``) and the
compensator's (``Gamma_w, Gamma_Delta, Gamma_p, k_w, k_Delta, k_p``); see
:meth:`get_parameter_names`. Initial estimates: the default state is drawn from ``seed``
with numpy at construction (as before); :meth:`set_random_estimates` draws them from a
Drake ``RandomGenerator`` (see :func:`safl.systems.control.ports.set_random_context`).

Ports (all vector-valued; the interface of :mod:`safl.systems.control.ports`):

- input ``estimated_state``: the plant's full state ``[q; v]`` (``num_multibody_states``).
- input ``desired_trajectory``: ``[x_d; xdot_d; xddot_d]``, shape ``(3 m,)``; on a pose task
  (:class:`~safl.systems.tasks.pose.PoseKinematics`) ``[p_d, Q_d; v_d, omega_d; a_d, alpha_d]`` (19).
- optional input ``measured_task_state`` (declared only with ``measured_task_input=True``):
  ``[x; xdot]`` ``(2 m,)`` from an external sensor
  (:class:`~safl.systems.sim_to_real.sensors.TaskSpaceSensor`); it replaces the ``x`` and ``xdot`` of
  the controller's kinematics in the law (``e``, (7)) and in the fuzzy input ``chi``.
- output ``actuation``: joint torques of the driven joints, in the order given [N m].
- output ``task_error``: ``e = x_d - x`` [m]; ``r``: auxiliary error [rad/s];
  ``task_position``: measured ``x`` [m]; ``estimates``: the continuous state;
  ``squared_norms``: ``[|e|^2, |tau|^2]`` (fed to an integrator for the figures of merit);
  ``sigma_min``: smallest singular value of the inverted Jacobian.
"""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector_, LeafSystem_, ValueProducer
from pydrake.systems.scalar_conversion import TemplateSystem
from safl.systems.control.compensators import Compensator
from safl.systems.control.laws import TaskLaw, scalar_value, task_space_torque, values
from safl.systems.control.plans import NO_TASK_STATE, STATUS_NONFINITE, STATUS_OK, Layout, plan_for
from safl.systems.control.ports import LawCompensatorPorts
from safl.systems.tasks.kinematics import EndEffectorKinematics, TaskMeasurement, with_task_state

#: the scalar types of the controllers (see the module docstring for why not Expression).
SCALAR_TYPES = [float, AutoDiffXd]


class Solution:
    """One evaluation (the cache entry's value): named views of a buffer with the layout
    :class:`~safl.systems.control.plans.Layout` (filled by a plan's kernel or by
    :func:`numpy_evaluation`; an object array for ``AutoDiffXd``)."""

    __slots__ = ("out", "layout")

    def __init__(self, out: np.ndarray, layout: Layout):
        self.out, self.layout = out, layout

    @property
    def tau(self) -> np.ndarray:
        """Torque ``(n,)`` [N m]."""
        return self.out[self.layout.tau]

    @property
    def e(self) -> np.ndarray:
        """Task error ``(m,)`` [m]."""
        return self.out[self.layout.e]

    @property
    def r(self) -> np.ndarray:
        """Auxiliary error ``(n,)`` [rad/s]."""
        return self.out[self.layout.r]

    @property
    def x(self) -> np.ndarray:
        """Measured task position ``(m,)`` [m]."""
        return self.out[self.layout.x]

    @property
    def squared_norms(self) -> np.ndarray:
        """``[|e|^2, |tau|^2]``."""
        return self.out[self.layout.norms]

    @property
    def sigma_min(self) -> float:
        """``sigma_min(J)``."""
        return float(scalar_value(self.out[self.layout.sigma]))

    @property
    def state_dot(self) -> np.ndarray:
        """Derivative of the estimates ``[compensator; law]``."""
        return self.out[self.layout.state_dot]


def numpy_evaluation(
    law: TaskLaw,
    compensator: Compensator,
    meas: TaskMeasurement,
    desired: np.ndarray,
    theta: np.ndarray,
    time,
    K_r: np.ndarray,
    law_params: np.ndarray | None,
    comp_params: np.ndarray | None,
    layout: Layout,
) -> np.ndarray:
    """The numpy path of one evaluation, any scalar type: the law's :meth:`evaluate`, the
    compensator's :meth:`evaluate` and the torque (15) / (42) / (58)
    (:func:`~safl.systems.control.laws.task_space_torque`), written into a buffer with ``layout``
    (``status``: :data:`~safl.systems.control.plans.STATUS_OK` or
    :data:`~safl.systems.control.plans.STATUS_NONFINITE`). The law raises near a singularity.

    Args:
        meas: the measurement (``x``, ``xdot`` already those of a task sensor, if any);
        desired: ``[x_d; xdot_d; xddot_d]`` ``(3 m,)``; theta: ``[compensator; law]``
        estimates; time [s]; K_r, law_params, comp_params: the context's parameters.
    """
    m, nc = layout.m, compensator.num_states
    res = law.evaluate(meas, desired[:m], desired[m : 2 * m], theta[nc:], time, law_params)
    chi = np.concatenate([meas.x, meas.xdot, desired])
    u, comp_dot = compensator.evaluate(theta[:nc], chi, res.r, comp_params)
    tau = task_space_torque(res.J_e, res.e, K_r, res.r, u)  # (15), (42), (58)
    state_dot = comp_dot if law.num_states == 0 else np.concatenate([comp_dot, res.theta_dot])
    generic = any(np.asarray(a).dtype == object for a in (tau, state_dot, meas.x))
    out = np.empty(layout.size, dtype=object if generic else float)
    out[layout.tau] = tau
    out[layout.e] = res.e
    out[layout.r] = res.r
    out[layout.x] = meas.x
    out[layout.norms] = [res.e @ res.e, tau @ tau]
    out[layout.sigma] = res.sigma_min
    out[layout.state_dot] = state_dot
    finite = bool(np.all(np.isfinite(values(tau))) and np.all(np.isfinite(values(state_dot))))
    out[layout.status] = STATUS_OK if finite else STATUS_NONFINITE
    return out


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
            law: the task-space law (e.g. :class:`~safl.systems.control.laws.KnownJacobianLaw`).
            compensator: the adaptive term (e.g. :class:`~safl.systems.control.compensators.SelfAdjustingFuzzy`).
            K_r: the diagonal of ``K_r``, shape ``(n,)``, or a symmetric positive definite
                matrix, ``(n, n)`` or flat ``(n * n,)`` [N m s / rad] (the parameter's default,
                stored flat: :mod:`~safl.systems.control.feedback_gain`).
            seed: seed of the initial estimates drawn by the compensator (default state).
            initial_estimates: ``theta_0`` (``(num_estimates,)``); if given, ``seed`` is not used.
            measured_task_input: declare the input port ``measured_task_state`` (module
                docstring); off by default.
            compiled: ``True`` (default): the ``float`` instance runs the compiled plan of
                :func:`safl.systems.control.plans.plan_for` when there is one; ``False`` forces
                the numpy path (the same numbers to round-off; the tests' oracle).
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
            compiled: bool = True,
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
            self.compiled = bool(compiled)
            self._is_float = T is float
            self._kin = kinematics if self._is_float else kinematics.to_autodiff()
            self._layout = Layout(n, m, self.num_estimates)

            self._state_port = self.DeclareVectorInputPort("estimated_state", kinematics.num_plant_states)
            self._desired_port = self.DeclareVectorInputPort("desired_trajectory", kinematics.desired_size)
            self._task_port = self.DeclareVectorInputPort("measured_task_state", 2 * m) if measured_task_input else None
            self._has_task_port = self._task_port is not None
            self._declare_gain_parameters(BasicVector_[T])
            if self.num_estimates > 0:
                self.DeclareContinuousState(BasicVector_[T](self._x0))
            self._plan = plan_for(law, compensator, kinematics, compiled=compiled) if self._is_float else None
            if self._plan is not None:  # the parameters packed for the kernel, once per parameter change
                self._declare_packed_parameters(self._plan)
            # the measurement of the numpy path, per context (unchanged while only the estimates change,
            # e.g. in an implicit integrator's finite-difference Jacobian)
            self._meas_cache = self.DeclareCacheEntry(
                "measurement",
                ValueProducer(
                    allocate=lambda: AbstractValue.Make(None),
                    calc=lambda c, v: v.set_value(self._kin.measure(self._state_port.Eval(c))),
                ),
                {self._state_port.ticket()},
            )
            self._cache = cache = self.DeclareCacheEntry(
                "control_solution",
                ValueProducer(
                    allocate=lambda: AbstractValue.Make(None),
                    calc=self._calc_planned if self._plan is not None else self._calc_solution,
                ),
                {self.all_sources_ticket()},
            )
            # (the port calcs read the cache entry directly: they run at every evaluation)
            self._declare_solution_outputs(cache.Eval, n, m)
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
                compiled=other.compiled,
                converter=converter,
            )

        # -------------------------------------------------------------- calc
        def _solution(self, context) -> Solution:
            return self._cache.Eval(context)

        def _calc_estimates(self, context, output):
            if self.num_estimates:
                output.SetFromVector(context.get_continuous_state_vector().CopyToVector())

        def _calc_planned(self, context, abstract_value):
            """The whole evaluation by the plan's kernel (one compiled call for the shipped
            plans); near a singularity, or with a non-finite result, :meth:`_calc_solution`
            (which raises the informative error)."""
            plan = self._plan
            K_r, law_args, comp_args = self._packed_cache.Eval(context)
            out = np.empty(plan.layout.size)
            plan.kernel(
                context.get_time(),
                self._state_port.Eval(context),
                self._desired_port.Eval(context),
                self._task_port.Eval(context) if self._has_task_port else NO_TASK_STATE,
                context.get_continuous_state_vector().get_value() if self.num_estimates else self._x0,
                K_r,
                law_args,
                comp_args,
                *plan.constants,
                out,
            )
            if out[plan.layout.status] != STATUS_OK:
                return self._calc_solution(context, abstract_value)
            abstract_value.set_value(Solution(out, plan.layout))

        def _calc_solution(self, context, abstract_value):
            """The numpy path (:func:`numpy_evaluation`): every scalar type; raises on a
            singular Jacobian or a non-finite result."""
            t = context.get_time() if self._is_float else scalar_value(context.get_time())
            theta = context.get_continuous_state_vector().CopyToVector() if self.num_estimates else self._x0
            meas = self._meas_cache.Eval(context)
            if self._task_port is not None:  # x, xdot from the external sensor
                meas = with_task_state(meas, self._task_port.Eval(context), self.num_task)
            # the laws' coordinates (a pose task: orientation error coordinates, systems/tasks/pose.py)
            meas, desired = self._kin.reduce(meas, self._desired_port.Eval(context))
            K_r, law_params, comp_params = self._gain_parameters(context)
            out = numpy_evaluation(
                self.law, self.compensator, meas, desired, theta, t, K_r, law_params, comp_params, self._layout
            )
            if out[self._layout.status] != STATUS_OK:
                tau = values(out[self._layout.tau])
                bad = "torque" if not np.all(np.isfinite(tau)) else "estimate derivative"
                e = values(out[self._layout.e])
                raise RuntimeError(
                    f"controller diverged at t = {t:.6g} s: non-finite {bad} "
                    f"(q = {values(meas.q)}, |e| = {np.linalg.norm(e):.3g} m)"
                )
            abstract_value.set_value(Solution(out, self._layout))

        def DoCalcTimeDerivatives(self, context, derivatives):
            """Writes the estimates' derivative (the compensator's and the law's) from the cache entry."""
            if not self.num_estimates:  # Drake calls a Python override even without continuous state
                return
            derivatives.SetFromVector(self._cache.Eval(context).state_dot)

    return Impl


#: the ``float`` task-space controller (``TaskSpaceController_[float]``).
TaskSpaceController = TaskSpaceController_[None]
refuse_symbolic(TaskSpaceController_)
