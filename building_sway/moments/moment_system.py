"""Moment equations of a polynomial SDE with additive noise, closed by cumulant neglect.

For dY = c(Y, t) dt + G dW (W a vector of standard Wiener processes, D = G G^T constant) with
c polynomial in Y (:class:`~building_sway.moments.polydrift.PolynomialDrift`), write Y = mu + Z with
mu = E[Y] and the central moments M_alpha = E[Z^alpha]. Ito's formula applied to Z^alpha
(dZ = (c - E[c]) dt + G dW) gives, exactly,

    d mu_i / dt = E[c_i] = sum_beta chat_{i,beta} M_beta                               (M.1)
    d M_alpha / dt = sum_i alpha_i sum_{beta != 0} chat_{i,beta}
                         (M_{beta + alpha - e_i} - M_beta M_{alpha - e_i})
                     + (1/2) sum_{i,j} D_ij alpha_i (alpha_j - delta_ij) M_{alpha-e_i-e_j}    (M.2)

where chat_{i,beta} are the coefficients of c_i(mu + Z) as a polynomial in Z (the drift
re-expanded about the current mean: chat_{i,beta} = sum_{gamma >= beta} a_{i,gamma}
binom(gamma, beta) mu^(gamma - beta)), M_0 = 1 and M_{e_j} = 0. (M.2) is the raw-moment Ito
formula dE[Y^alpha]/dt = sum_i alpha_i E[c_i Y^(alpha - e_i)] + (1/2) sum_ij D_ij alpha_i
(alpha_j - delta_ij) E[Y^(alpha - e_i - e_j)] written for central moments; the
``M_beta M_{alpha - e_i}`` part is -E[c_i] M_{alpha - e_i} with the beta = 0 term cancelled
exactly. Central moments are used instead of raw ones because the raw moments of the sway
states are dominated by their means (cancellation in the cumulant relations).

A drift of degree d makes (M.2) for |alpha| = K reach moments of order K + d - 1. The
*cumulant-neglect closure of order K* supplies those (orders K+1 .. K+d-1) from the state
(orders 2..K) by setting all cumulants of order > K to zero (:mod:`building_sway.moments.cumulants`,
Eq. C.1). The state integrated is z = [mu (n), M_alpha for 2 <= |alpha| <= K]; for n = 7 and
K = 4 that is 7 + 28 + 84 + 210 = 329 = C(11, 4) - 1 equations. K = 2 is the Gaussian closure,
which for a polynomial drift reproduces equivalent linearization (Eqs. 4.3, 4.19) exactly.

Everything that depends only on (n, K, the drift's sparsity, D) is precomputed here into flat
index tables (:class:`ClosureTables`); :func:`closure_rates_into` (numba ``register_jitable``)
is then a handful of table-driven loops with no allocation.
"""

from __future__ import annotations

import functools
import math
from collections import Counter
from dataclasses import dataclass
from itertools import product
from typing import NamedTuple

import numpy as np

from . import cumulants
from ..errors import ParameterError
from .polydrift import PolynomialDrift, monomial_values_into

from ..jit import jitable
from ..validation import integer

__all__ = ["MAX_ORDER", "ClosureTables", "KernelTables", "KernelWork", "build_tables",
           "closure_rates_into", "closure_rates"]

#: Largest closure order supported (the tables grow like C(n + K + 2, K + 2)).
MAX_ORDER = 6


def _sub(mono: tuple[int, ...], i: int) -> tuple[int, ...]:
    """mono - e_i (mono must contain i)."""
    k = mono.index(i)
    return mono[:k] + mono[k + 1:]


def _sub_multisets(mono: tuple[int, ...]) -> set[tuple[int, ...]]:
    """All sub-multisets beta <= mono (including () and mono), as sorted tuples."""
    counts = Counter(mono)
    keys = sorted(counts)
    return {tuple(k for k, c in zip(keys, e) for _ in range(c))
            for e in product(*(range(counts[k] + 1) for k in keys))}


def _binom_multi(gamma: tuple[int, ...], beta: tuple[int, ...]) -> float:
    """prod_j binom(gamma_j, beta_j) over the exponent vectors of two multisets."""
    f = 1
    for k in set(gamma):
        f *= math.comb(gamma.count(k), beta.count(k))
    return float(f)


