"""Checks of inputs, one rule for all: the project's only validators.

Every check returns the value in its canonical type or raises
:class:`~building_sway.errors.ParameterError` (a ``ValueError``) through
:func:`range_error`, whose message names the input, its value, its unit and the valid range.

The rule, the same everywhere:

* numbers are ``int``, ``float`` and numpy's integer and floating scalars (``np.int64(3)``,
  ``np.float64(0.5)``); ``bool`` (also ``np.bool_``) is refused where a number is wanted,
  and so is a string: text is converted only by the ``parse_*`` functions, which the CLI
  uses for what it reads;
* an integer input must be an integer type (``3.0`` is refused);
* a real input must be finite unless the range says otherwise.
"""

from __future__ import annotations

import math
import numbers
from typing import Any, Iterable

import numpy as np

from .errors import ParameterError

__all__ = ["range_error", "is_real", "is_integer", "real", "positive", "non_negative",
           "integer", "positive_int", "choice", "parse_real", "parse_int", "output_grid",
           "resolve_times", "positive_array", "increasing_times", "interval"]


def range_error(name: str, value: Any, unit: str, valid: str, why: str = "") -> ParameterError:
    """The project's one format for an out-of-range input."""
    unit_txt = f" {unit}" if unit and unit != "-" else ""
    extra = f" ({why})" if why else ""
    return ParameterError(f"{name} = {value!r}{unit_txt} is invalid{extra}; valid range: {valid}")


def is_integer(value) -> bool:
    """An integer type (int, numpy integer), not a bool."""
    return isinstance(value, (numbers.Integral, np.integer)) and not isinstance(
        value, (bool, np.bool_))


def is_real(value) -> bool:
    """A real number type (int, float, numpy integer or floating), not a bool or a string."""
    return isinstance(value, (numbers.Real, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_))


def interval(lo, hi, lo_closed: bool, hi_closed: bool) -> str:
    """The interval's text, e.g. ``[1, inf)`` or ``(0, 0.5]`` (integers as written, reals
    with ``%g``; None for an open end)."""
    def text(x):
        return str(x) if isinstance(x, (int, np.integer)) else f"{x:g}"

    left = "(-inf" if lo is None else ("[" if lo_closed else "(") + text(lo)
    right = "inf)" if hi is None else text(hi) + ("]" if hi_closed else ")")
    return f"{left}, {right}"


def real(name: str, value, unit: str = "-", *, lo: float | None = None,
         hi: float | None = None, lo_closed: bool = False, hi_closed: bool = False,
         valid: str | None = None, why: str = "") -> float:
    """``value`` as a finite float in the interval, else the range error.

    ``valid`` replaces the interval in the message; ``why`` explains a value out of range.
    """
    text = valid or interval(lo, hi, lo_closed, hi_closed)
    if not is_real(value):
        raise range_error(name, value, unit, text, "not a number")
    x = float(value)
    if not math.isfinite(x):
        raise range_error(name, value, unit, text, "not finite")
    if (lo is not None and (x < lo if lo_closed else x <= lo)) or \
            (hi is not None and (x > hi if hi_closed else x >= hi)):
        raise range_error(name, x, unit, text, why)
    return x


def positive(name: str, value, unit: str = "-", *, why: str = "") -> float:
    """A finite float > 0."""
    return real(name, value, unit, lo=0.0, why=why)


def non_negative(name: str, value, unit: str = "-") -> float:
    """A finite float >= 0."""
    return real(name, value, unit, lo=0.0, lo_closed=True)


def integer(name: str, value, *, lo: int | None = None, hi: int | None = None,
            unit: str = "-") -> int:
    """An ``int`` in [lo, hi] (bounds included; None for no bound)."""
    text = "an integer in " + interval(lo, hi, lo is not None, hi is not None)
    if not is_integer(value):
        raise range_error(name, value, unit, text, "not an integer")
    v = int(value)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise range_error(name, value, unit, text)
    return v


def positive_int(name: str, value) -> int:
    """An ``int`` >= 1."""
    return integer(name, value, lo=1)


