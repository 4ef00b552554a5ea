"""The sampled controller: one update against an independent oracle, the hold and the
delay, agreement with the continuous controller, and the other laws."""

import numpy as np
import pytest
from safl.analysis.runs.simulation import simulate
from safl.models.assembly.closed_loop import build_closed_loop
from safl.models.robots.planar import make_planar_arm_plant
from safl.models.scenarios.io import load_scenario
from safl.systems.control.compensators import SelfAdjustingFuzzy
from safl.systems.control.config import AflConfig
from safl.systems.control.controller import TaskSpaceController
from safl.systems.control.factory import make_task_space_controller
from safl.systems.control.laws import KnownJacobianLaw
from safl.systems.control.sampled import SampledTaskSpaceController
from scipy.integrate import solve_ivp

L = (0.30, 0.25)
BASE = np.array([0.35, 0.0])


def _controller(**kw):
    plant, arm = make_planar_arm_plant("2dof")
    cont = make_task_space_controller(
        plant, arm.joints, arm.end_effector_frame, p_EP=arm.p_EP, task_axes=arm.task_axes, seed=3
    )
    return plant, cont, SampledTaskSpaceController.from_continuous(cont, **kw)


def _oracle_rhs(cont, theta, q, v, desired):
    """Torque and estimate derivative from the analytic arm and the compensator alone."""
    a = q[0]
    b = q[0] + q[1]
    x = BASE + np.array([L[0] * np.cos(a) + L[1] * np.cos(b), L[0] * np.sin(a) + L[1] * np.sin(b)])
    J = np.array(
        [
            [-L[0] * np.sin(a) - L[1] * np.sin(b), -L[1] * np.sin(b)],
            [L[0] * np.cos(a) + L[1] * np.cos(b), L[1] * np.cos(b)],
        ]
    )
    x_d, xd_d, xdd_d = desired[:2], desired[2:4], desired[4:]
    e = x_d - x
    alpha = np.asarray(cont.law.alpha)
    r = np.linalg.solve(J, xd_d + alpha * e) - v
    chi = np.concatenate([x, J @ v, x_d, xd_d, xdd_d])
    u, dtheta = cont.compensator.evaluate(theta, chi, r)
    return J.T @ e + cont.K_r * r + u, dtheta


@pytest.fixture
def sample_point():
    q = np.array([0.2, 1.3])
    v = np.array([0.4, -0.7])
    desired = np.array([0.62, 0.28, 0.05, -0.02, 0.3, 0.1])
    return q, v, desired


def test_euler_update_matches_oracle(sample_point):
    q, v, desired = sample_point
    T = 1e-3
    plant, cont, samp = _controller(period_s=T)
    state = np.concatenate([samp.initial_estimates(), np.zeros(3 * 2), [np.nan]])
    new = samp.step(state, np.concatenate([q, v]), desired, 0.0)
    theta0 = samp.initial_estimates()
    tau, dtheta = _oracle_rhs(cont, theta0, q, v, desired)
    ne = samp.num_estimates
    np.testing.assert_allclose(new[:ne], theta0 + T * dtheta, rtol=0, atol=1e-12)
    np.testing.assert_allclose(new[ne : ne + 2], tau, rtol=1e-10, atol=1e-10)  # applied now (no delay)
    np.testing.assert_allclose(new[ne + 2 : ne + 4], tau, rtol=1e-10, atol=1e-10)
    # negative control: a wrong period is detected by the same comparison
    assert not np.allclose(new[:ne], theta0 + 2 * T * dtheta, rtol=0, atol=1e-12)


