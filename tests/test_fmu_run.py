"""Running the FMUs with fmpy: alone, several instances, FMU state, memory, bad input,
compiled sub-steps."""

from __future__ import annotations

import gc
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2Error

from building_sway.params import Parameters
from building_sway.profile import TravelProfile
from test_fmu_helpers import Instance, fmus, harmonic_inputs  # noqa: F401

pytestmark = pytest.mark.fmu

CAR_OUT = ("q1", "q1_dot", "uM", "uM_dot", "L", "v_mid", "omega1_hz", "tension_top")
SWAY_OUT = ("v0", "v0_dot", "v0_ddot", "v0_dddot", "X")


def _rss_kb() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise RuntimeError("no VmRSS")


def _drive_car(inst: Instance, n: int, h: float, t0: float = 0.0, amplitude: float = 0.3):
    rows = []
    for k in range(n):
        t = t0 + k * h
        inst.set(**dict(zip(("v0", "v0_dot", "v0_ddot", "v0_dddot"),
                            harmonic_inputs(t, amplitude))))
        inst.slave.doStep(t, h)
        rows.append(inst.get(*CAR_OUT))
    return np.array(rows)


def _step_sway(inst: Instance, n: int, h: float, t0: float = 0.0):
    rows = []
    for k in range(n):
        inst.slave.doStep(t0 + k * h, h)
        rows.append(inst.get(*SWAY_OUT))
    return np.array(rows)


# --- alone ---------------------------------------------------------------------------------

def test_simulate_fmu_cable_car_alone(fmus):
    res = simulate_fmu(str(fmus["CableCar"].path), stop_time=4.0, output_interval=0.01,
                       output=list(CAR_OUT), start_values={"car_mass": 600.0})
    assert res["time"][-1] == pytest.approx(4.0)
    assert len(res) == 401
    length = TravelProfile(Parameters().profile).length(res["time"])
    np.testing.assert_allclose(res["L"], length, rtol=1e-12, atol=1e-12)
    # no sway: the rope stays straight and the car at rest
    np.testing.assert_array_equal(res["q1"], 0.0)
    assert np.all(np.isfinite(res["omega1_hz"]))


def test_simulate_fmu_building_sway_alone(fmus):
    res = simulate_fmu(str(fmus["BuildingSway"].path), stop_time=4.0, output_interval=0.05,
                       output=list(SWAY_OUT))
    w = 2 * math.pi * 0.25
    np.testing.assert_allclose(res["v0"], 0.3 * np.sin(w * res["time"]), rtol=0, atol=1e-14)
    np.testing.assert_allclose(res["X"], 2 * 0.01 * w * res["v0_dot"], rtol=1e-15, atol=0)
    noisy = simulate_fmu(str(fmus["BuildingSway"].path), stop_time=4.0, output_interval=0.05,
                         output=list(SWAY_OUT), start_values={"mode": "narrowband", "seed": 7})
    assert np.all(np.isfinite(noisy["v0"])) and np.std(noisy["X"]) > 0
    np.testing.assert_array_equal(noisy["v0_dddot"], 0.0)
    v2 = noisy["X"] - 2 * 0.01 * w * noisy["v0_dot"] - w * w * noisy["v0"]
    np.testing.assert_allclose(noisy["v0_ddot"], v2, rtol=1e-12, atol=1e-15)


# --- several instances ------------------------------------------------------------------------

