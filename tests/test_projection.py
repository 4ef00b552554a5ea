"""Smooth box projection on the right-hand sides of (16)-(18) (systems/control/projection.py)."""

import numpy as np
import pytest
from safl.systems.control.compensators import SelfAdjustingFuzzy
from safl.systems.control.config import AflConfig
from safl.systems.control.projection import BoxBounds, project

LO, HI, EPS = -2.0, 3.0, 0.25


def bounds(size=1):
    return BoxBounds.make(LO, HI, EPS, size, "test")


def lipschitz_violations(theta, values, L, slack=1e-12):
    """Indices where |Delta value| > L |Delta theta| + slack along a sweep."""
    return np.nonzero(np.abs(np.diff(values)) > L * np.abs(np.diff(theta)) + slack)[0]


def test_inner_set_is_the_exact_law(rng):
    b = bounds(500)
    theta = rng.uniform(LO + EPS, HI - EPS, 500)
    theta[:2] = [LO + EPS, HI - EPS]  # the inner set is closed
    theta_dot = rng.normal(scale=10.0, size=500)
    assert np.all(b.in_inner_set(theta))
    np.testing.assert_array_equal(project(theta, theta_dot, b), theta_dot)


def test_outward_update_at_outer_boundary_is_zero():
    b = bounds(4)
    theta = np.array([HI, HI, LO, LO])
    outward = np.array([5.0, 1e-9, -5.0, -1e-9])
    np.testing.assert_array_equal(project(theta, outward, b), np.zeros(4))
    # beyond the outer set (reachable only through integration error) an outward update
    # is reversed, scaled by the distance beyond the bound over the layer (at most -1)
    beyond = np.array([1e-9, 1e-3, -1e-9, -1e-3])
    out = project(theta + beyond, outward, b)
    np.testing.assert_allclose(out, -outward * np.minimum(np.abs(beyond) / EPS, 1.0), rtol=1e-6, atol=1e-14)
    assert np.all(np.sign(out) == -np.sign(outward))
    far = project(theta + 10 * EPS * np.sign(beyond), outward, b)
    np.testing.assert_allclose(far, -outward, rtol=1e-12, atol=0)


def test_inward_updates_are_unchanged_anywhere():
    b = bounds(6)
    theta = np.array([HI, HI - 0.1 * EPS, HI - 0.9 * EPS, LO, LO + 0.1 * EPS, LO + 0.5 * EPS])
    inward = np.array([-3.0, -1.0, -2.0, 3.0, 1.0, 7.0])
    np.testing.assert_array_equal(project(theta, inward, b), inward)


def test_layer_scales_outward_component_linearly():
    b = bounds(3)
    theta = np.array([HI - 0.25 * EPS, HI - 0.5 * EPS, LO + 0.75 * EPS])
    out = project(theta, np.array([4.0, 4.0, -4.0]), b)
    np.testing.assert_allclose(out, [1.0, 2.0, -3.0], rtol=1e-14, atol=1e-14)


def test_flow_never_leaves_outer_set():
    """Integrate theta' = Proj(theta, c) with a constant outward c (forward Euler, small
    steps): theta approaches the outer boundary but never crosses it."""
    b = bounds(2)
    theta = np.array([0.0, 0.0])
    c = np.array([40.0, -40.0])
    h = 1e-4
    hist = []
    for _ in range(20000):
        theta = theta + h * project(theta, c, b)
        hist.append(theta.copy())
    hist = np.array(hist)
    assert np.all(hist[:, 0] <= HI) and np.all(hist[:, 1] >= LO)
    np.testing.assert_allclose(hist[-1], [HI, LO], rtol=0, atol=1e-6)  # it does reach the edge
    # negative control: without the projection the same flow leaves the set
    assert (0.0 + 20000 * h * c[0]) > HI


