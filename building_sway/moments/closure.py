"""Non-Gaussian moment closure of the cable-car SDE (3.4)-(3.6): cumulant neglect of order K.

Why: Gaussian equivalent linearization (:mod:`building_sway.moments.linearization`, Eqs. 4.3, 4.17,
4.19) closes the moment equations at order 2. The car is driven by q^2 (Eq. 2.8, car row
-(EA/M) beta^2 q^2), and under a Gaussian closure the fluctuation q^2 - E[q^2] is uncorrelated
with every linear function of the state when E[q] is small (E[(q^2 - E q^2) y] = 2 mu_q
Cov[q, y]): the linearized system loses the car's relaxation of the rope stretching and
behaves as a spuriously hardened system.

What: the exact moment equations (M.1)-(M.2) of :mod:`building_sway.moments.moment_system` for the
mean and the central moments of orders 2..K, with all cumulants of order > K set to zero
(:mod:`building_sway.moments.cumulants`; Wu & Lin 1984, Int. J. Non-Linear Mech. 19, 349-362; Sun &
Hsu 1987, J. Appl. Mech. 54, 649-655). The drift's polynomial structure is read off
:func:`model.drift_into` itself (:mod:`building_sway.moments.polydrift`): no equation is retyped.

``method``
    ``"cumulant4"`` (default): the mean and the central moments of orders 2, 3, 4 are states
    (329 equations for N = 1). ``"cumulant3"``: orders 2, 3 (119). ``"cumulant2"``: the
    Gaussian closure (35). In the model's coordinates the Gaussian closure of this polynomial
    drift *is* Gaussian equivalent linearization (it reproduces
    :func:`linearization.equivalent_linearization`, a cross-check); in the car frame it is a
    statistical linearization of the transformed equations, as cheap as the paper's method.
``coordinates``
    ``"quasi_static"`` (default): the closure is applied in the quasi-static car frame of
    :mod:`building_sway.moments.car_frame` (u_M and u_M' measured from the car's quasi-static response
    to the rope stretching). ``"original"``: in the state (3.5) itself, where the fourth
    cumulants of (q, q') grow spuriously after the resonance of the paper's case until the
    covariance loses positive definiteness (reported with its time;
    :mod:`building_sway.moments.car_frame` explains why). Means and covariances are always reported
    in the model's coordinates (:mod:`building_sway.moments.moment_maps`).

Other linearization criteria: energy-based equivalent linearization (Zhang, Elishakoff &
Zhang 1991; Wang & Zhang 2000) is deliberately not offered. Every criterion that replaces c(Y)
by a linear function of Y in the model's coordinates inherits the defect above (the car
forcing q^2 enters only as -2 eta mu_q (q - mu_q), whatever the equivalent coefficients), and
the drift is not the gradient of a potential in these coordinates (the sway terms v0^2 q, the
gyroscopic coupling C_rn q_n', the time-varying coefficients), so the potential energy such a
criterion needs would be a modelling choice the paper does not make. The cheap alternative
criterion offered instead is Gaussian linearization in the car frame (``method="cumulant2"``):
there the cubic rope hardening cancels exactly against the car's relief of it, which an energy
criterion could only imitate with one equivalent stiffness. The errors of every method against
Monte Carlo on the paper's case are in BENCHMARKS.md (``bench/closure_vs_mc.py``).

Integration: :func:`building_sway.moments.ode.dopri5_pieces` over the pieces of the travel
profile (:meth:`building_sway.profile.TravelProfile.pieces`), like the Gaussian engine, with
the whole right-hand side in numba (coefficients at (L, V, a) of the current piece, the
extended coefficients of the car frame, then :func:`moment_system.closure_rates_into`).
``integrator="scipy"`` is the reference (``solve_ivp`` DOP853), needed for a Python
``coefficient_hook``. Tolerances: :mod:`building_sway.moments.engine`; state scales default
to the peak RMS of each state in a Gaussian equivalent-linearization run. Checks:
:mod:`building_sway.moments.closure_result`. Timings: BENCHMARKS.md
(``bench/closure_bench.py``).
"""

from __future__ import annotations

import functools
import sys
from typing import Callable

import numpy as np

from .. import jit
from . import car_frame, engine as closure_engine, moment_maps, moment_system, ode, polydrift
from . import linearization as el
from .. import model, profile as travel_profile, sway
from .engine import DEFAULT_ATOL, DEFAULT_RTOL, INTEGRATORS
from .closure_result import ClosureResult
from .linearization import MomentResult
from .moment_system import ClosureTables, build_tables, closure_rates_into
from ..params import Parameters
from ..profile import TravelProfile, kinematics, piece_kinematics, piece_rows
from ..validation import choice, integer, positive, positive_array, range_error, resolve_times

