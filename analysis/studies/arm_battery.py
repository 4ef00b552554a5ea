"""The battery of arms: every fixed-base arm of ``example-robot-data`` (one arm of each
dual-arm or humanoid model) and a generated family, each from a scenario whose robot block
names only the URDF and the end-effector frame, tracking the same task (the default path:
a circle of radius ``max(5 cm, 10 % of the reach)`` about the hand at ``q0``, 0.5 rad/s, in
the world's y-z plane) for 20 s with the AFL and with PD only.

:data:`REAL_ARMS` is fixed (``example-robot-data`` as served, :data:`EXAMPLE_ROBOT_DATA_VERSION`)
so that no arm drops out silently; :func:`generated_arm` builds the family from a fixed seed
(3-7 joints, 0.3-60 kg, reach 0.3-2 m, no SRDF, straight at ``q = 0``, mixed joint axes,
with and without damping), each with a known well-conditioned pose.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: the version of example-robot-data the list below was fixed against
EXAMPLE_ROBOT_DATA_VERSION = "6.0.0"
_P = "package://example-robot-data/robots/"
#: (label, URDF, end-effector link) of every fixed-base arm of example-robot-data
REAL_ARMS = (
    ("ur3", _P + "ur_description/urdf/ur3_robot.urdf", "ee_link"),
    ("ur3-limited", _P + "ur_description/urdf/ur3_joint_limited_robot.urdf", "ee_link"),
    ("ur5", _P + "ur_description/urdf/ur5_robot.urdf", "ee_link"),
    ("ur5-limited", _P + "ur_description/urdf/ur5_joint_limited_robot.urdf", "ee_link"),
    ("ur10", _P + "ur_description/urdf/ur10_robot.urdf", "ee_link"),
    ("ur10-limited", _P + "ur_description/urdf/ur10_joint_limited_robot.urdf", "ee_link"),
    ("panda", _P + "panda_description/urdf/panda.urdf", "panda_link8"),
    ("xarm7", _P + "xarm_description/urdf/xarm7.urdf", "link7"),
    ("z1", _P + "z1_description/urdf/z1.urdf", "link06"),
    ("kinova", _P + "kinova_description/robots/kinova.urdf", "j2s6s200_end_effector"),
    ("so100", _P + "so_arm_description/urdf/so100.urdf", "gripper"),
    ("so101", _P + "so_arm_description/urdf/so101.urdf", "gripper_link"),
    ("baxter-left", _P + "baxter_description/urdf/baxter.urdf", "left_wrist"),
    ("tiago-pro-left", _P + "tiago_pro_description/robots/tiago_pro.urdf", "arm_left_7_link"),
    ("talos-left", _P + "talos_data/robots/talos_left_arm.urdf", "arm_left_7_link"),
)

#: AFL's acceptance: max_e_norm_after_10s <= this per metre of reach (and at least MIN_ERROR_M)
ERROR_PER_REACH = 2e-3
MIN_ERROR_M = 2e-3
#: and at most this fraction of PD-only's (unless PD-only is stopped by the guard)
PD_RATIO = 0.25
#: the generated family's size and seed
GENERATED_COUNT = 30
GENERATED_SEED = 29


@dataclass(frozen=True)
class GeneratedArm:
    """One generated arm: its URDF text, end-effector link, joint axes, total mass [kg],
    reach [m] and a known well-conditioned pose [rad]."""

    name: str
    urdf: str
    frame: str
    axes: tuple[str, ...]
    mass: float
    reach: float
    good_q: tuple[float, ...]
    damped: bool


_AXES = {"x": "1 0 0", "y": "0 1 0", "z": "0 0 1"}


def generated_arm(index: int, seed: int = GENERATED_SEED) -> GeneratedArm:
    """Arm ``index`` of the family: ``n`` in 3..7 revolute joints stacked along z (straight
    at ``q = 0``), axes z, y, y then random (x, y or z), link lengths summing to the reach
    (log-uniform in 0.3..2 m), rod-like links of total mass log-uniform in 0.3..60 kg, every
    other arm with joint damping, effort limits 3x the stretched arm's gravity torque,
    velocity limits 3 rad/s, limits +-(2.6..3.1) rad. The known pose: the best of a few bent
    poses (:func:`_good_pose`)."""
    rng = np.random.default_rng([seed, index])
    n = 3 + index % 5
    reach = float(np.exp(rng.uniform(np.log(0.3), np.log(2.0))))
    mass = float(np.exp(rng.uniform(np.log(0.3), np.log(60.0))))
    axes = ["z", "y", "y"] + [str(a) for a in rng.choice(["x", "y", "z"], size=n - 3)]
    w = rng.uniform(0.5, 1.5, size=n)
    w[0] *= 0.3  # a short shoulder column: the reach is the arm, not the pedestal
    lengths = reach * w / w.sum()
    masses = mass * lengths / reach
    damped = index % 2 == 1
    damping = rng.uniform(0.05, 1.0, size=n) * max(mass, 1.0) ** 0.5 if damped else np.zeros(n)
    lim = rng.uniform(2.6, 3.1, size=n)
    grav = 9.81 * np.array(
        [sum(masses[k] * (lengths[i:k].sum() + 0.5 * lengths[k]) for k in range(i, n)) for i in range(n)]
    )
    effort = 3.0 * np.maximum(grav, 0.1)
    links = [
        '  <link name="base"><inertial><mass value="1"/>'
        '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>'
    ]
    joints = []
    for i in range(n):
        L, m = lengths[i], masses[i]
        r = 0.04 * L + 0.01
        It, Ia = m * (3 * r**2 + L**2) / 12, m * r**2 / 2
        links.append(
            f'  <link name="link{i + 1}"><inertial><origin xyz="0 0 {L / 2:.6f}"/><mass value="{m:.6f}"/>'
            f'<inertia ixx="{It:.8f}" iyy="{It:.8f}" izz="{Ia:.8f}" ixy="0" ixz="0" iyz="0"/></inertial>'
            f'<visual><origin xyz="0 0 {L / 2:.6f}"/><geometry><cylinder radius="{r:.4f}" length="{L:.6f}"/></geometry>'
            "</visual></link>"
        )
        z = 0.0 if i == 0 else lengths[i - 1]
        dyn = f'<dynamics damping="{damping[i]:.6f}"/>' if damped else ""
        joints.append(
            f'  <joint name="j{i + 1}" type="revolute"><parent link="{"base" if i == 0 else f"link{i}"}"/>'
            f'<child link="link{i + 1}"/><origin xyz="0 0 {z:.6f}"/><axis xyz="{_AXES[axes[i]]}"/>'
            f'<limit lower="{-lim[i]:.4f}" upper="{lim[i]:.4f}" effort="{effort[i]:.4f}" velocity="3.0"/>{dyn}</joint>'
        )
    links.append('  <link name="tip"/>')
    joints.append(
        f'  <joint name="tip_joint" type="fixed"><parent link="link{n}"/><child link="tip"/>'
        f'<origin xyz="0 0 {lengths[-1]:.6f}"/></joint>'
    )
    text = f'<?xml version="1.0"?>\n<robot name="gen{index:02d}">\n' + "\n".join(links + joints) + "\n</robot>\n"
    return GeneratedArm(f"gen{index:02d}", text, "tip", tuple(axes), mass + 1.0, reach, _good_pose(text, axes), damped)


#: the bends tried for the known pose: (joint 2, joint 3, every later joint about y, every later
#: joint about x or z) [rad]
GOOD_BENDS = (
    (0.6, 1.2, 0.0, 0.0),
    (0.6, 0.9, 0.4, 0.0),
    (0.3, 1.0, 0.6, 0.0),
    (0.8, 0.6, 0.6, 0.0),
    (1.0, 1.2, -0.6, 0.0),
    (0.6, 1.0, 0.4, 0.8),
    (0.6, 1.0, 0.0, 1.2),
)


def _good_pose(text: str, axes) -> tuple[float, ...]:
    """The known well-conditioned pose: of :data:`GOOD_BENDS`, the one with the largest
    ``sigma_min(J)`` of the tip's position (joint 1 at 0)."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.multibody.tree import JacobianWrtVariable

    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(text, "urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base"))
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    best, pose = -1.0, None
    for a, b, c, d in GOOD_BENDS:
        q = [0.0, a, b] + [c if ax == "y" else d for ax in axes[3:]]
        plant.SetPositions(ctx, q)
        W = plant.world_frame()
        J = plant.CalcJacobianTranslationalVelocity(
            ctx, JacobianWrtVariable.kV, plant.GetFrameByName("tip"), np.zeros(3), W, W
        )
        s = float(np.linalg.svd(J, compute_uv=False)[-1])
        if s > best:
            best, pose = s, tuple(q)
    return pose


