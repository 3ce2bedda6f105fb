"""The DEM engine layer: everything that talks to LIGGGHTS lives here.

``Liggghts`` is the typed binding of the LIGGGHTS-PUBLIC 3.8 library with the
project's ``fix plate_friction`` registered. A second engine (modern LAMMPS) will sit
beside it behind the same small surface: open/close, command/file, per-atom views,
the external-force array.
"""

from coupling.engine.liggghts import EngineNotFound, Liggghts, find_library, load_plugin

__all__ = ["Liggghts", "EngineNotFound", "find_library", "load_plugin"]
