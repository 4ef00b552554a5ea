"""The known-Jacobian AFL controller (eqs. (7)-(10), (15)-(18)) and the PD baseline.

The controller is exercised on a second, differently parameterized 2-link plant built
here (x-y plane, joints about z, gravity along -y, task axes (0, 1), a task point offset in
the last link's frame), with oracles written in the test: the analytic Jacobian (49), the
brute-force fuzzy network of conftest (phi and the dense Jacobians) and (16)-(18).
"""

import dataclasses
import dataclasses as dc

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput
from safl.analysis.runs.simulation import SimulationDivergedError, simulate
from safl.models.assembly.closed_loop import build_closed_loop
from safl.models.robots.planar import make_planar_arm_plant
from safl.models.scenarios.io import load_scenario
from safl.models.scenarios.schema import default_simulator_config
from safl.systems.closed_loop import connect_task_space_controller
from safl.systems.control.config import AflConfig, ProjectionConfig
from safl.systems.control.factory import make_task_space_controller
from safl.systems.tasks.kinematics import SingularConfigurationError
from safl.systems.tasks.trajectories import CircleTrajectory

# ------------------------------------------------------------------ the second test plant
L1, L2 = 0.40, 0.32  # link lengths [m]; the task point sits at L2 along link2's x axis
M1, M2 = 1.3, 0.45  # [kg]
DAMP = (0.35, 0.05)  # [N m s / rad]
G_Y = 9.81

TEST_URDF = f"""<?xml version="1.0"?>
<robot name="other_arm">
  <link name="world"/>
  <link name="a1">
    <inertial><origin xyz="{L1 / 2} 0 0"/><mass value="{M1}"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="{M1 * L1**2 / 12}" iyz="0" izz="{M1 * L1**2 / 12}"/></inertial>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="world"/><child link="a1"/><origin xyz="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="100" velocity="100"/><dynamics damping="{DAMP[0]}"/>
  </joint>
  <link name="a2">
    <inertial><origin xyz="{L2 / 2} 0 0"/><mass value="{M2}"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="{M2 * L2**2 / 12}" iyz="0" izz="{M2 * L2**2 / 12}"/></inertial>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="a1"/><child link="a2"/><origin xyz="{L1} 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="100" velocity="100"/><dynamics damping="{DAMP[1]}"/>
  </joint>
  <transmission type="SimpleTransmission" name="t1">
    <actuator name="m1"/><joint name="shoulder"/><mechanicalReduction>1</mechanicalReduction></transmission>
  <transmission type="SimpleTransmission" name="t2">
    <actuator name="m2"/><joint name="elbow"/><mechanicalReduction>1</mechanicalReduction></transmission>
</robot>
"""
P_EP = (L2, 0.0, 0.0)
TASK_AXES = (0, 1)


def add_test_arm(plant):
    (inst,) = Parser(plant).AddModelsFromString(TEST_URDF, "urdf")
    plant.mutable_gravity_field().set_gravity_vector([0.0, -G_Y, 0.0])
    return inst


def make_test_plant(time_step=0.0):
    plant = MultibodyPlant(time_step)
    inst = add_test_arm(plant)
    plant.Finalize()
    joints = [plant.GetJointByName("shoulder", inst), plant.GetJointByName("elbow", inst)]
    return plant, joints, plant.GetFrameByName("a2", inst)


def fk(q):
    return np.array([L1 * np.cos(q[0]) + L2 * np.cos(q[0] + q[1]), L1 * np.sin(q[0]) + L2 * np.sin(q[0] + q[1])])


def jac49(q):
    q1, q2 = q
    return np.array(
        [
            [-L1 * np.sin(q1) - L2 * np.sin(q1 + q2), -L2 * np.sin(q1 + q2)],
            [L1 * np.cos(q1) + L2 * np.cos(q1 + q2), L2 * np.cos(q1 + q2)],
        ]
    )


