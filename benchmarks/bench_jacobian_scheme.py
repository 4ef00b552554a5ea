"""The implicit integrators' Jacobian: Drake's finite-difference default against the
AutoDiff scheme (``jacobian scheme: automatic``), on the paper scenario and on larger
networks (the paper scenario with 5 x 5 and 7 x 7 rules, and panda-redundant).

pydrake 1.51 does not bind ``ImplicitIntegrator.set_jacobian_computation_scheme`` (nor any
implicit integrator class: ``Simulator.get_integrator()`` is an ``IntegratorBase``), so a
run with the AutoDiff Jacobian cannot be made from Python. What is measured instead, per
scenario:

1. a Radau3 run with the default (forward-difference) Jacobian: CPU time, derivative
   evaluations, and from ``GetStatisticsSummary`` the number of Jacobians formed and the
   derivative evaluations spent on them;
2. at the run's final state, the CPU time of forming the closed-loop Jacobian both ways:
   forward differences (N + 1 ``float`` evaluations of the diagram, what Radau3 does) and one
   evaluation of the ``ToAutoDiffXd()`` diagram with N partials (what the automatic scheme
   does), and their agreement;
3. the AutoDiff run's CPU time estimated from (1) and (2): the run's time with each
   Jacobian's finite-difference cost replaced by the AutoDiff cost (the Newton iterations,
   steps and factorizations taken as unchanged: the two Jacobians agree to ~1e-7).

Usage::

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_jacobian_scheme.py [--reps 2]
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import copy  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from pydrake.autodiffutils import InitializeAutoDiff  # noqa: E402
from pydrake.systems.analysis import (  # noqa: E402
    ApplySimulatorConfig,
    Simulator,
    SimulatorConfig,  # noqa: E402
)
from safl.models.assembly.closed_loop import build_closed_loop  # noqa: E402
from safl.models.assembly.controller_side import initial_state
from safl.models.scenarios.io import load_scenario  # noqa: E402

RADAU3 = SimulatorConfig(integration_scheme="radau3", accuracy=1e-3, max_step_size=0.5, use_error_control=True)


def cases():
    """``(label, scenario, duration_s)``: Radau3 at accuracy 1e-3, max step 0.5 s (the paper
    scenario's frozen settings) on every case."""
    out = []
    for rules, duration in (([3, 3], 10.0), ([5, 5], 10.0), ([7, 7], 5.0)):
        sc = load_scenario("known-jacobian")
        sc.gains.rules_per_input = rules
        label = "known-jacobian" + (" (paper)" if rules == [3, 3] else f", {rules[0]} x {rules[1]} rules")
        out.append((label, sc, duration))
    sc = load_scenario("panda-redundant")
    sc.trajectory.smooth_start_s = 0.0  # the smooth start is a float-only Python system
    out.append(("panda-redundant (smooth start off)", sc, 1.0))
    for _, sc, duration in out:
        sc.simulator = copy.deepcopy(RADAU3)
        sc.duration_s = duration
    return out


def radau_run(sc):
    """CPU seconds, the statistics summary (a dict) and the final root context of a Radau3 run."""
    loop = build_closed_loop(sc, log_period_s=sc.duration_s)
    sim = Simulator(loop.diagram)
    ApplySimulatorConfig(sc.simulator, sim)
    ctx = sim.get_mutable_context()
    pc = loop.plant.GetMyMutableContextFromRoot(ctx)
    q0, v0 = initial_state(sc, loop.arm)
    for k, j in enumerate(loop.arm.joints):
        j.set_angle(pc, q0[k])
        j.set_angular_rate(pc, v0[k])
    sim.Initialize()
    c0 = time.process_time()
    sim.AdvanceTo(sc.duration_s)
    cpu = time.process_time() - c0
    stats = dict(sim.get_integrator().GetStatisticsSummary())
    return cpu, stats, loop, sim


def jacobian_costs(loop, context, reps: int):
    """CPU seconds per Jacobian: forward differences and AutoDiffXd; their max relative
    difference; the number of states."""
    d = loop.diagram
    x0 = context.get_continuous_state_vector().CopyToVector()
    N = len(x0)
    work = context.Clone()
    der = d.AllocateTimeDerivatives()

    def f(x):
        work.SetContinuousState(x)
        d.CalcTimeDerivatives(work, der)
        return der.CopyToVector()

    f(x0)
    c0 = time.process_time()
    for _ in range(reps):
        f0 = f(x0)
        A_fd = np.empty((N, N))
        for k in range(N):
            xp = x0.copy()
            h = np.sqrt(np.finfo(float).eps) * max(1.0, abs(x0[k]))
            xp[k] += h
            A_fd[:, k] = (f(xp) - f0) / h
    t_fd = (time.process_time() - c0) / reps
    d_ad = d.ToAutoDiffXd()
    ctx_ad = d_ad.CreateDefaultContext()
    ctx_ad.SetTimeStateAndParametersFrom(context)
    der_ad = d_ad.AllocateTimeDerivatives()
    c0 = time.process_time()
    for _ in range(reps):
        ctx_ad.SetContinuousState(InitializeAutoDiff(x0).reshape(-1))
        d_ad.CalcTimeDerivatives(ctx_ad, der_ad)
        A_ad = np.array([v.derivatives() for v in der_ad.CopyToVector()])
    t_ad = (time.process_time() - c0) / reps
    err = float(np.abs(A_ad - A_fd).max() / np.abs(A_ad).max())
    return t_fd, t_ad, err, N


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--reps", type=int, default=2, help="Jacobians formed per method and case (>= 1)")
    args = ap.parse_args(argv)
    if args.reps < 1:
        ap.error(f"--reps: must be >= 1, got {args.reps}")
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}  (2 cores, shared)\n")
    print(
        "| case | states | sim s | Radau3 CPU s (FD, measured) | derivative evals (for Jacobians) | Jacobians | "
        "ms per Jacobian: FD / AutoDiff (ratio) | FD vs AD | AD run CPU s (estimated) | AD run vs FD run |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for label, sc, duration in cases():
        cpu, stats, loop, sim = radau_run(sc)
        t_fd, t_ad, err, N = jacobian_costs(loop, sim.get_context(), args.reps)
        nj = int(stats["integrator_num_jacobian_evaluations"])
        nd = int(stats["integrator_num_derivative_evaluations"])
        ndj = int(stats["integrator_num_derivative_evaluations_for_jacobian"])
        cpu_ad = cpu - nj * t_fd + nj * t_ad
        print(
            f"| {label} | {N} | {duration:g} | {cpu:.2f} | {nd} ({ndj}) | {nj} | {1e3 * t_fd:.1f} / "
            f"{1e3 * t_ad:.1f} ({t_ad / t_fd:.2f}x) | {err:.1e} | {cpu_ad:.2f} | {cpu_ad / cpu - 1:+.1%} |"
        )
    print(f"\nload average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
