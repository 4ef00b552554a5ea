"""One validation layer for scenarios and the command line, run before any work starts.

Three stages, each raising :class:`ConfigError` (a ``ValueError``) with one line that names
the field and its valid range:

1. :func:`read_yaml_mapping` / :func:`check_yaml_types`: the YAML file itself. It must be a
   readable text file; syntax errors are reported with line and column (and the nearest
   key); duplicated keys are rejected (plain YAML silently keeps the last one); every
   value must have the type of its field (a number for a float, a list of numbers for a
   vector, a mapping for a nested block), and unknown keys are named with the closest
   valid spelling.
2. :func:`validate_scenario` (the one scenario-level check, once per run; the field rules it
   calls are the systems' own ``validate_*`` functions and :mod:`safl.systems.checks`, which
   the systems built from Python use too):
   finiteness, ranges, list lengths for the robot (sizes from the robot registry,
   :mod:`safl.models.robots.registry`), cross-field checks (step sizes, event times inside the run,
   bounds ordered, initial estimates inside their sets, law and robot compatible), the
   chosen law's own options (``law.validate``).
3. :func:`check_cost`: an estimate of the work (:func:`estimate_cost`: continuous states,
   rules, integrator steps, controller samples) that refuses settings that cannot finish
   in reasonable time (a 12 500-rule network, a 1e9 s run, a 1e-9 s step cap, an
   adaptation gain of 1e12 that makes the loop so stiff the integrator crawls) unless the
   caller passes ``force=True`` (``--force`` on the command line).

The checks read the configuration objects by attribute only, so they work on the
dataclasses wherever those are defined.
"""

from __future__ import annotations

import dataclasses as dc
import difflib
import math
import typing
import weakref
from pathlib import Path

import yaml
from safl.models.scenarios.schema import ENGINES, engine_step_s
from safl.systems.checks import (
    MAX_SEED,
    ConfigError,
    _check_bool,
    _fail,
    _fmt,
    check_choice,
    check_int,
    check_real,
    check_vector,
)
from safl.systems.control.config import LAW_CONFIGS, LawConfig, validate_afl_config
from safl.systems.robot_interface.config import validate_robot_interface
from safl.systems.sim_to_real.config import validate_faults, validate_sim_to_real

# ----------------------------------------------------------------------------- limits
#: soft limits (refused unless ``force``): beyond them a run does not finish in useful time
MAX_DURATION_S = 1.0e4
MAX_STEPS = 2.0e7  # integrator steps forced by a step cap, a discrete plant or sampling events
MAX_RULES = 2000  # a = 5 * prod(rules_per_input)
MAX_STATES = 5000  # continuous states of the controller + plant
MAX_GAIN = 1.0e4  # K_r, alpha, adaptation gains, leakages, k_s, Gamma_J
#: hard limits
#: largest accepted divergence guard max_task_error_m [m]
MAX_TASK_ERROR_M = 10.0
#: coordinates of the paper's trajectory (50) ``trajectory.x0`` (the sizes of every robot
#: come from the registry, :func:`safl.models.robots.registry.robot_sizes`)
NUM_TASK = 2
NUM_SIGNALS = 5  # chi = [x, xdot, x_d, xdot_d, xddot_d]


# ----------------------------------------------------------------------------- YAML files
class _DuplicateKey(Exception):
    def __init__(self, key: str, line: int, column: int):
        super().__init__(key)
        self.key, self.line, self.column = key, line, column


class _Key(str):
    """A mapping key that remembers where it was written."""

    line: int = 0
    column: int = 0


class _MarkedLoader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
    """SafeLoader (the resolver Drake's ``yaml_load_typed`` uses; libyaml's fast parser when
    available) that rejects duplicated keys and keeps the line/column of every key and
    value."""


def _construct_mapping(loader, node, deep=False):
    out = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        if isinstance(key, str):
            k = _Key(key)
            k.line, k.column = key_node.start_mark.line + 1, key_node.start_mark.column + 1
        else:
            k = key
        if key in out:
            raise _DuplicateKey(str(key), key_node.start_mark.line + 1, key_node.start_mark.column + 1)
        value = loader.construct_object(value_node, deep=True)
        out[k] = _Marked.wrap(value, value_node)
    return out


class _Marked:
    """Position of a value node (kept beside the value in :data:`_POSITIONS`)."""

    @staticmethod
    def wrap(value, node):
        _POSITIONS[id(value)] = (node.start_mark.line + 1, node.start_mark.column + 1)
        _KEEP.append(value)  # keep ids unique while the tree is checked
        return value


class _ScalarTag(Exception):
    def __init__(self, tag: str, line: int, column: int):
        super().__init__(tag)
        self.tag, self.line, self.column = tag, line, column


def _construct_tagged(loader, suffix, node):
    """A ``!Tag`` mapping (a choice of a union, e.g. ``law: !Redundant {...}``): the mapping
    with the tag under ``"_tag"``, as Drake's loader reads it."""
    if not isinstance(node, yaml.MappingNode):
        raise _ScalarTag("!" + suffix, node.start_mark.line + 1, node.start_mark.column + 1)
    out = _construct_mapping(loader, node)
    out["_tag"] = "!" + suffix
    return out


