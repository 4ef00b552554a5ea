"""Drake's LCM Panda interface for ``safl drive`` and ``safl station``: messages and transports.

Messages are Drake's ``drake.lcmt_panda_status`` and ``drake.lcmt_panda_command`` (what
``pydrake.manipulation.PandaStatusReceiver`` / ``PandaCommandSender`` and
drake-franka-driver read and write), torque mode (``control_mode_expected =
CONTROL_MODE_TORQUE``, ``num_joint_torque = 7``, no positions or velocities). The message
index ``i`` is the joint ``panda_joint{i+1}`` (:data:`PANDA_MESSAGE_JOINTS`: the driver's
order; the messages carry no names, so the drive maps its model's joints by name to
these indices).

Transports (one interface: :meth:`Transport.publish`, :meth:`Transport.subscribe`,
:meth:`Transport.handle`):

- :class:`LcmTransport`: a ``pydrake.lcm.DrakeLcm`` on an LCM URL: ``memq://`` (one
  process: station and drive share the object) or ``udpm://239.255.76.67:7667?ttl=0`` on
  a robot network. LCM has no unicast provider (``udp://`` gives a dead object), so
  ``udp://`` is refused.
- :class:`BridgeTransport`: two processes on one machine. The same encoded LCM messages,
  each in one UDP datagram on loopback, in LCM's own small-message packet format
  (``"LC02"`` magic, a 32-bit sequence number, the channel NUL-terminated, the payload).
  The station binds ``HOST:PORT``; the drive binds an ephemeral port on ``HOST`` and
  registers by sending a datagram on :data:`HELLO_CHANNEL` (repeated every
  :data:`HELLO_PERIOD_S` until a status arrives); the station sends to the last address
  it heard from. Only loopback addresses (127.0.0.0/8) are accepted.
"""

from __future__ import annotations

import ipaddress
import math
import select
import socket
import time
from typing import Callable

import numpy as np
from drake import lcmt_iiwa_command, lcmt_iiwa_status, lcmt_panda_command, lcmt_panda_status
from safl.systems.robot_interface.packets import LCM_MAGIC, decode_packet, encode_packet  # noqa: F401 (re-exported)

#: the Panda's control period [s] (libfranka's 1 kHz)
PANDA_PERIOD_S = 1e-3
#: the joints of the Panda messages, by message index (drake-franka-driver's order)
PANDA_MESSAGE_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
#: the bridge's registration channel (drive -> station, empty payload)
HELLO_CHANNEL = "SAFL_BRIDGE_HELLO"
#: how often the drive repeats its registration until the first status [s]
HELLO_PERIOD_S = 0.1
#: the station's end-of-run report (JSON) and the drive's request for it
REPORT_CHANNEL, REPORT_REQUEST_CHANNEL = "SAFL_STATION_REPORT", "SAFL_STATION_REPORT_REQUEST"
#: ``robot_mode`` values of ``lcmt_panda_status`` in which the robot accepts torque commands
ACCEPTING_MODES = (lcmt_panda_status.kMove,)


class BadStatus(ValueError):
    """A status that must not be integrated (malformed, wrong size, non-finite)."""


class WrongJointCount(BadStatus):
    """A status whose ``num_joints`` is not the drive's joint count (bad input: exit 2)."""


def make_status(
    utime: int, q, v, tau_desired, tau_measured, success_rate: float, mode: int = lcmt_panda_status.kMove
) -> bytes:
    """An encoded ``lcmt_panda_status`` (``utime`` [us] the robot's clock, ``q`` [rad],
    ``v`` [rad/s], ``tau_desired`` the applied command, ``tau_measured`` the joint torque [N m])."""
    s = lcmt_panda_status()
    n = len(q)
    s.utime = int(utime)
    s.robot_utime = int(utime)
    s.num_joints = n
    s.joint_position = [float(x) for x in q]
    s.joint_position_desired = s.joint_position
    s.joint_velocity = [float(x) for x in v]
    s.joint_velocity_desired = [0.0] * n
    s.joint_acceleration_desired = [0.0] * n
    s.joint_torque = [float(x) for x in tau_measured]
    s.joint_torque_desired = [float(x) for x in tau_desired]
    s.joint_torque_external = [0.0] * n
    s.control_command_success_rate = float(success_rate)
    s.robot_mode = int(mode)
    return s.encode()


