"""The coupled injection run: LIGGGHTS grains + gas pressure + plate friction.

One coupling interval (at most ``numerics.steps_per_coupling`` DEM steps of ``dt_s``, fewer
when grains move fast, see ``interval_steps``):

1. every rank deposits its local grains on the grid (exact disc/cell overlaps); the
   per-cell sums are added over the ranks (one Allreduce), giving the 2D solid fraction
   and the solid velocity everywhere, identical on all ranks;
2. rank 0 advances the gas pressure implicitly over the interval (paper eq. 2-3) and
   broadcasts it;
3. every rank computes the drag -grad P / n (eq. 4) of its grains and writes it into
   LIGGGHTS (``fix drag``, an external force held over the interval);
4. LIGGGHTS advances the grains: contacts, drag, plate friction (eq. 1, last force),
   velocity Verlet;
5. grains beyond the open rim are removed and counted;
6. at snapshot times: measures, snapshot, VTK, time-series row (rank 0 writes).

Time pairing of the gas equation: the pressure P(t_k) is advanced from P(t_{k-1}) over the
interval [t_{k-1}, t_k] that has just ended, with the solid fractions at its two ends and
ITS length, so that the storage term d(phi P)/dt of eq. 2 divides each porosity change by
the time it took (intervals vary: the travel limit, landing on snapshots). The first
pressure, P(t_0), is the frozen-grain solve over the first interval (the valve opens one
interval before t = 0, so that the sharp initial front at the inlet does not kick the
grains). Without ``overlap_pressure`` the drag of interval k uses P(t_k). With it (default)
rank 0 solves P(t_k) on a second thread while LIGGGHTS runs interval k (LIGGGHTS runs in C
without the GIL, so the two use two cores), and the drag of interval k uses P(t_{k-1}):
the drag lags the pressure by one interval.

The drag is explicit over the interval (computed from the grains at its start), so the
interval is shortened until the fastest grain moves at most ``max_travel_per_coupling``
(default 20 %) of a grid cell in it; the pressure itself is implicit. In the quickstart,
5 % instead of 20 %, fixed 25-step intervals, or dt and interval halved change r_i by less
than 2 % (bench/convergence_quickstart.py).

Before the valve opens (t = 0) the packing relaxes without gas until the plate friction
holds every grain (at most ``relax_s``): the preparation's softer contacts leave overlaps
of up to a few % of a diameter, whose release under the injection's stiffer contacts would
otherwise count as grain motion.

The run folder is created only after the case has been validated and the packing is
there; its ``status.json`` says ``incomplete`` until the run ends (``complete``, ``failed``
with the reason, or ``interrupted``); a killed run stays ``incomplete``, and
every file in the folder is readable (all written atomically or line by line).
"""

from __future__ import annotations

import math
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from coupling.engine.datafile import write_data
from coupling.errors import NumericalError, UserError
from coupling.exchange import (carrier_velocity, deposit_sums, drag_forces, fields_from_sums, grain_overlaps,
                               smooth_sums)
from coupling.grid import CellGrid
from coupling.io import TimeseriesWriter, write_json_atomic, write_snapshot, write_text_atomic, write_vtk
from coupling.io.snapshots import Snapshot
from coupling.measure import MEASURE_UNITS, Measurer, summarize_series
from coupling.pressure import PressureSolver, permeability_from_solid_fraction_2d
from coupling.run.case import Case, contact_time_s
from coupling.run.filling import FROZEN_TYPE, fill_commands, wall_grains

REPO = Path(__file__).resolve().parents[2]
LAYER_SCRIPT = REPO / "liggghts_inputs" / "hele_shaw_layer.in"

#: Columns of timeseries.csv beyond the measures, with units.
EXTRA_UNITS = {
    "t_s": "s", "p_inlet_pa": "Pa", "p_mid_pa": "Pa", "n_grains": "1", "n_removed": "1",
    "gas_in_m3_s": "m^3/s", "gas_out_m3_s": "m^3/s", "n_sliding": "1", "ke_J": "J",
    "v_max_m_s": "m/s", "max_overlap_frac": "1", "newton_iterations": "1", "wall_s": "s",
    "gas_in_total_m3": "m^3", "gas_out_total_m3": "m^3", "gas_excess_m3": "m^3", "n_moving": "1",
}

