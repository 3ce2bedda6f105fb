"""The preparation stage on the real LIGGGHTS: rain, cut, shrink, files, reuse, bad input."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from coupling import cli
from coupling.errors import NumericalError
from coupling.prepare import kernels
from coupling.prepare.driver import prepare_packing
from coupling.prepare.params import CellParams, PackingParams, grain_sizes

#: Stated bound on the overlaps of the settled pile: 4% of the smaller diameter of the pair
#: (design: the hydrostatic overlap at the floor is overlap_ratio = 0.8% of d_mean).
OVERLAP_BOUND = 0.04

CELL = CellParams(r_in_m=3e-3, r_out_m=0.02, gap_m=1e-3)
PACKING = PackingParams(seed=3, target_fraction_2d=0.75)


@pytest.fixture(scope="module")
def prepared(tmp_path_factory):
    folder = tmp_path_factory.mktemp("prep") / "packing"
    t0 = time.perf_counter()
    res = prepare_packing(CELL, PACKING, folder, log=None)
    return res, time.perf_counter() - t0


def test_settled_pile_overlaps_small_and_at_rest(prepared):
    res, _ = prepared
    with np.load(res.folder / "pile_raw.npz") as z:
        x, y, r, w = z["x_m"], z["y_m"], z["r_m"], float(z["width_m"])
    ov, dsm = kernels.overlaps(x, y, r, period_x_m=w)
    assert ov.size > 1.5 * x.size             # a jammed pile: about 2 contacts per grain or more
    assert (ov / dsm).max() < OVERLAP_BOUND
    pile, dem = res.summary["pile"], res.summary["dem"]
    assert pile["overlap_max_over_smaller_d"] == pytest.approx((ov / dsm).max())
    assert dem["ke_mean_final_j"] < dem["ke_mean_threshold_j"]
    # bulk fraction of a frictionless polydisperse 2D pile
    assert 0.82 < pile["bulk_fraction_2d"] < 0.87
    # grains stay in the periodic box, above the floor (overlap with it below the bound)
    assert np.all((x >= 0) & (x < w)) and np.all(y - r > -OVERLAP_BOUND * 2 * r)


def test_diameters_flat_in_the_pile(prepared):
    res, _ = prepared
    sizes = grain_sizes(CELL, PACKING)
    with np.load(res.folder / "pile_raw.npz") as z:
        d = 2 * z["r_m"]
    assert d.min() >= sizes.d_min_m * (1 - 1e-12) and d.max() <= sizes.d_max_m * (1 + 1e-12)
    from scipy import stats
    span = sizes.d_max_m - sizes.d_min_m
    assert stats.kstest(d, stats.uniform(loc=sizes.d_min_m, scale=span).cdf).pvalue > 0.01


def test_cut_and_shrink(prepared):
    res, _ = prepared
    x, y, r = res.x_m, res.y_m, res.r_m
    rho = np.hypot(x, y)
    assert np.all(rho - r >= CELL.r_in_m) and np.all(rho + r <= CELL.r_out_m)
    phi = np.sum(np.pi * r ** 2) / (np.pi * (CELL.r_out_m ** 2 - CELL.r_in_m ** 2))
    assert abs(phi - PACKING.target_fraction_2d) < 1e-3
    s = res.summary
    assert s["packing_fraction_2d"] == pytest.approx(phi, abs=1e-12)
    assert s["packing_fraction_2d_before_shrink"] > phi
    assert s["n_grains"] == x.size
    for key in ("n_grains", "packing_fraction_2d", "d_min_m", "d_max_m", "r_in_m", "r_out_m",
                "seed", "filling_direction", "params_hash"):
        assert key in s
    assert s["filling_direction"] == "-y" and s["seed"] == PACKING.seed
    assert s["d_min_m"] == pytest.approx(2 * r.min()) and s["d_max_m"] == pytest.approx(2 * r.max())
    # after the shrink no two grains overlap any more
    ov, _ = kernels.overlaps(x, y, r)
    assert ov.size == 0


def test_files_agree_and_data_file_loads_in_liggghts(prepared, tmp_path):
    res, _ = prepared
    folder = res.folder
    for f in ("packing.data", "packing.npz", "packing.csv", "summary.json", "packing.png"):
        assert (folder / f).is_file()
    csv = np.loadtxt(folder / "packing.csv", delimiter=",", skiprows=1)
    assert np.array_equal(csv, np.column_stack([res.x_m, res.y_m, res.r_m]))
    with open(folder / "summary.json") as fh:
        assert json.load(fh)["params_hash"] == res.summary["params_hash"]

    from coupling.engine import Liggghts
    with Liggghts(screen=False, log_path=str(tmp_path / "log"), load_fixes=False) as lmp:
        lmp.commands(f"""
