"""Model facts (Property 1, Property 2) and the analysis' own formulas, against Drake's
plant, analytic planar-arm formulas and finite differences."""

import numpy as np
import pytest

from safl.analysis.model_facts import PlantModel, check_property_2, christoffel_coriolis, inertia_bounds
from safl.analysis.uncertain_term import (Network, chain_jacobian, chain_jacobian_dot, chain_regressor, mf,
                                          mf_prime)
from safl.models.robot import LINK_LENGTHS, LINK_MASSES, REFLECTED_INERTIA
from safl.systems.fuzzy import FuzzyNetwork

ROUND_OFF = 1e-12


@pytest.fixture(scope="module")
def model2():
    return PlantModel.from_variant("2dof")


@pytest.fixture(scope="module")
def model3():
    return PlantModel.from_variant("3dof")


@pytest.mark.parametrize("variant", ["2dof", "3dof"])
def test_coriolis_from_christoffel_matches_bias_term_and_is_skew(variant, model2, model3):
    model = model2 if variant == "2dof" else model3
    chk = check_property_2(model, num_samples=40, seed=3)
    assert chk.bias_error < ROUND_OFF  # C qdot == CalcBiasTerm to round-off (relative)
    assert chk.skew_error < ROUND_OFF  # Mdot - 2C skew (6)
    assert chk.symmetry_error == 0.0


def test_coriolis_2link_matches_analytic_oracle(model2, planar_arm, rng):
    lengths, masses = LINK_LENGTHS[1:], LINK_MASSES[1:]
    for _ in range(10):
        q = rng.uniform(-2.5, 2.5, 2)
        v = rng.uniform(-3, 3, 2)
        C = model2.coriolis_matrix(q, v)
        np.testing.assert_allclose(C @ v, planar_arm.coriolis_2link(q, v, lengths, masses), rtol=1e-10,
                                   atol=1e-13)
        np.testing.assert_allclose(model2.mass_matrix(q),
                                   planar_arm.mass_matrix_2link(q, lengths, masses, REFLECTED_INERTIA),
                                   rtol=1e-9, atol=1e-11)  # the URDF's inertias are rounded to 1e-11


def test_negative_control_non_christoffel_factorisation_fails_skew(model2, rng):
    """C + N with N qdot = 0 still reproduces C qdot but breaks (6): the check must see it."""
    q = rng.uniform(-2, 2, 2)
    v = rng.uniform(-2, 2, 2)
    _, dM = model2.mass_matrix_partials(q)
    C = christoffel_coriolis(dM, v)
    vperp = np.array([-v[1], v[0]])
    N = np.outer([1.0, 0.5], vperp)  # N v = 0, N not skew
    C_bad = C + N
    np.testing.assert_allclose(C_bad @ v, model2.bias_term(q, v), rtol=1e-10, atol=1e-14)
    S = dM @ v - 2 * C_bad
    assert np.max(np.abs(S + S.T)) / np.max(np.abs(S)) > 1e-3


