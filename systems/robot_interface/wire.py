"""The drive's lean codec: statuses decoded and commands encoded straight from / into the bytes.

LCM encodes a message as its 8-byte fingerprint followed by the fields, big-endian, in
declaration order; for a given joint count every field of Drake's ``lcmt_panda_status`` /
``lcmt_iiwa_status`` and of the torque-mode commands sits at a fixed offset. The offsets are
computed once from the generated classes' own field lists (``__slots__``, ``__typenames__``,
``__dimensions__``), so the codec follows the message definitions rather than copying them.

:class:`StatusDecoder` reads ``utime``, ``q``, ``v``, the mode and the success rate of a
status of the expected length and fingerprint in one compiled pass over the bytes (no
message object); anything else (another size, another fingerprint or joint count, a
non-finite ``q`` or ``v``, a negative ``utime``) goes to the message set's full
``parse_status``, which raises the one-line error (:mod:`safl.systems.robot_interface.lcm`). The
two agree on every status (tests/test_robot_lean.py). :class:`CommandEncoder` writes the
``utime`` and the torques into a preformatted command: the bytes of ``make_command``.
"""

from __future__ import annotations

import math
import struct

import numpy as np
from safl.systems.control.kernels import jit

#: LCM primitive sizes [bytes]
_SIZES = {"int8_t": 1, "int16_t": 2, "int32_t": 4, "int64_t": 8, "float": 4, "double": 8, "boolean": 1, "byte": 1}


def field_offsets(message_type, counts: dict[str, int]) -> tuple[dict[str, int], int]:
    """``({field: byte offset after the fingerprint}, encoded size)`` of ``message_type`` with the
    array-size fields given in ``counts`` (e.g. ``{"num_joints": 7}``); scalar and 1-D arrays of
    primitives only (those of the Panda and iiwa messages)."""
    offsets, at = {}, 8
    for name, typename, dims in zip(message_type.__slots__, message_type.__typenames__, message_type.__dimensions__):
        if typename not in _SIZES:
            raise ValueError(f"{message_type.__name__}.{name}: type {typename} is not a primitive")
        offsets[name] = at
        size = _SIZES[typename]
        if dims is None:
            at += size
        else:
            (dim,) = dims
            at += size * (counts[dim] if isinstance(dim, str) else int(dim))
    return offsets, at


@jit
def _big_endian_uint64(data, at):
    u = np.uint64(0)
    for b in range(8):
        u = (u << np.uint64(8)) | np.uint64(data[at + b])
    return u


@jit
def decode_status_fields(data, utime_at, q_at, take, rate_at, out):
    """The numeric fields of a status from its bytes, compiled: ``out[:len(take)]`` = the
    big-endian doubles at ``q_at + 8 take[k]`` (``[q; v]`` in controller order), ``out[-1]`` =
    the double at ``rate_at`` (NaN when ``rate_at < 0``). Returns the big-endian ``int64`` at
    ``utime_at``, or -1 when an entry of ``[q; v]`` is not finite (the full parser then words
    the error)."""
    bits = np.empty(1, dtype=np.uint64)
    value = bits.view(np.float64)
    finite = True
    for k in range(take.shape[0]):
        bits[0] = _big_endian_uint64(data, q_at + 8 * take[k])
        out[k] = value[0]
        if not math.isfinite(value[0]):
            finite = False
    out[take.shape[0]] = math.nan
    if rate_at >= 0:
        bits[0] = _big_endian_uint64(data, rate_at)
        out[take.shape[0]] = value[0]
    utime = np.int64(_big_endian_uint64(data, utime_at))  # two's complement, as the int64 field
    return utime if finite else -1


