"""Monte Carlo simulation of the non-linear SDE (3.4)-(3.6) for N rope modes.

State (Eq. 3.5 for N modes): y = [q_1..q_N, q_1'..q_N', u_M, u_M', v0, v0', X]. Each sample
path starts with the rope and the car at rest and the sway filter at the deterministic
``sway.initial_state`` (MODEL.md section 3); the statistics per output time are streamed
into :class:`~building_sway.montecarlo.stats.RunningMoments`, so memory does not grow with the samples.

Scheme (one step [t_k, t_k + h])
--------------------------------
1. The filter z = [v0, v0', X] of Eq. (3.1) is linear and time-invariant: it is advanced by
   its *exact* transition (``sway.transition_factor``, Van Loan) over ``2 noise_substeps``
   sub-steps of h / (2 noise_substeps), drawing 3 standard normals per sub-step. z is thus
   sampled exactly at t_k, t_k + h/2 and t_k + h: the filter adds no discretisation error,
   whatever h.
2. Given that filter path, the mechanical state x = [q, q', u_M, u_M'] obeys the ODE
   x' = f(x, u(t), c(t)) of Eq. (2.8) (the first rows of Eq. 3.6), f =
   ``model.mechanical_drift_into``, driven by u = [v0, v0', v0''] (v0'' from the second row
   of the filter matrix A of Eq. 5.1). It is advanced by classical RK4 with u and the
   coefficients c (``model.coefficients_into``, precomputed once per run for all stage
   times) at t_k, t_k + h/2, t_k + h. Coefficients at step ends are one-sided (right limit
   at t_k, left limit at t_k + h; stage times within 1e-9 h of a switch are put on it), so
   a profile switch on the step grid costs no order of accuracy; the default h = 1/28 s
   puts 3.5 s and 400/7 s (the paper's switches) on the grid. A switch inside a step
   makes that one step first order.

Accuracy: with a smooth input RK4 is of order 4; here v0'' contains X, a continuous but
nowhere differentiable path, and the error of the statistics falls roughly like h.
:func:`step_accuracy` measures it against a run with an 8x finer step on the same noise
paths (``bench/montecarlo_bench.py``; the figures for the paper's case are in
BENCHMARKS.md). Early in the run, while the responses are still tiny, the error relative to
their *early* peaks is larger, mostly in u_M' (the car mode resolved at omega_M h = 2.27).
Stability: RK4 is stable for omega h < 2 sqrt(2) = 2.83 (imaginary axis); the stiffest mode
is the car, omega_M = sqrt(EA/(M L)) = 63.4 rad/s at L0 = 7.5 m, so h < 0.0446 s; the
default h = 1/28 s gives omega_M h = 2.27. Larger steps are rejected (the paper's 0.05 s and
0.1 s would be unstable); explicit Euler-Maruyama would need h < ~1 ms.

Seeding: samples are grouped in blocks of ``block_size``; block k draws from
``numpy.random.SeedSequence(seed, spawn_key=(k,))`` (the k-th child of
``SeedSequence(seed).spawn``), its samples one after the other. Block statistics are reduced
over a fixed binary tree (:class:`~building_sway.montecarlo.stats.PairwiseReduction`), so a run is
bit-identical however its blocks are split into chunks, threads or Dask tasks.
:func:`run_chunk` is the pure chunk function for such back-ends.
"""

from __future__ import annotations

import math
import os
import sys
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Callable, Iterable

import numpy as np

from .. import jit, model, sway
from ..errors import ParameterError
from ..params import Parameters
from ..validation import integer, positive, range_error
from ..profile import TravelProfile
from .stats import EnsembleStatistics, PairwiseReduction, RunningMoments

numba = jit.require_numba()

__all__ = ["DEFAULT_DT", "DEFAULT_BLOCK_SIZE", "RK4_STABILITY_LIMIT", "MonteCarloSettings",
           "DrivenSystem", "ChunkResult", "StepAccuracy", "building_system",
           "make_block_kernel", "simulate_blocks", "simulate_paths", "run_chunk",
           "ensemble_statistics", "run_montecarlo", "compare_statistics", "step_accuracy"]

