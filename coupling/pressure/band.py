"""The band of grid rows on which one rank assembles its rows of the pressure equation.

Why. In a solve shared by the ranks (coupling/pressure/distributed.py) each rank owns one
contiguous block of unknowns [lo, hi); the unknowns are the active cells in row-major order,
so the block is a band of grid rows. The residual and the Jacobian rows of the block need the
coefficients (porosity, permeability, solid velocity) only on its cells and on the cells next
to them: the band's rows and one grid row on each side. Forming them on the whole grid on
every rank (as until the tenth session) repeated on each rank a third of the whole solve's
work (measured at full scale on 2 ranks: 20 of 87 ms per interval).

A ``Band`` holds the index arrays that restrict the assembly to such a slab of rows: the face
masks of the slab, its interior faces in the whole grid's face order, the cut faces of the
block's cells, and for each CSR entry of the block's rows where to find it in the band's
entries. The band of all the unknowns is the whole grid, with the whole grid's arrays: the
serial solve assembles on it and gets the same numbers to the bit as before bands existed.

Pure index arithmetic on numpy arrays (no MPI).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from coupling.geometry import BoundaryGeometry, CutFaces

__all__ = ["Band", "BandCut", "make_band"]


@dataclass(frozen=True)
class BandCut:
    """The Dirichlet cut faces (inlet or rim circle) of a band's own cells: ``name`` ("inlet"
    or "rim"), ``faces`` (a ``CutFaces`` whose ``cell`` and ``other`` are flat indices in the
    band's slab and ``unknown`` the index among the band's own unknowns), ``p_b`` the boundary
    pressure [Pa]."""

    name: str
    faces: CutFaces
    p_b: float


@dataclass(frozen=True)
class Band:
    """Own unknowns [lo, hi) and the slab of grid rows [j0, j1) that their rows need.

    ``cells``: flat slab index of each own unknown's cell; ``xmask`` (j1-j0, n-1) and ``ymask``
    (j1-j0-1, n): 1.0 on the slab's faces between two active cells; ``xflat``, ``yflat``: flat
    indices, in the slab's face arrays, of the interior faces in the whole grid's face order
    (x faces first); ``gather``: for each CSR entry of the own rows, its position in the band's
    entries (own diagonal, then the slab's faces as (a, b) entries, then as (b, a) entries);
    ``cuts``: the own cells' Dirichlet cut faces; ``whole``: the band is the whole grid.
    """

    lo: int
    hi: int
    j0: int
    j1: int
    cells: NDArray[np.int64]
    xmask: NDArray[np.float64]
    ymask: NDArray[np.float64]
    xflat: NDArray[np.int64]
    yflat: NDArray[np.int64]
    gather: NDArray[np.int64]
    cuts: tuple[BandCut, ...]
    whole: bool

    @property
    def n_own(self) -> int:
        return self.hi - self.lo

    @property
    def rows(self) -> slice:
        """The own unknowns as a slice of all the unknowns."""
        return slice(self.lo, self.hi)

    def slab(self, field: NDArray[np.float64]) -> NDArray[np.float64]:
        """The band's rows of a whole-grid field (n, n) (a view)."""
        return field[self.j0:self.j1]


def make_band(geo: BoundaryGeometry, n: int, lo: int, hi: int, xflat: NDArray[np.int64],
              yflat: NDArray[np.int64], gather: NDArray[np.int64],
              cuts: list[tuple[str, CutFaces, float]]) -> Band:
    """The band of the unknowns [lo, hi) of ``geo`` on an n x n grid.

    ``xflat``, ``yflat``: flat indices of the interior x faces in the (n, n-1) face array and
    of the y faces in the (n-1, n) one (the whole grid's face order); ``gather``: for each CSR
    entry of the rows [lo, hi), its position in the whole matrix's entries (diagonal m, then
    the faces as (a, b), then as (b, a)); ``cuts``: (name, faces, boundary pressure) of each
    Dirichlet circle.
    """
    m = geo.n_unknowns
    if not 0 <= lo < hi <= m:
        raise ValueError(f"make_band: need 0 <= lo < hi <= {m}, got [{lo}, {hi})")
    whole = (lo, hi) == (0, m)
    cell_of = geo.cell_of_unknown
    if whole:
        j0, j1 = 0, n
    else:
        j0 = max(int(cell_of[lo]) // n - 1, 0)
        j1 = min(int(cell_of[hi - 1]) // n + 2, n)
    act = geo.active
    xm = act[j0:j1, :-1] & act[j0:j1, 1:]
    ym = act[j0:j1 - 1, :] & act[j0 + 1:j1, :]
    # the slab's faces are contiguous ranges of the whole grid's (row-major) face lists
    ix0, ix1 = np.searchsorted(xflat, [j0 * (n - 1), j1 * (n - 1)])
    iy0, iy1 = np.searchsorted(yflat, [j0 * n, (j1 - 1) * n])
    bxflat = xflat[ix0:ix1] - j0 * (n - 1)
    byflat = yflat[iy0:iy1] - j0 * n
    assert bxflat.size == np.count_nonzero(xm) and byflat.size == np.count_nonzero(ym)
    n_x, n_faces = int(xflat.size), int(xflat.size + yflat.size)
    fw = int(bxflat.size + byflat.size)
    # whole-matrix entry -> band entry
    e = np.asarray(gather, dtype=np.int64)
    out = np.empty_like(e)
    diag = e < m
    if np.any((e[diag] < lo) | (e[diag] >= hi)):
        raise AssertionError("make_band: a diagonal entry of the rows is not one of them")
    out[diag] = e[diag] - lo
    f = e[~diag] - m
    copy, g = np.divmod(f, n_faces)
    isx = g < n_x
    local = np.where(isx, g - ix0, g - n_x - iy0 + (ix1 - ix0))
    ok = np.where(isx, (g >= ix0) & (g < ix1), (g - n_x >= iy0) & (g - n_x < iy1))
    if not np.all(ok):
        raise AssertionError("make_band: a face of the rows lies outside the band's slab")
    out[~diag] = (hi - lo) + copy * fw + local
    band_cuts = []
    for name, cf, p_b in cuts:
        sel = (cf.unknown >= lo) & (cf.unknown < hi)
        off = j0 * n
        faces = CutFaces(cell=cf.cell[sel] - off, other=cf.other[sel] - off, unknown=cf.unknown[sel] - lo,
                         theta=cf.theta[sel], axis=cf.axis[sel], sign=cf.sign[sel])
        if faces.other.size and (faces.other.min() < 0 or faces.other.max() >= (j1 - j0) * n):
            raise AssertionError("make_band: a cut face's outer cell lies outside the band's slab")
        band_cuts.append(BandCut(name, cf if whole else faces, float(p_b)))
    return Band(lo=lo, hi=hi, j0=j0, j1=j1, cells=cell_of[lo:hi] - j0 * n,
                xmask=xm.astype(float), ymask=ym.astype(float), xflat=bxflat, yflat=byflat,
                gather=out, cuts=tuple(band_cuts), whole=whole)