class KernelTables(NamedTuple):
    """The index tables of (M.1)-(M.2) as :func:`closure_rates_into` reads them (arrays
    documented in :func:`build_tables`; a named tuple, so compiled code takes it too)."""

    term_slot: np.ndarray
    term_factor: np.ndarray
    term_coef: np.ndarray
    sh_src: np.ndarray
    sh_dst: np.ndarray
    sh_factor: np.ndarray
    sh_mu: np.ndarray
    ka_dst: np.ndarray
    ka_factor: np.ndarray
    ka_src: np.ndarray
    ka_seg: np.ndarray
    cl_dst: np.ndarray
    cl_factor: np.ndarray
    cl_src: np.ndarray
    cl_seg: np.ndarray
    t1_row: np.ndarray
    t1_slot: np.ndarray
    t1_f: np.ndarray
    t1_factor: np.ndarray
    t2_row: np.ndarray
    t2_slot: np.ndarray
    t2_fa: np.ndarray
    t2_fb: np.ndarray
    t2_factor: np.ndarray
    t3_row: np.ndarray
    t3_f: np.ndarray
    t3_factor: np.ndarray


class KernelWork(NamedTuple):
    """Scratch arrays of :func:`closure_rates_into` (:meth:`ClosureTables.work_arrays`)."""

    a_val: np.ndarray  # (n_slots,) monomial coefficients a_{i,gamma}(coef)
    chat: np.ndarray  # (n_shift,) coefficients re-expanded about the mean
    F: np.ndarray  # (1 + m + n_closure,) moment vector [1, state moments, closure moments]
    kap: np.ndarray  # (m,) cumulants of the state monomials


@dataclass(frozen=True)
class ClosureTables:
    """Index tables of the closed moment equations (M.1)-(M.2); see :func:`build_tables`.

    Attributes
    ----------
    n : int
        State dimension.
    order : int
        Closure order K (cumulants of order > K neglected).
    monomials : tuple of tuple of int
        Central moments in the state after the n means, orders 2..K, each a sorted multiset.
    closure_monomials : tuple of tuple of int
        Moments of order > K that the equations need (expressed by the closure).
    drift : PolynomialDrift
        The polynomial drift.
    arrays : dict of str to ndarray
        The tables (documented in :func:`build_tables`); passed to the compiled kernel by
        :meth:`kernel_args`.
    """

    n: int
    order: int
    monomials: tuple
    closure_monomials: tuple
    drift: PolynomialDrift
    arrays: dict

    @property
    def size(self) -> int:
        """Length of the integrated state z = [mu, central moments of order 2..K]."""
        return self.n + len(self.monomials)

    @functools.cached_property
    def index(self) -> dict:
        """Position in z of each state monomial (orders 2..K)."""
        return {m: self.n + k for k, m in enumerate(self.monomials)}

    @functools.cached_property
    def _kernel_tables(self) -> KernelTables:
        return KernelTables(**{name: self.arrays[name] for name in KernelTables._fields})

    def kernel_args(self) -> KernelTables:
        """The tables as :func:`closure_rates_into` takes them."""
        return self._kernel_tables

    def work_arrays(self) -> KernelWork:
        """Fresh scratch arrays for :func:`closure_rates_into`."""
        return KernelWork(a_val=np.empty(self.drift.n_slots),
                          chat=np.empty(int(self.arrays["n_shift"][0])),
                          F=np.empty(1 + len(self.monomials) + len(self.closure_monomials)),
                          kap=np.empty(len(self.monomials)))

    def central_moment(self, z_out, mono: tuple[int, ...]) -> np.ndarray:
        """E[Z^mono] for rows ``z_out`` (..., size) of states: a state column for order <= K,
        else the closure's value (C.1 with cumulants of order > K neglected)."""
        z_out = np.asarray(z_out, dtype=float)
        mono = tuple(sorted(mono))
        if len(mono) == 0:
            return np.ones(z_out.shape[:-1])
        if len(mono) == 1:
            return np.zeros(z_out.shape[:-1])
        if len(mono) <= self.order:
            return z_out[..., self.index[mono]]

        def kappa(block):
            total = 0.0
            for f, parts in cumulants.cumulant_terms(block):
                total = total + f * math.prod(z_out[..., self.index[p]] for p in parts)
            return total

        out = np.zeros(z_out.shape[:-1])
        for f, blocks in cumulants.moment_terms(mono, self.order):
            out = out + f * math.prod(kappa(b) for b in blocks)
        return out

    def gaussian_state(self, mean, cov) -> np.ndarray:
        """z of the Gaussian N(mean, cov): third central moments 0, fourth by Isserlis."""
        mean = np.asarray(mean, dtype=float).reshape(self.n)
        cov = np.asarray(cov, dtype=float).reshape(self.n, self.n)
        cov = 0.5 * (cov + cov.T)
        return np.concatenate([mean, cumulants.gaussian_central_moments(cov, self.monomials)])


