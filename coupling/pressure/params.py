"""Parameters of the gas-pressure solver, as frozen keyword-only dataclasses with SI units.

``GasParams`` holds the physics (air, beads, plates, the injection), ``SolverParams`` the
numerics (tolerances, AMG reuse policy, boundary kinds). Both validate themselves in
``__post_init__`` and raise ``InvalidInputError`` (a ``ValueError`` and a
``coupling.errors.UserError``) with a one-line message that names the bad field, so that
``coupling.config.from_table`` can report it against the case file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from coupling.errors import InvalidInputError  # noqa: F401 (re-exported: coupling.pressure.InvalidInputError)
from coupling.constants import P_ATM_PA, RHO_MIN_3D


def _check_positive(obj: object, *names: str) -> None:
    for name in names:
        v = getattr(obj, name)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise InvalidInputError(
                f"{type(obj).__name__}: {name} must be a positive finite number, got {v!r}")


@dataclass(frozen=True, kw_only=True)
class GasParams:
    """Physics of the air flow through the granular layer (paper eq. 2-3).

    Parameters
    ----------
    overpressure_pa : float
        Inlet overpressure above atmospheric [Pa], >= 0 (paper: 1.26-3 kPa). The inlet hole is
        held at ``p_atm_pa + overpressure_pa`` (absolute).
    p_atm_pa : float
        Atmospheric pressure at the open rim [Pa] (101325).
    viscosity_pa_s : float
        Dynamic viscosity of air [Pa s] (1.8e-5).
    bead_radius_m : float
        Radius ``a`` of the REAL glass beads in Carman-Kozeny (eq. 3) [m]; default 56e-6 m
        (mean of the 75-150 um diameters, halved). Not the radius of the numerical grains.
    rho_min_3d : float
        Lower cutoff of the 3D solid fraction in Carman-Kozeny (paper IV.A: 0.25), in (0, 1).
    gap_m : float
        Plate gap d [m] (1e-3). Turns 2D fluxes (per metre of depth) into m^3/s.
    air_density_atm_kg_m3 : float
        Density of air at ``p_atm_pa`` and the (isothermal) gas temperature [kg/m^3]
        (1.204, i.e. 20 C). Only used to report mass fluxes in kg/s.
    """

    overpressure_pa: float = 0.0
    p_atm_pa: float = P_ATM_PA
    viscosity_pa_s: float = 1.8e-5
    bead_radius_m: float = 56e-6
    rho_min_3d: float = RHO_MIN_3D
    gap_m: float = 1e-3
    air_density_atm_kg_m3: float = 1.204

    def __post_init__(self) -> None:
        _check_positive(self, "p_atm_pa", "viscosity_pa_s", "bead_radius_m", "gap_m",
                        "air_density_atm_kg_m3")
        v = self.overpressure_pa
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise InvalidInputError(
                f"GasParams: overpressure_pa must be a finite number >= 0 Pa, got {v!r}")
        v = self.rho_min_3d
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0.0 < v < 1.0):
            raise InvalidInputError(f"GasParams: rho_min_3d must lie in (0, 1), got {v!r}")

    @property
    def p_inlet_pa(self) -> float:
        """Absolute pressure held in the inlet hole [Pa]."""
        return self.p_atm_pa + self.overpressure_pa

    @property
    def rho_min_2d(self) -> float:
        """The cutoff expressed as a 2D solid fraction: rho_min_3d / (2/3) (0.375 by default)."""
        return 1.5 * self.rho_min_3d


_INLET_KINDS = ("pressure", "closed")
_RIM_KINDS = ("open", "closed")


@dataclass(frozen=True, kw_only=True)
class SolverParams:
    """Numerics of the implicit pressure solver.

    Parameters
    ----------
    tol_pa : float
        Newton stops when the estimated pressure error left after an iteration is below this
        [Pa] (CG error estimate + bounds of the two terms the Jacobian omits, see
        docs/pressure.md), or when the largest update of an iteration is below it.
    max_newton_iterations : int
        Newton iterations allowed per step before ``NumericalError``.
    linear_rtol : float
        Relative residual reduction asked of each preconditioned CG solve (dimensionless).
    max_linear_iterations : int
        CG iterations allowed per linear solve; beyond, the hierarchy is rebuilt once and the
        solve retried, then ``NumericalError``.
    amg_rebuild_contraction : float
        Rebuild the AMG hierarchy before the next solve when a CG solve of 3 or more
        iterations reduced the residual by less than this factor per iteration on average
        (a fresh hierarchy gives about 0.1-0.2 here; a worse rate means the preconditioner
        drifted too far from the current matrix). In (0, 1).
    amg_rebuild_diagonal_change : float
        Rebuild when the mean relative change of the matrix diagonal since the last build
        exceeds this (a global change: time step, overall compaction). Dimensionless.
    min_cut_fraction : float
        Smallest distance, as a fraction of the cell size, kept between a cell centre and
        the circle it sees across a face (Shortley-Weller cut faces; avoids huge entries).
    min_inlet_radius_cells : float
        The grid must resolve the inlet: r_in / h >= this, otherwise ``InvalidInputError``.
    max_solid_fraction_2d : float
        Largest 2D solid fraction accepted in a cell (overlapping discs may exceed 1 a little;
        far beyond means the deposit or the DEM is broken). Must be < 1.5 (zero porosity).
    inlet : str
        ``"pressure"``: the inlet hole is held at ``GasParams.p_inlet_pa`` (Dirichlet);
        ``"closed"``: no flow through the inlet circle (used for conservation tests).
    rim : str
        ``"open"``: the rim is held at P_atm (Dirichlet); ``"closed"``: no flow through it.
    """

    tol_pa: float = 1e-2
    max_newton_iterations: int = 30
    linear_rtol: float = 1e-5
    max_linear_iterations: int = 200
    amg_rebuild_contraction: float = 0.4
    amg_rebuild_diagonal_change: float = 0.2
    min_cut_fraction: float = 1e-3
    min_inlet_radius_cells: float = 1.0
    max_solid_fraction_2d: float = 1.2
    inlet: str = "pressure"
    rim: str = "open"

    def __post_init__(self) -> None:
        _check_positive(self, "tol_pa", "linear_rtol", "amg_rebuild_contraction", "amg_rebuild_diagonal_change",
                        "min_cut_fraction", "min_inlet_radius_cells", "max_solid_fraction_2d")
        for name in ("max_newton_iterations", "max_linear_iterations"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InvalidInputError(f"SolverParams: {name} must be an integer >= 1, got {v!r}")
        if self.amg_rebuild_contraction >= 1.0:
            raise InvalidInputError(
                f"SolverParams: amg_rebuild_contraction must be < 1, got {self.amg_rebuild_contraction!r}")
        if self.linear_rtol >= 1.0:
            raise InvalidInputError(f"SolverParams: linear_rtol must be < 1, got {self.linear_rtol!r}")
        if self.min_cut_fraction >= 0.5:
            raise InvalidInputError(
                f"SolverParams: min_cut_fraction must be < 0.5, got {self.min_cut_fraction!r}")
        if self.max_solid_fraction_2d >= 1.5:
            raise InvalidInputError(
                "SolverParams: max_solid_fraction_2d must be < 1.5 (the 3D solid fraction (2/3)*rho_2d "
                f"would reach 1, zero porosity), got {self.max_solid_fraction_2d!r}")
        if self.inlet not in _INLET_KINDS:
            raise InvalidInputError(f"SolverParams: inlet must be one of {_INLET_KINDS}, got {self.inlet!r}")
        if self.rim not in _RIM_KINDS:
            raise InvalidInputError(f"SolverParams: rim must be one of {_RIM_KINDS}, got {self.rim!r}")

