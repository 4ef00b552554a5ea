"""A-priori constants of the UUB results and their check along a run: (22)-(23), (29)-(35),
(46)-(47) for V_1, V_2 and (65)-(66) for V_s.

Every constant is computed from the design (gains, projection bounds), the plant sample
(Property 1 bounds, :mod:`safl.analysis.bounds.model_facts`) and the fit of (13)
(:mod:`safl.analysis.bounds.ideal_network`: ``w, p, Delta``, ``eps_bar`` and the sampled range
of ``chi``), *before* the run is looked at. Norms are 2-norms (Frobenius for matrices)
unless stated.

Constants (corrections to the text stated where the text's form is not valid as printed)
---------------------------------------------------------------------------------------
- ``w_bar_F = sup ||w - w_hat||_F`` over the box ``|w_hat_ij| <= w_max``; (23) needs the
  Frobenius norm (``tr(w~^T w~) = ||w~||_F^2``), which can exceed the text's induced
  infinity norm by ``sqrt(a)``; ``w_bar_inf = sup ||w~||_i-inf`` is reported too.
  ``Delta_bar``, ``p_bar`` (and ``Phi_bar_J`` of (47)) likewise over their boxes.
- ``c_1`` (23), ``c_2`` (47); ``lambda_1 = min{1, m_1}``, ``lambda_2 = max{1, m_2}`` (22).
- (29): ``|r^T w^T xi| <= (a_0 + a_1 |Delta~| + a_2 |p~|) |r|`` from
  ``xi = phi~ - (dphi/dp) p~ - (dphi/dDelta) Delta~`` with ``|phi~_i| <= 1``:
  ``a_0 = sum_i |w_i|`` (row norms), ``a_2 = ||B_p||_F``, ``a_1 = ||B_Delta||_F`` where
  ``B_p[k, j] = phi'_max sum_{i uses j} |w_ik|`` and ``B_Delta = B_p`` scaled by the largest
  ``|chi|`` feeding parameter ``j`` (``phi'_max = 3/2``).
- (30)-(31): ``|Delta^T (dphi/dDelta)^T w~ r| <= ||(dphi/dDelta) Delta||_1 ||w~||_i-inf |r|``:
  ``a_3 = sum_i sum_l phi'_max |chi|_max Delta_{j(i,l)}``, ``a_4 = sum_i sum_l phi'_max |p_{j(i,l)}|``.
- (32)-(33), completing the squares in ``||w~||_F`` with ``||w~||_i-inf <= sqrt(n) ||w~||_F``
  and ``tr(w~^T w) <= ||w~||_F ||w||_F``, and the bound ``eps_bar`` (docs/paper-corrections.md §12):
  ``gamma = a_0 + eps_bar + ((a_3 + a_4) sqrt(n) + k_w |w|_F)^2 / (4 k_w)
  + (a_1 + k_Delta |Delta|)^2 / (4 k_Delta) + (a_2 + k_p |p|)^2 / (4 k_p)``.
  The projection terms are <= 0 because the ideal parameters lie in the inner set.
- ``delta``: the a-priori choice maximising ``delta * beta`` (so minimising the ultimate
  bound): ``delta = lambda_min(K_r) - lambda_min(alpha)`` when positive, else
  ``lambda_min(K_r) / 2``; ``beta`` from (35).
- Ultimate bound: ``Vdot < 0`` for ``|z| > mu``, ``mu^2 = gamma^2 / (4 delta beta)``; with (22),
  ``limsup |z| <= sqrt((lambda_2 mu^2 + 2 c) / lambda_1)``.

For the uncertain-Jacobian case the extra terms of ``Vdot_2`` cancel exactly (the update
(43) against ``-J~ qdot`` of (40)), so the same ``gamma`` holds with the fit of (41).
"""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass

