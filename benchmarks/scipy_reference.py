"""A hand-written closed loop of the paper scenario, integrated with scipy's Radau.

What a researcher who does not use safl would write, as fast as plain numpy allows: the
analytic dynamics of the 2-DOF arm, the known-Jacobian law (7)-(10), the self-adjusting
fuzzy term (13)-(18) with the network of (67)-(70) and the smooth box projection, and the
quadratures of ``|e|^2`` and ``|tau|^2``, in one right-hand side for
``scipy.integrate.solve_ivp(method="Radau")``. **Nothing of safl (and nothing of Drake) is
imported**; tests/test_fidelity.py checks that, and checks the dynamics against Drake's
``MultibodyPlant`` and the law against safl's controller at random states.

The robot (the paper's 2-DOF case: joint 1 of the 3-link arm welded; driven joints at base
``(0.35, 0)`` in the world x-z plane, gravity ``-z``), uniform rods:

- link lengths ``l = (0.30, 0.25)`` m, masses ``m = (0.8, 0.5)`` kg, centres of mass at
  ``l / 2``, inertias ``m l^2 / 12`` about the centre;
- viscous friction ``F = diag(0.2, 0.1)`` N m s / rad;
- reflected rotor inertia ``rho G^2 = 1e-6 * 100^2 = 0.01`` kg m^2 on the diagonal of ``M``;
- ``M(q) qdd + C(q, qd) qd + G(q) + F qd = tau``; ``q = (0, pi/2)`` puts the tip at
  ``(0.65, 0.25)`` m.

The law (``m = n = 2`` task coordinates and joints, ``Lambda = (3, 3)`` MFs per input):

- ``e = x_d - x`` (7), ``r = J^{-1}(xdot_d + alpha e) - qdot`` (9), 2 x 2 inverse in closed form;
- ``chi = [x, xdot, x_d, xdot_d, xddot_d]``: five signals, each with its own 3 x 3 product
  grid (45 rules, 30 centres ``p`` and widths ``Delta``); MF ``phi(u) = 1 - 3u^2 + 2|u|^3`` on
  ``|u| < 1`` with ``u = p - Delta chi`` (67)-(68), rule value = product over the inputs (69);
- ``tau = J^T e + K_r r + w^T phi`` (15);
- ``w_dot = Gamma_w ((phi - phi'_theta) r^T - k_w |r| w)`` (16) with
  ``phi'_theta = (dphi/dDelta) Delta + (dphi/dp) p = sum_i (u_i dmu_i) prod_{l != i} mu_l``;
  ``Delta_dot = Gamma_Delta ((dphi/dDelta)^T w r - k_Delta |r| Delta)`` (17);
  ``p_dot = Gamma_p ((dphi/dp)^T w r - k_p |r| p)`` (18); each element-wise through the smooth
  box projection ``theta_dot0 * clip((hi - theta)/eps, -1, 1)`` when ``theta_dot0 > 0`` and
  ``theta_dot0 * clip((theta - lo)/eps, -1, 1)`` otherwise.

State ``y = [q (2), qd (2), vec(w) (90, w[k, j] at 2 k + j), p (30), Delta (30), int|e|^2,
int|tau|^2]`` (156); the initial estimates are drawn from ``numpy.random.default_rng(seed)``
in the order w (uniform [-1, 1]), p (uniform [-1, 1]), Delta (uniform [0.1, 1]), which is
the order safl's controller uses, so both loops start from the same estimates.

Speed: the right-hand side is *vectorized* (``y`` of shape ``(156, k)``), so scipy's
finite-difference Jacobian is one batched call instead of 156 calls (with the
un-vectorized right-hand side 87 % of all calls went to the Jacobian); every array is
shaped with the batch axis last, so a single call costs the same ~50 numpy operations.
BLAS must be single-threaded (``OPENBLAS_NUM_THREADS=1`` before numpy is imported): on a
shared 2-core machine threaded OpenBLAS made each 156 x 156 LU factorization ~100x slower.

Run ``python benchmarks/scipy_reference.py`` for one 60 s run at ``rtol = atol = 1e-3``.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import math  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass, fields  # noqa: E402

import numpy as np  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

# ----------------------------------------------------------------------------- the robot
L1, L2 = 0.30, 0.25  # [m]
M1, M2 = 0.8, 0.5  # [kg]
FRICTION = np.array([0.2, 0.1])  # [N m s / rad]
ROTOR = 1e-6 * 100.0**2  # reflected rotor inertia rho G^2 [kg m^2]
GRAVITY = 9.81  # [m / s^2]
BASE = np.array([0.35, 0.0])  # task position of the first driven joint [m]

_LC1, _LC2 = L1 / 2, L2 / 2
_I1, _I2 = M1 * L1**2 / 12, M2 * L2**2 / 12
_M22 = M2 * _LC2**2 + _I2  # constant parts of M(q)
_M11 = M1 * _LC1**2 + _I1 + M2 * (L1**2 + _LC2**2) + _I2
_H = M2 * L1 * _LC2  # cos(q2) / sin(q2) coefficient of M and C
_G1 = GRAVITY * (M1 * _LC1 + M2 * L1)
_G2 = GRAVITY * M2 * _LC2


def mass_matrix(q):
    """``M(q)``, shape (2, 2) [kg m^2] (rotor inertia included)."""
    c2 = np.cos(q[1])
    m12 = _M22 + _H * c2
    return np.array([[_M11 + 2 * _H * c2 + ROTOR, m12], [m12, _M22 + ROTOR]])


def coriolis(q, v):
    """``C(q, qd) qd``, shape (2,) [N m]."""
    h = _H * np.sin(q[1])
    return np.array([-h * (2 * v[0] * v[1] + v[1] ** 2), h * v[0] ** 2])


def gravity(q):
    """``G(q)`` (paper convention: on the left of ``M qdd + ... = tau``), shape (2,) [N m]."""
    c12 = np.cos(q[0] + q[1])
    return np.array([_G1 * np.cos(q[0]) + _G2 * c12, _G2 * c12])


def forward_kinematics(q):
    """Tip position ``x`` (2,) [m] and Jacobian ``J = dx/dq`` (2, 2) [m/rad]."""
    s1, c1 = np.sin(q[0]), np.cos(q[0])
    s12, c12 = np.sin(q[0] + q[1]), np.cos(q[0] + q[1])
    x = BASE + np.array([L1 * c1 + L2 * c12, L1 * s1 + L2 * s12])
    J = np.array([[-L1 * s1 - L2 * s12, -L2 * s12], [L1 * c1 + L2 * c12, L2 * c12]])
    return x, J


def paper_trajectory(t, x0=(0.65, 0.25)):
    """Eq. (50) in closed form: ``x_d, xdot_d, xddot_d``, each (2,)."""
    s1, c1 = np.sin(0.1 * t), np.cos(0.1 * t)
    s2, c2 = np.sin(0.2 * t), np.cos(0.2 * t)
    xd = np.asarray(x0, dtype=float) + np.array([0.15 * (c1 - 1.0), 0.05 * s2])
    return xd, np.array([-0.015 * s1, 0.01 * c2]), np.array([-0.0015 * c1, -0.002 * s2])


# ----------------------------------------------------------------------------- the gains
@dataclass
class Gains:
    """The controller's gains (defaults: the paper's, as in the known-jacobian scenario)."""

    K_r: tuple = (50.0, 20.0)
    alpha: tuple = (8.0, 7.6)
    Gamma_w: float = 1.0
    Gamma_delta: float = 0.02
    Gamma_p: float = 0.07
    k_w: float = 0.002
    k_delta: float = 0.8
    k_p: float = 0.5
    w_max: float = 100.0
    w_layer: float = 5.0
    p_max: float = 10.0
    p_layer: float = 0.5
    delta_min: float = 0.05
    delta_max: float = 10.0
    delta_layer: float = 0.05
    w0_range: tuple = (-1.0, 1.0)
    p0_range: tuple = (-1.0, 1.0)
    delta0_range: tuple = (0.1, 1.0)

    @staticmethod
    def from_config(config) -> "Gains":
        """Copies same-named attributes from any config object (e.g. a scenario's gains and
        its ``projection``); checks it describes the network this loop implements."""
        g = Gains()
        proj = getattr(config, "projection", None)
        for f in fields(Gains):
            for src in (config, proj):
                if src is not None and hasattr(src, f.name):
                    setattr(g, f.name, getattr(src, f.name))
        if list(getattr(config, "rules_per_input", [3, 3])) != [3, 3]:
            raise ValueError(f"rules_per_input: the reference implements Lambda = (3, 3), got {config.rules_per_input}")
        if list(getattr(config, "input_scaling", []) or []) not in ([], [1.0] * 5):
            raise ValueError(f"input_scaling: the reference implements SI inputs, got {config.input_scaling}")
        if getattr(config, "w0_zero", False):
            raise ValueError("w0_zero: the reference draws w(0) at random")
        return g


# ----------------------------------------------------------------------------- the loop
NA, NB = 45, 30  # rules, centres (= widths)
NW = 2 * NA  # entries of w
NTH = NW + 2 * NB  # 150 adaptive states
NY = 4 + NTH + 2  # 156
_REP = np.array([0, 0, 0, 1, 1, 1])  # input of each of the 6 MFs of a signal
_F0, _F1 = (float(f) for f in FRICTION)


class ReferenceClosedLoop:
    """State ``y`` as in the module docstring; :meth:`rhs` accepts ``y`` of shape ``(156,)``
    or ``(156, k)``.

    Args:
        gains: a :class:`Gains` (or any config object, via :meth:`Gains.from_config`).
        seed: seed of the initial estimates.
        q0, v0: initial joint state [rad], [rad/s].
        x0: ``x_d(0)`` of trajectory (50) [m].
    """

    def __init__(self, gains=None, seed: int = 0, q0=(0.0, np.pi / 2), v0=(0.0, 0.0), x0=(0.65, 0.25)):
        g = Gains() if gains is None else gains if isinstance(gains, Gains) else Gains.from_config(gains)
        self.gains = g
        self.alpha = np.asarray(g.alpha, float).reshape(2, 1)
        self.K_r = np.asarray(g.K_r, float).reshape(2, 1)
        self.x0 = np.asarray(x0, float)
        lo = np.concatenate([np.full(NW, -g.w_max), np.full(NB, -g.p_max), np.full(NB, g.delta_min)])
        hi = np.concatenate([np.full(NW, g.w_max), np.full(NB, g.p_max), np.full(NB, g.delta_max)])
        eps = np.concatenate([np.full(NW, g.w_layer), np.full(NB, g.p_layer), np.full(NB, g.delta_layer)])
        self._hw_eps1, self._c_eps1, self._inv_eps1 = 0.5 * (hi - lo) / eps, 0.5 * (hi + lo) / eps, 1 / eps
        self._hw_eps, self._c_eps, self._inv_eps = (
            self._hw_eps1[:, None],
            self._c_eps1[:, None],
            self._inv_eps1[:, None],
        )
        self._a0, self._a1 = (float(a) for a in g.alpha)
        self._k0, self._k1 = (float(kr) for kr in g.K_r)
        self._x0 = [float(v) for v in x0]
        # MF k of signal s reads chi[2 s + _REP[k]]
        self._rep_flat = (2 * np.arange(5)[:, None] + _REP[None, :]).reshape(NB)
        rng = np.random.default_rng(seed)
        w0 = rng.uniform(g.w0_range[0], g.w0_range[1], NW)
        p0 = rng.uniform(g.p0_range[0], g.p0_range[1], NB)
        d0 = rng.uniform(g.delta0_range[0], g.delta0_range[1], NB)
        self.y0 = np.concatenate([q0, v0, w0, p0, d0, [0.0, 0.0]])
        self.nfev = 0
        self.ncols = 0

    def rhs(self, t, y):
        """``dy/dt``; ``y`` shape ``(156,)`` or ``(156, k)`` (batch axis last). A single
        state (``k = 1``) takes :meth:`rhs_single` (scalar kinematics and dynamics in
        ``math``, ~40 numpy calls on the 150 estimates); batches take :meth:`rhs_batch`."""
        if y.ndim == 2 and y.shape[1] == 1:
            return self.rhs_single(t, y[:, 0])[:, None]
        if y.ndim == 1:
            return self.rhs_single(t, y)
        return self.rhs_batch(t, y)

    def rhs_single(self, t, y):
        """``dy/dt`` for one state ``y`` (156,): the same equations as :meth:`rhs_batch`."""
        self.nfev += 1
        self.ncols += 1
        g = self.gains
        q1, q2, v1, v2 = y[:4].tolist()
        s1, c1 = math.sin(q1), math.cos(q1)
        s12, c12 = math.sin(q1 + q2), math.cos(q1 + q2)
        s2, c2 = math.sin(q2), math.cos(q2)
        J11, J12 = -L1 * s1 - L2 * s12, -L2 * s12
        J21, J22 = L1 * c1 + L2 * c12, L2 * c12
        x0, x1 = BASE[0] + L1 * c1 + L2 * c12, BASE[1] + L1 * s1 + L2 * s12
        xd0, xd1 = J11 * v1 + J12 * v2, J21 * v1 + J22 * v2
        st1, ct1, st2, ct2 = math.sin(0.1 * t), math.cos(0.1 * t), math.sin(0.2 * t), math.cos(0.2 * t)
        xr0, xr1 = self._x0[0] + 0.15 * (ct1 - 1.0), self._x0[1] + 0.05 * st2  # (50)
        vr0, vr1 = -0.015 * st1, 0.01 * ct2
        ar0, ar1 = -0.0015 * ct1, -0.002 * st2
        e0, e1 = xr0 - x0, xr1 - x1  # (7)
        b0, b1 = vr0 + self._a0 * e0, vr1 + self._a1 * e1
        inv_det = 1.0 / (J11 * J22 - J12 * J21)
        r0 = (J22 * b0 - J12 * b1) * inv_det - v1  # (9)
        r1 = (J11 * b1 - J21 * b0) * inv_det - v2
        r = np.array([r0, r1])
        r_norm = math.sqrt(r0 * r0 + r1 * r1)
        th = y[4 : 4 + NTH]
        w = th[:NW].reshape(NA, 2)
        p = th[NW : NW + NB]
        d = th[NW + NB :]
        X = np.array([x0, x1, xd0, xd1, xr0, xr1, vr0, vr1, ar0, ar1])[self._rep_flat]  # (30,)
        U = p - d * X  # (68)
        a = np.minimum(np.abs(U), 1.0)  # phi(u) = phi(min(|u|, 1)): both vanish for |u| >= 1
        mu = (1.0 + a * a * (2.0 * a - 3.0)).reshape(5, 6)  # (67)
        dmu = 6.0 * U * (a - 1.0)  # phi'(u) = 6 u (|u| - 1), 0 for |u| >= 1
        udmu = (U * dmu).reshape(5, 6)
        dmu = dmu.reshape(5, 6)
        mu1, mu2 = mu[:, :3, None], mu[:, None, 3:]
        phi = (mu1 * mu2).reshape(NA)  # (69)
        dth = (udmu[:, :3, None] * mu2 + mu1 * udmu[:, None, 3:]).reshape(NA)
        wr = (w @ r).reshape(5, 3, 3)
        gp = np.empty((5, 6))
        gp[:, :3] = dmu[:, :3] * (wr @ mu[:, 3:, None])[:, :, 0]  # (dphi/dp)^T w r, input 1
        gp[:, 3:] = dmu[:, 3:] * (mu[:, None, :3] @ wr)[:, 0, :]  # input 2
        gp = gp.reshape(NB)
        out = np.empty(NY)
        raw = out[4 : 4 + NTH]
        raw[:NW] = (g.Gamma_w * (np.outer(phi - dth, r) - (g.k_w * r_norm) * w)).reshape(NW)  # (16)
        raw[NW : NW + NB] = g.Gamma_p * (gp - (g.k_p * r_norm) * p)  # (18)
        raw[NW + NB :] = g.Gamma_delta * (-X * gp - (g.k_delta * r_norm) * d)  # (17)
        # projection: scale = clip((hi - th)/eps) for raw > 0, clip((th - lo)/eps) for raw < 0,
        # i.e. clip((hw - sign(raw) (th - c)) / eps) with c, hw the box's centre and half-width
        scale = self._hw_eps1 - np.sign(raw) * (th * self._inv_eps1 - self._c_eps1)
        np.minimum(np.maximum(scale, -1.0, out=scale), 1.0, out=scale)
        raw *= scale
        u0, u1 = (phi @ w).tolist()
        tau1 = J11 * e0 + J21 * e1 + self._k0 * r0 + u0  # (15)
        tau2 = J12 * e0 + J22 * e1 + self._k1 * r1 + u1
        h = _H * s2
        f1 = tau1 + h * (2 * v1 * v2 + v2 * v2) - _G1 * c1 - _G2 * c12 - _F0 * v1
        f2 = tau2 - h * v1 * v1 - _G2 * c12 - _F1 * v2
        m11 = _M11 + 2 * _H * c2 + ROTOR
        m12 = _M22 + _H * c2
        m22 = _M22 + ROTOR
        inv_m = 1.0 / (m11 * m22 - m12 * m12)
        out[0], out[1] = v1, v2
        out[2] = (m22 * f1 - m12 * f2) * inv_m
        out[3] = (m11 * f2 - m12 * f1) * inv_m
        out[4 + NTH] = e0 * e0 + e1 * e1
        out[5 + NTH] = tau1 * tau1 + tau2 * tau2
        return out

    def rhs_batch(self, t, y):
        """``dy/dt`` for ``y`` of shape ``(156, k)``, all arrays with the batch axis last."""
        y = np.asarray(y, dtype=float)
        single = y.ndim == 1
        Y = y[:, None] if single else y
        k = Y.shape[1]
        self.nfev += 1
        self.ncols += k
        g = self.gains
        q1, q2, v1, v2 = Y[0], Y[1], Y[2], Y[3]
        # kinematics (closed form)
        s1, c1 = np.sin(q1), np.cos(q1)
        q12 = q1 + q2
        s12, c12 = np.sin(q12), np.cos(q12)
        s2, c2 = np.sin(q2), np.cos(q2)
        J11, J12 = -L1 * s1 - L2 * s12, -L2 * s12
        J21, J22 = L1 * c1 + L2 * c12, L2 * c12
        x = np.empty((2, k))
        x[0] = BASE[0] + L1 * c1 + L2 * c12
        x[1] = BASE[1] + L1 * s1 + L2 * s12
        xdot = np.empty((2, k))
        xdot[0] = J11 * v1 + J12 * v2
        xdot[1] = J21 * v1 + J22 * v2
        # trajectory (50)
        st1, ct1, st2, ct2 = np.sin(0.1 * t), np.cos(0.1 * t), np.sin(0.2 * t), np.cos(0.2 * t)
        x_d = np.array([[self.x0[0] + 0.15 * (ct1 - 1.0)], [self.x0[1] + 0.05 * st2]])
        xdot_d = np.array([[-0.015 * st1], [0.01 * ct2]])
        xddot_d = np.array([[-0.0015 * ct1], [-0.002 * st2]])
        # law (7), (9)
        e = x_d - x
        b = xdot_d + self.alpha * e
        inv_det = 1.0 / (J11 * J22 - J12 * J21)
        r = np.empty((2, k))
        r[0] = (J22 * b[0] - J12 * b[1]) * inv_det - v1
        r[1] = (J11 * b[1] - J21 * b[0]) * inv_det - v2
        # network (67)-(70): X (5, 6, k) inputs per MF, U = p - Delta X
        th = Y[4 : 4 + NTH]
        w = th[:NW].reshape(NA, 2, k)
        p = th[NW : NW + NB].reshape(5, 6, k)
        d = th[NW + NB :].reshape(5, 6, k)
        chi = np.stack(
            [x, xdot, np.broadcast_to(x_d, (2, k)), np.broadcast_to(xdot_d, (2, k)), np.broadcast_to(xddot_d, (2, k))]
        )  # (5, 2, k)
        X = chi[:, _REP, :]
        U = p - d * X  # (68)
        a = np.minimum(np.abs(U), 1.0)
        mu = 1.0 + a * a * (2.0 * a - 3.0)  # (67)
        dmu = 6.0 * U * (a - 1.0)
        udmu = U * dmu
        mu1, mu2 = mu[:, :3, None, :], mu[:, None, 3:, :]
        phi = (mu1 * mu2).reshape(NA, k)  # (69)
        dth = (udmu[:, :3, None, :] * mu2 + mu1 * udmu[:, None, 3:, :]).reshape(NA, k)
        wr = (w[:, 0, :] * r[0] + w[:, 1, :] * r[1]).reshape(5, 3, 3, k)  # w r
        gp = np.empty((5, 6, k))
        gp[:, :3] = dmu[:, :3] * (wr * mu2).sum(axis=2)  # (dphi/dp)^T w r, input 1
        gp[:, 3:] = dmu[:, 3:] * (wr * mu1).sum(axis=1)  # input 2
        r_norm = np.sqrt(r[0] * r[0] + r[1] * r[1])
        raw = np.empty((NTH, k))
        raw[:NW] = (g.Gamma_w * ((phi - dth)[:, None, :] * r[None] - g.k_w * r_norm * w)).reshape(NW, k)  # (16)
        raw[NW : NW + NB] = (g.Gamma_p * (gp - g.k_p * r_norm * p)).reshape(NB, k)  # (18)
        raw[NW + NB :] = (g.Gamma_delta * (-X * gp - g.k_delta * r_norm * d)).reshape(NB, k)  # (17)
        scale = self._hw_eps - np.sign(raw) * (th * self._inv_eps - self._c_eps)  # projection
        np.minimum(np.maximum(scale, -1.0, out=scale), 1.0, out=scale)
        # torque (15)
        u0 = (w[:, 0, :] * phi).sum(axis=0)
        u1 = (w[:, 1, :] * phi).sum(axis=0)
        tau1 = J11 * e[0] + J21 * e[1] + self.K_r[0, 0] * r[0] + u0
        tau2 = J12 * e[0] + J22 * e[1] + self.K_r[1, 0] * r[1] + u1
        # dynamics M qdd = tau - C qd - G - F qd
        h = _H * s2
        f1 = tau1 + h * (2 * v1 * v2 + v2 * v2) - _G1 * c1 - _G2 * c12 - FRICTION[0] * v1
        f2 = tau2 - h * v1 * v1 - _G2 * c12 - FRICTION[1] * v2
        m11 = _M11 + 2 * _H * c2 + ROTOR
        m12 = _M22 + _H * c2
        m22 = _M22 + ROTOR
        inv_m = 1.0 / (m11 * m22 - m12 * m12)
        out = np.empty((NY, k))
        out[0], out[1] = v1, v2
        out[2] = (m22 * f1 - m12 * f2) * inv_m
        out[3] = (m11 * f2 - m12 * f1) * inv_m
        np.multiply(raw, scale, out=out[4 : 4 + NTH])  # projected (16)-(18)
        out[4 + NTH] = e[0] * e[0] + e[1] * e[1]
        out[5 + NTH] = tau1 * tau1 + tau2 * tau2
        return out[:, 0] if single else out

    def torque(self, t, y):
        """``tau`` (15) at one state, shape (2,) [N m] (for tests and logs)."""
        q, v = y[0:2], y[2:4]
        x, J = forward_kinematics(q)
        M = mass_matrix(q)
        qdd = self.rhs(t, y)[2:4]
        return M @ qdd + coriolis(q, v) + gravity(q) + FRICTION * v

    def simulate(self, duration: float = 60.0, rtol: float = 1e-3, atol: float = 1e-3) -> dict:
        """One run; returns ``int_e2`` [m^2 s], ``int_tau2`` [N^2 m^2 s], wall time, counts."""
        self.nfev = self.ncols = 0
        t0 = time.perf_counter()
        sol = solve_ivp(self.rhs, (0.0, duration), self.y0, method="Radau", rtol=rtol, atol=atol, vectorized=True)
        wall = time.perf_counter() - t0
        if not sol.success:
            raise RuntimeError(f"scipy Radau failed: {sol.message}")
        yT = sol.y[:, -1]
        return dict(
            int_e2=float(yT[-2]),
            int_tau2=float(yT[-1]),
            wall_s=wall,
            rtf=duration / wall,
            nfev=int(sol.nfev),
            njev=int(sol.njev),
            nlu=int(sol.nlu),
            steps=int(len(sol.t) - 1),
            rhs_calls=self.nfev,
            rhs_columns=self.ncols,
        )


if __name__ == "__main__":
    ref = ReferenceClosedLoop()
    for _ in range(3):
        res = ref.simulate()
        print({k: (round(v, 6) if isinstance(v, float) else v) for k, v in res.items()})
