"""The gain rule of models/robots/gain_rules.py: the old rule reproduces the committed spatial
scenarios' hand-derived gains; the sampling bounds (without and with the one-cycle delay) are
the true stability limits of a held-torque joint (checked by integrating the joint's ODE, not
by the formula); the new rule holds a heavy arm against gravity before learning within its
predicted sag (checked by simulation), where the old rule lets it fall."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant
from safl.models.robots.gain_rules import (
    OLD_RULE,
    GainRule,
    derive_gains,
    derive_K_r,
    sampled_pole,
    sampled_velocity_limit,
)
from safl.models.robots.registry import make_robot_plant
from safl.models.robots.urdf import load_arm
from safl.models.scenarios.io import load_scenario


@pytest.mark.parametrize("scenario, arm", [("ur5-redundant", "ur5"), ("panda-redundant", "panda")])
def test_rule_reproduces_the_committed_scenarios_gains(scenario, arm):
    """Their YAML says K_r,i = max(2, 20 M_ii(q0) / max_j M_jj(q0)), rounded to 0.01."""
    plant, model = make_robot_plant(arm)
    gains = derive_gains(plant, model, model.q0, rule=OLD_RULE)
    committed = load_scenario(scenario).gains.K_r
    np.testing.assert_allclose(gains["K_r"], committed, atol=0.006)
    assert min(gains["sampling_limit"]) > 20.0  # with the assumed rotor inertia the bound does not bind
    new = derive_gains(plant, model, model.q0)["K_r"]  # negative control: the new rule is another rule
    assert np.max(np.abs(np.array(new) - committed)) > 1.0


def _held_feedback_growth(
    M: float, b: float, K: float, T: float, steps: int = 400, delay: int = 0, sub: int = 2000
) -> float:
    """|v_N / v_0|^(1/N) of M v' = -b v + u, u = -K v_{k-delay} held over each sample, by RK4
    with T / sub substeps (an oracle independent of the closed-form pole)."""
    v, h = 1.0, T / sub
    past = [1.0] * (delay + 1)
    for _ in range(steps):
        past = [v] + past[:-1]
        u = -K * past[delay]

        def f(x):
            return (-b * x + u) / M

        for _ in range(sub):
            k1 = f(v)
            k2 = f(v + 0.5 * h * k1)
            k3 = f(v + 0.5 * h * k2)
            k4 = f(v + h * k3)
            v += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if abs(v) > 1e12 or v == 0.0:
            break
    return abs(v) ** (1.0 / steps)


@pytest.mark.parametrize("M, b", [(1.4e-4, 2.0), (0.02, 0.5), (0.01, 0.0)])
def test_sampling_limit_is_the_true_stability_limit(M, b):
    T = 1e-3
    lim = float(sampled_velocity_limit(np.array([M]), np.array([b]), T)[0])
    for K, stable in ((0.97 * lim, True), (1.03 * lim, False)):
        growth = _held_feedback_growth(M, b, K, T, steps=60)
        assert (growth < 1.0) == stable, (K, lim, growth)
        np.testing.assert_allclose(growth, abs(sampled_pole(M, b, K, T)), rtol=1e-6)


@pytest.mark.parametrize("M, b", [(1.4e-4, 2.0), (0.02, 0.5), (0.01, 0.0)])
def test_delayed_sampling_limit_is_the_true_stability_limit(M, b):
    """With the one-cycle delay the limit is b / (1 - exp(-bT/M)) (M/T without damping): stable
    at 0.97x, unstable at 1.03x (the growth of the last 200 of 400 samples, past the transient)."""
    T = 1e-3
    lim = float(sampled_velocity_limit(np.array([M]), np.array([b]), T, delay_samples=1)[0])
    np.testing.assert_allclose(lim, b / -np.expm1(-b * T / M) if b else M / T, rtol=1e-12)
    for K, stable in ((0.97 * lim, True), (1.03 * lim, False)):
        growth = _held_feedback_growth(M, b, K, T, steps=400, delay=1, sub=100)
        assert (growth < 1.0) == stable, (K, lim, growth)
        assert (sampled_pole(M, b, K, T, delay_samples=1) < 1.0) == stable
    # negative control: the old bound (half the undelayed limit) sits on the delayed limit when
    # inertia dominates (b T / M small): no margin left
    old = 0.5 * float(sampled_velocity_limit(np.array([M]), np.array([b]), T)[0])
    if b * T / M < 0.1:
        assert old / lim > 0.95
    new = float(derive_K_r(np.array([M]), np.array([b]), T, GainRule(bandwidth=1e9))[0][0])
    assert new == pytest.approx(0.5 * lim)  # the new cap keeps half of the delayed limit


def _hold_error(arm_urdf: str, frame: str, rule: GainRule, tmp_path) -> tuple[float, float]:
    """PD only (nothing learned) holding the UR10 at its derived q0 for 2 s, x_d = x(q0):
    (the largest task error over [1, 2] s (inf: the guard stopped it), the predicted sag)."""
    import safl.models.robots.gain_rules as gr
    from safl.analysis.runs.montecarlo import run_metrics
    from safl.models.robots.registry import robot_names, unregister_robot

    before = set(robot_names())
    path = tmp_path / "hold.yaml"
    path.write_text(
        f"duration_s: 2.0\nrobot:\n  urdf: {arm_urdf}\n  end_effector_frame: {frame}\n"
        "trajectory: {kind: circle, radius: 1.0e-9, rate: 0.0, smooth_start_s: 0.0}\n"
    )
    defaults = gr.derive_gains.__defaults__
    gr.derive_gains.__defaults__ = (*defaults[:-1], rule)
    try:
        s = load_scenario("known-jacobian", overrides=path)
    finally:
        gr.derive_gains.__defaults__ = defaults
    s.controller = "pd"
    plant = MultibodyPlant(0.0)
    arm = load_arm(plant, arm_urdf, frame)
    plant.Finalize()
    predicted = derive_gains(plant, arm, np.asarray(s.robot.q0), 1e-3, rule)["sag_m"]
    rec = run_metrics(s, reuse=False)
    for name in set(robot_names()) - before:
        unregister_robot(name)
    if not rec["bounded"]:
        return np.inf, predicted
    return rec["max_e_norm_after_transient"] if s.duration_s > 10 else rec["e_final_norm"], predicted


UR10 = "package://example-robot-data/robots/ur_description/urdf/ur10_robot.urdf"


def test_heavy_arm_holds_within_the_predicted_sag(tmp_path):
    """The UR10 (shoulder effort 330 N m): with the new rule PD only holds it at q0 with the task
    sag the rule predicts (the linearized static balance, within 30 %); the old rule's gains
    (K_max = 20) let it sag more than 3x as far (4.9x measured: 90.8 mm against 18.4 mm)."""
    err, predicted = _hold_error(UR10, "ee_link", GainRule(), tmp_path)
    assert 0 < predicted < 0.05
    np.testing.assert_allclose(err, predicted, rtol=0.3)
    old_err, old_pred = _hold_error(UR10, "ee_link", OLD_RULE, tmp_path)
    assert old_err > 3 * err and old_pred > 3 * predicted


def _coupled_growth(M, b, K, T, steps=300, sub=40):
    """|v_N| ^ (1/N) of M v' = -diag(b) v + u, u = -K v_{k-1} held, RK4 with T / sub substeps
    from v_0 = ones (an oracle independent of the matrix exponential)."""
    Minv = np.linalg.inv(M)
    v = np.ones(len(K))
    prev = v.copy()
    h = T / sub
    for _ in range(steps):
        u = -K * prev
        prev = v.copy()

        def f(x):
            return Minv @ (-b * x + u)

        for _ in range(sub):
            k1 = f(v)
            k2 = f(v + 0.5 * h * k1)
            k3 = f(v + 0.5 * h * k2)
            k4 = f(v + h * k3)
            v = v + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.linalg.norm(v) ** (1.0 / steps)


def test_coupled_margin_is_the_stability_limit_of_the_coupled_joints():
    """Two strongly coupled joints (M_eff = 1 / (M^-1)_ii far below M_ii, a shoulder and an elbow):
    the coupled margin c of coupled_gain_margin is where the delayed sampled loop goes
    unstable (RK4: stable at 0.95 c, unstable at 1.05 c). Negative control: the per-joint
    limits from M_ii say the loop at 1.05 c is stable."""
    from safl.models.robots.gain_rules import coupled_gain_margin

    M = np.array([[5.24, 4.4], [4.4, 4.66]])
    b = np.array([0.0, 0.3])
    K = np.array([80.0, 70.0])
    T = 1e-3
    c = coupled_gain_margin(M, b, K, T, delay_samples=1)
    assert _coupled_growth(M, b, 0.95 * c * K, T) < 1.0 < _coupled_growth(M, b, 1.05 * c * K, T)
    per_joint = sampled_velocity_limit(np.diag(M), b, T, delay_samples=1)
    assert np.all(1.05 * c * K < per_joint)  # the diagonal alone misses it
    # a diagonal M: the margin is the one-joint limit over K
    np.testing.assert_allclose(coupled_gain_margin(np.diag(np.diag(M)), b, K, T), np.min(per_joint / K), rtol=2e-4)


def test_light_wrist_is_capped_at_half_the_limit():
    """The xArm7 as shipped: the wrist's K_r is set by the sampling bound, not the floor."""
    plant = MultibodyPlant(0.0)
    arm = load_arm(plant, "package://example-robot-data/robots/xarm_description/urdf/xarm7.urdf", "link7")
    plant.Finalize()
    q0 = np.array([0.0, -0.5, 0.0, 0.8, 0.0, 1.3, 0.0])
    g = derive_gains(plant, arm, q0)
    lim = np.array(g["sampling_limit"])
    assert g["K_r"][-1] == pytest.approx(lim[-1], rel=1e-3) and lim[-1] < 2.0  # the floor would be unstable-ish
    # every joint keeps a factor 2 from its delayed limit: |pole| < 1 with the delay
    for Mi, bi, Ki in zip(g["M_diag_q0"], arm.viscous_friction, g["K_r"]):
        assert sampled_pole(Mi, bi, Ki, 1e-3, delay_samples=1) < 1.0
        assert sampled_pole(Mi, bi, 2.2 * Ki, 1e-3, delay_samples=1) > 1.0 or Ki < 0.5 * lim.max()


