"""Model-exchange FMUs run by the master (building_sway.cosim.model_exchange) on the
Modelica Association Reference FMUs, FMI 2.0 and 3.0.

What the results are compared with (no expected number comes from this code):

* fmpy's ``simulate_fmu(fmi_type="ModelExchange")``, CVode at the same relative tolerance:
  both are CVODE BDF at rtol, but with different step histories (fmpy integrates through
  the output points, ours stops at every communication point), so their difference is the
  difference of two global errors, each a modest multiple of rtol times the size of the
  signal. The band is ``CVODE_BAND * rtol * max(1, max|y|)`` with CVODE_BAND = 1000
  (measured: about 200 on VanDerPol, whose limit cycle accumulates phase errors -- mostly
  fmpy's, whose CVode runs 500 steps per call through the output points: at rtol 1e-8 it
  is 3.4e-6 from a DOP853 run at 1e-12, ours 6e-8; up to 280 on Roberts' tiny y2, which
  both resolve only to the absolute tolerance; 25 on StateSpace, which grows like e^t; 23
  on BouncingBall; 11 on Dahlquist);
* the FMU's own reference CSV (``extra/org.fmi-standard.fmi-ls-ref/<Name>_out.csv``), which
  is the FMU's fixed-step forward-Euler result: ``integrator="euler"`` at the FMU's fixed
  step (``FIXED_SOLVER_STEP`` of the ``sources/config.h`` the FMU carries) must reproduce it
  to 1e-10 (relative to the size of the signal); CVode is only as close as Euler is to the
  exact solution, so it is checked with fmpy's ``validate_result`` bands (10 % of the range,
  20 samples wide);
* exact solutions where there are some: Dahlquist x0 exp(-k t), the BouncingBall's free
  fall between bounces.

The assets are found at ``BUILDING_SWAY_REFERENCE_FMUS`` or ``<repo>/../shared/reference-fmus``;
the module is skipped without them.
"""

from __future__ import annotations

import csv
import io
import os
import re
import zipfile
from contextlib import contextmanager
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from building_sway.cosim.master import MasterConfig, run_cosim
from building_sway.cosim.adapters import open_slave
from building_sway.cosim.slave import TERMINATED
from building_sway.cosim.ssp import ComponentSpec, ConnectionSpec, SystemDescription, write_ssp
from building_sway.cosim.system import load_system
from building_sway.errors import FMUError, ParameterError, SystemFileError


def _reference_dir() -> Path:
    env = os.environ.get("BUILDING_SWAY_REFERENCE_FMUS")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2] / "shared" / "reference-fmus"


REFERENCE_FMUS = _reference_dir()
pytestmark = [pytest.mark.fmu, pytest.mark.skipif(
    not (REFERENCE_FMUS / "fmi3").is_dir(),
    reason=f"the Reference FMUs are not at {REFERENCE_FMUS} (set BUILDING_SWAY_REFERENCE_FMUS "
           "to the folder holding fmi2/ and fmi3/)")]

RTOL = 1e-8  # CVode comparisons with fmpy
CVODE_BAND = 1000.0  # |ours - fmpy| <= CVODE_BAND * rtol * max|y| (see the module docstring)
EULER_BAND = 1e-10  # |Euler - reference CSV| <= EULER_BAND * max(1, max|y|)
CSV_MEMBER = "extra/org.fmi-standard.fmi-ls-ref/{}_out.csv"

# (version, name, communication step [s] = the reference CSV's grid, end time [s]); Clocks
# has no model exchange; Roberts' CSV is BouncingBall's (an asset defect): fmpy only
CASES = [(v, n, h, t1) for v in (2, 3) for n, h, t1 in (
    ("BouncingBall", 0.01, 3.0), ("Dahlquist", 0.1, 10.0), ("VanDerPol", 0.01, 20.0),
    ("Stair", 0.2, 10.0), ("Resource", 1.0, 1.0), ("Feedthrough", 0.1, 2.0))] + [
    (3, "StateSpace", 1.0, 10.0)]


def fmu_path(version: int, name: str) -> Path:
    return REFERENCE_FMUS / f"fmi{version}" / f"{name}.fmu"


def fixed_step(path: Path) -> float:
    """The FMU's own fixed solver step: FIXED_SOLVER_STEP of its sources/config.h."""
    text = zipfile.ZipFile(path).read("sources/config.h").decode()
    return float(re.search(r"#define\s+FIXED_SOLVER_STEP\s+(\S+)", text).group(1))


