"""Design quantities of one configuration, and design sweeps over parameter grids.

Response quantities (per configuration)
---------------------------------------
The rope's absolute lateral displacement at mid-length (``model.mid_span_displacement``,
Eq. 2.7) is linear in the state Y = [q_1..q_N, q_1'..q_N', u_M, u_M', v0, v0', X]::

    v_mid(t)  = a(t) . Y,   a: phi_n = sin(n pi / 2) on q_n, c(t) = (1 + Psi_L(t)) / 2 on v0
    v_mid'(t) = b(t) . Y,   b: phi_n on q_n', c(t) on v0', c'(t) on v0

with c'(t) = (1/2) dPsi_L/dL * V(t) (the slow change of the sway shape at the car as the
rope lengthens; Psi_L = Psi((Z0 - L)/Z0) is a cubic in L, so its central difference is exact
to rounding). So under equivalent linearization (EL, Gaussian) the mean, the variance and
the correlation of v_mid and v_mid' follow from the EL mean vector and covariance matrix.

Exceedance of a clearance C (|v_mid| > C at some time of the run):

* EL: Rice's formula for the expected number of up-crossings of +C and of down-crossings
  of -C by the non-stationary Gaussian process v_mid (mean m, sd s; derivative mean m',
  sd s'; correlation rho)::

      nu+(C, t) = phi(z) / s * [s_c phi(mu_c / s_c) + mu_c Phi(mu_c / s_c)],
      z = (C - m) / s,  mu_c = m' + rho s' z,  s_c = s' sqrt(1 - rho^2)

  E[N] = P(|v_mid(0)| > C) + int_0^T (nu+(C, t) + nu-(-C, t)) dt (trapezoidal rule on the
  output grid), and **P = 1 - exp(-E[N])** (crossings as a Poisson stream). E[N] itself
  bounds P from above; both over-estimate P when crossings come in clumps, as they do for
  the narrow-band response near resonance (one exceeding path crosses at several
  consecutive peaks). max_t P(|v_mid(t)| > C) bounds P from below (``p_exceed_lower_el``).
* Monte Carlo: the fraction of sample paths whose |v_mid| exceeds C at any output time,
  with its binomial standard error sqrt(p (1 - p) / n). The per-path maxima come from the
  Monte Carlo engine's own compiled block kernel called one path at a time with the
  block's generator: the same random numbers and
  scheme as :func:`building_sway.montecarlo.engine.run_montecarlo`
  (:func:`building_sway.montecarlo.engine.simulate_paths`).

Sweeps
------
:func:`run_sweep` evaluates these quantities on the Cartesian grid of ``NAME=START:STOP:COUNT``
axes (:func:`parse_axis`) over any numeric parameter, chunked over a
:mod:`building_sway.ensemble.runs` back-end and optionally stored for resumption. Monte Carlo
point i, block k draws from ``SeedSequence(seed, spawn_key=(i, k))``
(``common_random_numbers``: ``(k,)`` for every point, the blocks of the ``montecarlo``
command).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
from scipy.special import ndtr

from .. import model
from ..errors import ParameterError
from ..params import Parameters, field_info, resolve_name
from ..validation import choice, positive, range_error
from ..profile import TravelProfile
from ..montecarlo.stats import PairwiseReduction, RunningMoments

__all__ = ["METHODS", "SweepAxis", "parse_axis", "sweep_points", "mid_span_maps",
           "upcrossing_rate", "Envelope", "ELResponse", "el_response", "PathChunk",
           "path_chunk", "MCResponse", "mc_response", "mc_design_response", "point_metrics",
           "SweepResult",
           "run_sweep"]

METHODS = ("el", "mc", "both")
_INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)


# --- sweep axes -----------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepAxis:
    """One swept parameter: ``count`` values from ``start`` to ``stop`` (inclusive, evenly
    spaced). ``name`` is the field name, ``given`` the name or symbol as typed."""

    name: str
    start: float
    stop: float
    count: int
    given: str = ""

    @property
    def values(self) -> tuple:
        vals = np.linspace(self.start, self.stop, self.count)
        if field_info()[self.name]["integer"]:
            return tuple(int(round(v)) for v in vals)
        return tuple(float(v) for v in vals)

    @property
    def unit(self) -> str:
        return field_info()[self.name]["unit"]


def parse_axis(text: str) -> SweepAxis:
    """``NAME=START:STOP:COUNT`` (name or paper symbol) as a :class:`SweepAxis`.

    Raises ParameterError naming the problem: no ``=``, not three numbers, COUNT not an
    integer >= 1, an unknown or non-numeric parameter, non-integer values of an integer
    parameter.
    """
    form = "NAME=START:STOP:COUNT, e.g. V=2:6:9"
    if not isinstance(text, str) or "=" not in text:
        raise ParameterError(f"--param {text!r} is malformed; expected {form}")
    key, spec = (s.strip() for s in text.split("=", 1))
    _, name = resolve_name(key)
    info = field_info()[name]
    if info["choices"] is not None:
        raise ParameterError(f"--param {text!r}: {name} is not numeric (one of "
                             f"{', '.join(map(repr, info['choices']))}); only numeric "
                             "parameters can be swept")
    parts = spec.split(":")
    if len(parts) != 3:
        raise ParameterError(f"--param {text!r} is malformed; expected {form}")
    try:
        start, stop = float(parts[0]), float(parts[1])
    except ValueError:
        raise ParameterError(f"--param {text!r}: START and STOP must be numbers; expected "
                             f"{form}") from None
    if not (math.isfinite(start) and math.isfinite(stop)):
        raise ParameterError(f"--param {text!r}: START and STOP must be finite")
    try:
        count = int(parts[2])
    except ValueError:
        raise ParameterError(f"--param {text!r}: COUNT = {parts[2]!r} is not an integer; "
                             f"expected {form}") from None
    if count < 1:
        raise ParameterError(f"--param {text!r}: COUNT = {count} is invalid; valid range: "
                             "an integer in [1, inf)")
    if count == 1 and start != stop:
        raise ParameterError(f"--param {text!r}: COUNT = 1 needs START = STOP")
    axis = SweepAxis(name, start, stop, count, key)
    if info["integer"] and not np.allclose(np.linspace(start, stop, count), axis.values,
                                           rtol=0, atol=1e-9):
        raise ParameterError(f"--param {text!r}: {name} is an integer parameter but the "
                             "range gives non-integer values")
    return axis


def sweep_points(base: Parameters, axes: Sequence[SweepAxis]) -> list[Parameters]:
    """Parameters of every grid point (first axis slowest), each validated.

    Raises ParameterError naming the point and the parameter if a combination is invalid.
    """
    names = [ax.name for ax in axes]
    if len(set(names)) != len(names):
        raise ParameterError(f"a parameter is swept twice: {', '.join(names)}")
    out = []
    for values in itertools.product(*(ax.values for ax in axes)):
        point = dict(zip(names, values))
        try:
            out.append(base.replace(**point))
        except ParameterError as exc:
            where = ", ".join(f"{k} = {v:g}" for k, v in point.items())
            raise ParameterError(f"sweep point {where}: {exc}") from None
    return out


# --- the mid-span displacement as a linear map of the state ---------------------------------
def mid_span_maps(params: Parameters, times) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(a, b, L)``: v_mid = a . Y and v_mid' = b . Y at ``times`` (see the module notes).

    Returns
    -------
    a, b : ndarray (n_t, 2N + 5)
    L : ndarray (n_t,)
        Rope length [m].
    """
    n = params.rope.n_modes
    times = np.asarray(times, dtype=float)
    L, V, _ = TravelProfile(params.profile).evaluate(times)
    h = 1e-3  # m; Psi_L is a cubic in L: the central difference is exact up to rounding
    dpsi_dl = (model.sway_shape_factor(params, L + h)
               - model.sway_shape_factor(params, L - h)) / (2.0 * h)
    phi = np.sin(np.arange(1, n + 1) * np.pi / 2.0)
    size = model.state_size(n)
    a = np.zeros((times.size, size))
    b = np.zeros((times.size, size))
    a[:, :n] = phi
    a[:, 2 * n + 2] = 0.5 * (1.0 + model.sway_shape_factor(params, L))  # v0
    b[:, n:2 * n] = phi  # q_n'
    b[:, 2 * n + 3] = a[:, 2 * n + 2]  # v0'
    b[:, 2 * n + 2] = 0.5 * dpsi_dl * V  # v0: c'(t) = (1/2) dPsi_L/dL dL/dt
    return a, b, L