#: A grain "moves" (timeseries.csv n_moving, the settled test) above this speed [m/s]. The
#: fix's sliding count is no measure of motion: grains at the bound of their friction flicker
#: between stick and slide at rest, as most do in a layer that carries a filling stress.
MOVING_SPEED_M_S = 1e-3


@dataclass
class Timers:
    dem_s: float = 0.0
    deposit_s: float = 0.0
    pressure_s: float = 0.0
    drag_s: float = 0.0
    output_s: float = 0.0
    intervals: int = 0

    def as_dict(self) -> dict[str, float]:
        return {k: round(v, 3) for k, v in self.__dict__.items()}


@dataclass
class RunResult:
    run_dir: Path
    summary: dict[str, Any]
    timers: Timers = field(default_factory=Timers)


def write_status(run_dir: Path, status: str, **extra) -> None:
    write_json_atomic(run_dir / "status.json", {"status": status, **extra})


class _Progress:
    """One status line on stderr: simulated time, ETA, r_i, grains removed."""

    def __init__(self, total_s: float, enabled: bool):
        self.total = total_s
        self.enabled = enabled
        self.tty = sys.stderr.isatty()
        self.t0 = time.perf_counter()
        self.last_print = -1.0

    def update(self, t_s: float, r_i_m: float, removed: int, regime: Any) -> None:
        if not self.enabled:
            return
        wall = time.perf_counter() - self.t0
        frac = min(1.0, t_s / self.total)
        eta = wall * (1 - frac) / frac if frac > 0 else float("nan")
        bar = "#" * int(30 * frac) + "." * (30 - int(30 * frac))
        ri = "-" if not np.isfinite(r_i_m) else f"{1e3 * r_i_m:.1f} mm"
        line = (f"[{bar}] t={t_s:.4f}/{self.total:.4f} s  ETA {eta:6.0f} s  r_i={ri}  "
                f"regime={regime}  removed={removed}")
        if self.tty:
            print("\r" + line, end="", file=sys.stderr, flush=True)
        elif frac - self.last_print >= 0.1 or frac >= 1.0:
            print(line, file=sys.stderr, flush=True)
            self.last_print = frac

    def done(self) -> None:
        if self.enabled and self.tty:
            print(file=sys.stderr)


def default_run_dir(case: Case) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return case.folder / "runs" / stamp


