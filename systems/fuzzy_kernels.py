"""Compiled (numba) kernels of the self-adjusting AFL law, eqs. (13)-(18), (67)-(70).

The plain numpy implementation (:meth:`safl.systems.fuzzy.FuzzyNetwork.afl_terms` and
:meth:`safl.systems.compensators.SelfAdjustingFuzzy.evaluate_numpy`) is the reference
and the test oracle; these kernels compute the same numbers in one compiled call, without
numpy's per-call overhead on tiny arrays (tests/test_kernels.py compares the two to
round-off). The known-Jacobian law (7), (9) has its compiled twin
(:func:`known_jacobian_law`, any square ``J``), and the torque (15) with the AFL term and
(16)-(18) is one call for any ``n``, ``m`` (:func:`afl_torque_step`).

Why two implementations of the same equations: the numpy ones run for every scalar type
(``AutoDiffXd`` in the scalar-converted controller, used for linearization and for the
implicit integrators' automatic Jacobian), the compiled ones only for ``float``; the
``float`` controller uses these, the others the numpy path.

Parameters are packed by :class:`AflKernelParams` into a few contiguous arrays so that a
call unboxes only a handful of arguments (numba's per-argument dispatch cost is ~0.1 us).

``numba`` is optional at import time: :data:`HAVE_NUMBA` tells whether the compiled path is
available; without it the same Python source runs uncompiled (correct, but slow), and the
compensators default to their numpy backend instead. Compiled code is cached on disk
(``cache=True``), so the JIT compile (a few seconds) is paid once per source version, not
once per process.

Flop count of one :func:`afl_evaluate` call (a rules, b MF parameters, n outputs, m task
coordinates, adaptive MFs), counted from the source: ``12 b`` for the MFs and their slopes,
``a (m^2 + 7 m + 11 n + 1)`` for the rule products, ``v = w r``, ``u``, (16) and its
projection, ``16 b`` for (17), (18) and their projections, ``2 n + 1`` for ``|r|``: 2 690
flops for a = 45, b = 30, n = m = 2 (benchmarks/bench_scaling.py prints the measured time
per call next to it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

try:  # numba is a declared dependency; keep the module importable without it
    import numba as _numba

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only where numba is missing
    _numba = None
    HAVE_NUMBA = False


def _jit(fn):
    if HAVE_NUMBA:
        return _numba.njit(cache=True, nogil=True, fastmath=False, boundscheck=False, error_model="numpy")(fn)
    return fn  # pragma: no cover


# Layout of the packed float parameters (fparams).
#: indices of the six adaptation gains in fparams
F_GAMMA_W, F_GAMMA_DELTA, F_GAMMA_P, F_K_W, F_K_DELTA, F_K_P = range(6)
F_SCALE = 6  # 5 per-signal input scale factors follow
#: length of fparams: 6 gains and 5 input scale factors
NUM_FPARAMS = F_SCALE + 5

# Layout of the packed integer parameters (iparams): [m, n, adapt_mfs, Lambda_1..Lambda_m].
#: indices in iparams: m, n, adapt_mfs, first Lambda_i
I_M, I_N, I_ADAPT, I_RULES = 0, 1, 2, 3


@dataclass(frozen=True)
class AflKernelParams:
    """The compensator's constants, packed for the kernels.

    Attributes:
        iparams: int64 ``[m, n, adapt_mfs, Lambda_1, ..., Lambda_m]``.
        fparams: float64 ``[Gamma_w, Gamma_Delta, Gamma_p, k_w, k_Delta, k_p, scale_1..scale_5]``.
        bounds: float64 ``(3, num_states)``: rows lower, upper, layer of the projection for
            the whole compensator state ``[vec(w), p, Delta]`` (only ``vec(w)`` when the MFs
            are fixed).
        fixed: float64 ``(2, b)``: ``[p; Delta]`` used when the MFs are not adapted (unused
            otherwise).
    """

    iparams: np.ndarray
    fparams: np.ndarray
    bounds: np.ndarray
    fixed: np.ndarray

    @staticmethod
    def make(
        rules_per_input,
        num_joints: int,
        adapt_mfs: bool,
        gains,
        input_scaling,
        lower,
        upper,
        layer,
        fixed_p=None,
        fixed_delta=None,
    ) -> "AflKernelParams":
        """Packs the constants; ``gains = (Gamma_w, Gamma_Delta, Gamma_p, k_w, k_Delta, k_p)``."""
        rules = [int(k) for k in rules_per_input]
        ip = np.array([len(rules), int(num_joints), 1 if adapt_mfs else 0] + rules, dtype=np.int64)
        fp = np.empty(NUM_FPARAMS)
        fp[:6] = np.asarray(gains, dtype=float)
        fp[F_SCALE:] = np.asarray(input_scaling, dtype=float)
        bounds = np.ascontiguousarray(np.vstack([lower, upper, layer]), dtype=float)
        b = 5 * sum(rules)
        fixed = np.ones((2, b))
        if fixed_p is not None:
            fixed[0] = fixed_p
        if fixed_delta is not None:
            fixed[1] = fixed_delta
        return AflKernelParams(ip, fp, bounds, fixed)


@_jit
def _project_scalar(theta, theta_dot, lo, hi, eps):
    """Scalar form of :func:`safl.systems.projection.project`."""
    if theta_dot > 0.0:
        s = (hi - theta) / eps
    else:
        s = (theta - lo) / eps
    if s < -1.0:
        s = -1.0
    elif s > 1.0:
        s = 1.0
    return theta_dot * s


@_jit
def _afl_core(theta, chi, r, iparams, fparams, bounds, fixed, u_out, theta_dot_out):
    """Writes ``u = w^T phi`` (15) into ``u_out`` and the projected (16)-(18) into
    ``theta_dot_out``. Same arithmetic, element by element, as the numpy oracle."""
    m = iparams[I_M]
    n = iparams[I_N]
    adapt = iparams[I_ADAPT] != 0
    G = 1  # rules per signal group
    L = 0  # MF parameters per signal group
    for i in range(m):
        G *= iparams[I_RULES + i]
        L += iparams[I_RULES + i]
    a = 5 * G
    b = 5 * L
    num_w = a * n
    gw = fparams[F_GAMMA_W]
    gd = fparams[F_GAMMA_DELTA]
    gp = fparams[F_GAMMA_P]
    kw = fparams[F_K_W]
    kd = fparams[F_K_DELTA]
    kp = fparams[F_K_P]

    rr = 0.0
    for c in range(n):
        rr += r[c] * r[c]
    r_norm = math.sqrt(rr)
    kw_rn = kw * r_norm

    for c in range(n):
        u_out[c] = 0.0

    U = np.empty(b)  # MF arguments (68)
    mu = np.empty(b)
    dmu = np.empty(b)
    gpv = np.zeros(b)  # (dphi/dp)^T v
    off = np.empty(m, dtype=np.int64)
    idx = np.empty(m, dtype=np.int64)
    ex = np.empty(m)

    for s in range(5):
        scale = fparams[F_SCALE + s]
        o = 0
        for i in range(m):
            off[i] = s * L + o
            xi = chi[s * m + i] * scale
            for j in range(iparams[I_RULES + i]):
                k = s * L + o + j
                if adapt:
                    pk = theta[num_w + k]
                    dk = theta[num_w + b + k]
                else:
                    pk = fixed[0, k]
                    dk = fixed[1, k]
                uk = pk - dk * xi  # (68)
                U[k] = uk
                au = abs(uk)
                if au < 1.0:  # (67): phi(u) = 1 - 3 u^2 + 2 |u|^3
                    mu[k] = 1.0 - 3.0 * uk * uk + 2.0 * au * au * au
                    dmu[k] = 6.0 * uk * (au - 1.0)
                else:
                    mu[k] = 0.0
                    dmu[k] = 0.0
            o += iparams[I_RULES + i]
        for i in range(m):
            idx[i] = 0
        for g in range(G):  # rules of group s, C order (last input fastest)
            row = s * G + g
            phi = 1.0
            for i in range(m):
                phi *= mu[off[i] + idx[i]]  # (69)
            for i in range(m):
                e_i = 1.0
                for l in range(m):
                    if l != i:
                        e_i *= mu[off[l] + idx[l]]
                ex[i] = e_i
            v = 0.0
            for c in range(n):
                wk = theta[row * n + c]
                v += wk * r[c]
                u_out[c] += wk * phi  # (15), (70)
            regress = phi
            if adapt:
                dth = 0.0
                for i in range(m):
                    k = off[i] + idx[i]
                    dth += U[k] * dmu[k] * ex[i]
                    gpv[k] += dmu[k] * ex[i] * v
                regress = phi - dth
            for c in range(n):
                q = row * n + c
                wd = gw * (regress * r[c] - kw_rn * theta[q])  # (16)
                theta_dot_out[q] = _project_scalar(theta[q], wd, bounds[0, q], bounds[1, q], bounds[2, q])
            # odometer increment of the multi-index
            i = m - 1
            while i >= 0:
                idx[i] += 1
                if idx[i] < iparams[I_RULES + i]:
                    break
                idx[i] = 0
                i -= 1

    if adapt:
        for s in range(5):
            scale = fparams[F_SCALE + s]
            o = 0
            for i in range(m):
                xi = chi[s * m + i] * scale
                for j in range(iparams[I_RULES + i]):
                    k = s * L + o + j
                    qp = num_w + k
                    qd = num_w + b + k
                    p_k = theta[qp]
                    d_k = theta[qd]
                    g_d = -xi * gpv[k]  # (dphi/dDelta)^T v
                    d_dot = gd * (g_d - kd * r_norm * d_k)  # (17)
                    p_dot = gp * (gpv[k] - kp * r_norm * p_k)  # (18)
                    theta_dot_out[qp] = _project_scalar(p_k, p_dot, bounds[0, qp], bounds[1, qp], bounds[2, qp])
                    theta_dot_out[qd] = _project_scalar(d_k, d_dot, bounds[0, qd], bounds[1, qd], bounds[2, qd])
                o += iparams[I_RULES + i]


@_jit
def afl_evaluate(theta, chi, r, iparams, fparams, bounds, fixed):
    """``(u, theta_dot)`` of :meth:`SelfAdjustingFuzzy.evaluate` in one compiled call.

    Args:
        theta: compensator state ``[vec(w_hat), p_hat, Delta_hat]``, shape ``(num_states,)``.
        chi: ``[x, xdot, x_d, xdot_d, xddot_d]``, shape ``(5 m,)`` (unscaled).
        r: auxiliary error, shape ``(n,)``.
        iparams, fparams, bounds, fixed: the packed :class:`AflKernelParams`.

    Returns:
        ``u`` (shape ``(n,)``) and the projected ``d theta / dt`` (shape of ``theta``).
    """
    u = np.empty(iparams[I_N])
    theta_dot = np.empty(theta.shape[0])
    _afl_core(theta, chi, r, iparams, fparams, bounds, fixed, u, theta_dot)
    return u, theta_dot


@_jit
def sigma_min_2x2(j00, j01, j10, j11):
    """Smallest singular value of ``[[j00, j01], [j10, j11]]`` (closed form, as in laws.py)."""
    s = j00 * j00 + j01 * j01 + j10 * j10 + j11 * j11
    det = abs(j00 * j11 - j01 * j10)
    disc = s * s - 4.0 * det * det
    if disc < 0.0:
        disc = 0.0
    h = 0.5 * (s - math.sqrt(disc))
    if h < 0.0:
        h = 0.0
    return math.sqrt(h)


@_jit
def _solve_in_place(A, b):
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


@_jit
def known_jacobian_law(x, J, qdot, desired, alpha, out):
    """Known-Jacobian law (7), (9) for a square ``J`` of any size ``n = m``: the compiled
    ``float`` twin of :meth:`safl.systems.laws.KnownJacobianLaw.evaluate`.

    Args:
        x: measured task position, ``(m,)``; J: task Jacobian, ``(m, m)``;
        qdot: joint velocities, ``(m,)``; desired: ``[x_d, xdot_d, xddot_d]``, ``(3 m,)``;
        alpha: gain diagonal, ``(m,)``.
        out: float64 buffer ``(2 m + 1,)``, filled with ``[e (m), r (m), sigma_min(J)]``.

    ``m = 2``: ``r`` by Cramer's rule and ``sigma_min`` in closed form (the arithmetic of
    :func:`safl.systems.laws.solve_2x2` / ``sigma_min_2x2``); else Gaussian elimination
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
    _solve_in_place(A, y)
    for i in range(m):
        out[m + i] = y[i] - qdot[i]  # (9)


