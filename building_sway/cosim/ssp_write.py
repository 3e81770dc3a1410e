"""Writing a :class:`~building_sway.cosim.ssp_model.SystemDescription` as SSP 1.0:
``SystemStructure.ssd`` (:func:`ssd_xml`) and ``.ssp`` archives (:func:`write_ssp`).

Everything the reader reads is written, so that ``parse_ssd(ssd_xml(desc)) == desc``: the
connector types (with unit, enumeration name, MIME type), the top-level system's
connectors and its connections to components, the parameter values of every type (in one
``ssd:ParameterBinding`` per component), the transformations and
``suppressUnitConversion``, the enumeration and unit tables, the default experiment and
the fixed step (OSP's annotation, every namespace declared on the root for libcosim). The
document is valid against the SSP 1.0 schema (``SystemStructureDescription.xsd``; the inline
parameter sets against ``SystemStructureParameterValues.xsd``).
"""

from __future__ import annotations

import io
import os
import zipfile
from pathlib import Path
from typing import Mapping

from ..errors import SystemFileError
from ..results import atomic_write_bytes
from .ssp_model import qname as _q
from .ssp_model import (
    NS, SSD_NAME, TYPES, ConnectionSpec, ConnectorSpec, LinearTransformation, ParameterValue,
    SystemDescription,
)
from .ssp_parse import OSP_ANNOTATION
from .units import EXPONENTS

__all__ = ["ssd_xml", "write_ssp"]


