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


def test_confined_smoothing_is_the_same_kernel_inside_and_keeps_solid_in_the_layer():
    """With a domain the pass is the same [1 2 1]/4 kernel away from its edge, conserves
    every sum exactly, and puts nothing into the inlet hole or beyond the rim (issue 14,
    item 4); the unconfined kernel does."""
    from coupling.geometry import domain_area_fraction
    grid = CellGrid(r_in_m=0.003, r_out_m=0.02, h_m=1e-3, margin_m=4e-3)
    x, y, r, vx, vy = _grains()
    sums = deposit_sums(grid, x, y, r, vx, vy)
    rng = np.random.default_rng(7)                 # grains touching both circles too
    rr = np.concatenate([rng.uniform(0.0036, 0.0044, 40), rng.uniform(0.0185, 0.0194, 80)])
    th = rng.uniform(0, 2 * np.pi, rr.size)
    sums = deposit_sums(grid, np.concatenate([x, rr * np.cos(th)]), np.concatenate([y, rr * np.sin(th)]),
                        np.concatenate([r, np.full(rr.size, 5e-4)]), np.concatenate([vx, np.zeros(rr.size)]),
                        np.concatenate([vy, np.zeros(rr.size)]))
    frac = domain_area_fraction(grid)
    dom = frac > 0
    everywhere = np.ones(grid.shape, bool)
    for passes in (1, 3):
        free = smooth_sums(grid, *sums, passes=passes)
        same = smooth_sums(grid, *sums, passes=passes, domain=everywhere)
        for a, b in zip(free, same):             # all faces open: the convolution (edge aside)
            np.testing.assert_allclose(b.reshape(grid.shape)[passes:-passes, passes:-passes],
                                       a.reshape(grid.shape)[passes:-passes, passes:-passes], rtol=0, atol=1e-15)
        conf = smooth_sums(grid, *sums, passes=passes, domain=frac)
        for a, b in zip(sums, conf):
            assert abs(b.sum() - a.sum()) <= 1e-12 * np.abs(a).sum()
        outside_before = np.abs(sums[0].reshape(grid.shape)[~dom]).sum()
        assert np.abs(conf[0].reshape(grid.shape)[~dom]).sum() <= outside_before * (1 + 1e-12)
        assert np.abs(free[0].reshape(grid.shape)[~dom]).sum() > 1.5 * outside_before
    # a uniform bed (solid area f * rho * h^2 in every cell) stays uniform up to the circles
    uni = (0.7 * frac * grid.cell_area_m2).ravel()
    (u3,) = smooth_sums(grid, uni, passes=3, domain=frac)
    np.testing.assert_allclose(u3, uni, rtol=1e-12, atol=1e-20)
    (p3,) = smooth_sums(grid, uni, passes=3)
    cut = (frac > 0) & (frac < 1)
    assert np.abs(p3 - uni).reshape(grid.shape)[cut].max() > 0.05 * 0.7 * grid.cell_area_m2
    with pytest.raises(InvalidInputError, match="domain"):
        smooth_sums(grid, *sums, passes=1, domain=np.ones((3, 3), bool))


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
