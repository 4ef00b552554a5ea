"""The pose task (systems/tasks/pose.py, systems/tasks/pose_trajectories.py), the input groups of the fuzzy
network and the damped-least-squares option, against independent oracles: rotation matrices
(axis-angle from the trace), finite differences of the plant's forward kinematics and of the
trajectories in time, a brute-force loop over rules written from the documented layout."""

import itertools
import subprocess
import sys

import numpy as np
import pytest
from safl.models.robots.registry import make_robot_plant
from safl.models.scenarios.io import load_scenario
from safl.models.scenarios.schema import OrientationScenario
from safl.systems.control.config import AflConfig
from safl.systems.control.fuzzy import FuzzyNetwork
from safl.systems.control.laws import KnownJacobianLaw, dls_lambda2
from safl.systems.tasks.pose import (
    PoseKinematics,
    orientation_error,
    orientation_error_angle,
    quaternion_to_rotation,
    rotation_to_quaternion,
)
from safl.systems.tasks.pose_trajectories import OrientationPath


def _random_rotation(rng) -> np.ndarray:
    q = rng.normal(size=4)
    return quaternion_to_rotation(q / np.linalg.norm(q))


def _skew_inv(W):
    return np.array([W[2, 1], W[0, 2], W[1, 0]])


def test_orientation_error_against_axis_angle_of_rotation_matrices(rng):
    """eps_e = sin(theta/2) k and eta_e = cos(theta/2) >= 0 of R_e = R_d R^T, with theta, k from
    the trace and the skew part of R_e (an independent formula); both quaternion signs of the
    inputs give the same error."""
    for _ in range(50):
        R, R_d = _random_rotation(rng), _random_rotation(rng)
        R_e = R_d @ R.T
        theta = np.arccos(np.clip((np.trace(R_e) - 1) / 2, -1, 1))
        k = _skew_inv(R_e - R_e.T) / (2 * np.sin(theta))
        for sq, sd in itertools.product((1, -1), repeat=2):
            eps, eta = orientation_error(sd * rotation_to_quaternion(R_d), sq * rotation_to_quaternion(R))
            assert eta >= 0
            np.testing.assert_allclose(eps, np.sin(theta / 2) * k, rtol=0, atol=1e-9)
            np.testing.assert_allclose(eta, np.cos(theta / 2), rtol=0, atol=1e-9)
            np.testing.assert_allclose(orientation_error_angle(np.linalg.norm(eps)), theta, rtol=0, atol=1e-7)


@pytest.fixture(scope="module")
def panda_pose():
    plant, arm = make_robot_plant("panda")
    return plant, arm, PoseKinematics(plant, arm.joints, arm.end_effector_frame, arm.p_EP, characteristic_length=0.5)


def test_pose_measurement_against_finite_differences_of_forward_kinematics(panda_pose, rng):
    """[v; omega] = J qdot: v from central differences of p_WP(q), omega from those of R_WE(q)
    (R' R^T = S(omega)), through CalcRelativeTransform only (not the Jacobian calls)."""
    plant, arm, kin = panda_pose
    ctx = plant.CreateDefaultContext()

    def fk(q):
        for k, j in enumerate(arm.joints):
            j.set_angle(ctx, q[k])
        X = plant.CalcRelativeTransform(ctx, plant.world_frame(), arm.end_effector_frame)
        return X.multiply(np.asarray(arm.p_EP, float)), X.rotation().matrix()

    h = 1e-6
    for _ in range(5):
        q = np.asarray(arm.q0) + rng.uniform(-0.5, 0.5, 7)
        v = rng.normal(size=7)
        meas = kin.measure(np.concatenate([q, v]))
        (p1, R1), (p0, R0) = fk(q + h * v), fk(q - h * v)
        p, R = fk(q)
        np.testing.assert_allclose(meas.x[:3], p, rtol=0, atol=1e-12)
        np.testing.assert_allclose(quaternion_to_rotation(meas.x[3:]), R, rtol=0, atol=1e-12)
        np.testing.assert_allclose(meas.xdot[:3], (p1 - p0) / (2 * h), rtol=0, atol=1e-7)
        np.testing.assert_allclose(meas.xdot[3:], _skew_inv((R1 - R0) / (2 * h) @ R.T), rtol=0, atol=1e-7)
        np.testing.assert_allclose(meas.J @ v, meas.xdot, rtol=0, atol=1e-12)


