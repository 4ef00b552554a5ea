"""Compiled kinematics of a serial chain of revolute / prismatic joints (``float``): the
twin of :meth:`safl.systems.tasks.kinematics.EndEffectorKinematics.measure` (Drake's
``CalcPointsPositions`` and ``CalcJacobianTranslationalVelocity``), for the chains that
:meth:`~safl.systems.tasks.kinematics.EndEffectorKinematics.chain_arrays` can pack."""

from __future__ import annotations

import math

import numpy as np
from safl.systems.control.kernels import jit

# Layout of a serial chain for chain_kinematics (built by
# safl.systems.tasks.kinematics.EndEffectorKinematics.chain_arrays):
# ci int64 [n, m, nq, q index (n), v index (n), prismatic (n), task rows (m)];
# cf float64 [R_WF1 (9, row-major), p_WF1 (3), axes a_k (3 n), R_c (9 (n - 1)), offsets p_k (3 n)].
#: indices in ci of n, m, nq and the first q index
C_N, C_M, C_NQ, C_Q = 0, 1, 2, 3


@jit
def chain_frames(plant_state, ci, cf, R, p, a_W, o_W, q, v):
    """The forward pass of :func:`chain_kinematics` (shared with the pose,
    :func:`chain_pose_kinematics`): fills ``R = R_WM_n`` (3, 3), ``p = p_WP`` (3), the
    world joint axes ``a_W`` (n, 3), the joint frame origins ``o_W = p_WF_k`` (n, 3) and the
    driven ``q``, ``v`` (n,) at ``plant_state`` (the packed chain ``ci``, ``cf``)."""
    n = ci[C_N]
    nq = ci[C_NQ]
    oa = 12
    orc = oa + 3 * n
    oof = orc + 9 * (n - 1)
    T = np.empty((3, 3))
    for i in range(3):
        p[i] = cf[9 + i]
        for j in range(3):
            R[i, j] = cf[3 * i + j]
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


@jit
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
    R = np.empty((3, 3))
    p = np.empty(3)
    a_W = np.empty((n, 3))
    o_W = np.empty((n, 3))
    chain_frames(plant_state, ci, cf, R, p, a_W, o_W, q, v)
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


@jit
def chain_measurement(plant_state, task_state, ci, cf):
    """``(x, xdot, J, q, v)`` of :func:`chain_kinematics`,
    with ``x``, ``xdot`` replaced by ``task_state = [x; xdot]`` when it is not empty (an
    external sensor)."""
    n = ci[C_N]
    m = ci[C_M]
    x = np.empty(m)
    xdot = np.empty(m)
    J = np.empty((m, n))
    q = np.empty(n)
    v = np.empty(n)
    chain_kinematics(plant_state, ci, cf, x, xdot, J, q, v)
    if task_state.shape[0] > 0:
        for i in range(m):
            x[i] = task_state[i]
            xdot[i] = task_state[m + i]
    return x, xdot, J, q, v


@jit
def chain_task_error(plant_state, desired, ci, cf, out):
    """``out = [e (m), x (m)]`` with ``e = x_d - x`` (7) and ``x`` from
    :func:`chain_kinematics` (the sampled controller's continuously evaluated error)."""
    x = chain_measurement(plant_state, plant_state[:0], ci, cf)[0]
    m = x.shape[0]
    for i in range(m):
        out[i] = desired[i] - x[i]  # (7)
        out[m + i] = x[i]


@jit
def chain_squared_norms(plant_state, desired, held, tau_start, ci, cf, out):
    """``out = [|e|^2, |tau|^2]`` with ``e`` of :func:`chain_task_error` and ``tau =
    held[tau_start:tau_start + n]`` (the sampled controller's held torque)."""
    m = ci[C_M]
    e = np.empty(2 * m)
    chain_task_error(plant_state, desired, ci, cf, e)
    squared_norms(e, m, held, tau_start, ci[C_N], out)


@jit
def squared_norms(e, m, held, tau_start, n, out):
    """``out = [|e[:m]|^2, |held[tau_start:tau_start + n]|^2]`` (the running integrals'
    integrands of :func:`chain_squared_norms` and the pose twin)."""
    ee = 0.0
    for i in range(m):
        ee += e[i] * e[i]
    tt = 0.0
    for c in range(n):
        tt += held[tau_start + c] * held[tau_start + c]
    out[0] = ee
    out[1] = tt
