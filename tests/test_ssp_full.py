"""SSP 1.0 in full (building_sway.cosim.ssp): every connector and parameter type, units and
their conversions, the transformations, nested systems flattened, external .ssv files, and
a warning (or a refusal) for every element the reader does not implement."""

from __future__ import annotations

import os
import zipfile

import pytest

from building_sway.cosim.ssp import (
    BaseUnit, BooleanMappingTransformation, ComponentSpec, ConnectionSpec, ConnectorSpec,
    EnumerationMappingTransformation, EnumerationType, IntegerMappingTransformation,
    LinearTransformation, ParameterValue, SystemDescription, parse_ssd, read_ssd, ssd_xml,
    write_ssp,
)
from building_sway.errors import SystemFileError
from test_cosim_helpers import small_fmus  # noqa: F401

SRC = "resources/Probe.fmu"
NSDECL = ('xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
          'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
          'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"')


# --- small XML builders ---------------------------------------------------------------------

def doc(system: str, tail: str = "") -> bytes:
    return (f'<ssd:SystemStructureDescription {NSDECL} version="1.0" name="n">{system}{tail}'
            '</ssd:SystemStructureDescription>').encode()


def connectors(*specs) -> str:
    """``(name, kind)`` or ``(name, kind, unit)`` Real connectors."""
    out = []
    for name, kind, *unit in specs:
        u = f' unit="{unit[0]}"' if unit and unit[0] else ""
        out.append(f'<ssd:Connector name="{name}" kind="{kind}"><ssc:Real{u}/></ssd:Connector>')
    return "<ssd:Connectors>" + "".join(out) + "</ssd:Connectors>"


def comp(name: str, *specs, inner: str = "") -> str:
    return (f'<ssd:Component name="{name}" source="{SRC}">{connectors(*specs) if specs else ""}'
            f'{inner}</ssd:Component>')


def conn(start: str, end: str, inner: str = "", **attrs) -> str:
    """A connection ``"elem.conn"`` -> ``"elem.conn"`` (``".conn"``: the system's own)."""
    (se, sc), (ee, ec) = start.split("."), end.split(".")
    a = (f'startElement="{se}" ' if se else "") + f'startConnector="{sc}" ' + \
        (f'endElement="{ee}" ' if ee else "") + f'endConnector="{ec}"'
    a += "".join(f' {k}="{v}"' for k, v in attrs.items())
    return f"<ssd:Connection {a}>{inner}</ssd:Connection>"


def system(name: str, elements: str, connections: str = "", head: str = "") -> str:
    return (f'<ssd:System name="{name}">{head}<ssd:Elements>{elements}</ssd:Elements>'
            + (f"<ssd:Connections>{connections}</ssd:Connections>" if connections else "")
            + "</ssd:System>")


def pset(body: str, name: str = "p") -> str:
    return (f'<ssv:ParameterSet version="1.0" name="{name}"><ssv:Parameters>{body}'
            '</ssv:Parameters></ssv:ParameterSet>')


def binding(body: str, **attrs) -> str:
    a = "".join(f' {k}="{v}"' for k, v in attrs.items())
    return (f"<ssd:ParameterBindings><ssd:ParameterBinding{a}><ssd:ParameterValues>"
            f"{pset(body)}</ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>")


def real(name: str, value, unit: str | None = None) -> str:
    u = f' unit="{unit}"' if unit else ""
    return f'<ssv:Parameter name="{name}"><ssv:Real value="{value}"{u}/></ssv:Parameter>'


def _schemas():
    import fmpy.ssp
    from lxml import etree

    folder = os.path.join(os.path.dirname(fmpy.ssp.__file__), "schema")
    return (etree.XMLSchema(file=os.path.join(folder, "SystemStructureDescription.xsd")),
            etree.XMLSchema(file=os.path.join(folder, "SystemStructureParameterValues.xsd")))


# --- a description of everything, round trip ---------------------------------------------------

