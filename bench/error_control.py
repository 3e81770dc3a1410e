"""Error control (local and global) against fixed steps (issue #5); prints one JSON object.

Case: the harmonic standard system (BuildingSway -> CableCar, N = 1, the paper's
parameters), t in [0, 60] s, Jacobi; accuracy = max |q1 - q1_ref| on the 0.08 s output grid,
q1_ref from the in-process deterministic solver (DOP853, rtol 1e-10). Work = FMU steps
(``fmi2DoStep`` calls of both FMUs, every trial and rejected step included).

1. ``fixed``: steps 0.04 ... 0.0025 s; the error is fitted as C h^p (p from the two finest
   steps) to give the fixed step, and its FMU steps, for any accuracy.
2. ``error_control``: step doubling (``MasterConfig.error_control = tol``, largest step
   0.08 s) for several tolerances, each with the FMU steps the fixed step of the same
   accuracy needs (from the fit) and the ratio.
3. ``best_schedule``: how much knowing *where* the error matters could save. The run is
   cut into 15 windows of 4 s (50 output intervals each); in turn, one window is run at
   0.04 s and the rest at 0.01 s (a prescribed step schedule: the bench replaces the
   master's fixed-step loop by one that follows the schedule). To first order the error
   signal is a sum of window contributions ``D_k(t) (h_k / 0.01)^p`` (the superposition
   residual is reported). With x_k = (h_k / 0.01)^p the error limit is linear in x and the
   number of steps convex, so the schedule with the fewest steps whose predicted signed
   error stays within the target is found exactly (SLSQP); its steps, rounded down to
   divisors of the output interval, are then run for real, and its measured steps are
   compared with the fixed step of the same measured error. This is the best over steps
   constant on 4 s windows within the first-order model, not a proof over all schedules.
4. ``global_error_control``: ``error_estimate="global"`` (error_order 2) for several
   tolerances: the h, 2h and 4h trajectories side by side, Richardson-extrapolated values,
   repeated attempts with the predicted step until the estimated error of the whole run is
   within tolerance. Its error, estimate, FMU steps of all attempts, the fixed step's FMU
   steps for the same error and for the requested tolerance, and its wall time per FMU
   step over the fixed runs' (the cost of the FMU-state saves and restores).
5. ``verdict``: local step doubling takes, for every accepted step H, one step of H and two
   of H/2 per FMU and keeps the halves: at least 1.5 times the FMU steps of running the
   kept steps directly, before any rejection, even if it chose the best schedule; the
   ratios of both controllers to the fixed step.
6. ``linear_pair``: for contrast, a case where it does win (the test
   ``test_error_control_reaches_tolerance_with_fewer_steps``: a fast transient, then slow
   decay; the fixed step's error from the closed-form recursion).

Usage: ``python bench/error_control.py``
"""

from __future__ import annotations

import _common  # noqa: F401 - first: one BLAS thread, the checkout on sys.path

import json
import tempfile
from pathlib import Path

import numpy as np

T_END, GRID = 60.0, 0.08  # s; output grid (every step size used divides it)
WINDOW, FINE, COARSE = 4.0, 0.01, 0.04  # s (WINDOW: a multiple of GRID)


def scheduled_loop(schedule):
    """A replacement for the master's fixed-step loop taking the step ``schedule(t)`` [s]
    (a divisor of GRID) on each output interval [t, t + GRID]."""

    def run(coupler, recorder, cfg, stats):
        step = coupler.jacobi_stepper()
        n_out = round((cfg.t_end - cfg.t_start) / GRID)
        for i in range(n_out):
            a = cfg.t_start + i * GRID
            k = round(GRID / schedule(a))
            for j in range(k):
                t = a + j * GRID / k
                if step(t, GRID / k) is not None:
                    raise RuntimeError(f"an FMU failed at t = {t} s")
            stats["n_steps"] += k
            stats["n_fmu_steps"] += k * len(coupler.slaves)
            recorder.record(a + GRID, coupler.Y)
        return cfg.t_end

    return run


def run_scheduled(master_mod, system, schedule):
    """A co-simulation run (0-T_END, record q1) with the step ``schedule(t)``."""
    from building_sway.cosim.master import MasterConfig, run_cosim

    saved = master_mod.run_fixed
    master_mod.run_fixed = scheduled_loop(schedule)
    try:
        r = run_cosim(system, MasterConfig(step=GRID, t_end=T_END, record=("car.q1",)))
    finally:
        master_mod.run_fixed = saved
    assert r.success, r.message
    return r


