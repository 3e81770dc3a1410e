"""Global error control: step doubling on whole trajectories, with Richardson extrapolation.

The local controller of :mod:`building_sway.cosim.stepping` resets its trial step to the
accepted state every step, so it estimates the error each step *adds*. How those errors
add up is not in any one step: near a resonance they accumulate coherently, elsewhere they
cancel. Here the step-doubled solutions are *not* reset. Three chains run side by side on
the same FMU instances, switched through their saved FMU states (rollback), with
communication steps h, 2h and 4h on the integer tick grid of the master; each keeps its
own state and its own outputs y_h, y_2h, y_4h. For a coupling of global order p (the error
of every output is C(t) h^p + O(h^(p+1)) for a fixed step h) Richardson's extrapolation

    R_h = y_h + (y_h - y_2h) / (2^p - 1)                  (error O(h^(p+1)))

cancels the leading term, and the same with 2h and 4h estimates the error of R_h:

    E_h = |R_h - R_2h| / (2^(p+1) - 1).

The recorded values are R_h (at every output point; the h and 2h chains meet there). E_h
exists where the 4h chain has a point: at every output point when 4h <= step, at every
other one on the first attempt (4h = 2 step). An attempt runs from t_start to t_end with
one h; it is accepted when max_t max_i E_h,i / (tol + rtol |R_h,i|) <= 1 over those
points and every output the master reads (connected and recorded). Otherwise all FMUs are
set back to their state at t_start and the run is repeated with h reduced by the power of
two that the measured estimate predicts (E ~ h^(p+1), aiming at 0.9 tol); a tolerance that
even the smallest step is predicted to miss stops the run at once. The first attempt uses
h = step / 2 (step / 4 when t_end - t_start is not a multiple of 2 step).

The expansion in h is checked, not assumed: wherever the chains differ by more than half
the tolerance, the largest |y_2h - y_4h| over the run must be 2^p times the largest
|y_h - y_2h| (within 2^(+-0.35)). When it is not, the steps are too large for the
asymptotic regime (h is halved and the attempt repeated) or ``error_order`` is not the
coupling's order: two attempts in a row measuring the same other order (within 0.2) stop
the run naming it; three in a row whose orders do not approach p (no convergence: an FMU
drawing random numbers per step) stop it saying so. The check compares maxima over the
whole run; on a run of only a few periods of 4h it has little to go on, and an accepted
estimate can be off by a factor of about 2 (seen on 4 steps). With ``error_rtol`` > 0 the
step a repeat predicts is less reliable (the scale changes near zero crossings of an
output), which costs attempts, not accuracy.

A discarded step halves h. So does a chain, or an extrapolated value, exceeding
``output_limit`` -- unless the system itself diverges: when the h chain (or the
extrapolation) passes the limit while the h and 2h chains still agreed within AGREE
(max |y_h - y_2h| <= AGREE max |y_h| at the last complete period), smaller steps would
only reproduce the growth, and the run stops, naming the output. Chains that disagree
more are a coupling unstable at that step (Jacobi on a strong coupling), which halving
cures. The decision is taken at the end of each period of 4h, after every chain has
stepped through it, so the order the chains are stepped in does not matter.

Cost: 1 + 1/2 + 1/4 = 1.75 FMU steps per kept step h, plus the attempts that failed, and
two FMU-state saves and two restores per 4h (the wall time per FMU step against a
fixed-step run is measured by ``bench/error_control.py``, BENCHMARKS.md). It pays where the
fixed-step error is smooth in h and its size over the run is set by how errors accumulate
(the standard system passing its resonance); the local controller pays where the needed
step varies along the run (a fast transient). Both need deterministic FMUs.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import AttemptFailed, RunStopped
from .coupling import Coupler
from .diagnostics import GridWatch, grid_message
from .recorder import Recorder
from .stepping import (_fail, check_divergence, check_terminated, discarded, progress_bar,
                       squared_limit)

__all__ = ["run_global_error_control", "ORDER_BAND", "TARGET", "AGREE"]

ORDER_BAND = 0.35  # accepted |log2(max|y_2h - y_4h| / max|y_h - y_2h|) - p|
TARGET = 0.9  # a repeated attempt aims at this fraction of the tolerance
AGREE = 0.5  # chains this close (relative) when one passes output_limit: the system diverges


def _first_step(total: int, big: int) -> int:
    """Fine step h of the first attempt, in ticks (4h divides the run, 2h the step)."""
    return big // 2 if total % (2 * big) == 0 else big // 4


def run_global_error_control(coupler: Coupler, recorder: Recorder, cfg, stats: dict) -> float:
    """Attempts of three chains h, 2h, 4h (module docstring) until the estimated global
    error of the extrapolated result is within tolerance; returns t_end. ``stats`` gets
    n_steps (kept steps h), n_rejected (failed attempts), n_fmu_steps (all of them),
    min_step (h), history (the kept steps), attempts and the estimate recorder's rows."""
    big = 1 << cfg.max_halvings
    tick = cfg.step / big
    total = cfg.n_steps * big
    p = cfg.error_order
    m = _first_step(total, big)
    start = coupler.save(cfg.t_start)
    t0_row = coupler.Y.copy()
    attempts = stats.setdefault("attempts", [])
    mismatches: list = []  # (measured order, h) of the attempts in a row failing the check
    try:
        while True:
            recorder.clear()
            recorder.record(cfg.t_start, t0_row)
            estimates = stats["estimates"]
            estimates.clear()
            stats["min_step"] = m * tick
            try:
                worst, (spread, ratio) = _attempt(coupler, recorder, estimates, cfg, stats,
                                                  start, m)
            except AttemptFailed as why:
                record = {"step_s": m * tick, "why": str(why.args[0])}
                attempts.append(record)
                mismatches.clear()
                jump, action = 1, "h halved"
            else:
                record = {"step_s": m * tick, "max_error_over_tolerance": worst,
                          "order_ratio": ratio}
                attempts.append(record)
                frozen = stats.get("grid") or []
                if frozen and (worst > 1.0 or spread > 0.5):
                    raise RunStopped(grid_message(frozen, m * tick, cfg, worst),
                                     recorder.last_time)
                if spread > 0.5 and not (ratio > 0 and abs(math.log2(ratio) - p) <= ORDER_BAND):
                    p_hat = math.log2(ratio) if ratio > 0 else -math.inf
                    record["why"] = (f"max|y_2h - y_4h| / max|y_h - y_2h| = {ratio:.4g}, not "
                                     f"2^{p} (order {p_hat:.2f}): not yet asymptotic")
                    mismatches.append((p_hat, m * tick))
                    _check_order(mismatches, p, ratio, recorder.last_time)
                    jump = 1
                elif worst > 1.0:
                    mismatches.clear()
                    record["why"] = f"estimated error {worst:.3g} times the tolerance"
                    jump = max(1, math.ceil(math.log2((worst / TARGET) ** (1.0 / (p + 1)))))
                    if m >> jump < 1:
                        finest = worst / m ** (p + 1)  # predicted at h = one tick
                        if finest > 1.0:
                            raise RunStopped(
                                f"global error control: tol = {cfg.error_control:g} needs a "
                                f"step of about "
                                f"{m * tick * (TARGET / worst) ** (1 / (p + 1)):.3g} s, below "
                                f"the smallest step {tick:.3g} s (max_halvings = "
                                f"{cfg.max_halvings}); at h = {m * tick:.6g} s the "
                                f"{record['why']}", recorder.last_time)
                        jump = m.bit_length() - 1  # the smallest step may just do
                else:
                    return cfg.t_start + total * tick
                action = f"repeated with h / {2 ** jump}"
            if m == 1:
                raise RunStopped(f"global error control: the step cannot be halved below "
                           f"{tick:.3g} s (max_halvings = {cfg.max_halvings}); "
                           f"{record['why']}", recorder.last_time)
            coupler.warnings.append(f"global error control, h = {m * tick:.6g} s: "
                                    f"{record['why']}; {action}")
            stats["n_rejected"] += 1
            m >>= jump
            coupler.restore(start, cfg.t_start)
    finally:
        coupler.discard(start)