def everything() -> SystemDescription:
    mode = EnumerationType((("off", 0), ("slow", 1), ("fast", 2)))
    a = ComponentSpec("a", SRC, connectors=(
        ConnectorSpec("y", "output", "Real", "mm"), ConnectorSpec("n", "output", "Integer"),
        ConnectorSpec("on", "output", "Boolean"), ConnectorSpec("txt", "output", "String"),
        ConnectorSpec("m", "output", "Enumeration", enumeration="Mode"),
        ConnectorSpec("blob", "output", "Binary", mime_type="application/x-osi"),
        ConnectorSpec("free", "input", "")),
        parameters=(ParameterValue("k", "Real", 0.5, unit="mm"),
                    ParameterValue("count", "Integer", -3), ParameterValue("flag", "Boolean", True),
                    ParameterValue("label", "String", "a <b> & 'c'"),
                    ParameterValue("speed", "Enumeration", "fast", enumeration="Mode"),
                    ParameterValue("raw", "Binary", b"\x00\xffab", mime_type="application/x-osi"),
                    ParameterValue("any", "Enumeration", "whatever")))
    b = ComponentSpec("b", SRC, connectors=(
        ConnectorSpec("u", "input", "Real", "m"), ConnectorSpec("n", "input", "Integer"),
        ConnectorSpec("on", "input", "Boolean"), ConnectorSpec("m", "input", "Enumeration",
                                                               enumeration="Mode")))
    return SystemDescription(
        name="n", system="s", components=(a, b), connections=(
            ConnectionSpec("a", "y", "b", "u", factor=2.0, offset=-1.0),
            ConnectionSpec("a", "n", "b", "n", IntegerMappingTransformation(((1, 2), (2, 1)))),
            ConnectionSpec("a", "on", "b", "on", BooleanMappingTransformation(((True, False),
                                                                               (False, True)))),
            ConnectionSpec("a", "m", "b", "m", EnumerationMappingTransformation(
                (("slow", "fast"),)), suppress_unit_conversion=True)),
        start_time=0.5, stop_time=3.0, step=0.125, description="all of it",
        units={"mm": BaseUnit(m=1, factor=1e-3), "degC": BaseUnit(K=1, offset=273.15)},
        enumerations={"Mode": mode},
        connectors=(ConnectorSpec("Y", "output", "Real", "m"),),
        system_connections=(ConnectionSpec("a", "y", "", "Y"),))


def test_everything_round_trips_and_is_schema_valid(tmp_path):
    from lxml import etree

    desc = everything()
    xml = ssd_xml(desc)
    ssd_schema, ssv_schema = _schemas()
    root = etree.fromstring(xml)
    assert ssd_schema.validate(root), ssd_schema.error_log
    for ps in root.iter("{http://ssp-standard.org/SSP1/SystemStructureParameterValues}"
                        "ParameterSet"):
        assert ssv_schema.validate(ps), ssv_schema.error_log
    back = parse_ssd(xml)
    assert back == desc and back.warnings == ()
    assert back.component("a").parameters[5].value == b"\x00\xffab"
    assert back.units["mm"] == BaseUnit(m=1, factor=1e-3)
    # the osp namespace is declared on the root (libcosim needs it there)
    assert b'xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations"' in \
        xml.split(b"<ssd:System ")[0]
    # archive and plain .ssd
    path = write_ssp(desc, tmp_path / "e.ssp")
    got, reader = read_ssd(path)
    reader.close()
    assert got == desc
    write_ssp(desc, tmp_path / "e.ssd")
    assert read_ssd(tmp_path / "e.ssd")[0] == desc


def test_connection_spec_keeps_factor_and_offset():
    c = ConnectionSpec("a", "y", "b", "u", factor=2.0, offset=-1.0)
    assert c.transformation == LinearTransformation(2.0, -1.0)
    assert (c.factor, c.offset) == (2.0, -1.0)
    assert ConnectionSpec("a", "y", "b", "u", factor=1.0) == ConnectionSpec("a", "y", "b", "u")
    plain = ConnectionSpec("a", "y", "b", "u")
    assert (plain.factor, plain.offset, plain.transformation) == (1.0, 0.0, None)
    mapped = ConnectionSpec("a", "n", "b", "n", IntegerMappingTransformation(((1, 2),)))
    with pytest.raises(SystemFileError, match=r"connection a.n -> b.n has an "
                                              r"ssc:IntegerMappingTransformation"):
        mapped.factor
    with pytest.raises(TypeError):
        ConnectionSpec("a", "y", "b", "u", LinearTransformation(2.0), factor=3.0)


