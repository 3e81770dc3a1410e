"""Benchmark of equivalent linearization on the paper's case; prints one JSON object.

The case: N = 1, zeta_f = 0.01, t in [0, 60] s, output every 0.05 s, default tolerances
(building_sway.moments.linearization.DEFAULT_RTOL / DEFAULT_ATOL), compiled closed-form route.

Reported (times in seconds):

* ``import_s``: importing building_sway.moments.linearization (numba included);
* ``first_call_s``: the first call in this process (loads numba's on-disk cache, or compiles
  when there is none: see ``cache_was_warm``);
* ``second_process_first_call_s``: the first call in a fresh process once the cache exists;
* ``median_s`` / ``min_s`` over ``repeats`` warm calls (``target_s`` = 0.010), and
  ``median_cpu_s`` (process CPU time, insensitive to other processes sharing the cores);
* ``el_rel_accuracy``: largest change of any mean or variance curve, relative to that curve's
  peak, when both tolerances are tightened 100x;
* optional (``--scipy``): the scipy DOP853 reference at rtol 1e-8 for comparison.

Usage: ``python bench/el_bench.py [--repeats 30] [--scipy]``.
"""

from __future__ import annotations

import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"  # before numpy: no spinning BLAS threads

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

_ROOT = Path(__file__).resolve().parents[1]
if str(_ROOT) not in sys.path:  # run from a checkout without installing
    sys.path.insert(0, str(_ROOT))
sys.path.insert(0, str(_ROOT / "bench"))

from _common import fresh_process_first_call  # noqa: E402

_FIRST_CALL_SNIPPET = """
import os, time
os.environ["OPENBLAS_NUM_THREADS"] = "1"
t0 = time.perf_counter()
from building_sway.moments import linearization as el
t1 = time.perf_counter()
r = el.equivalent_linearization()
t2 = time.perf_counter()
print(t1 - t0, t2 - t1, int(r.success))
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--scipy", action="store_true", help="also time the scipy reference path")
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    import numpy as np

    from building_sway.moments import linearization as el
    t_import = time.perf_counter() - t0

    cache_was_warm = None
    t0 = time.perf_counter()
    r = el.equivalent_linearization()
    t_first = time.perf_counter() - t0
    stats = getattr(el._run_closed, "stats", None)
    if stats is not None:
        cache_was_warm = bool(sum(stats.cache_hits.values()))

    times, cpu = [], []
    for _ in range(max(1, args.repeats)):
        t0, c0 = time.perf_counter(), time.process_time()
        r = el.equivalent_linearization()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)

    fine = el.equivalent_linearization(rtol=el.DEFAULT_RTOL / 100, atol=el.DEFAULT_ATOL / 100)
    accuracy = el.relative_change(r, fine)
    fresh_import, fresh_first = fresh_process_first_call(_FIRST_CALL_SNIPPET)

    report = {
        "case": "paper: N=1, zeta_f=0.01, 0-60 s, dt_output=0.05 s, route=closed_form, "
                "integrator=compiled",
        "rtol": el.DEFAULT_RTOL,
        "atol": el.DEFAULT_ATOL,
        "success": bool(r.success),
        "n_steps": r.n_steps,
        "n_rhs": r.n_rhs,
        "import_s": t_import,
        "first_call_s": t_first,
        "cache_was_warm": cache_was_warm,
        "second_process_import_s": fresh_import,
        "second_process_first_call_s": fresh_first,
        "repeats": len(times),
        "median_s": float(np.median(times)),
        "min_s": float(np.min(times)),
        "median_cpu_s": float(np.median(cpu)),
        "target_s": 0.010,
        "el_rel_accuracy": accuracy,
        "min_eigenvalue": r.min_eigenvalue,
        "min_scaled_eigenvalue": r.min_scaled_eigenvalue,
    }
    if args.scipy:
        t0 = time.perf_counter()
        rs = el.equivalent_linearization(integrator="scipy", rtol=1e-8, atol=1e-12)
        report["scipy_dop853_rtol1e-8_s"] = time.perf_counter() - t0
        report["scipy_vs_compiled_rel_change"] = el.relative_change(rs, fine)
    print(json.dumps(report, indent=2))
    return 0 if r.success else 1


if __name__ == "__main__":
    raise SystemExit(main())