def test_effort_and_velocity_limits_cap_the_gain():
    """K_r <= tau_max / v_max: a joint that needs 250 N m s/rad to hold 800 N m is capped at 300 / 2."""
    K, _ = derive_K_r(
        np.array([1.0]),
        np.zeros(1),
        1e-3,
        GainRule(),
        g=np.array([800.0]),
        effort=np.array([300.0]),
        velocity=np.array([2.0]),
    )
    assert K[0] == pytest.approx(150.0)
    K, _ = derive_K_r(
        np.array([1.0]),
        np.zeros(1),
        1e-3,
        GainRule(use_effort_limits=False),
        g=np.array([800.0]),
        effort=np.array([300.0]),
        velocity=np.array([2.0]),
    )
    assert K[0] == pytest.approx(800.0 / (32.0 * 0.1))  # negative control: the hold term alone


def test_bad_inputs_name_the_argument():
    with pytest.raises(ValueError, match="^M_diag: expected positive"):
        derive_K_r(np.array([1.0, 0.0]), np.zeros(2))
    with pytest.raises(ValueError, match="^damping: expected"):
        derive_K_r(np.array([1.0, 1.0]), np.zeros(3))


def test_pd_damping_ratio_of_one_joint_is_the_quadratic_formula():
    """One joint, ``M s^2 + (K + b) s + alpha K``: ``zeta = (K + b) / (2 sqrt(alpha K M))``
    (written here); a real pair gives 1. Negative control: without the damping ``b`` another
    ratio."""
    from safl.models.robots.gain_rules import pd_damping_ratio

    M, K, b, a = 0.3, 2.0, 0.1, 32.0
    oracle = (K + b) / (2 * np.sqrt(a * K * M))
    assert pd_damping_ratio(np.array([[M]]), [K], [b], a) == pytest.approx(oracle, rel=1e-12)
    assert pd_damping_ratio(np.array([[M]]), [K], [0.0], a) != pytest.approx(oracle, rel=1e-3)
    assert pd_damping_ratio(np.array([[0.001]]), [K], [b], a) == pytest.approx(1.0)


