"""Named studies beyond the paper: sampling stability, sim-to-real effects, robustness.

``safl study {stability,sim-to-real,robustness} --out DIR [--duration S] [--controllers a,b]``
runs one study: each row is one simulation of a committed scenario with one setting
changed, and its figures are those of :func:`safl.analysis.runs.metrics.compute_metrics` (via
:func:`safl.analysis.runs.montecarlo.run_metrics`). The rows are written to ``DIR/rows.jsonl``
as they finish and as a table to ``DIR/table.md``.

- :func:`sampling_stability`: which ``(period, delay)`` of the sampled controller keep the
  loop stable, gains and inertia untouched.
- :func:`sim_to_real_effects`: the paper scenario with each sim-to-real effect alone, then
  all together.
- :func:`robustness`: plant faults (payload, link masses, Coulomb friction, friction step)
  for each controller, with the growth over the nominal run.
- :func:`engine_comparison`: every spatial scenario and the own-arm examples on Drake and on
  MuJoCo with the same sampled controller (and Drake's continuous loop for reference).
"""

from __future__ import annotations

import dataclasses as dc
import inspect
import sys
import time
from pathlib import Path

from safl.analysis.runs.montecarlo import run_metrics
from safl.models.scenarios.io import load_scenario
from safl.models.scenarios.schema import use_sampled_loop

from safl.jsonio import dumps
from safl.versions import drake_version

#: ``safl study NAME``: the studies by name.
STUDIES = ("stability", "sim-to-real", "robustness", "engines")


def _sampled_simulator(s):
    """Simulator settings of the sampled runs: error-controlled RK3 (the plant alone is not
    stiff between samples; Radau3 restarting at every 1 ms event is 4x slower for the same
    result, see tests/test_sampled.py)."""
    s.simulator.integration_scheme = "runge_kutta3"
    s.simulator.accuracy = 1e-3


def sampling_stability(
    periods=(0.25e-3, 0.5e-3, 1e-3, 1.5e-3, 2e-3, 3e-3),
    delays=(0, 1),
    controllers=("afl", "pd"),
    duration: float = 20.0,
    scenario_name: str = "known-jacobian",
    log=None,
) -> list[dict]:
    """Which ``(period, delay)`` keep the loop stable, gains and inertia untouched.

    A combination is called **stable** when the run is bounded and its ``int_tau2`` is
    within 5 % of the continuous controller's (an unstable ZOH loop shows up first as a
    growing torque oscillation, long before ``|e|`` trips the guard).
    """
    log = log or (lambda s: print(s, file=sys.stderr, flush=True))
    rows = []
    for ctrl in controllers:
        s = load_scenario(scenario_name)
        s.duration_s, s.controller = duration, ctrl
        ref = run_metrics(s)
        rows.append({"controller": ctrl, "period_s": 0.0, "delay_samples": 0, **ref, "stable": ref["bounded"]})
        log(dumps(rows[-1]))
        for per in periods:
            for d in delays:
                s = load_scenario(scenario_name)
                s.duration_s, s.controller = duration, ctrl
                s.sim_to_real.period_s, s.sim_to_real.delay_samples = per, d
                _sampled_simulator(s)
                m = run_metrics(s)
                stable = m["bounded"] and ref["bounded"] and abs(m["int_tau2"] / ref["int_tau2"] - 1) < 0.05
                rows.append({"controller": ctrl, "period_s": per, "delay_samples": d, **m, "stable": stable})
                log(dumps(rows[-1]))
    return rows


#: the sim-to-real effects, switched on one at a time, then together
SIM_TO_REAL_EFFECTS = {
    "ideal (continuous)": {},
    "1 kHz ZOH": {"period_s": 1e-3},
    "1 kHz + 1-sample delay": {"period_s": 1e-3, "delay_samples": 1},
    "1 kHz + 12-bit encoder": {"period_s": 1e-3, "encoder": True},
    "1 kHz + velocity estimator": {"period_s": 1e-3, "velocity_estimator": True},
    "1 kHz + torque limit 7.82 N m": {"period_s": 1e-3, "torque_saturation": True},
    "1 kHz + encoder + velocity estimator": {"period_s": 1e-3, "encoder": True, "velocity_estimator": True},
    "sim-to-real (all, no delay)": {
        "period_s": 1e-3,
        "encoder": True,
        "velocity_estimator": True,
        "torque_saturation": True,
    },
}


