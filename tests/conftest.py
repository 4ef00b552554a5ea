"""Shared fixtures of the core test suite.

- ``rng``: the only source of randomness in the tests (seeded, one per test).
- ``fuzzy_oracle``: a brute-force, loop-over-rules re-implementation of the grouped
  fuzzy network, written from the index layout documented in ``systems/control/fuzzy.py`` (not
  from its vectorized code). It is the independent oracle for ``phi``, the dense
  Jacobians and ``afl_terms``.
- ``planar_arm``: analytic planar-arm formulas (forward kinematics, eq. (49) Jacobian,
  uniform-rod mass matrix, gravity), the oracle for the plant models and controllers.
"""

import itertools
from types import SimpleNamespace

import numpy as np
import pytest

TEST_SEED = 20261213


@pytest.fixture
def rng():
    """Seeded generator; every test that draws random numbers takes it from here."""
    return np.random.default_rng(TEST_SEED)


# --------------------------------------------------------------------------- fuzzy oracle
def oracle_mf(u):
    """1-D MF of (67): 1 - 3u^2 + 2|u|^3 on |u| <= 1, else 0 (scalar)."""
    au = abs(u)
    return 1.0 - 3.0 * u * u + 2.0 * au**3 if au <= 1.0 else 0.0


def oracle_dmf(u):
    au = abs(u)
    return 6.0 * u * (au - 1.0) if au <= 1.0 else 0.0


def oracle_param_index(rules, s, i, j):
    """Documented layout of p / Delta: s * sum(Lambda) + sum(Lambda[:i]) + j."""
    return s * sum(rules) + sum(rules[:i]) + j


def oracle_rule_index(rules, s, js):
    """Documented layout of phi / rows of w: s * prod(Lambda) + C-order ravel of (j_1..j_m)."""
    flat = 0
    for j, L in zip(js, rules):
        flat = flat * L + j
    return s * int(np.prod(rules)) + flat


def oracle_network(rules, p, delta, chi, scaling=None):
    """Brute force over every rule: returns phi (a,), dphi/dp (a, b), dphi/dDelta (a, b)."""
    rules = list(rules)
    m = len(rules)
    S = 5
    a, b = S * int(np.prod(rules)), S * sum(rules)
    scale = np.ones(S) if scaling is None else np.asarray(scaling, float)
    phi = np.zeros(a)
    Dp = np.zeros((a, b))
    DD = np.zeros((a, b))
    for s in range(S):
        for js in itertools.product(*[range(L) for L in rules]):
            k = oracle_rule_index(rules, s, js)
            idx = [oracle_param_index(rules, s, i, js[i]) for i in range(m)]
            xs = [scale[s] * chi[s * m + i] for i in range(m)]
            us = [p[idx[i]] - delta[idx[i]] * xs[i] for i in range(m)]  # (68)
            mus = [oracle_mf(u) for u in us]
            phi[k] = float(np.prod(mus))  # (69)
            for i in range(m):
                others = np.prod([mus[l] for l in range(m) if l != i])
                d = oracle_dmf(us[i]) * others
                Dp[k, idx[i]] += d
                DD[k, idx[i]] += -xs[i] * d
    return phi, Dp, DD


@pytest.fixture
def fuzzy_oracle():
    return SimpleNamespace(
        mf=oracle_mf,
        dmf=oracle_dmf,
        network=oracle_network,
        param_index=oracle_param_index,
        rule_index=oracle_rule_index,
    )


# --------------------------------------------------------------------------- planar arm
def arm_abs_angles(q):
    return np.cumsum(np.asarray(q, float))


def arm_fk(q, lengths, base=(0.0, 0.0)):
    """Tip position of a planar chain, absolute angles theta_k = q_1 + ... + q_k."""
    th = arm_abs_angles(q)
    L = np.asarray(lengths, float)
    return np.asarray(base, float) + np.array([np.sum(L * np.cos(th)), np.sum(L * np.sin(th))])


