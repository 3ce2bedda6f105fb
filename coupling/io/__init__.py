"""Output a researcher looks at: run-folder snapshots, VTK for ParaView, PNG figures,
timeseries.csv and atomic JSON. Files only; the measures themselves are coupling.measure.

Public API
----------
- ``write_snapshot(run_dir, index, **arrays)``, ``read_snapshot(path)``,
  ``read_snapshots(run_dir)``, ``Snapshot`` (format: ``coupling.io.snapshots``).
- ``write_vtk(run_dir, snapshot)`` -> grains/fields .vtu and the .pvd series.
- ``TimeseriesWriter(path, columns, units)``, ``read_timeseries(path)``.
- ``write_json_atomic(path, obj)``.
- ``coupling.io.folders.check_creatable(path, flag)``: an ``--out`` refused before any work
  if it cannot be made (a file, /proc, read-only), in one line.
- ``write_figures(run_dir, snaps, mfields, rows, summary)``; ``analyze_run`` (recompute the
  measures of a run folder), ``plot_run`` (its figures, from the measures the run recorded).
"""

from coupling.io.atomic import write_json_atomic, write_text_atomic
from coupling.io.snapshots import Snapshot, read_snapshot, read_snapshots, snapshot_paths, write_snapshot
from coupling.io.timeseries import TimeseriesWriter, read_timeseries, write_timeseries
from coupling.io.vtk import permeability_factor, write_vtk


def __getattr__(name):
    # Figures pull in matplotlib: import them only when asked.
    if name in ("write_figures",):
        from coupling.io import figures
        return getattr(figures, name)
    if name in ("analyze_run", "plot_run"):
        from coupling.io import run
        return getattr(run, name)
    raise AttributeError(name)


__all__ = ["Snapshot", "write_snapshot", "read_snapshot", "read_snapshots", "snapshot_paths", "write_vtk",
           "TimeseriesWriter", "read_timeseries", "write_timeseries", "write_json_atomic", "write_text_atomic",
           "permeability_factor", "write_figures", "analyze_run", "plot_run"]
