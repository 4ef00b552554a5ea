"""The premise monitor of the drive: each premise of the proof checked per cycle, counted, and
with ``monitor_stop_after_s`` a damped stop; on the robot path, a payload the controller does
not know pushes ``|z|`` beyond a radius the nominal run stays inside."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from safl.analysis.runs.robot_run import drive_metrics
from safl.models.scenarios.io import load_scenario
from safl.systems.monitors.premises import PREMISES, PremiseMonitor
from safl.systems.robot_interface.lcm import LcmTransport

from safl.robot_runs import make_drive, make_station, run_in_process


def _monitor(**kw):
    args = dict(tau_max=[1.0, 1.0], lower=[-1.0, -1.0, -1.0], upper=[1.0, 1.0, 1.0], min_sigma=0.1)
    return PremiseMonitor(**{**args, **kw})


def test_each_premise_sets_its_bit_and_is_counted():
    ok = dict(tau_c=np.array([0.5, -0.5]), theta=np.zeros(3), sigma=0.5, e=np.array([0.01, 0.0]), r=np.zeros(2))
    m = _monitor(radius_m=0.1)
    assert m.check(0.0, **ok) == 0  # negative control: every premise holds
    cases = {
        "saturation": {"tau_c": np.array([1.5, 0.0])},
        "projection": {"theta": np.array([0.0, 1.2, 0.0])},
        "sigma": {"sigma": 0.05},
        "radius": {"e": np.array([0.3, 0.0])},
    }
    for k, (name, change) in enumerate(cases.items()):
        assert m.check(0.0, **{**ok, **change}) == 1 << k, name
    assert m.failures == {name: 1 for name in PREMISES} and m.cycles == 5
    assert m.max_z == pytest.approx(0.3)
    assert m.check(0.0, **{**ok, "sigma": float("nan")}) == 4  # a NaN sigma fails too


def test_the_radius_is_checked_after_its_time_and_the_stop_after_its_duration():
    m = _monitor(radius_m=0.1, radius_after_s=1.0, stop_after_s=0.05)
    far = dict(tau_c=np.zeros(2), theta=np.zeros(3), sigma=1.0, e=np.array([0.5, 0.0]), r=np.zeros(2))
    assert m.check(0.5, **far) == 0  # before radius_after_s: the transient
    mask = m.check(1.0, **far)
    assert mask == 8 and m.stop_cause(1.0, mask) is None
    assert m.stop_cause(1.04, m.check(1.04, **far)) is None  # 40 ms: not yet
    cause = m.stop_cause(1.06, m.check(1.06, **far))
    assert cause.startswith("monitor: premise radius failed for 60 ms") and "monitor_stop_after_s = 0.05" in cause
    report_only = _monitor(radius_m=0.1)
    assert report_only.stop_cause(5.0, report_only.check(5.0, **far)) is None


def _run(payload_kg: float, **interface):
    sc = load_scenario("panda-redundant")
    for key, value in interface.items():
        setattr(sc.robot_interface, key, value)
    station = copy.deepcopy(sc)
    station.faults.payload_kg = payload_kg
    drive, _ = run_in_process(sc, 4.5, station_scenario=station)
    return drive_metrics(drive)


def test_a_payload_the_controller_does_not_know_is_reported_and_with_the_field_stops_the_drive():
    """Radius 6 mm from 3 s, a stop after 0.2 s beyond it: the nominal run stays inside and
    runs to its end (negative control); with a 2 kg payload on the station (unknown to the
    controller) the monitor counts the cycles beyond it and the drive stops, damped."""
    fields = {"certified_radius_m": 0.006, "certified_after_s": 3.0, "monitor_stop_after_s": 0.2}
    nominal = _run(0.0, **fields)
    assert nominal["premise_failure_cycles"]["radius"] == 0 and nominal["certified_radius_m"] == 0.006
    assert nominal["stop_cause"] == "duration reached (4.5 s)" and nominal["max_z_norm"] > 0.006  # the transient
    loaded = _run(2.0, **fields)
    assert loaded["stop_cause"].startswith("monitor: premise radius failed") and 3.2 <= loaded["stop_time_s"] < 3.3
    assert loaded["premise_failure_cycles"]["radius"] >= 200
    assert sum(loaded["premise_failure_cycles"][p] for p in ("saturation", "projection", "sigma")) == 0


def test_the_report_without_a_radius_says_so():
    rep = _monitor().report()
    assert rep["certified_radius_m"] is None and "certified_radius_m = 0" in rep["certified_radius_reason"]


def test_a_payload_picked_up_on_the_station_at_its_time():
    """faults.payload_time_s on the station's 1 ms plant: massless until then, 2 kg after (one
    line); the drive's |z| jumps right after the pick-up. Negative control: no payload, no jump."""

    def run(payload_kg):
        sc = load_scenario("panda-redundant")
        station_sc = copy.deepcopy(sc)
        station_sc.faults.payload_kg, station_sc.faults.payload_time_s = payload_kg, 1.0
        lines = []

        tr = LcmTransport("memq://")
        station = make_station(station_sc, tr, print_line=lines.append)
        drive = make_drive(sc, tr, duration_s=1.5, print_line=lambda s: None)
        while not drive.done:
            station.cycle()
            tr.handle(0.0)
        t, z = drive.log.get("t")[:, 0], drive.log.get("z")[:, 0]
        before, after = z[(t >= 0.7) & (t < 1.0)].max(), z[(t >= 1.0) & (t < 1.3)].max()
        return station, lines, before, after

    station, lines, before, after = run(2.0)
    assert lines == ["safl station: payload of 2 kg picked up at t = 1.000 s"]
    payload = station.plant.GetBodyByName("payload")
    assert payload.get_mass(station.plant_context) == 2.0
    assert after > 5 * before, (before, after)
    _, lines0, before0, after0 = run(0.0)
    assert lines0 == [] and after0 < 2 * before0, (before0, after0)