def test_reduction_gives_the_error_and_the_lyapunov_rate_of_the_proof(panda_pose, rng):
    """e = [p_d - p; L eps_e]; along q(t) = q + t v and a moving desired pose, the time derivative
    of W = |e_p|^2 / 2 + 2 L^2 (1 - eta_e) (finite differences) equals e^T (xdot_d - xdot) in the
    reduced coordinates: the identity that carries Theorem 1 over (docs/pose.md). Negative
    control: W with 1/2 |eps|^2 in place of 2 (1 - eta) does not satisfy it."""
    plant, arm, kin = panda_pose
    L = kin.characteristic_length
    q = np.asarray(arm.q0) + rng.uniform(-0.3, 0.3, 7)
    v = rng.normal(size=7)
    w_d, v_d = rng.normal(size=3), rng.normal(size=3)
    Q0 = rotation_to_quaternion(_random_rotation(rng) @ np.diag([1, 1, 1]))
    R0, p0 = quaternion_to_rotation(Q0), rng.normal(size=3)

    def desired(t):  # constant spatial velocities: R_d(t) = exp(S(w_d) t) R0
        th = np.linalg.norm(w_d) * t
        k = w_d / np.linalg.norm(w_d)
        K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        R = (np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K) @ R0
        return np.concatenate([p0 + v_d * t, rotation_to_quaternion(R), v_d, w_d, np.zeros(6)])

    def W(t, half_eps=False):
        meas, d = kin.reduce(kin.measure(np.concatenate([q + t * v, v])), desired(t))
        e = d[:6] - meas.x
        eps = e[3:] / L
        eta = np.sqrt(max(0.0, 1 - eps @ eps))
        return 0.5 * e[:3] @ e[:3] + (0.5 * L * L * eps @ eps if half_eps else 2 * L * L * (1 - eta)), e, meas, d

    _, e, meas, d = W(0.0)
    np.testing.assert_allclose(e[:3], d[:3] - kin.measure(np.concatenate([q, v])).x[:3], rtol=0, atol=1e-15)
    rate = e @ (d[6:12] - meas.xdot)
    h = 1e-6
    fd = (W(h)[0] - W(-h)[0]) / (2 * h)
    np.testing.assert_allclose(fd, rate, rtol=1e-6, atol=1e-8)
    fd_wrong = (W(h, True)[0] - W(-h, True)[0]) / (2 * h)
    assert abs(fd_wrong - rate) > 1e-3 * abs(rate)


def test_pose_autodiff_measurement_matches_float(panda_pose, rng):
    from pydrake.autodiffutils import ExtractValue, InitializeAutoDiff

    plant, arm, kin = panda_pose
    st = np.concatenate([np.asarray(arm.q0) + rng.uniform(-0.3, 0.3, 7), rng.normal(size=7)])
    m_f = kin.measure(st)
    m_a = kin.to_autodiff().measure(InitializeAutoDiff(st).reshape(-1))
    for a, b in ((m_a.x, m_f.x), (m_a.xdot, m_f.xdot), (m_a.J, m_f.J)):
        np.testing.assert_allclose(ExtractValue(a).reshape(b.shape), b, rtol=0, atol=1e-12)


# ------------------------------------------------------------------ orientation paths
def _omega_from_quaternions(Q1, Q0, h):
    R1, R0 = quaternion_to_rotation(Q1), quaternion_to_rotation(Q0)
    R = quaternion_to_rotation(0.5 * (Q1 + Q0))
    return _skew_inv((R1 - R0) / h @ R.T)


