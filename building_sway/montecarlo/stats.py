"""Streaming, mergeable per-time ensemble statistics (mean, variance, their standard errors).

A Monte Carlo run (Eqs. 3.4-3.6) produces, per output time and state, a stream of samples.
:class:`RunningMoments` keeps only the count, the mean and the central moment sums
M2, M3, M4 per (time, state), so its memory does not grow with the number of samples.
Batches and partial results are combined with the exact pairwise formulas of Chan, Golub &
LeVeque (1979) and Pebay (2008, "Formulas for robust, one-pass parallel computation of
covariances and arbitrary-order statistical moments", Sandia SAND2008-6212).

Those formulas are exact in exact arithmetic, but floating-point addition is not associative:
``(a + b) + c`` and ``a + (b + c)`` differ in the last bits. :class:`PairwiseReduction` makes
a chunked computation *bit-identical* however the blocks are grouped: block k is a leaf of a
fixed binary tree over the block indices, every inner node is the merge of its two children,
and the final result folds the tree's maximal complete subtrees from left to right. Any
grouping of blocks into chunks (threads, Dask tasks) yields the same nodes, hence the same bits.

:class:`EnsembleStatistics` is the frozen result of a Monte Carlo run.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..results import StatisticsResult

__all__ = ["RunningMoments", "PairwiseReduction", "EnsembleStatistics"]


class RunningMoments:
    """Count, mean and central moment sums M2..M4 per output time and state.

    For samples y_i (i = 1..n) at one (time, state): mean = (1/n) sum y_i and
    M_p = sum (y_i - mean)^p, p = 2, 3, 4. Arrays have shape ``(n_times, n_states)``;
    the count is common to all entries.

    Parameters
    ----------
    n_times, n_states : int
        Shape of the statistics arrays.
    """

    def __init__(self, n_times: int, n_states: int):
        shape = (int(n_times), int(n_states))
        self.count = 0
        self._mean = np.zeros(shape)
        self._m2 = np.zeros(shape)
        self._m3 = np.zeros(shape)
        self._m4 = np.zeros(shape)

    # --- construction -------------------------------------------------------------------
    @classmethod
    def from_arrays(cls, count: int, mean, m2, m3, m4) -> "RunningMoments":
        """From a count and arrays (copied) of mean and central sums M2, M3, M4."""
        mean = np.asarray(mean, dtype=float)
        out = cls(*mean.shape)
        out.count = int(count)
        out._mean[...] = mean
        out._m2[...] = m2
        out._m3[...] = m3
        out._m4[...] = m4
        return out

    @classmethod
    def from_samples(cls, batch) -> "RunningMoments":
        """Two-pass statistics of a batch of shape ``(n_batch, n_times, n_states)``."""
        batch = np.asarray(batch, dtype=float)
        if batch.ndim != 3:
            raise ValueError(f"batch has shape {batch.shape}; "
                             "expected (n_batch, n_times, n_states)")
        mean = batch.mean(axis=0)
        d = batch - mean
        d2 = d * d
        return cls.from_arrays(batch.shape[0], mean, d2.sum(axis=0), (d2 * d).sum(axis=0),
                               (d2 * d2).sum(axis=0))

    @classmethod
    def from_shifted_sums(cls, count: int, shift, s1, s2, s3, s4) -> "RunningMoments":
        """From power sums S_p = sum (y_i - c)^p about a shift c (any value near the data,
        e.g. one of the samples, which keeps the cancellation below a few digits)::

            mean = c + S1/n,  M2 = S2 - S1^2/n,  M3 = S3 - 3 S1 S2/n + 2 S1^3/n^2,
            M4 = S4 - 4 S1 S3/n + 6 S1^2 S2/n^2 - 3 S1^4/n^3.
        """
        n = float(count)
        s1, s2, s3, s4 = (np.asarray(s, dtype=float) for s in (s1, s2, s3, s4))
        with np.errstate(over="ignore", invalid="ignore"):  # non-finite samples stay non-finite
            a = s1 / n  # mean - c
            m2 = s2 - s1 * a
            m3 = s3 - 3.0 * a * s2 + 2.0 * a * a * s1
            m4 = s4 - 4.0 * a * s3 + 6.0 * a * a * s2 - 3.0 * a * a * a * s1
        return cls.from_arrays(count, np.asarray(shift, dtype=float) + a, m2, m3, m4)

    def copy(self) -> "RunningMoments":
        """An independent copy."""
        return RunningMoments.from_arrays(self.count, self._mean, self._m2, self._m3, self._m4)

    # --- updates ------------------------------------------------------------------------
    def update(self, batch) -> "RunningMoments":
        """Add a batch of samples ``(n_batch, n_times, n_states)`` (in place; returns self)."""
        return self.merge(RunningMoments.from_samples(batch))

    def merge(self, other: "RunningMoments") -> "RunningMoments":
        """Add the samples summarised by ``other`` (in place; returns self).

        With n = na + nb, delta = mean_b - mean_a (Pebay 2008, Eqs. 2.1-2.3 for p <= 4)::

            mean = mean_a + delta nb / n
            M2 = M2a + M2b + delta^2 na nb / n
            M3 = M3a + M3b + delta^3 na nb (na - nb) / n^2 + 3 delta (na M2b - nb M2a) / n
            M4 = M4a + M4b + delta^4 na nb (na^2 - na nb + nb^2) / n^3
                 + 6 delta^2 (na^2 M2b + nb^2 M2a) / n^2 + 4 delta (na M3b - nb M3a) / n
        """
        if other._mean.shape != self._mean.shape:
            raise ValueError(f"cannot merge statistics of shape {other._mean.shape} into "
                             f"{self._mean.shape}")
        nb = other.count
        if nb == 0:
            return self
        na = self.count
        if na == 0:
            self.count = nb
            for mine, theirs in ((self._mean, other._mean), (self._m2, other._m2),
                                 (self._m3, other._m3), (self._m4, other._m4)):
                mine[...] = theirs
            return self
        n = na + nb
        fa, fb = na / n, nb / n
        with np.errstate(over="ignore", invalid="ignore"):  # non-finite samples stay non-finite
            d = other._mean - self._mean
            d2 = d * d
            m2a, m3a = self._m2, self._m3
            m4 = (self._m4 + other._m4 + d2 * d2 * (na * fb * (fa * fa - fa * fb + fb * fb))
                  + 6.0 * d2 * (fa * fa * other._m2 + fb * fb * m2a)
                  + 4.0 * d * (fa * other._m3 - fb * m3a))
            m3 = (m3a + other._m3 + d2 * d * (na * fb * (fa - fb))
                  + 3.0 * d * (fa * other._m2 - fb * m2a))
            m2 = m2a + other._m2 + d2 * (na * fb)
            self._mean += d * fb
        self._m2[...] = m2
        self._m3[...] = m3
        self._m4[...] = m4
        self.count = n
        return self

    # --- results ------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        """``(n_times, n_states)``."""
        return self._mean.shape

    @property
    def mean(self) -> np.ndarray:
        """Sample mean, ``(n_times, n_states)`` (a copy)."""
        return self._mean.copy()

    @property
    def central_sums(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Copies of (M2, M3, M4)."""
        return self._m2.copy(), self._m3.copy(), self._m4.copy()

    @property
    def variance(self) -> np.ndarray:
        """Unbiased sample variance s^2 = M2 / (n - 1) (NaN for n < 2)."""
        if self.count < 2:
            return np.full(self.shape, np.nan)
        return self._m2 / (self.count - 1)

    @property
    def se_mean(self) -> np.ndarray:
        """Standard error of the mean, sqrt(s^2 / n)."""
        return np.sqrt(self.variance / self.count) if self.count else np.full(self.shape, np.nan)

    @property
    def se_variance(self) -> np.ndarray:
        """Standard error of s^2 from the fourth central moment.

        Var[s^2] = (mu4 - (n - 3)/(n - 1) sigma^4) / n (e.g. Cramer 1946, Eq. 27.4.2), with the
        plug-in estimates mu4 ~ m4 = M4 / n and sigma^2 ~ s^2:
        se = sqrt(max(m4 - (n - 3)/(n - 1) s^4, 0) / n). NaN for n < 2.
        """
        n = self.count
        if n < 2:
            return np.full(self.shape, np.nan)
        s2 = self.variance
        with np.errstate(over="ignore", invalid="ignore"):
            v = self._m4 / n - (n - 3.0) / (n - 1.0) * s2 * s2
        return np.sqrt(np.maximum(v, 0.0) / n)


