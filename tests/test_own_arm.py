"""A user's arm in a scenario: ``robot: {urdf, end_effector_frame}`` and nothing else
(models/scenarios/own_arm.py). What is derived, that the frozen scenario reloads to itself, that the
loop runs, and one-line errors for bad robot blocks through the command line."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from safl.analysis.runs.metrics import compute_metrics
from safl.analysis.runs.simulation import simulate
from safl.models.robots.registry import get_robot
from safl.models.robots.urdf import resolve_urdf
from safl.models.scenarios.io import dump_scenario, load_scenario

from safl.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "own_arm"


@pytest.fixture(autouse=True)
def _registry_as_found():
    """Each test leaves the robot registry as it found it (a URDF scenario registers its arm)."""
    from safl.models.robots.registry import robot_names, unregister_robot

    before = set(robot_names())
    yield
    for name in set(robot_names()) - before:
        unregister_robot(name)


XARM7 = EXAMPLES / "xarm7.yaml"


def _scenario(path: Path = XARM7, **overrides):
    s = load_scenario("known-jacobian", overrides=path)  # what `safl simulate --config path` loads
    for k, v in overrides.items():
        setattr(s, k, v)
    return s


def test_example_files_are_short_and_name_only_the_urdf_and_frame():
    for path in EXAMPLES.glob("*.yaml"):
        lines = path.read_text().splitlines()
        assert len(lines) <= 30, path.name
        robot = [ln.strip().split(":")[0] for ln in lines[lines.index("robot:") + 1 :] if ln.startswith("  ")]
        assert robot[:3] == ["urdf", "end_effector_frame", "time_step"], (path.name, robot)


def test_derived_fields_of_the_xarm7():
    s = _scenario()
    assert s.robot.variant == "urdf:xarm7:link7" and get_robot(s.robot.variant).num_joints == 7
    np.testing.assert_array_equal(s.robot.q0, np.zeros(7))  # the SRDF's first state, "home", passes the test
    np.testing.assert_array_equal(s.robot.reflected_inertia, np.zeros(7))  # as shipped
    assert s.gains.rules_per_input == [3, 3, 3] and s.gains.alpha == [32.0, 32.0, 32.0]


@pytest.mark.parametrize("inertia", [None, 0.1])
def test_derived_K_r_against_pinocchio(tmp_path, inertia):
    """K_r of the rule from M(q0) and g(q0) computed by Pinocchio on the same file (an
    independent engine; its armature = the given reflected inertia), the file's damping,
    effort and velocity limits: min(0.5 b / (1 - exp(-b T / M_ii)), tau_max / v_max,
    max(0.1 max_j K_j, max(30 M_ii, |g_i| / (32 * 0.1)))) with T = 1 ms and M = 1 / (M^-1)_ii in the
    cap, then scaled to keep the coupled delayed loop's gain margin 2 (on Pinocchio's M)."""
    path = XARM7
    if inertia is not None:
        path = tmp_path / "inertia.yaml"
        path.write_text(
            XARM7.read_text().replace(
                "  end_effector_frame: link7\n", f"  end_effector_frame: link7\n  reflected_inertia: [{inertia}]\n"
            )
        )
    s = _scenario(path)
    model = pin.buildModelFromUrdf(str(resolve_urdf(s.robot.urdf)))
    model.armature = np.full(7, inertia or 0.0)
    data = model.createData()
    q = np.asarray(s.robot.q0)
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T  # Pinocchio fills the upper triangle
    Mii = np.diag(M)
    M_eff = np.minimum(1.0 / np.diag(np.linalg.inv(M)), Mii)
    g = pin.computeGeneralizedGravity(model, data, q)
    b = np.array([10, 10, 5, 5, 5, 2, 2], dtype=float)  # <dynamics damping=...> of xarm7.urdf
    K = np.maximum(30.0 * Mii, np.abs(g) / (32.0 * 0.1))
    K = np.maximum(K, 0.1 * K.max())
    cap = np.minimum(0.5 * b / -np.expm1(-b * 1e-3 / M_eff), model.effortLimit / model.velocityLimit)
    from safl.models.robots.gain_rules import coupled_gain_margin

    K = np.minimum(K, cap)
    K = K * min(1.0, 0.5 * coupled_gain_margin(M, b, K, 1e-3, delay_samples=1))  # the coupled loop's margin 2
    np.testing.assert_allclose(s.gains.K_r, K, rtol=1e-4, atol=1e-6)
    old = np.minimum(np.maximum(2.0, 20.0 * Mii / Mii.max()), 0.5 * b / np.tanh(b * 1e-3 / (2 * Mii)))
    assert np.max(np.abs(old - s.gains.K_r)) > 1.0  # negative control: the old rule differs
    if inertia is None:
        assert s.gains.K_r[-1] <= 1.0 + 1e-6  # the light wrist is capped by the delayed sampling bound
    else:
        assert s.robot.reflected_inertia == [inertia] * 7 and s.gains.K_r[-1] > 1.0  # the inertia relaxes the cap


def test_frozen_scenario_reloads_to_itself(tmp_path):
    s = _scenario()
    text = dump_scenario(s)
    assert "urdf: package://example-robot-data/robots/xarm_description/urdf/xarm7.urdf" in text
    assert "K_r: [" in text and "reflected_inertia: [0.0" in text
    path = tmp_path / "frozen.yaml"
    path.write_text(text)
    assert dump_scenario(load_scenario(filename=path)) == text
    # a given K_r is kept: the derivation fills only what the file leaves out
    (tmp_path / "k.yaml").write_text(XARM7.read_text() + "gains: {K_r: [5, 5, 5, 5, 1, 1, 1]}\n")
    assert _scenario(tmp_path / "k.yaml").gains.K_r == [5, 5, 5, 5, 1, 1, 1]


def test_the_loop_runs_and_afl_beats_pd():
    out = {}
    for c in ("afl", "pd"):
        res = simulate(_scenario(controller=c, duration_s=3.0))
        out[c] = compute_metrics(res)
    assert out["afl"]["derivative_evaluations"] == 0  # discrete plant + 1 kHz controller: no continuous state
    assert out["afl"]["e_final_norm"] < 0.25 * out["pd"]["e_final_norm"], out
    assert out["afl"]["gains_K_r"] == out["pd"]["gains_K_r"] and len(out["afl"]["reflected_inertia_kg_m2"]) == 7


def _cli(argv) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(argv)
    return code, err.getvalue()


def _two_link(tmp_path: Path, joint1: str = "revolute", extra: str = "", mass: str = "1", ixx: str = "0.01") -> Path:
    link = '<link name="{}"><inertial><mass value="{}"/><inertia ixx="{}" iyy="0.01" izz="0.01"/></inertial></link>'
    text = (
        '<robot name="two">'
        + "".join(
            link.format(n, mass if n == "l2" else "1", ixx if n == "l2" else "0.01") for n in ("base", "l1", "l2")
        )
        + f'<joint name="j1" type="{joint1}"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>'
        '<limit lower="-1" upper="1" effort="5" velocity="1"/></joint>'
        '<joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.5 0 0"/>'
        '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="5" velocity="1"/></joint>' + extra + "</robot>"
    )
    path = tmp_path / "two.urdf"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "case, field",
    [
        ("missing file", "robot.urdf"),
        ("unknown frame", "robot.end_effector_frame"),
        ("floating joint", "robot.end_effector_frame"),
        ("zero joints", "robot.end_effector_frame"),
        ("not a tree", "robot.urdf"),
        ("variant and urdf", "robot"),
        ("no frame", "robot.end_effector_frame"),
        ("short q0", "robot.q0"),
        ("nan q0", "robot.q0"),
        ("nan mass", "robot.urdf"),
        ("negative inertia", "robot.urdf"),
        ("xacro", "robot.urdf"),
        ("bad inertia", "robot.reflected_inertia"),
    ],
)
def test_bad_robot_blocks_exit_2_with_one_line(tmp_path, case, field):
    urdf, frame, extra = str(_two_link(tmp_path)), "l2", ""
    if case == "missing file":
        urdf = str(tmp_path / "none.urdf")
    elif case == "unknown frame":
        frame = "hand"
    elif case == "floating joint":
        urdf = str(_two_link(tmp_path, "floating"))
    elif case == "zero joints":
        frame = "base"
    elif case == "not a tree":
        urdf = str(_two_link(tmp_path, extra='<link name="loose"/>'))
    elif case == "variant and urdf":
        extra = "  variant: panda\n"
    elif case == "no frame":
        frame = ""
    elif case == "short q0":
        extra = "  q0: [0.1]\n"
    elif case == "nan q0":
        extra = "  q0: [.nan, 0.8]\n"
    elif case == "nan mass":
        urdf = str(_two_link(tmp_path, mass="nan"))
    elif case == "negative inertia":
        urdf = str(_two_link(tmp_path, ixx="-0.01"))
    elif case == "xacro":
        urdf = str(tmp_path / "arm.urdf.xacro")
        Path(urdf).write_text(_two_link(tmp_path).read_text())
    elif case == "bad inertia":
        extra = "  reflected_inertia: [0.1, 0.1, 0.1]\n"
    cfg = tmp_path / "arm.yaml"
    cfg.write_text(
        f"law: !Known {{}}\nrobot:\n  urdf: {urdf}\n  end_effector_frame: '{frame}'\n{extra}"
        "trajectory: {kind: circle, radius: 0.01, rate: 0.5, smooth_start_s: 1.0}\n"
    )
    code, err = _cli(["simulate", "--config", str(cfg), "--check"])
    assert code == 2, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and f"{field}:" in lines[0], err
    # negative control: the same file with a good robot block passes the check
    cfg.write_text(
        f"law: !Known {{}}\nrobot:\n  urdf: {_two_link(tmp_path)}\n  end_effector_frame: l2\n"
        "  q0: [0.0, 0.8]\n  task_axes: [0, 1]\n  p_EP: [0.5, 0, 0]\n"
        "trajectory: {kind: circle, radius: 0.01, rate: 0.5, smooth_start_s: 1.0}\n"
    )
    code, err = _cli(["simulate", "--config", str(cfg), "--check"])
    assert code == 0, err
