"""The CableCar FMU in a non-Python host: tests/c_host/fmu_c_host.c, compiled here with the
system C compiler, loads the FMU binary with dlopen (no Python in the process, no
LD_PRELOAD, no PYTHONPATH), steps it 100 times and must reproduce the fmpy result."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from test_fmu_helpers import Instance, fmus, harmonic_inputs  # noqa: F401

pytestmark = pytest.mark.fmu

HOST_SOURCE = Path(__file__).with_name("c_host") / "fmu_c_host.c"
OUTPUTS = ("q1", "q1_dot", "uM", "L", "v_mid", "omega1_hz", "tension_top")
N_STEPS, H = 100, 0.01


@pytest.fixture(scope="module")
def c_host(tmp_path_factory):
    cc = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if not cc:
        pytest.fail("the C-host test needs gcc (or $CC)")
    exe = tmp_path_factory.mktemp("c_host") / "fmu_c_host"
    subprocess.run([cc, "-O2", "-Wall", "-Werror", str(HOST_SOURCE), "-o", str(exe), "-ldl",
                    "-lm"], check=True, capture_output=True, text=True)
    return exe


def _clean_env() -> dict[str, str]:
    """The environment of a plain C tool: nothing that would help Python be found."""
    env = {k: v for k, v in os.environ.items()
           if not (k.startswith("PYTHON") or k in ("LD_PRELOAD", "LD_LIBRARY_PATH",
                                                   "VIRTUAL_ENV", "CONDA_PREFIX"))}
    env["PATH"] = "/usr/bin:/bin"
    return env


@pytest.mark.slow
def test_c_host_runs_the_cable_car_fmu(fmus, c_host):
    fmu = fmus["CableCar"]
    binary = Path(fmu.unzipdir) / "binaries" / "linux64" / "CableCar.so"
    resources = (Path(fmu.unzipdir) / "resources").as_uri()
    args = [str(c_host), str(binary), resources, fmu.md.guid, str(N_STEPS), str(H)]
    args += [str(fmu.vr[n]) for n in ("v0", "v0_dot", "v0_ddot", "v0_dddot")]
    args += [f"{n}={fmu.vr[n]}" for n in OUTPUTS]
    proc = subprocess.run(args, capture_output=True, text=True, env=_clean_env(), timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    got = dict(line.split("=", 1) for line in proc.stdout.split())
    # the error paths work in the C host too: fmi2Error with the reason logged
    assert got["negative_step_status"] == "3" and got["nan_input_status"] == "3"
    assert "communicationStepSize = -0.01 s must be > 0" in proc.stderr
    assert "input v0 = nan m is not finite" in proc.stderr

    # the same run through fmpy (the inputs are the same formulas, evaluated in Python)
    inst = Instance(fmu, "python_host")
    inst.initialize()
    for k in range(N_STEPS):
        inst.set(**dict(zip(("v0", "v0_dot", "v0_ddot", "v0_dddot"), harmonic_inputs(k * H))))
        inst.slave.doStep(k * H, H)
    expected = inst.get(*OUTPUTS)
    inst.free()
    c_values = [float(got[n]) for n in OUTPUTS]
    assert c_values[OUTPUTS.index("L")] == pytest.approx(8.0, rel=1e-12)  # L0 + a t^2 / 2
    assert abs(c_values[0]) > 1e-4  # the rope moves
    np.testing.assert_allclose(c_values, expected, rtol=1e-9, atol=1e-15)


def test_shim_needs_nothing_but_libc(fmus):
    """The FMU binary itself (the shim) has no undefined Python symbols: it can be loaded
    by any host; pythonfmu's binary next to it is loaded only after libpython."""
    fmu = fmus["CableCar"]
    binary = Path(fmu.unzipdir) / "binaries" / "linux64" / "CableCar.so"
    nm = shutil.which("nm")
    if nm is None:
        pytest.skip("nm (binutils) not installed")
    undefined = subprocess.run([nm, "-D", "--undefined-only", str(binary)], check=True,
                               capture_output=True, text=True).stdout
    assert "Py" not in undefined
    real = binary.with_name("CableCar_pythonfmu.so")
    assert "_Py_NoneStruct" in subprocess.run([nm, "-D", "--undefined-only", str(real)],
                                              check=True, capture_output=True,
                                              text=True).stdout
