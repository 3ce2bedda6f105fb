"""What a coupled run writes while it runs: snapshots, VTK, timeseries.csv rows, the progress
line, and summary.json at the end (``RunObserver``). The run object (coupling/run/injection.py)
hands it the grains and the fields at each snapshot time; the measures are computed here,
once, from what the snapshot holds.
"""

from __future__ import annotations

import math
import sys
import time
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any, Callable

import numpy as np

from coupling.errors import NumericalError
from coupling.io import TimeseriesWriter, write_json_atomic, write_snapshot, write_vtk
from coupling.io.snapshots import Snapshot
from coupling.measure import MEASURE_UNITS, Measurer, summarize_series
from coupling.measure.measures import merge_values
from coupling.measure.series import run_measures
from coupling.pressure import permeability_from_solid_fraction_2d
from coupling.run.threads import free_thread_affinity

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

#: A settled layer: at most this fraction of the grains still moving.
SETTLED_MOVING_FRACTION = 1e-3


class Progress:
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


def settled_reason(rows, case) -> str:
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


def gather_grains(lmp, comm) -> dict[str, np.ndarray] | None:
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


class RunObserver:
    """Snapshots, VTK, timeseries.csv and summary.json of one run folder (rank 0 writes; every
    rank takes part in gathering the grains). ``rows`` holds the timeseries rows written so far
    (rank 0), from which the run decides whether it has settled."""

    def __init__(self, case, run_dir: Path, grid, *, progress_total_s: float, rank: int):
        self.case, self.run_dir, self.grid, self.rank = case, Path(run_dir), grid, rank
        self.rows: list[dict[str, Any]] = []
        self.index = 0
        self.measurer: Measurer | None = None
        self.ts: TimeseriesWriter | None = None
        self.progress = Progress(progress_total_s, case.output.progress and rank == 0)
        # Snapshot files (npz, VTK) are written by one background thread while the run goes
        # on: compressing and writing release the GIL, and so does the engine's run command,
        # so the writing overlaps the DEM (issue 11: snapshots off the critical path). The
        # measures of the empty structure stay in the run's thread: whether the run stops at
        # this snapshot needs them. The solid-fraction measures (A_c, k, r_c, r_d, r_front:
        # more than half the cost) follow on the same thread; a row reaches timeseries.csv
        # once they are in, in order, and every row is whole before a checkpoint or the summary.
        self._writer: ThreadPoolExecutor | None = None
        # CPU seconds the writer thread spent on its tasks (files, solid-fraction measures,
        # checkpoint saves): with as many ranks as cores they come out of the DEM's time
        # (summary.json: wall_time_breakdown_s.writer_cpu_s)
        self.writer_cpu_s = 0.0
        self._pending: list[Future] = []
        self._rows_waiting: list[tuple[int, Future]] = []     # (index in rows, fraction measures)

    def _background(self) -> ThreadPoolExecutor:
        if self._writer is None:
            # on any core, as the pressure thread (mpirun binds the rank, and so this thread, to one)
            self._writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="heleshaw-snapshots",
                                              initializer=free_thread_affinity)
        return self._writer

    def _submit(self, fn, *args) -> Future:
        """``fn(*args)`` on the writer thread, its CPU time added to ``writer_cpu_s`` (by that
        thread alone: no lock needed)."""
        def timed():
            t0 = time.thread_time()
            try:
                return fn(*args)
            finally:
                self.writer_cpu_s += time.thread_time() - t0
        return self._background().submit(timed)

    def _write_in_background(self, fn, *args) -> None:
        self._check_writes(wait=False)
        self._pending.append(self._submit(fn, *args))

    def _check_writes(self, wait: bool) -> None:
        """Raise the error of a failed write; with ``wait``, first wait for every write."""
        keep = []
        for f in self._pending:
            if wait or f.done():
                f.result()          # re-raises the writer's exception here, in the run's thread
            else:
                keep.append(f)
        self._pending = keep

    @staticmethod
    def _merged(row: dict[str, Any], fraction: dict[str, Any]) -> dict[str, Any]:
        """A row with its solid-fraction measures, in timeseries.csv's column order (a new dict)."""
        measures = merge_values({k: row[k] for k in MEASURE_UNITS if k in row} | {"t_s": row["t_s"]}, fraction)
        return measures | {k: v for k, v in row.items() if k not in measures}

    def _complete_rows(self, wait: bool) -> None:
        """Merge the solid-fraction measures into their rows and append the rows to
        timeseries.csv, in order (a row waits for the ones before it); with ``wait``, all."""
        while self._rows_waiting and (wait or self._rows_waiting[0][1].done()):
            i, fut = self._rows_waiting.pop(0)
            # a failed measure raises here, in the run's thread
            self.rows[i] = row = self._merged(self.rows[i], fut.result())
            self.ts.append(row)

    def flush(self) -> None:
        """Wait until every snapshot handed to the writer is on disk and every row measured and
        in timeseries.csv (checkpoints, the end)."""
        self._check_writes(wait=True)
        self._complete_rows(wait=True)

    def close(self, raise_errors: bool = True) -> None:
        """Flush and stop the writer thread (the run's end; after another error, with
        ``raise_errors=False``, the writes in flight still finish but cannot mask it)."""
        try:
            self.flush()
        except Exception:
            if raise_errors:
                raise
        finally:
            if self._writer is not None:
                self._writer.shutdown(wait=True)
                self._writer = None

    def observe(self, run, t_s: float, pressure, fields) -> dict[str, Any] | None:
        """Snapshot ``index`` at ``t_s`` [s] of ``run`` (an InjectionRun: its engine, grains
        removed so far, pressure solver, gas budget): write it, measure it, append its row."""
        from mpi4py import MPI
        lmp, comm = run.lmp, run.comm
        grains = gather_grains(lmp, comm)
        n_sliding = lmp.fix_scalar("fric")
        # the deepest overlap: kept by pair_style gran/heleshaw's loop on every rank (the same
        # bits as from the positions, tests/integration/test_pair_gran_heleshaw.py), else
        # from the gathered positions on rank 0 (a k-d tree of all grains: 0.2-0.4 s at full
        # scale, the other ranks waiting); also when grains left the rim since the loop ran
        # (its maximum may be a removed grain's)
        local = None if run.grains_removed_since_forces else lmp.max_overlap_fraction()
        kept = comm.allreduce(local is not None, op=MPI.LAND)
        overlap_kept = comm.allreduce(local if kept else 0.0, op=MPI.MAX) if kept else None
        index = self.index
        self.index += 1
        if comm.Get_rank() != 0:
            return None
        case, grid = self.case, self.grid
        cell, nm = case.cell, case.numerics
        overlap = (overlap_kept if overlap_kept is not None
                   else max_overlap_fraction(grains["x_m"], grains["y_m"], grains["r_m"]))
        if overlap > nm.max_overlap_fraction:
            raise NumericalError(f"contact overlap {overlap:.3g} of a diameter at t = {t_s:.5f} s exceeds "
                                 f"max_overlap_fraction = {nm.max_overlap_fraction} (kn_N_per_m = {nm.kn_N_per_m:g} too soft?)")
        if fields is None:   # uncoupled reference run: fields from the grains, no gas
            from coupling.exchange import deposit
            fields = deposit(grid, grains["x_m"], grains["y_m"], grains["r_m"], grains["vx_m_s"], grains["vy_m_s"])
        if pressure is None:
            pressure = np.full(grid.shape, case.injection.p_atm_pa)
        # own copies of the fields: the writer thread reads them while the run steps on
        snap = {
            "t_s": t_s, "r_in_m": cell.r_in_m, "r_out_m": cell.r_out_m, "h_m": grid.h_m,
            "grid_margin_m": grid.margin_m, "pressure_pa": np.array(pressure, copy=True),
            "solid_fraction_2d": np.array(fields[0], copy=True), "ux_m_s": np.array(fields[1], copy=True),
            "uy_m_s": np.array(fields[2], copy=True),
            "permeability_m2": permeability_from_solid_fraction_2d(fields[0], case.gas.bead_radius_m,
                                                                   case.gas.rho_min_3d),
            "overpressure_pa": case.injection.overpressure_pa, "p_atm_pa": case.injection.p_atm_pa,
            "gap_m": cell.gap_m, "bead_radius_m": case.gas.bead_radius_m,
            **{k: grains[k] for k in ("id", "x_m", "y_m", "r_m", "vx_m_s", "vy_m_s", "p_par_pa", "friction_N",
                                     "sliding", "fx_drag_N", "fy_drag_N")},
        }
        snapshot = Snapshot(index=index, arrays={k: np.asarray(v) for k, v in snap.items()})
        self._write_in_background(self._write_files, index, snap, snapshot)
        if self.measurer is None:
            self.measurer = Measurer(snapshot, case.measure)
        values = self.measurer.measure_empty(snapshot)
        fraction = self._submit(self.measurer.measure_fraction, snapshot, values["A_i_m2"])
        row = {"t_s": t_s, **values}
        solver, gas = run.solver, run.gas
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
        row.update(n_grains=int(grains["id"].size), n_removed=run.n_removed, n_sliding=int(n_sliding),
                   n_moving=int(np.count_nonzero(v2 > MOVING_SPEED_M_S ** 2)),
                   ke_J=float(0.5 * np.sum(grains["rmass"] * v2)), v_max_m_s=float(np.sqrt(v2.max(initial=0.0))),
                   max_overlap_frac=overlap, wall_s=round(time.perf_counter() - run.t_wall0, 3))
        if self.ts is None:
            units = {**MEASURE_UNITS, **EXTRA_UNITS}
            columns = (["t_s"] + [c for c in MEASURE_UNITS if c != "t_s"]
                       + [c for c in EXTRA_UNITS if c not in MEASURE_UNITS and c != "t_s"])
            self.ts = TimeseriesWriter(self.run_dir / "timeseries.csv", columns, units)
        self.rows.append(row)
        self._rows_waiting.append((len(self.rows) - 1, fraction))
        self._complete_rows(wait=False)
        self.progress.update(t_s, row.get("r_i_m", float("nan")), run.n_removed, row.get("regime"))
        return row

    def _write_files(self, index: int, snap: dict[str, Any], snapshot: Snapshot) -> None:
        write_snapshot(self.run_dir, index, **snap)
        if self.case.output.vtk:
            write_vtk(self.run_dir, snapshot)

    def state(self) -> dict[str, Any]:
        """What a checkpoint keeps of the observer (rank 0); the snapshots it counts are on
        disk when it returns."""
        self.flush()
        return {"index": self.index, "rows": self.rows, "columns": self.ts.columns if self.ts else None,
                "writer_cpu_s": self.writer_cpu_s}

    def after_writes(self, fn: Callable[[dict[str, Any]], Any]) -> None:
        """Call ``fn(state)`` on the writer thread once every snapshot handed to it so far is
        on disk and measured, ``state`` being what ``state()`` returns now after a flush (the
        rows so far, copied, with their solid-fraction measures, which that thread has
        computed by then: it runs its tasks in order). A checkpoint's file is saved this way
        (coupling/run/injection.py), so that the run's thread does not wait for the last
        snapshots' VTK and measures (issue 11: at full scale 0.1-0.2 s of the 1.0-1.3 s a
        checkpoint took, more when the writer thread lags behind the run on a loaded
        machine), and the file still appears only after the snapshots it counts. An error
        of ``fn`` is raised in the run's thread at the next snapshot or at the end."""
        rows, waiting = list(self.rows), list(self._rows_waiting)
        index, columns = self.index, (self.ts.columns if self.ts else None)

        def task() -> Any:
            out = list(rows)
            for i, fut in waiting:
                out[i] = self._merged(out[i], fut.result())
            # (on the writer thread, after every task before it: its CPU so far)
            return fn({"index": index, "rows": out, "columns": columns, "writer_cpu_s": self.writer_cpu_s})

        self._write_in_background(task)

    def restore(self, state: dict[str, Any]) -> None:
        """Continue after a checkpoint: the rows written until then (timeseries.csv rewritten
        with exactly them: rows a killed run wrote after its checkpoint are dropped), the next
        snapshot index, the measurer of snapshot 0."""
        from coupling.io import read_snapshot
        from coupling.io.snapshots import snapshot_paths
        self.index = int(state["index"])
        self.writer_cpu_s = float(state.get("writer_cpu_s", 0.0))     # absent in older checkpoints
        if self.rank != 0:
            return
        self.rows = list(state["rows"])
        if state["columns"] is not None:
            self.ts = TimeseriesWriter(self.run_dir / "timeseries.csv", state["columns"],
                                       {**MEASURE_UNITS, **EXTRA_UNITS})
            for row in self.rows:
                self.ts.append(row)
        paths = snapshot_paths(self.run_dir)
        if paths:
            self.measurer = Measurer(read_snapshot(paths[0]), self.case.measure)

    def stop_reason(self) -> str:
        """``settled_reason`` of the rows so far (rank 0)."""
        return settled_reason(self.rows, self.case)

    def finish(self, run, wall_s: float, extra: dict[str, Any]) -> dict[str, Any] | None:
        """summary.json (and the figures) from the rows; rank 0 returns the summary."""
        self.progress.done()
        if self.rank != 0:
            return None
        self.close()            # every snapshot on disk before the summary says the run ended
        case, rows = self.case, self.rows
        measures = run_measures(rows, case.measure, case.cell.r_out_m)
        last = rows[-1]
        summary = {
            "case": case.name, "overpressure_pa": case.injection.overpressure_pa, **measures,
            "n_grains_initial": run.n_initial, "n_grains_final": int(last["n_grains"]),
            "n_grains_removed": run.n_removed, "simulated_s": last["t_s"], "wall_time_s": round(wall_s, 2),
            "wall_time_breakdown_s": {**run.timers.as_dict(), "writer_cpu_s": round(self.writer_cpu_s, 3)},
            "mpi_ranks": run.comm.Get_size(),
            "p_mid_pa_final": last.get("p_mid_pa"), **extra,
        }
        if not case.numerics.gas_sees_solid_motion:
            summary["diagnostic"] = ("numerics.gas_sees_solid_motion = false: the gas does not see the solid's "
                                     "motion (no compaction overpressure); not the paper's eq. 2")
        summary = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in summary.items()}
        write_json_atomic(self.run_dir / "summary.json", summary)
        if case.output.figures:
            from coupling.io import plot_run
            try:
                plot_run(self.run_dir, case.measure)
            except Exception as exc:  # figures are not worth losing a finished run over
                print(f"heleshaw run: warning: figures not written: {exc}", file=sys.stderr)
        return summary
