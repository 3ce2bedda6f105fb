"""The pressure solve shared by the MPI ranks (coupling/pressure/distributed.py), under mpirun:
the halo exchange, the symmetry of the distributed V-cycle, distributed CG against a direct
solve, shared transient steps against the serial solver, every rank's answer the same to the
bit, inputs that differ between ranks (tests/integration/mpi_pressure.py does the checks)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).with_name("mpi_pressure.py")


@pytest.mark.mpi
@pytest.mark.parametrize("ranks", [2, 3])
def test_shared_pressure_solve_under_mpirun(ranks):
    # 3 ranks on this 2-core machine: oversubscribed, for the middle rank (two neighbours)
    # and the reductions formed on rank 0 (more than 2 ranks)
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_rmaps_base_oversubscribe="1", OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    proc = subprocess.run(["mpirun", "-np", str(ranks), sys.executable, str(SCRIPT)],
                          capture_output=True, text=True, errors="replace", env=env, timeout=300)
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-3000:]
    assert f"OK {ranks} ranks" in proc.stdout, proc.stdout[-2000:]