import numpy as np
from safl.analysis.bounds.ideal_network import MF_PRIME_MAX, IdealParameters, ideal_parameters
from safl.analysis.bounds.lyapunov import VDOT_TOL, AssumedDesign, analyse_run
from safl.analysis.bounds.model_facts import InertiaBounds, PlantModel, check_property_2, inertia_bounds
from safl.analysis.bounds.subtask_bound import a_priori_constants as subtask_constants
from safl.analysis.bounds.subtask_bound import bound_66
from safl.analysis.runs.metrics import TRANSIENT_S
from safl.analysis.runs.simulation import simulate
from safl.systems.control.feedback_gain import lambda_min
from safl.systems.control.fuzzy import FuzzyNetwork


@dataclass
class UubConstants:
    """All a-priori constants (see the module docstring)."""

    law: str
    m1: float
    m2: float
    lambda1: float
    lambda2: float
    w_bar_F: float
    w_bar_inf: float
    Delta_bar: float
    p_bar: float
    Phi_bar_J: float
    c: float  # c_1 (23) or c_2 (47)
    a0: float
    a1: float
    a2: float
    a3: float
    a4: float
    eps_bar: float
    gamma: float
    delta: float
    beta: float
    mu: float
    ultimate_bound_z: float
    w_norm: float
    Delta_norm: float
    p_norm: float
    n_out: int = 2
    k_w: float = 0.0
    k_delta: float = 0.0
    k_p: float = 0.0

    def as_dict(self) -> dict:
        """The constants as a JSON-ready dict."""
        return asdict(self)


_INERTIA_CACHE: dict = {}


def cached_inertia_bounds(model: PlantModel) -> InertiaBounds:
    """Property 1 bounds of ``model`` (:func:`~safl.analysis.bounds.model_facts.inertia_bounds`),
    computed once per arm in a process."""
    key = (model.n, tuple(model.arm.link_lengths))
    if key not in _INERTIA_CACHE:
        _INERTIA_CACHE[key] = inertia_bounds(model)
    return _INERTIA_CACHE[key]