class PairwiseReduction:
    """Deterministic reduction of per-block :class:`RunningMoments` over a fixed binary tree.

    Block k is the leaf ``(0, k)``; node ``(l, i)`` covers blocks ``[i 2^l, (i + 1) 2^l)`` and
    is ``merge(node(l - 1, 2i), node(l - 1, 2i + 1))``, formed as soon as both children are
    present. :meth:`result` folds the remaining (maximal) nodes from left to right. Each node
    depends only on the blocks it covers, so the result is bit-identical for any grouping of
    the blocks into chunks and any order of :meth:`add` / :meth:`merge`. Adding blocks in
    order keeps at most ~log2(n_blocks) nodes in memory.
    """

    def __init__(self):
        self._nodes: dict[tuple[int, int], RunningMoments] = {}

    def add(self, block: int, moments: RunningMoments) -> "PairwiseReduction":
        """Insert (a copy of) the statistics of block ``block`` (>= 0); returns self."""
        block = int(block)
        if block < 0:
            raise ValueError(f"block = {block} is invalid; valid range: [0, inf)")
        self._insert(0, block, moments.copy())
        return self

    def merge(self, other: "PairwiseReduction") -> "PairwiseReduction":
        """Add all blocks of ``other`` (in place; returns self)."""
        for (level, index), node in other.nodes():
            self._insert(level, index, node.copy())
        return self

    def _insert(self, level: int, index: int, node: RunningMoments) -> None:
        while True:
            lo, hi = index << level, (index + 1) << level
            for (lv, ix) in self._nodes:
                if (ix << lv) < hi and lo < ((ix + 1) << lv):
                    raise ValueError(f"blocks [{lo}, {hi}) overlap blocks already added "
                                     f"[{ix << lv}, {(ix + 1) << lv})")
            sibling = (level, index ^ 1)
            if sibling not in self._nodes:
                self._nodes[(level, index)] = node
                return
            other = self._nodes.pop(sibling)
            left, right = (node, other) if index % 2 == 0 else (other, node)
            node = left.merge(right)  # left is owned by the tree: merged in place
            level, index = level + 1, index >> 1

    def nodes(self) -> list[tuple[tuple[int, int], RunningMoments]]:
        """The stored nodes ``((level, index), statistics)``, sorted (the statistics are the
        tree's own objects: do not modify them). With :meth:`from_nodes` this is the
        bit-exact serial form of the reduction."""
        return sorted(self._nodes.items())

    @classmethod
    def from_nodes(cls, nodes) -> "PairwiseReduction":
        """The reduction holding these ``((level, index), statistics)`` nodes (copied);
        ``ValueError`` if they overlap."""
        red = cls()
        for (level, index), node in sorted(nodes, key=lambda item: item[0]):
            red._insert(int(level), int(index), node.copy())
        return red

    @property
    def block_ranges(self) -> list[tuple[int, int]]:
        """Sorted half-open block ranges ``[start, stop)`` of the stored nodes."""
        return sorted((ix << lv, (ix + 1) << lv) for lv, ix in self._nodes)

    @property
    def n_blocks(self) -> int:
        """Number of blocks added."""
        return sum(b - a for a, b in self.block_ranges)

    def result(self) -> RunningMoments:
        """The statistics of all blocks: the stored nodes folded from left to right.

        Raises ``ValueError`` if empty or if the blocks do not form one contiguous range.
        """
        if not self._nodes:
            raise ValueError("no blocks were added")
        order = sorted(self._nodes, key=lambda key: key[1] << key[0])
        ranges = self.block_ranges
        for (a0, b0), (a1, _) in zip(ranges, ranges[1:]):
            if b0 != a1:
                raise ValueError(f"blocks [{b0}, {a1}) are missing")
        acc = self._nodes[order[0]].copy()
        for key in order[1:]:
            acc.merge(self._nodes[key])
        return acc


