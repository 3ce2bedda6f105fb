"""Run-folder I/O: snapshots, VTK + pvd, timeseries.csv, atomic JSON, figures, analyze/plot CLI."""

import json
import math
import xml.etree.ElementTree as ET

import meshio
import numpy as np
import pytest

from coupling.errors import UserError
from coupling.grid import CellGrid
from coupling.io import (TimeseriesWriter, read_snapshot, read_snapshots, read_timeseries, write_json_atomic,
                         write_snapshot, write_vtk)
from coupling.io.vtk import read_vtk_arrays
from coupling.io.atomic import atomic_path
from coupling.io.snapshots import snapshot_path


def small_snapshot(n=5, seed=0, t=0.0):
    rng = np.random.default_rng(seed)
    g = CellGrid(r_in_m=3e-3, r_out_m=20e-3, h_m=2e-3)
    ang = rng.uniform(0, 2 * np.pi, n)
    rad = rng.uniform(5e-3, 15e-3, n)
    return dict(t_s=t, x_m=rad * np.cos(ang), y_m=rad * np.sin(ang), r_m=np.full(n, 0.5e-3),
                vx_m_s=rng.normal(size=n), vy_m_s=rng.normal(size=n), id=np.arange(n),
                r_in_m=3e-3, r_out_m=20e-3, h_m=2e-3, pressure_pa=np.full(g.shape, 101325.0),
                solid_fraction_2d=rng.uniform(0, 0.8, g.shape), sliding=rng.integers(0, 2, n))


def test_snapshot_roundtrip(tmp_path):
    s0 = small_snapshot()
    write_snapshot(tmp_path, 0, **s0)
    write_snapshot(tmp_path, 7, **small_snapshot(seed=1, t=0.5))
    snaps = list(read_snapshots(tmp_path))
    assert [s.index for s in snaps] == [0, 7]
    s = snaps[0]
    for k, v in s0.items():
        assert np.array_equal(np.asarray(getattr(s, k)), np.asarray(v)), k
    assert s.grid.shape == s0["pressure_pa"].shape
    assert s.p_par_pa is None and s.get("p_par_pa", 3) == 3
    assert snaps[1].t_s == 0.5
    # no temporary files left behind
    assert sorted(p.name for p in (tmp_path / "snapshots").iterdir()) == ["snap_000000.npz", "snap_000007.npz"]
    # the members: scalars stay 0-d; a constant field is deflated, random grain arrays stored
    import zipfile
    with zipfile.ZipFile(snapshot_path(tmp_path, 0)) as z:
        kinds = {i.filename: i.compress_type for i in z.infolist()}
    assert kinds["pressure_pa.npy"] == zipfile.ZIP_DEFLATED and kinds["x_m.npy"] == zipfile.ZIP_STORED
    assert np.asarray(s.t_s).shape == () and np.asarray(s.h_m).shape == ()


def test_worth_compressing_judges_the_whole_buffer_from_its_samples():
    """Zeros are worth deflating, random doubles are not, and a field that is constant on a
    third of it and random elsewhere (a pressure grid: the cells outside the rim) is judged
    by its bulk, as deflating it whole would (60-75 %: not worth it), not by its first bytes."""
    import zlib
    from coupling.io.compress import WORTH_RATIO, worth_compressing
    rng = np.random.default_rng(3)
    assert worth_compressing(np.zeros(200_000).tobytes())
    assert not worth_compressing(rng.random(200_000).tobytes())
    field = np.r_[np.full(70_000, 101325.0), rng.random(130_000)]
    whole = len(zlib.compress(field.tobytes(), 1)) / field.nbytes
    assert whole > WORTH_RATIO and not worth_compressing(field.tobytes())
    assert not worth_compressing(b"") and worth_compressing(bytes(100))     # small ones judged whole


