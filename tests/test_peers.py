"""The peers of systems/control/peers.py and the regressor of systems/control/regressor.py,
each against an independent computation (Drake's inverse and forward dynamics, finite
differences of Drake's mass matrix), each with a negative control that must fail."""

from __future__ import annotations

import dataclasses as dc
import functools
from pathlib import Path

import numpy as np
import pytest
from pydrake.multibody.tree import MultibodyForces
from safl.models.assembly.controller_side import build_controller_side
from safl.models.scenarios.io import load_scenario
from safl.systems.control.peers import OperationalSpaceController, SlotineLiController
from safl.systems.control.regressor import ArmRegressor


@functools.lru_cache(maxsize=None)
def side(scenario: str, controller: str):
    s = load_scenario(scenario)
    s = dc.replace(s, controller=controller)
    return build_controller_side(s)


def random_state(plant, rng, scale=0.8):
    nv = plant.num_velocities()
    q = plant.GetPositions(plant.CreateDefaultContext()) + rng.uniform(-0.3, 0.3, nv)
    return q, rng.uniform(-scale, scale, nv)


def inverse_dynamics(plant, q, v, a):
    """Drake's ``M a + C v + g + D v`` (force elements: gravity, damping)."""
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q)
    plant.SetVelocities(ctx, v)
    f = MultibodyForces(plant)
    plant.CalcForceElementsContribution(ctx, f)
    return plant.CalcInverseDynamics(ctx, a, f)


def christoffel_C(plant, q, v, h=1e-6):
    """``C(q, v)`` of the Christoffel symbols from central differences of Drake's ``M(q)``."""
    ctx = plant.CreateDefaultContext()
    n = len(q)
    dM = []
    for k in range(n):
        dq = np.zeros(n)
        dq[k] = h
        plant.SetPositions(ctx, q + dq)
        Mp = plant.CalcMassMatrix(ctx)
        plant.SetPositions(ctx, q - dq)
        Mm = plant.CalcMassMatrix(ctx)
        dM.append((Mp - Mm) / (2 * h))
    dM = np.array(dM)  # dM[k, i, j] = dM_ij / dq_k
    C = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            C[i, j] = sum(0.5 * (dM[k, i, j] + dM[j, i, k] - dM[i, j, k]) * v[k] for k in range(n))
    return C, np.einsum("kij,k->ij", dM, v)  # C and Mdot


@pytest.mark.parametrize("scenario", ["ur5-known-jacobian", "panda-pose"])
def test_regressor_reproduces_drake_inverse_dynamics(scenario, rng):
    plant = side(scenario, "osc").plant
    reg = ArmRegressor(plant)
    theta = reg.nominal_parameters()
    q, v = random_state(plant, rng)
    a = rng.uniform(-1, 1, len(v))
    tau = inverse_dynamics(plant, q, v, a)
    np.testing.assert_allclose(reg.slotine_li(q, v, v, a) @ theta, tau, rtol=0, atol=1e-10 * (1 + np.abs(tau).max()))
    # negative control: the rotor-inertia columns dropped
    nl = reg.num_link_parameters
    wrong = reg.slotine_li(q, v, v, a)[:, :nl] @ theta[:nl]
    assert np.max(np.abs(wrong - tau)) > 1e-4


@pytest.mark.parametrize("scenario", ["ur5-known-jacobian", "panda-pose"])
def test_polarization_gives_the_christoffel_coriolis_term(scenario, rng):
    """``Y_SL(q, q̇, q̇_r, q̈_r) θ = M q̈_r + C(q, q̇) q̇_r + g + D q̇`` with the Christoffel ``C``
    (finite differences of Drake's M); ``Ṁ − 2C`` skew; the one-call regressor fails both."""
    plant = side(scenario, "osc").plant
    reg = ArmRegressor(plant)
    theta = reg.nominal_parameters()
    q, v = random_state(plant, rng)
    w, a = rng.uniform(-1, 1, len(v)), rng.uniform(-1, 1, len(v))
    C, Mdot = christoffel_C(plant, q, v)
    zero = np.zeros(len(v))
    base = inverse_dynamics(plant, q, zero, a)  # M a + g
    D = theta[-len(v) :]
    expected = base + C @ w + D * v
    got = reg.slotine_li(q, v, w, a) @ theta
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-6 * (1 + np.abs(expected).max()))
    naive = reg.naive(q, w, a, v) @ theta
    assert np.max(np.abs(naive - expected)) > 1e-3  # negative control: C(q, q̇_r) q̇_r
    # skew symmetry: w^T (Mdot - 2 C) w = 0 with C w read from the regressor
    Cw = got - base - D * v
    assert abs(w @ Mdot @ w - 2 * w @ Cw) < 1e-6 * (1 + abs(w @ Mdot @ w))
    Cw_naive = naive - base - D * v
    assert abs(w @ Mdot @ w - 2 * w @ Cw_naive) > 1e-3


def forward_acceleration(plant, q, v, tau):
    """``q̈`` of the nominal plant under actuation ``tau`` (Drake's forward dynamics)."""
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q)
    plant.SetVelocities(ctx, v)
    plant.get_actuation_input_port().FixValue(ctx, tau)
    return plant.EvalTimeDerivatives(ctx).CopyToVector()[plant.num_positions() :]


