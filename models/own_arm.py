"""A scenario's robot given by its URDF: ``robot: {urdf: ..., end_effector_frame: ...}``.

:func:`resolve_robot` turns such a robot block into an entry of the robot registry
(:mod:`safl.models.robot`) built by :func:`safl.models.urdf_arm.load_arm`, and fills in
what the scenario left out, from the loaded plant, so that the frozen scenario of the run
says every number it used:

- ``robot.variant``: ``urdf:<file stem>:<end-effector frame>`` (the registry name);
- ``robot.q0``: given, else the SRDF's first named state or the middle of the joint limits
  with ``sigma_min(J) >= 10 min_sigma_J`` (:func:`safl.models.urdf_arm.choose_q0`);
  ``robot.v0``: rest;
- ``robot.reflected_inertia``: the reflected rotor inertia per joint, 0 (as shipped)
  unless given (one value for every joint, or one per joint) [kg m^2];
- ``robot.task_axes``: ``[0, 1, 2]`` (the 3-D position) unless given; ``robot.p_EP``: the
  frame's origin unless given;
- ``gains.K_r``, ``gains.alpha``: the rule of :mod:`safl.models.gain_rules` (``M(q0)``
  of the loaded plant, its joint damping, the controller's period);
  ``gains.rules_per_input``: 3 per task coordinate;
- ``trajectory.center``: the hand's position at ``q0`` (rounded to 1 um).

Which of these the scenario "left out" is decided by the YAML file that names the URDF
(:func:`prepare_raw_robot_block`): a key absent from that file is derived, a key present is
kept (and validated). A Python user who builds a :class:`~safl.systems.config.Scenario`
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
    from safl.models.validation import ConfigError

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
    gains = dict(data.get("gains") or {})
    for key in ("K_r", "alpha", "rules_per_input"):
        gains.setdefault(key, [])
    out = {**data, "robot": robot, "gains": gains}
    trajectory = data.get("trajectory")
    if isinstance(trajectory, dict) and "center" not in trajectory:
        out["trajectory"] = {**trajectory, "center": []}
    return out


def _inertia(r, n: int) -> np.ndarray:
    from safl.models.validation import ConfigError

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
    from safl.models.gain_rules import derive_gains
    from safl.models.robot import RobotSpec, register_robot
    from safl.models.urdf_arm import RobotConfigError, choose_q0, load_arm, q0_candidates, resolve_urdf
    from safl.models.validation import ConfigError

    try:
        resolve_urdf(r.urdf)  # the file first: its field is named before the frame's
    except RobotConfigError as err:
        raise ConfigError(str(err)) from None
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
    try:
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
        if len(r.q0):
            if len(r.q0) != n:
                raise ConfigError(f"robot.q0: expected {n} entries (one per driven joint of {name}), got {len(r.q0)}")
            q0, _ = choose_q0(plant, arm, [(np.asarray(r.q0, dtype=float), "robot.q0")], scenario.gains.min_sigma_J)
        else:
            q0, _ = choose_q0(plant, arm, q0_candidates(r.urdf, arm), scenario.gains.min_sigma_J)
    except RobotConfigError as err:
        raise ConfigError(str(err)) from None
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
    if not len(g.K_r) or not len(g.alpha):
        derived = derive_gains(plant, arm, q0, period_s=scenario.sim_to_real.period_s)
        g.K_r = list(g.K_r) if len(g.K_r) else derived["K_r"]
        g.alpha = list(g.alpha) if len(g.alpha) else derived["alpha"]
    if not len(g.rules_per_input):
        g.rules_per_input = [DEFAULT_RULES] * len(arm.task_axes)
    tr = scenario.trajectory
    if not len(tr.center):  # the path about the hand's position at q0
        from safl.analysis.simulation import initial_task_position

        tr.center = [float(round(c, 6)) for c in initial_task_position(plant, arm, q0)]