_POSITIONS: dict[int, tuple[int, int]] = {}
_KEEP: list = []
_MarkedLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
_MarkedLoader.add_multi_constructor("!", _construct_tagged)


def _where(value, key=None) -> str:
    pos = _POSITIONS.get(id(value)) if isinstance(value, (list, dict)) else None
    if pos is None and isinstance(key, _Key):
        pos = (key.line, key.column)
    return f" (line {pos[0]}, column {pos[1]})" if pos else ""


def _key_near(text: str, line: int) -> str | None:
    """Dotted path of the last ``key:`` at or above 1-based ``line`` (indentation nesting)."""
    stack: list[tuple[int, str]] = []
    found = None
    for raw in text.splitlines()[: max(line, 1)]:
        raw = raw.expandtabs(8)
        stripped = raw.lstrip(" ")
        if not stripped or stripped.startswith("#") or ":" not in stripped:
            continue
        name = stripped.split(":", 1)[0].strip().lstrip("- ")
        if not name.replace("_", "").isalnum():
            continue
        indent = len(raw) - len(stripped)
        while stack and stack[-1][0] >= indent:
            stack.pop()
        stack.append((indent, name))
        found = ".".join(n for _, n in stack)
    return found


def read_yaml_mapping(path, label: str = "--config") -> dict:
    """Reads YAML file ``path`` into a (possibly empty) mapping, with clear errors.

    Raises:
        ConfigError: ``path`` missing, a directory, unreadable, not UTF-8 text, a YAML
            syntax error (line, column and the nearest key), a duplicated key, or a top
            level that is not a mapping.
    """
    p = Path(path)
    if str(path) == "":
        _fail(label, "expected the path of a YAML file, got an empty string")
    if not p.exists():
        _fail(label, f"file {str(p)!r} does not exist")
    if p.is_dir():
        _fail(label, f"{str(p)!r} is a directory; expected a YAML file")
    try:
        data = p.read_bytes()
    except OSError as err:
        _fail(label, f"cannot read {str(p)!r}: {err.strerror or err}")
    nul = data.find(bytes(1))
    if nul >= 0:
        _fail(label, f"{str(p)!r} is a binary file (NUL byte at offset {nul}); expected YAML text")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        _fail(
            label,
            f"{str(p)!r} is not UTF-8 text (byte 0x{data[err.start]:02x} at offset {err.start}); expected a YAML file",
        )
    return parse_yaml_mapping(text, label=f"{label} {str(p)!r}")


def parse_yaml_mapping(text: str, label: str = "config") -> dict:
    """Parses YAML ``text`` (see :func:`read_yaml_mapping`)."""
    _POSITIONS.clear()
    _KEEP.clear()
    try:
        data = yaml.load(text, Loader=_MarkedLoader)
    except _DuplicateKey as err:
        field = _key_near(text, err.line) or err.key
        _fail(
            field,
            f"duplicated key in {label} at line {err.line}, column {err.column} (YAML would silently "
            f"keep only the last value)",
        )
    except _ScalarTag as err:
        field = _key_near(text, err.line) or "config"
        _fail(
            field,
            f"the tag {err.tag} at line {err.line}, column {err.column} of {label} needs a mapping of its options "
            f"(write {err.tag} {{}} for none)",
        )
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        line, col = (mark.line + 1, mark.column + 1) if mark else (0, 0)
        near = _key_near(text, line)
        problem = " ".join(str(err.problem or err.context or "syntax error").split())
        field = near if near else "config"
        _fail(field, f"YAML syntax error in {label} at line {line}, column {col}: {problem}")
    except yaml.YAMLError as err:
        _fail("config", f"YAML error in {label}: {' '.join(str(err).split())}")
    if data is None:
        return {}
    if not isinstance(data, dict):
        _fail("config", f"{label}: expected a mapping of scenario fields at the top level, got {type(data).__name__}")
    return data


def _fields_of(schema) -> list[tuple[str, object]]:
    if dc.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return [(f.name, hints.get(f.name, f.type)) for f in dc.fields(schema)]
    if hasattr(schema, "__fields__"):  # pybind11 structs (Drake's SimulatorConfig)
        return [(f.name, f.type) for f in schema.__fields__]
    return []


def _is_struct(t) -> bool:
    return isinstance(t, type) and bool(_fields_of(t))


def _is_union(t) -> bool:
    return typing.get_origin(t) is typing.Union


def union_tags(t) -> list[str]:
    """The YAML tags of the alternatives of the union type ``t`` (``!ClassName``, as Drake's
    ``yaml_load_typed`` matches them)."""
    return ["!" + a.__name__ for a in typing.get_args(t)]


