"""Discs to rasters: exact disc/pixel overlap areas and exact "probe blocked" pixel tests.

Both work on a :class:`coupling.grid.CellGrid` (used here as a measurement raster, usually
finer than the pressure grid) and are vectorised over grains in chunks: each grain touches
a fixed-size box of pixels around it.

The overlap areas are those of ``coupling.geometry`` (the mixed second difference of the
closed-form area of a disc in a quadrant, over each pixel's corners), the kernel the exchange
deposits the grains with; summed over pixels they give pi R^2 to round-off for a disc inside
the raster.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from coupling.errors import NumericalError, UserError
from coupling.geometry import disc_cell_areas
from coupling.grid import CellGrid

# Grain boxes are processed in chunks of at most this many (grain, pixel) pairs: bounds
# memory to some tens of MB whatever the number of grains.
_CHUNK_PAIRS = 2_000_000


def check_grains(x_m: ArrayLike, y_m: ArrayLike, r_m: ArrayLike, *, what: str = "packing"
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Validate grain arrays (same length, finite, radii > 0, not empty); return float64 copies."""
    x = np.asarray(x_m, dtype=np.float64).ravel()
    y = np.asarray(y_m, dtype=np.float64).ravel()
    r = np.asarray(r_m, dtype=np.float64).ravel()
    if not (x.size == y.size == r.size):
        raise UserError(f"{what}: x_m, y_m, r_m have different lengths ({x.size}, {y.size}, {r.size})")
    if x.size == 0:
        raise UserError(f"{what}: the packing is empty (no grains); the measures need at least one grain")
    for name, a in (("x_m", x), ("y_m", y), ("r_m", r)):
        bad = ~np.isfinite(a)
        if bad.any():
            raise NumericalError(f"{what}: {name} has {int(bad.sum())} non-finite value(s) (NaN/inf)")
    if (r <= 0).any():
        raise UserError(f"{what}: r_m must be > 0, found {int((r <= 0).sum())} grain(s) with r <= 0")
    return x, y, r


def check_covered(grid: CellGrid, x: NDArray[np.float64], y: NDArray[np.float64], r: NDArray[np.float64], *,
                  what: str = "packing") -> None:
    """Refuse grains the grid does not cover (centre off the grid) or absurd radii.

    A grain whose centre is on the grid but that sticks out over its edge (possible only
    for grains crossing the rim, about to be removed) is accepted: the area it has off the
    grid lies outside the cell and is dropped.
    """
    hw = grid.half_width_m
    off = (np.abs(x) > hw) | (np.abs(y) > hw)
    if off.any():
        k = int(np.flatnonzero(off)[0])
        raise UserError(
            f"{what}: the grid (half width {hw:.6g} m, r_out {grid.r_out_m:.6g} m) does not cover the grains: "
            f"{int(off.sum())} grain centre(s) lie off it, e.g. ({x[k]:.6g}, {y[k]:.6g}) m (units not metres?)")
    if r.max() > 0.25 * grid.r_out_m:
        raise UserError(f"{what}: a grain radius of {r.max():.6g} m is over a quarter of the rim radius "
                        f"{grid.r_out_m:.6g} m; the grid does not cover the cell at grain scale (units not metres?)")


def _boxes(grid: CellGrid, x: NDArray[np.float64], y: NDArray[np.float64], reach: NDArray[np.float64]
           ) -> tuple[NDArray[np.int64], NDArray[np.int64], int]:
    """Lower-left pixel index of each grain's box and the common box size K (pixels a side)."""
    h = grid.h_m
    i0 = np.floor((x - reach - grid.x0_m) / h).astype(np.int64)
    j0 = np.floor((y - reach - grid.x0_m) / h).astype(np.int64)
    i1 = np.floor((x + reach - grid.x0_m) / h).astype(np.int64)
    j1 = np.floor((y + reach - grid.x0_m) / h).astype(np.int64)
    K = int(max((i1 - i0).max(), (j1 - j0).max())) + 1
    return i0, j0, K


