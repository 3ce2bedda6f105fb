"""The coupled injection run as one object: LIGGGHTS grains + gas pressure + plate friction.

One coupling interval (at most ``numerics.steps_per_coupling`` DEM steps of ``dt_s``, fewer
when grains move fast, see ``interval_steps``), each step a method of ``InjectionRun``:

1. ``deposit``: every rank deposits its local grains on the grid (exact disc/cell overlaps);
   the per-cell sums are added over the ranks (one Allreduce), giving the 2D solid fraction
   and the solid velocity everywhere, identical on all ranks;
2. the pressure stepper (coupling/run/gas.py) advances the gas pressure implicitly over the
   interval that just ended (paper eq. 2-3) on rank 0 and broadcasts it, synchronously or
   beside LIGGGHTS;
3. ``observe`` at snapshot times: measures, snapshot, VTK, time-series row (rank 0 writes,
   coupling/run/observe.py), and whether the run has settled or broken through;
4. ``drag``: every rank computes the drag -grad P / n (eq. 4) of its grains and writes it
   into LIGGGHTS (``fix drag``, an external force held over the interval);
5. ``advance``: LIGGGHTS advances the grains: contacts, drag, plate friction (eq. 1, last
   force), velocity Verlet;
6. ``open_rim``: grains beyond the open rim are removed and counted.

The drag is explicit over the interval (computed from the grains at its start), so the
interval is shortened until the fastest grain moves at most ``max_travel_per_coupling``
(default 20 %) of a grid cell in it; the pressure itself is implicit. In the quickstart,
5 % instead of 20 %, fixed 25-step intervals, or dt and interval halved change r_i by less
than 2 % (bench/convergence_quickstart.py).

Before the valve opens (t = 0, ``start``): the filling stress when the case asks for it
(coupling/run/filling.py), then the packing relaxes without gas until the plate friction
holds every grain (at most ``relax_s``): the preparation's softer contacts leave overlaps of
up to a few % of a diameter, whose release under the injection's stiffer contacts would
otherwise count as grain motion.

What is handed in decides what runs, without flags: ``pressure=None`` runs the same DEM
(plate friction included) without the gas (no deposition, no pressure, zero drag: the
benchmark's reference), ``observer=None`` writes nothing (benchmarks), ``run(n_steps=...)``
stops after that many DEM steps instead of ``duration_s``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from coupling.engine.datafile import write_data
from coupling.errors import NumericalError, UserError
from coupling.exchange import (carrier_velocity, deposit_sums, drag_forces, fields_from_sums, grain_overlaps,
                               smooth_sums)
from coupling.geometry import domain_area_fraction
from coupling.grid import CellGrid
from coupling.io import write_text_atomic
from coupling.pressure import PressureSolver
from coupling.run.case import Case, contact_time_s
from coupling.run.filling import FROZEN_TYPE, fill_commands, wall_grains
from coupling.run.gas import GasBudget, GridFields, OverlappedPressure, SyncPressure
from coupling.run.observe import MOVING_SPEED_M_S, SETTLED_MOVING_FRACTION, RunObserver
from coupling.run.threads import spare_core

#: the engines' script that sets the layer up (liggghts_inputs/ or lammps_inputs/)
LAYER_SCRIPT_NAME = "hele_shaw_layer.in"

#: The standing cell has settled when this fraction of the grains moves slower than
#: FILL_SETTLED_SPEED_M_S [m/s]. A shrunk packing keeps compacting under its weight (its top
#: avalanches into the gaps): summary.json says how fast its grains still moved.
FILL_SETTLED_QUANTILE = 0.99
FILL_SETTLED_SPEED_M_S = 1e-3

_AUTO = "auto"

#: relax_until = "rest": the open rim counts as settled once no grain has left it for this long
#: [s]. 2 ms was too short at full scale: 9 more grains crossed the rim in the 20 ms after the
#: valve opened, at 100 Pa as at 2 kPa (docs/validation.md).
RIM_QUIET_S = 0.02


@dataclass
class Timers:
    dem_s: float = 0.0
    deposit_s: float = 0.0
    pressure_s: float = 0.0
    drag_s: float = 0.0
    output_s: float = 0.0        # snapshots: gather, measures, row (the files: a background thread)
    checkpoint_s: float = 0.0    # checkpoints: gather, save, the engine reopened on them
    intervals: int = 0

    def as_dict(self) -> dict[str, float]:
        return {k: round(v, 3) for k, v in self.__dict__.items()}


@dataclass
class RunResult:
    run_dir: Path
    summary: dict[str, Any]
    timers: Timers = field(default_factory=Timers)


def interval_steps(nm, h_m: float, v_max_m_s: float) -> int:
    """DEM steps of the next coupling interval: ``steps_per_coupling`` at most, fewer when the
    fastest grain would travel more than ``max_travel_per_coupling`` of a grid cell (the drag
    is held over the interval, so the grains must not outrun it), ``min_steps_per_coupling``
    at least."""
    n = nm.steps_per_coupling
    if v_max_m_s > 0.0:
        n = min(n, int(nm.max_travel_per_coupling * h_m / (v_max_m_s * nm.dt_s)))
    return max(nm.min_steps_per_coupling, min(n, nm.steps_per_coupling))


def integrator_name(case) -> str:
    """The layer script's integrator: LIGGGHTS's frictionless contacts (the paper's) exert no
    torque, the spins stay 0, and fix nve's translation is nve/sphere's, the same operations:
    the same positions and velocities to the bit (tests/integration/test_pair_gran_heleshaw.py)
    without the spins' two divisions per grain and half step; nve/sphere otherwise."""
    return "nve" if case.engine.name == "liggghts" and case.numerics.contact_friction == 0 else "nve/sphere"


def contact_friction_variables(nm) -> dict[str, str]:
    """The layer script's variables of the inter-grain friction (numerics.contact_friction):
    none for the paper's frictionless contacts (the script's own defaults, bit for bit), else
    the history model with kt = (2/7) kn and the normal damping as the tangential one, with
    LIGGGHTS's pair gran (gran/heleshaw supports no contact history)."""
    if nm.contact_friction == 0:
        return {}
    return {"pair_style": "gran", "tangential_model": "history", "kt_N_per_m": repr(2.0 / 7.0 * nm.kn_N_per_m),
            "gammat_per_s": repr(nm.gamman_per_s), "contact_friction": repr(nm.contact_friction)}


class InjectionRun:
    """One coupled injection run of ``case`` from ``packing`` (x_m, y_m, r_m arrays) into
    ``run_dir`` (created by the caller, empty).

    ``pressure``: "auto" (the case's ``overlap_pressure`` choice), "sync", "overlapped", or
    None (no gas). ``observer``: "auto" (a RunObserver writing the run folder) or None.
    """

    def __init__(self, case: Case, packing, run_dir: Path, *, comm=None, pressure: str | None = _AUTO,
                 observer: Any = _AUTO):
        from mpi4py import MPI
        self.comm = MPI.COMM_WORLD if comm is None else comm
        self.rank = self.comm.Get_rank()
        self.case, self.run_dir = case, Path(run_dir)
        nm, cell = case.numerics, case.cell
        self.x0, self.y0, self.r0 = (np.asarray(packing.x_m, float), np.asarray(packing.y_m, float),
                                     np.asarray(packing.r_m, float))
        self.density = case.grains.liggghts_density(cell.gap_m)
        # the grid holds whole grains centred inside the rim, and what smoothing spreads of them
        self.grid = CellGrid(r_in_m=cell.r_in_m, r_out_m=cell.r_out_m, h_m=nm.cell_size_m,
                             margin_m=float(self.r0.max()) + nm.smoothing_passes * nm.cell_size_m)
        _check_time_step(case, self.r0, self.density)
        # the cells of the layer, to which the smoothing is confined (issue 14, item 4)
        self._domain = domain_area_fraction(self.grid) if nm.smoothing_confined else None
        self.n_initial = int(self.x0.size)
        self.n_removed = 0
        self.timers = Timers()
        self.gas = GasBudget()
        self.total_steps = int(round(case.injection.duration_s / nm.dt_s))
        self.snap_steps = max(1, int(round(case.output.snapshot_every_s / nm.dt_s)))
        # collective (every rank, once): _box_m() is also called on rank 0 alone
        self._spare_core = spare_core(self.comm)
        self.packing_folder = getattr(packing, "folder", None)
        self.packing_summary = dict(getattr(packing, "summary", {}) or {})
        self._write_start_data()
        if pressure == _AUTO:
            pressure = "overlapped" if nm.overlap_pressure else "sync"
        if pressure not in (None, "sync", "overlapped"):
            raise ValueError(f"pressure must be 'auto', 'sync', 'overlapped' or None, not {pressure!r}")
        # several ranks and no core to solve beside them: they all take part in the solve
        # (coupling/pressure/distributed.py) instead of waiting for rank 0
        self.shared_solve = (pressure is not None and self.comm.Get_size() > 1 and nm.share_pressure_solve
                             and not (pressure == "overlapped" and self._spare_core))
        self.solver = (PressureSolver(self.grid, case.gas_params(), case.solver,
                                      comm=self.comm if self.shared_solve else None)
                       if pressure is not None and (self.rank == 0 or self.shared_solve) else None)
        gas_args = (self.solver, self.comm, self.timers, self.gas, nm.gas_sees_solid_motion)
        self.stepper = (SyncPressure(*gas_args, shared=self.shared_solve) if pressure == "sync"
                        else OverlappedPressure(*gas_args, thread=self._spare_core and not self.shared_solve,
                                                shared=self.shared_solve) if pressure == "overlapped"
                        else None)
        self.observer = (RunObserver(case, self.run_dir, self.grid, progress_total_s=self.total_steps * nm.dt_s,
                                     rank=self.rank) if observer == _AUTO else observer)
        self.lmp = None
        self._need_setup = True
        self._overlaps = None
        self.t_wall0 = time.perf_counter()
        self._stop: str | None = None          # the signal that asked the run to stop
        self._last_checkpoint_s = 0.0
        self._resume: dict | None = None       # a loaded checkpoint to continue from

    @classmethod
    def resume(cls, case: Case, run_dir: Path, *, comm=None) -> "InjectionRun":
        """The run of RUN_DIR continued from its checkpoint (coupling/run/checkpoint.py), with
        ``case`` (its config.toml, a longer duration allowed)."""
        from coupling.run import checkpoint
        from mpi4py import MPI
        comm = MPI.COMM_WORLD if comm is None else comm
        ck, err = None, None
        if comm.Get_rank() == 0:
            try:
                ck = checkpoint.load(run_dir)
            except FileNotFoundError:
                err = f"{run_dir}: no checkpoint to resume from ({checkpoint.FILE})"
            except (OSError, ValueError, KeyError) as exc:
                err = f"{run_dir}/{checkpoint.FILE}: unreadable checkpoint ({exc})"
        err = comm.bcast(err, root=0)
        if err:
            raise UserError(err)
        ck = comm.bcast(ck, root=0)
        meta = ck["meta"]
        packing = checkpoint.CheckpointPacking(*ck["packing0"], meta.get("packing_summary", {}),
                                               meta.get("packing_folder"))
        import dataclasses
        case = dataclasses.replace(case, name=meta.get("case_name", case.name))
        run = cls(case, packing, run_dir, comm=comm)
        run._resume = ck
        return run

    # --- set-up ------------------------------------------------------------------------
    def _box_m(self) -> tuple[float, float, float, float]:
        """The simulation box: the cell and a margin, square; under 2 ranks with the solve on
        rank 0's second thread (``solver_rank_share`` < 1) padded at low x so that the even
        split of the box in x (the longer side: LIGGGHTS cuts it) gives rank 0 that share of
        the initial grains. The padding is empty space: the physics does not see it."""
        nm = self.case.numerics
        half = self.case.cell.r_out_m + 4 * float(self.r0.max()) + 4 * nm.cell_size_m
        share = nm.solver_rank_share
        if (self.comm.Get_size() != 2 or share >= 1.0 or not nm.overlap_pressure or self.r0.size < 2
                or not self._spare_core):           # solved in turn: both ranks wait for it alike
            return (-half, half, -half, half)
        x_cut = float(np.quantile(self.x0, share / (1.0 + share)))      # rank 0: x < x_cut
        return (min(-half, 2.0 * x_cut - half), max(half, 2.0 * x_cut + half), -half, half)

    def _write_start_data(self) -> None:
        case, cell = self.case, self.case.cell
        self.data_file = self.run_dir / "initial.data"
        if self.rank == 0:
            write_text_atomic(self.run_dir / "config.toml", case.to_toml())
            xd, yd, rd, types = self.x0, self.y0, self.r0, None
            if case.injection.initial_stress == "filling":   # the closed rim and the plugged inlet
                xw, yw, rw = wall_grains(cell.r_in_m, cell.r_out_m, float(np.median(self.r0)))
                xd, yd, rd = (np.concatenate([self.x0, xw]), np.concatenate([self.y0, yw]),
                              np.concatenate([self.r0, rw]))
                types = np.concatenate([np.ones(self.x0.size, int), np.full(xw.size, FROZEN_TYPE)])
            write_data(self.data_file, xd, yd, rd, self.density, box_m=self._box_m(), types=types,
                       title=f"heleshaw injection start, case {case.name}")
        self.comm.Barrier()

    def _open_engine(self, data_file: Path, stage: str = ""):
        """The case's engine on this packing, with the layer set up; its log is
        log[.stage].<engine> in the run folder (log.liggghts, log.fill.lammps, ...)."""
        from coupling.engine import engine_class
        case, nm, cell = self.case, self.case.numerics, self.case.cell
        engine = engine_class(case.engine.name)
        log_name = ".".join(["log", *([stage] if stage else []), case.engine.name])
        lmp = self.lmp = engine(comm=self.comm, screen=False, log_path=self.run_dir / log_name)
        lmp.set_variables({
            "data_file": data_file, "kn_N_per_m": repr(nm.kn_N_per_m), "gamman_per_s": repr(nm.gamman_per_s),
            "dt_s": repr(nm.dt_s), "skin_m": repr(nm.skin_m), "gamma": repr(case.friction.gamma),
            "lambda": repr(case.friction.janssen_lambda), "gap_m": repr(cell.gap_m),
            "gravity_m_s2": repr(case.friction.gravity_m_s2), "stress_every": case.friction.stress_every,
            "stress_volume": case.friction.stress_volume, "density_kg_m2": repr(self.density),
            "pair_style": nm.pair_style, "integrator": integrator_name(case), **contact_friction_variables(nm)})
        lmp.file(engine.input_script(LAYER_SCRIPT_NAME))
        # the open rim: grains whose centre passed it are removed (paper section II)
        lmp.command(f"region beyond_rim cylinder z 0 0 {cell.r_out_m!r} INF INF side out units box")
        return lmp

    def start(self) -> dict[str, Any]:
        """Open the engine and bring the layer to the moment the valve opens: the filling stress
        (if asked, or its state kept from an earlier run of the same packing: coupling/run/valve.py),
        the relaxation, the grains the opened rim lets go. Returns what summary.json records."""
        if self.case.injection.initial_stress == "filling":
            return self._start_filled()
        self._open_engine(self.data_file)
        info = self._relax()
        return self._let_go(info)

    def _let_go(self, info: dict[str, Any]) -> dict[str, Any]:
        # grains the relaxation pushed over the open rim (the filling stress, opened) leave
        # before the valve opens: the injection starts with the grains inside
        out_before = self._remove_beyond_rim()
        self.n_initial -= out_before
        info["grains_out_before_valve"] = out_before
        if out_before:
            self._need_setup = True
        return info

    def _start_filled(self) -> dict[str, Any]:
        from coupling.run import valve
        from coupling.run.observe import gather_grains
        path = valve.cache_path(self.packing_folder, valve.valve_key(self.case, self.packing_summary))
        state = None
        if self.rank == 0 and path is not None and path.is_file():
            state = valve.load(path)
        state = self.comm.bcast(state, root=0)
        if state is None:                     # make it: fill, relax, open
            self._open_engine(self.data_file, "fill")
            tc = time.perf_counter()
            info = self._fill_stress()
            self.timers.dem_s += time.perf_counter() - tc
            info = self._let_go({**info, **self._relax()})
            grains = gather_grains(self.lmp, self.comm)
            kept = False
            if self.rank == 0 and path is not None:
                kept = valve.save(path, grains, info)
            info["valve_state"] = "made and kept" if self.comm.bcast(kept, root=0) else "made"
            state = self.comm.bcast((grains, info) if self.rank == 0 else None, root=0)
        else:
            state[1]["valve_state"] = "reused"
        grains, info = state
        self.n_initial = int(grains["id"].size)
        self._reopen_from(grains, "valve.data", "state at the valve")
        return dict(info)

    def _reopen_from(self, grains: dict | None, name: str, what: str) -> None:
        """A fresh LIGGGHTS on ``grains`` (rank 0's gathered arrays; None elsewhere), written
        repr-exact with their velocities to RUN_DIR/``name``: the restart point of the kept
        valve state and of every checkpoint."""
        if self.lmp is not None:
            self.lmp.close()
            self.lmp = None
        path = self.run_dir / name
        if self.rank == 0:
            write_data(path, grains["x_m"], grains["y_m"], grains["r_m"], self.density,
                       box_m=self._box_m(), ids=grains["id"],
                       velocities=(grains["vx_m_s"], grains["vy_m_s"]),
                       title=f"heleshaw {what}, case {self.case.name}")
        self.comm.Barrier()
        self._open_engine(path)
        self._need_setup = True
        if self._overlaps is not None:      # the atoms are in the file's order now
            x, r = self.lmp.x, self.lmp.radius
            self._overlaps = grain_overlaps(self.grid, x[:, 0], x[:, 1], r)

    def _relax(self) -> dict[str, Any]:
        """Before the valve opens: relax the residual overlaps of the preparation (and, with the
        filling stress, let the opened rim and inlet settle), at most ``relax_s``, until the
        plate friction holds every grain (``relax_until = "no_sliding"``) or the layer is at
        rest and the open rim has stopped letting grains go (``"rest"``)."""
        from mpi4py import MPI
        nm, lmp = self.case.numerics, self.lmp
        relax_steps = int(round(nm.relax_s / nm.dt_s))
        relaxed_steps = 0
        rest = nm.relax_until == "rest"
        out, quiet_steps, moving = 0, 0, None
        if relax_steps:
            lmp.external_forces("drag")[:, :] = 0.0
            tc = time.perf_counter()
            chunk = max(1, min(relax_steps, int(round(5e-4 / nm.dt_s))))
            quiet_needed = int(round(RIM_QUIET_S / nm.dt_s))
            while relaxed_steps < relax_steps:
                lmp.command(f"run {chunk}" + ("" if relaxed_steps == 0 or self._need_setup else " pre no post no"))
                self._need_setup = False
                relaxed_steps += chunk
                if not rest:
                    if lmp.fix_scalar("fric") == 0.0:
                        break
                    continue
                gone = self._remove_beyond_rim()
                if gone:
                    out += gone
                    self._need_setup = True
                quiet_steps = 0 if gone else quiet_steps + chunk
                v = lmp.v
                n_fast = int(np.count_nonzero(v[:, 0] ** 2 + v[:, 1] ** 2 > MOVING_SPEED_M_S ** 2))
                n_fast = self.comm.allreduce(n_fast, op=MPI.SUM)
                moving = n_fast / max(1, lmp.natoms)
                if moving <= SETTLED_MOVING_FRACTION and quiet_steps >= quiet_needed:
                    break
            self.timers.dem_s += time.perf_counter() - tc
        info = {"relax_time_s": relaxed_steps * nm.dt_s,
                "relax_grains_still_sliding": int(lmp.fix_scalar("fric")) if relax_steps else None}
        if rest:
            self.n_initial -= out
            info.update(relax_grains_out=out, relax_moving_fraction=moving)
        return info

    def _fill_stress(self) -> dict[str, Any]:
        """The experiment's vertical filling on the run's contacts (coupling/run/filling.py):
        stand the cell (in-plane gravity ramped up, plates unloaded) until the grains have come
        to rest (or ``fill_s``), lay it flat, open the rim and the inlet."""
        from mpi4py import MPI
        case, nm, lmp, n_grains = self.case, self.case.numerics, self.lmp, self.n_initial
        chunk = max(1, int(round(5e-4 / nm.dt_s)))
        lmp.external_forces("drag")[:, :] = 0.0
        ramp_steps = int(round(case.injection.fill_ramp_s / nm.dt_s))
        lmp.commands(fill_commands(case.friction, case.cell.gap_m, "stand", lmp.ntimestep, ramp_steps))
        steps, first = 0, True
        max_steps = int(round(case.injection.fill_s / nm.dt_s))
        while steps < max_steps:
            lmp.command(f"run {chunk}" + ("" if first else " pre no post no"))
            first = False
            steps += chunk
            # settled: 99 % of the grains slower than 1 mm/s (the sliding count is no measure:
            # grains at the bound of the friction, e.g. under the free top, flicker)
            if steps >= ramp_steps and _speed_quantile(lmp, FILL_SETTLED_QUANTILE) < FILL_SETTLED_SPEED_M_S:
                break
        speed = _speed_quantile(lmp, FILL_SETTLED_QUANTILE)
        sliding = int(lmp.fix_scalar("fric"))
        # a shrunk frictionless packing re-compacts under its weight and leaves a void under the
        # top of the cell (the rim there moves in): how far below the rim the highest grain is
        mob = lmp.type == 1
        top = float(np.max(lmp.x[mob, 1] + lmp.radius[mob], initial=-np.inf))
        top = lmp.comm.allreduce(top, op=MPI.MAX)
        ppar = lmp.fix_peratom("fric")[:, 0]
        ppar_sum = lmp.comm.allreduce(float(np.sum(ppar[lmp.type == 1])) if ppar.size else 0.0)
        lmp.commands(fill_commands(case.friction, case.cell.gap_m, "lay"))
        lmp.command("delete_atoms group frozen compress no")
        if lmp.natoms != n_grains:
            raise NumericalError(f"filling: {lmp.natoms} grains after removing the ring and the plug, "
                                 f"{n_grains} before (grains crossed the ring?)")
        return {"fill_time_s": steps * nm.dt_s, "fill_grains_still_sliding": sliding,
                "fill_speed_q99_m_s": speed, "fill_mean_p_par_pa": ppar_sum / max(1, n_grains),
                "fill_top_gap_m": case.cell.r_out_m - top}

    # --- the steps of one coupling interval -------------------------------------------------
    def check_finite(self, t_s: float) -> None:
        """Every interval: positions and velocities finite, and every grain in the plane of the
        cell (z = 0, v_z = 0): the layer script has no fix enforce2d (it would zero what every
        in-plane force leaves zero), so a force with a z component would show here first."""
        x, v = self.lmp.x, self.lmp.v
        if not (np.all(np.isfinite(x[:, :2])) and np.all(np.isfinite(v[:, :2]))):
            nm = self.case.numerics
            raise NumericalError(f"grain positions or velocities became NaN/inf at t = {t_s:.6f} s "
                                 f"(time step {nm.dt_s:g} s too large for kn = {nm.kn_N_per_m:g} N/m?)")
        if x.shape[0] and (np.any(x[:, 2] != 0.0) or np.any(v[:, 2] != 0.0)):
            i = int(np.argmax(np.abs(x[:, 2]) + np.abs(v[:, 2])))
            raise NumericalError(f"a grain left the plane of the cell at t = {t_s:.6f} s: z = {float(x[i, 2])!r} m, "
                                 f"v_z = {float(v[i, 2])!r} m/s (a force with a z component in the input script?)")

    def deposit(self) -> GridFields:
        """Grains -> grid: the solid fraction and the solid velocity that carries the gas,
        summed over the ranks, smoothed. The overlaps are kept for the drag (the grains stay
        put until it is computed)."""
        from mpi4py import MPI
        tc = time.perf_counter()
        grid, nm = self.grid, self.case.numerics
        x, v, r = self.lmp.x, self.lmp.v, self.lmp.radius
        self._overlaps = grain_overlaps(grid, x[:, 0], x[:, 1], r)
        sums = deposit_sums(grid, x[:, 0], x[:, 1], r, v[:, 0], v[:, 1], overlaps=self._overlaps)
        packed = np.concatenate(sums)
        total = np.empty_like(packed)
        self.comm.Allreduce(packed, total, op=MPI.SUM)
        m = grid.n * grid.n
        area, area_vx, area_vy = smooth_sums(grid, total[:m], total[m:2 * m], total[2 * m:],
                                             passes=nm.smoothing_passes, domain=self._domain)
        rho2d, ux, uy = fields_from_sums(grid, area, area_vx, area_vy)
        # solid velocity in the gas equation: vanishes where there is no medium
        fields = GridFields(rho2d, *carrier_velocity(grid, rho2d, ux, uy, nm.carrier_rho_cut_2d))
        self.timers.deposit_s += time.perf_counter() - tc
        return fields

    def drag(self, pressure, fields: GridFields | None) -> None:
        """Grid -> grains: the drag of eq. (4), held over the next interval (zero without gas)."""
        ext = self.lmp.external_forces("drag")
        ext[:, :] = 0.0
        if fields is None or not ext.shape[0]:
            return
        tc = time.perf_counter()
        x, r = self.lmp.x, self.lmp.radius
        fx, fy = drag_forces(self.grid, pressure, fields[0], x[:, 0], x[:, 1], r, self.case.cell.gap_m,
                             rho_min_2d=self.case.numerics.drag_rho_min_2d, overlaps=self._overlaps)
        ext[:, 0] = fx
        ext[:, 1] = fy
        self.timers.drag_s += time.perf_counter() - tc

    def next_interval(self, step: int, total_steps: int) -> int:
        """DEM steps of the next interval: as long as allowed, as short as the fastest grain
        needs, landing on snapshots and on the end."""
        from mpi4py import MPI
        v = self.lmp.v
        v_max = self.comm.allreduce(float(np.sqrt(np.max(v[:, 0] ** 2 + v[:, 1] ** 2, initial=0.0))), op=MPI.MAX)
        steps = interval_steps(self.case.numerics, self.grid.h_m, v_max)
        return min(steps, self.snap_steps - step % self.snap_steps, total_steps - step)

    def advance(self, steps: int) -> None:
        tc = time.perf_counter()
        self.lmp.command(f"run {steps}" + ("" if self._need_setup else " pre no post no"))
        self._need_setup = False
        self.timers.dem_s += time.perf_counter() - tc

    def open_rim(self) -> int:
        """Remove the grains beyond the open rim; how many."""
        tc = time.perf_counter()
        out = self._remove_beyond_rim()
        if out:
            self.n_removed += out
            self._need_setup = True          # local atom lists changed: full setup next run
        self.timers.dem_s += time.perf_counter() - tc
        return out

    @property
    def grains_removed_since_forces(self) -> bool:
        """Whether the engine's atoms changed after its last force computation: grains removed
        at the open rim (or the engine just opened or reopened); its next run sets it up anew."""
        return self._need_setup

    def _remove_beyond_rim(self) -> int:
        from mpi4py import MPI
        rr = np.hypot(self.lmp.x[:, 0], self.lmp.x[:, 1])
        out = self.comm.allreduce(int(np.count_nonzero(rr > self.case.cell.r_out_m)), op=MPI.SUM)
        if out:
            self.lmp.command("delete_atoms region beyond_rim compress no")
        return out

    def observe(self, t_s: float, pressure, fields, done: bool) -> str:
        """Snapshot, measures, row; why the run stops here ("duration": it does not)."""
        to = time.perf_counter()
        self.observer.observe(self, t_s, pressure, fields)
        reason = "duration"
        if not done and self.case.injection.stop_when_settled:
            reason = self.comm.bcast(self.observer.stop_reason() if self.rank == 0 else None, root=0)
        self.timers.output_s += time.perf_counter() - to
        return reason

    # --- the run ----------------------------------------------------------------------------
    def run(self, n_steps: int | None = None) -> RunResult:
        """Start (or continue from a checkpoint), run the coupled intervals until ``duration_s``
        (or ``n_steps`` DEM steps), the layer has settled, broken through or emptied; write the
        summary; close the engine. SIGINT/SIGTERM end the interval under way, write a
        checkpoint and raise KeyboardInterrupt."""
        total_steps = self.total_steps if n_steps is None else int(n_steps)
        gas, obs, nm = self.stepper, self.observer, self.case.numerics
        handlers = {}
        try:
            if self._resume is not None:
                info, (step, k, pressure, fields) = self._restore(self._resume)
                resumed = True
            else:
                info = self.start()
                self.t_wall0 = time.perf_counter()
                pressure = gas.pressure if gas else None
                fields, step, k = None, 0, 0
                resumed = False
            handlers = _catch_stop_signals(self)
            end_reason = "duration"
            while True:
                if not resumed:
                    t_s = step * nm.dt_s
                    self.check_finite(t_s)
                    if gas:
                        fields = self.deposit()
                        if k > 0:
                            pressure = gas.collect(fields)
                    done = step >= total_steps
                    snapshot = obs is not None and (step % self.snap_steps == 0 or done)
                    if snapshot:
                        end_reason = self.observe(t_s, pressure, fields, done)
                        done = done or end_reason != "duration"
                    if done:
                        break
                    stop = self.comm.allreduce(1 if self._stop else 0) > 0
                    if stop or (snapshot and self._checkpoint_due(t_s)):
                        # the periodic ones saved in the background; a stop's before the run ends
                        self.checkpoint(step, k, pressure, fields, info, wait=stop)
                        if stop:
                            raise KeyboardInterrupt(f"stopped by {self._stop or 'a signal on another rank'}")
                resumed = False
                steps = self.next_interval(step, total_steps)
                if gas and k == 0:
                    pressure = gas.first(fields, steps * nm.dt_s)
                self.drag(pressure, fields)
                if gas:
                    gas.launch(fields, steps * nm.dt_s)
                self.advance(steps)
                step, k = step + steps, k + 1
                self.open_rim()
                if self.n_removed >= self.n_initial:   # the gas blew the whole layer out
                    end_reason = "emptied"
                    break
            self.timers.intervals = k
            summary = None
            if obs is not None:
                summary = obs.finish(self, time.perf_counter() - self.t_wall0,
                                     {**info, "end_reason": end_reason, "pressure_solve": self._solve_mode()})
            n_now = self.lmp.natoms
            summary = self.comm.bcast(summary, root=0)
        finally:
            _restore_signals(handlers)
            if obs is not None:
                obs.close(raise_errors=False)      # the snapshot writes in flight land on disk
            if gas:
                gas.close()
            if self.lmp is not None:
                self.lmp.close()
        if n_now + self.n_removed != self.n_initial:
            raise NumericalError(f"grains not conserved: {n_now} in the cell + {self.n_removed} removed "
                                 f"!= {self.n_initial} at the start (lost atoms)")
        return RunResult(run_dir=self.run_dir, summary=summary or {}, timers=self.timers)

    def _solve_mode(self) -> str | None:
        """How the pressure was solved, for summary.json."""
        gas = self.stepper
        if gas is None:
            return None
        shared = f", shared by the {self.comm.Get_size()} ranks" if self.shared_solve else ""
        if isinstance(gas, OverlappedPressure):
            return ("overlapped, on a second thread" if gas.threaded
                    else "overlapped, in turn (no spare core)" + shared)
        return "synchronous" + shared

    # --- checkpoints ----------------------------------------------------------------------
    def _checkpoint_due(self, t_s: float) -> bool:
        every = self.case.output.checkpoint_every_s
        return every > 0 and t_s - self._last_checkpoint_s >= every - 0.5 * self.case.numerics.dt_s

    def checkpoint(self, step: int, k: int, pressure, fields, info: dict, *, wait: bool = True) -> None:
        """Write RUN_DIR/checkpoint.npz at this instant (after its snapshot) and continue from
        it, as a resumed run would (coupling/run/checkpoint.py). ``wait``: the file is on disk
        when this returns; else it is saved by the observer's writer thread once the
        snapshots before it are (RunObserver.after_writes), while the run goes on."""
        from coupling.run import checkpoint
        from coupling.run.observe import gather_grains
        to = time.perf_counter()
        grains = gather_grains(self.lmp, self.comm)
        gas, obs = self.stepper, self.observer
        prev = gas.prev if gas is not None else None
        if self.rank == 0:
            state = {
                "step": step, "k": k, "t_s": step * self.case.numerics.dt_s, "n_removed": self.n_removed,
                "n_initial": self.n_initial, "info": info, "timers": self.timers.as_dict(),
                "wall_elapsed_s": time.perf_counter() - self.t_wall0,
                "gas": {k_: getattr(self.gas, k_) for k_ in ("initial_m3", "in_m3", "out_m3", "stored_m3")},
                "packing_summary": self.packing_summary, "case_name": self.case.name,
                "packing_folder": str(self.packing_folder) if self.packing_folder else None,
            }
            # the arrays are the run's own (fresh each interval, not written to afterwards);
            # the pressure copied all the same, as it goes to another thread
            save_args = dict(grains=grains, packing0=(self.x0, self.y0, self.r0),
                             pressure=None if pressure is None else np.array(pressure, copy=True),
                             fields=fields, prev_fields=prev[0] if prev else None,
                             prev_interval_s=prev[1] if prev else None)

            def save(observer_state):
                checkpoint.save(self.run_dir, state={**state, "observer": observer_state}, **save_args)

            if obs is None:
                save(None)
            elif wait:
                save(obs.state())
            else:
                # on the writer thread, after the snapshots in flight: the run goes on meanwhile
                obs.after_writes(save)
        self._last_checkpoint_s = step * self.case.numerics.dt_s
        if self.solver is not None:
            self.solver.forget_history()       # as the fresh solver of a resumed run
        self._reopen_from(grains, "restart.data", f"checkpoint at t = {step * self.case.numerics.dt_s:.6f} s")
        self.timers.checkpoint_s += time.perf_counter() - to

    def _restore(self, ck: dict):
        """Continue from a loaded checkpoint: the engine on its grains, the counters, the gas,
        the observer. Returns (info, (step, k, pressure, fields))."""
        from coupling.run.gas import GridFields
        meta = ck["meta"]
        self.n_removed, self.n_initial = int(meta["n_removed"]), int(meta["n_initial"])
        for key, v in meta["timers"].items():
            setattr(self.timers, key, v)
        for key, v in meta["gas"].items():
            setattr(self.gas, key, v)
        pressure = ck["pressure"]
        fields = GridFields(*ck["fields"]) if ck["fields"] is not None else None
        if self.stepper is not None:
            self.stepper.pressure = pressure
            self.stepper.prev = ((GridFields(*ck["prev"]), meta["prev_interval_s"])
                                 if ck["prev"] is not None else None)
        if self.observer is not None and meta.get("observer") is not None:
            self.observer.restore(meta["observer"])
        self._last_checkpoint_s = float(meta["t_s"])
        self._overlaps = ()                 # recomputed on the restored atoms below
        self._reopen_from(ck["grains"] if self.rank == 0 else None, "restart.data",
                          f"checkpoint at t = {meta['t_s']:.6f} s")
        self.t_wall0 = time.perf_counter() - float(meta["wall_elapsed_s"])
        return dict(meta["info"]), (int(meta["step"]), int(meta["k"]), pressure, fields)


def _catch_stop_signals(run: InjectionRun) -> dict:
    """SIGINT and SIGTERM ask the run to stop at the end of the interval under way (with a
    checkpoint) instead of killing it mid-step; only in the main thread (signal's rule)."""
    import signal
    import threading
    if threading.current_thread() is not threading.main_thread():
        return {}

    def ask(signum, _frame):
        run._stop = signal.Signals(signum).name

    return {sig: signal.signal(sig, ask) for sig in (signal.SIGINT, signal.SIGTERM)}


def _restore_signals(handlers: dict) -> None:
    import signal
    for sig, h in handlers.items():
        signal.signal(sig, h)


def _speed_quantile(lmp, q: float) -> float:
    """The q-quantile of the mobile grains' speeds [m/s] over all ranks (gathered: it is
    asked every 0.5 ms of the standing cell only)."""
    v, t = lmp.v, lmp.type
    speeds = np.hypot(v[:, 0], v[:, 1])[t == 1]
    allv = lmp.comm.allgather(speeds)
    allv = np.concatenate(allv) if allv else speeds
    return float(np.quantile(allv, q)) if allv.size else 0.0


def _check_time_step(case: Case, r_m: np.ndarray, density: float) -> None:
    t_contact = contact_time_s(float(r_m.min()), density, case.numerics.kn_N_per_m)
    if case.numerics.dt_s > t_contact / 10.0:
        raise UserError(f"[numerics] dt_s={case.numerics.dt_s:g} s does not resolve the contact time "
                        f"{t_contact:.3g} s of the smallest grains of this packing; use dt_s <= {t_contact / 10:.3g}")
