"""Meshcat views of a closed-loop run: live in the browser, and a self-contained HTML replay.

Two ways in, for two uses:

- **Live** (:func:`simulate_live`, ``safl simulate --meshcat``): a ``MeshcatVisualizer``
  is added to the closed-loop builder (:func:`add_meshcat_visualizer`, with the diagram's
  own ``SceneGraph``), so the browser shows the arm while the simulator runs; the run is
  also recorded and published as an animation when it ends (the browser's
  "Animation" controls replay it). The visualizer's periodic publish makes the
  integrator stop every ``publish_period`` (a step-size cap), so the run's figures may
  differ from a run without the viewer by about the integrator's tolerance.
- **Replay** (:func:`write_html_replay`, ``safl simulate --html FILE``): the run is
  simulated as usual and then replayed from its log into Meshcat's recording at a
  uniform frame rate (joint positions at the frame times by the cubic Hermite
  interpolation of the logged ``q``, ``qdot`` for a continuous plant, linear for a
  discrete one), so the figures are exactly those of the plain run. The recording
  spans the whole run, ``[0, duration_s]``. ``meshcat.StaticHtml()`` then writes one
  file that needs no server.

Both draw the desired path (the trajectory on a fine grid) and the actual end-effector
path (the true task error's reconstruction on a fine grid for a continuous plant, the
logged task position otherwise) as lines in the task plane, at :data:`DESIRED_PATH` and
:data:`ACTUAL_PATH`. The arm is drawn from its model file's visual geometry (the planar
arms' links are cylinders; arms with meshes show their meshes).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Mapping

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Rgba, StartMeshcat
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

#: Meshcat paths of the two lines.
DESIRED_PATH = "/safl/desired_path"
ACTUAL_PATH = "/safl/actual_path"  # the actual end-effector path
#: Replay frame rate [frames / s].
REPLAY_FPS = 32.0
#: Grid [s] on which the desired path is drawn.
PATH_GRID_S = 0.01
#: colours of the desired and actual paths in Meshcat
DESIRED_RGBA = Rgba(0.85, 0.1, 0.1, 1.0)
#: colour of the actual path
ACTUAL_RGBA = Rgba(0.1, 0.3, 0.9, 1.0)


#: Meshcat's default perspective camera: vertical field of view [deg]
CAMERA_FOV_DEG = 75.0
#: the framed sphere fills this fraction of the view (a margin around the robot and its path)
CAMERA_FILL = 0.8
#: viewing direction of a spatial arm (from the target towards the camera, world frame):
#: in front (+x), to the right (-y) and above (+z)
SPATIAL_VIEW = (1.0, -1.4, 0.9)
#: viewing direction of a planar arm moving in the x-z plane: from -y, square to its plane
PLANAR_VIEW = (0.0, -1.0, 0.0)


def quiet_meshcat() -> Meshcat:
    """A Meshcat server for writing HTML files only: started without its "Meshcat listening
    for connections at ..." log line (nobody is meant to connect to it)."""
    import logging

    logger = logging.getLogger("drake")
    level = logger.level
    logger.setLevel(max(level, logging.WARNING))
    try:
        return Meshcat()
    finally:
        logger.setLevel(level)


