"""The spatial arms as scenarios: the frozen YAML files, size validation naming the field and
the expected size, the trajectory block's new kinds and smooth start, the joint-limit
margin metric against a hand computation, and a short closed-loop run per robot whose
error decreases (PD-only on the same run as the negative control)."""

import numpy as np
import pytest
from safl.analysis.runs.metrics import compute_metrics, joint_limit_margin
from safl.analysis.runs.simulation import simulate
from safl.models.assembly.closed_loop import build_closed_loop
from safl.models.assembly.controller_side import initial_task_position
from safl.models.robots.registry import robot_sizes, robot_variants
from safl.models.scenarios.io import available_scenarios, load_scenario, validate_scenario
from safl.models.scenarios.schema import TrajectoryScenario
from safl.systems.tasks.trajectories import SmoothStart, make_trajectory

SPATIAL = {
    "panda-redundant": ("panda", "redundant", 7),
    "ur5-redundant": ("ur5", "redundant", 6),
    "ur5-known-jacobian": ("ur5-wrist-locked", "known", 3),
    "ur5-uncertain-jacobian": ("ur5-wrist-locked", "uncertain", 3),
}


def test_registry_holds_planar_and_spatial_variants():
    assert robot_variants() == ["2dof", "3dof", "panda", "ur5", "ur5-wrist-locked"]
    assert [robot_sizes(v) for v in robot_variants()] == [(2, 2), (3, 2), (7, 3), (6, 3), (3, 3)]
    with pytest.raises(
        ValueError, match=r"^robot.variant: expected one of 2dof, 3dof, panda, ur5, ur5-wrist-locked, got 'kuka'$"
    ):
        robot_sizes("kuka")


@pytest.mark.parametrize("name", sorted(SPATIAL))
def test_spatial_scenarios_load_and_validate(name):
    assert name in available_scenarios()
    s = load_scenario(name)
    variant, law, n = SPATIAL[name]
    assert (s.robot.variant, s.law.name, s.controller) == (variant, law, "afl")
    assert len(s.gains.K_r) == n and s.gains.alpha == [8.0, 8.0, 8.0] and s.gains.rules_per_input == [3, 3, 3]
    assert s.robot.q0 == [] and s.trajectory.kind == "circle" and s.trajectory.smooth_start_s == 1.0
    if law == "redundant":
        assert s.law.subtask.objective == "joint_limits" and s.law.subtask.k_s > 0


def _messages(s):
    with pytest.raises(ValueError) as err:
        validate_scenario(s)
    return str(err.value)


@pytest.mark.parametrize(
    "field, value, expected",
    [
        ("robot.q0", [0.0] * 6, "robot.q0: expected 7"),
        ("robot.v0", [0.0] * 3, "robot.v0: expected 7"),
        ("gains.K_r", [20.0] * 6, "gains.K_r: expected 7"),
        ("gains.alpha", [8.0, 8.0], "gains.alpha: expected 3"),
        ("gains.rules_per_input", [3, 3], "gains.rules_per_input: expected 3"),
        ("trajectory.center", [0.3, 0.5], "trajectory.center: expected 3"),
        ("trajectory.axis_u", [0.0, 1.0], "trajectory.axis_u: expected 3"),
    ],
)
def test_wrong_sizes_name_the_field_and_the_expected_size(field, value, expected):
    s = load_scenario("panda-redundant")
    validate_scenario(s)  # control: the committed file passes
    block, key = field.split(".")
    setattr(getattr(s, block), key, value)
    msg = _messages(s)
    assert msg.startswith(expected) and not msg[len(expected)].isdigit() and "\n" not in msg


@pytest.mark.parametrize(
    "field, value, expected",
    [
        ("Gamma_J", [1.0, 1.0], "law.kinematic_adaptation.Gamma_J: expected 3"),
        (
            "l_hat0",
            [0.5] * 4,
            "law.kinematic_adaptation.Gamma_J, law.kinematic_adaptation.l_hat0: need one entry per link in both, "
            "got 3 and 4",
        ),
    ],
)
def test_wrong_kinematic_adaptation_size(field, value, expected):
    s = load_scenario("ur5-uncertain-jacobian")
    validate_scenario(s)
    setattr(s.law.kinematic_adaptation, field, value)
    msg = _messages(s)
    assert msg.startswith(expected) and (len(msg) == len(expected) or not msg[len(expected)].isdigit())
    assert "\n" not in msg