def parse_status(data: bytes, num_joints: int) -> lcmt_panda_status:
    """Decodes and checks a status: the fingerprint, ``num_joints``, the array sizes, finite
    ``q`` and ``v``, a non-negative ``utime``.

    Raises:
        WrongJointCount: ``num_joints`` differs from the drive's.
        BadStatus: anything else (one line naming the field).
    """
    return _decoded_status(lcmt_panda_status, data, num_joints, ("joint_position", "joint_velocity"))


def _decoded_status(message_type, data: bytes, num_joints: int, fields: tuple[str, str]):
    """``message_type.decode(data)`` with the checks of :func:`parse_status` on ``fields``
    (the joint positions and velocities of that message type)."""
    try:
        s = message_type.decode(data)
    except Exception as err:  # the generated decoder raises ValueError (fingerprint) or struct.error
        name = message_type.__name__
        raise BadStatus(f"malformed {name} ({len(data)} bytes): {' '.join(str(err).split())}") from None
    if s.num_joints != num_joints:
        raise WrongJointCount(f"status num_joints = {s.num_joints}, the drive controls {num_joints} joints")
    for name in fields:
        values = getattr(s, name)
        if len(values) != num_joints:
            raise BadStatus(f"status {name} has {len(values)} entries, num_joints = {num_joints}")
        if not math.isfinite(sum(values)):  # a non-finite entry makes the sum non-finite (one call per cycle)
            bad = [i for i, x in enumerate(values) if not math.isfinite(x)]
            if bad:
                raise BadStatus(f"status at utime {s.utime} has non-finite {name}[{bad[0]}] = {values[bad[0]]}")
    if s.utime < 0:
        raise BadStatus(f"status utime = {s.utime} < 0")
    return s


def make_command(utime: int, tau) -> bytes:
    """An encoded torque-mode ``lcmt_panda_command`` answering the status of ``utime`` [us]."""
    c = lcmt_panda_command()
    c.utime = int(utime)
    c.control_mode_expected = lcmt_panda_status.CONTROL_MODE_TORQUE
    c.num_joint_position = 0
    c.joint_position = []
    c.num_joint_velocity = 0
    c.joint_velocity = []
    c.num_joint_torque = len(tau)
    c.joint_torque = [float(x) for x in tau]
    return c.encode()


def parse_command(data: bytes, num_joints: int) -> lcmt_panda_command:
    """Decodes and checks a torque command (mode, sizes, finite torques).

    Raises:
        ValueError: one line naming what is wrong.
    """
    try:
        c = lcmt_panda_command.decode(data)
    except Exception as err:
        raise ValueError(f"malformed lcmt_panda_command ({len(data)} bytes): {' '.join(str(err).split())}") from None
    if c.control_mode_expected != lcmt_panda_status.CONTROL_MODE_TORQUE:
        raise ValueError(f"command control_mode_expected = {c.control_mode_expected}, the station runs torque mode")
    if c.num_joint_torque != num_joints or c.num_joint_position or c.num_joint_velocity:
        raise ValueError(
            f"command has {c.num_joint_torque} torques, {c.num_joint_position} positions, "
            f"{c.num_joint_velocity} velocities; torque mode needs {num_joints}, 0, 0"
        )
    if not np.all(np.isfinite(c.joint_torque)):
        raise ValueError(f"command at utime {c.utime} has a non-finite torque")
    return c


# ------------------------------------------------------------------ Drake's generic (iiwa) messages
#: the channels of Drake's iiwa messages (its manipulation station's defaults)
IIWA_STATUS_CHANNEL, IIWA_COMMAND_CHANNEL = "IIWA_STATUS", "IIWA_COMMAND"
#: the Panda messages' default channels (drake-franka-driver's)
PANDA_STATUS_CHANNEL, PANDA_COMMAND_CHANNEL = "PANDA_STATUS", "PANDA_COMMAND"


def make_iiwa_status(
    utime: int, q, v, tau_desired, tau_measured, success_rate: float = 1.0, mode: int | None = None
) -> bytes:
    """An encoded ``lcmt_iiwa_status`` (``q`` [rad], ``v`` [rad/s], ``tau_desired`` the applied
    command as ``joint_torque_commanded``, ``tau_measured`` [N m]); the message has no success rate
    and no mode (``success_rate`` and ``mode`` are ignored)."""
    s = lcmt_iiwa_status()
    n = len(q)
    s.utime = int(utime)
    s.num_joints = n
    s.joint_position_measured = [float(x) for x in q]
    s.joint_position_commanded = s.joint_position_measured
    s.joint_position_ipo = s.joint_position_measured
    s.joint_velocity_estimated = [float(x) for x in v]
    s.joint_torque_measured = [float(x) for x in tau_measured]
    s.joint_torque_commanded = [float(x) for x in tau_desired]
    s.joint_torque_external = [0.0] * n
    return s.encode()


