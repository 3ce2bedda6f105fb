"""``heleshaw run --resume RUN_DIR [--set injection.duration_s=...]``: continue a killed,
interrupted or finished run from its last checkpoint (coupling/run/checkpoint.py).

The run's own config.toml is its case; only the duration, ``stop_when_settled`` and the
``[output]`` table may change (anything else would not be the same run). The resumed run
gives the numbers the uninterrupted run would have given, to the last digit on one rank.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from coupling.errors import UserError

#: What --set may change when resuming.
RESUMABLE = {("injection", "duration_s"), ("injection", "stop_when_settled")}


def check_resume_overrides(overrides: dict) -> None:
    for table, keys in overrides.items():
        for key in keys:
            if table != "output" and (table, key) not in RESUMABLE:
                raise UserError(f"--resume: cannot change {table}.{key} of a run under way (only "
                                f"injection.duration_s, injection.stop_when_settled and output.*)")


def resume_main(args) -> int:
    from mpi4py import MPI

    from coupling.run import checkpoint
    from coupling.run.case import load_case
    from coupling.run.cli import parse_overrides
    from coupling.run.driver import run_with_status, write_status
    from coupling.run.injection import InjectionRun

    comm = MPI.COMM_WORLD
    rank = comm.Get_rank()
    run_dir = Path(args.resume)
    if args.case or args.out:
        raise UserError("--resume RUN_DIR takes no CASE and no --out: the run continues in its own folder")
    if not (run_dir / "config.toml").is_file():
        raise UserError(f"--resume {run_dir}: no config.toml (is this a run folder?)")
    if not (run_dir / checkpoint.FILE).is_file():
        raise UserError(f"--resume {run_dir}: no checkpoint ({checkpoint.FILE}); the run wrote none "
                        f"([output] checkpoint_every_s, or it was killed before the first)")
    overrides = parse_overrides(args.set)
    check_resume_overrides(overrides)
    case = load_case(run_dir / "config.toml", overrides)
    run = InjectionRun.resume(case, run_dir, comm=comm)
    meta = run._resume["meta"]
    t_ck = float(meta["t_s"])
    if case.injection.duration_s <= t_ck:
        raise UserError(f"--resume: the checkpoint is at t = {t_ck:g} s; give a longer "
                        f"--set injection.duration_s (now {case.injection.duration_s:g} s)")
    if rank == 0:
        write_status(run_dir, "incomplete", reason=f"resumed from the checkpoint at t = {t_ck:g} s",
                     started=time.strftime("%Y-%m-%dT%H:%M:%S"))
        print(f"heleshaw run: resuming {run_dir} from t = {t_ck:g} s", file=sys.stderr)
    result = run_with_status(run_dir, rank, run.run)
    if rank == 0:
        s = result.summary
        print(f"heleshaw run: {run.case.name}: regime {s.get('regime')}, end {s.get('end_reason')}, "
              f"removed {s.get('n_grains_removed')} grains; results in {run_dir}", file=sys.stderr)
        print(json.dumps({k: s.get(k) for k in ("regime", "r_i_m", "simulated_s")}))
    return 0
