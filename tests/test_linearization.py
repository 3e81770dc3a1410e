"""Equivalent linearization (building_sway.moments.linearization) against exact answers.

* the filter block equals the exact linear-filter moments (Eq. 5.2, sway.mean_and_covariance);
* the Caughey-Stumpf transient covariance of a linear oscillator started at rest;
* with the non-linear terms off and the length fixed, the exact 7x7 linear answer (Van Loan);
* the closed form (4.18) and the cubature route agree along the paper's run;
* Caughey's equivalent-linearization variance of the Duffing oscillator;
* symmetry and positive semi-definiteness along the paper's run, for N = 1, 2, 3;
* the compiled Dormand-Prince integrator (building_sway.moments.ode) on an exact solution.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
from numpy.testing import assert_allclose

from building_sway.moments import gaussian, linearization as el, ode
from building_sway import model, sway
from building_sway.errors import ParameterError
from building_sway.params import Parameters
from building_sway.profile import Segment, TravelProfile
from linear_reference import exact_linear_moments

P = Parameters()


@pytest.fixture(scope="module")
def paper_run():
    """The paper's case (N = 1, zeta_f = 0.01, 0-60 s every 0.05 s), tight tolerances."""
    return el.equivalent_linearization(P, rtol=1e-11, atol=1e-15)


def _peak_allclose(actual, desired, rel, err_msg="", floor=0.0):
    """|actual - desired| <= rel * max(peak|desired|, floor) along the whole curve."""
    desired = np.asarray(desired)
    scale = max(float(np.max(np.abs(desired))), floor)
    assert_allclose(actual, desired, rtol=0.0, atol=rel * scale, err_msg=err_msg)


# --- initial state, invariants ------------------------------------------------------------
def test_initial_state_is_model_md_start(paper_run):
    s = P.sway
    expected = np.zeros(7)
    expected[5] = s.sway_amplitude * s.omega0
    assert_allclose(paper_run.means[0], expected, rtol=0.0, atol=0.0)
    assert_allclose(paper_run.covariances[0], np.zeros((7, 7)), rtol=0.0, atol=0.0)
    assert paper_run.labels == tuple(model.state_labels(1))


def test_paper_run_symmetric_and_psd(paper_run):
    r = el.equivalent_linearization(P)  # default tolerances
    for res in (r, paper_run):
        assert res.success, res.message
        assert_allclose(res.covariances, np.swapaxes(res.covariances, 1, 2), rtol=0.0,
                        atol=0.0)
        var_max = float(np.max(np.diagonal(res.covariances, axis1=1, axis2=2)))
        assert res.min_eigenvalue >= -1e-12 * var_max
        assert res.min_scaled_eigenvalue >= -el.PSD_SAFETY * 7 * res.rtol
        assert np.all(np.diagonal(res.covariances, axis1=1, axis2=2) >= 0.0)


def test_default_tolerances_meet_el_rel_accuracy():
    assert el.el_rel_accuracy(P) < 1e-6


# --- the filter block is exact (Eqs. 5.1, 5.2) ------------------------------------------------
def test_filter_block_equals_exact_linear_filter(paper_run):
    mean, cov = sway.mean_and_covariance(P.sway, paper_run.times)
    for i, lab in enumerate(("v0", "v0_dot", "X")):
        j = paper_run.index(lab)
        if lab != "X":
            _peak_allclose(paper_run.means[:, j], mean[:, i], 1e-8, lab)
        for k, lab2 in enumerate(("v0", "v0_dot", "X")):
            _peak_allclose(paper_run.covariance(lab, lab2), cov[:, i, k], 1e-8, f"{lab},{lab2}")
    assert_allclose(paper_run.mean("X"), 0.0, rtol=0.0, atol=0.0)


