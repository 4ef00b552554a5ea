"""Excitation of the kinematic parameters and convergence of the link-length estimates (Section V).

The uncertain-Jacobian law adapts ``Phi_hat_J`` with ``Phi_hat_J_dot = -Gamma_J W_J^T e`` (43).
Whether the estimates converge to the true link lengths is a question of excitation:

With ``r ~ 0`` (the inner loop settled), (40) gives ``edot = -alpha e + W_J Phi_tilde_J`` with
``Phi_tilde_J = Phi_hat_J - Phi_J`` (from (37): ``J_hat qdot = xdot_d + alpha e``, so
``edot = xdot_d - J qdot = -alpha e + (J_hat - J) qdot``, and ``(J_hat - J) qdot = W_J
Phi_tilde_J`` by (39)). When ``W_J`` changes slowly against ``alpha`` the error follows
``e ~ alpha^{-1} W_J Phi_tilde_J`` and (43) becomes

.. math::  \\dot{\\tilde\\Phi}_J \\approx -\\Gamma_J W_J^T \\alpha^{-1} W_J \\tilde\\Phi_J ,

a linear time-varying contraction whose total exponent over ``[0, T]`` is at least
``min(Gamma_J) lambda_min(int_0^T W_J^T W_J dt) / max(alpha)``. So the excitation measure of a
run is

.. math::  \\lambda_{\\min}\\Big(\\int_0^T W_J^T(q, \\dot q) W_J(q, \\dot q)\\, dt\\Big)
           \\quad [\\mathrm{rad}^2/\\mathrm{s}],

and :func:`predicted_convergence_exponent` is the exponent above. (It is a first-order,
quasi-static estimate: the inner loop's lag, the projection and the dynamic
approximation error of the compensator are left out; measured runs converge somewhat slower.)

For the 2-DOF arm ``W_J^T W_J = [[w_1^2, w_1 w_2 cos q_2], [w_1 w_2 cos q_2, w_2^2]]`` with the
absolute link rates ``w_1 = qdot_1``, ``w_2 = qdot_1 + qdot_2``: every instant with both rates
non-zero away from the stretched/folded arm excites both directions; what the slow paper
trajectory (50) lacks is magnitude (its joint rates are a few hundredths of a rad/s, so
``lambda_min ~ 0.05 rad^2/s`` over 60 s against ``~3.7`` on the ``uncertain-jacobian-pe`` circle).

The integral is taken with the trapezoid rule over the logged integrator steps (``W_J``
from the logged ``q, qdot`` with :meth:`safl.systems.control.uncertain.PlanarChain.regressor`). The
log holds the integrator's own steps (error-controlled), and on both committed scenarios the
trapezoid agrees with a dense evaluation (10 ms grid, cubic Hermite ``q`` and its derivative)
to better than 0.1 %, so no extra state in the diagram is needed.

:func:`desired_path_gramian` computes the same integral *before* any run, along the desired
trajectory (inverse kinematics of the nominal arm on the elbow branch of ``q(0)``): it is
the number the scenario's ``Gamma_J`` was chosen from.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
from safl.analysis.runs.simulation import SimulationResult
from safl.models.robots.model import PlanarArmModel
from safl.models.robots.registry import make_robot_plant
from safl.systems.control.uncertain import planar_chain_from_plant
from safl.systems.tasks.serial_chain import serial_chain_from_plant, true_offset_parameters

#: Keys this module adds to the metrics of an uncertain-Jacobian run.
METRIC_KEYS = ("excitation_lambda_min", "excitation_eigs", "link_length_error_final", "predicted_convergence_exponent")


@lru_cache(maxsize=8)
def _chain_and_lengths(variant: str):
    """The chain model of the uncertain law for ``variant`` (the planar chain for the planar
    arms, the general serial chain with one length per link otherwise, as
    :func:`safl.systems.control.uncertain.make_uncertain_law` builds it) and the model's true
    ``Phi_J`` (analysis only: the controller never sees it)."""
    plant, arm = make_robot_plant(variant)
    if isinstance(arm, PlanarArmModel):
        chain = planar_chain_from_plant(plant, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes)
        return chain, np.asarray(arm.link_lengths, dtype=float)
    chain = serial_chain_from_plant(
        plant, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes, parameterization="lengths"
    )
    true = true_offset_parameters(plant, arm.joints, arm.end_effector_frame, arm.p_EP, parameterization="lengths")
    return chain, np.asarray(true, dtype=float)


def true_link_lengths(res: SimulationResult) -> np.ndarray:
    """The model's link lengths ``Phi_J`` [m], shape ``(s,)`` (read from the arm model)."""
    return _chain_and_lengths(res.scenario.robot.variant)[1].copy()


