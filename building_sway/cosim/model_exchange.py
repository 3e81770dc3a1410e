"""A model-exchange FMU (FMI 2.0 or 3.0) run as a co-simulation slave: the master steps it
with an integrator of its own (:mod:`building_sway.cosim.integrators`).

Life cycle (FMI 2.0 section 3.2.1, FMI 3.0 section 3.2): instantiate (``fmi2Instantiate``
with ``fmi2ModelExchange`` / ``fmi3InstantiateModelExchange``) -> start values ->
:meth:`~ModelExchangeSlave.setup` (FMI 2.0: ``fmi2SetupExperiment`` with the integrator's
relative tolerance) -> initialization mode -> ``ExitInitializationMode``, which leaves the
FMU in event mode -> the event iteration (``fmi2NewDiscreteStates`` /
``fmi3UpdateDiscreteStates`` until no further update is needed) ->
``EnterContinuousTimeMode``. An FMU that asks to terminate in that first event iteration
cannot be run: :class:`~building_sway.errors.FMUError` naming the component.

Inputs are zero-order holds: the master sets them at the start of each communication step
and they keep their values over it. As FMI prescribes (FMI 2.0 section 3.2.3, FMI 3.0
section 3.2.3), a continuous-time input is simply set in continuous-time mode; a
discrete-time input (and anything else that is not a continuous input) may only change in
event mode, so a changed value is an *input event*: enter event mode, set it, run the event
iteration, back to continuous-time mode. Values equal to the ones already set are not set
again (no event). A held input that jumps makes the right-hand side discontinuous at the
communication point, so the integrator is re-initialized there, and an event indicator
whose sign the jump changed is a state event at that point. The 64-bit float fast path
reads outputs with ``fmi2GetReal`` / ``fmi3GetFloat64`` (array variables: every element,
``nValues``) on the model instance and sets inputs with ``fmi2SetReal`` /
``fmi3SetFloat64``.

One communication step ``step(t, h)`` integrates from t to t + h:

* time events: an integration interval ends at ``nextEventTime``; an event within 1e-12
  (relative) of t + h is handled at the end of the step, at max(t + h, nextEventTime), so
  never before its time;
* state events: an event indicator z changing its domain (z > 0 to z <= 0 or back, the
  rule of FMI and of the Reference FMUs) between the start and the end of an interval;
  CVode and scipy locate the root, and where the located point is still on the old side
  (the root finder's tolerance), the FMU is stepped just past it (first-order
  extrapolation over 1e-12 ... 1e-6 s relative to t) before event mode is entered, so that
  an FMU that only reacts past the crossing (BouncingBall bounces when h <= 0) does not
  creep towards the root forever; Euler checks the indicators after every step;
* step events: ``fmi2CompletedIntegratorStep`` unless ``completedIntegratorStepNotNeeded``
  (FMI 2.0), ``fmi3CompletedIntegratorStep`` when ``needsCompletedIntegratorStep`` (FMI
  3.0), after every Euler step and at the end of every CVode / scipy interval;
* an event: event mode, event iteration, continuous-time mode; the states are read again
  and the integrator restarts from them;
* ``terminateSimulation`` (from an event iteration or ``CompletedIntegratorStep``): the
  step returns :data:`~building_sway.cosim.slave.TERMINATED` with
  :attr:`~building_sway.cosim.slave.Slave.end_time` the event time; the master ends the
  run there, successfully.

Statuses: an FMU warning makes the step return fmi2Warning / fmi3Warning (logged with the
function that warned); a worse status of any FMI function the step calls ends the step
with that status, and :attr:`DO_STEP` then names the function and the FMU time
(``"model exchange step (fmi2GetDerivatives at t = 0.53 s)"``), which the master's message
quotes with the component. A failure of the integrator itself (CVode's error flags, a
failed solve_ivp, chattering events) is a discarded step (status Discard): with rollback
the master retries it with smaller steps.

FMU state (rollback, error control): :meth:`~ModelExchangeSlave.get_state` saves the FMU
state (``canGetAndSetFMUstate``) together with the integrator's state -- time, continuous
states, event indicators, the next time event, a pending termination, the values of the
inputs last set; :meth:`~ModelExchangeSlave.set_state` restores both and re-initializes
the integrator (CVode's history is not part of the state).
"""

from __future__ import annotations

from ctypes import POINTER, byref, c_bool, c_double, c_int, c_size_t, c_uint, c_void_p
from dataclasses import dataclass

import numpy as np

