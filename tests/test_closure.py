"""Cumulant-neglect moment closure (building_sway.moments.closure and its helpers) against exact answers.

* the polynomial structure read off model.drift_into is the drift (random points, N = 1, 2);
* set partitions, moment-cumulant relations (univariate textbook forms, round trip);
* the moment equations (M.2) are exact for a non-Gaussian distribution when no closure enters,
  and the order-4 closure is exact at a Gaussian state (tensor Gauss-Hermite expectations);
* the order-2 closure is Gaussian equivalent linearization (rates and the paper's run);
* Duffing oscillator: the stationary order-4 cumulant-neglect variance (closed form) and the
  exact Fokker-Planck variance; the closure is closer to the exact value than Gaussian EL;
* linear limit: exact mean and covariance (Van Loan), zero third moments, Isserlis fourth
  moments; Gaussian initial moments stay Gaussian;
* the car frame (Q.1)-(Q.2) is an exact change of variables (trajectories), its cancellation
  leaves a cubic drift;
* the paper's case: filter block exact, PSD, the original-coordinate closure's instability
  reported with its time, and agreement with Monte Carlo (fixed seed, k standard errors).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import scipy.optimize
from numpy.testing import assert_allclose

from building_sway.moments import (
    car_frame, closure, engine as closure_engine, cumulants, linearization as el, moment_system,
    polydrift,
)
from building_sway import model, sway
from building_sway.errors import ParameterError
from building_sway.params import Parameters
from building_sway.profile import Segment, TravelProfile
from building_sway.results import StatisticsResult
from linear_reference import exact_linear_moments

P = Parameters()
ALPHA = sway.filter_alpha(P.sway)


@pytest.fixture(scope="module")
def paper_run():
    """The paper's case (zeta_f = 0.01), cumulant4 in the car frame, default tolerances."""
    return closure.moment_closure(P)


class _FixedLength:
    """A profile that keeps the rope at one length (V = a = 0)."""

    def __init__(self, length: float):
        self.segments = (Segment(0.0, math.inf, length, 0.0, 0.0),)
        self.breakpoints = ()

    pieces = TravelProfile.pieces


def _duffing_into(y, coef, out):
    """x'' + c x' + k x + e x^3 = noise, coef = [c, k, e] (model.drift_into style)."""
    x = y[..., 0]
    v = y[..., 1]
    out[..., 0] = v
    out[..., 1] = -coef[..., 0] * v - coef[..., 1] * x - coef[..., 2] * x * x * x
    return out


# --- polynomial structure ---------------------------------------------------------------------
@pytest.mark.parametrize("n_modes", [1, 2])
def test_extracted_polynomial_is_the_drift(n_modes):
    params = _with_modes(n_modes)
    n = model.state_size(n_modes)
    pd = polydrift.PolynomialDrift.from_kernel(model.drift_into, n, model.n_coefficients(n_modes))
    assert pd.degree == 3
    rng = np.random.default_rng(1)
    for L, V, a in [(7.5, 0.0, 1.0), (80.0, 3.5, 0.0), (200.0, 1.2, -1.0)]:
        coef = model.coefficients(params, L, V, a, filter_alpha=ALPHA)
        y = rng.normal(size=(20, n)) * np.linspace(0.1, 2.0, n)
        ref = model.drift(y, coef)
        assert_allclose(pd.evaluate(y, coef), ref, rtol=1e-13,
                        atol=1e-13 * np.max(np.abs(ref)))
    with pytest.raises(ParameterError, match="not a polynomial"):
        polydrift.PolynomialDrift.from_kernel(lambda y, c, out: out.__setitem__(0, y[0] / y[1]),
                                              2, 1)


def _with_modes(n_modes: int) -> Parameters:
    import dataclasses
    return dataclasses.replace(P, rope=dataclasses.replace(P.rope, n_modes=n_modes))


