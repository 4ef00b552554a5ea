"""The compiled AFL kernels (systems/fuzzy_kernels.py) against the plain numpy oracle.

The oracle is ``SelfAdjustingFuzzy.evaluate_numpy`` (FuzzyNetwork.afl_terms + (16)-(18) +
projection.project, itself tested against the brute-force network of conftest in
test_fuzzy.py), the known-Jacobian law and (15) written out here. States are random,
and deliberately placed near the MF support edges ``|u| = 1``, at the MF peak ``u = 0``,
and inside the projection boundary layers. Every comparison has a negative control.

Also here: the fast paths of the kinematics (memoised measurement), the 2 x 2 solve of the
known law, the controller's fused path (against the same controller on the numpy
backend), and the analytic robot of benchmarks/scipy_reference.py against Drake's plant.
No timings are asserted.
"""

import dataclasses as dc
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from safl.models.robot import make_planar_arm_plant
from safl.systems import fuzzy_kernels as fk
from safl.systems.compensators import SelfAdjustingFuzzy, resolve_backend
from safl.systems.config import AflConfig
from safl.systems.controller import TaskSpaceController
from safl.systems.kinematics import EndEffectorKinematics, SingularConfigurationError
from safl.systems.laws import KnownJacobianLaw, solve_2x2

pytestmark = pytest.mark.skipif(not fk.HAVE_NUMBA, reason="numba not installed: the compiled path is off")

RTOL, ATOL = 1e-12, 1e-13


def _config(rules, **kw):
    return dc.replace(AflConfig(), rules_per_input=list(rules), **kw)


