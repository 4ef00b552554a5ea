r"""The Lyapunov function of Theorem 1 on the pose task, along logged spatial-arm runs.

For a pose task (:mod:`safl.systems.tasks.pose`, reduced coordinates ``e = [p_d - p; L eps_e]``,
``J_x = diag(I, L I) J``) the proof's ``e^T e / 2`` becomes

.. math::  V_e = \tfrac12 |e_p|^2 + 2 L^2 (1 - \eta_e),

whose rate is ``e^T S (nu_d - nu)`` (docs/pose.md) -- so with ``r = q_r' - q'`` and
``q_r' = J_x^+ (S nu_d + alpha e) + N g`` every step of the known/redundant proof carries over.
The function checked is

.. math::  V = V_e + \tfrac12 r^T M r
           + \tfrac12 \mathrm{tr}(\tilde w^T \Gamma_w^{-1} \tilde w)
           + \tfrac12 \tilde\Delta^T \Gamma_\Delta^{-1} \tilde\Delta
           + \tfrac12 \tilde p^T \Gamma_p^{-1} \tilde p,

with constant "ideal" parameters ``theta*`` (the estimates at the end of the run: the rate
identity below holds for any constant ``theta*``, so it tests the error dynamics and the update
laws, not the approximation property).

``Vdot`` two ways at every checked sample:

(a) **Chain rule through Drake.** The kept diagram's derivative at the logged state gives
    ``(q', v')`` of the plant and ``theta'`` of the controller (the compiled kernel that ran);
    ``V_e + r^T M r / 2`` is differentiated by forward-mode autodiff along ``(q', v', t)``
    (``Q_d' = 1/2 [0, omega_d] (x) Q_d``, ``nu_d' = [a_d; alpha_d]``), the estimation part
    exactly: ``-(theta* - theta)^T Gamma^{-1} theta'``.

(b) **The proof's closed form.** From the plant's inverse dynamics ``ID(q, q', q_r'')`` (Drake,
    gravity and joint damping included; ``q_r''`` by autodiff of this module's ``q_r'``), the
    assumed torque ``tau = J_x^T e + K_r r + u`` and the assumed update laws (16)-(18)
    (:func:`safl.systems.control.compensators.afl_adaptation_rates`, the numpy design):

    .. math::

        \dot V = -e^T\alpha e - r^T K_r r + r^T(\mathrm{ID}(\ddot q_r) - u)
                 + \tfrac12 r^T \dot M r + [e^T J_x r - r^T J_x^T e]
                 - (\theta^* - \hat\theta)^T \Gamma^{-1} \dot{\hat\theta}_{(16)-(18)}

    (``M r' = f - C r - tau`` with ``f - C r = ID(q_r'')``: the Coriolis terms cancel; the bracket
    vanishes by construction and is kept so that a wrong sign shows).

Agreement is judged against the sum of the magnitudes of the terms of (b), as for the planar
checks (:mod:`safl.analysis.bounds.lyapunov`). ``design_sign = -1`` (a negative control) assumes the
torque ``-J_x^T e`` in (b).
"""

from __future__ import annotations

import copy

import numpy as np
from safl.analysis.bounds.lyapunov import VDOT_TOL, _ad, _DiagramProbe
from safl.analysis.runs.simulation import simulate
from safl.systems.control.compensators import afl_adaptation_rates
from safl.systems.control.feedback_gain import apply_gain
from safl.systems.control.laws import solve_small
from safl.systems.tasks.pose import quaternion_multiply


def _val(a) -> np.ndarray:
    return np.array([x.value() for x in np.ravel(a)]).reshape(np.shape(a))


def _dot(a) -> np.ndarray:
    return np.array([(x.derivatives()[0] if x.derivatives().size else 0.0) for x in np.ravel(a)]).reshape(np.shape(a))


