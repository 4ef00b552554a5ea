"""Model-mismatch faults, applied to the plant only (the controller's config is untouched).

``FaultConfig`` (the scenario's ``faults`` field) switches on, each independently:

- a **payload** of ``payload_kg`` at the end-effector point, a solid sphere of radius
  ``PAYLOAD_RADIUS_M`` welded to the end-effector frame; present from the start
  (``payload_time_s = 0``) or picked up at ``payload_time_s`` (see "Picking up" below;
  the state is continuous across the switch, i.e. the payload is caught at the
  end-effector's velocity);
- **scaled link masses**: every arm link gets mass ``link_mass_scale * m`` with its
  centre of mass and unit inertia unchanged (a denser link of the same shape: its
  rotational inertia scales too); the rotor's reflected inertia is a property of the
  actuator and is not scaled. The scaling is applied to the model file's inertial
  elements before parsing (:func:`safl.models.robots.planar.add_planar_arm`), so the scaled
  masses are the plant's *default* parameters; an arm loaded from its file as shipped (the
  spatial arms, own arms) keeps its default masses and gets the scaled ones in the context
  (:meth:`PlantFaults.write`, which ``simulate`` calls on such a loop: ``needs_write``);
- **per-link mass draws**: on top of ``link_mass_scale``, body ``k`` of the arm gets the
  factor ``1 + link_mass_spread * u_k`` (``u_k`` uniform in ``[-1, 1]``, drawn from
  ``link_mass_seed``: :func:`link_mass_factors`), in the context;
- **link lengths off**: the translation of every joint's parent-side frame of the arm (its
  placement on the world excepted) scaled by ``link_length_scale``, in the context (a
  kinematic error: the controller's forward kinematics, and hence its ``x``, stay nominal);
- **unmodelled rotor inertia**: ``rotor_inertia_added_kgm2`` of reflected inertia added to
  every driven joint (the actuator's rotor inertia ``I_r`` becomes
  ``I_r + rotor_inertia_added_kgm2 / ρ²``, ``ρ`` its gear ratio), in the context;
- **smoothed Coulomb friction** on every driven joint, applied through the plant's
  generalized-force input: ``tau_f = -F_c tanh(v / v_s)`` with ``F_c = coulomb_Nm`` and
  ``v_s = coulomb_smoothing_rad_s``;
- a **step change in friction** at ``friction_step_time_s`` (> 0 switches it on): from
  then on ``friction_step_coulomb_Nm`` is added to ``F_c`` and ``friction_step_viscous``
  [N m s/rad] of viscous friction ``-b v`` to the URDF's joint damping.

Every fault lives inside the diagram, in its default context: the masses are default
parameters of the plant, the friction values numeric parameters of :class:`JointFriction`,
and the two switches (payload pick-up, friction step) are discrete states flipped by an
event at their time. The closed-loop diagram therefore
behaves the same when it is embedded in a larger diagram and run with a plain
``Simulator`` (or after ``SetRandomContext``, which resets parameters to their defaults).
Each switch is a one-shot timed event: a periodic discrete update whose offset is the
switch time and whose period (:data:`ONE_SHOT_PERIOD_S`) outlasts any run, plus an
initialization event so that a run started after the switch time starts switched. The
simulator stops exactly at the switch time, as it does at any discrete event.

**Values in the context.** What a built closed loop fixes is only which faults exist and
when the switches happen (:func:`fault_structure`); the magnitudes (payload mass, link mass
scale, the friction values) are context values that :meth:`PlantFaults.write` sets, so
one diagram serves every value of them (a Monte Carlo worker's ``--vary``).

Picking up (``payload_time_s > 0``) is exact, not a smoothed approximation. A
``MultibodyPlant`` parameter (the payload's mass) cannot be changed from another system,
so the payload is welded with its full mass from the start and, until the pick-up,
:class:`PayloadPickup` applies the generalized force that cancels its effect exactly:
with ``a_0`` the acceleration of the arm without payload under the same actuation and
applied forces (the forward dynamics of the plant in a private context whose payload
mass is 0),

.. math::
    \tau_{cancel} = ID_m(q, v, a_0) - ID_0(q, v, a_0),

where ``ID_m``/``ID_0`` are the plant's inverse dynamics with payload mass ``m``/``0``,
force elements (gravity, joint damping) included. Every term that does not involve the
payload (joint damping, rotor inertia, the links) cancels in the difference, so the
plant's acceleration with the payload plus ``tau_cancel`` is ``a_0`` to round-off. The
force depends on the actuation (direct feedthrough from the plant's actuation input
source) but not on the plant's acceleration, so there is no algebraic loop. It needs a
continuous plant (``time_step = 0``): the discrete plant's step is not an acceleration solve.
"""

