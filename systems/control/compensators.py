"""Adaptive compensators: the term added to the PD part ``J^T e + K_r r`` of (15).

A compensator owns a slice of the controller's continuous state. Its :meth:`evaluate`
returns the torque contribution and the time derivative of its state; it never sees the
plant's M, C, G or F. The protocol is :class:`Compensator`; :class:`CompensatorBase`
gives the defaults of its optional members.

Equations in this module:

- (16)-(18) with the projection: :func:`afl_adaptation_rates` (numpy, any scalar type),
  run by :meth:`SelfAdjustingFuzzy.evaluate`; its compiled ``float`` twin is
  :func:`safl.systems.control.kernels.fuzzy.afl_torque_step` (the rates plus the torque (15);
  :func:`~safl.systems.control.kernels.fuzzy.afl_evaluate` is the same core without the torque),
  run by the plans of :mod:`safl.systems.control.plans` (:meth:`SelfAdjustingFuzzy.compiled`).
  The numpy path has a runtime role: it runs in the controller's non-``float``
  instances (``AutoDiffXd``: linearization, automatic Jacobians of the implicit
  integrators) and without a plan, and is the tests' oracle of the kernels.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from safl.systems.control.config import AflConfig
from safl.systems.control.fuzzy import FuzzyNetwork
from safl.systems.control.kernels.fuzzy import AflKernelParams
from safl.systems.control.plans import CompiledSpec
from safl.systems.control.projection import BoxBounds, project


class Compensator(Protocol):
    """What an adaptive compensator offers the controllers (:class:`CompensatorBase` has
    the defaults of the optional members).

    Attributes:
        num_states: number of continuous states it owns (first slice of the controller's
            state).
        parameter_names: names of the entries of its numeric parameter vector (the
            adaptation gains; declared by the controller as a Drake numeric parameter).
        scalar_types: the scalar types :meth:`evaluate` supports (``float`` always).
    """

    num_states: int
    parameter_names: tuple[str, ...]
    scalar_types: tuple[type, ...]

    def default_parameters(self) -> np.ndarray:
        """The gains it was built with, shape ``(len(parameter_names),)``."""
        ...

    def initial_state(self, rng: np.random.Generator) -> np.ndarray:
        """Initial estimates drawn from ``rng`` (the same ``rng`` state gives the same
        draw), shape ``(num_states,)``."""
        ...

    def evaluate(
        self, theta: np.ndarray, chi: np.ndarray, r: np.ndarray, params: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(u, d theta / dt)``: its torque term ``(n,)`` and the state derivative, for
        ``chi = [x, xdot, x_d, xdot_d, xddot_d]`` ``(5 m,)`` and ``r`` ``(n,)``. Works for
        every scalar type of the controller (object arrays of ``AutoDiffXd``).
        ``params`` (``None``: :meth:`default_parameters`) are the context's gains."""
        ...

    def compiled(self):
        """Its compiled part for :func:`safl.systems.control.plans.plan_for` (a
        :class:`~safl.systems.control.plans.CompiledSpec`), or ``None``."""
        ...

    def in_boundary_layer(self, theta: np.ndarray) -> bool:
        """Whether some estimate is in the projection's boundary layer (or outside)."""
        ...

    def bounds(self) -> BoxBounds | None:
        """Projection box of its state (``None``: no bounded state)."""
        ...


class CompensatorBase:
    """Defaults of the optional :class:`Compensator` members: no parameters, no bounds,
    no compiled part."""

    parameter_names: tuple[str, ...] = ()
    #: the compensators of this module and of comparison.py are written in generic numpy.
    scalar_types: tuple[type, ...] = (float, AutoDiffXd)

    def default_parameters(self) -> np.ndarray:
        """No parameters: an empty vector."""
        return np.zeros(0)

    def in_boundary_layer(self, theta) -> bool:
        """No projection: never in a boundary layer."""
        return False

    def bounds(self) -> BoxBounds | None:
        """No bounded state."""
        return None

    def compiled(self):
        """No compiled part (the numpy :meth:`evaluate` runs)."""
        return None


#: implementations of the AFL compensator: auto (numba when importable), numba, numpy
BACKENDS = ("auto", "numba", "numpy")


