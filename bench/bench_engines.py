"""DEM speed of the two engines on the same packing, with and without fix plate_friction,
on 1 and 2 ranks (issue 13), side by side in one run.

    .venv/bin/python bench/bench_engines.py [--side 200] [--steps 1000] [--repeats 3] [--ranks 1 2]

The packing is bench_plate_friction.py's (a square lattice of polydisperse discs in
contact, gently pulled toward the centre: 40 000 grains for side 200), set up by each
engine's own hele_shaw_layer.in. One engine per process (they cannot share one), so each
(engine, ranks) pair runs as a child (``mpirun -np K`` for K > 1) that times, interleaved,
``repeats`` runs of ``steps`` steps without the fix and with it (every 1), and reports the
best of each. Prints grain-steps per second and the ratios: with/without the fix per engine,
LAMMPS/LIGGGHTS per mode, 2 ranks/1 rank per engine. Wall time (the slowest rank's); on a
shared machine compare the ratios of one run, not absolute figures across runs.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests" / "integration"))
sys.path.insert(0, str(HERE))


def child(engine: str, side: int, steps: int, repeats: int) -> None:
    from mpi4py import MPI

    from bench_plate_friction import build, set_radial_pull
    from dem import open_scene
    comm = MPI.COMM_WORLD
    x, y, r = build(side)
    tmp = Path(comm.bcast(tempfile.mkdtemp() if comm.rank == 0 else None, root=0))
    # a wide box: without the fix the lattice's initial overlaps spread it out over the
    # timed runs; a few edge grains still leave it, which LIGGGHTS ignores by default and
    # LAMMPS stops at ("Lost atoms"): both ignore it here (thermo_modify lost ignore)
    half = 0.5 * side * 1e-3 + 0.05
    times: dict[str, list[float]] = {"plain": [], "fix": []}
    with open_scene(tmp, x, y, r, box=(-half, half, -half, half), comm=comm, kn_N_per_m=1000.0,
                    gamman_per_s=2e4, dt_s=5e-6, engine=engine) as lmp:
        n = lmp.natoms

        def set_drag():
            set_radial_pull(lmp, x, y)

        set_drag()
        lmp.command("thermo_style custom step atoms")
        lmp.command("thermo_modify lost ignore norm no")
        lmp.command("unfix fric")
        lmp.command("run 200")
        for _ in range(repeats):
            for mode in ("plain", "fix"):
                if mode == "fix":
                    lmp.commands("unfix integ\n"
                                 "fix fric mobile plate_friction gamma 0.25 lambda 1.0 gap 0.001\n"
                                 "fix integ mobile nve/sphere")
                lmp.command("run 0")
                set_drag()
                comm.Barrier()
                t0 = time.perf_counter()
                lmp.command(f"run {steps} pre no post no")
                comm.Barrier()
                times[mode].append(comm.allreduce(time.perf_counter() - t0, op=MPI.MAX))
                if mode == "fix":
                    lmp.command("unfix fric")
        n_end = lmp.natoms
    if comm.rank == 0:
        print("RESULT " + json.dumps({"n": n, "n_end": n_end, **{m: min(t) for m, t in times.items()}}), flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--side", type=int, default=200)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--child", default="", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.child, args.side, args.steps, args.repeats)
        return 0
    env = {k: v for k, v in os.environ.items() if not k.startswith(("OMPI_MCA_ess", "PMIX_"))}
    env.update(OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    res: dict[tuple[str, int], dict] = {}
    for ranks in args.ranks:
        for engine in ("liggghts", "lammps"):
            cmd = [sys.executable, str(Path(__file__).resolve()), "--child", engine, "--side", str(args.side),
                   "--steps", str(args.steps), "--repeats", str(args.repeats)]
            if ranks > 1:
                cmd = ["mpirun", "-np", str(ranks), *cmd]
            proc = subprocess.run(cmd, capture_output=True, text=True, errors="replace", env=env)
            line = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
            if proc.returncode != 0 or not line:
                print(f"{engine} on {ranks} rank(s) failed:\n{proc.stderr[-2000:]}", file=sys.stderr)
                return 1
            res[(engine, ranks)] = json.loads(line[0][7:])
    n = next(iter(res.values()))["n"]
    ends = ", ".join(f"{e} {k}: {v['n_end']}" for (e, k), v in res.items())
    print(f"grains {n} ({ends} at the end), {args.steps} steps per timed run, "
          f"best of {args.repeats} (wall, slowest rank)")
    print(f"{'engine':<10}{'ranks':>6}{'plain s':>9}{'fix s':>8}{'plain grain-steps/s':>21}"
          f"{'fix grain-steps/s':>19}{'fix/plain':>11}")
    for (engine, ranks), v in res.items():
        print(f"{engine:<10}{ranks:>6}{v['plain']:>9.3f}{v['fix']:>8.3f}{n * args.steps / v['plain']:>21.3e}"
              f"{n * args.steps / v['fix']:>19.3e}{v['fix'] / v['plain']:>11.3f}")
    for ranks in args.ranks:
        a, b = res[("liggghts", ranks)], res[("lammps", ranks)]
        print(f"{ranks} rank(s): LAMMPS time / LIGGGHTS time: plain {b['plain'] / a['plain']:.3f}, "
              f"with the fix {b['fix'] / a['fix']:.3f}")
    if 1 in args.ranks and 2 in args.ranks:
        for engine in ("liggghts", "lammps"):
            one, two = res[(engine, 1)], res[(engine, 2)]
            print(f"{engine}: speed-up 2 ranks / 1 rank: plain {one['plain'] / two['plain']:.2f}x, "
                  f"with the fix {one['fix'] / two['fix']:.2f}x")
    return 0


if __name__ == "__main__":
    np.seterr(all="ignore")
    sys.exit(main())