@pytest.mark.parametrize("fused", [True, False])
def test_running_integrals_of_one_update(sample_point, fused):
    """``quadrature=True``: one update adds ``T |e|^2`` (the sampled error, from the analytic
    arm) and ``T |tau_held|^2`` (the torque the state held before the update, not the new
    one), on the compiled and on the numpy path; the rest of the update is unchanged."""
    q, v, desired = sample_point
    T = 1e-3
    _, cont, plain = _controller(period_s=T)
    samp = SampledTaskSpaceController.from_continuous(cont, period_s=T, quadrature=True)
    if not fused:
        samp._plan = samp._euler = None  # the numpy path
    assert samp.has_quadrature and not plain.has_quadrature
    ne = samp.num_estimates
    held_tau = np.array([1.5, -0.25])
    state = np.concatenate([samp.initial_estimates(), held_tau, np.zeros(4), [np.nan], [0.125, 2.0]])
    new = samp.step(state, np.concatenate([q, v]), desired, 0.0)
    a = q[0] + np.array([0.0, q[1]])
    x = BASE + np.array([L[0] * np.cos(a[0]) + L[1] * np.cos(a[1]), L[0] * np.sin(a[0]) + L[1] * np.sin(a[1])])
    e2 = float(np.sum((desired[:2] - x) ** 2))
    np.testing.assert_allclose(new[-2:], [0.125 + T * e2, 2.0 + T * float(held_tau @ held_tau)], rtol=1e-13)
    if not fused:
        plain._plan = plain._euler = None
    np.testing.assert_array_equal(new[:-2], plain.step(state[:-2], np.concatenate([q, v]), desired, 0.0))
    # negative control: the new torque in place of the held one is another sum
    tau_new = new[ne : ne + 2]
    assert abs((2.0 + T * float(tau_new @ tau_new)) - new[-1]) > 1e-6
    # the output ports: `quadrature` and `actuation` (a state output port) from write_state
    ctx = samp.CreateDefaultContext()
    samp.write_state(ctx, new)
    np.testing.assert_array_equal(samp.get_output_port_quadrature().Eval(ctx), new[-2:])
    np.testing.assert_array_equal(samp.get_output_port_actuation().Eval(ctx), tau_new)
    with pytest.raises(RuntimeError, match="quadrature=True"):
        plain.get_output_port_quadrature()
    with pytest.raises(ValueError, match=r"state: expected shape"):
        samp.write_state(ctx, new[:-2])


def test_actuation_follows_the_update(sample_point):
    """The ``actuation`` state output port holds the torque of the last periodic update
    (the copy in the second discrete group is written with the first)."""
    q, v, desired = sample_point
    _, _, samp = _controller(period_s=1e-3)
    ctx = samp.CreateDefaultContext()
    samp.get_input_port_estimated_state().FixValue(ctx, np.concatenate([q, v]))
    samp.get_input_port_desired_trajectory().FixValue(ctx, desired)
    np.testing.assert_array_equal(samp.get_output_port_actuation().Eval(ctx), [0.0, 0.0])
    state = ctx.get_discrete_state(0).CopyToVector()
    expected = samp.step(state, np.concatenate([q, v]), desired, 0.0)
    values = samp.AllocateDiscreteVariables()
    samp.CalcForcedDiscreteVariableUpdate(ctx, values)  # no forced event: nothing changes
    samp._periodic_update(ctx, values)
    ctx.SetDiscreteState(values)
    ne = samp.num_estimates
    np.testing.assert_allclose(samp.get_output_port_actuation().Eval(ctx), expected[ne : ne + 2], rtol=1e-14)
    assert np.linalg.norm(expected[ne : ne + 2]) > 1e-3  # (a torque that a stale copy would miss)


@pytest.mark.parametrize("scheme, delay", [("euler", 0), ("rk4", 0), ("euler", 1)])
def test_one_call_path_matches_numpy_path(rng, scheme, delay):
    """The periodic update by the compiled one-call kernel against the same update on the
    numpy path (numpy compensator backend: Drake kinematics, numpy law), every field of
    the discrete state, at random states; and the continuously evaluated ports
    (task_error, task_position, squared_norms) of the compiled chain against Drake's."""
    plant, arm = make_planar_arm_plant("2dof")
    cont = make_task_space_controller(
        plant, arm.joints, arm.end_effector_frame, p_EP=arm.p_EP, task_axes=arm.task_axes, seed=3
    )
    cfg = AflConfig()
    ref_cont = TaskSpaceController(
        cont.kinematics,
        KnownJacobianLaw(cfg, 2, 2),
        SelfAdjustingFuzzy(cfg, 2, 2, backend="numpy"),
        cont.K_r,
        initial_estimates=cont.initial_estimates(),
    )
    fast = SampledTaskSpaceController.from_continuous(cont, period_s=1e-3, scheme=scheme, delay_samples=delay)
    ref = SampledTaskSpaceController.from_continuous(ref_cont, period_s=1e-3, scheme=scheme, delay_samples=delay)
    ref._chain = None  # its ports from Drake's kinematics
    assert fast._plan is not None and ref._plan is None and fast._chain is not None
    ne = fast.num_estimates
    for _ in range(5):
        theta = fast.initial_estimates() + rng.normal(scale=0.1, size=ne)
        state = np.concatenate([theta, rng.normal(size=6), [np.nan]])
        plant_state = np.concatenate([[0.2, 1.3] + rng.normal(scale=0.2, size=2), rng.normal(size=2)])
        desired = np.array([0.62, 0.28, 0.05, -0.02, 0.3, 0.1]) + rng.normal(scale=0.01, size=6)
        a, b = fast.step(state, plant_state, desired, 0.0), ref.step(state, plant_state, desired, 0.0)
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
        ports = {}
        for name, c in (("fast", fast), ("ref", ref)):
            ctx = c.CreateDefaultContext()
            c.get_input_port_estimated_state().FixValue(ctx, plant_state)
            c.get_input_port_desired_trajectory().FixValue(ctx, desired)
            c.write_state(ctx, a)
            ports[name] = [
                c.GetOutputPort(p).Eval(ctx).copy() for p in ("task_error", "task_position", "squared_norms")
            ]
        for u, w in zip(ports["fast"], ports["ref"]):
            np.testing.assert_allclose(u, w, rtol=1e-13, atol=1e-14)
    # negative control: another state gives another update
    assert not np.allclose(fast.step(state, plant_state + 0.01, desired, 0.0), b, rtol=1e-6)


