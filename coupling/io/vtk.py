"""VTK output for ParaView: grains and fields per snapshot, plus ``.pvd`` time series.

- ``RUN_DIR/vtk/grains_NNNNNN.vtu``: one vertex per grain (z = 0) with point data
  ``radius_m``, ``velocity_m_s`` (3 components), ``id`` and, if saved, ``p_par_pa``,
  ``friction_N``, ``sliding``, ``drag_N``. In ParaView show it with the "Point Gaussian"
  representation, scale array ``radius_m``.
- ``RUN_DIR/vtk/fields_NNNNNN.vtu``: the pressure grid as quads with cell data
  ``pressure_pa``, ``overpressure_pa``, ``solid_fraction_2d``, ``permeability_factor``
  ((1-rho)^3/rho^2 with rho = (2/3) rho_2D clipped at 0.25, proportional to the
  permeability, eq. 3) and ``permeability_m2`` if saved or computable (bead radius saved).
- ``RUN_DIR/vtk/grains.pvd``, ``fields.pvd``: the collections ParaView opens as series.

All files are written through meshio (vtu, zlib-compressed binary) to a temporary name and
renamed; the .pvd is rewritten atomically with the new entry.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import meshio
import numpy as np

from coupling.io.atomic import atomic_path, write_text_atomic
from coupling.io.snapshots import Snapshot

RHO_MIN_3D = 0.25     # Carman-Kozeny cutoff of the 3D solid fraction (paper IV.A)


def permeability_factor(solid_fraction_2d: np.ndarray) -> np.ndarray:
    """(1 - rho)^3 / rho^2 with rho = (2/3) rho_2D clipped below at 0.25 (eq. 3 without a^2/45).

    Proportional to the Carman-Kozeny permeability: kappa = a^2/45 * this. Dimensionless.
    At rho_2D = 0.5 it is 2.67 (the top of the paper's Fig. 9 colour scale).
    """
    rho = np.maximum((2.0 / 3.0) * np.asarray(solid_fraction_2d, dtype=np.float64), RHO_MIN_3D)
    return (1.0 - rho) ** 3 / rho ** 2


def _update_pvd(pvd: Path, file_name: str, t_s: float) -> None:
    entries: dict[str, float] = {}
    if pvd.is_file():
        try:
            for ds in ET.parse(pvd).getroot().iter("DataSet"):
                entries[ds.get("file")] = float(ds.get("timestep"))
        except ET.ParseError:
            entries = {}            # cannot happen with atomic writes; rebuild from scratch
    entries[file_name] = float(t_s)
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">', '  <Collection>']
    for f, t in sorted(entries.items(), key=lambda kv: (kv[1], kv[0])):
        lines.append(f'    <DataSet timestep="{t!r}" group="" part="0" file="{f}"/>')
    lines += ['  </Collection>', '</VTKFile>', '']
    write_text_atomic(pvd, "\n".join(lines))


def _write_mesh(path: Path, mesh: meshio.Mesh) -> None:
    with atomic_path(path) as tmp:
        meshio.write(tmp, mesh, file_format="vtu")


def write_vtk(run_dir: str | os.PathLike, snapshot: Snapshot) -> tuple[Path, Path]:
    """Write the grains and fields of ``snapshot`` under RUN_DIR/vtk and update the .pvd files."""
    vdir = Path(run_dir) / "vtk"
    idx = snapshot.index
    t = float(snapshot.t_s)
    n = snapshot.n_grains
    pts = np.c_[snapshot.x_m, snapshot.y_m, np.zeros(n)]
    pdata = {"radius_m": snapshot.r_m, "velocity_m_s": np.c_[snapshot.vx_m_s, snapshot.vy_m_s, np.zeros(n)],
             "id": snapshot.id.astype(np.int64)}
    for k in ("p_par_pa", "friction_N"):
        if snapshot.get(k) is not None:
            pdata[k] = np.asarray(snapshot.get(k), dtype=np.float64)
    if snapshot.get("sliding") is not None:
        pdata["sliding"] = np.asarray(snapshot.sliding, dtype=np.int32)
    if snapshot.get("fx_drag_N") is not None and snapshot.get("fy_drag_N") is not None:
        pdata["drag_N"] = np.c_[snapshot.fx_drag_N, snapshot.fy_drag_N, np.zeros(n)]
    grains = meshio.Mesh(pts, [("vertex", np.arange(n, dtype=np.int64).reshape(-1, 1))], point_data=pdata)
    gpath = vdir / f"grains_{idx:06d}.vtu"
    _write_mesh(gpath, grains)

    grid = snapshot.grid
    e = grid.edges
    X, Y = np.meshgrid(e, e, indexing="xy")
    npts = grid.n + 1
    points = np.c_[X.ravel(), Y.ravel(), np.zeros(X.size)]
    jj, ii = np.mgrid[0:grid.n, 0:grid.n]
    p00 = (jj * npts + ii).ravel()
    quads = np.c_[p00, p00 + 1, p00 + 1 + npts, p00 + npts].astype(np.int64)
    rho = np.asarray(snapshot.solid_fraction_2d)
    cdata = {"pressure_pa": snapshot.pressure_pa, "overpressure_pa": snapshot.pressure_pa - snapshot.p_atm,
             "solid_fraction_2d": rho, "permeability_factor": permeability_factor(rho),
             "in_cell": grid.active_mask().astype(np.int32)}
    if snapshot.get("permeability_m2") is not None:
        cdata["permeability_m2"] = snapshot.permeability_m2
    elif snapshot.get("bead_radius_m") is not None:
        cdata["permeability_m2"] = float(snapshot.bead_radius_m) ** 2 / 45.0 * permeability_factor(rho)
    for k in ("ux_m_s", "uy_m_s"):
        if snapshot.get(k) is not None:
            cdata[k] = snapshot.get(k)
    fields = meshio.Mesh(points, [("quad", quads)],
                         cell_data={k: [np.asarray(v, dtype=np.float64).ravel()] for k, v in cdata.items()})
    fpath = vdir / f"fields_{idx:06d}.vtu"
    _write_mesh(fpath, fields)
    _update_pvd(vdir / "grains.pvd", gpath.name, t)
    _update_pvd(vdir / "fields.pvd", fpath.name, t)
    return gpath, fpath