DEFAULT_DT = 1.0 / 28.0  # s; puts the default profile switches (3.5 s, 400/7 s) on the grid
DEFAULT_BLOCK_SIZE = 64  # samples per seed block
RK4_STABILITY_LIMIT = 2.0 * math.sqrt(2.0)  # RK4 stable for |omega h| < 2 sqrt 2 (undamped)
_SNAP = 1e-9  # stage times within _SNAP * dt of a profile switch are put on it


# --- compiled kernels ---------------------------------------------------------------------
_drift = numba.njit(inline="always")(model.mechanical_drift_into)


@numba.njit(inline="always")
def _filter_substeps(z, phi, lq, rng, n_sub):
    """z <- Phi z + Lq xi, n_sub times (exact transition, Lq lower triangular)."""
    z0, z1, z2 = z[0], z[1], z[2]
    for _ in range(n_sub):
        e0 = rng.standard_normal()
        e1 = rng.standard_normal()
        e2 = rng.standard_normal()
        a0 = phi[0, 0] * z0 + phi[0, 1] * z1 + phi[0, 2] * z2 + lq[0, 0] * e0
        a1 = phi[1, 0] * z0 + phi[1, 1] * z1 + phi[1, 2] * z2 + lq[1, 0] * e0 + lq[1, 1] * e1
        a2 = (phi[2, 0] * z0 + phi[2, 1] * z1 + phi[2, 2] * z2 + lq[2, 0] * e0
              + lq[2, 1] * e1 + lq[2, 2] * e2)
        z0, z1, z2 = a0, a1, a2
    z[0] = z0
    z[1] = z1
    z[2] = z2


@numba.njit(inline="always")
def _input(u, c, z):
    """u <- C z for the 3x3 output map C."""
    for a in range(3):
        u[a] = c[a, 0] * z[0] + c[a, 1] * z[1] + c[a, 2] * z[2]


@numba.njit(inline="always")
def _simulate_block(drift, m, rng, n_paths, coef, phi, lq, n_sub, out_map, x0, z0, h,
                    out_every, sums, status):
    """Simulate ``n_paths`` samples one after the other; accumulate per-output power sums.

    ``sums[..., 0]`` = shift c (sample 0 of the block), ``sums[..., p]`` = sum (y - c)^p,
    p = 1..4; ``sums`` is ``(n_out, m + 3, 5)``. ``status`` = [first step with a non-finite state (-1: none),
    its sample, number of diverged samples].
    """
    ny = m + 3
    n_steps = coef.shape[0]
    x = np.empty(m)
    xt = np.empty(m)
    k1 = np.empty(m)
    k2 = np.empty(m)
    k3 = np.empty(m)
    k4 = np.empty(m)
    z = np.empty(3)
    u1 = np.empty(3)
    u2 = np.empty(3)
    u4 = np.empty(3)
    y = np.empty(ny)
    h2 = 0.5 * h
    h6 = h / 6.0
    sums[...] = 0.0
    status[0] = -1
    status[1] = -1
    status[2] = 0
    for p in range(n_paths):
        for i in range(m):
            x[i] = x0[i]
        for i in range(3):
            z[i] = z0[i]
        _input(u1, out_map, z)
        bad = False
        j_out = 0
        wait = 0
        for k in range(n_steps + 1):
            if wait == 0:  # record y(t_k)
                for i in range(m):
                    y[i] = x[i]
                for i in range(3):
                    y[m + i] = z[i]
                if p == 0:
                    for i in range(ny):
                        sums[j_out, i, 0] = y[i]
                for i in range(ny):  # one output time's sums are contiguous (cache locality)
                    d = y[i] - sums[j_out, i, 0]
                    d2 = d * d
                    sums[j_out, i, 1] += d
                    sums[j_out, i, 2] += d2
                    sums[j_out, i, 3] += d2 * d
                    sums[j_out, i, 4] += d2 * d2
                j_out += 1
                wait = out_every
            wait -= 1
            if k == n_steps:
                break
            _filter_substeps(z, phi, lq, rng, n_sub)
            _input(u2, out_map, z)
            _filter_substeps(z, phi, lq, rng, n_sub)
            _input(u4, out_map, z)
            drift(x, u1, coef[k, 0], k1)
            for i in range(m):
                xt[i] = x[i] + h2 * k1[i]
            drift(xt, u2, coef[k, 1], k2)
            for i in range(m):
                xt[i] = x[i] + h2 * k2[i]
            drift(xt, u2, coef[k, 1], k3)
            for i in range(m):
                xt[i] = x[i] + h * k3[i]
            drift(xt, u4, coef[k, 2], k4)
            total = 0.0
            for i in range(m):
                x[i] += h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
                total += x[i]
            for i in range(3):  # the input at the end of this step starts the next one
                u1[i] = u4[i]
            if not bad and not (total - total == 0.0):  # NaN or inf
                bad = True
                status[2] += 1
                if status[0] < 0 or k + 1 < status[0]:
                    status[0] = k + 1
                    status[1] = p


