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

Mapped values are checked against the destination on the way (a mapped Int64 that does
not fit an Int8 input, or a value that is no item of the destination's enumeration, stops
the run with a message naming the connection).
"""

from __future__ import annotations

import numpy as np

from ..errors import SystemFileError
from .ssp_model import SSP_TYPES, LinearTransformation
from .variables import check_value

__all__ = ["connection_map", "affine"]


def connection_map(c, src, dst, label: str, units, start_unit=None, end_unit=None
                   ) -> tuple[float, float, object, str]:
    """``(factor, offset, convert, note)`` of the connection ``c``
    (:class:`~building_sway.cosim.ssp.ConnectionSpec`) from ``src`` to ``dst``
    (:class:`~building_sway.cosim.variables.Variable`); ``convert(value) -> value`` is None
    when the value passes unchanged. ``start_unit`` / ``end_unit``: the connectors'
    declared units (default: the variables'). Raises ``SystemFileError`` naming the
    connection when the types do not fit."""
    sk, dk = src.info.kind, dst.info.kind
    tr = c.transformation
    linear = tr is None or isinstance(tr, LinearTransformation)
    kind = type(tr).__name__ if tr is not None else ""
    if sk == "float" or dk == "float":
        if sk != dk:
            raise SystemFileError(f"{label}: type mismatch, {c.start} is {src.type} but "
                                  f"{c.end} is {dst.type} (SSP converts floating-point values "
                                  "to floating-point values only)")
        if not linear:
            raise SystemFileError(f"{label}: ssc:{kind} does not apply to {src.type} values")
        su, du = start_unit or src.unit, end_unit or dst.unit
        f, o = c.linear_map(su, du, units)
        if src.value_type != dst.value_type and tr is None and (f, o) == (1.0, 0.0):
            raise SystemFileError(f"{label}: type mismatch, {c.start} is {src.type} but "
                                  f"{c.end} is {dst.type}; an ssc:LinearTransformation on the "
                                  "connection makes the conversion explicit")
        note = f"unit {su} -> {du}" if su and du and su != du and \
            not c.suppress_unit_conversion else ""
        if (f, o) == (1.0, 0.0):
            return 1.0, 0.0, None, note
        return f, o, (lambda x, f=f, o=o: affine(x, f, o)), note
    if tr is not None and linear:
        raise SystemFileError(f"{label}: ssc:LinearTransformation applies to floating-point "
                              f"values, not to {src.type} -> {dst.type}")
    if tr is None:
        same = src.value_type == dst.value_type
        if same and sk == "enum" and src.items != dst.items:
            same = False
        if not same:
            raise SystemFileError(f"{label}: type mismatch, {c.start} is {src.type}"
                                  f"{_enum(src)} but {c.end} is {dst.type}{_enum(dst)}; "
                                  "connect variables of one type or give the connection an "
                                  "SSP mapping transformation")
        return 1.0, 0.0, None, ""
    # a mapping maps values of one kind, of one of the SSP types it applies to
    kinds = {k for k, ssp in SSP_TYPES.items() if ssp in tr.types}
    if sk != dk or sk not in kinds:
        raise SystemFileError(f"{label}: ssc:{kind} does not map {src.type} to {dst.type}")
    if kind == "EnumerationMappingTransformation":
        try:  # item names -> values of the two enumerations
            table = {src.items[a]: dst.items[b] for a, b in tr.entries}
        except KeyError as exc:
            raise SystemFileError(f"{label}: ssc:{kind} names item {exc.args[0]!r}, which "
                                  f"enumeration {src.declared_type!r} or "
                                  f"{dst.declared_type!r} does not have") from None
    else:
        table = dict(tr.entries)
    if sk == "enum":  # unmapped values pass unchanged (SSP): only if the target has them
        unmapped = set(src.items.values()) - set(table)
        missing = sorted(unmapped - set(dst.items.values()))
        if missing and dst.items:
            raise SystemFileError(f"{label}: enumeration values {missing} of {c.start} are "
                                  f"not mapped by the ssc:{kind} and {c.end} has no such items")

    what = f"{label}: the value mapped to {c.end}"

    def convert(x, table=table):  # checked against the destination type (its range, items)
        mapped = tuple(table.get(v, v) for v in x) if isinstance(x, tuple) else table.get(x, x)
        return check_value(dst, mapped, what)

    return 1.0, 0.0, convert, f"ssc:{kind}"


def _enum(v) -> str:
    return f" ({v.declared_type})" if v.info.kind == "enum" and v.declared_type else ""


def affine(x, f: float, o: float):
    """``f * x + o`` of a float, a tuple of floats (an array variable) or an array."""
    if isinstance(x, tuple):
        return tuple(float(v) * f + o for v in x)
    return float(x) * f + o if not isinstance(x, np.ndarray) else x * f + o
