"""Speed and accuracy of a user's arm as shipped (no rotor inertia): the options measured.

The arm is ``models/scenarios/own-arm/xarm7.yaml`` (or ``--config``): the xArm7 of
example-robot-data, whose wrist (joint damping 2 N m s/rad over ``M_77 ~ 1.4e-4`` kg m^2:
a time constant near 70 us) makes a continuous plant stiff. Each option is the example
file plus a few overrides, run as ``safl simulate --config FILE --json`` in a fresh
interpreter ``--runs`` times (median quoted); the accuracy column compares its
``max_e_norm_after_10s`` with the tight reference (a plant step of 0.25 ms under the same
1 kHz controller), and its ``int_e2`` relative to the reference's.

Options:

- ``discrete-1ms``: the example as it is (discrete plant at 1 ms, controller at 1 kHz);
- ``discrete-0.25ms``: the tight reference;
- ``continuous-rk3``: continuous plant, the controller sampled at 1 kHz, RK3 between
  samples (the Simulator's default scheme);
- ``continuous-rk3-inertia``: the same with a reflected rotor inertia of 0.1 / 0.025
  kg m^2 on the large / wrist joints (the presets' assumption), for comparison.

Usage::

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_own_arm.py [--runs 3] [--duration 20]
        [--options discrete-1ms,discrete-0.25ms,continuous-rk3]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "own_arm" / "xarm7.yaml"

#: option -> the YAML appended to the example file (later keys replace the file's)
OPTIONS = {
    "discrete-1ms": "",
    "discrete-0.25ms": "robot_time_step: 0.00025\n",
    "continuous-rk3": "robot_time_step: 0.0\nsimulator: {integration_scheme: runge_kutta3, accuracy: 0.001}\n",
    "continuous-rk3-inertia": (
        "robot_time_step: 0.0\nreflected_inertia: [0.1, 0.1, 0.1, 0.1, 0.025, 0.025, 0.025]\n"
        "simulator: {integration_scheme: runge_kutta3, accuracy: 0.001}\n"
    ),
}


def option_file(base: Path, option: str, folder: Path) -> Path:
    """The example with the option's overrides (robot keys merged into its robot block)."""
    text = base.read_text()
    extra = OPTIONS[option]
    lines = []
    for line in extra.splitlines():
        if line.startswith("robot_time_step:"):
            text = text.replace("  time_step: 0.001", f"  time_step: {line.split(':', 1)[1].strip()}")
        elif line.startswith("reflected_inertia:"):
            text = text.replace("  end_effector_frame:", f"  {line}\n  end_effector_frame:", 1)
        else:
            lines.append(line)
    path = folder / f"{option}.yaml"
    path.write_text(text + "\n".join(lines) + "\n")
    return path


def run(config: Path, duration: float) -> dict:
    """One ``safl simulate --config`` in a fresh interpreter; its metrics."""
    safl = Path(sys.executable).with_name("safl")
    out = subprocess.run(
        [str(safl), "simulate", "--config", str(config), "--duration", str(duration), "--no-plots", "--json"],
        capture_output=True,
        text=True,
        check=True,
        cwd=tempfile.gettempdir(),
    )
    return json.loads(out.stdout)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--config", type=Path, default=EXAMPLE)
    parser.add_argument("--options", default=",".join(OPTIONS))
    parser.add_argument(
        "--continuous-duration", type=float, default=2.0, help="simulated time of the continuous options [s] (slow)"
    )
    args = parser.parse_args()
    options = args.options.split(",")
    print(f"load average before: {os.getloadavg()[0]:.2f}; {args.config.name}, {args.duration:g} s, {args.runs} runs")
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        for option in options:
            path = option_file(args.config, option, Path(tmp))
            duration = args.continuous_duration if option.startswith("continuous") else args.duration
            count = 1 if option == "discrete-0.25ms" or option.startswith("continuous") else args.runs
            runs = [run(path, duration) for _ in range(count)]
            rows[option] = (statistics.median(r["realtime_factor"] for r in runs), runs[0])
    ref = rows.get("discrete-0.25ms", (None, None))[1]
    print("| option | realtime factor (median) | max |e| after 10 s [mm] | int_e2 vs the 0.25 ms reference |")
    print("|---|---|---|---|")
    for option, (rtf, m) in rows.items():
        same = ref is not None and m["sim_time_s"] == ref["sim_time_s"]
        rel = f"{(m['int_e2'] - ref['int_e2']) / ref['int_e2']:+.2e}" if same else f"({m['sim_time_s']:g} s run)"
        peak = m["max_e_norm_after_10s"]
        print(f"| {option} | {rtf:.3g} | {'-' if peak is None else f'{1e3 * peak:.3f}'} | {rel} |")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
