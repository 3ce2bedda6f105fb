"""LIGGGHTS data files of 2D packings (atom_style sphere): the one writer of the project.

The one format every stage exchanges with LIGGGHTS: ``Atoms`` lines are
``id type diameter density x y z`` (SI: m, kg/m^3 as LIGGGHTS's 2D "density", m), numbers
written with repr (read back exactly). The run's files declare two atom types, 1 = mobile
grains, 2 = frozen grains (see liggghts_inputs/hele_shaw_layer.in); the preparation's files
(the rain cloud, packing.data) declare one (liggghts_inputs/prepare_rain.in gives its
per-type properties for one type).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np


def write_data(path: str | os.PathLike, x_m, y_m, radius_m, density, *,
               box_m: tuple[float, float, float, float], types=None, ids=None, velocities=None,
               z_half_m: float = 5e-4, title: str = "heleshaw 2D packing", atom_types: int = 2) -> None:
    """Write a data file atomically (temporary name, then rename).

    ``box_m`` = (xlo, xhi, ylo, yhi), z in [-z_half_m, z_half_m]; ``density`` scalar or per
    grain; ``types`` per grain (default all 1), each in 1..``atom_types`` (the number of atom
    types the file declares); ``ids`` per grain (default 1..n); ``velocities`` = (vx, vy)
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
    if n and (t.min() < 1 or t.max() > atom_types):
        raise ValueError(f"write_data: atom types must be in 1..{atom_types}")
    xlo, xhi, ylo, yhi = box_m
    if n and (x.min() < xlo or x.max() > xhi or y.min() < ylo or y.max() > yhi):
        raise ValueError("write_data: grains outside the box")
    lines = [title, "", f"{n} atoms", f"{int(atom_types)} atom types", "",
             f"{float(xlo)!r} {float(xhi)!r} xlo xhi", f"{float(ylo)!r} {float(yhi)!r} ylo yhi",
             f"{-float(z_half_m)!r} {float(z_half_m)!r} zlo zhi", "", "Atoms", ""]
    idx = np.arange(1, n + 1) if ids is None else np.asarray(ids, np.int64)
    # Python ints and floats first (tolist: the same values), then one f-string per line: the
    # same text as formatting numpy scalars one by one, faster (157 425 grains with their
    # velocities, a checkpoint's restart file: 1.1 s -> 0.8 s, the rest is repr itself)
    ids_l, t_l = idx.tolist(), t.tolist()
    body = "\n".join(f"{i} {ti} {d!r} {rh!r} {xx!r} {yy!r} 0.0"
                     for i, ti, d, rh, xx, yy in zip(ids_l, t_l, (2.0 * r).tolist(), rho.tolist(),
                                                     x.tolist(), y.tolist()))
    if velocities is not None:
        vx, vy = (np.asarray(a, float) for a in velocities)
        body += "\n\nVelocities\n\n" + "\n".join(
            f"{i} {a!r} {b!r} 0.0 0.0 0.0 0.0" for i, a, b in zip(ids_l, vx.tolist(), vy.tolist()))
    p = Path(path)
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text("\n".join(lines) + "\n" + body + "\n")
    os.replace(tmp, p)

