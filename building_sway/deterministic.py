"""Deterministic response of the cable-car model to harmonic building sway.

Integrates the non-linear N-mode equations (2.8) (N = 1: Eq. 2.10) driven by
v0 = A0 sin(Omega0 t + phi) with an explicit high-order Runge-Kutta method (scipy's
DOP853), restarting at every breakpoint of the travel profile so that each piece sees
one-sided (constant) acceleration. The right-hand side is the model core's
:func:`building_sway.model.mechanical_drift_into`, compiled with numba.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from scipy.integrate import solve_ivp

from . import jit, model
from .errors import ParameterError, TooManyEvaluations
from .params import Parameters
from .profile import TravelProfile
from .results import TrajectoryResult
from .validation import increasing_times, output_grid, real

numba = jit.require_numba()

__all__ = ["DeterministicResult", "solve_deterministic", "DEFAULT_RTOL", "DEFAULT_ATOL"]

#: Default tolerances: halving them changes q by less than 1e-8 m on the paper's case
#: (tests/test_deterministic.py measures it).
DEFAULT_RTOL = 1e-10
DEFAULT_ATOL = 1e-12


@dataclass(frozen=True)
class DeterministicResult(TrajectoryResult):
    """Response to harmonic sway (the result protocol of :mod:`building_sway.results`:
    ``times``, ``labels``, ``value(label)``).

    Attributes
    ----------
    times : ndarray, shape (n_t,)
        Output times [s].
    states : ndarray, shape (n_t, 2N + 2)
        Mechanical state in :func:`model.state_labels` order (stochastic=False):
        q_1..q_N [m], q_1'..q_N' [m/s], u_M [m], u_M' [m/s].
    labels : list of str
    params : Parameters
    success : bool
    message : str
    n_rhs : int
        Number of right-hand-side evaluations.
    rtol, atol : float
        Tolerances used.
    """

    times: np.ndarray
    states: np.ndarray
    labels: list[str]
    params: Parameters
    success: bool
    message: str
    n_rhs: int = 0
    rtol: float = DEFAULT_RTOL
    atol: float = DEFAULT_ATOL
    profile: TravelProfile | None = field(default=None, repr=False, compare=False)

    def value(self, label: str) -> np.ndarray:
        """One state component by label (``"q1"``, ``"uM_dot"``, ...) [m or m/s]."""
        return self.states[:, self.index(label)]

    def columns(self) -> dict[str, np.ndarray]:
        """CSV columns: time, q1, q1_dot, ..., qN, qN_dot, uM, uM_dot, L, omega1_hz, omegaM_hz."""
        n = self.params.rope.n_modes
        prof = self.profile or TravelProfile(self.params.profile)
        L, V, a = prof.evaluate(self.times)
        cols = {"time": self.times}
        for r in range(1, n + 1):
            cols[f"q{r}"] = self.value(f"q{r}")
            cols[f"q{r}_dot"] = self.value(f"q{r}_dot")
        cols["uM"] = self.value("uM")
        cols["uM_dot"] = self.value("uM_dot")
        cols["L"] = L
        cols["omega1_hz"] = model.rope_frequencies(self.params, L, V, a)[..., 0] / (2 * math.pi)
        cols["omegaM_hz"] = model.car_frequency(self.params, L) / (2 * math.pi)
        return cols


@numba.njit(cache=True)
def _rhs(t, x, consts, n, L, V, a, amp, omega, phase, coef, u, out):
    """The compiled right-hand side: coefficients at (L, V, a), harmonic sway at t, drift."""
    model.coefficients_into(consts, n, L, V, a, coef)
    v0, v0d, v0dd, _ = model.harmonic_sway(amp, omega, phase, t)
    u[0] = v0
    u[1] = v0d
    u[2] = v0dd
    model.mechanical_drift_into(x, u, coef, out)
    return out


def _kernel():
    """The compiled right-hand side, its disk cache keyed on model.py too (see
    building_sway.jit)."""
    jit.stamp_caches((_rhs,), (model, sys.modules[__name__]))
    return _rhs


def solve_deterministic(params: Parameters, *, t_end: float = 60.0, dt_output: float = 0.05,
                        rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL,
                        x0: np.ndarray | None = None, times: np.ndarray | None = None,
                        coefficient_hook: Callable | None = None,
                        state_limit: float = 1e4, max_evaluations: int = 2_000_000,
                        ) -> DeterministicResult:
    """Non-linear response to harmonic sway v0 = A0 sin(Omega0 t + phi), Eq. (2.8)/(2.10).

    Parameters
    ----------
    params : Parameters
        Model parameters (the sway's amplitude, frequency and phase are used).
    t_end : float
        End time [s] (start is t = 0).
    dt_output : float
        Output interval [s]; ignored when ``times`` is given.
    rtol, atol : float
        Tolerances of the DOP853 integrator (relative; absolute in m and m/s).
    x0 : ndarray, optional
        Initial mechanical state (default: rope and car at rest, MODEL.md).
    times : ndarray, optional
        Explicit increasing output times in [0, t_end].
    coefficient_hook : callable, optional
        ``hook(t, coef) -> coef`` applied to the packed coefficients (model.coefficients_into)
        at every evaluation, ``t`` [s] the time of the evaluation: a seam for tests and
        studies (e.g. zero the non-linear blocks or freeze the length). Uses the uncompiled
        model core.
    state_limit : float
        The run is declared diverged when any state component exceeds this magnitude
        (m or m/s; default 1e4, far beyond any physical rope motion).
    max_evaluations : int
        Cap on right-hand-side evaluations (the paper's case needs about 3e4); a run
        needing more is stopped and reported as too stiff or diverging.

    Returns
    -------
    DeterministicResult
        ``success=False`` with a message naming the time when the integration fails or
        the state leaves the finite range.
    """
    rtol = real("rtol", rtol, lo=0.0, hi=1.0)
    atol = real("atol", atol, lo=0.0, hi=1.0)
    if times is None:
        times = output_grid(t_end, dt_output)
    else:
        times = increasing_times("times", times, lo=0.0)
        t_end = float(times[-1])
    n = params.rope.n_modes
    size = model.mechanical_size(n)
    x = np.zeros(size) if x0 is None else np.array(x0, dtype=float)
    if x.shape != (size,) or not np.all(np.isfinite(x)):
        raise ParameterError(f"x0 must be {size} finite numbers (2N + 2 with N = {n})")
    prof = TravelProfile(params.profile)
    consts = model.physical_constants(params)
    sw = params.sway
    amp, omega, phase = sw.sway_amplitude, sw.omega0, sw.sway_phase
    rhs = _kernel()
    coef = np.empty(model.n_coefficients(n))
    u = np.empty(3)
    states = np.full((times.size, size), np.nan)
    n_rhs = 0
    success, message = True, "integration successful"
    if times[0] == 0.0:
        states[0] = x
    counter = [0]
    if np.max(np.abs(x)) > state_limit:
        return DeterministicResult(times=times, states=states,
                                   labels=model.state_labels(n, stochastic=False), params=params,
                                   success=False, message=f"diverged: the initial state exceeds "
                                   f"state_limit = {state_limit:g} near t = 0 s", profile=prof)

    def diverged(t, xx):
        return state_limit - np.max(np.abs(xx))

    diverged.terminal = True
    for seg, a_t, b_t in prof.intervals(0.0, t_end):
        def f(t, xx, seg=seg):
            counter[0] += 1
            if counter[0] > max_evaluations:
                raise TooManyEvaluations(t)
            L, V, a = prof.evaluate_segment(seg, t)
            if coefficient_hook is None:
                return rhs(t, xx, consts, n, float(L), float(V), float(a), amp, omega, phase,
                           coef, u, np.empty(size))
            c = coefficient_hook(t, model.coefficients_into(consts, n, L, V, a, coef.copy()))
            u[:] = model.harmonic_sway(amp, omega, phase, t)[:3]
            return model.mechanical_drift_into(xx, u, c, np.empty(size))

        mask = (times > a_t) & (times < b_t)
        t_eval = np.append(times[mask], b_t)  # always end on b_t: the restart state
        try:
            sol = solve_ivp(f, (a_t, b_t), x, method="DOP853", rtol=rtol, atol=atol,
                            t_eval=t_eval, events=diverged)
        except TooManyEvaluations as exc:
            success = False
            message = (f"stopped near t = {exc.args[0]:.6g} s after {max_evaluations} "
                       f"right-hand-side evaluations: the response is diverging or too stiff")
            break
        n_rhs += sol.nfev
        if sol.status != 0 or not np.all(np.isfinite(sol.y)):
            success = False
            if sol.status == 1:
                bad = sol.t_events[0][0]
                why = f"a state component exceeded state_limit = {state_limit:g}"
            else:
                reached = np.asarray(sol.t)  # a list when scipy fails before t_eval
                bad = reached[-1] if reached.size else a_t
                why = sol.message if sol.status != 0 else "the state became non-finite"
            message = f"diverged in [{a_t:g}, {b_t:g}] s near t = {bad:.6g} s: {why}"
            break
        states[mask] = sol.y.T[:-1]
        states[times == b_t] = sol.y[:, -1]
        x = sol.y[:, -1]
    return DeterministicResult(times=times, states=states, labels=model.state_labels(n, stochastic=False),
                               params=params, success=success, message=message, n_rhs=n_rhs,
                               rtol=rtol, atol=atol, profile=prof)
