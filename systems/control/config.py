"""The controller's typed configurations: gains, rules, projection (:class:`AflConfig`), the
law as a tagged union (:data:`LawConfig`: ``!Known``, ``!Redundant``, ``!Uncertain``), the
subtask and the kinematic adaptation, with their ``validate_*`` checks.

Each dataclass is read from YAML by ``pydrake.common.yaml.yaml_load_typed`` as part of a
scenario (``safl.models.scenarios.schema.Scenario``: an unknown or misspelt key is an error);
each ``validate_*`` raises :class:`~safl.systems.checks.ConfigError` naming the field and its
valid range, before any system is built. Defaults are the paper's Section VI values
(known-Jacobian experiment, 2 task coordinates, the 2-DOF arm of Fig. 1 with joint 1 welded).

NOTE: no ``from __future__ import annotations`` here: ``yaml_load_typed`` reads the field
types of these dataclasses at run time.
"""

import dataclasses as dc
import math
import typing
from typing import List

from safl.systems.checks import (
    _check_bool,
    _fail,
    _fmt,
    _interval,
    check_choice,
    check_int,
    check_real,
    check_vector,
)
from safl.systems.control.feedback_gain import gain_problem


@dc.dataclass
class ProjectionConfig:
    """Outer sets and boundary layers of the smooth projection (see ``projection.py``).

    ``w_hat`` entries in ``[-w_max, w_max]``, ``p_hat`` in ``[-p_max, p_max]``,
    ``Delta_hat`` in ``[delta_min, delta_max]`` with ``delta_min > 0`` (docs/paper-corrections.md §5:
    ``Delta -> 0`` flattens an MF to a constant; the positive floor keeps every MF
    informative). Bounds were fixed before any comparison: ``w_max = 100`` is about 40x the
    largest gravity torque of the reference arm (2.65 N m), ``p_max = 10`` is 10x the
    initial range, ``[0.05, 10]`` spans half-widths of 0.1 m to 20 (input units).
    """

    w_max: float = 100.0
    w_layer: float = 5.0
    p_max: float = 10.0
    p_layer: float = 0.5
    delta_min: float = 0.05
    delta_max: float = 10.0
    delta_layer: float = 0.05


@dc.dataclass
class AflConfig:
    """Gains of the task-space controllers, eqs. (9), (15)-(18); paper Section VI defaults.

    Diagonal gain matrices are given by their diagonals (``K_r``: one entry per driven
    joint, ``alpha``: one per task coordinate); ``K_r`` may instead hold a full symmetric
    positive definite matrix, ``n * n`` entries row by row
    (:mod:`safl.systems.control.feedback_gain`); adaptation gains are scalars times the
    identity, as in the paper (``Gamma_w = I_a``, ``Gamma_Delta = 0.02 I_b``,
    ``Gamma_p = 0.07 I_b``). An adaptation gain or leakage of 0 switches that term off
    (used as a negative control); negative values are rejected.

    Initial estimates are drawn uniformly from the ``*_range`` intervals (the paper:
    ``w_hat(0), p_hat(0)`` in [-1, 1], ``Delta_hat(0)`` in [0, 1]; we draw widths from
    ``[delta_min + delta_layer, 1]``, the part of [0, 1] inside the projection's inner set,
    docs/paper-corrections.md §9). ``w0_zero`` starts ``w_hat`` at exactly 0.
    """

    K_r: List[float] = dc.field(default_factory=lambda: [50.0, 20.0])
    alpha: List[float] = dc.field(default_factory=lambda: [8.0, 7.6])
    Gamma_w: float = 1.0
    Gamma_delta: float = 0.02
    Gamma_p: float = 0.07
    k_w: float = 0.002
    k_delta: float = 0.8
    k_p: float = 0.5
    rules_per_input: List[int] = dc.field(default_factory=lambda: [3, 3])
    input_scaling: List[float] = dc.field(default_factory=list)
    w0_range: List[float] = dc.field(default_factory=lambda: [-1.0, 1.0])
    p0_range: List[float] = dc.field(default_factory=lambda: [-1.0, 1.0])
    delta0_range: List[float] = dc.field(default_factory=lambda: [0.1, 1.0])
    w0_zero: bool = False
    projection: ProjectionConfig = dc.field(default_factory=ProjectionConfig)
    min_sigma_J: float = 1e-2
    #: sizes of the fuzzy network's input groups over the task coordinates, in order (each of the
    #: five signals of chi gets one product grid per group); empty: one group of all m coordinates,
    #: the paper's (13). E.g. [3, 3] on a pose task: a position and an orientation group.
    input_groups: List[int] = dc.field(default_factory=list)
    #: singularity-robust inverse (outside the proof, docs/pose.md): for sigma_min(J) < dls_epsilon the
    #: laws use damped least squares with lambda^2 = dls_lambda_max^2 (1 - (sigma / dls_epsilon)^2) and the
    #: guard min_sigma_J no longer stops the run; 0 = off (the guard stops it)
    dls_epsilon: float = 0.0
    dls_lambda_max: float = 0.0


