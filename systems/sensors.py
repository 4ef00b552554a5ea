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

The task-space external sensor for the uncertain-Jacobian case is not implemented here.
"""


import dataclasses as dc
from importlib import metadata

import numpy as np
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

#: Table I: nominal torque of the Maxon motors [N m] and gear ratio.
MOTOR_NOMINAL_TORQUE_NM = 78.2e-3
GEAR_RATIO = 100.0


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
