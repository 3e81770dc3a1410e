"""The master with FMUs nobody here wrote: what a connection does to a value (SSP linear
transformation and unit conversion), direct-feedthrough loops reported for every algorithm,
unsupported SSP elements named, and bad input refused with one line naming the component
and the variable."""

from __future__ import annotations

import zipfile

import numpy as np
import pytest

from building_sway.cli import main
from building_sway.cosim.builder import SystemBuilder
from building_sway.cosim.master import MasterConfig, run_cosim
from building_sway.cosim.ssp import ConnectorSpec
from building_sway.cosim.system import load_system
from building_sway.errors import ParameterError, SystemFileError

from reference_fmus import fmu

pytestmark = pytest.mark.fmu


def _with_units(builder, comp, connector, unit):
    """Declare ``unit`` on a connector of a component already added."""
    i = next(k for k, c in enumerate(builder._components) if c.name == comp)
    spec = builder._components[i]
    conns = tuple(ConnectorSpec(c.name, c.kind, c.type, unit if c.name == connector
                                else c.unit, c.enumeration) for c in spec.connectors)
    from dataclasses import replace

    builder._components[i] = replace(spec, connectors=conns)


def test_linear_transformation_and_unit_conversion_on_a_connection(tmp_path):
    """x [km] -> 2 y + 1 [m]: SSP converts the unit first (x * 1000 m), then the linear
    transformation: y = 2000 x + 1, exactly (Dahlquist's x = 0.9^n is represented exactly
    enough that both sides round alike; checked to one ulp)."""
    b = SystemBuilder("units")
    b.add("src", fmu(2, "Dahlquist"))
    b.add("ft", fmu(2, "Feedthrough"))
    b.connect("src.x", "ft.Float64_continuous_input", factor=2.0, offset=1.0)
    _with_units(b, "src", "x", "km")
    _with_units(b, "ft", "Float64_continuous_input", "m")
    with load_system(b.write(tmp_path / "u.ssp")) as system:
        (c,) = system.couplings
        assert (c.factor, c.offset) == (2000.0, 1.0) and c.note == "unit km -> m"
        res = run_cosim(system, MasterConfig(step=0.1, t_end=1.0,
                                             record=("src.x", "ft.Float64_continuous_output"),
                                             algorithm="gauss-seidel"))
    x, y = res.value("src.x"), res.value("ft.Float64_continuous_output")
    np.testing.assert_allclose(y, 2.0 * (1000.0 * x) + 1.0, rtol=2.3e-16, atol=0)
    assert y[0] == 2001.0


def test_builder_connect_takes_factor_and_offset_as_connection_spec_does(tmp_path):
    """connect() and ConnectionSpec read factor/offset one way: factor 1 and offset 0 is no
    transformation (none written), and a transformation with a factor is refused."""
    from building_sway.cosim.ssp import LinearTransformation

    b = SystemBuilder("plain")
    b.add("src", fmu(2, "Dahlquist"))
    b.add("ft", fmu(2, "Feedthrough"))
    b.connect("src.x", "ft.Float64_continuous_input", factor=1.0, offset=0.0)
    with zipfile.ZipFile(b.write(tmp_path / "p.ssp")) as z:
        assert b"LinearTransformation" not in z.read("SystemStructure.ssd")
    with pytest.raises(TypeError, match="not both"):
        b.connect("src.x", "ft.Float64_continuous_input", factor=2.0,
                  transformation=LinearTransformation(3.0, 0.0))


