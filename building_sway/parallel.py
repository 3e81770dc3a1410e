"""Execution back-ends for chunked ensembles: in-process threads, a local Dask cluster, or an
existing Dask scheduler, behind one interface.

A run is a list of *chunks* (seed blocks of a Monte Carlo ensemble, parameter points of a
sweep), each computed by a pure function of its arguments. A :class:`Backend` maps that
function over the chunks and yields ``(chunk index, result)`` as chunks finish, in any
order; :func:`run_chunked` stores each finished chunk in a
:class:`~building_sway.resultstore.ResultStore` (when given), skips chunks already stored
(resume), reports progress and hands every result to a consumer. Results never depend on the
back-end, the number of workers or the chunking: a Monte Carlo chunk's random numbers come
from its blocks' ``SeedSequence(seed, spawn_key=(k,))`` and its statistics merge over a fixed
binary tree (:class:`~building_sway.stats.PairwiseReduction`), bit for bit.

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
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import sys
import time
import uuid
from collections import deque
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence

from .errors import ParameterError
from .params import range_error

__all__ = ["DEFAULT_CONNECT_TIMEOUT", "DEFAULT_BLOCKS_PER_CHUNK", "LOCAL_CLUSTER_CONFIG",
           "Backend", "InProcessBackend", "DaskBackend", "make_backend", "Progress",
           "ChunkedRun", "run_chunked", "auto_blocks_per_chunk", "chunk_ranges", "EnsembleRun",
           "montecarlo_identity", "montecarlo_ensemble", "cosim_ensemble"]

DEFAULT_CONNECT_TIMEOUT = 5.0  # s, to reach an existing Dask scheduler
DEFAULT_BLOCKS_PER_CHUNK = None  # Monte Carlo: automatic (auto_blocks_per_chunk)
MIN_BLOCKS_PER_CHUNK, MAX_BLOCKS_PER_CHUNK = 8, 64  # 512 .. 4096 samples per chunk
CHUNKS_PER_WORKER = 4  # automatic chunking: at least this many chunks per worker (balance)

# Dask settings of the local clusters this module starts (measured in BENCHMARKS.md: an idle
# 2-worker cluster then costs 0.07 instead of 0.19 cores, which the chunks get instead).
# The statistical profiler (a 10 ms stack sampler in every worker) feeds only the dashboard,
# which these clusters do not start; the other monitors keep running, less often.
LOCAL_CLUSTER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "200ms",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.worker.memory.monitor-interval": "500ms",
}


# --- back-ends ------------------------------------------------------------------------------
class Backend:
    """Maps a pure function over chunks; yields ``(index, result)`` as chunks finish.

    Use as a context manager (or call :meth:`close`). Subclasses implement :meth:`imap`.
    """

    name = "backend"

    @property
    def n_workers(self) -> int:
        """Number of chunks that can run at once."""
        raise NotImplementedError

    def imap(self, fn: Callable, items: Sequence[tuple[int, tuple]], *,
             kwargs: Mapping[str, Any] | None = None, key: str = "chunk"
             ) -> Iterator[tuple[int, Any]]:
        """Run ``fn(*args, **kwargs)`` for every ``(index, args)`` of ``items``.

        Yields ``(index, result)`` in completion order. An exception of a chunk is raised
        here; closing the iterator early (an exception in the consumer, Ctrl-C) cancels the
        chunks not yet finished.
        """
        raise NotImplementedError

    def describe(self) -> str:
        """One line for logs and manifests."""
        return self.name

    def close(self) -> None:
        """Release threads, clients and clusters this back-end owns."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


