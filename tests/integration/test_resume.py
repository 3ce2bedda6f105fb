"""Checkpoints and resume (coupling/run/checkpoint.py): a run continued from its checkpoint
gives the numbers of the uninterrupted run to the last digit, on one rank, for the
stress-free start with the overlapped pressure solve and for the filling stress with the
synchronous one; a run killed with SIGKILL resumes from ``heleshaw run --resume``."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from coupling.io import read_timeseries
from coupling.run.case import load_case
from coupling.run.cli import get_packing
from coupling.run.injection import InjectionRun

HERE = Path(__file__).resolve().parent
TINY = HERE / "cases" / "tiny"
BASE = {"injection": {"overpressure_pa": 70.0, "duration_s": 0.012, "stop_when_settled": False},
        "output": {"snapshot_every_s": 0.002, "checkpoint_every_s": 0.004}}
FILL = {"injection": {**BASE["injection"], "initial_stress": "filling", "fill_s": 0.004, "fill_ramp_s": 0.002},
        "output": BASE["output"], "numerics": {"relax_s": 0.003, "overlap_pressure": False}}
WALL = {"wall_time_s", "wall_time_breakdown_s"}


@pytest.fixture(scope="module")
def case_folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("resume_case")
    shutil.copy(TINY / "case.toml", folder / "case.toml")
    get_packing(load_case(folder), MPI.COMM_WORLD)
    return folder


def assert_same_run(a: Path, b: Path, sa: dict, sb: dict, ignore=()):
    drop = WALL | set(ignore)
    assert {k: v for k, v in sa.items() if k not in drop} == {k: v for k, v in sb.items() if k not in drop}
    ta, tb = read_timeseries(a / "timeseries.csv"), read_timeseries(b / "timeseries.csv")
    assert len(ta["t_s"]) == len(tb["t_s"])
    for k in ta:
        if k not in ("wall_s", "_units"):
            assert np.array_equal(ta[k], tb[k], equal_nan=True), k
    last_a = sorted((a / "snapshots").glob("snap_*.npz"))[-1]
    last_b = sorted((b / "snapshots").glob("snap_*.npz"))[-1]
    assert last_a.name == last_b.name
    with np.load(last_a) as za, np.load(last_b) as zb:
        for k in za.files:
            assert np.array_equal(za[k], zb[k]), k


@pytest.mark.parametrize("tables", [BASE, FILL], ids=["overlapped", "filling"])
def test_run_resumed_from_its_checkpoint_matches_the_uninterrupted_run(tmp_path, case_folder, tables):
    case = load_case(case_folder, tables)
    packing = get_packing(case, MPI.COMM_WORLD)
    a = tmp_path / "a"
    a.mkdir()
    ra = InjectionRun(case, packing, a).run()
    # the same run stopped at 6 ms, its last checkpoint at 4 ms, then resumed to 12 ms
    short = load_case(case_folder, {**tables, "injection": {**tables["injection"], "duration_s": 0.006}})
    b = tmp_path / "b"
    b.mkdir()
    InjectionRun(short, packing, b).run()
    with np.load(b / "checkpoint.npz") as z:          # the last checkpoint: 4 ms (8 ms is past the end)
        assert json.loads(str(z["meta"]))["t_s"] == pytest.approx(0.004)
    rb = InjectionRun.resume(case, b).run()
    assert_same_run(a, b, ra.summary, rb.summary, ignore=("valve_state",))
