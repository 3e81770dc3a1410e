"""Mean and covariance of a polynomial map Y = Psi(Ytil) from the central moments of Ytil.

With Ytil = mu + Z and Psi_i(Ytil) = sum_gamma a_{i,gamma} Ytil^gamma (a
:class:`~building_sway.moments.polydrift.PolynomialDrift` read off a map kernel), re-expand about the
mean, Psi_i = sum_beta p_{i,beta} Z^beta with p_{i,beta} = sum_{gamma >= beta} a_{i,gamma}
binom(gamma, beta) mu^(gamma - beta). Then, exactly,

    E[Y_i] = sum_beta p_{i,beta} M_beta,
    Cov[Y_i, Y_j] = sum_{beta, gamma != 0} p_{i,beta} p_{j,gamma} (M_{beta+gamma} - M_beta M_gamma)

(M_0 = 1, M_{e_k} = 0): a map of degree 2 needs the central moments of Ytil up to order 4.
Used to report the closure in quasi-static car coordinates (:mod:`building_sway.moments.car_frame`)
as means and covariances of the model's own state (3.5).
"""

from __future__ import annotations

import math
from collections import Counter
from itertools import product
from typing import Callable

import numpy as np

from .polydrift import PolynomialDrift

__all__ = ["map_moments"]


def _sub_multisets(mono: tuple[int, ...]) -> list[tuple[int, ...]]:
    counts = Counter(mono)
    keys = sorted(counts)
    return [tuple(k for k, c in zip(keys, e) for _ in range(c))
            for e in product(*(range(counts[k] + 1) for k in keys))]


def _remove(mono: tuple[int, ...], beta: tuple[int, ...]) -> tuple[int, ...]:
    rest = list(mono)
    for k in beta:
        rest.remove(k)
    return tuple(rest)


def map_moments(mapping: PolynomialDrift, coef, means, moment: Callable[[tuple], np.ndarray]
                ) -> tuple[np.ndarray, np.ndarray]:
    """E[Psi(Ytil)] and Cov[Psi(Ytil)] at every time.

    Parameters
    ----------
    mapping : PolynomialDrift
        The map Psi (component i of Y as a polynomial in Ytil and the coefficients).
    coef : ndarray (n_t, n_coef)
        Map coefficients at each time.
    means : ndarray (n_t, n)
        E[Ytil].
    moment : callable
        ``moment(mono) -> (n_t,)``: the central moment E[Z^mono] for a sorted multiset of
        order 2..2 deg(Psi).

    Returns
    -------
    mean : ndarray (n_t, n)
    cov : ndarray (n_t, n, n)
    """
    coef = np.asarray(coef, dtype=float)
    means = np.asarray(means, dtype=float)
    n_t, n = means.shape
    a = np.zeros((n_t, mapping.n_slots))
    for s, f, cidx in zip(mapping.term_slot, mapping.term_factor, mapping.term_coef):
        v = np.full(n_t, f)
        for k in cidx:
            if k >= 0:
                v = v * coef[:, k]
        a[:, s] += v
    p: list[dict] = [dict() for _ in range(n)]  # p[i][beta] -> (n_t,)
    for s, (i, gamma) in enumerate(mapping.slots):
        for beta in _sub_multisets(gamma):
            c = float(math.prod(math.comb(gamma.count(k), beta.count(k)) for k in set(gamma)))
            v = c * a[:, s]
            for k in _remove(gamma, beta):
                v = v * means[:, k]
            p[i][beta] = p[i].get(beta, 0.0) + v
    cache: dict = {}

    def M(mono: tuple[int, ...]) -> np.ndarray:
        if len(mono) == 0:
            return np.ones(n_t)
        if len(mono) == 1:
            return np.zeros(n_t)
        if mono not in cache:
            cache[mono] = np.asarray(moment(mono), dtype=float)
        return cache[mono]

    mean = np.zeros((n_t, n))
    for i in range(n):
        for beta, v in p[i].items():
            mean[:, i] += v * M(beta)
    cov = np.zeros((n_t, n, n))
    for i in range(n):
        for j in range(i, n):
            acc = np.zeros(n_t)
            for bi, vi in p[i].items():
                if not bi:
                    continue
                for bj, vj in p[j].items():
                    if not bj:
                        continue
                    acc += vi * vj * (M(tuple(sorted(bi + bj))) - M(bi) * M(bj))
            cov[:, i, j] = acc
            cov[:, j, i] = acc
    return mean, cov
