"""The model core against the paper's equations, exact limits and finite differences."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from building_sway import model
from building_sway.params import Parameters
from building_sway.profile import TravelProfile

P = Parameters()


def drift_36(p: Parameters, y, L, V, a, alpha):
    """Eq. (3.6), transcribed term by term from the paper (N = 1, MODEL.md's Psi fix)."""
    m, ea, M = p.rope.rope_mass_per_length, p.rope.rope_axial_stiffness, p.rope.car_mass
    g, z0 = p.rope.gravity, p.building.building_height
    zr, zm = p.rope.rope_damping_ratio, p.rope.car_damping_ratio
    zf, w0 = p.sway.filter_damping_ratio, p.sway.omega0
    q, qd, um, umd, v0, v0d, X = y
    r = 1
    lam = r * math.pi / L
    c2 = ea / m
    T = (M + m * L) * (g - a)
    cbar2 = T / m
    eta = (z0 - L) / z0
    psi = 3 * eta ** 2 - 2 * eta ** 3
    Kr = lam ** 2 * (cbar2 - V ** 2 + L / 2 * (a - g))  # (4.18)
    Cr = 2 * zr * math.sqrt(Kr)
    wm = math.sqrt(ea / (M * L))
    G = (psi - 1) / L
    b0 = 2 * g / (math.pi * r) * ((-1) ** r - 1) * G
    b1 = 4 * V / (math.pi * r) * ((-1) ** r - 1) * G
    b2 = 2 / (math.pi * r) * ((-1) ** r * psi - 1)
    c_2 = (-Cr * qd - Kr * q
           - c2 * lam ** 2 * (um / L + 0.5 * G ** 2 * v0 ** 2 + lam ** 2 / 4 * q ** 2) * q
           + (b0 - b2 * w0 ** 2) * v0 + (b1 - 2 * b2 * zf * w0) * v0d + b2 * X)
    c_4 = (-2 * zm * wm * umd - wm ** 2 * um - ea / M * lam ** 2 / 4 * q ** 2
           - ea / (2 * M) * G ** 2 * v0 ** 2)
    return np.array([qd, c_2, umd, c_4, v0d, X - 2 * zf * w0 * v0d - w0 ** 2 * v0, -alpha * X])


@pytest.mark.parametrize("L,V,a", [(7.5, 0.0, 1.0), (50.0, 3.5, 0.0), (132.9, 3.5, 0.0),
                                   (205.0, 1.2, -1.0)])
def test_single_mode_drift_is_eq_3_6_term_by_term(L, V, a):
    rng = np.random.default_rng(1)
    alpha = 0.37
    coef = model.coefficients(P, L, V, a, filter_alpha=alpha)
    for _ in range(5):
        y = rng.normal(size=7) * np.array([1.0, 5.0, 0.05, 1.0, 0.3, 0.5, 0.2])
        assert_allclose(model.drift(y, coef), drift_36(P, y, L, V, a, alpha), rtol=1e-12,
                        atol=1e-12)


def test_single_mode_drift_each_term_separately():
    """Switch on one state component at a time: each term of (3.6) on its own."""
    L, V, a, alpha = 80.0, 3.5, 0.0, 0.2
    coef = model.coefficients(P, L, V, a, filter_alpha=alpha)
    for k in range(7):
        y = np.zeros(7)
        y[k] = 0.3
        assert_allclose(model.drift(y, coef), drift_36(P, y, L, V, a, alpha), rtol=1e-13,
                        atol=1e-14, err_msg=f"state component {k}")


@pytest.mark.parametrize("n", [1, 2, 3])
def test_jacobian_matches_finite_differences(n):
    p = P.replace(n_modes=n)
    rng = np.random.default_rng(10 + n)
    size = model.state_size(n)
    for L, V, a in [(20.0, 3.5, 0.0), (120.0, 2.0, 1.0), (190.0, 3.5, -1.0)]:
        coef = model.coefficients(p, L, V, a, filter_alpha=0.3)
        y = rng.normal(size=size) * 0.5
        J = model.jacobian(y, coef)
        h = 1e-6
        fd = np.empty((size, size))
        for j in range(size):
            e = np.zeros(size)
            e[j] = h
            fd[:, j] = (model.drift(y + e, coef) - model.drift(y - e, coef)) / (2 * h)
        assert_allclose(J, fd, rtol=1e-6, atol=1e-6 * np.abs(J).max())


@pytest.mark.parametrize("n", [2, 3, 4])
def test_mechanical_jacobian_matches_finite_differences_in_state_and_input(n):
    p = P.replace(n_modes=n)
    rng = np.random.default_rng(n)
    coef = model.coefficients(p, 60.0, 3.5, 0.0)
    x = rng.normal(size=2 * n + 2)
    u = rng.normal(size=3)
    jx, ju = model.mechanical_jacobian(x, u, coef)
    h = 1e-6
    for j in range(x.size):
        e = np.zeros(x.size)
        e[j] = h
        fd = (model.mechanical_drift(x + e, u, coef) - model.mechanical_drift(x - e, u, coef)) / (2 * h)
        assert_allclose(jx[:, j], fd, rtol=1e-6, atol=1e-6 * np.abs(jx).max())
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        fd = (model.mechanical_drift(x, u + e, coef) - model.mechanical_drift(x, u - e, coef)) / (2 * h)
        assert_allclose(ju[:, j], fd, rtol=1e-6, atol=1e-6 * np.abs(ju).max())


def test_drift_broadcasts_over_leading_axes():
    p = P.replace(n_modes=2)
    prof = TravelProfile(p.profile)
    t = np.linspace(0, 60, 7)
    coef = model.coefficients(p, *prof.evaluate(t), filter_alpha=0.3)  # (7, nc)
    y = np.random.default_rng(0).normal(size=(5, 7, model.state_size(2)))
    out = model.drift(y, coef)
    assert out.shape == y.shape
    for i in range(5):
        for j in range(7):
            assert_allclose(out[i, j], model.drift(y[i, j], coef[j]), rtol=1e-14, atol=0)
    J = model.jacobian(y, coef)
    assert J.shape == y.shape + (y.shape[-1],)
    assert_allclose(J[3, 2], model.jacobian(y[3, 2], coef[2]), rtol=1e-14, atol=0)


@pytest.mark.parametrize("n", [2, 3, 5])
def test_coupling_matrices_sparsity_and_symmetry(n):
    p = P.replace(n_modes=n)
    K, C = model.coupling_matrices(p, 90.0, 3.5, 0.5)
    r = np.arange(1, n + 1)
    even = (r[:, None] + r[None, :]) % 2 == 0
    off = ~np.eye(n, dtype=bool)
    # (2.9): the factor (-1)^(r+n) - 1 vanishes for r + n even
    assert np.all(K[even & off] == 0.0) and np.all(C[even] == 0.0)
    assert np.all(K[~even] != 0.0) and np.all(C[~even] != 0.0)
    # C_rn = (4V/L) nr/(n^2 - r^2) [...] is antisymmetric (gyroscopic), zero diagonal
    assert_allclose(C, -C.T, rtol=0, atol=1e-15)
    # K_rr = (L/2)(a - g) lambda_r^2
    lam = r * np.pi / 90.0
    assert_allclose(np.diag(K), 45.0 * (0.5 - 9.81) * lam ** 2, rtol=1e-13, atol=0)
    # the g part of K_rn is antisymmetric; with a = g only it remains
    with np.errstate(invalid="ignore"):  # a = g: no tension, omega_r undefined (unused here)
        Kg, _ = model.coupling_matrices(p, 90.0, 3.5, p.rope.gravity)
    assert_allclose(Kg * off, -(Kg * off).T, rtol=1e-13, atol=1e-15)


def test_n_mode_model_reduces_to_single_mode_when_higher_modes_are_zero():
    """With q_2.. = 0 the first mode of the N-mode model obeys (2.10) except for the coupling
    of q_1 into the even modes (r + n odd) -- which is what (2.9) says."""
    p1, p3 = P, P.replace(n_modes=3)
    L, V, a = 100.0, 3.5, 0.0
    c1 = model.coefficients(p1, L, V, a, filter_alpha=0.3)
    c3 = model.coefficients(p3, L, V, a, filter_alpha=0.3)
    y1 = np.array([0.4, -1.0, 0.01, 0.02, 0.2, 0.3, 0.1])
    y3 = np.zeros(11)
    y3[[0, 3, 6, 7, 8, 9, 10]] = y1
    d1, d3 = model.drift(y1, c1), model.drift(y3, c3)
    assert_allclose(d3[[0, 3, 6, 7, 8, 9, 10]], d1, rtol=1e-13, atol=1e-13)


def test_small_amplitude_fixed_length_natural_frequencies():
    """Linear limit at rest (V = a = 0): Jacobian eigenvalues are -zeta w +- i w sqrt(1-zeta^2)
    with w^2 = (pi/L)^2 ((M/m + L) g - L g/2) for the rope and w_M^2 = EA/(M L) for the car."""
    L = 75.0
    coef = model.coefficients(P, L, 0.0, 0.0, filter_alpha=0.5)
    J = model.jacobian(np.zeros(7), coef)[:4, :4]
    ev = np.linalg.eigvals(J)
    m, M, g, ea = 1.3, 500.0, 9.81, 15.1e6
    w1 = math.pi / L * math.sqrt((M / m + L) * g - L * g / 2)
    wm = math.sqrt(ea / (M * L))
    expect = []
    for w, z in ((w1, 0.03), (wm, 0.03)):
        expect += [complex(-z * w, w * math.sqrt(1 - z * z)), complex(-z * w, -w * math.sqrt(1 - z * z))]
    assert_allclose(np.sort_complex(ev), np.sort_complex(np.array(expect)), rtol=1e-12, atol=0)
    assert_allclose(model.rope_frequencies(P, L, 0.0, 0.0)[0], w1, rtol=1e-13, atol=0)
    assert_allclose(model.car_frequency(P, L), wm, rtol=1e-13, atol=0)


def test_modal_forcing_matches_beta_coefficients():
    p = P.replace(n_modes=4)
    L, V = 120.0, 3.5
    Q = model.modal_forcing(p, L, V, 0.2, 0.4, -0.3)
    z0 = 243.5
    eta = (z0 - L) / z0
    psi = 3 * eta ** 2 - 2 * eta ** 3
    for r in range(1, 5):
        expect = 2 / (r * math.pi) * (((-1) ** r * psi - 1) * -0.3
                                      + (psi - 1) / L * (9.81 * 0.2 + 2 * V * 0.4) * ((-1) ** r - 1))
        assert_allclose(Q[r - 1], expect, rtol=1e-13, atol=1e-15)


def test_sway_shapes():
    assert model.sway_shape(1.0, 0) == 1.0 and model.sway_shape(0.0, 0) == 0.0
    assert model.sway_shape(1.0, 1) == 5.0  # the paper's printed form (MODEL.md)
    assert model.sway_shape(1.0, 2) == 1.0
    assert_allclose(model.sway_shape(0.5, 0), 0.5, rtol=1e-15, atol=0)


def test_derived_outputs():
    p = P.replace(n_modes=3)
    L = 100.0
    q = np.array([0.5, 0.2, -0.1])
    psi = float(model.sway_shape_factor(p, L))
    # sin(pi/2) = 1, sin(pi) = 0, sin(3 pi/2) = -1
    assert_allclose(model.mid_span_displacement(p, q, 0.3, L), 0.5 + 0.1 + 0.5 * (1 + psi) * 0.3,
                    rtol=1e-13, atol=1e-15)
    # tension: (EA/L) uM + (EA/4) sum lambda^2 q^2 + (EA/2) G^2 v0^2, integral of v_x^2 by quadrature
    ea = p.rope.rope_axial_stiffness
    x = np.linspace(0, L, 20001)
    G = (psi - 1) / L
    vx = sum(qn * n * np.pi / L * np.cos(n * np.pi * x / L) for n, qn in enumerate(q, 1)) + G * 0.3
    integral = np.trapezoid(vx ** 2, x)
    assert_allclose(model.top_tension(p, q, 0.01, 0.3, L), ea / L * (0.01 + 0.5 * integral),
                    rtol=1e-7, atol=0)


@pytest.mark.slow
def test_compiled_kernels_equal_numpy_kernels():
    numba = pytest.importorskip("numba")
    p = P.replace(n_modes=2)
    consts = model.physical_constants(p, filter_alpha=0.3)
    nc = model.n_coefficients(2)
    c_np = model.coefficients(p, 50.0, 3.5, 1.0, filter_alpha=0.3)
    c_nb = numba.njit(model.coefficients_into)(consts, 2, 50.0, 3.5, 1.0, np.empty(nc))
    assert_allclose(c_nb, c_np, rtol=1e-15, atol=0)
    y = np.random.default_rng(3).normal(size=9)
    assert_allclose(numba.njit(model.drift_into)(y, c_np, np.empty(9)), model.drift(y, c_np),
                    rtol=1e-14, atol=1e-14)
    assert_allclose(numba.njit(model.jacobian_into)(y, c_np, np.empty((9, 9))),
                    model.jacobian(y, c_np), rtol=1e-14, atol=1e-14)


def test_diffusion_vector():
    d = model.diffusion(2, 0.5, 0.01)
    assert d.shape == (9,) and np.all(d[:-1] == 0)
    assert_allclose(d[-1], 0.5 * math.sqrt(2 * math.pi * 0.01), rtol=1e-15, atol=0)