def _coupled_growth_matrix(M, K, T, steps=300, sub=40):
    """As :func:`_coupled_growth` with a full ``K`` (``u = -K v_{k-1}``, the product by hand)
    and no damping."""
    Minv = np.linalg.inv(M)
    n = len(M)
    v = np.ones(n)
    prev = v.copy()
    h = T / sub
    for _ in range(steps):
        u = -np.array([sum(K[i][j] * prev[j] for j in range(n)) for i in range(n)])
        prev = v.copy()
        for _ in range(sub):
            v = v + h * (Minv @ u)  # u is held and there is no damping: v' is constant over the sample
        if np.linalg.norm(v) > 1e12:
            return np.inf
    return np.linalg.norm(v) ** (1.0 / steps)


def test_the_full_matrix_puts_every_mode_at_one_rate_inside_the_delayed_limit():
    """``K_r = omega M`` with ``omega T = 0.25``: the coupled delayed loop of two joints that
    move against each other with a light inertia (M_eff 50x below M_ii) is stable with a gain
    margin of 4 (``coupled_gain_margin`` 4.0, and an independent time stepping: stable at
    0.95 x 4, unstable at 1.05 x 4). Negative control: a diagonal with the same ``K_ii`` is
    unstable (the light mode's limit is far below ``K_ii``)."""
    from safl.models.robots.gain_rules import coupled_gain_margin, matrix_gain

    M = np.array([[0.021, 0.0208], [0.0208, 0.021]])
    T = 1e-3
    K = matrix_gain(M, T)
    np.testing.assert_allclose(K, (0.25 / T) * M.reshape(-1), rtol=1e-4)
    c = coupled_gain_margin(M, np.zeros(2), K, T, delay_samples=1)
    assert c == pytest.approx(4.0, rel=2e-3)
    Kmat = K.reshape(2, 2)
    assert _coupled_growth_matrix(M, 0.95 * c * Kmat, T) < 1.0 < _coupled_growth_matrix(M, 1.05 * c * Kmat, T)
    assert _coupled_growth_matrix(M, np.diag(np.diag(Kmat)), T) > 1.0