def reference_csv(path: Path, name: str) -> dict[str, np.ndarray]:
    """Numeric columns of the reference CSV: time, floats, ints, booleans (0/1); an array
    column ``"a b c"`` becomes ``name[0]``, ``name[1]``, ..."""
    rows = list(csv.reader(io.StringIO(zipfile.ZipFile(path).read(
        CSV_MEMBER.format(name)).decode())))
    out: dict[str, list] = {}
    for j, col in enumerate(rows[0]):
        cells = [r[j] for r in rows[1:]]
        parts = [c.split() for c in cells]
        try:
            if len(parts[0]) > 1:
                for k in range(len(parts[0])):
                    out[f"{col}[{k}]"] = [float(p[k]) for p in parts]
            elif all(c in ("true", "false") for c in cells):
                out[col] = [float(c == "true") for c in cells]
            else:
                out[col] = [float(c) for c in cells]
        except ValueError:  # strings and binaries
            continue
    return {k: np.array(v) for k, v in out.items()}


def me_system(tmp_path: Path, version: int, name: str, component: str = "m") -> Path:
    src = f"resources/{name}.fmu"
    desc = SystemDescription(name="me", system="me", components=(
        ComponentSpec(name=component, source=src),))
    return write_ssp(desc, tmp_path / f"{name}{version}.ssp",
                     files={src: fmu_path(version, name)})


def run_me(tmp_path: Path, version: int, name: str, step: float, t_end: float, **config):
    with load_system(me_system(tmp_path, version, name), interface="ModelExchange") as s:
        res = run_cosim(s, MasterConfig(step=step, t_end=t_end, **config))
    assert res.success, res.message
    return res


@contextmanager
def opened(component, options):
    """A slave of ``component`` (freed at the end)."""
    slave = open_slave(component, options)
    try:
        yield slave
    finally:
        slave.free()


def start(slave, t0: float = 0.0, t1: float = 10.0) -> None:
    """Setup, initialization, first event iteration: ready to step from t0."""
    slave.setup(t0, t1)
    slave.enter_initialization(t0)
    slave.exit_initialization(t0)


def numeric_columns(res, component: str = "m") -> dict[str, np.ndarray]:
    """Recorded numeric outputs by variable name (``y[0]`` for array elements)."""
    out = {}
    for label in res.labels:
        values = res.value(label)
        if values.dtype.kind in "fiub":
            out[label[len(component) + 1:]] = values.astype(float)
    return out


def fmpy_me(path: Path, step: float, t_end: float, rtol: float, **kwargs) -> dict:
    """fmpy's ME result (CVode unless ``solver`` is given) by variable name, arrays split."""
    from fmpy import simulate_fmu

    res = simulate_fmu(str(path), fmi_type="ModelExchange", start_time=0.0, stop_time=t_end,
                       output_interval=step, relative_tolerance=rtol, **kwargs)
    out = {"time": res["time"]}
    for name in res.dtype.names[1:]:
        col = res[name]
        if col.ndim > 1:
            for k in range(col.shape[1]):
                out[f"{name}[{k}]"] = col[:, k].astype(float)
        else:
            out[name] = col.astype(float)
    return out


def at(t: np.ndarray, y: np.ndarray, tq: np.ndarray) -> np.ndarray:
    """y at the times tq: at a time listed more than once (fmpy's rows before and after an
    event) the last value, elsewhere linear interpolation."""
    idx = np.clip(np.searchsorted(t, tq + 1e-9, side="right") - 1, 0, len(t) - 1)
    return np.where(np.abs(t[idx] - tq) < 1e-9, y[idx], np.interp(tq, t, y))


def max_differences(ours: dict, times: np.ndarray, other: dict) -> dict[str, tuple]:
    """name -> (max |ours - other| at our times, max |other|) for the shared outputs."""
    out = {}
    for name, y in ours.items():
        if name in other and name != "time":
            ref = at(other["time"], other[name], times)
            out[name] = (float(np.max(np.abs(y - ref))), float(np.max(np.abs(ref))))
    return out


def bounces(times: np.ndarray, h: np.ndarray, v: np.ndarray, g: float) -> np.ndarray:
    """Bounce times of a ball recorded on a grid: in each interval where v turns from
    negative to non-negative, the root of the free fall from the interval's start."""
    k = np.nonzero((v[:-1] < 0) & (v[1:] >= 0))[0]
    return times[k] + (-v[k] - np.sqrt(v[k] ** 2 - 2 * g * h[k])) / g


