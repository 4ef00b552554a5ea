"""The one registry of the compiled ``float`` routes: which kernel evaluates a controller.

A law and a compensator describe their compiled part by ``compiled()``: a
:class:`CompiledSpec` (a registry key, the packed constant arrays, and how the context's
parameter vector becomes the kernel's argument) or ``None`` (no compiled part).
:func:`plan_for` maps the pair of specs (and whether the kinematics has a packed serial
chain) to a frozen :class:`Plan`: the kernel, its constant arguments, and the named
buffer :class:`Layout` of its output. The controllers ask for a plan once, at
construction; without one (or with ``compiled=False``) they run the numpy path, which
gives the same numbers to round-off (tests/test_plans.py runs every combination both
ways). No other module tests the types of laws or compensators.

Plans shipped (:data:`PLANS`, keyed by ``(law kind, compensator kind)``; ``None`` in
either place matches every law / compensator, with a compiled part or not):

- ``("known", "afl")``: :func:`~safl.systems.control.kernels.steps.known_afl_controller`, the
  whole evaluation (chain kinematics, (7), (9), (15)-(18)) in one call; sampled Euler:
  :func:`~safl.systems.control.kernels.steps.known_afl_euler`.
- ``("redundant", "afl")``: :func:`~safl.systems.control.kernels.steps.redundant_afl_controller`
  ((54), (56), (58), (60)-(62) with the joint-limit objective); sampled Euler:
  :func:`~safl.systems.control.kernels.steps.redundant_afl_euler`.
- On a pose task (``kinematics.task == "pose"``) the two plans above run their pose twins
  (:func:`~safl.systems.control.kernels.steps.known_pose_afl_controller`,
  :func:`~safl.systems.control.kernels.steps.redundant_pose_afl_controller` and their Euler
  samples) on the packed pose chain: the pose measurement and the reduction to 6-D
  coordinates of :mod:`safl.systems.control.kernels.pose` compiled too. This is the one place
  the pose's kernels are chosen (:func:`chain_plan`, :func:`task_error_chain`).
- ``(None, "afl")``: any law in numpy (its :meth:`evaluate`, the kinematics from the
  plant), the AFL term and torque (15)-(18) compiled
  (:func:`~safl.systems.control.kernels.steps.afl_after_law`); sampled Euler through
  :func:`~safl.systems.control.kernels.steps.euler_update`.

A new law or compensator gets a compiled route by returning a spec from ``compiled()``
and calling :func:`register_plan` once; the controllers need no edit. To force the numpy
path: ``compiled=False`` on ``TaskSpaceController`` / ``SampledTaskSpaceController``.
:func:`warm_up` compiles (or loads from the disk cache) the shipped plans' kernels.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from safl.systems.control.kernels import HAVE_NUMBA
from safl.systems.control.kernels.fuzzy import afl_torque_step
from safl.systems.control.kernels.kinematics import chain_squared_norms, chain_task_error
from safl.systems.control.kernels.pose import pose_squared_norms, pose_task_error
from safl.systems.control.kernels.steps import (
    STATUS_NONFINITE,
    STATUS_OK,
    afl_after_law,
    known_afl_controller,
    known_afl_euler,
    known_pose_afl_controller,
    known_pose_afl_euler,
    redundant_afl_controller,
    redundant_afl_euler,
    redundant_pose_afl_controller,
    redundant_pose_afl_euler,
)

#: the empty ``task_state`` argument of the kernels (no external task sensor)
NO_TASK_STATE = np.zeros(0)


@dataclass(frozen=True)
class Layout:
    """Named parts of an evaluation buffer ``[tau (n), e (m), r (n), x (m), |e|^2, |tau|^2,
    sigma_min, status, state_dot (num_states)]`` (the kernels' ``out``; the numpy path
    fills the same layout).

    Attributes:
        n, m, num_states: joints, task coordinates, estimates.
        tau, e, r, x, norms, state_dot: slices; sigma, status: indices; size: length.
    """

    n: int
    m: int
    num_states: int
    tau: slice = field(init=False)
    e: slice = field(init=False)
    r: slice = field(init=False)
    x: slice = field(init=False)
    norms: slice = field(init=False)
    sigma: int = field(init=False)
    status: int = field(init=False)
    state_dot: slice = field(init=False)
    size: int = field(init=False)

    def __post_init__(self):
        n, m = self.n, self.m
        o = 2 * (n + m)
        for name, value in (
            ("tau", slice(0, n)),
            ("e", slice(n, n + m)),
            ("r", slice(n + m, 2 * n + m)),
            ("x", slice(2 * n + m, o)),
            ("norms", slice(o, o + 2)),
            ("sigma", o + 2),
            ("status", o + 3),
            ("state_dot", slice(o + 4, o + 4 + self.num_states)),
            ("size", o + 4 + self.num_states),
        ):
            object.__setattr__(self, name, value)


@dataclass(frozen=True)
class SampledLayout:
    """Named parts of the sampled controller's discrete state ``[theta (num_states);
    tau_applied (n); tau_pending (n); r (n); sigma (1)]`` followed with ``quadrature`` by
    ``[int |e|^2 dt, int |tau|^2 dt]`` (the layout :func:`~safl.systems.control.kernels.steps.euler_update`
    writes).

    Attributes:
        num_states, n, quadrature: estimates, joints, whether the integrals are kept.
        theta, tau_applied, tau_pending, r, integrals: slices; sigma: index; size: length.
    """

    num_states: int
    n: int
    quadrature: bool
    theta: slice = field(init=False)
    tau_applied: slice = field(init=False)
    tau_pending: slice = field(init=False)
    r: slice = field(init=False)
    sigma: int = field(init=False)
    integrals: slice = field(init=False)
    size: int = field(init=False)

    def __post_init__(self):
        ne, n = self.num_states, self.n
        q = 2 if self.quadrature else 0
        for name, value in (
            ("theta", slice(0, ne)),
            ("tau_applied", slice(ne, ne + n)),
            ("tau_pending", slice(ne + n, ne + 2 * n)),
            ("r", slice(ne + 2 * n, ne + 3 * n)),
            ("sigma", ne + 3 * n),
            ("integrals", slice(ne + 3 * n + 1, ne + 3 * n + 1 + q)),
            ("size", ne + 3 * n + 1 + q),
        ):
            object.__setattr__(self, name, value)


def _identity(params):
    """The parameters unchanged (the default packing)."""
    return params


@dataclass(frozen=True)
class CompiledSpec:
    """What a law's or a compensator's ``compiled()`` returns.

    Attributes:
        kind: the registry key (e.g. ``"known"``, ``"afl"``).
        constants: the packed constant arrays its kernel takes, in order.
        pack_params: the context's parameter vector (or ``None`` when the part declares
            none) -> the kernel's argument (a float64 array, a copy: it is kept in a
            cache entry).
    """

    kind: str
    constants: tuple = ()
    pack_params: Callable = _identity


@dataclass(frozen=True)
class Plan:
    """A compiled route of one controller.

    ``kernel(t, plant_state, desired, task_state, theta, K_r, law_args, comp_args,
    *constants, out)`` fills ``out`` (:attr:`layout`); ``euler`` (or ``None``: the
    sampled controller calls ``kernel`` and :func:`~safl.systems.control.kernels.steps.euler_update`)
    is one explicit-Euler sample ``euler(state, plant_state, desired, task_state, K_r,
    law_args, comp_args, *constants, period, delay, quadrature, out_state) -> status``.
    ``law_args = pack_law(law parameters)``, ``comp_args = pack_compensator(compensator
    parameters)``.
    """

    name: str
    kernel: Callable
    constants: tuple
    layout: Layout
    pack_law: Callable = _identity
    pack_compensator: Callable = _identity
    euler: Callable | None = None

    def pack(self, K_r, law_params, comp_params) -> tuple:
        """``(K_r, law_args, comp_args)`` for the kernels from the context's parameters
        (``K_r`` as a float64 copy; the others by the specs' ``pack_params``)."""
        return np.array(K_r, dtype=float), self.pack_law(law_params), self.pack_compensator(comp_params)


#: ``(law kind or None, compensator kind or None)`` -> builder ``(law, compensator, kinematics,
#: law_spec, comp_spec, layout) -> Plan or None``
PLANS: dict[tuple[str | None, str], Callable] = {}


def register_plan(law_kind: str | None, compensator_kind: str | None, builder: Callable) -> None:
    """Registers ``builder`` for the pair of kinds (``None``: any law / any compensator,
    also one without a compiled part; not both). A later registration of the same pair
    replaces it."""
    if law_kind is None and compensator_kind is None:
        raise ValueError("register_plan: law_kind and compensator_kind cannot both be None (that is the numpy path)")
    PLANS[(law_kind, compensator_kind)] = builder


def _spec(part) -> CompiledSpec | None:
    compiled = getattr(part, "compiled", None)
    return None if compiled is None else compiled()


def plan_for(law, compensator, kinematics, *, compiled: bool = True) -> Plan | None:
    """The compiled route of a controller made of ``law``, ``compensator`` on
    ``kinematics``, or ``None`` (the numpy path): ``compiled=False``, numba missing, no
    compiled part, or no registered plan that builds. Tried in order: the pair of kinds,
    then ``(None, compensator kind)`` (any law), then ``(law kind, None)`` (any
    compensator); a builder may decline (return ``None``, e.g. without a packed chain)."""
    if not compiled or not HAVE_NUMBA:
        return None
    law_spec, comp_spec = _spec(law), _spec(compensator)
    law_kind = None if law_spec is None else law_spec.kind
    comp_kind = None if comp_spec is None else comp_spec.kind
    layout = Layout(kinematics.num_joints, kinematics.num_task, compensator.num_states + law.num_states)
    for key in dict.fromkeys([(law_kind, comp_kind), (None, comp_kind), (law_kind, None)]):
        builder = PLANS.get(key) if key != (None, None) else None
        plan = None if builder is None else builder(law, compensator, kinematics, law_spec, comp_spec, layout)
        if plan is not None:
            return plan
    return None


def is_pose(kinematics) -> bool:
    """Whether ``kinematics`` is a pose task (its compiled routes run the pose kernels)."""
    return getattr(kinematics, "task", "position") == "pose"


def _chain_of(kinematics):
    """The packed chain of the kinematics' task (the pose chain for a pose), or ``None``."""
    if is_pose(kinematics):
        return kinematics.pose_chain_arrays()
    return kinematics.chain_arrays()


def task_error_chain(kinematics, *, compiled: bool = True, task_sensor: bool = False):
    """``(task_error, squared_norms, ci, cf)``: the compiled kernels with which the sampled
    controller evaluates its continuous ``task_error`` / ``squared_norms`` outputs
    (:func:`~safl.systems.control.kernels.kinematics.chain_task_error` and
    :func:`~safl.systems.control.kernels.kinematics.chain_squared_norms`, or their pose twins
    :func:`~safl.systems.control.kernels.pose.pose_task_error` and
    :func:`~safl.systems.control.kernels.pose.pose_squared_norms`) on the packed chain, or
    ``None`` (the plant's kinematics in numpy): ``compiled=False``, numba missing, an external
    task sensor, or no packed chain."""
    if not compiled or not HAVE_NUMBA or task_sensor:
        return None
    chain = _chain_of(kinematics)
    if chain is None:
        return None
    if is_pose(kinematics):
        return (pose_task_error, pose_squared_norms, *chain)
    return (chain_task_error, chain_squared_norms, *chain)


# ------------------------------------------------------------------ the shipped plans
def chain_plan(
    name: str,
    kernel: Callable,
    euler: Callable | None,
    pose_kernel: Callable | None = None,
    pose_euler: Callable | None = None,
) -> Callable:
    """A plan builder for :func:`register_plan`: ``kernel`` (and ``euler``) on the packed
    serial chain of the kinematics (none when it has no chain), with the constants
    ``(ci, cf, *compensator constants, *law constants)`` and the specs' parameter packing; on
    a pose task ``pose_kernel`` (and ``pose_euler``) on the packed pose chain (no plan without
    a ``pose_kernel``)."""

    def build(law, compensator, kinematics, law_spec, comp_spec, layout):
        pose = is_pose(kinematics)
        if pose and pose_kernel is None:
            return None
        chain = _chain_of(kinematics)
        if chain is None:  # not a serial chain the compiled kinematics models
            return None
        return Plan(
            name=f"{name} (pose)" if pose else name,
            kernel=pose_kernel if pose else kernel,
            constants=(*chain, *comp_spec.constants, *law_spec.constants),
            layout=layout,
            pack_law=law_spec.pack_params,
            pack_compensator=comp_spec.pack_params,
            euler=pose_euler if pose else euler,
        )

    return build


def numpy_law_afl(
    t,
    plant_state,
    desired,
    task_state,
    theta,
    K_r,
    law_params,
    gains,
    law,
    kinematics,
    layout,
    iparams,
    fparams,
    bounds,
    fixed,
    out,
):
    """The kernel of the ``(None, "afl")`` plan: the law's numpy :meth:`evaluate` on the
    plant's kinematics (``x``, ``xdot`` from ``task_state`` when it is not empty), then the
    compiled torque (15) and (16)-(18) (:func:`~safl.systems.control.kernels.steps.afl_after_law`)
    into ``out`` (``layout``). The law raises its own errors (e.g. near a singularity)."""
    from safl.systems.tasks.kinematics import with_task_state

    m = layout.m
    nc = layout.num_states - law.num_states
    meas = kinematics.measure(plant_state)
    if task_state.shape[0]:
        meas = with_task_state(meas, task_state, m)
    meas, desired = kinematics.reduce(meas, desired)  # (a pose task: systems/tasks/pose.py)
    res = law.evaluate(meas, desired[:m], desired[m : 2 * m], theta[nc:], t, law_params)
    law_out = np.concatenate([res.e, res.r, [res.sigma_min]])
    # the torque and the compensator's rates (the law has checked its singularity: no threshold)
    afl_after_law(
        theta[:nc], meas.x, meas.xdot, desired, law_out, res.J_e, K_r, gains, iparams, fparams, bounds, fixed, -np.inf,
        out,
    )  # fmt: skip
    out[layout.state_dot][nc:] = res.theta_dot
    if out[layout.status] == STATUS_OK and not np.all(np.isfinite(res.theta_dot)):
        out[layout.status] = STATUS_NONFINITE


def _numpy_law_plan(law, compensator, kinematics, law_spec, comp_spec, layout):
    return Plan(
        name="numpy-law+afl",
        kernel=numpy_law_afl,
        constants=(law, kinematics, layout, *comp_spec.constants),
        layout=layout,
        pack_compensator=comp_spec.pack_params,
    )


register_plan(
    "known",
    "afl",
    chain_plan("known+afl", known_afl_controller, known_afl_euler, known_pose_afl_controller, known_pose_afl_euler),
)
register_plan(
    "redundant",
    "afl",
    chain_plan(
        "redundant+afl",
        redundant_afl_controller,
        redundant_afl_euler,
        redundant_pose_afl_controller,
        redundant_pose_afl_euler,
    ),
)
register_plan(None, "afl", _numpy_law_plan)


def _read_only(a: np.ndarray) -> np.ndarray:
    """``a`` flagged read-only (the type of a context's state view)."""
    a = np.array(a)
    a.flags.writeable = False
    return a


def warm_up() -> float:
    """Compiles (or loads from the on-disk cache) the kernels of the shipped plans, with the
    argument types the controllers pass (a context's state is a read-only view); returns
    the seconds spent."""
    import time

    from safl.systems.control.kernels.fuzzy import NUM_FPARAMS, afl_evaluate
    from safl.systems.control.kernels.kinematics import chain_kinematics, chain_squared_norms, chain_task_error
    from safl.systems.control.kernels.laws import sigma_min_2x2
    from safl.systems.control.kernels.steps import euler_update

    t0 = time.perf_counter()
    ip = np.array([2, 2, 1, 2, 2, 1, 2], dtype=np.int64)
    fp = np.ones(NUM_FPARAMS)
    ns = 20 * 2 + 2 * 20
    bounds = np.vstack([-np.ones(ns) * 10, np.ones(ns) * 10, np.ones(ns) * 0.1])
    fixed = np.ones((2, 20))
    theta = np.zeros(ns)
    afl_evaluate(theta, np.zeros(10), np.zeros(2), ip, fp, bounds, fixed)
    sigma_min_2x2(np.float64(1.0), np.float64(0.0), np.float64(0.0), np.float64(1.0))
    for writeable in (True, False):  # the numpy-law plan passes the measurement's read-only arrays
        x, xdot, J = np.zeros(2), np.zeros(2), np.eye(2)
        for arr in (x, xdot, J):
            arr.flags.writeable = writeable
        afl_torque_step(
            theta, x, xdot, np.zeros(6), np.zeros(2), np.zeros(2), J, np.ones(2), np.ones(6), ip, fp, bounds, fixed,
            np.empty(2 + 3 + ns),
        )  # fmt: skip
        for th in (theta, _read_only(theta)):
            afl_after_law(
                th, x, xdot, np.zeros(6), np.zeros(5), J, np.ones(2), np.ones(6), ip, fp, bounds, fixed, -np.inf,
                np.empty(Layout(2, 2, ns).size),
            )  # fmt: skip
    # a 2-link and a 3-link revolute chain in the x-z plane (the known and the redundant plan)
    chains = {}
    for n in (2, 3):
        ci = np.array([n, 2, n] + list(range(n)) + list(range(n)) + [0] * n + [0, 2], dtype=np.int64)
        cf = np.concatenate(
            [np.eye(3).reshape(-1), np.zeros(3), np.tile([0.0, 1.0, 0.0], n), np.tile(np.eye(3).reshape(-1), n - 1)]
            + [[0.0, 0.0, -0.3]] * n
        )
        chains[n] = (ci, cf)
    state2 = np.array([0.0, 1.5, 0.0, 0.0])
    x, xdot, J, q, v = np.empty(2), np.empty(2), np.empty((2, 2)), np.empty(2), np.empty(2)
    chain_kinematics(state2, *chains[2], x, xdot, J, q, v)
    chain_task_error(state2, np.zeros(6), *chains[2], np.empty(4))
    layout = Layout(2, 2, ns)
    limits = np.vstack([-np.ones(3), np.ones(3), np.ones(3)])
    for th in (theta, _read_only(theta)):
        for task in (NO_TASK_STATE, np.zeros(4)):
            args = (0.0, state2, np.zeros(6), task, th, np.ones(2), np.ones(2), np.ones(6))
            known_afl_controller(*args, *chains[2], ip, fp, bounds, fixed, 0.01, np.empty(layout.size))
            args = (0.0, np.array([0.1, 1.5, -1.0, 0, 0, 0]), np.zeros(6), task, th, np.ones(3), np.ones(3), np.ones(6))
            redundant_afl_controller(
                *args, *chains[3], ip, fp, bounds, fixed, 0.01, 1, 1.0, limits, np.empty(Layout(3, 2, ns).size)
            )
    for quadrature in (0, 1):
        size = SampledLayout(ns, 2, bool(quadrature)).size
        for st in (np.zeros(size), _read_only(np.zeros(size))):
            chain_squared_norms(state2, np.zeros(6), st, ns, *chains[2], np.empty(2))
            euler_update(st, np.zeros(layout.size), 2, 2, 1e-3, 0, quadrature, np.empty(size))
            for task in (NO_TASK_STATE, np.zeros(4)):
                known_afl_euler(
                    st, state2, np.zeros(6), task, np.ones(2), np.ones(2), np.ones(6), *chains[2],
                    ip, fp, bounds, fixed, 0.01, 1e-3, 0, quadrature, np.empty(size),
                )  # fmt: skip
        size = SampledLayout(ns, 3, bool(quadrature)).size
        for st in (np.zeros(size), _read_only(np.zeros(size))):
            redundant_afl_euler(
                st, np.array([0.1, 1.5, -1.0, 0, 0, 0]), np.zeros(6), NO_TASK_STATE, np.ones(3), np.ones(3),
                np.ones(6), *chains[3], ip, fp, bounds, fixed, 0.01, 1, 1.0, limits, 1e-3, 0, quadrature,
                np.empty(size),
            )  # fmt: skip
    return time.perf_counter() - t0