def test_return_B_filter_block_is_5_1_and_B_is_mean_derivative_of_mean_rate():
    """B = E[grad c(mu + Z)] = d E[c(mu + Z)] / d mu at fixed P (differentiate under E):
    checked by central differences of the closed-form E[c] (4.5) against the returned B."""
    r = el.equivalent_linearization(P, return_B=True)
    A, _ = sway.filter_matrices(P.sway)
    assert_allclose(r.B[:, 4:, 4:], np.broadcast_to(A, (r.times.size, 3, 3)), rtol=1e-15,
                    atol=1e-15)
    assert_allclose(r.B[:, 4:, :4], 0.0, rtol=0.0, atol=0.0)
    prof = TravelProfile(P.profile)
    k = np.array([20, 333, 751, 1100])  # off the breakpoints
    L, V, a = prof.evaluate(r.times[k])
    coef = model.coefficients(P, L, V, a, filter_alpha=sway.filter_alpha(P.sway))
    scale = np.sqrt(np.max(np.diagonal(r.covariances, axis1=1, axis2=2), axis=0))
    fd = np.empty((k.size, 7, 7))
    for j in range(7):
        h = 1e-5 * scale[j]
        mp, mm = r.means[k].copy(), r.means[k].copy()
        mp[:, j] += h
        mm[:, j] -= h
        ep, _ = el.linearized_drift(coef, mp, r.covariances[k])
        em, _ = el.linearized_drift(coef, mm, r.covariances[k])
        fd[:, :, j] = (ep - em) / (2 * h)
    assert_allclose(r.B[k], fd, rtol=1e-7, atol=1e-7 * np.max(np.abs(fd)))


# --- routes (a) and (b), compiled and scipy ----------------------------------------------------
def test_routes_agree_at_rate_level_along_paper_run(paper_run):
    L, V, a = TravelProfile(P.profile).evaluate(paper_run.times)
    coef = model.coefficients(P, L, V, a, filter_alpha=sway.filter_alpha(P.sway))
    mu, cov = paper_run.means, paper_run.covariances
    ea, Ba = el.linearized_drift(coef, mu, cov, route="closed_form")
    for rule in ("degree3", "degree5"):
        eb, Bb = el.linearized_drift(coef, mu, cov, route="cubature", rule=rule)
        for i in range(7):  # E[c7] = -alpha E[X] is 0 exactly in (4.5), rounding in cubature
            scale = max(np.max(np.abs(ea[:, i])), 1e-3 * np.max(np.abs(ea)))
            assert_allclose(eb[:, i], ea[:, i], rtol=0.0, atol=1e-12 * scale,
                            err_msg=f"E[c{i + 1}] {rule}")
        assert_allclose(Bb, Ba, rtol=1e-12, atol=1e-12 * np.max(np.abs(Ba)))


@pytest.mark.slow
def test_routes_agree_along_paper_trajectory(paper_run):
    rb = el.equivalent_linearization(P, route="cubature", rtol=1e-11, atol=1e-15)
    assert rb.success, rb.message
    assert el.relative_change(rb, paper_run) < 1e-9


@pytest.mark.slow
def test_compiled_matches_scipy_reference(paper_run):
    rs = el.equivalent_linearization(P, integrator="scipy", t_end=15.0, rtol=1e-11, atol=1e-15)
    assert rs.success, rs.message
    n = rs.times.size
    for lab in paper_run.labels[:-1]:
        _peak_allclose(rs.mean(lab), paper_run.mean(lab)[:n], 1e-8, lab)
        _peak_allclose(rs.variance(lab), paper_run.variance(lab)[:n], 1e-8, lab)


@pytest.mark.parametrize("n_modes", [2, 3])
def test_cubature_compiled_and_numpy_rates_agree_for_n_modes(n_modes):
    p = P.replace(n_modes=n_modes)
    r = el.equivalent_linearization(p, t_end=20.0, return_B=True)
    assert r.success, r.message
    n = model.state_size(n_modes)
    k = np.arange(5, r.times.size, 37)
    L, V, a = TravelProfile(p.profile).evaluate(r.times[k])
    coef = model.coefficients(p, L, V, a, filter_alpha=sway.filter_alpha(p.sway))
    _, B = el.linearized_drift(coef, r.means[k], r.covariances[k], route="cubature")
    assert B.shape == (k.size, n, n)
    assert_allclose(r.B[k], B, rtol=1e-12, atol=1e-12 * np.max(np.abs(B)))


