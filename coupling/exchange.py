"""Grain <-> grid exchange: solid fraction and solid velocity on the grid, drag on the grains.

Pure functions of numpy arrays (no MPI, no files, no LIGGGHTS). Under MPI each rank calls
``deposit`` on its own grains and the driver sums the returned AREA-weighted fields across
ranks (see ``deposit_sums``); ``drag_forces`` needs only the grains of the rank and the
global grid fields.

Grains to grid (``deposit``)
    The 2D solid fraction of a cell is the area of all disc/cell intersections in it divided
    by the cell area, computed EXACTLY (closed-form disc/rectangle overlap, see
    ``coupling.geometry.disc_cell_overlaps``). No smoothing kernel is applied:
    the exact overlap is already a kernel of width one grain diameter plus one cell, and it
    conserves area exactly: the sum over cells of ``rho_2d * h^2`` equals the sum of the disc
    areas inside the grid to round-off. Parts of discs outside the grid are clipped (dropped).
    The solid velocity of a cell is the area-weighted mean velocity of the solid in it
    (0 where there is no solid).

Grid to grains (``drag_forces``)
    Paper eq. 4: the drag on a grain is -grad P / n with n the 3D number density, i.e.
    -grad P times the volume of gas+solid that the grain stands for. A grain of disc area
    pi r^2 standing in a layer of 2D solid fraction rho_2d stands for the area pi r^2 / rho_2d
    of the layer, i.e. the volume d pi r^2 / rho_2d (d: plate gap). This is the same share
    A_share = pi r^2 / rho_2d that gives the grain mass m = rho_glass * rho_3d * d * A_share =
    (2/3) rho_glass d pi r^2 in the DEM (common conventions), so force and mass are consistent:
        F_i = -d * sum_c A_ic * (grad P)_c / max(rho_eff_c, rho_min_2d),
    a sum over the cells c the disc overlaps, A_ic the overlap area. For a disc inside one
    cell this is exactly -grad P d pi r^2 / max(rho_2d, rho_min_2d). The overlap weights make
    the drag the adjoint of the deposition, so the total drag on the grains equals
    -d h^2 sum_c (grad P)_c min(1, rho_eff_c / rho_min_2d): on a bed with rho >= rho_min
    it is exactly the force of the pressure drop on the bed (pressure drop x cross-section).
    ``rho_eff_c`` is the solid fraction of the part of the cell inside the annulus (cells cut
    by the inlet or rim circle are only partly bed; ``domain_area_fraction``).
    The cell pressure gradient combines the two face gradients on each axis (second-order
    three-point derivative); across a face cut by a circle the boundary value is placed at
    the circle (cut distance theta h), as in the solver. It assumes that inactive cells hold their boundary pressure, as the
    pressure returned by ``PressureSolver`` does.
"""

from __future__ import annotations

from typing import Iterable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from coupling.grid import CellGrid
from coupling.geometry import interpolate_cell_field as _interpolate
from coupling.geometry import (StencilOverlaps, boundary_geometry, disc_cell_overlaps,
                                        domain_area_fraction)
from coupling.errors import InvalidInputError
from coupling.constants import RHO_MIN_2D

__all__ = ["grain_overlaps", "deposit", "deposit_sums", "fields_from_sums", "drag_forces",
           "cell_pressure_gradient", "interpolate_cell_field", "effective_solid_fraction",
           "RHO_MIN_2D"]

#: rho_min (3D) = 0.25 (paper IV.A) expressed as a 2D fraction: 0.25 / (2/3).
#: Smallest 2D solid fraction a cell's drag divides by (``drag_forces`` with no cutoff).
RHO_FLOOR_2D = 1e-3


def _check_grid(grid: CellGrid) -> None:
    if not isinstance(grid, CellGrid):
        raise InvalidInputError(f"grid must be a coupling.grid.CellGrid, got {type(grid).__name__}")


def _grain_arrays(names_values: Iterable[tuple[str, ArrayLike]],
                  n_expected: int | None = None) -> list[NDArray[np.float64]]:
    out = []
    for name, v in names_values:
        a = np.asarray(v, dtype=float)
        if a.ndim != 1:
            raise InvalidInputError(f"{name} must be a 1D array (one value per grain), got shape {a.shape}")
        if n_expected is None:
            n_expected = a.size
        if a.size != n_expected:
            raise InvalidInputError(f"{name} has {a.size} values but the grains number {n_expected}")
        if not np.all(np.isfinite(a)):
            bad = int(np.flatnonzero(~np.isfinite(a))[0])
            raise InvalidInputError(f"{name} must be finite: grain {bad} has {a[bad]!r}")
        out.append(a)
    return out


