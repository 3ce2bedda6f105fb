"""coupling.engine.datafile.write_data: the one LIGGGHTS data-file writer (run and preparation)."""

from __future__ import annotations

import numpy as np
import pytest

from coupling.engine.datafile import write_data


def _sections(path):
    lines = path.read_text().splitlines()
    header = [ln for ln in lines[1:lines.index("Atoms")] if ln.strip()]
    end = lines.index("Velocities") if "Velocities" in lines else len(lines)
    atoms = [ln.split() for ln in lines[lines.index("Atoms") + 1:end] if ln.strip()]
    vel = [ln.split() for ln in lines[end + 1:] if ln.strip()]
    return lines[0], header, atoms, vel


def test_numbers_read_back_exactly_and_the_header_declares_the_types(tmp_path):
    rng = np.random.default_rng(1)
    n = 50
    x, y = rng.uniform(-0.1, 0.1, n), rng.uniform(-0.1, 0.1, n)
    r = rng.uniform(1e-4, 1e-3, n)
    vx, vy = rng.normal(size=n), rng.normal(size=n)
    types = np.where(np.arange(n) % 5 == 0, 2, 1)
    path = tmp_path / "a.data"
    write_data(path, x, y, r, 1733.3333333333333, box_m=(-0.2, 0.2, -0.2, 0.2), types=types,
               ids=np.arange(n) + 10, velocities=(vx, vy), z_half_m=0.1 / 3, title="the title")
    title, header, atoms, vel = _sections(path)
    assert title == "the title" and not (tmp_path / "a.data.tmp").exists()
    assert header == [f"{n} atoms", "2 atom types", "-0.2 0.2 xlo xhi", "-0.2 0.2 ylo yhi",
                      f"{-0.1 / 3!r} {0.1 / 3!r} zlo zhi"]
    a = np.array(atoms, dtype=float)
    assert np.array_equal(a[:, 0], np.arange(n) + 10) and np.array_equal(a[:, 1], types)
    assert np.array_equal(a[:, 2], 2 * r) and np.array_equal(a[:, 4], x) and np.array_equal(a[:, 5], y)
    assert np.all(a[:, 3] == 1733.3333333333333) and np.all(a[:, 6] == 0.0)
    v = np.array(vel, dtype=float)
    assert np.array_equal(v[:, 1], vx) and np.array_equal(v[:, 2], vy) and np.all(v[:, 3:] == 0.0)


def test_one_type_files_of_the_preparation(tmp_path):
    d = np.array([1e-3, 2e-3, 1.5e-3])
    write_data(tmp_path / "c.data", [0.001, 0.004, 0.0099], [0.001, 0.002, 0.003], 0.5 * d, 2000.0,
               box_m=(0.0, 0.01, 0.0, 0.02), z_half_m=1e-3, atom_types=1, title="LIGGGHTS data file: rain cloud")
    _, header, atoms, vel = _sections(tmp_path / "c.data")
    assert "1 atom types" in header and not vel
    assert np.array_equal(np.array(atoms, dtype=float)[:, 2], d)      # 2 * (d / 2) is d exactly
    with pytest.raises(ValueError, match="atom types must be in 1..1"):
        write_data(tmp_path / "t.data", [0.0], [0.0], [1e-3], 1.0, box_m=(-1, 1, -1, 1), types=[2], atom_types=1)


def test_bad_grains_are_refused_before_writing(tmp_path):
    with pytest.raises(ValueError, match="outside the box"):
        write_data(tmp_path / "o.data", [2.0], [0.0], [1e-3], 1.0, box_m=(-1, 1, -1, 1))
    with pytest.raises(ValueError, match="radii positive"):
        write_data(tmp_path / "o.data", [0.0], [0.0], [0.0], 1.0, box_m=(-1, 1, -1, 1))
    assert not (tmp_path / "o.data").exists()
