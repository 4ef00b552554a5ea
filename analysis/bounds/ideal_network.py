"""The ideal parameters ``w, p, Delta`` of eq. (13): the best fuzzy approximation
``w^T phi(p, Delta, chi)`` of the uncertain term ``f`` (:mod:`safl.analysis.bounds.error_dynamics`).

The network is the controller's (:class:`~safl.systems.control.fuzzy.FuzzyNetwork`, evaluated over
the whole sample at once by :meth:`~safl.systems.control.fuzzy.FuzzyNetwork.evaluate_batch`).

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
  self-motion of up to ``self_motion`` rad: on the self-motion manifold ``f`` changes at
  fixed ``chi``, so the sample must cover it), ``qdot = J^+ xdot``;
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
from dataclasses import asdict, dataclass

import numpy as np
from safl.analysis.bounds.error_dynamics import Case, case_for_scenario, chi_vector
from safl.analysis.bounds.model_facts import PlantModel
from safl.models.scenarios.io import dump_scenario
from safl.systems.control.baselines import trajectory_period
from safl.systems.control.fuzzy import NUM_SIGNALS, FuzzyNetwork
from safl.systems.tasks.trajectories import make_trajectory
from scipy.optimize import least_squares, lsq_linear

#: ``max |phi'(u)|`` of the MF (67): ``|6 u (|u| - 1)|`` peaks at ``|u| = 1/2`` with 1.5.
MF_PRIME_MAX = 1.5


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


def trajectory_family(trajectory_config):
    """``(ev, period)``: ``ev(t, shift) = (x_d + shift, xdot_d, xddot_d)`` of the scenario's
    desired trajectory (its closed form, :meth:`SinusoidalTaskTrajectory.evaluate`) and the
    trajectory's period [s]."""
    trajectory = make_trajectory(trajectory_config)

    def ev(t, shift):
        x, xd, xdd = trajectory.evaluate(t)
        return x + shift, xd, xdd

    return ev, trajectory_period(trajectory)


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
    ev, period = trajectory_family(scenario.trajectory)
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
        if model.n > model.m:  # redundant: a random self-motion (f changes along it at fixed chi)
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
            lb = case.l_bounds
            law_state = rng.uniform(lb.lower + lb.layer, lb.upper - lb.layer)
            A = case.chain.jacobian(q, law_state)
            if np.linalg.svd(A, compute_uv=False)[-1] < float(case.kinematic.min_sigma_J_hat):
                continue
        st = case.state(q, v, x_d, xd_d, xdd_d, law_state)
        chis.append(chi_vector(st, x_d, xd_d, xdd_d))
        fs.append(st.f)
        qs.append(q)
        vs.append(v)
    return Sample(np.array(chis), np.array(fs), np.array(qs), np.array(vs))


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
        """The fit's figures (errors, sample sizes, cost, largest parameters) as a JSON-ready dict."""
        return {
            "eps_bar": self.eps_bar,
            "eps_max_fit": self.eps_max_fit,
            "eps_max_validation": self.eps_max_validation,
            "eps_rms_fit": self.eps_rms_fit,
            "f_rms": self.f_rms,
            "num_fit": self.spec.num_fit,
            "num_validation": self.spec.num_validation,
            "seed": self.spec.seed,
            "e_radius": self.spec.e_radius,
            "edot_radius": self.spec.edot_radius,
            "x0_box": self.spec.x0_box,
            "eps_margin": self.spec.eps_margin,
            "cost_initial": self.cost_initial,
            "cost_final": self.cost_final,
            "nfev": self.nfev,
            "w_abs_max": float(np.abs(self.w).max()),
            "p_abs_max": float(np.abs(self.p).max()),
            "delta_range": [float(self.delta.min()), float(self.delta.max())],
        }


def inner_bounds(gains, a: int, n: int, b: int) -> tuple[np.ndarray, np.ndarray]:
    """The projection's inner set for ``[vec(w), p, Delta]``."""
    pc = gains.projection
    lo = np.concatenate(
        [
            np.full(a * n, -pc.w_max + pc.w_layer),
            np.full(b, -pc.p_max + pc.p_layer),
            np.full(b, pc.delta_min + pc.delta_layer),
        ]
    )
    hi = np.concatenate(
        [
            np.full(a * n, pc.w_max - pc.w_layer),
            np.full(b, pc.p_max - pc.p_layer),
            np.full(b, pc.delta_max - pc.delta_layer),
        ]
    )
    return lo, hi