@pytest.mark.parametrize(
    "config",
    [
        OrientationScenario(kind="tool_axis", axis_E=[0.0, 0.6, 0.8], amplitude_rad=0.4, rate=0.7, phase=0.3),
        OrientationScenario(kind="target", quaternion_wxyz=[0.5, 0.5, -0.5, 0.5], start_s=0.5, duration_s=2.0),
        OrientationScenario(kind="hold"),
    ],
    ids=lambda c: c.kind,
)
def test_orientation_path_rates_are_the_derivatives_of_its_quaternions(config, rng):
    """omega_d from central differences of Q_d(t), alpha_d from those of omega_d; the path starts
    at Q_start at rest (blend 1 s for tool_axis)."""
    Q_s = rotation_to_quaternion(_random_rotation(rng))
    path = OrientationPath(config, Q_s, smooth_start_s=1.0)
    Q0, w0, a0 = path.evaluate(0.0)
    np.testing.assert_allclose(quaternion_to_rotation(Q0), quaternion_to_rotation(Q_s), atol=1e-12)
    np.testing.assert_allclose(w0, 0.0, atol=1e-12)
    h = 1e-5
    for t in (0.3, 0.9, 1.4, 2.2, 3.7):
        _, w, a = path.evaluate(t)
        np.testing.assert_allclose(
            w, _omega_from_quaternions(path.evaluate(t + h)[0], path.evaluate(t - h)[0], 2 * h), atol=1e-7
        )
        np.testing.assert_allclose(a, (path.evaluate(t + h)[1] - path.evaluate(t - h)[1]) / (2 * h), atol=1e-5)
    if config.kind == "target":
        Q_end = path.evaluate(10.0)[0]
        np.testing.assert_allclose(
            quaternion_to_rotation(Q_end), quaternion_to_rotation(config.quaternion_wxyz), atol=1e-12
        )


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"quaternion_wxyz": [1.0, 0.1, 0.0, 0.0], "kind": "target", "duration_s": 1.0}, "quaternion_wxyz"),
        ({"axis_E": [0.0, 0.0, 2.0], "kind": "tool_axis"}, "axis_E"),
        ({"quaternion_wxyz": [1.0, 0.0, 0.0, 0.0], "kind": "target", "duration_s": 0.0}, "duration_s"),
        ({"kind": "spin"}, "kind"),
    ],
)
def test_bad_orientation_paths_are_refused_in_one_line(changes, field):
    with pytest.raises(ValueError, match=rf"trajectory\.orientation\.{field}") as err:
        OrientationPath(OrientationScenario(**changes), [1.0, 0.0, 0.0, 0.0])
    assert "\n" not in str(err.value)


@pytest.mark.parametrize(
    "yaml, field",
    [
        ("trajectory:\n  orientation:\n    kind: none\n", "trajectory.orientation.kind"),
        ("robot:\n  characteristic_length_m: 0.0\n", "robot.characteristic_length_m"),
        ("trajectory:\n  orientation:\n    axis_E: [1.0, 1.0, 0.0]\n", "trajectory.orientation.axis_E"),
        ("gains:\n  input_groups: [3, 2]\n", "gains.input_groups"),
        ("gains:\n  dls_epsilon: 0.05\n  dls_lambda_max: 0.0\n", "gains.dls_lambda_max"),
    ],
)
def test_bad_pose_scenarios_fail_in_one_line_before_work(tmp_path, yaml, field):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(yaml)
    out = subprocess.run(
        [sys.executable, "-m", "safl.cli", "simulate", "--scenario", "ur5-pose", "--config", str(cfg), "--check"],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0], out.stderr


def test_uncertain_law_refuses_the_pose_task_in_one_line():
    sc = load_scenario("ur5-pose")
    from safl.models.assembly.controller_side import scenario_controller
    from safl.systems.control.config import Uncertain

    sc.law = Uncertain()
    plant, arm = make_robot_plant("ur5")
    with pytest.raises(ValueError, match="not available on a pose task") as err:
        scenario_controller(plant, arm, sc)
    assert "\n" not in str(err.value)


# ------------------------------------------------------------------ input groups
def _oracle_grouped(rules, groups, p, delta, chi):
    """phi by a loop over rules from the documented layout: row s G + (earlier groups' rules) +
    C-order ravel over the group's inputs; parameter s sum(Lambda) + sum(Lambda[:i]) + j."""
    m = len(rules)
    grids = []
    lo = 0
    for g in groups:
        grids.append(list(range(lo, lo + g)))
        lo += g
    G = sum(int(np.prod([rules[i] for i in ins])) for ins in grids)
    phi = np.zeros(5 * G)

    def mf(u):
        return 1 - 3 * u * u + 2 * abs(u) ** 3 if abs(u) < 1 else 0.0

    for s in range(5):
        row = s * G
        for ins in grids:
            for js in itertools.product(*[range(rules[i]) for i in ins]):
                val = 1.0
                for i, j in zip(ins, js):
                    k = s * sum(rules) + sum(rules[:i]) + j
                    val *= mf(p[k] - delta[k] * chi[s * m + i])
                phi[row] = val
                row += 1
    return phi


