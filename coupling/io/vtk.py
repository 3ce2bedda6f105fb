"""VTK output for ParaView: grains and fields per snapshot, plus ``.pvd`` time series.

- ``RUN_DIR/vtk/grains_NNNNNN.vtu``: one vertex per grain (z = 0) with point data
  ``radius_m``, ``velocity_m_s`` (3 components), ``id`` and, if saved, ``p_par_pa``,
  ``friction_N``, ``sliding``, ``drag_N``. In ParaView show it with the "Point Gaussian"
  representation, scale array ``radius_m``.
- ``RUN_DIR/vtk/fields_NNNNNN.vti``: the pressure grid as VTK image data (the uniform grid
  itself: origin, spacing, extent) with cell data ``pressure_pa``, ``overpressure_pa``,
  ``solid_fraction_2d``, ``permeability_factor`` ((1-rho)^3/rho^2 with rho = (2/3) rho_2D
  clipped at 0.25, proportional to the permeability, eq. 3), ``in_cell``, ``ux_m_s``,
  ``uy_m_s`` if saved, and ``permeability_m2`` if saved or computable (bead radius saved).
- ``RUN_DIR/vtk/grains.pvd``, ``fields.pvd``: the collections ParaView opens as series.

The files are VTK XML with the arrays appended as raw binary (``header_type="UInt64"``,
``vtkZLibDataCompressor``): each array deflated at level 1 if a sample of it compresses well
(coupling/io/compress.py), else written in zlib's stored blocks (no deflating; what VTK's
format needs to keep one compressor per file). Why not meshio's writer (zlib at level 6 and
base64 for every array, the fields as an unstructured grid of quads): at full scale it cost
1.4 s of the writer thread per snapshot, which on as many ranks as cores comes out of the DEM
(README, performance); this takes ~0.17 s, for files 15 % smaller (19 against 22 MB). Every
file goes to a temporary name and is renamed; the .pvd is rewritten atomically with the new
entry. ``read_vtk_arrays`` reads the files back (tests; meshio reads the .vtu too).
"""

from __future__ import annotations

import os
import struct
import xml.etree.ElementTree as ET
import zlib
from pathlib import Path

import numpy as np

from coupling.io.atomic import atomic_path, write_text_atomic
from coupling.io.compress import LEVEL, worth_compressing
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


_VTK_TYPES = {np.dtype(np.float64): "Float64", np.dtype(np.float32): "Float32", np.dtype(np.int64): "Int64",
              np.dtype(np.int32): "Int32", np.dtype(np.int8): "Int8", np.dtype(np.uint8): "UInt8"}
#: uncompressed bytes per zlib block (VTK's readers take any size; 1 MiB keeps the header short)
_BLOCK = 1 << 20


def _blocks(a: np.ndarray) -> bytes:
    """One array as VTK's vtkZLibDataCompressor writes it (header_type UInt64): the number of
    blocks, the block size, the size of the last block if partial (0 if full, VTK's
    convention), the compressed size of each block, then the blocks; deflated at LEVEL if worth
    it, else in stored blocks (level 0)."""
    raw = memoryview(np.ascontiguousarray(a).reshape(-1).view(np.uint8))
    level = LEVEL if worth_compressing(raw) else 0
    n = raw.nbytes
    parts = [zlib.compress(raw[k:k + _BLOCK], level) for k in range(0, n, _BLOCK)]
    last = n % _BLOCK
    head = struct.pack(f"<{3 + len(parts)}Q", len(parts), _BLOCK, last, *(len(p) for p in parts))
    return head + b"".join(parts)


def _array_xml(name: str | None, a: np.ndarray, offset: int, components: int = 1) -> str:
    typ = _VTK_TYPES.get(a.dtype)
    if typ is None:
        raise TypeError(f"VTK output: no VTK type for the dtype {a.dtype} of {name!r}")
    attrs = f'type="{typ}"' + (f' Name="{name}"' if name else "")
    if components > 1:
        attrs += f' NumberOfComponents="{components}"'
    return f'<DataArray {attrs} format="appended" offset="{offset}"/>'


