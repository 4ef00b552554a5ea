"""Sim-to-real: sampling, sensor and actuator models as Drake systems, and their config.

The paper's experiment (Section VI, Table I) ran the controller at 1 kHz in Simulink,
read AS5045 12-bit magnetic encoders and drove Maxon motors (nominal torque
78.2e-3 N m, gear ratio 100) through PWM drivers. Each effect below is a separate,
switchable system (``SimToRealConfig``), inserted by
:func:`safl.systems.closed_loop.build_closed_loop` between the plant and the controller:

    plant state -> EncoderQuantizer -> VelocityEstimator -> controller
    controller actuation -> TorqueSaturation -> actuation selector -> plant

- :class:`EncoderQuantizer`: joint positions rounded to the encoder's resolution
  ``2 pi / 2^bits`` rad (mid-tread rounding: error in ``[-res/2, res/2]``; velocities pass
  through unchanged, so with the encoder alone the controller still gets the true
  velocity).
- :class:`VelocityEstimator`: discrete, at the controller's period ``T``: backward
  difference of the (quantized) positions ``(q_k - q_{k-1}) / T`` filtered by a
  first-order low-pass ``v_k = a v_{k-1} + (1 - a) (q_k - q_{k-1}) / T`` with
  ``a = exp(-2 pi f_c T)`` (the exact discretization of ``1 / (s / (2 pi f_c) + 1)`` for a
  piecewise-constant input; ``f_c = velocity_cutoff_hz``). It replaces the velocity half
  of the state the controller receives: the controller gets no true velocity. Its output
  is direct-feedthrough in ``q``, so the controller's update at ``t_k`` sees ``v_k``, not
  ``v_{k-1}``. The first sample (no previous position) gives ``v_0 = 0``.
- :class:`TorqueSaturation`: ``clip(tau, -limit, limit)`` per joint, our own system rather
  than the plant's effort limits (whose handling differs between Drake versions; the
  Drake version is reported by :func:`drake_version`).
- The one-sample computation delay is an option of the sampled controller
  (:class:`~safl.systems.sampled.SampledTaskSpaceController`, ``delay_samples``).

- :class:`TaskSpaceSensor`: the external task-space sensor of the uncertain-Jacobian case
  (Section V: ``x`` and ``xdot`` "available via alternative sensing", e.g. a camera or an
  optical tracker looking at the end effector). It reads the *plant's* true state and
  computes ``[x; xdot]`` with the plant's own kinematics (the world, i.e. the true link
  lengths; never the controller's kinematic model), samples it at ``rate_hz`` (zero-order
  hold; 100 Hz by default, a camera-like rate), and adds seeded Gaussian noise of std
  ``noise_std_x`` on ``x`` and ``noise_std_xdot`` on ``xdot`` (defaults 0.1 mm and 1 mm/s:
  the static accuracy class of a commercial optical tracker at ~1 m range, and a tracker's
  filtered velocity output; an unfiltered finite difference of 0.1 mm noise at 100 Hz
  would be ~14 mm/s, see the ``task_sensor_noise_xdot_mps`` field) plus an optional
  constant calibration bias on ``x``. Its output feeds the controller's optional input
  port ``measured_task_state``, which replaces the ``x`` and ``xdot`` of the controller's
  kinematics in the law's ``e`` (7) and in the fuzzy input ``chi`` (joint ``q`` and
  ``qdot`` still come from the encoders). With the sampled controller at the same instant
  ``t_k`` as a sensor sample, the controller's update reads the sample taken at
  ``t_{k-1}`` (Drake evaluates simultaneous discrete updates on the pre-update state): a
  one-controller-sample acquisition latency. ``continuous`` mode (no sampling, noise 0)
  is the ideal read-out that reproduces the default run.
"""


import dataclasses as dc
from importlib import metadata
from typing import List

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

#: Table I: nominal torque of the Maxon motors [N m] and gear ratio.
MOTOR_NOMINAL_TORQUE_NM = 78.2e-3
GEAR_RATIO = 100.0

