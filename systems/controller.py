"""The task-space AFL controller as a Drake ``LeafSystem``.

``TaskSpaceController`` composes a task-space law (``laws.py``: how e, r and the Jacobian
of ``J^T e`` are formed, with optional kinematic estimates) and a compensator
(``compensators.py``: the adaptive term). Its continuous state is
``[compensator state (w_hat, p_hat, Delta_hat); law state (Phi_hat_J)]``, integrated by
the simulator's integrator. The torque is (15) / (42) / (58):

.. math::  \\tau = J_e^T e + K_r r + u_{\\mathrm{comp}}.

Ports (all vector-valued):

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
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from safl.systems.compensators import Compensator
from safl.systems.kinematics import EndEffectorKinematics, TaskMeasurement
from safl.systems.laws import TaskLaw
from safl.systems.ports import LawCompensatorPorts


@dataclass
class ControlSolution:
    """Everything computed once per evaluation (the cache entry's value)."""

    tau: np.ndarray
    e: np.ndarray
    r: np.ndarray
    x: np.ndarray
    state_dot: np.ndarray
    sigma_min: float
    squared_norms: np.ndarray | None = None  # [|e|^2, |tau|^2], filled by TaskSpaceController


def with_task_state(meas: TaskMeasurement, task_state: np.ndarray, m: int) -> TaskMeasurement:
    """``meas`` with ``x``, ``xdot`` replaced by ``task_state = [x; xdot]`` (``(2 m,)``); ``q``,
    ``v`` and ``J`` are kept."""
    y = np.asarray(task_state, dtype=float)
    return replace(meas, x=y[:m].copy(), xdot=y[m:2 * m].copy())


def _fused_kernel(law, compensator, n: int, m: int):
    """``(kernel, params)`` of the fused known-Jacobian + AFL fast path, or ``None`` when it
    does not apply (another law or compensator, numpy backend, or ``m != 2`` / ``n != 2``)."""
    from safl.systems.compensators import SelfAdjustingFuzzy
    from safl.systems.laws import KnownJacobianLaw

    if not (type(law) is KnownJacobianLaw and type(compensator) is SelfAdjustingFuzzy):
        return None
    if getattr(compensator, "_kernel", None) is None or n != 2 or m != 2 or law.num_states != 0:
        return None
    from safl.systems.fuzzy_kernels import KNOWN_HEADER, known_afl_step

    if np.asarray(law.alpha).shape != (2,):
        return None
    return known_afl_step, compensator._kernel_params, KNOWN_HEADER


class TaskSpaceController(LawCompensatorPorts, LeafSystem):
    """Task-space controller ``tau = J_e^T e + K_r r + u_comp`` (see module docstring).

    Args:
        kinematics: where x, xdot, J and the joint states are read from the plant state.
        law: the task-space law (e.g. :class:`~safl.systems.laws.KnownJacobianLaw`).
        compensator: the adaptive term (e.g. :class:`~safl.systems.compensators.SelfAdjustingFuzzy`).
        K_r: diagonal of ``K_r``, shape ``(n,)`` [N m s / rad].
        seed: seed of the initial estimates drawn by the compensator (default state).
        initial_estimates: ``theta_0`` (``(num_estimates,)``); if given, ``seed`` is not used.
        measured_task_input: declare the input port ``measured_task_state`` (module
            docstring); off by default (the general, non-fused path is used when on).
    """

    def __init__(self, kinematics: EndEffectorKinematics, law: TaskLaw, compensator: Compensator,
                 K_r, seed: int = 0, *, initial_estimates: np.ndarray | None = None,
                 measured_task_input: bool = False):
        LeafSystem.__init__(self)
        self._set_up_parts(kinematics, law, compensator, K_r, seed, initial_estimates)
        n, m = self.num_joints, self.num_task
        self.has_measured_task_input = bool(measured_task_input)
        self._fused = None if measured_task_input else _fused_kernel(law, compensator, n, m)

        self._state_port = self.DeclareVectorInputPort("estimated_state", kinematics.num_plant_states)
        self._desired_port = self.DeclareVectorInputPort("desired_trajectory", 3 * m)
        self._task_port = self.DeclareVectorInputPort("measured_task_state", 2 * m) if measured_task_input else None
        if self.num_estimates > 0:
            self.DeclareContinuousState(BasicVector(self._x0))
        self._cache = self.DeclareCacheEntry(
            "control_solution",
            ValueProducer(allocate=lambda: AbstractValue.Make(None), calc=self._calc_solution),
            {self.all_sources_ticket()})
        self._actuation_port = self.DeclareVectorOutputPort(
            "actuation", n, lambda c, o: o.SetFromVector(self._solution(c).tau))
        self._error_port = self.DeclareVectorOutputPort(
            "task_error", m, lambda c, o: o.SetFromVector(self._solution(c).e))
        self._r_port = self.DeclareVectorOutputPort(
            "r", n, lambda c, o: o.SetFromVector(self._solution(c).r))
        self._x_port = self.DeclareVectorOutputPort(
            "task_position", m, lambda c, o: o.SetFromVector(self._solution(c).x))
        self._estimates_port = self.DeclareVectorOutputPort(
            "estimates", max(self.num_estimates, 0), self._calc_estimates, {self.all_state_ticket()})
        self._norms_port = self.DeclareVectorOutputPort("squared_norms", 2, self._calc_squared_norms)
        self._sigma_port = self.DeclareVectorOutputPort(
            "sigma_min", 1, lambda c, o: o.SetAtIndex(0, self._solution(c).sigma_min))

    # ------------------------------------------------------------------ calc
    def _solution(self, context) -> ControlSolution:
        return self._cache.Eval(context)

    def _calc_estimates(self, context, output):
        if self.num_estimates:
            output.SetFromVector(context.get_continuous_state_vector().CopyToVector())

    def _calc_squared_norms(self, context, output):
        sol = self._solution(context)
        if sol.squared_norms is not None:
            output.SetFromVector(sol.squared_norms)
        else:  # a ControlSolution made elsewhere (e.g. by a subclass)
            output.SetFromVector([sol.e @ sol.e, sol.tau @ sol.tau])

    def _calc_solution(self, context, abstract_value):
        t = context.get_time()
        plant_state = self._state_port.Eval(context)
        desired = self._desired_port.Eval(context)
        m = self.num_task
        if self.num_estimates:
            theta = context.get_continuous_state_vector().CopyToVector()
        else:
            theta = self._x0
        meas = self.kinematics.measure(plant_state)
        if self._task_port is not None:  # x, xdot from the external sensor
            meas = with_task_state(meas, self._task_port.Eval(context), m)
        if self._fused is not None:
            sol = self._fused_solution(meas, desired, theta)
            if sol is not None:
                abstract_value.set_value(sol)
                return
        x_d, xdot_d, xddot_d = desired[:m], desired[m:2 * m], desired[2 * m:]
        law = self.law.evaluate(meas, x_d, xdot_d, theta[self._nc:], t)
        chi = np.concatenate([meas.x, meas.xdot, x_d, xdot_d, xddot_d])
        u, comp_dot = self.compensator.evaluate(theta[: self._nc], chi, law.r)
        tau = law.J_e.T @ law.e + self.K_r * law.r + u  # (15), (42), (58)
        state_dot = np.concatenate([comp_dot, law.theta_dot])
        if not (np.all(np.isfinite(tau)) and np.all(np.isfinite(state_dot))):
            raise RuntimeError(
                f"controller diverged at t = {t:.6g} s: non-finite "
                f"{'torque' if not np.all(np.isfinite(tau)) else 'estimate derivative'} "
                f"(q = {meas.q}, |e| = {np.linalg.norm(law.e):.3g} m)")
        abstract_value.set_value(ControlSolution(tau=tau, e=law.e, r=law.r, x=meas.x, state_dot=state_dot,
                                                 sigma_min=law.sigma_min,
                                                 squared_norms=np.array([law.e @ law.e, tau @ tau])))

    def _fused_solution(self, meas, desired, theta) -> ControlSolution | None:
        """Known-Jacobian law + AFL compensator in one compiled call
        (:func:`safl.systems.fuzzy_kernels.known_afl_step`); the same numbers as the
        general path to round-off. Returns ``None`` (use the general path, which raises the
        informative errors) when ``J`` is too close to singular or a value is not finite."""
        kernel, kp, header = self._fused
        law = self.law
        out = np.empty(header + self._nc)
        kernel(meas.x, meas.xdot, meas.J, meas.v, desired, law.alpha, self.K_r, theta, kp.iparams, kp.fparams,
               kp.bounds, kp.fixed, out)
        sigma = float(out[6])
        if not (sigma >= law.min_sigma and out[9] == 1.0):
            return None
        return ControlSolution(tau=out[0:2], e=out[2:4], r=out[4:6], x=meas.x, state_dot=out[header:],
                               sigma_min=sigma, squared_norms=out[7:9])

    def DoCalcTimeDerivatives(self, context, derivatives):
        if not self.num_estimates:  # docs/drake-pitfalls.md: still called without continuous state
            return
        derivatives.get_mutable_vector().SetFromVector(self._solution(context).state_dot)