from ..errors import FMUError
from .integrators import (CallFailed, IntegratorFailed, integrator_settings,
                          make_integrator)
from .slave import TERMINATED, Slave

__all__ = ["ModelExchangeSlave"]

_UNSET = object()


def _crossed(z0: np.ndarray, z: np.ndarray) -> bool:
    """Whether an event indicator changed its domain (z > 0 <-> z <= 0)."""
    return bool(np.any((z0 > 0) != (z > 0)))


@dataclass
class _Saved:
    """An FMU state with the integrator's state of the slave."""

    fmu: c_void_p
    time: float
    x: np.ndarray
    z: np.ndarray
    next_event: float | None
    end: float | None
    inputs: dict
    typed: dict


class ModelExchangeSlave(Slave):
    """One instance of a model-exchange FMU stepped by an integrator (see the module
    docstring); instantiated on construction.

    Parameters
    ----------
    component : ComponentModel
        With ``interface == "ModelExchange"``.
    options : MasterConfig or None
        The integrator settings (``integrator``, ``integrator_rtol`` [-],
        ``integrator_atol`` [units of the states], ``integrator_step`` [s]); None: CVode
        at rtol 1e-6.
    instance_name : str, optional
        Default: the component name.
    logging_on : bool
        FMI debug logging.

    Raises
    ------
    ParameterError
        Bad integrator settings (an unknown integrator, Euler without a step).
    FMUError
        The FMU cannot be loaded or instantiated.
    """

    DO_STEP = "model exchange step"
    #: Events in one communication step after which the step is discarded (chattering).
    MAX_EVENTS = 10_000
    #: Calls of the event iteration at one event before it counts as not converging.
    MAX_ITERATIONS = 1_000

    def __init__(self, component, options=None, *, instance_name: str | None = None,
                 logging_on: bool = False):
        super().__init__(component)
        self.settings = integrator_settings(options)
        v = self.version = int(component.fmi_version)
        p = self._p
        self.GET_FLOAT, self.SET_FLOAT = (("fmi2GetReal", "fmi2SetReal") if v == 2 else
                                          ("fmi3GetFloat64", "fmi3SetFloat64"))
        self._labels = (self.GET_FLOAT, self.SET_FLOAT)
        md = component.model_description
        self.needs_completed = bool(md.modelExchange.needsCompletedIntegratorStep)
        self._instantiate(instance_name or component.name, logging_on)
        dll = self.fmu.dll  # ctypes caches its functions: these carry fmpy's argtypes
        self._der_name = "fmi2GetDerivatives" if v == 2 else \
            "fmi3GetContinuousStateDerivatives"
        self._update_name = "fmi2NewDiscreteStates" if v == 2 else \
            "fmi3UpdateDiscreteStates"
        self._fn = {name: getattr(dll, p + name) for name in (
            "SetTime", "SetContinuousStates", "GetContinuousStates", "GetEventIndicators",
            "GetNominalsOfContinuousStates", "CompletedIntegratorStep", "EnterEventMode",
            "EnterContinuousTimeMode")}
        self._der, self._update = getattr(dll, self._der_name), getattr(dll, self._update_name)
        self._get_float, self._set_float = getattr(dll, self.GET_FLOAT), getattr(dll,
                                                                                 self.SET_FLOAT)
        boolean = c_int if v == 2 else c_bool
        self._flags = [boolean() for _ in range(5)]
        self._next = c_double()
        if v == 2:
            from fmpy.fmi2 import fmi2EventInfo

            self._info = fmi2EventInfo()
        self._inputs = {var.vr: var for var in component.variables.values()
                        if var.causality == "input"}
        self._caches: dict[tuple, np.ndarray] = {}  # input values last set, by their vrs
        self._buffers(md.numberOfContinuousStates, md.numberOfEventIndicators)
        self._start, self._stop = 0.0, None
        self._clear()

    def _instantiate(self, name: str, logging_on: bool) -> None:
        self._key = None
        if self.version == 2:
            from fmpy.fmi2 import FMU2Model

            from .fmi2 import callbacks_for

            self._key, self._callbacks = callbacks_for(self)
            self.fmu = self._load(FMU2Model, name)
            self._instantiate_fmu("fmi2Instantiate (model exchange)",
                                  callbacks=self._callbacks, loggingOn=logging_on)
        else:
            from fmpy.fmi3 import FMU3Model

            self.fmu = self._load(FMU3Model, name)
            self._instantiate_fmu("fmi3InstantiateModelExchange (model exchange)",
                                  loggingOn=logging_on, logMessage=self._fmi3_logger())

    def _release(self) -> None:
        if self._key is not None:
            from .fmi2 import release

            release(self._key)
            self._key = None

    def _buffers(self, nx: int, nz: int) -> None:
        self.nx, self.nz, self.n = int(nx), int(nz), max(int(nx), 1)
        self._x, self._xin, self._dx = np.zeros(self.n), np.zeros(self.n), np.zeros(self.n)
        self._z, self._nom = np.zeros(self.nz), np.ones(self.n)
        ptr = POINTER(c_double)
        self._px, self._pxin, self._pdx, self._pz, self._pnom = (
            a.ctypes.data_as(ptr) for a in (self._x, self._xin, self._dx, self._z, self._nom))

    def _clear(self) -> None:
        """The integrator's state of a fresh instance."""
        self._time = self._now = self._start
        self._z_ref = np.zeros(self.nz)
        self._next_event: float | None = None
        self._end: float | None = None  # termination asked for in an input event
        self._inputs_changed = False
        self._warning: str | None = None
        self._typed_last: dict = {}
        for cache in self._caches.values():
            cache[:] = np.nan
        self.integrator = None
        self.DO_STEP = type(self).DO_STEP
        self.GET_FLOAT, self.SET_FLOAT = self._labels

    # --- FMI calls of the model (the integrators' model interface) -----------------------------
    def _check(self, function: str, status: int) -> None:
        if status == 1:
            self._warning = self._warning or function
        elif status:
            raise CallFailed(function, status, self._now)

    def set_time(self, t: float) -> None:
        self._now = t
        st = self._fn["SetTime"](self.handle, t)
        if st:
            self._check(self._p + "SetTime", st)

    def _ptr_call(self, name: str, p, n: int) -> None:
        st = self._fn[name](self.handle, p, n)
        if st:
            self._check(self._p + name, st)

    def get_states_ptr(self, p, n: int) -> None:
        self._ptr_call("GetContinuousStates", p, n)

    def set_states_ptr(self, p, n: int) -> None:
        self._ptr_call("SetContinuousStates", p, n)

    def nominals_ptr(self, p, n: int) -> None:
        self._ptr_call("GetNominalsOfContinuousStates", p, n)

    def indicators_ptr(self, p, n: int) -> None:
        self._ptr_call("GetEventIndicators", p, n)

    def derivatives_ptr(self, p, n: int) -> None:
        st = self._der(self.handle, p, n)
        if st:
            self._check(self._der_name, st)

    def states(self) -> np.ndarray:
        """Continuous states (one dummy 0 for an FMU without states)."""
        if self.nx:
            self.get_states_ptr(self._px, self.nx)
        return self._x.copy()

    def set_tx(self, t: float, x) -> None:
        self.set_time(t)
        if self.nx:
            self._xin[:] = x
            self.set_states_ptr(self._pxin, self.nx)

    def rhs(self, t: float, x) -> np.ndarray:
        """Derivatives of the states at (t, x) (0 for the dummy state)."""
        self.set_tx(t, x)
        if self.nx:
            self.derivatives_ptr(self._pdx, self.nx)
        return self._dx.copy()

    def indicators(self) -> np.ndarray:
        if self.nz:
            self.indicators_ptr(self._pz, self.nz)
        return self._z.copy()

    def nominals(self) -> np.ndarray:
        if self.nx:
            self.nominals_ptr(self._pnom, self.nx)
        return self._nom.copy()

    # --- events ----------------------------------------------------------------------------------
    def _update_discrete(self) -> tuple[bool, bool, bool, float]:
        """One ``NewDiscreteStates`` / ``UpdateDiscreteStates``: (update needed, terminate,
        next event time defined, next event time)."""
        if self.version == 2:
            info = self._info
            st = self._update(self.handle, byref(info))
            values = (info.newDiscreteStatesNeeded, info.terminateSimulation,
                      info.nextEventTimeDefined, info.nextEventTime)
        else:
            need, term, nominals, changed, defined = self._flags
            st = self._update(self.handle, byref(need), byref(term), byref(nominals),
                              byref(changed), byref(defined), byref(self._next))
            values = (need.value, term.value, defined.value, self._next.value)
        if st:
            self._check(self._update_name, st)
        return bool(values[0]), bool(values[1]), bool(values[2]), float(values[3])

    def _iterate(self, time: float) -> bool:
        """The event iteration (event mode); True if the FMU asked to terminate."""
        for _ in range(self.MAX_ITERATIONS):
            need, term, defined, next_time = self._update_discrete()
            if term:
                return True
            if not need:
                self._next_event = next_time if defined else None
                return False
        raise IntegratorFailed(f"the event iteration ({self._update_name}) did not converge "
                               f"in {self.MAX_ITERATIONS} calls", time)

    def _enter_event(self) -> None:
        st = self._fn["EnterEventMode"](self.handle)
        if st:
            self._check(self._p + "EnterEventMode", st)

    def _resume(self, time: float) -> bool:
        """In event mode: iterate, then back to continuous time with the states read again
        and the integrator restarted; True (FMU left in event mode) on termination."""
        if self._iterate(time):
            self.end_time = time
            return True
        st = self._fn["EnterContinuousTimeMode"](self.handle)
        if st:
            self._check(self._p + "EnterContinuousTimeMode", st)
        self._z_ref = self.indicators()
        self.integrator.reset(time)
        return False

    def _completed(self, no_set_prior: bool) -> tuple[bool, bool]:
        enter, term = self._flags[0], self._flags[1]
        st = self._fn["CompletedIntegratorStep"](self.handle, no_set_prior, byref(enter),
                                                 byref(term))
        if st:
            self._check(self._p + "CompletedIntegratorStep", st)
        return bool(enter.value), bool(term.value)

    def _nudge(self, t_r: float, t_next: float) -> tuple[float, bool, np.ndarray]:
        """Step just past a located root whose point is still on the old side."""
        x_r = self.states()
        dx = self.rhs(t_r, x_r)
        scale = max(1.0, abs(t_r))
        dt = 1e-12 * scale
        while True:
            t1 = min(t_r + dt, t_next)
            self.set_tx(t1, x_r + (t1 - t_r) * dx)
            z = self.indicators()
            if _crossed(self._z_ref, z):
                return t1, True, z
            if t1 >= t_next or dt >= 1e-6 * scale:
                break
            dt *= 10.0
        self.set_tx(t_r, x_r)
        return t_r, False, self.indicators()

    def _run(self, t: float, t_end: float, no_set_prior: bool) -> bool:
        """Integrate [t, t_end]; True when the FMU asked to terminate (at end_time)."""
        if self._end is not None:
            self.end_time = self._end
            return True
        eps = 1e-12 * max(1.0, abs(t_end))
        time = self._time
        if self._inputs_changed:
            self._inputs_changed = False
            self.integrator.reset(time)
            if self.nz and _crossed(self._z_ref, self.indicators()):
                self._enter_event()
                if self._resume(time):
                    return True
        events = stalls = 0
        while t_end - time > eps:
            te = self._next_event
            t_next, time_event = t_end, False
            if te is not None and te <= t_end + eps:
                time_event = True  # one at the end of the step: at t_end, never before te
                t_next = te if te < t_end - eps else max(te, t_end)
            if time_event and t_next - time <= eps:  # due now
                if t_next > time:
                    self.set_time(t_next)
                t_r, state_event, step_event = max(time, t_next), False, False
            else:
                if self.nx == 0 and self.nz == 0:
                    self.set_time(t_next)
                    t_r, located = t_next, False
                else:
                    t_r, located = self.integrator.advance(time, t_next)
                state_event = False
                if self.nz:
                    z = self.indicators()
                    state_event = _crossed(self._z_ref, z)
                    if located and not state_event:
                        t_r, state_event, z = self._nudge(t_r, t_next)
                        stalls += not state_event
                        if stalls > self.MAX_ITERATIONS:
                            raise IntegratorFailed(
                                f"{stalls} roots located in [{t:.9g}, {t_end:.9g}] s where no "
                                "event indicator changes sign", t_r)
                if t_r < t_next - eps:
                    time_event = False
                step_event = False
                if self.needs_completed:
                    step_event, term = self._completed(no_set_prior)
                    if term:
                        self._time = self.end_time = t_r
                        return True
            time = self._time = t_r
            if time_event or state_event or step_event:
                events += 1
                if events > self.MAX_EVENTS:
                    raise IntegratorFailed(f"more than {self.MAX_EVENTS} events in [{t:.9g}, "
                                           f"{t_end:.9g}] s (chattering)", time)
                self._enter_event()
                if self._resume(time):
                    return True
            elif self.nz:
                self._z_ref = z
        if time < t_end:  # within eps of it: the master's clock
            self.set_time(t_end)
            self._time = t_end
        return False

    def _failed(self, what: str, status: int, time: float | None) -> int:
        when = "" if time is None else f" at t = {time:.9g} s"
        self.DO_STEP = f"{type(self).DO_STEP} ({what}{when})"
        return int(status)

    # --- the slave interface -----------------------------------------------------------------------
    def setup(self, start: float, stop: float | None) -> None:
        """Start and stop time [s]; FMI 2.0: ``fmi2SetupExperiment`` with the integrator's
        relative tolerance."""
        self._start, self._stop = float(start), stop
        self._time = self._now = self._start
        if self.version == 2:
            self.call("fmi2SetupExperiment", self.handle, 1, self.settings.rtol, self._start,
                      1 if stop is not None else 0, 0.0 if stop is None else float(stop),
                      time=start)

    def enter_initialization(self, time: float) -> None:
        if self.version == 2:
            self.call("fmi2EnterInitializationMode", self.handle, time=time)
        else:
            stop = self._stop
            self.call("fmi3EnterInitializationMode", self.handle, True, self.settings.rtol,
                      self._start, stop is not None, 0.0 if stop is None else float(stop),
                      time=time)
        self.state = "initialization"

    def exit_initialization(self, time: float) -> None:
        """Exit initialization, the first event iteration, continuous-time mode."""
        super().exit_initialization(time)  # in event mode, then continuous-time mode
        self._time = self._now = float(time)
        self._warning = None
        try:
            if self._iterate(time):
                msgs = self.recent_messages(0)
                self.terminate(time)
                raise FMUError(
                    f"component {self.name!r} asked to terminate the simulation in its "
                    f"initial event iteration ({self._update_name} after "
                    f"{self._p}ExitInitializationMode at t = {time:.9g} s): it cannot be run"
                    + ("; FMU log: " + " | ".join(msgs[-3:]) if msgs else ""))
            st = self._fn["EnterContinuousTimeMode"](self.handle)
            if st:
                self._check(self._p + "EnterContinuousTimeMode", st)
            if self.version == 3:  # structural parameters may have changed the sizes
                nx, nz = c_size_t(), c_size_t()
                for name, out in (("GetNumberOfContinuousStates", nx),
                                  ("GetNumberOfEventIndicators", nz)):
                    self._check(self._p + name, getattr(self.fmu.dll, self._p + name)(
                        self.handle, byref(out)))
                if (nx.value, nz.value) != (self.nx, self.nz):
                    self._buffers(nx.value, nz.value)
            self._z_ref = self.indicators()
            self.integrator = make_integrator(self.settings, self, time)
        except CallFailed as exc:
            raise self.fail(exc.function, exc.status, time) from None
        except IntegratorFailed as exc:
            raise FMUError(f"component {self.name!r}: {exc.message} at t = {exc.time:.9g} s"
                           ) from None
        if self._warning:
            self.warned(self._warning, time)

    def set_value(self, name: str, value, *, time: float | None = None) -> None:
        """Set a variable by name; in continuous-time mode a changed discrete input is an
        input event (see the module docstring)."""
        var = self.component.variables[name]
        if self.state != "stepping" or self._end is not None:
            super().set_value(name, value, time=time)
            self._typed_last[name] = value
            return
        if self._typed_last.get(name, _UNSET) == value:
            return
        if var.causality == "input" and var.variability == "continuous":
            super().set_value(name, value, time=time)
            self._inputs_changed = True
        else:
            self._event_with(lambda: super(ModelExchangeSlave, self).set_value(
                name, value, time=time), time, raising=True)
        self._typed_last[name] = value

    def _event_with(self, setter, time, raising: bool = False) -> int:
        """An input event: event mode, ``setter()``, event iteration, continuous time.
        Returns the status (``raising``: raises FMIStatusError instead)."""
        self._warning = None
        try:
            self._enter_event()
            st = setter()
            if st:
                self._check(self._labels[1], st)
            if self._resume(self._time):
                self._end = self._time
        except CallFailed as exc:
            if raising:
                raise self.fail(exc.function, exc.status, time) from None
            self.SET_FLOAT = f"{self._labels[1]} (input event: {exc.function} at t = " \
                             f"{exc.time:.9g} s)"
            return exc.status
        except IntegratorFailed as exc:
            if raising:
                raise FMUError(f"component {self.name!r}: {exc.message}") from None
            self.SET_FLOAT = f"{self._labels[1]} (input event: {exc.message})"
            return 2
        if self._warning and raising:
            self.warned(self._warning, time)
        return 1 if self._warning else 0

    def float_writer(self, vrs, n_values: int, buf):
        """Sets the inputs ``vrs`` from ``buf`` (see the module docstring for events)."""
        fn, args = super().float_writer(vrs, n_values, buf)
        # per element: does a change of it need an event (a discrete input)? The FMU
        # refuses a discrete input outside event mode even at an unchanged value, so a
        # change of continuous inputs alone sets those only
        var = [self._inputs.get(vr) for vr in vrs]
        sizes = [v.size if v is not None else 1 for v in var]
        cont_var = [v is not None and v.variability == "continuous" for v in var]
        continuous = np.repeat(cont_var, sizes) if sum(sizes) == n_values else \
            np.full(n_values, all(cont_var))
        values = np.ctypeslib.as_array(buf)
        last = self._caches.setdefault(tuple(vrs), np.full(n_values, np.nan))
        set_continuous = None
        if any(cont_var) and not all(cont_var) and sum(sizes) == n_values:
            sub_vrs = (c_uint * sum(cont_var))(*[vr for vr, c in zip(vrs, cont_var) if c])
            sub = np.zeros(int(np.count_nonzero(continuous)))
            _, sub_args = super().float_writer(sub_vrs, sub.size,
                                               (c_double * sub.size).from_buffer(sub))

            def set_continuous() -> int:
                np.compress(continuous, values, out=sub)
                return fn(*sub_args)

        def write() -> int:
            if self.state != "stepping" or self._end is not None:
                st = fn(*args)
                last[:] = values
                return st
            changed = values != last
            if not np.any(changed):
                return 0
            if np.any(changed & ~continuous):
                st = self._event_with(lambda: fn(*args), self._time)
            else:
                st = fn(*args) if set_continuous is None else set_continuous()
                if st <= 1:
                    self._inputs_changed = True
            if st <= 1:
                last[:] = values
            return st

        return write, ()

    def stepper(self, no_set_prior: int):
        flag = bool(no_set_prior)
        default = type(self).DO_STEP

        def step(t: float, h: float) -> int:
            self.DO_STEP, self._warning = default, None
            try:
                if abs(t - self._time) > 1e-9 * max(1.0, abs(t)):
                    return self._failed(f"the step starts at t = {t:.17g} s, but the FMU is "
                                        f"at t = {self._time:.17g} s", 3, t)
                if self._run(t, t + h, flag):
                    return TERMINATED
            except CallFailed as exc:
                return self._failed(exc.function, exc.status, exc.time)
            except IntegratorFailed as exc:
                return self._failed(exc.message, 2, exc.time)
            if self._warning:
                self._failed(self._warning, 1, self._now)
                return 1
            return 0

        return step

    # --- FMU state -----------------------------------------------------------------------------------
    def get_state(self, time: float | None = None) -> _Saved:
        """The FMU state (``fmi2GetFMUstate`` / ``fmi3GetFMUState``) and the integrator's
        state; free it with :meth:`free_state`."""
        state = super().get_state(time)
        try:
            x = self.states()
        except CallFailed as exc:
            raise self.fail(exc.function, exc.status, time) from None
        return _Saved(state, self._time, x, self._z_ref.copy(), self._next_event, self._end,
                      {k: c.copy() for k, c in self._caches.items()}, dict(self._typed_last))

    def set_state(self, state: _Saved, time: float | None = None) -> None:
        """Restore the FMU state and the integrator's state; re-initialize the integrator."""
        super().set_state(state.fmu, time)
        self._time, self._z_ref = state.time, state.z.copy()
        self._next_event, self._end = state.next_event, state.end
        for key, saved in state.inputs.items():
            if key in self._caches:
                self._caches[key][:] = saved
        self._typed_last = dict(state.typed)
        self._inputs_changed = False
        self.DO_STEP = type(self).DO_STEP
        self.GET_FLOAT, self.SET_FLOAT = self._labels
        if state.end is None and self.integrator is not None:
            try:
                self.set_tx(state.time, state.x)
                self.integrator.reset(state.time)
            except CallFailed as exc:
                raise self.fail(exc.function, exc.status, time) from None

    def free_state(self, state: _Saved) -> None:
        super().free_state(state.fmu)

    def reset(self) -> None:
        """``fmi2Reset`` / ``fmi3Reset``: back to the instantiated state."""
        super().reset()
        self._clear()

    def free(self) -> None:
        """Free the instance and unload the library (idempotent)."""
        self.integrator = None
        super().free()
