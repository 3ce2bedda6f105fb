"""The ``heleshaw`` command line.

Each subcommand lives in the module that owns its work; this file only wires them up.
A module contributes a subcommand through a function ``add_parser(subparsers)`` that
registers its parser and sets ``func`` (called with the parsed namespace, returns an exit
code). Errors a user can fix are raised as ``coupling.errors.UserError`` and printed as one
line, exit code 2; numerical failures (``coupling.errors.NumericalError``: a rain that does
not settle, a solver that does not converge) as one line, exit code 3; nothing is printed
as a traceback for either.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from coupling.errors import NumericalError, UserError

# Modules that contribute subcommands, in the order they appear in --help.
# Keep this list the only place a subcommand is registered.
SUBCOMMAND_MODULES = [
    "coupling.engine.cli",      # heleshaw liggghts/lammps SCRIPT [-var NAME VALUE ...]
    "coupling.prepare.cli",     # heleshaw prepare CASE [--out DIR]
    "coupling.run.cli",         # heleshaw run CASE [--out DIR]
    "coupling.analysis_cli",    # heleshaw analyze RUN_DIR / heleshaw plot RUN_DIR
    "coupling.sweep.cli",       # heleshaw sweep CASE --overpressure-pa ... / --collect DIR
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="heleshaw",
        description="Air injection into a granular layer in a radial Hele-Shaw cell "
                    "(LIGGGHTS DEM + nonlinear Darcy gas flow).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in SUBCOMMAND_MODULES:
        importlib.import_module(name).add_parser(sub)
    return parser


def _one_line(exc: BaseException) -> str:
    """The message on one line (a message quoting a file's or a library's text may hold
    newlines; the promise is one line per error)."""
    return " ".join(str(exc).split())


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        print(f"heleshaw {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except NumericalError as exc:
        print(f"heleshaw {args.command}: error: numerical failure: {_one_line(exc)}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print(f"heleshaw {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