def a_priori_constants(
    scenario,
    fit: IdealParameters,
    net: FuzzyNetwork,
    model: PlantModel,
    gains=None,
    kinematic=None,
    inertia: InertiaBounds | None = None,
) -> UubConstants:
    """The constants of (22)-(35) / (46)-(47) for ``scenario``'s design (module docstring)."""
    g = gains or scenario.gains
    inertia = inertia or cached_inertia_bounds(model)
    pc = g.projection
    n = model.n
    w, p, D = fit.w, fit.p, fit.delta
    w_bar_F = float(np.sqrt(np.sum((np.abs(w) + pc.w_max) ** 2)))
    w_bar_inf = float(np.max(np.sum(np.abs(w) + pc.w_max, axis=1)))
    Delta_bar = float(np.sqrt(np.sum(np.maximum(D - pc.delta_min, pc.delta_max - D) ** 2)))
    p_bar = float(np.sqrt(np.sum((np.abs(p) + pc.p_max) ** 2)))
    c = 0.5 * (w_bar_F**2 / g.Gamma_w + Delta_bar**2 / g.Gamma_delta + p_bar**2 / g.Gamma_p)  # (23)
    Phi_bar = 0.0
    if scenario.law.name == "uncertain":
        kin = kinematic or scenario.law.kinematic_adaptation
        l_true = np.asarray(model.arm.link_lengths, float)
        Phi_bar = float(np.sqrt(np.sum(np.maximum(l_true - kin.l_min, kin.l_max - l_true) ** 2)))
        c += 0.5 * Phi_bar**2 / float(np.min(kin.Gamma_J))  # (47)
    if not inertia.m1 > 0:
        raise ValueError(
            f"inertia: m1 = {inertia.m1:.3g} <= 0 (the sampling margin exceeds the smallest sampled "
            f"eigenvalue); refine the grid (points_per_axis)"
        )
    lam1, lam2 = min(1.0, inertia.m1), max(1.0, inertia.m2)
    # input magnitudes feeding each parameter's MF (scaled chi), from the fit's sample
    k_in = net.parameter_input_index()
    param = net.rule_parameter_index()
    chi_bar = fit.chi_abs_max[k_in] * net.input_scaling[k_in // net.m]  # (b,)
    Bp = np.zeros((n, net.b))
    for l in range(net.m):
        for i in range(net.a):
            Bp[:, param[i, l]] += MF_PRIME_MAX * np.abs(w[i, :])
    a0 = float(np.sum(np.linalg.norm(w, axis=1)))  # (29)
    a2 = float(np.linalg.norm(Bp))
    a1 = float(np.linalg.norm(Bp * chi_bar[None, :]))
    a3 = float(np.sum(MF_PRIME_MAX * chi_bar[param] * np.abs(D[param])))  # (30)
    a4 = float(np.sum(MF_PRIME_MAX * np.abs(p[param])))  # (31)
    wF, DN, pN = float(np.linalg.norm(w)), float(np.linalg.norm(D)), float(np.linalg.norm(p))
    gamma = (
        a0
        + fit.eps_bar
        + ((a3 + a4) * np.sqrt(n) + g.k_w * wF) ** 2 / (4 * g.k_w)  # (33)
        + (a1 + g.k_delta * DN) ** 2 / (4 * g.k_delta)
        + (a2 + g.k_p * pN) ** 2 / (4 * g.k_p)
    )
    amin, kmin = float(np.min(g.alpha)), lambda_min(g.K_r, n)
    delta = kmin - amin if kmin - amin > 0 else 0.5 * kmin
    beta = min(amin, kmin - delta)  # (35)
    mu = float(np.sqrt(gamma**2 / (4 * delta * beta)))
    ult = float(np.sqrt((lam2 * mu**2 + 2 * c) / lam1))
    return UubConstants(
        law=scenario.law.name,
        m1=inertia.m1,
        m2=inertia.m2,
        lambda1=lam1,
        lambda2=lam2,
        w_bar_F=w_bar_F,
        w_bar_inf=w_bar_inf,
        Delta_bar=Delta_bar,
        p_bar=p_bar,
        Phi_bar_J=Phi_bar,
        c=float(c),
        a0=a0,
        a1=a1,
        a2=a2,
        a3=a3,
        a4=a4,
        eps_bar=fit.eps_bar,
        gamma=float(gamma),
        delta=float(delta),
        beta=float(beta),
        mu=mu,
        ultimate_bound_z=ult,
        w_norm=wF,
        Delta_norm=DN,
        p_norm=pN,
        n_out=int(n),
        k_w=float(g.k_w),
        k_delta=float(g.k_delta),
        k_p=float(g.k_p),
    )


def check_bounds(trace, const: UubConstants, fit: IdealParameters, transient_s: float = TRANSIENT_S) -> dict:
    """(22)/(46) and (34) along a :class:`~safl.analysis.bounds.lyapunov.LyapunovTrace`, and the
    ultimate bound beside the observed ``max |z|`` after the transient."""
    z2 = trace.z_norm**2
    rhs = -const.beta * z2 + const.gamma**2 / (4 * const.delta)  # (34)
    Vdot = trace.Vdot_a
    margin = rhs - Vdot
    # the sandwich (22)/(46)
    lo = 0.5 * const.lambda1 * z2
    hi = 0.5 * const.lambda2 * z2 + const.c
    sandwich_ok = (trace.V >= lo) & (trace.V <= hi)
    after = trace.t >= transient_s
    zmax = float(trace.z_norm[after].max()) if np.any(after) else float("nan")
    # what gamma the run needed: Vdot + e'alpha e + r'K_r r <= gamma_run |r|
    need = (Vdot - trace.terms["-e'alpha e"] - trace.terms["-r'K_r r"]) / np.maximum(trace.r_norm, 1e-300)
    inside = np.all((trace.chi >= fit.chi_min - 1e-12) & (trace.chi <= fit.chi_max + 1e-12), axis=1)
    # (29)-(31) term by term and (32) with the run's own |w~|_F, |Delta~|, |p~| (tighter than (34))
    rn = trace.r_norm
    wt, dt, pt = trace.tilde_norms["w_F"], trace.tilde_norms["Delta"], trace.tilde_norms["p"]
    n_out = const.n_out
    lhs29 = np.abs(trace.terms["r'w'xi"])
    rhs29 = (const.a0 + const.a1 * dt + const.a2 * pt) * rn
    lhs30 = np.abs(trace.terms["D'(dphi/dD)'w~r"])
    rhs30 = const.a3 * np.sqrt(n_out) * wt * rn
    lhs31 = np.abs(trace.terms["p'(dphi/dp)'w~r"])
    rhs31 = const.a4 * np.sqrt(n_out) * wt * rn
    rhs32 = (
        trace.terms["-e'alpha e"]
        + trace.terms["-r'K_r r"]
        + rn
        * (
            const.a0
            + const.eps_bar
            + (const.a3 + const.a4) * np.sqrt(n_out) * wt
            + const.k_w * (wt * const.w_norm - wt**2)
            + const.a1 * dt
            + const.k_delta * (dt * const.Delta_norm - dt**2)
            + const.a2 * pt
            + const.k_p * (pt * const.p_norm - pt**2)
        )
    )
    margin32 = rhs32 - Vdot
    return {
        "samples_checked": int(len(Vdot)),
        "samples_violated_34": int(np.sum(margin < 0)),
        "fraction_holding_34": float(np.mean(margin >= 0)),
        "worst_margin_34": float(margin.min()),
        "rhs_34_constant_term": float(const.gamma**2 / (4 * const.delta)),
        "max_Vdot": float(Vdot.max()),
        "sandwich_violations": int(np.sum(~sandwich_ok)),
        "ultimate_bound_z": const.ultimate_bound_z,
        "observed_max_z_after_transient": zmax,
        "transient_s": transient_s,
        "bound_over_observed": float(const.ultimate_bound_z / zmax) if zmax > 0 else float("inf"),
        "gamma_a_priori": const.gamma,
        "gamma_needed_by_run": float(need.max()),
        "samples_violated_29": int(np.sum(lhs29 > rhs29)),
        "samples_violated_30": int(np.sum(lhs30 > rhs30)),
        "samples_violated_31": int(np.sum(lhs31 > rhs31)),
        "max_ratio_29": float(np.max(lhs29 / np.maximum(rhs29, 1e-300))),
        "max_ratio_30": float(np.max(lhs30 / np.maximum(rhs30, 1e-300))),
        "max_ratio_31": float(np.max(lhs31 / np.maximum(rhs31, 1e-300))),
        "samples_violated_32": int(np.sum(margin32 < 0)),
        "worst_margin_32": float(margin32.min()),
        "eps_bar": fit.eps_bar,
        "max_eps_along_run": float(trace.eps_norm.max()),
        "eps_bar_exceeded": bool(trace.eps_norm.max() > fit.eps_bar),
        "fraction_chi_in_fit_range": float(np.mean(inside)),
        "time_in_boundary_layer_fraction": float(np.mean(trace.in_layer)),
        "passed": bool(
            np.all(margin >= 0)
            and np.all(sandwich_ok)
            and np.all(margin32 >= 0)
            and np.all(lhs29 <= rhs29)
            and np.all(lhs30 <= rhs30)
            and np.all(lhs31 <= rhs31)
        ),
    }


# ====================================================================== V_s (65)-(66)
def subtask_check(trace, scenario, e_bar: float, r_bar: float, num_samples: int = 1500) -> dict:
    """(65) along the run and (66) beside the observed ``|y_s|``, with ``c, kappa`` of (65)
    from :func:`safl.analysis.bounds.subtask_bound.a_priori_constants` (the redundant extension's
    a-priori analysis, reused) for the given bounds ``e_bar`` [m], ``r_bar`` [rad/s]."""

    k = subtask_constants(scenario, e_bar=e_bar, r_bar=r_bar, num_samples=num_samples)
    ys = trace.ys
    rhs = -k.c * ys * ys + k.kappa  # (65)
    margin = rhs - trace.Vsdot_a
    b66 = bound_66(trace.t - trace.t[0], abs(ys[0]), k.c, k.kappa)  # (66)
    after = trace.t >= TRANSIENT_S
    ymax = float(np.abs(ys[after]).max()) if np.any(after) else float(np.abs(ys).max())
    return {
        "e_bar": e_bar,
        "r_bar": r_bar,
        "c": k.c,
        "kappa": k.kappa,
        "beta2": k.beta2,
        "B": k.B,
        "samples_checked": int(len(ys)),
        "samples_violated_65": int(np.sum(margin < 0)),
        "fraction_holding_65": float(np.mean(margin >= 0)),
        "worst_margin_65": float(margin.min()),
        "samples_violated_66": int(np.sum(b66 < np.abs(ys))),
        "worst_margin_66": float(np.min(b66 - np.abs(ys))),
        "ultimate_bound_y_s": k.ultimate,
        "trivial_bound_y_s": k.trivial_bound,
        "observed_max_y_s_after_transient": ymax,
        "bound_over_observed": float(k.ultimate / ymax) if ymax > 0 else float("inf"),
        "passed": bool(np.all(margin >= 0) and np.all(b66 >= np.abs(ys))),
    }


# ====================================================================== the whole check
def check_lyapunov(
    scenario,
    *,
    duration_s: float | None = None,
    tol: float | None = None,
    spec=None,
    stride: int = 1,
    subtask_samples: int = 1500,
    result=None,
    design=None,
    progress=None,
    tight: bool = True,
    check_samples: int | None = None,
) -> dict:
    """Simulates ``scenario`` (a :class:`~safl.models.scenarios.io.Scenario`), then reports the
    model facts, the fit, the Vdot (a)/(b) comparison, the a-priori constants and the bound
    checks. ``report["passed"]`` is False when a check fails: Property 2 not at round-off,
    (a) and (b) not within ``tol`` of the summed term magnitudes, (22)/(34) [or (65)/(66)]
    violated. ``result`` (kept diagram) skips the simulation; ``design`` is the assumed
    design (:class:`~safl.analysis.bounds.lyapunov.AssumedDesign`); ``progress(t)`` is passed to
    the simulation. ``tight`` adds ``bounds.a_priori_tight``, ``bounds.a_posteriori``,
    ``bounds.sampling_checks`` and ``bounds.observed`` (:mod:`safl.analysis.bounds.uub_tight`,
    :mod:`safl.analysis.bounds.certificate`; docs/bounds.md), each sampling check on ``check_samples``
    states (default :data:`~safl.analysis.bounds.uub_tight.NUM_CHECK_SAMPLES`)."""
    tol = VDOT_TOL if tol is None else tol
    if result is None:
        sc = copy.deepcopy(scenario)
        if duration_s is not None:
            sc.duration_s = float(duration_s)
        result = simulate(sc, keep_diagram=True, progress=progress)
    sc = result.scenario
    loop = result.closed_loop
    model = PlantModel(loop.plant, loop.arm)
    design = design or AssumedDesign(gains=sc.gains, kinematic=getattr(sc.law, "kinematic_adaptation", None))
    # ---- a priori: model facts, fit, constants (nothing here reads the run)
    p2 = check_property_2(model)
    inertia = cached_inertia_bounds(model)
    fit, net, _ = ideal_parameters(sc, model, spec=spec, gains=design.gains)
    const = a_priori_constants(sc, fit, net, model, gains=design.gains, kinematic=design.kinematic, inertia=inertia)
    # ---- along the run
    trace = analyse_run(result, fit=fit, design=design, model=model, stride=stride)
    comp = trace.comparison(tol)
    bounds = check_bounds(trace, const, fit)
    tight_ok = True
    if tight:
        tight_ok = _add_tight_bounds(bounds, const, result, trace, sc, fit, net, model, inertia, design, check_samples)
    report = {
        "scenario": sc.name,
        "law": sc.law.name,
        "duration_s": float(result.t[-1]),
        "property_1": inertia.as_dict(),
        "property_2": p2.as_dict(),
        "property_2_passed": bool(p2.bias_error < 1e-10 and p2.skew_error < 1e-10),
        "fit": fit.summary(),
        "constants": const.as_dict(),
        "vdot_comparison": comp,
        "bounds": bounds,
        "lyapunov_function": {"known": "V1 (20)", "uncertain": "V2 (45)", "redundant": "V1 (20) with f of (57)"}[
            sc.law.name
        ],
    }
    if sc.law.name == "redundant":
        # a priori: |e| <= min(ultimate bound, max_task_error_m) (a run that exceeds the guard aborts),
        # |r| <= the ultimate bound on |z|
        e_bar = float(min(const.ultimate_bound_z, sc.max_task_error_m))
        report["subtask_a_priori"] = subtask_check(
            trace, sc, e_bar=e_bar, r_bar=const.ultimate_bound_z, num_samples=subtask_samples
        )
        e_obs, r_obs = float(trace.e_norm.max()), float(trace.r_norm.max())
        report["subtask_run_bounds_diagnostic"] = subtask_check(
            trace, sc, e_bar=e_obs, r_bar=r_obs, num_samples=subtask_samples
        )
    passed = report["property_2_passed"] and comp["passed"] and bounds["passed"] and tight_ok
    if sc.law.name == "redundant":
        passed = passed and report["subtask_a_priori"]["passed"]
    report["passed"] = bool(passed)
    report["_trace"] = trace
    report["_constants"] = const
    return report


#: seed of the sampling checks' states
SAMPLING_SEED = 20261216


def _add_tight_bounds(bounds, const, result, trace, sc, fit, net, model, inertia, design, check_samples) -> bool:
    """The tightened a-priori bound, its sampling checks, the certificate and the fine-grid
    observation, into ``bounds``; returns whether they all pass (0 violations, every negative
    control caught, the certificate holds)."""
    from safl.analysis.bounds import uub_tight
    from safl.analysis.bounds.certificate import certificate

    num = check_samples or uub_tight.NUM_CHECK_SAMPLES
    tconst, sup = uub_tight.tight_constants(sc, fit, net, inertia, gains=design.gains, model=model)
    rng = np.random.default_rng(SAMPLING_SEED)
    checks = uub_tight.sampling_checks(net, fit, sup, tconst, design.gains, model, inertia, rng, num=num)
    cert = certificate(result, trace, sc, model, net, gains=design.gains)
    obs = cert.pop("observed")
    zmax = obs["max_z_after_T"]
    bounds["observed"] = obs
    bounds["paper_chain"] = {
        "ultimate_bound_z": const.ultimate_bound_z,
        "bound_over_observed": float(const.ultimate_bound_z / zmax),
        **uub_tight.paper_shares(const, design.gains),
    }
    bounds["a_priori_tight"] = {
        **tconst.as_dict(),
        "bound_over_observed": float(tconst.ultimate_bound_z / zmax),
        "tighter_than_paper_chain": float(const.ultimate_bound_z / tconst.ultimate_bound_z),
    }
    bounds["a_posteriori"] = cert
    bounds["_grid"] = cert.pop("_grid")
    bounds["sampling_checks"] = checks
    ok = all(c["violations"] == 0 and c["negative_control_violations"] > 0 for c in checks.values())
    return bool(ok and cert["certificate_holds"])


def public_report(report: dict) -> dict:
    """``report`` without the private entries (the trace and constants objects), JSON-ready."""

    def clean(v):
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items() if not str(k).startswith("_") and k != "t"}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        if isinstance(v, np.ndarray):
            return v.tolist()
        if isinstance(v, (np.floating, np.integer, np.bool_)):
            return v.item()
        return v

    return clean(report)