def upcrossing_rate(level, mean, sd, dmean, dsd, rho) -> np.ndarray:
    """Rice's expected rate [1/s] of up-crossings of ``level`` by a Gaussian process with
    mean ``mean``, sd ``sd``, derivative mean ``dmean``, derivative sd ``dsd`` and
    correlation ``rho`` of the process and its derivative (arrays over time). Zero where
    ``sd`` = 0 (a deterministic value crosses no level at random)."""
    mean, sd, dmean, dsd, rho = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in
                                                      (mean, sd, dmean, dsd, rho)))
    ok = sd > 0.0
    s = np.where(ok, sd, 1.0)
    z = (level - mean) / s
    mu_c = dmean + np.clip(rho, -1.0, 1.0) * dsd * z
    s_c = dsd * np.sqrt(np.maximum(1.0 - rho * rho, 0.0))
    pos = s_c > 0.0
    sc = np.where(pos, s_c, 1.0)
    u = mu_c / sc
    inner = np.where(pos, sc * _INV_SQRT_2PI * np.exp(-0.5 * u * u) + mu_c * ndtr(u),
                     np.maximum(mu_c, 0.0))
    return np.where(ok, _INV_SQRT_2PI * np.exp(-0.5 * z * z) / s * inner, 0.0)


# --- response envelopes ---------------------------------------------------------------------
@dataclass(frozen=True)
class Envelope:
    """Mean and standard deviation of v_mid [m] and u_M [m] over time, for one method.

    All arrays have shape (n_t,); ``length`` is the rope length L(t) [m].
    """

    method: str
    times: np.ndarray
    length: np.ndarray
    mean_v: np.ndarray
    sd_v: np.ndarray
    mean_u: np.ndarray
    sd_u: np.ndarray

    def peaks(self) -> dict[str, float]:
        """Peak |mean| and peak sd of v_mid and uM, with their times [s] and lengths [m]."""
        out = {}
        for q, mean, sd in (("v_mid", self.mean_v, self.sd_v), ("uM", self.mean_u, self.sd_u)):
            for what, curve in (("abs_mean", np.abs(mean)), ("sd", sd)):
                if not np.all(np.isfinite(curve)):
                    out.update({f"peak_{what}_{q}": math.nan, f"t_peak_{what}_{q}": math.nan,
                                f"L_peak_{what}_{q}": math.nan})
                    continue
                i = int(np.argmax(curve))
                out[f"peak_{what}_{q}"] = float(curve[i])
                out[f"t_peak_{what}_{q}"] = float(self.times[i])
                out[f"L_peak_{what}_{q}"] = float(self.length[i])
        return out