def regressor_series(res: SimulationResult) -> np.ndarray:
    """``W_J(q, qdot)`` (36) at every logged step, shape ``(num_samples, 2, s)`` [rad/s]."""
    chain, _ = _chain_and_lengths(res.scenario.robot.variant)
    if res.q.shape[1] != chain.num_links:
        raise ValueError(
            f"res.q: expected {chain.num_links} joint columns for variant "
            f"{res.scenario.robot.variant!r}, got {res.q.shape[1]}"
        )
    return np.stack([chain.regressor(q, v) for q, v in zip(res.q, res.v)])


def gramian(t: np.ndarray, W: np.ndarray) -> np.ndarray:
    """``int W^T W dt`` by the trapezoid rule over the samples ``t`` (``(N,)``, increasing) of
    ``W`` (``(N, m, s)``); shape ``(s, s)``."""
    t = np.asarray(t, dtype=float)
    W = np.asarray(W, dtype=float)
    if W.ndim != 3 or W.shape[0] != t.shape[0]:
        raise ValueError(f"W: expected shape (len(t), m, s) = ({t.shape[0]}, m, s), got {W.shape}")
    if t.shape[0] < 2:
        raise ValueError(f"t: need at least 2 samples to integrate, got {t.shape[0]}")
    if np.any(np.diff(t) < 0):
        raise ValueError("t: sample times must be non-decreasing")
    G = np.einsum("nik,nil->nkl", W, W)
    return np.einsum("n,nkl->kl", np.diff(t), 0.5 * (G[1:] + G[:-1]))


def excitation_gramian(res: SimulationResult) -> np.ndarray:
    """``int_0^T W_J^T W_J dt`` over the run [rad^2/s], shape ``(s, s)``."""
    return gramian(res.t, regressor_series(res))


def excitation_measure(res: SimulationResult) -> float:
    """``lambda_min(int_0^T W_J^T W_J dt)`` over the run [rad^2/s]."""
    return float(np.linalg.eigvalsh(excitation_gramian(res))[0])


def link_length_estimates(res: SimulationResult) -> np.ndarray:
    """``Phi_hat_J(t)`` [m], shape ``(num_samples, s)``: the last ``s`` columns of the
    controller's estimate vector (``[compensator state; law state]``)."""
    if res.scenario.law.name != "uncertain":
        raise ValueError(f"res: link-length estimates exist only for law 'uncertain', got {res.scenario.law.name!r}")
    s = res.q.shape[1]
    if res.estimates.shape[1] < s:
        raise ValueError(f"res.estimates: expected at least {s} columns (Phi_hat_J), got {res.estimates.shape[1]}")
    return res.estimates[:, -s:]


def link_length_error_final(res: SimulationResult) -> float:
    """``max_k |l_hat_k(T) - l_k| / l_k`` (dimensionless) at the end of the run."""
    true = true_link_lengths(res)
    est = link_length_estimates(res)[-1]
    return float(np.max(np.abs(est - true) / true))


def predicted_convergence_exponent(gamma_J, alpha, G: np.ndarray) -> float:
    """``min(Gamma_J) lambda_min(G) / max(alpha)``: the quasi-static contraction exponent of
    ``Phi_tilde_J`` over a run with gramian ``G`` (module docstring); the estimates' error
    shrinks by about ``exp(-exponent)``."""
    gamma_J = np.asarray(gamma_J, dtype=float)
    alpha = np.asarray(alpha, dtype=float)
    if gamma_J.size == 0 or np.any(gamma_J < 0):
        raise ValueError(f"gamma_J: expected non-negative diagonal entries, got {gamma_J}")
    if alpha.size == 0 or np.any(alpha <= 0):
        raise ValueError(f"alpha: expected positive diagonal entries, got {alpha}")
    return float(gamma_J.min() * np.linalg.eigvalsh(G)[0] / alpha.max())


def desired_path_gramian(scenario, dt: float = 0.01) -> np.ndarray:
    """``int_0^T W_J^T W_J dt`` along the *desired* trajectory of ``scenario`` (no simulation),
    shape ``(2, 2)`` [rad^2/s]. The arm follows ``x_d`` exactly on the elbow branch of
    ``robot.q0``; ``W_J`` has columns ``[-sin theta_k, cos theta_k]^T omega_k`` (36) with the
    absolute link angles from 2-link inverse kinematics and ``omega = A^{-1} xdot_d``,
    ``A = [l_1 t_1, l_2 t_2]``, ``t_k = [-sin theta_k, cos theta_k]``.

    Raises:
        ValueError: not a 2-link chain, ``dt`` not > 0, or a point of the path the arm cannot
            reach (or reaches only stretched/folded).
    """
    from safl.systems.tasks.trajectories import make_trajectory

    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt: must be > 0 s, got {dt}")
    chain, lengths = _chain_and_lengths(scenario.robot.variant)
    if chain.num_links != 2:
        raise ValueError(
            f"desired_path_gramian: needs a 2-link chain, variant {scenario.robot.variant!r} has {chain.num_links}"
        )
    l1, l2 = lengths
    th0 = chain.angles(np.asarray(scenario.robot.q0, dtype=float))
    branch = 1.0 if np.sin(th0[1] - th0[0]) >= 0 else -1.0
    traj = make_trajectory(scenario.trajectory)
    t = np.arange(0.0, scenario.duration_s + 0.5 * dt, dt)
    W = np.empty((t.size, 2, 2))
    for i, ti in enumerate(t):
        x_d, xdot_d, _ = traj.evaluate(ti)
        d = x_d - chain.base
        c = (d @ d - l1**2 - l2**2) / (2 * l1 * l2)
        if not abs(c) < 1.0:
            raise ValueError(
                f"trajectory: x_d({ti:.3g} s) = {np.round(x_d, 4).tolist()} m is outside the reachable "
                f"annulus (or on its edge) of the arm with links {lengths.tolist()} m"
            )
        phi = branch * np.arccos(c)
        th1 = np.arctan2(d[1], d[0]) - np.arctan2(l2 * np.sin(phi), l1 + l2 * np.cos(phi))
        th = np.array([th1, th1 + phi])
        T = np.vstack([-np.sin(th), np.cos(th)])  # t_k as columns
        omega = np.linalg.solve(T * lengths, xdot_d)
        W[i] = T * omega  # (36)
    return gramian(t, W)


