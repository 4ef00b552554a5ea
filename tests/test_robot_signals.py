"""``safl station`` and ``safl drive`` stop cleanly on SIGINT and SIGTERM, also as the ``&`` job of
a shell script, which starts with SIGINT ignored (a new user's ``kill -INT %1`` from
docs/robot.md did nothing before)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest


def _background(tmp_path: Path, command: str) -> tuple[subprocess.Popen, Path, Path, Path]:
    """Runs ``command`` as a ``&`` job of a non-interactive bash script; returns the script's
    process and the files of the job's pid, exit code and stderr."""
    pid, rc, err = tmp_path / "pid", tmp_path / "rc", tmp_path / "err"
    script = tmp_path / "run.sh"
    script.write_text(
        f"#!/bin/bash\n{command} > {tmp_path / 'out'} 2> {err} &\necho $! > {pid}\nwait $!\necho $? > {rc}\n"
    )
    proc = subprocess.Popen(["bash", str(script)])
    return proc, pid, rc, err


def _wait_for(path: Path, text: str | None = None, timeout_s: float = 90.0) -> str:
    until = time.monotonic() + timeout_s
    while time.monotonic() < until:
        if path.exists():
            content = path.read_text()
            if text is None and content.strip() or text is not None and text in content:
                return content
        time.sleep(0.1)
    raise AssertionError(f"{path} has no {text!r} within {timeout_s} s")


def test_a_background_job_starts_with_sigint_ignored(tmp_path):
    """The premise of the tests below (a negative control: without its own handler a process
    of such a job ignores SIGINT)."""
    probe = "import signal, sys; print('ignored', signal.getsignal(signal.SIGINT) == signal.SIG_IGN, file=sys.stderr)"
    proc, pid, rc, err = _background(tmp_path, f'{sys.executable} -c "{probe}"')
    proc.wait(30)
    assert "ignored True" in _wait_for(err)


@pytest.mark.parametrize("signame", ["SIGINT", "SIGTERM"])
def test_the_station_as_a_background_job_stops_on_the_signal_with_its_report(signame, tmp_path):
    proc, pid, rc, err = _background(
        tmp_path, f"{sys.executable} -m safl.cli station --scenario panda-redundant --duration 120 --json"
    )
    try:
        _wait_for(err, "safl station: simulated ")
        os.kill(int(_wait_for(pid)), getattr(signal, signame))
        code = int(_wait_for(rc, timeout_s=30))
    finally:
        proc.kill()
    assert code == 130, _wait_for(err)
    assert '"station_cycles"' in (tmp_path / "out").read_text()  # the report, printed on the way out


def test_a_drive_that_hears_no_status_names_its_transport_and_what_to_try(tmp_path):
    """No station on the bridge: one line naming the transport it listened on and the remedy;
    exit 1, nothing commanded."""
    cfg = tmp_path / "quick.yaml"
    cfg.write_text("robot_interface: {first_status_timeout_s: 0.3}\n")
    out = subprocess.run(
        [sys.executable, "-m", "safl.cli", "drive", "--config", str(cfg), "--bridge", "127.0.0.1:45911"]
        + ["--duration", "1", "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 1, out.stderr
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "listened on --bridge 127.0.0.1:45911" in lines[0], lines
    assert "start safl station" in lines[0] and "nothing commanded" in lines[0]
