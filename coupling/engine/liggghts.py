"""Typed ctypes binding of the LIGGGHTS-PUBLIC 3.8 C library interface.

With ``coupling/engine/lammps.py`` (and ``base.py``, what the two share) the only
modules of the project that call ctypes. It wraps the whole
``library.h`` of LIGGGHTS 3.8 (a LAMMPS-2013 style API) and the heleshaw plugin
library (``fix_plate_friction/``, found through ``coupling.resources``) that registers
the project's fixes in the stock Debian library and exposes what ``library.h`` lacks (the
force array of ``fix external``).

Usage::

    from coupling.engine import Liggghts
    with Liggghts() as lmp:                      # serial, or Liggghts(comm=MPI.COMM_WORLD)
        lmp.set_variables({"seed": 1})
        lmp.file("liggghts_inputs/some.in")
        lmp.command("run 1000")
        x = lmp.x                                # (nlocal, 3) float64 view, metres

Per-atom arrays are numpy *views* of LIGGGHTS memory for the atoms local to this
rank: valid until the next LIGGGHTS command that runs, creates or deletes atoms
(LIGGGHTS may reallocate or reorder them). Fetch them anew after each ``run``.

LIGGGHTS ends the whole process (``exit(1)``) on an input error; it cannot be
caught. So (1) callers validate what they generate before handing it over, (2) this
module checks what it can cheaply (files exist, variable names, one command per call),
and (3) when the screen output is off, LIGGGHTS gets a screen stream that forwards its ERROR
lines (and nothing else) to stderr at once, so the user always sees LIGGGHTS's own message,
also from ``Error::one``, which aborts MPI without writing the log.
"""

from __future__ import annotations

import ctypes
import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from coupling import resources
from coupling.engine.base import (DemEngine, EngineNotFound, c_double_p, c_int_p, claim_process, declare,
                                  find_shared_library, mpi_comm_ctype, open_global)

#: Environment variable with the full path of libliggghts.so (overrides the search).
ENV_LIBRARY = "HELESHAW_LIGGGHTS_LIBRARY"
#: Environment variable with the full path of the heleshaw plugin library.
ENV_PLUGIN = resources.ENV_PLUGIN

INSTALL_HINT = (
    "LIGGGHTS-PUBLIC 3.8 shared library not found. On Debian/Ubuntu: "
    "'apt-get install liggghts libliggghts-dev libopenmpi-dev' (or run ./install.sh); "
    f"elsewhere build LIGGGHTS as a shared library and set {ENV_LIBRARY}=/path/to/libliggghts.so")

__all__ = ["Liggghts", "EngineNotFound", "find_library", "load_library", "load_plugin", "plugin_path"]


# ---------------------------------------------------------------------------------------
# library loading: one place that declares every signature
# ---------------------------------------------------------------------------------------
_lib_cache: dict[str, Any] = {}


def find_library() -> str:
    """Path (or soname) of libliggghts; EngineNotFound with the install hint if absent."""
    return find_shared_library(ENV_LIBRARY, ("/usr/lib/x86_64-linux-gnu/libliggghts.so", "/usr/lib/libliggghts.so"),
                               INSTALL_HINT, soname="liggghts")


