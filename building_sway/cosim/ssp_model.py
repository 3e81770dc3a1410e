"""The data model of an SSP 1.0 system description: frozen dataclasses, read by
:func:`building_sway.cosim.ssp.parse_ssd` and written by
:func:`building_sway.cosim.ssp.ssd_xml` (see :mod:`building_sway.cosim.ssp` for what is
read and how nested systems are flattened).

The semantics of a connection, for whoever runs it (SSP 1.0, ``ssc:LinearTransformation``
in ``SystemStructureCommon.xsd``: "conversions based on different units are performed,
unless prevented by suppressUnitConversion, prior to the application of the linear
transformation")::

    end = transformation(convert(start unit -> end unit, start))

where a connector's unit is the unit declared on it (``ConnectorSpec.unit``) or else the
unit of the FMU variable, and no conversion happens when ``suppress_unit_conversion`` is
set or either unit is unknown. :meth:`ConnectionSpec.linear_map` gives that map for a
Real connection as one ``(factor, offset)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Mapping, Union

from ..errors import SystemFileError
from .units import BaseUnit, conversion

__all__ = ["NS", "qname", "FMU_TYPE", "SSD_NAME", "TYPES", "KINDS", "SSP_TYPES",
           "ConnectorSpec", "ParameterValue",
           "ComponentSpec", "LinearTransformation", "BooleanMappingTransformation",
           "IntegerMappingTransformation", "EnumerationMappingTransformation",
           "Transformation", "ConnectionSpec", "EnumerationType", "BaseUnit",
           "SystemDescription"]

#: The SSP 1.0 namespaces (and OSP's annotation namespace, understood by libcosim).
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
#: MIME type of an FMU component.
FMU_TYPE = "application/x-fmu-sharedlibrary"
#: File name of the system structure inside an archive.
SSD_NAME = "SystemStructure.ssd"
#: The connector and parameter types of SSP 1.0 (``ssc:`` type choice, ``ssv:`` values).
TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")
#: The connector kinds of SSP 1.0.
KINDS = ("input", "output", "inout", "parameter", "calculatedParameter")
#: Kind of FMU variable value (:attr:`~building_sway.cosim.variables.TypeInfo.kind`) ->
#: the SSP type that holds it.
SSP_TYPES = {"float": "Real", "int": "Integer", "bool": "Boolean", "str": "String",
             "enum": "Enumeration", "bytes": "Binary"}


def qname(prefix: str, tag: str) -> str:
    """``{namespace}tag`` of an element or attribute of the namespace ``prefix`` of :data:`NS`."""
    return f"{{{NS[prefix]}}}{tag}"


@dataclass(frozen=True)
class ConnectorSpec:
    """An ``ssd:Connector`` of a component (or of the top-level system).

    Attributes
    ----------
    name, kind : str
        ``kind`` is one of :data:`KINDS`.
    type : str
        One of :data:`TYPES`, or ``""`` when the connector declares no type.
    unit : str or None
        ``ssc:Real/@unit``.
    enumeration : str or None
        ``ssc:Enumeration/@name``: a key of :attr:`SystemDescription.enumerations`.
    mime_type : str or None
        ``ssc:Binary/@mime-type`` (None: not given, i.e. application/octet-stream).
    """

    name: str
    kind: str
    type: str
    unit: str | None = None
    enumeration: str | None = None
    mime_type: str | None = None


@dataclass(frozen=True)
class ParameterValue:
    """One ``ssv:Parameter``.

    Attributes
    ----------
    name : str
        The FMU variable (for a component; names are already prefixed by the binding's
        ``prefix``).
    type : str
        One of :data:`TYPES`.
    value : float, int, bool, str or bytes
        Real: float; Integer: int; Boolean: bool; String: str; Enumeration: the item
        NAME (str); Binary: bytes.
    unit : str or None
        ``ssv:Real/@unit``: the unit ``value`` is in (convert it to the FMU variable's
        unit with :func:`building_sway.cosim.units.conversion`).
    enumeration : str or None
        ``ssv:Enumeration/@name``, when given.
    mime_type : str or None
        ``ssv:Binary/@mime-type``, when given.
    """

    name: str
    type: str
    value: float | int | bool | str | bytes
    unit: str | None = None
    enumeration: str | None = None
    mime_type: str | None = None


@dataclass(frozen=True)
class ComponentSpec:
    """An ``ssd:Component``: its name (a path ``"sub.comp"`` inside sub-systems), FMU
    ``source`` (relative to the ``.ssd``), declared connectors and bound parameter
    values (after the binding priorities of SSP 1.0: later bindings over earlier ones,
    a system's bindings over its elements'); ``implementation`` is the FMI interface asked
    for: ``"any"`` (the default of SSP), ``"CoSimulation"`` or ``"ModelExchange"``."""

    name: str
    source: str
    type: str = FMU_TYPE
    connectors: tuple[ConnectorSpec, ...] = ()
    parameters: tuple[ParameterValue, ...] = ()
    implementation: str = "any"


# --- transformations -------------------------------------------------------------------------

@dataclass(frozen=True)
class LinearTransformation:
    """``ssc:LinearTransformation``: ``target = factor * source + offset`` (after any
    unit conversion); valid for Real connectors."""

    factor: float = 1.0
    offset: float = 0.0
    types: ClassVar[tuple[str, ...]] = ("Real",)

    def apply(self, value: float) -> float:
        """The transformed value."""
        return self.factor * value + self.offset

    def then(self, other: "Transformation") -> "Transformation | None":
        """This transformation followed by ``other`` (None if they do not compose)."""
        if not isinstance(other, LinearTransformation):
            return None
        return LinearTransformation(other.factor * self.factor,
                                    other.factor * self.offset + other.offset)


@dataclass(frozen=True)
class _Mapping:
    """A mapping table of ``ssc:MapEntry`` (source, target) pairs. SSP: entries are
    unambiguous (one per source value); a value without an entry passes unchanged."""

    entries: tuple[tuple, ...]
    types: ClassVar[tuple[str, ...]] = ()

    def apply(self, value):
        """The mapped value (``value`` itself when no entry maps it)."""
        for source, target in self.entries:
            if source == value:
                return target
        return value

    def then(self, other: "Transformation") -> "Transformation | None":
        """This mapping followed by ``other`` (None unless ``other`` is of the same kind)."""
        if type(other) is not type(self):
            return None
        sources = [s for s, _ in self.entries]
        sources += [s for s, _ in other.entries if s not in sources]
        return type(self)(tuple((s, other.apply(self.apply(s))) for s in sources))


@dataclass(frozen=True)
class BooleanMappingTransformation(_Mapping):
    """``ssc:BooleanMappingTransformation``: entries of (source, target) booleans."""

    entries: tuple[tuple[bool, bool], ...]
    types: ClassVar[tuple[str, ...]] = ("Boolean",)


@dataclass(frozen=True)
class IntegerMappingTransformation(_Mapping):
    """``ssc:IntegerMappingTransformation``: entries of (source, target) integers (also
    for enumeration values)."""

    entries: tuple[tuple[int, int], ...]
    types: ClassVar[tuple[str, ...]] = ("Integer", "Enumeration")


@dataclass(frozen=True)
class EnumerationMappingTransformation(_Mapping):
    """``ssc:EnumerationMappingTransformation``: entries of (source, target) item names."""

    entries: tuple[tuple[str, str], ...]
    types: ClassVar[tuple[str, ...]] = ("Enumeration",)


Transformation = Union[LinearTransformation, BooleanMappingTransformation,
                       IntegerMappingTransformation, EnumerationMappingTransformation]


@dataclass(frozen=True, init=False)
class ConnectionSpec:
    """An ``ssd:Connection`` from ``start`` (component, output) to ``end`` (component,
    input). Between two components it is as written (whoever loads the FMUs checks that
    ``start`` is an output); a connection resolved through system connectors runs in the
    direction of its data flow.

    Attributes
    ----------
    start_element, start_connector, end_element, end_connector : str
        An element ``""`` is the top-level system itself (only in
        :attr:`SystemDescription.system_connections`).
    transformation : Transformation or None
        ``ssc:LinearTransformation`` or one of the three mapping transformations.
    suppress_unit_conversion : bool
        ``ssd:Connection/@suppressUnitConversion``.

    ``ConnectionSpec(a, y, b, u, factor=2.0, offset=-1.0)`` is the same as passing
    ``transformation=LinearTransformation(2.0, -1.0)`` (factor 1 and offset 0 is no
    transformation); :attr:`factor` and :attr:`offset` read a linear transformation back.
    """

    start_element: str
    start_connector: str
    end_element: str
    end_connector: str
    transformation: Transformation | None = None
    suppress_unit_conversion: bool = False

    def __init__(self, start_element: str, start_connector: str, end_element: str,
                 end_connector: str, transformation: Transformation | None = None,
                 suppress_unit_conversion: bool = False, *, factor: float | None = None,
                 offset: float | None = None):
        if factor is not None or offset is not None:
            if transformation is not None:
                raise TypeError("give either transformation or factor/offset, not both")
            factor = 1.0 if factor is None else float(factor)
            offset = 0.0 if offset is None else float(offset)
            if factor != 1.0 or offset != 0.0:
                transformation = LinearTransformation(factor, offset)
        for name, value in (("start_element", start_element),
                            ("start_connector", start_connector),
                            ("end_element", end_element), ("end_connector", end_connector),
                            ("transformation", transformation),
                            ("suppress_unit_conversion", bool(suppress_unit_conversion))):
            object.__setattr__(self, name, value)

    @property
    def start(self) -> str:
        """``"<component>.<variable>"`` of the source."""
        return f"{self.start_element}.{self.start_connector}" if self.start_element \
            else self.start_connector

    @property
    def end(self) -> str:
        """``"<component>.<variable>"`` of the destination."""
        return f"{self.end_element}.{self.end_connector}" if self.end_element \
            else self.end_connector

    @property
    def label(self) -> str:
        """``"connection <start> -> <end>"``, for messages."""
        return f"connection {self.start} -> {self.end}"

    def _linear(self) -> LinearTransformation:
        t = self.transformation
        if t is None:
            return LinearTransformation()
        if isinstance(t, LinearTransformation):
            return t
        raise SystemFileError(f"{self.label} has an ssc:{type(t).__name__}, which has no "
                              "factor and offset (read ConnectionSpec.transformation)")

    @property
    def factor(self) -> float:
        """Factor of the linear transformation (1 without one; ``SystemFileError`` for a
        mapping transformation)."""
        return self._linear().factor

    @property
    def offset(self) -> float:
        """Offset of the linear transformation (0 without one)."""
        return self._linear().offset

    def linear_map(self, start_unit: str | None, end_unit: str | None,
                   units: Mapping[str, BaseUnit] | None = None) -> tuple[float, float]:
        """``(factor, offset)`` of the whole Real connection, ``end = factor * start +
        offset``: the unit conversion from ``start_unit`` to ``end_unit`` (unless
        suppressed), then the linear transformation.

        ``start_unit`` and ``end_unit`` are the units of the two ends: the connector's
        declared unit, else the FMU variable's (None: unknown, no conversion).
        ``SystemFileError`` naming the connection when the units do not convert.
        """
        a, b = (1.0, 0.0) if self.suppress_unit_conversion else \
            conversion(start_unit, end_unit, units, what=self.label)
        lin = self._linear()
        return lin.factor * a, lin.factor * b + lin.offset


# --- tables and the description ---------------------------------------------------------------

@dataclass(frozen=True)
class EnumerationType:
    """``ssc:Enumeration``: its items as (name, value) pairs, in document order."""

    items: tuple[tuple[str, int], ...]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.items)

    def value(self, name: str) -> int | None:
        """The value of the item ``name`` (None if there is none)."""
        return dict(self.items).get(name)


@dataclass(frozen=True)
class SystemDescription:
    """Contents of a ``SystemStructure.ssd``, nested systems flattened.

    Attributes
    ----------
    name : str
        Name of the description (``ssd:SystemStructureDescription/@name``).
    system : str
        Name of the top-level ``ssd:System``.
    components : tuple of ComponentSpec
        In document order (the order of tie-breaks in Gauss-Seidel); inside sub-systems
        named by path, ``"sub.comp"``.
    connections : tuple of ConnectionSpec
        Component to component, in document order; connections through the connectors of
        sub-systems are resolved (and their transformations composed).
    start_time : float
        ``ssd:DefaultExperiment/@startTime`` [s] (0 if absent).
    stop_time : float or None
        ``ssd:DefaultExperiment/@stopTime`` [s].
    step : float or None
        Fixed communication step [s] of the OSP annotation (``osp:FixedStepAlgorithm``).
    description : str
        ``ssd:System/@description``.
    units : dict
        ``ssd:Units`` (and those of the ``.ssv`` files read): unit name -> BaseUnit.
    enumerations : dict
        ``ssd:Enumerations`` (and those of the ``.ssv`` files): name -> EnumerationType.
    connectors : tuple of ConnectorSpec
        Connectors of the top-level system.
    system_connections : tuple of ConnectionSpec
        Connections between a top-level system connector (element ``""``) and a component
        (resolved through sub-systems like :attr:`connections`).
    warnings : tuple of str
        What the reader found but does not implement (the element and where it is); not
        part of equality.

    Treat ``units`` and ``enumerations`` as read-only.
    """

    name: str
    system: str
    components: tuple[ComponentSpec, ...]
    connections: tuple[ConnectionSpec, ...] = ()
    start_time: float = 0.0
    stop_time: float | None = None
    step: float | None = None
    description: str = ""
    units: dict[str, BaseUnit] = field(default_factory=dict, hash=False)
    enumerations: dict[str, EnumerationType] = field(default_factory=dict, hash=False)
    connectors: tuple[ConnectorSpec, ...] = ()
    system_connections: tuple[ConnectionSpec, ...] = ()
    warnings: tuple[str, ...] = field(default=(), compare=False)

    def __post_init__(self):
        for name in ("units", "enumerations"):
            value = getattr(self, name)
            if not isinstance(value, dict):
                object.__setattr__(self, name, dict(value or {}))

    def component(self, name: str) -> ComponentSpec:
        """The component called ``name`` (``SystemFileError`` naming the known ones)."""
        for c in self.components:
            if c.name == name:
                return c
        raise SystemFileError(f"the system has no component {name!r} (components: "
                              + ", ".join(repr(c.name) for c in self.components) + ")")