# --- N = 2 and 3 ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def multi_mode_runs():
    return {n: el.equivalent_linearization(P.replace(n_modes=n)) for n in (2, 3)}


@pytest.mark.parametrize("n_modes", [2, 3])
def test_n_modes_run_symmetric_psd_filter_exact(n_modes, multi_mode_runs, paper_run):
    r = multi_mode_runs[n_modes]
    assert r.success, r.message
    assert r.route == "cubature"
    assert r.covariances.shape == (r.times.size, 2 * n_modes + 5, 2 * n_modes + 5)
    assert_allclose(r.covariances, np.swapaxes(r.covariances, 1, 2), rtol=0.0, atol=0.0)
    var_max = float(np.max(np.diagonal(r.covariances, axis1=1, axis2=2)))
    assert r.min_eigenvalue >= -1e-12 * var_max
    assert r.min_scaled_eigenvalue >= -el.PSD_SAFETY * r.labels.__len__() * r.rtol
    # the filter does not see the rope: its statistics are those of N = 1
    for lab in ("v0", "v0_dot"):
        _peak_allclose(r.mean(lab), paper_run.mean(lab), 1e-8, lab)
        _peak_allclose(r.variance(lab), paper_run.variance(lab), 1e-8, lab)


def test_modal_truncation_converges(multi_mode_runs, paper_run):
    """Going from 2 to 3 modes changes E[q1] and Var[q1] far less than going from 1 to 2
    (measured: 0.0018 m vs 0.116 m in E[q1], i.e. N = 1 is ~9 % off its peak after resonance)."""
    r1, r2, r3 = paper_run, multi_mode_runs[2], multi_mode_runs[3]
    for f in (lambda r: r.mean("q1"), lambda r: r.variance("q1"), lambda r: r.mean("uM")):
        d12 = np.max(np.abs(f(r2) - f(r1)))
        d23 = np.max(np.abs(f(r3) - f(r2)))
        assert d23 < 0.1 * d12


# --- linear limit: hook off the non-linear terms, fix the length ------------------------------
class _FixedLength:
    """A profile that keeps the rope at one length (V = a = 0): a test stand-in."""

    def __init__(self, length: float):
        self.segments = (Segment(0.0, math.inf, length, 0.0, 0.0),)
        self.breakpoints = ()

    pieces = TravelProfile.pieces


@pytest.mark.parametrize("route", ["closed_form", "cubature"])
@pytest.mark.slow
def test_linear_limit_equals_exact_linear_solution(route):
    length, t_end, h = 60.0, 10.0, 0.05
    hook = el.linear_coefficient_hook(1)
    r = el.equivalent_linearization(P, t_end=t_end, dt_output=h, route=route, integrator="scipy",
                                    profile=_FixedLength(length), coefficient_hook=hook,
                                    rtol=1e-11, atol=1e-15)
    assert r.success, r.message
    alpha = sway.filter_alpha(P.sway)
    coef = hook(0.0, model.coefficients(P, length, 0.0, 0.0, filter_alpha=alpha))
    A = model.jacobian(np.zeros(7), coef)
    assert_allclose(model.drift(np.arange(7.0), coef), A @ np.arange(7.0), rtol=1e-13,
                    atol=1e-13)  # the hooked drift is linear
    d = model.diffusion(1, alpha, P.sway.spectral_level)
    means, covs = exact_linear_moments(A, d, *el.initial_moments(P), h, r.times.size - 1)
    # E[u_M], E[X] and the car's covariances vanish in the linear limit (exactly in (4.5), to
    # rounding by cubature): curves are compared relative to max(peak, 1e-3 std peak, 1e-12)
    std = np.sqrt(np.max(np.diagonal(covs, axis1=1, axis2=2), axis=0))
    for i, lab in enumerate(r.labels):
        _peak_allclose(r.means[:, i], means[:, i], 1e-8, lab, floor=max(1e-3 * std[i], 1e-12))
        for j in range(7):
            _peak_allclose(r.covariances[:, i, j], covs[:, i, j], 1e-8, f"{lab},{j}",
                           floor=max(1e-3 * std[i] * std[j], 1e-12))