@pytest.mark.slow
def test_car_frame_is_an_exact_change_of_variables():
    """Integrate the deterministic drift in both coordinates over an accelerating piece and a
    cruise piece; the forward map (Q.1) of Y(t) must be Ytil(t)."""
    prof = TravelProfile(P.profile)
    pd = car_frame.transformed_drift(1)
    y0 = np.array([0.05, -0.4, 0.001, 0.02, 0.2, 0.4, 0.05])
    for seg in prof.segments[:2]:
        t0, t1 = seg.t_start, min(seg.t_end, seg.t_start + 2.0)

        def kin(t):
            tau = t - seg.t_start
            return seg.length + seg.speed * tau + 0.5 * seg.accel * tau ** 2, \
                seg.speed + seg.accel * tau, seg.accel

        def ext(t):
            return car_frame.extended_coefficients(P, *kin(t), filter_alpha=ALPHA)

        def forward(y, t):
            c = ext(t)
            nc = model.n_coefficients(1)
            a, b = c[nc], c[nc + 1]
            yt = y.copy()
            yt[2] = y[2] + a * y[0] ** 2 + b * y[4] ** 2
            yt[3] = y[3] + 2 * a * y[0] * y[1] + 2 * b * y[4] * y[5]
            return yt

        sol_y = scipy.integrate.solve_ivp(
            lambda t, y: model.drift(y, model.coefficients(P, *kin(t), filter_alpha=ALPHA)),
            (t0, t1), y0, rtol=1e-12, atol=1e-14, method="DOP853")
        sol_t = scipy.integrate.solve_ivp(
            lambda t, y: car_frame.transformed_drift_into(y, ext(t), np.empty(7)),
            (t0, t1), forward(y0, t0), rtol=1e-12, atol=1e-14, method="DOP853")
        assert_allclose(forward(sol_y.y[:, -1], t1), sol_t.y[:, -1], rtol=1e-7, atol=1e-10)
        # the table of the (pruned) transformed drift reproduces the kernel
        c = ext(0.5 * (t0 + t1))
        pts = np.random.default_rng(2).normal(size=(10, 7))
        full = car_frame.transformed_drift_into(pts, c, np.empty((10, 7)))
        pruned = pd.pruned(c[None, :])
        assert_allclose(pruned.evaluate(pts, c), full, rtol=1e-12, atol=1e-10)


def test_car_frame_cancels_the_cubic_hardening():
    tables = closure.cable_car_tables(P, 4)
    assert tables.drift.degree == 3  # the q^4, q^2 v0^2 terms of (Q.2) cancel to rounding
    q_dd = {m for i, m in tables.drift.slots if i == 1}
    assert (0, 0, 0) not in q_dd and (0, 4, 4) not in q_dd  # KAP q^3, EPS v0^2 q gone
    assert (0, 2) in q_dd  # the rope feels the car through GAM u_dyn q only
    full = car_frame.transformed_drift(1)
    assert full.degree == 4


# --- combinatorics ------------------------------------------------------------------------------
def test_set_partitions_and_cumulant_relations():
    assert [len(cumulants.set_partitions(k)) for k in range(1, 8)] == [1, 2, 5, 15, 52, 203,
                                                                       877]
    k2, k3, k4 = (0, 0), (0, 0, 0), (0, 0, 0, 0)
    # univariate, zero mean: mu5 = 10 k2 k3, mu6 = 15 k2 k4 + 10 k3^2 + 15 k2^3 (k5 = k6 = 0)
    assert dict((b, f) for f, b in cumulants.moment_terms((0,) * 5, 4)) == {(k2, k3): 10.0}
    assert dict((b, f) for f, b in cumulants.moment_terms((0,) * 6, 4)) == {
        (k2, k4): 15.0, (k3, k3): 10.0, (k2, k2, k2): 15.0}
    assert dict((b, f) for f, b in cumulants.cumulant_terms(k4)) == {(k4,): 1.0, (k2, k2): -3.0}
    # round trip on a discrete non-Gaussian distribution in 3 variables
    rng = np.random.default_rng(3)
    pts = rng.exponential(size=(7, 3)) ** 1.5
    w = rng.random(7)
    w /= w.sum()
    z = pts - w @ pts

    def mom(mono):
        return float(w @ np.prod(z[:, list(mono)], axis=1)) if mono else 1.0

    for mono in [(0, 1, 2, 2), (0, 0, 1, 2, 2), (0, 1, 1, 2, 2, 2)]:
        kap = {}
        for k in range(2, len(mono) + 1):
            for sub in cumulants.multisets(3, k):
                kap[sub] = sum(f * math.prod(mom(b) for b in bl)
                               for f, bl in cumulants.cumulant_terms(sub))
        back = sum(f * math.prod(kap[b] for b in bl)
                   for f, bl in cumulants.moment_terms(mono, len(mono)))
        assert_allclose(back, mom(mono), rtol=1e-12, atol=1e-14)


