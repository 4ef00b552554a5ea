"""Typed configuration of the task-space controllers.

Defaults are the paper's Section VI values (known-Jacobian experiment, 2 task
coordinates). Everything is validated by :func:`validate_afl_config` before any system is
built; errors are ``ValueError`` naming the field and its valid range.
"""


import dataclasses as dc
from typing import List

import numpy as np


@dc.dataclass
class ProjectionConfig:
    """Outer sets and boundary layers of the smooth projection (see ``projection.py``).

    ``w_hat`` entries in ``[-w_max, w_max]``, ``p_hat`` in ``[-p_max, p_max]``,
    ``Delta_hat`` in ``[delta_min, delta_max]`` with ``delta_min > 0`` (paper-notes item 5:
    ``Delta -> 0`` flattens an MF to a constant; the positive floor keeps every MF
    informative). Bounds were fixed before any comparison: ``w_max = 100`` is about 40x the
    largest gravity torque of the reference arm (2.65 N m), ``p_max = 10`` is 10x the
    initial range, ``[0.05, 10]`` spans half-widths of 0.1 m to 20 (input units).
    """

    w_max: float = 100.0
    w_layer: float = 5.0
    p_max: float = 10.0
    p_layer: float = 0.5
    delta_min: float = 0.05
    delta_max: float = 10.0
    delta_layer: float = 0.05


@dc.dataclass
class AflConfig:
    """Gains of the task-space controllers, eqs. (9), (15)-(18); paper Section VI defaults.

    Diagonal gain matrices are given by their diagonals (``K_r``: one entry per driven
    joint, ``alpha``: one per task coordinate); adaptation gains are scalars times the
    identity, as in the paper (``Gamma_w = I_a``, ``Gamma_Delta = 0.02 I_b``,
    ``Gamma_p = 0.07 I_b``). An adaptation gain or leakage of 0 switches that term off
    (used as a negative control); negative values are rejected.

    Initial estimates are drawn uniformly from the ``*_range`` intervals (the paper:
    ``w_hat(0), p_hat(0)`` in [-1, 1], ``Delta_hat(0)`` in [0, 1]; we draw widths from
    ``[delta_min + delta_layer, 1]``, the part of [0, 1] inside the projection's inner set,
    paper-notes item 9). ``w0_zero`` starts ``w_hat`` at exactly 0.
    """

    K_r: List[float] = dc.field(default_factory=lambda: [50.0, 20.0])
    alpha: List[float] = dc.field(default_factory=lambda: [8.0, 7.6])
    Gamma_w: float = 1.0
    Gamma_delta: float = 0.02
    Gamma_p: float = 0.07
    k_w: float = 0.002
    k_delta: float = 0.8
    k_p: float = 0.5
    rules_per_input: List[int] = dc.field(default_factory=lambda: [3, 3])
    input_scaling: List[float] = dc.field(default_factory=list)
    w0_range: List[float] = dc.field(default_factory=lambda: [-1.0, 1.0])
    p0_range: List[float] = dc.field(default_factory=lambda: [-1.0, 1.0])
    delta0_range: List[float] = dc.field(default_factory=lambda: [0.1, 1.0])
    w0_zero: bool = False
    projection: ProjectionConfig = dc.field(default_factory=ProjectionConfig)
    min_sigma_J: float = 1e-2


def _check_positive_vector(name: str, value, size: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (size,):
        raise ValueError(f"{name}: expected {size} diagonal entries, got {list(np.atleast_1d(value))}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"{name}: every entry must be finite and > 0, got {list(arr)}")
    return arr


def _check_nonnegative(name: str, value) -> float:
    v = float(value)
    if not np.isfinite(v) or v < 0:
        raise ValueError(f"{name}: must be finite and >= 0 (0 switches the term off), got {value}")
    return v


def _check_range(name: str, value, lo: float, hi: float):
    if len(value) != 2 or not value[0] <= value[1]:
        raise ValueError(f"{name}: expected [low, high] with low <= high, got {value}")
    if value[0] < lo or value[1] > hi:
        raise ValueError(f"{name}: must lie inside the projection's inner set [{lo}, {hi}], got {value}")
    return float(value[0]), float(value[1])


def validate_gains(config: AflConfig, num_joints: int, num_task: int) -> None:
    """Checks the PD part (``K_r``, ``alpha``, ``min_sigma_J``)."""
    _check_positive_vector("K_r", config.K_r, num_joints)
    _check_positive_vector("alpha", config.alpha, num_task)
    if not np.isfinite(config.min_sigma_J) or config.min_sigma_J <= 0:
        raise ValueError(f"min_sigma_J: must be > 0, got {config.min_sigma_J}")


def validate_afl_config(config: AflConfig, num_joints: int, num_task: int) -> None:
    """Checks every field of ``config`` for a robot with the given sizes."""
    if not isinstance(config, AflConfig):
        raise TypeError(f"config: expected AflConfig, got {type(config).__name__}")
    validate_gains(config, num_joints, num_task)
    for name in ("Gamma_w", "Gamma_delta", "Gamma_p", "k_w", "k_delta", "k_p"):
        _check_nonnegative(name, getattr(config, name))
    rules = list(config.rules_per_input)
    if len(rules) != num_task or any(int(k) != k or k < 2 for k in rules):
        raise ValueError(f"rules_per_input: need {num_task} integers >= 2 (one per task coordinate), got {rules}")
    if config.input_scaling and (len(config.input_scaling) != 5 or any(s <= 0 for s in config.input_scaling)):
        raise ValueError(f"input_scaling: empty (off) or 5 positive factors for [x, xdot, x_d, xdot_d, xddot_d], "
                         f"got {config.input_scaling}")
    pc = config.projection
    if not pc.delta_min > 0:
        raise ValueError(f"projection.delta_min: must be > 0, got {pc.delta_min}")
    for name in ("w_max", "p_max", "w_layer", "p_layer", "delta_layer"):
        if not getattr(pc, name) > 0:
            raise ValueError(f"projection.{name}: must be > 0, got {getattr(pc, name)}")
    if not pc.delta_max - pc.delta_min > 2 * pc.delta_layer:
        raise ValueError(f"projection: need delta_max - delta_min > 2 * delta_layer, got "
                         f"[{pc.delta_min}, {pc.delta_max}] with layer {pc.delta_layer}")
    if not pc.w_max > pc.w_layer or not pc.p_max > pc.p_layer:
        raise ValueError("projection: need w_max > w_layer and p_max > p_layer")
    _check_range("w0_range", config.w0_range, -pc.w_max + pc.w_layer, pc.w_max - pc.w_layer)
    _check_range("p0_range", config.p0_range, -pc.p_max + pc.p_layer, pc.p_max - pc.p_layer)
    _check_range("delta0_range", config.delta0_range, pc.delta_min + pc.delta_layer, pc.delta_max - pc.delta_layer)
