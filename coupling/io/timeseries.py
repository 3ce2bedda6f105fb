"""``timeseries.csv``: one row per output step, one column per measure, units in the header.

Header cells are ``name [unit]`` (e.g. ``r_i_m [m]``, ``regime [1]``), so the file is
self-describing and a spreadsheet shows the units; :func:`read_timeseries` returns the
columns keyed by the bare names (``r_i_m``). The header is written atomically when the file
is created; each row is appended with one ``write`` system call of a complete line, so a run
killed midway leaves complete rows (a torn last line, possible only on power loss, is
skipped by the reader).
"""

from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from coupling.errors import UserError
from coupling.io.atomic import write_text_atomic


def _unit_of(name: str, units: Mapping[str, str]) -> str:
    if name in units:
        return units[name]
    for suffix, unit in (("_m2", "m^2"), ("_m_s", "m/s"), ("_pa", "Pa"), ("_s", "s"), ("_m", "m"),
                         ("_N", "N"), ("_kg_s", "kg/s")):
        if name.endswith(suffix):
            return unit
    raise UserError(f"timeseries: no unit known for column {name!r}; give it in units= or end its name with a unit")


def _format(v: Any) -> str:
    if v is None:
        return "nan"
    if isinstance(v, (bool, np.bool_)):
        return "1" if v else "0"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    f = float(v)
    return repr(f) if math.isfinite(f) else "nan"


class TimeseriesWriter:
    """Append rows to RUN_DIR/timeseries.csv (or any path).

    Parameters
    ----------
    path : file to create (overwritten) with the header.
    columns : column names, in order (e.g. ``["t_s", "r_i_m", ...]``).
    units : units of names that do not end with a unit suffix (e.g. ``{"regime": "1"}``).
    """

    def __init__(self, path: str | os.PathLike, columns: Sequence[str], units: Mapping[str, str] | None = None):
        self.path = Path(path)
        self.columns = list(columns)
        if len(set(self.columns)) != len(self.columns):
            raise UserError("timeseries: duplicate column names")
        header = [f"{c} [{_unit_of(c, units or {})}]" for c in self.columns]
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(header)
        write_text_atomic(self.path, buf.getvalue())

    def append(self, row: Mapping[str, Any]) -> None:
        """Append one row; missing columns are written as nan, unknown keys refused."""
        unknown = sorted(set(row) - set(self.columns))
        if unknown:
            raise UserError(f"timeseries: row has unknown column(s) {', '.join(unknown)}")
        line = ",".join(_format(row.get(c)) for c in self.columns) + "\n"
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
        try:
            os.write(fd, line.encode("ascii"))
        finally:
            os.close(fd)


def write_timeseries(path: str | os.PathLike, rows: Sequence[Mapping[str, Any]], columns: Sequence[str] | None = None,
                     units: Mapping[str, str] | None = None) -> None:
    """Write a whole table at once (header plus rows)."""
    cols = list(columns) if columns is not None else list(rows[0].keys()) if rows else []
    w = TimeseriesWriter(path, cols, units)
    for r in rows:
        w.append({k: r.get(k) for k in cols})


def read_timeseries(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Columns of a timeseries.csv as float arrays keyed by bare name; units in ``_units``."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no such time series")
    lines = path.read_text().splitlines()
    if not lines:
        raise UserError(f"{path}: empty file (no header)")
    header = next(csv.reader([lines[0]]))
    names = [h.split(" [")[0] for h in header]
    units = {n: (h.split(" [", 1)[1].rstrip("]") if " [" in h else "") for n, h in zip(names, header)}
    rows = []
    for line in lines[1:]:
        cells = line.split(",")
        if len(cells) != len(names):
            continue                    # torn last line
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            continue
    data = np.array(rows, dtype=np.float64).reshape(len(rows), len(names))
    out: dict[str, Any] = {n: data[:, i] for i, n in enumerate(names)}
    out["_units"] = units
    return out