def run_injection(case: Case, packing, run_dir: Path, *, comm=None, couple: bool = True,
                  n_steps: int | None = None, write_outputs: bool = True) -> RunResult:
    """Run the coupled injection for ``case`` from ``packing`` (a PreparedPacking-like object
    with x_m, y_m, r_m and summary) into ``run_dir`` (created by the caller, empty).

    ``couple=False`` runs the same DEM (plate friction included) without the gas: no
    deposition, no pressure, zero drag (the benchmark's reference). ``n_steps`` stops
    after that many DEM steps instead of ``duration_s``. ``write_outputs=False`` skips
    snapshots/VTK/figures (benchmarks).
    """
    from mpi4py import MPI

    from coupling.engine import Liggghts

    comm = MPI.COMM_WORLD if comm is None else comm
    rank = comm.Get_rank()
    nm, cell = case.numerics, case.cell
    run_dir = Path(run_dir)
    density = case.grains.liggghts_density(cell.gap_m)
    x0, y0, r0 = (np.asarray(packing.x_m, float), np.asarray(packing.y_m, float),
                  np.asarray(packing.r_m, float))
    # the grid holds whole grains centred inside the rim, and what smoothing spreads of them
    grid = CellGrid(r_in_m=cell.r_in_m, r_out_m=cell.r_out_m, h_m=nm.cell_size_m,
                    margin_m=float(r0.max()) + nm.smoothing_passes * nm.cell_size_m)
    _check_time_step(case, r0, density)
    n_initial = int(x0.size)
    margin = 4 * float(r0.max()) + 4 * nm.cell_size_m
    half = cell.r_out_m + margin
    data_file = run_dir / "initial.data"
    filling = case.injection.initial_stress == "filling"
    if rank == 0:
        write_text_atomic(run_dir / "config.toml", case.to_toml())
        xd, yd, rd, types = x0, y0, r0, None
        if filling:        # the closed rim and the plugged inlet of the standing cell
            xw, yw, rw = wall_grains(cell.r_in_m, cell.r_out_m, float(np.median(r0)))
            xd, yd, rd = np.concatenate([x0, xw]), np.concatenate([y0, yw]), np.concatenate([r0, rw])
            types = np.concatenate([np.ones(x0.size, int), np.full(xw.size, FROZEN_TYPE)])
        write_data(data_file, xd, yd, rd, density, box_m=(-half, half, -half, half), types=types,
                   title=f"heleshaw injection start, case {case.name}")
    comm.Barrier()

    solver = PressureSolver(grid, case.gas_params(), case.solver) if couple and rank == 0 else None
    timers = Timers()
    # Time is counted in DEM steps: snapshots fall on exact steps, intervals adapt (below).
    total_steps = int(round(case.injection.duration_s / nm.dt_s)) if n_steps is None else int(n_steps)
    snap_steps = max(1, int(round(case.output.snapshot_every_s / nm.dt_s)))
    progress = _Progress(total_steps * nm.dt_s, case.output.progress and rank == 0 and write_outputs)

    lmp = Liggghts(comm=comm, screen=False, log_path=run_dir / "log.liggghts")
    executor = ThreadPoolExecutor(max_workers=1) if solver is not None and nm.overlap_pressure else None
    try:
        lmp.set_variables({
            "data_file": data_file, "kn_N_per_m": repr(nm.kn_N_per_m), "gamman_per_s": repr(nm.gamman_per_s),
            "dt_s": repr(nm.dt_s), "skin_m": repr(nm.skin_m), "gamma": repr(case.friction.gamma),
            "lambda": repr(case.friction.janssen_lambda), "gap_m": repr(cell.gap_m),
            "gravity_m_s2": repr(case.friction.gravity_m_s2), "stress_every": case.friction.stress_every,
            "stress_volume": case.friction.stress_volume})
        lmp.file(LAYER_SCRIPT)
        # the open rim: grains whose centre passed it are removed (paper section II)
        lmp.command(f"region beyond_rim cylinder z 0 0 {cell.r_out_m!r} INF INF side out units box")

        fill = {}
        if filling:
            tc = time.perf_counter()
            fill = _fill_stress(lmp, case, n_initial)
            timers.dem_s += time.perf_counter() - tc
        # --- before the valve opens: relax the residual overlaps of the preparation -------
        relax_steps = int(round(nm.relax_s / nm.dt_s))
        relaxed_steps = 0
        if relax_steps:
            lmp.external_forces("drag")[:, :] = 0.0
            tc = time.perf_counter()
            chunk = max(1, min(relax_steps, int(round(5e-4 / nm.dt_s))))
            while relaxed_steps < relax_steps:      # until friction holds every grain
                lmp.command(f"run {chunk}" + ("" if relaxed_steps == 0 else " pre no post no"))
                relaxed_steps += chunk
                if lmp.fix_scalar("fric") == 0.0:
                    break
            timers.dem_s += time.perf_counter() - tc
        relax = {**fill, "relax_time_s": relaxed_steps * nm.dt_s,
                 "relax_grains_still_sliding": int(lmp.fix_scalar("fric")) if relax_steps else None}
        # grains the relaxation pushed over the open rim (the filling stress, opened) leave
        # before the valve opens: the injection starts with the grains inside
        out_before = _remove_beyond_rim(lmp, comm, cell.r_out_m)
        n_initial -= out_before
        relax["grains_out_before_valve"] = out_before
        pressure = solver.initial_pressure() if solver is not None else None
        if couple:
            pressure = comm.bcast(pressure, root=0)
        measurer = None
        ts = None
        rows: list[dict[str, Any]] = []
        n_removed = 0
        fields = None
        t_wall0 = time.perf_counter()
        need_setup = relax_steps == 0 or out_before > 0
        snap_index = 0
        step = 0                 # DEM steps since the valve opened
        k = 0                    # coupling intervals done
        pending = None           # pressure solve running beside LIGGGHTS (overlap_pressure)
        fields_prev = None       # grid fields at the start of the last interval
        end_reason = "duration"  # why the run ended: duration, settled, breakthrough or emptied
        gas = GasBudget()
        last_interval = 0.0      # its length [s]
        while True:
            t_s = step * nm.dt_s
            # --- grains -> grid -------------------------------------------------------
            x, v, r = lmp.x, lmp.v, lmp.radius
            if not (np.all(np.isfinite(x[:, :2])) and np.all(np.isfinite(v[:, :2]))):
                raise NumericalError(f"grain positions or velocities became NaN/inf at t = {t_s:.6f} s "
                                     f"(time step {nm.dt_s:g} s too large for kn = {nm.kn_N_per_m:g} N/m?)")
            if couple:
                tc = time.perf_counter()
                # the grains stay put until the drag is computed: one overlap computation serves both
                overlaps = grain_overlaps(grid, x[:, 0], x[:, 1], r)
                sums = deposit_sums(grid, x[:, 0], x[:, 1], r, v[:, 0], v[:, 1], overlaps=overlaps)
                packed = np.concatenate(sums)
                total_sums = np.empty_like(packed)
                comm.Allreduce(packed, total_sums, op=MPI.SUM)
                m = grid.n * grid.n
                area, area_vx, area_vy = smooth_sums(grid, total_sums[:m], total_sums[m:2 * m], total_sums[2 * m:],
                                                     passes=nm.smoothing_passes)
                rho2d, ux, uy = fields_from_sums(grid, area, area_vx, area_vy)
                # solid velocity in the gas equation: vanishes where there is no medium
                fields = (rho2d, *carrier_velocity(grid, rho2d, ux, uy, nm.drag_rho_min_2d))
                timers.deposit_s += time.perf_counter() - tc
            if pending is not None:          # P(t_{k-1}), solved while LIGGGHTS ran the last interval
                tc = time.perf_counter()
                pressure = gas.record(*pending.result())
                pending = None
                timers.pressure_s += time.perf_counter() - tc
            if couple and k > 0 and not nm.overlap_pressure:
                # P(t_k) from P(t_{k-1}) over the interval that just ended: the porosity
                # change of that interval divided by ITS length (eq. 2, storage term)
                tc = time.perf_counter()
                if rank == 0:
                    pressure = gas.record(*gas_step(solver, pressure, fields, fields_prev, last_interval))
                timers.pressure_s += time.perf_counter() - tc
            if couple and k > 0:
                pressure = comm.bcast(pressure, root=0)
            done = step >= total_steps
            if write_outputs and (step % snap_steps == 0 or done):
                to = time.perf_counter()
                row, measurer, ts = _output(case, lmp, comm, grid, run_dir, snap_index, t_s, pressure, fields,
                                            solver, measurer, ts, n_removed, n_initial, t_wall0, gas)
                snap_index += 1
                if rank == 0:
                    rows.append(row)
                    progress.update(t_s, row.get("r_i_m", float("nan")), n_removed, row.get("regime"))
                if not done and case.injection.stop_when_settled:
                    end_reason = comm.bcast(settled_reason(rows, case) if rank == 0 else None, root=0)
                    done = end_reason != "duration"
                timers.output_s += time.perf_counter() - to
            if done:
                break
            # --- the interval: as long as allowed, as short as the fastest grain needs -------
            v_max = comm.allreduce(float(np.sqrt(np.max(v[:, 0] ** 2 + v[:, 1] ** 2, initial=0.0))), op=MPI.MAX)
            steps = interval_steps(nm, grid.h_m, v_max)
            steps = min(steps, snap_steps - step % snap_steps, total_steps - step)   # land on snapshots
            interval = steps * nm.dt_s
            # --- gas pressure (rank 0), broadcast ------------------------------------------
            if couple:
                if k == 0:
                    # P(t_0): the valve opened one interval before t = 0, the grains held still
                    # meanwhile, so that the sharp initial front at the inlet does not kick them
                    tc = time.perf_counter()
                    if rank == 0:
                        gas.initial_m3 = solver.gas_content_m3(pressure, fields[0])
                        pressure = gas.record(*gas_step(solver, pressure, fields, fields, interval))
                    pressure = comm.bcast(pressure, root=0)
                    timers.pressure_s += time.perf_counter() - tc
                # --- grid -> grains: the drag of eq. (4) ---------------------------------
                tc = time.perf_counter()
                fx, fy = drag_forces(grid, pressure, fields[0], x[:, 0], x[:, 1], r, cell.gap_m,
                                     rho_min_2d=nm.drag_rho_min_2d, overlaps=overlaps)
                timers.drag_s += time.perf_counter() - tc
            ext = lmp.external_forces("drag")
            ext[:, :] = 0.0
            if couple and ext.shape[0]:
                ext[:, 0] = fx
                ext[:, 1] = fy
            # --- DEM over the interval ----------------------------------------------------
            if couple and rank == 0 and nm.overlap_pressure and k > 0:
                # P(t_k) from P(t_{k-1}) over the interval that just ended (its porosity change
                # over its own length), on the other core while LIGGGHTS runs this interval
                # (ctypes releases the GIL); the drag of the next interval uses it
                pending = executor.submit(gas_step, solver, pressure, fields, fields_prev, last_interval)
            fields_prev, last_interval = fields, interval
            tc = time.perf_counter()
            lmp.command(f"run {steps}" + ("" if need_setup else " pre no post no"))
            need_setup = False
            step += steps
            k += 1
            # --- open rim: remove grains beyond it ----------------------------------------
            out_all = _remove_beyond_rim(lmp, comm, cell.r_out_m)
            if out_all:
                n_removed += out_all
                need_setup = True          # local atom lists changed: full setup next run
            timers.dem_s += time.perf_counter() - tc
            if n_removed >= n_initial:     # the gas blew the whole layer out: nothing left to run
                end_reason = "emptied"
                break
        timers.intervals = k
        progress.done()
        summary = None
        if rank == 0 and write_outputs:
            summary = _finish(case, run_dir, rows, n_removed, n_initial, time.perf_counter() - t_wall0, timers,
                              comm.Get_size(), {**relax, "end_reason": end_reason})
        n_now = lmp.natoms
        summary = comm.bcast(summary, root=0)
    finally:
        if executor is not None:
            executor.shutdown(wait=True)
        lmp.close()
    if n_now + n_removed != n_initial:
        raise NumericalError(f"grains not conserved: {n_now} in the cell + {n_removed} removed "
                             f"!= {n_initial} at the start (lost atoms)")
    return RunResult(run_dir=run_dir, summary=summary or {}, timers=timers)


