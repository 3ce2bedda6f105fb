"""Grain <-> grid exchange: exact overlaps, area conservation, velocities, drag (paper eq. 4)."""

import math

import numpy as np
import pytest

from coupling import exchange
from coupling.grid import CellGrid
from coupling.pressure import InvalidInputError
from coupling.geometry import disc_cell_overlaps

H = 1e-3
GRID = CellGrid(r_in_m=0.003, r_out_m=0.02, h_m=H)      # 42 x 42 cells of 1 mm, origin a corner


def cell_areas(x, y, r):
    out = np.zeros(GRID.n * GRID.n + 1)
    for o in disc_cell_overlaps(GRID, np.atleast_1d(x), np.atleast_1d(y), np.atleast_1d(r)):
        np.add.at(out, o.cells.ravel(), o.areas.ravel())
    return out[:-1].reshape(GRID.shape)


def segment_area(r, d):
    """Area of the part of a disc of radius r beyond a chord at distance d from the centre."""
    return r * r * math.acos(d / r) - d * math.sqrt(r * r - d * d)


def test_disc_on_a_corner_splits_in_quarters():
    a = cell_areas(0.0, 0.0, 0.4e-3)             # origin is a cell corner
    nz = a[a > 0]
    assert nz.size == 4
    assert np.allclose(nz, math.pi * 0.4e-3 ** 2 / 4, rtol=1e-13, atol=0)


def test_disc_cut_by_one_edge_matches_circular_segment():
    r, d = 0.45e-3, 0.2e-3
    a = cell_areas(0.5e-3, -d, r)        # centre in cell (y in [-1,0]mm), 0.2 mm below the edge y=0
    j0, i0 = GRID.cell_index(0.5e-3, -d)
    above = a[j0 + 1, i0]
    assert above == pytest.approx(segment_area(r, d), rel=1e-12)
    assert a[j0, i0] == pytest.approx(math.pi * r * r - segment_area(r, d), rel=1e-12)


def test_disc_on_two_edges_matches_brute_force():
    rng = np.random.default_rng(3)
    for _ in range(5):
        x, y = rng.uniform(-3e-3, 3e-3, 2)
        r = rng.uniform(0.3e-3, 1.6e-3)
        a = cell_areas(x, y, r)
        # brute force on a fine sub-grid of each touched cell
        m = 400
        s = (np.arange(m) + 0.5) / m
        for j, i in zip(*np.nonzero(a)):
            Xs, Ys = np.meshgrid(GRID.edges[i] + s * H, GRID.edges[j] + s * H)
            est = np.mean((Xs - x) ** 2 + (Ys - y) ** 2 <= r * r) * H * H
            assert abs(a[j, i] - est) < 3e-3 * H * H
        assert a.sum() == pytest.approx(math.pi * r * r, rel=1e-13)


def test_area_conserved_exactly_and_clipped_at_the_grid_edge():
    rng = np.random.default_rng(7)
    n = 5000
    half = GRID.half_width_m
    x = rng.uniform(-0.9 * half, 0.9 * half, n)
    y = rng.uniform(-0.9 * half, 0.9 * half, n)
    r = rng.uniform(0.33e-3, 0.67e-3, n)
    rho, ux, uy = exchange.deposit(GRID, x, y, r, np.zeros(n), np.zeros(n))
    assert rho.min() >= 0.0
    total = rho.sum() * GRID.cell_area_m2
    assert total == pytest.approx(np.sum(math.pi * r * r), rel=1e-13)
    # One disc centred ON the right grid edge: exactly half of it is inside the grid.
    r1 = 0.7e-3
    rho1, _, _ = exchange.deposit(GRID, [half], [0.00123], [r1], [0.0], [0.0])
    assert rho1.sum() * GRID.cell_area_m2 == pytest.approx(0.5 * math.pi * r1 * r1, rel=1e-13)
    # Discs with several stencil sizes (r from 0.1 h to 3 h) in one call.
    r2 = np.array([0.1e-3, 0.5e-3, 1.2e-3, 3.0e-3])
    rho2, _, _ = exchange.deposit(GRID, [0.0, 5e-3, -4e-3, 8e-3], [1e-3, -6e-3, 2e-3, 8e-3], r2,
                                  np.zeros(4), np.zeros(4))
    assert rho2.sum() * GRID.cell_area_m2 == pytest.approx(np.sum(math.pi * r2 * r2), rel=1e-13)


