"""Integrators of model-exchange components (:mod:`building_sway.cosim.model_exchange`).

An integrator advances the continuous states of one model-exchange FMU instance from t
towards t_next and leaves the instance at the point it reached. It sees the FMU through a
*model* (the :class:`~building_sway.cosim.model_exchange.ModelExchangeSlave`) that offers

* ``nx``, ``nz``: numbers of continuous states and event indicators; ``n = max(nx, 1)``
  (an FMU without states is integrated with one dummy state of derivative 0, as fmpy
  does, so that event indicators depending on time alone can still be located);
* ``states()``, ``set_tx(t, x)``, ``rhs(t, x)``, ``indicators()``, ``nominals()`` on numpy
  arrays, and ``set_time(t)``, ``get_states_ptr(p, n)``, ``set_states_ptr(p, n)``,
  ``derivatives_ptr(p, n)``, ``indicators_ptr(p, n)``, ``nominals_ptr(p, n)`` on ctypes
  ``double`` pointers (CVode's vectors; the signatures fmpy's CVodeSolver calls);

every call raising :class:`CallFailed` when the FMU returns a status worse than a warning.

``advance(t, t_next) -> (t_reached, located)``: ``located`` is True when the integrator
stopped at a root of an event indicator that it located itself; t_reached < t_next then.
Time events, the check of the indicators' signs, step events and the event iteration are
the model's job. ``reset(t)`` re-initializes the integrator from the FMU's states at t
(after an event, an input jump, or a restored FMU state).

The integrators (:data:`INTEGRATORS`):

* ``"cvode"``: fmpy's :class:`fmpy.sundials.CVodeSolver` configured as fmpy's
  ``simulate_fmu`` configures it (CVODE BDF, dense Jacobian and linear solver, root
  finding on all event indicators), with relative tolerance ``integrator_rtol``, absolute
  tolerance ``integrator_atol`` or, as in fmpy, ``integrator_rtol`` times the FMU's
  nominal values of the states, and the maximum internal step ``integrator_step`` when
  given. Unlike fmpy it stops exactly at t_next (``CVodeSetStopTime``), so that it never
  evaluates the FMU past the communication point, where inputs change, or past a time
  event; it keeps its history from one call to the next unless reset.
* ``"euler"``: fixed-step forward Euler, x += h f(t, x), on the grid t_start + k h
  (h = ``integrator_step``): the Reference FMUs' own fixed-step solver, so that a
  communication step that is a multiple of h reproduces their results. A communication
  point or time event between grid points ends a shorter step there; the next step goes
  on to the grid point.
* a method of :func:`scipy.integrate.solve_ivp` (``"RK45"``, ``"RK23"``, ``"DOP853"``,
  ``"Radau"``, ``"BDF"``, ``"LSODA"``) with ``rtol``/``atol`` as for CVode, ``max_step``
  ``integrator_step`` when given, and one terminal event function per event indicator;
  each call starts afresh from the FMU's states.
"""

from __future__ import annotations

import math
from ctypes import byref, c_double, c_int, c_void_p
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..validation import choice, positive

__all__ = ["INTEGRATORS", "CallFailed", "IntegratorFailed", "IntegratorSettings",
           "integrator_settings", "make_integrator"]

#: Integrators of model-exchange components: fmpy's CVode (BDF), fixed-step forward Euler,
#: or a method of scipy's solve_ivp.
INTEGRATORS = ("cvode", "euler", "RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")
#: CVode's limit of internal steps per call (one call covers at most a communication step).
CVODE_MAX_STEPS = 100_000
_CV_ROOT_RETURN = 2


class CallFailed(Exception):
    """An FMI function returned a status worse than a warning: ``function`` (e.g.
    ``"fmi2GetDerivatives"``), ``status`` (int) and the FMU's ``time`` [s] then."""

    def __init__(self, function: str, status: int, time: float | None):
        super().__init__(function, status, time)
        self.function, self.status, self.time = function, int(status), time


class IntegratorFailed(Exception):
    """The integrator itself failed (no FMU error): ``message`` says how, ``time`` [s]."""

    def __init__(self, message: str, time: float):
        super().__init__(message, time)
        self.message, self.time = message, time


@dataclass(frozen=True)
class IntegratorSettings:
    """The integrator of the model-exchange components of a run.

    Attributes
    ----------
    name : str
        One of :data:`INTEGRATORS`.
    rtol : float
        Relative tolerance [-].
    atol : float or None
        Absolute tolerance (units of the states); None: ``rtol`` times the states' nominal
        values.
    step : float or None
        Euler step [s]; the largest internal step [s] of the other integrators (None: no
        limit but the communication step).
    """

    name: str = "cvode"
    rtol: float = 1e-6
    atol: float | None = None
    step: float | None = None


