"""The full controllers' torque against hand-written oracles at fixed states.

- Uncertain Jacobian (Section V): ``tau = J_hat^T e + K_r r + w_hat^T phi_hat`` (42) with
  ``r = J_hat^{-1}(xdot_d + alpha e) - qdot`` (37), ``J_hat`` the planar Jacobian with the
  estimated link lengths in place of the true ones.
- Redundant arm (Appendix A): ``tau = J^T e + K_r r + w_hat^T phi_hat`` (58) with ``J^+`` (54),
  ``r`` (56) and the joint-limit subtask (60)-(62).

The fuzzy term is re-implemented here by a loop over the rules of (13)/(69)-(70); its MF
(67)-(68) is the cubic whose coefficients are solved from the conditions the paper states
(``L(-1) = 0, L(0) = 1, L'(-1) = L'(0) = 0`` and the mirror conditions on ``R``), not copied
from ``safl.systems.control.fuzzy``. The parameter layout is the one documented in that module's
docstring: ``p, Delta`` indexed ``s * sum(Lambda) + sum(Lambda[:i]) + j`` and ``phi`` /
rows of ``w`` indexed ``s * prod(Lambda) + ravel((j_1..j_m))`` (C order), ``w`` stored
row-major, the state ``[vec(w_hat), p_hat, Delta_hat, (Phi_hat_J)]``.

The controller side is its ``actuation`` output port evaluated on a context at the state.
Each oracle also runs with one piece of the law broken (the true ``J`` for ``J_hat``, no
subtask, no fuzzy term, ...); the controller must differ from every broken oracle by far more
than the tolerance, so the comparison detects each of those faults.
"""

import functools
import itertools

import numpy as np
import pytest
from safl.models.assembly.closed_loop import build_closed_loop
from safl.models.scenarios.io import load_scenario

RTOL, ATOL = 1e-10, 1e-10  # round-off of a ~100 N m torque
NUM_STATES = 4
# the 2-DOF arm: link 1 (0.35 m) is welded, its tip is the base of the two free links
BASE_2DOF, LENGTHS_2DOF = np.array([0.35, 0.0]), np.array([0.30, 0.25])
LENGTHS_3DOF = np.array([0.35, 0.30, 0.25])
URDF_LIMIT_3DOF = np.array([1.5708, 2.618, 2.618])  # planar_3dof.urdf <limit> [rad], symmetric


def _cubic(u0, u1, y0, y1):
    """Coefficients (a, b, c, d) of a u^3 + b u^2 + c u + d with y(u0) = y0, y(u1) = y1 and
    zero slope at both ends: the left and right pieces of (67)."""
    A = np.array(
        [[u0**3, u0**2, u0, 1.0], [u1**3, u1**2, u1, 1.0], [3 * u0**2, 2 * u0, 1.0, 0.0], [3 * u1**2, 2 * u1, 1.0, 0.0]]
    )
    return np.linalg.solve(A, [y0, y1, 0.0, 0.0])


L_PIECE, R_PIECE = _cubic(-1.0, 0.0, 0.0, 1.0), _cubic(0.0, 1.0, 1.0, 0.0)


def mf_67(u):
    """(67)-(68) on ``u_j = -1, u_{j+1} = 0, u_{j+2} = 1``."""
    if -1.0 <= u <= 0.0:
        return float(np.polyval(L_PIECE, u))
    if 0.0 < u <= 1.0:
        return float(np.polyval(R_PIECE, u))
    return 0.0


def fuzzy_term(theta, chi, rules, n, scaling=None):
    """``(w_hat^T phi_hat, phi_hat)`` of (13)/(70) by a loop over every rule of every signal."""
    m, S = len(rules), 5
    per_group, params = int(np.prod(rules)), int(np.sum(rules))
    a, b = S * per_group, S * params
    w = np.asarray(theta[: a * n]).reshape(a, n)
    p, d = theta[a * n : a * n + b], theta[a * n + b : a * n + 2 * b]
    scale = np.ones(S) if not scaling else np.asarray(scaling, float)
    phi = np.zeros(a)
    for s in range(S):
        for flat, js in enumerate(itertools.product(*[range(k) for k in rules])):  # C order
            mu = 1.0
            for i, j in enumerate(js):
                k = s * params + sum(rules[:i]) + j
                mu *= mf_67(p[k] - d[k] * scale[s] * chi[s * m + i])  # (68), product inference (69)
            phi[s * per_group + flat] = mu
    return w.T @ phi, phi


