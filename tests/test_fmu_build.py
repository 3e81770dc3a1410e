"""The built FMUs: validation, model description, bundle, build options."""

from __future__ import annotations

import math
import zipfile
from xml.etree.ElementTree import fromstring

import pytest
from fmpy.validation import validate_fmu

from building_sway.errors import FMUError, ParameterError
from building_sway.fmu import CATALOGUE, FMU_NAMES, FMUEntry, build_fmus
from building_sway.fmu.bundle import SLAVE_MODULES, _check_slave, entry_script
from building_sway.params import field_info
from test_fmu_helpers import FMU, Instance, fmus  # noqa: F401  (session fixture)

pytestmark = pytest.mark.fmu

CAR_GROUPS = ("building", "rope", "profile")


def _md(fmu):
    with zipfile.ZipFile(fmu.path) as z:
        return fromstring(z.read("modelDescription.xml"))


def _variables(root):
    return {sv.get("name"): sv for sv in root.find("ModelVariables").findall("ScalarVariable")}


@pytest.mark.parametrize("name", ["CableCar", "BuildingSway"])
@pytest.mark.slow
def test_validate_fmu_reports_no_problem(fmus, name):
    assert validate_fmu(str(fmus[name].path)) == []


@pytest.mark.parametrize("name", ["CableCar", "BuildingSway"])
def test_capabilities_are_the_true_ones(fmus, name):
    cs = _md(fmus[name]).find("CoSimulation").attrib
    assert cs["modelIdentifier"] == name
    assert cs["needsExecutionTool"] == "false"
    assert cs["canInterpolateInputs"] == "false"
    assert cs["canGetAndSetFMUstate"] == "true"  # tested in test_fmu_run.py
    assert cs["canSerializeFMUstate"] == "true"
    assert cs["canHandleVariableCommunicationStepSize"] == "true"
    assert cs.get("maxOutputDerivativeOrder", "0") == "0"


@pytest.mark.parametrize("name", ["CableCar", "BuildingSway"])
def test_default_experiment_is_the_papers_run(fmus, name):
    assert _md(fmus[name]).find("DefaultExperiment").attrib == \
        {"startTime": "0.0", "stopTime": "60.0", "stepSize": "0.01"}


def test_cable_car_parameters_are_the_dataclass_fields(fmus):
    variables = _variables(_md(fmus["CableCar"]))
    info = field_info()
    expected = [n for n, m in info.items() if m["group"] in CAR_GROUPS]
    params = [n for n, sv in variables.items() if sv.get("causality") == "parameter"]
    assert params == expected + ["max_substep"]
    for name in expected:
        sv, meta = variables[name], info[name]
        assert sv.get("variability") == "fixed" and sv.get("initial") == "exact"
        typed = sv[0]
        if meta["choices"] is not None:
            assert typed.tag == "String" and typed.get("start") == meta["default"]
        elif meta["integer"]:
            assert typed.tag == "Integer" and int(typed.get("start")) == meta["default"]
        else:
            assert typed.tag == "Real" and float(typed.get("start")) == meta["default"]
            assert typed.get("unit") == (None if meta["unit"] == "-" else meta["unit"])
        assert meta["doc"] in sv.get("description")


def test_building_sway_parameters(fmus):
    variables = _variables(_md(fmus["BuildingSway"]))
    info = field_info()
    params = [n for n, sv in variables.items() if sv.get("causality") == "parameter"]
    assert params == [n for n, m in info.items() if m["group"] == "sway"] + ["seed", "mode"]
    assert variables["seed"][0].tag == "Integer"
    assert variables["mode"][0].tag == "String"
    assert variables["mode"][0].get("start") == "harmonic"


