"""Execution back-ends for chunked work: in-process threads, a local Dask cluster, or an
existing Dask scheduler, behind one interface (used through :mod:`building_sway.ensemble.runs`).

A :class:`Backend` maps a pure function over chunks of work and yields ``(chunk index,
result)`` as chunks finish, in any order.

:class:`InProcessBackend`
    The default: chunks run in this process on ``n_threads`` threads (the compiled kernels
    release the GIL).
:class:`DaskBackend`
    ``DaskBackend.local(n_workers)`` starts a ``distributed.LocalCluster`` of worker
    processes (one thread each, the settings of :data:`LOCAL_CLUSTER_CONFIG`) and shuts it
    down on :meth:`~Backend.close`; ``DaskBackend.connect(address)`` uses an existing
    scheduler, after probing it with a connect timeout so that a wrong address fails within
    seconds instead of hanging. Dask reschedules the chunks of a worker that dies; results
    are gathered (and stored) by this client, so the workers need no shared file system.
"""

from __future__ import annotations

import asyncio
import os
import uuid
from collections import deque
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from typing import Any, Callable, Iterator, Mapping, Sequence

from ..errors import ParameterError
from ..validation import positive, positive_int, range_error

__all__ = ["DEFAULT_CONNECT_TIMEOUT", "LOCAL_CLUSTER_CONFIG", "Backend", "InProcessBackend",
           "DaskBackend", "make_backend"]

DEFAULT_CONNECT_TIMEOUT = 5.0  # s, to reach an existing Dask scheduler

# Dask settings of the local clusters this module starts: they cut what an idle cluster
# costs in CPU, which the chunks get instead (measured in BENCHMARKS.md).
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
        self._n = positive_int("threads", (os.cpu_count() or 1) if n_threads is None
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
        n_workers = positive_int("workers", n_workers)
        threads_per_worker = positive_int("threads_per_worker", threads_per_worker)
        import dask
        from distributed import Client, LocalCluster

        # no dashboard; the scheduler's HTTP server (health, metrics) on a free port, so
        # that clusters started side by side do not compete for port 8787
        cluster_kwargs.setdefault("dashboard_address", ":0")
        cluster_kwargs.setdefault("scheduler_kwargs", {"dashboard": False})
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
        timeout = positive("connect timeout", timeout, "s")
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
