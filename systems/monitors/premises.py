"""The proof's premises, watched cycle by cycle on a robot (``safl drive``).

The a-posteriori certificate (``safl.analysis.bounds.certificate``) needs the plant's model
along the run, which a robot never has. What a 1 kHz loop can check online is whether the
premises of Theorem 1 hold and whether the error stays inside a radius certified offline:

- ``saturation``: the commanded torque is within the torque limits (the proof has no
  saturation: a clipped torque is not the law's torque);
- ``projection``: the estimates are inside the projection's outer set (16)-(18);
- ``sigma``: ``sigma_min(J)`` is above the singularity guard (``J^{-1}`` of (10) exists);
- ``radius``: ``|z| = |[e; r]|`` is within ``certified_radius_m`` (a scenario's
  ``robot_interface`` field, computed offline, e.g. by ``safl check-lyapunov``; 0: none) from
  ``certified_after_s`` on (the bound is ultimate: it holds after the transient).

:class:`PremiseMonitor` counts the cycles on which each premise fails, keeps ``max |z|``, and
with ``stop_after_s > 0`` asks for a (damped) stop when any premise has failed continuously
for longer than that.
"""

from __future__ import annotations

import math

import numpy as np
from safl.systems.control.kernels import jit

#: the premises, in the order of their bits in :meth:`PremiseMonitor.check`'s mask
PREMISES = ("saturation", "projection", "sigma", "radius")


@jit
def premise_arrays(tau_c, tau_max, theta, lower, upper, e, r):
    """``(mask, |z|)`` of the array premises of :meth:`PremiseMonitor.check` in one compiled pass
    (``float``): bit 0 when some ``|tau_c| > tau_max``, bit 1 when some estimate is outside
    ``[lower, upper]`` (empty ``lower``: none bounded), and ``|z| = sqrt(|e|^2 + |r|^2)``. A NaN
    entry fails no comparison (as numpy's)."""
    mask = 0
    for i in range(tau_c.shape[0]):
        if abs(tau_c[i]) > tau_max[i]:
            mask |= 1
            break
    if lower.shape[0] > 0:
        for k in range(theta.shape[0]):
            if theta[k] < lower[k] or theta[k] > upper[k]:
                mask |= 2
                break
    ee = 0.0
    for i in range(e.shape[0]):
        ee += e[i] * e[i]
    rr = 0.0
    for i in range(r.shape[0]):
        rr += r[i] * r[i]
    return mask, math.sqrt(ee + rr)


class PremiseMonitor:
    """Counts the premise failures of a run (module docstring).

    Args:
        tau_max: torque limits [N m], shape ``(n,)``.
        lower, upper: the estimates' outer set, shape ``(num_estimates,)`` (``None``: no bounded estimates).
        min_sigma: the singularity guard on ``sigma_min(J)`` [m/rad].
        radius_m: the certified radius of ``|z|`` [m]; 0 = none (the ``radius`` premise is not checked).
        radius_after_s: robot time from which the radius is checked [s].
        stop_after_s: ask for a stop when a premise fails for longer than this [s]; 0 = report only.
    """

    def __init__(
        self,
        tau_max,
        lower,
        upper,
        min_sigma: float,
        radius_m: float = 0.0,
        radius_after_s: float = 0.0,
        stop_after_s: float = 0.0,
    ):
        self.tau_max = np.asarray(tau_max, dtype=float)
        self.lower = None if lower is None else np.asarray(lower, dtype=float)
        self.upper = None if upper is None else np.asarray(upper, dtype=float)
        self._lower = np.zeros(0) if lower is None else self.lower  # (the kernel's: empty = no bounds)
        self._upper = np.zeros(0) if upper is None else self.upper
        self.min_sigma = float(min_sigma)
        self.radius_m = float(radius_m)
        self.radius_after_s = float(radius_after_s)
        self.stop_after_s = float(stop_after_s)
        #: cycles on which each premise failed
        self.failures = {name: 0 for name in PREMISES}
        #: the largest ``|z|`` seen [m]
        self.max_z = 0.0
        #: ``|z|`` of the last cycle [m]
        self.last_z = 0.0
        self.cycles = 0
        self._since: float | None = None

    def check(self, t: float, tau_c: np.ndarray, theta: np.ndarray, sigma: float, e: np.ndarray, r: np.ndarray) -> int:
        """One cycle at robot time ``t`` [s]: the commanded torque ``tau_c`` (before the limits),
        the estimates ``theta``, ``sigma_min(J)``, the task error ``e`` and ``r``. Returns the
        mask of the failed premises (bit ``k``: ``PREMISES[k]``)."""
        mask, z = premise_arrays(tau_c, self.tau_max, theta, self._lower, self._upper, e, r)
        return self.account(t, mask, sigma, z)

    def account(self, t: float, mask: int, sigma: float, z: float) -> int:
        """The rest of :meth:`check` after :func:`premise_arrays` (its ``mask`` and ``z``, e.g.
        from the drive's compiled pass): the ``sigma`` and ``radius`` premises, the counts.
        Returns the mask of the failed premises."""
        if not sigma >= self.min_sigma:
            mask |= 4
        self.last_z = z
        if z > self.max_z:
            self.max_z = z
        if self.radius_m > 0 and t >= self.radius_after_s and not z <= self.radius_m:
            mask |= 8
        self.cycles += 1
        if mask:
            for k, name in enumerate(PREMISES):
                if mask >> k & 1:
                    self.failures[name] += 1
            if self._since is None:
                self._since = t
        else:
            self._since = None
        return mask

    def stop_cause(self, t: float, mask: int) -> str | None:
        """The one-line cause of a stop when the premises in ``mask`` have failed for longer
        than ``stop_after_s`` at time ``t``, else ``None``."""
        if not (self.stop_after_s > 0 and mask and self._since is not None and t - self._since > self.stop_after_s):
            return None
        names = ", ".join(name for k, name in enumerate(PREMISES) if mask >> k & 1)
        return (
            f"monitor: premise {names} failed for {(t - self._since) * 1e3:.0f} ms "
            f"(> robot_interface.monitor_stop_after_s = {self.stop_after_s:g} s)"
        )

    def report(self, radius_reason: str = "") -> dict:
        """``certified_radius_m`` (``None`` without one, ``certified_radius_reason`` says why),
        ``max_z_norm``, ``premise_failure_cycles`` per premise, ``monitored_cycles``."""
        return {
            "certified_radius_m": self.radius_m if self.radius_m > 0 else None,
            "certified_radius_reason": "robot_interface.certified_radius_m"
            if self.radius_m > 0
            else (radius_reason or "no certified radius for this scenario (robot_interface.certified_radius_m = 0)"),
            "max_z_norm": self.max_z,
            "premise_failure_cycles": dict(self.failures),
            "monitored_cycles": self.cycles,
        }