def test_instances_are_independent(fmus):
    """Two instances of each FMU and both FMUs together, stepped interleaved, give exactly
    what each gives alone (no shared module state)."""
    n, h = 60, 0.02
    car_params = [dict(car_mass=500.0), dict(car_mass=650.0, rope_damping_ratio=0.05)]
    sway_params = [dict(mode="narrowband", seed=1), dict(mode="narrowband", seed=2)]

    solo_car, solo_sway = [], []
    for i, p in enumerate(car_params):
        inst = Instance(fmus["CableCar"], f"solo_car{i}")
        inst.initialize(**p)
        solo_car.append(_drive_car(inst, n, h, amplitude=0.3 + 0.1 * i))
        inst.free()
    for i, p in enumerate(sway_params):
        inst = Instance(fmus["BuildingSway"], f"solo_sway{i}")
        inst.initialize(**p)
        solo_sway.append(_step_sway(inst, n, h))
        inst.free()
    assert not np.array_equal(solo_car[0], solo_car[1])
    assert not np.array_equal(solo_sway[0], solo_sway[1])

    cars = [Instance(fmus["CableCar"], f"car{i}") for i in range(2)]
    sways = [Instance(fmus["BuildingSway"], f"sway{i}") for i in range(2)]
    for inst, p in zip(cars + sways, car_params + sway_params):
        inst.initialize(**p)
    got_car = [[], []]
    got_sway = [[], []]
    for k in range(n):
        for i in (1, 0):
            got_sway[i].append(_step_sway(sways[i], 1, h, t0=k * h)[0])
            got_car[i].append(_drive_car(cars[i], 1, h, t0=k * h, amplitude=0.3 + 0.1 * i)[0])
    for i in range(2):
        np.testing.assert_array_equal(np.array(got_car[i]), solo_car[i])
        np.testing.assert_array_equal(np.array(got_sway[i]), solo_sway[i])
    for inst in cars + sways:
        inst.free()


# --- FMU state --------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["CableCar", "BuildingSway"])
def test_rollback_replay_is_bit_identical(fmus, name):
    inst = Instance(fmus[name], "rollback")
    if name == "CableCar":
        inst.initialize()
        run = lambda n, t0: _drive_car(inst, n, 0.02, t0=t0)  # noqa: E731
    else:
        inst.initialize(mode="narrowband", seed=11)
        run = lambda n, t0: _step_sway(inst, n, 0.02, t0=t0)  # noqa: E731
    run(50, 0.0)
    t0 = 50 * 0.02
    state = inst.slave.getFMUstate()
    first = run(40, t0)
    inst.slave.setFMUstate(state)
    again = run(40, t0)
    np.testing.assert_array_equal(again, first)
    # serialized, restored into the same and into a fresh instance
    data = inst.slave.serializeFMUstate(state)
    inst.slave.freeFMUstate(state)
    copy = inst.slave.deSerializeFMUstate(data)
    inst.slave.setFMUstate(copy)
    np.testing.assert_array_equal(run(40, t0), first)
    other = Instance(fmus[name], "restored")
    restored = other.slave.deSerializeFMUstate(data)
    other.slave.setFMUstate(restored)
    if name == "CableCar":
        replay = _drive_car(other, 40, 0.02, t0=t0)
    else:
        replay = _step_sway(other, 40, 0.02, t0=t0)
    np.testing.assert_array_equal(replay, first)
    instances = [inst, other]
    if name == "CableCar":
        # into an instance configured otherwise: the state's parameters take over (the
        # cached configuration of a rollback must not survive a different one)
        heavier = Instance(fmus[name], "heavier")
        heavier.initialize(car_mass=900.0)
        heavier.slave.setFMUstate(heavier.slave.deSerializeFMUstate(data))
        np.testing.assert_array_equal(_drive_car(heavier, 40, 0.02, t0=t0), first)
        instances.append(heavier)
    for i in instances:
        i.free()


def test_corrupt_serialized_state_is_an_error(fmus):
    inst = Instance(fmus["CableCar"], "corrupt")
    inst.initialize()
    bad = inst.slave.deSerializeFMUstate(b"not a state")
    with pytest.raises(FMICallException) as err:
        inst.slave.setFMUstate(bad)
    assert err.value.status == fmi2Error
    assert "cannot decode" in inst.errors()
    inst.slave.doStep(0.0, 0.01)  # the instance is unharmed
    inst.free()


# --- memory -----------------------------------------------------------------------------------