def format_report(report: dict) -> str:
    """The figures of :func:`check_lyapunov` as text."""
    r = public_report(report)
    c, b, v = r["constants"], r["bounds"], r["vdot_comparison"]
    lines = [
        f"scenario {r['scenario']} (law {r['law']}, {r['lyapunov_function']}), {r['duration_s']:g} s",
        f"Property 1: m1 = {r['property_1']['m1']:.6g}, m2 = {r['property_1']['m2']:.6g} "
        f"({r['property_1']['num_samples']} grid samples, margin {r['property_1']['margin']:.3g})",
        f"Property 2: |C qdot - CalcBiasTerm| rel {r['property_2']['bias_rel_error']:.2e}, "
        f"skew(Mdot - 2C) rel {r['property_2']['skew_rel_error']:.2e}",
        f"fit of (13): eps_bar = {r['fit']['eps_bar']:.4g} N m (fit max {r['fit']['eps_max_fit']:.4g}, "
        f"validation max {r['fit']['eps_max_validation']:.4g}, |f| rms {r['fit']['f_rms']:.4g})",
        f"Vdot (a) vs (b): max |a - b| / sum|terms| = {v['max_mismatch_over_term_scale']:.3e} "
        f"(tol {v['tol']:g}) over {v['num_samples']} samples -> {'ok' if v['passed'] else 'FAIL'}",
        f"constants: c = {c['c']:.4g}, a0..a4 = {c['a0']:.4g}, {c['a1']:.4g}, {c['a2']:.4g}, {c['a3']:.4g}, "
        f"{c['a4']:.4g}; gamma = {c['gamma']:.4g}, delta = {c['delta']:.4g}, beta = {c['beta']:.4g}",
        f"(34): {b['samples_checked']} samples, {b['samples_violated_34']} violated, worst margin "
        f"{b['worst_margin_34']:.4g}; sandwich (22)/(46) violations {b['sandwich_violations']}",
        f"(29)-(31) violated at {b['samples_violated_29']}, {b['samples_violated_30']}, {b['samples_violated_31']} "
        f"samples (max lhs/rhs {b['max_ratio_29']:.3g}, {b['max_ratio_30']:.3g}, {b['max_ratio_31']:.3g}); "
        f"(32) with the run's |w~|, |D~|, |p~|: {b['samples_violated_32']} violated, worst margin "
        f"{b['worst_margin_32']:.4g}",
        f"ultimate bound |z| <= {b['ultimate_bound_z']:.4g} vs observed max {b['observed_max_z_after_transient']:.4g}"
        f" after {b['transient_s']:g} s (ratio {b['bound_over_observed']:.3g}); gamma needed by the run "
        f"{b['gamma_needed_by_run']:.4g}; max |eps| along run {b['max_eps_along_run']:.4g}",
    ]
    if "a_priori_tight" in b:
        o, t, ap = b["observed"], b["a_priori_tight"], b["a_posteriori"]
        lines.append(
            f"observed max |z| over t >= {o['T_s']:g} s on a {o['grid_s']:g} s grid: {o['max_z_after_T']:.4g} "
            f"(still decaying at T: {o['still_decaying_at_T']}); "
            f"paper chain {b['paper_chain']['ultimate_bound_z']:.4g} "
            f"(ratio {b['paper_chain']['bound_over_observed']:.3g})"
        )
        lines.append(
            f"tight a-priori bound (docs/bounds.md): |z| <= {t['ultimate_bound_z']:.4g} "
            f"(ratio {t['bound_over_observed']:.3g}"
            f", gamma {t['gamma']:.4g}, c {t['c']:g}){'' if t['valid'] else ' not valid: ' + t['reason']}"
        )
        lines.append(
            f"a-posteriori certificate: |z| <= {ap['ultimate_bound_z']:.4g} (ratio {ap['bound_over_observed']:.3g}), "
            f"holds {ap['certificate_holds']} ({ap['reason']}); identity rel. error {ap['identity_rel_error']:.2e}"
        )
        for name, c in b["sampling_checks"].items():
            lines.append(
                f"sampling check {name}: {c['samples']} samples, {c['violations']} violations, worst margin "
                f"{c['worst_margin']:.4g}; negative control x{c['negative_control_factor']:g}: "
                f"{c['negative_control_violations']} violations"
            )
    for key in ("subtask_a_priori", "subtask_run_bounds_diagnostic"):
        if key in r:
            s = r[key]
            lines.append(
                f"{key}: e_bar = {s['e_bar']:.4g}, r_bar = {s['r_bar']:.4g}: c = {s['c']:.4g}, "
                f"kappa = {s['kappa']:.4g}; (65) {s['samples_checked']} samples, "
                f"{s['samples_violated_65']} violated, worst margin {s['worst_margin_65']:.4g}; (66) "
                f"violated at {s['samples_violated_66']}, worst margin {s['worst_margin_66']:.4g}; "
                f"ultimate |y_s| <= {s['ultimate_bound_y_s']:.4g} "
                f"vs observed max {s['observed_max_y_s_after_transient']:.4g}"
            )
    lines.append("PASSED" if r["passed"] else "FAILED")
    return "\n".join(lines)


