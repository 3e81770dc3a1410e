"""The equations of the cable-car model, once: coefficients, drift, Jacobian, diffusion, outputs.

Everything else (deterministic solver, equivalent linearization, Monte Carlo, FMUs,
linear analysis) calls these functions; nothing retypes a formula.

State layout for N rope modes
-----------------------------
Mechanical state ``x`` (length ``2N + 2``), Eq. (2.8)::

    [q_1 .. q_N, q_1' .. q_N', u_M, u_M']

Full stochastic state ``y`` (length ``2N + 5``), Eq. (3.5) generalised::

    [q_1 .. q_N, q_1' .. q_N', u_M, u_M', v0, v0', X]

Sway input ``u`` of the mechanical drift: ``[v0, v0', v0'']`` (m, m/s, m/s^2).

How the functions are written
-----------------------------
The kernels (``*_into``) are plain Python with ``a[..., k]`` indexing and loops over
modes only, so they broadcast over any leading axes under numpy (one trajectory, a
Monte Carlo ensemble, quadrature points) and compile unchanged with ``numba.njit``
for the per-sample kernels of the Monte Carlo engine and the compiled integrators.
Time enters only through the packed coefficient vector ``coef`` (length
:func:`n_coefficients`), computed from (L, V, a) by :func:`coefficients_into`.

Equations (paper numbering, corrections of MODEL.md §3)
-------------------------------------------------------
Rope, r = 1..N, Eq. (2.8) with (2.9)::

    q_r'' + 2 zeta_r omega_r q_r' + sum_n C_rn q_n' + sum_n K_rn q_n
          + lambda_r^2 c^2 q_r sum_n beta_n^2 q_n^2
          + lambda_r^2 {cbar^2 - V^2 + c^2 [u_M/L + (1/2) G^2 v0^2]} q_r = Q_r
    Q_r = beta_r^(2) v0'' + beta_r^(0) v0 + beta_r^(1) v0'

Car::

    u_M'' + 2 zeta_M omega_M u_M' + omega_M^2 u_M + (EA/M) sum_n beta_n^2 q_n^2
          = -(EA/2M) G^2 v0^2

with lambda_r = r pi / L, beta_r = lambda_r / 2, c^2 = EA/m, cbar^2 = T/m,
T = (M + m L)(g - a), G = (Psi_L - 1)/L, Psi_L = Psi((Z0 - L)/Z0),
omega_r^2 = K_r = lambda_r^2 (cbar^2 - V^2 + (L/2)(a - g)) (4.18),
omega_M^2 = EA/(M L). Filter (3.1): v0'' = X - 2 zeta_f Omega0 v0' - Omega0^2 v0,
dX = -alpha X dt + alpha sqrt(2 pi S0) dW.
"""

from __future__ import annotations

import math

import numpy as np

from .params import SWAY_SHAPES, Parameters

from .jit import jitable

__all__ = [
    "SHAPE_IDS",
    "state_size",
    "mechanical_size",
    "state_labels",
    "n_coefficients",
    "coefficient_offsets",
    "physical_constants",
    "sway_shape",
    "wavenumbers",
    "shape_factor",
    "static_tension",
    "rope_stiffness",
    "rope_frequencies",
    "car_frequency",
    "coupling_matrices",
    "forcing_coefficients",
    "modal_forcing",
    "coefficients_into",
    "coefficients",
    "unpack_coefficients",
    "mechanical_drift_into",
    "mechanical_drift",
    "mechanical_jacobian_into",
    "mechanical_jacobian",
    "drift_into",
    "drift",
    "jacobian_into",
    "jacobian",
    "diffusion",
    "harmonic_sway",
    "mid_span_displacement",
    "top_tension",
]

SHAPE_IDS = {name: i for i, name in enumerate(SWAY_SHAPES)}

# indices into the vector of physical constants (see physical_constants)
_C_M, _C_EA, _C_MASS, _C_ZR, _C_ZM, _C_G, _C_Z0, _C_SHAPE, _C_F1, _C_F2, _C_ALPHA = range(11)


def state_size(n_modes: int) -> int:
    """Length 2N + 5 of the full stochastic state (3.5)."""
    return 2 * n_modes + 5


