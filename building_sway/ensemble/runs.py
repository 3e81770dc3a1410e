"""Execution back-ends for chunked ensembles: in-process threads, a local Dask cluster, or an
existing Dask scheduler, behind one interface.

A run is a list of *chunks* (seed blocks of a Monte Carlo ensemble, parameter points of a
sweep), each computed by a pure function of its arguments. A :class:`Backend` maps that
function over the chunks and yields ``(chunk index, result)`` as chunks finish, in any
order; :func:`run_chunked` stores each finished chunk in a
:class:`~building_sway.ensemble.resultstore.ResultStore` (when given), skips chunks already stored
(resume), reports progress and hands every result to a consumer. Results never depend on the
back-end, the number of workers or the chunking: a Monte Carlo chunk's random numbers come
from its blocks' ``SeedSequence(seed, spawn_key=(k,))`` and its statistics merge over a fixed
binary tree (:class:`~building_sway.montecarlo.stats.PairwiseReduction`), bit for bit.

Back-ends
---------
:class:`InProcessBackend`
    The default: chunks run in this process on ``n_threads`` threads (the compiled kernels
    release the GIL).
:class:`DaskBackend`
    ``DaskBackend.local(n_workers)`` starts a ``distributed.LocalCluster`` of worker
    processes (one thread each) and shuts it down on :meth:`~Backend.close`;
    ``DaskBackend.connect(address)`` uses an existing scheduler, after probing it with a
    connect timeout so that a wrong address fails within seconds instead of hanging. Dask
    reschedules the chunks of a worker that dies; results are gathered (and stored) by this
    client, so the workers need no shared file system.

Ensembles: :func:`montecarlo_ensemble` (the Monte Carlo engine's ``run_chunk``) and
:func:`cosim_ensemble` (``building_sway.cosim.ensemble.run_blocks``), both bit-identical to
their in-process counterparts and resumable from a results directory.

This module is the public face: the back-ends live in :mod:`building_sway.ensemble.backends`, the
chunk driver, progress and chunk plans in :mod:`building_sway.ensemble.chunking`; both are
re-exported here.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .backends import (
    DEFAULT_CONNECT_TIMEOUT, LOCAL_CLUSTER_CONFIG, Backend, DaskBackend, InProcessBackend,
    make_backend,
)
from .chunking import (
    DEFAULT_BLOCKS_PER_CHUNK, ChunkedRun, Progress, auto_chunk_plan, balanced_ranges,
    chunk_ranges, run_chunked,
)
from ..errors import ParameterError

__all__ = ["DEFAULT_CONNECT_TIMEOUT", "DEFAULT_BLOCKS_PER_CHUNK", "LOCAL_CLUSTER_CONFIG",
           "Backend", "InProcessBackend", "DaskBackend", "make_backend", "Progress",
           "ChunkedRun", "run_chunked", "auto_chunk_plan", "balanced_ranges", "chunk_ranges",
           "EnsembleRun", "montecarlo_identity", "montecarlo_ensemble", "cosim_ensemble"]


# --- Monte Carlo ensembles ------------------------------------------------------------------
@dataclass(frozen=True)
class EnsembleRun:
    """A chunked Monte Carlo ensemble: the statistics and how they were obtained.

    ``statistics``: :class:`~building_sway.montecarlo.stats.EnsembleStatistics` (bit-identical to the
    in-process :func:`~building_sway.montecarlo.engine.run_montecarlo` with the same seed, samples
    and settings); ``run``: :class:`ChunkedRun`; ``results_dir``: the result store's folder
    or None; ``messages``: what the store found on resuming (missing, recomputed chunks).
    """

    statistics: Any
    run: ChunkedRun
    results_dir: Path | None
    messages: tuple[str, ...] = ()


def montecarlo_identity(params, *, n_samples: int, seed: int, settings) -> dict:
    """What fixes a Monte Carlo ensemble's numbers (compared on resume)."""
    from dataclasses import asdict

    return {"kind": "montecarlo", "parameters": params.flat(), "n_samples": int(n_samples),
            "seed": int(seed), "settings": asdict(settings)}