def _remove_beyond_rim(lmp, comm, r_out_m: float) -> int:
    """Delete the grains whose centre has passed the open rim (all ranks); how many."""
    from mpi4py import MPI
    rr = np.hypot(lmp.x[:, 0], lmp.x[:, 1])
    out = comm.allreduce(int(np.count_nonzero(rr > r_out_m)), op=MPI.SUM)
    if out:
        lmp.command("delete_atoms region beyond_rim compress no")
    return out


def gas_step(solver, pressure, fields, fields_old, dt_s):
    """P at the end of one interval of ``dt_s`` [s] whose solid fraction went from
    ``fields_old[0]`` to ``fields[0]`` (solid velocity ``fields[1:]`` at its end), the gas
    that came in at the inlet and left at the rim over it, and the gas then in the layer
    (volumes at P_atm [m^3])."""
    P = solver.step(pressure, fields[0], fields[1], fields[2], dt_s, solid_fraction_old_2d=fields_old[0])
    flux = solver.stats.flux
    return P, flux.inlet_m3_s * dt_s, flux.rim_m3_s * dt_s, solver.gas_content_m3(P, fields[0])


@dataclass
class GasBudget:
    """Gas over the run, as volume at P_atm [m^3]: what came in at the inlet, what left at the
    rim (summed over the solved intervals) and what was in the layer at t = 0, so that the
    gas in the layer at any time can be checked against initial + in - out."""

    initial_m3: float = 0.0
    in_m3: float = 0.0
    out_m3: float = 0.0
    stored_m3: float = 0.0          # in the layer after the last solved interval

    def record(self, pressure, in_m3, out_m3, stored_m3):
        self.in_m3 += in_m3
        self.out_m3 += out_m3
        self.stored_m3 = stored_m3
        return pressure

    @property
    def excess_m3(self) -> float:
        """Gas in the layer minus (initial + in - out): what the discretisation lost (> 0: made)."""
        return self.stored_m3 - (self.initial_m3 + self.in_m3 - self.out_m3)