def test_direct_feedthrough_loops_are_reported_for_jacobi_too(tmp_path):
    b = SystemBuilder("loop")
    b.add("a", fmu(3, "Feedthrough"))
    b.add("b", fmu(3, "Feedthrough"))
    b.connect("a.Float64_continuous_output", "b.Float64_continuous_input")
    b.connect("b.Float64_continuous_output", "a.Float64_continuous_input")
    with load_system(b.write(tmp_path / "loop.ssp")) as system:
        assert system.loops == (("a.Float64_continuous_input", "a.Float64_continuous_output",
                                 "b.Float64_continuous_input",
                                 "b.Float64_continuous_output"),)
        res = run_cosim(system, MasterConfig(step=0.1, t_end=0.3))
    note = [w for w in res.warnings if "direct-feedthrough loop" in w]
    assert note and "a.Float64_continuous_input -> a.Float64_continuous_output -> " \
        "b.Float64_continuous_input -> b.Float64_continuous_output -> " \
        "a.Float64_continuous_input" in note[0]
    # an FMU that lists no output dependencies depends on every input (FMI): Stair has no
    # inputs, so wiring it in makes no loop
    b2 = SystemBuilder("noloop")
    b2.add("s", fmu(3, "Stair"))
    b2.add("f", fmu(3, "Feedthrough"))
    b2.connect("s.counter", "f.Int32_input")
    with load_system(b2.write(tmp_path / "noloop.ssp")) as system:
        assert system.loops == ()


def test_an_unsupported_element_is_named_in_a_warning(tmp_path):
    b = SystemBuilder("warn")
    b.add("m", fmu(2, "Dahlquist"))
    path = b.write(tmp_path / "w.ssp")
    with zipfile.ZipFile(path) as z:
        files = {n: z.read(n) for n in z.namelist()}
    ssd = files["SystemStructure.ssd"].decode().replace(
        "</ssd:System>", "<ssd:SignalDictionaries/></ssd:System>")
    files["SystemStructure.ssd"] = ssd.encode()
    with zipfile.ZipFile(tmp_path / "w2.ssp", "w") as z:
        for n, data in files.items():
            z.writestr(n, data)
    with load_system(tmp_path / "w2.ssp") as system:
        res = run_cosim(system, MasterConfig(step=0.1, t_end=0.2))
    assert any("ssd:SignalDictionaries" in w for w in system.warnings)
    assert any("ssd:SignalDictionaries" in w for w in res.warnings)