def parse_iiwa_status(data: bytes, num_joints: int) -> lcmt_iiwa_status:
    """Decodes and checks an ``lcmt_iiwa_status`` (as :func:`parse_status`)."""
    return _decoded_status(lcmt_iiwa_status, data, num_joints, ("joint_position_measured", "joint_velocity_estimated"))


def make_iiwa_command(utime: int, tau) -> bytes:
    """An encoded torque-only ``lcmt_iiwa_command`` (no positions: ``num_joints = 0``, as Drake's
    ``IiwaCommandSender`` in ``kTorqueOnly`` mode) answering the status of ``utime`` [us]."""
    c = lcmt_iiwa_command()
    c.utime = int(utime)
    c.num_joints = 0
    c.joint_position = []
    c.num_torques = len(tau)
    c.joint_torque = [float(x) for x in tau]
    return c.encode()


class IiwaCommandView:
    """A checked torque-only ``lcmt_iiwa_command`` as the station reads a command."""

    def __init__(self, c: lcmt_iiwa_command):
        self.utime = int(c.utime)
        self.joint_torque = list(c.joint_torque)


def parse_iiwa_command(data: bytes, num_joints: int) -> IiwaCommandView:
    """Decodes and checks a torque-only ``lcmt_iiwa_command`` (sizes, finite torques)."""
    try:
        c = lcmt_iiwa_command.decode(data)
    except Exception as err:
        raise ValueError(f"malformed lcmt_iiwa_command ({len(data)} bytes): {' '.join(str(err).split())}") from None
    if c.num_torques != num_joints or c.num_joints:
        raise ValueError(
            f"command has {c.num_torques} torques and {c.num_joints} positions; torque-only needs {num_joints} and 0"
        )
    if not np.all(np.isfinite(c.joint_torque)):
        raise ValueError(f"command at utime {c.utime} has a non-finite torque")
    return IiwaCommandView(c)


class PandaMessages:
    """``lcmt_panda_status`` / ``lcmt_panda_command`` (torque mode): the joints by name
    (:data:`PANDA_MESSAGE_JOINTS`), ``robot_mode``, the success rate."""

    name = "panda"
    status_channel, command_channel = PANDA_STATUS_CHANNEL, PANDA_COMMAND_CHANNEL
    make_status = staticmethod(make_status)
    parse_status = staticmethod(parse_status)
    make_command = staticmethod(make_command)
    parse_command = staticmethod(parse_command)

    def __init__(self, joints: tuple = PANDA_MESSAGE_JOINTS):
        self.joints = tuple(joints)

    @staticmethod
    def positions(s):
        return s.joint_position

    @staticmethod
    def velocities(s):
        return s.joint_velocity

    @staticmethod
    def mode(s):
        """``None`` when the status accepts commands, else the mode (for the one-line notice)."""
        return None if s.robot_mode in ACCEPTING_MODES else s.robot_mode

    @staticmethod
    def success_rate(s) -> float:
        return s.control_command_success_rate


class IiwaMessages:
    """Drake's generic ``lcmt_iiwa_status`` / ``lcmt_iiwa_command`` (torque only) for any arm:
    ``n`` joints in the scenario's order (the messages carry no names), no mode, no success rate."""

    name = "iiwa"
    status_channel, command_channel = IIWA_STATUS_CHANNEL, IIWA_COMMAND_CHANNEL
    make_status = staticmethod(make_iiwa_status)
    parse_status = staticmethod(parse_iiwa_status)
    make_command = staticmethod(make_iiwa_command)
    parse_command = staticmethod(parse_iiwa_command)

    def __init__(self, joints: tuple):
        self.joints = tuple(joints)

    @staticmethod
    def positions(s):
        return s.joint_position_measured

    @staticmethod
    def velocities(s):
        return s.joint_velocity_estimated

    @staticmethod
    def mode(s):
        return None

    @staticmethod
    def success_rate(s) -> float:
        return math.nan


