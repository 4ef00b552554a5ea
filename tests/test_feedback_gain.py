"""``K_r`` as a diagonal or a full symmetric positive definite matrix
(systems/control/feedback_gain.py).

Oracles written here: the 2x2 eigenvalue formula for ``lambda_min``, the product ``K r``
summed by hand, and the controller's own ``AutoDiffXd`` instance (the numpy path of
:func:`~safl.systems.control.laws.task_space_torque`) against its ``float`` instance (the
compiled :func:`~safl.systems.control.kernels.fuzzy.afl_torque_step`). The torque of the
compiled route with a full ``K_r`` against a hand-written (58) is in
tests/test_torque_oracles.py (case ``redundant full K_r``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from safl.models.assembly.closed_loop import build_closed_loop
from safl.models.scenarios.io import load_scenario
from safl.systems.checks import ConfigError
from safl.systems.control.config import AflConfig, validate_gains
from safl.systems.control.feedback_gain import apply_gain, gain_diagonal, gain_matrix, gain_problem, lambda_min

FULL_3 = [9.0, 4.0, -2.0, 4.0, 6.0, 1.5, -2.0, 1.5, 5.0]  # symmetric, eigenvalues 1.56-11.9


def test_the_two_forms_and_their_product(rng):
    r = rng.normal(size=3)
    by_hand = [sum(FULL_3[3 * i + j] * r[j] for j in range(3)) for i in range(3)]
    np.testing.assert_allclose(apply_gain(FULL_3, r), by_hand, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(apply_gain([2.0, 3.0, 4.0], r), [2 * r[0], 3 * r[1], 4 * r[2]], rtol=1e-15)
    np.testing.assert_array_equal(gain_matrix([2.0, 3.0, 4.0], 3), np.diag([2.0, 3.0, 4.0]))
    np.testing.assert_array_equal(gain_diagonal(FULL_3, 3), [9.0, 6.0, 5.0])
    assert not np.allclose(apply_gain(FULL_3, r), apply_gain(gain_diagonal(FULL_3, 3), r))  # the coupling counts
    # n = 1: one entry is both forms
    np.testing.assert_array_equal(apply_gain([5.0], np.array([2.0])), [10.0])


def test_lambda_min_against_the_2x2_formula():
    a, b, d = 7.0, 3.0, 2.0
    oracle = 0.5 * (a + d) - math.sqrt(0.25 * (a - d) ** 2 + b * b)
    assert lambda_min([a, b, b, d], 2) == pytest.approx(oracle, rel=1e-12)
    assert lambda_min([a, d], 2) == d  # the diagonal form: its smallest entry
    assert lambda_min([a, b, b, d], 2) < d  # the coupling lowers it (negative control of the formula)


@pytest.mark.parametrize(
    "K_r, words",
    [
        ([9.0, 4.0, -2.0, 4.5, 6.0, 1.5, -2.0, 1.5, 5.0], "not symmetric"),
        ([1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0], "not positive definite"),
        ([1.0, 2.0, 3.0, 4.0], "expected 3 entries"),
        ([1.0, -2.0, 3.0], "diagonal entries > 0"),
        ([1.0, float("nan"), 3.0], "finite"),
    ],
)
def test_bad_gains_are_refused_with_the_field(K_r, words):
    assert words in gain_problem(K_r, 3)
    with pytest.raises(ConfigError, match=r"^gains\.K_r") as info:
        validate_gains(AflConfig(K_r=list(K_r), alpha=[8.0, 8.0]), 3, 2)
    assert "\n" not in str(info.value)


def test_good_gains_are_accepted():
    assert gain_problem(FULL_3, 3) is None and gain_problem([1.0, 2.0, 3.0], 3) is None
    validate_gains(AflConfig(K_r=list(FULL_3), alpha=[8.0, 8.0]), 3, 2)


def test_compiled_and_autodiff_torques_agree_with_a_full_K_r(rng):
    """The redundant 3-joint scenario with a full ``K_r``: the float controller (compiled
    plan) and its AutoDiffXd twin (numpy path) give the same torque; negative control: the
    diagonal of the same ``K_r`` gives another torque."""
    from pydrake.autodiffutils import ExtractValue

    def torques(K_r):
        sc = load_scenario("redundant")
        sc.gains.K_r = list(K_r)
        ctrl = build_closed_loop(sc).controller
        ad = ctrl.ToAutoDiffXd()
        out = []
        for c in (ctrl, ad):
            ctx = c.CreateDefaultContext()
            q = np.asarray(sc.robot.q0) + np.array([0.2, -0.1, 0.15])
            v = np.array([0.4, -0.3, 0.2])
            c.get_input_port_estimated_state().FixValue(ctx, np.concatenate([q, v]))
            c.get_input_port_desired_trajectory().FixValue(ctx, np.array([0.66, 0.26, 0.05, -0.02, 0.0, 0.0]))
            tau = c.get_output_port_actuation().Eval(ctx)
            out.append(np.asarray(ExtractValue(tau), dtype=float).reshape(-1) if c is ad else np.array(tau))
        return out

    f, a = torques(FULL_3)
    np.testing.assert_allclose(f, a, rtol=1e-11, atol=1e-11)
    f_diag, _ = torques(gain_diagonal(FULL_3, 3))
    assert np.max(np.abs(f - f_diag)) > 1e-2


def test_a_full_K_r_is_a_parameter_of_n_squared_named_entries_and_stays_symmetric():
    """The numeric parameter holds the rows (``K_r[i,j]``); ``set_gain`` on an off-diagonal
    entry sets its mirror, and the torque follows the context's matrix (negative control: the
    default context's torque differs)."""
    sc = load_scenario("redundant")
    sc.gains.K_r = list(FULL_3)
    ctrl = build_closed_loop(sc).controller
    names = ctrl.get_parameter_names()[ctrl.K_r_parameter_index]
    assert names == tuple(f"K_r[{i},{j}]" for i in range(3) for j in range(3))
    ctx = ctrl.CreateDefaultContext()
    q = np.asarray(sc.robot.q0) + 0.1
    ctrl.get_input_port_estimated_state().FixValue(ctx, np.concatenate([q, [0.3, -0.2, 0.1]]))
    ctrl.get_input_port_desired_trajectory().FixValue(ctx, np.array([0.66, 0.26, 0.05, -0.02, 0.0, 0.0]))
    before = np.array(ctrl.get_output_port_actuation().Eval(ctx))
    ctrl.set_gain(ctx, "K_r[0,2]", -1.0)
    K = ctx.get_numeric_parameter(ctrl.K_r_parameter_index).CopyToVector()
    assert K[2] == K[6] == -1.0 and gain_problem(K, 3) is None
    after = np.array(ctrl.get_output_port_actuation().Eval(ctx))
    assert np.max(np.abs(after - before)) > 1e-3
