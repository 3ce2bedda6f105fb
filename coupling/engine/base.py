"""What every DEM engine binding of the project has in common (``Liggghts``, ``Lammps``).

Both engines descend from LAMMPS and keep its C library interface (``library.h``) for the
calls the coupler makes: one command per call, a script file, the global counters, and
numpy *views* of the per-atom arrays of the atoms local to this rank (valid until the next
command that runs, creates or deletes atoms: fetch them anew after each ``run``). What
differs (how an instance is opened, how a fix's arrays are reached, which input scripts the
engine reads) is in each subclass; nothing outside ``coupling/engine/`` tests an engine's
name.

Neither engine can be caught when an input is wrong: both end the process (``exit(1)``,
or ``MPI_Abort`` from one rank). So callers validate what they generate before handing it
over, this layer checks what it can cheaply (files exist, variable names, one command per
call), and when the screen output is off the engine gets a screen stream that forwards its
ERROR lines (and nothing else) to stderr at once, so the user always sees its own message.
"""

from __future__ import annotations

import ctypes
import os
import re
import tempfile
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from coupling.errors import UserError

_VAR_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")

c_double_p = ctypes.POINTER(ctypes.c_double)
c_double_pp = ctypes.POINTER(c_double_p)
c_int_p = ctypes.POINTER(ctypes.c_int)
c_int64_p = ctypes.POINTER(ctypes.c_int64)

_ATOM_VECTORS = {"radius": np.float64, "rmass": np.float64, "density": np.float64,
                 "id": np.int32, "type": np.int32, "mask": np.int32}
_ATOM_3VECTORS = ("x", "v", "f", "omega", "torque")

#: the engine whose library this process has loaded (one per process, see ``claim_process``)
_LOADED: list[str] = []


class EngineNotFound(UserError):
    """An engine's library or the heleshaw plugin could not be loaded."""


def claim_process(name: str) -> None:
    """Record that this process loads engine ``name``; EngineNotFound if it already loaded
    the other one. LIGGGHTS and LAMMPS export the same C++ symbols (``LAMMPS_NS::...``):
    loaded into one process, the second library's calls would run the first one's code."""
    if _LOADED and _LOADED[0] != name:
        raise EngineNotFound(f"this process has loaded the {_LOADED[0]} engine; {name} cannot "
                             f"share a process with it (the same C++ symbols): run it in another process")
    if not _LOADED:
        _LOADED.append(name)


def mpi_comm_ctype():
    """ctypes type of an MPI_Comm handle of the MPI that mpi4py (and both engines) use."""
    from mpi4py import MPI
    return ctypes.c_void_p if MPI._sizeof(MPI.Comm) == ctypes.sizeof(ctypes.c_void_p) else ctypes.c_int


def find_shared_library(env_var: str, candidates: Sequence[str], hint: str, soname: str | None = None) -> str:
    """Path of an engine's shared library: ``$env_var`` if set (it must exist), else the first
    of ``candidates`` that exists, else what ``ctypes.util.find_library(soname)`` finds;
    EngineNotFound with the install ``hint`` otherwise."""
    env = os.environ.get(env_var)
    if env:
        if not Path(env).is_file():
            raise EngineNotFound(f"{env_var}={env} does not exist. {hint}")
        return env
    for cand in candidates:
        if Path(cand).is_file():
            return cand
    if soname:
        import ctypes.util
        name = ctypes.util.find_library(soname)
        if name:
            return name
    raise EngineNotFound(hint)


def open_global(path: str | os.PathLike, hint: str = "", what: str = ""):
    """``ctypes.CDLL(path, RTLD_GLOBAL)`` (so that a plugin loaded after it resolves against
    the same copy); EngineNotFound naming ``what`` and the path, with the ``hint``, if it fails."""
    try:
        return ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
    except OSError as exc:
        raise EngineNotFound(f"cannot load {what}{path}: {exc}" + (f". {hint}" if hint else "")) from None


