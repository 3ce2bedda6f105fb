"""``heleshaw liggghts SCRIPT [LIGGGHTS ARGS ...]``: run any LIGGGHTS input script with
the project's fixes available, as ``liggghts -in SCRIPT ARGS`` would (serial, or under
``mpirun -np N``). Arguments after the script go to LIGGGHTS unchanged (``-var NAME
VALUE ...``, ``-echo screen``, ``-log FILE``, ``-screen none``, ...).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from coupling.errors import UserError


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "liggghts", help="run a LIGGGHTS input script with fix plate_friction available",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("script", help="LIGGGHTS input script")
    p.add_argument("liggghts_args", nargs=argparse.REMAINDER, metavar="...",
                   help="passed to LIGGGHTS as command-line arguments, e.g. -var seed 7")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from coupling.engine import Liggghts
    script = Path(args.script)
    if not script.is_file():
        raise UserError(f"input script not found: {script}")
    extra = list(args.liggghts_args)
    if "-in" in extra or "-i" in extra:
        raise UserError("give the script as the first argument, not with -in")
    # LIGGGHTS's own -log/-screen flags win when given: they come last on its command line.
    with Liggghts(screen=True, log_path="log.liggghts", args=extra) as lmp:
        lmp.file(script)
    return 0
