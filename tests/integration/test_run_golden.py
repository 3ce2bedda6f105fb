"""The coupled run gives the same numbers, to the last digit, as the reference recorded before
the driver was restructured into ``coupling.run.injection.InjectionRun`` (issue 9): every
time-series column and every summary value of two short runs of the tiny cell on one rank,
one with the pressure solved beside LIGGGHTS and snapshots that cut the intervals, one with
the filling stress and the synchronous solve.

"To the last digit" holds on one machine and library stack: the last bits of a run depend on
them (numpy's vector loops for the transcendental functions differ between CPUs with and
without AVX-512, OpenBLAS picks its kernels by CPU, and the versions installed are not
pinned), and a granular flow amplifies a last-bit difference as any other. The reference
therefore holds one record per stack (``stack_key``: the CPU architecture and vector level,
numpy's and scipy's versions): where this machine's stack has a record the run must match it
to the last digit; where it has none, every column must lie within ``ROUND_OFF`` of every
record's (a fresh install on another machine: measured 2e-5 at most, on the gas excess, and
5e-9 at most on all but two columns, between the eleventh session's machine and the
twelfth's), and the test says that it compared loosely. A physics change that is meant to
change the numbers regenerates the reference (it then holds this stack's record only), and
says so in its commit: ``.venv/bin/python tests/integration/test_run_golden.py --write``;
``--add`` records this stack beside the others (a new machine, the same numbers to round-off).
"""

from __future__ import annotations

import json
import math
import platform
import shutil
import sys
import tempfile
import warnings
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))

from coupling.io import read_timeseries  # noqa: E402
from coupling.run.case import load_case  # noqa: E402

REFERENCE = HERE / "data" / "golden_tiny.json"
TINY = HERE / "cases" / "tiny"
#: without a record of this machine's stack: every value within this fraction of the largest
#: magnitude of its column (or of itself, in the summary) of every record
ROUND_OFF = 1e-4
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


def stack_key() -> str:
    """The machine and library stack whose last digits a record holds."""
    import numpy as np
    import scipy
    features = np._core._multiarray_umath.__cpu_features__
    level = "avx512" if features.get("AVX512F") else "avx2" if features.get("AVX2") else "baseline"
    return f"{platform.machine()} {level}, numpy {np.__version__}, scipy {scipy.__version__}"


def load_records() -> dict[str, dict]:
    """{stack key: {variant: record}} of the reference file."""
    data = json.loads(REFERENCE.read_text())
    return data["stacks"]


def _close(a, b, scale: float) -> bool:
    if isinstance(a, bool) or isinstance(b, bool) or not isinstance(a, (int, float)) or not isinstance(b, (int, float)):
        return a == b
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return abs(a - b) <= ROUND_OFF * scale


def _magnitude(values) -> float:
    nums = [abs(v) for v in values if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)]
    return max(nums, default=0.0)


def assert_matches(got: dict, want: dict, exact: bool) -> None:
    """``got`` equals the record ``want`` to the last digit, or (not ``exact``) within ROUND_OFF."""
    for part in ("summary", "timeseries"):
        assert got[part].keys() == want[part].keys(), part
    for k, v in want["summary"].items():
        ok = _same(got["summary"][k], v) if exact else _close(got["summary"][k], v, abs(v) if isinstance(v, float) else 0.0)
        assert ok, ("summary", k, got["summary"][k], v)
    for k, col in want["timeseries"].items():
        if exact:
            assert _same(got["timeseries"][k], col), ("timeseries", k)
        else:
            scale = _magnitude(col)
            assert len(got["timeseries"][k]) == len(col), ("timeseries", k)
            bad = [i for i, (x, y) in enumerate(zip(got["timeseries"][k], col)) if not _close(x, y, scale)]
            assert not bad, ("timeseries", k, bad[:3])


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


@pytest.fixture(scope="module")
def recorded(golden_packing, tmp_path_factory):
    """record() of a variant, run once per module (through the stored JSON round trip)."""
    folder, packing = golden_packing
    cache: dict[str, dict] = {}

    def get(name: str) -> dict:
        if name not in cache:
            cache[name] = json.loads(json.dumps(record(folder, packing, name, tmp_path_factory.mktemp(name))))
        return cache[name]
    return get


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_run_matches_the_recorded_reference_to_the_last_digit(recorded, name):
    got = recorded(name)
    records = load_records()
    key = stack_key()
    if key in records:
        assert_matches(got, records[key][name], exact=True)
        return
    for want in records.values():
        assert_matches(got, want[name], exact=False)
    warnings.warn(f"no reference recorded for this stack ({key}): compared within {ROUND_OFF:g} of "
                  f"{len(records)} other stack(s); 'python {Path(__file__).name} --add' records it")


def test_overlapped_solve_in_turn_gives_the_threaded_numbers(tmp_path, golden_packing, recorded, monkeypatch):
    """Without a spare core (``mpirun`` with as many ranks as cores) the overlapped stepper
    solves the same P(t_k) in the run's own thread: the numbers of the threaded run on this
    machine, to the last digit; the summary says which way it solved."""
    import coupling.run.injection as injection
    threaded = recorded("overlapped")
    monkeypatch.setattr(injection, "spare_core", lambda comm: False)
    folder, packing = golden_packing
    got = json.loads(json.dumps(record(folder, packing, "overlapped", tmp_path)))
    assert_matches(got, threaded, exact=True)
    summary = json.loads((tmp_path / "overlapped" / "summary.json").read_text())
    assert summary["pressure_solve"] == "overlapped, in turn (no spare core)"


if __name__ == "__main__" and ("--write" in sys.argv or "--add" in sys.argv):
    with tempfile.TemporaryDirectory() as tmp:
        folder, packing = _packing(Path(tmp))
        mine = {n: record(folder, packing, n, Path(tmp)) for n in sorted(VARIANTS)}
    stacks = load_records() if "--add" in sys.argv else {}
    stacks[stack_key()] = mine
    REFERENCE.write_text(json.dumps({"stacks": stacks}, indent=1) + "\n")
    print(f"wrote {REFERENCE}: {len(stacks)} stack(s), this one {stack_key()}")
