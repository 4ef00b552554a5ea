"""Sim-to-real: sampling, sensor and actuator models as Drake systems, and their config.

The paper's experiment (Section VI, Table I) ran the controller at 1 kHz in Simulink,
read AS5045 12-bit magnetic encoders and drove Maxon motors (nominal torque
78.2e-3 N m, gear ratio 100) through PWM drivers. Each effect below is a separate,
switchable system (``SimToRealConfig``), inserted by
:func:`safl.models.assembly.closed_loop.build_closed_loop` between the plant and the controller:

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
  Drake version is reported by :func:`safl.versions.drake_version`).
- The one-sample computation delay is an option of the sampled controller
  (:class:`~safl.systems.control.sampled.SampledTaskSpaceController`, ``delay_samples``).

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

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem
from safl.systems.sim_to_real.config import TASK_SENSOR_NOISE_X_M, TASK_SENSOR_NOISE_XDOT_MPS, TASK_SENSOR_RATE_HZ


def quantize(q: np.ndarray, bits: int) -> np.ndarray:
    """Mid-tread quantization of angles [rad] to ``2 pi / 2^bits``."""
    res = 2.0 * np.pi / (2**bits)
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
        self.resolution = 2.0 * np.pi / (2**self.bits)
        self.nq = int(num_positions)
        size = self.nq + int(num_velocities)
        self._in = self.DeclareVectorInputPort("state", size)
        self._out = self.DeclareVectorOutputPort("measured_state", size, self._calc)

    def get_input_port_state(self):
        """Input: the plant's state ``[q; v]``."""
        return self._in

    def get_output_port_measured_state(self):
        """Output: ``[quantize(q); v]``."""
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
        self._out = self.DeclareVectorOutputPort(
            "estimated_state", 2 * nq, self._calc, {self.all_input_ports_ticket(), self.xd_ticket()}
        )
        self.DeclarePeriodicDiscreteUpdateEvent(self.period_s, 0.0, self._update)

    def get_input_port_measured_state(self):
        """Input: the (quantized) state ``[q; v]``; only ``q`` is used."""
        return self._in

    def get_output_port_estimated_state(self):
        """Output: ``[q; v_hat]``, the positions with the estimated velocities."""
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
        return q, self.filter_step(s[: self.nq], s[self.nq : 2 * self.nq], s[-1] > 0.5, q)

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
        """Input ``commanded_torque``, shape ``(n,)`` [N m]."""
        return self._in

    def get_output_port_applied_torque(self):
        """Output ``applied_torque``: the clipped torque, shape ``(n,)`` [N m]."""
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

    def __init__(
        self,
        plant,
        frame_E,
        p_EP=(0.0, 0.0, 0.0),
        task_axes=(0, 2),
        *,
        rate_hz: float = TASK_SENSOR_RATE_HZ,
        noise_std_x: float = TASK_SENSOR_NOISE_X_M,
        noise_std_xdot: float = TASK_SENSOR_NOISE_XDOT_MPS,
        bias_x=None,
        seed=0,
        continuous: bool = False,
    ):
        LeafSystem.__init__(self)
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz: must be a finite rate > 0 Hz, got {rate_hz}")
        for name, v in (("noise_std_x", noise_std_x), ("noise_std_xdot", noise_std_xdot)):
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name}: noise std must be finite and >= 0, got {v}")
        if continuous and (noise_std_x or noise_std_xdot):
            raise ValueError(
                f"noise_std_x / noise_std_xdot: must be 0 in continuous mode, got {noise_std_x}, {noise_std_xdot}"
            )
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
                "measured_task_state", 2 * m, lambda c, o: o.SetFromVector(self._biased_truth(self._in.Eval(c)))
            )
            return
        self._xd = self.DeclareDiscreteState(BasicVector(np.zeros(2 * m + 1)))
        self._out = self.DeclareVectorOutputPort(
            "measured_task_state", 2 * m, self._calc, {self.all_input_ports_ticket(), self.xd_ticket()}
        )
        self.DeclarePeriodicDiscreteUpdateEvent(self.period_s, 0.0, self._update)

    def get_input_port_plant_state(self):
        """Input: the plant's true state ``[q; v]``."""
        return self._in

    def get_output_port_measured_task_state(self):
        """Output ``measured_task_state``: ``[x; xdot]`` as measured, shape ``(2 m,)``."""
        return self._out

    def truth(self, plant_state: np.ndarray) -> np.ndarray:
        """Noise-free ``[x; xdot]`` at the plant state ``[q; v]`` from the plant's own
        kinematics, shape ``(2 m,)`` [m, m/s]."""
        plant, ctx = self.plant, self._ctx
        plant_state = np.asarray(plant_state, dtype=float)
        plant.SetPositionsAndVelocities(ctx, plant_state)
        p_WP = plant.CalcPointsPositions(ctx, self.frame_E, self.p_EP, self._world)[:, 0]
        Jv = plant.CalcJacobianTranslationalVelocity(
            ctx, JacobianWrtVariable.kV, self.frame_E, self.p_EP, self._world, self._world
        )
        return np.concatenate([p_WP[self.task_axes], Jv[self.task_axes] @ plant_state[self._nq :]])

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
            np.concatenate([self.sample(self._in.Eval(context), k), [k + 1]])
        )
        return EventStatus.Succeeded()
