"""The narrow-band sway filter of Eqs. (3.1)-(3.3): exact linear-Gaussian statistics and sampling.

The top-of-rope sway v0(t) is the response of a second-order filter to X(t), the response
of a first-order filter to white noise (Eq. 3.1)::

    v0'' + 2 zeta_f Omega0 v0' + Omega0^2 v0 = X,
    dX = -alpha X dt + alpha sqrt(2 pi S0) dW        (W a standard Wiener process).

With the state z = [v0, v0', X] this is the linear time-invariant SDE
``dz = A z dt + b dW`` with A = B22 of Eq. (5.1) and b = [0, 0, alpha sqrt(2 pi S0)];
its covariance obeys Eq. (5.2), dP/dt = A P + P A^T + b b^T. alpha of Eq. (3.2) makes the
stationary Var[v0] = A0^2 / 2 (Eq. 3.3). Every transition here is exact (matrix exponential
and Van Loan's method), so sampling adds no discretization error whatever the step.

Units: v0 [m], v0' [m/s], X [m/s^2], alpha and Omega0 [rad/s], S0 [m^2/s^3], times [s].
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from .params import SwayParams
from .validation import increasing_times, integer, positive, range_error

__all__ = [
    "filter_alpha",
    "spectral_level_for_alpha",
    "filter_matrices",
    "stationary_covariance",
    "stationary_covariance_lyapunov",
    "initial_state",
    "transition",
    "transition_factor",
    "covariance_ode",
    "sample_paths",
    "mean_and_covariance",
]

# Van Loan's block exponential is evaluated directly while ||A h||_1 <= this; longer steps are
# built by exact doubling (Phi_2h = Phi Phi, Q_2h = Phi Q Phi^T + Q), because the block holds
# expm(-A h), which grows like exp(alpha h) and would swamp Qd in cancellation.
_VAN_LOAN_MAX_NORM = 1.0


def _sway_values(sway: SwayParams) -> tuple[float, float, float, float]:
    """(Omega0 [rad/s], zeta_f [-], A0 [m], S0 [m^2/s^3]), each checked finite and > 0.

    ``SwayParams`` already enforces this; the check also covers look-alike objects.
    """
    w0 = positive("sway_frequency_hz", sway.omega0 / (2.0 * math.pi), "Hz")
    zeta = positive("filter_damping_ratio", sway.filter_damping_ratio, "-",
                    why="the narrow-band filter of Eq. (3.1) needs zeta_f > 0: at zeta_f = 0 "
                     "it has no stationary state and Eq. (3.2) gives no alpha")
    a0 = positive("sway_amplitude", sway.sway_amplitude, "m")
    s0 = positive("spectral_level", sway.spectral_level, "m2/s3")
    return 2.0 * math.pi * w0, zeta, a0, s0


def _alpha_or_default(sway: SwayParams, alpha) -> float:
    return filter_alpha(sway) if alpha is None else positive("alpha", alpha, "rad/s")


# --- Eq. (3.2) and its inverse ----------------------------------------------------------------
def filter_alpha(sway: SwayParams) -> float:
    """Parameter alpha [rad/s] of the first-order filter, Eq. (3.2).

    alpha = Omega0 (-zeta_f + sqrt(zeta_f^2 + r)), r = K / (pi S0 - K), K = zeta_f Omega0^3 A0^2,
    evaluated in the cancellation-free form alpha = Omega0 r / (zeta_f + sqrt(zeta_f^2 + r)).
    It makes the stationary Var[v0] = A0^2 / 2 (Eq. 3.3).

    Raises
    ------
    ParameterError
        If zeta_f <= 0, or if pi S0 <= zeta_f Omega0^3 A0^2 (no alpha exists); the message
        names spectral_level (S0), zeta_f, A0, Omega0 and the bound on S0.
    """
    w0, zeta, a0, s0 = _sway_values(sway)
    k = zeta * w0 ** 3 * a0 ** 2
    denom = math.pi * s0 - k
    if not denom > 0.0:
        bound = k / math.pi
        raise range_error(
            "spectral_level", s0, "m2/s3", f"({bound:.6g}, inf)",
            f"Eq. (3.2) needs pi S0 > zeta_f Omega0^3 A0^2, i.e. S0 > {bound:.6g} m2/s3 with "
            f"filter_damping_ratio zeta_f = {zeta:g}, sway_amplitude A0 = {a0:g} m, "
            f"Omega0 = {w0:.6g} rad/s (sway_frequency_hz = {w0 / (2 * math.pi):g} Hz); "
            f"otherwise no filter parameter alpha gives Var[v0] = A0^2/2")
    r = k / denom
    return w0 * r / (zeta + math.sqrt(zeta * zeta + r))


def spectral_level_for_alpha(sway: SwayParams, alpha: float) -> float:
    """The spectral level S0 [m^2/s^3] for which Eq. (3.2) gives ``alpha`` [rad/s].

    Inverting Eq. (3.2) (equivalently Eq. 3.3 with the closed-form Var[v0] of
    :func:`stationary_covariance`): S0 = K (alpha^2 + 2 zeta_f Omega0 alpha + Omega0^2) /
    (pi alpha (alpha + 2 zeta_f Omega0)), K = zeta_f Omega0^3 A0^2. ``sway.spectral_level`` is
    ignored; the result always satisfies pi S0 > K.
    """
    w0, zeta, a0, _ = _sway_values(sway)
    al = positive("alpha", alpha, "rad/s")
    c = 2.0 * zeta * w0
    k = zeta * w0 ** 3 * a0 ** 2
    return k * (al * al + c * al + w0 * w0) / (math.pi * al * (al + c))


# --- Eqs. (5.1)-(5.2) ------------------------------------------------------------------------
def filter_matrices(sway: SwayParams, alpha: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Drift matrix A (3x3, Eq. 5.1) and noise vector b (3,) of dz = A z dt + b dW.

    A = [[0, 1, 0], [-Omega0^2, -2 zeta_f Omega0, 1], [0, 0, -alpha]],
    b = [0, 0, alpha sqrt(2 pi S0)], z = [v0, v0', X]. ``alpha`` defaults to Eq. (3.2).
    """
    w0, zeta, _, s0 = _sway_values(sway)
    al = _alpha_or_default(sway, alpha)
    a = np.array([[0.0, 1.0, 0.0],
                  [-w0 * w0, -2.0 * zeta * w0, 1.0],
                  [0.0, 0.0, -al]])
    b = np.array([0.0, 0.0, al * math.sqrt(2.0 * math.pi * s0)])
    return a, b


