"""SSP 1.0 system files: writing (schema-valid), reading back, and every inconsistency with
the FMUs reported as a SystemFileError naming the component and the variable."""

from __future__ import annotations

import os
import zipfile

import pytest

from building_sway.cosim.graph import gauss_seidel_order, strongly_connected_components
from building_sway.cosim.ssp import (
    ComponentSpec, ConnectionSpec, ConnectorSpec, ParameterValue, SystemDescription, parse_ssd,
    read_ssd, ssd_xml, write_ssp,
)
from building_sway.cosim.system import load_system
from building_sway.errors import SystemFileError
from test_cosim_helpers import lag_component, small_fmus, write_system  # noqa: F401

pytestmark = pytest.mark.fmu

SRC = "resources/Probe.fmu"


def _xsd():
    import fmpy.ssp
    from lxml import etree

    folder = os.path.join(os.path.dirname(fmpy.ssp.__file__), "schema")
    return etree.XMLSchema(file=os.path.join(folder, "SystemStructureDescription.xsd"))


def _pair(small_fmus, tmp_path, *, comps=None, conns=None, name="s.ssp", files=None, **kw):
    comps = comps if comps is not None else [lag_component("a", SRC, a=1.0),
                                             lag_component("b", SRC, a=2.0)]
    conns = conns if conns is not None else [("a", "y", "b", "u"), ("b", "y", "a", "u")]
    files = files if files is not None else {SRC: small_fmus["probe"]}
    return write_system(tmp_path / name, comps, conns, files, **kw)


# --- writing and reading --------------------------------------------------------------------

def test_written_ssd_is_schema_valid_and_reads_back(small_fmus, tmp_path):
    from lxml import etree

    comps = (lag_component("a", SRC, a=1.5, x0=0.25),
             ComponentSpec("b", SRC, connectors=(ConnectorSpec("u", "input", "Real", "m"),),
                           parameters=(ParameterValue("fail_status", "Integer", 4),)))
    desc = SystemDescription(
        name="n", system="s", components=comps,
        connections=(ConnectionSpec("a", "y", "b", "u", factor=2.0, offset=-1.0),
                     ConnectionSpec("b", "y", "a", "u")),
        start_time=0.5, stop_time=3.0, step=0.125, description="two")
    xml = ssd_xml(desc)
    schema = _xsd()
    assert schema.validate(etree.fromstring(xml)), schema.error_log
    back = parse_ssd(xml)
    assert back == desc
    path = write_ssp(desc, tmp_path / "s.ssp", files={SRC: small_fmus["probe"]})
    with zipfile.ZipFile(path) as z:
        assert sorted(z.namelist()) == sorted(["SystemStructure.ssd", SRC])
    desc2, reader = read_ssd(path)
    reader.close()
    assert desc2 == desc


def test_plain_ssd_folder_and_external_ssv(small_fmus, tmp_path):
    """An .ssd next to its FMU, with parameter values in an external .ssv file."""
    folder = tmp_path / "sys"
    (folder / "resources").mkdir(parents=True)
    (folder / SRC).write_bytes(small_fmus["probe"].read_bytes())
    ssd = ssd_xml(SystemDescription("n", "s", (lag_component("a", SRC),),
                                    stop_time=1.0, step=0.1)).decode()
    ssd = ssd.replace('</ssd:Component>', '<ssd:ParameterBindings><ssd:ParameterBinding '
                      'source="a.ssv"/></ssd:ParameterBindings></ssd:Component>')
    (folder / "SystemStructure.ssd").write_text(ssd)
    (folder / "a.ssv").write_text(
        '<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"'
        ' version="1.0" name="p"><ssv:Parameters><ssv:Parameter name="x0"><ssv:Real value="3.5"/>'
        '</ssv:Parameter></ssv:Parameters></ssv:ParameterSet>')
    with load_system(folder) as system:
        assert system.components["a"].parameters["x0"].value == 3.5
    with load_system(folder / "SystemStructure.ssd") as system:
        assert list(system.components) == ["a"]
    (folder / "a.ssv").unlink()
    with pytest.raises(SystemFileError, match=r"component 'a'.*'a.ssv' is missing"):
        load_system(folder)


# --- errors: files -------------------------------------------------------------------------

def test_missing_system_file(tmp_path):
    with pytest.raises(SystemFileError, match="does not exist"):
        load_system(tmp_path / "nothing.ssp")


def test_missing_fmu_file_names_component(small_fmus, tmp_path):
    path = _pair(small_fmus, tmp_path, files={})
    with pytest.raises(SystemFileError, match=r"component 'a': FMU file 'resources/Probe.fmu' "
                                              r"is missing"):
        load_system(path)


def test_archive_without_ssd(tmp_path):
    path = tmp_path / "x.ssp"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("other.txt", "x")
    with pytest.raises(SystemFileError, match="without SystemStructure.ssd"):
        load_system(path)


