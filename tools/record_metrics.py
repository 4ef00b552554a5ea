"""Record (or compare) the figures a refactor must not change.

Runs, through the command line only (so the script survives a change of the package's
layout): every committed scenario with ``afl`` and ``pd`` for ``--duration`` s, every spatial
scenario on MuJoCo, ``safl reproduce``'s Table II, and the drive's in-process lock-step run
(``safl.analysis.robot_run.run_in_process`` or its new home). Timing figures (real-time
factor, wall time, latencies) are left out: they are not the code's numbers.

    python tools/record_metrics.py record --out before.json
    python tools/record_metrics.py compare before.json after.json   # exit 1 on any difference
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = sorted(p.stem for p in ROOT.glob("**/scenarios/*.yaml") if ".venv" not in p.parts)
SPATIAL = [s for s in SCENARIOS if s.startswith(("panda", "ur5"))]
TIMING = ("realtime_factor", "wall_time", "_us", "latency", "elapsed", "derivative_evaluations")
SAFL = str(Path(sys.executable).with_name("safl"))


def _untimed(d):
    if isinstance(d, dict):
        return {k: _untimed(v) for k, v in d.items() if not any(t in k for t in TIMING)}
    return d


def _simulate(args: list[str]) -> dict:
    with tempfile.TemporaryDirectory() as out:
        r = subprocess.run(
            [SAFL, "simulate", *args, "--json", "--no-plots", "--out", out], capture_output=True, text=True
        )
    if r.returncode != 0:
        return {"exit": r.returncode, "stderr": r.stderr.strip().splitlines()[-1:]}
    return _untimed(json.loads(r.stdout))


LOCKSTEP = """
import json, sys
try:
    from safl.analysis.robot_run import drive_metrics, run_in_process
except ImportError:
    from safl.analysis.runs.robot_run import drive_metrics, run_in_process
from safl.models.scenario import load_scenario
sc = load_scenario("panda-redundant")
drive, _ = run_in_process(sc, 12.0)
m = drive_metrics(drive)
print(json.dumps({k: v for k, v in m.items()}, default=str))
"""


def record(duration: float, jobs: int) -> dict:
    cases = {}
    for s in SCENARIOS:
        for c in ("afl", "pd"):
            cases[f"{s}/{c}"] = ["--scenario", s, "--controller", c, "--duration", str(duration)]
    for s in SPATIAL:
        cases[f"{s}/afl/mujoco"] = ["--scenario", s, "--duration", str(duration), "--engine", "mujoco"]
    rec = {}
    with ThreadPoolExecutor(jobs) as pool:
        for key, res in zip(cases, pool.map(_simulate, cases.values())):
            rec[key] = res
            print(key, "ok" if "exit" not in res else res, file=sys.stderr, flush=True)
    with tempfile.TemporaryDirectory() as out:
        r = subprocess.run(
            [SAFL, "reproduce", "--out", out, "--duration", str(duration)], capture_output=True, text=True
        )
        rec["reproduce/exit"] = r.returncode
        for name in ("table2.csv", "runs.csv"):
            p = Path(out) / name
            if p.exists():
                rows = list(csv.DictReader(p.open()))
                rec[f"reproduce/{name}"] = [_untimed(row) for row in rows]
    r = subprocess.run([sys.executable, "-c", LOCKSTEP], capture_output=True, text=True, cwd=tempfile.gettempdir())
    rec["drive/lockstep"] = (
        _untimed(json.loads(r.stdout)) if r.returncode == 0 else {"exit": r.returncode, "err": r.stderr[-500:]}
    )
    return rec


def compare(a: dict, b: dict) -> list[str]:
    diffs = []
    for k in sorted(set(a) | set(b)):
        if a.get(k) != b.get(k):
            diffs.append(f"{k}: {json.dumps(a.get(k))[:300]} != {json.dumps(b.get(k))[:300]}")
    return diffs


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record")
    r.add_argument("--out", required=True)
    r.add_argument("--duration", type=float, default=10.0)
    r.add_argument("--jobs", type=int, default=2)
    c = sub.add_parser("compare")
    c.add_argument("before")
    c.add_argument("after")
    args = ap.parse_args()
    if args.cmd == "record":
        Path(args.out).write_text(json.dumps(record(args.duration, args.jobs), indent=1, sort_keys=True))
        return 0
    diffs = compare(json.loads(Path(args.before).read_text()), json.loads(Path(args.after).read_text()))
    print("\n".join(diffs) or "bit-identical: every recorded figure is equal")
    return 1 if diffs else 0


if __name__ == "__main__":
    raise SystemExit(main())