def covariance_ode(P: np.ndarray, A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Right-hand side of the covariance equation (5.2): dP/dt = A P + P A^T + b b^T."""
    P = np.asarray(P, dtype=float)
    A = np.asarray(A, dtype=float)
    b = np.asarray(b, dtype=float)
    return A @ P + P @ A.T + np.outer(b, b)


def stationary_covariance(sway: SwayParams, alpha: float | None = None) -> np.ndarray:
    """Stationary covariance P of z = [v0, v0', X] in closed form (units m^2, m^2/s, ...).

    Derivation: write c = 2 zeta_f Omega0, q = b3^2 = 2 pi S0 alpha^2 and solve the entries of
    A P + P A^T + b b^T = 0 (the steady state of Eq. 5.2) one by one:

    * (1,1): 2 p12 = 0                          -> p12 = 0
    * (3,3): -2 alpha p33 + q = 0               -> p33 = pi S0 alpha
    * (2,2): 2 (-Omega0^2 p12 - c p22 + p23) = 0 -> p23 = c p22
    * (1,3): p23 - alpha p13 = 0                -> p13 = c p22 / alpha
    * (2,3): -Omega0^2 p13 - (c + alpha) p23 + p33 = 0
                                                -> p22 = alpha p33 / (c D),
      D = Omega0^2 + c alpha + alpha^2
    * (1,2): p22 - Omega0^2 p11 + p13 = 0       -> p11 = (alpha + c) p22 / (alpha Omega0^2)

    so, with D as above,

    p11 = pi S0 alpha (alpha + c) / (c Omega0^2 D),   p22 = pi S0 alpha^2 / (c D),
    p33 = pi S0 alpha,   p13 = pi S0 alpha / D,   p23 = pi S0 alpha^2 / D,   p12 = 0.

    Setting p11 = A0^2 / 2 gives the quadratic alpha^2 + c alpha - K Omega0^2 / (pi S0 - K) = 0,
    K = zeta_f Omega0^3 A0^2, whose positive root is Eq. (3.2): with the default alpha,
    P[0, 0] = A0^2 / 2 (Eq. 3.3).
    """
    w0, zeta, _, s0 = _sway_values(sway)
    al = _alpha_or_default(sway, alpha)
    c = 2.0 * zeta * w0
    d = w0 * w0 + c * al + al * al
    ps = math.pi * s0
    p11 = ps * al * (al + c) / (c * w0 * w0 * d)
    p22 = ps * al * al / (c * d)
    p33 = ps * al
    p13 = ps * al / d
    p23 = ps * al * al / d
    return np.array([[p11, 0.0, p13],
                     [0.0, p22, p23],
                     [p13, p23, p33]])


def stationary_covariance_lyapunov(sway: SwayParams, alpha: float | None = None) -> np.ndarray:
    """Stationary covariance by ``scipy.linalg.solve_continuous_lyapunov`` (A P + P A^T = -b b^T).

    A numerical cross-check of :func:`stationary_covariance`; symmetrised.
    """
    a, b = filter_matrices(sway, alpha)
    p = scipy.linalg.solve_continuous_lyapunov(a, -np.outer(b, b))
    return 0.5 * (p + p.T)


def initial_state(sway: SwayParams) -> np.ndarray:
    """Deterministic start z(0) = [0, A0 Omega0, 0] (MODEL.md section 3).

    The state of the harmonic sway A0 sin(Omega0 t) at t = 0, with X = 0; the initial
    covariance is zero. ``sway.sway_phase`` is not used.
    """
    w0, _, a0, _ = _sway_values(sway)
    return np.array([0.0, a0 * w0, 0.0])


# --- exact discrete transitions ---------------------------------------------------------------
def _van_loan(a: np.ndarray, bb: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, Qd) over h by Van Loan's block exponential, with exact doubling for long h.

    expm([[-A, b b^T], [0, A^T]] h) = [[., F12], [0, F22]]; Phi = F22^T, Qd = F22^T F12.
    """
    n_double = 0
    norm = np.linalg.norm(a, 1) * h
    if norm > _VAN_LOAN_MAX_NORM:
        n_double = int(math.ceil(math.log2(norm / _VAN_LOAN_MAX_NORM)))
    hs = h / 2.0 ** n_double
    m = np.zeros((6, 6))
    m[:3, :3] = -a
    m[:3, 3:] = bb
    m[3:, 3:] = a.T
    f = scipy.linalg.expm(m * hs)
    phi = f[3:, 3:].T
    q = phi @ f[:3, 3:]
    q = 0.5 * (q + q.T)
    for _ in range(n_double):
        q = phi @ q @ phi.T + q
        q = 0.5 * (q + q.T)
        phi = phi @ phi
    return phi, q


def transition(sway: SwayParams, h: float, alpha: float | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """Exact transition over a step h [s] > 0: z(t + h) = Phi z(t) + w, w ~ N(0, Qd).

    Phi = expm(A h); Qd = int_0^h expm(A s) b b^T expm(A^T s) ds, by Van Loan's method (one
    6x6 matrix exponential; steps with ||A h||_1 > 1 are built from that of h / 2^k by k exact
    doublings Phi <- Phi Phi, Qd <- Phi Qd Phi^T + Qd, which avoids the cancellation of the
    growing block expm(-A h)). Qd is returned symmetrised.

    Returns
    -------
    Phi : ndarray (3, 3)
    Qd : ndarray (3, 3), units of z z^T
    """
    h = positive("h", h, "s", why="a time step must be finite and > 0")
    a, b = filter_matrices(sway, alpha)
    return _van_loan(a, np.outer(b, b), h)


def _lower_factor(q: np.ndarray) -> np.ndarray:
    """Lower-triangular L with L L^T = q for a symmetric positive (semi)definite q.

    Cholesky first; if it fails (rounding makes q numerically indefinite, e.g. for tiny steps
    where Qd spans many orders of magnitude) fall back to eigh: clip the eigenvalues at 0,
    M = V diag(sqrt(w)) has M M^T = q, and the QR factorisation M^T = Q R gives L = R^T
    (then M M^T = R^T R), with the diagonal made non-negative.
    """
    try:
        return np.linalg.cholesky(q)
    except np.linalg.LinAlgError:
        w, v = np.linalg.eigh(q)
        m = v * np.sqrt(np.clip(w, 0.0, None))
        r = np.linalg.qr(m.T, mode="r")
        lower = r.T
        return lower * np.where(np.diag(lower) < 0.0, -1.0, 1.0)


def transition_factor(sway: SwayParams, h: float, alpha: float | None = None
                      ) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, Lq): the transition of :func:`transition` and a lower-triangular Lq, Lq Lq^T = Qd.

    Sample a step as z(t + h) = Phi z(t) + Lq xi, xi ~ N(0, I_3). Qd is positive definite for
    h > 0 ((A, b) is controllable); Lq is its Cholesky factor, or an eigh-based triangular
    factor when rounding defeats Cholesky (see ``_lower_factor``).
    """
    phi, q = transition(sway, h, alpha)
    return phi, _lower_factor(q)


# --- moments and sampling -------------------------------------------------------------------
def mean_and_covariance(sway: SwayParams, t, *, alpha: float | None = None,
                        z0: np.ndarray | None = None, P0: np.ndarray | None = None
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Exact mean and covariance of z = [v0, v0', X] a time t [s] >= 0 after the start.

    mean = Phi(t) z0, cov = Phi(t) P0 Phi(t)^T + Qd(t) (the exact solutions of the mean
    equation and of Eq. 5.2). ``z0`` defaults to :func:`initial_state`, ``P0`` to zero.
    ``t`` may be a scalar (returns (3,), (3, 3)) or a 1-d array (returns (n, 3), (n, 3, 3)).
    """
    a, b = filter_matrices(sway, alpha)
    bb = np.outer(b, b)
    m0 = initial_state(sway) if z0 is None else np.asarray(z0, dtype=float).reshape(3)
    p0 = np.zeros((3, 3)) if P0 is None else np.asarray(P0, dtype=float).reshape(3, 3)
    ts = np.asarray(t, dtype=float)
    means, covs = [], []
    for ti in ts.reshape(-1):
        if not (math.isfinite(ti) and ti >= 0.0):
            raise range_error("t", float(ti), "s", "[0, inf)", "time since the start")
        if ti == 0.0:
            means.append(m0.copy())
            covs.append(p0.copy())
            continue
        phi, q = _van_loan(a, bb, float(ti))
        means.append(phi @ m0)
        c = phi @ p0 @ phi.T + q
        covs.append(0.5 * (c + c.T))
    if ts.ndim == 0:
        return means[0], covs[0]
    return np.array(means), np.array(covs)


def sample_paths(sway: SwayParams, times, n_paths: int, rng: np.random.Generator, *,
                 alpha: float | None = None, z0: np.ndarray | None = None) -> np.ndarray:
    """Exact sample paths of z = [v0, v0', X] on an increasing time grid.

    Parameters
    ----------
    sway : SwayParams
    times : array_like (n_t,)
        Strictly increasing, finite times [s]; the paths start at ``times[0]`` from ``z0``.
    n_paths : int >= 1
    rng : numpy.random.Generator
        Source of the N(0, I_3) increments (one (n_paths, 3) draw per step, in time order).
    alpha : float, optional
        Filter parameter [rad/s]; default Eq. (3.2).
    z0 : array_like (3,) or (n_paths, 3), optional
        Start state; default :func:`initial_state` (deterministic).

    Returns
    -------
    ndarray (n_paths, n_t, 3)
        z(t_k) = Phi(h_k) z(t_{k-1}) + Lq(h_k) xi_k with the exact transition of each step;
        one transition is computed per distinct step value h_k = t_k - t_{k-1}.
    """
    ts = increasing_times("times", times)
    steps = np.diff(ts)
    integer("n_paths", n_paths, lo=1)
    if not isinstance(rng, np.random.Generator):
        raise range_error("rng", rng, "-", "a numpy.random.Generator")
    a, b = filter_matrices(sway, alpha)
    bb = np.outer(b, b)
    start = initial_state(sway) if z0 is None else np.asarray(z0, dtype=float)
    if start.shape not in ((3,), (int(n_paths), 3)) or not np.all(np.isfinite(start)):
        raise range_error("z0", start, "", f"finite, shape (3,) or (n_paths, 3) = "
                          f"({int(n_paths)}, 3)", f"shape {start.shape}")
    out = np.empty((int(n_paths), ts.size, 3))
    out[:, 0, :] = start
    uniq, which = np.unique(steps, return_inverse=True)
    factors = []
    for h in uniq:
        phi, q = _van_loan(a, bb, float(h))
        factors.append((phi.T, _lower_factor(q).T))
    for k, j in enumerate(which):
        phi_t, lq_t = factors[j]
        xi = rng.standard_normal((int(n_paths), 3))
        out[:, k + 1, :] = out[:, k, :] @ phi_t + xi @ lq_t
    return out
