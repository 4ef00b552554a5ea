r"""Desired task-space trajectories as Drake source systems.

Output port ``desired_trajectory`` = ``[x_d; xdot_d; xddot_d]`` (shape ``(3 m,)``) in the
task coordinates, in closed form (no integration error):

- :class:`PaperTrajectory`, eq. (50): ``xdot_d = [-0.015 sin(0.1 t), 0.01 cos(0.2 t)]``
  integrated analytically from ``x_d(0)``:
  ``x_d = x_d(0) + [0.15 (cos(0.1 t) - 1), 0.05 sin(0.2 t)]``.
- :class:`CircleTrajectory`: ``x_d = c + R [cos(w t + phase), sin(w t + phase)]``.

For ``m`` task coordinates (any ``m``, e.g. 3-D position):

- :class:`PlaneCircleTrajectory`: a circle in any plane,
  ``x_d = c + R (cos(w t + phase) u + sin(w t + phase) v)`` with orthonormal ``u, v``.
- :class:`LissajousTrajectory`: ``x_d,i = c_i + A_i sin(w_i t + phi_i)`` per coordinate.
- :class:`FigureEightTrajectory`: a lemniscate of Gerono in the plane of ``u, v``,
  ``x_d = c + a sin(w t + phase) u + b sin(2 (w t + phase)) v``.
- :class:`SmoothStart`: wraps any of these and blends from the robot's actual initial
  position ``x(0)`` (at rest) into it over ``T_blend`` with a quintic (below).

All but :class:`SmoothStart` are sums of sinusoids per coordinate, ``x_d = offset + sum_k
A_k sin(omega_k t + phi_k)``, built as small Drake diagrams of C++ primitives (``Sine`` for
the value and its two derivatives, a constant offset, adders, a multiplexer): the closed
loop evaluates them without Python. :meth:`evaluate` gives the same closed form in numpy
for analysis code.

Smooth start. With ``tau = t / T_blend`` and the quintic ``s(tau) = 10 tau^3 - 15 tau^4 +
6 tau^5`` (``s = s' = s'' = 0`` at ``tau = 0``, ``s = 1, s' = s'' = 0`` at ``tau = 1``),

.. math::  x_b = x_s + s\,(x_r - x_s),\quad
           \dot x_b = \dot s\,(x_r - x_s) + s\,\dot x_r,\quad
           \ddot x_b = \ddot s\,(x_r - x_s) + 2 \dot s\,\dot x_r + s\,\ddot x_r

for ``t < T_blend`` (``x_r`` the wrapped trajectory, ``x_s`` the start), ``x_b = x_r`` after:
at ``t = 0`` the desired state is ``(x_s, 0, 0)`` (the arm at rest: no initial error, no
torque spike), at ``T_blend`` position, velocity and acceleration join ``x_r`` continuously
(C2). The blend is a Python ``LeafSystem`` (vectorised numpy, a few microseconds per
evaluation) fed by the wrapped C++ diagram.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Adder, ConstantVectorSource, Multiplexer, Sine
from safl.systems.tasks.trajectory_kernels import position_into


def _vector(name: str, value, size: int | None = None, min_size: int = 1) -> np.ndarray:
    v = np.asarray(value, dtype=float).reshape(-1) if np.ndim(value) <= 1 else np.full(0, np.nan)
    if size is not None and v.shape != (size,):
        raise ValueError(f"trajectory.{name}: expected {size} finite entries, got {value}")
    if v.size < min_size or not np.all(np.isfinite(v)):
        raise ValueError(f"trajectory.{name}: expected at least {min_size} finite entries, got {value}")
    return v


def _scalar(name: str, value, positive: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"trajectory.{name}: expected a number, got {value!r}") from None
    if not np.isfinite(v) or (positive and not v > 0):
        raise ValueError(f"trajectory.{name}: must be finite{' and > 0' if positive else ''}, got {value}")
    return v


def _plane_axes(u, v, m: int, tol: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    u, v = _vector("axis_u", u, m), _vector("axis_v", v, m)
    for name, a in (("axis_u", u), ("axis_v", v)):
        if abs(np.linalg.norm(a) - 1.0) > tol:
            raise ValueError(
                f"trajectory.{name}: must be a unit vector (|{name}| = 1 within {tol:g}), got norm "
                f"{np.linalg.norm(a):.6g}"
            )
    if abs(u @ v) > tol:
        raise ValueError(f"trajectory.axis_u, axis_v: must be orthogonal (|u . v| <= {tol:g}), got u . v = {u @ v:.6g}")
    return u, v


class HarmonicTaskTrajectory(Diagram):
    """``x_d(t) = offset + sum_k A_k * sin(omega_k * t + phi_k)`` per task coordinate (``K``
    harmonics), with its first two derivatives, on the output port ``desired_trajectory``
    (``[x_d; xdot_d; xddot_d]``); C++ ``Sine`` blocks only.

    Args:
        offset: shape ``(m,)`` [m].
        amplitude, frequency, phase: shape ``(K, m)`` each; [m], [rad/s], [rad].
    """

    def __init__(self, offset: Sequence[float], amplitude, frequency, phase):
        Diagram.__init__(self)
        self._offset = _vector("offset", offset)
        m = self._offset.size
        arrays = {}
        for name, v in (("amplitude", amplitude), ("frequency", frequency), ("phase", phase)):
            a = np.atleast_2d(np.asarray(v, dtype=float))
            if a.ndim != 2 or a.shape[1] != m or not np.all(np.isfinite(a)):
                raise ValueError(f"trajectory {name}: expected K x {m} finite entries, got {v}")
            arrays[name] = a
        K = arrays["amplitude"].shape[0]
        if any(a.shape[0] != K for a in arrays.values()):
            raise ValueError(
                f"trajectory: amplitude, frequency and phase need the same number of harmonics, got "
                f"{[a.shape[0] for a in arrays.values()]}"
            )
        self._A, self._w, self._phi = arrays["amplitude"], arrays["frequency"], arrays["phase"]
        self._Aw, self._Aw2 = self._A * self._w, self._A * self._w**2  # (evaluate's products)
        self.num_task = m
        #: the compiled float path's arrays (systems/tasks/trajectory_kernels.py: position_into)
        self.kernel_arrays = tuple(
            np.ascontiguousarray(a, dtype=float)
            for a in (self._offset, self._A, self._Aw, self._Aw2, self._w, self._phi)
        )
        builder = DiagramBuilder()
        offset_source = builder.AddNamedSystem("offset", ConstantVectorSource(self._offset))
        mux = builder.AddNamedSystem("stack", Multiplexer([m, m, m]))
        adders = [builder.AddNamedSystem(f"add_{d}", Adder(K + (d == 0), m)) for d in range(3)]
        builder.Connect(offset_source.get_output_port(), adders[0].get_input_port(K))
        for k in range(K):
            sine = builder.AddNamedSystem(f"sine{k}", Sine(self._A[k], self._w[k], self._phi[k]))
            for d in range(3):
                builder.Connect(sine.get_output_port(d), adders[d].get_input_port(k))
        for d in range(3):
            builder.Connect(adders[d].get_output_port(), mux.get_input_port(d))
        self._port = builder.ExportOutput(mux.get_output_port(), "desired_trajectory")
        builder.BuildInto(self)

    def get_output_port_desired_trajectory(self):
        """``[x_d; xdot_d; xddot_d]``, shape ``(3 m,)``."""
        return self.get_output_port(self._port)

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x_d, xdot_d, xddot_d)`` at time ``t`` [s], in numpy."""
        a = self._w * t + self._phi
        s, c = np.sin(a), np.cos(a)
        return (
            self._offset + (self._A * s).sum(axis=0),
            (self._Aw * c).sum(axis=0),  # (A w) c, A w^2: the products kept from the constructor
            -(self._Aw2 * s).sum(axis=0),
        )

    def evaluate_into(self, t: float, out: np.ndarray) -> None:
        """Writes ``[x_d; xdot_d; xddot_d]`` at ``t`` [s] into ``out`` (shape ``(3 m,)``): the
        arithmetic of :meth:`evaluate` term by term in the same order (the harmonics summed
        first to last, then the offset added) in one compiled call
        (:func:`~safl.systems.tasks.trajectory_kernels.position_into`; the drive's 1 kHz cycle;
        tests/test_trajectories.py holds it to :meth:`evaluate`)."""
        m = self.num_task
        position_into(float(t), *self.kernel_path, out, 0, m, 2 * m)

    @property
    def kernel_path(self) -> tuple:
        """``(kernel_arrays, T_blend, x_s)``: the arguments of
        :func:`~safl.systems.tasks.trajectory_kernels.position_into` before ``out`` (no smooth start:
        ``T_blend = 0``, ``x_s`` unused)."""
        return (*self.kernel_arrays, 0.0, self.kernel_arrays[0])


