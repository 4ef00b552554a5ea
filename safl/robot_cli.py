"""``safl drive`` and ``safl station``: the controller behind Drake's LCM Panda interface, and a
simulated Panda on the other side (docs/robot.md).

:func:`add_robot_commands` adds both subcommands to the ``safl`` parser
(:func:`safl.cli.make_parser`); :func:`run_drive_command` and :func:`run_station_command` are
the reusable functions. Exit codes are the CLI's: 0 done, 1 a stop by a guard (watchdog, joint
limit, workspace, refused status, task error), 2 bad input (one line; also a status with
another joint count), 130 Ctrl-C (after the stop's damping).
"""

from __future__ import annotations

import sys
import time

from safl import interrupts
from safl.args import add_controller_arg, add_scenario_args, number
from safl.exit_codes import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK
from safl.systems.control.names import CONTROLLER_NAMES

#: the ``safl drive`` / ``safl station`` epilog: how the two meet
TRANSPORT_HELP = """\
transport (give the same to both sides):
  --bridge 127.0.0.1:PORT   two processes on this machine: LCM packets over UDP on loopback
                            (the station binds PORT, the drive an ephemeral port)
  --lcm-url udpm://239.255.76.67:7667?ttl=0
                            a robot network (drake-franka-driver's LCM); not for this machine's tests
  (neither)                 memq://, which only reaches the same process

example:
  safl station --scenario panda-redundant --bridge 127.0.0.1:7667 &
  safl drive --scenario panda-redundant --bridge 127.0.0.1:7667 --duration 20 --json"""


def _scenario(args):
    from safl.models.scenarios.io import load_scenario, validate_scenario
    from safl.robot_runs import drive_scenario
    from safl.systems.robot_interface.config import validate_robot_interface

    scenario = load_scenario(args.scenario, overrides=args.config, validate=False)
    if getattr(args, "engine", None):
        scenario.engine = args.engine
    if getattr(args, "controller", None):
        scenario.controller = args.controller
    if getattr(args, "duration", None) is not None:
        scenario.duration_s = args.duration
    if args.no_gravity_compensation:
        scenario.robot_interface.robot_gravity_compensation = False
    if getattr(args, "targets", None):
        scenario.robot_interface.target_channel = args.targets
    if getattr(args, "targets_bridge", None) and not scenario.robot_interface.target_channel:
        raise ValueError("--targets-bridge: give --targets CHANNEL (or robot_interface.target_channel) too")
    validate_scenario(scenario)
    drive_scenario(scenario)  # the one-line refusals (sensors, period, engine)
    from safl.models.robots.registry import robot_sizes

    validate_robot_interface(scenario.robot_interface, robot_sizes(scenario.robot.variant)[0])
    return scenario


def run_drive_command(args) -> int:
    """``safl drive``: answer statuses until ``--duration`` of robot time; ``metrics.json`` in ``--out``."""
    interrupts.handle_stop_signals()  # Ctrl-C and SIGTERM stop it (damping, then silence), also as a & job
    from safl.analysis.runs.robot_run import drive_metrics
    from safl.jsonio import dumps
    from safl.models.scenarios import validation
    from safl.robot_runs import make_drive, run_drive
    from safl.systems.robot_interface.lcm import make_transport

    out = validation.check_output_dir(args.out)
    scenario = _scenario(args)
    transport = make_transport(args.lcm_url, args.bridge, "drive")
    targets_transport = None
    if args.targets_bridge:  # a loopback port of the drive's own for the targets (the station's serves one peer)
        from safl.systems.robot_interface.lcm import BridgeTransport, parse_bridge

        try:
            targets_transport = BridgeTransport(*parse_bridge(args.targets_bridge), "station")
        except ValueError as err:
            transport.close()
            raise ValueError(str(err).replace("--bridge", "--targets-bridge")) from None
    if args.realtime:
        from safl.systems.robot_interface.realtime import request_realtime

        print(f"safl drive: {request_realtime()}", file=sys.stderr)
    try:
        drive = make_drive(scenario, transport, targets_transport=targets_transport)
        t0 = time.perf_counter()
        stop = run_drive(drive, targets_transport=targets_transport)
        wall = time.perf_counter() - t0
    finally:
        transport.close()
        if targets_transport is not None:
            targets_transport.close()
    if drive.log.n == 0:
        return stop.code if stop is not None and stop.code else EXIT_FAILED
    metrics = drive_metrics(drive, wall)
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(dumps(metrics, indent=2) + "\n")
    import numpy as np

    series = {k: drive.log.get(k) for k in drive.log.data}
    series.update(compute_us=drive.compute_us.get("us"), latency_us=drive.latency_us.get("us"))
    np.savez_compressed(out / "log.npz", **series)
    if args.json:
        print(dumps(metrics))
    else:
        for key in (
            "max_e_norm_after_10s",
            "rms_e_after_transient",
            "int_e2",
            "cycle_compute_us_p50",
            "cycle_compute_us_p99",
            "cycle_compute_us_max",
            "latency_us_p99",
            "stale_command_cycles",
            "stale_command_fraction",
            "stop_cause",
        ):
            print(f"{key:>28}: {metrics[key]}")
        print(f"wrote {out / 'metrics.json'}, {out / 'log.npz'}")
    return EXIT_OK if stop is None else stop.code


