"""A tightened a-priori ultimate bound on ``|z| = |[e; r]|`` beside the paper's chain (22)-(35)
(:mod:`safl.analysis.bounds.uub`, kept as the reference), and the sampling checks of each of its
inequalities. Derivations: docs/bounds.md; the step names below (T0)-(T4) are its sections.

(T0) Lyapunov function without the parameter errors. The projection keeps every estimate in
its box (``|w_hat_ij| <= w_max``, ``|p_hat_j| <= p_max``, ``Delta_min <= Delta_hat_j <= Delta_max``)
for every trajectory that starts there, so the parameter errors need not be in ``V``:
``V_0 = e'e/2 + r'M r/2`` and, from (10), (19) and Property 2,

    Vdot_0 = -e' alpha e - r' K_r r + r' d,    d = f - w_hat' phi_hat = eps + w' phi - w_hat' phi_hat.

Its constant ``c`` of (22) is 0 (no floor ``sqrt(2 c / lambda_1)``).

(T1) ``sup_chi |(w' phi(p, Delta, chi))_k| <= B_k``, sub-network by sub-network (rule-wise):
``B_k = max(sum_s sup_x F_sk, sum_s sup_x -F_sk)``, ``F_sk(x) = sum_{i in s} w_ik prod_l mu_l(x_l)``,
each sup by branch and bound with interval bounds of the MFs (exact to 2 %; the sub-networks read
disjoint inputs, so the sum of the sups is attained; the paper's ``a_0`` is ``sum_i |w_i|``).

(T2) ``|(w_hat' phi_hat)_k| <= w_max sum_i phi_hat_i <= w_max a`` over the projection box,
attained (all MFs of a sub-network at 1 where ``p_hat_j = Delta_hat_j x``), so
``|d| <= gamma_t = eps_bar + |B + w_max a 1|``.

(T3) The last step solved exactly: ``Vdot_0 <= -a_e E^2 - k rho^2 + gamma_t rho (+ h E)`` with
``E = |e|``, ``rho = |r|``, ``a_e = lambda_min(alpha)``, ``k = lambda_min(K_r)``; outside the
ellipse ``R`` where the right side is >= 0, ``Vdot_0 < 0``; ``V_0 <= E^2/2 + m_2 rho^2/2``, so the
level ``V* = max_R (E^2 + m_2 rho^2)/2`` is ultimately reached (no ``delta``, ``beta``).

(T4) ``|z|^2 <= 2 V_0 / min(1, m_1)`` (Property 1, as (22)), so ``limsup |z| <= sqrt(2 V* / lambda_1)``.

Premises (as the paper's chain): the states stay where ``eps_bar`` (the fit of (13)) and
Property 1's ``m_1, m_2`` (the joint box) hold; the estimates start in the projection box.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
from safl.analysis.bounds.ideal_network import IdealParameters
from safl.systems.control.feedback_gain import lambda_min
from safl.systems.control.fuzzy import NUM_SIGNALS, FuzzyNetwork, membership

#: samples per sampling check (uniform + adversarial + near the maximiser)
NUM_CHECK_SAMPLES = 24000
#: the negative controls scale the checked constant by this (too small for an upper bound)
NEGATIVE_CONTROL_FACTOR = 0.9
#: grid points per input axis of the rule-wise sup (T1)
SUP_GRID = {1: 2001, 2: 201, 3: 31}


# ====================================================================== the network, batched
def phi_batch(net: FuzzyNetwork, P: np.ndarray, D: np.ndarray, chi: np.ndarray) -> np.ndarray:
    """``phi(p, Delta, chi)`` (69) for per-sample parameters: ``P, D`` ``(N, b)``, ``chi`` ``(N, 5 m)``;
    returns ``(N, a)``."""
    param = net.rule_parameter_index()
    k = net.parameter_input_index()
    X = np.atleast_2d(chi)[:, k] * net.input_scaling[k // net.m]
    U = np.atleast_2d(P) - np.atleast_2d(D) * X  # (68)
    return np.prod(membership(U)[:, param], axis=2)


def _group_weights(net: FuzzyNetwork, w: np.ndarray, s: int, k: int) -> np.ndarray:
    P = net.rules_per_group
    return w[s * P : (s + 1) * P, k].reshape(net.rules_per_input)


def _axis_params(net: FuzzyNetwork, vec: np.ndarray, s: int, l: int) -> np.ndarray:
    off = s * net.params_per_group + int(np.sum(net.rules_per_input[:l]))
    return vec[off : off + net.rules_per_input[l]]


# ====================================================================== (T1)
@dataclass
class IdealOutputSup:
    """(T1): ``B[k] = max(sum_s sup F_sk, sum_s sup -F_sk)``; ``argmax[s][k]`` the maximiser found
    (scaled inputs of group s) for the sign that attains ``B[k]``."""

    B: np.ndarray  # (n,)
    B_sk: np.ndarray  # (5, n) the bounds of the attaining sign
    grid_max: np.ndarray  # (n,) the value found at the maximiser (B minus the margin)
    margin: np.ndarray  # (n,)
    argmax: list = field(default_factory=list)


def _group_output(mus: list, W: np.ndarray) -> np.ndarray:
    """``sum_rules W[j_1..j_m] prod_l mus[l][:, j_l]`` at ``N`` points (``mus[l]`` ``(N, Lambda_l)``)."""
    T = mus[0]
    for mu in mus[1:]:
        T = (T[:, :, None] * mu[:, None, :]).reshape(len(T), -1)  # C order, as the rules
    return T @ W.reshape(-1)


def ideal_output_sup(
    net: FuzzyNetwork, fit: IdealParameters, grid: int | None = None, rtol: float = 0.02, max_cells: int = 300000
) -> IdealOutputSup:
    """(T1) of the module docstring, by branch and bound. ``F_sk`` over the supports' union
    (outside it every MF of an axis is 0), cut into cells; over a cell, ``F <= `` the interval
    bound of ``cell_upper`` (exact ranges of each MF on the cell's interval). Cells whose bound
    is below the best value found are dropped, the others split in ``3^m``, until the largest
    bound is within ``rtol`` of the best value (or the next level would exceed ``max_cells``);
    ``B_sk`` is that largest bound."""
    m, n = net.m, fit.w.shape[1]
    G = grid or SUP_GRID[m]
    sup_pm = np.zeros((NUM_SIGNALS, n, 4))  # sup F: value found, bound; sup -F: value found, bound
    argmax = []
    split = np.array(np.meshgrid(*[np.array([-2.0, 0.0, 2.0]) / 3.0] * m, indexing="ij")).reshape(m, -1).T
    for s in range(NUM_SIGNALS):
        ps = [_axis_params(net, fit.p, s, l) for l in range(m)]
        Ds = [_axis_params(net, fit.delta, s, l) for l in range(m)]
        lo = np.array([np.min((ps[l] - 1) / Ds[l]) for l in range(m)])  # union of the supports
        hi = np.array([np.max((ps[l] + 1) / Ds[l]) for l in range(m)])
        c0 = (hi - lo) / (2 * G)  # half-widths of the first cells
        axes = [lo[l] + c0[l] * (1 + 2 * np.arange(G)) for l in range(m)]
        centres0 = np.array(np.meshgrid(*axes, indexing="ij")).reshape(m, -1).T

        def F_at(X, W):  # signed
            out = np.empty(len(X))
            for i0 in range(0, len(X), 100000):
                Xc = X[i0 : i0 + 100000]
                mus = [membership(ps[l][None, :] - Ds[l][None, :] * Xc[:, l : l + 1]) for l in range(m)]
                out[i0 : i0 + 100000] = _group_output(mus, W)
            return out

        def cell_upper(X, c, W):
            """Interval bound of ``sup F`` over each cell: ``mu`` of a bump over an interval lies
            in ``[phi(max |u|), phi(min |u|)]``; the products of these nonnegative ranges bound
            each rule; ``w_i`` takes the upper end where positive, the lower where negative."""
            out = np.empty(len(X))
            Wp, Wn = np.maximum(W, 0).reshape(-1), np.minimum(W, 0).reshape(-1)
            for i0 in range(0, len(X), 100000):
                Xc = X[i0 : i0 + 100000]
                lo_f, hi_f = [], []
                for l in range(m):
                    u1 = ps[l][None, :] - Ds[l][None, :] * (Xc[:, l : l + 1] + c[l])
                    u2 = ps[l][None, :] - Ds[l][None, :] * (Xc[:, l : l + 1] - c[l])
                    amin = np.where((u1 <= 0) & (u2 >= 0), 0.0, np.minimum(np.abs(u1), np.abs(u2)))
                    amax = np.maximum(np.abs(u1), np.abs(u2))
                    lo_f.append(membership(amax))
                    hi_f.append(membership(amin))
                out[i0 : i0 + 100000] = _group_output(hi_f, Wp.reshape(W.shape)) + _group_output(
                    lo_f, Wn.reshape(W.shape)
                )
            return out

        def bnb(W):
            X, c = centres0, c0.copy()
            Fx = F_at(X, W)
            i = int(np.argmax(Fx))
            best, best_x = float(Fx[i]), X[i]
            while True:
                ub = cell_upper(X, c, W)
                keep = ub >= best
                bound = float(ub[keep].max()) if np.any(keep) else best
                if bound - best <= rtol * abs(best) + 1e-12 or keep.sum() * len(split) > max_cells:
                    return best, max(bound, best), np.asarray(best_x, float)
                c = c / 3.0
                X = (X[keep][:, None, :] + (3.0 * c) * split[None, :, :]).reshape(-1, m)
                Fx = F_at(X, W)
                i = int(np.argmax(Fx))
                if Fx[i] > best:
                    best, best_x = float(Fx[i]), X[i]

        args_s = []
        for k in range(n):
            W = _group_weights(net, fit.w, s, k)
            hi_v, hi_b, hi_x = bnb(W)  # sup F_sk
            lo_v, lo_b, lo_x = bnb(-W)  # sup -F_sk
            sup_pm[s, k] = (hi_v, hi_b, lo_v, lo_b)
            args_s.append((hi_x, lo_x))
        argmax.append(args_s)
    # |sum_s F_sk| <= max(sum_s sup F_sk, sum_s sup -F_sk): the sign that attains it
    up, dn = sup_pm[:, :, 1].sum(axis=0), sup_pm[:, :, 3].sum(axis=0)
    sign = np.where(up >= dn, 0, 1)
    B = np.maximum(up, dn)
    found = np.where(sign == 0, sup_pm[:, :, 0].sum(axis=0), sup_pm[:, :, 2].sum(axis=0))
    arg = [[argmax[s][k][sign[k]] for k in range(n)] for s in range(NUM_SIGNALS)]
    B_sk = np.where(sign[None, :] == 0, sup_pm[:, :, 1], sup_pm[:, :, 3])
    return IdealOutputSup(B=B, B_sk=B_sk, grid_max=found, margin=B - found, argmax=arg)


# ====================================================================== (T3)
@dataclass
class LastStep:
    """(T3): ``V* = max (E^2 + m2 rho^2)/2`` over ``a_e E^2 - h E + k rho^2 - g rho <= 0``."""

    V_star: float
    E_star: float
    rho_star: float
    grid_max: float
    margin: float


def last_step(g: float, k: float, a_e: float, m2: float, h: float = 0.0, num: int = 200001) -> LastStep:
    """The ellipse ``a_e (E - E0)^2 + k (rho - rho0)^2 <= c0`` (``E0 = h/(2 a_e)``, ``rho0 = g/(2k)``)
    parametrised by its boundary angle; the maximum of the convex objective is on the
    boundary; grid maximum plus ``L dt / 2`` with ``L >= |d/dt objective|``."""
    E0, r0 = h / (2 * a_e), g / (2 * k)
    c0 = a_e * E0**2 + k * r0**2
    A, Bx = np.sqrt(c0 / a_e), np.sqrt(c0 / k)
    t = np.linspace(0.0, 2 * np.pi, num)
    E, rho = E0 + A * np.cos(t), r0 + Bx * np.sin(t)
    obj = 0.5 * (E**2 + m2 * rho**2)
    i = int(np.argmax(obj))
    L = (E0 + A) * A + m2 * (r0 + Bx) * Bx
    margin = L * (t[1] - t[0]) / 2.0
    return LastStep(
        V_star=float(obj[i] + margin),
        E_star=float(E[i]),
        rho_star=float(rho[i]),
        grid_max=float(obj[i]),
        margin=float(margin),
    )


# ====================================================================== the constants
@dataclass
class TightConstants:
    """The constants of (T0)-(T4) (module docstring) and the resulting bound."""

    law: str
    n_out: int
    a: int
    lambda1: float
    lambda2: float
    m1: float
    m2: float
    alpha_min: float
    K_r_min: float
    eps_bar: float
    w_max: float
    B: list  # (T1) per output
    U_hat: float  # (T2) w_max * a, per output
    gamma: float  # eps_bar + |B + U_hat 1|
    h: float  # coefficient of |e| (0 for the known-Jacobian and redundant laws)
    V_star: float
    E_star: float
    rho_star: float
    c: float
    ultimate_bound_z: float
    gamma_shares: dict
    c_shares: dict
    valid: bool = True
    reason: str = ""

    def as_dict(self) -> dict:
        """JSON-ready dict."""
        return asdict(self)


def uncertain_obstruction(scenario, model, gains=None) -> dict:
    """Why (T0)-(T4) give no a-priori bound for the uncertain Jacobian: ``Vdot_0`` has
    ``-e' J~ qdot`` with ``qdot = J_hat^-1 (xdot_d + alpha e) - r``, so the ``|e|^2`` coefficient
    becomes ``a_e - Jbar alpha_max / sigma`` (``Jbar >= |J~|``, ``sigma`` the law's floor on
    ``sigma_min(J_hat)``). ``Jbar_lower`` is ``|J(q0; Phi~)|`` at the worst corner of the
    kinematic box (``J`` is linear in the lengths), a lower bound of any valid ``Jbar``; if the
    coefficient is negative with it, it is with every valid one."""
    from safl.analysis.bounds.error_dynamics import case_for_scenario

    g = gains or scenario.gains
    kin = scenario.law.kinematic_adaptation
    case = case_for_scenario(scenario, model, gains=g)
    l_true = np.asarray(model.arm.link_lengths, float)
    worst = np.maximum(l_true - kin.l_min, kin.l_max - l_true)
    Jl = float(np.linalg.norm(case.chain.jacobian(np.asarray(scenario.robot.q0, float), worst), 2))
    sigma = float(kin.min_sigma_J_hat)
    coeff = float(np.min(g.alpha)) - Jl * float(np.max(g.alpha)) / sigma
    return {"Jbar_lower": Jl, "sigma_floor": sigma, "e2_coefficient_upper": coeff}


def tight_constants(scenario, fit: IdealParameters, net: FuzzyNetwork, inertia, gains=None, sup=None, model=None):
    """(T0)-(T4) for ``scenario``'s design: nothing here reads the run. Returns
    ``(TightConstants, IdealOutputSup)``."""
    g = gains or scenario.gains
    n = fit.w.shape[1]
    sup = sup or ideal_output_sup(net, fit)
    w_max = float(g.projection.w_max)
    U = w_max * net.a  # (T2)
    net_part = float(np.linalg.norm(sup.B + U))  # (T1)+(T2), per output then l2
    gamma = fit.eps_bar + net_part
    a_e, k = float(np.min(g.alpha)), lambda_min(g.K_r, n)
    m1, m2 = float(inertia.m1), float(inertia.m2)
    lam1, lam2 = min(1.0, m1), max(1.0, m2)
    valid, reason = True, ""
    if scenario.law.name == "uncertain":
        valid = False
        ob = uncertain_obstruction(scenario, model, g) if model is not None else None
        reason = (
            "uncertain Jacobian: Vdot_0 has the extra term -e' J~ qdot (40), bounded a priori by "
            "|J~| (|J_hat^-1| (|xdot_d| + alpha |e|) + |r|) |e|; the |e|^2 coefficient "
            "a_e - Jbar alpha_max / sigma"
            + (
                f" <= {ob['e2_coefficient_upper']:.4g} (Jbar >= {ob['Jbar_lower']:.3g} m/rad, sigma = "
                f"{ob['sigma_floor']:g} m/rad)"
                if ob
                else ""
            )
            + " is negative: no a-priori bound; the a-posteriori certificate applies (docs/bounds.md)"
        )
    ls = last_step(gamma, k, a_e, m2)  # (T3)
    ult = float(np.sqrt(2.0 * ls.V_star / lam1))  # (T4)
    U_norm = float(U * np.sqrt(n))
    shares = {
        "eps_bar": fit.eps_bar / gamma,
        "ideal_network_sup_T1": (net_part - U_norm) / gamma,
        "estimate_box_T2": U_norm / gamma,
    }
    return (
        TightConstants(
            law=scenario.law.name,
            n_out=int(n),
            a=int(net.a),
            lambda1=lam1,
            lambda2=lam2,
            m1=m1,
            m2=m2,
            alpha_min=a_e,
            K_r_min=k,
            eps_bar=float(fit.eps_bar),
            w_max=w_max,
            B=[float(b) for b in sup.B],
            U_hat=float(U),
            gamma=float(gamma),
            h=0.0,
            V_star=ls.V_star,
            E_star=ls.E_star,
            rho_star=ls.rho_star,
            c=0.0,
            ultimate_bound_z=ult if valid else float("nan"),
            gamma_shares=shares,
            c_shares={},
            valid=valid,
            reason=reason,
        ),
        sup,
    )


def paper_shares(const, gains) -> dict:
    """Each constant's share of the paper chain's ``gamma`` (33) and ``c`` (23)
    (a :class:`~safl.analysis.bounds.uub.UubConstants`)."""
    n = const.n_out
    terms = {
        "a0": const.a0,
        "eps_bar": const.eps_bar,
        "w_tilde_square_33": ((const.a3 + const.a4) * np.sqrt(n) + const.k_w * const.w_norm) ** 2 / (4 * const.k_w),
        "Delta_tilde_square_33": (const.a1 + const.k_delta * const.Delta_norm) ** 2 / (4 * const.k_delta),
        "p_tilde_square_33": (const.a2 + const.k_p * const.p_norm) ** 2 / (4 * const.k_p),
    }
    tot = sum(terms.values())
    c = {
        "w_tilde": 0.5 * const.w_bar_F**2 / gains.Gamma_w,
        "Delta_tilde": 0.5 * const.Delta_bar**2 / gains.Gamma_delta,
        "p_tilde": 0.5 * const.p_bar**2 / gains.Gamma_p,
    }
    c["Phi_J_tilde"] = const.c - sum(c.values())  # (47), 0 for V_1
    return {
        "gamma_shares": {k: float(v / tot) for k, v in terms.items()},
        "c_shares": {k: float(v / const.c) for k, v in c.items()},
        "floor_sqrt_2c_over_lambda1": float(np.sqrt(2 * const.c / const.lambda1)),
    }


# ====================================================================== sampling checks
def _summary(margin: np.ndarray, margin_neg: np.ndarray, kinds: dict) -> dict:
    return {
        "samples": int(margin.size),
        "violations": int(np.sum(margin < 0)),
        "worst_margin": float(margin.min()),
        "negative_control_factor": NEGATIVE_CONTROL_FACTOR,
        "negative_control_violations": int(np.sum(margin_neg < 0)),
        "samples_by_kind": {k: int(v) for k, v in kinds.items()},
    }


def _input_box(net: FuzzyNetwork, fit: IdealParameters) -> tuple[np.ndarray, np.ndarray]:
    """Per entry of chi (unscaled), the union of the ideal MFs' supports (outside, every MF is 0)."""
    lo, hi = np.zeros(NUM_SIGNALS * net.m), np.zeros(NUM_SIGNALS * net.m)
    for s in range(NUM_SIGNALS):
        for l in range(net.m):
            p, D = _axis_params(net, fit.p, s, l), _axis_params(net, fit.delta, s, l)
            sc = net.input_scaling[s]
            lo[s * net.m + l] = np.min((p - 1) / D) / sc
            hi[s * net.m + l] = np.max((p + 1) / D) / sc
    return lo, hi


def _chi_at_argmax(net: FuzzyNetwork, sup: IdealOutputSup, k: int) -> np.ndarray:
    chi = np.zeros(NUM_SIGNALS * net.m)
    for s in range(NUM_SIGNALS):
        chi[s * net.m : (s + 1) * net.m] = sup.argmax[s][k] / net.input_scaling[s]
    return chi


def check_ideal_output_sup(net, fit, sup: IdealOutputSup, rng, num: int = NUM_CHECK_SAMPLES, scale: float = 1.0):
    """(T1): ``|(w' phi(chi))_k| <= scale * B_k`` at uniform, adversarial (hill-climbing from the
    worst uniform samples) and near-maximiser ``chi``. The negative control is ``0.9`` times the
    value the branch and bound *attained* (a lower bound of the sup, so certainly too small;
    ``0.9 B`` itself can still hold, ``B`` being within the bound's 1-25 % of the sup)."""
    n = fit.w.shape[1]
    lo, hi = _input_box(net, fit)
    width = hi - lo
    Pm, Dm = np.broadcast_to(fit.p, (1, net.b)), np.broadcast_to(fit.delta, (1, net.b))

    def ratio(chi):  # (N, n) |F_k| / B_k
        return np.abs(phi_batch(net, Pm, Dm, chi) @ fit.w) / sup.B[None, :]

    nu, na = num // 2, num // 4
    nm = num - nu - na
    uni = rng.uniform(lo, hi, (nu, len(lo)))
    # adversarial: greedy random search from the worst uniform samples, per output
    adv = []
    per = max(1, na // (n * 20))
    for k in range(n):
        x = uni[np.argsort(-ratio(uni)[:, k])[:per]]
        for step in np.geomspace(0.2, 1e-4, 20):
            y = np.clip(x + step * width * rng.standard_normal(x.shape), lo, hi)
            better = ratio(y)[:, k] > ratio(x)[:, k]
            x = np.where(better[:, None], y, x)
            adv.append(x.copy())
    adv = np.vstack(adv)[:na]
    near = []
    for k in range(n):
        c = _chi_at_argmax(net, sup, k)
        near.append(c + 1e-4 * width * rng.standard_normal((nm // n + 1, len(lo))))
    near = np.vstack(near)[:nm]
    X = np.vstack([uni, adv, near])
    Fa = np.abs(phi_batch(net, Pm, Dm, X) @ fit.w)
    margin = (scale * sup.B[None, :] - Fa).min(axis=1)
    margin_neg = (NEGATIVE_CONTROL_FACTOR * scale * sup.grid_max[None, :] - Fa).min(axis=1)
    return _summary(margin, margin_neg, {"uniform": nu, "adversarial": len(adv), "near_maximiser": len(near)})


def check_estimate_box(net, fit, sup: IdealOutputSup, gains, rng, num: int = NUM_CHECK_SAMPLES, scale: float = 1.0):
    """(T1)+(T2): ``|w' phi(chi) - w_hat' phi_hat(chi)| <= scale * |B + w_max a 1|`` over the
    projection box of ``(w_hat, p_hat, Delta_hat)`` and all ``chi``."""
    pc = gains.projection
    n, a, b = fit.w.shape[1], net.a, net.b
    bound = scale * float(np.linalg.norm(sup.B + pc.w_max * a))
    lo, hi = _input_box(net, fit)
    Pm, Dm = np.broadcast_to(fit.p, (1, b)), np.broadcast_to(fit.delta, (1, b))
    k_in = net.parameter_input_index()
    scl = net.input_scaling[k_in // net.m]

    def value(chi, W, P, D):
        ideal = phi_batch(net, Pm, Dm, chi) @ fit.w
        est = np.einsum("na,nak->nk", phi_batch(net, P, D, chi), W)
        return np.linalg.norm(ideal - est, axis=1)

    def draw(N):
        chi = rng.uniform(lo, hi, (N, len(lo)))
        W = rng.uniform(-pc.w_max, pc.w_max, (N, a, n))
        P = rng.uniform(-pc.p_max, pc.p_max, (N, b))
        D = rng.uniform(pc.delta_min, pc.delta_max, (N, b))
        return chi, W, P, D

    def overlap(chi, D):
        """p_hat = Delta_hat x (all MFs at 1), clipped to the box."""
        return np.clip(D * chi[:, k_in] * scl, -pc.p_max, pc.p_max)

    def signed_w(chi):
        ideal = phi_batch(net, Pm, Dm, chi) @ fit.w
        return -pc.w_max * np.sign(ideal)[:, None, :] * np.ones((1, a, 1))

    nu, na = num // 2, num // 4
    nm = num - nu - na
    U = draw(nu)
    vu = value(*U)
    # adversarial: from the worst uniform samples, the w_hat maximiser of the sample (sign
    # opposite to w' phi) and p_hat moved towards overlap, in steps
    top = np.argsort(-vu)[: max(1, na // 10)]
    chi0, P0, D0 = U[0][top], U[2][top], U[3][top]
    adv = []
    for lam in np.linspace(0.1, 1.0, 10):
        P = (1 - lam) * P0 + lam * overlap(chi0, D0)
        adv.append((chi0, signed_w(chi0), P, D0))
    adv_v = np.concatenate([value(*x) for x in adv])[:na]
    near = []
    for k in range(n):
        c = _chi_at_argmax(net, sup, k)
        N = nm // n + 1
        chi = c + 1e-4 * (hi - lo) * rng.standard_normal((N, len(lo)))
        D = rng.uniform(pc.delta_min, pc.delta_max, (N, b))
        P = overlap(chi, D) + 1e-4 * rng.standard_normal((N, b))
        near.append(value(chi, signed_w(chi), np.clip(P, -pc.p_max, pc.p_max), D))
    near_v = np.concatenate(near)[:nm]
    v = np.concatenate([vu, adv_v, near_v])
    return _summary(
        bound - v,
        NEGATIVE_CONTROL_FACTOR * bound - v,
        {"uniform": nu, "adversarial": len(adv_v), "near_maximiser": len(near_v)},
    )


def check_last_step(
    ls: LastStep, g: float, k: float, a_e: float, m2: float, rng, h: float = 0.0, num: int = NUM_CHECK_SAMPLES
):
    """(T3): ``(E^2 + m2 rho^2)/2 <= V*`` wherever ``a_e E^2 - h E + k rho^2 - g rho <= 0``
    (E, rho >= 0): uniform in the bounding box (kept if inside), on the boundary (adversarial)
    and near the maximiser."""
    E0, r0 = h / (2 * a_e), g / (2 * k)
    c0 = a_e * E0**2 + k * r0**2
    A, Bx = np.sqrt(c0 / a_e), np.sqrt(c0 / k)

    def inside(E, rho):
        return (a_e * E**2 - h * E + k * rho**2 - g * rho <= 0) & (E >= 0) & (rho >= 0)

    pts = []
    while sum(len(p[0]) for p in pts) < num // 2:
        E = rng.uniform(0, E0 + A, num)
        rho = rng.uniform(0, r0 + Bx, num)
        keep = inside(E, rho)
        pts.append((E[keep], rho[keep]))
    Eu = np.concatenate([p[0] for p in pts])[: num // 2]
    ru = np.concatenate([p[1] for p in pts])[: num // 2]
    t = rng.uniform(0, 2 * np.pi, num // 4)  # the boundary, where the maximum is
    shrink = 1 - 1e-12
    Eb, rb = E0 + shrink * A * np.cos(t), r0 + shrink * Bx * np.sin(t)
    Ebk, rbk = np.maximum(Eb, 0), np.maximum(rb, 0)
    nm = num - len(Eu) - len(Ebk)
    # near the maximiser: the angle of (E*, rho*) and small perturbations, on the boundary
    t0 = np.arctan2((ls.rho_star - r0) / Bx, (ls.E_star - E0) / A)
    tn = t0 + 1e-3 * rng.standard_normal(nm)
    En, rn = E0 + shrink * A * np.cos(tn), r0 + shrink * Bx * np.sin(tn)
    E = np.concatenate([Eu, Ebk, np.maximum(En, 0)])
    rho = np.concatenate([ru, rbk, np.maximum(rn, 0)])
    val = 0.5 * (E**2 + m2 * rho**2)
    return _summary(
        ls.V_star - val,
        NEGATIVE_CONTROL_FACTOR * ls.V_star - val,
        {"uniform": len(Eu), "adversarial": len(Ebk), "near_maximiser": nm},
    )


def check_property_1(model, inertia, rng, num: int = NUM_CHECK_SAMPLES):
    """(T4) premise, Property 1: ``m1 <= eig(M(q)) <= m2`` over the joint box: uniform ``q``, a
    local search from the worst samples (adversarial) and near the sampled extremes. Checked
    for both sides; the negative control uses ``m1 / 0.9`` and ``0.9 m2``."""
    lo, hi = inertia.lower, inertia.upper
    n = len(lo)
    lam = {}

    def eig(Q):
        out = np.empty((len(Q), 2))
        for i, q in enumerate(Q):
            key = tuple(np.round(q, 15))
            if key not in lam:
                ev = np.linalg.eigvalsh(model.mass_matrix(q))
                lam[key] = (ev[0], ev[-1])
            out[i] = lam[key]
        return out

    nu, na = num // 2, num // 4
    nm = num - nu - na
    Qu = rng.uniform(lo, hi, (nu, n))
    ev_u = eig(Qu)
    adv = []
    for side in (0, 1):
        sgn = 1.0 if side == 0 else -1.0  # minimise eig_min, maximise eig_max
        x = Qu[np.argsort(sgn * ev_u[:, side])[: max(1, na // 40)]]
        for step in np.geomspace(0.1, 1e-5, 20):
            y = np.clip(x + step * (hi - lo) * rng.standard_normal(x.shape), lo, hi)
            ey, ex = eig(y)[:, side], eig(x)[:, side]
            better = sgn * ey < sgn * ex
            x = np.where(better[:, None], y, x)
            adv.append(x.copy())
    Qa = np.vstack(adv)[:na]
    best = [Qu[np.argmin(ev_u[:, 0])], Qu[np.argmax(ev_u[:, 1])]]
    Qn = np.vstack([b + 1e-4 * (hi - lo) * rng.standard_normal((nm // 2 + 1, n)) for b in best])[:nm]
    Qn = np.clip(Qn, lo, hi)
    ev = np.vstack([ev_u, eig(Qa), eig(Qn)])
    margin = np.minimum(ev[:, 0] - inertia.m1, inertia.m2 - ev[:, 1])
    f = NEGATIVE_CONTROL_FACTOR
    neg = np.minimum(ev[:, 0] - inertia.m1 / f, f * inertia.m2 - ev[:, 1])  # m1 too large, m2 too small
    return _summary(margin, neg, {"uniform": nu, "adversarial": len(Qa), "near_maximiser": len(Qn)})


def sampling_checks(net, fit, sup, const: TightConstants, gains, model, inertia, rng, num: int = NUM_CHECK_SAMPLES):
    """Every inequality of (T1)-(T4), each on ``num`` states (module docstring)."""
    ls = LastStep(const.V_star, const.E_star, const.rho_star, const.V_star, 0.0)
    return {
        "T1_ideal_network_sup": check_ideal_output_sup(net, fit, sup, rng, num),
        "T2_estimate_box": check_estimate_box(net, fit, sup, gains, rng, num),
        "T3_last_step_exact": check_last_step(ls, const.gamma, const.K_r_min, const.alpha_min, const.m2, rng, num=num),
        "T4_property_1": check_property_1(model, inertia, rng, num),
    }
