"""Sub-commands ``montecarlo``, ``sweep`` and ``report`` of the console script.

Like the rest of the CLI these functions parse, call the library and print: they compute
nothing themselves. The back-end options they share (also with ``cosim-ensemble``) are in
:mod:`building_sway.cli.common`: ``--workers K`` (a local Dask cluster of K worker
processes), ``--scheduler ADDRESS`` (an existing Dask scheduler; ``--connect-timeout S``),
``--threads N`` (in-process, the default), ``--results DIR`` (store every finished chunk
there), ``--resume DIR`` (continue such a run), ``--recompute-corrupt``,
``--progress {auto,bar,log,off}``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from ..errors import CommandError, ParameterError
from .common import (add_backend_options, add_params, backend_from_args, params_from_args,
                     parse_int, parse_real, run_on_backend)

__all__ = ["add_commands"]


def _mc_inputs(args):
    """``(n_samples, seed, settings)`` of the parsed Monte Carlo options."""
    return (parse_int("samples", args.samples, lo=2), parse_int("seed", args.seed, lo=0),
            _settings(args))


def _settings(args):
    from ..montecarlo.engine import DEFAULT_DT, MonteCarloSettings

    dt = DEFAULT_DT if args.dt is None else parse_real("dt", args.dt, "s", lo=0.0)
    dt_output = (None if args.dt_output is None
                 else parse_real("dt_output", args.dt_output, "s", lo=0.0))
    return MonteCarloSettings.with_output_step(dt=dt, dt_output=dt_output,
                                               t_end=parse_real("t_end", args.t_end, "s",
                                                                lo=0.0))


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


# --- commands ---------------------------------------------------------------------------------
def _cmd_montecarlo(args) -> int:
    from ..ensemble.runs import montecarlo_ensemble
    from ..results import statistics_columns, write_csv

    params = params_from_args(args)
    n_samples, seed, settings = _mc_inputs(args)
    per = (None if args.blocks_per_chunk is None
           else parse_int("blocks-per-chunk", args.blocks_per_chunk, lo=1))
    out = run_on_backend(args, lambda backend, results, resume: montecarlo_ensemble(
        params, n_samples=n_samples, seed=seed, settings=settings, backend=backend,
        results=results, resume=resume, recompute_corrupt=args.recompute_corrupt,
        blocks_per_chunk=per, progress=args.progress))
    st = out.statistics
    if not st.success:
        raise CommandError(st.message)
    write_csv(args.output, statistics_columns(st.times, st.labels, st.means, st.variances,
                                              st.se_means, st.se_variances))
    if args.plot:
        from analysis.plots import plot_moments

        plot_moments([(f"Monte Carlo, {n_samples} samples", st.times, st.labels, st.means,
                       st.variances, st.se_variances)], args.plot)
    i = st.index("q1")
    run = out.run
    where = f"; chunks in {out.results_dir}" if out.results_dir else ""
    print(f"wrote {args.output}: {len(st.times)} rows, {n_samples} samples (seed {seed}); "
          f"peak Var[q1] = {st.variances[:, i].max():.4g} m^2; {run.backend}: "
          f"{len(run.computed)} of {run.n_chunks} chunks computed, {len(run.reused)} reused, "
          f"{run.wall_s:.1f} s{where}")
    return 0


def _cmd_sweep(args) -> int:
    import numpy as np

    from ..results import write_csv
    from ..ensemble.sweep import parse_axis, run_sweep

    base = params_from_args(args)
    if not args.param:
        raise ParameterError("sweep needs at least one --param NAME=START:STOP:COUNT")
    axes = [parse_axis(text) for text in args.param]
    clearance = parse_real("clearance", args.clearance, "m", lo=0.0)
    n_samples, seed, settings = _mc_inputs(args)
    per = (None if args.points_per_chunk is None
           else parse_int("points-per-chunk", args.points_per_chunk, lo=1))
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
    from analysis.design_report import compute, write

    params = params_from_args(args)
    clearance = parse_real("clearance", args.clearance, "m", lo=0.0)
    n_samples, seed, settings = _mc_inputs(args)
    with backend_from_args(args) as backend:
        rep = compute(params, clearance=clearance, n_samples=n_samples, seed=seed,
                      settings=settings, backend=backend, progress=args.progress)
    path = write(rep, Path(args.out))
    p, se = rep.mc.p_exceed(clearance)
    print(f"wrote {path}: P(|v_mid| > {clearance:g} m) = {p:.3f} +- {se:.3f} (Monte Carlo, "
          f"{n_samples} samples); equivalent linearization + Rice: "
          f"{rep.el.p_exceed(clearance):.3f}")
    return 0


def add_commands(subparsers) -> None:
    """Register ``montecarlo``, ``sweep`` and ``report`` on ``subparsers`` (from
    ``add_subparsers``, whose ``parser_class`` is :class:`~building_sway.cli.common.Parser`)."""

    p = subparsers.add_parser("montecarlo", help="Monte Carlo ensemble statistics (CSV) on "
                              "threads, a local Dask cluster or a Dask scheduler; resumable")
    add_params(p, zeta_f=True)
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
    add_params(p, zeta_f=True)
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
    add_params(p, zeta_f=True)
    p.add_argument("--clearance", required=True, metavar="C",
                   help="clearance C [m] of the rope at mid-length")
    _add_mc_options(p, 2000)
    p.add_argument("--out", default="design_report", metavar="DIR",
                   help="output folder (default design_report)")
    add_backend_options(p, store=False)
    p.set_defaults(func=_cmd_report, resume=None, results=None, recompute_corrupt=False)