def test_the_rule_takes_the_matrix_only_where_the_diagonal_misses_its_damping(tmp_path):
    """Of the battery's family, gen18 (diagonal PD damping ratio 0.06) gets the full matrix and
    the UR10 (0.37) keeps its diagonal, unchanged by the switch (negative control: with the
    switch off gen18 keeps the diagonal)."""
    from safl.analysis.studies.arm_battery import generated_arm

    gen = generated_arm(18)
    path = tmp_path / "gen18.urdf"
    path.write_text(gen.urdf)
    plant = MultibodyPlant(0.0)
    arm = load_arm(plant, str(path), gen.frame)
    plant.Finalize()
    q0 = np.array(gen.good_q)
    g = derive_gains(plant, arm, q0)
    off = derive_gains(plant, arm, q0, rule=GainRule(min_damping_ratio=0.0, sag_excess=np.inf))
    threshold = GainRule().min_damping_ratio
    assert g["K_r_form"] == "matrix" and len(g["K_r"]) == 36 and g["damping_ratio"] > threshold
    assert off["K_r_form"] == "diagonal" and off["damping_ratio"] < threshold
    plant = MultibodyPlant(0.0)
    arm = load_arm(plant, UR10, "ee_link")
    plant.Finalize()
    q0 = np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.0])
    g, off = derive_gains(plant, arm, q0), derive_gains(plant, arm, q0, rule=GainRule(min_damping_ratio=0.0))
    assert g["K_r_form"] == "diagonal" and g["K_r"] == off["K_r"]
