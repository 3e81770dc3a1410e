"""Building the FMUs of the catalogue (FMI 2.0 co-simulation, Linux x86-64).

Steps of :func:`build_fmus`, for every entry of :data:`building_sway.fmu.catalogue.CATALOGUE`
(today CableCar and BuildingSway):

1. bundle the slaves of ``fmu_src/`` with the model core under a build-unique package name
   and write the entry scripts (:mod:`building_sway.fmu.bundle`);
2. run pythonfmu 0.7.0's ``FmuBuilder`` on each entry script, in a separate Python process
   (pythonfmu imports the script and leaves it, and its folder, in ``sys.modules`` and
   ``sys.path`` of the building process, where a later load of the FMU would pick up the
   stale module); the slaves complete pythonfmu's model description themselves
   (capabilities, units, ModelStructure with Outputs dependencies and InitialUnknowns, see
   ``fmu_src/slave_base.py``);
3. replace pythonfmu's binary by the native shim (:mod:`building_sway.fmu.native`), keeping
   pythonfmu's binary next to it, drop the Windows binary (the shim is Linux-only, and
   without it the FMU would report errors differently), add build information and a short
   documentation page;
4. check the result with ``fmpy.validation.validate_fmu`` (it must report no problem).

The FMUs run in the Python that built them (numpy and scipy must be importable there): in a
Python host (fmpy, libcosimpy, ...) through the host's interpreter, in any other host through
the libpython and site-packages of the building interpreter (see ``native.py``).
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path
from xml.etree.ElementTree import fromstring

from ..errors import FMUError
from ..params import RopeCarParams
from . import native
from .bundle import write_bundle
from .catalogue import FMU_NAMES

__all__ = ["build_fmus"]

_PLATFORM = "linux64"

# Run in a fresh interpreter: argv = [out_dir, project_dir, script, ...].
_PYTHONFMU_BUILD = """
import sys
from pythonfmu import FmuBuilder
out_dir, project = sys.argv[1], sys.argv[2]
for script in sys.argv[3:]:
    print(FmuBuilder.build_FMU(script, dest=out_dir, project_files=[project]))
"""

_DOC = """<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>{name}</title></head><body>
<h1>{name} (building_sway)</h1>
<p>{description}</p>
<p>FMI 2.0 co-simulation FMU for Linux x86-64, built with pythonfmu {pythonfmu} and the
building_sway native shim. It runs Python code: the machine needs the Python it was built with
({python}, with numpy and scipy importable). Python hosts (fmpy, libcosimpy, ...) use their own
interpreter; other hosts load <code>{libpython}</code> (override with the environment variable
BUILDING_SWAY_FMU_LIBPYTHON; BUILDING_SWAY_FMU_PYTHON names the python executable whose
site-packages to use).</p>
</body></html>
"""


def _run_pythonfmu(scripts: list[Path], project: Path, out_dir: Path) -> None:
    cmd = [sys.executable, "-c", _PYTHONFMU_BUILD, str(out_dir), str(project)]
    cmd += [str(s) for s in scripts]
    proc = subprocess.run(cmd, cwd=str(project.parent), capture_output=True, text=True)
    if proc.returncode != 0:
        raise FMUError(f"pythonfmu failed to build the FMUs:\n{proc.stdout}{proc.stderr}")


def _finish(raw: Path, out: Path, name: str, shim: Path, info: dict, description: str) -> None:
    """Write ``out``: ``raw`` with the shim as binary and pythonfmu's binary next to it."""
    real_name = f"{name}_pythonfmu.so"
    tmp = out.with_name(out.name + ".part")
    with zipfile.ZipFile(raw) as src, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
        try:
            real = src.read(f"binaries/{_PLATFORM}/{name}.so")
        except KeyError:
            raise FMUError(f"pythonfmu built no binaries/{_PLATFORM}/{name}.so") from None
        for item in src.infolist():
            if item.filename.startswith("binaries/"):
                continue
            dst.writestr(item, src.read(item))
        dst.write(shim, f"binaries/{_PLATFORM}/{name}.so")
        dst.writestr(f"binaries/{_PLATFORM}/{real_name}", real)
        dst.writestr("resources/building_sway_build.json", json.dumps(info, indent=2) + "\n")
        dst.writestr("documentation/_main.html", _DOC.format(
            name=name, description=description, pythonfmu=info["pythonfmu"],
            python=info["python"], libpython=info["libpython"] or info["libpython_soname"]))
    os.replace(tmp, out)


def build_fmus(out_dir: str | os.PathLike, *, n_modes: int = 1) -> dict[str, Path]:
    """Build the FMUs of the catalogue (``CableCar``, ``BuildingSway``) into ``out_dir``.

    Parameters
    ----------
    out_dir : path
        Folder for ``<name>.fmu`` of every FMU of :data:`~building_sway.fmu.catalogue.FMU_NAMES`
        (created if missing; existing files of those names are replaced).
    n_modes : int
        Number N of rope modes of the CableCar FMU (its outputs q1..qN, q1_dot..qN_dot);
        the FMU's ``n_modes`` parameter is fixed to it.

    Returns
    -------
    dict
        FMU name (``"CableCar"``, ``"BuildingSway"``) -> path of the ``.fmu`` file, in
        catalogue order.

    Raises
    ------
    ParameterError
        ``n_modes`` outside [1, 64].
    FMUError
        Not Linux x86-64, no C compiler, pythonfmu failed, or ``fmpy.validation`` found a
        problem in a built FMU (listed in the message).
    """
    RopeCarParams(n_modes=n_modes)  # validates (ParameterError naming n_modes)
    if sys.platform != "linux" or platform.machine() not in ("x86_64", "AMD64"):
        raise FMUError(f"the FMUs are built for Linux x86-64 only (this is {sys.platform} "
                       f"{platform.machine()})")
    import pythonfmu
    from fmpy.validation import validate_fmu

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    runtime = native.python_runtime()
    paths: dict[str, Path] = {}
    with tempfile.TemporaryDirectory(prefix="building_sway_fmus_") as tmp:
        tmp = Path(tmp)
        stage, raw = tmp / "stage", tmp / "raw"
        stage.mkdir()
        raw.mkdir()
        bundle = write_bundle(stage, n_modes=n_modes)
        _run_pythonfmu([bundle.scripts[name] for name in FMU_NAMES], bundle.package_dir, raw)
        info = dict(package=bundle.package, library_modules=list(bundle.library_modules),
                    n_modes=n_modes, pythonfmu=pythonfmu.__version__, python=sys.executable,
                    python_version=platform.python_version(), libpython=runtime.libpython,
                    libpython_soname=runtime.soname)
        for name in FMU_NAMES:
            built = raw / f"{name}.fmu"
            if not built.is_file():
                raise FMUError(f"pythonfmu did not write {built.name}")
            with zipfile.ZipFile(built) as z:
                md = fromstring(z.read("modelDescription.xml"))
            shim = native.compile_shim(tmp / f"{name}.so", real_library=f"{name}_pythonfmu.so",
                                       guid=md.get("guid"), runtime=runtime)
            description = md.get("description", "")
            out = out_dir / f"{name}.fmu"
            _finish(built, out, name, shim, info, description)
            problems = validate_fmu(str(out))
            if problems:
                raise FMUError(f"{out} does not validate:\n  " + "\n  ".join(problems))
            paths[name] = out
    return paths

