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
        meta = json.loads(str(z["meta"]))
    assert meta["t_s"] == pytest.approx(0.004)
    # the snapshot writer's CPU so far is kept, as the timers are, and counted on from there
    kept_cpu_s = meta["observer"]["writer_cpu_s"]
    assert kept_cpu_s > 0.0
    rb = InjectionRun.resume(case, b).run()
    assert_same_run(a, b, ra.summary, rb.summary, ignore=("valve_state",))
    assert rb.summary["wall_time_breakdown_s"]["writer_cpu_s"] > kept_cpu_s
    assert ra.summary["wall_time_breakdown_s"]["writer_cpu_s"] > 0.0


def _cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "coupling.cli", *args], capture_output=True, text=True,
                          errors="replace", timeout=600, **kw)


def _checkpoint_time(run_dir: Path) -> float:
    try:
        with np.load(run_dir / "checkpoint.npz") as z:
            return float(json.loads(str(z["meta"]))["t_s"])
    except (OSError, ValueError, KeyError):
        return -1.0


@pytest.fixture()
def cli_case(tmp_path, case_folder):
    d = tmp_path / "case"
    d.mkdir()
    text = (case_folder / "case.toml").read_text()
    text = text.replace("[injection]", f"[injection]\npacking_dir = \"{case_folder / 'packing'}\"\nstop_when_settled = false")
    text = text.replace("duration_s = 0.01", "duration_s = 0.04").replace("overpressure_pa = 1000.0", "overpressure_pa = 70.0")
    text = text.replace("[output]", "[output]\ncheckpoint_every_s = 0.006")
    (d / "case.toml").write_text(text)
    return d


