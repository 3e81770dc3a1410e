"""The examples in ``examples/`` run as a user runs them (a fresh interpreter from the
repository root) and say what they claim."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from reference_fmus import ROOT as REFERENCE

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
pytestmark = pytest.mark.fmu


def _run(name: str, *args: str) -> str:
    if not REFERENCE.is_dir() and name != "04_ensemble_over_seeds.py":
        pytest.skip(f"the Reference FMUs are not here ({REFERENCE})")
    proc = subprocess.run([sys.executable, str(EXAMPLES / name), *args], capture_output=True,
                          text=True, cwd=EXAMPLES.parent, timeout=300,
                          env={**__import__("os").environ,
                               "BUILDING_SWAY_REFERENCE_FMUS": str(REFERENCE)})
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def test_every_example_is_tested():
    names = {p.name for p in EXAMPLES.glob("[0-9]*.py")}
    assert names == {"01_build_a_system_in_code.py", "02_load_an_ssp_and_record.py",
                     "03_your_own_fmu.py", "04_ensemble_over_seeds.py"}


def test_build_a_system_in_code():
    out = _run("01_build_a_system_in_code.py")
    assert "steps to t = 2 s (gauss-seidel)" in out and "2 x + 1 = 3.000000" in out
    assert "sink.Boolean_output: True" in out


def test_load_an_ssp_and_record():
    out = _run("02_load_an_ssp_and_record.py")
    assert "component 'stair' asked to end the simulation at t = 9 s" in out
    assert "up to t = 9 s" in out and "'ft.String_output', 'O'" in out


def test_your_own_fmu():
    out = _run("03_your_own_fmu.py", str(REFERENCE / "fmi3" / "VanDerPol.fmu"), "2", "0.01")
    assert "CoSimulation: 200 steps to t = 2 s" in out
    assert "ModelExchange: 200 steps to t = 2 s" in out and "largest |CS - ME|" in out


@pytest.mark.slow
def test_ensemble_over_seeds():
    out = _run("04_ensemble_over_seeds.py", "4")
    assert "t = 5.00 s: E[q1]" in out and "sd = " in out
