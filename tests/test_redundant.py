"""Redundant extension, Appendix A: pseudoinverse (54)-(55), subtask (60)-(62), closed loop.

Oracles: ``np.linalg.pinv`` (SVD) and the analytic planar-arm Jacobian (conftest) for the
pseudoinverse; central finite differences for every objective's gradient and for ``J_s``;
the joint-limit formula written here from the URDF limits; the algebraic identity (63).
Every check has a negative control that must fail.
"""

import copy
import dataclasses

import numpy as np
import pytest
from safl.analysis.bounds.subtask_bound import a_priori_constants, bound_66, evaluate_bound
from safl.analysis.runs.metrics import compute_metrics, scenario_kinematics, subtask_series
from safl.analysis.runs.simulation import simulate
from safl.models.robots.planar import LINK_LENGTHS, make_planar_arm_plant
from safl.models.scenarios.io import load_scenario, validate_scenario
from safl.systems.checks import ConfigError
from safl.systems.control.config import OBJECTIVES, AflConfig, SubtaskConfig, validate_subtask_config
from safl.systems.control.factory import make_task_space_controller
from safl.systems.control.redundant import RedundantLaw, pseudoinverse
from safl.systems.control.subtasks import JointLimitObjective, make_objective, subtask_function
from safl.systems.tasks.kinematics import EndEffectorKinematics

URDF_LOWER = np.array([-1.5708, -2.618, -2.618])  # planar_3dof.urdf <limit> entries [rad]
URDF_UPPER = -URDF_LOWER
POSTURE = (0.3, -0.5, 0.8)  # q_p of the posture objective [rad]


@pytest.fixture(scope="module")
def kin3():
    plant, arm = make_planar_arm_plant("3dof")
    return EndEffectorKinematics(plant, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes)


def random_configurations(rng, count=20, margin=0.2):
    """Random q in the URDF box, away from the stretched-out singularity (|q3| > margin)."""
    out = []
    while len(out) < count:
        q = rng.uniform(URDF_LOWER, URDF_UPPER)
        if abs(q[1]) > margin or abs(q[2]) > margin:
            out.append(q)
    return out


def measure(kin, q, v=None):
    v = np.zeros(len(q)) if v is None else v
    return kin.measure(np.concatenate([q, v]))


def mp_residuals(J, X):
    """The four Moore-Penrose conditions of X for J (max-abs residuals)."""
    return (
        np.abs(J @ X @ J - J).max(),
        np.abs(X @ J @ X - X).max(),
        np.abs((J @ X).T - J @ X).max(),
        np.abs((X @ J).T - X @ J).max(),
    )


# ----------------------------------------------------------------------------- (54)-(55)
def test_pseudoinverse_identities_and_moore_penrose(kin3, rng, planar_arm):
    for q in random_configurations(rng):
        J = measure(kin3, q).J
        np.testing.assert_allclose(J, planar_arm.jacobian(q, LINK_LENGTHS), rtol=0, atol=1e-12)
        X, s = pseudoinverse(J)  # (54)
        np.testing.assert_allclose(J @ X, np.eye(2), rtol=0, atol=1e-10)  # (55)
        assert max(mp_residuals(J, X)) < 1e-10
        np.testing.assert_allclose(X, np.linalg.pinv(J), rtol=0, atol=1e-10)
        np.testing.assert_allclose(s, np.linalg.svd(J, compute_uv=False)[-1], rtol=1e-10)
        N = np.eye(3) - X @ J
        np.testing.assert_allclose(N @ N, N, atol=1e-10)
        np.testing.assert_allclose(N, N.T, atol=1e-12)
        np.testing.assert_allclose(J @ N, 0.0, atol=1e-12)


