"""The port interface shared by every task-space controller of safl.

Each controller (continuous ``TaskSpaceController``, ``SampledTaskSpaceController``,
the comparison controllers, the computed-torque reference) declares the same named ports
and keeps their handles in the attributes below; this mixin gives them the Drake-style
accessors, so that a scenario can swap controllers by name.

Inputs: ``estimated_state`` (plant ``[q; v]``), ``desired_trajectory``
(``[x_d; xdot_d; xddot_d]``). Outputs: ``actuation``, ``task_error``, ``r``,
``task_position``, ``estimates``, ``squared_norms`` (``[|e|^2, |tau|^2]``), ``sigma_min``.

Why one packed ``desired_trajectory`` and not Drake's ``desired_state`` +
``desired_acceleration`` (``InverseDynamicsController``): Drake's pair is a *joint-space*
convention (``[q_d; v_d]`` of size ``2 n`` and ``vdot_d`` of size ``n``), while every
controller here tracks a *task-space* reference of ``3 m`` numbers, all three of which
enter the law at once (``x_d``, ``xdot_d`` in (7)-(9) and all three in the fuzzy input
``chi`` of (13)). Drake's ``TrajectorySource(trajectory, output_derivative_order=2)``
produces exactly this packing (value, first and second derivative stacked), so a
``PiecewisePolynomial`` of ``x_d(t)`` connects without an adapter, and one port keeps the
three signals sampled together (a sampled controller holds them as one vector). The
choice is the same for every controller of safl. A diagram that has a
``desired_state``/``desired_acceleration`` pair in task coordinates joins them with a
``Multiplexer([2 m, m])``.

Parameters and random initial estimates (:class:`LawCompensatorPorts`): the gains are
Drake numeric parameters of the context; :func:`set_random_context` randomizes a whole
diagram's context and draws every safl controller's initial estimates from the same
``RandomGenerator``. (pydrake 1.51 gives a Python ``LeafSystem`` no hook into
``SetRandomState``: an override is never called by ``System.SetRandomContext``, so the
controllers' random draw is this explicit step.)
"""

from __future__ import annotations

import numpy as np
from safl.systems.control.feedback_gain import gain_problem, is_matrix
from safl.systems.control.projection import BoxBounds

#: (attribute, port name, is input) of the shared interface.
PORTS = (
    ("_state_port", "estimated_state", True),
    ("_desired_port", "desired_trajectory", True),
    ("_actuation_port", "actuation", False),
    ("_error_port", "task_error", False),
    ("_r_port", "r", False),
    ("_x_port", "task_position", False),
    ("_estimates_port", "estimates", False),
    ("_norms_port", "squared_norms", False),
    ("_sigma_port", "sigma_min", False),
)


