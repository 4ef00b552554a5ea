"""The discrete-time (sampled) task-space controller: the same law and compensator objects
as :class:`~safl.systems.control.controller.TaskSpaceController`, updated by a periodic event.

Every ``T = period_s`` seconds (1 ms by default, the paper's Simulink rate, Section VI)
the controller samples its inputs, computes the torque (15) / (42) / (58) from the
estimates it holds, and advances the estimates over one sample. The torque is held
(zero-order hold) until the next sample; with ``delay_samples = 1`` the torque computed
at ``t_k`` is applied only from ``t_{k+1}`` (a one-sample computation delay). The plant is
integrated continuously by the simulator.

Integration of the adaptation laws over a sample (``scheme``), with the sampled inputs
(``x``, ``xdot``, ``q``, ``v``, ``x_d``, ``xdot_d``, ``xddot_d`` and ``t_k``) held:

- ``"euler"`` (default, what a Simulink discrete integrator does at 1 kHz): explicit
  forward Euler, ``theta_{k+1} = theta_k + T f(theta_k, y_k)``, where ``f`` is the
  compensator's (16)-(18) and the law's own derivative (e.g. (43)), each already passed
  through the smooth projection;
- ``"rk4"``: the classical Runge-Kutta 4 step of ``theta' = f(theta, y_k)`` with the
  input held over the sample ("exact-hold" RK: exact up to O(T^5) for the held input).

The torque at ``t_k`` uses ``theta_k`` (the estimate available when the sample arrives).

Discrete state layout: ``[theta (num_estimates); tau_applied (n); tau_pending (n);
r_k (n); sigma_k (1)]``, followed with ``quadrature=True`` by the running integrals
``[int |e|^2 dt, int |tau|^2 dt]``. A second discrete group holds a copy of
``tau_applied``, so that ``actuation`` is a state output port (evaluated by Drake, not by a
Python callback, at every plant step); :meth:`SampledTaskSpaceController.write_state`
sets both.

The running integrals (``quadrature=True``) make a loop around a discrete plant free of
continuous state, so the simulator only steps from event to event (no integrator, no
per-step evaluation of ``squared_norms``; benchmarks/README.md). Each update at ``t_k``
adds the sample ``[t_k, t_k + T]``: ``T |e_k|^2`` with the error ``e_k`` the update
samples (the one its torque is computed from) and ``T |tau_applied|^2`` with the torque
held over that sample (exact for the zero-order hold). Beside a discrete
``MultibodyPlant`` (default ``use_sampled_output_ports``) or a
:class:`~safl.systems.engines.mujoco_plant.MujocoPlant` the plant's step at ``t_k`` (an unrestricted
update) is applied before this update, so ``e_k = x_d(t_k) - x(q_{k+1})``: the state after the step,
the desired point of ``t_k`` (docs/drake-pitfalls.md). Before the update at ``t_k`` the state holds the
integrals over ``[0, t_k]``; the simulator leaves the update at the final time to the next
``AdvanceTo``, so at the end of a run they are the integrals over the whole run. They are
the output ``quadrature``.

With ``measured_task_input=True`` the optional input ``measured_task_state`` (``[x; xdot]``
from :class:`~safl.systems.sim_to_real.sensors.TaskSpaceSensor`) replaces the kinematics' ``x`` and
``xdot`` at each sample and in ``task_error`` / ``task_position``.

Ports and accessors are those of ``TaskSpaceController`` (it drops into
:mod:`safl.systems.closed_loop`). ``actuation``, ``r``, ``sigma_min`` and ``estimates``
come from the discrete state (held between samples, no direct feedthrough);
``task_error`` and ``task_position`` are evaluated continuously from the inputs, and
``squared_norms = [|e(t)|^2, |tau_applied|^2]`` so that the quadrature of the closed loop
integrates the (measured) error between samples too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, EventStatus, LeafSystem, ValueProducer
from safl.systems.control.compensators import Compensator
from safl.systems.control.controller import numpy_evaluation
from safl.systems.control.kernels.steps import euler_update
from safl.systems.control.laws import TaskLaw
from safl.systems.control.plans import NO_TASK_STATE, STATUS_OK, Layout, SampledLayout, plan_for, task_error_chain
from safl.systems.control.ports import PORTS, LawCompensatorPorts, TaskSpacePorts
from safl.systems.tasks.kinematics import EndEffectorKinematics, with_task_state

#: integration schemes of the adaptation over one sample
SCHEMES = ("euler", "rk4")

_SUCCEEDED = EventStatus.Succeeded()  # returned by every periodic update (one object, not one per sample)


def _checked_period(period: float) -> float:
    """``period`` as a ``float`` after the check of a sampling step [s] (finite, > 0)."""
    T = float(period)
    if not (np.isfinite(T) and T > 0):
        raise ValueError(f"period: must be a finite step > 0 s, got {period}")
    return T


def _check_sampling(period_s: float, delay_samples: int) -> None:
    if not (np.isfinite(period_s) and period_s > 0):
        raise ValueError(f"period_s: must be a finite value > 0 s, got {period_s}")
    if delay_samples not in (0, 1):
        raise ValueError(f"delay_samples: expected 0 or 1, got {delay_samples!r}")


@dataclass
class _Meas:
    e: np.ndarray
    x: np.ndarray


def rk4_step(theta: np.ndarray, k1: np.ndarray, rate, T: float) -> np.ndarray:
    """The classical Runge-Kutta 4 step of ``theta' = rate(theta)`` over ``T`` with the
    input held (``k1 = rate(theta)`` already known)."""
    k2 = rate(theta + 0.5 * T * k1)
    k3 = rate(theta + 0.5 * T * k2)
    k4 = rate(theta + T * k3)
    return theta + (T / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


class SampledTaskSpaceController(LawCompensatorPorts, LeafSystem):
    """Sampled ``tau = J_e^T e + K_r r + u_comp`` (see the module docstring).

    Args:
        kinematics, law, compensator, K_r: as for ``TaskSpaceController`` (the same
            objects may be shared: they hold no per-run state).
        period_s: sampling period ``T`` [s], > 0.
        delay_samples: 0 (torque applied at the sample it was computed on) or 1 (applied
            one sample later; zero torque during the first sample).
        scheme: ``"euler"`` or ``"rk4"`` (adaptation over a sample, module docstring).
        initial_estimates: ``theta_0``, shape ``(num_estimates,)``; if ``None`` it is
            drawn from ``seed`` exactly as ``TaskSpaceController`` does.
        seed: seed of the initial estimates (ignored if ``initial_estimates`` is given).
        measured_task_input: declare the optional input ``measured_task_state`` (module
            docstring); off by default.
        quadrature: keep the running integrals ``[int |e|^2, int |tau|^2]`` in the
            discrete state and declare the output ``quadrature`` (module docstring); off
            by default.
        parameter_defaults: ``(law parameters, compensator parameters)``: the defaults of
            those numeric parameters instead of the parts' own (``None`` entries: the
            part's); :meth:`from_continuous` passes a context's values.
        compiled: ``False`` forces the numpy path (as for ``TaskSpaceController``).

    Gains are Drake numeric parameters (``K_r``, the law's, the compensator's; see
    :meth:`get_parameter_names`, :meth:`set_gain`), read from the context at every sample.

    Raises:
        ValueError: non-positive or non-finite ``period_s``, ``delay_samples`` not 0/1,
            unknown ``scheme``, wrong ``K_r`` or ``initial_estimates`` shape.
    """

    def __init__(
        self,
        kinematics: EndEffectorKinematics,
        law: TaskLaw,
        compensator: Compensator,
        K_r,
        *,
        period_s: float = 1e-3,
        delay_samples: int = 0,
        scheme: str = "euler",
        initial_estimates: np.ndarray | None = None,
        seed: int = 0,
        measured_task_input: bool = False,
        quadrature: bool = False,
        parameter_defaults: tuple | None = None,
        compiled: bool = True,
    ):
        LeafSystem.__init__(self)
        _check_sampling(period_s, delay_samples)
        if scheme not in SCHEMES:
            raise ValueError(f"scheme: expected one of {list(SCHEMES)}, got {scheme!r}")
        self._set_up_parts(kinematics, law, compensator, K_r, seed, initial_estimates)
        n, m = self.num_joints, self.num_task
        self.period_s = float(period_s)
        self.delay_samples = int(delay_samples)
        self.scheme = scheme
        self.compiled = bool(compiled)
        self.has_quadrature = bool(quadrature)
        self.has_measured_task_input = bool(measured_task_input)
        self._layout = Layout(n, m, self.num_estimates)  # of one evaluation
        self.state_layout = L = SampledLayout(self.num_estimates, n, self.has_quadrature)  # of the discrete state
        self._declare_gain_parameters(BasicVector, parameter_defaults)
        self._plan = plan_for(law, compensator, kinematics, compiled=compiled)
        if self._plan is not None:
            self._declare_packed_parameters(self._plan)
        # the whole Euler sample as one kernel call when the plan has one
        self._euler = self._plan.euler if self._plan is not None and scheme == "euler" else None
        self._euler_tail = (self.period_s, self.delay_samples, int(self.has_quadrature))
        if self._euler is not None:  # the kernel's constants, then the sampling's
            self._euler_constants = (*self._plan.constants, *self._euler_tail)
        self._tau_slice = L.tau_applied
        self._chain = task_error_chain(kinematics, compiled=compiled, task_sensor=measured_task_input)
        xd0 = np.zeros(L.size)
        xd0[L.theta] = self._x0
        xd0[L.sigma] = np.nan
        self._xd = self.DeclareDiscreteState(BasicVector(xd0))
        self._tau_group = self.DeclareDiscreteState(BasicVector(np.zeros(n)))  # = tau_applied, for `actuation`
        self._i_xd, self._i_tau_group = int(self._xd), int(self._tau_group)
        self._state_port = self.DeclareVectorInputPort("estimated_state", kinematics.num_plant_states)
        self._desired_port = self.DeclareVectorInputPort("desired_trajectory", kinematics.desired_size)
        self._task_port = self.DeclareVectorInputPort("measured_task_state", 2 * m) if measured_task_input else None
        self.DeclarePeriodicDiscreteUpdateEvent(self.period_s, 0.0, self._periodic_update)
        self._meas_cache = self.DeclareCacheEntry(
            "measured_error",
            ValueProducer(allocate=lambda: AbstractValue.Make(None), calc=self._calc_meas),
            {self.all_input_ports_ticket()},
        )
        held = {self.xd_ticket()}
        ne = self.num_estimates
        self._actuation_port = self.DeclareStateOutputPort("actuation", self._tau_group)
        self._error_port = self.DeclareVectorOutputPort(
            "task_error", m, lambda c, o: o.SetFromVector(self._meas_cache.Eval(c).e), {self.all_input_ports_ticket()}
        )
        self._r_port = self.DeclareVectorOutputPort("r", n, lambda c, o: o.SetFromVector(self._held(c)[L.r]), held)
        self._x_port = self.DeclareVectorOutputPort(
            "task_position",
            m,
            lambda c, o: o.SetFromVector(self._meas_cache.Eval(c).x),
            {self.all_input_ports_ticket()},
        )
        self._estimates_port = self.DeclareVectorOutputPort(
            "estimates", ne, lambda c, o: o.SetFromVector(self._held(c)[L.theta]), held
        )
        self._norms_port = self.DeclareVectorOutputPort(
            "squared_norms", 2, self._calc_norms, {self.all_input_ports_ticket(), self.xd_ticket()}
        )
        self._sigma_port = self.DeclareVectorOutputPort(
            "sigma_min", 1, lambda c, o: o.SetAtIndex(0, self._held(c)[L.sigma]), held
        )
        # for loggers: the whole discrete state (evaluated by Drake, no Python callback) and
        # [e; x] in one evaluation of the measurement cache (benchmarks/README.md, simulate's speed)
        self._controller_state_port = self.DeclareStateOutputPort("controller_state", self._xd)
        self._task_pair_port = self.DeclareVectorOutputPort(
            "task_error_and_position", 2 * m, self._calc_task_pair, {self.all_input_ports_ticket()}
        )
        self._quadrature_port = None
        if quadrature:
            self._quadrature_port = self.DeclareVectorOutputPort(
                "quadrature", 2, lambda c, o: o.SetFromVector(self._held(c)[L.integrals]), held
            )

    @classmethod
    def from_continuous(
        cls,
        controller,
        *,
        context=None,
        period_s: float = 1e-3,
        delay_samples: int = 0,
        scheme: str = "euler",
        quadrature: bool = False,
    ) -> "SampledTaskSpaceController":
        """The sampled twin of a ``TaskSpaceController``: same law, compensator, initial
        estimates and compiled/numpy choice. Its gains (the defaults of its numeric
        parameters) are those of ``context`` (the continuous controller's own context:
        gains changed there with :meth:`set_gain` are kept) or, with ``context=None``, the
        continuous controller's defaults."""
        if context is None:
            K_r, law_params, comp_params = controller.K_r, None, None
        else:
            K_r, law_params, comp_params = (
                None if p is None else np.array(p, dtype=float) for p in controller._gain_parameters(context)
            )
        s = cls(
            controller.kinematics,
            controller.law,
            controller.compensator,
            K_r,
            period_s=period_s,
            delay_samples=delay_samples,
            scheme=scheme,
            initial_estimates=controller.initial_estimates(),
            measured_task_input=getattr(controller, "has_measured_task_input", False),
            quadrature=quadrature,
            parameter_defaults=(law_params, comp_params),
            compiled=getattr(controller, "compiled", True),
        )
        s.set_name(f"sampled_{controller.get_name()}")
        return s

    def get_output_port_controller_state(self):
        """Output ``controller_state``: the discrete state (layout :attr:`state_layout`: ``[theta;
        tau_applied; tau_pending; r; sigma]`` and, with ``quadrature``, the running integrals),
        a state output port (evaluated without a Python callback: the closed loop logs ``r``,
        ``sigma_min`` and ``estimates`` from it)."""
        return self._controller_state_port

    def get_output_port_task_error_and_position(self):
        """Output ``task_error_and_position``: ``[e; x]``, shape ``(2 m,)`` [m] (the outputs
        ``task_error`` and ``task_position`` from one evaluation)."""
        return self._task_pair_port

    def get_output_port_quadrature(self):
        """Output ``quadrature``: ``[int |e|^2 dt, int |tau|^2 dt]`` over ``[0, t_k]``
        [m^2 s, N^2 m^2 s] (``quadrature=True`` only; module docstring)."""
        if self._quadrature_port is None:
            raise RuntimeError(f"{self.get_name()}: built without quadrature=True, it has no 'quadrature' output")
        return self._quadrature_port

    # ------------------------------------------------------------------ calc
    def write_state(self, context, state: np.ndarray) -> None:
        """Sets this controller's discrete state in ``context`` to ``state`` (the layout
        :attr:`state_layout`, as :meth:`step` returns it), the copy of ``tau_applied``
        behind ``actuation`` with it."""
        state = np.asarray(state, dtype=float)
        size = self.state_layout.size
        if state.shape != (size,):
            raise ValueError(
                f"state: expected shape ({size},) (the layout of systems/control/sampled.py), got {state.shape}"
            )
        context.get_mutable_discrete_state(self._xd).SetFromVector(state)
        context.get_mutable_discrete_state(self._tau_group).SetFromVector(state[self.state_layout.tau_applied])

    def write_estimates(self, context, theta: np.ndarray) -> None:
        """Sets the estimates (the first ``num_estimates`` entries of the discrete state) in
        this controller's ``context``; the held torques and the rest are kept."""
        xd = context.get_discrete_state(self._xd).CopyToVector()
        xd[self.state_layout.theta] = theta
        context.get_mutable_discrete_state(self._xd).SetFromVector(xd)

    def _held(self, context) -> np.ndarray:
        return context.get_discrete_state(self._xd).get_value()

    def _calc_meas(self, context, abstract_value):
        if self._chain is not None:  # compiled kinematics (no external sensor; plans.task_error_chain)
            m = self.num_task
            out = np.empty(2 * m)
            task_error, _, ci, cf = self._chain
            task_error(self._state_port.Eval(context), self._desired_port.Eval(context), ci, cf, out)
            abstract_value.set_value(_Meas(e=out[:m], x=out[m:]))
            return
        meas = self.kinematics.measure(self._state_port.Eval(context))
        if self._task_port is not None:  # x, xdot from the external sensor
            meas = with_task_state(meas, self._task_port.Eval(context), self.num_task)
        meas, desired = self.kinematics.reduce(meas, self._desired_port.Eval(context))
        x_d = desired[: self.num_task]
        abstract_value.set_value(_Meas(e=x_d - meas.x, x=meas.x))  # (7)

    def _calc_task_pair(self, context, output):
        if self._chain is not None:  # the compiled kernel writes [e; x] straight into the output
            task_error, _, ci, cf = self._chain
            task_error(
                self._state_port.Eval(context), self._desired_port.Eval(context), ci, cf, output.get_mutable_value()
            )
            return
        meas = self._meas_cache.Eval(context)
        out, m = output.get_mutable_value(), self.num_task
        out[:m] = meas.e
        out[m:] = meas.x

    def _calc_norms(self, context, output):
        if self._chain is not None:  # one compiled call, written into the output (no measurement cache entry)
            _, squared_norms, ci, cf = self._chain
            squared_norms(
                self._state_port.Eval(context),
                self._desired_port.Eval(context),
                self._held(context),
                self.state_layout.tau_applied.start,
                ci,
                cf,
                output.get_mutable_value(),
            )
            return
        e = self._meas_cache.Eval(context).e
        tau = self._held(context)[self.state_layout.tau_applied]
        output.SetFromVector(np.array([e @ e, tau @ tau]))

    def default_gains(self) -> tuple:
        """``(K_r, law parameters or None, compensator parameters or None)``: the defaults of
        the numeric parameters (what :meth:`step` uses without ``gains``)."""
        return self._gain_defaults

    def _evaluate(self, theta, plant_state, desired, t, task_state, gains, packed) -> np.ndarray:
        """One evaluation at the held sample (the buffer of :class:`~safl.systems.control.plans.Layout`):
        the plan's kernel, or (without a plan, or when the kernel reports a singular
        Jacobian or a non-finite result) :func:`~safl.systems.control.controller.numpy_evaluation`,
        which raises near a singularity."""
        plan = self._plan
        if plan is not None:
            out = np.empty(plan.layout.size)
            task = NO_TASK_STATE if task_state is None else np.asarray(task_state, dtype=float)
            plan.kernel(t, plant_state, desired, task, theta, *packed, *plan.constants, out)
            if out[plan.layout.status] == STATUS_OK:
                return out
        meas = self.kinematics.measure(plant_state)
        if task_state is not None:
            meas = with_task_state(meas, task_state, self.num_task)
        meas, desired = self.kinematics.reduce(meas, desired)
        return numpy_evaluation(self.law, self.compensator, meas, desired, theta, t, *gains, self._layout)

    def step(
        self,
        state: np.ndarray,
        plant_state: np.ndarray,
        desired: np.ndarray,
        t: float,
        measured_task_state: np.ndarray | None = None,
        gains: tuple | None = None,
        period: float | None = None,
    ) -> np.ndarray:
        """One sample: the discrete state after the update at ``t`` (pure function; used by
        the periodic event and by tests). ``measured_task_state`` (``[x; xdot]``), if given,
        replaces the kinematics' ``x`` and ``xdot``; ``gains = (K_r, law parameters,
        compensator parameters)`` (``None``: :meth:`default_gains`). The plan's kernel runs
        when there is one (the same numbers to round-off; the numpy path raises the
        errors). ``period``: the step ``T`` [s] the adaptation (and the quadrature) advances
        by (``None``: ``period_s``; a loop that skipped samples passes the elapsed time since
        the sample before, e.g. ``safl drive`` answering the newest of several statuses)."""
        gains = self.default_gains() if gains is None else gains
        packed = None if self._plan is None else self._plan.pack(*gains)
        L, lay = self.state_layout, self._layout
        T = self.period_s if period is None else _checked_period(period)
        state = np.asarray(state, dtype=float)
        theta = np.ascontiguousarray(state[L.theta])
        y = measured_task_state
        buf = self._evaluate(theta, plant_state, desired, t, y, gains, packed)
        new = np.empty_like(state)
        if buf[lay.status] == STATUS_OK and (self.scheme == "euler" or self.num_estimates == 0):
            euler_update(
                state, buf, self.num_joints, self.num_task, T, self.delay_samples, int(self.has_quadrature), new
            )
            return new
        if buf[lay.status] == STATUS_OK:  # rk4
            theta_next = rk4_step(
                theta,
                buf[lay.state_dot],
                lambda th: self._evaluate(th, plant_state, desired, t, y, gains, packed)[lay.state_dot],
                T,
            )
        else:  # a non-finite evaluation: raised below
            theta_next = theta + T * buf[lay.state_dot]
        tau = buf[lay.tau]
        if not (np.all(np.isfinite(tau)) and np.all(np.isfinite(theta_next))):
            raise RuntimeError(
                f"sampled controller diverged at t = {t:.6g} s: non-finite "
                f"{'torque' if not np.all(np.isfinite(tau)) else 'estimate'} "
                f"(q = {self.kinematics.measure(plant_state).q})"
            )
        new[L.theta] = theta_next
        new[L.tau_applied] = tau if self.delay_samples == 0 else state[L.tau_pending]
        new[L.tau_pending] = tau
        new[L.r] = buf[lay.r]
        new[L.sigma] = buf[lay.sigma]
        if self.has_quadrature:  # the sample [t_k, t_k + T]: the sampled |e_k|^2, the torque held over it
            i = L.integrals.start
            held = state[L.tau_applied]
            new[i] = state[i] + T * buf[lay.norms.start]
            new[i + 1] = state[i + 1] + T * float(held @ held)
        return new

    def compiled_update(self):
        """The whole periodic update as one compiled call, for a loop that holds the discrete
        state itself (``safl drive``): ``update(state, plant_state, desired, new, period) ->
        status`` writes into ``new`` the state after the sample, as the periodic event does
        with the default gains (``STATUS_OK``; anything else: use the event, which raises the
        errors), the adaptation advanced by ``period`` [s] (the event's ``period_s``, or the
        time elapsed since the last update when samples were skipped: the explicit Euler step
        over that interval, as :meth:`step` with ``period``). ``None`` when the controller
        has no compiled Euler route or reads a task sensor."""
        if self._euler is None or self._task_port is not None:
            return None
        packed = self._plan.pack(*self.default_gains())
        euler, head = self._euler, (*packed, *self._plan.constants)
        delay, quadrature = self.delay_samples, int(self.has_quadrature)

        def update(state, plant_state, desired, new, period) -> int:
            return euler(state, plant_state, desired, NO_TASK_STATE, *head, period, delay, quadrature, new)

        return update

    def _periodic_update(self, context, discrete_state):
        # (called at every sample: the fast path keeps its Python work to a few calls)
        if self._euler is not None:  # the whole update compiled, into the next state
            new = discrete_state.get_mutable_value(self._i_xd)
            status = self._euler(
                context.get_discrete_state(self._xd).get_value(),
                self._state_port.Eval(context),
                self._desired_port.Eval(context),
                NO_TASK_STATE if self._task_port is None else self._task_port.Eval(context),
                *self._packed_cache.Eval(context),
                *self._euler_constants,
                new,
            )
            if status == STATUS_OK:
                discrete_state.get_mutable_value(self._i_tau_group)[:] = new[self._tau_slice]
                return _SUCCEEDED
        new = self.step(
            self._held(context),
            self._state_port.Eval(context),
            self._desired_port.Eval(context),
            context.get_time(),
            None if self._task_port is None else self._task_port.Eval(context),
            self._gain_parameters(context),
        )
        discrete_state.get_mutable_vector(self._xd).SetFromVector(new)
        discrete_state.get_mutable_vector(self._tau_group).SetFromVector(new[self.state_layout.tau_applied])
        return _SUCCEEDED