@dataclass(frozen=True)
class EnsembleStatistics(StatisticsResult):
    """Per-time ensemble statistics of a Monte Carlo run of Eqs. (3.4)-(3.6).

    Attributes
    ----------
    times : ndarray (n_times,)
        Output times [s].
    labels : tuple of str (n_states,)
        State names (``model.state_labels``): q1..qN [m], q1_dot.. [m/s], uM [m],
        uM_dot [m/s], v0 [m], v0_dot [m/s], X [m/s^2].
    n_samples : int
        Number of sample paths.
    means, variances : ndarray (n_times, n_states)
        Sample mean and unbiased sample variance (units of the state and its square); per
        state also :meth:`mean`, :meth:`variance`, :meth:`std` (the result protocol,
        :class:`building_sway.results.StatisticsResult`).
    se_means, se_variances : ndarray (n_times, n_states)
        Standard errors: sqrt(s^2 / n) and sqrt((m4 - (n-3)/(n-1) s^4) / n)
        (:attr:`RunningMoments.se_variance`).
    seed : int
        Root seed; block k of ``block_size`` samples draws from
        ``SeedSequence(seed, spawn_key=(k,))`` (= ``SeedSequence(seed).spawn(k + 1)[k]``).
    block_size : int
        Samples per seed block.
    dt : float
        Integration step [s].
    params : Any
        The :class:`~building_sway.params.Parameters` of the run.
    success : bool
        False if a sample diverged (non-finite state); then ``message`` says where.
    message : str
    n_diverged : int
        Number of samples with a non-finite state.
    settings : Any
        The run settings (e.g. ``montecarlo.MonteCarloSettings``).
    """

    times: np.ndarray
    labels: tuple[str, ...]
    n_samples: int
    means: np.ndarray
    variances: np.ndarray
    se_means: np.ndarray
    se_variances: np.ndarray
    seed: int
    block_size: int
    dt: float
    params: Any
    success: bool
    message: str
    n_diverged: int = 0
    settings: Any = field(default=None, repr=False)

    @classmethod
    def from_moments(cls, moments: RunningMoments, times, labels, **info) -> "EnsembleStatistics":
        """Wrap finished :class:`RunningMoments`; ``info`` fills the remaining fields."""
        return cls(times=np.asarray(times, dtype=float), labels=tuple(labels),
                   n_samples=moments.count, means=moments.mean, variances=moments.variance,
                   se_means=moments.se_mean, se_variances=moments.se_variance, **info)

    def se_mean(self, label: str) -> np.ndarray:
        """Standard error of :meth:`mean` of ``label``, shape (n_times,)."""
        return self.se_means[:, self.index(label)]

    def se_variance(self, label: str) -> np.ndarray:
        """Standard error of :meth:`variance` of ``label``, shape (n_times,)."""
        return self.se_variances[:, self.index(label)]

    def to_columns(self) -> dict[str, np.ndarray]:
        """CSV columns: ``t``, then ``mean_<s>``, ``var_<s>``, ``se_mean_<s>``, ``se_var_<s>``
        for every state s (in that order, each group over all states)."""
        cols = {"t": self.times}
        for prefix, arr in (("mean", self.means), ("var", self.variances),
                            ("se_mean", self.se_means), ("se_var", self.se_variances)):
            for j, label in enumerate(self.labels):
                cols[f"{prefix}_{label}"] = arr[:, j]
        return cols