class TaskSpacePorts:
    """Accessors for the ports a task-space controller stores as ``self._*_port``."""

    def _keep_port_handles_by_name(self) -> None:
        """Sets the ``_*_port`` handles from the ports' names (for a ``Diagram`` that
        exports the interface of an inner controller)."""
        for attr, name, is_input in PORTS:
            setattr(self, attr, self.GetInputPort(name) if is_input else self.GetOutputPort(name))

    def _declare_solution_outputs(self, solution, n: int, m: int) -> None:
        """Declares the outputs ``actuation`` ``(n,)``, ``task_error``, ``task_position`` ``(m,)``
        and ``r`` ``(n,)`` from ``solution(context)`` (an object with ``tau``, ``e``, ``r``, ``x``:
        a cache entry's ``Eval``), in the interface's order."""
        self._actuation_port = self.DeclareVectorOutputPort(
            "actuation", n, lambda c, o: o.SetFromVector(solution(c).tau)
        )
        self._error_port = self.DeclareVectorOutputPort("task_error", m, lambda c, o: o.SetFromVector(solution(c).e))
        self._r_port = self.DeclareVectorOutputPort("r", n, lambda c, o: o.SetFromVector(solution(c).r))
        self._x_port = self.DeclareVectorOutputPort("task_position", m, lambda c, o: o.SetFromVector(solution(c).x))

    def get_input_port_estimated_state(self):
        """Input ``estimated_state``: the plant's state ``[q; v]``."""
        return self._state_port

    def get_input_port_desired_trajectory(self):
        """Input ``desired_trajectory``: ``[x_d; xdot_d; xddot_d]``, shape ``(3 m,)``."""
        return self._desired_port

    def get_output_port_actuation(self):
        """Output ``actuation``: the driven joints' torques, shape ``(n,)`` [N m]."""
        return self._actuation_port

    def get_output_port_task_error(self):
        """Output ``task_error``: ``e = x_d - x``, shape ``(m,)`` [m]."""
        return self._error_port

    def get_output_port_r(self):
        """Output ``r``: the auxiliary error, shape ``(n,)`` [rad/s]."""
        return self._r_port

    def get_output_port_task_position(self):
        """Output ``task_position``: the measured ``x``, shape ``(m,)`` [m]."""
        return self._x_port

    def get_output_port_estimates(self):
        """Output ``estimates``: the adaptive state ``[compensator; law]``."""
        return self._estimates_port

    def get_output_port_squared_norms(self):
        """Output ``squared_norms``: ``[|e|^2, |tau|^2]`` (integrated for the figures of merit)."""
        return self._norms_port

    def get_output_port_sigma_min(self):
        """Output ``sigma_min``: smallest singular value of the Jacobian the law inverts."""
        return self._sigma_port


def combined_bounds(*parts: BoxBounds | None) -> BoxBounds | None:
    """The outer set and layers of a state made of the given parts (``None`` parts own no
    bounded state); ``None`` when no part has bounds."""
    parts = [b for b in parts if b is not None]
    if not parts:
        return None
    return BoxBounds(
        np.concatenate([b.lower for b in parts]),
        np.concatenate([b.upper for b in parts]),
        np.concatenate([b.layer for b in parts]),
    )


class GainParameters:
    """:meth:`set_gain` by name for a system whose :meth:`get_parameter_names` maps its
    numeric parameter indices to the names of their entries."""

    def get_parameter_names(self) -> dict[int, tuple[str, ...]]:  # pragma: no cover - overridden
        """Numeric parameter index -> names of its entries."""
        raise NotImplementedError

    def set_gain(self, context, name: str, value: float) -> None:
        """Sets the parameter entry ``name`` (one of :meth:`get_parameter_names`) in
        ``context`` (the system's own context). An off-diagonal entry ``K_r[i,j]`` of a full
        ``K_r`` sets ``K_r[j,i]`` too: the matrix stays symmetric."""
        for index, names in self.get_parameter_names().items():
            if name in names:
                vector = context.get_mutable_numeric_parameter(index)
                vector.SetAtIndex(names.index(name), value)
                if name.startswith("K_r[") and "," in name:
                    i, j = name[4:-1].split(",")
                    vector.SetAtIndex(names.index(f"K_r[{j},{i}]"), value)
                return
        valid = [n for names in self.get_parameter_names().values() for n in names]
        raise ValueError(f"name: expected one of {valid}, got {name!r}")


