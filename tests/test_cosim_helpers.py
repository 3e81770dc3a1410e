"""Shared fixtures and helpers of the co-simulation tests (tests/test_cosim_*.py); no tests.

* :func:`small_fmus` -- session fixture: the test FMUs of ``building_sway.testing.probe_fmus``
  (pythonfmu LinearLag with and without get/set state, C Probe with and without), built once
  into a temporary folder;
* :func:`real_fmus` -- session fixture: the project's BuildingSway and CableCar FMUs
  (``building_sway.fmu.build_fmus``), built once;
* :func:`lag_component`, :func:`write_system` -- small SSP systems for the tests;
* :func:`probe_pair` -- the weak linear pair of two small FMUs, loaded.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import pytest

from building_sway.testing.probe_fmus import build_linear_lag_fmu, build_probe_fmu
from building_sway.cosim.ssp import (
    ComponentSpec, ConnectionSpec, ConnectorSpec, ParameterValue, SystemDescription, write_ssp,
)
from building_sway.cosim.system import load_system

_CACHE: dict[str, dict[str, Path]] = {}


@pytest.fixture(scope="session")
def small_fmus(tmp_path_factory) -> dict[str, Path]:
    """{"lag", "lag_nostate", "probe", "probe_nostate"} -> .fmu path."""
    if "small" not in _CACHE:
        if shutil.which("cc") is None and shutil.which("gcc") is None:
            pytest.skip("no C compiler for the probe FMU")
        out = tmp_path_factory.mktemp("cosim_fmus")
        _CACHE["small"] = {
            "lag": build_linear_lag_fmu(out / "lag" / "LinearLag.fmu"),
            "lag_nostate": build_linear_lag_fmu(out / "lag_nostate" / "LinearLag.fmu",
                                                can_get_and_set_state=False),
            "probe": build_probe_fmu(out / "probe" / "Probe.fmu"),
            "probe_nostate": build_probe_fmu(out / "probe_nostate" / "Probe.fmu",
                                             can_get_and_set_state=False),
        }
    return _CACHE["small"]


@pytest.fixture(scope="session")
def real_fmus(tmp_path_factory) -> dict[str, Path]:
    """{"BuildingSway", "CableCar"} -> .fmu path (the project's FMUs, N = 1)."""
    if "real" not in _CACHE:
        from building_sway.fmu import build_fmus

        _CACHE["real"] = build_fmus(tmp_path_factory.mktemp("cosim_real_fmus"))
    return _CACHE["real"]


def lag_component(name: str, source: str, *, connectors: bool = True, **params
                  ) -> ComponentSpec:
    """A component of a LinearLag/Probe FMU with Real parameter values ``params``."""
    cons = (ConnectorSpec("u", "input", "Real"), ConnectorSpec("y", "output", "Real")) \
        if connectors else ()
    values = tuple(ParameterValue(k, "Integer", int(v)) if k == "fail_status"
                   else ParameterValue(k, "Real", float(v)) for k, v in params.items())
    return ComponentSpec(name=name, source=source, connectors=cons, parameters=values)


def write_system(path: Path, components, connections, files: dict, **kwargs) -> Path:
    """Write an .ssp of ``components`` and ``connections`` (tuples of
    (start_element, start_connector, end_element, end_connector)) embedding ``files``
    (member -> local path)."""
    conns = tuple(c if isinstance(c, ConnectionSpec) else ConnectionSpec(*c)
                  for c in connections)
    desc = SystemDescription(name="test", system="test", components=tuple(components),
                             connections=conns, **kwargs)
    return write_ssp(desc, path, files=files)


def cosim_parser() -> argparse.ArgumentParser:
    """A parser with the co-simulation commands (as building_sway.cli wires them)."""
    from building_sway.cli import Parser
    from building_sway.cli.cosim_commands import add_commands

    parser = Parser(prog="building-sway")
    sub = parser.add_subparsers(dest="command", parser_class=Parser)
    sub.required = True
    add_commands(sub)
    return parser


def probe_pair(small_fmus, tmp_path, name="probe", **lag2):
    """The weak pair of two ``small_fmus[name]`` lags, ``lag2`` with these parameters."""
    src = f"resources/{small_fmus[name].name}"
    comps = [lag_component("lag1", src, a=1.0, k=0.5, x0=1.0),
             lag_component("lag2", src, a=2.0, k=-1.5, **lag2)]
    conns = [("lag2", "y", "lag1", "u"), ("lag1", "y", "lag2", "u")]
    return load_system(write_system(tmp_path / f"{name}.ssp", comps, conns,
                                    {src: small_fmus[name]}))
