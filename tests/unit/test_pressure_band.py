"""A rank's band of grid rows (coupling/pressure/band.py) assembles exactly the rows of the
whole grid's matrices: the same CSR rows, diagonals, boundary vectors and cut-face flows, to
the bit, for blocks that start and end inside a grid row, at the inlet and at the rim."""

import numpy as np
import pytest

from coupling.geometry import domain_area_fraction
from coupling.grid import CellGrid
from coupling.pressure import GasParams, PressureSolver, SolverParams
from coupling.pressure.band import make_band


@pytest.fixture(scope="module")
def setup():
    grid = CellGrid(r_in_m=0.003, r_out_m=0.03, h_m=1e-3)
    solver = PressureSolver(grid, GasParams(overpressure_pa=2000.0), SolverParams())
    rng = np.random.default_rng(3)
    frac = domain_area_fraction(grid)
    rho = (0.6 + 0.3 * rng.random(grid.shape)) * frac
    ux = rng.normal(size=grid.shape) * 0.1
    uy = rng.normal(size=grid.shape) * 0.1
    P = solver.initial_pressure() + rng.random(grid.shape) * 100.0
    return grid, solver, rho, ux, uy, P


def _band(solver, lo, hi):
    geo, n = solver.geometry, solver.grid.n
    whole = solver._whole
    a, b = int(solver._indptr[lo]), int(solver._indptr[hi])
    xflat = whole.xflat
    yflat = whole.yflat
    cuts = [(c.name, c.faces, c.p_b) for c in whole.cuts]
    return make_band(geo, n, lo, hi, xflat, yflat, solver._gather[a:b], cuts), a, b


@pytest.mark.parametrize("part", [(0.0, 0.3), (0.3, 0.55), (0.55, 1.0), (0.01, 0.99)])
def test_band_rows_equal_the_whole_assembly(setup, part):
    grid, solver, rho, ux, uy, P = setup
    m = solver.geometry.n_unknowns
    lo, hi = int(part[0] * m) + 1 if part[0] else 0, int(part[1] * m) - 1 if part[1] < 1 else m
    band, a, b = _band(solver, lo, hi)
    whole = solver._whole
    assert band.j1 - band.j0 < grid.n or (lo, hi) == (0, m)
    phi_w, kappa_w = solver._coefficients(rho, whole)
    phi_b, kappa_b = solver._coefficients(rho, band)
    assert np.array_equal(phi_b, phi_w[band.j0:band.j1]) and np.array_equal(kappa_b, kappa_w[band.j0:band.j1])
    ent_w, diag_w, g_w, cut_w = solver._diffusion(kappa_w, whole)
    ent_b, diag_b, g_b, cut_b = solver._diffusion(kappa_b, band)
    assert np.array_equal(solver._assemble(ent_b, band), solver._assemble(ent_w, whole)[a:b])
    assert np.array_equal(diag_b, diag_w[lo:hi]) and np.array_equal(g_b, g_w[lo:hi])
    entc_w, dc_w, c_w, cutc_w = solver._advection(phi_w, ux, uy, whole)
    entc_b, dc_b, c_b, cutc_b = solver._advection(phi_b, band.slab(ux), band.slab(uy), band)
    assert np.array_equal(solver._assemble(entc_b, band), solver._assemble(entc_w, whole)[a:b])
    assert np.array_equal(dc_b, dc_w[lo:hi]) and np.array_equal(c_b, c_w[lo:hi])
    # the band's cut faces are the whole's whose cell is one of its own unknowns
    for k, cut in enumerate(band.cuts):
        sel = (whole.cuts[k].faces.unknown >= lo) & (whole.cuts[k].faces.unknown < hi)
        assert cut.name == whole.cuts[k].name
        assert np.array_equal(cut_b[k], cut_w[k][sel])
        assert np.array_equal(cutc_b[k][0], cutc_w[k][0][sel]) and np.array_equal(cutc_b[k][1], cutc_w[k][1][sel])
        assert np.array_equal(P[band.j0:band.j1].ravel()[cut.faces.cell], P.ravel()[whole.cuts[k].faces.cell[sel]])
    assert np.array_equal(band.cells + band.j0 * grid.n, solver.geometry.cell_of_unknown[lo:hi])


def test_bands_cover_the_cut_faces_once(setup):
    """Blocks that split the unknowns hold every cut face exactly once: the flows they sum are
    the whole's."""
    grid, solver, rho, ux, uy, P = setup
    m = solver.geometry.n_unknowns
    edges = [0, m // 3, m // 2 + 7, m]
    counts = [0 for _ in solver._whole.cuts]
    for lo, hi in zip(edges[:-1], edges[1:]):
        band, _, _ = _band(solver, lo, hi)
        for k, cut in enumerate(band.cuts):
            counts[k] += cut.faces.cell.size
    assert counts == [c.faces.cell.size for c in solver._whole.cuts] and min(counts) > 0


def test_make_band_refuses_an_empty_block(setup):
    _, solver, *_ = setup
    with pytest.raises(ValueError, match="lo < hi"):
        _band(solver, 5, 5)
