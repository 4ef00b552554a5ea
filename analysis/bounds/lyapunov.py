"""Lyapunov functions of the proofs along logged trajectories: V_1 (20), V_2 (45), V_s (64).

``Vdot`` is computed two independent ways at every logged sample:

(a) **Chain rule through Drake.** ``V(q, qdot, theta, x_d, xdot_d)`` is differentiated in the
    direction of the closed loop's own time derivative: the root context of the kept
    diagram is set to the logged state and ``diagram.EvalTimeDerivatives`` gives
    ``(qdot, qddot)`` of the plant and ``theta_dot`` of the controller (whatever the
    controller actually integrates); ``x_d`` moves with ``(xdot_d, xddot_d)``. The error
    part ``e^T e / 2 + r^T M r / 2`` is differentiated by forward-mode autodiff (one
    direction) through the plant's ``M(q)``, ``x(q)``, ``J(q)``; the estimation-error part
    is a quadratic form, differentiated exactly.

(b) **The proof's closed form.** From (24) with (10)/(40) (docs/paper-corrections.md §1), (19)/(44)
    (item 2), the Taylor split (27) with ``xi`` computed exactly (item 6), and the updates
    (16)-(18) [and (43)] substituted with the signs of docs/paper-corrections.md §10-§11, plus the
    projection's removal ``pi = theta_dot_0 - Proj(theta_dot_0)``:

    .. math::

        \\dot V_1 = -e^T\\alpha e - r^T K_r r + [e^T J r - r^T J^T e] + r^T(\\tfrac12\\dot M - C) r
            + r^T\\epsilon + r^T w^T\\xi + k_w\\|r\\|\\mathrm{tr}(\\tilde w^T\\hat w)
            + k_\\Delta\\|r\\|\\tilde\\Delta^T\\hat\\Delta + k_p\\|r\\|\\tilde p^T\\hat p
            + \\Delta^T(\\partial\\hat\\phi/\\partial\\hat\\Delta)^T\\tilde w r
            + p^T(\\partial\\hat\\phi/\\partial\\hat p)^T\\tilde w r
            + \\mathrm{tr}(\\tilde w^T\\Gamma_w^{-1}\\pi_w) + \\tilde\\Delta^T\\Gamma_\\Delta^{-1}\\pi_\\Delta
            + \\tilde p^T\\Gamma_p^{-1}\\pi_p

    (the bracket and the skew term vanish by construction / Property 2 and are kept so
    that a wrong sign shows). For V_2 add ``-e^T W_J Phi_tilde`` (the ``-J_tilde qdot`` of
    (40)), ``+Phi_tilde^T W_J^T e`` (the update (43)) and ``Phi_tilde^T Gamma_J^{-1} pi_J``;
    ``J`` is ``J_hat``. Every quantity comes from the logged state, the plant and this
    package's own formulas (:mod:`safl.analysis.bounds.error_dynamics`), with the *assumed*
    design (gains, signs), never from the controller's code.

For V_s (64): (a) ``y_s J_s qdot`` with Drake's ``qdot``; (b) ``y_s`` times (63) with the
logged ``r`` (so that a controller whose ``g`` differs from the assumed (60) is caught).

Agreement is judged against the sum of the magnitudes of the terms of (b): a relative
error is meaningless where ``Vdot`` changes sign. All terms are exact (autodiff, closed
forms); the only approximate one is the redundant case's ``d/dt[(I - J^+J) g(q)]``
(Richardson central difference, see :mod:`safl.analysis.bounds.error_dynamics`), which enters
(a) through the autodiff seed of ``(I - J^+J) g`` and (b) through ``f`` of (57).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from safl.analysis.bounds.error_dynamics import Case, case_for_scenario, chi_vector, subtask_pieces
from safl.analysis.bounds.ideal_network import IdealParameters, ideal_parameters
from safl.analysis.bounds.model_facts import PlantModel
from safl.systems.control.feedback_gain import apply_gain
from safl.systems.control.fuzzy import FuzzyNetwork
from safl.systems.control.projection import BoxBounds, project

#: default tolerance of the (a) vs (b) comparison, relative to the summed term magnitudes
VDOT_TOL = 1e-6


@dataclass
class LyapunovTrace:
    """``V`` and ``Vdot`` (both ways) along a run.

    Arrays have one entry per logged sample. ``terms`` maps each closed-form term of (b)
    to its values; ``term_scale = sum |terms|``; ``mismatch = |Vdot_a - Vdot_b|``.
    """

    law: str
    t: np.ndarray
    V: np.ndarray
    V_err: np.ndarray
    V_adapt: np.ndarray
    Vdot_a: np.ndarray
    Vdot_b: np.ndarray
    terms: dict
    term_scale: np.ndarray
    mismatch: np.ndarray
    z_norm: np.ndarray
    e_norm: np.ndarray
    r_norm: np.ndarray
    eps_norm: np.ndarray
    in_layer: np.ndarray
    chi: np.ndarray
    tilde_norms: dict = field(default_factory=dict)
    f: np.ndarray | None = None  # f of (12)/(41)/(57) from the plant, (N, n) [N m]
    eps: np.ndarray | None = None  # eps = f - w^T phi (13), (N, n) [N m]
    ys: np.ndarray | None = None
    Vs: np.ndarray | None = None
    Vsdot_a: np.ndarray | None = None
    Vsdot_b: np.ndarray | None = None
    Vs_terms: dict | None = None
    #: d/dt (e'e/2 + r'Mr/2) from Drake's derivatives (part (a) without the estimation errors)
    Vdot_err_a: np.ndarray | None = None
    #: the compensation w_hat^T phi_hat at each sample, (N, n) [N m]
    u_hat: np.ndarray | None = None
    e_vec: np.ndarray | None = None  # (N, m)
    r_vec: np.ndarray | None = None  # (N, n)
    vdot: np.ndarray | None = None  # Drake's joint accelerations, (N, n)
    theta_dot: np.ndarray | None = None  # the controller's state derivative, (N, n_theta)

    def comparison(self, tol: float = VDOT_TOL) -> dict:
        """Worst ``mismatch / term_scale`` and whether it is within ``tol``."""
        rel = self.mismatch / np.maximum(self.term_scale, 1e-300)
        out = {
            "num_samples": int(len(self.t)),
            "max_mismatch_over_term_scale": float(rel.max()),
            "max_abs_mismatch": float(self.mismatch.max()),
            "tol": tol,
            "worst_time_s": float(self.t[int(np.argmax(rel))]),
            "passed": bool(rel.max() <= tol),
        }
        if self.Vsdot_a is not None:
            scale_s = sum(np.abs(v) for v in self.Vs_terms.values())
            rel_s = np.abs(self.Vsdot_a - self.Vsdot_b) / np.maximum(scale_s, 1e-300)
            out["Vs_max_mismatch_over_term_scale"] = float(rel_s.max())
            out["Vs_passed"] = bool(rel_s.max() <= tol)
            out["passed"] = out["passed"] and out["Vs_passed"]
        return out


def _ad(values, derivs) -> np.ndarray:
    return np.array([AutoDiffXd(float(v), np.array([float(d)])) for v, d in zip(values, derivs)], dtype=object)


def _inv2(A):
    """Inverse of a 2 x 2 (object or float) matrix in closed form."""
    a, b, c, d = A[0, 0], A[0, 1], A[1, 0], A[1, 1]
    det = a * d - b * c
    return np.array([[d / det, -b / det], [-c / det, a / det]], dtype=object)


class _DiagramProbe:
    """Sets the kept diagram's root context to a logged state and returns the derivatives."""

    def __init__(self, loop):
        self.loop = loop
        self.diagram = loop.diagram
        self.context = self.diagram.CreateDefaultContext()
        N = self.context.num_continuous_states()
        self.context.SetContinuousState(np.arange(N, dtype=float))
        pc = loop.plant.GetMyContextFromRoot(self.context)
        cc = loop.controller.GetMyContextFromRoot(self.context)
        self.plant_index = pc.get_continuous_state_vector().CopyToVector().astype(int)
        nc = loop.controller.num_estimates
        self.ctrl_index = cc.get_continuous_state_vector().CopyToVector().astype(int) if nc else np.zeros(0, int)
        self.context.SetContinuousState(np.zeros(N))
        self.nq = loop.plant.num_positions()
        self.q_idx = np.array([j.position_start() for j in loop.arm.joints])
        self.v_idx = np.array([j.velocity_start() for j in loop.arm.joints])
        # the faults' one-shot switches (payload pick-up, friction step): discrete states that the
        # default context holds at 0; derivatives() sets them as the run had them at time t
        self.switches = []
        faults = getattr(loop, "faults", None)
        if faults is not None:
            cfg = faults.config
            for system, t_switch in ((faults.pickup, cfg.payload_time_s), (faults.friction, cfg.friction_step_time_s)):
                if system is not None and t_switch > 0:
                    self.switches.append((system, float(t_switch)))

    def derivatives(self, t, q, v, theta):
        ctx = self.context
        ctx.SetTime(float(t))
        for system, t_switch in self.switches:
            sc = system.GetMyMutableContextFromRoot(ctx)
            for i in range(sc.num_discrete_state_groups()):
                sc.get_mutable_discrete_state(i).SetAtIndex(0, 1.0 if t > t_switch else 0.0)
        x = ctx.get_continuous_state_vector().CopyToVector()
        plant_x = np.zeros(len(self.plant_index))
        plant_x[self.q_idx] = q
        plant_x[self.nq + self.v_idx] = v
        x[self.plant_index] = plant_x
        x[self.ctrl_index] = theta
        ctx.SetContinuousState(x)
        d = self.diagram.EvalTimeDerivatives(ctx).CopyToVector()
        dp = d[self.plant_index]
        return dp[self.q_idx], dp[self.nq + self.v_idx], d[self.ctrl_index]


