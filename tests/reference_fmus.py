"""The Modelica Association's Reference FMUs (test data in ``../shared/reference-fmus``):
where they are, their reference results, and one-component systems to run them in.

They are used in place; tests skip with a message where the folder is absent (a user's
clone has no shared/). ``BUILDING_SWAY_REFERENCE_FMUS`` points elsewhere.
"""

from __future__ import annotations

import csv
import io
import os
import zipfile
from pathlib import Path

import pytest

from building_sway.cosim.ssp import ComponentSpec, SystemDescription, write_ssp

ROOT = Path(os.environ.get("BUILDING_SWAY_REFERENCE_FMUS") or
            Path(__file__).resolve().parents[2] / "shared" / "reference-fmus")
#: name -> (stop time [s], communication step [s]): the FMUs' own default experiments
EXPERIMENTS = {"BouncingBall": (3.0, 0.01), "Dahlquist": (10.0, 0.1), "Feedthrough": (2.0, 0.1),
               "Resource": (1.0, 1.0), "Stair": (10.0, 0.2), "VanDerPol": (20.0, 0.01),
               "StateSpace": (10.0, 1.0)}
FMI2 = ("BouncingBall", "Dahlquist", "Feedthrough", "Resource", "Stair", "VanDerPol")
FMI3 = FMI2 + ("StateSpace",)


def fmu(version: int, name: str) -> Path:
    """Path of a Reference FMU; skips the test where the folder is absent."""
    path = ROOT / f"fmi{version}" / f"{name}.fmu"
    if not path.is_file():
        pytest.skip(f"the Reference FMUs are not here ({path}); they come with the "
                    "project's shared folder")
    return path


def reference(path: Path) -> dict[str, list[str]]:
    """The reference result inside the FMU (``extra/org.fmi-standard.fmi-ls-ref``): the
    cells of each column as text (times repeated at events: the value after the event
    comes last); :func:`cell_value` converts them."""
    name = path.stem
    with zipfile.ZipFile(path) as z:
        text = z.read(f"extra/org.fmi-standard.fmi-ls-ref/{name}_out.csv").decode()
    rows = list(csv.reader(io.StringIO(text)))
    header = [h.strip().strip('"') for h in rows[0]]
    cols: dict[str, list[str]] = {h: [] for h in header}
    for row in rows[1:]:
        for h, cell in zip(header, row):
            cols[h].append(cell.strip())
    return cols


def cell_value(cell: str, var):
    """A reference cell as the Python value of ``var`` (a tuple for an array)."""
    kind = var.info.kind
    if var.shape:
        return tuple(float(x) for x in cell.split())
    if kind in ("float",):
        return float(cell)
    if kind in ("int", "enum"):
        return int(float(cell))
    if kind == "bool":
        return cell.lower() in ("true", "1")
    if kind == "bytes":
        return bytes.fromhex(cell)
    return cell


def single(path: Path, folder: Path, *, name: str = "m", implementation: str = "any",
           stop_time: float | None = None, step: float | None = None) -> Path:
    """A one-component SSP archive holding the FMU (component ``name``)."""
    desc = SystemDescription(name=path.stem, system=path.stem, components=(ComponentSpec(
        name, f"resources/{path.name}", implementation=implementation),),
        stop_time=stop_time, step=step)
    return write_ssp(desc, folder / f"{path.stem}_{path.parent.name}.ssp",
                     files={f"resources/{path.name}": path})
