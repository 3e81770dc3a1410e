"""Chunked runs: progress reporting, the driver that maps a function over chunks on a
back-end (storing and resuming through a result store), and the chunk plans.

Results never depend on the back-end, the number of workers or the chunking: a Monte Carlo
chunk's random numbers come from its blocks' ``SeedSequence(seed, spawn_key=(k,))`` and its
statistics merge over a fixed binary tree (:class:`~building_sway.montecarlo.stats.PairwiseReduction`),
bit for bit.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

from .backends import Backend, InProcessBackend
from ..validation import positive_int, range_error

__all__ = ["DEFAULT_BLOCKS_PER_CHUNK", "Progress", "ChunkedRun", "run_chunked",
           "auto_chunk_plan", "balanced_ranges", "chunk_ranges"]

DEFAULT_BLOCKS_PER_CHUNK = None  # Monte Carlo: automatic (auto_chunk_plan)
MIN_BLOCKS_PER_CHUNK, MAX_BLOCKS_PER_CHUNK = 8, 64  # 512 .. 4096 samples per chunk
CHUNKS_PER_WORKER = 4  # automatic chunking: at least this many chunks per worker (balance)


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


def auto_chunk_plan(n_blocks: int, n_workers: int) -> list[tuple[int, int]]:
    """The chunk plan of a Monte Carlo run when the caller does not choose a chunk size:
    ``CHUNKS_PER_WORKER`` chunks per worker (more where a chunk would exceed
    ``MAX_BLOCKS_PER_CHUNK`` blocks; the count a multiple of the workers, so they finish
    together), fewer where a chunk would have fewer than ``MIN_BLOCKS_PER_CHUNK`` blocks,
    and sizes that differ by at most one block (:func:`balanced_ranges`). Chunks are as
    large as that allows because every chunk costs a Dask client CPU time (measured in
    BENCHMARKS.md), which on a machine whose cores all compute is taken from the chunks;
    a stored chunk is what an interrupted run loses at most."""
    n_blocks, w = int(n_blocks), max(1, int(n_workers))
    k = w * max(CHUNKS_PER_WORKER, -(-n_blocks // (MAX_BLOCKS_PER_CHUNK * w)))
    k = max(1, min(k, n_blocks // MIN_BLOCKS_PER_CHUNK))
    return balanced_ranges(n_blocks, k)


def balanced_ranges(n_items: int, n_chunks: int) -> list[tuple[int, int]]:
    """``[start, stop)`` ranges of ``range(n_items)`` in ``n_chunks`` consecutive chunks whose
    sizes differ by at most one (the first ``n_items % n_chunks`` are the larger)."""
    n_items, n_chunks = int(n_items), positive_int("chunks", n_chunks)
    q, r = divmod(n_items, n_chunks)
    out, a = [], 0
    for i in range(min(n_chunks, n_items) if n_items else 0):
        b = a + q + (i < r)
        out.append((a, b))
        a = b
    return out


def chunk_ranges(n_items: int, per_chunk: int) -> list[tuple[int, int]]:
    """``[start, stop)`` ranges of ``per_chunk`` consecutive items covering ``range(n_items)``."""
    per_chunk = positive_int("chunk size", per_chunk)
    return [(a, min(a + per_chunk, n_items)) for a in range(0, n_items, per_chunk)]
