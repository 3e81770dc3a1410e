"""Reading SSP 1.0 XML: a ``SystemStructure.ssd`` and the ``.ssv`` parameter files it
binds, into a :class:`~building_sway.cosim.ssp_model.SystemDescription`.

Each ``ssd:System`` is read into a :class:`~building_sway.cosim.ssp_flatten.RawSystem`,
which :func:`~building_sway.cosim.ssp_flatten.flatten` flattens. What is supported, warned
about and refused is listed in :mod:`building_sway.cosim.ssp`; every child element the
reader does not implement goes through :meth:`_Reader.unknown`, which names it (and where
it is) in a warning.
"""

from __future__ import annotations

from dataclasses import replace

from ..errors import ParameterError, SystemFileError
from ..validation import parse_int, parse_real
from .ssp_flatten import RawConnection, RawSystem, flatten
from .ssp_model import qname as _q
from .ssp_model import (
    FMU_TYPE, KINDS, NS, SSD_NAME, TYPES, BooleanMappingTransformation, ComponentSpec,
    ConnectorSpec, EnumerationMappingTransformation, EnumerationType,
    IntegerMappingTransformation, LinearTransformation, ParameterValue, SystemDescription,
)
from .units import EXPONENTS, BaseUnit, base_unit

__all__ = ["parse_ssd", "parse_xml", "OSP_ANNOTATION", "INT32"]

#: ``ssc:Annotation/@type`` of OSP's annotations (the fixed step of libcosim).
OSP_ANNOTATION = "com.opensimulationplatform"
_PARAMETER_SET_TYPE = "application/x-ssp-parameter-set"
#: The range of an SSP ssv:Integer (32 bits).
INT32 = (-2 ** 31, 2 ** 31 - 1)
_MAPPINGS = {"BooleanMappingTransformation": BooleanMappingTransformation,
             "IntegerMappingTransformation": IntegerMappingTransformation,
             "EnumerationMappingTransformation": EnumerationMappingTransformation}


def _local(tag) -> str:
    return tag.split("}", 1)[-1] if isinstance(tag, str) else ""


def _pretty(tag: str) -> str:
    ns, _, local = tag[1:].partition("}") if tag.startswith("{") else ("", "", tag)
    prefix = next((p for p, uri in NS.items() if uri == ns), None)
    return f"{prefix}:{local}" if prefix else (f"{local} (namespace {ns})" if ns else local)


def _required(el, attr: str, what: str) -> str:
    value = el.get(attr)
    if value is None or value == "":
        raise SystemFileError(f"{what} has no {attr!r} attribute")
    return value


def _checked(check, *args, **kwargs):
    """A :mod:`building_sway.validation` check, its ParameterError as a SystemFileError."""
    try:
        return check(*args, **kwargs)
    except ParameterError as exc:
        raise SystemFileError(str(exc)) from None


def _real(text: str | None, what: str, default: float | None = None) -> float | None:
    return default if text is None else _checked(parse_real, what, text)


def _int(text: str, what: str) -> int:
    return _checked(parse_int, what, text, lo=INT32[0], hi=INT32[1])


def _duplicate(names: list[str]) -> str | None:
    """The first name that occurs twice (None if none does)."""
    seen: set[str] = set()
    for n in names:
        if n in seen:
            return n
        seen.add(n)
    return None


def _bool(text: str | None, what: str) -> bool:
    text = (text or "").strip()
    if text not in ("true", "false", "1", "0"):
        raise SystemFileError(f"{what} = {text!r} is not a boolean (true/false)")
    return text in ("true", "1")


def parse_xml(data: bytes, what: str):
    """The root element of the XML ``data`` (``SystemFileError`` naming ``what``)."""
    from lxml import etree

    try:
        return etree.fromstring(data, parser=etree.XMLParser(resolve_entities=False,
                                                             no_network=True))
    except etree.XMLSyntaxError as exc:
        raise SystemFileError(f"{what} is not well-formed XML: {exc}") from None


_TYPE_TAGS = tuple(_q("ssc", t) for t in TYPES)
_VALUE_TAGS = tuple(_q("ssv", t) for t in TYPES)
_TRANSFORM_TAGS = (_q("ssc", "LinearTransformation"),) + tuple(_q("ssc", k) for k in _MAPPINGS)