def message_set(kind: str, arm_joints: tuple):
    """The messages of ``robot_interface.messages`` (``auto``: the Panda's when the arm's driven
    joints are Panda joints, else Drake's iiwa messages with the arm's joints in order)."""
    names = tuple(arm_joints)
    if kind == "auto":
        kind = "panda" if all(n in PANDA_MESSAGE_JOINTS for n in names) else "iiwa"
    if kind == "panda":
        missing = [n for n in names if n not in PANDA_MESSAGE_JOINTS]
        if missing:
            raise ValueError(
                f"robot_interface.messages: the Panda messages carry joints {', '.join(PANDA_MESSAGE_JOINTS)}; "
                f"the arm drives {', '.join(missing)} that are not among them (use messages: iiwa)"
            )
        return PandaMessages()
    if kind == "iiwa":
        return IiwaMessages(names)
    raise ValueError(f"robot_interface.messages: expected auto, panda or iiwa, got {kind!r}")


def channels(cfg, messages) -> tuple[str, str]:
    """``(status, command)`` channels: the config's, except that Drake's iiwa messages keep their
    own default channels while the config has the Panda's defaults."""
    status, command = cfg.status_channel, cfg.command_channel
    if messages.name == "iiwa":
        if status == PANDA_STATUS_CHANNEL:
            status = IIWA_STATUS_CHANNEL
        if command == PANDA_COMMAND_CHANNEL:
            command = IIWA_COMMAND_CHANNEL
    return status, command


# ------------------------------------------------------------------ transports
class Transport:
    """Publish/subscribe of encoded LCM messages by channel (the subclasses' common interface)."""

    def publish(self, channel: str, payload: bytes) -> None:
        """Sends ``payload`` (an encoded message) on ``channel``."""
        raise NotImplementedError

    def subscribe(self, channel: str, handler: Callable[[bytes], None]) -> None:
        """Calls ``handler(payload)`` for every message on ``channel`` (from :meth:`handle`)."""
        raise NotImplementedError

    def handle(self, timeout_s: float) -> int:
        """Dispatches the waiting messages, waiting up to ``timeout_s`` [s] for the first;
        returns how many were dispatched. After each batch of dispatched messages the drain
        hooks run (:meth:`add_drain_hook`)."""
        raise NotImplementedError

    def add_drain_hook(self, hook: Callable[[], None]) -> None:
        """Calls ``hook()`` after each batch :meth:`handle` dispatched (the drive answers the
        newest status of the batch there)."""
        self.__dict__.setdefault("_drain_hooks", []).append(hook)

    def _drained(self) -> None:
        for hook in self.__dict__.get("_drain_hooks", ()):
            hook()

    def close(self) -> None:
        """Releases the transport's resources."""

    def describe(self) -> str:
        """Where this transport listens, as the command line says it (for messages)."""
        return type(self).__name__


def check_lcm_url(url: str) -> str:
    """``url`` if DrakeLcm can use it here (``memq://``, ``udpm://...``); ``udp://`` is
    refused (LCM has no unicast provider)."""
    if not isinstance(url, str) or "://" not in url:
        raise ValueError(f"--lcm-url: expected memq:// or udpm://GROUP:PORT?ttl=N, got {url!r}")
    scheme = url.split("://", 1)[0]
    if scheme not in ("memq", "udpm"):
        raise ValueError(
            f"--lcm-url: {scheme}:// is not usable (LCM has no unicast provider); use memq:// in one process, "
            f"udpm://... on a robot network, or --bridge 127.0.0.1:PORT between two local processes"
        )
    return url


class LcmTransport(Transport):
    """A ``DrakeLcm`` on ``url`` (module docstring)."""

    def __init__(self, url: str = "memq://"):
        from pydrake.lcm import DrakeLcm

        self.url = check_lcm_url(url)
        self.lcm = DrakeLcm(url)

    def describe(self) -> str:
        """``--lcm-url URL`` (``memq://``: this process only)."""
        return f"--lcm-url {self.url}" + (" (this process only)" if self.url.startswith("memq") else "")

    def publish(self, channel: str, payload: bytes) -> None:
        """Publishes on the LCM bus."""
        self.lcm.Publish(channel, payload)

    def subscribe(self, channel: str, handler: Callable[[bytes], None]) -> None:
        """Subscribes ``handler`` to ``channel`` on the LCM bus."""
        self.lcm.Subscribe(channel, handler)

    def handle(self, timeout_s: float) -> int:
        """``DrakeLcm.HandleSubscriptions`` (the timeout in whole milliseconds); with
        ``memq://`` repeated until nothing is left (a handler may publish)."""
        total = self.lcm.HandleSubscriptions(max(0, int(round(timeout_s * 1e3))))
        if total:
            self._drained()
        if self.url.startswith("memq") and total:
            while (k := self.lcm.HandleSubscriptions(0)) > 0:
                total += k
                self._drained()
        return total


