"""The drive's cycle, replayed in process: statuses recorded from a lock-step run of the station,
fed to a fresh drive one by one (no transport, no scheduling: what is left is the drive's own
work per status), once with the lean cycle (decode from the bytes, compiled forward kinematics
for the guards, the compiled update on the drive's own state, a preformatted command, rows into
preallocated arrays; ``PandaDrive(lean=True)``) and once with the cycle before it (lcm message
objects, Drake's kinematics, the controller's periodic event on its context; ``lean=False``),
interleaved in the same run (``--rounds`` alternations, so both see the same machine).

Prints per stage (decode, guards, controller, send) and for the whole cycle the mean, std,
min, max, p50, p99 and p99.9 [us] of both cycles, the load average before and after, and checks
that both answer every status with the same bytes.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/drive_cycle.py [--scenario panda-redundant] [--seconds 5]
"""

from __future__ import annotations

import argparse
import copy

import numpy as np
from safl.analysis.runs.robot_run import TIMING_STATS, timing_stats
from safl.models.scenarios.io import load_scenario
from safl.systems.robot_interface.drive import STAGES
from safl.systems.robot_interface.lcm import LcmTransport, channels

from safl.robot_runs import make_drive, make_station


class _Recorder(LcmTransport):
    """memq:// that keeps every status the station publishes."""

    def __init__(self, status_channel: str):
        super().__init__("memq://")
        self.statuses = []
        self.subscribe(status_channel, self.statuses.append)


class _Sink:
    """A transport that takes the drive's commands and delivers nothing."""

    def __init__(self):
        self.commands = []

    def subscribe(self, channel, handler):
        pass

    def publish(self, channel, payload):
        self.commands.append(payload)

    def handle(self, timeout_s):
        return 0

    def close(self):
        pass

    def describe(self):
        return "replay"


def record(scenario, seconds: float) -> list[bytes]:
    """The statuses of a lock-step station + drive run of ``seconds``."""
    probe = make_drive(scenario, _Sink(), duration_s=seconds, print_line=lambda s: None)
    status_channel, _ = channels(scenario.robot_interface, probe.messages)
    tr = _Recorder(status_channel)
    station = make_station(scenario, tr, print_line=lambda s: None)
    drive = make_drive(scenario, tr, duration_s=seconds, print_line=lambda s: None)
    while not drive.done:
        station.cycle()
        tr.handle(0.0)
    return tr.statuses


def replay(scenario, statuses: list[bytes], lean: bool):
    """A fresh drive (``lean`` or the cycle before) answering ``statuses`` one by one."""
    sink = _Sink()
    drive = make_drive(scenario, sink, duration_s=len(statuses) * 1e-3 + 1.0, print_line=lambda s: None, lean=lean)
    for payload in statuses:
        drive.on_status(payload)
    return drive, sink.commands


def _load() -> str:
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="panda-redundant")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--rounds", type=int, default=2, help="alternations of the two cycles (each replays all)")
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    statuses = record(copy.deepcopy(sc), args.seconds)
    load_before = _load()
    values = {name: {stage: [] for stage in (*STAGES, "cycle")} for name in ("before", "lean")}
    commands = {}
    for _ in range(args.rounds):
        for name, lean in (("before", False), ("lean", True)):
            drive, commands[name] = replay(copy.deepcopy(sc), statuses, lean)
            for stage in STAGES:
                values[name][stage].append(drive.stage_us.get(stage)[100:])  # (the first 100: caches warming)
            values[name]["cycle"].append(drive.latency_us.get("us")[100:])
    same = commands["before"] == commands["lean"]
    assert same, "the two cycles answered differently"
    print(
        f"{args.scenario}: {len(statuses)} statuses replayed x {args.rounds} rounds per cycle, "
        f"{drive.controller.num_estimates} estimates; identical commands: {same}; "
        f"load average before {load_before}, after {_load()}"
    )
    print("| stage | cycle | " + " | ".join(TIMING_STATS) + " |")
    print("|---|---|" + "---|" * len(TIMING_STATS))
    for stage in (*STAGES, "cycle"):
        for name in ("before", "lean"):
            st = timing_stats("x", np.concatenate(values[name][stage]))
            print(f"| {stage} | {name} | " + " | ".join(f"{st['x_' + s]:.1f}" for s in TIMING_STATS) + " |")


if __name__ == "__main__":
    main()
