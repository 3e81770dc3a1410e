"""Sub-commands of the console script for FMUs and co-simulation.

``add_commands(subparsers)`` adds:

``build-fmus [--out DIR] [--n-modes N]``
    Build the project's FMUs (:mod:`building_sway.fmu`).

``system [--mode harmonic|narrowband] [--seed K] [--config F] [--set NAME=VALUE] [--modes N]
[--step S] [--t-end S] --out FILE.ssp``
    Build the FMUs and write the standard system (building -> car) as an SSP archive.
``cosim SYSTEM.ssp [--step S] [--t-end S] [--algorithm jacobi|gauss-seidel]
[--error-control TOL [--error-estimate local|global] [--error-order P]] [--record C.V ...]
[--record-every K] [--set C.V=VALUE] [--strict] [--interface auto|cs|me] [--integrator I
[--integrator-rtol R] [--integrator-step S]] --output FILE.csv``
    Run any SSP system of FMI 2.0 and 3.0 FMUs (co-simulation, or model exchange through
    the master's integrator); CSV columns ``time`` and ``<component>.<variable>`` for every
    recorded output of any type. An FMU asking to end the simulation ends the run there
    (exit code 0, the message names it).
``cosim-ensemble SYSTEM.ssp --samples N [--seed K] [--workers K | --scheduler ADDRESS]
[--results DIR | --resume DIR] ... --output FILE.csv``
    Statistics over seeds (the Monte Carlo statistics CSV: ``time``, ``mean_<s>``, ...).

Bad input raises ``ParameterError``/``SystemFileError``; a failed run raises
``IntegrationError`` (after writing what was computed); commands return 0.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import IntegrationError, ParameterError
from ..params import SWAY_MODES
from .common import add_backend_options, add_params, params_from_args, run_on_backend

__all__ = ["add_commands"]


def _add_run_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("system", metavar="SYSTEM.ssp", help="SSP archive, folder or .ssd file")
    p.add_argument("--step", type=float, metavar="S",
                   help="communication step [s] (default: the system file's)")
    p.add_argument("--t-end", type=float, metavar="S",
                   help="end time [s] (default: the system file's stopTime)")
    p.add_argument("--algorithm", choices=("jacobi", "gauss-seidel"), default="jacobi",
                   help="coupling algorithm (default jacobi)")
    p.add_argument("--record-every", type=int, default=1, metavar="K",
                   help="record every K communication steps (default 1)")
    p.add_argument("--set", metavar="C.V=VALUE", action="append", default=[],
                   help="override a parameter of a component, e.g. --set car.car_mass=600 "
                        "(repeatable)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def add_commands(subparsers) -> None:
    """Register ``system``, ``cosim`` and ``cosim-ensemble`` on an argparse subparsers
    object (its ``parser_class`` is used for the sub-parsers)."""
    p = subparsers.add_parser("build-fmus", help="build the CableCar and BuildingSway FMI 2.0 "
                              "co-simulation FMUs")
    p.add_argument("--out", default="fmus", metavar="DIR", help="output folder (default fmus)")
    p.add_argument("--n-modes", type=int, default=1, metavar="N",
                   help="rope modes of the CableCar FMU (structural; default 1)")
    p.set_defaults(func=_cmd_build_fmus)

    p = subparsers.add_parser("system", help="write the standard building-sway system "
                              "(BuildingSway -> CableCar FMUs) as an SSP archive")
    p.add_argument("--mode", choices=SWAY_MODES, default="harmonic",
                   help="sway of the BuildingSway FMU (default harmonic)")
    p.add_argument("--seed", type=int, default=0, metavar="K",
                   help="noise seed of the BuildingSway FMU (default 0)")
    add_params(p)
    p.add_argument("--step", type=float, default=0.01, metavar="S",
                   help="default communication step written to the file [s] (default 0.01)")
    p.add_argument("--t-end", type=float, default=60.0, metavar="S",
                   help="default stop time written to the file [s] (default 60)")
    p.add_argument("--out", required=True, metavar="FILE.ssp")
    p.set_defaults(func=_cmd_system)

    p = subparsers.add_parser("cosim", help="co-simulate an SSP system with the fmpy master")
    _add_run_options(p)
    p.add_argument("--error-control", type=float, metavar="TOL",
                   help="step doubling with this error tolerance, in the units of the outputs "
                        "(needs FMUs that can get and set their state)")
    p.add_argument("--error-estimate", choices=("local", "global"), default="local",
                   help="local: bound the error each step adds (step sizes vary along the "
                        "run); global: run the h, 2h and 4h trajectories side by side, "
                        "record their Richardson extrapolation and bound its estimated "
                        "error over the whole run (default local)")
    p.add_argument("--error-order", type=int, default=1, metavar="P",
                   help="order p of the coupling, global error ~ h^p (default 1, "
                        "zero-order hold; 2 for the standard system, whose car takes the "
                        "jerk)")
    p.add_argument("--record", metavar="C.V", action="append",
                   help="output to record, e.g. car.q1 (repeatable; default: every output "
                        "of every type)")
    p.add_argument("--strict", action="store_true",
                   help="refuse inputs that are neither connected nor given a value (by "
                        "default they keep their start values, with a warning)")
    p.add_argument("--interface", choices=("auto", "cs", "me"), default="auto",
                   help="run every FMU through co-simulation (cs) or model exchange (me, "
                        "stepped by the master's integrator); default: the SSP's "
                        "implementation, else co-simulation where the FMU has it")
    g = p.add_argument_group("integrator of model-exchange FMUs")
    g.add_argument("--integrator", default="cvode", metavar="NAME",
                   help="cvode (fmpy's CVODE, BDF), euler (fixed step, --integrator-step) "
                        "or a scipy solve_ivp method: RK45, RK23, DOP853, Radau, BDF, LSODA "
                        "(default cvode)")
    g.add_argument("--integrator-rtol", type=float, default=1e-6, metavar="R",
                   help="relative tolerance (default 1e-6)")
    g.add_argument("--integrator-atol", type=float, metavar="A",
                   help="absolute tolerance (default rtol times the states' nominal values)")
    g.add_argument("--integrator-step", type=float, metavar="S",
                   help="Euler step, or the largest step of the others [s]")
    p.add_argument("--output", required=True, metavar="FILE.csv")
    p.set_defaults(func=_cmd_cosim)

    p = subparsers.add_parser("cosim-ensemble", help="statistics of a system over many seeds "
                              "of its noise FMU (parallel processes)")
    _add_run_options(p)
    p.add_argument("--samples", type=int, required=True, metavar="N", help="number of runs")
    p.add_argument("--seed", type=int, default=0, metavar="K",
                   help="run i uses seed K + i (default 0)")
    p.add_argument("--seed-parameter", default="building.seed", metavar="C.V",
                   help="Integer parameter receiving the seed (default building.seed)")
    p.add_argument("--block-size", type=int, default=8, metavar="B",
                   help="runs per block (default 8)")
    p.add_argument("--output", required=True, metavar="FILE.csv")
    add_backend_options(p)
    p.set_defaults(func=_cmd_ensemble)


# --- helpers ---------------------------------------------------------------------------------

def _overrides(system, items) -> dict:
    out = {}
    for item in items:
        if "=" not in item:
            raise ParameterError(f"--set expects <component>.<variable>=VALUE, got {item!r}")
        name, text = (s.strip() for s in item.split("=", 1))
        out[name] = system.coerce(name, text)
    return out


def _master_config(args, system, **extra):
    from ..cosim.master import MasterConfig

    desc = system.description
    step = args.step if args.step is not None else desc.step
    t_end = args.t_end if args.t_end is not None else desc.stop_time
    if step is None:
        raise ParameterError("--step is required: the system file gives no communication step")
    if t_end is None:
        raise ParameterError("--t-end is required: the system file gives no stop time")
    return MasterConfig(step=step, t_end=t_end, t_start=desc.start_time,
                        algorithm=args.algorithm, record_every=args.record_every,
                        progress=False if args.no_progress else None, **extra)


# --- commands ----------------------------------------------------------------------------------
def _cmd_build_fmus(args) -> int:
    from ..fmu import build_fmus

    paths = build_fmus(Path(args.out), n_modes=args.n_modes)
    for name, path in paths.items():
        print(f"{name}: {path}")
    return 0



def _cmd_system(args) -> int:
    from ..cosim.standard import write_standard_system

    params = params_from_args(args)
    path = write_standard_system(args.out, params=params, mode=args.mode, seed=args.seed,
                                 step=args.step, t_end=args.t_end)
    print(f"wrote {path}: components building (BuildingSway, {args.mode} sway, seed "
          f"{args.seed}) -> car (CableCar, N = {params.rope.n_modes}), 4 connections")
    return 0


def _cmd_cosim(args) -> int:
    from ..cosim.master import Master
    from ..cosim.system import load_system

    interface = {"auto": None, "cs": "CoSimulation", "me": "ModelExchange"}[args.interface]
    with load_system(args.system, strict=args.strict, interface=interface) as system:
        cfg = _master_config(args, system, error_control=args.error_control,
                             error_estimate=args.error_estimate, error_order=args.error_order,
                             record=tuple(args.record) if args.record else None,
                             integrator=args.integrator, integrator_rtol=args.integrator_rtol,
                             integrator_atol=args.integrator_atol,
                             integrator_step=args.integrator_step)
        overrides = _overrides(system, args.set)
        with Master(system, cfg) as master:
            res = master.run(overrides)
    res.to_csv(args.output)
    for w in res.warnings:
        print(f"warning: {w}")
    if not res.success:
        raise IntegrationError(f"{res.message} (results up to t = {res.t_reached:.6g} s written "
                               f"to {args.output})")
    print(f"wrote {args.output}: {len(res.data)} rows x {len(res.labels)} outputs; "
          f"{res.message}; {res.n_fmu_steps} FMU steps in {res.elapsed:.3g} s")
    return 0


def _cmd_ensemble(args) -> int:
    from ..ensemble.runs import cosim_ensemble
    from ..results import statistics_columns, write_csv
    from ..cosim.ensemble import EnsembleConfig
    from ..cosim.system import load_system

    with load_system(args.system) as system:
        cfg = _master_config(args, system)
        overrides = _overrides(system, args.set)
    ens = EnsembleConfig(master=cfg, n_samples=args.samples, seed=args.seed,
                         seed_parameter=args.seed_parameter, block_size=args.block_size,
                         parameters=overrides or None,
                         progress=False if args.no_progress else None)
    run = run_on_backend(args, lambda backend, results, resume: cosim_ensemble(
        args.system, ens, backend=backend, results=results, resume=resume,
        recompute_corrupt=args.recompute_corrupt))
    stats = run.statistics
    write_csv(args.output, statistics_columns(stats.times, stats.labels, stats.means,
                                              stats.variances, stats.se_means,
                                              stats.se_variances))
    if not stats.success:
        raise IntegrationError(f"{stats.message} (statistics written to {args.output})")
    print(f"wrote {args.output}: {len(stats.times)} times x {len(stats.labels)} outputs; "
          f"{stats.message}")
    return 0
