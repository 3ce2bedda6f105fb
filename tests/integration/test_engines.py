"""The engine layer: LAMMPS beside LIGGGHTS (issue 13).

The coupled run on the same packing with ``[engine] name = "lammps"`` and with the default
LIGGGHTS: the same regime and grain count, radii close, the gas budget closed; the one-
engine-per-process rule; the mass convention of the LAMMPS input script. The fix's own
tests run on both engines from one file (test_plate_friction.py, the ``engine`` fixture).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from coupling.io import read_timeseries
from coupling.run.case import load_case
from coupling.run.cli import get_packing
from dem import DENSITY_2D, by_id, open_scene

HERE = Path(__file__).resolve().parent
TINY = HERE / "cases" / "tiny"


@pytest.fixture(scope="module")
def tiny_folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tiny_engines")
    shutil.copy(TINY / "case.toml", folder / "case.toml")
    get_packing(load_case(folder), MPI.COMM_WORLD)       # prepared here (LIGGGHTS rain), once
    return folder


def _run(folder: Path, out: Path, engine: str, overpressure_pa: float, duration_s: float) -> dict:
    """``heleshaw run`` in a child process (one engine per process) on the prepared packing."""
    cmd = [sys.executable, "-m", "coupling.cli", "run", str(folder), "--out", str(out),
           "--set", f'engine.name="{engine}"', "--set", f"injection.overpressure_pa={overpressure_pa}",
           "--set", f"injection.duration_s={duration_s}"]
    proc = subprocess.run(cmd, capture_output=True, text=True, errors="replace", timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads((out / "summary.json").read_text())


def test_lammps_run_gives_the_liggghts_answer_on_the_same_packing(tmp_path, tiny_folder):
    """70 Pa, 20 ms in the tiny cell: a cavity opens on both engines."""
    runs = {e: _run(tiny_folder, tmp_path / e, e, 70.0, 0.02) for e in ("liggghts", "lammps")}
    a, b = runs["liggghts"], runs["lammps"]
    assert (tmp_path / "lammps" / "log.lammps").is_file()
    assert a["regime"] == b["regime"] >= 2
    assert a["n_grains_initial"] == b["n_grains_initial"]
    assert abs(a["n_grains_removed"] - b["n_grains_removed"]) <= 2
    # same contact law, friction law and coupling: the radii agree to a grain's size here
    assert abs(a["r_i_m"] - b["r_i_m"]) < 1.0e-3, (a["r_i_m"], b["r_i_m"])
    assert abs(a["A_i_m2"] - b["A_i_m2"]) < 0.25 * a["A_i_m2"], (a["A_i_m2"], b["A_i_m2"])
    for e in runs:          # the gas budget closes on both (coupling/run/gas.GasBudget)
        ts = read_timeseries(tmp_path / e / "timeseries.csv")
        assert abs(ts["gas_excess_m3"][-1]) < 0.02 * ts["gas_in_total_m3"][-1], e


def test_below_threshold_nothing_moves_on_lammps_either(tmp_path, tiny_folder):
    s = _run(tiny_folder, tmp_path / "run", "lammps", 5.0, 0.01)
    ts = read_timeseries(tmp_path / "run" / "timeseries.csv")
    assert s["regime"] == 1 and s["n_grains_removed"] == 0
    assert np.nanmax(ts["max_displacement_m"]) < 1e-5


def test_the_two_engines_cannot_share_a_process(tmp_path):
    code = ("import sys\n"
            "from coupling.engine import EngineNotFound, Liggghts, Lammps\n"
            "Liggghts(screen=False).close()\n"
            "try:\n"
            "    Lammps(screen=False)\n"
            "except EngineNotFound as exc:\n"
            "    sys.exit(f'refused: {exc}')\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, errors="replace",
                          cwd=tmp_path, timeout=120)
    assert proc.returncode == 1 and proc.stderr.startswith("refused: "), proc.stderr[-2000:]
    assert "this process has loaded the liggghts engine; lammps cannot share a process" in proc.stderr


def test_lammps_grain_mass_is_the_column_mass(tmp_path, engine):
    """m = pi r^2 * density on both engines (LAMMPS's read_data would give 4/3 pi r^3 rho)."""
    r = np.array([0.35e-3, 0.5e-3, 0.42e-3])
    with open_scene(tmp_path, [0.0, 2e-3, 4e-3], [0.0, 0.0, 0.0], r, engine=engine) as lmp:
        m = by_id(lmp, lmp.rmass)
    np.testing.assert_allclose(m, np.pi * r ** 2 * DENSITY_2D, rtol=1e-14)


def test_the_rain_script_gives_the_same_pile_on_both_engines(tmp_path):
    """lammps_inputs/prepare_rain.in against liggghts_inputs/prepare_rain.in on one cloud of
    200 grains: both settle, and the piles agree in height, fraction and contacts. (Not bit for
    bit: LIGGGHTS's limitForce and LAMMPS's limit_damping, which keep a damped contact from
    pulling, are not the same law; with both off the two rains agree to the printed digits.)"""
    from coupling.engine import engine_class
    from coupling.engine.datafile import write_data
    from coupling.prepare import kernels
    from coupling.prepare.rain import read_dump
    from coupling.prepare.runner import result_line
    rng = np.random.default_rng(5)
    d = kernels.draw_diameters(200, 0.66e-3, 1.33e-3, rng)
    width = 0.015
    x, y = kernels.rain_cloud(d, width, clearance_m=2e-5, rng=rng)
    top = float((y + 0.5 * d).max()) + 1.33e-3
    write_data(tmp_path / "cloud.data", x, y, 0.5 * d, DENSITY_2D, box_m=(0.0, width, 0.0, top),
               z_half_m=0.7e-3, atom_types=1, title="rain cloud")
    piles = {}
    for name in ("liggghts", "lammps"):
        script = engine_class(name).input_script("prepare_rain.in")
        proc = subprocess.run([sys.executable, "-m", "coupling.cli", name, str(script), "-var", "data_in", "cloud.data",
                               "-var", "dump_out", f"pile_{name}.dump", "-var", "min_steps", "20000",
                               "-var", "max_steps", "80000", "-var", "density_kg_m2", repr(DENSITY_2D),
                               "-screen", "none", "-log", f"log.{name}"],
                              cwd=tmp_path, capture_output=True, text=True, errors="replace", timeout=600)
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert result_line(tmp_path / f"log.{name}", "RAIN_RESULT")["settled"] == "1", name
        dump = read_dump(tmp_path / f"pile_{name}.dump")
        ov, dsm = kernels.overlaps(dump["x"], dump["y"], dump["radius"], period_x_m=width)
        low = dump["y"] < 8e-3
        piles[name] = {"n": dump["x"].size, "mean_y": dump["y"].mean(), "max_ov": (ov / dsm).max(),
                       "contacts": 2 * ov.size / dump["x"].size,
                       "fraction": np.pi * np.sum(dump["radius"][low] ** 2) / (width * 8e-3)}
    a, b = piles["liggghts"], piles["lammps"]
    # measured: mean y 6.49 / 6.48 mm, fraction 0.832 / 0.834, contacts 3.57 / 3.64 per grain
    assert a["n"] == b["n"] == 200
    assert abs(a["mean_y"] - b["mean_y"]) < 0.02 * a["mean_y"], (a, b)
    assert abs(a["fraction"] - b["fraction"]) < 0.01 and 0.80 < a["fraction"] < 0.87, (a, b)
    assert abs(a["contacts"] - b["contacts"]) < 0.3 and max(a["max_ov"], b["max_ov"]) < 0.04, (a, b)
