"""The sim-to-real and fault configurations (``sim_to_real``, ``faults`` of a scenario), the
hardware constants of Table I, and their ``validate_*`` checks.

NOTE: no ``from __future__ import annotations`` here: ``yaml_load_typed`` reads the field
types of these dataclasses at run time.
"""

import dataclasses as dc
from typing import List

from safl.systems.checks import (
    MAX_SEED,
    _check_bool,
    _fail,
    check_choice,
    check_int,
    check_real,
    check_vector,
)

#: Table I: gear ratio of the paper's Maxon drives (also the model files' ``drake:gear_ratio``).
GEAR_RATIO = 100.0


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
        adaptation_scheme: ``euler`` or ``rk4`` (see :mod:`safl.systems.control.sampled`).
        encoder: quantize joint positions to ``encoder_bits`` per revolution.
        encoder_bits: encoder resolution [bits / rev], 1..32 (AS5045: 12).
        velocity_estimator: replace the measured velocity by the filtered backward
            difference of the (quantized) positions (needs ``period_s > 0``).
        velocity_cutoff_hz: low-pass cut-off ``f_c`` of the velocity estimator [Hz],
            ``0 < f_c``; must stay below the Nyquist rate ``1 / (2 T)``.
        torque_saturation: clip the joint torques at ``motor_nominal_torque_Nm * gear_ratio``.
        motor_nominal_torque_Nm, gear_ratio: Table I (78.2e-3 N m, 100 -> 7.82 N m).
        task_sensor: feed the controller ``x`` and ``xdot`` from the external
            :class:`~safl.systems.sim_to_real.sensors.TaskSpaceSensor` instead of its own forward kinematics
            (meant for the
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
        link_mass_spread: per-link mass draws: body ``k`` of the arm gets a further factor
            ``1 + link_mass_spread * u_k`` on its mass and rotational inertia, ``u_k`` uniform in
            ``[-1, 1]`` drawn from ``link_mass_seed``; 0 = off, in ``[0, 0.9]``.
        link_mass_seed: seed of the per-link draws, >= 0.
        rotor_inertia_added_kgm2: reflected rotor inertia added to every driven joint of the
            simulated arm (unmodelled by the controller's model) [kg m^2], >= 0.
        link_length_scale: factor on the translation of every joint's parent-side frame of the
            simulated arm (its base placement excepted): every link that much longer, a
            kinematic error the controller's model does not hold; 1 = nominal, in [0.5, 2].
    """

    payload_kg: float = 0.0
    payload_time_s: float = 0.0
    link_mass_scale: float = 1.0
    coulomb_Nm: float = 0.0
    coulomb_smoothing_rad_s: float = 0.01
    friction_step_time_s: float = 0.0
    friction_step_coulomb_Nm: float = 0.0
    friction_step_viscous: float = 0.0
    link_mass_spread: float = 0.0
    link_mass_seed: int = 0
    rotor_inertia_added_kgm2: float = 0.0
    link_length_scale: float = 1.0

    def any(self) -> bool:
        """Whether any fault is switched on."""
        return (
            self.payload_kg > 0
            or self.link_mass_scale != 1.0
            or self.has_friction()
            or self.link_mass_spread > 0
            or self.rotor_inertia_added_kgm2 > 0
            or self.link_length_scale != 1.0
        )

    def has_friction(self) -> bool:
        """Whether Coulomb friction or a friction step is switched on."""
        return self.coulomb_Nm > 0 or (
            self.friction_step_time_s > 0 and (self.friction_step_coulomb_Nm > 0 or self.friction_step_viscous > 0)
        )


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
    check_real(p + "link_mass_spread", f.link_mass_spread, 0.0, 0.9, note="0 = off")
    check_int(p + "link_mass_seed", f.link_mass_seed, 0, MAX_SEED)
    check_real(p + "link_length_scale", f.link_length_scale, 0.5, 2.0, note="1 = nominal")
    check_real(p + "rotor_inertia_added_kgm2", f.rotor_inertia_added_kgm2, 0.0, 100.0, unit="kg m^2", note="0 = off")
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