def desired_near(ctrl, state, rng):
    """A desired vector near the measured task point (a unit quaternion for a pose)."""
    kin = ctrl.kinematics
    meas = kin.measure(state)
    k = kin.desired_size - 2 * ctrl.num_task
    x_d = np.array(meas.x, float)
    x_d[:3] += rng.uniform(-0.01, 0.01, 3)
    if k == 7:
        x_d[3:] += rng.uniform(-0.02, 0.02, 4)
        x_d[3:] /= np.linalg.norm(x_d[3:])
    return np.concatenate([x_d, rng.uniform(-0.1, 0.1, 2 * ctrl.num_task)])


@pytest.mark.parametrize("scenario", ["ur5-known-jacobian", "panda-pose"])
def test_osc_task_inertia_and_closed_loop_acceleration(scenario, rng):
    """Λ against Drake's forward dynamics (columns ``J M⁻¹ Jᵀ e_k`` from accelerations, not
    from ``CalcMassMatrix``); the OSC torque gives ``ẍ = ẍ_d + K_p e + K_d ė`` on the exact
    model; negative controls: ``Λ = (J M Jᵀ)⁻¹`` and the sign of ``J̇ q̇`` flipped."""
    cs = side(scenario, "osc")
    ctrl, plant = cs.controller, cs.plant
    assert isinstance(ctrl, OperationalSpaceController)
    q, v = random_state(plant, rng, 0.3)
    state = np.concatenate([q, v])
    meas, *_ = ctrl.measure(state, desired_near(ctrl, state, rng))
    J = np.asarray(meas.J)
    zero = np.zeros(len(v))
    a0 = forward_acceleration(plant, q, zero, zero)
    JMJ = np.column_stack([J @ (forward_acceleration(plant, q, zero, J.T[:, k]) - a0) for k in range(J.shape[0])])
    M, _, _ = ctrl.dynamics(state)
    Lam = ctrl.task_inertia(M, J)
    np.testing.assert_allclose(Lam @ JMJ, np.eye(J.shape[0]), atol=1e-8)
    assert np.max(np.abs(np.linalg.inv(J @ M @ J.T) @ JMJ - np.eye(J.shape[0]))) > 1e-2  # negative control
    # closed loop: xdd = J qdd + Jdot qdot equals the reference
    desired = desired_near(ctrl, state, rng)
    sol = ctrl.torque(state, desired)
    meas, x_d, xdot_d, xddot_d = ctrl.measure(state, desired)
    qdd = forward_acceleration(plant, q, v, sol.tau)
    Jdv = ctrl.bias_acceleration(state)
    xdd = np.asarray(meas.J) @ qdd + Jdv
    ref = xddot_d + ctrl.kp * (x_d - meas.x) + ctrl.kd * (xdot_d - meas.xdot)
    np.testing.assert_allclose(xdd, ref, atol=1e-7 * (1 + np.abs(ref).max()))
    J = np.asarray(meas.J)
    flipped = J @ forward_acceleration(plant, q, v, sol.tau + 2 * J.T @ ctrl.task_inertia(M, J) @ Jdv) + Jdv
    assert np.max(np.abs(flipped - ref)) > 1e-4  # negative control: + J̇ q̇ in place of − J̇ q̇


@pytest.mark.parametrize("scenario", ["ur5-known-jacobian", "panda-pose"])
def test_slotine_li_error_dynamics_on_the_exact_model(scenario, rng):
    """With ``θ̂`` = the model's parameters the Slotine–Li torque gives ``M ṡ + C s + K_D s = 0``
    (``ṡ = q̈ − q̈_r``, ``q̈`` of Drake's forward dynamics, ``C`` by finite differences); the
    naive regressor (negative control) does not."""
    cs = side(scenario, "slotine-li")
    ctrl, plant = cs.controller, cs.plant
    assert isinstance(ctrl, SlotineLiController)
    q, v = random_state(plant, rng, 0.3)
    state = np.concatenate([q, v])
    desired = desired_near(ctrl, state, rng)
    theta = ctrl.initial_estimates()
    sol = ctrl.torque(state, desired, theta)
    qr = ctrl.reference_velocity(q, desired)
    h = 1e-6
    rate = ctrl.desired_rate(desired)

    def shifted(sign):
        d = desired + sign * h * rate
        if ctrl.kinematics.desired_size == 19:
            d[3:7] /= np.linalg.norm(d[3:7])
        return ctrl.reference_velocity(q + sign * h * v, d)

    qddr = (shifted(1) - shifted(-1)) / (2 * h)
    s = v - qr
    C, _ = christoffel_C(plant, q, v)
    M, _, _ = ctrl.dynamics(state)
    sdot = forward_acceleration(plant, q, v, sol.tau) - qddr
    residual = M @ sdot + C @ s + ctrl.K_D * s
    np.testing.assert_allclose(residual, 0, atol=1e-5 * (1 + np.abs(sol.tau).max()))
    Y_naive = ctrl.regressor.naive(q, qr, qddr, v)
    tau_naive = Y_naive @ theta - ctrl.K_D * s
    sdot_n = forward_acceleration(plant, q, v, tau_naive) - qddr
    assert np.max(np.abs(M @ sdot_n + C @ s + ctrl.K_D * s)) > 1e-3  # negative control