def load_library():
    """Load libliggghts (RTLD_GLOBAL, so the plugin resolves against the same copy)."""
    if "liggghts" in _lib_cache:
        return _lib_cache["liggghts"]
    # MPI must be initialised by mpi4py first (it also loads libmpi RTLD_GLOBAL, which
    # Open MPI's dynamically loaded components need).
    from mpi4py import MPI  # noqa: F401
    path = find_library()
    claim_process("liggghts")
    lib = open_global(path, INSTALL_HINT)
    comm_t = mpi_comm_ctype()
    sig = {
        "lammps_open": (None, [ctypes.c_int, ctypes.POINTER(ctypes.c_char_p), comm_t,
                               ctypes.POINTER(ctypes.c_void_p)]),
        "lammps_open_no_mpi": (None, [ctypes.c_int, ctypes.POINTER(ctypes.c_char_p),
                                      ctypes.POINTER(ctypes.c_void_p)]),
        "lammps_close": (None, [ctypes.c_void_p]),
        "lammps_file": (None, [ctypes.c_void_p, ctypes.c_char_p]),
        "lammps_command": (ctypes.c_char_p, [ctypes.c_void_p, ctypes.c_char_p]),
        "lammps_free": (None, [ctypes.c_void_p]),
        "lammps_extract_global": (ctypes.c_void_p, [ctypes.c_void_p, ctypes.c_char_p]),
        "lammps_extract_atom": (ctypes.c_void_p, [ctypes.c_void_p, ctypes.c_char_p]),
        "lammps_extract_compute": (ctypes.c_void_p, [ctypes.c_void_p, ctypes.c_char_p,
                                                     ctypes.c_int, ctypes.c_int]),
        "lammps_extract_fix": (ctypes.c_void_p, [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int,
                                                 ctypes.c_int, ctypes.c_int, ctypes.c_int]),
        "lammps_extract_variable": (ctypes.c_void_p, [ctypes.c_void_p, ctypes.c_char_p,
                                                      ctypes.c_char_p]),
        "lammps_get_natoms": (ctypes.c_int, [ctypes.c_void_p]),
        "lammps_gather_atoms": (None, [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int,
                                       ctypes.c_int, ctypes.c_void_p]),
        "lammps_scatter_atoms": (None, [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int,
                                        ctypes.c_int, ctypes.c_void_p]),
    }
    declare(lib, sig)
    _lib_cache["liggghts"] = lib
    return lib


def plugin_path() -> Path:
    """The plugin library to load (``coupling.resources.plugin_library``); EngineNotFound,
    naming the command that builds it, if it is missing or older than its sources."""
    try:
        return resources.plugin_library()
    except resources.ResourceMissing as exc:
        raise EngineNotFound(str(exc)) from None


def load_plugin(comm=None):
    """Load the heleshaw plugin (built at install, or by ``make`` in a checkout: never here).

    ``comm`` is accepted for the callers' symmetry; every rank checks the same file itself."""
    if "plugin" in _lib_cache:
        return _lib_cache["plugin"]
    load_library()
    path = plugin_path()
    lib = open_global(path, what="fix plugin ")
    sig = {
        "heleshaw_register_fixes": (ctypes.c_int, [ctypes.c_void_p]),
        "heleshaw_has_fix_style": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_char_p]),
        "heleshaw_pair_stress": (ctypes.c_int, [ctypes.c_void_p, ctypes.POINTER(ctypes.c_char_p)]),
        "heleshaw_pair_max_overlap": (ctypes.c_int, [ctypes.c_void_p, c_double_p]),
        "heleshaw_fix_external_forces": (c_double_p, [ctypes.c_void_p, ctypes.c_char_p]),
        "heleshaw_fix_peratom_array": (c_double_p, [ctypes.c_void_p, ctypes.c_char_p, c_int_p]),
        "heleshaw_screen_errors_only": (ctypes.c_int, [ctypes.c_void_p]),
        "heleshaw_screen_release": (None, [ctypes.c_void_p]),
        "heleshaw_plugin_version": (ctypes.c_char_p, []),
        "heleshaw_granular_styles_before_open": (ctypes.c_int, []),
    }
    try:
        declare(lib, sig)
    except AttributeError as exc:        # a plugin built from older sources (HELESHAW_PLUGIN_LIBRARY)
        raise EngineNotFound(f"fix plugin {path} is older than this binding ({exc}); rebuild it: "
                             f"{resources.build_command()}") from None
    _lib_cache["plugin"] = lib
    return lib