class InProcessBackend(Backend):
    """Chunks in this process, up to ``n_threads`` at once (the default back-end).

    Parameters
    ----------
    n_threads : int >= 1, optional
        Threads (default: the CPU count). Results do not depend on it.
    """

    name = "in-process"

    def __init__(self, n_threads: int | None = None):
        self._n = _positive_int("threads", (os.cpu_count() or 1) if n_threads is None
                                else n_threads)

    @property
    def n_workers(self) -> int:
        return self._n

    def describe(self) -> str:
        return f"in-process, {self._n} thread{'s' if self._n > 1 else ''}"

    def imap(self, fn, items, *, kwargs=None, key="chunk"):
        kwargs = dict(kwargs or {})
        items = list(items)
        if self._n == 1 or len(items) <= 1:
            for index, args in items:
                yield index, fn(*args, **kwargs)
            return
        pool = ThreadPoolExecutor(max_workers=self._n)
        pending = {}
        todo = deque(items)
        try:
            while todo or pending:
                while todo and len(pending) < 2 * self._n:  # a window of 2 n chunks in flight
                    index, args = todo.popleft()
                    pending[pool.submit(fn, *args, **kwargs)] = index
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in sorted(done, key=lambda f: pending[f]):
                    yield pending.pop(fut), fut.result()
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


class DaskBackend(Backend):
    """Chunks as tasks of a Dask ``distributed`` cluster.

    Build it with :meth:`local` (a new cluster of worker processes on this machine) or
    :meth:`connect` (an existing scheduler). The workers must be able to import
    ``building_sway`` (same code version: the result store checks the client's).
    """

    name = "dask"

    def __init__(self, client, *, cluster=None, description: str = "dask"):
        self.client = client
        self._cluster = cluster
        self._description = description

    @classmethod
    def local(cls, n_workers: int, *, threads_per_worker: int = 1,
              **cluster_kwargs) -> "DaskBackend":
        """A ``distributed.LocalCluster`` of ``n_workers`` processes (closed by :meth:`close`).

        Workers get one BLAS thread each (the Nanny's default environment), no dashboard,
        and the quieter monitoring of :data:`LOCAL_CLUSTER_CONFIG` (the Nannies hand the
        configuration to their workers).
        """
        n_workers = _positive_int("workers", n_workers)
        threads_per_worker = _positive_int("threads_per_worker", threads_per_worker)
        import dask
        from distributed import Client, LocalCluster

        cluster_kwargs.setdefault("dashboard_address", None)
        cluster_kwargs.setdefault("silence_logs", 40)  # errors only
        with dask.config.set(LOCAL_CLUSTER_CONFIG):  # the scheduler's and client's settings
            # The Nannies get the whole configuration for their workers, also for those they
            # restart (a worker applies it with dask.config.set, which replaces the top-level
            # sections it names, so a partial one would drop Dask's other settings).
            cluster_kwargs.setdefault("config", dask.config.merge(dask.config.config))
            cluster = LocalCluster(n_workers=n_workers, threads_per_worker=threads_per_worker,
                                   processes=True, **cluster_kwargs)
            try:
                client = Client(cluster, set_as_default=False)
            except BaseException:
                cluster.close()
                raise
        return cls(client, cluster=cluster,
                   description=f"local Dask cluster, {n_workers} worker processes x "
                               f"{threads_per_worker} thread")

    @classmethod
    def connect(cls, address: str, *, timeout: float = DEFAULT_CONNECT_TIMEOUT
                ) -> "DaskBackend":
        """Connect to the Dask scheduler at ``address`` (``tcp://host:port`` or ``host:port``).

        Raises
        ------
        ParameterError
            The address is malformed.
        ConnectionError
            Nothing answering the Dask protocol at ``address`` within ``timeout`` seconds, no
            workers, or workers running other code (:meth:`check_workers`).
        """
        address = _scheduler_address(address)
        timeout = _positive_float("connect timeout", timeout, "s")
        _probe_scheduler(address, timeout)
        from distributed import Client

        try:
            client = Client(address, timeout=timeout, set_as_default=False)
        except (OSError, asyncio.TimeoutError) as exc:
            raise ConnectionError(f"cannot connect to the Dask scheduler at {address}: "
                                  f"{exc}") from None
        backend = cls(client, description=f"Dask scheduler {address}")
        try:
            backend.check_workers(timeout=timeout)
        except BaseException:
            backend.close()
            raise
        return backend

    def check_workers(self, *, timeout: float = DEFAULT_CONNECT_TIMEOUT) -> None:
        """Raise ConnectionError unless a worker joins within ``timeout`` s and every worker
        runs the numerical code of this client (``resultstore.code_version``): chunks from
        other code would break the bit-identity of the results."""
        from . import resultstore

        where = self._description
        try:
            self.client.wait_for_workers(1, timeout=timeout)
        except (OSError, asyncio.TimeoutError, TimeoutError):
            raise ConnectionError(f"{where} has no workers (none joined within {timeout:g} s)"
                                  ) from None
        try:
            theirs = self.client.run(_worker_code_version)
        except Exception as exc:  # noqa: BLE001 - e.g. building_sway not importable there
            raise ConnectionError(f"the workers of {where} cannot run building_sway "
                                  f"({type(exc).__name__}: {exc})") from None
        mine = resultstore.code_version()
        bad = sorted(w for w, v in theirs.items() if v != mine)
        if bad:
            raise ConnectionError(
                f"{len(bad)} of {len(theirs)} workers of {where} run other building_sway code "
                f"than this client (e.g. {bad[0]}: {theirs[bad[0]]}, here: {mine}); install "
                "the same version on the workers")

    @property
    def n_workers(self) -> int:
        return max(1, sum(self.client.nthreads().values()))

    def describe(self) -> str:
        return self._description

    def imap(self, fn, items, *, kwargs=None, key="chunk"):
        from distributed import as_completed

        kwargs = dict(kwargs or {})
        run = uuid.uuid4().hex[:12]  # task keys unique on a shared scheduler
        futures = {}
        for index, args in items:
            fut = self.client.submit(fn, *args, key=f"{key}-{run}-{index}", pure=False,
                                     **kwargs)
            futures[fut] = index
        try:
            for fut in as_completed(list(futures), loop=self.client.loop):
                index = futures.pop(fut)
                result = fut.result()
                fut.release()
                yield index, result
        finally:
            if futures:
                self.client.cancel(list(futures))

    def worker_pids(self) -> dict[str, int]:
        """Process id of every worker (``{worker address: pid}``)."""
        return self.client.run(os.getpid)

    def close(self) -> None:
        try:
            self.client.close()
        finally:
            if self._cluster is not None:
                self._cluster.close()
                self._cluster = None


