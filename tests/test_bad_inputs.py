"""Bad-input battery: generated mutations of every committed scenario, plus command-line cases.

Every case must end cleanly: exit code 2 with one line on stderr that names the field
(bad input, nothing run, nothing written to ``--out``), or -- for a value that is valid --
exit code 0 (or 1 with one line when a guard stops the run). Never a Python traceback,
a signal, a hang, or a silently accepted invalid value.

The expected verdict of each "zero / negative / huge" value is written out by hand in
:data:`SPEC` (what the field means, independently of the validation code); wrong types,
NaN, +-inf, wrong lengths and misspelt keys must always be rejected.

Default suite: every case in-process through ``safl.cli.main(argv)`` (validation only:
``--check`` for the scenario mutations, real arguments for the CLI cases) and a handful of
real subprocesses. Opt-in (``-m slow``): every case in its own subprocess with a time
bound and without ``--check`` (accepted values simulate 1 s).

``python tests/test_bad_inputs.py [--subprocess]`` prints the counts per category.
"""

from __future__ import annotations

import functools
import os
import signal
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import yaml
from safl.models.scenarios.io import available_scenarios, dump_scenario, load_scenario

from safl.cli import main

PY = sys.executable
TIME_BOUND_S = 120.0

# Verdicts of (zero, negative, huge) per field: a = accepted (valid), r = rejected,
# f = rejected unless --force (cost guard), * = either (depends on geometry).
# "negative" is -1 in every entry; "huge" is 1e12 (integers: 10**12).
SPEC = {
    "duration_s": "rrf",
    "seed": "arr",
    "max_task_error_m": "rrr",
    "log_period_s": "arr",
    "robot.q0": "**r",
    "robot.v0": "aar",
    "robot.time_step": "arr",
    "robot.p_EP": "rrr",  # only with robot.urdf: rejected on every registered variant
    "robot.reflected_inertia": "rrr",
    "robot.task_axes": "rrr",
    "trajectory.x0": "rrr",
    "trajectory.center": "aar",
    "trajectory.radius": "rrr",
    "trajectory.rate": "aar",
    "trajectory.phase": "aar",
    "trajectory.axis_u": "rrr",
    "trajectory.axis_v": "rrr",
    "trajectory.amplitude": "arr",
    "trajectory.frequency": "aar",
    "trajectory.phases": "aar",
    "trajectory.half_width": "rrr",
    "trajectory.half_height": "rrr",
    "trajectory.smooth_start_s": "arr",
    "gains.K_r": "rrf",
    "gains.alpha": "rrf",
    "gains.Gamma_w": "arf",
    "gains.Gamma_delta": "arf",
    "gains.Gamma_p": "arf",
    "gains.k_w": "arf",
    "gains.k_delta": "arf",
    "gains.k_p": "arf",
    "gains.rules_per_input": "rrr",
    "gains.input_scaling": "rrr",
    "gains.w0_range": "aar",
    "gains.p0_range": "aar",
    "gains.delta0_range": "rrr",
    "gains.projection.w_max": "rra",
    "gains.projection.w_layer": "rrr",
    "gains.projection.p_max": "rra",
    "gains.projection.p_layer": "rrr",
    "gains.projection.delta_min": "rrr",
    "gains.projection.delta_max": "rra",
    "gains.projection.delta_layer": "rrr",
    "gains.min_sigma_J": "rrr",
    "simulator.max_step_size": "rra",
    "simulator.accuracy": "rrr",
    "simulator.start_time": "arr",
    "simulator.target_realtime_rate": "arr",
    "law.subtask.k_s": "arf",
    "law.subtask.c_s": "rra",
    "law.subtask.posture": "rrr",  # empty on every committed scenario (objective joint_limits): any entry is refused
    "sim_to_real.period_s": "arr",
    "sim_to_real.delay_samples": "arr",
    "sim_to_real.encoder_bits": "rrr",
    "sim_to_real.velocity_cutoff_hz": "rra",
    "sim_to_real.motor_nominal_torque_Nm": "rra",
    "sim_to_real.gear_ratio": "rra",
    "sim_to_real.task_sensor_rate_hz": "rra",
    "sim_to_real.task_sensor_noise_x_m": "arr",
    "sim_to_real.task_sensor_noise_xdot_mps": "arr",
    "sim_to_real.task_sensor_bias_m": "aar",
    "sim_to_real.task_sensor_seed": "arr",
    "faults.payload_kg": "arr",
    "faults.payload_time_s": "arr",
    "faults.link_mass_scale": "rrr",
    "faults.coulomb_Nm": "arr",
    "faults.coulomb_smoothing_rad_s": "rrr",
    "faults.friction_step_time_s": "arr",
    "faults.friction_step_coulomb_Nm": "arr",
    "faults.friction_step_viscous": "arr",
    "faults.link_mass_spread": "arr",
    "faults.link_mass_seed": "arr",
    "faults.rotor_inertia_added_kgm2": "arr",
    "faults.link_length_scale": "rrr",
    "law.kinematic_adaptation.Gamma_J": "arf",
    "law.kinematic_adaptation.l_hat0": "rrr",
    "law.kinematic_adaptation.l_min": "rrr",
    "law.kinematic_adaptation.l_max": "rrr",
    "law.kinematic_adaptation.layer": "rrr",
    "law.kinematic_adaptation.min_sigma_J_hat": "rrr",
    # safl drive / station (docs/robot.md); empty lists = the Panda's values, zero = off for the cut-off
    "robot_interface.torque_limits_Nm": "rrr",
    "robot_interface.torque_rate_limit_Nm_s": "rrr",
    "robot_interface.damping_kd": "rrr",
    "robot_interface.stop_damping_s": "rrr",
    "robot_interface.watchdog_utime_gap_s": "rrr",
    "robot_interface.watchdog_timeout_s": "rrr",
    "robot_interface.first_status_timeout_s": "rrr",
    "robot_interface.joint_limit_margin_rad": "rrr",
    "robot_interface.workspace_radius_m": "rrr",
    "robot_interface.station_expire_s": "rrr",
    "robot_interface.station_torque_cutoff_hz": "arr",
    # the premise monitor (systems/monitors/premises.py): zero = off
    "robot_interface.certified_radius_m": "arr",
    "robot_interface.certified_after_s": "arr",
    "robot_interface.monitor_stop_after_s": "arr",
    "robot_interface.joint_names": "rrr",  # names, not numbers
    # libfranka's stop after consecutive stale cycles (0 = off), streamed targets (systems/robot_interface/targets.py)
    "robot_interface.station_max_stale_cycles": "arr",
    "robot_interface.target_max_distance_m": "rrr",
    "robot_interface.target_max_angle_rad": "rrr",
    "robot_interface.target_max_speed_m_s": "rrr",
    "robot_interface.target_max_acceleration_m_s2": "rrr",
    "robot_interface.target_max_jerk_m_s3": "rrr",
    "robot_interface.target_max_rate_rad_s": "rrr",
    "robot_interface.target_max_angular_acceleration_rad_s2": "rrr",
    "robot_interface.target_max_angular_jerk_rad_s3": "rrr",
    "robot_interface.target_bandwidth_rad_s": "rrr",
    "robot_interface.target_hold_s": "rrr",
    # the pose task (systems/tasks/pose.py): checked on every scenario, used on robot.task: pose
    "robot.characteristic_length_m": "rrr",
    "robot.tool_offset": "rrr",  # (empty in every scenario: the generated 2-entry lists have the wrong length)
    "trajectory.orientation.quaternion_wxyz": "rrr",
    "trajectory.orientation.axis_E": "rrr",
    "trajectory.orientation.start_s": "arr",
    "trajectory.orientation.duration_s": "arr",
    "trajectory.orientation.amplitude_rad": "aar",
    "trajectory.orientation.rate": "aar",
    "trajectory.orientation.phase": "aar",
    "gains.input_groups": "rrr",
    "gains.dls_epsilon": "arr",
    "gains.dls_lambda_max": "arr",
}
#: scenario-specific verdicts (the sim-to-real scenario samples at 1 ms: a 1e12 Hz
#: cut-off is beyond Nyquist; period 0 with the velocity estimator on is invalid)
SPEC_BY_SCENARIO = {
    ("known-jacobian-sim-to-real", "sim_to_real.velocity_cutoff_hz"): "rrr",
    ("known-jacobian-sim-to-real", "sim_to_real.period_s"): "rrr",
    ("known-jacobian-sim-to-real", "simulator.max_step_size"): "rra",
    ("redundant", "robot.q0"): "**r",
    # a circle centred at 0 or at -1 m starts 0.6 m / 2 m from the arm: beyond the guard at t = 0
    ("uncertain-jacobian-pe", "trajectory.center"): "rrr",
    # the spatial arms' v0 is empty (at rest): the generated 2-entry lists have the wrong length
    **{
        (name, "robot.v0"): "rrr"
        for name in (
            "panda-redundant",
            "ur5-redundant",
            "ur5-known-jacobian",
            "ur5-uncertain-jacobian",
            "panda-pose",
            "ur5-pose",
            "ur5-pose-near-singular",
        )
    },
    # a target orientation needs a slerp that takes time; the damping needs its lambda
    ("ur5-pose-near-singular", "trajectory.orientation.duration_s"): "rrr",
    ("ur5-pose-near-singular", "gains.dls_lambda_max"): "rrr",
}
#: blocks mutated for each scenario (known-jacobian: all; the others: what they add)
BLOCKS = {
    "known-jacobian": None,
    "known-jacobian-sim-to-real": ("sim_to_real", "simulator"),
    "redundant": ("robot", "law", "gains.K_r"),
    "uncertain-jacobian": ("law",),
}
STRUCTS = (
    "robot",
    "trajectory",
    "gains",
    "gains.projection",
    "simulator",
    "law",
    "sim_to_real",
    "faults",
    "robot_interface",
)


