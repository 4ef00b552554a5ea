"""Issue 29, any arm: each failure mode of the issue's table, from the URDF and the
end-effector frame alone (models/robots/urdf.py, models/robots/gain_rules.py,
models/scenarios/own_arm.py, analysis/studies/arm_battery.py). The battery itself (every
arm, 20 s of AFL and PD only) is the opt-in ``slow`` test at the end."""

from __future__ import annotations

import contextlib
import io
import json
import logging
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant
from safl.analysis.studies import arm_battery as ab
from safl.models.robots.urdf import (
    Q0_RELATIVE_SIGMA,
    arm_reach,
    check_given_q0,
    choose_q0,
    load_arm,
    q0_candidates,
    resolve_urdf,
    srdf_states,
    wrap_into_limits,
)
from safl.models.scenarios.io import load_scenario
from safl.models.scenarios.own_arm import circle_radius

from safl.cli import main

P = "package://example-robot-data/robots/"
XARM7 = P + "xarm_description/urdf/xarm7.urdf"
KINOVA = P + "kinova_description/robots/kinova.urdf"


def _cli(argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def _loaded(urdf, frame):
    plant = MultibodyPlant(0.0)
    arm = load_arm(plant, urdf, frame)
    plant.Finalize()
    return plant, arm


def test_a_file_with_only_the_robot_block_gets_the_default_path(tmp_path):
    """No trajectory, law, time_step or sim_to_real in the file: a 3-D circle at the hand at
    q0 of radius max(5 cm, 10 % of the reach) in the y-z plane, the redundant law (n = 7 > 3),
    the 1 kHz discrete loop, the network starting at 0 with Gamma_w = max K_r / 20.
    Negative control: the committed planar scenario keeps its paper path and continuous loop."""
    path = tmp_path / "arm.yaml"
    path.write_text(ab.minimal_block(XARM7, "link7").replace("duration_s: 20.0\nlog_period_s: 0.01\n", ""))
    s = load_scenario("known-jacobian", overrides=path)
    plant, arm = _loaded(XARM7, "link7")
    reach = arm_reach(plant, arm)
    assert 0.7 < reach < 0.9
    tr = s.trajectory
    assert tr.kind == "circle" and tr.radius == circle_radius(reach) == round(0.1 * reach, 3)
    assert tr.axis_u == [0.0, 1.0, 0.0] and tr.axis_v == [0.0, 0.0, 1.0] and tr.rate == 0.5
    from safl.models.assembly.controller_side import initial_task_position

    np.testing.assert_allclose(tr.center, initial_task_position(plant, arm, np.asarray(s.robot.q0)), atol=1e-6)
    assert s.law.name == "redundant" and s.robot.time_step == 1e-3 and s.sim_to_real.period_s == 1e-3
    assert s.gains.w0_zero and s.gains.Gamma_w == pytest.approx(max(s.gains.K_r) / 20.0, abs=1e-6)
    code, out, _ = _cli(["simulate", "--config", str(path), "--check"])
    assert code == 0 and "0 derivative evaluations" in out and "1.2e+05 updates" in out
    base = load_scenario("known-jacobian")
    assert base.trajectory.kind == "paper" and base.robot.time_step == 0.0 and base.sim_to_real.period_s == 0.0
    code, out, _ = _cli(["simulate", "--scenario", "known-jacobian", "--check"])
    assert code == 0 and "0 derivative evaluations" not in out


def test_a_square_arm_gets_the_known_law_and_a_trajectory_block_without_kind_a_circle(tmp_path):
    """n = m = 3 (a generated z-y-y arm): law Known; a trajectory block that names only
    the radius and the rate is the circle (not the planar paper path of the base scenario)."""
    (gen,) = [a for a in ab.write_generated(tmp_path, count=1)]
    path = tmp_path / "g.yaml"
    path.write_text(ab.minimal_block(gen[1], gen[2]) + "trajectory: {radius: 0.06, rate: 0.5}\n")
    s = load_scenario("known-jacobian", overrides=path)
    assert s.law.name == "known" and s.trajectory.kind == "circle" and s.trajectory.radius == 0.06
    assert len(s.trajectory.center) == 3


def test_discrete_run_makes_no_derivative_evaluations(tmp_path):
    """--check's estimate against the run: the default 1 kHz loop of a URDF arm makes 0
    derivative evaluations (the old estimate said 1.84e7 for such a run)."""
    from safl.analysis.runs.simulation import simulate

    path = tmp_path / "arm.yaml"
    path.write_text(ab.minimal_block(XARM7, "link7", duration_s=0.2))
    s = load_scenario("known-jacobian", overrides=path)
    from safl.models.scenarios.validation import estimate_cost

    est = estimate_cost(s)
    res = simulate(s)
    assert est["expected_evaluations"] == 0 == res.derivative_evaluations and est["discrete"]
    assert est["discrete_updates"] == pytest.approx(2 * 0.2 / 1e-3)


def test_a_given_poorly_conditioned_q0_is_used_with_one_warning(tmp_path, caplog):
    """A finite q0 inside the limits is used as given; sigma_min(J)/reach below the constant
    gives one warning line (the guard stops a run that reaches a singularity). Negative
    control: a well-conditioned q0 warns nothing; outside the limits or nan is refused."""
    plant, arm = _loaded(P + "so_arm_description/urdf/so100.urdf", "gripper")
    reach = arm_reach(plant, arm)
    lo, hi = arm.q_lower, arm.q_upper
    straight = np.clip(np.zeros(arm.num_joints), lo, hi)
    with caplog.at_level(logging.WARNING, logger="safl"):
        c = check_given_q0(plant, arm, straight)
    assert c.relative_sigma < Q0_RELATIVE_SIGMA and np.array_equal(c.q0, straight)
    lines = [r.getMessage() for r in caplog.records if "poorly conditioned" in r.getMessage()]
    assert len(lines) == 1 and "\n" not in lines[0] and "used as given" in lines[0]
    caplog.clear()
    good = choose_q0(plant, arm, q0_candidates(P + "so_arm_description/urdf/so100.urdf", arm), 0.01, radius=0.05)
    with caplog.at_level(logging.WARNING, logger="safl"):
        check_given_q0(plant, arm, good.q0)
    assert not [r for r in caplog.records if "poorly conditioned" in r.getMessage()]
    assert good.sigma_min >= Q0_RELATIVE_SIGMA * reach
    from safl.systems.checks import ConfigError

    with pytest.raises(ConfigError, match=r"^robot\.q0: expected finite joint values, got nan"):
        check_given_q0(plant, arm, np.full(arm.num_joints, np.nan))
    with pytest.raises(ConfigError, match=r"^robot\.q0: joint '.*' = 9 is outside its limits"):
        check_given_q0(plant, arm, np.full(arm.num_joints, 9.0))


def test_an_srdf_state_written_in_another_turn_is_wrapped_into_the_limits():
    """Kinova j2s6s200: 'arm_up' has joint_3 = -1.5707, outside [0.33, 5.95]; + 2 pi is inside."""
    plant, arm = _loaded(KINOVA, "j2s6s200_end_effector")
    (name, state), *_ = srdf_states(resolve_urdf(KINOVA))
    q = np.array([state[j.name()] for j in arm.joints])
    assert not np.all((q >= arm.q_lower) & (q <= arm.q_upper))  # negative control: as written
    w = wrap_into_limits(q, arm)
    assert np.all((w >= arm.q_lower) & (w <= arm.q_upper))
    np.testing.assert_allclose(np.mod(w - q, 2 * np.pi) * (np.abs(w - q) > 1e-12), np.zeros(6), atol=1e-12)


def test_a_file_that_defines_a_material_twice_loads():
    """kinova.urdf defines 'carbon_fiber' twice (Drake's parser refuses that: "Material
    'carbon_fiber' was previously defined"); the loader keeps the first definition (the
    second becomes a reference) and the arm loads. Negative control: the file as served."""
    import re

    from safl.models.robots.urdf import _dedupe_materials

    def definitions(text):
        return len(re.findall(r'<material\s+name="carbon_fiber"\s*>', text))

    text = resolve_urdf(KINOVA).read_text()
    assert definitions(text) >= 2
    assert definitions(_dedupe_materials(text)) == 1
    plant, arm = _loaded(KINOVA, "j2s6s200_end_effector")
    assert arm.num_joints == 6


def test_a_humanoid_arm_whose_middle_of_the_limits_is_singular_gets_a_q0():
    """The issue's humanoid arm (TALOS's left arm as example-robot-data serves it, joints 2-7 to
    ``arm_left_7_link``, from the URDF and the end-effector link alone): the middle of its joint
    limits is singular for the task (the old loader refused it); the search finds a q0 inside the
    limits with sigma_min(J)/reach >= the stated constant. Negative control: the middle of the
    limits itself is below that constant."""
    from safl.models.robots.urdf import _sigma_min

    urdf = P + "talos_data/robots/talos_left_arm.urdf"
    plant, arm = _loaded(urdf, "arm_left_7_link")
    ctx = plant.CreateDefaultContext()
    reach = arm_reach(plant, arm, ctx)
    lower = np.array([j.position_lower_limits()[0] for j in arm.joints])
    upper = np.array([j.position_upper_limits()[0] for j in arm.joints])
    middle = _sigma_min(plant, ctx, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes, (lower + upper) / 2)
    assert middle / reach < Q0_RELATIVE_SIGMA  # negative control: why the old loader refused it
    c = choose_q0(plant, arm, q0_candidates(urdf, arm), 0.01, radius=circle_radius(reach))
    assert c.relative_sigma >= Q0_RELATIVE_SIGMA
    q0 = np.asarray(c.q0)
    assert np.all(q0 > lower) and np.all(q0 < upper)


@pytest.mark.parametrize("index", [0, 2, 4])
def test_generated_arms_are_not_refused(tmp_path, index):
    """Generated arms, straight at q = 0 (the middle of their limits: sigma_min(J) = 0, the old
    loader refused them): the search finds a q0 with sigma_min(J)/reach >= 0.1, and the known
    good pose meets the same constant (the test's oracle that one exists)."""
    gen = ab.generated_arm(index)
    path = tmp_path / f"{gen.name}.urdf"
    path.write_text(gen.urdf)
    plant, arm = _loaded(str(path), gen.frame)
    from safl.models.robots.urdf import _sigma_min

    ctx = plant.CreateDefaultContext()
    reach = arm_reach(plant, arm, ctx)
    np.testing.assert_allclose(reach, gen.reach, rtol=1e-5)
    straight = _sigma_min(
        plant, ctx, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes, np.zeros(arm.num_joints)
    )
    assert straight < 1e-9  # negative control: the middle of the limits is singular
    good = _sigma_min(plant, ctx, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes, np.array(gen.good_q))
    assert good / reach >= Q0_RELATIVE_SIGMA
    c = choose_q0(plant, arm, q0_candidates(str(path), arm), 0.01, radius=circle_radius(reach))
    assert c.source == "the search inside the joint limits" and c.relative_sigma >= Q0_RELATIVE_SIGMA


def _generated_scenario(tmp_path, index: int, duration_s: float, extra: str = ""):
    gen = ab.generated_arm(index)
    urdf = tmp_path / f"{gen.name}.urdf"
    urdf.write_text(gen.urdf)
    path = tmp_path / f"{gen.name}.yaml"
    path.write_text(ab.minimal_block(str(urdf), gen.frame, duration_s) + extra)
    return load_scenario("known-jacobian", overrides=path)


#: the old default subtask of a redundant URDF arm (the negative control below)
#: the self-motion test's run [s] and bounds [rad], [m] (calibrated: see its docstring)
SELF_MOTION_S = 6.0
SELF_MOTION_RAD = 0.4
SELF_MOTION_E_M = 0.065
OLD_SUBTASK = "law: !Redundant\n  subtask: {k_s: 10.0, c_s: 1.0, objective: joint_limits}\n"


def test_a_redundant_generated_arm_holds_its_self_motion(tmp_path):
    """gen09 (7 joints, 3.8 kg, n - m = 4), AFL on the battery's circle for SELF_MOTION_S:
    with the default posture subtask about q0 (null-space stiffness alpha) the joints stay
    within SELF_MOTION_RAD of q0 (0.272 rad measured; the task error within SELF_MOTION_E_M,
    59 mm, the transient before learning). Negative control: the old default, the joint-limit
    subtask (k_s 10, c_s 1: ~0.04 1/s about the middle of the limits), lets the self-motion
    drift: 0.522 rad at 6 s, 1.05 rad and 220 mm at 10 s (the battery's gen09: 251 mm)."""
    from safl.analysis.runs.simulation import simulate

    s = _generated_scenario(tmp_path, 9, SELF_MOTION_S)
    sub = s.law.subtask
    assert s.law.name == "redundant" and sub.objective == "posture" and sub.posture == s.robot.q0
    from safl.systems.control.subtasks import posture_gain

    assert sub.k_s == pytest.approx(posture_gain(32.0, 7, sub.c_s), rel=1e-6)
    res = simulate(s, log_period_s=0.01)
    drift = float(np.abs(res.q - np.asarray(s.robot.q0)).max())
    err = float(np.linalg.norm(res.e, axis=1).max())
    assert drift < SELF_MOTION_RAD and err < SELF_MOTION_E_M
    old = _generated_scenario(tmp_path, 9, SELF_MOTION_S, OLD_SUBTASK)
    assert old.law.subtask.objective == "joint_limits"
    res = simulate(old, log_period_s=0.01)
    assert float(np.abs(res.q - np.asarray(old.robot.q0)).max()) > SELF_MOTION_RAD


def test_rates_scale_with_the_arm_and_ignore_a_prismatic_joint(tmp_path):
    """A heavy arm with a diagonal K_r (gen15, 31 kg, max K_r 49.6 N m s/rad) gets the membership
    rates (17)-(18) of the paper times 20 / max K_r (gen03, 36 kg, drifted to 219 mm with the
    paper's 0.07 / 0.02; it now has a full K_r); a light one keeps the paper's (never faster).
    TIAGo Pro's left arm: Gamma_w from the revolute joints' K_r,ii (the torso lift's 340 N s/m
    gave 17 and the run was stopped at 1.26 s; TIAGo now has a full K_r, whose diagonal counts).
    Negative controls: the mask off gives the lift's Gamma_w; a file that gives Gamma_p keeps it."""
    from safl.models.robots.gain_rules import adaptation_gain, derive_gains, membership_rates, revolute_mask
    from safl.systems.control.feedback_gain import gain_diagonal, is_matrix

    s = _generated_scenario(tmp_path, 15, 1.0)
    assert not is_matrix(s.gains.K_r, len(s.robot.q0))
    f = 20.0 / max(s.gains.K_r)
    assert 0.2 < f < 0.5
    assert s.gains.Gamma_p == pytest.approx(0.07 * f, abs=1e-6) and s.gains.Gamma_delta == pytest.approx(
        0.02 * f, abs=1e-6
    )
    kept = _generated_scenario(tmp_path, 15, 1.0, "gains: {Gamma_p: 0.07}\n")
    assert kept.gains.Gamma_p == 0.07 and kept.gains.Gamma_delta == pytest.approx(0.02 * f, abs=1e-6)
    assert membership_rates([0.4, 0.1]) == (0.07, 0.02)
    tiago = P + "tiago_pro_description/robots/tiago_pro.urdf"
    plant, arm = _loaded(tiago, "arm_left_7_link")
    mask = revolute_mask(arm)
    assert mask.tolist() == [False] + [True] * 7
    gains = derive_gains(plant, arm, choose_q0(plant, arm, q0_candidates(tiago, arm), 0.01).q0, 1e-3)
    K = gain_diagonal(gains["K_r"], 8)
    assert K[0] > 10 * K[1:].max() and gains["Gamma_w"] == pytest.approx(K[1:].max() / 20.0, abs=1e-6)
    assert adaptation_gain(K) == pytest.approx(K[0] / 20.0, abs=1e-6) and adaptation_gain(K) > 10 * gains["Gamma_w"]


def test_safl_arm_report_and_a_file_without_movable_joints(tmp_path):
    """`safl arm --no-run` on the xArm7: the derived figures, exit 0 (--json: one object); a
    file with no movable joint: one line, exit 2."""
    code, out, err = _cli(["arm", "--urdf", XARM7, "--frame", "link7", "--no-run", "--json"])
    assert code == 0, err
    r = json.loads(out)
    assert len(r["joints"]) == 7 and r["q0_source"] == "SRDF state 'home'" and r["law"] == "redundant"
    assert min(r["stability_margin"]) >= 2.0 - 1e-9 and r["sag_m"] > 0
    assert r["K_r_form"] == "diagonal" and len(r["K_r"]) == 7
    code, out, _ = _cli(["arm", "--urdf", XARM7, "--frame", "link7", "--no-run"])
    assert code == 0 and "sigma_min(J)" in out and "K_r: diagonal" in out and len(out.splitlines()) < 25
    gen = ab.generated_arm(18)  # the full matrix: its 36 entries in the JSON, its reason on the screen
    path = tmp_path / "gen18.urdf"
    path.write_text(gen.urdf)
    code, out, err = _cli(["arm", "--urdf", str(path), "--frame", gen.frame, "--no-run", "--json"])
    r = json.loads(out)
    assert code == 0 and r["K_r_form"] == "matrix" and len(r["K_r"]) == 36 and r["coupled_margin"] > 3.9, err
    code, out, _ = _cli(["arm", "--urdf", str(path), "--frame", gen.frame, "--no-run"])
    assert code == 0 and "K_r: the full matrix" in out and "damping ratio 0.062" in out
    fixed = tmp_path / "fixed.urdf"
    fixed.write_text(
        '<robot name="f"><link name="a"/><link name="b"/><joint name="j" type="fixed"><parent link="a"/>'
        '<child link="b"/></joint></robot>'
    )
    code, out, err = _cli(["arm", "--urdf", str(fixed), "--frame", "b"])
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1 and "no movable joint" in lines[0], err


@pytest.mark.slow
def test_safl_arm_runs_the_xarm7():
    code, out, err = _cli(["arm", "--urdf", XARM7, "--frame", "link7"])
    assert code == 0, err
    assert "verdict: tracks" in out


# ------------------------------------------------------------------ the battery (opt-in)
def test_the_list_of_real_arms_is_the_served_version():
    """The list is fixed against example-robot-data as served; a new version must be looked at."""
    assert metadata.version("example-robot-data") == ab.EXAMPLE_ROBOT_DATA_VERSION
    for _, urdf, frame in ab.REAL_ARMS:
        assert resolve_urdf(urdf).is_file()


BATTERY = [(label, urdf, frame) for label, urdf, frame in ab.REAL_ARMS] + [
    (f"gen{k:02d}", None, "tip") for k in range(ab.GENERATED_COUNT)
]


@pytest.mark.slow
@pytest.mark.parametrize("label, urdf, frame", BATTERY, ids=[b[0] for b in BATTERY])
def test_battery(tmp_path, label, urdf, frame):
    """The battery's row: AFL's max_e_norm_after_10s <= 2 mm per metre of reach (>= 2 mm) and
    <= 1/4 of PD only's (or PD only stopped by the guard); sigma_min(J)/reach at q0 >= 0.1."""
    if urdf is None:
        gen = ab.generated_arm(int(label[3:]))
        urdf = str(tmp_path / f"{label}.urdf")
        Path(urdf).write_text(gen.urdf)
    row = ab.run_arm(label, urdf, frame, tmp_path)
    assert row["sigma_per_reach"] >= Q0_RELATIVE_SIGMA, row
    assert row["pass"], row


#: the coupled-joints test's run [s] and bound on PD only's task error after 1 s [m]
COUPLED_S = 2.0
COUPLED_E_M = 0.003


def test_a_light_arm_with_coupled_joints_gets_the_full_matrix_and_is_held(tmp_path):
    """gen18 (6 joints, 6.9 kg; its joints 4 and 5 move against each other with 1e-4 kg m^2
    against M_ii = 0.021): the rule's diagonal gains leave a PD mode at damping ratio 0.06
    (below the rule's 0.25), so it takes ``K_r = omega M(q0)`` (36 entries, every mode at ratio 1). PD
    only on the battery's circle stays within COUPLED_E_M after 1 s (1.77 mm measured). Negative
    control: the diagonal gains of the same rule (the switch off, written into ``gains.K_r``): the
    guard stops PD only (at 1.47 s: the common mode of joints 4 and 5 drifts, docs/own-arm.md)."""
    from safl.analysis.runs.montecarlo import run_metrics
    from safl.analysis.runs.simulation import simulate
    from safl.models.robots.gain_rules import GainRule, derive_gains
    from safl.systems.control.feedback_gain import is_matrix

    s = _generated_scenario(tmp_path, 18, COUPLED_S)
    s.controller = "pd"
    n = len(s.robot.q0)
    assert n == 6 and is_matrix(s.gains.K_r, n)
    plant, arm = _loaded(str(tmp_path / "gen18.urdf"), ab.generated_arm(18).frame)
    rule = derive_gains(plant, arm, np.asarray(s.robot.q0))
    threshold = GainRule().min_damping_ratio
    assert rule["K_r_form"] == "matrix" and rule["damping_ratio_diagonal"] < threshold <= rule["damping_ratio"]
    res = simulate(s, log_period_s=0.01)
    err = np.linalg.norm(res.e, axis=1)[np.asarray(res.t) >= 1.0]
    assert err.max() < COUPLED_E_M
    diagonal = derive_gains(plant, arm, np.asarray(s.robot.q0), rule=GainRule(min_damping_ratio=0.0, sag_excess=np.inf))
    assert diagonal["K_r_form"] == "diagonal" and len(diagonal["K_r"]) == n
    old = _generated_scenario(tmp_path, 18, COUPLED_S, f"gains: {{K_r: {diagonal['K_r']}}}\n")
    old.controller = "pd"
    assert list(old.gains.K_r) == diagonal["K_r"]
    rec = run_metrics(old, reuse=False)
    assert not rec["bounded"], rec