def montecarlo_ensemble(params=None, *, n_samples: int = 1000, seed: int = 0, settings=None,
                        backend: Backend | None = None, results: str | Path | None = None,
                        resume: bool = False,
                        blocks_per_chunk: int | None = DEFAULT_BLOCKS_PER_CHUNK,
                        recompute_corrupt: bool = False, progress=None) -> EnsembleRun:
    """Monte Carlo statistics of Eqs. (3.4)-(3.6) on a back-end, optionally resumable.

    Parameters
    ----------
    params : Parameters, optional
        Default: the paper's case.
    n_samples, seed : int
        As :func:`~building_sway.montecarlo.engine.run_montecarlo`.
    settings : MonteCarloSettings, optional
        Step, end time, output step, block size.
    backend : Backend, optional
        Default: in-process on one thread.
    results : path, optional
        Result directory: each finished chunk is written there atomically with a manifest.
        A new run refuses a folder that already holds one (use ``resume``).
    resume : bool
        Continue the run in ``results``: refuse it if its parameters, seed, samples,
        settings or code version differ (naming them); compute only the missing chunks
        (the stored chunk plan is used).
    blocks_per_chunk : int, optional
        Seed blocks (of ``settings.block_size`` samples) per chunk of a new run; default
        :func:`auto_chunk_plan` for the back-end's workers. Results do not depend on
        it.
    recompute_corrupt : bool
        On resume, recompute chunks whose file fails its checksum instead of refusing.
    progress : see :func:`run_chunked`.
    """
    from ..montecarlo import engine as mc
    from ..params import Parameters
    from .resultstore import ResultStore, decode_chunk_result, encode_chunk_result

    params = Parameters() if params is None else params
    settings = mc.MonteCarloSettings() if settings is None else settings
    n_samples, seed = mc._validate_run(n_samples, seed)
    n_blocks = -(-n_samples // settings.block_size)
    if blocks_per_chunk is None:
        chunks = auto_chunk_plan(n_blocks, 1 if backend is None else backend.n_workers)
    else:
        chunks = chunk_ranges(n_blocks, blocks_per_chunk)
    store = None
    if results is not None:
        store = ResultStore.open_run(results, identity=montecarlo_identity(
            params, n_samples=n_samples, seed=seed, settings=settings), chunks=chunks,
            resume=resume, recompute_corrupt=recompute_corrupt)
        chunks = [tuple(c) for c in store.chunks]
    elif resume:
        raise ParameterError("resume needs a results directory")
    total = mc.ChunkResult()
    run = run_chunked(mc.run_chunk, [(params, range(a, b)) for a, b in chunks],
                      lambda i, res: total.merge(res), backend=backend, store=store,
                      encode=encode_chunk_result, decode=decode_chunk_result,
                      kwargs=dict(seed=seed, n_samples=n_samples, settings=settings),
                      progress=progress, desc="Monte Carlo", key="montecarlo")
    stats = mc.ensemble_statistics(total, mc.building_system(params, settings), params=params,
                                   seed=seed, n_samples=n_samples)
    if store is not None:
        store.finish()
    return EnsembleRun(stats, run, None if store is None else store.path,
                       () if store is None else tuple(store.messages))


# --- ensembles through co-simulation ----------------------------------------------------------
def _cosim_identity(path: Path, config) -> dict:
    """What fixes a co-simulation ensemble's numbers: the system file(s) and the config."""
    import dataclasses
    import hashlib

    h = hashlib.sha256()
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    for f in files:
        h.update(str(f.relative_to(path) if f != path else f.name).encode() + b"\0")
        h.update(f.read_bytes())
    cfg = dataclasses.asdict(config)
    for name in ("n_workers", "progress"):  # no effect on the numbers
        cfg.pop(name, None)
    cfg.get("master", {}).pop("progress", None)
    cfg = json.loads(json.dumps(cfg, default=repr))
    code = hashlib.sha256()  # the master and ensemble code (the rest: resultstore.code_version)
    for f in sorted((Path(__file__).resolve().parents[1] / "cosim").glob("*.py")):
        code.update(f.name.encode() + b"\0" + f.read_bytes())
    return {"kind": "cosim-ensemble", "system_sha256": h.hexdigest(), "config": cfg,
            "cosim_source_sha256": code.hexdigest()}


def cosim_ensemble(path, config, *, backend: Backend | None = None,
                   results: str | Path | None = None, resume: bool = False,
                   blocks_per_chunk: int = 4, recompute_corrupt: bool = False,
                   progress=None) -> EnsembleRun:
    """:func:`building_sway.cosim.ensemble.run_cosim_ensemble` on a back-end, resumable.

    The chunk function is ``cosim.ensemble.run_blocks`` (each chunk loads the system and
    instantiates its FMUs once for its ``blocks_per_chunk`` blocks); the blocks are reduced
    over the same binary tree, so the statistics are bit-identical to
    ``run_cosim_ensemble(path, config)``. Workers of a remote scheduler must see ``path``.
    ``config.n_workers`` is ignored (the back-end decides). Other arguments as
    :func:`montecarlo_ensemble`; the identity of a stored run is the SHA-256 of the system
    file(s) and the ensemble settings.
    """
    from ..cosim import ensemble as ce
    from .resultstore import ResultStore, decode_cosim_chunk, encode_cosim_chunk
    from ..montecarlo.stats import PairwiseReduction

    path = Path(path)
    plan = ce.plan_ensemble(path, config)  # validate here, before any worker starts
    chunks = chunk_ranges(config.n_blocks, blocks_per_chunk)
    store = None
    if results is not None:
        store = ResultStore.open_run(results, identity=_cosim_identity(path, config),
                                     chunks=chunks, resume=resume,
                                     recompute_corrupt=recompute_corrupt)
        chunks = [tuple(c) for c in store.chunks]
    elif resume:
        raise ParameterError("resume needs a results directory")
    reduction = PairwiseReduction()
    state = {"failed": 0, "first": None}

    def consume(i, items):
        for k, moments, n_failed, failure in items:
            reduction.add(k, moments)
            state["failed"] += n_failed
            first = state["first"]
            if failure is not None and (first is None or failure[1] < first[1]):
                state["first"] = failure

    run = run_chunked(ce.run_blocks, [(str(path), config, list(range(a, b)))
                                      for a, b in chunks], consume,
                      backend=backend, store=store, encode=encode_cosim_chunk,
                      decode=decode_cosim_chunk, progress=progress,
                      desc="co-simulation ensemble", key="cosim")
    # the statistics object of run_cosim_ensemble (tests compare them bit for bit)
    stats = ce.ensemble_statistics(reduction.result(), plan, config, n_failed=state["failed"],
                                   first_failure=state["first"])
    if store is not None:
        store.finish()
    return EnsembleRun(stats, run, None if store is None else store.path,
                       () if store is None else tuple(store.messages))