def test_rk4_update_matches_held_input_ode(sample_point):
    """RK4 over a sample is the held-input ODE's solution to O(T^5); Euler is only O(T^2)."""
    q, v, desired = sample_point
    T = 5e-3  # a longer sample makes the scheme difference visible
    _, cont, rk = _controller(period_s=T, scheme="rk4")
    _, _, eu = _controller(period_s=T, scheme="euler")
    theta0 = rk.initial_estimates()
    state = np.concatenate([theta0, np.zeros(6), [np.nan]])
    ne = rk.num_estimates
    sol = solve_ivp(
        lambda t, th: _oracle_rhs(cont, th, q, v, desired)[1], (0.0, T), theta0, method="DOP853", rtol=1e-12, atol=1e-14
    )
    exact = sol.y[:, -1]
    err_rk = np.max(np.abs(rk.step(state, np.concatenate([q, v]), desired, 0.0)[:ne] - exact))
    err_eu = np.max(np.abs(eu.step(state, np.concatenate([q, v]), desired, 0.0)[:ne] - exact))
    assert err_rk < 1e-10
    assert err_eu > 1e3 * err_rk  # negative control: Euler is measurably worse


def test_delay_applies_previous_torque(sample_point):
    q, v, desired = sample_point
    _, cont, samp = _controller(period_s=1e-3, delay_samples=1)
    ne = samp.num_estimates
    state = np.concatenate([samp.initial_estimates(), np.zeros(6), [np.nan]])
    s1 = samp.step(state, np.concatenate([q, v]), desired, 0.0)
    tau0, _ = _oracle_rhs(cont, samp.initial_estimates(), q, v, desired)
    np.testing.assert_array_equal(s1[ne : ne + 2], 0.0)  # nothing computed before the first sample
    np.testing.assert_allclose(s1[ne + 2 : ne + 4], tau0, rtol=1e-10)
    s2 = samp.step(s1, np.concatenate([q + 0.01, v]), desired, 1e-3)
    np.testing.assert_allclose(s2[ne : ne + 2], tau0, rtol=1e-10)  # applied one sample late
    assert not np.allclose(s2[ne + 2 : ne + 4], tau0, rtol=1e-6)  # the new one differs


def test_torque_held_between_samples_in_diagram():
    s = load_scenario("known-jacobian")
    s.duration_s = 0.0105
    s.sim_to_real.period_s = 2e-3
    s.simulator.integration_scheme = "runge_kutta3"
    res = simulate(s)
    # every logged torque equals the one of the sample it belongs to: piecewise constant.
    # A log entry at t_k is published at the end of the step that reaches t_k, before the
    # update at t_k, so it belongs to the interval (t_{k-1}, t_k].
    k = np.ceil(res.t / 2e-3 - 1e-9).astype(int)
    for kk in np.unique(k):
        block = res.tau[k == kk]
        np.testing.assert_array_equal(block, np.broadcast_to(block[0], block.shape))
    assert len(np.unique(k)) >= 5
    # negative control: the continuous controller's torque changes within a sample
    s.sim_to_real.period_s = 0.0
    s.simulator.integration_scheme = "radau3"
    res_c = simulate(s)
    kc = np.floor(res_c.t / 2e-3 + 1e-9).astype(int)
    assert any(np.ptp(res_c.tau[kc == kk], axis=0).max() > 0 for kk in np.unique(kc) if np.sum(kc == kk) > 1)


def _run(period, delay=0, duration=2.0, law=None, controller=None, name="known-jacobian"):
    s = load_scenario(name)
    s.duration_s = duration
    if controller:
        s.controller = controller
    s.sim_to_real.period_s = period
    s.sim_to_real.delay_samples = delay
    if period > 0:
        s.simulator.integration_scheme = "runge_kutta3"
        s.simulator.accuracy = 1e-4
    return simulate(s)