def _check_union(field: str, t, value, key) -> None:
    """A tagged mapping choosing one alternative of the union ``t``; then that alternative's keys and types."""
    tags = union_tags(t)
    choices = ", ".join(f"{tag} {{...}}" for tag in tags)
    if not isinstance(value, dict) or "_tag" not in value:
        got = "an untagged mapping" if isinstance(value, dict) else _fmt(value)
        _fail(field, f"expected one of {choices} (a tag and its options), got {got}{_where(value, key)}")
    tag = value["_tag"]
    if tag not in tags:
        close = difflib.get_close_matches(tag, tags, n=1)
        hint = f"; did you mean {close[0]}?" if close else ""
        _fail(field, f"unknown tag {tag}{_where(value, key)}; expected one of {', '.join(tags)}{hint}")
    schema = typing.get_args(t)[tags.index(tag)]
    options = {k: v for k, v in value.items() if k != "_tag"}
    if not _fields_of(schema) and options:
        k = next(iter(options))
        _fail(f"{field}.{k}", f"unknown key{_where(None, k)}; {tag} takes no options (write {tag} {{}})")
    if options or _fields_of(schema):
        check_yaml_types(options, schema, prefix=f"{field}.")


def _type_name(t) -> str:
    if t is float:
        return "a number"
    if t is int:
        return "an integer"
    if t is bool:
        return "true or false"
    if t is str:
        return "a string"
    origin = typing.get_origin(t)
    if origin in (list, typing.List):
        (elem,) = typing.get_args(t) or (float,)
        return f"a list of {'numbers' if elem is float else 'integers' if elem is int else 'values'}"
    return "a mapping of fields"


def _check_scalar(field: str, t, value, key) -> None:
    where = _where(value, key)
    bad = (
        f"expected {_type_name(t)}, got {_fmt(value) if not isinstance(value, (dict, list)) else type(value).__name__}"
    )
    if t is bool:
        if not isinstance(value, bool):
            _fail(field, bad + where)
    elif t is float:
        if isinstance(value, bool) or value is None:
            _fail(field, bad + where)
        if isinstance(value, (int, float)):
            return
        if isinstance(value, str):
            try:
                float(value)
                return
            except ValueError:
                pass
        _fail(field, bad + where)
    elif t is int:
        if isinstance(value, bool) or value is None:
            _fail(field, bad + where)
        if isinstance(value, int):
            return
        if isinstance(value, float) and math.isfinite(value) and value == int(value):
            return
        if isinstance(value, str):
            try:
                int(value)
                return
            except ValueError:
                pass
        _fail(field, bad + where)
    elif t is str:
        if not isinstance(value, str):
            _fail(field, bad + where)


def check_yaml_types(data, schema, prefix: str = "") -> None:
    """Checks the raw YAML ``data`` (from :func:`read_yaml_mapping`) against ``schema`` (a
    dataclass or a pybind11 struct): unknown keys (with the closest valid name), and the
    type of every value, naming the dotted field and the line/column."""
    fields = dict(_fields_of(schema))
    if not isinstance(data, dict):
        name = prefix.rstrip(".") or "config"
        _fail(
            name,
            f"expected a mapping of fields ({', '.join(fields)}), got "
            f"{_fmt(data) if not isinstance(data, list) else 'a list'}{_where(data)}",
        )
    for key, value in data.items():
        if prefix == "" and isinstance(key, str) and key.startswith("_"):
            continue  # Drake drops root-level private keys (YAML anchors/templates)
        field = f"{prefix}{key}"
        if key == "_tag":  # a !Tag on a block that is not a union
            name = prefix.rstrip(".") or "config"
            _fail(name, f"unexpected tag {value}{_where(data)}; a tag chooses a law (law: !Known {{}}, ...) only")
        if key not in fields:
            close = difflib.get_close_matches(str(key), list(fields), n=1)
            hint = f"; did you mean {prefix}{close[0]}?" if close else ""
            _fail(
                field,
                f"unknown key{_where(None, key)}; valid keys{' of ' + prefix.rstrip('.') if prefix else ''}: "
                f"{', '.join(fields)}{hint}",
            )
        t = fields[key]
        origin = typing.get_origin(t)
        if _is_union(t):
            _check_union(field, t, value, key)
        elif _is_struct(t):
            check_yaml_types(value, t, prefix=f"{field}.")
        elif origin in (list, typing.List):
            (elem,) = typing.get_args(t) or (float,)
            if not isinstance(value, list):
                _fail(
                    field,
                    f"expected {_type_name(t)} like [1.0, 2.0], got "
                    f"{_fmt(value) if not isinstance(value, dict) else 'a mapping'}{_where(value, key)}",
                )
            for i, v in enumerate(value):
                if isinstance(v, (list, dict)):
                    _fail(field, f"expected {_type_name(t)}, entry {i} is a {type(v).__name__}{_where(value, key)}")
                _check_scalar(f"{field}[{i}]", elem, v, key)
        else:
            if isinstance(value, (list, dict)):
                _fail(
                    field,
                    f"expected {_type_name(t)}, got a {'list' if isinstance(value, list) else 'mapping'}"
                    f"{_where(value, key)}",
                )
            _check_scalar(field, t, value, key)


