"""The FMI 3.0 co-simulation adapter of the slave interface (fmpy's ``FMU3Slave``).

The instance is created without event mode and without early return (the master steps on
its own grid and does not handle clocks), so after ``fmi3ExitInitializationMode`` it is in
step mode. Log messages come through a per-instance ``fmi3LogMessageCallback`` (FMI 3.0's
logger is not variadic, so no proxy is needed). ``fmi3DoStep`` reports
``terminateSimulation`` with an OK status; the stepper then returns
:data:`~building_sway.cosim.slave.TERMINATED` with :attr:`end_time` the FMU's
``lastSuccessfulTime``. The 64-bit float fast path uses ``fmi3GetFloat64`` /
``fmi3SetFloat64`` with the number of values (arrays count every element).
"""

from __future__ import annotations

from ctypes import byref, c_bool, c_double

from ..errors import FMUError
from .slave import TERMINATED, Slave

__all__ = ["FMI3Slave"]


class FMI3Slave(Slave):
    """One instance of an FMI 3.0 co-simulation FMU (instantiated on construction)."""

    version = 3
    GET_FLOAT, SET_FLOAT, DO_STEP = "fmi3GetFloat64", "fmi3SetFloat64", "fmi3DoStep"

    def __init__(self, component, *, instance_name: str | None = None,
                 logging_on: bool = False):
        from fmpy.fmi3 import FMU3Slave

        super().__init__(component)
        try:
            self.fmu = FMU3Slave(guid=component.guid, unzipDirectory=component.unzipdir,
                                 modelIdentifier=component.model_identifier,
                                 instanceName=instance_name or component.name)
        except Exception as exc:  # noqa: BLE001 - fmpy raises bare Exceptions
            raise FMUError(f"component {self.name!r}: cannot load the FMU's shared library: "
                           f"{exc}") from None

        def log(env, status, category, message):
            self._on_log(int(status), message.decode("utf-8", "replace") if message else "")

        try:
            self.fmu.instantiate(loggingOn=logging_on, logMessage=log, eventModeUsed=False,
                                 earlyReturnAllowed=False)
        except Exception as exc:  # noqa: BLE001
            self.fmu.freeLibrary()
            raise FMUError(f"component {self.name!r}: fmi3InstantiateCoSimulation failed "
                           f"({exc}); FMU log: " + " | ".join(m for _, m in self.messages)
                           ) from None
        self.handle = self.fmu.component
        dll = self.fmu.dll
        self._do_step = dll.fmi3DoStep
        self._get = dll.fmi3GetFloat64
        self._set = dll.fmi3SetFloat64
        self._event, self._term, self._early = c_bool(), c_bool(), c_bool()
        self._last = c_double()
        self._start = self._stop = None

    # --- life cycle ----------------------------------------------------------------------------
    def setup(self, start: float, stop: float | None) -> None:
        """Remember start and stop time (FMI 3.0 passes them on entering initialization)."""
        self._start, self._stop = float(start), stop

    def enter_initialization(self, time: float) -> None:
        stop = self._stop
        self.call("fmi3EnterInitializationMode", self.handle, False, 0.0,
                  float(self._start if self._start is not None else time),
                  stop is not None, 0.0 if stop is None else float(stop), time=time)
        self.state = "initialization"

    def exit_initialization(self, time: float) -> None:
        self.call("fmi3ExitInitializationMode", self.handle, time=time)
        self.state = "stepping"

    # --- the fast path ---------------------------------------------------------------------------
    def float_reader(self, vrs, n_values: int, buf):
        return self._get, (self.handle, vrs, len(vrs), buf, n_values)

    def float_writer(self, vrs, n_values: int, buf):
        return self._set, (self.handle, vrs, len(vrs), buf, n_values)

    def stepper(self, no_set_prior: int):
        do, hd = self._do_step, self.handle
        ev, term, early, last = (byref(self._event), byref(self._term), byref(self._early),
                                 byref(self._last))
        term_flag, last_value = self._term, self._last
        flag = bool(no_set_prior)

        def step(t: float, h: float) -> int:
            st = do(hd, t, h, flag, ev, term, early, last)
            if term_flag.value and st <= 1:
                self.end_time = float(last_value.value)
                return TERMINATED
            return st

        return step

    # --- FMU state ---------------------------------------------------------------------------------
    def get_state(self, time: float | None = None):
        from fmpy.fmi3 import fmi3FMUState

        state = fmi3FMUState()
        self.call("fmi3GetFMUState", self.handle, byref(state), time=time)
        return state

    def set_state(self, state, time: float | None = None) -> None:
        self.call("fmi3SetFMUState", self.handle, state, time=time)
        self.end_time = None  # a termination in the steps undone is undone too

    def free_state(self, state) -> None:
        if state:
            self.call("fmi3FreeFMUState", self.handle, byref(state))

    def reset(self) -> None:
        self.call("fmi3Reset", self.handle)
        self.messages.clear()
        self.state = "instantiated"
        self.end_time = None

    def terminate(self, time: float | None = None) -> None:
        if self.state == "stepping":  # not allowed in initialization mode
            self.call("fmi3Terminate", self.handle, time=time)
            self.state = "terminated"

    def free(self) -> None:
        if self.handle is None:
            return
        try:
            self.fmu.fmi3FreeInstance(self.handle)
        finally:
            self.handle = None
            self.fmu.freeLibrary()