@pytest.mark.parametrize("theta_dot", [3.0, -3.0, 0.7, -0.01])
def test_continuity_across_the_boundary_layer(theta_dot):
    b = bounds(1)
    theta = np.linspace(LO - 0.1, HI + 0.1, 20001)
    values = np.array([project(np.array([t]), np.array([theta_dot]), b)[0] for t in theta])
    L = abs(theta_dot) / EPS  # Lipschitz constant of the linear layer
    assert lipschitz_violations(theta, values, L).size == 0
    # it is the law inside, and an outward update points back inward beyond the boundary
    inner = (theta >= LO + EPS) & (theta <= HI - EPS)
    np.testing.assert_array_equal(values[inner], theta_dot)
    outside = theta > HI if theta_dot > 0 else theta < LO
    assert np.all(np.sign(values[outside]) == -np.sign(theta_dot))
    dist = (theta[outside] - HI) if theta_dot > 0 else (LO - theta[outside])
    np.testing.assert_allclose(values[outside], -theta_dot * np.minimum(dist / EPS, 1.0), rtol=1e-9, atol=1e-15)


def test_continuity_in_the_update_through_zero():
    """At theta in the layer, Proj is continuous in theta_dot across theta_dot = 0."""
    b = bounds(1)
    for th in (HI - 0.5 * EPS, LO + 0.5 * EPS, HI, LO):
        for s in (1e-6, 1e-9):
            up = project(np.array([th]), np.array([s]), b)[0]
            down = project(np.array([th]), np.array([-s]), b)[0]
            assert abs(up - down) <= 2 * s


def test_lipschitz_check_has_teeth():
    """Negative control: a hard switch (no layer) violates the same continuity check."""
    theta = np.linspace(HI - 1, HI + 0.1, 20001)
    hard = np.where(theta < HI - EPS / 2, 3.0, 0.0)
    assert lipschitz_violations(theta, hard, 3.0 / EPS).size > 0


def test_compensator_never_pushes_outward_at_the_outer_boundary(rng):
    """The projected (16)-(18) of the AFL compensator at estimates on the outer boundary."""
    cfg = AflConfig()
    comp = SelfAdjustingFuzzy(cfg, 2, 2)
    pc = cfg.projection
    theta = comp.initial_state(rng)
    nw, b = comp.num_w, comp.b
    theta[:nw] = np.where(rng.random(nw) < 0.5, pc.w_max, -pc.w_max)
    theta[nw : nw + b] = np.where(rng.random(b) < 0.5, pc.p_max, -pc.p_max)
    theta[nw + b :] = np.where(rng.random(b) < 0.5, pc.delta_max, pc.delta_min)
    lo, hi = comp.bounds().lower, comp.bounds().upper
    checked = 0
    for _ in range(20):
        chi = rng.uniform(-0.5, 0.5, 10)
        r = rng.normal(scale=5.0, size=2)
        _, dot = comp.evaluate(theta, chi, r)
        at_hi = theta >= hi
        at_lo = theta <= lo
        assert np.all(dot[at_hi] <= 0.0) and np.all(dot[at_lo] >= 0.0)
        checked += np.count_nonzero(dot[at_hi] < 0) + np.count_nonzero(dot[at_lo] > 0)
    assert checked > 0  # inward motion is allowed and happens


@pytest.mark.parametrize(
    "lower, upper, layer, match",
    [
        (0.0, 1.0, 0.0, "layer"),
        (0.0, 1.0, -0.1, "layer"),
        (0.0, 1.0, 0.5, "inner set"),
        (1.0, 0.0, 0.1, "inner set"),
        (0.0, np.inf, 0.1, "finite"),
        (np.nan, 1.0, 0.1, "finite"),
    ],
)
def test_bad_bounds_are_rejected(lower, upper, layer, match):
    with pytest.raises(ValueError, match=match):
        BoxBounds.make(lower, upper, layer, 3, "test")


def test_good_bounds_accepted():  # positive control
    b = BoxBounds.make([0.0, -1.0], [1.0, 1.0], 0.1, 2, "test")
    assert b.contains(np.array([0.5, 0.0])) and not b.contains(np.array([1.5, 0.0]))
