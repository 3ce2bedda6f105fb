"""The paper's regions on rasters, as pure functions of boolean/float arrays on a CellGrid.

Connectivity is 4-neighbour (pixels sharing an edge) everywhere: a diagonal touch of two
pixels is not a passage. Radii of a region are the extreme pixel-centre radii: for a region
whose boundary spans many pixels the extreme lattice point lies much closer to the boundary
than h (a half-pixel "correction" measurably overshoots; see docs/measures.md).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy import ndimage

from coupling.grid import CellGrid

_FOUR = ndimage.generate_binary_structure(2, 1)


def disk_footprint(radius_px: float) -> np.ndarray:
    """Boolean disc of pixel offsets with |offset| <= radius_px (structuring element)."""
    k = int(np.floor(radius_px))
    o = np.arange(-k, k + 1)
    return (o[:, None] ** 2 + o[None, :] ** 2) <= radius_px ** 2 + 1e-9


def _box(mask: np.ndarray, margin: int) -> tuple[slice, slice] | None:
    """The bounding box of ``mask``'s True pixels grown by ``margin`` (clipped), or None."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask.any(axis=0))
    return (slice(max(rows[0] - margin, 0), min(rows[-1] + margin + 1, mask.shape[0])),
            slice(max(cols[0] - margin, 0), min(cols[-1] + margin + 1, mask.shape[1])))


def dilate(mask: np.ndarray, structure: np.ndarray) -> np.ndarray:
    """``ndimage.binary_dilation(mask, structure)``, computed on the bounding box of the mask
    only (the same pixels: a dilation reaches no farther than the structure's half-width). The
    regions of a run are small against the measure raster (3 614^2 pixels at full scale):
    the whole-raster dilations were most of a snapshot's measuring time (issue 11)."""
    half = max(structure.shape) // 2 + 1
    box = _box(mask, half)
    out = np.zeros_like(mask, dtype=bool)
    if box is not None:
        out[box] = ndimage.binary_dilation(mask[box], structure=structure)
    return out


def fill_holes(mask: np.ndarray) -> np.ndarray:
    """``ndimage.binary_fill_holes(mask, _FOUR)`` on the mask's bounding box grown by one
    pixel: the same pixels (a background pixel of that box is outside every hole exactly
    when it is 4-connected to the box's border, which is all background and joins the
    background beyond the box)."""
    box = _box(mask, 1)
    out = np.zeros_like(mask, dtype=bool)
    if box is not None:
        out[box] = ndimage.binary_fill_holes(mask[box], structure=_FOUR)
    return out


def components_touching(mask: np.ndarray, seed: np.ndarray) -> np.ndarray:
    """Union of the 4-connected components of ``mask`` that contain a pixel of ``seed``."""
    lab, _ = ndimage.label(mask, structure=_FOUR)
    ids = np.unique(lab[seed & mask])
    ids = ids[ids > 0]
    return np.isin(lab, ids) if ids.size else np.zeros_like(mask)


def empty_region(grid: CellGrid, blocked: np.ndarray, probe_radius_m: float) -> tuple[np.ndarray, bool]:
    """Empty region connected to the inlet, and whether it reaches the rim (breakthrough).

    ``blocked``: pixels where a probe centre would touch a grain (see raster.disc_blocked).
    The probe must lie wholly inside the cell (centre at r <= r_out - probe radius): the
    region may not connect to itself around the outside of the rim, which would sweep in
    the ragged gaps along the whole rim after a breakthrough. The probe centres reachable
    from the inlet hole are the connected components of the free pixels seeded in the hole;
    the empty region is the set swept by the probe disc over them (binary dilation by the
    probe radius, a whole number of pixels), plus the hole itself. Breakthrough (regime 4):
    a reachable probe centre lies in the outermost allowed pixel ring, i.e. the probe
    touches the rim.
    """
    # the whole raster at once: empty_region_grown's first window already covers it
    empty, breakthrough, _, _ = empty_region_grown(grid, lambda window: blocked, probe_radius_m, grid.n)
    return empty, breakthrough


