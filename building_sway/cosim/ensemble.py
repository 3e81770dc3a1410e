"""Ensembles through co-simulation: many seeds of a system, the Monte Carlo statistics object.

Sample i of an ensemble runs the system with the integer parameter ``seed_parameter``
(default ``building.seed``, the noise seed of the BuildingSway FMU) set to ``seed + i``.
Samples are grouped in blocks of ``block_size``; every block gives a
:class:`~building_sway.montecarlo.stats.RunningMoments` of the recorded outputs, and the blocks are
reduced over the fixed binary tree of :class:`~building_sway.montecarlo.stats.PairwiseReduction`, so
the statistics are bit-identical whatever the number of worker processes. The result is the
same :class:`~building_sway.montecarlo.stats.EnsembleStatistics` as the in-process Monte Carlo engine
(:func:`building_sway.montecarlo.engine.run_montecarlo`), with ``labels`` naming the statistics
columns (for the standard system by default the engine's state labels q1, q1_dot, uM,
uM_dot, v0, v0_dot, X).

Workers are separate processes (``spawn``, single-threaded BLAS unless the environment
says otherwise): each loads the system once, instantiates its FMUs once and reuses them
for all its samples with ``fmi2Reset`` (:class:`Master`). A
sample whose run fails (FMU error, divergence) counts in ``n_diverged``; its values after
the failure are NaN, so the statistics from that time on are NaN too (as in the Monte
Carlo engine), and ``success`` is False with the first failure in ``message``.
"""

from __future__ import annotations

import os
import sys
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..errors import ParameterError
from ..params import SEED_MAX
from ..validation import integer, is_integer, positive_int, range_error
from ..montecarlo.stats import EnsembleStatistics, PairwiseReduction, RunningMoments
from .master import Master, MasterConfig
from .system import load_system

__all__ = ["EnsembleConfig", "EnsemblePlan", "run_cosim_ensemble", "run_blocks",
           "plan_ensemble", "ensemble_statistics"]



@dataclass(frozen=True)
class EnsembleConfig:
    """Settings of a co-simulation ensemble (validated; ``ParameterError`` names the field).

    Attributes
    ----------
    master : MasterConfig
        Settings of every run (its ``record`` is replaced by the outputs of ``labels``).
    n_samples : int
        Number of runs.
    seed : int
        Sample i uses ``seed_parameter = seed + i`` (all in [0, 2**31 - 1]).
    seed_parameter : str
        ``"<component>.<integer parameter>"`` receiving the sample's seed.
    labels : mapping or None
        Statistics label -> recorded output ``"<component>.<variable>"``; default: for a
        system with components ``building`` and ``car`` the Monte Carlo state labels
        (:func:`~building_sway.cosim.standard.standard_labels`), otherwise every numeric
        output (floats, integers, booleans, enumerations) under its own name.
    block_size : int
        Samples per block (fixes the reduction tree).
    n_workers : int or None
        Worker processes (default: CPU count, at most the number of blocks); 1 runs in this
        process.
    parameters : mapping or None
        Parameter overrides for every run (see :meth:`Master.run`).
    progress : bool or None
        tqdm bar over samples (None: when stderr is a terminal).
    """

    master: MasterConfig
    n_samples: int
    seed: int = 0
    seed_parameter: str = "building.seed"
    labels: Mapping[str, str] | None = None
    block_size: int = 8
    n_workers: int | None = None
    parameters: Mapping[str, Any] | None = None
    progress: bool | None = None

    def __post_init__(self):
        if not isinstance(self.master, MasterConfig):
            raise ParameterError(f"master = {self.master!r} is invalid; valid: a MasterConfig")
        integer("n_samples", self.n_samples, lo=2)  # one sample has no variance
        positive_int("block_size", self.block_size)
        if not is_integer(self.seed) or not 0 <= self.seed \
                or self.seed + self.n_samples - 1 > SEED_MAX:
            raise range_error("seed", self.seed, "-",
                              f"an integer in [0, {SEED_MAX} - n_samples + 1]")
        if self.n_workers is not None:
            positive_int("n_workers", self.n_workers)
        if self.master.error_control is not None:
            raise ParameterError("master.error_control must be None for an ensemble: step "
                                 "doubling needs deterministic FMUs, and a noise FMU draws its "
                                 "noise per step")

    @property
    def n_blocks(self) -> int:
        return -(-self.n_samples // self.block_size)


def _labels(system, config: EnsembleConfig) -> dict[str, str]:
    if config.labels is not None:
        return dict(config.labels)
    if set(system.components) == {"building", "car"}:
        from .standard import standard_labels

        n = sum(1 for v in system.components["car"].variables
                if v.startswith("q") and v[1:].isdigit())
        labels = standard_labels(n)
        known = set(system.output_names())
        if all(v in known for v in labels.values()):
            return labels
    numeric = ("float", "int", "bool", "enum")
    return {name: name for name in system.output_names()
            if system.resolve_output(name)[1].info.kind in numeric}


def _check_seed_parameter(system, name: str) -> None:
    comp, _, var = name.partition(".")
    v = system.components.get(comp)
    v = v.variables.get(var) if v is not None else None
    if v is None or v.causality != "parameter" or v.type != "Integer":
        raise ParameterError(f"seed_parameter = {name!r} is invalid; valid: an Integer "
                             "parameter '<component>.<variable>' of the system")


class _Runner:
    """A loaded system and its master, reused for every block of one process."""

    def __init__(self, path: str, config: EnsembleConfig):
        self.system = load_system(path)
        _check_seed_parameter(self.system, config.seed_parameter)
        self.labels = _labels(self.system, config)
        master_cfg = _with_record(config.master, tuple(self.labels.values()))
        self.master = Master(self.system, master_cfg)
        self.config = config
        self.n_times = master_cfg.n_steps // master_cfg.record_every + (
            1 if master_cfg.n_steps % master_cfg.record_every == 0 else 2)

    def block(self, k: int) -> tuple[int, RunningMoments, int, tuple | None]:
        cfg = self.config
        first = k * cfg.block_size
        last = min(first + cfg.block_size, cfg.n_samples)
        batch = np.full((last - first, self.n_times, len(self.labels)), np.nan)
        failed, first_failure = 0, None
        params = dict(cfg.parameters or {})
        for j, i in enumerate(range(first, last)):
            params[cfg.seed_parameter] = cfg.seed + i
            res = self.master.run(params)
            values = res.values()
            batch[j, :values.shape[0]] = values
            if not res.success:
                failed += 1
                if first_failure is None:
                    first_failure = (res.t_reached, i, res.message)
        return k, RunningMoments.from_samples(batch), failed, first_failure

    def close(self) -> None:
        self.master.close()
        self.system.close()


