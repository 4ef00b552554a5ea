"""Error dynamics along a run: ``e``, ``r`` and the uncertain term ``f`` of eqs. (12), (41),
(57), from the plant.

Nothing here calls the controller: ``f`` is computed from the plant's ``M, C, G, F`` and
kinematics (:class:`~safl.analysis.bounds.model_facts.PlantModel`). The estimated Jacobian and the
regressor of Section V are the controller's documented model (:class:`~safl.systems.control.uncertain.PlanarChain`,
read from the plant) and the projection is :func:`~safl.systems.control.projection.project`; the
errors, their derivatives and ``f`` are this module's.

The time derivative in ``f``
----------------------------
With ``u = xdot_d + alpha e`` and ``s = A^{-1} u`` (``A = J`` in (12), ``J_hat`` in (41)),

.. math::  \\dot s = A^{-1}\\big(\\ddot x_d + \\alpha \\dot e - \\dot A\\, s\\big), \\qquad
           \\dot e = \\dot x_d - J \\dot q \\quad (8)

since ``d(A^{-1})/dt = -A^{-1} Adot A^{-1}``. ``Jdot`` is the exact forward-mode autodiff
of the plant's Jacobian along ``qdot`` (checked against ``CalcBiasTranslationalAcceleration``,
which gives ``Jdot qdot``); ``J_hat_dot = dJ_hat/dq qdot + dJ_hat/dPhi Phi_hat_dot`` is
differentiated analytically from the planar-chain formula (:func:`estimated_jacobian_dot`).
No ``qddot`` enters: ``f`` is a function of the state and the desired trajectory.
Then ``f = M sdot + C s + G + F qdot`` (C from Christoffel symbols), and along a run
``M rdot = -C r - tau + f`` (11) holds with ``r = s - qdot`` (tested against Drake's
``qddot``).

Redundant case (57): ``s = J^+ u + (I - J^+ J) g(q)``; ``d(J^+)/dt`` is exact from ``Jdot``
and ``d/dt[(I - J^+ J) g(q)]`` along ``qdot`` is a 4th-order (Richardson) central
difference in ``q`` (``g`` is the subtask module's function of ``q``): this term is the
only approximate one (relative error ~1e-10 for the safl arms, measured in the tests).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from safl.analysis.bounds.model_facts import PlantModel, christoffel_coriolis
from safl.systems.control.projection import BoxBounds, project
from safl.systems.control.subtasks import make_objective
from safl.systems.control.uncertain import PlanarChain, planar_chain_from_plant
from safl.systems.tasks.kinematics import EndEffectorKinematics


def estimated_jacobian_dot(chain: PlanarChain, q, qdot, phi, phi_dot) -> np.ndarray:
    """``d/dt J_hat(q; Phi)`` for ``q, Phi`` moving with ``qdot, Phi_dot``, shape ``(2, s)``:
    the time derivative of :meth:`PlanarChain.jacobian` (column ``j = s_j sum_{k >= j}
    l_k [-sin th_k, cos th_k]``, ``th_k = th_k^0 + sum_{i <= k} s_i q_i``)."""
    th = chain.angles(q)
    om = np.cumsum(chain.signs * np.asarray(qdot))
    cols = np.vstack([-np.cos(th), -np.sin(th)]) * (np.asarray(phi) * om) + np.vstack(
        [-np.sin(th), np.cos(th)]
    ) * np.asarray(phi_dot)
    return np.cumsum(cols[:, ::-1], axis=1)[:, ::-1] * chain.signs


@dataclass
class ErrorState:
    """Errors and ``f`` at one state (all from the plant and this module's formulas).

    ``s`` is the reference joint velocity (``r = s - qdot``), ``sdot`` its time derivative,
    ``A`` the matrix whose transpose multiplies ``e`` in the torque (``J``, ``J_hat``).
    """

    e: np.ndarray
    edot: np.ndarray
    r: np.ndarray
    s: np.ndarray
    sdot: np.ndarray
    A: np.ndarray
    J: np.ndarray
    M: np.ndarray
    C: np.ndarray
    Mdot: np.ndarray
    G: np.ndarray
    f: np.ndarray
    x: np.ndarray
    xdot: np.ndarray
    extra: dict = field(default_factory=dict)


class Case:
    """How ``e``, ``r`` and ``f`` are formed for one law: ``known`` (7)-(12), ``uncertain``
    (37)-(41) or ``redundant`` (56)-(57).

    Args:
        model: the plant.
        alpha: diagonal of ``alpha``.
        law: ``"known"``, ``"uncertain"`` or ``"redundant"``.
        kinematic: the uncertain law's config (``Gamma_J``, box, layer) for (41)/(43).
        subtask_g: ``g(q)`` of (60) for the redundant law (see :func:`subtask_function`).
        true_lengths: the plant's link lengths (the true ``Phi_J``).
        phi_update_sign: ``+1`` for (43) as designed; ``-1`` assumes the flipped law (a
            negative control of the analysis).
    """

    def __init__(
        self,
        model: PlantModel,
        alpha,
        law: str = "known",
        kinematic=None,
        subtask_g: Callable | None = None,
        true_lengths=None,
        phi_update_sign: float = 1.0,
    ):
        if law not in ("known", "uncertain", "redundant"):
            raise ValueError(f"law: expected known, uncertain or redundant, got {law!r}")
        self.model = model
        self.alpha = np.asarray(alpha, float)
        self.law = law
        self.kinematic = kinematic
        self.subtask_g = subtask_g
        self.true_lengths = None if true_lengths is None else np.asarray(true_lengths, float)
        self.phi_update_sign = float(phi_update_sign)
        arm = model.arm
        self.chain = planar_chain_from_plant(model.plant, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes)
        if law == "uncertain":
            if kinematic is None:
                raise ValueError("kinematic: the uncertain case needs the kinematic adaptation config")
            self.Gamma_J = np.asarray(kinematic.Gamma_J, float)
            s = len(self.Gamma_J)
            self.l_bounds = BoxBounds.make(kinematic.l_min, kinematic.l_max, kinematic.layer, s, "kinematic_adaptation")
        if law == "redundant" and subtask_g is None:
            raise ValueError("subtask_g: the redundant case needs g(q) of (60)")

    # ---------------------------------------------------------------- (43)
    def phi_hat_dot(self, q, v, e, phi_hat):
        """``(Proj(-Gamma_J W_J^T e), -Gamma_J W_J^T e)``: (43) projected, and unprojected
        (times ``phi_update_sign``)."""
        raw = -self.phi_update_sign * self.Gamma_J * (self.chain.regressor(q, v).T @ e)  # (43)
        return project(phi_hat, raw, self.l_bounds), raw

    def null_space_term(self, q):
        """``(I - J^+ J) g(q)``, the subtask part of ``s`` in (56), shape ``(n,)``."""
        J = self.model.jacobian(q)
        Jp = J.T @ np.linalg.inv(J @ J.T)  # (54)
        return (np.eye(self.model.n) - Jp @ J) @ self.subtask_g(q)

    def null_space_term_rate(self, q, v, h: float = 1e-4):
        """``d/dt[(I - J^+ J) g](q)`` along ``qdot = v``: Richardson-extrapolated central difference."""
        d1 = (self.null_space_term(q + h * v) - self.null_space_term(q - h * v)) / (2 * h)
        d2 = (self.null_space_term(q + 0.5 * h * v) - self.null_space_term(q - 0.5 * h * v)) / h
        return (4.0 * d2 - d1) / 3.0

    def state(self, q, v, x_d, xd_d, xdd_d, law_state=None, law_state_dot=None) -> ErrorState:
        """:class:`ErrorState` at ``(q, qdot)`` for the desired ``x_d, xdot_d, xddot_d``.

        ``law_state`` is ``Phi_hat_J`` for the uncertain case; ``law_state_dot`` overrides
        its derivative (default: (43) with projection, computed here)."""
        m = self.model
        q, v = np.asarray(q, float), np.asarray(v, float)
        M, dM = m.mass_matrix_partials(q)
        C = christoffel_coriolis(dM, v)  # Property 2
        Mdot = dM @ v
        G = m.gravity(q)
        J, Jdot = m.jacobian_and_dot(q, v)
        x = m.task_position(q)
        xdot = J @ v
        e = x_d - x  # (7)
        edot = xd_d - xdot  # (8)
        u = xd_d + self.alpha * e
        udot = xdd_d + self.alpha * edot
        extra = {}
        if self.law == "known":
            A = J
            s = np.linalg.solve(J, u)  # J^{-1}(xdot_d + alpha e), (9)
            sdot = np.linalg.solve(J, udot - Jdot @ s)
        elif self.law == "uncertain":
            phi_hat = np.asarray(law_state, float)
            if law_state_dot is None:
                phi_dot, raw = self.phi_hat_dot(q, v, e, phi_hat)
            else:
                phi_dot = np.asarray(law_state_dot, float)
                raw = None
            A = self.chain.jacobian(q, phi_hat)  # J_hat (38)
            Adot = estimated_jacobian_dot(self.chain, q, v, phi_hat, phi_dot)
            s = np.linalg.solve(A, u)  # (37)
            sdot = np.linalg.solve(A, udot - Adot @ s)
            extra = {"phi_hat_dot": phi_dot, "phi_hat_dot_raw": raw, "W_J": self.chain.regressor(q, v)}
        else:
            JJt = J @ J.T
            Jp = J.T @ np.linalg.inv(JJt)  # (54)
            JJt_dot = Jdot @ J.T + J @ Jdot.T
            Jp_dot = Jdot.T @ np.linalg.inv(JJt) - Jp @ JJt_dot @ np.linalg.inv(JJt)
            A = J
            ng = self.null_space_term(q)
            s = Jp @ u + ng  # (56)
            sdot = Jp_dot @ u + Jp @ udot + self.null_space_term_rate(q, v)
            extra = {"J_pinv": Jp, "Ng": ng}
        r = s - v
        f = M @ sdot + C @ s + G + m.friction(v)  # (12), (41), (57)
        return ErrorState(
            e=e, edot=edot, r=r, s=s, sdot=sdot, A=A, J=J, M=M, C=C, Mdot=Mdot, G=G, f=f, x=x, xdot=xdot, extra=extra
        )


def chi_vector(st: ErrorState, x_d, xd_d, xdd_d) -> np.ndarray:
    """``chi = [x, xdot, x_d, xdot_d, xddot_d]`` (13)."""
    return np.concatenate([st.x, st.xdot, x_d, xd_d, xdd_d])


def case_for_scenario(
    scenario, model: PlantModel, *, gains=None, kinematic=None, subtask=None, phi_update_sign: float = 1.0
) -> Case:
    """The :class:`Case` of a scenario's law (the plant's true link lengths for (45)).

    ``gains``, ``kinematic`` and ``subtask`` override the scenario's (the analysis' *assumed*
    design); ``phi_update_sign = -1`` assumes the flipped (43)."""
    gains = scenario.gains if gains is None else gains
    law = scenario.law
    kinematic = getattr(law, "kinematic_adaptation", None) if kinematic is None else kinematic
    subtask = getattr(law, "subtask", None) if subtask is None else subtask
    g = subtask_function(subtask, model) if law.name == "redundant" else None
    return Case(
        model,
        gains.alpha,
        law.name,
        kinematic=kinematic if law.name == "uncertain" else None,
        subtask_g=g,
        true_lengths=model.arm.link_lengths,
        phi_update_sign=phi_update_sign,
    )


def subtask_function(subtask, model: PlantModel) -> Callable:
    """``g(q)`` of (60) for the subtask settings ``subtask`` (a
    :class:`~safl.systems.control.config.SubtaskConfig`): ``g = -k_s [J_s N]^T y_s`` with
    ``y_s = exp(-c_s psi)`` (61), ``J_s = -c_s y_s grad psi`` (62), ``N = I - J^+ J``, written
    here; only ``psi`` and its gradient (the secondary objective's *definition*) come from
    :mod:`safl.systems.control.subtasks`. The returned callable carries ``pieces(q) -> (y_s, J_s)``
    and ``k_s``."""
    arm = model.arm
    kin = EndEffectorKinematics(model.plant, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes)
    objective = make_objective(subtask.objective, kin, subtask.posture)
    k_s, c_s = float(subtask.k_s), float(subtask.c_s)

    def pieces(q):
        J = model.jacobian(q)
        psi, grad = objective.value_and_gradient(np.asarray(q, float), J)
        ys = float(np.exp(-c_s * psi))  # (61)
        return ys, -c_s * ys * np.asarray(grad, float)  # (62)

    def g(q):
        ys, Js = pieces(q)
        J = model.jacobian(q)
        N = np.eye(model.n) - J.T @ np.linalg.inv(J @ J.T) @ J
        return -k_s * (N @ Js) * ys  # (60), N symmetric

    g.pieces = pieces
    g.k_s = k_s
    g.c_s = c_s
    return g


def subtask_pieces(case: Case, q):
    """``(y_s, J_s, k_s)`` at ``q`` for a redundant :class:`Case`."""
    ys, Js = case.subtask_g.pieces(q)
    return ys, Js, case.subtask_g.k_s