def chain_fk_jacobian(q, lengths, base=(0.0, 0.0)):
    """Tip position and Jacobian of a planar chain (absolute angles q_1 + ... + q_k)."""
    th = np.cumsum(q)
    x = np.asarray(base, float) + np.array([lengths @ np.cos(th), lengths @ np.sin(th)])
    J = np.array(
        [
            [-np.sum(lengths[j:] * np.sin(th[j:])) for j in range(len(q))],
            [np.sum(lengths[j:] * np.cos(th[j:])) for j in range(len(q))],
        ]
    )
    return x, J


def uncertain_oracle(sc, q, v, desired, theta, broken=None):
    """tau of (42) from (37) and J_hat(q, Phi_hat_J); ``broken`` names one deliberate fault."""
    g = sc.gains
    x_d, xdot_d, xddot_d = desired[:2], desired[2:4], desired[4:]
    x, J = chain_fk_jacobian(q, LENGTHS_2DOF, BASE_2DOF)  # measured x, xdot (Section V allows it)
    _, J_hat = chain_fk_jacobian(q, theta[-2:])  # J_hat: the link lengths replaced by Phi_hat_J
    if broken == "true J for J_hat":
        J_hat = J
    e = x_d - x  # (7)
    r = np.linalg.solve(J_hat, xdot_d + np.asarray(g.alpha) * e) - v  # (37)
    u, _ = fuzzy_term(theta, np.concatenate([x, J @ v, x_d, xdot_d, xddot_d]), g.rules_per_input, 2, g.input_scaling)
    if broken == "no fuzzy term":
        u = 0 * u
    if broken == "x_d for x in chi":
        u, _ = fuzzy_term(
            theta, np.concatenate([x_d, J @ v, x_d, xdot_d, xddot_d]), g.rules_per_input, 2, g.input_scaling
        )
    return J_hat.T @ e + np.asarray(g.K_r) * r + u  # (42)


def redundant_oracle(sc, q, v, desired, theta, broken=None):
    """tau of (58) with J^+ (54), r (56), the joint-limit subtask (60)-(62)."""
    g, sub = sc.gains, sc.law.subtask
    x_d, xdot_d, xddot_d = desired[:2], desired[2:4], desired[4:]
    x, J = chain_fk_jacobian(q, LENGTHS_3DOF)
    J_pinv = J.T @ np.linalg.inv(J @ J.T)  # (54)
    if broken == "J^T for J^+":
        J_pinv = J.T
    N = np.eye(3) - J_pinv @ J
    lo, hi = -URDF_LIMIT_3DOF, URDF_LIMIT_3DOF
    psi = np.mean(4 * (q - lo) * (hi - q) / (hi - lo) ** 2)  # 1 at the range centres, 0 on a limit
    grad_psi = 4 * (hi + lo - 2 * q) / (hi - lo) ** 2 / 3
    y_s = np.exp(-sub.c_s * psi)  # (61)
    J_s = -sub.c_s * y_s * grad_psi  # (62): d y_s / d q
    g_sub = -sub.k_s * (J_s @ N) * y_s  # (60): [J_s N]^T y_s
    if broken == "no subtask":
        g_sub = 0 * g_sub
    if broken == "subtask sign flipped":
        g_sub = -g_sub
    e = x_d - x
    r = J_pinv @ (xdot_d + np.asarray(g.alpha) * e) + N @ g_sub - v  # (56)
    u, _ = fuzzy_term(theta, np.concatenate([x, J @ v, x_d, xdot_d, xddot_d]), g.rules_per_input, 3, g.input_scaling)
    if broken == "no fuzzy term":
        u = 0 * u
    K = np.asarray(g.K_r, dtype=float)
    if K.size == 9:  # a full K_r, row by row: the product written out
        K_r_r = np.array([sum(K[3 * i + j] * r[j] for j in range(3)) for i in range(3)])
        if broken == "diagonal of K_r only":
            K_r_r = np.array([K[4 * i] * r[i] for i in range(3)])
    else:
        K_r_r = K * r
    return J.T @ e + K_r_r + u  # (58)