import dataclasses

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.tree import FixedOffsetFrame, MultibodyForces, SpatialInertia, UnitInertia
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.primitives import Adder
from safl.systems.sim_to_real.config import FaultConfig, validate_faults

#: the FaultConfig fields that are context values of a built loop (:meth:`PlantFaults.write`);
#: the others (the switch times) are the offsets of its timed events
CONTEXT_FIELDS = (
    "payload_kg",
    "link_mass_scale",
    "coulomb_Nm",
    "coulomb_smoothing_rad_s",
    "friction_step_coulomb_Nm",
    "friction_step_viscous",
    "link_mass_spread",
    "link_mass_seed",
    "rotor_inertia_added_kgm2",
    "link_length_scale",
)

#: order of JointFriction's numeric parameter
_FRICTION_FIELDS = ("coulomb_Nm", "coulomb_smoothing_rad_s", "friction_step_coulomb_Nm", "friction_step_viscous")


def fault_structure(config: FaultConfig) -> FaultConfig:
    """What a closed loop built for ``config`` fixes: ``config`` with each context value
    (:data:`CONTEXT_FIELDS`) replaced by a placeholder that switches the same systems on
    (payload present or not, friction present or not, a mass scale or not) and the switch
    times kept. Two configs with equal structures can share one diagram."""
    return dataclasses.replace(
        config,
        payload_kg=1.0 if config.payload_kg > 0 else 0.0,
        link_mass_scale=1.0 if config.link_mass_scale == 1.0 else 2.0,
        coulomb_Nm=1.0 if config.coulomb_Nm > 0 else 0.0,
        coulomb_smoothing_rad_s=0.01,
        friction_step_coulomb_Nm=1.0 if config.friction_step_coulomb_Nm > 0 else 0.0,
        friction_step_viscous=1.0 if config.friction_step_viscous > 0 else 0.0,
        link_mass_spread=0.1 if config.link_mass_spread > 0 else 0.0,
        link_mass_seed=0,
        rotor_inertia_added_kgm2=1.0 if config.rotor_inertia_added_kgm2 > 0 else 0.0,
        link_length_scale=1.0 if config.link_length_scale == 1.0 else 2.0,
    )


def link_mass_factors(config: FaultConfig, num_bodies: int) -> np.ndarray:
    """The per-link factors ``1 + link_mass_spread * u_k``, ``u_k ~ U[-1, 1]`` seeded by
    ``link_mass_seed`` (``num_bodies``,); all ones when the spread is 0."""
    if config.link_mass_spread == 0.0:
        return np.ones(num_bodies)
    u = np.random.default_rng([int(config.link_mass_seed), 0x11AA]).uniform(-1.0, 1.0, num_bodies)
    return 1.0 + float(config.link_mass_spread) * u


#: radius of the payload sphere [m] (its inertia; the mass is payload_kg)
PAYLOAD_RADIUS_M = 0.02

#: Period [s] of the one-shot switch events (longer than any run: fires once, at its offset).
ONE_SHOT_PERIOD_S = 1e9


def _declare_switch(system: LeafSystem, name: str, t_switch: float):
    """Declares a discrete state ``name`` (one entry: 0 before ``t_switch``, 1 from it on)
    flipped by a one-shot event at ``t_switch`` and set right at initialization. Returns
    the state's index."""
    index = system.DeclareDiscreteState(BasicVector([0.0]))
    system.DeclareStateOutputPort(name, index)

    def at_switch(context, discrete_state):
        discrete_state.get_mutable_vector(index).SetAtIndex(0, 1.0)

    def at_start(context, discrete_state):
        discrete_state.get_mutable_vector(index).SetAtIndex(0, 1.0 if context.get_time() >= t_switch else 0.0)

    system.DeclarePeriodicDiscreteUpdateEvent(ONE_SHOT_PERIOD_S, t_switch, at_switch)
    system.DeclareInitializationDiscreteUpdateEvent(at_start)
    return index