def _worker_code_version() -> dict:
    """``resultstore.code_version()`` as computed on a worker."""
    from .resultstore import code_version

    return code_version()


def _scheduler_address(address) -> str:
    if not isinstance(address, str) or not address.strip():
        raise range_error("scheduler", address, "-", "an address 'tcp://HOST:PORT'")
    text = address.strip()
    if "://" not in text:
        text = "tcp://" + text
    scheme, rest = text.split("://", 1)
    if scheme == "inproc" and rest:  # a scheduler in this very process
        return text
    host, sep, port = rest.rpartition(":")
    if scheme not in ("tcp", "tls", "inproc", "ucx", "ws", "wss") or not sep or not host \
            or not port.isdigit() or not 0 < int(port) < 65536:
        raise range_error("scheduler", address, "-", "an address 'tcp://HOST:PORT' with a port "
                          "in [1, 65535]", "malformed")
    return text


def _probe_scheduler(address: str, timeout: float) -> None:
    """Ask ``address`` for its identity within ``timeout`` s (raises ConnectionError).

    A ``distributed.Client`` that fails to connect keeps trying to close itself when it is
    garbage-collected (seconds more); this probe fails cleanly first.
    """
    import distributed.comm

    async def probe():
        comm = await distributed.comm.connect(address, timeout=timeout)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await asyncio.wait_for(comm.read(), timeout)
        finally:
            comm.abort()

    try:
        reply = asyncio.run(probe())
    except (OSError, asyncio.TimeoutError) as exc:
        raise ConnectionError(f"cannot reach the Dask scheduler at {address} within "
                              f"{timeout:g} s: {exc}") from None
    except Exception as exc:  # noqa: BLE001 - anything else answering that port
        raise ConnectionError(f"{address} does not answer like a Dask scheduler "
                              f"({type(exc).__name__}: {exc})") from None
    if not isinstance(reply, dict) or reply.get("type") != "Scheduler":
        raise ConnectionError(f"{address} is not a Dask scheduler (identity: {reply!r:.200})")