@pytest.mark.parametrize("text, match", [
    ("<not xml", "not well-formed XML"),
    ("<root/>", "not ssd:SystemStructureDescription"),
    ('<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/'
     'SystemStructureDescription" version="1.0" name="x"/>', "has no ssd:System"),
    ('<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/'
     'SystemStructureDescription" version="1.0" name="x"><ssd:System name="s"><ssd:Elements>'
     '<ssd:System name="inner"/></ssd:Elements></ssd:System>'
     '</ssd:SystemStructureDescription>', "the system has no components"),   # an empty sub-system
])
def test_malformed_ssd(text, match):
    with pytest.raises(SystemFileError, match=match):
        parse_ssd(text.encode())


def test_not_an_fmu_and_fmi3(small_fmus, tmp_path):
    bogus = tmp_path / "bogus.fmu"
    bogus.write_text("not a zip")
    with pytest.raises(SystemFileError, match=r"component 'a': 'resources/Probe.fmu' is not a "
                                              r"readable FMU"):
        load_system(_pair(small_fmus, tmp_path, files={SRC: bogus}))
    fmi3 = tmp_path / "fmi3.fmu"
    with zipfile.ZipFile(fmi3, "w") as z:
        z.writestr("modelDescription.xml", '<fmiModelDescription fmiVersion="3.0" '
                   'modelName="x" instantiationToken="t"><ScheduledExecution '
                   'modelIdentifier="x"/><ModelVariables><Float64 name="t" valueReference="0" '
                   'causality="independent" variability="continuous"/></ModelVariables>'
                   '<ModelStructure/></fmiModelDescription>')
    with pytest.raises(SystemFileError, match=r"component 'a': 'resources/Probe.fmu' \(FMI "
                                              r"3.0\) has neither a co-simulation nor a "
                                              r"model-exchange interface \(it has only "
                                              r"scheduled execution\)"):
        load_system(_pair(small_fmus, tmp_path, files={SRC: fmi3}, name="t.ssp"))
    fmi1 = tmp_path / "fmi1.fmu"
    with zipfile.ZipFile(fmi1, "w") as z:
        z.writestr("modelDescription.xml", '<fmiModelDescription fmiVersion="1.0" '
                   'modelName="x" guid="g" modelIdentifier="x"/>')
    with pytest.raises(SystemFileError, match=r"component 'a'.*FMI 1.0 FMU.*2.0 and 3.0"):
        load_system(_pair(small_fmus, tmp_path, files={SRC: fmi1}, name="t1.ssp"))


# --- errors: names, types, causalities -----------------------------------------------------------

def test_unknown_component_in_connection(small_fmus, tmp_path):
    path = _pair(small_fmus, tmp_path, conns=[("a", "y", "bb", "u"), ("b", "y", "a", "u")])
    with pytest.raises(SystemFileError, match=r"connection a.y -> bb.u: the system has no "
                                              r"component 'bb' \(did you mean 'b'\?\)"):
        load_system(path)


def test_unknown_variable_names_component_and_variable(small_fmus, tmp_path):
    comps = [lag_component("a", SRC, connectors=False), lag_component("b", SRC, connectors=False)]
    path = _pair(small_fmus, tmp_path, comps=comps, conns=[("a", "yy", "b", "u"),
                                                           ("b", "y", "a", "u")])
    with pytest.raises(SystemFileError, match=r"connection a.yy -> b.u: component 'a' \(Probe "
                                              r"FMU\) has no variable 'yy' \(did you mean 'y'"):
        load_system(path)


def test_connection_to_undeclared_connector(small_fmus, tmp_path):
    comps = [lag_component("a", SRC), lag_component("b", SRC)]
    path = _pair(small_fmus, tmp_path, comps=comps,
                 conns=[("a", "n_steps", "b", "u"), ("b", "y", "a", "u")])
    with pytest.raises(SystemFileError, match=r"component 'a' declares no connector 'n_steps'"):
        load_system(path)


def test_declared_connector_not_in_fmu(small_fmus, tmp_path):
    bad = ComponentSpec("a", SRC, connectors=(ConnectorSpec("w", "input", "Real"),))
    path = _pair(small_fmus, tmp_path, comps=[bad, lag_component("b", SRC)], conns=[])
    with pytest.raises(SystemFileError, match=r"connector 'w' of component 'a'.*no variable 'w'"):
        load_system(path)


@pytest.mark.parametrize("connector, match", [
    (ConnectorSpec("y", "input", "Real"), r"connector a.y is declared kind='input', but the FMU "
                                          r"variable has causality 'output'"),
    (ConnectorSpec("u", "input", "Integer"), r"connector a.u is declared Integer, but the FMU "
                                             r"variable is Real"),
])
def test_connector_kind_or_type_mismatch(small_fmus, tmp_path, connector, match):
    bad = ComponentSpec("a", SRC, connectors=(connector,))
    path = _pair(small_fmus, tmp_path, comps=[bad, lag_component("b", SRC)], conns=[])
    with pytest.raises(SystemFileError, match=match):
        load_system(path)