def mechanical_size(n_modes: int) -> int:
    """Length 2N + 2 of the mechanical state [q, q', u_M, u_M']."""
    return 2 * n_modes + 2


def state_labels(n_modes: int, *, stochastic: bool = True) -> list[str]:
    """Names of the state components: q1..qN, q1_dot..qN_dot, uM, uM_dot[, v0, v0_dot, X]."""
    labels = [f"q{r}" for r in range(1, n_modes + 1)]
    labels += [f"q{r}_dot" for r in range(1, n_modes + 1)]
    labels += ["uM", "uM_dot"]
    if stochastic:
        labels += ["v0", "v0_dot", "X"]
    return labels


@jitable
def n_coefficients(n_modes: int) -> int:
    """Length of the packed coefficient vector for N modes."""
    return 3 * n_modes * n_modes + 6 * n_modes + 6


@jitable
def coefficient_offsets(n):
    """Offsets of the blocks of the packed coefficient vector.

    Returns ``(D, S, KAP, GAM, EPS, B0, B1, B2, ETA, CM, KM, RHO, F1, F2, ALPHA)``:

    ========  =====  ==========================================================
    block     size   meaning
    ========  =====  ==========================================================
    D         N*N    damping matrix 2 zeta_r omega_r delta_rn + C_rn   [1/s]
    S         N*N    stiffness K_rn + delta_rn lambda_r^2 (cbar^2 - V^2) [1/s^2]
    KAP       N*N    cubic coefficient lambda_r^2 c^2 beta_n^2       [1/(m^2 s^2)]
    GAM       N      c^2 lambda_r^2 / L (u_M coupling)                 [1/(m s^2)]
    EPS       N      c^2 lambda_r^2 G^2 / 2 (v0^2 stiffening)          [1/(m^2 s^2)]
    B0,B1,B2  N      beta_r^(0) [1/s^2], beta_r^(1) [1/s], beta_r^(2) [-]
    ETA       N      (EA/M) beta_n^2 (car forcing by q_n^2)            [1/(m s^2)]
    CM        1      2 zeta_M omega_M                                  [1/s]
    KM        1      omega_M^2                                         [1/s^2]
    RHO       1      (EA/2M) G^2 (car forcing by v0^2)                 [1/(m s^2)]
    F1, F2    1      filter: 2 zeta_f Omega0 [1/s], Omega0^2 [1/s^2]
    ALPHA     1      filter: alpha [1/s]
    ========  =====  ==========================================================
    """
    nn = n * n
    d = 0
    s = nn
    kap = 2 * nn
    gam = 3 * nn
    eps = gam + n
    b0 = eps + n
    b1 = b0 + n
    b2 = b1 + n
    eta = b2 + n
    cm = eta + n
    return d, s, kap, gam, eps, b0, b1, b2, eta, cm, cm + 1, cm + 2, cm + 3, cm + 4, cm + 5


def physical_constants(params: Parameters, *, filter_alpha: float = 0.0) -> np.ndarray:
    """The constants of the model as a flat float vector (for the compiled kernels).

    ``[m, EA, M, zeta_r, zeta_M, g, Z0, shape_id, 2 zeta_f Omega0, Omega0^2, alpha]``.
    ``filter_alpha`` is alpha of Eq. (3.2) (``sway.filter_alpha``); 0 when the filter is unused.
    """
    r, b, s = params.rope, params.building, params.sway
    w0 = s.omega0
    return np.array([r.rope_mass_per_length, r.rope_axial_stiffness, r.car_mass,
                     r.rope_damping_ratio, r.car_damping_ratio, r.gravity, b.building_height,
                     float(SHAPE_IDS[b.sway_shape]), 2.0 * s.filter_damping_ratio * w0, w0 * w0,
                     float(filter_alpha)])


