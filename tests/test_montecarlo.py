"""Tests of the Monte Carlo engine (building_sway.montecarlo.engine) against exact answers.

Every statistical comparison uses a fixed seed and a tolerance of 4 standard errors of the
Monte Carlo estimate (se_mean, se_variance), at a handful of times, so the tests are
deterministic and would fail by chance with probability ~1e-4 per comparison for a new seed.
"""

from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np
import pytest
import scipy.linalg
from numpy.testing import assert_allclose
from scipy.integrate import quad

from building_sway import model, sway
from building_sway.montecarlo import engine as mc
from building_sway.errors import ParameterError
from building_sway.params import Parameters

K_SE = 4.0  # tolerance in standard errors


def _within_k_se(estimate, exact, se, what):
    dev = np.abs(np.asarray(estimate) - np.asarray(exact))
    bound = K_SE * np.asarray(se) + 1e-14 * np.maximum(1.0, np.abs(exact))
    worst = np.unravel_index(np.argmax(dev / bound), dev.shape) if dev.ndim else ()
    assert np.all(dev <= bound), (f"{what}: |MC - exact| = {dev[worst]:.3g} > {K_SE} SE "
                                  f"= {bound[worst]:.3g} at index {worst}")


# --- input validation ---------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, name", [
    (dict(n_samples=0), "n_samples"),
    (dict(n_samples=2.5), "n_samples"),
    (dict(dt=0.0), "dt"),
    (dict(dt=-0.01), "dt"),
    (dict(dt=float("nan")), "dt"),
    (dict(dt=float("inf")), "dt"),
    (dict(n_samples=1), "n_samples"),  # no variance from one sample (was NaN, exit 0)
    (dict(seed=-1), "seed"),
    (dict(seed=1.5), "seed"),
    (dict(seed="7"), "seed"),
    (dict(seed=True), "seed"),
    (dict(dt_output=0.05), "dt_output"),  # 0.05 s is not a multiple of 1/28 s
    (dict(dt_output=-1.0), "dt_output"),
    (dict(dt=0.03, t_end=1.0), "t_end"),
    (dict(n_threads=0), "n_threads"),
    (dict(block_size=0), "block_size"),
])
def test_bad_input_raises_parameter_error_naming_the_argument(kwargs, name):
    with pytest.raises(ParameterError, match=rf"^{name} = .* is invalid.*; valid range: "):
        mc.run_montecarlo(**{"n_samples": 4, "t_end": 1.0, **kwargs})


def test_coefficient_hook_with_wrong_shape_is_rejected():
    with pytest.raises(ParameterError, match="coefficient_hook"):
        mc.run_montecarlo(n_samples=2, t_end=1.0, coefficient_hook=lambda t, c: c[:, :2])


# --- reproducibility and chunking ---------------------------------------------------------
P0 = Parameters()
SMALL = mc.MonteCarloSettings(t_end=3.0, block_size=16)  # 84 steps, blocks of 16 samples
N_SMALL = 70  # 5 blocks, the last one with 6 samples


def _small_result(chunks, order=None, n_threads=1):
    parts = [mc.run_chunk(P0, chunk, seed=11, n_samples=N_SMALL, settings=SMALL,
                          n_threads=n_threads) for chunk in chunks]
    total = mc.ChunkResult()
    for i in (order or range(len(parts))):
        total.merge(parts[i])
    return mc.ensemble_statistics(total, mc.building_system(P0, SMALL), params=P0, seed=11,
                                  n_samples=N_SMALL)