numba = jit.require_numba()

__all__ = ["METHODS", "LINEARIZE_METHODS", "COORDINATES", "INTEGRATORS", "DEFAULT_RTOL",
           "DEFAULT_ATOL", "ClosureResult", "cable_car_tables", "moment_closure",
           "linearize_moments"]

#: Closure methods and their order K.
METHODS = {"cumulant2": 2, "cumulant3": 3, "cumulant4": 4}
#: Methods of :func:`linearize_moments` (``"gaussian"``: the paper's equivalent linearization).
LINEARIZE_METHODS = ("gaussian",) + tuple(METHODS)
COORDINATES = car_frame.COORDINATES


@functools.lru_cache(maxsize=8)
def _original_drift(n_modes: int) -> polydrift.PolynomialDrift:
    return polydrift.PolynomialDrift.from_kernel(model.drift_into, model.state_size(n_modes),
                                                 model.n_coefficients(n_modes))


def cable_car_tables(params: Parameters, order: int = 4, coordinates: str = "quasi_static",
                     *, profile=None, coefficient_hook=None) -> ClosureTables:
    """Closed moment equations of the cable-car SDE for N = ``params.rope.n_modes``.

    The drift is :func:`model.drift_into` (``"original"``) or its car-frame form
    :func:`car_frame.transformed_drift_into` (``"quasi_static"``; coefficient vector extended
    by a_n, b and their rates), the latter pruned of the monomials whose coefficients cancel
    to rounding at 16 points along the travel ``profile`` (default: the params' profile;
    after ``coefficient_hook``, if given). The noise is the additive column d of Eq. (4.9),
    D = d d^T.
    """
    choice("coordinates", coordinates, COORDINATES)
    n_modes = params.rope.n_modes
    alpha = sway.filter_alpha(params.sway)
    d = model.diffusion(n_modes, alpha, params.sway.spectral_level)
    if coordinates == "original":
        return build_tables(_original_drift(n_modes), order, np.outer(d, d))
    profile = TravelProfile(params.profile) if profile is None else profile
    ends = [sg.t_end for sg in profile.segments if np.isfinite(sg.t_end)]
    t_last = max(ends) if ends else 1.0
    pieces = profile.pieces(0.0, t_last + 1.0)
    t = np.linspace(0.0, t_last + 1.0, 16)
    L, V, a = piece_kinematics(pieces, piece_rows(pieces, t), t)
    samples = car_frame.extended_coefficients(params, L, V, a, filter_alpha=alpha)
    if coefficient_hook is not None:
        nc = model.n_coefficients(n_modes)
        for t_k, c in zip(t, samples):
            c[:nc] = np.asarray(coefficient_hook(t_k, c[:nc].copy()), dtype=float)
    drift = car_frame.transformed_drift(n_modes).pruned(samples)
    return build_tables(drift, order, np.outer(d, d))


# --- compiled driver ------------------------------------------------------------------------
@numba.njit(cache=True)
def _rhs_model(t, z, args, out):
    """Closed moment rates on the profile piece ``piece`` (a row of
    :meth:`TravelProfile.pieces`): coefficients at (L, V, a)(t), then (M.1-2)."""
    consts, n_modes, extended, piece, coef, work_c, tabs, work = args
    L, V, a = kinematics(t, piece[0], piece[2], piece[3], piece[4])
    if extended:
        car_frame.extended_coefficients_into(consts, n_modes, L, V, a, coef, work_c)
    else:
        model.coefficients_into(consts, n_modes, L, V, a, coef)
    closure_rates_into(z, coef, tabs, work, out)


@numba.njit(cache=True)
def _run_model(consts, n_modes, extended, n_coef, pieces, z0, t_out, rtol, atol, max_steps,
               tabs, work):
    """Integrate over the profile pieces (rows t0, t1, L, V, a); returns (output rows,
    status, time reached, accepted steps, evaluations): an ``engine.IntegrationOutcome``."""
    piece = np.empty(pieces.shape[1])
    args = (consts, n_modes, extended, piece, np.empty(n_coef),
            np.empty(model.n_coefficients(n_modes), dtype=np.complex128), tabs, work)
    return ode.dopri5_pieces(_rhs_model, args, piece, pieces, z0, t_out, rtol, atol, max_steps)


