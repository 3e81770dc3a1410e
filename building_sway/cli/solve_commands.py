"""Sub-commands of the console script that run one solver or study: ``deterministic``,
``frequencies``, ``linearize``, ``stability``, ``params``, ``reproduce``.

Like the rest of the CLI these functions parse, call the library and print; they compute
nothing themselves.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import CommandError
from .common import add_grid, add_params, params_from_args

__all__ = ["add_commands"]


# --- commands ---------------------------------------------------------------------------

def _cmd_deterministic(args) -> int:
    from ..deterministic import solve_deterministic
    from ..results import write_csv

    params = params_from_args(args)
    res = solve_deterministic(params, t_end=args.t_end, dt_output=args.dt_output,
                              rtol=args.rtol, atol=args.atol)
    if not res.success:
        raise CommandError(res.message)
    write_csv(args.output, res.columns())
    if args.plot:
        from analysis.plots import plot_deterministic

        plot_deterministic(res, args.plot)
    q = res.value("q1")
    i = int(abs(q).argmax())
    print(f"wrote {args.output}: {len(res.times)} rows; peak |q1| = {abs(q[i]):.4g} m at "
          f"t = {res.times[i]:.4g} s")
    return 0


def _cmd_frequencies(args) -> int:
    from ..frequencies import crossing, natural_frequencies
    from ..results import write_csv
    from ..validation import output_grid

    params = params_from_args(args)
    res = natural_frequencies(params, output_grid(args.t_end, args.dt_output))
    write_csv(args.output, res.columns())
    if args.plot:
        from analysis.plots import plot_frequencies

        plot_frequencies(res, args.plot)
    c = crossing(params, t_end=args.t_end)
    cross = ("omega_1 does not reach f0 in the run" if c is None else
             f"omega_1 = f0 = {params.sway.sway_frequency_hz:g} Hz at t = {c[0]:.3f} s, "
             f"L = {c[1]:.2f} m")
    print(f"wrote {args.output}: omega_1 {res.rope_hz[0, 0]:.3f} -> {res.rope_hz[-1, 0]:.3f} Hz, "
          f"omega_M {res.car_hz[0]:.3f} -> {res.car_hz[-1]:.3f} Hz; {cross}")
    return 0


def _cmd_linearize(args) -> int:
    from ..moments.closure import linearize_moments
    from ..results import statistics_columns, write_csv

    params = params_from_args(args)
    res = linearize_moments(params, args.method, t_end=args.t_end, dt_output=args.dt_output,
                            route=args.route)
    if not res.success:
        raise CommandError(res.message)
    write_csv(args.output, statistics_columns(res.times, res.labels, res.means, res.variances))
    if args.plot:
        from analysis.plots import plot_moments

        plot_moments([(args.method, res.times, res.labels, res.means, res.variances, None)], args.plot)
    print(f"wrote {args.output}: {len(res.times)} rows; peak Var[q1] = "
          f"{res.variance('q1').max():.4g} m^2")
    return 0


def _cmd_params(args) -> int:
    params = params_from_args(args)
    text = params.to_toml()
    if args.output:
        from ..results import atomic_write_text

        atomic_write_text(args.output, text)
        print(f"wrote {args.output}")
    else:
        print(text, end="")
    return 0


def _cmd_stability(args) -> int:
    from analysis.stability import check_stability
    from ..results import write_csv

    params = params_from_args(args)
    report = check_stability(params, t_end=args.t_end, dt=args.dt, min_damping=args.min_damping,
                             systems=args.system or ("el", "det"))
    write_csv(args.output, report.columns())
    if args.plot:
        from analysis.plots import plot_poles

        plot_poles(report, args.plot)
    print(report.summary())
    print(f"wrote {args.output}")
    return 0 if report.passed else 1


def _cmd_reproduce(args) -> int:
    from analysis.report import reproduce

    report = reproduce(Path(args.out), quick=args.quick, progress=not args.no_progress)
    print(f"wrote {report}")
    return 0


# --- parser ---------------------------------------------------------------------------------
def _add_output(p) -> None:
    p.add_argument("--output", required=True, metavar="FILE.csv")
    p.add_argument("--plot", metavar="FILE.png", help="also save a plot")


def add_commands(sub) -> None:
    """Register this module's commands on ``sub`` (from ``add_subparsers``)."""
    p = sub.add_parser("deterministic", help="non-linear response to harmonic sway (CSV)")
    add_params(p)
    add_grid(p)
    p.add_argument("--rtol", type=float, default=1e-10, help="relative tolerance (default 1e-10)")
    p.add_argument("--atol", type=float, default=1e-12, help="absolute tolerance (default 1e-12)")
    _add_output(p)
    p.set_defaults(func=_cmd_deterministic)

    p = sub.add_parser("frequencies", help="natural frequencies omega_1(t), omega_M(t) (Fig. 2)")
    add_params(p)
    add_grid(p)
    _add_output(p)
    p.set_defaults(func=_cmd_frequencies)

    p = sub.add_parser("linearize", help="moment equations: means and variances under "
                       "narrow-band sway (Gaussian EL, Eqs. 4.3, 4.19, or a cumulant closure)")
    add_params(p, zeta_f=True)
    add_grid(p)
    p.add_argument("--method", choices=["gaussian", "cumulant4", "cumulant3", "cumulant2"],
                   default="gaussian", help="gaussian: the paper's equivalent linearization "
                   "(default); cumulantK: cumulant-neglect closure of order K (non-Gaussian)")
    p.add_argument("--route", choices=["auto", "closed_form", "cubature"], default="auto",
                   help="gaussian method: closed form (4.18) for N = 1, or exact Gaussian "
                   "cubature (any N)")
    _add_output(p)
    p.set_defaults(func=_cmd_linearize)

    p = sub.add_parser("stability", help="frozen-time linear stability check of the EL system "
                       "and of the linearization around the harmonic response (exit 1 on failure)")
    add_params(p, zeta_f=True)
    p.add_argument("--t-end", type=float, default=60.0, metavar="S", help="end time [s]")
    p.add_argument("--dt", type=float, default=0.25, metavar="S",
                   help="analysis interval [s] (default 0.25)")
    p.add_argument("--min-damping", type=float, default=0.01, metavar="Z",
                   help="fail where a rope or car mode's damping ratio is below Z (default 0.01)")
    p.add_argument("--system", action="append", choices=["el", "det"],
                   help="check only this system (repeatable; default both)")
    p.add_argument("--output", required=True, metavar="FILE.csv",
                   help="poles, natural frequencies and damping vs time")
    p.add_argument("--plot", metavar="FILE.png", help="also plot frequency and damping vs time")
    p.set_defaults(func=_cmd_stability)

    p = sub.add_parser("params", help="print (or write) the parameters as TOML, with units")
    add_params(p)
    p.add_argument("--output", metavar="FILE.toml")
    p.set_defaults(func=_cmd_params)

    p = sub.add_parser("reproduce", help="reproduce the paper's study: figures, CSVs, report.md")
    p.add_argument("--out", default="results", metavar="DIR", help="output folder (default results)")
    p.add_argument("--quick", action="store_true", help="reduced sizes (well under a minute)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_reproduce)