def test_law_and_robot_must_fit():
    s = load_scenario("ur5-known-jacobian")
    s.robot.variant = "ur5"
    s.gains.K_r = [10.0] * 6
    assert _messages(s) == (
        "law: !Known needs a square Jacobian (n = m), robot.variant 'ur5' has n = 6 joints, m = 3 task coordinates; "
        "robots that fit: 2dof, ur5-wrist-locked; laws that fit 'ur5': !Redundant"
    )  # the names come from the registries
    s = load_scenario("panda-redundant")
    s.trajectory.kind = "paper"
    assert _messages(s).startswith("trajectory.kind: 'paper'")
    s = load_scenario("panda-redundant")
    s.trajectory.smooth_start_s = -1.0
    assert _messages(s).startswith("trajectory.smooth_start_s")


def test_empty_q0_is_the_arms_nominal_configuration_and_planar_files_unchanged():
    s = load_scenario("known-jacobian")
    assert s.robot.q0 == pytest.approx([0.0, np.pi / 2]) and s.trajectory.smooth_start_s == 0.0
    assert s.trajectory.axis_u == [] and s.trajectory.kind == "paper"


# ---------------------------------------------------------------- trajectory kinds from the scenario block
def test_trajectory_kinds_from_the_scenario_block():
    t = np.array([0.0, 0.7, 3.1])
    tr = TrajectoryScenario(
        kind="lissajous",
        center=[0.1, 0.2, 0.3],
        amplitude=[0.05, 0.04, 0.03],
        frequency=[0.5, 1.0, 1.5],
        phases=[0.0, 0.3, 0.6],
    )
    src = make_trajectory(tr)
    for ti in t:  # closed form written out
        x = np.array(
            [0.1 + 0.05 * np.sin(0.5 * ti), 0.2 + 0.04 * np.sin(ti + 0.3), 0.3 + 0.03 * np.sin(1.5 * ti + 0.6)]
        )
        np.testing.assert_allclose(src.evaluate(ti)[0], x, rtol=0, atol=1e-15)
    tr = TrajectoryScenario(
        kind="figure_eight",
        center=[0.0, 0.0, 0.5],
        axis_u=[1.0, 0.0, 0.0],
        axis_v=[0.0, 0.0, 1.0],
        half_width=0.1,
        half_height=0.05,
        rate=0.4,
        phase=0.0,
    )
    src = make_trajectory(tr)
    for ti in t:
        th = 0.4 * ti
        np.testing.assert_allclose(
            src.evaluate(ti)[0], [0.1 * np.sin(th), 0.0, 0.5 + 0.05 * np.sin(2 * th)], rtol=0, atol=1e-15
        )
    tr = TrajectoryScenario(
        kind="circle",
        center=[0.3, 0.0, 0.6],
        axis_u=[0.0, 1.0, 0.0],
        axis_v=[0.0, 0.0, 1.0],
        radius=0.05,
        rate=0.5,
        phase=0.0,
        smooth_start_s=1.0,
    )
    with pytest.raises(ValueError, match="smooth_start_s: the smooth start needs"):
        make_trajectory(tr)
    src = make_trajectory(tr, x_start=[0.3, 0.0, 0.6])
    assert isinstance(src, SmoothStart)
    np.testing.assert_allclose(src.evaluate(0.0)[0], [0.3, 0.0, 0.6], atol=1e-15)
    np.testing.assert_allclose(src.evaluate(2.0)[0], [0.3, 0.05 * np.cos(1.0), 0.6 + 0.05 * np.sin(1.0)], atol=1e-15)


