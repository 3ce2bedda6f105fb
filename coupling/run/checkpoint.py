"""Checkpoints of a coupled run, and resuming from them (``heleshaw run --resume RUN_DIR``).

A checkpoint is taken at a snapshot time, every ``[output] checkpoint_every_s`` of simulated
time, and when the run is interrupted (SIGINT, SIGTERM: at the end of the interval under
way). It holds everything the next interval needs: the grains (positions and velocities,
repr-exact), the grid fields of this instant and of the last interval's start, the pressure,
the gas budget, the counters, the time-series rows written so far, the timers; and the
original packing (for the grid) and what the stages before the valve recorded.

Like the kept valve state (coupling/run/valve.py), a checkpoint is a restart point for the
run that wrote it as well: that run, too, continues from the checkpoint read back into a
fresh LIGGGHTS. The uninterrupted run and a run resumed from its checkpoint therefore
continue from the same state in the same atom order and give the same numbers, to the last
digit (tests/integration/test_resume.py). Restarting LIGGGHTS costs about a second at full
scale, once per checkpoint.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

FILE = "checkpoint.npz"
#: Bumped when the content changes: an older checkpoint is refused, not misread.
VERSION = 1

GRAIN_KEYS = ("id", "x_m", "y_m", "r_m", "vx_m_s", "vy_m_s")


def save(run_dir: Path, *, grains: dict, packing0: tuple, pressure, fields, prev_fields, prev_interval_s,
         state: dict[str, Any]) -> Path:
    """Write RUN_DIR/checkpoint.npz atomically (the previous one stays until the new one is whole)."""
    arrays = {f"g_{k}": np.asarray(grains[k]) for k in GRAIN_KEYS}
    arrays.update(p0_x_m=packing0[0], p0_y_m=packing0[1], p0_r_m=packing0[2])
    if pressure is not None:
        arrays["pressure_pa"] = np.asarray(pressure)
    for name, f in (("fields", fields), ("prev", prev_fields)):
        if f is not None:
            for i, a in enumerate(f):
                arrays[f"{name}_{i}"] = np.asarray(a)
    meta = {**state, "version": VERSION, "prev_interval_s": prev_interval_s}
    arrays["meta"] = np.array(json.dumps(meta, default=_plain))
    path = Path(run_dir) / FILE
    tmp = path.with_name(f"checkpoint.{os.getpid()}.tmp.npz")
    np.savez(tmp, **arrays)
    os.replace(tmp, path)
    return path


def _plain(o):
    """numpy scalars (the measures' ints and bools) as the Python numbers they hold."""
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"checkpoint: cannot store {type(o).__name__}")


def load(run_dir: Path) -> dict[str, Any]:
    """The checkpoint of RUN_DIR as a dict: grains, packing0, pressure, fields, prev, meta.
    Raises FileNotFoundError / ValueError (the caller turns them into one line)."""
    path = Path(run_dir) / FILE
    with np.load(path) as z:
        meta = json.loads(str(z["meta"]))
        if meta.get("version") != VERSION:
            raise ValueError(f"{path}: checkpoint version {meta.get('version')}, this program reads {VERSION}")
        out = {"meta": meta, "grains": {k: z[f"g_{k}"] for k in GRAIN_KEYS},
               "packing0": (z["p0_x_m"], z["p0_y_m"], z["p0_r_m"]),
               "pressure": z["pressure_pa"] if "pressure_pa" in z else None}
        for name in ("fields", "prev"):
            out[name] = tuple(z[f"{name}_{i}"] for i in range(3)) if f"{name}_0" in z else None
    return out


class CheckpointPacking:
    """The original packing as the run was built from it (x_m, y_m, r_m, summary, folder)."""

    def __init__(self, x_m, y_m, r_m, summary, folder):
        self.x_m, self.y_m, self.r_m, self.summary, self.folder = x_m, y_m, r_m, summary, folder
