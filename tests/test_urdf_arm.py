"""A user's arm from its URDF (models/robots/urdf.py): what the loader derives, and one-line
errors for bad robot descriptions."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant
from safl.models.robots.urdf import RobotConfigError, choose_q0, load_arm, package_root, q0_candidates, resolve_urdf

XARM7 = "package://example-robot-data/robots/xarm_description/urdf/xarm7.urdf"
UR10 = "package://example-robot-data/robots/ur_description/urdf/ur10_robot.urdf"
PANDA = "package://example-robot-data/robots/panda_description/urdf/panda.urdf"


def _load(urdf, frame, **kw):
    plant = MultibodyPlant(0.0)
    arm = load_arm(plant, urdf, frame, **kw)
    plant.Finalize()
    return plant, arm


def _two_link(tmp_path: Path, joint_type: str = "revolute", *, base_joint: str = "", frame_extra: str = "") -> Path:
    """A 2-link arm along +x (stretched at q = 0); ``base_joint`` is inserted between world and base."""
    link = (
        '<link name="{n}"><inertial><mass value="1"/><origin xyz="0.25 0 0"/>'
        '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'
        '<visual><geometry><mesh filename="meshes/{n}.obj"/></geometry></visual></link>'
    )
    text = (
        '<robot name="two">'
        + link.format(n="base")
        + link.format(n="l1")
        + link.format(n="l2")
        + base_joint
        + f'<joint name="j1" type="{joint_type}"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>'
        '<limit lower="-1" upper="1" effort="5" velocity="1"/><dynamics damping="0.5" friction="0.2"/></joint>'
        '<joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.5 0 0"/>'
        '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="5" velocity="1"/></joint>' + frame_extra + "</robot>"
    )
    path = tmp_path / "two.urdf"
    path.write_text(text)
    (tmp_path / "meshes").mkdir(exist_ok=True)
    for n in ("base", "l1", "l2"):  # a one-triangle mesh so the parser finds a file
        (tmp_path / "meshes" / f"{n}.obj").write_text("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nf 1 2 3\n")
    return path


# ------------------------------------------------------------------ what is derived
def test_xarm7_as_shipped_one_actuator_per_joint_friction_reported_once(caplog, capfd, monkeypatch):
    import safl.models.robots.urdf as urdf_arm

    monkeypatch.setattr(urdf_arm, "_FRICTION_REPORTED", set())  # as in a fresh process
    with caplog.at_level(logging.WARNING, logger="safl"):
        plant, arm = _load(XARM7, "link7")
        _load(XARM7, "link7")  # a second load in the same process: no second line
    assert [j.name() for j in arm.joints] == [f"joint{i}" for i in range(1, 8)]
    assert plant.num_actuators() == 7 and plant.num_positions() == 7  # transmissions declared: still one each
    friction_lines = [r for r in caplog.records if "friction=" in r.getMessage()]
    assert len(friction_lines) == 1 and "7 joints" in friction_lines[0].getMessage()
    assert "warning" not in capfd.readouterr().err.lower()  # Drake itself printed nothing
    np.testing.assert_allclose(arm.viscous_friction, [10, 10, 5, 5, 5, 2, 2])  # damping= kept
    np.testing.assert_allclose(arm.q_upper[-1], 2 * np.pi)
    np.testing.assert_allclose(arm.effort_limits[0], 50.0)
    np.testing.assert_array_equal(arm.rotor_inertia, np.zeros(7))  # as shipped


def test_file_without_transmissions_gets_actuators_and_rotor_inertia_lands_on_M():
    plant0, arm0 = _load(UR10, "tool0")
    plant1, arm1 = _load(UR10, "tool0", rotor_inertia=[0.1, 0.1, 0.1, 0.025, 0.025, 0.025])
    assert plant0.num_actuators() == 6 == arm0.num_joints
    q = np.array([0.1, -1.0, 1.2, -1.5, -1.2, 0.3])
    ctx0, ctx1 = plant0.CreateDefaultContext(), plant1.CreateDefaultContext()
    plant0.SetPositions(ctx0, q)
    plant1.SetPositions(ctx1, q)
    dM = plant1.CalcMassMatrix(ctx1) - plant0.CalcMassMatrix(ctx0)
    np.testing.assert_allclose(dM, np.diag([0.1, 0.1, 0.1, 0.025, 0.025, 0.025]), atol=1e-12)


def test_off_chain_joints_are_welded_and_q0_from_the_srdf():
    plant, arm = _load(PANDA, "panda_link8")
    assert plant.num_positions() == 7  # both fingers (one a mimic) welded
    c = choose_q0(plant, arm, q0_candidates(PANDA, arm), 0.01)
    q0, source = c.q0, c.source
    assert source == "SRDF state 'default'"
    np.testing.assert_allclose(q0, [0, -0.785, 0, -2.356, 0, 1.571, 0.785], atol=1e-3)


def test_mid_limits_when_no_srdf_and_rejected_when_singular(tmp_path):
    path = _two_link(tmp_path)
    plant, arm = _load(path, "l2", p_EP=(0.5, 0, 0), task_axes=(0, 1))
    cands = q0_candidates(path, arm)
    assert [s for _, s in cands] == ["the middle of the joint limits"]
    # the middle of [-1, 1] is q = 0: stretched, sigma_min(J) = 0 -> one line asking for q0
    with pytest.raises(RobotConfigError, match=r"^robot\.q0: no initial configuration given .* give robot\.q0 \(2"):
        choose_q0(plant, arm, cands, 0.01, search=False)
    # negative control: a bent pose passes the same test
    q0 = choose_q0(plant, arm, [(np.array([0.0, 0.8]), "given")], 0.01, search=False).q0
    np.testing.assert_allclose(q0, [0.0, 0.8])
    # the search inside the limits finds a bent, well-conditioned pose where the middle is singular
    c = choose_q0(plant, arm, cands, 0.01)
    assert c.source == "the search inside the joint limits" and c.relative_sigma >= 0.1 and abs(c.q0[1]) > 0.3


def test_relative_meshes_and_a_base_not_attached_to_world(tmp_path):
    plant, arm = _load(_two_link(tmp_path), "l2")
    assert plant.num_positions() == 2  # base welded to the world: no floating joint
    assert arm.num_joints == 2


def test_stl_visuals_become_obj_that_meshcat_shows(tmp_path, monkeypatch, capfd):
    """The xArm7's visuals are .stl, which Drake's Meshcat does not show: they are converted."""
    from pydrake.geometry import Mesh, Role
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    monkeypatch.setenv("SAFL_CACHE_DIR", str(tmp_path))
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    load_arm(plant, XARM7, "link7")
    plant.Finalize()
    inspector = scene_graph.model_inspector()
    shapes = [inspector.GetShape(g) for g in inspector.GetAllGeometryIds(Role.kIllustration)]
    assert len(shapes) == 8 and all(isinstance(s, Mesh) for s in shapes)
    assert all(
        Path(s.source().path()).suffix == ".obj" and Path(s.source().path()).parent == tmp_path / "meshes"
        for s in shapes
    )
    # the converted mesh keeps the geometry: same vertex count as the source .stl
    import trimesh

    src = trimesh.load(str(resolve_urdf(XARM7).parents[1] / "meshes/xarm7/visual/link1.stl"), force="mesh")
    conv = trimesh.load(next(s.source().path() for s in shapes if "link1-" in str(s.source().path())), force="mesh")
    np.testing.assert_allclose(conv.bounds, src.bounds, atol=1e-6)
    assert "only supports mesh" not in capfd.readouterr().err.lower()


def test_resolve_package_url_and_path():
    path = resolve_urdf(XARM7)
    assert path == package_root() / "robots/xarm_description/urdf/xarm7.urdf"
    assert resolve_urdf(str(path)) == path


# ------------------------------------------------------------------ bad robot blocks
@pytest.mark.parametrize(
    "case, pattern",
    [
        ("missing file", r"^robot\.urdf: no file at"),
        ("unknown package", r"^robot\.urdf: package 'no_such_pkg' is not known"),
        ("not urdf", r"^robot\.urdf: expected a \.urdf file"),
        ("unknown frame", r"^robot\.end_effector_frame: no link 'hand' in two\.urdf \(links: base, l1, l2\)"),
        ("floating joint", r"^robot\.end_effector_frame: joint 'j1' on the path .* is floating"),
        ("zero joints", r"^robot\.end_effector_frame: link 'base' has no movable joint"),
        ("two roots", r"^robot\.urdf: two\.urdf: expected one base link \(a tree\), found the roots"),
    ],
)
def test_bad_robot_blocks_give_one_line(tmp_path, case, pattern):
    frame = "l2"
    if case == "missing file":
        urdf = tmp_path / "none.urdf"
    elif case == "unknown package":
        urdf = "package://no_such_pkg/arm.urdf"
    elif case == "not urdf":
        urdf = tmp_path / "arm.sdf"
        urdf.write_text("<sdf/>")
    elif case == "floating joint":
        urdf = _two_link(tmp_path, "floating")
    elif case == "two roots":
        urdf = _two_link(tmp_path, frame_extra='<link name="loose"/>')
    else:
        urdf = _two_link(tmp_path)
        frame = {"unknown frame": "hand", "zero joints": "base"}[case]
    with pytest.raises(RobotConfigError, match=pattern) as err:
        _load(urdf, frame)
    assert "\n" not in str(err.value)
