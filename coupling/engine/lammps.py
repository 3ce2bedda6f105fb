"""Typed ctypes binding of the LAMMPS C library interface (the second engine, issue 13).

Debian 12's LAMMPS (packages ``lammps liblammps-dev`` 20220106, which is LAMMPS "29 Sep 2021 -
Update 2", built with Open MPI: the MPI of LIGGGHTS and mpi4py) with its GRANULAR package. It has no PLUGIN package,
but its ``Modify::fix_map`` is public: the heleshaw LAMMPS plugin
(``fix_plate_friction/build/libheleshaw_lammps_fixes.so``) inserts ``fix plate_friction``
there at run time, as the LIGGGHTS plugin does. The force law of that fix is the LIGGGHTS
fix's, from one shared header (``fix_plate_friction/plate_friction_law.h``).

Why Debian's package and not the PyPI ``lammps`` wheel: the wheel needs an MPICH-ABI
``libmpi.so.12`` and so cannot run under the Open MPI ``mpirun`` that LIGGGHTS and mpi4py use
here; Debian's links the system Open MPI, so ``mpirun -np N heleshaw run`` works the same
with either engine, and ``apt-get`` installs it like LIGGGHTS (no build from source).

The surface is ``DemEngine``'s (``coupling/engine/base.py``): the coupler cannot tell the
engines apart. LAMMPS and LIGGGHTS cannot share a process (the same C++ symbols):
``base.claim_process`` refuses the second.
"""

from __future__ import annotations

import ctypes
import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from coupling import resources
from coupling.engine.base import (DemEngine, EngineNotFound, c_double_pp, claim_process, declare,
                                  find_shared_library, mpi_comm_ctype, open_global)

__all__ = ["Lammps", "find_library", "load_library", "load_plugin"]

#: Environment variable with the full path of liblammps.so (overrides the search).
ENV_LIBRARY = "HELESHAW_LAMMPS_LIBRARY"

INSTALL_HINT = (
    "LAMMPS shared library not found. On Debian/Ubuntu: 'apt-get install lammps liblammps-dev' "
    f"(or run ./install.sh); elsewhere build LAMMPS as a shared library with the GRANULAR package "
    f"and set {ENV_LIBRARY}=/path/to/liblammps.so")

# library.h: _LMP_STYLE_CONST, _LMP_TYPE_CONST
_STYLE_ATOM = 1
_TYPE_ARRAY = 2

_lib_cache: dict[str, Any] = {}


def find_library() -> str:
    """Path of liblammps; EngineNotFound with the install hint if absent."""
    return find_shared_library(ENV_LIBRARY, ("/usr/lib/x86_64-linux-gnu/liblammps.so.0",
                                             "/usr/lib/x86_64-linux-gnu/liblammps.so",
                                             "/usr/lib/liblammps.so.0", "/usr/lib/liblammps.so"), INSTALL_HINT)


def load_library():
    """Load liblammps (RTLD_GLOBAL, so the plugin resolves against the same copy)."""
    if "lammps" in _lib_cache:
        return _lib_cache["lammps"]
    from mpi4py import MPI  # noqa: F401  (MPI initialised by mpi4py first, as for LIGGGHTS)
    path = find_library()
    claim_process("lammps")
    lib = open_global(path, INSTALL_HINT)
    comm_t = mpi_comm_ctype()
    sig = {
        "lammps_open": (ctypes.c_void_p, [ctypes.c_int, ctypes.POINTER(ctypes.c_char_p), comm_t,
                                          ctypes.c_void_p]),
        "lammps_close": (None, [ctypes.c_void_p]),
        "lammps_file": (None, [ctypes.c_void_p, ctypes.c_char_p]),
        "lammps_command": (ctypes.c_char_p, [ctypes.c_void_p, ctypes.c_char_p]),
        "lammps_free": (None, [ctypes.c_void_p]),
        "lammps_version": (ctypes.c_int, [ctypes.c_void_p]),
        "lammps_config_has_package": (ctypes.c_int, [ctypes.c_char_p]),
        "lammps_extract_global": (ctypes.c_void_p, [ctypes.c_void_p, ctypes.c_char_p]),
        "lammps_extract_atom": (ctypes.c_void_p, [ctypes.c_void_p, ctypes.c_char_p]),
        "lammps_extract_fix": (ctypes.c_void_p, [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int,
                                                 ctypes.c_int, ctypes.c_int, ctypes.c_int]),
        "lammps_fix_external_get_force": (c_double_pp, [ctypes.c_void_p, ctypes.c_char_p]),
    }
    declare(lib, sig)
    if not lib.lammps_config_has_package(b"GRANULAR"):
        raise EngineNotFound(f"the LAMMPS library {path} has no GRANULAR package (pair_style granular)")
    _lib_cache["lammps"] = lib
    return lib