class _Reader:
    """One document: the files it reads, its unit and enumeration tables, its warnings."""

    def __init__(self, read_file, where: str):
        self.read_file, self.where = read_file, where
        self.warnings: list[str] = []
        self.units: dict[str, BaseUnit] = {}
        self.enumerations: dict[str, EnumerationType] = {}
        self.unit_uses: dict[str, str] = {}

    def warn(self, message: str) -> None:
        self.warnings.append(message)

    def unknown(self, el, where: str, known=()) -> None:
        """Warn about each child of ``el`` that is not in ``known`` (qualified tags);
        annotations one by one, with their type."""
        for child in el:
            if not isinstance(child.tag, str) or child.tag in known:
                continue
            if _local(child.tag) == "Annotations" and child.tag[1:].split("}")[0] in \
                    NS.values():
                for ann in child:
                    if isinstance(ann.tag, str):
                        self.warn(f"{where}: annotation of type {ann.get('type')!r} is not "
                                  "interpreted; ignored")
                continue
            self.warn(f"{where}: {_pretty(child.tag)} is not supported; ignored")

    # --- tables --------------------------------------------------------------------------------
    def _merge(self, table: dict, name: str, value, kind: str, where: str) -> None:
        if name in table and table[name] != value:
            raise SystemFileError(f"{where}: {kind} {name!r} is defined twice, differently")
        table[name] = value

    def _named(self, box, where: str, tag: str, kind: str, child: str):
        """(name, label, element) of each ``ssc:<tag>`` of a table element."""
        self.unknown(box, where, (_q("ssc", tag),))
        for el in box.iterfind(_q("ssc", tag)):
            name = _required(el, "name", f"an ssc:{tag} of {where}")
            label = f"{kind} {name!r} of {where}"
            self.unknown(el, label, (_q("ssc", child),))
            yield name, label, el

    def enumerations_of(self, box, where: str) -> None:
        """Read an ``Enumerations`` element into the table."""
        for name, label, e in self._named(box, where, "Enumeration", "enumeration", "Item"):
            items = []
            for item in e.iterfind(_q("ssc", "Item")):
                item_name = _required(item, "name", f"an item of {label}")
                items.append((item_name, _int(_required(item, "value", f"item {item_name!r} "
                                                               f"of {label}"),
                                              f"item {item_name!r} of {label}")))
            if not items or _duplicate([n for n, _ in items]):
                raise SystemFileError(f"{label} has no items or an item name twice")
            self._merge(self.enumerations, name, EnumerationType(tuple(items)), "enumeration",
                        where)

    def units_of(self, box, where: str) -> None:
        """Read a ``Units`` element into the table."""
        for name, label, u in self._named(box, where, "Unit", "unit", "BaseUnit"):
            base = u.find(_q("ssc", "BaseUnit"))
            if base is None:
                raise SystemFileError(f"{label} has no ssc:BaseUnit")
            exps = {e: _int(base.get(e, "0"), f"{label} exponent {e}") for e in EXPONENTS}
            unit = BaseUnit(**exps, factor=_real(base.get("factor"), f"{label} factor", 1.0),
                            offset=_real(base.get("offset"), f"{label} offset", 0.0))
            self._merge(self.units, name, unit, "unit", where)

    def tables(self, el, prefix: str, where: str) -> None:
        for box in el.iterfind(_q(prefix, "Enumerations")):
            self.enumerations_of(box, where)
        for box in el.iterfind(_q(prefix, "Units")):
            self.units_of(box, where)

    # --- connectors ---------------------------------------------------------------------------
    def connectors(self, el, owner: str, *, system: bool) -> list[ConnectorSpec]:
        box = el.find(_q("ssd", "Connectors"))
        if box is None:
            return []
        self.unknown(box, owner, (_q("ssd", "Connector"),))
        out = []
        for c in box.iterfind(_q("ssd", "Connector")):
            name = _required(c, "name", f"a connector of {owner}")
            where = f"connector {name!r} of {owner}"
            kind = _required(c, "kind", where)
            if kind not in KINDS:
                raise SystemFileError(f"{where} has kind {kind!r}; valid: " + ", ".join(KINDS))
            if system and kind == "inout":
                raise SystemFileError(f"{where} has kind 'inout', which SSP 1.0 allows on "
                                      "signal dictionary references only")
            types = [t for t in c if isinstance(t.tag, str) and t.tag in _TYPE_TAGS]
            if len(types) > 1:
                raise SystemFileError(f"{where} declares several types")
            self.unknown(c, where, _TYPE_TAGS)
            out.append(self._connector(name, kind, types[0] if types else None, where))
        dup = _duplicate([c.name for c in out])
        if dup:
            raise SystemFileError(f"{owner}: connector {dup!r} is declared more than once")
        return out

    def _connector(self, name: str, kind: str, t, where: str) -> ConnectorSpec:
        if t is None:
            return ConnectorSpec(name, kind, "")
        ctype = _local(t.tag)
        unit = t.get("unit") or None if ctype == "Real" else None
        if unit:
            self.unit_uses.setdefault(unit, where)
        enum = _required(t, "name", f"the ssc:Enumeration of {where}") \
            if ctype == "Enumeration" else None
        if enum is not None and enum not in self.enumerations:
            known = ", ".join(map(repr, self.enumerations)) or "none"
            raise SystemFileError(f"{where} has type Enumeration {enum!r}, which is not "
                                  f"defined in ssd:Enumerations (defined: {known})")
        mime = t.get("mime-type") if ctype == "Binary" else None
        return ConnectorSpec(name, kind, ctype, unit, enum, mime)

    # --- parameter values -----------------------------------------------------------------------
    def bindings(self, el, owner: str) -> list[list[ParameterValue]]:
        """The values of each ``ssd:ParameterBinding`` of ``el`` (names prefixed)."""
        box = el.find(_q("ssd", "ParameterBindings"))
        if box is None:
            return []
        self.unknown(box, owner, (_q("ssd", "ParameterBinding"),))
        return [self._binding(b, owner) for b in box.iterfind(_q("ssd", "ParameterBinding"))]

    def _binding(self, b, owner: str) -> list[ParameterValue]:
        if b.find(_q("ssd", "ParameterMapping")) is not None:
            raise SystemFileError(f"{owner}: ssd:ParameterMapping is not supported (it renames "
                                  "and transforms the bound parameters, which cannot safely "
                                  "be ignored)")
        btype = b.get("type", _PARAMETER_SET_TYPE)
        if btype != _PARAMETER_SET_TYPE:
            raise SystemFileError(f"{owner}: parameter binding of type {btype!r} is not "
                                  f"supported (only {_PARAMETER_SET_TYPE})")
        if b.get("sourceBase", "SSD") != "SSD":
            raise SystemFileError(f"{owner}: parameter binding with sourceBase="
                                  f"{b.get('sourceBase')!r} (a file inside the component) is "
                                  "not supported")
        self.unknown(b, f"a parameter binding of {owner}", (_q("ssd", "ParameterValues"),))
        source, inline = b.get("source"), b.find(_q("ssd", "ParameterValues"))
        if source and inline is not None:
            raise SystemFileError(f"{owner}: a parameter binding has both source={source!r} "
                                  "and inline ssd:ParameterValues")
        sets = []
        if source:
            what = f"parameter values {source!r} of {owner}"
            root = parse_xml(self.read_file(source, what), what)
            if root.tag != _q("ssv", "ParameterSet"):
                raise SystemFileError(f"{source!r} ({owner}) is not an ssv:ParameterSet")
            sets.append((root, what))
        for pset in (inline if inline is not None else []):
            if not isinstance(pset.tag, str):
                continue
            if pset.tag != _q("ssv", "ParameterSet"):
                self.warn(f"{owner}: {_pretty(pset.tag)} in ssd:ParameterValues is not an "
                          "ssv:ParameterSet; ignored")
                continue
            sets.append((pset, f"parameter set {pset.get('name')!r} of {owner}"))
        prefix = b.get("prefix", "")
        out = [v for pset, what in sets for v in self._parameter_set(pset, what, owner)]
        return [replace(v, name=prefix + v.name) for v in out] if prefix else out

    def _parameter_set(self, pset, what: str, owner: str) -> list[ParameterValue]:
        self.tables(pset, "ssv", what)
        self.unknown(pset, what, (_q("ssv", "Parameters"), _q("ssv", "Enumerations"),
                                  _q("ssv", "Units")))
        out = []
        for box in pset.iterfind(_q("ssv", "Parameters")):
            self.unknown(box, what, (_q("ssv", "Parameter"),))
            out += [self._parameter(p, owner) for p in box.iterfind(_q("ssv", "Parameter"))]
        dup = _duplicate([v.name for v in out])
        if dup:
            raise SystemFileError(f"{what}: parameter {dup!r} is given more than once")
        return out

    def _parameter(self, p, owner: str) -> ParameterValue:
        name = _required(p, "name", f"an ssv:Parameter of {owner}")
        what = f"parameter {name!r} of {owner}"
        els = [e for e in p if isinstance(e.tag, str) and e.tag in _VALUE_TAGS]
        if len(els) != 1:
            raise SystemFileError(f"{what} has {'several' if els else 'no'} supported value "
                                  "elements (one of " + ", ".join(f"ssv:{t}" for t in TYPES)
                                  + ")")
        self.unknown(p, what, _VALUE_TAGS)
        el = els[0]
        kind, text = _local(el.tag), el.get("value")
        if text is None:
            raise SystemFileError(f"{what} has no value")
        unit = enum = mime = None
        if kind == "Real":
            value = _real(text, what)
            unit = el.get("unit") or None
            if unit:
                self.unit_uses.setdefault(unit, what)
        elif kind == "Integer":
            value = _int(text, what)
        elif kind == "Boolean":
            value = _bool(text, what)
        elif kind == "Binary":
            try:
                value = bytes.fromhex(text)
            except ValueError:
                raise SystemFileError(f"{what} = {text!r} is not hex-encoded binary "
                                      "(xs:hexBinary)") from None
            mime = el.get("mime-type")
        else:
            value, enum = text, (el.get("name") if kind == "Enumeration" else None)
            if enum is not None:
                self._check_item(enum, text, what)
        return ParameterValue(name, kind, value, unit, enum, mime)

    def _check_item(self, enum: str, item: str, what: str) -> None:
        if enum not in self.enumerations:
            raise SystemFileError(f"{what} names enumeration {enum!r}, which is not defined "
                                  "(ssd:Enumerations or the parameter set's ssv:Enumerations)")
        names = self.enumerations[enum].names
        if item not in names:
            raise SystemFileError(f"{what} = {item!r} is not an item of enumeration {enum!r} "
                                  f"(items: {', '.join(map(repr, names))})")

    # --- elements -----------------------------------------------------------------------------
    def component(self, el, prefix: str) -> ComponentSpec:
        name = _required(el, "name", "an ssd:Component")
        label = f"component {prefix + name!r}"
        source = _required(el, "source", label)
        ctype = el.get("type", FMU_TYPE)
        if ctype != FMU_TYPE:
            raise SystemFileError(f"{label} has type {ctype!r}; only FMUs ({FMU_TYPE}) "
                                  "are supported")
        impl = el.get("implementation", "any")
        if impl not in ("any", "CoSimulation", "ModelExchange"):
            raise SystemFileError(f"{label} asks for implementation {impl!r}; this master "
                                  "runs FMUs through co-simulation or model exchange")
        self.unknown(el, label, (_q("ssd", "Connectors"), _q("ssd", "ParameterBindings")))
        merged: dict[str, ParameterValue] = {}
        for values in self.bindings(el, label):   # later bindings win (SSP 1.0)
            merged.update((v.name, v) for v in values)
        return ComponentSpec(name=prefix + name, source=source, type=ctype,
                             connectors=tuple(self.connectors(el, label, system=False)),
                             parameters=tuple(merged.values()), implementation=impl)

    def system(self, el, parent: RawSystem | None) -> RawSystem:
        if parent is None:
            raw = RawSystem(el.get("name", ""), "")
        else:
            name = _required(el, "name", f"an ssd:System in {parent.label}")
            raw = RawSystem(name, f"{parent.path}.{name}" if parent.path else name)
        label = raw.label
        self.unknown(el, label, (_q("ssd", "Connectors"), _q("ssd", "ParameterBindings"),
                                 _q("ssd", "Elements"), _q("ssd", "Connections")))
        raw.connectors = self.connectors(el, label, system=True)
        raw.bindings = self.bindings(el, label)
        prefix = f"{raw.path}." if raw.path else ""
        for box in el.iterfind(_q("ssd", "Elements")):
            self.unknown(box, label, (_q("ssd", "Component"), _q("ssd", "System"),
                                      _q("ssd", "SignalDictionaryReference")))
            for child in box:
                kind = _local(child.tag)
                if kind == "Component":
                    comp = self.component(child, prefix)
                    local = comp.name[len(prefix):]
                    raw.components[local] = comp
                    raw.order.append(("component", local))
                elif kind == "System":
                    sub = self.system(child, raw)
                    raw.systems[sub.name] = sub
                    raw.order.append(("system", sub.name))
                elif kind == "SignalDictionaryReference":
                    ref = _required(child, "name", f"an ssd:SignalDictionaryReference of {label}")
                    self.warn(f"{label}: ssd:SignalDictionaryReference {ref!r} is not supported; "
                              "ignored (connections to it are refused)")
                    raw.signal_references.append(ref)
                    raw.order.append(("signal", ref))
        dup = _duplicate([n for _, n in raw.order])
        if dup:
            raise SystemFileError(f"{self.where}: component name {dup!r} is used more than "
                                  f"once in {label}")
        for box in el.iterfind(_q("ssd", "Connections")):
            self.unknown(box, label, (_q("ssd", "Connection"),))
            raw.connections += [self.connection(c, label if raw.path else "")
                                for c in box.iterfind(_q("ssd", "Connection"))]
        return raw

    def connection(self, c, owner: str) -> RawConnection:
        """One ``ssd:Connection`` of the system ``owner`` (``""``: the top-level one)."""
        ends = []
        for side in ("start", "end"):
            conn = c.get(f"{side}Connector")
            if not conn:
                raise SystemFileError(f"{self.where}: a connection{' in ' if owner else ''}"
                                      f"{owner} has no {side}Connector")
            ends += [c.get(f"{side}Element") or "", conn]
        label = "connection " + " -> ".join(f"{e}.{n}" if e else n
                                            for e, n in (ends[:2], ends[2:])) + \
            (f" in {owner}" if owner else "")
        suppress = c.get("suppressUnitConversion")
        suppress = False if suppress is None else _bool(suppress, f"{label} "
                                                        "suppressUnitConversion")
        found = [t for t in c if isinstance(t.tag, str) and t.tag in _TRANSFORM_TAGS]
        if len(found) > 1:
            raise SystemFileError(f"{label} has several transformations")
        self.unknown(c, label, _TRANSFORM_TAGS)
        t = self._transformation(found[0], label) if found else None
        return RawConnection(*ends, transformation=t, suppress=suppress)

    def _transformation(self, el, label: str):
        kind = _local(el.tag)
        what = f"ssc:{kind} of {label}"
        if kind == "LinearTransformation":
            self.unknown(el, what)
            return LinearTransformation(_real(el.get("factor"), f"{what} factor", 1.0),
                                        _real(el.get("offset"), f"{what} offset", 0.0))
        self.unknown(el, what, (_q("ssc", "MapEntry"),))
        read = {"BooleanMappingTransformation": _bool,
                "IntegerMappingTransformation": _int}.get(kind, lambda text, _what: text)
        entries = []
        for entry in el.iterfind(_q("ssc", "MapEntry")):
            entries.append(tuple(read(_required(entry, attr, f"an ssc:MapEntry of {what}"),
                                      f"{what} MapEntry {attr}")
                                 for attr in ("source", "target")))
        sources = [s for s, _ in entries]
        if not entries or len(set(sources)) < len(sources):
            raise SystemFileError(f"{what} has no ssc:MapEntry or maps a source value twice "
                                  "(SSP: at most one entry per source value)")
        return _MAPPINGS[kind](tuple(entries))

    # --- the experiment ---------------------------------------------------------------------
    def default_experiment(self, root) -> tuple[float, float | None, float | None]:
        de = root.find(_q("ssd", "DefaultExperiment"))
        if de is None:
            return 0.0, None, None
        where = "ssd:DefaultExperiment"
        start = _real(de.get("startTime"), f"{where} startTime", 0.0)
        stop = _real(de.get("stopTime"), f"{where} stopTime")
        step = None
        others = []
        for box in de:
            if box.tag != _q("ssd", "Annotations"):
                others.append(box)
                continue
            for ann in box:
                if not isinstance(ann.tag, str):
                    continue
                fixed = ann.find(f"{_q('osp', 'Algorithm')}/{_q('osp', 'FixedStepAlgorithm')}") \
                    if ann.get("type") == OSP_ANNOTATION else None
                if fixed is None:
                    self.warn(f"{where}: annotation of type {ann.get('type')!r} is not "
                              "interpreted (only OSP's osp:FixedStepAlgorithm); ignored")
                    continue
                step = _real(fixed.get("baseStepSize"), "osp:FixedStepAlgorithm baseStepSize")
        for el in others:
            if isinstance(el.tag, str):
                self.warn(f"{where}: {_pretty(el.tag)} is not supported; ignored")
        return start, stop, step

    def check_units(self) -> None:
        for unit, where in self.unit_uses.items():
            if base_unit(unit, self.units) is None:
                self.warn(f"{where}: unit {unit!r} is defined neither in ssd:Units nor among "
                          "the common SI names (building_sway.cosim.units); it converts to "
                          "no other unit")