# ---------------------------------------------------------------- subtask (Appendix A)
#: names of the subtask objectives psi(q) of (61) (systems/control/subtasks.py)
OBJECTIVES = ("joint_limits", "manipulability", "posture")


@dc.dataclass
class SubtaskConfig:
    """Subtask controller of eqs. (60)-(61).

    Attributes:
        k_s: gain of (60), ``>= 0``; ``0`` switches the subtask off (``g = 0``).
        c_s: constant of (61), ``> 0`` (the ``c`` of ``y_s = exp(-c psi)``).
        objective: name of ``psi``: one of :data:`OBJECTIVES`.
        posture: the ``posture`` objective's joint positions ``q_p`` [rad] (one per driven
            joint; a URDF arm's scenario leaves it empty: its ``q0``); unused by the others.
    """

    k_s: float = 0.0
    c_s: float = 1.0
    objective: str = "joint_limits"
    posture: List[float] = dc.field(default_factory=list)


# ---------------------------------------------------------------- kinematic adaptation (Section V)
@dc.dataclass
class KinematicAdaptationConfig:
    """Kinematic adaptation of Section V (the options of the uncertain law, :class:`Uncertain`).

    Attributes:
        Gamma_J: diagonal of ``Gamma_J`` (``s x s``, one entry per link), eq. (43)
            [1/s per (m^2/s) of ``W_J^T e``]. Every entry must be > 0 (positive definite, as
            (45) needs ``Gamma_J^{-1}``), or *all* entries exactly 0: the documented switch-off
            that freezes ``Phi_hat_J`` at ``l_hat0`` (negative control / fixed-estimate
            baseline). Negative or partly-zero diagonals are rejected.
        l_hat0: initial link-length estimates ``Phi_hat_J(0)`` [m], shape ``(s,)``; must lie
            in the projection's inner set ``[l_min + layer, l_max - layer]``.
        l_min, l_max: the projection's outer set for every link length [m]
            (``0 < l_min < l_max``). The paper's arm has links of 0.30 and 0.25 m and starts
            from 0.5 m; ``[0.1, 1.0]`` m is the a-priori knowledge "every link is between
            10 cm and 1 m", fixed before any run.
        layer: boundary-layer width of the smooth projection [m].
        min_sigma_J_hat: enforced lower bound on ``sigma_min(J_hat)`` [m/rad]; below it
            the run stops with ``SingularConfigurationError``.
    """

    Gamma_J: List[float] = dc.field(default_factory=lambda: [1.0, 1.0])
    l_hat0: List[float] = dc.field(default_factory=lambda: [0.5, 0.5])
    l_min: float = 0.1
    l_max: float = 1.0
    layer: float = 0.02
    min_sigma_J_hat: float = 0.01