class _PoseDesign:
    """This module's own ``q_r'`` (known: ``J_x^{-1}``; redundant: ``J_x^+`` with the joint-limit
    subtask (60)-(62)) and ``V_e``, any scalar type, from the scenario's assumed gains."""

    def __init__(self, loop, scenario):
        ctrl = loop.controller
        self.kin = ctrl.kinematics.to_autodiff()
        self.L = ctrl.kinematics.characteristic_length
        g = scenario.gains
        self.alpha = np.asarray(g.alpha, float)
        self.K_r = np.asarray(g.K_r, float)
        self.law = scenario.law.name
        self.k_s = 0.0
        if self.law == "redundant":
            st = scenario.law.subtask
            self.k_s, self.c_s = float(st.k_s), float(st.c_s)
            lo = np.array([j.position_lower_limits()[0] for j in loop.arm.joints])
            hi = np.array([j.position_upper_limits()[0] for j in loop.arm.joints])
            self.lo, self.hi = lo, hi
            self.scale = 4.0 / ((hi - lo) ** 2 * lo.size)
        self.nq = loop.plant.num_positions()

    def reference(self, q, v, desired):
        """``(e, r, J_x, q_r', V_e)`` at joint state ``(q, v)`` and the 19-entry desired vector."""
        state = np.concatenate([q, v])
        meas, d = self.kin.reduce(self.kin.measure(state), desired)
        e = d[:6] - meas.x
        J = meas.J
        A = J @ J.T
        inv = np.column_stack([solve_small(A, np.eye(6)[:, k]) for k in range(6)])
        J_pinv = J.T @ inv
        qr = J_pinv @ (d[6:12] + self.alpha * e)
        if self.law == "redundant" and self.k_s > 0:
            n = len(q)
            N = np.eye(n) - J_pinv @ J
            psi = np.sum(self.scale * (q - self.lo) * (self.hi - q))
            y_s = np.exp(-self.c_s * psi)  # (61)
            J_s = -self.c_s * y_s * self.scale * (self.hi + self.lo - 2.0 * q)  # (62)
            qr = qr + N @ (-self.k_s * (N @ J_s) * y_s)  # (60)
        eps = e[3:] / self.L
        eta = np.sqrt(1.0 - eps @ eps)
        V_e = 0.5 * e[:3] @ e[:3] + 2.0 * self.L * self.L * (1.0 - eta)
        return e, qr - v, J, qr, V_e


def _desired_ad(desired: np.ndarray) -> np.ndarray:
    """The 19-entry desired vector as AutoDiff with its time derivative."""
    Q = desired[3:7]
    w = desired[10:13]
    dQ = 0.5 * quaternion_multiply(np.concatenate([[0.0], w]), Q)
    deriv = np.concatenate([desired[7:10], dQ, desired[13:19], np.zeros(6)])
    return _ad(desired, deriv)


def analyse_pose_run(result, *, samples: int = 40, design_sign: float = 1.0, t_min: float = 0.05) -> dict:
    """``Vdot`` (a) and (b) at ``samples`` logged states of a kept-diagram pose run (module
    docstring); returns the comparison and the traces."""
    loop = result.closed_loop
    sc = result.scenario
    if loop is None:
        raise ValueError("result: needs the kept diagram (simulate(..., keep_diagram=True))")
    ctrl = loop.controller
    comp = ctrl.compensator
    if not hasattr(comp, "network"):
        raise ValueError(f"controller {sc.controller!r}: the pose Lyapunov check needs the AFL compensator")
    design = _PoseDesign(loop, sc)
    probe = _DiagramProbe(loop)
    plant = loop.plant
    plant_ad = design.kin.plant
    ctx_ad = plant_ad.CreateDefaultContext()
    ctx = plant.CreateDefaultContext()
    nc = comp.num_states
    theta_star = result.estimates[-1][:nc]
    g = sc.gains
    gamma = np.concatenate([np.full(comp.num_w, g.Gamma_w), np.full(comp.b, g.Gamma_p), np.full(comp.b, g.Gamma_delta)])
    gains = np.array([g.Gamma_w, g.Gamma_delta, g.Gamma_p, g.k_w, g.k_delta, g.k_p])
    idx = np.unique(np.linspace(0, len(result.t) - 1, samples).astype(int))
    idx = idx[result.t[idx] >= t_min]
    traj = loop.trajectory
    rows = []
    for i in idx:
        t = float(result.t[i])
        q, v, theta = result.q[i], result.v[i], result.estimates[i][:nc]
        qd, vd, thd = probe.derivatives(t, q, v, result.estimates[i])
        thd = thd[:nc]
        x_d, xd_d, xdd_d = traj.evaluate(t)
        desired = np.concatenate([x_d, xd_d, xdd_d])
        # (a) autodiff of V_e + r^T M r / 2 along Drake's (q', v') and the desired motion
        q_ad, v_ad = _ad(q, qd), _ad(v, vd)
        e, r, J, qr, V_e = design.reference(q_ad, v_ad, _desired_ad(desired))
        plant_ad.SetPositions(ctx_ad, q_ad)
        M = plant_ad.CalcMassMatrix(ctx_ad)
        V_r = 0.5 * r @ (M @ r)
        est_a = -np.sum((theta_star - theta) * thd / gamma)
        Vdot_a = float(_dot(np.array([V_e + V_r]))[0]) + est_a
        # (b) the closed form; q_r'' by autodiff of q_r' along (q', t) with v' replaced by 0 in the
        # direction (q_r' depends on q and t only)
        q_b = _ad(q, v)
        e_b, r_b, J_b, qr_b, _ = design.reference(q_b, _ad(v, np.zeros_like(v)), _desired_ad(desired))
        qdd_r = _dot(qr_b)
        e_v, r_v, J_v = _val(e_b), _val(r_b), _val(J_b)
        plant.SetPositions(ctx, q)
        plant.SetVelocities(ctx, v)
        forces = _force_elements(plant, ctx)
        ID = plant.CalcInverseDynamics(ctx, qdd_r, forces)
        Mdot = _dot(M)  # along q' = v (Drake's q' is v for revolute joints)
        w, p, d = comp.split(theta)
        meas_red, d_red = ctrl.kinematics.reduce(ctrl.kinematics.measure(np.concatenate([q, v])), desired)
        chi = np.concatenate([meas_red.x, meas_red.xdot, d_red])
        u, thd_b = afl_adaptation_rates(comp.network, w, p, d, chi, r_v, gains, comp.bounds(), comp.adapt_mfs)
        terms = {
            "-e'alpha e": -e_v @ (design.alpha * e_v),
            "-r'K_r r": -r_v @ apply_gain(design.K_r, r_v),
            "r'(ID(qr'') - u)": r_v @ (ID - u),
            "r'Mdot r/2": 0.5 * r_v @ (Mdot @ r_v),
            "e'J r - r'J'e": e_v @ (J_v @ r_v) - design_sign * r_v @ (J_v.T @ e_v),
            "estimation": -np.sum((theta_star - theta) * thd_b / gamma),
        }
        Vdot_b = float(sum(terms.values()))
        scale = float(sum(abs(x) for x in terms.values()))
        rows.append((t, float(_val(np.array([V_e + V_r]))[0]), Vdot_a, Vdot_b, scale, terms))
    t = np.array([r[0] for r in rows])
    Va, Vb, S = (np.array([r[k] for r in rows]) for k in (2, 3, 4))
    rel = np.abs(Va - Vb) / np.maximum(S, 1e-300)
    return {
        "t": t,
        "V_err": np.array([r[1] for r in rows]),
        "Vdot_a": Va,
        "Vdot_b": Vb,
        "term_scale": S,
        "terms": {k: np.array([r[5][k] for r in rows]) for k in rows[0][5]} if rows else {},
        "max_mismatch_over_term_scale": float(rel.max()) if rows else float("nan"),
        "worst_time_s": float(t[int(np.argmax(rel))]) if rows else float("nan"),
        "num_samples": len(rows),
    }


