"""Measures and figures of a whole run folder: ``analyze_run`` recomputes the measures from
its saved snapshots; ``plot_run`` draws from the measures the run recorded."""

from __future__ import annotations

import math
import os
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from coupling.config import read_toml
from coupling.errors import UserError
from coupling.io.atomic import write_json_atomic
from coupling.io.figures import write_figures
from coupling.io.snapshots import read_snapshot, snapshot_paths
from coupling.io.timeseries import read_timeseries, write_timeseries
from coupling.measure import MEASURE_UNITS, MeasureParams, Measurer
from coupling.measure.series import run_measures

MEASURE_COLUMNS = ["t_s"] + list(MEASURE_UNITS)


def map_indices(n: int, k: int = 4) -> list[int]:
    """Up to k snapshot positions spread over 0..n-1, first and last included."""
    return sorted(set(int(round(v)) for v in np.linspace(0, n - 1, min(k, n))))


def _measure_snapshots(paths: list[Path], params: MeasureParams, keep: set[int]
                       ) -> tuple[list[dict[str, Any]], dict[str, Any], dict[int, Any]]:
    """Measure every snapshot against the first: (rows, run summary, {position: (snapshot,
    MeasureFields)} for the positions in ``keep``)."""
    first = read_snapshot(paths[0])
    m = Measurer(first, params)
    rows, kept = [], {}
    for pos, p in enumerate(paths):
        s = first if pos == 0 else read_snapshot(p)
        mf = m.fields(s)
        rows.append(mf.values | {"index": s.index})
        if pos in keep:
            kept[pos] = (s, mf)
    summary = run_measures(rows, params, first.r_out_m)
    summary |= {"n_snapshots": len(rows), "t_end_s": rows[-1]["t_s"], "params": params.to_dict()}
    return rows, summary, kept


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
    rows, summary, kept = _measure_snapshots(snapshot_paths(run_dir), params, set(keep_fields_at or []))
    out = Path(out_dir) if out_dir is not None else Path(run_dir) / "analysis"
    write_timeseries(out / "measures.csv", rows, columns=["index"] + MEASURE_COLUMNS,
                     units={"index": "1"} | MEASURE_UNITS)
    write_json_atomic(out / "measures.json", summary)
    return rows, summary, kept


#: Columns of timeseries.csv read back as the integers and booleans the measures gave.
_INT_COLUMNS = ("regime", "n_grains", "n_removed")
_BOOL_COLUMNS = ("breakthrough",)


def _snapshot_time(path: Path) -> float:
    """t_s of a snapshot file, reading that member only."""
    with np.load(path, allow_pickle=False) as z:
        return float(z["t_s"])


def recorded_measures(run_dir: str | os.PathLike, params: MeasureParams,
                      paths: list[Path] | None = None) -> list[dict[str, Any]] | None:
    """The measures the run recorded while it ran (RUN_DIR/timeseries.csv), one row per
    snapshot, if they are the measures of ``params`` of these snapshots; else None.

    None when there is no timeseries.csv or it lacks a measure column, when the run's
    thresholds (config.toml ``[measure]``) are not ``params``, or when its rows are not the
    snapshots (another number of them, or another time in any of them: read from each
    snapshot file alone, nothing else of it). The values are those the run computed, to the
    last digit (timeseries.csv holds repr-exact numbers).
    """
    run_dir = Path(run_dir)
    ts, cfg = run_dir / "timeseries.csv", run_dir / "config.toml"
    if not (ts.is_file() and cfg.is_file()):
        return None
    try:
        measure = read_toml(cfg).get("measure")
        if not isinstance(measure, dict) or MeasureParams.from_mapping(measure) != params:
            return None
        data = read_timeseries(ts)
    except (OSError, UserError):           # unreadable: measure, and let that say what is wrong
        return None
    if any(c not in data for c in MEASURE_COLUMNS):
        return None
    paths = snapshot_paths(run_dir) if paths is None else paths
    n = len(data["t_s"])
    if n != len(paths):
        return None
    try:
        times = [_snapshot_time(p) for p in paths]
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, zlib.error):
        return None                          # the full read says what is wrong with it
    if times != [float(t) for t in data["t_s"]]:
        return None
    rows = []
    for k in range(n):
        row: dict[str, Any] = {"t_s": float(data["t_s"][k])}
        for c in MEASURE_UNITS:
            v = float(data[c][k])
            if math.isfinite(v) and c in _INT_COLUMNS + _BOOL_COLUMNS:
                row[c] = int(v) if c in _INT_COLUMNS else bool(v)
            else:
                row[c] = v
        rows.append(row)
    return rows


def plot_run(run_dir: str | os.PathLike, params: MeasureParams | None = None, *,
             view_radius_m: float | None = None) -> list[Path]:
    """Redraw RUN_DIR/figures/*.png; returns the figure paths.

    The time series (Fig. 13, 17), the run's times on them (growth stop, breakthrough,
    front at the rim) and the panel size come from the measures the run recorded
    (``recorded_measures``). The maps need the fields of the snapshots they show and their
    regions (the empty and compacted regions and the compacted front are drawn, and not
    recorded): only those snapshots (up to four, the first among them, the reference of
    the regions) are read, and only their regions computed. Without a record of these
    measures (a folder not written by ``heleshaw run``, thresholds other than the run's)
    every snapshot is measured, as ``heleshaw analyze`` does, without writing its files.
    The figures are the same either way.
    """
    params = params or MeasureParams()
    paths = snapshot_paths(run_dir)
    pos = map_indices(len(paths))
    rows = recorded_measures(run_dir, params, paths)
    if rows is None:
        rows, summary, kept = _measure_snapshots(paths, params, set(pos))
        snaps = [kept[p][0] for p in pos]
        mfs = [kept[p][1] for p in pos]
    else:
        first = read_snapshot(paths[0])
        m = Measurer(first, params)
        snaps = [first if p == 0 else read_snapshot(paths[p]) for p in pos]
        mfs = [m.fields(s) for s in snaps]
        summary = run_measures(rows, params, first.r_out_m)
    return write_figures(run_dir, snaps, mfs, rows, summary, view_radius_m=view_radius_m)