# ----------------------------------------------------------------------------- values
#: the scenarios validated in this process: ``id -> (weak reference, repr at validation)``
_VALIDATED: dict = {}


def validate_scenario(s) -> None:
    """Every field of scenario ``s``: type, finiteness, range, length, cross-field checks.

    A run validates once: a scenario validated before and unchanged since (the same object
    with the same ``repr``, which holds every field) is not checked again, so the loaders,
    the builder and the command line may each call this without repeating the work.

    Raises:
        ConfigError: the first bad field, one line naming it and its valid range.
    """
    key = repr(s)
    seen = _VALIDATED.get(id(s))
    if seen is not None and seen[0]() is s and seen[1] == key:
        return
    check_scenario_fields(s)
    try:
        _VALIDATED[id(s)] = (weakref.ref(s), key)
    except TypeError:  # an object without weak references: validated, not remembered
        pass


def check_scenario_fields(s) -> None:
    """The checks of :func:`validate_scenario`, every time (no memo)."""
    if not isinstance(s.name, str):
        _fail("name", f"expected a string, got {_fmt(s.name)}")
    from safl.models.robots.registry import robot_names, robot_sizes  # the registries (imported here: heavy modules)
    from safl.systems.control.factory import CONTROLLERS
    from safl.systems.tasks.trajectories import TRAJECTORY_KINDS

    law = s.law
    if not isinstance(law, tuple(LAW_CONFIGS.values())):
        tags = ", ".join(f"{tag} {{...}}" for tag in union_tags(LawConfig))
        _fail("law", f"expected one of {tags} (a law configuration of safl.systems.control.config), got {_fmt(law)}")
    check_choice("controller", s.controller, list(CONTROLLERS))
    duration = check_real("duration_s", s.duration_s, 0.0, None, lo_open=True, unit="s")
    check_int("seed", s.seed, 0, MAX_SEED)
    check_real(
        "max_task_error_m",
        s.max_task_error_m,
        0.0,
        MAX_TASK_ERROR_M,
        lo_open=True,
        unit="m",
        note="divergence guard on |e|",
    )
    check_real("log_period_s", s.log_period_s, 0.0, duration, unit="s", note="0 logs after every integrator step")
    # robot
    r = s.robot
    variant = check_choice("robot.variant", r.variant, robot_names())
    n, m = robot_sizes(variant)
    m_position = m  # the position path's coordinates
    check_choice("robot.task", r.task, ["position", "pose"])
    check_real("robot.characteristic_length_m", r.characteristic_length_m, 0.0, 100.0, lo_open=True, unit="m")
    check_vector("robot.tool_offset", r.tool_offset, (3, 0), -2.0, 2.0, unit="m", note="the tool point in E (or none)")
    if r.task == "pose":  # position and orientation: 6 task coordinates (systems/tasks/pose.py)
        if m != 3:
            _fail(
                "robot.task", f"'pose' needs a spatial arm (3-D position task), robot.variant {variant!r} has m = {m}"
            )
        m = 6
        if law.name == "uncertain":
            from safl.systems.control.uncertain import POSE_REFUSAL

            _fail("law", POSE_REFUSAL.split(": ", 1)[1])
    if not law.fits(n, m):
        tag = f"!{type(law).__name__}"
        fit = [v for v in robot_names() if law.fits(*robot_sizes(v))]
        other = [f"!{c.__name__}" for c in LAW_CONFIGS.values() if c.fits(n, m)]
        _fail(
            "law",
            f"{tag} needs {law.needs}, robot.variant {variant!r} has n = {n} joints, m = {m} task coordinates; "
            f"robots that fit: {', '.join(fit) or 'none registered'}; laws that fit {variant!r}: "
            f"{', '.join(other) or 'none'}",
        )
    # empty q0 / v0: the arm's nominal configuration / rest
    check_vector(
        "robot.q0",
        r.q0,
        (n, 0),
        -2 * math.pi,
        2 * math.pi,
        unit="rad",
        note=f"joint angles, one per driven joint of {variant} (or none: its nominal q0)",
    )
    check_vector(
        "robot.v0",
        r.v0,
        (n, 0),
        -100.0,
        100.0,
        unit="rad/s",
        note=f"joint rates, one per driven joint of {variant} (or none: at rest)",
    )
    check_real("robot.time_step", r.time_step, 0.0, 0.1, unit="s", note="0 = continuous plant")
    if r.urdf:  # your arm (models/scenarios/own_arm.py): resolved into a registry entry before validation
        from safl.models.scenarios.own_arm import variant_name

        if variant != variant_name(r.urdf, r.end_effector_frame):
            _fail(
                "robot.urdf",
                "not resolved: load the scenario with load_scenario, or call "
                "safl.models.scenarios.own_arm.resolve_robot "
                "before validating it",
            )
        check_vector("robot.p_EP", r.p_EP, (3, 0), -10.0, 10.0, unit="m", note="the task point in its link")
        check_vector(
            "robot.reflected_inertia", r.reflected_inertia, (n, 1, 0), 0.0, 100.0, unit="kg m^2", note="rho G^2"
        )
    else:
        for key in ("end_effector_frame", "p_EP", "reflected_inertia", "task_axes"):
            if len(getattr(r, key)):
                _fail(f"robot.{key}", "only with robot.urdf (your arm's file); a registered variant has its own")
    # trajectory
    tr = s.trajectory
    check_choice("trajectory.kind", tr.kind, list(TRAJECTORY_KINDS))
    check_vector("trajectory.x0", tr.x0, NUM_TASK, -10.0, 10.0, unit="m", note="task coordinates (x, z)")
    check_vector(
        "trajectory.center", tr.center, m_position, -10.0, 10.0, unit="m", note=f"task coordinates of {variant}"
    )
    check_real("trajectory.radius", tr.radius, 0.0, 10.0, lo_open=True, unit="m")
    check_real("trajectory.rate", tr.rate, -1e3, 1e3, unit="rad/s")
    check_real("trajectory.phase", tr.phase, -1e3, 1e3, unit="rad")
    # the m-D kinds (empty lists: unused / default); which kind needs which is checked in
    # _check_sizes
    for name in ("axis_u", "axis_v"):
        axis = getattr(tr, name)
        if isinstance(axis, (list, tuple)) and len(axis) == 0:
            continue
        a = check_vector(
            f"trajectory.{name}",
            axis,
            m_position,
            -1.0,
            1.0,
            note=f"entries of a unit vector in the task coordinates of {variant} (or none)",
        )
        if abs(math.sqrt(sum(x * x for x in a)) - 1.0) > 1e-9:
            _fail(f"trajectory.{name}", f"must be a unit vector (norm 1 within 1e-9), got {_fmt(list(axis))}")
    if len(tr.axis_u) and len(tr.axis_v) and abs(sum(x * y for x, y in zip(tr.axis_u, tr.axis_v))) > 1e-9:
        _fail(
            "trajectory.axis_u, trajectory.axis_v",
            f"must be orthogonal (|u . v| <= 1e-9), got {_fmt(list(tr.axis_u))}, {_fmt(list(tr.axis_v))}",
        )
    for name, lo, hi, unit in (
        ("amplitude", 0.0, 10.0, "m"),
        ("frequency", -1e3, 1e3, "rad/s"),
        ("phases", -1e3, 1e3, "rad"),
    ):
        vec = getattr(tr, name)
        check_vector(
            f"trajectory.{name}",
            vec,
            (m_position, 0),
            lo,
            hi,
            unit=unit,
            note=f"entries, one per task coordinate of {variant} (or none)",
        )
    check_real("trajectory.half_width", tr.half_width, 0.0, 10.0, lo_open=True, unit="m")
    check_real("trajectory.half_height", tr.half_height, 0.0, 10.0, lo_open=True, unit="m")
    check_real("trajectory.smooth_start_s", tr.smooth_start_s, 0.0, MAX_DURATION_S, unit="s", note="0 = off")
    _validate_orientation(s)
    validate_afl_config(s.gains, n, m)
    _validate_simulator(s.simulator, duration)
    validate_sim_to_real(s.sim_to_real, duration, m)
    validate_faults(s.faults, duration)
    validate_robot_interface(s.robot_interface, n)  # (safl drive / station)
    law.validate(n, m, prefix="law.")  # the chosen law's own options
    _check_sizes(s, n, m_position)
    _validate_engine(s)


