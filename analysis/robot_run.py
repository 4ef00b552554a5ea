"""Figures of merit of a ``safl drive`` run, from its logged messages.

The tracking figures come from :func:`safl.analysis.metrics.compute_metrics` (the one metrics
path of ``safl simulate``), fed a :class:`~safl.analysis.simulation.SimulationResult` built
from what the drive logged per answered status: the robot time ``t_k`` (from the status'
``utime``), the measured ``q``, ``qdot``, the torque sent (after the safety layer's limits;
the controller's own torque as ``tau_commanded``), the desired trajectory, ``sigma_min`` and
the estimates; ``e_k = x_d(t_k) - x(q_k)`` by the model's forward kinematics, and the
running integrals as the sampled controller's quadrature forms them
(``int |e|^2 = sum T |e_k|^2``, ``int |tau|^2 = sum T |tau_k|^2``, ``T`` = 1 ms).

Timing (per answered status): ``cycle_compute_us_*`` is the controller step (the desired
trajectory at ``t_k`` and the sampled controller's periodic update) and ``latency_us_*``
the time from the status' arrival in the drive to its command's send (decode, guards,
controller, limits, encode, send); p50, p99 and max [us]. ``stale_command_cycles`` and
``stale_command_fraction`` are the station's counts (its report,
:meth:`~safl.systems.panda_station.PandaStation.report`); without a report (a real robot)
they are estimated from the statuses' ``control_command_success_rate`` (the share of fresh
commands over libfranka's last 100 cycles: ``sum_k (1 - rate_k)`` counts each miss once),
and ``stale_command_source`` says which.

:func:`run_in_process` runs a station and a drive in one process on ``memq://`` in lock
step (no wall clock): the deterministic loop of the tests.
"""

from __future__ import annotations

import numpy as np
from safl.analysis.metrics import compute_metrics
from safl.analysis.simulation import SimulationResult, joint_limits
from safl.systems.panda_drive import PandaDrive
from safl.systems.panda_station import PANDA_PERIOD_S, PandaStation, paused_gc

from safl.jsonio import json_safe


def _percentiles(prefix: str, values: np.ndarray) -> dict:
    v = np.asarray(values, dtype=float).ravel()
    if v.size == 0:
        return {f"{prefix}_p50": None, f"{prefix}_p99": None, f"{prefix}_max": None}
    return {
        f"{prefix}_p50": float(np.percentile(v, 50)),
        f"{prefix}_p99": float(np.percentile(v, 99)),
        f"{prefix}_max": float(v.max()),
    }


def drive_result(drive: PandaDrive, wall_time_s: float = 0.0) -> SimulationResult:
    """The drive's log as a :class:`~safl.analysis.simulation.SimulationResult` (module docstring)."""
    log, m, T = drive.log, drive.m, PANDA_PERIOD_S
    t = log.get("t")[:, 0].copy()
    q, x_d = log.get("q").copy(), log.get("x_d")
    if len(t) == 0:
        raise RuntimeError("safl drive: no status was answered; nothing to evaluate")
    x = np.array([drive.task_position(qk) for qk in q])
    e = x_d[:, :m] - x
    tau = log.get("tau").copy()
    bounds = drive.controller.estimate_bounds()
    q_lower, q_upper = joint_limits(drive.arm)
    return SimulationResult(
        scenario=drive.scenario,
        t=t,
        q=q,
        v=log.get("v").copy(),
        tau=tau,
        e=e,
        r=np.zeros_like(q),
        x=x,
        x_d=x_d[:, :m].copy(),
        sigma_min=log.get("sigma")[:, 0].copy(),
        estimates=drive.estimates.get("estimates").astype(float),
        int_e2=float(T * np.sum(e * e)),
        int_tau2=float(T * np.sum(tau * tau)),
        e_final=e[-1].copy(),
        sim_time_s=float(t[-1] + T),
        wall_time_s=float(wall_time_s),
        derivative_evaluations=0,
        estimate_lower=None if bounds is None else bounds.lower,
        estimate_upper=None if bounds is None else bounds.upper,
        estimate_layer=None if bounds is None else bounds.layer,
        tau_commanded=log.get("tau_commanded").copy(),
        q_lower=q_lower,
        q_upper=q_upper,
        interrupted=drive.stop is not None and drive.stop.code == 130,
    )


def timing_metrics(drive: PandaDrive) -> dict:
    """``cycle_compute_us_*``, ``latency_us_*``, ``stale_command_cycles``, ``stale_command_fraction``
    (module docstring)."""
    out = {
        **_percentiles("cycle_compute_us", drive.compute_us.get("us")),
        **_percentiles("latency_us", drive.latency_us.get("us")),
    }
    rep = drive.station_report
    if rep is not None and rep.get("stale_command_fraction") is not None:
        out["stale_command_cycles"] = int(rep["stale_command_cycles"])
        out["stale_command_fraction"] = float(rep["stale_command_fraction"])
        out["stale_command_source"] = "station_report"
        out["station"] = rep
    else:
        rate = drive.success_rate.get("r")[:, 0]
        stale = float(np.sum(1.0 - np.clip(rate, 0.0, 1.0))) if len(rate) else 0.0
        out["stale_command_cycles"] = int(round(stale))
        out["stale_command_fraction"] = float(stale / len(rate)) if len(rate) else 0.0
        out["stale_command_source"] = "control_command_success_rate"
    out["answered_statuses"] = int(drive.log.n)
    out["skipped_statuses"] = int(drive.skipped)
    return out


def drive_metrics(drive: PandaDrive, wall_time_s: float = 0.0) -> dict:
    """The tracking metrics (:func:`~safl.analysis.metrics.compute_metrics` of :func:`drive_result`)
    with the timing (:func:`timing_metrics`) and the stop beside them; JSON-ready."""
    out = compute_metrics(drive_result(drive, wall_time_s))
    out.update(timing_metrics(drive))
    stop = drive.stop
    out["stop_cause"] = None if stop is None else stop.cause
    out["stop_time_s"] = None if stop is None else stop.t
    out["robot_gravity_compensation"] = bool(drive.cfg.robot_gravity_compensation)
    return json_safe(out)


def run_in_process(scenario, duration_s: float, *, station_scenario=None, max_cycles: int | None = None):
    """A station and a drive on one ``memq://`` bus in lock step: station cycle, the drive
    answers, the station takes the command next cycle, until the drive is done (its
    ``duration_s``, then its stop's damping). ``station_scenario``: the station's scenario
    (default: ``scenario``; e.g. another ``robot_interface``). Returns ``(drive, station)``."""
    from safl.systems.panda_lcm import REPORT_REQUEST_CHANNEL, LcmTransport

    tr = LcmTransport("memq://")
    station = PandaStation(station_scenario or scenario, tr)
    drive = PandaDrive(scenario, tr, duration_s=duration_s)
    limit = max_cycles if max_cycles is not None else int(round(duration_s / PANDA_PERIOD_S)) + 2000
    with paused_gc():  # as the two processes run (the timing figures are comparable)
        for _ in range(limit):
            if drive.done:
                break
            station.cycle()
            tr.handle(0.0)
    tr.publish(REPORT_REQUEST_CHANNEL, b"")
    tr.handle(0.0)
    return drive, station
