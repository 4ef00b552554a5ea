"""Every typed configuration of safl, and the scenario that holds them.

This is a leaf module: it imports nothing of safl (only numpy and pydrake's
``SimulatorConfig``), so every other module may import it without cycles. Each dataclass
is read from YAML by ``pydrake.common.yaml.yaml_load_typed`` as part of a
:class:`Scenario` (an unknown or misspelt key is an error); its ``validate_*`` function
raises ``ValueError`` naming the field and its valid range, before any system is built.

Defaults are the paper's Section VI values (known-Jacobian experiment, 2 task
coordinates, the 2-DOF arm of Fig. 1 with joint 1 welded).

NOTE: no ``from __future__ import annotations`` here: ``yaml_load_typed`` reads the field
types of these dataclasses at run time.
"""

import dataclasses as dc
import math
import typing
from typing import List

import numpy as np
from pydrake.systems.analysis import SimulatorConfig
from safl.systems.robot_interface_config import RobotInterfaceConfig

#: Table I: gear ratio of the paper's Maxon drives (also the model files' ``drake:gear_ratio``).
GEAR_RATIO = 100.0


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
    joint, ``alpha``: one per task coordinate); adaptation gains are scalars times the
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
#: names of the subtask objectives psi(q) of (61) (systems/subtasks.py)
OBJECTIVES = ("joint_limits", "manipulability")


@dc.dataclass
class SubtaskConfig:
    """Subtask controller of eqs. (60)-(61).

    Attributes:
        k_s: gain of (60), ``>= 0``; ``0`` switches the subtask off (``g = 0``).
        c_s: constant of (61), ``> 0`` (the ``c`` of ``y_s = exp(-c psi)``).
        objective: name of ``psi``: one of :data:`OBJECTIVES`.
    """

    k_s: float = 0.0
    c_s: float = 1.0
    objective: str = "joint_limits"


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

    #: the law's name for :func:`safl.systems.factory.make_task_space_controller` (not a YAML field)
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
        """The :class:`~safl.systems.factory.ControllerOptions` fields the law's builder reads."""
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
        """The :class:`~safl.systems.factory.ControllerOptions` fields the law's builder reads."""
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
        """The :class:`~safl.systems.factory.ControllerOptions` fields the law's builder reads."""
        return {"kinematic_adaptation": self.kinematic_adaptation}


#: A scenario's ``law``: one of the law configurations (YAML: ``!Known``, ``!Redundant``,
#: ``!Uncertain``, the class names). Only the chosen law's block is in a scenario.
LawConfig = typing.Union[Known, Redundant, Uncertain]
#: law name (``make_task_space_controller(law=...)``, metrics, messages) -> its configuration class
LAW_CONFIGS: dict = {cls.name: cls for cls in typing.get_args(LawConfig)}


# ---------------------------------------------------------------- sim-to-real (Section VI hardware)
#: Table I: nominal torque of the Maxon motors [N m].
MOTOR_NOMINAL_TORQUE_NM = 78.2e-3

#: External task-space sensor defaults (module docstring): rate [Hz], noise std on x [m]
#: and on xdot [m/s].
TASK_SENSOR_RATE_HZ = 100.0
#: default noise std of the task-space sensor on x [m]
TASK_SENSOR_NOISE_X_M = 1e-4
#: default noise std of the task-space sensor on xdot [m/s]
TASK_SENSOR_NOISE_XDOT_MPS = 1e-3


