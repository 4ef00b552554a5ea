"""The scenario block ``robot_interface``: the drive's safety layer and the simulated station.

It imports only :mod:`safl.systems.checks` (the one error type), so that :mod:`safl.models.scenarios.schema` can
hold it in :class:`~safl.models.scenarios.schema.Scenario`. Every field has a stated default; the
Panda values are Franka's published ones (the "Robot and interface specifications" of the
Franka Control Interface documentation) and drake-franka-driver's (its ``franka_driver.cc``):

- joint torque limits ``tau_max = [87, 87, 87, 87, 12, 12, 12]`` N m and torque-rate limit
  ``1000`` N m/s per joint (libfranka's ``kMaxTorqueRate``; 1 N m per 1 ms cycle);
- joint position limits: taken from the model (the URDF carries Franka's values);
- damping gains ``k_d = [37.5, 50, 37.5, 25, 5, 3.75, 2.5]`` N m s/rad: the driver's
  ``SetGainsForJointStiffnessErrorToTorque`` values, which its torque mode applies as
  ``-k_d qdot`` when a command has expired;
- ``expire_s = 0.1``: the driver's ``--expire_sec`` default;
- torque low-pass cut-off ``100`` Hz: libfranka's ``kDefaultCutoffFrequency`` (the driver's
  torque mode passes its ``--low_pass_freq`` flag instead, default 30 Hz; set
  ``station_torque_cutoff_hz: 30`` to model that).

NOTE: no ``from __future__ import annotations`` (``yaml_load_typed`` reads the field types).
"""

import dataclasses as dc
import math
import re
from typing import List, Optional

import numpy as np
from safl.systems.checks import _fail

#: Franka Panda joint torque limits [N m] (FCI specifications)
PANDA_TORQUE_LIMITS_NM = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
#: Franka Panda torque-rate limit [N m/s] per joint (libfranka ``kMaxTorqueRate``)
PANDA_TORQUE_RATE_LIMIT_NM_S = 1000.0
#: drake-franka-driver's damping gains ``k_d`` [N m s/rad] (torque mode, expired command)
PANDA_DAMPING_KD = (37.5, 50.0, 37.5, 25.0, 5.0, 3.75, 2.5)