def ik(x):
    """Elbow-up (q2 > 0) inverse kinematics of the test arm."""
    c2 = (x @ x - L1**2 - L2**2) / (2 * L1 * L2)
    q2 = np.arccos(np.clip(c2, -1, 1))
    q1 = np.arctan2(x[1], x[0]) - np.arctan2(L2 * np.sin(q2), L1 + L2 * np.cos(q2))
    return np.array([q1, q2])


def make_controller(plant, joints, frame, **kw):
    kw.setdefault("p_EP", P_EP)
    kw.setdefault("task_axes", TASK_AXES)
    return make_task_space_controller(plant, joints, frame, **kw)


# ------------------------------------------------------------------ fixed-state oracle
def random_estimates(rng, ctrl):
    comp = ctrl.compensator
    w = rng.uniform(-3.0, 3.0, comp.num_w)
    p = rng.uniform(-1.0, 1.0, comp.b)
    d = rng.uniform(0.3, 2.0, comp.b)
    return np.concatenate([w, p, d])


def fixed_context(ctrl, rng, theta=None, time=0.37):
    q = np.array([0.3, 1.1]) + rng.uniform(-0.2, 0.2, 2)
    v = rng.normal(scale=0.5, size=2)
    x_d = fk(q) + rng.uniform(-0.03, 0.03, 2)
    desired = np.concatenate([x_d, rng.normal(scale=0.05, size=2), rng.normal(scale=0.02, size=2)])
    ctx = ctrl.CreateDefaultContext()
    ctx.SetTime(time)
    ctrl.get_input_port_estimated_state().FixValue(ctx, np.concatenate([q, v]))
    ctrl.get_input_port_desired_trajectory().FixValue(ctx, desired)
    if theta is not None:
        ctx.SetContinuousState(theta)
    return ctx, q, v, desired


def oracle_control(cfg, q, v, desired, theta, fuzzy_oracle, bounds=None, taylor_sign=-1.0):
    """tau (15) and the state derivative (16)-(18) computed here from analytic J and the
    brute-force network; with ``bounds`` the projection formula is applied.
    ``taylor_sign=+1`` flips the sign of the dphi terms of (16) (a negative control)."""
    n = 2
    x_d, xdot_d, xddot_d = desired[:2], desired[2:4], desired[4:]
    J = jac49(q)
    x = fk(q)
    e = x_d - x  # (7)
    r = np.linalg.solve(J, xdot_d + np.asarray(cfg.alpha) * e) - v  # (9)
    chi = np.concatenate([x, J @ v, x_d, xdot_d, xddot_d])
    rules = cfg.rules_per_input
    a, b = 5 * int(np.prod(rules)), 5 * sum(rules)
    w = theta[: a * n].reshape(a, n)
    p = theta[a * n : a * n + b]
    D = theta[a * n + b :]
    phi, Dp, DD = fuzzy_oracle.network(rules, p, D, chi)
    tau = J.T @ e + np.asarray(cfg.K_r) * r + w.T @ phi  # (15)
    nr = np.linalg.norm(r)
    w_dot = cfg.Gamma_w * (
        np.outer(phi, r) + taylor_sign * (np.outer(DD @ D, r) + np.outer(Dp @ p, r)) - cfg.k_w * nr * w
    )  # (16)
    D_dot = cfg.Gamma_delta * (DD.T @ (w @ r) - cfg.k_delta * nr * D)  # (17)
    p_dot = cfg.Gamma_p * (Dp.T @ (w @ r) - cfg.k_p * nr * p)  # (18)
    dot = np.concatenate([w_dot.reshape(-1), p_dot, D_dot])
    if bounds is not None:
        lo, hi, eps = bounds
        scale = np.where(dot > 0, np.clip((hi - theta) / eps, 0, 1), np.clip((theta - lo) / eps, 0, 1))
        dot = dot * scale
    return tau, dot, e, r, x