def camera_pose(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(camera_position, target)`` [m], world frame, shapes ``(3,)``: a view that frames
    every point of ``points`` (``(3, N)``: the robot's body origins over the run and its
    paths). The target is the centre of their bounding box; the camera looks at it from
    :data:`PLANAR_VIEW` when the points lie in an ``x-z`` plane (the planar arms), else
    from :data:`SPATIAL_VIEW`, at the distance where the box's bounding sphere fills
    :data:`CAMERA_FILL` of the vertical field of view :data:`CAMERA_FOV_DEG`."""
    points = np.asarray(points, float)
    if points.ndim != 2 or points.shape[0] != 3 or points.shape[1] == 0 or not np.all(np.isfinite(points)):
        raise ValueError(f"points: expected a finite (3, N) array with N >= 1, got shape {points.shape}")
    lo, hi = points.min(axis=1), points.max(axis=1)
    target = 0.5 * (lo + hi)
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 0.05)
    planar = (hi[1] - lo[1]) <= 1e-6 * max(radius, 1.0)
    view = np.asarray(PLANAR_VIEW if planar else SPATIAL_VIEW, float)
    distance = radius / (CAMERA_FILL * np.sin(np.radians(CAMERA_FOV_DEG) / 2))
    return target + distance * view / np.linalg.norm(view), target


def add_meshcat_visualizer(
    builder: DiagramBuilder, scene_graph, meshcat: Meshcat, publish_period: float = 1.0 / REPLAY_FPS
) -> MeshcatVisualizer:
    """Adds a ``MeshcatVisualizer`` of ``scene_graph``'s illustration geometry to
    ``builder`` (call before ``Build()``). ``publish_period`` [s], > 0."""
    if not (np.isfinite(publish_period) and publish_period > 0):
        raise ValueError(f"publish_period: must be a finite value > 0 s, got {publish_period}")
    params = MeshcatVisualizerParams()
    params.publish_period = float(publish_period)
    return MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, params)


def task_to_world(points: np.ndarray, task_axes) -> np.ndarray:
    """Task-space points ``(N, m)`` as world points ``(3, N)`` (the other axes 0)."""
    points = np.atleast_2d(np.asarray(points, float))
    out = np.zeros((3, points.shape[0]))
    for k, axis in enumerate(task_axes):
        out[axis] = points[:, k]
    return out


def desired_path(result, dt: float = PATH_GRID_S) -> tuple[np.ndarray, np.ndarray]:
    """``(t, x_d)``: the trajectory ``x_d(t)`` on a grid of step ``dt`` over the run."""
    trajectory = result.closed_loop.trajectory
    t = np.append(np.arange(0.0, result.sim_time_s, dt), result.sim_time_s)
    if hasattr(trajectory, "evaluate"):
        return t, np.array([trajectory.evaluate(ti)[0] for ti in t])
    return result.t, result.x_d


def actual_path(result) -> tuple[np.ndarray, np.ndarray]:
    """``(t, x)``: the end-effector path, ``x_d - e`` on the fine grid when the run has
    one (continuous plant), else the logged task position (a pose task: the position part)."""
    k = 3 if result.scenario.robot.task == "pose" else None
    if result.t_fine is not None:
        t = result.t_fine
        traj = result.closed_loop.trajectory
        return t, np.array([traj.evaluate(ti)[0][:k] for ti in t]) - result.e_fine[:, :k]
    return result.t, result.x[:, :k]


#: Meshcat paths of the desired and the actual task frames (pose tasks)
DESIRED_FRAME, ACTUAL_FRAME = "/safl/desired_frame", "/safl/actual_frame"
#: triad axis length and radius [m]
TRIAD_LENGTH, TRIAD_RADIUS = 0.08, 0.004


def _add_triad(meshcat: Meshcat, path: str, opacity: float) -> None:
    """Three cylinders along the x (red), y (green), z (blue) axes of the frame at ``path``."""
    from pydrake.geometry import Cylinder, Rgba
    from pydrake.math import RigidTransform, RollPitchYaw

    for name, rpy, offset, rgb in (
        ("x", (0.0, np.pi / 2, 0.0), (1, 0, 0), (1.0, 0.1, 0.1)),
        ("y", (-np.pi / 2, 0.0, 0.0), (0, 1, 0), (0.1, 0.8, 0.1)),
        ("z", (0.0, 0.0, 0.0), (0, 0, 1), (0.1, 0.2, 1.0)),
    ):
        meshcat.SetObject(f"{path}/{name}", Cylinder(TRIAD_RADIUS, TRIAD_LENGTH), Rgba(*rgb, opacity))
        meshcat.SetTransform(
            f"{path}/{name}",
            RigidTransform(RollPitchYaw(*rpy), 0.5 * TRIAD_LENGTH * np.asarray(offset, float)),
        )


def animate_pose_triads(meshcat: Meshcat, result, animation, plant, arm, plant_context, t_frames, Q) -> None:
    """On a pose task: the desired (translucent) and the actual task frames as triads, moved in
    ``animation`` (the replay's recording) at every frame ``t_frames`` with joint positions ``Q``."""
    from pydrake.common.eigen_geometry import Quaternion
    from pydrake.math import RigidTransform, RotationMatrix

    _add_triad(meshcat, DESIRED_FRAME, 0.45)
    _add_triad(meshcat, ACTUAL_FRAME, 1.0)
    traj = result.closed_loop.trajectory
    p_EP = np.asarray(arm.p_EP, float)
    for t, q in zip(t_frames, Q):
        for k, joint in enumerate(arm.joints):
            joint.set_angle(plant_context, float(q[k]))
        X_WE = plant.CalcRelativeTransform(plant_context, plant.world_frame(), arm.end_effector_frame)
        x_d = traj.evaluate(float(t))[0]
        frame = animation.frame(float(t))
        X_WD = RigidTransform(RotationMatrix(Quaternion(x_d[3:7] / np.linalg.norm(x_d[3:7]))), x_d[:3])
        animation.SetTransform(frame, DESIRED_FRAME, X_WD)
        animation.SetTransform(frame, ACTUAL_FRAME, RigidTransform(X_WE.rotation(), X_WE.multiply(p_EP)))


def draw_paths(meshcat: Meshcat, result, line_width: float = 3.0) -> None:
    """Draws the desired (red) and actual (blue) end-effector paths of ``result``."""
    axes = result.closed_loop.arm.task_axes
    meshcat.SetLine(DESIRED_PATH, task_to_world(desired_path(result)[1], axes), line_width, DESIRED_RGBA)
    meshcat.SetLine(ACTUAL_PATH, task_to_world(actual_path(result)[1], axes), line_width, ACTUAL_RGBA)


def joint_positions_at(result, t_query: np.ndarray) -> np.ndarray:
    """The driven joints' positions ``(K, n)`` at ``t_query`` from the run's log."""
    from safl.analysis.runs.simulation import hermite_positions

    t_query = np.clip(t_query, result.t[0], result.t[-1])
    if result.closed_loop.plant.time_step() == 0 and len(result.t) > 1:
        return hermite_positions(result.t, result.q, result.v, t_query)
    return np.column_stack([np.interp(t_query, result.t, result.q[:, k]) for k in range(result.q.shape[1])])


def _check_result(result) -> None:
    if result.closed_loop is None:
        raise ValueError("result: needs the closed loop (simulate(..., keep_diagram=True))")


def record_replay(result, meshcat: Meshcat, fps: float = REPLAY_FPS) -> MeshcatVisualizer:
    """Replays ``result`` into ``meshcat``'s recording (frames every ``1 / fps`` s over
    ``[0, sim_time_s]``, the last frame at ``sim_time_s``), publishes the recording and
    draws both paths. Returns the visualizer (its ``get_recording()`` holds the frames)."""
    from safl.models.assembly.controller_side import with_tool_offset
    from safl.models.robots.registry import add_robot  # planar or spatial arm (models/robots/arms.py: visual meshes)

    _check_result(result)
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps: must be a finite value > 0, got {fps}")
    scenario = result.scenario
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    arm = with_tool_offset(add_robot(plant, scenario.robot.variant), scenario)
    plant.Finalize()
    meshcat.Delete()
    visualizer = add_meshcat_visualizer(builder, scene_graph, meshcat, publish_period=1.0 / fps)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(context)
    vc = visualizer.GetMyContextFromRoot(context)
    t_frames = np.append(np.arange(0.0, result.sim_time_s, 1.0 / fps), result.sim_time_s)
    Q = joint_positions_at(result, t_frames)
    visualizer.StartRecording(set_transforms_while_recording=False)
    for t, q in zip(t_frames, Q):
        context.SetTime(float(t))
        for k, joint in enumerate(arm.joints):
            joint.set_angle(pc, float(q[k]))
        visualizer.ForcedPublish(vc)
    visualizer.StopRecording()
    if scenario.robot.task == "pose":  # the desired and the actual frames as triads
        animate_pose_triads(meshcat, result, visualizer.get_mutable_recording(), plant, arm, pc, t_frames, Q)
    visualizer.PublishRecording()
    draw_paths(meshcat, result)
    position, target = camera_pose(_framed_points(result, plant, arm, pc, Q))
    meshcat.SetCameraPose(position, target)
    return visualizer


def _framed_points(result, plant, arm, plant_context, Q: np.ndarray, max_frames: int = 200) -> np.ndarray:
    """What the replay's camera frames, ``(3, N)`` [m]: the world origin (the robot's base),
    the origins of every body of ``arm`` (in the replay's ``plant``) at up to ``max_frames``
    of the replay's joint positions ``Q`` (``(K, n)``), and the desired and actual paths."""
    from pydrake.multibody.tree import BodyIndex

    bodies = [plant.get_body(BodyIndex(i)) for i in range(1, plant.num_bodies())]
    points = [np.zeros((3, 1))]
    for q in Q[:: max(1, len(Q) // max_frames)]:
        for k, joint in enumerate(arm.joints):
            joint.set_angle(plant_context, float(q[k]))
        points.append(np.column_stack([plant.EvalBodyPoseInWorld(plant_context, b).translation() for b in bodies]))
    axes = result.closed_loop.arm.task_axes
    points += [task_to_world(desired_path(result)[1], axes), task_to_world(actual_path(result)[1], axes)]
    return np.hstack(points)


def write_html_replay(result, path: str | Path, meshcat: Meshcat | None = None, fps: float = REPLAY_FPS) -> Path:
    """Writes the self-contained HTML replay of ``result`` (needs the closed loop:
    ``simulate(..., keep_diagram=True)``) to ``path``; returns the path. ``meshcat``:
    a server to reuse (if ``None``, one is started on a free port without its "listening"
    log line: :func:`quiet_meshcat`). The camera frames the robot and its paths
    (:func:`camera_pose`)."""
    _check_result(result)
    meshcat = meshcat or quiet_meshcat()
    record_replay(result, meshcat, fps=fps)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(meshcat.StaticHtml())
    return path


def write_replays(
    results: Mapping[str, object], out_dir: str | Path, meshcat: Meshcat | None = None, fps: float = REPLAY_FPS
) -> dict[str, Path]:
    """One HTML replay per run: ``{name: out_dir / f"replay-{name}.html"}`` (e.g. one per
    Jacobian case of ``safl reproduce``). The runs need their closed loops."""
    meshcat = meshcat or quiet_meshcat()
    out_dir = Path(out_dir)
    return {
        name: write_html_replay(res, out_dir / f"replay-{name}.html", meshcat, fps) for name, res in results.items()
    }


def replay_links_markdown(paths: Mapping[str, Path], relative_to: str | Path) -> str:
    """A markdown list linking the replays (for ``index.md``)."""
    lines = ["## Replays (Meshcat, open in a browser)", ""]
    for name, p in paths.items():
        lines.append(f"- [{name}]({Path(p).relative_to(relative_to).as_posix()})")
    return "\n".join(lines) + "\n"


def meshcat_builder_hook(meshcat: Meshcat, publish_period: float = 1.0 / REPLAY_FPS) -> Callable:
    """A ``builder_hook(builder, plant, scene_graph)`` for
    :func:`~safl.models.assembly.closed_loop.build_closed_loop` that adds a recording
    ``MeshcatVisualizer``; the visualizer is kept in the hook's ``visualizer`` attribute."""

    def hook(builder, plant, scene_graph):
        hook.visualizer = add_meshcat_visualizer(builder, scene_graph, meshcat, publish_period)
        hook.visualizer.StartRecording(set_transforms_while_recording=True)

    hook.visualizer = None
    return hook


def simulate_live(
    scenario,
    meshcat: Meshcat | None = None,
    *,
    print_url: Callable[[str], None] | None = print,
    publish_period: float = 1.0 / REPLAY_FPS,
    **simulate_kwargs,
):
    """Simulates ``scenario`` with the arm shown live in Meshcat (prints the URL via
    ``print_url``); when the run ends, publishes its recording and draws both paths.
    Returns ``(result, meshcat)``."""
    from safl.analysis.runs.simulation import simulate

    meshcat = meshcat or StartMeshcat()
    if print_url is not None:
        print_url(f"Meshcat: {meshcat.web_url()}")
    hook = meshcat_builder_hook(meshcat, publish_period)
    result = simulate(scenario, keep_diagram=True, builder_hook=hook, **simulate_kwargs)
    hook.visualizer.StopRecording()
    hook.visualizer.PublishRecording()
    draw_paths(meshcat, result)
    return result, meshcat