class SinusoidalTaskTrajectory(HarmonicTaskTrajectory):
    """``x_d(t) = offset + A * sin(omega * t + phi)`` per task coordinate: one harmonic of
    :class:`HarmonicTaskTrajectory`.

    Args:
        offset, amplitude, frequency, phase: shape ``(m,)`` each; [m], [m], [rad/s], [rad].
    """

    def __init__(
        self, offset: Sequence[float], amplitude: Sequence[float], frequency: Sequence[float], phase: Sequence[float]
    ):
        super().__init__(offset, [amplitude], [frequency], [phase])


class PaperTrajectory(SinusoidalTaskTrajectory):
    """Eq. (50) of the paper, from ``x0 = x_d(0)`` [m] (default (0.65, 0.25))."""

    def __init__(self, x0: Sequence[float] = (0.65, 0.25)):
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (2,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"trajectory.x0: expected 2 finite coordinates [m], got {x0}")
        self.x0 = x0
        # x_d = x0 + [0.15 (cos(0.1 t) - 1), 0.05 sin(0.2 t)], cos(a) = sin(a + pi/2)  (50)
        super().__init__(offset=x0 - [0.15, 0.0], amplitude=[0.15, 0.05], frequency=[0.1, 0.2], phase=[np.pi / 2, 0.0])


