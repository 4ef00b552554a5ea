"""A sampled controller on MuJoCo has the event order of Drake's discrete plant.

Drake's discrete ``MultibodyPlant`` steps in a periodic unrestricted update, which the
simulator applies before the discrete updates at the same time, so the sampled controller's
update at ``t_k`` reads the state after the plant's step (tests/test_discrete_scenario.py
pins this on Drake). :class:`~safl.systems.engines.mujoco_plant.MujocoPlant` declares its step the
same way (``step_event = "unrestricted"``, the default).

(a) Event order: on MuJoCo the controller's update at ``t_k`` sees the state the log shows
at ``t_{k+1}`` (to round-off, atol 1e-15) and the desired point of ``t_k``; negative control:
with ``step_event = "discrete"`` (simultaneous updates) it sees the log at ``t_k``.

(b) Engine against engine: the same sampled 1 kHz controller on Drake's 1 ms discrete plant
and on MuJoCo at 1 ms, on the 2-DOF arm and the UR5 (AFL, 0.3 s, every sample logged). Both
engines take the same semi-implicit Euler step without contacts (open loop they agree to
~2e-15 rad, bound 1e-9 rad: tests/test_mujoco_plant.py), and the loop is stable over the
run, so the closed loops must agree to the same bound: ``|dq| <= 1e-9`` rad and
``|dtau| <= 1e-6`` N m (the torque is ~1e3 x the state, ``K_r`` and ``alpha`` times the
Jacobian; measured 4e-19 / 2e-16 rad and 9e-16 / 5e-14 N m on the 2-DOF arm / UR5).
Negative control: MuJoCo with the simultaneous order (one sample late) differs by more than
1e-4 rad and 1e-2 N m (measured 0.16 rad / 1.2e3 N m on the 2-DOF arm, which chatters with
K_r = [50, 20]; 1.0e-3 rad / 0.22 N m on the UR5).
"""

from __future__ import annotations

import numpy as np
import pytest
from safl.models.scenarios.io import load_scenario
from safl.systems.control.sampled import SampledTaskSpaceController

mujoco = pytest.importorskip("mujoco")
from safl.analysis.runs.simulation import simulate  # noqa: E402
from safl.systems.engines.mujoco_plant import MujocoPlant  # noqa: E402

STEP = 1e-3  # s: the plant's step and the controller's period
SAME_Q_TOL = 1e-9  # rad
SAME_TAU_TOL = 1e-6  # N m
LATE_Q_MIN = 1e-4  # rad: the simultaneous order must differ by more
LATE_TAU_MIN = 1e-2  # N m


def _sampled(name: str, engine: str, duration: float):
    s = load_scenario(name)
    s.duration_s, s.engine, s.log_period_s = duration, engine, 0.0  # every sample logged
    s.robot.time_step, s.sim_to_real.period_s = STEP, STEP
    return s


@pytest.fixture
def step_event(monkeypatch):
    """``step_event(kind)``: the closed loops built afterwards step MuJoCo with that event kind."""
    original = MujocoPlant.from_plant.__func__

    def use(kind: str):
        monkeypatch.setattr(
            MujocoPlant, "from_plant", classmethod(lambda cls, *a, **k: original(cls, *a, **{**k, "step_event": kind}))
        )

    return use


def _seen_by_controller(monkeypatch, scenario):
    seen = []
    original = SampledTaskSpaceController._periodic_update

    def spy(self, context, discrete_state):
        seen.append((context.get_time(), self.get_input_port_estimated_state().Eval(context).copy()))
        seen[-1] += (self.get_input_port_desired_trajectory().Eval(context).copy(),)
        return original(self, context, discrete_state)

    monkeypatch.setattr(SampledTaskSpaceController, "_periodic_update", spy)
    r = simulate(scenario)
    monkeypatch.setattr(SampledTaskSpaceController, "_periodic_update", original)
    return r, seen


def test_mujoco_steps_before_the_controller_samples(monkeypatch, step_event):
    s = _sampled("known-jacobian", "mujoco", 0.01)
    r, seen = _seen_by_controller(monkeypatch, s)
    assert len(seen) == 10  # t_0 ... t_9
    X = np.hstack([r.q, r.v])
    for k, (t, plant_state, desired) in enumerate(seen):
        assert t == pytest.approx(r.t[k], abs=1e-12)
        np.testing.assert_allclose(plant_state, X[k + 1], rtol=0, atol=1e-15)
        np.testing.assert_allclose(desired[:2], r.x_d[k], rtol=0, atol=1e-15)
    # negative control: the simultaneous order samples the state before the step
    step_event("discrete")
    r, seen = _seen_by_controller(monkeypatch, s)
    X = np.hstack([r.q, r.v])
    np.testing.assert_allclose(seen[3][1], X[3], rtol=0, atol=1e-15)
    assert np.max(np.abs(seen[3][1] - X[4])) > 1e-6


@pytest.mark.parametrize("name", ["known-jacobian", "ur5-known-jacobian"])
def test_sampled_loop_on_mujoco_matches_drake_discrete(name, step_event):
    duration = 0.3
    drake = simulate(_sampled(name, "drake", duration))
    mj = simulate(_sampled(name, "mujoco", duration))
    assert drake.t.shape == mj.t.shape == (301,)
    assert np.abs(mj.q - drake.q).max() <= SAME_Q_TOL
    assert np.abs(mj.tau - drake.tau).max() <= SAME_TAU_TOL
    np.testing.assert_allclose([mj.int_e2, mj.int_tau2], [drake.int_e2, drake.int_tau2], rtol=1e-9)
    # negative control: one sample late
    step_event("discrete")
    late = simulate(_sampled(name, "mujoco", duration))
    assert np.abs(late.q - drake.q).max() > LATE_Q_MIN
    assert np.abs(late.tau - drake.tau).max() > LATE_TAU_MIN