@dataclass(frozen=True)
class ELResponse:
    """v_mid and u_M under equivalent linearization, with what Rice's formula needs.

    ``dmean_v``, ``dsd_v`` (n_t,): mean and sd of v_mid' [m/s]; ``rho`` (n_t,): correlation
    of v_mid and v_mid' (0 where a variance vanishes).
    """

    envelope: Envelope
    dmean_v: np.ndarray
    dsd_v: np.ndarray
    rho: np.ndarray
    params: Parameters
    success: bool
    message: str

    def expected_crossings(self, clearance) -> np.ndarray:
        """E[N]: expected exceedances of |v_mid| > C (crossings of +-C, plus the probability
        of starting beyond), for each clearance C [m] (scalar or array)."""
        env = self.envelope
        c = np.atleast_1d(np.asarray(clearance, dtype=float))
        out = np.empty(c.shape)
        m, s = env.mean_v, env.sd_v
        for j, level in enumerate(c):
            rate = (upcrossing_rate(level, m, s, self.dmean_v, self.dsd_v, self.rho)
                    + upcrossing_rate(level, -m, s, -self.dmean_v, self.dsd_v, self.rho))
            if s[0] > 0:
                start = ndtr((-level - m[0]) / s[0]) + 1.0 - ndtr((level - m[0]) / s[0])
            else:
                start = float(abs(m[0]) > level)
            out[j] = start + np.trapezoid(rate, env.times)
        return out if np.ndim(clearance) else out[0]

    def p_exceed(self, clearance):
        """P(|v_mid| > C during the run) ~ 1 - exp(-E[N]) (Poisson crossings)."""
        return -np.expm1(-self.expected_crossings(clearance))

    def p_exceed_lower(self, clearance):
        """max_t P(|v_mid(t)| > C): a lower bound of the exceedance probability of the
        Gaussian model (exceeding at the worst single time implies exceeding in the run)."""
        env = self.envelope
        c = np.atleast_1d(np.asarray(clearance, dtype=float))[:, None]
        m, s = env.mean_v[None, :], env.sd_v[None, :]
        ok = s > 0
        ss = np.where(ok, s, 1.0)
        with np.errstate(invalid="ignore"):
            p = np.where(ok, ndtr((-c - m) / ss) + 1.0 - ndtr((c - m) / ss),
                         (np.abs(m) > c).astype(float))
        out = p.max(axis=1)
        return out if np.ndim(clearance) else float(out[0])


