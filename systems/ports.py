"""The port interface shared by every task-space controller of safl.

Each controller (continuous ``TaskSpaceController``, ``SampledTaskSpaceController``,
the computed-torque reference) declares the same named ports and keeps their handles in
the attributes below; this mixin gives them the Drake-style accessors, so that a
scenario can swap controllers by name.

Inputs: ``estimated_state`` (plant ``[q; v]``), ``desired_trajectory``
(``[x_d; xdot_d; xddot_d]``). Outputs: ``actuation``, ``task_error``, ``r``,
``task_position``, ``estimates``, ``squared_norms`` (``[|e|^2, |tau|^2]``), ``sigma_min``.
"""

from __future__ import annotations

import numpy as np

from safl.systems.projection import BoxBounds


#: (attribute, port name, is input) of the shared interface.
PORTS = (("_state_port", "estimated_state", True), ("_desired_port", "desired_trajectory", True),
         ("_actuation_port", "actuation", False), ("_error_port", "task_error", False),
         ("_r_port", "r", False), ("_x_port", "task_position", False),
         ("_estimates_port", "estimates", False), ("_norms_port", "squared_norms", False),
         ("_sigma_port", "sigma_min", False))


class TaskSpacePorts:
    """Accessors for the ports a task-space controller stores as ``self._*_port``."""

    def _keep_port_handles_by_name(self) -> None:
        """Sets the ``_*_port`` handles from the ports' names (for a ``Diagram`` that
        exports the interface of an inner controller)."""
        for attr, name, is_input in PORTS:
            setattr(self, attr, self.GetInputPort(name) if is_input else self.GetOutputPort(name))

    def get_input_port_estimated_state(self):
        return self._state_port

    def get_input_port_desired_trajectory(self):
        return self._desired_port

    def get_output_port_actuation(self):
        return self._actuation_port

    def get_output_port_task_error(self):
        return self._error_port

    def get_output_port_r(self):
        return self._r_port

    def get_output_port_task_position(self):
        return self._x_port

    def get_output_port_estimates(self):
        return self._estimates_port

    def get_output_port_squared_norms(self):
        return self._norms_port

    def get_output_port_sigma_min(self):
        return self._sigma_port


def combined_bounds(*parts: BoxBounds | None) -> BoxBounds | None:
    """The outer set and layers of a state made of the given parts (``None`` parts own no
    bounded state); ``None`` when no part has bounds."""
    parts = [b for b in parts if b is not None]
    if not parts:
        return None
    return BoxBounds(np.concatenate([b.lower for b in parts]), np.concatenate([b.upper for b in parts]),
                     np.concatenate([b.layer for b in parts]))


class LawCompensatorPorts(TaskSpacePorts):
    """Shared parts of the controllers composed of a law and a compensator (the continuous
    ``TaskSpaceController`` and the ``SampledTaskSpaceController``): the optional
    ``measured_task_state`` input and the estimate vector ``[compensator; law]``."""

    def _set_up_parts(self, kinematics, law, compensator, K_r, seed: int,
                      initial_estimates: np.ndarray | None) -> None:
        """Stores the parts, checks ``K_r`` (shape ``(n,)``, positive) and sets the default
        estimates ``_x0``: ``initial_estimates`` if given, else drawn from ``seed``."""
        self.kinematics = kinematics
        self.law = law
        self.compensator = compensator
        n = kinematics.num_joints
        K_r = np.asarray(K_r, dtype=float)
        if K_r.shape != (n,) or np.any(K_r <= 0):
            raise ValueError(f"K_r: need {n} positive entries, got {K_r}")
        self.K_r = K_r
        self.num_joints = n
        self.num_task = kinematics.num_task
        self._nc = compensator.num_states
        self._nl = law.num_states
        self.num_estimates = self._nc + self._nl
        if initial_estimates is None:
            rng = np.random.default_rng(seed)
            initial_estimates = np.concatenate([compensator.initial_state(rng), law.initial_state()])
        x0 = np.asarray(initial_estimates, dtype=float).reshape(-1)
        if x0.shape != (self.num_estimates,):
            raise ValueError(f"initial_estimates: expected shape ({self.num_estimates},), got {x0.shape}")
        self._x0 = x0.copy()

    def get_input_port_measured_task_state(self):
        """The optional ``measured_task_state`` input (``measured_task_input=True`` only)."""
        if self._task_port is None:
            raise ValueError(f"measured_task_state: controller '{self.get_name()}' was built without "
                             f"measured_task_input=True")
        return self._task_port

    def initial_estimates(self) -> np.ndarray:
        """The default estimates ``[compensator state; law state]`` (drawn from the seed at
        construction, or given)."""
        return self._x0.copy()

    def estimate_bounds(self) -> BoxBounds | None:
        """The projection's outer set and layers for the whole estimate vector, if any."""
        return combined_bounds(self.compensator.bounds(), self.law.bounds())
