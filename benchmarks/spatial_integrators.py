"""Integrators on the spatial-arm scenarios: cost and accuracy against a tight run.

For each scenario (AFL, its committed gains and trajectory, ``--duration`` seconds) and
each integrator setting of :data:`SETTINGS`, prints the wall time per simulated second
(median of ``--repeats`` runs; the implicit schemes once, they are 10-100x slower), the
derivative evaluations, and the relative deviation of ``int_e2`` and ``int_tau2`` from the
tight reference run (error-controlled RK5 at accuracy 1e-7, max step 5 ms). A setting is
acceptable when both deviations are <= 1 %.

Usage::

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/spatial_integrators.py
        [--scenarios panda-redundant ur5-known-jacobian ...] [--duration 5] [--repeats 3]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy is imported

import argparse  # noqa: E402
import copy  # noqa: E402
import statistics  # noqa: E402

from safl.analysis.runs.simulation import simulate  # noqa: E402
from safl.models.scenarios.io import load_scenario  # noqa: E402

REFERENCE = ("runge_kutta5", 1e-7, 0.005, True)
#: (label, integration_scheme, accuracy, max_step_size [s], use_error_control)
SETTINGS = [
    ("RK3 1e-3, max 0.5 s", "runge_kutta3", 1e-3, 0.5, True),
    ("RK3 1e-2, max 0.5 s", "runge_kutta3", 1e-2, 0.5, True),
    ("RK3 1e-3, max 10 ms", "runge_kutta3", 1e-3, 0.01, True),
    ("RK2 fixed 10 ms", "runge_kutta2", 1e-3, 0.01, False),
    ("Radau3 1e-3, max 0.5 s", "radau3", 1e-3, 0.5, True),
    ("implicit Euler 1e-3, max 0.5 s", "implicit_euler", 1e-3, 0.5, True),
]
IMPLICIT = ("radau1", "radau3", "implicit_euler")


def with_integrator(scenario, scheme: str, accuracy: float, max_step: float, error_control: bool):
    s = copy.deepcopy(scenario)
    s.simulator.integration_scheme = scheme
    s.simulator.accuracy = accuracy
    s.simulator.max_step_size = max_step
    s.simulator.use_error_control = error_control
    return s


def run_one(scenario, repeats: int) -> dict:
    walls, res = [], None
    for _ in range(repeats):
        res = simulate(scenario)
        walls.append(res.wall_time_s / res.sim_time_s)
    return {
        "wall_per_sim_s": statistics.median(walls),
        "walls": walls,
        "int_e2": res.int_e2,
        "int_tau2": res.int_tau2,
        "evals": res.derivative_evaluations,
        "sim_s": res.sim_time_s,
    }


def table(names, duration: float, repeats: int, settings=SETTINGS) -> list[dict]:
    rows = []
    for name in names:
        base = load_scenario(name)
        base.duration_s = duration
        ref = run_one(with_integrator(base, *REFERENCE), 1)
        rows.append({"scenario": name, "label": "reference: RK5 1e-7, max 5 ms", **ref, "de2": 0.0, "dtau2": 0.0})
        print_row(rows[-1], flush=True)
        for label, scheme, acc, h, ec in settings:
            r = run_one(with_integrator(base, scheme, acc, h, ec), 1 if scheme in IMPLICIT else repeats)
            r.update(
                scenario=name,
                label=label,
                de2=r["int_e2"] / ref["int_e2"] - 1.0,
                dtau2=r["int_tau2"] / ref["int_tau2"] - 1.0,
            )
            rows.append(r)
            print_row(r, flush=True)
    return rows


def print_row(r: dict, flush: bool = False) -> None:
    print(
        f"| {r['scenario']} | {r['label']} | {r['wall_per_sim_s']:.3f} | {1 / r['wall_per_sim_s']:.2f} | "
        f"{r['evals'] / r['sim_s']:.0f} | {100 * r['de2']:+.4f} | {100 * r['dtau2']:+.5f} |",
        flush=flush,
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--scenarios",
        nargs="+",
        default=["panda-redundant", "ur5-redundant", "ur5-known-jacobian", "ur5-uncertain-jacobian"],
    )
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    print(f"# AFL, {args.duration:g} s per run; wall time: median of {args.repeats} (implicit schemes: 1 run)")
    print(
        "| scenario | integrator | wall s / sim s | x real time | derivative evals / sim s | "
        "int_e2 vs ref [%] | int_tau2 vs ref [%] |"
    )
    print("|---|---|---|---|---|---|---|")
    table(args.scenarios, args.duration, args.repeats)


if __name__ == "__main__":
    main()
