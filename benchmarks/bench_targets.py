"""Streamed targets: the jerk-limited follower against ruckig (systems/robot_interface/targets.py).

Prints, per interpolator (``jerk-limited``, this package's; ``ruckig``, if installed):

- ``evaluate_us_p50``: the cost of one status' desired input (3 coordinates), median [us];
- on the 20 Hz samples of panda-redundant's circle (radius 5 cm, 0.5 rad/s) after a 5 mm
  step, through the first-order hold of :class:`~safl.systems.robot_interface.targets.TargetSource`:
  the peak |v|, |a|, |j| against the bounds (over the run, which starts with the step, and
  after 2 s), the largest finite-difference residual of ``x`` and ``v`` (consistency of
  ``x_d``, ``xdot_d``, ``xddot_d``), and the lag behind the circle;
- with ``--lockstep``: the lock-step drive + station run of panda-redundant streamed at 20 Hz with
  that interpolator, ``max_e_norm_after_10s`` (12 s of robot time) beside the circle at 1 kHz.

``python benchmarks/bench_targets.py [--lockstep]``
"""

from __future__ import annotations

import argparse
import copy
import math
import time

import numpy as np
from safl.systems.robot_interface.config import RobotInterfaceConfig
from safl.systems.robot_interface.target_client import encode_target
from safl.systems.robot_interface.targets import INTERPOLATORS, TargetSource

T = 1e-3


def circle(t: float) -> np.ndarray:
    c, r, w = np.array([0.3069, 0.0, 0.5903]), 0.05, 0.5
    return c + r * np.array([0.0, math.cos(w * t), math.sin(w * t)])


def stream_figures(name: str, seconds: float = 6.0) -> dict:
    """The follower ``name`` on the 20 Hz circle (module docstring)."""
    cfg = RobotInterfaceConfig(target_interpolator=name, target_channel="SAFL_TARGET")
    clock = [0.0]
    state = {"x": circle(0.0) + [0.0, 0.0, -0.005]}  # the arm tracks x_d perfectly here (the clip's reference)
    src = TargetSource(cfg, lambda q: (state["x"], None), [0, 1, 2], False, T, lambda: clock[0])
    X, V, A, lag, us = [], [], [], [], []
    for k in range(int(seconds / T)):
        t = k * T
        clock[0] = t
        if k % 50 == 0:
            src.on_message(encode_target(circle(t), int(t * 1e6), int(t * 1e6) + 200_000, None, k))
        t0 = time.perf_counter()
        x, v, a = src.evaluate(t, None)
        us.append((time.perf_counter() - t0) * 1e6)
        state["x"] = x
        X.append(x)
        V.append(v)
        A.append(a)
        lag.append(np.linalg.norm(x - circle(t)))
    X, V, A = np.array(X), np.array(V), np.array(A)
    J = np.diff(A, axis=0) / T
    fd_x = np.abs(np.diff(X, axis=0) / T - 0.5 * (V[1:] + V[:-1])).max()
    fd_v = np.abs(np.diff(V, axis=0) / T - 0.5 * (A[1:] + A[:-1])).max()
    return {
        "interpolator": name,
        "evaluate_us_p50": float(np.median(us)),
        "max_v": float(np.abs(V).max()),
        "max_a": float(np.abs(A).max()),
        "max_j": float(np.abs(J).max()),
        "bounds": (cfg.target_max_speed_m_s, cfg.target_max_acceleration_m_s2, cfg.target_max_jerk_m_s3),
        "fd_residual_x": float(fd_x),
        "fd_residual_v": float(fd_v),
        "lag_mm_after_2s": float(np.max(lag[2000:]) * 1e3),
        "max_v_after_2s": float(np.abs(V[2000:]).max()),
        "max_a_after_2s": float(np.abs(A[2000:]).max()),
        "max_j_after_2s": float(np.abs(J[2000:]).max()),
    }


def lockstep_max_e(name: str | None, seconds: float = 12.0) -> float:
    """``max_e_norm_after_10s`` [m] of the lock-step run, streamed with ``name`` (``None``: the circle at 1 kHz)."""
    from safl.analysis.runs.robot_run import drive_metrics
    from safl.models.assembly.controller_side import build_controller_side
    from safl.models.scenarios.io import load_scenario

    from safl.robot_runs import run_in_process

    sc = load_scenario("panda-redundant")
    if name is None:
        drive, _ = run_in_process(sc, seconds, print_line=lambda s: None)
        return drive_metrics(drive)["max_e_norm_after_10s"]
    sc = copy.deepcopy(sc)
    sc.robot_interface.target_channel = "SAFL_TARGET"
    sc.robot_interface.target_interpolator = name
    side = build_controller_side(sc)
    traj = side.trajectory_at(side.q0)

    def sender(station, tr):
        if station.k % 50 == 0:
            t = station.k * station.T
            tr.publish("SAFL_TARGET", encode_target(traj.evaluate(t)[0], int(t * 1e6), int(t * 1e6) + 200_000))

    drive, _ = run_in_process(sc, seconds, before_cycle=sender, print_line=lambda s: None)
    return drive_metrics(drive)["max_e_norm_after_10s"]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--lockstep", action="store_true", help="also the 12 s lock-step runs (about 15 s each)")
    a = p.parse_args(argv)
    names = [n for n in INTERPOLATORS if n != "ruckig" or _have_ruckig()]
    with open("/proc/loadavg") as f:
        print(f"load average: {f.read().split()[:3]}")
    for n in names:
        print(stream_figures(n))
    if a.lockstep:
        print(f"circle at 1 kHz: max_e_norm_after_10s = {lockstep_max_e(None) * 1e3:.4f} mm")
        for n in names:
            print(f"streamed at 20 Hz, {n}: max_e_norm_after_10s = {lockstep_max_e(n) * 1e3:.4f} mm")
    return 0


def _have_ruckig() -> bool:
    import importlib.util

    return importlib.util.find_spec("ruckig") is not None


if __name__ == "__main__":
    raise SystemExit(main())
