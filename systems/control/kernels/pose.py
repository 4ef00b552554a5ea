r"""Compiled (``float``) twin of the pose task of :mod:`safl.systems.tasks.pose`: the pose
kinematics of a serial chain and the reduction to the laws' 6-D coordinates.

The numpy oracle is :meth:`safl.systems.tasks.pose.PoseKinematics.measure` followed by
:meth:`~safl.systems.tasks.pose.PoseKinematics.reduce`; :func:`pose_measurement` computes the
same ``(x, xdot, J_x, q, v, desired)`` in one compiled call:

.. math::  e = x_d - x = [p_d - p;\ L\epsilon_e],\quad \dot x = [v;\ L\omega],\quad
           J_x = \mathrm{diag}(I, L I)\,[J_v; J_\omega],

with ``Q_e = (eta_e, eps_e) = +-Q_d (x) conj(Q)``, ``eta_e >= 0`` (module docstring of
:mod:`safl.systems.tasks.pose`). The quaternion ``Q`` of ``R_WE`` is Shepperd's (the largest
of the trace and the diagonal picks the branch), normalized: the same unit quaternion as
Drake's ``RotationMatrix.ToQuaternion`` up to its sign, which the error's sign choice removes.

The packed pose chain (:meth:`safl.systems.tasks.pose.PoseKinematics.pose_chain_arrays`) is
the position chain of :func:`~safl.systems.control.kernels.kinematics.chain_kinematics` with
``ci[C_M] = 6`` and ``cf`` extended by ``R_{M_n E}`` (9, row-major: the constant rotation from
the last joint's child frame to ``E``) and ``L`` [m].
"""

from __future__ import annotations

import math

import numpy as np
from safl.systems.control.kernels import jit
from safl.systems.control.kernels.kinematics import C_N, C_Q, chain_frames, squared_norms

#: the pose task's coordinates and its desired vector's size (as systems/tasks/pose.py)
POSE_M, POSE_DESIRED = 6, 19


@jit
def pose_tail(n):
    """Index in the pose chain's ``cf`` of ``R_{M_n E}`` (then ``L`` at ``+ 9``)."""
    return 12 + 3 * n + 9 * (n - 1) + 3 * n


