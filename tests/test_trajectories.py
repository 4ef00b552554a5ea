"""Trajectory source systems against independent formulas of eq. (50) and a circle."""

import numpy as np
import pytest
from safl.systems.tasks.trajectories import CircleTrajectory, PaperTrajectory
from scipy.integrate import quad


def output(system, t):
    ctx = system.CreateDefaultContext()
    ctx.SetTime(t)
    return system.get_output_port_desired_trajectory().Eval(ctx)


def paper_xdot(t):  # eq. (50), literally
    return np.array([-0.015 * np.sin(0.1 * t), 0.01 * np.cos(0.2 * t)])


@pytest.mark.parametrize("t", [0.0, 0.37, 5.0, 31.4, 59.9, 125.0])
def test_paper_trajectory_integrates_eq_50(t):
    x0 = np.array([0.65, 0.25])
    traj = PaperTrajectory(x0)
    y = output(traj, t)
    # x_d(t) = x_d(0) + integral of (50), by quadrature (independent of the closed form)
    x_quad = x0 + np.array(
        [quad(lambda s: paper_xdot(s)[k], 0.0, t, epsabs=1e-13, epsrel=1e-11, limit=500)[0] for k in range(2)]
    )
    np.testing.assert_allclose(y[:2], x_quad, rtol=0, atol=1e-12)
    np.testing.assert_allclose(y[2:4], paper_xdot(t), rtol=0, atol=1e-15)
    h = 1e-4
    xdd_fd = (paper_xdot(t + h) - paper_xdot(t - h)) / (2 * h)
    np.testing.assert_allclose(y[4:], xdd_fd, rtol=0, atol=1e-10)
    # the numpy evaluate() used by analysis code is the same function
    np.testing.assert_allclose(np.concatenate(traj.evaluate(t)), y, rtol=0, atol=1e-15)


def test_paper_trajectory_starts_at_x0():
    np.testing.assert_allclose(output(PaperTrajectory([0.5, 0.1]), 0.0)[:2], [0.5, 0.1], rtol=0, atol=1e-15)


@pytest.mark.parametrize("t", [0.0, 1.3, 7.7])
def test_circle_trajectory(t):
    c, R, w, ph = np.array([0.6, 0.2]), 0.05, 0.7, 0.3
    y = output(CircleTrajectory(c, R, w, ph), t)
    a = w * t + ph
    np.testing.assert_allclose(y[:2], c + R * np.array([np.cos(a), np.sin(a)]), atol=1e-15)
    assert np.linalg.norm(y[:2] - c) == pytest.approx(R, abs=1e-15)
    np.testing.assert_allclose(y[2:4] @ (y[:2] - c), 0.0, atol=1e-15)  # tangent
    np.testing.assert_allclose(y[4:], -(w**2) * (y[:2] - c), atol=1e-15)  # centripetal


def test_negative_control_wrong_phase_is_detected():
    """A circle built with the cosine/sine phases swapped would not start at c + R e_x."""
    y = output(CircleTrajectory([0, 0], 1.0, 1.0, 0.0), 0.0)
    assert np.linalg.norm(y[:2] - [0.0, 1.0]) > 0.5  # the wrong start
    np.testing.assert_allclose(y[:2], [1.0, 0.0], atol=1e-15)


def test_bad_inputs():
    with pytest.raises(ValueError, match="x0"):
        PaperTrajectory([0.1])
    with pytest.raises(ValueError, match="radius"):
        CircleTrajectory([0, 0], -1.0, 1.0)
    with pytest.raises(ValueError, match="rate"):
        CircleTrajectory([0, 0], 1.0, np.nan)


def _harmonic(rng, m=3, K=3):
    from safl.systems.tasks.trajectories import HarmonicTaskTrajectory

    return HarmonicTaskTrajectory(
        rng.uniform(-0.5, 0.5, m),
        rng.uniform(-0.1, 0.1, (K, m)),
        rng.uniform(0.1, 3.0, (K, m)),
        rng.uniform(-3, 3, (K, m)),
    )


TIMES = [0.0, 1e-3, 0.2371, 0.5, 0.999, 1.0, 1.7, 12.345]