def _fill_stress(lmp, case: Case, n_grains: int) -> dict[str, Any]:
    """The experiment's vertical filling on the run's contacts (coupling/run/filling.py):
    stand the cell (in-plane gravity ramped up, plates unloaded) until the grains have come
    to rest (or ``fill_s``), lay it flat, open the rim and the inlet. Returns what
    summary.json records."""
    from mpi4py import MPI
    nm = case.numerics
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
        # settled: 99 % of the grains slower than 1 mm/s (the sliding count is no measure: grains
        # at the bound of the friction, e.g. under the free top, flicker between stick and slide)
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


#: The standing cell has settled when this fraction of the grains moves slower than
#: FILL_SETTLED_SPEED_M_S [m/s]. A shrunk packing keeps compacting under its weight (its top
#: avalanches into the gaps): summary.json says how fast its grains still moved.
FILL_SETTLED_QUANTILE = 0.99
FILL_SETTLED_SPEED_M_S = 1e-3


def _speed_quantile(lmp, q: float) -> float:
    """The q-quantile of the mobile grains' speeds [m/s] over all ranks (gathered: it is
    asked every 0.5 ms of the standing cell only)."""
    v, t = lmp.v, lmp.type
    speeds = np.hypot(v[:, 0], v[:, 1])[t == 1]
    allv = lmp.comm.allgather(speeds)
    allv = np.concatenate(allv) if allv else speeds
    return float(np.quantile(allv, q)) if allv.size else 0.0