@jitable
def sway_shape(eta, shape_id):
    """Sway shape Psi(eta) (Eq. 2.5 with MODEL.md's fix); ``shape_id`` as in :data:`SHAPE_IDS`.

    0 ('cubic'): 3 eta^2 - 2 eta^3; 1 ('paper'): 3 eta^2 + 2 eta^3;
    2 ('cantilever'): (3 eta^2 - eta^3) / 2.
    """
    e2 = eta * eta
    if shape_id == 0:
        return 3.0 * e2 - 2.0 * e2 * eta
    if shape_id == 1:
        return 3.0 * e2 + 2.0 * e2 * eta
    return 0.5 * (3.0 * e2 - e2 * eta)


@jitable
def coefficients_into(consts, n, L, V, a, out):
    """Fill the packed coefficients (see :func:`coefficient_offsets`) at (L, V, a).

    Eqs. (2.8)-(2.9) and (4.18). ``L`` [m], ``V`` [m/s], ``a`` [m/s^2] broadcast with the
    leading axes of ``out`` (shape ``(..., n_coefficients(n))``).
    """
    D, S, KAP, GAM, EPS, B0, B1, B2, ETA, CM, KM, RHO, F1, F2, ALPHA = coefficient_offsets(n)
    m = consts[_C_M]
    ea = consts[_C_EA]
    mass = consts[_C_MASS]
    zr = consts[_C_ZR]
    zm = consts[_C_ZM]
    g = consts[_C_G]
    z0 = consts[_C_Z0]
    c2 = ea / m  # c^2, (2.9)
    cbar2 = (mass + m * L) * (g - a) / m  # cbar^2 = T/m, T = (M + mL)(g - a)
    psi_l = sway_shape((z0 - L) / z0, int(consts[_C_SHAPE]))  # (2.6)
    G = (psi_l - 1.0) / L
    for r in range(n):
        rr = r + 1.0
        lam = rr * math.pi / L  # lambda_r, (2.9)
        lam2 = lam * lam
        k_r = lam2 * (cbar2 - V * V + 0.5 * L * (a - g))  # K_r of (4.18)
        sign_r = 1.0 if (r + 1) % 2 == 0 else -1.0  # (-1)^r
        for k in range(n):
            nn = k + 1.0
            if k == r:
                # K_rr = (L/2)(a - g) lambda_r^2 plus the lambda_r^2 (cbar^2 - V^2) term of (2.8)
                out[..., S + r * n + k] = k_r
                out[..., D + r * n + k] = 2.0 * zr * np.sqrt(k_r)  # 2 zeta_r omega_r, C_rr = 0
            elif (r + k) % 2 == 1:  # (-1)^(r+n) - 1 = -2 for r + n odd, 0 otherwise
                dn = nn * nn - rr * rr
                out[..., S + r * n + k] = (-2.0 * 2.0 / L) * (
                    g * nn * rr / dn + (a - g) * 2.0 * rr * nn ** 3 / (dn * dn))
                out[..., D + r * n + k] = (-2.0 * 4.0 * V / L) * nn * rr / dn
            else:
                out[..., S + r * n + k] = 0.0 * L
                out[..., D + r * n + k] = 0.0 * L
            lam_k = nn * math.pi / L
            out[..., KAP + r * n + k] = lam2 * c2 * 0.25 * lam_k * lam_k  # lambda_r^2 c^2 beta_n^2
        out[..., GAM + r] = c2 * lam2 / L
        out[..., EPS + r] = 0.5 * c2 * lam2 * G * G
        out[..., B0 + r] = (2.0 * g / (math.pi * rr)) * (sign_r - 1.0) * G  # beta_r^(0)
        out[..., B1 + r] = (4.0 * V / (math.pi * rr)) * (sign_r - 1.0) * G  # beta_r^(1)
        out[..., B2 + r] = (2.0 / (math.pi * rr)) * (sign_r * psi_l - 1.0)  # beta_r^(2)
        out[..., ETA + r] = (ea / mass) * 0.25 * lam2  # (EA/M) beta_r^2
    wm2 = ea / (mass * L)  # omega_M^2 from Eq. (2.4)
    out[..., CM] = 2.0 * zm * np.sqrt(wm2)
    out[..., KM] = wm2
    out[..., RHO] = 0.5 * (ea / mass) * G * G
    out[..., F1] = consts[_C_F1] + 0.0 * L
    out[..., F2] = consts[_C_F2] + 0.0 * L
    out[..., ALPHA] = consts[_C_ALPHA] + 0.0 * L
    return out


