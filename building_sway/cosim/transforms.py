"""What a connection does to a value: type checks, SSP transformations, unit conversion.

A connection passes its source value unchanged when both ends hold the same value type
(:attr:`~building_sway.cosim.variables.Variable.value_type`; FMI 2.0 Real and FMI 3.0
Float64 are the same, so are Integer and Int32) and the same unit. Otherwise it needs an
explicit SSP conversion (SSP 1.0, ``ssd:Connection``):

* ``ssc:LinearTransformation`` (factor, offset) between floating-point ends of any width;
* ``ssc:BooleanMappingTransformation``, ``ssc:IntegerMappingTransformation``,
  ``ssc:EnumerationMappingTransformation``: maps of source to target values (booleans,
  integers of any width, enumeration item names); a source value the map does not list
  passes unchanged where the types agree and is an error otherwise;
* a unit conversion between the connectors' (or FMU variables') units of the same
  dimension, unless the connection sets ``suppressUnitConversion``; it is applied after the
  linear transformation (SSP 1.0: the transformation maps the source value, in the source
  unit, to the destination's value, then units are converted).

Integers and enumerations are range-checked on the way (a mapped Int64 that does not fit
an Int8 input is an error at run time, naming the connection).
"""

from __future__ import annotations

import numpy as np

from ..errors import FMUError, SystemFileError

__all__ = ["connection_map"]


def _linear(c) -> tuple[float, float] | None:
    tr = getattr(c, "transformation", None)
    if tr is not None and type(tr).__name__.startswith("Linear"):
        return float(tr.factor), float(tr.offset)
    f, o = float(getattr(c, "factor", 1.0)), float(getattr(c, "offset", 0.0))
    return (f, o) if (f, o) != (1.0, 0.0) or tr is not None else None


def _mapping(c):
    tr = getattr(c, "transformation", None)
    if tr is None or type(tr).__name__.startswith("Linear"):
        return None, None
    return type(tr).__name__, dict(getattr(tr, "mapping", None) or getattr(tr, "map", {}))


def _unit_map(src, dst, c, label, units) -> tuple[float, float] | None:
    if getattr(c, "suppress_unit_conversion", False):
        return None
    su, du = getattr(c, "start_unit", None) or src.unit, getattr(c, "end_unit", None) or dst.unit
    if not su or not du or su == du:
        return None
    try:
        from .units import conversion
    except ImportError:  # pragma: no cover - the units module comes with SSP units
        return None
    return conversion(su, du, units, what=label)


def connection_map(c, src, dst, label: str, units) -> tuple[float, float, object, str]:
    """``(factor, offset, convert, note)`` of the connection ``c`` from ``src`` to ``dst``
    (:class:`~building_sway.cosim.variables.Variable`); ``convert(value) -> value`` is None
    when the value passes unchanged. Raises ``SystemFileError`` naming the connection when
    the types do not fit."""
    sk, dk = src.info.kind, dst.info.kind
    lin = _linear(c)
    kind, mapping = _mapping(c)
    unit = _unit_map(src, dst, c, label, units) if sk == dk == "float" else None
    if sk == "float" or dk == "float":
        if sk != dk:
            raise SystemFileError(f"{label}: type mismatch, {c.start} is {src.type} but "
                                  f"{c.end} is {dst.type} (SSP converts floating-point values "
                                  "to floating-point values only)")
        if mapping is not None:
            raise SystemFileError(f"{label}: ssc:{kind} does not apply to {src.type} values")
        if src.value_type != dst.value_type and lin is None and unit is None:
            raise SystemFileError(f"{label}: type mismatch, {c.start} is {src.type} but "
                                  f"{c.end} is {dst.type}; an ssc:LinearTransformation on the "
                                  "connection makes the conversion explicit")
        f, o = lin or (1.0, 0.0)
        if unit is not None:  # x [src unit] -> f x + o [src unit] -> (..) * uf + uo [dst]
            f, o = f * unit[0], o * unit[0] + unit[1]
        note = ""
        if unit is not None:
            note = f"unit {src.unit} -> {dst.unit}"
        if (f, o) == (1.0, 0.0):
            return 1.0, 0.0, None, note
        return f, o, (lambda x, f=f, o=o: _affine(x, f, o)), note
    if lin is not None:
        raise SystemFileError(f"{label}: ssc:LinearTransformation applies to floating-point "
                              f"values, not to {src.type} -> {dst.type}")
    if mapping is None:
        same = src.value_type == dst.value_type
        if same and sk == "enum" and src.items != dst.items:
            same = False
        if not same:
            raise SystemFileError(f"{label}: type mismatch, {c.start} is {src.type}"
                                  f"{_enum(src)} but {c.end} is {dst.type}{_enum(dst)}; "
                                  "connect variables of one type or give the connection an "
                                  "SSP mapping transformation")
        return 1.0, 0.0, None, ""
    wanted = {"BooleanMappingTransformation": ("bool", "bool"),
              "IntegerMappingTransformation": ("int", "int"),
              "EnumerationMappingTransformation": ("enum", "enum")}.get(kind)
    if wanted is None or (sk, dk) != wanted:
        raise SystemFileError(f"{label}: ssc:{kind} does not map {src.type} to {dst.type}")
    if sk == "enum":
        try:
            table = {src.items[a]: dst.items[b] for a, b in mapping.items()}
        except KeyError as exc:
            raise SystemFileError(f"{label}: ssc:{kind} names item {exc.args[0]!r}, which "
                                  f"enumeration {src.declared_type!r} or "
                                  f"{dst.declared_type!r} does not have") from None
    else:
        table = {(bool(a) if sk == "bool" else int(a)): (bool(b) if sk == "bool" else int(b))
                 for a, b in mapping.items()}
    same = src.value_type == dst.value_type

    def convert(x, table=table):
        if x in table:
            return table[x]
        if same:
            return x
        raise FMUError(f"{label}: value {x!r} is not in the ssc:{kind} of the connection")

    return 1.0, 0.0, convert, f"ssc:{kind}"


def _enum(v) -> str:
    return f" ({v.declared_type})" if v.info.kind == "enum" and v.declared_type else ""


def _affine(x, f: float, o: float):
    if isinstance(x, tuple):
        return tuple(float(v) * f + o for v in x)
    return float(x) * f + o if not isinstance(x, np.ndarray) else x * f + o
