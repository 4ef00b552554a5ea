"""Streamed targets for ``safl drive``: the message and a client that sends it (no pydrake).

A policy process streams goals at 10-100 Hz; the drive (:mod:`safl.systems.robot_interface.targets`)
clips each one to a ball about the measured pose and interpolates it to 1 kHz. This module is
all a sender needs: it imports the standard library only (``tests/test_targets.py`` checks that
``pydrake`` is not loaded by importing it).

The message (:data:`TARGET_FORMAT`, little-endian, :data:`TARGET_SIZE` = 84 bytes)::

    offset size field
    0      4    magic          b"SFTG"
    4      2    version        uint16, 1 (TARGET_VERSION): a decoder refuses any other
    6      2    kind           uint16, 1 = position, 2 = pose
    8      4    seq            uint32, the sender's counter (reported, not checked)
    12     8    utime          int64, the sender's time [us] (Unix time: CLOCK_REALTIME)
    20     8    expiry_utime   int64, the target is void from this time on [us], same clock
    28     24   p_W            3 x float64, the task point in the world frame [m]
    52     32   Q_W            4 x float64, unit quaternion [w, x, y, z] of the hand (pose);
                               zeros for a position target

``utime`` orders the targets (one not newer than the last accepted is refused); ``expiry_utime``
is compared with the drive's clock (the same machine's ``time.time()``, or a clock synchronized to
it): a target already void on arrival is refused. On the loopback bridge each message is one LCM
small-message packet (:mod:`safl.systems.robot_interface.packets`) on the channel the drive
listens to (``robot_interface.target_channel``, e.g. ``SAFL_TARGET``), sent to the port the drive
binds for targets (``safl drive --targets-bridge 127.0.0.1:PORT``).
"""

from __future__ import annotations

import math
import socket
import struct
import time
from dataclasses import dataclass

from safl.systems.robot_interface.packets import encode_packet

#: the target message's layout (module docstring)
TARGET_FORMAT = "<4sHHIqq3d4d"
TARGET_SIZE = struct.calcsize(TARGET_FORMAT)
TARGET_MAGIC = b"SFTG"
TARGET_VERSION = 1
KIND_POSITION, KIND_POSE = 1, 2
#: the default channel of the targets
TARGET_CHANNEL = "SAFL_TARGET"
#: tolerance on the quaternion's unit norm
UNIT_QUATERNION_TOL = 1e-6


class TargetRefused(ValueError):
    """A target message that must not be used; ``reason`` is a short key (counted), the message one line."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True)
class Target:
    """A decoded, checked target: ``p_W`` [m] (3,), ``Q_W`` ``[w, x, y, z]`` or ``None`` (position),
    the sender's ``utime`` and ``expiry_utime`` [us], ``seq``."""

    kind: int
    seq: int
    utime: int
    expiry_utime: int
    p_W: tuple
    Q_W: tuple | None


def encode_target(p_W, utime: int, expiry_utime: int, Q_W=None, seq: int = 0) -> bytes:
    """The encoded target message (module docstring); ``Q_W=None``: a position target."""
    p = [float(x) for x in p_W]
    q = [0.0] * 4 if Q_W is None else [float(x) for x in Q_W]
    if len(p) != 3 or len(q) != 4:
        raise ValueError(f"encode_target: p_W needs 3 entries and Q_W 4, got {len(p)} and {len(q)}")
    kind = KIND_POSITION if Q_W is None else KIND_POSE
    return struct.pack(
        TARGET_FORMAT, TARGET_MAGIC, TARGET_VERSION, kind, seq & 0xFFFFFFFF, int(utime), int(expiry_utime), *p, *q
    )