def choice(name: str, value, choices: Iterable, unit: str = "-"):
    """``value`` if it is one of ``choices``."""
    choices = tuple(choices)
    try:
        ok = value in choices
    except TypeError:  # an unhashable or incomparable value
        ok = False
    if ok:  # a boolean matches a boolean only (1 is not True, nor True 1)
        if isinstance(value, np.bool_):
            value = bool(value)
        flag = isinstance(value, bool)
        ok = any(c == value and isinstance(c, bool) == flag for c in choices)
    if not ok:
        raise range_error(name, value, unit, "one of " + ", ".join(map(repr, choices)))
    return value


def parse_real(name: str, text, unit: str = "-", **bounds) -> float:
    """A real read from text (a command-line value), then checked as :func:`real`."""
    if is_real(text):
        return real(name, text, unit, **bounds)
    try:
        value = float(str(text).strip())
    except ValueError:
        raise range_error(name, text, unit, bounds.get("valid") or interval(
            bounds.get("lo"), bounds.get("hi"), bounds.get("lo_closed", False),
            bounds.get("hi_closed", False)), "not a number") from None
    return real(name, value, unit, **bounds)


def parse_int(name: str, text, *, lo: int | None = None, hi: int | None = None) -> int:
    """An integer read from text, then checked as :func:`integer`."""
    if is_integer(text):
        return integer(name, text, lo=lo, hi=hi)
    try:
        value = int(str(text).strip())
    except ValueError:
        raise range_error(name, text, "-", "an integer in " + interval(
            lo, hi, lo is not None, hi is not None), "not an integer") from None
    return integer(name, value, lo=lo, hi=hi)


def positive_array(name: str, values, shape: tuple[int, ...], unit: str = "-") -> np.ndarray:
    """A float array of ``shape`` with finite entries > 0."""
    a = np.asarray(values, dtype=float) if not isinstance(values, str) else None
    if a is None or a.shape != shape or not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise range_error(name, values, unit,
                          f"{math.prod(shape)} finite values > 0 (shape {shape})")
    return a


def increasing_times(name: str, values, *, min_size: int = 1, start: float | None = None,
                     lo: float | None = None) -> np.ndarray:
    """A 1-d float array of at least ``min_size`` finite, strictly increasing times [s]
    (whose first is ``start``, or ``>= lo``, when that is given); the range error says
    which entry breaks the rule."""
    at = (f" starting at {start:g}" if start is not None
          else f" >= {lo:g}" if lo is not None else "")
    valid = f"at least {min_size} finite, strictly increasing times{at} (1-d)"
    a = np.asarray(values, dtype=float) if not isinstance(values, str) else np.empty((0, 0))
    if a.ndim != 1 or a.size < min_size:
        raise range_error(name, values, "s", valid)
    if not np.all(np.isfinite(a)):
        raise range_error(name, values, "s", valid, "not finite")
    steps = np.diff(a)
    if np.any(steps <= 0.0):
        k = int(np.argmax(steps <= 0.0))
        raise range_error(name, values, "s", valid, f"{name}[{k + 1}] = {float(a[k + 1])!r} "
                          f"<= {name}[{k}] = {float(a[k])!r}")
    if (start is not None and a[0] != start) or (lo is not None and a[0] < lo):
        raise range_error(name, values, "s", valid, f"{name}[0] = {float(a[0])!r}")
    return a


def output_grid(t_end: float, dt_output: float) -> np.ndarray:
    """Output times 0, dt, 2 dt, ... up to ``t_end`` [s] (from an integer counter, no
    drift; ``t_end`` is appended when it is not on the grid)."""
    t_end = positive("t_end", t_end, "s")
    dt_output = real("dt_output", dt_output, "s", lo=0.0, hi=t_end, hi_closed=True,
                     valid=f"(0, t_end = {t_end:g}]")
    n = int(math.floor(t_end / dt_output + 1e-9))
    times = np.arange(n + 1) * dt_output
    if t_end - times[-1] > 1e-9 * t_end:
        times = np.append(times, t_end)
    return times


def resolve_times(times, t_end: float, dt_output: float) -> np.ndarray:
    """``times`` checked (increasing, starting at 0), or the grid of ``t_end``,
    ``dt_output``."""
    if times is None:
        return output_grid(t_end, dt_output)
    return increasing_times("times", times, min_size=2, start=0.0)