def _force_elements(plant, ctx):
    from pydrake.multibody.tree import MultibodyForces

    forces = MultibodyForces(plant)
    plant.CalcForceElementsContribution(ctx, forces)
    return forces


def check_pose_lyapunov(scenario, *, duration_s: float | None = None, samples: int = 40, tol: float = VDOT_TOL,
                        design_sign: float = 1.0, progress=None) -> dict:  # fmt: skip
    """Simulates a pose scenario (kept diagram) and reports the Vdot (a)/(b) comparison
    (:func:`analyse_pose_run`) and the error part's decrease: ``passed`` when (a) and (b) agree
    within ``tol`` of the summed term magnitudes at every checked sample."""
    if scenario.robot.task != "pose":
        raise ValueError(f"scenario {scenario.name!r}: robot.task is {scenario.robot.task!r}, not 'pose'")
    sc = copy.deepcopy(scenario)
    if duration_s is not None:
        sc.duration_s = float(duration_s)
    if sc.robot.time_step > 0 or sc.sim_to_real.period_s > 0:
        raise ValueError("the pose Lyapunov check needs a continuous plant and controller (time_step = period_s = 0)")
    result = simulate(sc, keep_diagram=True, progress=progress)
    trace = analyse_pose_run(result, samples=samples, design_sign=design_sign)
    worst = trace["max_mismatch_over_term_scale"]
    V = trace["V_err"]
    return {
        "scenario": sc.name,
        "law": sc.law.name,
        "task": "pose",
        "lyapunov_function": "V_e + r'Mr/2 + estimation errors, V_e = |e_p|^2/2 + 2 L^2 (1 - eta_e)",
        "duration_s": sc.duration_s,
        "vdot_comparison": {
            "num_samples": trace["num_samples"],
            "max_mismatch_over_term_scale": worst,
            "worst_time_s": trace["worst_time_s"],
            "tol": tol,
            "passed": bool(worst <= tol),
        },
        "V_err_first": float(V[0]),
        "V_err_last": float(V[-1]),
        "passed": bool(worst <= tol),
        "_trace": trace,
    }


def format_pose_report(report: dict) -> str:
    """The figures of :func:`check_pose_lyapunov` as text."""
    v = report["vdot_comparison"]
    return "\n".join(
        [
            f"scenario {report['scenario']} (law {report['law']}, pose task), {report['duration_s']:g} s",
            f"V = {report['lyapunov_function']}",
            f"Vdot (a) vs (b): max |a - b| / sum|terms| = {v['max_mismatch_over_term_scale']:.3e} (tol {v['tol']:g}) "
            f"over {v['num_samples']} samples -> {'ok' if v['passed'] else 'FAIL'}",
            f"V_e + r'Mr/2: {report['V_err_first']:.4g} (first checked sample) -> {report['V_err_last']:.4g} (last)",
        ]
    )
