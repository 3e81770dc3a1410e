"""The FMI 2.0 co-simulation adapter of the slave interface (fmpy's ``FMU2Slave``).

fmpy's logger proxy (``fmpy.logging.addLoggerProxy``) formats the FMU's printf-style
message in C and forwards it to ONE process-wide Python function: the last one registered.
So every FMI 2.0 instance registers the same dispatcher, which finds the slave from the
``componentEnvironment`` pointer of its callbacks (a key into a table); :func:`claim_logger`
points the proxy back at it before a run (another fmpy user may have registered its own).

Termination (FMI 2.0 section 4.2.3): a ``fmi2DoStep`` that returns ``fmi2Discard`` with
``fmi2GetBooleanStatus(fmi2Terminated)`` true asks the master to end the simulation at
``fmi2GetRealStatus(fmi2LastSuccessfulTime)``; the stepper returns
:data:`~building_sway.cosim.slave.TERMINATED` then.
"""

from __future__ import annotations

import ctypes
import itertools
import logging
import weakref
from ctypes import byref

from .slave import LOGGER_NAME, TERMINATED, Slave, status_name

__all__ = ["FMI2Slave", "claim_logger", "callbacks_for"]

_log = logging.getLogger(LOGGER_NAME)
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
        _log.warning("%s (%s): %s", name, status_name(status, 2), text)


def _dispatcher():
    if not _DISPATCHER:
        from fmpy.fmi2 import fmi2CallbackLoggerTYPE

        _DISPATCHER.append(fmi2CallbackLoggerTYPE(_dispatch))
    return _DISPATCHER[0]


def claim_logger() -> None:
    """Point fmpy's process-wide logger proxy at this module's dispatcher again."""
    from fmpy.fmi2 import fmi2CallbackFunctions
    from fmpy.logging import addLoggerProxy

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = _dispatcher()
    addLoggerProxy(byref(callbacks))


def callbacks_for(slave: Slave):
    """fmi2CallbackFunctions whose log messages reach ``slave._on_log`` (kept referenced
    by the caller); registers the slave with the dispatcher."""
    import fmpy
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions)
    from fmpy.logging import addLoggerProxy

    key = next(_KEYS)
    _SLAVES[key] = weakref.ref(slave)
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = _dispatcher()
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
    callbacks.componentEnvironment = ctypes.c_void_p(key)
    addLoggerProxy(byref(callbacks))
    return key, callbacks


def release(key: int) -> None:
    """Forget a slave registered by :func:`callbacks_for`."""
    _SLAVES.pop(key, None)


class FMI2Slave(Slave):
    """One instance of an FMI 2.0 co-simulation FMU (instantiated on construction).

    Parameters
    ----------
    component : ComponentModel
    instance_name : str, optional
        Default: the component name.
    logging_on : bool
        FMI debug logging (passed to ``fmi2Instantiate``).
    """

    def __init__(self, component, *, instance_name: str | None = None,
                 logging_on: bool = False):
        from fmpy.fmi2 import FMU2Slave

        super().__init__(component)
        self._key, self._callbacks = callbacks_for(self)
        self.fmu = self._load(FMU2Slave, instance_name or component.name)
        self._instantiate_fmu("fmi2Instantiate", callbacks=self._callbacks,
                              loggingOn=logging_on)
        dll = self.fmu.dll  # ctypes caches its functions: these carry fmpy's argtypes
        self._do_step = dll.fmi2DoStep
        self._get_float = dll.fmi2GetReal
        self._set_float = dll.fmi2SetReal

    def _release(self) -> None:
        release(self._key)

    # --- life cycle ----------------------------------------------------------------------------
    def setup(self, start: float, stop: float | None) -> None:
        """``fmi2SetupExperiment`` (no tolerance)."""
        self.call("fmi2SetupExperiment", self.handle, 0, 0.0, float(start),
                  1 if stop is not None else 0, 0.0 if stop is None else float(stop),
                  time=start)

    def enter_initialization(self, time: float) -> None:
        self.call("fmi2EnterInitializationMode", self.handle, time=time)
        self.state = "initialization"

    # --- stepping ------------------------------------------------------------------------------
    def stepper(self, no_set_prior: int):
        do, hd, terminated = self._do_step, self.handle, self._terminated

        def step(t: float, h: float) -> int:
            st = do(hd, t, h, no_set_prior)
            if st == 2 and terminated(t + h):
                return TERMINATED
            return st

        return step

    def _terminated(self, fallback: float) -> bool:
        """After a discard: did the FMU ask to end (sets :attr:`end_time`)?"""
        from fmpy.fmi2 import (fmi2Boolean, fmi2LastSuccessfulTime, fmi2Real,
                               fmi2Terminated)

        dll = self.fmu.dll  # raw calls: an FMU without these status functions says no
        flag = fmi2Boolean()
        if dll.fmi2GetBooleanStatus(self.handle, fmi2Terminated, byref(flag)) > 1:
            return False
        if not flag.value:
            return False
        last = fmi2Real(fallback)
        if dll.fmi2GetRealStatus(self.handle, fmi2LastSuccessfulTime, byref(last)) > 1:
            last.value = fallback
        self.end_time = float(last.value)
        return True