def best_schedule(d: np.ndarray, target: float, p: float) -> np.ndarray:
    """Steps h_k [s] (one per window, at most GRID) minimising sum_k WINDOW / h_k subject to
    max_t |sum_k (h_k / FINE)^p d_k(t)| <= target (convex in x_k = (h_k / FINE)^p)."""
    from scipy.optimize import minimize

    x_max = (GRID / FINE) ** p
    n = len(d)

    def steps(x):
        return float(np.sum(WINDOW / (FINE * x ** (1 / p))))

    def grad(x):
        return -WINDOW / (p * FINE) * x ** (-1 / p - 1)

    predicted = float(np.max(np.abs(d.sum(axis=0))))  # uniform x = 1 (h = FINE)
    x0 = np.full(n, min(x_max, 0.99 * target / predicted))  # feasible start
    cons = [{"type": "ineq", "fun": lambda x: target - d.T @ x, "jac": lambda x: -d.T},
            {"type": "ineq", "fun": lambda x: target + d.T @ x, "jac": lambda x: d.T}]
    res = minimize(steps, x0, jac=grad, method="SLSQP", constraints=cons,
                   bounds=[(1e-6, x_max)] * n, options={"maxiter": 500, "ftol": 1e-12})
    x = res.x if res.success else x0
    return FINE * x ** (1 / p)