class CircleTrajectory(SinusoidalTaskTrajectory):
    """A circle of radius ``radius`` [m] about ``center`` at ``rate`` [rad/s]."""

    def __init__(self, center: Sequence[float], radius: float, rate: float, phase: float = 0.0):
        c = np.asarray(center, dtype=float)
        if c.shape != (2,) or not np.all(np.isfinite(c)):
            raise ValueError(f"trajectory.center: expected 2 finite coordinates [m], got {center}")
        if not (np.isfinite(radius) and radius > 0):
            raise ValueError(f"trajectory.radius: must be > 0 m, got {radius}")
        if not np.isfinite(rate):
            raise ValueError(f"trajectory.rate: must be finite [rad/s], got {rate}")
        self.center, self.radius, self.rate, self.phase = c, float(radius), float(rate), float(phase)
        super().__init__(offset=c, amplitude=[radius, radius], frequency=[rate, rate], phase=[phase + np.pi / 2, phase])


# --------------------------------------------------------------------------- m-D trajectories
class PlaneCircleTrajectory(HarmonicTaskTrajectory):
    """A circle ``x_d = c + R (cos(w t + phase) u + sin(w t + phase) v)`` in the plane spanned
    by the orthonormal ``axis_u``, ``axis_v`` (``m >= 2`` coordinates each).

    Args:
        center: ``c``, shape ``(m,)`` [m]. axis_u, axis_v: unit, orthogonal, shape ``(m,)``.
        radius: ``R > 0`` [m]. rate: ``w`` [rad/s]. phase [rad].

    Raises:
        ValueError: sizes differ, axes not orthonormal (within 1e-9), ``radius <= 0``,
            non-finite entries.
    """

    def __init__(
        self,
        center: Sequence[float],
        axis_u: Sequence[float],
        axis_v: Sequence[float],
        radius: float,
        rate: float,
        phase: float = 0.0,
    ):
        c = _vector("center", center, min_size=2)
        u, v = _plane_axes(axis_u, axis_v, c.size)
        R, w, ph = _scalar("radius", radius, positive=True), _scalar("rate", rate), _scalar("phase", phase)
        self.center, self.axis_u, self.axis_v, self.radius, self.rate, self.phase = c, u, v, R, w, ph
        # R (u cos a + v sin a) = R [u, v] . [sin(a + pi/2), sin(a)]: two harmonics of the same rate
        super().__init__(
            offset=c,
            amplitude=[R * u, R * v],
            frequency=np.full((2, c.size), w),
            phase=[np.full(c.size, ph + np.pi / 2), np.full(c.size, ph)],
        )


class LissajousTrajectory(HarmonicTaskTrajectory):
    """``x_d,i = c_i + A_i sin(w_i t + phi_i)`` per coordinate (a 3-D Lissajous curve for
    ``m = 3``; e.g. frequencies ``(w, 2 w, 3 w)``).

    Raises:
        ValueError: sizes differ, a negative amplitude, non-finite entries.
    """

    def __init__(
        self,
        center: Sequence[float],
        amplitude: Sequence[float],
        frequency: Sequence[float],
        phase: Sequence[float] | None = None,
    ):
        c = _vector("center", center)
        A = _vector("amplitude", amplitude, c.size)
        if np.any(A < 0):
            raise ValueError(f"trajectory.amplitude: every entry must be >= 0 [m], got {list(A)}")
        w = _vector("frequency", frequency, c.size)
        ph = np.zeros(c.size) if phase is None else _vector("phase", phase, c.size)
        self.center, self.amplitude, self.frequency, self.phases = c, A, w, ph
        super().__init__(offset=c, amplitude=[A], frequency=[w], phase=[ph])


