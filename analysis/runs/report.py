"""Writing a run's outputs: the npz log (time series, scenario YAML, versions, metrics) and its figures."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from safl.analysis.runs.excitation import link_length_estimates, true_link_lengths
from safl.analysis.runs.metrics import compute_metrics, subtask_series
from safl.analysis.runs.simulation import SimulationResult
from safl.models.scenarios.io import dump_scenario

from safl.versions import versions


def save_npz(res: SimulationResult, path: Path, metrics: dict | None = None) -> Path:
    """Time series, scenario YAML, versions and metrics in one ``.npz``."""
    v = versions()
    np.savez_compressed(
        path,
        t=res.t,
        q=res.q,
        v=res.v,
        tau=res.tau,
        e=res.e,
        r=res.r,
        x=res.x,
        x_d=res.x_d,
        sigma_min=res.sigma_min,
        estimates=res.estimates,
        scenario_yaml=np.array(dump_scenario(res.scenario)),
        versions_json=np.array(json.dumps(v)),
        metrics_json=np.array(json.dumps(metrics or compute_metrics(res), allow_nan=False)),
    )
    return path


def write_run_outputs(
    res: SimulationResult, out_dir: Path, prefix: str = "", *, metrics: dict | None = None, figures: bool = True
) -> dict[str, Path]:
    """Writes the outputs of one run into ``out_dir`` and returns their paths: the npz log,
    Figs. 2/3 (or 4/5) style ``e(t)`` and ``tau(t)``, the Fig. 7 MF, and for the redundant
    law ``y_s(t)``, ``psi(q(t))``, for the uncertain law Fig. 6 (link-length estimates).
    ``figures=False`` writes the log only."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"npz": save_npz(res, out_dir / f"{prefix}log.npz", metrics)}
    if not figures:
        return paths
    from safl.analysis.views import plots  # matplotlib only when figures are written (start-up of --no-plots)

    s = res.scenario
    tag = f"{s.name} ({s.controller})"
    paths["task_error"] = plots.save(
        plots.task_error_figure(res.t, res.e, f"Task-space tracking error, {tag}"), out_dir / f"{prefix}task_error.png"
    )
    paths["torque"] = plots.save(
        plots.torque_figure(res.t, res.tau, f"Control input torque, {tag}"), out_dir / f"{prefix}torque.png"
    )
    if s.robot.task == "pose":  # position [mm] and orientation [mrad] errors (docs/pose.md)
        from safl.systems.tasks.pose import pose_error_parts

        t, e = (res.t_fine, res.e_fine) if res.e_fine is not None else (res.t, res.e)
        pos, ang = pose_error_parts(e, s.robot.characteristic_length_m)
        fig = plots.pose_error_figure(t, pos, ang, f"Pose tracking error, {tag}")
        paths["pose_error"] = plots.save(fig, out_dir / f"{prefix}pose_error.png")
    paths["membership"] = plots.save(plots.membership_figure(), out_dir / f"{prefix}membership_function.png")
    if s.law.name == "redundant":  # y_s(t), psi(q(t)) of Appendix A
        y_s, psi = subtask_series(s, res.q)
        st = s.law.subtask
        fy, fp = plots.subtask_figures(res.t, y_s, psi, f"{s.name}: {st.objective}, k_s = {st.k_s:g}, c_s = {st.c_s:g}")
        paths["subtask_y_s"] = plots.save(fy, out_dir / f"{prefix}subtask_y_s.png")
        paths["subtask_psi"] = plots.save(fp, out_dir / f"{prefix}subtask_psi.png")
    if s.law.name == "uncertain" and res.estimates.shape[1]:  # Fig. 6 (computed-torque has no estimates)
        fig = plots.link_lengths_figure(
            res.t, link_length_estimates(res), true_link_lengths(res), f"Estimates of link lengths, {tag}"
        )
        paths["link_lengths"] = plots.save(fig, out_dir / f"{prefix}link_lengths.png")
    return paths
