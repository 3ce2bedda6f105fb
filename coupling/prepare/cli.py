"""``heleshaw prepare CASE [--out DIR]``: make the initial packing of a case (paper IV.B)."""

from __future__ import annotations

import argparse
from pathlib import Path

from coupling import resources
from coupling.errors import UserError
from coupling.io.folders import check_creatable
from coupling.prepare.driver import prepare_packing
from coupling.prepare.params import load_case


def case_file(case: str) -> Path:
    """CASE is a case file, a case folder or the name of a shipped case (cases/<name>/case.toml
    of the checkout or of the installed package, ``coupling.resources``)."""
    p = Path(case)
    if p.is_file():                 # any file: one that is not TOML is refused by the reader
        return p
    if p.is_dir() and (p / "case.toml").is_file():
        return p / "case.toml"
    try:
        return resources.shipped_case(case)
    except resources.ResourceMissing as exc:
        raise UserError(f"case {case!r} not found: no {p} file, no {p / 'case.toml'}, {exc}") from None


def run(args: argparse.Namespace) -> int:
    path = case_file(args.case)
    cell, packing = load_case(path)
    out = Path(args.out) if args.out else path.parent / "packing"
    # an impossible --out (under a file, in /proc, read-only) is refused before the rain; the
    # packing is written beside it first (a temporary sibling renamed into place)
    check_creatable(out, "--out")
    if out.is_dir():
        check_creatable(out.parent, "--out")
    result = prepare_packing(cell, packing, out, nprocs=args.np, engine=args.engine, force=args.force)
    s = result.summary
    print(f"{result.folder}: {s['n_grains']} grains, packing_fraction_2d {s['packing_fraction_2d']:.4f}, "
          f"d {s['d_min_m']:.4g}-{s['d_max_m']:.4g} m, filled along {s['filling_direction']}"
          f"{' (reused)' if result.reused else ''}")
    return 0


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "prepare", help="make the initial packing of a case (rain, cut the crown, shrink)",
        description="Rain frictionless polydisperse discs under gravity in a vertical box, cut the "
                    "annulus r_in < r < r_out out of the bottom of the pile and shrink the radii to "
                    "the target 2D fraction (paper IV.B). Reads [cell] and [packing] of the case file. "
                    "Reuses the packing folder when the parameters have not changed.")
    p.add_argument("case", metavar="CASE", help="case name (cases/NAME/case.toml), case folder or case file")
    p.add_argument("--out", metavar="DIR", help="packing folder (default: the case folder's packing/)")
    p.add_argument("--np", type=int, default=1, metavar="N",
                   help="MPI ranks for the DEM rain (N > 1 runs mpirun -np N liggghts)")
    p.add_argument("--engine", choices=("auto", "library", "executable"), default="auto",
                   help="run LIGGGHTS in process (library) or as a child process (executable); "
                        "auto: library when serial")
    p.add_argument("--force", action="store_true", help="rebuild even if an up-to-date packing exists")
    p.set_defaults(func=run)
