"""The battery of arms (analysis/studies/arm_battery.py): every fixed-base arm of
example-robot-data and the generated family, each from a robot block naming only the URDF
and the end-effector frame, AFL and PD-only on the default circle for 20 s. Prints the table
(mass, reach, q0 source, errors, real-time factor), the worst row and the median real-time
factor.

    .venv/bin/python benchmarks/arm_battery.py [--real-only | --generated-only] [--only NAME ...]
        [--seed N]

``--seed`` other than the family's (29) builds a held-out family: arms the rule's constants
were not chosen on (docs/own-arm.md).
"""

from __future__ import annotations

import argparse
import json
import logging
import tempfile
import warnings
from pathlib import Path

import numpy as np
from safl.analysis.studies import arm_battery as ab


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--real-only", action="store_true")
    p.add_argument("--generated-only", action="store_true")
    p.add_argument("--only", nargs="*", default=None)
    p.add_argument("--duration", type=float, default=20.0)
    p.add_argument("--seed", type=int, default=ab.GENERATED_SEED, help="the generated family's seed")
    p.add_argument("--jsonl", default=None, help="append each row as JSON to this file")
    a = p.parse_args()
    logging.getLogger("safl").setLevel(logging.ERROR)
    warnings.simplefilter("ignore")
    folder = Path(tempfile.mkdtemp(prefix="arm-battery-"))
    arms = [] if a.generated_only else [(lbl, u, f) for lbl, u, f in ab.REAL_ARMS]
    if not a.real_only:
        arms += [(lbl, u, f) for lbl, u, f, _ in ab.write_generated(folder / "urdf", seed=a.seed)]
    if a.only:
        arms = [x for x in arms if x[0] in a.only]
    rows = []
    for label, urdf, frame in arms:
        try:
            row = ab.run_arm(label, urdf, frame, folder, a.duration)
        except Exception as err:  # noqa: BLE001 - a refused arm is a row of the table
            print(f"{label}: refused: {' '.join(str(err).split())[:300]}", flush=True)
            continue
        rows.append(row)
        print(json.dumps(row), flush=True)
        if a.jsonl:
            with open(a.jsonl, "a") as fh:
                fh.write(json.dumps(row) + "\n")
    print(ab.format_table(rows))
    if rows:
        worst = max(rows, key=lambda r: (r["afl_error_m"] or np.inf) / r["bound_m"])
        print(f"worst row (AFL error / bound): {worst['arm']}: {worst['afl_error_m']} m of {worst['bound_m']:.4g} m")
        print(f"median real-time factor (AFL): {np.median([r['afl_rtf'] or 0 for r in rows]):.2f}")
        print(f"passed: {sum(r['pass'] for r in rows)} / {len(rows)} (refused: {len(arms) - len(rows)})")


if __name__ == "__main__":
    main()
