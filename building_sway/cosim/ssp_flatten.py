"""Flattening nested SSP 1.0 systems into components and component-to-component connections.

:mod:`building_sway.cosim.ssp_parse` reads each ``ssd:System`` into a :class:`RawSystem`;
:func:`flatten` turns the tree into the flat lists of a
:class:`~building_sway.cosim.ssp_model.SystemDescription`:

* components are named by path (``"sub.comp"``), in document order;
* every connection gets the direction of its data flow. Between two components it is
  ``start -> end`` as written (whoever loads the FMUs checks the causalities). A system's
  own connector of kind input/parameter is a source seen from inside and a sink seen from
  outside; output/calculatedParameter the other way round;
* chains that run through system connectors are resolved from the component (or
  top-level connector) that sends to the component that receives; a system connector fed
  twice, a loop of system connectors, or two ends that both send (or both receive) is a
  ``SystemFileError``;
* along a chain, the transformations and the unit conversions are composed
  (:func:`compose`) into the one ``transformation`` and ``suppress_unit_conversion`` of the
  flat connection, whose meaning is ``end = transformation(convert(start unit -> end unit,
  start))`` (:mod:`building_sway.cosim.ssp_model`). A system connector without a unit has
  the unit of the connectors under it (SSP 1.0, ``ssc:Real/@unit``): an input the first
  declared unit downstream, an output the last one upstream, else the unknown unit of the
  chain's end or start. What cannot be written as one connection (a transformation between
  an end's unknown unit and a declared unit, a linear and a mapping transformation, two
  mapping kinds) is refused, naming the connection;
* parameter bindings of a system (SSP 1.0, ``ssd:ParameterBinding``: hierarchical names
  ``"comp.var"``, ``"sub.comp.var"``, or a connector of the system) are applied after the
  bindings of its elements, so they take precedence, as SSP says; a value bound to a
  system connector goes to every component connector the connector feeds, through the
  chain's transformations. A name that matches nothing is ignored (as SSP says), with a
  warning;
* warnings: a system connector connected to nothing, a system input that nothing feeds
  (its components keep their start values), a binding that reaches no component.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable, NamedTuple

from ..errors import SystemFileError
from .ssp_model import (
    ComponentSpec, ConnectionSpec, ConnectorSpec, EnumerationMappingTransformation,
    IntegerMappingTransformation, LinearTransformation, ParameterValue,
)
from .units import conversion

__all__ = ["RawConnection", "RawSystem", "flatten", "compose", "START_UNIT", "END_UNIT"]

_SENDS_INSIDE = ("input", "parameter")        # a system's own connector, seen from inside
_SENDS = ("output", "calculatedParameter")    # a component's connector


@dataclass
class RawConnection:
    """An ``ssd:Connection`` as written (an empty element is the system itself)."""

    start_element: str
    start_connector: str
    end_element: str
    end_connector: str
    transformation: object = None
    suppress: bool = False


@dataclass
class RawSystem:
    """An ``ssd:System`` as read: ``path`` is ``""`` for the top-level system, else the
    dotted names of the systems down to it; components are already named by path."""

    name: str
    path: str
    connectors: list[ConnectorSpec] = field(default_factory=list)
    bindings: list[list[ParameterValue]] = field(default_factory=list)
    components: dict[str, ComponentSpec] = field(default_factory=dict)
    systems: dict[str, "RawSystem"] = field(default_factory=dict)
    signal_references: list[str] = field(default_factory=list)
    order: list[tuple[str, str]] = field(default_factory=list)
    connections: list[RawConnection] = field(default_factory=list)

    @property
    def label(self) -> str:
        return f"system {self.path or self.name!r}" if self.path else \
            f"the top-level system {self.name!r}"

    def connector(self, name: str) -> ConnectorSpec | None:
        return next((c for c in self.connectors if c.name == name), None)


class Node(NamedTuple):
    """A connector: of a component (``owner`` its path) or of a system (``owner`` the
    system's path, ``""`` for the top-level system)."""

    owner: str
    connector: str
    system: bool

    @property
    def text(self) -> str:
        return f"{self.owner}.{self.connector}" if self.owner else self.connector


@dataclass
class _Edge:
    src: Node
    dst: Node
    transformation: object
    suppress: bool
    label: str


# --- composing a chain ---------------------------------------------------------------------

#: Unit symbols of :func:`compose`: the unknown units of the sending and the receiving end.
START_UNIT, END_UNIT = "<start>", "<end>"


def _then(first: tuple[float, float], second: tuple[float, float]) -> tuple[float, float]:
    return second[0] * first[0], second[0] * first[1] + second[1]


def _fold(ops) -> tuple[float, float]:
    out = (1.0, 0.0)
    for op in ops:
        out = _then(out, op[1:])
    return out


def _is_identity(ab: tuple[float, float]) -> bool:
    return math.isclose(ab[0], 1.0, rel_tol=1e-12) and abs(ab[1]) <= 1e-9


def _linear(ab: tuple[float, float]) -> LinearTransformation | None:
    return None if _is_identity(ab) else LinearTransformation(*ab)


def _symbolic(unit: str) -> bool:
    return unit in (START_UNIT, END_UNIT)


def compose(units_along, hops, table: dict, label: str) -> tuple[object, bool]:
    """The ``(transformation, suppress_unit_conversion)`` of one connection equal to a
    chain of connections.

    Parameters
    ----------
    units_along : sequence of str
        The unit at each connector of the chain, sender first: a declared unit, or
        :data:`START_UNIT` / :data:`END_UNIT` for the unknown units of the two ends (an
        undeclared system connector has the unit of the connectors under it: the first
        declared one downstream for an input, the last one upstream for an output).
    hops : sequence of (transformation, suppress)
        One per connection of the chain.
    table : dict
        The system's unit table.
    label : str
        The connection, for messages.

    Raises
    ------
    SystemFileError
        The chain cannot be written as one connection (a transformation between the
        unknown unit of an end and a declared unit, a linear and a mapping transformation),
        or two declared units of it do not convert.
    """
    ts = [t for t, _ in hops if t is not None]
    if any(not isinstance(t, LinearTransformation) for t in ts):
        out = ts[0]
        for t in ts[1:]:
            nxt = out.then(t)
            if nxt is None:
                kinds = ", ".join("ssc:" + type(x).__name__ for x in ts)
                raise SystemFileError(f"{label}: its transformations ({kinds}) cannot be "
                                      "composed into one")
            out = nxt
        return out, all(suppress for _, suppress in hops)
    cur = units_along[0]
    ops: list[tuple] = []
    for target, (t, suppress) in zip(units_along[1:], hops):
        if suppress:
            cur = target                       # the value is taken as it is
        elif target != cur:
            ops.append(("conv", cur, target) if _symbolic(cur) or _symbolic(target) else
                       ("aff",) + conversion(cur, target, table, what=label))
            cur = target
        if t is not None:
            ops.append(("aff", t.factor, t.offset))
    marks = [i for i, op in enumerate(ops) if op[0] == "conv"]
    if not marks:                              # every conversion is known: all in one map
        return _linear(_fold(ops)), True
    refuse = SystemFileError(
        f"{label}: its transformations and unit conversions cannot be composed into one "
        "connection: declare the units of its end connectors, or set suppressUnitConversion")
    head, tail = ops[:marks[0]], ops[marks[-1] + 1:]
    first, last = ops[marks[0]], ops[marks[-1]]
    if len(marks) > 2 or (len(marks) == 2 and (first[1], last[2]) != (START_UNIT, END_UNIT)):
        raise refuse
    if first[1] == START_UNIT:
        if not _is_identity(_fold(head)):
            raise refuse
        if last[2] == END_UNIT:
            if len(marks) == 2:   # between the two: a pure conversion, else refused
                back = conversion(last[1], first[2], table, what=label)
                if not _is_identity(_then(_fold(ops[marks[0] + 1:marks[-1]]), back)):
                    raise refuse
            return _linear(_fold(tail)), False
        if _symbolic(units_along[-1]):
            raise refuse
        # the end unit is declared: what follows the conversion is rebased on it
        back = conversion(units_along[-1], first[2], table, what=label)
        return _linear(_then(back, _fold(ops[marks[0] + 1:]))), False
    # only the end's unit is unknown: what comes before must be a pure conversion
    if _symbolic(units_along[0]):
        raise refuse
    back = conversion(last[1], units_along[0], table, what=label)
    if not _is_identity(_then(_fold(head), back)):
        raise refuse
    return _linear(_fold(tail)), False


# --- flattening ---------------------------------------------------------------------------------

class _Flattener:
    def __init__(self, top: RawSystem, units: dict, enumerations: dict,
                 warn: Callable[[str], None]):
        self.top, self.units, self.enumerations, self.warn = top, units, enumerations, warn
        self.components: dict[str, ComponentSpec] = {}
        self.parameters: dict[str, dict[str, ParameterValue]] = {}
        self.systems: dict[str, RawSystem] = {}
        self.edges: list[_Edge] = []
        self.bound: set[Node] = set()
        self._collect(top)
        self.incoming: dict[Node, list[_Edge]] = {}
        self.outgoing: dict[Node, list[_Edge]] = {}
        for e in self.edges:
            self.incoming.setdefault(e.dst, []).append(e)
            self.outgoing.setdefault(e.src, []).append(e)

    # the tree, in document order
    def _collect(self, system: RawSystem) -> None:
        self.systems[system.path] = system
        for kind, name in system.order:
            if kind == "component":
                comp = system.components[name]
                if comp.name in self.components:
                    raise SystemFileError(f"component name {comp.name!r} is used more than "
                                          "once (after naming the components of sub-systems "
                                          "by path)")
                self.components[comp.name] = comp
                self.parameters[comp.name] = {p.name: p for p in comp.parameters}
            elif kind == "system":
                self._collect(system.systems[name])
        for c in system.connections:
            self.edges.append(self._edge(system, c))

    def _declared(self, node: Node) -> ConnectorSpec | None:
        if node.system:
            return self.systems[node.owner].connector(node.connector)
        comp = self.components.get(node.owner)
        return next((c for c in comp.connectors if c.name == node.connector), None) \
            if comp is not None else None

    def _end(self, system: RawSystem, element: str, connector: str, label: str):
        """(node, sends) of one end of a connection of ``system``; sends None: unknown."""
        prefix = f"{system.path}." if system.path else ""
        if not element or element in system.systems:
            owner = system if not element else system.systems[element]
            spec = owner.connector(connector)
            if spec is None:
                raise SystemFileError(f"{label}: {owner.label} has no connector {connector!r}")
            inside = not element
            return Node(owner.path, connector, True), (spec.kind in _SENDS_INSIDE) == inside
        if element in system.signal_references:
            raise SystemFileError(f"{label}: {element!r} is an ssd:SignalDictionaryReference; "
                                  "connections through signal dictionaries are not supported")
        node = Node(prefix + element, connector, False)
        spec = self._declared(node)
        if spec is None or spec.kind not in _SENDS + _SENDS_INSIDE:
            return node, None
        return node, spec.kind in _SENDS

    def _edge(self, system: RawSystem, c: RawConnection) -> _Edge:
        prefix = f"{system.path}." if system.path else ""
        a_txt = prefix + (f"{c.start_element}.{c.start_connector}" if c.start_element
                          else c.start_connector)
        b_txt = prefix + (f"{c.end_element}.{c.end_connector}" if c.end_element
                          else c.end_connector)
        label = f"connection {a_txt} -> {b_txt}" + (f" in {system.label}" if system.path
                                                    else "")
        a, a_sends = self._end(system, c.start_element, c.start_connector, label)
        b, b_sends = self._end(system, c.end_element, c.end_connector, label)
        if a.system or b.system:
            if a_sends is None:
                a_sends = not b_sends
            if b_sends is None:
                b_sends = not a_sends
            if a_sends == b_sends:
                verb = "send" if a_sends else "receive"
                raise SystemFileError(f"{label}: both ends {verb} data (check the kinds of "
                                      f"{a.text} and {b.text})")
            if b_sends:
                a, b = b, a
        edge = _Edge(a, b, c.transformation, c.suppress, label)
        self._check_edge(edge)
        return edge

    def _check_edge(self, e: _Edge) -> None:
        ends = [self._declared(e.src), self._declared(e.dst)]
        types = [s.type for s in ends if s is not None and s.type]
        if (e.src.system or e.dst.system) and len(types) == 2 and types[0] != types[1]:
            raise SystemFileError(f"{e.label}: type mismatch, {e.src.text} is {types[0]} but "
                                  f"{e.dst.text} is {types[1]}")
        t = e.transformation
        for spec in ends:
            if t is not None and spec is not None and spec.type and spec.type not in t.types:
                raise SystemFileError(f"{e.label}: ssc:{type(t).__name__} does not apply to "
                                      f"{spec.type} connectors (only to {', '.join(t.types)})")
        if not e.suppress and all(s is not None and s.unit for s in ends):
            conversion(ends[0].unit, ends[1].unit, self.units, what=e.label)
        if isinstance(t, (EnumerationMappingTransformation, IntegerMappingTransformation)):
            self._check_items(e, ends)

    def _check_items(self, e: _Edge, ends) -> None:
        """The entries of an enumeration (or integer) mapping name items (values) of the
        enumerations of its ends."""
        t = e.transformation
        for side, spec in enumerate(ends):
            enum = self.enumerations.get(spec.enumeration) if spec is not None and \
                spec.enumeration else None
            if enum is None:
                continue
            valid = enum.names if isinstance(t, EnumerationMappingTransformation) else \
                tuple(v for _, v in enum.items)
            for entry in t.entries:
                if entry[side] not in valid:
                    what = "an item" if isinstance(t, EnumerationMappingTransformation) else \
                        "a value"
                    raise SystemFileError(
                        f"{e.label}: ssc:{type(t).__name__} maps {entry[0]!r} to "
                        f"{entry[1]!r}, but {entry[side]!r} is not {what} of enumeration "
                        f"{spec.enumeration!r} ({', '.join(map(repr, valid))})")

    # chains
    def _back(self, edge: _Edge) -> list[_Edge]:
        """The chain ending with ``edge``, back to a component or an unfed connector."""
        chain, seen, node = [edge], {edge.dst}, edge.src
        while node.system:
            if node in seen:
                raise SystemFileError(f"{edge.label}: the system connectors it runs through "
                                      "form a loop")
            seen.add(node)
            feeds = self.incoming.get(node, [])
            if not feeds:
                break
            if len(feeds) > 1:
                raise SystemFileError(f"connector {node.text} of "
                                      f"{self.systems[node.owner].label} is fed by "
                                      f"{len(feeds)} connections ("
                                      + "; ".join(f.label for f in feeds) + ")")
            chain.insert(0, feeds[0])
            node = feeds[0].src
        return chain

    def _forward(self, node: Node, seen=()) -> list[list[_Edge]]:
        """Every chain from the system connector ``node`` to a component connector."""
        out = []
        for e in self.outgoing.get(node, []):
            if not e.dst.system:
                out.append([e])
            elif e.dst not in seen:
                out += [[e] + rest for rest in self._forward(e.dst, (*seen, node))]
        return out

    def _unit(self, node: Node) -> str | None:
        spec = self._declared(node)
        return spec.unit if spec is not None and spec.unit else None

    def _units_along(self, chain: list[_Edge], start_unit: str | None = None) -> list[str]:
        """The unit at each connector of ``chain`` (see :func:`compose`)."""
        nodes = [chain[0].src] + [e.dst for e in chain]
        declared = [self._unit(n) for n in nodes]
        if start_unit:
            declared[0] = start_unit
        out = []
        for i, (node, unit) in enumerate(zip(nodes, declared)):
            if unit is None and 0 < i < len(nodes) - 1:
                if self._declared(node).kind in _SENDS_INSIDE:      # a system's input
                    unit = next((u for u in declared[i + 1:] if u), END_UNIT)
                else:
                    unit = next((u for u in reversed(declared[:i]) if u), START_UNIT)
            out.append(unit or (START_UNIT if i == 0 else END_UNIT))
        return out

    def _compose(self, chain: list[_Edge], label: str, start_unit: str | None = None):
        return compose(self._units_along(chain, start_unit),
                       [(e.transformation, e.suppress) for e in chain], self.units, label)

    def _flat(self, chain: list[_Edge]) -> ConnectionSpec:
        first, last = chain[0], chain[-1]
        if len(chain) == 1:
            t, suppress = first.transformation, first.suppress
        else:
            via = ", ".join(e.src.text for e in chain[1:])
            label = f"connection {first.src.text} -> {last.dst.text} (through {via})"
            t, suppress = self._compose(chain, label)
        return ConnectionSpec(first.src.owner, first.src.connector, last.dst.owner,
                              last.dst.connector, t, suppress)

    def connections(self) -> tuple[list[ConnectionSpec], list[ConnectionSpec]]:
        flat, to_system = [], []
        for e in self.edges:
            if e.dst.system and e.dst.owner != "":
                continue                      # inside a chain: resolved from its end
            chain = self._back(e)
            src = chain[0].src
            if src.system and src.owner != "":
                continue                      # fed by nothing: warned in warn_dangling
            if e.dst.system and src.system:
                self.warn(f"{e.label}: passes the top-level input {src.text} straight to the "
                          f"top-level output {e.dst.text}; ignored")
                continue
            (to_system if src.system or e.dst.system else flat).append(self._flat(chain))
        return flat, to_system

    # parameter bindings of systems
    def bind(self, system: RawSystem | None = None) -> None:
        system = system or self.top
        for kind, name in system.order:
            if kind == "system":
                self.bind(system.systems[name])
        for values in system.bindings:
            for value in values:
                self._bind(system, value.name, value, system.label)

    def _bind(self, system: RawSystem, name: str, value: ParameterValue, where: str) -> None:
        if system.connector(name) is not None:
            self._push(Node(system.path, name, True), value, where)
            return
        prefix = f"{system.path}." if system.path else ""
        owners = sorted((n for k, n in system.order if name.startswith(n + ".")
                         and k != "signal"), key=len, reverse=True)
        if not owners:
            self.warn(f"{where}: parameter {value.name!r} of its parameter bindings matches no "
                      "connector or element; ignored (as SSP 1.0 says)")
            return
        owner, rest = owners[0], name[len(owners[0]) + 1:]
        if owner in system.systems:
            self._bind(system.systems[owner], rest, value, where)
        else:
            self.parameters[prefix + owner][rest] = replace(value, name=rest)

    def _push(self, node: Node, value: ParameterValue, where: str) -> None:
        self.bound.add(node)
        chains = self._forward(node)
        if not chains:
            self.warn(f"{where}: parameter {value.name!r} is bound to connector {node.text}, "
                      "which feeds no component; ignored")
        for chain in chains:
            end = chain[-1].dst
            label = f"parameter {value.name!r} of {where} (to {end.text})"
            start_unit = value.unit or self._unit(node)
            t, suppress = self._compose(chain, label, start_unit)
            if end.owner not in self.parameters:
                raise SystemFileError(f"{label}: the system has no component {end.owner!r}")
            self.parameters[end.owner][end.connector] = replace(
                self._pushed(value, t, suppress, start_unit, self._unit(end), label),
                name=end.connector)

    def _pushed(self, value: ParameterValue, t, suppress: bool, start_unit, end_unit,
                label: str) -> ParameterValue:
        """``value`` as it arrives through a chain of (t, suppress) (see :func:`compose`)."""
        if t is not None and not isinstance(t, LinearTransformation):
            return replace(value, value=t.apply(value.value))
        if value.type != "Real":
            if t is not None:
                raise SystemFileError(f"{label}: ssc:LinearTransformation does not apply to "
                                      f"a {value.type} value")
            return value
        if t is None and not suppress:
            return replace(value, unit=start_unit)   # converted by whoever sets it
        a, b = 1.0, 0.0
        if not suppress:
            if start_unit and not end_unit:
                raise SystemFileError(f"{label}: a transformation applies to it, but the unit "
                                      "of the connector it reaches is not declared")
            a, b = conversion(start_unit, end_unit, self.units, what=label)
        x = a * float(value.value) + b
        return replace(value, value=t.apply(x) if t is not None else x, unit=end_unit)

    # what is left dangling
    def warn_dangling(self) -> None:
        for path, system in self.systems.items():
            for c in system.connectors:
                node = Node(path, c.name, True)
                feeds, sends = self.incoming.get(node, []), self.outgoing.get(node, [])
                if not feeds and not sends:
                    self.warn(f"connector {c.name!r} of {system.label} is connected to "
                              "nothing")
                elif sends and not feeds and node not in self.bound:
                    targets = ", ".join(ch[-1].dst.text for ch in self._forward(node))
                    why = "this master has nothing outside the system" if not path \
                        else "no connection feeds it"
                    self.warn(f"connector {c.name!r} of {system.label} has no value ({why}): "
                              f"{targets or 'nothing'} keep their start values unless bound")

    def flat_components(self) -> list[ComponentSpec]:
        return [replace(c, parameters=tuple(self.parameters[c.name].values()))
                for c in self.components.values()]


def flatten(top: RawSystem, units: dict, enumerations: dict, warn: Callable[[str], None]
            ) -> tuple[list[ComponentSpec], list[ConnectionSpec], list[ConnectionSpec]]:
    """(components, connections, system_connections) of the tree ``top`` (see the module
    docstring), given the unit and enumeration tables; ``warn(message)`` receives the
    warnings."""
    f = _Flattener(top, units, enumerations, warn)
    connections, to_system = f.connections()
    f.bind()
    f.warn_dangling()
    return f.flat_components(), connections, to_system
