r"""Streamed targets on the drive: clip, interpolate to 1 kHz with bounded velocity, acceleration
and jerk, hold and stop when they expire.

With ``robot_interface.target_channel`` set, :class:`TargetSource` replaces the scenario's
trajectory as the controller's ``desired`` input (``safl drive --targets CHANNEL``). Per status at
robot time ``t`` (:meth:`TargetSource.evaluate`):

1. the newest accepted target (:func:`~safl.systems.robot_interface.target_client.decode_target`;
   refusals are counted by reason, one line for the first of each) is clipped to
   ``target_max_distance_m`` of the measured task point (and ``target_max_angle_rad`` of the
   measured hand orientation), as franka_ros' and serl's impedance controllers clip their goals;
2. the goal moves from where it was to the clipped target along a straight line (a slerp for the
   orientation) over the interval between the last two targets' sender times (a first-order hold
   one sample late, as deoxys and Polymetis interpolate their 20-100 Hz goals at 1 kHz);
3. :class:`JerkLimitedFollower` follows the goal: a triple pole at ``target_bandwidth_rad_s``,

   .. math:: \dddot x = p^3 (g - x) - 3 p^2 \dot x - 3 p \ddot x

   written as nested saturations (``v_ref``, then ``a_ref``, then the jerk) and the jerk clamped to
   the set that keeps ``|xdot| <= V``, ``|xddot| <= A``, ``|dddot x| <= J`` at every sample (and
   after braking the acceleration to zero at ``J``). The jerk is constant over a period and
   integrated exactly, so ``x_d``, ``xdot_d``, ``xddot_d`` (inputs of the fuzzy network) are
   consistent to rounding;
4. the orientation runs the same follower on the rotation vector of ``R_goal R_d^T`` (a chart
   centred at the current ``R_d``, re-centred every period: there its rate is ``omega_d``), then
   ``R_d <- exp(phi) R_d``; quaternion signs drop out (``Q`` and ``-Q`` give the same chart point);
5. when the current target is void (its ``expiry_utime`` passed on the drive's clock) and no newer
   one has come, the goal holds where the interpolation is; after ``target_hold_s`` more the source
   reports a stop cause (the drive's damped stop, one line).

Before the first target the source holds the first measured pose.
"""

from __future__ import annotations

import math
import time

import numpy as np
from safl.systems.robot_interface.lcm import PANDA_PERIOD_S
from safl.systems.robot_interface.target_client import KIND_POSE, TargetRefused, decode_target
from safl.systems.tasks.pose import quaternion_conjugate, quaternion_multiply, rotation_to_quaternion


# ------------------------------------------------------------------ quaternions (numpy, [w, x, y, z])
def q_log(q: np.ndarray) -> np.ndarray:
    """The rotation vector ``phi`` [rad] (3,) of the unit quaternion ``q``, the short way
    (``|phi| <= pi``: ``q`` and ``-q`` give the same vector)."""
    q = q if q[0] >= 0 else -q
    s = math.sqrt(float(q[1:] @ q[1:]))
    if s < 1e-12:
        return 2.0 * q[1:]
    return (2.0 * math.atan2(s, q[0]) / s) * q[1:]


def q_exp(phi: np.ndarray) -> np.ndarray:
    """The unit quaternion of the rotation vector ``phi`` [rad]."""
    a = math.sqrt(float(phi @ phi))
    if a < 1e-12:
        q = np.concatenate([[1.0], 0.5 * phi])
        return q / np.linalg.norm(q)
    return np.concatenate([[math.cos(0.5 * a)], (math.sin(0.5 * a) / a) * phi])


