"""The committed discrete-plant scenario: a 1 ms MultibodyPlant beside the sampled
controller, a loop without continuous state (the controller keeps the running integrals),
and the continuous plant's figures of merit."""

import numpy as np
import pytest
from safl.analysis.runs.simulation import simulate
from safl.models.scenarios.io import load_scenario
from safl.systems.control.sampled import SampledTaskSpaceController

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
    # no continuous state left: the simulator steps from event to event, no derivative evaluated
    loop = r.closed_loop
    assert loop.diagram.num_continuous_states() == 0 and loop.quadrature is None
    assert loop.controller.has_quadrature
    assert r.derivative_evaluations == 0
    for name in ("int_e2", "int_tau2"):
        np.testing.assert_allclose(getattr(r, name), getattr(continuous, name), rtol=5e-3)


def test_changed_gain_is_detected(continuous):
    """Negative control: the discrete loop with alpha halved misses the 0.5 % band."""
    r = _run("known-jacobian-discrete", alpha=[4.0, 3.8])
    assert abs(r.int_e2 / continuous.int_e2 - 1) > 5e-3


def _every_step(duration):
    s = load_scenario("known-jacobian-discrete")
    s.duration_s = duration
    s.log_period_s = 0.0  # every step
    return simulate(s, keep_diagram=True)


def test_plant_steps_before_the_controller_samples(monkeypatch):
    """The ordering the running integrals rely on (docs/drake-pitfalls.md): at each event
    time t_k the discrete MultibodyPlant's step is applied before the sampled controller's
    update, which therefore sees the state the log shows at t_{k+1}; the desired input is
    still that of t_k. The logs hold the state before the updates at each t_k."""
    seen = []
    original = SampledTaskSpaceController._periodic_update

    def spy(self, context, discrete_state):
        seen.append(
            (
                context.get_time(),
                self.get_input_port_estimated_state().Eval(context).copy(),
                self.get_input_port_desired_trajectory().Eval(context).copy(),
            )
        )
        return original(self, context, discrete_state)

    monkeypatch.setattr(SampledTaskSpaceController, "_periodic_update", spy)
    r = _every_step(0.01)
    assert len(seen) == 10  # t_0 ... t_9: the update at the final time is left to the next AdvanceTo
    X = np.hstack([r.q, r.v])
    for k, (t, plant_state, desired) in enumerate(seen):
        assert t == pytest.approx(r.t[k], abs=1e-12)
        np.testing.assert_allclose(plant_state, X[k + 1], rtol=0, atol=1e-15)
        np.testing.assert_allclose(desired[:2], r.x_d[k], rtol=0, atol=1e-15)
    # negative control: the state before the step (the log at t_k) is another one
    assert np.max(np.abs(seen[3][1] - X[3])) > 1e-6


def test_running_integrals_match_the_logged_samples():
    """The controller's ``[int |e|^2, int |tau|^2]`` against sums computed from the logs
    alone: every 1 ms sample logged, ``x(q)`` from the plant's own kinematics, ``x_d`` from
    the trajectory's log (the pairing of the test above), and the torque the plant held over
    each step; to round-off."""
    r = _every_step(0.3)
    loop, T = r.closed_loop, 1e-3
    assert len(r.t) == 301
    np.testing.assert_allclose(np.diff(r.t), T, rtol=1e-9)
    plant = loop.plant
    ctx = plant.CreateDefaultContext()

    def x_of(q):
        for j, joint in enumerate(loop.arm.joints):
            joint.set_angle(ctx, q[j])
        return plant.CalcPointsPositions(
            ctx, loop.arm.end_effector_frame, np.reshape(loop.arm.p_EP, (3, 1)), plant.world_frame()
        )[list(loop.arm.task_axes), 0]

    # the sample t_k (k = 0 ... N-1) pairs x_d(t_k) with the state after the plant's step at t_k
    e2 = T * sum(float(np.sum((r.x_d[k] - x_of(r.q[k + 1])) ** 2)) for k in range(len(r.t) - 1))
    # the log at t_k holds the torque the plant's step at t_k applies
    tau2 = T * float(np.sum(r.tau[:-1] ** 2))
    np.testing.assert_allclose([r.int_e2, r.int_tau2], [e2, tau2], rtol=1e-11)
    # negative controls: the torque one sample later, and the error paired at the log's times
    assert abs(T * float(np.sum(r.tau[1:] ** 2)) / r.int_tau2 - 1) > 1e-6
    logged = T * float(np.sum(r.e[:-1] ** 2))
    assert abs(logged / r.int_e2 - 1) > 1e-3