def coefficients(params: Parameters, L, V, a, *, filter_alpha: float = 0.0) -> np.ndarray:
    """Packed coefficients at rope length ``L`` [m], speed ``V`` [m/s], acceleration ``a``
    [m/s^2] (arrays broadcast; result shape ``(*shape, n_coefficients(N))``)."""
    L, V, a = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (L, V, a)))
    n = params.rope.n_modes
    out = np.empty(L.shape + (n_coefficients(n),))
    return coefficients_into(physical_constants(params, filter_alpha=filter_alpha), n, L, V, a,
                             out)


def unpack_coefficients(coef, n: int) -> dict[str, np.ndarray]:
    """Named views of a packed coefficient array (matrices as ``(..., N, N)``)."""
    D, S, KAP, GAM, EPS, B0, B1, B2, ETA, CM, KM, RHO, F1, F2, ALPHA = coefficient_offsets(n)
    coef = np.asarray(coef)
    lead = coef.shape[:-1]
    mat = lambda o: coef[..., o:o + n * n].reshape(lead + (n, n))  # noqa: E731
    vec = lambda o: coef[..., o:o + n]  # noqa: E731
    return dict(damping=mat(D), stiffness=mat(S), cubic=mat(KAP), um_coupling=vec(GAM),
                sway_stiffening=vec(EPS), beta0=vec(B0), beta1=vec(B1), beta2=vec(B2),
                car_forcing=vec(ETA), car_damping=coef[..., CM], omega_m2=coef[..., KM],
                car_sway_forcing=coef[..., RHO], filter_damping=coef[..., F1],
                filter_stiffness=coef[..., F2], alpha=coef[..., ALPHA])


# --- named coefficient functions (the same formulas, through coefficients_into) ---------

def sway_shape_factor(params: Parameters, L):
    """Psi_L = Psi((Z0 - L)/Z0), Eq. (2.6)."""
    z0 = params.building.building_height
    return sway_shape((z0 - np.asarray(L, dtype=float)) / z0, SHAPE_IDS[params.building.sway_shape])


shape_factor = sway_shape_factor


def wavenumbers(L, n_modes: int) -> np.ndarray:
    """lambda_r = r pi / L [1/m], shape ``(..., N)`` (2.9)."""
    return np.arange(1, n_modes + 1) * np.pi / np.asarray(L, dtype=float)[..., None]


def static_tension(params: Parameters, L, a) -> np.ndarray:
    """Quasi-static tension T = (M + m L)(g - a) [N] at the top of the rope."""
    r = params.rope
    return (r.car_mass + r.rope_mass_per_length * np.asarray(L)) * (r.gravity - np.asarray(a))


def rope_stiffness(params: Parameters, L, V, a) -> np.ndarray:
    """K_r of Eq. (4.18) [1/s^2], shape ``(..., N)``: the diagonal of the stiffness block."""
    n = params.rope.n_modes
    s = coefficient_offsets(n)[1]
    coef = coefficients(params, L, V, a)
    return coef[..., s:s + n * n:n + 1]


def rope_frequencies(params: Parameters, L, V, a) -> np.ndarray:
    """omega_r = sqrt(K_r) [rad/s], shape ``(..., N)``."""
    return np.sqrt(rope_stiffness(params, L, V, a))


def car_frequency(params: Parameters, L) -> np.ndarray:
    """omega_M = sqrt(EA / (M L)) [rad/s] (from Eq. 2.4)."""
    km = coefficient_offsets(params.rope.n_modes)[10]
    return np.sqrt(coefficients(params, L, 0.0, 0.0)[..., km])


def coupling_matrices(params: Parameters, L, V, a) -> tuple[np.ndarray, np.ndarray]:
    """(K_rn, C_rn) of Eq. (2.9), shape ``(..., N, N)`` each: the paper's coupling matrices
    (K_rr = (L/2)(a - g) lambda_r^2, C_rr = 0)."""
    n = params.rope.n_modes
    u = unpack_coefficients(coefficients(params, L, V, a), n)
    eye = np.eye(n)
    lam2 = wavenumbers(L, n) ** 2
    r = params.rope
    cbar2 = static_tension(params, L, a) / r.rope_mass_per_length
    diag_extra = lam2 * (np.asarray(cbar2)[..., None] - np.asarray(V, dtype=float)[..., None] ** 2)
    K = u["stiffness"] - eye * diag_extra[..., None, :]
    C = u["damping"] * (1.0 - eye)
    return K, C


