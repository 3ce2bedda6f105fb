"""The case file of an injection run: every physical and numerical parameter, with units.

A case is a folder ``cases/<name>/`` holding ``case.toml``. Tables:

``[cell]``       geometry (coupling.prepare.params.CellParams): r_in_m, r_out_m, gap_m
``[packing]``    preparation (coupling.prepare.params.PackingParams)
``[injection]``  InjectionParams: overpressure_pa, duration_s, ...
``[gas]``        AirParams: viscosity, real bead radius, Carman-Kozeny cutoff
``[grains]``     GrainParams: glass density
``[friction]``   FrictionParams: gamma, lambda (eq. 1), gravity, stress refresh
``[numerics]``   NumericsParams: contact stiffness, damping, time step, coupling interval, grid
``[output]``     OutputParams: snapshot interval, VTK, figures
``[measure]``    coupling.measure.MeasureParams: thresholds of the paper's measures
``[solver]``     coupling.pressure.SolverParams: tolerances of the pressure solver
``[engine]``     EngineParams: the DEM engine, LIGGGHTS (default) or LAMMPS

Unknown tables and keys are refused, as are missing required keys and wrong types
(coupling.config). The resolved case (every default filled in) is saved with each run.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from coupling.config import CASE_TABLES, dump_toml, from_table, read_toml, require_positive, to_table
from coupling.errors import UserError
from coupling.measure import MeasureParams
from coupling.prepare.params import CellParams, PackingParams
from coupling.pressure import GasParams, SolverParams
from coupling.constants import P_ATM_PA, RHO_GLASS_KG_M3, RHO_MIN_2D, RHO_MIN_3D


@dataclass(frozen=True, kw_only=True)
class InjectionParams:
    """The injection (paper section II-III).

    overpressure_pa : inlet overpressure above atmospheric [Pa] (paper: 1.26, 2.34, 2.58, 3.0 kPa).
    duration_s : simulated time after the valve opens [s].
    p_atm_pa : atmospheric pressure at the rim [Pa].
    packing_dir : optional folder of a prepared packing (relative to the case file); when
        absent the packing is prepared (or reused) in ``cases/<name>/packing``.
    stop_when_settled : end the run before ``duration_s`` at the first snapshot where an
        empty finger has broken through to the rim, or where the empty structure has not
        grown for ``[measure] stable_window_s`` and at most 0.1 % of the grains still move
        faster than 1 mm/s (summary.json says which: end_reason = duration, settled,
        breakthrough, or emptied when every grain has left).
    initial_stress : the layer's stress when the valve opens: "none" (the prepared packing
        as it is, stress-free: the paper's numerical preparation, IV.B) or "filling" (the
        experiment's: the weight of the layer in the standing cell, carried to the plates
        by the Janssen effect and locked in by their static friction when the cell is laid
        flat; coupling/run/filling.py).
    fill_s : longest DEM time of the standing cell for "filling" [s]; it ends earlier once
        the gravity has reached g and 99 % of the grains move slower than 1 mm/s.
    fill_ramp_s : time over which the in-plane gravity of the standing cell grows from 0 to
        g [s] (a slow filling: the friction is mobilised as the weight arrives). In the
        0.15 m cell the stress it leaves converges for ramps of 0.2 s and more (1.32x the
        Janssen stress at 0.2 s, 1.25x at 0.4 s, 1.96x at 30 ms); at full scale the stacking's
        own collapse (12 mm) locks in 3x whatever the ramp, but the standing stage ends at
        rest (docs/validation.md, bench/diag_filling.py).
    """

    overpressure_pa: float
    duration_s: float = 0.3
    p_atm_pa: float = P_ATM_PA
    packing_dir: str | None = None
    stop_when_settled: bool = True
    initial_stress: str = "none"
    fill_s: float = 0.25
    fill_ramp_s: float = 0.2

    def __post_init__(self):
        require_positive(self, "duration_s", "p_atm_pa", "fill_s")
        if not (math.isfinite(self.fill_ramp_s) and 0 <= self.fill_ramp_s <= self.fill_s):
            raise ValueError(f"fill_ramp_s must lie in [0, fill_s], got {self.fill_ramp_s!r}")
        if self.initial_stress not in ("none", "filling"):
            raise ValueError(f'initial_stress must be "none" or "filling", got {self.initial_stress!r}')
        if not (math.isfinite(self.overpressure_pa) and self.overpressure_pa >= 0):
            raise ValueError(f"overpressure_pa must be >= 0 Pa, got {self.overpressure_pa!r}")


@dataclass(frozen=True, kw_only=True)
class AirParams:
    """Air and the real beads (eq. 2-3). viscosity_pa_s [Pa s]; bead_radius_m: radius of the
    REAL beads in Carman-Kozeny [m] (75-150 um diameters -> 56 um); rho_min_3d: cutoff of
    the 3D solid fraction in the permeability; air_density_atm_kg_m3 [kg/m^3] (for kg/s)."""

    viscosity_pa_s: float = 1.8e-5
    bead_radius_m: float = 56e-6
    rho_min_3d: float = RHO_MIN_3D
    air_density_atm_kg_m3: float = 1.204

    def __post_init__(self):
        require_positive(self, "viscosity_pa_s", "bead_radius_m", "air_density_atm_kg_m3")
        if not 0 < self.rho_min_3d < 1:
            raise ValueError(f"rho_min_3d must lie in (0, 1), got {self.rho_min_3d!r}")


@dataclass(frozen=True, kw_only=True)
class GrainParams:
    """The grains. rho_glass_kg_m3: density of the glass [kg/m^3] (paper: 2.6 g/cm^3).

    A numerical grain of radius r stands for the column of real beads over its share of the
    cell (gap d, 3D solid fraction (2/3) rho_2D); its mass is (2/3) rho_glass d pi r^2, so
    LIGGGHTS (2D: mass = pi r^2 density) gets density = (2/3) rho_glass d."""

    rho_glass_kg_m3: float = RHO_GLASS_KG_M3

    def __post_init__(self):
        require_positive(self, "rho_glass_kg_m3")

    def liggghts_density(self, gap_m: float) -> float:
        return 2.0 / 3.0 * self.rho_glass_kg_m3 * gap_m


@dataclass(frozen=True, kw_only=True)
class FrictionParams:
    """Plate friction, eq. (1): gamma (Coulomb), janssen_lambda (lambda of eq. 1; 'lambda' is
    a Python keyword), gravity_m_s2 normal to the plates, stress_every: refresh the grain
    stress every N DEM steps (fix plate_friction keyword every).

    stress_volume : the volume V_a of eq. (5) that turns a grain's contact virial into its
        in-plane stress P_par (the paper leaves it open): "column" (pi r^2 d, the grain's
        share of the layer; the plate stress is then lambda times the layer's in-plane
        stress, Janssen's continuum reading) or "sphere" ((4/3) pi r^3, the literal volume
        of a grain of diameter ~ d; 1.5x the stress friction of "column" for r = d/2).
    """

    gamma: float = 0.25
    janssen_lambda: float = 1.0
    gravity_m_s2: float = 9.81
    stress_every: int = 1
    stress_volume: str = "column"

    def __post_init__(self):
        for n in ("gamma", "janssen_lambda", "gravity_m_s2"):
            v = getattr(self, n)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{n} must be >= 0, got {v!r}")
        if self.stress_every < 1:
            raise ValueError(f"stress_every must be >= 1, got {self.stress_every!r}")
        if self.stress_volume not in ("column", "sphere"):
            raise ValueError(f"stress_volume must be \"column\" or \"sphere\", got {self.stress_volume!r}")


@dataclass(frozen=True, kw_only=True)
class NumericsParams:
    """Numerical parameters.

    kn_N_per_m : contact stiffness [N/m] of the frictionless linear contacts (paper IV.A:
        a hard-sphere approximation; results must not change with kn x 5).
    gamman_per_s : normal damping [1/s] (hooke/stiffness: times the effective mass).
    dt_s : DEM time step [s]; must resolve the contact time pi sqrt(m_eff/kn) of the
        lightest pair (checked: at least 10 steps).
    steps_per_coupling : most DEM steps per coupling interval (the drag is held over it).
    min_steps_per_coupling : fewest DEM steps per coupling interval.
    max_travel_per_coupling : the interval is shortened so that the fastest grain travels at
        most this fraction of a grid cell in it (adaptive coupling interval).
    cell_size_m : pressure-grid cell size [m] (<= r_in_m).
    skin_m : neighbour-list skin [m].
    drag_rho_min_2d : lower cutoff of the 2D solid fraction in the drag -grad P / n (the
        volume a grain stands for is d pi r^2 / max(rho_2D, cutoff)); 0 (default) = none, eq. 4
        as the paper writes it (it cuts the permeability only, IV.A), so that the grains of a
        cell take the whole force of the pressure drop across it (momentum balance of the
        Darcy gas); 0.375 = (3/2) 0.25 carries the permeability's cutoff over to the drag, as
        this code did before (less drag on grains in loose cells).
    carrier_rho_cut_2d : below this 2D solid fraction the solid velocity that carries the gas
        in eq. 2 fades to 0 (coupling.exchange.carrier_velocity); 0 = no fade.
    max_overlap_fraction : stop when a contact overlap exceeds this fraction of the
        smaller diameter (checked at each snapshot).
    seed : seed of anything random in the run (the packing has its own).
    smoothing_passes : binomial smoothing passes of the deposited solid area and momentum
        (coupling.exchange.smooth_sums; 0 = exact disc/cell areas only).
    smoothing_confined : the smoothing exchanges solid only between cells of the layer (no
        solid spread into the inlet hole or beyond the rim); false: the plain kernel.
    contact_friction : inter-grain Coulomb friction coefficient. 0 (default): the paper's
        frictionless contacts (IV.A). > 0 is an EXTENSION, not the paper's model (its real beads
        are frictional, its numerical grains are not): a tangential spring with history, kt =
        (2/7) kn, tangential damping gamman, capped at contact_friction x the normal force
        (LIGGGHTS engine only). A checkpoint keeps no contact history: a resumed run restarts
        its contacts' tangential springs from zero.
    gas_sees_solid_motion : true (default): eq. 2 as the paper writes it, the moving solid
        carries and compresses the gas (-P div u, u.grad P: a compacting layer raises the gas
        pressure). false is a DIAGNOSTIC, not the paper's model: the gas sees the porosity of
        each instant but not its change (solid velocity 0 and the porosity frozen over each
        interval), so that the compaction overpressure is switched off; gas mass is then not
        conserved (gas_excess_m3 grows) and the run says so in its summary.
    overlap_pressure : solve the pressure of an interval on a second thread while LIGGGHTS
        runs it, the drag lagging the pressure by one interval (coupling/run/gas.py). With no
        core to spare (as many ranks as CPUs on a node) the same pressure is solved in turn,
        with the same numbers: the thread would slow the rank whose core it shares.
    share_pressure_solve : under ``mpirun`` with no core to spare for the solve's thread (as
        many ranks as cores), every rank takes part in the pressure solve: CG, BiCGStab, the
        V-cycle's large levels and the assembly (each rank on its band of grid rows) are
        distributed over the ranks, the Newton updates and the AMG set-up replicated
        (coupling/pressure/distributed.py). The pressures then differ from a
        1-rank run's within the solver tolerance (a different smoother at the ranks' band
        edges). false: rank 0 solves alone while the others wait (a 1-rank run's numbers).
    solver_rank_share : under ``mpirun -np 2`` with the overlapped solve on a second thread
        (only when the node has a core more than the ranks: otherwise it is solved in turn,
        coupling/run/gas.py), the grains of rank 0
        (whose second thread also solves the pressure) as a fraction of rank 1's: the
        simulation box is padded on one side so that LIGGGHTS's even split of it cuts the
        layer there (rank 0 takes the low-x side), and the two ranks wait less for each other
        (bench/bench_scaling.py). 1 = the even split; ignored on other rank counts.
    pair_style : the LIGGGHTS contact pair style: "gran/heleshaw" (default: the project's
        plugin, pair_style gran with the same forces to the bit, whose own loop for the
        frictionless hooke/stiffness contact also tallies the in-plane stress that fix
        plate_friction reads every step; 0.70x the DEM time of "gran" with the fix,
        bench/bench_plate_friction.py, tests/integration/test_pair_gran_heleshaw.py) or
        "gran" (LIGGGHTS's own loop, the fix reading its per-atom virial). With
        contact_friction > 0 (a contact history) the run uses "gran". Ignored by the LAMMPS
        engine.
    relax_s : longest DEM time before the valve opens [s]: the packing, made with the softer
        contacts of the preparation, relaxes its residual overlaps with this case's contacts
        and no gas until the plate friction holds every grain; the injection (t = 0) starts
        from that state.
    relax_until : when the relaxation may end before ``relax_s``: "no_sliding" (the plate
        friction holds every grain: the fix's sliding count is 0) or "rest" (at most 0.1 % of
        the grains move faster than 1 mm/s and none left the open rim in the last 20 ms; the
        grains the rim lets go are removed as they cross it). A layer that carries the
        filling stress never reaches "no_sliding" (grains at the bound flicker), and its open
        rim keeps letting grains go for tens of ms: "rest" lets that finish before the valve.
    """

    kn_N_per_m: float = 1000.0
    gamman_per_s: float = 1.0e4
    dt_s: float = 4e-6
    steps_per_coupling: int = 100
    min_steps_per_coupling: int = 10
    max_travel_per_coupling: float = 0.2
    cell_size_m: float = 1e-3
    skin_m: float = 2e-4
    drag_rho_min_2d: float = 0.0
    carrier_rho_cut_2d: float = RHO_MIN_2D
    max_overlap_fraction: float = 0.05
    seed: int = 1
    relax_s: float = 0.02
    relax_until: str = "no_sliding"
    overlap_pressure: bool = True
    share_pressure_solve: bool = True
    solver_rank_share: float = 1.0
    smoothing_passes: int = 1
    smoothing_confined: bool = True
    contact_friction: float = 0.0
    gas_sees_solid_motion: bool = True
    pair_style: str = "gran/heleshaw"

    def __post_init__(self):
        if self.pair_style not in ("gran/heleshaw", "gran"):
            raise ValueError(f"pair_style must be \"gran/heleshaw\" or \"gran\", got {self.pair_style!r}")
        if not (math.isfinite(self.contact_friction) and 0 <= self.contact_friction <= 2):
            raise ValueError(f"contact_friction must lie in [0, 2], got {self.contact_friction!r}")
        require_positive(self, "kn_N_per_m", "dt_s", "cell_size_m", "skin_m", "max_overlap_fraction")
        for key in ("drag_rho_min_2d", "carrier_rho_cut_2d"):
            v = getattr(self, key)
            if not (math.isfinite(v) and 0 <= v < 1.5):
                raise ValueError(f"{key} must lie in [0, 1.5) (0: no cutoff), got {v!r}")
        if not (math.isfinite(self.relax_s) and self.relax_s >= 0):
            raise ValueError(f"relax_s must be >= 0 s, got {self.relax_s!r}")
        if self.relax_until not in ("no_sliding", "rest"):
            raise ValueError(f"relax_until must be \"no_sliding\" or \"rest\", got {self.relax_until!r}")
        if self.gamman_per_s < 0:
            raise ValueError(f"gamman_per_s must be >= 0, got {self.gamman_per_s!r}")
        if not 1 <= self.min_steps_per_coupling <= self.steps_per_coupling:
            raise ValueError(f"need 1 <= min_steps_per_coupling ({self.min_steps_per_coupling}) <= "
                             f"steps_per_coupling ({self.steps_per_coupling})")
        if not (math.isfinite(self.solver_rank_share) and 0.2 <= self.solver_rank_share <= 1.0):
            raise ValueError(f"solver_rank_share must lie in [0.2, 1], got {self.solver_rank_share!r}")
        if self.smoothing_passes < 0:
            raise ValueError(f"smoothing_passes must be >= 0, got {self.smoothing_passes!r}")
        if not 0 < self.max_travel_per_coupling <= 1:
            raise ValueError(f"max_travel_per_coupling must lie in (0, 1], got {self.max_travel_per_coupling!r}")

    @property
    def coupling_interval_s(self) -> float:
        """The longest coupling interval [s]."""
        return self.dt_s * self.steps_per_coupling


@dataclass(frozen=True, kw_only=True)
class OutputParams:
    """snapshot_every_s: interval of snapshots, measures and time-series rows [s];
    vtk / figures: write VTK series and PNG figures; progress: show a progress line;
    checkpoint_every_s: simulated time between checkpoints [s] (at the first snapshot after
    it; 0: only when the run is interrupted; coupling/run/checkpoint.py)."""

    snapshot_every_s: float = 0.005
    vtk: bool = True
    figures: bool = True
    progress: bool = True
    checkpoint_every_s: float = 0.05

    def __post_init__(self):
        require_positive(self, "snapshot_every_s")
        v = self.checkpoint_every_s
        if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise ValueError(f"checkpoint_every_s must be a finite number >= 0 (0: only when interrupted), got {v!r}")


@dataclass(frozen=True, kw_only=True)
class EngineParams:
    """name: the DEM engine that moves the grains, "liggghts" (LIGGGHTS-PUBLIC 3.8, the
    default) or "lammps" (LAMMPS with its GRANULAR package, coupling/engine/lammps.py): the
    same contacts, fix plate_friction (one shared force law) and coupling; each reads its
    own input scripts (liggghts_inputs/, lammps_inputs/). The packing is the engine's too
    when it is prepared by rain (LIGGGHTS only); the geometric packing is engine-free."""

    name: str = "liggghts"

    def __post_init__(self):
        from coupling.engine import ENGINES
        if self.name not in ENGINES:
            raise ValueError(f"name must be one of {', '.join(repr(e) for e in ENGINES)}, got {self.name!r}")


TABLES: dict[str, type] = {
    "cell": CellParams, "packing": PackingParams, "injection": InjectionParams, "gas": AirParams,
    "grains": GrainParams, "friction": FrictionParams, "numerics": NumericsParams,
    "output": OutputParams, "measure": MeasureParams, "solver": SolverParams, "engine": EngineParams,
}
REQUIRED_TABLES = ("cell", "injection")
if tuple(TABLES) != CASE_TABLES:    # heleshaw prepare refuses unknown tables from that list
    raise ImportError(f"coupling.config.CASE_TABLES {CASE_TABLES} must list the tables of "
                      f"coupling.run.case.TABLES {tuple(TABLES)}")

#: Memory of a run per pressure-grid cell [bytes] (measured: 1.1 kB per cell for a
#: 632 x 632 grid, the solver's matrices and AMG hierarchy, the exchange and measure fields).
BYTES_PER_GRID_CELL = 1000


@dataclass(frozen=True)
class Case:
    """A resolved case: one frozen parameter set per table, plus where it came from."""

    name: str
    path: Path
    cell: CellParams
    packing: PackingParams
    injection: InjectionParams
    gas: AirParams
    grains: GrainParams
    friction: FrictionParams
    numerics: NumericsParams
    output: OutputParams
    measure: MeasureParams
    solver: SolverParams
    engine: EngineParams
    overrides: dict = field(default_factory=dict)

    @property
    def folder(self) -> Path:
        return self.path.parent

    def gas_params(self) -> GasParams:
        return GasParams(overpressure_pa=self.injection.overpressure_pa, p_atm_pa=self.injection.p_atm_pa,
                         viscosity_pa_s=self.gas.viscosity_pa_s, bead_radius_m=self.gas.bead_radius_m,
                         rho_min_3d=self.gas.rho_min_3d, gap_m=self.cell.gap_m,
                         air_density_atm_kg_m3=self.gas.air_density_atm_kg_m3)

    def packing_folder(self) -> Path:
        if self.injection.packing_dir is not None:
            return (self.folder / self.injection.packing_dir).resolve()
        return self.folder / "packing"

    def to_toml(self) -> str:
        tables = {name: to_table(getattr(self, name)) for name in TABLES}
        head = f"# resolved case '{self.name}' (from {self.path}); every default filled in\n"
        return head + dump_toml(tables)


def load_case(path: str | Path, overrides: dict[str, dict[str, Any]] | None = None) -> Case:
    """Read and validate a case (a folder with case.toml, or the file itself).

    ``overrides``: {table: {key: value}} applied on top of the file (the convergence checks
    use it, e.g. {"numerics": {"kn_N_per_m": 5000.0}}).
    """
    p = Path(path)
    file = p / "case.toml" if p.is_dir() else p
    data = read_toml(file)
    for name, table in (overrides or {}).items():
        data.setdefault(name, {})
        data[name] = {**data[name], **table}
    for name in data:
        if name not in TABLES:
            raise UserError(f"{file}: unknown table [{name}] (valid: {', '.join(TABLES)})")
        if not isinstance(data[name], dict):
            raise UserError(f"{file}: '{name}' must be a table [{name}]")
    for name in REQUIRED_TABLES:
        if name not in data:
            raise UserError(f"{file}: missing table [{name}]")
    values = {name: from_table(cls, data.get(name), f"{file} [{name}]") for name, cls in TABLES.items()}
    case = Case(name=file.resolve().parent.name, path=file.resolve(), overrides=dict(overrides or {}), **values)
    _check_consistency(case, file)
    return case


def contact_time_s(r_min_m: float, density_2d: float, kn_N_per_m: float) -> float:
    """Duration [s] of a linear contact between two grains of radius r_min_m:
    pi sqrt(m_eff / kn), m_eff = m/2, m = pi r^2 density (LIGGGHTS 2D mass)."""
    m = math.pi * r_min_m ** 2 * density_2d
    return math.pi * math.sqrt(0.5 * m / kn_N_per_m)


def physical_memory_bytes() -> int | None:
    """Physical memory of this machine [bytes], None where the system does not say."""
    try:
        return int(os.sysconf("SC_PHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):
        return None


def _check_grid_fits(case: Case, file: Path, d_max_m: float) -> None:
    """A grid too fine for the memory fails minutes later in an allocation (or takes the
    machine down); the grid's size is known from the case alone, so refuse it here."""
    nm, cell = case.numerics, case.cell
    memory = physical_memory_bytes()
    if memory is None:
        return
    margin = 0.5 * d_max_m + nm.smoothing_passes * nm.cell_size_m      # as InjectionRun's grid
    n = 2 * int(math.ceil((cell.r_out_m + margin) / nm.cell_size_m + 1.0))
    need = float(n) * n * BYTES_PER_GRID_CELL
    if need > memory:
        # the n above is at most n_max for (r_out + d_max/2) / h + passes + 1 <= n_max / 2; rounded up
        half_max = math.floor(math.sqrt(memory / BYTES_PER_GRID_CELL) / 2.0)
        h_min = (cell.r_out_m + 0.5 * d_max_m) / max(half_max - 1.0 - nm.smoothing_passes, 1.0)
        scale = 10.0 ** (math.floor(math.log10(h_min)) - 1)
        h_min = math.ceil(h_min / scale) * scale
        raise UserError(f"{file} [numerics]: cell_size_m={nm.cell_size_m:g} m makes a pressure grid of "
                        f"{n} x {n} cells, about {need / 2**30:.3g} GiB of memory, more than the "
                        f"{memory / 2**30:.3g} GiB of this machine; use cell_size_m >= {h_min:.2g}")


def _check_consistency(case: Case, file: Path) -> None:
    """Checks across tables, before anything runs."""
    nm = case.numerics
    if nm.cell_size_m > case.cell.r_in_m:
        raise UserError(f"{file} [numerics]: cell_size_m={nm.cell_size_m} cannot resolve the inlet "
                        f"of radius r_in_m={case.cell.r_in_m}; use cell_size_m <= r_in_m")
    # the lightest contact (two smallest grains) must be resolved by the time step
    d_mean = case.packing.d_mean_m if getattr(case.packing, "d_mean_m", None) else case.cell.gap_m
    ratio = getattr(case.packing, "d_ratio", 2.0)
    d_min = 2.0 * d_mean / (1.0 + ratio)
    _check_grid_fits(case, file, ratio * d_min)
    t_contact = contact_time_s(0.5 * d_min, case.grains.liggghts_density(case.cell.gap_m), nm.kn_N_per_m)
    if nm.dt_s > t_contact / 10.0:
        raise UserError(f"{file} [numerics]: dt_s={nm.dt_s:g} s does not resolve the contact time "
                        f"{t_contact:.3g} s of the smallest grains (kn_N_per_m={nm.kn_N_per_m:g}); "
                        f"use dt_s <= {t_contact / 10:.3g}")
    # the explicit dashpot (hooke/stiffness: relative normal velocity damped at the rate
    # gamman) reverses that velocity within one step for gamman dt > 1 and diverges for > 2;
    # the grains then fly apart, which is later reported as lost grains or a pressure failure
    if nm.gamman_per_s * nm.dt_s > 1.0:
        raise UserError(f"{file} [numerics]: gamman_per_s={nm.gamman_per_s:g} 1/s is too strong a damping for "
                        f"dt_s={nm.dt_s:g} s (gamman_per_s * dt_s = {nm.gamman_per_s * nm.dt_s:.3g} > 1: the "
                        f"explicit dashpot overshoots); use gamman_per_s <= {1.0 / nm.dt_s:.3g}")
    if nm.contact_friction > 0 and case.engine.name != "liggghts":
        raise UserError(f"{file} [numerics]: contact_friction = {nm.contact_friction:g} (inter-grain friction, an "
                        f"extension beyond the paper) is implemented for the liggghts engine only, not "
                        f"{case.engine.name!r}")
    if case.output.snapshot_every_s < nm.dt_s * nm.min_steps_per_coupling:
        raise UserError(f"{file} [output]: snapshot_every_s={case.output.snapshot_every_s} is shorter "
                        f"than the shortest coupling interval ({nm.dt_s * nm.min_steps_per_coupling:g} s)")
