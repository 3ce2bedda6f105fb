"""The DEM engine layer: everything that talks to LIGGGHTS or LAMMPS lives here.

``Liggghts`` (LIGGGHTS-PUBLIC 3.8) and ``Lammps`` (LAMMPS 29 Sep 2021, Debian 12, with GRANULAR) are
typed bindings of the engines' C libraries with the project's ``fix plate_friction``
registered, behind one surface (``base.DemEngine``): open/close, command/file, per-atom
views, a fix's scalar and per-atom array, the external-force array, and the engine's own
version of each input script (``input_script``). The rest of the project picks an engine by
the case's ``[engine] name`` through ``engine_class``/``open_engine`` and never tests the
name itself. The bindings are imported only when asked for: a process loads one engine.
"""

from __future__ import annotations

from typing import Any

from coupling.engine.base import DemEngine, EngineNotFound

#: the engines a case can name, the default first
ENGINES = ("liggghts", "lammps")


def engine_class(name: str = "liggghts") -> type[DemEngine]:
    """The binding class of engine ``name`` (``"liggghts"`` or ``"lammps"``)."""
    if name == "liggghts":
        from coupling.engine.liggghts import Liggghts
        return Liggghts
    if name == "lammps":
        from coupling.engine.lammps import Lammps
        return Lammps
    raise EngineNotFound(f"unknown engine {name!r} (expected one of {', '.join(ENGINES)})")


def open_engine(name: str = "liggghts", comm=None, **kwargs: Any) -> DemEngine:
    """A new instance of engine ``name`` (the keywords of ``Liggghts``/``Lammps``)."""
    return engine_class(name)(comm=comm, **kwargs)


def __getattr__(attr: str):
    # ``from coupling.engine import Liggghts`` (and the LIGGGHTS helpers) as before
    if attr in ("Liggghts", "find_library", "load_plugin"):
        from coupling.engine import liggghts
        return getattr(liggghts, attr)
    if attr == "Lammps":
        from coupling.engine.lammps import Lammps
        return Lammps
    raise AttributeError(f"module 'coupling.engine' has no attribute {attr!r}")


__all__ = ["DemEngine", "EngineNotFound", "ENGINES", "engine_class", "open_engine", "Liggghts", "Lammps"]