def _validate_orientation(s) -> None:
    """``trajectory.orientation`` against ``robot.task`` (the path's own checks:
    :class:`~safl.systems.tasks.pose_trajectories.OrientationPath`, at the start orientation)."""
    o = s.trajectory.orientation
    from safl.systems.tasks.pose_trajectories import ORIENTATION_KINDS, OrientationPath

    check_choice("trajectory.orientation.kind", o.kind, list(ORIENTATION_KINDS))
    for name, size in (("quaternion_wxyz", 4), ("axis_E", 3)):
        vec = getattr(o, name)
        if len(vec):  # a unit vector, or none
            a = check_vector(f"trajectory.orientation.{name}", vec, size, -1.0, 1.0, note="a unit vector (or none)")
            if abs(math.sqrt(sum(x * x for x in a)) - 1.0) > 1e-6:
                _fail(f"trajectory.orientation.{name}", f"must have unit norm (within 1e-6), got {_fmt(list(vec))}")
    check_real("trajectory.orientation.start_s", o.start_s, 0.0, MAX_DURATION_S, unit="s")
    check_real("trajectory.orientation.duration_s", o.duration_s, 0.0, MAX_DURATION_S, unit="s", note="> 0 for target")
    for name, unit in (("amplitude_rad", "rad"), ("rate", "rad/s"), ("phase", "rad")):
        check_real(f"trajectory.orientation.{name}", getattr(o, name), -1e4, 1e4, unit=unit)
    if s.robot.task != "pose":
        if o.kind != "none":
            _fail("trajectory.orientation.kind", f"{o.kind!r} needs robot.task: pose (the task is the position)")
        return
    if o.kind == "none":
        _fail("trajectory.orientation.kind", "a pose task needs an orientation path: hold, target or tool_axis")
    if s.sim_to_real.task_sensor:
        _fail(
            "sim_to_real.task_sensor", "not available on a pose task (the sensor measures the position); switch it off"
        )
    OrientationPath(o, [1.0, 0.0, 0.0, 0.0], s.trajectory.smooth_start_s)  # raises the field's one line