def test_mass_partials_match_finite_differences(model3, rng):
    q = rng.uniform(-2, 2, 3)
    _, dM = model3.mass_matrix_partials(q)
    h = 1e-6
    for k in range(3):
        dq = np.zeros(3)
        dq[k] = h
        fd = (model3.mass_matrix(q + dq) - model3.mass_matrix(q - dq)) / (2 * h)
        np.testing.assert_allclose(dM[:, :, k], fd, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("variant", ["2dof", "3dof"])
def test_jdot_autodiff_matches_bias_translational_acceleration(variant, model2, model3, rng):
    model = model2 if variant == "2dof" else model3
    for _ in range(10):
        q = rng.uniform(-2.5, 2.5, model.n)
        v = rng.uniform(-3, 3, model.n)
        J, Jdot = model.jacobian_and_dot(q, v)
        np.testing.assert_allclose(J, model.jacobian(q), rtol=0, atol=1e-15)
        np.testing.assert_allclose(Jdot @ v, model.jacobian_dot_times_v(q, v), rtol=1e-12, atol=1e-14)


def test_gravity_sign_and_friction(model2, planar_arm):
    q = np.array([0.3, 0.7])
    g = planar_arm.gravity(q, LINK_LENGTHS[1:], LINK_MASSES[1:], 9.81)
    np.testing.assert_allclose(model2.gravity(q), g, rtol=1e-10)  # the paper's G (4), not Drake's force
    np.testing.assert_allclose(np.diag(model2.F), [0.2, 0.1])


def test_inertia_bounds_contain_random_configurations(model2, rng):
    b = inertia_bounds(model2, points_per_axis=21)
    assert b.margin > 0 and b.m1 > 0 and b.m1 < b.lambda_min_sampled and b.m2 > b.lambda_max_sampled
    for _ in range(200):
        q = rng.uniform(b.lower, b.upper)
        ev = np.linalg.eigvalsh(model2.mass_matrix(q))
        assert b.m1 <= ev[0] and ev[-1] <= b.m2


def test_inertia_bounds_reject_bad_grid(model2):
    with pytest.raises(ValueError, match="points_per_axis"):
        inertia_bounds(model2, points_per_axis=1)


@pytest.mark.parametrize("variant", ["2dof", "3dof"])
def test_own_chain_formulas_match_plant(variant, model2, model3, rng):
    model = model2 if variant == "2dof" else model3
    L = np.asarray(model.arm.link_lengths)
    for _ in range(5):
        q = rng.uniform(-2, 2, model.n)
        v = rng.uniform(-2, 2, model.n)
        J_plant, Jdot_plant = model.jacobian_and_dot(q, v)
        np.testing.assert_allclose(chain_jacobian(q, L), J_plant, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(chain_jacobian_dot(q, v, L, np.zeros_like(L)), Jdot_plant, rtol=1e-12,
                                   atol=1e-14)
        np.testing.assert_allclose(chain_regressor(q, v) @ L, J_plant @ v, rtol=1e-12, atol=1e-14)  # (36)
        # d/dt J_hat with moving estimates, against a finite difference along (qdot, ldot)
        ldot = rng.uniform(-1, 1, model.n)
        h = 1e-6
        fd = (chain_jacobian(q + h * v, L + h * ldot) - chain_jacobian(q - h * v, L - h * ldot)) / (2 * h)
        np.testing.assert_allclose(chain_jacobian_dot(q, v, L, ldot), fd, rtol=1e-7, atol=1e-9)


def test_own_network_matches_controller_network_and_finite_differences(rng):
    net = Network([3, 3])
    ref = FuzzyNetwork([3, 3])
    p = rng.uniform(-1, 1, net.b)
    d = rng.uniform(0.2, 3, net.b)
    chi = rng.uniform(-0.6, 0.6, 10)
    phi, Jp, JD = net.dense_jacobians(p, d, chi)
    np.testing.assert_allclose(phi, ref.phi(p, d, chi), rtol=0, atol=1e-14)
    h = 1e-7
    for j in rng.choice(net.b, 8, replace=False):
        e = np.zeros(net.b)
        e[j] = h
        np.testing.assert_allclose(Jp[:, j], (net.phi(p + e, d, chi)[0] - net.phi(p - e, d, chi)[0]) / (2 * h),
                                   atol=1e-7)
        np.testing.assert_allclose(JD[:, j], (net.phi(p, d + e, chi)[0] - net.phi(p, d - e, chi)[0]) / (2 * h),
                                   atol=1e-7)


def test_mf_shape():
    u = np.array([-1.0, -0.5, 0.0, 0.5, 1.0, 2.0])
    np.testing.assert_allclose(mf(u), [0.0, 0.5, 1.0, 0.5, 0.0, 0.0])
    np.testing.assert_allclose(mf_prime(u), [0.0, 1.5, 0.0, -1.5, 0.0, 0.0])


def test_plant_model_rejects_unfinalized_plant():
    from pydrake.multibody.plant import MultibodyPlant

    from safl.models.robot import add_planar_arm

    plant = MultibodyPlant(0.0)
    arm = add_planar_arm(plant, "2dof")
    with pytest.raises(ValueError, match="finalized"):
        PlantModel(plant, arm)
