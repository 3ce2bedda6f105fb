"""Implicit finite-volume solver of the ideal-gas Darcy equation (paper eq. 2-3).

Equation (docs/pressure.md has the derivation). With phi = 1 - (2/3) rho_2d the porosity,
u the solid velocity and kappa the Carman-Kozeny permeability, gas mass per unit volume is
proportional to phi P (ideal gas, isothermal), so gas conservation reads

    d(phi P)/dt + div(phi P u) = div(P kappa/mu grad P),                         (C)

which, with solid continuity d(1-phi)/dt + div((1-phi) u) = 0, is exactly paper eq. 2,
phi (dP/dt + u.grad P) = div(P kappa/mu grad P) - P div u. The solver discretises (C) so that
gas mass is conserved exactly by the discrete fluxes, whatever the solid does.

Discretisation
- Unknowns on the active cells of the uniform grid (centre in r_in <= r <= r_out).
- Diffusion flux through a face in the Kirchhoff form  P kappa/mu dP/dn = kappa/(2 mu) dQ/dn,
  Q = P^2, with the harmonic mean of the two cells' kappa: the flux is LINEAR in Q, and the
  steady problem is one linear solve. Faces cut by the inlet or rim circle carry the boundary
  value Q_b at the circle, at the cut distance theta h (Shortley-Weller, symmetric form).
- Advection flux phi P u.n through each face, upwind, u_f the mean of the two cells.
- Backward Euler in time: h^2 (phi' P' - phi P)/dt + adv(P') + K Q' - g = 0, phi' from the
  new solid fraction, phi from the old one.
- Newton in Q with the whole Jacobian K + diag(h^2 phi'/(2 dt P)) + C diag(1/2P) but the
  curvature of sqrt: symmetric positive definite without solid motion (CG), not symmetric with
  it (the advection's inflow coupling: BiCGStab); both preconditioned by one V-cycle of a
  pyamg smoothed-aggregation hierarchy of its symmetric part, reused across steps.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from coupling.errors import NumericalError
from coupling.grid import CellGrid
from coupling.geometry import boundary_geometry, domain_area_fraction, interpolate_cell_field
from coupling.pressure.band import Band, make_band
from coupling.pressure.linalg import Aggregation, bicgstab, build_hierarchy, norm, pcg
from coupling.pressure.params import GasParams, InvalidInputError, SolverParams
from coupling.pressure.permeability import carman_kozeny

if TYPE_CHECKING:
    import pyamg

    from coupling.geometry import CutFaces

__all__ = ["PressureSolver", "SolveStats", "GasFlux"]


@dataclass(frozen=True)
class GasFlux:
    """Gas flow through the two boundaries, counted as volume at P_atm (and as mass).

    ``inlet_m3_s``: flow INTO the layer through the inlet circle; ``rim_m3_s``: flow OUT
    through the rim; both in m^3/s of gas at P_atm and the gas temperature (normal volume),
    i.e. (mass flow) / rho_air(P_atm); ``inlet_kg_s`` and ``rim_kg_s`` the same as mass using
    ``GasParams.air_density_atm_kg_m3``. Each includes the Darcy flux and the gas carried by
    the moving solid across the circle.
    """

    inlet_m3_s: float
    rim_m3_s: float
    inlet_kg_s: float
    rim_kg_s: float


@dataclass
class SolveStats:
    """What the last ``step`` or ``steady`` did.

    ``newton_iterations``; ``linear_iterations`` (V-cycles of each Newton iteration's linear
    solve: CG's iterations, or twice BiCGStab's);
    ``hierarchy_rebuilt`` (an AMG setup happened in this solve); ``hierarchy_builds`` (total
    since construction); ``max_update_pa`` (largest pressure change of the last Newton
    iteration); ``error_estimate_pa`` (estimated pressure error left after the last Newton
    iteration: the linear solve's error + the sqrt curvature; Newton stops when this or the
    update is below ``SolverParams.tol_pa``);
    ``residual`` (final nonlinear residual, 2-norm relative to the norm of the storage and
    boundary terms); ``setup_time_s`` (AMG setups), ``solve_time_s`` (whole call);
    ``flux`` (GasFlux of the new pressure); ``gas_storage_rate_m3_s`` (rate of change of the
    gas in the layer, as volume at P_atm per second; 0 for steady); ``mass_imbalance``
    (storage rate - (inflow - outflow), relative to the largest of the three; round-off
    and solver tolerance only); ``gas_content_m3`` (the gas in the layer at the new
    pressure, as ``PressureSolver.gas_content_m3`` gives it).
    """

    kind: str = ""
    newton_iterations: int = 0
    linear_iterations: list[int] = field(default_factory=list)
    hierarchy_rebuilt: bool = False
    hierarchy_builds: int = 0
    max_update_pa: float = math.nan
    error_estimate_pa: float = math.nan
    residual: float = math.nan
    setup_time_s: float = 0.0
    solve_time_s: float = 0.0
    flux: GasFlux | None = None
    gas_storage_rate_m3_s: float = 0.0
    mass_imbalance: float = 0.0
    gas_content_m3: float = math.nan

    @property
    def total_linear_iterations(self) -> int:
        return int(sum(self.linear_iterations))


#: The share of tol_pa that BiCGStab's error estimate may take (CG's: 1/4).
BICGSTAB_ERROR_SHARE = 0.125


class PressureSolver:
    """Gas pressure in the radial Hele-Shaw cell, one implicit interval at a time.

    Parameters
    ----------
    grid : CellGrid
        The shared grid; its ``r_in_m`` and ``r_out_m`` are the inlet and rim circles.
    params : GasParams
        Physics (overpressure, viscosity, bead radius, P_atm, gap).
    solver_params : SolverParams, optional
        Numerics (tolerances, AMG reuse policy, boundary kinds).
    comm : mpi4py communicator, optional
        The ranks that share the solve (coupling/pressure/distributed.py). Every rank of it
        must make the same calls with the same fields; CG, BiCGStab, the large levels of the
        V-cycle and the assembly (each rank on its band of grid rows) are distributed over
        them, the Newton updates and the AMG set-up are replicated, and every rank returns the
        same pressure. None or a one-rank communicator: the serial solve.

    Fields passed in and out are arrays of shape ``grid.shape`` indexed [j, i]; pressures are
    ABSOLUTE [Pa]; returned pressures hold, in inactive cells, the boundary pressure
    (P_in in the inlet hole, P_atm beyond the rim).

    Attributes
    ----------
    stats : SolveStats
        Statistics of the last ``step``/``steady``.
    """

    def __init__(self, grid: CellGrid, params: GasParams, solver_params: SolverParams | None = None, *,
                 comm: Any = None) -> None:
        if not isinstance(grid, CellGrid):
            raise InvalidInputError(f"grid must be a coupling.grid.CellGrid, got {type(grid).__name__}")
        if not isinstance(params, GasParams):
            raise InvalidInputError(f"params must be GasParams, got {type(params).__name__}")
        sp_ = SolverParams() if solver_params is None else solver_params
        if not isinstance(sp_, SolverParams):
            raise InvalidInputError(f"solver_params must be SolverParams, got {type(sp_).__name__}")
        if grid.r_in_m >= grid.r_out_m:   # CellGrid refuses this too; keep the solver's own guard
            raise InvalidInputError(f"inlet radius r_in_m={grid.r_in_m} must be < rim radius r_out_m={grid.r_out_m}")
        if grid.r_in_m / grid.h_m < sp_.min_inlet_radius_cells:
            raise InvalidInputError(
                f"grid cannot resolve the inlet: r_in/h = {grid.r_in_m / grid.h_m:.3g} cells < "
                f"min_inlet_radius_cells={sp_.min_inlet_radius_cells} (h_m={grid.h_m}, r_in_m={grid.r_in_m}); "
                f"refine the grid")
        self.grid = grid
        self.params = params
        self.solver_params = sp_
        self.stats = SolveStats()
        geo = boundary_geometry(grid, sp_.min_cut_fraction)
        self.geometry = geo
        m = geo.n_unknowns
        if m == 0:
            raise InvalidInputError("the grid has no active cell between the inlet and the rim")
        self._m = m
        self._frac = np.maximum(domain_area_fraction(grid), 0.5)
        # Cut faces that carry a Dirichlet value (the others are no-flux).
        cuts: list[tuple[str, CutFaces, float]] = []
        if sp_.inlet == "pressure":
            cuts.append(("inlet", geo.inlet_faces, params.p_inlet_pa))
        if sp_.rim == "open":
            cuts.append(("rim", geo.rim_faces, params.p_atm_pa))
        # Interior faces as masks of the whole-grid face arrays; flatnonzero order is the order
        # of geo.faces_a/faces_b (x faces first, row-major), so lists and arrays correspond.
        act2 = geo.active
        xflat = np.flatnonzero(act2[:, :-1] & act2[:, 1:])
        yflat = np.flatnonzero(act2[:-1, :] & act2[1:, :])
        assert xflat.size + yflat.size == geo.faces_a.size
        # Fixed CSR pattern of the m x m matrices: diagonal + both entries of each interior face.
        fa, fb = geo.faces_a, geo.faces_b
        rows = np.concatenate([np.arange(m), fa, fb])
        cols = np.concatenate([np.arange(m), fb, fa])
        tag = sp.csr_matrix((np.arange(1, rows.size + 1, dtype=float), (rows, cols)), shape=(m, m))
        tag.sort_indices()
        slot = np.empty(rows.size, dtype=np.int64)
        slot[tag.data.astype(np.int64) - 1] = np.arange(rows.size)
        self._indptr, self._indices = tag.indptr.copy(), tag.indices.copy()
        self._gather = np.argsort(slot)      # CSR position -> entry in (diag, ab, ba)
        self._slot_diag = slot[:m]
        # The ranks that share the linear solves (coupling/pressure/distributed.py): every rank
        # of ``comm`` runs the same Newton iteration; None or one rank: the serial solve.
        self._comm: Any = None
        self._reducer: Any = None
        self._dh: Any = None
        if comm is not None and comm.Get_size() > 1:
            from coupling.pressure.distributed import MIN_ROWS_PER_RANK, Reducer, split
            self._comm = comm.Dup()          # the solver's messages never meet the caller's
            self._reducer = Reducer(self._comm)
        # This rank's block of rows (unknowns [lo, hi)): the residual, the Jacobian and the CG
        # vectors are formed for it alone when the solve is shared (the finest level's block of
        # distributed.py); all the rows otherwise, and on grids too small to distribute.
        lo, hi = 0, m
        if self._comm is not None and m >= MIN_ROWS_PER_RANK * self._comm.Get_size():
            off = split(m, self._comm.Get_size())
            lo, hi = int(off[self._comm.Get_rank()]), int(off[self._comm.Get_rank() + 1])
            # where each rank's rows sit in the whole matrix's CSR data (the AMG set-up's
            # whole Jacobian is gathered from the ranks' rows)
            ends = self._indptr[off].astype(np.int64)
            self._entry_counts, self._entry_displs = np.diff(ends), ends[:-1]
        self._split_rows = (lo, hi) != (0, m)
        a, b = int(self._indptr[lo]), int(self._indptr[hi])
        self._indptr_rows = (self._indptr[lo:hi + 1] - a).astype(self._indptr.dtype)
        self._indices_rows = self._indices[a:b]
        self._slot_diag_rows = self._slot_diag[lo:hi] - a
        # The grid rows each assembly runs on (coupling/pressure/band.py): the whole grid, and
        # when the rows are split, this rank's band of rows (its block and one row around it).
        n = grid.n
        self._whole = make_band(geo, n, 0, m, xflat, yflat, self._gather, cuts)
        self._band = (make_band(geo, n, lo, hi, xflat, yflat, self._gather[a:b], cuts)
                      if self._split_rows else self._whole)
        self._rows = self._band.rows
        # AMG state.
        self._disagreements = 0               # shared solves whose inputs the ranks had apart
        self._ml: pyamg.MultilevelSolver | None = None
        self._aggregation = Aggregation()     # the aggregates repeat from set-up to set-up
        self._ml_diag: NDArray[np.float64] | None = None
        self._rebuild_next = True
        self._builds = 0
        self._last_solid_fraction: NDArray[np.float64] | None = None
        self._last_phi: NDArray[np.float64] | None = None    # on self._band's slab
        # Last step's (input pressure, output pressure, dt) on the active cells, for the
        # extrapolated Newton start when the caller chains steps.
        self._history: tuple[NDArray[np.float64], NDArray[np.float64], float] | None = None

    # ------------------------------------------------------------------ public API
    def initial_pressure(self) -> NDArray[np.float64]:
        """P_atm everywhere except the inlet hole, which holds P_atm + overpressure [Pa]."""
        P = np.full(self.grid.shape, self.params.p_atm_pa)
        if self.solver_params.inlet == "pressure":
            P[self.geometry.inlet] = self.params.p_inlet_pa
        return P

    def step(self, pressure_pa: ArrayLike, solid_fraction_2d: ArrayLike, ux: ArrayLike, uy: ArrayLike,
             dt_s: float, *, solid_fraction_old_2d: ArrayLike | None = None) -> NDArray[np.float64]:
        """Advance the pressure over one implicit interval of ``dt_s`` seconds.

        Parameters
        ----------
        pressure_pa : grid.shape
            Absolute pressure at the start of the interval [Pa] (also the Newton start).
        solid_fraction_2d : grid.shape
            2D solid fraction at the END of the interval (``exchange.deposit``).
        ux, uy : grid.shape
            Solid velocity [m/s] (``exchange.deposit``).
        dt_s : float
            Interval [s].
        solid_fraction_old_2d : grid.shape, optional
            Solid fraction at the START of the interval, for the gas storage phi P. Default:
            the solid fraction of the previous ``step``/``steady`` call, or, on the first
            call, ``solid_fraction_2d`` (porosity frozen over the interval).

        Returns
        -------
        New absolute pressure [Pa], grid.shape. Raises NumericalError if Newton does not
        converge to ``tol_pa`` in ``max_newton_iterations``.
        """
        t0 = time.perf_counter()
        if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and dt_s > 0):
            raise InvalidInputError(f"dt_s must be a positive finite number of seconds, got {dt_s!r}")
        P_old = self._check_pressure(pressure_pa)
        rho_new = self._check_solid_fraction("solid_fraction_2d", solid_fraction_2d)
        if solid_fraction_old_2d is not None:
            rho_old = self._check_solid_fraction("solid_fraction_old_2d", solid_fraction_old_2d)
        elif self._last_solid_fraction is not None:
            rho_old = self._last_solid_fraction
        else:
            rho_old = rho_new
        ux = self._check_velocity("ux", ux)
        uy = self._check_velocity("uy", uy)
        if self._comm is not None:
            P_old, rho_new, rho_old, ux, uy = self._agree(P_old, rho_new, rho_old, ux, uy)
        guess = None
        act = self.geometry.cell_of_unknown
        if self._history is not None:
            p_in, p_out, dt_prev = self._history
            P_act = P_old.ravel()[act]
            if np.array_equal(P_act, p_out):
                # The caller continues from our last result: start Newton from the linear
                # extrapolation in time, which is much closer to the answer than P^n.
                guess = P_act + (p_out - p_in) * (float(dt_s) / dt_prev)
                guess = np.maximum(guess, 0.5 * P_act)
        P = self._newton(P_old, rho_new, rho_old, ux, uy, float(dt_s), "step", t0, guess)
        self._history = (P_old.ravel()[act].copy(), P.ravel()[act].copy(), float(dt_s))
        self._last_solid_fraction = rho_new.copy()
        return P

    def forget_history(self) -> None:
        """Drop what the solver carries from one call to the next (the AMG hierarchy, the
        Newton warm start, the last solid fraction): the next call starts as a fresh solver
        would. A checkpoint does this (coupling/run/checkpoint.py), so that a run resumed from
        it, whose solver is fresh, gives the numbers of the run that wrote it."""
        self._ml = None
        self._dh = None
        self._ml_diag = None
        self._rebuild_next = True
        self._history = None
        self._last_solid_fraction = None
        self._last_phi = None

    def steady(self, solid_fraction_2d: ArrayLike, *,
               pressure_guess_pa: ArrayLike | None = None) -> NDArray[np.float64]:
        """Steady pressure [Pa] on a frozen layer: div(P kappa/mu grad P) = 0 (no solid motion).

        Linear in Q = P^2 (the Kirchhoff form); solved by CG+AMG to ``tol_pa``.
        ``pressure_guess_pa`` is the starting guess (default ``initial_pressure()``).
        """
        t0 = time.perf_counter()
        sp_ = self.solver_params
        if sp_.inlet == "closed" and sp_.rim == "closed":
            raise InvalidInputError("steady: with inlet and rim both closed the steady pressure is undefined")
        rho = self._check_solid_fraction("solid_fraction_2d", solid_fraction_2d)
        P0 = self.initial_pressure() if pressure_guess_pa is None else self._check_pressure(pressure_guess_pa)
        if self._comm is not None:
            rho, P0 = self._agree(rho, P0)
        zero = np.zeros(self.grid.shape)
        P = self._newton(P0, rho, rho, zero, zero, None, "steady", t0)
        self._last_solid_fraction = rho.copy()
        return P

    def boundary_fluxes(self, pressure_pa: ArrayLike, solid_fraction_2d: ArrayLike, ux: ArrayLike | None = None,
                        uy: ArrayLike | None = None) -> GasFlux:
        """Gas flow in through the inlet and out through the rim for a pressure field.

        Volume at P_atm [m^3/s] and mass [kg/s]; includes the gas carried by the solid when
        ``ux``, ``uy`` are given. See ``GasFlux``.
        """
        P = self._check_pressure(pressure_pa)
        rho = self._check_solid_fraction("solid_fraction_2d", solid_fraction_2d)
        zero = np.zeros(self.grid.shape)
        ux = zero if ux is None else self._check_velocity("ux", ux)
        uy = zero if uy is None else self._check_velocity("uy", uy)
        phi, kappa = self._coefficients(rho)
        return self._fluxes(P, phi, kappa, ux, uy, self._whole)

    def pressure_at(self, pressure_pa: ArrayLike, x_m: ArrayLike, y_m: ArrayLike) -> NDArray[np.float64]:
        """Pressure [Pa] interpolated (bilinear) at points (x, y) [m]."""
        return interpolate_cell_field(self.grid, self._check_pressure(pressure_pa),
                                      np.atleast_1d(np.asarray(x_m, float)),
                                      np.atleast_1d(np.asarray(y_m, float)))

    def pressure_at_radius(self, pressure_pa: ArrayLike, r_m: float, angle_rad: float | None = None,
                           n_angles: int = 256) -> float:
        """Pressure [Pa] at radius ``r_m``: at one angle (a point sensor) or, if ``angle_rad``
        is None, averaged over ``n_angles`` points of the circle.

        The paper's two sensors are at the inlet (r = 0 gives the inlet pressure) and in the
        middle of the cell (e.g. r = r_out/2).
        """
        if not (math.isfinite(r_m) and r_m >= 0):
            raise InvalidInputError(f"r_m must be a finite radius >= 0, got {r_m!r}")
        if angle_rad is None:
            a = 2 * np.pi * np.arange(n_angles) / n_angles
        else:
            a = np.array([float(angle_rad)])
        return float(np.mean(self.pressure_at(pressure_pa, r_m * np.cos(a), r_m * np.sin(a))))

    def gas_content_m3(self, pressure_pa: ArrayLike, solid_fraction_2d: ArrayLike) -> float:
        """Gas in the active cells as volume at P_atm [m^3]: sum phi P h^2 d / P_atm."""
        P = self._check_pressure(pressure_pa)
        rho = self._check_solid_fraction("solid_fraction_2d", solid_fraction_2d)
        phi, _ = self._coefficients(rho)
        act = self.geometry.cell_of_unknown
        return float(np.sum(phi.ravel()[act] * P.ravel()[act]) * self.grid.cell_area_m2
                     * self.params.gap_m / self.params.p_atm_pa)

    def _agree(self, *fields: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
        """The same fields on every rank of a shared solve: the replicated Newton iteration
        needs them equal to the bit (or the ranks' decisions could part). A fingerprint of
        each (the wrapping sum and the xor of its bits) is compared over the ranks; when one
        differs (a caller whose ranks formed a field apart), rank 0's fields are broadcast."""
        comm = self._comm
        mine = []
        for f in fields:
            bits = np.ascontiguousarray(f, dtype=np.float64).view(np.uint64).ravel()
            mine.append((int(np.add.reduce(bits, dtype=np.uint64)), int(np.bitwise_xor.reduce(bits))))
        if all(other == mine for other in comm.allgather(mine)):
            return fields
        self._disagreements += 1
        return tuple(comm.bcast(np.ascontiguousarray(f) if comm.Get_rank() == 0 else None, root=0)
                     for f in fields)

    # ------------------------------------------------------------------ validation
    def _check_field(self, name: str, a: ArrayLike) -> NDArray[np.float64]:
        a = np.asarray(a, dtype=float)
        if a.shape != self.grid.shape:
            raise InvalidInputError(f"{name} must have the grid's shape {self.grid.shape}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            j, i = np.argwhere(~np.isfinite(a))[0]
            raise InvalidInputError(f"{name} must be finite: cell (j={j}, i={i}) holds {a[j, i]!r}")
        return a

    def _check_pressure(self, p: ArrayLike) -> NDArray[np.float64]:
        p = self._check_field("pressure_pa", p)
        if p.min() <= 0:
            j, i = np.unravel_index(int(np.argmin(p)), p.shape)
            raise InvalidInputError(
                f"pressure_pa must be ABSOLUTE and > 0 Pa: cell (j={j}, i={i}) holds {p[j, i]!r}")
        return p

    def _check_solid_fraction(self, name: str, rho: ArrayLike) -> NDArray[np.float64]:
        rho = self._check_field(name, rho)
        lo, hi = rho.min(), rho.max()
        if lo < 0:
            j, i = np.unravel_index(int(np.argmin(rho)), rho.shape)
            raise InvalidInputError(f"{name} must be >= 0: cell (j={j}, i={i}) holds {lo!r}")
        if hi > self.solver_params.max_solid_fraction_2d:
            j, i = np.unravel_index(int(np.argmax(rho)), rho.shape)
            raise InvalidInputError(
                f"{name} = {hi!r} in cell (j={j}, i={i}) exceeds max_solid_fraction_2d="
                f"{self.solver_params.max_solid_fraction_2d} (discs overlap too deeply, or the deposit is wrong)")
        return rho

    def _check_velocity(self, name: str, u: ArrayLike) -> NDArray[np.float64]:
        return self._check_field(name, u)

    # ------------------------------------------------------------------ discretisation
    def _coefficients(self, rho2d: NDArray[np.float64], band: Band | None = None
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Porosity and permeability [m^2] per cell of the band's slab (default: the whole
        grid) from the 2D solid fraction (whole grid)."""
        b = self._whole if band is None else band
        # Solid fraction of the bed part of the cell (cells cut by a circle), capped at
        # max_solid_fraction_2d so that a field that is NOT zero in the hole part of a cut cell
        # (e.g. a uniform field given by hand) cannot yield phi <= 0 or kappa <= 0.
        rho3 = (2.0 / 3.0) * np.minimum(b.slab(rho2d) / b.slab(self._frac), self.solver_params.max_solid_fraction_2d)
        phi = 1.0 - rho3
        kappa = carman_kozeny(rho3, self.params.bead_radius_m, self.params.rho_min_3d)
        return phi, kappa

    def _diffusion(self, kappa: NDArray[np.float64], band: Band
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                              list[NDArray[np.float64]]]:
        """The band's entries of K (for ``_assemble``), K's diagonal and the vector g of
        boundary terms on the band's own unknowns, and the transmissibilities of its cut faces.
        ``kappa``: on the band's slab."""
        mu = self.params.viscosity_pa_s
        # Kirchhoff flux kappa/(2 mu) (Q_b - Q_a) per unit depth: face length h / distance h = 1;
        # harmonic mean of kappa for fluxes in series. Formed on the slab's face arrays
        # (contiguous, fast), masked to the faces between two active cells.
        kx0, kx1 = kappa[:, :-1], kappa[:, 1:]
        Tx = kx0 * kx1 / ((kx0 + kx1) * mu)
        Tx *= band.xmask
        ky0, ky1 = kappa[:-1, :], kappa[1:, :]
        Ty = ky0 * ky1 / ((ky0 + ky1) * mu)
        Ty *= band.ymask
        T = np.concatenate((Tx.ravel()[band.xflat], Ty.ravel()[band.yflat]))
        diag = self._face_sum(band, Tx, Tx, Ty, Ty)
        n_own = band.n_own
        g = np.zeros(n_own)
        k = kappa.ravel()
        cut_T = []
        for cut in band.cuts:
            cf, p_b = cut.faces, cut.p_b
            Tb = k[cf.cell] / (2.0 * mu * cf.theta)
            diag += np.bincount(cf.unknown, Tb, n_own)
            g += np.bincount(cf.unknown, Tb * p_b * p_b, n_own)
            cut_T.append(Tb)
        return np.concatenate((diag, -T, -T)), diag, g, cut_T

    @staticmethod
    def _assemble(entries: NDArray[np.float64], band: Band) -> NDArray[np.float64]:
        """CSR data of the band's own rows from the band's ``entries`` = (diagonal, (a, b) and
        (b, a) entries of the slab's interior faces) concatenated."""
        return entries[band.gather]

    def _face_sum(self, band: Band, xa: NDArray[np.float64], xb: NDArray[np.float64], ya: NDArray[np.float64],
                  yb: NDArray[np.float64]) -> NDArray[np.float64]:
        """Per own unknown of the band: sum of x-face values where it is the left cell (xa) or
        the right cell (xb), and likewise for y faces; arrays of the slab's face shapes."""
        d = np.zeros((band.j1 - band.j0, self.grid.n))
        d[:, :-1] += xa
        d[:, 1:] += xb
        d[:-1, :] += ya
        d[1:, :] += yb
        return d.ravel()[band.cells]

    def _matrix(self, data: NDArray[np.float64]) -> sp.csr_matrix:
        return sp.csr_matrix((data, self._indices, self._indptr), shape=(self._m, self._m))

    def _row_matrix(self, data: NDArray[np.float64]) -> sp.csr_matrix:
        """This rank's rows (all columns) from their CSR data (``_assemble`` on ``self._band``)."""
        if not self._split_rows:
            return self._matrix(data)
        return sp.csr_matrix((data, self._indices_rows, self._indptr_rows),
                             shape=(self._rows.stop - self._rows.start, self._m))

    def _advection(self, phi: NDArray[np.float64], ux: NDArray[np.float64], uy: NDArray[np.float64], band: Band
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                              list[tuple[NDArray[np.float64], NDArray[np.float64]]]]:
        """Upwind advection of phi P by the solid velocity, as an operator on the unknowns.

        ``phi``, ``ux``, ``uy`` on the band's slab. Returns (entries, diag, c, cut): the
        band's entries of C (for ``_assemble``), and on its own unknowns C's diagonal and the
        constant vector c such that the net advective outflow [Pa m^2/s per unit depth] of
        the active cells is C @ P + c, and for each Dirichlet cut of the band the per-face
        (coefficient of P_A, constant) of the outflow through the cut face. The face velocity
        is the mean of the two cells' velocities; faces on a closed circle carry nothing (no
        penetration).
        """
        h = self.grid.h_m
        uxf, uyf, phif = ux.ravel(), uy.ravel(), phi.ravel()
        ufx = (ux[:, :-1] + ux[:, 1:]) * (0.5 * h)           # +x velocity on x faces, times h
        ufx *= band.xmask
        ufy = (uy[:-1, :] + uy[1:, :]) * (0.5 * h)
        ufy *= band.ymask
        fwdx = np.maximum(ufx, 0.0) * phi[:, :-1]            # carried from a to b (+x)
        bwdx = np.maximum(-ufx, 0.0) * phi[:, 1:]            # carried from b to a
        fwdy = np.maximum(ufy, 0.0) * phi[:-1, :]
        bwdy = np.maximum(-ufy, 0.0) * phi[1:, :]
        fwd = np.concatenate((fwdx.ravel()[band.xflat], fwdy.ravel()[band.yflat]))
        bwd = np.concatenate((bwdx.ravel()[band.xflat], bwdy.ravel()[band.yflat]))
        diag = self._face_sum(band, fwdx, bwdx, fwdy, bwdy)
        n_own = band.n_own
        c = np.zeros(n_own)
        cut = []
        for bc in band.cuts:
            cf, p_b = bc.faces, bc.p_b
            uo = np.where(cf.axis == 0, uxf[cf.cell] + uxf[cf.other], uyf[cf.cell] + uyf[cf.other])
            uo = uo * (0.5 * h) * cf.sign                        # outward from the active cell
            coef = np.maximum(uo, 0.0) * phif[cf.cell]
            const = np.minimum(uo, 0.0) * phif[cf.other] * p_b
            diag += np.bincount(cf.unknown, coef, n_own)
            c += np.bincount(cf.unknown, const, n_own)
            cut.append((coef, const))
        return np.concatenate((diag, -bwd, -fwd)), diag, c, cut

    def _full(self, P_act: NDArray[np.float64]) -> NDArray[np.float64]:
        """Full-grid pressure: active values, boundary pressure in inactive cells."""
        geo = self.geometry
        P: NDArray[np.float64] = np.empty(self.grid.n * self.grid.n)
        P[geo.cell_of_unknown] = P_act
        p_in = self.params.p_inlet_pa
        p_out = self.params.p_atm_pa
        if self.solver_params.inlet == "closed":
            p_in = float(np.mean(P_act[geo.inlet_faces.unknown])) if geo.inlet_faces.unknown.size else p_out
        if self.solver_params.rim == "closed":
            p_out = float(np.mean(P_act[geo.rim_faces.unknown])) if geo.rim_faces.unknown.size else p_in
        P = P.reshape(self.grid.shape)
        P[geo.inlet] = p_in
        P[geo.outside] = p_out
        return P

    def _fluxes(self, Pfull: NDArray[np.float64], phi: NDArray[np.float64], kappa: NDArray[np.float64],
                ux: NDArray[np.float64], uy: NDArray[np.float64], band: Band,
                cut_T: list[NDArray[np.float64]] | None = None,
                cut_adv: list[tuple[NDArray[np.float64], NDArray[np.float64]]] | None = None) -> GasFlux:
        """Inlet and rim flows of the pressure ``Pfull`` (whole grid); ``phi``, ``kappa``,
        ``ux``, ``uy`` on the band's slab. A band of this rank's rows (a shared solve) sums its
        cut faces' flows with the other ranks'."""
        if cut_T is None:
            cut_T = self._diffusion(kappa, band)[3]
        if cut_adv is None and (np.any(ux) or np.any(uy)):
            cut_adv = self._advection(phi, ux, uy, band)[3]
        Pf = band.slab(Pfull).ravel()
        out = {"inlet": 0.0, "rim": 0.0}
        for k, (bc, Tb) in enumerate(zip(band.cuts, cut_T)):
            cf, p_b = bc.faces, bc.p_b
            Pa = Pf[cf.cell]
            total = float(np.sum(Tb * (Pa * Pa - p_b * p_b)))          # Darcy outflow
            if cut_adv is not None:
                coef, const = cut_adv[k]
                total += float(np.sum(coef * Pa + const))               # carried by the solid
            out[bc.name] += total
        if not band.whole:
            both = self._reducer.sum(np.array([out["inlet"], out["rim"]]))
            out = {"inlet": float(both[0]), "rim": float(both[1])}
        scale = self.params.gap_m / self.params.p_atm_pa         # Pa m^2/s per depth -> m^3/s at P_atm
        rho_air = self.params.air_density_atm_kg_m3
        inlet = -out["inlet"] * scale
        rim = out["rim"] * scale
        return GasFlux(inlet_m3_s=inlet, rim_m3_s=rim, inlet_kg_s=inlet * rho_air, rim_kg_s=rim * rho_air)

    # ------------------------------------------------------------------ linear algebra
    def _linear_solve(self, J: sp.csr_matrix, diag: NDArray[np.float64], b: NDArray[np.float64],
                      stats: SolveStats, to_pa: NDArray[np.float64], full_jacobian: Any = None,
                      symmetric: bool = True) -> tuple[NDArray[np.float64], int, bool, float]:
        """Solve J x = b (x a correction of Q = P^2); ``to_pa`` converts x to Pa (1/(2P)).

        J, b and ``diag`` (J's diagonal) are this rank's rows (all of them unless the solve is
        shared); ``full_jacobian()`` is the whole symmetric part of J (diffusion, storage,
        advective outflow) for an AMG set-up; ``symmetric``: CG, else BiCGStab. Returns (x of
        all unknowns, iterations, tiny, error estimate [Pa]): ``tiny`` when the first CG
        iterate already changes the pressure by less than tol_pa/4 (Newton has converged).
        """
        sp_ = self.solver_params
        if not self._rebuild_next and self._ml is not None and self._ml_diag is not None:
            moved = np.abs(diag - self._ml_diag) / self._ml_diag
            change = (float(np.mean(moved)) if not self._split_rows     # the ranks agree on the sum
                      else self._reducer.sum_scalar(float(np.sum(moved))) / self._m)
            if change > sp_.amg_rebuild_diagonal_change:
                self._rebuild_next = True
        for attempt in (0, 1):
            if self._rebuild_next or self._ml is None:
                ts = time.perf_counter()
                self._ml = build_hierarchy(J if symmetric and not self._split_rows else full_jacobian(),
                                           self._aggregation)
                if self._split_rows:
                    if self._dh is None or not self._dh.refresh(self._ml):
                        from coupling.pressure.distributed import DistributedHierarchy
                        self._dh = DistributedHierarchy(self._ml, self._comm, self._reducer)
                else:
                    self._ml.levels[0].A = J   # the finest level smooths with the matrix solved
                self._ml_diag = diag.copy()
                self._builds += 1
                self._rebuild_next = False
                stats.hierarchy_rebuilt = True
                stats.setup_time_s += time.perf_counter() - ts
                fresh = True
            else:
                # Reuse: the finest level smooths with the CURRENT matrix (set_finest_rows below
                # when shared); the coarse levels keep the Galerkin products of the matrix the
                # hierarchy was built from.
                if not self._split_rows:
                    self._ml.levels[0].A = J
                fresh = False
            # BiCGStab's error estimate (from its irregular steps) read about 2x low against a
            # 0.001 Pa solve at full scale: it gets half the share of the tolerance
            etol = (0.25 if symmetric else BICGSTAB_ERROR_SHARE) * sp_.tol_pa
            if self._split_rows:               # shared by the ranks: the same result on each
                self._dh.set_finest_rows(J)
                rows = self._rows
                solve = self._dh.pcg if symmetric else self._dh.bicgstab
                x, its, ok, rel, tiny, err = solve(b, sp_.linear_rtol, sp_.max_linear_iterations,
                                                   to_pa[rows], etol, 0.25 * sp_.tol_pa)
            else:
                solve_s = pcg if symmetric else bicgstab
                x, its, ok, rel, tiny, err = solve_s(J, b, self._ml, sp_.linear_rtol, sp_.max_linear_iterations,
                                                     to_pa, etol, 0.25 * sp_.tol_pa)
            if ok and np.all(np.isfinite(x)):
                # The residual rate says how good the preconditioner is only when CG ran down
                # to rtol; a solve stopped early by the Pa step tolerance has a large final
                # residual whatever the hierarchy (that read as "drifted" and rebuilt it every
                # other step at full scale), so there only a long solve asks for a rebuild.
                if rel <= sp_.linear_rtol:
                    drifted = its >= 3 and rel ** (1.0 / its) > sp_.amg_rebuild_contraction
                else:
                    drifted = its >= 12
                if drifted:
                    self._rebuild_next = True
                return x, its, tiny, err
            if fresh or attempt == 1:
                raise NumericalError(
                    f"pressure solver: CG+AMG did not reach rtol={sp_.linear_rtol} in "
                    f"{sp_.max_linear_iterations} iterations (relative residual {rel:.3g}) with a fresh AMG hierarchy")
            self._rebuild_next = True
        raise AssertionError("unreachable")

    # ------------------------------------------------------------------ Newton
    def _newton(self, P_start_full: NDArray[np.float64], rho_new: NDArray[np.float64], rho_old: NDArray[np.float64],
                ux: NDArray[np.float64], uy: NDArray[np.float64], dt: float | None, kind: str, t0: float,
                guess: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        sp_ = self.solver_params
        prm = self.params
        geo = self.geometry
        act = geo.cell_of_unknown
        h2 = self.grid.cell_area_m2
        stats = SolveStats(kind=kind)
        # Everything below is formed on this rank's band (coupling/pressure/band.py): its rows'
        # unknowns ("own" vectors) and the grid rows around them; the whole grid unless the
        # solve is shared. Vectors over all the unknowns: the pressure P, Q = P^2, the update.
        band = self._band
        rows = band.rows
        phi_new, kappa = self._coefficients(rho_new, band)
        if rho_old is rho_new:
            phi_old = phi_new
        elif (self._last_phi is not None and self._last_solid_fraction is not None
              and (rho_old is self._last_solid_fraction or np.array_equal(rho_old, self._last_solid_fraction))):
            phi_old = self._last_phi                  # computed by the previous call
        else:
            phi_old, _ = self._coefficients(rho_old, band)
        self._last_phi = phi_new
        ent_K, diag_K, g, cut_T = self._diffusion(kappa, band)
        data_K = self._assemble(ent_K, band)
        K = self._row_matrix(data_K)
        P_old_act = P_start_full.ravel()[act]
        P_old_own = P_old_act[rows]
        moving = bool(np.any(ux) or np.any(uy))
        phi_own = phi_new.ravel()[band.cells]
        if dt is None:
            mcoef = np.zeros(band.n_own)
            store_old = np.zeros(band.n_own)
        else:
            mcoef = h2 * phi_own / dt
            store_old = h2 * phi_old.ravel()[band.cells] * P_old_own / dt
        ux_b, uy_b = band.slab(ux), band.slab(uy)
        if moving:
            ent_C, adv_diag, c_adv, cut_adv = self._advection(phi_new, ux_b, uy_b, band)
            data_C = self._assemble(ent_C, band)
            C = self._row_matrix(data_C)
        else:
            cut_adv = None
        P = P_old_act.copy() if guess is None else guess.copy()
        Q = P * P
        if not self._split_rows:
            scale = (norm(g) + norm(store_old) + norm(mcoef * P)) or 1.0
        else:                                 # the same norms of the whole vectors on every rank
            sq = self._reducer.sum(np.array([float(np.einsum("i,i->", v, v))
                                             for v in (g, store_old, mcoef * P[rows])]))
            scale = float(np.sum(np.sqrt(sq))) or 1.0

        def residual(Qv: NDArray[np.float64], Pv: NDArray[np.float64]) -> NDArray[np.float64]:
            """The residual of this rank's rows (Qv, Pv: all unknowns)."""
            R = K @ Qv - g
            if dt is not None:
                R += mcoef * Pv[rows] - store_old
            if moving:
                R += C @ Pv + c_adv
            return R

        def full_jacobian() -> sp.csr_matrix:
            """The whole Jacobian at the current P without the advection's inflow coupling (its
            symmetric part: diffusion, storage and outflow on the diagonal), for an AMG set-up."""
            rows_data = data_K.copy()
            rows_data[self._slot_diag_rows] += jd
            if not self._split_rows:              # this rank's rows are all the rows
                return self._matrix(rows_data)
            # a shared solve: each rank's rows (the same numbers as the whole grid's assembly,
            # tests/unit/test_pressure_band.py), gathered on every rank
            from mpi4py import MPI
            data = np.empty(self._indices.size)
            self._comm.Allgatherv(rows_data, [data, self._entry_counts, self._entry_displs, MPI.DOUBLE])
            return self._matrix(data)

        converged = False
        for it in range(1, sp_.max_newton_iterations + 1):
            R = residual(Q, P)
            P_own = P[rows]
            jd = mcoef / (2.0 * P_own)
            if moving:
                jd = jd + adv_diag / (2.0 * P_own)
            data = data_K.copy()
            data[self._slot_diag_rows] += jd
            if moving:
                # The whole advection in the Jacobian: d(C P)/dQ = C diag(1/2P), its inflow
                # (off-diagonal) part too; J is then not symmetric and is solved by BiCGStab.
                # Left out (as until the ninth session), it made Newton converge linearly at the
                # cell CFL rate and cost 2-3 iterations per interval at full scale.
                off = data_C * (0.5 / P)[self._indices_rows]
                off[self._slot_diag_rows] = 0.0           # the diagonal is in jd already
                data += off
            J = self._row_matrix(data)
            dQ, its, tiny, lin_err = self._linear_solve(J, diag_K + jd, -R, stats, 0.5 / P, full_jacobian,
                                                        symmetric=not moving)
            stats.linear_iterations.append(its)
            Qn = Q + dQ
            lam = 1.0
            while np.any(Qn <= 0.0):          # keep the pressure positive (damped Newton)
                lam *= 0.5
                if lam < 1e-3:
                    raise NumericalError(
                        f"pressure solver ({kind}): Newton update drives the pressure non-positive "
                        f"(min Q {float(np.min(Q + dQ)):.3g} Pa^2) even damped 1000x")
                Qn = Q + lam * dQ
            Pn = np.sqrt(Qn)
            upd = float(np.max(np.abs(Pn - P)))
            if not math.isfinite(upd):
                raise NumericalError(f"pressure solver ({kind}): the pressure became non-finite at Newton iteration {it}")
            # A-posteriori estimate of the error left after this update [Pa]: the linear
            # solver's error plus what the Jacobian leaves out, the curvature of P = sqrt(Q),
            # bounded through the discrete maximum principle by the storage diagonal (J is an
            # M-matrix plus a positive diagonal): dP^2 / 2P.
            dP = upd
            est = lin_err
            if dt is not None:
                est += dP * dP / (2.0 * float(np.min(Pn)))
            Q, P = Qn, Pn
            stats.newton_iterations = it
            stats.max_update_pa = upd
            stats.error_estimate_pa = est
            if (upd <= sp_.tol_pa or tiny or est <= sp_.tol_pa) and lam == 1.0:
                converged = True
                break
        if not converged:
            raise NumericalError(
                f"pressure solver ({kind}): Newton did not converge in {sp_.max_newton_iterations} iterations: "
                f"last pressure update {stats.max_update_pa:.3g} Pa > tol_pa={sp_.tol_pa} "
                f"(dt_s={dt}, pressure range {float(P.min()):.6g}..{float(P.max()):.6g} Pa)")
        R = residual(Q, P)
        stats.residual = (norm(R) if not self._split_rows
                          else math.sqrt(self._reducer.sum_scalar(float(np.einsum("i,i->", R, R))))) / scale
        Pfull = self._full(P)
        stats.flux = self._fluxes(Pfull, phi_new, kappa, ux_b, uy_b, band, cut_T, cut_adv)
        # the gas in the layer (sum phi P h^2 d / P_atm, as gas_content_m3) and its change
        P_own = P[rows]
        stored_now = phi_own * P_own
        sums = [float(np.sum(stored_now))]
        if dt is not None:
            sums.append(float(np.sum(stored_now - phi_old.ravel()[band.cells] * P_old_own)))
        if self._split_rows:
            sums = [float(v) for v in self._reducer.sum(np.array(sums))]
        stats.gas_content_m3 = sums[0] * h2 * prm.gap_m / prm.p_atm_pa
        if dt is not None:
            stats.gas_storage_rate_m3_s = sums[1] * h2 / dt * prm.gap_m / prm.p_atm_pa
        net = stats.flux.inlet_m3_s - stats.flux.rim_m3_s
        big = max(abs(stats.gas_storage_rate_m3_s), abs(stats.flux.inlet_m3_s), abs(stats.flux.rim_m3_s))
        stats.mass_imbalance = (stats.gas_storage_rate_m3_s - net) / big if big > 0 else 0.0
        stats.hierarchy_builds = self._builds
        stats.solve_time_s = time.perf_counter() - t0
        self.stats = stats
        return Pfull