class SampleHold(LeafSystem):
    """Samples its input every ``period_s`` and holds it; ``delay_samples = 1`` outputs the
    previous sample instead. Before the first sample (and, delayed, during the first
    interval) it outputs the first sample, so no artificial zero state is ever seen.

    Ports: ``u`` -> ``y`` (``size``,). Discrete state ``[latest; previous; count]``.
    """

    def __init__(self, size: int, period_s: float, delay_samples: int = 0):
        LeafSystem.__init__(self)
        self.size, self.delay_samples = int(size), int(delay_samples)
        self._xd = self.DeclareDiscreteState(BasicVector(np.zeros(2 * self.size + 1)))
        self._u = self.DeclareVectorInputPort("u", self.size)
        self._y = self.DeclareVectorOutputPort("y", self.size, self._calc)
        self.DeclarePeriodicDiscreteUpdateEvent(float(period_s), 0.0, self._update)

    def _calc(self, context, output):
        x = context.get_discrete_state(self._xd).get_value()
        n, count = self.size, x[-1]
        if count < 1:
            output.SetFromVector(self._u.Eval(context))
        elif self.delay_samples == 0 or count < 2:
            output.SetFromVector(x[:n])
        else:
            output.SetFromVector(x[n : 2 * n])

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._xd).get_value()
        n = self.size
        discrete_state.get_mutable_vector(self._xd).SetFromVector(
            np.concatenate([self._u.Eval(context), x[:n], [x[-1] + 1]])
        )
        return EventStatus.Succeeded()


