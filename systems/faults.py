"""Model-mismatch faults, applied to the plant only (the controller's config is untouched).

``FaultConfig`` (the scenario's ``faults`` field) switches on, each independently:

- a **payload** of ``payload_kg`` at the end-effector point, a solid sphere of radius
  ``PAYLOAD_RADIUS_M`` welded to the end-effector frame; present from the start
  (``payload_time_s = 0``) or picked up at ``payload_time_s`` (its mass parameter is 0
  until then and is set between two simulator steps; the state is continuous across the
  switch, i.e. the payload is caught at the end-effector's velocity);
- **scaled link masses**: every arm link moved by the driven joints gets mass
  ``link_mass_scale * m`` with its centre of mass and unit inertia unchanged (a denser
  link of the same shape: its rotational inertia scales too); the rotor's reflected
  inertia is a property of the actuator and is not scaled;
- **smoothed Coulomb friction** on every driven joint, applied through the plant's
  generalized-force input: ``tau_f = -F_c tanh(v / v_s)`` with ``F_c = coulomb_Nm`` and
  ``v_s = coulomb_smoothing_rad_s``;
- a **step change in friction** at ``friction_step_time_s`` (> 0 switches it on): from
  then on ``friction_step_coulomb_Nm`` is added to ``F_c`` and ``friction_step_viscous``
  [N m s/rad] of viscous friction ``-b v`` to the URDF's joint damping.
"""


import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.tree import SpatialInertia, UnitInertia
from pydrake.systems.framework import LeafSystem

from safl.systems.config import FaultConfig, validate_faults

PAYLOAD_RADIUS_M = 0.02


class JointFriction(LeafSystem):
    """Smoothed Coulomb friction and a friction step, as generalized forces.

    Ports: input ``state`` (plant state ``[q; v]``), output ``generalized_force``
    ``(nv,)`` [N m], nonzero on ``v_index`` only.
    """

    def __init__(self, num_positions: int, num_velocities: int, v_index, config: FaultConfig):
        LeafSystem.__init__(self)
        validate_faults(config)
        self.nq, self.nv = int(num_positions), int(num_velocities)
        self.v_index = np.asarray(v_index, dtype=int)
        self.config = config
        self._in = self.DeclareVectorInputPort("state", self.nq + self.nv)
        self._out = self.DeclareVectorOutputPort("generalized_force", self.nv, self._calc)

    def get_input_port_state(self):
        return self._in

    def get_output_port_generalized_force(self):
        return self._out

    def friction(self, v: np.ndarray, t: float) -> np.ndarray:
        """Friction torque on the driven joints at joint rates ``v`` [rad/s] and time ``t``."""
        c = self.config
        Fc, b = c.coulomb_Nm, 0.0
        if c.friction_step_time_s > 0 and t >= c.friction_step_time_s:
            Fc += c.friction_step_coulomb_Nm
            b += c.friction_step_viscous
        return -Fc * np.tanh(v / c.coulomb_smoothing_rad_s) - b * v

    def _calc(self, context, output):
        x = self._in.Eval(context)
        v = x[self.nq:][self.v_index]
        out = np.zeros(self.nv)
        out[self.v_index] = self.friction(v, context.get_time())
        output.SetFromVector(out)


class PlantFaults:
    """Applies a :class:`FaultConfig` to a plant while the closed loop is built.

    Use: ``faults = PlantFaults(config)``; ``faults.add_bodies(plant, arm)`` before
    ``plant.Finalize()``; ``faults.connect(builder, plant, arm)`` after it. Then
    ``initial_actions`` (callables of the root context, run before ``Initialize``) and
    ``timed_actions`` (``(t, callable)``, run when the simulation reaches ``t``) carry the
    parameter changes to :func:`safl.systems.closed_loop.simulate`.
    """

    def __init__(self, config: FaultConfig):
        validate_faults(config)
        self.config = config
        self.payload = None
        self.friction = None
        self.initial_actions = []
        self.timed_actions = []

    def add_bodies(self, plant, arm) -> None:
        c = self.config
        if c.payload_kg > 0:
            M = SpatialInertia(c.payload_kg, np.zeros(3), UnitInertia.SolidSphere(PAYLOAD_RADIUS_M))
            self.payload = plant.AddRigidBody("payload", arm.model_instance, M)
            plant.WeldFrames(arm.end_effector_frame, self.payload.body_frame(), RigidTransform(arm.p_EP))

    def moving_links(self, plant, arm):
        """The arm's link bodies moved by the driven joints (not the payload)."""
        bodies = plant.GetBodiesKinematicallyAffectedBy([j.index() for j in arm.joints])
        out = []
        for bi in bodies:
            body = plant.get_body(bi)
            if body.model_instance() == arm.model_instance and body.name().startswith("link"):
                out.append(body)
        return out

    def connect(self, builder, plant, arm) -> None:
        c = self.config
        if c.link_mass_scale != 1.0:
            links = self.moving_links(plant, arm)

            def scale_masses(root_context, plant=plant, links=links, s=c.link_mass_scale):
                pc = plant.GetMyMutableContextFromRoot(root_context)
                for body in links:
                    M0 = body.default_spatial_inertia()
                    body.SetSpatialInertiaInBodyFrame(
                        pc, SpatialInertia(s * M0.get_mass(), M0.get_com(), M0.get_unit_inertia()))

            self.initial_actions.append(scale_masses)
        if self.payload is not None and c.payload_time_s > 0:
            body = self.payload

            def drop(root_context, plant=plant, body=body):
                body.SetMass(plant.GetMyMutableContextFromRoot(root_context), 0.0)

            def pick_up(root_context, plant=plant, body=body, m=c.payload_kg):
                body.SetMass(plant.GetMyMutableContextFromRoot(root_context), m)

            self.initial_actions.append(drop)
            self.timed_actions.append((c.payload_time_s, pick_up))
        if c.has_friction():
            self.friction = builder.AddNamedSystem(
                "joint_friction", JointFriction(plant.num_positions(), plant.num_velocities(),
                                                [j.velocity_start() for j in arm.joints], c))
            builder.Connect(plant.get_state_output_port(), self.friction.get_input_port_state())
            builder.Connect(self.friction.get_output_port_generalized_force(),
                            plant.get_applied_generalized_force_input_port())