def test_damped_inverse_of_the_peers(rng):
    """``inverse`` with ``dls_epsilon > 0``: ``Jᵀ (J Jᵀ + λ² I)⁻¹`` against the SVD form
    ``σ / (σ² + λ²)``; the injected bug ``λ² → λ`` is caught."""
    cs = side("ur5-known-jacobian", "osc")
    ctrl = cs.controller
    ctrl.dls = (0.5, 0.1)  # sigma < epsilon everywhere here: damped
    q, v = random_state(cs.plant, rng, 0.1)
    meas, *_ = ctrl.measure(np.concatenate([q, v]), desired_near(ctrl, np.concatenate([q, v]), rng))
    J = np.asarray(meas.J)
    Jinv, s, lam2 = ctrl.inverse(J, 0.0, q)
    assert lam2 > 0
    U, S, Vt = np.linalg.svd(J, full_matrices=False)
    expected = Vt.T @ np.diag(S / (S**2 + lam2)) @ U.T
    np.testing.assert_allclose(Jinv, expected, atol=1e-10)
    bug = Vt.T @ np.diag(S / (S**2 + np.sqrt(lam2))) @ U.T  # lambda^2 -> lambda
    assert np.max(np.abs(bug - Jinv)) > 1e-3
    ctrl.dls = (0.0, 0.0)


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["ur5-known-jacobian", "panda-pose"])
@pytest.mark.parametrize("controller", ["osc", "osc-matched", "computed-torque", "slotine-li", "diffik-idc"])
def test_exact_model_tracking_after_10s(scenario, controller):
    """Opt-in: with the exact model and no disturbance, <= 0.1 mm and <= 1 mrad after 10 s."""
    from safl.analysis.runs.metrics import compute_metrics
    from safl.analysis.runs.simulation import simulate

    s = dc.replace(load_scenario(scenario), controller=controller, duration_s=12.0)
    m = compute_metrics(simulate(s))
    assert m["max_e_norm_after_10s"] <= 1e-4
    if s.robot.task == "pose":
        assert m["max_orientation_error_after_10s_rad"] <= 1e-3


def test_link_mass_scale_on_a_spatial_arm_reaches_the_plant_only():
    """``faults.link_mass_scale`` on an arm loaded as shipped: the simulated plant's masses are
    scaled in the context (``needs_write``), the controller's nominal plant keeps its own; a
    context without the write (the negative control) holds the nominal masses."""
    from safl.models.assembly.closed_loop import build_closed_loop

    s = dc.replace(load_scenario("ur5-known-jacobian"), controller="osc")
    s.faults = dc.replace(s.faults, link_mass_scale=1.2)
    loop = build_closed_loop(s)
    assert loop.faults.needs_write and loop.controller_plant is not loop.plant
    ctx = loop.diagram.CreateDefaultContext()
    pc = loop.plant.GetMyContextFromRoot(ctx)
    bodies = [loop.plant.get_body(b) for b in loop.plant.GetBodyIndices(loop.arm.model_instance)]
    heavy = [b for b in bodies if b.default_mass() > 0.1]
    before = np.array([b.get_mass(pc) for b in heavy])
    np.testing.assert_allclose(before, [b.default_mass() for b in heavy])  # negative control: not yet scaled
    loop.faults.write(ctx, loop.plant, s.faults)
    np.testing.assert_allclose([b.get_mass(pc) for b in heavy], 1.2 * before, rtol=1e-12)
    nominal = loop.controller_plant
    nb = [nominal.GetBodyByName(b.name()) for b in heavy]
    np.testing.assert_allclose([b.default_mass() for b in nb], before, rtol=1e-12)


@pytest.mark.parametrize("scenario", ["ur5-known-jacobian", "panda-pose"])
def test_diffik_idc_desired_hand_pose_and_gains(scenario, rng):
    """The DiffIK's desired ``X_WE`` at the measured task pose is the measured ``X_WE`` (the task
    point moved back by ``p_EP``); without the shift (negative control) it is not; the IDC gains
    are the stated ones."""
    from pydrake.common.value import AbstractValue  # noqa: F401
    from safl.systems.control.peers import IDC_KI, DiffIkIdcController

    cs = side(scenario, "diffik-idc")
    ctrl, plant = cs.controller, cs.plant
    assert isinstance(ctrl, DiffIkIdcController)
    a = float(np.mean(ctrl.alpha))
    assert (ctrl.kp, ctrl.kd, ctrl.ki) == (a * a, 2 * a, IDC_KI)
    q, v = random_state(plant, rng, 0.1)
    state = np.concatenate([q, v])
    kin = ctrl.kinematics
    meas = kin.measure(state)
    desired = np.concatenate([np.asarray(meas.x, float), np.zeros(2 * ctrl.num_task)])
    hand = next(s for s in ctrl.GetSystems() if s.get_name() == "desired_hand_pose")
    ctx = hand.CreateDefaultContext()
    hand.GetInputPort("estimated_state").FixValue(ctx, state)
    hand.GetInputPort("desired_trajectory").FixValue(ctx, desired)
    X = hand.get_output_port().Eval(ctx)
    pc = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(pc, state)
    X_WE = plant.CalcRelativeTransform(pc, plant.world_frame(), kin.frame_E)
    np.testing.assert_allclose(X.GetAsMatrix4(), X_WE.GetAsMatrix4(), atol=1e-9)
    p_EP = np.asarray(kin.p_EP, float).reshape(3)
    if np.linalg.norm(p_EP) > 1e-6:  # negative control: the task point taken for the frame origin
        assert np.linalg.norm(X.translation() + X_WE.rotation().matrix() @ p_EP - X_WE.translation()) > 1e-6


