"""What the commands of the console script share: the parser class with one-line errors,
the model-parameter options, number options read from text, and the execution back-end
options (``--workers``, ``--scheduler``, ``--threads``, ``--results``, ``--resume``, ...).

Numbers given on the command line are converted with :mod:`building_sway.validation`, so
that a bad value raises :class:`~building_sway.errors.ParameterError` (a one-line error,
exit 2) naming the option.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import ParameterError
from ..validation import parse_int, parse_real

__all__ = ["PROG", "Parser", "add_params", "params_from_args", "add_grid",
           "add_backend_options", "backend_from_args", "results_from_args", "run_on_backend",
           "parse_int", "parse_real"]

PROG = "building-sway"


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors."""

    def error(self, message):  # noqa: D401 - argparse API
        self.exit(2, f"{PROG}: error: {message} (see '{self.prog} --help')\n")


# --- model parameters ---------------------------------------------------------------------
def add_params(p: argparse.ArgumentParser, *, zeta_f: bool = False) -> None:
    """``--config FILE``, ``--set NAME=VALUE`` (repeatable), ``--modes N`` [, ``--zeta-f``]."""
    g = p.add_argument_group("model parameters")
    g.add_argument("--config", metavar="FILE", help="TOML file of parameters "
                   "(tables [building], [rope], [profile], [sway]; see 'building-sway params')")
    g.add_argument("--set", metavar="NAME=VALUE", action="append", default=[],
                   help="override one parameter by field name or paper symbol, e.g. "
                        "--set travel_speed=3.0 or --set V=3.0 (repeatable)")
    g.add_argument("--modes", type=int, metavar="N", help="number of rope modes N (n_modes)")
    if zeta_f:
        g.add_argument("--zeta-f", type=float, metavar="Z",
                       help="filter damping ratio zeta_f (filter_damping_ratio)")


def params_from_args(args):
    """The :class:`~building_sway.params.Parameters` of the parsed model-parameter options."""
    from ..params import load_parameters, parse_overrides

    overrides = parse_overrides(args.set)
    if getattr(args, "modes", None) is not None:
        overrides["n_modes"] = args.modes
    if getattr(args, "zeta_f", None) is not None:
        overrides["filter_damping_ratio"] = args.zeta_f
    return load_parameters(args.config, overrides)


def add_grid(p, t_end=60.0, dt=0.05):
    """``--t-end S`` and ``--dt-output S``."""
    p.add_argument("--t-end", type=float, default=t_end, metavar="S",
                   help=f"end time [s] (default {t_end:g})")
    p.add_argument("--dt-output", type=float, default=dt, metavar="S",
                   help=f"output interval [s] (default {dt:g})")


# --- execution back-ends --------------------------------------------------------------------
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
    """The :class:`~building_sway.ensemble.backends.Backend` of the parsed options."""
    from ..ensemble.backends import make_backend

    workers = None if args.workers is None else parse_int("workers", args.workers, lo=1)
    threads = None if args.threads is None else parse_int("threads", args.threads, lo=1)
    timeout = parse_real("connect-timeout", args.connect_timeout, "s", lo=0.0)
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
            print(f"{PROG}: note: the finished chunks are stored in {results}; "
                  f"continue with --resume {results}", file=sys.stderr)
        raise
    for m in out.messages:
        print(f"{PROG}: note: {m}", file=sys.stderr)
    return out
