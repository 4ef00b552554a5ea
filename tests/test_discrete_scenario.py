"""The committed discrete-plant scenario: a 1 ms MultibodyPlant beside the sampled
controller, one integrator step per plant step, and the continuous plant's figures of merit."""

import numpy as np
import pytest

from safl.models.scenario import load_scenario
from safl.analysis.simulation import simulate
from safl.systems.sampled import SampledTaskSpaceController

DURATION = 2.0


def _run(name, alpha=None):
    s = load_scenario(name)
    s.duration_s = DURATION
    if alpha is not None:
        s.gains.alpha = alpha
    return simulate(s, keep_diagram=True)


@pytest.fixture(scope="module")
def continuous():
    return _run("known-jacobian")


def test_discrete_scenario_is_discrete(continuous):
    r = _run("known-jacobian-discrete")
    assert r.closed_loop.plant.time_step() == 1e-3
    assert isinstance(r.closed_loop.controller, SampledTaskSpaceController)
    # one explicit Euler step (one derivative evaluation) per 1 ms plant step
    assert r.derivative_evaluations == round(DURATION / 1e-3)
    for name in ("int_e2", "int_tau2"):
        np.testing.assert_allclose(getattr(r, name), getattr(continuous, name), rtol=5e-3)


def test_changed_gain_is_detected(continuous):
    """Negative control: the discrete loop with alpha halved misses the 0.5 % band."""
    r = _run("known-jacobian-discrete", alpha=[4.0, 3.8])
    assert abs(r.int_e2 / continuous.int_e2 - 1) > 5e-3
