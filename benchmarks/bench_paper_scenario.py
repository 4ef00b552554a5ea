"""Benchmark of the Section VI paper scenario (known Jacobian, 60 s simulated).

Prints a table of

- the closed loop: wall time (median of ``repeats`` runs), real-time factor, derivative
  evaluations (they include the evaluations spent on Radau's finite-difference
  Jacobians), for the AFL controller and the PD baseline;
- the controller's cost per evaluation: a loop of ``output Eval`` (actuation) +
  ``CalcTimeDerivatives`` on a controller context whose inputs and state change at every
  call (so the cache entry is recomputed each time, as in a simulation);
- the bare math per call: ``kinematics.measure`` (plant kinematics), ``law.evaluate``
  ((7)-(10)) and ``compensator.evaluate`` (the fuzzy network and (15)-(18)), outside
  Drake's system framework; also ``compensator.evaluate_numpy`` when the compensator has
  a compiled default backend.

Wall-clock numbers depend on the machine and its load; they are reported, never tested.

Usage::

    python benchmarks/bench_paper_scenario.py [--repeats 3] [--duration 60] [--calls 3000] [--json]
"""

import argparse
import json
import statistics
import subprocess
import time
from pathlib import Path

import numpy as np
from safl.analysis.runs.metrics import compute_metrics
from safl.analysis.runs.simulation import simulate
from safl.models.assembly.closed_loop import build_closed_loop
from safl.models.scenarios.io import load_scenario