# --- classic benchmarks: Caughey-Stumpf transient, Caughey's Duffing oscillator ---------------
def _oscillator(zeta, omega, eps=0.0):
    """x'' + 2 zeta omega x' + omega^2 (x + eps x^3) = sqrt(2 pi S0) xi: drift and Jacobian."""
    def drift(t, y):
        x, v = y[..., 0], y[..., 1]
        return np.stack([v, -2 * zeta * omega * v - omega ** 2 * (x + eps * x ** 3)], axis=-1)

    def jac(t, y):
        x = y[..., 0]
        out = np.zeros(y.shape + (2,))
        out[..., 0, 1] = 1.0
        out[..., 1, 0] = -omega ** 2 * (1.0 + 3.0 * eps * x ** 2)
        out[..., 1, 1] = -2 * zeta * omega
        return out

    return drift, jac


@pytest.mark.slow
def test_caughey_stumpf_transient_covariance_from_rest():
    """Caughey & Stumpf (1961), J. Appl. Mech. 28, 563-566: for x'' + 2 zeta w x' + w^2 x = f,
    E[f(t) f(s)] = 2 pi S0 delta(t - s), x(0) = x'(0) = 0, and with a = zeta w,
    w_d = w sqrt(1 - zeta^2) (h(u) = exp(-a u) sin(w_d u) / w_d, Var = 2 pi S0 int_0^t h^2):

        E[x^2]  = pi S0 / (2 zeta w^3) {1 - e^(-2at) [1 + r sin 2w_d t + 2 r^2 sin^2 w_d t]}
        E[x'^2] = pi S0 / (2 zeta w)   {1 - e^(-2at) [1 - r sin 2w_d t + 2 r^2 sin^2 w_d t]}
        E[x x'] = (1/2) d E[x^2] / dt = pi S0 e^(-2at) sin^2(w_d t) / w_d^2,

    with r = a / w_d (all three checked against quadrature of the impulse response).

    The generic moment engine starts from the singular P0 = 0.
    """
    zeta, w, s0 = 0.05, 2.0, 0.3
    drift, jac = _oscillator(zeta, w)
    d = np.array([0.0, math.sqrt(2 * math.pi * s0)])
    times = np.arange(301) * 0.1
    r = el.integrate_moments(el.gaussian_expected_drift(drift, jac), d, np.zeros(2),
                             np.zeros((2, 2)), times, rtol=1e-11, atol=1e-14)
    assert r.success, r.message
    a, wd, t = zeta * w, w * math.sqrt(1 - zeta ** 2), times
    e = np.exp(-2 * a * t)
    sx = math.pi * s0 / (2 * zeta * w ** 3) * (
        1 - e * (1 + a / wd * np.sin(2 * wd * t) + 2 * (a / wd) ** 2 * np.sin(wd * t) ** 2))
    sv = math.pi * s0 / (2 * zeta * w) * (
        1 - e * (1 - a / wd * np.sin(2 * wd * t) + 2 * (a / wd) ** 2 * np.sin(wd * t) ** 2))
    sxv = math.pi * s0 * e * np.sin(wd * t) ** 2 / wd ** 2
    _peak_allclose(r.covariances[:, 0, 0], sx, 1e-8, "E[x^2]")
    _peak_allclose(r.covariances[:, 1, 1], sv, 1e-8, "E[x'^2]")
    _peak_allclose(r.covariances[:, 0, 1], sxv, 1e-8, "E[x x']")
    assert_allclose(r.means, 0.0, rtol=0.0, atol=0.0)