def parse_bridge(text: str) -> tuple[str, int]:
    """``HOST:PORT`` -> ``(host, port)`` with ``host`` a loopback address (127.0.0.0/8) and
    ``1 <= port <= 65535``; raises ``ValueError`` naming ``--bridge``."""
    host, sep, port = str(text).rpartition(":")
    try:
        addr = ipaddress.ip_address(host)
        p = int(port)
    except ValueError:
        raise ValueError(
            f"--bridge: expected HOST:PORT with a loopback HOST, e.g. 127.0.0.1:7667, got {text!r}"
        ) from None
    if not sep or not addr.is_loopback or addr.version != 4:
        raise ValueError(f"--bridge: HOST must be an IPv4 loopback address (127.0.0.0/8), got {text!r}")
    if not 1 <= p <= 65535:
        raise ValueError(f"--bridge: PORT must be in [1, 65535], got {text!r}")
    return host, p


class BridgeTransport(Transport):
    """LCM packets over UDP on loopback between the station (binds ``port``) and one drive
    (an ephemeral port, registered by its first datagram); module docstring."""

    def __init__(self, host: str, port: int, role: str):
        if role not in ("station", "drive"):
            raise ValueError(f"role: expected 'station' or 'drive', got {role!r}")
        parse_bridge(f"{host}:{port}")
        self.role, self.server = role, (host, int(port))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        try:
            self.sock.bind(self.server if role == "station" else (host, 0))
        except OSError as err:
            self.sock.close()
            raise ValueError(
                f"--bridge: cannot bind {host}:{port if role == 'station' else 0}: {err.strerror}"
            ) from None
        self.sock.setblocking(False)
        self.peer = self.server if role == "drive" else None
        self._handlers: dict[str, list] = {}
        self._seq = 0
        self._last_hello = -float("inf")

    def describe(self) -> str:
        """``--bridge HOST:PORT``."""
        return f"--bridge {self.server[0]}:{self.server[1]}"

    def publish(self, channel: str, payload: bytes) -> None:
        """Sends one datagram to the peer (the station: nothing before a drive registered)."""
        if self.peer is None:
            return
        self._seq += 1
        try:
            self.sock.sendto(encode_packet(self._seq, channel, payload), self.peer)
        except OSError:  # the peer's port closed (ICMP unreachable): the datagram is lost, as on UDP
            pass

    def register(self) -> None:
        """The drive's registration datagram (at most every :data:`HELLO_PERIOD_S`)."""
        now = time.monotonic()
        if self.role == "drive" and now - self._last_hello >= HELLO_PERIOD_S:
            self._last_hello = now
            self.publish(HELLO_CHANNEL, b"")

    def subscribe(self, channel: str, handler: Callable[[bytes], None]) -> None:
        """Calls ``handler(payload)`` for each packet on ``channel``."""
        self._handlers.setdefault(channel, []).append(handler)

    def handle(self, timeout_s: float) -> int:
        """Waits up to ``timeout_s`` for a datagram, then dispatches every waiting one."""
        if timeout_s > 0:
            ready, _, _ = select.select([self.sock], [], [], timeout_s)
            if not ready:
                return 0
        count = 0
        while True:
            try:
                data, addr = self.sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                if count:
                    self._drained()
                return count
            except OSError:  # e.g. ICMP port unreachable reported on the next receive
                continue
            packet = decode_packet(data)
            if packet is None:
                continue
            if self.role == "station":
                self.peer = addr
            channel, payload = packet
            for handler in self._handlers.get(channel, ()):
                handler(payload)
            count += 1

    def close(self) -> None:
        """Closes the socket."""
        self.sock.close()


def make_transport(lcm_url: str | None, bridge: str | None, role: str) -> Transport:
    """The transport of ``--lcm-url`` or ``--bridge`` (exactly one may be given; neither:
    ``memq://``, which only reaches the same process)."""
    if lcm_url and bridge:
        raise ValueError("--lcm-url, --bridge: give one of them, not both")
    if bridge:
        host, port = parse_bridge(bridge)
        return BridgeTransport(host, port, role)
    return LcmTransport(lcm_url or "memq://")