# --- the moment equations ---------------------------------------------------------------------
def _random_cubic_kernel(n, rng):
    """A random polynomial drift of degree 3 in n states (coefficients as a flat vector)."""
    monos = [m for k in range(0, 4) for m in cumulants.multisets(n, k)]
    table = [(i, m) for i in range(n) for m in monos if rng.random() < 0.4]

    def kernel(y, coef, out):
        for i in range(n):
            out[..., i] = 0.0 * y[..., 0]
        for k, (i, m) in enumerate(table):
            term = coef[..., k]
            for j in m:
                term = term * y[..., j]
            out[..., i] = out[..., i] + term
        return out

    return kernel, len(table)


def _exact_rates(kernel, coef, D, pts, w, tables):
    """dz/dt of (M.1)-(M.2) by direct expectation over a discrete distribution."""
    mu = w @ pts
    z = pts - mu
    c = kernel(pts, coef, np.empty_like(pts))
    ec = w @ c
    out = [ec]
    for mono in tables.monomials:
        alpha = cumulants.exponents(mono, tables.n)
        r = 0.0
        for i in set(mono):
            rest = list(mono)
            rest.remove(i)
            zr = np.prod(z[:, rest], axis=1)
            r += alpha[i] * (w @ ((c[:, i] - ec[i]) * zr))
            for j in set(mono):
                if D[i, j] == 0.0:
                    continue
                f = alpha[i] * (alpha[j] - (i == j))
                if f:
                    rest2 = list(rest)
                    rest2.remove(j)
                    r += 0.5 * D[i, j] * f * (w @ np.prod(z[:, rest2], axis=1))
        out.append([r])
    return np.concatenate([np.atleast_1d(o) for o in out])


def test_moment_equations_exact_without_closure():
    """Order 6 in 3 states: the rows of order <= 4 need moments up to order 6 only, all
    states, so (M.1)-(M.2) must equal the exact Ito rates of any distribution."""
    rng = np.random.default_rng(4)
    kernel, n_coef = _random_cubic_kernel(3, rng)
    coef = rng.normal(size=n_coef)
    G = rng.normal(size=(3, 2))
    D = G @ G.T
    tables = closure_engine.closure_tables(kernel, 3, n_coef, D, order=6)
    pts = rng.gamma(2.0, size=(40, 3))
    w = rng.random(40)
    w /= w.sum()
    mu = w @ pts
    zc = pts - mu
    z = np.concatenate([mu, [w @ np.prod(zc[:, list(m)], axis=1) for m in tables.monomials]])
    got = closure_engine.rates(tables, z, coef)
    exact = _exact_rates(kernel, coef, D, pts, w, tables)
    rows = 3 + sum(1 for m in tables.monomials if len(m) <= 4)
    assert_allclose(got[:rows], exact[:rows], rtol=1e-10, atol=1e-10 * np.max(np.abs(exact)))
    assert_allclose(moment_system.closure_rates(tables, z, coef), got, rtol=1e-12,
                    atol=1e-12 * np.max(np.abs(got)))  # pure-Python kernel = compiled


def test_order4_rates_exact_at_a_gaussian_state():
    """At a Gaussian state all cumulants of order > 2 vanish, so the order-4 closure is exact:
    compare with E[...] by a tensor Gauss-Hermite rule (4 points per axis, exact to degree 7
    per variable) for the cable-car drift."""
    n = 7
    tables = closure.cable_car_tables(P, 4, "original")
    coef = model.coefficients(P, 120.0, 3.5, 0.0, filter_alpha=ALPHA)
    rng = np.random.default_rng(5)
    mu = rng.normal(size=n) * 0.3
    A = rng.normal(size=(n, n)) * 0.2
    cov = A @ A.T
    x, wx = np.polynomial.hermite_e.hermegauss(4)
    grid = np.stack(np.meshgrid(*([x] * n), indexing="ij"), axis=-1).reshape(-1, n)
    w = np.prod(np.stack(np.meshgrid(*([wx] * n), indexing="ij"), axis=-1).reshape(-1, n),
                axis=1)
    w /= w.sum()
    pts = mu + grid @ np.linalg.cholesky(cov).T
    d = model.diffusion(1, ALPHA, P.sway.spectral_level)
    exact = _exact_rates(model.drift_into, coef, np.outer(d, d), pts, w, tables)
    got = closure_engine.rates(tables, tables.gaussian_state(mu, cov), coef)
    assert_allclose(got, exact, rtol=1e-9, atol=1e-9 * np.max(np.abs(exact)))


