"""The console script ``building-sway``: parses, calls, prints; computes nothing itself.

The only package of the library that imports ``analysis/`` (inside its commands). Every
command exits 0 on success and otherwise prints one line ``building-sway: error: ...`` and
exits non-zero, never with a traceback: 2 for bad input (argparse errors,
:class:`~building_sway.errors.ParameterError`, :class:`~building_sway.errors.SystemFileError`,
a ``ValueError`` or ``KeyError`` raised on bad input), 1 for a failed run (every other
:class:`~building_sway.errors.BuildingSwayError`, an ``OSError``), 130 on Ctrl-C, 70 for an
unexpected error (set ``BUILDING_SWAY_TRACEBACK=1`` to see its traceback).

Modules: :mod:`.common` (the parser, shared options), :mod:`.solve_commands`
(``deterministic``, ``frequencies``, ``linearize``, ``stability``, ``params``,
``reproduce``), :mod:`.ensemble_commands` (``montecarlo``, ``sweep``, ``report``),
:mod:`.cosim_commands` (``build-fmus``, ``system``, ``cosim``, ``cosim-ensemble``). A new
command goes into the module of its kind, registered by that module's ``add_commands``.
"""

from __future__ import annotations

import os
import sys

from ..errors import BuildingSwayError
from . import cosim_commands, ensemble_commands, solve_commands
from .common import PROG, Parser

__all__ = ["main", "build_parser", "Parser"]

#: Modules registering commands, in the order of ``building-sway --help``.
_COMMAND_MODULES = (solve_commands, cosim_commands, ensemble_commands)
#: Exit code of an unexpected error (BSD's EX_SOFTWARE).
INTERNAL_ERROR = 70


def build_parser() -> Parser:
    """The argument parser of every command."""
    parser = Parser(prog=PROG, description="Lift ropes in swaying buildings: deterministic, "
                    "equivalent-linearization and Monte Carlo response (Weber, Iwankiewicz, "
                    "Kaczmarczyk 2019), FMUs and co-simulation.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True
    for module in _COMMAND_MODULES:
        module.add_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except BuildingSwayError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except (ValueError, KeyError) as exc:
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"{PROG}: error: {msg}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - one line, never a traceback
        if os.environ.get("BUILDING_SWAY_TRACEBACK", "").strip() not in ("", "0"):
            raise
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        print(f"{PROG}: internal error: {type(exc).__name__}: {first} (please report it; "
              "BUILDING_SWAY_TRACEBACK=1 shows the traceback)", file=sys.stderr)
        return INTERNAL_ERROR
