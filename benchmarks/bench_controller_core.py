"""Controller-core costs: microseconds per derivative evaluation of the task-space
controller for several (n, m), and the implicit integrator's Jacobian schemes.

Part 1 (``--part eval``): a spatial serial chain of n revolute joints (axes z, y, y, x,
y, x, y, ...) built here, task coordinates the first m world axes of the last link's
origin, the AFL compensator with Lambda = 3 MFs per input. For each (n, m) the
controller's time derivatives are evaluated at a fixed context with a new plant state
each call (so the kinematics memo misses), float (compiled path) and AutoDiffXd (numpy
path, one evaluation is enough to show the ratio). Known-Jacobian law for n = m,
redundant law (Appendix A, subtask off) for n > m.

Part 2 (``--part jacobian``): one Jacobian of the paper scenario's closed loop by forward
differences (what Drake's implicit integrators do by default) against one AutoDiffXd
evaluation of the converted diagram. pydrake 1.51 does not bind
``ImplicitIntegrator::set_jacobian_computation_scheme`` (nor ``SimulatorConfig`` a field
for it), so the integrator itself cannot be switched to the automatic Jacobian from
Python; this compares the two ways of computing the same matrix, and prints the float
run's evaluation count for scale.

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_controller_core.py``.
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from pydrake.autodiffutils import AutoDiffXd  # noqa: E402
from pydrake.multibody.parsing import Parser  # noqa: E402
from pydrake.multibody.plant import MultibodyPlant  # noqa: E402
from safl.systems.control.compensators import SelfAdjustingFuzzy  # noqa: E402
from safl.systems.control.config import AflConfig  # noqa: E402
from safl.systems.control.controller import TaskSpaceController  # noqa: E402
from safl.systems.control.laws import KnownJacobianLaw  # noqa: E402
from safl.systems.control.redundant import RedundantLaw  # noqa: E402
from safl.systems.tasks.kinematics import EndEffectorKinematics  # noqa: E402

AXES = ["0 0 1", "0 1 0", "0 1 0", "1 0 0", "0 1 0", "1 0 0", "0 1 0"]
SIZES = [(2, 2), (3, 2), (3, 3), (6, 3), (7, 3)]


def chain_urdf(n: int) -> str:
    links = ['<link name="l0"/>']
    joints = []
    for k in range(1, n + 1):
        links.append(
            f'<link name="l{k}"><inertial><origin xyz="0 0 0.1"/><mass value="1"/>'
            f'<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>'
        )
        joints.append(
            f'<joint name="j{k}" type="revolute"><parent link="l{k - 1}"/><child link="l{k}"/>'
            f'<origin xyz="0 0 {0.0 if k == 1 else 0.25}"/><axis xyz="{AXES[(k - 1) % len(AXES)]}"/>'
            f'<limit lower="-3" upper="3" effort="100" velocity="10"/></joint>'
        )
    return f'<?xml version="1.0"?><robot name="chain{n}">{"".join(links)}{"".join(joints)}</robot>'


def make_controller(n: int, m: int, T=float):
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(chain_urdf(n), "urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("l0"))
    plant.Finalize()
    joints = [plant.GetJointByName(f"j{k}") for k in range(1, n + 1)]
    kin = EndEffectorKinematics(plant, joints, plant.GetFrameByName(f"l{n}"), (0.0, 0.0, 0.2), tuple(range(m)))
    cfg = dc.replace(AflConfig(), K_r=[20.0] * n, alpha=[8.0] * m, rules_per_input=[3] * m)
    law = KnownJacobianLaw(cfg, n, m) if n == m else RedundantLaw(cfg, kin)
    comp = SelfAdjustingFuzzy(cfg, n, m)
    ctrl = TaskSpaceController(kin, law, comp, cfg.K_r, seed=1)
    return ctrl if T is float else ctrl.ToAutoDiffXd()


def eval_cost(n: int, m: int, calls: int, rng) -> tuple[int, float, float]:
    ctrl = make_controller(n, m)
    ctx = ctrl.CreateDefaultContext()
    q0 = np.full(n, 0.4) + 0.3 * np.arange(n) / n
    states = [np.concatenate([q0 + rng.normal(scale=0.05, size=n), rng.normal(scale=0.1, size=n)]) for _ in range(64)]
    desired = np.concatenate([ctrl.kinematics.measure(states[0]).x + 0.01, np.zeros(2 * m)])
    sp, dp = ctrl.get_input_port_estimated_state(), ctrl.get_input_port_desired_trajectory()
    dp.FixValue(ctx, desired)
    der = ctrl.AllocateTimeDerivatives()
    for k in range(50):  # warm up (JIT cache load)
        sp.FixValue(ctx, states[k % 64])
        ctrl.CalcTimeDerivatives(ctx, der)
    t0 = time.perf_counter()
    for k in range(calls):
        sp.FixValue(ctx, states[k % 64])
        ctrl.CalcTimeDerivatives(ctx, der)
    t_float = (time.perf_counter() - t0) / calls
    ad = ctrl.ToAutoDiffXd()
    ctx_ad = ad.CreateDefaultContext()
    ctx_ad.SetTimeStateAndParametersFrom(ctx)
    ad.get_input_port_estimated_state().FixValue(ctx_ad, states[0].astype(object) * AutoDiffXd(1.0))
    ad.get_input_port_desired_trajectory().FixValue(ctx_ad, desired.astype(object) * AutoDiffXd(1.0))
    der_ad = ad.AllocateTimeDerivatives()
    reps = 3
    t0 = time.perf_counter()
    for _ in range(reps):
        ctx_ad.SetContinuousState(ctx.get_continuous_state_vector().CopyToVector().astype(object) * AutoDiffXd(1.0))
        ad.CalcTimeDerivatives(ctx_ad, der_ad)
    t_ad = (time.perf_counter() - t0) / reps
    return ctrl.num_estimates, t_float, t_ad


def jacobian_costs(duration: float, reps: int = 3):
    """Cost of one closed-loop Jacobian at t = 1 s of the paper run: forward finite
    differences (Drake's default for the implicit integrators: N + 1 float evaluations,
    N = number of continuous states) against one AutoDiffXd evaluation with N partials.
    Also the whole float run (Radau3 default settings) for its evaluation count. The
    measurement itself is ``bench_jacobian_scheme.jacobian_costs`` (CPU time)."""
    from safl.models.scenarios.io import load_scenario

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_jacobian_scheme import jacobian_costs as _jacobian_costs  # the one FD-vs-AD measurement
    from bench_jacobian_scheme import radau_run

    sc = dc.replace(load_scenario("known-jacobian"), duration_s=1.0)
    _, _, loop, sim = radau_run(sc)  # to t = 1 s
    t_fd, t_ad, err, N = _jacobian_costs(loop, sim.get_context(), reps)
    cpu, stats, _, _ = radau_run(dc.replace(sc, duration_s=duration))  # the whole float run
    return (
        N,
        t_fd,
        t_ad,
        err,
        int(stats["integrator_num_derivative_evaluations"]),
        int(stats["integrator_num_steps_taken"]),
        cpu,
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--part", choices=["eval", "jacobian", "all"], default="all")
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--duration", type=float, default=60.0)
    args = ap.parse_args()
    print(f"load average: {os.getloadavg()}")
    if args.part in ("eval", "all"):
        rng = np.random.default_rng(0)
        print("\n(n, m) | states | float us/eval | AutoDiffXd ms/eval")
        for n, m in SIZES:
            ns, tf, ta = eval_cost(n, m, args.calls, rng)
            print(f"({n}, {m}) | {ns} | {1e6 * tf:.1f} | {1e3 * ta:.1f}")
    if args.part in ("jacobian", "all"):
        N, t_fd, t_ad, err, evals, steps, cpu = jacobian_costs(args.duration)
        print(f"\nclosed-loop Jacobian (known-jacobian, t = 1 s, N = {N} states):")
        print(f"  forward differences ({N + 1} float evaluations): {1e3 * t_fd:.1f} ms")
        print(f"  AutoDiffXd (one evaluation, {N} partials):        {1e3 * t_ad:.1f} ms  (ratio {t_ad / t_fd:.1f}x)")
        print(f"  max |A_ad - A_fd| / max |A_ad| = {err:.2e}")
        print(
            f"Radau3 default run, {args.duration:g} s: {evals} derivative evaluations, {steps} steps, {cpu:.2f} s CPU"
        )
    print(f"load average: {os.getloadavg()}")


if __name__ == "__main__":
    main()