# The paper's case N = 1 gets a kernel with the state size as a compile-time constant (the
# drift's mode loops unroll); any N uses the generic one. Both are cached on disk.
@numba.njit(nogil=True, cache=True)
def _kernel_n1(rng, n_paths, coef, phi, lq, n_sub, out_map, x0, z0, h, out_every, sums,
               status):
    _simulate_block(_drift, 4, rng, n_paths, coef, phi, lq, n_sub, out_map, x0, z0, h,
                    out_every, sums, status)


@numba.njit(nogil=True, cache=True)
def _kernel_any(rng, n_paths, coef, phi, lq, n_sub, out_map, x0, z0, h, out_every, sums,
                status):
    _simulate_block(_drift, x0.shape[0], rng, n_paths, coef, phi, lq, n_sub, out_map, x0, z0,
                    h, out_every, sums, status)


def _stamp_caches() -> None:
    """Key the kernels' disk caches on model.py too (it is compiled into them; see
    building_sway.jit)."""
    jit.stamp_caches((_kernel_n1, _kernel_any), (model, sys.modules[__name__]))


def make_block_kernel(drift, state_size: int):
    """A (not disk-cached) block kernel for another drift, for verification problems.

    ``drift(x, u, coef, out)`` must be ``numba.njit(inline="always")`` with the signature of
    ``model.mechanical_drift_into`` (x: (state_size,), u: (3,), coef: (n_coef,)); the scheme
    is that of this module. Pass the result as ``DrivenSystem.kernel``.
    """
    m = int(state_size)

    @numba.njit(nogil=True)
    def kernel(rng, n_paths, coef, phi, lq, n_sub, out_map, x0, z0, h, out_every, sums, status):
        _simulate_block(drift, m, rng, n_paths, coef, phi, lq, n_sub, out_map, x0, z0, h,
                        out_every, sums, status)

    return kernel


# --- settings and problem set-up ----------------------------------------------------------
def _integer_multiple(name: str, value: float, unit_step: float, unit_name: str) -> int:
    """k >= 1 with value = k * unit_step (relative tolerance 1e-9), else ParameterError."""
    ratio = value / unit_step
    k = int(round(ratio))
    if k < 1 or abs(ratio - k) > 1e-9 * max(1.0, ratio):
        raise range_error(name, value, "s", f"k * {unit_name} for an integer k >= 1, e.g. "
                          f"{max(k, 1) * unit_step:.6g} or {(max(k, 1) + 1) * unit_step:.6g}",
                          f"not a multiple of {unit_name} = {unit_step:.6g} s")
    return k


