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
        self.fmu = self._load(FMU3Slave, instance_name or component.name)
        self._instantiate_fmu("fmi3InstantiateCoSimulation", loggingOn=logging_on,
                              logMessage=self._fmi3_logger(), eventModeUsed=False,
                              earlyReturnAllowed=False)
        dll = self.fmu.dll
        self._do_step = dll.fmi3DoStep
        self._get_float = dll.fmi3GetFloat64
        self._set_float = dll.fmi3SetFloat64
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

    # --- stepping ------------------------------------------------------------------------------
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