# --- units ---------------------------------------------------------------------------------------

def test_units_table_read_and_conversion_order():
    """SSP 1.0: the unit conversion first, then the linear transformation."""
    units = ('<ssd:Units><ssc:Unit name="cm"><ssc:BaseUnit m="1" factor="0.01"/></ssc:Unit>'
             '<ssc:Unit name="F"><ssc:BaseUnit K="1" factor="0.5555555555555556" '
             'offset="255.3722222222222"/></ssc:Unit></ssd:Units>')
    body = system("s", comp("a", ("y", "output", "cm")) + comp("b", ("u", "input", "m")),
                  conn("a.y", "b.u", '<ssc:LinearTransformation factor="3" offset="1"/>'))
    desc = parse_ssd(doc(body, units))
    assert desc.units["F"].offset == pytest.approx(255.3722222222222)
    c = desc.connections[0]
    factor, offset = c.linear_map("cm", "m", desc.units)
    assert (factor, offset) == pytest.approx((0.03, 1.0))       # 3 * (0.01 x) + 1
    assert replace_suppress(c).linear_map("cm", "m", desc.units) == (3.0, 1.0)


def replace_suppress(c: ConnectionSpec) -> ConnectionSpec:
    return ConnectionSpec(c.start_element, c.start_connector, c.end_element, c.end_connector,
                          c.transformation, True)


def test_connection_of_different_dimensions_is_refused():
    body = system("s", comp("a", ("y", "output", "m")) + comp("b", ("u", "input", "s")),
                  conn("a.y", "b.u"))
    with pytest.raises(SystemFileError, match=r"connection a.y -> b.u: unit 'm' \(m\) cannot "
                                              r"be converted to 's'"):
        parse_ssd(doc(body))
    # suppressUnitConversion: the user says the values fit
    body = body.replace('endConnector="u"', 'endConnector="u" suppressUnitConversion="true"')
    assert parse_ssd(doc(body)).connections[0].suppress_unit_conversion


def test_unknown_unit_is_warned():
    body = system("s", comp("a", ("y", "output", "furlong")))
    desc = parse_ssd(doc(body))
    assert any("unit 'furlong' is defined neither in ssd:Units" in w and "connector 'y'" in w
               for w in desc.warnings)


# --- connector and parameter types ---------------------------------------------------------------

ENUMS = ('<ssd:Enumerations><ssc:Enumeration name="Mode"><ssc:Item name="off" value="0"/>'
         '<ssc:Item name="on" value="1"/></ssc:Enumeration></ssd:Enumerations>')


def test_enumeration_and_binary_connectors_and_values():
    cons = ('<ssd:Connectors><ssd:Connector name="m" kind="input"><ssc:Enumeration name="Mode"/>'
            '</ssd:Connector><ssd:Connector name="b" kind="output"><ssc:Binary/></ssd:Connector>'
            '</ssd:Connectors>')
    values = ('<ssv:Parameter name="m"><ssv:Enumeration value="on" name="Mode"/></ssv:Parameter>'
              '<ssv:Parameter name="blob"><ssv:Binary value="DEADbeef"/></ssv:Parameter>'
              '<ssv:Parameter name="i"><ssv:Integer value="7"/></ssv:Parameter>'
              '<ssv:Parameter name="t"><ssv:Boolean value="1"/></ssv:Parameter>'
              '<ssv:Parameter name="s"><ssv:String value="x y"/></ssv:Parameter>'
              + real("r", "2.5", "mm"))
    desc = parse_ssd(doc(system("s", comp("a", inner=cons + binding(values))), ENUMS))
    a = desc.component("a")
    assert a.connectors == (ConnectorSpec("m", "input", "Enumeration", enumeration="Mode"),
                            ConnectorSpec("b", "output", "Binary"))
    assert a.parameters == (ParameterValue("m", "Enumeration", "on", enumeration="Mode"),
                            ParameterValue("blob", "Binary", b"\xde\xad\xbe\xef"),
                            ParameterValue("i", "Integer", 7), ParameterValue("t", "Boolean", True),
                            ParameterValue("s", "String", "x y"),
                            ParameterValue("r", "Real", 2.5, unit="mm"))
    assert desc.enumerations["Mode"].value("on") == 1


