"""Uncertain-Jacobian extension (Section V) against its baselines, one table.

Rows (all on the frozen scenarios, same seed, same trajectory (50)):

- ``known AFL``            (a): ``known-jacobian``, J from the plant.
- ``uncertain AFL G=I``    the ``uncertain-jacobian`` scenario: Gamma_J = I_2, l_hat(0) = 0.5 m.
- ``uncertain AFL G=0``    (b): the same controller, Gamma_J = 0 (l_hat fixed at 0.5 m).
- ``uncertain PD G=0``     (c): PD only (``controller: pd``), J_hat from the fixed estimates.
- ``uncertain AFL G=100I`` beyond the paper: a 100x faster kinematic adaptation, to show
  what (43) does when it acts within the run.
- ``uncertain PD G=I``     beyond the paper: PD with the paper's kinematic adaptation.

Columns: ``max|e|>10s`` = max_e_norm_after_10s [mm]; ``int e2`` [m^2 s]; ``int tau2``
[N^2 m^2 s]; ``l_hat(T)`` [m] (true 0.30, 0.25); ``|dl|`` = |l_hat(T) - l_hat(0)| [mm];
``|l~|`` = |l_hat(T) - l| [m]; ``min s(J)`` = min sigma_min of the inverted Jacobian
(J_hat for the uncertain law) [m/rad]; ``|W^T e|`` = time average of |W_J^T e| along the
run [m^2/s] (the unscaled right-hand side of (43)); ``eig <W^T W>`` = eigenvalues of the
time average of W_J^T W_J [rad^2/s^2] (excitation of the kinematic parameters).

Usage::

    /work/venv/bin/python benchmarks/uncertain_comparison.py            # 60 s table
    /work/venv/bin/python benchmarks/uncertain_comparison.py --soak 600 # + 600 s runs
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np
from safl.analysis.runs.metrics import compute_metrics
from safl.analysis.runs.simulation import simulate
from safl.models.robots.planar import LINK_LENGTHS
from safl.models.scenarios.io import load_scenario

TRUE = np.array(LINK_LENGTHS[1:])  # the 2-DOF arm's links (analysis only)


def _uncertain(controller: str, gamma: float, duration: float):
    sc = load_scenario("uncertain-jacobian")
    sc.controller = controller
    sc.duration_s = duration
    sc.law.kinematic_adaptation.Gamma_J = [gamma, gamma]
    sc.name = f"uncertain-jacobian ({controller}, Gamma_J={gamma:g})"
    return sc


def cases(duration: float) -> list:
    known = load_scenario("known-jacobian")
    known.duration_s = duration
    return [
        ("(a) known AFL", known),
        ("uncertain AFL G=I", _uncertain("afl", 1.0, duration)),
        ("(b) uncertain AFL G=0", _uncertain("afl", 0.0, duration)),
        ("(c) uncertain PD G=0", _uncertain("pd", 0.0, duration)),
        ("uncertain AFL G=100I", _uncertain("afl", 100.0, duration)),
        ("uncertain PD G=I", _uncertain("pd", 1.0, duration)),
    ]


def _mean_abs_WTe(res) -> float | None:
    """Time average of |W_J^T e| (eq. (51) regressor, from the logged q, qdot, e)."""
    if res.scenario.law.name != "uncertain" or len(res.t) < 2:
        return None
    q, v, e = res.q, res.v, res.e
    th1, th2 = q[:, 0], q[:, 0] + q[:, 1]
    w1, w2 = v[:, 0], v[:, 0] + v[:, 1]
    g1 = (-np.sin(th1) * e[:, 0] + np.cos(th1) * e[:, 1]) * w1  # (W_J^T e)_1
    g2 = (-np.sin(th2) * e[:, 0] + np.cos(th2) * e[:, 1]) * w2  # (W_J^T e)_2
    mag = np.hypot(g1, g2)
    dt = np.diff(res.t)
    return float(np.sum(0.5 * (mag[1:] + mag[:-1]) * dt) / (res.t[-1] - res.t[0]))


def _excitation(res) -> list | None:
    """Eigenvalues of the time average of W_J^T W_J along the run [rad^2/s^2] (eq. (51) from
    the logged q, qdot): how strongly the motion excites each direction of Phi_tilde_J.
    With e ~ -alpha^{-1} W_J Phi_tilde_J (quasi-static (40), r ~ 0), (43) gives
    Phi_tilde_J_dot ~ -Gamma_J W_J^T alpha^{-1} W_J Phi_tilde_J: time constants ~ alpha / (Gamma_J eig)."""
    if res.scenario.law.name != "uncertain" or len(res.t) < 2:
        return None
    q, v = res.q, res.v
    th1, th2 = q[:, 0], q[:, 0] + q[:, 1]
    w1, w2 = v[:, 0], v[:, 0] + v[:, 1]
    c = np.cos(th2 - th1)
    G = np.stack([np.stack([w1 * w1, w1 * w2 * c], -1), np.stack([w1 * w2 * c, w2 * w2], -1)], -2)
    dt = np.diff(res.t)
    avg = np.einsum("k,kij->ij", dt, 0.5 * (G[1:] + G[:-1])) / (res.t[-1] - res.t[0])
    return [float(x) for x in np.linalg.eigvalsh(avg)]


def run_case(label: str, sc) -> dict:
    res = simulate(sc)
    m = compute_metrics(res)
    row = {
        "case": label,
        "controller": sc.controller,
        "law": sc.law.name,
        "duration_s": sc.duration_s,
        "max_e_norm_after_10s": m["max_e_norm_after_10s"],
        "int_e2": m["int_e2"],
        "int_tau2": m["int_tau2"],
        "min_sigma_J": m["min_sigma_J"],
        "outer_set_violation": m["outer_set_violation"],
        "max_e_norm_last_tenth": float(np.linalg.norm(res.e[res.t >= 0.9 * sc.duration_s], axis=1).max()),
        "e_final_norm": m["e_final_norm"],
        "wall_time_s": m["wall_time_s"],
    }
    if sc.law.name == "uncertain":
        est = res.estimates[:, -2:]
        row.update(
            {
                "link_length_estimates_final": m["link_length_estimates_final"],
                "min_sigma_J_hat": m["min_sigma_J_hat"],
                "estimate_drift_m": float(np.linalg.norm(est[-1] - est[0])),
                "estimate_error_m": float(np.linalg.norm(est[-1] - TRUE)),
                "estimate_range_m": [[float(est[:, k].min()), float(est[:, k].max())] for k in range(2)],
                "mean_abs_WTe": _mean_abs_WTe(res),
                "excitation_eigs": _excitation(res),
            }
        )
    return row


def print_table(rows: list, file=sys.stdout) -> None:
    head = (
        f"{'case':<24} {'T [s]':>6} {'max|e|>10s':>11} {'int e2':>10} {'int tau2':>9} "
        f"{'l_hat(T) [m]':>17} {'|dl| [mm]':>9} {'|l~| [m]':>8} {'min s(J)':>8} {'|W^T e|':>9} "
        f"{'eig <W^T W>':>19}"
    )
    print(head, file=file)
    print("-" * len(head), file=file)
    for r in rows:
        unc = r["law"] == "uncertain"
        lh = "({:.4f}, {:.4f})".format(*r["link_length_estimates_final"]) if unc else "-"
        dl = f"{1e3 * r['estimate_drift_m']:.3f}" if unc else "-"
        le = f"{r['estimate_error_m']:.4f}" if unc else "-"
        wte = f"{r['mean_abs_WTe']:.2e}" if unc else "-"
        eig = "({:.1e}, {:.1e})".format(*r["excitation_eigs"]) if unc else "-"
        print(
            f"{r['case']:<24} {r['duration_s']:>6g} {1e3 * r['max_e_norm_after_10s']:>8.3f} mm "
            f"{r['int_e2']:>10.3e} {r['int_tau2']:>9.1f} {lh:>17} {dl:>9} {le:>8} {r['min_sigma_J']:>8.4f} "
            f"{wte:>9} {eig:>19}",
            file=file,
        )


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--duration", type=float, default=60.0, help="simulated time of the table [s]")
    p.add_argument(
        "--soak",
        type=float,
        default=None,
        help="also run the uncertain-jacobian scenario (and Gamma_J = 100 I) for this long [s]",
    )
    p.add_argument("--json", help="write the rows to this JSON file")
    p.add_argument("--only", nargs="*", help="run only the cases whose label contains one of these strings")
    args = p.parse_args(argv)
    todo = cases(args.duration)
    if args.soak:
        todo += [
            (f"soak {lab}", sc) for lab, sc in cases(args.soak) if lab in ("uncertain AFL G=I", "uncertain AFL G=100I")
        ]
    if args.only:
        todo = [(lab, sc) for lab, sc in todo if any(s in lab for s in args.only)]
    rows = []
    for label, sc in todo:
        print(f"running {label} ({sc.duration_s:g} s) ...", file=sys.stderr, flush=True)
        rows.append(run_case(label, sc))
    print_table(rows)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