def test_order2_closure_is_gaussian_equivalent_linearization():
    rng = np.random.default_rng(6)
    coef = model.coefficients(P, 60.0, 3.5, 1.0, filter_alpha=ALPHA)
    d = model.diffusion(1, ALPHA, P.sway.spectral_level)
    mu = rng.normal(size=7)
    A = rng.normal(size=(7, 7))
    cov = A @ A.T
    tables = closure.cable_car_tables(P, 2, "original")
    r = closure_engine.rates(tables, tables.gaussian_state(mu, cov), coef)
    ec, B = el.linearized_drift(coef, mu, cov)
    dP = el.covariance_rate(B, cov, d)
    assert_allclose(r[:7], ec, rtol=1e-12, atol=1e-12 * np.max(np.abs(ec)))
    assert_allclose(r[7:], dP[np.triu_indices(7)], rtol=1e-12, atol=1e-12 * np.max(np.abs(dP)))
    # and along the paper's run
    g = el.equivalent_linearization(P)
    c = closure.linearize_moments(P, "cumulant2", coordinates="original")
    assert c.success, c.message
    for lab in g.labels:
        peak = np.max(g.variance(lab))
        assert_allclose(c.variance(lab), g.variance(lab), rtol=0, atol=1e-6 * peak, err_msg=lab)
        assert_allclose(c.mean(lab), g.mean(lab), rtol=0,
                        atol=1e-6 * max(np.max(np.abs(g.mean(lab))), math.sqrt(peak)),
                        err_msg=lab)


# --- Duffing oscillator --------------------------------------------------------------------
def test_duffing_stationary_variance_fourth_order_closure():
    """x'' + 2 zeta w x' + w^2 (x + eps x^3) = sqrt(2 pi S0) xi (E[xi(t) xi(s)] = delta(t - s)).

    Exact (stationary Fokker-Planck): p(x) ~ exp(-(2 zeta w / (pi S0)) w^2 (x^2/2 + eps x^4/4)),
    Var[x'] = pi S0 / (2 zeta w). Linear: sigma0^2 = pi S0 / (2 zeta w^3); lam = eps sigma0^2.
    Gaussian EL (Caughey 1963): r (1 + 3 lam r) = 1, r = Var[x] / sigma0^2.
    Fourth-order cumulant neglect (the scheme of Wu & Lin 1984, Int. J. Non-Linear Mech. 19,
    349-362; Sun & Hsu 1987): the stationary equations for E[x^2], E[x x'], E[x'^2] and the
    five fourth moments, with E[x^6] = 15 s m40 - 30 s^3, E[x^4 x'^2] = 6 s m22 - 6 s^2 p +
    p m40, E[x^3 x'^3] = 3 s m13 (p = Var[x'], s = Var[x]), have the solution m13 = m31 = 0,
    m22 = s p, m04 = 3 p^2, m40 = (p - w^2 s) / (w^2 eps), and s from
        30 lam^2 r^3 + 15 lam r^2 + (1 - 12 lam) r - 1 = 0,
    whose expansion r = 1 - 3 lam + 24 lam^2 + ... matches the exact one to O(lam^2) (EL:
    1 - 3 lam + 18 lam^2). The closure must give that root, and lie closer to the exact value.
    """
    zeta, w, eps, lam = 0.1, 1.5, 0.8, 1.0
    sigma0 = lam / eps
    s0 = sigma0 * 2 * zeta * w ** 3 / math.pi
    p = math.pi * s0 / (2 * zeta * w)
    coef = np.array([2 * zeta * w, w * w, w * w * eps])
    d = np.array([0.0, math.sqrt(2 * math.pi * s0)])
    r4 = scipy.optimize.brentq(
        lambda r: 30 * lam ** 2 * r ** 3 + 15 * lam * r ** 2 + (1 - 12 * lam) * r - 1, 0, 1,
        xtol=1e-15)
    r_el = (math.sqrt(1 + 12 * lam) - 1) / (6 * lam)
    c = 2 * zeta * w / (math.pi * s0)

    def weight(x):
        return math.exp(-c * w * w * (x * x / 2 + eps * x ** 4 / 4))

    exact = (scipy.integrate.quad(lambda x: x * x * weight(x), -np.inf, np.inf, epsrel=1e-13)[0]
             / scipy.integrate.quad(weight, -np.inf, np.inf, epsrel=1e-13)[0])
    tables = closure_engine.closure_tables(_duffing_into, 2, 3, d, order=4)
    z = closure_engine.stationary_closure(
        tables, coef, tables.gaussian_state([0, 0], np.diag([r_el * sigma0, p])))
    var = z[2]
    assert_allclose(var, r4 * sigma0, rtol=1e-10, atol=0)
    assert_allclose(z[4], p, rtol=1e-10, atol=0)  # Var[x'] exact
    assert_allclose(tables.central_moment(z, (0, 0, 0, 0)), (p - w * w * var) / (w * w * eps),
                    rtol=1e-9, atol=0)
    assert abs(var - exact) < 0.4 * abs(r_el * sigma0 - exact)  # 2 % against 7 % here
    # integrating from rest reaches the same stationary state (relaxation time 1/(zeta w))
    res = closure_engine.integrate_closure(tables, coef, np.linspace(0.0, 250.0, 251),
                                           labels=("x", "x_dot"))
    assert res.success, res.message
    assert_allclose(res.variance("x")[-1], r4 * sigma0, rtol=1e-6, atol=0)
    assert_allclose(res.excess_kurtosis("x")[-1],
                    (p - w * w * var) / (w * w * eps) / var ** 2 - 3, rtol=1e-5, atol=0)


