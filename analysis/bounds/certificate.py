"""The a-posteriori certificate of a run: the Lyapunov argument of (T0)-(T4)
(:mod:`safl.analysis.bounds.uub_tight`, docs/bounds.md) with the worst-case constants replaced by what
the run realised, and the observed ``|z|`` on a fine grid.

Along the run, ``V_0 = e'e/2 + r'M r/2`` and (the derivative identity, checked against Drake's
derivatives at every logged sample)

    Vdot_0 = -e' alpha e - r' K_r r + r' d  [ - e' W_J Phi~  for the uncertain Jacobian (40) ],
    d = f - w_hat' phi_hat  (the realised residual of the network against the plant's f).

For ``t >= T``: ``Vdot_0 <= -a_e |e|^2 - k |r|^2 + g_T |r| + h_T |e|`` with ``g_T = max |d|``,
``h_T = max |W_J Phi~|`` over ``t >= T`` (measured on the grid), so (T3) gives ``V*`` with these
constants, ``V_0(t) <= max(V_0(T), V*)`` for ``t >= T``, and once ``V_0 <= V*``,
``|z| <= sqrt(2 V* / lambda_1)``, ``lambda_1 = min(1, min_t eig M(q(t)))`` (realised too).

The states between integrator steps are rebuilt on a ``dt`` grid by cubic Hermite
interpolation of ``(q, v)``, ``(v, vdot)`` and ``(theta, theta_dot)`` with the exact derivatives
of the closed loop at the logged samples (Drake's ``EvalTimeDerivatives``).
"""

from __future__ import annotations

import numpy as np
from safl.analysis.bounds.error_dynamics import case_for_scenario, chi_vector
from safl.analysis.bounds.uub_tight import last_step
from safl.analysis.runs.metrics import TRANSIENT_S
from safl.analysis.runs.simulation import FINE_GRID_S, hermite_positions
from safl.systems.control.feedback_gain import lambda_min
from safl.systems.control.fuzzy import FuzzyNetwork

#: the derivative identity must hold to this (relative to the summed term magnitudes)
IDENTITY_TOL = 1e-9
#: window [s] compared at T and at the end of the run (is |z| still decaying at T?)
DECAY_WINDOW_S = 5.0

_V0_TERMS = ("-e'alpha e", "-r'K_r r", "e'(edot coupling) - r'A'e", "r'(Mdot/2 - C)r")


def identity_error(trace) -> tuple[np.ndarray, np.ndarray]:
    """``(rel, closed_form)``: ``|Vdot_0 (a) - Vdot_0 (b)| / sum |terms|`` at each logged sample,
    (a) from Drake's derivatives, (b) the closed form of the module docstring."""
    terms = [trace.terms[k] for k in _V0_TERMS]
    terms.append(np.sum(trace.r_vec * (trace.f - trace.u_hat), axis=1))
    if trace.law == "uncertain":
        terms.append(trace.terms["-e'W_J Phi~ (J~qdot of (40))"])
    b = sum(terms)
    scale = sum(np.abs(x) for x in terms)
    return np.abs(trace.Vdot_err_a - b) / np.maximum(scale, 1e-300), b