@pytest.mark.parametrize("conns, match", [
    ([("a", "u", "b", "u"), ("b", "y", "a", "u")],
     r"connection a.u -> b.u: a.u has causality 'input'; a connection must start at an output"),
    ([("a", "y", "b", "y"), ("b", "y", "a", "u")],
     r"connection a.y -> b.y: b.y has causality 'output'; a connection must end at an input"),
    ([("a", "n_steps", "b", "u"), ("b", "y", "a", "u")],
     r"connection a.n_steps -> b.u: type mismatch, a.n_steps is Integer but b.u is Real"),
    ([("a", "y", "b", "fail_status"), ("b", "y", "a", "u")],
     r"b.fail_status has causality 'parameter'; a connection must end at an input"),
])
def test_connection_causality_and_type(small_fmus, tmp_path, conns, match):
    comps = [lag_component("a", SRC, connectors=False), lag_component("b", SRC, connectors=False)]
    with pytest.raises(SystemFileError, match=match):
        load_system(_pair(small_fmus, tmp_path, comps=comps, conns=conns))


@pytest.mark.parametrize("value, match", [
    (ParameterValue("aa", "Real", 1.0), r"parameter value a.aa: component 'a' \(Probe FMU\) has "
                                        r"no variable 'aa' \(did you mean 'a'"),
    (ParameterValue("a", "Integer", 1), r"parameter value a.a is given as Integer, but the FMU "
                                        r"variable is Real"),
    (ParameterValue("y", "Real", 1.0), r"parameter value a.y: the FMU variable has causality "
                                       r"'output'"),
])
def test_bad_parameter_values(small_fmus, tmp_path, value, match):
    bad = ComponentSpec("a", SRC, connectors=(), parameters=(value,))
    path = _pair(small_fmus, tmp_path, comps=[bad, lag_component("b", SRC, connectors=False)])
    with pytest.raises(SystemFileError, match=match):
        load_system(path)


# --- errors: connections ------------------------------------------------------------------------

def test_duplicate_connection(small_fmus, tmp_path):
    conns = [("a", "y", "b", "u"), ("b", "y", "a", "u"), ("a", "y", "b", "u")]
    with pytest.raises(SystemFileError, match=r"duplicate connection a.y -> b.u"):
        load_system(_pair(small_fmus, tmp_path, conns=conns))


def test_input_connected_twice(small_fmus, tmp_path):
    comps = [lag_component("a", SRC), lag_component("b", SRC), lag_component("c", SRC)]
    conns = [("a", "y", "b", "u"), ("c", "y", "b", "u"), ("b", "y", "a", "u"),
             ("b", "y", "c", "u")]
    with pytest.raises(SystemFileError, match=r"input b.u is connected twice \(from a.y and c.y\)"):
        load_system(_pair(small_fmus, tmp_path, comps=comps, conns=conns))


def test_unconnected_input(small_fmus, tmp_path):
    path = _pair(small_fmus, tmp_path, conns=[("a", "y", "b", "u")])
    with pytest.raises(SystemFileError, match=r"input a.u is not connected and has no value in "
                                              r"the system file"):
        load_system(path, strict=True)
    with load_system(path) as system:  # SSP: it keeps its start value, with a warning
        assert len(system.couplings) == 1 and system.unconnected == ("a.u",)
        assert any("keep their start values: a.u" in w for w in system.warnings)
    # a value bound in the parameter bindings satisfies the input
    comps = [lag_component("a", SRC, u=0.5), lag_component("b", SRC)]
    with load_system(_pair(small_fmus, tmp_path, comps=comps, conns=[("a", "y", "b", "u")],
                           name="bound.ssp")) as system:
        assert system.components["a"].parameters["u"].value == 0.5


def test_input_both_connected_and_bound(small_fmus, tmp_path):
    comps = [lag_component("a", SRC, u=0.5), lag_component("b", SRC)]
    with pytest.raises(SystemFileError, match=r"input a.u is both connected \(from b.y\) and "
                                              r"given a value"):
        load_system(_pair(small_fmus, tmp_path, comps=comps))


def test_duplicate_component_name(small_fmus, tmp_path):
    comps = [lag_component("a", SRC), lag_component("a", SRC)]
    with pytest.raises(SystemFileError, match=r"component name 'a' is used more than once"):
        load_system(_pair(small_fmus, tmp_path, comps=comps, conns=[]))


# --- the connection graph -----------------------------------------------------------------------

def test_gauss_seidel_order_and_cycles():
    order, cycles = gauss_seidel_order(["c", "b", "a"], [("a", "b"), ("b", "c")])
    assert order == ("a", "b", "c") and cycles == ()
    order, cycles = gauss_seidel_order(["s", "c", "b", "a"],
                                       [("s", "b"), ("b", "c"), ("c", "b"), ("c", "a")])
    assert order == ("s", "c", "b", "a") and cycles == (("c", "b"),)
    _, cycles = gauss_seidel_order(["x", "y"], [("x", "x")])
    assert cycles == (("x",),)
    assert strongly_connected_components(["p", "q", "r"], [("r", "q")]) == [["p"], ["r"], ["q"]]
