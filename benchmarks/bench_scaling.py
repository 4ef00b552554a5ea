"""Cost of the AFL controller as the rule count grows (issue 8).

For ``Lambda = 3, 5, 7, 9`` rules per input (``a = 5 Lambda^2`` rules, ``b = 10 Lambda``
MF parameters, ``m = 2`` task coordinates) on

- the paper's 2-DOF arm with the known-Jacobian law (``n = 2``, scenario ``known-jacobian``),
- the redundant 3-DOF arm (``n = 3``, scenario ``redundant``, ``LAWS["redundant"]``),

this prints

1. the control-law math alone: one call of ``SelfAdjustingFuzzy.evaluate`` (fuzzy network +
   derivatives + update laws (16)-(18) + projection) on the compiled kernel and on the numpy
   reference, in us per call, with the flop count of the kernel;
2. one derivative evaluation of the whole closed-loop diagram (``CalcTimeDerivatives``
   after a change of the plant state, so no memoised kinematics), in us;
3. a short simulation at the scenario's integrator settings: wall time per simulated
   second and per derivative evaluation (this one includes the integrator's dense linear
   algebra on the ``~2 a n``-state system, which is not linear in ``a``);

and the log-log slopes of each against ``a`` between ``Lambda = 5`` and ``Lambda = 9``
(and a least-squares slope over all four). Every timing is the median of ``--repeats``
repetitions; the load average is printed before and after.

Usage::

    /work/venv/bin/python benchmarks/bench_scaling.py [--duration 2] [--repeats 5] [--no-sim]
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import copy  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from safl.analysis.runs.simulation import simulate
from safl.models.assembly.closed_loop import build_closed_loop  # noqa: E402
from safl.models.scenarios.io import load_scenario  # noqa: E402
from safl.systems.control.compensators import SelfAdjustingFuzzy  # noqa: E402
from safl.systems.control.kernels.fuzzy import afl_evaluate  # noqa: E402
from safl.systems.control.plans import warm_up  # noqa: E402

LAMBDAS = (3, 5, 7, 9)


def load_average() -> str:
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


def kernel_flops(a: int, b: int, n: int, m: int) -> int:
    """Floating-point operations of one adaptive ``afl_evaluate`` call, counted from the
    kernel's source: 12 per MF (argument, value, slope), ``m^2 + 7 m + 11 n + 1`` per rule
    (product, exclusion products, ``v = w r``, ``u``, ``phi - dphi_theta``, (16) and its
    projection), 16 per MF parameter for (17), (18) and their projections, ``2 n + 1`` for
    ``|r|``."""
    return 12 * b + a * (m * m + 7 * m + 11 * n + 1) + 16 * b + 2 * n + 1


def median_time(fn, repeats: int, inner: int) -> float:
    """Median over ``repeats`` of the mean seconds per call over ``inner`` calls."""
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        samples.append((time.perf_counter() - t0) / inner)
    return statistics.median(samples)


def law_cost(config, n: int, m: int, repeats: int, rng) -> tuple[float, float, int]:
    fast = SelfAdjustingFuzzy(config, n, m, backend="numba")
    ref = SelfAdjustingFuzzy(config, n, m, backend="numpy")
    theta = fast.initial_state(rng)
    chi = rng.normal(scale=0.3, size=5 * m)
    r = rng.normal(size=n)
    packed = fast.kernel_params  # the compiled AFL core (the plans run it inside one controller call)

    def compiled():
        return afl_evaluate(theta, chi, r, packed.iparams, packed.fparams, packed.bounds, packed.fixed)

    compiled()
    t_fast = median_time(compiled, repeats, 2000)
    t_ref = median_time(lambda: ref.evaluate(theta, chi, r), repeats, 100)
    t_fused = float("nan")  # (the one-call controller kernels: benchmarks/bench_controller_core.py)
    return t_fast, t_ref, kernel_flops(fast.a, fast.b, n, m), t_fused


def eval_cost(scenario, repeats: int) -> tuple[float, int]:
    """us per closed-loop CalcTimeDerivatives after a plant-state change; number of states."""
    loop = build_closed_loop(scenario)
    d = loop.diagram
    ctx = d.CreateDefaultContext()
    pc = loop.plant.GetMyMutableContextFromRoot(ctx)
    for k, j in enumerate(loop.arm.joints):
        j.set_angle(pc, scenario.robot.q0[k])
    der = d.AllocateTimeDerivatives()
    x0 = ctx.get_continuous_state_vector().CopyToVector()
    nq = loop.plant.num_multibody_states()
    states = [x0.copy() for _ in range(8)]
    for k, x in enumerate(states):
        x[k % nq] += 1e-4 * (k + 1)
    counter = [0]

    def one():
        counter[0] += 1
        ctx.SetContinuousState(states[counter[0] & 7])
        d.CalcTimeDerivatives(ctx, der)

    one()
    return median_time(one, repeats, 500), len(x0)


def slope(a, c):
    return float(np.log(c[-1] / c[1]) / np.log(a[-1] / a[1]))  # Lambda = 5 .. 9


def fit_slope(a, c):
    return float(np.polyfit(np.log(a), np.log(c), 1)[0])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=2.0, help="simulated seconds per scaling run")
    ap.add_argument("--repeats", type=int, default=5, help="median over this many repetitions (>= 3)")
    ap.add_argument("--no-sim", action="store_true", help="skip the simulations (part 3)")
    ap.add_argument("--lambdas", type=int, nargs="+", default=list(LAMBDAS))
    args = ap.parse_args(argv)
    print(f"load average before: {load_average()}  (2 cores, shared); kernel warm-up {warm_up():.2f} s")
    rng = np.random.default_rng(8)
    for name in ("known-jacobian", "redundant"):
        base = load_scenario(name)
        n = len(base.robot.q0)
        m = len(base.trajectory.x0)
        print(f"\n== scenario {name}: n = {n} joints, m = {m} task coordinates, law {base.law.name} ==")
        print(
            f"{'Lambda':>6s} {'a':>5s} {'b':>4s} {'states':>6s} {'flops':>7s} {'kernel us':>9s} {'Gflop/s':>7s} "
            f"{'fused us':>8s} "
            f"{'numpy us':>9s} {'eval us':>8s} {'wall/sim-s':>10s} {'us/eval(sim)':>12s} {'evals':>7s}"
        )
        rows = []
        for lam in args.lambdas:
            sc = copy.deepcopy(base)
            sc.gains.rules_per_input = [lam] * m
            t_fast, t_ref, flops, t_fused = law_cost(sc.gains, n, m, args.repeats, rng)
            t_eval, nstates = eval_cost(sc, args.repeats)
            a, b = 5 * lam**m, 5 * m * lam
            row = dict(
                lam=lam, a=a, b=b, states=nstates, flops=flops, kernel=t_fast, numpy=t_ref, eval=t_eval, fused=t_fused
            )
            if not args.no_sim:
                sc.duration_s = args.duration
                res = simulate(sc)
                row.update(
                    per_sim_s=res.wall_time_s / res.sim_time_s,
                    per_eval_sim=res.wall_time_s / res.derivative_evaluations,
                    evals=res.derivative_evaluations,
                )
            rows.append(row)
            print(
                f"{lam:6d} {a:5d} {b:4d} {nstates:6d} {flops:7d} {1e6 * t_fast:9.2f} {flops / t_fast / 1e9:7.2f} "
                f"{1e6 * t_fused:8.2f} "
                f"{1e6 * t_ref:9.1f} {1e6 * t_eval:8.1f} "
                + (
                    f"{row['per_sim_s']:10.3f} {1e6 * row['per_eval_sim']:12.1f} {row['evals']:7d}"
                    if not args.no_sim
                    else ""
                ),
                flush=True,
            )
        if len(rows) >= 3:
            A = np.array([r["a"] for r in rows], float)
            keys = [
                ("kernel", "control-law math (kernel)"),
                ("numpy", "control-law math (numpy)"),
                ("eval", "closed-loop derivative evaluation"),
            ]
            if not args.no_sim:
                keys += [("per_eval_sim", "simulation wall per evaluation"), ("per_sim_s", "wall per simulated s")]
            print(f"log-log slope vs a (Lambda {rows[1]['lam']}..{rows[-1]['lam']}; least squares over all):")
            for k, label in keys:
                C = np.array([r[k] for r in rows])
                print(f"  {label:36s} {slope(A, C):5.2f}   ({fit_slope(A, C):5.2f})")
    print(f"\nload average after: {load_average()}")


if __name__ == "__main__":
    main()
