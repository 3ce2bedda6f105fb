"""Cost of fix plate_friction (with its per-atom stress) on a ~40 000-grain 2D packing.

Runs the same packing with and without the fix in one process, the modes interleaved
several times (best of each taken: the machine is shared), and prints steps per second
and the ratio. The fix's keyword ``every N`` refreshes the per-atom stress every N steps;
the per-atom virial tally in the pair style is most of the fix's cost. The packing
is a square lattice of polydisperse discs (diameters 1.00-1.04 mm at 1 mm spacing, so
every grain has its 4 neighbours in contact), gently pulled toward the centre.

    .venv/bin/python bench/bench_plate_friction.py [--side 200] [--steps 1000] [--repeats 3]
                                                   [--every 1 2 4]
Target (issue 2): the fix costs at most 30% extra.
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


def time_run(lmp, steps: int) -> float:
    t0 = time.perf_counter()
    lmp.command(f"run {steps} pre no post no")
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--side", type=int, default=200, help="grains per side (200 -> 40 000)")
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--gamma", type=float, default=0.25, help="plate friction coefficient")
    ap.add_argument("--every", type=int, nargs="+", default=[1, 2, 4],
                    help="stress refresh intervals of the fix to time")
    args = ap.parse_args()
    x, y, r = build(args.side)
    tmp = Path(tempfile.mkdtemp())
    half = 0.5 * args.side * 1e-3 + 5e-3
    modes = {"plain LIGGGHTS": None}
    for k in args.every:
        modes[f"plate_friction every {k}"] = k
    times: dict[str, list[float]] = {m: [] for m in modes}
    with open_scene(tmp, x, y, r, box=(-half, half, -half, half), kn_N_per_m=1000.0,
                    gamman_per_s=2e4, dt_s=5e-6) as lmp:
        n = lmp.natoms

        def set_drag():
            f = lmp.external_forces("drag")
            ids = lmp.id - 1
            f[:, :] = 0.0
            f[:, 0] = -1e-4 * x[ids]
            f[:, 1] = -1e-4 * y[ids]

        set_drag()
        lmp.command("thermo_style custom step atoms")  # the layer script prints f_fric
        lmp.command("unfix fric")
        lmp.command("run 200")                          # warm-up, builds lists
        for _ in range(args.repeats):
            for mode, every in modes.items():
                if every is not None:
                    lmp.commands("unfix integ\nunfix e2d\n"
                                 f"fix fric mobile plate_friction gamma {args.gamma} lambda 1.0 gap 0.001 every {every}\n"
                                 "fix integ mobile nve/sphere\nfix e2d all enforce2d")
                lmp.command("run 0")                   # re-init with the new fix list
                set_drag()
                times[mode].append(time_run(lmp, args.steps))
                if every is not None:
                    lmp.command("unfix fric")
    base = min(times["plain LIGGGHTS"])
    print(f"grains: {n}, steps per run: {args.steps}, repeats: {args.repeats} (best of each)")
    print(f"{'run':<28}{'wall s':>10}{'grain-steps/s':>16}{'steps/s':>10}{'ratio':>8}")
    for mode, t in times.items():
        rate = n * args.steps / min(t)
        print(f"{mode:<28}{min(t):>10.3f}{rate:>16.3e}{rate / n:>10.1f}{min(t) / base:>8.3f}")
    print("target (issue 2): ratio <= 1.30")


if __name__ == "__main__":
    main()
