"""m-D trajectory sources: closed forms written here, finite differences of ``evaluate``, the
Drake output port against ``evaluate``, and the smooth start's C2 joins."""

import numpy as np
import pytest
from safl.systems.tasks.trajectories import (
    CircleTrajectory,
    FigureEightTrajectory,
    LissajousTrajectory,
    PlaneCircleTrajectory,
    SmoothStart,
    quintic_blend,
)

H = 1e-5
FD_ATOL = 1e-8


def port(system, t):
    ctx = system.CreateDefaultContext()
    ctx.SetTime(t)
    return system.get_output_port_desired_trajectory().Eval(ctx)


def random_plane(rng, m=3):
    Q, _ = np.linalg.qr(rng.normal(size=(m, m)))
    return Q[:, 0], Q[:, 1]


def check_derivatives(traj, times, atol=FD_ATOL):
    for t in times:
        x, v, a = traj.evaluate(t)
        xp, vp, _ = traj.evaluate(t + H)
        xm, vm, _ = traj.evaluate(t - H)
        np.testing.assert_allclose((xp - xm) / (2 * H), v, rtol=0, atol=atol)
        np.testing.assert_allclose((vp - vm) / (2 * H), a, rtol=0, atol=atol)
        np.testing.assert_allclose(port(traj, t), np.concatenate([x, v, a]), rtol=0, atol=1e-14)


def test_plane_circle_3d(rng):
    u, v = random_plane(rng)
    c, R, w, ph = np.array([0.4, -0.1, 0.5]), 0.05, 0.5, 0.3
    traj = PlaneCircleTrajectory(c, u, v, R, w, ph)
    n = np.cross(u, v)
    for t in rng.uniform(0, 20, 8):
        x, xd, xdd = traj.evaluate(t)
        a = w * t + ph
        np.testing.assert_allclose(x, c + R * (np.cos(a) * u + np.sin(a) * v), atol=1e-15)
        assert np.linalg.norm(x - c) == pytest.approx(R, abs=1e-15)
        assert abs((x - c) @ n) < 1e-15 and abs(xd @ n) < 1e-15  # stays in its plane
        np.testing.assert_allclose(xd @ (x - c), 0.0, atol=1e-15)  # tangent
        np.testing.assert_allclose(xdd, -(w**2) * (x - c), atol=1e-15)  # centripetal
    check_derivatives(traj, rng.uniform(0, 20, 5))
    # in the x-y plane it is the planar CircleTrajectory in its first two coordinates
    flat = PlaneCircleTrajectory([0.6, 0.2, 0.0], [1, 0, 0], [0, 1, 0], R, w, ph)
    np.testing.assert_allclose(
        port(flat, 1.7)[[0, 1, 3, 4, 6, 7]], port(CircleTrajectory([0.6, 0.2], R, w, ph), 1.7), atol=1e-15
    )


def test_lissajous_and_figure_eight(rng):
    c, A, w, ph = (
        np.array([0.5, 0.0, 0.4]),
        np.array([0.05, 0.04, 0.02]),
        np.array([0.5, 1.0, 1.5]),
        np.array([0, 1, 2.0]),
    )
    lis = LissajousTrajectory(c, A, w, ph)
    for t in rng.uniform(0, 30, 5):
        np.testing.assert_allclose(lis.evaluate(t)[0], c + A * np.sin(w * t + ph), atol=1e-15)
        np.testing.assert_allclose(lis.evaluate(t)[2], -A * w**2 * np.sin(w * t + ph), atol=1e-15)
    check_derivatives(lis, rng.uniform(0, 30, 5))
    u, v = random_plane(rng)
    fig = FigureEightTrajectory(c, u, v, 0.06, 0.03, 0.4, 0.2)
    for t in rng.uniform(0, 30, 5):
        th = 0.4 * t + 0.2
        np.testing.assert_allclose(
            fig.evaluate(t)[0], c + 0.06 * np.sin(th) * u + 0.03 * np.sin(2 * th) * v, atol=1e-15
        )
    # it passes through its centre twice per period (theta = 0 and pi), in opposite directions along v
    t0, t1 = -0.2 / 0.4, (np.pi - 0.2) / 0.4
    np.testing.assert_allclose(fig.evaluate(t0)[0], c, atol=1e-15)
    np.testing.assert_allclose(fig.evaluate(t1)[0], c, atol=1e-15)
    check_derivatives(fig, rng.uniform(0, 30, 5))


def test_quintic_blend_endpoints():
    s0, s1 = quintic_blend(0.0), quintic_blend(1.0)
    np.testing.assert_allclose(s0, [0, 0, 0], atol=0)
    np.testing.assert_allclose(s1, [1, 0, 0], atol=1e-14)
    tau = np.linspace(0.05, 0.95, 19)
    s, ds, dds = quintic_blend(tau)
    np.testing.assert_allclose(ds, (quintic_blend(tau + H)[0] - quintic_blend(tau - H)[0]) / (2 * H), atol=1e-9)
    np.testing.assert_allclose(dds, (quintic_blend(tau + H)[1] - quintic_blend(tau - H)[1]) / (2 * H), atol=1e-8)


