"""One FMU instance, through fmpy's ``FMU2Slave``, with FMI status handling.

:class:`Slave` instantiates a component of a :class:`~building_sway.cosim.system.System`
with fmpy (``FMU2Slave``: ``instantiate``, ``setupExperiment``,
``enterInitializationMode``, ``exitInitializationMode``, ``doStep``, ``getReal`` /
``setReal``, ``getFMUstate`` / ``setFMUstate`` / ``freeFMUstate``, ``reset``,
``terminate``, ``freeInstance``) and captures the FMU's log messages.

Statuses (FMI 2.0, section 2.1.3): ``fmi2Warning`` is logged (``logging`` channel
``building_sway.cosim``) and counted; any worse status raises :class:`FMIStatusError` naming
the component, the function, the status, the time and the FMU's last messages. fmpy raises
its own ``FMICallException`` for statuses above warning and drops warnings; :meth:`Slave.call`
uses fmpy's status-returning ``fmi2*`` methods and converts.

The master's inner loop calls the FMU's C functions directly (:attr:`Slave.do_step_fn`,
:attr:`get_real_fn`, :attr:`set_real_fn`: the very ctypes function objects fmpy loaded,
with fmpy's argument types) and checks the returned status itself, which saves fmpy's
per-call Python wrapper.
"""

from __future__ import annotations

import ctypes
import itertools
import logging
import weakref
from collections import deque
from ctypes import byref

from ..errors import FMIStatusError, FMUError
from .system import ComponentModel

__all__ = ["STATUS_NAMES", "FMIStatusError", "Slave", "LOGGER_NAME", "claim_logger"]

#: fmi2Status code -> name.
STATUS_NAMES = {0: "fmi2OK", 1: "fmi2Warning", 2: "fmi2Discard", 3: "fmi2Error",
                4: "fmi2Fatal", 5: "fmi2Pending"}
#: Name of the ``logging`` channel of the co-simulation package.
LOGGER_NAME = "building_sway.cosim"
_log = logging.getLogger(LOGGER_NAME)
_MAX_MESSAGES = 50

# fmpy's logger proxy (fmpy.logging.addLoggerProxy) formats the FMU's printf-style message in
# C and forwards it to ONE process-wide Python function: the last one registered. So every
# Slave registers the same dispatcher, which finds the slave from the componentEnvironment
# pointer of its callbacks (a key into this table).
_SLAVES: dict[int, "weakref.ref[Slave]"] = {}
_KEYS = itertools.count(1)
_DISPATCHER: list = []  # [the ctypes callback], created on first use and kept alive


def _dispatch(env, instance, status, category, message) -> None:
    ref = _SLAVES.get(env or 0)
    slave = ref() if ref is not None else None
    text = message.decode("utf-8", "replace") if message else ""
    if slave is not None:
        slave._on_log(int(status), text)
    elif status >= 1:
        name = instance.decode("utf-8", "replace") if instance else "?"
        _log.warning("%s (%s): %s", name, STATUS_NAMES.get(status, status), text)


def _dispatcher():
    if not _DISPATCHER:
        from fmpy.fmi2 import fmi2CallbackLoggerTYPE

        _DISPATCHER.append(fmi2CallbackLoggerTYPE(_dispatch))
    return _DISPATCHER[0]


def claim_logger() -> None:
    """Point fmpy's process-wide logger proxy at this module's dispatcher again (another
    fmpy user in the process may have registered its own logger since)."""
    from fmpy.fmi2 import fmi2CallbackFunctions
    from fmpy.logging import addLoggerProxy

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = _dispatcher()
    addLoggerProxy(byref(callbacks))


