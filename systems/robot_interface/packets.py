"""LCM's small-message packet, as the loopback bridge sends it (no pydrake, no LCM types).

One UDP datagram per message: the magic ``"LC02"`` (:data:`LCM_MAGIC`, big-endian), a 32-bit
sequence number, the channel NUL-terminated, then the encoded message. Used by the bridge
(:class:`safl.systems.robot_interface.lcm.BridgeTransport`) and by the target client
(:mod:`safl.systems.robot_interface.target_client`), which must import no pydrake.
"""

from __future__ import annotations

import struct

#: LCM's small-message packet magic ("LC02")
LCM_MAGIC = 0x4C433032


def encode_packet(seq: int, channel: str, payload: bytes) -> bytes:
    """One LCM small-message packet: magic, sequence number, channel + NUL, payload."""
    return struct.pack(">II", LCM_MAGIC, seq & 0xFFFFFFFF) + channel.encode() + b"\0" + payload


def decode_packet(data: bytes) -> tuple[str, bytes] | None:
    """``(channel, payload)`` of a packet, or ``None`` when it is not one."""
    if len(data) < 9 or struct.unpack(">I", data[:4])[0] != LCM_MAGIC:
        return None
    end = data.find(b"\0", 8)
    if end < 0:
        return None
    return data[8:end].decode(errors="replace"), data[end + 1 :]