def fit_network(net: FuzzyNetwork, sample: Sample, validation: Sample, gains, spec: SampleSpec) -> IdealParameters:
    """Bounded least-squares fit of ``w^T phi(p, Delta, chi)`` to ``f`` (module doc)."""
    N, n = sample.f.shape
    a, b = net.a, net.b
    lo, hi = inner_bounds(gains, a, n, b)
    # initial MFs: centres spread over each input's sampled range, neighbours overlapping
    k_in = net.parameter_input_index()
    X = sample.chi[:, k_in] * net.input_scaling[k_in // net.m]  # (N, b) input of each parameter's MF
    xmin, xmax = X.min(axis=0), X.max(axis=0)
    p0 = np.zeros(b)
    d0 = np.zeros(b)
    start = 0
    for s in range(NUM_SIGNALS):
        for L in net.rules_per_input:
            idx = np.arange(start, start + L)
            c = np.linspace(xmin[idx[0]], xmax[idx[0]], L)
            h = max((xmax[idx[0]] - xmin[idx[0]]) / (L - 1), 1e-12)
            d0[idx] = 1.0 / h
            start += L
            d0[idx] = np.clip(d0[idx], lo[a * n + b :][idx], hi[a * n + b :][idx])
            p0[idx] = np.clip(c * d0[idx], lo[a * n : a * n + b][idx], hi[a * n : a * n + b][idx])
    phi0 = net.evaluate_batch(p0, d0, sample.chi)[0]
    w0 = np.zeros((a, n))
    for k in range(n):
        w0[:, k] = lsq_linear(phi0, sample.f[:, k], bounds=(lo[0], hi[0])).x
    x0 = np.concatenate([w0.reshape(-1), p0, d0])
    x0 = np.clip(x0, lo, hi)

    rows = np.arange(N)
    param = net.rule_parameter_index()

    def unpack(x):
        return x[: a * n].reshape(a, n), x[a * n : a * n + b], x[a * n + b :]

    def residual(x):
        w, p, d = unpack(x)
        return (net.evaluate_batch(p, d, sample.chi)[0] @ w - sample.f).reshape(-1)

    def jac(x):
        w, p, d = unpack(x)
        phi, Dp, DD = net.evaluate_batch(p, d, sample.chi)
        Jm = np.zeros((N, n, a * n + 2 * b))
        for k in range(n):
            Jm[:, k, k : a * n : n] = phi  # d res_k / d w[i, k]
        for l in range(net.m):
            for k in range(n):
                # d res_k / d p_j = sum_{i: param[i,l] = j} w[i,k] Dp[:, i, l]
                contrib_p = Dp[:, :, l] * w[None, :, k]
                contrib_d = DD[:, :, l] * w[None, :, k]
                for i in range(a):
                    j = param[i, l]
                    Jm[rows, k, a * n + j] += contrib_p[:, i]
                    Jm[rows, k, a * n + b + j] += contrib_d[:, i]
        return Jm.reshape(N * n, -1)

    c0 = 0.5 * float(residual(x0) @ residual(x0))
    sol = least_squares(
        residual,
        x0,
        jac=jac,
        bounds=(lo, hi),
        method="trf",
        x_scale="jac",
        tr_solver="lsmr",
        max_nfev=spec.max_nfev,
        ftol=1e-8,
        xtol=1e-8,
        gtol=1e-8,
    )
    w, p, d = unpack(sol.x)
    eps_fit = np.linalg.norm(sample.f - net.evaluate_batch(p, d, sample.chi)[0] @ w, axis=1)
    eps_val = np.linalg.norm(validation.f - net.evaluate_batch(p, d, validation.chi)[0] @ w, axis=1)
    chis = np.vstack([sample.chi, validation.chi])
    emax = float(max(eps_fit.max(), eps_val.max()))
    return IdealParameters(
        w=w.copy(),
        p=p.copy(),
        delta=d.copy(),
        eps_bar=emax * (1.0 + spec.eps_margin),
        eps_max_fit=float(eps_fit.max()),
        eps_max_validation=float(eps_val.max()),
        eps_rms_fit=float(np.sqrt(np.mean(eps_fit**2))),
        f_rms=float(np.sqrt(np.mean(np.sum(sample.f**2, axis=1)))),
        chi_abs_max=np.abs(chis).max(axis=0),
        chi_min=chis.min(axis=0),
        chi_max=chis.max(axis=0),
        spec=spec,
        cost_initial=c0,
        cost_final=float(sol.cost),
        nfev=int(sol.nfev),
        lower=lo,
        upper=hi,
    )


def _fit_key(scenario, spec: SampleSpec) -> str:
    text = dump_scenario(scenario) + json.dumps(asdict(spec), sort_keys=True)
    # the fit does not depend on duration, seed or the simulator settings
    keep = [ln for ln in text.splitlines() if not ln.startswith(("duration_s", "seed", "name"))]
    return hashlib.sha1("\n".join(keep).encode()).hexdigest()


_FIT_CACHE: dict = {}


def ideal_parameters(
    scenario, model: PlantModel | None = None, spec: SampleSpec | None = None, gains=None
) -> tuple[IdealParameters, FuzzyNetwork, Case]:
    """The fit for ``scenario`` (cached per process by the scenario's plant/gains and ``spec``).

    ``gains`` overrides the scenario's gains for the projection bounds and network size
    (the analysis' *assumed* design)."""
    spec = spec or SampleSpec()
    model = model or PlantModel.from_variant(scenario.robot.variant)
    gains = gains or scenario.gains
    key = _fit_key(scenario, spec) + json.dumps(asdict(gains), sort_keys=True, default=str)
    net = FuzzyNetwork(gains.rules_per_input, gains.input_scaling or None)
    case = case_for_scenario(scenario, model)
    if key not in _FIT_CACHE:
        fit_s = draw_sample(case, scenario, spec.num_fit, spec.seed, spec)
        val_s = draw_sample(case, scenario, spec.num_validation, spec.seed + 1, spec)
        _FIT_CACHE[key] = fit_network(net, fit_s, val_s, gains, spec)
    return _FIT_CACHE[key], net, case
