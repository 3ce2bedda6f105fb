"""End-to-end injection runs on the real engine, in a 1.5 cm cell of ~660 grains.

The packing is prepared once per test session (DEM rain, cut, shrink) and shared by the
runs through [injection] packing_dir.
"""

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

from coupling.io import read_snapshots, read_timeseries
from coupling.run.case import load_case
from coupling.run.cli import get_packing
from coupling.run.driver import run_injection

HERE = Path(__file__).resolve().parent
TINY = HERE / "cases" / "tiny"
P_ATM = 101325.0


@pytest.fixture(scope="module")
def tiny_packing(tmp_path_factory):
    """The tiny case's packing, prepared once into a temporary folder."""
    folder = tmp_path_factory.mktemp("tiny_case")
    shutil.copy(TINY / "case.toml", folder / "case.toml")
    case = load_case(folder)
    packing = get_packing(case, MPI.COMM_WORLD)
    return folder, packing


def run_case(tmp_path, tiny_packing, **tables):
    folder, packing = tiny_packing
    case = load_case(folder, {"injection": {"packing_dir": str(folder / "packing")}, **tables})
    run_dir = tmp_path / "run"
    run_dir.mkdir(parents=True)
    result = run_injection(case, packing, run_dir)
    return result, run_dir, case


def test_below_threshold_no_grain_moves_but_air_flows(tmp_path, tiny_packing):
    result, run_dir, case = run_case(tmp_path, tiny_packing, injection={"overpressure_pa": 5.0,
                                                                        "duration_s": 0.01})
    s = result.summary
    ts = read_timeseries(run_dir / "timeseries.csv")
    assert s["regime"] == 1
    assert s["n_grains_removed"] == 0
    assert np.nanmax(ts["max_displacement_m"]) < 1e-5          # 1 % of a grain diameter
    assert ts["gas_out_m3_s"][-1] > 0                          # the air permeates
    assert P_ATM < ts["p_mid_pa"][-1] < P_ATM + 5.0


def test_above_threshold_an_empty_region_opens_and_compacts_ahead(tmp_path, tiny_packing):
    result, run_dir, case = run_case(tmp_path, tiny_packing, injection={"overpressure_pa": 70.0,
                                                                        "duration_s": 0.02})
    s = result.summary
    assert s["regime"] >= 2
    assert s["A_i_m2"] > 0 and s["A_c_m2"] > 0
    assert s["r_i_m"] > case.cell.r_in_m
    assert s["n_grains_final"] + s["n_grains_removed"] == s["n_grains_initial"]
    ts = read_timeseries(run_dir / "timeseries.csv")
    p_in = P_ATM + case.injection.overpressure_pa
    assert np.all((ts["p_mid_pa"][1:] > P_ATM) & (ts["p_mid_pa"][1:] < p_in))
    snaps = list(read_snapshots(run_dir))
    assert len(snaps) == len(ts["t_s"])
    assert (run_dir / "config.toml").is_file()


@pytest.mark.parametrize("overlap", [False, True])
def test_gas_budget_closes_while_grains_move_and_intervals_vary(tmp_path, tiny_packing, overlap):
    """Gas conservation of the coupled run (eq. 2 in the conservative form of the solver):
    gas in the layer = initial + in at the inlet - out at the rim, to the solver's
    tolerance, while the grains compact and the intervals vary (travel limit, landing on
    snapshots every 1.3 ms: lengths that are not multiples of the interval), with and
    without the pressure solved beside LIGGGHTS."""
    kw = dict(injection={"overpressure_pa": 70.0, "duration_s": 0.01},
              numerics={"overlap_pressure": overlap}, output={"snapshot_every_s": 0.0013})
    result, run_dir, case = run_case(tmp_path, tiny_packing, **kw)
    ts = read_timeseries(run_dir / "timeseries.csv")
    moved = np.nanmax(ts["max_displacement_m"])
    assert moved > 1e-4                                         # the grains did move
    gas_in = ts["gas_in_total_m3"][-1]
    assert gas_in > 0 and ts["gas_out_total_m3"][-1] > 0
    assert np.all(np.abs(ts["gas_excess_m3"]) < 1e-4 * gas_in), ts["gas_excess_m3"]