def build_tables(drift: PolynomialDrift, order: int, diffusion_matrix) -> ClosureTables:
    """Precompute the closed moment equations of ``drift`` with closure order ``order``.

    Parameters
    ----------
    drift : PolynomialDrift
        Polynomial drift c(Y; coef) of the SDE.
    order : int
        Closure order K in [2, MAX_ORDER]: the state holds central moments of orders 2..K.
    diffusion_matrix : array_like (n, n)
        D = G G^T of the additive noise (constant; units of Y^2 / s).

    Returns
    -------
    ClosureTables
        Arrays (F is the moment vector [1, state moments, closure moments]; kappa the
        cumulants of the state monomials):

        * ``term_*``: the drift's monomial-coefficient table (:class:`PolynomialDrift`);
        * ``sh_src, sh_dst, sh_factor, sh_mu``: chat[dst] += factor a[src] prod mu[sh_mu];
        * ``ka_dst, ka_factor, ka_src, ka_seg``: kappa[dst] += factor prod F[ka_src] (C.2),
          entries sorted by their number of factors c, which start at ``ka_seg[c]``;
        * ``cl_dst, cl_factor, cl_src, cl_seg``: F[dst] += factor prod kappa[cl_src] (C.1),
          likewise;
        * ``t1_*``: rate[row] += factor chat[slot] F[f]; ``t2_*``: rate[row] -= factor
          chat[slot] F[fa] F[fb]; ``t3_*``: rate[row] += factor F[f] (diffusion, D folded in).
    """
    n = drift.n_states
    order = integer("order", order, lo=2, hi=MAX_ORDER)
    D = np.asarray(diffusion_matrix, dtype=float)
    if D.shape != (n, n) or not np.all(np.isfinite(D)):
        raise ParameterError(f"diffusion_matrix has shape {D.shape}; expected finite ({n}, {n})")
    D = 0.5 * (D + D.T)
    base = _structure(drift.slots, n, int(order))
    arrays = dict(base["arrays"])
    arrays.update(term_slot=drift.term_slot, term_factor=drift.term_factor,
                  term_coef=drift.term_coef)
    # diffusion rows (M.2, last term): depend on the numbers in D, so not cached
    f_index = base["f_index"]
    rows, fs, facs = [], [], []
    for r, mono in enumerate(base["monomials"]):
        acc: dict = {}
        for i in set(mono):
            for j in set(mono):
                if D[i, j] == 0.0:
                    continue
                ai, aj = mono.count(i), mono.count(j)
                w = 0.5 * D[i, j] * ai * (aj - (1 if i == j else 0))
                if w == 0.0:
                    continue
                rest = _sub(_sub(mono, i), j)
                if len(rest) == 1:
                    continue  # a first central moment: zero
                f = f_index[rest]
                acc[f] = acc.get(f, 0.0) + w
        for f, w in sorted(acc.items()):
            rows.append(n + r)
            fs.append(f)
            facs.append(w)
    arrays.update(t3_row=np.array(rows, dtype=np.int64), t3_f=np.array(fs, dtype=np.int64),
                  t3_factor=np.array(facs, dtype=float))
    return ClosureTables(n=n, order=int(order), monomials=base["monomials"],
                         closure_monomials=base["closure_monomials"], drift=drift,
                         arrays=arrays)


