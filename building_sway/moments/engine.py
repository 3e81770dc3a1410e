"""Generic cumulant-neglect closure engine: tables, integration, stationary states.

For any SDE dY = c(Y; coef) dt + G dW with c polynomial in (Y, coef) and G constant:

* :func:`closure_tables` reads the drift's polynomial structure off a kernel
  (:class:`~building_sway.moments.polydrift.PolynomialDrift`) and precomputes the closed moment
  equations (M.1)-(M.2) of :mod:`building_sway.moments.moment_system`;
* :func:`integrate_closure` integrates them (compiled Dormand-Prince 5(4),
  :func:`building_sway.moments.ode.dopri5_pieces`, for constant coefficients, scipy
  ``solve_ivp`` for coefficients given as a Python function of time), restarting at
  breakpoints, and returns a checked :class:`~building_sway.moments.closure_result.ClosureResult`
  (:func:`assemble_result`, from the run's :class:`ClosureSetup` and its
  :class:`IntegrationOutcome`);
* :func:`stationary_closure` solves dz/dt = 0 for constant coefficients.

Error norm: mixed, ``err_i / (atol_i + rtol |z_i|)`` with ``atol_i = atol * prod_k
s_k^alpha_k`` for the moment E[Z^alpha] (and ``atol * s_k`` for the mean of Y_k): ``atol`` is
dimensionless, relative to the state scales s_k.

The cable-car system (coefficients from the travel profile inside the compiled right-hand
side) is :func:`building_sway.moments.closure.moment_closure`.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from typing import Callable, NamedTuple, Sequence

import numpy as np

from .. import jit
from . import moment_system, ode, polydrift
from .closure_result import ClosureResult, first_covariance_failure, realizability
from .ode import INTEGRATORS
from ..errors import IntegrationError
from .moment_system import ClosureTables, build_tables, closure_rates_into
from ..validation import choice, increasing_times, integer, positive, positive_array, range_error

numba = jit.require_numba()

__all__ = ["DEFAULT_RTOL", "DEFAULT_ATOL", "INTEGRATORS", "closure_tables", "rates", "atol_vector",
           "ClosureSetup", "IntegrationOutcome", "assemble_result", "integrate_scipy",
           "integrate_closure", "stationary_closure"]

#: Default tolerances (mixed norm; atol relative to the state scales). On the paper's case,
#: tightening both 100x changes the mean and variance curves by < 1e-6 of their peaks
#: (``bench/closure_bench.py`` reports it as ``rel_accuracy``; figures in BENCHMARKS.md).
DEFAULT_RTOL = 1e-7
DEFAULT_ATOL = 1e-9


def closure_tables(kernel: Callable, n_states: int, n_coef: int, diffusion, *,
                   order: int = 4) -> ClosureTables:
    """Closed moment equations of dY = c(Y; coef) dt + G dW.

    Parameters
    ----------
    kernel : callable
        ``kernel(y, coef, out)`` in the style of :func:`model.drift_into` (polynomial in y and
        coef, ``+ - *`` only, ``a[..., k]`` indexing).
    n_states, n_coef : int
        Lengths of Y and of the coefficient vector.
    diffusion : array_like (n,) or (n, n)
        The noise column d (one Wiener process: D = d d^T) or the matrix D = G G^T.
    order : int
        Closure order K (central moments of orders 2..K are states).
    """
    D = np.asarray(diffusion, dtype=float)
    if D.ndim == 1:
        D = np.outer(D, D)
    return build_tables(polydrift.PolynomialDrift.from_kernel(kernel, n_states, n_coef), order,
                        D)


# --- compiled kernels ----------------------------------------------------------------------------
@numba.njit(cache=True)
def _rates_compiled(z, coef, tabs, work, out):
    closure_rates_into(z, coef, tabs, work, out)


def rates(tables: ClosureTables, z, coef) -> np.ndarray:
    """dz/dt of the closed moment equations at one state (compiled; cf. the pure-Python
    reference :func:`moment_system.closure_rates`)."""
    z = np.ascontiguousarray(z, dtype=float)
    if z.shape != (tables.size,):
        raise range_error("z", z.shape, "-", f"shape ({tables.size},)")
    out = np.empty(tables.size)
    _rates_compiled(z, np.ascontiguousarray(coef, dtype=float), tables.kernel_args(),
                    tables.work_arrays(), out)
    return out


@numba.njit(cache=True)
def _rhs_fixed(t, z, args, out):
    """Closed moment rates with constant coefficients."""
    coef, tabs, work = args
    closure_rates_into(z, coef, tabs, work, out)


@numba.njit(cache=True)
def _run_fixed(coef, cuts, z0, t_out, rtol, atol, max_steps, tabs, work):
    """Integrate with constant coefficients, restarting at ``cuts`` (increasing times)."""
    pieces = np.empty((cuts.shape[0] - 1, 2))
    for s in range(pieces.shape[0]):
        pieces[s, 0] = cuts[s]
        pieces[s, 1] = cuts[s + 1]
    piece = np.empty(2)
    return ode.dopri5_pieces(_rhs_fixed, (coef, tabs, work), piece, pieces, z0, t_out, rtol,
                             atol, max_steps)


# numba keys the disk cache on this file only: key it on every file compiled in too
jit.stamp_caches((_rates_compiled, _rhs_fixed, _run_fixed),
                 (ode, polydrift, moment_system, sys.modules[__name__]))


# --- result assembly -----------------------------------------------------------------------------
def atol_vector(tables: ClosureTables, scales: np.ndarray, atol: float) -> np.ndarray:
    """Absolute tolerance of each entry of z: ``atol * s^alpha`` (``atol * s_k`` for a mean)."""
    out = np.empty(tables.size)
    out[:tables.n] = atol * scales
    for k, mono in enumerate(tables.monomials):
        out[tables.n + k] = atol * math.prod(scales[i] for i in mono)
    return out


def _covariances(tables: ClosureTables, y_out: np.ndarray) -> np.ndarray:
    n = tables.n
    covs = np.empty((y_out.shape[0], n, n))
    for k, (i, j) in enumerate(tables.monomials[:n * (n + 1) // 2]):
        covs[:, i, j] = y_out[:, n + k]
        covs[:, j, i] = y_out[:, n + k]
    return covs


@dataclass(frozen=True)
class ClosureSetup:
    """What a closure run integrates and how: the inputs of its :class:`ClosureResult`.

    Attributes
    ----------
    tables : ClosureTables
        The closed moment equations.
    times : ndarray (n_t,)
        Output times [s].
    labels : tuple of str
        State names of the model's coordinates (of ``means`` / ``covariances``).
    method : str
        ``f"cumulant{K}"``.
    integrator : str
        ``"compiled"`` or ``"scipy"``.
    rtol, atol : float
        Tolerances (``atol`` relative to ``scales``).
    scales : ndarray (n,)
        State scales s_k [units of the closure's states].
    params : Parameters or None
        The model parameters (None for a generic system).
    moment_labels : tuple of str or None
        Names of the closure's coordinates (None: ``labels``).
    coordinates : str
        ``"original"`` or ``"quasi_static"``.
    """

    tables: ClosureTables
    times: np.ndarray
    labels: tuple
    method: str
    integrator: str
    rtol: float
    atol: float
    scales: np.ndarray
    params: object = None
    moment_labels: tuple | None = None
    coordinates: str = "original"


class IntegrationOutcome(NamedTuple):
    """How an integration ended; the compiled drivers return the first five fields in this
    order (:func:`building_sway.moments.ode.dopri5_pieces`)."""

    y_out: np.ndarray  # (n_t, tables.size) output rows, nan where not reached
    status: int = 0  # ode.STATUS_MESSAGES
    t_reached: float = math.nan  # [s]
    n_steps: int = 0  # accepted steps (compiled integrator)
    n_rhs: int = 0  # right-hand-side evaluations
    failure: str | None = None  # the message of a failed scipy integration


def assemble_result(setup: ClosureSetup, outcome: IntegrationOutcome, original=None
                    ) -> ClosureResult:
    """The checked :class:`ClosureResult` of an integration's ``outcome``.

    ``original``: optional (means, covariances) in the model's coordinates when the closure
    ran in other ones (they are then what ``means`` / ``covariances`` report, and are checked
    too).
    """
    tables, times, labels, scales = setup.tables, setup.times, setup.labels, setup.scales
    y_out, status, failure = outcome.y_out, outcome.status, outcome.failure
    n = tables.n
    moment_labels = tuple(labels if setup.moment_labels is None else setup.moment_labels)
    ok = status == 0 and failure is None
    if failure is not None:
        message = failure
    elif status != 0:
        message = (f"{setup.integrator} Dormand-Prince failed at t = {outcome.t_reached:.6g} "
                   f"s: {ode.STATUS_MESSAGES[int(status)]} (the closure blew up or is too "
                   f"stiff)")
    else:
        message = "integration successful"
    closure_covs = _covariances(tables, y_out)
    means, covs = (y_out[:, :n].copy(), closure_covs) if original is None else original
    unreal, min_h = None, math.nan
    if ok:
        why = first_covariance_failure(times, closure_covs, scales, moment_labels)
        if why is None and original is not None:  # the scales are those of the same states
            why = first_covariance_failure(times, covs, scales, labels)
        if why is not None:
            ok = False
            message = (f"closure unstable at {why}; the cumulant-neglect closure of order "
                       f"{tables.order} has no realizable solution there")
        elif tables.order >= 4:
            unreal, min_h = realizability(times, n, tables.index, y_out, scales)
            if unreal is not None:
                message += (f"; warning: the fourth-order moments belong to no distribution "
                            f"from t = {unreal:.6g} s (scaled moment-matrix eigenvalue down "
                            f"to {min_h:.3g})")
    return ClosureResult(times=times, labels=tuple(labels), means=means, covariances=covs,
                         params=setup.params, method=setup.method, route=None,
                         integrator=setup.integrator,
                         success=bool(ok), message=message, rtol=float(setup.rtol),
                         atol=float(setup.atol), B=None, n_rhs=int(outcome.n_rhs),
                         n_steps=int(outcome.n_steps), order=tables.order,
                         coordinates=setup.coordinates, moment_labels=moment_labels,
                         monomials=tables.monomials, central_moments=y_out[:, n:].copy(),
                         closure_means=y_out[:, :n].copy(),
                         scales=np.asarray(scales, dtype=float), unrealizable_time=unreal,
                         min_moment_eigenvalue=min_h)


def integrate_scipy(tables: ClosureTables, coef_fn: Callable, cuts, z0, times, rtol, atol_v,
                    scipy_method: str = "DOP853") -> IntegrationOutcome:
    """solve_ivp on the compiled rate kernel, piece by piece between ``cuts``
    (:func:`building_sway.moments.ode.solve_ivp_pieces`).

    ``coef_fn(t, piece) -> coef``. Returns the outcome (``failure`` the message of a failed
    piece, ``n_steps`` 0).
    """
    tabs, work = tables.kernel_args(), tables.work_arrays()
    out = np.full((times.size, tables.size), np.nan)

    def rhs(t, zz, piece):
        dz = np.empty(tables.size)
        _rates_compiled(np.ascontiguousarray(zz), np.ascontiguousarray(
            coef_fn(t, piece), dtype=float), tabs, work, dz)
        return dz

    n_rhs, t_reached, failure = ode.solve_ivp_pieces(
        rhs, cuts, np.asarray(z0, dtype=float).copy(), times, out, rtol=rtol, atol=atol_v,
        method=scipy_method)
    if failure is not None:
        failure += " (the closure blew up or is too stiff)"
    return IntegrationOutcome(out, t_reached=t_reached, n_rhs=n_rhs, failure=failure)


def integrate_closure(tables: ClosureTables, coef, times, *, mean0=None, cov0=None, z0=None,
                      breakpoints: Sequence[float] = (), rtol: float = DEFAULT_RTOL,
                      atol: float = DEFAULT_ATOL, scales=None, integrator: str = "compiled",
                      labels: Sequence[str] | None = None, max_steps: int = 5_000_000,
                      scipy_method: str = "DOP853") -> ClosureResult:
    """Integrate the closed moment equations of a generic polynomial SDE.

    Parameters
    ----------
    tables : ClosureTables
        From :func:`closure_tables`.
    coef : array_like (n_coef,) or callable
        Constant coefficient vector, or ``coef(t, piece) -> ndarray`` (``piece`` the index of
        the interval between ``breakpoints``; needs ``integrator="scipy"``).
    times : array_like (n_t,)
        Increasing output times [s]; the integration starts at ``times[0]``.
    mean0, cov0 : array_like (n,), (n, n)
        Gaussian initial state (third central moments 0, fourth by Isserlis); default zero.
    z0 : array_like (tables.size,), optional
        Full initial state [mean, central moments] instead of ``mean0``, ``cov0``.
    breakpoints : sequence of float
        Times where the coefficients jump; the integration restarts there.
    rtol, atol : float
        Relative tolerance; absolute tolerance relative to ``scales`` (module doc).
    scales : array_like (n,), optional
        Positive state scales s_k [units of the states] (default ones).
    integrator : {"compiled", "scipy"}
    labels : sequence of str, optional
        State names (default y0, y1, ...).
    max_steps : int
        Step limit of the compiled integrator.
    scipy_method : str
        ``solve_ivp`` method of the scipy path.

    Returns
    -------
    ClosureResult
        ``method`` is ``f"cumulant{K}"``, ``params`` None.
    """
    n = tables.n
    choice("integrator", integrator, INTEGRATORS)
    rtol, atol = positive("rtol", rtol), positive("atol", atol)
    max_steps = integer("max_steps", max_steps, lo=1)
    times = increasing_times("times", times)
    scales = np.ones(n) if scales is None else positive_array("scales", scales, (n,),
                                                              "units of the states")
    labels = tuple(labels) if labels is not None else tuple(f"y{i}" for i in range(n))
    if z0 is None:
        z0 = tables.gaussian_state(np.zeros(n) if mean0 is None else mean0,
                                   np.zeros((n, n)) if cov0 is None else cov0)
    z0 = np.ascontiguousarray(z0, dtype=float)
    if z0.shape != (tables.size,):
        raise range_error("z0", z0.shape, "-", f"shape ({tables.size},)")
    t0, t1 = float(times[0]), float(times[-1])
    cuts = np.array([t0] + sorted(float(b) for b in breakpoints if t0 < b < t1) + [t1])
    atol_v = atol_vector(tables, scales, atol)
    setup = ClosureSetup(tables, times, labels, f"cumulant{tables.order}", integrator, rtol,
                         atol, scales)
    if callable(coef):
        if integrator != "scipy":
            raise range_error("coef", coef, "-", "an array with integrator='compiled'; a "
                              "callable needs integrator='scipy'")
        coef_fn = coef
    else:
        c = np.ascontiguousarray(coef, dtype=float)
        if c.shape != (tables.drift.n_coef,):
            raise range_error("coef", c.shape, "-", f"shape ({tables.drift.n_coef},)")
        coef_fn = lambda t, piece: c  # noqa: E731
        if integrator == "compiled":
            return assemble_result(setup, IntegrationOutcome(*_run_fixed(
                c, cuts, z0, times, rtol, atol_v, max_steps, tables.kernel_args(),
                tables.work_arrays())))
    return assemble_result(setup, integrate_scipy(tables, coef_fn, cuts, z0, times, rtol,
                                                  atol_v, scipy_method))


def stationary_closure(tables: ClosureTables, coef, z_guess, *, xtol: float = 1e-13
                       ) -> np.ndarray:
    """A stationary state z (dz/dt = 0) of the closed moment equations, constant ``coef``.

    Solved by ``scipy.optimize.root`` (hybrid Powell) from ``z_guess`` (e.g.
    ``tables.gaussian_state`` of the Gaussian equivalent-linearization solution).

    Raises
    ------
    IntegrationError
        If the root finder does not converge (message with its reason).
    """
    from scipy.optimize import root

    c = np.ascontiguousarray(coef, dtype=float)
    sol = root(lambda z: rates(tables, z, c),
               np.asarray(z_guess, dtype=float), method="hybr", options={"xtol": xtol})
    if not sol.success:
        raise IntegrationError(f"stationary closure did not converge: {sol.message}")
    return sol.x