@dataclass(frozen=True)
class MonteCarloSettings:
    """Discretisation of a Monte Carlo run (validated; ``ParameterError`` names the field).

    Attributes
    ----------
    dt : float
        RK4 step h [s] (default 1/28 s).
    t_end : float
        End time [s]; an integer multiple of ``dt``.
    output_every : int
        Record the statistics every this many steps (output step ``output_every * dt``).
    block_size : int
        Samples per seed block (fixes which random numbers each sample uses).
    noise_substeps : int
        Exact filter sub-steps per half step; the filter path is then the one a run with
        step ``dt / noise_substeps`` samples (same seed), which :func:`step_accuracy` uses.
    """

    dt: float = DEFAULT_DT
    t_end: float = 60.0
    output_every: int = 1
    block_size: int = DEFAULT_BLOCK_SIZE
    noise_substeps: int = 1

    def __post_init__(self):
        object.__setattr__(self, "dt", positive("dt", self.dt, "s"))
        object.__setattr__(self, "t_end", positive("t_end", self.t_end, "s"))
        _integer_multiple("t_end", self.t_end, self.dt, "dt")
        for name in ("output_every", "block_size", "noise_substeps"):
            object.__setattr__(self, name, integer(name, getattr(self, name), lo=1))

    @classmethod
    def with_output_step(cls, *, dt: float = DEFAULT_DT, dt_output: float | None = None,
                         **kwargs) -> "MonteCarloSettings":
        """Settings with an output step ``dt_output`` [s] (an integer multiple of ``dt``;
        default: every step)."""
        dt = positive("dt", dt, "s")
        every = 1 if dt_output is None else _integer_multiple(
            "dt_output", positive("dt_output", dt_output, "s"), dt, "dt")
        return cls(dt=dt, output_every=every, **kwargs)

    @property
    def n_steps(self) -> int:
        """Number of RK4 steps to ``t_end``."""
        return int(round(self.t_end / self.dt))

    @property
    def times(self) -> np.ndarray:
        """Output times [s], from the integer step counter."""
        return np.arange(0, self.n_steps + 1, self.output_every) * self.dt


@dataclass(frozen=True, eq=False)
class DrivenSystem:
    """An ODE x' = f(x, u, c(t)) driven by u = C z of an exactly sampled linear input z (3,).

    ``coef`` (n_steps, 3, n_coef): coefficients at the stage times (t_k right limit,
    t_k + h/2, t_k + h left limit); ``phi``, ``lq`` (3, 3): exact transition of z over one
    sub-step dt / (2 noise_substeps) (Lq lower triangular); ``out_map`` (3, 3): C;
    ``x0`` (m,), ``z0`` (3,): start; ``kernel``: None for ``model.mechanical_drift_into``,
    else from :func:`make_block_kernel`.
    """

    coef: np.ndarray
    phi: np.ndarray
    lq: np.ndarray
    out_map: np.ndarray
    x0: np.ndarray
    z0: np.ndarray
    settings: MonteCarloSettings
    labels: tuple[str, ...]
    kernel: Callable | None = None
    max_omega_dt: float = float("nan")

    def get_kernel(self):
        """The compiled block kernel for this system."""
        if self.kernel is not None:
            return self.kernel
        _stamp_caches()
        return _kernel_n1 if self.x0.shape[0] == 4 else _kernel_any


