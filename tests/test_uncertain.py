"""Uncertain-Jacobian extension (Section V, eqs. (36)-(43), (51)).

Oracles: Drake's own translational Jacobian of the plant (``J qdot`` at random states), the
conftest's hand-written eq. (49) / (51) formulas, and closed-loop runs compared with their
negative controls (flipped sign of (43), Gamma_J = 0).
"""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, PrismaticJoint, RevoluteJoint, SpatialInertia
from safl.analysis.runs.metrics import compute_metrics
from safl.analysis.runs.report import write_run_outputs
from safl.analysis.runs.simulation import SimulationDivergedError, simulate
from safl.models.robots.planar import make_planar_arm_plant
from safl.models.scenarios.io import load_scenario
from safl.systems.control.config import AflConfig, KinematicAdaptationConfig, validate_kinematic_adaptation
from safl.systems.control.controller import TaskSpaceController
from safl.systems.control.factory import CONTROLLERS, ControllerOptions, make_task_space_controller
from safl.systems.control.projection import project
from safl.systems.control.uncertain import UncertainJacobianLaw, planar_chain_from_plant, sigma_min_lower_bound
from safl.systems.tasks.kinematics import EndEffectorKinematics, SingularConfigurationError, TaskMeasurement

TRUE_2DOF = np.array([0.30, 0.25])  # the model file's link lengths (independent of the law)
RTOL, ATOL = 1e-12, 1e-13


def eq51(q, v):
    """Eq. (51) literally."""
    q1, q2 = q
    v1, v2 = v
    return np.array([[-np.sin(q1) * v1, -np.sin(q1 + q2) * (v1 + v2)], [np.cos(q1) * v1, np.cos(q1 + q2) * (v1 + v2)]])


def arm_chain(variant="2dof"):
    plant, arm = make_planar_arm_plant(variant)
    kin = EndEffectorKinematics(plant, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes)
    chain = planar_chain_from_plant(plant, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes)
    return plant, arm, kin, chain


def drake_state(plant, arm, q, v):
    x = np.zeros(plant.num_multibody_states())
    nq = plant.num_positions()
    for k, j in enumerate(arm.joints):
        x[j.position_start()] = q[k]
        x[nq + j.velocity_start()] = v[k]
    return x


def custom_chain_plant(lengths, bends, axis_signs, kinds=None, tilt=None, p_EP=(0.0, 0.0, 0.0)):
    """A planar chain in the world x-z plane built with Drake's API: joint k turns about
    ``axis_signs[k] * y``; the next joint sits at ``lengths[k]`` along the body's x axis,
    its frame turned by ``bends[k]`` about y (non-zero zero-configuration angles); the end
    effector sits at ``lengths[-1]`` along the last body's x axis (plus ``p_EP``).
    ``kinds[k] = "prismatic"`` and ``tilt = (k, roll)`` build the invalid variants."""
    n = len(lengths)
    kinds = kinds or ["revolute"] * n
    plant = MultibodyPlant(0.0)
    M = SpatialInertia.SolidSphereWithMass(0.5, 0.02)
    parent = plant.world_frame()
    joints = []
    for k in range(n):
        roll = tilt[1] if tilt is not None and tilt[0] == k else 0.0
        if k == 0:
            X_PF = RigidTransform(RollPitchYaw(roll, 0.3, 0.0), [0.1, 0.0, 0.2])  # base pose, turned about y
        else:
            X_PF = RigidTransform(RollPitchYaw(roll, bends[k - 1], 0.0), [lengths[k - 1], 0.0, 0.0])
        F = plant.AddFrame(FixedOffsetFrame(f"F{k}", parent, X_PF))
        body = plant.AddRigidBody(f"b{k}", M)
        if kinds[k] == "prismatic":
            j = plant.AddJoint(PrismaticJoint(f"j{k}", F, body.body_frame(), [1.0, 0.0, 0.0]))
        else:
            j = plant.AddJoint(RevoluteJoint(f"j{k}", F, body.body_frame(), [0.0, float(axis_signs[k]), 0.0]))
        joints.append(j)
        parent = body.body_frame()
    E = plant.AddFrame(FixedOffsetFrame("E", parent, RigidTransform([lengths[-1], 0.0, 0.0])))
    plant.Finalize()
    return plant, joints, E, np.asarray(p_EP, float)