@pytest.mark.parametrize("smooth, e0", [(1.0, 0.0), (0.0, 0.05)])
def test_smooth_start_begins_at_the_arms_actual_position(smooth, e0):
    """With the smooth start the desired position at t = 0 is x(q0) (e(0) = 0); without it
    (negative control) the circle's start point is 5 cm from the hand."""
    s = load_scenario("ur5-known-jacobian")
    s.trajectory.smooth_start_s = smooth
    loop = build_closed_loop(s)
    x0 = initial_task_position(loop.plant, loop.arm, loop.arm.q0)
    x_d0 = loop.trajectory.evaluate(0.0)[0]
    assert np.linalg.norm(x_d0 - x0) == pytest.approx(e0, abs=1e-4)  # centre rounded to 0.1 mm


# ---------------------------------------------------------------- joint-limit margin
def test_joint_limit_margin_hand_computation():
    lower, upper = np.array([-1.0, 0.0, -np.inf]), np.array([1.0, 2.0, np.inf])
    q = np.array(
        [
            [0.0, 1.0, 5.0],  # margins 1.0, 1.0 (third joint: no limit)
            [0.9, 0.3, -7.0],  # 0.1, 0.3
            [-0.5, 1.95, 0.0],
        ]
    )  # 0.5, 0.05
    assert joint_limit_margin(q, lower, upper) == pytest.approx(0.05, abs=1e-15)
    q[1, 0] = 1.2  # crosses the upper limit of joint 1 by 0.2
    assert joint_limit_margin(q, lower, upper) == pytest.approx(-0.2, abs=1e-15)
    assert joint_limit_margin(q[:, 2:], lower[2:], upper[2:]) is None


def test_min_joint_limit_margin_of_a_run_against_the_urdf_limits():
    """The planar 2-DOF arm's joints have the limits +-2.618 rad (the URDF, typed here by
    hand); the metric is the smallest distance over the logged steps and the grid."""
    s = load_scenario("known-jacobian")
    s.duration_s = 1.0
    res = simulate(s)
    m = compute_metrics(res)
    q_all = np.vstack([res.q, res.q_fine])
    expected = np.min(np.minimum(q_all + 2.618, 2.618 - q_all))
    assert m["min_joint_limit_margin_rad"] == pytest.approx(expected, abs=1e-12)
    # the joint at pi/2 is nearest to its limit: 2.618 - pi/2 ~ 1.047 rad
    assert abs(m["min_joint_limit_margin_rad"] - (2.618 - np.pi / 2)) < 0.05
    # negative control: the logged steps alone would be a different (not smaller) figure
    logged = np.min(np.minimum(res.q + 2.618, 2.618 - res.q))
    assert logged >= m["min_joint_limit_margin_rad"]


# ---------------------------------------------------------------- short closed-loop runs per robot
RUNS = {"panda": "panda-redundant", "ur5": "ur5-redundant", "ur5-wrist-locked": "ur5-known-jacobian"}


def _short_run(name, controller, duration=1.5):
    s = load_scenario(name)
    s.controller, s.duration_s = controller, duration
    res = simulate(s)
    t, e = res.t_fine, np.linalg.norm(res.e_fine, axis=1)
    return res, t, e


@pytest.mark.parametrize("robot", sorted(RUNS))
def test_short_closed_loop_error_decreases(robot):
    """AFL, 1.5 s on the committed scenario: e(0) = 0 (smooth start); the arm first sags
    under the uncompensated gravity (the fuzzy estimates start near 0; up to 21 cm on the
    UR5) and the error then falls as the compensator learns: |e(T)| < 1/4 of its peak and
    below 2 cm. PD-only on the same run (negative control) stays near its peak, above 4x the
    AFL's final error."""
    res, t, e = _short_run(RUNS[robot], "afl")
    assert e[0] < 1e-4
    np.testing.assert_allclose(res.e_fine[0], res.e[0], atol=1e-12)  # the grid starts at the first step
    assert np.max(e) >= 0.99 * np.max(np.linalg.norm(res.e, axis=1))  # the grid sees the logged peak
    assert e[-1] < 0.25 * e.max() and e[-1] < 0.02
    _, _, e_pd = _short_run(RUNS[robot], "pd")
    assert e_pd[-1] > 4 * e[-1]
    assert not (e_pd[-1] < 0.25 * e_pd.max())  # the same check fails for PD-only


