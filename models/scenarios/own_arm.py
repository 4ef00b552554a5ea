"""A scenario's robot given by its URDF: ``robot: {urdf: ..., end_effector_frame: ...}``.

:func:`resolve_robot` turns such a robot block into an entry of the robot registry
(:mod:`safl.models.robots.registry`) built by :func:`safl.models.robots.urdf.load_arm`, and fills in
what the scenario left out, from the loaded plant, so that the frozen scenario of the run
says every number it used:

- ``robot.variant``: ``urdf:<file stem>:<end-effector frame>`` (the registry name);
- ``robot.q0``: given, else the SRDF's first named state or the middle of the joint limits
  with ``sigma_min(J) >= 10 min_sigma_J`` (:func:`safl.models.robots.urdf.choose_q0`);
  ``robot.v0``: rest;
- ``robot.reflected_inertia``: the reflected rotor inertia per joint, 0 (as shipped)
  unless given (one value for every joint, or one per joint) [kg m^2];
- ``robot.task_axes``: ``[0, 1, 2]`` (the 3-D position) unless given; ``robot.p_EP``: the
  frame's origin unless given;
- ``gains.K_r``, ``gains.alpha``: the rule of :mod:`safl.models.robots.gain_rules` (``M(q0)``
  of the loaded plant, its joint damping, the controller's period);
  ``gains.rules_per_input``: 3 per task coordinate; ``gains.Gamma_w``, ``Gamma_p``,
  ``Gamma_delta``: the rule's adaptation rates (the paper's scaled with the arm's gains);
- ``law``: ``known`` for ``n = m``, ``redundant`` for ``n > m`` with the posture subtask about
  ``q0`` (``subtask.posture``: ``q0``; ``subtask.k_s``: the null-space stiffness ``alpha``);
- ``trajectory.center``: the hand's position at ``q0`` (rounded to 1 um).

Which of these the scenario "left out" is decided by the YAML file that names the URDF
(:func:`prepare_raw_robot_block`): a key absent from that file is derived, a key present is
kept (and validated). A Python user who builds a :class:`~safl.models.scenarios.schema.Scenario`
sets the fields to empty lists for the same effect.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

#: the prefix of the registry names of URDF robots
URDF_PREFIX = "urdf:"
#: rules per task coordinate when the scenario leaves ``gains.rules_per_input`` empty
DEFAULT_RULES = 3
#: the value of a scalar field that :func:`resolve_robot` derives (``gains.Gamma_w``,
#: ``gains.projection.w_max`` / ``w_layer``), set by :func:`prepare_raw_robot_block` when the file leaves it out
DERIVED = -1.0
#: plant step and controller period of a URDF arm whose file gives neither [s] (the 1 kHz loop)
DEFAULT_PERIOD_S = 0.001
#: the path of a URDF arm whose file has no trajectory kind: a circle in the world's y-z plane
#: about the hand at q0 (radius 0: :func:`circle_radius` of the reach)
DEFAULT_CIRCLE = {
    "kind": "circle",
    "axis_u": [0.0, 1.0, 0.0],
    "axis_v": [0.0, 0.0, 1.0],
    "rate": 0.5,
    "smooth_start_s": 1.0,
}
#: the redundant law's subtask of a URDF arm with n > m whose file names no law: the posture
#: objective about q0 (``posture`` empty: q0; ``k_s`` DERIVED: :func:`posture_stiffness` of
#: alpha, docs/own-arm.md)
DEFAULT_SUBTASK = {"k_s": DERIVED, "c_s": 0.05, "objective": "posture"}


def circle_radius(reach: float) -> float:
    """The default circle's radius: ``max(5 cm, 10 % of the reach)`` [m], rounded to 1 mm."""
    return float(round(max(0.05, 0.1 * reach), 3))


def variant_name(urdf: str, end_effector_frame: str) -> str:
    """The registry name of a URDF robot: ``urdf:<file stem>:<frame>``."""
    return f"{URDF_PREFIX}{Path(str(urdf)).stem}:{end_effector_frame}"


