r"""Desired poses: a position path (any of :mod:`safl.systems.tasks.trajectories`) with an orientation path.

Output port ``desired_trajectory`` (19 entries, world frame)::

    [p_d (3), Q_d (4: w x y z); v_d (3), omega_d (3); a_d (3), alpha_d (3)]

Every orientation path turns the hand from its measured start orientation ``R_s`` (the arm's
``R_WE(q0)``, so the path begins at the hand, at rest) about one axis ``k`` fixed in the
start frame:

.. math::  R_d(t) = R_s\,\mathrm{Rot}(k, \phi(t)),\qquad
           \omega_d = \dot\phi\, R_s k,\qquad \alpha_d = \ddot\phi\, R_s k,
           \qquad Q_d = Q_s \otimes [\cos\tfrac\phi2,\ \sin\tfrac\phi2\, k]

(the axis is constant in the world because ``R_s Rot(k, phi) k = R_s k``). Kinds
(``trajectory.orientation.kind``):

- ``hold``: ``phi = 0``, the start orientation held.
- ``target``: slerp from ``R_s`` to the target ``Q_target`` from ``start_s`` over ``duration_s``:
  ``(k, theta) = log(R_s^T R_target)`` (the short way, ``theta <= pi``), ``phi = theta s(tau)`` with the
  quintic ``s`` of :func:`~safl.systems.tasks.trajectories.quintic_blend` (at rest at both ends).
- ``tool_axis``: a rotation about an axis of the hand ``k = axis_E``: ``phi = b(t) A sin(w t +
  phase)``, entered through the quintic ``b`` over ``trajectory.smooth_start_s`` (``b = 1`` after;
  ``phi, phi', phi''`` vanish at ``t = 0`` when the blend is on).

The position part is the scenario's position path with its smooth start (from ``p(q0)``).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, LeafSystem
from safl.systems.tasks.pose import (
    POSE_DESIRED_SIZE,
    quaternion_multiply,
    quaternion_to_rotation,
    rotation_to_quaternion,
)
from safl.systems.tasks.trajectories import quintic_blend
from safl.systems.tasks.trajectory_kernels import ORIENTATION_CODES, orientation_into, pose_into

#: ``trajectory.orientation.kind`` values (``none``: a position task)
ORIENTATION_KINDS = ("none", "hold", "target", "tool_axis")
#: tolerance on unit norms of quaternions and axes given in a scenario
UNIT_TOL = 1e-6


def _unit(name: str, value, size: int) -> np.ndarray:
    v = np.asarray(value, dtype=float).reshape(-1) if np.ndim(value) <= 1 else np.full(0, np.nan)
    if v.shape != (size,) or not np.all(np.isfinite(v)):
        raise ValueError(f"trajectory.orientation.{name}: expected {size} finite entries, got {list(np.ravel(value))}")
    norm = float(np.linalg.norm(v))
    if abs(norm - 1.0) > UNIT_TOL:
        raise ValueError(
            f"trajectory.orientation.{name}: must have unit norm (within {UNIT_TOL:g}), got norm {norm:.6g}"
        )
    return v / norm


def _finite(name: str, value, positive: bool = False, nonnegative: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"trajectory.orientation.{name}: expected a number, got {value!r}") from None
    if not np.isfinite(v) or (positive and not v > 0) or (nonnegative and v < 0):
        rng = " and > 0" if positive else (" and >= 0" if nonnegative else "")
        raise ValueError(f"trajectory.orientation.{name}: must be finite{rng}, got {value}")
    return v


def interleave_pose(y: np.ndarray, qwa: np.ndarray, out: np.ndarray) -> None:
    """Writes the 19-entry desired pose ``[p_d, Q_d, v_d, omega_d, a_d, alpha_d]`` into ``out``
    from the position path's ``y = [p, v, a]`` (9) and the orientation's ``qwa = [Q, omega,
    alpha]`` (10)."""
    out[0:3] = y[0:3]
    out[3:7] = qwa[0:4]
    out[7:10] = y[3:6]
    out[10:13] = qwa[4:7]
    out[13:16] = y[6:9]
    out[16:19] = qwa[7:10]


class OrientationPath:
    """``phi(t)`` and its derivatives about the axis ``k`` (start frame) from ``Q_start``
    (module docstring); :meth:`evaluate` gives ``(Q_d, omega_d, alpha_d)``.

    Args:
        config: the scenario's ``trajectory.orientation`` block
            (:class:`~safl.models.scenarios.schema.OrientationScenario`).
        Q_start: the measured start orientation ``Q_WE(q0)`` ``[w, x, y, z]``.
        smooth_start_s: the position path's blend duration (the ``tool_axis`` blend) [s], >= 0.

    Raises:
        ValueError: an unknown kind, a non-unit quaternion or axis, a negative or zero duration
            (one line naming the field).
    """

    def __init__(self, config, Q_start: Sequence[float], smooth_start_s: float = 0.0):
        kind = config.kind
        if kind not in ORIENTATION_KINDS[1:]:
            raise ValueError(
                f"trajectory.orientation.kind: expected one of {list(ORIENTATION_KINDS[1:])} on a pose task, "
                f"got {kind!r}"
            )
        self.kind = kind
        self.Q_start = _unit("Q_start", Q_start, 4)
        R_s = quaternion_to_rotation(self.Q_start)
        self._R_s = R_s
        self.k = np.array([0.0, 0.0, 1.0])
        self.theta = 0.0
        self.amplitude = self.rate = self.phase = 0.0
        self.start_s = self.duration_s = 0.0
        self.blend_s = _finite("smooth_start_s", smooth_start_s, nonnegative=True)
        if kind == "target":
            Q_t = _unit("quaternion_wxyz", config.quaternion_wxyz, 4)
            self.start_s = _finite("start_s", config.start_s, nonnegative=True)
            self.duration_s = _finite("duration_s", config.duration_s, positive=True)
            Q_rel = quaternion_multiply(np.array([self.Q_start[0], *(-self.Q_start[1:])]), Q_t)  # R_s^T R_t
            if Q_rel[0] < 0:
                Q_rel = -Q_rel  # the short way
            s = float(np.linalg.norm(Q_rel[1:]))
            self.theta = 2.0 * float(np.arctan2(s, Q_rel[0]))
            if s > 1e-12:
                self.k = Q_rel[1:] / s
        elif kind == "tool_axis":
            self.k = _unit("axis_E", config.axis_E, 3)
            self.amplitude = _finite("amplitude_rad", config.amplitude_rad)
            self.rate = _finite("rate", config.rate)
            self.phase = _finite("phase", config.phase)
        self.axis_W = R_s @ self.k
        #: the compiled float path's parameters (systems/tasks/trajectory_kernels.py: orientation_into)
        self.kernel_code = ORIENTATION_CODES[kind]
        self.kernel_floats = np.array(
            [*self.Q_start, *self.k, *self.axis_W, self.theta, self.start_s, self.duration_s]
            + [self.amplitude, self.rate, self.phase, self.blend_s],
            dtype=float,
        )

    def angle(self, t: float) -> tuple[float, float, float]:
        """``(phi, phi', phi'')`` at ``t`` [rad, rad/s, rad/s^2] (scalar math: it runs at every
        sample of a 1 kHz loop)."""
        if self.kind == "hold":
            return 0.0, 0.0, 0.0
        if self.kind == "target":
            s, ds, dds = quintic_blend(float((t - self.start_s) / self.duration_s))
            T = self.duration_s
            return self.theta * s, self.theta * ds / T, self.theta * dds / (T * T)
        A, w, ph = self.amplitude, self.rate, self.phase
        sn, cs = math.sin(w * t + ph), math.cos(w * t + ph)
        f, df, ddf = A * sn, A * w * cs, -A * w * w * sn
        if self.blend_s > 0 and t < self.blend_s:
            b, db, ddb = quintic_blend(float(t / self.blend_s))
            T = self.blend_s
            db, ddb = db / T, ddb / (T * T)
            return b * f, db * f + b * df, ddb * f + 2 * db * df + b * ddf
        return f, df, ddf

    def evaluate_into(self, t: float, out: np.ndarray) -> None:
        """Writes ``[Q_d (4); omega_d (3); alpha_d (3)]`` at ``t`` into ``out`` (10,): ``Q_d = Q_s
        (x) [cos(phi/2), sin(phi/2) k]`` normalized, ``omega_d = phi' R_s k``, ``alpha_d = phi'' R_s
        k`` (module docstring; the one implementation, :meth:`evaluate` reads it), in one compiled
        call (:func:`~safl.systems.tasks.trajectory_kernels.orientation_into`, the arithmetic of
        :meth:`angle` and of the product above)."""
        orientation_into(float(t), self.kernel_code, self.kernel_floats, out, 0, 4, 7)

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(Q_d (4,), omega_d (3,), alpha_d (3,))`` at ``t`` (:meth:`evaluate_into`)."""
        out = np.empty(10)
        self.evaluate_into(t, out)
        return out[:4], out[4:7], out[7:]


