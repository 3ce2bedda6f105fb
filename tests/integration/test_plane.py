"""The layer script has no fix enforce2d (liggghts_inputs/hele_shaw_layer.in: every force in
the plane, so it zeroed what was already zero); InjectionRun.check_finite checks at every
interval that the grains stay in the plane, and says which grain left it."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from coupling.errors import NumericalError
from coupling.run.case import load_case
from coupling.run.cli import get_packing
from coupling.run.injection import InjectionRun

TINY = Path(__file__).resolve().parent / "cases" / "tiny"


def test_a_grain_out_of_the_plane_stops_the_run_with_its_z(tmp_path):
    shutil.copy(TINY / "case.toml", tmp_path / "case.toml")
    case = load_case(tmp_path, {"injection": {"overpressure_pa": 70.0, "duration_s": 0.002}})
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    run = InjectionRun(case, get_packing(case, MPI.COMM_WORLD), run_dir)
    try:
        run.start()
        run.lmp.command("run 200")                   # contacts, drag-free: still in the plane
        x, v = run.lmp.x, run.lmp.v
        assert x.shape[0] > 100 and np.all(x[:, 2] == 0.0) and np.all(v[:, 2] == 0.0)
        run.check_finite(0.0)                        # passes
        v[7, 2] = 1e-3                               # one grain given a velocity normal to the plates
        with pytest.raises(NumericalError, match=r"left the plane of the cell at t = 0\.001000 s: z = 0\.0 m, "
                                                 r"v_z = 0\.001 m/s"):
            run.check_finite(0.001)
    finally:
        run.lmp.close()
