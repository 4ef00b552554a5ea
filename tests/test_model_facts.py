"""Model facts (Property 1, Property 2) and the analysis' own formulas, against Drake's
plant, analytic planar-arm formulas and finite differences."""

import numpy as np
import pytest
from safl.analysis.bounds.error_dynamics import estimated_jacobian_dot
from safl.analysis.bounds.model_facts import PlantModel, check_property_2, christoffel_coriolis, inertia_bounds
from safl.models.robots.planar import LINK_LENGTHS, LINK_MASSES, REFLECTED_INERTIA
from safl.systems.control.fuzzy import FuzzyNetwork, membership, membership_derivative
from safl.systems.control.uncertain import planar_chain_from_plant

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
        np.testing.assert_allclose(C @ v, planar_arm.coriolis_2link(q, v, lengths, masses), rtol=1e-10, atol=1e-13)
        np.testing.assert_allclose(
            model2.mass_matrix(q),
            planar_arm.mass_matrix_2link(q, lengths, masses, REFLECTED_INERTIA),
            rtol=1e-9,
            atol=1e-11,
        )  # the URDF's inertias are rounded to 1e-11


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
def test_chain_formulas_match_plant(variant, model2, model3, rng):
    """J_hat(q; l_true), its time derivative and W_J of the controller's chain model against
    the plant's Jacobian and its autodiff derivative, and d/dt J_hat with moving estimates
    against a central difference."""
    model = model2 if variant == "2dof" else model3
    arm = model.arm
    chain = planar_chain_from_plant(model.plant, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes)
    L = np.asarray(arm.link_lengths)
    for _ in range(5):
        q = rng.uniform(-2, 2, model.n)
        v = rng.uniform(-2, 2, model.n)
        J_plant, Jdot_plant = model.jacobian_and_dot(q, v)
        np.testing.assert_allclose(chain.jacobian(q, L), J_plant, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(
            estimated_jacobian_dot(chain, q, v, L, np.zeros_like(L)), Jdot_plant, rtol=1e-12, atol=1e-14
        )
        np.testing.assert_allclose(chain.regressor(q, v) @ L, J_plant @ v, rtol=1e-12, atol=1e-14)  # (36)
        ldot = rng.uniform(-1, 1, model.n)
        h = 1e-6
        fd = (chain.jacobian(q + h * v, L + h * ldot) - chain.jacobian(q - h * v, L - h * ldot)) / (2 * h)
        np.testing.assert_allclose(estimated_jacobian_dot(chain, q, v, L, ldot), fd, rtol=1e-7, atol=1e-9)
        # negative control: without the estimates' motion the derivative misses the ldot term
        assert not np.allclose(estimated_jacobian_dot(chain, q, v, L, np.zeros_like(L)), fd, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("rules", [[3, 3], [2, 4], [3, 2, 2]])
def test_batch_network_matches_single_sample_network_and_finite_differences(rules, rng):
    """FuzzyNetwork.evaluate_batch (used by the fit) against FuzzyNetwork.phi/jacobians at
    each sample and against central differences of phi."""
    net = FuzzyNetwork(rules)
    p = rng.uniform(-1, 1, net.b)
    d = rng.uniform(0.2, 3, net.b)
    chis = rng.uniform(-0.6, 0.6, (4, 5 * net.m))
    phi_b, Dp_b, DD_b = net.evaluate_batch(p, d, chis)
    param = net.rule_parameter_index()
    for k, chi in enumerate(chis):
        np.testing.assert_allclose(phi_b[k], net.phi(p, d, chi), rtol=0, atol=1e-14)
        Jp, JD = net.jacobians(p, d, chi)
        Jp_b = np.zeros_like(Jp)
        JD_b = np.zeros_like(JD)
        for l in range(net.m):
            Jp_b[np.arange(net.a), param[:, l]] += Dp_b[k, :, l]
            JD_b[np.arange(net.a), param[:, l]] += DD_b[k, :, l]
        np.testing.assert_allclose(Jp_b, Jp, rtol=0, atol=1e-13)
        np.testing.assert_allclose(JD_b, JD, rtol=0, atol=1e-13)
        h = 1e-7
        for j in rng.choice(net.b, 6, replace=False):
            e = np.zeros(net.b)
            e[j] = h
            np.testing.assert_allclose(Jp[:, j], (net.phi(p + e, d, chi) - net.phi(p - e, d, chi)) / (2 * h), atol=1e-7)
    # negative control: the batch at another parameter vector differs
    assert not np.allclose(net.evaluate_batch(p + 0.1, d, chis)[0], phi_b)


def test_mf_shape():
    u = np.array([-1.0, -0.5, 0.0, 0.5, 1.0, 2.0])
    np.testing.assert_allclose(membership(u), [0.0, 0.5, 1.0, 0.5, 0.0, 0.0])
    np.testing.assert_allclose(membership_derivative(u), [0.0, 1.5, 0.0, -1.5, 0.0, 0.0])


def test_plant_model_rejects_unfinalized_plant():
    from pydrake.multibody.plant import MultibodyPlant
    from safl.models.robots.planar import add_planar_arm

    plant = MultibodyPlant(0.0)
    arm = add_planar_arm(plant, "2dof")
    with pytest.raises(ValueError, match="finalized"):
        PlantModel(plant, arm)
