"""Circles on the Cartesian ``CellGrid``: exact disc/cell overlaps, the cut-face boundary,
interpolation of cell fields.

The one geometry layer of the package, shared by the pressure solver, the grain/grid
exchange and the measures (which compute the solid fraction with the same overlaps as the
physics):

1. ``disc_cell_overlaps``: the EXACT area of the intersection of each disc with each grid
   cell it touches, vectorised over many discs. The area of a disc inside the quadrant
   ``{X <= x, Y <= y}`` has a closed form ``F(x, y)``; the overlap with a cell is the mixed
   second difference of ``F`` over the cell's four corners. Because the differences telescope,
   the overlaps of a disc sum (to round-off) to its area inside the grid. Each group of discs
   is computed by the C extension coupling/_overlaps.c, which performs the numpy form's
   operations below one by one (``USE_KERNEL = False`` runs that form).
2. ``BoundaryGeometry``: how the two circles of the radial cell (inlet hole r_in, open rim
   r_out) are represented on the grid. Cells are active when their centre lies in
   r_in <= r <= r_out. A face between an active and an inactive cell is a *cut face*: the
   circle crosses the segment joining the two centres at the fraction ``theta`` of a cell size
   from the active centre; the solver puts the boundary value there (Shortley-Weller /
   Gibou et al. 2002, symmetric variant), which keeps the matrix symmetric and the solution
   second-order accurate although the circles are not grid lines.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from coupling.grid import CellGrid

try:      # the C kernel of disc_cell_overlaps (coupling/_overlaps.c; setup.py builds it)
    from coupling import _overlaps
except ImportError:  # pragma: no cover - reported by _kernel()
    _overlaps = None  # type: ignore[assignment]

__all__ = ["disc_cell_overlaps", "disc_cell_areas", "domain_area_fraction", "BoundaryGeometry", "boundary_geometry",
           "StencilOverlaps", "interpolate_cell_field"]


def _half_segment(t: NDArray[np.float64], r: NDArray[np.float64]) -> NDArray[np.float64]:
    """H(t) = int_0^t sqrt(r^2 - s^2) ds for |t| <= r: half the disc area with 0 <= X <= t.

    Written with (r - t)(r + t) and atan2 rather than r^2 - t^2 and arcsin(t/r): near t = +-r
    arcsin amplifies the rounding of t/r by 1/sqrt(eps), which cost 1e-9 of the disc area.
    """
    s = np.sqrt(np.maximum((r - t) * (r + t), 0.0))
    return 0.5 * (t * s + r * r * np.arctan2(t, s))


def _stencil_overlaps(ex: NDArray[np.float64], ey: NDArray[np.float64], r: NDArray[np.float64]) -> NDArray[np.float64]:
    """Overlap areas of discs with the cells of a (k x k) stencil.

    ``ex``, ``ey``: shape (N, k+1), stencil edge coordinates RELATIVE to the disc centres,
    the first edge at or below -r and the last at or above +r; ``r``: shape (N,).
    Returns shape (N, k, k) areas indexed [disc, y cell, x cell].

    Let F(x, y) be the disc area in the quadrant {X <= x, Y <= y} (x, y clipped to [-r, r]);
    a cell's overlap is the mixed second difference of F over its four corners. On the rim
    of the stencil F is one-dimensional: F(-r, y) = F(x, -r) = 0, F(x, r) = S(x),
    F(r, y) = S(y), with S(t) = 2 H(t) + pi r^2 / 2 the area below a chord. Only the
    (k-1) x (k-1) interior corners need the two-dimensional form
        F = H(x) + pi r^2/4 + sign(y) M(x, |y|),
        M = pi r^2/4 + b xm - H(xm) + b clip(x, -xm, xm) + [|x| > xm] (H(x) - sign(x) H(xm)),
    (M(x, b): integral over X in [-r, x] of min(b, sqrt(r^2 - X^2)); xm = sqrt(r^2 - b^2)),
    in which every transcendental function is taken on 1D edge arrays. Most grains of
    diameter ~ h have k = 2: one interior corner.
    """
    n, kp1 = ex.shape
    k = kp1 - 1
    rr = r[:, None]
    quarter = 0.25 * math.pi * rr * rr                    # (N, 1)
    F = np.zeros((n, kp1, kp1))
    F[:, k, k] = 4.0 * quarter[:, 0]
    if k > 1:
        x = np.clip(ex[:, 1:k], -rr, rr)                  # interior edges, (N, k-1)
        y = np.clip(ey[:, 1:k], -rr, rr)
        hx = _half_segment(x, rr)
        hy = _half_segment(y, rr)
        F[:, k, 1:k] = 2.0 * hx + 2.0 * quarter           # F(x, r) = S(x)
        F[:, 1:k, k] = 2.0 * hy + 2.0 * quarter           # F(r, y) = S(y)
        ya = np.abs(y)
        xm = np.sqrt(np.maximum((rr - ya) * (rr + ya), 0.0))
        hm = _half_segment(xm, rr)
        X = x[:, None, :]                                  # x varies along the last axis
        XM = xm[:, :, None]                                # y along axis 1
        HM = hm[:, :, None]
        YA = ya[:, :, None]
        M = YA * np.minimum(np.maximum(X, -XM), XM)
        M += np.where(np.abs(X) > XM, hx[:, None, :] - np.sign(X) * HM, 0.0)
        M += (quarter + ya * xm - hm)[:, :, None]
        M *= np.sign(y)[:, :, None]
        M += (hx + quarter)[:, None, :]
        F[:, 1:k, 1:k] = M
    # Mixed second difference over the cell corners: rows are y edges, columns x edges.
    D = F[:, :, 1:] - F[:, :, :-1]
    A = D[:, 1:, :] - D[:, :-1, :]
    # Cells the disc barely misses come out as +-1e-21 m^2 of cancellation noise; keep areas
    # non-negative (the change is at round-off level, so the area budget still closes).
    return np.maximum(A, 0.0, out=A)


@dataclass(frozen=True)
class StencilOverlaps:
    """Overlaps of a group of discs sharing one stencil size k.

    ``grains``: (m,) indices of the discs; ``cells``: (m, k, k) flat cell indices
    ``j * n + i``, with cells outside the grid set to ``n * n`` (a dummy slot that callers
    drop); ``areas``: (m, k, k) overlap areas [m^2].
    """

    grains: NDArray[np.int64]
    cells: NDArray[np.int64]
    areas: NDArray[np.float64]


def disc_cell_overlaps(grid: CellGrid, x_m: ArrayLike, y_m: ArrayLike, r_m: ArrayLike,
                       chunk: int = 32768) -> list[StencilOverlaps]:
    """Exact overlap areas [m^2] between discs and the grid cells they touch.

    Parameters
    ----------
    grid : CellGrid
    x_m, y_m, r_m : arrays of shape (N,)
        Disc centres and radii [m]; radii must be > 0.
    chunk : int
        Discs processed per batch (bounds temporaries to ~ 10 * chunk * (k+1)^2 doubles and
        keeps them in cache).

    Returns
    -------
    list of ``StencilOverlaps``, one per (stencil size, batch). Cells outside the grid point
    to the dummy index ``n * n``: a disc partly outside the grid contributes only its area
    inside the grid once the dummy slot is dropped.
    """
    x = np.ascontiguousarray(x_m, dtype=float).ravel()
    y = np.ascontiguousarray(y_m, dtype=float).ravel()
    r = np.ascontiguousarray(r_m, dtype=float).ravel()
    kernel = _kernel()
    h = grid.h_m
    x0 = grid.x0_m
    n = grid.n
    i0 = np.floor((x - r - x0) / h).astype(np.int64)
    j0 = np.floor((y - r - x0) / h).astype(np.int64)
    ki = np.floor((x + r - x0) / h).astype(np.int64) - i0 + 1
    kj = np.floor((y + r - x0) / h).astype(np.int64) - j0 + 1
    k_all = np.maximum(ki, kj)
    out = []
    for k in np.unique(k_all):
        k = int(k)
        sel_all = np.flatnonzero(k_all == k)
        offs = np.arange(k + 1)
        for c0 in range(0, sel_all.size, chunk):
            sel = sel_all[c0:c0 + chunk]
            si, sj = i0[sel], j0[sel]
            if kernel is not None:
                # the same areas and cells as below, one pass per disc (coupling/_overlaps.c)
                area = np.empty((sel.size, k, k))
                cells = np.empty((sel.size, k, k), dtype=np.int64)
                kernel.group(x, y, r, np.ascontiguousarray(sel, dtype=np.int64), np.ascontiguousarray(si),
                             np.ascontiguousarray(sj), k, float(x0), float(h), int(n), area.reshape(-1),
                             cells.reshape(-1))
                out.append(StencilOverlaps(grains=sel, cells=cells, areas=area))
                continue
            ex = (x0 - x[sel])[:, None] + (si[:, None] + offs) * h
            ey = (x0 - y[sel])[:, None] + (sj[:, None] + offs) * h
            area = _stencil_overlaps(ex, ey, r[sel])
            cells = (sj * n + si)[:, None, None] + (offs[:k] * n)[None, :, None] + offs[None, None, :k]
            inside = (si >= 0) & (si + k <= n) & (sj >= 0) & (sj + k <= n)
            if not inside.all():
                ii = si[:, None, None] + offs[None, None, :k]
                jj = sj[:, None, None] + offs[None, :k, None]
                ok = (ii >= 0) & (ii < n) & (jj >= 0) & (jj < n)
                cells = np.where(ok, cells, n * n)
            out.append(StencilOverlaps(grains=sel, cells=cells, areas=area))
    return out


#: False: disc_cell_overlaps in numpy (the reference the C kernel is tested against)
USE_KERNEL = True


def _kernel() -> Any:
    """The C kernel module, or None when USE_KERNEL is off; ResourceMissing (one line, naming
    the command that builds it) when it is not built or, in a checkout, older than its source."""
    global _kernel_checked
    if not USE_KERNEL:
        return None
    if _kernel_checked:
        return _overlaps
    from coupling.resources import require_extension
    require_extension(_overlaps, "coupling._overlaps", "the disc/cell overlap kernel")
    _kernel_checked = True
    return _overlaps


_kernel_checked = False


@functools.lru_cache(maxsize=8)
def domain_area_fraction(grid: CellGrid) -> NDArray[np.float64]:
    """Fraction of each cell's area inside the annulus r_in <= r <= r_out, shape grid.shape.

    Exact (disc/cell overlaps of the two circles). The solid fraction of a cell cut by a circle
    is divided by this fraction (clipped below at 1/2, the smallest value an ACTIVE cell can
    have, since the cut line of a convex circle through a cell leaves at least half of the cell
    on the centre's side), so that a half-empty boundary cell is not mistaken for a loose bed.
    """
    out = np.zeros(grid.n * grid.n)
    for sign, R in ((1.0, grid.r_out_m), (-1.0, grid.r_in_m)):
        for ov in disc_cell_overlaps(grid, np.zeros(1), np.zeros(1), np.array([R])):
            keep = ov.cells < grid.n * grid.n
            np.add.at(out, ov.cells[keep], sign * ov.areas[keep])
    frac = np.clip(out / grid.cell_area_m2, 0.0, 1.0).reshape(grid.shape)
    frac.setflags(write=False)
    return frac


@dataclass(frozen=True)
class CutFaces:
    """Faces between an active cell and an inactive one, crossed by a circle.

    Arrays of shape (F,): ``cell`` flat index of the active cell, ``other`` flat index of the
    inactive neighbour, ``unknown`` the active cell's unknown number, ``theta`` the distance
    from the active centre to the circle along the face normal, in cell sizes (0 < theta <= 1),
    ``axis`` 0 for x faces, 1 for y faces, ``sign`` +1 when the neighbour lies at +x (+y).
    """

    cell: NDArray[np.int64]
    other: NDArray[np.int64]
    unknown: NDArray[np.int64]
    theta: NDArray[np.float64]
    axis: NDArray[np.int64]
    sign: NDArray[np.float64]


@dataclass(frozen=True)
class BoundaryGeometry:
    """Active cells, interior faces and cut faces of the radial cell on a grid.

    ``active``: bool (n, n); ``inlet``: cells with centre r < r_in; ``outside``: centre r > r_out.
    ``unknown_of_cell``: flat cell -> unknown number (-1 if inactive); ``cell_of_unknown``.
    ``faces_a``, ``faces_b``: unknown numbers of the two cells of each interior face
    (b at +x or +y of a), ``faces_axis``. ``inlet_faces``, ``rim_faces``: CutFaces.
    """

    grid: CellGrid
    active: NDArray[np.bool_]
    inlet: NDArray[np.bool_]
    outside: NDArray[np.bool_]
    unknown_of_cell: NDArray[np.int64]
    cell_of_unknown: NDArray[np.int64]
    faces_a: NDArray[np.int64]
    faces_b: NDArray[np.int64]
    faces_axis: NDArray[np.int64]
    inlet_faces: CutFaces
    rim_faces: CutFaces

    @property
    def n_unknowns(self) -> int:
        return int(self.cell_of_unknown.size)


def _crossing_theta(xa: NDArray[np.float64], ya: NDArray[np.float64], axis: NDArray[np.int64],
                    sign: NDArray[np.float64], R: float, h: float) -> NDArray[np.float64]:
    """Fraction of h from centre (xa, ya) to the circle |p| = R along +-x or +-y."""
    along = np.where(axis == 0, xa, ya)
    across = np.where(axis == 0, ya, xa)
    s = np.sqrt(np.maximum(R * R - across * across, 0.0))
    # Both roots +-s; the crossing is the one between the two centres.
    t1 = (s - along) * sign / h
    t2 = (-s - along) * sign / h
    ok1 = (t1 >= 0.0) & (t1 <= 1.0 + 1e-12)
    return np.where(ok1, t1, t2)


def _cut_faces(grid: CellGrid, active: NDArray[np.bool_], target: NDArray[np.bool_], R: float,
               unknown_of_cell: NDArray[np.int64], min_theta: float) -> CutFaces:
    n = grid.n
    xc = grid.xc
    J, I = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    cells, others, axes, signs = [], [], [], []
    for axis, (dj, di) in enumerate(((0, 1), (1, 0))):
        for sign in (1, -1):
            jb, ib = J + sign * dj, I + sign * di
            inside = (jb >= 0) & (jb < n) & (ib >= 0) & (ib < n)
            m = active & inside
            m[m] = target[jb[m], ib[m]]
            cells.append((J[m] * n + I[m]))
            others.append(jb[m] * n + ib[m])
            axes.append(np.full(m.sum(), axis))
            signs.append(np.full(m.sum(), sign))
    cell = np.concatenate(cells)
    other = np.concatenate(others)
    axis = np.concatenate(axes)
    sign = np.concatenate(signs).astype(float)
    xa = xc[cell % n]
    ya = xc[cell // n]
    theta = _crossing_theta(xa, ya, axis, sign, R, grid.h_m)
    theta = np.clip(theta, min_theta, 1.0)
    return CutFaces(cell=cell, other=other, unknown=unknown_of_cell[cell], theta=theta,
                    axis=axis, sign=sign)


@functools.lru_cache(maxsize=8)
def boundary_geometry(grid: CellGrid, min_cut_fraction: float = 1e-3) -> BoundaryGeometry:
    """The active set, faces and cut faces of ``grid`` (cached: grids are frozen)."""
    n = grid.n
    r = grid.radius()
    inlet = r < grid.r_in_m
    outside = r > grid.r_out_m
    active = ~inlet & ~outside
    flat_active = active.ravel()
    cell_of_unknown = np.flatnonzero(flat_active)
    unknown_of_cell = np.full(n * n, -1, dtype=np.int64)
    unknown_of_cell[cell_of_unknown] = np.arange(cell_of_unknown.size)
    fa, fb, fx = [], [], []
    ua = unknown_of_cell.reshape(n, n)
    # x faces: (j, i) - (j, i+1); y faces: (j, i) - (j+1, i)
    m = active[:, :-1] & active[:, 1:]
    fa.append(ua[:, :-1][m]); fb.append(ua[:, 1:][m]); fx.append(np.zeros(m.sum(), dtype=np.int64))
    m = active[:-1, :] & active[1:, :]
    fa.append(ua[:-1, :][m]); fb.append(ua[1:, :][m]); fx.append(np.ones(m.sum(), dtype=np.int64))
    inlet_faces = _cut_faces(grid, active, inlet, grid.r_in_m, unknown_of_cell, min_cut_fraction)
    rim_faces = _cut_faces(grid, active, outside, grid.r_out_m, unknown_of_cell, min_cut_fraction)
    for a in (active, inlet, outside):
        a.setflags(write=False)
    return BoundaryGeometry(grid=grid, active=active, inlet=inlet, outside=outside,
                            unknown_of_cell=unknown_of_cell, cell_of_unknown=cell_of_unknown,
                            faces_a=np.concatenate(fa), faces_b=np.concatenate(fb),
                            faces_axis=np.concatenate(fx), inlet_faces=inlet_faces,
                            rim_faces=rim_faces)


def disc_cell_areas(grid: CellGrid, x_m: ArrayLike, y_m: ArrayLike, r_m: ArrayLike) -> NDArray[np.float64]:
    """Sum over the discs of their exact overlap area with each cell [m^2], shape ``grid.shape``
    ([j, i]); the parts of discs beyond the grid are dropped."""
    n = grid.n
    out = np.zeros(n * n + 1)
    for o in disc_cell_overlaps(grid, x_m, y_m, r_m):
        out += np.bincount(o.cells.ravel(), weights=o.areas.ravel(), minlength=n * n + 1)
    return out[:n * n].reshape(n, n)


def interpolate_cell_field(grid: CellGrid, field: ArrayLike, x_m: ArrayLike, y_m: ArrayLike) -> NDArray[np.float64]:
    """Bilinear interpolation of a cell-centred field (shape ``grid.shape``) at points (x, y) [m].

    Points beyond the outermost cell centres take the nearest edge values (clamped).
    """
    f = np.asarray(field, dtype=float)
    if f.shape != grid.shape:
        raise ValueError(f"field must have the grid's shape {grid.shape}, got {f.shape}")
    x = np.atleast_1d(np.asarray(x_m, dtype=float))
    y = np.atleast_1d(np.asarray(y_m, dtype=float))
    n, h = grid.n, grid.h_m
    s = np.clip((x - grid.x0_m) / h - 0.5, 0.0, n - 1.0)
    t = np.clip((y - grid.x0_m) / h - 0.5, 0.0, n - 1.0)
    i = np.minimum(np.floor(s).astype(np.int64), n - 2)
    j = np.minimum(np.floor(t).astype(np.int64), n - 2)
    fs = s - i
    ft = t - j
    return ((1 - ft) * ((1 - fs) * f[j, i] + fs * f[j, i + 1])
            + ft * ((1 - fs) * f[j + 1, i] + fs * f[j + 1, i + 1]))
