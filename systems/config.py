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
from typing import List

import numpy as np
from pydrake.systems.analysis import SimulatorConfig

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


def _check_positive_vector(name: str, value, size: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (size,):
        raise ValueError(f"{name}: expected {size} diagonal entries, got {list(np.atleast_1d(value))}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"{name}: every entry must be finite and > 0, got {list(arr)}")
    return arr


def _check_nonnegative(name: str, value) -> float:
    v = float(value)
    if not np.isfinite(v) or v < 0:
        raise ValueError(f"{name}: must be finite and >= 0 (0 switches the term off), got {value}")
    return v


def _check_range(name: str, value, lo: float, hi: float):
    if len(value) != 2 or not value[0] <= value[1]:
        raise ValueError(f"{name}: expected [low, high] with low <= high, got {value}")
    if value[0] < lo or value[1] > hi:
        raise ValueError(f"{name}: must lie inside the projection's inner set [{lo}, {hi}], got {value}")
    return float(value[0]), float(value[1])


def validate_gains(config: AflConfig, num_joints: int, num_task: int) -> None:
    """Checks the PD part (``K_r``, ``alpha``, ``min_sigma_J``)."""
    _check_positive_vector("K_r", config.K_r, num_joints)
    _check_positive_vector("alpha", config.alpha, num_task)
    if not np.isfinite(config.min_sigma_J) or config.min_sigma_J <= 0:
        raise ValueError(f"min_sigma_J: must be > 0, got {config.min_sigma_J}")


def validate_afl_config(config: AflConfig, num_joints: int, num_task: int) -> None:
    """Checks every field of ``config`` for a robot with the given sizes."""
    if not isinstance(config, AflConfig):
        raise TypeError(f"config: expected AflConfig, got {type(config).__name__}")
    validate_gains(config, num_joints, num_task)
    for name in ("Gamma_w", "Gamma_delta", "Gamma_p", "k_w", "k_delta", "k_p"):
        _check_nonnegative(name, getattr(config, name))
    rules = list(config.rules_per_input)
    if len(rules) != num_task or any(int(k) != k or k < 2 for k in rules):
        raise ValueError(f"rules_per_input: need {num_task} integers >= 2 (one per task coordinate), got {rules}")
    if config.input_scaling and (len(config.input_scaling) != 5 or any(s <= 0 for s in config.input_scaling)):
        raise ValueError(f"input_scaling: empty (off) or 5 positive factors for [x, xdot, x_d, xdot_d, xddot_d], "
                         f"got {config.input_scaling}")
    pc = config.projection
    if not pc.delta_min > 0:
        raise ValueError(f"projection.delta_min: must be > 0, got {pc.delta_min}")
    for name in ("w_max", "p_max", "w_layer", "p_layer", "delta_layer"):
        if not getattr(pc, name) > 0:
            raise ValueError(f"projection.{name}: must be > 0, got {getattr(pc, name)}")
    if not pc.delta_max - pc.delta_min > 2 * pc.delta_layer:
        raise ValueError(f"projection: need delta_max - delta_min > 2 * delta_layer, got "
                         f"[{pc.delta_min}, {pc.delta_max}] with layer {pc.delta_layer}")
    if not pc.w_max > pc.w_layer or not pc.p_max > pc.p_layer:
        raise ValueError("projection: need w_max > w_layer and p_max > p_layer")
    _check_range("w0_range", config.w0_range, -pc.w_max + pc.w_layer, pc.w_max - pc.w_layer)
    _check_range("p0_range", config.p0_range, -pc.p_max + pc.p_layer, pc.p_max - pc.p_layer)
    _check_range("delta0_range", config.delta0_range, pc.delta_min + pc.delta_layer, pc.delta_max - pc.delta_layer)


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


def validate_subtask_config(config: SubtaskConfig) -> None:
    """Raises ``ValueError`` naming the field and its valid range."""
    if not isinstance(config, SubtaskConfig):
        raise TypeError(f"subtask: expected SubtaskConfig, got {type(config).__name__}")
    try:
        k_s = float(config.k_s)
        c_s = float(config.c_s)
    except (TypeError, ValueError):
        raise ValueError(f"subtask.k_s / subtask.c_s: expected numbers, got {config.k_s!r} / {config.c_s!r}") \
            from None
    if not (np.isfinite(k_s) and k_s >= 0):
        raise ValueError(f"subtask.k_s: must be finite and >= 0 (0 switches the subtask off), got {config.k_s}")
    if not (np.isfinite(c_s) and c_s > 0):
        raise ValueError(f"subtask.c_s: must be finite and > 0 (y_s = exp(-c_s psi), eq. (61)), got {config.c_s}")
    if config.objective not in OBJECTIVES:
        raise ValueError(f"subtask.objective: expected one of {list(OBJECTIVES)}, got {config.objective!r}")


# ---------------------------------------------------------------- kinematic adaptation (Section V)
@dc.dataclass
class KinematicAdaptationConfig:
    """Kinematic adaptation of Section V (used only when ``law == "uncertain"``).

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


def validate_kinematic_adaptation(cfg: KinematicAdaptationConfig, num_links: int) -> None:
    """Raises ``ValueError`` naming the field and the valid range."""
    if not isinstance(cfg, KinematicAdaptationConfig):
        raise TypeError(f"kinematic_adaptation: expected KinematicAdaptationConfig, got {type(cfg).__name__}")
    G = np.asarray(cfg.Gamma_J, dtype=float)
    if G.shape != (num_links,):
        raise ValueError(f"kinematic_adaptation.Gamma_J: expected {num_links} diagonal entries (one per link, "
                         f"Gamma_J is s x s), got {list(np.atleast_1d(cfg.Gamma_J))}")
    if not np.all(np.isfinite(G)) or not (np.all(G > 0) or np.all(G == 0)):
        raise ValueError(f"kinematic_adaptation.Gamma_J: every entry must be finite and > 0 (positive definite), "
                         f"or all exactly 0 to switch the adaptation off; got {list(G)}")
    for name in ("l_min", "l_max", "layer", "min_sigma_J_hat"):
        v = float(getattr(cfg, name))
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"kinematic_adaptation.{name}: must be finite and > 0, got {getattr(cfg, name)}")
    if not cfg.l_max - cfg.l_min > 2 * cfg.layer:
        raise ValueError(f"kinematic_adaptation: need l_max - l_min > 2 * layer (a non-empty inner set), got "
                         f"[{cfg.l_min}, {cfg.l_max}] with layer {cfg.layer}")
    l0 = np.asarray(cfg.l_hat0, dtype=float)
    if l0.shape != (num_links,):
        raise ValueError(f"kinematic_adaptation.l_hat0: expected {num_links} initial link lengths, "
                         f"got {list(np.atleast_1d(cfg.l_hat0))}")
    lo, hi = cfg.l_min + cfg.layer, cfg.l_max - cfg.layer
    if not (np.all(np.isfinite(l0)) and np.all(l0 >= lo) and np.all(l0 <= hi)):
        raise ValueError(f"kinematic_adaptation.l_hat0: every entry must lie in the projection's inner set "
                         f"[l_min + layer, l_max - layer] = [{lo:g}, {hi:g}] m, got {list(l0)}")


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


def validate_sim_to_real(c: SimToRealConfig) -> None:
    """Raises ``ValueError`` naming the field and its valid range."""
    if not (np.isfinite(c.period_s) and c.period_s >= 0):
        raise ValueError(f"sim_to_real.period_s: must be >= 0 s (0 = continuous controller), got {c.period_s}")
    if c.delay_samples not in (0, 1):
        raise ValueError(f"sim_to_real.delay_samples: expected 0 or 1, got {c.delay_samples}")
    if c.delay_samples and c.period_s == 0:
        raise ValueError("sim_to_real.delay_samples: a computation delay needs a sampled controller (period_s > 0)")
    if c.adaptation_scheme not in ("euler", "rk4"):
        raise ValueError(f"sim_to_real.adaptation_scheme: expected 'euler' or 'rk4', got {c.adaptation_scheme!r}")
    if not (isinstance(c.encoder_bits, int) and 1 <= c.encoder_bits <= 32):
        raise ValueError(f"sim_to_real.encoder_bits: expected an integer in [1, 32], got {c.encoder_bits}")
    if c.velocity_estimator:
        if c.period_s == 0:
            raise ValueError("sim_to_real.velocity_estimator: needs a sampled controller (period_s > 0)")
        if not (0 < c.velocity_cutoff_hz < 0.5 / c.period_s):
            raise ValueError(f"sim_to_real.velocity_cutoff_hz: must be in (0, {0.5 / c.period_s:g}) Hz "
                             f"(Nyquist of period_s), got {c.velocity_cutoff_hz}")
    if not (c.motor_nominal_torque_Nm > 0 and c.gear_ratio > 0):
        raise ValueError(f"sim_to_real.motor_nominal_torque_Nm and gear_ratio: must be > 0, got "
                         f"{c.motor_nominal_torque_Nm}, {c.gear_ratio}")
    if not (np.isfinite(c.task_sensor_rate_hz) and c.task_sensor_rate_hz > 0):
        raise ValueError(f"sim_to_real.task_sensor_rate_hz: must be a finite rate > 0 Hz, got {c.task_sensor_rate_hz}")
    for name in ("task_sensor_noise_x_m", "task_sensor_noise_xdot_mps"):
        v = getattr(c, name)
        if not (np.isfinite(v) and v >= 0):
            raise ValueError(f"sim_to_real.{name}: noise std must be finite and >= 0, got {v}")
    if not np.all(np.isfinite(np.asarray(c.task_sensor_bias_m, dtype=float))):
        raise ValueError(f"sim_to_real.task_sensor_bias_m: entries must be finite, got {c.task_sensor_bias_m}")
    if not (isinstance(c.task_sensor_seed, int) and c.task_sensor_seed >= 0):
        raise ValueError(f"sim_to_real.task_sensor_seed: expected an integer >= 0, got {c.task_sensor_seed}")
    if c.task_sensor and c.task_sensor_continuous and (c.task_sensor_noise_x_m or c.task_sensor_noise_xdot_mps):
        raise ValueError(f"sim_to_real.task_sensor_noise_x_m / task_sensor_noise_xdot_mps: must be 0 with "
                         f"task_sensor_continuous (no samples to draw noise for), got {c.task_sensor_noise_x_m}, "
                         f"{c.task_sensor_noise_xdot_mps}")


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
        return (self.payload_kg > 0 or self.link_mass_scale != 1.0 or self.has_friction())

    def has_friction(self) -> bool:
        """Whether Coulomb friction or a friction step is switched on."""
        return self.coulomb_Nm > 0 or (self.friction_step_time_s > 0 and (
            self.friction_step_coulomb_Nm > 0 or self.friction_step_viscous > 0))


def validate_faults(f: FaultConfig) -> None:
    """Raises ``ValueError`` naming the field and its valid range."""
    for name in ("payload_kg", "payload_time_s", "coulomb_Nm", "friction_step_time_s",
                 "friction_step_coulomb_Nm", "friction_step_viscous"):
        v = getattr(f, name)
        if not (np.isfinite(v) and v >= 0):
            raise ValueError(f"faults.{name}: must be a finite value >= 0, got {v}")
    if not (np.isfinite(f.link_mass_scale) and f.link_mass_scale > 0):
        raise ValueError(f"faults.link_mass_scale: must be > 0, got {f.link_mass_scale}")
    if not (np.isfinite(f.coulomb_smoothing_rad_s) and f.coulomb_smoothing_rad_s > 0):
        raise ValueError(f"faults.coulomb_smoothing_rad_s: must be > 0, got {f.coulomb_smoothing_rad_s}")


# ---------------------------------------------------------------- the scenario
@dc.dataclass
class RobotScenario:
    """The plant: model variant, initial state, plant time step (0 = continuous).

    Attributes:
        variant: a planar arm (``2dof``, ``3dof``) or a spatial arm (``panda``, ``ur5``,
            ``ur5-wrist-locked``; ``safl.models.robot.robot_variants()``).
        q0, v0: initial joint positions [rad] and rates [rad/s], one entry per driven joint;
            an empty ``q0`` is the arm's nominal configuration, an empty ``v0`` is rest.
        time_step: plant time step [s]; 0 = continuous plant.
    """

    variant: str = "2dof"
    q0: List[float] = dc.field(default_factory=lambda: [0.0, float(np.pi / 2)])
    v0: List[float] = dc.field(default_factory=lambda: [0.0, 0.0])
    time_step: float = 0.0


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


def default_simulator_config() -> SimulatorConfig:
    """The default integrator: Radau3, accuracy 1e-3, error control, step cap 0.5 s."""
    return SimulatorConfig(integration_scheme="radau3", accuracy=1e-3, max_step_size=0.5,
                           use_error_control=True)


@dc.dataclass
class Scenario:
    """One closed-loop simulation.

    Attributes:
        name: scenario name (informational).
        law: ``known`` (Sections III-IV), ``uncertain`` (Section V), ``redundant`` (App. A).
        controller: compensator choice (see :data:`safl.systems.factory.CONTROLLERS`).
        duration_s: simulated time [s].
        seed: seed of the initial estimates.
        robot, trajectory: plant and desired trajectory.
        gains: controller gains, rules, projection, initial-estimate ranges.
        simulator: Drake ``SimulatorConfig`` (integration scheme, accuracy, max step).
        max_task_error_m: divergence guard: the run stops with an error when ``|e|``
            exceeds it or any signal becomes non-finite.
        subtask: ``k_s``, ``c_s``, objective of the redundant law's subtask (60)-(61).
        sim_to_real: controller sampling/delay, encoder, velocity estimator, torque limit
            (:mod:`safl.systems.sensors`); all off by default (the ideal simulation).
        faults: plant-only model mismatch (:mod:`safl.systems.faults`); off by default.
        kinematic_adaptation: ``Gamma_J``, ``l_hat(0)``, box and ``sigma_min(J_hat)`` margin of
            the uncertain-Jacobian law (43) (see :mod:`safl.systems.uncertain`).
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
    """

    name: str = "known-jacobian"
    law: str = "known"
    controller: str = "afl"
    duration_s: float = 60.0
    seed: int = 0
    robot: RobotScenario = dc.field(default_factory=RobotScenario)
    trajectory: TrajectoryScenario = dc.field(default_factory=TrajectoryScenario)
    gains: AflConfig = dc.field(default_factory=AflConfig)
    simulator: SimulatorConfig = dc.field(default_factory=default_simulator_config)
    max_task_error_m: float = 0.5
    subtask: SubtaskConfig = dc.field(default_factory=SubtaskConfig)  # App. A (60)-(61); law redundant
    sim_to_real: SimToRealConfig = dc.field(default_factory=SimToRealConfig)  # Sec. VI hardware
    faults: FaultConfig = dc.field(default_factory=FaultConfig)  # plant-only mismatch
    kinematic_adaptation: KinematicAdaptationConfig = dc.field(  # Sec. V (43); law uncertain
        default_factory=KinematicAdaptationConfig)
    effort_beyond_gravity: bool = False  # int |tau - g(q)|^2 dt in the diagram (Table II column)
    log_period_s: float = 0.0  # 0: log after every integrator step