@dc.dataclass
class RobotInterfaceConfig:
    """The LCM robot interface of ``safl drive`` / ``safl station`` (module docstring).

    Attributes:
        status_channel, command_channel: LCM channels of ``lcmt_panda_status`` and
            ``lcmt_panda_command`` (drake-franka-driver's defaults): a letter, then letters,
            digits or ``_``, at most 63 characters; with the iiwa messages the defaults become
            ``IIWA_STATUS`` / ``IIWA_COMMAND`` (Drake's manipulation station's).
        messages: ``panda`` (``lcmt_panda_status`` / ``lcmt_panda_command``, joints by name),
            ``iiwa`` (Drake's generic ``lcmt_iiwa_status`` / ``lcmt_iiwa_command`` in torque-only
            mode: ``n`` joints in the order of ``joint_names``) or ``auto`` (the Panda's for an arm
            whose driven joints are Panda joints, else iiwa).
        joint_names: the joints of the iiwa messages, in message order (the messages carry no
            names); empty = the arm's driven joints, base to tip; given, it must be exactly
            that order (checked against the URDF).
        torque_limits_Nm: per-joint torque limit of the drive's command [N m], one per
            joint; empty = the Panda's published values (:data:`PANDA_TORQUE_LIMITS_NM`) with the
            Panda messages, the URDF's effort limits with the iiwa messages; the command is
            clipped to it.
        torque_rate_limit_Nm_s: largest change of a commanded torque per second [N m/s]
            (the Panda's 1000 N m/s); the drive limits its command to it.
        damping_kd: ``k_d`` of a stop's damping command ``-k_d qdot`` [N m s/rad] (and of
            the station's expired-command damping), one per joint; empty = the driver's
            (:data:`PANDA_DAMPING_KD`) with the Panda messages, the controller's ``gains.K_r``
            with the iiwa messages.
        stop_damping_s: how long a stop sends the damping command [s] (then silence:
            the robot's brakes and its own controller take over), in ``(0, 0.5]``.
        watchdog_utime_gap_s: a stop when two consecutive statuses are further apart on
            the robot's clock (``utime``) [s].
        watchdog_timeout_s: a stop when no status has arrived for this long (wall clock) [s].
        first_status_timeout_s: the drive gives up (exit 1) when no status arrives for this
            long after it starts [s].
        joint_limit_margin_rad: a stop when a joint comes closer than this to its position
            limit (from the model) [rad].
        workspace_radius_m: a stop when the task point leaves the ball of this radius about
            the first measured task point [m].
        robot_gravity_compensation: the robot adds gravity compensation to the command
            (libfranka's convention: torques "without gravity and friction"); the drive then
            adds none. ``false``: the station applies the command as the total joint torque
            (drake-franka-driver's ``--remove_gravity_compensation``), and the drive's stop
            command adds its model's gravity torque.
        station_expire_s: the station drops a command whose ``utime`` is further than this
            from its current status [s] and applies damping instead.
        station_torque_cutoff_hz: first-order low-pass of the applied torque [Hz]
            (libfranka's ``lowpassFilter``); 0 = off (must stay below 500 Hz, the Nyquist
            rate at 1 kHz).
        station_torque_rate_limit: the station limits the torque rate to
            ``torque_rate_limit_Nm_s`` (libfranka's ``limitRate``).
        certified_radius_m: the radius of ``|z| = |[e; r]|`` certified offline for this
            scenario (e.g. the a-posteriori bound of ``safl check-lyapunov``) [m]; the drive's
            premise monitor (``safl.systems.monitors.premises``) counts the cycles beyond it from
            ``certified_after_s`` on; 0 = none.
        certified_after_s: robot time from which the radius holds [s] (the bound is ultimate:
            it holds once the transient is over; the default is the metrics' 10 s transient).
        monitor_stop_after_s: a (damped) stop when a premise of the proof (torque within its
            limits, estimates in their set, ``sigma_min(J)`` above its guard, ``|z|`` within
            ``certified_radius_m``) has failed continuously for longer than this [s]; 0 = the
            monitor only reports.
        station_max_stale_cycles: the station (the robot) stops, damped, after this many consecutive
            cycles without a fresh command (libfranka's rule: 20; its ``communication_constraints_violation``
            reflex); 0 = off.
        target_channel: the channel of streamed targets (:mod:`safl.systems.robot_interface.target_client`);
            given, they replace the scenario's trajectory as the controller's desired input
            (``safl drive --targets CHANNEL``); empty = the scenario's trajectory.
        target_max_distance_m: each target is clipped to this distance from the measured task point [m].
        target_max_angle_rad: each pose target's orientation is clipped to this angle from the measured
            hand orientation [rad].
        target_max_speed_m_s, target_max_acceleration_m_s2, target_max_jerk_m_s3: bounds of the
            interpolated position, per coordinate (Franka's Cartesian limits are 1.7 m/s, 13 m/s^2,
            6500 m/s^3; the defaults stay well below).
        target_max_rate_rad_s, target_max_angular_acceleration_rad_s2, target_max_angular_jerk_rad_s3:
            the same for the orientation's rotation vector (Franka: 2.5 rad/s, 25 rad/s^2, 12500 rad/s^3).
        target_interpolator: ``jerk-limited`` (this package's follower, numpy) or ``ruckig`` (ruckig's
            time-optimal online generator, the optional extra ``safl[ruckig]``).
        target_bandwidth_rad_s: the jerk-limited follower's triple pole ``p`` [rad/s] (``3 p T <= 1``).
        target_hold_s: after the current target expired with no newer one, the drive holds for this
            long [s], then stops (damped, one line).
    """

    status_channel: str = "PANDA_STATUS"
    command_channel: str = "PANDA_COMMAND"
    messages: str = "auto"
    joint_names: List[str] = dc.field(default_factory=list)
    torque_limits_Nm: List[float] = dc.field(default_factory=list)
    torque_rate_limit_Nm_s: float = PANDA_TORQUE_RATE_LIMIT_NM_S
    damping_kd: List[float] = dc.field(default_factory=list)
    stop_damping_s: float = 0.5
    watchdog_utime_gap_s: float = 0.02
    watchdog_timeout_s: float = 0.05
    first_status_timeout_s: float = 5.0
    joint_limit_margin_rad: float = 0.05
    workspace_radius_m: float = 0.3
    robot_gravity_compensation: bool = True
    station_expire_s: float = 0.1
    station_torque_cutoff_hz: float = 100.0
    station_torque_rate_limit: bool = True
    certified_radius_m: float = 0.0
    certified_after_s: float = 10.0
    monitor_stop_after_s: float = 0.0
    station_max_stale_cycles: int = 20
    target_channel: str = ""
    target_max_distance_m: float = 0.05
    target_max_angle_rad: float = 0.3
    target_max_speed_m_s: float = 0.25
    target_max_acceleration_m_s2: float = 2.5
    target_max_jerk_m_s3: float = 100.0
    target_max_rate_rad_s: float = 0.5
    target_max_angular_acceleration_rad_s2: float = 5.0
    target_max_angular_jerk_rad_s3: float = 200.0
    target_interpolator: str = "jerk-limited"
    target_bandwidth_rad_s: float = 20.0
    target_hold_s: float = 0.5