def test_outputs_and_inputs(fmus):
    car = _variables(_md(fmus["CableCar"]))
    outputs = [n for n, sv in car.items() if sv.get("causality") == "output"]
    assert outputs == ["q1", "q1_dot", "uM", "uM_dot", "L", "v_mid", "omega1_hz", "tension_top"]
    inputs = [n for n, sv in car.items() if sv.get("causality") == "input"]
    assert inputs == ["v0", "v0_dot", "v0_ddot", "v0_dddot"]
    assert all(float(car[n][0].get("start")) == 0.0 for n in inputs)
    sway = _variables(_md(fmus["BuildingSway"]))
    assert [n for n, sv in sway.items() if sv.get("causality") == "output"] == \
        ["v0", "v0_dot", "v0_ddot", "v0_dddot", "X"]
    assert not [n for n, sv in sway.items() if sv.get("causality") == "input"]


@pytest.mark.parametrize("name", ["CableCar", "BuildingSway"])
def test_model_structure_is_complete(fmus, name):
    root = _md(fmus[name])
    variables = list(_variables(root).values())
    outputs = [i for i, sv in enumerate(variables, 1) if sv.get("causality") == "output"]
    structure = root.find("ModelStructure")
    out = structure.find("Outputs").findall("Unknown")
    assert [int(u.get("index")) for u in out] == outputs
    # no output depends directly on an input: no algebraic loop when coupled
    assert all(u.get("dependencies") == "" for u in out)
    init = structure.find("InitialUnknowns").findall("Unknown")
    assert [int(u.get("index")) for u in init] == outputs
    knowns = {i for i, sv in enumerate(variables, 1)
              if sv.get("causality") in ("parameter", "input")}
    for u in init:
        deps = [int(i) for i in u.get("dependencies").split()]
        assert deps == sorted(deps) and set(deps) <= knowns


def test_declared_initial_dependencies_cover_the_actual_ones(fmus):
    """Perturb every parameter and input at initialization: an output whose initial value
    changes must list that known in its InitialUnknowns dependencies."""
    fmu = fmus["CableCar"]
    root = _md(fmu)
    variables = list(_variables(root).values())
    names = [sv.get("name") for sv in variables]
    declared = {names[int(u.get("index")) - 1]: {names[int(i) - 1] for i in
                                                 u.get("dependencies").split()}
                for u in root.find("ModelStructure/InitialUnknowns").findall("Unknown")}
    outputs = list(declared)
    base = {"v0": 0.1}

    def initial(**change):
        inst = Instance(fmu, "deps")
        try:
            inst.initialize(**{**base, **change})
            return dict(zip(outputs, inst.get(*outputs)))
        finally:
            inst.free()

    ref = initial()
    changes = dict(building_height=250.0, sway_shape="paper", rope_mass_per_length=1.4,
                   rope_axial_stiffness=16e6, car_mass=520.0, rope_damping_ratio=0.05,
                   car_damping_ratio=0.05, gravity=9.8, initial_length=8.0,
                   final_length=200.0, travel_speed=3.0, acceleration=0.9, deceleration=0.9,
                   profile_kind="constant_speed", max_substep=0.001, v0=0.2, v0_dot=0.1,
                   v0_ddot=0.1, v0_dddot=0.1)
    assert set(changes) | {"n_modes"} == {n for n, sv in zip(names, variables)
                                         if sv.get("causality") in ("parameter", "input")}
    for known, value in changes.items():
        now = initial(**{known: value})
        for out in outputs:
            if now[out] != ref[out]:
                assert known in declared[out], (out, known)


def test_bundle_has_unique_module_names_and_the_shim(fmus):
    with zipfile.ZipFile(fmus["CableCar"].path) as z:
        names = z.namelist()
        module = z.read("resources/slavemodule.txt").decode().strip()
    assert module.startswith("cable_car_fmu_") and f"resources/{module}.py" in names
    tag = module.rsplit("_", 1)[1]
    assert f"resources/bsfmu_{tag}/model.py" in names
    assert f"resources/bsfmu_{tag}/cable_car_slave.py" in names
    assert "binaries/linux64/CableCar.so" in names
    assert "binaries/linux64/CableCar_pythonfmu.so" in names
    assert not [n for n in names if n.startswith("binaries/win")]
    with zipfile.ZipFile(fmus["BuildingSway"].path) as z:
        other = z.read("resources/slavemodule.txt").decode().strip()
    assert other == f"building_sway_fmu_{tag}"  # one bundle per build, distinct modules
    bundled = [n for n in names if n.startswith(f"resources/bsfmu_{tag}/")]
    for n in bundled:  # no absolute import of the host's building_sway survives
        with zipfile.ZipFile(fmus["CableCar"].path) as z:
            text = z.read(n).decode()
        assert "from building_sway" not in text and "import building_sway" not in text