@pytest.mark.parametrize("inner, tail, match", [
    ('<ssd:Connectors><ssd:Connector name="m" kind="input"><ssc:Enumeration name="Gear"/>'
     '</ssd:Connector></ssd:Connectors>', ENUMS,
     r"connector 'm' of component 'a' has type Enumeration 'Gear', which is not defined in "
     r"ssd:Enumerations \(defined: 'Mode'\)"),
    (binding('<ssv:Parameter name="m"><ssv:Enumeration value="half" name="Mode"/>'
             '</ssv:Parameter>'), ENUMS,
     r"parameter 'm' of component 'a' = 'half' is not an item of enumeration 'Mode' "
     r"\(items: 'off', 'on'\)"),
    (binding('<ssv:Parameter name="m"><ssv:Enumeration value="on" name="Gear"/>'
             '</ssv:Parameter>'), ENUMS, r"parameter 'm' of component 'a' names enumeration "
                                         r"'Gear', which is not defined"),
    (binding('<ssv:Parameter name="b"><ssv:Binary value="xyz"/></ssv:Parameter>'), "",
     r"parameter 'b' of component 'a' = 'xyz' is not hex-encoded binary"),
    (binding('<ssv:Parameter name="i"><ssv:Integer value="1.5"/></ssv:Parameter>'), "",
     r"parameter 'i' of component 'a' = '1.5' is invalid \(not an integer\)"),
    (binding(real("r", "fast")), "", r"parameter 'r' of component 'a' = 'fast' is invalid "
                                     r"\(not a number\)"),
    (binding(real("r", "1") + real("r", "2")), "", r"parameter 'r' is given more than once"),
])
def test_bad_types_and_values(inner, tail, match):
    with pytest.raises(SystemFileError, match=match):
        parse_ssd(doc(system("s", comp("a", inner=inner)), tail))


def test_later_binding_wins_and_prefix():
    two = ("<ssd:ParameterBindings>"
           f"<ssd:ParameterBinding><ssd:ParameterValues>{pset(real('k', 1) + real('x', 1))}"
           "</ssd:ParameterValues></ssd:ParameterBinding>"
           f'<ssd:ParameterBinding prefix="p_"><ssd:ParameterValues>{pset(real("k", 3))}'
           "</ssd:ParameterValues></ssd:ParameterBinding>"
           f"<ssd:ParameterBinding><ssd:ParameterValues>{pset(real('k', 2))}"
           "</ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>")
    a = parse_ssd(doc(system("s", comp("a", inner=two)))).component("a")
    assert [(p.name, p.value) for p in a.parameters] == [("k", 2.0), ("x", 1.0), ("p_k", 3.0)]


# --- external .ssv files -----------------------------------------------------------------------

SSV = (f'<ssv:ParameterSet {NSDECL} version="1.0" name="ext"><ssv:Parameters>{real("k", 4.5)}'
       '</ssv:Parameters></ssv:ParameterSet>')


def _with_ssv(source: str) -> bytes:
    bound = (f'<ssd:ParameterBindings><ssd:ParameterBinding source="{source}"/>'
             "</ssd:ParameterBindings>")
    return doc(system("s", comp("a", inner=bound)
                      + system("sub", comp("b", inner=bound))))


