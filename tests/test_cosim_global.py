"""Global error control (building_sway.cosim.extrapolation) on the linear test pair, whose
zero-order-hold co-simulation is a closed-form recursion for every step: the master's
extrapolated values and error estimates must equal Richardson's formulas applied to those
recursions, meet a tolerance on the exact continuous solution, and react to a wrong order,
discards, diverging chains and FMU errors."""

from __future__ import annotations

import re

import numpy as np
import pytest
import scipy.linalg

from building_sway.testing.linear_pair import LinearPair, write_pair_system
from building_sway.cosim.master import MasterConfig, run_cosim
from building_sway.cosim.system import load_system
from building_sway.errors import ParameterError
from test_cosim_helpers import probe_pair, small_fmus  # noqa: F401

pytestmark = pytest.mark.fmu

WEAK = LinearPair(a1=1.0, k1=0.5, a2=2.0, k2=-1.5)
STRONG = LinearPair(a1=1.0, k1=10.0, a2=1.0, k2=-10.0)
Z0 = (1.0, -0.5)
REC = ("lag1.y", "lag2.y")


@pytest.fixture(scope="module")
def weak_lags(small_fmus, tmp_path_factory):
    path = write_pair_system(tmp_path_factory.mktemp("global") / "weak.ssp", small_fmus["probe"],
                             WEAK, x0=Z0)
    with load_system(path) as system:
        yield system


def _global(step, t_end, tol, **kw):
    return MasterConfig(step=step, t_end=t_end, record=REC, error_control=tol,
                        error_estimate="global", **kw)


