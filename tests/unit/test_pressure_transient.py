"""Transient behaviour of the pressure solver: closed-form decay, conservation, compression, AMG reuse."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.special import j0, y0

from coupling.errors import NumericalError
from coupling.grid import CellGrid
from coupling.pressure import GasParams, PressureSolver, SolverParams, permeability_from_solid_fraction_2d
from coupling.geometry import domain_area_fraction

R_IN, R_OUT = 0.02, 0.1
RHO = 0.75


def radial_mode(r, lam):
    return j0(lam * r) * y0(lam * R_IN) - j0(lam * R_IN) * y0(lam * r)


def first_eigenvalue():
    f = lambda lam: radial_mode(R_OUT, lam)
    grid = np.linspace(1.0, 100.0, 2000)
    vals = f(grid)
    k = int(np.flatnonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))[0])
    return brentq(f, grid[k], grid[k + 1], xtol=1e-14)


def decay_error(cells_per_radius, steps, eps_pa=1.0):
    """Max error / eps of the first annulus mode after a quarter of its decay time.

    Linear regime: P = P_atm + p with p << P_atm, so phi dp/dt = (P_atm kappa/mu) lap p and
    p = eps R(r) exp(-D lam^2 t), R the first Dirichlet mode of the annulus (Bessel J0, Y0).
    """
    params = GasParams(overpressure_pa=0.0)
    grid = CellGrid(r_in_m=R_IN, r_out_m=R_OUT, h_m=R_OUT / cells_per_radius)
    solver = PressureSolver(grid, params, SolverParams(tol_pa=1e-9 * eps_pa, linear_rtol=1e-12))
    rho = RHO * domain_area_fraction(grid)
    lam = first_eigenvalue()
    kappa = float(permeability_from_solid_fraction_2d(RHO, params.bead_radius_m))
    phi = 1.0 - RHO * 2.0 / 3.0
    D = params.p_atm_pa * kappa / (params.viscosity_pa_s * phi)
    t_end = 0.25 / (D * lam ** 2)
    r = grid.radius()
    act = solver.geometry.active
    norm = np.max(np.abs(radial_mode(np.linspace(R_IN, R_OUT, 2001), lam)))
    mode = np.where(act, radial_mode(np.where(act, r, R_IN), lam) / norm, 0.0)
    P = solver.initial_pressure() + eps_pa * mode
    zero = np.zeros(grid.shape)
    dt = t_end / steps
    for _ in range(steps):
        P = solver.step(P, rho, zero, zero, dt)
    exact = params.p_atm_pa + eps_pa * mode * math.exp(-D * lam ** 2 * t_end)
    return float(np.max(np.abs(P - exact)[act])) / eps_pa


def test_linear_diffusion_decay_second_order_in_space():
    # dt ~ h^2 so the first-order time error shrinks with the second-order space error.
    errs = [decay_error(n, s) for n, s in ((16, 10), (32, 40), (64, 160))]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    # Measured here: errors 8.2e-3, 1.9e-3, 4.8e-4 of eps; orders 2.10, 1.99.
    assert errs[-1] < 6e-4, errs
    assert np.all(orders > 1.7), (errs, orders)


def test_linear_diffusion_decay_first_order_in_time():
    # Fine grid, few steps: the backward-Euler time error dominates and halves with dt.
    errs = [decay_error(64, s) for s in (2, 4, 8)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    # Measured here: errors 1.14e-2, 5.97e-3, 3.09e-3 of eps; orders 0.94, 0.95.
    assert np.all((orders > 0.8) & (orders < 1.2)), (errs, orders)


def moving_blob(grid, t, v=(0.2, 0.075)):
    """Solid fraction and velocity of a blob of extra solid translating at v on a resting bed.

    rho = 0.6 + b(x - v t); u = b v / rho satisfies solid continuity d rho/dt + div(rho u) = 0.
    """
    X, Y = grid.centres()
    b = 0.25 * np.exp(-((X + 0.03 - v[0] * t) ** 2 + (Y - 0.01 - v[1] * t) ** 2) / 0.012 ** 2)
    rho = (0.6 + b) * domain_area_fraction(grid)
    return rho, b * v[0] / (0.6 + b), b * v[1] / (0.6 + b)


def test_gas_mass_conserved_in_closed_domain_while_solid_moves():
    params = GasParams(overpressure_pa=0.0)
    grid = CellGrid(r_in_m=R_IN, r_out_m=R_OUT, h_m=R_OUT / 40)
    solver = PressureSolver(grid, params, SolverParams(inlet="closed", rim="closed", tol_pa=1e-9,
                                                       linear_rtol=1e-12))
    X, Y = grid.centres()
    P = params.p_atm_pa + 3000.0 * np.exp(-((X - 0.04) ** 2 + Y ** 2) / 0.02 ** 2)
    dt = 2e-3
    rho, ux, uy = moving_blob(grid, 0.0)
    m0 = solver.gas_content_m3(P, rho)
    P0 = P.copy()
    rho0 = rho
    for k in range(1, 16):
        rho_new, ux, uy = moving_blob(grid, k * dt)
        P = solver.step(P, rho_new, ux, uy, dt, solid_fraction_old_2d=rho)
        rho = rho_new
        assert abs(solver.stats.flux.inlet_m3_s) == 0.0 and abs(solver.stats.flux.rim_m3_s) == 0.0
    m1 = solver.gas_content_m3(P, rho)
    act = solver.geometry.active
    # Something happened: the pressure diffused and the solid moved.
    assert np.max(np.abs(P - P0)[act]) > 500.0
    assert np.max(np.abs(rho - rho0)) > 0.08
    assert abs(m1 / m0 - 1.0) < 1e-12, m1 / m0 - 1.0


def test_uniform_compression_raises_pressure_as_phi_old_over_phi_new():
    # No gradients, closed domain: d(phi P)/dt = 0 cell by cell (paper eq. 2: phi dP/dt = -P div u,
    # with d(phi)/dt = div u from solid continuity).
    params = GasParams(overpressure_pa=0.0)
    grid = CellGrid(r_in_m=R_IN, r_out_m=R_OUT, h_m=R_OUT / 20)
    solver = PressureSolver(grid, params, SolverParams(inlet="closed", rim="closed", tol_pa=1e-9))
    frac = domain_area_fraction(grid)
    rho0, rho1 = 0.6 * frac, 0.7 * frac
    zero = np.zeros(grid.shape)
    P = solver.step(solver.initial_pressure(), rho1, zero, zero, 1e-4, solid_fraction_old_2d=rho0)
    want = params.p_atm_pa * (1 - 0.4) / (1 - 0.7 * 2 / 3)
    act = solver.geometry.active
    assert np.allclose(P[act], want, rtol=1e-12, atol=0)


def test_open_domain_gas_balance_with_moving_solid():
    # Storage rate = inflow - outflow, to the solver tolerance, in the real configuration.
    params = GasParams(overpressure_pa=2000.0)
    grid = CellGrid(r_in_m=R_IN, r_out_m=R_OUT, h_m=R_OUT / 30)
    solver = PressureSolver(grid, params, SolverParams(tol_pa=1e-8, linear_rtol=1e-12))
    P = solver.initial_pressure()
    rho, _, _ = moving_blob(grid, 0.0)
    dt = 1e-3
    for k in range(1, 6):
        rho_new, ux, uy = moving_blob(grid, k * dt)
        m0 = solver.gas_content_m3(P, rho)
        P = solver.step(P, rho_new, ux, uy, dt, solid_fraction_old_2d=rho)
        m1 = solver.gas_content_m3(P, rho_new)
        st = solver.stats
        net = st.flux.inlet_m3_s - st.flux.rim_m3_s
        assert (m1 - m0) / dt == pytest.approx(st.gas_storage_rate_m3_s, rel=1e-12)
        assert abs(st.gas_storage_rate_m3_s - net) < 1e-9 * st.flux.inlet_m3_s
        rho = rho_new
    assert st.flux.inlet_m3_s > 0 and st.flux.rim_m3_s > 0


def test_hierarchy_reused_and_warm_started():
    params = GasParams(overpressure_pa=2000.0)
    grid = CellGrid(r_in_m=R_IN, r_out_m=R_OUT, h_m=R_OUT / 60)
    solver = PressureSolver(grid, params)
    rho = RHO * domain_area_fraction(grid)
    zero = np.zeros(grid.shape)
    P = solver.initial_pressure()
    P = solver.step(P, rho, zero, zero, 1e-4)
    assert solver.stats.hierarchy_rebuilt and solver.stats.hierarchy_builds == 1
    first = solver.stats.total_linear_iterations
    for _ in range(5):
        # slowly changing layer: permeability changes by ~1% per step
        rho = rho * 1.002
        P = solver.step(P, rho, zero, zero, 1e-4)
        assert not solver.stats.hierarchy_rebuilt
        assert solver.stats.setup_time_s == 0.0
    assert solver.stats.hierarchy_builds == 1
    assert solver.stats.total_linear_iterations <= first
    # A drastic change of the time step (the matrix diagonal) triggers a rebuild.
    P = solver.step(P, rho, zero, zero, 1e-7)
    assert solver.stats.hierarchy_rebuilt and solver.stats.hierarchy_builds == 2


def test_non_convergence_is_a_clear_numerical_error():
    params = GasParams(overpressure_pa=2.0e5)
    grid = CellGrid(r_in_m=R_IN, r_out_m=R_OUT, h_m=R_OUT / 20)
    rho = RHO * domain_area_fraction(grid)
    zero = np.zeros(grid.shape)
    solver = PressureSolver(grid, params, SolverParams(max_newton_iterations=1, tol_pa=1e-9))
    with pytest.raises(NumericalError, match="Newton did not converge in 1 iterations"):
        solver.step(solver.initial_pressure(), rho, zero, zero, 1.0)
    solver = PressureSolver(grid, params, SolverParams(max_linear_iterations=1, linear_rtol=1e-14,
                                                       tol_pa=1e-12))
    with pytest.raises(NumericalError, match="CG\\+AMG did not reach"):
        solver.step(solver.initial_pressure(), rho, zero, zero, 1.0)


def test_gas_blind_to_solid_motion_sees_no_compaction():
    # numerics.gas_sees_solid_motion = false (a diagnostic, coupling/run/gas.py): the same
    # uniform compression of a closed layer leaves the pressure at P_atm, where eq. 2 raises
    # it by phi_old / phi_new (the test above); with the switch on, gas_step is that test.
    from coupling.run.gas import GridFields, gas_step
    params = GasParams(overpressure_pa=0.0)
    grid = CellGrid(r_in_m=R_IN, r_out_m=R_OUT, h_m=R_OUT / 20)
    frac = domain_area_fraction(grid)
    old = GridFields(0.6 * frac, np.zeros(grid.shape), np.zeros(grid.shape))
    new = GridFields(0.7 * frac, np.full(grid.shape, 0.01), np.zeros(grid.shape))
    got = {}
    for seen in (True, False):
        solver = PressureSolver(grid, params, SolverParams(inlet="closed", rim="closed", tol_pa=1e-9))
        act = solver.geometry.active
        P, _, _, _ = gas_step(solver, solver.initial_pressure(), new, old, 1e-4, solid_motion=seen)
        got[seen] = P[act]
    assert np.allclose(got[False], params.p_atm_pa, rtol=1e-12, atol=0)
    assert np.min(got[True]) > params.p_atm_pa * 1.05     # the compaction overpressure, switched on


def test_newton_with_the_whole_advection_converges_in_one_iteration_to_the_tolerance():
    """The Jacobian holds the advection's inflow coupling too (BiCGStab solves it): with the
    solid moving fast (cell CFL ~0.2) from a developed pressure, one Newton iteration per
    step reaches tol_pa, the pressure within tol_pa of a solve 1000x tighter. (With the
    inflow coupling left out, as before the ninth session, Newton converged at the CFL rate.)"""
    params = GasParams(overpressure_pa=2000.0)
    grid = CellGrid(r_in_m=R_IN, r_out_m=R_OUT, h_m=R_OUT / 40)
    tol = 0.05
    loose = PressureSolver(grid, params, SolverParams(tol_pa=tol))
    tight = PressureSolver(grid, params, SolverParams(tol_pa=tol / 1000, linear_rtol=1e-12))
    rho, _, _ = moving_blob(grid, 0.0)
    Pl = loose.steady(rho)
    Pt = tight.steady(rho)
    dt = 1e-4
    v = (2.0, 0.75)
    newton = []
    for k in range(1, 8):
        rho_new, ux, uy = moving_blob(grid, k * dt, v=v)
        Pl = loose.step(Pl, rho_new, ux, uy, dt, solid_fraction_old_2d=rho)
        Pt = tight.step(Pt, rho_new, ux, uy, dt, solid_fraction_old_2d=rho)
        newton.append(loose.stats.newton_iterations)
        assert float(np.max(np.abs(Pl - Pt))) <= tol, k
        rho = rho_new
    assert 2.0 * math.hypot(*v) * dt / grid.h_m > 0.15      # the cell CFL number of the blob
    # the first step starts from P^n, the second extrapolates the jump of the first
    assert max(newton[2:]) == 1, newton


def test_bicgstab_solves_a_nonsymmetric_system():
    from scipy.sparse.linalg import spsolve

    from coupling.pressure.linalg import bicgstab, build_hierarchy
    rng = np.random.default_rng(4)
    n = 30
    idx = np.arange(n * n).reshape(n, n)
    rows, cols, vals = [], [], []
    for a, b in ((idx[:, :-1], idx[:, 1:]), (idx[:-1, :], idx[1:, :])):
        t = rng.uniform(0.5, 2.0, a.size)
        u = rng.uniform(0.0, 0.3, a.size)            # upwind advection a -> b
        rows += [a.ravel(), b.ravel()]
        cols += [b.ravel(), a.ravel()]
        vals += [-t, -(t + u)]
    import scipy.sparse as sp
    off = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n * n,) * 2)
    diag = -np.asarray(off.sum(axis=0)).ravel() + rng.uniform(0.05, 0.2, n * n)
    A = (off + sp.diags(diag)).tocsr()
    sym = (0.5 * (A + A.T)).tocsr()
    b = rng.normal(size=n * n)
    res = bicgstab(A, b, build_hierarchy(sym), 1e-12, 200, np.ones(n * n), 0.0, -1.0)
    x = spsolve(A.tocsc(), b)
    assert res.converged and np.allclose(res.x, x, rtol=0, atol=1e-9 * np.max(np.abs(x)))
    assert res.iterations <= 40


def test_bicgstab_error_estimate_holds_on_irregular_convergence():
    """BiCGStab stopped by its error estimate (tol in the units of x) is within a small factor
    of that tolerance of the exact solution, on advection-diffusion systems whose BiCGStab
    steps are irregular. The rule of the last step's ratio alone (CG's) was 12 900x off on
    these systems (and 100x at full scale on 2 ranks); the largest of the last two step
    ratios and the residual's ratio stays within 1.8x."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import spsolve

    from coupling.pressure.linalg import bicgstab, build_hierarchy
    worst = 0.0
    for seed in range(6):
        rng = np.random.default_rng(seed)
        n = 40
        idx = np.arange(n * n).reshape(n, n)
        for umax in (0.5, 1.5, 3.0):
            rows, cols, vals = [], [], []
            for a, b in ((idx[:, :-1], idx[:, 1:]), (idx[:-1, :], idx[1:, :])):
                t = rng.uniform(0.5, 2.0, a.size)
                u = rng.uniform(0.0, umax, a.size)           # upwind advection a -> b
                rows += [a.ravel(), b.ravel()]
                cols += [b.ravel(), a.ravel()]
                vals += [-t, -(t + u)]
            off = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                                shape=(n * n,) * 2)
            # a storage-like diagonal excess, as the Newton Jacobian's h^2 phi / (2 P dt)
            A = (off + sp.diags(-np.asarray(off.sum(axis=0)).ravel() + rng.uniform(0.05, 0.3, n * n))).tocsr()
            ml = build_hierarchy((0.5 * (A + A.T)).tocsr())
            b = rng.normal(size=n * n)
            x = spsolve(A.tocsc(), b)
            for tol in (1e-2, 1e-3, 1e-4):
                e_tol = tol * float(np.max(np.abs(x)))
                res = bicgstab(A, b, ml, 1e-14, 400, np.ones(n * n), e_tol, -1.0)
                assert res.converged
                worst = max(worst, float(np.max(np.abs(res.x - x))) / e_tol)
    assert worst <= 4.0, worst