def test_figures_are_drawn_from_the_recorded_measures(tmp_path, tiny_packing, monkeypatch):
    """The figures at the end of a run come from its timeseries.csv (and the four snapshots
    the maps show), not from measuring every snapshot again: the record is found (the
    config.toml thresholds are the run's), holds the measures of every snapshot to the last
    digit, and the figures are the same bytes as when every snapshot is measured."""
    from coupling.io import run as run_mod
    from coupling.io.snapshots import snapshot_paths
    result, run_dir, case = run_case(tmp_path, tiny_packing, injection={"overpressure_pa": 70.0, "duration_s": 0.01},
                                     output={"figures": True, "snapshot_every_s": 0.001})
    figures = {p.name: p.read_bytes() for p in sorted((run_dir / "figures").iterdir())}
    assert len(figures) == 6 and not (run_dir / "analysis").exists()
    paths = snapshot_paths(run_dir)
    recorded = run_mod.recorded_measures(run_dir, case.measure, paths)
    assert recorded is not None and len(recorded) == len(paths) == 11
    measured, _, _ = run_mod._measure_snapshots(paths, case.measure, set())
    # (n_grains, n_removed of timeseries.csv are the run's counts, not the measure's: no figure uses them)
    for a, b in zip(recorded, measured):
        assert all(a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]) for k in a if k not in ("n_grains", "n_removed"))
    monkeypatch.setattr(run_mod, "recorded_measures", lambda *a, **k: None)
    run_mod.plot_run(run_dir, case.measure)
    assert {p.name: p.read_bytes() for p in sorted((run_dir / "figures").iterdir())} == figures


def test_same_case_and_seed_give_the_same_summary_twice(tmp_path, tiny_packing):
    kw = dict(injection={"overpressure_pa": 70.0, "duration_s": 0.01})
    a, _, _ = run_case(tmp_path / "a", tiny_packing, **kw)
    b, _, _ = run_case(tmp_path / "b", tiny_packing, **kw)
    drop = {"wall_time_s", "wall_time_breakdown_s"}
    sa = {k: v for k, v in a.summary.items() if k not in drop}
    sb = {k: v for k, v in b.summary.items() if k not in drop}
    assert sa == sb


def _cli(*args, cwd=None, timeout=300, env=None):
    return subprocess.run([sys.executable, "-m", "coupling.cli", *args], capture_output=True, text=True,
                          errors="replace", cwd=cwd, timeout=timeout, env=env)


@pytest.mark.parametrize("edit, message", [
    (("[injection]", "[injection]\ncolour = 3"), "unknown key 'colour'"),
    (("overpressure_pa = 1000.0", "overpressure_pa = \"high\""), "key 'overpressure_pa' must be float"),
    (("r_out_m = 0.015", "r_out_mm = 15"), "unknown key 'r_out_mm' (did you mean r_out_m?)"),
    (("[injection]", "[injection]\npacking_dir = \"no/such/folder\""), "packing not found"),
    (("[output]", "[outputs]"), "unknown table [outputs]"),
])
def test_bad_case_stops_before_running_and_writes_nothing(tmp_path, edit, message):
    text = (TINY / "case.toml").read_text()
    assert edit[0] in text
    case_dir = tmp_path / "bad"
    case_dir.mkdir()
    (case_dir / "case.toml").write_text(text.replace(edit[0], edit[1], 1))
    out = tmp_path / "out"
    proc = _cli("run", str(case_dir), "--out", str(out))
    assert proc.returncode == 2, proc.stderr
    lines = [l for l in proc.stderr.splitlines() if l.startswith("heleshaw")]
    assert len(lines) == 1 and message in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()
    assert not (case_dir / "packing").exists()