def resolve_backend(backend: str) -> str:
    """``"auto"`` -> ``"numba"`` when numba imports, else ``"numpy"``; validates the name."""
    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {list(BACKENDS)}, got {backend!r}")
    if backend == "numpy":
        return "numpy"
    from safl.systems.control.kernels import HAVE_NUMBA

    if backend == "numba" and not HAVE_NUMBA:
        raise ValueError("backend: 'numba' requested but numba is not importable (pip install numba)")
    return "numba" if HAVE_NUMBA else "numpy"


class NoCompensator(CompensatorBase):
    """PD-only baseline: no adaptive term, no state."""

    def __init__(self, num_joints: int):
        self.num_joints = num_joints
        self.num_states = 0

    def initial_state(self, rng: np.random.Generator) -> np.ndarray:
        """No state."""
        return np.zeros(0)

    def evaluate(self, theta, chi, r, params=None):
        """``(0, [])``: the torque is the PD part alone."""
        return np.zeros(self.num_joints), np.zeros(0)


#: names of the adaptation gains of (16)-(18), in the order of the parameter vector.
AFL_GAIN_NAMES = ("Gamma_w", "Gamma_delta", "Gamma_p", "k_w", "k_delta", "k_p")


def afl_adaptation_rates(
    network: FuzzyNetwork,
    w: np.ndarray,
    p: np.ndarray,
    delta: np.ndarray,
    chi: np.ndarray,
    r: np.ndarray,
    gains: np.ndarray,
    bounds: BoxBounds,
    adapt_mfs: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """The AFL term ``w_hat^T phi_hat`` and the projected update laws (16)-(18), numpy.

    Any scalar type (object arrays of ``AutoDiffXd`` included); the compiled twin is
    :func:`safl.systems.control.kernels.fuzzy.afl_torque_step`.

    Args:
        network: the fuzzy network (rules, scaling).
        w: ``w_hat``, shape ``(a, n)``; p, delta: ``p_hat``, ``Delta_hat``, shape ``(b,)``.
        chi: ``[x, xdot, x_d, xdot_d, xddot_d]``, shape ``(5 m,)``; r: ``(n,)``.
        gains: ``[Gamma_w, Gamma_Delta, Gamma_p, k_w, k_Delta, k_p]``.
        bounds: projection box of the state ``[vec(w), p, Delta]`` (``vec(w)`` only when
            ``adapt_mfs`` is off).
        adapt_mfs: ``False``: fixed MFs, only (16) without the p/Delta terms.

    Returns:
        ``(u (n,), theta_dot)`` with ``theta_dot = [vec(w_dot), p_dot, Delta_dot]``.
    """
    g_w, g_d, g_p, k_w, k_d, k_p = gains
    terms = network.afl_terms(w, p, delta, chi, r)
    u = w.T @ terms.phi  # the AFL part of (15)
    r_norm = np.sqrt(r @ r)
    # phi_hat - (dphi/dDelta) Delta_hat - (dphi/dp) p_hat: the factor of r^T in (16)
    phi_minus_dphi_theta = terms.phi - terms.dphi_theta if adapt_mfs else terms.phi
    num_w = w.size
    w_dot = g_w * (np.outer(phi_minus_dphi_theta, r) - k_w * r_norm * w)  # (16)
    w_dot = project(w.reshape(-1), w_dot.reshape(-1), _slice(bounds, 0, num_w))
    if not adapt_mfs:
        return u, w_dot
    b = p.shape[0]
    d_dot = g_d * (terms.dphi_delta_T_v - k_d * r_norm * delta)  # (17)
    p_dot = g_p * (terms.dphi_p_T_v - k_p * r_norm * p)  # (18)
    p_dot = project(p, p_dot, _slice(bounds, num_w, num_w + b))
    d_dot = project(delta, d_dot, _slice(bounds, num_w + b, num_w + 2 * b))
    return u, np.concatenate([w_dot, p_dot, d_dot])


def _slice(bounds: BoxBounds, lo: int, hi: int) -> BoxBounds:
    return BoxBounds(bounds.lower[lo:hi], bounds.upper[lo:hi], bounds.layer[lo:hi])


class SelfAdjustingFuzzy(CompensatorBase):
    """The self-adjusting AFL term ``w_hat^T phi_hat(p_hat, Delta_hat, chi)`` with (16)-(18).

    State layout ``theta = [vec(w_hat) (a*n, row-major: w_hat[k, j] at k*n + j), p_hat (b),
    Delta_hat (b)]``. Parameters (context): :data:`AFL_GAIN_NAMES` (``Gamma_w``, ``k_w``
    only with fixed MFs).

    .. math::

        \\dot{\\hat w} &= \\Gamma_w \\hat\\phi r^T
            - \\Gamma_w \\tfrac{\\partial\\hat\\phi}{\\partial\\hat\\Delta}\\hat\\Delta r^T
            - \\Gamma_w \\tfrac{\\partial\\hat\\phi}{\\partial\\hat p}\\hat p r^T
            - k_w\\|r\\|\\Gamma_w\\hat w  \\quad (16) \\\\
        \\dot{\\hat\\Delta} &= \\Gamma_\\Delta (\\tfrac{\\partial\\hat\\phi}{\\partial\\hat\\Delta})^T\\hat w r
            - k_\\Delta\\|r\\|\\Gamma_\\Delta\\hat\\Delta \\quad (17) \\\\
        \\dot{\\hat p} &= \\Gamma_p (\\tfrac{\\partial\\hat\\phi}{\\partial\\hat p})^T\\hat w r
            - k_p\\|r\\|\\Gamma_p\\hat p \\quad (18)

    each passed through the smooth box projection (:func:`afl_adaptation_rates`).

    Args:
        config: gains, rules, projection bounds and initial ranges.
        num_joints: ``n``, the number of outputs (columns of ``w_hat``).
        num_task: ``m``, the number of task coordinates (inputs per signal of ``chi``).
        adapt_mfs: ``False`` freezes ``p`` and ``Delta`` at ``fixed_p``/``fixed_delta`` (the
            fixed-MF comparison controller of Section VI: only (16) with the p/Delta terms
            absent, since constant MFs have no estimation error).
        backend: ``"auto"`` (default: a compiled part (:meth:`compiled`) for the plans of
            :mod:`safl.systems.control.plans` when numba imports, else none), ``"numba"`` or
            ``"numpy"`` (no compiled part: the controllers run the numpy path).
    """

    def __init__(
        self,
        config: AflConfig,
        num_joints: int,
        num_task: int,
        *,
        adapt_mfs: bool = True,
        fixed_p: np.ndarray | None = None,
        fixed_delta: np.ndarray | None = None,
        backend: str = "auto",
    ):
        self.config = config
        self.network = FuzzyNetwork(config.rules_per_input, config.input_scaling or None, config.input_groups or None)
        if self.network.m != num_task:
            raise ValueError(
                f"rules_per_input: need {num_task} entries (one per task coordinate), got {config.rules_per_input}"
            )
        self.n = num_joints
        self.a = self.network.a
        self.b = self.network.b
        self.adapt_mfs = adapt_mfs
        self.num_w = self.a * self.n
        self.num_states = self.num_w + (2 * self.b if adapt_mfs else 0)
        pc = config.projection
        self.w_bounds = BoxBounds.make(-pc.w_max, pc.w_max, pc.w_layer, self.num_w, "projection.w")
        self.p_bounds = BoxBounds.make(-pc.p_max, pc.p_max, pc.p_layer, self.b, "projection.p")
        self.delta_bounds = BoxBounds.make(pc.delta_min, pc.delta_max, pc.delta_layer, self.b, "projection.delta")
        if not adapt_mfs:
            self.fixed_p = np.broadcast_to(np.asarray(fixed_p if fixed_p is not None else 1.0, float), (self.b,)).copy()
            self.fixed_delta = np.broadcast_to(
                np.asarray(fixed_delta if fixed_delta is not None else 1.0, float), (self.b,)
            ).copy()
        self._gains = np.array(
            [config.Gamma_w, config.Gamma_delta, config.Gamma_p, config.k_w, config.k_delta, config.k_p], dtype=float
        )
        self.parameter_names = AFL_GAIN_NAMES if adapt_mfs else ("Gamma_w", "k_w")
        self._bounds = self._all_bounds()
        self.backend = resolve_backend(backend)
        self.kernel_params = None
        if self.backend == "numba":
            full = self._bounds
            self.kernel_params = AflKernelParams.make(
                self.network.rules_per_input,
                self.n,
                adapt_mfs,
                self._gains,
                self.network.input_scaling,
                full.lower,
                full.upper,
                full.layer,
                None if adapt_mfs else self.fixed_p,
                None if adapt_mfs else self.fixed_delta,
                self.network.group_sizes,
            )

    # -------------------------------------------------------------- state layout
    def split(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``theta`` -> ``(w_hat (a, n), p_hat (b,), Delta_hat (b,))``."""
        w = theta[: self.num_w].reshape(self.a, self.n)
        if not self.adapt_mfs:
            return w, self.fixed_p, self.fixed_delta
        p = theta[self.num_w : self.num_w + self.b]
        d = theta[self.num_w + self.b :]
        return w, p, d

    def _all_bounds(self) -> BoxBounds:
        if not self.adapt_mfs:
            return self.w_bounds
        return BoxBounds(
            np.concatenate([self.w_bounds.lower, self.p_bounds.lower, self.delta_bounds.lower]),
            np.concatenate([self.w_bounds.upper, self.p_bounds.upper, self.delta_bounds.upper]),
            np.concatenate([self.w_bounds.layer, self.p_bounds.layer, self.delta_bounds.layer]),
        )

    def bounds(self) -> BoxBounds:
        """Projection box of ``[vec(w), p, Delta]`` (``vec(w)`` only with fixed MFs)."""
        return self._bounds

    def default_parameters(self) -> np.ndarray:
        """The gains of :attr:`parameter_names` from the config."""
        return self._gains.copy() if self.adapt_mfs else self._gains[[0, 3]].copy()

    def _full_gains(self, params) -> np.ndarray:
        """The 6 gains of (16)-(18) from a parameter vector (``None``: the config's)."""
        if params is None:
            return self._gains
        if self.adapt_mfs:
            return params
        g = np.zeros(6, dtype=np.asarray(params).dtype)
        g[0], g[3] = params[0], params[1]
        return g

    def kernel_gains(self, params) -> np.ndarray:
        """The 6 gains ``[Gamma_w, Gamma_Delta, Gamma_p, k_w, k_Delta, k_p]`` of the kernels
        from a parameter vector of :attr:`parameter_names` (``None``: the config's)."""
        return self._full_gains(params)

    def initial_state(self, rng: np.random.Generator) -> np.ndarray:
        """``w_hat(0)`` uniform in ``w0_range`` (or 0), ``p_hat(0)``, ``Delta_hat(0)``
        uniform in ``p0_range``, ``delta0_range``."""
        c = self.config
        if c.w0_zero:
            w0 = np.zeros(self.num_w)
        else:
            w0 = rng.uniform(c.w0_range[0], c.w0_range[1], self.num_w)
        if not self.adapt_mfs:
            return w0
        p0 = rng.uniform(c.p0_range[0], c.p0_range[1], self.b)
        d0 = rng.uniform(c.delta0_range[0], c.delta0_range[1], self.b)
        return np.concatenate([w0, p0, d0])

    def in_boundary_layer(self, theta: np.ndarray) -> bool:
        """Whether some estimate is outside the projection's inner set."""
        return not bool(np.all(self._bounds.in_inner_set(theta)))

    # -------------------------------------------------------------- the law
    def compiled(self):
        """Kind ``"afl"``: the packed :class:`~safl.systems.control.kernels.fuzzy.AflKernelParams`
        ``(iparams, fparams, bounds, fixed)``, parameters -> the 6 gains of (16)-(18)
        (:meth:`kernel_gains`); ``None`` with ``backend="numpy"``."""
        packed = self.kernel_params
        if packed is None:
            return None
        return CompiledSpec(
            "afl",
            (packed.iparams, packed.fparams, packed.bounds, packed.fixed),
            lambda params: np.array(self.kernel_gains(params), dtype=float),
        )

    def evaluate(
        self, theta: np.ndarray, chi: np.ndarray, r: np.ndarray, params: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Returns ``(w_hat^T phi_hat, d theta / dt)`` for the measured ``chi`` and ``r``:
        :meth:`evaluate_numpy` (the compiled twin runs inside the plans)."""
        return self.evaluate_numpy(theta, chi, r, params)

    def evaluate_numpy(
        self, theta: np.ndarray, chi: np.ndarray, r: np.ndarray, params: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Plain numpy (16)-(18) (:func:`afl_adaptation_rates`): any scalar type; the
        test oracle of the kernels."""
        w, p, d = self.split(theta)
        return afl_adaptation_rates(
            self.network, w, p, d, chi, r, self._full_gains(params), self._bounds, self.adapt_mfs
        )
