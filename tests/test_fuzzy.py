"""The grouped self-adjusting fuzzy network (Appendix B, (67)-(70), (13)).

Oracles: closed-form values of the MF, central finite differences, and the brute-force
loop-over-rules network of ``conftest.oracle_network`` (built from the documented index
layout, not from the vectorized code).
"""

import numpy as np
import pytest
from safl.systems.control.fuzzy import NUM_SIGNALS, FuzzyNetwork, membership, membership_derivative

# Central differences of a C^1 function whose derivative is Lipschitz with constant L
# err <= L h / 2; L = 6 for the MF (|phi''| <= 6), times products of MFs (<= 1) and |chi|.
FD_STEP = 1e-6
FD_ATOL = 2e-5
FD_RTOL = 1e-6


def random_point(rng, net, edge_fraction=0.0, spread=1.0):
    """Random (p, Delta, chi). A fraction of the MF arguments u = p - Delta chi is placed
    within 1e-7..1e-4 of the support edges -1, 1 and of the centre 0 (both sides)."""
    m = net.m
    chi = rng.uniform(-spread, spread, NUM_SIGNALS * m)
    delta = rng.uniform(0.1, 2.0, net.b)
    p = rng.uniform(-1.5, 1.5, net.b)
    if edge_fraction:
        X = net.scaled_inputs(chi)
        # the chi entry that each p/Delta entry multiplies, from the documented layout
        x_of = np.concatenate([np.repeat(X[s], net.rules_per_input) for s in range(NUM_SIGNALS)])
        pick = rng.random(net.b) < edge_fraction
        targets = rng.choice([-1.0, 0.0, 1.0], net.b) + rng.choice([-1, 1], net.b) * 10 ** rng.uniform(-7, -4, net.b)
        p = np.where(pick, targets + delta * x_of, p)
    return p, delta, chi


def central_fd(f, x, h=FD_STEP):
    cols = []
    for k in range(x.size):
        xp, xm = x.copy(), x.copy()
        xp[k] += h
        xm[k] -= h
        cols.append((f(xp) - f(xm)) / (2 * h))
    return np.stack(cols, axis=-1)


# --------------------------------------------------------------------------- sizes
@pytest.mark.parametrize("rules, a, b", [([3, 3], 45, 30), ([2, 4], 40, 30), ([2, 3, 2], 60, 35), ([5], 25, 25)])
def test_network_sizes(rules, a, b, rng):
    net = FuzzyNetwork(rules)
    assert (net.a, net.b) == (a, b)  # (13): a = 5 prod Lambda, b = 5 sum Lambda
    p, d, chi = random_point(rng, net)
    assert net.phi(p, d, chi).shape == (a,)
    Dp, DD = net.jacobians(p, d, chi)
    assert Dp.shape == (a, b) and DD.shape == (a, b)
    w = rng.normal(size=(a, 3))
    assert net.output(w, p, d, chi).shape == (3,)
    t = net.afl_terms(w, p, d, chi, rng.normal(size=3))
    assert t.phi.shape == (a,) and t.dphi_theta.shape == (a,)
    assert t.dphi_p_T_v.shape == (b,) and t.dphi_delta_T_v.shape == (b,)


def test_paper_size_is_45_by_30():
    net = FuzzyNetwork([3, 3])
    assert net.a == 45 and net.b == 30


# --------------------------------------------------------------------------- the MF
def test_mf_values_continuity_and_zero_slopes():
    assert membership(0.0) == pytest.approx(1.0, abs=1e-15)
    for u in (-3.0, -1.5, -1.0, 1.0, 1.0 + 1e-12, 2.0, 1e6):
        assert membership(u) == pytest.approx(0.0, abs=1e-12)
    for knot in (-1.0, 0.0, 1.0):
        for h in (1e-4, 1e-6, 1e-8):
            # continuity: value jumps vanish with h (C^1 => O(h^2))
            assert abs(membership(knot + h) - membership(knot - h)) <= 4 * h * h + 1e-15
            # zero slope at the knots, from both sides
            assert abs(membership_derivative(knot + h)) <= 6 * h + 1e-15
            assert abs(membership_derivative(knot - h)) <= 6 * h + 1e-15
        assert membership_derivative(knot) == pytest.approx(0.0, abs=1e-15)
    # closed form inside (67)
    u = np.linspace(-0.99, 0.99, 41)
    np.testing.assert_allclose(membership(u), 1 - 3 * u**2 + 2 * np.abs(u) ** 3, rtol=0, atol=1e-15)
    # symmetric, monotone on [0, 1], within [0, 1]
    np.testing.assert_allclose(membership(u), membership(-u), rtol=0, atol=0)
    g = np.linspace(0, 1, 101)
    assert np.all(np.diff(membership(g)) <= 0)
    assert np.all((membership(np.linspace(-2, 2, 401)) >= 0) & (membership(np.linspace(-2, 2, 401)) <= 1))