def sim_to_real_effects(
    duration: float = 60.0,
    controllers=("afl",),
    effects=None,
    log=None,
    scenario_name: str = "known-jacobian-sim-to-real",
) -> list[dict]:
    """Table II figures of the paper scenario with each effect alone and all together.
    The sim-to-real scenario's own settings (cut-off, bits, limit) are used; the effects
    not named in a row are switched off."""
    log = log or (lambda s: print(s, file=sys.stderr, flush=True))
    rows = []
    effects = SIM_TO_REAL_EFFECTS if effects is None else effects
    for ctrl in controllers:
        for label, over in effects.items():
            s = load_scenario(scenario_name)
            s.duration_s, s.controller = duration, ctrl
            base = s.sim_to_real
            switches = {
                "period_s": 0.0,
                "delay_samples": 0,
                "encoder": False,
                "velocity_estimator": False,
                "torque_saturation": False,
                **over,
            }
            s.sim_to_real = dc.replace(base, **switches)
            if s.sim_to_real.period_s == 0:
                s.simulator = load_scenario("known-jacobian").simulator
            rows.append({"controller": ctrl, "effects": label, **run_metrics(s)})
            log(dumps(rows[-1]))
    return rows


#: plant faults of the robustness study (FaultConfig fields)
ROBUSTNESS_CASES = {
    "nominal": {},
    "payload +0.5 kg": {"payload_kg": 0.5},
    "payload +0.5 kg at 30 s": {"payload_kg": 0.5, "payload_time_s": 30.0},
    "masses +30 %": {"link_mass_scale": 1.3},
    "masses -30 %": {"link_mass_scale": 0.7},
    "Coulomb 0.3 N m": {"coulomb_Nm": 0.3},
    "friction step at 30 s (+0.3 N m Coulomb, +0.2 N m s viscous)": {
        "friction_step_time_s": 30.0,
        "friction_step_coulomb_Nm": 0.3,
        "friction_step_viscous": 0.2,
    },
}


def robustness(
    duration: float = 60.0, controllers=("afl", "pd"), cases=None, log=None, scenario_name: str = "known-jacobian"
) -> list[dict]:
    """Each fault case for each controller: bounded or not, figures of merit, and the
    growth of ``int_e2`` and of the post-transient error over the same controller's
    nominal run (``*_ratio``)."""
    log = log or (lambda s: print(s, file=sys.stderr, flush=True))
    cases = ROBUSTNESS_CASES if cases is None else cases
    rows, nominal = [], {}
    for ctrl in controllers:
        for label, faults in cases.items():
            s = load_scenario(scenario_name)
            s.duration_s, s.controller = duration, ctrl
            s.faults = dc.replace(s.faults, **faults)
            m = run_metrics(s)
            if not faults:
                nominal[ctrl] = m
            ref = nominal.get(ctrl)
            if m["bounded"] and ref and ref["bounded"]:
                m["int_e2_ratio"] = m["int_e2"] / ref["int_e2"]
                m["max_e_after_transient_ratio"] = m["max_e_norm_after_transient"] / ref["max_e_norm_after_transient"]
            rows.append({"controller": ctrl, "case": label, **m})
            log(dumps(rows[-1]))
    return rows


#: the own-arm examples of the engines study (``examples/own_arm/NAME.yaml`` of a source checkout)
OWN_ARM_EXAMPLES = ("xarm7", "z1")
#: the scenarios of the engines study: the committed spatial ones, then the own-arm examples
ENGINE_SCENARIOS = ("panda-redundant", "ur5-known-jacobian", "ur5-redundant", "ur5-uncertain-jacobian") + tuple(
    f"own-arm:{name}" for name in OWN_ARM_EXAMPLES
)
#: the loops of a row of the engines study
ENGINE_LOOPS = ("drake continuous", "drake discrete", "mujoco")
#: the figures compared side by side (table and ratios)
ENGINE_FIGURES = ("max_e_norm_after_10s", "int_e2", "int_tau2", "realtime_factor")


