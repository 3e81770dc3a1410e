"""Quasi-static car coordinates: the state in which the cumulant-neglect closure is applied.

Why. The car row of Eq. (2.8), u_M'' + 2 zeta_M omega_M u_M' + omega_M^2 u_M = -eta_n q_n^2
- rho v0^2 (eta_n = (EA/M) beta_n^2, rho = (EA/2M) G^2; blocks ETA, KM, RHO of
:func:`model.coefficient_offsets`), has a fast car mode (omega_M = 12..63 rad/s against
omega_1 = 1..25 rad/s): the car follows the rope stretching almost quasi-statically,
u_M ~ -sum_n a_n q_n^2 with a_n = eta_n / omega_M^2. Then u_M and u_M' are essentially
quadratic functions of the nearly Gaussian (q, q'): their joint cumulants with q of order 5
and 6 are large (a chi-square-like variable), and neglecting them (closure of order 4 in the
original state) breaks down after the resonance of the paper's case: the fourth cumulants of
(q, q') acquire a spurious growth rate (up to about 0.3 1/s at t = 50 s) and the covariance
loses positive definiteness at t = 54.5 s (``tests/test_closure.py`` documents it).

What. The closure is applied to the state with the quasi-static part removed,

    Ytil = [q_1..q_N, q_1'..q_N', u_dyn, w, v0, v0', X],
    u_dyn = u_M + sum_n a_n(t) q_n^2 + b(t) v0^2,
    w     = u_M' + 2 sum_n a_n(t) q_n q_n' + 2 b(t) v0 v0',                              (Q.1)

a_n = eta_n / omega_M^2, b = rho / omega_M^2: an exact, invertible polynomial change of
variables (u_M = u_dyn - sum a_n q_n^2 - b v0^2, u_M' = w - 2 sum a_n q_n q_n' - 2 b v0 v0').
It does not involve X, the only state driven by noise, so Ito's formula adds no correction
terms and the noise stays additive. The new drift, from the model's own drift c by the
chain rule,

    u_dyn' = w + sum_n a_n' q_n^2 + b' v0^2,
    w'     = c_uM'(Y) + 2 sum_n [a_n' q_n q_n' + a_n (q_n'^2 + q_n c_qn'(Y))]
             + 2 [b' v0 v0' + b (v0'^2 + v0 c_v0'(Y))],                                  (Q.2)

is a polynomial in Ytil in which the rope's cubic hardening cancels against the car's relief
of it: lambda_r^2 c^2 beta_n^2 q_n^2 q_r (block KAP) and the sway stiffening
(c^2 lambda_r^2 G^2 / 2) v0^2 q_r (block EPS) against (c^2 lambda_r^2 / L) u_M q_r (block GAM)
with u_M = -a_n q_n^2 - b v0^2, since GAM_r a_n = KAP_rn and GAM_r b = EPS_r. The cancellation
is numerical (the coefficients are the model's, nothing is retyped here); the monomials whose
coefficients cancel to rounding along the run are dropped
(:meth:`PolynomialDrift.pruned`), which leaves a drift of degree 3: the rope feels the car
only through GAM_r u_dyn q_r.

a_n(t), b(t) are read from the packed coefficients at (L, V, a)(t); their time derivatives
(d/dt) f(L(t), V(t)) are the exact directional complex-step derivatives
Im f(L + i h V, V + i h a) / h (Squire & Trapp 1998, SIAM Rev. 40, 110-112: no cancellation,
exact to rounding for any tiny h) of :func:`model.coefficients_into`, which is plain Python
and analytic in (L, V). The extended coefficient vector is [coef, a_1..a_N, b, a_1'..a_N', b'].
"""

from __future__ import annotations

import functools

import numpy as np

from .. import model
from .polydrift import PolynomialDrift

from ..jit import jitable

__all__ = ["COORDINATES", "n_extended", "state_labels", "extended_coefficients_into",
           "extended_coefficients", "transformed_drift_into", "inverse_map_into",
           "transformed_drift", "inverse_map"]

#: Coordinates of the closure: the model's state (3.5) or the quasi-static car frame (Q.1).
COORDINATES = ("quasi_static", "original")

_H = 1e-20  # complex step [s]; any tiny value is exact to rounding


def n_extended(n_modes: int) -> int:
    """Length of the extended coefficient vector [coef, a_1..a_N, b, a_1'..a_N', b']."""
    return model.n_coefficients(n_modes) + 2 * n_modes + 2


def state_labels(n_modes: int) -> list[str]:
    """Labels of Ytil (Q.1): q1.., q1_dot.., uM_dyn, uM_dyn_dot (= w), v0, v0_dot, X."""
    labels = model.state_labels(n_modes)
    m = 2 * n_modes
    labels[m] = "uM_dyn"
    labels[m + 1] = "uM_dyn_dot"
    return labels