def test_catalogue_drives_the_build(fmus):
    """Every catalogue entry is built, from an entry script generated for it (the one
    template) that imports the entry's slave from the build's package."""
    assert list(fmus) == list(FMU_NAMES) == [e.name for e in CATALOGUE]
    assert len({e.name for e in CATALOGUE}) == len({e.slave_module for e in CATALOGUE}) \
        == len(CATALOGUE)
    assert SLAVE_MODULES == ("slave_base",) + tuple(e.slave_module for e in CATALOGUE)
    for e in CATALOGUE:
        with zipfile.ZipFile(fmus[e.name].path) as z:
            module = z.read("resources/slavemodule.txt").decode().strip()
            script = z.read(f"resources/{module}.py").decode()
        tag = module.rsplit("_", 1)[1]
        assert module == f"{e.script_stem}_{tag}"
        assert script == entry_script(e, f"bsfmu_{tag}")
        assert f"{e.slave_class} = importlib.import_module(PACKAGE + \".{e.slave_module}\")" \
            in script
        assert _md(fmus[e.name]).get("modelName") == e.name


def test_catalogue_entries_are_checked():
    with pytest.raises(ValueError, match="_slave"):
        FMUEntry("Lag", "lag_model", "a first-order lag")
    with pytest.raises(ValueError, match="identifier"):
        FMUEntry("Lag FMU", "lag_slave", "a first-order lag")
    with pytest.raises(ValueError, match="one line"):
        FMUEntry("Lag", "lag_slave", 'a "lag"')
    lag = FMUEntry("Lag", "lag_slave", "a first-order lag")
    assert lag.slave_class == "Lag" and lag.script_stem == "lag_fmu"
    compile(entry_script(lag, "bsfmu_0123"), "lag_fmu_0123.py", "exec")
    _check_slave(lag, "class Lag(SlaveBase):\n    pass\n")
    with pytest.raises(FMUError, match="defines no class Lag"):
        _check_slave(lag, "class Other(SlaveBase):\n    pass\n")


@pytest.mark.slow
def test_n_modes_build_option(fmus, tmp_path):
    """A second build (N = 2) gets its own module and package names, so it runs in the same
    process as the session's N = 1 build, each with its own model."""
    paths = build_fmus(tmp_path, n_modes=2)
    assert validate_fmu(str(paths["CableCar"])) == []
    with zipfile.ZipFile(paths["CableCar"]) as z:
        root = fromstring(z.read("modelDescription.xml"))
    variables = _variables(root)
    assert [n for n, sv in variables.items() if sv.get("causality") == "output"][:6] == \
        ["q1", "q2", "q1_dot", "q2_dot", "uM", "uM_dot"]
    assert variables["n_modes"][0].get("start") == "2"
    two = FMU.load("CableCar", paths["CableCar"], tmp_path / "unzipped")
    assert two.md.guid != fmus["CableCar"].md.guid
    cars = [Instance(fmus["CableCar"], "n1"), Instance(two, "n2")]
    for car in cars:
        car.initialize()
    for k in range(20):
        for car in cars:
            car.set(v0_ddot=-0.3 * 1.5 ** 2 * math.sin(1.5 * k * 0.05))
            car.slave.doStep(k * 0.05, 0.05)
    q1_one, q1_two, q2 = cars[0].get("q1")[0], *cars[1].get("q1", "q2")
    assert q1_one != 0.0 and q2 != 0.0 and q1_two != q1_one
    for car in cars:
        car.free()
    with pytest.raises(ParameterError, match="n_modes"):
        build_fmus(tmp_path / "bad", n_modes=0)
