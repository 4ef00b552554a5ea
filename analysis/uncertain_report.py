"""Outputs of the uncertain-Jacobian runs (Section V): metrics and the Fig. 6 style plot.

The true link lengths appear only here (analysis), read from the arm model, never in the
controller. The law's state ``Phi_hat_J`` is the last ``s`` entries of the controller's
estimate vector (``[compensator state; law state]``), ``s`` = number of driven joints.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from safl.analysis import plots  # noqa: F401  (selects the Agg backend)
from safl.analysis.simulation import SimulationResult


def link_length_estimates(res: SimulationResult) -> np.ndarray:
    """``Phi_hat_J(t)`` [m], shape ``(num_samples, s)``."""
    s = res.q.shape[1]
    if res.estimates.shape[1] < s:
        raise ValueError(f"estimates: expected at least {s} columns (Phi_hat_J), got {res.estimates.shape[1]}")
    return res.estimates[:, -s:]


def true_link_lengths(res: SimulationResult) -> np.ndarray:
    """The model's link lengths ``Phi_J`` [m] (from the arm model of the scenario's variant)."""
    from safl.models.robot import make_planar_arm_plant

    _, arm = make_planar_arm_plant(res.scenario.robot.variant)
    return np.asarray(arm.link_lengths, dtype=float)


def uncertain_metrics(res: SimulationResult) -> dict:
    """``link_length_estimates_final`` [m] and ``min_sigma_J_hat`` (the law's inverted
    Jacobian is ``J_hat``, so the logged ``sigma_min`` is ``sigma_min(J_hat)``) [m/rad]."""
    est = link_length_estimates(res)
    return {
        "link_length_estimates_final": [float(v) for v in est[-1]],
        "min_sigma_J_hat": float(res.sigma_min.min()),
    }


def plot_link_lengths(t: np.ndarray, est: np.ndarray, true: np.ndarray, title: str, path: Path) -> Path:
    """Fig. 6 style: ``l_hat_k(t)`` against the true ``l_k`` (top, [m]) and the drift
    ``l_hat_k(t) - l_hat_k(0)`` (bottom, [mm]; with Gamma_J = I it is millimetres)."""
    import matplotlib.pyplot as plt  # plots.py selected the Agg backend

    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(6.4, 5.2), sharex=True,
                                  gridspec_kw={"height_ratios": [2, 1]})
    for k in range(est.shape[1]):
        line, = ax.plot(t, est[:, k], label=f"$\\hat l_{k + 1}$")
        ax.axhline(true[k], color=line.get_color(), ls="--", lw=1, label=f"$l_{k + 1}$ = {true[k]:.2f} m (true)")
        ax2.plot(t, 1e3 * (est[:, k] - est[0, k]), color=line.get_color())
    ax.set_ylabel("link length [m]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("$\\hat l(t) - \\hat l(0)$ [mm]")
    ax2.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def write_uncertain_outputs(res: SimulationResult, out_dir: Path, prefix: str = "") -> dict[str, Path]:
    """Fig. 6 style: link-length estimates against the true lengths."""
    est = link_length_estimates(res)
    true = true_link_lengths(res)
    s = res.scenario
    path = plot_link_lengths(res.t, est, true, f"Estimates of link lengths, {s.name} ({s.controller})",
                             Path(out_dir) / f"{prefix}link_lengths.png")
    return {"link_lengths": path}
