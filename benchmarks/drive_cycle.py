"""The drive's cycle, replayed in process: statuses recorded from a lock-step run of the station,
fed to a fresh drive one by one (no transport, no scheduling: what is left is the drive's own
work per status), once with the lean route (the compiled update on the drive's own state) and
once with the controller's periodic event on its context (the route before), in the same run.

Prints per stage (decode, guards, controller, send) and for the whole cycle the mean, std,
min, p50, p99, p99.9 and max [us] of both routes, and checks that both answer every status
with the same torque.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/drive_cycle.py [--scenario panda-redundant] [--seconds 5]
"""

from __future__ import annotations

import argparse
import copy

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
    sink = _Sink()
    drive = make_drive(scenario, sink, duration_s=len(statuses) * 1e-3 + 1.0, print_line=lambda s: None)
    if not lean:
        drive._update = None  # the controller's periodic event on its context (the route before)
    for payload in statuses:
        drive.on_status(payload)
    return drive, sink.commands


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="panda-redundant")
    ap.add_argument("--seconds", type=float, default=5.0)
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    statuses = record(copy.deepcopy(sc), args.seconds)
    runs = {}
    for name, lean in (("event (before)", False), ("lean", True)):
        runs[name] = replay(copy.deepcopy(sc), statuses, lean)
    (d0, c0), (d1, c1) = runs.values()
    assert c0 == c1, "the two routes answered differently"
    print(
        f"{args.scenario}: {len(statuses)} statuses replayed, {d1.controller.num_estimates} estimates; "
        f"identical commands: {c0 == c1}"
    )
    print("| stage | route | " + " | ".join(TIMING_STATS) + " |")
    print("|---|---|" + "---|" * len(TIMING_STATS))
    for stage in (*STAGES, "cycle"):
        for name, (drive, _) in runs.items():
            values = drive.latency_us.get("us") if stage == "cycle" else drive.stage_us.get(stage)
            st = timing_stats("x", values[100:])  # (the first 100: caches warming)
            print(f"| {stage} | {name} | " + " | ".join(f"{st['x_' + s]:.1f}" for s in TIMING_STATS) + " |")


if __name__ == "__main__":
    main()