class _PoseAssembler(LeafSystem):
    """``[p_d; v_d; a_d]`` (9) in, the 19-entry pose desired vector out."""

    def __init__(self, orientation: OrientationPath):
        LeafSystem.__init__(self)
        self._orientation = orientation
        self._in = self.DeclareVectorInputPort("position_trajectory", 9)
        self.DeclareVectorOutputPort("desired_trajectory", BasicVector(POSE_DESIRED_SIZE), self._calc)
        self._qwa = np.empty(10)  # [Q_d; omega_d; alpha_d] of the sample being assembled

    def _calc(self, context, output):
        y = self._in.Eval(context)
        qwa = self._qwa
        self._orientation.evaluate_into(context.get_time(), qwa)
        interleave_pose(y, qwa, output.get_mutable_value())


class _PoseSource(LeafSystem):
    """The 19-entry pose desired vector at the context's time, written by
    :meth:`PoseTrajectory.evaluate_into` (one Python call per sample; depends on time only)."""

    def __init__(self, pose: "PoseTrajectory"):
        LeafSystem.__init__(self)
        self._evaluate_into = pose.evaluate_into
        self.DeclareVectorOutputPort(
            "desired_trajectory", BasicVector(POSE_DESIRED_SIZE), self._calc, {self.time_ticket()}
        )

    def _calc(self, context, output):
        self._evaluate_into(context.get_time(), output.get_mutable_value())