@dc.dataclass
class SimToRealConfig:
    """Sampling, sensor and actuator effects (all off by default: the ideal simulation).

    Attributes:
        period_s: controller sampling period [s]; 0 = the continuous controller. The
            paper's rate is 1e-3.
        delay_samples: 0 or 1 (one-sample computation delay; needs ``period_s > 0``).
        adaptation_scheme: ``euler`` or ``rk4`` (see :mod:`safl.systems.sampled`).
        encoder: quantize joint positions to ``encoder_bits`` per revolution.
        encoder_bits: encoder resolution [bits / rev], 1..32 (AS5045: 12).
        velocity_estimator: replace the measured velocity by the filtered backward
            difference of the (quantized) positions (needs ``period_s > 0``).
        velocity_cutoff_hz: low-pass cut-off ``f_c`` of the velocity estimator [Hz],
            ``0 < f_c``; must stay below the Nyquist rate ``1 / (2 T)``.
        torque_saturation: clip the joint torques at ``motor_nominal_torque_Nm * gear_ratio``.
        motor_nominal_torque_Nm, gear_ratio: Table I (78.2e-3 N m, 100 -> 7.82 N m).
        task_sensor: feed the controller ``x`` and ``xdot`` from the external
            :class:`~safl.systems.sensors.TaskSpaceSensor` instead of its own forward kinematics (meant for the
            uncertain-Jacobian law; with the known law it replaces ``x``, ``xdot`` too).
        task_sensor_rate_hz: sensor sampling rate [Hz], > 0 (zero-order hold).
        task_sensor_noise_x_m: std of the Gaussian noise on ``x`` [m], >= 0.
        task_sensor_noise_xdot_mps: std of the Gaussian noise on ``xdot`` [m/s], >= 0.
        task_sensor_bias_m: constant calibration offset added to ``x`` [m]: empty (none)
            or one entry per task coordinate.
        task_sensor_seed: extra seed word of the noise (the stream is seeded by
            ``(scenario seed, task_sensor_seed)``), >= 0.
        task_sensor_continuous: ideal continuous read-out (no sampling; both noise stds
            must be 0).
    """

    period_s: float = 0.0
    delay_samples: int = 0
    adaptation_scheme: str = "euler"
    encoder: bool = False
    encoder_bits: int = 12
    velocity_estimator: bool = False
    velocity_cutoff_hz: float = 50.0
    torque_saturation: bool = False
    motor_nominal_torque_Nm: float = MOTOR_NOMINAL_TORQUE_NM
    gear_ratio: float = GEAR_RATIO
    task_sensor: bool = False
    task_sensor_rate_hz: float = TASK_SENSOR_RATE_HZ
    task_sensor_noise_x_m: float = TASK_SENSOR_NOISE_X_M
    task_sensor_noise_xdot_mps: float = TASK_SENSOR_NOISE_XDOT_MPS
    task_sensor_bias_m: List[float] = dc.field(default_factory=list)
    task_sensor_seed: int = 0
    task_sensor_continuous: bool = False

    def torque_limit(self) -> float:
        """Joint torque limit [N m]."""
        return self.motor_nominal_torque_Nm * self.gear_ratio

    def any_sensor(self) -> bool:
        """Whether the encoder, the velocity estimator or the torque saturation is switched on."""
        return self.encoder or self.velocity_estimator or self.torque_saturation


# ---------------------------------------------------------------- faults (plant-only mismatch)
@dc.dataclass
class FaultConfig:
    """Plant-only model mismatch (all off by default). See the module docstring.

    Attributes:
        payload_kg: payload mass at the end effector [kg], >= 0.
        payload_time_s: when the payload is picked up [s]; 0 = from the start.
        link_mass_scale: factor on every moving link's mass (1 = nominal), > 0.
        coulomb_Nm: Coulomb friction torque on every driven joint [N m], >= 0.
        coulomb_smoothing_rad_s: ``v_s`` of the ``tanh`` smoothing [rad/s], > 0.
        friction_step_time_s: time of the friction step [s]; 0 = no step.
        friction_step_coulomb_Nm: Coulomb torque added at the step [N m], >= 0.
        friction_step_viscous: viscous coefficient added at the step [N m s/rad], >= 0.
    """

    payload_kg: float = 0.0
    payload_time_s: float = 0.0
    link_mass_scale: float = 1.0
    coulomb_Nm: float = 0.0
    coulomb_smoothing_rad_s: float = 0.01
    friction_step_time_s: float = 0.0
    friction_step_coulomb_Nm: float = 0.0
    friction_step_viscous: float = 0.0

    def any(self) -> bool:
        """Whether any fault is switched on."""
        return self.payload_kg > 0 or self.link_mass_scale != 1.0 or self.has_friction()

    def has_friction(self) -> bool:
        """Whether Coulomb friction or a friction step is switched on."""
        return self.coulomb_Nm > 0 or (
            self.friction_step_time_s > 0 and (self.friction_step_coulomb_Nm > 0 or self.friction_step_viscous > 0)
        )