# numba keys the disk cache on this file only: key it on every file compiled in too
jit.stamp_caches((_rhs_model, _run_model), (model, travel_profile, ode, polydrift, moment_system,
                                            car_frame, sys.modules[__name__]))


# --- helpers ----------------------------------------------------------------------------------
def _default_scales(params: Parameters, times: np.ndarray, profile) -> np.ndarray:
    """Peak RMS sqrt(max_t (P_kk + mu_k^2)) of each state in Gaussian EL (floored).

    In the car frame, u_dyn and w are the parts of u_M, u_M' not explained by the
    quasi-static response; their scale is taken as that of u_M, u_M' (a tolerance scale only).
    """
    r = el.equivalent_linearization(params, times=times, profile=profile)
    rms = np.sqrt(np.max(r.variances + r.means ** 2, axis=0))
    rms = np.where(np.isfinite(rms), rms, 1.0)
    return np.maximum(rms, 1e-6 * max(float(np.max(rms)), 1e-300))


def _to_original(tables: ClosureTables, params: Parameters, pieces, times, y_out, alpha):
    """Means and covariances of the model's state from the car-frame moments (Q.1)."""
    n_modes = params.rope.n_modes
    L, V, a = piece_kinematics(pieces, piece_rows(pieces, times), times)
    coef = car_frame.extended_coefficients(params, L, V, a, filter_alpha=alpha)
    return moment_maps.map_moments(car_frame.inverse_map(n_modes), coef, y_out[:, :tables.n],
                                   lambda mono: tables.central_moment(y_out, mono))


# --- public API ---------------------------------------------------------------------------------
def moment_closure(params: Parameters | None = None, *, method: str = "cumulant4",
                   t_end: float = 60.0, dt_output: float = 0.05, times=None,
                   coordinates: str = "quasi_static", integrator: str = "compiled",
                   rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL, scales=None,
                   profile: TravelProfile | None = None,
                   coefficient_hook: Callable | None = None,
                   max_steps: int = 5_000_000) -> ClosureResult:
    """Mean, covariance and higher central moments of the cable-car state by moment closure.

    The moment equations (M.1)-(M.2) of the SDE (3.4)-(3.6) for N modes, closed by cumulant
    neglect, from MODEL.md's initial state (:func:`linearization.initial_moments`: zero
    covariance, hence all central moments zero), over the travel profile and restarted at its
    breakpoints.

    Parameters
    ----------
    params : Parameters, optional
        Model parameters (default: the paper's case).
    method : {"cumulant4", "cumulant3", "cumulant2"}
        Closure order (module docstring).
    t_end, dt_output : float
        Output grid 0, dt_output, ..., t_end [s].
    times : array_like, optional
        Explicit increasing output times [s] starting at 0 (overrides t_end, dt_output).
    coordinates : {"quasi_static", "original"}
        Where the cumulants are neglected (module docstring).
    integrator : {"compiled", "scipy"}
        Compiled Dormand-Prince 5(4) or scipy DOP853 (reference; needed for a hook).
    rtol, atol : float
        Mixed error norm; ``atol`` relative to ``scales`` (:mod:`building_sway.moments.engine`).
    scales : array_like (2N+5,), optional
        State scales of the closure's coordinates [units of the states] (default: peak RMS
        of each state in Gaussian EL).
    profile : TravelProfile, optional
        Any object with its ``segments`` and ``pieces(t0, t1)``
        (:meth:`building_sway.profile.TravelProfile.pieces`).
    coefficient_hook : callable, optional
        Test seam ``hook(t, coef) -> coef`` on the model's packed coefficients at time ``t``
        [s] (e.g.
        :func:`linearization.linear_coefficient_hook`); needs ``integrator="scipy"``. The car
        frame keeps the unhooked a_n, b and their rates (any smooth a_n(t), b(t) give an exact
        change of variables).
    max_steps : int
        Step limit of the compiled integrator.

    Returns
    -------
    ClosureResult
        The interface of :class:`linearization.MomentResult` (means and covariances in the
        model's coordinates) plus the central moments in the closure's coordinates;
        ``success=False`` with the time in ``message`` if the integration failed or the
        closure lost positive semi-definiteness.
    """
    params = Parameters() if params is None else params
    if not isinstance(params, Parameters):
        raise range_error("params", params, "-", "a building_sway.params.Parameters")
    choice("method", method, METHODS)
    choice("integrator", integrator, INTEGRATORS)
    if coefficient_hook is not None and integrator != "scipy":
        raise range_error("coefficient_hook", coefficient_hook, "-",
                          "None with integrator='compiled'; a hook needs integrator='scipy'")
    rtol = positive("rtol", rtol)
    atol = positive("atol", atol)
    max_steps = integer("max_steps", max_steps, lo=1)
    times = resolve_times(times, t_end, dt_output)
    profile = TravelProfile(params.profile) if profile is None else profile
    n_modes = params.rope.n_modes
    tables = cable_car_tables(params, METHODS[method], coordinates, profile=profile,
                              coefficient_hook=coefficient_hook)
    extended = coordinates == "quasi_static"
    scales = (_default_scales(params, times, profile) if scales is None
              else positive_array("scales", scales, (tables.n,), "units of the states"))
    alpha = sway.filter_alpha(params.sway)
    consts = model.physical_constants(params, filter_alpha=alpha)
    pieces = profile.pieces(float(times[0]), float(times[-1]))
    mu0, P0 = el.initial_moments(params)  # zero covariance: the car frame coincides at t = 0
    z0 = tables.gaussian_state(mu0, P0)
    atol_v = closure_engine.atol_vector(tables, scales, atol)
    labels = model.state_labels(n_modes)
    moment_labels = car_frame.state_labels(n_modes) if extended else labels
    n_coef = tables.drift.n_coef
    if integrator == "scipy":
        work_c = np.empty(model.n_coefficients(n_modes), dtype=complex)

        def coef_fn(t, piece):
            row = pieces[piece]
            L, V, a = kinematics(t, row[0], row[2], row[3], row[4])
            c = np.empty(n_coef)
            if extended:
                car_frame.extended_coefficients_into(consts, n_modes, L, V, a, c, work_c)
            else:
                model.coefficients_into(consts, n_modes, L, V, a, c)
            if coefficient_hook is not None:
                nc = model.n_coefficients(n_modes)
                c[:nc] = np.asarray(coefficient_hook(t, c[:nc].copy()), dtype=float)
            return c

        cuts = np.append(pieces[:, 0], pieces[-1, 1])
        outcome = closure_engine.integrate_scipy(tables, coef_fn, cuts, z0, times, rtol, atol_v)
    else:
        outcome = closure_engine.IntegrationOutcome(*_run_model(
            consts, n_modes, extended, n_coef, pieces, z0, times, rtol, atol_v, max_steps,
            tables.kernel_args(), tables.work_arrays()))
    original = None
    if extended and outcome.failure is None and outcome.status == 0:
        original = _to_original(tables, params, pieces, times, outcome.y_out, alpha)
    setup = closure_engine.ClosureSetup(tables, times, tuple(labels), method, integrator, rtol,
                                        atol, scales, params=params,
                                        moment_labels=tuple(moment_labels),
                                        coordinates=coordinates)
    return closure_engine.assemble_result(setup, outcome, original)


