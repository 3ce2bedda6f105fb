"""How the cost of a coupled run grows with the cell (grain count N) and with MPI ranks (issue 11).

For each outer radius (default 0.035, 0.075, 0.15, 0.225 m: the full-scale cell last) the
shipped paper case is copied with that ``[cell] r_out_m`` into WORK/r_<mm>mm/, its packing
prepared once (geometric rule, serial), and the same coupled run (``InjectionRun``: DEM,
deposition, pressure solve, drag; no snapshot output) of ``--steps`` DEM steps is timed under
``mpirun -np 1`` and ``-np 2``, one child process per configuration, in one sitting, the
configurations interleaved ``--repeats`` times (best of each taken: the machine is shared).
The overpressure scales with the radius (2 kPa x r_out / 0.225 m: the same mean gradient), the
valve opens at once (``relax_s = 0``), so every size runs the same physics for the same steps.

Prints, per size and rank count: N, wall time per simulated second of the coupled intervals
(from the valve's opening; the start, paid once per run, is printed beside), its breakdown (DEM,
deposition + sums, pressure (the wait for it when it runs beside the DEM), drag), peak resident memory per rank, and then the speed-up
of 2 ranks over 1 and the exponent of N fitted to the wall time per simulated second
(least squares on log-log, all sizes, and the two largest). Targets of issue 11: 2 ranks at
least 1.7x faster than 1 at full scale; at most N^1.05; under 2 GiB per rank; one simulated
second at full scale in under 1 h.

    .venv/bin/python bench/bench_scaling.py [--radii 0.035 0.075 0.15 0.225] [--ranks 1 2]
                                            [--steps 2000] [--repeats 1] [--work DIR]
                                            [--set TABLE.KEY=VALUE ...] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

BASE = REPO / "cases" / "paper_2p34kPa"
R_FULL_M = 0.225
P_FULL_PA = 2000.0


def child(case_dir: str, steps: int, sets: list[str]) -> None:
    """One timed coupled run on this communicator; rank 0 prints one JSON line."""
    from mpi4py import MPI

    from coupling.run.case import load_case
    from coupling.run.cli import get_packing, parse_overrides
    from coupling.run.injection import InjectionRun

    comm = MPI.COMM_WORLD
    case = load_case(case_dir, parse_overrides(sets))
    packing = get_packing(case, comm)
    tmp = Path(comm.bcast(tempfile.mkdtemp() if comm.rank == 0 else None, root=0))
    comm.Barrier()
    t0 = time.perf_counter()
    run = InjectionRun(case, packing, tmp, comm=comm, pressure="auto", observer=None)
    res = run.run(n_steps=steps)
    t1 = time.perf_counter()
    wall = comm.allreduce(t1 - t0, op=MPI.MAX)
    # the coupled intervals alone (from the valve's opening, InjectionRun.t_wall0, to the end):
    # what a longer run pays per simulated second; the start (engine, packing, lists) is paid once
    loop = comm.allreduce(t1 - run.t_wall0, op=MPI.MAX)
    rss_kib = comm.gather(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, root=0)
    if comm.rank == 0:
        print("RESULT " + json.dumps({"n": len(packing.x_m), "ranks": comm.size, "wall_s": wall, "loop_s": loop,
                                      "sim_s": steps * case.numerics.dt_s, "timers": res.timers.as_dict(),
                                      "peak_rss_mib": [k / 1024.0 for k in rss_kib]}), flush=True)


def make_case(work: Path, r_out_m: float) -> Path:
    """WORK/r_<mm>mm/case.toml: the paper case with this outer radius and overpressure."""
    from coupling.config import dump_toml, read_toml

    folder = work / f"r_{r_out_m * 1e3:.0f}mm"
    folder.mkdir(parents=True, exist_ok=True)
    data = read_toml(BASE / "case.toml")
    data["cell"]["r_out_m"] = r_out_m
    data["injection"]["overpressure_pa"] = round(P_FULL_PA * r_out_m / R_FULL_M, 1)
    text = dump_toml(data)
    toml = folder / "case.toml"
    if not toml.is_file() or toml.read_text() != text:
        toml.write_text(text)
    return folder


def fit_exponent(ns: list[float], ts: list[float]) -> float:
    lx = [math.log(n) for n in ns]
    ly = [math.log(t) for t in ts]
    mx, my = sum(lx) / len(lx), sum(ly) / len(ly)
    sxx = sum((a - mx) ** 2 for a in lx)
    return sum((a - mx) * (b - my) for a, b in zip(lx, ly)) / sxx


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--radii", type=float, nargs="+", default=[0.035, 0.075, 0.15, 0.225])
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--steps", type=int, default=2000, help="DEM steps per timed run")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--work", default=str(REPO / "bench" / "scaling_cases"),
                    help="folder of the cases and their packings (kept: reruns reuse the packings)")
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--json", help="write the results here as well")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.child, args.steps, args.set)
        return

    sets = ["numerics.relax_s=0", "output.vtk=false", "output.figures=false", *args.set]
    work = Path(args.work)
    env = {**os.environ, "OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
           "OMP_NUM_THREADS": "1"}
    heleshaw = str(REPO / ".venv" / "bin" / "heleshaw")
    cases = {}
    for r in args.radii:
        cases[r] = make_case(work, r)
        t0 = time.perf_counter()
        subprocess.run([heleshaw, "prepare", str(cases[r])], check=True, env=env,
                       stdout=subprocess.DEVNULL)
        print(f"packing r_out {r} m: ready ({time.perf_counter() - t0:.0f} s)", flush=True)

    best: dict[tuple[float, int], dict] = {}
    for _ in range(args.repeats):
        for r in args.radii:
            for k in args.ranks:
                cmd = ["mpirun", "-np", str(k), sys.executable, __file__, "--child", str(cases[r]),
                       "--steps", str(args.steps)]
                for s in sets:
                    cmd += ["--set", s]
                out = subprocess.run(cmd, env=env, capture_output=True, text=True)
                lines = [ln for ln in out.stdout.splitlines() if ln.startswith("RESULT ")]
                if out.returncode or not lines:
                    # the child's own last line, not mpirun's frame of dashes around its notice
                    said = [ln for ln in (out.stderr + out.stdout).splitlines()
                            if ln.strip() and not set(ln.strip()) <= {"-"} and "mpirun" not in ln
                            and "Primary job" not in ln and "Process name" not in ln]
                    sys.exit(f"r_out {r} m on {k} rank(s) failed (exit {out.returncode}): "
                             f"{next((ln for ln in said if 'Error' in ln or 'error' in ln), said[-1] if said else '')}")
                res = json.loads(lines[-1][7:])
                print(f"r_out {r} m, {k} rank(s): {res['wall_s']:.1f} s for {res['sim_s'] * 1e3:.1f} ms "
                      f"({res['loop_s']:.1f} s of them the coupled intervals)", flush=True)
                if (r, k) not in best or res["loop_s"] < best[(r, k)]["loop_s"]:
                    best[(r, k)] = res

    print(f"\n{'r_out m':>8}{'grains':>9}{'ranks':>6}{'h per sim s':>12}{'dem':>7}{'deposit':>8}"
          f"{'press':>7}{'drag':>6}{'start s':>8}{'peak MiB/rank':>15}")
    for (r, k), res in sorted(best.items()):
        per = res["loop_s"] / res["sim_s"] / 3600.0
        t = res["timers"]
        frac = {key: t.get(key, 0.0) / res["loop_s"] for key in ("dem_s", "deposit_s", "pressure_s", "drag_s")}
        print(f"{r:>8.3f}{res['n']:>9d}{k:>6d}{per:>12.3f}{frac['dem_s']:>7.2f}{frac['deposit_s']:>8.2f}"
              f"{frac['pressure_s']:>7.2f}{frac['drag_s']:>6.2f}{res['wall_s'] - res['loop_s']:>8.1f}"
              f"{max(res['peak_rss_mib']):>15.0f}")
    print("(h per sim s and the fractions: of the coupled intervals; start s: engine, packing and the "
          "first lists, paid once per run)")
    for r in args.radii:
        if (r, 1) in best and (r, 2) in best:
            print(f"speed-up 2 ranks / 1 rank at r_out {r} m: {best[(r, 1)]['loop_s'] / best[(r, 2)]['loop_s']:.2f}x "
                  f"(start included: {best[(r, 1)]['wall_s'] / best[(r, 2)]['wall_s']:.2f}x)")
    for k in args.ranks:
        pts = [(best[(r, k)]["n"], best[(r, k)]["loop_s"] / best[(r, k)]["sim_s"]) for r in args.radii if (r, k) in best]
        if len(pts) >= 2:
            ns, ts = zip(*pts)
            tail = fit_exponent(list(ns[-2:]), list(ts[-2:]))
            print(f"{k} rank(s): wall time per simulated second ~ N^{fit_exponent(list(ns), list(ts)):.2f} "
                  f"(two largest cells: N^{tail:.2f})")
    if args.json:
        Path(args.json).write_text(json.dumps({f"{r}_{k}": v for (r, k), v in best.items()}, indent=1))


if __name__ == "__main__":
    main()
