"""Small scenes on the real engine libraries (LIGGGHTS, LAMMPS), for the integration tests.

Every scene is the project's own setup script hele_shaw_layer.in of the engine
(liggghts_inputs/ or lammps_inputs/) read on a data file written here, so the tests
exercise exactly what the injection runs use. A test that takes the ``engine`` fixture
(conftest.py) runs on both engines.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coupling import resources
from coupling.engine import DemEngine, engine_class
from coupling.engine.datafile import write_data

REPO = Path(__file__).resolve().parents[2]
LAYER_SCRIPT = resources.input_script("hele_shaw_layer.in")     # the one the runs read (LIGGGHTS)


def layer_script(engine: str = "liggghts") -> Path:
    """The engine's hele_shaw_layer.in, the one its runs read."""
    return engine_class(engine).input_script("hele_shaw_layer.in")

RHO_GLASS = 2600.0      # kg/m^3
GAP_M = 1e-3
DENSITY_2D = 2.0 / 3.0 * RHO_GLASS * GAP_M   # column-mass convention, see common docs


def grain_mass(radius_m):
    return np.pi * np.asarray(radius_m) ** 2 * DENSITY_2D


def jittered_lattice(nside: int, seed: int):
    """(x, y, r) [m] of nside^2 grains on a square lattice of pitch 1.05 mm centred on the
    origin, each moved by up to 20 um, radii uniform in [0.35, 0.5] mm: a jammed packing."""
    rng = np.random.default_rng(seed)
    gx, gy = np.meshgrid(np.arange(nside), np.arange(nside))
    x = (gx.ravel() - (nside - 1) / 2) * 1.05e-3 + rng.uniform(-2e-5, 2e-5, nside * nside)
    y = (gy.ravel() - (nside - 1) / 2) * 1.05e-3 + rng.uniform(-2e-5, 2e-5, nside * nside)
    r = rng.uniform(0.35e-3, 0.5e-3, nside * nside)
    return x, y, r


def open_scene(tmp_path: Path, x, y, r, types=None, *, box=None, comm=None, engine: str = "liggghts",
               **variables) -> DemEngine:
    """An engine instance with the layer set up on these grains (screen off, log in tmp)."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    r = np.broadcast_to(np.asarray(r, float), x.shape)
    if box is None:
        pad = 4 * r.max() + 1e-3
        box = (x.min() - pad, x.max() + pad, y.min() - pad, y.max() + pad)
    data = tmp_path / "scene.data"
    rank = 0 if comm is None else comm.Get_rank()
    if rank == 0:
        write_data(data, x, y, r, DENSITY_2D, box_m=box, types=types)
    if comm is not None:
        comm.Barrier()
    lmp = engine_class(engine)(comm=comm, screen=False, log_path=tmp_path / f"log.{rank}.{engine}")
    lmp.set_variables({"data_file": data, "density_kg_m2": repr(DENSITY_2D), **variables})
    lmp.file(layer_script(engine))
    return lmp


def by_id(lmp: DemEngine, array: np.ndarray) -> np.ndarray:
    """Local per-atom array sorted by atom ID (a copy)."""
    order = np.argsort(lmp.id)
    return np.array(array[order])


def lattice_with_anchors(nside: int = 16, seed: int = 4321):
    """A jittered lattice (``jittered_lattice``) whose 4 grains nearest the centre are frozen
    (type 2): x, y, r [m] and the types."""
    x, y, r = jittered_lattice(nside, seed)
    types = np.ones(x.size, int)
    types[np.argsort(x * x + y * y)[:4]] = 2
    return x, y, r, types


def run_two_ranks(script: Path, out: Path) -> dict:
    """``mpirun -np 2 python SCRIPT OUT`` (a test module that doubles as its MPI script and
    saves its results to OUT.npz); the results, or an assertion naming the run's output."""
    import os
    import subprocess
    import sys
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_rmaps_base_oversubscribe="1")
    cmd = ["mpirun", "-np", "2", sys.executable, str(script), str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, errors="replace", env=env,
                          timeout=600, cwd=REPO)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    return dict(np.load(out))


def run_on_two_grains(tmp_path: Path, lines: str):
    """``heleshaw liggghts`` in a child process on a script that reads two grains of
    ``lattice_with_anchors`` with the layer script and then runs ``lines``: for errors that
    end the process. The CompletedProcess (stdout, stderr, returncode)."""
    import subprocess
    import sys
    x, y, r, _ = lattice_with_anchors()
    with open_scene(tmp_path, x[:2], y[:2], r[:2]):     # writes scene.data
        pass
    script = tmp_path / "two_grains.in"
    script.write_text(f"""
variable data_file string {tmp_path / 'scene.data'}
include {LAYER_SCRIPT}
{lines}
""")
    return subprocess.run([sys.executable, "-m", "coupling.cli", "liggghts", str(script)],
                          capture_output=True, text=True, errors="replace", cwd=tmp_path, timeout=120)