class SampledStatelessController(TaskSpacePorts, Diagram):
    """Sampled version of a controller system *without* adaptive state (e.g. the
    ``computed-torque`` reference), which has no separate law/compensator to wrap.

    Its inputs ``estimated_state`` and ``desired_trajectory`` are sampled every ``T`` by
    :class:`SampleHold` systems (``delay_samples = 1``: the previous sample), so the
    stateless controller's torque is a function of the held sample: exactly a sampled
    controller with its torque held. Unlike
    :class:`SampledTaskSpaceController`, ``task_error`` is also the held sample's.
    Same port names and accessors as the wrapped controller.
    """

    def __init__(self, controller, *, period_s: float = 1e-3, delay_samples: int = 0):
        Diagram.__init__(self)
        if getattr(controller, "num_estimates", 0):
            raise ValueError(
                f"controller '{controller.get_name()}': has {controller.num_estimates} adaptive "
                f"states; use SampledTaskSpaceController"
            )
        _check_sampling(period_s, delay_samples)
        self.inner = controller
        self.period_s, self.delay_samples = float(period_s), int(delay_samples)
        for name in ("kinematics", "num_joints", "num_task", "num_estimates"):
            setattr(self, name, getattr(controller, name))
        b = DiagramBuilder()
        b.AddSystem(controller)
        for name in ("estimated_state", "desired_trajectory"):
            port = controller.GetInputPort(name)
            hold = b.AddNamedSystem(f"hold_{name}", SampleHold(port.size(), self.period_s, delay_samples))
            b.ExportInput(hold.get_input_port(), name)
            b.Connect(hold.get_output_port(), port)
        for _, name, is_input in PORTS:
            if not is_input:
                b.ExportOutput(controller.GetOutputPort(name), name)
        b.BuildInto(self)
        self._keep_port_handles_by_name()
        self.set_name(f"sampled_{controller.get_name()}")

    def get_parameter_names(self) -> dict[int, tuple[str, ...]]:
        """The inner controller's numeric parameters (index in the inner's context)."""
        return self.inner.get_parameter_names()

    def set_gain(self, context, name: str, value: float) -> None:
        """Sets the inner controller's parameter ``name`` in this diagram's ``context``."""
        self.inner.set_gain(self.GetMutableSubsystemContext(self.inner, context), name, value)

    def initial_estimates(self) -> np.ndarray:
        """The inner controller's estimates (none for a stateless controller)."""
        return self.inner.initial_estimates()

    def estimate_bounds(self):
        """The inner controller's projection box (``None`` without estimates)."""
        return self.inner.estimate_bounds()
