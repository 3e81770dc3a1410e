"""Behaviour common to the project's FMU slaves (pythonfmu 0.7.0 ``Fmi2Slave``).

What pythonfmu's C++ wrapper does with a slave, and what this class does about it:

* A Python exception escaping any slave method makes pythonfmu return ``fmi2Fatal`` and
  release the instance's Python objects (the instance is then unusable, and freeing it may
  crash the host). So no method here lets an exception out: a refused call or a failure is
  logged with status *error* and the method returns normally. The FMU's native shim
  (``building_sway/fmu/shim``) sees the error message and returns ``fmi2Error`` for that call.
* The return values of ``setup_experiment`` and of the mode changes are ignored by
  pythonfmu, and ``do_step`` returning False becomes ``fmi2Discard``: again the logged error
  makes the shim return ``fmi2Error``.
* pythonfmu's default FMU state holds only the registered variables; here
  :meth:`_get_fmu_state` returns everything (lifecycle, time, the subclass's internal state
  such as the integrator state or the random generator), and the state is serialized as JSON
  (floats by ``repr``, so the round trip is exact).

The calls of every communication step (``do_step``, ``get_real``, ``set_real``) do the same
checks as the rest, written inline (no decorator) and with what depends only on the
variables computed once: the inputs to check, and per value-reference list the variables'
names and the lifecycle phases in which all of them may be set. Whenever a check would fail,
they fall back to the plain code (``_checked_step``, the per-variable setters), so refusals,
their messages and what a refused call leaves changed are exactly those of the plain code.

Lifecycle enforced (FMI 2.0, section 4.2.4): parameters may be set until
``fmi2ExitInitializationMode``; inputs from initialization on; ``fmi2DoStep`` needs a
positive finite step starting at the current time and ending no later than the stop time,
and finite inputs. Bad parameters make ``fmi2ExitInitializationMode`` fail, with the
reason from the parameter dataclasses' validation in the log; the instance then refuses to
step until it is reset.
"""

from __future__ import annotations

import functools
import json
import math
import sys
import traceback
from dataclasses import dataclass
from typing import Any, Callable
from xml.etree.ElementTree import Element

from pythonfmu import (DefaultExperiment, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability,
                       Integer, Real, String)
from pythonfmu.enums import Fmi2Status

from building_sway.params import field_info

__all__ = ["FMUCallError", "Var", "SlaveBase", "parameter_vars", "STATE_FORMAT", "ENTRY_NAMESPACES"]

#: References to the namespaces of the FMU entry scripts, one per execution of their text:
#: pythonfmu 0.7.0 drops one reference to that namespace on every fmi2Instantiate (see the
#: entry-script template, building_sway/fmu/bundle.py); these keep it alive. Grows by one
#: pointer per instantiation.
ENTRY_NAMESPACES: list = []

#: Tag of the FMU-state layout (bump when it changes; older states are then refused).
STATE_FORMAT = "building-sway-fmu-state/1"

#: Relative tolerance on communication points (start of a step versus the FMU's time, end
#: of a step versus the stop time), scaled by max(1, |t|) [s].
TIME_TOLERANCE = 1e-9

#: Most value-reference lists remembered per instance by get_real and set_real.
_VR_CACHE_SIZE = 256

_INF = math.inf
_isfinite = math.isfinite

# SI base-unit exponents of the units the FMUs use (FMI 2.0 <BaseUnit>).
_BASE_UNITS: dict[str, dict[str, int]] = {
    "m": {"m": 1}, "m/s": {"m": 1, "s": -1}, "m/s2": {"m": 1, "s": -2},
    "m/s3": {"m": 1, "s": -3}, "kg": {"kg": 1}, "kg/m": {"kg": 1, "m": -1},
    "N": {"kg": 1, "m": 1, "s": -2}, "Hz": {"s": -1}, "rad": {"rad": 1}, "s": {"s": 1},
    "m2/s3": {"m": 2, "s": -3}, "rad/s": {"rad": 1, "s": -1},
}


class FMUCallError(ValueError):
    """A refused FMI call (bad argument, wrong lifecycle state): nothing was changed."""