class FigureEightTrajectory(HarmonicTaskTrajectory):
    """A figure-eight (lemniscate of Gerono) ``x_d = c + a sin(theta) u + b sin(2 theta) v``,
    ``theta = w t + phase``, in the plane of the orthonormal ``axis_u``, ``axis_v``.

    Args:
        center: shape ``(m,)`` [m]. axis_u, axis_v: unit, orthogonal, shape ``(m,)``.
        half_width: ``a > 0`` along ``u`` [m]. half_height: ``b > 0`` along ``v`` [m].
        rate: ``w`` [rad/s] (one figure per ``2 pi / |w|`` s). phase [rad].
    """

    def __init__(
        self,
        center: Sequence[float],
        axis_u: Sequence[float],
        axis_v: Sequence[float],
        half_width: float,
        half_height: float,
        rate: float,
        phase: float = 0.0,
    ):
        c = _vector("center", center, min_size=2)
        u, v = _plane_axes(axis_u, axis_v, c.size)
        a = _scalar("half_width", half_width, positive=True)
        b = _scalar("half_height", half_height, positive=True)
        w, ph = _scalar("rate", rate), _scalar("phase", phase)
        self.center, self.axis_u, self.axis_v, self.rate, self.phase = c, u, v, w, ph
        self.half_width, self.half_height = a, b
        super().__init__(
            offset=c,
            amplitude=[a * u, b * v],
            frequency=[np.full(c.size, w), np.full(c.size, 2 * w)],
            phase=[np.full(c.size, ph), np.full(c.size, 2 * ph)],
        )


def quintic_blend(tau):
    """``(s, s', s'')`` of ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5`` on ``[0, 1]`` (clamped outside;
    a Python ``float`` stays one: the same arithmetic without numpy's scalar overhead)."""
    tau = min(max(tau, 0.0), 1.0) if isinstance(tau, float) else np.clip(tau, 0.0, 1.0)
    t2 = tau * tau
    return (
        t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2),
        30.0 * t2 * (1.0 - tau) ** 2,
        60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau),
    )


def _blend(t, T, x_s, xr, vr, ar):
    s, ds, dds = quintic_blend(t / T)
    ds, dds = ds / T, dds / (T * T)
    d = xr - x_s
    return x_s + s * d, ds * d + s * vr, dds * d + 2.0 * ds * vr + s * ar


class _BlendSystem(LeafSystem):
    """``[x_r; xdot_r; xddot_r]`` in, the smooth-start blend out (module docstring)."""

    def __init__(self, x_start: np.ndarray, T_blend: float):
        LeafSystem.__init__(self)
        self._x_s, self._T = x_start, T_blend
        m = x_start.size
        self._m = m
        self._in = self.DeclareVectorInputPort("reference_trajectory", 3 * m)
        self.DeclareVectorOutputPort("desired_trajectory", BasicVector(3 * m), self._calc)

    def _calc(self, context, output):
        y = self._in.Eval(context)
        t = context.get_time()
        if t >= self._T:
            output.SetFromVector(y)
            return
        m = self._m
        output.SetFromVector(np.concatenate(_blend(t, self._T, self._x_s, y[:m], y[m : 2 * m], y[2 * m :])))