class PoseTrajectory(Diagram):
    """A position path (a trajectory diagram of :mod:`safl.systems.tasks.trajectories` on 3
    coordinates, with its smooth start) and an :class:`OrientationPath`; output
    ``desired_trajectory`` (19 entries, module docstring).

    ``in_floats=False``: the position diagram (C++ ``Sine`` blocks, the smooth start's Python
    blend) inside this diagram, its output and the orientation assembled by a Python system.
    ``in_floats=True`` (the sampled loops, :func:`~safl.models.assembly.controller_side.scenario_trajectory`):
    one Python system writing :meth:`evaluate_into` (both paths in floats), one call per 1 kHz
    sample instead of three; the position diagram stays outside, as :attr:`position`. The two
    agree to round-off (the C++ ``Sine``'s ``sin`` is not libm's: 1e-13 relative on the sampled
    pose metrics); the continuous loops keep the first, whose adaptive steps would carry that
    round-off into their committed figures (1e-7 relative on ``orientation_error_final_rad``)."""

    def __init__(self, position, orientation: OrientationPath, *, in_floats: bool = False):
        Diagram.__init__(self)
        if int(getattr(position, "num_task", 0)) != 3:
            raise ValueError(
                "trajectory: a pose task needs a 3-D position path (center, axes with 3 entries), got "
                f"{getattr(position, 'num_task', '?')} coordinates"
            )
        self.position = position
        self.orientation = orientation
        self.num_task = 6
        self._y, self._qwa = np.empty(9), np.empty(10)  # (evaluate_into's scratch)
        # evaluate_into's compiled route: the position path's own (a harmonic path, with its smooth start)
        self._kernel_position = getattr(position, "kernel_path", None)
        self.in_floats = bool(in_floats)
        builder = DiagramBuilder()
        if self.in_floats:
            source = builder.AddNamedSystem("pose", _PoseSource(self))
        else:
            builder.AddNamedSystem("position", position)
            source = builder.AddNamedSystem("pose", _PoseAssembler(orientation))
            builder.Connect(position.get_output_port_desired_trajectory(), source.get_input_port())
        self._port = builder.ExportOutput(source.get_output_port(), "desired_trajectory")
        builder.BuildInto(self)

    def get_output_port_desired_trajectory(self):
        """``[p_d, Q_d; v_d, omega_d; a_d, alpha_d]`` (19)."""
        return self.get_output_port(self._port)

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``([p_d; Q_d] (7,), [v_d; omega_d] (6,), [a_d; alpha_d] (6,))`` at ``t`` [s]."""
        p, v, a = self.position.evaluate(t)
        Q, w, al = self.orientation.evaluate(t)
        return np.concatenate([p, Q]), np.concatenate([v, w]), np.concatenate([a, al])

    def evaluate_into(self, t: float, out: np.ndarray) -> None:
        """Writes the 19-entry desired vector ``[p_d, Q_d, v_d, omega_d, a_d, alpha_d]`` at ``t``
        [s] into ``out`` (the flat :meth:`evaluate`; the position path's and the orientation's
        own ``evaluate_into``, no numpy temporaries: the drive's 1 kHz cycle)."""
        if self._kernel_position is not None:  # a harmonic path (with its smooth start): one compiled call
            o = self.orientation
            pose_into(float(t), *self._kernel_position, o.kernel_code, o.kernel_floats, out)
            return
        y, qwa = self._y, self._qwa
        self.position.evaluate_into(t, y)
        self.orientation.evaluate_into(t, qwa)
        interleave_pose(y, qwa, out)


def make_pose_trajectory(
    config, p_start: Sequence[float], R_start: np.ndarray, *, in_floats: bool = False
) -> PoseTrajectory:
    """The pose trajectory of a scenario's ``trajectory`` block (position part by
    :func:`~safl.systems.tasks.trajectories.make_trajectory` from ``p_start``; orientation from
    ``R_start``, the hand's ``R_WE(q0)``; ``in_floats``: :class:`PoseTrajectory`'s)."""
    from safl.systems.tasks.trajectories import make_trajectory

    position = make_trajectory(config, x_start=p_start)
    orientation = OrientationPath(config.orientation, rotation_to_quaternion(R_start), config.smooth_start_s)
    return PoseTrajectory(position, orientation, in_floats=in_floats)