# ------------------------------------------------------------------ the jerk-limited follower
class JerkLimitedFollower:
    """An online generator: ``(x, v, a)`` follows a goal with ``|v| <= V``, ``|a| <= A``,
    ``|j| <= J`` per coordinate (module docstring, step 3).

    Args:
        V, A, J: the bounds per coordinate, shape ``(n,)`` (or scalars) [unit/s, /s^2, /s^3].
        bandwidth: the triple pole ``p`` [rad/s].
        period_s: the step ``T`` [s].
    """

    def __init__(self, V, A, J, bandwidth: float, period_s: float, n: int):
        self.V, self.A, self.J = (np.broadcast_to(np.asarray(b, float), (n,)).copy() for b in (V, A, J))
        if not (np.all(self.V > 0) and np.all(self.A > 0) and np.all(self.J > 0)):
            raise ValueError("JerkLimitedFollower: V, A and J must be positive")
        if not (bandwidth > 0 and period_s > 0 and 3 * bandwidth * period_s <= 1):
            raise ValueError(f"bandwidth: need 0 < 3 p T <= 1, got p = {bandwidth}, T = {period_s}")
        self.p, self.T, self.n = float(bandwidth), float(period_s), n

    def jerk(self, x: np.ndarray, v: np.ndarray, a: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """The jerk of the next period (constant over it) [unit/s^3], per coordinate:

        - ``v_ref = sign(e) min(p |e| / 3, V, sqrt(A |e|))``, ``a_ref = clip(p (v_ref - v), +-A)``,
          the wanted ``a1 = a + T clip(3 p (a_ref - a), +-J)`` (the triple pole in nested saturations);
        - ``a1`` clamped to ``[lo, hi]``: ``|a1| <= A``, ``|a1 - a| <= J T``, the next velocity
          ``v1 = v + T (a + a1) / 2`` within ``+-V``, and ``v1 + a1 |a1| / (2 J)`` (the velocity once
          ``a1`` is braked to zero at ``J``) within ``+-V``: the largest such ``a1`` solves
          ``a1 T / 2 + a1 |a1| / (2 J) = c``, ``c = V - v - a T / 2``, in closed form
          ``sign(c) J (sqrt(T^2 / 4 + 2 |c| / J) - T / 2)``. Braking at ``J`` always keeps these
          (the set is invariant), so ``lo <= hi`` from any state the follower itself reached.

        Plain floats per coordinate (a few microseconds for 3; numpy's per-call overhead is larger)."""
        p, T = self.p, self.T
        out = np.empty(self.n)
        for i in range(self.n):
            V, A, J = self.V[i], self.A[i], self.J[i]
            xi, vi, ai = float(x[i]), float(v[i]), float(a[i])
            e = float(goal[i]) - xi
            m = min(abs(e) * (p / 3.0), V, math.sqrt(A * abs(e)))
            v_ref = m if e > 0 else -m
            a_ref = min(max(p * (v_ref - vi), -A), A)
            a_des = ai + T * min(max(3.0 * p * (a_ref - ai), -J), J)
            c = V - vi - 0.5 * T * ai
            d = V + vi + 0.5 * T * ai
            q = 0.25 * T * T
            up = math.copysign(J * (math.sqrt(q + 2.0 * abs(c) / J) - 0.5 * T), c)
            dn = math.copysign(J * (math.sqrt(q + 2.0 * abs(d) / J) - 0.5 * T), d)
            hi = min(up, (2.0 / T) * c, A, ai + J * T)
            lo = max(-dn, -(2.0 / T) * d, -A, ai - J * T)
            if lo <= hi:
                a1 = min(max(a_des, lo), hi)
            else:  # (not reached from the follower's own states: kept bounded by the jerk)
                a1 = min(max(a_des, ai - J * T), ai + J * T)
            out[i] = (a1 - ai) / T
        return out

    def step(self, x: np.ndarray, v: np.ndarray, a: np.ndarray, goal: np.ndarray, goal_v=None):
        """``(x, v, a)`` one period later (the jerk integrated exactly); ``goal_v`` is unused (the
        follower's lag is its triple pole's, ``3 / p`` of the goal's speed)."""
        T = self.T
        j = self.jerk(x, v, a, goal)
        x1 = x + T * v + (0.5 * T * T) * a + (T**3 / 6.0) * j
        v1 = v + T * a + (0.5 * T * T) * j
        return x1, v1, a + T * j


class RuckigFollower:
    """The same interface as :class:`JerkLimitedFollower` on ruckig's online generator
    (``pip install 'safl[ruckig]'``): every period a time-optimal jerk-limited trajectory from
    ``(x, v, a)`` to the goal moving at its velocity (the DOFs time-synchronized), sampled one period on.
    ``bandwidth`` is unused (ruckig is time-optimal within the bounds)."""

    def __init__(self, V, A, J, bandwidth: float, period_s: float, n: int):
        try:
            import ruckig
        except ImportError:
            raise ValueError(
                "robot_interface.target_interpolator: ruckig needs the optional extra (pip install 'safl[ruckig]')"
            ) from None
        self._ruckig = ruckig
        self.n, self.T = n, float(period_s)
        self.otg = ruckig.Ruckig(n, self.T)
        self.inp, self.out = ruckig.InputParameter(n), ruckig.OutputParameter(n)
        for name, b in (("max_velocity", V), ("max_acceleration", A), ("max_jerk", J)):
            setattr(self.inp, name, [float(x) for x in np.broadcast_to(np.asarray(b, float), (n,))])
        self.inp.target_velocity = [0.0] * n
        self.inp.target_acceleration = [0.0] * n

    def step(self, x: np.ndarray, v: np.ndarray, a: np.ndarray, goal: np.ndarray, goal_v=None):
        """``(x, v, a)`` one period later on ruckig's trajectory to ``goal`` with the goal's velocity
        ``goal_v`` (clipped to the bounds; default: at rest)."""
        inp, out = self.inp, self.out
        inp.current_position, inp.current_velocity, inp.current_acceleration = list(x), list(v), list(a)
        inp.target_position = list(goal)
        if goal_v is not None:
            vmax = inp.max_velocity
            inp.target_velocity = [min(max(float(g), -m), m) for g, m in zip(goal_v, vmax)]
        result = self.otg.update(inp, out)
        if result not in (self._ruckig.Result.Working, self._ruckig.Result.Finished):
            raise RuntimeError(f"ruckig: {result} from x = {list(x)}, v = {list(v)}, a = {list(a)}")
        return np.array(out.new_position), np.array(out.new_velocity), np.array(out.new_acceleration)


#: ``robot_interface.target_interpolator`` values
INTERPOLATORS = {"jerk-limited": JerkLimitedFollower, "ruckig": RuckigFollower}


# ------------------------------------------------------------------ the drive's source of desired
class TargetSource:
    """Streamed targets as the drive's desired trajectory (module docstring).

    Args:
        cfg: the ``robot_interface`` config (the ``target_*`` fields).
        pose_of: ``pose_of(q) -> (x (m,), Q (4,) or None)``: the measured task point in the task
            coordinates and, on a pose task, the hand's quaternion, at the drive's ``q``.
        task_axes: the task coordinates (indices of ``p_W``) of a position task.
        pose: the task is the pose (the desired vector is the 19 entries of
            :mod:`safl.systems.tasks.pose_trajectories`).
        period_s: the drive's period [s].
        clock: the clock the targets' ``utime`` and ``expiry_utime`` are on [s] (default
            ``time.time``; a lock-step test gives the robot's time).
        print_line: where the one-line notices go.
    """

    def __init__(self, cfg, pose_of, task_axes, pose: bool, period_s: float, clock=None, print_line=None):
        self.cfg = cfg
        self.pose_of = pose_of
        self.axes = list(task_axes)
        self.pose = bool(pose)
        self.T = float(period_s)
        self.clock = clock or time.time
        self.print_line = print_line or (lambda s: None)
        m = 3 if self.pose else len(self.axes)
        p = cfg.target_bandwidth_rad_s
        follower = INTERPOLATORS[getattr(cfg, "target_interpolator", "jerk-limited")]
        self.follower = follower(
            cfg.target_max_speed_m_s, cfg.target_max_acceleration_m_s2, cfg.target_max_jerk_m_s3, p, self.T, m
        )
        self.rotation_follower = follower(
            cfg.target_max_rate_rad_s,
            cfg.target_max_angular_acceleration_rad_s2,
            cfg.target_max_angular_jerk_rad_s3,
            p,
            self.T,
            3,
        )
        self.received = 0
        self.accepted = 0
        self.clipped = 0
        self.refused: dict[str, int] = {}
        self.holds = 0
        self.stop_cause: str | None = None
        self._pending = None
        self._last_utime = None
        self._started = False

    # -------------------------------------------------------------- messages
    def on_message(self, payload: bytes) -> None:
        """The transport's handler: decodes and checks one target; keeps the newest accepted."""
        self.received += 1
        try:
            target = decode_target(payload, int(self.clock() * 1e6))
            if (target.kind == KIND_POSE) != self.pose:
                want = "pose" if self.pose else "position"
                got = "pose" if target.kind == KIND_POSE else "position"
                raise TargetRefused("kind", f"target seq {target.seq} is a {got} target, the task needs {want}")
            if self._last_utime is not None and target.utime <= self._last_utime:
                raise TargetRefused("order", f"target seq {target.seq}: utime {target.utime} is not newer")
        except TargetRefused as err:
            n = self.refused.get(err.reason, 0)
            self.refused[err.reason] = n + 1
            if n == 0:
                self.print_line(f"safl drive: target refused ({err.reason}; counted in targets_refused): {err}")
            return
        self.accepted += 1
        self._interval = 0.0 if self._last_utime is None else (target.utime - self._last_utime) * 1e-6
        self._last_utime = target.utime
        self._pending = target

    # -------------------------------------------------------------- per status
    def start(self, q: np.ndarray, t: float) -> None:
        """Holds the measured pose at ``q`` from robot time ``t`` on (the drive's first status)."""
        x, Q = self.pose_of(q)
        self.x, self.v, self.a = np.array(x, float), np.zeros(len(x)), np.zeros(len(x))
        self.goal0 = self.goal1 = self.x.copy()
        if self.pose:
            self.Q, self.w, self.al = np.array(Q, float), np.zeros(3), np.zeros(3)
            self.Qg0 = self.Qg1 = self.Q.copy()
        self.t_goal, self.interval = t, 0.0
        self.target = None
        self.expired_at = None
        self._started = True

    def _take(self, target, q: np.ndarray, t: float) -> None:
        """Clip ``target`` to the measured pose at ``q``; the goal moves there from where it is."""
        x_m, Q_m = self.pose_of(q)
        p = np.asarray(target.p_W, float)
        g = p[:3] if self.pose else p[self.axes]
        d = g - x_m
        dist = math.sqrt(float(d @ d))
        clipped = dist > self.cfg.target_max_distance_m
        if clipped:
            g = x_m + d * (self.cfg.target_max_distance_m / dist)
        self.goal0, self.goal1 = self._goal(t), g
        if self.pose:
            Qt = np.asarray(target.Q_W, float)
            phi = q_log(quaternion_multiply(Qt, quaternion_conjugate(Q_m)))  # R_target R_measured^T, the short way
            angle = math.sqrt(float(phi @ phi))
            if angle > self.cfg.target_max_angle_rad:
                Qt = quaternion_multiply(q_exp(phi * (self.cfg.target_max_angle_rad / angle)), Q_m)
                clipped = True
            self.Qg0, self.Qg1 = self._goal_Q(t), Qt
        self.clipped += int(clipped)
        self.t_goal = t
        self.interval = min(max(self._interval, 0.0), 0.2)
        self.target = target
        self.expired_at = None

    def _s(self, t: float) -> float:
        return 1.0 if self.interval <= 0 else min(max((t - self.t_goal) / self.interval, 0.0), 1.0)

    def _goal(self, t: float) -> np.ndarray:
        return self.goal0 + self._s(t) * (self.goal1 - self.goal0)

    def _goal_velocity(self, t: float) -> np.ndarray:
        """The first-order hold's rate (zero once it reached the target)."""
        if self.interval <= 0 or t - self.t_goal >= self.interval:
            return np.zeros_like(self.goal1)
        return (self.goal1 - self.goal0) / self.interval

    def _goal_Q(self, t: float) -> np.ndarray:
        turn = q_log(quaternion_multiply(self.Qg1, quaternion_conjugate(self.Qg0)))  # Qg0 -> Qg1
        return quaternion_multiply(q_exp(self._s(t) * turn), self.Qg0)

    def _hold(self, t: float, now: float) -> None:
        """The target is void: the goal stays where the interpolation is; a stop cause after ``target_hold_s``."""
        if self.expired_at is None:
            self.expired_at = (now, t)
            self.holds += 1
            self.goal0 = self.goal1 = self._goal(t)
            if self.pose:
                self.Qg0 = self.Qg1 = self._goal_Q(t)
            self.interval = 0.0
        elif now - self.expired_at[0] >= self.cfg.target_hold_s and self.stop_cause is None:
            self.stop_cause = (
                f"targets: the last one (seq {self.target.seq}) expired at t = {self.expired_at[1]:.3f} s and none "
                f"newer came for target_hold_s = {self.cfg.target_hold_s:g} s (held, now stopping)"
            )

    def evaluate(self, t: float, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x_d, xdot_d, xddot_d)`` at robot time ``t`` with the drive's measured ``q``; on a pose
        task ``([p_d; Q_d] (7,), [v_d; omega_d] (6,), [a_d; alpha_d] (6,))``."""
        if not self._started:
            self.start(q, t)
        if self._pending is not None:
            target, self._pending = self._pending, None
            self._take(target, q, t)
        if self.target is not None:
            now = self.clock()
            if now * 1e6 >= self.target.expiry_utime:
                self._hold(t, now)
        self.x, self.v, self.a = self.follower.step(self.x, self.v, self.a, self._goal(t), self._goal_velocity(t))
        if not self.pose:
            return self.x.copy(), self.v.copy(), self.a.copy()
        phi_goal = q_log(quaternion_multiply(self._goal_Q(t), quaternion_conjugate(self.Q)))
        phi, self.w, self.al = self.rotation_follower.step(np.zeros(3), self.w, self.al, phi_goal)
        Q = quaternion_multiply(q_exp(phi), self.Q)
        self.Q = Q / np.linalg.norm(Q)
        return np.concatenate([self.x, self.Q]), np.concatenate([self.v, self.w]), np.concatenate([self.a, self.al])

    def report(self) -> dict:
        """The counts: ``targets_received``, ``_accepted``, ``_clipped``, ``_refused`` (by reason),
        ``target_holds`` (expiries held)."""
        return {
            "targets_received": self.received,
            "targets_accepted": self.accepted,
            "targets_clipped": self.clipped,
            "targets_refused": dict(self.refused),
            "target_holds": self.holds,
        }


def attach_targets(drive, transport, clock=None) -> TargetSource:
    """A :class:`TargetSource` for ``drive`` (a :class:`~safl.systems.robot_interface.drive.PandaDrive`),
    subscribed to ``robot_interface.target_channel`` on ``transport`` (the drive's own, or a
    bridge port of its own for targets), set as the drive's ``targets``."""
    plant, arm, cfg = drive.plant, drive.arm, drive.cfg
    ctx = plant.CreateDefaultContext()
    p_EP = np.asarray(arm.p_EP, float).reshape(3)
    axes = list(arm.task_axes)
    pose = bool(drive._pose)

    def pose_of(q):
        plant.SetPositions(ctx, drive._positions(q))
        X_WE = plant.CalcRelativeTransform(ctx, plant.world_frame(), arm.end_effector_frame)
        p = X_WE.multiply(p_EP)
        if not pose:
            return p[axes], None
        return p, rotation_to_quaternion(X_WE.rotation().matrix())

    source = TargetSource(cfg, pose_of, axes, pose, PANDA_PERIOD_S, clock, drive.print_line)
    transport.subscribe(cfg.target_channel, source.on_message)
    drive.targets = source
    return source
