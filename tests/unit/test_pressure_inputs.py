"""Bad input to the pressure solver and its parameters: errors that say what and why."""

import numpy as np
import pytest

from coupling.config import from_table
from coupling.errors import UserError
from coupling.grid import CellGrid
from coupling.pressure import (GasParams, InvalidInputError, PressureSolver, SolverParams, carman_kozeny,
                               permeability_from_solid_fraction_2d, porosity, solid_fraction_3d)

GRID = CellGrid(r_in_m=0.003, r_out_m=0.02, h_m=1e-3)


@pytest.fixture(scope="module")
def solver():
    return PressureSolver(GRID, GasParams(overpressure_pa=2000.0))


def fields():
    z = np.zeros(GRID.shape)
    return np.full(GRID.shape, 101325.0), np.full(GRID.shape, 0.7), z, z.copy()


def test_invalid_input_is_both_user_error_and_value_error():
    assert issubclass(InvalidInputError, UserError) and issubclass(InvalidInputError, ValueError)


@pytest.mark.parametrize("which, value, match", [
    (0, np.nan, "pressure_pa must be finite: cell"),
    (0, -5.0, "pressure_pa must be ABSOLUTE and > 0 Pa"),
    (1, -0.01, "solid_fraction_2d must be >= 0: cell"),
    (1, np.nan, "solid_fraction_2d must be finite"),
    (1, 1.3, "exceeds max_solid_fraction_2d=1.2"),
    (2, np.inf, "ux must be finite"),
    (3, np.nan, "uy must be finite"),
])
def test_step_refuses_bad_fields(solver, which, value, match):
    args = list(fields())
    args[which] = args[which].copy()
    args[which][10, 12] = value
    with pytest.raises(InvalidInputError, match=match):
        solver.step(*args, 1e-4)


def test_step_refuses_bad_shape_and_dt(solver):
    P, rho, ux, uy = fields()
    with pytest.raises(InvalidInputError, match=r"must have the grid's shape \(42, 42\)"):
        solver.step(P[:-1], rho, ux, uy, 1e-4)
    for dt in (0.0, -1e-4, float("nan")):
        with pytest.raises(InvalidInputError, match="dt_s must be a positive finite number"):
            solver.step(P, rho, ux, uy, dt)
    with pytest.raises(InvalidInputError, match="solid_fraction_old_2d must be >= 0"):
        solver.step(P, rho, ux, uy, 1e-4, solid_fraction_old_2d=-rho)


def test_grid_that_cannot_resolve_the_inlet():
    # The shared grid refuses h > r_in itself ...
    with pytest.raises(ValueError, match="cannot resolve the inlet hole"):
        CellGrid(r_in_m=0.003, r_out_m=0.02, h_m=0.004)
    # ... and the solver can ask for more cells across the inlet.
    with pytest.raises(InvalidInputError, match=r"grid cannot resolve the inlet: r_in/h = 3 cells < min_inlet_radius_cells=4"):
        PressureSolver(GRID, GasParams(), SolverParams(min_inlet_radius_cells=4.0))


def test_inlet_not_inside_rim():
    with pytest.raises(ValueError, match="must be smaller than rim radius"):
        CellGrid(r_in_m=0.02, r_out_m=0.02, h_m=1e-3)
    with pytest.raises(ValueError, match="must be smaller than rim radius"):
        CellGrid(r_in_m=0.03, r_out_m=0.02, h_m=1e-3)


def test_solver_refuses_wrong_types():
    with pytest.raises(InvalidInputError, match="grid must be a coupling.grid.CellGrid"):
        PressureSolver((42, 42), GasParams())
    with pytest.raises(InvalidInputError, match="params must be GasParams"):
        PressureSolver(GRID, {"overpressure_pa": 1.0})


def test_steady_with_both_boundaries_closed_is_refused():
    s = PressureSolver(GRID, GasParams(), SolverParams(inlet="closed", rim="closed"))
    with pytest.raises(InvalidInputError, match="both closed the steady pressure is undefined"):
        s.steady(np.full(GRID.shape, 0.7))


