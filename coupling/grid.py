"""The uniform Cartesian grid that covers the radial Hele-Shaw cell.

One grid serves the gas-pressure solver (``coupling.pressure``), the grain/grid exchange
(``coupling.exchange``) and the measurements (``coupling.measure``), so that fields pass
between them without interpolation.

Conventions
-----------
- The cell is centred on the origin: the inlet hole is the disc r < r_in_m, the open rim
  the circle r = r_out_m. Lengths in metres.
- The grid is square, ``n`` cells a side, cell size ``h_m``, covering
  ``[-half_width_m, half_width_m]^2`` with ``half_width_m >= r_out_m`` (one cell of margin
  at least, so that the rim never touches the grid edge).
- Fields are numpy arrays of shape ``(n, n)`` indexed ``[j, i]``: row ``j`` is y, column
  ``i`` is x (so ``imshow(field, origin="lower")`` shows the cell the right way up).
- Cell ``(j, i)`` has its centre at ``(xc[i], yc[j])``.

The masks here classify cells by their centre only; how the solver represents the two
circles more accurately (cut distances at the boundary) is the solver's business and is
documented there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class CellGrid:
    """Uniform grid over the radial cell.

    Parameters
    ----------
    r_in_m : float
        Radius of the inlet hole [m] (experiment: 3 mm).
    r_out_m : float
        Radius of the open outer rim [m] (experiment: 0.225 m).
    h_m : float
        Cell size [m]. Must resolve the inlet: ``h_m <= r_in_m`` (at least a 2x2 block of
        cells inside the hole), otherwise ValueError.
    margin_m : float
        Extra width beyond the rim that the grid must cover [m] (default 0: one cell).
        A grid that must hold whole grains whose centres are inside the rim needs the
        largest grain radius here.
    """

    r_in_m: float
    r_out_m: float
    h_m: float
    margin_m: float = 0.0
    n: int = field(init=False)
    half_width_m: float = field(init=False)

    def __post_init__(self) -> None:
        for name in ("r_in_m", "r_out_m", "h_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"CellGrid: {name} must be a positive finite number of metres, got {v!r}")
        if self.r_in_m >= self.r_out_m:
            raise ValueError(
                f"CellGrid: inlet radius r_in_m={self.r_in_m} must be smaller than rim radius r_out_m={self.r_out_m}")
        if self.h_m > self.r_in_m:
            raise ValueError(
                f"CellGrid: cell size h_m={self.h_m} cannot resolve the inlet hole of radius r_in_m={self.r_in_m}; "
                f"use h_m <= r_in_m")
        if not (isinstance(self.margin_m, (int, float)) and math.isfinite(self.margin_m) and self.margin_m >= 0):
            raise ValueError(f"CellGrid: margin_m must be >= 0 m, got {self.margin_m!r}")
        # Even number of cells so that the origin is a cell corner and the grid is symmetric;
        # at least one full cell of margin beyond the rim (plus margin_m).
        n = 2 * int(math.ceil((self.r_out_m + self.margin_m) / self.h_m + 1.0))
        object.__setattr__(self, "n", n)
        object.__setattr__(self, "half_width_m", 0.5 * n * self.h_m)

    @classmethod
    def with_cells_across(cls, r_in_m: float, r_out_m: float, cells_across: int) -> "CellGrid":
        """Grid whose rim diameter spans about ``cells_across`` cells."""
        if int(cells_across) < 4:
            raise ValueError(f"CellGrid: cells_across must be >= 4, got {cells_across!r}")
        return cls(r_in_m=r_in_m, r_out_m=r_out_m, h_m=2.0 * r_out_m / int(cells_across))

    # --- geometry -----------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        return (self.n, self.n)

    @property
    def x0_m(self) -> float:
        """x (and y) of the grid's lower-left corner [m]."""
        return -self.half_width_m

    @property
    def xc(self) -> NDArray[np.float64]:
        """Cell-centre x coordinates [m], shape (n,)."""
        # asarray: the numbers unchanged, typed float64 for every numpy's stubs
        return np.asarray(self.x0_m + (np.arange(self.n) + 0.5) * self.h_m, dtype=np.float64)

    @property
    def yc(self) -> NDArray[np.float64]:
        """Cell-centre y coordinates [m], shape (n,)."""
        return self.xc

    @property
    def edges(self) -> NDArray[np.float64]:
        """Cell edge coordinates [m], shape (n+1,), same in x and y."""
        return np.asarray(self.x0_m + np.arange(self.n + 1) * self.h_m, dtype=np.float64)   # as in xc

    @property
    def cell_area_m2(self) -> float:
        return self.h_m * self.h_m

    def centres(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(X, Y) cell-centre coordinates [m], each shape (n, n), indexed [j, i]."""
        return np.meshgrid(self.xc, self.yc, indexing="xy")

    def radius(self) -> NDArray[np.float64]:
        """Distance of each cell centre from the cell axis [m], shape (n, n), read-only.

        Computed once per grid and kept: the measures ask for it about ten times per
        snapshot, 0.26 s each on the full-scale measure raster (issue 11)."""
        cached = self.__dict__.get("_radius")
        if cached is None:
            # broadcast, not meshgrid: the same values without two (n, n) coordinate arrays
            # (6.9 s -> 0.8 s on a 4514^2 measure raster)
            cached = np.hypot(self.xc[None, :], self.yc[:, None])
            cached.flags.writeable = False
            object.__setattr__(self, "_radius", cached)
        return cached

    # --- masks by cell centre ------------------------------------------------------------
    def inlet_mask(self) -> NDArray[np.bool_]:
        """Cells whose centre lies in the inlet hole (r < r_in)."""
        return self.radius() < self.r_in_m

    def outside_mask(self) -> NDArray[np.bool_]:
        """Cells whose centre lies beyond the rim (r > r_out): outside the cell."""
        return self.radius() > self.r_out_m

    def active_mask(self) -> NDArray[np.bool_]:
        """Cells whose centre lies in the granular annulus r_in <= r <= r_out."""
        r = self.radius()
        return (r >= self.r_in_m) & (r <= self.r_out_m)

    def cell_index(self, x_m: ArrayLike, y_m: ArrayLike) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """(j, i) indices of the cells containing points (x, y); may fall outside [0, n)."""
        i = np.floor((np.asarray(x_m) - self.x0_m) / self.h_m).astype(np.int64)
        j = np.floor((np.asarray(y_m) - self.x0_m) / self.h_m).astype(np.int64)
        return j, i