def test_1khz_matches_continuous():
    cont = _run(0.0)
    samp = _run(1e-3)
    np.testing.assert_allclose(samp.int_e2, cont.int_e2, rtol=2e-2)
    np.testing.assert_allclose(samp.int_tau2, cont.int_tau2, rtol=1e-2)
    # negative control: a 1 ms computation delay on top is measurably different
    late = _run(1e-3, delay=1)
    assert (
        abs(late.int_e2 - cont.int_e2) > 2e-2 * cont.int_e2 or abs(late.int_tau2 - cont.int_tau2) > 1e-2 * cont.int_tau2
    )


# The 3-DOF redundant arm is unstable under a 1 ms zero-order hold (measured: |tau| grows to
# ~1.5e3 N m within 1 s; stable and within 0.05 % of continuous at 0.5 ms), so it is tested at 0.5 ms.
@pytest.mark.parametrize("name, period", [("uncertain-jacobian", 1e-3), ("redundant", 5e-4)])
def test_other_laws_sampled(name, period):
    cont = _run(0.0, duration=1.0, name=name)
    samp = _run(period, duration=1.0, name=name)
    assert samp.estimates.shape[1] == cont.estimates.shape[1] > 0
    np.testing.assert_allclose(samp.int_e2, cont.int_e2, rtol=5e-2)
    # the sampled estimates move as the continuous ones do: the change over the run agrees to
    # 1 % of the largest continuous change (measured 6e-5 of it for both laws; the largest
    # change is 0.059 for the uncertain law and 0.17 for the redundant one)
    assert estimate_changes_agree(samp.estimates, cont.estimates, rtol=1e-2)
    # negative control: a sampled controller that never adapts (estimates held at theta_0)
    frozen = np.broadcast_to(samp.estimates[0], samp.estimates.shape)
    assert not estimate_changes_agree(frozen, cont.estimates, rtol=1e-2)


def estimate_changes_agree(est, ref, rtol):
    """``max |(est[-1] - est[0]) - (ref[-1] - ref[0])| <= rtol * max |ref[-1] - ref[0]|``, and the
    reference does move (so the comparison is not between two constants)."""
    d, d_ref = est[-1] - est[0], ref[-1] - ref[0]
    scale = np.abs(d_ref).max()
    return bool(scale > 1e-3 and np.abs(d - d_ref).max() <= rtol * scale)


def test_same_ports_as_continuous():
    _, cont, samp = _controller(period_s=1e-3)
    for name in ("estimated_state", "desired_trajectory"):
        assert samp.GetInputPort(name).size() == cont.GetInputPort(name).size()
    for name in ("actuation", "task_error", "r", "task_position", "estimates", "squared_norms", "sigma_min"):
        assert samp.GetOutputPort(name).size() == cont.GetOutputPort(name).size()
    np.testing.assert_array_equal(samp.initial_estimates(), cont.initial_estimates())


@pytest.mark.parametrize(
    "kw, field",
    [
        ({"period_s": 0.0}, "period_s"),
        ({"period_s": -1e-3}, "period_s"),
        ({"delay_samples": 2}, "delay_samples"),
        ({"scheme": "rk2"}, "scheme"),
    ],
)
def test_bad_arguments(kw, field):
    args = {"period_s": 1e-3, **kw}
    with pytest.raises(ValueError, match=field):
        _controller(**args)


def test_scenario_validation_names_field():
    s = load_scenario("known-jacobian")
    s.sim_to_real.delay_samples = 1  # without a sampled controller
    with pytest.raises(ValueError, match="delay_samples"):
        build_closed_loop(s)


def test_stateless_controller_sampled():
    """computed-torque (no law/compensator) is sampled by holding its inputs."""
    cont = _run(0.0, duration=1.0, controller="computed-torque")
    samp = _run(1e-3, duration=1.0, controller="computed-torque")
    np.testing.assert_allclose(samp.int_e2, cont.int_e2, rtol=5e-2)
    np.testing.assert_allclose(samp.int_tau2, cont.int_tau2, rtol=1e-2)
    k = np.ceil(samp.t / 1e-3 - 1e-9).astype(int)
    for kk in np.unique(k)[:50]:
        block = samp.tau[k == kk]
        np.testing.assert_array_equal(block, np.broadcast_to(block[0], block.shape))
    assert samp.closed_loop is None and samp.scenario.sim_to_real.period_s == 1e-3


def test_apply_sim_to_real_keeps_the_rest():
    from safl.models.scenarios.io import apply_sim_to_real

    s = load_scenario("uncertain-jacobian")
    before = (s.law, s.gains.K_r, s.seed, s.duration_s)
    apply_sim_to_real(s)
    c = s.sim_to_real
    assert (c.period_s, c.encoder, c.encoder_bits, c.velocity_estimator, c.torque_saturation) == (
        1e-3,
        True,
        12,
        True,
        True,
    )
    assert c.torque_limit() == pytest.approx(7.82)
    assert (s.law, s.gains.K_r, s.seed, s.duration_s) == before
