"""``heleshaw run CASE [--out DIR] [--set TABLE.KEY=VALUE ...]``: the coupled injection.

Serial, or under ``mpirun -np N heleshaw run CASE``. Prepares (or reuses) the packing,
runs the injection and writes the run folder (default ``cases/<name>/runs/<time>``):
summary.json, timeseries.csv, config.toml (the resolved case), status.json,
snapshots/, vtk/ (ParaView: open vtk/grains.pvd and vtk/fields.pvd), figures/.

Nothing is created before the case is validated, the packing is there and matches it, and
the time step resolves its smallest grains; an --out that exists and is not empty, or that
cannot be created, is refused before the packing is prepared. Two runs never share a
folder: the default one is the first free of ``<time>``, ``<time>-2``, ...; an --out is taken
by creating its status.json exclusively.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import math
import os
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
    p.add_argument("--branch", metavar="RUN_DIR",
                   help="a new run (--out NEW_DIR) from RUN_DIR's last checkpoint, with the --set changes")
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
    from coupling.engine import engine_class
    from coupling.prepare.driver import find_prepared, load_prepared, prepare_packing

    folder = case.packing_folder()
    result, error = None, None
    if comm.Get_rank() == 0:
        try:                    # a failed rain is a NumericalError: every rank raises it (exit 3)
            if case.injection.packing_dir is not None:
                if not folder.is_dir():
                    raise UserError(f"packing not found: {folder} ([injection] packing_dir)")
                result = load_prepared(folder)
            elif comm.Get_size() > 1:
                result = find_prepared(case.cell, case.packing, folder)
                if result is None:
                    raise UserError(f"no up-to-date packing in {folder}: run 'heleshaw prepare {case.folder}' "
                                    f"(without mpirun) before 'mpirun ... heleshaw run'")
            else:
                # the rain runs in this process only where the case's engine may share it
                in_process = engine_class(case.engine.name).RAIN_IN_PROCESS
                result = prepare_packing(case.cell, case.packing, folder,
                                         engine="library" if in_process else "executable",
                                         log=lambda m: print(f"[prepare] {m}", file=sys.stderr))
        except (UserError, NumericalError) as exc:
            error = (type(exc), str(exc))
    error = comm.bcast(error, root=0)
    if error:
        raise error[0](error[1])
    return comm.bcast(result, root=0)


def _on_root(comm, fn):
    """``fn()`` on rank 0 only (file-system checks and creations must not race between the
    ranks); its result, or its UserError, reaches every rank."""
    result, error = None, None
    if comm.Get_rank() == 0:
        try:
            result = fn()
        except UserError as exc:
            error = str(exc)
    error = comm.bcast(error, root=0)
    if error:
        raise UserError(error)
    return comm.bcast(result, root=0)


def check_packing_matches(case, packing):
    """The packing must be the one the case describes, checked before the run folder exists;
    returns the case to run.

    - ``[cell]`` r_in_m, r_out_m and gap_m must be those the packing was made for (the gap
      sets the grains' mass and the gas flow: a packing made for another gap is another layer).
    - With ``[injection] packing_dir`` the packing is used as it is, so every ``[packing]``
      key the case gives (file or --set) must agree with the packing's; the returned case
      carries the packing's own [packing] table, so that config.toml records what was used
      rather than defaults that were not.
    - The time step must resolve the contact time of the packing's smallest grain (the case
      check uses the drawn distribution; the shrink makes the grains smaller).
    """
    from coupling.config import from_table, read_toml, to_table
    from coupling.prepare.params import PackingParams
    from coupling.run.injection import _check_time_step

    s = packing.summary
    for key, want in (("r_in_m", case.cell.r_in_m), ("r_out_m", case.cell.r_out_m), ("gap_m", case.cell.gap_m)):
        if key in s and not math.isclose(float(s[key]), want, rel_tol=1e-12, abs_tol=1e-15):
            raise UserError(f"packing {packing.folder} was made for [cell] {key} = {s[key]!r} but the case "
                            f"says {want!r}")
    made = (s.get("params") or {}).get("packing")
    if case.injection.packing_dir is not None and isinstance(made, dict):
        given = set(read_toml(case.path).get("packing") or {}) | set(case.overrides.get("packing") or {})
        ours = to_table(case.packing)
        bad = [f"{k} = {ours.get(k)!r} (the packing's: {made.get(k)!r})" for k in sorted(given)
               if ours.get(k) != made.get(k)]
        if bad:
            raise UserError(f"{case.path} [packing] disagrees with the packing {packing.folder} ([injection] "
                            f"packing_dir), which is used as it was made: {'; '.join(bad)}; drop these keys "
                            f"or make them agree")
        try:
            case = dataclasses.replace(case, packing=from_table(PackingParams, made, f"{packing.folder} [packing]"))
        except UserError:
            pass                # a packing of an older format: its table cannot be read back
    _check_time_step(case, packing.r_m, case.grains.liggghts_density(case.cell.gap_m))
    return case


def check_run_dir(run_dir: Path, numbered: bool) -> Path:
    """Before any work: an --out must be empty or absent, and creatable (not under a file,
    not in /proc, not read-only). ``numbered``: the default folder, which may exist (a run
    started in the same second): claim_run_dir numbers it."""
    from coupling.io.folders import check_creatable

    if not numbered and run_dir.is_dir() and any(run_dir.iterdir()):
        raise UserError(f"run folder {run_dir} exists and is not empty; choose another --out")
    check_creatable(run_dir, "run folder" if numbered else "--out")      # a file, /proc, read-only
    return run_dir


def claim_run_dir(run_dir: Path, numbered: bool) -> Path:
    """Create the run folder and take it, so that two runs started at once never share one:
    the default folder is the first of ``run_dir``, ``run_dir-2``, ... this process creates
    (mkdir is atomic); an --out is taken by creating its status.json exclusively. Returns
    the folder, with status.json ``incomplete``."""
    from coupling.io.folders import make_folder
    from coupling.run.driver import write_status

    if numbered:
        make_folder(run_dir.parent, "run folder")
        base = run_dir
        for k in range(1, 10000):
            run_dir = base if k == 1 else base.with_name(f"{base.name}-{k}")
            try:
                run_dir.mkdir()
                break
            except FileExistsError:
                continue
            except OSError as exc:
                raise UserError(f"run folder {run_dir}: cannot create it ({exc.strerror or exc})") from None
        else:
            raise UserError(f"run folder {base}: 9999 runs already started in this second")
    else:
        make_folder(run_dir, "--out")
    status = run_dir / "status.json"
    try:
        os.close(os.open(status, os.O_WRONLY | os.O_CREAT | os.O_EXCL))
    except FileExistsError:
        raise UserError(f"run folder {run_dir} was taken by another run started at the same time; "
                        f"choose another --out") from None
    except OSError as exc:
        raise UserError(f"run folder {run_dir}: cannot write in it ({exc.strerror or exc})") from None
    if any(p.name != status.name for p in run_dir.iterdir()):     # filled since check_run_dir
        status.unlink()
        raise UserError(f"run folder {run_dir} exists and is not empty; choose another --out")
    write_status(run_dir, "incomplete", reason="running, or killed before the end",
                 started=time.strftime("%Y-%m-%dT%H:%M:%S"))
    return run_dir


def main(args: argparse.Namespace) -> int:
    from mpi4py import MPI

    from coupling.engine import engine_class
    from coupling.run.case import load_case
    from coupling.run.driver import default_run_dir, run_injection, run_with_status

    if getattr(args, "resume", None) or getattr(args, "branch", None):
        from coupling.run.resume import resume_main
        return resume_main(args)    # checks the run's engine before it touches the run
    if not args.case:
        raise UserError("give a CASE (or --resume RUN_DIR)")
    comm = MPI.COMM_WORLD
    rank = comm.Get_rank()
    case = load_case(args.case, parse_overrides(args.set))          # validates everything
    engine_class(case.engine.name).check_installed()   # a missing or stale fix plugin: one line, first
    numbered = not args.out                 # the default folder: numbered if taken
    run_dir = _on_root(comm, lambda: check_run_dir(Path(args.out) if args.out else default_run_dir(case),
                                                   numbered))
    packing = get_packing(case, comm)       # a failed rain: NumericalError, exit 3, no run folder
    case = check_packing_matches(case, packing)
    run_dir = _on_root(comm, lambda: claim_run_dir(run_dir, numbered))
    result = run_with_status(run_dir, rank, lambda: run_injection(case, packing, run_dir, comm=comm))
    if rank == 0:
        s = result.summary
        fmt = lambda v, scale=1e3, unit="mm": "-" if v is None else f"{scale * v:.1f} {unit}"
        print(f"heleshaw run: {case.name}: regime {s.get('regime')}, r_i = {fmt(s.get('r_i_m'))}, "
              f"r_c = {fmt(s.get('r_c_m'))}, A_i = {fmt(s.get('A_i_m2'), 1e4, 'cm^2')}, "
              f"removed {s.get('n_grains_removed')} grains, wall {s.get('wall_time_s')} s")
        print(f"heleshaw run: results in {run_dir} (figures: {run_dir / 'figures'}, "
              f"ParaView: {run_dir / 'vtk'})")
    return 0
