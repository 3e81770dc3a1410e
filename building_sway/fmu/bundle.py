"""Bundling the FMU slaves and the model core into one package with a build-unique name.

Every pythonfmu FMU in a process shares one interpreter and its module cache. An FMU that
shipped ``building_sway`` under that name would silently use whatever ``building_sway`` the
host (or another FMU) imported first, possibly another version; and two builds of the same
FMU would collide on their script's module name. So each build writes, for the FMUs'
resources, from the FMU catalogue (:mod:`building_sway.fmu.catalogue`):

* a package ``bsfmu_<hash>``: the slaves of ``fmu_src/`` (``slave_base``, the slave module of
  every catalogue entry, a generated ``build_config``) and the modules of ``building_sway``
  they need (found by following their imports: layers 1-2, e.g. errors, params, profile,
  model, sway), with the absolute imports ``from building_sway... import`` rewritten to the
  package (the library itself imports relatively); ``<hash>`` is a digest of all bundled
  sources, the entry scripts and the build settings, so different sources or settings never
  share a name; its ``__init__`` imports every bundled module at once (a host may delete the
  folder an FMU was extracted to while the package stays cached);
* one entry script per catalogue entry, ``<script_stem>_<hash>.py``
  (``cable_car_fmu_<hash>.py``, ``building_sway_fmu_<hash>.py``), written from the one
  template :data:`ENTRY_SCRIPT` (its docstring says why the script is so small).
"""

from __future__ import annotations

import ast
import hashlib
import re
import string
from dataclasses import dataclass
from pathlib import Path

from ..errors import FMUError
from .catalogue import CATALOGUE, FMUEntry

__all__ = ["Bundle", "write_bundle", "entry_script", "LIBRARY_DIR", "SLAVE_DIR",
           "SLAVE_MODULES", "ENTRY_SCRIPT"]

#: The building_sway package (source of the bundled model core).
LIBRARY_DIR = Path(__file__).resolve().parents[1]
#: The FMU slaves' sources.
SLAVE_DIR = LIBRARY_DIR.parent / "fmu_src"
#: Slave modules bundled (besides the generated build_config): the base and the catalogue's.
SLAVE_MODULES = ("slave_base",) + tuple(e.slave_module for e in CATALOGUE)

#: The entry script of every FMU (``string.Template``: ``$name``, ``$slave_module``,
#: ``$slave_class``, ``$description`` of its catalogue entry, ``$package`` the bundle's).
ENTRY_SCRIPT = string.Template('''\
"""The $name FMU: $description.

The script pythonfmu builds for it (FMI 2.0 co-simulation), written by
building_sway.fmu.bundle from the FMU catalogue (building_sway/fmu/catalogue.py).

pythonfmu imports this module by name and, on every fmi2Instantiate, executes its text once
more to find the slave class; a class defined here would be re-created, and leaked by
pythonfmu 0.7.0, on every instantiation. So this file only imports the slave
($slave_module.$slave_class) and works around a reference-count bug of pythonfmu (below).
PACKAGE names the package bundled for this build: it has a build-unique name, and so has
this module, so that FMUs built from different sources never share modules in one process.
"""
import importlib

PACKAGE = "$package"

$slave_class = importlib.import_module(PACKAGE + ".$slave_module").$slave_class

# pythonfmu 0.7.0 releases one reference to this module's namespace on every instantiation
# (a Py_DECREF of the borrowed PyModule_GetDict result in its findClass); keep one per
# execution of this text, or the namespace would be freed while the module still uses it.
importlib.import_module(PACKAGE + ".slave_base").ENTRY_NAMESPACES.append(globals())
''')

_ABSOLUTE_IMPORT = re.compile(r"^(?P<lead>\s*from\s+)building_sway(?P<rest>(\.\w+)*\s+import\b)",
                              re.MULTILINE)


@dataclass(frozen=True)
class Bundle:
    """A written bundle.

    Attributes
    ----------
    package : str
        Name of the bundled package (``bsfmu_<hash>``).
    package_dir : Path
        Its folder.
    scripts : dict
        FMU name -> path of its entry script (``<stem>_<hash>.py``).
    library_modules : tuple of str
        The building_sway modules bundled.
    """

    package: str
    package_dir: Path
    scripts: dict[str, Path]
    library_modules: tuple[str, ...]