#: A settled layer: at most this fraction of the grains still moving.
SETTLED_MOVING_FRACTION = 1e-3


def settled_reason(rows, case: Case) -> str:
    """Why a run may stop at its last snapshot: "breakthrough" (an empty finger joins the
    inlet to the rim: regime 4, paper III), "settled" (the empty structure has not grown for
    ``[measure] stable_window_s``, paper's "stabilized", and at most 0.1 % of the grains
    still move faster than 1 mm/s: the rest of the layer is at rest), else "duration"."""
    last = rows[-1]
    if last.get("breakthrough"):
        return "breakthrough"
    if len(rows) < 2 or last.get("regime") == 1 and last["t_s"] < case.measure.stable_window_s:
        return "duration"
    series = summarize_series(rows, case.measure, case.cell.r_out_m)
    moving = last.get("n_moving", 0) / max(1, last.get("n_grains", 1))
    if math.isfinite(series["t_stable_s"]) and moving <= SETTLED_MOVING_FRACTION:
        return "settled"
    return "duration"


def interval_steps(nm, h_m: float, v_max_m_s: float) -> int:
    """DEM steps of the next coupling interval: ``steps_per_coupling`` at most, fewer when the
    fastest grain would travel more than ``max_travel_per_coupling`` of a grid cell (the drag
    is held over the interval, so the grains must not outrun it), ``min_steps_per_coupling``
    at least."""
    n = nm.steps_per_coupling
    if v_max_m_s > 0.0:
        n = min(n, int(nm.max_travel_per_coupling * h_m / (v_max_m_s * nm.dt_s)))
    return max(nm.min_steps_per_coupling, min(n, nm.steps_per_coupling))


