"""Issue 4: the frozen ``redundant`` scenario with its subtask (k_s from the YAML) and with
``k_s = 0``, plus the (63)-(66) bound. Prints one table; ``--json FILE`` also saves it.

Usage::

    /work/venv/bin/python benchmarks/redundant_comparison.py [--duration 60] [--json out.json]

The a-priori constants of (65) use ``e_bar``/``r_bar`` measured on the ``k_s = 0`` run
(a different run from the one bounded), see ``safl.analysis.bounds.subtask_bound``.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json

import numpy as np
from safl.analysis.bounds.model_facts import gravity_torque, self_motion_manifold
from safl.analysis.bounds.subtask_bound import a_priori_constants, evaluate_bound
from safl.analysis.runs.metrics import compute_metrics, scenario_kinematics
from safl.analysis.runs.simulation import simulate
from safl.models.scenarios.io import load_scenario

ROWS = (
    "max_e_norm_after_10s",
    "e_final_norm",
    "int_e2",
    "int_tau2",
    "max_tau_abs",
    "psi_min",
    "psi_final",
    "y_s_final",
    "y_s_max_after_10s",
    "min_sigma_J",
    "wall_time_s",
)


def run(duration: float, num_samples: int) -> dict:
    base = load_scenario("redundant")
    base.duration_s = duration
    off = copy.deepcopy(base)
    off.law = dataclasses.replace(base.law, subtask=dataclasses.replace(base.law.subtask, k_s=0.0))
    res_on, res_off = simulate(base), simulate(off)
    m_on, m_off = compute_metrics(res_on), compute_metrics(res_off)
    e_bar = float(np.linalg.norm(res_off.e, axis=1).max())
    r_bar = float(np.linalg.norm(res_off.r, axis=1).max())
    const = a_priori_constants(base, e_bar=e_bar, r_bar=r_bar, num_samples=num_samples)
    bound = evaluate_bound(res_on, const)
    # docs/paper-corrections.md §7: f of (57) is not a function of chi for the redundant arm.
    kin = scenario_kinematics(base)
    manifold = self_motion_manifold(kin, np.array(base.trajectory.x0), np.array(base.robot.q0))
    G = np.array([gravity_torque(kin, q) for q in manifold])
    t_common = res_on.t[res_on.t <= min(res_on.t[-1], res_off.t[-1])]
    q_off = np.stack([np.interp(t_common, res_off.t, res_off.q[:, k]) for k in range(res_off.q.shape[1])], axis=1)
    q_on = res_on.q[: len(t_common)]
    dG = np.array([gravity_torque(kin, a) - gravity_torque(kin, b) for a, b in zip(q_on, q_off)])
    note7 = {
        "manifold_points": int(len(manifold)),
        "manifold_q1_range": [float(manifold[0, 0]), float(manifold[-1, 0])],
        "G_spread_on_manifold": (G.max(0) - G.min(0)).tolist(),
        "eps_bar_lower_bound": (0.5 * (G.max(0) - G.min(0))).tolist(),
        "max_abs_dG_between_runs": np.abs(dG).max(0).tolist(),
        "max_abs_dq_between_runs": np.abs(q_on - q_off).max(0).tolist(),
    }
    return {
        "with_subtask": m_on,
        "k_s_0": m_off,
        "constants": const.as_dict(),
        "note7": note7,
        "bound": {k: v for k, v in bound.items() if not isinstance(v, np.ndarray)},
        "ratios": {
            "max_e_norm_after_10s": m_on["max_e_norm_after_10s"] / m_off["max_e_norm_after_10s"],
            "int_e2": m_on["int_e2"] / m_off["int_e2"],
            "psi_min_gain": m_on["psi_min"] - m_off["psi_min"],
            "psi_final_gain": m_on["psi_final"] - m_off["psi_final"],
        },
    }


def print_table(out: dict) -> None:
    on, off = out["with_subtask"], out["k_s_0"]
    print(f"redundant scenario, {on['sim_time_s']:g} s, objective {on['subtask_objective']}, c_s = {on['c_s']:g}")
    print(f"{'metric':>24} | {'k_s = %g' % on['k_s']:>14} | {'k_s = 0':>14} | ratio")
    for k in ROWS:
        a, b = on[k], off[k]
        ratio = a / b if isinstance(a, float) and isinstance(b, float) and b != 0 else float("nan")
        print(f"{k:>24} | {a:14.6g} | {b:14.6g} | {ratio:.4g}")
    r = out["ratios"]
    print(
        f"task error with subtask / without: max after 10 s x{r['max_e_norm_after_10s']:.4f}, "
        f"int e^2 x{r['int_e2']:.4f}; psi_min +{r['psi_min_gain']:.4f}, psi_final +{r['psi_final_gain']:.4f}"
    )
    c, b = out["constants"], out["bound"]
    print(
        "(65)-(66), a priori: e_bar = %.4g m, r_bar = %.4g rad/s (from the k_s = 0 run), xdot_d_bar = %.4g m/s"
        % (c["e_bar"], c["r_bar"], c["xdot_d_bar"])
    )
    print(
        "  workspace sample: %d of %d kept; inf |J_s N|^2 = %.3g (1%% quantile %.3g, median %.3g); B = %.4g 1/s"
        % (c["num_kept"], c["num_drawn"], c["beta2"], c["beta2_q01"], c["beta2_median"], c["B"])
    )
    print(
        "  c = %.4g 1/s, kappa = %.4g 1/s, sqrt(kappa/c) = %.4g; trivial bound sup y_s = %.4g"
        % (c["c"], c["kappa"], c["ultimate"], c["trivial_bound"])
    )
    print(
        "  observed |y_s|: max %.4g, final %.4g; bound (66) at the end %.4g = x%.4g the observed; "
        "min bound/observed %.4g; vacuous: %s; violated: %s"
        % (
            b["observed_y_s_max"],
            b["observed_y_s_final"],
            b["a_priori_bound_final"],
            b["a_priori_bound_over_observed_final"],
            b["a_priori_bound_over_observed_min"],
            b["a_priori_vacuous"],
            b["a_priori_violated"],
        )
    )
    print(
        "  a posteriori (same run, diagnosis only): min |J_s N|^2 = %.3g (final %.3g), max forcing %.4g 1/s, "
        "c = %.4g, sqrt(kappa/c) = %.4g = x%.4g the final |y_s|; violated: %s"
        % (
            b["run_beta2_min"],
            b["run_beta2_final"],
            b["run_forcing_max"],
            b["a_posteriori_c"],
            b["a_posteriori_ultimate"],
            b["a_posteriori_bound_over_observed_final"],
            b["a_posteriori_violated"],
        )
    )


def print_note7(n7: dict) -> None:
    fmt = lambda v: "[" + ", ".join(f"{x:.3g}" for x in v) + "]"  # noqa: E731
    print(
        "docs/paper-corrections.md §7 (f of (57) at fixed chi): on the self-motion manifold of x_d(0) "
        f"({n7['manifold_points']} points, "
        f"q1 in [{n7['manifold_q1_range'][0]:.3f}, {n7['manifold_q1_range'][1]:.3f}] rad)"
    )
    print(
        f"  gravity part of f at rest spreads by {fmt(n7['G_spread_on_manifold'])} N m per joint, so any function "
        f"of chi misses it by at least {fmt(n7['eps_bar_lower_bound'])} N m (a lower bound on eps_bar)"
    )
    print(
        "  between the two runs (same chi to within |e|): "
        f"max |q_on - q_off| = {fmt(n7['max_abs_dq_between_runs'])} rad, "
        f"max |G(q_on) - G(q_off)| = {fmt(n7['max_abs_dG_between_runs'])} N m"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--duration", type=float, default=60.0, help="simulated time [s]")
    parser.add_argument("--samples", type=int, default=4000, help="workspace sample size for (65)")
    parser.add_argument("--json", help="also write the table as JSON")
    args = parser.parse_args()
    out = run(args.duration, args.samples)
    print_table(out)
    print_note7(out["note7"])
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()