def _edge_state(comp: SelfAdjustingFuzzy, rng, chi):
    """Random state with MF arguments u = p - Delta x placed at/near 0, +-1 (support edges)
    and estimates placed inside the projection's boundary layers."""
    theta = comp.initial_state(rng)
    w, p, d = comp.split(theta)
    net = comp.network
    X = net.scaled_inputs(chi)
    pc = comp.config.projection
    # u targets: exact peak, exact edges, just inside/outside the edges, random
    targets = np.array([0.0, 1.0, -1.0, 1 - 1e-9, -1 + 1e-9, 1 + 1e-9, -1 - 1e-9, 0.5, -0.3, 1e-12])
    if comp.adapt_mfs:
        xrep = np.repeat(X, net.rules_per_input, axis=1).reshape(-1)
        # some widths inside their boundary layers
        k = rng.choice(comp.b, comp.b // 3, replace=False)
        d[k[: len(k) // 2]] = pc.delta_min + rng.uniform(0, pc.delta_layer, len(k) // 2)
        d[k[len(k) // 2:]] = pc.delta_max - rng.uniform(0, pc.delta_layer, len(k) - len(k) // 2)
        u = np.resize(targets, comp.b)
        rng.shuffle(u)
        p[:] = np.clip(u + d * xrep, -pc.p_max, pc.p_max)  # p - Delta x = u
        # some centres inside their boundary layers
        kp_ = rng.choice(comp.b, 4, replace=False)
        p[kp_] = np.array([1, -1, 1, -1]) * (pc.p_max - rng.uniform(0, pc.p_layer, 4))
    kw = rng.choice(comp.num_w, comp.num_w // 4, replace=False)
    w.reshape(-1)[kw] = np.sign(rng.normal(size=len(kw))) * (pc.w_max - rng.uniform(0, pc.w_layer, len(kw)))
    return theta


CASES = [
    # (rules_per_input, n outputs, adapt_mfs, input_scaling)
    ((3, 3), 2, True, []),
    ((2, 4), 2, True, [2.0, 0.5, 1.5, 3.0, 10.0]),
    ((5, 5), 3, True, []),
    ((3, 3, 3), 3, True, []),
    ((4,), 1, True, []),
    ((3, 3), 2, False, []),
]


@pytest.mark.parametrize("rules,n,adapt,scaling", CASES)
def test_kernel_matches_numpy_oracle(rng, rules, n, adapt, scaling):
    m = len(rules)
    cfg = _config(rules, input_scaling=list(scaling))
    kw = {}
    if not adapt:
        b = 5 * sum(rules)
        kw = dict(fixed_p=rng.uniform(-1, 1, b), fixed_delta=rng.uniform(0.2, 2, b))
    fast = SelfAdjustingFuzzy(cfg, n, m, adapt_mfs=adapt, backend="numba", **kw)
    ref = SelfAdjustingFuzzy(cfg, n, m, adapt_mfs=adapt, backend="numpy", **kw)
    assert fast.backend == "numba" and ref.backend == "numpy"
    in_layer = 0
    for trial in range(25):
        chi = rng.normal(scale=0.5, size=5 * m)
        r = rng.normal(size=n) * (0.0 if trial == 0 else 1.0)  # r = 0 (no adaptation) included
        theta = _edge_state(ref, rng, chi) if trial % 2 else ref.initial_state(rng)
        in_layer += ref.in_boundary_layer(theta)
        u_f, d_f = fast.evaluate(theta, chi, r)
        u_r, d_r = ref.evaluate(theta, chi, r)
        assert u_f.shape == u_r.shape == (n,) and d_f.shape == d_r.shape == (ref.num_states,)
        np.testing.assert_allclose(u_f, u_r, rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(d_f, d_r, rtol=RTOL, atol=ATOL * max(1.0, np.max(np.abs(d_r))))
    assert in_layer > 0  # the boundary layers were exercised


def test_kernel_sees_the_edges_and_layers(rng):
    """The edge placement really hits |u| ~ 1 on both sides and the projection scales
    some components (otherwise the comparison above would not cover them)."""
    cfg = _config((3, 3))
    ref = SelfAdjustingFuzzy(cfg, 2, 2, backend="numpy")
    chi = rng.normal(scale=0.5, size=10)
    theta = _edge_state(ref, rng, chi)
    w, p, d = ref.split(theta)
    u = p - d * np.repeat(ref.network.scaled_inputs(chi), ref.network.rules_per_input, axis=1).reshape(-1)
    assert np.any(np.abs(np.abs(u) - 1) < 1e-8) and np.any(np.abs(u) < 1e-12)
    assert np.any((np.abs(u) > 1) & (np.abs(u) < 1 + 1e-8)) and np.any((np.abs(u) < 1) & (np.abs(u) > 1 - 1e-8))
    assert ref.in_boundary_layer(theta)


def test_kernel_negative_controls(rng):
    """A perturbed gain, a swapped r, or a shifted state must make the comparison fail."""
    cfg = _config((3, 3))
    ref = SelfAdjustingFuzzy(cfg, 2, 2, backend="numpy")
    fast = SelfAdjustingFuzzy(cfg, 2, 2, backend="numba")
    chi = rng.normal(scale=0.5, size=10)
    r = rng.normal(size=2)
    theta = _edge_state(ref, rng, chi)
    u_r, d_r = ref.evaluate(theta, chi, r)
    kp = fast._kernel_params
    for k in (fk.F_GAMMA_W, fk.F_GAMMA_P, fk.F_GAMMA_DELTA, fk.F_K_W):
        fp = kp.fparams.copy()
        fp[k] *= 1 + 1e-6
        _, d_bad = fk.afl_evaluate(theta, chi, r, kp.iparams, fp, kp.bounds, kp.fixed)
        with pytest.raises(AssertionError):
            np.testing.assert_allclose(d_bad, d_r, rtol=RTOL, atol=ATOL)
    _, d_bad = fast.evaluate(theta, chi, r[::-1].copy())
    with pytest.raises(AssertionError):
        np.testing.assert_allclose(d_bad, d_r, rtol=RTOL, atol=ATOL)
    theta_bad = theta.copy()
    theta_bad[ref.num_w + 3] += 1e-7  # one MF centre
    u_bad, d_bad = fast.evaluate(theta_bad, chi, r)
    with pytest.raises(AssertionError):
        np.testing.assert_allclose(np.concatenate([u_bad, d_bad]), np.concatenate([u_r, d_r]), rtol=RTOL, atol=ATOL)


def test_backend_selection():
    assert resolve_backend("auto") == "numba" and resolve_backend("numpy") == "numpy"
    with pytest.raises(ValueError, match="backend"):
        SelfAdjustingFuzzy(AflConfig(), 2, 2, backend="fortran")
    assert SelfAdjustingFuzzy(AflConfig(), 2, 2).backend == "numba"  # the default


# --------------------------------------------------------------------- known law + (15)
def _known_oracle(cfg, comp, x, xdot, J, qdot, desired, theta):
    e = desired[:2] - x  # (7)
    r = np.linalg.solve(J, desired[2:4] + np.asarray(cfg.alpha) * e) - qdot  # (9)
    chi = np.concatenate([x, xdot, desired])
    u, th_dot = comp.evaluate_numpy(theta, chi, r)
    tau = J.T @ e + np.asarray(cfg.K_r) * r + u  # (15)
    return tau, e, r, th_dot


def test_fused_known_step_matches_oracle(rng):
    cfg = AflConfig()
    comp = SelfAdjustingFuzzy(cfg, 2, 2, backend="numba")
    kp = comp._kernel_params
    for _ in range(20):
        J = rng.normal(size=(2, 2)) * 0.3
        x, xdot, qdot = rng.normal(size=2) * 0.5, rng.normal(size=2) * 0.1, rng.normal(size=2)
        desired = rng.normal(size=6) * 0.3
        chi = np.concatenate([x, xdot, desired])
        theta = _edge_state(comp, rng, chi)
        out = np.empty(fk.KNOWN_HEADER + comp.num_states)
        fk.known_afl_step(x, xdot, J, qdot, desired, np.asarray(cfg.alpha, float), np.asarray(cfg.K_r, float),
                          theta, kp.iparams, kp.fparams, kp.bounds, kp.fixed, out)
        tau, e, r, th_dot = _known_oracle(cfg, comp, x, xdot, J, qdot, desired, theta)
        cond = np.linalg.cond(J)
        np.testing.assert_allclose(out[0:2], tau, rtol=1e-11 * cond, atol=1e-12 * cond)
        np.testing.assert_allclose(out[2:4], e, rtol=0, atol=0)
        np.testing.assert_allclose(out[4:6], r, rtol=1e-11 * cond, atol=1e-12 * cond)
        assert out[6] == pytest.approx(np.linalg.svd(J, compute_uv=False)[-1], rel=1e-9)
        assert out[7] == pytest.approx(e @ e, rel=1e-14) and out[8] == pytest.approx(tau @ tau, rel=1e-10)
        assert out[9] == 1.0
        np.testing.assert_allclose(out[fk.KNOWN_HEADER:], th_dot, rtol=1e-10 * cond,
                                   atol=1e-11 * cond * max(1, np.abs(th_dot).max()))
    # negative controls: transposed J; a NaN input is flagged non-finite
    out_t = np.empty_like(out)
    fk.known_afl_step(x, xdot, J.T.copy(), qdot, desired, np.asarray(cfg.alpha, float), np.asarray(cfg.K_r, float),
                      theta, kp.iparams, kp.fparams, kp.bounds, kp.fixed, out_t)
    assert not np.allclose(out_t[4:6], r, rtol=1e-6)
    fk.known_afl_step(x, xdot, J, qdot, desired, np.asarray(cfg.alpha, float), np.asarray(cfg.K_r, float),
                      np.where(np.arange(len(theta)) == 0, np.nan, theta), kp.iparams, kp.fparams, kp.bounds,
                      kp.fixed, out_t)
    assert out_t[9] == 0.0


def test_solve_2x2(rng):
    for _ in range(50):
        J = rng.normal(size=(2, 2))
        b = rng.normal(size=2)
        np.testing.assert_allclose(solve_2x2(J, b), np.linalg.solve(J, b), rtol=1e-10 * np.linalg.cond(J),
                                   atol=1e-12 * np.linalg.cond(J))
    with pytest.raises(AssertionError):  # negative control: the transpose is a different solve
        np.testing.assert_allclose(solve_2x2(J.T, b), np.linalg.solve(J, b), rtol=1e-6)


# --------------------------------------------------------------------- kinematics memo
def test_measure_memo_is_never_stale(rng):
    plant, arm = make_planar_arm_plant("3dof")
    kin = EndEffectorKinematics(plant, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes)
    fresh = lambda s: EndEffectorKinematics(plant, arm.joints, arm.end_effector_frame, arm.p_EP,  # noqa: E731
                                            arm.task_axes).measure(s)
    states = [rng.normal(size=6) for _ in range(4)]
    sequence = [0, 0, 1, 0, 2, 2, 3, 1]
    for k in sequence:
        got, want = kin.measure(states[k]), fresh(states[k].copy())
        for f in ("q", "v", "x", "xdot", "J"):
            np.testing.assert_array_equal(getattr(got, f), getattr(want, f))
    m = kin.measure(states[1])
    assert kin.measure(states[1].copy()) is m  # memo hit on an equal state
    with pytest.raises(ValueError):  # cached arrays are read-only, so they cannot be corrupted
        m.x[0] = 1.0
    # negative control: a different state gives a different measurement
    assert not np.allclose(kin.measure(states[2]).x, m.x)


# --------------------------------------------------------------------- controller fast path
def _controller(backend, plant, arm, cfg, seed=3):
    kin = EndEffectorKinematics(plant, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes)
    return TaskSpaceController(kin, KnownJacobianLaw(cfg, 2, 2), SelfAdjustingFuzzy(cfg, 2, 2, backend=backend),
                               cfg.K_r, seed=seed)


def _outputs(ctrl, plant_state, desired, theta):
    ctx = ctrl.CreateDefaultContext()
    ctrl.get_input_port_estimated_state().FixValue(ctx, plant_state)
    ctrl.get_input_port_desired_trajectory().FixValue(ctx, desired)
    ctx.SetContinuousState(theta)
    der = ctrl.AllocateTimeDerivatives()
    ctrl.CalcTimeDerivatives(ctx, der)
    ports = ("actuation", "task_error", "r", "task_position", "squared_norms", "sigma_min")
    out = {p: ctrl.GetOutputPort(p).Eval(ctx).copy() for p in ports}
    out["derivatives"] = der.CopyToVector()
    return out


def test_controller_fused_path_matches_numpy_backend(rng):
    plant, arm = make_planar_arm_plant("2dof")
    cfg = AflConfig()
    fast, ref = _controller("auto", plant, arm, cfg), _controller("numpy", plant, arm, cfg)
    assert fast._fused is not None and ref._fused is None
    np.testing.assert_array_equal(fast.initial_estimates(), ref.initial_estimates())
    for _ in range(10):
        plant_state = np.concatenate([[0.0, np.pi / 2] + rng.normal(scale=0.3, size=2), rng.normal(size=2)])
        desired = np.concatenate([[0.65, 0.25] + rng.normal(scale=0.02, size=2), rng.normal(scale=0.01, size=4)])
        chi = np.zeros(10)
        theta = _edge_state(ref.compensator, rng, chi)
        a, b = _outputs(fast, plant_state, desired, theta), _outputs(ref, plant_state, desired, theta)
        for k in a:
            scale = max(1.0, np.abs(b[k]).max())
            np.testing.assert_allclose(a[k], b[k], rtol=1e-10, atol=1e-11 * scale, err_msg=k)
    # negative control: a different seed gives different estimates and torques
    other = _controller("auto", plant, arm, cfg, seed=4)
    a_other = _outputs(other, plant_state, desired, other.initial_estimates())["actuation"]
    a_fast = _outputs(fast, plant_state, desired, fast.initial_estimates())["actuation"]
    assert not np.allclose(a_other, a_fast, rtol=1e-6)


def test_controller_fused_path_raises_the_singularity_error():
    plant, arm = make_planar_arm_plant("2dof")
    ctrl = _controller("auto", plant, arm, AflConfig())
    ctx = ctrl.CreateDefaultContext()
    ctrl.get_input_port_estimated_state().FixValue(ctx, np.array([0.3, 0.0, 0.0, 0.0]))  # stretched: singular
    ctrl.get_input_port_desired_trajectory().FixValue(ctx, np.zeros(6))
    with pytest.raises(SingularConfigurationError, match="sigma_min"):
        ctrl.get_output_port_actuation().Eval(ctx)


def test_short_simulation_same_on_both_backends():
    """1 s of the paper scenario: the figures of merit agree between the fused kernel and
    numpy backends far inside the 1 % matched-accuracy band (round-off only)."""
    from safl.models.scenario import load_scenario
    from safl.analysis.simulation import simulate

    sc = load_scenario("known-jacobian")
    sc.duration_s = 1.0
    def factory(backend):
        return lambda plant, arm, s: _controller(backend, plant, arm, s.gains, s.seed)

    fast = simulate(sc, controller_factory=factory("auto"))
    ref = simulate(sc, controller_factory=factory("numpy"))
    assert fast.int_e2 == pytest.approx(ref.int_e2, rel=1e-7)
    assert fast.int_tau2 == pytest.approx(ref.int_tau2, rel=1e-7)
    np.testing.assert_allclose(fast.e_final, ref.e_final, rtol=1e-6, atol=1e-10)


# --------------------------------------------------------------------- the scipy reference
def _load_reference():
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "scipy_reference.py"
    spec = importlib.util.spec_from_file_location("scipy_reference", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_scipy_reference_robot_matches_drake_plant(rng):
    ref = _load_reference()
    plant, arm = make_planar_arm_plant("2dof")
    ctx = plant.CreateDefaultContext()
    kin = EndEffectorKinematics(plant, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes)
    for _ in range(10):
        q, v = rng.uniform(-np.pi, np.pi, 2), rng.normal(size=2)
        tau = rng.normal(size=2)
        plant.SetPositionsAndVelocities(ctx, np.concatenate([q, v]))
        plant.get_actuation_input_port().FixValue(ctx, tau)
        vdot = plant.EvalTimeDerivatives(ctx).CopyToVector()[2:]
        # the model file rounds the rod inertias to 10 digits (e.g. 0.002604166667)
        np.testing.assert_allclose(ref.mass_matrix(q), plant.CalcMassMatrix(ctx), rtol=1e-9, atol=1e-12)
        want = np.linalg.solve(ref.mass_matrix(q), tau - ref.bias(q, v))
        np.testing.assert_allclose(vdot, want, rtol=1e-8, atol=1e-9)
        x, J = ref.forward_kinematics(q)
        meas = kin.measure(np.concatenate([q, v]))
        np.testing.assert_allclose(x, meas.x, rtol=0, atol=1e-14)
        np.testing.assert_allclose(J, meas.J, rtol=0, atol=1e-14)
    # negative control: without the reflected rotor inertia the accelerations differ
    M_bad = ref.mass_matrix(q) - ref.ROTOR * np.eye(2)
    assert not np.allclose(np.linalg.solve(M_bad, tau - ref.bias(q, v)), vdot, rtol=1e-3)


def test_scipy_reference_rhs_uses_the_same_law(rng):
    """The reference right-hand side's estimate derivatives equal the safl controller's."""
    ref = _load_reference()
    loop = ref.ReferenceClosedLoop()
    plant, arm = make_planar_arm_plant("2dof")
    ctrl = _controller("numpy", plant, arm, AflConfig(), seed=0)
    np.testing.assert_array_equal(loop.y0[4:-2], ctrl.initial_estimates())
    t = 7.3
    y = loop.y0.copy()
    y[:4] = [0.1, 1.4, 0.05, -0.2]
    dy = loop.rhs(t, y)
    x_d, xd_d, xdd_d = ref.paper_trajectory(t)
    out = _outputs(ctrl, y[:4], np.concatenate([x_d, xd_d, xdd_d]), y[4:-2])
    np.testing.assert_allclose(dy[4:-2], out["derivatives"], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(dy[-2:], out["squared_norms"], rtol=1e-10)
    assert not np.allclose(loop.rhs(t + 1.0, y)[-2:], out["squared_norms"], rtol=1e-6)  # negative control
