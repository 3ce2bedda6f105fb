"""Steady compressible radial flow: P^2 linear in ln r (paper eq. 2 at rest, uniform kappa).

For uniform permeability the steady equation div(P kappa/mu grad P) = 0 is Laplace's equation
for Q = P^2, so in the annulus r_in < r < r_out with P(r_in) = P_in, P(r_out) = P_atm:
    P(r)^2 = P_in^2 + (P_atm^2 - P_in^2) ln(r/r_in) / ln(r_out/r_in),
and the gas flow, as volume at P_atm, is  pi kappa d (P_in^2 - P_atm^2) / (mu ln(r_out/r_in) P_atm).
Both circles are off the grid lines, so this also measures the cut-face boundary treatment.
"""

import math

import numpy as np
import pytest

from coupling.grid import CellGrid
from coupling.pressure import GasParams, PressureSolver, SolverParams, permeability_from_solid_fraction_2d
from coupling.geometry import domain_area_fraction

R_IN, R_OUT = 0.02, 0.1
RHO = 0.75
TIGHT = SolverParams(tol_pa=1e-7, linear_rtol=1e-11)


def uniform_bed(grid):
    # What `deposit` returns for a bed of uniform solid fraction filling the annulus exactly:
    # cells cut by a circle hold only their in-annulus share of solid.
    return RHO * domain_area_fraction(grid)


def exact(params, r):
    p_in, p_out = params.p_inlet_pa, params.p_atm_pa
    q = p_in ** 2 + (p_out ** 2 - p_in ** 2) * np.log(r / R_IN) / math.log(R_OUT / R_IN)
    return np.sqrt(q)


def exact_flow_m3_s(params):
    kappa = float(permeability_from_solid_fraction_2d(RHO, params.bead_radius_m))
    return (math.pi * kappa * params.gap_m * (params.p_inlet_pa ** 2 - params.p_atm_pa ** 2)
            / (params.viscosity_pa_s * math.log(R_OUT / R_IN) * params.p_atm_pa))


def solve(cells_per_radius, params):
    grid = CellGrid(r_in_m=R_IN, r_out_m=R_OUT, h_m=R_OUT / cells_per_radius)
    solver = PressureSolver(grid, params, TIGHT)
    P = solver.steady(uniform_bed(grid))
    act = solver.geometry.active
    err = (P - exact(params, np.where(act, grid.radius(), R_IN)))[act] / params.overpressure_pa
    return solver, P, float(np.sqrt(np.mean(err ** 2))), float(np.max(np.abs(err)))


@pytest.mark.parametrize("overpressure_pa", [1000.0, 2.0e5])     # 1 kPa (paper) and 3 bar absolute
def test_steady_radial_profile_second_order(overpressure_pa):
    params = GasParams(overpressure_pa=overpressure_pa)
    rms, mx, flow_err = [], [], []
    for n in (20, 40, 80):
        solver, P, e_rms, e_max = solve(n, params)
        rms.append(e_rms)
        mx.append(e_max)
        q = exact_flow_m3_s(params)
        flow_err.append(max(abs(solver.stats.flux.inlet_m3_s / q - 1), abs(solver.stats.flux.rim_m3_s / q - 1)))
    order_rms = np.log2(np.array(rms[:-1]) / np.array(rms[1:]))
    order_flow = np.log2(np.array(flow_err[:-1]) / np.array(flow_err[1:]))
    # Measured here: rms error / overpressure 7.0e-4, 1.8e-4, 4.3e-5 (1 kPa); flow error
    # 1.8e-3, 4.4e-4, 1.1e-4; orders 2.0.
    assert rms[-1] < 1e-4 and mx[-1] < 5e-4, (rms, mx)
    assert np.all(order_rms > 1.8), order_rms
    assert np.all(order_flow > 1.8), order_flow
    assert flow_err[-1] < 3e-4, flow_err


def test_transient_reaches_the_steady_state_at_high_overpressure():
    # Backward Euler with a huge dt IS the steady problem; at 2 bar overpressure the
    # Newton iteration has to handle the full nonlinearity (P from 1 to 3 bar).
    params = GasParams(overpressure_pa=2.0e5)
    grid = CellGrid(r_in_m=R_IN, r_out_m=R_OUT, h_m=R_OUT / 30)
    solver = PressureSolver(grid, params, TIGHT)
    rho = uniform_bed(grid)
    P_steady = solver.steady(rho)
    zero = np.zeros(grid.shape)
    P = solver.step(solver.initial_pressure(), rho, zero, zero, 1e6)
    assert solver.stats.newton_iterations >= 2          # genuinely nonlinear
    act = solver.geometry.active
    assert np.max(np.abs(P - P_steady)[act]) < 1e-4 * params.overpressure_pa


def test_steady_mass_balance_and_flux_direction():
    params = GasParams(overpressure_pa=2000.0)
    solver, P, _, _ = solve(24, params)
    f = solver.stats.flux
    assert f.inlet_m3_s > 0 and f.rim_m3_s > 0
    assert abs(f.inlet_m3_s - f.rim_m3_s) < 1e-9 * f.inlet_m3_s
    assert f.inlet_kg_s == pytest.approx(f.inlet_m3_s * params.air_density_atm_kg_m3)
    # The same flux from the public helper.
    g = solver.boundary_fluxes(P, uniform_bed(solver.grid))
    assert g.inlet_m3_s == pytest.approx(f.inlet_m3_s, rel=1e-12)


def test_pressure_sensors():
    params = GasParams(overpressure_pa=2000.0)
    solver, P, _, _ = solve(40, params)
    assert solver.pressure_at_radius(P, 0.0) == pytest.approx(params.p_inlet_pa)
    r_mid = 0.5 * (R_IN + R_OUT)
    want = float(exact(params, np.array(r_mid)))
    assert solver.pressure_at_radius(P, r_mid) == pytest.approx(want, abs=2e-3 * params.overpressure_pa)
    assert solver.pressure_at_radius(P, r_mid, angle_rad=0.3) == pytest.approx(want, abs=5e-3 * params.overpressure_pa)
    assert solver.pressure_at_radius(P, 2 * R_OUT) == pytest.approx(params.p_atm_pa)


def test_returned_field_holds_boundary_pressures():
    params = GasParams(overpressure_pa=2000.0)
    solver, P, _, _ = solve(20, params)
    geo = solver.geometry
    assert np.all(P[geo.inlet] == params.p_inlet_pa)
    assert np.all(P[geo.outside] == params.p_atm_pa)
    act = geo.active
    assert np.all((P[act] > params.p_atm_pa) & (P[act] < params.p_inlet_pa))   # maximum principle


def test_hand_made_uniform_field_is_safe_in_cut_cells():
    # rho = 0.9 in EVERY cell, also in the hole part of the cut cells (not what deposit gives):
    # the capped effective fraction keeps phi and kappa positive; the solution stays bounded.
    params = GasParams(overpressure_pa=2000.0)
    grid = CellGrid(r_in_m=R_IN, r_out_m=R_OUT, h_m=R_OUT / 20)
    solver = PressureSolver(grid, params)
    with np.errstate(all="raise"):
        P = solver.steady(np.full(grid.shape, 0.9))
        P = solver.step(P, np.full(grid.shape, 0.9), np.zeros(grid.shape), np.zeros(grid.shape), 1e-3)
    act = solver.geometry.active
    assert np.all(np.isfinite(P)) and np.all((P[act] > params.p_atm_pa) & (P[act] < params.p_inlet_pa))
