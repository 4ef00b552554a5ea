"""Stream a circle of targets at 20 Hz to ``safl drive`` over the loopback bridge (no pydrake needed).

::

    safl station --scenario panda-redundant --bridge 127.0.0.1:7667 &
    safl drive --scenario panda-redundant --bridge 127.0.0.1:7667 \\
        --targets SAFL_TARGET --targets-bridge 127.0.0.1:7668 --duration 20 &
    python examples/stream_targets.py --port 7668 --duration 15

The circle (``--center``, ``--radius`` in the plane of ``--axis-u`` / ``--axis-v``, ``--rate`` [rad/s];
the defaults are ``panda-redundant``'s) is entered from its centre, the hand's first position, by a
radius grown over ``--ramp`` seconds. When the stream stops, the targets expire
(``--lifetime``): the drive holds, then stops damped with one line.
"""

from __future__ import annotations

import argparse
import math
import time

from safl.systems.robot_interface.target_client import TARGET_CHANNEL, TargetClient


def circle_point(t: float, center, u, v, radius: float, rate: float, ramp_s: float) -> list[float]:
    """The circle's point at ``t`` [s]: ``c + r b(t) (cos(w t) u + sin(w t) v)`` with the quintic
    ramp ``b`` from 0 to 1 over ``ramp_s``."""
    s = min(max(t / ramp_s, 0.0), 1.0) if ramp_s > 0 else 1.0
    b = s**3 * (10 - 15 * s + 6 * s * s)
    c, sn = math.cos(rate * t), math.sin(rate * t)
    return [center[i] + radius * b * (c * u[i] + sn * v[i]) for i in range(3)]


def stream(client: TargetClient, duration_s: float, hz: float, **circle) -> int:
    """Sends ``circle_point`` targets at ``hz`` for ``duration_s`` [s] (wall clock); returns the count."""
    t0, k = time.monotonic(), 0
    while (t := k / hz) < duration_s:
        while time.monotonic() < t0 + t:
            time.sleep(min(0.002, max(0.0, t0 + t - time.monotonic())))
        client.send(circle_point(t, **circle))
        k += 1
    return k


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, required=True, help="the drive's --targets-bridge port")
    p.add_argument("--channel", default=TARGET_CHANNEL)
    p.add_argument("--hz", type=float, default=20.0)
    p.add_argument("--duration", type=float, default=15.0)
    p.add_argument("--lifetime", type=float, default=0.2, help="each target's expiry after its sending [s]")
    p.add_argument("--center", type=float, nargs=3, default=[0.3069, 0.0, 0.5903])
    p.add_argument("--axis-u", type=float, nargs=3, default=[0.0, 1.0, 0.0])
    p.add_argument("--axis-v", type=float, nargs=3, default=[0.0, 0.0, 1.0])
    p.add_argument("--radius", type=float, default=0.05)
    p.add_argument("--rate", type=float, default=0.5)
    p.add_argument("--ramp", type=float, default=1.0)
    a = p.parse_args(argv)
    if not 0 < a.hz <= 1000:
        p.error(f"--hz: must be in (0, 1000], got {a.hz}")
    client = TargetClient(a.host, a.port, a.channel, a.lifetime)
    try:
        n = stream(
            client,
            a.duration,
            a.hz,
            center=a.center,
            u=a.axis_u,
            v=a.axis_v,
            radius=a.radius,
            rate=a.rate,
            ramp_s=a.ramp,
        )
    finally:
        client.close()
    print(f"stream_targets: sent {n} targets at {a.hz:g} Hz")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