def _per_call_us(fn, calls: int) -> float:
    """Median over 5 blocks of the mean time per call [us]."""
    blocks = []
    per_block = max(calls // 5, 1)
    fn(0)  # warm-up (JIT, caches)
    for b in range(5):
        t0 = time.perf_counter()
        for k in range(per_block):
            fn(b * per_block + k)
        blocks.append((time.perf_counter() - t0) / per_block * 1e6)
    return statistics.median(blocks)


def bench_closed_loop(controller: str, duration: float, repeats: int) -> dict:
    """Median wall time of ``repeats`` runs of the committed scenario."""
    runs = []
    for _ in range(repeats):
        s = load_scenario("known-jacobian")
        s.controller = controller
        s.duration_s = duration
        res = simulate(s)
        runs.append(compute_metrics(res))
    walls = [m["wall_time_s"] for m in runs]
    med = statistics.median(walls)
    m0 = runs[0]
    return {
        "controller": controller,
        "sim_time_s": m0["sim_time_s"],
        "wall_time_s_median": med,
        "wall_time_s_all": walls,
        "realtime_factor": m0["sim_time_s"] / med,
        "derivative_evaluations": m0["derivative_evaluations"],
        "wall_per_derivative_us": med / m0["derivative_evaluations"] * 1e6,
        "max_e_norm_after_10s": m0["max_e_norm_after_10s"],
        "int_e2": m0["int_e2"],
        "int_tau2": m0["int_tau2"],
    }


def _sample_inputs(loop, rng, count: int):
    """Plant states near the paper trajectory and desired values of (50)."""
    plant = loop.plant
    nq = plant.num_positions()
    traj = loop.trajectory
    states, desired, times = [], [], []
    for k in range(count):
        t = 60.0 * k / count
        q = np.array([0.0, np.pi / 2]) + rng.normal(scale=0.2, size=2)
        v = rng.normal(scale=0.05, size=2)
        x = np.zeros(plant.num_multibody_states())
        for i, j in enumerate(loop.arm.joints):
            x[j.position_start()] = q[i]
            x[nq + j.velocity_start()] = v[i]
        states.append(x)
        desired.append(np.concatenate(traj.evaluate(t)))
        times.append(t)
    return states, desired, times


def bench_controller(controller: str, calls: int, seed: int = 0) -> dict:
    """Per-call cost of the controller system and of its bare math [us]."""
    s = load_scenario("known-jacobian")
    s.controller = controller
    loop = build_closed_loop(s)
    ctrl = loop.controller
    rng = np.random.default_rng(seed)
    states, desired, times = _sample_inputs(loop, rng, 64)
    theta0 = ctrl.initial_estimates()
    thetas = [theta0 + 1e-3 * rng.standard_normal(theta0.size) for _ in range(64)]

    ctx = ctrl.CreateDefaultContext()
    state_in = ctrl.get_input_port_estimated_state().FixValue(ctx, states[0])
    desired_in = ctrl.get_input_port_desired_trajectory().FixValue(ctx, desired[0])
    derivs = ctrl.AllocateTimeDerivatives()
    actuation = ctrl.get_output_port_actuation()

    def system_call(k):
        i = k % 64
        state_in.GetMutableData().set_value(states[i])  # invalidates the cache entry
        desired_in.GetMutableData().set_value(desired[i])
        if ctrl.num_estimates:
            ctx.SetContinuousState(thetas[i])
        ctx.SetTime(times[i])
        actuation.Eval(ctx)
        ctrl.CalcTimeDerivatives(ctx, derivs)

    m = ctrl.num_task
    meas = [ctrl.kinematics.measure(x) for x in states]
    nc = ctrl.compensator.num_states
    law = ctrl.law
    comp = ctrl.compensator

    def measure_call(k):
        ctrl.kinematics.measure(states[k % 64])

    def law_call(k):
        i = k % 64
        d = desired[i]
        law.evaluate(meas[i], d[:m], d[m : 2 * m], thetas[i][nc:], times[i])

    laws_out = [
        law.evaluate(meas[i], desired[i][:m], desired[i][m : 2 * m], thetas[i][nc:], times[i]) for i in range(64)
    ]
    chis = [np.concatenate([meas[i].x, meas[i].xdot, desired[i]]) for i in range(64)]

    def comp_call(k):
        i = k % 64
        comp.evaluate(thetas[i][:nc], chis[i], laws_out[i].r)

    def math_call(k):  # law + compensator + torque, as in the cache entry
        i = k % 64
        d = desired[i]
        lo = law.evaluate(meas[i], d[:m], d[m : 2 * m], thetas[i][nc:], times[i])
        chi = np.concatenate([meas[i].x, meas[i].xdot, d])
        u, _ = comp.evaluate(thetas[i][:nc], chi, lo.r)
        return lo.J_e.T @ lo.e + ctrl.K_r * lo.r + u  # (15)

    out = {
        "controller": controller,
        "system_eval_plus_derivatives_us": _per_call_us(system_call, calls),
        "kinematics_measure_us": _per_call_us(measure_call, calls),
        "law_evaluate_us": _per_call_us(law_call, calls),
        "compensator_evaluate_us": _per_call_us(comp_call, calls),
        "law_plus_compensator_us": _per_call_us(math_call, calls),
        "compensator_backend": getattr(comp, "backend", "numpy"),
    }
    if hasattr(comp, "evaluate_numpy") and getattr(comp, "backend", "numpy") != "numpy":
        out["compensator_evaluate_numpy_us"] = _per_call_us(
            lambda k: comp.evaluate_numpy(thetas[k % 64][:nc], chis[k % 64], laws_out[k % 64].r), calls
        )
    return out


def _git_revision() -> str:
    root = Path(__file__).resolve().parents[1]
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=root,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        return rev + (" (working tree modified)" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def run_benchmark(repeats: int = 3, duration: float = 60.0, calls: int = 3000) -> dict:
    """All measurements as a dict (see module docstring)."""
    return {
        "revision": _git_revision(),
        "closed_loop": [bench_closed_loop(c, duration, repeats) for c in ("afl", "pd")],
        "per_call": [bench_controller(c, calls) for c in ("afl", "pd")],
    }


def format_table(result: dict) -> str:
    lines = [f"safl paper scenario benchmark, revision {result['revision']}", ""]
    cl = result["closed_loop"]
    lines.append(f"{'closed loop':<38}" + "".join(f"{r['controller']:>14}" for r in cl))
    rows = [
        ("simulated time [s]", "sim_time_s", "{:.1f}"),
        ("wall time, median [s]", "wall_time_s_median", "{:.3f}"),
        ("real-time factor", "realtime_factor", "{:.1f}"),
        ("derivative evaluations", "derivative_evaluations", "{:d}"),
        ("wall per derivative evaluation [us]", "wall_per_derivative_us", "{:.1f}"),
        ("max |e| after 10 s [m]", "max_e_norm_after_10s", "{:.4e}"),
        ("int |e|^2 dt [m^2 s]", "int_e2", "{:.6e}"),
        ("int |tau|^2 dt [N^2 m^2 s]", "int_tau2", "{:.6e}"),
    ]
    for label, key, fmt in rows:
        lines.append(
            f"  {label:<36}" + "".join(f"{(fmt.format(r[key]) if r[key] is not None else '-'):>14}" for r in cl)
        )
    lines.append(
        "  wall times of the repeats [s]:  "
        + "; ".join(f"{r['controller']}: " + ", ".join(f"{w:.3f}" for w in r["wall_time_s_all"]) for r in cl)
    )
    lines.append("")
    pc = result["per_call"]
    lines.append(f"{'per call [us]':<38}" + "".join(f"{r['controller']:>14}" for r in pc))
    rows = [
        ("controller Eval + CalcTimeDerivatives", "system_eval_plus_derivatives_us"),
        ("kinematics.measure (plant kinematics)", "kinematics_measure_us"),
        ("law.evaluate (7)-(10)", "law_evaluate_us"),
        ("compensator.evaluate (13)-(18)", "compensator_evaluate_us"),
        ("law + compensator + torque (15)", "law_plus_compensator_us"),
        ("compensator.evaluate_numpy", "compensator_evaluate_numpy_us"),
    ]
    for label, key in rows:
        if any(key in r for r in pc):
            lines.append(f"  {label:<36}" + "".join(f"{(f'{r[key]:.1f}' if key in r else '-'):>14}" for r in pc))
    lines.append("  compensator backend: " + ", ".join(f"{r['controller']}: {r['compensator_backend']}" for r in pc))
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--calls", type=int, default=3000)
    parser.add_argument("--json", action="store_true", help="print the raw measurements as JSON too")
    args = parser.parse_args(argv)
    if args.repeats < 1 or args.calls < 5 or not args.duration > 0:
        parser.error("need --repeats >= 1, --calls >= 5, --duration > 0")
    result = run_benchmark(args.repeats, args.duration, args.calls)
    print(format_table(result))
    if args.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