@pytest.mark.slow
def test_duffing_stationary_variance_caughey():
    """Caughey (1963), JASA 35, 1706-1711: x'' + 2 zeta w x' + w^2 (x + eps x^3) = f with
    E[f(t) f(s)] = 2 pi S0 delta(t - s). Equivalent linearization replaces w^2 by
    w_eq^2 = w^2 (1 + 3 eps sigma^2) (E[d c2 / dx] = -w^2 (1 + 3 eps E[x^2]) at zero mean), and
    the linear result sigma^2 = pi S0 / (2 zeta w w_eq^2) gives 3 eps sigma^4 + sigma^2 =
    sigma0^2 = pi S0 / (2 zeta w^3), i.e. sigma^2 = (sqrt(1 + 12 eps sigma0^2) - 1) / (6 eps);
    Var[x'] = pi S0 / (2 zeta w) is unchanged.
    """
    zeta, w, eps, s0 = 0.25, 2.0, 0.8, 0.5
    sigma0 = math.pi * s0 / (2 * zeta * w ** 3)
    sigma2 = (math.sqrt(1 + 12 * eps * sigma0) - 1) / (6 * eps)
    drift, jac = _oscillator(zeta, w, eps)
    expected_drift = el.gaussian_expected_drift(drift, jac)
    d = np.array([0.0, math.sqrt(2 * math.pi * s0)])

    def rates(z):
        mu, cov = z[:2], np.array([[z[2], z[3]], [z[3], z[4]]])
        ec, B = expected_drift(0.0, mu, cov)
        dP = el.covariance_rate(B, cov, d)
        return np.concatenate([ec, [dP[0, 0], dP[0, 1], dP[1, 1]]])

    z = scipy.optimize.fsolve(rates, [0.0, 0.0, sigma0, 0.0, math.pi * s0 / (2 * zeta * w)],
                              xtol=1e-14)
    assert_allclose(z[2], sigma2, rtol=1e-10, atol=0.0)
    assert_allclose(z[4], math.pi * s0 / (2 * zeta * w), rtol=1e-10, atol=0.0)
    # integrate to stationarity from rest: the variance relaxes at about 2 zeta w = 1 / s
    r = el.integrate_moments(expected_drift, d, np.zeros(2), np.zeros((2, 2)),
                             np.linspace(0.0, 40.0, 81), rtol=1e-12, atol=1e-15)
    assert r.success, r.message
    assert_allclose(r.covariances[-1, 0, 0], sigma2, rtol=1e-8, atol=0.0)
    assert_allclose(r.covariances[-1, 1, 1], math.pi * s0 / (2 * zeta * w), rtol=1e-8, atol=0.0)
    assert sigma2 < 0.8 * sigma0  # the non-linearity matters in this case


# --- the compiled integrator --------------------------------------------------------------------
@numba.njit
def _harmonic(t, y, args, out):
    w = args[0]
    out[0] = y[1]
    out[1] = -w * w * y[0]


@pytest.mark.slow
def test_dopri5_exact_solution_dense_output_and_landing():
    w = 3.0
    t_out = np.linspace(0.0, 7.3, 250)
    y_out = np.full((t_out.size, 2), np.nan)
    y, i_out, status, t, h, n_acc, n_rej, n_rhs = ode.dopri5(
        _harmonic, (w,), 0.0, 7.3, np.array([1.0, 0.0]), t_out, y_out, 0, 1e-11,
        np.full(2, 1e-14), 0.0, np.inf, 100000)
    assert status == 0 and i_out == t_out.size and t == 7.3
    assert_allclose(y_out[0], [1.0, 0.0], rtol=0.0, atol=0.0)
    assert_allclose(y_out[:, 0], np.cos(w * t_out), rtol=0.0, atol=1e-9)
    assert_allclose(y_out[:, 1], -w * np.sin(w * t_out), rtol=0.0, atol=3e-9)
    assert_allclose(y, [math.cos(w * 7.3), -w * math.sin(w * 7.3)], rtol=0.0, atol=1e-10)
    assert n_rhs == 6 * (n_acc + n_rej) + 2  # FSAL: 6 new stages per attempt + start


def test_dopri5_reports_too_many_steps():
    t_out = np.array([0.0, 10.0])
    y_out = np.zeros((2, 2))
    res = ode.dopri5(_harmonic, (3.0,), 0.0, 10.0, np.array([1.0, 0.0]), t_out, y_out, 0,
                     1e-10, np.full(2, 1e-14), 0.0, np.inf, 5)
    assert res[2] == 1
    assert ode.STATUS_MESSAGES[1].startswith("too many steps")
    r = el.equivalent_linearization(P, t_end=5.0, max_steps=10)
    assert not r.success and "too many steps" in r.message


