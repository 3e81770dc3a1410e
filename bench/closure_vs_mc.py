"""Moment methods against Monte Carlo on the paper's case; prints one JSON object.

For zeta_f in {0.01, 0.001} (MODEL.md section 4; N = 1, 0-60 s): one Monte Carlo run
(``building_sway.montecarlo.engine.run_montecarlo``, default step 1/28 s, fixed seed, ``--samples``
paths, at least 4000) and, on its output grid,

* ``gaussian``: the paper's equivalent linearization (Gaussian closure, Eqs. 4.3, 4.19);
* ``cumulant4``: order-4 cumulant neglect in the quasi-static car frame (the default);
* ``cumulant3``, ``cumulant2``: orders 3 and 2 in the car frame;
* ``cumulant4_original``: order 4 in the model's own coordinates (becomes unstable for
  zeta_f = 0.01; its errors are taken up to the reported failure time, ``valid_until_s``).

For Var[q] and Var[u_M], each method reports over 20-60 s: ``max_rel_error`` = max_t |V - V_mc|
/ V_mc, the time of that maximum, the Monte Carlo relative standard error there, and
``max_abs_z`` = max_t |V - V_mc| / se (se the standard error of the ensemble variance). Part of
``max_rel_error`` is sampling noise: with n samples the noise alone reaches a few se, so use
``--samples`` well above 4000 (the default 64000 takes ~10 s per case on two cores).

Usage: ``python bench/closure_vs_mc.py [--samples 64000] [--seed 2024]``.
"""

from __future__ import annotations

import _common  # noqa: F401 - first: one BLAS thread, the checkout on sys.path

import argparse
import dataclasses
import json
import sys
import time


T_FROM, T_TO = 20.0, 60.0
STATES = ("q1", "uM")


def _errors(res, mc, t_valid):
    import numpy as np

    k = (mc.times >= T_FROM) & (mc.times <= min(T_TO, t_valid))
    out = {}
    for lab in STATES:
        i = mc.index(lab)
        v, se = mc.variances[k, i], mc.se_variances[k, i]
        d = np.abs(res.variance(lab)[k] - v)
        rel = d / v
        j = int(np.nanargmax(rel))
        out[f"var_{lab}"] = dict(max_rel_error=float(rel[j]),
                                 at_time_s=float(mc.times[k][j]),
                                 mc_rel_se_there=float(se[j] / v[j]),
                                 max_abs_z=float(np.nanmax(d / se)))
    return out


def _failure_time(res) -> float:
    if res.success:
        return float("inf")
    try:
        return float(res.message.split("t = ")[1].split(" s")[0])
    except (IndexError, ValueError):
        return float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=64000)
    ap.add_argument("--seed", type=int, default=2024)
    args = ap.parse_args(argv)
    if args.samples < 4000:
        ap.error("--samples must be at least 4000")

    from building_sway.moments import closure, linearization
    from building_sway.montecarlo import engine as montecarlo
    from building_sway.params import Parameters

    base = Parameters()
    report = dict(window_s=[T_FROM, T_TO], samples=args.samples, seed=args.seed, cases={})
    for zeta_f in (0.01, 0.001):
        params = dataclasses.replace(base, sway=dataclasses.replace(
            base.sway, filter_damping_ratio=zeta_f))
        t0 = time.perf_counter()
        mc = montecarlo.run_montecarlo(params, n_samples=args.samples, seed=args.seed,
                                       progress=False)
        case = dict(mc=dict(success=bool(mc.success), message=mc.message, dt=mc.dt,
                            wall_s=time.perf_counter() - t0), methods={})
        runs = {
            "gaussian": lambda: linearization.equivalent_linearization(params, times=mc.times),
            "cumulant4": lambda: closure.moment_closure(params, times=mc.times),
            "cumulant3": lambda: closure.moment_closure(params, method="cumulant3",
                                                        times=mc.times),
            "cumulant2": lambda: closure.moment_closure(params, method="cumulant2",
                                                        times=mc.times),
            "cumulant4_original": lambda: closure.moment_closure(
                params, times=mc.times, coordinates="original"),
        }
        for name, run in runs.items():
            run()  # warm-up (numba cache)
            t0 = time.perf_counter()
            res = run()
            wall = time.perf_counter() - t0
            t_valid = _failure_time(res)
            entry = dict(success=bool(res.success), message=res.message, wall_s=wall,
                         valid_until_s=None if t_valid == float("inf") else t_valid)
            entry.update(_errors(res, mc, t_valid))
            case["methods"][name] = entry
        report["cases"][f"zeta_f={zeta_f:g}"] = case
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