def el_response(params: Parameters, times) -> ELResponse:
    """The :class:`ELResponse` of ``params`` on the output grid ``times`` [s] (from 0)."""
    from ..moments.linearization import equivalent_linearization

    times = np.asarray(times, dtype=float)
    res = equivalent_linearization(params, times=times)
    a, b, L = mid_span_maps(params, times)
    P = res.covariances
    n = params.rope.n_modes
    with np.errstate(invalid="ignore", divide="ignore"):
        var_v = np.einsum("ti,tij,tj->t", a, P, a)
        var_d = np.einsum("ti,tij,tj->t", b, P, b)
        cov = np.einsum("ti,tij,tj->t", a, P, b)
        sd_v, sd_d = np.sqrt(np.maximum(var_v, 0.0)), np.sqrt(np.maximum(var_d, 0.0))
        denom = sd_v * sd_d
        rho = np.where(denom > 0, cov / np.where(denom > 0, denom, 1.0), 0.0)
    iu = 2 * n
    env = Envelope("el", times, L, np.einsum("ti,ti->t", a, res.means), sd_v,
                   res.means[:, iu], np.sqrt(np.maximum(P[:, iu, iu], 0.0)))
    return ELResponse(env, np.einsum("ti,ti->t", b, res.means), sd_d, np.clip(rho, -1, 1),
                      params, res.success, res.message)


# --- Monte Carlo sample paths ---------------------------------------------------------------
@dataclass
class PathChunk:
    """Per-path results of some seed blocks (mergeable, bit-exact under any chunking).

    ``moments``: reduction over blocks of the per-time statistics of [v_mid, uM] (n_t, 2);
    ``maxima``: block -> max over output times of |v_mid| of each path of the block [m];
    ``n_diverged``: paths with a non-finite state.
    """

    moments: PairwiseReduction = field(default_factory=PairwiseReduction)
    maxima: dict = field(default_factory=dict)
    n_diverged: int = 0

    def merge(self, other: "PathChunk") -> "PathChunk":
        """Add ``other``'s blocks (in place; returns self)."""
        self.moments.merge(other.moments)
        for k, v in other.maxima.items():
            if k in self.maxima:
                raise ValueError(f"block {k} is in both path chunks")
            self.maxima[k] = v
        self.n_diverged += other.n_diverged
        return self


