"""One FMU instance seen by the master: the slave interface, and FMI status handling.

The master talks to every component through the interface of :class:`Slave`, whatever the
FMU is: an FMI 2.0 co-simulation FMU (:class:`~building_sway.cosim.fmi2.FMI2Slave`), an
FMI 3.0 one (:class:`~building_sway.cosim.fmi3.FMI3Slave`), or a model-exchange FMU of
either version stepped by an integrator inside the master
(:class:`~building_sway.cosim.model_exchange.ModelExchangeSlave`).
:func:`building_sway.cosim.adapters.open_slave` picks the adapter of a component.

The interface
-------------
* life cycle: :meth:`Slave.setup` (start and stop time), :meth:`enter_initialization`,
  :meth:`exit_initialization`, :meth:`terminate`, :meth:`reset`, :meth:`free`;
* values of every type by name: :meth:`set_value`, :meth:`get_values`;
* the master's fast path for 64-bit floats: :meth:`float_reader` / :meth:`float_writer`
  return ``(function, arguments)`` whose call ``function(*arguments)`` moves the values of
  given variables between the FMU and a ctypes ``double`` buffer and returns the FMI status
  (the very ctypes function objects fmpy loaded, with fmpy's argument types: no Python
  wrapper per call);
* :meth:`stepper` returns ``step(t, h) -> status``; :data:`TERMINATED` means the FMU asked
  to end the simulation (FMI 2.0: ``fmi2Discard`` with ``fmi2Terminated``; FMI 3.0:
  ``terminateSimulation``), at :attr:`Slave.end_time`;
* FMU state for rollback: :meth:`get_state`, :meth:`set_state`, :meth:`free_state`.

Statuses: a warning is logged (``logging`` channel ``building_sway.cosim``) and counted;
any worse status becomes a :class:`~building_sway.errors.FMIStatusError` naming the
component, the function, the status, the time and the FMU's last messages (fmpy raises its
own ``FMICallException`` for statuses above warning; :meth:`Slave.call` converts).
"""

from __future__ import annotations

import logging
from collections import deque
from ctypes import byref, c_void_p

from ..errors import FMIStatusError, FMUError

__all__ = ["STATUS_NAMES", "TERMINATED", "LOGGER_NAME", "Slave", "status_name"]

#: fmi2Status / fmi3Status code -> name suffix.
STATUS_NAMES = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}
#: Status a stepper returns when the FMU asked to end the simulation (not an FMI code).
TERMINATED = 16
#: Name of the ``logging`` channel of the co-simulation package.
LOGGER_NAME = "building_sway.cosim"
_log = logging.getLogger(LOGGER_NAME)
_MAX_MESSAGES = 50


def _ctypes_of():
    from ctypes import (c_bool, c_double, c_float, c_int, c_int8, c_int16, c_int32, c_int64,
                        c_uint8, c_uint16, c_uint32, c_uint64)

    return {(2, "Real"): c_double, (2, "Integer"): c_int, (2, "Boolean"): c_int,
            (3, "Float64"): c_double, (3, "Float32"): c_float, (3, "Int8"): c_int8,
            (3, "UInt8"): c_uint8, (3, "Int16"): c_int16, (3, "UInt16"): c_uint16,
            (3, "Int32"): c_int32, (3, "UInt32"): c_uint32, (3, "Int64"): c_int64,
            (3, "UInt64"): c_uint64, (3, "Boolean"): c_bool}


#: (FMI major version, accessor) -> ctypes type of the values read by the raw getters.
_CTYPES = _ctypes_of()


def status_name(status: int, version: int = 2) -> str:
    """``fmi2Discard``, ``fmi3Error``, ... for a status code."""
    return f"fmi{version}{STATUS_NAMES.get(int(status), str(status))}"


