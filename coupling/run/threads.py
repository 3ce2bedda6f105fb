"""Where the run's helper threads run: the overlapped pressure solve (coupling/run/gas.py) and
the snapshot writer (coupling/run/observe.py). ``mpirun`` binds each rank to one core, and every
thread a rank starts inherits that binding; these helpers decide whether a thread pays and let
it use the cores the ranks leave free.
"""

from __future__ import annotations

import os


def free_thread_affinity() -> None:
    """Let the calling thread run on every CPU of the machine (Linux: the affinity mask is per
    thread). ``mpirun`` binds each rank, and so every thread it starts, to one core: the
    solve overlapped with the DEM then shared that core with LIGGGHTS and overlapped nothing
    (measured at full scale, ``mpirun -np 1``: the DEM took 29.9 s instead of 21.0 s for the
    7 s of solves of 2000 steps, slower than solving in turn). Unbound, a helper thread goes
    to a core no rank uses; with as many ranks as cores (where the solve is done in turn,
    spare_core) the snapshot writer shares the cores with all ranks instead of with rank 0
    alone. Without the call (another OS) or when the CPUs cannot be widened (a cpuset),
    nothing changes."""
    try:
        os.sched_setaffinity(0, set(range(os.cpu_count() or 1)))
    except (AttributeError, OSError, ValueError):
        pass


def spare_core(comm) -> bool:
    """Whether this node has a core that no rank runs LIGGGHTS on: more CPUs than ranks on
    the node (``os.cpu_count``: ``mpirun``'s binding of each rank to one core hides the
    others from ``sched_getaffinity``). The same answer on every rank."""
    from mpi4py import MPI
    node = comm.Split_type(MPI.COMM_TYPE_SHARED)
    try:
        ranks_here = node.Get_size()
    finally:
        node.Free()
    return comm.allreduce(1 if ranks_here < (os.cpu_count() or 1) else 0, op=MPI.MIN) == 1
