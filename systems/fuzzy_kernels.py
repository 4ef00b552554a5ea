"""Compiled (numba) kernels of the self-adjusting AFL law, eqs. (13)-(18), (67)-(70).

The plain numpy implementation (:meth:`safl.systems.fuzzy.FuzzyNetwork.afl_terms` and
:meth:`safl.systems.compensators.SelfAdjustingFuzzy.evaluate_numpy`) is the reference
and the test oracle; these kernels compute the same numbers in one compiled call, without
numpy's per-call overhead on tiny arrays (tests/test_kernels.py compares the two to
round-off). The known-Jacobian law (7)-(10) and the torque (15) can be fused into the same
call (:func:`known_afl_step`).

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
F_GAMMA_W, F_GAMMA_DELTA, F_GAMMA_P, F_K_W, F_K_DELTA, F_K_P = range(6)
F_SCALE = 6  # 5 per-signal input scale factors follow
NUM_FPARAMS = F_SCALE + 5

# Layout of the packed integer parameters (iparams): [m, n, adapt_mfs, Lambda_1..Lambda_m].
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
    def make(rules_per_input, num_joints: int, adapt_mfs: bool, gains, input_scaling, lower, upper, layer,
             fixed_p=None, fixed_delta=None) -> "AflKernelParams":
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


#: number of leading entries of :func:`known_afl_step`'s ``out`` before ``theta_dot``.
KNOWN_HEADER = 10


@_jit
def known_afl_step(x, xdot, J, qdot, desired, alpha, K_r, theta, iparams, fparams, bounds, fixed, out):
    """Known-Jacobian law (7)-(10) + AFL compensator (15)-(18) for ``m = n = 2`` in one call.

    Args:
        x, xdot: measured task position and velocity, shape ``(2,)``.
        J: task Jacobian, shape ``(2, 2)``.
        qdot: joint velocities, shape ``(2,)``.
        desired: ``[x_d, xdot_d, xddot_d]``, shape ``(6,)``.
        alpha, K_r: gain diagonals, shape ``(2,)``.
        theta: compensator state; ``iparams`` ... ``fixed``: :class:`AflKernelParams`.
        out: float64 buffer of length ``KNOWN_HEADER + num_states``, filled with
            ``[tau (2), e (2), r (2), sigma_min, |e|^2, |tau|^2, all_finite (1.0 or 0.0),
            theta_dot]``.

    ``r = J^{-1}(xdot_d + alpha e) - qdot`` (9) is solved by Cramer's rule; a singular
    ``J`` gives non-finite ``r`` (callers check ``sigma_min`` first).
    """
    j00 = J[0, 0]
    j01 = J[0, 1]
    j10 = J[1, 0]
    j11 = J[1, 1]
    out[6] = sigma_min_2x2(j00, j01, j10, j11)
    e0 = desired[0] - x[0]  # (7)
    e1 = desired[1] - x[1]
    b0 = desired[2] + alpha[0] * e0
    b1 = desired[3] + alpha[1] * e1
    det = j00 * j11 - j01 * j10
    r0 = (j11 * b0 - j01 * b1) / det - qdot[0]  # (9)
    r1 = (j00 * b1 - j10 * b0) / det - qdot[1]
    out[2] = e0
    out[3] = e1
    out[4] = r0
    out[5] = r1
    chi = np.empty(10)
    chi[0] = x[0]
    chi[1] = x[1]
    chi[2] = xdot[0]
    chi[3] = xdot[1]
    for k in range(6):
        chi[4 + k] = desired[k]
    r = out[4:6]
    u = np.empty(2)
    _afl_core(theta, chi, r, iparams, fparams, bounds, fixed, u, out[KNOWN_HEADER:])
    t0 = (j00 * e0 + j10 * e1) + K_r[0] * r0 + u[0]  # (15)
    t1 = (j01 * e0 + j11 * e1) + K_r[1] * r1 + u[1]
    out[0] = t0
    out[1] = t1
    out[7] = e0 * e0 + e1 * e1
    out[8] = t0 * t0 + t1 * t1
    finite = 1.0
    for k in range(out.shape[0]):
        if k != 9 and not math.isfinite(out[k]):
            finite = 0.0
            break
    out[9] = finite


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
    out = np.empty(KNOWN_HEADER + ns)
    known_afl_step(np.zeros(2), np.zeros(2), np.eye(2), np.zeros(2), np.zeros(6), np.ones(2), np.ones(2), theta,
                   ip, fp, bounds, fixed, out)
    # the controller passes the kinematics' memoised (read-only) arrays: a separate specialization
    ro = [np.zeros(2), np.zeros(2), np.eye(2), np.zeros(2)]
    for arr in ro:
        arr.flags.writeable = False
    known_afl_step(ro[0], ro[1], ro[2], ro[3], np.zeros(6), np.ones(2), np.ones(2), theta, ip, fp, bounds, fixed, out)
    return time.perf_counter() - t0