def _richardson(pair, z0, h, n, p=1, algorithm="jacobi", t_start=0.0):
    """R_h on the grid of 2h, from the closed-form recursions at h and 2h."""
    fine = pair.recursion(z0, h, n, algorithm, t_start=t_start)[::2]
    mid = pair.recursion(z0, 2 * h, n // 2, algorithm, t_start=t_start)
    return fine + (fine - mid) / (2 ** p - 1)


def _exact(pair, z0, times):
    return np.array([scipy.linalg.expm(pair.continuous_matrix * t) @ z0 for t in times])


@pytest.mark.parametrize("algorithm, record_every, t_start", [("jacobi", 1, 0.0),
                                                              ("gauss-seidel", 2, 0.5)])
def test_values_and_estimates_are_richardsons_formulas(weak_lags, algorithm, record_every,
                                                       t_start):
    """A tolerance every attempt meets: one attempt with h = step / 2; the recorded values
    are R_h = y_h + (y_h - y_2h) and the estimates |R_h - R_2h| / 3 (order 1), both from
    the closed-form recursions; FMU steps: h, 2h and 4h chains of both FMUs."""
    step, t_end = 0.1, t_start + 8.0
    res = run_cosim(weak_lags, _global(step, t_end, 1e9, algorithm=algorithm,
                                       record_every=record_every, t_start=t_start))
    assert res.success, res.message
    h, n = step / 2, round((t_end - t_start) / (step / 2))
    assert [a["step_s"] for a in res.attempts] == [h] and res.n_rejected == 0
    np.testing.assert_allclose(res.times, t_start + np.arange(0, n // 2 + 1, record_every)
                               * step, rtol=0, atol=1e-14)
    r_h = _richardson(WEAK, Z0, h, n, algorithm=algorithm, t_start=t_start)
    np.testing.assert_allclose(res.values(), r_h[::record_every], rtol=1e-13, atol=1e-15)
    r_2h = _richardson(WEAK, Z0, 2 * h, n // 2, algorithm=algorithm, t_start=t_start)
    est = np.abs(r_h[::2] - r_2h) / 3
    got = res.error_estimates
    np.testing.assert_allclose(got["time"], t_start + np.arange(1, n // 4 + 1) * 4 * h,
                               rtol=0, atol=1e-14)
    np.testing.assert_allclose(np.column_stack([got[c] for c in REC]), est[1:], rtol=1e-8,
                               atol=1e-15)
    assert res.n_fmu_steps == 2 * (n + n // 2 + n // 4)
    assert res.n_steps == n and res.min_step == pytest.approx(h, rel=1e-12)
    np.testing.assert_allclose(res.accepted_steps, np.column_stack(
        [t_start + np.arange(n) * h, np.full(n, h)]), rtol=0, atol=1e-13)


@pytest.mark.parametrize("t_end, record_every, h", [(1.0, 3, 0.05), (0.9, 1, 0.025)])
def test_the_end_is_recorded_and_odd_step_counts_start_finer(weak_lags, t_end, record_every,
                                                            h):
    """Like the fixed step, the last row is t_end even when record_every does not divide
    the steps; with an odd number of steps the first attempt takes h = step / 4 (4h must
    divide the run)."""
    res = run_cosim(weak_lags, _global(0.1, t_end, 1e9, record_every=record_every))
    fixed = run_cosim(weak_lags, MasterConfig(step=0.1, t_end=t_end, record=REC,
                                              record_every=record_every))
    assert res.success, res.message
    np.testing.assert_allclose(res.times, fixed.times, rtol=0, atol=1e-14)
    assert res.attempts[0]["step_s"] == pytest.approx(h)
    n = round(t_end / h)
    r_h = _richardson(WEAK, Z0, h, n)  # on the grid of 2h
    pick = np.round(res.times / (2 * h)).astype(int)
    np.testing.assert_allclose(res.values(), r_h[pick], rtol=1e-13, atol=1e-15)
    assert res.error_estimates["time"][-1] == pytest.approx(t_end)


def test_reaches_the_tolerance_with_fewer_steps_than_the_fixed_step(weak_lags):
    """Against the exact continuous solution: the repeated attempts end within tolerance,
    the estimate is within 10 % of the true error of the extrapolated values, and the
    fixed step of the same accuracy (closed form) needs more FMU steps than all attempts
    together."""
    step, t_end, tol = 0.1, 10.0, 1e-6
    res = run_cosim(weak_lags, _global(step, t_end, tol))
    assert res.success, res.message
    assert len(res.attempts) >= 2 and res.n_rejected == len(res.attempts) - 1
    assert "times the tolerance" in res.attempts[0]["why"]
    assert any("repeated with h / " in w for w in res.warnings)
    exact = _exact(WEAK, Z0, res.times)
    true_err = np.max(np.abs(res.values() - exact))
    assert true_err <= tol, true_err
    # the estimates (rows at the output points here, 4h < step) against the true error there
    rows = np.searchsorted(res.times, res.error_estimates["time"] - 1e-9)
    np.testing.assert_allclose(res.times[rows], res.error_estimates["time"], atol=1e-12)
    for j, c in enumerate(REC):
        at = np.abs(res.values()[rows, j] - exact[rows, j])
        assert np.max(res.error_estimates[c]) == pytest.approx(np.max(at), rel=0.1), c
    # the fixed step of that accuracy takes more than 3/2 of these FMU steps (two FMUs):
    # searched only up to that bound
    h, n = WEAK.coarsest_step_within(Z0, exact, step, true_err,
                                     max_steps=3 * res.n_fmu_steps // 2)
    assert res.n_fmu_steps < 2 * n / 3, (res.n_fmu_steps, 2 * n)


def test_a_wrong_order_is_measured_and_named(weak_lags):
    """error_order = 2 for a zero-order-hold pair (order 1): the differences of the chains
    shrink by 2, not 4, with h; after a repeat at h / 2 measuring the same, the run stops
    naming the measured order."""
    res = run_cosim(weak_lags, _global(0.1, 10.0, 1e-6, error_order=2))
    assert not res.success
    assert "the error does not behave as h^2 (error_order = 2)" in res.message
    found = re.search(r"measured orders ([-\d.]+) \(h = 0.05 s\), ([-\d.]+) \(h = 0.025 s\)",
                      res.message)
    assert found, res.message
    assert all(abs(float(o) - 1.0) < 0.2 for o in found.groups())  # the pair's order 1
    assert "set error_order = 1" in res.message
    assert len(res.attempts) == 2 and "not yet asymptotic" in res.attempts[0]["why"]


def test_an_unreachable_tolerance_stops_at_once(weak_lags):
    """tol 1e-12 with max_halvings = 4: the first attempt's estimate predicts a step far
    below the smallest one, 0.1 / 16 s, so the run stops after it, saying why and what step
    it would need (error ~ h^2: the step of the first attempt times (0.9 tol / E)^(1/2));
    the values of that attempt are kept."""
    res = run_cosim(weak_lags, _global(0.1, 4.0, 1e-12, max_halvings=4))
    assert not res.success
    found = re.search(r"tol = 1e-12 needs a step of about ([\d.e-]+) s, below the smallest "
                      r"step 0.00625 s \(max_halvings = 4\)", res.message)
    assert found, res.message
    worst = res.attempts[0]["max_error_over_tolerance"]
    assert float(found.group(1)) == pytest.approx(0.05 * (0.9 / worst) ** 0.5, rel=1e-2)
    assert float(found.group(1)) < 0.00625
    assert [a["step_s"] for a in res.attempts] == pytest.approx([0.05])
    assert res.t_reached == pytest.approx(4.0) and res.times[-1] == pytest.approx(4.0)
    # a tolerance the smallest step (8 times smaller) is predicted to just meet, although
    # the 0.9 tol aimed at would need a smaller one: tried with it
    ok = run_cosim(weak_lags, _global(0.1, 4.0, worst * 1e-12 / 61, max_halvings=4))
    assert [a["step_s"] for a in ok.attempts] == pytest.approx([0.05, 0.00625]), ok.attempts


def test_discarded_steps_halve_h(small_fmus, tmp_path):
    """lag2 refuses steps over 0.025 s: the attempts at h = 0.05, 0.025, 0.0125 s fail (a
    chain of 4h > 0.025 s) and h = 0.00625 s gives Richardson's values of that step."""
    with probe_pair(small_fmus, tmp_path, "probe", max_step=0.025) as system:
        res = run_cosim(system, _global(0.1, 1.0, 1e9))
    assert res.success, res.message
    assert [a["step_s"] for a in res.attempts] == pytest.approx([0.05, 0.025, 0.0125, 0.00625])
    assert all("fmi2Discard" in a["why"] for a in res.attempts[:3])
    pair = LinearPair(a1=1.0, k1=0.5, a2=2.0, k2=-1.5)
    ref = _richardson(pair, (1.0, 0.0), 0.00625, 160)[::8]
    np.testing.assert_allclose(res.values(), ref, rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("limit", [5.0, 1e3, 1e10])
@pytest.mark.slow
def test_diverging_coarse_chains_refine_until_stable(small_fmus, tmp_path, limit):
    """Jacobi on the strong pair is stable only for h < 0.0200007 s, and the first h is
    0.1 s: h is halved while chains pass the output limit disagreeing (a coupling
    instability, not the system's) and while the order measured on chains still growing is
    far from 1 but approaching it (15.7, 5.7, 1.6 in a row with the limit 1e10: not a
    reason to stop). Whatever the limit, the result then meets the tolerance on the exact
    solution."""
    path = write_pair_system(tmp_path / "strong.ssp", small_fmus["probe"], STRONG, x0=(1.0, 0.0))
    with load_system(path) as system:
        res = run_cosim(system, _global(0.2, 10.0, 1e-4, output_limit=limit))
    assert res.success, res.message
    why = [a.get("why", "") for a in res.attempts]
    assert "diverged at t = " in why[0] and "h chain" in why[0], why
    if limit == 1e10:
        assert sum("not yet asymptotic" in w for w in why) == 3, why
    assert 4 * res.min_step < STRONG.largest_stable_step()
    true_err = np.max(np.abs(res.values() - _exact(STRONG, (1.0, 0.0), res.times)))
    assert true_err <= 1e-4, true_err


@pytest.mark.parametrize("record_every", [1, 50])
def test_a_diverging_system_stops_the_run(small_fmus, tmp_path, record_every):
    """Positive feedback (k1 k2 > a1 a2: the continuous system grows as e^t, passing 1000
    at t = ln(2000) = 7.6 s): the extrapolated value passes the output limit first (7.8 s;
    the chains, less accurate, at 8.0-9.2 s) while the h and 2h chains agree within 50 %,
    so the run stops in its first attempt instead of halving, naming the output, with
    nothing recorded past the last completed period. Recording every 5 s only, no
    extrapolated value is checked before the h chain itself passes the limit (8.0 s)."""
    unstable = LinearPair(a1=1.0, k1=2.0, a2=1.0, k2=2.0)
    assert not unstable.continuous_stable
    path = write_pair_system(tmp_path / "unstable.ssp", small_fmus["probe"], unstable,
                             x0=(1.0, 0.0))
    with load_system(path) as system:
        res = run_cosim(system, _global(0.1, 20.0, 1e-3, output_limit=1e3,
                                        record_every=record_every))
    assert not res.success
    assert ("the extrapolation of" in res.message) is (record_every == 1), res.message
    assert "diverged at t = " in res.message and "exceeds output_limit = 1000" in res.message
    assert "the system itself grows, a smaller step would not help" in res.message
    assert 7.0 < res.t_reached <= 8.0 and res.times[-1] < res.t_reached
    assert np.max(np.abs(res.values())) <= 1e3
    assert res.attempts == ()


def test_fmu_error_stops_the_run(small_fmus, tmp_path):
    """fmi2Error in the 2h chain's step [0.5, 0.6] s: the run stops naming it; the values
    recorded are those of the periods of 4h = 0.2 s completed by all chains."""
    with probe_pair(small_fmus, tmp_path, fail_time=0.55, fail_status=3) as system:
        res = run_cosim(system, _global(0.1, 2.0, 1e-3))
    assert not res.success
    assert "component 'lag2' returned fmi2Error in fmi2DoStep at t = 0.5 s" in res.message
    assert "failing on purpose" in res.message
    assert res.times[-1] == pytest.approx(0.4, abs=1e-15)


@pytest.mark.parametrize("kwargs, match", [
    (dict(error_estimate="adjoint"), "error_estimate = 'adjoint' is invalid"),
    (dict(max_halvings=1), r"max_halvings = 1 is invalid.*\[2, 30\] with global error control"),
])
def test_config_validation(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        MasterConfig(step=0.1, t_end=1.0, error_control=1e-3,
                     **{"error_estimate": "global", **kwargs})


def test_global_needs_a_tolerance():
    with pytest.raises(ParameterError, match="error_estimate = 'global' needs error_control"):
        MasterConfig(step=0.1, t_end=1.0, error_estimate="global")
