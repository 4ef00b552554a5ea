"""Strict JSON output: ``null`` for an undefined figure, never ``NaN`` or ``Infinity``.

Python's ``json.dumps`` writes ``NaN``/``Infinity`` by default, which are not JSON (a
strict parser such as ``jq`` or JavaScript's ``JSON.parse`` rejects them). Every JSON file
and line safl writes goes through :func:`dumps`.
"""

from __future__ import annotations

import json
import math

import numpy as np


def json_safe(value):
    """``value`` with every non-finite float replaced by ``None`` and numpy scalars/arrays
    converted to Python numbers/lists (recursively through dicts, lists and tuples)."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    return value


def dumps(value, **kwargs) -> str:
    """``json.dumps(json_safe(value), allow_nan=False, **kwargs)``."""
    return json.dumps(json_safe(value), allow_nan=False, **kwargs)