def plot_report(report: dict, title: str | None = None):
    """Figure of a :func:`check_lyapunov` report: V(t); Vdot (a), (b); |Vdot| beside the
    right-hand side of (34) (log scale); |z(t)| beside the ultimate bound (log scale)."""
    import matplotlib.pyplot as plt

    tr, const = report["_trace"], report["_constants"]
    rhs = -const.beta * tr.z_norm**2 + const.gamma**2 / (4 * const.delta)
    nrow = 5 if tr.Vs is not None else 4
    fig, ax = plt.subplots(nrow, 1, figsize=(8, 2.3 * nrow), sharex=True)
    ax[0].plot(tr.t, tr.V, label="V")
    ax[0].set_ylabel("V")
    ax[0].legend()
    ax[1].plot(tr.t, tr.Vdot_a, label="Vdot (a): grad V . Drake derivatives")
    ax[1].plot(tr.t, tr.Vdot_b, "--", label="Vdot (b): closed form (26)-(28)")
    ax[1].set_ylabel("Vdot")
    ax[1].legend(fontsize=8)
    ax[2].semilogy(tr.t, np.abs(tr.Vdot_a), label="|Vdot|")
    ax[2].semilogy(tr.t, np.abs(rhs), label="-beta |z|^2 + gamma^2/(4 delta)  (34)")
    ax[2].semilogy(tr.t, np.maximum(tr.mismatch, 1e-300), ":", label="|(a) - (b)|")
    ax[2].legend(fontsize=8)
    ax[3].semilogy(tr.t, tr.z_norm, label="|z| = |[e; r]|")
    ax[3].axhline(const.ultimate_bound_z, color="C3", label="ultimate bound from (22), (34)")
    ax[3].legend(fontsize=8)
    if tr.Vs is not None:
        sub = report.get("subtask_a_priori", {})
        ax[4].plot(tr.t, tr.Vsdot_a, label="Vdot_s (a)")
        ax[4].plot(tr.t, tr.Vsdot_b, "--", label="Vdot_s (b): (63)")
        if sub:
            ax[4].plot(tr.t, -sub["c"] * tr.ys**2 + sub["kappa"], label="-c y_s^2 + kappa (65)")
        ax[4].legend(fontsize=8)
    ax[-1].set_xlabel("t [s]")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig
