"""LIGGGHTS data files of 2D packings (atom_style sphere).

The one format every stage exchanges with LIGGGHTS: ``Atoms`` lines are
``id type diameter density x y z`` (SI: m, kg/m^3 as LIGGGHTS's 2D "density", m).
Two atom types are always declared: 1 = mobile grains, 2 = frozen grains
(see liggghts_inputs/hele_shaw_layer.in).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np


def write_data(path: str | os.PathLike, x_m, y_m, radius_m, density, *,
               box_m: tuple[float, float, float, float], types=None, ids=None, velocities=None,
               z_half_m: float = 5e-4, title: str = "heleshaw 2D packing") -> None:
    """Write a data file atomically (temporary name, then rename).

    ``box_m`` = (xlo, xhi, ylo, yhi); ``density`` scalar or per grain; ``types``
    per grain (default all 1); ``ids`` per grain (default 1..n); ``velocities`` = (vx, vy)
    [m/s] per grain writes a Velocities section (angular velocities 0: the contacts and the
    plate friction exert no torque). Numbers are written with repr: read back exactly.
    """
    x = np.asarray(x_m, float)
    y = np.asarray(y_m, float)
    r = np.asarray(radius_m, float)
    n = x.size
    if not (y.size == n and r.size == n):
        raise ValueError("write_data: x, y, radius must have the same length")
    if n and (not np.all(np.isfinite(x)) or not np.all(np.isfinite(y)) or np.any(~(r > 0))):
        raise ValueError("write_data: positions must be finite and radii positive")
    rho = np.broadcast_to(np.asarray(density, float), (n,))
    t = np.ones(n, int) if types is None else np.asarray(types, int)
    xlo, xhi, ylo, yhi = box_m
    if n and (x.min() < xlo or x.max() > xhi or y.min() < ylo or y.max() > yhi):
        raise ValueError("write_data: grains outside the box")
    lines = [title, "", f"{n} atoms", "2 atom types", "",
             f"{float(xlo)!r} {float(xhi)!r} xlo xhi", f"{float(ylo)!r} {float(yhi)!r} ylo yhi",
             f"{-float(z_half_m)!r} {float(z_half_m)!r} zlo zhi", "", "Atoms", ""]
    idx = np.arange(1, n + 1) if ids is None else np.asarray(ids, np.int64)
    body = "\n".join(f"{int(idx[i])} {int(t[i])} {float(2 * r[i])!r} {float(rho[i])!r} {float(x[i])!r} {float(y[i])!r} 0.0"
                     for i in range(n))
    if velocities is not None:
        vx, vy = (np.asarray(a, float) for a in velocities)
        body += "\n\nVelocities\n\n" + "\n".join(
            f"{int(idx[i])} {float(vx[i])!r} {float(vy[i])!r} 0.0 0.0 0.0 0.0" for i in range(n))
    p = Path(path)
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text("\n".join(lines) + "\n" + body + "\n")
    os.replace(tmp, p)


def read_data(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read back a data file written by ``write_data`` (Atoms section of atom_style sphere)."""
    text = Path(path).read_text().splitlines()
    try:
        start = next(i for i, l in enumerate(text) if l.strip() == "Atoms") + 1
    except StopIteration:
        raise ValueError(f"{path}: no Atoms section") from None
    end = next((i for i, l in enumerate(text) if i >= start and l.strip() == "Velocities"), len(text))
    rows = [l.split() for l in text[start:end] if l.strip()]
    rows = [r for r in rows if r[0].isdigit()]
    a = np.array(rows, dtype=float).reshape(-1, 7)
    order = np.argsort(a[:, 0])
    a = a[order]
    return {"id": a[:, 0].astype(int), "type": a[:, 1].astype(int), "radius_m": a[:, 2] / 2,
            "density": a[:, 3], "x_m": a[:, 4], "y_m": a[:, 5]}