# --- linear limit --------------------------------------------------------------------------------
def _isserlis_error(tables, res):
    """max over time of |E[Z^4] - Isserlis(P)| and |E[Z^3]|, relative to the scale s^alpha."""
    s = np.sqrt(np.max(np.diagonal(res.covariances, axis1=1, axis2=2), axis=0))
    s = np.where(s > 0, s, 1.0)
    err3 = err4 = 0.0
    for k, mono in enumerate(tables.monomials):
        if len(mono) < 3:
            continue
        scale = math.prod(s[i] for i in mono)
        if len(mono) == 3:
            err3 = max(err3, float(np.max(np.abs(res.central_moments[:, k]))) / scale)
        else:
            iss = np.array([cumulants.gaussian_central_moments(c, [mono])[0]
                            for c in res.covariances[::10]])
            err4 = max(err4, float(np.max(np.abs(res.central_moments[::10, k] - iss))) / scale)
    return err3, err4


@pytest.mark.parametrize("coordinates", ["original", "quasi_static"])
@pytest.mark.slow
def test_linear_limit_equals_exact_linear_solution(coordinates):
    length, t_end, h = 60.0, 6.0, 0.05
    hook = el.linear_coefficient_hook(1)
    r = closure.moment_closure(P, t_end=t_end, dt_output=h, integrator="scipy",
                               profile=_FixedLength(length), coefficient_hook=hook,
                               coordinates=coordinates, rtol=1e-10, atol=1e-12)
    assert r.success, r.message
    coef = hook(0.0, model.coefficients(P, length, 0.0, 0.0, filter_alpha=ALPHA))
    A = model.jacobian(np.zeros(7), coef)
    d = model.diffusion(1, ALPHA, P.sway.spectral_level)
    means, covs = exact_linear_moments(A, d, *el.initial_moments(P), h, r.times.size - 1)
    # curves relative to their peaks, floored at 1e-3 of the closure's tolerance scales s_k
    # (the car is unforced here: its exact moments vanish)
    s = r.scales
    for i, lab in enumerate(r.labels):
        scale = max(np.max(np.abs(means[:, i])), 1e-3 * s[i])
        assert_allclose(r.means[:, i], means[:, i], rtol=0, atol=1e-7 * scale, err_msg=lab)
        for j in range(7):
            sc = max(np.max(np.abs(covs[:, i, j])), 1e-3 * s[i] * s[j])
            assert_allclose(r.covariances[:, i, j], covs[:, i, j], rtol=0, atol=1e-7 * sc,
                            err_msg=f"{lab},{j}")
    if coordinates == "original":  # (in the car frame, with the unhooked a_n, u_dyn = a q^2)
        err3, err4 = _isserlis_error(closure.cable_car_tables(P, 4, "original"), r)
        assert err3 < 1e-7 and err4 < 1e-7


