"""Subtask signals of a redundant run (Appendix A): ``y_s(t)``, ``psi(q(t))``, metrics, figures.

``y_s`` and ``psi`` are recomputed from the logged joint positions with the same objective
and ``c_s`` as the controller (``safl.systems.subtasks``), so nothing extra has to be
logged; they are exact at the logged samples (one per integrator step).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from safl.analysis.metrics import TRANSIENT_S  # noqa: E402
from safl.models.robot import make_planar_arm_plant  # noqa: E402
from safl.systems.kinematics import EndEffectorKinematics  # noqa: E402
from safl.systems.subtasks import make_objective  # noqa: E402


def scenario_kinematics(scenario) -> EndEffectorKinematics:
    """A stand-alone ``EndEffectorKinematics`` of the scenario's arm."""
    plant, arm = make_planar_arm_plant(scenario.robot.variant)
    return EndEffectorKinematics(plant, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes)


def subtask_series(scenario, q: np.ndarray, kin: EndEffectorKinematics | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """``(y_s (N,), psi (N,))`` along logged joint positions ``q (N, n)`` [rad] (61)."""
    kin = scenario_kinematics(scenario) if kin is None else kin
    objective = make_objective(scenario.subtask.objective, kin)
    psi = np.array([objective.value(qk) for qk in np.asarray(q, float)])
    y_s = np.exp(-float(scenario.subtask.c_s) * psi)  # (61)
    return y_s, psi


def redundant_metrics(res, transient_s: float = TRANSIENT_S) -> dict:
    """``y_s_final``, ``y_s_max_after_10s``, ``psi_min``, ``psi_final`` of a redundant run."""
    y_s, psi = subtask_series(res.scenario, res.q)
    after = res.t >= transient_s
    return {
        "subtask_objective": res.scenario.subtask.objective,
        "k_s": float(res.scenario.subtask.k_s),
        "c_s": float(res.scenario.subtask.c_s),
        "y_s_final": float(y_s[-1]),
        "y_s_max_after_10s": float(y_s[after].max()) if np.any(after) else None,
        "psi_min": float(psi.min()),
        "psi_final": float(psi[-1]),
    }


def plot_subtask(t: np.ndarray, y_s: np.ndarray, psi: np.ndarray, title: str, path_y: Path, path_psi: Path
                 ) -> tuple[Path, Path]:
    """Two figures: ``y_s(t)`` (61) and ``psi(q(t))``."""
    for values, label, path in ((y_s, "$y_s = \\exp(-c_s\\,\\psi(q))$", path_y),
                                (psi, "$\\psi(q(t))$", path_psi)):
        fig, ax = plt.subplots(figsize=(6.4, 3.6))
        ax.plot(t, values)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(label)
        ax.set_title(title)
        ax.grid(True, alpha=0.3)
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return path_y, path_psi


def write_redundant_outputs(res, out_dir: Path, prefix: str = "") -> dict[str, Path]:
    """The ``y_s(t)`` and ``psi(q(t))`` figures of a redundant run. Returns the paths."""
    out_dir = Path(out_dir)
    y_s, psi = subtask_series(res.scenario, res.q)
    s = res.scenario.subtask
    tag = f"{res.scenario.name}: {s.objective}, k_s = {s.k_s:g}, c_s = {s.c_s:g}"
    py, pp = plot_subtask(res.t, y_s, psi, tag, out_dir / f"{prefix}subtask_y_s.png", out_dir / f"{prefix}subtask_psi.png")
    return {"subtask_y_s": py, "subtask_psi": pp}


# ----------------------------------------------------------------------------- paper-notes item 7
def gravity_torque(kin: EndEffectorKinematics, q: np.ndarray) -> np.ndarray:
    """``G(q)`` of the paper's convention (``M qdd + C qd + G + F qd = tau``) for the driven
    joints [N m]; Drake's ``CalcGravityGeneralizedForces`` is ``-G`` (drake-notes)."""
    plant = kin.plant
    ctx = plant.CreateDefaultContext()
    q_all = plant.GetPositions(ctx)
    q_all[kin.q_index] = q
    plant.SetPositions(ctx, q_all)
    return -plant.CalcGravityGeneralizedForces(ctx)[kin.v_index]


def self_motion_manifold(kin: EndEffectorKinematics, x: np.ndarray, q_start: np.ndarray, num: int = 201,
                         tol: float = 1e-12) -> np.ndarray:
    """Configurations ``(K, n)`` with task position ``x`` on the self-motion branch through
    ``q_start`` (which must reach ``x``): the first joint is swept over its nominal range
    in ``num`` steps, the others follow by Newton continuation; points leaving the joint box
    or failing to converge end the sweep in that direction."""
    lo = np.array([j.position_lower_limits()[0] for j in kin.joints])
    hi = np.array([j.position_upper_limits()[0] for j in kin.joints])
    zeros = np.zeros(kin.num_joints)
    x = np.asarray(x, float)
    grid = np.linspace(lo[0], hi[0], num)
    out = []
    for direction in (grid[grid >= q_start[0]], grid[grid < q_start[0]][::-1]):
        q = np.asarray(q_start, float).copy()
        for q1 in direction:
            q[0] = q1
            for _ in range(50):
                meas = kin.measure(np.concatenate([q, zeros]))
                dx = x - meas.x
                if np.linalg.norm(dx) < tol:
                    break
                q[1:] += np.linalg.lstsq(meas.J[:, 1:], dx, rcond=None)[0]
            if np.linalg.norm(x - kin.measure(np.concatenate([q, zeros])).x) > 1e-9 or np.any(q < lo) \
                    or np.any(q > hi):
                break
            out.append(q.copy())
    return np.array(sorted(out, key=lambda v: v[0]))