def _validate_engine(s) -> None:
    """``engine``: one of :data:`~safl.models.scenarios.schema.ENGINES`; ``"mujoco"`` needs the package
    and refuses (for now) what its :class:`~safl.systems.engines.mujoco_plant.MujocoPlant` does not
    model: the faults, the sim-to-real sensors, the effort meter."""
    check_choice("engine", s.engine, ENGINES)
    if s.engine != "mujoco":
        return
    refused = "not supported with engine mujoco (yet); switch it off or use engine drake"
    if s.faults.any():
        _fail("faults", refused)
    if s.sim_to_real.any_sensor() or s.sim_to_real.task_sensor:
        _fail("sim_to_real", f"encoder, velocity_estimator, torque_saturation and task_sensor are {refused}")
    if s.effort_beyond_gravity:
        _fail("effort_beyond_gravity", refused)
    try:
        import mujoco  # noqa: F401
    except ImportError:
        _fail("engine", "mujoco needs the optional extra mujoco (pip install 'safl[mujoco]')")


def _size(field: str, value, size: int, what: str, allow_empty: str = "") -> None:
    """One-line size check: ``field`` must have ``size`` entries (or none, if ``allow_empty``
    says what empty means)."""
    k = len(value)
    if k == size or (allow_empty and k == 0):
        return
    empty = f" or none ({allow_empty})" if allow_empty else ""
    _fail(field, f"expected {size} entries ({what}){empty}, got {k}: {list(value)}")


def _check_sizes(s, n: int, m: int) -> None:
    """The trajectory fields that each kind needs, against the robot's ``m`` task coordinates."""
    arm = f"robot.variant {s.robot.variant!r}"
    task = f"one per task coordinate of {arm}"
    tr = s.trajectory
    if tr.kind == "paper" and m != NUM_TASK:
        _fail("trajectory.kind", f"'paper' (eq. (50)) is 2-D, {arm} has m = {m} task coordinates")
    if tr.kind == "figure_eight" or (tr.kind == "circle" and (tr.axis_u or tr.axis_v or m != 2)):
        _size("trajectory.axis_u", tr.axis_u, m, task)
        _size("trajectory.axis_v", tr.axis_v, m, task)
    if tr.kind == "lissajous":
        _size("trajectory.amplitude", tr.amplitude, m, task)
        _size("trajectory.frequency", tr.frequency, m, task)
        _size("trajectory.phases", tr.phases, m, task, "all 0")


def _validate_simulator(c, duration: float) -> None:
    from pydrake.systems.analysis import GetIntegrationSchemes

    p = "simulator."
    check_choice(p + "integration_scheme", c.integration_scheme, list(GetIntegrationSchemes()))
    _check_bool(p + "use_error_control", c.use_error_control)
    _check_bool(p + "publish_every_time_step", c.publish_every_time_step)
    check_real(p + "max_step_size", c.max_step_size, 0.0, None, lo_open=True, unit="s")
    if c.use_error_control:
        check_real(
            p + "accuracy",
            c.accuracy,
            0.0,
            1.0,
            lo_open=True,
            hi_open=True,
            note="relative accuracy of the error-controlled integrator",
        )
    else:
        check_real(p + "accuracy", c.accuracy, 0.0, 1.0, hi_open=True)
    start = check_real(p + "start_time", c.start_time, None, None, unit="s")
    if start != 0.0:
        _fail(p + "start_time", f"must be 0 s (trajectories, faults and metrics are timed from t = 0), got {start:g}")
    check_real(p + "target_realtime_rate", c.target_realtime_rate, 0.0, 100.0, unit="", note="0 = as fast as possible")