class StatusDecoder:
    """Decodes the statuses of ``messages`` (:class:`~safl.systems.robot_interface.lcm.PandaMessages`
    or ``IiwaMessages``) with ``num_joints`` joints (module docstring).

    Args:
        messages: the message set (its ``parse_status`` is the full decoder and the errors).
        message_type: the status' LCM class (``lcmt_panda_status`` or ``lcmt_iiwa_status``).
        num_joints: the joint count of the messages.
        position_field, velocity_field: the names of ``q`` and ``v`` in the message.
        index: the message index of each controlled joint.
    """

    def __init__(self, messages, message_type, num_joints: int, position_field: str, velocity_field: str, index):
        self.messages = messages
        self.num_joints = n = int(num_joints)
        off, self.size = field_offsets(message_type, {"num_joints": n})
        self.fingerprint = message_type._get_packed_fingerprint()
        self._utime, self._count = off["utime"], off["num_joints"]
        self._q, self._v = off[position_field], off[velocity_field]
        self._mode = off.get("robot_mode")
        self._rate = off.get("control_command_success_rate")
        self._accepting = None
        if self._mode is not None:
            from safl.systems.robot_interface.lcm import ACCEPTING_MODES

            self._accepting = tuple(int(m) for m in ACCEPTING_MODES)
        index = np.asarray(index, dtype=np.intp)
        self.index = index
        self._count_bytes = struct.pack(">i", n)
        # q and v: the doubles at q + 8 k (k: the controlled joints of q, then of v)
        gap = (self._v - self._q) // 8
        self._take = np.concatenate([index, gap + index]).astype(np.int64)
        self._rate_at = -1 if self._rate is None else int(self._rate)
        decode_status_fields(bytes(self.size), self._utime, self._q, self._take, self._rate_at, np.empty(2 * n + 1))

    def decode(self, data: bytes):
        """``(utime, x, mode, success_rate)`` of a status: ``x = [q; v]`` [rad, rad/s] in
        controller joint order (``float64``, ``(2 n,)``); ``mode`` ``None`` when it accepts
        commands, else the robot mode; ``success_rate`` NaN for messages without one. When the
        bytes are not a plain status of this size, or ``q``, ``v`` are not finite or ``utime <
        0``, the full ``parse_status`` runs (it raises the one-line error; a status it accepts
        is returned as ``(status object, None, None, None)``)."""
        if (
            len(data) != self.size
            or data[:8] != self.fingerprint
            or data[self._count : self._count + 4] != self._count_bytes
        ):
            return self.messages.parse_status(data, self.num_joints), None, None, None
        fields = np.empty(self._take.shape[0] + 1)
        utime = decode_status_fields(data, self._utime, self._q, self._take, self._rate_at, fields)
        if utime < 0:  # a negative utime or a non-finite q, v: (one of the full parser's errors)
            return self.messages.parse_status(data, self.num_joints), None, None, None
        mode = None
        if self._mode is not None:
            m = data[self._mode]
            m = m - 256 if m > 127 else m  # int8_t
            mode = None if m in self._accepting else m
        return int(utime), fields[:-1], mode, float(fields[-1])


class CommandEncoder:
    """Encodes the torque commands of ``messages`` with ``num_joints`` torques into a
    preformatted buffer (module docstring): ``encode(utime, tau)`` returns the bytes of
    ``messages.make_command(utime, tau)``.

    Args:
        messages: the message set (its ``make_command`` gives the template).
        message_type: the command's LCM class; counts: its array-size fields.
        num_joints: the torque count.
    """

    def __init__(self, messages, message_type, counts: dict[str, int], num_joints: int):
        self.num_joints = n = int(num_joints)
        template = messages.make_command(0, np.zeros(n))
        self._buf = bytearray(template)
        off, size = field_offsets(message_type, counts)
        if size != len(template):
            raise ValueError(f"{message_type.__name__}: {len(template)} bytes encoded, the field list gives {size}")
        self._utime = off["utime"]
        self._tau = np.frombuffer(self._buf, ">f8", n, off["joint_torque"])

    def encode(self, utime: int, tau: np.ndarray) -> bytes:
        """The command answering the status of ``utime`` [us] with the torques ``tau`` (message
        joint order) [N m]."""
        self._buf[self._utime : self._utime + 8] = int(utime).to_bytes(8, "big", signed=True)
        self._tau[:] = tau
        return bytes(self._buf)


def lean_codec(messages, index) -> tuple[StatusDecoder, CommandEncoder]:
    """The decoder and the encoder of a message set (``messages.name``: ``panda`` or ``iiwa``)
    for the controlled joints at message indices ``index``."""
    from drake import lcmt_iiwa_command, lcmt_iiwa_status, lcmt_panda_command, lcmt_panda_status

    n = len(messages.joints)
    if messages.name == "panda":
        status = (lcmt_panda_status, "joint_position", "joint_velocity")
        command = (lcmt_panda_command, {"num_joint_position": 0, "num_joint_velocity": 0, "num_joint_torque": n})
    elif messages.name == "iiwa":
        status = (lcmt_iiwa_status, "joint_position_measured", "joint_velocity_estimated")
        command = (lcmt_iiwa_command, {"num_joints": 0, "num_torques": n})
    else:
        raise ValueError(f"messages: no lean codec for {messages.name!r} (panda, iiwa)")
    decoder = StatusDecoder(messages, status[0], n, status[1], status[2], index)
    return decoder, CommandEncoder(messages, command[0], command[1], n)