# ---------------------------------------------------------------- the law: a tagged union in YAML
@dc.dataclass
class Known:
    """The known-Jacobian law of Sections III-IV (``law: !Known {}``); no options.

    Needs a square Jacobian (``n = m``)."""

    #: the law's name for :func:`safl.systems.control.factory.make_task_space_controller` (not a YAML field)
    name: typing.ClassVar[str] = "known"
    #: what the robot must satisfy, for messages
    needs: typing.ClassVar[str] = "a square Jacobian (n = m)"

    @staticmethod
    def fits(num_joints: int, num_task: int) -> bool:
        """Whether a robot with ``num_joints`` driven joints and ``num_task`` task coordinates suits the law."""
        return num_joints == num_task

    def validate(self, num_joints: int, num_task: int, prefix: str = "law.") -> None:
        """Checks the law's options (none here); raises :class:`ConfigError` naming the field."""

    def controller_options(self) -> dict:
        """The :class:`~safl.systems.control.factory.ControllerOptions` fields the law's builder reads."""
        return {}


@dc.dataclass
class Redundant:
    """The redundant known-Jacobian law of Appendix A, (54)-(62), with its subtask
    (``law: !Redundant {subtask: {k_s: 10.0, c_s: 1.0, objective: joint_limits}}``).

    Needs more driven joints than task coordinates (``n > m``)."""

    name: typing.ClassVar[str] = "redundant"
    needs: typing.ClassVar[str] = "more driven joints than task coordinates (n > m)"
    subtask: SubtaskConfig = dc.field(default_factory=SubtaskConfig)

    @staticmethod
    def fits(num_joints: int, num_task: int) -> bool:
        """Whether a robot with ``num_joints`` driven joints and ``num_task`` task coordinates suits the law."""
        return num_joints > num_task

    def validate(self, num_joints: int, num_task: int, prefix: str = "law.") -> None:
        """Checks ``subtask`` (:func:`validate_subtask_config`); raises :class:`ConfigError` naming the field."""
        validate_subtask_config(self.subtask, prefix=prefix + "subtask.")

    def controller_options(self) -> dict:
        """The :class:`~safl.systems.control.factory.ControllerOptions` fields the law's builder reads."""
        return {"subtask": self.subtask}


@dc.dataclass
class Uncertain:
    """The uncertain-Jacobian law of Section V, (37), (42), (43), with its kinematic
    adaptation (``law: !Uncertain {kinematic_adaptation: {Gamma_J: [1.0, 1.0], ...}}``).

    Needs a square Jacobian (``n = m``); ``kinematic_adaptation`` has one entry per link."""

    name: typing.ClassVar[str] = "uncertain"
    needs: typing.ClassVar[str] = "a square Jacobian (n = m)"
    kinematic_adaptation: KinematicAdaptationConfig = dc.field(default_factory=KinematicAdaptationConfig)

    @staticmethod
    def fits(num_joints: int, num_task: int) -> bool:
        """Whether a robot with ``num_joints`` driven joints and ``num_task`` task coordinates suits the law."""
        return num_joints == num_task

    def validate(self, num_joints: int, num_task: int, prefix: str = "law.") -> None:
        """Checks ``kinematic_adaptation`` for ``num_joints`` links (:func:`validate_kinematic_adaptation`);
        raises :class:`ConfigError` naming the field."""
        validate_kinematic_adaptation(self.kinematic_adaptation, num_joints, prefix=prefix + "kinematic_adaptation.")

    def controller_options(self) -> dict:
        """The :class:`~safl.systems.control.factory.ControllerOptions` fields the law's builder reads."""
        return {"kinematic_adaptation": self.kinematic_adaptation}


#: A scenario's ``law``: one of the law configurations (YAML: ``!Known``, ``!Redundant``,
#: ``!Uncertain``, the class names). Only the chosen law's block is in a scenario.
LawConfig = typing.Union[Known, Redundant, Uncertain]
#: law name (``make_task_space_controller(law=...)``, metrics, messages) -> its configuration class
LAW_CONFIGS: dict = {cls.name: cls for cls in typing.get_args(LawConfig)}


