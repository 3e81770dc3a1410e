"""FMU variables of every FMI 2.0 and 3.0 type: what they hold, how they are read, compared,
converted from text and recorded.

A :class:`Variable` is read once from fmpy's model description (:func:`read_variables`).
Its ``type`` is the FMI type name of its version (FMI 2.0: Real, Integer, Boolean, String,
Enumeration; FMI 3.0: Float32, Float64, Int8 .. UInt64, Boolean, String, Binary,
Enumeration, Clock). Two variables hold the same kind of value when their :attr:`Variable.value_type`
agree: FMI 2.0 Real is FMI 3.0 Float64 and Integer is Int32, so a mixed FMI 2/3 system
connects them directly; anything else needs an explicit SSP transformation.

Arrays (FMI 3.0 dimensions, e.g. the StateSpace FMU) have a :attr:`Variable.shape`; their
values are flat, row-major, in every get and set call, and a recorded array becomes one
column per element, ``name[i]`` or ``name[i,j]``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..archives import check_archive_file
from ..errors import ParameterError, SystemFileError

__all__ = ["Variable", "TYPES", "TypeInfo", "type_info", "read_model_description",
           "read_variables", "parse_value", "check_value", "element_names", "FLOAT64"]


@dataclass(frozen=True)
class TypeInfo:
    """How values of one FMI type are held.

    Attributes
    ----------
    value_type : str
        Version-independent name (``"float64"``, ``"int32"``, ``"bool"``, ``"str"``, ...):
        variables connect directly when it is equal.
    kind : str
        ``"float"``, ``"int"``, ``"bool"``, ``"str"``, ``"bytes"``, ``"enum"``, ``"clock"``.
    dtype : str
        numpy dtype of a recorded column.
    accessor : str
        fmpy's getter/setter suffix (``getFloat64``/``setFloat64``, ``getInteger`` ...).
    bits : int
        Width of integer types (0 otherwise).
    signed : bool
    """

    value_type: str
    kind: str
    dtype: str
    accessor: str
    bits: int = 0
    signed: bool = True


#: FMI type name -> :class:`TypeInfo`, for both versions (the FMI 2.0 names first).
TYPES: dict[str, TypeInfo] = {
    "Real": TypeInfo("float64", "float", "f8", "Real"),
    "Integer": TypeInfo("int32", "int", "i4", "Integer", 32),
    "Boolean": TypeInfo("bool", "bool", "?", "Boolean"),
    "String": TypeInfo("str", "str", "O", "String"),
    "Float64": TypeInfo("float64", "float", "f8", "Float64"),
    "Float32": TypeInfo("float32", "float", "f4", "Float32"),
    "Int8": TypeInfo("int8", "int", "i1", "Int8", 8),
    "UInt8": TypeInfo("uint8", "int", "u1", "UInt8", 8, False),
    "Int16": TypeInfo("int16", "int", "i2", "Int16", 16),
    "UInt16": TypeInfo("uint16", "int", "u2", "UInt16", 16, False),
    "Int32": TypeInfo("int32", "int", "i4", "Int32", 32),
    "UInt32": TypeInfo("uint32", "int", "u4", "UInt32", 32, False),
    "Int64": TypeInfo("int64", "int", "i8", "Int64", 64),
    "UInt64": TypeInfo("uint64", "int", "u8", "UInt64", 64, False),
    "Binary": TypeInfo("bytes", "bytes", "O", "Binary"),
    "Clock": TypeInfo("clock", "clock", "?", "Clock"),
    # Enumerations are read and set through Int64 (FMI 3.0) or Integer (FMI 2.0: see
    # type_info, which picks the accessor by version)
    "Enumeration": TypeInfo("enum", "enum", "i8", "Int64", 64),
}
_ENUM_FMI2 = TypeInfo("enum", "enum", "i4", "Integer", 32)


def type_info(type_name: str, fmi_version: int) -> TypeInfo:
    """The :class:`TypeInfo` of an FMI type name (enumerations: by version)."""
    if type_name == "Enumeration" and fmi_version == 2:
        return _ENUM_FMI2
    return TYPES[type_name]


FLOAT64 = "float64"


@dataclass(frozen=True)
class Variable:
    """An FMU variable (fmpy's ``ModelVariable``, in the form the master uses).

    Attributes
    ----------
    name : str
    type : str
        FMI type name (see :data:`TYPES`).
    causality, variability : str
    vr : int
        Value reference.
    start : Any
        Start value in Python form (float, int, bool, str, bytes; a tuple for an array;
        an enumeration's value as int) or None.
    unit : str or None
    shape : tuple of int
        ``()`` for a scalar.
    fmi_version : int
        2 or 3.
    declared_type : str or None
        Name of the type definition (an enumeration's type).
    items : dict
        Enumeration item name -> value (empty otherwise).
    dependencies : tuple of str or None
        For an output: the inputs its value depends on directly (FMI ``dependencies`` of
        ModelStructure/Outputs); None when the model description gives none, which FMI
        reads as "depends on every input".
    derivative_of : str or None
        The variable this one is the time derivative of (FMI ``derivative`` attribute).
    description : str
    """

    name: str
    type: str
    causality: str
    variability: str
    vr: int
    start: Any = None
    unit: str | None = None
    shape: tuple[int, ...] = ()
    fmi_version: int = 2
    declared_type: str | None = None
    items: dict = field(default_factory=dict, compare=False, hash=False)
    dependencies: tuple[str, ...] | None = None
    derivative_of: str | None = None
    description: str = ""

    @property
    def info(self) -> TypeInfo:
        """The :class:`TypeInfo` of this variable's type (enumerations: by version)."""
        return type_info(self.type, self.fmi_version)

    @property
    def value_type(self) -> str:
        """Version-independent value type; enumerations add their type name."""
        vt = self.info.value_type
        return f"enum:{self.declared_type}" if vt == "enum" else vt

    @property
    def size(self) -> int:
        """Number of values (1 for a scalar)."""
        return math.prod(self.shape) if self.shape else 1

    @property
    def is_float64(self) -> bool:
        """Whether the master's fast 64-bit float path can carry it."""
        return self.info.value_type == FLOAT64

    def item_name(self, value: int) -> str | None:
        """The enumeration item of ``value`` (None if there is none)."""
        for name, v in self.items.items():
            if v == value:
                return name
        return None


def _start(v, info: TypeInfo, shape) -> Any:
    raw = v.start
    if raw is None:
        return None
    if isinstance(raw, str):
        texts = raw.split() if shape and info.kind not in ("str", "bytes") else [raw]
    else:
        texts = [raw]
    out = []
    for t in texts:
        if info.kind == "float":
            out.append(float(t))
        elif info.kind in ("int", "enum"):
            out.append(int(t))
        elif info.kind in ("bool", "clock"):
            out.append(str(t).strip().lower() in ("true", "1"))
        elif info.kind == "bytes":
            out.append(bytes.fromhex(str(t)) if isinstance(t, str) else bytes(t))
        else:
            out.append(str(t))
    if shape:
        return tuple(out)
    return out[0] if out else None


def read_model_description(path, what: str):
    """fmpy's model description of the FMU at ``path``: a file (its archive checked by
    :func:`~building_sway.archives.check_archive_file` first) or the folder it was
    extracted to; SystemFileError naming ``what`` when it is not a readable FMU."""
    from fmpy import read_model_description as read

    if not os.path.isdir(path):
        check_archive_file(path, f"{what} is not a readable FMU")
    try:
        return read(str(path))
    except Exception as exc:  # noqa: BLE001 - fmpy raises bare Exceptions
        raise SystemFileError(f"{what} is not a readable FMU: {exc}") from None


def read_variables(md) -> dict[str, Variable]:
    """Name -> :class:`Variable` for every variable of fmpy's ``ModelDescription`` (FMI 3.0
    aliases, which fmpy lists as extra variables with the same value reference, are
    skipped)."""
    version = int(md.fmiVersion.split(".")[0])
    deps: dict[str, tuple[str, ...] | None] = {}
    for unknown in getattr(md, "outputs", []) or []:
        d = unknown.dependencies
        deps[unknown.variable.name] = None if d is None else tuple(x.name for x in d)
    out: dict[str, Variable] = {}
    for v in md.modelVariables:
        if getattr(v, "alias", None) is not None:
            continue
        vtype = v.type
        if vtype not in TYPES:
            raise SystemFileError(f"variable {v.name!r} has type {vtype!r}, which this master "
                                  "does not know")
        shape = tuple(int(s) for s in (getattr(v, "shape", None) or ()))
        declared = getattr(v, "declaredType", None)
        items = {}
        if vtype == "Enumeration" and declared is not None:
            items = {i.name: int(i.value) for i in getattr(declared, "items", []) or []}
        info = type_info(vtype, version)
        try:
            start = _start(v, info, shape)
        except (TypeError, ValueError):
            start = None
        der = getattr(v, "derivative", None)
        out[v.name] = Variable(
            name=v.name, type=vtype, causality=v.causality, variability=v.variability,
            vr=int(v.valueReference), start=start, unit=getattr(v, "unit", None) or (
                getattr(declared, "unit", None) if declared is not None else None),
            shape=shape, fmi_version=version,
            declared_type=getattr(declared, "name", None) if declared is not None else None,
            items=items, dependencies=deps.get(v.name, None) if v.causality == "output" else None,
            derivative_of=getattr(der, "name", None) if der is not None else None,
            description=getattr(v, "description", None) or "")
    return out


#: Why a structural parameter cannot be given a value (the master keeps its start value).
STRUCTURAL_NOTE = ("the FMU variable is an FMI 3.0 structural parameter, which can be set "
                   "only in configuration mode; the master does not use configuration mode, "
                   "so it keeps its start value")


def _range_of(info: TypeInfo) -> tuple[int, int]:
    if info.signed:
        return -(1 << (info.bits - 1)), (1 << (info.bits - 1)) - 1
    return 0, (1 << info.bits) - 1


def check_value(var: Variable, value, what: str) -> Any:
    """``value`` in the canonical Python form of ``var`` (checked: integer ranges, finite
    floats, booleans, enumeration items given by value or by name, bytes); an array
    variable takes a sequence of ``var.size`` values. ``ParameterError`` naming ``what``
    otherwise."""
    info = var.info
    if var.shape:
        values = list(np.asarray(value, dtype=object).reshape(-1)) if not isinstance(
            value, (str, bytes)) else [value]
        if len(values) != var.size:
            raise ParameterError(f"{what} = {value!r} is invalid; valid range: "
                                 f"{var.size} values (shape {var.shape}) of type {var.type}")
        scalar = Variable(var.name, var.type, var.causality, var.variability, var.vr,
                          fmi_version=var.fmi_version, declared_type=var.declared_type,
                          items=var.items)
        return tuple(check_value(scalar, v, what) for v in values)

    def bad(valid: str, why: str = ""):
        extra = f" ({why})" if why else ""
        return ParameterError(f"{what} = {value!r} is invalid{extra}; valid range: {valid}")

    if info.kind == "float":
        if isinstance(value, (bool, np.bool_)) or not isinstance(
                value, (int, float, np.integer, np.floating)):
            raise bad(f"a {var.type} number", "not a number")
        if not math.isfinite(float(value)):
            raise bad(f"a finite {var.type} number", "not finite")
        return float(value)
    if info.kind == "int":
        lo, hi = _range_of(info)
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
            raise bad(f"a {var.type} integer in [{lo}, {hi}]", "not an integer")
        if not lo <= int(value) <= hi:
            raise bad(f"a {var.type} integer in [{lo}, {hi}]")
        return int(value)
    if info.kind in ("bool", "clock"):
        if isinstance(value, (bool, np.bool_)) or (isinstance(value, (int, np.integer))
                                                   and value in (0, 1)):
            return bool(value)
        raise bad("true or false")
    if info.kind == "enum":
        names = ", ".join(f"{n!r} ({v})" for n, v in var.items.items())
        if isinstance(value, str):
            if value in var.items:
                return var.items[value]
            raise bad(f"an item of enumeration {var.declared_type!r}: {names}",
                      "no such item")
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
            raise bad(f"an item of enumeration {var.declared_type!r}: {names}")
        if var.items and int(value) not in var.items.values():
            raise bad(f"an item of enumeration {var.declared_type!r}: {names}",
                      "no such item")
        return int(value)
    if info.kind == "bytes":
        if isinstance(value, (bytes, bytearray)):
            return bytes(value)
        raise bad("bytes")
    if isinstance(value, str):
        return value
    raise bad("a string")


def parse_value(var: Variable, text: str, what: str) -> Any:
    """The value of ``var`` written as ``text`` (a command-line ``--set``): numbers, true /
    false, an enumeration item's name or value, hex for Binary, space-separated values for
    an array; checked by :func:`check_value`."""
    kind = var.info.kind
    parts = text.split() if var.shape and kind not in ("str",) else [text]
    values = []
    for t in parts:
        t = t.strip()
        try:
            if kind == "float":
                values.append(float(t))
            elif kind == "int":
                values.append(int(t))
            elif kind in ("bool", "clock"):
                if t.lower() not in ("true", "false", "1", "0"):
                    raise ValueError(t)
                values.append(t.lower() in ("true", "1"))
            elif kind == "enum":
                values.append(int(t) if t.lstrip("-").isdigit() else t)
            elif kind == "bytes":
                values.append(bytes.fromhex(t))
            else:
                values.append(text)
        except ValueError:
            raise ParameterError(f"{what} = {text!r} is invalid; valid range: a {var.type} "
                                 "value") from None
    return check_value(var, values if var.shape else values[0], what)


def element_names(qualified: str, var: Variable) -> list[str]:
    """Column names of a recorded variable: ``qualified`` for a scalar, else one per
    element in row-major order (``y[0]``, ``A[1,2]``)."""
    if not var.shape:
        return [qualified]
    idx = np.ndindex(*var.shape)
    return [f"{qualified}[{','.join(str(i) for i in ix)}]" for ix in idx]
