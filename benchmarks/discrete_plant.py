"""How to integrate the controller beside a discrete plant (time_step = 1 ms): real-time
factor and figures of merit of each design against the continuous plant.

Designs (all on the known-Jacobian scenario, same gains and seed):

- ``continuous``: the continuous plant, Radau3 (the reference figures of merit);
- ``radau3``: discrete plant + continuous controller, Radau3 (restarts at every plant step);
- ``rk3``, ``rk2_fixed``, ``euler_fixed``: discrete plant + continuous controller with an
  explicit integrator (RK3 error-controlled, RK2 / explicit Euler at a fixed 1 ms);
- ``sampled``: the committed ``known-jacobian-discrete`` scenario (sampled controller at
  1 kHz, explicit Euler for the quadrature only).

Run: ``OPENBLAS_NUM_THREADS=1 python benchmarks/discrete_plant.py [--duration 20] [--repeats 2]
[--designs ...]``. Prints one line per run and the median real-time factor per design.
"""

from __future__ import annotations

import argparse
import copy

import numpy as np
from pydrake.systems.analysis import SimulatorConfig
from safl.analysis.runs.simulation import simulate
from safl.models.scenarios.io import load_scenario


def design(name: str, duration: float):
    """The scenario of design ``name`` (module docstring)."""
    if name == "sampled":
        s = load_scenario("known-jacobian-discrete")
    else:
        s = load_scenario("known-jacobian")
        if name != "continuous":
            s.robot.time_step = 1e-3
        configs = {
            "continuous": SimulatorConfig(integration_scheme="radau3", accuracy=1e-3, max_step_size=0.5),
            "radau3": SimulatorConfig(integration_scheme="radau3", accuracy=1e-3, max_step_size=0.5),
            "rk3": SimulatorConfig(integration_scheme="runge_kutta3", accuracy=1e-3, max_step_size=0.1),
            "rk2_fixed": SimulatorConfig(
                integration_scheme="runge_kutta2", max_step_size=1e-3, use_error_control=False
            ),
            "euler_fixed": SimulatorConfig(
                integration_scheme="explicit_euler", max_step_size=1e-3, use_error_control=False
            ),
        }
        if name not in configs:
            raise ValueError(f"design: expected one of {sorted(configs) + ['sampled']}, got {name!r}")
        s.simulator = configs[name]
    s = copy.deepcopy(s)
    s.duration_s = duration
    return s


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=20.0)
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument(
        "--designs", nargs="+", default=["continuous", "sampled", "euler_fixed", "rk2_fixed", "rk3", "radau3"]
    )
    a = p.parse_args(argv)
    rtf = {d: [] for d in a.designs}
    fom = {}
    for _ in range(a.repeats):
        for d in a.designs:  # interleaved, so load changes on the machine hit every design alike
            r = simulate(design(d, a.duration))
            rtf[d].append(a.duration / r.wall_time_s)
            fom[d] = (r.int_e2, r.int_tau2)
            print(
                f"{d:>12}: int_e2 {r.int_e2:.6e}  int_tau2 {r.int_tau2:.6e}  evals {r.derivative_evaluations:7d}  "
                f"wall {r.wall_time_s:6.2f} s  real-time factor {rtf[d][-1]:6.2f}",
                flush=True,
            )
    ref = fom.get("continuous")
    print(f"\nmedian real-time factor over {a.repeats} run(s) of {a.duration:g} s; figures vs the continuous plant")
    for d in a.designs:
        rel = (
            ""
            if ref is None
            else (f"  int_e2 {100 * (fom[d][0] / ref[0] - 1):+.3f} %  int_tau2 {100 * (fom[d][1] / ref[1] - 1):+.3f} %")
        )
        print(f"{d:>12}: {np.median(rtf[d]):6.2f}x{rel}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