# --- 1 (a): every Reference FMU with model exchange, CVode, against fmpy's CVode -------------------

@pytest.mark.parametrize("version,name,step,t_end", CASES,
                         ids=[f"fmi{c[0]}-{c[1]}" for c in CASES])
def test_cvode_equals_fmpy_cvode(tmp_path, version, name, step, t_end):
    path = fmu_path(version, name)
    res = run_me(tmp_path, version, name, step, t_end, integrator="cvode",
                 integrator_rtol=RTOL)
    ours, times = numeric_columns(res), res.times
    assert ours, res.labels
    if name == "Stair":  # fmpy drops the value after the final event (t = 9 s): before it
        keep = times < res.t_reached
        ours, times = {k: v[keep] for k, v in ours.items()}, times[keep]
    diffs = max_differences(ours, times, fmpy_me(path, step, t_end, RTOL))
    assert set(diffs) == set(ours), (set(ours), set(diffs))
    for out, (d, scale) in diffs.items():
        assert d <= CVODE_BAND * RTOL * max(1.0, scale), (out, d, scale)


def test_stair_ends_at_9_s_with_success_naming_the_component(tmp_path):
    """Stair asks to terminate at its event at t = 9 s: the run ends there, successfully,
    after the event (the value 10, as in the reference CSV), in both versions."""
    for version in (2, 3):
        with load_system(me_system(tmp_path, version, "Stair", "stair"),
                         interface="ModelExchange") as s:
            res = run_cosim(s, MasterConfig(step=0.2, t_end=10.0))
        assert res.success, res.message
        assert res.t_reached == pytest.approx(9.0) and res.times[-1] == pytest.approx(9.0)
        assert "'stair'" in res.message and "end the simulation" in res.message
        ref = reference_csv(fmu_path(version, "Stair"), "Stair")
        np.testing.assert_array_equal(res.value("stair.counter"), ref["counter"])
        np.testing.assert_allclose(res.times, ref["time"], rtol=0, atol=1e-12)


# --- 1 (b): against the reference CSVs ------------------------------------------------------------

@pytest.mark.parametrize("version,name,step,t_end", CASES,
                         ids=[f"fmi{c[0]}-{c[1]}" for c in CASES])
def test_euler_at_the_fmus_fixed_step_reproduces_the_reference_csv(tmp_path, version, name,
                                                                   step, t_end):
    path = fmu_path(version, name)
    res = run_me(tmp_path, version, name, step, t_end, integrator="euler",
                 integrator_step=fixed_step(path))
    ref = reference_csv(path, name)
    n = len(res.times)
    np.testing.assert_allclose(res.times, ref["time"][:n], rtol=0, atol=1e-9)
    ours = numeric_columns(res)
    compared = 0
    for out, y in ours.items():
        if out in ref:
            compared += 1
            scale = max(1.0, float(np.max(np.abs(ref[out]))))
            np.testing.assert_allclose(y, ref[out][:n], rtol=0, atol=EULER_BAND * scale,
                                       err_msg=f"{name} {out}")
    assert compared == len(ours)


@pytest.mark.parametrize("version,name,step,t_end", [c for c in CASES if c[1] != "Stair"],
                         ids=[f"fmi{c[0]}-{c[1]}" for c in CASES if c[1] != "Stair"])
def test_cvode_within_validate_result_bands_of_the_reference_csv(tmp_path, version, name,
                                                                 step, t_end):
    from fmpy.util import validate_result

    path = fmu_path(version, name)
    res = run_me(tmp_path, version, name, step, t_end, integrator="cvode",
                 integrator_rtol=1e-6)
    ref = reference_csv(path, name)
    ours = numeric_columns(res)
    names = [n for n in ours if n in ref]
    assert names
    dtype = [("time", "f8")] + [(n, "f8") for n in names]
    result = np.array(list(zip(res.times, *[ours[n] for n in names])), dtype=dtype)
    reference = np.array(list(zip(ref["time"], *[ref[n] for n in names])), dtype=dtype)
    assert validate_result(result, reference) == 0.0


