"""Smooth box projection for the update laws (16)-(18) and (43).

The paper applies "a projection algorithm ... on the right-hand sides of (16)-(18)" to keep
the estimates bounded. We use an element-wise (box) projection with a linear boundary
layer: for an estimate ``theta`` with outer set ``[lo, hi]`` and layer width ``eps``

.. math::

    \\mathrm{Proj}(\\theta, \\dot\\theta_0) =
    \\begin{cases}
      \\dot\\theta_0 \\, \\mathrm{clip}\\big((hi - \\theta)/\\varepsilon, -1, 1\\big) & \\dot\\theta_0 > 0 \\\\
      \\dot\\theta_0 \\, \\mathrm{clip}\\big((\\theta - lo)/\\varepsilon, -1, 1\\big) & \\dot\\theta_0 \\le 0
    \\end{cases}

- inner set ``[lo + eps, hi - eps]``: the law is exactly the unprojected one;
- boundary layer: the outward component is scaled down linearly (continuous in ``theta``
  and in ``theta_dot_0``, Lipschitz in ``theta``);
- at the outer boundary the outward component is zero, so the exact flow never leaves
  ``[lo, hi]``;
- beyond the outer boundary (reachable only through integration error) an outward update
  is reversed, so the flow returns. Clipping at 0 instead would make every point beyond the
  boundary a fixed point of the outward flow, and an implicit integrator taking long steps
  can settle there (measured: 1 cm beyond a 0.4 m bound with 0.5 s steps); with the
  reversal the implicit stage equations have no such spurious solutions.

With a diagonal adaptation gain and ideal parameters inside the inner set, each removed
component has the sign of ``theta_dot_0`` while ``theta_tilde = theta* - theta`` has the
opposite sign, so the projection only adds non-positive terms to the Lyapunov derivative
(the standard projection property used in Section IV).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BoxBounds:
    """Outer set ``[lower, upper]`` (element-wise) and boundary-layer width ``layer``."""

    lower: np.ndarray
    upper: np.ndarray
    layer: np.ndarray

    @staticmethod
    def make(lower, upper, layer, size: int, name: str) -> "BoxBounds":
        """Bounds of ``size`` entries from scalars or arrays; raises ``ValueError`` naming ``name`` when they are
        not finite, a layer is not > 0 or the inner set is empty."""
        lo = np.broadcast_to(np.asarray(lower, dtype=float), (size,)).copy()
        hi = np.broadcast_to(np.asarray(upper, dtype=float), (size,)).copy()
        eps = np.broadcast_to(np.asarray(layer, dtype=float), (size,)).copy()
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(np.isfinite(eps))):
            raise ValueError(f"{name}: projection bounds must be finite")
        if np.any(eps <= 0):
            raise ValueError(f"{name}: boundary layer width must be > 0, got {layer}")
        if np.any(hi - lo <= 2 * eps):
            raise ValueError(
                f"{name}: need upper - lower > 2 * layer (a non-empty inner set), "
                f"got lower={lower}, upper={upper}, layer={layer}"
            )
        return BoxBounds(lo, hi, eps)

    def contains(self, theta: np.ndarray, tol: float = 0.0) -> bool:
        """Whether every entry of ``theta`` lies in the outer set, up to ``tol``."""
        return bool(np.all(theta >= self.lower - tol) and np.all(theta <= self.upper + tol))

    def in_inner_set(self, theta: np.ndarray) -> np.ndarray:
        """Per entry: whether ``theta`` lies in the inner set ``[lower + layer, upper - layer]``."""
        return (theta >= self.lower + self.layer) & (theta <= self.upper - self.layer)


def project(theta: np.ndarray, theta_dot: np.ndarray, bounds: BoxBounds) -> np.ndarray:
    """Projected update ``Proj(theta, theta_dot)``; shapes ``(N,)``."""
    up = np.clip((bounds.upper - theta) / bounds.layer, -1.0, 1.0)
    down = np.clip((theta - bounds.lower) / bounds.layer, -1.0, 1.0)
    return theta_dot * np.where(theta_dot > 0.0, up, down)