@pytest.mark.parametrize("layout", ["archive", "folder", "ssd"])
def test_external_ssv_from_archive_folder_and_plain_ssd(tmp_path, layout):
    ssd = _with_ssv("params/a.ssv")
    if layout == "archive":
        path = tmp_path / "s.ssp"
        with zipfile.ZipFile(path, "w") as z:
            z.writestr("SystemStructure.ssd", ssd)
            z.writestr("params/a.ssv", SSV)
    else:
        (tmp_path / "params").mkdir()
        (tmp_path / "params" / "a.ssv").write_text(SSV)
        name = "SystemStructure.ssd" if layout == "folder" else "other.ssd"
        (tmp_path / name).write_bytes(ssd)
        path = tmp_path if layout == "folder" else tmp_path / name
    desc, reader = read_ssd(path)
    assert desc.component("a").parameters == (ParameterValue("k", "Real", 4.5),)
    assert desc.component("sub.b").parameters == (ParameterValue("k", "Real", 4.5),)
    if layout == "archive":
        reader.close()
        with zipfile.ZipFile(path, "w") as z:
            z.writestr("SystemStructure.ssd", ssd)
    else:
        (tmp_path / "params" / "a.ssv").unlink()
    with pytest.raises(SystemFileError, match=r"parameter values 'params/a.ssv' of component "
                                              r"'a': file 'params/a.ssv' is missing"):
        read_ssd(path)


def test_ssv_brings_its_own_units():
    ssv = SSV.replace(real("k", 4.5), real("k", 4.5, "inch")).replace(
        "</ssv:Parameters>", '</ssv:Parameters><ssv:Units><ssc:Unit name="inch">'
        '<ssc:BaseUnit m="1" factor="0.0254"/></ssc:Unit></ssv:Units>')
    desc = parse_ssd(_with_ssv("a.ssv"), read_file=lambda rel, what: ssv.encode())
    assert desc.units["inch"].factor == 0.0254
    assert desc.component("a").parameters[0].unit == "inch"


# --- transformations ---------------------------------------------------------------------------

def _typed(name: str, kind: str, type_: str) -> str:
    extra = ' name="Mode"' if type_ == "Enumeration" else ""
    return (f'<ssd:Connector name="{name}" kind="{kind}"><ssc:{type_}{extra}/>'
            "</ssd:Connector>")


@pytest.mark.parametrize("type_, xml, expected", [
    ("Boolean", '<ssc:BooleanMappingTransformation><ssc:MapEntry source="true" target="false"/>'
                '<ssc:MapEntry source="false" target="true"/></ssc:BooleanMappingTransformation>',
     BooleanMappingTransformation(((True, False), (False, True)))),
    ("Integer", '<ssc:IntegerMappingTransformation><ssc:MapEntry source="1" target="-1"/>'
                "</ssc:IntegerMappingTransformation>", IntegerMappingTransformation(((1, -1),))),
    ("Enumeration", '<ssc:EnumerationMappingTransformation><ssc:MapEntry source="on" '
                    'target="off"/></ssc:EnumerationMappingTransformation>',
     EnumerationMappingTransformation((("on", "off"),))),
])
def test_mapping_transformations(type_, xml, expected):
    cons = lambda kind: f"<ssd:Connectors>{_typed('x', kind, type_)}</ssd:Connectors>"  # noqa: E731
    body = system("s", comp("a", inner=cons("output")) + comp("b", inner=cons("input")),
                  conn("a.x", "b.x", xml))
    desc = parse_ssd(doc(body, ENUMS))
    t = desc.connections[0].transformation
    assert t == expected
    source, target = expected.entries[0]
    assert t.apply(source) == target
    assert parse_ssd(ssd_xml(desc)) == desc


def test_mapping_keeps_unmapped_values_and_composes():
    m = IntegerMappingTransformation(((1, 2),))
    assert (m.apply(1), m.apply(5)) == (2, 5)
    both = m.then(IntegerMappingTransformation(((2, 3), (7, 8))))
    assert [both.apply(v) for v in (1, 2, 7, 9)] == [3, 3, 8, 9]
    assert m.then(LinearTransformation(2.0)) is None


