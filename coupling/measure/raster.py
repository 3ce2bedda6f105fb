"""Discs to rasters: exact disc/pixel overlap areas and exact "probe blocked" pixel tests.

Both work on a :class:`coupling.grid.CellGrid` (used here as a measurement raster, usually
finer than the pressure grid) and are vectorised over grains in chunks: each grain touches
a fixed-size box of pixels around it.

Exact overlap of a disc with an axis-aligned rectangle
------------------------------------------------------
For a disc of radius R centred at the origin let F(x, y) be the signed area of the disc
inside [0, x] x [0, y]. By symmetry F(x, y) = sgn(x) sgn(y) g(|x|, |y|) with, for
0 <= a, b (clipped to R),

    g(a, b) = m b + P(a) - P(m),   m = min(a, sqrt(R^2 - b^2)),
    P(t)    = (t sqrt(R^2 - t^2) + R^2 asin(t / R)) / 2     (integral of sqrt(R^2 - t^2)),

and the area inside [x0, x1] x [y0, y1] is F(x1,y1) - F(x0,y1) - F(x1,y0) + F(x0,y0).
Summed over pixels this reproduces pi R^2 to round-off for a disc inside the raster.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from coupling.errors import NumericalError, UserError
from coupling.grid import CellGrid

# Grain boxes are processed in chunks of at most this many (grain, pixel) pairs: bounds
# memory to some tens of MB whatever the number of grains.
_CHUNK_PAIRS = 2_000_000


def check_grains(x_m, y_m, r_m, *, what: str = "packing") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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


def check_covered(grid: CellGrid, x: np.ndarray, y: np.ndarray, r: np.ndarray, *, what: str = "packing") -> None:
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


def _signed_quadrant_area(dx: np.ndarray, dy: np.ndarray, R: np.ndarray) -> np.ndarray:
    """F(dx, dy): signed area of the disc (centre 0, radius R) inside [0,dx] x [0,dy]."""
    a = np.minimum(np.abs(dx), R)
    b = np.minimum(np.abs(dy), R)
    R2 = R * R
    xs = np.sqrt(np.maximum(R2 - b * b, 0.0))
    m = np.minimum(a, xs)

    def P(t):
        return 0.5 * (t * np.sqrt(np.maximum(R2 - t * t, 0.0)) + R2 * np.arcsin(np.clip(t / R, -1.0, 1.0)))

    return np.sign(dx) * np.sign(dy) * (m * b + P(a) - P(m))


def _boxes(grid: CellGrid, x, y, reach):
    """Lower-left pixel index of each grain's box and the common box size K (pixels a side)."""
    h = grid.h_m
    i0 = np.floor((x - reach - grid.x0_m) / h).astype(np.int64)
    j0 = np.floor((y - reach - grid.x0_m) / h).astype(np.int64)
    i1 = np.floor((x + reach - grid.x0_m) / h).astype(np.int64)
    j1 = np.floor((y + reach - grid.x0_m) / h).astype(np.int64)
    K = int(max((i1 - i0).max(), (j1 - j0).max())) + 1
    return i0, j0, K


def disc_coverage(grid: CellGrid, x_m, y_m, r_m) -> np.ndarray:
    """2D solid fraction per pixel: sum over discs of (disc area in pixel) / pixel area.

    Exact overlap (formula in the module docstring). Overlapping discs count twice, as in
    the project's solid-fraction convention (disc area in the cell / cell area).
    Returns an array of shape ``grid.shape`` indexed [j, i].
    """
    x, y, r = check_grains(x_m, y_m, r_m)
    check_covered(grid, x, y, r)
    n, h = grid.n, grid.h_m
    i0, j0, K = _boxes(grid, x, y, r)
    out = np.zeros(n * n)
    per = max(1, _CHUNK_PAIRS // ((K + 1) ** 2))
    k = np.arange(K + 1)
    for s in range(0, x.size, per):
        sl = slice(s, s + per)
        ex = grid.x0_m + (i0[sl, None] + k[None, :]) * h - x[sl, None]      # (N, K+1) x edges rel. centre
        ey = grid.x0_m + (j0[sl, None] + k[None, :]) * h - y[sl, None]
        R = r[sl, None, None]
        F = _signed_quadrant_area(ex[:, :, None], ey[:, None, :], R)       # (N, K+1 [x], K+1 [y])
        A = F[:, 1:, 1:] - F[:, :-1, 1:] - F[:, 1:, :-1] + F[:, :-1, :-1]  # (N, K [i], K [j])
        ii = i0[sl, None, None] + k[None, :K, None]
        jj = j0[sl, None, None] + k[None, None, :K]
        ok = (ii >= 0) & (ii < n) & (jj >= 0) & (jj < n) & (A > 0)
        out += np.bincount((jj * n + ii)[ok], weights=A[ok], minlength=n * n)
    return out.reshape(n, n) / (h * h)


def disc_blocked(grid: CellGrid, x_m, y_m, r_m, inflate_m: float) -> np.ndarray:
    """Pixels whose centre lies within (r_m + inflate_m) of some grain centre (boolean, [j, i]).

    With ``inflate_m`` the probe radius, these are the pixels where a probe disc centred
    there would touch a grain: the complement is where the probe's centre may go.
    """
    x, y, r = check_grains(x_m, y_m, r_m)
    check_covered(grid, x, y, r)
    n, h = grid.n, grid.h_m
    reach = r + float(inflate_m)
    i0, j0, K = _boxes(grid, x, y, reach)
    out = np.zeros(n * n, dtype=bool)
    per = max(1, _CHUNK_PAIRS // (K * K))
    k = np.arange(K)
    for s in range(0, x.size, per):
        sl = slice(s, s + per)
        ii = i0[sl, None, None] + k[None, :, None]
        jj = j0[sl, None, None] + k[None, None, :]
        cx = grid.x0_m + (ii + 0.5) * h - x[sl, None, None]
        cy = grid.x0_m + (jj + 0.5) * h - y[sl, None, None]
        hit = (cx * cx + cy * cy < (reach[sl, None, None]) ** 2) & (ii >= 0) & (ii < n) & (jj >= 0) & (jj < n)
        out[(jj * n + ii)[hit]] = True
    return out.reshape(n, n)


def smoothed_fraction(grid: CellGrid, fraction: np.ndarray, support: np.ndarray, sigma_m: float) -> np.ndarray:
    """Locally averaged solid fraction: Gaussian (std ``sigma_m`` [m]) normalised on ``support``.

    rho_bar = G * (rho 1_support) / G * 1_support, so points near the inlet or the rim are
    averaged over the cell only (no bias from the empty hole or the outside). NaN off the
    support.
    """
    sig = float(sigma_m) / grid.h_m
    num = ndimage.gaussian_filter(np.where(support, fraction, 0.0), sig, mode="constant", truncate=3.0)
    den = ndimage.gaussian_filter(support.astype(np.float64), sig, mode="constant", truncate=3.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = num / den
    out[~support] = np.nan
    return out