@pytest.mark.parametrize("groups", [[3, 3], [1, 1, 1, 1, 1, 1], [2, 4]])
def test_grouped_network_against_a_loop_over_rules_and_finite_differences(groups, rng):
    rules = [3, 2, 3, 2, 3, 2]
    net = FuzzyNetwork(rules, None, groups)
    p, d = rng.uniform(-1, 1, net.b), rng.uniform(0.3, 1.0, net.b)
    chi = rng.uniform(-1.5, 1.5, 30)
    np.testing.assert_allclose(net.phi(p, d, chi), _oracle_grouped(rules, groups, p, d, chi), rtol=0, atol=1e-15)
    Dp, DD = net.jacobians(p, d, chi)
    h = 1e-7
    for k in rng.choice(net.b, 6, replace=False):
        e = np.zeros(net.b)
        e[k] = h
        np.testing.assert_allclose(Dp[:, k], (net.phi(p + e, d, chi) - net.phi(p - e, d, chi)) / (2 * h), atol=1e-6)
        np.testing.assert_allclose(DD[:, k], (net.phi(p, d + e, chi) - net.phi(p, d - e, chi)) / (2 * h), atol=1e-6)
    w, r = rng.normal(size=(net.a, 7)), rng.normal(size=7)
    t = net.afl_terms(w, p, d, chi, r)
    np.testing.assert_allclose(t.dphi_p_T_v, Dp.T @ (w @ r), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(t.dphi_delta_T_v, DD.T @ (w @ r), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(t.dphi_theta, Dp @ p + DD @ d, rtol=1e-12, atol=1e-12)


def test_grouped_compensator_compiled_kernel_matches_numpy_and_one_group_is_the_paper(rng):
    from safl.systems.control.compensators import SelfAdjustingFuzzy
    from safl.systems.control.kernels.fuzzy import afl_evaluate

    chi, r = rng.uniform(-1, 1, 30), rng.normal(size=7)
    for groups in ([3, 3], [1] * 6, [6], []):
        cfg = AflConfig(K_r=[1.0] * 7, alpha=[1.0] * 6, rules_per_input=[3, 2, 3, 3, 2, 3], input_groups=groups)
        comp = SelfAdjustingFuzzy(cfg, 7, 6)
        theta = comp.initial_state(np.random.default_rng(3))
        u_np, d_np = comp.evaluate_numpy(theta, chi, r)
        u_c, d_c = afl_evaluate(theta, chi, r, *comp.compiled().constants)
        np.testing.assert_allclose(u_c, u_np, rtol=0, atol=1e-12)
        np.testing.assert_allclose(d_c, d_np, rtol=0, atol=1e-12)
        if groups == [6]:
            one = (u_c.copy(), d_c.copy())
        if groups == []:  # one group given explicitly is the paper's network, bit for bit
            assert np.array_equal(u_c, one[0]) and np.array_equal(d_c, one[1])


# ------------------------------------------------------------------ damped least squares
def test_dls_lambda2_schedule_and_law():
    assert dls_lambda2(0.05, 0.04, 0.1) == 0.0
    assert dls_lambda2(0.0, 0.04, 0.1) == pytest.approx(0.01)
    assert dls_lambda2(0.02, 0.04, 0.1) == pytest.approx(0.01 * 0.75)
    from safl.systems.tasks.kinematics import TaskMeasurement

    J = np.diag([1.0, 1.0, 0.01])
    meas = TaskMeasurement(q=np.zeros(3), v=np.zeros(3), x=np.zeros(3), xdot=np.zeros(3), J=J)
    x_d, xd_d = np.array([0.0, 0.0, 0.01]), np.zeros(3)
    plain = KnownJacobianLaw(AflConfig(K_r=[1] * 3, alpha=[1.0] * 3, min_sigma_J=1e-3), 3, 3)
    damped = KnownJacobianLaw(
        AflConfig(K_r=[1] * 3, alpha=[1.0] * 3, min_sigma_J=0.1, dls_epsilon=0.04, dls_lambda_max=0.04), 3, 3
    )
    r_plain = plain.evaluate(meas, x_d, xd_d, np.zeros(0), 0.0).r
    r_damped = damped.evaluate(meas, x_d, xd_d, np.zeros(0), 0.0).r  # below min_sigma_J: no guard
    lam2 = 0.04**2 * (1 - (0.01 / 0.04) ** 2)
    np.testing.assert_allclose(r_plain, [0, 0, 1.0], atol=1e-12)
    np.testing.assert_allclose(r_damped, [0, 0, 0.01 * 0.01 / (1e-4 + lam2)], atol=1e-12)
    far = TaskMeasurement(q=np.zeros(3), v=np.zeros(3), x=np.zeros(3), xdot=np.zeros(3), J=np.eye(3))
    assert np.array_equal(
        plain.evaluate(far, x_d, xd_d, np.zeros(0), 0.0).r, damped.evaluate(far, x_d, xd_d, np.zeros(0), 0.0).r
    )


# ------------------------------------------------------------------ Lyapunov rate along pose runs
def test_pose_vdot_agrees_with_its_closed_form_and_a_flipped_sign_is_caught():
    """V = |e_p|^2/2 + 2 L^2 (1 - eta_e) + r'Mr/2 + estimation errors: the chain rule through Drake's
    derivatives (a) and the proof's closed form (b) agree to round-off along a 1.5 s run; assuming
    the torque -J^T e in (b) (a negative control) disagrees by orders of magnitude more."""
    from safl.analysis.bounds.pose_lyapunov import analyse_pose_run
    from safl.analysis.runs.simulation import simulate

    sc = load_scenario("ur5-pose")  # (panda-pose: the CLI test below)
    sc.duration_s = 1.5
    res = simulate(sc, keep_diagram=True)
    good = analyse_pose_run(res, samples=10)
    bad = analyse_pose_run(res, samples=10, design_sign=-1.0)
    assert good["num_samples"] >= 8
    assert good["max_mismatch_over_term_scale"] < 1e-9
    assert bad["max_mismatch_over_term_scale"] > 1e-3
    assert np.all(np.isfinite(good["Vdot_a"]))


def test_check_lyapunov_cli_on_panda_pose_reports_passed(capsys):
    import json

    from safl.cli import main

    code = main(["check-lyapunov", "--scenario", "panda-pose", "--duration", "2", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["passed"] and out["vdot_comparison"]["passed"]
    assert out["vdot_comparison"]["max_mismatch_over_term_scale"] < 1e-6
    assert out["task"] == "pose"


# ------------------------------------------------------------------ compiled and numpy paths
@pytest.mark.parametrize("name", ["panda-pose", "ur5-pose"])
def test_pose_controller_compiled_and_numpy_paths_agree_continuous_and_sampled(name, rng):
    """The pose controller's compiled route (numpy law + compiled grouped AFL) and the numpy path
    give the same outputs and derivatives (continuous) and the same sample (sampled, Euler)."""
    from safl.models.assembly.controller_side import scenario_controller
    from safl.systems.control.controller import TaskSpaceController
    from safl.systems.control.sampled import SampledTaskSpaceController

    sc = load_scenario(name)
    plant, arm = make_robot_plant(sc.robot.variant)
    c = scenario_controller(plant, arm, sc)
    assert c.get_input_port_desired_trajectory().size() == 19
    twin = TaskSpaceController(
        c.kinematics, c.law, c.compensator, c.K_r, initial_estimates=c.initial_estimates(), compiled=False
    )
    assert c._plan is not None and twin._plan is None
    n = len(arm.joints)
    state = np.concatenate([np.asarray(arm.q0) + rng.normal(scale=0.05, size=n), rng.normal(scale=0.3, size=n)])
    Q_d = rotation_to_quaternion(
        quaternion_to_rotation(c.kinematics.measure(state).x[3:]) @ quaternion_to_rotation([1.0, 0.05, -0.03, 0.02])
    )
    desired = np.concatenate([c.kinematics.measure(state).x[:3] + 0.01, Q_d, rng.normal(scale=0.05, size=12)])
    theta = c.initial_estimates() + rng.normal(scale=0.01, size=c.num_estimates)
    outs = []
    for ctrl in (c, twin):
        ctx = ctrl.CreateDefaultContext()
        ctrl.get_input_port_estimated_state().FixValue(ctx, state)
        ctrl.get_input_port_desired_trajectory().FixValue(ctx, desired)
        ctx.SetContinuousState(theta)
        der = ctrl.AllocateTimeDerivatives()
        ctrl.CalcTimeDerivatives(ctx, der)
        outs.append([ctrl.get_output_port_actuation().Eval(ctx), ctrl.get_output_port_task_error().Eval(ctx),
                     der.CopyToVector()])  # fmt: skip
    for a, b in zip(*outs):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(b).max()))
    steps = []
    for ctrl in (c, twin):  # the sampled twin keeps the compiled/numpy choice
        s = SampledTaskSpaceController.from_continuous(ctrl, period_s=1e-3)
        ctx = s.CreateDefaultContext()
        s.get_input_port_estimated_state().FixValue(ctx, state)
        s.get_input_port_desired_trajectory().FixValue(ctx, desired)
        s.write_estimates(ctx, theta)
        values = s.AllocateDiscreteVariables()
        s._periodic_update(ctx, values)
        steps.append(values.get_vector(0).CopyToVector())
    np.testing.assert_allclose(steps[0], steps[1], rtol=1e-12, atol=1e-12 * np.nanmax(np.abs(steps[1])))


def test_near_singular_path_completes_with_dls_and_the_guard_stops_it_without(tmp_path, capsys):
    """ur5-pose-near-singular (20 s): with the damped inverse the run completes through
    sigma_min < min_sigma_J with torques inside the UR5's limits; with dls_epsilon = 0 the guard
    stops it with one line and exit code 1."""
    import json

    from safl.cli import main

    out = tmp_path / "a"
    code = main(["simulate", "--scenario", "ur5-pose-near-singular", "--duration", "20", "--no-plots", "--json",
                 "--out", str(out)])  # fmt: skip
    m = json.loads(capsys.readouterr().out)
    assert code == 0 and m["sim_time_s"] == 20.0
    assert m["min_sigma_J"] < 0.01
    assert np.all(np.array(m["max_tau_abs_per_joint"]) <= [150, 150, 150, 28, 28, 28])
    assert m["max_joint_speed_rad_s"] > 0
    off = tmp_path / "off.yaml"
    off.write_text("gains:\n  dls_epsilon: 0.0\n")
    code = main(["simulate", "--scenario", "ur5-pose-near-singular", "--config", str(off), "--duration", "20",
                 "--no-plots", "--json", "--out", str(tmp_path / "b")])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1 and "sigma_min(J)" in err[0] and "min_sigma_J = 0.01" in err[0]


def test_tool_offset_moves_the_task_point_in_the_hand_frame():
    """robot.tool_offset adds a point in E to the arm's task point: the controller's measured
    position at q0 is X_WE(q0) * (p_EP + offset), from the plant independently."""
    from safl.models.assembly.closed_loop import build_closed_loop

    sc = load_scenario("panda-pose")
    sc.robot.tool_offset = [0.01, -0.02, 0.1]
    loop = build_closed_loop(sc)
    plant, arm = make_robot_plant("panda")
    ctx = plant.CreateDefaultContext()
    for k, j in enumerate(arm.joints):
        j.set_angle(ctx, arm.q0[k])
    X = plant.CalcRelativeTransform(ctx, plant.world_frame(), arm.end_effector_frame)
    state = np.concatenate([arm.q0, np.zeros(7)])
    got = loop.controller.kinematics.measure(state).x[:3]
    np.testing.assert_allclose(got, X.multiply(np.asarray(arm.p_EP, float) + [0.01, -0.02, 0.1]), atol=1e-12)
    assert np.linalg.norm(got - X.multiply(np.asarray(arm.p_EP, float))) > 0.09


def test_cost_guard_counts_the_rules_of_the_groups(tmp_path, capsys):
    """The work estimate counts 5 * sum of the groups' grids: 270 rules for [3, 3] (accepted); the
    paper's single group on six inputs, 5 * 3^6 = 3 645 rules, is refused without --force."""
    from safl.cli import main

    assert main(["simulate", "--scenario", "panda-pose", "--check"]) == 0
    assert "270" in capsys.readouterr().out
    cfg = tmp_path / "one.yaml"
    cfg.write_text("gains:\n  input_groups: []\n")
    assert main(["simulate", "--scenario", "panda-pose", "--config", str(cfg), "--check"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "3645 rules" in err[0] and "--force" in err[0]
