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

import argparse
import json
import time

# before numpy: one BLAS thread, the checkout on the path
from _common import cold_and_warm, timed_import


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--scipy", action="store_true", help="also time the scipy reference path")
    args = ap.parse_args(argv)

    t_import, (el,) = timed_import("building_sway.moments.linearization")
    timings, r = cold_and_warm(el.equivalent_linearization, args.repeats,
                               dispatcher=el._run_closed,
                               module="building_sway.moments.linearization",
                               call="equivalent_linearization()")
    fine = el.equivalent_linearization(rtol=el.DEFAULT_RTOL / 100, atol=el.DEFAULT_ATOL / 100)
    accuracy = el.relative_change(r, fine)

    report = {
        "case": "paper: N=1, zeta_f=0.01, 0-60 s, dt_output=0.05 s, route=closed_form, "
                "integrator=compiled",
        "rtol": el.DEFAULT_RTOL,
        "atol": el.DEFAULT_ATOL,
        "success": bool(r.success),
        "n_steps": r.n_steps,
        "n_rhs": r.n_rhs,
        "import_s": t_import,
        **timings,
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