def _check_time_step(case: Case, r_m: np.ndarray, density: float) -> None:
    t_contact = contact_time_s(float(r_m.min()), density, case.numerics.kn_N_per_m)
    if case.numerics.dt_s > t_contact / 10.0:
        raise UserError(f"[numerics] dt_s={case.numerics.dt_s:g} s does not resolve the contact time "
                        f"{t_contact:.3g} s of the smallest grains of this packing; use dt_s <= {t_contact / 10:.3g}")


def _gather_grains(lmp, comm) -> dict[str, np.ndarray] | None:
    """All grains on rank 0, sorted by ID (None on other ranks)."""
    fric = lmp.fix_peratom("fric")
    drag = lmp.external_forces("drag")
    local = {
        "id": lmp.id.astype(np.int64), "x_m": lmp.x[:, 0].copy(), "y_m": lmp.x[:, 1].copy(),
        "r_m": lmp.radius.copy(), "vx_m_s": lmp.v[:, 0].copy(), "vy_m_s": lmp.v[:, 1].copy(),
        "p_par_pa": fric[:, 0].copy(), "friction_N": np.hypot(fric[:, 1], fric[:, 2]),
        "sliding": fric[:, 4].astype(np.int8), "fx_drag_N": drag[:, 0].copy(), "fy_drag_N": drag[:, 1].copy(),
        "rmass": lmp.rmass.copy(),
    }
    parts = comm.gather(local, root=0)
    if comm.Get_rank() != 0:
        return None
    cat = {k: np.concatenate([p[k] for p in parts]) for k in local}
    order = np.argsort(cat["id"])
    return {k: a[order] for k, a in cat.items()}


def max_overlap_fraction(x, y, r) -> float:
    """Largest contact overlap as a fraction of the smaller diameter of the pair."""
    from scipy.spatial import cKDTree
    if x.size < 2:
        return 0.0
    pts = np.column_stack([x, y])
    pairs = cKDTree(pts).query_pairs(2.0 * float(r.max()), output_type="ndarray")
    if pairs.size == 0:
        return 0.0
    i, j = pairs[:, 0], pairs[:, 1]
    dist = np.hypot(x[i] - x[j], y[i] - y[j])
    overlap = r[i] + r[j] - dist
    return float(max(0.0, np.max(overlap / (2.0 * np.minimum(r[i], r[j])))))


