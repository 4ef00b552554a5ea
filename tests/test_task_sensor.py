"""External task-space sensor (issue 7): TaskSpaceSensor and the controllers'
optional ``measured_task_state`` input.

Oracles: the analytic planar-arm kinematics (conftest ``planar_arm``) for the sensor's
truth, the configured noise statistics, the default (sensor-off) closed loop for the
ideal read-out, and ``e_true = e_meas + b`` for a sensor biased by ``b``.
"""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from safl.analysis.runs.simulation import simulate
from safl.models.assembly.closed_loop import build_closed_loop
from safl.models.robots.planar import make_planar_arm_plant
from safl.models.scenarios.io import load_scenario
from safl.systems.control.controller import TaskSpaceController
from safl.systems.control.factory import make_task_space_controller
from safl.systems.control.sampled import SampledTaskSpaceController
from safl.systems.sim_to_real.config import (
    TASK_SENSOR_NOISE_X_M,
    TASK_SENSOR_NOISE_XDOT_MPS,
    TASK_SENSOR_RATE_HZ,
    SimToRealConfig,
    validate_sim_to_real,
)
from safl.systems.sim_to_real.sensors import TaskSpaceSensor

IDEAL = dict(task_sensor=True, task_sensor_continuous=True, task_sensor_noise_x_m=0.0, task_sensor_noise_xdot_mps=0.0)


def _scenario(name="uncertain-jacobian", duration=10.0, **sim_to_real):
    s = load_scenario(name)
    s.duration_s = duration
    for k, v in sim_to_real.items():
        setattr(s.sim_to_real, k, v)
    return s


class _StateSource(LeafSystem):
    """Plant state ``[q0 + w t; w]`` (a constant-rate joint motion)."""

    def __init__(self, q0, w):
        LeafSystem.__init__(self)
        q0, w = np.asarray(q0, float), np.asarray(w, float)
        self.DeclareVectorOutputPort(
            "y", 2 * len(q0), lambda c, o: o.SetFromVector(np.concatenate([q0 + w * c.get_time(), w]))
        )


class _Recorder(LeafSystem):
    """Records its input at periodic publish events (period, offset)."""

    def __init__(self, size, period, offset):
        LeafSystem.__init__(self)
        self.u = self.DeclareVectorInputPort("u", size)
        self.samples = []
        self.DeclarePeriodicPublishEvent(
            period, offset, lambda c: self.samples.append((c.get_time(), self.u.Eval(c).copy()))
        )


def _record(q0, w, duration, record_period, record_offset, **sensor_kw):
    plant, arm = make_planar_arm_plant("2dof")
    b = DiagramBuilder()
    src = b.AddSystem(_StateSource(q0, w))
    sensor = b.AddSystem(TaskSpaceSensor(plant, arm.end_effector_frame, arm.p_EP, arm.task_axes, **sensor_kw))
    rec = b.AddSystem(_Recorder(4, record_period, record_offset))
    b.Connect(src.get_output_port(), sensor.get_input_port_plant_state())
    b.Connect(sensor.get_output_port_measured_task_state(), rec.u)
    sim = Simulator(b.Build())
    sim.AdvanceTo(duration)
    t = np.array([s[0] for s in rec.samples])
    y = np.array([s[1] for s in rec.samples])
    return t, y, arm


def _oracle(planar_arm, arm, q, v):
    L, base = np.asarray(arm.link_lengths), np.asarray(arm.base_position)
    return np.concatenate([planar_arm.fk(q, L, base), planar_arm.jacobian(q, L) @ v])


# ----------------------------------------------------------------------------- the sensor
def test_documented_defaults():
    c = SimToRealConfig()
    assert c.task_sensor is False  # every existing scenario is unchanged
    assert (c.task_sensor_rate_hz, c.task_sensor_noise_x_m, c.task_sensor_noise_xdot_mps) == (100.0, 1e-4, 1e-3)
    assert (TASK_SENSOR_RATE_HZ, TASK_SENSOR_NOISE_X_M, TASK_SENSOR_NOISE_XDOT_MPS) == (100.0, 1e-4, 1e-3)


def test_truth_is_the_plant_kinematics(rng, planar_arm):
    plant, arm = make_planar_arm_plant("2dof")
    sensor = TaskSpaceSensor(plant, arm.end_effector_frame, arm.p_EP, arm.task_axes)
    for _ in range(20):
        q, v = rng.uniform(-2.5, 2.5, 2), rng.normal(size=2)
        np.testing.assert_allclose(
            sensor.truth(np.concatenate([q, v])), _oracle(planar_arm, arm, q, v), rtol=0, atol=1e-12
        )
    # negative control: the controller's initial model (0.5 m links) is not what the sensor sees
    q, v = np.array([0.3, 1.6]), np.array([0.4, -0.2])
    wrong = np.concatenate([planar_arm.fk(q, [0.5, 0.5], arm.base_position), planar_arm.jacobian(q, [0.5, 0.5]) @ v])
    assert np.max(np.abs(sensor.truth(np.concatenate([q, v])) - wrong)) > 1e-2