def test_mf_derivative_matches_central_differences(rng):
    u = np.concatenate([rng.uniform(-1.5, 1.5, 200), [-1 + 1e-7, 1 - 1e-7, 1e-7, -1e-7, -1 - 1e-7, 1 + 1e-7]])
    fd = (membership(u + FD_STEP) - membership(u - FD_STEP)) / (2 * FD_STEP)
    np.testing.assert_allclose(membership_derivative(u), fd, rtol=FD_RTOL, atol=3 * FD_STEP)
    # negative control: the derivative with a wrong sign is caught by the same comparison
    assert not np.allclose(-membership_derivative(u), fd, rtol=FD_RTOL, atol=3 * FD_STEP)


# --------------------------------------------------------------------------- phi vs brute force
@pytest.mark.parametrize("rules", [[3, 3], [2, 4], [2, 3, 2]])
@pytest.mark.parametrize("edge_fraction", [0.0, 0.7])
def test_phi_and_jacobians_match_brute_force_oracle(rules, edge_fraction, rng, fuzzy_oracle):
    net = FuzzyNetwork(rules)
    for _ in range(5):
        p, d, chi = random_point(rng, net, edge_fraction)
        phi_o, Dp_o, DD_o = fuzzy_oracle.network(rules, p, d, chi)
        assert np.count_nonzero(phi_o) > 0  # the point exercises active rules
        np.testing.assert_allclose(net.phi(p, d, chi), phi_o, rtol=1e-12, atol=1e-14)
        Dp, DD = net.jacobians(p, d, chi)
        np.testing.assert_allclose(Dp, Dp_o, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(DD, DD_o, rtol=1e-12, atol=1e-13)


def test_oracle_negative_control_detects_a_layout_error(rng, fuzzy_oracle):
    """Swapping two MFs of one input (a layout error) is caught by the oracle comparison."""
    rules = [3, 3]
    net = FuzzyNetwork(rules)
    p, d, chi = random_point(rng, net, 0.0, spread=0.3)
    phi_o, _, _ = fuzzy_oracle.network(rules, p, d, chi)
    perm = np.arange(net.b)
    perm[[0, 1]] = perm[[1, 0]]
    assert not np.allclose(net.phi(p[perm], d[perm], chi), phi_o, rtol=1e-12, atol=1e-14)


# --------------------------------------------------------------------------- jacobians vs FD
@pytest.mark.parametrize("rules", [[3, 3], [2, 4], [2, 3, 2]])
@pytest.mark.parametrize("edge_fraction", [0.0, 0.7, 1.0])
def test_dense_jacobians_match_central_differences(rules, edge_fraction, rng):
    net = FuzzyNetwork(rules)
    for _ in range(3):
        p, d, chi = random_point(rng, net, edge_fraction)
        Dp, DD = net.jacobians(p, d, chi)
        fd_p = central_fd(lambda x: net.phi(x, d, chi), p)
        fd_d = central_fd(lambda x: net.phi(p, x, chi), d)
        np.testing.assert_allclose(Dp, fd_p, rtol=FD_RTOL, atol=FD_ATOL)
        np.testing.assert_allclose(DD, fd_d, rtol=FD_RTOL, atol=FD_ATOL)
        # negative control: mixing up the two Jacobians is caught
        if np.abs(DD - Dp).max() > 10 * FD_ATOL:
            assert not np.allclose(Dp, fd_d, rtol=FD_RTOL, atol=FD_ATOL)


def test_edge_points_are_really_near_the_edges(rng):
    """The edge sampling puts arguments within 1e-4 of -1, 0 or 1 (sanity of the test itself)."""
    net = FuzzyNetwork([3, 3])
    p, d, chi = random_point(rng, net, 1.0)
    X = net.scaled_inputs(chi)
    x_of = np.concatenate([np.repeat(X[s], net.rules_per_input) for s in range(NUM_SIGNALS)])
    u = p - d * x_of
    dist = np.min(np.abs(u[:, None] - np.array([-1.0, 0.0, 1.0])[None, :]), axis=1)
    assert np.all(dist <= 1.0001e-4)
    assert np.any(np.abs(u) > 1) and np.any(np.abs(u) < 1)


# --------------------------------------------------------------------------- afl_terms
@pytest.mark.parametrize("rules, n_out", [([3, 3], 2), ([2, 4], 2), ([2, 3, 2], 3)])
@pytest.mark.parametrize("edge_fraction", [0.0, 0.7])
def test_afl_terms_match_brute_force_dense_jacobians(rules, n_out, edge_fraction, rng, fuzzy_oracle):
    net = FuzzyNetwork(rules)
    for _ in range(5):
        p, d, chi = random_point(rng, net, edge_fraction)
        w = rng.uniform(-1, 1, (net.a, n_out))
        r = rng.normal(size=n_out)
        phi_o, Dp_o, DD_o = fuzzy_oracle.network(rules, p, d, chi)
        v = w @ r
        t = net.afl_terms(w, p, d, chi, r)
        np.testing.assert_allclose(t.phi, phi_o, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(t.dphi_theta, DD_o @ d + Dp_o @ p, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(t.dphi_delta_T_v, DD_o.T @ v, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(t.dphi_p_T_v, Dp_o.T @ v, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(net.output(w, p, d, chi), w.T @ phi_o, rtol=1e-12, atol=1e-13)
        # negative control: the transposed contraction (v against the wrong Jacobian) differs
        assert not np.allclose(t.dphi_delta_T_v, Dp_o.T @ v, rtol=1e-10, atol=1e-12)


# --------------------------------------------------------------------------- input scaling
def test_input_scaling_is_per_signal_rescaling_of_chi(rng, fuzzy_oracle):
    rules = [3, 3]
    scale = np.array([2.0, 0.5, 3.0, 10.0, 100.0])
    net_s = FuzzyNetwork(rules, input_scaling=scale)
    net_1 = FuzzyNetwork(rules)
    np.testing.assert_array_equal(net_1.input_scaling, np.ones(5))  # off by default
    p, d, chi = random_point(rng, net_s, 0.3, spread=0.2)
    chi_scaled = chi * np.repeat(scale, 2)
    np.testing.assert_allclose(net_s.phi(p, d, chi), net_1.phi(p, d, chi_scaled), rtol=1e-13, atol=1e-15)
    phi_o, Dp_o, DD_o = fuzzy_oracle.network(rules, p, d, chi, scaling=scale)
    np.testing.assert_allclose(net_s.phi(p, d, chi), phi_o, rtol=1e-12, atol=1e-14)
    Dp, DD = net_s.jacobians(p, d, chi)
    np.testing.assert_allclose(Dp, Dp_o, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(DD, DD_o, rtol=1e-12, atol=1e-13)
    w = rng.uniform(-1, 1, (net_s.a, 2))
    r = rng.normal(size=2)
    t = net_s.afl_terms(w, p, d, chi, r)
    np.testing.assert_allclose(t.dphi_delta_T_v, DD_o.T @ (w @ r), rtol=1e-10, atol=1e-12)
    # negative control: the scaling changes phi
    assert not np.allclose(net_s.phi(p, d, chi), net_1.phi(p, d, chi), rtol=1e-6, atol=1e-8)


def test_centres_and_half_widths():
    net = FuzzyNetwork([2, 2])
    c, hw = net.centres_and_half_widths(np.array([0.5] * net.b), np.array([2.0] * net.b))
    np.testing.assert_allclose(c, 0.25, rtol=0, atol=1e-15)
    np.testing.assert_allclose(hw, 0.5, rtol=0, atol=1e-15)
    # mu = phi(p - Delta x) is 1 at the centre and 0 one half-width away
    assert membership(0.5 - 2.0 * 0.25) == 1.0 and membership(0.5 - 2.0 * (0.25 + 0.5)) == 0.0


# --------------------------------------------------------------------------- bad inputs
@pytest.mark.parametrize("rules", [[1, 3], [3, 0], [2.5, 3], [], [-2]])
def test_bad_rule_counts_raise(rules):
    with pytest.raises(ValueError, match="rules_per_input"):
        FuzzyNetwork(rules)


def test_valid_rule_counts_build():
    """Positive control of the above: valid counts build a network of the sizes of (13),
    a = 5 prod(Lambda), b = 5 sum(Lambda); integral floats are accepted as integers."""
    net = FuzzyNetwork([2, 2])
    assert net.rules_per_input == (2, 2) and (net.a, net.b) == (20, 20)
    net = FuzzyNetwork([2.0, 3.0])
    assert net.rules_per_input == (2, 3) and (net.a, net.b) == (30, 25)
    assert net.phi(np.zeros(net.b), np.ones(net.b), np.zeros(10)).shape == (30,)


@pytest.mark.parametrize(
    "scale", [[1, 1, 1, 1], [1, 1, 1, 1, 0], [1, 1, -1, 1, 1], [1, 1, np.nan, 1, 1], [1, 1, np.inf, 1, 1]]
)
def test_bad_input_scaling_raises(scale):
    with pytest.raises(ValueError, match="input_scaling"):
        FuzzyNetwork([3, 3], input_scaling=scale)


@pytest.mark.parametrize("size", [9, 11, 0])
def test_wrong_chi_shape_raises(size, rng):
    net = FuzzyNetwork([3, 3])
    p, d, _ = random_point(rng, net)
    for call in (net.phi, net.jacobians):
        with pytest.raises(ValueError, match="chi"):
            call(p, d, np.zeros(size))
    with pytest.raises(ValueError, match="chi"):
        net.afl_terms(np.zeros((45, 2)), p, d, np.zeros(size), np.zeros(2))
    with pytest.raises(ValueError, match="chi"):
        net.phi(p, d, np.zeros((2, 5)))
