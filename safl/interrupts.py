"""Ctrl-C that is never lost: a latching SIGINT handler (standard library only).

Python runs a signal handler in the main thread between two bytecodes, and the default
SIGINT handler raises ``KeyboardInterrupt`` wherever that happens to be. Two places drop it:

- a ctypes callback: while numba loads or compiles a kernel, llvmlite calls back into Python
  (``ExecutionEngine._raw_object_cache_notify``); an exception raised there is printed as
  "Exception ignored on calling ctypes callback function" and discarded, and the run goes on
  to its end (measured: a ``safl simulate`` that ignored a Ctrl-C sent 0.8-1.3 s after start);
- the initialization of an extension module (pydrake's), which turns it into an
  ``ImportError`` or, in some imports, swallows it without a trace.

:func:`install` replaces the default handler by one that also *latches* the interrupt;
:func:`check` raises a latched interrupt that was dropped. The simulation calls :func:`check`
after every integrator step (its monitor) and in the discrete loop's periodic guard, so a
Ctrl-C that a callback swallowed stops the run at the next step. ``defer=True`` latches
without raising (while the command line imports pydrake and numba): :func:`arm` then raises
the latched interrupt at a point where it can be handled in one line.

This module imports nothing heavy, so ``safl.cli`` can install the handler before it loads
pydrake.
"""

from __future__ import annotations

import signal
import threading

_pending = False
_defer = False
_installed = False


def _handler(signum, frame) -> None:
    global _pending
    _pending = True
    if not _defer:
        raise KeyboardInterrupt


def install(*, defer: bool = False) -> bool:
    """Installs the latching SIGINT handler if SIGINT has Python's default handler (a process
    that ignores SIGINT, or has its own handler, keeps it). ``defer``: latch only, until
    :func:`arm`. Returns whether the latching handler is in place. Main thread only (else
    returns False)."""
    global _defer, _installed
    if threading.current_thread() is not threading.main_thread():
        return False
    current = signal.getsignal(signal.SIGINT)
    if current is not _handler:
        if current is not signal.default_int_handler:
            return False
        signal.signal(signal.SIGINT, _handler)
    _installed = True
    _defer = bool(defer)
    return True


def arm(*, raise_pending: bool = True) -> None:
    """From now on a Ctrl-C raises ``KeyboardInterrupt`` at once (and latches); with
    ``raise_pending``, one latched while deferred is raised now."""
    global _defer
    _defer = False
    if raise_pending:
        check()


def pending() -> bool:
    """Whether a Ctrl-C arrived that no :func:`check` or :func:`clear` has consumed."""
    return _pending


def check() -> None:
    """Raises ``KeyboardInterrupt`` (once) if a Ctrl-C arrived that was not yet consumed
    (e.g. one that a ctypes callback swallowed). Cheap: one global read when none did."""
    global _pending
    if _pending:
        _pending = False
        raise KeyboardInterrupt


def clear() -> None:
    """Consumes a latched Ctrl-C (call where a ``KeyboardInterrupt`` has been handled)."""
    global _pending
    _pending = False


def handle_stop_signals() -> bool:
    """SIGINT and SIGTERM both raise (and latch) ``KeyboardInterrupt``, even when SIGINT was
    ignored at start: a robot process (``safl drive``, ``safl station``) started as a ``&`` job of
    a shell script inherits an ignored SIGINT, and a ``kill -INT`` would do nothing. Main thread
    only (else returns False)."""
    global _defer, _installed
    if threading.current_thread() is not threading.main_thread():
        return False
    signal.signal(signal.SIGINT, _handler)
    signal.signal(signal.SIGTERM, _handler)
    _installed, _defer = True, False
    return True