class Slave:
    """Base of the adapters: logging, status handling, the typed value access, the float
    path and the life-cycle calls shared by every FMI version and interface (FMI 2.0 and
    3.0 differ there only in the prefix of the function names). Subclasses set :attr:`fmu`
    (fmpy's instance, see :meth:`_load`), :attr:`handle`, ``_get_float`` / ``_set_float``
    (the FMU's ctypes getter and setter of 64-bit floats) and implement :meth:`setup`,
    :meth:`enter_initialization` and :meth:`stepper`.

    Attributes
    ----------
    component : ComponentModel
        The component of the system.
    name : str
        Its name.
    version : int
        FMI major version (2 or 3).
    messages : deque of (status, text)
        The FMU's recent log messages.
    state : str
        ``instantiated``, ``initialization``, ``stepping``, ``terminated``, ``error``,
        ``fatal`` (the FMI instance state the master has brought it into).
    end_time : float or None
        Where the FMU asked to end the simulation (after a :data:`TERMINATED` step).
    """

    version = 2
    #: Names of the fast-path functions in messages (the adapters set them).
    GET_FLOAT, SET_FLOAT, DO_STEP = "fmi2GetReal", "fmi2SetReal", "fmi2DoStep"
    #: FMU-state function names: fmi2GetFMUstate, fmi3GetFMUState, ...
    _STATE = {2: "FMUstate", 3: "FMUState"}

    def __init__(self, component):
        self.component = component
        self.name = component.name
        self.messages: deque[tuple[int, str]] = deque(maxlen=_MAX_MESSAGES)
        self.n_warnings = 0
        self.state = "instantiated"
        self.end_time: float | None = None
        self.fmu = None
        self.handle = None

    @property
    def _p(self) -> str:
        """Prefix of the FMI function names (``fmi2``, ``fmi3``)."""
        return f"fmi{self.version}"

    # --- loading ---------------------------------------------------------------------------
    def _load(self, cls, instance_name: str):
        """fmpy's FMU class ``cls`` for this component, its shared library loaded
        (FMUError if it cannot be)."""
        c = self.component
        try:
            return cls(guid=c.guid, unzipDirectory=c.unzipdir,
                       modelIdentifier=c.model_identifier, instanceName=instance_name)
        except Exception as exc:  # noqa: BLE001 - fmpy raises bare Exceptions
            self._release()
            raise FMUError(f"component {self.name!r}: cannot load the FMU's shared library: "
                           f"{exc}") from None

    def _instantiate_fmu(self, what: str, **kwargs) -> None:
        """fmpy's ``instantiate(**kwargs)``; on a failure the library is unloaded and
        FMUError names ``what`` (the FMI function) with the FMU's log."""
        try:
            self.fmu.instantiate(**kwargs)
        except Exception as exc:  # noqa: BLE001 - fmpy raises bare Exceptions
            self.fmu.freeLibrary()
            self._release()
            raise FMUError(f"component {self.name!r}: {what} failed ({exc}); FMU log: "
                           + " | ".join(m for _, m in self.messages)) from None
        self.handle = self.fmu.component

    def _fmi3_logger(self):
        """An FMI 3.0 ``logMessage`` callback that reaches :meth:`_on_log`."""
        def log(env, status, category, message):
            self._on_log(int(status), message.decode("utf-8", "replace") if message else "")

        return log

    def _release(self) -> None:
        """Forget what the adapter registered for this instance (FMI 2.0: the logger)."""

    # --- logging ---------------------------------------------------------------------------
    def _on_log(self, status: int, text: str) -> None:
        self.messages.append((int(status), text))
        if status == 1:
            _log.warning("%s: %s", self.name, text)
        elif status >= 2:
            _log.info("%s (%s): %s", self.name, status_name(status, self.version), text)

    def recent_messages(self, min_status: int = 1) -> tuple[str, ...]:
        """The FMU's recent log messages of at least ``min_status``."""
        return tuple(text for status, text in self.messages if status >= min_status)

    def fail(self, function: str, status: int, time: float | None, note: str = ""
             ) -> FMIStatusError:
        """Record a failed call (the instance state follows FMI) and build the error."""
        if status >= 4:
            self.state = "fatal"
        elif status >= 3:
            self.state = "error"
        return FMIStatusError(self.name, function, status, time,
                              self.recent_messages(1) or self.recent_messages(0), note,
                              status_name=status_name(status, self.version))

    def warned(self, function: str, time: float | None) -> str:
        """Count and log a warning status; returns its text for the result."""
        self.n_warnings += 1
        msgs = self.recent_messages(1)
        when = "" if time is None else f" at t = {time:.9g} s"
        text = f"{self.name}: {status_name(1, self.version)} from {function}{when}" + (
            f": {msgs[-1]}" if msgs else "")
        _log.warning(text)
        return text

    def call(self, function: str, *args, time: float | None = None):
        """Call fmpy's method ``function(*args)`` of the instance; raise
        :class:`FMIStatusError` on a status worse than a warning. Returns what fmpy
        returns (a status for the ``fmiN...`` functions, values for the getters)."""
        from fmpy.fmi1 import FMICallException

        try:
            out = getattr(self.fmu, function)(*args)
        except FMICallException as exc:
            raise self.fail(getattr(exc, "function", function) or function, exc.status,
                            time) from None
        if out == 1 and isinstance(out, int) and function.startswith("fmi"):
            self.warned(function, time)
        return out

    # --- values by name ----------------------------------------------------------------------
    def _accessor(self, var, prefix: str):
        return getattr(self.fmu, prefix + var.info.accessor)

    def set_value(self, name: str, value, *, time: float | None = None) -> None:
        """Set one variable by name (its type from the model description); ``value`` in
        the form of :func:`~building_sway.cosim.variables.check_value`."""
        var = self.component.variables[name]
        values = list(value) if var.shape else [value]
        if var.info.kind == "bool" and self.version == 2:
            values = [1 if v else 0 for v in values]
        self._call_accessor(var, "set", [var.vr], values, time)

    def get_values(self, names, *, time: float | None = None) -> list:
        """Values of the named variables (one entry per variable: a tuple for an array)."""
        out = []
        for name in names:
            var = self.component.variables[name]
            values = self._call_accessor(var, "get", [var.vr], None, time)
            kind = var.info.kind
            if kind == "bool":
                values = [bool(v) for v in values]
            elif kind == "str":
                values = [v.decode("utf-8", "replace") if isinstance(v, bytes) else v
                          for v in values]
            out.append(tuple(values) if var.shape else values[0])
        return out

    def typed_reader(self, names):
        """``read(time) -> values``: the current values of the named variables (of any type;
        a tuple for an array), in that order (one list, refilled by every call). Integers,
        booleans, enumerations and 32-bit floats are read through the FMU's ctypes functions
        into buffers made once (one call per type); strings and binaries through fmpy.
        Raises FMIStatusError on a failure."""
        from ctypes import c_uint

        groups: dict[str, list] = {}
        for i, name in enumerate(names):
            var = self.component.variables[name]
            groups.setdefault(var.info.accessor, []).append((i, var))
        calls = []
        for accessor, items in groups.items():
            ctype = _CTYPES.get((self.version, accessor))
            if ctype is None:  # strings, binaries: fmpy builds the buffers
                calls.append((None, accessor, [i for i, _ in items],
                              tuple(v.name for _, v in items), None, None))
                continue
            n = sum(v.size for _, v in items)
            vrs = (c_uint * len(items))(*[v.vr for _, v in items])
            buf = (ctype * n)()
            fn = getattr(self.fmu.dll, f"fmi{self.version}Get{accessor}")
            args = (self.handle, vrs, len(items), buf) + ((n,) if self.version >= 3 else ())
            # per variable: (its index in names, first element in buf, size or None for a
            # scalar, whether it is a boolean)
            layout, k = [], 0
            for i, var in items:
                layout.append((i, k, var.size if var.shape else None, var.info.kind == "bool"))
                k += var.size
            calls.append((fn, f"fmi{self.version}Get{accessor}", layout, None, args, buf))
        out = [None] * len(names)

        def read(time: float | None = None) -> list:
            for fn, function, layout, by_name, args, buf in calls:
                if fn is None:
                    for i, value in zip(layout, self.get_values(by_name, time=time)):
                        out[i] = value
                    continue
                st = fn(*args)
                if st > 1:
                    raise self.fail(function, st, time)
                if st == 1:
                    self.warned(function, time)
                for i, k, size, boolean in layout:
                    if size is None:
                        out[i] = bool(buf[k]) if boolean else buf[k]
                    else:
                        value = buf[k:k + size]
                        out[i] = tuple(map(bool, value)) if boolean else tuple(value)
            return out

        return read

    def _call_accessor(self, var, prefix: str, vrs, values, time):
        from fmpy.fmi1 import FMICallException

        fn = self._accessor(var, prefix)
        try:
            if prefix == "set":
                return fn(vrs, values)
            return fn(vrs, nValues=var.size) if self.version >= 3 else fn(vrs)
        except FMICallException as exc:
            raise self.fail(f"fmi{self.version}{prefix.title()}{var.info.accessor}",
                            exc.status, time) from None

    # --- the fast path ---------------------------------------------------------------------------
    def float_reader(self, vrs, n_values: int, buf):
        """``(function, args)``: ``function(*args)`` reads the 64-bit float variables
        ``vrs`` (``n_values`` values in all) into ``buf`` and returns the status."""
        return self._get_float, (self.handle, vrs, len(vrs), buf) + (
            (n_values,) if self.version >= 3 else ())

    def float_writer(self, vrs, n_values: int, buf):
        """``(function, args)``: ``function(*args)`` sets ``vrs`` from ``buf``."""
        return self._set_float, (self.handle, vrs, len(vrs), buf) + (
            (n_values,) if self.version >= 3 else ())

    # --- life cycle ----------------------------------------------------------------------------
    def setup(self, start: float, stop: float | None) -> None:
        """Record the experiment (FMI 2.0: ``fmi2SetupExperiment``)."""
        raise NotImplementedError

    def enter_initialization(self, time: float) -> None:
        raise NotImplementedError

    def exit_initialization(self, time: float) -> None:
        """``fmiNExitInitializationMode``."""
        self.call(self._p + "ExitInitializationMode", self.handle, time=time)
        self.state = "stepping"

    def stepper(self, no_set_prior: int):
        """``step(t, h) -> status`` (:data:`TERMINATED` when the FMU asked to end)."""
        raise NotImplementedError

    def reset(self) -> None:
        """``fmiNReset``: back to the instantiated state (parameters at their start values)."""
        self.call(self._p + "Reset", self.handle)
        self.messages.clear()
        self.state = "instantiated"
        self.end_time = None

    def terminate(self, time: float | None = None) -> None:
        """``fmiNTerminate`` (only in step mode: not allowed in initialization mode)."""
        if self.state == "stepping":
            self.call(self._p + "Terminate", self.handle, time=time)
            self.state = "terminated"

    def free(self) -> None:
        """``fmiNFreeInstance`` and unload the library (idempotent)."""
        if self.handle is None:
            return
        try:
            getattr(self.fmu, self._p + "FreeInstance")(self.handle)
        finally:
            self.handle = None
            self.fmu.freeLibrary()
            self._release()

    # --- FMU state ---------------------------------------------------------------------------------
    def get_state(self, time: float | None = None):
        """``fmi2GetFMUstate`` / ``fmi3GetFMUState``: a new state handle (free it with
        :meth:`free_state`)."""
        state = c_void_p()
        self.call(f"{self._p}Get{self._STATE[self.version]}", self.handle, byref(state),
                  time=time)
        return state

    def set_state(self, state, time: float | None = None) -> None:
        self.call(f"{self._p}Set{self._STATE[self.version]}", self.handle, state, time=time)
        self.end_time = None  # a termination in the steps undone is undone too

    def free_state(self, state) -> None:
        if state:
            self.call(f"{self._p}Free{self._STATE[self.version]}", self.handle, byref(state))
