"""The coupled run gives the same numbers, to the last digit, as the reference recorded before
the driver was restructured into ``coupling.run.injection.InjectionRun`` (issue 9): every
time-series column and every summary value of two short runs of the tiny cell on one rank,
one with the pressure solved beside LIGGGHTS and snapshots that cut the intervals, one with
the filling stress and the synchronous solve.

A physics change that is meant to change the numbers regenerates the reference, and says so
in its commit: ``.venv/bin/python tests/integration/test_run_golden.py --write``.
"""

from __future__ import annotations

import json
import math
import shutil
import sys
import tempfile
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))

from coupling.io import read_timeseries  # noqa: E402
from coupling.run.case import load_case  # noqa: E402

REFERENCE = HERE / "data" / "golden_tiny.json"
TINY = HERE / "cases" / "tiny"
#: what differs from one run to the next on a shared machine (or from one machine to another:
#: whether the overlapped solve has a spare core for its thread)
WALL = {"wall_time_s", "wall_time_breakdown_s", "wall_s", "pressure_solve"}

VARIANTS = {
    "overlapped": {"injection": {"overpressure_pa": 70.0, "duration_s": 0.01},
                   "output": {"snapshot_every_s": 0.0013}},
    "filling": {"injection": {"overpressure_pa": 70.0, "duration_s": 0.008, "initial_stress": "filling",
                              "fill_s": 0.006, "fill_ramp_s": 0.002},
                "numerics": {"overlap_pressure": False, "relax_s": 0.004}},
    # the exchange as it was before issue 14's items 2 and 4 (drag cut below rho_2D 0.375, the
    # smoothing kernel unconfined): its reference is the one recorded before that change
    "filling_old_exchange": {"injection": {"overpressure_pa": 70.0, "duration_s": 0.008, "initial_stress": "filling",
                                           "fill_s": 0.006, "fill_ramp_s": 0.002},
                             "numerics": {"overlap_pressure": False, "relax_s": 0.004, "drag_rho_min_2d": 0.375,
                                          "smoothing_confined": False}},
}


def record(folder: Path, packing, name: str, work: Path) -> dict:
    from coupling.run.driver import run_injection
    case = load_case(folder, {**VARIANTS[name],
                              "injection": {**VARIANTS[name]["injection"], "packing_dir": str(folder / "packing")}})
    run_dir = work / name
    run_dir.mkdir(parents=True)
    result = run_injection(case, packing, run_dir)
    ts = read_timeseries(run_dir / "timeseries.csv")
    return {"summary": {k: v for k, v in result.summary.items() if k not in WALL},
            "timeseries": {k: [float(x) for x in v] for k, v in ts.items() if k not in WALL and k != "_units"}}


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b


def _packing(work: Path):
    from mpi4py import MPI

    from coupling.run.cli import get_packing
    folder = work / "tiny_case"
    folder.mkdir()
    shutil.copy(TINY / "case.toml", folder / "case.toml")
    return folder, get_packing(load_case(folder), MPI.COMM_WORLD)


@pytest.fixture(scope="module")
def golden_packing(tmp_path_factory):
    return _packing(tmp_path_factory.mktemp("golden"))


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_run_matches_the_recorded_reference_to_the_last_digit(tmp_path, golden_packing, name):
    folder, packing = golden_packing
    got = json.loads(json.dumps(record(folder, packing, name, tmp_path)))   # the stored round trip
    want = json.loads(REFERENCE.read_text())[name]
    assert got["summary"].keys() == want["summary"].keys()
    for k in want["summary"]:
        assert _same(got["summary"][k], want["summary"][k]), (k, got["summary"][k], want["summary"][k])
    assert got["timeseries"].keys() == want["timeseries"].keys()
    for k in want["timeseries"]:
        assert _same(got["timeseries"][k], want["timeseries"][k]), k


def test_overlapped_solve_in_turn_gives_the_threaded_numbers(tmp_path, golden_packing, monkeypatch):
    """Without a spare core (``mpirun`` with as many ranks as cores) the overlapped stepper
    solves the same P(t_k) in the run's own thread: the numbers of the threaded reference, to
    the last digit; the summary says which way it solved."""
    import coupling.run.injection as injection
    monkeypatch.setattr(injection, "spare_core", lambda comm: False)
    folder, packing = golden_packing
    got = json.loads(json.dumps(record(folder, packing, "overlapped", tmp_path)))
    want = json.loads(REFERENCE.read_text())["overlapped"]
    for part in ("summary", "timeseries"):
        assert got[part].keys() == want[part].keys()
        for k in want[part]:
            assert _same(got[part][k], want[part][k]), (part, k)
    summary = json.loads((tmp_path / "overlapped" / "summary.json").read_text())
    assert summary["pressure_solve"] == "overlapped, in turn (no spare core)"


if __name__ == "__main__" and "--write" in sys.argv:
    with tempfile.TemporaryDirectory() as tmp:
        folder, packing = _packing(Path(tmp))
        REFERENCE.write_text(json.dumps({n: record(folder, packing, n, Path(tmp)) for n in sorted(VARIANTS)},
                                        indent=1) + "\n")
    print(f"wrote {REFERENCE}")