class _UntaggedLoader(yaml.SafeLoader):
    """Reads a dumped scenario as plain mappings (the law's ``!Tag`` dropped: the override
    files of the cases write the law's block untagged, which updates the scenario's law)."""


_UntaggedLoader.add_multi_constructor("!", lambda loader, suffix, node: loader.construct_mapping(node, deep=True))


def _plain(text: str) -> dict:
    return yaml.load(text, Loader=_UntaggedLoader)


@dataclass
class Case:
    """One bad (or borderline) input."""

    id: str
    argv: list  # arguments after "safl"; "{out}" and "{cfg}" are replaced
    field: str  # the name the message must contain
    verdict: str = "r"  # r, a, f, *
    config: str | None = None  # YAML text written to {cfg}
    files: dict = field(default_factory=dict)  # extra files: name -> bytes


def _set(tree: dict, path: str, value) -> None:
    keys = path.split(".")
    for k in keys[:-1]:
        tree = tree.setdefault(k, {})
    tree[keys[-1]] = value


def _leaves(tree: dict, prefix: str = ""):
    for k, v in tree.items():
        if isinstance(v, dict):
            yield from _leaves(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


def _override(path: str, value) -> str:
    tree: dict = {}
    _set(tree, path, value)
    return yaml.safe_dump(tree, default_flow_style=None)


def _misspelt(path: str) -> str:
    keys = path.split(".")
    keys[-1] = keys[-1] + "x"
    return ".".join(keys)


@functools.lru_cache(maxsize=None)  # (called for every leaf: load and dump each scenario once)
def _blocks(name: str):
    """The blocks mutated for ``name``: :data:`BLOCKS`, else the leaves in which the scenario
    differs from ``known-jacobian`` (what it adds)."""
    if name in BLOCKS:
        return BLOCKS[name]
    base = dict(_leaves(_plain(dump_scenario(load_scenario("known-jacobian")))))
    own = dict(_leaves(_plain(dump_scenario(load_scenario(name)))))
    return tuple(k for k, v in own.items() if k != "name" and base.get(k) != v)


def _selected(name: str, path: str) -> bool:
    blocks = _blocks(name)
    return blocks is None or any(path == b or path.startswith(b + ".") for b in blocks)


def scenario_cases() -> list[Case]:
    """Mutations of every leaf of every committed scenario (see :data:`BLOCKS`)."""
    cases = []
    for name in available_scenarios():
        full = _plain(dump_scenario(load_scenario(name)))
        base = ["simulate", "--scenario", name, "--config", "{cfg}", "--out", "{out}"]
        for path, value in _leaves(full):
            if not _selected(name, path):
                continue
            muts: list[tuple[str, object, str]] = []  # (tag, value, verdict)
            if isinstance(value, bool):
                muts += [("type", "maybe", "r"), ("int", 2, "r")]
            elif isinstance(value, str):
                muts += [("type", 5, "r"), ("unknown", "nonsense-value", "r" if path != "name" else "a")]
            elif isinstance(value, (int, float)):
                is_int = isinstance(value, int)
                muts += [("type", "abc", "r"), ("length", [1.0, 2.0], "r")]
                if not is_int:
                    muts += [("nan", float("nan"), "r"), ("inf", float("inf"), "r"), ("-inf", float("-inf"), "r")]
                else:
                    muts += [("float", 1.5, "r")]
                spec = SPEC_BY_SCENARIO.get((name, path), SPEC.get(path))
                assert spec is not None, f"no SPEC entry for {path}"
                huge = 10**12 if is_int else 1e12
                muts += [
                    ("zero", 0 if is_int else 0.0, spec[0]),
                    ("negative", -1 if is_int else -1.0, spec[1]),
                    ("huge", huge, spec[2]),
                ]
            elif isinstance(value, list):
                n = len(value) or 2
                is_int = path.endswith("rules_per_input")
                one = 1 if is_int else 1.0
                muts += [
                    ("type", "abc", "r"),
                    ("scalar", 5, "r"),
                    ("mapping", {"a": 1}, "r"),
                    ("length", (value or [one]) + [one], "r"),
                ]
                if not is_int:
                    muts += [
                        ("nan", [float("nan")] * n, "r"),
                        ("inf", [float("inf")] * n, "r"),
                        ("-inf", [float("-inf")] * n, "r"),
                    ]
                spec = SPEC_BY_SCENARIO.get((name, path), SPEC.get(path))
                assert spec is not None, f"no SPEC entry for {path}"
                huge = 10**12 if is_int else 1e12
                muts += [
                    ("zero", [0 * one] * n, spec[0]),
                    ("negative", [-one] * n, spec[1]),
                    ("huge", [huge] * n, spec[2]),
                ]
                if not value:  # an empty list (off): wrong length is 1 entry
                    muts[3] = ("length", [one], "r")
            for tag, v, verdict in muts:
                cases.append(Case(f"{name}:{path}={tag}", base, path, verdict, _override(path, v)))
            bad_key = _misspelt(path)
            cases.append(Case(f"{name}:{path}=misspelt", base, bad_key, "r", _override(bad_key, value)))
        if _blocks(name) is None:
            for block in STRUCTS:
                for tag, v in (("scalar", 5), ("null", None), ("list", [1, 2])):
                    cases.append(Case(f"{name}:{block}={tag}", base, block, "r", _override(block, v)))
    return cases


BINARY = bytes(range(256)) * 4
LATIN1 = "duration_s: 5 # caf\xe9\n".encode("latin-1")


def cli_cases() -> list[Case]:
    """Bad command lines and bad files (the issue's list and more)."""
    sim = ["simulate", "--out", "{out}"]
    mc = ["montecarlo", "--out", "{out}", "--seeds"]
    rep = ["reproduce", "--out", "{out}"]
    c = [
        Case("duration-sixty", sim + ["--duration", "sixty"], "--duration"),
        Case("duration-negative", sim + ["--duration", "-1"], "--duration"),
        Case("duration-zero", sim + ["--duration", "0"], "--duration"),
        Case("duration-nan", sim + ["--duration", "nan"], "--duration"),
        Case("duration-inf", sim + ["--duration", "inf"], "--duration"),
        Case("duration-1e9", sim + ["--duration", "1e9"], "duration_s"),
        Case("seed-abc", sim + ["--seed", "abc"], "--seed"),
        Case("seed-negative", sim + ["--seed", "-1"], "--seed"),
        Case("seed-float", sim + ["--seed", "1.5"], "--seed"),
        Case("seed-huge", sim + ["--seed", "1" + "0" * 30], "--seed"),
        Case("scenario-unknown", sim + ["--scenario", "nope"], "--scenario"),
        Case("scenario-path", sim + ["--scenario", "../etc/passwd"], "--scenario"),
        Case("controller-unknown", sim + ["--controller", "nonsense"], "--controller"),
        Case("config-missing", sim + ["--config", "{tmp}/missing.yaml"], "--config"),
        Case("config-directory", sim + ["--config", "{tmp}"], "--config"),
        Case("config-empty-path", sim + ["--config", ""], "--config"),
        Case("config-binary", sim + ["--config", "{tmp}/binary.yaml"], "--config", files={"binary.yaml": BINARY}),
        Case("config-latin1", sim + ["--config", "{tmp}/latin1.yaml"], "--config", files={"latin1.yaml": LATIN1}),
        Case("config-tab", sim + ["--config", "{cfg}"], "gains", config="gains:\n\tK_r: [1, 2]\n"),
        Case("config-flow-unclosed", sim + ["--config", "{cfg}"], "gains", config="gains:\n  K_r: [1, 2\n  alpha: 3\n"),
        Case("config-duplicate", sim + ["--config", "{cfg}"], "duration_s", config="duration_s: 1\nduration_s: 2\n"),
        Case(
            "config-duplicate-nested",
            sim + ["--config", "{cfg}"],
            "gains.Gamma_w",
            config="gains:\n  Gamma_w: 1\n  Gamma_w: 2\n",
        ),
        Case("config-top-list", sim + ["--config", "{cfg}"], "config", config="- 1\n- 2\n"),
        Case("config-top-scalar", sim + ["--config", "{cfg}"], "config", config="hello\n"),
        Case("config-gains-5", sim + ["--config", "{cfg}"], "gains", config="gains: 5\n"),
        Case("config-duration-sixty", sim + ["--config", "{cfg}"], "duration_s", config="duration_s: sixty\n"),
        Case("config-seed-abc", sim + ["--config", "{cfg}"], "seed", config="seed: abc\n"),
        Case(
            "config-circle-far",
            sim + ["--config", "{cfg}"],
            "trajectory",
            config="trajectory:\n  kind: circle\n  center: [2.0, 2.0]\n",
        ),
        Case("config-law-variant", sim + ["--config", "{cfg}"], "law", config="law: !Redundant {}\n"),
        Case("config-law-old-form", sim + ["--config", "{cfg}"], "law", config="law: redundant\n"),
        Case("config-law-tag-unknown", sim + ["--config", "{cfg}"], "law", config="law: !Psychic {}\n"),
        Case("config-law-tag-scalar", sim + ["--config", "{cfg}"], "law", config="law: !Known\n"),
        Case("config-law-key", sim + ["--config", "{cfg}"], "law.subtask", config="law: !Known {subtask: {}}\n"),
        Case("config-old-block", sim + ["--config", "{cfg}"], "subtask", config="subtask: {k_s: 1.0}\n"),
        Case(
            "config-payload-after-end",
            sim + ["--config", "{cfg}", "--duration", "2"],
            "faults.payload_time_s",
            config="faults:\n  payload_kg: 0.5\n  payload_time_s: 5\n",
        ),
        Case("out-empty", ["simulate", "--out", ""], "--out"),
        Case("out-is-file", ["simulate", "--out", "{tmp}/afile"], "--out", files={"afile": b"x"}),
        Case("out-under-file", ["simulate", "--out", "{tmp}/afile/sub"], "--out", files={"afile": b"x"}),
        Case("out-proc", ["simulate", "--out", "/proc/safl-out"], "--out"),
        Case("mc-seeds-zero", mc + ["0"], "--seeds"),
        Case("mc-seeds-negative", mc + ["-3"], "--seeds"),
        Case("mc-seeds-abc", mc + ["abc"], "--seeds"),
        Case("mc-seeds-float", mc + ["1.5"], "--seeds"),
        Case("mc-seeds-empty-range", mc + ["5:2"], "--seeds"),
        Case("mc-seeds-bad-range", mc + ["a:b"], "--seeds"),
        Case("mc-seeds-repeat", mc + ["3,3"], "--seeds"),
        Case("mc-seeds-negative-list", mc + ["1,-2"], "--seeds"),
        Case("mc-workers-zero", mc + ["2", "--workers", "0"], "--workers"),
        Case("mc-workers-abc", mc + ["2", "--workers", "abc"], "--workers"),
        Case("mc-vary-unknown", mc + ["2", "--vary", "bogus=1:2"], "--vary"),
        Case("mc-vary-order", mc + ["2", "--vary", "link_mass_scale=2:1"], "--vary"),
        Case("mc-vary-form", mc + ["2", "--vary", "link_mass_scale"], "--vary"),
        Case("mc-vary-nan", mc + ["2", "--vary", "link_mass_scale=nan:1"], "--vary"),
        Case("mc-out-file", ["montecarlo", "--seeds", "2", "--out", "{tmp}/afile"], "--out", files={"afile": b"x"}),
        Case("mc-config-bad", mc + ["2", "--config", "{cfg}"], "gains.K_r", config="gains:\n  K_r: [1]\n"),
        Case("mc-duration-1e9", mc + ["2", "--duration", "1e9"], "duration_s"),
        Case("rep-seeds-zero", rep + ["--seeds", "0"], "--seeds"),
        Case("rep-duration-negative", rep + ["--duration", "-5"], "--duration"),
        Case("rep-duration-1e9", rep + ["--duration", "1e9"], "--duration"),
        Case("rep-out-file", ["reproduce", "--out", "{tmp}/afile"], "--out", files={"afile": b"x"}),
        Case("rep-mode", rep + ["--mode", "real"], "--mode"),
        Case("lyap-duration", ["check-lyapunov", "--duration", "-1"], "--duration"),
        Case("lyap-scenario", ["check-lyapunov", "--scenario", "known-jacobian-sim-to-real"], "--scenario"),
        Case("show-config-bad", ["show-config", "--config", "{cfg}"], "robot.q0", config="robot:\n  q0: [1]\n"),
        Case("unknown-command", ["frobnicate"], "frobnicate"),
        Case("no-command", [], "COMMAND"),
        Case("unknown-option", ["simulate", "--bogus"], "--bogus"),
        # streamed targets and the station's engine (docs/robot.md): refused before the drive listens
        Case("drive-targets-channel", ["drive", "--out", "{out}", "--targets", "bad name"], "target_channel"),
        Case(
            "drive-targets-bridge-alone",
            ["drive", "--out", "{out}", "--targets-bridge", "127.0.0.1:47000"],
            "--targets",
        ),
        Case(
            "drive-targets-bridge-remote",
            ["drive", "--out", "{out}", "--targets", "SAFL_TARGET", "--targets-bridge", "10.0.0.1:5"],
            "--targets-bridge",
        ),
        Case("station-engine-unknown", ["station", "--engine", "bullet"], "--engine"),
    ]
    return c


ALL = scenario_cases() + cli_cases()


def _materialize(case: Case, tmp: Path) -> tuple[list[str], Path]:
    out = tmp / "out"
    cfg = tmp / "cfg.yaml"
    if case.config is not None:
        cfg.write_text(case.config)
    for name, data in case.files.items():
        (tmp / name).write_bytes(data)
    argv = [a.replace("{out}", str(out)).replace("{cfg}", str(cfg)).replace("{tmp}", str(tmp)) for a in case.argv]
    return argv, out


@dataclass
class Outcome:
    code: int | None
    err: str
    out_written: bool
    hung: bool = False


def _lines(err: str) -> list[str]:
    return [
        ln
        for ln in err.splitlines()
        if ln.strip()
        and not ln.startswith("safl: warning:")
        and not ln.lstrip().startswith("\r")
        and "simulated" not in ln
    ]


def classify(case: Case, o: Outcome, *, checked: bool) -> str:
    """One of: ok, segfault, hang, traceback, silent (invalid accepted), unnamed (message
    does not name the field), multiline, written (rejected but --out written), wrong
    (valid value rejected, or exit code not in {0, 1, 2})."""
    if o.hung:
        return "hang"
    if o.code is not None and o.code < 0:
        return "segfault" if o.code == -signal.SIGSEGV else f"signal{-o.code}"
    if "Traceback" in o.err:
        return "traceback"
    lines = _lines(o.err)
    if case.verdict == "a" or case.verdict == "*" and o.code in (0, 1):
        if o.code == 0 or (o.code == 1 and not checked and len(lines) == 1):
            return "ok"
        if case.verdict == "a":
            return "wrong"
    if o.code == 0:
        return "silent"
    if o.code not in (1, 2):
        return "wrong"
    if len(lines) != 1:
        return "multiline"
    if case.field not in lines[0]:
        return "unnamed"
    if case.verdict == "f" and "--force" not in lines[0]:
        return "wrong"
    if o.out_written:
        return "written"
    return "ok"


def run_in_process(case: Case, tmp: Path) -> Outcome:
    """``safl.cli.main(argv)`` in this process (scenario mutations with ``--check``: an
    accepted value is validated, not simulated)."""
    import contextlib
    import io

    argv, out = _materialize(case, tmp)
    if argv[:1] in (["simulate"], ["montecarlo"]):
        argv = argv + ["--check"]
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(argv)
    return Outcome(code, err.getvalue(), out.exists())


def run_subprocess(case: Case, tmp: Path, *, check: bool, duration: float | None = 1.0) -> Outcome:
    argv, out = _materialize(case, tmp)
    if check and argv and argv[0] in ("simulate", "montecarlo"):
        argv = argv + ["--check"]
    elif (
        duration is not None
        and argv[:1] == ["simulate"]
        and "duration_s" not in case.id
        and "--duration" not in argv
        and "simulator.max_step_size" not in case.id
    ):
        argv = argv + ["--duration", str(duration)]
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg")
    try:
        p = subprocess.run(
            [PY, "-m", "safl.cli", *argv], capture_output=True, text=True, timeout=TIME_BOUND_S, env=env, cwd=tmp
        )
    except subprocess.TimeoutExpired as err:
        return Outcome(
            None,
            (err.stderr or b"").decode() if isinstance(err.stderr, bytes) else str(err.stderr),
            out.exists(),
            hung=True,
        )
    return Outcome(p.returncode, p.stderr, out.exists() and p.returncode != 0)


def test_battery_size_and_coverage():
    assert len(ALL) >= 150
    names = {c.id.split(":")[0] for c in ALL if ":" in c.id}
    assert names == set(available_scenarios())  # every committed scenario is mutated
    tags = {c.id.rsplit("=", 1)[1] for c in ALL if ":" in c.id}
    assert {"type", "nan", "inf", "-inf", "zero", "negative", "huge", "length", "misspelt"} <= tags


#: default suite: every CLI case, every accepted value, every other rejected mutation
#: (about 540 cases, a few seconds); the opt-in slow tier runs all of them
DEFAULT = [c for i, c in enumerate(ALL) if ":" not in c.id or c.verdict != "r" or i % 2 == 0]


def _check_in_process(cases, tmp_path):
    failures = []
    for i, case in enumerate(cases):
        if case.argv[:1] == ["reproduce"] and case.verdict != "r":
            continue
        tmp = tmp_path / f"c{i}"
        tmp.mkdir()
        o = run_in_process(case, tmp)
        verdict = classify(case, o, checked=True)
        if verdict != "ok":
            failures.append(f"{case.id}: {verdict}: exit {o.code}, stderr {o.err.strip()!r}")
    assert not failures, "\n".join(failures[:30])


@pytest.mark.filterwarnings("ignore:.*old law format:FutureWarning")  # the old-form cases (converted, then refused)
def test_bad_inputs_in_process(tmp_path):
    """The default cases through ``main(argv)``: all must be classified ``ok``."""
    assert len(DEFAULT) >= 150
    _check_in_process(DEFAULT, tmp_path)


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:.*old law format:FutureWarning")
def test_all_bad_inputs_in_process(tmp_path):
    _check_in_process(ALL, tmp_path)


def test_classifier_negative_controls():
    """The classifier flags each failure kind (so the battery can fail)."""
    c = Case("x", [], "gains.K_r")
    assert classify(c, Outcome(0, "", False), checked=True) == "silent"
    assert classify(c, Outcome(-signal.SIGSEGV, "", False), checked=False) == "segfault"
    assert classify(c, Outcome(None, "", False, hung=True), checked=False) == "hang"
    assert classify(c, Outcome(1, "Traceback (most recent call last):\n", False), checked=False) == "traceback"
    assert classify(c, Outcome(2, "safl: error: could not convert string to float\n", False), checked=True) == "unnamed"
    assert classify(c, Outcome(2, "safl: error: gains.K_r: bad\nmore\n", False), checked=True) == "multiline"
    assert classify(c, Outcome(2, "safl: error: gains.K_r: bad\n", True), checked=True) == "written"
    assert classify(c, Outcome(2, "safl: error: gains.K_r: bad\n", False), checked=True) == "ok"
    assert classify(Case("y", [], "gains.Gamma_w", "a"), Outcome(2, "x\n", False), checked=True) == "wrong"


#: a handful of real processes in the default suite (the issue's worst cases)
SUBPROCESS_IDS = ("known-jacobian:gains.rules_per_input=huge",)  # the 12 500-rule hang


@pytest.mark.parametrize("case_id", SUBPROCESS_IDS)
def test_bad_input_subprocess(case_id, tmp_path):
    (case,) = [c for c in ALL if c.id == case_id]
    o = run_subprocess(case, tmp_path, check=False)
    verdict = classify(case, o, checked=False)
    assert verdict == "ok", f"{verdict}: exit {o.code}, stderr {o.err!r}"


@pytest.mark.slow
@pytest.mark.parametrize("case", ALL, ids=[c.id for c in ALL])
def test_bad_input_subprocess_full(case, tmp_path):
    """Every case in a real process, without --check: accepted values simulate 1 s."""
    o = run_subprocess(case, tmp_path, check=False)
    verdict = classify(case, o, checked=False)
    assert verdict == "ok", f"{verdict}: exit {o.code}, stderr {o.err!r}"


def _report(use_subprocess: bool) -> None:  # pragma: no cover - manual report
    import collections
    import tempfile

    counts = collections.Counter()
    bad = []
    for case in ALL:
        with tempfile.TemporaryDirectory() as d:
            tmp = Path(d)
            o = run_subprocess(case, tmp, check=False) if use_subprocess else run_in_process(case, tmp)
            v = classify(case, o, checked=not use_subprocess)
            counts[v] += 1
            lines = _lines(o.err)
            counts["exit0"] += int(o.code == 0)
            counts["exit1"] += int(o.code == 1)
            counts["exit2"] += int(o.code == 2)
            counts["one_line_naming_field"] += int(o.code in (1, 2) and len(lines) == 1 and case.field in lines[0])
            if v != "ok":
                bad.append((case.id, v, o.code, o.err.strip()[:200]))
    print(f"{len(ALL)} cases: {dict(counts)}")
    for b in bad:
        print(b)


if __name__ == "__main__":  # pragma: no cover
    _report("--subprocess" in sys.argv)