def test_velocity_is_the_area_weighted_mean_of_the_solid():
    # Two discs inside the same cell, areas 1:4, velocities 1 and 6 -> mean 5.
    x = [0.3e-3, 0.65e-3]
    y = [0.5e-3, 0.5e-3]
    r = [0.1e-3, 0.2e-3]
    rho, ux, uy = exchange.deposit(GRID, x, y, r, [1.0, 6.0], [-2.0, -2.0])
    j, i = GRID.cell_index(0.5e-3, 0.5e-3)
    assert ux[j, i] == pytest.approx(5.0, rel=1e-12)
    assert uy[j, i] == pytest.approx(-2.0, rel=1e-12)
    assert np.count_nonzero(ux) == 1 and np.count_nonzero(rho) == 1


def lattice_bed(grid, x_range, y_range, r_cells=0.4):
    """One disc centred in each cell of a rectangle: rho_2d = pi 0.4^2 = 0.50 in every cell."""
    X, Y = grid.centres()
    m = (X > x_range[0]) & (X < x_range[1]) & (Y > y_range[0]) & (Y < y_range[1])
    n = int(m.sum())
    return X[m], Y[m], np.full(n, r_cells * grid.h_m)


def test_total_drag_on_uniform_bed_is_pressure_drop_times_cross_section():
    grid = CellGrid(r_in_m=0.003, r_out_m=0.05, h_m=1e-3)
    gap = 1e-3
    L, W = 0.03, 0.03
    # A 3 cm x 3 cm bed away from both circles (no cut face involved).
    x, y, r = lattice_bed(grid, (0.006, 0.036), (-0.015, 0.015))
    assert x.size == 30 * 30
    assert np.all(np.hypot(x, y) > 0.006) and np.all(np.hypot(x, y) < 0.045)
    rho, _, _ = exchange.deposit(grid, x, y, r, np.zeros(x.size), np.zeros(x.size))
    assert np.allclose(rho[rho > 0], math.pi * 0.4 ** 2, rtol=1e-12)
    G = 5e4                                   # Pa/m: 1.5 kPa over the 3 cm bed
    X, Y = grid.centres()
    P = 101325.0 + G * (0.04 - X)
    fx, fy = exchange.drag_forces(grid, P, rho, x, y, r, gap)
    dP, cross_section = G * L, gap * W
    assert fx.sum() == pytest.approx(dP * cross_section, rel=1e-12)
    assert abs(fy.sum()) < 1e-12 * dP * cross_section
    # per grain: -grad P d pi r^2 / rho_2d  (= G d h^2 here)
    assert np.allclose(fx, G * gap * H * H, rtol=1e-12)


def test_drag_random_bed_equals_force_on_the_mixture():
    # Random polydisperse grains over the whole grid, circles included. The overlap weights
    # make the drag the adjoint of the deposit, so exactly
    #   sum_i F_i = -d h^2 sum_c grad P_c f_c min(1, rho_eff_c / rho_min),  f_c = max(frac_c, 1/2),
    # i.e. -grad P times the bed volume wherever rho_eff >= rho_min.
    grid = CellGrid(r_in_m=0.003, r_out_m=0.03, h_m=2e-3)
    rng = np.random.default_rng(11)
    n = 20000
    x = rng.uniform(-0.03, 0.03, n)
    y = rng.uniform(-0.03, 0.03, n)
    r = rng.uniform(0.33e-3, 0.67e-3, n)
    rho, _, _ = exchange.deposit(grid, x, y, r, np.zeros(n), np.zeros(n))
    X, Y = grid.centres()
    P = 101325.0 + 300.0 * np.sin(X / 0.02) + 200.0 * Y / 0.03
    gap = 1e-3
    fx, fy = exchange.drag_forces(grid, P, rho, x, y, r, gap)
    gx, gy = exchange.cell_pressure_gradient(grid, P)
    from coupling.geometry import domain_area_fraction
    f = np.maximum(domain_area_fraction(grid), 0.5)
    w = f * np.minimum(1.0, exchange.effective_solid_fraction(grid, rho) / exchange.RHO_MIN_2D)
    assert fx.sum() == pytest.approx(-gap * grid.cell_area_m2 * np.sum(gx * w), rel=1e-12)
    assert fy.sum() == pytest.approx(-gap * grid.cell_area_m2 * np.sum(gy * w), rel=1e-12)


def test_single_grain_drag_formula_and_cutoff():
    # A lone grain: its cell has rho < rho_min, so the cutoff 0.375 sets the volume it stands for.
    grid = CellGrid(r_in_m=0.003, r_out_m=0.02, h_m=1e-3)
    x, y, r = [5.5e-3], [5.5e-3], [0.3e-3]
    rho, _, _ = exchange.deposit(grid, x, y, r, [0.0], [0.0])
    X, Y = grid.centres()
    P = 101325.0 - 1e4 * Y
    fx, fy = exchange.drag_forces(grid, P, rho, x, y, r, 1e-3)
    assert fy[0] == pytest.approx(1e4 * 1e-3 * math.pi * 0.3e-3 ** 2 / 0.375, rel=1e-12)
    assert abs(fx[0]) < 1e-15


