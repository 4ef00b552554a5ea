"""Whole-process time of ``safl simulate --scenario known-jacobian --json``, phase by phase.

Each measurement runs in a fresh interpreter (as a user's command does):

- ``interpreter``: ``python -c pass``;
- ``cli command``: the real command, ``python -m``-style through ``safl.cli.main`` (wall);
- ``phases``: the same steps as ``safl.cli.run_simulate``, timed one by one in a fresh
  process: importing the CLI, importing the simulation/metrics/report modules (pydrake,
  matplotlib), loading the scenario, ``simulate`` (diagram build, numba kernels loaded from
  the on-disk cache on first use, the integration itself = ``wall_time_s``, the fine-grid
  error reconstruction), ``compute_metrics``, ``write_run_outputs`` (the figures) and the
  JSON.

Usage::

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_process.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

PHASES = r"""
import time, json, sys
T = [("start", time.perf_counter())]
def mark(name): T.append((name, time.perf_counter()))
import safl.cli
mark("import safl.cli (scenario loader, pydrake yaml)")
from safl.analysis.runs.metrics import compute_metrics
from safl.analysis.runs.simulation import simulate
from safl.systems.control.factory import CONTROLLERS
mark("import simulation + metrics (pydrake systems, multibody)")
from safl.analysis.runs.report import write_run_outputs
mark("import report (matplotlib)")
from safl.models.scenarios.io import load_scenario
sc = load_scenario("known-jacobian")
mark("load scenario")
import safl.systems.control.plans as k
k.warm_up()
mark("numba kernels: import + load from the on-disk cache")
res = simulate(sc, progress=lambda t: None)
mark("simulate() total")
m = compute_metrics(res)
mark("compute_metrics")
from pathlib import Path
paths = write_run_outputs(res, Path(sys.argv[1]))
mark("write_run_outputs (figures)")
(Path(sys.argv[1]) / "metrics.json").write_text(json.dumps(m, indent=2)); s = json.dumps(m)
mark("metrics.json + JSON")
out = {name: T[i + 1][1] - T[i][1] for i, (name, _) in enumerate(T[1:])}
out["  of which integration (wall_time_s)"] = res.wall_time_s
out["  figures written"] = len(paths)
print(json.dumps(out))
"""


def _run(cmd: list[str], env: dict) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, capture_output=True, text=True)
    return time.perf_counter() - t0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args(argv)
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    py = sys.executable
    with tempfile.TemporaryDirectory() as out:
        interp = [_run([py, "-c", "pass"], env) for _ in range(args.repeats)]
        cli = [
            _run(
                [
                    py,
                    "-c",
                    "import sys; from safl.cli import main; sys.exit(main())",
                    "simulate",
                    "--scenario",
                    "known-jacobian",
                    "--json",
                    "--out",
                    out,
                ],
                env,
            )
            for _ in range(args.repeats)
        ]
        phases = []
        for _ in range(args.repeats):
            r = subprocess.run([py, "-c", PHASES, out], env=env, check=True, capture_output=True, text=True)
            phases.append(json.loads(r.stdout.strip().splitlines()[-1]))
    with open("/proc/loadavg") as f:
        load = " ".join(f.read().split()[:3])
    print(f"load average {load} (2 cores, shared); medians of {args.repeats} fresh processes")
    print(f"{'interpreter start (python -c pass)':58s} {statistics.median(interp):7.3f} s")
    print(f"{'safl simulate --scenario known-jacobian --json (wall)':58s} {statistics.median(cli):7.3f} s")
    print("phases (one fresh process each):")
    for key in phases[0]:
        vals = [ph[key] for ph in phases]
        unit = "" if "figures written" in key else " s"
        print(f"  {key:56s} {statistics.median(vals):7.3f}{unit}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
