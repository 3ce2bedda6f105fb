"""What a snapshot costs the run's critical path (issue 11), before and after, side by side.

    .venv/bin/python bench/bench_output.py RUN_DIR [--snapshots 4] [--repeats 2] [--vtk]

Replays the snapshots of a finished run (e.g. a full-scale one) through the two ways of
handling a snapshot, interleaved, and prints the time the run's thread spends per snapshot:

  sequential   as before issue 11: write the npz (and VTK) in the run's thread, then
               measure, with the grid radius recomputed at each ask (no cache) and the
               region dilations and hole fills on the whole measure raster
  background   as in the fourth session: the npz (and VTK) handed to the writer thread of
               RunObserver, measured in the run's thread with the grid radius cached and the
               morphology on the regions' bounding boxes (coupling/measure/regions.dilate,
               fill_holes: the same pixels)
  split        as now: the writer thread also computes the solid-fraction measures
               (Measurer.measure_fraction: A_c, k, r_c, r_d, r_front); the run's thread
               measures only the empty structure (Measurer.measure_empty), which decides
               whether the run stops (the same values, merged: coupling.measure.merge_values),
               since the seventh session on a window about the inlet that grows until the
               cavity fits (regions.empty_region_grown: the same pixels)

The background writes still cost CPU, on the other core (the DEM has one, the pressure
solve the other, in a serial run with overlap_pressure). Divide by the DEM time per
snapshot interval (summary.json: wall_time_breakdown_s.dem_s / snapshots) for the share.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from coupling.io import read_snapshot, write_snapshot, write_vtk  # noqa: E402
from coupling.io.snapshots import snapshot_paths  # noqa: E402
from coupling.measure import MeasureParams, Measurer, regions  # noqa: E402

CROPPED = (regions.dilate, regions.fill_holes)


def _whole_raster(on: bool) -> None:
    """The morphology of regions.py on the whole raster (before issue 11), or cropped (now)."""
    from scipy import ndimage
    if on:
        regions.dilate = lambda mask, structure: ndimage.binary_dilation(mask, structure=structure)
        regions.fill_holes = lambda mask: ndimage.binary_fill_holes(mask, structure=regions._FOUR)
    else:
        regions.dilate, regions.fill_holes = CROPPED


def _drop_radius_cache(m: Measurer) -> None:
    for g in (m.empty_grid, m.fraction_grid):
        g.__dict__.pop("_radius", None)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir")
    ap.add_argument("--snapshots", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--vtk", action="store_true")
    args = ap.parse_args()
    run = Path(args.run_dir)
    paths = snapshot_paths(run)
    if len(paths) < 2:
        raise SystemExit(f"bench_output: {run} has fewer than 2 snapshots")
    snaps = [read_snapshot(p) for p in paths[-args.snapshots:]]
    m = Measurer(read_snapshot(paths[0]), MeasureParams())
    out = Path(tempfile.mkdtemp())
    times: dict[str, list[float]] = {"sequential": [], "background": [], "split": []}
    writer = ThreadPoolExecutor(max_workers=1)

    def files(i, s):
        write_snapshot(out, i, **s.arrays)
        if args.vtk:
            write_vtk(out, s)

    for _ in range(args.repeats):
        for mode in times:
            pending = []
            for i, s in enumerate(snaps):
                t0 = time.perf_counter()
                if mode == "sequential":
                    _whole_raster(True)
                    _drop_radius_cache(m)
                    files(i, s)
                    m.measure(s)
                    _drop_radius_cache(m)
                    _whole_raster(False)
                elif mode == "background":
                    pending.append(writer.submit(files, i, s))
                    m.measure(s)
                else:
                    pending.append(writer.submit(files, i, s))
                    v = m.measure_empty(s)
                    pending.append(writer.submit(m.measure_fraction, s, v["A_i_m2"]))
                times[mode].append(time.perf_counter() - t0)
            for f in pending:
                f.result()
    writer.shutdown()
    best = {k: min(v) for k, v in times.items()}
    mean = {k: sum(v) / len(v) for k, v in times.items()}
    n = snaps[-1].arrays["x_m"].size
    print(f"{run}: {n} grains, {len(snaps)} snapshots x {args.repeats} repeats, vtk {args.vtk}")
    for k in times:
        print(f"  {k:<11} run-thread time per snapshot: mean {mean[k]:.3f} s, best {best[k]:.3f} s")
    print(f"  ratio background / sequential (mean): {mean['background'] / mean['sequential']:.3f}, "
          f"split / sequential: {mean['split'] / mean['sequential']:.3f}")
    sm = run / "summary.json"
    if sm.is_file():
        s = json.loads(sm.read_text())
        dem = s.get("wall_time_breakdown_s", {}).get("dem_s")
        n_snap = len(paths)
        if dem:
            per = dem / max(1, n_snap - 1)
            print(f"  DEM per snapshot interval in that run: {per:.1f} s -> share of the critical path: "
                  f"sequential {mean['sequential'] / per:.1%}, background {mean['background'] / per:.1%}, "
                  f"split {mean['split'] / per:.1%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