def test_drag_without_cutoff_hands_the_grains_the_whole_pressure_force():
    """rho_min_2d = 0 (eq. 4 as the paper writes it, the case default): the grains of every
    cell with solid take exactly -grad P times the cell's bed volume, however loose the cell
    (momentum balance of the Darcy gas); a lone grain takes its whole cell's force."""
    grid = CellGrid(r_in_m=0.003, r_out_m=0.03, h_m=2e-3)
    rng = np.random.default_rng(12)
    n = 3000                                     # loose: most cells below rho_2D 0.375
    x = rng.uniform(-0.03, 0.03, n)
    y = rng.uniform(-0.03, 0.03, n)
    r = rng.uniform(0.33e-3, 0.67e-3, n)
    rho, _, _ = exchange.deposit(grid, x, y, r, np.zeros(n), np.zeros(n))
    assert np.mean((rho > 1e-3) & (rho < 0.375)) > 0.2
    X, Y = grid.centres()
    P = 101325.0 + 300.0 * np.sin(X / 0.02) + 200.0 * Y / 0.03
    gap = 1e-3
    fx, fy = exchange.drag_forces(grid, P, rho, x, y, r, gap, rho_min_2d=0.0)
    gx, gy = exchange.cell_pressure_gradient(grid, P)
    from coupling.geometry import domain_area_fraction
    f = np.maximum(domain_area_fraction(grid), 0.5)
    w = f * np.minimum(1.0, exchange.effective_solid_fraction(grid, rho) / exchange.RHO_FLOOR_2D)
    assert fx.sum() == pytest.approx(-gap * grid.cell_area_m2 * np.sum(gx * w), rel=1e-12)
    assert fy.sum() == pytest.approx(-gap * grid.cell_area_m2 * np.sum(gy * w), rel=1e-12)
    g1 = CellGrid(r_in_m=0.003, r_out_m=0.02, h_m=1e-3)
    rho1, _, _ = exchange.deposit(g1, [5.5e-3], [5.5e-3], [0.3e-3], [0.0], [0.0])
    X1, Y1 = g1.centres()
    f1x, f1y = exchange.drag_forces(g1, 101325.0 - 1e4 * Y1, rho1, [5.5e-3], [5.5e-3], [0.3e-3], 1e-3,
                                    rho_min_2d=0.0)
    assert f1y[0] == pytest.approx(1e4 * 1e-3 * 1e-3 ** 2, rel=1e-12)


def test_cell_gradient_exact_for_linear_field_across_cut_faces():
    # Fill inactive cells with the linear field evaluated ON the circle crossing points would be
    # needed for exactness there; with the field's own values in inactive cells the active cells
    # away from the circles are exact, and cut-face cells see the boundary value at theta h.
    grid = CellGrid(r_in_m=0.003, r_out_m=0.02, h_m=1e-3)
    X, Y = grid.centres()
    P = 1e5 + 300 * X / 1e-3 - 200 * Y / 1e-3
    gx, gy = exchange.cell_pressure_gradient(grid, P)
    from coupling.geometry import boundary_geometry
    geo = boundary_geometry(grid)
    touched = np.zeros(grid.n * grid.n, bool)
    for cf in (geo.inlet_faces, geo.rim_faces):
        touched[cf.cell] = True
        touched[cf.other] = True
    inner = geo.active.ravel() & ~touched
    assert np.allclose(gx.ravel()[inner], 3e5, rtol=1e-12)
    assert np.allclose(gy.ravel()[inner], -2e5, rtol=1e-12)


def test_gradient_near_the_inlet_converges_with_the_cut_faces():
    # Radial log profile P = a + b ln r between the circles; inactive cells hold the boundary
    # values (as the solver returns them). Error of the radial gradient in cut cells -> 0 with h.
    errs = []
    for h in (1e-3, 0.5e-3, 0.25e-3):
        grid = CellGrid(r_in_m=0.003, r_out_m=0.02, h_m=h)
        r = grid.radius()
        P = 1e5 + 1000 * np.log(np.clip(r, 0.003, 0.02) / 0.02) / math.log(0.003 / 0.02)
        gx, gy = exchange.cell_pressure_gradient(grid, P)
        X, Y = grid.centres()
        dPdr = 1000 / (r * math.log(0.003 / 0.02))
        from coupling.geometry import boundary_geometry
        cells = boundary_geometry(grid).inlet_faces.cell
        e = np.hypot(gx.ravel()[cells] - (dPdr * X / r).ravel()[cells],
                     gy.ravel()[cells] - (dPdr * Y / r).ravel()[cells]) / np.abs(dPdr.ravel()[cells])
        errs.append(float(np.max(e)))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    # Measured here: 2.2e-2, 7.8e-3, 2.0e-3 (relative); orders 1.5, 1.9.
    assert errs[-1] < 3e-3 and np.all(orders > 1.3), (errs, orders)


