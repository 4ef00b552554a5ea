"""The uncertain term ``f`` of eqs. (12), (41), (57) from the plant, and its best fuzzy
approximation ``w^T phi(p, Delta, chi)`` of eq. (13).

Nothing here calls the controller: ``f`` is computed from the plant's ``M, C, G, F`` and
kinematics (:class:`~safl.analysis.model_facts.PlantModel`) with this module's own
formulas, and the network is this module's own evaluation of Appendix B (:class:`Network`,
tested against the controller's implementation only as a cross-check).

The time derivative in ``f``
----------------------------
With ``u = xdot_d + alpha e`` and ``s = A^{-1} u`` (``A = J`` in (12), ``J_hat`` in (41)),

.. math::  \\dot s = A^{-1}\\big(\\ddot x_d + \\alpha \\dot e - \\dot A\\, s\\big), \\qquad
           \\dot e = \\dot x_d - J \\dot q \\quad (8)

since ``d(A^{-1})/dt = -A^{-1} Adot A^{-1}``. ``Jdot`` is the exact forward-mode autodiff
of the plant's Jacobian along ``qdot`` (checked against ``CalcBiasTranslationalAcceleration``,
which gives ``Jdot qdot``); ``J_hat_dot = dJ_hat/dq qdot + dJ_hat/dPhi Phi_hat_dot`` is
differentiated analytically from the planar-chain formula (:func:`chain_jacobian`).
No ``qddot`` enters: ``f`` is a function of the state and the desired trajectory.
Then ``f = M sdot + C s + G + F qdot`` (C from Christoffel symbols), and along a run
``M rdot = -C r - tau + f`` (11) holds with ``r = s - qdot`` (tested against Drake's
``qddot``).

Redundant case (57): ``s = J^+ u + (I - J^+ J) g(q)``; ``d(J^+)/dt`` is exact from ``Jdot``
and ``d/dt[(I - J^+ J) g(q)]`` along ``qdot`` is a 4th-order (Richardson) central
difference in ``q`` (``g`` is the subtask module's function of ``q``): this term is the
only approximate one (relative error ~1e-10 for the safl arms, measured in the tests).

The ideal parameters (fit)
--------------------------
``w, p, Delta`` of (13) are *defined* here as the bounded least-squares fit of the network
to ``f`` over a sample of the workspace and the desired-trajectory family fixed in advance
(:class:`SampleSpec`; not the run being analysed):

- desired trajectories: the scenario's trajectory kind with ``x_d(0)`` shifted uniformly in
  a ``x0_box`` square, ``t`` uniform over one period of its slowest component;
- tracking errors ``e`` uniform in a disc of radius ``e_radius`` and ``edot`` in a disc of
  radius ``edot_radius`` (so ``x = x_d - e``, ``xdot = xdot_d - edot``);
- ``q`` from Newton inverse kinematics on the elbow branch of the scenario's ``q0``
  (for the redundant arm: the minimum-norm step from ``q0`` followed by a random
  self-motion of up to ``self_motion`` rad, paper-notes item 7), ``qdot = J^+ xdot``;
- uncertain-J (41): ``Phi_hat_J`` uniform in the projection box of the law, and
  ``Phi_hat_J_dot`` from (43) at that state.

The fit minimizes ``sum |f - w^T phi|^2`` over ``(w, p, Delta)`` with scipy's bounded
trust-region reflective ``least_squares`` (analytic Jacobian), starting from MFs spread
over each input's sampled range and ``w`` from a bounded linear least squares. The bounds
are the projection's *inner* set (so that the projection property of Section IV holds
with the ideal parameters). ``eps_bar`` is the largest ``|eps|`` over the fit sample and an
independent validation sample of the same family, times ``1 + eps_margin``.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from typing import Callable, Sequence

import numpy as np
from scipy.optimize import least_squares, lsq_linear

from safl.analysis.model_facts import PlantModel, christoffel_coriolis

NUM_SIGNALS = 5


# ======================================================================= network
def mf(u):
    """1-D MF of (67): ``1 - 3u^2 + 2|u|^3`` on ``|u| < 1``, else 0."""
    au = np.abs(u)
    return np.where(au < 1.0, 1.0 - 3.0 * u * u + 2.0 * au ** 3, 0.0)


def mf_prime(u):
    """``d mf / du = 6u(|u| - 1)`` on ``|u| < 1``, else 0."""
    au = np.abs(u)
    return np.where(au < 1.0, 6.0 * u * (au - 1.0), 0.0)


MF_PRIME_MAX = 1.5  # max |6u(|u| - 1)| at |u| = 1/2


class Network:
    """This analysis' own evaluation of the grouped network of (13), (68)-(70).

    Layout (the controller's documented layout): ``p, Delta`` index ``s*sum(L) + sum(L[:l]) + j``
    (signal ``s``, input ``l``, MF ``j``); rule index ``s*prod(L) + ravel((j_1..j_m), L)``.
    ``param[i, l]`` is the parameter index of rule ``i``'s MF on input ``l``.
    """

    def __init__(self, rules_per_input: Sequence[int], input_scaling: Sequence[float] | None = None):
        self.rules = tuple(int(k) for k in rules_per_input)
        self.m = len(self.rules)
        P, S = int(np.prod(self.rules)), int(np.sum(self.rules))
        self.a, self.b = NUM_SIGNALS * P, NUM_SIGNALS * S
        self.scale = np.ones(NUM_SIGNALS) if not input_scaling else np.asarray(input_scaling, float)
        off = np.concatenate([[0], np.cumsum(self.rules)])
        multi = np.array(np.unravel_index(np.arange(P), self.rules)).T  # (P, m), C order
        self.param = np.zeros((self.a, self.m), dtype=int)
        for s in range(NUM_SIGNALS):
            for l in range(self.m):
                self.param[s * P:(s + 1) * P, l] = s * S + off[l] + multi[:, l]
        # which chi entry feeds parameter j: signal s, input l -> chi[s*m + l]
        self.param_input = np.zeros(self.b, dtype=int)
        for s in range(NUM_SIGNALS):
            for l in range(self.m):
                self.param_input[s * S + off[l]: s * S + off[l + 1]] = s * self.m + l
        self.param_scale = self.scale[self.param_input // self.m]

    def inputs(self, chi: np.ndarray) -> np.ndarray:
        """Scaled input of every parameter's MF, shape ``(N, b)`` for ``chi`` ``(N, 5m)``."""
        return np.atleast_2d(chi)[:, self.param_input] * self.param_scale

    def evaluate(self, p, delta, chi):
        """``phi`` ``(N, a)`` and the local partials ``dphi_i / dp_{param[i,l]}`` ``(N, a, m)``
        and ``dphi_i / dDelta_{param[i,l]}`` ``(N, a, m)``."""
        X = self.inputs(chi)
        U = np.asarray(p)[None, :] - np.asarray(delta)[None, :] * X  # (68)
        mu, dmu = mf(U), mf_prime(U)
        MU = mu[:, self.param]  # (N, a, m)
        DMU = dmu[:, self.param]
        phi = np.prod(MU, axis=2)  # (69)
        Dp = np.empty_like(MU)
        for l in range(self.m):
            others = np.prod(np.delete(MU, l, axis=2), axis=2) if self.m > 1 else 1.0
            Dp[:, :, l] = DMU[:, :, l] * others
        DD = -X[:, self.param] * Dp
        return phi, Dp, DD

    def phi(self, p, delta, chi) -> np.ndarray:
        return self.evaluate(p, delta, chi)[0]

    def dense_jacobians(self, p, delta, chi1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For one ``chi``: ``phi (a,)``, ``dphi/dp (a, b)``, ``dphi/dDelta (a, b)``."""
        phi, Dp, DD = self.evaluate(p, delta, np.asarray(chi1)[None, :])
        Jp = np.zeros((self.a, self.b))
        JD = np.zeros((self.a, self.b))
        rows = np.arange(self.a)
        for l in range(self.m):
            Jp[rows, self.param[:, l]] += Dp[0, :, l]
            JD[rows, self.param[:, l]] += DD[0, :, l]
        return phi[0], Jp, JD


# ======================================================================= planar chain (own formulas)
def chain_angles(q):
    """Absolute link angles ``theta_k = sum_{j<=k} q_j`` of the safl planar arms (all joint
    axes along -y, links along +x at q = 0; checked against the plant in the tests)."""
    return np.cumsum(q)


def chain_jacobian(q, lengths):
    """``J(q; l)`` of the planar chain, column ``j = sum_{k>=j} l_k [-sin th_k, cos th_k]`` (49)."""
    th = chain_angles(q)
    cols = np.vstack([-np.sin(th), np.cos(th)]) * lengths
    return np.cumsum(cols[:, ::-1], axis=1)[:, ::-1]


def chain_jacobian_dot(q, qdot, lengths, lengths_dot):
    """``d/dt J(q; l)`` for ``q, l`` moving with ``qdot, ldot``."""
    th = chain_angles(q)
    om = np.cumsum(qdot)
    cols = np.vstack([-np.cos(th), -np.sin(th)]) * (lengths * om) + np.vstack([-np.sin(th), np.cos(th)]) * lengths_dot
    return np.cumsum(cols[:, ::-1], axis=1)[:, ::-1]


def chain_regressor(q, qdot):
    """``W_J(q, qdot)``, column ``k = [-sin th_k, cos th_k] omega_k`` (36), (51)."""
    th = chain_angles(q)
    om = np.cumsum(qdot)
    return np.vstack([-np.sin(th) * om, np.cos(th) * om])


def box_projection(theta, theta_dot, lower, upper, layer):
    """The smooth box projection (this analysis' own copy of the documented formula):
    outward components scaled by ``clip(signed distance to the outer bound / layer, -1, 1)``
    (reversed beyond the outer bound)."""
    up = np.clip((upper - theta) / layer, -1.0, 1.0)
    down = np.clip((theta - lower) / layer, -1.0, 1.0)
    return theta_dot * np.where(theta_dot > 0.0, up, down)


# ======================================================================= the uncertain term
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
    """

    def __init__(self, model: PlantModel, alpha, law: str = "known", kinematic=None,
                 subtask_g: Callable | None = None, true_lengths=None):
        if law not in ("known", "uncertain", "redundant"):
            raise ValueError(f"law: expected known, uncertain or redundant, got {law!r}")
        self.model = model
        self.alpha = np.asarray(alpha, float)
        self.law = law
        self.kinematic = kinematic
        self.subtask_g = subtask_g
        self.true_lengths = None if true_lengths is None else np.asarray(true_lengths, float)
        if law == "uncertain":
            if kinematic is None:
                raise ValueError("kinematic: the uncertain case needs the kinematic adaptation config")
            self.Gamma_J = np.asarray(kinematic.Gamma_J, float)
            s = len(self.Gamma_J)
            self.l_lower = np.full(s, float(kinematic.l_min))
            self.l_upper = np.full(s, float(kinematic.l_max))
            self.l_layer = np.full(s, float(kinematic.layer))
        if law == "redundant" and subtask_g is None:
            raise ValueError("subtask_g: the redundant case needs g(q) of (60)")

    # ---------------------------------------------------------------- (43)
    def phi_hat_dot(self, q, v, e, phi_hat, Gamma_J=None, sign: float = 1.0):
        """``Proj(-Gamma_J W_J^T e)`` (43) (``sign = -1`` flips it)."""
        G = self.Gamma_J if Gamma_J is None else np.asarray(Gamma_J, float)
        raw = -sign * G * (chain_regressor(q, v).T @ e)  # (43)
        return box_projection(phi_hat, raw, self.l_lower, self.l_upper, self.l_layer), raw

    def _ng(self, q):
        J = self.model.jacobian(q)
        Jp = J.T @ np.linalg.inv(J @ J.T)  # (54)
        return (np.eye(self.model.n) - Jp @ J) @ self.subtask_g(q)

    def _ng_dot(self, q, v, h: float = 1e-4):
        """``d/dt[(I - J^+ J) g](q)`` along ``qdot``: Richardson-extrapolated central difference."""
        d1 = (self._ng(q + h * v) - self._ng(q - h * v)) / (2 * h)
        d2 = (self._ng(q + 0.5 * h * v) - self._ng(q - 0.5 * h * v)) / h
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
            A = chain_jacobian(q, phi_hat)  # J_hat
            Adot = chain_jacobian_dot(q, v, phi_hat, phi_dot)
            s = np.linalg.solve(A, u)  # (37)
            sdot = np.linalg.solve(A, udot - Adot @ s)
            extra = {"phi_hat_dot": phi_dot, "phi_hat_dot_raw": raw, "W_J": chain_regressor(q, v)}
        else:
            JJt = J @ J.T
            Jp = J.T @ np.linalg.inv(JJt)  # (54)
            JJt_dot = Jdot @ J.T + J @ Jdot.T
            Jp_dot = Jdot.T @ np.linalg.inv(JJt) - Jp @ JJt_dot @ np.linalg.inv(JJt)
            A = J
            ng = self._ng(q)
            s = Jp @ u + ng  # (56)
            sdot = Jp_dot @ u + Jp @ udot + self._ng_dot(q, v)
            extra = {"J_pinv": Jp, "Ng": ng}
        r = s - v
        f = M @ sdot + C @ s + G + m.friction(v)  # (12), (41), (57)
        return ErrorState(e=e, edot=edot, r=r, s=s, sdot=sdot, A=A, J=J, M=M, C=C, Mdot=Mdot, G=G, f=f,
                          x=x, xdot=xdot, extra=extra)


def chi_vector(st: ErrorState, x_d, xd_d, xdd_d) -> np.ndarray:
    """``chi = [x, xdot, x_d, xdot_d, xddot_d]`` (13)."""
    return np.concatenate([st.x, st.xdot, x_d, xd_d, xdd_d])


# ======================================================================= sample
@dataclass
class SampleSpec:
    """The workspace / trajectory-family sample of the fit, fixed in advance (module doc)."""

    num_fit: int = 800
    num_validation: int = 400
    seed: int = 20261213
    x0_box: float = 0.02  # [m] half-side of the square of x_d(0) shifts
    e_radius: float = 0.01  # [m]
    edot_radius: float = 0.05  # [m/s]
    self_motion: float = 0.5  # [rad], redundant arm only
    eps_margin: float = 0.1
    max_nfev: int = 60  # nonlinear refinement of (p, Delta, w) after the linear fit of w


def trajectory_family(kind: str, x0, center, radius, rate, phase):
    """``(x_d, xdot_d, xddot_d)(t, shift)`` of the scenario's trajectory kind and its period [s]."""
    if kind == "paper":
        def ev(t, shift):
            x = np.asarray(x0) + shift + np.array([0.15 * (np.cos(0.1 * t) - 1.0), 0.05 * np.sin(0.2 * t)])
            xd = np.array([-0.015 * np.sin(0.1 * t), 0.01 * np.cos(0.2 * t)])  # (50)
            xdd = np.array([-0.0015 * np.cos(0.1 * t), -0.002 * np.sin(0.2 * t)])
            return x, xd, xdd
        return ev, 2 * np.pi / 0.1

    def ev(t, shift):
        a = rate * t + phase
        u = np.array([np.cos(a), np.sin(a)])
        du = np.array([-np.sin(a), np.cos(a)])
        return np.asarray(center) + shift + radius * u, radius * rate * du, -radius * rate * rate * u
    return ev, 2 * np.pi / max(abs(rate), 1e-9)


def _disc(rng, radius, k):
    ang = rng.uniform(0, 2 * np.pi)
    rad = radius * np.sqrt(rng.uniform())
    return rad * np.array([np.cos(ang), np.sin(ang)])[:k]


@dataclass
class Sample:
    chi: np.ndarray  # (N, 5m)
    f: np.ndarray  # (N, n)
    q: np.ndarray
    v: np.ndarray


def draw_sample(case: Case, scenario, num: int, seed: int, spec: SampleSpec) -> Sample:
    """``num`` states of the fixed family (see :class:`SampleSpec`) and ``f`` there."""
    rng = np.random.default_rng(seed)
    tr = scenario.trajectory
    ev, period = trajectory_family(tr.kind, tr.x0, tr.center, tr.radius, tr.rate, tr.phase)
    model = case.model
    q0 = np.asarray(scenario.robot.q0, float)
    chis, fs, qs, vs = [], [], [], []
    while len(chis) < num:
        t = rng.uniform(0.0, period)
        shift = rng.uniform(-spec.x0_box, spec.x0_box, 2)
        x_d, xd_d, xdd_d = ev(t, shift)
        e = _disc(rng, spec.e_radius, 2)
        edot = _disc(rng, spec.edot_radius, 2)
        x, xdot = x_d - e, xd_d - edot
        try:
            q = model.inverse_kinematics(x, q0)
        except ValueError:
            continue
        if model.n > model.m:  # redundant: a random self-motion (paper-notes item 7)
            J = model.jacobian(q)
            N = np.eye(model.n) - np.linalg.pinv(J) @ J
            q = model.inverse_kinematics(x, q + N @ rng.uniform(-spec.self_motion, spec.self_motion, model.n))
        if np.sin(q[-1]) * np.sin(q0[-1]) <= 0.0:  # stay on q0's elbow branch
            continue
        J = model.jacobian(q)
        if np.linalg.svd(J, compute_uv=False)[-1] < 0.02:
            continue
        v = np.linalg.pinv(J) @ xdot
        law_state = None
        if case.law == "uncertain":
            law_state = rng.uniform(case.l_lower + case.l_layer, case.l_upper - case.l_layer)
            A = chain_jacobian(q, law_state)
            if np.linalg.svd(A, compute_uv=False)[-1] < float(case.kinematic.min_sigma_J_hat):
                continue
        st = case.state(q, v, x_d, xd_d, xdd_d, law_state)
        chis.append(chi_vector(st, x_d, xd_d, xdd_d))
        fs.append(st.f)
        qs.append(q)
        vs.append(v)
    return Sample(np.array(chis), np.array(fs), np.array(qs), np.array(vs))


# ======================================================================= fit
@dataclass
class IdealParameters:
    """The fit that defines ``w, p, Delta`` of (13) (and hence ``w_tilde, p_tilde, Delta_tilde``).

    Attributes:
        w: ``(a, n)``; p, delta: ``(b,)``.
        eps_bar: a-priori bound on ``|eps|`` (max over fit and validation samples, times
            ``1 + eps_margin``).
        eps_max_fit, eps_max_validation, eps_rms_fit: the measured figures [N m].
        f_rms: RMS of ``|f|`` over the fit sample (scale of the approximation problem).
        chi_abs_max: per entry of ``chi`` the largest ``|chi|`` over both samples (used by
            the a-priori constants a_1, a_3).
        chi_min, chi_max: the sampled range of each ``chi`` entry (coverage check).
        spec: the sample specification; cost_initial, cost_final, nfev: the optimizer.
        lower, upper: the bounds used (the projection's inner set).
    """

    w: np.ndarray
    p: np.ndarray
    delta: np.ndarray
    eps_bar: float
    eps_max_fit: float
    eps_max_validation: float
    eps_rms_fit: float
    f_rms: float
    chi_abs_max: np.ndarray
    chi_min: np.ndarray
    chi_max: np.ndarray
    spec: SampleSpec
    cost_initial: float
    cost_final: float
    nfev: int
    lower: np.ndarray
    upper: np.ndarray

    def theta(self) -> np.ndarray:
        """``[vec(w) (row-major), p, Delta]``, the controller's state layout."""
        return np.concatenate([self.w.reshape(-1), self.p, self.delta])

    def summary(self) -> dict:
        return {"eps_bar": self.eps_bar, "eps_max_fit": self.eps_max_fit,
                "eps_max_validation": self.eps_max_validation, "eps_rms_fit": self.eps_rms_fit,
                "f_rms": self.f_rms, "num_fit": self.spec.num_fit, "num_validation": self.spec.num_validation,
                "seed": self.spec.seed, "e_radius": self.spec.e_radius, "edot_radius": self.spec.edot_radius,
                "x0_box": self.spec.x0_box, "eps_margin": self.spec.eps_margin,
                "cost_initial": self.cost_initial, "cost_final": self.cost_final, "nfev": self.nfev,
                "w_abs_max": float(np.abs(self.w).max()), "p_abs_max": float(np.abs(self.p).max()),
                "delta_range": [float(self.delta.min()), float(self.delta.max())]}


def inner_bounds(gains, a: int, n: int, b: int) -> tuple[np.ndarray, np.ndarray]:
    """The projection's inner set for ``[vec(w), p, Delta]``."""
    pc = gains.projection
    lo = np.concatenate([np.full(a * n, -pc.w_max + pc.w_layer), np.full(b, -pc.p_max + pc.p_layer),
                         np.full(b, pc.delta_min + pc.delta_layer)])
    hi = np.concatenate([np.full(a * n, pc.w_max - pc.w_layer), np.full(b, pc.p_max - pc.p_layer),
                         np.full(b, pc.delta_max - pc.delta_layer)])
    return lo, hi


def fit_network(net: Network, sample: Sample, validation: Sample, gains, spec: SampleSpec) -> IdealParameters:
    """Bounded least-squares fit of ``w^T phi(p, Delta, chi)`` to ``f`` (module doc)."""
    N, n = sample.f.shape
    a, b = net.a, net.b
    lo, hi = inner_bounds(gains, a, n, b)
    # initial MFs: centres spread over each input's sampled range, neighbours overlapping
    X = net.inputs(sample.chi)  # (N, b) input of each parameter's MF
    xmin, xmax = X.min(axis=0), X.max(axis=0)
    p0 = np.zeros(b)
    d0 = np.zeros(b)
    start = 0
    for s in range(NUM_SIGNALS):
        for L in net.rules:
            idx = np.arange(start, start + L)
            c = np.linspace(xmin[idx[0]], xmax[idx[0]], L)
            h = max((xmax[idx[0]] - xmin[idx[0]]) / (L - 1), 1e-12)
            d0[idx] = 1.0 / h
            start += L
            d0[idx] = np.clip(d0[idx], lo[a * n + b:][idx], hi[a * n + b:][idx])
            p0[idx] = np.clip(c * d0[idx], lo[a * n:a * n + b][idx], hi[a * n:a * n + b][idx])
    phi0 = net.phi(p0, d0, sample.chi)
    w0 = np.zeros((a, n))
    for k in range(n):
        w0[:, k] = lsq_linear(phi0, sample.f[:, k], bounds=(lo[0], hi[0])).x
    x0 = np.concatenate([w0.reshape(-1), p0, d0])
    x0 = np.clip(x0, lo, hi)

    rows = np.arange(N)

    def unpack(x):
        return x[: a * n].reshape(a, n), x[a * n:a * n + b], x[a * n + b:]

    def residual(x):
        w, p, d = unpack(x)
        return (net.phi(p, d, sample.chi) @ w - sample.f).reshape(-1)

    def jac(x):
        w, p, d = unpack(x)
        phi, Dp, DD = net.evaluate(p, d, sample.chi)
        Jm = np.zeros((N, n, a * n + 2 * b))
        for k in range(n):
            Jm[:, k, k: a * n: n] = phi  # d res_k / d w[i, k]
        for l in range(net.m):
            for k in range(n):
                # d res_k / d p_j = sum_{i: param[i,l] = j} w[i,k] Dp[:, i, l]
                contrib_p = Dp[:, :, l] * w[None, :, k]
                contrib_d = DD[:, :, l] * w[None, :, k]
                for i in range(a):
                    j = net.param[i, l]
                    Jm[rows, k, a * n + j] += contrib_p[:, i]
                    Jm[rows, k, a * n + b + j] += contrib_d[:, i]
        return Jm.reshape(N * n, -1)

    c0 = 0.5 * float(residual(x0) @ residual(x0))
    sol = least_squares(residual, x0, jac=jac, bounds=(lo, hi), method="trf", x_scale="jac",
                        tr_solver="lsmr", max_nfev=spec.max_nfev, ftol=1e-8, xtol=1e-8, gtol=1e-8)
    w, p, d = unpack(sol.x)
    eps_fit = np.linalg.norm(sample.f - net.phi(p, d, sample.chi) @ w, axis=1)
    eps_val = np.linalg.norm(validation.f - net.phi(p, d, validation.chi) @ w, axis=1)
    chis = np.vstack([sample.chi, validation.chi])
    emax = float(max(eps_fit.max(), eps_val.max()))
    return IdealParameters(
        w=w.copy(), p=p.copy(), delta=d.copy(), eps_bar=emax * (1.0 + spec.eps_margin),
        eps_max_fit=float(eps_fit.max()), eps_max_validation=float(eps_val.max()),
        eps_rms_fit=float(np.sqrt(np.mean(eps_fit ** 2))),
        f_rms=float(np.sqrt(np.mean(np.sum(sample.f ** 2, axis=1)))),
        chi_abs_max=np.abs(chis).max(axis=0), chi_min=chis.min(axis=0), chi_max=chis.max(axis=0),
        spec=spec, cost_initial=c0, cost_final=float(sol.cost), nfev=int(sol.nfev), lower=lo, upper=hi)


# ======================================================================= scenario glue
def case_for_scenario(scenario, model: PlantModel) -> Case:
    """The :class:`Case` of a scenario's law (the plant's true link lengths for (45))."""
    kin = getattr(scenario, "kinematic_adaptation", None)
    g = None
    if scenario.law == "redundant":
        g = subtask_function(scenario, model)
    return Case(model, scenario.gains.alpha, scenario.law, kinematic=kin if scenario.law == "uncertain" else None,
                subtask_g=g, true_lengths=model.arm.link_lengths)


def subtask_function(scenario, model: PlantModel) -> Callable:
    """``g(q)`` of (60) for the redundant scenario: ``g = -k_s [J_s N]^T y_s`` with
    ``y_s = exp(-c_s psi)`` (61), ``J_s = -c_s y_s grad psi`` (62), ``N = I - J^+ J``, written
    here; only ``psi`` and its gradient (the secondary objective's *definition*) come from
    :mod:`safl.systems.subtasks`. The returned callable carries ``pieces(q) -> (y_s, J_s)``
    and ``k_s``."""
    from safl.systems.kinematics import EndEffectorKinematics
    from safl.systems.subtasks import make_objective

    arm = model.arm
    kin = EndEffectorKinematics(model.plant, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes)
    objective = make_objective(scenario.subtask.objective, kin)
    k_s, c_s = float(scenario.subtask.k_s), float(scenario.subtask.c_s)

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


def _fit_key(scenario, spec: SampleSpec) -> str:
    from safl.models.scenario import dump_scenario
    text = dump_scenario(scenario) + json.dumps(asdict(spec), sort_keys=True)
    # the fit does not depend on duration, seed or the simulator settings
    keep = [ln for ln in text.splitlines() if not ln.startswith(("duration_s", "seed", "name"))]
    return hashlib.sha1("\n".join(keep).encode()).hexdigest()


_FIT_CACHE: dict = {}


def ideal_parameters(scenario, model: PlantModel | None = None, spec: SampleSpec | None = None,
                     gains=None) -> tuple[IdealParameters, Network, Case]:
    """The fit for ``scenario`` (cached per process by the scenario's plant/gains and ``spec``).

    ``gains`` overrides the scenario's gains for the projection bounds and network size
    (the analysis' *assumed* design)."""
    spec = spec or SampleSpec()
    model = model or PlantModel.from_variant(scenario.robot.variant)
    gains = gains or scenario.gains
    key = _fit_key(scenario, spec) + json.dumps(asdict(gains), sort_keys=True, default=str)
    net = Network(gains.rules_per_input, gains.input_scaling or None)
    case = case_for_scenario(scenario, model)
    if key not in _FIT_CACHE:
        fit_s = draw_sample(case, scenario, spec.num_fit, spec.seed, spec)
        val_s = draw_sample(case, scenario, spec.num_validation, spec.seed + 1, spec)
        _FIT_CACHE[key] = fit_network(net, fit_s, val_s, gains, spec)
    return _FIT_CACHE[key], net, case
