"""libfranka's 20-cycle rule on the station (the robot side) and the drive's stop when the robot
reports it (systems/robot_interface/station.py, drive.py)."""

from __future__ import annotations

import numpy as np
from drake import lcmt_panda_status
from safl.models.scenarios.io import load_scenario
from safl.systems.robot_interface.lcm import LcmTransport, make_command, parse_status

from safl.exit_codes import EXIT_FAILED as EXIT_STOPPED
from safl.robot_runs import make_drive, make_station


def _station_with_gap(gap, limit=20):
    """Commands answer every status but those of the cycles in ``gap``."""
    sc = load_scenario("panda-redundant")
    sc.robot_interface.station_max_stale_cycles = limit
    tr = LcmTransport("memq://")
    statuses, lines = [], []
    tr.subscribe(sc.robot_interface.status_channel, statuses.append)
    station = make_station(sc, tr, print_line=lines.append)
    for k in range(80):
        if k > 0 and k not in gap:
            station._on_command(make_command(station.utime(k - 1), np.full(7, 0.5)))
        station.cycle()
        tr.handle(0.0)
    return station, [parse_status(s, 7) for s in statuses], lines


def test_the_station_stops_after_20_consecutive_stale_cycles():
    station, statuses, lines = _station_with_gap(range(20, 45))  # 25 in a row
    rep = station.report()
    assert rep["stale_stops"] == 1 and rep["stale_command_longest_run"] == 20, rep
    assert len(lines) == 1 and "20 consecutive cycles without a fresh command" in lines[0], lines
    # from the 20th stale cycle (cycles 20..39) on: kReflex, damping (the later commands ignored)
    modes = [s.robot_mode for s in statuses]
    k_stop = modes.index(lcmt_panda_status.kReflex)
    assert k_stop == 39 and set(modes[k_stop:]) == {lcmt_panda_status.kReflex}, k_stop
    assert set(modes[:k_stop]) == {lcmt_panda_status.kMove}
    v = station.velocities()
    np.testing.assert_allclose(station.tau_J_d, -station.kd * v, atol=0.1)  # the rate-limited damping
    # negative controls: 19 in a row, or the rule off
    for gap, limit in ((range(20, 39), 20), (range(20, 45), 0)):
        st, ss, ln = _station_with_gap(gap, limit)
        assert st.report()["stale_stops"] == 0 and ln == [] and {s.robot_mode for s in ss} == {lcmt_panda_status.kMove}


def _stalled_run(stall_cycles, at=300, watchdog_utime_gap_s=0.05):
    """Lock step; the drive hears nothing for ``stall_cycles`` cycles from cycle ``at`` (a stalled
    process), then the queued statuses all at once (the drive answers the newest). The drive's own
    utime-gap watchdog is widened past the stall (default 50 ms) so that the robot's rule acts."""
    sc = load_scenario("panda-redundant")
    sc.robot_interface.watchdog_utime_gap_s = watchdog_utime_gap_s
    tr = LcmTransport("memq://")
    lines, station_lines = [], []
    station = make_station(sc, tr, print_line=station_lines.append)
    drive = make_drive(sc, tr, duration_s=1.0, print_line=lines.append)
    for k in range(1600):
        if drive.done:
            break
        station.cycle()
        if not at <= k < at + stall_cycles:
            tr.handle(0.0)
    return drive, station, lines, station_lines


def test_a_stalled_drive_is_stopped_by_the_robot_and_says_so():
    drive, station, lines, station_lines = _stalled_run(25)
    assert station.report()["stale_stops"] == 1 and len(station_lines) == 1, station_lines
    assert drive.stop.code == EXIT_STOPPED and drive.stop.cause.startswith("the robot stopped: robot_mode"), drive.stop
    # the robot stops at its 20th stale cycle (0.320 s); the drive, answering the newest status,
    # learns it when it hears again, at the end of its stall (0.325 s)
    assert "kReflex" in drive.stop.cause and abs(drive.stop.t - 0.325) < 0.0015, drive.stop
    assert len(lines) == 1, lines
    # negative control: a stall of 15 cycles is survived (stale, counted, no stop)
    drive2, station2, lines2, sl2 = _stalled_run(15)
    rep = station2.report()
    assert rep["stale_stops"] == 0 and sl2 == [] and rep["stale_command_longest_run"] >= 15, rep
    # with the drive's default utime-gap watchdog (20 ms), the drive stops itself first on the batch
    drive3, station3, lines3, _ = _stalled_run(25, watchdog_utime_gap_s=0.02)
    assert drive3.stop.cause.startswith("watchdog: status utime jumped"), drive3.stop
    assert len(lines3) == 1, lines3
    assert drive2.stop.cause.startswith("duration reached"), drive2.stop