def disc_coverage(grid: CellGrid, x_m: ArrayLike, y_m: ArrayLike, r_m: ArrayLike) -> NDArray[np.float64]:
    """2D solid fraction per pixel: sum over discs of (disc area in pixel) / pixel area.

    The exact overlaps of ``coupling.geometry.disc_cell_areas``, the kernel the exchange
    deposits the grains with: the measures and the physics compute the solid fraction the
    same way. Overlapping discs count twice, as in the project's solid-fraction convention
    (disc area in the cell / cell area). Returns an array of shape ``grid.shape`` indexed [j, i].
    """
    x, y, r = check_grains(x_m, y_m, r_m)
    check_covered(grid, x, y, r)
    return disc_cell_areas(grid, x, y, r) / (grid.h_m * grid.h_m)


def disc_blocked(grid: CellGrid, x_m: ArrayLike, y_m: ArrayLike, r_m: ArrayLike, inflate_m: float,
                 window: tuple[int, int, int, int] | None = None) -> NDArray[np.bool_]:
    """Pixels whose centre lies within (r_m + inflate_m) of some grain centre (boolean, [j, i]).

    With ``inflate_m`` the probe radius, these are the pixels where a probe disc centred
    there would touch a grain: the complement is where the probe's centre may go.
    ``window`` = (j0, j1, i0, i1): only the pixels [j0:j1, i0:i1] (the returned array has
    that shape), from the grains whose reach meets them: the same pixels as the whole
    raster's, at the cost of the grains near the window (regions.empty_region_grown).
    """
    x, y, r = check_grains(x_m, y_m, r_m)
    check_covered(grid, x, y, r)
    n, h = grid.n, grid.h_m
    wj0, wj1, wi0, wi1 = (0, n, 0, n) if window is None else (int(v) for v in window)
    reach = r + float(inflate_m)
    i0, j0, K = _boxes(grid, x, y, reach)
    if window is not None:
        near = (i0 + K > wi0) & (i0 < wi1) & (j0 + K > wj0) & (j0 < wj1)
        x, y, reach, i0, j0 = x[near], y[near], reach[near], i0[near], j0[near]
    W = wi1 - wi0
    out = np.zeros((wj1 - wj0) * W, dtype=bool)
    per = max(1, _CHUNK_PAIRS // (K * K))
    k = np.arange(K)
    for s in range(0, x.size, per):
        sl = slice(s, s + per)
        ii = i0[sl, None, None] + k[None, :, None]
        jj = j0[sl, None, None] + k[None, None, :]
        cx = grid.x0_m + (ii + 0.5) * h - x[sl, None, None]
        cy = grid.x0_m + (jj + 0.5) * h - y[sl, None, None]
        hit = (cx * cx + cy * cy < (reach[sl, None, None]) ** 2) & (ii >= wi0) & (ii < wi1) & (jj >= wj0) & (jj < wj1)
        out[((jj - wj0) * W + (ii - wi0))[hit]] = True
    return out.reshape(wj1 - wj0, W)


def support_weight(grid: CellGrid, support: NDArray[np.bool_], sigma_m: float) -> NDArray[np.float64]:
    """G * 1_support, the denominator of ``smoothed_fraction`` (Gaussian of std ``sigma_m`` [m]):
    it depends on the support alone, so a caller smoothing many fields on one support forms
    it once."""
    return ndimage.gaussian_filter(support.astype(np.float64), float(sigma_m) / grid.h_m, mode="constant",
                                   truncate=3.0)


def smoothed_fraction(grid: CellGrid, fraction: NDArray[np.float64], support: NDArray[np.bool_],
                      sigma_m: float, *, weight: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """Locally averaged solid fraction: Gaussian (std ``sigma_m`` [m]) normalised on ``support``.

    rho_bar = G * (rho 1_support) / G * 1_support, so points near the inlet or the rim are
    averaged over the cell only (no bias from the empty hole or the outside). NaN off the
    support. ``weight``: ``support_weight(grid, support, sigma_m)`` if the caller has it (the
    same numbers, one Gaussian filter less).
    """
    sig = float(sigma_m) / grid.h_m
    num = ndimage.gaussian_filter(np.where(support, fraction, 0.0), sig, mode="constant", truncate=3.0)
    den = support_weight(grid, support, sigma_m) if weight is None else weight
    with np.errstate(invalid="ignore", divide="ignore"):
        out = num / den
    out[~support] = np.nan
    return out