class JointFriction(LeafSystem):
    """Smoothed Coulomb friction and a friction step, as generalized forces.

    Ports: input ``state`` (plant state ``[q; v]``), output ``generalized_force``
    ``(nv,)`` [N m], nonzero on ``v_index`` only; with a friction step also the output
    ``stepped`` (its discrete state: 0 before ``friction_step_time_s``, 1 from it on).
    Numeric parameter: ``[coulomb_Nm, coulomb_smoothing_rad_s, friction_step_coulomb_Nm,
    friction_step_viscous]``, by default ``config``'s (:meth:`set_values`).
    """

    def __init__(self, num_positions: int, num_velocities: int, v_index, config: FaultConfig):
        LeafSystem.__init__(self)
        validate_faults(config)
        self.nq, self.nv = int(num_positions), int(num_velocities)
        self.v_index = np.asarray(v_index, dtype=int)
        self.config = config
        self._values = self.DeclareNumericParameter(BasicVector([float(getattr(config, f)) for f in _FRICTION_FIELDS]))
        self._in = self.DeclareVectorInputPort("state", self.nq + self.nv)
        self._out = self.DeclareVectorOutputPort("generalized_force", self.nv, self._calc)
        self._stepped = None
        if config.friction_step_time_s > 0:
            self._stepped = _declare_switch(self, "stepped", config.friction_step_time_s)

    def get_input_port_state(self):
        """Input: the plant's state ``[q; v]``."""
        return self._in

    def get_output_port_generalized_force(self):
        """Output: the friction as generalized forces, one per plant velocity [N m]."""
        return self._out

    def set_values(self, context, config: FaultConfig) -> None:
        """Sets the friction values of ``config`` in this system's ``context``."""
        validate_faults(config)
        context.get_mutable_numeric_parameter(self._values).SetFromVector(
            [float(getattr(config, f)) for f in _FRICTION_FIELDS]
        )

    def friction(self, v: np.ndarray, stepped: bool, values=None) -> np.ndarray:
        """Friction torque on the driven joints at joint rates ``v`` [rad/s], before
        (``stepped = False``) or after the friction step; ``values``: the numeric parameter
        (default: the constructor's ``config``)."""
        if values is None:
            values = [getattr(self.config, f) for f in _FRICTION_FIELDS]
        Fc, v_s, step_Fc, step_b = values
        b = 0.0
        if stepped:
            Fc += step_Fc
            b += step_b
        return -Fc * np.tanh(v / v_s) - b * v

    def is_stepped(self, context) -> bool:
        """Whether the friction step has happened in ``context`` (this system's)."""
        return self._stepped is not None and context.get_discrete_state(self._stepped).GetAtIndex(0) > 0.5

    def _calc(self, context, output):
        x = self._in.Eval(context)
        v = x[self.nq :][self.v_index]
        out = np.zeros(self.nv)
        out[self.v_index] = self.friction(
            v, self.is_stepped(context), context.get_numeric_parameter(self._values).get_value()
        )
        output.SetFromVector(out)