def _with_record(cfg: MasterConfig, record: tuple[str, ...]) -> MasterConfig:
    from dataclasses import replace

    return replace(cfg, record=record, progress=False)


_WORKER: dict[str, _Runner] = {}  # one runner per worker process (set by _init_worker)


def _init_worker(path: str, config: EnsembleConfig) -> None:
    _WORKER["runner"] = _Runner(path, config)


def _work(blocks: list[int]):
    runner = _WORKER["runner"]
    return [runner.block(k) for k in blocks]


def run_blocks(path: str | os.PathLike, config: EnsembleConfig, blocks) -> list:
    """Run the given blocks in this process (the chunk function for other back-ends, e.g.
    ``building_sway.ensemble.runs``): ``[(block, RunningMoments, n_failed, first_failure)]``,
    ``first_failure`` = ``(time, sample, message)`` or None. Reduce the moments with a
    :class:`~building_sway.montecarlo.stats.PairwiseReduction` keyed by block and finish with
    :func:`ensemble_statistics` (after :func:`plan_ensemble`)."""
    runner = _Runner(str(path), config)
    try:
        return [runner.block(k) for k in blocks]
    finally:
        runner.close()


@dataclass(frozen=True)
class EnsemblePlan:
    """What an ensemble's statistics need besides the runs (see :func:`plan_ensemble`).

    Attributes
    ----------
    labels : dict
        Statistics label -> recorded output.
    params : dict
        The system file's parameter values, ``{component: {name: value}}``.
    times : ndarray
        Recorded times [s].
    """

    labels: dict
    params: dict
    times: np.ndarray