def exact_bounces(h0: float, g: float, e: float, v_min: float, t_end: float) -> np.ndarray:
    """Bounce times of the ideal ball (free fall from rest at h0, impact speed u, rebound
    e u, at rest once e u < v_min, as BouncingBall's eventUpdate)."""
    t, u, out = np.sqrt(2 * h0 / -g), np.sqrt(2 * h0 * -g), []
    while t <= t_end:
        out.append(t)
        if e * u < v_min:
            break
        t, u = t + 2 * e * u / -g, e * u
    return np.array(out)


@pytest.mark.parametrize("version", [2, 3])
def test_bouncing_ball_bounces_at_the_right_times(tmp_path, version):
    """The state events. CVode: the bounce times are the ideal ball's and fmpy's CVode
    event times (the rows fmpy records before and after each event). Euler at the FMU's
    1 ms: the reference's bounces, each one (the reference is Euler too: its bounces drift
    from the ideal ones by up to tens of milliseconds and it bounces once more before it
    rests, so only the first bounce is compared with CVode, within 2 Euler steps)."""
    path = fmu_path(version, "BouncingBall")
    start = {v.name: float(v.start) for v in _variables(path) if v.start is not None}
    g = start["g"]
    res = run_me(tmp_path, version, "BouncingBall", 0.01, 3.0, integrator_rtol=RTOL)
    ours = bounces(res.times, res.value("m.h"), res.value("m.v"), g)
    fm = fmpy_me(path, 0.01, 3.0, RTOL)
    events = np.unique(fm["time"][:-1][np.diff(fm["time"]) == 0])  # pre/post-event rows
    exact = exact_bounces(start["h"], g, start["e"], start["v_min"], 3.0)
    assert len(ours) == len(events) == len(exact) >= 5
    np.testing.assert_allclose(ours, events, rtol=0, atol=1e-6)
    np.testing.assert_allclose(ours, exact, rtol=0, atol=1e-6)

    euler = run_me(tmp_path, version, "BouncingBall", 0.01, 3.0, integrator="euler",
                   integrator_step=fixed_step(path))
    ref = reference_csv(path, "BouncingBall")
    theirs = bounces(ref["time"], ref["h"], ref["v"], g)
    mine = bounces(euler.times, euler.value("m.h"), euler.value("m.v"), g)
    assert len(theirs) >= 5
    np.testing.assert_allclose(mine, theirs, rtol=0, atol=1e-9)
    assert abs(ours[0] - theirs[0]) <= 2 * fixed_step(path)


def _variables(path: Path):
    from fmpy import read_model_description

    md = read_model_description(str(path))
    return [v for v in md.modelVariables if v.alias is None]


@pytest.mark.parametrize("version", [2, 3])
def test_dahlquist_cvode_equals_the_exact_solution(tmp_path, version):
    path = fmu_path(version, "Dahlquist")
    start = {v.name: float(v.start) for v in _variables(path) if v.start is not None}
    res = run_me(tmp_path, version, "Dahlquist", 0.1, 10.0, integrator_rtol=RTOL)
    exact = start["x"] * np.exp(-start["k"] * res.times)
    np.testing.assert_allclose(res.value("m.x"), exact, rtol=0, atol=100 * RTOL)


@pytest.mark.parametrize("integrator", ["cvode", "BDF"])
def test_roberts_stiff_equals_fmpy(tmp_path, integrator):
    """Roberts (stiff, FMI 3.0): no valid reference CSV, so against fmpy's CVode."""
    path = fmu_path(3, "Roberts")
    rtol, step, t_end = 1e-6, 1.0, 40.0
    res = run_me(tmp_path, 3, "Roberts", step, t_end, integrator=integrator,
                 integrator_rtol=rtol)
    ours = numeric_columns(res)
    diffs = max_differences(ours, res.times, fmpy_me(path, step, t_end, rtol))
    assert set(diffs) == {"y1", "y2", "y3"}
    for out, (d, scale) in diffs.items():
        assert d <= CVODE_BAND * rtol * scale, (out, d, scale)


@pytest.mark.parametrize("method", ["RK45", "DOP853", "Radau", "LSODA"])
def test_scipy_methods_on_vanderpol_and_the_bouncing_ball(tmp_path, method):
    """solve_ivp methods with event functions on the indicators: close to fmpy's CVode."""
    for name, t_end in (("VanDerPol", 5.0), ("BouncingBall", 3.0)):
        path = fmu_path(3, name)
        res = run_me(tmp_path, 3, name, 0.01, t_end, integrator=method, integrator_rtol=RTOL)
        diffs = max_differences(numeric_columns(res), res.times,
                                fmpy_me(path, 0.01, t_end, RTOL))
        for out, (d, scale) in diffs.items():
            assert d <= CVODE_BAND * RTOL * max(1.0, scale), (name, out, d)


