"""Benchmark of the Monte Carlo engine (building_sway.montecarlo.engine); prints one JSON object.

Case: the paper's (Section 5, zeta_f = 0.01), 1000 samples, t in [0, 60] s, the default step
dt = 1/28 s, statistics at every step. Reported: the first call in this process (import
excluded; loads the disk-cached kernels, or compiles them if the cache is cold), the median
wall time of repeated runs after warm-up on all cores and on one thread, sample-steps per
second, how well a compute-only loop scales to two threads on this machine right now (the
multi-thread timing is only meaningful when that is near 2), and mc_rel_accuracy, the
largest change of any mean or variance curve (relative to its peak) against a run with an 8x
finer step on the same noise paths (``montecarlo.step_accuracy``).

Usage: ``python bench/montecarlo_bench.py [--samples 1000] [--repeats 7] [--no-accuracy]
[--cold]`` (``--cold`` also times a fresh process with an empty kernel cache).
"""

from __future__ import annotations

from _common import ROOT  # first: one BLAS thread, the checkout on sys.path

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time


_COLD = """
import os, time, json
t0 = time.perf_counter()
from building_sway import montecarlo as mc
t1 = time.perf_counter()
mc.run_montecarlo(n_samples={n}, seed=1, progress=False)
print(json.dumps(dict(import_s=t1 - t0, first_call_s=time.perf_counter() - t1)))
"""


def cold_start(n_samples: int) -> dict:
    """Import and first-call times of a fresh process with an empty numba cache."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=str(ROOT))
        out = subprocess.run([sys.executable, "-c", _COLD.format(n=n_samples)], env=env,
                             capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def two_core_scaling(n: int = 50_000_000) -> float:
    """Throughput of two threads over one on a compute-only numba loop (~2 on two free cores;
    ~1 when the second core is busy or shared, e.g. by a noisy neighbour of this VM)."""
    import threading

    import numba

    @numba.njit(nogil=True)
    def spin(k):
        s, x = 0.0, 1.0
        for _ in range(k):
            x = x * 1.0000001 + 1e-9
            s += x
        return s

    spin(10)
    t0 = time.perf_counter()
    spin(n)
    one = time.perf_counter() - t0
    threads = [threading.Thread(target=spin, args=(n,)) for _ in range(2)]
    t0 = time.perf_counter()
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    return 2.0 * one / (time.perf_counter() - t0)


def _median_runs(mc, params, n_samples, repeats, n_threads):
    walls, cpus = [], []
    for rep in range(repeats):
        c0, w0 = time.process_time(), time.perf_counter()
        res = mc.run_montecarlo(params, n_samples=n_samples, seed=2 + rep, progress=False,
                                n_threads=n_threads)
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    return res, walls, cpus


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--no-accuracy", action="store_true")
    ap.add_argument("--cold", action="store_true")
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    from building_sway.montecarlo import engine as mc
    from building_sway.params import Parameters
    import_s = time.perf_counter() - t0

    params = Parameters().replace(filter_damping_ratio=0.01)
    n_threads = os.cpu_count() or 1
    t0 = time.perf_counter()
    first = mc.run_montecarlo(params, n_samples=args.samples, seed=1, progress=False)
    first_call_s = time.perf_counter() - t0
    cache_hit = sum(mc._kernel_n1.stats.cache_hits.values()) > 0

    scaling = two_core_scaling()
    res, walls, cpus = _median_runs(mc, params, args.samples, args.repeats, n_threads)
    _, walls1, _ = _median_runs(mc, params, args.samples, max(3, args.repeats // 2), 1)
    st = res.settings
    wall = statistics.median(walls)
    report = {
        "case": "paper, zeta_f = 0.01, t in [0, 60] s",
        "n_samples": args.samples,
        "dt_s": st.dt,
        "n_steps": st.n_steps,
        "output_every": st.output_every,
        "n_threads": n_threads,
        "success": bool(first.success and res.success),
        "max_omega_dt": mc.building_system(params, st).max_omega_dt,
        "rk4_stability_limit": mc.RK4_STABILITY_LIMIT,
        "import_s": import_s,
        "first_call_s": first_call_s,
        "first_call_kernel_cache_hit": cache_hit,
        "median_wall_s": wall,
        "min_wall_s": min(walls),
        "median_cpu_s": statistics.median(cpus),
        "median_wall_1_thread_s": statistics.median(walls1),
        "two_core_scaling_of_a_spin_loop": scaling,
        "sample_steps_per_s": args.samples * st.n_steps / wall,
        "cpu_ns_per_sample_step": 1e9 * statistics.median(cpus) / (args.samples * st.n_steps),
        "repeats": args.repeats,
    }
    if not args.no_accuracy:
        t0 = time.perf_counter()
        acc = mc.step_accuracy(params, n_samples=args.samples, seed=1, refine=8)
        report["mc_rel_accuracy"] = acc.mc_rel_accuracy
        report["mc_rel_accuracy_refine"] = 8
        report["mc_rel_accuracy_by_state"] = {
            label: {"mean": float(m), "var": float(v)}
            for label, m, v in zip(acc.labels, acc.mean_error, acc.variance_error)}
        report["accuracy_s"] = time.perf_counter() - t0
    if args.cold:
        report["cold"] = cold_start(args.samples)
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()