def grid_states(result, trace, case, net: FuzzyNetwork, dt: float = FINE_GRID_S) -> dict:
    """``t, |e|, |r|, |z|, V_0, |d|, |W_J Phi~|, eig M`` on a ``dt`` grid (module docstring)."""
    t = result.t
    if len(trace.t) != len(t):
        raise ValueError("certificate: the trace must cover every logged sample (stride 1)")
    tg = np.append(np.arange(t[0], t[-1], dt), t[-1])
    Q = hermite_positions(t, result.q, result.v, tg)
    Vq = hermite_positions(t, result.v, trace.vdot, tg)
    Th = hermite_positions(t, result.estimates, trace.theta_dot, tg)
    traj = result.closed_loop.trajectory
    a, b, n = net.a, net.b, case.model.n
    nw = a * n
    out = {k: np.empty(len(tg)) for k in ("e", "r", "z", "V0", "d", "h", "lam_min", "lam_max")}
    Phi_true = np.asarray(case.model.arm.link_lengths, float)
    for i, (ti, q, v, th) in enumerate(zip(tg, Q, Vq, Th)):
        x_d, xd_d, xdd_d = traj.evaluate(ti)
        law_state = th[nw + 2 * b :] if case.law == "uncertain" else None
        st = case.state(q, v, x_d, xd_d, xdd_d, law_state)
        w_hat = th[:nw].reshape(a, n)
        phi_hat = net.phi(th[nw : nw + b], th[nw + b : nw + 2 * b], chi_vector(st, x_d, xd_d, xdd_d))
        e, r = st.e, st.r
        ev = np.linalg.eigvalsh(st.M)
        out["e"][i], out["r"][i] = np.linalg.norm(e), np.linalg.norm(r)
        out["V0"][i] = 0.5 * e @ e + 0.5 * r @ (st.M @ r)
        out["d"][i] = np.linalg.norm(st.f - w_hat.T @ phi_hat)
        out["lam_min"][i], out["lam_max"][i] = ev[0], ev[-1]
        if case.law == "uncertain":
            out["h"][i] = np.linalg.norm(case.chain.regressor(q, v) @ (Phi_true - law_state))
        else:
            out["h"][i] = 0.0
    out["z"] = np.hypot(out["e"], out["r"])
    out["t"] = tg
    return out


def observed(grid: dict, T: float = TRANSIENT_S, window: float = DECAY_WINDOW_S) -> dict:
    """``max |z|`` over ``t >= T`` on the grid, and whether ``|z|`` is still decaying at ``T``
    (its max over ``[T, T + window]`` above 1.1 times its max over the run's last ``window``)."""
    t, z = grid["t"], grid["z"]
    after = t >= T
    if not np.any(after):
        return {"T_s": T, "max_z_after_T": float("nan"), "still_decaying_at_T": None}
    first = z[after & (t <= T + window)].max()
    last = z[t >= t[-1] - window].max()
    return {
        "T_s": float(T),
        "grid_s": float(np.median(np.diff(t))),
        "grid_points_after_T": int(np.sum(after)),
        "max_z_after_T": float(z[after].max()),
        "time_of_max_s": float(t[after][int(np.argmax(z[after]))]),
        "max_z_first_window": float(first),
        "max_z_last_window": float(last),
        "window_s": float(window),
        "still_decaying_at_T": bool(first > 1.1 * last),
    }