def _assert_identical(a, b):
    for field in ("means", "variances", "se_means", "se_variances"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field


def test_chunks_and_threads_give_bit_identical_statistics():
    ref = mc.run_montecarlo(P0, n_samples=N_SMALL, seed=11, t_end=3.0, block_size=16,
                            n_threads=1, progress=False)
    assert ref.success and ref.n_samples == N_SMALL
    _assert_identical(ref, mc.run_montecarlo(P0, n_samples=N_SMALL, seed=11, t_end=3.0,
                                             block_size=16, n_threads=2, progress=False))
    for chunks, order in (([range(5)], None), ([[0, 1], [2, 3, 4]], None),
                          ([[3, 4], [0], [1, 2]], [2, 0, 1]), ([[k] for k in range(5)], None)):
        _assert_identical(ref, _small_result(chunks, order))
    _assert_identical(ref, _small_result([[4, 0, 2], [3, 1]], n_threads=2))


def test_seed_blocks_do_not_depend_on_the_ensemble_size():
    a = mc.run_chunk(P0, [0], seed=11, n_samples=16, settings=SMALL).moments.result()
    b = mc.run_chunk(P0, [0], seed=11, n_samples=1000, settings=SMALL).moments.result()
    assert np.array_equal(a.mean, b.mean) and np.array_equal(a.variance, b.variance)
    c = mc.run_chunk(P0, [0], seed=12, n_samples=16, settings=SMALL).moments.result()
    assert not np.array_equal(a.mean[1:], c.mean[1:])


def test_run_chunk_rejects_blocks_outside_the_ensemble():
    with pytest.raises(ParameterError, match="blocks"):
        mc.run_chunk(P0, [5], seed=1, n_samples=N_SMALL, settings=SMALL)


def test_progress_callback_and_result_layout():
    calls = []
    res = mc.run_montecarlo(P0, n_samples=40, seed=2, t_end=1.0, block_size=16,
                            dt_output=2 * mc.DEFAULT_DT, progress=lambda d, t: calls.append((d, t)))
    assert calls == [(16, 40), (32, 40), (40, 40)]
    assert res.labels == tuple(model.state_labels(1))
    assert res.means.shape == (15, 7) and res.times.shape == (15,)
    assert_allclose(res.times, np.arange(15) * 2 / 28, rtol=0.0, atol=1e-15)
    # the start is deterministic: rope and car at rest, filter at sway.initial_state
    assert_allclose(res.means[0], np.r_[np.zeros(4), sway.initial_state(P0.sway)], rtol=0.0,
                    atol=0.0)
    assert_allclose(res.variances[0], 0.0, rtol=0.0, atol=0.0)
    assert set(res.to_columns()) >= {"t", "mean_q1", "var_uM", "se_mean_v0", "se_var_X"}


def test_progress_bar_can_be_forced(capsys):
    res = mc.run_montecarlo(P0, n_samples=4, seed=2, t_end=1.0, progress=True)
    assert res.success


def test_generic_kernel_equals_the_specialised_one():
    system = mc.building_system(P0, SMALL)
    fast = mc.simulate_blocks(system, [0, 1], seed=3, n_samples=32).moments.result()
    slow = mc.simulate_blocks(dataclasses.replace(system, kernel=mc._kernel_any), [0, 1],
                              seed=3, n_samples=32).moments.result()
    assert_allclose(slow.mean, fast.mean, rtol=1e-13, atol=1e-15)
    assert_allclose(slow.variance, fast.variance, rtol=1e-12, atol=1e-16)


def test_several_modes_run():
    params = P0.replace(n_modes=2)
    res = mc.run_montecarlo(params, n_samples=8, seed=1, t_end=2.0, progress=False)
    assert res.success and res.means.shape == (57, 9)
    assert np.all(np.isfinite(res.variances))


# --- divergence and instability -----------------------------------------------------------
def test_step_beyond_rk4_stability_is_rejected():
    # the paper's 0.05 s and 0.1 s steps: omega_M dt = 3.2 and 6.3 at L0 = 7.5 m (limit 2.83)
    for dt in (0.05, 0.1):
        with pytest.raises(ParameterError, match=r"^dt = .* s is invalid \(RK4 is unstable"):
            mc.run_montecarlo(P0, n_samples=2, dt=dt, t_end=1.0)


def test_diverging_samples_are_reported_with_time_and_sample():
    # a negative car stiffness omega_M^2 = -1e4 1/s^2 makes u_M grow like exp(100 t); through
    # the rope's cubic terms the state overflows within a fraction of a second
    km = model.coefficient_offsets(1)[10]

    def unstable(t, coef):
        coef[..., km] = -1e4
        return coef

    res = mc.run_montecarlo(P0, n_samples=10, seed=1, t_end=12.0, block_size=4,
                            coefficient_hook=unstable, progress=False)
    assert not res.success
    assert res.n_diverged == 10
    assert "10 of 10 samples diverged (non-finite state); the first at t = " in res.message
    t_bad = float(res.message.split("t = ")[1].split(" s")[0])
    assert 0.0 < t_bad < 12.0
    assert " in sample " in res.message
    assert np.all(np.isfinite(res.means[res.times < t_bad]))
    assert not np.all(np.isfinite(res.means[-1]))


# --- same noise paths at a finer step -----------------------------------------------------
def test_refined_run_sees_the_same_filter_paths():
    acc = mc.step_accuracy(P0, n_samples=32, seed=4, refine=2, t_end=60.0, n_threads=1)
    coarse, fine = acc.coarse, acc.fine
    f = slice(4, 7)  # v0, v0_dot, X: sampled exactly, identical paths
    assert np.array_equal(coarse.means[:, f], fine.means[:, f])
    assert np.array_equal(coarse.variances[:, f], fine.variances[:, f])
    assert_allclose(acc.variance_error[f], 0.0, rtol=0.0, atol=0.0)
    # the mechanical states differ by the step error only: 1.6e-3 of the curves' peaks here
    # (32 samples and refine = 2; the benchmark's 1000 samples and refine = 8 give ~3e-4)
    assert 0.0 < acc.mc_rel_accuracy < 5e-3


# --- exact answers --------------------------------------------------------------------------
def _frozen_linear(params, length):
    """Coefficients at a fixed rope length (V = a = 0) with the non-linear blocks zeroed:
    KAP (cubic), GAM (u_M coupling), EPS (v0^2 stiffening), ETA (q^2 car forcing),
    RHO (v0^2 car forcing). Then Eq. (3.4) is the linear dY = B Y dt + d dW."""
    n = params.rope.n_modes
    alpha = sway.filter_alpha(params.sway)
    c = model.coefficients(params, length, 0.0, 0.0, filter_alpha=alpha)
    D, S, KAP, GAM, EPS, B0, B1, B2, ETA, CM, KM, RHO, F1, F2, ALPHA = model.coefficient_offsets(n)
    for start, size in ((KAP, n * n), (GAM, n), (EPS, n), (ETA, n), (RHO, 1)):
        c[start:start + size] = 0.0
    return c, lambda t, coef: np.broadcast_to(c, coef.shape).copy()


def _exact_linear_moments(B, d, y0, step, n_out):
    """Mean and covariance of dY = B Y dt + d dW at k * step (Van Loan for one step, then the
    exact recursion m <- Phi m, P <- Phi P Phi^T + Qd)."""
    k = B.shape[0]
    blk = np.zeros((2 * k, 2 * k))
    blk[:k, :k] = -B
    blk[:k, k:] = np.outer(d, d)
    blk[k:, k:] = B.T
    F = scipy.linalg.expm(blk * step)
    phi = F[k:, k:].T
    qd = phi @ F[:k, k:]
    means, covs = [y0], [np.zeros((k, k))]
    for _ in range(n_out - 1):
        means.append(phi @ means[-1])
        covs.append(phi @ covs[-1] @ phi.T + 0.5 * (qd + qd.T))
    return np.array(means), np.array(covs)


def test_linear_limit_matches_exact_moments():
    params = P0
    length = 132.85  # omega_1 = Omega0: the resonant rope of MODEL.md section 3
    c, hook = _frozen_linear(params, length)
    y0 = np.r_[np.zeros(4), sway.initial_state(params.sway)]
    B = model.jacobian(y0, c)
    rng = np.random.default_rng(0)
    y = rng.standard_normal(7)
    assert_allclose(model.drift(y, c), B @ y, rtol=1e-12, atol=1e-12)  # truly linear
    d = model.diffusion(1, sway.filter_alpha(params.sway), params.sway.spectral_level)
    res = mc.run_montecarlo(params, n_samples=4000, seed=21, t_end=20.0, dt_output=2.5,
                            coefficient_hook=hook, progress=False)
    assert res.success
    mean, cov = _exact_linear_moments(B, d, y0, 2.5, len(res.times))
    var = np.einsum("tii->ti", cov)
    assert var[-1, 0] > 10 * var[1, 0]  # the resonant rope mode builds up
    _within_k_se(res.means[1:], mean[1:], res.se_means[1:], "linear mean")
    _within_k_se(res.variances[1:], var[1:], res.se_variances[1:], "linear variance")


def test_filter_statistics_of_the_papers_case_are_exact():
    params = P0  # zeta_f = 0.01
    res = mc.run_montecarlo(params, n_samples=2000, seed=8, dt_output=5.0, progress=False)
    assert res.success
    t = res.times[1:]
    mean, cov = sway.mean_and_covariance(params.sway, t)
    f = slice(4, 7)  # v0, v0_dot, X
    _within_k_se(res.means[1:, f], mean, res.se_means[1:, f], "filter mean")
    _within_k_se(res.variances[1:, f], np.einsum("tii->ti", cov), res.se_variances[1:, f],
                 "filter variance")
    assert res.variances[-1, 4] > 0.6 * 0.045  # Var[v0] heads for A0^2/2 = 0.045 m^2 (Eq. 3.3)


# --- Duffing oscillator through the same scheme --------------------------------------------
# x'' + c x' + w0^2 (x + eps x^3) = sqrt(2 pi S0) xi is written as the ODE x' = w + z,
# w' = -c w - w0^2 (x + eps x^3), driven by the Ornstein-Uhlenbeck input
# dz = -c z dt + sqrt(2 pi S0) dW (then x'' = w' + z' = -c x' - g(x) + sqrt(2 pi S0) xi):
# the structure the engine integrates (RK4 for x, exact sampling of the linear input z).
@numba.njit(inline="always")
def _duffing_drift(x, u, coef, out):
    out[0] = x[1] + u[0]
    out[1] = -coef[0] * x[1] - coef[1] * (x[0] + coef[2] * x[0] ** 3)
    return out


def _duffing_stationary_variance(beta_w2, eps):
    """Var[x] of p(x) ∝ exp(-beta G(x)), G = w0^2 (x^2/2 + eps x^4/4), beta = c/(pi S0):
    the stationary Fokker-Planck solution p(x, x') ∝ exp(-(c/(pi S0)) (x'^2/2 + G(x)))."""
    pot = lambda x: beta_w2 * (0.5 * x * x + 0.25 * eps * x ** 4)  # noqa: E731
    num = quad(lambda x: x * x * math.exp(-pot(x)), -np.inf, np.inf, epsabs=0, epsrel=1e-12)[0]
    den = quad(lambda x: math.exp(-pot(x)), -np.inf, np.inf, epsabs=0, epsrel=1e-12)[0]
    return num / den


@pytest.mark.slow
def test_duffing_oscillator_matches_stationary_fokker_planck_variance():
    w0, zeta, eps = 2.0, 0.2, 1.0
    c = 2 * zeta * w0
    s0 = c * w0 ** 2 / math.pi  # linear variance pi S0 / (c w0^2) = 1 m^2
    sigma = math.sqrt(2 * math.pi * s0)
    settings = mc.MonteCarloSettings(dt=0.02, t_end=30.0, output_every=250)  # output every 5 s
    hs = settings.dt / 2
    a = math.exp(-c * hs)
    system = mc.DrivenSystem(
        coef=np.broadcast_to(np.array([c, w0 ** 2, eps]), (settings.n_steps, 3, 3)).copy(),
        phi=np.diag([a, 0.0, 0.0]), lq=np.diag([sigma * math.sqrt((1 - a * a) / (2 * c)), 0, 0]),
        out_map=np.diag([1.0, 0.0, 0.0]), x0=np.zeros(2), z0=np.zeros(3), settings=settings,
        labels=("x", "w", "z", "unused1", "unused2"),
        kernel=mc.make_block_kernel(_duffing_drift, 2))
    n = 4000
    res = mc.simulate_blocks(system, range(-(-n // settings.block_size)), seed=99, n_samples=n,
                             n_threads=2).moments.result()
    assert res.count == n
    beta = c / (math.pi * s0)
    exact = _duffing_stationary_variance(beta * w0 ** 2, eps)
    late = slice(3, None)  # t = 15, 20, 25, 30 s: transient ~ exp(-c t) < 1e-5
    _within_k_se(res.variance[late, 0], exact, res.se_variance[late, 0], "Duffing Var[x]")
    _within_k_se(res.mean[late, 0], 0.0, res.se_mean[late, 0], "Duffing E[x]")
    # the test is sensitive: the linear oscillator's variance (1 m^2) is far outside
    assert np.all(np.abs(res.variance[late, 0] - 1.0) > 20 * res.se_variance[late, 0])
