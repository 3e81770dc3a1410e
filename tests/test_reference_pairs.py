"""Systems of Reference FMUs through the master: Feedthrough wired to Feedthrough with every
variable type (FMI 2.0, FMI 3.0, and a mixed pair), Dahlquist -> Feedthrough, Stair ending
every system it is in, and libcosimpy (the Open Simulation Platform's master) on the FMI 2.0
systems.

What the exact answers are: Feedthrough's outputs equal its inputs at once (direct
feedthrough). With Gauss-Seidel the second Feedthrough steps after the first, so it gets
the values of the same communication point: every output of ft2 equals the same output of
ft1 at every recorded time. With Jacobi every input takes the outputs of the previous
communication point: ft2 at t_(n+1) equals ft1 at t_n (one step late), which is also what
libcosim's fixed-step algorithm does.
"""

from __future__ import annotations

import numpy as np
import pytest

from building_sway.cosim.builder import SystemBuilder
from building_sway.cosim.master import MasterConfig, run_cosim
from building_sway.cosim.system import load_system

from reference_fmus import fmu

pytestmark = pytest.mark.fmu

#: Feedthrough's value-carrying types, FMI 3.0, with constant values bound on ft1
FMI3_VALUES = {"Float32_discrete_input": ("Real", 0.25), "Int8_input": ("Integer", -7),
               "UInt8_input": ("Integer", 200), "Int16_input": ("Integer", -3000),
               "UInt16_input": ("Integer", 60000), "Boolean_input": ("Boolean", True),
               "String_input": ("String", "hello"), "Binary_input": ("Binary", b"\x01\x02"),
               "Enumeration_input": ("Enumeration", "Option 2")}
#: values beyond SSP 1.0's 32-bit ssv:Integer, set as run parameters (range-checked
#: against the FMU variable's own type)
FMI3_WIDE = {"UInt32_input": 4000000000, "Int64_input": -(2 ** 40), "UInt64_input": 2 ** 50}
FMI2_VALUES = {"Boolean_input": ("Boolean", True), "String_input": ("String", "hello"),
               "Enumeration_input": ("Enumeration", "Option 2")}
# Dahlquist's x drives the continuous float input, Stair's counter the 32-bit integer
DRIVEN = ("Float64_continuous_input", "Int32_input")


def _outputs(inputs):
    return [n.replace("_input", "_output") for n in inputs]


def _pair_system(folder, v1: int, v2: int, *, with_stair: bool = True, values=None,
                 types=None):
    """dahlquist (FMI v1) and stair (FMI v1) -> ft1 (FMI v1) -> ft2 (FMI v2), every common
    type of the two Feedthroughs wired ft1 -> ft2 (of SSP ``types`` only, if given);
    constants ``values`` bound on ft1."""
    if values is None:
        values = FMI3_VALUES if v1 == v2 == 3 else FMI2_VALUES
    b = SystemBuilder("pair", connector_types=types)
    b.add("dahlquist", fmu(v1, "Dahlquist"))
    if with_stair:
        b.add("stair", fmu(v1, "Stair"))
    b.add("ft1", fmu(v1, "Feedthrough"), parameters={n: v for n, (_, v) in values.items()})
    b.add("ft2", fmu(v2, "Feedthrough"))
    b.connect("dahlquist.x", "ft1.Float64_continuous_input")
    if with_stair:
        b.connect("stair.counter", "ft1.Int32_input")
    wired = list(FMI3_VALUES if v1 == v2 == 3 else FMI2_VALUES) + list(DRIVEN) + (
        list(FMI3_WIDE) if v1 == v2 == 3 else [])
    if types is not None:
        wired = [w for w in wired if w != "Enumeration_input"]
    for o, i in zip(_outputs(wired), wired):
        b.connect(f"ft1.{o}", f"ft2.{i}")
    return b.write(folder / f"pair{v1}{v2}{int(with_stair)}.ssp", stop_time=10.0,
                   step=0.1), wired


@pytest.mark.parametrize("v1,v2", [(2, 2), (3, 3), (3, 2)], ids=["fmi2", "fmi3", "mixed"])
def test_feedthrough_pairs_pass_every_type(tmp_path, v1, v2):
    path, wired = _pair_system(tmp_path, v1, v2)
    outs = _outputs(wired)
    record = tuple(f"{c}.{o}" for c in ("ft1", "ft2") for o in outs)
    wide = {f"ft1.{n}": v for n, v in FMI3_WIDE.items()} if v1 == v2 == 3 else {}
    with load_system(path) as system:
        gs = run_cosim(system, MasterConfig(step=0.1, t_end=10.0, record=record,
                                            algorithm="gauss-seidel"), parameters=wide)
        jac = run_cosim(system, MasterConfig(step=0.1, t_end=10.0, record=record),
                        parameters=wide)
    for res in (gs, jac):
        # Stair ends the whole system at 9 s, successfully, recorded up to it
        assert res.success and res.t_reached == pytest.approx(9.0), res.message
        assert "'stair' asked to end the simulation at t = 9 s" in res.message
        assert res.times[-1] == pytest.approx(9.0)
    for o in outs:
        a, b = gs.value(f"ft1.{o}"), gs.value(f"ft2.{o}")
        assert list(a) == list(b), o  # Gauss-Seidel: the same point, exactly
        a, b = jac.value(f"ft1.{o}"), jac.value(f"ft2.{o}")
        assert list(a[:-1]) == list(b[1:]), o  # Jacobi: one step late, exactly
    # the bound constants arrive as bound (typed, range-checked)
    values = FMI3_VALUES if v1 == v2 == 3 else FMI2_VALUES
    values = {**values, **{n: (None, v) for n, v in FMI3_WIDE.items()}} if v1 == v2 == 3 \
        else values
    for n, (_, v) in values.items():
        got = gs.value(f"ft2.{n.replace('_input', '_output')}")[-1]
        want = 2 if n == "Enumeration_input" else v
        assert got == pytest.approx(want) if isinstance(want, float) else got == want, n
    # the time-varying ones really vary: Dahlquist's decay and Stair's counter
    x = gs.value("ft2.Float64_continuous_output")
    np.testing.assert_allclose(x[:11], 0.9 ** np.arange(11), rtol=0, atol=1e-15)
    counter = gs.value("ft2.Int32_output")
    assert counter[0] == 1 and counter[-1] == 10 and np.all(np.diff(counter) >= 0)


