"""Benchmark of the stochastic engine on the paper's case; prints one JSON object.

Case: N = 1, zeta_f = 0.01, t in [0, 60] s. EL: output every 0.05 s, default tolerances,
compiled closed-form route. Monte Carlo: 1000 samples, default step 1/28 s, both cores,
statistics every second step (0.0714 s, the grid of the report's figures, comparable to the
EL's 0.05 s); ``mc_seconds_output_every_step`` is the same run with statistics at every step. The EL and MC runs alternate in one loop (side by side, same machine
state); the keys are medians of those runs, measured inside this process after warm-up.
First calls (disk-cache load or compilation) are reported separately, also for a second,
fresh process.

Keys: el_seconds, mc_seconds, el_first_call_seconds, mc_first_call_seconds,
el_second_process_first_call_seconds, mc_second_process_first_call_seconds,
mc_sample_steps_per_second, el_over_mc, el_rel_accuracy (largest change of any mean or
variance curve, relative to its peak, when the tolerances are tightened 100x),
mc_rel_accuracy (largest change of mean and variance, relative to each curve's peak, against
a run with an 8x finer step on the same noise paths).

Usage: ``python bench/stochastic.py [--repeats 15]``.
"""

from __future__ import annotations

from _common import fresh_process_first_call  # first: one BLAS thread, the checkout on sys.path

import argparse
import json
import statistics
import time


from montecarlo_bench import two_core_scaling

_FRESH = """
import time
from building_sway.moments import linearization as el
from building_sway.montecarlo import engine as mc
from building_sway.params import Parameters
p = Parameters()
t0 = time.perf_counter(); el.equivalent_linearization(p); t1 = time.perf_counter()
mc.run_montecarlo(p, n_samples=1000, seed=1, progress=False); t2 = time.perf_counter()
print(t1 - t0, t2 - t1)
"""


def fresh_process() -> dict:
    """First EL and MC calls [s] in a new process (numba's disk cache loaded)."""
    el_s, mc_s = fresh_process_first_call(_FRESH)
    return dict(el=el_s, mc=mc_s)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--samples", type=int, default=1000)
    args = ap.parse_args(argv)

    from building_sway.moments import linearization as el
    from building_sway.montecarlo import engine as mc
    from building_sway.params import Parameters

    params = Parameters().replace(filter_damping_ratio=0.01)
    t0 = time.perf_counter()
    el.equivalent_linearization(params)
    el_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    mc.run_montecarlo(params, n_samples=args.samples, seed=1, progress=False)
    mc_first = time.perf_counter() - t0

    el_t, mc_t, mc_every = [], [], []
    for rep in range(args.repeats):
        t0 = time.perf_counter()
        r = el.equivalent_linearization(params)
        el_t.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        m = mc.run_montecarlo(params, n_samples=args.samples, seed=2 + rep, progress=False,
                              dt_output=2 * mc.DEFAULT_DT)
        mc_t.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        mc.run_montecarlo(params, n_samples=args.samples, seed=2 + rep, progress=False)
        mc_every.append(time.perf_counter() - t0)
    el_s, mc_s = statistics.median(el_t), statistics.median(mc_t)
    fine = el.equivalent_linearization(params, rtol=el.DEFAULT_RTOL / 100,
                                       atol=el.DEFAULT_ATOL / 100)
    acc = mc.step_accuracy(params, n_samples=args.samples, seed=1)
    n_steps = m.settings.n_steps
    fresh = fresh_process()
    report = {
        "case": "paper, N=1, zeta_f=0.01, 0-60 s; EL output 0.05 s; MC 1000 samples, dt 1/28 s",
        "repeats": args.repeats,
        "el_seconds": el_s,
        "mc_seconds": mc_s,
        "el_first_call_seconds": el_first,
        "mc_first_call_seconds": mc_first,
        "el_second_process_first_call_seconds": fresh["el"],
        "mc_second_process_first_call_seconds": fresh["mc"],
        "mc_seconds_output_every_step": statistics.median(mc_every),
        "mc_sample_steps_per_second": args.samples * n_steps / mc_s,
        "two_core_scaling_of_a_spin_loop": two_core_scaling(),
        "el_over_mc": el_s / mc_s,
        "el_rel_accuracy": el.relative_change(r, fine),
        "mc_rel_accuracy": float(acc.mc_rel_accuracy),
        "el_success": bool(r.success),
        "mc_success": bool(m.success),
        "targets": {"el_seconds": 0.010, "mc_seconds": 0.060, "el_rel_accuracy": 1e-6,
                    "mc_rel_accuracy": 1e-3},
    }
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()