# --- 2: model exchange and co-simulation in one system ------------------------------------------------

def test_me_and_cs_in_one_system(tmp_path):
    """FMI 2.0 Dahlquist (co-simulation) feeds the continuous and the discrete Float64 input
    of an FMI 3.0 Feedthrough (model exchange: a continuous input is set, a discrete one is
    an input event), FMI 3.0 Stair (co-simulation) its Int32 input (a typed link; FMI 3.0
    allows fmi3SetInt32 only in event mode); an FMI 3.0 VanDerPol runs in model exchange
    beside them. Each equals what it gives alone (Dahlquist: its reference CSV; VanDerPol:
    fmpy), and the Feedthrough outputs are their sources' outputs of the previous
    communication point (Jacobi)."""
    files = {"resources/Dahlquist.fmu": fmu_path(2, "Dahlquist"),
             "resources/Feedthrough.fmu": fmu_path(3, "Feedthrough"),
             "resources/VanDerPol.fmu": fmu_path(3, "VanDerPol"),
             "resources/Stair.fmu": fmu_path(3, "Stair")}
    desc = SystemDescription(name="mixed", system="mixed", components=(
        ComponentSpec("dq", "resources/Dahlquist.fmu"),
        ComponentSpec("ft", "resources/Feedthrough.fmu"),
        ComponentSpec("vdp", "resources/VanDerPol.fmu"),
        ComponentSpec("stair", "resources/Stair.fmu")), connections=(
        ConnectionSpec("dq", "x", "ft", "Float64_continuous_input"),
        ConnectionSpec("dq", "x", "ft", "Float64_discrete_input"),
        ConnectionSpec("stair", "counter", "ft", "Int32_input")))
    path = write_ssp(desc, tmp_path / "mixed.ssp", files=files)
    step, t_end = 0.1, 5.0
    record = ("dq.x", "ft.Float64_continuous_output", "ft.Float64_discrete_output",
              "vdp.x0", "vdp.x1", "stair.counter", "ft.Int32_output")
    with load_system(path, interface={"dq": "CoSimulation", "ft": "ModelExchange",
                                      "vdp": "ModelExchange", "stair": "CoSimulation"}) as s:
        assert [c.interface for c in s.components.values()] == [
            "CoSimulation", "ModelExchange", "ModelExchange", "CoSimulation"]
        res = run_cosim(s, MasterConfig(step=step, t_end=t_end, integrator_rtol=RTOL,
                                        record=record))
    assert res.success, res.message
    x = res.value("dq.x")
    ref = reference_csv(fmu_path(2, "Dahlquist"), "Dahlquist")
    np.testing.assert_allclose(x, ref["x"][:len(x)], rtol=0, atol=1e-15)
    for out in ("ft.Float64_continuous_output", "ft.Float64_discrete_output"):
        np.testing.assert_array_equal(res.value(out)[1:], x[:-1])
    counter = res.value("stair.counter")
    assert len(set(counter)) >= 5  # it counted
    np.testing.assert_array_equal(res.value("ft.Int32_output")[1:], counter[:-1])
    diffs = max_differences({"x0": res.value("vdp.x0"), "x1": res.value("vdp.x1")},
                            res.times, fmpy_me(fmu_path(3, "VanDerPol"), step, t_end, RTOL))
    for out, (d, scale) in diffs.items():
        assert d <= CVODE_BAND * RTOL * scale, (out, d)


# --- 3: rollback through the FMU state -------------------------------------------------------------

@pytest.mark.parametrize("version", [2, 3])
def test_error_control_restores_the_states(tmp_path, version):
    """Step doubling saves, restores and repeats every step: with the FMU and integrator
    states really restored, the result equals a fixed-step run (and fmpy) to the
    integrator's tolerance; trial steps were taken."""
    name, step, t_end = "VanDerPol", 0.5, 10.0
    fixed = run_me(tmp_path, version, name, step, t_end, integrator_rtol=RTOL)
    res = run_me(tmp_path, version, name, step, t_end, integrator_rtol=RTOL,
                 error_control=1e-6)
    assert res.n_fmu_steps >= 3 * res.n_steps  # one big, two half steps each
    fm = fmpy_me(fmu_path(version, name), step, t_end, RTOL)
    for out in ("x0", "x1"):
        y = res.value(f"m.{out}")
        np.testing.assert_allclose(y, fixed.value(f"m.{out}"), rtol=0,
                                   atol=CVODE_BAND * RTOL * np.max(np.abs(y)))
        np.testing.assert_allclose(y, at(fm["time"], fm[out], res.times), rtol=0,
                                   atol=CVODE_BAND * RTOL * np.max(np.abs(y)))