def test_run_killed_at_half_time_resumes_to_the_uninterrupted_result(tmp_path, cli_case):
    ref = tmp_path / "ref"
    proc = _cli("run", str(cli_case), "--out", str(ref))
    assert proc.returncode == 0, proc.stderr[-2000:]
    run = tmp_path / "killed"
    p = subprocess.Popen([sys.executable, "-m", "coupling.cli", "run", str(cli_case), "--out", str(run)],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 300
        while _checkpoint_time(run) < 0.018 and time.time() < deadline and p.poll() is None:
            time.sleep(0.02)
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait()
    t_ck = _checkpoint_time(run)
    assert 0.0 < t_ck < 0.04, "the run was not killed between two checkpoints"
    assert json.loads((run / "status.json").read_text())["status"] == "incomplete"
    again = _cli("run", "--resume", str(run))
    assert again.returncode == 0, again.stderr[-2000:]
    assert f"resuming {run} from t = {t_ck:g} s" in again.stderr
    sa = json.loads((ref / "summary.json").read_text())
    sb = json.loads((run / "summary.json").read_text())
    assert_same_run(ref, run, sa, sb)
    assert json.loads((run / "status.json").read_text())["status"] == "complete"


def test_sigterm_writes_a_checkpoint_and_a_longer_resume_continues(tmp_path, cli_case):
    run = tmp_path / "term"
    p = subprocess.Popen([sys.executable, "-m", "coupling.cli", "run", str(cli_case), "--out", str(run),
                          "--set", "output.checkpoint_every_s=0"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         text=True)
    deadline = time.time() + 300
    while len(list((run / "snapshots").glob("snap_*.npz"))) < 4 and time.time() < deadline:
        time.sleep(0.02)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    status = json.loads((run / "status.json").read_text())
    assert status["status"] == "interrupted" and "--resume" in status["reason"]
    t_ck = _checkpoint_time(run)
    assert t_ck > 0
    bad = _cli("run", "--resume", str(run), "--set", "friction.gamma=0.5")
    assert bad.returncode == 2 and "cannot change friction.gamma" in bad.stderr
    again = _cli("run", "--resume", str(run), "--set", "injection.duration_s=0.05")
    assert again.returncode == 0, again.stderr[-2000:]
    s = json.loads((run / "summary.json").read_text())
    assert s["simulated_s"] == pytest.approx(0.05)
    ts = read_timeseries(run / "timeseries.csv")
    assert np.all(np.diff(ts["t_s"]) > 0)                 # no row written twice


@pytest.mark.mpi
def test_two_ranks_resume_to_the_uninterrupted_result(tmp_path, cli_case):
    """Under mpirun -np 2 the same holds to the last digit (measured: the time series and
    the final snapshot identical)."""
    env = {**os.environ, "OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
           "OMPI_MCA_rmaps_base_oversubscribe": "1"}

    def mpirun(*args):
        return subprocess.run(["mpirun", "-np", "2", sys.executable, "-m", "coupling.cli", *args], capture_output=True,
                              text=True, errors="replace", timeout=600, env=env)

    ref, run = tmp_path / "ref", tmp_path / "short"
    for out, dur in ((ref, "0.03"), (run, "0.015")):
        proc = mpirun("run", str(cli_case), "--out", str(out), "--set", f"injection.duration_s={dur}")
        assert proc.returncode == 0, proc.stderr[-2000:]
    assert 0.0 < _checkpoint_time(run) < 0.015
    again = mpirun("run", "--resume", str(run), "--set", "injection.duration_s=0.03")
    assert again.returncode == 0, again.stderr[-2000:]
    sa = json.loads((ref / "summary.json").read_text())
    sb = json.loads((run / "summary.json").read_text())
    assert_same_run(ref, run, sa, sb, ignore=("mpi_ranks",))


def test_branch_without_changes_is_the_resumed_run_and_with_changes_another(tmp_path, cli_case):
    """--branch copies the checkpoint into a new folder: with no --set it continues exactly as
    --resume would (same numbers to the last digit), the source is not touched; a changed model
    parameter gives another run from the same state; what fixes the grid is refused."""
    src = tmp_path / "src"
    proc = _cli("run", str(cli_case), "--out", str(src), "--set", "injection.duration_s=0.015")
    assert proc.returncode == 0, proc.stderr[-2000:]
    t_ck = _checkpoint_time(src)
    assert 0.0 < t_ck < 0.015
    before = {p.name: p.stat().st_mtime_ns for p in src.rglob("*") if p.is_file()}
    same = tmp_path / "same"
    b = _cli("run", "--branch", str(src), "--out", str(same), "--set", "injection.duration_s=0.03")
    assert b.returncode == 0, b.stderr[-2000:]
    assert f"branching {same} from {src} from t = {t_ck:g} s" in b.stderr
    assert {p.name: p.stat().st_mtime_ns for p in src.rglob("*") if p.is_file()} == before
    res = _cli("run", "--resume", str(src), "--set", "injection.duration_s=0.03")
    assert res.returncode == 0, res.stderr[-2000:]
    sa = json.loads((src / "summary.json").read_text())
    sb = json.loads((same / "summary.json").read_text())
    assert_same_run(src, same, sa, sb)
    other = tmp_path / "other"
    c = _cli("run", "--branch", str(src), "--out", str(other), "--set", "injection.duration_s=0.03",
             "--set", "injection.overpressure_pa=400")
    assert c.returncode == 0, c.stderr[-2000:]
    ta, tc = read_timeseries(same / "timeseries.csv"), read_timeseries(other / "timeseries.csv")
    k = int(np.searchsorted(ta["t_s"], t_ck + 1e-9))
    assert np.array_equal(ta["t_s"], tc["t_s"])
    assert np.array_equal(ta["p_mid_pa"][:k], tc["p_mid_pa"][:k])       # one history until the checkpoint
    assert tc["p_mid_pa"][-1] > ta["p_mid_pa"][-1] + 1.0               # then more pressure
    bad = _cli("run", "--branch", str(src), "--out", str(tmp_path / "bad"), "--set", "numerics.cell_size_m=0.0005")
    assert bad.returncode == 2 and "cannot change numerics.cell_size_m" in bad.stderr
    assert not (tmp_path / "bad").exists()
    short = _cli("run", "--branch", str(src), "--out", str(tmp_path / "short"), "--set", "injection.duration_s=0.001")
    assert short.returncode == 2 and "give a longer" in short.stderr
    assert not (tmp_path / "short").exists()
