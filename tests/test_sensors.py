"""Sensor and actuator models: encoder quantizer, velocity estimator, torque saturation."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from safl.models.assembly.closed_loop import build_closed_loop
from safl.models.scenarios.io import load_scenario
from safl.systems.sim_to_real.config import SimToRealConfig, validate_sim_to_real
from safl.systems.sim_to_real.sensors import EncoderQuantizer, TorqueSaturation, VelocityEstimator, quantize

from safl.versions import drake_version

RES12 = 2 * np.pi / 4096


def test_quantize_oracle(rng):
    q = rng.uniform(-4, 4, 1000)
    qq = quantize(q, 12)
    k = np.round(qq / RES12)
    np.testing.assert_allclose(qq, k * RES12, rtol=0, atol=1e-12)  # on the grid
    assert np.max(np.abs(qq - q)) <= RES12 / 2 + 1e-12  # mid-tread: |error| <= res / 2
    assert np.max(np.abs(qq - q)) > 0.45 * RES12  # and the error really is of that size
    np.testing.assert_array_equal(quantize(np.array([3 * RES12, -7 * RES12]), 12), [3 * RES12, -7 * RES12])
    # negative control: 11 bits violates the 12-bit error bound
    assert np.max(np.abs(quantize(q, 11) - q)) > RES12 / 2 + 1e-6


def test_encoder_system_quantizes_positions_only():
    enc = EncoderQuantizer(2, 2, 12)
    ctx = enc.CreateDefaultContext()
    x = np.array([0.1234567, 1.5707963, 0.37, -2.1])
    enc.get_input_port_state().FixValue(ctx, x)
    y = enc.get_output_port_measured_state().Eval(ctx)
    np.testing.assert_allclose(y[:2], RES12 * np.round(x[:2] / RES12), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(y[2:], x[2:])
    assert not np.allclose(y[:2], x[:2], rtol=0, atol=1e-6)
    with pytest.raises(ValueError, match="bits"):
        EncoderQuantizer(2, 2, 0)


class _Ramp(LeafSystem):
    """``[w t; w t; 0; 0]``: positions ramping at ``w`` rad/s."""

    def __init__(self, w):
        LeafSystem.__init__(self)
        self.DeclareVectorOutputPort(
            "y", 4, lambda c, o: o.SetFromVector([w * c.get_time(), w * c.get_time(), 0.0, 0.0])
        )


class _Sampler(LeafSystem):
    """Records its input at the periodic events (as the sampled controller sees it)."""

    def __init__(self, period):
        LeafSystem.__init__(self)
        self.u = self.DeclareVectorInputPort("u", 4)
        self.samples = []
        self.DeclarePeriodicPublishEvent(
            period, 0.0, lambda c: self.samples.append((c.get_time(), self.u.Eval(c).copy()))
        )


@pytest.mark.parametrize("cutoff", [20.0, 100.0])
def test_velocity_estimator_ramp_response(cutoff):
    """Ramp in: backward difference is exactly w, so v_k = w (1 - a^k) with a = exp(-2 pi f_c T)."""
    T, w = 1e-3, 0.8
    b = DiagramBuilder()
    ramp = b.AddSystem(_Ramp(w))
    est = b.AddSystem(VelocityEstimator(2, T, cutoff))
    smp = b.AddSystem(_Sampler(T))
    b.Connect(ramp.get_output_port(), est.get_input_port_measured_state())
    b.Connect(est.get_output_port_estimated_state(), smp.u)
    sim = Simulator(b.Build())
    sim.AdvanceTo(0.05)
    a = np.exp(-2 * np.pi * cutoff * T)
    for t, y in smp.samples:
        k = int(round(t / T))
        np.testing.assert_allclose(y[2:], w * (1 - a**k), rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(y[:2], w * t, rtol=1e-12, atol=1e-15)
    assert len(smp.samples) >= 50
    # negative control: a one-sample-late estimate (w (1 - a^(k-1))) is not what it outputs
    t, y = smp.samples[3]
    assert not np.allclose(y[2:], w * (1 - a**2), rtol=1e-6)


def test_velocity_estimator_validation():
    with pytest.raises(ValueError, match="cutoff_hz"):
        VelocityEstimator(2, 1e-3, 600.0)  # above Nyquist (500 Hz)
    c = SimToRealConfig(velocity_estimator=True)  # needs a sampled controller
    with pytest.raises(ValueError, match="velocity_estimator"):
        validate_sim_to_real(c)
    c.period_s = 1e-3
    validate_sim_to_real(c)


def test_controller_gets_no_true_velocity():
    s = load_scenario("known-jacobian")
    s.sim_to_real.period_s = 1e-3
    s.sim_to_real.encoder = True
    s.sim_to_real.velocity_estimator = True
    loop = build_closed_loop(s)
    ctx = loop.diagram.CreateDefaultContext()
    pc = loop.plant.GetMyMutableContextFromRoot(ctx)
    loop.plant.SetPositionsAndVelocities(pc, [0.1, 1.4, 0.5, -0.3])
    seen = loop.controller.get_input_port_estimated_state().Eval(loop.controller.GetMyContextFromRoot(ctx))
    np.testing.assert_array_equal(seen[2:], 0.0)  # the estimator's v_0, not the plant's (0.5, -0.3)
    np.testing.assert_allclose(seen[:2], quantize(np.array([0.1, 1.4]), 12), atol=1e-15)
    assert set(loop.sim_to_real) >= {"encoder", "velocity_estimator", "actuation_selector"}


def test_saturation_oracle(rng):
    c = SimToRealConfig()
    assert c.torque_limit() == pytest.approx(78.2e-3 * 100)  # Table I x gear ratio = 7.82 N m
    sat = TorqueSaturation(2, c.torque_limit())
    ctx = sat.CreateDefaultContext()
    for tau in (rng.uniform(-20, 20, 2), np.array([7.0, -3.0]), np.array([9.0, -8.0])):
        sat.get_input_port_commanded_torque().FixValue(ctx, tau)
        out = sat.get_output_port_applied_torque().Eval(ctx)
        expect = np.where(np.abs(tau) > 7.82, np.sign(tau) * 7.82, tau)
        np.testing.assert_allclose(out, expect, rtol=0, atol=1e-12)
    sat.get_input_port_commanded_torque().FixValue(ctx, [9.0, -8.0])
    assert not np.allclose(sat.get_output_port_applied_torque().Eval(ctx), [9.0, -8.0])  # negative control
    with pytest.raises(ValueError, match="limit"):
        TorqueSaturation(2, 0.0)


def test_saturation_in_closed_loop_limits_plant_input():
    s = load_scenario("known-jacobian")
    s.sim_to_real.period_s = 1e-3
    s.sim_to_real.torque_saturation = True
    s.sim_to_real.motor_nominal_torque_Nm = 0.01  # 1 N m limit, below the gravity torque
    loop = build_closed_loop(s)
    sim = Simulator(loop.diagram)
    ctx = sim.get_mutable_context()
    pc = loop.plant.GetMyMutableContextFromRoot(ctx)
    loop.plant.SetPositions(pc, [0.0, np.pi / 2])
    sim.AdvanceTo(0.01)
    cmd = loop.controller.get_output_port_actuation().Eval(loop.controller.GetMyContextFromRoot(ctx))
    applied = loop.plant.get_actuation_input_port().Eval(pc)
    assert np.max(np.abs(cmd)) > 1.0  # the command exceeds the limit ...
    np.testing.assert_allclose(applied, np.clip(cmd, -1.0, 1.0), rtol=0, atol=1e-12)  # ... the plant gets the clip


def test_drake_version_logged():
    v = drake_version()
    assert v.split(".")[0].isdigit()