def test_evaluate_into_equals_the_numpy_evaluate(rng):
    """The drive's float path (``evaluate_into``) against the numpy oracle ``evaluate``, for
    harmonics (K = 3), the smooth start (inside and after the blend) and the pose path (both
    orientation kinds that move); negative control: a start 1e-12 m off is caught."""
    from safl.models.scenarios.schema import OrientationScenario
    from safl.systems.tasks.pose_trajectories import OrientationPath, PoseTrajectory
    from safl.systems.tasks.trajectories import SmoothStart

    harmonic = _harmonic(rng)
    x_s = rng.uniform(-0.5, 0.5, 3)
    seed = int(rng.integers(2**31))
    smooth = SmoothStart(_harmonic(np.random.default_rng(seed)), x_s, 1.0)
    Q_s = rng.normal(size=4)
    Q_s /= np.linalg.norm(Q_s)
    poses = [
        PoseTrajectory(
            SmoothStart(_harmonic(rng, K=1), x_s, 1.0),
            OrientationPath(
                OrientationScenario(kind="tool_axis", axis_E=[0.0, 0.6, 0.8], amplitude_rad=0.4, rate=0.7, phase=0.3),
                Q_s,
                smooth_start_s=1.0,
            ),
        ),
        PoseTrajectory(
            _harmonic(rng, K=2),
            OrientationPath(
                OrientationScenario(kind="target", quaternion_wxyz=[0.5, 0.5, -0.5, 0.5], start_s=0.5, duration_s=2.0),
                Q_s,
            ),
        ),
    ]
    for traj in (harmonic, smooth, *poses):
        out = np.full(sum(a.size for a in traj.evaluate(0.0)), np.nan)
        for t in TIMES:
            traj.evaluate_into(t, out)
            np.testing.assert_allclose(out, np.concatenate(traj.evaluate(t)), rtol=1e-15, atol=1e-16)
    shifted = SmoothStart(_harmonic(np.random.default_rng(seed)), x_s + 1e-12, 1.0)  # the negative control
    out = np.empty(9)
    shifted.evaluate_into(0.5, out)
    with pytest.raises(AssertionError):
        np.testing.assert_allclose(out, np.concatenate(smooth.evaluate(0.5)), rtol=1e-15, atol=1e-16)


def test_the_pose_source_in_floats_equals_the_diagram_of_cxx_sines(rng):
    """``PoseTrajectory(in_floats=True)`` (one Python system, the sampled loops') against the
    diagram of C++ ``Sine`` blocks, blend and assembler (``in_floats=False``) and the numpy
    ``evaluate``, during and after the smooth start (round-off: the two ``sin``); negative
    control: the float source read 1 ms late is caught."""
    from safl.models.scenarios.schema import OrientationScenario
    from safl.systems.tasks.pose_trajectories import OrientationPath, PoseTrajectory
    from safl.systems.tasks.trajectories import SmoothStart

    seed, x_s = int(rng.integers(2**31)), rng.uniform(-0.5, 0.5, 3)
    cfg = OrientationScenario(kind="tool_axis", axis_E=[0.0, 0.6, 0.8], amplitude_rad=0.4, rate=0.7, phase=0.3)

    def pose(in_floats):
        position = SmoothStart(_harmonic(np.random.default_rng(seed), K=2), x_s, 1.0)
        return PoseTrajectory(position, OrientationPath(cfg, [1.0, 0.0, 0.0, 0.0], 1.0), in_floats=in_floats)

    fast, cxx = pose(True), pose(False)
    assert len(fast.GetSystems()) == 1 and len(cxx.GetSystems()) == 2
    for t in TIMES:
        y_fast, y_cxx = output(fast, t), output(cxx, t)
        np.testing.assert_allclose(y_fast, y_cxx, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(y_fast, np.concatenate(fast.evaluate(t)), rtol=1e-15, atol=1e-16)
    with pytest.raises(AssertionError):
        np.testing.assert_allclose(output(fast, 0.501), output(cxx, 0.5), rtol=1e-14, atol=1e-15)


def test_the_compiled_orientation_path_is_its_scalar_formula(rng):
    """``OrientationPath.evaluate`` (the compiled ``orientation_into``) against its formula from
    ``OrientationPath.angle`` (Python scalars): ``Q_d = Q_s (x) [cos(phi/2), sin(phi/2) k]``
    normalized, ``omega_d = phi' axis_W``, ``alpha_d = phi'' axis_W``, for the three kinds, inside
    and after their blends; negative control: the angle read 1 ms late is caught."""
    from safl.models.scenarios.schema import OrientationScenario
    from safl.systems.tasks.pose_trajectories import OrientationPath

    Q_s = rng.normal(size=4)
    Q_s /= np.linalg.norm(Q_s)
    paths = [
        OrientationPath(OrientationScenario(kind="hold"), Q_s),
        OrientationPath(
            OrientationScenario(kind="target", quaternion_wxyz=[0.5, 0.5, -0.5, 0.5], start_s=0.5, duration_s=2.0), Q_s
        ),
        OrientationPath(
            OrientationScenario(kind="tool_axis", axis_E=[0.0, 0.6, 0.8], amplitude_rad=0.4, rate=0.7, phase=0.3),
            Q_s,
            smooth_start_s=1.0,
        ),
    ]

    def hamilton(a, b):  # [w, x, y, z] product, written here (not the package's)
        return np.concatenate([[a[0] * b[0] - a[1:] @ b[1:]], a[0] * b[1:] + b[0] * a[1:] + np.cross(a[1:], b[1:])])

    def formula(path, t):
        phi, dphi, ddphi = path.angle(t)
        Q = hamilton(path.Q_start, np.concatenate([[np.cos(phi / 2)], np.sin(phi / 2) * path.k]))
        return Q / np.linalg.norm(Q), dphi * path.axis_W, ddphi * path.axis_W

    for path in paths:
        for t in (0.0, 0.3, 0.75, 1.4, 2.9, 4.0):
            for got, want in zip(path.evaluate(t), formula(path, t)):
                np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14)
    late = formula(paths[2], 0.301)  # the negative control
    with pytest.raises(AssertionError):
        for got, want in zip(paths[2].evaluate(0.3), late):
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14)