@dataclass(frozen=True)
class Var:
    """One FMU variable.

    Attributes
    ----------
    name : str
        FMU variable name (for parameters: the dataclass field name).
    kind : str
        ``"Real"``, ``"Integer"`` or ``"String"``.
    causality : str
        ``"parameter"`` (variability fixed, initial exact), ``"input"`` or ``"output"``
        (Real, continuous).
    start : Any
        Start value (parameters and inputs); outputs start at 0.
    unit : str
        Unit ('' for dimensionless).
    description : str
    initial_dependencies : tuple of str
        Outputs only: the parameters and inputs whose values at initialization determine
        the output's initial value (ModelStructure/InitialUnknowns).
    feedthrough : tuple of str
        Outputs only: inputs the output depends on directly at a communication point
        (ModelStructure/Outputs); empty for every output of these FMUs.
    derivative_of : str
        Real variables: the variable this one is the time derivative of (FMI's
        ``derivative`` attribute; for inputs it tells a master that they are Taylor data
        of one signal); '' for none.
    """

    name: str
    kind: str
    causality: str
    start: Any = None
    unit: str = ""
    description: str = ""
    initial_dependencies: tuple[str, ...] = ()
    feedthrough: tuple[str, ...] = ()
    derivative_of: str = ""


def parameter_vars(names) -> tuple[Var, ...]:
    """FMU parameters for dataclass fields ``names``, with the fields' defaults, units,
    descriptions and valid ranges (``building_sway.params.field_info``)."""
    info = field_info()
    out = []
    for name in names:
        meta = info[name]
        kind = "String" if meta["choices"] is not None else (
            "Integer" if meta["integer"] else "Real")
        unit = "" if meta["unit"] in ("", "-") else meta["unit"]
        text = f"{meta['doc']} ({meta['symbol']}; valid range {meta['range']})"
        out.append(Var(name, kind, "parameter", start=meta["default"], unit=unit,
                       description=text))
    return tuple(out)


def _fmi_call(fallback: Any = None):
    """Run an FMI-facing method without letting an exception reach pythonfmu.

    :class:`FMUCallError` (a refused call) is logged as an error and leaves the instance as
    it was; any other exception is a failure that also puts the instance into the error
    state. ``fallback`` (a value, or a callable of the call's arguments) is returned then.
    """
    def decorate(method: Callable) -> Callable:
        @functools.wraps(method)
        def call(self, *args):
            try:
                return method(self, *args)
            except FMUCallError as exc:
                self._log_error(f"{method.__name__}: {exc}")
            except Exception as exc:  # noqa: BLE001 - nothing may reach pythonfmu's C++
                self._fail(f"{method.__name__} failed: {type(exc).__name__}: {exc}",
                           traceback.format_exc())
            return fallback(*args) if callable(fallback) else fallback
        return call
    return decorate


def _start_value(v: Var):
    if v.kind == "Real":
        return 0.0 if v.start is None else float(v.start)
    return int(v.start) if v.kind == "Integer" else str(v.start)


def _finite(name: str, value, unit: str = "") -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise FMUCallError(f"{name} = {value!r} is not a number") from None
    if not math.isfinite(x):
        raise FMUCallError(f"{name} = {x!r}{' ' + unit if unit else ''} is not finite")
    return x