# ---------------------------------------------------------------- the scenario
@dc.dataclass
class RobotScenario:
    """The plant: model variant, initial state, plant time step (0 = continuous).

    Attributes:
        variant: a name of the robot registry (``safl.models.robot.robot_names()``: the planar
            ``2dof``, ``3dof``, the spatial ``panda``, ``ur5``, ``ur5-wrist-locked``, and any
            registered arm).
        q0, v0: initial joint positions [rad] and rates [rad/s], one entry per driven joint;
            an empty ``q0`` is the arm's nominal configuration, an empty ``v0`` is rest.
        time_step: plant time step [s]; 0 = continuous plant.
        urdf: your arm's URDF (a path or a ``package://`` URL) instead of a registered
            ``variant``; with ``end_effector_frame`` (the link carrying the task point) it
            is all a scenario needs (``safl.models.own_arm``: the rest is derived).
        end_effector_frame: the task link of ``urdf``.
        p_EP: the task point in that link [m] (none: its origin); ``urdf`` only.
        reflected_inertia: reflected rotor inertia ``rho G^2`` per driven joint [kg m^2],
            added to ``M``'s diagonal (none: 0, the file as shipped; one value: every
            joint); ``urdf`` only.
        task_axes: the world axes of the task coordinates (none: ``[0, 1, 2]``, the 3-D
            position); ``urdf`` only.
        task: ``position`` (the task point's coordinates ``task_axes``) or ``pose`` (its position
            and the orientation of the end-effector frame: 6 task coordinates,
            ``safl.systems.pose``; the task point ``p_EP`` is the tool offset).
        characteristic_length_m: ``L`` [m] > 0 of a pose task: the orientation coordinates are
            ``L eps_e`` and the singularity measure is ``sigma_min(diag(I, L I) J)``.
        tool_offset: a tool's centre point in the end-effector frame ``E`` [m], added to the arm's
            task point (3 entries, or none: the arm's own), on any robot and either task.
    """

    variant: str = "2dof"
    q0: List[float] = dc.field(default_factory=lambda: [0.0, float(np.pi / 2)])
    v0: List[float] = dc.field(default_factory=lambda: [0.0, 0.0])
    time_step: float = 0.0
    urdf: str = ""
    end_effector_frame: str = ""
    p_EP: List[float] = dc.field(default_factory=list)
    reflected_inertia: List[float] = dc.field(default_factory=list)
    task_axes: List[int] = dc.field(default_factory=list)
    task: str = "position"
    characteristic_length_m: float = 1.0
    tool_offset: List[float] = dc.field(default_factory=list)


@dc.dataclass
class OrientationScenario:
    """The orientation path of a pose task (``safl.systems.pose_trajectories``): the hand turns
    from its measured start orientation about one axis.

    Attributes:
        kind: ``none`` (a position task), ``hold`` (the start orientation), ``target`` (slerp to
            ``quaternion_wxyz`` from ``start_s`` over ``duration_s``, quintic in time) or
            ``tool_axis`` (``A sin(rate t + phase)`` about ``axis_E``, an axis of the hand,
            blended in over ``trajectory.smooth_start_s``).
        quaternion_wxyz: the target orientation ``Q_WE`` (unit, ``[w, x, y, z]``).
        start_s, duration_s: the slerp's start [s] (>= 0) and duration [s] (> 0).
        axis_E: unit axis in the hand frame; amplitude_rad [rad]; rate [rad/s]; phase [rad].
    """

    kind: str = "none"
    quaternion_wxyz: List[float] = dc.field(default_factory=list)
    start_s: float = 0.0
    duration_s: float = 0.0
    axis_E: List[float] = dc.field(default_factory=list)
    amplitude_rad: float = 0.0
    rate: float = 0.0
    phase: float = 0.0


