"""A system checked against its FMUs: variables, interfaces, connections, parameter values,
order and direct-feedthrough loops.

:func:`load_system` reads an SSP (:mod:`building_sway.cosim.ssp`), extracts every FMU it
names into a private temporary folder, reads their model descriptions with fmpy and checks
that the system fits them. FMUs of FMI 2.0 and 3.0 may be mixed. Each component runs
through its co-simulation interface, or through its model-exchange interface stepped by an
integrator inside the master (:mod:`building_sway.cosim.model_exchange`): the SSP
component's ``implementation`` attribute, then the ``interface`` argument decide, else
co-simulation where the FMU has it.

Every inconsistency raises a :class:`~building_sway.errors.SystemFileError` naming the
component and the variable:

* a missing or unreadable FMU file, an FMU without the requested interface (neither
  co-simulation nor model exchange, or only scheduled execution);
* a declared connector, connection end or parameter name the FMU does not have (with the
  closest names it does have), a connector whose kind or type contradicts the FMU
  variable's causality or type, a parameter value of the wrong type, out of range, an
  enumeration item that does not exist, or for a variable that cannot be set;
* a connection that does not run from an output to an input, between variables of
  different value types without an SSP transformation that converts them, or of a type
  the master cannot transfer (Clock);
* duplicate connections, an input fed by two connections or both connected and bound.

Inputs that are neither connected nor bound keep their start values, as SSP specifies;
each is named in :attr:`System.warnings` (``strict=True`` refuses them instead). A cycle of
direct feedthrough (an output depending directly on an input, by the FMU's
``dependencies``, or on every input where the FMU gives none, as FMI specifies, wired back
to that input) is an algebraic loop: :attr:`System.loops` lists them and the warnings say
so, whatever the coupling algorithm.

The :class:`System` also holds the Gauss-Seidel order and the cycles of its connection
graph (:mod:`building_sway.cosim.graph`). Close it (or use it as a context manager) to
delete the extracted files.
"""

from __future__ import annotations

import difflib
import os
import tempfile
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

from ..archives import extract_all
from ..errors import ParameterError, SystemFileError
from .graph import feedthrough_loops, gauss_seidel_order
from .ssp import ConnectionSpec, SystemDescription, read_ssd
from .ssp_model import SSP_TYPES
from .transforms import affine, connection_map
from .variables import (STRUCTURAL_NOTE, Variable, check_value, parse_value,
                        read_model_description, read_variables)

__all__ = ["ComponentModel", "Coupling", "System", "load_system", "INTERFACES"]

#: The FMI interfaces the master can run a component through.
INTERFACES = ("CoSimulation", "ModelExchange")
_ALIASES = {"cs": "CoSimulation", "co-simulation": "CoSimulation", "cosimulation":
            "CoSimulation", "me": "ModelExchange", "model-exchange": "ModelExchange",
            "modelexchange": "ModelExchange"}

_KIND_TO_CAUSALITY = {"input": ("input",), "output": ("output",),
                      "parameter": ("parameter", "structuralParameter"),
                      "calculatedParameter": ("calculatedParameter",), "inout": ()}
# SSP connector / ssv value types -> the kinds of FMU variable they fit
_SSP_KINDS = {t: (k,) for k, t in SSP_TYPES.items()}


