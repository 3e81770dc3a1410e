"""The co-simulation master: life cycle, step control and status handling (fmpy; FMI 2.0
and 3.0, co-simulation and model exchange, through the slave interface of
:mod:`building_sway.cosim.slave`).

Life cycle of a run (:meth:`Master.run`; FMI 2.0 section 4.2.4, FMI 3.0 section 4.2)
------------------------------------------------------------------------------------
instantiate (once per :class:`Master`; reset before every later run) -> parameter and
start values (the system file's bindings, then the run's overrides) -> setupExperiment
(FMI 2.0; FMI 3.0 passes t_start and t_end on entering initialization) ->
enterInitializationMode -> input propagation (as many rounds of "set inputs from the
sources' outputs, read outputs" in Gauss-Seidel order as there are components, as
libcosim does) -> exitInitializationMode -> outputs at t_start recorded -> steps ->
terminate. :meth:`Master.close` frees the instances. An FMU asking to end the simulation
(FMI 2.0: ``fmi2Discard`` with ``fmi2Terminated``; FMI 3.0: ``terminateSimulation``) ends
the run at its time, successfully: every component finishes that step, the outputs are
recorded there and the message names the component.

Step control
------------
(The loops are in :mod:`building_sway.cosim.stepping` and
:mod:`building_sway.cosim.extrapolation`.) Communication points lie on an
integer grid: t = t_start + n * tick with
tick = step / 2**max_halvings and an integer n; a step size is the difference of two grid
points, so no time is ever accumulated in floating point (t_k = t_start + k * step exactly
as a direct product).

* Fixed step (default): steps of ``step``. With ``rollback`` the FMU states are saved at the
  start of every step, and a step an FMU discards (``fmi2Discard``) is redone from there as
  2, 4, 8, ... equal sub-steps (at most 2**max_halvings).
* Error control (``error_control = tol``): step doubling. From the saved state at t, one step
  of H and two of H/2 are taken; the local error estimate is
  err = max_i |y_i(two halves) - y_i(one step)| / (tol + rtol |y_i|) over every output the
  master reads (connected and recorded). err <= 1 accepts the two half steps, otherwise the
  FMUs are restored and H is halved. After an accepted step, H is doubled (when t is a
  multiple of 2H) if the error predicted for 2H, err * g(H), is at most 1; g(H) =
  2**(order + 1) for a local error ~ H**(order + 1) until a rejection of 2H followed by an
  accepted H from the same point measures it (g = err(2H) / err(H), at least 2, infinite
  when err(H) = 0 or 2H was discarded), so that a system whose true order is higher does
  not retry a too-large step over and over. A measured g holds for 32 accepted steps; then
  the assumed one applies again until the next rejection measures it anew. H never
  exceeds ``step``, and steps never cross the output grid (multiples of ``step``), where
  results are recorded. A discard counts as a rejection. ``tol`` bounds the *local* error
  of each accepted step, as in ODE solvers; how local errors add up to the global error
  depends on the system: they are damped away in dissipative systems, and amplified near
  a resonance. So local control pays where the needed step varies along the run (a fast
  transient), not on the standard system, whose local coupling error is the same all
  along the run (``bench/error_control.py``, BENCHMARKS.md).
* Global error control (``error_control = tol, error_estimate = "global"``;
  :mod:`building_sway.cosim.extrapolation`): the step-doubled trajectories h, 2h and 4h
  run side by side without being reset, switched through the FMU states; the recorded
  values are their Richardson extrapolation (order ``error_order + 1``), and the run is
  repeated from t_start with the step its error estimate predicts until the estimated
  error over the whole run (at every point of the 4h chain) is within tolerance. It pays
  where errors accumulate, as on the standard system passing its resonance; its first
  attempt uses h = step / 2, so give a larger ``step`` for loose tolerances (measured in
  BENCHMARKS.md, ``bench/error_control.py``).

Both need deterministic FMUs: with narrow-band sway the BuildingSway FMU draws its noise
per step, so steps of different sizes see different noise (global control notices that
its results do not converge and stops; local control cannot tell).

Rollback needs ``fmi2GetFMUstate``/``fmi2SetFMUstate`` of every FMU: every mode using it
checks the ``canGetAndSetFMUstate`` capability of each FMU before anything runs and
refuses with a :class:`~building_sway.errors.ParameterError` naming the component
otherwise.

Status handling
---------------
A warning: logged (channel ``building_sway.cosim``) and listed in
``CosimResult.warnings``; the run goes on. A discarded step (not a termination request):
retried as above where rollback is on, otherwise the run stops. Error, Fatal (and a
discard that cannot be retried): the run stops; the result has ``success=False`` and a message naming the
component, the function, the time and the FMU's log; nothing is recorded past the last
completed communication point. fmi2Pending (asynchronous steps, which this master does not
use) counts as a failure. Divergence -- an output that is non-finite or whose magnitude
exceeds ``output_limit`` -- stops the run the same way, naming the output.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from ..errors import (FMUError, ParameterError, RunStopped, SimulationTerminated,
                      SystemFileError)
from ..results import TrajectoryResult
from ..validation import choice, integer, non_negative, positive, range_error, real
from .coupling import Coupler
from .extrapolation import run_global_error_control
from .integrators import INTEGRATORS
from .recorder import Recorder
from .fmi2 import claim_logger
from .adapters import open_slave
from .slave import Slave
from .stepping import check_divergence, run_error_control, run_fixed
from .variables import check_value, element_names
from .system import System, load_system

__all__ = ["ALGORITHMS", "ERROR_ESTIMATES", "MasterConfig", "CosimResult", "Master", "run_cosim"]

#: Coupling algorithms.
ALGORITHMS = ("jacobi", "gauss-seidel")
#: What error control bounds: the error each step adds, or the error of the result.
ERROR_ESTIMATES = ("local", "global")


@dataclass(frozen=True)
class MasterConfig:
    """Settings of a co-simulation run (validated; ``ParameterError`` names the field).

    Attributes
    ----------
    step : float
        Communication step h [s]; with error control the largest step and the output
        interval. ``t_end - t_start`` must be an integer multiple of it.
    t_end : float
        End time [s].
    t_start : float
        Start time [s] (default 0).
    algorithm : str
        ``"jacobi"`` or ``"gauss-seidel"``.
    error_control : float or None
        Absolute tolerance of the error estimate (units of the outputs); None for fixed
        steps.
    error_estimate : str
        ``"local"`` (default): step doubling bounds the error each step adds.
        ``"global"``: the step-doubled trajectories run on their own, the recorded values
        are their Richardson extrapolation, and the estimated error of those values over
        the whole run is bounded (:mod:`building_sway.cosim.extrapolation`).
    error_rtol : float
        Relative part of the tolerance (default 0).
    error_order : int
        Order p of the coupling: local error ~ H^(p+1), global error ~ h^p (default 1, the
        order of zero-order-hold coupling; 2 for the standard system, whose car takes the
        jerk). Local control assumes it for increasing the step until the growth of the
        error with the step is measured; global control extrapolates with it and checks it.
    max_halvings : int
        Smallest step = step / 2**max_halvings (default 10).
    rollback : bool or None
        Save FMU states every step so that discarded steps can be retried; None (default)
        means: on with error control, off otherwise.
    record : tuple of str or None
        Outputs ``"<component>.<variable>"`` to record; None: every Real output.
    record_every : int
        Record every this many communication steps (output step ``record_every * step``).
    output_limit : float
        Divergence bound: the run stops when an output read by the master is non-finite or
        exceeds this magnitude (default 1e10).
    order : tuple of str or None
        Gauss-Seidel order overriding the one of the connection graph.
    progress : bool or None
        tqdm progress bar: True/False, or None for "when stderr is a terminal and the run
        has more than 2000 steps".
    integrator : str
        How model-exchange components are integrated, one of
        :data:`~building_sway.cosim.integrators.INTEGRATORS` (default ``"cvode"``).
    integrator_rtol : float
        Their relative tolerance [-] (default 1e-6).
    integrator_atol : float or None
        Their absolute tolerance (units of the states); None: ``integrator_rtol`` times
        the states' nominal values.
    integrator_step : float or None
        The Euler step [s] (required by ``"euler"``); the largest internal step [s] of the
        other integrators.
    """

    step: float
    t_end: float
    t_start: float = 0.0
    algorithm: str = "jacobi"
    error_control: float | None = None
    error_estimate: str = "local"
    error_rtol: float = 0.0
    error_order: int = 1
    max_halvings: int = 10
    rollback: bool | None = None
    record: tuple[str, ...] | None = None
    record_every: int = 1
    output_limit: float = 1e10
    order: tuple[str, ...] | None = None
    progress: bool | None = None
    integrator: str = "cvode"
    integrator_rtol: float = 1e-6
    integrator_atol: float | None = None
    integrator_step: float | None = None

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "step", positive("step", self.step, "s"))
        t0 = real("t_start", self.t_start, "s")
        t1 = real("t_end", self.t_end, "s", lo=t0, valid=f"(t_start = {t0:g}, inf)")
        set_(self, "t_start", t0)
        set_(self, "t_end", t1)
        ratio = (t1 - t0) / self.step
        if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
            raise range_error("step", self.step, "s", "an integer fraction of t_end - t_start = "
                              f"{t1 - t0:g} s", f"(t_end - t_start) / step = {ratio:.12g}")
        choice("algorithm", self.algorithm, ALGORITHMS)
        if self.error_control is not None:
            set_(self, "error_control", positive("error_control", self.error_control,
                                                  "(units of the outputs)"))
        choice("error_estimate", self.error_estimate, ERROR_ESTIMATES)
        if self.error_estimate != "local" and self.error_control is None:
            raise ParameterError(f"error_estimate = {self.error_estimate!r} needs error_control "
                                 "(a tolerance, in the units of the outputs)")
        set_(self, "error_rtol", non_negative("error_rtol", self.error_rtol))
        set_(self, "error_order", integer("error_order", self.error_order, lo=1, hi=8))
        set_(self, "max_halvings", integer("max_halvings", self.max_halvings, lo=0, hi=30))
        if self.global_error_control and self.max_halvings < 2:
            raise range_error("max_halvings", self.max_halvings, "-", "[2, 30] with global "
                              "error control (chains of h, 2h and 4h <= 2 step)")
        set_(self, "record_every", integer("record_every", self.record_every, lo=1, hi=2**62))
        set_(self, "output_limit", positive("output_limit", self.output_limit,
                                             "(units of the outputs)"))
        if self.rollback is not None:
            choice("rollback", self.rollback, (True, False))
        if self.record is not None:
            set_(self, "record", tuple(str(r) for r in self.record))
        if self.order is not None:
            set_(self, "order", tuple(str(o) for o in self.order))
        choice("integrator", self.integrator, INTEGRATORS)
        set_(self, "integrator_rtol", positive("integrator_rtol", self.integrator_rtol))
        if self.integrator_atol is not None:
            set_(self, "integrator_atol", positive("integrator_atol", self.integrator_atol,
                                                   "(units of the states)"))
        if self.integrator_step is not None:
            set_(self, "integrator_step", positive("integrator_step", self.integrator_step,
                                                   "s"))
        elif self.integrator == "euler":
            raise ParameterError("integrator = 'euler' needs integrator_step (the fixed "
                                 "Euler step [s] of model-exchange components)")

    @property
    def n_steps(self) -> int:
        """Communication steps of ``step`` from t_start to t_end."""
        return int(round((self.t_end - self.t_start) / self.step))

    @property
    def global_error_control(self) -> bool:
        """Whether the run bounds the global error (``error_estimate = "global"``)."""
        return self.error_control is not None and self.error_estimate == "global"

    @property
    def uses_rollback(self) -> bool:
        """Whether FMU states are saved (error control, or ``rollback=True``)."""
        return self.error_control is not None if self.rollback is None else bool(self.rollback)


@dataclass(frozen=True)
class CosimResult(TrajectoryResult):
    """Outcome of a co-simulation run (the result protocol of :mod:`building_sway.results`:
    ``times``, ``labels``, ``value(label)``).

    Attributes
    ----------
    data : ndarray, structured
        One row per recorded communication point: field ``time`` [s] and one field per
        recorded output ``"<component>.<variable>"`` (units of the FMU variable).
    labels : tuple of str
        The recorded outputs ``"<component>.<variable>"``, in column order.
    success : bool
        False when an FMU failed or the outputs diverged; ``message`` says where.
    message : str
    t_reached : float
        Last communication point reached [s].
    n_steps : int
        Accepted communication steps.
    n_rejected : int
        Rejected steps (error estimate too large, or discarded and retried).
    n_fmu_steps : int
        ``fmi2DoStep`` calls of all FMUs together (including rejected and trial steps).
    min_step : float
        Smallest accepted step [s].
    warnings : tuple of str
        FMU warnings (with component and time; a message repeated at the same time, as
        retried and step-doubled steps repeat it, once) and notes such as broken cycles.
    order : tuple of str
        Stepping order used (Gauss-Seidel; Jacobi lists the components).
    cycles : tuple of tuple of str
        Cycles of the connection graph.
    elapsed : float
        Wall-clock time of the stepping loop [s].
    config : MasterConfig
    accepted_steps : ndarray, shape (n_steps, 2)
        With error control: start time [s] and size [s] of every accepted step (empty for
        fixed steps, whose steps are ``config.step``); with global error control the
        steps h of the kept chain.
    error_estimates : ndarray, structured
        With global error control: the estimated error of the recorded (extrapolated)
        values, fields ``time`` and the recorded outputs; one row at every recorded time
        that is a point of the 4h chain (every other one on a first attempt with
        4h = 2 step), holding the largest estimate since the previous row; empty otherwise.
    attempts : tuple of dict
        With global error control: every attempt's step h [s] and why it was repeated.
    """

    data: np.ndarray
    labels: tuple[str, ...]
    success: bool
    message: str
    t_reached: float
    n_steps: int
    n_rejected: int
    n_fmu_steps: int
    min_step: float
    warnings: tuple[str, ...]
    order: tuple[str, ...]
    cycles: tuple[tuple[str, ...], ...]
    elapsed: float
    config: MasterConfig = field(repr=False)
    accepted_steps: np.ndarray = field(default_factory=lambda: np.empty((0, 2)), repr=False)
    error_estimates: np.ndarray = field(default_factory=lambda: np.empty(0), repr=False)
    attempts: tuple = ()

    @property
    def times(self) -> np.ndarray:
        """Recorded times [s]."""
        return np.asarray(self.data["time"])

    def index(self, label: str) -> int:
        """Column of a recorded output (``KeyError`` listing the recorded ones)."""
        if label not in self.labels:
            raise KeyError(f"{label!r} was not recorded; recorded: {', '.join(self.labels)}")
        return self.labels.index(label)

    def value(self, label: str) -> np.ndarray:
        """One recorded output ``"<component>.<variable>"`` over :attr:`times`."""
        self.index(label)
        return np.asarray(self.data[label])

    def values(self) -> np.ndarray:
        """Recorded outputs as a plain ``(n_rows, n_labels)`` array."""
        return np.column_stack([self.data[n] for n in self.labels]) if self.labels else \
            np.empty((len(self.data), 0))

    def columns(self) -> dict[str, np.ndarray]:
        """CSV columns: ``time``, then ``<component>.<variable>`` per recorded output."""
        return {"time": self.times, **{n: self.value(n) for n in self.labels}}

    def to_csv(self, path) -> Any:
        """Write :meth:`columns` as CSV (atomic write); returns the path."""
        from ..results import write_csv

        return write_csv(path, self.columns())


class Master:
    """Runs a loaded :class:`~building_sway.cosim.system.System` (instances are reused
    across runs: see the module docstring).

    Parameters
    ----------
    system : System
    config : MasterConfig

    Raises
    ------
    SystemFileError
        ``config.record`` or ``config.order`` names an unknown component or output.
    ParameterError
        Rollback (error control or ``rollback=True``) is requested but an FMU cannot get
        and set its state.
    FMUError
        An FMU cannot be loaded or instantiated.
    """

    def __init__(self, system: System, config: MasterConfig):
        self.system = system
        self.config = config
        names = config.record if config.record is not None else tuple(system.output_names())
        self.record_names = tuple(names)
        self._record_vars = [system.resolve_output(n) for n in names]
        self.columns = tuple(col for n, (_, v) in zip(names, self._record_vars)
                             for col in element_names(n, v))
        dup = sorted({n for n in names if list(names).count(n) > 1})
        if dup:
            raise ParameterError(f"record lists {dup[0]!r} more than once")
        if config.order is not None:
            if sorted(config.order) != sorted(system.components):
                raise SystemFileError(f"order = {config.order!r} must list every component "
                                      f"exactly once: {', '.join(system.components)}")
            self.order = config.order
        else:
            self.order = system.order
        if config.uses_rollback:
            why = ("error control" if config.error_control is not None else "rollback=True")
            for comp in system.components.values():
                if not comp.can_get_and_set_state:
                    raise ParameterError(
                        f"{why} needs rollback through the FMU state, but component "
                        f"{comp.name!r} ({comp.model_identifier} FMU, {comp.fmu_path.name}) "
                        "does not support it (canGetAndSetFMUstate is false); run it with "
                        "fixed steps and rollback off")
        claim_logger()
        self.slaves: dict[str, Slave] = {}
        try:
            for name, comp in system.components.items():
                self.slaves[name] = open_slave(comp, config)
        except BaseException:
            self.close()
            raise
        self._runs = 0

    # --- lifecycle -------------------------------------------------------------------------------
    def close(self) -> None:
        """Free all instances (idempotent)."""
        for s in self.slaves.values():
            try:
                s.free()
            except Exception:  # noqa: BLE001 - freeing must not hide the original error
                pass
        self.slaves = {}

    def __enter__(self) -> "Master":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _values(self, overrides: Mapping[str, Any] | None) -> dict[str, dict[str, Any]]:
        values = {name: {p.name: p.value for p in comp.parameters.values()}
                  for name, comp in self.system.components.items()}
        for key, value in (overrides or {}).items():
            comp, v = self.system.settable(str(key))
            values[comp][v.name] = check_value(v, value, str(key))
        return values

    def _prepare(self, overrides) -> None:
        cfg = self.config
        values = self._values(overrides)  # bad overrides raise before any instance changes
        for name, comp in self.system.components.items():
            s = self.slaves.get(name)
            if s is not None and s.state == "fatal":
                s.free()  # FMI 2.0: after fmi2Fatal only fmi2FreeInstance is allowed
                s = None
            if s is None:
                self.slaves[name] = open_slave(comp, cfg)
            elif self._runs:
                s.reset()
        self._runs += 1  # from here on the instances need a reset before the next run
        for name, s in self.slaves.items():
            for var, value in values[name].items():
                s.set_value(var, value, time=cfg.t_start)
        for s in self.slaves.values():
            s.setup(cfg.t_start, cfg.t_end)
        for s in self.slaves.values():
            s.enter_initialization(cfg.t_start)

    # --- running ------------------------------------------------------------------------------
    def run(self, parameters: Mapping[str, Any] | None = None) -> CosimResult:
        """One co-simulation run.

        Parameters
        ----------
        parameters : mapping, optional
            ``{"<component>.<variable>": value}`` overriding the system file's parameter
            values (parameters, or unconnected inputs).

        Returns
        -------
        CosimResult
            ``success=False`` (with the reason) on an FMU failure or divergence.
        """
        cfg = self.config
        coupler = recorder = None
        stats = dict(n_steps=0, n_rejected=0, n_fmu_steps=0, min_step=math.inf, history=[])
        notes: list[str] = list(self.system.warnings)
        if cfg.error_control is not None and not self.system.couplings:
            notes.append("error control estimates the coupling error only; this system has "
                         "no connections, so its estimate is zero and says nothing about the "
                         "FMUs' own (internal integration) error")
        if cfg.algorithm == "gauss-seidel":
            for cycle in self.system.cycles:
                first = [n for n in self.order if n in cycle][0]
                notes.append(f"cycle {' -> '.join(cycle)}: broken at {first!r}, which takes its "
                             "inputs inside the cycle from the previous communication point")
        t_reached = cfg.t_start
        success, message = True, ""
        start = _time.perf_counter()
        claim_logger()
        try:
            self._prepare(parameters)
            coupler = Coupler(self.slaves, self.system,
                              [(c, v.name) for c, v in self._record_vars], self.order)
            coupler.no_set_prior = 0 if cfg.uses_rollback else 1
            names, index, typed = _record_columns(coupler, self._record_vars,
                                                  self.record_names)
            recorder = Recorder(names, index, cfg.n_steps // cfg.record_every + 2, typed,
                                self.columns, coupler.typed_values)
            if cfg.global_error_control:
                stats["estimates"] = Recorder(names, index, cfg.n_steps + 2)
            fail = coupler.propagate_initial(cfg.t_start, len(self.slaves))
            if fail:
                raise fail[0].fail(fail[1], fail[2], cfg.t_start)
            for s in self.slaves.values():
                s.exit_initialization(cfg.t_start)
            fail = coupler.read_outputs(cfg.t_start)
            if fail:
                raise fail[0].fail(fail[1], fail[2], cfg.t_start)
            check_divergence(coupler, cfg.t_start, cfg.output_limit)
            recorder.record(cfg.t_start, coupler.Y)
            start = _time.perf_counter()
            loop = (run_global_error_control if cfg.global_error_control else
                    run_error_control if cfg.error_control is not None else run_fixed)
            t_reached = loop(coupler, recorder, cfg, stats)
            message = (f"{stats['n_steps']} steps to t = {t_reached:.9g} s ({cfg.algorithm}"
                       + _control_note(cfg, stats) + ")")
        except SimulationTerminated as end:
            component, t_end = end.args
            if cfg.global_error_control:  # the extrapolated results end at a whole period
                t_reached = recorder.last_time
                where = (f"stopped; the extrapolated results reach t = {t_reached:.9g} s, "
                         f"after {stats['n_steps']} steps")
            else:
                t_reached = t_end
                if recorder is not None and not recorder.last_time >= t_reached:
                    recorder.record(t_reached, coupler.Y)
                where = f"stopped there after {stats['n_steps']} steps"
            message = (f"component {component!r} asked to end the simulation at t = "
                       f"{t_end:.9g} s: {where} ({cfg.algorithm}{_control_note(cfg, stats)})")
        except RunStopped as stop:
            success, message = False, str(stop.args[0])
            t_reached = stop.args[1]
        except FMUError as exc:  # a failed FMI call, or an FMU adapter's own failure
            success, message = False, str(exc)
            time = getattr(exc, "time", None)
            t_reached = time if time is not None else t_reached
        elapsed = _time.perf_counter() - start
        for s in self.slaves.values():
            try:
                s.terminate(t_reached)
            except FMUError as exc:
                notes.append(str(exc))
        # the same warning at the same time again (a retried or step-doubled step): once
        warnings = tuple(dict.fromkeys(coupler.warnings if coupler is not None else ())) \
            + tuple(notes)
        if recorder is None:
            recorder = Recorder(self.columns, [0] * len(self.columns), 1)
        return CosimResult(
            data=recorder.table(), labels=self.columns, success=success, message=message,
            t_reached=t_reached, n_steps=stats["n_steps"], n_rejected=stats["n_rejected"],
            n_fmu_steps=stats["n_fmu_steps"], min_step=stats["min_step"], warnings=warnings,
            order=self.order if cfg.algorithm == "gauss-seidel" else tuple(self.system.components),
            cycles=self.system.cycles, elapsed=elapsed, config=cfg,
            accepted_steps=np.array(stats["history"], dtype=float).reshape(-1, 2),
            error_estimates=(stats["estimates"].table() if "estimates" in stats
                             else np.empty(0)),
            attempts=tuple(stats.get("attempts", ())))


def _record_columns(coupler, record_vars, record_names):
    """Float columns (names, indices into Y) and typed columns of the recorded outputs."""
    names, index, typed = [], [], []
    for (comp, var), qualified in zip(record_vars, record_names):
        cols = element_names(qualified, var)
        if var.is_float64:
            i0 = coupler.y_index[(comp, var.name)]
            names += cols
            index += range(i0, i0 + len(cols))
        else:
            typed += [(col, var.info.dtype, (comp, var.name), k if var.shape else None)
                      for k, col in enumerate(cols)]
    return names, index, typed


def _control_note(cfg: MasterConfig, stats: dict) -> str:
    if cfg.error_control is None:
        return ""
    if not cfg.global_error_control:
        return f", error control {cfg.error_control:g}, {stats['n_rejected']} rejected"
    est = stats["estimates"].array[:, 1:]
    worst = float(np.max(est)) if est.size else 0.0
    return (f", global error control {cfg.error_control:g}: h = {stats['min_step']:.6g} s "
            f"after {len(stats['attempts'])} attempt(s), largest estimated error of the "
            f"recorded outputs {worst:.3g}")


def run_cosim(system: System | str, config: MasterConfig, *,
              parameters: Mapping[str, Any] | None = None) -> CosimResult:
    """Run a system once: load it (if a path), run :class:`Master`, free everything.

    Parameters
    ----------
    system : System or path
        A loaded system, or an SSP file/folder for :func:`~building_sway.cosim.system.load_system`.
    config : MasterConfig
    parameters : mapping, optional
        See :meth:`Master.run`.
    """
    if isinstance(system, System):
        with Master(system, config) as master:
            return master.run(parameters)
    with load_system(system) as loaded, Master(loaded, config) as master:
        return master.run(parameters)