@jit
def rotation_quaternion(R, Q):
    """``Q = [w, x, y, z]`` (unit) of the rotation matrix ``R`` (Shepperd's branches)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr >= R[0, 0] and tr >= R[1, 1] and tr >= R[2, 2]:
        Q[0] = 1.0 + tr
        Q[1] = R[2, 1] - R[1, 2]
        Q[2] = R[0, 2] - R[2, 0]
        Q[3] = R[1, 0] - R[0, 1]
    elif R[0, 0] >= R[1, 1] and R[0, 0] >= R[2, 2]:
        Q[0] = R[2, 1] - R[1, 2]
        Q[1] = 1.0 - (tr - 2.0 * R[0, 0])
        Q[2] = R[0, 1] + R[1, 0]
        Q[3] = R[0, 2] + R[2, 0]
    elif R[1, 1] >= R[2, 2]:
        Q[0] = R[0, 2] - R[2, 0]
        Q[1] = R[0, 1] + R[1, 0]
        Q[2] = 1.0 - (tr - 2.0 * R[1, 1])
        Q[3] = R[1, 2] + R[2, 1]
    else:
        Q[0] = R[1, 0] - R[0, 1]
        Q[1] = R[0, 2] + R[2, 0]
        Q[2] = R[1, 2] + R[2, 1]
        Q[3] = 1.0 - (tr - 2.0 * R[2, 2])
    s = 1.0 / math.sqrt(Q[0] * Q[0] + Q[1] * Q[1] + Q[2] * Q[2] + Q[3] * Q[3])
    for i in range(4):
        Q[i] *= s


@jit
def chain_pose_kinematics(plant_state, ci, cf, p, Q, nu, J, q, v):
    """Pose of the task frame of a serial chain: ``p = p_WP`` (3), ``Q = Q_WE`` (4, unit),
    the spatial velocity ``nu = [v; omega]`` (6) and the geometric Jacobian ``J = [J_v;
    J_omega]`` (6, n), the compiled twin of :meth:`safl.systems.tasks.pose.PoseKinematics.measure`
    (``J_v`` column ``k``: ``a_k x (p - o_k)`` revolute, ``a_k`` prismatic; ``J_omega``: ``a_k``
    revolute, 0 prismatic; ``nu = J v``). ``q``, ``v`` (n,): the driven joints."""
    n = ci[C_N]
    R = np.empty((3, 3))
    a_W = np.empty((n, 3))
    o_W = np.empty((n, 3))
    chain_frames(plant_state, ci, cf, R, p, a_W, o_W, q, v)
    t = pose_tail(n)
    R_WE = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            R_WE[i, j] = R[i, 0] * cf[t + j] + R[i, 1] * cf[t + 3 + j] + R[i, 2] * cf[t + 6 + j]
    rotation_quaternion(R_WE, Q)
    for k in range(n):
        if ci[C_Q + 2 * n + k] != 0:  # prismatic
            for i in range(3):
                J[i, k] = a_W[k, i]
                J[3 + i, k] = 0.0
        else:
            d0 = p[0] - o_W[k, 0]
            d1 = p[1] - o_W[k, 1]
            d2 = p[2] - o_W[k, 2]
            J[0, k] = a_W[k, 1] * d2 - a_W[k, 2] * d1
            J[1, k] = a_W[k, 2] * d0 - a_W[k, 0] * d2
            J[2, k] = a_W[k, 0] * d1 - a_W[k, 1] * d0
            for i in range(3):
                J[3 + i, k] = a_W[k, i]
    for r in range(6):
        acc = 0.0
        for k in range(n):
            acc += J[r, k] * v[k]
        nu[r] = acc


@jit
def pose_reduce(p, Q, nu, J, desired, L, x, xdot, J_x, reduced):
    """The twin of :meth:`safl.systems.tasks.pose.PoseKinematics.reduce`: from the measured pose
    ``(p, Q, nu, J)`` and the 19-entry ``desired`` ``[p_d, Q_d; v_d, omega_d; a_d, alpha_d]``,
    fills ``x = [p; -L eps_e]``, ``xdot = [v; L omega]`` (6), ``J_x = diag(I, L I) J`` (6, n) and
    ``reduced = [p_d; 0; v_d; L omega_d; a_d; L alpha_d]`` (18)."""
    # Q_e = Q_d (x) conj(Q), Q_d normalized
    s = 1.0 / math.sqrt(desired[3] ** 2 + desired[4] ** 2 + desired[5] ** 2 + desired[6] ** 2)
    aw = desired[3] * s
    ax = desired[4] * s
    ay = desired[5] * s
    az = desired[6] * s
    bw = Q[0]
    bx = -Q[1]
    by = -Q[2]
    bz = -Q[3]
    ew = aw * bw - ax * bx - ay * by - az * bz
    ex = aw * bx + ax * bw + ay * bz - az * by
    ey = aw * by - ax * bz + ay * bw + az * bx
    ez = aw * bz + ax * by - ay * bx + az * bw
    if ew < 0.0:  # eta_e >= 0
        ex = -ex
        ey = -ey
        ez = -ez
    n = J.shape[1]
    for i in range(3):
        x[i] = p[i]
        xdot[i] = nu[i]
        xdot[3 + i] = L * nu[3 + i]
        reduced[i] = desired[i]
        reduced[3 + i] = 0.0
        reduced[6 + i] = desired[7 + i]
        reduced[9 + i] = L * desired[10 + i]
        reduced[12 + i] = desired[13 + i]
        reduced[15 + i] = L * desired[16 + i]
        for k in range(n):
            J_x[i, k] = J[i, k]
            J_x[3 + i, k] = L * J[3 + i, k]
    x[3] = -L * ex
    x[4] = -L * ey
    x[5] = -L * ez


@jit
def pose_measurement(plant_state, desired, ci, cf):
    """``(x (6), xdot (6), J_x (6, n), q (n), v (n), reduced desired (18))`` of the pose task at
    ``plant_state``: :func:`chain_pose_kinematics` then :func:`pose_reduce`."""
    n = ci[C_N]
    p = np.empty(3)
    Q = np.empty(4)
    nu = np.empty(6)
    J = np.empty((6, n))
    q = np.empty(n)
    v = np.empty(n)
    chain_pose_kinematics(plant_state, ci, cf, p, Q, nu, J, q, v)
    x = np.empty(6)
    xdot = np.empty(6)
    J_x = np.empty((6, n))
    reduced = np.empty(18)
    pose_reduce(p, Q, nu, J, desired, cf[pose_tail(n) + 9], x, xdot, J_x, reduced)
    return x, xdot, J_x, q, v, reduced


@jit
def pose_task_error(plant_state, desired, ci, cf, out):
    """``out = [e (6), x (6)]``: ``e = x_d - x = [p_d - p; L eps_e]`` (7) and ``x = [p; -L eps_e]``
    (the sampled controller's continuously evaluated error of a pose task)."""
    x, xdot, J_x, q, v, reduced = pose_measurement(plant_state, desired, ci, cf)
    for i in range(6):
        out[i] = reduced[i] - x[i]  # (7)
        out[6 + i] = x[i]


@jit
def pose_squared_norms(plant_state, desired, held, tau_start, ci, cf, out):
    """``out = [|e|^2, |tau|^2]`` with ``e`` of :func:`pose_task_error` and ``tau =
    held[tau_start:tau_start + n]``."""
    e = np.empty(12)
    pose_task_error(plant_state, desired, ci, cf, e)
    squared_norms(e, 6, held, tau_start, ci[C_N], out)