@dataclass(frozen=True, eq=False)
class ComponentModel:
    """One component of a loaded system.

    Attributes
    ----------
    name : str
        Component name in the system (a path ``sub.comp`` inside nested systems).
    fmu_path : Path
        Local FMU file.
    unzipdir : str
        Folder the FMU is extracted to.
    model_description : fmpy.model_description.ModelDescription
    variables : dict
        Name -> :class:`~building_sway.cosim.variables.Variable`.
    parameters : dict
        Name -> :class:`~building_sway.cosim.ssp.ParameterValue` bound in the system file.
    fmi_version : int
        2 or 3.
    interface : str
        ``"CoSimulation"`` or ``"ModelExchange"``: how the master runs it.
    """

    name: str
    fmu_path: Path
    unzipdir: str
    model_description: Any
    variables: dict
    parameters: dict
    fmi_version: int = 2
    interface: str = "CoSimulation"

    @property
    def _interface(self):
        md = self.model_description
        return md.coSimulation if self.interface == "CoSimulation" else md.modelExchange

    @property
    def model_identifier(self) -> str:
        """The model identifier of the interface used (name of the shared library)."""
        return self._interface.modelIdentifier

    @property
    def guid(self) -> str:
        """FMI 2.0 guid or FMI 3.0 instantiationToken."""
        return self.model_description.guid

    @property
    def can_get_and_set_state(self) -> bool:
        """The interface's ``canGetAndSetFMUstate`` capability flag."""
        return bool(self._interface.canGetAndSetFMUstate)

    @property
    def label(self) -> str:
        """``'name' (ModelName FMU, FMI 3.0 CS)`` for messages."""
        kind = "CS" if self.interface == "CoSimulation" else "ME"
        return (f"{self.name!r} ({self.model_identifier} FMU, FMI "
                f"{self.fmi_version}.0 {kind})")

    def outputs(self) -> list[str]:
        """Names of the output variables, in model-description order."""
        return [v.name for v in self.variables.values() if v.causality == "output"]

    def variable(self, name: str, what: str) -> Variable:
        """The variable ``name``; ``SystemFileError`` naming ``what`` and close matches."""
        try:
            return self.variables[name]
        except KeyError:
            close = difflib.get_close_matches(name, list(self.variables), n=3)
            hint = f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""
            raise SystemFileError(
                f"{what}: component {self.name!r} ({self.model_identifier} FMU) has no "
                f"variable {name!r}{hint}") from None


@dataclass(frozen=True)
class Coupling:
    """A resolved connection from an output to an input.

    ``convert`` maps a source value to the destination's (None: passed unchanged); for
    64-bit floats ``factor`` and ``offset`` give the same map, ``y = factor x + offset``
    (an SSP linear transformation composed with a unit conversion).
    """

    source: str
    source_var: Variable
    dest: str
    dest_var: Variable
    factor: float = 1.0
    offset: float = 0.0
    convert: Callable | None = field(default=None, compare=False)
    note: str = ""

    @property
    def label(self) -> str:
        return f"{self.source}.{self.source_var.name} -> {self.dest}.{self.dest_var.name}"

    @property
    def float64(self) -> bool:
        """Both ends 64-bit floats (the master's fast path; factor/offset apply)."""
        return self.source_var.is_float64 and self.dest_var.is_float64


class System:
    """A checked system (see the module docstring); build it with :func:`load_system`.

    Attributes
    ----------
    description : SystemDescription
    components : dict
        Name -> :class:`ComponentModel`, in document order.
    couplings : tuple of Coupling
    order : tuple of str
        Gauss-Seidel stepping order (topological, document order inside cycles).
    cycles : tuple of tuple of str
        Cycles of the connection graph (components).
    loops : tuple of tuple of str
        Direct-feedthrough loops: cycles of ``"<component>.<variable>"`` (inputs and the
        outputs that depend on them directly, through connections).
    unconnected : tuple of str
        Inputs neither connected nor bound: they keep their start values.
    warnings : tuple of str
        What the reader and the checks found worth saying (unsupported SSP elements,
        unconnected inputs, loops).
    """

    def __init__(self, description: SystemDescription, components: dict,
                 couplings: tuple, workdir: tempfile.TemporaryDirectory | None,
                 unconnected: tuple = (), warnings: tuple = ()):
        self.description = description
        self.components = components
        self.couplings = couplings
        self._connected = _connected(couplings)  # (component, input) of every connection
        edges = [(c.source, c.dest) for c in couplings]
        self.order, self.cycles = gauss_seidel_order(list(components), edges)
        self.loops = feedthrough_loops(components, couplings)
        self.unconnected = tuple(unconnected)
        notes = list(warnings)
        for loop in self.loops:
            notes.append("direct-feedthrough loop " + " -> ".join(loop + loop[:1]) + ": an "
                         "algebraic loop, which this master does not iterate; each input of "
                         "it takes the value of the previous communication point (Jacobi) or "
                         "of the component stepped before it (Gauss-Seidel)")
        self.warnings = tuple(notes)
        self._workdir = workdir

    def output_names(self) -> list[str]:
        """``"<component>.<variable>"`` of every output (of any type but Clock) in document
        order."""
        return [f"{c.name}.{v.name}" for c in self.components.values()
                for v in c.variables.values() if v.causality == "output"
                and v.info.kind != "clock"]

    def resolve_output(self, qualified: str) -> tuple[str, Variable]:
        """(component, variable) of an output ``"<component>.<variable>"`` of any type."""
        comp, var = self._split(qualified)
        v = self.components[comp].variable(var, f"output {qualified!r}")
        if v.causality != "output" or v.info.kind == "clock":
            raise SystemFileError(f"{qualified!r} is a {v.type} {v.causality}, not an output "
                                  "that can be recorded")
        return comp, v

    def _split(self, qualified: str) -> tuple[str, str]:
        for comp in sorted(self.components, key=len, reverse=True):
            if qualified.startswith(comp + "."):
                return comp, qualified[len(comp) + 1:]
        raise SystemFileError(f"{qualified!r} is not '<component>.<variable>' of this system "
                              "(components: " + ", ".join(self.components) + ")")

    def settable(self, qualified: str) -> tuple[str, Variable]:
        """(component, variable) of a parameter or an input that is not connected."""
        try:
            comp, var = self._split(qualified)
        except SystemFileError as exc:
            raise ParameterError(str(exc)) from None
        v = self.components[comp].variables.get(var)
        if v is not None and v.causality == "structuralParameter":
            raise ParameterError(f"parameter {qualified!r}: {STRUCTURAL_NOTE}")
        if v is None or v.causality not in ("parameter", "input") \
                or (comp, var) in self._connected or v.variability == "constant":
            raise ParameterError(f"parameter {qualified!r}: component {comp!r} has no "
                                 f"parameter or unconnected input {var!r}")
        return comp, v

    def coerce(self, qualified: str, text: str):
        """The value of the text ``text`` for variable ``"<component>.<variable>"``, typed
        after the FMU variable (``ParameterError`` naming it if the text does not fit)."""
        comp, v = self.settable(qualified)
        return parse_value(v, text, qualified)

    def close(self) -> None:
        """Delete the extracted FMUs."""
        if self._workdir is not None:
            self._workdir.cleanup()
            self._workdir = None

    def __enter__(self) -> "System":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return (f"System({self.description.name!r}, components={list(self.components)}, "
                f"{len(self.couplings)} connections)")