def test_frozen_afl_does_not_adapt():
    """``afl-frozen``'s controller (``Γ_w = Γ_Δ = Γ_p = 0``) has zero estimate rates at a random
    state; the adapting AFL (negative control) does not."""
    from safl.models.assembly.controller_side import scenario_controller

    s = load_scenario("ur5-known-jacobian")
    cs = side("ur5-known-jacobian", "afl")
    frozen = dc.replace(s, gains=dc.replace(s.gains, Gamma_w=0.0, Gamma_delta=0.0, Gamma_p=0.0))
    rates = []
    for sc in (frozen, s):
        c = scenario_controller(cs.plant, cs.arm, sc)
        ctx = c.CreateDefaultContext()
        q, v = random_state(cs.plant, np.random.default_rng(3), 0.3)
        state = np.concatenate([q, v])
        c.get_input_port_estimated_state().FixValue(ctx, state)
        c.get_input_port_desired_trajectory().FixValue(ctx, desired_near(c, state, np.random.default_rng(4)))
        rates.append(np.abs(c.EvalTimeDerivatives(ctx).CopyToVector()).max())
    assert rates[0] == 0.0 and rates[1] > 1e-6


@pytest.mark.slow
def test_impedance_lag_matches_its_prediction():
    """Opt-in: the Cartesian impedance controller (no inertial feedforward) on the exact UR5 lags by
    its quasi-static prediction ``e ≈ K⁻¹ Λ (ẍ_d − J̇ q̇ + J M⁻¹ D q̇)`` (``D q̇``: the model's joint
    damping, which it does not compensate) after 10 s (peak within 15 %); the
    prediction with the stiffness doubled (negative control) is not."""
    from safl.analysis.runs.simulation import simulate

    s = dc.replace(load_scenario("ur5-known-jacobian"), controller="impedance", duration_s=14.0)
    res = simulate(s, keep_diagram=True)
    loop = res.closed_loop
    ctrl = loop.controller
    after = res.t >= 10.0
    pred, meas_e = [], []
    for t, q, v, e in zip(res.t[after], res.q[after], res.v[after], res.e[after]):
        state = np.concatenate([q, v])
        _, _, xdd_d = loop.trajectory.evaluate(t)
        m, *_ = ctrl.measure(state, np.concatenate(loop.trajectory.evaluate(t)))
        M, Cv, g = ctrl.dynamics(state)
        J = np.asarray(m.J)
        Lam = np.linalg.inv(J @ np.linalg.solve(M, J.T))
        friction = ctrl.nominal_bias(state) - Cv - g  # the joint damping it does not compensate
        force = Lam @ (np.asarray(xdd_d) - ctrl.bias_acceleration(state) + J @ np.linalg.solve(M, friction))
        pred.append(np.linalg.solve(ctrl.K, force))
        meas_e.append(e)
    peak = np.max(np.linalg.norm(meas_e, axis=1))
    peak_pred = np.max(np.linalg.norm(pred, axis=1))
    assert abs(peak - peak_pred) <= 0.15 * peak_pred, (peak, peak_pred)
    assert abs(peak - peak_pred / 2) > 0.15 * peak_pred / 2  # negative control: K doubled