def _output(case, lmp, comm, grid, run_dir, index, t_s, pressure, fields, solver, measurer, ts,
            n_removed, n_initial, t_wall0, gas):
    grains = _gather_grains(lmp, comm)
    n_sliding = lmp.fix_scalar("fric")
    if comm.Get_rank() != 0:
        return None, measurer, ts
    cell, nm = case.cell, case.numerics
    overlap = max_overlap_fraction(grains["x_m"], grains["y_m"], grains["r_m"])
    if overlap > nm.max_overlap_fraction:
        raise NumericalError(f"contact overlap {overlap:.3f} of a diameter at t = {t_s:.5f} s exceeds "
                             f"max_overlap_fraction = {nm.max_overlap_fraction} (kn_N_per_m = {nm.kn_N_per_m:g} too soft?)")
    if fields is None:   # uncoupled reference run: fields from the grains, no gas
        from coupling.exchange import deposit
        fields = deposit(grid, grains["x_m"], grains["y_m"], grains["r_m"], grains["vx_m_s"], grains["vy_m_s"])
    if pressure is None:
        pressure = np.full(grid.shape, case.injection.p_atm_pa)
    snap = {
        "t_s": t_s, "r_in_m": cell.r_in_m, "r_out_m": cell.r_out_m, "h_m": grid.h_m, "grid_margin_m": grid.margin_m,
        "pressure_pa": pressure, "solid_fraction_2d": fields[0], "ux_m_s": fields[1], "uy_m_s": fields[2],
        "permeability_m2": permeability_from_solid_fraction_2d(fields[0], case.gas.bead_radius_m,
                                                               case.gas.rho_min_3d),
        "overpressure_pa": case.injection.overpressure_pa, "p_atm_pa": case.injection.p_atm_pa,
        "gap_m": cell.gap_m, "bead_radius_m": case.gas.bead_radius_m,
        **{k: grains[k] for k in ("id", "x_m", "y_m", "r_m", "vx_m_s", "vy_m_s", "p_par_pa", "friction_N",
                                 "sliding", "fx_drag_N", "fy_drag_N")},
    }
    write_snapshot(run_dir, index, **snap)
    snapshot = Snapshot(index=index, arrays={k: np.asarray(v) for k, v in snap.items()})
    if measurer is None:
        measurer = Measurer(snapshot, case.measure)
    values = measurer.measure(snapshot)
    if case.output.vtk:
        write_vtk(run_dir, snapshot)
    row = {"t_s": t_s, **values}
    if solver is not None:
        flux = solver.boundary_fluxes(pressure, fields[0], fields[1], fields[2])
        row["gas_in_m3_s"] = flux.inlet_m3_s
        row["gas_out_m3_s"] = flux.rim_m3_s
        # the budget of the solved pressure (with overlap_pressure one interval behind t_s)
        row["gas_in_total_m3"] = gas.in_m3
        row["gas_out_total_m3"] = gas.out_m3
        row["gas_excess_m3"] = gas.excess_m3
        row["p_mid_pa"] = float(solver.pressure_at_radius(pressure, 0.5 * (cell.r_in_m + cell.r_out_m)))
        row["newton_iterations"] = getattr(solver.stats, "newton_iterations", 0) if solver.stats else 0
    row["p_inlet_pa"] = case.injection.p_atm_pa + case.injection.overpressure_pa
    v2 = grains["vx_m_s"] ** 2 + grains["vy_m_s"] ** 2
    row.update(n_grains=int(grains["id"].size), n_removed=n_removed, n_sliding=int(n_sliding),
               n_moving=int(np.count_nonzero(v2 > MOVING_SPEED_M_S ** 2)),
               ke_J=float(0.5 * np.sum(grains["rmass"] * v2)), v_max_m_s=float(np.sqrt(v2.max(initial=0.0))),
               max_overlap_frac=overlap, wall_s=round(time.perf_counter() - t_wall0, 3))
    if ts is None:
        units = {**MEASURE_UNITS, **EXTRA_UNITS}
        columns = ["t_s"] + [c for c in values if c != "t_s"] + [c for c in EXTRA_UNITS if c not in values and c != "t_s"]
        ts = TimeseriesWriter(run_dir / "timeseries.csv", columns, units)
    ts.append(row)
    return row, measurer, ts


def _finish(case, run_dir, rows, n_removed, n_initial, wall_s, timers, nranks, relax) -> dict[str, Any]:
    series = summarize_series(rows, case.measure, case.cell.r_out_m)
    last = rows[-1]
    summary = {
        "case": case.name, "overpressure_pa": case.injection.overpressure_pa,
        "regime": series["regime"],
        **{k: last.get(k) for k in ("r_i_m", "r_c_m", "r_d_m", "r_min_m", "r_max_m", "ratio", "A_i_m2",
                                   "A_c_m2", "k", "r_front_m")},
        "t_stable_s": series["t_stable_s"], "t_breakthrough_s": series["t_breakthrough_s"],
        "t_front_at_rim_s": series["t_front_at_rim_s"],
        "n_grains_initial": n_initial, "n_grains_final": int(last["n_grains"]),
        "n_grains_removed": n_removed, "simulated_s": last["t_s"], "wall_time_s": round(wall_s, 2),
        "wall_time_breakdown_s": timers.as_dict(), "mpi_ranks": nranks,
        "p_mid_pa_final": last.get("p_mid_pa"), **relax,
    }
    summary = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in summary.items()}
    write_json_atomic(run_dir / "summary.json", summary)
    if case.output.figures:
        from coupling.io import plot_run
        try:
            plot_run(run_dir, case.measure)
        except Exception as exc:  # figures are not worth losing a finished run over
            print(f"heleshaw run: warning: figures not written: {exc}", file=sys.stderr)
    return summary