def _bad(field: str, message: str):
    # the one error type (systems/checks.py): one line naming the field
    _fail(f"robot_interface.{field}", message)


def _positive(field: str, value, hi: float = math.inf, unit: str = "", closed_hi: bool = True) -> None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0
    ok = ok and (value <= hi if closed_hi else value < hi)
    if not ok:
        top = "inf)" if hi == math.inf else (f"{hi:g}]" if closed_hi else f"{hi:g})")
        _bad(field, f"must be a finite number in (0, {top} {unit}, got {value!r}".replace("  ", " "))


def torque_limits(c: RobotInterfaceConfig, default=PANDA_TORQUE_LIMITS_NM) -> np.ndarray:
    """``torque_limits_Nm`` as an array [N m] (empty: ``default``, the Panda's)."""
    return np.asarray(c.torque_limits_Nm if len(c.torque_limits_Nm) else default, dtype=float)


def damping_gains(c: RobotInterfaceConfig, default=PANDA_DAMPING_KD) -> np.ndarray:
    """``damping_kd`` as an array [N m s/rad] (empty: ``default``, drake-franka-driver's)."""
    return np.asarray(c.damping_kd if len(c.damping_kd) else default, dtype=float)


_CHANNEL = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,62}")


def validate_robot_interface(c: RobotInterfaceConfig, num_joints: Optional[int] = None) -> None:
    """Checks every field of ``c`` for a robot with ``num_joints`` driven joints (a per-joint
    list has ``num_joints`` entries or none: the Panda's values; ``safl drive`` and ``safl
    station`` run the Panda only); raises ``ValueError`` with one line naming the field and
    its valid range."""
    for name in ("status_channel", "command_channel"):
        v = getattr(c, name)
        if not isinstance(v, str) or not _CHANNEL.fullmatch(v):
            _bad(name, f"expected a channel name (a letter, then letters, digits or _; at most 63), got {v!r}")
    if c.messages not in ("auto", "panda", "iiwa"):
        _bad("messages", f"expected auto, panda or iiwa, got {c.messages!r}")
    if not isinstance(c.joint_names, (list, tuple)) or not all(isinstance(n, str) and n for n in c.joint_names):
        _bad("joint_names", f"expected a list of joint names (or []: the arm's), got {c.joint_names!r}")
    if c.status_channel == c.command_channel:
        _bad("command_channel", f"must differ from status_channel, both are {c.status_channel!r}")
    for name in ("torque_limits_Nm", "damping_kd"):
        v = getattr(c, name)
        if not isinstance(v, (list, tuple)) or (num_joints is not None and len(v) not in (num_joints, 0)):
            _bad(name, f"expected {num_joints} entries (one per driven joint) or [] (the Panda's), got {v!r}")
        for i, x in enumerate(v):
            _positive(f"{name}[{i}]", x, 1e4)
    _positive("torque_rate_limit_Nm_s", c.torque_rate_limit_Nm_s, 1e6, "N m/s")
    _positive("stop_damping_s", c.stop_damping_s, 0.5, "s")
    _positive("watchdog_utime_gap_s", c.watchdog_utime_gap_s, 10.0, "s")
    _positive("watchdog_timeout_s", c.watchdog_timeout_s, 10.0, "s")
    _positive("first_status_timeout_s", c.first_status_timeout_s, 3600.0, "s")
    _positive("joint_limit_margin_rad", c.joint_limit_margin_rad, 1.0, "rad")
    _positive("workspace_radius_m", c.workspace_radius_m, 5.0, "m")
    _positive("station_expire_s", c.station_expire_s, 10.0, "s")
    f = c.station_torque_cutoff_hz
    if isinstance(f, bool) or not (isinstance(f, (int, float)) and math.isfinite(f) and 0 <= f < 500):
        _bad("station_torque_cutoff_hz", f"must be a finite number in [0, 500) Hz (0 = off), got {f!r}")
    for name, hi in (("certified_radius_m", 10.0), ("certified_after_s", 1e4), ("monitor_stop_after_s", 10.0)):
        v = getattr(c, name)
        if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v <= hi):
            _bad(name, f"must be a finite number in [0, {hi:g}] (0 = off), got {v!r}")
    n = c.station_max_stale_cycles
    if isinstance(n, bool) or not isinstance(n, int) or not 0 <= n <= 10000:
        _bad("station_max_stale_cycles", f"must be an integer in [0, 10000] (0 = off), got {n!r}")
    if not isinstance(c.target_channel, str) or (c.target_channel and not _CHANNEL.fullmatch(c.target_channel)):
        _bad("target_channel", f"expected a channel name or '' (the scenario's trajectory), got {c.target_channel!r}")
    if c.target_channel in (c.status_channel, c.command_channel):
        _bad("target_channel", f"must differ from status_channel and command_channel, got {c.target_channel!r}")
    if c.target_interpolator not in ("jerk-limited", "ruckig"):
        _bad("target_interpolator", f"expected jerk-limited or ruckig, got {c.target_interpolator!r}")
    if c.target_interpolator == "ruckig" and c.target_channel:
        import importlib.util

        if importlib.util.find_spec("ruckig") is None:
            _bad("target_interpolator", "ruckig needs the optional extra (pip install 'safl[ruckig]')")
    for name, hi, unit in (
        ("target_max_distance_m", 1.0, "m"),
        ("target_max_angle_rad", math.pi, "rad"),
        ("target_max_speed_m_s", 1.7, "m/s"),
        ("target_max_acceleration_m_s2", 13.0, "m/s^2"),
        ("target_max_jerk_m_s3", 6500.0, "m/s^3"),
        ("target_max_rate_rad_s", 2.5, "rad/s"),
        ("target_max_angular_acceleration_rad_s2", 25.0, "rad/s^2"),
        ("target_max_angular_jerk_rad_s3", 12500.0, "rad/s^3"),
        ("target_bandwidth_rad_s", 1.0 / (3.0 * 1e-3), "rad/s"),
        ("target_hold_s", 10.0, "s"),
    ):
        _positive(name, getattr(c, name), hi, unit)
    for name in ("robot_gravity_compensation", "station_torque_rate_limit"):
        if not isinstance(getattr(c, name), bool):
            _bad(name, f"expected true or false, got {getattr(c, name)!r}")
