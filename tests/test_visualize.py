"""Meshcat replays: the HTML file holds the arm's recording over the whole run and both
paths, checked by decoding the file's own Meshcat commands (msgpack), against the
analytic forward kinematics; and, when chromium is installed, loaded in a headless
browser."""

import base64
import io
import re
import shutil
import subprocess

import msgpack
import numpy as np
import pytest
from safl.analysis.simulation import simulate
from safl.analysis.visualize import ACTUAL_PATH, DESIRED_PATH, REPLAY_FPS, write_html_replay
from safl.models.robot import LINK_LENGTHS
from safl.models.scenario import load_scenario

DURATION = 2.0
BASE = (LINK_LENGTHS[0], 0.0)  # the 2-DOF arm's first driven joint (link 1 locked along x)


def meshcat_commands(html: str) -> list[dict]:
    """Every Meshcat command embedded in a StaticHtml file."""
    cmds = []
    for blob in re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html):
        cmds += list(msgpack.Unpacker(io.BytesIO(base64.b64decode(blob)), raw=False, strict_map_key=False))
    return cmds


def line_vertices(cmds, path) -> np.ndarray:
    (obj,) = [c for c in cmds if c.get("type") == "set_object" and c.get("path") == path]
    pos = obj["object"]["geometries"][0]["data"]["attributes"]["position"]["array"]
    return np.frombuffer(pos.data, dtype=np.float32).reshape(-1, 3).astype(float)


@pytest.fixture(scope="module")
def meshcat():
    from pydrake.geometry import StartMeshcat

    return StartMeshcat()


@pytest.fixture(scope="module")
def replay(tmp_path_factory, meshcat):
    s = load_scenario("known-jacobian")
    s.duration_s = DURATION
    res = simulate(s, keep_diagram=True)
    path = write_html_replay(res, tmp_path_factory.mktemp("replay") / "run.html", meshcat)
    return res, path, path.read_text()


def test_replay_file_written(replay):
    res, path, html = replay
    assert path.is_file() and html.startswith("<!DOCTYPE html>")
    assert "localhost" not in html.split("<script", 1)[0]  # self-contained: no server needed to load


def test_recording_spans_whole_run(replay, planar_arm):
    res, _, html = replay
    (anim,) = [c for c in meshcat_commands(html) if c.get("type") == "set_animation"]
    tracks = {a["path"]: a["clip"] for a in anim["animations"]}
    link3 = tracks["/drake/visualizer/planar_2dof_locked/link3"]
    assert link3["fps"] == REPLAY_FPS
    (position,) = [t for t in link3["tracks"] if t["name"] == ".position"]
    times = np.array([k["time"] for k in position["keys"]]) / link3["fps"]
    assert times[0] == 0.0
    np.testing.assert_allclose(times[-1], DURATION, atol=0.5 / REPLAY_FPS)
    assert len(times) >= DURATION * REPLAY_FPS  # one frame per 1/fps, not one per integrator step
    # link 3's origin (the elbow, joint 3) at the last frame: analytic FK of the final q
    elbow = planar_arm.fk(res.q[-1][:1], LINK_LENGTHS[1:2], BASE)
    last = np.array(position["keys"][-1]["value"])
    np.testing.assert_allclose(last[[0, 2]], elbow, atol=1e-9)
    first = np.array(position["keys"][0]["value"])
    assert not np.allclose(first, last, atol=1e-3)  # negative control: the arm moves


def test_replay_holds_both_paths(replay, planar_arm):
    res, _, html = replay
    cmds = meshcat_commands(html)
    desired, actual = line_vertices(cmds, DESIRED_PATH), line_vertices(cmds, ACTUAL_PATH)
    s = res.scenario
    np.testing.assert_allclose(desired[0, [0, 2]], s.trajectory.x0, atol=1e-6)  # x_d(0) = x0
    np.testing.assert_allclose(desired[:, 1], 0.0)
    np.testing.assert_allclose(desired[-1, [0, 2]], res.closed_loop.trajectory.evaluate(DURATION)[0], atol=1e-6)
    np.testing.assert_allclose(actual[0, [0, 2]], planar_arm.fk(s.robot.q0, LINK_LENGTHS[1:], BASE), atol=1e-6)
    np.testing.assert_allclose(actual[-1, [0, 2]], planar_arm.fk(res.q[-1], LINK_LENGTHS[1:], BASE), atol=1e-6)
    # the two lines are not the same line: their gap is the task error
    gap = np.linalg.norm(desired[-1] - actual[-1])  # both at t = duration
    assert gap > 1e-5
    np.testing.assert_allclose(gap, np.linalg.norm(res.e_fine[-1]), atol=1e-5)


def test_replay_needs_the_closed_loop(tmp_path):
    s = load_scenario("known-jacobian")
    s.duration_s = 0.1
    with pytest.raises(ValueError, match="keep_diagram"):
        write_html_replay(simulate(s), tmp_path / "x.html")


def _chromium():
    return shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")


PROBE = """<script>window.__errors=[];
window.addEventListener("error",function(e){window.__errors.push(String(e.message));});
window.addEventListener("unhandledrejection",function(e){window.__errors.push("rejection: "+String(e.reason));});
setTimeout(function(){var names=[];
try{viewer.scene.traverse(function(o){if(o.name)names.push(o.name);});}catch(err){window.__errors.push("probe: "+err);}
var d=document.createElement("pre");d.id="probe";
d.textContent=JSON.stringify({errors:window.__errors,names:names,
  duration:(viewer.animator&&viewer.animator.duration)||null});
document.body.appendChild(d);},3000);</script>"""


def _load_in_browser(html: str, tmp_path) -> dict:
    import json

    i = html.find("<script")
    page = tmp_path / "probe.html"
    page.write_text(html[:i] + PROBE + html[i:])
    out = subprocess.run(
        [
            _chromium(),
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--enable-unsafe-swiftshader",
            "--use-angle=swiftshader",
            "--virtual-time-budget=10000",
            "--dump-dom",
            page.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=180,
    )
    m = re.search(r'<pre id="probe">(.*?)</pre>', out.stdout, re.S)
    assert m, f"probe did not run: {out.stderr[-2000:]}"
    import html as html_mod

    return json.loads(html_mod.unescape(m.group(1)))


@pytest.mark.slow
@pytest.mark.skipif(_chromium() is None, reason="chromium is not installed (apt-get install -y chromium)")
def test_replay_loads_in_headless_browser(replay, tmp_path):
    _, _, html = replay
    report = _load_in_browser(html, tmp_path)
    assert report["errors"] == []
    for name in ("link1", "link2", "link3", "desired_path", "actual_path"):
        assert name in report["names"], (name, report["names"])
    np.testing.assert_allclose(report["duration"], DURATION, atol=0.5 / REPLAY_FPS)
    # negative control: a replay with a corrupted command reports a script error
    blobs = re.findall(r"base64,([A-Za-z0-9+/=]+)", html)
    broken = html.replace(blobs[-1], "AAAA" + blobs[-1][4:], 1)
    assert _load_in_browser(broken, tmp_path)["errors"] != []
