"""Running a static LIGGGHTS input script with variables, and reading what it wrote.

Two ways, same script, same result:

- ``"library"``: in this process, through ``coupling.engine.Liggghts`` (the project's ctypes
  binding), serial;
- ``"executable"``: ``[mpirun -np N] liggghts -in SCRIPT -var NAME VALUE ...`` as a child
  process. LIGGGHTS ends its process on an input error; as a child it cannot take the
  driver down with it, and its log says why.

The script only communicates through files it writes (dumps, a ``RAIN_RESULT`` line in
its log), so both ways are read back identically.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path
from typing import Mapping

from coupling import resources
from coupling.errors import NumericalError, UserError


def script_path(name: str) -> Path:
    """The project's LIGGGHTS input script ``name`` (``coupling.resources``)."""
    return resources.input_script(name)


def _format(value: object) -> str:
    if isinstance(value, float):
        return repr(value)
    return str(value)


def run_executable(script: Path, variables: Mapping[str, object], workdir: Path,
                   nprocs: int = 1, log_name: str = "log.liggghts") -> Path:
    """Run ``liggghts -in script -var ...`` in ``workdir``; return the log path.

    A non-zero exit is a NumericalError carrying the last ERROR line of the log.
    """
    exe = shutil.which("liggghts")
    if exe is None:
        raise UserError("the 'liggghts' executable is not on PATH (apt-get install liggghts)")
    cmd = [exe, "-in", str(script), "-log", log_name, "-screen", "none"]
    for k, v in variables.items():
        cmd += ["-var", k, _format(v)]
    if nprocs > 1:
        mpirun = shutil.which("mpirun")
        if mpirun is None:
            raise UserError("--np > 1 needs 'mpirun' on PATH")
        extra = ["--allow-run-as-root"] if os.geteuid() == 0 else []
        cmd = [mpirun, *extra, "-np", str(nprocs), *cmd]
    # A process that has initialised MPI itself (e.g. after using the library binding, which
    # imports mpi4py) carries OpenMPI/PMIx variables of its singleton; a child mpirun that
    # inherits them fails to start. The child gets a clean MPI environment.
    env = {k: v for k, v in os.environ.items() if not k.startswith(("OMPI_", "PMIX_", "PMI_"))}
    proc = subprocess.run(cmd, cwd=workdir, env=env, stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True)
    log = workdir / log_name
    if proc.returncode != 0:
        text = log.read_text(errors="replace") if log.is_file() else ""
        errors = [ln for ln in (text + "\n" + proc.stdout).splitlines() if "ERROR" in ln]
        why = errors[-1].strip() if errors else f"exit status {proc.returncode}"
        raise NumericalError(f"LIGGGHTS failed running {script.name}: {why} (log: {log})")
    return log


def run_library(script: Path, variables: Mapping[str, object], workdir: Path,
                log_name: str = "log.liggghts") -> Path:
    """Run the script in this process through ``coupling.engine.Liggghts``; return the log path.

    Serial (on MPI.COMM_SELF); parallel runs go through :func:`run_executable` with ``nprocs``.
    The driver refuses to be started under mpirun (every rank would prepare on its own).
    """
    try:
        from coupling.engine import Liggghts  # the project's only ctypes layer
    except ImportError as exc:  # pragma: no cover - depends on the lead's binding landing
        raise UserError(f"the LIGGGHTS library binding is not available ({exc}); "
                        f"use --engine executable") from None
    from mpi4py import MPI
    workdir = Path(workdir).absolute()     # the chdir below must not move a relative log path
    log = workdir / log_name
    cwd = os.getcwd()
    os.chdir(workdir)  # relative file names in the script resolve in workdir, as for the executable
    try:
        with Liggghts(comm=MPI.COMM_SELF, screen=False, log_path=str(log), load_fixes=False) as lmp:
            lmp.set_variables({k: _format(v) for k, v in variables.items()})
            lmp.file(str(script))
    finally:
        os.chdir(cwd)
    return log


def result_line(log: Path, tag: str) -> dict[str, str]:
    """The last ``TAG key=value ...`` line of a log, as a dict."""
    found = None
    for ln in log.read_text(errors="replace").splitlines():
        if ln.startswith(tag + " "):
            found = ln
    if found is None:
        raise NumericalError(f"{log}: no '{tag}' line, the script did not finish")
    return dict(item.split("=", 1) for item in found.split()[1:])