def run_station_command(args) -> int:
    """``safl station``: the simulated Panda, paced to real time, until Ctrl-C, ``--duration``
    or (``--once``) the end of a drive's run; prints its report."""
    interrupts.handle_stop_signals()  # Ctrl-C and SIGTERM stop it with its report, also as a & job
    from safl.jsonio import dumps
    from safl.robot_runs import make_station, run_station
    from safl.systems.robot_interface.lcm import make_transport

    scenario = _scenario(args)
    transport = make_transport(args.lcm_url, args.bridge, "station")
    meshcat = None
    if args.meshcat and scenario.engine == "mujoco":
        raise ValueError("--meshcat: the viewer draws Drake's scene graph, absent with --engine mujoco (use drake)")
    if args.meshcat:
        from pydrake.geometry import StartMeshcat

        meshcat = StartMeshcat()
        print(f"Meshcat: {meshcat.web_url()}", file=sys.stderr)
    station = make_station(scenario, transport, meshcat=meshcat)
    if args.realtime:
        from safl.systems.robot_interface.realtime import request_realtime

        print(f"safl station: {request_realtime()}", file=sys.stderr)
    where = args.bridge or args.lcm_url or "memq://"
    print(
        f"safl station: simulated {station.arm.variant} on {scenario.engine} ({station.messages.name} messages) "
        f"on {where} "
        f"({station._status_channel} / {station._command_channel}), robot gravity compensation "
        f"{'on' if scenario.robot_interface.robot_gravity_compensation else 'off'}",
        file=sys.stderr,
        flush=True,
    )
    code = EXIT_OK
    try:
        report = run_station(station, args.duration, once=args.once)
    except KeyboardInterrupt:
        report, code = station.report(), EXIT_INTERRUPTED
    finally:
        transport.close()
    if args.json:
        print(dumps(report))
    else:
        print(f"safl station: {dumps(report)}", file=sys.stderr)
    return code


def add_robot_commands(sub, names) -> None:
    """Adds ``drive`` and ``station`` to the ``safl`` subparsers ``sub`` (``names``: the scenarios)."""
    import argparse

    fmt = argparse.RawDescriptionHelpFormatter
    for name in ("drive", "station"):
        if name == "drive":
            p = sub.add_parser(
                "drive",
                help="the scenario's controller behind the LCM Panda interface (1 kHz, robot clock)",
                formatter_class=fmt,
                description="Run the scenario's sampled controller against a Panda (drake-franka-driver in "
                "torque mode, or safl station): each lcmt_panda_status is answered by an lcmt_panda_command "
                "with its utime. Safety layer: torque and torque-rate limits, watchdog, joint-limit and "
                "workspace guards, a damping stop. Writes metrics.json (tracking and timing) and log.npz.",
                epilog=TRANSPORT_HELP,
            )
        else:
            p = sub.add_parser(
                "station",
                help="a simulated Panda behind the LCM Panda interface (1 ms, paced to real time)",
                formatter_class=fmt,
                description="Simulate the scenario's Panda (discrete MultibodyPlant at 1 ms with its faults) "
                "behind lcmt_panda_status / lcmt_panda_command, applying commands as drake-franka-driver's "
                "torque mode does (expiry, damping, low-pass, rate limit, robot-side gravity compensation).",
                epilog=TRANSPORT_HELP,
            )
        add_scenario_args(p, names, default="panda-redundant")
        if name == "drive":
            add_controller_arg(p, sorted(CONTROLLER_NAMES))
        p.add_argument("--lcm-url", metavar="URL", help="LCM URL: memq:// (one process) or udpm://... (robot network)")
        p.add_argument("--bridge", metavar="HOST:PORT", help="UDP loopback bridge between two local processes")
        p.add_argument(
            "--no-gravity-compensation",
            action="store_true",
            help="the robot does not compensate gravity (drake-franka-driver --remove_gravity_compensation): "
            "the controller's torque is the whole joint torque",
        )
        p.add_argument(
            "--duration",
            type=number("--duration"),
            metavar="SECONDS",
            help="robot time [s]: the drive's run (default: the scenario's duration_s); the station's "
            "(default: until Ctrl-C)",
        )
        p.add_argument("--json", action="store_true", help="print one JSON object at the end")
        p.add_argument(
            "--realtime",
            action="store_true",
            help="run under the SCHED_FIFO real-time scheduler (priority 10) if permitted, as on a robot PC",
        )
        if name == "drive":
            p.add_argument(
                "--targets",
                metavar="CHANNEL",
                help="streamed targets on CHANNEL replace the scenario's trajectory (robot_interface.target_channel; "
                "docs/robot.md, 'Streamed targets')",
            )
            p.add_argument(
                "--targets-bridge",
                metavar="HOST:PORT",
                help="a loopback port the drive binds for the targets (senders: "
                "safl.systems.robot_interface.target_client.TargetClient)",
            )
            p.add_argument("--out", default="safl-drive", metavar="DIR", help="output folder (default: %(default)s)")
            p.set_defaults(func=run_drive_command)
        else:
            p.add_argument(
                "--engine",
                choices=("drake", "mujoco"),
                help="the physics of the simulated arm (default: the scenario's engine): Drake's discrete "
                "MultibodyPlant or MuJoCo's mj_step, both at 1 ms",
            )
            p.add_argument("--meshcat", action="store_true", help="show the simulated arm in Meshcat (prints the URL)")
            p.add_argument("--once", action="store_true", help="exit after one drive's run (it asked for the report)")
            p.set_defaults(func=run_station_command)
