"""Run-folder snapshots: ``RUN_DIR/snapshots/snap_NNNNNN.npz``, one per output step.

Format (numpy .npz, its members deflated where that pays; every array named with its unit):

=================  =========  ===========================================================
key                shape      meaning
=================  =========  ===========================================================
t_s                ()         time since the injection started [s]
x_m, y_m           (N,)       grain centres [m] (cell centred on the origin)
r_m                (N,)       grain radii [m]
vx_m_s, vy_m_s     (N,)       grain velocities [m/s]
id                 (N,)       grain ids (int64), stable over the run
r_in_m, r_out_m    ()         inlet and rim radii [m]
h_m                ()         pressure-grid cell size [m]: ``CellGrid(r_in_m, r_out_m, h_m)``
pressure_pa        (n, n)     absolute gas pressure [Pa], [j, i] on that grid
solid_fraction_2d  (n, n)     2D solid fraction [1] on that grid
-- optional --
p_par_pa           (N,)       in-plane grain pressure P_par [Pa] (eq. 5-6)
friction_N         (N,)       plate friction force magnitude on the grain [N]
sliding            (N,)       1 if the grain slides on the plates, 0 if static (int8)
fx_drag_N, fy_drag_N (N,)     drag force on the grain [N] (eq. 4)
permeability_m2    (n, n)     permeability [m^2] (eq. 3)
ux_m_s, uy_m_s     (n, n)     gridded solid velocity [m/s]
overpressure_pa    ()         imposed inlet overpressure [Pa]
p_atm_pa           ()         atmospheric pressure [Pa] (default 101325)
gap_m              ()         plate gap [m]
bead_radius_m      ()         radius of the real beads for Carman-Kozeny [m]
grid_margin_m      ()         margin of the pressure grid beyond the rim [m] (CellGrid margin_m; 0)
=================  =========  ===========================================================

The first snapshot (lowest index) is the initial state. Files are written atomically.
"""

from __future__ import annotations

import math
import os
import re
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from coupling.errors import UserError
from coupling.grid import CellGrid
from coupling.io.atomic import atomic_path
from coupling.io.compress import LEVEL, worth_compressing
from coupling.constants import P_ATM_PA

GRAIN_KEYS = ("x_m", "y_m", "r_m", "vx_m_s", "vy_m_s", "id")
FIELD_KEYS = ("pressure_pa", "solid_fraction_2d")
SCALAR_KEYS = ("t_s", "r_in_m", "r_out_m", "h_m")
REQUIRED = SCALAR_KEYS + GRAIN_KEYS + FIELD_KEYS
OPTIONAL_GRAIN = ("p_par_pa", "friction_N", "sliding", "fx_drag_N", "fy_drag_N")
OPTIONAL_FIELD = ("permeability_m2", "ux_m_s", "uy_m_s")
OPTIONAL_SCALAR = ("overpressure_pa", "p_atm_pa", "gap_m", "bead_radius_m", "grid_margin_m")
ALLOWED = REQUIRED + OPTIONAL_GRAIN + OPTIONAL_FIELD + OPTIONAL_SCALAR

_NAME = re.compile(r"^snap_(\d{6,})\.npz$")


def snapshot_dir(run_dir: str | os.PathLike) -> Path:
    return Path(run_dir) / "snapshots"


def snapshot_path(run_dir: str | os.PathLike, index: int) -> Path:
    return snapshot_dir(run_dir) / f"snap_{int(index):06d}.npz"


