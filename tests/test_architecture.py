"""The import rule of ARCHITECTURE.md, checked on the source: every import statement of the
library (``building_sway/``), of ``analysis/`` and of ``fmu_src/`` -- at module level or
inside a function -- is read with ``ast``; the test fails on an import cycle between modules
and on an import against the layer order of the ``layers`` block in ARCHITECTURE.md."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("building_sway", "analysis", "fmu_src")


def _layers() -> dict[str, int]:
    """Unit -> layer number from the fenced ``layers`` block of ARCHITECTURE.md: lines
    ``N name: unit unit ...``; a unit is a top-level module or subpackage of building_sway,
    or the package ``analysis`` or ``fmu_src``."""
    text = (ROOT / "ARCHITECTURE.md").read_text()
    block = re.search(r"```layers\n(.*?)```", text, re.S)
    assert block, "ARCHITECTURE.md has no ```layers block"
    out: dict[str, int] = {}
    for line in block.group(1).strip().splitlines():
        number, _, units = line.partition(":")
        level = int(number.split()[0])
        for unit in units.split():
            assert unit not in out, f"{unit} is listed twice in the layers block"
            out[unit] = level
    return out


def _modules() -> dict[str, Path]:
    """Dotted module name -> file, for every .py of the three packages."""
    out = {}
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


def _imports(name: str, path: Path, modules) -> set[str]:
    """Project modules imported anywhere in the module ``name``."""
    is_pkg = path.name == "__init__.py"
    here = name.split(".") if is_pkg else name.split(".")[:-1]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[:len(here) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            # "from pkg import sub" imports the submodule pkg.sub when there is one
            targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in modules else mod
                       for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in modules:  # "import a.b.c" of a package path
                t = t.rpartition(".")[0]
            if t and t != name:
                found.add(t)
    return found


def _unit(module: str) -> str:
    parts = module.split(".")
    if parts[0] != "building_sway":
        return parts[0]
    return parts[1] if len(parts) > 1 else "building_sway"


@pytest.fixture(scope="module")
def graph():
    modules = _modules()
    return {name: _imports(name, path, modules) for name, path in modules.items()}


def test_every_unit_has_a_layer():
    layers = _layers()
    units = {_unit(m) for m in _modules()} - {"building_sway"}
    missing = sorted(units - set(layers))
    assert not missing, f"not in the layers block of ARCHITECTURE.md: {missing}"
    stale = sorted(set(layers) - units)
    assert not stale, f"in the layers block but not in the tree: {stale}"


def _violations(graph: dict[str, set[str]], layers: dict[str, int]) -> list[str]:
    """Imports of a unit from a higher layer."""
    bad = []
    for src, targets in graph.items():
        su = _unit(src)
        if su == "building_sway":
            continue  # the package's own __init__ imports nothing (checked below)
        for dst in targets:
            du = _unit(dst)
            if du not in ("building_sway", su) and layers[du] > layers[su]:
                bad.append(f"{src} (layer {layers[su]}) imports {dst} (layer {layers[du]})")
    return sorted(bad)


def test_imports_follow_the_layer_order(graph):
    bad = _violations(graph, _layers())
    assert not bad, "imports against the layer order:\n  " + "\n  ".join(bad)


def test_package_root_imports_nothing(graph):
    assert not graph["building_sway"], graph["building_sway"]


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan's algorithm of
    :func:`building_sway.cosim.graph.strongly_connected_components`)."""
    from building_sway.cosim.graph import strongly_connected_components

    nodes = sorted(set(graph) | {t for targets in graph.values() for t in targets})
    edges = [(src, dst) for src in sorted(graph) for dst in sorted(graph[src])]
    return [sorted(scc) for scc in strongly_connected_components(nodes, edges)
            if len(scc) > 1]


def test_no_import_cycles(graph):
    cycles = _cycles(graph)
    assert not cycles, "import cycles:\n  " + "\n  ".join(" <-> ".join(c) for c in cycles)


def test_the_package_lists_every_unit_of_the_layers():
    """``building_sway.__all__``: the version and every unit of the layers block that is
    part of the package (not analysis/ or fmu_src/)."""
    import building_sway

    units = set(_layers()) - {"analysis", "fmu_src"}
    assert set(building_sway.__all__) == units | {"__version__"}


def test_every_public_name_exists():
    """Every name in the ``__all__`` of every module of the library resolves (a name left
    behind by a move makes ``from ... import *`` fail)."""
    import importlib
    import importlib.util

    bad = []
    for name in sorted(_modules()):
        if not name.startswith("building_sway") or name.endswith("__main__"):
            continue
        mod = importlib.import_module(name)
        bad += [f"{name}.{n}" for n in getattr(mod, "__all__", ())
                if not hasattr(mod, n) and importlib.util.find_spec(f"{name}.{n}") is None]
    assert not bad, f"in __all__ but not defined: {bad}"


def test_nothing_imports_fmu_src(graph):
    bad = sorted(f"{src} imports {dst}" for src, targets in graph.items()
                 if _unit(src) != "fmu_src" for dst in targets if _unit(dst) == "fmu_src")
    assert not bad, bad


def test_the_checks_catch_what_they_should(tmp_path):
    """The resolver sees a function-level relative import and a cycle (a test that cannot
    fail proves nothing)."""
    pkg = tmp_path / "building_sway"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from .sub import b\n")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "b.py").write_text("from .. import a\n")
    modules = {"building_sway": pkg / "__init__.py", "building_sway.a": pkg / "a.py",
               "building_sway.sub": pkg / "sub" / "__init__.py",
               "building_sway.sub.b": pkg / "sub" / "b.py"}
    assert _imports("building_sway.a", modules["building_sway.a"], modules) == {
        "building_sway.sub.b"}
    assert _imports("building_sway.sub.b", modules["building_sway.sub.b"], modules) == {
        "building_sway.a"}
    graph = {m: _imports(m, p, modules) for m, p in modules.items()}
    assert _cycles(graph) == [["building_sway.a", "building_sway.sub.b"]]
    assert _cycles({"x": {"y"}, "y": set()}) == []
    assert _violations(graph, {"a": 1, "sub": 2}) == [
        "building_sway.a (layer 1) imports building_sway.sub.b (layer 2)"]
    assert _violations(graph, {"a": 2, "sub": 2}) == []