def test_peers_study_draws_summary_and_bad_input():
    """The same draws for every controller (seeded by seed and condition only); a deterministic
    peer runs once per undrawn condition; the summary's best controller and the AFL's ratio; a
    bad ``--conditions`` exits 2 with one line naming the flag, before any run."""
    import subprocess
    import sys

    from safl.analysis.studies import peers as study

    assert study.condition_faults("mass-20pct", 1) == study.condition_faults("mass-20pct", 1)
    assert study.condition_faults("mass-20pct", 1) != study.condition_faults("mass-20pct", 2)
    assert 0.8 <= study.condition_faults("mass-20pct", 0)["link_mass_scale"] <= 1.2
    todo = study._runs_needed(("afl", "osc"), ("exact", "mass-20pct"), 3)
    assert sorted(todo) == sorted(
        [("afl", c, k) for c in ("exact", "mass-20pct") for k in range(3)]
        + [("osc", "exact", 0)]
        + [("osc", "mass-20pct", k) for k in range(3)]
    )
    runs = {}
    for c, err in (("afl", 2e-3), ("osc", 1e-3)):
        for k in range(3):
            rec = {"controller": c, "condition": "exact", "seed": k, "status": "ok"}
            rec.update({f: 1.0 for f in study.FIGURES}, max_e_norm_after_10s=err * (1 + k))
            runs[study._key(c, "exact", k)] = rec
    summary = study.summarize(runs, "x", ("afl", "osc"), ("exact",), 3, 20.0)
    assert summary["wins"]["exact"]["best"] == "osc"
    # osc is deterministic in "exact": its seed-0 run (1e-3) stands for every seed; afl's mean is 4e-3
    np.testing.assert_allclose(summary["wins"]["exact"]["afl_ratio"], 4.0)
    row = summary["rows"][0]
    np.testing.assert_allclose([row["max_e_norm_after_10s"][k] for k in ("mean", "worst")], [4e-3, 6e-3])
    assert "best osc" in study.markdown(summary) and " of 3" not in study.markdown(summary)
    partial = {k: v for k, v in runs.items() if k != study._key("afl", "exact", 2)}  # a seed not run yet
    assert "| afl | exact | 2/2 of 3 |" in study.markdown(study.summarize(partial, "x", ("afl",), ("exact",), 3, 20.0))
    with pytest.raises(ValueError, match="--conditions"):
        study.parse_conditions("exact,bogus")
    p = subprocess.run(
        [
            str(Path(sys.executable).with_name("safl")),
            "study",
            "peers",
            "--conditions",
            "exact,bogus",
            "--out",
            "/tmp/x",
        ],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 2 and "--conditions" in p.stderr and len(p.stderr.strip().splitlines()) == 1


# ------------------------------------------------------------------ damped least squares where each uses it
def _svd_damped(J, lam2):
    """``Jᵀ (J Jᵀ + λ² I)⁻¹`` from the SVD: ``V diag(σ / (σ² + λ²)) Uᵀ`` (independent of the code)."""
    U, S, Vt = np.linalg.svd(J, full_matrices=False)
    return Vt.T @ np.diag(S / (S**2 + lam2)) @ U.T


def _buggy_damped(J, lam2):
    """The injected bug: ``λ² → λ`` in the damping."""
    return J.T @ np.linalg.inv(J @ J.T + np.sqrt(lam2) * np.eye(J.shape[0]))


def _dls_cases():
    """(module name, check) pairs: each check computes the user's output with the damped inverse
    and returns its largest deviation from the SVD form."""
    from pydrake.multibody.tree import MultibodyForces
    from safl.systems.control.baselines import ComputedTorqueController
    from safl.systems.control.config import AflConfig
    from safl.systems.control.factory import ControllerOptions
    from safl.systems.control.redundant import make_redundant_law
    from safl.systems.tasks.kinematics import TaskMeasurement

    rng = np.random.default_rng(11)

    def redundant():
        kin = side("panda-pose", "osc").controller.kinematics
        n, m = kin.num_joints, kin.num_task
        cfg = AflConfig(K_r=[1.0] * n, alpha=[2.0] * m, min_sigma_J=0.1, dls_epsilon=5.0, dls_lambda_max=0.3)
        law = make_redundant_law(cfg, kin, ControllerOptions())
        J = rng.normal(size=(m, n))
        J[2] = J[1] + 1e-3 * rng.normal(size=n)  # nearly singular
        v = rng.normal(size=n)
        meas = TaskMeasurement(q=np.zeros(n), v=v, x=np.zeros(m), xdot=J @ v, J=J)
        x_d, xd_d = rng.normal(size=m) * 0.01, rng.normal(size=m) * 0.1
        out = law.evaluate(meas, x_d, xd_d, np.zeros(law.num_states), 0.0)
        s = np.linalg.svd(J, compute_uv=False).min()
        lam2 = 0.3**2 * (1 - (s / 5.0) ** 2)
        expected = _svd_damped(J, lam2) @ (xd_d + 2.0 * x_d) - v  # (56) with g = 0
        return np.max(np.abs(out.r - expected))

    def computed_torque():
        cs = side("ur5-known-jacobian", "computed-torque")
        kin = cs.controller.kinematics
        ct = ComputedTorqueController(kin, [8.0] * 3, 1e-2, (5.0, 0.3))
        q, v = random_state(cs.plant, rng, 0.3)
        state = np.concatenate([q, v])
        meas = kin.measure(state)
        x_d = np.asarray(meas.x) + 0.01
        xd_d, xdd_d = rng.normal(size=3) * 0.1, rng.normal(size=3) * 0.1
        sol = ct.torque(state, x_d, xd_d, xdd_d)
        J = np.asarray(meas.J)
        s = np.linalg.svd(J, compute_uv=False).min()
        lam2 = 0.3**2 * (1 - (s / 5.0) ** 2)
        pc = cs.plant.CreateDefaultContext()
        cs.plant.SetPositionsAndVelocities(pc, state)
        Jdv = kin.task_bias_acceleration(pc)
        ref = xdd_d + 16.0 * (xd_d - np.asarray(meas.xdot)) + 64.0 * (x_d - np.asarray(meas.x))
        f = MultibodyForces(cs.plant)
        cs.plant.CalcForceElementsContribution(pc, f)
        tau = cs.plant.CalcInverseDynamics(pc, _svd_damped(J, lam2) @ (ref - Jdv), f)
        return np.max(np.abs(sol.tau - tau)) / np.max(np.abs(tau))

    def peers():
        cs = side("panda-pose", "osc")
        ctrl = cs.controller
        ctrl.dls = (5.0, 0.3)
        try:
            q, v = random_state(cs.plant, rng, 0.1)
            state = np.concatenate([q, v])
            J = np.asarray(ctrl.measure(state, desired_near(ctrl, state, rng))[0].J)
            Jinv, s, lam2 = ctrl.inverse(J, 0.0, q)
            assert lam2 == pytest.approx(0.3**2 * (1 - (s / 5.0) ** 2))
            return np.max(np.abs(Jinv - _svd_damped(J, lam2)))
        finally:
            ctrl.dls = (0.0, 0.0)

    return [
        ("safl.systems.control.redundant", redundant),
        ("safl.systems.control.baselines", computed_torque),
        ("safl.systems.control.peers", peers),
    ]


@pytest.mark.parametrize("case", range(3), ids=["redundant-law", "computed-torque", "peers"])
def test_damped_least_squares_where_each_uses_it(case, monkeypatch):
    """The redundant law's ``r``, computed torque's ``τ`` and the peers' inverse with damped least
    squares agree with the SVD form; with the bug ``λ² → λ`` injected into the module's
    ``damped_right_inverse`` (the negative control) each check fails."""
    import importlib

    module_name, check = _dls_cases()[case]
    assert check() < 1e-9
    monkeypatch.setattr(importlib.import_module(module_name), "damped_right_inverse", _buggy_damped)
    assert check() > 1e-4


def test_osc_damped_task_inertia_against_the_eigen_form(rng):
    """OSC's damped ``Λ = (J M⁻¹ Jᵀ + λ² I)⁻¹`` (its own damping, not ``damped_right_inverse``)
    equals ``V diag(1 / (w + λ²)) Vᵀ`` of the eigen-decomposition of ``J M⁻¹ Jᵀ``, with ``M⁻¹``
    from Drake's forward dynamics (columns of the response to unit torques); with ``λ² → λ`` (the
    injected bug, negative control) the two differ."""
    cs = side("panda-pose", "osc")
    ctrl, plant = cs.controller, cs.plant
    q, v = random_state(plant, rng, 0.1)
    state = np.concatenate([q, v])
    meas, *_ = ctrl.measure(state, desired_near(ctrl, state, rng))
    J = np.asarray(meas.J)
    M, _, _ = ctrl.dynamics(state)
    n = plant.num_velocities()
    a0 = forward_acceleration(plant, q, np.zeros(n), np.zeros(n))
    Minv = np.column_stack([forward_acceleration(plant, q, np.zeros(n), np.eye(n)[k]) - a0 for k in range(n)])
    w, V = np.linalg.eigh(J @ Minv @ J.T)
    lam2 = 0.04
    expected = V @ np.diag(1.0 / (w + lam2)) @ V.T
    Lam = ctrl.task_inertia(M, J, lam2)
    np.testing.assert_allclose(Lam, expected, rtol=1e-6, atol=1e-9 * np.abs(expected).max())
    bug = V @ np.diag(1.0 / (w + np.sqrt(lam2))) @ V.T
    assert np.max(np.abs(bug - Lam)) > 1e-2 * np.abs(Lam).max()


def test_per_link_mass_and_rotor_inertia_faults_reach_the_plant_only():
    """``faults.link_mass_spread`` / ``link_mass_seed`` and ``rotor_inertia_added_kgm2`` on an arm
    loaded as shipped: after the write the simulated plant's link masses are the defaults times
    factors in ``1 ± spread``, not all equal, and its mass matrix with those masses restored is
    the nominal one plus ``0.1 I`` (the added reflected inertia, against the controller's plant,
    which keeps the nominal values); before the write (negative control) both are nominal."""
    from safl.models.assembly.closed_loop import build_closed_loop
    from safl.systems.sim_to_real.faults import link_mass_factors

    s = dc.replace(load_scenario("ur5-known-jacobian"), controller="osc")
    s.faults = dc.replace(s.faults, link_mass_spread=0.2, link_mass_seed=7, rotor_inertia_added_kgm2=0.1)
    loop = build_closed_loop(s)
    assert loop.faults.needs_write
    ctx = loop.diagram.CreateDefaultContext()
    plant, nominal = loop.plant, loop.controller_plant
    pc = plant.GetMyMutableContextFromRoot(ctx)
    bodies = [plant.get_body(b) for b in plant.GetBodyIndices(loop.arm.model_instance)]
    q = plant.GetPositions(pc) + 0.2
    nc = nominal.CreateDefaultContext()
    nominal.SetPositions(nc, q)
    M_nominal = nominal.CalcMassMatrix(nc)
    plant.SetPositions(pc, q)
    np.testing.assert_allclose(plant.CalcMassMatrix(pc), M_nominal, rtol=1e-12)  # negative control: not written
    loop.faults.write(ctx, plant, s.faults)
    ratio = np.array([b.get_mass(pc) / b.default_mass() for b in bodies if b.default_mass() > 0])
    assert np.all(np.abs(ratio - 1) <= 0.2 + 1e-12) and np.ptp(ratio) > 0.05
    np.testing.assert_allclose(ratio, link_mass_factors(s.faults, len(bodies))[[b.default_mass() > 0 for b in bodies]])
    assert not np.allclose(plant.CalcMassMatrix(pc), M_nominal + 0.1 * np.eye(len(q)))  # the masses differ too
    for b in bodies:
        b.SetMass(pc, b.default_mass())
    np.testing.assert_allclose(plant.CalcMassMatrix(pc), M_nominal + 0.1 * np.eye(len(q)), rtol=1e-10, atol=1e-12)


def test_headline_from_the_summaries_and_its_command(tmp_path, capsys):
    """The headline per condition and scenario from the rows (not the stored ``wins``): the best
    controller by mean error among fully bounded rows, the AFL's ratio; a stored ``wins`` that lies
    (negative control) does not change it; ``safl study peers --headline`` prints it (JSON) and a
    missing folder exits 2 with one line."""
    import json

    from safl.analysis.studies import peers as study

    from safl.cli import main

    def row(c, cond, err, runs=3, bounded=3, orient=None):
        r = {"controller": c, "condition": cond, "runs": runs, "bounded": bounded}
        r["max_e_norm_after_10s"] = {"mean": err, "std": 0.0, "worst": err}
        r["max_orientation_error_after_10s_rad"] = None if orient is None else {"mean": orient, "std": 0, "worst": 0}
        return r

    a = {
        "scenario": "arm-a",
        "rows": [row("afl", "exact", 2e-3), row("osc", "exact", 1e-3), row("slotine-li", "exact", 1e-5, bounded=2)],
        "wins": {"exact": {"best": "slotine-li", "best_error_m": 1e-5, "afl_ratio": 200.0}},  # a lie
    }
    b = {
        "scenario": "arm-b",
        "rows": [row("afl", "friction", 1e-3, orient=2e-3), row("osc", "friction", 3e-3, orient=1e-3)],
    }
    h = study.headline([a, b])
    assert h["scenarios"] == ["arm-a", "arm-b"] and h["conditions"] == ["exact", "friction"]
    assert h["cells"]["exact"]["arm-a"]["best"] == "osc"  # slotine-li lost a run: not a candidate
    np.testing.assert_allclose(h["cells"]["exact"]["arm-a"]["afl_ratio"], 2.0)
    w = h["cells"]["friction"]["arm-b"]
    assert w["best"] == "afl" and w["best_orientation"] == "osc"
    np.testing.assert_allclose([w["afl_ratio"], w["afl_orientation_ratio"]], [1.0, 2.0])
    assert "arm-b" not in h["cells"]["exact"]
    text = study.headline_markdown(h)
    assert "| exact | osc 1 mm; AFL ×2 |  |  |" in text and "**afl** 1 mm" in text
    with pytest.raises(ValueError, match="headline"):
        study.headline([])
    # a study of arm-a run in two parts: one column; the same condition twice is refused
    a2 = {"scenario": "arm-a", "rows": [row("afl", "friction", 4e-3), row("osc", "friction", 1e-3)]}
    h2 = study.headline([a, b, a2])
    assert h2["scenarios"] == ["arm-a", "arm-b"] and h2["cells"]["friction"]["arm-a"]["best"] == "osc"
    assert study.headline_markdown(h2).splitlines()[0].count("arm-a") == 1
    with pytest.raises(ValueError, match="'exact' of 'arm-a' is in two"):
        study.headline([a, a])
    for name, s in (("a", a), ("b", b)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "summary.json").write_text(json.dumps(s))
    folders = f"{tmp_path / 'a'},{tmp_path / 'b'}"
    assert main(["study", "peers", "--headline", folders, "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == json.loads(json.dumps(h))
    assert main(["study", "peers", "--headline", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--headline" in err[0]


def test_new_conditions_draws_and_sensor_chain():
    """``mass-20pct-per-link`` draws its seed from ``(seed, condition)`` (the same for every
    controller, another per seed); ``sensor-chain`` sets the sampled sensor chain and no fault;
    the committed conditions are unchanged (the first tables' values)."""
    from safl.analysis.studies import peers as study
    from safl.models.scenarios.io import load_scenario as load

    f1 = study.condition_faults("mass-20pct-per-link", 1)
    assert f1 == study.condition_faults("mass-20pct-per-link", 1)
    assert f1["link_mass_seed"] != study.condition_faults("mass-20pct-per-link", 2)["link_mass_seed"]
    assert f1["link_mass_spread"] == 0.2 and isinstance(f1["link_mass_seed"], int)
    s = study.run_scenario(load("ur5-known-jacobian"), "osc", "sensor-chain", 0, 20.0)
    assert s.sim_to_real.period_s == 1e-3 and s.sim_to_real.delay_samples == 1 and s.sim_to_real.encoder
    assert not s.faults.any()
    s = study.run_scenario(load("ur5-known-jacobian"), "osc", "rotor-inertia", 0, 20.0)
    assert s.faults.rotor_inertia_added_kgm2 == 0.1 and s.sim_to_real.period_s == 0.0
    assert study.CONDITIONS["mass-20pct"] == ({}, {"link_mass_scale": (0.8, 1.2)})
    assert study.CONDITIONS["friction"][0] == {
        "coulomb_Nm": 1.0,
        "friction_step_time_s": 1e-3,
        "friction_step_viscous": 0.5,
    }


@pytest.mark.slow
def test_osc_against_robosuite_opspace_matrices(rng):
    """Opt-in (``pip install 'safl[peers]'``; skipped without robosuite): at a random Panda state
    our OSC's ``Λ``, null-space projector ``N`` and null-space torque ``Nᵀ M (k_n (q₀ − q) −
    2√k_n q̇)`` equal robosuite's ``opspace_matrices`` and ``nullspace_torques`` on the same
    ``M`` and ``J``; a flipped null-space damping sign (negative control) does not."""
    control_utils = pytest.importorskip("robosuite.utils.control_utils")
    cs = side("panda-pose", "osc")
    ctrl = cs.controller
    q, v = random_state(cs.plant, rng, 0.3)
    state = np.concatenate([q, v])
    desired = desired_near(ctrl, state, rng)
    meas, *_ = ctrl.measure(state, desired)
    J = np.ascontiguousarray(meas.J, dtype=float)
    M, _, _ = ctrl.dynamics(state)
    lam_full, _, _, N_rs = control_utils.opspace_matrices(M, J, J[:3].copy(), J[3:].copy())
    Lam = ctrl.task_inertia(M, J)
    np.testing.assert_allclose(Lam, lam_full, rtol=1e-6, atol=1e-9 * np.abs(Lam).max())
    Jbar = np.linalg.solve(M, J.T) @ Lam
    np.testing.assert_allclose(np.eye(len(q)) - Jbar @ J, N_rs, atol=1e-8)
    kp_null = ctrl.kp_null
    try:
        tau_on = ctrl.torque(state, desired).tau
        ctrl.kp_null = 0.0
        tau_off = ctrl.torque(state, desired).tau
    finally:
        ctrl.kp_null = kp_null
    ours = tau_on - tau_off
    theirs = control_utils.nullspace_torques(M, N_rs, ctrl.posture, q, v, kp_null)
    np.testing.assert_allclose(ours, theirs, rtol=1e-6, atol=1e-9 * np.abs(theirs).max())
    flipped = N_rs.T @ M @ (kp_null * (ctrl.posture - q) + 2.0 * np.sqrt(kp_null) * v)
    assert np.max(np.abs(ours - flipped)) > 1e-3 * np.abs(theirs).max()


@pytest.mark.slow
def test_peers_study_dask_backend_matches_local(tmp_path):
    """Opt-in: ``--backend dask`` (a 1-worker LocalCluster) runs the same runs as the local
    backend: the AFL on the planar ``known-jacobian`` for 10.5 s, seeds 0 and 1, every figure but
    the real-time factor equal; the two seeds differ (negative control: the comparison can fail)."""
    pytest.importorskip("dask.distributed")
    from safl.analysis.studies import peers as study

    base = load_scenario("known-jacobian")
    kw = dict(conditions=("exact",), seeds=2, controllers=("afl",), duration_s=10.5, workers=1)
    local = study.run_peers_study(base, tmp_path / "local", **kw)
    remote = study.run_peers_study(base, tmp_path / "dask", backend="dask", **kw)
    a = study.read_runs(tmp_path / "local" / study.RUNS_FILE)
    b = study.read_runs(tmp_path / "dask" / study.RUNS_FILE)
    assert sorted(a) == sorted(b) == ["afl|exact|0", "afl|exact|1"]
    figures = [f for f in study.FIGURES if f != "realtime_factor" and a["afl|exact|0"][f] is not None]
    for key in a:
        assert a[key]["status"] == b[key]["status"] == "ok"
        np.testing.assert_allclose([b[key][f] for f in figures], [a[key][f] for f in figures], rtol=1e-12)
    assert a["afl|exact|0"]["max_e_norm_after_10s"] != a["afl|exact|1"]["max_e_norm_after_10s"]
    assert local["rows"][0]["bounded"] == remote["rows"][0]["bounded"] == 2


def test_link_length_fault_moves_the_true_hand_only():
    """``faults.link_length_scale = 1.03``: after the write the simulated arm's hand, seen from
    its base, is 1.03 times as far as the nominal (controller's) plant's at the same ``q``
    (rotations unchanged); before the write (negative control) the two agree; the true-error
    grid of a run reads the written geometry."""
    from safl.analysis.runs.simulation import true_task_error_on_grid
    from safl.models.assembly.closed_loop import build_closed_loop

    s = dc.replace(load_scenario("ur5-known-jacobian"), controller="osc")
    s.faults = dc.replace(s.faults, link_length_scale=1.03)
    loop = build_closed_loop(s)
    assert loop.faults.needs_write
    plant, nominal = loop.plant, loop.controller_plant
    root = loop.diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(root)
    q = plant.GetPositions(pc) + 0.3
    base = plant.GetBodyByName("base_link")
    nc = nominal.CreateDefaultContext()
    nominal.SetPositions(nc, q)
    p_nom = nominal.CalcRelativeTransform(
        nc, nominal.GetBodyByName("base_link").body_frame(), nominal.GetFrameByName(loop.arm.end_effector_frame.name())
    ).translation()

    def hand(ctx):
        plant.SetPositions(ctx, q)
        return plant.CalcRelativeTransform(ctx, base.body_frame(), loop.arm.end_effector_frame).translation()

    np.testing.assert_allclose(hand(pc), p_nom, atol=1e-12)  # negative control: not written
    loop.faults.write(root, plant, s.faults)
    np.testing.assert_allclose(hand(pc), 1.03 * p_nom, rtol=1e-12, atol=1e-12)
    X = np.tile(np.concatenate([q, np.zeros(plant.num_velocities())]), (2, 1))
    t = np.array([0.0, 0.01])
    _, e_true = true_task_error_on_grid(loop, t, X, faults=s.faults)
    _, e_nom = true_task_error_on_grid(loop, t, X)
    assert np.linalg.norm(e_true[0] - e_nom[0]) > 0.01  # the 3 % of ~0.6 m moves the true hand


def test_a_study_folder_resumes_across_a_new_schema_field():
    """A ``study.json`` written before the schema gained a field (at its default) is the same
    study; another scenario name or duration (negative controls) is not."""
    from safl.analysis.studies.peers import same_study
    from safl.models.scenarios.io import dump_scenario

    text = dump_scenario(load_scenario("ur5-known-jacobian"))
    old = text.replace("  link_length_scale: 1.0\n", "")
    assert old != text
    study = {"scenario": text, "duration_s": 20.0}
    assert same_study({"scenario": old, "duration_s": 20.0}, study)
    assert not same_study({"scenario": old.replace("ur5-known", "ur5-x"), "duration_s": 20.0}, study)
    assert not same_study({"scenario": old, "duration_s": 21.0}, study)


def test_pickup_trace_and_its_plot(tmp_path):
    """A pick-up run's trace is ``|e[:3]|`` on a 20 ms grid (linear interpolation of the log, in
    mm); any other condition records none; the plot is written from traced seed-0 runs and not
    without one (negative control)."""
    from types import SimpleNamespace

    from safl.analysis.studies import peers as study

    res = SimpleNamespace(t=np.array([0.0, 0.05]), e=np.array([[0.0, 0.0, 0.0, 9.0], [3e-3, 4e-3, 0.0, 9.0]]))
    tr = study.pickup_trace(res, "payload-1kg-pickup")["trace"]
    np.testing.assert_allclose(tr["t"], [0.0, 0.02, 0.04])
    np.testing.assert_allclose(tr["e_mm"], [0.0, 2.0, 4.0])  # |(3, 4, 0)| mm = 5 mm at 0.05 s
    assert study.pickup_trace(res, "exact") == {}
    runs = {"a": {"controller": "afl", "condition": "payload-1kg-pickup", "seed": 0, "trace": tr}}
    assert study.plot_pickup(runs, tmp_path / "p.png", "x") == tmp_path / "p.png"
    assert (tmp_path / "p.png").stat().st_size > 1000
    runs["a"]["seed"] = 1
    assert study.plot_pickup(runs, tmp_path / "q.png") is None and not (tmp_path / "q.png").exists()
