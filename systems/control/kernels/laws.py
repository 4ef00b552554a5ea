"""Compiled task-space laws (``float``) and the small linear-algebra helpers shared with the
numpy laws of :mod:`safl.systems.control.laws` and :mod:`safl.systems.control.redundant`.

- (7), (9): :func:`known_jacobian_law`, twin of
  :meth:`safl.systems.control.laws.KnownJacobianLaw.evaluate`.
- (54), (56), (60)-(62) with the joint-limit objective: :func:`redundant_law`, twin of
  :meth:`safl.systems.control.redundant.RedundantLaw.evaluate`.
- helpers defined once: :func:`sigma_min_2x2` (closed form), :func:`solve_in_place`
  (Gaussian elimination with partial pivoting). Their plain-Python forms
  (:func:`python_form`) run on object arrays (``AutoDiffXd``) in the numpy laws.
"""

from __future__ import annotations

import math

import numpy as np
from safl.systems.control.kernels import jit


def python_form(kernel):
    """The plain-Python function behind a compiled ``kernel`` (numba's ``py_func``; the
    function itself without numba): it runs on any scalar type, object arrays included."""
    return getattr(kernel, "py_func", kernel)


@jit
def sigma_min_2x2(j00, j01, j10, j11):
    """Smallest singular value of ``[[j00, j01], [j10, j11]]`` (closed form, ``float``s)."""
    s = j00 * j00 + j01 * j01 + j10 * j10 + j11 * j11
    det = abs(j00 * j11 - j01 * j10)
    disc = s * s - 4.0 * det * det
    if disc < 0.0:
        disc = 0.0
    h = 0.5 * (s - math.sqrt(disc))
    if h < 0.0:
        h = 0.0
    return math.sqrt(h)


@jit
def solve_in_place(A, b):
    """Solves ``A y = b`` for square ``A`` by Gaussian elimination with partial pivoting;
    overwrites ``A`` and ``b`` (``b`` becomes ``y``). A singular ``A`` gives non-finite ``y``."""
    n = A.shape[0]
    for k in range(n):
        p = k
        big = abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > big:
                big = abs(A[i, k])
                p = i
        if p != k:
            for j in range(n):
                tmp = A[k, j]
                A[k, j] = A[p, j]
                A[p, j] = tmp
            tmp = b[k]
            b[k] = b[p]
            b[p] = tmp
        for i in range(k + 1, n):
            f = A[i, k] / A[k, k]
            for j in range(k, n):
                A[i, j] -= f * A[k, j]
            b[i] -= f * b[k]
    for k in range(n - 1, -1, -1):
        acc = b[k]
        for j in range(k + 1, n):
            acc -= A[k, j] * b[j]
        b[k] = acc / A[k, k]


@jit
def known_jacobian_law(x, J, qdot, desired, alpha, out):
    """Known-Jacobian law (7), (9) for a square ``J`` of any size ``n = m``: the compiled
    ``float`` twin of :meth:`safl.systems.control.laws.KnownJacobianLaw.evaluate`.

    Args:
        x: measured task position, ``(m,)``; J: task Jacobian, ``(m, m)``;
        qdot: joint velocities, ``(m,)``; desired: ``[x_d, xdot_d, xddot_d]``, ``(3 m,)``;
        alpha: gain diagonal, ``(m,)``.
        out: float64 buffer ``(2 m + 1,)``, filled with ``[e (m), r (m), sigma_min(J)]``.

    ``m = 2``: ``r`` by Cramer's rule and ``sigma_min`` in closed form (the arithmetic of
    :func:`safl.systems.control.laws.solve_2x2` / ``sigma_min_2x2``); else Gaussian elimination
    with partial pivoting and ``sigma_min`` from LAPACK's SVD. A singular ``J`` gives
    non-finite ``r``; callers check ``sigma_min`` first.
    """
    m = x.shape[0]
    for i in range(m):
        out[i] = desired[i] - x[i]  # (7)
    if m == 2:
        j00 = J[0, 0]
        j01 = J[0, 1]
        j10 = J[1, 0]
        j11 = J[1, 1]
        out[4] = sigma_min_2x2(j00, j01, j10, j11)
        b0 = desired[2] + alpha[0] * out[0]
        b1 = desired[3] + alpha[1] * out[1]
        det = j00 * j11 - j01 * j10
        out[2] = (j11 * b0 - j01 * b1) / det - qdot[0]  # (9)
        out[3] = (j00 * b1 - j10 * b0) / det - qdot[1]
        return
    A = np.empty((m, m))
    y = np.empty(m)
    for i in range(m):
        y[i] = desired[m + i] + alpha[i] * out[i]
        for j in range(m):
            A[i, j] = J[i, j]
    sv = np.linalg.svd(A)[1]
    out[2 * m] = sv[m - 1]
    solve_in_place(A, y)
    for i in range(m):
        out[m + i] = y[i] - qdot[i]  # (9)