@pytest.mark.slow
def test_free_and_reinstantiate_does_not_grow_memory(fmus):
    def cycle(i):
        inst = Instance(fmus["CableCar"], f"cycle{i}")
        inst.initialize()
        inst.slave.doStep(0.0, 0.01)
        inst.free()

    for i in range(100):  # warm up: libraries, imports, allocator arenas (~1 MB at first)
        cycle(i)
    gc.collect()
    before = _rss_kb()
    for i in range(100):
        cycle(i)
    gc.collect()
    growth = _rss_kb() - before
    # a leaked slave instance is ~55 kB, 5.5 MB per 100 cycles; what remains (~150 kB) is
    # pythonfmu 0.7.0's own leak of about 1 kB per instantiation
    assert growth < 1500, f"RSS grew by {growth} kB over 100 instantiations"


# --- bad input --------------------------------------------------------------------------------

@pytest.mark.parametrize("name, params, reason", [
    ("CableCar", dict(car_mass=-1.0), "car_mass = -1.0 kg is invalid"),
    ("CableCar", dict(travel_speed=40.0), "travel_speed"),
    ("CableCar", dict(sway_shape="square"), "sway_shape = 'square'"),
    ("CableCar", dict(n_modes=2), "this FMU was built for N = 1"),
    ("CableCar", dict(max_substep=0.0), "max_substep"),
    ("BuildingSway", dict(filter_damping_ratio=1.5), "filter_damping_ratio"),
    ("BuildingSway", dict(mode="narrowband", spectral_level=1e-5), "spectral_level"),
    ("BuildingSway", dict(mode="white"), "mode = 'white'"),
    ("BuildingSway", dict(seed=-3), "seed = -3"),
])
def test_invalid_parameters_fail_initialization(fmus, name, params, reason):
    inst = Instance(fmus[name], "bad")
    inst.slave.setupExperiment(startTime=0.0)
    inst.slave.enterInitializationMode()
    inst.set(**params)
    with pytest.raises(FMICallException) as err:
        inst.slave.exitInitializationMode()
    assert err.value.status == fmi2Error
    assert reason in inst.errors()
    with pytest.raises(FMICallException) as err:  # it cannot step ...
        inst.slave.doStep(0.0, 0.01)
    assert err.value.status == fmi2Error
    inst.slave.reset()  # ... until it is reset
    inst.initialize()
    inst.slave.doStep(0.0, 0.01)
    inst.free()


@pytest.mark.parametrize("name, value", [("v0", math.nan), ("v0_ddot", math.inf),
                                         ("v0_dddot", -math.inf)])
def test_non_finite_input_fails_the_step(fmus, name, value):
    inst = Instance(fmus["CableCar"], "nan")
    inst.initialize()
    inst.slave.doStep(0.0, 0.01)
    before = inst.get(*CAR_OUT)
    inst.set(**{name: value})
    with pytest.raises(FMICallException) as err:
        inst.slave.doStep(0.01, 0.01)
    assert err.value.status == fmi2Error
    assert f"input {name} = {value!r}" in inst.errors()
    assert inst.get(*CAR_OUT) == before  # nothing advanced
    inst.free()


@pytest.mark.parametrize("name", ["CableCar", "BuildingSway"])
def test_bad_steps_are_errors(fmus, name):
    inst = Instance(fmus[name], "steps")
    inst.initialize(stop=0.05)
    for t, h, reason in [(0.0, -0.01, "must be > 0"), (0.0, 0.0, "must be > 0"),
                         (0.0, math.nan, "not finite"), (0.02, 0.01, "differs from")]:
        with pytest.raises(FMICallException) as err:
            inst.slave.doStep(t, h)
        assert err.value.status == fmi2Error
        assert reason in inst.errors()
    for k in range(5):  # up to the stop time is fine (rounding of k * h allowed) ...
        inst.slave.doStep(k * 0.01, (k + 1) * 0.01 - k * 0.01)
    with pytest.raises(FMICallException) as err:  # ... past it is not
        inst.slave.doStep(0.05, 0.01)
    assert err.value.status == fmi2Error
    assert "ends after stopTime" in inst.errors()
    inst.free()


