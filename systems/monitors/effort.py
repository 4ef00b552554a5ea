"""Effort beyond gravity compensation: ``||tau - g(q)||^2`` as a Drake system (analysis only).

On the paper's arm ``int ||tau||^2 dt`` is dominated by holding the links up against gravity
(the same ~290 N^2 m^2 s in every row of Table II), so it cannot tell the controllers apart
or serve to match their effort. The effort *beyond* gravity compensation,

.. math::  \\int_0^T \\lVert \\tau - g(q) \\rVert^2 \\, dt ,

with ``g(q)`` the plant's gravity torque on the driven joints, removes that common part.
``g(q)`` is the torque that holds the arm still at ``q``: in the paper's convention
``M qdd + C qd + G + F qd = tau`` it is ``G(q)``. Drake's
``MultibodyPlant.CalcGravityGeneralizedForces`` returns the generalized force that gravity
exerts *on* the system, i.e. ``-G(q)``, so ``g(q) = -CalcGravityGeneralizedForces``.

:class:`EffortBeyondGravity` reads the plant's gravity model, so it belongs to the analysis
side of a diagram (a metric), never to a controller. Feed its output into an ``Integrator``
to integrate it under the simulator's error control (:func:`connect_effort_beyond_gravity`).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Joint
from pydrake.systems.framework import BasicVector, Context, DiagramBuilder, LeafSystem, OutputPort


class EffortBeyondGravity(LeafSystem):
    """``||tau - g(q)||^2`` [N^2 m^2] for the torques ``tau`` applied to ``joints``.

    Input ports:
        ``plant_state``: the plant's state ``[q; v]``, shape ``(nq + nv,)``.
        ``applied_torque``: ``tau`` on ``joints`` in their order [N m], shape ``(n,)``.

    Output ports:
        ``squared_effort_beyond_gravity``: ``||tau - g(q)||^2``, shape ``(1,)``.
        ``gravity_torque``: ``g(q)`` on ``joints`` [N m], shape ``(n,)`` (the torque that holds
            the arm still at ``q``; ``-CalcGravityGeneralizedForces``).

    Args:
        plant: a finalized continuous or discrete ``MultibodyPlant`` (its gravity field is read).
        joints: the driven single-DOF joints, in torque order.

    Raises:
        ValueError: unfinalized plant, no joints, or a joint that is not single-DOF.
    """

    def __init__(self, plant: MultibodyPlant, joints: Sequence[Joint]):
        LeafSystem.__init__(self)
        if not isinstance(plant, MultibodyPlant) or not plant.is_finalized():
            raise ValueError("plant: need a finalized MultibodyPlant")
        joints = list(joints)
        if not joints:
            raise ValueError("joints: need at least one driven joint")
        for j in joints:
            if j.num_velocities() != 1:
                raise ValueError(f"joints: '{j.name()}' has {j.num_velocities()} velocities; need single-DOF joints")
        self._plant = plant
        self._plant_context = plant.CreateDefaultContext()  # private scratch context (positions only)
        self._nq = plant.num_positions()
        self._vi = np.array([j.velocity_start() for j in joints], dtype=int)
        n = len(joints)
        nx = plant.num_positions() + plant.num_velocities()
        self._state_port = self.DeclareVectorInputPort("plant_state", nx)
        self._tau_port = self.DeclareVectorInputPort("applied_torque", n)
        self._g_port = self.DeclareVectorOutputPort("gravity_torque", n, self._calc_gravity)
        self._e_port = self.DeclareVectorOutputPort("squared_effort_beyond_gravity", 1, self._calc_squared)

    def get_input_port_plant_state(self):
        """Input: the plant's state ``[q; v]``."""
        return self._state_port

    def get_input_port_applied_torque(self):
        """Input: the torques applied to the joints, shape ``(n,)`` [N m]."""
        return self._tau_port

    def get_output_port_gravity_torque(self) -> OutputPort:
        """Output: ``g(q)``, the torque that holds the arm still, shape ``(n,)`` [N m]."""
        return self._g_port

    def get_output_port_squared_effort_beyond_gravity(self) -> OutputPort:
        """Output: ``||tau - g(q)||^2`` [N^2 m^2]."""
        return self._e_port

    def gravity_torque(self, q: np.ndarray) -> np.ndarray:
        """``g(q)`` on the driven joints [N m], shape ``(n,)``, for the plant positions ``q``."""
        self._plant.SetPositions(self._plant_context, q)
        return -self._plant.CalcGravityGeneralizedForces(self._plant_context)[self._vi]

    def _calc_gravity(self, context: Context, output: BasicVector) -> None:
        x = self._state_port.Eval(context)
        output.SetFromVector(self.gravity_torque(x[: self._nq]))

    def _calc_squared(self, context: Context, output: BasicVector) -> None:
        x = self._state_port.Eval(context)
        d = self._tau_port.Eval(context) - self.gravity_torque(x[: self._nq])
        output.SetAtIndex(0, float(d @ d))


def connect_effort_beyond_gravity(
    builder: DiagramBuilder,
    plant: MultibodyPlant,
    joints: Sequence[Joint],
    torque_port,
    name: str = "effort_beyond_gravity",
) -> EffortBeyondGravity:
    """Adds an :class:`EffortBeyondGravity` to ``builder`` fed by ``plant``'s state and by
    ``torque_port`` (the controller's torque on ``joints``), and returns it. Connect its
    ``squared_effort_beyond_gravity`` output to an ``Integrator`` (e.g. one more entry of the
    closed loop's quadrature) to get ``int ||tau - g(q)||^2 dt`` [N^2 m^2 s]."""
    system = builder.AddNamedSystem(name, EffortBeyondGravity(plant, joints))
    builder.Connect(plant.get_state_output_port(), system.get_input_port_plant_state())
    builder.Connect(torque_port, system.get_input_port_applied_torque())
    return system


def effort_beyond_gravity_from_log(
    plant: MultibodyPlant, joints: Sequence[Joint], t: np.ndarray, q_full: np.ndarray, tau: np.ndarray
) -> float:
    """``int ||tau - g(q)||^2 dt`` by the trapezoid rule over logged samples (a post-hoc
    alternative to the in-diagram quadrature; less accurate between large integrator steps).

    Args:
        plant, joints: as for :class:`EffortBeyondGravity`.
        t: sample times [s], shape ``(N,)``.
        q_full: the plant's positions at ``t``, shape ``(N, nq)``.
        tau: the torques on ``joints`` at ``t`` [N m], shape ``(N, n)``.
    """
    system = EffortBeyondGravity(plant, joints)
    t = np.asarray(t, dtype=float)
    q_full = np.asarray(q_full, dtype=float)
    tau = np.asarray(tau, dtype=float)
    if q_full.shape != (t.size, plant.num_positions()) or tau.shape != (t.size, len(list(joints))):
        raise ValueError(
            f"q_full, tau: expected shapes ({t.size}, {plant.num_positions()}) and "
            f"({t.size}, {len(list(joints))}), got {q_full.shape} and {tau.shape}"
        )
    d = tau - np.array([system.gravity_torque(q) for q in q_full])
    f = np.einsum("ni,ni->n", d, d)
    return float(np.sum(np.diff(t) * 0.5 * (f[1:] + f[:-1])))
