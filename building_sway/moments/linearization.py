"""Equivalent linearization: the Gaussian moment equations (4.3), (4.17), (4.19).

Under the Gaussian closure, the mean mu(t) and covariance P(t) of the state Y of Eq. (3.4),
dY = c(Y, t) dt + d dW, obey

    d mu / dt = E[c(Y, t)] = E[c(mu + Y0, t)]                 (4.3, MODEL.md's correction)
    d P / dt  = B P + P B^T + d d^T,  B = E[d c / d Y]       (4.19, 4.17)

with the expectations taken under N(mu, P). Two routes compute E[c] and B:

``"closed_form"`` (route a, N = 1 only)
    The paper's expressions (4.5) and (4.18) with MODEL.md's corrections, written on the
    packed coefficients of :func:`building_sway.model.coefficients_into`. The coefficients are
    the model's; only the Gaussian expectations of the polynomial terms are this route's
    own: E[q^3] = mu_q^3 + 3 mu_q P11, E[q u_M] = mu_q mu_uM + P13,
    E[v0^2 q] = mu_q (P55 + mu_v0^2) + 2 mu_v0 P15, E[q^2] = mu_q^2 + P11,
    E[v0^2] = mu_v0^2 + P55 (indices 1-based as in the paper).
``"cubature"`` (route b, any N, any polynomial drift of degree <= 3)
    E[c] and E[grad c] by the exact cubature of :mod:`building_sway.moments.gaussian` applied to
    :func:`model.drift_into` and :func:`model.jacobian_into`.

The cable-car system is integrated over the travel profile and restarted at its breakpoints
(the coefficients jump there; each piece sees one-sided coefficients). ``integrator="compiled"``
runs the whole adaptive integration in numba (:mod:`building_sway.moments.ode`, cached on disk);
``integrator="scipy"`` is the reference path (``scipy.integrate.solve_ivp``, DOP853). The state
integrated is [mu, upper triangle of P], so P is symmetric by construction; it is checked
positive semi-definite at every output time.

Initial state (MODEL.md section 3): rope and car at rest, the filter at v0 = 0,
v0' = A0 Omega0, X = 0 (:func:`building_sway.sway.initial_state`), zero covariance.

Compiled code: the drivers of :mod:`building_sway.moments.el_kernels` are module-level
``numba.njit(cache=True)`` functions that inline
:func:`building_sway.moments.ode.dopri5_pieces` with the right-hand side as a global, so a
new process loads them from numba's disk cache instead of compiling them. Numba keys that
cache on the defining file only, although model.py, profile.py, gaussian.py and ode.py are
compiled into it; the caches are stamped with a hash of all those files at import
(:func:`building_sway.jit.stamp_caches`), so an edit to the model recompiles instead of
running stale code. Timings (warm, first call, scipy): BENCHMARKS.md
(``bench/el_bench.py``).

Generic systems (any polynomial drift, e.g. the Duffing oscillator) go through
:func:`integrate_moments` with :func:`gaussian_expected_drift` (scipy; the reference path).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from . import gaussian, ode
from .. import model, sway
from .el_kernels import (
    _first_non_psd, _pack, _run_closed, _run_cubature, _unpack,
    closed_form_moments_into,
)
from ..errors import ParameterError
from ..params import Parameters
from ..profile import TravelProfile, kinematics, piece_kinematics, piece_rows
from ..results import StatisticsResult
from ..validation import (choice, increasing_times, integer, positive, range_error,
                          resolve_times)

__all__ = [
    "ROUTES",
    "INTEGRATORS",
    "DEFAULT_RTOL",
    "DEFAULT_ATOL",
    "PSD_SAFETY",
    "MomentResult",
    "closed_form_moments_into",
    "linearized_drift",
    "covariance_rate",
    "gaussian_expected_drift",
    "integrate_moments",
    "initial_moments",
    "equivalent_linearization",
    "relative_change",
    "el_rel_accuracy",
    "linear_coefficient_hook",
]

ROUTES = ("auto", "closed_form", "cubature")
INTEGRATORS = ode.INTEGRATORS

#: Default tolerances of the moment integration (mixed error norm of :mod:`building_sway.moments.ode`
#: on [mean, upper triangle of P]). On the paper's case, tightening both 100x changes every
#: mean and variance curve by less than 1e-6 of its peak (:func:`el_rel_accuracy`, measured
#: in ``bench/el_bench.py``); the limiting curve is Var[u_M'], the fast car mode.
DEFAULT_RTOL = 1e-7
DEFAULT_ATOL = 1e-10

#: Positive semi-definiteness check of every output covariance P: S P S + PSD_SAFETY n rtol I
#: must have a Cholesky factor, S = diag(1 / sqrt(max(P_ii, atol / rtol))). Below atol / rtol
#: the mixed error norm controls values absolutely (to ~atol), above it relatively (to ~rtol),
#: so S P S is known to about rtol per entry and its eigenvalues to about n rtol: a negative
#: eigenvalue beyond PSD_SAFETY times that is not integration error but a broken closure.
PSD_SAFETY = 10.0


# --- result -------------------------------------------------------------------------------
@dataclass(frozen=True)
class MomentResult(StatisticsResult):
    """Means and covariances of moment equations on an output grid (the result protocol of
    :class:`building_sway.results.StatisticsResult`: ``index``, ``mean``, ``variance``,
    ``std`` by state label).

    Attributes
    ----------
    times : ndarray, shape (n_t,)
        Output times [s].
    labels : tuple of str
        State names (:func:`model.state_labels`): q1.., q1_dot.., uM, uM_dot, v0, v0_dot, X.
    means : ndarray, shape (n_t, n)
        E[Y](t) in SI units (m, m/s; X in m/s^2).
    covariances : ndarray, shape (n_t, n, n)
        Cov[Y](t), exactly symmetric (the upper triangle is integrated).
    params : Parameters or None
        The model parameters (None for a generic system).
    method : str
        What was computed: ``"gaussian"`` (equivalent linearization, the Gaussian closure) or
        ``"cumulant2"``, ``"cumulant3"``, ``"cumulant4"`` (cumulant neglect of that order).
    route : str or None
        How the Gaussian expectations were taken: ``"closed_form"``, ``"cubature"`` or
        ``"generic"``; None for a cumulant-neglect closure.
    integrator : str
        How it was integrated: ``"compiled"`` or ``"scipy"``.
    success : bool
        Integration finished and every covariance passed the positive semi-definiteness
        check (:data:`PSD_SAFETY`).
    message : str
    rtol, atol : float
        Tolerances used.
    B : ndarray, shape (n_t, n, n), or None
        Equivalent matrix (4.17) at the output times (``return_B=True``).
    n_rhs : int
        Right-hand-side evaluations.
    n_steps : int
        Accepted steps (compiled integrator; 0 for scipy).
    """

    times: np.ndarray
    labels: tuple[str, ...]
    means: np.ndarray
    covariances: np.ndarray
    params: Parameters | None
    method: str
    route: str | None
    integrator: str
    success: bool
    message: str
    rtol: float
    atol: float
    B: np.ndarray | None = None
    n_rhs: int = 0
    n_steps: int = 0

    @property
    def variances(self) -> np.ndarray:
        """Var[Y](t), shape (n_t, n): the diagonals of :attr:`covariances`."""
        return np.diagonal(self.covariances, axis1=1, axis2=2)

    def covariance(self, label_a: str, label_b: str) -> np.ndarray:
        """Cov[label_a, label_b](t), shape (n_t,)."""
        return self.covariances[:, self.index(label_a), self.index(label_b)]

    @functools.cached_property
    def min_eigenvalue(self) -> float:
        """Smallest eigenvalue of P(t) over the output times (mixed units of Y Y^T)."""
        return float(np.min(np.linalg.eigvalsh(self.covariances)))

    @functools.cached_property
    def min_scaled_eigenvalue(self) -> float:
        """Smallest eigenvalue over the output times of S P S, S = diag(1/sqrt(max(P_ii,
        floor))), floor = atol / rtol: the dimensionless quantity the PSD check bounds
        (>= -PSD_SAFETY * n * rtol for success)."""
        floor = self.atol / self.rtol
        s = 1.0 / np.sqrt(np.maximum(self.variances, floor))
        return float(np.min(np.linalg.eigvalsh(self.covariances * s[:, :, None]
                                               * s[:, None, :])))


# --- numpy forms ---------------------------------------------------------------------------
def linearized_drift(coef, mean, cov, *, route: str = "closed_form", rule: str = "degree3"
                     ) -> tuple[np.ndarray, np.ndarray]:
    """E[c(Y)] and B = E[grad c(Y)] of the cable-car drift under N(mean, cov).

    Parameters
    ----------
    coef : array_like (..., n_coefficients(N))
        Packed coefficients (:func:`model.coefficients`).
    mean : array_like (..., 2N+5)
    cov : array_like (..., 2N+5, 2N+5)
        Positive semi-definite (may be singular).
    route : {"closed_form", "cubature"}
        Eqs. (4.5)/(4.18) (N = 1 only) or exact cubature on the model's drift and Jacobian.
    rule : {"degree3", "degree5"}
        Cubature rule (route "cubature").

    Returns
    -------
    mean_rate : ndarray (..., 2N+5)
        E[c] (Eq. 4.3).
    B : ndarray (..., 2N+5, 2N+5)
        Eq. (4.17).
    """
    coef = np.asarray(coef, dtype=float)
    mean = np.asarray(mean, dtype=float)
    cov = np.asarray(cov, dtype=float)
    n = mean.shape[-1]
    if route == "closed_form":
        if n != 7:
            raise ParameterError(f"route = 'closed_form' needs N = 1 (7 states); got {n} states; "
                                 "use route = 'cubature'")
        lead = np.broadcast_shapes(coef.shape[:-1], mean.shape[:-1], cov.shape[:-2])
        ec = np.empty(lead + (7,))
        B = np.empty(lead + (7, 7))
        closed_form_moments_into(np.broadcast_to(coef, lead + coef.shape[-1:]),
                                 np.broadcast_to(mean, lead + (7,)),
                                 np.broadcast_to(cov, lead + (7, 7)), ec, B)
        return ec, B
    if route == "cubature":
        c = coef[..., None, :]  # broadcast over the cubature points
        ec = gaussian.expect(model.drift, mean, cov, c, rule=rule, check=False)
        B = gaussian.expect_gradient(model.jacobian, mean, cov, c, rule=rule, check=False)
        return ec, B
    raise range_error("route", route, "-", "one of 'closed_form', 'cubature'")


def covariance_rate(B, cov, d) -> np.ndarray:
    """Right-hand side of Eq. (4.19): B P + P B^T + d d^T (``d`` the diffusion column (4.9))."""
    B = np.asarray(B, dtype=float)
    cov = np.asarray(cov, dtype=float)
    d = np.asarray(d, dtype=float)
    return B @ cov + cov @ np.swapaxes(B, -1, -2) + d[..., :, None] * d[..., None, :]


def gaussian_expected_drift(drift: Callable, jacobian: Callable, *, rule: str = "degree3"
                            ) -> Callable:
    """The E[c], B pair of a generic polynomial drift, by exact cubature.

    Parameters
    ----------
    drift : callable
        ``drift(t, y)`` with ``y`` (..., n) broadcasting, returning (..., n).
    jacobian : callable
        ``jacobian(t, y)`` returning (..., n, n).
    rule : {"degree3", "degree5"}

    Returns
    -------
    callable
        ``expected_drift(t, mean, cov, piece) -> (E[c], B)`` for :func:`integrate_moments`.
    """
    def expected_drift(t, mean, cov, piece=0):
        ec = gaussian.expect(lambda y: drift(t, y), mean, cov, rule=rule, check=False)
        B = gaussian.expect_gradient(lambda y: jacobian(t, y), mean, cov, rule=rule,
                                     check=False)
        return ec, B

    return expected_drift


def _finish(times, means, covs, labels, params, route, integrator, ok, message, rtol, atol,
            n_rhs, n_steps, B=None) -> MomentResult:
    """The result, after the positive semi-definiteness check of every output covariance."""
    if ok:
        if not (np.all(np.isfinite(means)) and np.all(np.isfinite(covs))):
            ok, message = False, "non-finite means or covariances in the output"
        else:
            n = covs.shape[-1]
            k = int(_first_non_psd(covs, atol / rtol, PSD_SAFETY * n * rtol))
            if k >= 0:
                w = np.linalg.eigvalsh(covs[k])
                ok = False
                message = (f"covariance not positive semi-definite at t = {times[k]:.6g} s "
                           f"(eigenvalues of P from {w[0]:.3g} to {w[-1]:.3g}): beyond the "
                           f"integration tolerance (PSD_SAFETY = {PSD_SAFETY:g})")
    return MomentResult(times=times, labels=tuple(labels), means=means, covariances=covs,
                        params=params, method="gaussian", route=route,
                        integrator=integrator, success=bool(ok),
                        message=message, rtol=float(rtol), atol=float(atol), B=B,
                        n_rhs=int(n_rhs), n_steps=int(n_steps))


# --- generic integration (scipy reference path) --------------------------------------------
def integrate_moments(expected_drift: Callable, diffusion, mean0, cov0, times, *,
                      breakpoints: Sequence[float] = (), rtol: float = 1e-10,
                      atol: float = 1e-14, labels: Sequence[str] | None = None,
                      scipy_method: str = "DOP853", params: Parameters | None = None,
                      route: str = "generic", return_B: bool = False) -> MomentResult:
    """Integrate the moment equations (4.3), (4.19) of a generic system with scipy.

    Parameters
    ----------
    expected_drift : callable
        ``expected_drift(t, mean, cov, piece) -> (E[c], B)``; ``piece`` is the index of the
        interval between ``breakpoints`` holding the step (for one-sided coefficients). See
        :func:`gaussian_expected_drift` for a polynomial drift.
    diffusion : array_like (n,)
        Diffusion column d of dY = c dt + d dW (W a standard Wiener process).
    mean0 : array_like (n,)
    cov0 : array_like (n, n)
    times : array_like (n_t,)
        Increasing output times [s]; the integration starts at ``times[0]``.
    breakpoints : sequence of float
        Times where the drift is discontinuous; the integration restarts there.
    rtol, atol : float
        ``solve_ivp`` tolerances (on the packed [mean, upper triangle of P]).
    labels : sequence of str, optional
        State names (default y0, y1, ...).
    scipy_method : str
        ``solve_ivp`` method.
    params, route
        Recorded in the result.
    return_B : bool
        Also return B at the output times.

    Returns
    -------
    MomentResult
    """
    d = np.asarray(diffusion, dtype=float)
    mean0 = np.asarray(mean0, dtype=float)
    n = mean0.shape[0]
    cov0 = np.asarray(cov0, dtype=float).reshape(n, n)
    times = increasing_times("times", times)
    labels = tuple(labels) if labels is not None else tuple(f"y{i}" for i in range(n))
    dd = np.outer(d, d)
    iu = np.triu_indices(n)
    t0, t1 = float(times[0]), float(times[-1])
    cuts = [t0] + sorted(float(b) for b in breakpoints if t0 < b < t1) + [t1]
    z = _pack(mean0, 0.5 * (cov0 + cov0.T))
    out = np.full((times.size, z.size), np.nan)
    out[0] = z
    B_out = np.full((times.size, n, n), np.nan) if return_B else None

    def rhs(t, zz, piece):
        mu, P = _unpack(zz, n)
        ec, B = expected_drift(t, mu, P, piece)
        dP = B @ P + P @ B.T + dd
        return np.concatenate([ec, dP[iu]])

    def record_B(piece, sel):
        for i in np.flatnonzero(sel):
            mu, P = _unpack(out[i], n)
            B_out[i] = expected_drift(times[i], mu, P, piece)[1]

    n_rhs, _, failure = ode.solve_ivp_pieces(rhs, cuts, z, times, out, rtol=rtol, atol=atol,
                                             method=scipy_method,
                                             after_piece=record_B if return_B else None)
    ok, message = failure is None, failure or "integration successful"
    means, covs = _unpack(out, n)
    return _finish(times, means, covs, labels, params, route, "scipy", ok, message, rtol, atol,
                   n_rhs, 0, B_out)


# --- the cable-car system -------------------------------------------------------------------
def initial_moments(params: Parameters) -> tuple[np.ndarray, np.ndarray]:
    """(mu0, P0) of MODEL.md section 3: rope and car at rest, the filter at
    [0, A0 Omega0, 0] (:func:`sway.initial_state`), zero covariance."""
    n = model.state_size(params.rope.n_modes)
    mu0 = np.zeros(n)
    mu0[-3:] = sway.initial_state(params.sway)
    return mu0, np.zeros((n, n))


def linear_coefficient_hook(n_modes: int = 1) -> Callable[[float, np.ndarray], np.ndarray]:
    """A ``coefficient_hook`` ``hook(t, coef) -> coef`` that switches the non-linear terms off.

    Zeroes the KAP (q^3), GAM (u_M q), EPS (v0^2 q), ETA (q^2 in the car) and RHO (v0^2 in the
    car) blocks of the packed coefficient vector (any leading axes; ``t`` [s] is not used):
    the remaining drift is linear, and the moment equations must reproduce the exact linear
    (Lyapunov / Van Loan) answer.
    """
    D, S, KAP, GAM, EPS, B0, B1, B2, ETA, CM, KM, RHO, F1, F2, ALPHA = \
        model.coefficient_offsets(n_modes)
    nn = n_modes * n_modes
    mask = np.ones(model.n_coefficients(n_modes))
    mask[KAP:KAP + nn] = 0.0
    mask[GAM:GAM + n_modes] = 0.0
    mask[EPS:EPS + n_modes] = 0.0
    mask[ETA:ETA + n_modes] = 0.0
    mask[RHO] = 0.0

    def hook(t, coef: np.ndarray) -> np.ndarray:
        return coef * mask

    return hook


def equivalent_linearization(params: Parameters | None = None, *, t_end: float = 60.0,
                             dt_output: float = 0.05, times=None, route: str = "auto",
                             integrator: str = "compiled", rtol: float = DEFAULT_RTOL,
                             atol: float = DEFAULT_ATOL, rule: str = "degree3",
                             profile: TravelProfile | None = None,
                             coefficient_hook: Callable | None = None,
                             return_B: bool = False, max_steps: int = 2_000_000
                             ) -> MomentResult:
    """Mean and covariance of the cable-car state by equivalent linearization.

    Solves Eqs. (4.3) and (4.19) with B from (4.17) for the narrow-band sway of Eq. (3.1),
    from MODEL.md's initial state, over the travel profile (restarting at its breakpoints).

    Parameters
    ----------
    params : Parameters, optional
        Model parameters (default: the paper's case, MODEL.md section 4).
    t_end : float
        End time [s] (output grid 0, dt_output, ..., t_end).
    dt_output : float
        Output interval [s].
    times : array_like, optional
        Explicit increasing output times [s] starting at 0 (overrides t_end, dt_output).
    route : {"auto", "closed_form", "cubature"}
        E[c] and B from (4.5)/(4.18) (N = 1) or by exact cubature (any N); "auto" picks
        "closed_form" for N = 1.
    integrator : {"compiled", "scipy"}
        numba Dormand-Prince 5(4) (:mod:`building_sway.moments.ode`) or scipy DOP853 (reference).
    rtol, atol : float
        Tolerances of the mixed error norm on the packed state [mean, upper triangle of P]
        (``atol`` in the unit of each entry). The defaults keep every mean and variance
        curve of the paper's case within 1e-6 of its peak (:func:`el_rel_accuracy`).
    rule : {"degree3", "degree5"}
        Cubature rule (route "cubature"); both are exact here.
    profile : TravelProfile, optional
        Travel profile (default ``TravelProfile(params.profile)``); any object with its
        ``pieces(t0, t1)`` (:meth:`building_sway.profile.TravelProfile.pieces`) works.
    coefficient_hook : callable, optional
        Test seam: ``hook(t, coef) -> coef`` applied to every packed coefficient vector
        before use, ``t`` [s] the time it is at (e.g. :func:`linear_coefficient_hook`). A
        Python callable, so it needs ``integrator="scipy"``.
    return_B : bool
        Also return the equivalent matrix B(t) at the output times.
    max_steps : int
        Step limit of the compiled integrator.

    Returns
    -------
    MomentResult
        ``success=False`` (with the message) if the integration failed or a covariance lost
        positive semi-definiteness beyond the integration tolerance (:data:`PSD_SAFETY`).
    """
    params = Parameters() if params is None else params
    if not isinstance(params, Parameters):
        raise range_error("params", params, "-", "a building_sway.params.Parameters")
    choice("route", route, ROUTES)
    choice("integrator", integrator, INTEGRATORS)
    choice("rule", rule, tuple(gaussian.RULES))
    rtol = positive("rtol", rtol)
    atol = positive("atol", atol)
    max_steps = integer("max_steps", max_steps, lo=1)
    n_modes = params.rope.n_modes
    if route == "auto":
        route = "closed_form" if n_modes == 1 else "cubature"
    if route == "closed_form" and n_modes != 1:
        raise range_error("route", route, "-", "'cubature' or 'auto' for n_modes > 1",
                          f"the closed form (4.18) is for N = 1, n_modes = {n_modes}")
    if coefficient_hook is not None and integrator != "scipy":
        raise range_error("coefficient_hook", coefficient_hook, "-",
                          "None with integrator='compiled'; a hook needs integrator='scipy'")
    times = resolve_times(times, t_end, dt_output)
    profile = TravelProfile(params.profile) if profile is None else profile
    alpha = sway.filter_alpha(params.sway)
    consts = model.physical_constants(params, filter_alpha=alpha)
    d = model.diffusion(n_modes, alpha, params.sway.spectral_level)
    mu0, P0 = initial_moments(params)
    labels = model.state_labels(n_modes)
    pieces = profile.pieces(float(times[0]), float(times[-1]))
    unit_points, weights = gaussian.unit_rule(len(labels), rule)

    if integrator == "scipy":
        n_coef = model.n_coefficients(n_modes)
        fixed_route = route

        def expected_drift(t, mean, cov, piece):
            row = pieces[piece]
            L, V, a = kinematics(t, row[0], row[2], row[3], row[4])
            coef = model.coefficients_into(consts, n_modes, L, V, a, np.empty(n_coef))
            if coefficient_hook is not None:
                coef = np.asarray(coefficient_hook(t, coef), dtype=float)
            return linearized_drift(coef, mean, cov, route=fixed_route, rule=rule)

        return integrate_moments(expected_drift, d, mu0, P0, times,
                                 breakpoints=list(pieces[1:, 0]), rtol=rtol, atol=atol,
                                 labels=labels, params=params, route=route,
                                 return_B=return_B)

    z0 = _pack(mu0, P0)
    atol_v = np.full(z0.size, atol)
    if route == "closed_form":
        means, covs, status, t_reached, n_steps, n_rhs = _run_closed(
            consts, d, pieces, z0, times, rtol, atol_v, max_steps)
    else:
        means, covs, status, t_reached, n_steps, n_rhs = _run_cubature(
            consts, n_modes, d, pieces, z0, times, rtol, atol_v, max_steps, unit_points,
            weights)
    ok = status == 0
    message = ode.STATUS_MESSAGES[int(status)]
    if not ok:
        message = f"compiled Dormand-Prince failed at t = {t_reached:.6g} s: {message}"
    B = None
    if return_B and ok:
        # B(t) of Eq. (4.17) at the output times, one-sided like the integration: a time on a
        # breakpoint belongs to the piece ending there
        L, V, a = piece_kinematics(pieces, piece_rows(pieces, times), times)
        coef = model.coefficients_into(consts, n_modes, L, V, a,
                                       np.empty((times.size, model.n_coefficients(n_modes))))
        B = linearized_drift(coef, means, covs, route=route, rule=rule)[1]
    return _finish(times, means, covs, labels, params, route, "compiled", ok, message, rtol,
                   atol, n_rhs, n_steps, B)


# --- accuracy -------------------------------------------------------------------------------
def relative_change(a: MomentResult, b: MomentResult) -> float:
    """Largest change between two results of any mean or variance curve, relative to that
    curve's peak in ``b``: max over curves of max_t |a - b| / max_t |b|.

    A mean curve whose peak is below 1e-9 of the component's peak standard deviation is zero
    up to rounding (E[X], zero by symmetry: its "peak" is rounding noise) and is skipped, as
    is a variance curve that is identically zero.
    """
    if a.means.shape != b.means.shape:
        raise ValueError(f"results on different grids: {a.means.shape} vs {b.means.shape}")
    var_a, var_b = a.variances, b.variances
    peak_m = np.max(np.abs(b.means), axis=0)
    peak_v = np.max(np.abs(var_b), axis=0)
    diff_m = np.max(np.abs(a.means - b.means), axis=0)
    diff_v = np.max(np.abs(var_a - var_b), axis=0)
    keep_m = peak_m > 1e-9 * np.sqrt(peak_v)
    keep_v = peak_v > 0.0
    ratios = np.concatenate([diff_m[keep_m] / peak_m[keep_m], diff_v[keep_v] / peak_v[keep_v]])
    return float(np.max(ratios)) if ratios.size else 0.0


def el_rel_accuracy(params: Parameters | None = None, *, rtol: float = DEFAULT_RTOL,
                    atol: float = DEFAULT_ATOL, factor: float = 100.0, **kwargs) -> float:
    """el_rel_accuracy: the largest change of any mean or variance curve, relative to that
    curve's peak, when both tolerances are tightened by ``factor`` (default 100x).

    ``kwargs`` go to :func:`equivalent_linearization` (route, integrator, t_end, ...).
    """
    base = equivalent_linearization(params, rtol=rtol, atol=atol, **kwargs)
    fine = equivalent_linearization(params, rtol=rtol / factor, atol=atol / factor, **kwargs)
    if not (base.success and fine.success):
        return math.inf
    return relative_change(base, fine)
