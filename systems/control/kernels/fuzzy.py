"""Compiled AFL term (``float``): the MFs (67)-(68), the rule products (69), the output
(70) / the AFL part of (15), and the projected update laws (16)-(18); the twins of
:meth:`safl.systems.control.fuzzy.FuzzyNetwork.afl_terms` +
:func:`safl.systems.control.compensators.afl_adaptation_rates` (the numpy oracle; tests/test_kernels.py
compares the two to round-off).

The compensator's constants are packed by :class:`AflKernelParams` into a few contiguous
arrays so that a call unboxes only a handful of arguments (numba's per-argument dispatch
cost is ~0.1 us).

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
from safl.systems.control.kernels import jit

# Layout of the packed float parameters (fparams).
#: indices of the six adaptation gains in fparams
F_GAMMA_W, F_GAMMA_DELTA, F_GAMMA_P, F_K_W, F_K_DELTA, F_K_P = range(6)
F_SCALE = 6  # 5 per-signal input scale factors follow
#: length of fparams: 6 gains and 5 input scale factors
NUM_FPARAMS = F_SCALE + 5

# Layout of the packed integer parameters (iparams): [m, n, adapt_mfs, Lambda_1..Lambda_m,
# num_groups, end_1..end_G] (input group k covers the task coordinates [end_{k-1}, end_k), end_0 = 0;
# one group of all m: the paper's (13)).
#: indices in iparams: m, n, adapt_mfs, first Lambda_i
I_M, I_N, I_ADAPT, I_RULES = 0, 1, 2, 3


@dataclass(frozen=True)
class AflKernelParams:
    """The compensator's constants, packed for the kernels.

    Attributes:
        iparams: int64 ``[m, n, adapt_mfs, Lambda_1, ..., Lambda_m, G, end_1, ..., end_G]``
            (the input groups, :class:`~safl.systems.control.fuzzy.FuzzyNetwork`).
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
        group_sizes=None,
    ) -> "AflKernelParams":
        """Packs the constants; ``gains = (Gamma_w, Gamma_Delta, Gamma_p, k_w, k_Delta, k_p)``;
        ``group_sizes``: sizes of the input groups (``None``: one group of all inputs)."""
        rules = [int(k) for k in rules_per_input]
        sizes = [len(rules)] if not group_sizes else [int(g) for g in group_sizes]
        ends = list(np.cumsum(sizes).astype(int))
        ip = np.array(
            [len(rules), int(num_joints), 1 if adapt_mfs else 0] + rules + [len(sizes)] + ends, dtype=np.int64
        )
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


@jit
def project_scalar(theta, theta_dot, lo, hi, eps):
    """Scalar form of :func:`safl.systems.control.projection.project`. Where the estimate is
    at least ``eps`` inside its bound the factor ``s`` clips to 1 and the rate passes
    unchanged (the same value, without the division: ``d >= eps > 0`` gives ``d / eps >= 1``
    in floating point too)."""
    if theta_dot > 0.0:
        d = hi - theta
    else:
        d = theta - lo
    if eps > 0.0 and d >= eps:
        return theta_dot
    s = d / eps
    if s < -1.0:
        s = -1.0
    elif s > 1.0:
        s = 1.0
    return theta_dot * s


@jit
def _afl_core(theta, chi, r, iparams, fparams, bounds, fixed, u_out, theta_dot_out):
    """Writes ``u = w^T phi`` (15) into ``u_out`` and the projected (16)-(18) into
    ``theta_dot_out``. Same arithmetic, element by element, as the numpy oracle."""
    m = iparams[I_M]
    n = iparams[I_N]
    adapt = iparams[I_ADAPT] != 0
    ng = iparams[I_RULES + m]  # input groups
    I_END = I_RULES + m + 1
    G = 0  # rules per signal (all its groups)
    L = 0  # MF parameters per signal
    start = 0
    for k in range(ng):
        Gk = 1
        for i in range(start, iparams[I_END + k]):
            Gk *= iparams[I_RULES + i]
        G += Gk
        start = iparams[I_END + k]
    for i in range(m):
        L += iparams[I_RULES + i]
    a = 5 * G
    b = 5 * L
    num_w = a * n
    gw = fparams[F_GAMMA_W]
    gd = fparams[F_GAMMA_DELTA]
    gp = fparams[F_GAMMA_P]
    kw = fparams[F_K_W]
    kd = fparams[F_K_DELTA]
    k_p = fparams[F_K_P]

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
        row0 = s * G
        i0 = 0
        for grp in range(ng):  # each input group of signal s: its own product grid (13)
            i1 = iparams[I_END + grp]
            Gk = 1
            for i in range(i0, i1):
                idx[i] = 0
                Gk *= iparams[I_RULES + i]
            for g in range(Gk):  # rules of the group, C order (last input fastest)
                row = row0 + g
                phi = 1.0
                for i in range(i0, i1):
                    phi *= mu[off[i] + idx[i]]  # (69)
                for i in range(i0, i1):
                    e_i = 1.0
                    for l in range(i0, i1):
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
                    for i in range(i0, i1):
                        k = off[i] + idx[i]
                        dth += U[k] * dmu[k] * ex[i]
                        gpv[k] += dmu[k] * ex[i] * v
                    regress = phi - dth
                for c in range(n):
                    q = row * n + c
                    wd = gw * (regress * r[c] - kw_rn * theta[q])  # (16)
                    theta_dot_out[q] = project_scalar(theta[q], wd, bounds[0, q], bounds[1, q], bounds[2, q])
                # odometer increment of the multi-index
                i = i1 - 1
                while i >= i0:
                    idx[i] += 1
                    if idx[i] < iparams[I_RULES + i]:
                        break
                    idx[i] = 0
                    i -= 1
            row0 += Gk
            i0 = i1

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
                    p_dot = gp * (gpv[k] - k_p * r_norm * p_k)  # (18)
                    theta_dot_out[qp] = project_scalar(p_k, p_dot, bounds[0, qp], bounds[1, qp], bounds[2, qp])
                    theta_dot_out[qd] = project_scalar(d_k, d_dot, bounds[0, qd], bounds[1, qd], bounds[2, qd])
                o += iparams[I_RULES + i]


@jit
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


@jit
def afl_torque_step(theta, x, xdot, desired, e, r, J_e, K_r, gains, iparams, fparams, bounds, fixed, out):
    """The torque (15) / (42) / (58) with the AFL term and the projected (16)-(18), any
    ``n``, ``m``, in one call: the compiled ``float`` twin of
    :func:`safl.systems.control.laws.task_space_torque` + :meth:`SelfAdjustingFuzzy.evaluate_numpy`.

    Args:
        theta: compensator state ``[vec(w_hat), p_hat, Delta_hat]``.
        x, xdot: measured task position and velocity, ``(m,)``;
        desired: ``[x_d, xdot_d, xddot_d]``, ``(3 m,)`` (with ``x``, ``xdot``: ``chi``).
        e: ``(m,)``, r: ``(n,)``, J_e: ``(m, n)``: the law's output.
        K_r: flat ``K_r``: its diagonal ``(n,)`` or the full matrix row by row ``(n * n,)``
            (:mod:`safl.systems.control.feedback_gain`).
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
    full = n > 1 and K_r.shape[0] == n * n
    for c in range(n):
        acc = 0.0
        for i in range(m):
            acc += J_e[i, c] * e[i]
        if full:
            for j in range(n):
                acc += K_r[c * n + j] * r[j]
        else:
            acc += K_r[c] * r[c]
        t = acc + u[c]  # (15), (42), (58)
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