def _check_order(mismatches: list, p: int, ratio: float, t_last: float) -> None:
    """Raise :class:`RunStopped` when the attempts in a row failing the order check show that
    halving h will not help: the same other order twice (within 0.2), or three whose
    distances from p do not shrink."""
    p_hat = mismatches[-1][0]
    same = len(mismatches) >= 2 and abs(p_hat - mismatches[-2][0]) < 0.2
    dist = [abs(o - p) for o, _ in mismatches[-3:]]
    stuck = len(dist) == 3 and not dist[0] > dist[1] > dist[2]
    if not (same or stuck):
        return
    orders = ", ".join(f"{o:.2f} (h = {h:.6g} s)" for o, h in mismatches)
    if same and 0.5 <= p_hat < 8.5 and round(p_hat) != p:
        hint = f"set error_order = {round(p_hat)}"
    elif same and 0.5 <= p_hat < 8.5:
        hint = f"the error is not ~ h^{p} but ~ h^{p_hat:.2f}: Richardson's extrapolation " \
               "does not apply; use the local error control or fixed steps"
    else:
        hint = ("the results do not converge as the communication step shrinks (an FMU "
                "drawing random numbers per step, or one whose outputs do not depend "
                "smoothly on the step?)")
    raise RunStopped(f"global error control: the error does not behave as h^{p} (error_order = "
               f"{p}): max|y_2h - y_4h| / max|y_h - y_2h| = {ratio:.4g}; measured orders "
               f"{orders}; {hint} (or the tolerance is at the round-off level of the "
               "outputs)", t_last)