def certificate(result, trace, scenario, model, net: FuzzyNetwork, gains=None, T: float = TRANSIENT_S, grid=None):
    """The a-posteriori bound of ``result`` (module docstring), its premises and whether it holds.
    ``T`` is capped at half the run (a short run has no 10 s transient); the grid is returned
    under ``_grid``."""
    g = gains or scenario.gains
    T = float(min(T, 0.5 * (result.t[-1] - result.t[0]) + result.t[0]))
    case = case_for_scenario(scenario, model, gains=g)
    rel, _ = identity_error(trace)
    grid = grid or grid_states(result, trace, case, net)
    obs = observed(grid, T)
    t = grid["t"]
    after = t >= T
    a_e, k = float(np.min(g.alpha)), lambda_min(g.K_r, model.n)
    g_T = float(grid["d"][after].max())
    h_T = float(grid["h"][after].max())
    lam1 = min(1.0, float(grid["lam_min"][after].min()))
    m2 = float(grid["lam_max"][after].max())
    ls = last_step(g_T, k, a_e, m2, h=h_T)
    ult = float(np.sqrt(2.0 * ls.V_star / lam1))
    V0 = grid["V0"]
    iT = int(np.argmax(after))
    cap = max(V0[iT], ls.V_star)
    inside = V0[after] <= ls.V_star
    entered = float(t[after][int(np.argmax(inside))]) if np.any(inside) else None
    invariance_ok = bool(np.all(V0[after] <= cap * (1 + 1e-9)))
    post = after & (t >= (entered if entered is not None else np.inf))
    z_ok = bool(np.all(grid["z"][post] <= ult)) if np.any(post) else True
    identity = float(rel.max())
    reasons = []
    if identity > IDENTITY_TOL:
        bad = trace.t[rel > IDENTITY_TOL]
        reasons.append(
            f"derivative identity fails from t = {bad[0]:.4g} s (max rel. error {identity:.3g} > {IDENTITY_TOL:g}): "
            "Drake's closed loop is not the model the closed form assumes"
            + (f" (scenario.faults: {scenario.faults})" if scenario.faults.any() else "")
        )
    if not invariance_ok:
        reasons.append("V_0 exceeded max(V_0(T), V*) after T: the measured constants do not bound Vdot_0")
    if entered is None:
        reasons.append(f"V_0 did not reach V* = {ls.V_star:.3g} by the end of the run (the bound is not yet ultimate)")
    if not z_ok:
        reasons.append("|z| exceeded the certified bound after V_0 reached V*")
    holds = not reasons
    return {
        "ultimate_bound_z": ult,
        "bound_over_observed": float(ult / obs["max_z_after_T"]) if obs["max_z_after_T"] > 0 else float("inf"),
        "certificate_holds": bool(holds),
        "reason": "; ".join(reasons) if reasons else "all premises hold along the run",
        "identity_rel_error": identity,
        "identity_tol": IDENTITY_TOL,
        "identity": "Vdot_0 (Drake) = -e'alpha e - r'K_r r + r'(f - w_hat'phi_hat)"
        + (" - e'W_J Phi~" if scenario.law.name == "uncertain" else "")
        + f" at {len(rel)} logged samples",
        "T_s": float(T),
        "g_T_max_residual": g_T,
        "h_T_max_W_J_Phi_tilde": h_T,
        "gamma_needed_over_run": float(grid["d"].max()),
        "lambda1_run": lam1,
        "m2_run": m2,
        "alpha_min": a_e,
        "K_r_min": k,
        "V_star": ls.V_star,
        "V0_at_T": float(V0[iT]),
        "entered_V_star_at_s": entered,
        "invariance_holds": invariance_ok,
        "gamma_shares": {"residual_d": g_T / (g_T + h_T) if g_T + h_T > 0 else 1.0, "W_J_Phi_tilde": h_T / (g_T + h_T)}
        if h_T > 0
        else {"residual_d": 1.0},
        "observed": obs,
        "_grid": grid,
    }


def certify_run(scenario, *, duration_s: float | None = None, T: float = TRANSIENT_S, spec=None, result=None) -> dict:
    """Simulates ``scenario`` (faults allowed) and certifies the run against the *nominal*
    model (the proof's): with a fault the derivative identity fails where the fault acts, and
    the certificate says so. Returns the :func:`certificate` dict (with ``observed``)."""
    import copy

    from safl.analysis.bounds.ideal_network import ideal_parameters
    from safl.analysis.bounds.lyapunov import analyse_run
    from safl.analysis.bounds.model_facts import PlantModel
    from safl.analysis.runs.simulation import simulate

    if result is None:
        sc = copy.deepcopy(scenario)
        if duration_s is not None:
            sc.duration_s = float(duration_s)
        result = simulate(sc, keep_diagram=True)
    sc = result.scenario
    model = PlantModel.from_variant(sc.robot.variant) if sc.faults.any() else None
    if model is None:
        from safl.analysis.bounds.model_facts import PlantModel as _PM

        model = _PM(result.closed_loop.plant, result.closed_loop.arm)
    nominal = copy.deepcopy(sc)
    nominal.faults = type(sc.faults)()
    fit, net, _ = ideal_parameters(nominal, model, spec=spec)
    trace = analyse_run(result, fit=fit, model=model, allow_faults=True)
    return certificate(result, trace, sc, model, net, T=T)
