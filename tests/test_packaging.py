"""A regular wheel holds the whole package: every ``.py`` file of the source folders at its
``safl.`` path, and every data file a command reads (scenarios, own-arm examples, URDFs).

``pip install -e`` reads the checkout and hides a package the wheel lacks; this builds the
wheel itself (no build isolation: the test extra brings setuptools) and reads its contents.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: folder of the checkout -> its path inside the wheel
FOLDERS = {"systems": "safl/systems", "models": "safl/models", "analysis": "safl/analysis", "safl": "safl"}
#: data files a command reads beside the code (glob patterns under the folders)
DATA = ("models/scenarios/*.yaml", "models/scenarios/own-arm/*.yaml", "models/robots/*.urdf")


def expected_files(root: Path = ROOT) -> set[str]:
    """Wheel paths of every source file and data file."""
    out = set()
    for folder, target in FOLDERS.items():
        for p in (root / folder).rglob("*.py"):
            if "__pycache__" not in p.parts:
                out.add(f"{target}/{p.relative_to(root / folder).as_posix()}")
    for pattern in DATA:
        for p in root.glob(pattern):
            folder, rest = p.relative_to(root).as_posix().split("/", 1)
            out.add(f"{FOLDERS[folder]}/{rest}")
    return out


def missing_from(wheel_names: set[str], root: Path = ROOT) -> list[str]:
    return sorted(expected_files(root) - wheel_names)


#: what a build reads from the checkout
BUILD_INPUTS = ("pyproject.toml", "setup.py", "README.md", *FOLDERS)


@pytest.fixture(scope="module")
def wheel_names(tmp_path_factory) -> set[str]:
    """The wheel's file names, built from a copy of the checkout's build inputs: built in place,
    setuptools walks the source folders while the other test worker's numba writes (and renames)
    its cache files there, and writes build/ and the egg-info into the checkout."""
    out = tmp_path_factory.mktemp("wheel")
    src = tmp_path_factory.mktemp("src")
    for name in BUILD_INPUTS:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(ROOT / name, src / name)
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "--no-build-isolation", "-q", "-w", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    (wheel,) = out.glob("safl-*.whl")
    with zipfile.ZipFile(wheel) as z:
        return set(z.namelist())


def test_the_wheel_holds_every_module_and_data_file(wheel_names):
    assert missing_from(wheel_names) == []
    assert "safl/systems/control/kernels/steps.py" in wheel_names  # the module 0.1.0's wheel lacked
    assert not any(n.startswith(("systems/", "models/", "analysis/", "tests/")) for n in wheel_names)


def test_the_check_reports_a_file_left_out(wheel_names):
    """Negative control: a wheel without one kernel module and one scenario is reported."""
    gone = {"safl/systems/control/kernels/laws.py", "safl/models/scenarios/known-jacobian.yaml"}
    assert missing_from(wheel_names - gone) == sorted(gone)