class PayloadPickup(LeafSystem):
    """Cancels a welded payload exactly until ``t_pick`` (module docstring, "Picking up").

    Args:
        plant: the finalized continuous plant that holds ``payload`` (with its mass).
        payload: the payload body.
        t_pick: pick-up time [s], > 0.

    Ports: inputs ``state`` (plant state ``[q; v]``), ``actuation`` (the plant's actuation
    input, ``(num_actuated_dofs,)``) and ``applied_generalized_force`` (the other
    generalized forces applied to the plant, ``(nv,)`` [N m]; may be left unconnected =
    zero); output ``generalized_force`` ``(nv,)`` [N m] (``tau_cancel`` before ``t_pick``,
    zero from it on) and ``picked`` (the switch state). Numeric parameter: ``[payload_kg]``,
    by default the payload's default mass; it must equal the payload's mass in the plant's
    context (:meth:`PlantFaults.write` sets both).
    """

    def __init__(self, plant, payload, t_pick: float):
        LeafSystem.__init__(self)
        if plant.time_step() > 0:
            raise ValueError(
                f"faults.payload_time_s: a pick-up needs a continuous plant (robot.time_step = 0), "
                f"got time_step = {plant.time_step()}"
            )
        if not (np.isfinite(t_pick) and t_pick > 0):
            raise ValueError(f"faults.payload_time_s: must be a finite value > 0 for a pick-up, got {t_pick}")
        self.plant = plant
        self.payload = payload
        self.t_pick = float(t_pick)
        nq, nv, nu = plant.num_positions(), plant.num_velocities(), plant.num_actuated_dofs()
        self._ctx_held = plant.CreateDefaultContext()  # payload with its mass (the parameter's, set per call)
        self._mass = self.DeclareNumericParameter(BasicVector([payload.default_mass()]))
        self._ctx_free = plant.CreateDefaultContext()
        payload.SetMass(self._ctx_free, 0.0)  # the arm without payload
        self._forces_held = MultibodyForces(plant)
        self._forces_free = MultibodyForces(plant)
        self._in_state = self.DeclareVectorInputPort("state", nq + nv)
        self._in_u = self.DeclareVectorInputPort("actuation", nu)
        self._in_f = self.DeclareVectorInputPort("applied_generalized_force", nv)
        self._out = self.DeclareVectorOutputPort("generalized_force", nv, self._calc)
        self._picked = _declare_switch(self, "picked", self.t_pick)

    def get_input_port_state(self):
        """Input: the plant's state ``[q; v]``."""
        return self._in_state

    def get_input_port_actuation(self):
        """Input: the plant's actuation (the same signal the plant receives) [N m]."""
        return self._in_u

    def get_input_port_applied_generalized_force(self):
        """Input: the other generalized forces applied to the plant (e.g. friction) [N m]."""
        return self._in_f

    def get_output_port_generalized_force(self):
        """Output: the generalized force that cancels the payload until the pick-up, zero after [N m]."""
        return self._out

    def is_picked(self, context) -> bool:
        """Whether the payload has been picked up in ``context`` (this system's)."""
        return context.get_discrete_state(self._picked).GetAtIndex(0) > 0.5

    def set_mass(self, context, payload_kg: float) -> None:
        """Sets the payload mass [kg] (> 0) in this system's ``context``."""
        if not (np.isfinite(payload_kg) and payload_kg > 0):
            raise ValueError(f"faults.payload_kg: must be a finite value > 0 for a pick-up, got {payload_kg}")
        context.get_mutable_numeric_parameter(self._mass).SetAtIndex(0, float(payload_kg))

    def cancelling_force(
        self, x: np.ndarray, u: np.ndarray, f: np.ndarray, payload_kg: float | None = None
    ) -> np.ndarray:
        """``tau_cancel`` (nv,) [N m] at plant state ``x``, actuation ``u`` and applied
        generalized force ``f``, for a payload of ``payload_kg`` (default: its default mass)."""
        plant, free, held = self.plant, self._ctx_free, self._ctx_held
        m = self.payload.default_mass() if payload_kg is None else float(payload_kg)
        if self.payload.get_mass(held) != m:
            self.payload.SetMass(held, m)
        plant.SetPositionsAndVelocities(free, x)
        plant.SetPositionsAndVelocities(held, x)
        plant.get_actuation_input_port().FixValue(free, u)
        plant.get_applied_generalized_force_input_port().FixValue(free, f)
        nq = plant.num_positions()
        a0 = plant.EvalTimeDerivatives(free).CopyToVector()[nq:]  # arm without payload
        # CalcInverseDynamics leaves out the force elements (gravity, joint damping):
        # pass them in, or the payload's weight would not be cancelled
        plant.CalcForceElementsContribution(held, self._forces_held)
        plant.CalcForceElementsContribution(free, self._forces_free)
        return plant.CalcInverseDynamics(held, a0, self._forces_held) - plant.CalcInverseDynamics(
            free, a0, self._forces_free
        )

    def _calc(self, context, output):
        if self.is_picked(context):
            output.SetFromVector(np.zeros(self.plant.num_velocities()))
            return
        f = self._in_f.Eval(context) if self._in_f.HasValue(context) else np.zeros(self.plant.num_velocities())
        output.SetFromVector(
            self.cancelling_force(
                self._in_state.Eval(context),
                self._in_u.Eval(context),
                f,
                context.get_numeric_parameter(self._mass).GetAtIndex(0),
            )
        )


