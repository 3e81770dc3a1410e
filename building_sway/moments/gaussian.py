"""Expectations under a Gaussian N(mu, P), exact for low-degree polynomials.

Equivalent linearization (Eqs. 4.3, 4.17) needs E[c(Y)] and E[grad c(Y)] for Y ~ N(mu, P).
The drift c of the cable-car model is a cubic polynomial in Y and its Jacobian a quadratic,
so a symmetric cubature rule of polynomial degree 3 gives both *exactly*: no truncation,
only rounding. This module holds two such rules on the standard normal N(0, I_n),

``"degree3"``
    The 2n points +-sqrt(n) e_i, each of weight 1/(2n) (the spherical-radial rule of degree 3,
    Stroud 1971, formula E_n^{r^2} 3-1; the "cubature Kalman filter" rule of Arasaratnam and
    Haykin 2009). Odd moments vanish by symmetry; E[xi_i xi_j] = delta_ij. Exact for every
    polynomial of total degree <= 3.
``"degree5"``
    The 2n^2 + 1 points of Stroud's fully symmetric rule E_n^{r^2} 5-2: the centre with weight
    2/(n+2), +-sqrt(n+2) e_i with weight (4-n)/(2 (n+2)^2) and +-sqrt((n+2)/2) (e_i +- e_j),
    i < j, with weight 1/(n+2)^2. Exact to total degree 5 (so also for E[Y c(Y)] with cubic c,
    the left-hand side of the Gaussian identity Eq. 4.14). Its axis weight is negative for
    n > 4, which does not matter for exactness.

and maps them to N(mu, P) by Y = mu + S xi with any S S^T = P. The factor is taken from the
symmetric eigen-decomposition with eigenvalues clipped at zero, so singular P -- such as the
zero initial covariance of MODEL.md's deterministic start -- is handled exactly: the points
then collapse onto the support of the distribution (onto mu when P = 0). Exactness holds for
any factor, because Y = mu + S xi has exactly the law N(mu, S S^T).

The compiled moment engine uses the register_jitable kernels :func:`psd_factor_into` and
:func:`rule_points_into` on one (mu, P) at a time; the numpy functions (:func:`expect`,
:func:`expect_gradient`) broadcast over leading axes of mu and P.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from ..jit import jitable
from ..validation import integer

__all__ = [
    "RULES",
    "unit_rule",
    "psd_factor",
    "psd_factor_into",
    "rule_points_into",
    "sigma_points",
    "expect",
    "expect_gradient",
]

#: Names of the cubature rules and their polynomial degree of exactness.
RULES = {"degree3": 3, "degree5": 5}

#: Eigenvalues below ``-PSD_TOLERANCE * max|eigenvalue|`` make :func:`psd_factor` reject a
#: matrix as not positive semi-definite (smaller negative ones are rounding and clipped to 0).
PSD_TOLERANCE = 1e-10


def unit_rule(dim: int, rule: str = "degree3") -> tuple[np.ndarray, np.ndarray]:
    """Points and weights of a cubature rule for the standard normal N(0, I_dim).

    Parameters
    ----------
    dim : int
        Dimension n >= 1.
    rule : {"degree3", "degree5"}
        See the module docstring.

    Returns
    -------
    points : ndarray, shape (k, dim)
        k = 2n (``"degree3"``) or 2n^2 + 1 (``"degree5"``).
    weights : ndarray, shape (k,)
        Summing to 1.
    """
    n = integer("dim", dim, lo=1)
    if rule == "degree3":
        r = math.sqrt(n)
        eye = np.eye(n)
        return np.concatenate([r * eye, -r * eye]), np.full(2 * n, 0.5 / n)
    if rule == "degree5":
        pts = [np.zeros(n)]
        wts = [2.0 / (n + 2.0)]
        ra = math.sqrt(n + 2.0)
        wa = (4.0 - n) / (2.0 * (n + 2.0) ** 2)
        for i in range(n):
            for s in (1.0, -1.0):
                p = np.zeros(n)
                p[i] = s * ra
                pts.append(p)
                wts.append(wa)
        rb = math.sqrt((n + 2.0) / 2.0)
        wb = 1.0 / (n + 2.0) ** 2
        for i in range(n):
            for j in range(i + 1, n):
                for si in (1.0, -1.0):
                    for sj in (1.0, -1.0):
                        p = np.zeros(n)
                        p[i] = si * rb
                        p[j] = sj * rb
                        pts.append(p)
                        wts.append(wb)
        return np.array(pts), np.array(wts)
    choices = ", ".join(map(repr, RULES))
    raise ValueError(f"rule = {rule!r} is invalid; valid range: one of {choices}")


def psd_factor(cov, *, check: bool = True) -> np.ndarray:
    """A factor S with S S^T = P for a symmetric positive semi-definite P.

    ``S = V diag(sqrt(max(w, 0)))`` from ``P = V diag(w) V^T`` (numpy's ``eigh``; only the
    lower triangle of P is read). Broadcasts over leading axes.

    Parameters
    ----------
    cov : array_like, shape (..., n, n)
        Covariance P (units of Y Y^T).
    check : bool
        Raise ``ValueError`` if an eigenvalue is below ``-PSD_TOLERANCE * max|w|`` (a
        clearly indefinite P); otherwise such eigenvalues are clipped silently.

    Returns
    -------
    ndarray, shape (..., n, n)
    """
    cov = np.asarray(cov, dtype=float)
    if cov.ndim < 2 or cov.shape[-1] != cov.shape[-2]:
        raise ValueError(f"cov has shape {cov.shape}; valid: (..., n, n)")
    w, v = np.linalg.eigh(cov)
    if check:
        scale = np.max(np.abs(w), axis=-1, keepdims=True)
        bad = w < -PSD_TOLERANCE * scale
        if np.any(bad):
            raise ValueError(f"cov is not positive semi-definite: smallest eigenvalue "
                             f"{float(np.min(w)):.6g}, largest |eigenvalue| "
                             f"{float(np.max(scale)):.6g}")
    return v * np.sqrt(np.maximum(w, 0.0))[..., None, :]


@jitable
def psd_factor_into(cov, out):
    """Compiled-path twin of :func:`psd_factor` for one matrix: fill ``out`` (n, n) with
    S = V diag(sqrt(max(w, 0))), S S^T = ``cov`` (n, n); returns ``out``. No check."""
    w, v = np.linalg.eigh(cov)
    n = cov.shape[0]
    for j in range(n):
        s = math.sqrt(w[j]) if w[j] > 0.0 else 0.0
        for i in range(n):
            out[i, j] = v[i, j] * s
    return out


@jitable
def rule_points_into(mean, factor, unit_points, out):
    """Cubature points mu + S xi_k for one Gaussian: ``out[k, :] = mean + factor @ unit_points[k]``.

    ``mean`` (n,), ``factor`` (n, n), ``unit_points`` (k, n), ``out`` (k, n); returns ``out``.
    """
    k, n = unit_points.shape
    for p in range(k):
        for i in range(n):
            acc = mean[i]
            for j in range(n):
                acc += factor[i, j] * unit_points[p, j]
            out[p, i] = acc
    return out


def sigma_points(mean, cov, *, rule: str = "degree3", check: bool = True
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Cubature points of N(mean, cov) and their weights.

    Parameters
    ----------
    mean : array_like, shape (..., n)
    cov : array_like, shape (..., n, n)
        Positive semi-definite (may be singular, e.g. zero).
    rule : {"degree3", "degree5"}
    check : bool
        Passed to :func:`psd_factor`.

    Returns
    -------
    points : ndarray, shape (..., k, n)
    weights : ndarray, shape (k,)
    """
    mean = np.asarray(mean, dtype=float)
    cov = np.asarray(cov, dtype=float)
    n = mean.shape[-1]
    if cov.shape[-2:] != (n, n):
        raise ValueError(f"cov has shape {cov.shape}; valid: (..., {n}, {n}) for mean of "
                         f"shape {mean.shape}")
    xi, w = unit_rule(n, rule)
    s = psd_factor(cov, check=check)
    # points[..., k, i] = mean[..., i] + sum_j S[..., i, j] xi[k, j]
    points = mean[..., None, :] + np.einsum("...ij,kj->...ki", s, xi)
    return points, w