def _diverges(stop: RunStopped, agree: float) -> RunStopped:
    """The run's end for a system that diverges whatever the step (see the docstring)."""
    return RunStopped(f"{stop.args[0]}; the h and 2h chains agreed within {100 * agree:.2g} % "
                "before: the system itself grows, a smaller step would not help", stop.args[1])


def _check_limit(coupler: Coupler, values: np.ndarray, t: float, limit: float,
                 agree: float) -> None:
    """The divergence test of the chains' outputs, for an extrapolated value to record:
    the system diverges when the chains agree, otherwise h is halved."""
    if not (values @ values <= squared_limit(limit)):
        try:
            check_divergence(coupler, t, limit, values, what="the extrapolation of ")
        except RunStopped as stop:
            if agree <= AGREE:
                raise _diverges(stop, agree) from None
            raise AttemptFailed(f"{stop.args[0]} (the h and 2h chains differ by "
                          f"{100 * agree:.3g} %)") from None


def _kept(stats: dict, t0: float, tick: float, m: int, n: int) -> None:
    """The kept steps h = m ticks of an attempt up to tick ``n``: n_steps and history."""
    starts = t0 + np.arange(0, n, m) * tick
    stats["n_steps"] = starts.size
    stats["history"] = np.column_stack([starts, np.full(starts.size, m * tick)])