def _source_of(builder, input_port):
    """The output port connected to ``input_port`` in ``builder`` (``None`` if none)."""
    key = (input_port.get_system(), input_port.get_index())
    for (system, index), (src, out_index) in builder.connection_map().items():
        if system is key[0] and index == key[1]:
            return src.get_output_port(out_index)
    return None


class PlantFaults:
    """Applies a :class:`FaultConfig` to a plant while the closed loop is built.

    Use: ``add_planar_arm(plant, variant, link_mass_scale=config.link_mass_scale)``;
    ``faults = PlantFaults(config)``; ``faults.add_bodies(plant, arm)`` before
    ``plant.Finalize()``; ``faults.connect(builder, plant, arm)`` after the plant's
    actuation input is connected. Everything is then in the diagram (module docstring).
    """

    def __init__(self, config: FaultConfig, built_link_mass_scale: float | None = None):
        validate_faults(config)
        self.config = config
        #: the link-mass scale of the plant's default masses (the planar arms scale their file:
        #: ``config.link_mass_scale``; an arm loaded as shipped: 1, scaled in the context by
        #: :meth:`write`, see :attr:`needs_write`)
        self.built_link_mass_scale = config.link_mass_scale if built_link_mass_scale is None else built_link_mass_scale
        self.payload = None
        self.friction = None
        self.pickup = None
        self._links = []  # the arm's bodies (their default masses are at the built link_mass_scale)
        self._instance = None  # the arm's model instance (its joint actuators: rotor inertia)

    def add_bodies(self, plant, arm) -> None:
        """Adds the payload body to the un-finalized ``plant`` (call before ``Finalize``)."""
        c = self.config
        self._links = [plant.get_body(b) for b in plant.GetBodyIndices(arm.model_instance)]
        self._instance = arm.model_instance  # its actuators (rotor inertia) are read by write()
        if c.payload_kg > 0:
            M = SpatialInertia(c.payload_kg, np.zeros(3), UnitInertia.SolidSphere(PAYLOAD_RADIUS_M))
            self.payload = plant.AddRigidBody("payload", arm.model_instance, M)
            plant.WeldFrames(arm.end_effector_frame, self.payload.body_frame(), RigidTransform(arm.p_EP))

    def connect(self, builder, plant, arm) -> None:
        """Adds the friction and payload systems to ``builder`` and connects them to the plant's generalized-force
        input."""
        c = self.config
        forces = []
        if c.has_friction():
            self.friction = builder.AddNamedSystem(
                "joint_friction",
                JointFriction(
                    plant.num_positions(), plant.num_velocities(), [j.velocity_start() for j in arm.joints], c
                ),
            )
            builder.Connect(plant.get_state_output_port(), self.friction.get_input_port_state())
            forces.append(self.friction.get_output_port_generalized_force())
        if self.payload is not None and c.payload_time_s > 0:
            u_source = _source_of(builder, plant.get_actuation_input_port())
            if u_source is None:
                raise ValueError(
                    "faults.payload_time_s: the plant's actuation input must be connected before PlantFaults.connect"
                )
            self.pickup = builder.AddNamedSystem("payload_pickup", PayloadPickup(plant, self.payload, c.payload_time_s))
            builder.Connect(plant.get_state_output_port(), self.pickup.get_input_port_state())
            builder.Connect(u_source, self.pickup.get_input_port_actuation())
            if self.friction is not None:
                builder.Connect(
                    self.friction.get_output_port_generalized_force(),
                    self.pickup.get_input_port_applied_generalized_force(),
                )
            forces.append(self.pickup.get_output_port_generalized_force())
        if len(forces) == 1:
            builder.Connect(forces[0], plant.get_applied_generalized_force_input_port())
        elif forces:
            total = builder.AddNamedSystem("fault_forces", Adder(len(forces), plant.num_velocities()))
            for k, port in enumerate(forces):
                builder.Connect(port, total.get_input_port(k))
            builder.Connect(total.get_output_port(), plant.get_applied_generalized_force_input_port())

    @property
    def needs_write(self) -> bool:
        """Whether the plant's defaults miss a fault value (a spatial arm's scaled link masses, set
        in the context): the run must call :meth:`write` on every new context."""
        c = self.config
        return (
            self.built_link_mass_scale != c.link_mass_scale
            or c.link_mass_spread > 0
            or c.rotor_inertia_added_kgm2 > 0
            or c.link_length_scale != 1.0
        )

    def write(self, root_context, plant, config: FaultConfig) -> None:
        """Sets the context values of ``config`` (:data:`CONTEXT_FIELDS`) in ``root_context``
        (a context of the diagram holding ``plant`` and these systems): the link masses and
        the payload mass in the plant's context, the friction values and the pick-up's mass
        in theirs. ``config`` must have the structure this loop was built for.

        Raises:
            ValueError: another structure (:func:`fault_structure`: a fault switched on or
                off, or another switch time); the message names the field.
        """
        validate_faults(config)
        built, wanted = fault_structure(self.config), fault_structure(config)
        if built != wanted:
            field = next(
                f.name for f in dataclasses.fields(FaultConfig) if getattr(built, f.name) != getattr(wanted, f.name)
            )
            raise ValueError(
                f"faults.{field}: this closed loop was built with {field} = "
                f"{getattr(self.config, field)!r}, which fixes its structure; got {getattr(config, field)!r} "
                f"(build a new closed loop)"
            )
        pc = plant.GetMyMutableContextFromRoot(root_context)
        factor = config.link_mass_scale / self.built_link_mass_scale
        per_link = link_mass_factors(config, len(self._links))
        for body, f_k in zip(self._links, per_link):  # every arm link: a denser link of the same shape
            body.SetMass(pc, body.default_mass() * factor * f_k)
        indices = [] if self._instance is None else plant.GetJointActuatorIndices(self._instance)
        actuators = [plant.get_joint_actuator(a) for a in indices]
        if config.rotor_inertia_added_kgm2 > 0 and any(a.default_gear_ratio() == 0 for a in actuators):
            raise ValueError("faults.rotor_inertia_added_kgm2: needs a non-zero gear ratio on every actuator")
        if config.link_length_scale != 1.0 or self.config.link_length_scale != 1.0:
            self._scale_link_lengths(plant, pc, config.link_length_scale)
        for a in actuators:  # I_r + added / rho^2: the reflected inertia rho^2 I_r grows by the added value
            a.SetRotorInertia(
                pc, a.default_rotor_inertia() + config.rotor_inertia_added_kgm2 / a.default_gear_ratio() ** 2
            )
        if self.payload is not None:
            self.payload.SetMass(pc, config.payload_kg)
        if self.friction is not None:
            self.friction.set_values(self.friction.GetMyMutableContextFromRoot(root_context), config)
        if self.pickup is not None:
            self.pickup.set_mass(self.pickup.GetMyMutableContextFromRoot(root_context), config.payload_kg)

    def _scale_link_lengths(self, plant, plant_context, scale: float) -> None:
        """Sets ``X_PF`` of every joint's parent-side :class:`FixedOffsetFrame` in the arm (the
        one on the world excepted) to its default rotation and ``scale`` times its default
        translation, in ``plant_context``."""
        default = plant.CreateDefaultContext()
        world = plant.world_body().index()
        for index in plant.GetJointIndices(self._instance):
            frame = plant.get_joint(index).frame_on_parent()
            if frame.body().index() == world or not isinstance(frame, FixedOffsetFrame):
                continue
            X = frame.GetPoseInParentFrame(default)
            frame.SetPoseInParentFrame(plant_context, RigidTransform(X.rotation(), scale * X.translation()))
