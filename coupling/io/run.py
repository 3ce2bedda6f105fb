"""Measures and figures of a whole run folder, recomputed from its saved snapshots."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from coupling.io.atomic import write_json_atomic
from coupling.io.figures import write_figures
from coupling.io.snapshots import read_snapshot, snapshot_paths
from coupling.io.timeseries import write_timeseries
from coupling.measure import MEASURE_UNITS, MeasureParams, Measurer
from coupling.measure.series import run_measures

MEASURE_COLUMNS = ["t_s"] + list(MEASURE_UNITS)


def map_indices(n: int, k: int = 4) -> list[int]:
    """Up to k snapshot positions spread over 0..n-1, first and last included."""
    return sorted(set(int(round(v)) for v in np.linspace(0, n - 1, min(k, n))))


def analyze_run(run_dir: str | os.PathLike, params: MeasureParams | None = None, *,
                out_dir: str | os.PathLike | None = None, keep_fields_at: list[int] | None = None
                ) -> tuple[list[dict[str, Any]], dict[str, Any], dict[int, Any]]:
    """Recompute the measures of every snapshot of RUN_DIR against its first snapshot.

    Writes ``OUT/measures.csv`` (one row per snapshot) and ``OUT/measures.json`` (the
    run-level summary and the parameters used), OUT defaulting to RUN_DIR/analysis; the
    driver's own timeseries.csv and summary.json are left untouched. Returns (rows,
    summary, {position: (snapshot, MeasureFields)} for the positions in keep_fields_at).
    """
    params = params or MeasureParams()
    paths = snapshot_paths(run_dir)
    first = read_snapshot(paths[0])
    m = Measurer(first, params)
    keep = set(keep_fields_at or [])
    rows, kept = [], {}
    for pos, p in enumerate(paths):
        s = first if pos == 0 else read_snapshot(p)
        mf = m.fields(s)
        rows.append(mf.values | {"index": s.index})
        if pos in keep:
            kept[pos] = (s, mf)
    summary = run_measures(rows, params, first.r_out_m)
    summary |= {"n_snapshots": len(rows), "t_end_s": rows[-1]["t_s"], "params": params.to_dict()}
    out = Path(out_dir) if out_dir is not None else Path(run_dir) / "analysis"
    write_timeseries(out / "measures.csv", rows, columns=["index"] + MEASURE_COLUMNS,
                     units={"index": "1"} | MEASURE_UNITS)
    write_json_atomic(out / "measures.json", summary)
    return rows, summary, kept


def plot_run(run_dir: str | os.PathLike, params: MeasureParams | None = None, *,
             view_radius_m: float | None = None) -> list[Path]:
    """Recompute the measures and redraw RUN_DIR/figures/*.png; returns the figure paths."""
    n = len(snapshot_paths(run_dir))
    pos = map_indices(n)
    rows, summary, kept = analyze_run(run_dir, params, keep_fields_at=pos)
    snaps = [kept[p][0] for p in pos]
    mfs = [kept[p][1] for p in pos]
    return write_figures(run_dir, snaps, mfs, rows, summary, view_radius_m=view_radius_m)