def _attempt(coupler: Coupler, recorder: Recorder, estimates: Recorder, cfg, stats, start,
             m: int):
    """One run t_start -> t_end with the chains h = m ticks, 2h, 4h; returns the largest
    error over tolerance and (largest |y_h - y_2h| over tolerance, order ratio)."""
    t0, big = cfg.t_start, 1 << cfg.max_halvings
    tick = cfg.step / big
    total = cfg.n_steps * big
    every = big * cfg.record_every
    step = coupler.jacobi_stepper() if cfg.algorithm == "jacobi" else \
        coupler.gauss_seidel_stepper()
    y = coupler.Y
    n_comp = len(coupler.slaves)
    lim2 = squared_limit(cfg.output_limit)
    tol, rtol = cfg.error_control, cfg.error_rtol
    p = cfg.error_order
    r1, r2 = 2.0 ** p - 1.0, 2.0 ** (p + 1) - 1.0
    period = 4 * m
    states = [None, None, None]  # saved state of each chain at tick n (None: at start)
    loaded = 0  # the chain whose state the FMUs hold (all equal at the start)
    ends = np.empty((3, y.size))  # outputs of the chains at n + 4m
    mids = np.empty((2, y.size))  # chains h and 2h at n + 2m
    est_max = np.zeros(y.size)  # largest estimate since the last recorded row
    worst = max01 = max12 = 0.0
    agree = math.inf  # max |y_h - y_2h| / max |y_h| at the last complete period
    grid = GridWatch(coupler)
    bar = progress_bar(cfg.progress, total // period)
    # the non-float outputs recorded beside R_h are the h chain's (at n + 2m and n + 4m)
    typed = coupler.typed_values if coupler.typed_outputs else None
    typed_h = [None, None]

    try:
        for n in range(0, total, period):
            # the chain the FMUs hold goes first and the last one stays loaded: two saves
            # and two restores per period
            order = (loaded, *(L for L in range(3) if L != loaded))
            diverged = {}
            for i, level in enumerate(order):
                if i:
                    coupler.restore(states[level] if states[level] is not None else start,
                                    t0 + n * tick)
                size = m << level
                for j in range(4 >> level):
                    a = n + j * size
                    fail = step(t0 + a * tick, size * tick)
                    stats["n_fmu_steps"] += n_comp
                    if coupler.terminated is not None:  # results up to the last period
                        _kept(stats, t0, tick, m, n)
                        stats["attempts"].append({"step_s": m * tick,
                                                  "why": "an FMU ended the simulation"})
                        check_terminated(coupler)
                    if fail:
                        if fail[2] != 2:  # error, fatal, pending: no retry
                            raise _fail(fail, t0 + a * tick)
                        raise AttemptFailed(f"{discarded(fail, t0 + a * tick)} (step "
                                            f"{size * tick:.6g} s)")
                    if not (y @ y <= lim2):
                        try:
                            check_divergence(coupler, t0 + (a + size) * tick,
                                             cfg.output_limit)
                        except RunStopped as stop:
                            diverged[level] = stop
                            break
                    if level == 0:
                        grid.stepped(y)
                    if level < 2 and j == (1 >> level):  # at n + 2m
                        mids[level] = y
                        if level == 0 and typed is not None:
                            typed_h[0] = dict(typed)
                ends[level] = y
                if level == 0 and typed is not None:
                    typed_h[1] = dict(typed)
                if states[level] is not None:
                    coupler.discard(states[level])
                    states[level] = None
                if i < 2 and n + period < total:
                    states[level] = coupler.save(t0 + (n + period) * tick)
            loaded = order[-1]
            if diverged:
                level = min(diverged)
                if level == 0 and agree <= AGREE:
                    raise _diverges(diverged[0], agree)
                raise AttemptFailed(f"the {2 ** level}h chain: {diverged[level].args[0]}")
            y0, y1, y2 = ends
            d01, d12 = y0 - y1, y1 - y2
            r_h = y0 + d01 / r1
            with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
                scale = 1.0 / (tol + rtol * np.abs(r_h))
                est = np.abs(r_h - (y1 + d12 / r1)) / r2
                err = float(np.max(est * scale))
                max01 = max(max01, float(np.max(np.abs(d01) * scale)))
                max12 = max(max12, float(np.max(np.abs(d12) * scale)))
                agree = float(np.max(np.abs(d01)) / np.max(np.abs(y0)))
            if not math.isfinite(err):
                raise AttemptFailed("non-finite error estimate at t = "
                                    f"{t0 + (n + period) * tick:.9g} s")
            worst = max(worst, err)
            np.maximum(est_max, est, out=est_max)
            if (n + 2 * m) % every == 0:
                r_mid = mids[0] + (mids[0] - mids[1]) / r1
                _check_limit(coupler, r_mid, t0 + (n + 2 * m) * tick, cfg.output_limit, agree)
                recorder.record(t0 + (n + 2 * m) * tick, r_mid, typed_h[0])
            if (n + period) % every == 0 or n + period == total:
                _check_limit(coupler, r_h, t0 + (n + period) * tick, cfg.output_limit, agree)
                recorder.record(t0 + (n + period) * tick, r_h, typed_h[1])
                estimates.record(t0 + (n + period) * tick, est_max)
                est_max[:] = 0.0
            if bar is not None:
                bar.update(1)
        _kept(stats, t0, tick, m, total)
        ratio = max12 / max01 if max01 > 0 else 0.0
        stats["grid"] = grid.report(m * tick)
        return worst, (max01, ratio)
    finally:
        for s in states:
            if s is not None:
                coupler.discard(s)
        if bar is not None:
            bar.close()