class SlaveBase(Fmi2Slave):
    """Common FMI behaviour; subclasses define :meth:`variables`, :meth:`_initialize`,
    :meth:`_advance`, :meth:`_model_state` and :meth:`_restore_model_state`.

    The instance keeps every variable value in ``_values`` (name -> Python float, int or
    str) and its lifecycle in ``_phase``: ``"instantiated"``, ``"initialization"``,
    ``"stepping"``, ``"terminated"``; ``_error`` holds the reason of a failure that stops
    the instance (empty otherwise).
    """

    #: The default experiment of every FMU of the project, the paper's run: 0-60 s, step
    #: 0.01 s (pythonfmu reads it from the class).
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=60.0, step_size=0.01)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._vars: dict[str, Var] = {v.name: v for v in self.variables()}
        self._values: dict[str, Any] = {v.name: _start_value(v) for v in self._vars.values()}
        self._phase = "instantiated"
        self._error = ""
        self._start_time = 0.0
        self._stop_time: float | None = None
        self._time = 0.0
        for v in self._vars.values():
            self._register(v)
        # Hot-path caches (the variables never change after registration): the inputs
        # checked by do_step, and the value-reference lists seen by get_real / set_real.
        self._input_names = tuple(v.name for v in self._vars.values() if v.causality == "input")
        self._real_get_cache: dict[tuple, tuple[str, ...]] = {}
        self._real_set_cache: dict[tuple, tuple[tuple[str, ...], frozenset]] = {}
        self._forget_repeated_resources_path()

    # --- to be provided by subclasses ----------------------------------------------------
    @classmethod
    def variables(cls) -> tuple[Var, ...]:  # pragma: no cover - abstract
        raise NotImplementedError

    def _initialize(self) -> None:  # pragma: no cover - abstract
        """Validate the parameters, set the internal state and the outputs at the start
        time; raise ``ValueError`` (e.g. ``ParameterError``) naming a bad parameter."""
        raise NotImplementedError

    def _advance(self, t: float, h: float) -> None:  # pragma: no cover - abstract
        """Advance the internal state and the outputs from t to t + h [s]."""
        raise NotImplementedError

    def _model_state(self) -> dict:  # pragma: no cover - abstract
        """The internal state as JSON-compatible data (new objects, no aliasing)."""
        raise NotImplementedError

    def _restore_model_state(self, data: dict) -> None:  # pragma: no cover - abstract
        """Inverse of :meth:`_model_state`; rebuild derived objects from ``_values``."""
        raise NotImplementedError

    # --- registration ----------------------------------------------------------------------
    def _register(self, v: Var) -> None:
        cls = {"Real": Real, "Integer": Integer, "String": String}[v.kind]
        if v.causality == "parameter":
            extra = dict(variability=Fmi2Variability.fixed, initial=Fmi2Initial.exact)
        elif v.kind == "Real":
            extra = dict(variability=Fmi2Variability.continuous)
        else:
            extra = dict(variability=Fmi2Variability.discrete)
        values = self._values
        self.register_variable(
            cls(v.name, causality=Fmi2Causality[v.causality], description=v.description,
                getter=lambda name=v.name: values[name],
                setter=lambda value, name=v.name: self._set_value(name, value), **extra),
            nested=False)

    def _forget_repeated_resources_path(self) -> None:
        """pythonfmu puts the resources folder at the front of ``sys.path`` on every
        instantiation; keep one entry so a host instantiating many times does not grow it."""
        path = self.resources
        if path and sys.path.count(path) > 1:
            first = sys.path.index(path)
            sys.path[first + 1:] = [p for p in sys.path[first + 1:] if p != path]

    # --- logging and failure ---------------------------------------------------------------
    def _log_error(self, message: str) -> None:
        self.log(f"{self.instance_name}: {message}", Fmi2Status.error)

    def _log_info(self, message: str) -> None:
        """Log ``message`` with status OK (passed to the host with debug logging on)."""
        self.log(f"{self.instance_name}: {message}", Fmi2Status.ok)

    def _fail(self, reason: str, details: str = "") -> None:
        """Enter the error state (kept until fmi2Reset) and log the reason."""
        self._error = reason
        self._log_error(reason + (f"\n{details}" if details else ""))

    # --- variable access -------------------------------------------------------------------
    def _set_value(self, name: str, value) -> None:
        v = self._vars[name]
        if v.causality == "output":
            raise FMUCallError(f"{name} is an output and cannot be set")
        if v.causality == "parameter" and self._phase not in ("instantiated", "initialization"):
            raise FMUCallError(
                f"{name} is a fixed parameter: it can be set only before "
                f"fmi2ExitInitializationMode (the instance is in state {self._phase!r})")
        if v.causality == "input" and self._phase == "terminated":
            raise FMUCallError(f"{name} cannot be set after fmi2Terminate")
        if v.kind == "Real":
            value = float(value)
        elif v.kind == "Integer":
            value = int(value)
        else:
            value = str(value)
        self._values[name] = value

    def _checked(self, vrs, kind: type):
        out = []
        for vr in vrs:
            var = self.vars.get(int(vr))
            if var is None:
                raise FMUCallError(f"there is no variable with value reference {vr}")
            if not isinstance(var, kind):
                raise FMUCallError(f"variable {var.name!r} (value reference {vr}) is not of "
                                   f"type {kind.__name__}")
            out.append(var)
        return out

    def _set(self, vrs, values, kind: type) -> None:
        variables = self._checked(vrs, kind)
        if len(values) != len(variables):
            raise FMUCallError(f"{len(variables)} value references but {len(values)} values")
        for var, value in zip(variables, values):
            var.setter(value)

    def _real_names(self, vrs, cache: dict, key):
        """Names of the Real variables ``vrs`` (checked by :meth:`_checked`, which raises
        for a bad one), cached in ``cache`` under ``key`` (``tuple(vrs)``) when hashable."""
        names = tuple(var.name for var in self._checked(vrs, Real))
        try:
            if len(cache) >= _VR_CACHE_SIZE:
                cache.clear()
            cache[key] = names
        except TypeError:  # unhashable value references: not cached
            pass
        return names

    def get_real(self, vrs):
        # The hot path of every communication step: what @_fmi_call and _checked do, with
        # the checks of a value-reference list done once and cached.
        try:
            key = tuple(vrs)
            try:
                names = self._real_get_cache[key]
            except (KeyError, TypeError):
                names = self._real_names(vrs, self._real_get_cache, key)
            values = self._values
            return [float(values[name]) for name in names]
        except FMUCallError as exc:
            self._log_error(f"get_real: {exc}")
        except Exception as exc:  # noqa: BLE001 - nothing may reach pythonfmu's C++
            self._fail(f"get_real failed: {type(exc).__name__}: {exc}", traceback.format_exc())
        return [math.nan] * len(vrs)

    @_fmi_call(fallback=lambda vrs: [0] * len(vrs))
    def get_integer(self, vrs):
        return [int(var.getter()) for var in self._checked(vrs, Integer)]

    @_fmi_call(fallback=lambda vrs: [False] * len(vrs))
    def get_boolean(self, vrs):
        raise FMUCallError("this FMU has no Boolean variables")

    @_fmi_call(fallback=lambda vrs: [""] * len(vrs))
    def get_string(self, vrs):
        return [str(var.getter()) for var in self._checked(vrs, String)]

    def _real_set_entry(self, vrs, key):
        """``(names, phases)`` for set_real on ``vrs``: the variables' names and the
        lifecycle phases in which :meth:`_set_value` accepts all of them (empty if one is
        an output); cached under ``key``."""
        variables = self._checked(vrs, Real)
        causalities = {self._vars[var.name].causality for var in variables}
        phases = {"instantiated", "initialization", "stepping"}
        if "parameter" in causalities:
            phases -= {"stepping"}
        if "output" in causalities:
            phases = set()
        entry = (tuple(var.name for var in variables), frozenset(phases))
        try:
            if len(self._real_set_cache) >= _VR_CACHE_SIZE:
                self._real_set_cache.clear()
            self._real_set_cache[key] = entry
        except TypeError:  # unhashable value references: not cached
            pass
        return entry

    def set_real(self, vrs, values):
        # The hot path: what @_fmi_call and _set do. When every variable may be set in the
        # current phase, the values are stored directly (float(), in order, as the setters
        # do); otherwise the per-variable setters run and refuse with their own message.
        try:
            key = tuple(vrs)
            try:
                names, phases = self._real_set_cache[key]
            except (KeyError, TypeError):
                names, phases = self._real_set_entry(vrs, key)
            if len(values) != len(names):
                raise FMUCallError(f"{len(names)} value references but {len(values)} values")
            if self._phase in phases:
                store = self._values
                for name, value in zip(names, values):
                    store[name] = float(value)
            else:
                self._set(vrs, values, Real)
        except FMUCallError as exc:
            self._log_error(f"set_real: {exc}")
        except Exception as exc:  # noqa: BLE001 - nothing may reach pythonfmu's C++
            self._fail(f"set_real failed: {type(exc).__name__}: {exc}", traceback.format_exc())

    @_fmi_call()
    def set_integer(self, vrs, values):
        self._set(vrs, values, Integer)

    @_fmi_call()
    def set_boolean(self, vrs, values):
        raise FMUCallError("this FMU has no Boolean variables")

    @_fmi_call()
    def set_string(self, vrs, values):
        self._set(vrs, values, String)

    # --- lifecycle ---------------------------------------------------------------------------
    def _require_phase(self, call: str, *phases: str) -> None:
        if self._phase not in phases:
            raise FMUCallError(f"{call} is not allowed in state {self._phase!r} (allowed in: "
                               f"{', '.join(phases)})")

    @_fmi_call()
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._require_phase("fmi2SetupExperiment", "instantiated")
        start = _finite("startTime", start_time, "s")
        stop = None if stop_time is None else _finite("stopTime", stop_time, "s")
        if stop is not None and stop < start:
            raise FMUCallError(f"stopTime = {stop!r} s is before startTime = {start!r} s")
        self._start_time, self._stop_time, self._time = start, stop, start

    @_fmi_call()
    def enter_initialization_mode(self):
        self._require_phase("fmi2EnterInitializationMode", "instantiated")
        self._phase = "initialization"

    @_fmi_call()
    def exit_initialization_mode(self):
        self._require_phase("fmi2ExitInitializationMode", "initialization")
        self._time = self._start_time
        try:
            self._initialize()
        except ValueError as exc:  # ParameterError and the slaves' own checks
            self._fail(f"invalid parameters: {exc}")
            return
        self._phase = "stepping"

    def do_step(self, current_time, step_size):
        # The hot path: when every check of _checked_step passes (the usual case), the same
        # conditions evaluated inline; anything else goes through _checked_step, which
        # refuses with the reason.
        try:
            t, h = current_time, step_size
            if (self._error or self._phase != "stepping" or type(t) is not float
                    or type(h) is not float or not (0.0 < h < _INF and -_INF < t < _INF)):
                return self._checked_step(t, h)
            at = t if t >= 0.0 else -t
            if abs(t - self._time) > TIME_TOLERANCE * (at if at > 1.0 else 1.0):
                return self._checked_step(t, h)
            end = t + h
            stop = self._stop_time
            if stop is not None:
                at = stop if stop >= 0.0 else -stop
                if end - stop > TIME_TOLERANCE * (at if at > 1.0 else 1.0):
                    return self._checked_step(t, h)
            values = self._values
            for name in self._input_names:
                if not _isfinite(values[name]):
                    return self._checked_step(t, h)
            self._advance(t, h)
            self._time = end
            return True
        except FMUCallError as exc:
            self._log_error(f"do_step: {exc}")
        except Exception as exc:  # noqa: BLE001 - nothing may reach pythonfmu's C++
            self._fail(f"do_step failed: {type(exc).__name__}: {exc}", traceback.format_exc())
        return False

    def _checked_step(self, current_time, step_size):
        """do_step with every check spelled out (raises FMUCallError with the reason)."""
        if self._error:
            raise FMUCallError(f"the instance failed earlier and must be reset: {self._error}")
        self._require_phase("fmi2DoStep", "stepping")
        t = _finite("currentCommunicationPoint", current_time, "s")
        h = _finite("communicationStepSize", step_size, "s")
        if not h > 0.0:
            raise FMUCallError(f"communicationStepSize = {h!r} s must be > 0")
        if abs(t - self._time) > TIME_TOLERANCE * max(1.0, abs(t)):
            raise FMUCallError(f"currentCommunicationPoint = {t!r} s differs from the FMU's "
                               f"time {self._time!r} s (the end of the previous step)")
        end = t + h
        if self._stop_time is not None and \
                end - self._stop_time > TIME_TOLERANCE * max(1.0, abs(self._stop_time)):
            raise FMUCallError(f"the step [{t!r}, {end!r}] s ends after stopTime = "
                               f"{self._stop_time!r} s")
        for v in self._vars.values():
            if v.causality == "input" and not math.isfinite(self._values[v.name]):
                raise FMUCallError(f"input {v.name} = {self._values[v.name]!r}"
                                   f"{' ' + v.unit if v.unit else ''} is not finite")
        self._advance(t, h)
        self._time = end
        return True

    @_fmi_call()
    def terminate(self):
        self._phase = "terminated"

    # --- FMU state ---------------------------------------------------------------------------
    @_fmi_call(fallback=lambda: {"format": "invalid", "reason": "fmi2GetFMUstate failed"})
    def _get_fmu_state(self):
        return {
            "format": STATE_FORMAT, "model": self.modelName, "phase": self._phase,
            "error": self._error, "start_time": self._start_time, "stop_time": self._stop_time,
            "time": self._time, "values": dict(self._values),
            "model_state": self._model_state() if self._has_model_state() else None,
        }

    @_fmi_call()
    def _set_fmu_state(self, state):
        if not isinstance(state, dict) or state.get("format") != STATE_FORMAT:
            why = state.get("reason") if isinstance(state, dict) else None
            raise FMUCallError(f"not an FMU state of this FMU (expected format {STATE_FORMAT!r})"
                               + (f": {why}" if why else ""))
        if state.get("model") != self.modelName:
            raise FMUCallError(f"the FMU state belongs to model {state.get('model')!r}, not "
                               f"{self.modelName!r}")
        values = state["values"]
        if set(values) != set(self._values):
            raise FMUCallError("the FMU state does not hold this FMU's variables")
        self._values.update(values)
        self._phase = state["phase"]
        self._error = state["error"]
        self._start_time = state["start_time"]
        self._stop_time = state["stop_time"]
        self._time = state["time"]
        if self._has_model_state():
            self._restore_model_state(state["model_state"])

    def _has_model_state(self) -> bool:
        return self._phase in ("stepping", "terminated") and not self._error

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        return json.dumps(state, separators=(",", ":")).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(data) -> dict:
        try:
            state = json.loads(bytes(data).decode("utf-8"))
        except Exception as exc:  # noqa: BLE001 - reported when the state is set
            return {"format": "invalid", "reason": f"cannot decode the serialized state: {exc}"}
        return state if isinstance(state, dict) else {"format": "invalid"}

    # --- model description (build time) ----------------------------------------------------
    def to_xml(self, model_options: dict | None = None) -> Element:
        """pythonfmu's model description, completed: capabilities, units, exact start values
        and the full ModelStructure (Outputs with dependencies, InitialUnknowns)."""
        root = super().to_xml(model_options or {})
        _complete_model_description(root, self._vars)
        return root