# --- loading the FMUs ----------------------------------------------------------------------
def _fmi_version(unzipdir: Path) -> str | None:
    """fmiVersion of an extracted FMU's model description (None if it cannot be read here)."""
    from lxml import etree

    try:
        root = etree.parse(str(unzipdir / "modelDescription.xml")).getroot()
    except Exception:  # noqa: BLE001 - fmpy reports unreadable FMUs in detail
        return None
    return root.get("fmiVersion")


def _load_fmu(name: str, source: str, local: Path, unzip_root: Path, cache: dict):
    """The FMU at ``local`` extracted (checked once, by :func:`~building_sway.archives.
    extract_all`), then its model description read from the extracted folder."""
    key = str(local.resolve())
    if key in cache:
        return cache[key]
    what = f"component {name!r}: {source!r}"
    unzipdir = extract_all(local, unzip_root / f"fmu{len(cache)}",
                           f"{what} is not a readable FMU")
    version = _fmi_version(unzipdir)
    if version is not None and version.split(".")[0] not in ("2", "3"):
        raise SystemFileError(f"{what} is an FMI {version} FMU; this master runs FMI 2.0 and "
                              "3.0 FMUs")
    cache[key] = (read_model_description(unzipdir, what), str(unzipdir))
    return cache[key]


def _choose_interface(name: str, source: str, md, implementation: str, wanted) -> str:
    label = f"component {name!r}"
    have = [i for i, part in (("CoSimulation", md.coSimulation),
                              ("ModelExchange", md.modelExchange)) if part is not None]
    want = wanted.get(name) if isinstance(wanted, dict) else wanted
    if want is not None:
        want = _ALIASES.get(str(want).strip().lower(), want)
        if want not in INTERFACES:
            raise ParameterError(f"interface = {want!r} is invalid for component {name!r}; "
                                 "valid range: one of 'CoSimulation', 'ModelExchange'")
    if implementation != "any" and want is None:
        want = implementation
    if not have:
        others = " (it has only scheduled execution)" if getattr(
            md, "scheduledExecution", None) is not None else ""
        raise SystemFileError(f"{label}: {source!r} (FMI {md.fmiVersion}) has neither a "
                              f"co-simulation nor a model-exchange interface{others}")
    if want is None:
        return have[0]
    if want not in have:
        raise SystemFileError(f"{label}: {source!r} (FMI {md.fmiVersion}) has no {want} "
                              f"interface (it has {', '.join(have)})")
    return want


