"""Build a system in code: FMUs, parameter values and connections, written as an SSP.

:class:`SystemBuilder` reads each FMU's model description, declares its inputs and outputs
as SSP connectors (with their types and units, as SSP tools such as libcosim expect), takes
parameter values in the variables' own types and writes an ``.ssp`` archive with the FMUs
inside, ready for :func:`~building_sway.cosim.system.load_system`::

    from building_sway.cosim import SystemBuilder, MasterConfig, load_system, run_cosim

    b = SystemBuilder("demo")
    b.add("source", "Dahlquist.fmu", parameters={"k": 2.0})
    b.add("sink", "Feedthrough.fmu")
    b.connect("source.x", "sink.Float64_continuous_input")
    with load_system(b.write("demo.ssp", stop_time=2.0, step=0.1)) as system:
        result = run_cosim(system, MasterConfig(step=0.1, t_end=2.0))
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping

from ..errors import SystemFileError
from ..validation import range_error
from .ssp import (ComponentSpec, ConnectionSpec, ConnectorSpec, EnumerationType,
                  ParameterValue, SystemDescription, write_ssp)
from .ssp_model import SSP_TYPES
from .ssp_parse import INT32
from .variables import STRUCTURAL_NOTE, check_value, read_model_description, read_variables

__all__ = ["SystemBuilder", "connectors_of", "enumerations_of", "parameter_values",
           "SSP_TYPES"]



def connectors_of(variables) -> tuple[ConnectorSpec, ...]:
    """SSP connectors of every input and output of an FMU (``variables``: its
    :func:`~building_sway.cosim.variables.read_variables`); an enumeration connector names
    its type (:func:`enumerations_of`)."""
    out = []
    for v in variables.values():
        if v.causality in ("input", "output") and v.info.kind in SSP_TYPES:
            out.append(ConnectorSpec(v.name, v.causality, SSP_TYPES[v.info.kind],
                                     v.unit or None, enumeration=v.declared_type
                                     if v.info.kind == "enum" else None))
    return tuple(out)


def enumerations_of(variables) -> dict[str, EnumerationType]:
    """The enumeration types of an FMU's variables, for ``ssd:Enumerations``."""
    return {v.declared_type: EnumerationType(tuple(v.items.items()))
            for v in variables.values()
            if v.info.kind == "enum" and v.declared_type and v.items}


def parameter_values(variables, values: Mapping[str, Any], what: str
                     ) -> tuple[ParameterValue, ...]:
    """``values`` (``{variable: value}``) as SSP parameter values of the FMU variables'
    types (``variables``: its :func:`~building_sway.cosim.variables.read_variables`;
    checked: ``ParameterError`` naming ``what.variable``); enumerations may be given by
    item name or value."""
    out = []
    for name, value in values.items():
        v = variables.get(name)
        if v is not None and v.causality == "structuralParameter":
            raise SystemFileError(f"{what}.{name}: {STRUCTURAL_NOTE}")
        if v is None or v.causality not in ("parameter", "input"):
            raise SystemFileError(f"{what}: the FMU has no parameter or input {name!r}")
        value = check_value(v, value, f"{what}.{name}")
        if v.info.kind == "int":  # SSP 1.0 ssv:Integer holds a 32-bit integer
            lo, hi = INT32
            for x in (value if isinstance(value, tuple) else (value,)):
                if not lo <= x <= hi:
                    raise range_error(f"{what}.{name}", x, "-", f"[{lo}, {hi}]",
                                      "an SSP ssv:Integer parameter value is 32 bits")
        if v.info.kind == "enum":
            value = v.item_name(value) or value
        out.append(ParameterValue(name, SSP_TYPES[v.info.kind], value,
                                  enumeration=v.declared_type if v.info.kind == "enum"
                                  else None))
    return tuple(out)


