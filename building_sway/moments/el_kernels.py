"""Compiled kernels of the equivalent linearization (Eqs. 4.3, 4.17-4.19).

The right-hand sides of the moment equations (closed form (4.18) for N = 1, exact Gaussian
cubature for any N) and the drivers that inline :func:`building_sway.moments.ode.dopri5` over the
pieces of the travel profile. Used by :mod:`building_sway.moments.linearization`, which holds the
public API; the disk caches are keyed on every file compiled in (``jit.stamp_caches``, at
import).
"""

from __future__ import annotations

import math
import sys

import numpy as np

from ..jit import jitable
from .. import jit, model, profile
from ..profile import kinematics
from . import gaussian, ode

numba = jit.require_numba()

__all__ = ["closed_form_moments_into"]


# --- state packing: z = [mu (n), upper triangle of P row by row (n (n + 1) / 2)] -----------
def _pack(mu: np.ndarray, P: np.ndarray) -> np.ndarray:
    n = mu.shape[-1]
    iu = np.triu_indices(n)
    return np.concatenate([mu, P[..., iu[0], iu[1]]], axis=-1)


def _unpack(z: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    iu = np.triu_indices(n)
    P = np.zeros(z.shape[:-1] + (n, n))
    P[..., iu[0], iu[1]] = z[..., n:]
    P[..., iu[1], iu[0]] = z[..., n:]
    return z[..., :n].copy(), P


@numba.njit(inline="always")
def _unpack_into(z, n, mu, P):
    for i in range(n):
        mu[i] = z[i]
    k = n
    for i in range(n):
        for j in range(i, n):
            P[i, j] = z[k]
            P[j, i] = z[k]
            k += 1


@numba.njit(inline="always")
def _pack_rates_into(ec, B, P, d, n, work, out):
    """out = [E[c], upper triangle of B P + P B^T + d d^T] (Eqs. 4.3, 4.19).

    ``work`` (n, n) is scratch for M = B P (zeros of the sparse B skipped), so that
    dP_ij = M_ij + M_ji + d_i d_j.
    """
    for i in range(n):
        out[i] = ec[i]
        for j in range(n):
            work[i, j] = 0.0
        for m in range(n):
            b = B[i, m]
            if b != 0.0:
                for j in range(n):
                    work[i, j] += b * P[m, j]
    k = n
    for i in range(n):
        for j in range(i, n):
            out[k] = work[i, j] + work[j, i] + d[i] * d[j]
            k += 1


# --- route (a): closed form for N = 1, Eqs. (4.5) and (4.18) ------------------------------
@jitable
def closed_form_moments_into(coef, mu, P, ec, B):
    """E[c(Y)] (Eq. 4.5) and B = E[grad c] (Eq. 4.18) for N = 1 under N(mu, P).

    Parameters
    ----------
    coef : ndarray (..., n_coefficients(1))
        Packed coefficients of :func:`model.coefficients_into` at the current (L, V, a).
    mu : ndarray (..., 7)
        Mean [q, q', u_M, u_M', v0, v0', X].
    P : ndarray (..., 7, 7)
        Covariance (only P11, P13, P15, P55 enter, 1-based).
    ec : ndarray (..., 7)
        Filled with E[c].
    B : ndarray (..., 7, 7)
        Filled with the equivalent matrix.

    Notes
    -----
    With the blocks of :func:`model.coefficient_offsets` (N = 1: C_r = D, K_r = S,
    c^2 lambda^4 / 4 = KAP, c^2 lambda^2 / L = GAM, (c^2 lambda^2 / 2) G^2 = EPS,
    (EA/M) lambda^2 / 4 = ETA, (EA/2M) G^2 = RHO, 2 zeta_f Omega0 = F1, Omega0^2 = F2)::

        E[c2] = -C_r mu_q' - K_r mu_q - GAM E[q u_M] - EPS E[v0^2 q] - KAP E[q^3]
                + (b0 - b2 F2) mu_v0 + (b1 - b2 F1) mu_v0' + b2 mu_X    (mu of v0', MODEL.md)
        E[c4] = -CM mu_uM' - KM mu_uM - ETA E[q^2] - RHO E[v0^2]

    and the non-trivial entries of B (4.18)::

        B21 = -K_r + D_r,  D_r = -GAM mu_uM - 3 KAP (P11 + mu_q^2) - EPS (P55 + mu_v0^2)
        B22 = -C_r,  B23 = -GAM mu_q,  B25 = F_r = -2 EPS (P15 + mu_v0 mu_q) + b0 - b2 F2,
        B26 = b1 - b2 F1,  B27 = b2,
        B41 = -2 ETA mu_q = -(EA lambda^2 / 2M) mu_q,  B43 = -KM,  B44 = -CM,
        B45 = -2 RHO mu_v0 = -(EA/M) G^2 mu_v0,
        B22-block of the filter (5.1).
    """
    D, S, KAP, GAM, EPS, B0, B1, B2, ETA, CM, KM, RHO, F1, F2, ALPHA = model.coefficient_offsets(1)
    c_r = coef[..., D]
    k_r = coef[..., S]
    kap = coef[..., KAP]
    gam = coef[..., GAM]
    eps = coef[..., EPS]
    b0 = coef[..., B0]
    b1 = coef[..., B1]
    b2 = coef[..., B2]
    eta = coef[..., ETA]
    cm = coef[..., CM]
    km = coef[..., KM]
    rho = coef[..., RHO]
    f1 = coef[..., F1]
    f2 = coef[..., F2]
    al = coef[..., ALPHA]
    mq = mu[..., 0]
    mqd = mu[..., 1]
    mu_m = mu[..., 2]
    mud = mu[..., 3]
    mv = mu[..., 4]
    mvd = mu[..., 5]
    mx = mu[..., 6]
    p11 = P[..., 0, 0]
    p13 = P[..., 0, 2]
    p15 = P[..., 0, 4]
    p55 = P[..., 4, 4]
    # Gaussian moments of the polynomial terms (Isserlis; odd central moments vanish)
    e_q2 = p11 + mq * mq
    e_v2 = p55 + mv * mv
    e_q3 = mq * mq * mq + 3.0 * mq * p11
    e_qu = p13 + mq * mu_m
    e_v2q = mq * e_v2 + 2.0 * mv * p15
    ec[..., 0] = mqd
    ec[..., 1] = (-c_r * mqd - k_r * mq - gam * e_qu - eps * e_v2q - kap * e_q3
                  + (b0 - b2 * f2) * mv + (b1 - b2 * f1) * mvd + b2 * mx)
    ec[..., 2] = mud
    ec[..., 3] = -cm * mud - km * mu_m - eta * e_q2 - rho * e_v2
    ec[..., 4] = mvd
    ec[..., 5] = mx - f1 * mvd - f2 * mv
    ec[..., 6] = -al * mx
    B[...] = 0.0
    B[..., 0, 1] = 1.0
    B[..., 1, 0] = -k_r - gam * mu_m - 3.0 * kap * e_q2 - eps * e_v2  # -K_r + D_r
    B[..., 1, 1] = -c_r
    B[..., 1, 2] = -gam * mq
    B[..., 1, 4] = -2.0 * eps * (p15 + mv * mq) + b0 - b2 * f2  # F_r
    B[..., 1, 5] = b1 - b2 * f1
    B[..., 1, 6] = b2
    B[..., 2, 3] = 1.0
    B[..., 3, 0] = -2.0 * eta * mq
    B[..., 3, 2] = -km
    B[..., 3, 3] = -cm
    B[..., 3, 4] = -2.0 * rho * mv
    B[..., 4, 5] = 1.0
    B[..., 5, 4] = -f2
    B[..., 5, 5] = -f1
    B[..., 5, 6] = 1.0
    B[..., 6, 6] = -al
    return ec, B


# --- route (b): cubature on the model's drift and Jacobian (compiled, one Gaussian) -------
@jitable
def _cubature_moments_into(coef, mu, P, unit_points, weights, factor, points, f_val, j_val,
                           ec, B):
    """E[c] and E[grad c] by the exact cubature rule (``unit_points``, ``weights``)."""
    n = mu.shape[0]
    gaussian.psd_factor_into(P, factor)
    gaussian.rule_points_into(mu, factor, unit_points, points)
    for i in range(n):
        ec[i] = 0.0
        for j in range(n):
            B[i, j] = 0.0
    for p in range(points.shape[0]):
        w = weights[p]
        model.drift_into(points[p], coef, f_val)
        model.jacobian_into(points[p], coef, j_val)
        for i in range(n):
            ec[i] += w * f_val[i]
            for j in range(n):
                B[i, j] += w * j_val[i, j]


# --- compiled right-hand sides and drivers -------------------------------------------------
@numba.njit(cache=True)
def _rhs_closed(t, z, args, out):
    """Route (a) moment rates at time t on the profile piece ``piece`` (a row of
    :meth:`TravelProfile.pieces`): ``out`` = dz/dt, z packed."""
    consts, d, piece, coef, mu, P, ec, B, work = args
    L, V, a = kinematics(t, piece[0], piece[2], piece[3], piece[4])
    model.coefficients_into(consts, 1, L, V, a, coef)
    _unpack_into(z, 7, mu, P)
    closed_form_moments_into(coef, mu, P, ec, B)
    _pack_rates_into(ec, B, P, d, 7, work, out)


@numba.njit(cache=True)
def _rhs_cubature(t, z, args, out):
    """Route (b) moment rates (exact cubature on the model's drift and Jacobian)."""
    (consts, d, piece, coef, mu, P, ec, B, work, unit_points, weights, factor, points, f_val,
     j_val) = args
    n = mu.shape[0]
    n_modes = (n - 5) // 2
    L, V, a = kinematics(t, piece[0], piece[2], piece[3], piece[4])
    model.coefficients_into(consts, n_modes, L, V, a, coef)
    _unpack_into(z, n, mu, P)
    _cubature_moments_into(coef, mu, P, unit_points, weights, factor, points, f_val, j_val, ec, B)
    _pack_rates_into(ec, B, P, d, n, work, out)


@jitable
def _outputs(y_out, n):
    """Means (n_t, n) and symmetric covariances (n_t, n, n) from the packed output rows."""
    n_t = y_out.shape[0]
    means = np.empty((n_t, n))
    covs = np.empty((n_t, n, n))
    for k in range(n_t):
        _unpack_into(y_out[k], n, means[k], covs[k])
    return means, covs


@numba.njit(cache=True)
def _run_closed(consts, d, pieces, z0, t_out, rtol, atol, max_steps):
    """Integrate route (a) over the pieces ``(t0, t1, L, V, a)`` (rows of ``pieces``)."""
    piece = np.empty(pieces.shape[1])
    args = (consts, d, piece, np.empty(3 + 6 + 6), np.empty(7), np.empty((7, 7)), np.empty(7),
            np.empty((7, 7)), np.empty((7, 7)))  # coef (n_coefficients(1)), mu, P, ec, B, work
    y_out, status, t, n_acc, n_rhs = ode.dopri5_pieces(_rhs_closed, args, piece, pieces, z0,
                                                       t_out, rtol, atol, max_steps)
    means, covs = _outputs(y_out, 7)
    return means, covs, status, t, n_acc, n_rhs


@numba.njit(cache=True)
def _run_cubature(consts, n_modes, d, pieces, z0, t_out, rtol, atol, max_steps, unit_points,
                  weights):
    """Integrate route (b) over the pieces ``(t0, t1, L, V, a)``."""
    n = 2 * n_modes + 5
    piece = np.empty(pieces.shape[1])
    coef = np.empty(3 * n_modes * n_modes + 6 * n_modes + 6)  # n_coefficients(n_modes)
    args = (consts, d, piece, coef, np.empty(n), np.empty((n, n)), np.empty(n), np.empty((n, n)),
            np.empty((n, n)), unit_points, weights, np.empty((n, n)),
            np.empty((unit_points.shape[0], n)), np.empty(n), np.empty((n, n)))
    y_out, status, t, n_acc, n_rhs = ode.dopri5_pieces(_rhs_cubature, args, piece, pieces, z0,
                                                       t_out, rtol, atol, max_steps)
    means, covs = _outputs(y_out, n)
    return means, covs, status, t, n_acc, n_rhs


@numba.njit(cache=True)
def _first_non_psd(covs, floor, tol):
    """Index of the first time k at which S P_k S + tol I has no Cholesky factor, else -1.

    S = diag(1 / sqrt(max(P_ii, floor))): P scaled to (nearly) a correlation matrix, with
    variances below ``floor`` (the integration's noise level) scaled as if they were ``floor``.
    """
    n_t, n = covs.shape[0], covs.shape[1]
    c = np.empty((n, n))
    s = np.empty(n)
    for k in range(n_t):
        for i in range(n):
            s[i] = 1.0 / math.sqrt(max(covs[k, i, i], floor))
        for i in range(n):
            for j in range(i + 1):
                c[i, j] = covs[k, i, j] * s[i] * s[j]
            c[i, i] += tol
        for j in range(n):
            dj = c[j, j]
            for m in range(j):
                dj -= c[j, m] * c[j, m]
            if not dj > 0.0:
                return k
            dj = math.sqrt(dj)
            c[j, j] = dj
            for i in range(j + 1, n):
                v = c[i, j]
                for m in range(j):
                    v -= c[i, m] * c[j, m]
                c[i, j] = v / dj
    return -1


# Numba keys a disk cache on the file of the cached function only; these kernels also compile
# model.py, profile.py, gaussian.py and ode.py (inlined or jitable): key them on all of them
# (jit.stamp_caches; tests/test_linearization.py checks that it applies).
jit.stamp_caches((_rhs_closed, _rhs_cubature, _run_closed, _run_cubature, _first_non_psd),
                 (model, profile, gaussian, ode, sys.modules[__name__]))