@dataclass
class Snapshot:
    """One saved state; attributes are the keys of the format (optional ones may be None)."""
    index: int
    arrays: dict[str, np.ndarray] = field(repr=False)

    def __getattr__(self, key: str) -> Any:
        arrays = self.__dict__.get("arrays", {})
        if key in arrays:
            a = arrays[key]
            return a.item() if a.ndim == 0 else a
        if key in ALLOWED:
            return None
        raise AttributeError(key)

    def get(self, key: str, default: Any = None) -> Any:
        v = getattr(self, key) if key in ALLOWED else None
        return default if v is None else v

    def __contains__(self, key: str) -> bool:
        return key in self.arrays

    @property
    def grid(self) -> CellGrid:
        """The pressure grid the fields live on."""
        margin = self.arrays.get("grid_margin_m")
        return CellGrid(r_in_m=float(self.r_in_m), r_out_m=float(self.r_out_m), h_m=float(self.h_m),
                        margin_m=0.0 if margin is None else float(margin))

    @property
    def p_atm(self) -> float:
        return float(self.get("p_atm_pa", P_ATM_PA))

    @property
    def n_grains(self) -> int:
        return int(self.arrays["x_m"].size)


def _validate(index: int, arrays: dict[str, Any]) -> dict[str, np.ndarray]:
    if not (isinstance(index, (int, np.integer)) and index >= 0):
        raise UserError(f"write_snapshot: index must be a non-negative integer, got {index!r}")
    missing = [k for k in REQUIRED if k not in arrays]
    if missing:
        raise UserError(f"write_snapshot: missing key(s) {', '.join(missing)}")
    unknown = sorted(set(arrays) - set(ALLOWED))
    if unknown:
        raise UserError(f"write_snapshot: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(ALLOWED)}")
    out: dict[str, np.ndarray] = {}
    for k, v in arrays.items():
        if v is None:
            continue
        a = np.asarray(v)
        out[k] = a.astype(np.int64) if k == "id" else a.astype(np.int8) if k == "sliding" else a.astype(np.float64)
    for k in SCALAR_KEYS + OPTIONAL_SCALAR:
        if k in out:
            if out[k].size != 1:
                raise UserError(f"write_snapshot: {k} must be a scalar, got shape {out[k].shape}")
            out[k] = out[k].reshape(())
            if not math.isfinite(float(out[k])):
                raise UserError(f"write_snapshot: {k} is not finite ({float(out[k])})")
    _check_shapes(out, "write_snapshot")
    return out


def _check_shapes(arrays: dict[str, np.ndarray], where: str) -> None:
    """Per-grain arrays of one length, fields of the shape of the grid the scalars describe
    (a field of another shape passes every measure and breaks the figures much later)."""
    n = arrays["x_m"].size
    for k in GRAIN_KEYS + OPTIONAL_GRAIN:
        if k in arrays and arrays[k].shape != (n,):
            raise UserError(f"{where}: {k} has shape {arrays[k].shape}, expected ({n},) like x_m")
    try:
        grid = CellGrid(r_in_m=float(arrays["r_in_m"]), r_out_m=float(arrays["r_out_m"]), h_m=float(arrays["h_m"]),
                        margin_m=float(arrays.get("grid_margin_m", 0.0)))
    except ValueError as exc:
        raise UserError(f"{where}: {exc}") from None
    for k in FIELD_KEYS + OPTIONAL_FIELD:
        if k in arrays and arrays[k].shape != grid.shape:
            raise UserError(f"{where}: {k} has shape {arrays[k].shape}; the grid "
                            f"CellGrid(r_in_m, r_out_m, h_m) has {grid.shape}")