def test_snapshot_bad_input(tmp_path):
    s = small_snapshot()
    with pytest.raises(UserError, match="missing key"):
        write_snapshot(tmp_path, 0, **{k: v for k, v in s.items() if k != "id"})
    with pytest.raises(UserError, match="unknown key"):
        write_snapshot(tmp_path, 0, **s, pressure=1.0)
    with pytest.raises(UserError, match="grid"):
        write_snapshot(tmp_path, 0, **(s | {"pressure_pa": np.zeros((3, 3))}))
    with pytest.raises(UserError, match="expected"):
        write_snapshot(tmp_path, 0, **(s | {"r_m": np.ones(2)}))
    with pytest.raises(UserError, match="no snapshots"):
        list(read_snapshots(tmp_path / "nothing"))
    (tmp_path / "snapshots").mkdir(exist_ok=True)
    (tmp_path / "snapshots" / "snap_000001.npz").write_bytes(b"garbage")
    with pytest.raises(UserError, match="unreadable"):
        read_snapshot(tmp_path / "snapshots" / "snap_000001.npz")


def test_atomic_write_leaves_old_file_on_failure(tmp_path):
    p = tmp_path / "x.json"
    write_json_atomic(p, {"a": 1.0, "b": float("nan")})
    assert json.loads(p.read_text()) == {"a": 1.0, "b": None}
    with pytest.raises(RuntimeError):
        with atomic_path(p) as tmp:
            tmp.write_text("{half")
            raise RuntimeError("killed")
    assert json.loads(p.read_text())["a"] == 1.0
    assert [q.name for q in tmp_path.iterdir()] == ["x.json"]


def test_timeseries_units_and_torn_line(tmp_path):
    p = tmp_path / "timeseries.csv"
    w = TimeseriesWriter(p, ["t_s", "r_i_m", "A_i_m2", "regime"], units={"regime": "1"})
    w.append({"t_s": 0.0, "r_i_m": 0.003, "A_i_m2": 0.0, "regime": 1})
    w.append({"t_s": 0.01, "r_i_m": float("nan"), "regime": 2})
    assert p.read_text().splitlines()[0] == "t_s [s],r_i_m [m],A_i_m2 [m^2],regime [1]"
    with open(p, "a") as f:
        f.write("0.02,0.00")                         # a torn last line
    d = read_timeseries(p)
    assert d["_units"]["A_i_m2"] == "m^2"
    assert np.array_equal(d["regime"], [1, 2]) and math.isnan(d["r_i_m"][1]) and math.isnan(d["A_i_m2"][1])
    with pytest.raises(UserError, match="unit"):
        TimeseriesWriter(tmp_path / "b.csv", ["t_s", "weird"])
    with pytest.raises(UserError, match="unknown column"):
        w.append({"nope": 1})


def test_vtk_and_pvd(tmp_path):
    for i, t in enumerate((0.0, 0.01, 0.02)):
        write_snapshot(tmp_path, i, **small_snapshot(seed=i, t=t), p_par_pa=np.ones(5), friction_N=np.zeros(5))
    for s in read_snapshots(tmp_path):
        write_vtk(tmp_path, s)
    write_vtk(tmp_path, next(read_snapshots(tmp_path)))   # rewriting one entry keeps one entry
    # the grains through meshio, an independent reader of the format: every array to the bit
    # (friction_N's zeros deflated, the random arrays stored: both kinds of block)
    g = meshio.read(tmp_path / "vtk" / "grains_000001.vtu")
    s1 = read_snapshot(snapshot_path(tmp_path, 1))
    assert np.array_equal(g.points[:, 0], s1.x_m) and np.array_equal(g.points[:, 1], s1.y_m)
    assert np.array_equal(g.point_data["radius_m"], s1.r_m) and np.array_equal(g.point_data["id"], s1.id)
    assert np.array_equal(g.point_data["velocity_m_s"][:, :2], np.c_[s1.vx_m_s, s1.vy_m_s])
    assert np.array_equal(g.point_data["p_par_pa"], np.ones(5)) and np.array_equal(g.point_data["friction_N"], np.zeros(5))
    assert [c.type for c in g.cells] == ["vertex"] and np.array_equal(g.cells[0].data.ravel(), np.arange(5))
    # the fields as image data: the grid's geometry in the header, cell (j, i) at index j n + i
    path = tmp_path / "vtk" / "fields_000001.vti"
    root = ET.fromstring(path.read_bytes().split(b"<AppendedData")[0].decode() + "</VTKFile>")
    image = root.find("ImageData")
    grid = s1.grid
    assert root.get("type") == "ImageData" and image.get("WholeExtent") == f"0 {grid.n} 0 {grid.n} 0 0"
    ox, oy, _ = (float(v) for v in image.get("Origin").split())
    hx, hy, _ = (float(v) for v in image.get("Spacing").split())
    X, Y = grid.centres()
    jj, ii = np.mgrid[0:grid.n, 0:grid.n]
    assert np.allclose(ox + (ii + 0.5) * hx, X) and np.allclose(oy + (jj + 0.5) * hy, Y)
    f = read_vtk_arrays(path)
    assert np.array_equal(f["solid_fraction_2d"], s1.solid_fraction_2d.ravel())
    assert np.array_equal(f["pressure_pa"], s1.pressure_pa.ravel())
    assert np.array_equal(f["in_cell"], grid.active_mask().astype(np.int32).ravel())
    for name in ("grains.pvd", "fields.pvd"):
        ds = list(ET.parse(tmp_path / "vtk" / name).getroot().iter("DataSet"))
        assert [float(d.get("timestep")) for d in ds] == [0.0, 0.01, 0.02]
        assert all((tmp_path / "vtk" / d.get("file")).is_file() for d in ds)


