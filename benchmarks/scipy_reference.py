"""A hand-written closed loop of the paper scenario, integrated with scipy's Radau.

What a researcher who does not use safl would write (issue 8): the analytic dynamics of
the reference 2-DOF arm, the known-Jacobian law (7)-(10), the same numpy AFL law
(:meth:`safl.systems.compensators.SelfAdjustingFuzzy.evaluate_numpy`, eqs. (15)-(18)) and
the quadratures of ``|e|^2`` and ``|tau|^2``, all in one right-hand side for
``scipy.integrate.solve_ivp(method="Radau")``. Nothing of Drake is used in the loop.

The robot (the paper's 2-DOF case: joint 1 of the 3-link arm welded; driven joints at
base ``(0.35, 0)`` in the world x-z plane, gravity ``-z``) as uniform rods:

- link lengths ``l = (0.30, 0.25)`` m, masses ``m = (0.8, 0.5)`` kg, centres of mass at
  ``l / 2``, inertias ``m l^2 / 12`` about the centre;
- viscous friction ``F = diag(0.2, 0.1)`` N m s / rad;
- reflected rotor inertia ``rho G^2 = 0.01`` kg m^2 on the diagonal of ``M``;
- ``M(q) qdd + C(q, qd) qd + G(q) + F qd = tau``.

The joint angles follow the model file: ``q = (0, pi/2)`` puts the tip at ``(0.65, 0.25)``.

Run ``python benchmarks/scipy_reference.py`` for one 60 s run at ``rtol = atol = 1e-3``.
"""

import time

import numpy as np
from scipy.integrate import solve_ivp

from safl.systems.compensators import SelfAdjustingFuzzy
from safl.systems.config import AflConfig

# ----------------------------------------------------------------------------- the robot
L1, L2 = 0.30, 0.25  # [m]
M1, M2 = 0.8, 0.5  # [kg]
FRICTION = np.array([0.2, 0.1])  # [N m s / rad]
ROTOR = 0.01  # reflected rotor inertia [kg m^2]
GRAVITY = 9.81  # [m / s^2]
BASE = np.array([0.35, 0.0])  # task position of the first driven joint [m]

_LC1, _LC2 = L1 / 2, L2 / 2
_I1, _I2 = M1 * L1 ** 2 / 12, M2 * L2 ** 2 / 12


def mass_matrix(q):
    """``M(q)``, shape (2, 2) [kg m^2]."""
    c2 = np.cos(q[1])
    m22 = M2 * _LC2 ** 2 + _I2
    m12 = m22 + M2 * L1 * _LC2 * c2
    m11 = M1 * _LC1 ** 2 + _I1 + M2 * (L1 ** 2 + _LC2 ** 2 + 2 * L1 * _LC2 * c2) + _I2
    return np.array([[m11 + ROTOR, m12], [m12, m22 + ROTOR]])


def bias(q, v):
    """``C(q, qd) qd + G(q) + F qd``, shape (2,) [N m]."""
    h = M2 * L1 * _LC2 * np.sin(q[1])
    c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
    coriolis = np.array([-h * (2 * v[0] * v[1] + v[1] ** 2), h * v[0] ** 2])
    gravity = GRAVITY * np.array([(M1 * _LC1 + M2 * L1) * c1 + M2 * _LC2 * c12, M2 * _LC2 * c12])
    return coriolis + gravity + FRICTION * v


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
    xd = np.asarray(x0) + np.array([0.15 * (c1 - 1.0), 0.05 * s2])
    return xd, np.array([-0.015 * s1, 0.01 * c2]), np.array([-0.0015 * c1, -0.002 * s2])


# ----------------------------------------------------------------------------- the loop
class ReferenceClosedLoop:
    """State ``y = [q (2), qd (2), theta (num_states of the AFL), int |e|^2, int |tau|^2]``.

    Args:
        config: the controller gains (default: the paper's, as in known-jacobian.yaml).
        seed: seed of the initial estimates, drawn exactly as ``TaskSpaceController`` does.
        q0, v0: initial joint state [rad], [rad/s].
        backend: ``"numpy"`` (the reference: the plain numpy AFL law) or ``"numba"``.
    """

    def __init__(self, config: AflConfig | None = None, seed: int = 0, q0=(0.0, np.pi / 2), v0=(0.0, 0.0),
                 backend: str = "numpy", x0=(0.65, 0.25)):
        self.config = AflConfig() if config is None else config
        self.comp = SelfAdjustingFuzzy(self.config, 2, 2, backend=backend)
        self.alpha = np.asarray(self.config.alpha, float)
        self.K_r = np.asarray(self.config.K_r, float)
        self.x0 = np.asarray(x0, float)
        theta0 = self.comp.initial_state(np.random.default_rng(seed))
        self.y0 = np.concatenate([q0, v0, theta0, [0.0, 0.0]])
        self.nc = self.comp.num_states
        self.nfev = 0

    def rhs(self, t, y):
        self.nfev += 1
        q, v = y[0:2], y[2:4]
        theta = y[4:4 + self.nc]
        x, J = forward_kinematics(q)
        xdot = J @ v
        x_d, xdot_d, xddot_d = paper_trajectory(t, self.x0)
        e = x_d - x  # (7)
        r = np.linalg.solve(J, xdot_d + self.alpha * e) - v  # (9)
        chi = np.concatenate([x, xdot, x_d, xdot_d, xddot_d])
        u, theta_dot = self.comp.evaluate(theta, chi, r)
        tau = J.T @ e + self.K_r * r + u  # (15)
        qdd = np.linalg.solve(mass_matrix(q), tau - bias(q, v))
        return np.concatenate([v, qdd, theta_dot, [e @ e, tau @ tau]])

    def simulate(self, duration: float = 60.0, rtol: float = 1e-3, atol: float = 1e-3) -> dict:
        """One run; returns ``int_e2`` [m^2 s], ``int_tau2`` [N^2 m^2 s], wall time, counts."""
        self.nfev = 0
        t0 = time.perf_counter()
        sol = solve_ivp(self.rhs, (0.0, duration), self.y0, method="Radau", rtol=rtol, atol=atol)
        wall = time.perf_counter() - t0
        if not sol.success:
            raise RuntimeError(f"scipy Radau failed: {sol.message}")
        yT = sol.y[:, -1]
        return dict(int_e2=float(yT[-2]), int_tau2=float(yT[-1]), wall_s=wall, rtf=duration / wall,
                    nfev=int(sol.nfev), njev=int(sol.njev), nlu=int(sol.nlu), steps=int(len(sol.t) - 1),
                    rhs_calls=self.nfev)


if __name__ == "__main__":
    ref = ReferenceClosedLoop()
    res = ref.simulate()
    print({k: (round(v, 6) if isinstance(v, float) else v) for k, v in res.items()})