def excitation_metrics(res: SimulationResult) -> dict:
    """The excitation and convergence figures of an uncertain-Jacobian run, for its JSON:

    - ``excitation_lambda_min``: ``lambda_min(int W_J^T W_J dt)`` [rad^2/s];
    - ``excitation_eigs``: both eigenvalues [rad^2/s];
    - ``link_length_error_final``: ``max_k |l_hat_k(T) - l_k| / l_k`` (``None`` when the
      controller has no link-length state, e.g. computed torque);
    - ``predicted_convergence_exponent``: ``min(Gamma_J) lambda_min / max(alpha)`` (``None``
      without link-length state).
    """
    if res.scenario.law.name != "uncertain":
        raise ValueError(f"res: excitation metrics are for law 'uncertain', got {res.scenario.law.name!r}")
    if len(res.t) < 2:  # e.g. a run interrupted at its first step: nothing to integrate
        return {key: None for key in METRIC_KEYS}
    G = excitation_gramian(res)
    eig = np.linalg.eigvalsh(G)
    has_state = res.estimates.shape[1] >= res.q.shape[1]
    return {
        "excitation_lambda_min": float(eig[0]),
        "excitation_eigs": [float(v) for v in eig],
        "link_length_error_final": link_length_error_final(res) if has_state else None,
        "predicted_convergence_exponent": (
            predicted_convergence_exponent(res.scenario.law.kinematic_adaptation.Gamma_J, res.scenario.gains.alpha, G)
            if has_state
            else None
        ),
    }


def fig6_caption(res: SimulationResult) -> str:
    """One-paragraph caption of Fig. 6 for ``res``, with the measured excitation and outcome."""
    m = excitation_metrics(res)
    s = res.scenario
    est = link_length_estimates(res)[-1]
    true = true_link_lengths(res)
    err = m["link_length_error_final"]
    outcome = (
        "the estimates converge to the true lengths" if err < 0.05 else "the estimates do not converge within the run"
    )
    tr = s.trajectory
    path = (
        "the paper's trajectory (50)"
        if tr.kind == "paper"
        else f"a circle of radius {tr.radius:g} m about ({tr.center[0]:g}, {tr.center[1]:g}) m at {tr.rate:g} rad/s"
    )
    return (
        f"Fig. 6 ({s.name}, {s.controller}, seed {s.seed}): link-length estimates l_hat_k(t) (solid) against "
        f"the true lengths (dashed) over {res.t[-1]:g} s of {path}, "
        f"Gamma_J = diag{tuple(s.law.kinematic_adaptation.Gamma_J)}. "
        f"Measured excitation lambda_min(int W_J^T W_J dt) = {m['excitation_lambda_min']:.3g} rad^2/s, "
        f"predicted contraction exponent min(Gamma_J) lambda_min / max(alpha) = "
        f"{m['predicted_convergence_exponent']:.3g}; at the end l_hat = ({', '.join(f'{v:.4f}' for v in est)}) m "
        f"against ({', '.join(f'{v:.2f}' for v in true)}) m, link_length_error_final = {err:.3g}: {outcome}."
    )


def plot_fig6(res: SimulationResult, path: str | Path) -> tuple[Path, str]:
    """Draws Fig. 6 (``l_hat_k(t)`` and the true ``l_k``) for ``res`` into ``path`` (PNG);
    returns ``(path, caption)`` (the caption, with the measured excitation and outcome, is
    also written under the axes)."""
    from safl.analysis.views import plots  # matplotlib only when a figure is drawn

    caption = fig6_caption(res)
    fig = plots.link_lengths_figure(
        res.t,
        link_length_estimates(res),
        true_link_lengths(res),
        f"Estimates of link lengths, {res.scenario.name}",
        caption=caption,
    )
    return plots.save(fig, Path(path)), caption