def _library_imports(source: str, *, relative: bool) -> set[str]:
    """building_sway modules imported by ``source`` (absolute, or relative in the library)."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name == "building_sway" or alias.name.startswith("building_sway."):
                    raise FMUError(f"'import {alias.name}' cannot be bundled; use "
                                   "'from building_sway[.module] import ...'")
        elif isinstance(node, ast.ImportFrom):
            if relative and node.level == 1:
                base = node.module
            elif node.level == 0 and node.module and (
                    node.module == "building_sway" or node.module.startswith("building_sway.")):
                base = node.module[len("building_sway"):].lstrip(".") or None
            else:
                continue
            if base:
                found.add(base.split(".")[0])
            else:  # from building_sway import a, b / from . import a, b
                found.update(alias.name for alias in node.names)
    return found


def _library_closure(seed: set[str]) -> list[str]:
    todo, done = set(seed), set()
    while todo:
        name = todo.pop()
        path = LIBRARY_DIR / f"{name}.py"
        if not path.is_file():
            raise FMUError(f"the FMU slaves import building_sway.{name}, which is not a module "
                           f"file of {LIBRARY_DIR} (only plain modules can be bundled)")
        done.add(name)
        todo |= _library_imports(path.read_text(), relative=True) - done
    return sorted(done)


def entry_script(entry: FMUEntry, package: str) -> str:
    """The text of ``entry``'s entry script, importing its slave from ``package``."""
    return ENTRY_SCRIPT.substitute(name=entry.name, description=entry.description,
                                   slave_module=entry.slave_module,
                                   slave_class=entry.slave_class, package=package)


def _check_slave(entry: FMUEntry, source: str) -> None:
    """The slave module of ``entry`` must define its slave class at module level."""
    if not any(isinstance(node, ast.ClassDef) and node.name == entry.slave_class
               for node in ast.parse(source).body):
        raise FMUError(f"fmu_src/{entry.slave_module}.py defines no class {entry.slave_class} "
                       f"(the slave of the {entry.name} FMU in the catalogue)")


def _rewrite(source: str, package: str) -> str:
    return _ABSOLUTE_IMPORT.sub(lambda m: f"{m['lead']}{package}{m['rest']}", source)


def write_bundle(dest: str | Path, *, n_modes: int) -> Bundle:
    """Write the bundle (package and entry scripts) into the folder ``dest``.

    Parameters
    ----------
    dest : path
        An existing, empty staging folder.
    n_modes : int
        Number of rope modes the CableCar FMU is built for (``fmu_src/build_config.py``).
    """
    dest = Path(dest)
    slaves = {name: (SLAVE_DIR / f"{name}.py").read_text() for name in SLAVE_MODULES}
    for e in CATALOGUE:
        _check_slave(e, slaves[e.slave_module])
    slaves["build_config"] = (
        '"""Build-time settings of these FMU slaves (written by building_sway.fmu.build_fmus)."""'
        f"\n\n#: Number N of rope sine modes the CableCar FMU is built for.\nN_MODES = {n_modes:d}\n")
    seed: set[str] = set()
    for text in slaves.values():
        seed |= _library_imports(text, relative=False)
    library = _library_closure(seed)
    sources = {f"{name}.py": (LIBRARY_DIR / f"{name}.py").read_text() for name in library}
    sources.update({f"{name}.py": text for name, text in slaves.items()})
    digest = hashlib.sha256()
    for name in sorted(sources):
        digest.update(name.encode() + b"\0" + sources[name].encode() + b"\0")
    for e in sorted(CATALOGUE, key=lambda e: e.name):  # the scripts, but for the package
        digest.update(e.name.encode() + b"\0" + entry_script(e, "").encode() + b"\0")
    tag = digest.hexdigest()[:12]
    package = f"bsfmu_{tag}"
    pkg_dir = dest / package
    pkg_dir.mkdir()
    # Import everything at once: fmpy.simulate_fmu, for one, deletes its extraction folder
    # after the run, and a later FMU of the same build then finds this package cached with a
    # __path__ that no longer exists; only modules already imported survive that.
    slave_imports = ", ".join(e.slave_module for e in CATALOGUE)
    (pkg_dir / "__init__.py").write_text(
        '"""building_sway model core and FMU slaves, bundled for one FMU build '
        '(see building_sway/fmu/bundle.py)."""\n\n'
        f"from . import {slave_imports}  # noqa: F401  (imports every bundled module)\n")
    for name, text in sources.items():
        rewritten = _rewrite(text, package)
        left = _library_imports(rewritten, relative=False)
        if left:
            raise FMUError(f"{name}: imports of building_sway ({', '.join(sorted(left))}) "
                           "remain after bundling")
        (pkg_dir / name).write_text(rewritten)
    scripts = {}
    for e in CATALOGUE:
        path = dest / f"{e.script_stem}_{tag}.py"
        path.write_text(entry_script(e, package))
        scripts[e.name] = path
    return Bundle(package=package, package_dir=pkg_dir, scripts=scripts,
                  library_modules=tuple(library))