@_jit
def afl_torque_step(theta, x, xdot, desired, e, r, J_e, K_r, gains, iparams, fparams, bounds, fixed, out):
    """The torque (15) / (42) / (58) with the AFL term and the projected (16)-(18), any
    ``n``, ``m``, in one call: the compiled ``float`` twin of
    :func:`safl.systems.laws.task_space_torque` + :meth:`SelfAdjustingFuzzy.evaluate_numpy`.

    Args:
        theta: compensator state ``[vec(w_hat), p_hat, Delta_hat]``.
        x, xdot: measured task position and velocity, ``(m,)``;
        desired: ``[x_d, xdot_d, xddot_d]``, ``(3 m,)`` (with ``x``, ``xdot``: ``chi``).
        e: ``(m,)``, r: ``(n,)``, J_e: ``(m, n)``: the law's output.
        K_r: diagonal of ``K_r``, ``(n,)``.
        gains: ``[Gamma_w, Gamma_Delta, Gamma_p, k_w, k_Delta, k_p]`` (the context's values).
        iparams, fparams, bounds, fixed: the packed :class:`AflKernelParams` (``fparams``'
            gain slots are ignored: ``gains`` replaces them).
        out: float64 ``(n + 3 + num_states,)``, filled with
            ``[tau (n), |e|^2, |tau|^2, all_finite (1.0 or 0.0), theta_dot]``.
    """
    m = iparams[I_M]
    n = iparams[I_N]
    fp = fparams.copy()
    for k in range(6):
        fp[k] = gains[k]
    chi = np.empty(5 * m)
    for i in range(m):
        chi[i] = x[i]
        chi[m + i] = xdot[i]
    for k in range(3 * m):
        chi[2 * m + k] = desired[k]
    u = np.empty(n)
    _afl_core(theta, chi, r, iparams, fp, bounds, fixed, u, out[n + 3 :])
    ee = 0.0
    for i in range(m):
        ee += e[i] * e[i]
    tt = 0.0
    for c in range(n):
        acc = 0.0
        for i in range(m):
            acc += J_e[i, c] * e[i]
        t = acc + K_r[c] * r[c] + u[c]  # (15), (42), (58)
        out[c] = t
        tt += t * t
    out[n] = ee
    out[n + 1] = tt
    finite = 1.0
    for k in range(out.shape[0]):
        if k != n + 2 and not math.isfinite(out[k]):
            finite = 0.0
            break
    out[n + 2] = finite