def test_vtk_blocks_of_a_large_array_read_back_through_meshio(tmp_path):
    """Arrays over the 1 MiB zlib block (several blocks, the last one partial or full), one
    worth deflating (zeros) and one not (random): meshio reads them back to the bit."""
    from coupling.io.vtk import _write_grains
    rng = np.random.default_rng(5)
    n = 1 << 17                                   # 3 MiB of points: 3 full blocks
    pts = np.c_[rng.random(n), rng.random(n), np.zeros(n)]
    data = {"noise": rng.random(n + 1000)[:n], "zeros": np.zeros(n), "flag": (rng.random(n) < 0.01).astype(np.int32)}
    _write_grains(tmp_path / "big.vtu", pts, data)
    g = meshio.read(tmp_path / "big.vtu")
    assert np.array_equal(g.points, pts)
    assert all(np.array_equal(g.point_data[k], v) for k, v in data.items())
    size = (tmp_path / "big.vtu").stat().st_size
    assert size < 0.75 * (pts.nbytes + sum(v.nbytes for v in data.values()) + 17 * n)   # the zeros deflated


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    from coupling.io.demo import write_demo_run
    return write_demo_run(tmp_path_factory.mktemp("run") / "demo")


def test_analyze_cli_and_thresholds(demo_run, capsys):
    from coupling.cli import main
    assert main(["analyze", str(demo_run), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["regime"] == 4 and s["t_breakthrough_s"] == pytest.approx(0.12)
    d = read_timeseries(demo_run / "analysis" / "measures.csv")
    assert list(d["regime"]) == [1, 2, 2, 2, 3, 3, 4]
    a_c = d["A_c_m2"][3]
    assert main(["analyze", str(demo_run), "--set", "compaction_rel=0.08", "--out", str(demo_run / "strict")]) == 0
    assert read_timeseries(demo_run / "strict" / "measures.csv")["A_c_m2"][3] < a_c
    assert main(["analyze", str(demo_run), "--set", "compaction_rel=-1"]) == 2
    assert main(["analyze", str(demo_run / "missing")]) == 2
    assert "no such run folder" in capsys.readouterr().err


def test_plot_cli_writes_figures(demo_run):
    from coupling.cli import main
    assert main(["plot", str(demo_run)]) == 0
    names = sorted(p.name for p in (demo_run / "figures").iterdir())
    assert names == ["fig08_pressure.png", "fig09_permeability.png", "fig10_areas.png", "fig12_radii.png",
                     "fig13_radii.png", "fig17_areas.png"]
    import matplotlib.image as mpimg
    for n in names:
        img = mpimg.imread(demo_run / "figures" / n)
        assert img.shape[0] > 300 and img.std() > 0.05, n     # not blank


MEASURE_KEYS = ("t_s", "regime", "breakthrough", "r_i_m", "r_c_m", "r_d_m", "r_front_m", "A_i_m2", "A_c_m2", "k")


def _as_recorded(run_dir, params):
    """Give a demo folder what ``heleshaw run`` records: timeseries.csv with the measures of
    every snapshot (the run's writer, its columns) and config.toml with the thresholds."""
    from coupling.io.run import MEASURE_COLUMNS, _measure_snapshots
    from coupling.io.snapshots import snapshot_paths
    from coupling.io.timeseries import write_timeseries
    from coupling.measure import MEASURE_UNITS
    rows, _, _ = _measure_snapshots(snapshot_paths(run_dir), params, set())
    write_timeseries(run_dir / "timeseries.csv", rows, columns=MEASURE_COLUMNS + ["wall_s"],
                     units=MEASURE_UNITS | {"wall_s": "s"})
    (run_dir / "config.toml").write_text(
        "[measure]\n" + "".join(f"{k} = {v!r}\n" for k, v in params.to_dict().items()))
    return rows


def _figure_bytes(run_dir):
    return {p.name: p.read_bytes() for p in sorted((run_dir / "figures").iterdir())}


def test_plot_draws_from_the_recorded_measures(tmp_path, monkeypatch):
    """plot_run reads the measures the run recorded instead of measuring every snapshot again:
    the regions of the (up to) four snapshots the maps show are all it computes, and only
    those snapshots are read whole; what it draws is what measuring every snapshot gives
    (the same bytes of the figures on a real run: tests/integration/test_run.py). Other
    thresholds than the run's and it measures them all, as before; no analysis/ folder
    is written either way."""
    from coupling.io import run as run_mod
    from coupling.io.demo import write_demo_run
    from coupling.measure import MeasureParams, Measurer
    run_dir = write_demo_run(tmp_path / "demo")
    params = MeasureParams()
    measured = _as_recorded(run_dir, params)
    recorded = run_mod.recorded_measures(run_dir, params)
    assert recorded is not None and len(recorded) == len(measured) == 7
    # the run's numbers, to the last digit and type
    assert _same(recorded, [{k: row[k] for k in recorded[0]} for row in measured])

    calls = {"fields": 0, "read": 0}
    drawn = []
    fields, read = Measurer.fields, run_mod.read_snapshot
    monkeypatch.setattr(Measurer, "fields", lambda self, s: (calls.__setitem__("fields", calls["fields"] + 1),
                                                             fields(self, s))[1])
    monkeypatch.setattr(run_mod, "read_snapshot", lambda p: (calls.__setitem__("read", calls["read"] + 1),
                                                             read(p))[1])
    monkeypatch.setattr(run_mod, "write_figures", lambda *a, **k: drawn.append((a, k)) or [])
    run_mod.plot_run(run_dir, params)
    assert calls == {"fields": 4, "read": 4}                 # map_indices(7) = [0, 2, 4, 6]
    calls.update(fields=0, read=0)
    run_mod.plot_run(run_dir, MeasureParams(compaction_rel=0.03))   # not the run's thresholds
    assert calls == {"fields": 7, "read": 7}
    monkeypatch.setattr(run_mod, "recorded_measures", lambda *a, **k: None)
    run_mod.plot_run(run_dir, params)
    assert not (run_dir / "analysis").exists()

    (_, snaps, mfs, rows, summary), (_, snaps2, mfs2, rows2, summary2) = drawn[0][0], drawn[2][0]
    assert [s.index for s in snaps] == [s.index for s in snaps2] == [0, 2, 4, 6]
    assert _same([mf.values for mf in mfs], [mf.values for mf in mfs2])
    assert all(np.array_equal(a.front, b.front) and np.array_equal(a.empty, b.empty)
               and np.array_equal(a.compacted, b.compacted) for a, b in zip(mfs, mfs2))
    assert _same([{k: r[k] for k in MEASURE_KEYS} for r in rows], [{k: r[k] for k in MEASURE_KEYS} for r in rows2])
    assert _same(summary, {k: summary2[k] for k in summary})


def _same(a, b):
    """Equal to the last digit (NaN equal to NaN), containers compared element by element."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float) and a != a and b != b:
        return True
    return type(a) is type(b) and a == b


@pytest.mark.parametrize("breaks", ["no timeseries", "a row missing", "another time", "no config",
                                    "other thresholds in config", "a measure column missing"])
def test_a_record_that_is_not_the_snapshots_measures_is_not_used(tmp_path, breaks):
    from coupling.io.run import recorded_measures
    from coupling.io.timeseries import read_timeseries, write_timeseries
    from coupling.measure import MeasureParams
    run_dir = small_run(tmp_path)
    params = MeasureParams()
    _as_recorded(run_dir, params)
    assert recorded_measures(run_dir, params) is not None
    ts = run_dir / "timeseries.csv"
    lines = ts.read_text().splitlines(keepends=True)
    if breaks == "no timeseries":
        ts.unlink()
    elif breaks == "a row missing":
        ts.write_text("".join(lines[:-1]))
    elif breaks == "another time":
        d = read_timeseries(ts)
        rows = [{k: d[k][i] for k in d if k != "_units"} for i in range(len(d["t_s"]))]
        rows[1]["t_s"] += 1e-9
        write_timeseries(ts, rows, units=d["_units"])
    elif breaks == "no config":
        (run_dir / "config.toml").unlink()
    elif breaks == "other thresholds in config":
        (run_dir / "config.toml").write_text("[measure]\ncompaction_rel = 0.05\n")
    else:
        head = lines[0].split(",")
        keep = [i for i, h in enumerate(head) if not h.startswith("A_c_m2")]
        ts.write_text("".join(",".join(line.rstrip("\n").split(",")[i] for i in keep) + "\n" for line in lines))
    assert recorded_measures(run_dir, params) is None


def small_run(tmp_path, n=3):
    """A run folder of n small snapshots (grains moving outward a little)."""
    for k in range(n):
        s = small_snapshot(n=40, seed=0, t=0.01 * k)
        s["x_m"] = s["x_m"] * (1 + 0.01 * k)
        write_snapshot(tmp_path, k, **s)
    return tmp_path


# --- issue 12: output folders and snapshots read back (command lines: tests/integration/test_bad_input.py)

def test_check_creatable_leaves_nothing_behind(tmp_path):
    from coupling.io.folders import check_creatable, make_folder
    check_creatable(tmp_path / "a" / "b" / "c")
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "f").write_text("x")
    with pytest.raises(UserError, match="f is a file, not a folder"):
        check_creatable(tmp_path / "f" / "sub")
    with pytest.raises(UserError, match="exists and is not a folder"):
        check_creatable(tmp_path / "f")
    with pytest.raises(UserError, match="cannot create this folder"):
        check_creatable("/proc/heleshaw-test")
    check_creatable(tmp_path)                               # an existing folder: a probe file
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f"]
    with pytest.raises(UserError, match="exists and is not a folder"):
        make_folder(tmp_path / "f")


def _raw_write(path, **arrays):
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        np.savez_compressed(f, **{k: np.asarray(v) for k, v in arrays.items()})


@pytest.mark.parametrize("change, message", [
    (lambda a: a.update(pressure_pa=a["pressure_pa"][:-1]), "pressure_pa has shape"),
    (lambda a: a.update(vx_m_s=np.zeros(3)), "vx_m_s has shape (3,), expected (5,)"),
    (lambda a: a["y_m"].__setitem__(2, np.inf), "y_m has 1 non-finite value(s) (NaN/inf), first at grain 2"),
    (lambda a: a.update(h_m=np.array([2e-3, 2e-3])), "h_m must be a scalar"),
    (lambda a: a.update(t_s=np.nan), "t_s is not finite"),
    (lambda a: a.update(r_m=np.array(["a"] * 5)), "r_m is not numeric"),
    (lambda a: a.clear(), "empty file"),
], ids=["field shape", "grain shape", "inf position", "scalar shape", "nan time", "text radii", "empty"])
def test_a_snapshot_read_back_is_checked(tmp_path, change, message):
    path = write_snapshot(tmp_path, 0, **small_snapshot())
    read_snapshot(path)
    arrays = small_snapshot()
    change(arrays)
    if arrays:
        _raw_write(path, **arrays)
    else:
        path.write_bytes(b"")
    with pytest.raises(UserError, match=message.replace("(", r"\(").replace(")", r"\)")):
        read_snapshot(path)
