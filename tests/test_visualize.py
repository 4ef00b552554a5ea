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
from safl.analysis.runs.simulation import simulate
from safl.analysis.views.visualize import ACTUAL_PATH, DESIRED_PATH, REPLAY_FPS, write_html_replay
from safl.models.robots.planar import LINK_LENGTHS
from safl.models.scenarios.io import load_scenario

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


def camera_of(cmds) -> tuple[np.ndarray, np.ndarray]:
    """``(position, target)`` of the replay's camera in Drake's world frame (z up), from the
    file's commands (Meshcat's three.js frame is y up: (x, y, z)_three = (x, z, -y)_drake)."""
    (pos,) = [
        c["value"]
        for c in cmds
        if c.get("type") == "set_property"
        and c.get("path") == "/Cameras/default/rotated/<object>"
        and c.get("property") == "position"
    ]
    (target,) = [c["value"] for c in cmds if c.get("type") == "set_target"]

    def to_drake(v):
        return np.array([v[0], -v[2], v[1]], float)

    return to_drake(pos), to_drake(target)


def _world_points(res) -> np.ndarray:
    """Independently of the replay: every body origin of the arm at every logged step (the
    simulated plant's forward kinematics) and the logged task positions, ``(3, N)`` [m]."""
    from pydrake.multibody.tree import BodyIndex

    plant, arm = res.closed_loop.plant, res.closed_loop.arm
    ctx = plant.CreateDefaultContext()
    pts = []
    for q in res.q:
        for k, j in enumerate(arm.joints):
            j.set_angle(ctx, float(q[k]))
        for i in range(1, plant.num_bodies()):
            pts.append(plant.EvalBodyPoseInWorld(ctx, plant.get_body(BodyIndex(i))).translation())
    x = np.zeros((len(res.x), 3))
    x[:, list(arm.task_axes)] = res.x
    return np.column_stack(pts + list(x))


def _view_angles(points, position, target) -> np.ndarray:
    """Angle [deg] of each point off the camera's line of sight."""
    axis = (target - position) / np.linalg.norm(target - position)
    d = points - position[:, None]
    return np.degrees(np.arccos(np.clip(axis @ d / np.linalg.norm(d, axis=0), -1, 1)))