def _write_xml(path: Path, kind: str, open_tags: str, sections: list[tuple[str, list[tuple[str | None, np.ndarray]]]],
               close_tags: str) -> None:
    """A VTK XML file of ``kind`` with the arrays of ``sections`` (tag, [(name, array)]) appended
    raw and zlib-blocked; ``open_tags`` / ``close_tags`` wrap the sections (the dataset and
    piece elements)."""
    lines = ['<?xml version="1.0"?>',
             f'<VTKFile type="{kind}" version="1.0" byte_order="LittleEndian" header_type="UInt64" '
             'compressor="vtkZLibDataCompressor">', open_tags]
    blobs: list[bytes] = []
    offset = 0
    for tag, arrays in sections:
        lines.append(f"<{tag}>")
        for name, a in arrays:
            comps = a.shape[1] if a.ndim == 2 else 1
            lines.append(_array_xml(name, a, offset, comps))
            blob = _blocks(a)
            blobs.append(blob)
            offset += len(blob)
        lines.append(f"</{tag}>")
    lines += [close_tags, '<AppendedData encoding="raw">']
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write("\n".join(lines).encode() + b"\n_")
            for blob in blobs:
                f.write(blob)
            f.write(b"\n</AppendedData>\n</VTKFile>\n")


def _write_grains(path: Path, points: np.ndarray, point_data: dict[str, np.ndarray]) -> None:
    n = points.shape[0]
    cells = [("connectivity", np.arange(n, dtype=np.int64)), ("offsets", np.arange(1, n + 1, dtype=np.int64)),
             ("types", np.ones(n, dtype=np.uint8))]           # VTK_VERTEX = 1
    _write_xml(path, "UnstructuredGrid", f'<UnstructuredGrid>\n<Piece NumberOfPoints="{n}" NumberOfCells="{n}">',
               [("Points", [(None, points)]), ("Cells", cells), ("PointData", list(point_data.items()))],
               "</Piece>\n</UnstructuredGrid>")


def _write_image(path: Path, n: int, origin_m: float, h_m: float, cell_data: dict[str, np.ndarray]) -> None:
    """n x n cells of size h_m from (origin_m, origin_m), one layer in z; cell data in [j, i]
    order raveled (i fastest: VTK's order)."""
    ext = f"0 {n} 0 {n} 0 0"
    _write_xml(path, "ImageData",
               f'<ImageData WholeExtent="{ext}" Origin="{origin_m!r} {origin_m!r} 0" Spacing="{h_m!r} {h_m!r} {h_m!r}">\n'
               f'<Piece Extent="{ext}">',
               [("PointData", []), ("CellData", list(cell_data.items()))], "</Piece>\n</ImageData>")


def read_vtk_arrays(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """The named arrays of a file written here (and ``"Points"``), decompressed, as flat
    (or n x components) numpy arrays; also the dataset element's attributes under ``"_attrs"``
    (a dict). Reads only this module's layout (appended raw, UInt64 headers, zlib blocks)."""
    raw = Path(path).read_bytes()
    start = raw.index(b'<AppendedData encoding="raw">')
    data0 = raw.index(b"_", start) + 1
    root = ET.fromstring(raw[:start].decode() + "</VTKFile>")
    out: dict[str, np.ndarray] = {}
    dtypes = {v: k for k, v in _VTK_TYPES.items()}
    for parent in root.iter():
        for el in parent.findall("DataArray"):
            pos = data0 + int(el.get("offset"))
            nb = struct.unpack_from("<Q", raw, pos)[0]
            sizes = struct.unpack_from(f"<{3 + nb}Q", raw, pos)
            pos += 8 * (3 + nb)
            blocks = []
            for c in sizes[3:]:
                blocks.append(zlib.decompress(raw[pos:pos + c]))
                pos += c
            a = np.frombuffer(b"".join(blocks), dtype=dtypes[el.get("type")])
            comps = int(el.get("NumberOfComponents", "1"))
            out[el.get("Name") or parent.tag] = a.reshape(-1, comps) if comps > 1 else a
    dataset = root[0]
    out["_attrs"] = dict(dataset.attrib)          # type: ignore[assignment]
    return out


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
    gpath = vdir / f"grains_{idx:06d}.vtu"
    _write_grains(gpath, pts, pdata)

    grid = snapshot.grid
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
    fpath = vdir / f"fields_{idx:06d}.vti"
    _write_image(fpath, grid.n, float(grid.edges[0]), float(grid.h_m),
                 {k: np.ascontiguousarray(v, dtype=np.int32 if k == "in_cell" else np.float64).ravel()
                  for k, v in cdata.items()})
    _update_pvd(vdir / "grains.pvd", gpath.name, t)
    _update_pvd(vdir / "fields.pvd", fpath.name, t)
    return gpath, fpath