@dataclass
class AssumedDesign:
    """What the analysis assumes the controller does (defaults: the scenario's own design).

    ``e_dot_sign = -1`` uses the misprinted ``-J_hat r`` of (40); ``phi_update_sign = -1``
    assumes (43) with its sign flipped; ``subtask`` replaces the assumed ``k_s, c_s, psi``.
    """

    gains: object
    kinematic: object = None
    e_dot_sign: float = 1.0
    phi_update_sign: float = 1.0
    subtask: object = None  # SubtaskConfig of (60)-(61); None: the scenario's


def analyse_run(
    result,
    *,
    fit: IdealParameters | None = None,
    design: AssumedDesign | None = None,
    model: PlantModel | None = None,
    stride: int = 1,
    allow_faults: bool = False,
) -> LyapunovTrace:
    """V and Vdot (a), (b) along ``result`` (a :class:`~safl.analysis.runs.simulation.SimulationResult`
    simulated with ``keep_diagram=True``).

    Args:
        fit: the ideal parameters (default: :func:`~safl.analysis.bounds.ideal_network.ideal_parameters`
            of the scenario, which does not look at the run).
        design: the assumed design (gains, signs); default: the scenario's.
        model: the plant model (default: the run's own plant).
        stride: analyse every ``stride``-th logged sample.
        allow_faults: analyse a run whose plant has faults (``scenario.faults``) against
            ``model`` (pass the nominal one): Vdot (a) is then the derivative along the faulted
            plant and (b) the nominal proof's closed form, so they disagree where the fault acts
            (what :mod:`safl.analysis.bounds.certificate` reports).
    """
    if result.closed_loop is None:
        raise ValueError("result: simulate(..., keep_diagram=True) is needed for Vdot (a)")
    sc = result.scenario
    _require_ideal_simulation(sc, allow_faults=allow_faults)
    loop = result.closed_loop
    model = model or PlantModel(loop.plant, loop.arm)
    design = design or AssumedDesign(gains=sc.gains, kinematic=getattr(sc.law, "kinematic_adaptation", None))
    g = design.gains
    for name in ("Gamma_w", "Gamma_delta", "Gamma_p"):
        if not getattr(g, name) > 0:
            raise ValueError(
                f"design.gains.{name}: V_1 (20) needs a positive definite adaptation gain, got {getattr(g, name)}"
            )
    if fit is None:
        fit, net, _ = ideal_parameters(sc, model, gains=g)
    else:
        net = FuzzyNetwork(g.rules_per_input, g.input_scaling or None)
    law = sc.law.name
    scen = copy.copy(sc)
    case = _case(scen, model, design)
    probe = _DiagramProbe(loop)
    a, b, n = net.a, net.b, model.n
    nw = a * n
    pc = g.projection
    w_lo, w_hi, w_ly = -pc.w_max, pc.w_max, pc.w_layer
    p_lo, p_hi, p_ly = -pc.p_max, pc.p_max, pc.p_layer
    d_lo, d_hi, d_ly = pc.delta_min, pc.delta_max, pc.delta_layer
    w_box = BoxBounds.make(w_lo, w_hi, w_ly, nw, "projection.w")
    p_box = BoxBounds.make(p_lo, p_hi, p_ly, b, "projection.p")
    d_box = BoxBounds.make(d_lo, d_hi, d_ly, b, "projection.delta")
    alpha = np.asarray(g.alpha, float)
    K_r = np.asarray(g.K_r, float)
    Phi_true = np.asarray(model.arm.link_lengths, float)
    traj = loop.trajectory

    idx = np.arange(0, len(result.t), max(1, int(stride)))
    out = {
        k: []
        for k in (
            "V",
            "V_err",
            "V_adapt",
            "Va",
            "Vb",
            "scale",
            "z",
            "e",
            "r",
            "eps",
            "layer",
            "chi",
            "wt",
            "pt",
            "dt",
            "Jt",
            "ys",
            "Vs",
            "Vsa",
            "Vsb",
            "f",
            "epsv",
            "Verr_dot",
            "u_hat",
            "e_vec",
            "r_vec",
            "vdot",
            "theta_dot",
        )
    }
    terms_all: dict = {}
    vs_terms_all: dict = {}
    for k in idx:
        t = float(result.t[k])
        q, v = result.q[k], result.v[k]
        theta = result.estimates[k]
        x_d, xd_d, xdd_d = traj.evaluate(t)
        comp = theta[: nw + 2 * b]
        w_hat = comp[:nw].reshape(a, n)
        p_hat = comp[nw : nw + b]
        d_hat = comp[nw + b : nw + 2 * b]
        law_state = theta[nw + 2 * b :]

        # ---------------------------------------------------------------- (a)
        qdot, vdot, theta_dot = probe.derivatives(t, q, v, theta)
        Verr, Verr_dot = _v_err_and_rate(
            model, case, q, v, qdot, vdot, x_d, xd_d, xdd_d, law_state, theta_dot[nw + 2 * b :]
        )
        w_t = fit.w - w_hat
        p_t = fit.p - p_hat
        d_t = fit.delta - d_hat
        Vad = 0.5 * (np.sum(w_t * w_t) / g.Gamma_w + d_t @ d_t / g.Gamma_delta + p_t @ p_t / g.Gamma_p)  # (20)
        Vad_dot = -(
            np.sum(w_t.reshape(-1) * theta_dot[:nw]) / g.Gamma_w
            + d_t @ theta_dot[nw + b : nw + 2 * b] / g.Gamma_delta
            + p_t @ theta_dot[nw : nw + b] / g.Gamma_p
        )
        if law == "uncertain":
            GJ = np.asarray(design.kinematic.Gamma_J, float)
            Phi_t = Phi_true - law_state
            Vad += 0.5 * np.sum(Phi_t * Phi_t / GJ)  # (45)
            Vad_dot += -np.sum(Phi_t * theta_dot[nw + 2 * b :] / GJ)
        Va = Verr_dot + Vad_dot

        # ---------------------------------------------------------------- (b)
        st = case.state(q, v, x_d, xd_d, xdd_d, law_state if law == "uncertain" else None)
        e, r = st.e, st.r
        rn = float(np.linalg.norm(r))
        chi = chi_vector(st, x_d, xd_d, xdd_d)
        phi_hat = net.phi(p_hat, d_hat, chi)
        Jp, JD = net.jacobians(p_hat, d_hat, chi)
        phi_id = net.phi(fit.p, fit.delta, chi)
        eps = st.f - fit.w.T @ phi_id  # (13)
        xi = phi_id - phi_hat - Jp @ p_t - JD @ d_t  # (27), exact remainder
        # updates (16)-(18) with the assumed gains, then the projection
        w_dot0 = g.Gamma_w * (np.outer(phi_hat - JD @ d_hat - Jp @ p_hat, r) - g.k_w * rn * w_hat)  # (16)
        d_dot0 = g.Gamma_delta * (JD.T @ (w_hat @ r) - g.k_delta * rn * d_hat)  # (17)
        p_dot0 = g.Gamma_p * (Jp.T @ (w_hat @ r) - g.k_p * rn * p_hat)  # (18)
        pi_w = w_dot0.reshape(-1) - project(w_hat.reshape(-1), w_dot0.reshape(-1), w_box)
        pi_d = d_dot0 - project(d_hat, d_dot0, d_box)
        pi_p = p_dot0 - project(p_hat, p_dot0, p_box)
        A = st.A
        T = {
            "-e'alpha e": -e @ (alpha * e),
            "-r'K_r r": -r @ apply_gain(K_r, r),
            "e'(edot coupling) - r'A'e": design.e_dot_sign * (e @ (A @ r)) - r @ (A.T @ e),
            "r'(Mdot/2 - C)r": r @ ((0.5 * st.Mdot - st.C) @ r),
            "r'eps": r @ eps,
            "r'w'xi": r @ (fit.w.T @ xi),
            "k_w|r|tr(w~'w^)": g.k_w * rn * np.sum(w_t * w_hat),
            "k_D|r|D~'D^": g.k_delta * rn * (d_t @ d_hat),
            "k_p|r|p~'p^": g.k_p * rn * (p_t @ p_hat),
            "D'(dphi/dD)'w~r": fit.delta @ (JD.T @ (w_t @ r)),
            "p'(dphi/dp)'w~r": fit.p @ (Jp.T @ (w_t @ r)),
            "proj_w": np.sum(w_t.reshape(-1) * pi_w) / g.Gamma_w,
            "proj_D": d_t @ pi_d / g.Gamma_delta,
            "proj_p": p_t @ pi_p / g.Gamma_p,
        }
        if law == "uncertain":
            W = case.chain.regressor(q, v)
            raw = -design.phi_update_sign * GJ * (W.T @ e)  # (43)
            pi_J = raw - project(law_state, raw, case.l_bounds)
            T["-e'W_J Phi~ (J~qdot of (40))"] = -e @ (W @ Phi_t)
            T["-Phi~'Gamma_J^-1 raw (43)"] = -np.sum(Phi_t * raw / GJ)
            T["proj_J"] = np.sum(Phi_t * pi_J / GJ)
        Vb = sum(T.values())
        for name, val in T.items():
            terms_all.setdefault(name, []).append(float(val))
        inl = not (
            np.all((w_hat >= w_lo + w_ly) & (w_hat <= w_hi - w_ly))
            and np.all((p_hat >= p_lo + p_ly) & (p_hat <= p_hi - p_ly))
            and np.all((d_hat >= d_lo + d_ly) & (d_hat <= d_hi - d_ly))
        )

        # ---------------------------------------------------------------- V_s (64)
        if law == "redundant":
            ys, ys_dot_a, Ts = _subtask_rates(case, model, q, qdot, st, x_d, xd_d, result.r[k])
            out["ys"].append(ys)
            out["Vs"].append(0.5 * ys * ys)
            out["Vsa"].append(ys * ys_dot_a)
            out["Vsb"].append(sum(Ts.values()))
            for name, val in Ts.items():
                vs_terms_all.setdefault(name, []).append(float(val))

        out["V"].append(Verr + Vad)
        out["V_err"].append(Verr)
        out["V_adapt"].append(Vad)
        out["Va"].append(Va)
        out["Vb"].append(Vb)
        out["scale"].append(sum(abs(x) for x in T.values()))
        out["z"].append(float(np.sqrt(e @ e + r @ r)))
        out["e"].append(float(np.linalg.norm(e)))
        out["r"].append(rn)
        out["eps"].append(float(np.linalg.norm(eps)))
        out["f"].append(st.f)
        out["epsv"].append(eps)
        out["Verr_dot"].append(Verr_dot)
        out["u_hat"].append(w_hat.T @ phi_hat)
        out["e_vec"].append(np.asarray(e, float))
        out["r_vec"].append(np.asarray(r, float))
        out["vdot"].append(np.asarray(vdot, float))
        out["theta_dot"].append(np.asarray(theta_dot, float))
        out["layer"].append(inl)
        out["chi"].append(chi)
        out["wt"].append(float(np.linalg.norm(w_t)))
        out["pt"].append(float(np.linalg.norm(p_t)))
        out["dt"].append(float(np.linalg.norm(d_t)))
        if law == "uncertain":
            out["Jt"].append(float(np.linalg.norm(Phi_t)))
    arr = {k: np.array(v) for k, v in out.items()}
    tr = LyapunovTrace(
        law=law,
        t=result.t[idx],
        V=arr["V"],
        V_err=arr["V_err"],
        V_adapt=arr["V_adapt"],
        Vdot_a=arr["Va"],
        Vdot_b=arr["Vb"],
        terms={k: np.array(v) for k, v in terms_all.items()},
        term_scale=arr["scale"],
        mismatch=np.abs(arr["Va"] - arr["Vb"]),
        z_norm=arr["z"],
        e_norm=arr["e"],
        r_norm=arr["r"],
        eps_norm=arr["eps"],
        in_layer=arr["layer"].astype(bool),
        chi=arr["chi"],
        tilde_norms={
            "w_F": arr["wt"],
            "p": arr["pt"],
            "Delta": arr["dt"],
            **({"Phi_J": arr["Jt"]} if law == "uncertain" else {}),
        },
        f=arr["f"],
        eps=arr["epsv"],
        Vdot_err_a=arr["Verr_dot"],
        u_hat=arr["u_hat"],
        e_vec=arr["e_vec"],
        r_vec=arr["r_vec"],
        vdot=arr["vdot"],
        theta_dot=arr["theta_dot"],
    )
    if law == "redundant":
        tr.ys, tr.Vs, tr.Vsdot_a, tr.Vsdot_b = arr["ys"], arr["Vs"], arr["Vsa"], arr["Vsb"]
        tr.Vs_terms = {k: np.array(v) for k, v in vs_terms_all.items()}
    return tr


