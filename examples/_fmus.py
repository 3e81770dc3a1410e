"""Where the examples find FMUs: the paths given on the command line, else the Modelica
Association's Reference FMUs of the project's shared folder (or BUILDING_SWAY_REFERENCE_FMUS)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

REFERENCE = Path(os.environ.get("BUILDING_SWAY_REFERENCE_FMUS") or
                 Path(__file__).resolve().parents[2] / "shared" / "reference-fmus")


def reference_fmu(version: int, name: str) -> Path:
    """A Reference FMU, or exit with a message saying where to get one."""
    path = REFERENCE / f"fmi{version}" / f"{name}.fmu"
    if not path.is_file():
        sys.exit(f"{path} not found: pass your own FMU on the command line, or point "
                 "BUILDING_SWAY_REFERENCE_FMUS at the Reference FMUs "
                 "(https://github.com/modelica/Reference-FMUs)")
    return path
