"""Step control of the master: fixed steps with discard retries, and step doubling.

Both loops run on the integer tick grid of :mod:`building_sway.cosim.master` (t = t_start +
n * tick, tick = step / 2**max_halvings) with a stepper from
:class:`~building_sway.cosim.coupling.Coupler` (Jacobi or Gauss-Seidel), record at the
output points through a :class:`~building_sway.cosim.recorder.Recorder`, check every
accepted step for divergence, and raise :class:`RunStopped` (divergence, step underflow) or
:class:`~building_sway.cosim.slave.FMIStatusError` (an FMU failure) to end a run early.
"""

from __future__ import annotations

import math
import sys

import numpy as np

from .coupling import Coupler
from .diagnostics import GridWatch, grid_message
from .recorder import Recorder
from .slave import status_name
from ..errors import FMIStatusError, RunStopped, SimulationTerminated

__all__ = ["run_fixed", "run_error_control", "check_divergence", "check_terminated", "discarded",
           "squared_limit", "progress_bar"]


LEARNED_GROWTH_STEPS = 32  # accepted steps a measured error growth is used for


def squared_limit(limit: float) -> float:
    """Bound on y @ y for the quick divergence test (a full test follows when exceeded)."""
    return limit * limit if limit < 1e154 else sys.float_info.max


def progress_bar(enabled: bool | None, total: int):
    """A tqdm bar over ``total`` steps, or None (see ``MasterConfig.progress``)."""
    if enabled is False or (enabled is None and (total <= 2000 or not sys.stderr.isatty())):
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, unit="step", desc="co-simulation", file=sys.stderr, leave=False,
                delay=0.5)  # shown only on runs longer than 0.5 s


def check_divergence(coupler: Coupler, t: float, limit: float, values=None,
                     what: str = "") -> None:
    """Raise :class:`RunStopped` naming the first output that is non-finite or exceeds ``limit``
    (in ``values``, laid out as ``coupler.Y``, default ``coupler.Y`` itself; ``what``
    qualifies the value in the message)."""
    y = coupler.Y if values is None else values
    bad = ~(np.abs(y) <= limit)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise RunStopped(f"diverged at t = {t:.9g} s: {what}{coupler.y_names[i]} = "
                         f"{float(y[i])!r} exceeds output_limit = {limit:g} (or is not finite)",
                         t)


def check_terminated(coupler: Coupler) -> None:
    """Raise :class:`SimulationTerminated` when an FMU asked to end the simulation in the
    step just taken (all components have finished that step)."""
    if coupler.terminated is not None:
        slave, time = coupler.terminated
        raise SimulationTerminated(slave.name, time)


def _fail(fail, t: float, note: str = "") -> FMIStatusError:
    slave, function, status = fail
    return slave.fail(function, status, t, note)


def discarded(fail, t: float) -> str:
    """``"<component>: fmiNDiscard at t = ... s"``, the start of a retry's message."""
    return f"{fail[0].name}: {status_name(2, fail[0].version)} at t = {t:.9g} s"


