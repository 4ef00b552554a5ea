"""Monte Carlo speed-up: the same seeds on 2 worker processes vs 1 (a benchmark, not a test).

    /work/venv/bin/python benchmarks/bench_montecarlo.py [--seeds 8] [--duration 20] [--out DIR]

Runs ``safl.analysis.runs.montecarlo.run_study`` on the ``known-jacobian`` scenario twice into
fresh folders (1 worker, then 2), checks that the per-seed records are identical apart
from ``wall_time_s``, and prints the wall times and the speed-up. The machine's load
average before and after is printed too: the speed-up is only meaningful on an otherwise
idle machine with at least 2 cores.
"""

import argparse
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

from safl.analysis.runs import montecarlo as mc
from safl.models.scenarios.io import load_scenario


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--scenario", default="known-jacobian")
    ap.add_argument("--out", help="folder for the two studies (default: a temporary one, removed)")
    args = ap.parse_args()
    root = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench-mc-"))
    sc = load_scenario(args.scenario)
    sc.duration_s = args.duration
    walls, recs = {}, {}
    load0 = os.getloadavg()
    for k in (1, 2):
        out = root / f"workers{k}"
        if out.exists():
            shutil.rmtree(out)
        t0 = time.perf_counter()
        mc.run_study(sc, args.seeds, workers=k, out=out, progress=False)
        walls[k] = time.perf_counter() - t0
        recs[k] = {
            r["seed"]: {kk: v for kk, v in r.items() if kk != "wall_time_s"} for r in mc.read_runs(out / mc.RUNS_FILE)
        }
    identical = recs[1] == recs[2]
    result = {
        "scenario": args.scenario,
        "seeds": args.seeds,
        "duration_s": args.duration,
        "wall_1_worker_s": walls[1],
        "wall_2_workers_s": walls[2],
        "speedup": walls[1] / walls[2],
        "identical_per_seed_results": identical,
        "cpu_count": os.cpu_count(),
        "loadavg_before": load0,
        "loadavg_after": os.getloadavg(),
    }
    print(json.dumps(result, indent=2))
    if not args.out:
        shutil.rmtree(root)
    return 0 if identical else 1


if __name__ == "__main__":
    raise SystemExit(main())
