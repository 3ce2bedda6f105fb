"""Preparation of the packing as the experiment makes it (paper section IV.B).

Stack grains under gravity in a vertical box (DEM rain with LIGGGHTS, or the paper's geometric
rule), cut the crown r_in < r < r_out out of the bottom of the pile, shrink all radii to the
target 2D fraction (eq. 7), write the packing folder. See docs/preparation.md.

- ``params``    -- CellParams ([cell]), PackingParams ([packing]), load_case
- ``kernels``   -- pure array kernels: diameters, rain cloud, cut, shrink, profiles, overlaps
- ``geometric`` -- the paper's one-by-one stacking rule (pure)
- ``rain``      -- numerics of the DEM rain and its LIGGGHTS run (liggghts_inputs/prepare_rain.in)
- ``runner``    -- running a static LIGGGHTS script (library binding or executable)
- ``output``    -- the files of a packing folder
- ``driver``    -- prepare_packing(): the whole stage, with reuse and atomic writing;
  find_prepared() / load_prepared(): open an existing packing folder
- ``cli``       -- ``heleshaw prepare CASE [--out DIR]``
"""

from coupling.prepare.driver import PreparedPacking, find_prepared, load_prepared, prepare_packing
from coupling.prepare.params import CellParams, PackingParams, load_case

__all__ = ["CellParams", "PackingParams", "PreparedPacking", "find_prepared", "load_case",
           "load_prepared", "prepare_packing"]