@functools.lru_cache(maxsize=16)
def _structure(slots: tuple, n: int, order: int) -> dict:
    """The tables that depend only on the drift's sparsity pattern, n and K (cached)."""
    monos = [m for k in range(2, order + 1) for m in cumulants.multisets(n, k)]
    f_index: dict = {(): 0}
    for k, m in enumerate(monos):
        f_index[m] = 1 + k
    closure: list = []

    def f_of(mono: tuple[int, ...]) -> int:
        if mono not in f_index:
            f_index[mono] = 1 + len(monos) + len(closure)
            closure.append(mono)
        return f_index[mono]

    # shifted coefficients chat_{i,beta}: slots (i, beta) for beta <= some gamma in supp c_i
    support: dict = {}
    for i, gamma in slots:
        support.setdefault(i, []).append(gamma)
    shift_slots = sorted({(i, b) for i, gs in support.items() for g in gs
                          for b in _sub_multisets(g)}, key=lambda s: (s[0], len(s[1]), s[1]))
    shift_of = {s: k for k, s in enumerate(shift_slots)}
    sh_src, sh_dst, sh_factor, sh_mu = [], [], [], []
    width_mu = max((len(g) for _, g in slots), default=0)
    for src, (i, gamma) in enumerate(slots):
        for beta in sorted(_sub_multisets(gamma)):
            rest = list(gamma)
            for k in beta:
                rest.remove(k)
            sh_src.append(src)
            sh_dst.append(shift_of[(i, beta)])
            sh_factor.append(_binom_multi(gamma, beta))
            sh_mu.append(rest + [-1] * (width_mu - len(rest)))
    # rates (M.1) and the drift part of (M.2)
    t1 = {}
    t2 = {}
    for i in range(n):  # means: E[c_i] = chat_{i,0} + sum_{|beta| >= 2} chat_{i,beta} M_beta
        for (ii, beta) in shift_slots:
            if ii != i or len(beta) == 1:
                continue
            key = (i, shift_of[(i, beta)], f_of(beta))
            t1[key] = t1.get(key, 0.0) + 1.0
    for r, alpha in enumerate(monos):
        row = n + r
        for i in sorted(set(alpha)):
            ai = float(alpha.count(i))
            a_less = _sub(alpha, i)
            for (ii, beta) in shift_slots:
                if ii != i or not beta:
                    continue
                slot = shift_of[(i, beta)]
                key = (row, slot, f_of(tuple(sorted(beta + a_less))))
                t1[key] = t1.get(key, 0.0) + ai
                if len(beta) >= 2 and len(a_less) >= 2:
                    fa, fb = sorted((f_of(beta), f_of(a_less)))
                    key2 = (row, slot, fa, fb)
                    t2[key2] = t2.get(key2, 0.0) + ai
    # cumulants of the state monomials (C.2) and the closure moments (C.1)
    ka_dst, ka_factor, ka_src = [], [], []
    for k, m in enumerate(monos):
        for f, blocks in cumulants.cumulant_terms(m):
            ka_dst.append(k)
            ka_factor.append(f)
            ka_src.append([f_index[b] for b in blocks])
    cl_dst, cl_factor, cl_src = [], [], []
    kap_of = {m: k for k, m in enumerate(monos)}
    for c, m in enumerate(closure):
        for f, blocks in cumulants.moment_terms(m, order):
            cl_dst.append(1 + len(monos) + c)
            cl_factor.append(f)
            cl_src.append([kap_of[b] for b in blocks])

    def pad(rows_: list, width: int) -> np.ndarray:
        out = np.full((len(rows_), max(width, 1)), -1, dtype=np.int64)
        for k, row_ in enumerate(rows_):
            out[k, :len(row_)] = row_
        return out

    def by_factors(dst: list, fac: list, src: list) -> tuple:
        """Entries sorted by their number of factors, with segment starts seg[c] (c factors)."""
        width = max((len(x) for x in src), default=1)
        # within a segment by source, not by destination: consecutive updates of one
        # destination would chain on the floating-point add latency
        order_ = sorted(range(len(dst)), key=lambda e: (len(src[e]), src[e], dst[e]))
        seg = np.zeros(width + 2, dtype=np.int64)
        for e in order_:
            seg[len(src[e]) + 1:] += 1
        return (np.array([dst[e] for e in order_], dtype=np.int64),
                np.array([fac[e] for e in order_], dtype=float),
                pad([src[e] for e in order_], width), seg)

    ka = by_factors(ka_dst, ka_factor, ka_src)
    cl = by_factors(cl_dst, cl_factor, cl_src)
    t1_items = sorted(t1.items(), key=lambda kv: (kv[0][2], kv[0][0], kv[0][1]))  # by F
    t2_items = sorted(t2.items(), key=lambda kv: (kv[0][2], kv[0][3], kv[0][0], kv[0][1]))
    i64 = lambda v: np.array(v, dtype=np.int64)  # noqa: E731
    arrays = dict(
        n_shift=i64([len(shift_slots)]),
        sh_src=i64(sh_src), sh_dst=i64(sh_dst), sh_factor=np.array(sh_factor, dtype=float),
        sh_mu=pad(sh_mu, width_mu),
        ka_dst=ka[0], ka_factor=ka[1], ka_src=ka[2], ka_seg=ka[3],
        cl_dst=cl[0], cl_factor=cl[1], cl_src=cl[2], cl_seg=cl[3],
        t1_row=i64([k[0] for k, _ in t1_items]), t1_slot=i64([k[1] for k, _ in t1_items]),
        t1_f=i64([k[2] for k, _ in t1_items]),
        t1_factor=np.array([v for _, v in t1_items], dtype=float),
        t2_row=i64([k[0] for k, _ in t2_items]), t2_slot=i64([k[1] for k, _ in t2_items]),
        t2_fa=i64([k[2] for k, _ in t2_items]), t2_fb=i64([k[3] for k, _ in t2_items]),
        t2_factor=np.array([v for _, v in t2_items], dtype=float),
    )
    for v in arrays.values():
        v.setflags(write=False)
    return dict(monomials=tuple(monos), closure_monomials=tuple(closure), f_index=f_index,
                shift_slots=tuple(shift_slots), arrays=arrays)