def building_system(params: Parameters, settings: MonteCarloSettings, *,
                    coefficient_hook: Callable | None = None) -> DrivenSystem:
    """The cable-car SDE (3.4)-(3.6) as a :class:`DrivenSystem` (coefficients precomputed).

    ``coefficient_hook(t, coef) -> coef`` may replace the coefficients, ``t`` [s] the stage
    times (n_steps, 3) of ``coef`` (n_steps, 3, n_coef): a test seam, e.g. to switch off the
    non-linear blocks (``model.coefficient_offsets``) or to freeze the rope length.
    """
    n = params.rope.n_modes
    dt, n_steps = settings.dt, settings.n_steps
    alpha = sway.filter_alpha(params.sway)
    k = np.arange(n_steps, dtype=float)
    stage = np.stack([k * dt, (k + 0.5) * dt, (k + 1.0) * dt], axis=1)
    profile = TravelProfile(params.profile)
    for t_switch in profile.breakpoints:
        stage[np.abs(stage - t_switch) <= _SNAP * dt] = t_switch
    lva = [profile.evaluate(stage[:, j], side=side)
           for j, side in enumerate(("right", "right", "left"))]
    L, V, a = (np.stack([part[i] for part in lva], axis=1) for i in range(3))
    coef = np.empty((n_steps, 3, model.n_coefficients(n)))
    model.coefficients_into(model.physical_constants(params, filter_alpha=alpha), n, L, V, a,
                            coef)
    if coefficient_hook is not None:
        coef = np.ascontiguousarray(coefficient_hook(stage.copy(), coef), dtype=float)
        if coef.shape != (n_steps, 3, model.n_coefficients(n)):
            raise ParameterError(f"coefficient_hook returned shape {coef.shape}; valid: "
                                 f"{(n_steps, 3, model.n_coefficients(n))}")
    omega_dt = _largest_omega(coef, n) * dt
    if omega_dt.max() >= RK4_STABILITY_LIMIT:
        k, j = np.unravel_index(np.argmax(omega_dt), omega_dt.shape)
        raise range_error(
            "dt", dt, "s", f"(0, {dt * RK4_STABILITY_LIMIT / omega_dt.max():.4g})",
            f"RK4 is unstable for omega*dt >= {RK4_STABILITY_LIMIT:.3g}: the stiffest mode has "
            f"omega = {omega_dt.max() / dt:.4g} rad/s at t = {stage[k, j]:.4g} s "
            f"(L = {L[k, j]:.4g} m), omega*dt = {omega_dt.max():.3g}")
    phi, lq = sway.transition_factor(params.sway, dt / settings.noise_substeps / 2.0, alpha)
    amat, _ = sway.filter_matrices(params.sway, alpha)
    out_map = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], amat[1]])  # v0'' by Eq. (3.1)
    return DrivenSystem(coef=coef, phi=np.ascontiguousarray(phi), lq=np.ascontiguousarray(lq),
                        out_map=out_map, x0=np.zeros(model.mechanical_size(n)),
                        z0=sway.initial_state(params.sway), settings=settings,
                        labels=tuple(model.state_labels(n)),
                        max_omega_dt=float(omega_dt.max()))


def _largest_omega(coef: np.ndarray, n: int) -> np.ndarray:
    """Largest natural frequency [rad/s] per stage: max(omega_1..omega_N, omega_M), from the
    diagonal K_r of the stiffness block (Eq. 4.18) and omega_M^2 (KM block); a negative
    stiffness (unstable mode) counts as 0."""
    offs = model.coefficient_offsets(n)
    k_r = coef[..., offs[1]:offs[1] + n * n:n + 1]
    return np.sqrt(np.maximum(np.maximum(k_r.max(axis=-1), coef[..., offs[10]]), 0.0))


# --- running blocks -------------------------------------------------------------------------
@dataclass
class ChunkResult:
    """Statistics of a set of blocks, mergeable bit-exactly (:meth:`merge`).

    ``first_divergence``: (step index, sample index) of the earliest non-finite state, or None.
    """

    moments: PairwiseReduction = field(default_factory=PairwiseReduction)
    n_diverged: int = 0
    first_divergence: tuple[int, int] | None = None

    def merge(self, other: "ChunkResult") -> "ChunkResult":
        """Add ``other``'s blocks (in place; returns self)."""
        self.moments.merge(other.moments)
        self.n_diverged += other.n_diverged
        if other.first_divergence is not None and (
                self.first_divergence is None or other.first_divergence < self.first_divergence):
            self.first_divergence = other.first_divergence
        return self


def _validate_run(n_samples, seed) -> tuple[int, int]:
    """At least 2 samples: one sample has no variance (it came back as NaN with exit 0)."""
    return integer("n_samples", n_samples, lo=2), integer("seed", seed, lo=0)