@dc.dataclass
class TrajectoryScenario:
    """The desired trajectory (``safl.systems.trajectories.TRAJECTORY_KINDS``).

    Kinds and the fields they read (every length in world task coordinates [m], rates
    [rad/s], phases [rad]; ``m`` entries where a vector):

    - ``paper``: eq. (50) from ``x0`` (``m = 2``).
    - ``circle``: ``center``, ``radius``, ``rate``, ``phase``; with ``axis_u``/``axis_v``
      empty the circle of the task plane ``(m = 2)``, else the circle
      ``c + R (cos(w t + phase) u + sin(w t + phase) v)`` in the plane of the orthonormal
      ``axis_u``, ``axis_v`` (any ``m >= 2``).
    - ``lissajous``: ``x_i = center_i + amplitude_i sin(frequency_i t + phases_i)``
      (``phases`` empty = zeros).
    - ``figure_eight``: ``center + half_width sin(th) u + half_height sin(2 th) v``,
      ``th = rate t + phase``, in the plane of ``axis_u``, ``axis_v``.

    ``smooth_start_s``: 0 = off; ``> 0`` blends from the arm's actual ``x(q0)`` (at rest)
    into the trajectory over that many seconds (quintic, ``SmoothStart``), so a trajectory
    that does not begin at ``x(q0)`` does not make a torque spike.

    ``orientation``: the orientation path of a pose task (``robot.task: pose``,
    :class:`OrientationScenario`); the fields above then give the 3-D position path.
    """

    kind: str = "paper"
    x0: List[float] = dc.field(default_factory=lambda: [0.65, 0.25])
    center: List[float] = dc.field(default_factory=lambda: [0.6, 0.25])
    radius: float = 0.05
    rate: float = 0.2
    phase: float = 0.0
    axis_u: List[float] = dc.field(default_factory=list)
    axis_v: List[float] = dc.field(default_factory=list)
    amplitude: List[float] = dc.field(default_factory=list)
    frequency: List[float] = dc.field(default_factory=list)
    phases: List[float] = dc.field(default_factory=list)
    half_width: float = 0.05
    half_height: float = 0.025
    smooth_start_s: float = 0.0
    orientation: OrientationScenario = dc.field(default_factory=OrientationScenario)


def default_simulator_config() -> SimulatorConfig:
    """The default integrator: Radau3, accuracy 1e-3, error control, step cap 0.5 s."""
    return SimulatorConfig(integration_scheme="radau3", accuracy=1e-3, max_step_size=0.5, use_error_control=True)


@dc.dataclass
class Scenario:
    """One closed-loop simulation.

    Attributes:
        name: scenario name (informational).
        law: the task-space law and its options, one of :data:`LawConfig`: ``!Known {}``
            (Sections III-IV), ``!Uncertain {kinematic_adaptation: ...}`` (Section V),
            ``!Redundant {subtask: ...}`` (Appendix A); ``law.name`` is its name.
        controller: compensator choice (see :data:`safl.systems.factory.CONTROLLERS`).
        duration_s: simulated time [s].
        seed: seed of the initial estimates.
        robot, trajectory: plant and desired trajectory.
        gains: controller gains, rules, projection, initial-estimate ranges.
        simulator: Drake ``SimulatorConfig`` (integration scheme, accuracy, max step).
        max_task_error_m: divergence guard: the run stops with an error when ``|e|``
            exceeds it or any signal becomes non-finite.
        sim_to_real: controller sampling/delay, encoder, velocity estimator, torque limit
            (:mod:`safl.systems.sensors`); all off by default (the ideal simulation).
        faults: plant-only model mismatch (:mod:`safl.systems.faults`); off by default.
        effort_beyond_gravity: also integrate ``int |tau - g(q)|^2 dt`` inside the diagram
            (the effort beyond gravity compensation, ``g`` from the plant at the true ``q``;
            an analysis signal, never seen by the controller), reported as
            ``int_tau_minus_g2`` [N^2 m^2 s]. Off by default (it adds one state to the
            integrator's error control).
        log_period_s: the time series are logged every ``log_period_s`` seconds, or after
            every integrator step when 0 (the default). Meant for discrete plants, whose
            1 ms steps make per-step logging the main cost; the integrated figures do not
            depend on it, the peaks are taken over the logged samples (with a continuous
            plant, periodic logging also stops the integrator at the logging times).
        robot_interface: ``safl drive`` / ``safl station`` only: the safety layer and the
            simulated station (:mod:`safl.systems.robot_interface_config`); unused by ``simulate``.
    """

    name: str = "known-jacobian"
    law: LawConfig = dc.field(default_factory=Known)
    controller: str = "afl"
    duration_s: float = 60.0
    seed: int = 0
    robot: RobotScenario = dc.field(default_factory=RobotScenario)
    trajectory: TrajectoryScenario = dc.field(default_factory=TrajectoryScenario)
    gains: AflConfig = dc.field(default_factory=AflConfig)
    simulator: SimulatorConfig = dc.field(default_factory=default_simulator_config)
    max_task_error_m: float = 0.5
    sim_to_real: SimToRealConfig = dc.field(default_factory=SimToRealConfig)  # Sec. VI hardware
    faults: FaultConfig = dc.field(default_factory=FaultConfig)  # plant-only mismatch
    effort_beyond_gravity: bool = False  # int |tau - g(q)|^2 dt in the diagram (Table II column)
    log_period_s: float = 0.0  # 0: log after every integrator step
    engine: str = "drake"  # "drake" | "mujoco" (ENGINES)
    robot_interface: RobotInterfaceConfig = dc.field(default_factory=RobotInterfaceConfig)  # safl drive / station


