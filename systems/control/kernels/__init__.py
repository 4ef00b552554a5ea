"""Compiled (numba, ``float``) twins of the equations of the numpy code, split by domain.

- :mod:`safl.systems.control.kernels.kinematics`: the serial-chain kinematics (x, xdot, J).
- :mod:`safl.systems.control.kernels.laws`: the task-space laws (7), (9) and (54), (56), (60)-(62),
  and the small linear-algebra helpers they share with the numpy laws.
- :mod:`safl.systems.control.kernels.fuzzy`: the AFL term (15), (16)-(18), (67)-(70) with the
  projection.
- :mod:`safl.systems.control.kernels.steps`: whole controller evaluations (kinematics + law + AFL)
  and the sampled controller's Euler update, the kernels of :mod:`safl.systems.control.plans`.

The numpy implementations (every scalar type) are the oracles; each equation has one
numpy implementation and at most one compiled one here (docs/paper-to-code.md).
``numba`` is optional at import time: :data:`HAVE_NUMBA` tells whether the compiled path
is available; without it the same Python source runs uncompiled (correct, but slow) and
:mod:`safl.systems.control.plans` offers no plan. Compiled code is cached on disk
(``cache=True``). numba keys a kernel's cache on its own source file only: a kernel of
``steps.py`` keeps the compiled callees of ``laws.py`` / ``pose.py`` it was compiled with, so
after editing a callee (e.g. to try an injected bug) empty ``__pycache__`` here or point
``NUMBA_CACHE_DIR`` at a fresh folder before trusting a test run.
"""

from __future__ import annotations

try:  # numba is a declared dependency; keep the package importable without it
    import numba as _numba

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only where numba is missing
    _numba = None
    HAVE_NUMBA = False


def jit(fn):
    """``numba.njit`` with the options of every kernel (cached, no bounds checks); the plain
    function without numba."""
    if HAVE_NUMBA:
        return _numba.njit(cache=True, nogil=True, fastmath=False, boundscheck=False, error_model="numpy")(fn)
    return fn  # pragma: no cover