def test_coefficient_hook_is_given_the_time():
    """``hook(t, coef)`` on the scipy path: the time of each evaluation, inside the run."""
    seen = []

    def hook(t, coef):
        seen.append(t)
        return coef

    r = el.equivalent_linearization(P, t_end=2.0, integrator="scipy", coefficient_hook=hook,
                                    rtol=1e-9, atol=1e-13)
    ref = el.equivalent_linearization(P, t_end=2.0, integrator="scipy", rtol=1e-9, atol=1e-13)
    assert r.success and len(seen) == r.n_rhs and 0.0 <= min(seen) and max(seen) == 2.0
    assert np.array_equal(r.covariances, ref.covariances)


# --- validation ---------------------------------------------------------------------------------
def test_bad_inputs_raise():
    with pytest.raises(ParameterError, match="route"):
        el.equivalent_linearization(P.replace(n_modes=2), route="closed_form")
    with pytest.raises(ParameterError, match="route"):
        el.equivalent_linearization(P, route="unscented")
    with pytest.raises(ParameterError, match="coefficient_hook"):
        el.equivalent_linearization(P, coefficient_hook=el.linear_coefficient_hook())
    with pytest.raises(ParameterError, match="rtol"):
        el.equivalent_linearization(P, rtol=0.0)
    with pytest.raises(ParameterError, match="rtol"):  # a bool is not a number
        el.equivalent_linearization(P, rtol=True)
    with pytest.raises(ParameterError, match="atol"):  # nor is a string
        el.equivalent_linearization(P, atol="1e-10")
    with pytest.raises(ParameterError, match="max_steps"):
        el.equivalent_linearization(P, max_steps=0)
    assert el.equivalent_linearization(P, t_end=1.0, rtol=np.float64(1e-7)).success
    with pytest.raises(ParameterError, match="times"):
        el.equivalent_linearization(P, times=[0.5, 1.0])
    with pytest.raises(ParameterError, match="finite, strictly increasing"):
        el.equivalent_linearization(P, times=[0.0, np.nan, 1.0])  # NaN compares false
    with pytest.raises(ParameterError, match="dim = True"):
        gaussian.unit_rule(True)
    with pytest.raises(KeyError, match="'q7'"):
        el.equivalent_linearization(P, t_end=1.0).mean("q7")
    with pytest.raises(ParameterError, match="closed_form"):
        el.linearized_drift(np.zeros(model.n_coefficients(2)), np.zeros(9), np.zeros((9, 9)))


def test_compiled_caches_are_stamped_with_model_source():
    """Numba keys its disk cache on el_kernels.py alone; the stamp must also cover the
    files compiled into the drivers, or an edit to model.py would run stale machine code."""
    import hashlib
    from pathlib import Path

    from building_sway import profile
    from building_sway.moments import el_kernels

    el.equivalent_linearization(P, t_end=1.0)
    h = hashlib.sha256()
    for mod in (model, profile, gaussian, ode, el_kernels):
        h.update(Path(mod.__file__).read_bytes())
    for fn in (el._run_closed, el._run_cubature):
        assert fn._cache._cache_file._source_stamp == h.digest()


def test_other_compiled_kernels_are_stamped_with_model_source():
    """The same guard for the deterministic right-hand side and the Monte Carlo kernels."""
    import hashlib
    from pathlib import Path

    from building_sway import deterministic
    from building_sway.montecarlo import engine as montecarlo

    deterministic.solve_deterministic(P, t_end=0.5)
    montecarlo.run_montecarlo(P, n_samples=2, seed=0, t_end=1.0, progress=False)
    for mod, fns in ((deterministic, (deterministic._rhs,)),
                     (montecarlo, (montecarlo._kernel_n1, montecarlo._kernel_any))):
        h = hashlib.sha256()
        for m in (model, mod):
            h.update(Path(m.__file__).read_bytes())
        for fn in fns:
            assert fn._cache._cache_file._source_stamp == h.digest()