def test_noise_statistics_and_seeded_reproducibility():
    sx, sv = 2e-4, 3e-3
    q0, w = [0.2, 1.7], [0.0, 0.0]
    kw = dict(rate_hz=100.0, noise_std_x=sx, noise_std_xdot=sv, seed=(7, 1))
    t, y, _ = _record(q0, w, 20.0, 0.01, 0.005, **kw)  # one record per sample, mid-interval
    N = len(t)
    assert N == 2000
    plant, arm = make_planar_arm_plant("2dof")
    truth = TaskSpaceSensor(plant, arm.end_effector_frame, arm.p_EP, arm.task_axes).truth(np.concatenate([q0, w]))
    n = y - truth
    for cols, s in ((slice(0, 2), sx), (slice(2, 4), sv)):
        block = n[:, cols]
        assert np.all(np.abs(block.mean(axis=0)) < 4 * s / np.sqrt(N))  # mean ~ 0
        np.testing.assert_allclose(block.std(axis=0, ddof=1), s, rtol=0.06)  # std as configured (~1.6 % sd)
    assert abs(np.corrcoef(n.T)[0, 2]) < 4 / np.sqrt(N)  # independent components
    # negative control: the x noise is not at the xdot level (the fields are not swapped)
    assert n[:, :2].std() < 0.2 * sv
    # same seed -> the same stream; another seed -> another stream
    _, y2, _ = _record(q0, w, 20.0, 0.01, 0.005, **kw)
    np.testing.assert_array_equal(y2, y)
    _, y3, _ = _record(q0, w, 20.0, 0.01, 0.005, **{**kw, "seed": (7, 2)})
    assert np.max(np.abs(y3 - y)) > sx


def test_sample_and_hold_rate(planar_arm):
    q0, w = np.array([0.1, 1.5]), np.array([0.8, -0.6])
    rate = 50.0
    t, y, arm = _record(q0, w, 0.2, 1e-3, 5e-4, rate_hz=rate, noise_std_x=0.0, noise_std_xdot=0.0)
    t_k = np.floor(t * rate + 1e-9) / rate  # the last sample instant at or before t
    held = np.array([_oracle(planar_arm, arm, q0 + w * tk, w) for tk in t_k])
    np.testing.assert_allclose(y, held, rtol=0, atol=1e-12)
    changes = np.count_nonzero(np.any(np.diff(y, axis=0) != 0, axis=1))
    assert changes == 9  # 10 samples in 0.2 s at 50 Hz: the value changes only at the samples
    # negative control: the un-held (instantaneous) truth does not match
    now = np.array([_oracle(planar_arm, arm, q0 + w * ti, w) for ti in t])
    assert np.max(np.abs(y - now)) > 1e-3


def test_bad_inputs_raise_naming_the_field():
    plant, arm = make_planar_arm_plant("2dof")
    args = (plant, arm.end_effector_frame, arm.p_EP, arm.task_axes)
    for kw, field in (
        ({"rate_hz": 0.0}, "rate_hz"),
        ({"rate_hz": -10.0}, "rate_hz"),
        ({"rate_hz": np.inf}, "rate_hz"),
        ({"noise_std_x": -1e-4}, "noise_std_x"),
        ({"noise_std_xdot": -1e-3}, "noise_std_xdot"),
        ({"noise_std_x": np.nan}, "noise_std_x"),
        ({"bias_x": [1e-3]}, "bias_x"),
        ({"seed": -1}, "seed"),
        ({"continuous": True}, "noise_std_x"),
    ):
        with pytest.raises(ValueError, match=field):
            TaskSpaceSensor(*args, **kw)
    for kw, field in (
        ({"task_sensor_rate_hz": 0.0}, "sim_to_real.task_sensor_rate_hz"),
        ({"task_sensor_rate_hz": -1.0}, "sim_to_real.task_sensor_rate_hz"),
        ({"task_sensor_noise_x_m": -1e-4}, "sim_to_real.task_sensor_noise_x_m"),
        ({"task_sensor_noise_xdot_mps": -1e-3}, "sim_to_real.task_sensor_noise_xdot_mps"),
        ({"task_sensor_seed": -1}, "sim_to_real.task_sensor_seed"),
        ({"task_sensor": True, "task_sensor_continuous": True}, "task_sensor_noise_x_m"),
    ):
        with pytest.raises(ValueError, match=field):
            validate_sim_to_real(SimToRealConfig(**kw))
    validate_sim_to_real(SimToRealConfig(**IDEAL))  # control: a valid configuration passes
    # a controller without law / compensator cannot take the sensor
    with pytest.raises(ValueError, match="sim_to_real.task_sensor"):
        build_closed_loop(_ct_with_sensor())