def declare(lib, signatures) -> None:
    """Set restype/argtypes of each C function: {name: (restype, [argtypes])}."""
    for name, (res, args) in signatures.items():
        fn = getattr(lib, name)
        fn.restype = res
        fn.argtypes = args


class DemEngine:
    """One engine instance, with the project's fixes registered. Subclasses set ``NAME``,
    ``_lib``, ``_plugin``, ``_h``, ``comm`` and ``log_path`` in their constructor and
    implement ``_close``, ``fix_peratom``, ``external_forces``, ``input_script`` and
    ``check_installed``."""

    NAME = "engine"      # the case's [engine] name
    LABEL = "engine"     # how messages spell it
    #: the rain preparation (LIGGGHTS's prepare_rain.in) can run in this engine's process:
    #: only in LIGGGHTS's own (one engine per process); else it runs as a child process
    RAIN_IN_PROCESS = False
    _h: Any = None
    _tmp_log: str | None = None

    # --- shared construction helpers -----------------------------------------------------
    def _log_argv(self, screen: bool, log_path, args: Sequence[str]) -> list[str]:
        """argv after the program name: -screen none (screen off), -log, the extra args.
        Without a screen and a log path, the log is a temporary file (removed on close)."""
        if not screen and log_path is None:
            fd, name = tempfile.mkstemp(prefix=f"{self.NAME}-", suffix=".log")
            os.close(fd)
            self._tmp_log = log_path = name
        if log_path is not None:
            # the engine aborts without a word (its screen is off) if it cannot open the log
            log_path = Path(log_path).absolute()
            if not log_path.parent.is_dir():
                raise UserError(f"folder of the {self.LABEL} log does not exist: {log_path.parent}")
        self.log_path = None if log_path is None else str(log_path)
        argv = ["-screen", "none"] if not screen else []
        argv += ["-log", str(log_path) if log_path is not None else "none"]
        return argv + [str(a) for a in args]

    # --- lifetime ------------------------------------------------------------------------
    def close(self) -> None:
        if getattr(self, "_h", None) is not None and self._h.value:
            self._close()
            self._h = None
            if self._tmp_log and self.comm.Get_rank() == 0:
                try:
                    os.unlink(self._tmp_log)
                except OSError:
                    pass

    def _close(self) -> None:
        raise NotImplementedError

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass

    def _handle(self) -> ctypes.c_void_p:
        if self._h is None:
            raise RuntimeError(f"{self.LABEL} instance is closed")
        return self._h

    # --- input ---------------------------------------------------------------------------
    def command(self, cmd: str) -> None:
        """Run one command (one line)."""
        if "\n" in cmd.strip():
            raise ValueError("command() takes one line; use commands() for several")
        self._lib.lammps_command(self._handle(), cmd.encode())

    def commands(self, lines: str | Iterable[str]) -> None:
        """Run several commands, given as a multi-line string or a list of lines."""
        if isinstance(lines, str):
            lines = lines.splitlines()
        for line in lines:
            if line.strip() and not line.strip().startswith("#"):
                self.command(line)

    def file(self, path: str | os.PathLike) -> None:
        """Read an input script (``lammps_file``); a missing file is a UserError."""
        p = Path(path)
        if not p.is_file():
            raise UserError(f"{self.LABEL} input script not found: {p}")
        self._lib.lammps_file(self._handle(), str(p).encode())

    def set_variables(self, values: Mapping[str, Any]) -> None:
        """Define string variables (before a script whose ``index`` variables they override)."""
        for name, value in values.items():
            if not _VAR_NAME.match(name):
                raise UserError(f"invalid {self.LABEL} variable name {name!r}")
            text = str(value)
            if '"' in text or "\n" in text:
                raise UserError(f"value of {self.LABEL} variable {name} must not contain quotes or newlines")
            self.command(f'variable {name} string "{text}"' if " " in text
                         else f"variable {name} string {text}")

    @classmethod
    def check_installed(cls) -> Path:
        """The engine's fix plugin, checked without loading anything: EngineNotFound (one
        line, naming the command that builds it) if it is missing or stale."""
        raise NotImplementedError

    @classmethod
    def input_script(cls, name: str) -> Path:
        """This engine's version of the project's input script ``name`` (hele_shaw_layer.in, ...)."""
        raise NotImplementedError

    # --- global quantities ---------------------------------------------------------------
    def _global_ptr(self, name: str) -> int:
        ptr = self._lib.lammps_extract_global(self._handle(), name.encode())
        if not ptr:
            raise KeyError(f"{self.LABEL} has no global quantity {name!r}")
        return ptr

    @property
    def nlocal(self) -> int:
        """Number of atoms owned by this rank."""
        return ctypes.cast(self._global_ptr("nlocal"), c_int_p)[0]

    @property
    def natoms(self) -> int:
        """Total number of atoms (all ranks)."""
        return int(ctypes.cast(self._global_ptr("natoms"), c_int64_p)[0])

    @property
    def ntimestep(self) -> int:
        return int(ctypes.cast(self._global_ptr("ntimestep"), c_int64_p)[0])

    # --- per-atom arrays (views) ---------------------------------------------------------
    def atom_array(self, name: str) -> np.ndarray:
        """Numpy view of a per-atom array of the local atoms.

        x, v, f, omega, torque: (nlocal, 3) float64; radius, rmass, density: (nlocal,)
        float64; id, type, mask: (nlocal,) int32.
        """
        n = self.nlocal
        ptr = self._lib.lammps_extract_atom(self._handle(), name.encode())
        if name in _ATOM_3VECTORS:
            if not ptr or n == 0:
                return np.zeros((0, 3))
            rows = ctypes.cast(ptr, c_double_pp)
            return np.ctypeslib.as_array(rows[0], shape=(n, 3))
        if name in _ATOM_VECTORS:
            dtype = _ATOM_VECTORS[name]
            if not ptr or n == 0:
                return np.zeros(0, dtype=dtype)
            ctype = ctypes.c_double if dtype == np.float64 else ctypes.c_int
            return np.ctypeslib.as_array(ctypes.cast(ptr, ctypes.POINTER(ctype)), shape=(n,))
        raise KeyError(f"unsupported per-atom array {name!r}")

    x = property(lambda self: self.atom_array("x"), doc="positions (nlocal, 3) [m]")
    v = property(lambda self: self.atom_array("v"), doc="velocities (nlocal, 3) [m/s]")
    f = property(lambda self: self.atom_array("f"), doc="forces (nlocal, 3) [N]")
    radius = property(lambda self: self.atom_array("radius"), doc="radii (nlocal,) [m]")
    rmass = property(lambda self: self.atom_array("rmass"), doc="masses (nlocal,) [kg]")
    id = property(lambda self: self.atom_array("id"), doc="atom IDs (nlocal,)")
    type = property(lambda self: self.atom_array("type"), doc="atom types (nlocal,)")

    # --- fixes ----------------------------------------------------------------------------
    def fix_scalar(self, fix_id: str) -> float:
        """Global scalar of a fix (e.g. ``fix plate_friction``: the number of sliding grains)."""
        ptr = self._lib.lammps_extract_fix(self._handle(), fix_id.encode(), 0, 0, 0, 0)
        if not ptr:
            raise KeyError(f"fix {fix_id!r} has no global scalar")
        value = ctypes.cast(ptr, c_double_p)[0]
        self._lib.lammps_free(ptr)   # library.cpp mallocs the global value
        return value

    def fix_peratom(self, fix_id: str) -> np.ndarray:
        """Per-atom array of a fix, view of shape (nlocal, ncols)."""
        raise NotImplementedError

    def external_forces(self, fix_id: str) -> np.ndarray:
        """Writable (nlocal, 3) view of the force array of ``fix ID group external pf/array N`` [N]."""
        raise NotImplementedError

    def max_overlap_fraction(self) -> float | None:
        """The deepest contact overlap of this rank's contacts as a fraction of the smaller
        diameter, if the engine's contact loop kept it on the current step; None (the
        default): the caller measures it from the positions."""
        return None