CASES = {
    "uncertain-jacobian": (uncertain_oracle, ["true J for J_hat", "no fuzzy term", "x_d for x in chi"]),
    "redundant": (redundant_oracle, ["J^T for J^+", "no subtask", "subtask sign flipped", "no fuzzy term"]),
    # K_r a full symmetric positive definite matrix (systems/control/feedback_gain.py), row by row
    "redundant full K_r": (redundant_oracle, ["diagonal of K_r only", "no fuzzy term"]),
}
#: the full K_r of the "full K_r" case [N m s/rad]: symmetric, eigenvalues 1.56-11.9, strong coupling
FULL_K_R = [9.0, 4.0, -2.0, 4.0, 6.0, 1.5, -2.0, 1.5, 5.0]


@functools.lru_cache(maxsize=None)
def _evaluated(name):
    """(scenario, [(q, v, desired, theta, tau)]) at NUM_STATES seeded states near x_d(0), ``tau``
    read from the controller's ``actuation`` port."""
    sc = load_scenario(name.removesuffix(" full K_r"))
    if name.endswith(" full K_r"):
        sc.gains.K_r = list(FULL_K_R)
    ctrl = build_closed_loop(sc).controller
    rng = np.random.default_rng(20261213)
    n = len(sc.robot.q0)
    num_w = 5 * int(np.prod(sc.gains.rules_per_input)) * n
    out = []
    for _ in range(NUM_STATES):
        ctx = ctrl.CreateDefaultContext()
        q = np.asarray(sc.robot.q0) + rng.uniform(-0.3, 0.3, n)
        v = rng.normal(scale=0.5, size=n)
        desired = np.concatenate([[0.65, 0.25] + rng.normal(scale=0.02, size=2), rng.normal(scale=0.05, size=4)])
        theta = ctx.get_continuous_state_vector().CopyToVector()
        theta[:num_w] = rng.uniform(-20.0, 20.0, num_w)  # inside the +-100 box: a fuzzy term of N m size
        if sc.law == "uncertain":
            theta[-2:] = rng.uniform(0.2, 0.6, 2)  # Phi_hat_J away from the true (0.30, 0.25) m
        ctrl.get_input_port_estimated_state().FixValue(ctx, np.concatenate([q, v]))
        ctrl.get_input_port_desired_trajectory().FixValue(ctx, desired)
        ctx.SetContinuousState(theta)
        out.append((q, v, desired, theta, ctrl.get_output_port_actuation().Eval(ctx).copy()))
    return sc, out


@pytest.mark.parametrize("name", list(CASES))
def test_controller_torque_matches_oracle(name):
    sc, states = _evaluated(name)
    oracle, _ = CASES[name]
    for q, v, desired, theta, tau in states:
        np.testing.assert_allclose(tau, oracle(sc, q, v, desired, theta), rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize("name, broken", [(n, b) for n, (_, faults) in CASES.items() for b in faults])
def test_oracle_comparison_detects_a_broken_law(name, broken):
    """Negative controls: the controller differs from each deliberately broken law by far
    more than the tolerance of the comparison above (10^4 times it)."""
    sc, states = _evaluated(name)
    oracle, _ = CASES[name]
    for q, v, desired, theta, tau in states:
        wrong = oracle(sc, q, v, desired, theta, broken=broken)
        assert np.max(np.abs(tau - wrong)) > 1e4 * (ATOL + RTOL * np.max(np.abs(wrong))), (broken, tau, wrong)