def plan_ensemble(path: str | os.PathLike, config: EnsembleConfig) -> EnsemblePlan:
    """Check the system file and the settings (before any worker starts) and return the
    :class:`EnsemblePlan`. ``SystemFileError``/``ParameterError`` on bad input."""
    with load_system(str(path)) as system:
        _check_seed_parameter(system, config.seed_parameter)
        labels = _labels(system, config)
        for output in labels.values():
            system.resolve_output(output)
        params = {name: {p.name: p.value for p in c.parameters.values()}
                  for name, c in system.components.items()}
    mc = config.master
    times = mc.t_start + np.arange(0, mc.n_steps + 1, mc.record_every) * mc.step
    if mc.n_steps % mc.record_every:
        times = np.append(times, mc.t_end)
    return EnsemblePlan(labels=labels, params=params, times=times)


def ensemble_statistics(moments: RunningMoments, plan: EnsemblePlan, config: EnsembleConfig,
                        *, n_failed: int = 0, first_failure: tuple | None = None
                        ) -> EnsembleStatistics:
    """The :class:`~building_sway.montecarlo.stats.EnsembleStatistics` of the reduced block statistics
    (``first_failure``: ``(time, sample, message)`` of the earliest failed sample)."""
    mc = config.master
    if first_failure is None:
        success = True
        message = (f"{config.n_samples} co-simulation runs ({mc.algorithm}, step "
                   f"{mc.step:g} s, {mc.n_steps} steps), seeds {config.seed}.."
                   f"{config.seed + config.n_samples - 1}")
    else:
        t, sample, why = first_failure
        success = False
        message = (f"{n_failed} of {config.n_samples} runs failed; the first (sample {sample}, "
                   f"seed {config.seed + sample}) at t = {t:.6g} s: {why}")
    return EnsembleStatistics.from_moments(
        moments, plan.times, tuple(plan.labels), seed=config.seed,
        block_size=config.block_size, dt=mc.step, params=plan.params, success=success,
        message=message, n_diverged=n_failed, settings=config)


def run_cosim_ensemble(path: str | os.PathLike, config: EnsembleConfig) -> EnsembleStatistics:
    """Statistics of ``config.n_samples`` co-simulation runs of the system at ``path``.

    Parameters
    ----------
    path : path
        SSP system (``.ssp`` or ``.ssd``).
    config : EnsembleConfig

    Returns
    -------
    EnsembleStatistics
        Per recorded time and label: mean, variance and their standard errors; ``dt`` is the
        communication step; ``params`` the system file's parameter values
        (``{component: {name: value}}``); ``success`` False if a run failed.

    Raises
    ------
    SystemFileError, ParameterError
        Bad system file or settings (checked here before any worker starts).
    """
    path = str(Path(path))
    plan = plan_ensemble(path, config)
    n_blocks = config.n_blocks
    n_workers = min(os.cpu_count() or 1, n_blocks) if config.n_workers is None else \
        min(config.n_workers, n_blocks)
    reduction = PairwiseReduction()
    failed, first = 0, None
    bar = _bar(config)

    def collect(items):
        nonlocal failed, first
        for k, moments, n_failed, failure in items:
            reduction.add(k, moments)
            failed += n_failed
            if failure is not None and (first is None or failure[1] < first[1]):
                first = failure
            if bar is not None:
                bar.update(moments.count)

    try:
        if n_workers == 1:
            collect(run_blocks(path, config, range(n_blocks)))
        else:
            with ProcessPoolExecutor(max_workers=n_workers, mp_context=get_context("spawn"),
                                     initializer=_init_worker,
                                     initargs=(path, config)) as pool:
                with _single_threaded_blas():  # the workers start on the first submits
                    results = pool.map(_work, [[k] for k in range(n_blocks)])
                for items in results:
                    collect(items)
    finally:
        if bar is not None:
            bar.close()
    return ensemble_statistics(reduction.result(), plan, config, n_failed=failed,
                               first_failure=first)


@contextmanager
def _single_threaded_blas():
    """Spawned workers inherit the environment: without a setting of their own, their BLAS
    runs single-threaded (idle OpenBLAS threads spinning after e.g. scipy.linalg.expm would
    otherwise take a core from the other worker). Restores the environment afterwards."""
    names = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
    added = [n for n in names if n not in os.environ]
    for n in added:
        os.environ[n] = "1"
    try:
        yield
    finally:
        for n in added:
            os.environ.pop(n, None)


def _bar(config: EnsembleConfig):
    if config.progress is False or (config.progress is None and not sys.stderr.isatty()):
        return None
    from tqdm.auto import tqdm

    return tqdm(total=config.n_samples, unit="run", desc="co-simulation ensemble",
                file=sys.stderr, leave=False, delay=0.5)