def decode_target(data: bytes, now_utime: int | None = None) -> Target:
    """Decodes and checks a target message: size, magic, version, kind, finite numbers, a unit
    quaternion (within :data:`UNIT_QUATERNION_TOL`), ``expiry_utime > utime`` and, given
    ``now_utime`` [us], not void on arrival.

    Raises:
        TargetRefused: one line naming what is wrong (``reason``: ``size``, ``magic``,
            ``version``, ``kind``, ``non_finite``, ``quaternion``, ``expiry``, ``expired``).
    """
    if len(data) != TARGET_SIZE:
        raise TargetRefused("size", f"target message of {len(data)} bytes, expected {TARGET_SIZE}")
    magic, version, kind, seq, utime, expiry, *values = struct.unpack(TARGET_FORMAT, data)
    if magic != TARGET_MAGIC:
        raise TargetRefused("magic", f"target magic {magic!r}, expected {TARGET_MAGIC!r}")
    if version != TARGET_VERSION:
        raise TargetRefused("version", f"target version {version}, this drive reads {TARGET_VERSION}")
    if kind not in (KIND_POSITION, KIND_POSE):
        raise TargetRefused("kind", f"target kind {kind}, expected {KIND_POSITION} (position) or {KIND_POSE} (pose)")
    p, q = values[:3], values[3:]
    bad = [i for i, x in enumerate(values) if not math.isfinite(x)]
    if bad:
        name = f"p_W[{bad[0]}]" if bad[0] < 3 else f"Q_W[{bad[0] - 3}]"
        raise TargetRefused("non_finite", f"target seq {seq} has non-finite {name} = {values[bad[0]]}")
    Q = None
    if kind == KIND_POSE:
        norm = math.sqrt(sum(x * x for x in q))
        if abs(norm - 1.0) > UNIT_QUATERNION_TOL:
            raise TargetRefused(
                "quaternion", f"target seq {seq}: Q_W must be a unit quaternion (within 1e-6), norm {norm:.9g}"
            )
        Q = tuple(x / norm for x in q)
    if expiry <= utime:
        raise TargetRefused("expiry", f"target seq {seq}: expiry_utime {expiry} is not after utime {utime}")
    if now_utime is not None and expiry <= now_utime:
        raise TargetRefused(
            "expired", f"target seq {seq} expired on arrival ({(now_utime - expiry) * 1e-3:.1f} ms before it came)"
        )
    return Target(kind, seq, int(utime), int(expiry), tuple(p), Q)


class TargetClient:
    """Sends targets to a drive over the loopback bridge (``safl drive --targets-bridge HOST:PORT``).

    Args:
        host, port: the drive's target port (an IPv4 loopback address).
        channel: the drive's ``robot_interface.target_channel``.
        lifetime_s: a target's expiry after its sending time [s] (the drive holds, then stops
            when no newer one comes).
        clock: the sender's clock [s] (default ``time.time``, the drive's).
    """

    def __init__(self, host: str, port: int, channel: str = TARGET_CHANNEL, lifetime_s: float = 0.2, clock=time.time):
        if not host.startswith("127."):
            raise ValueError(f"host: the bridge is loopback only (127.0.0.0/8), got {host!r}")
        if not (isinstance(lifetime_s, (int, float)) and 0 < lifetime_s <= 10):
            raise ValueError(f"lifetime_s: must be in (0, 10] s, got {lifetime_s!r}")
        self.address, self.channel, self.lifetime_s, self.clock = (host, int(port)), channel, lifetime_s, clock
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.seq = 0

    def send(self, p_W, Q_W=None) -> bytes:
        """Sends one target now (``Q_W=None``: position); returns the encoded message."""
        now = int(self.clock() * 1e6)
        self.seq += 1
        msg = encode_target(p_W, now, now + int(self.lifetime_s * 1e6), Q_W, self.seq)
        self.send_raw(msg)
        return msg

    def send_raw(self, payload: bytes) -> None:
        """Sends ``payload`` as the target channel's packet (for tests of refused messages)."""
        try:
            self.sock.sendto(encode_packet(self.seq, self.channel, payload), self.address)
        except OSError:  # nobody listening yet: lost, as any UDP datagram
            pass

    def close(self) -> None:
        """Closes the socket."""
        self.sock.close()