def test_existing_run_folder_is_not_overwritten(tmp_path, tiny_packing):
    folder, _ = tiny_packing
    out = tmp_path / "out"
    out.mkdir()
    (out / "precious.txt").write_text("keep me")
    proc = _cli("run", str(folder), "--out", str(out))
    assert proc.returncode == 2 and "exists and is not empty" in proc.stderr
    assert (out / "precious.txt").read_text() == "keep me"


def test_killed_run_is_marked_incomplete_and_its_files_are_readable(tmp_path, tiny_packing):
    folder, _ = tiny_packing
    case_dir = tmp_path / "case"
    case_dir.mkdir()
    text = (folder / "case.toml").read_text().replace("duration_s = 0.01", "duration_s = 5.0")
    (case_dir / "case.toml").write_text(text.replace("[injection]", f"[injection]\npacking_dir = \"{folder / 'packing'}\""))
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "coupling.cli", "run", str(case_dir), "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 120
        while time.time() < deadline:       # wait for a few snapshots
            if len(list((out / "snapshots").glob("snap_*.npz"))) >= 3:
                break
            time.sleep(0.2)
        else:
            pytest.fail("the run wrote no snapshots in 120 s")
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    status = json.loads((out / "status.json").read_text())
    assert status["status"] == "incomplete"
    ts = read_timeseries(out / "timeseries.csv")
    assert len(ts["t_s"]) >= 2
    snaps = list(read_snapshots(out))
    assert len(snaps) >= 3
    assert (out / "config.toml").read_text().startswith("# resolved case")