def _block_rng(seed: int, block: int) -> np.random.Generator:
    """Generator of block ``block``: SeedSequence(seed).spawn(block + 1)[block], built directly."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(block,))))


def simulate_blocks(system: DrivenSystem, blocks: Iterable[int], *, seed: int, n_samples: int,
                    n_threads: int = 1, progress=None) -> ChunkResult:
    """Run the given seed blocks of an ensemble of ``n_samples`` and reduce their statistics.

    Block k holds samples [k B, min((k + 1) B, n_samples)), B = ``settings.block_size``. Up
    to ``n_threads`` blocks run at once (the kernels release the GIL); the result does not
    depend on ``n_threads``. ``progress(n_done, n_total)`` is called after each block.
    """
    n_samples, seed = _validate_run(n_samples, seed)
    st = system.settings
    bsize = st.block_size
    n_blocks = -(-n_samples // bsize)
    blocks = [int(b) for b in blocks]
    for b in blocks:
        if not 0 <= b < n_blocks:
            raise range_error("blocks", b, "-", f"an integer in [0, {n_blocks - 1}]",
                              f"{n_samples} samples make {n_blocks} blocks of {bsize}")
    n_threads = integer("n_threads", n_threads, lo=1)
    kernel = system.get_kernel()
    n_out = len(st.times)
    ny = system.x0.shape[0] + 3

    def one(block: int):
        n_b = min(bsize, n_samples - block * bsize)
        sums = np.empty((n_out, ny, 5))
        status = np.empty(3, dtype=np.int64)
        kernel(_block_rng(seed, block), n_b, system.coef, system.phi, system.lq,
               st.noise_substeps, system.out_map, system.x0, system.z0, st.dt, st.output_every,
               sums, status)
        return block, n_b, RunningMoments.from_shifted_sums(n_b, *np.moveaxis(sums, -1, 0)), status

    out = ChunkResult()
    total = sum(min(bsize, n_samples - b * bsize) for b in blocks)
    done = 0

    def collect(item):
        nonlocal done
        block, n_b, moments, status = item
        out.moments.add(block, moments)
        if status[2] > 0:
            out.merge(ChunkResult(PairwiseReduction(), int(status[2]),
                                  (int(status[0]), block * bsize + int(status[1]))))
        done += n_b
        if progress is not None:
            progress(done, total)

    if n_threads == 1 or len(blocks) == 1:
        for b in blocks:
            collect(one(b))
        return out
    with ThreadPoolExecutor(max_workers=n_threads) as pool:
        # a sliding window of 2 n_threads blocks in flight, collected in block order
        pending = deque(pool.submit(one, b) for b in blocks[:2 * n_threads])
        for b in blocks[2 * n_threads:]:
            item = pending.popleft().result()
            pending.append(pool.submit(one, b))
            collect(item)
        while pending:
            collect(pending.popleft().result())
    return out


def simulate_paths(system: DrivenSystem, rng: np.random.Generator, n_paths: int
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Sample paths at the output times, drawn one after the other from ``rng`` as in a block.

    With the generator of block k (``SeedSequence(seed, spawn_key=(k,))``) and its sample
    count these are exactly the samples whose statistics :func:`simulate_blocks` reduces
    (for per-path quantities such as maxima over time). Each sample is one kernel call,
    whose shift (the first sample of a call, see ``_simulate_block``) is the path itself.

    Returns
    -------
    paths : ndarray (n_paths, n_out, n_states)
        States at ``settings.times`` in ``system.labels`` order.
    diverged : ndarray (n_paths,) of bool
        Samples that reached a non-finite state.
    """
    n_paths = integer("n_paths", n_paths, lo=1)
    if not isinstance(rng, np.random.Generator):
        raise range_error("rng", rng, "-", "a numpy.random.Generator")
    st = system.settings
    kernel = system.get_kernel()
    sums = np.empty((len(st.times), system.x0.shape[0] + 3, 5))
    status = np.empty(3, dtype=np.int64)
    paths = np.empty((n_paths,) + sums.shape[:2])
    diverged = np.zeros(n_paths, dtype=bool)
    for p in range(n_paths):
        kernel(rng, 1, system.coef, system.phi, system.lq, st.noise_substeps, system.out_map,
               system.x0, system.z0, st.dt, st.output_every, sums, status)
        paths[p] = sums[..., 0]
        diverged[p] = status[2] > 0
    return paths, diverged


