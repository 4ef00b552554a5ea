"""Writing a run's outputs: the npz log (with config and versions) and its figures."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from safl.analysis import plots
from safl.analysis.metrics import compute_metrics
from safl.models.scenario import dump_scenario
from safl.versions import versions
from safl.analysis.simulation import SimulationResult


def save_npz(res: SimulationResult, path: Path, metrics: dict | None = None) -> Path:
    """Time series, scenario YAML, versions and metrics in one ``.npz``."""
    v = versions()
    np.savez_compressed(
        path, t=res.t, q=res.q, v=res.v, tau=res.tau, e=res.e, r=res.r, x=res.x, x_d=res.x_d,
        sigma_min=res.sigma_min, estimates=res.estimates,
        scenario_yaml=np.array(dump_scenario(res.scenario)),
        versions_json=np.array(json.dumps(v)),
        metrics_json=np.array(json.dumps(metrics or compute_metrics(res))),
    )
    return path


def write_run_outputs(res: SimulationResult, out_dir: Path, prefix: str = "") -> dict[str, Path]:
    """npz + Figs. 2/3 (or 4/5) style e(t), tau(t) + Fig. 7 MF. Returns the paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    s = res.scenario
    tag = f"{s.name} ({s.controller})"
    paths = {
        "npz": save_npz(res, out_dir / f"{prefix}log.npz"),
        "task_error": plots.plot_task_error(res.t, res.e, f"Task-space tracking error, {tag}",
                                            out_dir / f"{prefix}task_error.png"),
        "torque": plots.plot_torque(res.t, res.tau, f"Control input torque, {tag}", out_dir / f"{prefix}torque.png"),
        "membership": plots.plot_membership(out_dir / f"{prefix}membership_function.png"),
    }
    if s.law == "redundant":  # y_s(t), psi(q(t)) of Appendix A
        from safl.analysis.redundant_outputs import write_redundant_outputs
        paths.update(write_redundant_outputs(res, out_dir, prefix))
    if s.law == "uncertain" and res.estimates.shape[1]:  # Fig. 6 (computed-torque has no estimates)
        from safl.analysis.uncertain_report import write_uncertain_outputs
        paths.update(write_uncertain_outputs(res, out_dir, prefix))
    return paths
