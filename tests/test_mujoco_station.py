"""``safl station --engine mujoco``: the simulated Panda on MuJoCo's ``mj_step`` behind the same
messages; the drive tracks on it as on the Drake station (systems/robot_interface/station.py)."""

from __future__ import annotations

import copy
import subprocess
import sys

import numpy as np
from safl.analysis.runs.robot_run import drive_result
from safl.models.scenarios.io import load_scenario

from safl.robot_runs import run_in_process

DURATION_S = 2.0


def _e(drive):
    r = drive_result(drive)
    return np.linalg.norm(r.e, axis=1)


def test_the_drive_tracks_on_the_mujoco_station_as_on_the_drake_station():
    """Lock step, panda-redundant, 2 s: the same |e| on both stations to round-off (the two engines
    run the same semi-implicit step on the same model, benchmarks/README.md "Two engines"; measured
    |d|e|| <= 5e-16 m, the peak |e| 15.6 mm). Negative control: the MuJoCo station without the
    robot's gravity compensation (the drive assumes it) is told apart by the same check."""
    sc = load_scenario("panda-redundant")
    drake_drive, drake_station = run_in_process(sc, DURATION_S)
    mj = copy.deepcopy(sc)
    mj.engine = "mujoco"
    mj_drive, mj_station = run_in_process(sc, DURATION_S, station_scenario=mj)
    assert mj_station.engine_plant is not None and drake_station.engine_plant is None
    assert mj_station.report()["engine"] == "mujoco" and mj_station.report()["stale_command_cycles"] == 0
    assert mj_drive.stop.cause.startswith("duration reached") and mj_drive.log.n == drake_drive.log.n
    e_drake, e_mj = _e(drake_drive), _e(mj_drive)
    assert e_drake.max() > 5e-3  # a real transient to compare
    np.testing.assert_allclose(e_mj, e_drake, rtol=0, atol=1e-9)
    bad = copy.deepcopy(mj)
    bad.robot_interface.robot_gravity_compensation = False
    bad_drive, _ = run_in_process(sc, 0.5, station_scenario=bad)
    n = bad_drive.log.n
    assert np.abs(_e(bad_drive) - e_drake[:n]).max() > 1e-3


def test_station_engine_mujoco_refuses_what_it_does_not_model(tmp_path):
    """Faults and the Meshcat viewer with --engine mujoco: one line, exit 2, before any work."""
    cfg = tmp_path / "payload.yaml"
    cfg.write_text("faults: {payload_kg: 1.0}\n")
    for extra, field in ((["--config", str(cfg)], "faults"), (["--meshcat"], "--meshcat")):
        p = subprocess.run(
            [sys.executable, "-m", "safl.cli", "station", "--engine", "mujoco", "--duration", "0.01", *extra],
            capture_output=True,
            text=True,
            timeout=120,
        )
        lines = p.stderr.strip().splitlines()
        assert p.returncode == 2 and len(lines) == 1 and field in lines[0], (p.returncode, p.stderr)
