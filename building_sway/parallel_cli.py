"""Sub-commands ``montecarlo``, ``sweep`` and ``report`` of the console script, and the
back-end options they share (also for ``cosim-ensemble``).

``building_sway.cli`` calls :func:`add_commands`; like the rest of the CLI these functions
parse, call the library and print: they compute nothing themselves. Numbers given on the
command line are converted here, so that a bad value raises
:class:`~building_sway.errors.ParameterError` (a one-line error, exit 2) naming the option.

Back-end options (:func:`add_backend_options`): ``--workers K`` (a local Dask cluster of K
worker processes), ``--scheduler ADDRESS`` (an existing Dask scheduler; ``--connect-timeout
S``), ``--threads N`` (in-process, the default), ``--results DIR`` (store every finished
chunk there), ``--resume DIR`` (continue such a run), ``--recompute-corrupt``,
``--progress {auto,bar,log,off}``.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from .errors import ParameterError

__all__ = ["add_commands", "add_backend_options", "backend_from_args", "results_from_args"]


# --- number options ---------------------------------------------------------------------------
def _int(name: str, text, lo: int) -> int:
    from .params import range_error

    try:
        value = int(str(text).strip())
    except ValueError:
        raise range_error(name, text, "-", f"an integer in [{lo}, inf)", "not an integer"
                          ) from None
    if value < lo:
        raise range_error(name, value, "-", f"an integer in [{lo}, inf)")
    return value


def _float(name: str, text, unit: str, *, positive: bool = True) -> float:
    from .params import range_error

    try:
        value = float(str(text).strip())
    except ValueError:
        raise range_error(name, text, unit, "(0, inf)", "not a number") from None
    if not math.isfinite(value) or (positive and value <= 0):
        raise range_error(name, value, unit, "(0, inf)")
    return value


# --- shared options ---------------------------------------------------------------------------
def add_backend_options(p: argparse.ArgumentParser, *, store: bool = True) -> None:
    """Add the back-end options (and, with ``store``, the result-directory options)."""
    g = p.add_argument_group("execution back-end (results do not depend on it)")
    x = g.add_mutually_exclusive_group()
    x.add_argument("--workers", metavar="K", help="start a local Dask cluster of K worker "
                   "processes (one thread each)")
    x.add_argument("--scheduler", metavar="ADDRESS", help="use an existing Dask scheduler, "
                   "e.g. tcp://10.0.0.5:8786 (workers need building_sway of the same version)")
    g.add_argument("--threads", metavar="N", help="in-process threads (default: all cores)")
    g.add_argument("--connect-timeout", metavar="S", default="5",
                   help="seconds to reach --scheduler (default 5)")
    g.add_argument("--progress", choices=["auto", "bar", "log", "off"], default="auto",
                   help="chunks done/total with ETA: a bar on a terminal, else log lines "
                        "(default auto)")
    if store:
        s = p.add_argument_group("resumable results")
        y = s.add_mutually_exclusive_group()
        y.add_argument("--results", metavar="DIR", help="write every finished chunk to DIR "
                       "(atomically, with a manifest) so that an interrupted run can resume")
        y.add_argument("--resume", metavar="DIR", help="continue the run stored in DIR: "
                       "only missing chunks are computed (same parameters required)")
        s.add_argument("--recompute-corrupt", action="store_true",
                       help="with --resume: recompute chunk files that fail their checksum "
                            "instead of refusing the directory")


def backend_from_args(args):
    """The :class:`~building_sway.parallel.Backend` of the parsed options."""
    from .parallel import make_backend

    workers = None if args.workers is None else _int("workers", args.workers, 1)
    threads = None if args.threads is None else _int("threads", args.threads, 1)
    timeout = _float("connect-timeout", args.connect_timeout, "s")
    return make_backend(workers=workers, scheduler=args.scheduler, threads=threads,
                        connect_timeout=timeout)


def results_from_args(args) -> tuple[Path | None, bool]:
    """``(results directory or None, resume)`` of the parsed options."""
    if getattr(args, "resume", None):
        return Path(args.resume), True
    if getattr(args, "results", None):
        return Path(args.results), False
    if getattr(args, "recompute_corrupt", False):
        raise ParameterError("--recompute-corrupt needs --resume DIR")
    return None, False


def _settings(args):
    from .montecarlo import DEFAULT_DT, MonteCarloSettings

    dt = DEFAULT_DT if args.dt is None else _float("dt", args.dt, "s")
    dt_output = None if args.dt_output is None else _float("dt_output", args.dt_output, "s")
    return MonteCarloSettings.with_output_step(dt=dt, dt_output=dt_output,
                                               t_end=_float("t_end", args.t_end, "s"))


def _add_mc_options(p, samples: int) -> None:
    g = p.add_argument_group("Monte Carlo")
    g.add_argument("--samples", metavar="N", default=str(samples),
                   help=f"sample paths (default {samples})")
    g.add_argument("--seed", metavar="K", default="0",
                   help="root seed, an integer >= 0 (default 0)")
    g.add_argument("--dt", metavar="S", help="RK4 step [s] (default 1/28 s)")
    g.add_argument("--t-end", metavar="S", default="60", help="end time [s] (default 60)")
    g.add_argument("--dt-output", metavar="S", help="output step [s], a multiple of --dt "
                   "(default: every step)")


def run_on_backend(args, run):
    """``run(backend, results, resume)`` on the back-end and with the result directory of
    the parsed options; on Ctrl-C, say how to continue (the finished chunks are stored);
    print what the result store found (``.messages`` of the returned run)."""
    results, resume = results_from_args(args)
    try:
        with backend_from_args(args) as backend:  # a local Dask cluster is shut down after
            out = run(backend, results, resume)
    except KeyboardInterrupt:
        if results is not None:
            print(f"building-sway: note: the finished chunks are stored in {results}; "
                  f"continue with --resume {results}", file=sys.stderr)
        raise
    for m in out.messages:
        print(f"building-sway: note: {m}", file=sys.stderr)
    return out


# --- commands ---------------------------------------------------------------------------------
def _cmd_montecarlo(args) -> int:
    from .cli import CommandError, _params
    from .parallel import montecarlo_ensemble
    from .results import statistics_columns, write_csv

    params = _params(args)
    n_samples = _int("samples", args.samples, 1)
    seed = _int("seed", args.seed, 0)
    settings = _settings(args)
    per = None if args.blocks_per_chunk is None else _int("blocks-per-chunk",
                                                         args.blocks_per_chunk, 1)
    out = run_on_backend(args, lambda backend, results, resume: montecarlo_ensemble(
        params, n_samples=n_samples, seed=seed, settings=settings, backend=backend,
        results=results, resume=resume, recompute_corrupt=args.recompute_corrupt,
        blocks_per_chunk=per, progress=args.progress))
    st = out.statistics
    if not st.success:
        raise CommandError(st.message)
    write_csv(args.output, statistics_columns(st.times, st.labels, st.mean, st.variance,
                                              st.se_mean, st.se_variance))
    if args.plot:
        from analysis.plots import plot_moments

        plot_moments([(f"Monte Carlo, {n_samples} samples", st.times, st.labels, st.mean,
                       st.variance, st.se_variance)], args.plot)
    i = st.index("q1")
    run = out.run
    where = f"; chunks in {out.results_dir}" if out.results_dir else ""
    print(f"wrote {args.output}: {len(st.times)} rows, {n_samples} samples (seed {seed}); "
          f"peak Var[q1] = {st.variance[:, i].max():.4g} m^2; {run.backend}: "
          f"{len(run.computed)} of {run.n_chunks} chunks computed, {len(run.reused)} reused, "
          f"{run.wall_s:.1f} s{where}")
    return 0


def _cmd_sweep(args) -> int:
    import numpy as np

    from .cli import _params
    from .results import write_csv
    from .sweep import parse_axis, run_sweep

    base = _params(args)
    if not args.param:
        raise ParameterError("sweep needs at least one --param NAME=START:STOP:COUNT")
    axes = [parse_axis(text) for text in args.param]
    clearance = _float("clearance", args.clearance, "m")
    n_samples = _int("samples", args.samples, 1)
    seed = _int("seed", args.seed, 0)
    settings = _settings(args)
    per = None if args.points_per_chunk is None else _int("points-per-chunk",
                                                         args.points_per_chunk, 1)
    res = run_on_backend(args, lambda backend, results, resume: run_sweep(
        base, axes, clearance=clearance, method=args.method, n_samples=n_samples, seed=seed,
        settings=settings, backend=backend, results=results, resume=resume,
        points_per_chunk=per, recompute_corrupt=args.recompute_corrupt,
        common_random_numbers=args.common_random_numbers, progress=args.progress))
    out = Path(args.out)
    table = write_csv(out / "sweep.csv", res.columns)
    from analysis.design_report import plot_sweep

    pngs = plot_sweep(res, out)
    run = res.run
    print(f"wrote {table} ({len(res.columns['point'])} points) and {len(pngs)} plots; "
          f"{run.backend}: {len(run.computed)} of {run.n_chunks} chunks computed, "
          f"{len(run.reused)} reused, {run.wall_s:.1f} s")
    for key in (k for k in res.columns if k.startswith("success_")):
        bad = np.nonzero(res.columns[key] != 1.0)[0]
        if bad.size:
            where = "; ".join(", ".join(f"{ax.name} = {res.columns[ax.name][i]:g}"
                                        for ax in res.axes) for i in bad[:5])
            more = f" and {bad.size - 5} more" if bad.size > 5 else ""
            print(f"building-sway: note: {key} = 0 at {bad.size} point(s) ({where}{more}): "
                  "the method reported a failure there; treat those rows with care",
                  file=sys.stderr)
    return 0


def _cmd_report(args) -> int:
    from .cli import _params
    from analysis.design_report import compute, write

    params = _params(args)
    clearance = _float("clearance", args.clearance, "m")
    n_samples = _int("samples", args.samples, 1)
    seed = _int("seed", args.seed, 0)
    settings = _settings(args)
    with backend_from_args(args) as backend:
        rep = compute(params, clearance=clearance, n_samples=n_samples, seed=seed,
                      settings=settings, backend=backend, progress=args.progress)
    path = write(rep, Path(args.out))
    p, se = rep.mc.p_exceed(clearance)
    print(f"wrote {path}: P(|v_mid| > {clearance:g} m) = {p:.3f} +- {se:.3f} (Monte Carlo, "
          f"{n_samples} samples); equivalent linearization + Rice: "
          f"{rep.el.p_exceed(clearance):.3f}")
    return 0


def add_commands(subparsers, parser_class=None) -> None:
    """Register ``montecarlo``, ``sweep`` and ``report`` on ``subparsers`` (from
    ``add_subparsers``). ``parser_class`` is the CLI's parser class (one-line errors); the
    sub-parsers are made by ``subparsers`` itself, which already uses it."""
    from .cli import _add_params

    p = subparsers.add_parser("montecarlo", help="Monte Carlo ensemble statistics (CSV) on "
                              "threads, a local Dask cluster or a Dask scheduler; resumable")
    _add_params(p, zeta_f=True)
    _add_mc_options(p, 1000)
    p.add_argument("--output", required=True, metavar="FILE.csv", help="time, then mean_, var_, "
                   "se_mean_, se_var_ of every state")
    p.add_argument("--plot", metavar="FILE.png", help="also plot means and variances")
    p.add_argument("--blocks-per-chunk", metavar="N", help="seed blocks (64 samples each) "
                   "per chunk of a new run (a resumed run keeps its stored plan); default "
                   "automatic: 8 to 64, about 4 chunks per worker. Results do not depend "
                   "on it")
    add_backend_options(p)
    p.set_defaults(func=_cmd_montecarlo)

    p = subparsers.add_parser("sweep", help="design sweep over parameter grids: peak response "
                              "and exceedance probability per point (CSV, heat maps)")
    _add_params(p, zeta_f=True)
    p.add_argument("--param", action="append", default=[], metavar="NAME=START:STOP:COUNT",
                   help="swept parameter (name or paper symbol), e.g. V=2:6:9 (repeatable)")
    p.add_argument("--clearance", required=True, metavar="C",
                   help="clearance C [m] of the rope at mid-length")
    p.add_argument("--method", choices=["el", "mc", "both"], default="el",
                   help="equivalent linearization (default), Monte Carlo, or both")
    _add_mc_options(p, 1000)
    p.add_argument("--points-per-chunk", metavar="N", help="points per chunk (default 4 for "
                   "el, 1 otherwise)")
    p.add_argument("--common-random-numbers", action="store_true",
                   help="Monte Carlo: the same random numbers at every point")
    p.add_argument("--out", default="sweep", metavar="DIR",
                   help="output folder: sweep.csv and plots (default sweep)")
    add_backend_options(p)
    p.set_defaults(func=_cmd_sweep)

    p = subparsers.add_parser("report", help="design report for one configuration (Markdown "
                              "+ PNG): resonance passage, envelopes, exceedance probability")
    _add_params(p, zeta_f=True)
    p.add_argument("--clearance", required=True, metavar="C",
                   help="clearance C [m] of the rope at mid-length")
    _add_mc_options(p, 2000)
    p.add_argument("--out", default="design_report", metavar="DIR",
                   help="output folder (default design_report)")
    add_backend_options(p, store=False)
    p.set_defaults(func=_cmd_report, resume=None, results=None, recompute_corrupt=False)
