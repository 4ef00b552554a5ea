"""``safl arm --urdf FILE --frame LINK``: what safl derives for a user's arm, and a short run.

:func:`arm_report` loads the arm from a scenario whose robot block names only the URDF and
the end-effector frame (the default path: a circle at the hand sized to the reach, the law
that fits, the 1 kHz discrete loop, the gains of :mod:`safl.models.robots.gain_rules`) and
returns the joints and their limits, the masses, the reach, ``q0`` with its source and
``sigma_min(J(q0))``, the gains with their stability margins, the predicted sag before
learning, then runs the AFL and PD only on that path and gives the battery's verdict
(:mod:`safl.analysis.studies.arm_battery`). :func:`format_arm_report` prints it on one screen.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np


def arm_report(urdf: str, frame: str, duration_s: float = 12.0, run: bool = True) -> dict:
    """The report of the arm ``urdf`` with task link ``frame`` (module docstring).

    Raises:
        ConfigError: one line naming the field (the file, the frame, a physically invalid link).
    """
    from pydrake.multibody.plant import MultibodyPlant
    from safl.analysis.runs.montecarlo import run_metrics
    from safl.analysis.studies.arm_battery import ERROR_PER_REACH, MIN_ERROR_M, PD_RATIO, minimal_block
    from safl.models.robots.gain_rules import derive_gains
    from safl.models.robots.registry import robot_names, unregister_robot
    from safl.models.robots.urdf import arm_reach, check_given_q0, load_arm, q0_candidates
    from safl.models.scenarios.io import load_scenario
    from safl.systems.control.feedback_gain import gain_diagonal, is_matrix

    before = set(robot_names())
    folder = Path(tempfile.mkdtemp(prefix="safl-arm-"))
    path = folder / "arm.yaml"
    path.write_text(minimal_block(urdf, frame, duration_s))
    try:
        s = load_scenario("known-jacobian", overrides=path)
        plant = MultibodyPlant(0.0)
        arm = load_arm(plant, urdf, frame)
        plant.Finalize()
        q0 = np.asarray(s.robot.q0)
        choice = check_given_q0(plant, arm, q0)
        source = next((src for q, src in q0_candidates(urdf, arm) if np.allclose(q, q0)), None)
        gains = derive_gains(plant, arm, q0, period_s=s.sim_to_real.period_s)
        reach = arm_reach(plant, arm)
        bodies = [plant.get_body(b) for b in plant.GetBodyIndices(arm.model_instance)]
        report = {
            "urdf": str(urdf),
            "frame": frame,
            "joints": [
                {
                    "name": j.name(),
                    "type": j.type_name(),
                    "lower": float(lo),
                    "upper": float(hi),
                    "effort": float(eff),
                    "velocity": float(j.velocity_upper_limits()[0]),
                    "damping": float(j.default_damping()),
                }
                for j, lo, hi, eff in zip(arm.joints, arm.q_lower, arm.q_upper, arm.effort_limits)
            ],
            "mass_kg": float(sum(b.default_mass() for b in bodies)),
            "links": len(bodies),
            "reach_m": reach,
            "law": s.law.name,
            "q0": [float(v) for v in q0],
            "q0_source": source or "the search inside the joint limits",
            "sigma_min": choice.sigma_min,
            "sigma_per_reach": choice.relative_sigma,
            "trajectory": {"kind": s.trajectory.kind, "radius_m": s.trajectory.radius, "center": s.trajectory.center},
            "time_step_s": s.robot.time_step,
            "period_s": s.sim_to_real.period_s,
            "K_r": list(s.gains.K_r),
            "K_r_diagonal": [float(v) for v in gain_diagonal(s.gains.K_r, arm.num_joints)],
            "K_r_form": "matrix" if is_matrix(s.gains.K_r, arm.num_joints) else "diagonal",
            "damping_ratio": gains["damping_ratio"],
            "damping_ratio_diagonal": gains["damping_ratio_diagonal"],
            "sag_rad_diagonal": gains["sag_rad_diagonal"],
            "coupled_margin": gains["coupled_margin"],
            "effort_velocity": gains["effort_velocity"],
            "alpha": list(s.gains.alpha),
            "Gamma_w": s.gains.Gamma_w,
            "stability_margin": gains["stability_margin"],
            "effort_cap": gains["effort_cap"],
            "g_q0": gains["g_q0"],
            "sag_rad": gains["sag_rad"],
            "sag_m": gains["sag_m"],
        }
        bound = max(MIN_ERROR_M, ERROR_PER_REACH * reach)
        report["bound_m"] = bound
        if run:
            for ctrl in ("afl", "pd"):
                sc = load_scenario("known-jacobian", overrides=path)
                sc.controller = ctrl
                rec = run_metrics(sc, reuse=False)
                report[ctrl] = {
                    "bounded": rec["bounded"],
                    "max_e_norm_after_10s": rec.get("max_e_norm_after_10s"),
                    "rms_e_after_transient": rec.get("rms_e_after_transient"),
                    "max_tau_abs": rec.get("max_tau_abs"),
                    "realtime_factor": rec.get("realtime_factor"),
                    "stopped": None if rec["bounded"] else rec["error"],
                }
            afl, pd = report["afl"], report["pd"]
            e = afl["max_e_norm_after_10s"]
            ok = afl["bounded"] and e is not None and e <= bound
            ok = ok and (
                not pd["bounded"] or pd["max_e_norm_after_10s"] is None or e <= PD_RATIO * pd["max_e_norm_after_10s"]
            )
            report["verdict"] = "tracks" if ok else "does not track"
        return report
    finally:
        for name in set(robot_names()) - before:
            unregister_robot(name)


def format_arm_report(r: dict) -> str:
    """The report on one screen."""
    from safl.models.robots.gain_rules import GainRule

    rule = GainRule()

    def deg(v):
        return "inf" if not np.isfinite(v) else f"{v:.3g}"

    lines = [
        f"arm: {r['urdf']} -> {r['frame']}: {len(r['joints'])} driven joints, {r['links']} links, "
        f"{r['mass_kg']:.3g} kg, reach {r['reach_m']:.3g} m, law {r['law']}"
    ]
    lines.append("  joint                type       lower    upper   effort  vel  damping  K_r,ii  margin  sag[rad]")
    full = r["K_r_form"] == "matrix"  # the one-joint margin does not apply: the coupled margin below does
    for j, k, mg, sag in zip(r["joints"], r["K_r_diagonal"], r["stability_margin"], r["sag_rad"]):
        margin = f"{'-':>7}" if full else f"{mg:>7.3g}"
        lines.append(
            f"  {j['name'][:20]:<20} {j['type'][:9]:<9} {deg(j['lower']):>7} {deg(j['upper']):>8} "
            f"{deg(j['effort']):>7} {deg(j['velocity']):>5} {j['damping']:>7.3g} {k:>8.4g} {margin} {sag:>8.3g}"
        )
    lines.append(
        f"q0 ({r['q0_source']}): [{', '.join(f'{v:.3f}' for v in r['q0'])}] rad; "
        f"sigma_min(J) = {r['sigma_min']:.3g} m/rad ({r['sigma_per_reach']:.3g} of the reach per rad)"
    )
    lines.append(
        f"gains: alpha = {r['alpha'][0]:g} 1/s, Gamma_w = {r['Gamma_w']:.4g}; margin = the delayed sampled-stability "
        f"limit of one joint over K_r,ii; predicted sag before learning: {1e3 * r['sag_m']:.3g} mm"
    )
    form = (
        f"the full matrix omega M(q0) ({len(r['K_r'])} entries in --json; margin: the coupled one): the "
        f"diagonal's PD damping ratio {r['damping_ratio_diagonal']:.2g} (the rule's minimum "
        f"{rule.min_damping_ratio:g}) or its largest joint sag {r['sag_rad_diagonal']:.2g} rad (maximum "
        f"{rule.sag_excess * rule.sag_rad:g}) missed the rule"
        if r["K_r_form"] == "matrix"
        else "diagonal"
    )
    lines.append(
        f"K_r: {form}; PD damping ratio {r['damping_ratio']:.2g}, coupled gain margin {r['coupled_margin']:.3g}, "
        f"feedback at an effort limit from |r_j| = {deg(r['effort_velocity'])} rad/s"
    )
    lines.append(
        f"path: {r['trajectory']['kind']} of radius {1e3 * r['trajectory']['radius_m']:.3g} mm about the hand at q0; "
        f"plant step {r['time_step_s']:g} s, controller period {r['period_s']:g} s"
    )
    for ctrl, label in (("afl", "AFL"), ("pd", "PD only")):
        if ctrl not in r:
            continue
        c = r[ctrl]
        if not c["bounded"]:
            lines.append(f"{label}: stopped: {c['stopped']}")
        else:
            lines.append(
                f"{label}: max |e| after 10 s {1e3 * (c['max_e_norm_after_10s'] or 0):.3g} mm, max |tau| "
                f"{c['max_tau_abs']:.3g} N m, {c['realtime_factor']:.2f}x real time"
            )
    if "verdict" in r:
        lines.append(f"verdict: {r['verdict']} (AFL <= {1e3 * r['bound_m']:.3g} mm and <= 1/4 of PD only's)")
    return "\n".join(lines)
