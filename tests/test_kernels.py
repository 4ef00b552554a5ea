"""The compiled kernels (systems/control/kernels/) against the plain numpy oracle.

The oracle is ``SelfAdjustingFuzzy.evaluate_numpy`` (FuzzyNetwork.afl_terms + (16)-(18) +
projection.project, itself tested against the brute-force network of conftest in
test_fuzzy.py), the known-Jacobian law and (15) written out here. States are random,
and deliberately placed near the MF support edges ``|u| = 1``, at the MF peak ``u = 0``,
and inside the projection boundary layers. Every comparison has a negative control.

Also here: the fast paths of the kinematics (memoised measurement), the 2 x 2 solve of the
known law, the controller's fused path (against the same controller on the numpy
backend). The scipy reference of benchmarks/ is checked in tests/test_fidelity.py.
No timings are asserted.
"""

import dataclasses as dc

import numpy as np
import pytest
from safl.models.robots.planar import make_planar_arm_plant
from safl.systems.control.compensators import SelfAdjustingFuzzy, resolve_backend
from safl.systems.control.config import AflConfig
from safl.systems.control.controller import TaskSpaceController
from safl.systems.control.kernels import HAVE_NUMBA
from safl.systems.control.kernels.fuzzy import F_GAMMA_DELTA, F_GAMMA_P, F_GAMMA_W, F_K_W, afl_evaluate, afl_torque_step
from safl.systems.control.kernels.kinematics import chain_kinematics
from safl.systems.control.kernels.laws import known_jacobian_law, redundant_law
from safl.systems.control.laws import KnownJacobianLaw, solve_2x2, task_space_torque
from safl.systems.tasks.kinematics import EndEffectorKinematics, SingularConfigurationError

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed: the compiled path is off")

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
        d[k[len(k) // 2 :]] = pc.delta_max - rng.uniform(0, pc.delta_layer, len(k) - len(k) // 2)
        u = np.resize(targets, comp.b)
        rng.shuffle(u)
        p[:] = np.clip(u + d * xrep, -pc.p_max, pc.p_max)  # p - Delta x = u
        # some centres inside their boundary layers
        kp_ = rng.choice(comp.b, 4, replace=False)
        p[kp_] = np.array([1, -1, 1, -1]) * (pc.p_max - rng.uniform(0, pc.p_layer, 4))
    kw = rng.choice(comp.num_w, comp.num_w // 4, replace=False)
    w.reshape(-1)[kw] = np.sign(rng.normal(size=len(kw))) * (pc.w_max - rng.uniform(0, pc.w_layer, len(kw)))
    return theta


def _compiled(comp: SelfAdjustingFuzzy, theta, chi, r):
    """``(u, theta_dot)`` of the compiled AFL core with the compensator's packed constants."""
    packed = comp.kernel_params
    return afl_evaluate(theta, chi, r, packed.iparams, packed.fparams, packed.bounds, packed.fixed)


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
        u_f, d_f = _compiled(fast, theta, chi, r)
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
    packed = fast.kernel_params
    for k in (F_GAMMA_W, F_GAMMA_P, F_GAMMA_DELTA, F_K_W):
        fp = packed.fparams.copy()
        fp[k] *= 1 + 1e-6
        _, d_bad = afl_evaluate(theta, chi, r, packed.iparams, fp, packed.bounds, packed.fixed)
        with pytest.raises(AssertionError):
            np.testing.assert_allclose(d_bad, d_r, rtol=RTOL, atol=ATOL)
    _, d_bad = _compiled(fast, theta, chi, r[::-1].copy())
    with pytest.raises(AssertionError):
        np.testing.assert_allclose(d_bad, d_r, rtol=RTOL, atol=ATOL)
    theta_bad = theta.copy()
    theta_bad[ref.num_w + 3] += 1e-7  # one MF centre
    u_bad, d_bad = _compiled(fast, theta_bad, chi, r)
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


@pytest.mark.parametrize("n", [2, 3])
def test_known_jacobian_law_kernel_matches_oracle(rng, n):
    """The compiled (7), (9) (any square J) against numpy's solve and SVD."""
    alpha = rng.uniform(1, 10, n)
    out = np.empty(2 * n + 1)
    for _ in range(20):
        J = rng.normal(size=(n, n)) * 0.3
        x, qdot, desired = rng.normal(size=n), rng.normal(size=n), rng.normal(size=3 * n)
        known_jacobian_law(x, J, qdot, desired, alpha, out)
        e = desired[:n] - x
        r = np.linalg.solve(J, desired[n : 2 * n] + alpha * e) - qdot
        cond = np.linalg.cond(J)
        np.testing.assert_array_equal(out[:n], e)
        np.testing.assert_allclose(out[n : 2 * n], r, rtol=1e-11 * cond, atol=1e-12 * cond)
        assert out[2 * n] == pytest.approx(np.linalg.svd(J, compute_uv=False)[-1], rel=1e-9)
    known_jacobian_law(x, J.T.copy(), qdot, desired, alpha, out)  # negative control: J^T
    assert not np.allclose(out[n : 2 * n], r, rtol=1e-6)


@pytest.mark.parametrize("n,m", [(3, 2), (6, 3), (7, 3)])
def test_redundant_law_kernel_matches_oracle(rng, n, m):
    """The compiled (54), (56), (60)-(62) (joint-limit objective) against numpy's
    Moore-Penrose pseudoinverse and the formulas written out here, subtask on and off;
    negative control: another c_s changes r."""
    lo, hi = -rng.uniform(1, 3, n), rng.uniform(1, 3, n)
    scale = 4.0 / ((hi - lo) ** 2 * n)
    limits = np.ascontiguousarray(np.vstack([lo, hi, scale]))
    out = np.empty(m + n + 1)
    for trial in range(20):
        J = rng.normal(size=(m, n)) * 0.4
        x, q, v = rng.normal(size=m), rng.uniform(lo, hi), rng.normal(size=n)
        desired = rng.normal(size=3 * m)
        alpha, k_s, c_s = rng.uniform(1, 10, m), rng.uniform(0.5, 10), rng.uniform(0.5, 2)
        on = trial % 2
        redundant_law(x, J, q, v, desired, np.concatenate([alpha, [k_s]]), on, c_s, limits, out)
        e = desired[:m] - x
        J_pinv = np.linalg.pinv(J)
        N = np.eye(n) - J_pinv @ J
        psi = np.mean(4.0 * (q - lo) * (hi - q) / (hi - lo) ** 2)
        y_s = np.exp(-c_s * psi)
        J_s = -c_s * y_s * (4.0 * (hi + lo - 2.0 * q) / ((hi - lo) ** 2 * n))
        g = -k_s * (N @ J_s) * y_s if on else np.zeros(n)
        r = J_pinv @ (desired[m : 2 * m] + alpha * e) + N @ g - v
        cond = np.linalg.cond(J)
        np.testing.assert_array_equal(out[:m], e)
        np.testing.assert_allclose(out[m : m + n], r, rtol=1e-11 * cond, atol=1e-12 * cond * np.abs(r).max())
        assert out[m + n] == pytest.approx(np.linalg.svd(J, compute_uv=False)[-1], rel=1e-9)
    redundant_law(x, J, q, v, desired, np.concatenate([alpha, [k_s]]), 1, 2.0 * c_s, limits, out)
    g_other = -k_s * (N @ (-2 * c_s * np.exp(-2 * c_s * psi) * J_s / (-c_s * y_s))) * np.exp(-2 * c_s * psi)
    assert not np.allclose(out[m : m + n], J_pinv @ (desired[m : 2 * m] + alpha * e) + N @ g - v, rtol=1e-6)
    np.testing.assert_allclose(
        out[m : m + n], J_pinv @ (desired[m : 2 * m] + alpha * e) + N @ g_other - v, rtol=1e-9, atol=1e-12
    )


@pytest.mark.parametrize("n,m", [(2, 2), (3, 2), (3, 3), (7, 3), (6, 3)])
def test_afl_torque_step_matches_oracle(rng, n, m):
    """(15) with the AFL term and (16)-(18) in one call, any n, m, against
    ``task_space_torque`` + ``evaluate_numpy`` (numpy, the oracle)."""
    cfg = dc.replace(
        AflConfig(), K_r=list(rng.uniform(5, 50, n)), alpha=list(rng.uniform(1, 9, m)), rules_per_input=[3] * m
    )
    comp = SelfAdjustingFuzzy(cfg, n, m, backend="numba")
    packed = comp.kernel_params
    K_r = np.asarray(cfg.K_r)
    gains = comp.default_parameters()
    out = np.empty(n + 3 + comp.num_states)
    for _ in range(10):
        J_e = rng.normal(size=(m, n)) * 0.3
        x, xdot, e = rng.normal(size=m) * 0.5, rng.normal(size=m) * 0.1, rng.normal(size=m) * 0.05
        r, desired = rng.normal(size=n), rng.normal(size=3 * m) * 0.3
        chi = np.concatenate([x, xdot, desired])
        theta = _edge_state(comp, rng, chi) if n == m == 2 else comp.initial_state(rng)
        afl_torque_step(
            theta,
            x,
            xdot,
            desired,
            e,
            r,
            J_e,
            K_r,
            gains,
            packed.iparams,
            packed.fparams,
            packed.bounds,
            packed.fixed,
            out,
        )
        u, th_dot = comp.evaluate_numpy(theta, chi, r)
        tau = task_space_torque(J_e, e, K_r, r, u)
        scale = max(1.0, np.abs(th_dot).max())
        np.testing.assert_allclose(out[:n], tau, rtol=1e-11, atol=1e-12 * max(1.0, np.abs(tau).max()))
        assert out[n] == pytest.approx(e @ e, rel=1e-14) and out[n + 1] == pytest.approx(tau @ tau, rel=1e-10)
        assert out[n + 2] == 1.0
        np.testing.assert_allclose(out[n + 3 :], th_dot, rtol=1e-10, atol=1e-11 * scale)
    # negative controls: a changed gain vector changes the rates; a NaN state is flagged
    bad = out.copy()
    afl_torque_step(
        theta,
        x,
        xdot,
        desired,
        e,
        r,
        J_e,
        K_r,
        gains * np.array([1.01, 1, 1, 1, 1, 1]),
        packed.iparams,
        packed.fparams,
        packed.bounds,
        packed.fixed,
        bad,
    )
    assert not np.allclose(bad[n + 3 :], th_dot, rtol=1e-6)
    afl_torque_step(
        np.where(np.arange(len(theta)) == 0, np.nan, theta),
        x,
        xdot,
        desired,
        e,
        r,
        J_e,
        K_r,
        gains,
        packed.iparams,
        packed.fparams,
        packed.bounds,
        packed.fixed,
        bad,
    )
    assert bad[n + 2] == 0.0


def test_solve_2x2(rng):
    for _ in range(50):
        J = rng.normal(size=(2, 2))
        b = rng.normal(size=2)
        np.testing.assert_allclose(
            solve_2x2(J, b), np.linalg.solve(J, b), rtol=1e-10 * np.linalg.cond(J), atol=1e-12 * np.linalg.cond(J)
        )
    with pytest.raises(AssertionError):  # negative control: the transpose is a different solve
        np.testing.assert_allclose(solve_2x2(J.T, b), np.linalg.solve(J, b), rtol=1e-6)


# --------------------------------------------------------------------- kinematics: a pure function
def test_measure_is_a_pure_function_of_the_state(rng):
    """Interleaved states give what a fresh kinematics gives (nothing is remembered between
    calls); another thread measures with its own scratch plant context."""
    plant, arm = make_planar_arm_plant("3dof")
    kin = EndEffectorKinematics(plant, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes)

    def fresh(s):
        return EndEffectorKinematics(plant, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes).measure(s)

    states = [rng.normal(size=6) for _ in range(4)]
    sequence = [0, 0, 1, 0, 2, 2, 3, 1]
    for k in sequence:
        got, want = kin.measure(states[k]), fresh(states[k].copy())
        for f in ("q", "v", "x", "xdot", "J"):
            np.testing.assert_array_equal(getattr(got, f), getattr(want, f))
    m = kin.measure(states[1])
    with pytest.raises(ValueError):  # the arrays are read-only (a cache entry may share them)
        m.x[0] = 1.0
    import threading

    seen = []
    worker = threading.Thread(target=lambda: seen.append((kin.scratch_context(), kin.measure(states[3]).x.copy())))
    worker.start()
    worker.join()
    assert seen[0][0] is not kin.scratch_context()
    np.testing.assert_array_equal(seen[0][1], fresh(states[3]).x)
    # negative control: a different state gives a different measurement
    assert not np.allclose(kin.measure(states[2]).x, m.x)


# --------------------------------------------------------------------- compiled kinematics
@pytest.mark.parametrize("variant", ["2dof", "3dof"])
def test_chain_kinematics_matches_drake(rng, variant):
    """The compiled chain (kinematics read from the plant) against Drake's own
    CalcPointsPositions / CalcJacobianTranslationalVelocity (EndEffectorKinematics.measure)
    at random states, and a negative control with one link offset changed by 1 mm."""
    plant, arm = make_planar_arm_plant(variant)
    kin = EndEffectorKinematics(plant, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes)
    ci, cf = kin.chain_arrays()
    n, m = kin.num_joints, kin.num_task

    def compiled(state, cf=cf):
        x, xd, J, q, v = np.empty(m), np.empty(m), np.empty((m, n)), np.empty(n), np.empty(n)
        chain_kinematics(state, ci, cf, x, xd, J, q, v)
        return dict(x=x, xdot=xd, J=J, q=q, v=v)

    for _ in range(30):
        state = rng.normal(scale=2.0, size=kin.num_plant_states)
        want, got = kin.measure(state), compiled(state)
        for f in ("q", "v", "x", "xdot", "J"):
            np.testing.assert_allclose(got[f], getattr(want, f), rtol=0, atol=1e-13, err_msg=f)
    bad = cf.copy()
    bad[-3:] += 1e-3  # the last offset (to the task point) 1 mm longer
    assert not np.allclose(compiled(state, bad)["x"], kin.measure(state).x, rtol=0, atol=1e-4)


def test_chain_arrays_refuse_what_they_cannot_model():
    """Only the driven joints of the path world -> frame_E (all of them): a kinematics whose
    driven joints skip a movable path joint gets no compiled chain (the Drake path stays)."""
    plant, arm = make_planar_arm_plant("3dof")
    kin = EndEffectorKinematics(plant, arm.joints[1:], arm.end_effector_frame, arm.p_EP, arm.task_axes)
    assert kin.chain_arrays() is None
    full = EndEffectorKinematics(plant, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes)
    assert full.chain_arrays() is not None  # negative control


# --------------------------------------------------------------------- controller fast path
def _controller(backend, plant, arm, cfg, seed=3):
    kin = EndEffectorKinematics(plant, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes)
    return TaskSpaceController(
        kin, KnownJacobianLaw(cfg, 2, 2), SelfAdjustingFuzzy(cfg, 2, 2, backend=backend), cfg.K_r, seed=seed
    )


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


def _controller_chi(plant_state, desired, planar_arm):
    """``chi = [x, xdot, x_d, xdot_d, xddot_d]`` that the 2-DOF controller forms at this state
    (the locked first link, 0.35 m, puts the base of the two free links at (0.35, 0))."""
    q, v = plant_state[:2], plant_state[2:]
    x = planar_arm.fk(q, [0.30, 0.25], base=(0.35, 0.0))
    return np.concatenate([x, planar_arm.jacobian(q, [0.30, 0.25]) @ v, desired])


def _num_edge_arguments(comp, theta, chi):
    """How many MF arguments ``u = p - Delta x`` (68) lie within 1e-8 of a support edge +-1."""
    _, p, d = comp.split(theta)
    X = np.asarray(chi).reshape(5, -1)
    u = p - d * np.repeat(X, comp.network.rules_per_input, axis=1).reshape(-1)
    return int(np.sum(np.abs(np.abs(u) - 1.0) < 1e-8))


def test_controller_fused_path_matches_numpy_backend(rng, planar_arm):
    plant, arm = make_planar_arm_plant("2dof")
    cfg = AflConfig()
    fast, ref = _controller("auto", plant, arm, cfg), _controller("numpy", plant, arm, cfg)
    assert fast.compensator.kernel_params is not None and ref.compensator.kernel_params is None
    assert fast._plan is not None and ref._plan is None  # the one-call path against the numpy one
    np.testing.assert_array_equal(fast.initial_estimates(), ref.initial_estimates())
    for _ in range(10):
        plant_state = np.concatenate([[0.0, np.pi / 2] + rng.normal(scale=0.3, size=2), rng.normal(size=2)])
        desired = np.concatenate([[0.65, 0.25] + rng.normal(scale=0.02, size=2), rng.normal(scale=0.01, size=4)])
        chi = _controller_chi(plant_state, desired, planar_arm)  # the MFs are placed at the controller's chi
        theta = _edge_state(ref.compensator, rng, chi)
        # the placement is reached: MF arguments at the support edges |u| = 1 (measured 14-17 of 30)
        assert _num_edge_arguments(ref.compensator, theta, chi) >= 10
        # negative control: placed for chi = 0 (the old test), no argument is at an edge
        assert _num_edge_arguments(ref.compensator, _edge_state(ref.compensator, rng, np.zeros(10)), chi) == 0
        a, b = _outputs(fast, plant_state, desired, theta), _outputs(ref, plant_state, desired, theta)
        np.testing.assert_allclose(b["task_position"], chi[:2], rtol=0, atol=1e-12)  # the chi the controller uses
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
    from safl.analysis.runs.simulation import simulate
    from safl.models.scenarios.io import load_scenario

    sc = load_scenario("known-jacobian")
    sc.duration_s = 1.0

    def factory(backend):
        return lambda plant, arm, s: _controller(backend, plant, arm, s.gains, s.seed)

    fast = simulate(sc, controller_factory=factory("auto"))
    ref = simulate(sc, controller_factory=factory("numpy"))
    assert fast.int_e2 == pytest.approx(ref.int_e2, rel=1e-7)
    assert fast.int_tau2 == pytest.approx(ref.int_tau2, rel=1e-7)
    np.testing.assert_allclose(fast.e_final, ref.e_final, rtol=1e-6, atol=1e-10)


def test_fixed_mf_controller_one_call_path_matches_numpy():
    """The fixed-MF comparison controller (only (16), p = Delta = 1) also runs the one-call
    path; 1 s of the paper scenario agrees with its numpy backend to round-off (negative
    control: doubling Gamma_w changes the run)."""
    from safl.analysis.runs.simulation import simulate
    from safl.models.scenarios.io import load_scenario
    from safl.systems.control.baselines import paper_fixed_mf

    sc = load_scenario("known-jacobian")
    sc.duration_s = 1.0
    sc.controller = "afl-fixed"

    def factory(backend):
        def make(plant, arm, s):
            kin = EndEffectorKinematics(plant, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes)
            comp = paper_fixed_mf(s.gains, 2, 2)
            if backend == "numpy":
                comp = SelfAdjustingFuzzy(s.gains, 2, 2, adapt_mfs=False, fixed_p=1.0, fixed_delta=1.0, backend="numpy")
            c = TaskSpaceController(kin, KnownJacobianLaw(s.gains, 2, 2), comp, s.gains.K_r, seed=s.seed)
            assert (c._plan is not None) == (backend == "auto")
            return c

        return make

    fast = simulate(sc, controller_factory=factory("auto"))
    ref = simulate(sc, controller_factory=factory("numpy"))
    assert fast.int_e2 == pytest.approx(ref.int_e2, rel=1e-9)
    assert fast.int_tau2 == pytest.approx(ref.int_tau2, rel=1e-9)
    # negative control: another Gamma_w gives another run
    sc.gains.Gamma_w *= 2.0
    other = simulate(sc, controller_factory=factory("auto"))
    assert other.int_e2 != pytest.approx(fast.int_e2, rel=1e-6)