def _weighted_sum(values: np.ndarray, weights: np.ndarray, axis: int) -> np.ndarray:
    return np.tensordot(np.moveaxis(values, axis, -1), weights, axes=([-1], [0]))


def expect(f: Callable[..., np.ndarray], mean, cov, *args, rule: str = "degree3",
           check: bool = True) -> np.ndarray:
    """E[f(Y)] for Y ~ N(mean, cov); exact when f is a polynomial of degree <= the rule's.

    Parameters
    ----------
    f : callable
        ``f(points, *args)`` with ``points`` of shape (..., k, n), broadcasting over the
        leading axes, returning shape (..., k, *value_shape).
    mean, cov : array_like, shapes (..., n) and (..., n, n)
    *args
        Passed to ``f`` (e.g. a packed coefficient vector).
    rule : {"degree3", "degree5"}
        Degree 3 is exact for the cubic drift (3.6); use degree 5 for degree 4-5 integrands.
    check : bool
        Reject clearly indefinite ``cov`` (see :func:`psd_factor`).

    Returns
    -------
    ndarray, shape (..., *value_shape)
    """
    points, w = sigma_points(mean, cov, rule=rule, check=check)
    values = np.asarray(f(points, *args), dtype=float)
    return _weighted_sum(values, w, points.ndim - 2)


def expect_gradient(jac: Callable[..., np.ndarray], mean, cov, *args, rule: str = "degree3",
                    check: bool = True) -> np.ndarray:
    """E[grad f(Y)] for Y ~ N(mean, cov), from the analytic Jacobian ``jac`` of f.

    The equivalent matrix of Eq. (4.17), B = E[d c / d Y], when ``jac`` is the drift Jacobian.
    Exact when the Jacobian is a polynomial of degree <= the rule's (quadratic for Eq. 3.6).

    Parameters
    ----------
    jac : callable
        ``jac(points, *args)`` with ``points`` (..., k, n) returning (..., k, m, n).
    mean, cov, *args, rule, check
        As in :func:`expect`.

    Returns
    -------
    ndarray, shape (..., m, n)
    """
    return expect(jac, mean, cov, *args, rule=rule, check=check)
