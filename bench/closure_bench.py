"""Benchmark of the order-4 cumulant-neglect closure on the paper's case; prints one JSON object.

The case: N = 1, zeta_f = 0.01, t in [0, 60] s, output every 0.05 s, default tolerances
(building_sway.moments.engine.DEFAULT_RTOL / DEFAULT_ATOL), compiled integrator, closure in
the quasi-static car frame (329 moment equations).

Reported (times in seconds):

* ``import_s``: importing building_sway.moments.closure (numba included);
* ``first_call_s``: the first call in this process (loads numba's on-disk cache, or compiles
  when there is none: see ``cache_was_warm``);
* ``second_process_first_call_s``: the first call in a fresh process once the cache exists;
* ``median_s`` / ``min_s`` over ``repeats`` warm calls, and ``median_cpu_s`` (process CPU
  time); ``n_equations``, ``n_steps``, ``n_rhs``;
* ``rel_accuracy``: largest change of any mean or variance curve, relative to its peak, when
  both tolerances are tightened 100x;
* ``other_methods_median_s``: warm times of cumulant3, cumulant2 (car frame) and the paper's
  Gaussian equivalent linearization;
* Monte Carlo for comparison (``building_sway.montecarlo.engine.run_montecarlo``, default step,
  all cores): ``mc_4000_s`` for 4000 samples, the relative standard error of Var[q] it
  leaves (max over 20-60 s), and ``mc_samples_for_1pct_se`` / ``mc_time_for_1pct_se_s``: the
  samples (and the time, scaled linearly) for a 1 % standard error of Var[q] over 20-60 s,
  the closure having no sampling error at all. ``--no-mc`` skips this part.

Usage: ``python bench/closure_bench.py [--repeats 10] [--no-mc]``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from statistics import median as _median

# before numpy: one BLAS thread, the checkout on the path
from _common import cold_and_warm, time_calls, timed_import


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--no-mc", action="store_true", help="skip the Monte Carlo comparison")
    args = ap.parse_args(argv)

    import_s, (closure, linearization) = timed_import("building_sway.moments.closure",
                                                      "building_sway.moments.linearization")
    import numpy as np

    from building_sway.params import Parameters

    params = Parameters()
    timings, res = cold_and_warm(lambda: closure.moment_closure(params), args.repeats,
                                 dispatcher=closure._run_model,
                                 module="building_sway.moments.closure", call="moment_closure()")

    fine = closure.moment_closure(params, rtol=res.rtol / 100, atol=res.atol / 100,
                                  scales=res.scales)
    rel = linearization.relative_change(res, fine)

    others = {}
    for name, fn in (("cumulant3", lambda: closure.moment_closure(params, method="cumulant3")),
                     ("cumulant2", lambda: closure.moment_closure(params, method="cumulant2")),
                     ("gaussian", lambda: linearization.equivalent_linearization(params))):
        fn()
        others[name] = _median(time_calls(fn, max(3, args.repeats // 2))[0])

    out = dict(case="paper, N=1, zeta_f=0.01, 0-60 s every 0.05 s, cumulant4, quasi-static "
                    "car frame, compiled",
               import_s=import_s, **timings, success=bool(res.success), message=res.message,
               n_equations=int(len(res.monomials) + len(res.labels)),
               n_steps=int(res.n_steps), n_rhs=int(res.n_rhs), rtol=res.rtol, atol=res.atol,
               rel_accuracy=rel, other_methods_median_s=others)

    if not args.no_mc:
        from building_sway.montecarlo import engine as montecarlo
        montecarlo.run_montecarlo(params, n_samples=256, seed=1, progress=False)  # warm-up
        w0 = time.perf_counter()
        mc = montecarlo.run_montecarlo(params, n_samples=4000, seed=1, progress=False)
        mc_s = time.perf_counter() - w0
        k = mc.times >= 20.0
        i = mc.index("q1")
        rel_se = float(np.max(mc.se_variances[k, i] / mc.variances[k, i]))
        n_1pct = int(np.ceil(4000 * (rel_se / 0.01) ** 2))
        out.update(mc_4000_s=mc_s, mc_threads=os.cpu_count(), mc_rel_se_var_q=rel_se,
                   mc_samples_for_1pct_se=n_1pct, mc_time_for_1pct_se_s=mc_s * n_1pct / 4000,
                   speedup_vs_mc_1pct=mc_s * n_1pct / 4000 / timings["median_s"])
    print(json.dumps(out, indent=2))
    return 0 if res.success else 1


if __name__ == "__main__":
    sys.exit(main())
