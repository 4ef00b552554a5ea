"""Draws the figures of docs/: the data flow from a scenario YAML to the metrics.

``python docs/make_figures.py`` rewrites ``docs/data_flow.svg``; ``tests/test_docs.py``
redraws it and compares its labels with the committed file, so the figure cannot drift
from this script. The SVG keeps its text as text (``svg.fonttype = none``) and carries
no date, so a redraw with the same matplotlib gives the same bytes.
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib
from matplotlib.figure import Figure
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch

#: where the figure is committed
DATA_FLOW_SVG = Path(__file__).resolve().parent / "data_flow.svg"

#: boxes of the data flow: key -> (x, y, width, height, title, body, colour), in the axes' units (11 x 10)
BOXES = {
    "yaml": (0.2, 8.2, 2.8, 1.3, "models/scenarios/NAME.yaml", "frozen scenario (+ --config FILE)", "#e8eef7"),
    "load": (
        3.8,
        8.2,
        3.4,
        1.3,
        "load_scenario / validate_scenario",
        "models/scenarios/io.py, models/scenarios/validation.py\ntyped Scenario (models/scenarios/schema.py)",
        "#e8eef7",
    ),
    "build": (7.9, 8.2, 2.9, 1.3, "build_closed_loop", "models/assembly/closed_loop.py", "#eef7e8"),
    "plant": (
        0.2,
        5.0,
        2.6,
        2.2,
        "MultibodyPlant",
        "models/robots/registry.py: add_robot\n(+ faults: PlantFaults)\nstate [q; v]",
        "#fdf3e3",
    ),
    "traj": (
        0.2,
        2.8,
        2.6,
        1.6,
        "trajectory source",
        "systems/tasks/trajectories.py\nmake_trajectory:\n[x_d; xdot_d; xddot_d]",
        "#fdf3e3",
    ),
    "ctrl": (
        4.0,
        3.3,
        3.2,
        3.9,
        "TaskSpaceController",
        "systems/control/controller.py\n\nlaw (LAWS):\ne, r, J_e, law state\n\ncompensator (CONTROLLERS):\n"
        "u, compensator state\n\ntau = J_e^T e + K_r r + u  (15)\nstate [compensator; law]",
        "#eef7e8",
    ),
    "sim": (
        7.9,
        5.2,
        2.9,
        2.0,
        "simulate",
        "Drake Simulator (SimulatorConfig)\ndivergence guard (monitor)\nloggers, quadrature",
        "#eef7e8",
    ),
    "result": (
        7.9,
        2.6,
        2.9,
        1.8,
        "SimulationResult",
        "t, q, v, tau, e, r, estimates\nint_e2, int_tau2\ne on a 10 ms grid",
        "#f3e8f7",
    ),
    "metrics": (4.2, 0.3, 2.8, 1.5, "compute_metrics", "analysis/runs/metrics.py\nthe one metrics path", "#f3e8f7"),
    "out": (7.9, 0.3, 2.9, 1.5, "metrics.json, log.npz, figures", "safl simulate / reproduce /\nmontecarlo", "#f3e8f7"),
    "checks": (
        0.2,
        0.3,
        3.2,
        1.5,
        "check-lyapunov",
        "analysis/bounds/lyapunov.py, analysis/bounds/uub.py\n(from a kept diagram)",
        "#f3e8f7",
    ),
}

#: arrows: (start, end, label), points in the axes' units
ARROWS = (
    ((3.0, 8.85), (3.8, 8.85), "YAML"),
    ((7.2, 8.85), (7.9, 8.85), "Scenario"),
    ((8.2, 8.2), (1.5, 7.2), "robot, faults"),
    ((8.7, 8.2), (5.6, 7.2), "make_task_space_controller"),
    ((9.35, 8.2), (9.35, 7.2), "diagram"),
    ((2.8, 6.6), (4.0, 6.6), "estimated_state"),
    ((4.0, 5.5), (2.8, 5.5), "actuation"),
    ((2.8, 3.6), (4.0, 3.6), "desired_trajectory"),
    ((9.35, 5.2), (9.35, 4.4), "logs"),
    ((7.9, 2.8), (5.6, 1.8), ""),
    ((7.0, 1.05), (7.9, 1.05), ""),
    ((7.9, 3.2), (1.8, 1.8), ""),
)


def draw_data_flow(path: Path | str = DATA_FLOW_SVG) -> Path:
    """Draws the data-flow figure (:data:`BOXES`, :data:`ARROWS`) into ``path`` (SVG, or a PNG
    preview for another suffix); returns ``path``."""
    path = Path(path)
    with matplotlib.rc_context({"svg.fonttype": "none", "svg.hashsalt": "safl-docs", "font.family": "DejaVu Sans"}):
        fig = Figure(figsize=(11, 7.5))
        ax = fig.add_axes((0, 0, 1, 1))
        ax.set_xlim(0, 11)
        ax.set_ylim(0, 10)
        ax.axis("off")
        for key, (x, y, w, h, title, body, colour) in BOXES.items():
            ax.add_patch(
                FancyBboxPatch(
                    (x, y), w, h, boxstyle="round,pad=0.05", fc=colour, ec="#333333", lw=1.0, gid=f"box-{key}"
                )
            )
            ax.text(x + w / 2, y + h - 0.25, title, ha="center", va="top", fontsize=9.5, weight="bold")
            ax.text(x + w / 2, y + h - 0.6, body, ha="center", va="top", fontsize=7.5, linespacing=1.35)
        for p, q, label in ARROWS:
            ax.add_patch(FancyArrowPatch(p, q, arrowstyle="-|>", mutation_scale=12, lw=1.1, color="#333333"))
            if label:
                ax.text(
                    (p[0] + q[0]) / 2,
                    (p[1] + q[1]) / 2 + 0.08,
                    label,
                    ha="center",
                    va="bottom",
                    fontsize=7,
                    style="italic",
                    color="#1a4d80",
                )
        if path.suffix == ".svg":
            fig.savefig(path, format="svg", metadata={"Date": None})
        else:  # a PNG preview
            fig.savefig(path, dpi=80)
    return path


def main(argv: list[str] | None = None) -> int:
    """Redraws every figure of docs/ (today: the data flow)."""
    print(f"wrote {draw_data_flow()}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