def prepare_raw_robot_block(data: dict, label: str) -> dict:
    """The raw YAML mapping ``data`` of one file, with the fields its URDF robot block leaves
    out set to empty (to be derived by :func:`resolve_robot`). ``data`` itself when the
    file names no URDF.

    Raises:
        ConfigError: the block gives both ``variant`` and ``urdf``.
    """
    from safl.systems.checks import ConfigError

    robot = data.get("robot")
    if not isinstance(robot, dict) or not robot.get("urdf"):
        return data
    if "variant" in robot:  # a frozen scenario (the run's own dump) names the variant its URDF resolves to
        if robot["variant"] == variant_name(robot["urdf"], robot.get("end_effector_frame", "")):
            return data
        raise ConfigError(
            f"robot: give either variant (a registered robot) or urdf (your arm's file), not both ({label})"
        )
    robot = {**robot, "variant": ""}
    for key in ("q0", "v0", "reflected_inertia"):
        robot.setdefault(key, [])
    robot.setdefault("time_step", DEFAULT_PERIOD_S)  # the 1 kHz discrete loop unless the file says otherwise
    gains = dict(data.get("gains") or {})
    for key in ("K_r", "alpha", "rules_per_input"):
        gains.setdefault(key, [])
    gains.setdefault("Gamma_w", DERIVED)
    gains.setdefault("Gamma_p", DERIVED)
    gains.setdefault("Gamma_delta", DERIVED)
    gains.setdefault("w0_zero", True)  # the network starts unlearned: the hold of the gain rule
    if "projection" not in gains:
        gains["projection"] = {"w_max": DERIVED, "w_layer": DERIVED}
    out = {**data, "robot": robot, "gains": gains}
    sim = dict(data.get("sim_to_real") or {})
    sim.setdefault("period_s", DEFAULT_PERIOD_S)
    out["sim_to_real"] = sim
    trajectory = data.get("trajectory")
    if not isinstance(trajectory, dict):  # no block: the circle at the hand, sized to the reach
        trajectory = {} if trajectory is None else trajectory
    if isinstance(trajectory, dict):
        trajectory = dict(trajectory)
        if "kind" not in trajectory:
            trajectory.update({k: v for k, v in DEFAULT_CIRCLE.items() if k not in trajectory})
        trajectory.setdefault("center", [])
        if trajectory.get("kind") == "circle":
            trajectory.setdefault("radius", 0.0)  # 0: derived from the reach
            if robot.get("task", "position") == "position" and len(robot.get("task_axes") or [0, 1, 2]) == 3:
                trajectory.setdefault("axis_u", DEFAULT_CIRCLE["axis_u"])
                trajectory.setdefault("axis_v", DEFAULT_CIRCLE["axis_v"])
        out["trajectory"] = trajectory
    if "law" not in data and robot.get("task", "position") == "position":
        n = _count_driven(robot, label)
        m = len(robot.get("task_axes") or [0, 1, 2])
        out["law"] = {"_tag": "!Known"} if n == m else {"_tag": "!Redundant", "subtask": dict(DEFAULT_SUBTASK)}
    return out


def _count_driven(robot: dict, label: str) -> int:
    """The number of driven joints of the raw robot block's URDF (from the file's tree)."""
    from safl.models.robots.urdf import driven_joints, resolve_urdf

    path = resolve_urdf(robot["urdf"])
    frame = robot.get("end_effector_frame") or ""
    if not frame:
        from safl.systems.checks import ConfigError

        raise ConfigError("robot.end_effector_frame: the link of your URDF that carries the task point is needed")
    return len(driven_joints(path, frame))


def _inertia(r, n: int) -> np.ndarray:
    from safl.systems.checks import ConfigError

    values = np.asarray(r.reflected_inertia, dtype=float)
    if values.size == 0:
        return np.zeros(n)
    if values.size == 1:
        values = np.full(n, float(values[0]))
    if values.shape != (n,) or not np.all(np.isfinite(values) & (values >= 0)):
        raise ConfigError(
            f"robot.reflected_inertia: expected none (0, as shipped), one value or {n} values >= 0 kg m^2 "
            f"(one per driven joint), got {list(r.reflected_inertia)}"
        )
    return values


def posture_stiffness(alpha) -> float:
    """The posture subtask's null-space stiffness ``kappa`` [1/s]: the task's ``alpha``
    (their mean): the self-motion gets the position gain the task has, so the hold before
    learning (:mod:`safl.models.robots.gain_rules`) bounds the null-space sag as it bounds the
    task's (docs/own-arm.md)."""
    return float(np.mean(np.asarray(alpha, dtype=float)))


def _resolve_subtask(scenario, q0, n: int) -> None:
    """A redundant law's ``posture`` subtask: ``posture`` empty -> ``q0``; ``k_s`` DERIVED ->
    :func:`~safl.systems.control.subtasks.posture_gain` of :func:`posture_stiffness`."""
    sub = getattr(scenario.law, "subtask", None)
    if sub is None:
        return
    if sub.objective == "posture" and not len(sub.posture):
        sub.posture = [float(v) for v in q0]
    if sub.k_s == DERIVED:
        from safl.systems.control.subtasks import posture_gain

        sub.k_s = float(round(posture_gain(posture_stiffness(scenario.gains.alpha), n, sub.c_s), 6))


