"""Gas pressure in the granular layer: the ideal-gas Darcy equation (paper eq. 2-3).

Pure array code (numpy, scipy, pyamg): no MPI, no files, no LIGGGHTS. See docs/pressure.md
for the equations, the scheme, the boundary representation and its accuracy.

Public API
----------
``GasParams``, ``SolverParams``
    Frozen keyword-only parameter sets (SI units), validated on construction.
``PressureSolver(grid, params, solver_params=None)``
    ``.initial_pressure()`` -- P_atm everywhere, P_atm + overpressure in the inlet hole;
    ``.step(P, rho_2d, ux, uy, dt_s, solid_fraction_old_2d=None)`` -- one implicit interval;
    ``.steady(rho_2d)`` -- steady pressure on a frozen layer;
    ``.stats`` -- ``SolveStats`` of the last solve (Newton and CG iterations, AMG rebuild,
    residual, fluxes, mass balance);
    ``.boundary_fluxes(P, rho_2d, ux=None, uy=None)`` -- ``GasFlux`` in through the inlet and
    out through the rim (m^3/s at P_atm and kg/s);
    ``.pressure_at(P, x, y)``, ``.pressure_at_radius(P, r_m, angle_rad=None)`` -- sensors;
    ``.gas_content_m3(P, rho_2d)`` -- gas in the layer as volume at P_atm.
Permeability: ``carman_kozeny``, ``permeability_from_solid_fraction_2d``,
``solid_fraction_3d``, ``porosity``.

Example
-------
>>> import numpy as np
>>> from coupling.grid import CellGrid
>>> from coupling.pressure import GasParams, PressureSolver
>>> grid = CellGrid(r_in_m=0.003, r_out_m=0.03, h_m=0.001)
>>> solver = PressureSolver(grid, GasParams(overpressure_pa=2000.0))
>>> rho = np.full(grid.shape, 0.75)
>>> P = solver.steady(rho)
>>> bool(101325.0 < solver.pressure_at_radius(P, 0.015) < 103325.0)
True
>>> P2 = solver.step(P, rho, np.zeros(grid.shape), np.zeros(grid.shape), 1e-4)
>>> solver.stats.newton_iterations >= 1
True
"""

from coupling.pressure.params import GasParams, InvalidInputError, SolverParams
from coupling.pressure.permeability import (carman_kozeny, permeability_from_solid_fraction_2d,
                                            porosity, solid_fraction_3d)
from coupling.pressure.solver import GasFlux, PressureSolver, SolveStats

__all__ = ["GasParams", "SolverParams", "InvalidInputError", "PressureSolver", "SolveStats",
           "GasFlux", "carman_kozeny", "permeability_from_solid_fraction_2d", "porosity",
           "solid_fraction_3d"]
