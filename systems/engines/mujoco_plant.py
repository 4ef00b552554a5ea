"""A Drake system that steps MuJoCo: the arm's dynamics from a second physics engine.

:class:`MujocoPlant` is a discrete ``LeafSystem`` in the place of Drake's ``MultibodyPlant``
in a closed loop (:func:`safl.models.assembly.closed_loop.build_closed_loop` with
``scenario.engine = "mujoco"``): the controller, unchanged, keeps its kinematics from its own
(finalized, not simulated) Drake plant, while the arm's motion comes from ``mujoco.mj_step``
on the model :func:`safl.systems.engines.mujoco_model.mujoco_model` builds from that plant.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

#: ``MujocoPlant(step_event=...)``: the kind of the periodic event that steps MuJoCo
STEP_EVENTS = ("unrestricted", "discrete")

_SUCCEEDED = EventStatus.Succeeded()
#: MuJoCo's bound on a valid qpos / qvel / qacc entry (``mjMAXVAL``)
_MAX_VALUE = 1e10
_MAX_SQUARED = _MAX_VALUE**2  # the check bounds the norm |qpos| (slightly stricter than MuJoCo's per entry)


class MujocoPlant(LeafSystem):
    """The arm stepped by MuJoCo (integrator ``model.opt.integrator``, e.g. ``implicitfast``),
    discrete at ``model.opt.timestep``.

    Ports (the shapes of the Drake plant's ports it replaces):

    - input ``actuation``: the joint torques [N m] (forces [N] on a slide) in Drake's actuator
      order, shape ``(num_actuated_dofs,)`` (what the closed loop's actuation selector gives);
    - output ``state``: ``[q; v]`` in Drake's coordinate order [rad, rad/s], shape
      ``(num_multibody_states,)``.

    The discrete state is ``[q; v]`` in Drake's order; every ``timestep`` a periodic update
    copies it into the ``MjData`` (``qpos``/``qvel`` in MuJoCo's joint order through the
    :class:`~safl.systems.engines.mujoco_model.MujocoInfo` index maps), sets ``ctrl`` from the input,
    calls ``mujoco.mj_step`` once and writes ``qpos``/``qvel`` back. The state output is the
    state (no direct feedthrough).

    Event order (``step_event``, docs/drake-pitfalls.md). Drake's discrete ``MultibodyPlant``
    (default ``use_sampled_output_ports``) steps in a periodic *unrestricted* update, and the
    simulator applies the unrestricted updates at ``t_k`` before the discrete updates at
    ``t_k``: a sampled controller's update at ``t_k`` reads the state after the plant's step.
    ``step_event = "unrestricted"`` (default) declares the step the same way, so the two
    plants have the same event order beside a sampled controller
    (``sim_to_real.period_s > 0``): its torque computed at ``t_k`` from ``x[k+1]`` is applied
    by the step at ``t_{k+1}``. ``"discrete"`` declares a periodic discrete update instead,
    simultaneous with the controller's: the controller then reads ``x[k]`` and its torque acts
    one sample later (kept for the comparison, ``tests/test_mujoco_sampled.py``). Beside a
    continuous controller the two are the same.

    Context caveat: the system owns one ``MjData``, but it is scratch only: everything that
    persists is in the Drake context (``warmstart``/``qacc`` are not carried over; with no
    contacts and no constraints ``mj_step`` does not need them), so copying in and out each
    step makes every context (a cloned one, several simulators in turn) correct. Two threads
    stepping the same system at once would share the scratch.

    Failures: a non-finite actuation, or one whose norm (after the clipping) exceeds MuJoCo's
    bound on a valid value (``mjMAXVAL`` = 1e10; MuJoCo would silently zero it), or a step
    after which ``|q|`` or ``|v|`` is not finite or exceeds that bound, raise a one-line
    ``RuntimeError`` naming the time (in a closed loop,
    :func:`~safl.analysis.runs.simulation.simulate` reports it as a diverged run). MuJoCo itself
    would silently reset the data to ``qpos0`` on a bad state (a warning, no error): the
    constructor switches that off in ``model`` (``mjDSBL_AUTORESET``, a change to the model
    passed in), so the bad value reaches the check instead.

    Args:
        model: a ``mujoco.MjModel`` of the arm (from :func:`~safl.systems.engines.mujoco_model.mujoco_model`).
        info: its :class:`~safl.systems.engines.mujoco_model.MujocoInfo`.
        num_positions: the Drake plant's ``nq``; ``num_velocities``: its ``nv``
            (``info``'s maps index into them).
        num_actuated_dofs: size of the Drake plant's actuation input.
        q0: the default positions in Drake's order [rad], shape ``(nq,)`` (default zeros);
            the default velocities are zero.
        effort_limits: per actuator (Drake's order) [N m], > 0, ``inf``: none (default: none);
            the input is clipped to ``+-effort_limits`` before ``ctrl``, as Drake's discrete
            plant clips its actuation (its continuous plant does not). :meth:`from_plant`
            passes the actuators' ``effort_limit()``.
        step_event: ``"unrestricted"`` (default: Drake's discrete-plant order) or
            ``"discrete"`` (simultaneous with the other discrete updates; see above).

    Raises:
        ValueError: sizes that do not match ``model`` (one line naming the argument).
    """

    def __init__(
        self,
        model,
        info,
        *,
        num_positions: int,
        num_velocities: int,
        num_actuated_dofs: int,
        q0=None,
        effort_limits=None,
        step_event: str = "unrestricted",
    ):
        import mujoco

        LeafSystem.__init__(self)
        self._mujoco = mujoco
        self.model = model
        self.info = info
        self._data = mujoco.MjData(model)
        model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)  # a bad value: raised, not reset
        self.nq, self.nv = int(num_positions), int(num_velocities)
        if model.nq != len(info.drake_position_index) or model.nv != len(info.drake_velocity_index):
            raise ValueError(f"info: maps {len(info.drake_position_index)} positions, the model has {model.nq}")
        if model.nu != int(num_actuated_dofs):
            raise ValueError(f"num_actuated_dofs: {num_actuated_dofs}, the model has {model.nu} actuators")
        lim = np.full(model.nu, np.inf) if effort_limits is None else np.asarray(effort_limits, dtype=float)
        if lim.shape != (model.nu,) or not np.all(lim > 0):
            raise ValueError(f"effort_limits: expected {model.nu} values > 0 (inf: none), got {lim}")
        self._limit = lim
        self._clip = bool(np.any(np.isfinite(lim)))
        self._lower = -lim
        self._qpos, self._qvel, self._ctrl = self._data.qpos, self._data.qvel, self._data.ctrl  # views into the data
        self._qi = _slice_if_identity(np.asarray(info.drake_position_index, dtype=int), 0)
        self._vi = _slice_if_identity(self.nq + np.asarray(info.drake_velocity_index, dtype=int), self.nq)
        self.timestep = float(model.opt.timestep)
        x0 = np.zeros(self.nq + self.nv)
        if q0 is not None:
            q0 = np.asarray(q0, dtype=float)
            if q0.shape != (self.nq,):
                raise ValueError(f"q0: expected shape ({self.nq},), got {q0.shape}")
            x0[: self.nq] = q0
        self._x = self.DeclareDiscreteState(BasicVector(x0))
        self._u = self.DeclareVectorInputPort("actuation", int(num_actuated_dofs))
        self._y = self.DeclareStateOutputPort("state", self._x)
        if step_event not in STEP_EVENTS:
            raise ValueError(f"step_event: expected one of {list(STEP_EVENTS)}, got {step_event!r}")
        self.step_event = step_event
        if step_event == "unrestricted":  # before the other systems' discrete updates at t_k
            self.DeclarePeriodicUnrestrictedUpdateEvent(self.timestep, 0.0, self._unrestricted_step)
        else:  # simultaneous with them
            self.DeclarePeriodicDiscreteUpdateEvent(self.timestep, 0.0, self._discrete_step)

    @classmethod
    def from_plant(
        cls, plant: MultibodyPlant, arm, *, timestep: float = 1e-3, q0=None, step_event: str = "unrestricted"
    ) -> MujocoPlant:
        """The MuJoCo system of the arm in the finalized Drake ``plant`` (``mujoco_model(plant,
        arm, timestep=timestep)``); ``q0``: Drake-ordered default positions [rad] (default:
        the plant's default positions); ``step_event``: as for the constructor."""
        from safl.systems.engines.mujoco_model import mujoco_model

        model, info = mujoco_model(plant, arm, timestep=timestep)
        if q0 is None:
            q0 = plant.GetDefaultPositions()
        return cls(
            model,
            info,
            num_positions=plant.num_positions(),
            num_velocities=plant.num_velocities(),
            num_actuated_dofs=plant.num_actuated_dofs(),
            q0=q0,
            effort_limits=[plant.get_joint_actuator(a).effort_limit() for a in plant.GetJointActuatorIndices()],
            step_event=step_event,
        )

    def get_input_port_actuation(self):
        """Input: actuator efforts in Drake's actuator order [N m], ``(num_actuated_dofs,)``."""
        return self._u

    def get_output_port_state(self):
        """Output: ``[q; v]`` in Drake's order [rad, rad/s], ``(nq + nv,)``."""
        return self._y

    def set_state(self, context, q, v) -> None:
        """Writes Drake-ordered ``q`` [rad] ``(nq,)`` and ``v`` [rad/s] ``(nv,)`` into this system's ``context``."""
        context.SetDiscreteState(np.concatenate([np.asarray(q, float), np.asarray(v, float)]))

    def _unrestricted_step(self, context, state):
        state.get_mutable_discrete_state().get_mutable_vector(0).set_value(self._next_state(context))
        return _SUCCEEDED

    def _discrete_step(self, context, discrete_state):
        discrete_state.set_value(self._next_state(context))
        return _SUCCEEDED

    def _next_state(self, context) -> np.ndarray:
        """``[q; v]`` after one ``mj_step`` from the context's state and input (Drake's order)."""
        # (called at every step: a few numpy calls around mj_step; finite sums mean all finite)
        x = context.get_discrete_state_vector().get_value()
        d = self._data
        u = self._u.Eval(context)
        t = context.get_time()
        if not math.isfinite(float(u.sum())) and not np.all(np.isfinite(u)):
            raise RuntimeError(f"MujocoPlant: non-finite actuation at t = {t:.6g} s")
        qpos, qvel = self._qpos, self._qvel
        qpos[:] = x[self._qi]
        qvel[:] = x[self._vi]
        if self._clip:
            np.minimum(np.maximum(u, self._lower, out=self._ctrl), self._limit, out=self._ctrl)
        else:
            self._ctrl[:] = u
        if not float(self._ctrl @ self._ctrl) <= _MAX_SQUARED:  # MuJoCo would zero it (a warning, no error)
            raise RuntimeError(f"MujocoPlant: actuation beyond MuJoCo's bound {_MAX_VALUE:g} at t = {t:.6g} s")
        d.time = t
        self._mujoco.mj_step(self.model, d)
        if not (float(qpos @ qpos) <= _MAX_SQUARED and float(qvel @ qvel) <= _MAX_SQUARED):  # also NaN
            raise RuntimeError(
                f"MujocoPlant: non-finite state after the step at t = {t:.6g} s (or beyond MuJoCo's {_MAX_VALUE:g})"
            )
        x_next = np.empty_like(x)
        x_next[self._qi] = qpos
        x_next[self._vi] = qvel
        return x_next


def _slice_if_identity(index: np.ndarray, start: int):
    """``index`` as a slice when it is ``start, start + 1, ...`` (a cheaper copy), else itself."""
    if np.array_equal(index, np.arange(start, start + len(index))):
        return slice(start, start + len(index))
    return index