def test_torque_and_derivative_match_oracle_on_second_plant(rng, fuzzy_oracle):
    plant, joints, frame = make_test_plant()
    cfg = AflConfig(
        K_r=[7.0, 3.0],
        alpha=[5.0, 9.0],
        Gamma_w=0.8,
        Gamma_delta=0.05,
        Gamma_p=0.1,
        k_w=0.01,
        k_delta=0.3,
        k_p=0.2,
        rules_per_input=[3, 2],
    )
    ctrl = make_controller(plant, joints, frame, config=cfg, seed=5)
    assert ctrl.num_estimates == 30 * 2 + 2 * 25
    derivs = ctrl.AllocateTimeDerivatives()
    for _ in range(5):
        theta = random_estimates(rng, ctrl)
        ctx, q, v, desired = fixed_context(ctrl, rng, theta)
        tau, dot, e, r, x = oracle_control(cfg, q, v, desired, theta, fuzzy_oracle)
        np.testing.assert_allclose(ctrl.get_output_port_actuation().Eval(ctx), tau, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(ctrl.get_output_port_task_error().Eval(ctx), e, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(ctrl.get_output_port_r().Eval(ctx), r, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(ctrl.get_output_port_task_position().Eval(ctx), x, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(ctrl.get_output_port_estimates().Eval(ctx), theta, rtol=0, atol=0)
        np.testing.assert_allclose(
            ctrl.get_output_port_squared_norms().Eval(ctx), [e @ e, tau @ tau], rtol=1e-10, atol=1e-12
        )
        assert ctrl.get_output_port_sigma_min().Eval(ctx)[0] == pytest.approx(
            np.linalg.svd(jac49(q), compute_uv=False)[-1], rel=1e-10
        )
        ctrl.CalcTimeDerivatives(ctx, derivs)
        np.testing.assert_allclose(derivs.CopyToVector(), dot, rtol=1e-9, atol=1e-11)
        # negative control: flipping the sign of the dphi terms of (16) is detected
        _, dot_bad, *_ = oracle_control(cfg, q, v, desired, theta, fuzzy_oracle, taylor_sign=+1.0)
        assert not np.allclose(dot_bad, derivs.CopyToVector(), rtol=1e-9, atol=1e-11)


def test_derivative_matches_projected_oracle_in_boundary_layer(rng, fuzzy_oracle):
    plant, joints, frame = make_test_plant()
    cfg = AflConfig(
        projection=ProjectionConfig(
            w_max=3.0, w_layer=1.0, p_max=1.2, p_layer=0.4, delta_min=0.2, delta_max=2.2, delta_layer=0.3
        ),
        w0_range=[-1.0, 1.0],
        p0_range=[-0.5, 0.5],
        delta0_range=[0.5, 1.0],
    )
    ctrl = make_controller(plant, joints, frame, config=cfg)
    bnd = ctrl.estimate_bounds()
    derivs = ctrl.AllocateTimeDerivatives()
    theta = rng.uniform(bnd.lower, bnd.upper)  # many entries in the layers
    assert (~bnd.in_inner_set(theta)).sum() > 30
    ctx, q, v, desired = fixed_context(ctrl, rng, theta)
    _, dot, *_ = oracle_control(cfg, q, v, desired, theta, fuzzy_oracle, (bnd.lower, bnd.upper, bnd.layer))
    ctrl.CalcTimeDerivatives(ctx, derivs)
    np.testing.assert_allclose(derivs.CopyToVector(), dot, rtol=1e-9, atol=1e-11)
    _, unprojected, *_ = oracle_control(cfg, q, v, desired, theta, fuzzy_oracle)
    assert not np.allclose(derivs.CopyToVector(), unprojected, rtol=1e-6, atol=1e-9)  # negative control


def test_pd_controller_matches_oracle_and_has_no_state(rng):
    plant, joints, frame = make_test_plant()
    cfg = AflConfig(K_r=[4.0, 2.5], alpha=[3.0, 6.0])
    ctrl = make_controller(plant, joints, frame, controller="pd", config=cfg)
    assert ctrl.num_estimates == 0
    ctx, q, v, desired = fixed_context(ctrl, rng)
    J = jac49(q)
    e = desired[:2] - fk(q)
    r = np.linalg.solve(J, desired[2:4] + np.asarray(cfg.alpha) * e) - v
    np.testing.assert_allclose(
        ctrl.get_output_port_actuation().Eval(ctx), J.T @ e + np.asarray(cfg.K_r) * r, rtol=1e-10, atol=1e-12
    )
    derivs = ctrl.AllocateTimeDerivatives()
    ctrl.CalcTimeDerivatives(ctx, derivs)  # no continuous state: must be a no-op, not an error
    assert derivs.size() == 0


def test_control_math_runs_once_per_evaluation(rng):
    plant, joints, frame = make_test_plant()
    ctrl = make_controller(plant, joints, frame)
    calls = []  # every path through the controller math starts with one plant measurement
    orig = ctrl.kinematics.measure  # (or, on the one-call float path, with one kernel call)
    ctrl.kinematics.measure = lambda *a: (calls.append(1), orig(*a))[1]
    if ctrl._plan is not None:
        kernel = ctrl._plan.kernel
        ctrl._plan = dataclasses.replace(ctrl._plan, kernel=lambda *a: (calls.append(1), kernel(*a))[1])
    ctx, *_ = fixed_context(ctrl, rng, random_estimates(rng, ctrl))
    derivs = ctrl.AllocateTimeDerivatives()
    ctrl.get_output_port_actuation().Eval(ctx)
    ctrl.get_output_port_task_error().Eval(ctx)
    ctrl.CalcTimeDerivatives(ctx, derivs)
    ctrl.get_output_port_squared_norms().Eval(ctx)
    assert len(calls) == 1
    ctx.SetContinuousState(random_estimates(rng, ctrl))  # a state change invalidates the cache
    ctrl.CalcTimeDerivatives(ctx, derivs)
    assert len(calls) == 2


def test_controller_never_reads_dynamics():
    """The kinematics layer is the only plant access; it reads positions, Jacobians only."""
    import inspect

    from safl.systems.control import compensators, controller, laws
    from safl.systems.tasks import kinematics

    for mod in (controller, laws, compensators, kinematics):
        src = inspect.getsource(mod)
        for forbidden in ("CalcMassMatrix", "CalcBiasTerm", "CalcGravityGeneralizedForces", "damping"):
            assert forbidden not in src, (mod.__name__, forbidden)


# ------------------------------------------------------------------ closed loops on the test plant
def run_test_arm(time_step, duration, scheme, controller="afl", x_offset=(0.02, -0.015)):
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=time_step)
    inst = add_test_arm(plant)
    plant.Finalize()
    joints = [plant.GetJointByName("shoulder", inst), plant.GetJointByName("elbow", inst)]
    frame = plant.GetFrameByName("a2", inst)
    ctrl = builder.AddSystem(make_controller(plant, joints, frame, controller=controller, seed=1))
    traj = builder.AddSystem(CircleTrajectory(center=[0.30, 0.30], radius=0.05, rate=0.5))
    connect_task_space_controller(builder, plant, ctrl, traj.get_output_port_desired_trajectory(), joints)
    elog = LogVectorOutput(ctrl.get_output_port_task_error(), builder)
    diagram = builder.Build()
    sim = Simulator(diagram)
    cfg = default_simulator_config()
    cfg.integration_scheme = scheme
    ApplySimulatorConfig(cfg, sim)
    ctx = sim.get_mutable_context()
    pc = plant.GetMyMutableContextFromRoot(ctx)
    q0 = ik(np.array([0.35, 0.30]) + np.asarray(x_offset))  # x_d(0) = (0.35, 0.30)
    plant.SetPositions(pc, q0)
    sim.AdvanceTo(duration)
    log = elog.FindLog(ctx)
    return log.sample_times(), np.linalg.norm(log.data(), axis=0)


def test_short_closed_loop_tracking_error_decreases_on_second_plant():
    t, en = run_test_arm(0.0, 4.0, "radau3")
    e0 = en[0]
    assert e0 == pytest.approx(np.hypot(0.02, 0.015), rel=1e-6)
    late = en[t >= 3.0]
    assert late.max() < 0.1 * e0
    # decreases: the error envelope over consecutive seconds shrinks
    peaks = [en[(t >= k) & (t < k + 1)].max() for k in range(4)]
    assert all(b < a for a, b in zip(peaks, peaks[1:]))


def test_discrete_plant_diagram_runs_and_tracks():
    """Plant with time_step = 1e-3 (controller state still continuous)."""
    t, en = run_test_arm(1e-3, 3.0, "runge_kutta3")
    assert np.all(np.isfinite(en))
    assert t[-1] == pytest.approx(3.0, abs=1e-9)
    assert en[t >= 2.0].max() < 0.1 * en[0]


def test_discrete_paper_scenario_matches_continuous():
    s = load_scenario("known-jacobian")
    s.duration_s = 3.0
    cont = simulate(s)
    s.robot.time_step = 1e-3
    s.simulator.integration_scheme = "runge_kutta3"
    disc = simulate(s)
    # the 1 ms zero-order-hold plant follows the continuous closed loop closely
    e_d_on_c = np.stack([np.interp(cont.t, disc.t, disc.e[:, k]) for k in range(2)], axis=1)
    dev = np.abs(e_d_on_c - cont.e).max()
    assert dev < 0.05 * np.abs(cont.e).max()
    assert np.linalg.norm(disc.e, axis=1).max() < 5e-3
    assert disc.int_e2 == pytest.approx(cont.int_e2, rel=0.05)


# ------------------------------------------------------------------ negative control of the adaptation
FIXED_RK3 = dict(integration_scheme="runge_kutta3", max_step_size=1e-3, use_error_control=False, accuracy=1e-3)


def _paper(duration, **gains):
    s = load_scenario("known-jacobian")
    s.duration_s = duration
    s.gains = dc.replace(s.gains, **gains)
    return s


def test_afl_without_adaptation_reproduces_pd():
    """Gamma_w = Gamma_p = Gamma_delta = 0 and w_hat(0) = 0: AFL == PD (same fixed steps)."""
    afl = _paper(3.0, Gamma_w=0.0, Gamma_p=0.0, Gamma_delta=0.0, w0_zero=True)
    afl.simulator = SimulatorConfig(**FIXED_RK3)
    pd = _paper(3.0)
    pd.controller = "pd"
    pd.simulator = SimulatorConfig(**FIXED_RK3)
    ra, rp = simulate(afl), simulate(pd)
    np.testing.assert_array_equal(ra.t, rp.t)
    np.testing.assert_allclose(ra.tau, rp.tau, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ra.e, rp.e, rtol=0, atol=1e-14)
    assert ra.int_e2 == pytest.approx(rp.int_e2, rel=1e-12)
    np.testing.assert_array_equal(ra.estimates[-1], ra.estimates[0])  # nothing adapted
    # converse with the same integrator: the paper gains change tau
    adapt = _paper(3.0)
    adapt.simulator = SimulatorConfig(**FIXED_RK3)
    rad = simulate(adapt)
    np.testing.assert_array_equal(rad.t, rp.t)
    assert np.abs(rad.tau - rp.tau).max() > 1e-2


def test_afl_with_paper_gains_beats_pd_after_transient():
    res = {c: simulate(dc.replace(_paper(20.0), controller=c)) for c in ("afl", "pd")}
    peak = {c: np.linalg.norm(r.e[r.t >= 10.0], axis=1).max() for c, r in res.items()}
    assert peak["afl"] < 0.5 * peak["pd"]
    assert res["afl"].int_e2 < res["pd"].int_e2


# ------------------------------------------------------------------ singularities
@pytest.mark.parametrize("q2", [0.005, -0.003, 0.0], ids=["near", "near-neg", "exact"])
def test_singular_configuration_raises_naming_time_and_q(q2):
    """sigma_min(J) below min_sigma_J (near-singular elbow, and exactly det J = 0)."""
    plant, joints, frame = make_test_plant()
    for c in ("afl", "pd"):
        ctrl = make_controller(plant, joints, frame, controller=c)
        assert np.linalg.svd(jac49([0.4, q2]), compute_uv=False)[-1] < AflConfig().min_sigma_J
        ctx = ctrl.CreateDefaultContext()
        ctx.SetTime(2.5)
        ctrl.get_input_port_estimated_state().FixValue(ctx, [0.4, q2, 0.0, 0.0])
        ctrl.get_input_port_desired_trajectory().FixValue(ctx, np.concatenate([fk([0.4, q2]), np.zeros(4)]))
        with pytest.raises(SingularConfigurationError, match=r"min_sigma_J.*t = 2\.5 s.*q = \[ *0\.4"):
            ctrl.get_output_port_actuation().Eval(ctx)
        # away from the singularity it does not raise (negative control)
        ctrl.get_input_port_estimated_state().FixValue(ctx, [0.4, 0.3, 0.0, 0.0])
        assert np.all(np.isfinite(ctrl.get_output_port_actuation().Eval(ctx)))


def test_unreachable_target_stops_simulation_at_singularity():
    s = load_scenario("known-jacobian")
    s.trajectory.kind = "circle"
    s.trajectory.center = [0.97, 0.0]  # beyond the 0.55 m reach of joint 2: the arm stretches
    s.trajectory.radius = 1e-3
    s.trajectory.rate = 0.0
    s.duration_s = 5.0
    with pytest.raises(SimulationDivergedError, match=r"sigma_min\(J\).*min_sigma_J.*at t = [0-9.]+ s, q = "):
        simulate(s)


# ------------------------------------------------------------------ bad configurations
BAD_CONFIGS = [
    (dict(K_r=[1.0, 2.0, 3.0]), "K_r"),
    (dict(K_r=[50.0]), "K_r"),
    (dict(alpha=[8.0]), "alpha"),
    (dict(K_r=[0.0, 20.0]), "K_r"),
    (dict(K_r=[50.0, -1.0]), "K_r"),
    (dict(alpha=[-8.0, 7.6]), "alpha"),
    (dict(alpha=[8.0, np.nan]), "alpha"),
    (dict(min_sigma_J=0.0), "min_sigma_J"),
    (dict(rules_per_input=[1, 3]), "rules_per_input"),
    (dict(rules_per_input=[3, 3, 3]), "rules_per_input"),
    (dict(rules_per_input=[2.5, 3]), "rules_per_input"),
    (dict(projection=ProjectionConfig(delta_min=0.0)), "delta_min"),
    (dict(projection=ProjectionConfig(delta_min=-0.1)), "delta_min"),
    (dict(Gamma_w=-1.0), "Gamma_w"),
    (dict(Gamma_p=-0.07), "Gamma_p"),
    (dict(Gamma_delta=-0.02), "Gamma_delta"),
    (dict(k_w=-0.002), "k_w"),
    (dict(k_delta=-1.0), "k_delta"),
    (dict(k_p=-0.5), "k_p"),
    (dict(w0_range=[-200.0, 1.0]), "w0_range"),
    (dict(w0_range=[1.0, -1.0]), "w0_range"),
    (dict(p0_range=[-1.0, 10.0]), "p0_range"),
    (dict(delta0_range=[0.0, 1.0]), "delta0_range"),
    (dict(delta0_range=[0.5, 20.0]), "delta0_range"),
    (dict(input_scaling=[1.0, 1.0]), "input_scaling"),
    (dict(input_scaling=[1.0, 1.0, 0.0, 1.0, 1.0]), "input_scaling"),
]


@pytest.mark.parametrize("bad, field", BAD_CONFIGS, ids=[f"{f}-{i}" for i, (_, f) in enumerate(BAD_CONFIGS)])
def test_bad_config_raises_before_simulating(bad, field):
    plant, joints, frame = make_test_plant()
    with pytest.raises(ValueError, match=field):
        make_controller(plant, joints, frame, config=dc.replace(AflConfig(), **bad))
    # also through the scenario path, before any simulation step
    s = load_scenario("known-jacobian")
    s.gains = dc.replace(s.gains, **bad)
    with pytest.raises(ValueError, match=field):
        build_closed_loop(s)


@pytest.mark.parametrize(
    "bad, field", [(dict(K_r=[1.0]), "K_r"), (dict(alpha=[1.0, 2.0, 3.0]), "alpha"), (dict(K_r=[0.0, 1.0]), "K_r")]
)
def test_bad_pd_gains_raise(bad, field):
    plant, joints, frame = make_test_plant()
    with pytest.raises(ValueError, match=field):
        make_controller(plant, joints, frame, controller="pd", config=dc.replace(AflConfig(), **bad))


def test_default_config_builds(rng):
    """Positive control of the bad-config tests: valid configs build, with the sizes they imply
    (rules [3, 3]: a = 5 * 9 rules x 2 joints, b = 5 * 6 centres and widths), and a valid
    input scaling is used, not dropped."""
    plant, joints, frame = make_test_plant()
    afl = make_controller(plant, joints, frame, controller="afl")
    assert afl.num_estimates == 45 * 2 + 2 * 30 and afl.get_output_port_actuation().size() == 2
    pd = make_controller(plant, joints, frame, controller="pd")
    assert pd.num_estimates == 0 and pd.get_output_port_actuation().size() == 2
    scale = [1.0, 2.0, 1.0, 10.0, 100.0]
    scaled = make_controller(plant, joints, frame, config=AflConfig(input_scaling=scale))
    np.testing.assert_array_equal(scaled.compensator.network.input_scaling, scale)
    theta = random_estimates(rng, afl)
    seed = int(rng.integers(1 << 30))
    tau = [
        c.get_output_port_actuation().Eval(fixed_context(c, np.random.default_rng(seed), theta)[0]).copy()
        for c in (afl, scaled)
    ]
    assert np.max(np.abs(tau[0] - tau[1])) > 1e-6  # same state and estimates, other MF inputs


def test_frame_or_joint_from_another_plant_rejected():
    plant, joints, frame = make_test_plant()
    other, other_joints, other_frame = make_test_plant()
    with pytest.raises(ValueError, match="frame_E.*not in this plant"):
        make_controller(plant, joints, other_frame)
    with pytest.raises(ValueError, match="joint.*not in this plant"):
        make_controller(plant, [joints[0], other_joints[1]], frame)
    with pytest.raises(ValueError, match="task_axes"):
        make_controller(plant, joints, frame, task_axes=(0, 0))
    with pytest.raises(ValueError, match="finalized"):
        unfinalized = MultibodyPlant(0.0)
        add_test_arm(unfinalized)
        make_task_space_controller(unfinalized, joints, frame)


def test_non_square_task_jacobian_rejected_for_known_law():
    plant, arm = make_planar_arm_plant("3dof")
    for c in ("afl", "pd"):
        with pytest.raises(ValueError, match="square"):
            make_task_space_controller(
                plant,
                arm.joints,
                arm.end_effector_frame,
                task_axes=arm.task_axes,
                law="known",
                controller=c,
                config=AflConfig(K_r=[1.0, 1.0, 1.0]),
            )


def test_unknown_names_list_valid_ones():
    plant, joints, frame = make_test_plant()
    with pytest.raises(ValueError, match=r"controller: expected one of \[.*'afl'.*'pd'.*\], got 'fuzzy'"):
        make_controller(plant, joints, frame, controller="fuzzy")
    with pytest.raises(ValueError, match=r"law: expected one of \[.*'known'.*\], got 'magic'"):
        make_controller(plant, joints, frame, law="magic")
    with pytest.raises(ValueError, match="seed"):
        make_controller(plant, joints, frame, seed=-1)