units si
dimension 2
atom_style sphere
atom_modify map array
boundary f f p
read_data {folder / 'packing.data'}
""")
        assert lmp.natoms == res.summary["n_grains"]
        ids = lmp.id.astype(int)
        order = np.argsort(ids)
        assert np.allclose(lmp.x[order, 0], res.x_m, rtol=0, atol=1e-15)
        assert np.allclose(lmp.radius[order], res.r_m, rtol=1e-14)
        # 2D mass = pi r^2 density, density = (2/3) rho_glass gap (common conventions)
        assert np.allclose(lmp.rmass[order], np.pi * res.r_m ** 2 * (2 / 3) * 2600 * 1e-3, rtol=1e-12)


def test_reuse_same_parameters_and_reproducible_seed(prepared, tmp_path):
    res, first_time = prepared
    t0 = time.perf_counter()
    again = prepare_packing(CELL, PACKING, res.folder, log=None)
    assert again.reused and time.perf_counter() - t0 < 0.2 * first_time
    assert np.array_equal(again.x_m, res.x_m)
    # same seed, fresh folder: the same packing, bit for bit (serial LIGGGHTS is deterministic)
    other = prepare_packing(CELL, PACKING, tmp_path / "p2", log=None)
    assert not other.reused
    assert np.array_equal(other.x_m, res.x_m) and np.array_equal(other.r_m, res.r_m)
    # another seed: another packing, rebuilt in place of the old one
    pk2 = PackingParams(seed=4, target_fraction_2d=0.75)
    third = prepare_packing(CELL, pk2, tmp_path / "p2", log=None)
    assert not third.reused and third.summary["seed"] == 4
    assert third.x_m.size != res.x_m.size or not np.array_equal(third.x_m, res.x_m)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p2"]   # no temporary folder left


def test_failed_prepare_leaves_nothing(tmp_path):
    pk = PackingParams(seed=1, max_settle_time_s=0.01)
    with pytest.raises(NumericalError, match="did not come to rest.*packing.failed.log"):
        prepare_packing(CellParams(r_in_m=3e-3, r_out_m=0.015), pk, tmp_path / "packing", log=None)
    # no packing folder, no temporary folder: only the log of the failed rain
    assert [p.name for p in tmp_path.iterdir()] == ["packing.failed.log"]


@pytest.mark.parametrize("cell, packing, message", [
    ("r_in_m = 0.03\nr_out_m = 0.02", "", "r_in_m=0.03 must be smaller than r_out_m=0.02"),
    ("r_in_m = 0.003\nr_out_m = 0.004", "", "too small for one grain"),
    ("r_in_m = 0.003\nr_out_m = 0.05", "target_fraction_2d = 0.88", "above what the raw packing reaches"),
    ("r_in_m = 0.003\nr_out_m = 0.05", "sed = 1", "unknown key 'sed'"),
])
def test_cli_bad_input_one_line_error_before_running(tmp_path, capsys, cell, packing, message):
    (tmp_path / "case.toml").write_text(f"[cell]\n{cell}\n[packing]\n{packing}\n")
    t0 = time.perf_counter()
    code = cli.main(["prepare", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2
    assert message in err and err.count("\n") == 1 and err.startswith("heleshaw prepare: error:")
    assert time.perf_counter() - t0 < 2.0 and not (tmp_path / "packing").exists()


def test_cli_prepare_quick_case(tmp_path, capsys):
    (tmp_path / "case.toml").write_text("[cell]\nr_in_m = 0.003\nr_out_m = 0.015\ngap_m = 0.001\n"
                                        "[packing]\nseed = 9\n[injection]\nanything = 1\n")
    assert cli.main(["prepare", str(tmp_path), "--out", str(tmp_path / "pk")]) == 0
    out = capsys.readouterr().out
    assert "packing_fraction_2d 0.7500" in out
    assert cli.main(["prepare", str(tmp_path), "--out", str(tmp_path / "pk")]) == 0
    assert "(reused)" in capsys.readouterr().out


@pytest.mark.slow
@pytest.mark.mpi
def test_two_ranks_executable(tmp_path):
    res = prepare_packing(CELL, PACKING, tmp_path / "pk", nprocs=2, log=None)
    assert res.summary["dem"]["nprocs"] == 2
    assert abs(res.summary["packing_fraction_2d"] - 0.75) < 1e-3
    assert res.summary["pile"]["overlap_max_over_smaller_d"] < OVERLAP_BOUND


def test_eq7_shrink_is_measured_from_the_stacking_itself(tmp_path):
    """close_packed_deviation = 0.032 (eq. 7 read literally): the shrink lands 3.2 % below
    the fraction the stacking reached after the cut, whatever that was."""
    pk = PackingParams(seed=3, method="geometric", close_packed_deviation=0.032)
    res = prepare_packing(CELL, pk, tmp_path / "eq7", log=None)
    s = res.summary
    assert abs(s["packing_fraction_2d"] / s["packing_fraction_2d_before_shrink"] - 0.968) < 1e-9