def test_pseudoinverse_negative_control(kin3, rng):
    """A right inverse J^+ + N Z satisfies (55) and three MP conditions but not the 4th:
    the checks above can tell it from the Moore-Penrose inverse."""
    q = random_configurations(rng, 1)[0]
    J = measure(kin3, q).J
    X, _ = pseudoinverse(J)
    N = np.eye(3) - X @ J
    Y = X + N @ rng.normal(size=(3, 2))
    np.testing.assert_allclose(J @ Y, np.eye(2), atol=1e-10)  # still a right inverse
    res = mp_residuals(J, Y)
    assert max(res[:3]) < 1e-10
    assert res[3] > 1e-3
    assert np.abs(Y - np.linalg.pinv(J)).max() > 1e-3


# ----------------------------------------------------------------------------- objectives
def fd_gradient(f, q, h=1e-6):
    return np.array([(f(q + h * e) - f(q - h * e)) / (2 * h) for e in np.eye(len(q))])


def test_joint_limits_read_from_plant(kin3):
    jl = make_objective("joint_limits", kin3)
    np.testing.assert_allclose(jl.lower, URDF_LOWER, rtol=0, atol=1e-12)
    np.testing.assert_allclose(jl.upper, URDF_UPPER, rtol=0, atol=1e-12)


def test_objective_values_against_oracles(kin3, rng, planar_arm):
    jl = make_objective("joint_limits", kin3)
    mo = make_objective("manipulability", kin3)
    for q in random_configurations(rng, 10):
        psi_jl = np.mean(4 * (q - URDF_LOWER) * (URDF_UPPER - q) / (URDF_UPPER - URDF_LOWER) ** 2)
        np.testing.assert_allclose(jl.value(q), psi_jl, rtol=1e-12)
        Ja = planar_arm.jacobian(q, LINK_LENGTHS)
        np.testing.assert_allclose(mo.value(q), np.sqrt(np.linalg.det(Ja @ Ja.T)), rtol=1e-10)
    assert jl.value(0.5 * (URDF_LOWER + URDF_UPPER)) == pytest.approx(1.0)
    assert jl.value(URDF_UPPER) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("name", OBJECTIVES)
