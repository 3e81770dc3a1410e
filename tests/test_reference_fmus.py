"""Every Reference FMU of the Modelica Association (FMI 2.0 and 3.0, co-simulation) run
alone through the master, against fmpy's own ``simulate_fmu`` at the same step (equal to
1e-12) and against the reference result each FMU carries.

The Reference FMUs' co-simulation steps a fixed internal solver step (forward Euler), and
their reference results come from that very solver, so a co-simulation at the FMU's own
step reproduces them (checked to 1e-12 on every column). Stair asks to end the simulation
at 9 s (FMI 2.0: fmi2Discard with fmi2Terminated; FMI 3.0: terminateSimulation): the run
ends there, successfully, recorded up to it. Feedthrough's inputs stay unconnected: they
keep their start values, with a warning naming them.
"""

from __future__ import annotations

import numpy as np
import pytest

from building_sway.cosim.master import MasterConfig, run_cosim
from building_sway.cosim.system import load_system

from reference_fmus import EXPERIMENTS, FMI2, FMI3, cell_value, fmu, reference, single

pytestmark = pytest.mark.fmu

CASES = [(2, n) for n in FMI2] + [(3, n) for n in FMI3]


def _fmpy_cs(path, stop, step):
    from fmpy import read_model_description, simulate_fmu

    md = read_model_description(str(path))
    outputs = [v.name for v in md.modelVariables if v.causality == "output"
               and getattr(v, "alias", None) is None and v.type not in ("String", "Binary")]
    return simulate_fmu(str(path), fmi_type="CoSimulation", stop_time=stop,
                        output_interval=step, output=outputs)


@pytest.mark.parametrize("version,name", CASES, ids=[f"fmi{v}-{n}" for v, n in CASES])
def test_cosimulation_equals_fmpy_and_the_reference(version, name, tmp_path):
    path = fmu(version, name)
    stop, step = EXPERIMENTS[name]
    with load_system(single(path, tmp_path)) as system:
        res = run_cosim(system, MasterConfig(step=step, t_end=stop))
        variables = system.components["m"].variables
    assert res.success, res.message
    ours = {label[2:]: res.value(label) for label in res.labels}
    # fmpy at the same step: every column it records equal to 1e-12, same times
    theirs = _fmpy_cs(path, stop, step)
    np.testing.assert_allclose(res.times, theirs["time"], rtol=0, atol=1e-12)
    for col in theirs.dtype.names[1:]:
        want = np.asarray(theirs[col], dtype=float).reshape(len(theirs), -1)
        got = np.column_stack([np.asarray(ours[c], dtype=float) for c in
                               ([col] if col in ours else [k for k in ours
                                                          if k.startswith(col + "[")])])
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12, err_msg=f"{name}.{col}")
    # the FMU's own reference result, at its times (the value after an event where a time
    # repeats), on every output it lists, strings and binaries included
    ref = reference(path)
    t_ref = np.array([float(x) for x in ref["time"]])
    for col, cells in ref.items():
        if col == "time" or col not in variables:  # FMI 2.0 lacks some FMI 3.0 types
            continue
        var = variables[col]
        for t, cell in zip(t_ref, cells):
            rows = np.nonzero(np.isclose(res.times, t, rtol=0, atol=1e-9))[0]
            if not rows.size:
                continue
            want = cell_value(cell, var)
            if var.shape:
                got = tuple(ours[f"{col}[{k}]"][rows[-1]] for k in range(var.size))
                np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * max(
                    1.0, np.max(np.abs(want))), err_msg=f"{name}.{col} at {t}")
            elif var.info.kind == "float":
                assert abs(ours[col][rows[-1]] - want) <= 1e-12 * max(1.0, abs(want)), (
                    name, col, t)
            else:
                assert ours[col][rows[-1]] == want, (name, col, t, ours[col][rows[-1]], want)
    if name == "Stair":
        assert res.t_reached == pytest.approx(9.0) and res.times[-1] == pytest.approx(9.0)
        assert "component 'm' asked to end the simulation at t = 9 s" in res.message
    if name == "Feedthrough":
        assert any("keep their start values" in w and "m.Float64_continuous_input" in w
                   for w in res.warnings)


def test_records_every_type_with_its_dtype(tmp_path):
    path = fmu(3, "Feedthrough")
    with load_system(single(path, tmp_path)) as system:
        res = run_cosim(system, MasterConfig(step=0.1, t_end=0.2))
    dt = res.data.dtype
    assert dt["m.Float32_continuous_output"] == np.float32
    assert dt["m.Int8_output"] == np.int8 and dt["m.UInt64_output"] == np.uint64
    assert dt["m.Boolean_output"] == np.bool_ and dt["m.Enumeration_output"] == np.int64
    assert res.value("m.String_output")[0] == "Set me!"
    assert res.value("m.Binary_output")[0] == b"foo"
    text = res.to_csv(tmp_path / "ft.csv").read_text().splitlines()
    header = text[0].split(",")
    first = dict(zip(header, text[1].split(",")))
    assert first["m.String_output"] == "Set me!" and first["m.Binary_output"] == "666f6f"
    assert first["m.Boolean_output"] == "0" and first["m.Enumeration_output"] == "1"


def test_state_space_arrays_are_recorded_per_element(tmp_path):
    path = fmu(3, "StateSpace")
    with load_system(single(path, tmp_path)) as system:
        res = run_cosim(system, MasterConfig(step=1.0, t_end=2.0))
    assert ("m.y[0]", "m.y[1]", "m.y[2]") == res.labels[:3]
    np.testing.assert_allclose([res.value(f"m.y[{k}]")[0] for k in range(3)], [1, 2, 3],
                               rtol=0, atol=0)