#: the physics engines of ``Scenario.engine``
ENGINES = ("drake", "mujoco")
#: MuJoCo's step [s] when ``robot.time_step`` is 0 (MuJoCo has no continuous mode)
MUJOCO_DEFAULT_STEP_S = 1e-3


def engine_step_s(s: Scenario) -> float:
    """The plant's step [s]: ``robot.time_step``, except :data:`MUJOCO_DEFAULT_STEP_S` for
    ``engine = "mujoco"`` with ``robot.time_step = 0`` (0 = a continuous Drake plant)."""
    if s.engine == "mujoco" and s.robot.time_step == 0:
        return MUJOCO_DEFAULT_STEP_S
    return float(s.robot.time_step)


def use_sampled_loop(s: Scenario, period_s: float) -> Scenario:
    """Makes ``s`` the discrete loop of a real arm's controller, on either engine: the plant
    stepped every ``period_s`` (``robot.time_step``: Drake's discrete plant, or MuJoCo's step)
    and the sampled controller at the same period (``sim_to_real.period_s``; its delay and
    adaptation scheme unchanged). Beside a discrete plant the sampled controller keeps the
    running integrals, so the loop has no continuous state and the integrator settings do
    not matter. With the same ``period_s`` the two engines then run the same controller with
    the same event order (systems/mujoco_plant.py). ``safl simulate --sampled PERIOD``.
    Returns ``s`` (changed in place)."""
    if not (math.isfinite(period_s) and period_s > 0):
        raise ConfigError(f"sampled period: must be a finite value > 0 s, got {period_s}")
    s.robot.time_step = float(period_s)
    s.sim_to_real.period_s = float(period_s)
    return s


# ---------------------------------------------------------------- validation (one definition per field)
#: largest accepted seed (numpy's and Drake's generators take 32-bit seeds)
MAX_SEED = 2**32 - 1


class ConfigError(ValueError):
    """A bad input: one line naming the field and its valid range."""


def _fail(field: str, message: str) -> typing.NoReturn:
    raise ConfigError(f"{field}: {message}")


