"""Benchmark of the Dask back-end (building_sway.ensemble.runs); prints one JSON object.

Case: the paper's (Section 5, zeta_f = 0.01), 20,000 Monte Carlo samples, t in [0, 60] s, the
default step dt = 1/28 s, statistics at every step, the library's automatic chunk size for 2
workers (``parallel.auto_chunk_plan``: 8 chunks of 39-40 seed blocks, 2500 samples).
Side by side in one run, interleaved round by round (so a change of the machine's load hits
all of them alike), medians (and minima, less sensitive to other processes) over the
rounds:

* ``inprocess_1_thread``: :class:`InProcessBackend` (1 thread),
* ``inprocess_2_threads``: :class:`InProcessBackend` (2 threads, both cores),
* ``dask_2_workers``: a ``LocalCluster`` of 2 worker processes x 1 thread (started and warmed
  up before the rounds; start-up reported separately),
* ``dask_2_workers_with_store``: the same, writing every chunk to a results directory
  (atomic write + fsync + manifest update per chunk; the client's time per stored chunk is
  ``store_client_time_per_chunk_ms``),
* ``engine_1_thread`` / ``engine_2_threads``: ``run_montecarlo``'s own thread pool (no
  chunk layer), for reference,
* ``dask_2_workers_small_chunks``: the Dask run with chunks of 8 blocks (40 chunks), which
  shows what each chunk costs.

All modes must give bit-identical statistics (checked). Besides the ratios of the medians,
the medians of the ratios paired within each round are printed (``per_round_median_*``):
the machine is shared and its load drifts between rounds. Dask's overhead per chunk is reported
twice: from the run itself, ``(wall x workers - sum of in-worker compute times) / chunks``
(idle worker time per chunk: scheduling, transfer of the chunk's statistics, the client's
merge), and as the round trip of an empty task; the client's CPU time per chunk is the
difference of its CPU time between the small-chunk and the default run, per extra chunk.
The CPU the idle cluster's processes (this process, which holds the client, the scheduler
and the Nanny objects, and the two workers) use per second of wall time is measured with the library's quiet settings
(``backends.LOCAL_CLUSTER_CONFIG``) and with Dask's defaults. A compute-only two-thread probe
(``montecarlo_bench.two_core_scaling``, ~2 on two free cores) runs before and after: on a
machine whose second core is shared the speed-ups are bounded by it.

Usage: ``OPENBLAS_NUM_THREADS=1 python bench/dask_scaling.py [--samples 20000] [--repeats 5]
[--blocks-per-chunk N]``.
"""

from __future__ import annotations

import _common  # noqa: F401 - first: one BLAS thread, the checkout on sys.path

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path


def timed_run_chunk(params, blocks, **kwargs):
    """``montecarlo.run_chunk`` and its compute time in the worker [s]."""
    from building_sway.montecarlo import engine as mc

    t0 = time.perf_counter()
    out = mc.run_chunk(params, blocks, **kwargs)
    return out, time.perf_counter() - t0


def empty_task(i):
    return i


def idle_cluster_cpu(config=None, seconds: float = 4.0) -> dict:
    """CPU seconds per wall second of an idle local 2-worker cluster, by process: this
    process (the client, the scheduler and the Nanny objects, which a ``LocalCluster`` runs
    here) and the two worker processes.

    ``config``: Dask settings for the cluster's creation (``{}``: Dask's defaults), else
    the library's ``LOCAL_CLUSTER_CONFIG``."""
    import dask
    import psutil

    from building_sway.ensemble import backends

    saved = backends.LOCAL_CLUSTER_CONFIG
    if config is not None:  # a plain LocalCluster with these settings
        backends.LOCAL_CLUSTER_CONFIG = config
    try:
        with dask.config.set(dask.config.config):  # leaves the global settings unchanged
            backend = backends.DaskBackend.local(2)
    finally:
        backends.LOCAL_CLUSTER_CONFIG = saved
    try:
        workers = [psutil.Process(p) for p in backend.worker_pids().values()]
        assert all(w.ppid() == os.getpid() for w in workers)  # spawned by the nannies here
        time.sleep(1.0)

        def cpu(procs):
            return sum(sum(p.cpu_times()[:2]) for p in procs)

        c0, w0 = time.process_time(), cpu(workers)
        time.sleep(seconds)
        c1, w1 = time.process_time(), cpu(workers)
    finally:
        backend.close()
    out = {"client_scheduler_nannies": (c1 - c0) / seconds, "workers": (w1 - w0) / seconds}
    out["total_cores"] = sum(out.values())
    return out