def resolve_robot(scenario) -> None:
    """Registers the scenario's URDF robot and fills in its derived fields, in place (module
    docstring). A scenario without ``robot.urdf`` is left as it is; resolving twice gives the
    same scenario.

    Raises:
        ConfigError: one line naming the field: the file, the frame, the chain, ``q0``,
            ``reflected_inertia``, ``p_EP``.
    """
    r = scenario.robot
    if not r.urdf:
        return
    from pydrake.multibody.plant import MultibodyPlant
    from safl.models.robots.gain_rules import adaptation_gain, derive_gains, membership_rates, revolute_mask
    from safl.models.robots.model import RobotSpec
    from safl.models.robots.registry import register_robot
    from safl.models.robots.urdf import arm_reach, check_given_q0, choose_q0, load_arm, q0_candidates, resolve_urdf
    from safl.systems.checks import ConfigError

    resolve_urdf(r.urdf)  # the file first: its field is named before the frame's
    if not r.end_effector_frame:
        raise ConfigError("robot.end_effector_frame: the link of your URDF that carries the task point is needed")
    p_EP = np.asarray(r.p_EP, dtype=float) if len(r.p_EP) else np.zeros(3)
    if p_EP.shape != (3,) or not np.all(np.isfinite(p_EP)):
        raise ConfigError(f"robot.p_EP: expected 3 finite coordinates [m] (or none: the frame's origin), got {r.p_EP}")
    axes = [int(a) for a in r.task_axes] if len(r.task_axes) else [0, 1, 2]
    if not axes or len(set(axes)) != len(axes) or not set(axes) <= {0, 1, 2}:
        raise ConfigError(
            f"robot.task_axes: expected distinct world axes among 0, 1, 2 (or none: all three), got {axes}"
        )
    name = variant_name(r.urdf, r.end_effector_frame)
    plant = MultibodyPlant(0.0)
    arm = load_arm(plant, r.urdf, r.end_effector_frame, p_EP=p_EP, task_axes=axes, variant=name)
    n = arm.num_joints
    rho = _inertia(r, n)
    for joint, value in zip(arm.joints, rho):  # the rotor inertia the run uses (gear ratio 1: reflected)
        plant.GetJointActuatorByName(f"{joint.name()}_actuator", arm.model_instance).set_default_rotor_inertia(
            float(value)
        )
    arm.rotor_inertia = rho
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    reach = arm_reach(plant, arm, ctx)
    tr = scenario.trajectory
    if tr.kind == "circle" and tr.radius == 0.0:
        tr.radius = circle_radius(reach)
    if len(r.q0):
        choice = check_given_q0(plant, arm, r.q0)
    else:
        radius = tr.radius if tr.kind == "circle" and len(axes) == 3 else 0.0
        choice = choose_q0(plant, arm, q0_candidates(r.urdf, arm), scenario.gains.min_sigma_J, radius=radius)
    q0 = choice.q0
    build = functools.partial(
        load_arm,
        urdf=r.urdf,
        end_effector_frame=r.end_effector_frame,
        p_EP=tuple(p_EP),
        task_axes=tuple(axes),
        rotor_inertia=tuple(rho),
        variant=name,
    )
    spec = RobotSpec(
        name=name, build=build, q0=tuple(float(v) for v in q0), task_axes=tuple(axes), description=f"{r.urdf}"
    )
    register_robot(spec, replace=True)
    r.task_axes = list(axes)
    r.variant = name
    r.q0 = [float(v) for v in q0]
    r.v0 = list(r.v0) if len(r.v0) else [0.0] * n
    r.reflected_inertia = [float(v) for v in rho]
    r.p_EP = [float(v) for v in p_EP]
    g = scenario.gains
    derived = None  # the rule's gains, derived once when a field asks for them
    if not len(g.K_r) or not len(g.alpha):
        derived = derive_gains(plant, arm, q0, period_s=scenario.sim_to_real.period_s)
        g.K_r = list(g.K_r) if len(g.K_r) else derived["K_r"]
        g.alpha = list(g.alpha) if len(g.alpha) else derived["alpha"]
    revolute = revolute_mask(arm)
    if g.Gamma_w == DERIVED:
        g.Gamma_w = adaptation_gain(g.K_r, revolute=revolute)
    if g.Gamma_p == DERIVED or g.Gamma_delta == DERIVED:
        rate_p, rate_delta = membership_rates(g.K_r, revolute=revolute)
        g.Gamma_p = rate_p if g.Gamma_p == DERIVED else g.Gamma_p
        g.Gamma_delta = rate_delta if g.Gamma_delta == DERIVED else g.Gamma_delta
    _resolve_subtask(scenario, q0, n)
    if g.projection.w_max == DERIVED:
        if derived is None:
            derived = derive_gains(plant, arm, q0, period_s=scenario.sim_to_real.period_s)
        g.projection.w_max = derived["w_max"]
        g.projection.w_layer = float(round(derived["w_max"] / 20.0, 6))
    if not len(g.rules_per_input):
        g.rules_per_input = [DEFAULT_RULES] * len(arm.task_axes)
    if not len(tr.center):  # the path about the hand's position at q0
        from safl.models.assembly.controller_side import initial_task_position

        tr.center = [float(round(c, 6)) for c in initial_task_position(plant, arm, q0)]