def _ct_with_sensor():
    s = _scenario("known-jacobian", task_sensor=True)
    s.controller = "computed-torque"
    return s


# ----------------------------------------------------------------------------- controllers
def test_port_declared_only_when_asked_for():
    plant, arm = make_planar_arm_plant("2dof")
    c = make_task_space_controller(plant, arm.joints, arm.end_effector_frame, p_EP=arm.p_EP, task_axes=arm.task_axes)
    assert c.num_input_ports() == 2 and not c.HasInputPort("measured_task_state")
    assert c.compensator.kernel_params is not None  # the default keeps the compiled fast path
    with pytest.raises(ValueError, match="measured_task_state"):
        c.get_input_port_measured_task_state()
    c2 = TaskSpaceController(
        c.kinematics, c.law, c.compensator, c.K_r, initial_estimates=c.initial_estimates(), measured_task_input=True
    )
    assert c2.get_input_port_measured_task_state().size() == 4
    s = SampledTaskSpaceController.from_continuous(c2)
    assert s.get_input_port_measured_task_state().size() == 4
    assert not SampledTaskSpaceController.from_continuous(c).HasInputPort("measured_task_state")
    # default closed loop: no sensor in the diagram
    loop = build_closed_loop(_scenario())
    assert "task_sensor" not in loop.sim_to_real and not loop.controller.HasInputPort("measured_task_state")


def test_sampled_step_uses_the_measured_task_state(rng):
    """r = J^{-1}(xdot_d + alpha e) - qdot (9): a measured x offset by d changes r by
    -J^{-1}(alpha d) (known law, so J is the plant's)."""
    plant, arm = make_planar_arm_plant("2dof")
    c = make_task_space_controller(plant, arm.joints, arm.end_effector_frame, p_EP=arm.p_EP, task_axes=arm.task_axes)
    s = SampledTaskSpaceController.from_continuous(
        TaskSpaceController(
            c.kinematics, c.law, c.compensator, c.K_r, initial_estimates=c.initial_estimates(), measured_task_input=True
        )
    )
    state = np.concatenate([s.initial_estimates(), np.zeros(7)])
    xs = np.array([0.2, 1.7, 0.3, -0.4])
    desired = np.array([0.6, 0.3, 0.01, -0.02, 0.0, 0.0])
    meas = s.kinematics.measure(xs)
    y = np.concatenate([meas.x, meas.xdot])
    base = s.step(state, xs, desired, 0.0)
    # (the plan's compiled chain kinematics and Drake's, which gave y, agree to round-off)
    np.testing.assert_allclose(s.step(state, xs, desired, 0.0, y), base, rtol=1e-12, atol=1e-12)
    d = rng.normal(scale=1e-3, size=2)
    moved = s.step(state, xs, desired, 0.0, np.concatenate([meas.x + d, meas.xdot]))
    dr = moved[s.state_layout.r] - base[s.state_layout.r]
    np.testing.assert_allclose(dr, -np.linalg.solve(meas.J, c.law.alpha * d), rtol=1e-9, atol=1e-15)
    assert np.max(np.abs(dr)) > 1e-4  # negative control: the offset is seen