class SmoothStart(Diagram):
    """Blends from the robot's initial task position ``x_start`` (at rest) into ``trajectory``
    over ``T_blend`` seconds with a quintic (C2 at both ends; module docstring).

    Args:
        trajectory: a trajectory diagram of this module (has ``num_task``, ``evaluate`` and
            ``get_output_port_desired_trajectory``). It becomes part of this diagram.
        x_start: ``x(0)``, the end-effector task position at the initial configuration [m],
            shape ``(m,)``.
        T_blend: blend duration [s], ``> 0``.

    Raises:
        ValueError: ``x_start`` of the wrong size or non-finite, ``T_blend <= 0``, a
            ``trajectory`` without ``evaluate``/``num_task``.
    """

    def __init__(self, trajectory, x_start: Sequence[float], T_blend: float):
        Diagram.__init__(self)
        if not all(hasattr(trajectory, a) for a in ("num_task", "evaluate", "get_output_port_desired_trajectory")):
            raise ValueError(
                f"trajectory: expected a task-trajectory diagram of safl.systems.tasks.trajectories, got "
                f"{type(trajectory).__name__}"
            )
        m = int(trajectory.num_task)
        self.x_start = _vector("x_start", x_start, m)
        self.T_blend = _scalar("T_blend", T_blend, positive=True)
        self.reference = trajectory
        self.num_task = m
        self._x_s = np.ascontiguousarray(self.x_start, dtype=float)  # (evaluate_into's)
        builder = DiagramBuilder()
        builder.AddNamedSystem("reference", trajectory)
        blend = builder.AddNamedSystem("smooth_start", _BlendSystem(self.x_start.copy(), self.T_blend))
        builder.Connect(trajectory.get_output_port_desired_trajectory(), blend.get_input_port())
        self._port = builder.ExportOutput(blend.get_output_port(), "desired_trajectory")
        builder.BuildInto(self)

    def get_output_port_desired_trajectory(self):
        """``[x_d; xdot_d; xddot_d]``, shape ``(3 m,)``."""
        return self.get_output_port(self._port)

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x_d, xdot_d, xddot_d)`` at time ``t`` [s], in numpy."""
        xr, vr, ar = self.reference.evaluate(t)
        if t >= self.T_blend:
            return xr, vr, ar
        return _blend(t, self.T_blend, self.x_start, xr, vr, ar)

    def evaluate_into(self, t: float, out: np.ndarray) -> None:
        """Writes ``[x_d; xdot_d; xddot_d]`` at ``t`` [s] into ``out`` (shape ``(3 m,)``): the
        wrapped harmonic path and the blend of :func:`_blend`, element by element with the same
        arithmetic in the same order, in one compiled call
        (:func:`~safl.systems.tasks.trajectory_kernels.position_into`); a wrapped trajectory
        without that path (none of the shipped kinds) falls back to :meth:`evaluate`."""
        m = self.num_task
        path = self.kernel_path
        if path is None:  # a reference without the compiled path: the numpy oracle
            out[:] = np.concatenate(self.evaluate(t))
            return
        position_into(float(t), *path, out, 0, m, 2 * m)

    @property
    def kernel_path(self) -> tuple | None:
        """``(kernel_arrays, T_blend, x_s)`` of :func:`~safl.systems.tasks.trajectory_kernels.position_into`
        (the wrapped harmonic path blended from ``x_start``), or ``None`` when the wrapped
        trajectory has no compiled path."""
        arrays = getattr(self.reference, "kernel_arrays", None)
        return None if arrays is None else (*arrays, self.T_blend, self._x_s)


#: ``trajectory.kind`` of a scenario -> the builder of its source system.
def _circle(tr):
    if not tr.axis_u and not tr.axis_v:  # the task plane of a planar arm
        return CircleTrajectory(tr.center, tr.radius, tr.rate, tr.phase)
    return PlaneCircleTrajectory(tr.center, tr.axis_u, tr.axis_v, tr.radius, tr.rate, tr.phase)


#: ``trajectory.kind`` of a scenario -> the builder of its source system (one registry).
TRAJECTORY_KINDS = {
    "paper": lambda tr: PaperTrajectory(tr.x0),  # eq. (50)
    "circle": _circle,
    "lissajous": lambda tr: LissajousTrajectory(tr.center, tr.amplitude, tr.frequency, tr.phases or None),
    "figure_eight": lambda tr: FigureEightTrajectory(
        tr.center, tr.axis_u, tr.axis_v, tr.half_width, tr.half_height, tr.rate, tr.phase
    ),
}


def make_trajectory(config, x_start: Sequence[float] | None = None):
    """The source system of a scenario's ``trajectory`` block
    (:class:`~safl.models.scenarios.schema.TrajectoryScenario`); with ``config.smooth_start_s > 0``
    it is wrapped in :class:`SmoothStart` from ``x_start`` (the arm's ``x(q0)`` [m], required then).

    Raises:
        ValueError: an unknown ``kind`` (the message lists the valid ones) or bad geometry.
    """
    if config.kind not in TRAJECTORY_KINDS:
        raise ValueError(f"trajectory.kind: expected one of {list(TRAJECTORY_KINDS)}, got {config.kind!r}")
    trajectory = TRAJECTORY_KINDS[config.kind](config)
    T = _scalar("smooth_start_s", config.smooth_start_s)
    if T < 0:
        raise ValueError(f"trajectory.smooth_start_s: must be >= 0 s (0 = off), got {T}")
    if T == 0:
        return trajectory
    if x_start is None:
        raise ValueError("trajectory.smooth_start_s: the smooth start needs the arm's initial task position x_start")
    return SmoothStart(trajectory, x_start, T)
