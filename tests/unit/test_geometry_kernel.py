"""The C kernel of disc_cell_overlaps (coupling/_overlaps.c) against the numpy form it replaced
(geometry.USE_KERNEL = False): the same grains, cells and areas, to the bit where numpy's
arctan2 is the C library's (CPUs without AVX-512, where numpy has no vector loop for it),
and within a few ulps of the disc area elsewhere; for discs of one to hundreds of cells, on
and off the grid's edges. Fixed seeds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coupling import geometry
from coupling.grid import CellGrid


def _numpy_arctan2_is_libm() -> bool:
    rng = np.random.default_rng(11)
    t = rng.uniform(-1.0, 1.0, 4000)
    s = np.abs(rng.uniform(-1.0, 1.0, 4000))
    return all(float(a) == math.atan2(float(u), float(v)) for a, u, v in zip(np.arctan2(t, s), t, s))


def _both(grid, x, y, r):
    geometry.USE_KERNEL = True
    try:
        got = geometry.disc_cell_overlaps(grid, x, y, r)
    finally:
        geometry.USE_KERNEL = False
    try:
        want = geometry.disc_cell_overlaps(grid, x, y, r)
    finally:
        geometry.USE_KERNEL = True
    return got, want


CASES = {
    # grains of the paper's sizes on the 1 mm grid (stencils of 1-3 cells), some across the edges
    "grains": (0.001, 2000, 3.2e-4, 6.5e-4, 0.05),
    # the measure raster's 0.25 mm pixels: stencils up to 7 cells
    "raster": (0.00025, 1500, 3.2e-4, 6.5e-4, 0.02),
    # large discs: stencils of tens of cells
    "large": (0.001, 200, 2e-3, 2e-2, 0.05),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_kernel_gives_the_numpy_overlaps(name):
    h, n_discs, r_lo, r_hi, half = CASES[name]
    grid = CellGrid(r_in_m=0.003, r_out_m=half - 4 * h, h_m=h, margin_m=2 * h)
    rng = np.random.default_rng(5)
    edge = grid.x0_m + grid.n * grid.h_m
    x = rng.uniform(grid.x0_m - r_hi, edge + r_hi, n_discs)    # some outside the grid, partly or wholly
    y = rng.uniform(grid.x0_m - r_hi, edge + r_hi, n_discs)
    r = rng.uniform(r_lo, r_hi, n_discs)
    got, want = _both(grid, x, y, r)
    assert len(got) == len(want) and len(got) >= 2
    exact = _numpy_arctan2_is_libm()
    for g, w in zip(got, want):
        assert np.array_equal(g.grains, w.grains)
        assert np.array_equal(g.cells, w.cells)
        assert g.areas.shape == w.areas.shape
        if exact:
            assert np.array_equal(g.areas, w.areas)
        else:          # numpy's vector arctan2: its own last bits
            scale = (np.pi * r[g.grains] ** 2)[:, None, None]
            assert np.all(np.abs(g.areas - w.areas) <= 8 * np.finfo(float).eps * scale)


def test_kernel_areas_sum_to_the_disc_inside_the_grid():
    """The areas of a disc inside the grid sum to pi r^2 (to round-off), and the part of a
    disc beyond the grid's edge is left out (its cells point to the dummy slot)."""
    grid = CellGrid(r_in_m=0.003, r_out_m=0.02, h_m=0.001, margin_m=0.002)
    edge_lo = grid.x0_m
    x = np.array([0.0013, 0.0, edge_lo])         # inside; a large one inside; centred on the edge
    y = np.array([-0.0021, 0.0, 0.0])
    r = np.array([6.4e-4, 0.0105, 0.003])
    total = np.zeros(3)
    for ov in geometry.disc_cell_overlaps(grid, x, y, r):
        keep = ov.cells < grid.n * grid.n
        np.add.at(total, np.broadcast_to(ov.grains[:, None, None], ov.cells.shape)[keep], ov.areas[keep])
    assert total[0] == pytest.approx(np.pi * r[0] ** 2, rel=1e-12)
    assert total[1] == pytest.approx(np.pi * r[1] ** 2, rel=1e-12)
    assert total[2] == pytest.approx(0.5 * np.pi * r[2] ** 2, rel=1e-12)     # half beyond the edge


def test_kernel_refuses_bad_arrays():
    from coupling import _overlaps
    x = np.zeros(3)
    sel = np.array([0, 5], dtype=np.int64)
    si = sj = np.zeros(2, dtype=np.int64)
    areas, cells = np.empty(8), np.empty(8, dtype=np.int64)
    with pytest.raises(IndexError, match="sel"):
        _overlaps.group(x, x, x + 1e-3, sel, si, sj, 2, 0.0, 1e-3, 10, areas, cells)
    with pytest.raises(ValueError, match="inconsistent sizes"):
        _overlaps.group(x, x, x + 1e-3, sel[:1], si, sj, 2, 0.0, 1e-3, 10, areas, cells)
    with pytest.raises(TypeError, match="float64"):
        _overlaps.group(x.astype(np.float32), x, x, sel, si, sj, 2, 0.0, 1e-3, 10, areas, cells)


def test_a_missing_or_stale_kernel_is_one_named_error(monkeypatch):
    """Without the built kernel (or with one older than _overlaps.c, in a checkout) the
    overlaps say so in one line that names the command to run, instead of a traceback."""
    import os
    from pathlib import Path

    from coupling.resources import ResourceMissing
    grid = CellGrid(r_in_m=0.003, r_out_m=0.02, h_m=0.001, margin_m=0.002)
    one = (np.zeros(1), np.zeros(1), np.full(1, 6e-4))
    lib = Path(geometry._overlaps.__file__)
    monkeypatch.setattr(geometry, "_kernel_checked", False)
    monkeypatch.setattr(geometry, "_overlaps", None)
    with pytest.raises(ResourceMissing, match=r"not built: run 'pip install -e \.'"):
        geometry.disc_cell_overlaps(grid, *one)
    monkeypatch.undo()
    src = lib.with_name("_overlaps.c")
    if not src.is_file():
        pytest.skip("an installed package: no source beside the extension")
    st = src.stat()
    monkeypatch.setattr(geometry, "_kernel_checked", False)
    try:
        os.utime(src, (st.st_atime, lib.stat().st_mtime + 10.0))
        with pytest.raises(ResourceMissing, match=r"older than _overlaps\.c"):
            geometry.disc_cell_overlaps(grid, *one)
    finally:
        os.utime(src, (st.st_atime, st.st_mtime))
