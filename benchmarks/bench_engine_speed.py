"""Real-time factor of the same sampled 1 kHz loop on Drake's 1 ms discrete plant and on
MuJoCo's (``safl simulate --sampled 1e-3 --engine drake|mujoco``), repeated and alternated
so that a slow phase of the shared machine shows up on both engines alike.

For each scenario of ``safl study engines`` (``analysis/studies/named.py:ENGINE_SCENARIOS``) and
each controller: ``--runs`` rounds of (Drake, MuJoCo), each run on a freshly built loop of
``--duration`` simulated seconds (the real-time factor is that of ``AdvanceTo``, as the CLI
reports it; building is not timed). Prints each pair and the medians, the ratio MuJoCo /
Drake of the medians, and the load average before and after.

Usage::

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_engine_speed.py [--runs 3] [--duration 10] \
        [--scenarios panda-redundant,own-arm:z1] [--controllers afl,pd]
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import statistics  # noqa: E402

from safl.analysis.runs.montecarlo import run_metrics  # noqa: E402
from safl.analysis.studies.named import ENGINE_SCENARIOS, _engine_scenario  # noqa: E402


def realtime_factors(name: str, controller: str, runs: int, duration: float) -> dict:
    """``{"drake discrete": [...], "mujoco": [...]}``: the real-time factors of ``runs`` alternated rounds."""
    out = {"drake discrete": [], "mujoco": []}
    for _ in range(runs):
        for loop in out:
            m = run_metrics(_engine_scenario(name, controller, loop, duration, 1e-3), reuse=False)
            if not m["bounded"]:
                raise RuntimeError(f"{name} {controller} {loop}: {m['error']}")
            out[loop].append(m["realtime_factor"])
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--controllers", default="afl,pd,computed-torque")
    ap.add_argument("--scenarios", default=",".join(ENGINE_SCENARIOS))
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()}")
    print("| scenario | controller | Drake discrete RTF (runs) | MuJoCo RTF (runs) | median ratio MuJoCo/Drake |")
    print("|---|---|---|---|---|")
    for name in args.scenarios.split(","):
        for ctrl in args.controllers.split(","):
            f = realtime_factors(name, ctrl, args.runs, args.duration)
            d, m = (statistics.median(f[k]) for k in ("drake discrete", "mujoco"))
            dr, mr = (", ".join(f"{v:.3g}" for v in f[k]) for k in ("drake discrete", "mujoco"))
            print(f"| {name} | {ctrl} | {d:.3g} ({dr}) | {m:.3g} ({mr}) | {m / d:.3f} |")
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