def parse_ssd(data: bytes, *, read_file=None, where: str = SSD_NAME) -> SystemDescription:
    """Parse the bytes of a ``SystemStructure.ssd`` (nested systems flattened).

    Parameters
    ----------
    data : bytes
        The XML document.
    read_file : callable, optional
        ``read_file(relative_path, what) -> bytes`` for external ``.ssv`` parameter files
        (raising ``SystemFileError`` naming ``what`` when the file is missing).
    where : str
        Name of the document in messages.

    Returns
    -------
    SystemDescription
        With :attr:`~SystemDescription.warnings` naming what was read but not implemented.

    Raises
    ------
    SystemFileError
        Malformed XML, not an SSP 1.0 system structure, an inconsistency, or a feature
        that is refused (see :mod:`building_sway.cosim.ssp`).
    """
    root = parse_xml(data, where)
    if root.tag != _q("ssd", "SystemStructureDescription"):
        raise SystemFileError(f"{where}: the root element is {root.tag!r}, not "
                              f"ssd:SystemStructureDescription in namespace {NS['ssd']}")
    version = root.get("version")
    if version is not None and not (version == "1.0" or version.startswith("1.0-")):
        raise SystemFileError(f"{where}: SSP version {version!r} is not supported (this "
                              "reader implements SSP 1.0)")

    def no_files(path, what):
        raise SystemFileError(f"{what}: external files cannot be read here")

    r = _Reader(read_file or no_files, where)
    r.tables(root, "ssd", where)
    r.unknown(root, where, (_q("ssd", "System"), _q("ssd", "Enumerations"),
                            _q("ssd", "Units"), _q("ssd", "DefaultExperiment")))
    system = root.find(_q("ssd", "System"))
    if system is None:
        raise SystemFileError(f"{where} has no ssd:System")
    raw = r.system(system, None)
    components, connections, to_system = flatten(raw, r.units, r.enumerations, r.warn)
    if not components:
        raise SystemFileError(f"{where}: the system has no components")
    start, stop, step = r.default_experiment(root)
    r.check_units()
    return SystemDescription(
        name=root.get("name", ""), system=raw.name, components=tuple(components),
        connections=tuple(connections), start_time=start, stop_time=stop, step=step,
        description=system.get("description", ""), units=dict(r.units),
        enumerations=dict(r.enumerations), connectors=tuple(raw.connectors),
        system_connections=tuple(to_system), warnings=tuple(r.warnings))