class Slave:
    """One instance of a component's FMU (instantiated on construction).

    Parameters
    ----------
    component : ComponentModel
    instance_name : str, optional
        Default: the component name.
    logging_on : bool
        FMI debug logging (passed to ``fmi2Instantiate``).
    """

    def __init__(self, component: ComponentModel, *, instance_name: str | None = None,
                 logging_on: bool = False):
        import fmpy
        from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE,
                               fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions)
        from fmpy.logging import addLoggerProxy

        self.component = component
        self.name = component.name
        self.messages: deque[tuple[int, str]] = deque(maxlen=_MAX_MESSAGES)
        self.n_warnings = 0
        self._key = next(_KEYS)
        _SLAVES[self._key] = weakref.ref(self)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = _dispatcher()
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        self._callbacks.componentEnvironment = ctypes.c_void_p(self._key)
        addLoggerProxy(byref(self._callbacks))
        try:
            self.fmu = FMU2Slave(guid=component.guid, unzipDirectory=component.unzipdir,
                                 modelIdentifier=component.model_identifier,
                                 instanceName=instance_name or component.name)
        except Exception as exc:  # noqa: BLE001 - fmpy raises bare Exceptions
            raise FMUError(f"component {self.name!r}: cannot load the FMU's shared library: "
                           f"{exc}") from None
        try:
            self.fmu.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
        except Exception as exc:  # noqa: BLE001
            self.fmu.freeLibrary()
            raise FMUError(f"component {self.name!r}: fmi2Instantiate failed ({exc}); FMU log: "
                           + " | ".join(m for _, m in self.messages)) from None
        self.handle = self.fmu.component
        dll = self.fmu.dll  # ctypes caches its functions: these carry fmpy's argtypes
        self.do_step_fn = dll.fmi2DoStep
        self.get_real_fn = dll.fmi2GetReal
        self.set_real_fn = dll.fmi2SetReal
        self.state = "instantiated"  # instantiated, initialization, stepping, error, fatal

    # --- logging ---------------------------------------------------------------------------
    def _on_log(self, status: int, text: str) -> None:
        self.messages.append((int(status), text))
        if status == 1:
            _log.warning("%s: %s", self.name, text)
        elif status >= 2:
            _log.info("%s (%s): %s", self.name, STATUS_NAMES.get(status, status), text)

    def recent_messages(self, min_status: int = 1) -> tuple[str, ...]:
        """The FMU's recent log messages of at least ``min_status``."""
        return tuple(text for status, text in self.messages if status >= min_status)

    def fail(self, function: str, status: int, time: float | None, note: str = ""
             ) -> FMIStatusError:
        """Record a failed call (the instance state follows FMI 2.0) and build the error."""
        if status >= 4:
            self.state = "fatal"
        elif status >= 3:
            self.state = "error"
        return FMIStatusError(self.name, function, status, time,
                              self.recent_messages(1) or self.recent_messages(0), note,
                              status_name=STATUS_NAMES.get(status, str(status)))

    def warned(self, function: str, time: float | None) -> str:
        """Count and log a warning status; returns its text for the result."""
        self.n_warnings += 1
        msgs = self.recent_messages(1)
        when = "" if time is None else f" at t = {time:.9g} s"
        text = f"{self.name}: fmi2Warning from {function}{when}" + (
            f": {msgs[-1]}" if msgs else "")
        _log.warning(text)
        return text

    # --- calls through fmpy ------------------------------------------------------------------
    def call(self, function: str, *args, time: float | None = None) -> int:
        """Call fmpy's ``FMU2Slave.<function>(component, *args)``; raise on status > warning.

        Returns the status (0 or 1); a warning is logged.
        """
        from fmpy.fmi1 import FMICallException

        try:
            status = getattr(self.fmu, function)(self.handle, *args)
        except FMICallException as exc:
            raise self.fail(function, exc.status, time) from None
        if status == 1:
            self.warned(function, time)
        return status

    def setup(self, start: float, stop: float | None) -> None:
        """``fmi2SetupExperiment`` (no tolerance)."""
        self.call("fmi2SetupExperiment", 0, 0.0, float(start), 1 if stop is not None else 0,
                  0.0 if stop is None else float(stop), time=start)

    def enter_initialization(self, time: float) -> None:
        self.call("fmi2EnterInitializationMode", time=time)
        self.state = "initialization"

    def exit_initialization(self, time: float) -> None:
        self.call("fmi2ExitInitializationMode", time=time)
        self.state = "stepping"

    def set_value(self, name: str, value, *, time: float | None = None) -> None:
        """Set one variable by name (type from the model description)."""
        from fmpy.fmi2 import fmi2Boolean, fmi2Integer, fmi2Real, fmi2String, fmi2ValueReference

        var = self.component.variables[name]
        vr = (fmi2ValueReference * 1)(var.vr)
        if var.type == "Real":
            self.call("fmi2SetReal", vr, 1, (fmi2Real * 1)(float(value)), time=time)
        elif var.type == "Integer":
            self.call("fmi2SetInteger", vr, 1, (fmi2Integer * 1)(int(value)), time=time)
        elif var.type == "Boolean":
            self.call("fmi2SetBoolean", vr, 1, (fmi2Boolean * 1)(1 if value else 0), time=time)
        elif var.type == "String":
            self.call("fmi2SetString", vr, 1, (fmi2String * 1)(str(value).encode("utf-8")),
                      time=time)
        else:  # pragma: no cover - Enumeration variables are typed Integer in FMI 2.0
            raise FMUError(f"{self.name}.{name}: cannot set a variable of type {var.type}")

    def get_real(self, names: list[str], *, time: float | None = None) -> list[float]:
        """Real values by name."""
        from fmpy.fmi2 import fmi2Real, fmi2ValueReference

        vrs = (fmi2ValueReference * len(names))(*[self.component.variables[n].vr for n in names])
        out = (fmi2Real * len(names))()
        self.call("fmi2GetReal", vrs, len(names), out, time=time)
        return list(out)

    def get_state(self, time: float | None = None) -> ctypes.c_void_p:
        """``fmi2GetFMUstate``: a new state handle (free it with :meth:`free_state`)."""
        from fmpy.fmi2 import fmi2FMUstate

        state = fmi2FMUstate()
        self.call("fmi2GetFMUstate", byref(state), time=time)
        return state

    def set_state(self, state, time: float | None = None) -> None:
        self.call("fmi2SetFMUstate", state, time=time)

    def free_state(self, state) -> None:
        if state:
            self.call("fmi2FreeFMUstate", byref(state))

    def reset(self) -> None:
        """``fmi2Reset``: back to the instantiated state (parameters at their start values)."""
        self.call("fmi2Reset")
        self.messages.clear()
        self.state = "instantiated"

    def terminate(self, time: float | None = None) -> None:
        """``fmi2Terminate`` (only in a state that allows it)."""
        if self.state in ("stepping", "initialization"):
            self.call("fmi2Terminate", time=time)
            self.state = "terminated"

    def free(self) -> None:
        """``fmi2FreeInstance`` and unload the library (idempotent)."""
        if self.handle is None:
            return
        try:
            self.fmu.fmi2FreeInstance(self.handle)
        finally:
            self.handle = None
            self.fmu.freeLibrary()
            _SLAVES.pop(self._key, None)