@pytest.mark.parametrize("version", [2, 3])
def test_state_restores_fmu_and_integrator_exactly(tmp_path, version):
    """On the slave: save at t = 0.4 s, step the bouncing ball past its first bounce,
    restore and step again: Euler (no history) repeats itself bit for bit, CVode (restarted
    from the restored states) to its tolerance."""
    with load_system(me_system(tmp_path, version, "BouncingBall"),
                     interface="ModelExchange") as s:
        comp = s.components["m"]
        for integrator, tol in (("euler", 0.0), ("cvode", 1e-6)):
            cfg = SimpleNamespace(integrator=integrator, integrator_rtol=1e-9,
                                  integrator_atol=None, integrator_step=1e-3)
            with opened(comp, cfg) as slave:
                start(slave, 0.0, 3.0)
                step = slave.stepper(0)
                t, h = 0.0, 0.05
                for _ in range(8):
                    assert step(t, h) == 0
                    t += h
                saved = slave.get_state(t)
                runs = []
                for _ in range(2):
                    values = []
                    for k in range(10):
                        assert step(t + k * h, h) == 0
                        values.append(slave.get_values(["h", "v"]))
                    runs.append(np.array(values))
                    slave.set_state(saved, t)
                slave.free_state(saved)
                np.testing.assert_allclose(runs[1], runs[0], rtol=0, atol=tol)
                assert np.any(runs[0][:, 1] > 0)  # the bounce happened in between


@pytest.mark.parametrize("version", [2, 3])
def test_only_a_changed_discrete_input_makes_an_input_event(tmp_path, version):
    """Feedthrough's continuous and discrete Float64 inputs set in one call: a change of the
    continuous one alone needs no event, of the discrete one exactly one, and the same
    values again none; the outputs follow (Feedthrough: output = input)."""
    from ctypes import c_double, c_uint

    with load_system(me_system(tmp_path, version, "Feedthrough"),
                     interface="ModelExchange") as s:
        comp = s.components["m"]
        names = ["Float64_continuous_input", "Float64_discrete_input"]
        vrs = (c_uint * 2)(*[comp.variables[n].vr for n in names])
        values = np.zeros(2)
        buf = (c_double * 2).from_buffer(values)
        with opened(comp, None) as slave:
            fn, args = slave.float_writer(vrs, 2, buf)
            slave.setup(0.0, 2.0)
            slave.enter_initialization(0.0)
            values[:] = 1.0, 0.0
            assert fn(*args) == 0  # in initialization mode: no event
            slave.exit_initialization(0.0)
            events = []
            enter = slave._enter_event
            slave._enter_event = lambda: (events.append(slave._time), enter())[1]
            step = slave.stepper(1)
            for k, (cont, disc) in enumerate([(1.0, 0.0), (2.0, 0.0), (2.0, 5.0),
                                               (2.0, 5.0), (3.0, 5.0), (3.0, 6.0)]):
                values[:] = cont, disc
                assert fn(*args) == 0, (slave.SET_FLOAT, slave.messages)
                assert step(0.1 * k, 0.1) == 0
                out = slave.get_values(["Float64_continuous_output",
                                        "Float64_discrete_output"])
                assert tuple(out) == (cont, disc), k
    assert events == pytest.approx([0.2, 0.5])  # the two changes of the discrete input


# --- 4: bad input ----------------------------------------------------------------------------

def test_bad_integrator_settings():
    with pytest.raises(ParameterError, match="integrator_step"):
        MasterConfig(step=0.1, t_end=1.0, integrator="euler")
    with pytest.raises(ParameterError, match="integrator = 'rk4'.*cvode"):
        MasterConfig(step=0.1, t_end=1.0, integrator="rk4")


