"""Whole ``float`` controller evaluations in one compiled call each, and the sampled
controller's explicit-Euler update: the kernels of the plans of :mod:`safl.systems.control.plans`.

Every evaluation kernel has the calling convention of :class:`safl.systems.control.plans.Plan`::

    kernel(t, plant_state, desired, task_state, theta, K_r, law_params, comp_params, *constants, out)

The pose kernels (``*_pose_*``) take the 19-entry pose ``desired`` and the packed pose chain
(:mod:`~safl.systems.control.kernels.pose`) and run the same law on the 6-D coordinates of
:func:`~safl.systems.control.kernels.pose.pose_measurement`; they have no external task sensor
(a non-empty ``task_state`` returns :data:`STATUS_NONFINITE` untouched otherwise, so the
caller's numpy path runs).
``task_state`` is ``[x; xdot]`` ``(2 m,)`` from an external sensor, or empty (then ``x``,
``xdot`` come from the chain kinematics); ``t`` is unused by the compiled kernels (it is
there for the plans whose law runs in numpy). ``out`` has the layout of
:class:`safl.systems.control.plans.Layout`: ``[tau (n), e (m), r (n), x (m), |e|^2, |tau|^2,
sigma_min, status, theta_dot]``. The kernels compose the equation kernels of
:mod:`~safl.systems.control.kernels.kinematics`, :mod:`~safl.systems.control.kernels.laws` and
:mod:`~safl.systems.control.kernels.fuzzy` and contain no equation of their own.
"""

from __future__ import annotations

import numpy as np
from safl.systems.control.kernels import jit
from safl.systems.control.kernels.fuzzy import I_N, afl_torque_step
from safl.systems.control.kernels.kinematics import C_M, C_N, chain_measurement
from safl.systems.control.kernels.laws import known_jacobian_law, redundant_law
from safl.systems.control.kernels.pose import POSE_M, pose_measurement

#: status codes of the evaluation kernels (the ``status`` slot of the layout)
STATUS_OK, STATUS_NONFINITE, STATUS_SINGULAR = 1.0, 0.0, -1.0


@jit
def afl_after_law(theta, x, xdot, desired, law, J, K_r, gains, iparams, fparams, bounds, fixed, min_sigma, out):
    """Writes the evaluation ``out`` (module docstring) from the law's ``law = [e (m), r (n),
    sigma_min]``: ``e``, ``r``, ``x``, ``sigma_min``, then, unless ``sigma_min < min_sigma``
    (status :data:`STATUS_SINGULAR`, nothing more written), the torque (15) / (58) with the
    AFL term and the projected (16)-(18) of
    :func:`~safl.systems.control.kernels.fuzzy.afl_torque_step`."""
    n = J.shape[1]
    m = x.shape[0]
    o = 2 * n + 2 * m
    out[o + 2] = law[m + n]
    for i in range(m):
        out[n + i] = law[i]
        out[2 * n + m + i] = x[i]
    for c in range(n):
        out[n + m + c] = law[m + c]
    if not law[m + n] >= min_sigma:
        out[o + 3] = STATUS_SINGULAR
        return
    ns = theta.shape[0]
    tmp = np.empty(n + 3 + ns)
    afl_torque_step(
        theta, x, xdot, desired, law[:m], law[m : m + n], J, K_r, gains, iparams, fparams, bounds, fixed, tmp
    )
    for c in range(n):
        out[c] = tmp[c]
    out[o] = tmp[n]
    out[o + 1] = tmp[n + 1]
    out[o + 3] = STATUS_OK if tmp[n + 2] == 1.0 else STATUS_NONFINITE
    for k in range(ns):
        out[o + 4 + k] = tmp[n + 3 + k]


@jit
def known_afl_controller(
    t,
    plant_state,
    desired,
    task_state,
    theta,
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
    out,
):
    """The known-Jacobian AFL controller: chain kinematics, the law (7), (9)
    (:func:`~safl.systems.control.kernels.laws.known_jacobian_law`), then :func:`afl_after_law`.

    Args:
        alpha ``(m,)``, gains (the 6 of (16)-(18)): the context's parameters; ci, cf: the
        packed chain; iparams ... fixed: the packed
        :class:`~safl.systems.control.kernels.fuzzy.AflKernelParams`; min_sigma: ``min_sigma_J``.
    """
    x, xdot, J, q, v = chain_measurement(plant_state, task_state, ci, cf)
    m = x.shape[0]
    law = np.empty(2 * m + 1)
    known_jacobian_law(x, J, v, desired, alpha, law)
    afl_after_law(theta, x, xdot, desired, law, J, K_r, gains, iparams, fparams, bounds, fixed, min_sigma, out)