# ---------------------------------------------------------------- computed torque on a redundant arm
@pytest.mark.parametrize("perturb", [False, True])
def test_redundant_computed_torque_against_the_plants_forward_dynamics(rng, perturb):
    """Panda (n = 7 > m = 3): the plant's own forward dynamics under the computed torque give
    the task acceleration ``xddot_d + K_v edot + K_p e`` and the damped self-motion
    ``N qddot = -K_N N qdot`` (``N = I - J^+ J``). Negative control: a torque 1 N m off on
    one joint breaks them."""
    from pydrake.multibody.tree import JacobianWrtVariable
    from safl.models.robots.registry import make_robot_plant
    from safl.systems.control.baselines import ComputedTorqueController
    from safl.systems.tasks.kinematics import EndEffectorKinematics

    plant, arm = make_robot_plant("panda")
    kin = EndEffectorKinematics(plant, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes)
    alpha = np.array([8.0, 6.0, 7.0])
    ct = ComputedTorqueController(kin, alpha)
    q = arm.q0 + rng.uniform(-0.3, 0.3, 7)
    v = rng.uniform(-0.5, 0.5, 7)
    x_d, xd_d, xdd_d = rng.uniform(-0.1, 0.1, 3) + [0.3, 0.0, 0.6], rng.uniform(-0.1, 0.1, 3), rng.uniform(-1, 1, 3)
    sol = ct.torque(np.concatenate([q, v]), x_d, xd_d, xdd_d)
    tau = sol.tau + (np.eye(7)[2] if perturb else 0.0)
    ctx = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(ctx, np.concatenate([q, v]))
    plant.get_actuation_input_port().FixValue(ctx, tau)
    qdd = plant.EvalTimeDerivatives(ctx).CopyToVector()[7:]
    W = plant.world_frame()
    p = arm.p_EP.reshape(3, 1)
    J = plant.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kV, arm.end_effector_frame, p, W, W)
    Jdv = plant.CalcBiasTranslationalAcceleration(ctx, JacobianWrtVariable.kV, arm.end_effector_frame, p, W, W)[:, 0]
    x = plant.CalcPointsPositions(ctx, arm.end_effector_frame, p, W)[:, 0]
    e, edot = x_d - x, xd_d - J @ v
    xdd_expected = xdd_d + 2 * alpha * edot + alpha**2 * e
    N = np.eye(7) - np.linalg.pinv(J) @ J
    ok_task = np.allclose(J @ qdd + Jdv, xdd_expected, rtol=0, atol=1e-8)
    ok_null = np.allclose(N @ qdd, -2 * alpha.mean() * (N @ v), rtol=0, atol=1e-8)
    assert (ok_task and ok_null) is (not perturb)


# ---------------------------------------------------------------- replay with the arm's meshes
def _mesh_paths(html: str) -> set[str]:
    """Meshcat paths of the mesh objects in a static replay (decoded from its messages)."""
    import base64
    import re

    out = set()
    for blob in re.findall(r"base64,([A-Za-z0-9+/=]{1000,})", html):
        data = base64.b64decode(blob)
        if data.startswith(b"\x83\xa4type\xaaset_object"):
            m = re.search(rb"/drake/visualizer/[\x21-\x7e]*?/Mesh", data)
            if m:
                out.add(m.group(0).decode())
    return out


def test_html_replay_shows_the_arms_meshes(tmp_path):
    """The UR5 replay carries one visual mesh per link (the package's .dae files); the planar
    arm's replay (negative control) has none of them."""
    from pydrake.geometry import StartMeshcat
    from safl.analysis.views.visualize import write_html_replay

    meshcat = StartMeshcat()
    s = load_scenario("ur5-known-jacobian")
    s.duration_s = 0.2
    path = write_html_replay(simulate(s, keep_diagram=True), tmp_path / "ur5.html", meshcat, fps=10)
    meshes = _mesh_paths(path.read_text())
    for link in ("base_link", "shoulder_link", "upper_arm_link", "forearm_link"):
        assert any(f"/{link}/" in p for p in meshes), (link, sorted(meshes))
    s = load_scenario("known-jacobian")
    s.duration_s = 0.2
    path = write_html_replay(simulate(s, keep_diagram=True), tmp_path / "planar.html", meshcat, fps=10)
    assert not any("shoulder_link" in p for p in _mesh_paths(path.read_text()))
