"""Two processes over the UDP loopback bridge: ``safl station`` + ``safl drive`` (issue 22).

Runs ``safl station --once`` and ``safl drive --json`` as two processes on
``--bridge 127.0.0.1:PORT`` for each configuration and prints one markdown row per run:
tracking (``max_e_norm_after_10s``), controller step and status-to-command latency
percentiles (the drive's), the round trip status -> command (the station's clock), stale
command cycles, the station's late cycles and the 1-minute load average
before and after. ``--load N`` starts N ``yes > /dev/null`` processes for the runs ("under
load"; they are stopped at the end). Also prints the reference ``safl simulate`` runs
(1 kHz sampled controller beside a 1 ms discrete plant, ``delay_samples`` 1 and 0).

    .venv/bin/python benchmarks/robot_timing.py --duration 20
    .venv/bin/python benchmarks/robot_timing.py --duration 20 --load 2 --no-reference
    .venv/bin/python benchmarks/robot_timing.py --duration 20 --lockstep
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SAFL = [sys.executable, "-m", "safl.cli"]
CONFIGS = {
    "gravity compensated (default)": [],
    "gravity compensated, --realtime": ["--realtime"],
    "no gravity compensation, --realtime": ["--no-gravity-compensation", "--realtime"],
}


def _triple(d: dict, prefix: str) -> str:
    v = [d.get(f"{prefix}_{k}") for k in ("p50", "p99", "max")]
    return "n/a" if None in v else " / ".join(f"{x:.0f}" for x in v)


def _port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def pair(duration: float, extra: list[str], scenario: str, out: Path) -> dict:
    """One station + drive run; the drive's metrics with the load averages."""
    port = _port()
    load0 = os.getloadavg()[0]
    station = subprocess.Popen(
        [*SAFL, "station", "--scenario", scenario, "--bridge", f"127.0.0.1:{port}", "--once", *extra],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        time.sleep(0.5)
        drive = subprocess.run(
            [*SAFL, "drive", "--scenario", scenario, "--bridge", f"127.0.0.1:{port}", "--duration", str(duration)]
            + ["--json", "--out", str(out), *extra],
            capture_output=True,
            text=True,
            check=False,
        )
        station.wait(timeout=30)
    finally:
        station.kill()
    if drive.returncode not in (0, 1) or not drive.stdout.strip():  # 1: a guard stopped it (metrics written)
        raise RuntimeError(f"safl drive exited {drive.returncode}: {drive.stderr.strip()}")
    m = json.loads(drive.stdout)
    m["exit_code"] = drive.returncode
    m["load_before"], m["load_after"] = load0, os.getloadavg()[0]
    return m


def reference(scenario: str, delay: int, duration: float) -> dict:
    """``safl simulate`` at 1 kHz beside a 1 ms discrete plant with ``delay_samples``."""
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "ref.yaml"
        cfg.write_text(
            f"duration_s: {duration}\nrobot:\n  time_step: 0.001\nsim_to_real:\n  period_s: 0.001\n"
            f"  delay_samples: {delay}\n"
        )
        r = subprocess.run(
            [*SAFL, "simulate", "--scenario", scenario, "--config", str(cfg), "--json", "--no-plots", "--out", tmp],
            capture_output=True,
            text=True,
            check=True,
        )
    return json.loads(r.stdout)


def lockstep(scenario: str, duration: float) -> None:
    """The in-process lock-step runs (``memq://``, no wall clock): the AFL and the PD baseline
    with the station's defaults and with robot-side gravity compensation off, and the AFL
    with the plain physics of ``safl simulate`` (compensation, filter and limits off)."""
    from safl.analysis.runs.robot_run import drive_metrics
    from safl.models.scenarios.io import load_scenario

    from safl.robot_runs import run_in_process

    runs = [
        ("defaults (gravity compensated)", None, True, False),
        ("no gravity compensation", None, False, False),
        ("plain (as safl simulate)", None, False, True),
        ("defaults (gravity compensated)", "pd", True, False),
        ("no gravity compensation", "pd", False, False),
    ]
    for name, controller, gravity, plain in runs:
        sc = load_scenario(scenario)
        sc.controller = controller or sc.controller
        ri = sc.robot_interface
        ri.robot_gravity_compensation = gravity
        if plain:
            ri.station_torque_cutoff_hz, ri.station_torque_rate_limit = 0.0, False
            ri.torque_rate_limit_Nm_s, ri.torque_limits_Nm = 1e6, [1e4] * 7
        drive, _ = run_in_process(sc, duration)
        m = drive_metrics(drive)
        e = m["max_e_norm_after_10s"]
        print(
            f"lock step, {sc.controller}, {name}: max_e_norm_after_10s = {'n/a' if e is None else f'{e:.6g} m'}, "
            f"int_e2 = {m['int_e2']:.6g}, max_tau_abs = {m['max_tau_abs']:.4g} N m, stop: {m['stop_cause']}",
            flush=True,
        )


def main() -> None:
    """Prints the table (module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--scenario", default="panda-redundant")
    ap.add_argument("--load", type=int, default=0, help="yes > /dev/null processes during the runs")
    ap.add_argument("--no-reference", action="store_true")
    ap.add_argument("--lockstep", action="store_true", help="only the in-process lock-step runs")
    args = ap.parse_args()
    os.chdir(ROOT)
    if args.lockstep:
        lockstep(args.scenario, args.duration)
        return
    if not args.no_reference:
        for delay in (1, 0):
            m = reference(args.scenario, delay, args.duration)
            e, i2 = m["max_e_norm_after_10s"], m["int_e2"]
            print(f"safl simulate, 1 kHz, delay_samples {delay}: max_e_norm_after_10s = {e:.6g} m, int_e2 = {i2:.6g}")
    hogs = [subprocess.Popen(["yes"], stdout=subprocess.DEVNULL) for _ in range(args.load)]
    try:
        print(
            "| run | load (1 min) | max e after 10 s [mm] | compute p50 / p99 / max [us] | "
            "latency p50 / p99 / max [us] | round trip p50 / p99 / max [us] | stale cycles (share) | "
            "station late cycles | stop |"
        )
        print("|---|---|---|---|---|---|---|---|---|")
        with tempfile.TemporaryDirectory() as tmp:
            for name, extra in CONFIGS.items():
                m = pair(args.duration, extra, args.scenario, Path(tmp) / "drive")
                e = m["max_e_norm_after_10s"]
                print(
                    f"| {name}{', +' + str(args.load) + ' yes' if args.load else ''} | "
                    f"{m['load_before']:.2f} -> {m['load_after']:.2f} | "
                    f"{'n/a' if e is None else f'{e * 1e3:.4f}'} | "
                    f"{m['cycle_compute_us_p50']:.0f} / {m['cycle_compute_us_p99']:.0f} / "
                    f"{m['cycle_compute_us_max']:.0f} | "
                    f"{m['latency_us_p50']:.0f} / {m['latency_us_p99']:.0f} / {m['latency_us_max']:.0f} | "
                    f"{_triple(m.get('station', {}), 'round_trip_us')} | "
                    f"{m['stale_command_cycles']} ({100 * m['stale_command_fraction']:.2f} %) | "
                    f"{m.get('station', {}).get('late_cycles')} of {m.get('station', {}).get('station_cycles')} | "
                    f"{m['stop_cause']} (t = {m['stop_time_s']:.2f} s, exit {m['exit_code']}) |",
                    flush=True,
                )
    finally:
        for h in hogs:
            h.kill()
            h.wait()


if __name__ == "__main__":
    main()
