"""The figures of issue 31's "Done when", in one table (the robot path, whole).

Runs, on ``127.0.0.1`` only (the loopback bridge and ``memq://`` in process):

1. ``safl simulate`` with ``sim_to_real: {period_s: 0.001, delay_samples: 1}`` beside a 1 ms
   discrete plant, and ``safl station`` + ``safl drive`` as two processes over
   ``--bridge 127.0.0.1:PORT`` (no ``--realtime``), for ``--scenario panda-pose`` (the Panda's
   messages) and for ``--config examples/own_arm/xarm7.yaml`` (Drake's iiwa messages):
   ``max_e_norm_after_10s`` of both and their ratio (criterion: within 2x), with the station's
   default robot-side gravity compensation and without it (``--no-gravity-compensation``: the
   physics ``safl simulate`` has, the like-for-like comparison). These runs set
   ``station_max_stale_cycles: 0`` (drake-franka-driver's view of the robot: it answers
   libfranka every cycle, docs/robot.md), so that a stall of a loaded machine does not end the
   tracking run; the stale share is reported beside.
2. The in-process replay of recorded statuses through the lean cycle
   (``benchmarks/drive_cycle.py``): p50 / p99 of the Panda AFL, position (``panda-redundant``,
   1 035 estimates; criterion p50 <= 50 us, p99 <= 100 us) and pose (``panda-pose``; criterion
   <= 1.5x the position's), and the ratios.
3. ``cycle_compute_us_p50`` of every bridge run.
4. ``panda-redundant`` over the bridge without ``--realtime``, the station's libfranka rule at
   its default (``station_max_stale_cycles`` 20): the stale-command share (criterion <= 1 %),
   the longest stale run, the station's stale stops and the drive's stop (a stall that stops
   the run is a figure, not hidden).
5. No file under tests/ or benchmarks/ names LCM's multicast URL scheme.

``--tests`` also runs the done-when's tests (streamed targets from a second process, the
expiry's hold and damped stop, the payload monitor and its stop, the certified radius'
formula) and prints their outcome. Prints the load average before and after each run. On 2
free cores the default run takes about 3 minutes.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/robot_acceptance.py [--duration 12] [--tests]
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SAFL = [sys.executable, "-m", "safl.cli"]
XARM7 = "examples/own_arm/xarm7.yaml"
DONE_WHEN_TESTS = [
    "tests/test_targets.py::test_targets_streamed_from_a_second_process_over_the_bridge",
    "tests/test_targets.py::test_expiry_holds_then_stops_damped_with_one_line",
    "tests/test_premises.py::test_a_payload_the_controller_does_not_know_is_reported_and_with_the_field_stops_the_drive",
    "tests/test_bounds.py::test_the_certified_radius_is_its_formula_with_an_independent_lambda_1",
]


def _load() -> float:
    return os.getloadavg()[0]


def _port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_bound(port: int, process: subprocess.Popen, timeout_s: float = 60.0) -> None:
    """Returns once a UDP socket is bound to ``127.0.0.1:port`` (read from /proc/net/udp, so the
    station's bind is not raced) or ``process`` ended; after ``timeout_s`` it returns anyway."""
    want = f"0100007F:{port:04X}"
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end and process.poll() is None:
        with open("/proc/net/udp") as f:
            if any(line.split()[1] == want for line in f.readlines()[1:]):
                return
        time.sleep(0.05)


def _source(args: list[str], tmp: Path, name: str, extra_yaml: str) -> list[str]:
    """``--scenario NAME`` or ``--config FILE`` with ``extra_yaml``'s keys added (a copy of the
    file in ``tmp``; the committed files are not touched)."""
    if args[0] == "--scenario":
        if not extra_yaml:
            return args
        cfg = tmp / f"{name}.yaml"
        cfg.write_text(extra_yaml)
        return [*args, "--config", str(cfg)]
    text = (ROOT / args[1]).read_text()
    cfg = tmp / f"{name}.yaml"
    cfg.write_text(_merge(text, extra_yaml))
    return ["--config", str(cfg)]


def _merge(text: str, extra_yaml: str) -> str:
    """``text`` (a YAML mapping in block style) with the top-level keys of ``extra_yaml`` merged
    in: a scalar key replaced or added; a block's entries (one level, ``  key: value``) replacing
    the same entry of that block or added to it, the block added when missing."""
    lines = text.splitlines()
    blocks, key = {}, None
    for line in extra_yaml.splitlines():
        if not line.strip():
            continue
        if not line.startswith(" "):
            key, _, value = line.partition(":")
            blocks[key] = value.strip() or []
        else:
            blocks[key].append(line)

    def head(key):
        return next((i for i, ln in enumerate(lines) if re.match(rf"{re.escape(key)}:", ln)), None)

    for key, value in blocks.items():
        i = head(key)
        if isinstance(value, str):
            if i is None:
                lines.append(f"{key}: {value}")
            else:
                lines[i] = f"{key}: {value}"
            continue
        if i is None:
            lines += [f"{key}:", *value]
            continue
        end = i + 1
        while end < len(lines) and (lines[end].startswith(" ") or not lines[end].strip()):
            end += 1
        for entry in value:
            sub = entry.split(":")[0].strip()
            j = next((j for j in range(i + 1, end) if lines[j].strip().startswith(f"{sub}:")), None)
            if j is None:
                lines.insert(end, entry)
                end += 1
            else:
                lines[j] = entry
    return "\n".join(lines) + "\n"


def simulate(source: list[str], duration: float, tmp: Path, name: str) -> dict:
    """``safl simulate``: 1 kHz sampled controller, one sample of delay, 1 ms discrete plant."""
    extra = (
        f"duration_s: {duration}\nlog_period_s: 0.0\nrobot:\n  time_step: 0.001\n"
        "sim_to_real:\n  period_s: 0.001\n  delay_samples: 1\n"
    )
    args = _source(source, tmp, f"sim-{name}", extra)
    load0, t0 = _load(), time.perf_counter()
    r = subprocess.run(
        [*SAFL, "simulate", *args, "--json", "--no-plots", "--out", str(tmp / f"sim-{name}")],
        capture_output=True,
        text=True,
        check=False,
    )
    if r.returncode != 0:
        raise RuntimeError(f"safl simulate {' '.join(args)} exited {r.returncode}: {r.stderr.strip()[-400:]}")
    m = json.loads(r.stdout)
    m["wall_s"], m["load"] = time.perf_counter() - t0, (load0, _load())
    return m


def bridge(
    source: list[str], duration: float, tmp: Path, name: str, max_stale: int | None, flags: tuple[str, ...] = ()
) -> dict:
    """``safl station --once`` + ``safl drive --json`` over ``--bridge 127.0.0.1:PORT`` (no
    ``--realtime``); ``max_stale``: ``station_max_stale_cycles`` (``None``: the default);
    ``flags`` go to both (e.g. ``--no-gravity-compensation``)."""
    extra = "" if max_stale is None else f"robot_interface:\n  station_max_stale_cycles: {max_stale}\n"
    args = _source(source, tmp, f"bridge-{name}", extra)
    port = _port()
    load0 = _load()
    station = subprocess.Popen(
        [*SAFL, "station", *args, "--bridge", f"127.0.0.1:{port}", "--once", *flags],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        _wait_bound(port, station)
        drive = subprocess.run(
            [*SAFL, "drive", *args, "--bridge", f"127.0.0.1:{port}", "--duration", str(duration)]
            + ["--json", "--out", str(tmp / f"drive-{name}"), *flags],
            capture_output=True,
            text=True,
            check=False,
            timeout=duration + 120,
        )
        try:
            station.wait(timeout=30)
        except subprocess.TimeoutExpired:  # (it missed the drive's end: stopped as a user would)
            station.send_signal(signal.SIGINT)
            station.wait(timeout=15)
    finally:
        if station.poll() is None:
            station.kill()
            station.wait()
    if not drive.stdout.strip():
        raise RuntimeError(f"safl drive {' '.join(args)} exited {drive.returncode}: {drive.stderr.strip()[-400:]}")
    m = json.loads(drive.stdout)
    m["exit_code"], m["load"] = drive.returncode, (load0, _load())
    return m


def replay(scenario: str, seconds: float) -> dict:
    """p50 / p99 [us] of the lean cycle over the recorded statuses (benchmarks/drive_cycle.py)."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from drive_cycle import record
    from drive_cycle import replay as replay_statuses
    from safl.models.scenarios.io import load_scenario

    sc = load_scenario(scenario)
    statuses = record(copy.deepcopy(sc), seconds)
    load0 = _load()
    drive, _ = replay_statuses(copy.deepcopy(sc), statuses, lean=True)
    us = drive.latency_us.get("us")[100:]  # (the first 100: caches warming, as drive_cycle.py)
    return {
        "p50": float(np.percentile(us, 50)),
        "p99": float(np.percentile(us, 99)),
        "n": int(us.size),
        "estimates": drive.controller.num_estimates,
        "load": (load0, _load()),
    }


def _mm(v) -> str:
    return "n/a" if v is None else f"{v * 1e3:.4f}"


def _ld(load) -> str:
    return f"{load[0]:.2f} -> {load[1]:.2f}"


def _verdict(ok) -> str:
    return "n/a" if ok is None else ("met" if ok else "NOT met")


def _stop(m: dict) -> str:
    t = m.get("stop_time_s")
    return f"{m.get('stop_cause')} (t = {'?' if t is None else f'{t:.2f}'} s, exit {m.get('exit_code')})"


def _no_multicast() -> list[str]:
    scheme = "udp" + "m://"  # (spelt in two pieces: this file is under benchmarks/)
    hits = []
    for folder in ("tests", "benchmarks"):
        for path in sorted((ROOT / folder).rglob("*")):
            if path.is_file() and path.suffix in (".py", ".md", ".yaml", ".txt", ".sh"):
                if scheme in path.read_text(errors="replace"):
                    hits.append(str(path.relative_to(ROOT)))
    return hits


def run_tests() -> list[tuple[str, str]]:
    """The done-when's tests, one pytest process (``-n 0``): ``(test, outcome)``."""
    r = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-n", "0", "-rA", *DONE_WHEN_TESTS],
        capture_output=True,
        text=True,
        check=False,
        cwd=ROOT,
    )
    out = []
    for test in DONE_WHEN_TESTS:
        line = next((ln for ln in r.stdout.splitlines() if ln.endswith(test) or f"{test} " in ln), "")
        out.append((test, line.split()[0] if line else f"not run (pytest exit {r.returncode})"))
    return out


def main() -> None:
    """Prints the table (module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=12.0, help="robot time of each run [s] (> 10)")
    ap.add_argument("--replay-seconds", type=float, default=3.0, help="recorded statuses replayed [s]")
    ap.add_argument("--tests", action="store_true", help="also run the done-when's tests")
    args = ap.parse_args()
    if not args.duration > 10.0:
        ap.error(f"--duration must be > 10 s (the metric is max |e| after 10 s), got {args.duration}")
    if not args.replay_seconds > 0.2:
        ap.error(f"--replay-seconds must be > 0.2 s, got {args.replay_seconds}")
    os.chdir(ROOT)
    t_start, load_start = time.perf_counter(), os.getloadavg()
    rows = []  # (done-when item, figure, value, criterion, verdict, load)
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        for name, source in (("panda-pose", ["--scenario", "panda-pose"]), ("xarm7 (iiwa)", ["--config", XARM7])):
            key = name.split()[0]
            ref = simulate(source, args.duration, tmp, key)
            e_ref = ref.get("max_e_norm_after_10s")
            for label, flags in (("", ()), (", no robot gravity compensation", ("--no-gravity-compensation",))):
                run = bridge(source, args.duration, tmp, key + "-".join(flags), max_stale=0, flags=flags)
                e_run = run.get("max_e_norm_after_10s")
                ratio = None if not (e_ref and e_run) else e_run / e_ref
                rows.append(
                    (
                        f"tracking, {name}{label}",
                        "max_e_norm_after_10s [mm]: bridge / simulate (delay 1) = ratio",
                        f"{_mm(e_run)} / {_mm(e_ref)} = {'n/a' if ratio is None else f'{ratio:.3f}'}",
                        "ratio <= 2",
                        _verdict(None if ratio is None else ratio <= 2.0),
                        f"{_ld(ref['load'])}; {_ld(run['load'])}",
                    )
                )
                rows.append(
                    (
                        f"bridge, {name}{label}",
                        "cycle_compute_us_p50 / p99 [us]; stale share; stop",
                        f"{run['cycle_compute_us_p50']:.1f} / {run['cycle_compute_us_p99']:.1f}; "
                        f"{100 * run['stale_command_fraction']:.2f} %; {_stop(run)}",
                        "reported",
                        "",
                        _ld(run["load"]),
                    )
                )
            rtf = ref.get("realtime_factor")
            rows.append(
                (
                    f"simulate, {name}",
                    "real-time factor of the reference run (1 kHz sampled, 1 ms plant)",
                    "n/a" if rtf is None else f"{rtf:.2f}x",
                    "reported",
                    "",
                    _ld(ref["load"]),
                )
            )
        run = bridge(["--scenario", "panda-redundant"], args.duration, tmp, "redundant", max_stale=None)
        share = run["stale_command_fraction"]
        st = run.get("station", {}) or {}
        rows.append(
            (
                "stale share, panda-redundant",
                "stale commands (share), longest run; station stale stops; stop",
                f"{run['stale_command_cycles']} ({100 * share:.2f} %), longest {st.get('max_stale_cycles')}; "
                f"{st.get('stale_stops')}; {_stop(run)}",
                "<= 1 %",
                _verdict(share <= 0.01),
                _ld(run["load"]),
            )
        )
        rows.append(
            (
                "bridge, panda-redundant",
                "cycle_compute_us_p50 / p99 [us]",
                f"{run['cycle_compute_us_p50']:.1f} / {run['cycle_compute_us_p99']:.1f}",
                "reported",
                "",
                _ld(run["load"]),
            )
        )
    pos, pose = replay("panda-redundant", args.replay_seconds), replay("panda-pose", args.replay_seconds)
    rows.append(
        (
            "replay, position (panda-redundant)",
            f"lean cycle p50 / p99 [us], {pos['n']} statuses, {pos['estimates']} estimates",
            f"{pos['p50']:.1f} / {pos['p99']:.1f}",
            "p50 <= 50, p99 <= 100",
            _verdict(pos["p50"] <= 50 and pos["p99"] <= 100),
            _ld(pos["load"]),
        )
    )
    r50, r99 = pose["p50"] / pos["p50"], pose["p99"] / pos["p99"]
    rows.append(
        (
            "replay, pose (panda-pose)",
            f"lean cycle p50 / p99 [us] ({pose['estimates']} estimates); pose / position",
            f"{pose['p50']:.1f} / {pose['p99']:.1f}; {r50:.2f}x / {r99:.2f}x",
            "<= 1.5x (75 / 150 us)",
            _verdict(pose["p50"] <= 75 and pose["p99"] <= 150),
            _ld(pose["load"]),
        )
    )
    hits = _no_multicast()
    rows.append(
        (
            "loopback only",
            "files under tests/, benchmarks/ naming the multicast scheme",
            str(len(hits)) + (f" ({', '.join(hits)})" if hits else ""),
            "0",
            _verdict(not hits),
            "",
        )
    )
    if args.tests:
        for test, outcome in run_tests():
            rows.append(("test", test.split("::")[1], outcome, "passed", _verdict(outcome.upper() == "PASSED"), ""))
    print(
        f"robot acceptance (issue 31), --duration {args.duration:g} s, load average at the start "
        f"{' '.join(f'{x:.2f}' for x in load_start)}, wall {time.perf_counter() - t_start:.0f} s"
    )
    print("| done-when item | figure | value | criterion | verdict | load (1 min) |")
    print("|---|---|---|---|---|---|")
    for row in rows:
        print("| " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()