def plugin_path() -> Path:
    """The LAMMPS plugin library to load; EngineNotFound, naming the build command, if it is
    missing or older than its sources."""
    try:
        return resources.plugin_library("lammps")
    except resources.ResourceMissing as exc:
        raise EngineNotFound(str(exc)) from None


def load_plugin():
    """Load the heleshaw LAMMPS plugin (built at install, or by ``make`` in a checkout)."""
    if "plugin" in _lib_cache:
        return _lib_cache["plugin"]
    load_library()
    path = plugin_path()
    lib = open_global(path, what="fix plugin ")
    sig = {
        "heleshaw_lammps_register_fixes": (ctypes.c_int, [ctypes.c_void_p]),
        "heleshaw_lammps_has_fix_style": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_char_p]),
        "heleshaw_lammps_screen_errors_only": (ctypes.c_int, [ctypes.c_void_p]),
        "heleshaw_lammps_screen_release": (None, [ctypes.c_void_p]),
        "heleshaw_lammps_plugin_version": (ctypes.c_char_p, []),
        "heleshaw_lammps_fix_peratom_cols": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_char_p]),
    }
    try:
        declare(lib, sig)
    except AttributeError as exc:
        raise EngineNotFound(f"fix plugin {path} is older than this binding ({exc}); rebuild it: "
                             f"{resources.build_command()}") from None
    _lib_cache["plugin"] = lib
    return lib


class Lammps(DemEngine):
    """One LAMMPS instance, with the project's fixes registered.

    The parameters are ``Liggghts``'s: ``comm`` (default ``MPI.COMM_WORLD``), ``screen``
    (False: output to ``log_path`` only, ERROR lines to stderr), ``log_path``, ``args``
    (further command-line arguments), ``load_fixes`` (register ``fix plate_friction``).
    """

    NAME = "lammps"
    LABEL = "LAMMPS"

    def __init__(self, comm=None, *, screen: bool = True, log_path: str | os.PathLike | None = None,
                 args: Sequence[str] = (), load_fixes: bool = True):
        from mpi4py import MPI
        self._lib = load_library()
        self.comm = MPI.COMM_WORLD if comm is None else comm
        self._plugin = load_plugin()
        argv = ["lammps"] + self._log_argv(screen, log_path, args)
        cargs = (ctypes.c_char_p * len(argv))(*[a.encode() for a in argv])
        comm_handle = mpi_comm_ctype()(MPI._handleof(self.comm))
        handle = self._lib.lammps_open(len(argv), cargs, comm_handle, None)
        if not handle:
            raise EngineNotFound("lammps_open returned no instance")
        self._h = ctypes.c_void_p(handle)
        if not screen:
            self._plugin.heleshaw_lammps_screen_errors_only(self._h)
        if load_fixes:
            self._plugin.heleshaw_lammps_register_fixes(self._h)

    def _close(self) -> None:
        self._plugin.heleshaw_lammps_screen_release(self._h)
        self._lib.lammps_close(self._h)

    @classmethod
    def check_installed(cls) -> Path:
        return plugin_path()

    @classmethod
    def input_script(cls, name: str) -> Path:
        """The LAMMPS input script ``name`` of lammps_inputs/."""
        return resources.input_script(name, "lammps")

    @property
    def version(self) -> int:
        """LAMMPS's version date as YYYYMMDD (20210929 for Debian 12's package 20220106:
        "29 Sep 2021 - Update 2")."""
        return int(self._lib.lammps_version(self._handle()))

    # --- fixes ----------------------------------------------------------------------------
    def fix_peratom(self, fix_id: str) -> np.ndarray:
        """Per-atom array of a fix, view of shape (nlocal, ncols)."""
        n = self.nlocal
        ptr = self._lib.lammps_extract_fix(self._handle(), fix_id.encode(), _STYLE_ATOM, _TYPE_ARRAY, 0, 0)
        # library.h gives no column count: the plugin reads it off the fix
        ncols = int(self._plugin.heleshaw_lammps_fix_peratom_cols(self._handle(), fix_id.encode()))
        if not ptr or n == 0:
            if not ptr and n > 0:
                raise KeyError(f"fix {fix_id!r} has no per-atom array")
            return np.zeros((0, max(ncols, 1)))
        rows = ctypes.cast(ptr, c_double_pp)
        return np.ctypeslib.as_array(rows[0], shape=(n, ncols))

    def external_forces(self, fix_id: str) -> np.ndarray:
        """Writable (nlocal, 3) view of the force array of ``fix ID group external pf/array N`` [N]."""
        n = self.nlocal
        if n == 0:
            return np.zeros((0, 3))
        rows = self._lib.lammps_fix_external_get_force(self._handle(), fix_id.encode())
        if not rows:
            raise KeyError(f"no 'fix external' with ID {fix_id!r}")
        return np.ctypeslib.as_array(rows[0], shape=(n, 3))

    @staticmethod
    def plugin_version() -> str:
        """Version string of the loaded LAMMPS plugin (install.sh prints it)."""
        return load_plugin().heleshaw_lammps_plugin_version().decode()

