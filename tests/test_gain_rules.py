"""The gain rule of models/gain_rules.py: it reproduces the committed spatial scenarios'
hand-derived gains, and its sampling bound is the true stability limit of a held-torque
joint (checked by integrating the joint's ODE, not by the formula)."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant
from safl.models.gain_rules import derive_gains, derive_K_r, sampled_pole, sampled_velocity_limit
from safl.models.robot import make_robot_plant
from safl.models.scenario import load_scenario
from safl.models.urdf_arm import load_arm


@pytest.mark.parametrize("scenario, arm", [("ur5-redundant", "ur5"), ("panda-redundant", "panda")])
def test_rule_reproduces_the_committed_scenarios_gains(scenario, arm):
    """Their YAML says K_r,i = max(2, 20 M_ii(q0) / max_j M_jj(q0)), rounded to 0.01."""
    plant, model = make_robot_plant(arm)
    gains = derive_gains(plant, model, model.q0)
    committed = load_scenario(scenario).gains.K_r
    np.testing.assert_allclose(gains["K_r"], committed, atol=0.006)
    assert min(gains["sampling_limit"]) > 20.0  # with the assumed rotor inertia the bound does not bind


def _held_feedback_growth(M: float, b: float, K: float, T: float, steps: int = 400) -> float:
    """|v_N / v_0|^(1/N) of M v' = -b v + u, u = -K v_k held over each sample, by RK4 with
    T / 2000 substeps (an oracle independent of the closed-form pole)."""
    v, h = 1.0, T / 2000
    for _ in range(steps):
        u = -K * v

        def f(x):
            return (-b * x + u) / M

        for _ in range(2000):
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


def test_light_wrist_is_capped_at_half_the_limit():
    """The xArm7 as shipped: the wrist's K_r is set by the sampling bound, not the floor."""
    plant = MultibodyPlant(0.0)
    arm = load_arm(plant, "package://example-robot-data/robots/xarm_description/urdf/xarm7.urdf", "link7")
    plant.Finalize()
    q0 = np.array([0.0, -0.5, 0.0, 0.8, 0.0, 1.3, 0.0])
    g = derive_gains(plant, arm, q0)
    lim = np.array(g["sampling_limit"])
    assert g["K_r"][-1] == pytest.approx(lim[-1]) and lim[-1] < 2.0  # the floor 2 would be unstable-ish
    assert max(g["K_r"]) == pytest.approx(20.0)
    # every joint keeps a factor 2 from its limit: |pole| < 1 with margin
    for Mi, bi, Ki in zip(g["M_diag_q0"], arm.viscous_friction, g["K_r"]):
        assert abs(sampled_pole(Mi, bi, Ki, 1e-3)) < 1.0


def test_bad_inputs_name_the_argument():
    with pytest.raises(ValueError, match="^M_diag: expected positive"):
        derive_K_r(np.array([1.0, 0.0]), np.zeros(2))
    with pytest.raises(ValueError, match="^damping: expected"):
        derive_K_r(np.array([1.0, 1.0]), np.zeros(3))