def run_chunk(params: Parameters, blocks: Iterable[int], *, seed: int, n_samples: int,
              settings: MonteCarloSettings | None = None,
              coefficient_hook: Callable | None = None, n_threads: int = 1) -> ChunkResult:
    """The pure chunk function: statistics of seed ``blocks`` of an ``n_samples`` ensemble.

    A function of its arguments only (no global state), for parallel back-ends: merging the
    :class:`ChunkResult` of any partition of ``range(n_blocks)`` gives bit-identical results.
    """
    system = building_system(params, settings or MonteCarloSettings(),
                             coefficient_hook=coefficient_hook)
    return simulate_blocks(system, blocks, seed=seed, n_samples=n_samples, n_threads=n_threads)


def _progress_callback(progress, n_samples: int):
    """(callback, closer) for ``progress``: None -> tqdm on a terminal, True/False, callable."""
    if callable(progress) and not isinstance(progress, bool):
        return progress, lambda: None
    if progress is False or (progress is None and not sys.stderr.isatty()):
        return None, lambda: None
    from tqdm.auto import tqdm
    bar = tqdm(total=n_samples, unit="sample", desc="Monte Carlo", file=sys.stderr,
               leave=False, delay=0.5)  # shown only on runs longer than 0.5 s

    def update(done, total):
        bar.update(done - bar.n)

    return update, bar.close


def ensemble_statistics(result: ChunkResult, system: DrivenSystem, *, params, seed: int,
                        n_samples: int) -> EnsembleStatistics:
    """The :class:`EnsembleStatistics` of all blocks of an ``n_samples`` ensemble (e.g. the
    merged :func:`run_chunk` results of a parallel back-end), with the divergence report."""
    st = system.settings
    moments = result.moments.result()
    if moments.count != n_samples:
        raise ValueError(f"the blocks hold {moments.count} samples, not n_samples = {n_samples}")
    if result.first_divergence is None:
        success = True
        message = (f"{n_samples} samples, dt = {st.dt:.6g} s, {st.n_steps} RK4 steps; "
                   f"max omega*dt = {system.max_omega_dt:.3g}")
    else:
        step, sample = result.first_divergence
        success = False
        message = (f"{result.n_diverged} of {n_samples} samples diverged (non-finite state); "
                   f"the first at t = {step * st.dt:.6g} s (step {step}) in sample {sample}; "
                   f"max omega*dt = {system.max_omega_dt:.3g} (RK4 stable below "
                   f"{RK4_STABILITY_LIMIT:.3g})")
    return EnsembleStatistics.from_moments(
        moments, st.times, system.labels, seed=seed, block_size=st.block_size,
        dt=st.dt, params=params, success=success, message=message,
        n_diverged=result.n_diverged, settings=st)