def test_fixed_parameters_and_outputs_cannot_be_set(fmus):
    inst = Instance(fmus["CableCar"], "fixed")
    inst.initialize()
    for name, value in [("car_mass", 700.0), ("uM", 1.0), ("profile_kind", "constant_speed")]:
        with pytest.raises(FMICallException) as err:
            inst.set(**{name: value})
        assert err.value.status == fmi2Error
    assert "car_mass is a fixed parameter" in inst.errors()
    assert "uM is an output" in inst.errors()
    with pytest.raises(FMICallException):
        inst.slave.getReal([9999])
    assert inst.slave.getInteger([inst.fmu.vr["n_modes"]]) == [1]
    inst.slave.doStep(0.0, 0.01)  # the instance still works
    inst.free()


def test_wrong_guid_is_refused(fmus):
    fmu = fmus["CableCar"]
    slave = FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}",
                      unzipDirectory=fmu.unzipdir, modelIdentifier=fmu.name,
                      instanceName="wrong_guid")
    with pytest.raises(Exception, match="Failed to instantiate"):
        slave.instantiate()
    slave.freeLibrary()


# --- compiled sub-steps ----------------------------------------------------------------------

_ROOT = Path(__file__).resolve().parents[1]

# Run in a fresh interpreter (the kernels are compiled, or not, once per process and build):
# argv = [tests folder, CableCar.fmu, extraction folder, steps].
_CAR_RUN = """
import json, sys
from pathlib import Path
sys.path.insert(0, sys.argv[1])
from test_fmu_helpers import FMU, Instance
from test_fmu_run import _drive_car
inst = Instance(FMU.load("CableCar", Path(sys.argv[2]), Path(sys.argv[3])), "car",
                logging_on=True)
inst.initialize(v0=0.1)
rows = _drive_car(inst, int(sys.argv[4]), 0.01)
print(json.dumps({"messages": [m for _, m in inst.messages], "rows": rows.tolist(),
                  "numba_imported": "numba" in sys.modules}))
inst.free()
"""


def _subprocess_env(**extra) -> dict[str, str]:
    """This environment, the repository first on PYTHONPATH, with ``extra`` set."""
    path = os.pathsep.join(filter(None, [str(_ROOT), os.environ.get("PYTHONPATH")]))
    return dict(os.environ, PYTHONPATH=path, **extra)


def test_cable_car_substeps_run_compiled_inside_the_fmu(fmus, tmp_path):
    """With numba installed, an instance's RK4 sub-steps run compiled: the instance reports
    what it uses (a message of status OK on leaving initialization, seen with debug logging
    on); with BUILDING_SWAY_FMU_JIT=0 it reports "uncompiled", gives the same results to
    round-off, and the process never imports numba."""
    pytest.importorskip("numba")
    inst = Instance(fmus["CableCar"], "jit", logging_on=True)
    inst.initialize(v0=0.1)
    notes = [text for _, text in inst.messages if "RK4 sub-steps" in text]
    assert len(notes) == 1 and notes[0].startswith(
        "jit: RK4 sub-steps and omega1_hz compiled with numba "), inst.messages
    compiled = _drive_car(inst, 100, 0.01)
    inst.free()
    quiet = Instance(fmus["CableCar"], "quiet")  # debug logging off: nothing of status OK
    quiet.initialize(v0=0.1)
    assert quiet.messages == []
    quiet.free()

    proc = subprocess.run([sys.executable, "-c", _CAR_RUN, str(_ROOT / "tests"),
                           str(fmus["CableCar"].path), str(tmp_path), "100"],
                          capture_output=True, text=True, cwd=str(tmp_path),
                          env=_subprocess_env(BUILDING_SWAY_FMU_JIT="0"))
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert [m for m in out["messages"] if "RK4 sub-steps" in m] == \
        ["car: RK4 sub-steps and omega1_hz uncompiled (BUILDING_SWAY_FMU_JIT=0)"]
    np.testing.assert_allclose(np.array(out["rows"]), compiled, rtol=1e-12, atol=1e-15)
    assert out["numba_imported"] is False


def test_model_core_and_slaves_import_without_numba():
    """An FMU host pays for numba only when an instance compiles (jit.require_numba)."""
    code = ("import sys; import building_sway.model, fmu_src.cable_car_slave, "
            "fmu_src.building_sway_slave; print(sorted(m for m in sys.modules "
            "if m.split('.')[0] == 'numba'))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=_subprocess_env(), cwd=str(_ROOT))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"