def one_run(backend, params, settings, n_samples, seed, chunks, store_dir=None):
    """(wall [s], sum of chunk compute times [s], n_chunks, EnsembleStatistics, time in
    ResultStore.save [s])."""
    from building_sway.montecarlo import engine as mc
    from building_sway.ensemble.runs import run_chunked
    from building_sway.ensemble.resultstore import (
        ResultStore, decode_chunk_result, encode_chunk_result,
    )

    total = mc.ChunkResult()
    compute = [0.0]

    def consume(i, item):
        res, sec = item
        total.merge(res)
        compute[0] += sec

    store = None
    saving = [0.0]
    t0 = time.perf_counter()
    if store_dir is not None:
        store = ResultStore.open_run(store_dir, identity={"bench": n_samples}, chunks=chunks,
                                     resume=False)
        save = store.save

        def timed_save(i, data):  # the client's time per stored chunk
            ts = time.perf_counter()
            save(i, data)
            saving[0] += time.perf_counter() - ts

        store.save = timed_save
    run_chunked(timed_run_chunk, [(params, range(a, b)) for a, b in chunks], consume,
                backend=backend, store=store,
                encode=lambda item: encode_chunk_result(item[0]),
                decode=lambda data: (decode_chunk_result(data), 0.0),
                kwargs=dict(seed=seed, n_samples=n_samples, settings=settings), progress=False)
    stats = mc.ensemble_statistics(total, mc.building_system(params, settings), params=params,
                                   seed=seed, n_samples=n_samples)
    return time.perf_counter() - t0, compute[0], len(chunks), stats, saving[0]


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=20_000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--blocks-per-chunk", type=int, default=None,
                    help="default: parallel.auto_chunk_plan for 2 workers")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)

    import numpy as np

    from building_sway.montecarlo import engine as mc
    from building_sway.ensemble.runs import (
        DaskBackend, InProcessBackend, auto_chunk_plan, chunk_ranges,
    )
    from building_sway.params import Parameters
    from montecarlo_bench import two_core_scaling

    params = Parameters().replace(filter_damping_ratio=0.01)
    settings = mc.MonteCarloSettings()
    n, seed = args.samples, args.seed
    n_blocks = -(-n // settings.block_size)
    plan = (auto_chunk_plan(n_blocks, 2) if args.blocks_per_chunk is None
            else chunk_ranges(n_blocks, args.blocks_per_chunk))
    small = chunk_ranges(n_blocks, 8)
    mc.run_montecarlo(params, n_samples=256, seed=0, progress=False)  # load kernels here
    probe_before = two_core_scaling()
    idle_quiet = idle_cluster_cpu()
    idle_default = idle_cluster_cpu({})

    t0 = time.perf_counter()
    dask = DaskBackend.local(2)
    cluster_start_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    one_run(dask, params, settings, 1024, 0, chunk_ranges(16, 1))  # every worker loads the kernels
    warmup_s = time.perf_counter() - t0
    # round trip of empty tasks (after a warm-up batch)
    futs = dask.client.map(empty_task, range(50), pure=False)
    dask.client.gather(futs)
    t0 = time.perf_counter()
    futs = dask.client.map(empty_task, range(400), pure=False)
    dask.client.gather(futs)
    empty_ms = 1e3 * (time.perf_counter() - t0) / 400
    del futs

    inproc1, inproc2 = InProcessBackend(1), InProcessBackend(2)
    walls: dict[str, list[float]] = {k: [] for k in (
        "inprocess_1_thread", "inprocess_2_threads", "dask_2_workers",
        "dask_2_workers_with_store", "engine_1_thread", "engine_2_threads",
        "dask_2_workers_small_chunks")}
    client_cpu: dict[str, list[float]] = {"dask_2_workers": [], "dask_2_workers_small_chunks": []}
    overhead_ms: list[float] = []
    save_ms: list[float] = []
    compute_s: list[float] = []
    identical = True
    ref = None
    load: list[float] = []  # 1-min load average at the start of each round (others' work)
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(args.repeats):
            load.append(os.getloadavg()[0])
            for name, backend, store, per in (
                    ("inprocess_1_thread", inproc1, None, plan),
                    ("inprocess_2_threads", inproc2, None, plan),
                    ("dask_2_workers", dask, None, plan),
                    ("dask_2_workers_with_store", dask, Path(tmp) / f"r{rep}", plan),
                    ("dask_2_workers_small_chunks", dask, None, small)):
                c0 = time.process_time()
                wall, comp, n_chunks, stats, saving = one_run(backend, params, settings, n,
                                                              seed, per, store)
                if name in client_cpu:
                    client_cpu[name].append(time.process_time() - c0)
                walls[name].append(wall)
                if name == "dask_2_workers":
                    overhead_ms.append(1e3 * (2 * wall - comp) / n_chunks)
                    compute_s.append(comp)
                if store is not None:
                    save_ms.append(1e3 * saving / n_chunks)
                if ref is None:
                    ref = stats
                identical &= all(np.array_equal(getattr(stats, f), getattr(ref, f))
                                 for f in ("means", "variances", "se_means", "se_variances"))
            for name, threads in (("engine_1_thread", 1), ("engine_2_threads", 2)):
                t0 = time.perf_counter()
                stats = mc.run_montecarlo(params, n_samples=n, seed=seed, n_threads=threads,
                                          progress=False)
                walls[name].append(time.perf_counter() - t0)
                identical &= bool(np.array_equal(stats.variances, ref.variances))
    dask.close()
    probe_after = two_core_scaling()
    med = {k: statistics.median(v) for k, v in walls.items()}
    best = {k: min(v) for k, v in walls.items()}
    speed_1 = med["inprocess_1_thread"] / med["dask_2_workers"]
    speed_2 = med["inprocess_2_threads"] / med["dask_2_workers"]
    report = {
        "case": "paper, zeta_f = 0.01, t in [0, 60] s, dt = 1/28 s, statistics every step",
        "n_samples": n, "seed": seed, "n_chunks": len(plan),
        "blocks_per_chunk": sorted({b - a for a, b in plan}),
        "small_chunks_blocks_per_chunk": 8, "small_chunks_n_chunks": len(small),
        "repeats": args.repeats,
        "median_wall_s": med,
        "min_wall_s": best,
        "all_wall_s": walls,
        "dask_speedup_vs_inprocess_1_thread": speed_1,
        "target_vs_1_thread": 1.7, "meets_target_vs_1_thread": speed_1 >= 1.7,
        "dask_speedup_vs_inprocess_2_threads": speed_2,
        "target_vs_2_threads": 0.9, "meets_target_vs_2_threads": speed_2 >= 0.9,
        "inprocess_2_thread_speedup": med["inprocess_1_thread"] / med["inprocess_2_threads"],
        # paired within each round (the load drifts between rounds), then the median
        "per_round_median_dask_speedup_vs_1_thread": statistics.median(
            a / b for a, b in zip(walls["inprocess_1_thread"], walls["dask_2_workers"])),
        "per_round_median_dask_speedup_vs_2_threads": statistics.median(
            a / b for a, b in zip(walls["inprocess_2_threads"], walls["dask_2_workers"])),
        "per_round_median_inprocess_2_thread_speedup": statistics.median(
            a / b for a, b in zip(walls["inprocess_1_thread"], walls["inprocess_2_threads"])),
        "best_of_rounds_dask_speedup_vs_1_thread": best["inprocess_1_thread"]
        / best["dask_2_workers"],
        "best_of_rounds_dask_speedup_vs_2_threads": best["inprocess_2_threads"]
        / best["dask_2_workers"],
        "small_chunks_speedup_vs_inprocess_2_threads": med["inprocess_2_threads"]
        / med["dask_2_workers_small_chunks"],
        "client_cpu_s_median": {k: statistics.median(v) for k, v in client_cpu.items()},
        "client_cpu_ms_per_chunk": None if len(small) <= len(plan) else 1e3 * (
            statistics.median(client_cpu["dask_2_workers_small_chunks"])
            - statistics.median(client_cpu["dask_2_workers"])) / (len(small) - len(plan)),
        "idle_cluster_cpu_cores_library_settings": idle_quiet,
        "idle_cluster_cpu_cores_dask_defaults": idle_default,
        "store_client_time_per_chunk_ms": statistics.median(save_ms),
        "dask_overhead_per_chunk_ms_in_run": statistics.median(overhead_ms),
        "dask_empty_task_round_trip_ms": empty_ms,
        "median_sum_of_chunk_compute_s_dask": statistics.median(compute_s),
        "dask_chunk_compute_per_worker_s_by_round": [c / 2 for c in compute_s],
        "loadavg_1min_at_round_start": load,
        "cluster_start_s": cluster_start_s, "worker_warmup_s": warmup_s,
        "two_core_scaling_of_a_spin_loop_before": probe_before,
        "two_core_scaling_of_a_spin_loop_after": probe_after,
        "bit_identical_statistics": bool(identical),
        "cpu_count": os.cpu_count(),
    }
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()