# Layout of a serial chain for chain_kinematics (built by
# safl.systems.kinematics.EndEffectorKinematics.chain_arrays):
# ci int64 [n, m, nq, q index (n), v index (n), prismatic (n), task rows (m)];
# cf float64 [R_WF1 (9, row-major), p_WF1 (3), axes a_k (3 n), R_c (9 (n - 1)), offsets p_k (3 n)].
#: indices in ci of n, m, nq and the first q index
C_N, C_M, C_NQ, C_Q = 0, 1, 2, 3


@_jit
def chain_kinematics(plant_state, ci, cf, x, xdot, J, q, v):
    """Task position, velocity and Jacobian of a serial chain of revolute / prismatic
    joints, the compiled ``float`` twin of the plant's ``CalcPointsPositions`` and
    ``CalcJacobianTranslationalVelocity`` (rows ``task_axes``, driven columns).

    Joint ``k`` (base to tip) rotates its frame ``M_k`` about the unit axis ``a_k`` by
    ``q_k`` relative to ``F_k`` (revolute, Rodrigues' formula) or translates it by
    ``q_k a_k`` (prismatic); the constant pose from ``M_k`` to ``F_{k+1}`` is
    ``(R_c[k], p_k)``, and ``p_n`` runs from ``M_n`` to the task point ``P``:

    .. math::  p_{WF_{k+1}} = p_{WM_k} + R_{WM_k} p_k,\\quad R_{WF_{k+1}} = R_{WM_k} R^c_k,

    Jacobian column ``k``: ``(R_{WF_k} a_k) x (p_WP - p_{WF_k})`` (revolute) or ``R_{WF_k} a_k``
    (prismatic); ``xdot = J v``.

    Args:
        plant_state: ``[q_all; v_all]`` of the plant.
        ci, cf: the packed chain (layout in the comment above this function).
        x, xdot: ``(m,)``; J: ``(m, n)``; q, v: ``(n,)``: filled with the measurement.
    """
    n = ci[C_N]
    m = ci[C_M]
    nq = ci[C_NQ]
    oa = 12
    orc = oa + 3 * n
    oof = orc + 9 * (n - 1)
    R = np.empty((3, 3))
    T = np.empty((3, 3))
    p = np.empty(3)
    for i in range(3):
        p[i] = cf[9 + i]
        for j in range(3):
            R[i, j] = cf[3 * i + j]
    a_W = np.empty((n, 3))
    o_W = np.empty((n, 3))
    for k in range(n):
        if k > 0:  # R_WF_k = R_WM_{k-1} R_c[k-1]
            for i in range(3):
                for j in range(3):
                    T[i, j] = (
                        R[i, 0] * cf[orc + 9 * (k - 1) + j]
                        + R[i, 1] * cf[orc + 9 * (k - 1) + 3 + j]
                        + R[i, 2] * cf[orc + 9 * (k - 1) + 6 + j]
                    )
            for i in range(3):
                for j in range(3):
                    R[i, j] = T[i, j]
        qk = plant_state[ci[C_Q + k]]
        q[k] = qk
        v[k] = plant_state[nq + ci[C_Q + n + k]]
        ax = cf[oa + 3 * k]
        ay = cf[oa + 3 * k + 1]
        az = cf[oa + 3 * k + 2]
        for i in range(3):
            a_W[k, i] = R[i, 0] * ax + R[i, 1] * ay + R[i, 2] * az
            o_W[k, i] = p[i]
        if ci[C_Q + 2 * n + k] != 0:  # prismatic: p_WM = p_WF + q a_W
            for i in range(3):
                p[i] += qk * a_W[k, i]
        else:  # revolute: R_WM = R_WF (I + sin q K + (1 - cos q) K^2), K = hat(a)
            s = math.sin(qk)
            c1 = 1.0 - math.cos(qk)
            # rows of R_FM = I + s K + c1 K^2 (K^2 = a a^T - |a|^2 I, |a| = 1)
            r00 = 1.0 + c1 * (ax * ax - 1.0)
            r01 = -s * az + c1 * ax * ay
            r02 = s * ay + c1 * ax * az
            r10 = s * az + c1 * ax * ay
            r11 = 1.0 + c1 * (ay * ay - 1.0)
            r12 = -s * ax + c1 * ay * az
            r20 = -s * ay + c1 * ax * az
            r21 = s * ax + c1 * ay * az
            r22 = 1.0 + c1 * (az * az - 1.0)
            for i in range(3):
                a0 = R[i, 0]
                a1 = R[i, 1]
                a2 = R[i, 2]
                R[i, 0] = a0 * r00 + a1 * r10 + a2 * r20
                R[i, 1] = a0 * r01 + a1 * r11 + a2 * r21
                R[i, 2] = a0 * r02 + a1 * r12 + a2 * r22
        o0 = cf[oof + 3 * k]
        o1 = cf[oof + 3 * k + 1]
        o2 = cf[oof + 3 * k + 2]
        for i in range(3):
            p[i] += R[i, 0] * o0 + R[i, 1] * o1 + R[i, 2] * o2
    rows0 = C_Q + 3 * n
    for r in range(m):
        x[r] = p[ci[rows0 + r]]
    for k in range(n):
        if ci[C_Q + 2 * n + k] != 0:
            for r in range(m):
                J[r, k] = a_W[k, ci[rows0 + r]]
        else:
            d0 = p[0] - o_W[k, 0]
            d1 = p[1] - o_W[k, 1]
            d2 = p[2] - o_W[k, 2]
            c0 = a_W[k, 1] * d2 - a_W[k, 2] * d1
            c1_ = a_W[k, 2] * d0 - a_W[k, 0] * d2
            c2 = a_W[k, 0] * d1 - a_W[k, 1] * d0
            for r in range(m):
                row = ci[rows0 + r]
                J[r, k] = c0 if row == 0 else (c1_ if row == 1 else c2)
    for r in range(m):
        acc = 0.0
        for k in range(n):
            acc += J[r, k] * v[k]
        xdot[r] = acc


