"""Desired task-space trajectories as Drake source systems.

Output port ``desired_trajectory`` = ``[x_d; xdot_d; xddot_d]`` (shape ``(3 m,)``) in the
task coordinates, in closed form (no integration error):

- :class:`PaperTrajectory`, eq. (50): ``xdot_d = [-0.015 sin(0.1 t), 0.01 cos(0.2 t)]``
  integrated analytically from ``x_d(0)``:
  ``x_d = x_d(0) + [0.15 (cos(0.1 t) - 1), 0.05 sin(0.2 t)]``.
- :class:`CircleTrajectory`: ``x_d = c + R [cos(w t + phase), sin(w t + phase)]``.

Both are sinusoids per coordinate, ``x_d = offset + A sin(omega t + phi)``, so they are
built as small Drake diagrams of C++ primitives (``Sine`` for the value and its two
derivatives, a constant offset, a multiplexer): the closed loop evaluates them without
Python. :meth:`evaluate` gives the same closed form in numpy for analysis code.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Adder, ConstantVectorSource, Multiplexer, Sine


class SinusoidalTaskTrajectory(Diagram):
    """``x_d(t) = offset + A * sin(omega * t + phi)`` per task coordinate, with its first two
    derivatives, on the output port ``desired_trajectory`` (``[x_d; xdot_d; xddot_d]``).

    Args:
        offset, amplitude, frequency, phase: shape ``(m,)`` each; [m], [m], [rad/s], [rad].
    """

    def __init__(self, offset: Sequence[float], amplitude: Sequence[float], frequency: Sequence[float],
                 phase: Sequence[float]):
        Diagram.__init__(self)
        self._offset = np.asarray(offset, dtype=float)
        self._A = np.asarray(amplitude, dtype=float)
        self._w = np.asarray(frequency, dtype=float)
        self._phi = np.asarray(phase, dtype=float)
        m = self._offset.size
        for name, v in (("amplitude", self._A), ("frequency", self._w), ("phase", self._phi)):
            if v.shape != (m,) or not np.all(np.isfinite(v)):
                raise ValueError(f"trajectory {name}: expected {m} finite entries, got {v}")
        self.num_task = m
        builder = DiagramBuilder()
        sine = builder.AddNamedSystem("sine", Sine(self._A, self._w, self._phi))
        offset_source = builder.AddNamedSystem("offset", ConstantVectorSource(self._offset))
        add = builder.AddNamedSystem("add_offset", Adder(2, m))
        mux = builder.AddNamedSystem("stack", Multiplexer([m, m, m]))
        builder.Connect(offset_source.get_output_port(), add.get_input_port(0))
        builder.Connect(sine.get_output_port(0), add.get_input_port(1))
        builder.Connect(add.get_output_port(), mux.get_input_port(0))
        builder.Connect(sine.get_output_port(1), mux.get_input_port(1))
        builder.Connect(sine.get_output_port(2), mux.get_input_port(2))
        self._port = builder.ExportOutput(mux.get_output_port(), "desired_trajectory")
        builder.BuildInto(self)

    def get_output_port_desired_trajectory(self):
        return self.get_output_port(self._port)

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x_d, xdot_d, xddot_d)`` at time ``t`` [s], in numpy."""
        a = self._w * t + self._phi
        s, c = np.sin(a), np.cos(a)
        return self._offset + self._A * s, self._A * self._w * c, -self._A * self._w**2 * s


class PaperTrajectory(SinusoidalTaskTrajectory):
    """Eq. (50) of the paper, from ``x0 = x_d(0)`` [m] (default (0.65, 0.25))."""

    def __init__(self, x0: Sequence[float] = (0.65, 0.25)):
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (2,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"trajectory.x0: expected 2 finite coordinates [m], got {x0}")
        self.x0 = x0
        # x_d = x0 + [0.15 (cos(0.1 t) - 1), 0.05 sin(0.2 t)], cos(a) = sin(a + pi/2)  (50)
        super().__init__(offset=x0 - [0.15, 0.0], amplitude=[0.15, 0.05], frequency=[0.1, 0.2],
                         phase=[np.pi / 2, 0.0])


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
        super().__init__(offset=c, amplitude=[radius, radius], frequency=[rate, rate],
                         phase=[phase + np.pi / 2, phase])


#: ``trajectory.kind`` of a scenario -> the builder of its source system.
TRAJECTORY_KINDS = {
    "paper": lambda tr: PaperTrajectory(tr.x0),  # eq. (50)
    "circle": lambda tr: CircleTrajectory(tr.center, tr.radius, tr.rate, tr.phase),
}


def make_trajectory(config) -> SinusoidalTaskTrajectory:
    """The source system of a scenario's ``trajectory`` block
    (:class:`~safl.systems.config.TrajectoryScenario`).

    Raises:
        ValueError: an unknown ``kind`` (the message lists the valid ones) or bad geometry.
    """
    if config.kind not in TRAJECTORY_KINDS:
        raise ValueError(f"trajectory.kind: expected one of {list(TRAJECTORY_KINDS)}, got {config.kind!r}")
    return TRAJECTORY_KINDS[config.kind](config)
