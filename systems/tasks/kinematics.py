"""End-effector task-space kinematics taken from a ``MultibodyPlant``.

The controllers may know the kinematics (Sections III-IV): x, xdot and J come from the
plant at the measured state, never the dynamics (M, C, G, F).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np
from pydrake.multibody.plant import MultibodyPlant, MultibodyPlant_
from pydrake.multibody.tree import Frame, Frame_, JacobianWrtVariable, Joint, Joint_
from safl.systems.tasks.chain_structure import path_joints, serial_structure

_ANY_JOINT = tuple(Joint_[T] for (T,) in Joint_.param_list)
_ANY_FRAME = tuple(Frame_[T] for (T,) in Frame_.param_list)


class SingularConfigurationError(RuntimeError):
    """The (estimated) task Jacobian came too close to singular during a simulation."""


@dataclass
class TaskMeasurement:
    """Measured quantities at one state.

    Attributes:
        q: driven joint positions, shape ``(n,)`` [rad].
        v: driven joint velocities, shape ``(n,)`` [rad/s].
        x: task position ``x_WP`` restricted to ``task_axes``, shape ``(m,)`` [m].
        xdot: task velocity, shape ``(m,)`` [m/s].
        J: task Jacobian ``d x / d q`` for the driven joints, shape ``(m, n)`` [m/rad].
    """

    q: np.ndarray
    v: np.ndarray
    x: np.ndarray
    xdot: np.ndarray
    J: np.ndarray


class EndEffectorKinematics:
    """Task coordinates of point ``P`` fixed in frame ``E``, as rows ``task_axes`` of ``p_WP``.

    Args:
        plant: a finalized ``MultibodyPlant`` (continuous or discrete), of scalar type
            ``float`` or ``AutoDiffXd`` (the controller's ``AutoDiffXd`` instance reads its
            kinematics from :meth:`to_autodiff`, a converted copy of the same plant).
        joints: the driven single-DOF joints, in the order of the torque output.
        frame_E: the end-effector frame (must belong to ``plant``).
        p_EP: position of the task point in ``E``, shape ``(3,)`` [m].
        task_axes: which world coordinates are the task coordinates (e.g. ``(0, 2)`` for
            an arm moving in the world x-z plane).
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        joints: Sequence[Joint],
        frame_E: Frame,
        p_EP: Sequence[float] = (0.0, 0.0, 0.0),
        task_axes: Sequence[int] = (0, 2),
    ):
        if not isinstance(plant, tuple(MultibodyPlant_[T] for (T,) in MultibodyPlant_.param_list)):
            raise TypeError(f"plant: expected a MultibodyPlant, got {type(plant).__name__}")
        if not plant.is_finalized():
            raise ValueError("plant: must be finalized before building a controller")
        joints = list(joints)
        if not joints:
            raise ValueError("joints: need at least one driven joint")
        for j in joints:
            if not isinstance(j, _ANY_JOINT):
                raise TypeError(f"joints: expected Joint objects, got {type(j).__name__}")
            if j.GetParentPlant() is not plant:
                raise ValueError(f"joints: joint '{j.name()}' is not in this plant")
            if j.num_velocities() != 1 or j.num_positions() != 1:
                raise ValueError(f"joints: joint '{j.name()}' must have one DOF, has {j.num_velocities()}")
        if not isinstance(frame_E, _ANY_FRAME):
            raise TypeError(f"frame_E: expected a Frame, got {type(frame_E).__name__}")
        if frame_E.GetParentPlant() is not plant:
            raise ValueError(f"frame_E: frame '{frame_E.name()}' is not in this plant")
        axes = [int(a) for a in task_axes]
        if len(axes) < 1 or len(set(axes)) != len(axes) or any(a not in (0, 1, 2) for a in axes):
            raise ValueError(f"task_axes: distinct world axes among 0, 1, 2, got {list(task_axes)}")
        p_EP = np.asarray(p_EP, dtype=float).reshape(-1)
        if p_EP.shape != (3,):
            raise ValueError(f"p_EP: expected 3 coordinates, got {p_EP.shape}")
        self.plant = plant
        self.joints = joints
        self.frame_E = frame_E
        self.p_EP = p_EP.reshape(3, 1)
        self.task_axes = np.array(axes)
        self.q_index = np.array([j.position_start() for j in joints])
        self.v_index = np.array([j.velocity_start() for j in joints])
        self.num_joints = len(joints)
        self.num_task = len(axes)
        #: size of the ``desired_trajectory`` input of a controller on this task: ``[x_d; xdot_d; xddot_d]``
        self.desired_size = 3 * len(axes)
        self.num_plant_states = plant.num_multibody_states()
        self._scratch = threading.local()  # a plant context per thread (see scratch_context)
        self._world = plant.world_frame()
        # Fast path: index arrays that are arithmetic progressions become slices (views, no
        # fancy-index copies).
        nq = plant.num_positions()
        self._nq = nq
        self._axes_sel = _as_slice(self.task_axes)
        self._q_sel = _as_slice(self.q_index)
        self._v_sel = _as_slice(self.v_index)
        self._is_float = isinstance(plant, MultibodyPlant)
        self._autodiff: EndEffectorKinematics | None = None
        self._chain: tuple | None = None

    def to_autodiff(self) -> "EndEffectorKinematics":
        """The same kinematics on ``plant.ToAutoDiffXd()`` (same joints, frame, task point
        and axes, looked up by index), made once and kept. Its :meth:`measure` takes and
        returns object arrays of ``AutoDiffXd``. It is a private copy of the model (the
        controller reads only kinematics from it), so a converted diagram need not hand
        its converted plant to the controller."""
        if not self._is_float:
            return self
        if self._autodiff is None:
            plant_ad = self.plant.ToAutoDiffXd()
            joints = [plant_ad.get_joint(j.index()) for j in self.joints]
            self._autodiff = EndEffectorKinematics(
                plant_ad, joints, plant_ad.get_frame(self.frame_E.index()), self.p_EP.reshape(3), self.task_axes
            )
        return self._autodiff

    #: the kind of task: ``"position"`` (rows ``task_axes`` of ``p_WP``); ``"pose"``:
    #: :class:`~safl.systems.tasks.pose.PoseKinematics`
    task = "position"

    def reduce(self, meas: TaskMeasurement, desired: np.ndarray) -> tuple[TaskMeasurement, np.ndarray]:
        """``(meas, desired)`` in the coordinates the laws take: unchanged for a position task
        (a pose task turns its orientation into 3 error coordinates,
        :meth:`safl.systems.tasks.pose.PoseKinematics.reduce`)."""
        return meas, desired

    def task_bias_acceleration(self, context) -> np.ndarray:
        """``Jdot qdot`` of the task coordinates (``(m,)``) at the state in ``context`` (a context of
        :attr:`plant`), for computed torque."""
        return self.plant.CalcBiasTranslationalAcceleration(
            context, JacobianWrtVariable.kV, self.frame_E, self.p_EP, self._world, self._world
        )[self.task_axes, 0]

    def chain_arrays(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The packed serial chain ``(ci, cf)`` of
        :func:`safl.systems.control.kernels.kinematics.chain_kinematics` (the compiled twin of
        :meth:`measure`), or ``None`` when it does not apply: a non-``float`` plant, a
        joint on the path that is neither revolute, prismatic nor a weld, or driven
        joints that are not exactly the movable joints of the path world -> ``frame_E``.
        Read once from the plant (joint axes, the constant frame poses), then kept."""
        if self._chain is None:
            self._chain = (_pack_chain(self),)
        return self._chain[0]

    def scratch_context(self):
        """The scratch plant context of the calling thread (made on first use), for
        kinematic queries at a given state. Each use sets the whole state before reading it, so successive calls for
        different controller contexts cannot see each other's values; a thread of its own
        gets its own scratch context."""
        ctx = getattr(self._scratch, "context", None)
        if ctx is None:
            ctx = self._scratch.context = self.plant.CreateDefaultContext()
        return ctx

    def measure(self, plant_state: np.ndarray) -> TaskMeasurement:
        """``TaskMeasurement`` at the plant state ``[q_all; v_all]`` (a pure function of
        ``plant_state``: nothing is remembered between calls; the controllers keep the
        measurement of a context in a cache entry of that context). On a ``float`` plant
        the arrays are read-only (they may be shared by the evaluations that read the cache
        entry); copy them before modifying."""
        if not self._is_float:
            return self._measure_any(np.asarray(plant_state))
        plant_state = np.asarray(plant_state, dtype=float)
        plant = self.plant
        ctx = self.scratch_context()
        plant.SetPositionsAndVelocities(ctx, plant_state)
        nq = self._nq
        q_all = plant_state[:nq]
        v_all = plant_state[nq:]
        p_WP = plant.CalcPointsPositions(ctx, self.frame_E, self.p_EP, self._world)[:, 0]
        Jv = plant.CalcJacobianTranslationalVelocity(
            ctx, JacobianWrtVariable.kV, self.frame_E, self.p_EP, self._world, self._world
        )
        J_task = Jv[self._axes_sel]
        meas = TaskMeasurement(
            q=q_all[self._q_sel].copy(),
            v=v_all[self._v_sel].copy(),
            x=p_WP[self._axes_sel].copy(),
            xdot=J_task @ v_all,
            J=np.ascontiguousarray(J_task[:, self._v_sel]),
        )
        for arr in (meas.q, meas.v, meas.x, meas.xdot, meas.J):
            arr.setflags(write=False)
        return meas

    def _measure_any(self, plant_state: np.ndarray) -> TaskMeasurement:
        """:meth:`measure` for a non-``float`` plant (no memo, no read-only flags)."""
        plant, ctx = self.plant, self.scratch_context()
        plant.SetPositionsAndVelocities(ctx, plant_state)
        v_all = plant_state[self._nq :]
        p_WP = plant.CalcPointsPositions(ctx, self.frame_E, self.p_EP, self._world)[:, 0]
        Jv = plant.CalcJacobianTranslationalVelocity(
            ctx, JacobianWrtVariable.kV, self.frame_E, self.p_EP, self._world, self._world
        )
        J_task = Jv[self.task_axes]
        return TaskMeasurement(
            q=plant_state[self.q_index],
            v=v_all[self.v_index],
            x=p_WP[self.task_axes],
            xdot=J_task @ v_all,
            J=J_task[:, self.v_index],
        )


def _pack_chain(kin: EndEffectorKinematics):
    """``(ci, cf)`` of the chain of ``kin`` (see :meth:`EndEffectorKinematics.chain_arrays`)."""
    if not kin._is_float:
        return None
    try:
        joints, axes, prismatic, R_WF1, p_WF1, R_c, offsets, rows = serial_structure(
            kin.plant, kin.joints, kin.frame_E, kin.p_EP.reshape(3), kin.task_axes
        )
    except ValueError:
        return None
    path = [j for j in path_joints(kin.plant, kin.frame_E) if j.num_velocities() > 0]
    if any(j.type_name() not in ("revolute", "prismatic") for j in path) or any(
        j.type_name() not in ("revolute", "prismatic", "weld") for j in path_joints(kin.plant, kin.frame_E)
    ):
        return None
    n, m = len(joints), len(rows)
    ci = np.array(
        [n, m, kin._nq]
        + [j.position_start() for j in joints]
        + [j.velocity_start() for j in joints]
        + [int(b) for b in prismatic]
        + list(rows),
        dtype=np.int64,
    )
    cf = np.concatenate(
        [
            np.asarray(R_WF1, float).reshape(-1),
            np.asarray(p_WF1, float),
            axes.reshape(-1),
            np.asarray(R_c, float).reshape(-1),
            np.asarray(offsets, float).reshape(-1),
        ]
    )
    return ci, np.ascontiguousarray(cf)


def _as_slice(index: np.ndarray):
    """``index`` as an equivalent ``slice`` when it is an increasing arithmetic progression,
    else unchanged (both select the same elements, in the same order)."""
    index = np.asarray(index, dtype=int)
    if len(index) == 0:
        return index
    if len(index) == 1:
        return slice(int(index[0]), int(index[0]) + 1)
    step = int(index[1] - index[0])
    if step > 0 and np.all(np.diff(index) == step):
        return slice(int(index[0]), int(index[-1]) + 1, step)
    return index


def with_task_state(meas: TaskMeasurement, task_state: np.ndarray, m: int) -> TaskMeasurement:
    """``meas`` with ``x``, ``xdot`` replaced by ``task_state = [x; xdot]`` (``(2 m,)``); ``q``,
    ``v`` and ``J`` are kept. Any scalar type."""
    y = np.asarray(task_state)
    if y.dtype != object:
        y = y.astype(float)
    return replace(meas, x=y[:m].copy(), xdot=y[m : 2 * m].copy())