@_jit
def chain_task_error(plant_state, desired, ci, cf, out):
    """``out = [e (m), x (m)]`` with ``e = x_d - x`` (7) and ``x`` from
    :func:`chain_kinematics` (the sampled controller's continuously evaluated error)."""
    n = ci[C_N]
    m = ci[C_M]
    x = np.empty(m)
    xdot = np.empty(m)
    J = np.empty((m, n))
    q = np.empty(n)
    v = np.empty(n)
    chain_kinematics(plant_state, ci, cf, x, xdot, J, q, v)
    for i in range(m):
        out[i] = desired[i] - x[i]  # (7)
        out[m + i] = x[i]


@_jit
def chain_squared_norms(plant_state, desired, held, tau_start, ci, cf, out):
    """``out = [|e|^2, |tau|^2]`` with ``e`` of :func:`chain_task_error` and ``tau =
    held[tau_start:tau_start + n]`` (the sampled controller's held torque)."""
    n = ci[C_N]
    m = ci[C_M]
    e = np.empty(2 * m)
    chain_task_error(plant_state, desired, ci, cf, e)
    ee = 0.0
    for i in range(m):
        ee += e[i] * e[i]
    tt = 0.0
    for c in range(n):
        tt += held[tau_start + c] * held[tau_start + c]
    out[0] = ee
    out[1] = tt