@pytest.mark.slow
def test_gaussian_initial_moments_stay_gaussian_for_a_linear_system():
    hook = el.linear_coefficient_hook(1)
    coef = hook(0.0, model.coefficients(P, 40.0, 0.0, 0.0, filter_alpha=ALPHA))
    tables = closure.cable_car_tables(P, 4, "original")
    rng = np.random.default_rng(7)
    A = rng.normal(size=(7, 7)) * np.array([0.3, 1.0, 0.01, 0.1, 0.2, 0.3, 0.1])
    mu0 = rng.normal(size=7) * 0.1
    res = closure_engine.integrate_closure(tables, coef, np.linspace(0.0, 5.0, 101),
                                           mean0=mu0, cov0=A @ A.T, rtol=1e-10, atol=1e-12,
                                           labels=model.state_labels(1))
    assert res.success, res.message
    err3, err4 = _isserlis_error(tables, res)
    assert err3 < 1e-8 and err4 < 1e-8


# --- the paper's case ----------------------------------------------------------------------
def test_paper_run_invariants(paper_run):
    r = paper_run
    assert r.success, r.message
    assert r.labels == tuple(model.state_labels(1))
    assert r.moment_labels[2:4] == ("uM_dyn", "uM_dyn_dot")
    assert len(r.monomials) == 322 and r.central_moments.shape == (r.times.size, 322)
    assert_allclose(r.covariances, np.swapaxes(r.covariances, 1, 2), rtol=0, atol=0)
    assert np.all(np.diagonal(r.covariances, axis1=1, axis2=2) >= 0)
    # the filter is linear and independent of the rest: its moments are exact (Eq. 5.2)
    mean, cov = sway.mean_and_covariance(P.sway, r.times)
    for i, lab in enumerate(("v0", "v0_dot", "X")):
        j = r.index(lab)
        assert_allclose(r.means[:, j], mean[:, i], rtol=0, atol=1e-7 * np.max(np.abs(mean)))
        for k, lab2 in enumerate(("v0", "v0_dot", "X")):
            assert_allclose(r.covariance(lab, lab2), cov[:, i, k], rtol=0,
                            atol=1e-7 * np.max(np.abs(cov[:, i, k])), err_msg=f"{lab},{lab2}")
        assert_allclose(r.central_moment(lab, lab, lab), 0.0, rtol=0,
                        atol=1e-7 * np.max(cov[:, i, i]) ** 1.5)
        assert_allclose(r.excess_kurtosis(lab)[r.times > 5], 0.0, rtol=0, atol=1e-6)


def test_original_coordinates_closure_instability_is_reported():
    """In the model's own coordinates the order-4 closure breaks down after the resonance: the
    fourth cumulants of (q, q') grow spuriously and the covariance loses definiteness."""
    r = closure.moment_closure(P, coordinates="original")
    assert not r.success
    t_fail = float(r.message.split("t = ")[1].split(" s")[0])
    assert 50.0 < t_fail < 57.0
    assert "closure unstable" in r.message