def test_bad_input_is_one_line_naming_component_and_variable(tmp_path, capsys):
    # a connection of incompatible types
    b = SystemBuilder("bad")
    b.add("s", fmu(3, "Stair"))
    b.add("f", fmu(3, "Feedthrough"))
    b.connect("s.counter", "f.Boolean_input")
    with pytest.raises(SystemFileError, match=r"connection s.counter -> f.Boolean_input: type "
                                              r"mismatch, s.counter is Int32 but "
                                              r"f.Boolean_input is Boolean"):
        load_system(b.write(tmp_path / "types.ssp"))
    # an enumeration value that does not exist
    with pytest.raises(ParameterError, match=r"f.Enumeration_input = 'Option 3' is invalid "
                                             r"\(no such item\); valid range: an item of "
                                             r"enumeration 'Option'"):
        SystemBuilder("e").add("f", fmu(3, "Feedthrough"),
                               parameters={"Enumeration_input": "Option 3"})
    # an .ssv file missing
    b = SystemBuilder("ssv")
    b.add("m", fmu(2, "Dahlquist"))
    path = b.write(tmp_path / "ssv.ssp")
    with zipfile.ZipFile(path) as z:
        files = {n: z.read(n) for n in z.namelist()}
    ssd = files["SystemStructure.ssd"].decode()
    assert ssd.count("</ssd:Component>") == 1
    files["SystemStructure.ssd"] = ssd.replace(
        "</ssd:Component>", '<ssd:ParameterBindings><ssd:ParameterBinding '
        'source="resources/k.ssv"/></ssd:ParameterBindings></ssd:Component>').encode()
    with zipfile.ZipFile(tmp_path / "ssv2.ssp", "w") as z:
        for n, data in files.items():
            z.writestr(n, data)
    with pytest.raises(SystemFileError, match=r"component 'm'.*'resources/k.ssv' is missing"):
        load_system(tmp_path / "ssv2.ssp")
    # an FMI 3 FMU with neither co-simulation nor model exchange (Clocks: scheduled only)
    b = SystemBuilder("clocks")
    b.add("c", fmu(3, "Clocks"))
    code = main(["cosim", str(b.write(tmp_path / "c.ssp")), "--step", "0.1", "--t-end", "1",
                 "--output", str(tmp_path / "c.csv")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "component 'c'" in err and "neither a co-simulation nor a model-exchange" in err
    # a value that does not fit the variable's type, on the command line
    b = SystemBuilder("set")
    b.add("f", fmu(3, "Feedthrough"))
    code = main(["cosim", str(b.write(tmp_path / "s.ssp")), "--step", "0.1", "--t-end", "1",
                 "--set", "f.Int8_input=300", "--output", str(tmp_path / "s.csv")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "f.Int8_input = 300 is invalid" in err


def test_error_control_names_an_fmu_stepping_on_its_own_grid(tmp_path):
    """VanDerPol -> Feedthrough -> Feedthrough: VanDerPol integrates with its own fixed step
    of 0.01 s, so below it the coupling error stops falling with h. Global error control
    stops after its second attempt naming VanDerPol (the Feedthroughs only follow it),
    instead of halving h to the smallest step (the run the issue measured took 2.2 million
    FMU steps)."""
    b = SystemBuilder("chain")
    b.add("vdp", fmu(3, "VanDerPol"))
    b.add("ft1", fmu(3, "Feedthrough"))
    b.add("ft2", fmu(3, "Feedthrough"))
    b.connect("vdp.x0", "ft1.Float64_continuous_input")
    b.connect("ft1.Float64_continuous_output", "ft2.Float64_continuous_input")
    with load_system(b.write(tmp_path / "chain.ssp")) as system:
        res = run_cosim(system, MasterConfig(step=0.1, t_end=2.0, error_control=1e-4,
                                             error_estimate="global",
                                             record=("ft2.Float64_continuous_output",)))
    assert not res.success and res.n_fmu_steps < 20_000
    assert "component 'vdp': its outputs moved in only" in res.message
    assert "internal step of about 0.01 s" in res.message
    assert "fixedInternalStepSize = 0.01 s" in res.message
    assert "'ft1', 'ft2' follow it" in res.message


def test_error_control_on_a_single_fmu_says_what_it_cannot_see(tmp_path):
    b = SystemBuilder("one")
    b.add("m", fmu(2, "Dahlquist"))
    with load_system(b.write(tmp_path / "one.ssp")) as system:
        res = run_cosim(system, MasterConfig(step=0.1, t_end=1.0, error_control=1e-6,
                                             error_estimate="global"))
    assert res.success
    assert any("estimates the coupling error only" in w and "no connections" in w
               for w in res.warnings)


def test_an_fmu_ending_the_simulation_ends_the_command_with_exit_0(tmp_path, capsys):
    b = SystemBuilder("stairs")
    b.add("stair", fmu(2, "Stair"))
    b.add("ft", fmu(2, "Feedthrough"))
    b.connect("stair.counter", "ft.Int32_input")
    out = tmp_path / "stairs.csv"
    code = main(["cosim", str(b.write(tmp_path / "stairs.ssp")), "--step", "0.2", "--t-end",
                 "10", "--algorithm", "gauss-seidel", "--output", str(out)])
    printed = capsys.readouterr().out
    assert code == 0
    assert "component 'stair' asked to end the simulation at t = 9 s" in printed
    rows = out.read_text().splitlines()
    assert rows[0] == "time,stair.counter,ft.Float64_continuous_output," \
        "ft.Float64_discrete_output,ft.Int32_output,ft.Boolean_output,ft.String_output," \
        "ft.Enumeration_output"
    assert rows[-1].startswith("9,10,") and len(rows) == 1 + 46