#: status codes of known_afl_controller (out[2 n + 2 m + 3])
STATUS_OK, STATUS_NONFINITE, STATUS_SINGULAR = 1.0, 0.0, -1.0


@_jit
def known_afl_controller(
    plant_state, desired, theta, K_r, alpha, gains, ci, cf, iparams, fparams, bounds, fixed, min_sigma, out
):
    """The whole ``float`` known-Jacobian AFL controller in one call: the chain kinematics
    (:func:`chain_kinematics`), the law (7), (9) (:func:`known_jacobian_law`), the torque
    (15) with the AFL term and the projected (16)-(18) (:func:`afl_torque_step`).

    Args:
        plant_state: ``[q_all; v_all]``; desired: ``[x_d, xdot_d, xddot_d]`` ``(3 m,)``;
        theta: compensator state; K_r ``(n,)``, alpha ``(m,)``, gains (the 6 of
            (16)-(18)): the context's parameters; ci, cf: the packed chain; iparams,
            fparams, bounds, fixed: the packed :class:`AflKernelParams`; min_sigma: the
            singularity threshold ``min_sigma_J``.
        out: float64 ``(2 n + 2 m + 4 + num_states,)``, filled with
            ``[tau (n), e (m), r (n), x (m), |e|^2, |tau|^2, sigma_min(J), status, theta_dot]``;
            status :data:`STATUS_OK`, :data:`STATUS_NONFINITE` (a non-finite torque,
            derivative or norm) or :data:`STATUS_SINGULAR` (``sigma_min(J) < min_sigma``:
            nothing after ``sigma_min`` is written).
    """
    n = ci[C_N]
    m = ci[C_M]
    x = np.empty(m)
    xdot = np.empty(m)
    J = np.empty((m, n))
    q = np.empty(n)
    v = np.empty(n)
    chain_kinematics(plant_state, ci, cf, x, xdot, J, q, v)
    law = np.empty(2 * m + 1)
    known_jacobian_law(x, J, v, desired, alpha, law)
    o = 2 * n + 2 * m
    out[o + 2] = law[2 * m]
    for i in range(m):
        out[n + i] = law[i]
        out[2 * n + m + i] = x[i]
    for c in range(n):
        out[n + m + c] = law[m + c]
    if not law[2 * m] >= min_sigma:
        out[o + 3] = STATUS_SINGULAR
        return
    ns = theta.shape[0]
    tmp = np.empty(n + 3 + ns)
    afl_torque_step(
        theta, x, xdot, desired, law[:m], law[m : 2 * m], J, K_r, gains, iparams, fparams, bounds, fixed, tmp
    )
    for c in range(n):
        out[c] = tmp[c]
    out[o] = tmp[n]
    out[o + 1] = tmp[n + 1]
    out[o + 3] = STATUS_OK if tmp[n + 2] == 1.0 else STATUS_NONFINITE
    for k in range(ns):
        out[o + 4 + k] = tmp[n + 3 + k]