def integrator_settings(options=None) -> IntegratorSettings:
    """The checked settings from ``options`` (a :class:`~building_sway.cosim.master.MasterConfig`
    or any object with ``integrator``, ``integrator_rtol``, ``integrator_atol``,
    ``integrator_step``; None for the defaults).

    Raises
    ------
    ParameterError
        An unknown integrator, a tolerance or step that is not positive, ``"euler"``
        without a step.
    """
    default = IntegratorSettings()
    name = choice("integrator", getattr(options, "integrator", default.name), INTEGRATORS)
    rtol = positive("integrator_rtol", getattr(options, "integrator_rtol", default.rtol))
    atol = getattr(options, "integrator_atol", None)
    step = getattr(options, "integrator_step", None)
    if atol is not None:
        atol = positive("integrator_atol", atol, "(units of the states)")
    if step is not None:
        step = positive("integrator_step", step, "s")
    elif name == "euler":
        raise ParameterError("integrator = 'euler' needs integrator_step (the fixed Euler "
                             "step [s] of model-exchange components)")
    return IntegratorSettings(name, rtol, atol, step)


def make_integrator(settings: IntegratorSettings, model, t0: float):
    """The integrator of ``settings`` for ``model``, started at ``t0`` [s] from the FMU's
    current states."""
    if settings.name == "euler":
        return EulerIntegrator(model, settings.step, t0)
    if settings.name == "cvode":
        return CVodeIntegrator(model, settings, t0)
    return ScipyIntegrator(model, settings)


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-12 * max(1.0, abs(a), abs(b))


class EulerIntegrator:
    """Forward Euler on the grid t0 + k h: one step per :meth:`advance` (so that the model
    checks the indicators and completes the integrator step after each, as the
    Reference FMUs do after each of their fixed steps)."""

    def __init__(self, model, step: float, t0: float):
        self.model, self.h, self.t0 = model, float(step), float(t0)

    def reset(self, t: float) -> None:
        """Nothing to re-initialize (Euler has no history)."""

    def advance(self, t: float, t_next: float) -> tuple[float, bool]:
        h, t0 = self.h, self.t0
        k = round((t - t0) / h)
        on_grid = _close(t, t0 + k * h)
        if not on_grid:
            k = math.floor((t - t0) / h)
        grid = t0 + (k + 1) * h
        if grid < t_next and not _close(grid, t_next):
            target, dt = grid, (h if on_grid else grid - t)
        else:
            target = t_next
            dt = h if on_grid and _close(grid, t_next) else t_next - t
        m = self.model
        x = m.states()
        x = x + dt * m.rhs(t, x)
        m.set_tx(target, x)
        return target, False


class ScipyIntegrator:
    """A :func:`scipy.integrate.solve_ivp` method from t to t_next, stopping at the first
    root of an event indicator (terminal events, located by scipy)."""

    def __init__(self, model, settings: IntegratorSettings):
        self.model, self.settings = model, settings
        self._key, self._z = None, None
        self.events = []
        for i in range(model.nz):
            def event(t, x, i=i):
                return self._indicators(t, x)[i]
            event.terminal = True
            self.events.append(event)

    def _indicators(self, t, x):
        key = (float(t), x.tobytes())
        if key != self._key:  # every event function asks at the same (t, x)
            self.model.set_tx(t, x)
            self._z, self._key = self.model.indicators(), key
        return self._z

    def reset(self, t: float) -> None:
        """Nothing to re-initialize (each call starts from the FMU's states)."""
        self._key = None

    def advance(self, t: float, t_next: float) -> tuple[float, bool]:
        from scipy.integrate import solve_ivp

        s, m = self.settings, self.model
        self._key = None
        atol = s.atol if s.atol is not None else s.rtol * np.abs(m.nominals())
        sol = solve_ivp(m.rhs, (t, t_next), m.states(), method=s.name, rtol=s.rtol,
                        atol=atol, events=self.events or None,
                        max_step=s.step if s.step is not None else np.inf)
        if sol.status < 0:
            raise IntegratorFailed(f"solve_ivp ({s.name}) failed: {sol.message}",
                                   float(sol.t[-1]))
        t_r = float(sol.t[-1])
        m.set_tx(t_r, sol.y[:, -1])
        return t_r, sol.status == 1


