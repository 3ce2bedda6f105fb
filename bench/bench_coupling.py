"""Coupling overhead: the same packing and number of steps run coupled and uncoupled.

Uncoupled = plain LIGGGHTS with fix plate_friction (no deposition, no pressure, zero drag);
coupled = the full driver (deposition + Allreduce, pressure solve, drag). Both in one
process, interleaved, best of the repeats (the machine is shared), no snapshot output.

    .venv/bin/python bench/bench_coupling.py CASE [--steps 2000] [--repeats 2] [--set TABLE.KEY=VALUE ...]
    mpirun -np 2 .venv/bin/python bench/bench_coupling.py CASE ...

Prints wall times, the overhead ratio (target of issue 6: <= 1.25), the breakdown of the
coupled run, and the wall time per simulated second.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from mpi4py import MPI

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from coupling.run.case import load_case  # noqa: E402
from coupling.run.cli import get_packing, parse_overrides  # noqa: E402
from coupling.run.injection import InjectionRun  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("case")
    ap.add_argument("--steps", type=int, default=2000, help="DEM steps per run")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--set", action="append", default=[])
    args = ap.parse_args()
    comm = MPI.COMM_WORLD
    case = load_case(args.case, parse_overrides(args.set))
    packing = get_packing(case, comm)
    best = {}
    timers = {}
    for _ in range(args.repeats):
        for couple in (False, True):
            tmp = Path(comm.bcast(tempfile.mkdtemp() if comm.rank == 0 else None, root=0))
            comm.Barrier()
            t0 = time.perf_counter()
            res = InjectionRun(case, packing, tmp, comm=comm, pressure="auto" if couple else None,
                               observer=None).run(n_steps=args.steps)
            dt = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
            key = "coupled" if couple else "uncoupled"
            if dt < best.get(key, float("inf")):
                best[key] = dt
                timers[key] = res.timers.as_dict()
    if comm.rank != 0:
        return
    nm = case.numerics
    sim_s = args.steps * nm.dt_s
    n = len(packing.x_m)
    print(f"case {case.name}: {n} grains, grid cell {nm.cell_size_m * 1e3:g} mm, {comm.size} rank(s), "
          f"{args.steps} steps of {nm.dt_s:g} s ({sim_s:.4g} s simulated), intervals of at most "
          f"{nm.steps_per_coupling} steps")
    for key in ("uncoupled", "coupled"):
        print(f"  {key:<10} wall {best[key]:8.3f} s   breakdown {timers[key]}")
    ratio = best["coupled"] / best["uncoupled"]
    print(f"  overhead ratio coupled/uncoupled: {ratio:.3f} (target <= 1.25)")
    print(f"  wall time per simulated second (coupled): {best['coupled'] / sim_s:.1f} s "
          f"= {best['coupled'] / sim_s / 3600:.2f} h")


if __name__ == "__main__":
    main()
