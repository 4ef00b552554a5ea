"""Figures in the style of the paper's Figs. 2-7 (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from safl.systems.fuzzy import membership  # noqa: E402


def plot_task_error(t: np.ndarray, e: np.ndarray, title: str, path: Path) -> Path:
    """Fig. 2 / Fig. 4 style: task-space tracking error components [mm] against time."""
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    labels = ["$e_1$ (x)", "$e_2$ (y)", "$e_3$"]
    for k in range(e.shape[1]):
        ax.plot(t, 1e3 * e[:, k], label=labels[k])
    ax.set_xlabel("time [s]")
    ax.set_ylabel("tracking error $e(t)$ [mm]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_torque(t: np.ndarray, tau: np.ndarray, title: str, path: Path) -> Path:
    """Fig. 3 / Fig. 5 style: joint torques [N m] against time."""
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for k in range(tau.shape[1]):
        ax.plot(t, tau[:, k], label=f"$\\tau_{k + 1}$")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("control torque $\\tau(t)$ [N m]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_membership(path: Path, p: float = 0.0, delta: float = 2.0) -> Path:
    """Fig. 7: the 1-D MF ``phi(p - Delta x)`` for ``Delta = 2, p = 0``."""
    x = np.linspace(-1.0, 1.0, 801)
    fig, ax = plt.subplots(figsize=(5.0, 3.4))
    ax.plot(x, membership(p - delta * x))
    ax.set_xlabel("input $x$")
    ax.set_ylabel(f"$\\mu = \\varphi({p:g} - {delta:g}x)$")
    ax.set_title(f"1-D membership function, $\\Delta = {delta:g}$, $p = {p:g}$")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_series(t: np.ndarray, y: np.ndarray, labels: list[str], ylabel: str, title: str, path: Path,
                reference: np.ndarray | None = None) -> Path:
    """Generic time-series figure (e.g. link-length estimates against the true lengths)."""
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for k in range(y.shape[1]):
        line, = ax.plot(t, y[:, k], label=labels[k])
        if reference is not None:
            ax.axhline(reference[k], color=line.get_color(), ls="--", lw=1, label=f"{labels[k]} true")
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
