"""``heleshaw run``'s entry to the coupled run: the run folder's status and the default folder.

The run itself is ``coupling.run.injection.InjectionRun`` (one method per step of a coupling
interval); its gas side is coupling/run/gas.py, what it writes coupling/run/observe.py.

The run folder is created only after the case has been validated and the packing is
there; its ``status.json`` says ``incomplete`` until the run ends (``complete``, ``failed``
with the reason, or ``interrupted``); a killed run stays ``incomplete``, and every file in
the folder is readable (all written atomically or line by line).
"""

from __future__ import annotations

import os
import socket
import time
from pathlib import Path

from coupling.io import write_json_atomic
from coupling.run.case import Case
from coupling.run.injection import InjectionRun, RunResult, Timers, interval_steps

__all__ = ["run_injection", "run_with_status", "write_status", "default_run_dir", "InjectionRun", "RunResult", "Timers",
           "interval_steps"]


def write_status(run_dir: Path, status: str, **extra) -> None:
    """status.json: the status, what ``extra`` says, and the process id and host name of the
    process writing it (rank 0), so that an ``incomplete`` run can be told apart as live
    (that process still runs on that host) or dead (killed: resume it)."""
    write_json_atomic(run_dir / "status.json", {"status": status, **extra, "pid": os.getpid(),
                                                "host": socket.gethostname()})


def run_with_status(run_dir: Path, rank: int, body):
    """``body()`` (the run), with status.json saying how it ended: ``failed`` with the reason
    (a numerical failure or bad input met while running: re-raised, coupling.cli prints the
    one line), ``interrupted`` (with or without a checkpoint to resume from), ``complete``.
    Shared by ``heleshaw run`` and ``heleshaw run --resume``; returns what ``body`` returns."""
    from coupling.errors import NumericalError, UserError
    try:
        result = body()
    except (NumericalError, UserError) as exc:
        if rank == 0:
            write_status(run_dir, "failed", reason=str(exc))
        raise
    except KeyboardInterrupt:
        if rank == 0:
            resumable = (Path(run_dir) / "checkpoint.npz").is_file()
            write_status(run_dir, "interrupted",
                         reason=("checkpoint written: heleshaw run --resume to continue" if resumable
                                 else "interrupted before the first checkpoint"))
        raise
    if rank == 0:
        write_status(run_dir, "complete", finished=time.strftime("%Y-%m-%dT%H:%M:%S"))
    return result


def default_run_dir(case: Case) -> Path:
    """``cases/<name>/runs/<date>-<time>``: a name, not a claim. Two runs started in the
    same second get the same one; ``heleshaw run`` takes the first of it, -2, -3, ... that
    it can create itself (coupling.run.cli.claim_run_dir), so they never share a folder."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return case.folder / "runs" / stamp


def run_injection(case: Case, packing, run_dir: Path, *, comm=None) -> RunResult:
    """Run the coupled injection for ``case`` from ``packing`` (a PreparedPacking-like object
    with x_m, y_m, r_m and summary) into ``run_dir`` (created by the caller, empty), with
    every output; ``InjectionRun`` builds other variants (no gas, no output, n steps)."""
    return InjectionRun(case, packing, run_dir, comm=comm).run()
