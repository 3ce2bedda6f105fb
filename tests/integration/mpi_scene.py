"""A small packing driven by a drag toward its centre, for the 1-rank/2-rank comparison.

Run as ``mpirun -np N python mpi_scene.py OUT.npz [CHUNKS [ENGINE]]``: 400 grains on a jittered lattice,
pulled toward the origin by a force proportional to the distance (in the role of the gas
drag), compact into contact, so that contact stresses, the stress-dependent bound, static
and sliding grains and ghost atoms across the rank boundary all take part. Writes the
final positions, velocities and friction output sorted by atom ID (rank 0).
"""

import sys
import tempfile
from pathlib import Path

import numpy as np
from mpi4py import MPI

sys.path.insert(0, str(Path(__file__).resolve().parent))
from dem import jittered_lattice, open_scene  # noqa: E402

comm = MPI.COMM_WORLD
x, y, r = jittered_lattice(20, 12345)
tmp = Path(comm.bcast(tempfile.mkdtemp() if comm.rank == 0 else None, root=0))
box = (-0.02, 0.02, -0.02, 0.02)
engine = sys.argv[3] if len(sys.argv) > 3 else "liggghts"
with open_scene(tmp, x, y, r, box=box, comm=comm, kn_N_per_m=1000.0, gamman_per_s=5e3,
                dt_s=5e-6, engine=engine) as lmp:
    for chunk in range(int(sys.argv[2]) if len(sys.argv) > 2 else 20):
        ids = lmp.id - 1
        f = lmp.external_forces("drag")
        f[:, :] = 0.0
        # radial pull, ~6x the weight bound of a mean grain at the rim, eased in
        f[:, 0] = -2e-3 * x[ids] * min(chunk + 1, 10) / 10
        f[:, 1] = -2e-3 * y[ids] * min(chunk + 1, 10) / 10
        lmp.command("run 500" if chunk == 0 else "run 500 pre no post no")
    order = np.argsort(lmp.id)
    local = {"id": lmp.id[order].copy(), "x": lmp.x[order, :2].copy(), "v": lmp.v[order, :2].copy(),
             "fric": lmp.fix_peratom("fric")[order].copy()}
    n_sliding = lmp.fix_scalar("fric")
parts = comm.gather(local, root=0)
if comm.rank == 0:
    cat = {k: np.concatenate([p[k] for p in parts]) for k in local}
    order = np.argsort(cat["id"])
    np.savez(sys.argv[1], n_sliding=n_sliding, **{k: v[order] for k, v in cat.items()})