@jit
def redundant_afl_controller(
    t,
    plant_state,
    desired,
    task_state,
    theta,
    K_r,
    law_params,
    gains,
    ci,
    cf,
    iparams,
    fparams,
    bounds,
    fixed,
    min_sigma,
    subtask_on,
    c_s,
    limits,
    out,
):
    """The redundant AFL controller of Appendix A: chain kinematics, the law (54), (56),
    (60)-(62) (:func:`~safl.systems.control.kernels.laws.redundant_law`), then
    :func:`afl_after_law` (the torque (58)).

    Args:
        law_params: ``[alpha (m), k_s]``; subtask_on, c_s, limits: as for
        :func:`~safl.systems.control.kernels.laws.redundant_law`; the rest as for
        :func:`known_afl_controller`.
    """
    x, xdot, J, q, v = chain_measurement(plant_state, task_state, ci, cf)
    m, n = J.shape
    law = np.empty(m + n + 1)
    redundant_law(x, J, q, v, desired, law_params, subtask_on, c_s, limits, law)
    afl_after_law(theta, x, xdot, desired, law, J, K_r, gains, iparams, fparams, bounds, fixed, min_sigma, out)


@jit
def euler_update(state, buf, n, m, period, delay, quadrature, out_state):
    """The sampled controller's next discrete state from the evaluation ``buf`` at the held
    sample (layout of :class:`safl.systems.control.plans.SampledLayout`): ``theta_{k+1} = theta_k + T
    theta_dot`` (explicit Euler over the sample), the held / pending torque, ``r``,
    ``sigma_min`` and, with ``quadrature``, the running integrals advanced by ``T |e_k|^2``
    and ``T |tau_applied|^2`` (the torque ``state`` holds over the sample)."""
    ne = state.shape[0] - 3 * n - 1 - 2 * quadrature
    o = 2 * (n + m)
    if quadrature:
        iq = ne + 3 * n + 1
        tt = 0.0
        for c in range(n):
            tt += state[ne + c] * state[ne + c]
        out_state[iq] = state[iq] + period * buf[o]
        out_state[iq + 1] = state[iq + 1] + period * tt
    for k in range(ne):
        out_state[k] = state[k] + period * buf[o + 4 + k]  # explicit Euler over the sample
    for c in range(n):
        out_state[ne + c] = buf[c] if delay == 0 else state[ne + n + c]
        out_state[ne + n + c] = buf[c]
        out_state[ne + 2 * n + c] = buf[n + m + c]
    out_state[ne + 3 * n] = buf[o + 2]