def run_montecarlo(params: Parameters | None = None, *, n_samples: int = 1000, seed: int = 0,
                   dt: float = DEFAULT_DT, t_end: float = 60.0, dt_output: float | None = None,
                   block_size: int = DEFAULT_BLOCK_SIZE, noise_substeps: int = 1,
                   n_threads: int | None = None, progress=None,
                   coefficient_hook: Callable | None = None) -> EnsembleStatistics:
    """Monte Carlo statistics of Eqs. (3.4)-(3.6) (see the module docstring for the scheme).

    Parameters
    ----------
    params : Parameters, optional
        Model parameters (default: the paper's case).
    n_samples : int >= 1
        Number of sample paths.
    seed : int >= 0
        Root of the ``numpy.random.SeedSequence`` tree (block k: spawn key (k,)).
    dt : float
        RK4 step [s]. Steps with max omega*dt >= 2.83 (RK4 unstable) raise ParameterError;
        the default 1/28 s gives 2.27 at L0 (``EnsembleStatistics.message`` reports it).
    t_end : float
        End time [s], an integer multiple of ``dt``.
    dt_output : float, optional
        Output step [s], an integer multiple of ``dt``; default every step.
    block_size, noise_substeps : int
        See :class:`MonteCarloSettings`.
    n_threads : int, optional
        Threads (default: the CPU count, at most the number of blocks). No effect on results.
    progress : None, bool or callable
        None: a tqdm bar when stderr is a terminal; True/False: force on/off; a callable is
        called as ``progress(n_done, n_total)`` after each block.
    coefficient_hook : callable, optional
        Test seam, see :func:`building_system`.

    Returns
    -------
    EnsembleStatistics
        ``success`` is False, with the time and sample in ``message``, if a sample diverged.
    """
    params = Parameters() if params is None else params
    n_samples, seed = _validate_run(n_samples, seed)
    settings = MonteCarloSettings.with_output_step(dt=dt, dt_output=dt_output, t_end=t_end,
                                                   block_size=block_size,
                                                   noise_substeps=noise_substeps)
    n_blocks = -(-n_samples // settings.block_size)
    n_threads = min(os.cpu_count() or 1, n_blocks) if n_threads is None else integer(
        "n_threads", n_threads, lo=1)
    system = building_system(params, settings, coefficient_hook=coefficient_hook)
    callback, close = _progress_callback(progress, n_samples)
    try:
        result = simulate_blocks(system, range(n_blocks), seed=seed, n_samples=n_samples,
                                 n_threads=n_threads, progress=callback)
    finally:
        close()
    return ensemble_statistics(result, system, params=params, seed=seed, n_samples=n_samples)


# --- step-size accuracy -------------------------------------------------------------------
@dataclass(frozen=True)
class StepAccuracy:
    """Change of the statistics when the step is refined on the same noise paths.

    ``mean_error``, ``variance_error`` (n_states,): max over time of |coarse - fine|, relative
    to the peak of |fine| of each curve; ``mc_rel_accuracy`` is their maximum.
    """

    mc_rel_accuracy: float
    mean_error: np.ndarray
    variance_error: np.ndarray
    labels: tuple[str, ...]
    coarse: EnsembleStatistics = field(repr=False)
    fine: EnsembleStatistics = field(repr=False)


def compare_statistics(coarse: EnsembleStatistics, fine: EnsembleStatistics
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Per state: max_t |coarse - fine| / max_t |fine| for the mean and the variance (0 where
    both curves vanish). The two runs must share output times."""
    if coarse.times.shape != fine.times.shape or not np.allclose(coarse.times, fine.times,
                                                                 rtol=0, atol=1e-9):
        raise ValueError("coarse and fine runs have different output times")

    def rel(a, b):
        peak = np.max(np.abs(b), axis=0)
        err = np.max(np.abs(a - b), axis=0)
        return np.where(peak > 0, err / np.where(peak > 0, peak, 1.0), np.where(err > 0, np.inf, 0))

    return rel(coarse.means, fine.means), rel(coarse.variances, fine.variances)


def step_accuracy(params: Parameters | None = None, *, n_samples: int = 1000, seed: int = 0,
                  dt: float = DEFAULT_DT, refine: int = 8, t_end: float = 60.0,
                  n_threads: int | None = None) -> StepAccuracy:
    """``mc_rel_accuracy`` of step ``dt``: compare with a run at ``dt / refine`` on the same paths.

    The coarse run samples its filter path exactly on the fine run's half-step grid
    (``noise_substeps = refine``) with the same seed, so both runs see the identical noise;
    the difference of their statistics is the step error of the coarse run alone.
    """
    refine = integer("refine", refine, lo=2)
    coarse = run_montecarlo(params, n_samples=n_samples, seed=seed, dt=dt, t_end=t_end,
                            noise_substeps=refine, n_threads=n_threads, progress=False)
    fine = run_montecarlo(params, n_samples=n_samples, seed=seed, dt=dt / refine, t_end=t_end,
                          dt_output=dt, n_threads=n_threads, progress=False)
    mean_err, var_err = compare_statistics(coarse, fine)
    return StepAccuracy(float(max(mean_err.max(), var_err.max())), mean_err, var_err,
                        coarse.labels, coarse, fine)
