"""Figures of merit of a ``safl drive`` run, from its logged messages.

The tracking figures come from :func:`safl.analysis.runs.metrics.compute_metrics` (the one metrics
path of ``safl simulate``), fed a :class:`~safl.analysis.runs.simulation.SimulationResult` built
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
:meth:`~safl.systems.robot_interface.station.PandaStation.report`); without a report (a real robot)
they are estimated from the statuses' ``control_command_success_rate`` (the share of fresh
commands over libfranka's last 100 cycles: ``sum_k (1 - rate_k)`` counts each miss once),
and ``stale_command_source`` says which.

``safl.robot_runs.run_in_process`` runs a station and a drive in one process on ``memq://``
in lock step (no wall clock): the deterministic loop of the tests.
"""

from __future__ import annotations

import numpy as np
from safl.analysis.runs.metrics import compute_metrics
from safl.analysis.runs.simulation import SimulationResult
from safl.models.assembly.controller_side import joint_limits
from safl.systems.robot_interface.drive import STAGES, PandaDrive
from safl.systems.robot_interface.lcm import PANDA_PERIOD_S

from safl.exit_codes import EXIT_INTERRUPTED
from safl.jsonio import json_safe

#: the statistics of a timing series, as the field reports them (Polymetis: mean; libfranka: p99)
TIMING_STATS = ("mean", "std", "min", "max", "p50", "p99", "p99.9")


def timing_stats(prefix: str, values: np.ndarray) -> dict:
    """``{prefix}_{stat}`` for each of :data:`TIMING_STATS` of ``values`` [us] (``None`` without values)."""
    v = np.asarray(values, dtype=float).ravel()
    if v.size == 0:
        return {f"{prefix}_{s}": None for s in TIMING_STATS}
    p50, p99, p999 = np.percentile(v, [50, 99, 99.9])
    values_of = {"mean": v.mean(), "std": v.std(), "min": v.min(), "max": v.max(), "p50": p50, "p99": p99}
    values_of["p99.9"] = p999
    return {f"{prefix}_{s}": float(values_of[s]) for s in TIMING_STATS}


def drive_result(drive: PandaDrive, wall_time_s: float = 0.0) -> SimulationResult:
    """The drive's log as a :class:`~safl.analysis.runs.simulation.SimulationResult` (module docstring)."""
    log, m, T = drive.log, drive.m, PANDA_PERIOD_S
    t = log.get("t")[:, 0].copy()
    q, x_d = log.get("q").copy(), log.get("x_d")
    if len(t) == 0:
        raise RuntimeError("safl drive: no status was answered; nothing to evaluate")
    x = np.array([drive.task_position(qk) for qk in q])
    if drive.scenario.robot.task == "pose":  # e = [p_d - p; L eps_e] by the controller's own kinematics
        v = log.get("v")
        e = np.array([drive.task_error(qk, vk, dk) for qk, vk, dk in zip(q, v, x_d)])
    else:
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
        x_d=x_d[:, : x_d.shape[1] - 2 * m].copy(),  # (a pose task: [p_d, Q_d], 7 entries)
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
        interrupted=drive.stop is not None and drive.stop.code == EXIT_INTERRUPTED,
    )


def unanswered_longest_run(drive: PandaDrive) -> int:
    """The longest run of robot cycles (statuses one ``period_s`` apart) between two answered
    statuses that the drive gave no command, from the answered statuses' ``utime``: what the
    drive itself can see of a stale run (libfranka stops at 20 in a row). A lower bound of the
    robot's own count (a command that leaves in time but arrives late is not seen here); 0
    when every status was answered."""
    utime = drive.log.get("utime")[:, 0]
    if utime.size < 2:
        return 0
    period_us = drive.controller.period_s * 1e6
    return int(max(0, round(float(np.max(np.diff(utime))) / period_us) - 1))


def timing_metrics(drive: PandaDrive) -> dict:
    """``cycle_compute_us_*``, ``latency_us_*``, ``stage_<decode|guards|controller|send>_us_*`` (each
    with :data:`TIMING_STATS`), ``stale_command_cycles``, ``stale_command_fraction``,
    ``stale_command_longest_run`` (module docstring), ``unanswered_longest_run``
    (:func:`unanswered_longest_run`)."""
    out = {
        **timing_stats("cycle_compute_us", drive.compute_us.get("us")),
        **timing_stats("latency_us", drive.latency_us.get("us")),
    }
    for stage in STAGES:
        out.update(timing_stats(f"stage_{stage}_us", drive.stage_us.get(stage)))
    rep = drive.station_report
    if rep is not None and rep.get("stale_command_fraction") is not None:
        out["stale_command_cycles"] = int(rep["stale_command_cycles"])
        out["stale_command_fraction"] = float(rep["stale_command_fraction"])
        out["stale_command_longest_run"] = rep.get("stale_command_longest_run")
        out["stale_command_source"] = "station_report"
        out["station"] = rep
    else:
        rate = drive.success_rate.get("r")[:, 0]
        stale = float(np.sum(1.0 - np.clip(rate, 0.0, 1.0))) if len(rate) else 0.0
        out["stale_command_cycles"] = int(round(stale))
        out["stale_command_fraction"] = float(stale / len(rate)) if len(rate) else 0.0
        out["stale_command_longest_run"] = None  # not recoverable from the success rate
        out["stale_command_source"] = "control_command_success_rate"
    out.update(drive.monitor.report())
    out["answered_statuses"] = int(drive.log.n)
    out["unanswered_longest_run"] = unanswered_longest_run(drive)
    # not answered: older statuses of a batch (the newest answered) and those not newer than the last
    out["skipped_statuses"] = int(drive.skipped_statuses)
    out["skipped_queued_statuses"] = int(drive.skipped_queued)
    out["skipped_stale_statuses"] = int(drive.skipped)
    return out


def drive_metrics(drive: PandaDrive, wall_time_s: float = 0.0) -> dict:
    """The tracking metrics (:func:`~safl.analysis.runs.metrics.compute_metrics` of :func:`drive_result`)
    with the timing (:func:`timing_metrics`) and the stop beside them; JSON-ready."""
    out = compute_metrics(drive_result(drive, wall_time_s))
    out.update(timing_metrics(drive))
    stop = drive.stop
    out["stop_cause"] = None if stop is None else stop.cause
    out["stop_time_s"] = None if stop is None else stop.t
    out["robot_gravity_compensation"] = bool(drive.cfg.robot_gravity_compensation)
    if getattr(drive, "targets", None) is not None:  # streamed targets: their counts
        out.update(drive.targets.report())
    return json_safe(out)