def _engine_scenario(name: str, controller: str, loop: str, duration: float | None, period_s: float):
    """The run of one cell: scenario ``name`` (committed, or ``own-arm:NAME`` as ``safl simulate
    --config examples/own_arm/NAME.yaml`` loads it) with ``controller`` on ``loop``."""
    if name.startswith("own-arm:"):
        s = load_scenario("known-jacobian", overrides=name)  # own-arm:NAME, the packaged example
    else:
        s = load_scenario(name)
    s.controller = controller
    if duration is not None:
        s.duration_s = duration
    if loop != "drake continuous":
        use_sampled_loop(s, period_s)
        s.engine = "mujoco" if loop == "mujoco" else "drake"
    return s


def _has_continuous_loop(name: str) -> bool:
    """The own-arm examples are discrete as written (a 1 ms plant, 1 kHz controller); the
    xArm7 without rotor inertia is stiff as a continuous loop (~0.13x real time,
    docs/own-arm.md), so they have no continuous reference row."""
    return not name.startswith("own-arm:")


def engine_comparison(
    scenarios=ENGINE_SCENARIOS,
    controllers=("afl", "pd", "computed-torque"),
    duration: float | None = None,
    period_s: float = 1e-3,
    continuous_reference: bool = True,
    log=None,
) -> list[dict]:
    """Each scenario and controller on each loop of :data:`ENGINE_LOOPS`.

    ``"drake discrete"`` and ``"mujoco"`` are the same discrete loop on the two engines
    (:func:`~safl.models.scenarios.schema.use_sampled_loop` with ``period_s``: the plant stepped and the
    controller sampled every ``period_s``, ``safl simulate --sampled``), so they differ by the
    engine only; ``"drake continuous"`` is the scenario as committed (continuous plant and
    controller), for reference (``continuous_reference``; not for the own-arm examples,
    :func:`_has_continuous_loop`). ``duration``: ``None`` = each scenario's own.

    A MuJoCo row also holds ``*_ratio`` = its figure / the Drake discrete row's, for
    :data:`ENGINE_FIGURES`.
    """
    log = log or (lambda s: print(s, file=sys.stderr, flush=True))
    rows = []
    for name in scenarios:
        for ctrl in controllers:
            by_loop = {}
            for loop in ENGINE_LOOPS:
                if loop == "drake continuous" and not (continuous_reference and _has_continuous_loop(name)):
                    continue
                s = _engine_scenario(name, ctrl, loop, duration, period_s)
                m = run_metrics(s)
                row = {"scenario": name, "controller": ctrl, "loop": loop, "duration_s": s.duration_s}
                row.update((k, v) for k, v in m.items() if k not in row)
                ref = by_loop.get("drake discrete")
                if loop == "mujoco" and ref and m["bounded"] and ref["bounded"]:
                    for fig in ENGINE_FIGURES:
                        if m.get(fig) is not None and ref.get(fig):
                            row[f"{fig}_ratio"] = m[fig] / ref[fig]
                by_loop[loop] = row
                rows.append(row)
                log(dumps(row))
    return rows


