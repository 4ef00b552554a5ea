"""safl's paper scenario vs the hand-written scipy Radau closed loop, side by side.

Both run in this one process, interleaved (safl, scipy, safl, scipy, ...), so that the
load of the shared machine hits both alike; the figures are medians of ``--runs`` runs.

- **Matched accuracy**: every run's ``int |e|^2`` and ``int |tau|^2`` must lie within 0.1 %
  of its own tightest-accuracy run (safl: Radau3 at accuracy 1e-6; scipy: Radau at
  rtol = atol = 1e-6). The table flags each setting; the script exits with status 1 when
  the two headline rows are not both matched.
- **safl** runs the frozen scenario ``known-jacobian`` as loaded (default settings: Radau3,
  accuracy 1e-3, max step 0.5 s), plus, unless ``--quick``, the same scenario with other
  integrator settings and on the plain numpy backend (the pre-kernel code path).
- **scipy** runs :class:`scipy_reference.ReferenceClosedLoop` (analytic dynamics and the
  AFL law written by hand in numpy, vectorized right-hand side; it imports nothing of
  safl) at rtol = atol = 1e-3. Both start from the same initial estimates (same seed).
- **Ratio**: ``speed-up = scipy wall / safl wall`` (= safl's real-time factor over scipy's);
  ``safl wall / scipy wall`` is its inverse. Medians over the rounds. The CPU times of
  ``AdvanceTo`` and ``solve_ivp`` (``time.process_time``) are printed beside them: on the
  shared machine they move less with the other tenants' load than wall times.
- **JIT**: the compile time of the numba kernels is measured in a subprocess with an empty
  numba cache (cold) and again with the cache filled (what every later process pays); the
  first safl run of this process is reported separately and left out of the medians.
- BLAS is pinned to one thread (``OPENBLAS_NUM_THREADS=1``, set before numpy is imported):
  Drake's integrator is single-threaded, and on this shared 2-core machine a threaded
  OpenBLAS ``lu_factor`` of scipy's 156 x 156 Newton matrix was measured at 135 ms per call
  (vs < 1 ms single-threaded), which would make the reference look 10x slower than it is.

Usage::

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_vs_scipy.py [--runs 3] [--duration 60] [--quick]
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import copy  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

from cpu_timing import ADVANCE_CPU as _ADVANCE_CPU  # noqa: E402
from cpu_timing import install as _install_cpu_timing  # noqa: E402
from safl.analysis.runs.simulation import simulate  # noqa: E402
from safl.models.scenarios.io import load_scenario  # noqa: E402
from scipy_reference import ReferenceClosedLoop  # noqa: E402

#: "equal accuracy": int_e2 and int_tau2 within this relative distance of the run's own 1e-6 run
MATCH_RTOL = 1e-3

JIT_PROBE = (
    "import time; t0 = time.perf_counter(); from safl.systems import plans as k; "
    "t1 = time.perf_counter(); k.warm_up(); print(t1 - t0, time.perf_counter() - t1)"
)


_install_cpu_timing()  # AdvanceTo records its CPU time (cpu_timing.py)


def load_average() -> str:
    try:
        with open("/proc/loadavg") as f:
            return " ".join(f.read().split()[:3])
    except OSError:
        return "n/a"


def jit_times() -> dict:
    """Seconds to import + compile the kernels with an empty cache, and with a warm cache."""
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for label in ("cold_compile", "cached_load"):
            res = subprocess.run([sys.executable, "-c", JIT_PROBE], env=env, capture_output=True, text=True, check=True)
            imp, warm = (float(v) for v in res.stdout.split())
            out[label + "_s"] = warm
            out[label + "_import_s"] = imp
    return out


def safl_numpy_factory(plant, arm, scenario):
    """The scenario's controller on the plain numpy backend (the pre-kernel code path)."""
    from safl.systems.control.compensators import SelfAdjustingFuzzy
    from safl.systems.control.controller import TaskSpaceController
    from safl.systems.control.laws import KnownJacobianLaw
    from safl.systems.tasks.kinematics import EndEffectorKinematics

    g = scenario.gains
    kin = EndEffectorKinematics(plant, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes)
    return TaskSpaceController(
        kin, KnownJacobianLaw(g, 2, 2), SelfAdjustingFuzzy(g, 2, 2, backend="numpy"), g.K_r, seed=scenario.seed
    )


