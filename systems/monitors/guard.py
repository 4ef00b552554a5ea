"""The divergence guard: a run that leaves the region where its results mean anything stops
with one line naming the time, the signal and the threshold (never silent NaNs)."""

from __future__ import annotations

import math
import time as _time
from typing import Callable

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem

from safl import interrupts

#: Wall time [s] between two calls of a run's ``progress`` callback.
PROGRESS_PERIOD_S = 0.5

#: Simulated time [s] between two divergence checks of the monitor: a step that ends less
#: than this after the last checked one is not checked (every step of the continuous
#: scenarios is longer), and the end of the run always is. A diverging run stops at most
#: this much later, with the same message. A loop without continuous state (a 1 ms discrete
#: plant) is checked at this period by its :class:`DivergenceGuard` (every 10th step).
MONITOR_PERIOD_S = 0.01


def task_error_message(e: np.ndarray, limit: float, t: float) -> str | None:
    """The guard's message when ``|e| > limit`` (or ``e`` is not finite) at time ``t``, else ``None``."""
    ne = math.sqrt(float(e @ e))  # = np.linalg.norm(e)
    if not ne <= limit:
        return f"task error |e| = {ne:.3g} m exceeded max_task_error_m = {limit:g} m at t = {t:.6g} s"
    return None


class DivergenceGuard(LeafSystem):
    """The divergence guard of a closed loop without continuous state, inside its diagram.

    Beside a discrete plant every simulator step is one 1 ms sample, and a simulator monitor
    (a Python call after every step) cost 7-17 % of each step (benchmarks/README.md). This
    system instead checks ``|e| <= max_task_error_m`` in a periodic publish event every
    :data:`MONITOR_PERIOD_S` (the monitor's own rate: every 10th plant step) and raises a
    ``RuntimeError`` naming the time, the signal and the threshold, which ends
    ``AdvanceTo`` (in :func:`simulate`, or in any larger diagram that embeds the loop). It
    also calls :attr:`progress` (throttled to :data:`PROGRESS_PERIOD_S` of wall time).

    Ports: input ``task_error`` (``(m,)`` [m]); no outputs.
    """

    def __init__(self, num_task: int, max_task_error_m: float):
        LeafSystem.__init__(self)
        if not (math.isfinite(max_task_error_m) and max_task_error_m > 0):
            raise ValueError(f"max_task_error_m: must be a finite value > 0 m, got {max_task_error_m}")
        self.max_task_error_m = float(max_task_error_m)
        #: ``progress(t)`` or ``None``; :func:`simulate` sets it for the length of a run
        self.progress: Callable[[float], None] | None = None
        self._last_report = -math.inf
        self._e = self.DeclareVectorInputPort("task_error", int(num_task))
        self.DeclarePeriodicPublishEvent(MONITOR_PERIOD_S, 0.0, self._check)

    def get_input_port_task_error(self):
        """Input: the controller's task error ``e`` [m]."""
        return self._e

    def _check(self, context):
        interrupts.check()  # a Ctrl-C that a callback swallowed (safl.interrupts)
        t = context.get_time()
        message = task_error_message(self._e.Eval(context), self.max_task_error_m, t)
        if message is not None:
            raise RuntimeError(message)
        if self.progress is not None and _time.perf_counter() - self._last_report >= PROGRESS_PERIOD_S:
            self._last_report = _time.perf_counter()
            self.progress(t)
        return EventStatus.Succeeded()