_SOLVER: list = []  # the CVodeSolver subclass, defined on first use (loads SUNDIALS)


def _solver_class():
    """fmpy's CVodeSolver with right-hand side and root functions that carry an FMU failure
    out of CVode (an exception inside a ctypes callback would be lost), tolerances as in
    :class:`CVodeIntegrator`, and a re-initialization that applies them."""
    if _SOLVER:
        return _SOLVER[0]
    from fmpy.sundials import NV_DATA_S, CVodeReInit, CVodeSolver, CVodeSVtolerances

    class Solver(CVodeSolver):
        def __init__(self, model, settings: IntegratorSettings, t0: float):
            self.model, self.settings, self.failure = model, settings, None
            super().__init__(nx=model.nx, nz=model.nz, get_x=model.get_states_ptr,
                             set_x=model.set_states_ptr, get_dx=model.derivatives_ptr,
                             get_z=model.indicators_ptr, get_nominals=model.nominals_ptr,
                             set_time=model.set_time, input=None, startTime=float(t0),
                             maxStep=math.inf if settings.step is None else settings.step,
                             relativeTolerance=settings.rtol, maxNumSteps=CVODE_MAX_STEPS)
            self.tolerances()

        def tolerances(self):
            m, s = self.model, self.settings
            if m.nx:
                if s.atol is not None:
                    self.npabstol[:] = s.atol
                else:
                    m.nominals_ptr(self.pabstol, m.nx)
                    self.npabstol[:] = s.rtol * np.abs(self.npabstol)
            CVodeSVtolerances(self.cvode_mem, s.rtol, self.abstol)

        def reinit(self, t: float):
            if self.model.nx:
                self.model.get_states_ptr(self.px, self.model.nx)
            self.tolerances()
            CVodeReInit(self.cvode_mem, float(t), self.x)

        def evaluate(self, t, y, out, derivatives: bool) -> int:
            """The FMU at (t, y): derivatives or event indicators into ``out``; -1 (CVode's
            unrecoverable failure) with the exception kept when the FMU fails."""
            m = self.model
            try:
                m.set_time(t)
                if m.nx:
                    m.set_states_ptr(NV_DATA_S(y), m.nx)
                if not derivatives:
                    m.indicators_ptr(out, m.nz)
                elif m.nx:
                    m.derivatives_ptr(NV_DATA_S(out), m.nx)
                else:
                    NV_DATA_S(out)[0] = 0.0
            except Exception as exc:  # noqa: BLE001 - carried out of the C callback
                self.failure = exc
                return -1
            return 0

        def f(self, t, y, ydot, user_data):
            return self.evaluate(t, y, ydot, True)

        def g(self, t, y, gout, user_data):
            return self.evaluate(t, y, gout, False)

    _SOLVER.append(Solver)
    return Solver


def _set_stop_time():
    from fmpy.sundials.libraries import sundials_cvode

    fn = sundials_cvode.CVodeSetStopTime
    fn.argtypes, fn.restype = [c_void_p, c_double], c_int
    return fn


class CVodeIntegrator:
    """fmpy's CVode solver (see the module docstring), stopping exactly at t_next."""

    def __init__(self, model, settings: IntegratorSettings, t0: float):
        self.model = model
        self.solver = _solver_class()(model, settings, t0)
        self.t: float | None = float(t0)
        self._stop = _set_stop_time()

    def reset(self, t: float) -> None:
        self.solver.reinit(t)
        self.t = float(t)

    def advance(self, t: float, t_next: float) -> tuple[float, bool]:
        from fmpy.sundials import CV_NORMAL, CVode

        s = self.solver
        if self.t is None or t != self.t:
            self.reset(t)
        s.failure = None
        self._stop(s.cvode_mem, t_next)
        tret = c_double(t)
        flag = CVode(s.cvode_mem, t_next, s.x, byref(tret), CV_NORMAL)
        if s.failure is not None or flag < 0:
            self.t = None  # the history is not to be trusted: re-initialize next time
            if s.failure is not None:
                raise s.failure
            info = "; ".join(str(v) for v in s.error_info[1:]) if s.error_info else ""
            raise IntegratorFailed(f"CVode failed with flag {flag}" +
                                   (f" ({info})" if info else ""), float(tret.value))
        t_r = float(tret.value)
        m = self.model
        m.set_time(t_r)
        if m.nx:
            m.set_states_ptr(s.px, m.nx)
        self.t = t_r
        return t_r, flag == _CV_ROOT_RETURN