def _check_field(name: str, field: ArrayLike, grid: CellGrid, nonnegative: bool = False) -> NDArray[np.float64]:
    a = np.asarray(field, dtype=float)
    if a.shape != grid.shape:
        raise InvalidInputError(f"{name} must have the grid's shape {grid.shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        j, i = np.argwhere(~np.isfinite(a))[0]
        raise InvalidInputError(f"{name} must be finite: cell (j={j}, i={i}) holds {a[j, i]!r}")
    if nonnegative and a.min() < 0:
        j, i = np.unravel_index(int(np.argmin(a)), a.shape)
        raise InvalidInputError(f"{name} must be >= 0: cell (j={j}, i={i}) holds {a[j, i]!r}")
    return a


def grain_overlaps(grid: CellGrid, x_m: ArrayLike, y_m: ArrayLike, r_m: ArrayLike) -> list[StencilOverlaps]:
    """Exact disc/cell overlaps of the grains (reusable by ``deposit`` and ``drag_forces``).

    Positions and radii [m]; radii must be > 0. Compute once per coupling interval and pass
    as ``overlaps=`` to both functions to halve the exchange cost.
    """
    _check_grid(grid)
    x, y, r = _grain_arrays((("x_m", x_m), ("y_m", y_m), ("r_m", r_m)))
    if r.size and r.min() <= 0:
        bad = int(np.argmin(r))
        raise InvalidInputError(f"r_m must be > 0: grain {bad} has radius {r[bad]!r} m")
    return disc_cell_overlaps(grid, x, y, r)


def deposit_sums(grid: CellGrid, x_m: ArrayLike, y_m: ArrayLike, r_m: ArrayLike, vx_m_s: ArrayLike,
                 vy_m_s: ArrayLike, *, overlaps: list[StencilOverlaps] | None = None
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Per-cell sums (solid area [m^2], area * vx, area * vy [m^3/s]), flattened, shape (n*n,).

    These are the quantities to sum across MPI ranks; ``fields_from_sums`` turns the totals
    into solid fraction and velocities.
    """
    ov = _overlaps_of(grid, x_m, y_m, r_m, overlaps)
    vx, vy = _grain_arrays((("vx_m_s", vx_m_s), ("vy_m_s", vy_m_s)), np.asarray(x_m).size)
    size = grid.n * grid.n + 1          # + the dummy slot of cells outside the grid
    area = np.zeros(size)
    ax = np.zeros(size)
    ay = np.zeros(size)
    for o in ov:
        c = o.cells.ravel()
        a = o.areas
        area += np.bincount(c, a.ravel(), minlength=size)
        ax += np.bincount(c, (a * vx[o.grains, None, None]).ravel(), minlength=size)
        ay += np.bincount(c, (a * vy[o.grains, None, None]).ravel(), minlength=size)
    return area[:-1], ax[:-1], ay[:-1]


def fields_from_sums(grid: CellGrid, area_m2: ArrayLike, area_vx: ArrayLike, area_vy: ArrayLike
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(solid_fraction_2d, ux_m_s, uy_m_s), each grid.shape, from the summed cell areas."""
    area = np.asarray(area_m2, dtype=float).reshape(grid.shape)
    has = area > 0
    ux = np.zeros(grid.shape)
    uy = np.zeros(grid.shape)
    ux[has] = np.asarray(area_vx).reshape(grid.shape)[has] / area[has]
    uy[has] = np.asarray(area_vy).reshape(grid.shape)[has] / area[has]
    return area / grid.cell_area_m2, ux, uy


def deposit(grid: CellGrid, x_m: ArrayLike, y_m: ArrayLike, r_m: ArrayLike, vx_m_s: ArrayLike,
            vy_m_s: ArrayLike, *, overlaps: list[StencilOverlaps] | None = None
            ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Grains -> grid: 2D solid fraction and solid velocity per cell.

    Parameters
    ----------
    grid : CellGrid
    x_m, y_m, r_m : (N,) arrays
        Disc centres and radii [m].
    vx_m_s, vy_m_s : (N,) arrays
        Grain velocities [m/s].
    overlaps : optional
        The result of ``exchange.grain_overlaps`` for the same grains (saves recomputing it).

    Returns
    -------
    (solid_fraction_2d, ux_m_s, uy_m_s), each of shape grid.shape: the exact disc-area
    fraction of every cell (sum of ``rho_2d * h^2`` = sum of disc areas inside the grid, to
    round-off; parts outside the grid are clipped), and the area-weighted mean solid velocity
    [m/s] (0 in cells without solid). No smoothing.
    """
    _check_grid(grid)
    sums = deposit_sums(grid, x_m, y_m, r_m, vx_m_s, vy_m_s, overlaps=overlaps)
    return fields_from_sums(grid, *sums)


def effective_solid_fraction(grid: CellGrid, solid_fraction_2d: ArrayLike) -> NDArray[np.float64]:
    """2D solid fraction of the part of each cell inside the annulus r_in <= r <= r_out.

    ``rho_2d / max(f, 1/2)`` with ``f`` the cell's area fraction inside the annulus: a cell
    cut by the inlet circle is partly hole, one cut by the rim partly outside the cell, and
    neither part holds grains; without this a half-cut cell of a dense bed would look like a
    loose bed (too permeable, too much drag per grain). Active cells always have f >= 1/2.
    """
    return np.asarray(solid_fraction_2d, dtype=float) / np.maximum(domain_area_fraction(grid), 0.5)


def cell_pressure_gradient(grid: CellGrid, pressure_pa: ArrayLike,
                           min_cut_fraction: float = 1e-3) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(dP/dx, dP/dy) [Pa/m] per cell, each grid.shape.

    On each axis the cell gradient combines the two face gradients g_-, g_+ with the
    distances d_-, d_+ from the centre to the neighbouring values:
    (d_- g_+ + d_+ g_-) / (d_- + d_+), the second-order three-point derivative on an uneven
    stencil (the plain mean for d_- = d_+ = h). A face crossed by the inlet or rim circle
    carries the difference to the boundary value over the cut distance theta h (as in the
    solver), the inactive cell's value being taken as the boundary value. Grid-edge faces
    count as zero gradient.
    """
    _check_grid(grid)
    P = _check_field("pressure_pa", pressure_pa, grid)
    n, h = grid.n, grid.h_m
    geo = boundary_geometry(grid, min_cut_fraction)
    gfx = np.zeros((n, n + 1))     # face i lies between cells i-1 and i
    gfy = np.zeros((n + 1, n))
    gfx[:, 1:-1] = (P[:, 1:] - P[:, :-1]) / h
    gfy[1:-1, :] = (P[1:, :] - P[:-1, :]) / h
    # distances from each cell centre to its value on the -x, +x, -y, +y side
    dxm = np.full((n, n), h)
    dxp = np.full((n, n), h)
    dym = np.full((n, n), h)
    dyp = np.full((n, n), h)
    Pf = P.ravel()
    for cf in (geo.inlet_faces, geo.rim_faces):
        d = cf.theta * h
        g = cf.sign * (Pf[cf.other] - Pf[cf.cell]) / d
        j, i = np.divmod(cf.cell, n)
        fwd = cf.sign > 0
        xm = cf.axis == 0
        for sel, face, dist in (((xm & fwd), (gfx, j, i + 1), dxp), ((xm & ~fwd), (gfx, j, i), dxm),
                                ((~xm & fwd), (gfy, j + 1, i), dyp), ((~xm & ~fwd), (gfy, j, i), dym)):
            arr, fj, fi = face
            arr[fj[sel], fi[sel]] = g[sel]
            dist[j[sel], i[sel]] = d[sel]
    gx = (dxm * gfx[:, 1:] + dxp * gfx[:, :-1]) / (dxm + dxp)
    gy = (dym * gfy[1:, :] + dyp * gfy[:-1, :]) / (dym + dyp)
    return gx, gy


def drag_forces(grid: CellGrid, pressure_pa: ArrayLike, solid_fraction_2d: ArrayLike, x_m: ArrayLike,
                y_m: ArrayLike, r_m: ArrayLike, gap_m: float, rho_min_2d: float = RHO_MIN_2D, *,
                overlaps: list[StencilOverlaps] | None = None) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Grid -> grains: drag -grad P / n on every grain [N] (paper eq. 4).

    Parameters
    ----------
    grid : CellGrid
    pressure_pa : grid.shape array
        Absolute pressure [Pa] as returned by ``PressureSolver`` (inactive cells hold the
        boundary pressure).
    solid_fraction_2d : grid.shape array
        The 2D solid fraction of the same grains (``deposit``).
    x_m, y_m, r_m : (N,) arrays
        Grain centres and radii [m].
    gap_m : float
        Plate gap d [m].
    rho_min_2d : float
        Cutoff of the 2D solid fraction in the volume a grain stands for (0.375 = 0.25 / (2/3));
        0: none, eq. 4 as the paper writes it (its cutoff is on the permeability only).
    overlaps : optional
        ``exchange.grain_overlaps`` of the same grains.

    Returns
    -------
    (fx_N, fy_N): force on the whole column of real beads the grain stands for [N],
    F_i = -d * sum_c A_ic (grad P)_c / max(rho_eff_c, rho_min_2d) (module docstring).
    """
    _check_grid(grid)
    if not (np.isfinite(gap_m) and gap_m > 0):
        raise InvalidInputError(f"gap_m must be a positive finite number of metres, got {gap_m!r}")
    if not (np.isfinite(rho_min_2d) and 0 <= rho_min_2d < 1.5):
        raise InvalidInputError(f"rho_min_2d must lie in [0, 1.5), got {rho_min_2d!r}")
    rho = _check_field("solid_fraction_2d", solid_fraction_2d, grid, nonnegative=True)
    ov = _overlaps_of(grid, x_m, y_m, r_m, overlaps)
    gx, gy = cell_pressure_gradient(grid, pressure_pa)
    # rho_min_2d = 0: eq. 4 as written. The floor only keeps a cell whose solid is round-off
    # (a disc edge grazing its corner: areas ~1e-18 h^2) from handing its whole pressure
    # force to that sliver; a cell's grains never take more than the cell's force.
    w = 1.0 / np.maximum(effective_solid_fraction(grid, rho), max(rho_min_2d, RHO_FLOOR_2D))
    size = grid.n * grid.n
    ax = np.zeros(size + 1)
    ay = np.zeros(size + 1)
    ax[:-1] = (-gap_m * gx * w).ravel()
    ay[:-1] = (-gap_m * gy * w).ravel()
    nx = np.asarray(x_m).size
    fx = np.zeros(nx)
    fy = np.zeros(nx)
    for o in ov:
        fx[o.grains] = np.einsum("gab,gab->g", o.areas, ax[o.cells])
        fy[o.grains] = np.einsum("gab,gab->g", o.areas, ay[o.cells])
    return fx, fy


def _overlaps_of(grid: CellGrid, x_m: ArrayLike, y_m: ArrayLike, r_m: ArrayLike,
                 given: list[StencilOverlaps] | None) -> list[StencilOverlaps]:
    """``given`` if not None (checked to cover the same number of grains), else computed."""
    if given is None:
        return grain_overlaps(grid, x_m, y_m, r_m)
    n = np.asarray(x_m).size
    count = sum(o.grains.size for o in given)
    if count != n:
        raise InvalidInputError(f"overlaps were computed for {count} grains, but {n} grains were given")
    return given


def interpolate_cell_field(grid: CellGrid, field: ArrayLike, x_m: ArrayLike, y_m: ArrayLike) -> NDArray[np.float64]:
    """Bilinear interpolation of a cell-centred field at points (x, y) [m] (checked arguments;
    the kernel is ``coupling.geometry.interpolate_cell_field``).

    Points beyond the outermost cell centres take the nearest edge values (clamped).
    """
    _check_grid(grid)
    f = _check_field("field", field, grid)
    x, y = _grain_arrays((("x_m", x_m), ("y_m", y_m)))
    return _interpolate(grid, f, x, y)


def carrier_velocity(grid: CellGrid, solid_fraction_2d: ArrayLike, ux_m_s: ArrayLike, uy_m_s: ArrayLike,
                     rho_cut_2d: float = RHO_MIN_2D) -> tuple[np.ndarray, np.ndarray]:
    """Solid velocity [m/s] that carries the gas in the pressure equation, per cell.

    In eq. (2) the gas is advected with the granular velocity u and compressed by its
    divergence. That u is a continuum field: in a nearly empty cell (the cavity, the rim) it
    is the velocity of the one or two grains passing through, and advecting the gas at
    their speed (which there is as large as the Darcy velocity) drove the pressure below
    atmospheric in the cavity. Like the permeability cutoff of the paper (rho_min, IV.A),
    below the 2D solid fraction ``rho_cut_2d`` (default (3/2) 0.25) the velocity is scaled
    by rho / rho_cut, so that it vanishes smoothly where there is no granular medium.
    ``rho_cut_2d = 0``: no fade. The fade is not free: the storage term of eq. 2 sees the
    whole change of solid fraction while the faded velocity carries less solid than the
    deposition moved, a gas source wherever rho < rho_cut (the cavity's edge, a decompacted
    rim); docs/validation.md measures it.
    """
    if not rho_cut_2d > 0:            # 0: no fade, the deposited velocity as it is
        return np.asarray(ux_m_s), np.asarray(uy_m_s)
    rho = effective_solid_fraction(grid, solid_fraction_2d)
    w = np.clip(rho / float(rho_cut_2d), 0.0, 1.0)
    return np.asarray(ux_m_s) * w, np.asarray(uy_m_s) * w


def smooth_sums(grid: CellGrid, *sums: ArrayLike, passes: int = 1,
                domain: ArrayLike | None = None) -> tuple[NDArray[np.float64], ...]:
    """Binomial smoothing of per-cell sums (flattened grid.shape arrays), ``passes`` times.

    Each pass convolves with [1 2 1]/4 in x and in y (a kernel of standard deviation
    h/sqrt(2) per pass), which keeps the total of every sum exactly, except what crosses
    the grid edge (there is no solid there: the grid extends a cell beyond the rim). Grains
    are about one cell across, so the exact disc/cell areas jump by tens of % as a grain
    crosses a cell face; the gas pressure feels every such jump as a compression on the
    scale of the absolute pressure. Smoothing the solid area and momentum the same way keeps
    solid fraction and velocity consistent. ``passes = 0`` returns the sums unchanged.

    ``domain`` (grid.shape: each cell's area fraction inside the layer,
    ``domain_area_fraction(grid)``; a bool mask counts as 1/0) confines the smoothing to the
    layer: written as exchanges across cell faces, each pass moves between neighbours i, j
    the amount min(f_i, f_j) (s_j / f_j - s_i / f_i) / 4 (s: the sum, f: the area fraction),
    i.e. it diffuses the sum per unit of LAYER area. Between whole cells this is the same
    [1 2 1]/4 kernel; nothing crosses into a cell outside the layer (f = 0); and a uniform
    bed stays uniform up to the two circles, where the plain kernel spreads the bed's solid
    into the inlet hole and beyond the rim and mixes cut cells (part hole) with whole ones,
    which thins the cells along the circles and so changes the drag per grain there (1 / rho)
    and the permeability next to the inlet (issue 14, item 4; bench/diag_exchange.py).
    """
    from scipy.ndimage import correlate1d

    if passes < 0:
        raise InvalidInputError(f"smoothing passes must be >= 0, got {passes!r}")
    out = []
    if domain is not None:
        f = np.asarray(domain, dtype=float)
        if f.shape != grid.shape:
            raise InvalidInputError(f"domain must have the grid's shape {grid.shape}, got {f.shape}")
        if not np.all((f >= 0) & (f <= 1)):
            raise InvalidInputError("domain: area fractions must lie in [0, 1]")
        inv = np.divide(1.0, f, out=np.zeros_like(f), where=f > 0)
        mx = 0.25 * np.minimum(f[:, 1:], f[:, :-1])
        my = 0.25 * np.minimum(f[1:, :], f[:-1, :])
        for a in sums:
            s_ = np.array(a, dtype=float).reshape(grid.shape)
            for _ in range(passes):
                q = s_ * inv
                flux = mx * (q[:, 1:] - q[:, :-1])
                s_[:, :-1] += flux
                s_[:, 1:] -= flux
                q = s_ * inv
                flux = my * (q[1:, :] - q[:-1, :])
                s_[:-1, :] += flux
                s_[1:, :] -= flux
            out.append(s_.ravel())
        return tuple(out)
    k = np.array([0.25, 0.5, 0.25])
    for a in sums:
        f = np.asarray(a, dtype=float).reshape(grid.shape)
        for _ in range(passes):
            f = correlate1d(f, k, axis=0, mode="constant")
            f = correlate1d(f, k, axis=1, mode="constant")
        out.append(f.ravel())
    return tuple(out)