def test_overlaps_reused_give_identical_results():
    rng = np.random.default_rng(5)
    n = 300
    x, y = rng.uniform(-0.015, 0.015, (2, n))
    r = rng.uniform(0.3e-3, 0.7e-3, n)
    vx, vy = rng.normal(size=(2, n))
    ov = exchange.grain_overlaps(GRID, x, y, r)
    a = exchange.deposit(GRID, x, y, r, vx, vy)
    b = exchange.deposit(GRID, x, y, r, vx, vy, overlaps=ov)
    for u, v in zip(a, b):
        assert np.array_equal(u, v)
    P = 101325.0 + 100 * GRID.centres()[0] / 0.02
    f1 = exchange.drag_forces(GRID, P, a[0], x, y, r, 1e-3)
    f2 = exchange.drag_forces(GRID, P, a[0], x, y, r, 1e-3, overlaps=ov)
    assert np.array_equal(f1[0], f2[0]) and np.array_equal(f1[1], f2[1])
    with pytest.raises(InvalidInputError, match="overlaps were computed for 300 grains"):
        exchange.drag_forces(GRID, P, a[0], x[:10], y[:10], r[:10], 1e-3, overlaps=ov)


def test_deposit_sums_add_up_across_ranks():
    # What the driver does under MPI: each rank deposits its grains, the sums are added.
    rng = np.random.default_rng(9)
    n = 400
    x, y = rng.uniform(-0.015, 0.015, (2, n))
    r = rng.uniform(0.3e-3, 0.7e-3, n)
    vx, vy = rng.normal(size=(2, n))
    whole = exchange.deposit(GRID, x, y, r, vx, vy)
    s1 = exchange.deposit_sums(GRID, x[:150], y[:150], r[:150], vx[:150], vy[:150])
    s2 = exchange.deposit_sums(GRID, x[150:], y[150:], r[150:], vx[150:], vy[150:])
    parts = exchange.fields_from_sums(GRID, *(a + b for a, b in zip(s1, s2)))
    for u, v in zip(whole, parts):
        assert np.allclose(u, v, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("bad, match", [
    (dict(r=[0.0]), "r_m must be > 0"),
    (dict(x=[np.nan]), "x_m must be finite"),
    (dict(vx=[np.inf]), "vx_m_s must be finite"),
    (dict(y=[0.0, 1.0]), "y_m has 2 values but the grains number 1"),
    (dict(x=[[0.0]]), "x_m must be a 1D array"),
])
def test_deposit_bad_input(bad, match):
    args = dict(x=[0.0], y=[0.0], r=[1e-4], vx=[0.0], vy=[0.0])
    args.update(bad)
    with pytest.raises(InvalidInputError, match=match):
        exchange.deposit(GRID, args["x"], args["y"], args["r"], args["vx"], args["vy"])


def test_drag_bad_input():
    P = np.full(GRID.shape, 101325.0)
    rho = np.zeros(GRID.shape)
    with pytest.raises(InvalidInputError, match="solid_fraction_2d must be >= 0"):
        bad = rho.copy()
        bad[3, 4] = -0.1
        exchange.drag_forces(GRID, P, bad, [0.0], [0.0], [1e-4], 1e-3)
    with pytest.raises(InvalidInputError, match="pressure_pa must be finite"):
        badp = P.copy()
        badp[1, 1] = np.nan
        exchange.drag_forces(GRID, badp, rho, [0.0], [0.0], [1e-4], 1e-3)
    with pytest.raises(InvalidInputError, match="grid's shape"):
        exchange.drag_forces(GRID, P[:-1], rho, [0.0], [0.0], [1e-4], 1e-3)
    with pytest.raises(InvalidInputError, match="gap_m must be a positive"):
        exchange.drag_forces(GRID, P, rho, [0.0], [0.0], [1e-4], 0.0)
    with pytest.raises(InvalidInputError, match="grid must be a coupling.grid.CellGrid"):
        exchange.deposit("grid", [0.0], [0.0], [1e-4], [0.0], [0.0])
