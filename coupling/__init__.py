"""heleshaw: air injection into a granular layer confined in a radial Hele-Shaw cell.

Subpackages and modules (the architecture, one concern each):

- ``coupling.engine``   -- the only code that talks to LIGGGHTS (typed ctypes binding,
                           loading of the ``plate_friction`` fix).
- ``coupling.grid``     -- the uniform Cartesian grid covering the radial cell.
- ``coupling.pressure`` -- the nonlinear ideal-gas Darcy solver (paper eq. 2-3), pure arrays.
- ``coupling.exchange`` -- grains to grid (solid fraction, solid velocity) and grid to
                           grains (drag, paper eq. 4), pure arrays.
- ``coupling.measure``  -- the paper's measures (section V-VI), pure arrays.
- ``coupling.io``       -- VTK/PNG/CSV output.
- ``coupling.cli``      -- the ``heleshaw`` command.

Physics kernels never touch MPI or files; the drivers do.
"""

import os as _os

# One BLAS thread per process unless the user says otherwise: runs are parallel by MPI ranks,
# and a threaded OpenBLAS made the AMG solves ~10x slower on a loaded 2-core machine. This
# takes effect only if numpy is imported after this package.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")

__version__ = "0.1.0"