#: External task-space sensor defaults (module docstring): rate [Hz], noise std on x [m]
#: and on xdot [m/s].
TASK_SENSOR_RATE_HZ = 100.0
TASK_SENSOR_NOISE_X_M = 1e-4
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
            :class:`TaskSpaceSensor` instead of its own forward kinematics (meant for the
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


def drake_version() -> str:
    """Version of the installed ``drake`` distribution (logged with sim-to-real results)."""
    try:
        return metadata.version("drake")
    except metadata.PackageNotFoundError:  # pragma: no cover - source builds
        return "unknown"


def quantize(q: np.ndarray, bits: int) -> np.ndarray:
    """Mid-tread quantization of angles [rad] to ``2 pi / 2^bits``."""
    res = 2.0 * np.pi / (2 ** bits)
    return res * np.round(np.asarray(q, dtype=float) / res)


class EncoderQuantizer(LeafSystem):
    """``[q; v] -> [quantize(q); v]`` for a plant state with ``num_positions`` positions.

    Ports: input ``state`` and output ``measured_state``, both ``(nq + nv,)``.
    """

    def __init__(self, num_positions: int, num_velocities: int, bits: int = 12):
        LeafSystem.__init__(self)
        if not (isinstance(bits, (int, np.integer)) and 1 <= bits <= 32):
            raise ValueError(f"bits: expected an integer in [1, 32], got {bits!r}")
        self.bits = int(bits)
        self.resolution = 2.0 * np.pi / (2 ** self.bits)
        self.nq = int(num_positions)
        size = self.nq + int(num_velocities)
        self._in = self.DeclareVectorInputPort("state", size)
        self._out = self.DeclareVectorOutputPort("measured_state", size, self._calc)

    def get_input_port_state(self):
        return self._in

    def get_output_port_measured_state(self):
        return self._out

    def _calc(self, context, output):
        x = self._in.Eval(context).copy()
        x[: self.nq] = quantize(x[: self.nq], self.bits)
        output.SetFromVector(x)


class VelocityEstimator(LeafSystem):
    """Filtered backward difference of positions (module docstring), sampled at ``period_s``.

    Ports: input ``measured_state`` ``[q; v_ignored]``, output ``estimated_state``
    ``[q; v_hat]`` (same size). Discrete state ``[q_prev (nq); v_hat (nq); started (1)]``.

    Args:
        num_positions: ``nq`` (= ``nv``; revolute joints only).
        period_s: sampling period ``T`` [s].
        cutoff_hz: low-pass cut-off ``f_c`` [Hz], ``0 < f_c < 1 / (2 T)``.
    """

    def __init__(self, num_positions: int, period_s: float, cutoff_hz: float):
        LeafSystem.__init__(self)
        if not (np.isfinite(period_s) and period_s > 0):
            raise ValueError(f"period_s: must be > 0, got {period_s}")
        if not (0 < cutoff_hz < 0.5 / period_s):
            raise ValueError(f"cutoff_hz: must be in (0, {0.5 / period_s:g}) Hz, got {cutoff_hz}")
        self.nq = int(num_positions)
        self.period_s = float(period_s)
        self.cutoff_hz = float(cutoff_hz)
        self.a = float(np.exp(-2.0 * np.pi * cutoff_hz * period_s))
        nq = self.nq
        self._xd = self.DeclareDiscreteState(BasicVector(np.zeros(2 * nq + 1)))
        self._in = self.DeclareVectorInputPort("measured_state", 2 * nq)
        self._out = self.DeclareVectorOutputPort("estimated_state", 2 * nq, self._calc,
                                                 {self.all_input_ports_ticket(), self.xd_ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(self.period_s, 0.0, self._update)

    def get_input_port_measured_state(self):
        return self._in

    def get_output_port_estimated_state(self):
        return self._out

    def filter_step(self, q_prev: np.ndarray, v_prev: np.ndarray, started: bool, q: np.ndarray) -> np.ndarray:
        """``v_k`` from ``q_k`` and the previous sample (pure function)."""
        if not started:
            return np.zeros(self.nq)
        raw = (q - q_prev) / self.period_s  # backward difference
        return self.a * v_prev + (1.0 - self.a) * raw  # first-order low-pass

    def _v(self, context):
        s = context.get_discrete_state(self._xd).get_value()
        q = self._in.Eval(context)[: self.nq]
        return q, self.filter_step(s[: self.nq], s[self.nq:2 * self.nq], s[-1] > 0.5, q)

    def _calc(self, context, output):
        q, v = self._v(context)
        output.SetFromVector(np.concatenate([q, v]))

    def _update(self, context, discrete_state):
        q, v = self._v(context)
        discrete_state.get_mutable_vector(self._xd).SetFromVector(np.concatenate([q, v, [1.0]]))
        return EventStatus.Succeeded()


class TorqueSaturation(LeafSystem):
    """``clip(tau, -limit, limit)``: ports ``commanded_torque`` -> ``applied_torque`` (n,) [N m]."""

    def __init__(self, num_joints: int, limit):
        LeafSystem.__init__(self)
        lim = np.broadcast_to(np.asarray(limit, dtype=float), (num_joints,)).copy()
        if not np.all(lim > 0):
            raise ValueError(f"limit: torque limits must be > 0 N m, got {lim}")
        self.limit = lim
        self._in = self.DeclareVectorInputPort("commanded_torque", num_joints)
        self._out = self.DeclareVectorOutputPort("applied_torque", num_joints, self._calc)

    def get_input_port_commanded_torque(self):
        return self._in

    def get_output_port_applied_torque(self):
        return self._out

    def _calc(self, context, output):
        output.SetFromVector(np.clip(self._in.Eval(context), -self.limit, self.limit))


class TaskSpaceSensor(LeafSystem):
    r"""External task-space sensor (module docstring): ``[x; xdot]`` of the task point from
    the plant's true state, sampled at ``rate_hz`` and held, with seeded Gaussian noise.

    The sample taken at ``t_k = k / rate_hz`` (``k = 0, 1, ...``) is

    .. math::  y_k = [x(q_k) + b + \sigma_x n^x_k;\; J(q_k) v_k + \sigma_{\dot x} n^{\dot x}_k],

    ``x`` and ``J`` from the plant's own kinematics (true link lengths), ``n_k`` standard
    normal, drawn as a function of ``(seed, k)`` only (reproducible whatever the order of
    evaluation or the number of runs). Before the first sample the output is ``y_0`` of the
    current input. In ``continuous`` mode the output is ``[x + b; J v]`` at all times (no
    events, no noise).

    Ports: input ``plant_state`` (the plant's ``[q; v]``, ``num_multibody_states``), output
    ``measured_task_state`` ``(2 m,)`` [m, m/s]. Discrete state ``[y (2 m); k (1)]``.

    Args:
        plant: the (finalized) plant whose kinematics is the sensor's truth.
        frame_E, p_EP, task_axes: the task point ``P`` (``p_EP`` in ``frame_E``) and the
            world axes of the task coordinates, as for the controller.
        rate_hz: sampling rate [Hz], finite and > 0.
        noise_std_x: std of the noise on ``x`` [m], >= 0.
        noise_std_xdot: std of the noise on ``xdot`` [m/s], >= 0.
        bias_x: constant offset on ``x`` [m], shape ``(m,)``; ``None`` or empty = 0.
        seed: non-negative integer or sequence of them (noise stream).
        continuous: ideal continuous read-out (both stds must be 0).

    Raises:
        ValueError: naming ``rate_hz``, ``noise_std_x``, ``noise_std_xdot``, ``bias_x``,
            ``seed`` or ``task_axes`` and the valid range.
    """

    _BLOCK = 1024  # noise samples drawn per generator call

    def __init__(self, plant, frame_E, p_EP=(0.0, 0.0, 0.0), task_axes=(0, 2), *,
                 rate_hz: float = TASK_SENSOR_RATE_HZ, noise_std_x: float = TASK_SENSOR_NOISE_X_M,
                 noise_std_xdot: float = TASK_SENSOR_NOISE_XDOT_MPS, bias_x=None, seed=0,
                 continuous: bool = False):
        LeafSystem.__init__(self)
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz: must be a finite rate > 0 Hz, got {rate_hz}")
        for name, v in (("noise_std_x", noise_std_x), ("noise_std_xdot", noise_std_xdot)):
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name}: noise std must be finite and >= 0, got {v}")
        if continuous and (noise_std_x or noise_std_xdot):
            raise ValueError(f"noise_std_x / noise_std_xdot: must be 0 in continuous mode, got "
                             f"{noise_std_x}, {noise_std_xdot}")
        axes = [int(a) for a in task_axes]
        if len(axes) < 1 or len(set(axes)) != len(axes) or any(a not in (0, 1, 2) for a in axes):
            raise ValueError(f"task_axes: distinct world axes among 0, 1, 2, got {list(task_axes)}")
        m = len(axes)
        bias = np.zeros(m) if bias_x is None or len(bias_x) == 0 else np.asarray(bias_x, dtype=float).reshape(-1)
        if bias.shape != (m,) or not np.all(np.isfinite(bias)):
            raise ValueError(f"bias_x: expected {m} finite entries (or none), got {bias_x}")
        seed_words = [int(s) for s in np.atleast_1d(seed)]
        if any(s < 0 for s in seed_words):
            raise ValueError(f"seed: expected non-negative integers, got {seed}")
        self.plant = plant
        self.frame_E = frame_E
        self.p_EP = np.asarray(p_EP, dtype=float).reshape(3, 1)
        self.task_axes = np.array(axes)
        self.num_task = m
        self.rate_hz = float(rate_hz)
        self.period_s = 1.0 / self.rate_hz
        self.noise_std = np.concatenate([np.full(m, float(noise_std_x)), np.full(m, float(noise_std_xdot))])
        self.bias_x = bias
        self.seed_words = seed_words
        self.continuous = bool(continuous)
        self._ctx = plant.CreateDefaultContext()
        self._world = plant.world_frame()
        self._nq = plant.num_positions()
        self._blocks: dict = {}
        self._in = self.DeclareVectorInputPort("plant_state", plant.num_multibody_states())
        if self.continuous:
            self._out = self.DeclareVectorOutputPort(
                "measured_task_state", 2 * m, lambda c, o: o.SetFromVector(self._biased_truth(self._in.Eval(c))))
            return
        self._xd = self.DeclareDiscreteState(BasicVector(np.zeros(2 * m + 1)))
        self._out = self.DeclareVectorOutputPort("measured_task_state", 2 * m, self._calc,
                                                 {self.all_input_ports_ticket(), self.xd_ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(self.period_s, 0.0, self._update)

    def get_input_port_plant_state(self):
        return self._in

    def get_output_port_measured_task_state(self):
        return self._out

    def truth(self, plant_state: np.ndarray) -> np.ndarray:
        """Noise-free ``[x; xdot]`` at the plant state ``[q; v]`` from the plant's own
        kinematics, shape ``(2 m,)`` [m, m/s]."""
        plant, ctx = self.plant, self._ctx
        plant_state = np.asarray(plant_state, dtype=float)
        plant.SetPositionsAndVelocities(ctx, plant_state)
        p_WP = plant.CalcPointsPositions(ctx, self.frame_E, self.p_EP, self._world)[:, 0]
        Jv = plant.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kV, self.frame_E, self.p_EP,
                                                    self._world, self._world)
        return np.concatenate([p_WP[self.task_axes], Jv[self.task_axes] @ plant_state[self._nq:]])

    def noise(self, k: int) -> np.ndarray:
        """The noise added to sample ``k``, shape ``(2 m,)`` (a function of ``(seed, k)``)."""
        b, i = divmod(int(k), self._BLOCK)
        block = self._blocks.get(b)
        if block is None:
            rng = np.random.default_rng(np.random.SeedSequence(self.seed_words + [b]))
            block = rng.standard_normal((self._BLOCK, 2 * self.num_task))
            if len(self._blocks) > 8:
                self._blocks.clear()
            self._blocks[b] = block
        return self.noise_std * block[i]

    def _biased_truth(self, plant_state):
        y = self.truth(plant_state)
        y[: self.num_task] += self.bias_x
        return y

    def sample(self, plant_state: np.ndarray, k: int) -> np.ndarray:
        """Sample ``k`` taken at the plant state (pure function; ``y_k`` of the class docstring)."""
        return self._biased_truth(plant_state) + self.noise(k)

    def _calc(self, context, output):
        s = context.get_discrete_state(self._xd).get_value()
        if s[-1] < 1:  # before the first sample: what the first sample will hold
            output.SetFromVector(self.sample(self._in.Eval(context), 0))
        else:
            output.SetFromVector(s[:-1])

    def _update(self, context, discrete_state):
        s = context.get_discrete_state(self._xd).get_value()
        k = int(s[-1])
        discrete_state.get_mutable_vector(self._xd).SetFromVector(
            np.concatenate([self.sample(self._in.Eval(context), k), [k + 1]]))
        return EventStatus.Succeeded()


def with_measured_task_input(controller):
    """A copy of ``controller`` (a continuous ``TaskSpaceController``) with the optional
    input port ``measured_task_state`` declared: same kinematics, law, compensator, gains,
    initial estimates and name.

    Raises:
        ValueError: ``controller`` has no law/compensator (e.g. ``computed-torque``).
    """
    from safl.systems.controller import TaskSpaceController

    if type(controller) is not TaskSpaceController:
        raise ValueError(f"sim_to_real.task_sensor: needs a TaskSpaceController (law + compensator); "
                         f"controller '{controller.get_name()}' is a {type(controller).__name__}")
    c = TaskSpaceController(controller.kinematics, controller.law, controller.compensator, controller.K_r,
                            initial_estimates=controller.initial_estimates(), measured_task_input=True)
    c.set_name(controller.get_name())
    return c


def connect_task_sensor(builder, plant, arm, controller, config: SimToRealConfig, seed: int = 0) -> TaskSpaceSensor:
    """Adds a :class:`TaskSpaceSensor` on the plant's true state (configured by the
    ``task_sensor_*`` fields, noise seeded by ``(seed, task_sensor_seed)``) and connects it
    to the controller's ``measured_task_state`` input."""
    sensor = builder.AddNamedSystem("task_sensor", TaskSpaceSensor(
        plant, arm.end_effector_frame, arm.p_EP, arm.task_axes, rate_hz=config.task_sensor_rate_hz,
        noise_std_x=config.task_sensor_noise_x_m, noise_std_xdot=config.task_sensor_noise_xdot_mps,
        bias_x=config.task_sensor_bias_m, seed=(int(seed), int(config.task_sensor_seed)),
        continuous=config.task_sensor_continuous))
    builder.Connect(plant.get_state_output_port(), sensor.get_input_port_plant_state())
    builder.Connect(sensor.get_output_port_measured_task_state(), controller.get_input_port_measured_task_state())
    return sensor


def make_sampled(controller, config: SimToRealConfig):
    """The controller to put in the diagram: ``controller`` itself when ``period_s == 0``,
    else its :class:`~safl.systems.sampled.SampledTaskSpaceController` twin (or, for a
    controller system without law/compensator such as ``computed-torque``, a
    :class:`~safl.systems.sampled.SampledStatelessController`)."""
    if config.period_s == 0:
        return controller
    from safl.systems.sampled import SampledStatelessController, SampledTaskSpaceController

    if not (hasattr(controller, "law") and hasattr(controller, "compensator")):
        return SampledStatelessController(controller, period_s=config.period_s, delay_samples=config.delay_samples)

    return SampledTaskSpaceController.from_continuous(
        controller, period_s=config.period_s, delay_samples=config.delay_samples,
        scheme=config.adaptation_scheme)


def connect_with_sensors(builder, plant, controller, trajectory_port, actuation_selector_matrix,
                         config: SimToRealConfig) -> dict:
    """Wires plant -> [quantizer] -> [velocity estimator] -> controller -> [saturation] ->
    actuation selector -> plant. Returns the inserted systems by name."""
    from pydrake.systems.primitives import MatrixGain

    nq, nv = plant.num_positions(), plant.num_velocities()
    if config.velocity_estimator and nq != nv:
        raise ValueError(f"velocity_estimator: needs nq == nv, the plant has {nq} and {nv}")
    added = {}
    state_port = plant.get_state_output_port()
    if config.encoder:
        enc = builder.AddNamedSystem("encoder", EncoderQuantizer(nq, nv, config.encoder_bits))
        builder.Connect(state_port, enc.get_input_port_state())
        state_port = enc.get_output_port_measured_state()
        added["encoder"] = enc
    if config.velocity_estimator:
        est = builder.AddNamedSystem("velocity_estimator",
                                     VelocityEstimator(nq, config.period_s, config.velocity_cutoff_hz))
        builder.Connect(state_port, est.get_input_port_measured_state())
        state_port = est.get_output_port_estimated_state()
        added["velocity_estimator"] = est
    builder.Connect(state_port, controller.get_input_port_estimated_state())
    builder.Connect(trajectory_port, controller.get_input_port_desired_trajectory())
    tau_port = controller.get_output_port_actuation()
    if config.torque_saturation:
        sat = builder.AddNamedSystem("torque_saturation",
                                     TorqueSaturation(controller.num_joints, config.torque_limit()))
        builder.Connect(tau_port, sat.get_input_port_commanded_torque())
        tau_port = sat.get_output_port_applied_torque()
        added["torque_saturation"] = sat
    B = builder.AddNamedSystem("actuation_selector", MatrixGain(actuation_selector_matrix))
    builder.Connect(tau_port, B.get_input_port())
    builder.Connect(B.get_output_port(), plant.get_actuation_input_port())
    added["actuation_selector"] = B
    return added


#: the committed scenario whose ``sim_to_real`` and ``simulator`` blocks define sim-to-real mode
SIM_TO_REAL_TEMPLATE = "known-jacobian-sim-to-real"


def apply_sim_to_real(scenario, template: str = SIM_TO_REAL_TEMPLATE):
    """Puts ``scenario`` in sim-to-real mode in place (and returns it): its ``sim_to_real``
    and ``simulator`` blocks are replaced by those of the committed ``template`` scenario
    (1 kHz, 12-bit encoders, estimated velocity, torque limit; RK3 between samples).
    Everything else (plant, law, gains, seed, duration) is kept."""
    import copy

    from safl.models.scenario import load_scenario

    t = load_scenario(template)
    scenario.sim_to_real = copy.deepcopy(t.sim_to_real)
    scenario.simulator = copy.deepcopy(t.simulator)
    return scenario