# --------------------------------------------------------------------------- regressor
@pytest.mark.parametrize("variant", ["2dof", "3dof"])
def test_regressor_times_true_lengths_is_drake_velocity(variant, rng):
    """J qdot = W_J Phi_J (36) with the model's lengths, against Drake's Jacobian."""
    plant, arm, kin, chain = arm_chain(variant)
    phi = np.asarray(arm.link_lengths)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, len(arm.joints))
        v = rng.uniform(-2.0, 2.0, len(arm.joints))
        meas = kin.measure(drake_state(plant, arm, q, v))
        np.testing.assert_allclose(chain.regressor(q, v) @ phi, meas.J @ v, rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(chain.regressor(q, v) @ phi, meas.xdot, rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(chain.jacobian(q, phi), meas.J, rtol=RTOL, atol=ATOL)  # J_hat(Phi_J) = J
        np.testing.assert_allclose(chain.forward_kinematics(q, phi), meas.x, rtol=RTOL, atol=ATOL)
    # negative control: wrong lengths give a different velocity
    q, v = np.full(len(arm.joints), 0.4), np.full(len(arm.joints), 1.0)
    meas = kin.measure(drake_state(plant, arm, q, v))
    assert np.linalg.norm(chain.regressor(q, v) @ (phi * 1.1) - meas.J @ v) > 1e-3


def test_regressor_is_eq51_and_structure_of_2dof_arm(rng):
    plant, arm, kin, chain = arm_chain("2dof")
    np.testing.assert_array_equal(chain.signs, [1.0, 1.0])
    np.testing.assert_allclose(chain.theta0, [0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(chain.base, [0.35, 0.0], atol=1e-15)
    for _ in range(20):
        q, v = rng.uniform(-3, 3, 2), rng.uniform(-2, 2, 2)
        np.testing.assert_allclose(chain.regressor(q, v), eq51(q, v), rtol=RTOL, atol=ATOL)


def test_estimated_jacobian_is_eq49_with_estimates_and_satisfies_eq38(rng, planar_arm):
    _, _, _, chain = arm_chain("2dof")
    for _ in range(20):
        q, v = rng.uniform(-3, 3, 2), rng.uniform(-2, 2, 2)
        phi_hat = rng.uniform(0.1, 1.0, 2)
        J_hat = chain.jacobian(q, phi_hat)
        np.testing.assert_allclose(J_hat, planar_arm.jacobian_eq49(q, phi_hat), rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(J_hat @ v, chain.regressor(q, v) @ phi_hat, rtol=RTOL, atol=ATOL)  # (38)


def test_regressor_of_a_general_planar_chain_against_drake(rng):
    """Non-trivial base pose, bent links (theta0 != 0), a flipped joint axis (s = -1),
    an offset task point: still J qdot = W_J Phi_J with the in-plane lengths."""
    plant, joints, E, p_EP = custom_chain_plant(
        [0.4, 0.2, 0.3], bends=[0.5, -0.7], axis_signs=[1, -1, 1], p_EP=(0.05, 0.03, 0.02)
    )
    lengths = [0.4, 0.2, np.hypot(0.3 + 0.05, 0.02)]  # the task point's in-plane offset from the last axis
    chain = planar_chain_from_plant(plant, joints, E, p_EP, (0, 2))
    np.testing.assert_array_equal(chain.signs, [-1.0, 1.0, -1.0])  # n = x cross z = -y
    assert np.ptp(chain.theta0) > 0.1
    kin = EndEffectorKinematics(plant, joints, E, p_EP, (0, 2))
    ctx = plant.CreateDefaultContext()
    for _ in range(10):
        q, v = rng.uniform(-3, 3, 3), rng.uniform(-2, 2, 3)
        plant.SetPositions(ctx, q)
        plant.SetVelocities(ctx, v)
        meas = kin.measure(plant.GetPositionsAndVelocities(ctx))
        np.testing.assert_allclose(chain.regressor(q, v) @ lengths, meas.J @ v, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(chain.jacobian(q, np.array(lengths)), meas.J, rtol=1e-10, atol=1e-12)


# --------------------------------------------------------------------------- the law
def make_law(kcfg=None, config=None):
    _, _, _, chain = arm_chain("2dof")
    return UncertainJacobianLaw(config or AflConfig(), chain, kcfg or KinematicAdaptationConfig(), 2)


def test_law_against_hand_computed_37_42_43(rng, planar_arm):
    """r (37), J_e = J_hat (42) and the unprojected (43) from eq. (49)/(51) formulas; the
    plant's Jacobian in the measurement is NaN, so using it would show."""
    law = make_law(KinematicAdaptationConfig(Gamma_J=[0.7, 1.3]))
    alpha = np.array(AflConfig().alpha)
    for _ in range(10):
        q, v = rng.uniform(-1, 1, 2) + [0, 1.5], rng.uniform(-1, 1, 2)
        x, xdot = rng.uniform(0.3, 0.7, 2), rng.uniform(-0.1, 0.1, 2)
        x_d, xdot_d = x + rng.uniform(-0.02, 0.02, 2), rng.uniform(-0.02, 0.02, 2)
        phi_hat = rng.uniform(0.2, 0.8, 2)  # inner set of [0.1, 1.0] with layer 0.02
        meas = TaskMeasurement(q=q, v=v, x=x, xdot=xdot, J=np.full((2, 2), np.nan))
        out = law.evaluate(meas, x_d, xdot_d, phi_hat, 0.0)
        J49 = planar_arm.jacobian_eq49(q, phi_hat)
        e = x_d - x
        np.testing.assert_allclose(out.e, e, rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(out.r, np.linalg.inv(J49) @ (xdot_d + alpha * e) - v, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(out.J_e, J49, rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(out.theta_dot, -np.array([0.7, 1.3]) * (eq51(q, v).T @ e), rtol=1e-12, atol=1e-15)
        assert out.sigma_min == pytest.approx(np.linalg.svd(J49, compute_uv=False)[-1], rel=1e-9)


def test_projection_keeps_estimates_in_box_unit(rng):
    """At the outer boundary the outward component of (43) is removed; inside the inner
    set the law is untouched."""
    law = make_law()
    b = law.bounds()
    np.testing.assert_allclose(b.lower, [0.1, 0.1])
    np.testing.assert_allclose(b.upper, [1.0, 1.0])
    for _ in range(50):
        raw = rng.normal(size=2)
        at_lo = project(b.lower.copy(), -np.abs(raw), b)
        at_hi = project(b.upper.copy(), np.abs(raw), b)
        np.testing.assert_array_equal(at_lo, 0.0)
        np.testing.assert_array_equal(at_hi, 0.0)
        inner = np.array([0.5, 0.5])
        np.testing.assert_array_equal(project(inner, raw, b), raw)


def test_sigma_min_lower_bound_holds_over_the_box():
    _, _, _, chain = arm_chain("2dof")
    ls = np.linspace(0.1, 1.0, 10)
    for q2 in np.linspace(0.05, np.pi - 0.05, 15):
        bound = sigma_min_lower_bound(q2, 0.1, 1.0)
        smin = min(
            np.linalg.svd(chain.jacobian(np.array([0.3, q2]), np.array([a, c])), compute_uv=False)[-1]
            for a in ls
            for c in ls
        )
        assert smin >= bound * (1 - 1e-12)
        assert bound > 0


def test_singular_configuration_raises_clear_error_not_nan():
    law = make_law()
    meas = TaskMeasurement(
        q=np.array([0.2, 0.0]), v=np.zeros(2), x=np.array([0.9, 0.0]), xdot=np.zeros(2), J=np.full((2, 2), np.nan)
    )
    with pytest.raises(SingularConfigurationError, match=r"sigma_min\(J_hat\).*min_sigma_J_hat"):
        law.evaluate(meas, np.array([0.9, 0.0]), np.zeros(2), np.array([0.5, 0.5]), 1.0)
    # negative control: away from the singularity the same call is fine
    meas.q = np.array([0.2, 1.0])
    out = law.evaluate(meas, np.array([0.9, 0.0]), np.zeros(2), np.array([0.5, 0.5]), 1.0)
    assert np.all(np.isfinite(out.r))


def test_closed_loop_reaching_a_singularity_stops_with_singular_configuration_error():
    """A circle partly outside the workspace stretches the arm (q2 -> 0)."""
    sc = load_scenario("uncertain-jacobian")
    sc.controller, sc.duration_s, sc.max_task_error_m = "pd", 8.0, 5.0
    tr = sc.trajectory
    tr.kind, tr.center, tr.radius, tr.rate, tr.phase = "circle", [0.8, 0.25], 0.15, 0.5, float(np.pi)
    with pytest.raises(SimulationDivergedError, match=r"sigma_min\(J_hat\)") as info:
        simulate(sc)
    assert isinstance(info.value.__cause__, SingularConfigurationError)


# --------------------------------------------------------------------------- bad inputs
@pytest.mark.parametrize(
    "field,value,match",
    [
        ("Gamma_J", [-1.0, 1.0], "Gamma_J"),
        ("Gamma_J", [1.0, 0.0], "Gamma_J"),
        ("Gamma_J", [1.0], "Gamma_J"),
        ("Gamma_J", [np.inf, 1.0], "Gamma_J"),
        ("l_hat0", [0.05, 0.5], "l_hat0"),
        ("l_hat0", [0.5, 1.5], "l_hat0"),
        ("l_hat0", [0.11, 0.5], "l_hat0"),  # in the outer set but inside the boundary layer
        ("l_hat0", [0.5], "l_hat0"),
        ("l_min", 0.0, "l_min"),
        ("l_min", -0.1, "l_min"),
        ("layer", 0.0, "layer"),
        ("min_sigma_J_hat", 0.0, "min_sigma_J_hat"),
        ("l_max", 0.12, "l_max - l_min"),
    ],
)
def test_bad_kinematic_adaptation_config_raises(field, value, match):
    cfg = KinematicAdaptationConfig()
    setattr(cfg, field, value)
    with pytest.raises(ValueError, match=match):
        validate_kinematic_adaptation(cfg, 2)
    with pytest.raises(ValueError, match=match):
        make_law(cfg)


def test_zero_gamma_is_the_documented_switch_off():
    validate_kinematic_adaptation(KinematicAdaptationConfig(Gamma_J=[0.0, 0.0]), 2)  # no error
    with pytest.raises(TypeError):
        validate_kinematic_adaptation(AflConfig(), 2)


def test_bad_gamma_in_a_scenario_fails_before_simulation():
    sc = load_scenario("uncertain-jacobian")
    sc.law.kinematic_adaptation.Gamma_J = [-1.0, 1.0]
    with pytest.raises(ValueError, match="Gamma_J"):
        simulate(sc)


def test_non_planar_prismatic_and_non_serial_robots_are_rejected():
    lengths = [0.4, 0.3]
    plant, joints, E, p = custom_chain_plant(lengths, [0.0], [1, 1], kinds=["revolute", "prismatic"])
    with pytest.raises(ValueError, match="prismatic"):
        make_task_space_controller(plant, joints, E, p_EP=p, law="uncertain", controller="pd")
    plant, joints, E, p = custom_chain_plant(lengths, [0.0], [1, 1], tilt=(1, 0.4))
    with pytest.raises(ValueError, match="not parallel"):
        make_task_space_controller(plant, joints, E, p_EP=p, law="uncertain", controller="pd")
    # the same tilted-free chain with the wrong task plane (x-y) is not planar in it either
    plant, joints, E, p = custom_chain_plant(lengths, [0.0], [1, 1])
    make_task_space_controller(plant, joints, E, p_EP=p, law="uncertain", controller="pd")  # negative control
    with pytest.raises(ValueError, match="not parallel"):
        make_task_space_controller(plant, joints, E, p_EP=p, task_axes=(0, 1), law="uncertain", controller="pd")
    with pytest.raises(ValueError, match="two distinct world axes"):
        planar_chain_from_plant(plant, joints, E, p, (0, 1, 2))
    # an undriven joint inside the chain (3-DOF arm, only joints 2 and 3 driven)
    plant3, arm3 = make_planar_arm_plant("3dof")
    with pytest.raises(ValueError, match="movable joints on the serial path"):
        make_task_space_controller(plant3, arm3.joints[1:], arm3.end_effector_frame, law="uncertain", controller="pd")
    # the whole 3-DOF chain is planar but J_hat is 2 x 3
    with pytest.raises(ValueError, match="square"):
        make_task_space_controller(
            plant3,
            arm3.joints,
            arm3.end_effector_frame,
            law="uncertain",
            controller="pd",
            config=AflConfig(K_r=[50.0, 50.0, 20.0]),
        )


# --------------------------------------------------------------------------- closed loop
class FlippedSignLaw(UncertainJacobianLaw):
    """Negative control: (43) with the wrong sign, Phi_hat_J_dot = +Gamma_J W_J^T e."""

    def raw_update(self, W_J, e, Gamma_J=None):
        return -super().raw_update(W_J, e, Gamma_J)


def _factory(law_class):
    def factory(plant, arm, sc):
        kin = EndEffectorKinematics(plant, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes)
        chain = planar_chain_from_plant(plant, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes)
        law = law_class(sc.gains, chain, sc.law.kinematic_adaptation, kin.num_task)
        return TaskSpaceController(
            kin, law, CONTROLLERS[sc.controller](sc.gains, kin, ControllerOptions()), sc.gains.K_r, seed=sc.seed
        )

    return factory


def _offset_scenario(controller, duration, gamma=None):
    sc = load_scenario("uncertain-jacobian")
    sc.controller, sc.duration_s = controller, duration
    sc.robot.q0 = [0.1, 1.4]  # x(0) = (0.666, 0.279) m, 33 mm from x_d(0)
    if gamma is not None:
        sc.law.kinematic_adaptation.Gamma_J = [gamma, gamma]
    return sc


def _min_sigma_eq51(q, l_hat):
    """min over the samples of sigma_min(J_hat(q, l_hat)), J_hat of eq. (51) with the estimates."""
    out = []
    for (q1, q2), (l1, l2) in zip(q, l_hat):
        s1, c1, s12, c12 = np.sin(q1), np.cos(q1), np.sin(q1 + q2), np.cos(q1 + q2)
        J_hat = np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])
        out.append(np.linalg.svd(J_hat, compute_uv=False)[-1])
    return float(min(out))


def test_closed_loop_tracking_error_decreases_and_outputs(tmp_path):
    """The frozen AFL + uncertain-Jacobian controller from a 33 mm initial error."""
    res = simulate(_offset_scenario("afl", 10.0))
    en = np.linalg.norm(res.e, axis=1)
    assert en[0] > 0.03
    assert en[res.t >= 8.0].max() < 0.15 * en[0]
    m = compute_metrics(res)
    est = res.estimates[:, -2:]
    # min sigma(J_hat) over the run from eq. (51) with the logged estimates (not the controller's output)
    sigma_hat = _min_sigma_eq51(res.q, est)
    assert m["min_sigma_J_hat"] == pytest.approx(sigma_hat, rel=1e-9)
    assert m["min_sigma_J_hat"] > 0.01
    # negative control: J with the true link lengths has a different margin (measured 0.159 vs 0.284)
    assert abs(_min_sigma_eq51(res.q, np.broadcast_to([0.30, 0.25], est.shape)) / sigma_hat - 1) > 0.1
    # the final estimates are (43) integrated along the run, Phi_hat_J(T) = Phi_hat_J(0) - Gamma_J
    # int W_J^T e dt (the projection is inactive: the estimates stay in the inner set), by the
    # trapezoid rule over the logged steps (measured: within 1.5 % of the change 1.7 mm)
    ka = res.scenario.law.kinematic_adaptation
    lo, hi = ka.l_min + ka.layer, ka.l_max - ka.layer
    assert np.all((est >= lo) & (est <= hi))
    th, om = np.cumsum(res.q, axis=1), np.cumsum(res.v, axis=1)
    WJ_T_e = np.stack(
        [(-np.sin(th[:, k]) * res.e[:, 0] + np.cos(th[:, k]) * res.e[:, 1]) * om[:, k] for k in range(2)], axis=1
    )
    gamma_J = np.asarray(ka.Gamma_J)
    change = gamma_J * np.trapezoid(WJ_T_e, res.t, axis=0)
    final = np.asarray(m["link_length_estimates_final"])
    np.testing.assert_allclose(final, est[0] - change, rtol=0, atol=0.05 * np.abs(change).max())
    # negative control: the sign of (43) flipped, or no adaptation, is far outside that tolerance
    for wrong in (est[0] + change, est[0]):
        assert np.abs(final - wrong).max() > 0.5 * np.abs(change).max()
    assert m["outer_set_violation"] == 0.0
    np.testing.assert_allclose(est[0], [0.5, 0.5])
    paths = write_run_outputs(res, tmp_path)
    assert paths["link_lengths"].exists() and paths["link_lengths"].stat().st_size > 0


def test_zero_gamma_keeps_estimates_fixed():
    res = simulate(_offset_scenario("pd", 3.0, gamma=0.0))
    np.testing.assert_array_equal(res.estimates[:, -2:], 0.5)


def test_negative_control_flipped_sign_of_43_degrades_estimates_and_tracking():
    """PD + uncertain law, Gamma_J = 100 I (fast enough to act within 10 s). With the sign
    of (43) the estimates move towards the true lengths in this run and the tracking
    improves; with the sign flipped they drift away and the tracking error grows."""
    good = simulate(_offset_scenario("pd", 10.0, gamma=100.0), controller_factory=_factory(UncertainJacobianLaw))
    bad = simulate(_offset_scenario("pd", 10.0, gamma=100.0), controller_factory=_factory(FlippedSignLaw))
    d0 = np.linalg.norm(np.array([0.5, 0.5]) - TRUE_2DOF)
    d_good = np.linalg.norm(good.estimates[-1, -2:] - TRUE_2DOF)
    d_bad = np.linalg.norm(bad.estimates[-1, -2:] - TRUE_2DOF)
    assert d_good < d0 - 0.1
    assert d_bad > d0 + 0.1
    assert bad.int_e2 > 1.5 * good.int_e2
    late = good.t >= 5.0
    late_bad = bad.t >= 5.0
    assert np.linalg.norm(bad.e[late_bad], axis=1).max() > 1.3 * np.linalg.norm(good.e[late], axis=1).max()


def test_projection_keeps_estimates_in_box_closed_loop():
    """A tight box [0.4, 0.6] m that the estimates run into: they stay inside to the
    integrator's error. Measured (10 s): 6.0e-5 m at accuracy 1e-3 with 0.1 s steps, 0 at
    1e-4 and at 1e-6 with the default 0.5 s step cap. (At 1e-3 with 0.5 s steps the
    overshoot is 5.9e-3 m, which is why a scenario whose projection is active should use
    accuracy <= 1e-4 or a smaller step cap; `outer_set_violation` reports it.)"""
    for accuracy, max_step, tol in ((1e-3, 0.1, 2e-4), (1e-4, 0.5, 1e-6), (1e-6, 0.5, 0.0)):
        sc = _offset_scenario("pd", 10.0, gamma=100.0)
        sc.simulator.accuracy = accuracy
        sc.simulator.max_step_size = max_step
        ka = sc.law.kinematic_adaptation
        ka.l_min, ka.l_max, ka.layer = 0.4, 0.6, 0.02
        res = simulate(sc)
        m = compute_metrics(res)
        assert m["boundary_layer_time_s"] > 5.0  # the box is active
        assert res.estimates[:, -2:].min() < 0.41
        assert m["outer_set_violation"] <= tol


@pytest.mark.slow
def test_600s_run_stays_bounded_with_J_hat_invertible():
    sc = load_scenario("uncertain-jacobian")
    sc.duration_s = 600.0
    res = simulate(sc)
    m = compute_metrics(res)
    assert m["max_e_norm_after_10s"] < 0.01
    assert m["outer_set_violation"] == 0.0
    assert m["min_sigma_J_hat"] > 0.1
    assert all(0.1 <= v <= 1.0 for v in m["link_length_estimates_final"])
