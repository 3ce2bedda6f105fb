"""``heleshaw liggghts SCRIPT [ARGS ...]`` and ``heleshaw lammps SCRIPT [ARGS ...]``: run
any input script of that engine with the project's fixes available, as ``liggghts -in
SCRIPT ARGS`` (or ``lmp -in SCRIPT ARGS``) would (serial, or under ``mpirun -np N``).
Arguments after the script go to the engine unchanged (``-var NAME VALUE ...``, ``-echo
screen``, ``-log FILE``, ``-screen none``, ...).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from coupling.errors import UserError
from coupling.resources import ENGINE_LABELS


def add_parser(subparsers) -> None:
    from coupling.engine import ENGINES
    for name in ENGINES:
        label = ENGINE_LABELS[name]
        p = subparsers.add_parser(
            name, help=f"run a {label} input script with fix plate_friction available",
            description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
        p.add_argument("script", help=f"{label} input script")
        p.add_argument("engine_args", nargs=argparse.REMAINDER, metavar="...",
                       help=f"passed to {label} as command-line arguments, e.g. -var seed 7")
        p.set_defaults(func=run, engine=name)


def run(args: argparse.Namespace) -> int:
    from coupling.engine import engine_class
    script = Path(args.script)
    if not script.is_file():
        raise UserError(f"input script not found: {script}")
    extra = list(args.engine_args)
    if "-in" in extra or "-i" in extra:
        raise UserError("give the script as the first argument, not with -in")
    # the engine's own -log/-screen flags win when given: they come last on its command line
    with engine_class(args.engine)(screen=True, log_path=f"log.{args.engine}", args=extra) as lmp:
        lmp.file(script)
    return 0