@_jit
def sampled_afl_euler(
    state,
    plant_state,
    desired,
    K_r,
    alpha,
    gains,
    ci,
    cf,
    iparams,
    fparams,
    bounds,
    fixed,
    min_sigma,
    period,
    delay,
    quadrature,
    out_state,
):
    """One sample of the sampled known-Jacobian AFL controller with the explicit Euler
    adaptation step, in one call: :func:`known_afl_controller` at the held sample, then
    ``theta_{k+1} = theta_k + T theta_dot`` and the held torque, ``r`` and ``sigma_min``
    (and, with ``quadrature``, the two running integrals).

    Args:
        state: the controller's discrete state ``[theta (ne); tau_applied (n);
            tau_pending (n); r (n); sigma (1)]``, followed with ``quadrature`` by
            ``[int |e|^2, int |tau|^2]`` (``ne = len(state) - 3 n - 1 - 2 quadrature``).
        plant_state, desired, K_r ... min_sigma: as for :func:`known_afl_controller`.
        period: ``T`` [s]; delay: 0 (torque applied now) or 1 (one sample later).
        quadrature: 1 to advance the running integrals over the sample ``[t_k, t_k + T]``
            by ``T |e_k|^2`` (the sampled error) and ``T |tau_applied|^2`` (the torque
            held over that sample: ``state``'s, which the plant's step at ``t_k``
            applies), else 0.
        out_state: the next discrete state (same layout), written unless the status
            is not :data:`STATUS_OK`.

    Returns:
        The status of :func:`known_afl_controller`.
    """
    n = ci[C_N]
    m = ci[C_M]
    ne = state.shape[0] - 3 * n - 1 - 2 * quadrature
    o = 2 * (n + m)
    buf = np.empty(o + 4 + ne)
    known_afl_controller(
        plant_state, desired, state[:ne], K_r, alpha, gains, ci, cf, iparams, fparams, bounds, fixed, min_sigma, buf
    )
    status = buf[o + 3]
    if status != STATUS_OK:
        return status
    if quadrature:
        iq = ne + 3 * n + 1
        tt = 0.0
        for c in range(n):
            tt += state[ne + c] * state[ne + c]
        out_state[iq] = state[iq] + period * buf[o]  # int |e|^2: the sampled error over [t_k, t_k + T]
        out_state[iq + 1] = state[iq + 1] + period * tt  # int |tau|^2: the held torque, exact
    for k in range(ne):
        out_state[k] = state[k] + period * buf[o + 4 + k]  # explicit Euler over the sample
    for c in range(n):
        out_state[ne + c] = buf[c] if delay == 0 else state[ne + n + c]
        out_state[ne + n + c] = buf[c]
        out_state[ne + 2 * n + c] = buf[n + m + c]
    out_state[ne + 3 * n] = buf[o + 2]
    return status