def test_objective_gradient_vs_finite_differences(kin3, rng, name):
    obj = make_objective(name, kin3, POSTURE)
    for q in random_configurations(rng, 10):
        psi, grad = obj.value_and_gradient(q, measure(kin3, q).J)
        assert psi == pytest.approx(obj.value(q), rel=1e-12)
        np.testing.assert_allclose(grad, fd_gradient(obj.value, q), rtol=1e-6, atol=1e-8)
    # negative control: the gradient at a neighbouring configuration must fail the same check
    q = random_configurations(rng, 1)[0]
    _, wrong = obj.value_and_gradient(q + 0.2)
    assert not np.allclose(wrong, fd_gradient(obj.value, q), rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("name", OBJECTIVES)
def test_J_s_vs_finite_differences(kin3, rng, name):
    c_s = 1.7
    obj = make_objective(name, kin3, POSTURE)

    def y_s(q):
        return np.exp(-c_s * obj.value(q))  # (61), written independently

    for q in random_configurations(rng, 10):
        y, J_s, psi, _ = subtask_function(obj, c_s, q)
        assert y == pytest.approx(y_s(q), rel=1e-12)
        np.testing.assert_allclose(J_s, fd_gradient(y_s, q), rtol=1e-6, atol=1e-9)  # (62)
    # negative control: J_s built with another c_s fails the same comparison
    _, J_wrong, _, _ = subtask_function(obj, 2.0 * c_s, q)
    assert not np.allclose(J_wrong, fd_gradient(y_s, q), rtol=1e-6, atol=1e-9)


# ----------------------------------------------------------------------------- the law (56)-(60)
def test_law_r_matches_formula_and_keeps_task_velocity(kin3, rng):
    config = AflConfig(K_r=[50.0, 50.0, 20.0])
    on = RedundantLaw(config, kin3, SubtaskConfig(k_s=10.0, c_s=1.3, objective="joint_limits"))
    off = RedundantLaw(config, kin3, SubtaskConfig(k_s=0.0, c_s=1.3, objective="joint_limits"))
    obj = JointLimitObjective(URDF_LOWER, URDF_UPPER)
    alpha = np.array(config.alpha)
    for q in random_configurations(rng, 5):
        v = rng.normal(size=3)
        meas = measure(kin3, q, v)
        x_d = meas.x + rng.normal(scale=0.01, size=2)
        xdot_d = rng.normal(scale=0.02, size=2)
        out_on = on.evaluate(meas, x_d, xdot_d, np.zeros(0), 0.0)
        out_off = off.evaluate(meas, x_d, xdot_d, np.zeros(0), 0.0)
        P = np.linalg.pinv(meas.J)
        N = np.eye(3) - P @ meas.J
        y = np.exp(-1.3 * obj.value(q))
        J_s = fd_gradient(lambda qq: np.exp(-1.3 * obj.value(qq)), q)
        g = -10.0 * (J_s @ N) * y  # (60)
        e = x_d - meas.x
        np.testing.assert_allclose(out_on.r, P @ (xdot_d + alpha * e) + N @ g - v, rtol=1e-6, atol=1e-9)  # (56)
        np.testing.assert_allclose(out_off.r, P @ (xdot_d + alpha * e) - v, rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(out_on.J_e, meas.J)  # (58)
        # the subtask acts in the null space: J (r_on - r_off) = 0, and it is not zero
        np.testing.assert_allclose(meas.J @ (out_on.r - out_off.r), 0.0, atol=1e-12)
        assert np.linalg.norm(out_on.r - out_off.r) > 1e-6


def test_posture_subtask_is_a_null_space_spring_about_q_p(kin3, rng):
    """The posture objective (psi = (1/n) sum (1 - ((q - q_p)/h)^2), written here independently):
    its g of (60) is -k_s c_s y_s^2 (2 / (n h^2)) N (q - q_p), and with posture_gain's k_s the
    stiffness at q_p is kappa to within the y_s^2 factor (c_s = 0.05: within 12 % at 0.5 rad).
    Negative controls: the joint-limit objective's g at the same point is not that spring, and a
    posture without its positions is refused naming the field."""
    from safl.systems.control.subtasks import POSTURE_HALF_WIDTH_RAD, PostureObjective, posture_gain

    h, c_s, kappa = POSTURE_HALF_WIDTH_RAD, 0.05, 32.0
    q_p = np.array(POSTURE)
    k_s = posture_gain(kappa, 3, c_s)
    law = RedundantLaw(AflConfig(K_r=[50.0, 50.0, 20.0]), kin3, SubtaskConfig(k_s, c_s, "posture", list(POSTURE)))
    assert isinstance(law.objective, PostureObjective) and law.compiled() is not None  # the joint-limit kernel
    for _ in range(5):
        q = q_p + rng.uniform(-0.5, 0.5, size=3)
        meas = measure(kin3, q)
        psi = np.mean(1.0 - ((q - q_p) / h) ** 2)
        assert law.objective.value(q) == pytest.approx(psi, rel=1e-12)
        N = np.eye(3) - np.linalg.pinv(meas.J) @ meas.J
        y2 = np.exp(-2.0 * c_s * psi)
        spring = -k_s * c_s * y2 * (2.0 / (3 * h**2)) * N @ (q - q_p)
        t = law.terms(q, meas.J)
        np.testing.assert_allclose(t.g, spring, rtol=1e-9, atol=1e-12)
        stiffness = k_s * c_s * y2 * 2.0 / (3 * h**2)
        assert kappa <= stiffness <= 1.12 * kappa
    jl = RedundantLaw(AflConfig(K_r=[50.0, 50.0, 20.0]), kin3, SubtaskConfig(k_s, c_s, "joint_limits"))
    assert not np.allclose(jl.terms(q, meas.J).g, spring, rtol=1e-3)
    with pytest.raises(ConfigError, match="subtask.posture"):
        validate_subtask_config(SubtaskConfig(k_s, c_s, "posture"))


def test_identity_63(kin3, rng):
    """y_s_dot = J_s qdot equals the right-hand side of (63) (used by the bound analysis)."""
    config = AflConfig(K_r=[50.0, 50.0, 20.0])
    law = RedundantLaw(config, kin3, SubtaskConfig(k_s=7.0, c_s=1.0, objective="manipulability"))
    alpha = np.array(config.alpha)
    for q in random_configurations(rng, 5):
        v = rng.normal(size=3)
        meas = measure(kin3, q, v)
        x_d, xdot_d = meas.x + 0.01, np.array([0.01, -0.02])
        r = law.evaluate(meas, x_d, xdot_d, np.zeros(0), 0.0).r
        T = law.terms(q, meas.J)
        w = xdot_d + alpha * (x_d - meas.x)

        def rhs(k_s):
            return -k_s * np.sum((T.J_s @ T.N) ** 2) * T.y_s + T.J_s @ T.J_pinv @ w - T.J_s @ r  # (63)

        assert rhs(7.0) == pytest.approx(T.J_s @ v, rel=1e-9, abs=1e-12)
        assert rhs(-7.0) != pytest.approx(T.J_s @ v, rel=1e-6, abs=1e-9)  # negative control: sign of (60)


# ----------------------------------------------------------------------------- rejections
def test_non_redundant_robot_rejected():
    plant, arm = make_planar_arm_plant("2dof")
    with pytest.raises(ValueError, match=r"n > m"):
        make_task_space_controller(plant, arm.joints, arm.end_effector_frame, law="redundant", config=AflConfig())
    # the known law still rejects the non-square 3-DOF Jacobian, and accepts 2-DOF
    plant3, arm3 = make_planar_arm_plant("3dof")
    with pytest.raises(ValueError, match="square"):
        make_task_space_controller(
            plant3, arm3.joints, arm3.end_effector_frame, law="known", config=AflConfig(K_r=[50.0, 50.0, 20.0])
        )
    make_task_space_controller(plant, arm.joints, arm.end_effector_frame, law="known", config=AflConfig())


@pytest.mark.parametrize(
    "field,value,match",
    [
        ("k_s", -1.0, r"subtask\.k_s.*(>= 0|\[0, inf\))"),
        ("k_s", float("nan"), r"subtask\.k_s"),
        ("c_s", 0.0, r"subtask\.c_s.*(> 0|\(0, inf\))"),
        ("c_s", -2.0, r"subtask\.c_s"),
        ("objective", "potential_energy", r"subtask\.objective"),
    ],
)
def test_invalid_subtask_rejected(field, value, match):
    bad = dataclasses.replace(SubtaskConfig(), **{field: value})
    with pytest.raises(ValueError, match=match):
        validate_subtask_config(bad)
    scenario = load_scenario("redundant")
    validate_scenario(scenario)  # control: the committed law block passes
    scenario.law.subtask = bad
    with pytest.raises(ValueError, match="^law." + match):
        validate_scenario(scenario)
    validate_subtask_config(SubtaskConfig(k_s=0.0, c_s=0.5))  # negative control: valid values pass


def test_invalid_subtask_in_yaml_rejected_before_simulation(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("law: !Redundant\n  subtask:\n    c_s: 0.0\n")
    with pytest.raises(ValueError, match=r"^law\.subtask\.c_s"):
        load_scenario("redundant", overrides=path)
    path.write_text("law: !Redundant\n  subtask:\n    k_sigma: 1.0\n")
    with pytest.raises(ValueError, match=r"^law\.subtask\.k_sigma: unknown key"):
        load_scenario("redundant", overrides=path)
    path.write_text("law: !Redundant\n  subtask:\n    k_s: 3.0\n")
    s = load_scenario("redundant", overrides=path)
    assert (s.law.subtask.k_s, s.law.subtask.c_s) == (3.0, 1.0)  # merged into the scenario's law block
    path.write_text("law:\n  subtask:\n    k_s: 3.0\n")  # untagged: the scenario's own law
    assert load_scenario("redundant", overrides=path).law == s.law


# ----------------------------------------------------------------------------- closed loop
SHORT_S = 10.0


@pytest.fixture(scope="module")
def short_runs():
    on = load_scenario("redundant")
    on.duration_s = SHORT_S
    off = copy.deepcopy(on)
    off.law = dataclasses.replace(on.law, subtask=dataclasses.replace(on.law.subtask, k_s=0.0))
    return simulate(on), simulate(off)


def test_frozen_scenario():
    s = load_scenario("redundant")
    assert s.law.name == "redundant" and s.robot.variant == "3dof"
    assert s.robot.q0 == pytest.approx([0.0, 0.0, np.pi / 2])
    assert s.gains.alpha == [8.0, 7.6] and s.gains.rules_per_input == [3, 3] and len(s.gains.K_r) == 3
    assert s.law.subtask.k_s > 0
    kin = scenario_kinematics(s)
    np.testing.assert_allclose(measure(kin, np.array(s.robot.q0)).x, s.trajectory.x0, atol=1e-12)


def test_y_s_bounded_short_run(short_runs):
    res_on, _ = short_runs
    y, psi = subtask_series(res_on.scenario, res_on.q)
    obj = JointLimitObjective(URDF_LOWER, URDF_UPPER)
    np.testing.assert_allclose(psi, [obj.value(q) for q in res_on.q], rtol=1e-12)
    assert np.all(np.isfinite(y)) and np.all(y > 0) and np.all(y < 1)  # psi in (0, 1]: inside the box
    assert y.max() <= y[0] + 1e-3  # the subtask keeps y_s from rising above y_s(0)
    # the metrics against psi written out from the URDF limits (not the objective's code)
    psi_hand = np.mean(4 * (res_on.q - URDF_LOWER) * (URDF_UPPER - res_on.q) / (URDF_UPPER - URDF_LOWER) ** 2, axis=1)
    c_s = res_on.scenario.law.subtask.c_s
    m = compute_metrics(res_on)
    assert m["y_s_final"] == pytest.approx(np.exp(-c_s * psi_hand[-1]), rel=1e-9)  # (61)
    assert m["psi_min"] == pytest.approx(psi_hand.min(), rel=1e-9)
    # negative controls: the y_s of twice c_s, and the final psi instead of its minimum, are off
    assert m["y_s_final"] != pytest.approx(np.exp(-2 * c_s * psi_hand[-1]), rel=1e-3)
    assert m["psi_min"] != pytest.approx(psi_hand[-1], rel=1e-3)
    ev = evaluate_bound(res_on, a_priori_constants(res_on.scenario, e_bar=0.02, r_bar=0.2, num_samples=200))
    assert not ev["a_priori_violated"]


def psi_improved(res_a, res_b, margin=0.01) -> bool:
    """``psi`` of run ``a`` ends ``margin`` above run ``b``'s and never dips below ``b``'s minimum."""
    _, psi_a = subtask_series(res_a.scenario, res_a.q)
    _, psi_b = subtask_series(res_b.scenario, res_b.q)
    return bool(psi_a[-1] > psi_b[-1] + margin and psi_a.min() >= psi_b.min())


def test_subtask_improves_psi_without_disturbing_task(short_runs):
    res_on, res_off = short_runs
    assert psi_improved(res_on, res_off)  # asserted direction: psi improves with the subtask
    assert not psi_improved(res_off, res_on)  # negative control: the reverse claim fails
    # the self-motion does not disturb the task: within a factor 1.25 of the k_s = 0 run
    assert res_on.int_e2 <= 1.25 * res_off.int_e2
    e_on = np.linalg.norm(res_on.e, axis=1).max()
    e_off = np.linalg.norm(res_off.e, axis=1).max()
    assert e_on <= 1.25 * e_off


def test_bound_66_formula():
    t = np.linspace(0.0, 5.0, 11)
    b = bound_66(t, 0.5, 2.0, 0.08)
    np.testing.assert_allclose(b, np.sqrt(0.25 * np.exp(-4.0 * t) + 0.04))
    assert np.all(np.isinf(bound_66(t, 0.5, 0.0, 0.08)))  # c = 0: vacuous
