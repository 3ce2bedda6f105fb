"""The preparation driver end to end with the geometric rule (no LIGGGHTS involved)."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest

from coupling.errors import UserError
from coupling.prepare import kernels
from coupling.prepare.driver import find_prepared, load_prepared, prepare_packing
from coupling.prepare.params import CellParams, PackingParams

CELL = CellParams(r_in_m=3e-3, r_out_m=0.02, gap_m=1e-3)


def test_geometric_packing_folder(tmp_path):
    pk = PackingParams(method="geometric", seed=5, target_fraction_2d=0.72)
    res = prepare_packing(CELL, pk, tmp_path / "pk", log=None)
    s = res.summary
    rho = np.hypot(res.x_m, res.y_m)
    assert np.all(rho - res.r_m >= CELL.r_in_m) and np.all(rho + res.r_m <= CELL.r_out_m)
    assert abs(s["packing_fraction_2d"] - 0.72) < 1e-3
    assert s["method"] == "geometric" and "dem" not in s
    assert s["pile"]["overlap_max_over_smaller_d"] < 1e-12        # hard discs
    assert 3.7 < s["pile"]["contacts_per_grain"] <= 4.0            # isostatic
    assert 0.78 < s["pile"]["bulk_fraction_2d"] < 0.84
    assert kernels.overlaps(res.x_m, res.y_m, res.r_m)[0].size == 0
    with open(tmp_path / "pk" / "summary.json") as fh:
        assert json.load(fh)["n_grains"] == res.x_m.size
    # the same call again is a reuse; the folder can also be opened as it is
    assert prepare_packing(CELL, pk, tmp_path / "pk", log=None).reused
    opened = load_prepared(tmp_path / "pk")
    assert np.array_equal(opened.r_m, res.r_m) and opened.summary == res.summary
    # up to date for these parameters only; what the run broadcasts to its ranks pickles whole
    found = find_prepared(CELL, pk, tmp_path / "pk")
    assert found is not None and found.reused and np.array_equal(found.x_m, res.x_m)
    assert find_prepared(CELL, PackingParams(method="geometric", seed=6, target_fraction_2d=0.72),
                         tmp_path / "pk") is None
    assert find_prepared(CELL, pk, tmp_path / "nothing") is None
    back = pickle.loads(pickle.dumps(found))
    assert back.folder == found.folder and back.summary == found.summary
    assert all(np.array_equal(getattr(back, k), getattr(found, k)) for k in ("x_m", "y_m", "r_m"))
    # packing.data: one atom type, the grains of packing.npz read back exactly (repr)
    text = (tmp_path / "pk" / "packing.data").read_text().splitlines()
    assert "1 atom types" in text and "Velocities" not in text
    rows = np.array([ln.split() for ln in text[text.index("Atoms") + 2:]], dtype=float)
    assert np.array_equal(rows[:, 1], np.ones(res.r_m.size))
    assert np.array_equal(rows[:, 2], 2 * res.r_m) and np.array_equal(rows[:, 4], res.x_m)
    assert np.array_equal(rows[:, 5], res.y_m) and np.all(rows[:, 3] == CELL.density_2d)
    (tmp_path / "pk" / "packing.data").unlink()
    with pytest.raises(UserError, match="missing: packing.data"):
        load_prepared(tmp_path / "pk")
    assert find_prepared(CELL, pk, tmp_path / "pk") is None


def test_existing_foreign_folder_is_never_replaced(tmp_path):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "precious.txt").write_text("keep me")
    with pytest.raises(UserError, match="not a packing folder"):
        prepare_packing(CELL, PackingParams(method="geometric"), tmp_path / "mine", log=None)
    assert (tmp_path / "mine" / "precious.txt").read_text() == "keep me"
