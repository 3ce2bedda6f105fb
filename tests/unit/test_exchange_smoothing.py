"""Smoothing of the deposited sums and the carrier velocity of the gas equation."""

import numpy as np
import pytest

from coupling.exchange import carrier_velocity, deposit_sums, fields_from_sums, smooth_sums
from coupling.grid import CellGrid
from coupling.pressure import InvalidInputError


def _grains(seed=4, n=400, r_out=0.02):
    rng = np.random.default_rng(seed)
    rr = rng.uniform(0.004, r_out - 0.002, n)
    th = rng.uniform(0, 2 * np.pi, n)
    return rr * np.cos(th), rr * np.sin(th), rng.uniform(3e-4, 6e-4, n), rng.normal(0, 0.1, n), rng.normal(0, 0.1, n)


def test_smoothing_keeps_solid_area_and_momentum_exactly():
    # margin: the smoothed solid must not reach the grid edge (3 passes spread 3 cells)
    grid = CellGrid(r_in_m=0.003, r_out_m=0.02, h_m=1e-3, margin_m=4e-3)
    x, y, r, vx, vy = _grains()
    sums = deposit_sums(grid, x, y, r, vx, vy)
    for passes in (1, 3):
        smoothed = smooth_sums(grid, *sums, passes=passes)
        for a, b in zip(sums, smoothed):
            assert abs(b.sum() - a.sum()) <= 1e-12 * np.abs(a).sum()
        # smoother: the cell-to-cell variation of the solid area drops
        a0 = sums[0].reshape(grid.shape)
        a1 = smoothed[0].reshape(grid.shape)
        assert np.abs(np.diff(a1, axis=1)).sum() < 0.7 * np.abs(np.diff(a0, axis=1)).sum()
    assert all(np.array_equal(a, b) for a, b in zip(sums, smooth_sums(grid, *sums, passes=0)))
    with pytest.raises(InvalidInputError, match="passes"):
        smooth_sums(grid, *sums, passes=-1)


def test_uniform_velocity_survives_smoothing():
    """A bed moving as a whole keeps its velocity where it has solid (momentum and area are
    smoothed alike)."""
    grid = CellGrid(r_in_m=0.003, r_out_m=0.02, h_m=1e-3)
    x, y, r, _, _ = _grains()
    sums = deposit_sums(grid, x, y, r, np.full(x.size, 0.3), np.full(x.size, -0.1))
    rho, ux, uy = fields_from_sums(grid, *smooth_sums(grid, *sums, passes=2))
    has = rho > 1e-9
    np.testing.assert_allclose(ux[has], 0.3, rtol=1e-12)
    np.testing.assert_allclose(uy[has], -0.1, rtol=1e-12)


def test_carrier_velocity_vanishes_without_a_medium():
    grid = CellGrid(r_in_m=0.003, r_out_m=0.02, h_m=1e-3)
    rho = np.zeros(grid.shape)
    X, _ = grid.centres()
    rho[X > 0] = 0.75                      # a dense half and an empty half
    rho[np.abs(X) < 2e-3] = 0.1875         # a strip at half the cutoff
    u = np.ones(grid.shape)
    ux, uy = carrier_velocity(grid, rho, u, 2 * u, rho_cut_2d=0.375)
    act = grid.active_mask() & (grid.radius() < 0.015)   # away from cut cells
    assert np.all(ux[act & (X > 2e-3)] == 1.0) and np.all(uy[act & (X > 2e-3)] == 2.0)
    assert np.all(ux[act & (X < -2e-3)] == 0.0)
    np.testing.assert_allclose(ux[act & (np.abs(X) < 2e-3)], 0.5)
