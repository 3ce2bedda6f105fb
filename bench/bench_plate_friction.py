"""Cost of fix plate_friction (with its per-atom stress) on a ~40 000-grain 2D packing.

Runs the same packing, steps and drag in one process, side by side:

  plain LIGGGHTS            no fix plate_friction
  default every N           the fix's default: its own ``compute stress/atom ... pair``
                            (the pair style tallies the per-atom virial on every step
                            with a fresh stress)
  stress own every N        keyword ``stress own``: the fix accumulates the contact virial
                            itself in a pass over the pair style's neighbour list

the modes interleaved several times (best of each taken: the machine is shared), and
prints steps per second and the ratio to plain LIGGGHTS. The fix's keyword ``every N``
refreshes the per-atom stress every N steps. Measured (40 000 grains, 1000 steps, every 1,
CPU time): plain 1.000 : default 1.438 : stress own 1.538. The packing is a square lattice of
polydisperse discs (diameters 1.00-1.04 mm at 1 mm spacing, so every grain has its 4
neighbours in contact), gently pulled toward the centre.

    .venv/bin/python bench/bench_plate_friction.py [--side 200] [--steps 1000] [--repeats 3]
                                                   [--every 1 4] [--no-own]
Target (issue 2): the fix (default, every 1) costs at most 30% extra.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "integration"))
from dem import open_scene  # noqa: E402


def build(side: int, seed: int = 7):
    rng = np.random.default_rng(seed)
    gx, gy = np.meshgrid(np.arange(side), np.arange(side))
    x = (gx.ravel() - (side - 1) / 2) * 1e-3
    y = (gy.ravel() - (side - 1) / 2) * 1e-3
    r = rng.uniform(0.50e-3, 0.52e-3, x.size)
    return x, y, r


def set_radial_pull(lmp, x, y, k_n_per_m: float = 1e-4) -> None:
    """The drag of the benchmark: a pull toward the centre, -k (x0, y0) per grain [N], with
    (x0, y0) the grain's starting position (by atom ID), into fix external 'drag'."""
    f = lmp.external_forces("drag")
    ids = lmp.id - 1
    f[:, :] = 0.0
    f[:, 0] = -k_n_per_m * x[ids]
    f[:, 1] = -k_n_per_m * y[ids]


def time_run(lmp, steps: int) -> tuple[float, float]:
    """Wall time and CPU time of this thread (LIGGGHTS runs in it): on a shared machine
    the CPU time is the steadier of the two."""
    t0, c0 = time.perf_counter(), time.thread_time()
    lmp.command(f"run {steps} pre no post no")
    return time.perf_counter() - t0, time.thread_time() - c0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--side", type=int, default=200, help="grains per side (200 -> 40 000)")
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--gamma", type=float, default=0.25, help="plate friction coefficient")
    ap.add_argument("--every", type=int, nargs="+", default=[1],
                    help="stress refresh intervals of the fix to time")
    ap.add_argument("--no-own", action="store_true",
                    help="skip the runs with keyword 'stress own' (the fix's own virial pass)")
    args = ap.parse_args()
    x, y, r = build(args.side)
    tmp = Path(tempfile.mkdtemp())
    half = 0.5 * args.side * 1e-3 + 5e-3
    modes: dict[str, tuple[int, str] | None] = {"plain LIGGGHTS": None}
    for k in args.every:
        modes[f"default every {k}"] = (k, "")
        if not args.no_own:
            modes[f"stress own every {k}"] = (k, " stress own")
    times: dict[str, list[tuple[float, float]]] = {m: [] for m in modes}
    with open_scene(tmp, x, y, r, box=(-half, half, -half, half), kn_N_per_m=1000.0,
                    gamman_per_s=2e4, dt_s=5e-6) as lmp:
        n = lmp.natoms

        def set_drag():
            set_radial_pull(lmp, x, y)

        set_drag()
        lmp.command("thermo_style custom step atoms")  # the layer script prints f_fric
        lmp.command("unfix fric")
        lmp.command("run 200")                          # warm-up, builds lists
        for _ in range(args.repeats):
            for mode, spec in modes.items():
                if spec is not None:
                    every, stress = spec
                    lmp.commands("unfix integ\nunfix e2d\n"
                                 f"fix fric mobile plate_friction gamma {args.gamma} lambda 1.0 gap 0.001 "
                                 f"every {every}{stress}\n"
                                 "fix integ mobile nve/sphere\nfix e2d all enforce2d")
                lmp.command("run 0")                   # re-init with the new fix list
                set_drag()
                times[mode].append(time_run(lmp, args.steps))
                if spec is not None:
                    lmp.command("unfix fric")          # deletes the default's compute too
    wall = {m: min(t[0] for t in ts) for m, ts in times.items()}
    cpu = {m: min(t[1] for t in ts) for m, ts in times.items()}
    print(f"grains: {n}, steps per run: {args.steps}, repeats: {args.repeats} (best of each), "
          f"plate friction gamma {args.gamma}")
    print(f"{'run':<32}{'wall s':>9}{'cpu s':>9}{'grain-steps/s':>15}{'ratio wall':>12}{'ratio cpu':>11}")
    for mode in times:
        rate = n * args.steps / cpu[mode]
        print(f"{mode:<32}{wall[mode]:>9.3f}{cpu[mode]:>9.3f}{rate:>15.3e}"
              f"{wall[mode] / wall['plain LIGGGHTS']:>12.3f}{cpu[mode] / cpu['plain LIGGGHTS']:>11.3f}")
    print(f"cpu ratios ({' : '.join(times)}) = "
          + " : ".join(f"{cpu[m] / cpu['plain LIGGGHTS']:.3f}" for m in times))
    print("target (issue 2): default every 1, ratio <= 1.30")


if __name__ == "__main__":
    main()
