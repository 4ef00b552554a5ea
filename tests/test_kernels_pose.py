"""The compiled pose (systems/control/kernels/pose.py) against its numpy oracle: the pose
kinematics of Drake's MultibodyPlant (``PoseKinematics.measure``: ``CalcRelativeTransform``,
``ToQuaternion``, ``CalcJacobianSpatialVelocity``) followed by ``PoseKinematics.reduce``, at
random states and desired poses; and a whole 1 kHz sampled pose run on the compiled route
against the same run on the numpy route (every metric)."""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import pytest
from safl.models.assembly.controller_side import initial_state, scenario_controller
from safl.models.robots.registry import make_robot_plant
from safl.models.scenarios import schema
from safl.models.scenarios.io import load_scenario
from safl.systems.control import plans
from safl.systems.control.kernels import HAVE_NUMBA
from safl.systems.control.kernels.pose import pose_measurement, pose_task_error, rotation_quaternion

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed: no compiled pose")

ATOL = 1e-12  # [m], [rad], [m/s]: the kernels and Drake differ by round-off only


def _pose_kinematics(scenario):
    sc = load_scenario(scenario)
    plant, arm = make_robot_plant(sc.robot.variant)
    c = scenario_controller(plant, arm, sc)
    q0, v0 = initial_state(sc, arm)
    return c, np.concatenate([q0, v0])


def _random_desired(rng):
    return np.concatenate([rng.normal(scale=0.5, size=3), rng.normal(size=4), rng.normal(size=12)])


@pytest.mark.parametrize("scenario", ["ur5-pose", "panda-pose"])
def test_compiled_pose_matches_drake_and_reduce(rng, scenario):
    """``pose_measurement`` (x, xdot, J_x, q, v and the reduced desired vector) and
    ``pose_task_error`` against ``PoseKinematics.measure`` + ``reduce`` at 40 random states
    (joint angles spread by 1 rad around q0, any velocity) and random desired poses (any
    quaternion: both signs of eta_e); atol 1e-12. Negative control: the orientation error of
    the conjugate desired quaternion is seen."""
    c, x0 = _pose_kinematics(scenario)
    kin = c.kinematics
    ci, cf = kin.pose_chain_arrays()
    assert ci[1] == 6 and cf[-1] == kin.characteristic_length
    for _ in range(40):
        state = x0 + rng.normal(scale=1.0, size=x0.size)
        desired = _random_desired(rng)
        meas, red = kin.reduce(kin.measure(state), desired)
        x, xdot, J, q, v, red_c = pose_measurement(state, desired, ci, cf)
        for name, got, want in (("x", x, meas.x), ("xdot", xdot, meas.xdot), ("J", J, meas.J)):
            np.testing.assert_allclose(got, want, rtol=0, atol=ATOL, err_msg=name)
        for name, got, want in (("q", q, meas.q), ("v", v, meas.v), ("desired", red_c, red)):
            np.testing.assert_allclose(got, want, rtol=0, atol=ATOL, err_msg=name)
        out = np.empty(12)
        pose_task_error(state, desired, ci, cf, out)
        np.testing.assert_allclose(out[:6], red[:6] - meas.x, rtol=0, atol=ATOL)
        np.testing.assert_allclose(out[6:], meas.x, rtol=0, atol=ATOL)
    # negative control: Q_d conjugated flips the orientation error (a flipped sign is caught)
    conj = desired.copy()
    conj[4:7] *= -1.0
    assert not np.allclose(pose_measurement(state, conj, ci, cf)[0][3:], meas.x[3:], rtol=0, atol=1e-6)


def test_rotation_quaternion_every_branch(rng):
    """Shepperd's four branches (trace largest, then each diagonal entry largest) against
    Drake's ``RotationMatrix.ToQuaternion`` up to the sign, on rotations near identity and
    near a half turn about each axis; negative control: the transposed rotation differs."""
    from pydrake.common.eigen_geometry import AngleAxis
    from pydrake.math import RotationMatrix
    from safl.systems.tasks.pose import rotation_to_quaternion

    seen = set()
    for axis in (None, 0, 1, 2):
        for _ in range(5):
            if axis is None:
                rvec = rng.normal(scale=0.3, size=3)
            else:
                rvec = np.zeros(3)
                rvec[axis] = np.pi - 0.1 * rng.random()
                rvec += rng.normal(scale=0.05, size=3)
            angle = np.linalg.norm(rvec)
            R = RotationMatrix(AngleAxis(angle, rvec / angle)).matrix()
            d = np.diag(R)
            seen.add("trace" if np.trace(R) >= d.max() else int(np.argmax(d)))
            Q = np.empty(4)
            rotation_quaternion(R, Q)
            want = rotation_to_quaternion(R)
            Q = Q if Q[0] >= 0 else -Q
            np.testing.assert_allclose(Q, want, rtol=0, atol=1e-14)
    assert seen == {"trace", 0, 1, 2}
    Q_T = np.empty(4)  # negative control: R^T is the conjugate rotation
    rotation_quaternion(np.ascontiguousarray(R.T), Q_T)
    assert not np.allclose(Q_T if Q_T[0] >= 0 else -Q_T, want, rtol=0, atol=1e-3)


# panda-pose opt-in (slow): its compiled pose plan is checked against numpy in the default suite by
# tests/test_plans.py (m = 6 < n = 7); the whole-run comparison of ur5-pose stays default
@pytest.mark.parametrize("scenario", ["ur5-pose", pytest.param("panda-pose", marks=pytest.mark.slow)])
def test_sampled_pose_run_compiled_equals_numpy(monkeypatch, scenario):
    """A 0.3 s run of the 1 kHz sampled pose loop (the `--sampled 1e-3` of `safl simulate`) on
    the compiled plan and on the numpy route (plans without numba): every metric equal to
    rtol 1e-9 (round-off through 300 samples and plant steps). Negative control: another seed
    of the initial estimates moves int_e2 beyond that tolerance."""
    from safl.analysis.runs.metrics import TIMING_FIELDS, compute_metrics
    from safl.analysis.runs.simulation import simulate

    sc = load_scenario(scenario)
    schema.use_sampled_loop(sc, 1e-3)
    sc = dc.replace(sc, duration_s=0.3)

    def run(compiled, seed=sc.seed):
        with monkeypatch.context() as mp:
            if not compiled:
                mp.setattr(plans, "HAVE_NUMBA", False)
            res = simulate(dc.replace(sc, seed=seed), keep_diagram=True)
        return compute_metrics(res), res.closed_loop.controller

    fast, c_fast = run(True)
    ref, c_ref = run(False)
    assert c_fast._euler is not None and c_fast._plan.name.endswith("(pose)") and c_fast._chain is not None
    assert c_ref._plan is None and c_ref._chain is None
    for key, want in ref.items():
        if key in TIMING_FIELDS or not isinstance(want, float):
            continue
        np.testing.assert_allclose(fast[key], want, rtol=1e-9, atol=1e-12, err_msg=key)
    other = run(True, seed=sc.seed + 1)[0]
    assert not np.isclose(other["int_e2"], ref["int_e2"], rtol=1e-9, atol=0)