def engines_markdown(rows: list[dict]) -> str:
    """The engines study side by side: one line per scenario and controller, for each loop
    the peak error after 10 s [mm], ``int_e2`` [m^2 s], ``int_tau2`` [N^2 m^2 s] and the
    real-time factor, then MuJoCo / Drake discrete of each."""

    def cell(v, scale=1.0):
        return "" if v is None else f"{v * scale:.4g}"

    head = ["scenario", "controller"]
    for loop in ENGINE_LOOPS:
        head += [f"{loop}: max e>10s [mm]", "int_e2", "int_tau2", "RTF"]
    head += ["MuJoCo/Drake discrete: max e>10s", "int_e2", "int_tau2", "RTF"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["scenario"], r["controller"]), {})[r["loop"]] = r
    for (name, ctrl), by_loop in groups.items():
        cells = [name, ctrl]
        for loop in ENGINE_LOOPS:
            r = by_loop.get(loop)
            if r is None:
                cells += ["", "", "", ""]
            elif not r["bounded"]:
                cells += [f"diverged: {r.get('error', '')}", "", "", ""]
            else:
                cells += [cell(r.get("max_e_norm_after_10s"), 1e3)] + [cell(r.get(f)) for f in ENGINE_FIGURES[1:]]
        mj = by_loop.get("mujoco", {})
        cells += [cell(mj.get(f"{f}_ratio")) for f in ENGINE_FIGURES]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def rows_markdown(rows: list[dict], key: str) -> str:
    """The rows of a study as a markdown table, one row per simulation (``key``: the
    column that names the setting)."""
    cols = [
        "bounded",
        "int_e2",
        "int_tau2",
        "max_e_norm_after_transient",
        "int_e2_ratio",
        "max_e_after_transient_ratio",
        "boundary_layer_time_s",
        "outer_set_violation",
        "stable",
    ]
    cols = [c for c in cols if any(c in r for r in rows)]
    lines = ["| controller | " + key + " | " + " | ".join(cols) + " |", "|---|---|" + "---|" * len(cols)]
    for r in rows:
        cells = []
        for c in cols:
            v = r.get(c)
            cells.append("" if v is None else (f"{v:.4g}" if isinstance(v, float) else str(v)))
        name = r.get(key) if key in r else f"T = {r['period_s'] * 1e3:g} ms, delay {r['delay_samples']}"
        lines.append(f"| {r['controller']} | {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _num_rows(study: str, kwargs: dict) -> int:
    """How many rows (simulations) the study runs with these arguments (for the time left)."""

    def default(fn, name):
        return inspect.signature(fn).parameters[name].default

    if study == "stability":
        ctrl = kwargs.get("controllers", default(sampling_stability, "controllers"))
        return len(ctrl) * (
            1
            + len(kwargs.get("periods", default(sampling_stability, "periods")))
            * len(kwargs.get("delays", default(sampling_stability, "delays")))
        )
    if study == "engines":
        names = kwargs.get("scenarios", ENGINE_SCENARIOS)
        loops = [1 + (kwargs.get("continuous_reference", True) and _has_continuous_loop(n)) for n in names]
        return len(kwargs.get("controllers", default(engine_comparison, "controllers"))) * (len(names) + sum(loops))
    if study == "sim-to-real":
        effects = kwargs.get("effects") or SIM_TO_REAL_EFFECTS
        return len(kwargs.get("controllers", default(sim_to_real_effects, "controllers"))) * len(effects)
    cases = kwargs.get("cases") or ROBUSTNESS_CASES
    return len(kwargs.get("controllers", default(robustness, "controllers"))) * len(cases)


def _versions(study: str) -> str:
    if study != "engines":
        return f"drake {drake_version()}"
    import mujoco

    return f"drake {drake_version()}, mujoco {mujoco.__version__}"


def run_named_study(study: str, out: str | Path, **kwargs) -> tuple[list[dict], Path]:
    """Runs the study ``study`` (one of :data:`STUDIES`) with keyword arguments of its
    function; writes ``out/rows.jsonl`` (one JSON object per finished row) and
    ``out/table.md``; returns the rows and the table's path."""
    if study not in STUDIES:
        raise ValueError(f"study: expected one of {list(STUDIES)}, got {study!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    total = _num_rows(study, kwargs)
    t0 = time.perf_counter()
    done = [0]
    with open(out / "rows.jsonl", "w") as f:

        def log(line):
            f.write(line + "\n")
            f.flush()
            done[0] += 1
            elapsed = time.perf_counter() - t0
            print(
                f"[{done[0]}/{total}, {elapsed:.0f} s elapsed, ~{elapsed * (total - done[0]) / done[0]:.0f} s "
                f"left] {line}",
                file=sys.stderr,
                flush=True,
            )

        if study == "stability":
            rows, key = sampling_stability(log=log, **kwargs), "sampling"
        elif study == "sim-to-real":
            rows, key = sim_to_real_effects(log=log, **kwargs), "effects"
        elif study == "engines":
            rows, key = engine_comparison(log=log, **kwargs), None
        else:
            rows, key = robustness(log=log, **kwargs), "case"
    table = out / "table.md"
    body = engines_markdown(rows) if study == "engines" else rows_markdown(rows, key)
    table.write_text(f"{_versions(study)}, {study}, {kwargs}\n\n" + body + "\n")
    return rows, table