# ----------------------------------------------------------------------------- cost
def estimate_cost(s) -> dict:
    """Work estimate of scenario ``s`` before building anything.

    Returns a dict: ``rules`` (a = 5 prod(rules_per_input), or 5 times the sum of the input
    groups' products), ``states`` (states of the
    plant, the controller's estimates -- continuous, or sampled with ``period_s > 0`` --
    and the quadrature; exact for ``afl`` and ``pd``, an upper bound for the compensators
    with fewer estimates), ``min_steps`` (integrator steps
    the run cannot avoid: ``duration / max_step_size``, the discrete plant's and the
    sampled controller's events), ``expected_evaluations`` (a rough count of derivative
    evaluations: 4 per step for explicit schemes, ``4 + states`` per step for implicit
    ones, which form a Jacobian by differences; 0 for the discrete loop of a real arm, a
    discrete plant with a sampled controller, which has no continuous state), ``discrete``
    (that loop) and ``discrete_updates`` (its events: the plant's steps and the controller's
    samples).
    """
    from safl.models.robots.registry import robot_sizes

    n, m = robot_sizes(s.robot.variant)
    rules = [int(k) for k in s.gains.rules_per_input]
    prod, lo = 0, 0  # rules per signal: one product grid per input group (13)
    for size in [int(g) for g in s.gains.input_groups] or [len(rules)]:
        grid = 1
        for k in rules[lo : lo + size]:
            grid *= k
        prod, lo = prod + grid, lo + size
    a = NUM_SIGNALS * prod
    b = NUM_SIGNALS * sum(int(k) for k in s.gains.rules_per_input)
    estimates = a * n + 2 * b
    if s.controller in ("pd", "computed-torque"):
        estimates = 0
    if s.law.name == "uncertain":
        estimates += n
    states = 2 * n + estimates + 2
    T = float(s.duration_s)
    steps = T / float(s.simulator.max_step_size)
    if engine_step_s(s) > 0:
        steps = max(steps, T / engine_step_s(s))
    if s.sim_to_real.period_s > 0:
        steps = max(steps, T / s.sim_to_real.period_s)
    if s.sim_to_real.task_sensor and not s.sim_to_real.task_sensor_continuous:
        steps = max(steps, T * s.sim_to_real.task_sensor_rate_hz)
    implicit = s.simulator.integration_scheme in ("radau1", "radau3", "implicit_euler", "velocity_implicit_euler")
    per_step = 4 + (states if implicit else 0)
    continuous_sensor = bool(s.sim_to_real.task_sensor and s.sim_to_real.task_sensor_continuous)
    discrete = engine_step_s(s) > 0 and s.sim_to_real.period_s > 0 and not continuous_sensor
    updates = T / engine_step_s(s) + T / s.sim_to_real.period_s if discrete else 0.0
    return {
        "rules": a,
        "states": states,
        "min_steps": steps,
        "expected_evaluations": 0.0 if discrete else steps * per_step,
        "duration_s": T,
        "discrete": discrete,
        "discrete_updates": updates,
    }


def check_cost(s, force: bool = False) -> dict:
    """Refuses (:class:`ConfigError`) settings whose work estimate is absurd, unless
    ``force``; returns :func:`estimate_cost`."""
    c = estimate_cost(s)
    if force:
        return c
    hint = "; pass --force to run anyway"
    if c["duration_s"] > MAX_DURATION_S:
        _fail("duration_s", f"{c['duration_s']:g} s is beyond the supported {MAX_DURATION_S:g} s{hint}")
    if c["rules"] > MAX_RULES:
        _fail(
            "gains.rules_per_input",
            f"{_fmt(list(s.gains.rules_per_input))} gives {c['rules']} rules "
            f"({c['states']} states), beyond the supported {MAX_RULES}{hint}",
        )
    if c["states"] > MAX_STATES:
        _fail("gains.rules_per_input", f"{c['states']} continuous states, beyond the supported {MAX_STATES}{hint}")
    if c["min_steps"] > MAX_STEPS:
        field = "simulator.max_step_size"
        T = c["duration_s"]
        if s.sim_to_real.period_s > 0 and T / s.sim_to_real.period_s >= c["min_steps"]:
            field = "sim_to_real.period_s"
        elif s.robot.time_step > 0 and T / s.robot.time_step >= c["min_steps"]:
            field = "robot.time_step"
        elif s.sim_to_real.task_sensor and T * s.sim_to_real.task_sensor_rate_hz >= c["min_steps"]:
            field = "sim_to_real.task_sensor_rate_hz"
        _fail(
            field,
            f"forces at least {c['min_steps']:.3g} integrator steps over duration_s = {T:g} s, beyond the "
            f"supported {MAX_STEPS:.0e}{hint}",
        )
    g = s.gains
    for name in ("Gamma_w", "Gamma_delta", "Gamma_p", "k_w", "k_delta", "k_p"):
        if getattr(g, name) > MAX_GAIN:
            _fail(
                f"gains.{name}",
                f"{getattr(g, name):g} is beyond the supported [0, {MAX_GAIN:g}] (the loop becomes "
                f"too stiff to integrate in useful time){hint}",
            )
    for name in ("K_r", "alpha"):
        if max(getattr(g, name)) > MAX_GAIN:
            _fail(
                f"gains.{name}",
                f"entries beyond the supported (0, {MAX_GAIN:g}] make the loop too stiff to "
                f"integrate in useful time, got {_fmt(list(getattr(g, name)))}{hint}",
            )
    sub = getattr(s.law, "subtask", None)
    if sub is not None and sub.k_s > MAX_GAIN:
        _fail("law.subtask.k_s", f"{sub.k_s:g} is beyond the supported [0, {MAX_GAIN:g}]{hint}")
    ka = getattr(s.law, "kinematic_adaptation", None)
    if ka is not None and max(ka.Gamma_J, default=0.0) > MAX_GAIN:
        _fail(
            "law.kinematic_adaptation.Gamma_J",
            f"entries beyond the supported [0, {MAX_GAIN:g}], got {_fmt(list(ka.Gamma_J))}{hint}",
        )
    return c