@jit
def known_afl_euler(
    state,
    plant_state,
    desired,
    task_state,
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
    """One sample of the sampled known-Jacobian AFL controller (Euler adaptation):
    :func:`known_afl_controller` at the held sample, then :func:`euler_update` (written
    only when the status is :data:`STATUS_OK`). Returns the status."""
    n = ci[C_N]
    m = ci[C_M]
    ne = state.shape[0] - 3 * n - 1 - 2 * quadrature
    buf = np.empty(2 * (n + m) + 4 + ne)
    known_afl_controller(
        0.0,
        plant_state,
        desired,
        task_state,
        state[:ne],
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
        buf,
    )
    status = buf[2 * (n + m) + 3]
    if status == STATUS_OK:
        euler_update(state, buf, n, m, period, delay, quadrature, out_state)
    return status


@jit
def redundant_afl_euler(
    state,
    plant_state,
    desired,
    task_state,
    K_r,
    law_params,
    gains,
    ci,
    cf,
    iparams,
    fparams,
    bounds,
    fixed,
    min_sigma,
    subtask_on,
    c_s,
    limits,
    period,
    delay,
    quadrature,
    out_state,
):
    """One sample of the sampled redundant AFL controller (Euler adaptation):
    :func:`redundant_afl_controller`, then :func:`euler_update`. Returns the status."""
    n = ci[C_N]
    m = ci[C_M]
    ne = state.shape[0] - 3 * n - 1 - 2 * quadrature
    buf = np.empty(2 * (n + m) + 4 + ne)
    redundant_afl_controller(
        0.0,
        plant_state,
        desired,
        task_state,
        state[:ne],
        K_r,
        law_params,
        gains,
        ci,
        cf,
        iparams,
        fparams,
        bounds,
        fixed,
        min_sigma,
        subtask_on,
        c_s,
        limits,
        buf,
    )
    status = buf[2 * (n + m) + 3]
    if status == STATUS_OK:
        euler_update(state, buf, n, m, period, delay, quadrature, out_state)
    return status


@jit
def known_pose_afl_controller(
    t,
    plant_state,
    desired,
    task_state,
    theta,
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
    out,
):
    """The known-Jacobian AFL controller on the pose (m = n = 6): the pose measurement and
    reduction (:func:`~safl.systems.control.kernels.pose.pose_measurement`), the law (7), (9),
    then :func:`afl_after_law`; arguments as :func:`known_afl_controller` (``desired``: 19
    entries; ``ci``, ``cf``: the packed pose chain)."""
    if task_state.shape[0] > 0:
        out[2 * (iparams[I_N] + POSE_M) + 3] = STATUS_NONFINITE
        return
    x, xdot, J, q, v, d = pose_measurement(plant_state, desired, ci, cf)
    law = np.empty(2 * POSE_M + 1)
    known_jacobian_law(x, J, v, d, alpha, law)
    afl_after_law(theta, x, xdot, d, law, J, K_r, gains, iparams, fparams, bounds, fixed, min_sigma, out)


@jit
def redundant_pose_afl_controller(
    t,
    plant_state,
    desired,
    task_state,
    theta,
    K_r,
    law_params,
    gains,
    ci,
    cf,
    iparams,
    fparams,
    bounds,
    fixed,
    min_sigma,
    subtask_on,
    c_s,
    limits,
    out,
):
    """The redundant AFL controller on the pose (m = 6 < n): the pose measurement and
    reduction, the law (54), (56), (60)-(62), then :func:`afl_after_law` (the torque (58));
    arguments as :func:`redundant_afl_controller` (``desired``: 19 entries; the pose chain)."""
    n = iparams[I_N]
    if task_state.shape[0] > 0:
        out[2 * (n + POSE_M) + 3] = STATUS_NONFINITE
        return
    x, xdot, J, q, v, d = pose_measurement(plant_state, desired, ci, cf)
    law = np.empty(POSE_M + n + 1)
    redundant_law(x, J, q, v, d, law_params, subtask_on, c_s, limits, law)
    afl_after_law(theta, x, xdot, d, law, J, K_r, gains, iparams, fparams, bounds, fixed, min_sigma, out)


@jit
def known_pose_afl_euler(
    state,
    plant_state,
    desired,
    task_state,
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
    """One sample of the sampled known-Jacobian AFL controller on the pose:
    :func:`known_pose_afl_controller`, then :func:`euler_update`. Returns the status."""
    n = ci[C_N]
    ne = state.shape[0] - 3 * n - 1 - 2 * quadrature
    buf = np.empty(2 * (n + POSE_M) + 4 + ne)
    known_pose_afl_controller(
        0.0, plant_state, desired, task_state, state[:ne], K_r, alpha, gains, ci, cf, iparams, fparams, bounds,
        fixed, min_sigma, buf,
    )  # fmt: skip
    status = buf[2 * (n + POSE_M) + 3]
    if status == STATUS_OK:
        euler_update(state, buf, n, POSE_M, period, delay, quadrature, out_state)
    return status


@jit
def redundant_pose_afl_euler(
    state,
    plant_state,
    desired,
    task_state,
    K_r,
    law_params,
    gains,
    ci,
    cf,
    iparams,
    fparams,
    bounds,
    fixed,
    min_sigma,
    subtask_on,
    c_s,
    limits,
    period,
    delay,
    quadrature,
    out_state,
):
    """One sample of the sampled redundant AFL controller on the pose:
    :func:`redundant_pose_afl_controller`, then :func:`euler_update`. Returns the status."""
    n = ci[C_N]
    ne = state.shape[0] - 3 * n - 1 - 2 * quadrature
    buf = np.empty(2 * (n + POSE_M) + 4 + ne)
    redundant_pose_afl_controller(
        0.0, plant_state, desired, task_state, state[:ne], K_r, law_params, gains, ci, cf, iparams, fparams, bounds,
        fixed, min_sigma, subtask_on, c_s, limits, buf,
    )  # fmt: skip
    status = buf[2 * (n + POSE_M) + 3]
    if status == STATUS_OK:
        euler_update(state, buf, n, POSE_M, period, delay, quadrature, out_state)
    return status
