"""Tests of the streaming ensemble statistics (building_sway.montecarlo.stats)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from numpy.testing import assert_allclose

from building_sway.montecarlo.stats import EnsembleStatistics, PairwiseReduction, RunningMoments


def _data(n=1000, n_times=6, n_states=3, seed=7):
    rng = np.random.default_rng(seed)
    # offsets far from zero and skewed samples: a hard case for one-pass formulas
    base = 100.0 + np.arange(n_times * n_states).reshape(n_times, n_states)
    return base + rng.gamma(2.0, 0.3, size=(n, n_times, n_states))


def _numpy_moments(y):
    mean = y.mean(axis=0)
    d = y - mean
    return mean, y.var(axis=0, ddof=1), (d ** 3).sum(axis=0), (d ** 4).sum(axis=0)


def _assert_matches_numpy(rm, y, rtol=1e-12):
    mean, var, m3, m4 = _numpy_moments(y)
    assert rm.count == y.shape[0]
    _, rm3, rm4 = rm.central_sums
    assert_allclose(rm.mean, mean, rtol=rtol, atol=0.0)
    assert_allclose(rm.variance, var, rtol=rtol, atol=0.0)
    assert_allclose(rm3, m3, rtol=1e-10, atol=1e-12 * np.abs(m3).max())  # M3 ~ 0: cancellation
    assert_allclose(rm4, m4, rtol=rtol, atol=0.0)


def test_streaming_batches_equal_numpy():
    y = _data()
    rm = RunningMoments(*y.shape[1:])
    for a, b in ((0, 1), (1, 2), (2, 50), (50, 333), (333, 334), (334, 1000)):
        rm.update(y[a:b])
    _assert_matches_numpy(rm, y)


def test_single_samples_equal_numpy():
    y = _data(n=200)
    rm = RunningMoments(*y.shape[1:])
    for i in range(y.shape[0]):
        rm.update(y[i:i + 1])
    _assert_matches_numpy(rm, y)


def test_merge_in_any_order_equals_one_pass():
    y = _data()
    edges = (0, 100, 101, 600, 1000)
    parts = [RunningMoments.from_samples(y[a:b]) for a, b in zip(edges, edges[1:])]
    one_pass = RunningMoments.from_samples(y)
    for order in itertools.permutations(range(len(parts))):
        acc = RunningMoments(*y.shape[1:])
        for i in order:
            acc.merge(parts[i])
        for got, want in zip((acc.mean, acc.variance, *acc.central_sums[1:]),
                             (one_pass.mean, one_pass.variance, *one_pass.central_sums[1:])):
            assert_allclose(got, want, rtol=1e-10, atol=1e-12 * np.abs(want).max())
    # merging an empty accumulator changes nothing
    before = one_pass.mean
    one_pass.merge(RunningMoments(*y.shape[1:]))
    assert np.array_equal(one_pass.mean, before)


def test_shifted_power_sums_equal_two_pass():
    y = _data(n=64)
    shift = y[0]
    d = y - shift
    sums = [np.sum(d ** p, axis=0) for p in (1, 2, 3, 4)]
    rm = RunningMoments.from_shifted_sums(64, shift, *sums)
    _assert_matches_numpy(rm, y, rtol=1e-11)


def test_standard_errors_follow_their_formulas():
    y = _data(n=500)
    rm = RunningMoments.from_samples(y)
    n = y.shape[0]
    mean, var, _, m4sum = _numpy_moments(y)
    assert_allclose(rm.se_mean, np.sqrt(var / n), rtol=1e-12, atol=0.0)
    want = np.sqrt((m4sum / n - (n - 3) / (n - 1) * var ** 2) / n)
    assert_allclose(rm.se_variance, want, rtol=1e-12, atol=0.0)


def test_se_variance_of_gaussian_data_is_near_the_normal_theory_value():
    # for a Gaussian, Var[s^2] = 2 sigma^4 / (n - 1). The plug-in se_variance has a relative
    # standard error of about sqrt(96)/(2 * 2 sqrt(n)) ~ 2.4/sqrt(n) = 1.7 % for n = 20000
    # (from Var[m4] ~ (mu8 - mu4^2)/n = 96 sigma^8/n): 10 % is about 6 of those standard errors
    rng = np.random.default_rng(3)
    y = rng.standard_normal((20000, 2, 2)) * 2.0
    rm = RunningMoments.from_samples(y)
    assert_allclose(rm.se_variance, np.sqrt(2 * 16.0 / (20000 - 1)), rtol=0.1, atol=0.0)


def test_degenerate_counts_give_nan_not_errors():
    rm = RunningMoments(2, 2)
    assert np.all(np.isnan(rm.variance)) and np.all(np.isnan(rm.se_mean))
    rm.update(np.ones((1, 2, 2)))
    assert np.all(np.isnan(rm.variance)) and np.all(np.isnan(rm.se_variance))
    rm.update(np.ones((1, 2, 2)))
    assert_allclose(rm.variance, 0.0, rtol=0.0, atol=0.0)
    assert_allclose(rm.se_variance, 0.0, rtol=0.0, atol=0.0)


def test_shape_mismatch_is_rejected():
    with pytest.raises(ValueError, match="shape"):
        RunningMoments(2, 3).merge(RunningMoments(3, 2))
    with pytest.raises(ValueError, match="n_batch"):
        RunningMoments(2, 3).update(np.zeros((2, 3)))


def test_memory_does_not_grow_with_samples():
    rm = RunningMoments(4, 2)
    arrays = (rm._mean, rm._m2, rm._m3, rm._m4)
    rng = np.random.default_rng(0)
    for _ in range(50):
        rm.update(rng.standard_normal((100, 4, 2)))
    assert rm.count == 5000
    assert all(a is b for a, b in zip(arrays, (rm._mean, rm._m2, rm._m3, rm._m4)))


# --- deterministic pairwise reduction -----------------------------------------------------
def _blocks(n_blocks=13, size=10):
    y = _data(n=n_blocks * size)
    return y, [RunningMoments.from_samples(y[k * size:(k + 1) * size]) for k in range(n_blocks)]


def _reduce(chunks, blocks, order=None):
    parts = []
    for chunk in chunks:
        red = PairwiseReduction()
        for k in chunk:
            red.add(k, blocks[k])
        parts.append(red)
    total = PairwiseReduction()
    for i in (order or range(len(parts))):
        total.merge(parts[i])
    return total.result()


def test_pairwise_reduction_is_bit_identical_for_any_chunking():
    y, blocks = _blocks()
    ref = _reduce([range(13)], blocks)
    chunkings = [
        [range(0, 5), range(5, 13)],
        [range(0, 1), range(1, 2), range(2, 9), range(9, 13)],
        [[k] for k in range(13)],
        [range(7, 13), range(0, 7)],
    ]
    for chunks in chunkings:
        for order in (None, list(reversed(range(len(chunks))))):
            got = _reduce(chunks, blocks, order)
            assert got.count == ref.count
            for a, b in zip((got.mean, *got.central_sums), (ref.mean, *ref.central_sums)):
                assert np.array_equal(a, b)
    # out-of-order insertion of single blocks too
    red = PairwiseReduction()
    for k in (12, 3, 0, 7, 1, 2, 11, 4, 6, 5, 10, 9, 8):
        red.add(k, blocks[k])
    got = red.result()
    assert np.array_equal(got.mean, ref.mean) and np.array_equal(got.variance, ref.variance)
    _assert_matches_numpy(ref, y)


def test_pairwise_reduction_keeps_few_nodes_and_rejects_overlaps_and_gaps():
    _, blocks = _blocks(n_blocks=13)
    red = PairwiseReduction()
    for k in range(13):
        red.add(k, blocks[k])
    assert red.block_ranges == [(0, 8), (8, 12), (12, 13)]  # 13 = 8 + 4 + 1
    assert red.n_blocks == 13
    with pytest.raises(ValueError, match="overlap"):
        red.add(3, blocks[3])
    gap = PairwiseReduction().add(0, blocks[0]).add(2, blocks[2])
    with pytest.raises(ValueError, match="missing"):
        gap.result()
    with pytest.raises(ValueError, match="no blocks"):
        PairwiseReduction().result()


def test_pairwise_reduction_round_trips_through_its_nodes():
    _, blocks = _blocks(n_blocks=13)
    red = PairwiseReduction()
    for k in range(3, 13):  # blocks 3..12: several nodes of different levels
        red.add(k, blocks[k])
    keys = [key for key, _ in red.nodes()]
    assert keys == sorted(keys) and len(keys) > 1
    copy = PairwiseReduction.from_nodes(red.nodes())
    assert copy.block_ranges == red.block_ranges
    for k in range(3):  # completing both gives the one-pass tree's bits
        red.add(k, blocks[k])
        copy.add(k, blocks[k])
    ref = _reduce([range(13)], blocks)
    for got in (red.result(), copy.result()):
        for a, b in zip((got.mean, *got.central_sums), (ref.mean, *ref.central_sums)):
            assert np.array_equal(a, b)
    with pytest.raises(ValueError, match="overlap"):
        PairwiseReduction.from_nodes([((1, 0), blocks[0]), ((0, 1), blocks[1])])


def test_add_does_not_modify_the_callers_moments():
    _, blocks = _blocks(n_blocks=2)
    before = blocks[0].mean
    PairwiseReduction().add(0, blocks[0]).add(1, blocks[1]).result()
    assert np.array_equal(blocks[0].mean, before)


# --- result container ---------------------------------------------------------------------
def test_ensemble_statistics_columns():
    y = _data(n=50, n_times=4, n_states=2)
    rm = RunningMoments.from_samples(y)
    res = EnsembleStatistics.from_moments(rm, np.arange(4) * 0.5, ("q1", "uM"), seed=3,
                                          block_size=64, dt=0.5, params=None, success=True,
                                          message="ok")
    cols = res.to_columns()
    assert list(cols) == ["t", "mean_q1", "mean_uM", "var_q1", "var_uM", "se_mean_q1",
                          "se_mean_uM", "se_var_q1", "se_var_uM"]
    assert_allclose(cols["var_uM"], y[:, :, 1].var(axis=0, ddof=1), rtol=1e-12, atol=0.0)
    assert_allclose(cols["se_mean_q1"], rm.se_mean[:, 0], rtol=0.0, atol=0.0)
    assert res.index("uM") == 1
    with pytest.raises(KeyError, match="no .v0. in this result; labels: q1, uM"):
        res.index("v0")
    with pytest.raises(AttributeError):
        res.n_samples = 3  # frozen