def write_generated(folder: Path, count: int = GENERATED_COUNT, seed: int = GENERATED_SEED) -> list[tuple]:
    """Writes the family's URDFs into ``folder``; ``[(label, path, frame, GeneratedArm)]``."""
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for k in range(count):
        arm = generated_arm(k, seed)
        path = folder / f"{arm.name}.urdf"
        path.write_text(arm.urdf)
        out.append((arm.name, str(path), arm.frame, arm))
    return out


def minimal_block(urdf: str, frame: str, duration_s: float = 20.0) -> str:
    """The YAML of the battery's scenario: the robot block names only the URDF and the frame."""
    return f"duration_s: {duration_s}\nlog_period_s: 0.01\nrobot:\n  urdf: {urdf}\n  end_effector_frame: {frame}\n"


def run_arm(label: str, urdf: str, frame: str, folder: Path, duration_s: float = 20.0) -> dict:
    """The battery's row of one arm: mass [kg], reach [m], q0 source, ``sigma_min/reach`` at
    q0, the form of ``K_r`` the gain rule chose (``diagonal`` or ``matrix``), AFL's and PD-only's
    ``max_e_norm_after_10s`` [m] (``None``: stopped by the guard, with the reason), AFL's
    real-time factor and the verdict."""
    from pydrake.multibody.plant import MultibodyPlant
    from safl.analysis.runs.montecarlo import run_metrics
    from safl.models.robots.urdf import arm_reach, choose_q0, load_arm, q0_candidates
    from safl.models.scenarios.io import load_scenario
    from safl.systems.control.feedback_gain import is_matrix

    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{label}.yaml"
    path.write_text(minimal_block(urdf, frame, duration_s))
    t0 = time.perf_counter()
    s = load_scenario("known-jacobian", overrides=path)
    plant = MultibodyPlant(0.0)
    arm = load_arm(plant, urdf, frame)
    plant.Finalize()
    reach = arm_reach(plant, arm)
    choice = choose_q0(plant, arm, q0_candidates(urdf, arm), s.gains.min_sigma_J, radius=s.trajectory.radius)
    mass = sum(plant.get_body(b).default_mass() for b in plant.GetBodyIndices(arm.model_instance))
    row = {
        "arm": label,
        "joints": arm.num_joints,
        "mass_kg": float(mass),
        "reach_m": reach,
        "q0_source": choice.source,
        "sigma_per_reach": choice.relative_sigma,
        "radius_m": s.trajectory.radius,
        "K_r_form": "matrix" if is_matrix(s.gains.K_r, arm.num_joints) else "diagonal",
        "load_s": time.perf_counter() - t0,
    }
    for ctrl in ("afl", "pd"):
        sc = load_scenario("known-jacobian", overrides=path)
        sc.controller = ctrl
        rec = run_metrics(sc, reuse=False)
        row[f"{ctrl}_error_m"] = rec.get("max_e_norm_after_10s") if rec["bounded"] else None
        row[f"{ctrl}_stopped"] = None if rec["bounded"] else rec["error"]
        row[f"{ctrl}_rtf"] = rec.get("realtime_factor")
    row["bound_m"] = max(MIN_ERROR_M, ERROR_PER_REACH * reach)
    afl, pd = row["afl_error_m"], row["pd_error_m"]
    row["pass"] = bool(afl is not None and afl <= row["bound_m"] and (pd is None or afl <= PD_RATIO * pd))
    return row


def format_table(rows: list[dict]) -> str:
    """The battery's markdown table."""

    def mm(v):
        return "stopped" if v is None else f"{1e3 * v:.3g}"

    lines = [
        "| arm | n | mass [kg] | reach [m] | q0 source | σ_min/reach | K_r | AFL [mm] | PD-only [mm] "
        "| bound [mm] | RTF | pass |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['arm']} | {r['joints']} | {r['mass_kg']:.3g} | {r['reach_m']:.3g} | {r['q0_source']} | "
            f"{r['sigma_per_reach']:.3g} | {r.get('K_r_form', '')} | {mm(r['afl_error_m'])} | {mm(r['pd_error_m'])} | "
            f"{1e3 * r['bound_m']:.3g} | "
            f"{r['afl_rtf'] or 0:.2f} | {'yes' if r['pass'] else 'NO'} |"
        )
    return "\n".join(lines)