@pytest.mark.parametrize("type_, xml, match", [
    ("Boolean", '<ssc:LinearTransformation factor="2"/>',
     r"ssc:LinearTransformation does not apply to Boolean connectors \(only to Real\)"),
    ("Integer", '<ssc:IntegerMappingTransformation><ssc:MapEntry source="1" target="2"/>'
                '<ssc:MapEntry source="1" target="3"/></ssc:IntegerMappingTransformation>',
     r"maps a source value twice"),
    ("Enumeration", '<ssc:EnumerationMappingTransformation><ssc:MapEntry source="on" '
                    'target="half"/></ssc:EnumerationMappingTransformation>',
     r"connection a.x -> b.x: ssc:EnumerationMappingTransformation maps 'on' to 'half', but "
     r"'half' is not an item of enumeration 'Mode'"),
    ("Boolean", '<ssc:BooleanMappingTransformation><ssc:MapEntry source="yes" target="true"/>'
                "</ssc:BooleanMappingTransformation>", r"'yes' is not a boolean"),
])
def test_bad_transformations(type_, xml, match):
    cons = lambda kind: f"<ssd:Connectors>{_typed('x', kind, type_)}</ssd:Connectors>"  # noqa: E731
    body = system("s", comp("a", inner=cons("output")) + comp("b", inner=cons("input")),
                  conn("a.x", "b.x", xml))
    with pytest.raises(SystemFileError, match=match):
        parse_ssd(doc(body, ENUMS))


# --- nested systems ----------------------------------------------------------------------------

def nested(lin1: str = "", lin2: str = "", sub_unit: str = "mm", end_unit: str = "m") -> bytes:
    """top: a, sub(b, inner(c)); a.y -> sub.x -> inner.x -> c.u and back c.y -> ... -> a.u."""
    inner = system("inner", comp("c", ("u", "input", end_unit), ("y", "output", "m")),
                   conn(".x", "c.u", lin2) + conn("c.y", ".z"),
                   head=connectors(("x", "input"), ("z", "output")))
    sub = system("sub", comp("b", ("u", "input")) + inner,
                 conn(".x", "inner.x") + conn("inner.z", ".z") + conn("inner.z", "b.u"),
                 head=connectors(("x", "input", sub_unit), ("z", "output")))
    top = system("top", comp("a", ("y", "output", end_unit), ("u", "input")) + sub,
                 conn("a.y", "sub.x", lin1) + conn("sub.z", "a.u"))
    return doc(top)


def test_nested_systems_are_flattened_with_path_names():
    desc = parse_ssd(nested())
    assert [c.name for c in desc.components] == ["a", "sub.b", "sub.inner.c"]
    assert [(c.start, c.end) for c in desc.connections] == [
        ("a.y", "sub.inner.c.u"), ("sub.inner.c.y", "sub.b.u"), ("sub.inner.c.y", "a.u")]
    assert all(c.transformation is None for c in desc.connections)
    assert desc.warnings == ()
    assert parse_ssd(ssd_xml(desc)) == desc


def test_nested_transformations_and_units_compose():
    lin = '<ssc:LinearTransformation factor="2" offset="1"/>'
    # a.y [m] -> (m -> mm, then 2x + 1) -> sub.x [mm] -> inner.x [?] -> (mm -> m) -> c.u [m]
    c = parse_ssd(nested(lin1=lin)).connections[0]
    assert c.start == "a.y" and c.end == "sub.inner.c.u" and c.suppress_unit_conversion
    assert (c.transformation.factor, c.transformation.offset) == pytest.approx((2.0, 1e-3))
    # a linear transformation on both hops of the chain, no units in between
    c = parse_ssd(nested(lin1=lin, lin2=lin, sub_unit="")).connections[0]
    assert (c.transformation.factor, c.transformation.offset) == pytest.approx((4.0, 3.0))


