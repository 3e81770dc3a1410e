"""Moment-cumulant relations over set partitions, as index tables for compiled code.

For a random vector Z with zero mean (central moments), the joint moment of a multiset of
components B = (i_1, ..., i_k) and the joint cumulants kappa are related by the sums over the
set partitions pi of the k positions (e.g. McCullagh 1987, *Tensor Methods in Statistics*,
Eqs. 2.8-2.9; Kendall & Stuart, Sec. 13.12):

    E[Z_B] = sum_pi prod_{b in pi} kappa(Z_b)                                    (C.1)
    kappa(Z_B) = sum_pi (-1)^(|pi| - 1) (|pi| - 1)! prod_{b in pi} E[Z_b]        (C.2)

With zero mean every partition holding a singleton block vanishes (kappa_1 = E[Z_i] = 0), so
both sums run over partitions into blocks of size >= 2. *Cumulant-neglect closure of order K*
(Wu & Lin 1984; Sun & Hsu 1987) sets every cumulant of order > K to zero, so (C.1) with blocks
of size 2..K expresses the central moments of order K+1, K+2, ... through those of order
<= K. For K = 4::

    mu_5 = sum_{10} kappa_2 kappa_3,
    mu_6 = sum_{15} kappa_2 kappa_4 + sum_{10} kappa_3 kappa_3 + sum_{15} kappa_2^3,
    kappa_2 = mu_2, kappa_3 = mu_3, kappa_4 = mu_4 - sum_{3} mu_2 mu_2.

K = 2 is the Gaussian closure (Isserlis' theorem).

The tables are built once per multiset in Python (set partitions of up to ~8 positions,
Bell(8) = 4140) and merged: partitions giving the same product of blocks add their factors.
"""

from __future__ import annotations

import functools
import math
from itertools import combinations_with_replacement
from typing import Iterable

import numpy as np

__all__ = [
    "multisets",
    "set_partitions",
    "moment_terms",
    "cumulant_terms",
    "gaussian_central_moments",
    "exponents",
]


def multisets(n: int, order: int) -> list[tuple[int, ...]]:
    """All sorted index tuples of length ``order`` over ``range(n)`` (lexicographic)."""
    return list(combinations_with_replacement(range(n), order))


def exponents(mono: Iterable[int], n: int) -> np.ndarray:
    """Exponent vector alpha (n,) of a multiset monomial."""
    alpha = np.zeros(n, dtype=np.int64)
    for k in mono:
        alpha[k] += 1
    return alpha


@functools.lru_cache(maxsize=None)
def set_partitions(k: int, min_block: int = 1, max_block: int | None = None
                   ) -> tuple[tuple[tuple[int, ...], ...], ...]:
    """Set partitions of ``range(k)`` with block sizes in [min_block, max_block].

    Each partition is a tuple of blocks (tuples of positions), blocks in order of their first
    element. ``set_partitions(4, 2)`` holds the 3 pairings and the single block.
    """
    max_block = k if max_block is None else max_block
    out: list = []

    def rec(rest: tuple[int, ...], blocks: list) -> None:
        if not rest:
            out.append(tuple(blocks))
            return
        first, others = rest[0], rest[1:]
        # the block of `first`: first plus a subset of the others (as a bit mask)
        m = len(others)
        for size in range(min_block - 1, min(max_block, m + 1)):
            for chosen in _combinations(m, size):
                block = (first,) + tuple(others[j] for j in chosen)
                left = tuple(others[j] for j in range(m) if j not in chosen)
                blocks.append(block)
                rec(left, blocks)
                blocks.pop()

    rec(tuple(range(k)), [])
    return tuple(out)


def _combinations(m: int, size: int):
    from itertools import combinations
    return combinations(range(m), size)


def _merge(parts: Iterable[tuple[float, tuple]]) -> list[tuple[float, tuple]]:
    acc: dict = {}
    for f, blocks in parts:
        key = tuple(sorted(blocks))
        acc[key] = acc.get(key, 0.0) + f
    return [(f, key) for key, f in sorted(acc.items()) if f != 0.0]


def moment_terms(mono: tuple[int, ...], max_block: int) -> list[tuple[float, tuple]]:
    """Central moment E[Z_mono] as a sum of products of cumulants of order 2..max_block (C.1).

    Returns ``[(factor, (block_1, block_2, ...)), ...]`` with every block a sorted multiset;
    partitions giving the same blocks are merged. ``max_block = K`` is the closure of order K.
    """
    k = len(mono)
    parts = ((1.0, tuple(tuple(sorted(mono[p] for p in b)) for b in pi))
             for pi in set_partitions(k, 2, max_block))
    return _merge(parts)


def cumulant_terms(mono: tuple[int, ...]) -> list[tuple[float, tuple]]:
    """Joint cumulant kappa(Z_mono) of a zero-mean vector through its central moments (C.2)."""
    k = len(mono)
    parts = (((-1.0) ** (len(pi) - 1) * math.factorial(len(pi) - 1),
              tuple(tuple(sorted(mono[p] for p in b)) for b in pi))
             for pi in set_partitions(k, 2))
    return _merge(parts)


def gaussian_central_moments(cov: np.ndarray, monos: Iterable[tuple[int, ...]]) -> np.ndarray:
    """Central moments E[Z_mono] of N(0, cov) (Isserlis: sum over pairings of products of cov)."""
    cov = np.asarray(cov, dtype=float)
    out = []
    for mono in monos:
        total = 0.0
        for f, blocks in moment_terms(tuple(mono), 2):
            total += f * math.prod(cov[b[0], b[1]] for b in blocks)
        out.append(total)
    return np.array(out)