def run_fixed(coupler: Coupler, recorder: Recorder, cfg, stats: dict) -> float:
    """Fixed steps (retried in 2, 4, ... sub-steps after a discard when rollback is on);
    returns the time reached. ``stats`` collects n_steps, n_rejected, n_fmu_steps, min_step."""
    t0, n_steps, every = cfg.t_start, cfg.n_steps, cfg.record_every
    levels = cfg.max_halvings if cfg.uses_rollback else 0
    big = 1 << levels
    tick = cfg.step / big
    step = coupler.jacobi_stepper() if cfg.algorithm == "jacobi" else \
        coupler.gauss_seidel_stepper()
    y = coupler.Y
    lim2 = squared_limit(cfg.output_limit)
    n_comp = len(coupler.slaves)
    rollback = cfg.uses_rollback
    bar = progress_bar(cfg.progress, n_steps)
    chunk = max(1, n_steps // 200)
    record = recorder.record
    n_fmu, min_step = 0, math.inf
    try:
        for k in range(n_steps):
            n = k * big
            t = t0 + n * tick
            t1 = t0 + (n + big) * tick
            if rollback:
                _substeps(coupler, step, cfg, n, big, tick, stats)
            else:
                fail = step(t, t1 - t)
                n_fmu += n_comp
                if fail:
                    note = ("rollback is off, so the step cannot be retried with a smaller "
                            "one" if fail[2] == 2 else "")
                    raise _fail(fail, t, note)
                if t1 - t < min_step:
                    min_step = t1 - t
            stats["n_steps"] = k + 1
            if coupler.terminated is not None:
                check_terminated(coupler)
            if not (y @ y <= lim2):
                check_divergence(coupler, t1, cfg.output_limit)
            if (k + 1) % every == 0 or k + 1 == n_steps:
                record(t1, y)
            if bar is not None and (k + 1) % chunk == 0:
                bar.update(chunk)
        return t0 + n_steps * big * tick
    finally:
        stats["n_fmu_steps"] += n_fmu
        stats["min_step"] = min(stats["min_step"], min_step)
        if bar is not None:
            bar.close()


def _substeps(coupler: Coupler, step, cfg, n: int, big: int, tick: float, stats) -> None:
    """One nominal step from tick n, retried in 2, 4, ... sub-steps after a discard."""
    t0, n_comp = cfg.t_start, len(coupler.slaves)
    t = t0 + n * tick
    saved = coupler.save(t)
    try:
        parts = 1
        while True:
            m = big // parts
            fail = None
            for j in range(parts):
                a = t0 + (n + j * m) * tick
                b = t0 + (n + (j + 1) * m) * tick
                fail = step(a, b - a)
                stats["n_fmu_steps"] += n_comp
                if fail or coupler.terminated is not None:
                    break
            if not fail:
                stats["min_step"] = min(stats["min_step"], m * tick)
                return
            if fail[2] != 2:  # error, fatal, pending: no retry
                raise _fail(fail, a)
            stats["n_rejected"] += 1
            if m == 1:
                raise _fail(fail, a, f"discarded even as {parts} sub-steps of "
                                     f"{m * tick:.3g} s (max_halvings = {cfg.max_halvings})")
            coupler.warnings.append(
                f"{discarded(fail, a)}; retrying the step "
                f"[{t:.9g}, {t + big * tick:.9g}] s as {2 * parts} sub-steps")
            coupler.restore(saved, t)
            parts *= 2
    finally:
        coupler.discard(saved)


def run_error_control(coupler: Coupler, recorder: Recorder, cfg, stats: dict) -> float:
    """Step doubling with rollback (see :mod:`building_sway.cosim.master`); returns the
    time reached."""
    t0, levels = cfg.t_start, cfg.max_halvings
    big = 1 << levels
    tick = cfg.step / big
    total = cfg.n_steps * big
    every = big * cfg.record_every
    step = coupler.jacobi_stepper() if cfg.algorithm == "jacobi" else \
        coupler.gauss_seidel_stepper()
    n_comp = len(coupler.slaves)
    tol, rtol = cfg.error_control, cfg.error_rtol
    assumed = 2.0 ** (cfg.error_order + 1)  # err(2H) / err(H) for a local error ~ H^(p+1)
    # err(2m) / err(m) measured from the same point, by m: (ratio, accepted steps then);
    # forgotten after LEARNED_GROWTH_STEPS accepted steps, so that a ratio measured in
    # another regime of the run cannot hold the step down for good
    growth: dict[int, tuple[float, int]] = {}
    y = coupler.Y
    lim2 = squared_limit(cfg.output_limit)
    bar = progress_bar(cfg.progress, cfg.n_steps)
    n, m, grow = 0, big, False
    rejected = None  # (tick, step in ticks, err) of the last rejection
    grid = GridWatch(coupler)
    history = stats["history"]
    try:
        while n < total:
            if grow and n % (2 * m) == 0 and 2 * m <= big:
                m *= 2
            grow = False
            if m < 2:
                frozen = grid.report(tick)
                why = ("; " + grid_message(frozen, tick, cfg, math.inf, "local error control")
                       if frozen else "")
                raise RunStopped(f"error control: the step cannot be halved below {tick:.3g} s "
                                 f"(max_halvings = {levels}) at t = {t0 + n * tick:.9g} s"
                                 f"{why}", t0 + n * tick)
            t = t0 + n * tick
            tm = t0 + (n + m // 2) * tick
            t1 = t0 + (n + m) * tick
            saved = coupler.save(t)
            try:
                err = math.inf
                fail = step(t, t1 - t)  # the trial step: undone, a termination in it too
                stats["n_fmu_steps"] += n_comp
                if fail is None:
                    y_big = y.copy()
                    coupler.restore(saved, t)
                    fail = step(t, tm - t)
                    stats["n_fmu_steps"] += n_comp
                    check_terminated(coupler)
                    if fail is None:
                        fail = step(tm, t1 - tm)
                        stats["n_fmu_steps"] += n_comp
                        check_terminated(coupler)
                    if fail is None:
                        with np.errstate(invalid="ignore", over="ignore"):
                            err = float(np.max(np.abs(y - y_big) / (tol + rtol * np.abs(y))))
                        if not math.isfinite(err):
                            err = math.inf
                if fail is not None and fail[2] != 2:
                    raise _fail(fail, t)
                if err <= 1.0:
                    if not (y @ y <= lim2):
                        check_divergence(coupler, t1, cfg.output_limit)
                    if rejected is not None and rejected[:2] == (n, 2 * m):
                        # 2m was just rejected from this very point: the measured growth
                        # of the error replaces the assumed one for this step size
                        g = max(2.0, rejected[2] / err) if err > 0.0 else math.inf
                        growth[m] = (g, stats["n_steps"])
                    n += m
                    stats["n_steps"] += 1
                    grid.stepped(y)
                    history.append((t, t1 - t))
                    stats["min_step"] = min(stats["min_step"], t1 - t)
                    g, since = growth.get(m, (assumed, stats["n_steps"]))
                    if stats["n_steps"] - since > LEARNED_GROWTH_STEPS:
                        g = assumed
                        del growth[m]
                    grow = err * g <= 1.0  # False for 0 * inf (nan) too
                    if n % every == 0 or n == total:
                        recorder.record(t0 + n * tick, y)
                    if bar is not None and n % big == 0:
                        bar.update(1)
                else:
                    stats["n_rejected"] += 1
                    rejected = (n, m, err)  # a discard (err = inf): 2m not retried soon
                    if fail is not None:
                        coupler.warnings.append(f"{discarded(fail, t)}; step halved")
                    coupler.restore(saved, t)
                    m //= 2
            finally:
                coupler.discard(saved)
        return t0 + total * tick
    finally:
        if bar is not None:
            bar.close()