@jit
def pseudoinverse(J, J_pinv):
    """``J^+ = J^T (J J^T)^{-1}`` (54) of a full-row-rank ``J (m, n)`` into ``J_pinv (n, m)``;
    returns ``sigma_min(J) = sqrt(lambda_min(J J^T))``: the compiled twin of
    :func:`safl.systems.control.redundant.pseudoinverse` (the same closed form for ``m = 2``; else
    LAPACK's symmetric eigenvalues and inverse)."""
    m = J.shape[0]
    n = J.shape[1]
    A = np.empty((m, m))
    for i in range(m):
        for j in range(m):
            acc = 0.0
            for k in range(n):
                acc += J[i, k] * J[j, k]
            A[i, j] = acc
    if m == 2:
        a = A[0, 0]
        b = A[0, 1]
        d = A[1, 1]
        det = a * d - b * b
        tr = a + d
        disc = tr * tr - 4.0 * det
        if disc < 0.0:
            disc = 0.0
        lam_min = 0.5 * (tr - math.sqrt(disc))
        A_inv = np.empty((2, 2))
        if det != 0.0:
            A_inv[0, 0] = d / det
            A_inv[0, 1] = -b / det
            A_inv[1, 0] = -b / det
            A_inv[1, 1] = a / det
        else:
            A_inv[:, :] = np.inf
    else:
        lam_min = np.linalg.eigvalsh(A)[0]
        A_inv = np.linalg.inv(A)
    for k in range(n):
        for j in range(m):
            acc = 0.0
            for i in range(m):
                acc += J[i, k] * A_inv[i, j]
            J_pinv[k, j] = acc  # (54)
    if lam_min < 0.0:
        lam_min = 0.0
    return math.sqrt(lam_min)


@jit
def redundant_law(x, J, q, qdot, desired, params, subtask_on, c_s, limits, out):
    """Redundant law (54), (56), (60)-(62) with the joint-limit objective, ``n > m``: the
    compiled ``float`` twin of :meth:`safl.systems.control.redundant.RedundantLaw.evaluate`.

    Args:
        x: ``(m,)``; J: ``(m, n)``; q, qdot: driven joints ``(n,)``;
        desired: ``[x_d, xdot_d, xddot_d]`` ``(3 m,)``;
        params: ``[alpha (m), k_s]`` (the context's);
        subtask_on: 1 when the law was built with ``k_s > 0`` (else ``g = 0``);
        c_s: constant of (61); limits: ``(3, n)`` rows lower, upper limit [rad] and the
            objective's scale ``4 / ((hi - lo)^2 n)``.
        out: float64 ``(m + n + 1,)``, filled with ``[e (m), r (n), sigma_min(J)]``
            (the caller checks ``sigma_min`` against the threshold).
    """
    m = J.shape[0]
    n = J.shape[1]
    J_pinv = np.empty((n, m))
    s = pseudoinverse(J, J_pinv)  # (54)
    out[m + n] = s
    b = np.empty(m)
    for i in range(m):
        e_i = desired[i] - x[i]  # (7)
        out[i] = e_i
        b[i] = desired[m + i] + params[i] * e_i
    N = np.empty((n, n))  # I - J^+ J
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(m):
                acc += J_pinv[i, k] * J[k, j]
            N[i, j] = (1.0 if i == j else 0.0) - acc
    g = np.zeros(n)
    if subtask_on != 0:
        psi = 0.0
        for i in range(n):
            psi += limits[2, i] * (q[i] - limits[0, i]) * (limits[1, i] - q[i])
        y_s = math.exp(-c_s * psi)  # (61)
        J_s = np.empty(n)
        for i in range(n):
            J_s[i] = -c_s * y_s * (limits[2, i] * (limits[1, i] + limits[0, i] - 2.0 * q[i]))  # (62)
        k_s = params[m]
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += N[i, j] * J_s[j]
            g[i] = -k_s * acc * y_s  # (60)
    for i in range(n):
        acc = 0.0
        for k in range(m):
            acc += J_pinv[i, k] * b[k]
        if subtask_on != 0:
            null = 0.0
            for j in range(n):
                null += N[i, j] * g[j]
            acc = acc + null
        out[m + i] = acc - qdot[i]  # (56)