def _fmt(v) -> str:
    if isinstance(v, str):
        return repr(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return f"{v!r}" if not isinstance(v, float) else f"{v:g}"


def _num(field: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        try:
            return float(value)
        except (TypeError, ValueError):
            _fail(field, f"expected a number, got {_fmt(value)}")
    return float(value)


def check_real(
    field: str,
    value,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    unit: str = "",
    note: str = "",
) -> float:
    """A finite number in the interval ``lo .. hi`` (open or closed ends); returns it."""
    v = _num(field, value)
    lo_s = "-inf" if lo is None else f"{lo:g}"
    hi_s = "inf" if hi is None else f"{hi:g}"
    interval = f"{'(' if lo_open or lo is None else '['}{lo_s}, {hi_s}{')' if hi_open or hi is None else ']'}"
    u = f" {unit}" if unit else ""
    ok = math.isfinite(v)
    if ok and lo is not None:
        ok = v > lo if lo_open else v >= lo
    if ok and hi is not None:
        ok = v < hi if hi_open else v <= hi
    if not ok:
        _fail(field, f"must be a finite number in {interval}{u}{' (' + note + ')' if note else ''}, got {_fmt(value)}")
    return v


def check_int(field: str, value, lo: int, hi: int, note: str = "") -> int:
    """An integer in ``[lo, hi]``; returns it."""
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        _fail(field, f"expected an integer in [{lo}, {hi}]{' (' + note + ')' if note else ''}, got {_fmt(value)}")
    return int(value)


def check_choice(field: str, value, choices) -> str:
    """Returns ``value`` if it is one of ``choices``; else raises :class:`ConfigError` naming ``field`` and the
    choices."""
    if not isinstance(value, str) or value not in choices:
        _fail(field, f"expected one of {', '.join(map(str, choices))}, got {_fmt(value)}")
    return value


def check_vector(
    field: str,
    value,
    size: int | tuple,
    lo=None,
    hi=None,
    *,
    lo_open=False,
    hi_open=False,
    unit: str = "",
    note: str = "",
) -> list[float]:
    """A list of ``size`` (or one of the sizes in a tuple) finite numbers in the interval."""
    sizes = size if isinstance(size, tuple) else (size,)
    if not isinstance(value, (list, tuple)):
        _fail(field, f"expected a list of {' or '.join(map(str, sizes))} numbers, got {_fmt(value)}")
    if len(value) not in sizes:
        what = note or "entries"
        _fail(field, f"expected {' or '.join(map(str, sizes))} {what}, got {len(value)}: {_fmt(list(value))}")
    out = []
    for i, v in enumerate(value):
        out.append(check_real(f"{field}[{i}]", v, lo, hi, lo_open=lo_open, hi_open=hi_open, unit=unit))
    return out


def _check_bool(field: str, value) -> None:
    if not isinstance(value, bool):
        _fail(field, f"expected true or false, got {_fmt(value)}")


def _interval(field: str, value, lo: float, hi: float, unit: str = "") -> None:
    v = check_vector(field, value, 2, note="entries [low, high]")
    if not v[0] <= v[1]:
        _fail(field, f"expected [low, high] with low <= high, got {_fmt(list(value))}")
    if v[0] < lo or v[1] > hi:
        _fail(field, f"must lie inside the projection's inner set [{lo:g}, {hi:g}]{unit}, got {_fmt(list(value))}")


def validate_gains(config: AflConfig, num_joints: int, num_task: int, prefix: str = "gains.") -> None:
    """Checks the PD part of ``config`` (``K_r``, ``alpha``, ``min_sigma_J``) for a robot with
    ``num_joints`` driven joints and ``num_task`` task coordinates; raises :class:`ConfigError`
    naming the field (``prefix`` + name) and its valid range."""
    g, n, m, p = config, num_joints, num_task, prefix
    check_vector(p + "K_r", g.K_r, n, 0.0, None, lo_open=True, note="diagonal entries, one per driven joint")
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


def validate_sim_to_real(c: SimToRealConfig, duration: float | None = None, num_task: int = 2) -> None:
    """Checks ``c`` (and, given the run's ``duration`` [s], that a sample falls inside it);
    raises :class:`ConfigError` naming the field and its valid range."""
    p = "sim_to_real."
    T = check_real(p + "period_s", c.period_s, 0.0, None, unit="s", note="0 = continuous controller")
    if duration is not None and T > duration:
        _fail(p + "period_s", f"must be <= duration_s = {duration:g} s (at least one sample), got {T:g}")
    check_int(p + "delay_samples", c.delay_samples, 0, 1)
    if c.delay_samples and T == 0:
        _fail(p + "delay_samples", "a computation delay needs a sampled controller (sim_to_real.period_s > 0)")
    check_choice(p + "adaptation_scheme", c.adaptation_scheme, ("euler", "rk4"))
    for name in ("encoder", "velocity_estimator", "torque_saturation", "task_sensor", "task_sensor_continuous"):
        _check_bool(p + name, getattr(c, name))
    check_int(p + "encoder_bits", c.encoder_bits, 1, 32, note="bits per revolution")
    if c.velocity_estimator and T == 0:
        _fail(p + "velocity_estimator", "needs a sampled controller (sim_to_real.period_s > 0)")
    fc = check_real(p + "velocity_cutoff_hz", c.velocity_cutoff_hz, 0.0, None, lo_open=True, unit="Hz")
    if c.velocity_estimator and not fc < 0.5 / T:
        _fail(
            p + "velocity_cutoff_hz", f"must be in (0, {0.5 / T:g}) Hz (below the Nyquist rate of period_s), got {fc:g}"
        )
    check_real(p + "motor_nominal_torque_Nm", c.motor_nominal_torque_Nm, 0.0, None, lo_open=True, unit="N m")
    check_real(p + "gear_ratio", c.gear_ratio, 0.0, None, lo_open=True)
    check_real(p + "task_sensor_rate_hz", c.task_sensor_rate_hz, 0.0, None, lo_open=True, unit="Hz")
    check_real(p + "task_sensor_noise_x_m", c.task_sensor_noise_x_m, 0.0, 1.0, unit="m", note="noise std")
    check_real(p + "task_sensor_noise_xdot_mps", c.task_sensor_noise_xdot_mps, 0.0, 10.0, unit="m/s", note="noise std")
    if len(c.task_sensor_bias_m):
        check_vector(
            p + "task_sensor_bias_m",
            c.task_sensor_bias_m,
            num_task,
            -1.0,
            1.0,
            unit="m",
            note="offsets (one per task coordinate, or [] for none)",
        )
    check_int(p + "task_sensor_seed", c.task_sensor_seed, 0, MAX_SEED)
    if c.task_sensor and c.task_sensor_continuous and (c.task_sensor_noise_x_m or c.task_sensor_noise_xdot_mps):
        _fail(
            p + "task_sensor_noise_x_m",
            "must be 0 (and task_sensor_noise_xdot_mps too) with task_sensor_continuous (no samples to draw noise for)",
        )


def validate_faults(f: FaultConfig, duration: float | None = None) -> None:
    """Checks ``f`` (and, given the run's ``duration`` [s], that the fault times fall inside
    it); raises :class:`ConfigError` naming the field and its valid range."""
    p = "faults."
    check_real(p + "payload_kg", f.payload_kg, 0.0, 100.0, unit="kg")
    check_real(p + "link_mass_scale", f.link_mass_scale, 0.0, 1000.0, lo_open=True, note="1 = nominal")
    for name in ("coulomb_Nm", "friction_step_coulomb_Nm"):
        check_real(p + name, getattr(f, name), 0.0, 1000.0, unit="N m")
    check_real(p + "friction_step_viscous", f.friction_step_viscous, 0.0, 1000.0, unit="N m s/rad")
    check_real(p + "coulomb_smoothing_rad_s", f.coulomb_smoothing_rad_s, 0.0, 100.0, lo_open=True, unit="rad/s")
    for name in ("payload_time_s", "friction_step_time_s"):
        if duration is None:
            check_real(p + name, getattr(f, name), 0.0, None, unit="s", note="0 = from the start")
        else:
            check_real(
                p + name,
                getattr(f, name),
                0.0,
                duration,
                hi_open=True,
                unit="s",
                note=f"inside the run: duration_s = {duration:g} s; 0 = from the start",
            )


def validate_subtask_config(c: SubtaskConfig, prefix: str = "subtask.") -> None:
    """Checks ``c`` (``k_s``, ``c_s`` of (60)-(61), the objective's name); raises
    :class:`ConfigError` naming the field (``prefix`` + name) and its valid range."""
    if not isinstance(c, SubtaskConfig):
        raise TypeError(f"{prefix.rstrip('.')}: expected SubtaskConfig, got {type(c).__name__}")
    check_real(prefix + "k_s", c.k_s, 0.0, None, note="0 switches the subtask off")
    check_real(prefix + "c_s", c.c_s, 0.0, None, lo_open=True, note="y_s = exp(-c_s psi)")
    check_choice(prefix + "objective", c.objective, OBJECTIVES)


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
