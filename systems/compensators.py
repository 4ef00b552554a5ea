"""Adaptive compensators: the term added to the PD part ``J^T e + K_r r`` of (15).

A compensator owns a slice of the controller's continuous state. Its :meth:`evaluate`
returns the torque contribution and the time derivative of its state; it never sees the
plant's M, C, G or F.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from safl.systems.config import AflConfig
from safl.systems.fuzzy import FuzzyNetwork
from safl.systems.projection import BoxBounds, project


class Compensator(Protocol):
    """Interface of an adaptive compensator with ``num_states`` continuous states."""

    num_states: int

    def initial_state(self, rng: np.random.Generator) -> np.ndarray: ...

    def evaluate(self, theta: np.ndarray, chi: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def in_boundary_layer(self, theta: np.ndarray) -> bool: ...

    def bounds(self) -> BoxBounds | None: ...


BACKENDS = ("auto", "numba", "numpy")


def resolve_backend(backend: str) -> str:
    """``"auto"`` -> ``"numba"`` when numba imports, else ``"numpy"``; validates the name."""
    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {list(BACKENDS)}, got {backend!r}")
    if backend == "numpy":
        return "numpy"
    from safl.systems.fuzzy_kernels import HAVE_NUMBA

    if backend == "numba" and not HAVE_NUMBA:
        raise ValueError("backend: 'numba' requested but numba is not importable (pip install numba)")
    return "numba" if HAVE_NUMBA else "numpy"


class NoCompensator:
    """PD-only baseline: no adaptive term, no state."""

    def __init__(self, num_joints: int):
        self.num_joints = num_joints
        self.num_states = 0

    def initial_state(self, rng: np.random.Generator) -> np.ndarray:
        return np.zeros(0)

    def evaluate(self, theta, chi, r):
        return np.zeros(self.num_joints), np.zeros(0)

    def in_boundary_layer(self, theta) -> bool:
        return False

    def bounds(self) -> BoxBounds | None:
        return None


class SelfAdjustingFuzzy:
    """The self-adjusting AFL term ``w_hat^T phi_hat(p_hat, Delta_hat, chi)`` with (16)-(18).

    State layout ``theta = [vec(w_hat) (a*n, row-major: w_hat[k, j] at k*n + j), p_hat (b),
    Delta_hat (b)]``.

    .. math::

        \\dot{\\hat w} &= \\Gamma_w \\hat\\phi r^T - \\Gamma_w \\tfrac{\\partial\\hat\\phi}{\\partial\\hat\\Delta}\\hat\\Delta r^T
                       - \\Gamma_w \\tfrac{\\partial\\hat\\phi}{\\partial\\hat p}\\hat p r^T - k_w\\|r\\|\\Gamma_w\\hat w  \\quad (16) \\\\
        \\dot{\\hat\\Delta} &= \\Gamma_\\Delta (\\tfrac{\\partial\\hat\\phi}{\\partial\\hat\\Delta})^T\\hat w r - k_\\Delta\\|r\\|\\Gamma_\\Delta\\hat\\Delta \\quad (17) \\\\
        \\dot{\\hat p} &= \\Gamma_p (\\tfrac{\\partial\\hat\\phi}{\\partial\\hat p})^T\\hat w r - k_p\\|r\\|\\Gamma_p\\hat p \\quad (18)

    each passed through the smooth box projection.

    Args:
        config: gains, rules, projection bounds and initial ranges.
        num_joints: ``n``, the number of outputs (columns of ``w_hat``).
        num_task: ``m``, the number of task coordinates (inputs per signal of ``chi``).
        adapt_mfs: ``False`` freezes ``p`` and ``Delta`` at ``fixed_p``/``fixed_delta`` (the
            fixed-MF comparison controller of Section VI: only (16) with the p/Delta terms
            absent, since constant MFs have no estimation error).
        backend: ``"auto"`` (default: the compiled kernel of :mod:`safl.systems.fuzzy_kernels`
            when numba imports, else numpy), ``"numba"`` or ``"numpy"`` (the reference).
    """

    def __init__(self, config: AflConfig, num_joints: int, num_task: int, *, adapt_mfs: bool = True,
                 fixed_p: np.ndarray | None = None, fixed_delta: np.ndarray | None = None,
                 backend: str = "auto"):
        self.config = config
        self.network = FuzzyNetwork(config.rules_per_input, config.input_scaling or None)
        if self.network.m != num_task:
            raise ValueError(f"rules_per_input: need {num_task} entries (one per task coordinate), "
                             f"got {config.rules_per_input}")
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
                np.asarray(fixed_delta if fixed_delta is not None else 1.0, float), (self.b,)).copy()
        self.backend = resolve_backend(backend)
        self._kernel = None
        if self.backend == "numba":
            from safl.systems import fuzzy_kernels

            full = self.bounds()
            self._kernel_params = fuzzy_kernels.AflKernelParams.make(
                self.network.rules_per_input, self.n, adapt_mfs,
                (config.Gamma_w, config.Gamma_delta, config.Gamma_p, config.k_w, config.k_delta, config.k_p),
                self.network.input_scaling, full.lower, full.upper, full.layer,
                None if adapt_mfs else self.fixed_p, None if adapt_mfs else self.fixed_delta)
            self._kernel = fuzzy_kernels.afl_evaluate

    # -------------------------------------------------------------- state layout
    def split(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``theta`` -> ``(w_hat (a, n), p_hat (b,), Delta_hat (b,))``."""
        w = theta[: self.num_w].reshape(self.a, self.n)
        if not self.adapt_mfs:
            return w, self.fixed_p, self.fixed_delta
        p = theta[self.num_w: self.num_w + self.b]
        d = theta[self.num_w + self.b:]
        return w, p, d

    def bounds(self) -> BoxBounds:
        if not self.adapt_mfs:
            return self.w_bounds
        return BoxBounds(
            np.concatenate([self.w_bounds.lower, self.p_bounds.lower, self.delta_bounds.lower]),
            np.concatenate([self.w_bounds.upper, self.p_bounds.upper, self.delta_bounds.upper]),
            np.concatenate([self.w_bounds.layer, self.p_bounds.layer, self.delta_bounds.layer]))

    def initial_state(self, rng: np.random.Generator) -> np.ndarray:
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
        return not bool(np.all(self.bounds().in_inner_set(theta)))

    # -------------------------------------------------------------- the law
    def evaluate(self, theta: np.ndarray, chi: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Returns ``(w_hat^T phi_hat, d theta / dt)`` for the measured ``chi`` and ``r``.

        Runs the compiled kernel (:func:`safl.systems.fuzzy_kernels.afl_evaluate`) when
        ``backend == "numba"``, else :meth:`evaluate_numpy` (the reference); both give the
        same numbers to round-off (tests/test_kernels.py).
        """
        if self._kernel is not None:
            kp = self._kernel_params
            return self._kernel(np.ascontiguousarray(theta, dtype=float), np.ascontiguousarray(chi, dtype=float),
                                np.ascontiguousarray(r, dtype=float), kp.iparams, kp.fparams, kp.bounds, kp.fixed)
        return self.evaluate_numpy(theta, chi, r)

    def evaluate_numpy(self, theta: np.ndarray, chi: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Plain numpy (16)-(18) via :meth:`FuzzyNetwork.afl_terms`: the test oracle of the kernel."""
        c = self.config
        w, p, d = self.split(theta)
        terms = self.network.afl_terms(w, p, d, chi, r)
        u = w.T @ terms.phi  # the AFL part of (15)
        r_norm = float(np.sqrt(r @ r))
        if self.adapt_mfs:
            regress = terms.phi - terms.dphi_theta
        else:
            regress = terms.phi
        w_dot = c.Gamma_w * (np.outer(regress, r) - c.k_w * r_norm * w)  # (16)
        w_dot = project(theta[: self.num_w], w_dot.reshape(-1), self.w_bounds)
        if not self.adapt_mfs:
            return u, w_dot
        d_dot = c.Gamma_delta * (terms.dphi_delta_T_v - c.k_delta * r_norm * d)  # (17)
        p_dot = c.Gamma_p * (terms.dphi_p_T_v - c.k_p * r_norm * p)  # (18)
        p_dot = project(p, p_dot, self.p_bounds)
        d_dot = project(d, d_dot, self.delta_bounds)
        return u, np.concatenate([w_dot, p_dot, d_dot])