def _check_connectors(comp: ComponentModel, spec) -> None:
    for c in spec.connectors:
        var = comp.variable(c.name, f"connector {c.name!r} of component {comp.name!r}")
        allowed = _KIND_TO_CAUSALITY[c.kind]
        if var.causality not in allowed:
            raise SystemFileError(
                f"connector {comp.name}.{c.name} is declared kind={c.kind!r}, but the FMU "
                f"variable has causality {var.causality!r}")
        if c.type and var.info.kind not in _SSP_KINDS.get(c.type, (c.type,)) \
                and c.type != var.type:
            raise SystemFileError(f"connector {comp.name}.{c.name} is declared {c.type}, but the "
                                  f"FMU variable is {var.type}")


def _check_parameters(comp: ComponentModel, units) -> dict:
    """The bound values, checked and in the variables' Python form (a Real given in
    another unit than the variable's converted, SSP 1.0)."""
    from .units import conversion

    values = {}
    for p in comp.parameters.values():
        what = f"parameter value {comp.name}.{p.name}"
        var = comp.variable(p.name, what)
        if var.causality == "structuralParameter":
            raise SystemFileError(f"{what}: {STRUCTURAL_NOTE}")
        if var.causality not in ("parameter", "input"):
            raise SystemFileError(f"{what}: the FMU variable has causality {var.causality!r}; "
                                  "only parameters and inputs can be given values")
        if var.variability == "constant":
            raise SystemFileError(f"{what}: the FMU variable is a constant")
        if var.info.kind not in _SSP_KINDS.get(p.type, ()) and p.type != var.type:
            raise SystemFileError(f"{what} is given as {p.type}, but the FMU variable is "
                                  f"{var.type}")
        value = p.value
        if var.info.kind == "float" and not isinstance(value, bool):
            f, o = conversion(p.unit, var.unit, units, what=what)
            if (f, o) != (1.0, 0.0):
                value = affine(value, f, o)
        try:
            values[p.name] = check_value(var, value, f"{comp.name}.{p.name}")
        except ParameterError as exc:
            raise SystemFileError(str(exc)) from None
    return values


def _couplings(desc: SystemDescription, comps: dict[str, ComponentModel],
               specs: dict) -> tuple[Coupling, ...]:
    out: list[Coupling] = []
    seen: dict[tuple[str, str], ConnectionSpec] = {}
    for c in desc.connections:
        label = c.label
        for elem, conn in ((c.start_element, c.start_connector), (c.end_element, c.end_connector)):
            if elem not in comps:
                close = difflib.get_close_matches(elem, list(comps), n=3)
                hint = f" (did you mean {', '.join(repr(x) for x in close)}?)" if close else ""
                raise SystemFileError(f"{label}: the system has no component {elem!r}{hint}")
            declared = {x.name for x in specs[elem].connectors}
            if declared and conn not in declared:
                raise SystemFileError(f"{label}: component {elem!r} declares no connector "
                                      f"{conn!r} (declared: {', '.join(sorted(declared))})")
        src = comps[c.start_element].variable(c.start_connector, label)
        dst = comps[c.end_element].variable(c.end_connector, label)
        if src.causality != "output":
            raise SystemFileError(f"{label}: {c.start} has causality {src.causality!r}; a "
                                  "connection must start at an output")
        if dst.causality != "input":
            raise SystemFileError(f"{label}: {c.end} has causality {dst.causality!r}; a "
                                  "connection must end at an input")
        if "clock" in (src.info.kind, dst.info.kind):
            raise SystemFileError(f"{label}: Clock variables cannot be connected by this "
                                  "master (no scheduled execution)")
        if src.size != dst.size:
            raise SystemFileError(f"{label}: {c.start} has {src.size} values (shape "
                                  f"{src.shape}) but {c.end} has {dst.size} (shape {dst.shape})")
        key = (c.end_element, c.end_connector)
        if key in seen:
            prev = seen[key]
            if prev.start == c.start:
                raise SystemFileError(f"duplicate connection {c.start} -> {c.end}")
            raise SystemFileError(f"input {c.end} is connected twice (from {prev.start} and "
                                  f"{c.start})")
        seen[key] = c
        if c.end_connector in comps[c.end_element].parameters:
            raise SystemFileError(f"input {c.end} is both connected (from {c.start}) and given "
                                  "a value in the parameter bindings")
        factor, offset, convert, note = connection_map(
            c, src, dst, label, desc.units, _unit(specs[c.start_element], c.start_connector),
            _unit(specs[c.end_element], c.end_connector))
        out.append(Coupling(c.start_element, src, c.end_element, dst, factor, offset, convert,
                            note))
    return tuple(out)


