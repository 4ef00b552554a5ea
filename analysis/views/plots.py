"""Every figure of safl: the paper's Figs. 2-7 and the comparison figures.

Each function returns a ``matplotlib.figure.Figure`` built without ``pyplot``, so no
backend is selected at import (a notebook user's backend stays as it is; in Jupyter the
returned figure displays itself) and figures are written headless with :func:`save`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from safl.systems.control.fuzzy import membership

#: Resolution of the written PNG files [dots per inch].
DPI = 120


def save(fig: Figure, path: Path) -> Path:
    """Writes ``fig`` to ``path`` (PNG at :data:`DPI`) and returns the path."""
    fig.savefig(path, dpi=DPI)
    return Path(path)


def _axes(figsize=(6.4, 3.6), title: str = "", xlabel: str = "time [s]", ylabel: str = ""):
    fig = Figure(figsize=figsize, layout="tight")
    ax = fig.add_subplot()
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.ticklabel_format(axis="y", useOffset=False)
    return fig, ax


def task_error_figure(t: np.ndarray, e: np.ndarray, title: str) -> Figure:
    """Fig. 2 / Fig. 4: task-space tracking error components ``e(t)`` [mm] against time [s]."""
    fig, ax = _axes(title=title, ylabel="tracking error $e(t)$ [mm]")
    labels = ["$e_1$ (x)", "$e_2$ (y)", "$e_3$ (z)"]
    for k in range(e.shape[1]):
        ax.plot(t, 1e3 * e[:, k], label=labels[k] if k < 3 else f"$e_{k + 1}$")
    ax.legend()
    return fig


def pose_error_figure(t: np.ndarray, position_error: np.ndarray, orientation_error: np.ndarray, title: str) -> Figure:
    """A pose task's position error ``|e_p|`` [mm] and orientation error angle [mrad] against time [s]
    (two y axes)."""
    fig, ax = _axes(title=title, ylabel="position error $|e_p|$ [mm]")
    ax.plot(t, 1e3 * np.asarray(position_error), color="tab:blue", label="position")
    ax2 = ax.twinx()
    ax2.plot(t, 1e3 * np.asarray(orientation_error), color="tab:red", label="orientation")
    ax2.set_ylabel("orientation error [mrad]")
    lines = ax.get_lines() + ax2.get_lines()
    ax.legend(lines, [ln.get_label() for ln in lines])
    return fig


def torque_figure(t: np.ndarray, tau: np.ndarray, title: str) -> Figure:
    """Fig. 3 / Fig. 5: joint torques ``tau(t)`` [N m] against time [s]."""
    fig, ax = _axes(title=title, ylabel="control torque $\\tau(t)$ [N m]")
    for k in range(tau.shape[1]):
        ax.plot(t, tau[:, k], label=f"$\\tau_{k + 1}$")
    ax.legend()
    return fig


def membership_figure(p: float = 0.0, delta: float = 2.0, title: str | None = None) -> Figure:
    """Fig. 7: the 1-D MF ``phi(p - Delta x)`` (67) over ``x in [-1, 1]``."""
    x = np.linspace(-1.0, 1.0, 801)
    fig, ax = _axes(
        figsize=(5.0, 3.4),
        xlabel="MF input $x$ [input units]",
        ylabel=f"membership $\\mu = \\varphi({p:g} - {delta:g}x)$ [-]",
        title=title or f"1-D membership function, $\\Delta = {delta:g}$, $p = {p:g}$",
    )
    ax.plot(x, membership(p - delta * x))
    return fig


def link_lengths_figure(
    t: np.ndarray, estimates: np.ndarray, true: np.ndarray, title: str, caption: str | None = None
) -> Figure:
    """Fig. 6: link-length estimates ``l_hat_k(t)`` [m] against the true ``l_k`` (dashed, top)
    and the drift ``l_hat_k(t) - l_hat_k(0)`` [mm] (bottom). ``caption``: a paragraph set
    under the axes, wrapped to the figure's width (:func:`wrap_to_width`; the figure grows
    by its height)."""
    fig = Figure(figsize=(6.4, 5.2))
    lines = wrap_to_width(fig, caption, CAPTION_FONTSIZE) if caption else []
    caption_in = (len(lines) * 1.25 * CAPTION_FONTSIZE + 2 * CAPTION_MARGIN_PT) / 72.0 if lines else 0.0
    fig.set_size_inches(6.4, 5.2 + caption_in)
    fig.set_layout_engine("tight", rect=(0, caption_in / (5.2 + caption_in), 1, 1))
    ax, ax2 = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    for k in range(estimates.shape[1]):
        (line,) = ax.plot(t, estimates[:, k], label=f"$\\hat l_{k + 1}$")
        ax.axhline(true[k], color=line.get_color(), ls="--", lw=1, label=f"$l_{k + 1}$ = {true[k]:.2f} m (true)")
        ax2.plot(t, 1e3 * (estimates[:, k] - estimates[0, k]), color=line.get_color())
    ax.set_ylabel("link length [m]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("$\\hat l(t) - \\hat l(0)$ [mm]")
    ax2.grid(True, alpha=0.3)
    ax2.ticklabel_format(axis="y", useOffset=False)
    if lines:
        margin = CAPTION_MARGIN_PT / 72.0 / fig.get_figheight()
        fig.text(0.01, margin, "\n".join(lines), fontsize=CAPTION_FONTSIZE, va="bottom", ha="left", linespacing=1.25)
    return fig


#: font size [pt] of a caption set under a figure's axes
CAPTION_FONTSIZE = 7.0
#: margin [pt] above and below such a caption
CAPTION_MARGIN_PT = 4.0


def wrap_to_width(fig: Figure, text: str, fontsize: float, width_fraction: float = 0.95) -> list[str]:
    """``text`` (one paragraph; its line breaks are spaces) broken into lines at word
    boundaries, each at most ``width_fraction`` of ``fig``'s width when drawn at
    ``fontsize`` [pt] (measured with the Agg renderer at the PNG resolution :data:`DPI`,
    not estimated per character; the margin covers font hinting at other resolutions)."""
    from matplotlib.backends.backend_agg import RendererAgg
    from matplotlib.font_manager import FontProperties

    renderer = RendererAgg(int(fig.get_figwidth() * DPI), 100, DPI)
    prop = FontProperties(size=fontsize)
    limit = width_fraction * fig.get_figwidth() * DPI

    def width(s: str) -> float:
        return renderer.get_text_width_height_descent(s, prop, ismath=False)[0]

    lines: list[str] = []
    for word in text.split():
        if lines and width(f"{lines[-1]} {word}") <= limit:
            lines[-1] = f"{lines[-1]} {word}"
        else:
            lines.append(word)
    return lines


def subtask_figures(t: np.ndarray, y_s: np.ndarray, psi: np.ndarray, title: str) -> tuple[Figure, Figure]:
    """Appendix A: the subtask function ``y_s(t)`` (61) and the objective ``psi(q(t))`` [-]."""
    figs = []
    for values, label in ((y_s, "$y_s = \\exp(-c_s\\,\\psi(q))$ [-]"), (psi, "$\\psi(q(t))$ [-]")):
        fig, ax = _axes(title=title, ylabel=label)
        ax.plot(t, values)
        figs.append(fig)
    return figs[0], figs[1]


def error_norm_comparison_figure(
    curves: list[tuple[str, np.ndarray, np.ndarray]], title: str, floor_m: float = 1e-10
) -> Figure:
    """``|e(t)|`` [mm] of several runs on a log axis; ``curves`` = ``[(label, t, e_norm)]``.
    Values below ``floor_m`` (e.g. the exact zero at ``t = 0``) are not drawn, so the axis
    spans the data rather than round-off."""
    fig, ax = _axes(figsize=(7.0, 4.0), title=title, ylabel="tracking error norm $\\|e(t)\\|$ [mm]")
    for k, (label, t, e_norm) in enumerate(curves):
        y = np.where(e_norm >= floor_m, 1e3 * e_norm, np.nan)
        ax.semilogy(t, y, label=label, lw=1.2 if k == 0 else 0.9)
    ax.grid(True, which="both", alpha=0.3)
    if curves:
        ax.legend(fontsize=7, loc="best")
    return fig


def time_series_figure(
    t: np.ndarray, y: np.ndarray, labels: list[str], ylabel: str, title: str, reference: np.ndarray | None = None
) -> Figure:
    """Generic time-series figure; ``reference`` draws one dashed level per column."""
    fig, ax = _axes(title=title, ylabel=ylabel)
    for k in range(y.shape[1]):
        (line,) = ax.plot(t, y[:, k], label=labels[k])
        if reference is not None:
            ax.axhline(reference[k], color=line.get_color(), ls="--", lw=1, label=f"{labels[k]} (reference)")
    ax.legend()
    return fig