def _angular_size(points, position) -> float:
    """Largest angle [deg] between two of the points seen from the camera."""
    d = points[:, :: max(1, points.shape[1] // 300)] - position[:, None]
    d /= np.linalg.norm(d, axis=0)
    return float(np.degrees(np.arccos(np.clip(d.T @ d, -1, 1)).max()))


@pytest.mark.parametrize("name", ["known-jacobian", "redundant", "ur5-known-jacobian"])
def test_replay_camera_frames_the_robot_and_its_path(name, tmp_path, caplog):
    """The replay's camera looks at the robot: every body origin over the run and the path
    lie inside Meshcat's 75 deg field of view (within 0.9 of its half-angle), and they span
    more than half of it (the robot is not tiny); the planar arms are seen square to their
    x-z plane. Writing the file starts no "Meshcat listening" log line. Negative control:
    Meshcat's default camera (three.js position (0, 1, 3) at the origin) shows the planar
    arm across less than a fifth of the field of view."""
    import logging

    caplog.set_level(logging.INFO, logger="drake")
    s = load_scenario(name)
    s.duration_s = 1.0
    res = simulate(s, keep_diagram=True)
    html = write_html_replay(res, tmp_path / "run.html").read_text()
    assert not [r for r in caplog.records if "listening" in r.getMessage()]
    position, target = camera_of(meshcat_commands(html))
    points = _world_points(res)
    angles = _view_angles(points, position, target)
    assert angles.max() <= 0.9 * 37.5 and _angular_size(points, position) > 0.5 * 75.0
    if name != "ur5-known-jacobian":  # planar: the line of sight is the y axis
        np.testing.assert_allclose((target - position)[[0, 2]], 0.0, atol=1e-12)
    else:
        assert min(abs(target - position)) > 0.1  # an oblique view of the spatial arm
    if name == "known-jacobian":
        assert _angular_size(points, np.array([0.0, -3.0, 1.0])) < 75.0 / 5


def test_writing_html_without_a_server_logs_no_listening_line(caplog):
    """quiet_meshcat starts its server without the INFO line; negative control: a plain
    Meshcat() logs it."""
    import logging

    from pydrake.geometry import Meshcat
    from safl.analysis.views.visualize import quiet_meshcat

    caplog.set_level(logging.INFO, logger="drake")
    quiet_meshcat()
    assert not [r for r in caplog.records if "listening" in r.getMessage()]
    Meshcat()
    assert [r for r in caplog.records if "listening" in r.getMessage()]


def test_fig6_caption_fits_the_figure():
    """A long Fig. 6 caption is wrapped to the figure's width: drawn at the PNG resolution,
    its box lies inside the figure and below the axes. Negative control: the caption broken
    every 120 characters (as before) runs past the right edge."""
    import textwrap

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from safl.analysis.views import plots

    caption = (
        "Fig. 6 (uncertain-jacobian-pe, afl, seed 0): link-length estimates l_hat_k(t) (solid) against the "
        "true lengths (dashed) over 60 s of a circle of radius 0.1 m about (0.55, 0.25) m at 1 rad/s, "
        "Gamma_J = diag(10.0, 10.0). Measured excitation lambda_min(int W_J^T W_J dt) = 3.67 rad^2/s, "
        "predicted contraction exponent min(Gamma_J) lambda_min / max(alpha) = 4.59; at the end l_hat = "
        "(0.3017, 0.2523) m against (0.30, 0.25) m, link_length_error_final = 0.00925: the estimates converge."
    )
    t = np.linspace(0, 1, 5)
    est = np.column_stack([0.5 - 0.2 * t, 0.5 - 0.25 * t])

    def caption_box(fig):
        fig.set_dpi(plots.DPI)
        renderer = FigureCanvasAgg(fig).get_renderer()
        fig.draw(renderer)
        (text,) = fig.texts
        return text.get_window_extent(renderer), min(ax.get_tightbbox(renderer).y0 for ax in fig.axes)

    fig = plots.link_lengths_figure(t, est, np.array([0.3, 0.25]), "Fig. 6", caption=caption)
    box, axes_bottom = caption_box(fig)
    assert 0 <= box.x0 and box.x1 <= fig.bbox.x1 and 0 <= box.y0 and box.y1 <= axes_bottom
    old = plots.link_lengths_figure(t, est, np.array([0.3, 0.25]), "Fig. 6", caption="x")
    old.texts[0].set_text("\n".join(textwrap.wrap(caption, 120)))
    assert caption_box(old)[0].x1 > old.bbox.x1


def test_pose_replay_animates_the_desired_and_the_actual_frames(tmp_path, meshcat):
    """A pose run's replay holds two triads whose animated positions at the last frame are the
    desired position p_d(T) and the forward kinematics of the final q (the plant, independently)."""
    from safl.analysis.views.visualize import ACTUAL_FRAME, DESIRED_FRAME
    from safl.models.robots.registry import make_robot_plant

    s = load_scenario("ur5-pose")
    s.duration_s = 1.0
    res = simulate(s, keep_diagram=True)
    html = write_html_replay(res, tmp_path / "pose.html", meshcat).read_text()
    (anim,) = [c for c in meshcat_commands(html) if c.get("type") == "set_animation"]
    tracks = {a["path"]: a["clip"] for a in anim["animations"]}
    plant, arm = make_robot_plant("ur5")
    ctx = plant.CreateDefaultContext()
    for k, j in enumerate(arm.joints):
        j.set_angle(ctx, res.q[-1][k])
    X = plant.CalcRelativeTransform(ctx, plant.world_frame(), arm.end_effector_frame)
    expected = {
        DESIRED_FRAME: res.closed_loop.trajectory.evaluate(res.sim_time_s)[0][:3],
        ACTUAL_FRAME: X.multiply(np.asarray(arm.p_EP, float)),
    }
    for path, p in expected.items():
        (position,) = [t for t in tracks[path]["tracks"] if t["name"] == ".position"]
        np.testing.assert_allclose(position["keys"][-1]["value"], p, atol=1e-6)
    assert any(c.get("path") == f"{DESIRED_FRAME}/z" for c in meshcat_commands(html) if c.get("type") == "set_object")