def linearize_moments(params: Parameters | None = None, method: str = "gaussian", **kwargs
                      ) -> MomentResult:
    """Moments of the cable-car state by ``method``: one entry point for the CLI.

    Parameters
    ----------
    params : Parameters, optional
    method : {"gaussian", "cumulant4", "cumulant3", "cumulant2"}
        ``"gaussian"``: the paper's equivalent linearization
        (:func:`linearization.equivalent_linearization`); otherwise :func:`moment_closure`.
    **kwargs
        Passed on (``t_end``, ``dt_output``, ``times``, ``rtol``, ``atol``, ``profile``,
        ``coefficient_hook``, ``integrator``, ``max_steps`` for both). ``route`` is the
        Gaussian engine's; a closure accepts only None or "auto" (ignored). The other
        keywords are method-specific (``coordinates``, ``scales`` for the closures; ``rule``,
        ``return_B`` for "gaussian").

    Returns
    -------
    MomentResult
        (:class:`ClosureResult` for the closures) with ``times``, ``labels``, ``means``,
        ``covariances``, ``mean(s)``, ``variance(s)``, ``success``, ``message``: the CLI
        writes time, then mean_<s> and var_<s> for each state s, whatever the method.
    """
    choice("method", method, LINEARIZE_METHODS)
    if method == "gaussian":
        return el.equivalent_linearization(params, **kwargs)
    kw = dict(kwargs)
    route = kw.pop("route", None)
    if route not in (None, "auto"):
        raise range_error("route", route, "-", "None or 'auto' for a closure method",
                          f"route selects the Gaussian engine's expectations; method = "
                          f"{method!r}")
    return moment_closure(params, method=method, **kw)