def test_nested_chain_that_cannot_be_composed_is_refused():
    """A transformation that acts on a value whose unit is unknown here (a.y undeclared)
    before it reaches the declared mm of sub.x: not one connection."""
    lin = '<ssc:LinearTransformation factor="2" offset="1"/>'
    bad = nested(lin1=lin, end_unit="")
    with pytest.raises(SystemFileError, match=r"connection a.y -> sub.inner.c.u \(through "
                                              r"sub.x, sub.inner.x\): its transformations and "
                                              r"unit conversions cannot be composed"):
        parse_ssd(bad)
    mixed = nested(lin1=lin, lin2='<ssc:IntegerMappingTransformation><ssc:MapEntry '
                                   'source="1" target="2"/></ssc:IntegerMappingTransformation>')
    with pytest.raises(SystemFileError, match=r"does not apply to Real connectors|cannot be "
                                              r"composed"):
        parse_ssd(mixed)


@pytest.mark.parametrize("connections, match", [
    (conn("a.y", "sub.x") + conn("b.y", "sub.x"),
     r"connector sub.x of system 'sub' is fed by 2 connections"),
    (conn("a.y", "sub.z"), r"connection a.y -> sub.z: both ends send data"),
    (conn("a.y", "sub.q"), r"connection a.y -> sub.q: system 'sub' has no connector 'q'"),
    (conn("a.y", "dict.x"), r"'dict' is an ssd:SignalDictionaryReference; connections through "
                            r"signal dictionaries are not supported"),
])
def test_bad_nested_connections(connections, match):
    sub = system("sub", comp("c", ("u", "input"), ("y", "output")),
                 conn(".x", "c.u") + conn("c.y", ".z"),
                 head=connectors(("x", "input"), ("z", "output")))
    elements = comp("a", ("y", "output")) + comp("b", ("y", "output")) + sub + \
        '<ssd:SignalDictionaryReference name="dict" dictionary="d"/>'
    with pytest.raises(SystemFileError, match=match):
        parse_ssd(doc(system("top", elements, connections)))


def test_system_connectors_and_system_bindings():
    """Top-level connectors: kept, a bound one feeds its value to the components, an
    unbound one and an unconnected one are warned about; system bindings by hierarchical
    name take precedence over the component's own."""
    sub = system("sub", comp("c", ("u", "input", "m"), ("k", "parameter"),
                             inner=binding(real("k", 1.0) + real("j", 5.0))),
                 conn(".x", "c.u", '<ssc:LinearTransformation factor="10"/>'),
                 head=connectors(("x", "input", "mm")) + binding(real("c.k", 2.0)))
    top = system("top", comp("a", ("u", "input")) + sub,
                 conn(".P", "sub.x") + conn(".free", "a.u"),
                 head=connectors(("P", "parameter", "cm"), ("free", "input"), ("idle", "input"))
                 + binding(real("P", 3.0) + real("sub.c.j", 6.0) + real("nothing", 0.0)))
    desc = parse_ssd(doc(top))
    c = desc.component("sub.c")
    values = {p.name: p for p in c.parameters}
    assert values["k"].value == 2.0 and values["j"].value == 6.0
    # P = 3 cm -> sub.x [mm]: 30 mm -> c.u [m]: 0.03 m, then factor 10: 0.3 m
    assert values["u"].value == pytest.approx(0.3) and values["u"].unit == "m"
    assert [p.name for p in desc.connectors] == ["P", "free", "idle"]
    assert [(s.start, s.end) for s in desc.system_connections] == [("P", "sub.c.u"),
                                                                   ("free", "a.u")]
    text = "\n".join(desc.warnings)
    assert "parameter 'nothing' of its parameter bindings matches no connector or element" \
        in text
    assert "connector 'idle' of the top-level system 'top' is connected to nothing" in text
    assert "connector 'free' of the top-level system 'top' has no value" in text and \
        "a.u keep their start values" in text
    assert not any("'P'" in w for w in desc.warnings)          # the bound one is not warned
    assert parse_ssd(ssd_xml(desc)) == desc


# --- unsupported elements ----------------------------------------------------------------------

