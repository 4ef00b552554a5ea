"""Desired task-space trajectories as Drake source systems.

Output port ``desired_trajectory`` = ``[x_d; xdot_d; xddot_d]`` (shape ``(3 m,)``) in the
task coordinates, in closed form (no integration error):

- :class:`PaperTrajectory`, eq. (50): ``xdot_d = [-0.015 sin(0.1 t), 0.01 cos(0.2 t)]``
  integrated analytically from ``x_d(0)``:
  ``x_d = x_d(0) + [0.15 (cos(0.1 t) - 1), 0.05 sin(0.2 t)]``.
- :class:`CircleTrajectory`: ``x_d = c + R [cos(w t + phase), sin(w t + phase)]``.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from pydrake.systems.framework import LeafSystem


class _TaskTrajectory(LeafSystem):
    """Base class: subclasses implement ``evaluate(t) -> (x_d, xdot_d, xddot_d)``."""

    def __init__(self, m: int):
        LeafSystem.__init__(self)
        self.num_task = m
        self._port = self.DeclareVectorOutputPort("desired_trajectory", 3 * m, self._calc)

    def get_output_port_desired_trajectory(self):
        return self._port

    def _calc(self, context, output):
        output.SetFromVector(np.concatenate(self.evaluate(context.get_time())))

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError


class PaperTrajectory(_TaskTrajectory):
    """Eq. (50) of the paper, from ``x0 = x_d(0)`` [m] (default (0.65, 0.25))."""

    def __init__(self, x0: Sequence[float] = (0.65, 0.25)):
        super().__init__(2)
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (2,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"trajectory.x0: expected 2 finite coordinates [m], got {x0}")
        self.x0 = x0

    def evaluate(self, t: float):
        s1, c1 = np.sin(0.1 * t), np.cos(0.1 * t)
        s2, c2 = np.sin(0.2 * t), np.cos(0.2 * t)
        x = self.x0 + np.array([0.15 * (c1 - 1.0), 0.05 * s2])
        xd = np.array([-0.015 * s1, 0.01 * c2])  # (50)
        xdd = np.array([-0.0015 * c1, -0.002 * s2])
        return x, xd, xdd


class CircleTrajectory(_TaskTrajectory):
    """A circle of radius ``radius`` [m] about ``center`` at ``rate`` [rad/s]."""

    def __init__(self, center: Sequence[float], radius: float, rate: float, phase: float = 0.0):
        super().__init__(2)
        c = np.asarray(center, dtype=float)
        if c.shape != (2,) or not np.all(np.isfinite(c)):
            raise ValueError(f"trajectory.center: expected 2 finite coordinates [m], got {center}")
        if not (np.isfinite(radius) and radius > 0):
            raise ValueError(f"trajectory.radius: must be > 0 m, got {radius}")
        if not np.isfinite(rate):
            raise ValueError(f"trajectory.rate: must be finite [rad/s], got {rate}")
        self.center, self.radius, self.rate, self.phase = c, float(radius), float(rate), float(phase)

    def evaluate(self, t: float):
        a = self.rate * t + self.phase
        R, w = self.radius, self.rate
        u = np.array([np.cos(a), np.sin(a)])
        du = np.array([-np.sin(a), np.cos(a)])
        return self.center + R * u, R * w * du, -R * w * w * u