@jitable
def extended_coefficients_into(consts, n, L, V, a, out, work_c):
    """[coef, a_1..a_N, b, a_1'..a_N', b'] at (L [m], V [m/s], a [m/s^2]) of a profile piece.

    ``out`` (..., n_extended(N)) is filled; ``work_c`` is complex scratch (...,
    n_coefficients(N)). a_n = ETA_n / KM [1/m], b = RHO / KM [1/m]; their time derivatives
    [1/(m s)] by the complex step. Broadcasts under numpy like :func:`model.coefficients_into`.
    """
    nc = out.shape[-1] - 2 * n - 2
    D, S, KAP, GAM, EPS, B0, B1, B2, ETA, CM, KM, RHO, F1, F2, ALPHA = \
        model.coefficient_offsets(n)
    model.coefficients_into(consts, n, L, V, a, out[..., :nc])
    model.coefficients_into(consts, n, L + 1j * _H * V, V + 1j * _H * a, a, work_c)
    for r in range(n):
        out[..., nc + r] = out[..., ETA + r] / out[..., KM]
        out[..., nc + n + 1 + r] = (work_c[..., ETA + r] / work_c[..., KM]).imag / _H
    out[..., nc + n] = out[..., RHO] / out[..., KM]
    out[..., nc + 2 * n + 1] = (work_c[..., RHO] / work_c[..., KM]).imag / _H


def extended_coefficients(params, L, V, a, *, filter_alpha: float) -> np.ndarray:
    """Numpy form of :func:`extended_coefficients_into` (arrays of (L, V, a) broadcast)."""
    L, V, a = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (L, V, a)))
    n = params.rope.n_modes
    consts = model.physical_constants(params, filter_alpha=filter_alpha)
    out = np.empty(L.shape + (n_extended(n),))
    work = np.empty(L.shape + (model.n_coefficients(n),), dtype=complex)
    extended_coefficients_into(consts, n, L, V, a, out, work)
    return out


def inverse_map_into(yt, coef_ext, out):
    """Y from Ytil (Q.1): u_M = u_dyn - sum a_n q_n^2 - b v0^2,
    u_M' = w - 2 sum a_n q_n q_n' - 2 b v0 v0'.

    Plain Python (``+ - *``), so :class:`PolynomialDrift` can read it symbolically.
    """
    n = (yt.shape[-1] - 5) // 2
    nc = coef_ext.shape[-1] - 2 * n - 2
    m = 2 * n + 2
    for k in range(yt.shape[-1]):
        out[..., k] = yt[..., k]
    b = coef_ext[..., nc + n]
    u = out[..., 2 * n] - b * yt[..., m] * yt[..., m]
    ud = out[..., 2 * n + 1] - 2.0 * b * yt[..., m] * yt[..., m + 1]
    for r in range(n):
        a = coef_ext[..., nc + r]
        q = yt[..., r]
        u = u - a * q * q
        ud = ud - 2.0 * a * q * yt[..., n + r]
    out[..., 2 * n] = u
    out[..., 2 * n + 1] = ud
    return out


def transformed_drift_into(yt, coef_ext, out):
    """Drift of Ytil, Eq. (Q.2), through :func:`model.drift_into` (plain Python, ``+ - *``)."""
    n = (yt.shape[-1] - 5) // 2
    nc = coef_ext.shape[-1] - 2 * n - 2
    m = 2 * n + 2
    y = inverse_map_into(yt, coef_ext, yt.copy())
    model.drift_into(y, coef_ext[..., :nc], out)
    b = coef_ext[..., nc + n]
    b_dot = coef_ext[..., nc + 2 * n + 1]
    v0 = yt[..., m]
    v0d = yt[..., m + 1]
    u_rate = yt[..., 2 * n + 1] + b_dot * v0 * v0
    w_rate = out[..., 2 * n + 1] + 2.0 * (b_dot * v0 * v0d
                                         + b * (v0d * v0d + v0 * out[..., m + 1]))
    for r in range(n):
        a = coef_ext[..., nc + r]
        a_dot = coef_ext[..., nc + n + 1 + r]
        q = yt[..., r]
        qd = yt[..., n + r]
        u_rate = u_rate + a_dot * q * q
        w_rate = w_rate + 2.0 * (a_dot * q * qd + a * (qd * qd + q * out[..., n + r]))
    out[..., 2 * n] = u_rate
    out[..., 2 * n + 1] = w_rate
    return out


@functools.lru_cache(maxsize=8)
def transformed_drift(n_modes: int) -> PolynomialDrift:
    """The polynomial structure of (Q.2) for N modes (extracted symbolically)."""
    return PolynomialDrift.from_kernel(transformed_drift_into, model.state_size(n_modes),
                                       n_extended(n_modes))


@functools.lru_cache(maxsize=8)
def inverse_map(n_modes: int) -> PolynomialDrift:
    """The polynomial structure of the inverse map Y(Ytil) of (Q.1)."""
    return PolynomialDrift.from_kernel(inverse_map_into, model.state_size(n_modes),
                                       n_extended(n_modes))