@jitable
def _sum_products(dst, factor, src, seg, vals, out):
    """out[dst[e]] += factor[e] prod_w vals[src[e, w]], entries grouped by factor count."""
    for e in range(seg[1], seg[2]):
        out[dst[e]] += factor[e] * vals[src[e, 0]]
    if seg.shape[0] > 3:
        for e in range(seg[2], seg[3]):
            out[dst[e]] += factor[e] * vals[src[e, 0]] * vals[src[e, 1]]
    if seg.shape[0] > 4:
        for e in range(seg[3], seg[4]):
            out[dst[e]] += factor[e] * vals[src[e, 0]] * vals[src[e, 1]] * vals[src[e, 2]]
    for c in range(4, seg.shape[0] - 1):
        for e in range(seg[c], seg[c + 1]):
            v = factor[e]
            for w in range(c):
                v *= vals[src[e, w]]
            out[dst[e]] += v


@jitable
def closure_rates_into(z, coef, tabs, work, out):
    """dz/dt of the closed moment equations (M.1)-(M.2) at one state ``z``.

    Parameters
    ----------
    z : ndarray (n + m,)
        [mu, central moments of orders 2..K] (units: products of the state's units).
    coef : ndarray (n_coef,)
        Packed drift coefficients at the current time.
    tabs : KernelTables
        :meth:`ClosureTables.kernel_args` (documented in :func:`build_tables`).
    work : KernelWork
        Scratch (:meth:`ClosureTables.work_arrays`).
    out : ndarray (n + m,)
        Filled with dz/dt.
    """
    chat, F, kap = work.chat, work.F, work.kap
    m = kap.shape[0]
    n = z.shape[0] - m
    # 1. monomial coefficients a_{i,gamma}(coef)
    monomial_values_into(coef, tabs.term_slot, tabs.term_factor, tabs.term_coef, work.a_val)
    # 2. re-expand about the mean: chat_{i,beta}
    for s in range(chat.shape[0]):
        chat[s] = 0.0
    sh_mu = tabs.sh_mu
    for e in range(tabs.sh_src.shape[0]):
        v = tabs.sh_factor[e] * work.a_val[tabs.sh_src[e]]
        for w in range(sh_mu.shape[1]):
            k = sh_mu[e, w]
            if k >= 0:
                v *= z[k]
        chat[tabs.sh_dst[e]] += v
    # 3. moment vector F = [1, state moments, closure moments] via the cumulants kappa
    F[0] = 1.0
    for k in range(m):
        F[1 + k] = z[n + k]
        kap[k] = 0.0
    _sum_products(tabs.ka_dst, tabs.ka_factor, tabs.ka_src, tabs.ka_seg, F, kap)
    for k in range(1 + m, F.shape[0]):
        F[k] = 0.0
    _sum_products(tabs.cl_dst, tabs.cl_factor, tabs.cl_src, tabs.cl_seg, kap, F)
    # 4. rates
    for r in range(out.shape[0]):
        out[r] = 0.0
    for e in range(tabs.t1_row.shape[0]):
        out[tabs.t1_row[e]] += tabs.t1_factor[e] * chat[tabs.t1_slot[e]] * F[tabs.t1_f[e]]
    for e in range(tabs.t2_row.shape[0]):
        out[tabs.t2_row[e]] -= (tabs.t2_factor[e] * chat[tabs.t2_slot[e]] * F[tabs.t2_fa[e]]
                                * F[tabs.t2_fb[e]])
    for e in range(tabs.t3_row.shape[0]):
        out[tabs.t3_row[e]] += tabs.t3_factor[e] * F[tabs.t3_f[e]]


def closure_rates(tables: ClosureTables, z, coef) -> np.ndarray:
    """dz/dt of (M.1)-(M.2) for one state ``z`` (numpy entry point of the kernel)."""
    z = np.ascontiguousarray(z, dtype=float)
    coef = np.ascontiguousarray(coef, dtype=float)
    if z.shape != (tables.size,):
        raise ParameterError(f"z has shape {z.shape}; expected ({tables.size},)")
    out = np.empty(tables.size)
    closure_rates_into(z, coef, tables.kernel_args(), tables.work_arrays(), out)
    return out