def theta_state_view(size: int) -> np.ndarray:
    """A read-only zero vector (the type of a context's state view), for :func:`warm_up`."""
    a = np.zeros(size)
    a.flags.writeable = False
    return a


def warm_up() -> float:
    """Compiles (or loads from the on-disk cache) every kernel; returns the seconds spent."""
    import time

    t0 = time.perf_counter()
    ip = np.array([2, 2, 1, 2, 2], dtype=np.int64)
    fp = np.ones(NUM_FPARAMS)
    ns = 20 * 2 + 2 * 20
    bounds = np.vstack([-np.ones(ns) * 10, np.ones(ns) * 10, np.ones(ns) * 0.1])
    fixed = np.ones((2, 20))
    theta = np.zeros(ns)
    afl_evaluate(theta, np.zeros(10), np.zeros(2), ip, fp, bounds, fixed)
    # the controller passes the kinematics' memoised (read-only) arrays: a separate specialization
    for writeable in (True, False):
        x, xdot, J, qdot = np.zeros(2), np.zeros(2), np.eye(2), np.zeros(2)
        for arr in (x, xdot, J, qdot):
            arr.flags.writeable = writeable
        for m in (2, 3):
            xm, Jm = np.zeros(m), np.eye(m)
            for arr in (xm, Jm):
                arr.flags.writeable = writeable
            known_jacobian_law(xm, Jm, xm, np.zeros(3 * m), np.ones(m), np.empty(2 * m + 1))
        out = np.empty(2 + 3 + ns)
        afl_torque_step(
            theta, x, xdot, np.zeros(6), np.zeros(2), np.zeros(2), J, np.ones(2), np.ones(6), ip, fp, bounds, fixed, out
        )
    # the one-call controller path (a 2-link revolute chain in the x-z plane)
    ci = np.array([2, 2, 2, 0, 1, 0, 1, 0, 0, 0, 2], dtype=np.int64)
    cf = np.concatenate(
        [
            np.eye(3).reshape(-1),
            np.zeros(3),
            np.tile([0.0, 1.0, 0.0], 2),
            np.eye(3).reshape(-1),
            [0.0, 0.0, -0.3, 0.0, 0.0, -0.25],
        ]
    )
    x, xdot, J, q, v = np.empty(2), np.empty(2), np.empty((2, 2)), np.empty(2), np.empty(2)
    chain_kinematics(np.array([0.0, 1.5, 0.0, 0.0]), ci, cf, x, xdot, J, q, v)
    chain_task_error(np.array([0.0, 1.5, 0.0, 0.0]), np.zeros(6), ci, cf, np.empty(4))
    for st in (np.zeros(ns + 7), theta_state_view(ns + 7)):
        chain_squared_norms(np.array([0.0, 1.5, 0.0, 0.0]), np.zeros(6), st, ns, ci, cf, np.empty(2))
    for quadrature in (0, 1):
        size = ns + 7 + 2 * quadrature
        for st in (np.zeros(size), theta_state_view(size)):
            sampled_afl_euler(
                st,
                np.array([0.0, 1.5, 0.0, 0.0]),
                np.zeros(6),
                np.ones(2),
                np.ones(2),
                np.ones(6),
                ci,
                cf,
                ip,
                fp,
                bounds,
                fixed,
                0.01,
                1e-3,
                0,
                quadrature,
                np.empty(size),
            )
    theta_view = theta.copy()
    theta_view.flags.writeable = False  # the controller passes a read-only view of its context's state
    for th in (theta, theta_view):
        known_afl_controller(
            np.array([0.0, 1.5, 0.0, 0.0]),
            np.zeros(6),
            th,
            np.ones(2),
            np.ones(2),
            np.ones(6),
            ci,
            cf,
            ip,
            fp,
            bounds,
            fixed,
            0.01,
            np.empty(2 * 4 + 4 + ns),
        )
    return time.perf_counter() - t0