def path_chunk(params: Parameters, blocks: Iterable[int], *, seed: int, n_samples: int,
               settings=None, spawn_prefix: tuple[int, ...] = ()) -> PathChunk:
    """Sample paths of seed ``blocks`` of an ``n_samples`` ensemble, reduced to a
    :class:`PathChunk` (a pure chunk function).

    Block k draws from ``SeedSequence(seed, spawn_key=spawn_prefix + (k,))``; with the empty
    prefix these are the paths of :func:`building_sway.montecarlo.engine.run_montecarlo`.
    """
    from ..montecarlo import engine as mc

    settings = mc.MonteCarloSettings() if settings is None else settings
    n_samples, seed = mc._validate_run(n_samples, seed)
    system = mc.building_system(params, settings)
    bsize = settings.block_size
    n_blocks = -(-n_samples // bsize)
    a, _, _ = mid_span_maps(params, settings.times)
    n = params.rope.n_modes
    out = PathChunk()
    for block in blocks:
        block = int(block)
        if not 0 <= block < n_blocks:
            raise range_error("blocks", block, "-", f"an integer in [0, {n_blocks - 1}]")
        rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(
            seed, spawn_key=tuple(spawn_prefix) + (block,))))
        paths, diverged = mc.simulate_paths(system, rng, min(bsize, n_samples - block * bsize))
        out.n_diverged += int(diverged.sum())
        outputs = np.stack([np.einsum("pti,ti->pt", paths, a), paths[:, :, 2 * n]], axis=-1)
        with np.errstate(invalid="ignore", over="ignore"):
            out.moments.add(block, RunningMoments.from_samples(outputs))
            out.maxima[block] = np.max(np.abs(outputs[:, :, 0]), axis=1)
    return out


@dataclass(frozen=True)
class MCResponse:
    """v_mid and u_M by Monte Carlo: envelope, per-time standard errors, per-path maxima.

    ``se_mean``, ``se_var`` (n_t, 2): standard errors of the mean and variance of
    [v_mid, uM]; ``var`` (n_t, 2) the variances; ``maxima`` (n_samples,): max_t |v_mid| of
    each path [m].
    """

    envelope: Envelope
    var: np.ndarray
    se_mean: np.ndarray
    se_var: np.ndarray
    maxima: np.ndarray
    n_samples: int
    seed: int
    n_diverged: int
    success: bool
    message: str

    def p_exceed(self, clearance) -> tuple[Any, Any]:
        """(p, se): fraction of paths with max |v_mid| > C and sqrt(p (1 - p) / n)."""
        c = np.asarray(clearance, dtype=float)
        p = np.mean(self.maxima[:, None] > np.atleast_1d(c)[None, :], axis=0)
        se = np.sqrt(p * (1.0 - p) / self.n_samples)
        return (p, se) if c.ndim else (float(p[0]), float(se[0]))


def mc_response(chunk: PathChunk, params: Parameters, *, seed: int, n_samples: int,
                settings=None) -> MCResponse:
    """The :class:`MCResponse` of all blocks of an ensemble (merged :func:`path_chunk`\\ s)."""
    from ..montecarlo import engine as mc

    settings = mc.MonteCarloSettings() if settings is None else settings
    moments = chunk.moments.result()
    if moments.count != n_samples:
        raise ValueError(f"the blocks hold {moments.count} samples, not n_samples = {n_samples}")
    times = settings.times
    L = TravelProfile(params.profile).length(times)
    var = moments.variance
    sd = np.sqrt(np.maximum(var, 0.0))
    mean = moments.mean
    env = Envelope("mc", times, L, mean[:, 0], sd[:, 0], mean[:, 1], sd[:, 1])
    maxima = np.concatenate([chunk.maxima[k] for k in sorted(chunk.maxima)])
    ok = chunk.n_diverged == 0
    msg = (f"{n_samples} samples, dt = {settings.dt:.6g} s" if ok else
           f"{chunk.n_diverged} of {n_samples} samples diverged (non-finite state)")
    return MCResponse(env, var, moments.se_mean, moments.se_variance, maxima, n_samples, seed,
                      chunk.n_diverged, ok, msg)