# ----------------------------------------------------------------------------- closed loop
@pytest.mark.parametrize("name", ["uncertain-jacobian", "known-jacobian"])
def test_ideal_read_out_reproduces_the_default_run(name):
    """Zero noise, continuous read-out: the same run as the controller's own kinematics
    (for the known law this also checks the general path against the fused one)."""
    ref = simulate(_scenario(name, 10.0))
    res = simulate(_scenario(name, 10.0, **IDEAL), keep_diagram=True)
    assert "task_sensor" in res.closed_loop.sim_to_real
    np.testing.assert_allclose([res.int_e2, res.int_tau2], [ref.int_e2, ref.int_tau2], rtol=1e-7)
    np.testing.assert_allclose(res.estimates[-1], ref.estimates[-1], rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(res.e_final, ref.e_final, rtol=0, atol=1e-10)


def test_ideal_read_out_reproduces_the_sampled_run():
    ref = simulate(_scenario(duration=1.0, period_s=1e-3))
    res = simulate(_scenario(duration=1.0, period_s=1e-3, **IDEAL))
    np.testing.assert_allclose([res.int_e2, res.int_tau2], [ref.int_e2, ref.int_tau2], rtol=1e-9)
    np.testing.assert_allclose(res.estimates[-1], ref.estimates[-1], rtol=0, atol=1e-12)
    # negative control: the default noisy sensor does change the run
    noisy = simulate(_scenario(duration=1.0, period_s=1e-3, task_sensor=True))
    assert abs(noisy.int_tau2 - ref.int_tau2) > 1e-6 * ref.int_tau2


@pytest.mark.slow  # 7 s; the sensor's statistics, rate, ideal read-out and bias are checked by default
def test_uncertain_run_with_noisy_sensor_is_bounded_and_tracks():
    dur = 3.0  # every 100 Hz sample restarts the integrator: the noisy run is the expensive one
    ref = simulate(_scenario(duration=dur))
    res = simulate(_scenario(duration=dur, task_sensor=True))  # 100 Hz, 0.1 mm, 1 mm/s
    w = res.t_fine >= 2.0
    peak, peak_ref = (np.linalg.norm(r.e_fine[w], axis=1).max() for r in (res, ref))
    assert peak <= 1.1 * peak_ref + 2e-4  # tracks like the default (true error, plant FK)
    assert abs(res.int_e2 - ref.int_e2) < 0.05 * ref.int_e2
    assert np.all(res.estimates >= res.estimate_lower) and np.all(res.estimates <= res.estimate_upper)
    # the controller really used the sensor: its x (logged task_position) is not the plant's
    plant, arm = make_planar_arm_plant("2dof")
    sensor = TaskSpaceSensor(plant, arm.end_effector_frame, arm.p_EP, arm.task_axes)
    x_true = np.array([sensor.truth(np.concatenate([q, v]))[:2] for q, v in zip(res.q, res.v)])
    resid = res.x - x_true
    assert np.max(np.abs(resid)) > 1e-5
    assert np.max(np.abs(resid)) < 6 * TASK_SENSOR_NOISE_X_M + 0.05 * 0.01  # noise + |xdot| <= 5 cm/s over 10 ms


def test_biased_sensor_shifts_the_steady_error():
    """Negative control of the measurement path: the loop drives the *measured* error to
    the same values, so the true error moves by the bias b."""
    dur, b = 8.0, np.array([1e-3, -5e-4])
    ref = simulate(_scenario(duration=dur, **IDEAL))
    res = simulate(_scenario(duration=dur, **IDEAL, task_sensor_bias_m=list(b)))
    tail = lambda r: r.e_fine[r.t_fine >= dur - 3.0].mean(axis=0)  # noqa: E731
    shift = tail(res) - tail(ref)
    np.testing.assert_allclose(shift, b, rtol=0, atol=1e-4)
    assert np.all(np.abs(shift) > 0.8 * np.abs(b))  # measurably shifted
    # the controller's x is the plant's x plus b at every logged step
    plant, arm = make_planar_arm_plant("2dof")
    sensor = TaskSpaceSensor(plant, arm.end_effector_frame, arm.p_EP, arm.task_axes)
    x_true = np.array([sensor.truth(np.concatenate([q, v]))[:2] for q, v in zip(res.q, res.v)])
    np.testing.assert_allclose(res.x - x_true, np.broadcast_to(b, x_true.shape), rtol=0, atol=1e-12)


def test_scenario_yaml_switch(tmp_path):
    f = tmp_path / "o.yaml"
    f.write_text(
        "sim_to_real:\n  task_sensor: true\n  task_sensor_rate_hz: 200.0\n  task_sensor_bias_m: [0.001, 0.0]\n"
    )
    s = load_scenario("uncertain-jacobian", overrides=f)
    c = s.sim_to_real
    assert c.task_sensor and c.task_sensor_rate_hz == 200.0 and c.task_sensor_bias_m == [0.001, 0.0]
    assert c.task_sensor_noise_x_m == TASK_SENSOR_NOISE_X_M  # untouched fields keep the defaults
    sensor = build_closed_loop(s).sim_to_real["task_sensor"]
    assert sensor.period_s == pytest.approx(5e-3) and np.array_equal(sensor.bias_x, [0.001, 0.0])
    f.write_text("sim_to_real:\n  task_sensor_rate_hz: -5.0\n")
    with pytest.raises(ValueError, match="sim_to_real.task_sensor_rate_hz"):
        load_scenario("uncertain-jacobian", overrides=f)
    f.write_text("sim_to_real:\n  task_sensor_rate: 5.0\n")  # misspelt key
    with pytest.raises(ValueError, match="task_sensor_rate"):
        load_scenario("uncertain-jacobian", overrides=f)