# ----------------------------------------------------------------------------- CLI paths
def check_output_dir(path, label: str = "--out") -> Path:
    """``path`` names a folder that exists and is writable, or can be created. Checked by
    trying (a probe file, or the first missing folder, removed at once), since permission
    bits do not tell (e.g. for root, or under /proc). Nothing is left behind."""
    import tempfile

    if path is None or str(path).strip() == "":
        _fail(label, "expected an output folder, got an empty string")
    p = Path(path)
    if p.exists():
        if not p.is_dir():
            _fail(label, f"{str(p)!r} exists and is not a folder")
        try:
            with tempfile.TemporaryFile(dir=p):
                pass
        except OSError as err:
            _fail(label, f"folder {str(p)!r} is not writable: {err.strerror or err}")
        return p
    missing = p.absolute()
    while not missing.parent.exists():
        missing = missing.parent
    if not missing.parent.is_dir():
        _fail(label, f"cannot create {str(p)!r}: {str(missing.parent)!r} is not a folder")
    try:
        missing.mkdir()
        missing.rmdir()
    except OSError as err:
        _fail(label, f"cannot create {str(p)!r}: {err.strerror or err}")
    return p


def check_output_file(path, label: str) -> Path:
    """``path`` names a file that can be written: not empty, not a folder, in a folder that
    exists and is writable or can be created (:func:`check_output_dir`)."""
    if path is None or str(path).strip() == "":
        _fail(label, "expected a file name, got an empty string")
    p = Path(path)
    if p.is_dir():
        _fail(label, f"{str(p)!r} is a folder; expected a file name")
    check_output_dir(p.parent if str(p.parent) else ".", label)
    return p


def parse_seeds(text: str, label: str = "--seeds") -> list[int]:
    """``N`` (seeds 0..N-1), ``A:B`` (seeds A..B-1, as a Python range) or ``a,b,c``."""
    t = str(text).strip()
    try:
        if ":" in t:
            a, b = t.split(":")
            seeds = list(range(int(a), int(b)))
            if not seeds:
                _fail(label, f"range {t!r} is empty; expected A:B with A < B (seeds A..B-1)")
        elif "," in t:
            seeds = [int(x) for x in t.split(",") if x.strip() != ""]
            if len(set(seeds)) != len(seeds):
                _fail(label, f"list {t!r} repeats a seed")
        else:
            n = int(t)
            if n < 1:
                _fail(label, f"expected a count N >= 1, a range A:B or a list a,b,c, got {t!r}")
            seeds = list(range(n))
    except ValueError as err:
        if isinstance(err, ConfigError):
            raise
        _fail(label, f"expected a count N >= 1, a range A:B (seeds A..B-1) or a list a,b,c of integers, got {t!r}")
    if not seeds:
        _fail(label, f"expected at least one seed, got {t!r}")
    for k in seeds:
        if not 0 <= k <= MAX_SEED:
            _fail(label, f"seeds must be integers in [0, {MAX_SEED}], got {k}")
    return seeds


#: distance [m] between the desired start and the arm's initial end effector above which
#: the command line warns (the controller starts with that error and a torque spike)
START_OFFSET_WARN_M = 0.005


def initial_offset(s) -> float:
    """Distance [m] between the trajectory's start ``x_d(0)`` and the end-effector position
    of the arm at ``robot.q0`` (forward kinematics of the plant model), for a valid ``s``.

    Raises:
        ConfigError: the offset already exceeds ``max_task_error_m`` (the divergence
            guard would stop the run at t = 0).
    """
    import numpy as np
    from safl.models.assembly.controller_side import initial_state, initial_task_position, with_tool_offset
    from safl.models.robots.registry import make_robot_plant
    from safl.systems.tasks.trajectories import make_trajectory

    plant, arm = make_robot_plant(s.robot.variant)
    arm = with_tool_offset(arm, s)
    q0, _ = initial_state(s, arm)  # empty robot.q0: the arm's nominal configuration
    p = initial_task_position(plant, arm, q0)
    tr = s.trajectory
    x_d0 = make_trajectory(tr, x_start=p).evaluate(0.0)[0]  # with a smooth start: x(q0) itself
    d = float(np.linalg.norm(x_d0 - p))
    if not d < s.max_task_error_m:
        fields = (
            "trajectory.x0"
            if tr.kind == "paper"
            else " / ".join(f"trajectory.{k}" for k in ("center", "radius", "phase"))
        )
        _fail(
            fields,
            f"starts at ({x_d0[0]:.4g}, {x_d0[1]:.4g}) m, {d:.3g} m from the arm's initial end "
            f"effector ({p[0]:.4g}, {p[1]:.4g}) m, beyond max_task_error_m = {s.max_task_error_m:g} m "
            f"(the guard would stop the run at t = 0); move the trajectory or robot.q0",
        )
    return d
