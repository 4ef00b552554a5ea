"""Integrator settings of the paper scenario against each side's own 1e-6 run.

For safl (the frozen ``known-jacobian`` scenario with only its ``simulator`` block changed)
and for the hand-written scipy reference (``scipy_reference.py``, Radau at other
tolerances): ``int |e|^2`` and ``int |tau|^2`` relative to the same side's tightest run
(safl: Radau3 at accuracy 1e-6; scipy: Radau at rtol = atol = 1e-6), derivative
evaluations, steps, and the median CPU and wall time of ``--runs`` runs (safl: of
``AdvanceTo``, as ``wall_time_s``; scipy: of ``solve_ivp``). A setting is
*matched* when both figures lie within 0.1 % of its side's tight run (the criterion of
``bench_vs_scipy.py``). CPU time (``time.process_time``) is printed beside wall time
because the machine is shared: CPU time is what the run itself costs.

Nothing here changes a committed scenario; it prints the table from which a setting can
be chosen.

Usage::

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_integrator_settings.py [--runs 3] [--duration 60]
        [--explicit]   # also runge_kutta3 / runge_kutta5 (tens of thousands of evaluations)
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import copy  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

from cpu_timing import ADVANCE_CPU as _ADVANCE_CPU  # noqa: E402
from cpu_timing import install as _install_cpu_timing  # noqa: E402
from safl.analysis.runs.simulation import SimulationDivergedError, simulate  # noqa: E402
from safl.models.scenarios.io import load_scenario  # noqa: E402
from scipy_reference import ReferenceClosedLoop  # noqa: E402

MATCH_RTOL = 1e-3

SAFL_SETTINGS = [  # (scheme, accuracy, max_step_size)
    ("radau3", 1e-3, 0.5),
    ("radau3", 3e-3, 0.5),
    ("radau3", 1e-2, 0.5),
    ("radau3", 1e-3, 1.0),
    ("radau3", 3e-3, 1.0),
    ("radau3", 1e-2, 1.0),
    ("radau3", 1e-3, 2.0),
    ("radau3", 3e-3, 2.0),
    ("radau3", 1e-2, 2.0),
    ("radau1", 1e-3, 0.5),
    ("radau1", 1e-4, 0.5),
    ("implicit_euler", 1e-3, 0.5),
    ("implicit_euler", 1e-4, 0.5),
]
EXPLICIT = [("runge_kutta3", 1e-3, 0.5), ("runge_kutta5", 1e-3, 0.5)]
SCIPY_RTOLS = [1e-3, 3e-3, 1e-2]


_install_cpu_timing()  # AdvanceTo records its CPU time (cpu_timing.py)


def load_average() -> str:
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


def safl_run(base, scheme, accuracy, max_step):
    sc = copy.deepcopy(base)
    sc.simulator.integration_scheme = scheme
    sc.simulator.accuracy = accuracy
    sc.simulator.max_step_size = max_step
    r = simulate(sc)
    return dict(
        int_e2=r.int_e2,
        int_tau2=r.int_tau2,
        evals=r.derivative_evaluations,
        steps=len(r.t) - 1,
        cpu=_ADVANCE_CPU[-1],
        wall=r.wall_time_s,
    )


def scipy_run(ref, T, rtol):
    c0 = time.process_time()
    r = ref.simulate(T, rtol=rtol, atol=rtol)
    return dict(
        int_e2=r["int_e2"],
        int_tau2=r["int_tau2"],
        evals=r["rhs_calls"],
        steps=r["steps"],
        cpu=time.process_time() - c0,
        wall=r["wall_s"],
    )


def row(label, runs, tight):
    first = runs[0]
    de = first["int_e2"] / tight["int_e2"] - 1
    dt = first["int_tau2"] / tight["int_tau2"] - 1
    return dict(
        label=label,
        evals=first["evals"],
        steps=first["steps"],
        de=de,
        dt=dt,
        cpu=statistics.median(r["cpu"] for r in runs),
        wall=statistics.median(r["wall"] for r in runs),
        matched=abs(de) <= MATCH_RTOL and abs(dt) <= MATCH_RTOL,
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--explicit", action="store_true", help="also the explicit Runge-Kutta schemes")
    args = ap.parse_args(argv)
    print(f"load average before: {load_average()}  (2 cores, shared)")
    base = load_scenario("known-jacobian")
    if args.duration is not None:
        base.duration_s = args.duration
    T = base.duration_s
    simulate(base)  # JIT cache load, first-run effects
    tight_safl = safl_run(base, "radau3", 1e-6, base.simulator.max_step_size)
    ref = ReferenceClosedLoop(base.gains, seed=base.seed, q0=base.robot.q0, v0=base.robot.v0, x0=base.trajectory.x0)
    tight_scipy = scipy_run(ref, T, 1e-6)
    rows = [
        row(f"safl radau3 1e-6 max {base.simulator.max_step_size:g} (tight)", [tight_safl], tight_safl),
        row("scipy Radau 1e-6 (tight)", [tight_scipy], tight_scipy),
    ]
    settings = SAFL_SETTINGS + (EXPLICIT if args.explicit else [])
    runs = {s: [] for s in settings}
    sruns = {r: [] for r in SCIPY_RTOLS}
    for _ in range(max(1, args.runs)):  # interleaved rounds: every setting sees the same load history
        for s in settings:
            if runs[s] and (s in EXPLICIT or "failed" in runs[s][0]):
                continue  # one run of the slow explicit schemes is enough
            try:
                runs[s].append(safl_run(base, *s))
            except SimulationDivergedError as err:  # a setting that cannot run this loop: say so in its row
                runs[s] = [dict(failed=str(err).split(": ", 1)[-1][:90])]
        for rt in SCIPY_RTOLS:
            sruns[rt].append(scipy_run(ref, T, rt))
    for s in settings:
        label = f"safl {s[0]} {s[1]:g} max {s[2]:g}"
        if "failed" in runs[s][0]:
            rows.append(dict(label=label, failed=runs[s][0]["failed"]))
        else:
            rows.append(row(label, runs[s], tight_safl))
    for rt in SCIPY_RTOLS:
        rows.append(row(f"scipy Radau {rt:g}", sruns[rt], tight_scipy))
    print(f"\n{T:g} s simulated; deviations from the same side's 1e-6 run; medians of {args.runs} runs\n")
    print("| setting | evals | steps | dev int_e2 | dev int_tau2 | matched (0.1 %) | CPU s | wall s |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        if "failed" in r:
            print(f"| {r['label']} | | | | | diverged: {r['failed']} | | |")
            continue
        print(
            f"| {r['label']} | {r['evals']} | {r['steps']} | {100 * r['de']:+.4f} % | {100 * r['dt']:+.4f} % | "
            f"{'yes' if r['matched'] else 'NO'} | {r['cpu']:.3f} | {r['wall']:.3f} |"
        )
    print(f"\nload average after: {load_average()}")
    return rows


if __name__ == "__main__":
    main()
