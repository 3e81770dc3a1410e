"""Units of SSP 1.0 (``ssc:Unit`` / ``ssc:BaseUnit``) and the conversions between them.

A unit is an SI base unit with exponents and a factor and an offset, as in FMI 2.0
section 2.2.2 and SSP 1.0 (``ssc:BaseUnit``): a value ``x`` in the unit is
``factor * x + offset`` in the SI base units ``kg^a m^b s^c A^d K^e mol^f cd^g rad^h``.
Two units convert into each other when their exponents agree;
:func:`conversion` gives the ``(factor, offset)`` of ``y = factor * x + offset``.

Names are looked up in the unit table of the system file first (``ssd:Units``, the
``units`` argument), then among the common names below, so that a file that uses ``m``,
``km/h`` or ``degC`` without defining them still converts:

* atoms: ``1`` and ``%``; ``m``, ``g``, ``s``, ``A``, ``K``, ``mol``, ``cd``, ``rad``;
  ``min``, ``h``, ``d`` (day), ``t`` (tonne), ``L``; ``N``, ``Pa``, ``bar``, ``J``, ``W``,
  ``V``, ``Hz``, ``deg``, ``rev``, ``rpm``; ``degC``, ``degF`` (with an offset); ``inch``,
  ``ft``, ``mile``, ``lbf``;
* SI prefixes ``G M k h d c m u µ n`` on ``m g s A N Pa J W V Hz L bar mol`` (``km``,
  ``mm``, ``kN``, ``MPa``, ``ms``, ``mbar``, ...; an atom of the same spelling wins:
  ``min`` is the minute, ``cd`` the candela, ``h`` the hour);
* products and quotients of those with integer powers, in the FMI spelling: ``m/s``,
  ``m/s2``, ``km/h``, ``N.m``, ``kg.m2``, ``m/s^2``, ``1/s``, ``rad/s`` (``.`` or ``*``
  multiplies, each ``/`` divides by the factor after it). An offset unit inside a product
  counts as a difference (``degC/s`` = ``K/s``).

``rad`` is a dimension of its own, as in FMI: ``Hz`` (1/s) does not convert to
``rad/s``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Mapping

from ..errors import SystemFileError

__all__ = ["BaseUnit", "EXPONENTS", "base_unit", "conversion", "dimension_text",
           "COMMON_ATOMS"]

#: Exponent attributes of ``ssc:BaseUnit``, in the order of the SSP schema.
EXPONENTS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


@dataclass(frozen=True)
class BaseUnit:
    """``ssc:BaseUnit``: SI exponents, ``factor`` and ``offset`` (value in SI base units
    = ``factor * value + offset``)."""

    kg: int = 0
    m: int = 0
    s: int = 0
    A: int = 0
    K: int = 0
    mol: int = 0
    cd: int = 0
    rad: int = 0
    factor: float = 1.0
    offset: float = 0.0

    @property
    def dimension(self) -> tuple[int, ...]:
        """The exponents, in the order of :data:`EXPONENTS`."""
        return tuple(getattr(self, e) for e in EXPONENTS)

    def times(self, other: "BaseUnit", power: int = 1) -> "BaseUnit":
        """The product ``self * other**power`` (offsets dropped: a difference)."""
        exps = {e: getattr(self, e) + power * getattr(other, e) for e in EXPONENTS}
        return BaseUnit(**exps, factor=self.factor * other.factor ** power)


def dimension_text(unit: BaseUnit) -> str:
    """The exponents as text, e.g. ``"m s-1"`` (``"1"`` when dimensionless)."""
    parts = [e if x == 1 else f"{e}{x}" for e, x in zip(EXPONENTS, unit.dimension) if x]
    return " ".join(parts) or "1"


def _u(factor: float = 1.0, offset: float = 0.0, **exps) -> BaseUnit:
    return BaseUnit(**exps, factor=factor, offset=offset)


#: The atoms of the fallback table (see the module docstring).
COMMON_ATOMS: dict[str, BaseUnit] = {
    "1": _u(), "%": _u(0.01),
    "m": _u(m=1), "g": _u(1e-3, kg=1), "s": _u(s=1), "A": _u(A=1), "K": _u(K=1),
    "mol": _u(mol=1), "cd": _u(cd=1), "rad": _u(rad=1),
    "min": _u(60.0, s=1), "h": _u(3600.0, s=1), "d": _u(86400.0, s=1),
    "t": _u(1e3, kg=1), "L": _u(1e-3, m=3),
    "N": _u(kg=1, m=1, s=-2), "Pa": _u(kg=1, m=-1, s=-2), "bar": _u(1e5, kg=1, m=-1, s=-2),
    "J": _u(kg=1, m=2, s=-2), "W": _u(kg=1, m=2, s=-3), "V": _u(kg=1, m=2, s=-3, A=-1),
    "Hz": _u(s=-1), "deg": _u(math.pi / 180.0, rad=1), "rev": _u(2.0 * math.pi, rad=1),
    "rpm": _u(2.0 * math.pi / 60.0, rad=1, s=-1),
    "degC": _u(1.0, 273.15, K=1), "degF": _u(5.0 / 9.0, 273.15 - 32.0 * 5.0 / 9.0, K=1),
    "inch": _u(0.0254, m=1), "ft": _u(0.3048, m=1), "mile": _u(1609.344, m=1),
    "lbf": _u(4.4482216152605, kg=1, m=1, s=-2),
}
_PREFIXES = {"G": 1e9, "M": 1e6, "k": 1e3, "h": 1e2, "d": 1e-1, "c": 1e-2, "m": 1e-3,
             "u": 1e-6, "µ": 1e-6, "n": 1e-9}
_PREFIXABLE = ("m", "g", "s", "A", "N", "Pa", "J", "W", "V", "Hz", "L", "bar", "mol")
_FACTOR = re.compile(r"^(?P<sym>[^\d^\-]+?)\^?(?P<exp>-?\d+)?$")


def _atom(symbol: str) -> BaseUnit | None:
    if symbol in COMMON_ATOMS:
        return COMMON_ATOMS[symbol]
    if len(symbol) > 1 and symbol[0] in _PREFIXES and symbol[1:] in _PREFIXABLE:
        base = COMMON_ATOMS[symbol[1:]]
        return BaseUnit(**{e: getattr(base, e) for e in EXPONENTS},
                        factor=_PREFIXES[symbol[0]] * base.factor)
    return None


def _common(name: str) -> BaseUnit | None:
    """A unit of the fallback table, or None."""
    whole = _atom(name)
    if whole is not None:
        return whole
    out, n_factors = BaseUnit(), 0
    for i, part in enumerate(name.split("/")):
        for factor in re.split(r"[.*]", part):
            if factor.strip() == "1" and i == 0:
                n_factors += 1
                continue
            match = _FACTOR.match(factor.strip())
            if match is None:
                return None
            atom = _atom(match["sym"])
            if atom is None:
                return None
            power = int(match["exp"] or 1)
            out = out.times(atom, power if i == 0 else -power)
            n_factors += 1
    return out if n_factors else None


def base_unit(name: str, units: Mapping[str, BaseUnit] | None = None) -> BaseUnit | None:
    """The :class:`BaseUnit` of ``name``: from ``units`` (the system's ``ssd:Units``),
    else from the common names of the module docstring; None when unknown."""
    if units and name in units:
        return units[name]
    return _common(name)


def conversion(source: str | None, dest: str | None,
               units: Mapping[str, BaseUnit] | None = None, *, what: str = "a value"
               ) -> tuple[float, float]:
    """``(factor, offset)`` converting a value in ``source`` to ``dest``: ``y = factor * x
    + offset``.

    No unit on either side (None or ``""``), or the same name, is no conversion
    ``(1.0, 0.0)``.

    Parameters
    ----------
    source, dest : str or None
        Unit names.
    units : mapping, optional
        The system's unit table (name -> :class:`BaseUnit`), looked up before the common
        names.
    what : str
        What is converted, for the message (e.g. ``"connection a.y -> b.u"``).

    Raises
    ------
    SystemFileError
        A unit is unknown, or the two have different dimensions; the message names
        ``what`` and both units.
    """
    if not source or not dest or source == dest:
        return 1.0, 0.0
    found = []
    for name in (source, dest):
        unit = base_unit(name, units)
        if unit is None:
            raise SystemFileError(f"{what}: unit {name!r} is not defined in the system's "
                                  "ssd:Units and is not a common SI unit name, so "
                                  f"{source!r} cannot be converted to {dest!r}")
        found.append(unit)
    src, dst = found
    if src.dimension != dst.dimension:
        raise SystemFileError(f"{what}: unit {source!r} ({dimension_text(src)}) cannot be "
                              f"converted to {dest!r} ({dimension_text(dst)}): the "
                              "dimensions differ")
    return src.factor / dst.factor, (src.offset - dst.offset) / dst.factor
