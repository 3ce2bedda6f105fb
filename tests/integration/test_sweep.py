"""``heleshaw sweep`` end to end on the tiny cell (seconds per run): regimes against pressure,
resuming a killed sweep, ``--collect`` elsewhere, the emitted Slurm task run locally, bad input."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
TINY = HERE / "cases" / "tiny"
ARGS = ["--overpressure-pa", "5,70,400", "--set", "injection.duration_s=0.01"]


def sweep(*args, timeout=600, **kw):
    return subprocess.run([sys.executable, "-m", "coupling.cli", "sweep", *args], capture_output=True, text=True,
                          errors="replace", timeout=timeout, **kw)


def csv_without_wall(path: Path) -> list[list[str]]:
    lines = [l.split(",") for l in path.read_text().splitlines()]
    i = lines[0].index("wall_s")
    return [l[:i] + l[i + 1:] for l in lines]


@pytest.fixture(scope="module")
def full_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "s"
    proc = sweep(str(TINY), *ARGS, "--jobs", "2", "--out", str(out))
    assert proc.returncode == 0, proc.stderr[-2000:]
    return out


def test_three_pressures_give_regimes_that_do_not_decrease(full_sweep):
    rows = [l.split(",") for l in (full_sweep / "sweep.csv").read_text().splitlines()]
    head = rows[0]
    regimes = [int(r[head.index("regime")]) for r in rows[1:]]
    pressures = [float(r[head.index("overpressure_pa")]) for r in rows[1:]]
    assert pressures == [5.0, 70.0, 400.0]
    assert regimes[0] == 1 and regimes[-1] >= 2
    assert all(b >= a for a, b in zip(regimes, regimes[1:]))
    th = json.loads((full_sweep / "thresholds.json").read_text())
    assert 5.0 < th["thresholds"]["P1"]["mean_pa"] < 70.0
    for png in ("regime_diagram.png", "r_i_t.png", "A_i_t.png"):
        assert (full_sweep / png).stat().st_size > 1000


def test_collect_elsewhere_gives_the_same_csv(full_sweep, tmp_path):
    elsewhere = tmp_path / "cluster"
    shutil.copytree(full_sweep / "runs", elsewhere / "runs")
    proc = sweep("--collect", str(elsewhere))
    assert proc.returncode == 0, proc.stderr
    assert (elsewhere / "sweep.csv").read_text() == (full_sweep / "sweep.csv").read_text()


def test_killed_sweep_restarted_redoes_only_the_unfinished_runs(full_sweep, tmp_path):
    out = tmp_path / "s"
    cmd = [sys.executable, "-m", "coupling.cli", "sweep", str(TINY), *ARGS, "--jobs", "1", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    first = out / "runs" / "p5_s1"
    try:
        deadline = time.time() + 300
        while time.time() < deadline:          # the first run completed, the second one started
            if (first / "summary.json").is_file() and (out / "runs" / "p70_s1").is_dir():
                break
            time.sleep(0.1)
        else:
            pytest.fail("the sweep did not get to its second run")
    finally:
        os.killpg(proc.pid, signal.SIGKILL)      # the sweep and the run it started
        proc.wait()
    assert not (out / "sweep.csv").exists()
    kept = (first / "summary.json").stat().st_mtime_ns
    again = sweep(str(TINY), *ARGS, "--jobs", "1", "--out", str(out))
    assert again.returncode == 0, again.stderr[-2000:]
    assert "1 already complete" in again.stderr
    assert (first / "summary.json").stat().st_mtime_ns == kept           # not redone
    assert csv_without_wall(out / "sweep.csv") == csv_without_wall(full_sweep / "sweep.csv")


def test_emitted_slurm_task_is_the_local_command(full_sweep, tmp_path):
    out = tmp_path / "emit"
    proc = sweep(str(TINY), *ARGS, "--out", str(out), "--emit", "slurm")
    assert proc.returncode == 0, proc.stderr
    tasks = (out / "tasks.txt").read_text().splitlines()
    assert len(tasks) == 3 and "--array=1-3" in (out / "sweep.slurm").read_text()
    assert not (out / "runs").exists()                       # nothing run
    env = {**os.environ, "SLURM_ARRAY_TASK_ID": "2"}
    for line in (out / "prepare.txt").read_text().splitlines():
        assert subprocess.run(["bash", "-c", line], capture_output=True).returncode == 0
    # the array task's body, as sweep.slurm runs it
    body = (out / "sweep.slurm").read_text()
    assert subprocess.run(["bash", "-c", body], env=env, capture_output=True).returncode == 0
    a = json.loads((out / "runs" / "p70_s1" / "summary.json").read_text())
    b = json.loads((full_sweep / "runs" / "p70_s1" / "summary.json").read_text())
    drop = {"wall_time_s", "wall_time_breakdown_s"}
    assert {k: v for k, v in a.items() if k not in drop} == {k: v for k, v in b.items() if k not in drop}
    col = sweep("--collect", str(out))
    assert col.returncode == 0 and "1 runs" in col.stderr


def test_find_thresholds_bisects_to_the_resolution(tmp_path):
    out = tmp_path / "bis"
    proc = sweep(str(TINY), "--overpressure-pa", "5,400", "--set", "injection.duration_s=0.006",
                 "--find-thresholds", "--resolution-pa", "100", "--jobs", "2", "--out", str(out))
    assert proc.returncode == 0, proc.stderr[-2000:]
    e = json.loads((out / "thresholds.json").read_text())["thresholds"]["P1"]["seeds"]["1"]
    assert e["hi_pa"] - e["lo_pa"] <= 100.0
    n = len((out / "sweep.csv").read_text().splitlines()) - 1
    assert n == 2 + 2                      # 395 Pa -> <= 100 Pa: two mid-points


@pytest.mark.parametrize("args, message", [
    (["--overpressure-pa", "400:100:50"], "decreasing range"),
    (["--overpressure-pa", ""], "empty"),
    (["--overpressure-pa", "5,70", "--jobs", "0"], "--jobs 0"),
    (["--overpressure-pa", "5,70", "--find-thresholds", "--resolution-pa", "0"], "must be > 0"),
    (["--overpressure-pa", "5,70", "--seeds", "1,1"], "distinct"),
    (["--overpressure-pa", "5,70", "--set", "injection.overpressure_pa=3"], "the sweep sets these"),
])
def test_bad_arguments_give_one_line_and_run_nothing(tmp_path, args, message):
    out = tmp_path / "bad"
    proc = sweep(str(TINY), *args, "--out", str(out))
    assert proc.returncode == 2, proc.stderr
    lines = [l for l in proc.stderr.splitlines() if l.strip()]
    assert len(lines) == 1 and message in lines[0], proc.stderr
    assert not out.exists()


def test_a_sweep_folder_refuses_other_arguments(full_sweep):
    proc = sweep(str(TINY), "--overpressure-pa", "5,70", "--set", "injection.duration_s=0.01",
                 "--out", str(full_sweep))
    assert proc.returncode == 2 and "other arguments (pressures_pa differ)" in proc.stderr
    assert len(list((full_sweep / "runs").glob("*/summary.json"))) == 3


def test_sigterm_stops_the_runs_with_a_checkpoint_and_the_restart_resumes_them(full_sweep, tmp_path):
    out = tmp_path / "s"
    cmd = [sys.executable, "-m", "coupling.cli", "sweep", str(TINY), *ARGS, "--jobs", "1", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    second = out / "runs" / "p70_s1"
    deadline = time.time() + 300
    while time.time() < deadline and len(list((second / "snapshots").glob("snap_*.npz"))) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=120)
    assert proc.returncode != 0
    status = json.loads((second / "status.json").read_text())
    assert status["status"] == "interrupted" and (second / "checkpoint.npz").is_file()
    assert not (out / "runs" / "p400_s1").exists()          # nothing started after the stop
    again = sweep(str(TINY), *ARGS, "--jobs", "1", "--out", str(out))
    assert again.returncode == 0, again.stderr[-2000:]
    assert "resuming" in (out / "runs" / "p70_s1.log").read_text()
    # The interrupted run continued from a checkpoint at an instant where the uninterrupted
    # one did not restart LIGGGHTS (a periodic checkpoint gives the same digits, test_resume):
    # the same regimes and integers, the measures within round-off grown over a few ms.
    got, want = csv_without_wall(out / "sweep.csv"), csv_without_wall(full_sweep / "sweep.csv")
    head = want[0]
    assert got[0] == head and len(got) == len(want)
    for a, b in zip(got[1:], want[1:]):
        for name, x, y in zip(head, a, b):
            if name in ("regime", "seed", "n_grains_removed", "end_reason", "status", "run", "overpressure_pa"):
                assert x == y, name
            elif x and y:
                assert float(x) == pytest.approx(float(y), rel=1e-2), name