def main() -> dict:
    from building_sway.cosim import master as master_mod
    from building_sway.testing.linear_pair import LinearPair, write_pair_system
    from building_sway.cosim.master import MasterConfig, run_cosim
    from building_sway.testing.probe_fmus import build_linear_lag_fmu
    from building_sway.cosim.standard import write_standard_system
    from building_sway.cosim.system import load_system
    from building_sway.deterministic import solve_deterministic
    from building_sway.fmu import build_fmus
    from building_sway.params import Parameters

    report: dict = {"case": "harmonic standard system, paper's parameters, 0-60 s, Jacobi; "
                            "error = max |q1 - q1_ref| [m] on the 0.08 s grid; work = FMU steps"}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        ssp = write_standard_system(tmp / "standard.ssp", fmus=build_fmus(tmp / "fmus"))
        ref = solve_deterministic(Parameters(), t_end=T_END, dt_output=GRID).value("q1")

        with load_system(ssp) as system:
            def error(res):
                assert res.success, res.message
                return float(np.max(np.abs(res.value("car.q1") - ref)))

            fixed = []
            for h in (0.04, 0.02, 0.01, 0.005, 0.0025):
                r = run_cosim(system, MasterConfig(step=h, t_end=T_END, record=("car.q1",),
                                                   record_every=round(GRID / h)))
                fixed.append({"step_s": h, "error_m": error(r), "fmu_steps": r.n_fmu_steps,
                              "elapsed_s": r.elapsed})
            (h1, e1), (h2, e2) = [(f["step_s"], f["error_m"]) for f in fixed[-2:]]
            p = float(np.log(e1 / e2) / np.log(h1 / h2))
            c = e2 / h2 ** p

            def fixed_fmu_steps(err):  # both FMUs, 0-60 s, at the step of this accuracy
                return 2 * T_END / (err / c) ** (1 / p)

            report["fixed"] = fixed
            report["fixed_error_fit"] = {"C": c, "order": p}

            ec = []
            for tol in (1e-5, 1e-6, 1e-7, 1e-8):
                r = run_cosim(system, MasterConfig(step=GRID, t_end=T_END, record=("car.q1",),
                                                   error_control=tol))
                e = error(r)
                ec.append({"tol": tol, "error_m": e, "accepted": r.n_steps,
                           "rejected": r.n_rejected, "fmu_steps": r.n_fmu_steps,
                           "kept_step_s_median": float(np.median(r.accepted_steps[:, 1]) / 2),
                           "fixed_fmu_steps_same_error": fixed_fmu_steps(e),
                           "ratio_to_fixed": r.n_fmu_steps / fixed_fmu_steps(e)})
            report["error_control"] = ec
            fixed_per_step = float(np.median([f["elapsed_s"] / f["fmu_steps"] for f in fixed]))

            gl = []
            for tol in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7):
                r = run_cosim(system, MasterConfig(step=GRID, t_end=T_END, record=("car.q1",),
                                                   error_control=tol, error_estimate="global",
                                                   error_order=2))
                e = error(r)
                rows = np.searchsorted(r.times, r.error_estimates["time"] - 1e-9)
                gl.append({"tol": tol, "error_m": e,
                           "estimate_m": float(np.max(r.error_estimates["car.q1"])),
                           "error_at_estimate_points_m": float(np.max(np.abs(
                               r.value("car.q1")[rows] - ref[rows]))),
                           "attempts_h_s": [a["step_s"] for a in r.attempts],
                           "order_ratios": [a.get("order_ratio") for a in r.attempts],
                           "fmu_steps": r.n_fmu_steps,
                           "fixed_fmu_steps_same_error": fixed_fmu_steps(e),
                           "ratio_to_fixed": r.n_fmu_steps / fixed_fmu_steps(e),
                           "fixed_fmu_steps_at_tol": fixed_fmu_steps(tol),
                           "ratio_to_fixed_at_tol": r.n_fmu_steps / fixed_fmu_steps(tol),
                           "elapsed_s": r.elapsed,
                           "time_per_fmu_step_over_fixed": r.elapsed / r.n_fmu_steps
                           / fixed_per_step,
                           "wall_time_ratio_to_fixed_same_error": r.elapsed / (
                               fixed_per_step * fixed_fmu_steps(e))})
            report["global_error_control"] = gl

            n_win = round(T_END / WINDOW)
            signals = {}
            for k in [-1, *range(n_win)]:
                r = run_scheduled(master_mod, system, lambda t, k=k: COARSE if
                                  k * WINDOW <= t + 1e-9 < (k + 1) * WINDOW else FINE)
                signals[k] = r.value("car.q1") - ref
            base = signals[-1]
            scale = (COARSE / FINE) ** p - 1
            d = np.array([(signals[k] - base) / scale for k in range(n_win)])  # at h = FINE

            schedules = []
            for target in (fixed[1]["error_m"], fixed[2]["error_m"]):
                hk = best_schedule(d, target, p)
                real = GRID / np.ceil(GRID / hk - 1e-9)  # divisors of GRID, not larger
                r = run_scheduled(master_mod, system, lambda t: real[min(
                    int((t + 1e-9) // WINDOW), n_win - 1)])
                e = error(r)
                uniform = fixed_fmu_steps(e) / 2
                schedules.append({
                    "target_error_m": target,
                    "model_steps": float((WINDOW / hk).sum()),
                    "model_steps_s_by_window": [float(x) for x in hk],
                    "run_steps_s_by_window": [float(x) for x in real],
                    "run_error_m": e, "run_steps": r.n_steps,
                    "fixed_steps_same_error": uniform,
                    "ratio": r.n_steps / uniform})
    report["best_schedule"] = {
        "window_s": WINDOW,
        "error_added_by_window_at_0.04_s_m": [float(np.abs(signals[k] - base).max())
                                              for k in range(n_win)],
        "superposition_residual_m": float(np.max(np.abs(d.sum(axis=0) - base))),
        "error_at_0.01_s_m": float(np.max(np.abs(base))),
        "schedules": schedules,
    }
    best = min(o["ratio"] for o in schedules)
    report["verdict"] = {
        "step_doubling_fmu_steps_per_kept_step": 1.5,
        "best_schedule_ratio": best,
        "local_doubling_with_best_schedule_ratio_to_fixed": 1.5 * best,
        "local_ratio_to_fixed": [o["ratio_to_fixed"] for o in ec],
        "global_ratio_to_fixed": [o["ratio_to_fixed"] for o in gl],
        "global_ratio_to_fixed_at_tol": [o["ratio_to_fixed_at_tol"] for o in gl],
        "global_within_tol": all(o["error_m"] <= o["tol"] for o in gl),
    }

    # contrast: the linear pair of the tests, where error control wins
    import scipy.linalg

    with tempfile.TemporaryDirectory() as tmp:
        pair = LinearPair(a1=20.0, k1=1.0, a2=0.5, k2=-2.0)
        z0, t_end, out = (1.0, 0.0), 10.0, 0.1
        path = write_pair_system(Path(tmp) / "ec.ssp",
                                 build_linear_lag_fmu(Path(tmp) / "LinearLag.fmu"), pair,
                                 x0=z0)
        with load_system(path) as system:
            r = run_cosim(system, MasterConfig(step=out, t_end=t_end, error_control=1e-5,
                                               max_halvings=12))
    exact = np.array([scipy.linalg.expm(pair.continuous_matrix * t) @ z0 for t in r.times])
    achieved = float(np.max(np.abs(r.values() - exact)))
    h, n = pair.coarsest_step_within(z0, exact, out, achieved)
    report["linear_pair"] = {"error": achieved, "error_control_fmu_steps": r.n_fmu_steps,
                             "fixed_step_s": h, "fixed_fmu_steps": 2 * n,
                             "ratio_to_fixed": r.n_fmu_steps / (2 * n)}
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()