def arm_jacobian(q, lengths):
    """d(tip)/dq; for two links this is eq. (49)."""
    th = arm_abs_angles(q)
    L = np.asarray(lengths, float)
    n = len(L)
    J = np.zeros((2, n))
    for i in range(n):
        J[0, i] = -np.sum(L[i:] * np.sin(th[i:]))
        J[1, i] = np.sum(L[i:] * np.cos(th[i:]))
    return J


def arm_jacobian_eq49(q, lengths):
    """Eq. (49) literally (two links)."""
    l1, l2 = lengths
    q1, q2 = q
    return np.array(
        [
            [-l1 * np.sin(q1) - l2 * np.sin(q1 + q2), -l2 * np.sin(q1 + q2)],
            [l1 * np.cos(q1) + l2 * np.cos(q1 + q2), l2 * np.cos(q1 + q2)],
        ]
    )


def arm_com_jacobian(q, lengths, k):
    """Jacobian (2 x n) of the centre of mass of link k (uniform rod: at L_k / 2)."""
    th = arm_abs_angles(q)
    L = np.asarray(lengths, float)
    n = len(L)
    J = np.zeros((2, n))
    for i in range(k + 1):
        for l in range(i, k + 1):
            arm = L[l] if l < k else 0.5 * L[k]
            J[0, i] += -arm * np.sin(th[l])
            J[1, i] += arm * np.cos(th[l])
    return J


def arm_mass_matrix(q, lengths, masses, reflected=0.0):
    """M(q) of a planar chain of uniform rods (I = m L^2 / 12 about the COM) plus reflected
    rotor inertia on the diagonal."""
    n = len(lengths)
    M = reflected * np.eye(n)
    for k in range(n):
        Jc = arm_com_jacobian(q, lengths, k)
        Jw = np.array([1.0 if i <= k else 0.0 for i in range(n)])
        Ik = masses[k] * lengths[k] ** 2 / 12.0
        M += masses[k] * Jc.T @ Jc + Ik * np.outer(Jw, Jw)
    return M


def arm_mass_matrix_2link(q, lengths, masses, reflected=0.0):
    """Textbook closed form for two uniform rods (a second, formula-level oracle)."""
    l1, l2 = lengths
    m1, m2 = masses
    c1, c2 = l1 / 2, l2 / 2
    I1, I2 = m1 * l1**2 / 12, m2 * l2**2 / 12
    cq2 = np.cos(q[1])
    M11 = m1 * c1**2 + I1 + m2 * (l1**2 + c2**2 + 2 * l1 * c2 * cq2) + I2 + reflected
    M12 = m2 * (c2**2 + l1 * c2 * cq2) + I2
    M22 = m2 * c2**2 + I2 + reflected
    return np.array([[M11, M12], [M12, M22]])


def arm_coriolis_2link(q, v, lengths, masses):
    """C(q, qdot) qdot of two uniform rods."""
    l1, l2 = lengths
    h = masses[1] * l1 * (l2 / 2) * np.sin(q[1])
    return np.array([-h * (2 * v[0] * v[1] + v[1] ** 2), h * v[0] ** 2])


def arm_gravity(q, lengths, masses, g):
    """G(q) = dV/dq with V = g sum m_k y_ck (paper convention M qdd + C qd + G + F qd = tau)."""
    n = len(lengths)
    G = np.zeros(n)
    for k in range(n):
        G += g * masses[k] * arm_com_jacobian(q, lengths, k)[1]
    return G


@pytest.fixture
def planar_arm():
    return SimpleNamespace(
        fk=arm_fk,
        jacobian=arm_jacobian,
        jacobian_eq49=arm_jacobian_eq49,
        com_jacobian=arm_com_jacobian,
        mass_matrix=arm_mass_matrix,
        mass_matrix_2link=arm_mass_matrix_2link,
        coriolis_2link=arm_coriolis_2link,
        gravity=arm_gravity,
    )


@pytest.fixture(autouse=True)
def _registry_as_found():
    """Every test leaves the robot registry as it found it: a test that loads an own arm
    registers it, and a later test in the same worker expects the built-in list only."""
    from safl.models.robots.registry import robot_names, unregister_robot

    before = set(robot_names())
    yield
    for name in set(robot_names()) - before:
        unregister_robot(name)