def empty_region_grown(grid: CellGrid, blocked_in: Callable[[tuple[int, int, int, int] | None], np.ndarray],
                       probe_radius_m: float, half_px: int
                       ) -> tuple[np.ndarray, bool, int, tuple[slice, slice]]:
    """``empty_region(grid, blocked_in(None), probe_radius_m)``, the same pixels, found on a
    square window about the axis that grows until the probe centres reachable from the inlet
    do not touch its border: a snapshot then costs what its cavity covers, not the whole
    cell (the whole-raster grain stamping and labelling were most of a full-scale snapshot's
    measuring time on the run's thread, issue 11).

    ``blocked_in(window)``: raster.disc_blocked on the window (j0, j1, i0, i1), or on the
    whole raster for None. ``half_px``: the window's first half width [pixels] (at least
    the inlet's). Returns (empty, breakthrough, the half width that sufficed: the next
    snapshot's start, a box (row and column slices) outside which ``empty`` is False: the
    last window grown by the probe's footprint and two pixels, for measures on it that
    need not scan the whole raster). Why it is exact: the component of the free pixels that
    holds the inlet can leave the window only through a free pixel on its border that
    belongs to it, and a window that meets the raster's edge has no border there.
    """
    n, h = grid.n, grid.h_m
    R = grid.radius()
    r_lim = grid.r_out_m - probe_radius_m
    c = n // 2
    half = max(int(half_px), int(np.ceil(grid.r_in_m / h)) + 2)
    while True:
        j0, j1, i0, i1 = max(0, c - half), min(n, c + half), max(0, c - half), min(n, c + half)
        whole = (j0, j1, i0, i1) == (0, n, 0, n)
        r = R[j0:j1, i0:i1]
        free = ~blocked_in(None if whole else (j0, j1, i0, i1)) & (r <= r_lim)
        reach = components_touching(free, r < grid.r_in_m)
        leaves = ((j0 > 0 and reach[0, :].any()) or (j1 < n and reach[-1, :].any())
                  or (i0 > 0 and reach[:, 0].any()) or (i1 < n and reach[:, -1].any()))
        if whole or not leaves:
            break
        half *= 2
    breakthrough = bool((reach & (r > r_lim - h)).any())
    # The probe's footprint about the reachable centres, dilated on the window grown by the
    # footprint's half-width and 2 pixels (a dilation reaches no farther: the pixels of the
    # whole raster's dilation), and the hole (inside the first window already); the whole
    # raster was scanned and dilated here before (issue 11).
    disk = disk_footprint(probe_radius_m / h)
    g = disk.shape[0] // 2 + 2
    box = (slice(max(0, j0 - g), min(n, j1 + g)), slice(max(0, i0 - g), min(n, i1 + g)))
    sub = np.zeros((box[0].stop - box[0].start, box[1].stop - box[1].start), dtype=bool)
    sub[j0 - box[0].start:j1 - box[0].start, i0 - box[1].start:i1 - box[1].start] = reach
    if sub.any():
        sub = ndimage.binary_dilation(sub, structure=disk)
    sub |= R[box] < grid.r_in_m
    empty = np.zeros((n, n), dtype=bool)
    empty[box] = sub
    return empty, breakthrough, half, box


def boundary_radii(grid: CellGrid, region: np.ndarray, box: tuple[slice, slice] | None = None
                   ) -> tuple[float, float]:
    """(r_min, r_max) of the outer boundary of ``region`` (holes filled), clipped to the rim.

    r_max: largest centre radius inside; r_min: smallest centre radius of the pixels just
    outside (4-neighbours), i.e. the radius of the largest centred disc inside the region.
    ``box``: row and column slices outside which ``region`` is False and at least two pixels
    from its True pixels (or at the raster's edge), e.g. empty_region_grown's: the same
    values, computed on the box alone (default: the region's bounding box grown by two).
    """
    if box is None:
        box = _box(region, 2)
        if box is None:
            return float("nan"), float("nan")
    # the hole filling and the one-pixel dilation below reach at most one pixel beyond the
    # region's bounding box: on a box two pixels larger they give the whole raster's pixels
    region = region[box]
    r = grid.radius()[box]
    filled = fill_holes(region)
    inside = filled & (r <= grid.r_out_m)
    if not inside.any():
        return float("nan"), float("nan")
    r_max = min(float(r[inside].max()), grid.r_out_m)
    outside_edge = dilate(filled, _FOUR) & ~filled
    r_min = float(r[outside_edge].min()) if outside_edge.any() else grid.r_out_m
    return max(r_min, 0.0), r_max