def _require_ideal_simulation(sc, allow_faults: bool = False) -> None:
    """The proofs are about the continuous controller on the nominal plant (4): reject
    sampled/sensor/actuator effects and plant faults (Coulomb friction, payloads are not in
    the model the analysis reads) unless ``allow_faults``."""
    checks = [("sim_to_real", sc.sim_to_real)] + ([] if allow_faults else [("faults", sc.faults)])
    for name, cfg in checks:
        if cfg != type(cfg)():
            raise ValueError(
                f"scenario.{name}: the Lyapunov analysis needs the ideal continuous-time simulation "
                f"(all {name} settings at their defaults), got {cfg}"
            )


def _case(scenario, model, design: AssumedDesign) -> Case:
    """The error dynamics of the *assumed* design (gains, subtask, sign of (43))."""
    return case_for_scenario(
        scenario,
        model,
        gains=design.gains,
        kinematic=design.kinematic,
        subtask=design.subtask,
        phi_update_sign=design.phi_update_sign,
    )


def _v_err_and_rate(model: PlantModel, case: Case, q, v, qdot, vdot, x_d, xd_d, xdd_d, law_state, law_dot):
    """``e'e/2 + r'Mr/2`` and its time derivative along the Drake derivatives (autodiff)."""
    q_ad = _ad(q, qdot)
    v_ad = _ad(v, vdot)
    x_d_ad = _ad(x_d, xd_d)  # x_d moving with xdot_d
    xdot_d_ad = _ad(xd_d, xdd_d)  # xdot_d moving with xddot_d
    M, x, J = model.ad_mass_and_kinematics(q_ad)
    e = x_d_ad - x  # (7)
    u = xdot_d_ad + case.alpha * e
    if case.law == "known":
        s = _inv2(J) @ u  # (9)
    elif case.law == "uncertain":
        ph = _ad(law_state, law_dot)
        A = case.chain.jacobian(q_ad, ph)  # J_hat(q, Phi_hat_J) (38)
        s = _inv2(A) @ u  # (37)
    else:
        Jp = J.T @ _inv2(J @ J.T)  # (54)
        ng = case.null_space_term(np.asarray(q, float))
        ng_dot = case.null_space_term_rate(np.asarray(q, float), np.asarray(qdot, float))
        s = Jp @ u + _ad(ng, ng_dot)  # (56)
    r = s - v_ad
    V = 0.5 * (e @ e) + 0.5 * (r @ (M @ r))
    return float(V.value()), float(V.derivatives()[0]) if V.derivatives().size else 0.0


def _subtask_rates(case: Case, model: PlantModel, q, qdot, st, x_d, xd_d, r_logged):
    """``y_s``, ``ydot_s`` from Drake's ``qdot`` (a) and the terms of (63) (b).

    (63) uses the *logged* ``r`` (the controller's output): with the analysis' own ``r``
    (56) it would be an identity for any assumed subtask; with the logged one it holds
    only if the controller's ``r`` is (56) with the assumed ``g`` of (60)."""
    ys, Js, k_s = subtask_pieces(case, q)
    ys_dot_a = float(Js @ qdot)
    Jp = st.extra["J_pinv"]
    N = np.eye(model.n) - Jp @ st.J
    JsN = Js @ N
    Ts = {
        "-k_s|J_s N|^2 y_s^2": -k_s * float(JsN @ JsN) * ys * ys,  # (63) times y_s
        "y_s J_s J^+(xdot_d + alpha e)": ys * float(Js @ (Jp @ (xd_d + case.alpha * st.e))),
        "-y_s J_s r": -ys * float(Js @ np.asarray(r_logged, float)),
    }
    return ys, ys_dot_a, Ts