def _unit(spec, connector: str) -> str | None:
    """The unit declared on a component's connector (None: not declared)."""
    for c in spec.connectors:
        if c.name == connector:
            return c.unit
    return None


def _connected(couplings) -> set[tuple[str, str]]:
    return {(c.dest, c.dest_var.name) for c in couplings}


def _unconnected(comps: dict[str, ComponentModel], couplings, strict: bool) -> list[str]:
    connected = _connected(couplings)
    out = []
    for comp in comps.values():
        for v in comp.variables.values():
            if v.causality == "input" and (comp.name, v.name) not in connected \
                    and v.name not in comp.parameters:
                if strict:
                    raise SystemFileError(
                        f"input {comp.name}.{v.name} is not connected and has no value in "
                        "the system file: connect it, or bind a value to it in the "
                        "component's ssd:ParameterBindings (without strict checking it "
                        f"keeps the FMU's start value {v.start!r})")
                out.append(f"{comp.name}.{v.name}")
    return out


def load_system(path: str | os.PathLike, *, strict: bool = False, interface=None) -> System:
    """Read and check a system: an ``.ssp`` archive, a folder with ``SystemStructure.ssd``,
    or an ``.ssd`` file (FMU sources relative to it).

    Parameters
    ----------
    path : path
    strict : bool
        Refuse inputs that are neither connected nor bound (default: they keep their start
        value, with a warning).
    interface : str or dict, optional
        ``"CoSimulation"`` / ``"cs"`` or ``"ModelExchange"`` / ``"me"`` for every component,
        or ``{component: interface}``; default: the SSP ``implementation`` attribute, then
        co-simulation where the FMU has it.

    Returns
    -------
    System
        Close it to delete the extracted FMUs.

    Raises
    ------
    SystemFileError
        See the module docstring; the message names the component and the variable.
    """
    desc, reader = read_ssd(path)
    workdir = tempfile.TemporaryDirectory(prefix="building_sway_system_")
    try:
        root = Path(workdir.name)
        cache: dict = {}
        comps: dict[str, ComponentModel] = {}
        specs = {c.name: c for c in desc.components}
        for spec in desc.components:
            label = f"component {spec.name!r}"
            if not reader.exists(spec.source):
                raise SystemFileError(f"{label}: FMU file {spec.source!r} is missing (looked in "
                                      f"{reader.label if reader.archive else reader.local_path(spec.source)})")
            local = reader.extract(spec.source, root / "sources")
            md, unzipdir = _load_fmu(spec.name, spec.source, local, root / "unzipped", cache)
            chosen = _choose_interface(spec.name, spec.source, md,
                                       spec.implementation, interface)
            try:
                variables = read_variables(md)
            except SystemFileError as exc:
                raise SystemFileError(f"{label}: {exc}") from None
            comp = ComponentModel(name=spec.name, fmu_path=local, unzipdir=unzipdir,
                                  model_description=md, variables=variables,
                                  parameters={p.name: p for p in spec.parameters},
                                  fmi_version=int(md.fmiVersion.split(".")[0]),
                                  interface=chosen)
            _check_connectors(comp, spec)
            # the values checked, in the FMU variables' units
            comp.parameters.update({n: replace(comp.parameters[n], value=v, unit=None)
                                    for n, v in _check_parameters(comp, desc.units).items()})
            comps[spec.name] = comp
        _check_once_per_process(comps)
        couplings = _couplings(desc, comps, specs)
        unconnected = _unconnected(comps, couplings, strict)
    except BaseException:
        reader.close()
        workdir.cleanup()
        raise
    reader.close()
    notes = list(desc.warnings)
    if unconnected:
        notes.append("inputs neither connected nor given a value keep their start values: "
                     + ", ".join(unconnected))
    return System(desc, comps, couplings, workdir, tuple(unconnected), tuple(notes))


def _check_once_per_process(comps: dict[str, ComponentModel]) -> None:
    by_lib: dict[str, list[str]] = {}
    for c in comps.values():
        if c._interface.canBeInstantiatedOnlyOncePerProcess:
            by_lib.setdefault(c.unzipdir, []).append(c.name)
    for names in by_lib.values():
        if len(names) > 1:
            raise SystemFileError(f"components {', '.join(map(repr, names))} share an FMU that "
                                  "can be instantiated only once per process")
