"""RunObserver's rows whose solid-fraction measures come from the background thread: they
reach timeseries.csv in snapshot order, whole (the measures merged in MEASURE_UNITS order),
only once their measures are in; a failed measure is raised in the run's thread."""

from __future__ import annotations

from concurrent.futures import Future
from pathlib import Path

import pytest

from coupling.io import read_timeseries
from coupling.io.timeseries import TimeseriesWriter
from coupling.measure import MEASURE_UNITS
from coupling.run.case import load_case
from coupling.run.observe import EXTRA_UNITS, RunObserver

REPO = Path(__file__).resolve().parents[2]


def _observer(tmp_path) -> RunObserver:
    case = load_case(REPO / "cases" / "quickstart", {"output": {"progress": False}})
    obs = RunObserver(case, tmp_path, None, progress_total_s=1.0, rank=0)
    columns = ["t_s"] + list(MEASURE_UNITS) + [c for c in EXTRA_UNITS if c not in MEASURE_UNITS and c != "t_s"]
    obs.ts = TimeseriesWriter(tmp_path / "timeseries.csv", columns, {**MEASURE_UNITS, **EXTRA_UNITS})
    return obs


def _row(t: float) -> dict:
    """What observe() appends before the fraction measures: the empty part and the extras."""
    return {"t_s": t, "regime": 2, "breakthrough": False, "r_i_m": 0.01 + t, "r_min_m": 0.01, "r_max_m": 0.01 + t,
            "ratio": 1.0 + t, "A_i_m2": 1e-4, "max_displacement_m": 1e-3, "n_grains": 100, "n_removed": 0,
            "n_moving": 3}


def _fraction(a_c: float) -> dict:
    return {"A_c_m2": a_c, "k": 1e-4 / a_c, "k_density": 0.01, "r_c_m": 0.02, "r_d_m": float("nan"),
            "r_front_m": 0.03}


def _add(obs: RunObserver, t: float) -> Future:
    fut: Future = Future()
    obs.rows.append(_row(t))
    obs._rows_waiting.append((len(obs.rows) - 1, fut))
    return fut


def test_rows_reach_the_csv_in_order_and_whole(tmp_path):
    obs = _observer(tmp_path)
    f0, f1 = _add(obs, 0.0), _add(obs, 0.01)
    f1.set_result(_fraction(2e-3))            # the later one first: it must wait for row 0
    obs._complete_rows(wait=False)
    assert len(read_timeseries(tmp_path / "timeseries.csv").get("t_s", [])) == 0
    f0.set_result(_fraction(1e-3))
    obs._complete_rows(wait=False)
    ts = read_timeseries(tmp_path / "timeseries.csv")
    assert list(ts["t_s"]) == [0.0, 0.01]
    assert list(ts["A_c_m2"]) == [1e-3, 2e-3] and list(ts["n_moving"]) == [3, 3]
    # the rows the run keeps are whole too, measures first, in the csv's order
    assert list(obs.rows[0])[: 1 + len(MEASURE_UNITS)] == ["t_s", *MEASURE_UNITS]
    assert obs.rows[1]["k"] == pytest.approx(0.05)


def test_a_failed_measure_is_raised_by_flush(tmp_path):
    obs = _observer(tmp_path)
    fut = _add(obs, 0.0)
    fut.set_exception(RuntimeError("raster exploded"))
    with pytest.raises(RuntimeError, match="raster exploded"):
        obs.flush()