def test_dahlquist_to_feedthrough_values_and_lag(tmp_path):
    path, _ = _pair_system(tmp_path, 2, 2, with_stair=False)
    rec = ("dahlquist.x", "ft1.Float64_continuous_output")
    with load_system(path) as system:
        jac = run_cosim(system, MasterConfig(step=0.1, t_end=10.0, record=rec))
        gs = run_cosim(system, MasterConfig(step=0.1, t_end=10.0, record=rec,
                                            algorithm="gauss-seidel"))
    x = 0.9 ** np.arange(101)  # Dahlquist's own Euler steps of 0.1 s, k = 1
    np.testing.assert_allclose(jac.value("dahlquist.x"), x, rtol=0, atol=1e-15)
    np.testing.assert_allclose(gs.value("ft1.Float64_continuous_output"), x, rtol=0,
                               atol=1e-15)
    np.testing.assert_allclose(jac.value("ft1.Float64_continuous_output")[1:], x[:-1],
                               rtol=0, atol=1e-15)


def _libcosim_run(path: str, names, step: float, n_steps: int, queue) -> None:
    """libcosimpy on ``path`` in a child process (it aborts the process on what it cannot
    read); puts ``{name: [values after each step]}`` or an error text on ``queue``."""
    try:
        from libcosimpy.CosimEnums import CosimVariableType
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimObserver import CosimObserver

        log_output_level(CosimLogLevel.ERROR)
        ex = CosimExecution.from_ssp_file(path, step_size=round(step * 1e9))
        obs = CosimObserver.create_last_value()
        ex.add_observer(obs)
        getters = {CosimVariableType.REAL: obs.last_real_values,
                   CosimVariableType.INTEGER: obs.last_integer_values,
                   CosimVariableType.BOOLEAN: obs.last_boolean_values,
                   CosimVariableType.STRING: obs.last_string_values}
        variables = {}
        for n in names:
            comp, var = n.split(".", 1)
            i = ex.slave_index_from_instance_name(comp)
            d = {v.name.decode(): v for v in ex.slave_variables(i)}[var]
            variables[n] = (i, d.reference, getters[CosimVariableType(d.type)])
        out = {n: [] for n in names}
        for _ in range(n_steps):
            assert ex.step()
            for n, (i, ref, get) in variables.items():
                v = get(i, [ref])[0]
                out[n].append(v.decode() if isinstance(v, bytes) else v)
        queue.put(out)
    except Exception as exc:  # noqa: BLE001 - reported to the parent
        queue.put(f"{type(exc).__name__}: {exc}")


def test_libcosimpy_agrees_on_the_fmi2_pair(tmp_path):
    """libcosim (fixed-step Jacobi with a one-step connection delay) on the same .ssp: the
    FMI 2.0 pair without Stair (libcosim treats Stair's termination as an error) gives the
    master's Jacobi result to round-off, every type libcosim transfers (Real, Integer,
    Boolean, String; it aborts on SSP enumeration connectors, so none is declared)."""
    pytest.importorskip("libcosimpy")
    import multiprocessing

    # libcosim reads ssv:Real, Integer, Boolean and String only: bind no enumeration here
    path, wired = _pair_system(tmp_path, 2, 2, with_stair=False, values={
        k: v for k, v in FMI2_VALUES.items() if v[0] != "Enumeration"},
        types=("Real", "Integer", "Boolean", "String"))
    names = ("dahlquist.x", "ft1.Float64_continuous_output", "ft2.Float64_continuous_output",
             "ft2.Int32_output", "ft2.Boolean_output", "ft2.String_output")
    with load_system(path) as system:
        ours = run_cosim(system, MasterConfig(step=0.1, t_end=5.0, record=names))
    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue()
    child = ctx.Process(target=_libcosim_run, args=(str(path), names, 0.1, 50, queue))
    child.start()
    child.join(120)
    assert child.exitcode == 0, f"libcosimpy exited with {child.exitcode}"
    theirs = queue.get(timeout=5)
    assert isinstance(theirs, dict), theirs
    for n in names:
        got = list(ours.value(n)[1:])
        if isinstance(got[0], (float, np.floating)):
            np.testing.assert_allclose(got, theirs[n], rtol=0, atol=1e-14, err_msg=n)
        else:
            assert [type(g)(t) if not isinstance(g, str) else t for g, t in
                    zip(got, theirs[n])] == got, n