def _text(value) -> str:
    """A value as XML Schema text (xs:boolean, xs:double, xs:int, xs:hexBinary)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, bytes):
        return value.hex().upper()
    return str(value)


def _value_text(p: ParameterValue) -> str:
    if p.type not in TYPES:
        raise SystemFileError(f"parameter {p.name!r} has type {p.type!r}; valid: "
                              + ", ".join(TYPES))
    caster = {"Real": float, "Integer": int, "Boolean": bool, "Binary": bytes}.get(p.type, str)
    return _text(caster(p.value))


def _connectors(parent, connectors: tuple[ConnectorSpec, ...]) -> None:
    from lxml.etree import SubElement as S

    if not connectors:
        return
    box = S(parent, _q("ssd", "Connectors"))
    for c in connectors:
        ce = S(box, _q("ssd", "Connector"), name=c.name, kind=c.kind)
        if not c.type:
            continue
        te = S(ce, _q("ssc", c.type))
        for attr, value in (("unit", c.unit), ("name", c.enumeration),
                            ("mime-type", c.mime_type)):
            if value is not None:
                te.set(attr, value)


def _parameters(parent, owner: str, values: tuple[ParameterValue, ...]) -> None:
    from lxml.etree import SubElement as S

    if not values:
        return
    binding = S(S(parent, _q("ssd", "ParameterBindings")), _q("ssd", "ParameterBinding"))
    pset = S(S(binding, _q("ssd", "ParameterValues")), _q("ssv", "ParameterSet"),
             version="1.0", name=f"{owner}_parameters")
    box = S(pset, _q("ssv", "Parameters"))
    for p in values:
        ve = S(S(box, _q("ssv", "Parameter"), name=p.name), _q("ssv", p.type),
               value=_value_text(p))
        for attr, value in (("unit", p.unit), ("name", p.enumeration),
                            ("mime-type", p.mime_type)):
            if value is not None:
                ve.set(attr, value)


def _connection(parent, c: ConnectionSpec) -> None:
    from lxml.etree import SubElement as S

    ce = S(parent, _q("ssd", "Connection"))
    for attr, value in (("startElement", c.start_element), ("startConnector", c.start_connector),
                        ("endElement", c.end_element), ("endConnector", c.end_connector)):
        if value:
            ce.set(attr, value)
    if c.suppress_unit_conversion:
        ce.set("suppressUnitConversion", "true")
    t = c.transformation
    if isinstance(t, LinearTransformation):
        S(ce, _q("ssc", "LinearTransformation"), factor=_text(float(t.factor)),
          offset=_text(float(t.offset)))
    elif t is not None:
        te = S(ce, _q("ssc", type(t).__name__))
        for source, target in t.entries:
            S(te, _q("ssc", "MapEntry"), source=_text(source), target=_text(target))


def _tables(root, desc: SystemDescription) -> None:
    from lxml.etree import SubElement as S

    if desc.enumerations:
        box = S(root, _q("ssd", "Enumerations"))
        for name, enum in desc.enumerations.items():
            ee = S(box, _q("ssc", "Enumeration"), name=name)
            for item, value in enum.items:
                S(ee, _q("ssc", "Item"), name=item, value=str(int(value)))
    if desc.units:
        box = S(root, _q("ssd", "Units"))
        for name, unit in desc.units.items():
            be = S(S(box, _q("ssc", "Unit"), name=name), _q("ssc", "BaseUnit"))
            for e in EXPONENTS:
                if getattr(unit, e):
                    be.set(e, str(int(getattr(unit, e))))
            if unit.factor != 1.0:
                be.set("factor", _text(float(unit.factor)))
            if unit.offset != 0.0:
                be.set("offset", _text(float(unit.offset)))


def ssd_xml(desc: SystemDescription) -> bytes:
    """The ``SystemStructure.ssd`` document of ``desc`` (UTF-8 XML, SSP 1.0).

    The communication step, when set, is written as OSP's ``FixedStepAlgorithm``
    annotation of the default experiment, which libcosim reads.
    """
    from lxml import etree

    S = etree.SubElement
    # libcosim reads the XML as a tree of prefixed names in which attributes are children:
    # every namespace is declared on the root (an xmlns attribute on osp:Algorithm would be
    # taken for an algorithm)
    prefixes = ("ssd", "ssc", "ssv") + (("osp",) if desc.step is not None else ())
    root = etree.Element(_q("ssd", "SystemStructureDescription"),
                         nsmap={k: NS[k] for k in prefixes}, version="1.0",
                         name=desc.name or desc.system, generationTool="building_sway.cosim.ssp")
    system = S(root, _q("ssd", "System"), name=desc.system or desc.name)
    if desc.description:
        system.set("description", desc.description)
    _connectors(system, desc.connectors)
    elements = S(system, _q("ssd", "Elements"))
    for comp in desc.components:
        el = S(elements, _q("ssd", "Component"), name=comp.name, type=comp.type,
               source=comp.source)
        if comp.implementation != "any":
            el.set("implementation", comp.implementation)
        _connectors(el, comp.connectors)
        _parameters(el, comp.name, comp.parameters)
    if desc.connections or desc.system_connections:
        box = S(system, _q("ssd", "Connections"))
        for c in desc.connections + desc.system_connections:
            _connection(box, c)
    _tables(root, desc)
    de = S(root, _q("ssd", "DefaultExperiment"), startTime=_text(float(desc.start_time)))
    if desc.stop_time is not None:
        de.set("stopTime", _text(float(desc.stop_time)))
    if desc.step is not None:
        ann = S(S(de, _q("ssd", "Annotations")), _q("ssc", "Annotation"), type=OSP_ANNOTATION)
        alg = S(ann, _q("osp", "Algorithm"))
        S(alg, _q("osp", "FixedStepAlgorithm"), baseStepSize=_text(float(desc.step)))
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def write_ssp(desc: SystemDescription, path: str | os.PathLike, *,
              files: Mapping[str, str | os.PathLike] | None = None) -> Path:
    """Write ``desc`` as an SSP archive (``.ssp``: a zip of ``SystemStructure.ssd`` and
    ``files``) or, for a path ending in ``.ssd``, as the XML file alone (atomically).

    Parameters
    ----------
    desc : SystemDescription
    path : path
        ``*.ssp`` (archive) or ``*.ssd`` (plain file; component sources must then be
        reachable relative to its folder).
    files : mapping, optional
        Archive member name (e.g. ``"resources/CableCar.fmu"``, as in the components'
        ``source``) -> local file to store under it. Archives only.

    Raises
    ------
    SystemFileError
        A file to embed is missing, or ``files`` is given for an ``.ssd``.
    """
    path = Path(path)
    xml = ssd_xml(desc)
    files = dict(files or {})
    if path.suffix.lower() == ".ssd":
        if files:
            raise SystemFileError(f"{path}: an .ssd file cannot embed files; write an .ssp")
        return atomic_write_bytes(path, xml)
    for member, local in files.items():
        if not Path(local).is_file():
            raise SystemFileError(f"file {str(local)!r} for archive member {member!r} does "
                                  "not exist")
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr(SSD_NAME, xml)
        for member, local in files.items():
            z.write(local, member)
    return atomic_write_bytes(path, buf.getvalue())