def test_smooth_start_is_c2_and_starts_at_rest(rng):
    u, v = random_plane(rng)
    ref = PlaneCircleTrajectory([0.4, 0.0, 0.5], u, v, 0.05, 0.5)
    x0 = np.array([0.45, 0.03, 0.47])  # not on the circle
    T = 1.5
    traj = SmoothStart(ref, x0, T)
    x, xd, xdd = traj.evaluate(0.0)
    np.testing.assert_allclose(x, x0, atol=0)
    np.testing.assert_allclose(xd, 0.0, atol=0)
    np.testing.assert_allclose(xdd, 0.0, atol=0)
    # closed form of the blend, written out
    for t in rng.uniform(0, T, 5):
        tau = t / T
        s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
        xr = ref.evaluate(t)[0]
        np.testing.assert_allclose(traj.evaluate(t)[0], x0 + s * (xr - x0), atol=1e-15)
    # C2 at T: left limits equal the reference
    left = traj.evaluate(T - 1e-9)
    right = ref.evaluate(T)
    for a, b, tol in zip(left, right, (1e-9, 1e-8, 1e-6)):
        np.testing.assert_allclose(a, b, atol=tol)
    check_derivatives(traj, np.concatenate([rng.uniform(0.01, T - 0.01, 5), [T + 0.5, 4.0]]), atol=1e-7)
    for t in (0.0, 0.3, T + 0.1):  # the port (LeafSystem fed by the C++ diagram) = evaluate
        np.testing.assert_allclose(port(traj, t), np.concatenate(traj.evaluate(t)), atol=1e-15)


def test_negative_control_cubic_blend_is_not_c2(monkeypatch, rng):
    """The same checks catch a cubic smoothstep (s'' != 0 at the ends): an acceleration jump."""
    import safl.systems.tasks.trajectories as tr

    monkeypatch.setattr(
        tr,
        "quintic_blend",
        lambda tau: (3 * np.clip(tau, 0, 1) ** 2 - 2 * np.clip(tau, 0, 1) ** 3, 6 * tau * (1 - tau), 6 - 12 * tau),
    )
    ref = PlaneCircleTrajectory([0.4, 0.0, 0.5], [1, 0, 0], [0, 0, 1], 0.05, 0.5)
    traj = SmoothStart(ref, [0.45, 0.03, 0.47], 1.5)
    assert np.linalg.norm(traj.evaluate(0.0)[2]) > 1e-2


def test_bad_inputs():
    with pytest.raises(ValueError, match="axis_u"):
        PlaneCircleTrajectory([0, 0, 0], [1, 1, 0], [0, 0, 1], 0.1, 1.0)
    with pytest.raises(ValueError, match="orthogonal"):
        PlaneCircleTrajectory([0, 0, 0], [1, 0, 0], [np.sqrt(0.5), np.sqrt(0.5), 0], 0.1, 1.0)
    with pytest.raises(ValueError, match="axis_v"):
        PlaneCircleTrajectory([0, 0, 0], [1, 0, 0], [0, 1], 0.1, 1.0)
    with pytest.raises(ValueError, match="radius"):
        PlaneCircleTrajectory([0, 0, 0], [1, 0, 0], [0, 1, 0], 0.0, 1.0)
    with pytest.raises(ValueError, match="rate"):
        PlaneCircleTrajectory([0, 0, 0], [1, 0, 0], [0, 1, 0], 0.1, np.inf)
    with pytest.raises(ValueError, match="amplitude"):
        LissajousTrajectory([0, 0, 0], [0.1, -0.1, 0.1], [1, 2, 3])
    with pytest.raises(ValueError, match="frequency"):
        LissajousTrajectory([0, 0, 0], [0.1, 0.1, 0.1], [1, 2])
    with pytest.raises(ValueError, match="half_height"):
        FigureEightTrajectory([0, 0, 0], [1, 0, 0], [0, 1, 0], 0.1, -1, 1.0)
    ref = LissajousTrajectory([0, 0, 0], [0.1, 0.1, 0.1], [1, 2, 3])
    with pytest.raises(ValueError, match="T_blend"):
        SmoothStart(ref, [0, 0, 0], 0.0)
    with pytest.raises(ValueError, match="x_start"):
        SmoothStart(LissajousTrajectory([0, 0, 0], [0.1, 0.1, 0.1], [1, 2, 3]), [0, 0], 1.0)
    with pytest.raises(ValueError, match="trajectory"):
        SmoothStart(object(), [0, 0, 0], 1.0)
