"""Field checks: the one set of input checks of safl, with one error type.

Every check raises :class:`ConfigError` (a ``ValueError``) whose one-line message names the
field and its valid range; the scenario's validation (``safl.models.scenarios.validation``),
the configs of the systems and the command line all use these. Imports nothing of safl.
"""

import math
import typing

#: largest accepted seed (numpy's and Drake's generators take 32-bit seeds)
MAX_SEED = 2**32 - 1


class ConfigError(ValueError):
    """A bad input: one line naming the field and its valid range."""


def _fail(field: str, message: str) -> typing.NoReturn:
    raise ConfigError(f"{field}: {message}")


def _fmt(v) -> str:
    if isinstance(v, str):
        return repr(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return f"{v!r}" if not isinstance(v, float) else f"{v:g}"


def _num(field: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        try:
            return float(value)
        except (TypeError, ValueError):
            _fail(field, f"expected a number, got {_fmt(value)}")
    return float(value)


def check_real(
    field: str,
    value,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    unit: str = "",
    note: str = "",
) -> float:
    """A finite number in the interval ``lo .. hi`` (open or closed ends); returns it."""
    v = _num(field, value)
    lo_s = "-inf" if lo is None else f"{lo:g}"
    hi_s = "inf" if hi is None else f"{hi:g}"
    interval = f"{'(' if lo_open or lo is None else '['}{lo_s}, {hi_s}{')' if hi_open or hi is None else ']'}"
    u = f" {unit}" if unit else ""
    ok = math.isfinite(v)
    if ok and lo is not None:
        ok = v > lo if lo_open else v >= lo
    if ok and hi is not None:
        ok = v < hi if hi_open else v <= hi
    if not ok:
        _fail(field, f"must be a finite number in {interval}{u}{' (' + note + ')' if note else ''}, got {_fmt(value)}")
    return v


def check_int(field: str, value, lo: int, hi: int, note: str = "") -> int:
    """An integer in ``[lo, hi]``; returns it."""
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        _fail(field, f"expected an integer in [{lo}, {hi}]{' (' + note + ')' if note else ''}, got {_fmt(value)}")
    return int(value)


def check_choice(field: str, value, choices) -> str:
    """Returns ``value`` if it is one of ``choices``; else raises :class:`ConfigError` naming ``field`` and the
    choices."""
    if not isinstance(value, str) or value not in choices:
        _fail(field, f"expected one of {', '.join(map(str, choices))}, got {_fmt(value)}")
    return value


def check_vector(
    field: str,
    value,
    size: int | tuple,
    lo=None,
    hi=None,
    *,
    lo_open=False,
    hi_open=False,
    unit: str = "",
    note: str = "",
) -> list[float]:
    """A list of ``size`` (or one of the sizes in a tuple) finite numbers in the interval."""
    sizes = size if isinstance(size, tuple) else (size,)
    if not isinstance(value, (list, tuple)):
        _fail(field, f"expected a list of {' or '.join(map(str, sizes))} numbers, got {_fmt(value)}")
    if len(value) not in sizes:
        what = note or "entries"
        _fail(field, f"expected {' or '.join(map(str, sizes))} {what}, got {len(value)}: {_fmt(list(value))}")
    out = []
    for i, v in enumerate(value):
        out.append(check_real(f"{field}[{i}]", v, lo, hi, lo_open=lo_open, hi_open=hi_open, unit=unit))
    return out


def _check_bool(field: str, value) -> None:
    if not isinstance(value, bool):
        _fail(field, f"expected true or false, got {_fmt(value)}")


def _interval(field: str, value, lo: float, hi: float, unit: str = "") -> None:
    v = check_vector(field, value, 2, note="entries [low, high]")
    if not v[0] <= v[1]:
        _fail(field, f"expected [low, high] with low <= high, got {_fmt(list(value))}")
    if v[0] < lo or v[1] > hi:
        _fail(field, f"must lie inside the projection's inner set [{lo:g}, {hi:g}]{unit}, got {_fmt(list(value))}")
