"""``heleshaw run CASE [--out DIR] [--set TABLE.KEY=VALUE ...]``: the coupled injection.

Serial, or under ``mpirun -np N heleshaw run CASE``. Prepares (or reuses) the packing,
runs the injection and writes the run folder (default ``cases/<name>/runs/<time>``):
summary.json, timeseries.csv, config.toml (the resolved case), status.json,
snapshots/, vtk/ (ParaView: open vtk/grains.pvd and vtk/fields.pvd), figures/.

Nothing is created before the case is validated; an existing non-empty --out is refused.
"""

from __future__ import annotations

import argparse
import ast
import sys
import time
from pathlib import Path

from coupling.errors import NumericalError, UserError


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("run", help="run the coupled air injection of a case",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("case", nargs="?", help="case folder (with case.toml) or case file")
    p.add_argument("--out", help="run folder (must not exist or be empty)")
    p.add_argument("--resume", metavar="RUN_DIR",
                   help="continue RUN_DIR from its last checkpoint (a longer --set injection.duration_s allowed)")
    p.add_argument("--set", action="append", default=[], metavar="TABLE.KEY=VALUE",
                   help="override one case parameter, e.g. --set numerics.kn_N_per_m=5000 (repeatable)")
    p.set_defaults(func=main)


def parse_overrides(items: list[str]) -> dict[str, dict]:
    out: dict[str, dict] = {}
    for item in items:
        if "=" not in item or "." not in item.split("=", 1)[0]:
            raise UserError(f"--set {item!r}: expected TABLE.KEY=VALUE")
        key, text = item.split("=", 1)
        table, name = key.split(".", 1)
        try:
            value = ast.literal_eval(text)
        except (ValueError, SyntaxError):
            value = text                     # a bare word: a string
        if text in ("true", "false"):
            value = text == "true"
        out.setdefault(table, {})[name] = value
    return out


def get_packing(case, comm):
    """The packing of the case: the given packing_dir (must exist), else prepared or reused.

    Under mpirun the packing must already be prepared (``heleshaw prepare CASE --np N``
    runs LIGGGHTS ranks of its own): the ranks of the run cannot start another mpirun.
    """
    from coupling.prepare.driver import _complete, load_prepared, params_hash, prepare_packing

    folder = case.packing_folder()
    result, error = None, None
    if comm.Get_rank() == 0:
        try:
            if case.injection.packing_dir is not None:
                if not folder.is_dir():
                    raise UserError(f"packing not found: {folder} ([injection] packing_dir)")
                result = load_prepared(folder)
            elif comm.Get_size() > 1:
                if _complete(folder, params_hash(case.cell, case.packing)) is None:
                    raise UserError(f"no up-to-date packing in {folder}: run 'heleshaw prepare {case.folder}' "
                                    f"(without mpirun) before 'mpirun ... heleshaw run'")
                result = load_prepared(folder)
            else:
                result = prepare_packing(case.cell, case.packing, folder, engine="library",
                                         log=lambda m: print(f"[prepare] {m}", file=sys.stderr))
            result = _Packing(result.x_m, result.y_m, result.r_m, result.summary, result.folder)
        except UserError as exc:
            error = str(exc)
    error = comm.bcast(error, root=0)
    if error:
        raise UserError(error)
    return comm.bcast(result, root=0)


class _Packing:
    """What the run needs of a packing (picklable, to broadcast it to the ranks)."""

    def __init__(self, x_m, y_m, r_m, summary, folder):
        self.x_m, self.y_m, self.r_m, self.summary, self.folder = x_m, y_m, r_m, summary, folder


def check_packing_matches(case, packing) -> None:
    s = packing.summary
    for key, want in (("r_in_m", case.cell.r_in_m), ("r_out_m", case.cell.r_out_m)):
        if key in s and abs(float(s[key]) - want) > 1e-12:
            raise UserError(f"packing {packing.folder}: {key}={s[key]} but the case says {want}")


def main(args: argparse.Namespace) -> int:
    from mpi4py import MPI

    from coupling.run.case import load_case
    from coupling.run.driver import default_run_dir, run_injection, write_status

    if getattr(args, "resume", None):
        from coupling.run.resume import resume_main
        return resume_main(args)
    if not args.case:
        raise UserError("give a CASE (or --resume RUN_DIR)")
    comm = MPI.COMM_WORLD
    rank = comm.Get_rank()
    case = load_case(args.case, parse_overrides(args.set))          # validates everything
    run_dir = Path(args.out) if args.out else default_run_dir(case)
    if run_dir.exists() and (not run_dir.is_dir() or any(run_dir.iterdir())):
        raise UserError(f"run folder {run_dir} exists and is not empty; choose another --out")
    packing = get_packing(case, comm)
    check_packing_matches(case, packing)
    if rank == 0:
        run_dir.mkdir(parents=True, exist_ok=True)
        write_status(run_dir, "incomplete", reason="running, or killed before the end",
                started=time.strftime("%Y-%m-%dT%H:%M:%S"))
    comm.Barrier()
    try:
        result = run_injection(case, packing, run_dir, comm=comm)
    except NumericalError as exc:
        if rank == 0:
            write_status(run_dir, "failed", reason=str(exc))
        print(f"heleshaw run: numerical failure: {exc}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        if rank == 0:
            resumable = (run_dir / "checkpoint.npz").is_file()
            write_status(run_dir, "interrupted",
                         reason=("checkpoint written: heleshaw run --resume to continue" if resumable
                                 else "interrupted before the first checkpoint"))
        raise
    except UserError as exc:
        if rank == 0:
            write_status(run_dir, "failed", reason=str(exc))
        raise
    if rank == 0:
        write_status(run_dir, "complete", finished=time.strftime("%Y-%m-%dT%H:%M:%S"))
        s = result.summary
        fmt = lambda v, scale=1e3, unit="mm": "-" if v is None else f"{scale * v:.1f} {unit}"
        print(f"heleshaw run: {case.name}: regime {s.get('regime')}, r_i = {fmt(s.get('r_i_m'))}, "
              f"r_c = {fmt(s.get('r_c_m'))}, A_i = {fmt(s.get('A_i_m2'), 1e4, 'cm^2')}, "
              f"removed {s.get('n_grains_removed')} grains, wall {s.get('wall_time_s')} s")
        print(f"heleshaw run: results in {run_dir} (figures: {run_dir / 'figures'}, "
              f"ParaView: {run_dir / 'vtk'})")
    return 0