def validate_gains(config: AflConfig, num_joints: int, num_task: int, prefix: str = "gains.") -> None:
    """Checks the PD part of ``config`` (``K_r``, ``alpha``, ``min_sigma_J``) for a robot with
    ``num_joints`` driven joints and ``num_task`` task coordinates; raises :class:`ConfigError`
    naming the field (``prefix`` + name) and its valid range."""
    g, n, m, p = config, num_joints, num_task, prefix
    if isinstance(g.K_r, (list, tuple)) and n > 1 and len(g.K_r) == n * n:  # a full symmetric matrix, row by row
        check_vector(p + "K_r", g.K_r, n * n, note="entries of a symmetric matrix, row by row")
        problem = gain_problem(g.K_r, n)
        if problem:
            _fail(p + "K_r", f"{problem} (a {n}x{n} symmetric positive definite matrix, row by row)")
    else:
        check_vector(
            p + "K_r", g.K_r, (n, n * n) if n > 1 else n, 0.0, None, lo_open=True,
            note=f"entries (the diagonal, one per driven joint, > 0; or {n * n}: a symmetric matrix, row by row)"
            if n > 1 else "diagonal entries, one per driven joint",
        )  # fmt: skip
    check_vector(p + "alpha", g.alpha, m, 0.0, None, lo_open=True, note="diagonal entries, one per task coordinate")
    check_real(
        p + "min_sigma_J", g.min_sigma_J, 0.0, 1.0, lo_open=True, unit="m/rad", note="singularity guard on sigma_min(J)"
    )


def validate_afl_config(config: AflConfig, num_joints: int, num_task: int, prefix: str = "gains.") -> None:
    """Checks every field of ``config`` (:func:`validate_gains`, the adaptation gains and
    leakages, the rules, the input scaling, the projection and the initial-estimate ranges);
    raises :class:`ConfigError` naming the field (``prefix`` + name) and its valid range."""
    if not isinstance(config, AflConfig):
        raise TypeError(f"config: expected AflConfig, got {type(config).__name__}")
    validate_gains(config, num_joints, num_task, prefix)
    g, m, p = config, num_task, prefix
    for name in ("Gamma_w", "Gamma_delta", "Gamma_p", "k_w", "k_delta", "k_p"):
        check_real(p + name, getattr(g, name), 0.0, None, note="0 switches the term off")
    rules = g.rules_per_input
    if not isinstance(rules, (list, tuple)) or len(rules) != m:
        _fail(p + "rules_per_input", f"expected {m} integers >= 2 (one per task coordinate), got {_fmt(rules)}")
    for i, k in enumerate(rules):
        check_int(f"{p}rules_per_input[{i}]", k, 2, 10**6, note="membership functions per input")
    if len(g.input_scaling):
        check_vector(
            p + "input_scaling",
            g.input_scaling,
            5,
            0.0,
            None,
            lo_open=True,
            note="factors for [x, xdot, x_d, xdot_d, xddot_d] (or [] for none)",
        )
    pc = g.projection
    for name in ("w_max", "w_layer", "p_max", "p_layer", "delta_min", "delta_max", "delta_layer"):
        check_real(f"{p}projection.{name}", getattr(pc, name), 0.0, None, lo_open=True)
    if not pc.w_max > pc.w_layer:
        _fail(p + "projection.w_layer", f"must be < w_max = {pc.w_max:g}, got {pc.w_layer:g}")
    if not pc.p_max > pc.p_layer:
        _fail(p + "projection.p_layer", f"must be < p_max = {pc.p_max:g}, got {pc.p_layer:g}")
    if not pc.delta_max - pc.delta_min > 2 * pc.delta_layer:
        _fail(
            f"{p}projection.delta_min, {p}projection.delta_max, {p}projection.delta_layer",
            f"need delta_max - delta_min > 2 * delta_layer (a non-empty inner set), got "
            f"[{pc.delta_min:g}, {pc.delta_max:g}] with layer {pc.delta_layer:g}",
        )
    _interval(p + "w0_range", g.w0_range, -pc.w_max + pc.w_layer, pc.w_max - pc.w_layer)
    _interval(p + "p0_range", g.p0_range, -pc.p_max + pc.p_layer, pc.p_max - pc.p_layer)
    _interval(p + "delta0_range", g.delta0_range, pc.delta_min + pc.delta_layer, pc.delta_max - pc.delta_layer)
    _check_bool(p + "w0_zero", g.w0_zero)
    groups = g.input_groups
    if len(groups):
        for i, k in enumerate(groups):
            check_int(f"{p}input_groups[{i}]", k, 1, m, note="task coordinates in the group")
        if sum(int(k) for k in groups) != m:
            _fail(
                p + "input_groups",
                f"sizes must add up to the {m} task coordinates (or []: one group, the paper's), got "
                f"{_fmt(list(groups))}",
            )
    eps = check_real(p + "dls_epsilon", g.dls_epsilon, 0.0, 10.0, unit="", note="0 = off (the guard stops the run)")
    lam = check_real(p + "dls_lambda_max", g.dls_lambda_max, 0.0, 10.0, unit="")
    if eps > 0 and not lam > 0:
        _fail(p + "dls_lambda_max", f"must be > 0 when dls_epsilon = {eps:g} > 0 (the damping), got {lam:g}")