class LawCompensatorPorts(GainParameters, TaskSpacePorts):
    """Shared parts of the controllers composed of a law and a compensator (the continuous
    ``TaskSpaceController`` and the ``SampledTaskSpaceController``): the optional
    ``measured_task_state`` input and the estimate vector ``[compensator; law]``."""

    def _set_up_parts(self, kinematics, law, compensator, K_r, seed: int, initial_estimates: np.ndarray | None) -> None:
        """Stores the parts, checks ``K_r`` (the diagonal ``(n,)``, positive; or a symmetric
        positive definite matrix, ``(n, n)`` or flat ``(n * n,)``:
        :mod:`~safl.systems.control.feedback_gain`; stored flat) and sets the default
        estimates ``_x0``: ``initial_estimates`` if given, else drawn from ``seed``."""
        self.kinematics = kinematics
        self.law = law
        self.compensator = compensator
        n = kinematics.num_joints
        K_r = np.asarray(K_r, dtype=float)
        problem = gain_problem(K_r, n) if K_r.ndim == 1 or K_r.shape == (n, n) else f"got shape {K_r.shape}"
        if problem:
            raise ValueError(f"K_r: {problem}")
        self.K_r = K_r.reshape(-1).copy()
        self.num_joints = n
        self.num_task = kinematics.num_task
        self._nc = compensator.num_states
        self._nl = law.num_states
        self.num_estimates = self._nc + self._nl
        if initial_estimates is None:
            rng = np.random.default_rng(seed)
            initial_estimates = np.concatenate([compensator.initial_state(rng), law.initial_state()])
        x0 = np.asarray(initial_estimates, dtype=float).reshape(-1)
        if x0.shape != (self.num_estimates,):
            raise ValueError(f"initial_estimates: expected shape ({self.num_estimates},), got {x0.shape}")
        self._x0 = x0.copy()

    # ------------------------------------------------------------ parameters
    def _declare_gain_parameters(self, vector_type, defaults: tuple | None = None) -> None:
        """Declares the numeric parameters ``K_r``, the law's and the compensator's gains
        (``vector_type`` is ``BasicVector_[T]``); ``defaults = (law parameters, compensator
        parameters)`` replaces the parts' own defaults (``None`` entries: the part's)."""
        self._params_are_views = vector_type.__name__ == "BasicVector"  # the float instantiation
        self._law_param_names = tuple(self.law.parameter_names)
        self._comp_param_names = tuple(self.compensator.parameter_names)
        law_default, comp_default = (None, None) if defaults is None else defaults
        law_default = self.law.default_parameters() if law_default is None else law_default
        comp_default = self.compensator.default_parameters() if comp_default is None else comp_default
        for name, names, value in (
            ("law", self._law_param_names, law_default),
            ("compensator", self._comp_param_names, comp_default),
        ):
            if names and np.shape(value) != (len(names),):
                raise ValueError(
                    f"parameter_defaults: the {name} parameters need shape ({len(names)},), got {np.shape(value)}"
                )
        self.K_r_parameter_index = self.DeclareNumericParameter(vector_type(self.K_r))
        self.law_parameter_index = (
            self.DeclareNumericParameter(vector_type(np.asarray(law_default, float))) if self._law_param_names else None
        )
        self.compensator_parameter_index = (
            self.DeclareNumericParameter(vector_type(np.asarray(comp_default, float)))
            if self._comp_param_names
            else None
        )
        self._gain_defaults = (
            self.K_r.copy(),
            np.array(law_default, dtype=float) if self._law_param_names else None,
            np.array(comp_default, dtype=float) if self._comp_param_names else None,
        )

    def _gain_parameters(self, context):
        """``(K_r, law parameters or None, compensator parameters or None)`` from ``context``
        (views into a ``float`` context; copies for other scalar types, whose object
        arrays pydrake cannot reference)."""
        if self._params_are_views:
            get = lambda i: context.get_numeric_parameter(i).get_value()  # noqa: E731
        else:
            get = lambda i: context.get_numeric_parameter(i).CopyToVector()  # noqa: E731
        K_r = get(self.K_r_parameter_index)
        lp = None if self.law_parameter_index is None else get(self.law_parameter_index)
        cp = None if self.compensator_parameter_index is None else get(self.compensator_parameter_index)
        return K_r, lp, cp

    def _declare_packed_parameters(self, plan) -> None:
        """Declares the cache entry ``packed_parameters``: ``plan.pack`` of the context's
        parameters (recomputed only when a parameter changes); read by
        :meth:`_packed_parameters`."""
        from pydrake.common.value import AbstractValue
        from pydrake.systems.framework import ValueProducer

        self._packed_cache = self.DeclareCacheEntry(
            "packed_parameters",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(None),
                calc=lambda context, value: value.set_value(plan.pack(*self._gain_parameters(context))),
            ),
            {self.all_parameters_ticket()},
        )

    def _packed_parameters(self, context) -> tuple:
        """``(K_r, law_args, comp_args)`` for the plan's kernels, from ``context``."""
        return self._packed_cache.Eval(context)

    def get_parameter_names(self) -> dict[int, tuple[str, ...]]:
        """Numeric parameter index -> names of its entries (``K_r[i]``, or ``K_r[i,j]`` for a
        full matrix; the law's, the
        compensator's)."""
        n = self.num_joints
        names = {
            self.K_r_parameter_index: tuple(f"K_r[{i},{j}]" for i in range(n) for j in range(n))
            if is_matrix(self.K_r, n)
            else tuple(f"K_r[{i}]" for i in range(n))
        }
        if self.law_parameter_index is not None:
            names[self.law_parameter_index] = self._law_param_names
        if self.compensator_parameter_index is not None:
            names[self.compensator_parameter_index] = self._comp_param_names
        return names

    # ------------------------------------------------------------ random estimates
    def draw_initial_estimates(self, generator) -> np.ndarray:
        """Initial estimates ``[compensator state; law state]`` drawn from a Drake
        ``RandomGenerator`` (its next four outputs seed the compensator's draw, so the same
        generator state gives the same estimates)."""
        rng = np.random.default_rng([int(generator()) for _ in range(4)])
        return np.concatenate([self.compensator.initial_state(rng), self.law.initial_state()])

    def set_random_estimates(self, context, generator) -> None:
        """Writes :meth:`draw_initial_estimates` into this controller's ``context``."""
        if not self.num_estimates:
            return
        self.write_estimates(context, self.draw_initial_estimates(generator))

    def estimates_for_seed(self, seed: int) -> np.ndarray:
        """The initial estimates a controller built with ``seed`` starts from (the same draw
        as at construction: ``numpy.random.default_rng(seed)`` through the compensator), so
        one diagram can be reused across seeds."""
        rng = np.random.default_rng(int(seed))
        return np.concatenate([self.compensator.initial_state(rng), self.law.initial_state()])

    def write_estimates(self, context, theta: np.ndarray) -> None:
        """Sets the estimates ``[compensator state; law state]`` in this controller's
        ``context`` (its continuous state; the sampled controller overrides it)."""
        context.SetContinuousState(theta)

    def get_input_port_measured_task_state(self):
        """The optional ``measured_task_state`` input (``measured_task_input=True`` only)."""
        if self._task_port is None:
            raise ValueError(
                f"measured_task_state: controller '{self.get_name()}' was built without measured_task_input=True"
            )
        return self._task_port

    def initial_estimates(self) -> np.ndarray:
        """The default estimates ``[compensator state; law state]`` (drawn from the seed at
        construction, or given)."""
        return self._x0.copy()

    def estimate_bounds(self) -> BoxBounds | None:
        """The projection's outer set and layers for the whole estimate vector, if any."""
        return combined_bounds(self.compensator.bounds(), self.law.bounds())


def set_random_context(diagram, context, generator) -> None:
    """``diagram.SetRandomContext(context, generator)``, then the initial estimates of
    every safl law+compensator controller in ``diagram`` (nested diagrams included) drawn
    from the same ``generator`` (:meth:`LawCompensatorPorts.set_random_estimates`).

    Args:
        diagram: a built ``Diagram`` (or a single controller).
        context: its (root) context.
        generator: ``pydrake.common.RandomGenerator``; the same seed reproduces the run.
    """
    diagram.SetRandomContext(context, generator)
    for system in _leaf_systems(diagram):
        if isinstance(system, LawCompensatorPorts):
            sub = context if system is diagram else system.GetMyMutableContextFromRoot(context)
            system.set_random_estimates(sub, generator)


def _leaf_systems(system):
    yield system
    get = getattr(system, "GetSystems", None)
    if get is not None:
        for s in get():
            yield from _leaf_systems(s)
