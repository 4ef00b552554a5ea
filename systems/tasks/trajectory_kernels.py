"""Compiled desired samples (``float``): the float path (``evaluate_into``) of the harmonic
trajectories, their smooth start and the pose's orientation paths, one call per sample.

These are the compiled twins of the numpy ``evaluate`` methods of
:mod:`safl.systems.tasks.trajectories` and :mod:`safl.systems.tasks.pose_trajectories` (the
oracles; tests/test_trajectories.py holds the two to 1e-15), written with the arithmetic of those
methods term by term in the same order. They serve the 1 kHz loops: the drive's cycle and the
sampled pose loop of ``safl simulate`` (where the Python floats took 7-11 us per sample).
Without numba the same source runs as Python.

Layouts:

- harmonics: ``offset (m,)``, ``A, Aw, Aw2, w, phi`` of shape ``(K, m)`` (``Aw = A w``,
  ``Aw2 = A w^2``, the constructor's products); the smooth start ``T_blend`` (0: none) from
  ``x_s (m,)``;
- ``out`` index of the position, velocity and acceleration parts: ``(0, m, 2 m)`` for a
  position path, ``(0, 7, 13)`` in the 19-entry pose vector;
- orientation: ``kind`` (:data:`ORIENTATION_CODES`), ``f = [Q_start (4), k (3), axis_W (3),
  theta, start_s, duration_s, amplitude, rate, phase, blend_s]`` (17).
"""

from __future__ import annotations

import math

from safl.systems.control.kernels import jit

#: ``OrientationPath.kind`` -> the kernel's code
ORIENTATION_CODES = {"hold": 0, "target": 1, "tool_axis": 2}
#: the length of the orientation's float parameters
NUM_ORIENTATION_FLOATS = 17


@jit
def _quintic(tau):
    """:func:`~safl.systems.tasks.trajectories.quintic_blend` of a float (clamped to [0, 1])."""
    tau = min(max(tau, 0.0), 1.0)
    t2 = tau * tau
    return (
        t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2),
        30.0 * t2 * (1.0 - tau) ** 2,
        60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau),
    )


@jit
def position_into(t, offset, A, Aw, Aw2, w, phi, T_blend, x_s, out, i_x, i_v, i_a):
    """``[x_d; xdot_d; xddot_d]`` of the harmonic path at ``t`` [s] into ``out[i_x:]``,
    ``out[i_v:]``, ``out[i_a:]`` (``m`` entries each), blended from ``x_s`` over ``T_blend``
    when ``t < T_blend`` (``HarmonicTaskTrajectory.evaluate`` and ``SmoothStart.evaluate``)."""
    m = offset.shape[0]
    K = A.shape[0]
    for i in range(m):
        a = w[0, i] * t + phi[0, i]
        s = math.sin(a)
        c = math.cos(a)
        x = A[0, i] * s
        v = Aw[0, i] * c
        acc = Aw2[0, i] * s
        for k in range(1, K):
            a = w[k, i] * t + phi[k, i]
            s = math.sin(a)
            c = math.cos(a)
            x = x + A[k, i] * s
            v = v + Aw[k, i] * c
            acc = acc + Aw2[k, i] * s
        out[i_x + i] = offset[i] + x
        out[i_v + i] = v
        out[i_a + i] = -acc
    if T_blend > 0.0 and t < T_blend:
        b, db, ddb = _quintic(t / T_blend)
        db = db / T_blend
        ddb = ddb / (T_blend * T_blend)
        for i in range(m):
            xr = out[i_x + i]
            vr = out[i_v + i]
            ar = out[i_a + i]
            d = xr - x_s[i]
            out[i_x + i] = x_s[i] + b * d
            out[i_v + i] = db * d + b * vr
            out[i_a + i] = ddb * d + 2.0 * db * vr + b * ar


@jit
def _angle(t, kind, f):
    """``(phi, phi', phi'')`` of ``OrientationPath.angle``."""
    if kind == 0:
        return 0.0, 0.0, 0.0
    if kind == 1:
        start_s = f[11]
        T = f[12]
        theta = f[10]
        s, ds, dds = _quintic((t - start_s) / T)
        return theta * s, theta * ds / T, theta * dds / (T * T)
    A = f[13]
    w = f[14]
    ph = f[15]
    blend_s = f[16]
    sn = math.sin(w * t + ph)
    cs = math.cos(w * t + ph)
    fa = A * sn
    df = A * w * cs
    ddf = -A * w * w * sn
    if blend_s > 0 and t < blend_s:
        b, db, ddb = _quintic(t / blend_s)
        T = blend_s
        db = db / T
        ddb = ddb / (T * T)
        return b * fa, db * fa + b * df, ddb * fa + 2 * db * df + b * ddf
    return fa, df, ddf


@jit
def orientation_into(t, kind, f, out, i_q, i_w, i_a):
    """``Q_d (4)``, ``omega_d (3)``, ``alpha_d (3)`` of ``OrientationPath.evaluate`` at ``t`` into
    ``out[i_q:]``, ``out[i_w:]``, ``out[i_a:]``."""
    phi, dphi, ddphi = _angle(t, kind, f)
    c = math.cos(0.5 * phi)
    s = math.sin(0.5 * phi)
    aw, ax, ay, az = f[0], f[1], f[2], f[3]
    bx, by, bz = s * f[4], s * f[5], s * f[6]
    qw = aw * c - ax * bx - ay * by - az * bz  # Hamilton product Q_s (x) Q_rot
    qx = aw * bx + ax * c + ay * bz - az * by
    qy = aw * by - ax * bz + ay * c + az * bx
    qz = aw * bz + ax * by - ay * bx + az * c
    inv = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    out[i_q] = qw * inv
    out[i_q + 1] = qx * inv
    out[i_q + 2] = qy * inv
    out[i_q + 3] = qz * inv
    for j in range(3):
        out[i_w + j] = dphi * f[7 + j]
        out[i_a + j] = ddphi * f[7 + j]


@jit
def pose_into(t, offset, A, Aw, Aw2, w, phi, T_blend, x_s, kind, f, out):
    """The 19-entry desired pose ``[p_d, Q_d, v_d, omega_d, a_d, alpha_d]`` at ``t`` into ``out``
    (``PoseTrajectory.evaluate``): :func:`position_into` and :func:`orientation_into`."""
    position_into(t, offset, A, Aw, Aw2, w, phi, T_blend, x_s, out, 0, 7, 13)
    orientation_into(t, kind, f, out, 3, 10, 16)