# ---------------------------------------------------------------------------------------
# the instance
# ---------------------------------------------------------------------------------------
class Liggghts(DemEngine):
    """One LIGGGHTS instance, with the project's fixes registered.

    Parameters
    ----------
    comm : mpi4py communicator, optional
        The ranks that share this instance (default ``MPI.COMM_WORLD``). Every rank of
        ``comm`` must make the same calls in the same order.
    screen : bool
        Keep LIGGGHTS's screen output (as the ``liggghts`` executable does). When False,
        output goes to ``log_path`` only, except ERROR lines, which go to stderr.
    log_path : str or Path, optional
        LIGGGHTS log file (``-log``); default: none when ``screen`` is True, a temporary
        file otherwise.
    args : sequence of str
        Further command-line arguments (e.g. ``["-echo", "screen"]``).
    load_fixes : bool
        Register ``fix plate_friction`` (default True). The plugin library is loaded either
        way: it also carries the error filter of the screen stream.
    """

    NAME = "liggghts"
    LABEL = "LIGGGHTS"
    RAIN_IN_PROCESS = True

    def __init__(self, comm=None, *, screen: bool = True, log_path: str | os.PathLike | None = None,
                 args: Sequence[str] = (), load_fixes: bool = True):
        from mpi4py import MPI
        self._lib = load_library()
        self.comm = MPI.COMM_WORLD if comm is None else comm
        # The plugin also carries the error filter of the screen stream, so it is loaded
        # even when its fixes are not wanted.
        self._plugin = load_plugin(self.comm)
        self._fixes = bool(load_fixes)
        argv = ["liggghts"] + self._log_argv(screen, log_path, args)
        cargs = (ctypes.c_char_p * len(argv))(*[a.encode() for a in argv])
        handle = ctypes.c_void_p()
        comm_t = mpi_comm_ctype()
        comm_handle = comm_t(MPI._handleof(self.comm))
        # LIGGGHTS registers its granular styles in the constructor of every instance, into
        # tables shared by the process: from the second instance on (a prepare then a run,
        # the filling then the injection) each of the ~240 entries would collide and print a
        # "Style collision detected" WARNING. The plugin puts the tables back to their state
        # before the first instance, so that each constructor registers them once.
        self._plugin.heleshaw_granular_styles_before_open()
        self._lib.lammps_open(len(argv), cargs, comm_handle, ctypes.byref(handle))
        if not handle.value:
            raise EngineNotFound("lammps_open returned no instance")
        self._h = handle
        if not screen:
            self._plugin.heleshaw_screen_errors_only(self._h)
        if self._fixes:
            self._plugin.heleshaw_register_fixes(self._h)

    def _close(self) -> None:
        self._plugin.heleshaw_screen_release(self._h)
        self._lib.lammps_close(self._h)

    @classmethod
    def check_installed(cls) -> Path:
        return plugin_path()

    @classmethod
    def input_script(cls, name: str) -> Path:
        """The LIGGGHTS input script ``name`` of liggghts_inputs/."""
        return resources.input_script(name)

    # --- fixes ----------------------------------------------------------------------------
    def fix_peratom(self, fix_id: str) -> np.ndarray:
        """Per-atom array of a fix, view of shape (nlocal, ncols)."""
        ncols = ctypes.c_int()
        ptr = self._plugin.heleshaw_fix_peratom_array(self._handle(), fix_id.encode(),
                                                      ctypes.byref(ncols))
        n = self.nlocal
        if not ptr or n == 0:
            if not ptr and n > 0:
                raise KeyError(f"fix {fix_id!r} has no per-atom array")
            return np.zeros((0, max(ncols.value, 1)))
        return np.ctypeslib.as_array(ptr, shape=(n, ncols.value))

    def pair_stress(self) -> tuple[int, str | None]:
        """Whether pair_style gran/heleshaw tallies the plate stress in its own loop in this
        run: (1, None) it does, (0, why not) LIGGGHTS's loop runs, (-1, ...) another pair
        style. Valid once a run has been set up."""
        why = ctypes.c_char_p()
        state = int(self._plugin.heleshaw_pair_stress(self._handle(), ctypes.byref(why)))
        return state, (why.value.decode() if why.value else None)

    def max_overlap_fraction(self) -> float | None:
        """The deepest contact overlap of this rank's contacts as a fraction of the smaller
        diameter, from pair_style gran/heleshaw's loop on the current step (None if it did
        not run: another pair style, LIGGGHTS's loop)."""
        out = ctypes.c_double()
        ok = self._plugin.heleshaw_pair_max_overlap(self._handle(), ctypes.byref(out))
        return float(out.value) if ok else None

    def external_forces(self, fix_id: str) -> np.ndarray:
        """Writable (nlocal, 3) view of the force array of ``fix ID group external pf/array N`` [N]."""
        ptr = self._plugin.heleshaw_fix_external_forces(self._handle(), fix_id.encode())
        n = self.nlocal
        if not ptr:
            if n == 0:
                return np.zeros((0, 3))
            raise KeyError(f"no 'fix external' with ID {fix_id!r}")
        return np.ctypeslib.as_array(ptr, shape=(n, 3)) if n else np.zeros((0, 3))

    @staticmethod
    def plugin_version() -> str:
        """Version string of the loaded plugin (install.sh prints it to check the install)."""
        return load_plugin().heleshaw_plugin_version().decode()