def test_dispatcher_interface_and_bad_inputs(paper_run):
    g = closure.linearize_moments(P, "gaussian", t_end=2.0)
    c = closure.linearize_moments(P, "cumulant3", t_end=2.0)
    s = closure.linearize_moments(P, "gaussian", t_end=2.0, integrator="scipy")
    for res in (g, c, s):
        assert isinstance(res, el.MomentResult) and isinstance(res, StatisticsResult)
        assert res.means.shape == (res.times.size, 7)
        assert res.covariances.shape == (res.times.size, 7, 7)
        assert res.variance("uM").shape == res.times.shape
        assert_allclose(res.std("uM") ** 2, np.maximum(res.variance("uM"), 0.0), rtol=1e-12,
                        atol=0)
        assert res.index("uM") == 2
    # method: what is computed; integrator: how; route: the Gaussian expectations
    assert (g.method, g.integrator, g.route) == ("gaussian", "compiled", "closed_form")
    assert (s.method, s.integrator, s.route) == ("gaussian", "scipy", "closed_form")
    assert (c.method, c.integrator, c.route) == ("cumulant3", "compiled", None)
    assert_allclose(g.times, c.times, rtol=0, atol=0)
    with pytest.raises(ParameterError, match="method"):
        closure.linearize_moments(P, "energy")
    with pytest.raises(ParameterError, match="coefficient_hook"):
        closure.moment_closure(P, coefficient_hook=el.linear_coefficient_hook())
    with pytest.raises(ParameterError, match="coordinates"):
        closure.moment_closure(P, coordinates="polar")
    with pytest.raises(ParameterError, match="rtol"):  # a bool is not a number
        closure.moment_closure(P, rtol=True)
    with pytest.raises(ParameterError, match="scales"):
        closure.moment_closure(P, scales=np.ones(6))


def test_compiled_and_scipy_paths_agree():
    a = closure.moment_closure(P, t_end=15.0)
    b = closure.moment_closure(P, t_end=15.0, integrator="scipy", scales=a.scales)
    assert a.success and b.success
    for lab in a.labels:
        peak = np.max(a.variance(lab))
        assert_allclose(b.variance(lab), a.variance(lab), rtol=0, atol=1e-6 * peak, err_msg=lab)


@pytest.mark.slow
@pytest.mark.parametrize("zeta_f", [0.01, 0.001])
def test_paper_case_tracks_monte_carlo(zeta_f):
    """Against 4000 Monte Carlo samples (fixed seed): over 20-60 s, Var[q] of the order-4
    closure stays within 3 % + 4 standard errors of the ensemble variance, Var[u_M] within
    10 % + 4 se; Gaussian EL misses Var[q] by more than 100 % somewhere."""
    import dataclasses

    from building_sway.montecarlo import engine as montecarlo

    params = dataclasses.replace(P, sway=dataclasses.replace(P.sway,
                                                             filter_damping_ratio=zeta_f))
    mc = montecarlo.run_montecarlo(params, n_samples=4000, seed=2024, progress=False)
    assert mc.success, mc.message
    cl = closure.moment_closure(params, times=mc.times)
    ge = el.equivalent_linearization(params, times=mc.times)
    assert cl.success, cl.message
    k = mc.times >= 20.0
    for lab, rel in (("q1", 0.03), ("uM", 0.10)):
        i = mc.index(lab)
        v, se = mc.variances[k, i], mc.se_variances[k, i]
        assert np.all(np.abs(cl.variance(lab)[k] - v) <= rel * v + 4.0 * se), lab
    i = mc.index("q1")
    assert np.max(np.abs(ge.variance("q1")[k] - mc.variances[k, i]) / mc.variances[k, i]) > 1.0


def test_compiled_caches_are_stamped_with_their_sources():
    """Numba keys a disk cache on the file of the cached function alone; the stamp must cover
    every file compiled into the closure's drivers (as for linearization's)."""
    import hashlib
    from pathlib import Path

    from building_sway import profile

    closure.moment_closure(P, t_end=1.0, method="cumulant2")
    closure_engine.rates(closure.cable_car_tables(P, 2), np.zeros(35),
                         car_frame.extended_coefficients(P, 10.0, 0.0, 0.0, filter_alpha=ALPHA))
    for owner, mods, fns in (
            (closure, (model, profile, closure_engine.ode, polydrift, moment_system,
                       car_frame),
             (closure._rhs_model, closure._run_model)),
            (closure_engine, (closure_engine.ode, polydrift, moment_system),
             (closure_engine._rates_compiled, closure_engine._rhs_fixed,
              closure_engine._run_fixed))):
        h = hashlib.sha256()
        for mod in mods + (owner,):
            h.update(Path(mod.__file__).read_bytes())
        for fn in fns:
            assert fn._cache._cache_file._source_stamp == h.digest()