def _check_read(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """What a snapshot read back must be before anything measures it: numbers, scalars where
    scalars belong, consistent shapes, finite grains (a NaN position would give NaN measures
    or a figure without grains, with no word on why)."""
    for k, a in arrays.items():
        if k in ALLOWED and not (np.issubdtype(a.dtype, np.number) or a.dtype == np.bool_):
            raise UserError(f"{path}: {k} is not numeric (dtype {a.dtype})")
    for k in SCALAR_KEYS + OPTIONAL_SCALAR:
        if k in arrays:
            if arrays[k].size != 1:
                raise UserError(f"{path}: {k} must be a scalar, got shape {arrays[k].shape}")
            if not math.isfinite(float(arrays[k].reshape(()))):
                raise UserError(f"{path}: {k} is not finite ({float(arrays[k].reshape(()))})")
            arrays[k] = arrays[k].reshape(())
    _check_shapes(arrays, str(path))
    for k in ("x_m", "y_m", "r_m"):
        bad = ~np.isfinite(arrays[k])
        if bad.any():
            raise UserError(f"{path}: {k} has {int(bad.sum())} non-finite value(s) (NaN/inf), "
                            f"first at grain {int(np.argmax(bad))}")


def write_snapshot(run_dir: str | os.PathLike, index: int, **arrays: Any) -> Path:
    """Write ``RUN_DIR/snapshots/snap_{index:06d}.npz`` atomically; returns its path.

    Keys: see the module docstring (required ones refused if missing, unknown ones refused).
    """
    data = _validate(index, arrays)
    path = snapshot_path(run_dir, index)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            _savez_fast(f, data)
    return path


def _savez_fast(f, data: dict[str, Any]) -> None:
    """What np.savez_compressed writes (a zip of .npy members; np.load reads it), each member
    deflated at level 1 if a sample of it compresses well and stored otherwise
    (coupling/io/compress.py): a full-scale snapshot in ~0.1 s of the writer thread instead of
    0.5 s with every member deflated (1.1 s at np.savez_compressed's level 6), 12.8 MB instead
    of 11.4 (21.1 MB stored). The writer thread that does this shares the cores with LIGGGHTS
    when the ranks fill them."""
    with zipfile.ZipFile(f, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=LEVEL, allowZip64=True) as z:
        for key, value in data.items():
            a = np.asanyarray(value)          # (not ascontiguousarray: it makes a 0-d array 1-d)
            deflate = a.nbytes > 0 and worth_compressing(np.ascontiguousarray(a).reshape(-1).view(np.uint8))
            # the archive's method for the next member opened by name
            z.compression = zipfile.ZIP_DEFLATED if deflate else zipfile.ZIP_STORED
            with z.open(key + ".npy", "w", force_zip64=True) as member:
                np.lib.format.write_array(member, a, allow_pickle=False)


def read_snapshot(path: str | os.PathLike) -> Snapshot:
    path = Path(path)
    m = _NAME.match(path.name)
    if not m:
        raise UserError(f"{path}: not a snapshot file name (snap_NNNNNN.npz)")
    try:
        with open(path, "rb") as fh:
            head = fh.read(4)
        if not head:
            raise ValueError("empty file")
        if head[:2] != b"PK":                # every zip archive, so every .npz, starts so
            raise ValueError("not an .npz archive")
        z = np.load(path, allow_pickle=False)
        with z:
            arrays = {k: z[k] for k in z.files}    # members are decompressed here: errors too
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        # empty (EOFError), truncated or not a zip (BadZipFile), a corrupt member (zlib.error,
        # BadZipFile on the CRC), an object array (ValueError)
        why = str(exc) or type(exc).__name__
        raise UserError(f"{path}: unreadable snapshot ({why})") from None
    missing = [k for k in REQUIRED if k not in arrays]
    if missing:
        raise UserError(f"{path}: snapshot lacks {', '.join(missing)}")
    _check_read(path, arrays)
    return Snapshot(index=int(m.group(1)), arrays=arrays)


def snapshot_paths(run_dir: str | os.PathLike) -> list[Path]:
    """Snapshot files of a run folder, in index order (temporary files ignored)."""
    d = snapshot_dir(run_dir)
    if not d.is_dir():
        raise UserError(f"{run_dir}: no snapshots/ folder (is this a run folder?)")
    paths = [p for p in d.iterdir() if _NAME.match(p.name)]
    if not paths:
        raise UserError(f"{d}: no snapshot files snap_NNNNNN.npz")
    return sorted(paths, key=lambda p: int(_NAME.match(p.name).group(1)))


def read_snapshots(run_dir: str | os.PathLike) -> Iterator[Snapshot]:
    """Iterate over a run folder's snapshots in index order (the first is the initial state)."""
    for p in snapshot_paths(run_dir):
        yield read_snapshot(p)
