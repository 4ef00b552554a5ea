"""Self-adjusting fuzzy network of Appendix B, eqs. (67)-(70), in the grouped form of (13).

Plain, vectorized numpy; no Drake. The controller LeafSystems wrap it. Every function
takes ``float`` arrays or object arrays of ``AutoDiffXd`` (the scalar-converted controller).

Membership function
-------------------
The 1-D MF of (67) on ``u_j = -1, u_{j+1} = 0, u_{j+2} = 1`` is built from the cubic left
and right pieces with ``L(-1) = 0, L(0) = 1, L'(-1) = L'(0) = 0`` and the mirror
conditions on ``R``; both are the same even polynomial

.. math::  \\varphi(u) = 1 - 3u^2 + 2|u|^3 \\quad (|u| \\le 1), \\qquad 0 \\text{ otherwise,}

which is C^1 on the real line (zero slope at -1, 0, 1). The MF of an input ``x_l`` with
centre parameter ``p`` and width parameter ``Delta`` is ``mu = phi(p - Delta * x_l)`` (68):
it is centred at ``x = p / Delta`` with half-width ``1 / Delta`` (``Delta`` is an inverse
width: ``Delta -> 0`` flattens the MF to a constant, which is why the projection keeps
``Delta_hat`` above a positive floor).

Network structure (the grouping of (13))
--------------------------------------
``chi = [x, xdot, x_d, xdot_d, xddot_d]`` has ``S = 5`` signals of ``m`` task coordinates.
Each signal ``s`` has its own product-grid sub-network over its ``m`` inputs with
``Lambda_i`` MFs on input ``i``. Hence ``a = S * prod(Lambda)`` rules and
``b = S * sum(Lambda)`` centres and widths, eq. (13).

Input groups (beyond the paper)
-------------------------------
``groups`` (sizes ``g_1, ..., g_G`` with ``sum g_k = m``) splits the ``m`` task coordinates into
consecutive groups; every signal then gets one product grid per group instead of one over all
``m`` inputs: ``a = S * sum_k prod_{i in k} Lambda_i`` rules, ``b`` unchanged. For ``m = 6`` (a
pose task) and ``Lambda = 3``: one group, 5 * 3^6 = 3 645 rules; ``[3, 3]`` (position,
orientation), 270; ``[1] * 6`` (per axis), 90. It is still the grouped form (13) (a sum of
sub-networks over subsets of the inputs, each rule a product of MFs of its inputs), so the
update laws (16)-(18) and the proof apply unchanged; only the approximation property (13) is
then claimed for functions that such sums represent to ``epsilon_N`` (docs/pose.md).

Index layout
------------
- ``p``, ``Delta`` (shape ``(b,)``): index ``s * sum(Lambda) + sum(Lambda[:i]) + j`` for
  signal ``s``, input ``i``, MF ``j`` (MF fastest, then input, then signal).
- ``phi`` (shape ``(a,)``) and the rows of ``w`` (shape ``(a, n_out)``): index
  ``s * prod(Lambda) + ravel_multi_index((j_1, ..., j_m), Lambda)`` (C order: ``j_m``
  fastest). Column ``k`` of ``w`` is output ``k`` (joint ``k``). With groups: ``s * G +
  (rules of the earlier groups) + ravel_multi_index`` over the group's inputs, ``G`` the
  rules per signal (the compiled kernel uses the same order).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

#: number of signals of chi = [x, xdot, x_d, xdot_d, xddot_d] (the 5 of (13))
NUM_SIGNALS = 5
#: names of the signals of chi, in order
SIGNAL_NAMES = ("x", "xdot", "x_d", "xdot_d", "xddot_d")


def _as_array(a) -> np.ndarray:
    """``a`` as a ``float`` array, or unchanged if it is an object array (``AutoDiffXd``
    entries: the network's numpy path works for every scalar type)."""
    a = np.asarray(a)
    return a if a.dtype == object else a.astype(float, copy=False)


def membership(u: np.ndarray) -> np.ndarray:
    """The 1-D polynomial MF of (67) with support [-1, 1]; vectorized over ``u`` (any
    scalar type)."""
    u = _as_array(u)
    au = np.abs(u)
    return np.where(au < 1.0, 1.0 - 3.0 * u * u + 2.0 * au * au * au, 0.0)


def membership_derivative(u: np.ndarray) -> np.ndarray:
    """d(phi)/du = 6 u (|u| - 1) on [-1, 1], 0 outside (continuous, zero at -1, 0, 1)."""
    u = _as_array(u)
    au = np.abs(u)
    return np.where(au < 1.0, 6.0 * u * (au - 1.0), 0.0)


@dataclass(frozen=True)
class AflTerms:
    """What the update laws (16)-(18) need at one evaluation.

    Attributes:
        phi: ``phi_hat``, shape ``(a,)``.
        dphi_theta: ``(dphi/dDelta) Delta_hat + (dphi/dp) p_hat``, shape ``(a,)``.
        dphi_delta_T_v: ``(dphi/dDelta)^T v``, shape ``(b,)``, with ``v = w_hat r``.
        dphi_p_T_v: ``(dphi/dp)^T v``, shape ``(b,)``.
    """

    phi: np.ndarray
    dphi_theta: np.ndarray
    dphi_delta_T_v: np.ndarray
    dphi_p_T_v: np.ndarray


class FuzzyNetwork:
    """The grouped self-adjusting fuzzy network ``w^T phi(p, Delta, chi)`` of (13), (70).

    Args:
        rules_per_input: ``Lambda_i`` for each of the ``m`` task coordinates (each >= 2).
        input_scaling: optional per-signal factors (length 5) applied to ``chi`` before the
            MFs, ``chi_s <- scale_s * chi_s``; ``None`` (the paper's choice) is SI units.
    """

    def __init__(
        self,
        rules_per_input: Sequence[int],
        input_scaling: Sequence[float] | None = None,
        groups: Sequence[int] | None = None,
    ):
        rules = [int(k) for k in rules_per_input]
        if len(rules) < 1:
            raise ValueError("rules_per_input: need at least one task coordinate")
        for k, orig in zip(rules, rules_per_input):
            if k != orig or k < 2:
                raise ValueError(f"rules_per_input: each Lambda_i must be an integer >= 2, got {list(rules_per_input)}")
        self.rules_per_input = tuple(rules)
        self.m = len(rules)
        self.rules_per_group = int(np.prod(rules))
        self.params_per_group = int(np.sum(rules))
        self.a = NUM_SIGNALS * self.rules_per_group  # (13)
        self.b = NUM_SIGNALS * self.params_per_group  # (13)
        if input_scaling is None:
            scale = np.ones(NUM_SIGNALS)
        else:
            scale = np.asarray(input_scaling, dtype=float)
            if scale.shape != (NUM_SIGNALS,) or not np.all(np.isfinite(scale)) or np.any(scale <= 0):
                raise ValueError(f"input_scaling: need {NUM_SIGNALS} positive finite factors, got {input_scaling!r}")
        self.input_scaling = scale
        self._offsets = np.concatenate([[0], np.cumsum(rules)]).astype(int)
        sizes = [self.m] if not groups else [int(g) for g in groups]
        if any(g < 1 for g in sizes) or sum(sizes) != self.m or list(groups or [self.m]) != sizes:
            raise ValueError(
                f"input_groups: positive integers summing to the {self.m} task coordinates, got {list(groups)}"
            )
        self.group_sizes = tuple(sizes)
        self._parts = None
        if len(sizes) > 1:
            self._set_up_groups(rules, scale, sizes)
        # einsum subscripts for the contraction over all inputs but one.
        letters = "abcdefghijklmnopqr"[: self.m]
        self._group_subscripts = "z" + letters
        self._contract = []
        for i in range(self.m):
            others = [f"z{letters[l]}" for l in range(self.m) if l != i]
            self._contract.append(
                f"{self._group_subscripts}," + ",".join(others) + f"->z{letters[i]}"
                if others
                else f"{self._group_subscripts}->z{letters[i]}"
            )

    def _set_up_groups(self, rules, scale, sizes) -> None:
        """Sub-networks of the groups and the index maps into the whole network's layout."""
        m, L = self.m, self.params_per_group
        parts, lo, row = [], 0, 0
        G_tot = sum(int(np.prod(rules[lo_ : lo_ + g])) for lo_, g in zip(np.cumsum([0] + sizes[:-1]), sizes))
        for g in sizes:
            sub = FuzzyNetwork(rules[lo : lo + g], scale)
            chi_idx = np.array([s * m + lo + i for s in range(NUM_SIGNALS) for i in range(g)])
            p_idx = np.array(
                [
                    s * L + self._offsets[lo + i] + j
                    for s in range(NUM_SIGNALS)
                    for i in range(g)
                    for j in range(rules[lo + i])
                ]
            )
            r_idx = np.array([s * G_tot + row + k for s in range(NUM_SIGNALS) for k in range(sub.rules_per_group)])
            parts.append((sub, chi_idx, p_idx, r_idx))
            lo += g
            row += sub.rules_per_group
        self._parts = parts
        self.rules_per_group = G_tot
        self.a = NUM_SIGNALS * G_tot

    def _grouped_only(self, what: str):
        if self._parts is not None:
            raise ValueError(
                f"FuzzyNetwork.{what}: defined for one input group only (its rules all have m inputs); this "
                f"network has the groups {list(self.group_sizes)}"
            )

    # ------------------------------------------------------------------ helpers
    def scaled_inputs(self, chi: np.ndarray) -> np.ndarray:
        """``chi`` (shape ``(5 m,)``) as a scaled ``(5, m)`` array."""
        chi = _as_array(chi)
        if chi.shape != (NUM_SIGNALS * self.m,):
            raise ValueError(f"chi: expected shape ({NUM_SIGNALS * self.m},), got {chi.shape}")
        return chi.reshape(NUM_SIGNALS, self.m) * self.input_scaling[:, None]

    def _arguments(self, p: np.ndarray, delta: np.ndarray, chi: np.ndarray):
        """Per input ``i``: ``u_i = p - Delta * chi`` of shape (5, Lambda_i), and chi_i (5,)."""
        X = self.scaled_inputs(chi)
        P = _as_array(p).reshape(NUM_SIGNALS, self.params_per_group)
        D = _as_array(delta).reshape(NUM_SIGNALS, self.params_per_group)
        U = P - D * np.repeat(X, self.rules_per_input, axis=1)  # (68)
        return X, [U[:, self._offsets[i] : self._offsets[i + 1]] for i in range(self.m)]

    def _outer(self, factors: list[np.ndarray]) -> np.ndarray:
        """Group-wise outer product of per-input (5, Lambda_i) arrays -> (5, Lambda_1, ...)."""
        out = factors[0]
        for f in factors[1:]:
            out = out[..., None] * f.reshape((NUM_SIGNALS,) + (1,) * (out.ndim - 1) + (f.shape[1],))
        return out

    # ------------------------------------------------------------------ public API
    def phi(self, p: np.ndarray, delta: np.ndarray, chi: np.ndarray) -> np.ndarray:
        """Membership value vector ``phi(p, Delta, chi)``, shape ``(a,)``, eqs. (69)-(70)."""
        if self._parts is not None:
            p, delta, chi = (_as_array(v) for v in (p, delta, chi))
            parts = [(r, sub.phi(p[pi], delta[pi], chi[ci])) for sub, ci, pi, r in self._parts]
            out = np.zeros(self.a, dtype=parts[0][1].dtype)
            for r, val in parts:
                out[r] = val
            return out
        _, U = self._arguments(p, delta, chi)
        return self._outer([membership(u) for u in U]).reshape(self.a)

    def output(self, w: np.ndarray, p: np.ndarray, delta: np.ndarray, chi: np.ndarray) -> np.ndarray:
        """Network output ``w^T phi``, shape ``(n_out,)`` (70)."""
        return np.asarray(w).T @ self.phi(p, delta, chi)

    def jacobians(self, p: np.ndarray, delta: np.ndarray, chi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Dense ``(dphi/dp, dphi/dDelta)``, each shape ``(a, b)``.

        Exact derivatives of the piecewise polynomial. Dense matrices are for analysis
        and tests; the controller uses :meth:`afl_terms`, which never forms them.
        """
        if self._parts is not None:
            p, delta, chi = (_as_array(v) for v in (p, delta, chi))
            Dp, DD = np.zeros((self.a, self.b)), np.zeros((self.a, self.b))
            for sub, ci, pi, r in self._parts:
                dp, dd = sub.jacobians(p[pi], delta[pi], chi[ci])
                Dp[np.ix_(r, pi)], DD[np.ix_(r, pi)] = dp, dd
            return Dp, DD
        X, U = self._arguments(p, delta, chi)
        mu = [membership(u) for u in U]
        dmu = [membership_derivative(u) for u in U]
        Dp = np.zeros((NUM_SIGNALS, self.rules_per_group, NUM_SIGNALS, self.params_per_group))
        DD = np.zeros_like(Dp)
        groups = np.arange(NUM_SIGNALS)
        for i in range(self.m):  # loop over task coordinates (m <= 3), never over rules
            Li = self.rules_per_input[i]
            for j in range(Li):
                onehot = np.zeros((NUM_SIGNALS, Li))
                onehot[:, j] = dmu[i][:, j]
                factors = [mu[l] if l != i else onehot for l in range(self.m)]
                col = self._outer(factors).reshape(NUM_SIGNALS, self.rules_per_group)
                Dp[groups, :, groups, self._offsets[i] + j] = col
                DD[groups, :, groups, self._offsets[i] + j] = -X[:, i][:, None] * col
        return Dp.reshape(self.a, self.b), DD.reshape(self.a, self.b)

    def afl_terms(self, w: np.ndarray, p: np.ndarray, delta: np.ndarray, chi: np.ndarray, r: np.ndarray) -> AflTerms:
        """Everything (15)-(18) need, without forming the ``a x b`` Jacobians.

        Uses ``(dphi/dp) p + (dphi/dDelta) Delta = sum_i (u_i phi'(u_i)) prod_{l != i} mu_l``
        (since ``d mu / dp = phi'(u)`` and ``d mu / dDelta = -chi phi'(u)``), and contracts
        ``v = w r`` against the products of the other inputs' MFs.
        """
        if self._parts is not None:  # the groups' sub-networks, scattered into the whole layout
            p, delta, chi = (_as_array(v) for v in (p, delta, chi))
            w, r_vec = np.asarray(w), np.asarray(r)
            terms = [
                (rows, pi, sub.afl_terms(w[rows], p[pi], delta[pi], chi[ci], r_vec))
                for sub, ci, pi, rows in self._parts
            ]
            dtype = object if any(t.phi.dtype == object for _, _, t in terms) else float
            phi, dth = np.zeros(self.a, dtype=dtype), np.zeros(self.a, dtype=dtype)
            gd, gp = np.zeros(self.b, dtype=dtype), np.zeros(self.b, dtype=dtype)
            for rows, pi, t in terms:
                phi[rows], dth[rows], gd[pi], gp[pi] = t.phi, t.dphi_theta, t.dphi_delta_T_v, t.dphi_p_T_v
            return AflTerms(phi=phi, dphi_theta=dth, dphi_delta_T_v=gd, dphi_p_T_v=gp)
        X, U = self._arguments(p, delta, chi)
        mu = [membership(u) for u in U]
        dmu = [membership_derivative(u) for u in U]
        phi_t = self._outer(mu)
        dtheta = np.zeros_like(phi_t)
        for i in range(self.m):
            dtheta += self._outer([mu[l] if l != i else U[i] * dmu[i] for l in range(self.m)])
        v = (np.asarray(w) @ np.asarray(r)).reshape(phi_t.shape)
        gp = []
        gd = []
        for i in range(self.m):
            others = [mu[l] for l in range(self.m) if l != i]
            G = np.einsum(self._contract[i], v, *others)  # (5, Lambda_i)
            gp.append(dmu[i] * G)
            gd.append(-X[:, i][:, None] * dmu[i] * G)
        return AflTerms(
            phi=phi_t.reshape(self.a),
            dphi_theta=dtheta.reshape(self.a),
            dphi_delta_T_v=np.concatenate(gd, axis=1).reshape(self.b),
            dphi_p_T_v=np.concatenate(gp, axis=1).reshape(self.b),
        )

    # ------------------------------------------------------------------ batches (analysis)
    def rule_parameter_index(self) -> np.ndarray:
        """``param[i, l]``: index in ``p`` / ``Delta`` of rule ``i``'s MF on input ``l``,
        shape ``(a, m)`` (rule ``i`` of signal group ``s`` is ``s * prod(Lambda) +
        ravel_multi_index((j_1, ..., j_m), Lambda)``; parameter ``s * sum(Lambda) +
        sum(Lambda[:l]) + j``)."""
        self._grouped_only("rule_parameter_index")
        P, S = self.rules_per_group, self.params_per_group
        multi = np.array(np.unravel_index(np.arange(P), self.rules_per_input)).T  # (P, m), C order
        param = np.zeros((self.a, self.m), dtype=int)
        for s in range(NUM_SIGNALS):
            param[s * P : (s + 1) * P] = s * S + self._offsets[:-1][None, :] + multi
        return param

    def parameter_input_index(self) -> np.ndarray:
        """``k[j]``: the entry of ``chi`` (``(5 m,)``) that feeds MF parameter ``j``, shape ``(b,)``."""
        self._grouped_only("parameter_input_index")
        idx = np.empty(self.b, dtype=int)
        for s in range(NUM_SIGNALS):
            for l in range(self.m):
                lo = s * self.params_per_group + self._offsets[l]
                idx[lo : lo + self.rules_per_input[l]] = s * self.m + l
        return idx

    def evaluate_batch(
        self, p: np.ndarray, delta: np.ndarray, chi: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``phi`` (69) at ``N`` inputs ``chi`` ``(N, 5 m)`` and its local partials: returns
        ``phi (N, a)``, ``dphi_i / dp_{param[i, l]}`` ``(N, a, m)`` and
        ``dphi_i / dDelta_{param[i, l]}`` ``(N, a, m)`` (``param`` of
        :meth:`rule_parameter_index`). For fits over many samples; same values as
        :meth:`phi` and :meth:`jacobians` at each sample (tests/test_fuzzy.py)."""
        self._grouped_only("evaluate_batch")
        param = self.rule_parameter_index()
        k = self.parameter_input_index()
        X = np.atleast_2d(np.asarray(chi, dtype=float))[:, k] * self.input_scaling[k // self.m]  # (N, b)
        U = np.asarray(p, dtype=float)[None, :] - np.asarray(delta, dtype=float)[None, :] * X  # (68)
        MU, DMU = membership(U)[:, param], membership_derivative(U)[:, param]  # (N, a, m)
        phi = np.prod(MU, axis=2)  # (69)
        Dp = np.empty_like(MU)
        for l in range(self.m):
            others = np.prod(np.delete(MU, l, axis=2), axis=2) if self.m > 1 else 1.0
            Dp[:, :, l] = DMU[:, :, l] * others
        return phi, Dp, -X[:, param] * Dp

    def centres_and_half_widths(self, p: np.ndarray, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """MF centres ``p / Delta`` and half-widths ``1 / Delta`` in (scaled) input units."""
        p = np.asarray(p, dtype=float)
        delta = np.asarray(delta, dtype=float)
        return p / delta, 1.0 / np.abs(delta)