def run_safl(scenario, factory=None) -> dict:
    r = simulate(scenario, controller_factory=factory)
    return dict(
        int_e2=r.int_e2,
        int_tau2=r.int_tau2,
        wall_s=r.wall_time_s,
        rtf=r.sim_time_s / r.wall_time_s,
        cpu_s=_ADVANCE_CPU[-1],
        evals=r.derivative_evaluations,
        steps=len(r.t) - 1,
    )


def run_scipy(ref, T, tol) -> dict:
    c0 = time.process_time()
    r = ref.simulate(T, rtol=tol, atol=tol)
    r["cpu_s"] = time.process_time() - c0
    return r


def with_sim(scenario, scheme=None, accuracy=None, max_step=None, duration=None):
    sc = copy.deepcopy(scenario)
    if scheme is not None:
        sc.simulator.integration_scheme = scheme
    if accuracy is not None:
        sc.simulator.accuracy = accuracy
    if max_step is not None:
        sc.simulator.max_step_size = max_step
    if duration is not None:
        sc.duration_s = duration
    return sc


def summarize(label, runs, tight) -> dict:
    med = {k: statistics.median(r[k] for r in runs) for k in ("wall_s", "rtf", "cpu_s")}
    first = runs[0]
    de = abs(first["int_e2"] / tight["int_e2"] - 1)
    dt = abs(first["int_tau2"] / tight["int_tau2"] - 1)
    evals = first.get("evals", first.get("rhs_calls"))
    return dict(
        label=label,
        n=len(runs),
        median_wall_s=med["wall_s"],
        median_rtf=med["rtf"],
        median_cpu_s=med["cpu_s"],
        min_cpu_s=min(r["cpu_s"] for r in runs),
        walls=[round(r["wall_s"], 3) for r in runs],
        evals=evals,
        int_e2=first["int_e2"],
        int_tau2=first["int_tau2"],
        rel_dev_e2=de,
        rel_dev_tau2=dt,
        matched=bool(de <= MATCH_RTOL and dt <= MATCH_RTOL),
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=3, help="timed runs per setting (median; >= 3)")
    ap.add_argument("--duration", type=float, default=None, help="override duration_s [s] (default: scenario's)")
    ap.add_argument("--quick", action="store_true", help="skip the candidate settings and the numpy backend")
    ap.add_argument("--json", default=None, help="also write the results to this file")
    args = ap.parse_args(argv)

    print(f"load average before: {load_average()}  (2 cores, shared)")
    jit = jit_times()
    print(
        f"numba JIT: cold compile {jit['cold_compile_s']:.2f} s (+ import {jit['cold_compile_import_s']:.2f} s); "
        f"from the on-disk cache {jit['cached_load_s']:.3f} s (+ import {jit['cached_load_import_s']:.2f} s)"
    )

    base = load_scenario("known-jacobian")
    if args.duration is not None:
        base.duration_s = args.duration
    T = base.duration_s
    s = base.simulator
    print(
        f"safl default: {s.integration_scheme}, accuracy {s.accuracy:g}, max step {s.max_step_size:g} s; "
        f"{T:g} s simulated"
    )

    t0 = time.perf_counter()
    first = run_safl(base)
    print(
        f"safl first run in this process (includes kernel load/compile): {first['wall_s']:.3f} s wall "
        f"(process-level first call overhead {time.perf_counter() - t0 - first['wall_s']:.2f} s in build)"
    )

    tight_safl = run_safl(with_sim(base, accuracy=1e-6))
    ref = ReferenceClosedLoop(base.gains, seed=base.seed, q0=base.robot.q0, v0=base.robot.v0, x0=base.trajectory.x0)
    tight_scipy = run_scipy(ref, T, 1e-6)

    # every setting once per round, rounds repeated: all medians see the same load history
    settings = [
        ("safl default (kernel)", lambda: run_safl(base), tight_safl),
        ("scipy Radau 1e-3 (hand-written numpy)", lambda: run_scipy(ref, T, 1e-3), tight_scipy),
    ]
    if not args.quick:
        # the fastest matched settings of bench_integrator_settings.py, and a first-order one
        for scheme, acc, ms in (
            ("radau3", 1e-2, 0.5),
            ("radau3", 3e-3, 1.0),
            ("radau3", 3e-3, 0.5),
            ("implicit_euler", 1e-3, 0.5),
        ):
            sc = with_sim(base, scheme, acc, ms)
            settings.append((f"safl {scheme} {acc:g} max_step {ms:g}", lambda sc=sc: run_safl(sc), tight_safl))
        settings.append(("safl default, numpy backend", lambda: run_safl(base, safl_numpy_factory), tight_safl))
    results = [[] for _ in settings]
    for _ in range(max(args.runs, 1)):
        for k, (_, fn, _) in enumerate(settings):
            results[k].append(fn())
    rows = [summarize(label, res, tight) for (label, _, tight), res in zip(settings, results)]
    rows[2:2] = [
        summarize("safl tightest (1e-6)", [tight_safl], tight_safl),
        summarize("scipy tightest (1e-6)", [tight_scipy], tight_scipy),
    ]

    ref_rtf = rows[1]["median_rtf"]
    print(
        f"\n{'setting':42s} {'RTF':>7s} {'/scipy':>6s} {'wall s':>7s} {'CPU s':>7s} {'evals':>6s} {'int_e2':>12s} "
        f"{'dev':>8s} {'int_tau2':>10s} {'dev':>8s} matched  runs"
    )
    for r in rows:
        print(
            f"{r['label']:42s} {r['median_rtf']:7.1f} {r['median_rtf'] / ref_rtf:6.2f} {r['median_wall_s']:7.3f} "
            f"{r['median_cpu_s']:7.3f} {r['evals']:6d} "
            f"{r['int_e2']:12.6e} {100 * r['rel_dev_e2']:7.3f}% {r['int_tau2']:10.4f} {100 * r['rel_dev_tau2']:7.3f}% "
            f"{'yes' if r['matched'] else 'NO ':7s} {r['walls']}"
        )
    ratio = rows[0]["median_rtf"] / rows[1]["median_rtf"]
    walls = rows[0]["median_wall_s"] / rows[1]["median_wall_s"]
    print(
        f"\nspeed-up of safl's default over the scipy reference (median real-time factors): {ratio:.2f}  "
        f"({rows[0]['median_rtf']:.1f}x vs {rows[1]['median_rtf']:.1f}x real time); "
        f"safl wall / scipy wall = {walls:.2f} ({rows[0]['median_wall_s']:.3f} s vs {rows[1]['median_wall_s']:.3f} s)"
    )
    cpu = rows[0]["median_cpu_s"] / rows[1]["median_cpu_s"]
    print(
        f"CPU time (AdvanceTo vs solve_ivp, medians): safl / scipy = {cpu:.2f} ({rows[0]['median_cpu_s']:.3f} s vs "
        f"{rows[1]['median_cpu_s']:.3f} s); per safl derivative evaluation, all included: "
        f"{1e6 * rows[0]['median_cpu_s'] / rows[0]['evals']:.1f} us"
    )
    best = rows[0]["min_cpu_s"] / rows[1]["min_cpu_s"]
    print(
        f"fastest runs (min CPU): safl / scipy = {best:.2f} ({rows[0]['min_cpu_s']:.3f} s vs "
        f"{rows[1]['min_cpu_s']:.3f} s)"
    )
    both = rows[0]["matched"] and rows[1]["matched"]
    print(
        f"equal accuracy (both within {100 * MATCH_RTOL:g} % of their own 1e-6 runs on int_e2 and int_tau2): "
        f"{'yes' if both else 'NO'}"
    )
    print(f"load average after: {load_average()}")
    if args.json:
        Path(args.json).write_text(
            json.dumps(
                dict(
                    jit=jit,
                    rows=rows,
                    ratio=ratio,
                    wall_ratio=walls,
                    cpu_ratio=cpu,
                    min_cpu_ratio=best,
                    matched=both,
                    first_run=first,
                ),
                indent=1,
            )
        )
    return rows, ratio, both


if __name__ == "__main__":
    sys.exit(0 if main()[2] else 1)