@pytest.mark.parametrize("kwargs, match", [
    (dict(overpressure_pa=-1.0), "overpressure_pa must be a finite number >= 0"),
    (dict(viscosity_pa_s=0.0), "viscosity_pa_s must be a positive finite number"),
    (dict(bead_radius_m=float("nan")), "bead_radius_m must be a positive finite number"),
    (dict(p_atm_pa=-1.0), "p_atm_pa must be a positive"),
    (dict(rho_min_3d=1.0), "rho_min_3d must lie in"),
    (dict(gap_m=True), "gap_m must be a positive"),
])
def test_gas_params_validation(kwargs, match):
    with pytest.raises(InvalidInputError, match=match):
        GasParams(**kwargs)


@pytest.mark.parametrize("kwargs, match", [
    (dict(tol_pa=0.0), "tol_pa must be a positive"),
    (dict(max_newton_iterations=0), "max_newton_iterations must be an integer >= 1"),
    (dict(linear_rtol=1.0), "linear_rtol must be < 1"),
    (dict(max_solid_fraction_2d=1.5), "max_solid_fraction_2d must be < 1.5"),
    (dict(inlet="open"), "inlet must be one of"),
    (dict(rim="dirichlet"), "rim must be one of"),
    (dict(min_cut_fraction=0.6), "min_cut_fraction must be < 0.5"),
])
def test_solver_params_validation(kwargs, match):
    with pytest.raises(InvalidInputError, match=match):
        SolverParams(**kwargs)


def test_params_are_frozen_keyword_only_and_read_strictly_from_case_tables():
    p = GasParams(overpressure_pa=1260.0)
    with pytest.raises(Exception):
        p.overpressure_pa = 3.0
    with pytest.raises(TypeError):
        GasParams(1260.0)
    assert p.p_inlet_pa == 101325.0 + 1260.0 and p.rho_min_2d == pytest.approx(0.375)
    assert from_table(GasParams, {"overpressure_pa": 2340}, "case [gas]").overpressure_pa == 2340
    with pytest.raises(UserError, match="unknown key 'overpresure_pa'"):
        from_table(GasParams, {"overpresure_pa": 2340.0}, "case [gas]")
    with pytest.raises(UserError, match="case \\[gas\\]: GasParams: overpressure_pa must be"):
        from_table(GasParams, {"overpressure_pa": -2.0}, "case [gas]")


def test_carman_kozeny_values_and_cutoff():
    a = 56e-6
    base = a * a / 45
    assert carman_kozeny(np.array(0.5), a) == pytest.approx(base * 0.5, rel=1e-14)
    assert carman_kozeny(np.array(0.6), a) == pytest.approx(base * 0.4 ** 3 / 0.36, rel=1e-14)
    # cutoff: everything below rho_min = 0.25 is read as 0.25
    k_cut = base * 0.75 ** 3 / 0.0625
    assert np.allclose(carman_kozeny(np.array([0.0, 0.1, 0.25]), a), k_cut, rtol=1e-14)
    assert carman_kozeny(np.array(0.2), a, rho_min_3d=0.1) == pytest.approx(base * 0.8 ** 3 / 0.04)
    # 2D -> 3D map (paper IV.A): rho_3d = (2/3) rho_2d; the 2D cutoff is therefore 0.375
    assert solid_fraction_3d(np.array(0.75)) == pytest.approx(0.5)
    assert porosity(np.array(0.75)) == pytest.approx(0.5)
    assert permeability_from_solid_fraction_2d(np.array(0.75), a) == pytest.approx(base * 0.5)
    assert permeability_from_solid_fraction_2d(np.array(0.3), a) == pytest.approx(k_cut)
    # decreasing in the solid fraction above the cutoff
    rho = np.linspace(0.25, 0.9, 50)
    assert np.all(np.diff(carman_kozeny(rho, a)) < 0)