def make_backend(*, workers: int | None = None, scheduler: str | None = None,
                 threads: int | None = None,
                 connect_timeout: float = DEFAULT_CONNECT_TIMEOUT) -> Backend:
    """The back-end chosen by the CLI flags ``--workers K``, ``--scheduler ADDRESS``,
    ``--threads N`` (at most one of ``workers`` and ``scheduler``; neither: in-process)."""
    if workers is not None and scheduler is not None:
        raise ParameterError("--workers and --scheduler exclude each other: give one "
                             "(a new local cluster, or an existing scheduler)")
    if threads is not None and (workers is not None or scheduler is not None):
        raise ParameterError("--threads is for the in-process back-end; Dask workers have "
                             "one thread each")
    if scheduler is not None:
        return DaskBackend.connect(scheduler, timeout=connect_timeout)
    if workers is not None:
        return DaskBackend.local(workers)
    return InProcessBackend(threads)


def _positive_int(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise range_error(name, value, "-", "an integer in [1, inf)")
    return int(value)


def _positive_float(name: str, value, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(value) or value <= 0:
        raise range_error(name, value, unit, "(0, inf)")
    return float(value)


# --- progress -------------------------------------------------------------------------------
class Progress:
    """Chunks done / total with an ETA: a tqdm bar on a terminal, else a log line every
    ``log_every`` seconds (and at the end), or nothing.

    Parameters
    ----------
    total : int
        Number of chunks.
    mode : {"auto", "bar", "log", "off"}
        "auto": a bar when ``stream`` is a terminal, else log lines.
    desc : str
        Label of the run.
    log_every : float
        Seconds between log lines.
    stream : file, optional
        Default ``sys.stderr``.
    """

    MODES = ("auto", "bar", "log", "off")

    def __init__(self, total: int, *, mode: str = "auto", desc: str = "chunks",
                 log_every: float = 10.0, stream=None, initial: int = 0):
        if mode not in self.MODES:
            raise range_error("progress", mode, "-", "one of " + ", ".join(self.MODES))
        self.stream = sys.stderr if stream is None else stream
        if mode == "auto":
            mode = "bar" if getattr(self.stream, "isatty", lambda: False)() else "log"
        self.mode, self.total, self.desc = mode, int(total), desc
        self.done = self._start_done = int(initial)
        self._t0 = self._last = time.monotonic()
        self._log_every = float(log_every)
        self._bar = None
        if mode == "bar":
            from tqdm.auto import tqdm

            self._bar = tqdm(total=self.total, initial=self.done, unit="chunk", desc=desc,
                             file=self.stream, leave=False, delay=0.5)

    def eta(self) -> float:
        """Seconds left at the rate of this session (NaN before the first chunk)."""
        n = self.done - self._start_done
        if n <= 0:
            return math.nan
        return (time.monotonic() - self._t0) / n * (self.total - self.done)

    def update(self, done: int) -> None:
        """Record that ``done`` chunks are finished."""
        self.done = int(done)
        if self._bar is not None:
            self._bar.update(self.done - self._bar.n)
        elif self.mode == "log":
            now = time.monotonic()
            if now - self._last >= self._log_every or self.done == self.total:
                self._last = now
                eta = self.eta()
                eta_txt = ("" if math.isnan(eta) or self.done == self.total
                           else f", ETA {eta:.0f} s")
                print(f"{self.desc}: {self.done}/{self.total} chunks done "
                      f"({100.0 * self.done / max(self.total, 1):.0f} %){eta_txt}",
                      file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def _progress_object(progress, total: int, desc: str, initial: int):
    """``progress``: None/"auto"/"bar"/"log"/"off"/True/False, a :class:`Progress`, or a
    callable ``progress(n_done, n_total)`` -> (update(done), close())."""
    if isinstance(progress, Progress):
        return progress.update, lambda: None
    if callable(progress) and not isinstance(progress, bool):
        return (lambda done: progress(done, total)), lambda: None
    tty = getattr(sys.stderr, "isatty", lambda: False)()
    mode = {None: "bar" if tty else "off", True: "auto", False: "off"}.get(progress, progress)
    if mode == "off":
        return (lambda done: None), lambda: None
    bar = Progress(total, mode=mode, desc=desc, initial=initial)
    return bar.update, bar.close


# --- the chunked driver ---------------------------------------------------------------------
@dataclass(frozen=True)
class ChunkedRun:
    """Bookkeeping of :func:`run_chunked`.

    Attributes
    ----------
    n_chunks : int
    computed : tuple of int
        Chunks computed in this call (in completion order).
    reused : tuple of int
        Chunks loaded from the result store (resume).
    backend : str
        :meth:`Backend.describe` of the back-end used.
    wall_s : float
        Wall time of the call [s].
    """

    n_chunks: int
    computed: tuple[int, ...]
    reused: tuple[int, ...]
    backend: str
    wall_s: float


def run_chunked(fn: Callable, chunk_args: Sequence[tuple], consume: Callable[[int, Any], None],
                *, backend: Backend | None = None, store=None, encode=None, decode=None,
                kwargs: Mapping[str, Any] | None = None, progress=None, desc: str = "chunks",
                key: str = "chunk") -> ChunkedRun:
    """Compute ``fn(*chunk_args[i], **kwargs)`` for every chunk i and ``consume(i, result)``.

    Parameters
    ----------
    fn : callable
        A pure, picklable (module-level) function.
    chunk_args : sequence of tuple
        Positional arguments of each chunk.
    consume : callable
        Called once per chunk, in this process, with the decoded result (stored chunks
        first, then computed ones in completion order).
    backend : Backend, optional
        Default: :class:`InProcessBackend` on one thread.
    store : ResultStore, optional
        Chunks already complete in the store are loaded, not computed; each computed chunk
        is written (atomically) before it is consumed. Needs ``encode(result) -> bytes`` and
        ``decode(bytes) -> result``.
    progress : None, bool, str, Progress or callable
        None: a tqdm bar on a terminal, else nothing; True: a bar on a terminal, else log
        lines; a mode of :class:`Progress`; a callable gets ``(n_done, n_total)`` after each
        chunk (an exception it raises interrupts the run: the test hook for interruptions).
    """
    t0 = time.perf_counter()
    own = backend is None
    backend = InProcessBackend(1) if own else backend
    n = len(chunk_args)
    reused: list[int] = []
    computed: list[int] = []
    try:
        if store is not None:
            if encode is None or decode is None:
                raise ValueError("a result store needs encode and decode")
            for i in sorted(store.completed()):
                consume(i, decode(store.load(i)))
                reused.append(i)
        skip = set(reused)
        todo = [(i, tuple(chunk_args[i])) for i in range(n) if i not in skip]
        update, close = _progress_object(progress, n, desc, len(reused))
        results = backend.imap(fn, todo, kwargs=kwargs, key=key)
        try:
            for i, result in results:
                if store is not None:
                    store.save(i, encode(result))
                consume(i, result)
                computed.append(i)
                update(len(reused) + len(computed))
        finally:
            results.close()  # cancels the chunks not yet finished (interruption, error)
            close()
    finally:
        if own:
            backend.close()
    return ChunkedRun(n, tuple(computed), tuple(reused), backend.describe(),
                      time.perf_counter() - t0)


def auto_blocks_per_chunk(n_blocks: int, n_workers: int) -> int:
    """Seed blocks per Monte Carlo chunk when the caller does not choose: at least
    ``CHUNKS_PER_WORKER`` chunks per worker (so the last chunks balance), otherwise chunks
    as large as possible within ``[MIN_BLOCKS_PER_CHUNK, MAX_BLOCKS_PER_CHUNK]`` blocks:
    every chunk costs a Dask client about 7 ms of CPU (BENCHMARKS.md), which on a machine
    whose cores all compute is taken from the chunks, and a stored chunk is what an
    interrupted run loses at most (4096 samples of the paper's case: about 0.5 s on one core)."""
    per = -(-int(n_blocks) // (CHUNKS_PER_WORKER * max(1, int(n_workers))))
    return max(MIN_BLOCKS_PER_CHUNK, min(MAX_BLOCKS_PER_CHUNK, per))


def chunk_ranges(n_items: int, per_chunk: int) -> list[tuple[int, int]]:
    """``[start, stop)`` ranges of ``per_chunk`` consecutive items covering ``range(n_items)``."""
    per_chunk = _positive_int("chunk size", per_chunk)
    return [(a, min(a + per_chunk, n_items)) for a in range(0, n_items, per_chunk)]


# --- Monte Carlo ensembles ------------------------------------------------------------------
@dataclass(frozen=True)
class EnsembleRun:
    """A chunked Monte Carlo ensemble: the statistics and how they were obtained.

    ``statistics``: :class:`~building_sway.stats.EnsembleStatistics` (bit-identical to the
    in-process :func:`~building_sway.montecarlo.run_montecarlo` with the same seed, samples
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
        As :func:`~building_sway.montecarlo.run_montecarlo`.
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
        :func:`auto_blocks_per_chunk` for the back-end's workers. Results do not depend on
        it.
    recompute_corrupt : bool
        On resume, recompute chunks whose file fails its checksum instead of refusing.
    progress : see :func:`run_chunked`.
    """
    from . import montecarlo as mc
    from .params import Parameters
    from .resultstore import ResultStore, decode_chunk_result, encode_chunk_result

    params = Parameters() if params is None else params
    settings = mc.MonteCarloSettings() if settings is None else settings
    n_samples, seed = mc._validate_run(n_samples, seed)
    n_blocks = -(-n_samples // settings.block_size)
    if blocks_per_chunk is None:
        blocks_per_chunk = auto_blocks_per_chunk(
            n_blocks, 1 if backend is None else backend.n_workers)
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
    for f in sorted((Path(__file__).resolve().parent / "cosim").glob("*.py")):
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
    import numpy as np

    from .cosim import ensemble as ce
    from .cosim.system import load_system
    from .resultstore import ResultStore, decode_cosim_chunk, encode_cosim_chunk
    from .stats import EnsembleStatistics, PairwiseReduction

    path = Path(path)
    with load_system(str(path)) as system:  # validate here, before any worker starts
        ce._check_seed_parameter(system, config.seed_parameter)
        labels = ce._labels(system, config)
        for output in labels.values():
            system.resolve_output(output)
        params = {name: {p.name: p.value for p in c.parameters.values()}
                  for name, c in system.components.items()}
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
    # the statistics object as run_cosim_ensemble builds it (tests compare them bit for bit)
    mc = config.master
    times = mc.t_start + np.arange(0, mc.n_steps + 1, mc.record_every) * mc.step
    if mc.n_steps % mc.record_every:
        times = np.append(times, mc.t_end)
    failed, first = state["failed"], state["first"]
    if first is None:
        success = True
        message = (f"{config.n_samples} co-simulation runs ({mc.algorithm}, step "
                   f"{mc.step:g} s, {mc.n_steps} steps), seeds {config.seed}.."
                   f"{config.seed + config.n_samples - 1}")
    else:
        success = False
        message = (f"{failed} of {config.n_samples} runs failed; the first (sample {first[1]}, "
                   f"seed {config.seed + first[1]}) at t = {first[0]:.6g} s: {first[2]}")
    stats = EnsembleStatistics.from_moments(
        reduction.result(), times, tuple(labels), seed=config.seed,
        block_size=config.block_size, dt=mc.step, params=params, success=success,
        message=message, n_diverged=failed, settings=config)
    if store is not None:
        store.finish()
    return EnsembleRun(stats, run, None if store is None else store.path,
                       () if store is None else tuple(store.messages))
