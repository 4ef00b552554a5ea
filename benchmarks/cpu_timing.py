"""CPU time of ``Simulator.AdvanceTo`` for the benchmarks (the span a run's ``wall_time_s`` times).

:func:`install` wraps ``Simulator.AdvanceTo`` once per process so that every call appends its
CPU time (``time.process_time``) to :data:`ADVANCE_CPU`; CPU time is steadier than wall
time on a shared machine.
"""

from __future__ import annotations

import time

from pydrake.systems.analysis import Simulator

#: CPU seconds of every ``AdvanceTo`` call since :func:`install`, in call order.
ADVANCE_CPU: list[float] = []


def _timed_advance(advance):
    def timed(self, t):
        c0 = time.process_time()
        try:
            return advance(self, t)
        finally:
            ADVANCE_CPU.append(time.process_time() - c0)

    timed.safl_timed = True
    return timed


def install() -> None:
    """Wraps ``Simulator.AdvanceTo`` (idempotent)."""
    if not getattr(Simulator.AdvanceTo, "safl_timed", False):
        Simulator.AdvanceTo = _timed_advance(Simulator.AdvanceTo)
