"""What a 1 kHz loop in Python needs of its process: the garbage collector paused, the real-time
scheduler when permitted, and the torque rate limit (libfranka's ``limitRate``)."""

from __future__ import annotations

import contextlib
import gc

import numpy as np

#: the SCHED_FIFO priority of ``--realtime`` (low: above every normal process, below the kernel's threads)
REALTIME_PRIORITY = 10


def request_realtime(priority: int = REALTIME_PRIORITY) -> str:
    """Puts this process under the ``SCHED_FIFO`` real-time scheduler at ``priority``
    (``--realtime``: what libfranka's ``RealtimeConfig::kEnforce`` asks of the robot PC; the
    loops block between cycles, so they take about a quarter of a core). Returns one line
    saying what happened (not permitted: the normal scheduler stays)."""
    import os

    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
    except (AttributeError, PermissionError, OSError) as err:
        return f"real-time scheduling not available ({getattr(err, 'strerror', None) or err}); normal scheduler"
    return f"SCHED_FIFO priority {int(priority)}"


@contextlib.contextmanager
def paused_gc():
    """Python's cyclic garbage collector off (the objects so far frozen) for a real-time loop:
    a collection pass of the drive's or the station's heap took milliseconds (one late
    cycle); the loops allocate no reference cycles, reference counting frees their arrays."""
    was = gc.isenabled()
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        yield
    finally:
        gc.unfreeze()
        if was:
            gc.enable()


def limit_rate(step: float, y: np.ndarray, y_last: np.ndarray) -> np.ndarray:
    """libfranka's ``limitRate`` for torques: ``y`` moved to at most ``step`` [N m] (the period
    times the rate limit) from ``y_last``, per joint. The drive's safety layer and the simulated
    station's model of libfranka use this one function."""
    return y_last + np.minimum(np.maximum(y - y_last, -step), step)
