"""The r-loop gain ``K_r`` of the torque (15), (42), (58): a diagonal or a full matrix.

The paper's ``K_r`` is a positive diagonal matrix. Its proof uses ``K_r`` only through
``r^T K_r r >= lambda_min(K_r) |r|^2`` ((26), (35)), so any constant symmetric positive
definite ``K_r`` keeps it. safl stores ``K_r`` as one flat vector, everywhere (the scenario's
``gains.K_r``, the controllers' numeric parameter, the compiled kernels' argument):

- ``n`` entries: the diagonal (the paper's form, every shipped preset);
- ``n * n`` entries: the full symmetric matrix, row by row (the gain rule's form for arms
  whose coupled joints no diagonal gain holds: docs/own-arm.md).

For ``n = 1`` the two read the same. The functions here take any scalar type (``float``,
``AutoDiffXd``, ``Expression``) where they compute with ``K_r``.
"""

from __future__ import annotations

import numpy as np

#: relative tolerance of the symmetry check, ``|K - K^T| <= SYMMETRY_RTOL max|K|``
SYMMETRY_RTOL = 1e-9


def is_matrix(K_r, n: int) -> bool:
    """Whether the flat ``K_r`` holds a full ``(n, n)`` matrix (``n * n`` entries, ``n > 1``)."""
    return n > 1 and np.size(K_r) == n * n


def gain_matrix(K_r, n: int) -> np.ndarray:
    """``K_r`` as its ``(n, n)`` matrix (the diagonal's ``diag``, or the rows), any scalar type."""
    K = np.asarray(K_r).reshape(-1)
    if is_matrix(K, n):
        return K.reshape(n, n)
    out = np.zeros((n, n), dtype=K.dtype)
    for i in range(n):
        out[i, i] = K[i]
    return out


def gain_diagonal(K_r, n: int) -> np.ndarray:
    """The diagonal of ``K_r``, ``(n,)`` (for a diagonal ``K_r``: itself)."""
    K = np.asarray(K_r).reshape(-1)
    return np.array([K[i * n + i] for i in range(n)]) if is_matrix(K, n) else K[:n].copy()


def apply_gain(K_r, r):
    """``K_r r``, ``(n,)``, any scalar type."""
    r = np.asarray(r)
    n = r.shape[0]
    K = np.asarray(K_r).reshape(-1)
    return K.reshape(n, n) @ r if is_matrix(K, n) else K * r


def lambda_min(K_r, n: int) -> float:
    """``lambda_min(K_r)`` [same unit as ``K_r``] (float ``K_r``)."""
    K = np.asarray(K_r, dtype=float).reshape(-1)
    if is_matrix(K, n):
        return float(np.linalg.eigvalsh(0.5 * (K.reshape(n, n) + K.reshape(n, n).T))[0])
    return float(np.min(K))


def gain_problem(K_r, n: int) -> str | None:
    """Why the flat float ``K_r`` is not a gain for ``n`` joints (``None``: it is): the count
    (``n`` or ``n * n``), finiteness, positivity, symmetry and positive definiteness."""
    K = np.asarray(K_r, dtype=float).reshape(-1)
    if K.size not in (n, n * n):
        return (
            f"expected {n} entries (the diagonal, one per driven joint) or {n * n} "
            f"(a symmetric matrix, row by row), got {K.size}"
        )
    if not np.all(np.isfinite(K)):
        return f"expected finite entries, got {list(K)}"
    if not is_matrix(K, n):
        return None if np.all(K > 0) else f"expected diagonal entries > 0, got {list(K)}"
    A = K.reshape(n, n)
    if np.max(np.abs(A - A.T)) > SYMMETRY_RTOL * np.max(np.abs(A)):
        return "the matrix is not symmetric (entries [i][j] and [j][i] differ)"
    lam = np.linalg.eigvalsh(A)[0]
    if not lam > 0:
        return f"the matrix is not positive definite (smallest eigenvalue {lam:.3g})"
    return None