def test_unsupported_elements_are_named_in_warnings():
    geometry = '<ssd:ElementGeometry x1="0" y1="0" x2="1" y2="1"/>'
    annotation = ('<ssd:Annotations><ssc:Annotation type="com.example.tool"><x/>'
                  "</ssc:Annotation></ssd:Annotations>")
    cons = ('<ssd:Connectors><ssd:Connector name="y" kind="output"><ssc:Real/>'
            '<ssd:ConnectorGeometry x="0" y="1"/></ssd:Connector></ssd:Connectors>')
    elements = (f'<ssd:Component name="a" source="{SRC}">{cons}{geometry}{annotation}'
                "</ssd:Component>" + comp("b", ("u", "input")))
    connection = conn("a.y", "b.u", '<ssd:ConnectionGeometry pointsX="1" pointsY="2"/>')
    top = (f'<ssd:System name="s"><ssd:Elements>{elements}</ssd:Elements><ssd:Connections>'
           f'{connection}</ssd:Connections><ssd:SignalDictionaries><ssd:SignalDictionary '
           'name="d"/></ssd:SignalDictionaries><ssd:GraphicalElements><ssd:Note x1="0" y1="0" '
           'x2="1" y2="1" text="hi"/></ssd:GraphicalElements><ssd:Frobnicate/></ssd:System>')
    desc = parse_ssd(doc(top, '<ssd:DefaultExperiment stopTime="1"><ssd:Annotations>'
                              '<ssc:Annotation type="org.other"/></ssd:Annotations>'
                              "</ssd:DefaultExperiment>"))
    expected = [
        "connector 'y' of component 'a': ssd:ConnectorGeometry is not supported",
        "component 'a': ssd:ElementGeometry is not supported",
        "component 'a': annotation of type 'com.example.tool' is not interpreted",
        "connection a.y -> b.u: ssd:ConnectionGeometry is not supported",
        "the top-level system 's': ssd:SignalDictionaries is not supported",
        "the top-level system 's': ssd:GraphicalElements is not supported",
        "the top-level system 's': ssd:Frobnicate is not supported",
        "ssd:DefaultExperiment: annotation of type 'org.other' is not interpreted"]
    for text in expected:
        assert any(text in w for w in desc.warnings), (text, desc.warnings)
    assert len(desc.warnings) == len(expected)
    assert desc.stop_time == 1.0 and len(desc.connections) == 1


def test_parameter_mapping_is_refused():
    mapping = ("<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>"
               f"{pset(real('k', 1))}</ssd:ParameterValues><ssd:ParameterMapping/>"
               "</ssd:ParameterBinding></ssd:ParameterBindings>")
    with pytest.raises(SystemFileError, match=r"component 'a': ssd:ParameterMapping is not "
                                              r"supported"):
        parse_ssd(doc(system("s", comp("a", inner=mapping))))


# --- the real loader --------------------------------------------------------------------------

@pytest.mark.fmu
def test_nested_system_loads_with_its_fmus(small_fmus, tmp_path):
    from building_sway.cosim.system import load_system

    lag = ("<ssd:Connectors>" + "".join(
        f'<ssd:Connector name="{n}" kind="{k}"><ssc:Real/></ssd:Connector>'
        for n, k in (("u", "input"), ("y", "output"))) + "</ssd:Connectors>")
    sub = system("sub", f'<ssd:Component name="b" source="{SRC}">{lag}</ssd:Component>',
                 conn(".x", "b.u") + conn("b.y", ".z"),
                 head=connectors(("x", "input"), ("z", "output")))
    top = system("top", f'<ssd:Component name="a" source="{SRC}">{lag}</ssd:Component>' + sub,
                 conn("a.y", "sub.x", '<ssc:LinearTransformation factor="2"/>')
                 + conn("sub.z", "a.u"))
    path = tmp_path / "nested.ssp"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("SystemStructure.ssd", doc(top))
        z.write(small_fmus["probe"], SRC)
    with load_system(path) as loaded:
        assert list(loaded.components) == ["a", "sub.b"]
        assert [(c.label, c.factor) for c in loaded.couplings] == [
            ("a.y -> sub.b.u", 2.0), ("sub.b.y -> a.u", 1.0)]