def _complete_model_description(root: Element, variables: dict[str, Var]) -> None:
    cosim = root.find("CoSimulation")
    cosim.attrib.update(
        needsExecutionTool="false", canHandleVariableCommunicationStepSize="true",
        canInterpolateInputs="false", canBeInstantiatedOnlyOncePerProcess="false",
        canGetAndSetFMUstate="true", canSerializeFMUstate="true",
        canNotUseMemoryManagementFunctions="true", providesDirectionalDerivative="false")
    units = sorted({v.unit for v in variables.values() if v.unit})
    if units:
        defs = Element("UnitDefinitions")
        for unit in units:
            u = Element("Unit", name=unit)
            base = _BASE_UNITS.get(unit)
            if base:
                u.append(Element("BaseUnit", {k: str(e) for k, e in base.items()}))
            defs.append(u)
        root.insert(list(root).index(cosim) + 1, defs)
    index: dict[str, int] = {}
    for i, sv in enumerate(root.find("ModelVariables").findall("ScalarVariable"), start=1):
        name = sv.get("name")
        index[name] = i
        v = variables[name]
        typed = sv[0]
        if v.unit:
            typed.set("unit", v.unit)
        if v.kind == "Real" and typed.get("start") is not None:
            typed.set("start", repr(float(v.start if v.start is not None else 0.0)))
    for sv in root.find("ModelVariables").findall("ScalarVariable"):
        v = variables[sv.get("name")]
        if v.derivative_of:
            sv[0].set("derivative", str(index[v.derivative_of]))
    old = root.find("ModelStructure")
    structure = Element("ModelStructure")
    root.insert(list(root).index(old), structure)
    root.remove(old)
    outputs = [v for v in variables.values() if v.causality == "output"]
    outputs.sort(key=lambda v: index[v.name])

    def deps(names) -> str:
        return " ".join(str(i) for i in sorted(index[n] for n in names))

    if outputs:
        out_el = Element("Outputs")
        init_el = Element("InitialUnknowns")
        for v in outputs:
            out_el.append(Element("Unknown", index=str(index[v.name]),
                                  dependencies=deps(v.feedthrough)))
            init_el.append(Element("Unknown", index=str(index[v.name]),
                                   dependencies=deps(v.initial_dependencies)))
        structure.append(out_el)
        structure.append(init_el)