def mc_design_response(params: Parameters, *, n_samples: int = 1000, seed: int = 0,
                       settings=None, backend=None, blocks_per_chunk: int = 4,
                       progress=None) -> MCResponse:
    """:class:`MCResponse` of ``params`` with the blocks of the ``montecarlo`` command
    (``SeedSequence(seed, spawn_key=(k,))``), chunked over a back-end (default in-process)."""
    from ..montecarlo import engine as mc
    from .runs import chunk_ranges, run_chunked

    settings = mc.MonteCarloSettings() if settings is None else settings
    n_samples, seed = mc._validate_run(n_samples, seed)
    n_blocks = -(-n_samples // settings.block_size)
    total = PathChunk()
    run_chunked(path_chunk, [(params, range(a, b)) for a, b in
                             chunk_ranges(n_blocks, blocks_per_chunk)],
                lambda i, part: total.merge(part), backend=backend,
                kwargs=dict(seed=seed, n_samples=n_samples, settings=settings),
                progress=progress, desc="Monte Carlo paths", key="paths")
    return mc_response(total, params, seed=seed, n_samples=n_samples, settings=settings)


# --- one sweep point ------------------------------------------------------------------------
def point_metrics(params: Parameters, *, method: str, clearance: float, settings=None,
                  seed: int = 0, n_samples: int = 1000,
                  spawn_prefix: tuple[int, ...] = ()) -> dict[str, float]:
    """Design quantities of one configuration: peaks (with ``_el`` / ``_mc`` suffixes),
    exceedance probabilities, resonance passage (``t_resonance`` [s], ``L_resonance`` [m])."""
    from ..montecarlo import engine as mc
    from ..frequencies import crossing

    settings = mc.MonteCarloSettings() if settings is None else settings
    cross = crossing(params, t_end=settings.t_end)
    row = {"t_resonance": math.nan if cross is None else cross[0],
           "L_resonance": math.nan if cross is None else cross[1]}
    if method in ("el", "both"):
        el = el_response(params, settings.times)
        row.update({f"{k}_el": v for k, v in el.envelope.peaks().items()})
        n_exp = float(el.expected_crossings(clearance))
        row.update(expected_crossings_el=n_exp, p_exceed_el=float(-math.expm1(-n_exp)),
                   p_exceed_lower_el=el.p_exceed_lower(clearance), success_el=float(el.success))
    if method in ("mc", "both"):
        n_blocks = -(-n_samples // settings.block_size)
        chunk = path_chunk(params, range(n_blocks), seed=seed, n_samples=n_samples,
                           settings=settings, spawn_prefix=spawn_prefix)
        res = mc_response(chunk, params, seed=seed, n_samples=n_samples, settings=settings)
        row.update({f"{k}_mc": v for k, v in res.envelope.peaks().items()})
        p, se = res.p_exceed(clearance)
        row.update(p_exceed_mc=p, se_p_exceed_mc=se, success_mc=float(res.success))
    return row


def _sweep_chunk(points, *, method, clearance, settings, seed, n_samples, common_random_numbers):
    """Chunk function of :func:`run_sweep`: ``points`` = [(index, Parameters)] -> arrays."""
    rows = [point_metrics(p, method=method, clearance=clearance, settings=settings, seed=seed,
                          n_samples=n_samples,
                          spawn_prefix=() if common_random_numbers else (int(i),))
            for i, p in points]
    out = {"point": np.array([int(i) for i, _ in points], dtype=np.int64)}
    for key in rows[0]:
        out[key] = np.array([r[key] for r in rows], dtype=float)
    return out


# --- sweeps ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepResult:
    """A design sweep: one row per grid point (first axis slowest).

    ``columns``: ``{name: (n_points,) array}``: ``point``, the swept parameters (field
    names), ``clearance``, then :func:`point_metrics`' quantities. ``run``: the
    :class:`~building_sway.ensemble.runs.ChunkedRun`.
    """

    axes: tuple[SweepAxis, ...]
    columns: dict
    method: str
    clearance: float
    n_samples: int
    seed: int
    base: Parameters
    run: Any
    results_dir: Path | None
    messages: tuple[str, ...] = ()

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(ax.count for ax in self.axes)

    def grid(self, name: str) -> np.ndarray:
        """Column ``name`` reshaped to the grid (axis order as given)."""
        if name not in self.columns:
            raise KeyError(f"no column {name!r}; columns: {', '.join(self.columns)}")
        return np.asarray(self.columns[name]).reshape(self.shape)


def run_sweep(base: Parameters | None, axes: Sequence[SweepAxis], *, clearance: float,
              method: str = "el", n_samples: int = 1000, seed: int = 0, settings=None,
              backend=None, results=None, resume: bool = False,
              points_per_chunk: int | None = None, recompute_corrupt: bool = False,
              common_random_numbers: bool = False, progress=None) -> SweepResult:
    """Design quantities on the grid of ``axes`` around ``base`` (see the module notes).

    Parameters
    ----------
    base : Parameters, optional
        The fixed parameters (default: the paper's case).
    axes : sequence of SweepAxis
    clearance : float
        Clearance C [m] > 0 of the exceedance probability.
    method : {"el", "mc", "both"}
        Equivalent linearization (default), Monte Carlo, or both.
    n_samples, seed : int
        Monte Carlo samples per point and root seed.
    settings : MonteCarloSettings, optional
        Output grid of both methods (and the Monte Carlo step); default every 1/28 s to 60 s.
    backend, results, resume, recompute_corrupt, progress
        As :func:`building_sway.ensemble.runs.montecarlo_ensemble`.
    points_per_chunk : int, optional
        Default 4 points (EL) or 1 (Monte Carlo).
    common_random_numbers : bool
        Use the same random numbers at every point (smoother maps, correlated errors).
    """
    from ..montecarlo import engine as mc
    from .runs import chunk_ranges, run_chunked
    from .resultstore import ResultStore, decode_arrays, encode_arrays

    base = Parameters() if base is None else base
    choice("method", method, METHODS)
    clearance = positive("clearance", clearance, "m")
    axes = tuple(axes)
    if not axes:
        raise ParameterError("a sweep needs at least one --param NAME=START:STOP:COUNT")
    settings = mc.MonteCarloSettings() if settings is None else settings
    n_samples, seed = mc._validate_run(n_samples, seed)
    points = sweep_points(base, axes)
    per = points_per_chunk or (4 if method == "el" else 1)
    chunks = chunk_ranges(len(points), per)
    store = None
    if results is not None:
        identity = {"kind": "sweep", "base": base.flat(),
                    "axes": [[ax.name, ax.start, ax.stop, ax.count] for ax in axes],
                    "method": method, "clearance": float(clearance), "seed": seed,
                    "n_samples": n_samples, "settings": asdict(settings),
                    "common_random_numbers": bool(common_random_numbers)}
        store = ResultStore.open_run(results, identity=identity, chunks=chunks, resume=resume,
                                     recompute_corrupt=recompute_corrupt)
        chunks = [tuple(c) for c in store.chunks]
    elif resume:
        raise ParameterError("resume needs a results directory")
    parts: dict[int, dict] = {}
    run = run_chunked(
        _sweep_chunk, [([(i, points[i]) for i in range(a, b)],) for a, b in chunks],
        lambda i, arrays: parts.__setitem__(i, arrays), backend=backend, store=store,
        encode=encode_arrays, decode=decode_arrays,
        kwargs=dict(method=method, clearance=float(clearance), settings=settings, seed=seed,
                    n_samples=n_samples, common_random_numbers=bool(common_random_numbers)),
        progress=progress, desc="sweep", key="sweep")
    merged = {k: np.concatenate([parts[i][k] for i in sorted(parts)]) for k in parts[0]}
    order = np.argsort(merged["point"])
    columns = {"point": merged["point"][order]}
    grid = list(itertools.product(*(ax.values for ax in axes)))
    for j, ax in enumerate(axes):
        columns[ax.name] = np.array([g[j] for g in grid], dtype=float)
    columns["clearance"] = np.full(len(points), float(clearance))
    for k, v in merged.items():
        if k != "point":
            columns[k] = v[order]
    if store is not None:
        store.finish()
    return SweepResult(axes, columns, method, float(clearance), n_samples, seed, base, run,
                       None if store is None else store.path,
                       tuple(store.messages) if store is not None else ())