def validate_subtask_config(c: SubtaskConfig, prefix: str = "subtask.") -> None:
    """Checks ``c`` (``k_s``, ``c_s`` of (60)-(61), the objective's name); raises
    :class:`ConfigError` naming the field (``prefix`` + name) and its valid range."""
    if not isinstance(c, SubtaskConfig):
        raise TypeError(f"{prefix.rstrip('.')}: expected SubtaskConfig, got {type(c).__name__}")
    check_real(prefix + "k_s", c.k_s, 0.0, None, note="0 switches the subtask off")
    check_real(prefix + "c_s", c.c_s, 0.0, None, lo_open=True, note="y_s = exp(-c_s psi)")
    check_choice(prefix + "objective", c.objective, OBJECTIVES)
    if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in c.posture):
        _fail(prefix + "posture", f"expected finite joint positions [rad], got {list(c.posture)}")
    if c.objective != "posture" and len(c.posture):
        _fail(
            prefix + "posture",
            f"used only by the posture objective (objective is {c.objective!r}): leave it empty, got {list(c.posture)}",
        )
    if c.objective == "posture" and not len(c.posture):
        _fail(
            prefix + "posture",
            "the posture objective needs its joint positions q_p [rad], one per driven joint "
            "(a URDF arm's scenario leaves it empty: its q0)",
        )


def validate_kinematic_adaptation(
    c: KinematicAdaptationConfig, num_links: int, prefix: str = "kinematic_adaptation."
) -> None:
    """Checks ``c`` for a chain of ``num_links`` kinematic parameters; raises
    :class:`ConfigError` naming the field (``prefix`` + name) and its valid range."""
    if not isinstance(c, KinematicAdaptationConfig):
        raise TypeError(f"{prefix.rstrip('.')}: expected KinematicAdaptationConfig, got {type(c).__name__}")
    n = num_links
    p = prefix
    G = check_vector(p + "Gamma_J", c.Gamma_J, n, 0.0, None, note="diagonal entries, one per link")
    if not (all(x > 0 for x in G) or all(x == 0 for x in G)):
        _fail(
            p + "Gamma_J",
            f"every entry must be > 0 (positive definite), or all exactly 0 (adaptation off), "
            f"got {_fmt(list(c.Gamma_J))}",
        )
    lmin = check_real(p + "l_min", c.l_min, 0.0, 10.0, lo_open=True, unit="m")
    lmax = check_real(p + "l_max", c.l_max, 0.0, 10.0, lo_open=True, unit="m")
    layer = check_real(p + "layer", c.layer, 0.0, None, lo_open=True, unit="m")
    check_real(p + "min_sigma_J_hat", c.min_sigma_J_hat, 0.0, 1.0, lo_open=True, unit="m/rad")
    if not lmax - lmin > 2 * layer:
        _fail(
            f"{p}l_min, {p}l_max, {p}layer",
            f"need l_max - l_min > 2 * layer (a non-empty inner set), got [{lmin:g}, {lmax:g}] with layer {layer:g}",
        )
    if len(c.l_hat0) != len(G):
        _fail(f"{p}Gamma_J, {p}l_hat0", f"need one entry per link in both, got {len(G)} and {len(c.l_hat0)}")
    check_vector(
        p + "l_hat0",
        c.l_hat0,
        n,
        lmin + layer,
        lmax - layer,
        unit="m",
        note="initial link lengths inside [l_min + layer, l_max - layer]",
    )
