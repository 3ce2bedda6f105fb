"""Times read off a series of measures: growth stop, breakthrough, compacted front at the rim.

Pure functions of 1D arrays (time in s, radii in m, areas in m^2).
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from coupling.errors import UserError
from coupling.measure.params import MeasureParams

SERIES_UNITS = {"t_stable_s": "s", "t_breakthrough_s": "s", "t_front_at_rim_s": "s", "regime": "1"}


def _time(t_s: ArrayLike) -> NDArray[np.float64]:
    t = np.asarray(t_s, dtype=np.float64).ravel()
    if t.size == 0:
        raise UserError("time series is empty")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise UserError("time series: t_s must be finite and strictly increasing")
    return t


def growth_stop_time(t_s: ArrayLike, r_i_m: ArrayLike, A_i_m2: ArrayLike, params: MeasureParams) -> float:
    """Earliest time after which the empty structure no longer grows, NaN if not reached.

    At t_k the structure has stopped if, for every later sample, r_i exceeds r_i(t_k) by at
    most ``growth_tolerance_m`` and A_i exceeds A_i(t_k) by at most ``growth_tolerance_rel``
    times the final A_i; and the series goes on at least ``stable_window_s`` after t_k
    (so that a run stopped mid-growth is not called stable).
    """
    t = _time(t_s)
    r = np.asarray(r_i_m, dtype=np.float64).ravel()
    a = np.asarray(A_i_m2, dtype=np.float64).ravel()
    if not (r.size == a.size == t.size):
        raise UserError("growth_stop_time: t_s, r_i_m, A_i_m2 have different lengths")
    r_ahead = np.maximum.accumulate(np.nan_to_num(r, nan=-np.inf)[::-1])[::-1]
    a_ahead = np.maximum.accumulate(np.nan_to_num(a, nan=-np.inf)[::-1])[::-1]
    a_tol = params.growth_tolerance_rel * max(float(np.nanmax(a)) if np.isfinite(a).any() else 0.0, 0.0)
    ok = (r_ahead - r <= params.growth_tolerance_m) & (a_ahead - a <= a_tol) & (t[-1] - t >= params.stable_window_s)
    # "for every later sample" -> ok must hold at t_k; the accumulate already looks ahead.
    idx = np.flatnonzero(ok)
    return float(t[idx[0]]) if idx.size else float("nan")


def first_time(t_s: ArrayLike, flag: ArrayLike) -> float:
    """First time at which ``flag`` is true, NaN if never."""
    t = _time(t_s)
    f = np.asarray(flag, dtype=bool).ravel()
    idx = np.flatnonzero(f)
    return float(t[idx[0]]) if idx.size else float("nan")


def summarize_series(rows: Sequence[Mapping[str, Any]], params: MeasureParams, r_out_m: float) -> dict[str, Any]:
    """Run-level results from per-snapshot measures (dicts with t_s, r_i_m, A_i_m2, regime,
    breakthrough, r_front_m): t_stable_s, t_breakthrough_s, t_front_at_rim_s [s] (NaN if
    not reached) and the run's regime (4 if it ever broke through, else the last one)."""
    if not rows:
        raise UserError("summarize_series: no measures given")
    col = {k: np.array([row.get(k, np.nan) for row in rows], dtype=np.float64)
           for k in ("t_s", "r_i_m", "A_i_m2", "regime", "breakthrough", "r_front_m")}
    t = col["t_s"]
    brk = np.nan_to_num(col["breakthrough"], nan=0.0) > 0
    return {
        "regime": 4 if brk.any() else int(col["regime"][-1]),
        "t_stable_s": growth_stop_time(t, col["r_i_m"], col["A_i_m2"], params),
        "t_breakthrough_s": first_time(t, brk),
        "t_front_at_rim_s": first_time(t, np.nan_to_num(col["r_front_m"], nan=0.0) >= r_out_m - params.rim_tolerance_m),
    }


#: The last snapshot's measures a run-level summary carries (summary.json, measures.json).
LAST_SNAPSHOT_KEYS = ("r_i_m", "r_c_m", "r_d_m", "r_min_m", "r_max_m", "ratio", "A_i_m2", "A_c_m2", "k",
                      "k_density", "r_front_m")


def run_measures(rows: Sequence[Mapping[str, Any]], params: MeasureParams, r_out_m: float) -> dict[str, Any]:
    """The measures of a whole run, as the run's summary.json and ``heleshaw analyze``'s
    measures.json both give them: ``summarize_series`` (regime, t_stable_s, t_breakthrough_s,
    t_front_at_rim_s) and the last snapshot's LAST_SNAPSHOT_KEYS."""
    out = summarize_series(rows, params, r_out_m)
    last = rows[-1]
    out.update({k: last.get(k) for k in LAST_SNAPSHOT_KEYS})
    return out