def forcing_coefficients(params: Parameters, L, V) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(beta_r^(0), beta_r^(1), beta_r^(2)) of Eq. (3.6), each ``(..., N)``."""
    u = unpack_coefficients(coefficients(params, L, V, 0.0), params.rope.n_modes)
    return u["beta0"], u["beta1"], u["beta2"]


def modal_forcing(params: Parameters, L, V, v0, v0_dot, v0_ddot) -> np.ndarray:
    """Q_r of Eq. (2.9) [m/s^2], shape ``(..., N)``."""
    b0, b1, b2 = forcing_coefficients(params, L, V)
    v0, v0_dot, v0_ddot = (np.asarray(v, dtype=float)[..., None] for v in (v0, v0_dot, v0_ddot))
    return b2 * v0_ddot + b0 * v0 + b1 * v0_dot


# --- drift and Jacobian kernels ---------------------------------------------------------

@jitable
def mechanical_drift_into(x, u, coef, out):
    """Drift of the mechanical state ``x`` driven by sway ``u = [v0, v0', v0'']``, Eq. (2.8).

    ``x``: ``(..., 2N+2)``; ``u``: ``(..., 3)``; ``coef``: ``(..., n_coefficients(N))``;
    ``out``: ``(..., 2N+2)``, filled and returned.
    """
    n = (x.shape[-1] - 2) // 2
    D, S, KAP, GAM, EPS, B0, B1, B2, ETA, CM, KM, RHO, F1, F2, ALPHA = coefficient_offsets(n)
    v0 = u[..., 0]
    v0d = u[..., 1]
    v0dd = u[..., 2]
    um = x[..., 2 * n]
    umd = x[..., 2 * n + 1]
    v2 = v0 * v0
    car = -coef[..., CM] * umd - coef[..., KM] * um - coef[..., RHO] * v2
    for r in range(n):
        qr = x[..., r]
        acc = (coef[..., B0 + r] * v0 + coef[..., B1 + r] * v0d + coef[..., B2 + r] * v0dd
               - (coef[..., GAM + r] * um + coef[..., EPS + r] * v2) * qr)
        for k in range(n):
            qk = x[..., k]
            acc = acc - (coef[..., D + r * n + k] * x[..., n + k] + coef[..., S + r * n + k] * qk
                         + coef[..., KAP + r * n + k] * qk * qk * qr)
        out[..., r] = x[..., n + r]
        out[..., n + r] = acc
        car = car - coef[..., ETA + r] * qr * qr
    out[..., 2 * n] = umd
    out[..., 2 * n + 1] = car
    return out


@jitable
def mechanical_jacobian_into(x, u, coef, jx, ju):
    """Analytic Jacobian of :func:`mechanical_drift_into`: ``jx = d f / d x`` (``(..., 2N+2,
    2N+2)``) and ``ju = d f / d u`` (``(..., 2N+2, 3)``), filled and returned."""
    n = (x.shape[-1] - 2) // 2
    D, S, KAP, GAM, EPS, B0, B1, B2, ETA, CM, KM, RHO, F1, F2, ALPHA = coefficient_offsets(n)
    jx[...] = 0.0
    ju[...] = 0.0
    v0 = u[..., 0]
    um = x[..., 2 * n]
    v2 = v0 * v0
    for r in range(n):
        qr = x[..., r]
        jx[..., r, n + r] = 1.0
        qsum = 0.0 * qr
        for k in range(n):
            qk = x[..., k]
            kap = coef[..., KAP + r * n + k]
            qsum = qsum + kap * qk * qk
            jx[..., n + r, k] = -coef[..., S + r * n + k] - 2.0 * kap * qk * qr
            jx[..., n + r, n + k] = -coef[..., D + r * n + k]
        jx[..., n + r, r] = jx[..., n + r, r] - qsum - coef[..., GAM + r] * um \
            - coef[..., EPS + r] * v2
        jx[..., n + r, 2 * n] = -coef[..., GAM + r] * qr
        ju[..., n + r, 0] = coef[..., B0 + r] - 2.0 * coef[..., EPS + r] * v0 * qr
        ju[..., n + r, 1] = coef[..., B1 + r]
        ju[..., n + r, 2] = coef[..., B2 + r]
        jx[..., 2 * n + 1, r] = -2.0 * coef[..., ETA + r] * qr
    jx[..., 2 * n, 2 * n + 1] = 1.0
    jx[..., 2 * n + 1, 2 * n] = -coef[..., KM]
    jx[..., 2 * n + 1, 2 * n + 1] = -coef[..., CM]
    ju[..., 2 * n + 1, 0] = -2.0 * coef[..., RHO] * v0
    return jx, ju


@jitable
def drift_into(y, coef, out):
    """Drift c(Y, t) of the full stochastic state, Eqs. (3.5)-(3.6) for N modes.

    ``y``: ``(..., 2N+5)``; ``out`` the same shape, filled and returned. The filter rows
    are the linear Eq. (3.1) (MODEL.md: c6 = X - 2 zeta_f Omega0 v0' - Omega0^2 v0,
    c7 = -alpha X).
    """
    n = (y.shape[-1] - 5) // 2
    D, S, KAP, GAM, EPS, B0, B1, B2, ETA, CM, KM, RHO, F1, F2, ALPHA = coefficient_offsets(n)
    m = 2 * n + 2
    v0 = y[..., m]
    v0d = y[..., m + 1]
    xx = y[..., m + 2]
    v0dd = xx - coef[..., F1] * v0d - coef[..., F2] * v0
    u = y[..., m - 1:m + 2].copy()  # same leading shape, 3 entries
    u[..., 0] = v0
    u[..., 1] = v0d
    u[..., 2] = v0dd
    mechanical_drift_into(y[..., :m], u, coef, out[..., :m])
    out[..., m] = v0d
    out[..., m + 1] = v0dd
    out[..., m + 2] = -coef[..., ALPHA] * xx
    return out


@jitable
def jacobian_into(y, coef, out):
    """Analytic Jacobian d c / d Y of :func:`drift_into`, ``out`` of shape ``(..., 2N+5, 2N+5)``."""
    n = (y.shape[-1] - 5) // 2
    D, S, KAP, GAM, EPS, B0, B1, B2, ETA, CM, KM, RHO, F1, F2, ALPHA = coefficient_offsets(n)
    m = 2 * n + 2
    u = y[..., m - 1:m + 2].copy()
    u[..., 0] = y[..., m]
    u[..., 1] = y[..., m + 1]
    u[..., 2] = y[..., m + 2] - coef[..., F1] * y[..., m + 1] - coef[..., F2] * y[..., m]
    ju = out[..., :m, m:m + 3].copy()
    out[...] = 0.0
    mechanical_jacobian_into(y[..., :m], u, coef, out[..., :m, :m], ju)
    # chain rule through v0'' = X - F1 v0' - F2 v0
    for i in range(m):
        out[..., i, m] = ju[..., i, 0] - coef[..., F2] * ju[..., i, 2]
        out[..., i, m + 1] = ju[..., i, 1] - coef[..., F1] * ju[..., i, 2]
        out[..., i, m + 2] = ju[..., i, 2]
    out[..., m, m + 1] = 1.0
    out[..., m + 1, m] = -coef[..., F2]
    out[..., m + 1, m + 1] = -coef[..., F1]
    out[..., m + 1, m + 2] = 1.0
    out[..., m + 2, m + 2] = -coef[..., ALPHA]
    return out


def mechanical_drift(x, u, coef) -> np.ndarray:
    """Allocating form of :func:`mechanical_drift_into` (numpy broadcasting)."""
    x, u, coef = (np.asarray(v, dtype=float) for v in (x, u, coef))
    lead = np.broadcast_shapes(x.shape[:-1], u.shape[:-1], coef.shape[:-1])
    x = np.broadcast_to(x, lead + x.shape[-1:])
    return mechanical_drift_into(x, np.broadcast_to(u, lead + (3,)), coef, np.empty(x.shape))


def mechanical_jacobian(x, u, coef) -> tuple[np.ndarray, np.ndarray]:
    """Allocating form of :func:`mechanical_jacobian_into`."""
    x, u, coef = (np.asarray(v, dtype=float) for v in (x, u, coef))
    lead = np.broadcast_shapes(x.shape[:-1], u.shape[:-1], coef.shape[:-1])
    m = x.shape[-1]
    x = np.broadcast_to(x, lead + (m,))
    return mechanical_jacobian_into(x, np.broadcast_to(u, lead + (3,)), coef,
                                    np.empty(lead + (m, m)), np.empty(lead + (m, 3)))


def drift(y, coef) -> np.ndarray:
    """Allocating form of :func:`drift_into` (numpy broadcasting over leading axes)."""
    y, coef = np.asarray(y, dtype=float), np.asarray(coef, dtype=float)
    lead = np.broadcast_shapes(y.shape[:-1], coef.shape[:-1])
    y = np.broadcast_to(y, lead + y.shape[-1:])
    return drift_into(y, coef, np.empty(y.shape))


def jacobian(y, coef) -> np.ndarray:
    """Allocating form of :func:`jacobian_into`."""
    y, coef = np.asarray(y, dtype=float), np.asarray(coef, dtype=float)
    lead = np.broadcast_shapes(y.shape[:-1], coef.shape[:-1])
    k = y.shape[-1]
    y = np.broadcast_to(y, lead + (k,))
    return jacobian_into(y, coef, np.empty(lead + (k, k)))


def diffusion(n_modes: int, filter_alpha: float, spectral_level: float) -> np.ndarray:
    """Diffusion vector d of Eq. (4.9) (a column, MODEL.md): only X is driven,
    d_X = alpha sqrt(2 pi S0) [m/s^(5/2)]."""
    d = np.zeros(state_size(n_modes))
    d[-1] = filter_alpha * math.sqrt(2.0 * math.pi * spectral_level)
    return d


@jitable
def harmonic_sway(amplitude, omega, phase, t):
    """Harmonic sway v0 = A0 sin(Omega0 t + phi) (MODEL.md section 3) and its exact
    derivatives: ``(v0 [m], v0_dot [m/s], v0_ddot [m/s^2], v0_dddot [m/s^3])``."""
    s = np.sin(omega * t + phase)
    c = np.cos(omega * t + phase)
    return (amplitude * s, amplitude * omega * c, -amplitude * omega * omega * s,
            -amplitude * omega * omega * omega * c)


# --- derived outputs ---------------------------------------------------------------------

def mid_span_displacement(params: Parameters, q, v0, L) -> np.ndarray:
    """Absolute lateral displacement v(L/2, t) [m] of the rope at mid-length, Eq. (2.7):
    sum_n sin(n pi / 2) q_n + (1 + Psi_L) v0 / 2. ``q``: ``(..., N)``."""
    n = params.rope.n_modes
    phi = np.sin(np.arange(1, n + 1) * np.pi / 2.0)
    psi_l = sway_shape_factor(params, L)
    return np.asarray(q) @ phi + 0.5 * (1.0 + psi_l) * np.asarray(v0)


def top_tension(params: Parameters, q, um, v0, L) -> np.ndarray:
    """Dynamic rope tension EA e(t) [N] (uniform along the rope, so also at the top), from
    Eq. (2.3): (EA/L) u_M + (EA/4) sum_n lambda_n^2 q_n^2 + (EA/2) G^2 v0^2. The quasi-static
    part T = (M + m L)(g - a) is :func:`static_tension`."""
    ea = params.rope.rope_axial_stiffness
    L = np.asarray(L, dtype=float)
    lam = wavenumbers(L, params.rope.n_modes)
    G = (sway_shape_factor(params, L) - 1.0) / L
    return (ea / L * np.asarray(um) + 0.25 * ea * np.sum(lam ** 2 * np.asarray(q) ** 2, axis=-1)
            + 0.5 * ea * G ** 2 * np.asarray(v0) ** 2)