def central_zone(grid: CellGrid, rho_bar: np.ndarray, porosity_threshold: float) -> np.ndarray:
    """Zone connected to the inlet through points of averaged porosity 1 - rho_bar > threshold."""
    r = grid.radius()
    hole = r < grid.r_in_m
    loose = hole | (np.nan_to_num(1.0 - rho_bar, nan=0.0) > porosity_threshold)
    loose &= r <= grid.r_out_m
    return components_touching(loose, hole)


def outer_radius(grid: CellGrid, region: np.ndarray) -> float:
    r = grid.radius()
    sel = region & (r <= grid.r_out_m)
    return min(float(r[sel].max()), grid.r_out_m) if sel.any() else float("nan")


def decompaction_pockets(grid: CellGrid, rho_bar: np.ndarray, rho_bar0: np.ndarray | None, central: np.ndarray,
                         fraction_threshold: float, min_area_m2: float) -> np.ndarray:
    """Pockets with averaged solid fraction below the threshold, not connected to the central zone.

    Points already below the threshold initially (the packing's ragged edge at the rim and
    the inlet) are not decompacted and are excluded; so are pockets smaller than min_area_m2.
    """
    r = grid.radius()
    low = (np.nan_to_num(rho_bar, nan=1.0) < fraction_threshold) & (r >= grid.r_in_m) & (r <= grid.r_out_m)
    if rho_bar0 is not None:
        low &= np.nan_to_num(rho_bar0, nan=0.0) >= fraction_threshold
    low &= ~dilate(central, _FOUR)
    lab, nlab = ndimage.label(low, structure=_FOUR)
    if nlab == 0:
        return low
    sizes = np.bincount(lab.ravel(), minlength=nlab + 1) * grid.cell_area_m2
    big = sizes >= min_area_m2
    big[0] = False
    return big[lab]


def inner_radius(grid: CellGrid, region: np.ndarray) -> float:
    r = grid.radius()
    return float(r[region].min()) if region.any() else float("nan")


def compacted_region(rho_bar: np.ndarray, rho_bar0: np.ndarray, rel: float, min_initial: float) -> np.ndarray:
    """Points where the averaged solid fraction rose by more than ``rel`` of the initial one."""
    a = np.nan_to_num(rho_bar, nan=0.0)
    a0 = np.nan_to_num(rho_bar0, nan=0.0)
    return (a0 >= min_initial) & (a > (1.0 + rel) * a0)


def front_zone(grid: CellGrid, compacted: np.ndarray, central: np.ndarray, reach_m: float) -> np.ndarray:
    """The compacted zone that grows from the centre: the connected components of
    ``compacted`` that come within ``reach_m`` of the central zone. Smoothing leaves a band
    of about 1.5 smoothing lengths between the emptied zone and the first compacted pixel,
    so reach_m must exceed that; isolated specks further out are dropped."""
    if not central.any() or not compacted.any():
        return np.zeros_like(compacted)
    # The distance to the central zone on a window around it only (the zone is small, the
    # raster 1800 x 1800 pixels at full scale: 0.2 s of the measures for the whole one): the
    # window holds every central pixel and a margin wider than reach_m, so inside it the
    # distances are the whole raster's (to the bit: the same exact transform of the same
    # nearest pixels) and outside it every pixel is farther than reach_m.
    jj, ii = np.nonzero(central)
    pad = int(np.ceil(reach_m / grid.h_m)) + 2
    j0, i0 = max(int(jj.min()) - pad, 0), max(int(ii.min()) - pad, 0)
    j1, i1 = min(int(jj.max()) + pad + 1, central.shape[0]), min(int(ii.max()) + pad + 1, central.shape[1])
    near = np.zeros_like(central)
    near[j0:j1, i0:i1] = ndimage.distance_transform_edt(~central[j0:j1, i0:i1]) * grid.h_m <= reach_m
    return components_touching(compacted, near)


def front_outline(grid: CellGrid, front: np.ndarray) -> list[np.ndarray]:
    """Outline(s) of the compacted front: the outer boundary of ``front`` with holes filled.

    Closed polylines in metres, each an (N, 2) array of (x, y), longest first; traced at
    level 1/2 of the filled mask by contourpy (marching squares).
    """
    import contourpy

    if not front.any():
        return []
    filled = fill_holes(front | (grid.radius() < grid.r_in_m))
    gen = contourpy.contour_generator(grid.xc, grid.yc, filled.astype(np.float64), line_type="Separate")
    lines = [np.asarray(l) for l in gen.lines(0.5)]
    lines.sort(key=lambda l: -len(l))
    return lines