class SystemBuilder:
    """A system under construction (see the module docstring).

    Parameters
    ----------
    name : str
        Name of the system (and of the SSP description).
    connector_types : tuple of str, optional
        Declare connectors of these SSP types only (default all); for tools that read
        only some (libcosim aborts on ``ssc:Enumeration``: ``("Real", "Integer",
        "Boolean", "String")``).
    """

    def __init__(self, name: str = "system", *, connector_types: tuple[str, ...] | None = None):
        self.name = name
        self._types = connector_types
        self._components: list[ComponentSpec] = []
        self._files: dict[str, Path] = {}  # archive member -> FMU file
        self._variables: dict[tuple, dict] = {}  # (resolved path, mtime, size) -> variables
        self._connections: list[ConnectionSpec] = []
        self._enumerations: dict[str, EnumerationType] = {}

    def add(self, name: str, fmu: str | os.PathLike, *, parameters: Mapping[str, Any] = None,
            interface: str = "any") -> "SystemBuilder":
        """Add a component ``name`` running ``fmu`` with optional parameter (or unconnected
        input) values; ``interface``: ``"any"``, ``"CoSimulation"`` or ``"ModelExchange"``."""
        if any(c.name == name for c in self._components):
            raise SystemFileError(f"component name {name!r} is used twice")
        fmu = Path(fmu)
        if not fmu.is_file():
            raise SystemFileError(f"component {name!r}: FMU file {str(fmu)!r} does not exist")
        stat = fmu.stat()
        key = (fmu.resolve(), stat.st_mtime_ns, stat.st_size)  # a rewritten FMU is read again
        if key not in self._variables:
            self._variables[key] = read_variables(read_model_description(fmu, str(fmu)))
        variables = self._variables[key]
        member = next((m for m, p in self._files.items() if p.resolve() == key[0]), None)
        if member is None:
            member = f"resources/{fmu.name}"
            k = 1
            while member in self._files:
                k += 1
                member = f"resources/{fmu.stem}_{k}{fmu.suffix}"
            self._files[member] = fmu
        for key, enum in (enumerations_of(variables).items() if self._types is None
                          or "Enumeration" in self._types else ()):
            if self._enumerations.setdefault(key, enum) != enum:
                raise SystemFileError(f"component {name!r}: its enumeration {key!r} has other "
                                      "items than the one of that name already in the system")
        connectors = tuple(c for c in connectors_of(variables)
                           if self._types is None or c.type in self._types)
        self._components.append(ComponentSpec(
            name, member, connectors=connectors,
            parameters=parameter_values(variables, parameters or {}, name),
            implementation=interface))
        return self

    def connect(self, source: str, dest: str, *, factor: float | None = None,
                offset: float | None = None, transformation=None) -> "SystemBuilder":
        """Connect output ``"comp.var"`` to input ``"comp.var"``, optionally through a linear
        transformation (``factor``, ``offset``; factor 1 and offset 0 is none) or another SSP
        ``transformation`` (not both: ``TypeError``)."""
        (a, x), (b, y) = self._split(source), self._split(dest)
        self._connections.append(ConnectionSpec(a, x, b, y, transformation, factor=factor,
                                                offset=offset))
        return self

    def _split(self, qualified: str) -> tuple[str, str]:
        for c in sorted(self._components, key=lambda c: len(c.name), reverse=True):
            if qualified.startswith(c.name + "."):
                return c.name, qualified[len(c.name) + 1:]
        raise SystemFileError(f"{qualified!r} is not '<component>.<variable>' of a component "
                              "added so far")

    def description(self, *, start_time: float = 0.0, stop_time: float | None = None,
                    step: float | None = None) -> SystemDescription:
        """The :class:`~building_sway.cosim.ssp.SystemDescription` built so far."""
        return SystemDescription(self.name, self.name, tuple(self._components),
                                 tuple(self._connections), start_time=start_time,
                                 stop_time=stop_time, step=step,
                                 enumerations=dict(self._enumerations))

    def write(self, path: str | os.PathLike, *, start_time: float = 0.0,
              stop_time: float | None = None, step: float | None = None) -> Path:
        """Write the system as an ``.ssp`` archive holding the FMUs (atomically)."""
        desc = self.description(start_time=start_time, stop_time=stop_time, step=step)
        return write_ssp(desc, path, files=dict(self._files))