@pytest.mark.mpi
@pytest.mark.parametrize("name, share", [("liggghts", 1.0), ("lammps", 1.0), ("liggghts", 0.5)])
def test_two_ranks_give_the_same_regime_and_radii(tmp_path, tiny_packing, name, share):
    """The serial LIGGGHTS run against 2 ranks of either engine (mpirun: a process of its own);
    with ``solver_rank_share`` 0.5 rank 0 takes a third of the grains (a box padded at low x)
    when the node has a core more than the ranks for the solve's thread; on a 2-core node the
    pressure is solved in turn and the box is not padded."""
    folder, packing = tiny_packing
    one, _, case = run_case(tmp_path / "one", tiny_packing, injection={"overpressure_pa": 70.0,
                                                                       "duration_s": 0.01})
    case_dir = tmp_path / "case2"
    case_dir.mkdir()
    text = (folder / "case.toml").read_text().replace("overpressure_pa = 1000.0", "overpressure_pa = 70.0")
    (case_dir / "case.toml").write_text(text.replace("[injection]", f"[injection]\npacking_dir = \"{folder / 'packing'}\""))
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_rmaps_base_oversubscribe="1")
    out = tmp_path / "two"
    proc = subprocess.run(["mpirun", "-np", "2", sys.executable, "-m", "coupling.cli", "run", str(case_dir),
                           "--out", str(out), "--set", f'engine.name="{name}"',
                           "--set", f"numerics.solver_rank_share={share}"],
                          capture_output=True, text=True, errors="replace", env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    two = json.loads((out / "summary.json").read_text())
    assert two["mpi_ranks"] == 2 and one.summary["mpi_ranks"] == 1
    assert two["regime"] == one.summary["regime"]
    # radii within one raster pixel plus 5 %: the ranks sum contact forces in another order
    for key in ("r_i_m", "r_c_m"):
        a, b = one.summary[key], two[key]
        assert abs(a - b) <= 0.05 * a + case.measure.empty_pixel_m, (key, a, b)
    assert two["n_grains_final"] + two["n_grains_removed"] == two["n_grains_initial"]
    box = [ln.split()[:2] for ln in (out / "initial.data").read_text().splitlines() if ln.endswith("xlo xhi")][0]
    xlo, xhi = float(box[0]), float(box[1])
    # the solve runs on a thread beside the ranks only with a core to spare (coupling/run/threads.py);
    # only then does rank 0 take fewer grains
    spare = (os.cpu_count() or 1) > 2
    # without one every rank takes part in the solve (coupling/pressure/distributed.py)
    assert two["pressure_solve"] == ("overlapped, on a second thread" if spare
                                     else "overlapped, in turn (no spare core), shared by the 2 ranks")
    if share < 1.0 and spare:     # the even cut of the box lies where a third of the grains are on its left
        x_cut = 0.5 * (xlo + xhi)
        assert np.mean(packing.x_m < x_cut) == pytest.approx(1 / 3, abs=0.01)
    else:
        assert xlo == -xhi
    assert "2 by 1 by 1 MPI processor grid" in (out / f"log.{name}").read_text()


def test_a_settled_run_ends_itself_and_says_why(tmp_path, tiny_packing):
    """Below the threshold nothing grows and no grain slides: the run stops one stable
    window (0.05 s by default) after the start instead of running its 0.5 s, with
    end_reason = settled; with stop_when_settled off it runs the whole duration."""
    result, run_dir, case = run_case(tmp_path, tiny_packing, injection={"overpressure_pa": 5.0, "duration_s": 0.5},
                                     output={"snapshot_every_s": 0.01, "figures": False, "vtk": False})
    s = result.summary
    assert s["end_reason"] == "settled"
    assert s["regime"] == 1
    assert abs(s["simulated_s"] - case.measure.stable_window_s) < 0.011
    result, _, _ = run_case(tmp_path / "full", tiny_packing,
                            injection={"overpressure_pa": 5.0, "duration_s": 0.07, "stop_when_settled": False},
                            output={"snapshot_every_s": 0.01, "figures": False, "vtk": False})
    assert result.summary["end_reason"] == "duration"
    assert abs(result.summary["simulated_s"] - 0.07) < 1e-9


def test_filling_stress_locks_the_weight_of_the_standing_cell_into_the_layer(tmp_path, tiny_packing):
    """initial_stress = "filling": the cell stands (in-plane gravity, rim ring and inlet plug
    of frozen grains, plates unloaded) until the plate friction holds every grain; the
    Janssen stress it leaves is at least the fully mobilised one, P_par = m g /
    (gamma lambda pi r^2) = (2/3) rho_glass d g / (gamma lambda) per grain (68 Pa here)
    and, the weight having been ramped up slowly, not many times more.
    Laid flat with the rim and the inlet open, the stress relaxes within a few screening
    lengths d / (gamma lambda) = 4 mm of the two free circles: in this 12 mm wide annulus
    that is everywhere, so only the full-scale cell keeps it (docs/validation.md); here the
    run must go on as before: below the threshold no grain moves."""
    result, run_dir, case = run_case(tmp_path, tiny_packing,
                                     injection={"overpressure_pa": 5.0, "duration_s": 0.01,
                                                "initial_stress": "filling"})
    s = result.summary
    fr = case.friction
    janssen = 2 / 3 * case.grains.rho_glass_kg_m3 * case.cell.gap_m * fr.gravity_m_s2 / (fr.gamma * fr.janssen_lambda)
    assert 0.8 * janssen < s["fill_mean_p_par_pa"] < 3 * janssen, (s["fill_mean_p_par_pa"], janssen)
    # this packing is shrunk to 0.75: under its weight it compacts and its top avalanches,
    # so the standing cell does not settle within fill_s; the summary says how fast it moved
    assert 0 < s["fill_speed_q99_m_s"] < 0.2
    # ... and leaves a void under the top of the cell: the column 2 r_out high shrinks by the
    # gaps the shrink opened, about 1 - 0.75 / 0.806 of its height (2.1 mm here; 1.7 measured)
    est = 2 * case.cell.r_out_m * (1 - 0.75 / 0.806)
    assert 0.5 * est < s["fill_top_gap_m"] < 2 * est, (s["fill_top_gap_m"], est)
    assert s["regime"] == 1 and s["n_grains_removed"] == 0
    assert list(read_snapshots(run_dir))[-1].n_grains == s["n_grains_initial"]   # ring and plug removed


def test_a_cell_blown_empty_ends_the_run_cleanly(tmp_path, tiny_packing):
    """Issue 12, item 1: once the last grain has left, LIGGGHTS cannot run 0 atoms; the run
    ends there, complete, with its summary (end_reason = emptied, every grain removed)."""
    result, run_dir, case = run_case(tmp_path, tiny_packing,
                                     injection={"overpressure_pa": 20000.0, "duration_s": 0.1,
                                                "stop_when_settled": False},
                                     output={"figures": False})
    s = result.summary
    assert s["end_reason"] == "emptied"
    assert s["n_grains_removed"] == s["n_grains_initial"] and s["regime"] == 4
    assert s["simulated_s"] < 0.1


def test_filled_state_is_kept_and_reused_with_the_same_numbers(tmp_path, tiny_packing):
    """The state at the valve (filling stress, relaxation) is made once per packing and
    settings and reused (coupling/run/valve.py): the run that reuses it gives the numbers of
    the run that made it, to the last digit, and another overpressure reuses it too."""
    fill = {"initial_stress": "filling", "fill_s": 0.004, "fill_ramp_s": 0.002, "duration_s": 0.004}
    kw = dict(numerics={"overlap_pressure": False, "relax_s": 0.003, "gamman_per_s": 1.0})  # own key
    a, da, _ = run_case(tmp_path / "a", tiny_packing, injection={**fill, "overpressure_pa": 70.0}, **kw)
    b, db, _ = run_case(tmp_path / "b", tiny_packing, injection={**fill, "overpressure_pa": 70.0}, **kw)
    c, _, _ = run_case(tmp_path / "c", tiny_packing, injection={**fill, "overpressure_pa": 30.0}, **kw)
    assert a.summary["valve_state"] == "made and kept"
    assert b.summary["valve_state"] == "reused" and c.summary["valve_state"] == "reused"
    drop = {"wall_time_s", "wall_time_breakdown_s", "valve_state"}
    assert {k: v for k, v in a.summary.items() if k not in drop} == {k: v for k, v in b.summary.items() if k not in drop}
    ta, tb = read_timeseries(da / "timeseries.csv"), read_timeseries(db / "timeseries.csv")
    for k in ta:
        if k not in ("wall_s", "_units"):
            assert np.array_equal(ta[k], tb[k], equal_nan=True), k
    assert c.summary["fill_mean_p_par_pa"] == a.summary["fill_mean_p_par_pa"]


def test_relaxing_to_rest_lets_the_open_rim_settle_before_the_valve(tmp_path, tiny_packing):
    """With the filling stress the opened rim keeps letting grains go for tens of ms. Relaxed
    for a fixed time (the fix's sliding count, the "no_sliding" criterion, never reaches 0
    there), grains still leave after the valve opened, at any pressure, and regime 1 cannot
    be seen; relax_until = "rest" lets them go before t = 0: at 5 Pa (below P1) no grain
    moves or leaves."""
    inj = {"overpressure_pa": 5.0, "duration_s": 0.02, "initial_stress": "filling", "fill_s": 0.01,
           "fill_ramp_s": 0.003}
    a, _, _ = run_case(tmp_path / "a", tiny_packing, injection=inj,
                       numerics={"relax_s": 0.02, "overlap_pressure": False})
    b, _, _ = run_case(tmp_path / "b", tiny_packing, injection=inj,
                       numerics={"relax_s": 0.1, "relax_until": "rest", "overlap_pressure": False})
    assert a.summary["n_grains_removed"] > 0 and a.summary["regime"] >= 2      # the artefact
    s = b.summary
    assert s["relax_grains_out"] > 0 and s["relax_moving_fraction"] <= 1e-3 and s["relax_time_s"] < 0.1
    assert s["n_grains_removed"] == 0 and s["regime"] == 1
    assert s["n_grains_initial"] + s["relax_grains_out"] == a.summary["n_grains_initial"] + a.summary["grains_out_before_valve"]