def test_bad_integrator_settings_reach_the_slave(tmp_path):
    """The slave checks its options itself (they need not come from a MasterConfig)."""
    with load_system(me_system(tmp_path, 3, "Dahlquist"), interface="ModelExchange") as s:
        comp = s.components["m"]
        with pytest.raises(ParameterError, match="integrator = 'rk4'"):
            open_slave(comp, SimpleNamespace(integrator="rk4"))
        with pytest.raises(ParameterError, match="integrator_step"):
            open_slave(comp, SimpleNamespace(integrator="euler"))


def test_fmu_without_model_exchange_is_refused(tmp_path):
    """Clocks (FMI 3.0) has only scheduled execution: asked for model exchange, the system
    says so, naming the component."""
    src = "resources/Clocks.fmu"
    desc = SystemDescription(name="c", system="c", components=(ComponentSpec("clk", src),))
    path = write_ssp(desc, tmp_path / "clocks.ssp", files={src: fmu_path(3, "Clocks")})
    with pytest.raises(SystemFileError, match=r"component 'clk'.*neither a co-simulation "
                                              r"nor a model-exchange interface.*scheduled"):
        load_system(path, interface="ModelExchange")


def test_termination_in_the_initial_event_iteration_is_an_error(tmp_path):
    """Stair started at t = 1 s (its first time event) with counter = 9 counts to 10 and asks
    to terminate in its first event iteration: a clear FMUError naming the component and
    the FMI function."""
    for version in (2, 3):
        with load_system(me_system(tmp_path, version, "Stair", "stair"),
                         interface="ModelExchange") as s:
            with opened(s.components["stair"], MasterConfig(step=0.2, t_end=10.0)) as slave:
                slave.set_value("counter", 9)
                update = "fmi2NewDiscreteStates" if version == 2 else \
                    "fmi3UpdateDiscreteStates"
                with pytest.raises(FMUError, match=f"'stair'.*terminate.*{update}"):
                    start(slave, 1.0, 10.0)
                assert slave.state == "terminated"


def test_stepping_the_slave_directly_to_termination(tmp_path):
    """Through the slave interface: Stair in steps of 0.3 s (its time events at whole
    seconds fall inside the steps) counts as its reference CSV does and returns TERMINATED
    from the step that reaches 9 s, with end_time = 9 s."""
    ref = reference_csv(fmu_path(3, "Stair"), "Stair")
    with load_system(me_system(tmp_path, 3, "Stair"), interface="ModelExchange") as s:
        with opened(s.components["m"], None) as slave:
            start(slave)
            step = slave.stepper(1)
            h, k = 0.3, 0
            while True:
                status = step(k * h, h)
                k += 1
                counter = slave.get_values(["counter"])[0]
                held = np.searchsorted(ref["time"], k * h + 1e-9, side="right") - 1
                assert counter == ref["counter"][held]  # a discrete output: held
                if status == TERMINATED:
                    break
                assert status == 0 and k * h < 10
            assert slave.end_time == pytest.approx(9.0) and k == 30 and counter == 10


@pytest.mark.parametrize("version", [2, 3])
def test_a_failing_fmi_call_names_the_function(tmp_path, version):
    """An FMU error inside a step (here: stepping an instance already terminated, an
    illegal call sequence) ends the step with the FMU's status, and the master's message
    names the component and the FMI function; setting a parameter the FMU refuses in
    continuous-time mode (BouncingBall's g, through an input event) likewise."""
    from building_sway.errors import FMIStatusError

    with load_system(me_system(tmp_path, version, "BouncingBall"),
                     interface="ModelExchange") as s:
        for integrator in ("cvode", "euler"):
            cfg = MasterConfig(step=0.1, t_end=1.0, integrator=integrator,
                               integrator_step=1e-3)
            with opened(s.components["m"], cfg) as slave:
                start(slave, 0.0, 1.0)
                step = slave.stepper(1)
                assert step(0.0, 0.1) == 0
                with pytest.raises(FMIStatusError, match=rf"'m'.*fmi{version}Set"):
                    slave.set_value("g", -1.0, time=0.1)
                slave.reset()
                start(slave, 0.0, 1.0)
                assert step(0.0, 0.1) == 0
                slave.terminate(0.1)
                status = step(0.1, 0.1)
                assert status >= 3
                assert re.search(rf"model exchange step \(fmi{version}\w+ at t = ",
                                 slave.DO_STEP), slave.DO_STEP
                err = slave.fail(slave.DO_STEP, status, 0.1)
                assert "component 'm'" in str(err) and f"fmi{version}" in str(err)
