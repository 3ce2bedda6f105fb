"""Cost of fix plate_friction (with its per-atom stress) on a ~40 000-grain 2D packing.

Runs the same packing, steps and drag in one process, side by side:

  plain LIGGGHTS            pair_style gran, no fix plate_friction
  default every N           pair_style gran and the fix's default: its own ``compute
                            stress/atom ... pair`` (the pair style tallies the per-atom
                            virial on every step with a fresh stress)
  stress own every N        pair_style gran, keyword ``stress own``: the fix accumulates the
                            contact virial itself in a pass over the pair style's neighbour list
  pair every N              pair_style gran/heleshaw (the project's input script since the
                            eleventh session) and the fix's default: the pair style's own loop
                            tallies the in-plane contact stress the fix reads, no per-atom virial
  gran/heleshaw, no fix     pair_style gran/heleshaw alone: how much of the difference is its
                            loop against LIGGGHTS's, not the stress
  project's DEM every N     pair every N with fix nve instead of nve/sphere, as the project's
                            run integrates its torque-free frictionless grains (the same x, v)

the modes run back to back in each of several rounds (the median of the rounds' ratios is
the figure: the machine is shared, and its speed drifts from one round to the next), each run
from the same saved state (positions, velocities, spins by atom ID), and prints steps per
second and the ratio to plain LIGGGHTS. With the default gamma = 0 the fix does all its work
(stress, bound, stick/slide test) but exerts no force, so every mode takes plain LIGGGHTS's
steps with its contacts: the ratio is the cost of the fix alone (with gamma > 0 the held
grains keep more contacts than the plain run's, and the ratio mixes that in). The fix's
keyword ``every N`` refreshes the per-atom stress every N steps; ``--no-refresh`` times the
friction loop without any stress. Measured (40 000 grains, 500 steps, 9 rounds, every 1, CPU
time, seventh session): plain 1.00 : default 1.17 : stress own 1.39 : friction loop alone
1.06-1.08; the default was 1.23-1.24 before the loop took two grains per packed division
(plate_friction_law.h) and 1.33 before it read the pair style's per-atom virial directly. The
default minus the friction loop (about 0.10) is the pair style's per-atom virial tally, which
pair_style gran/heleshaw replaces by two sums in its own loop (README's performance table for
the eleventh session's figures). The packing
is a square lattice of polydisperse discs (diameters 1.00-1.04 mm at 1 mm spacing, so every
grain has its 4 neighbours in contact), gently pulled toward the centre.

    .venv/bin/python bench/bench_plate_friction.py [--side 200] [--steps 500] [--repeats 9]
                                                   [--every 1 4] [--stress default own pair]
                                                   [--no-refresh] [--gamma 0]
Targets: issue 2, the default at every 1 costs at most 30 % extra; issue 11, at most 15 %.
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


def save_state(lmp) -> dict[str, np.ndarray]:
    """Positions, velocities and spins by atom ID (copies)."""
    order = np.argsort(lmp.id)
    return {k: np.array(lmp.atom_array(k)[order]) for k in ("x", "v", "omega")}


def restore_state(lmp, state: dict[str, np.ndarray]) -> None:
    """Put every grain back where save_state found it (local order may have changed: the
    layer script sorts atoms every 1000 steps)."""
    ids = lmp.id - 1
    for k, a in state.items():
        lmp.atom_array(k)[:, :] = a[ids]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--side", type=int, default=200, help="grains per side (200 -> 40 000)")
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--repeats", type=int, default=9,
                    help="rounds; each runs every mode once, back to back")
    ap.add_argument("--gamma", type=float, default=0.0,
                    help="plate friction coefficient (default 0: the fix does all its work but "
                         "the trajectory is plain LIGGGHTS's, so the ratio is the fix's cost alone)")
    ap.add_argument("--every", type=int, nargs="+", default=[1],
                    help="stress refresh intervals of the fix to time")
    ap.add_argument("--stress", nargs="+", default=["default", "own", "pair"],
                    help="stress sources to time: default (compute stress/atom), own (the fix's "
                         "own pass), pair (pair_style gran/heleshaw's own loop)")
    ap.add_argument("--no-refresh", action="store_true",
                    help="also time the fix that never refreshes its stress (the friction loop alone)")
    args = ap.parse_args()
    x, y, r = build(args.side)
    tmp = Path(tempfile.mkdtemp())
    half = 0.5 * args.side * 1e-3 + 5e-3
    # mode -> (every or None: no fix, keyword stress, pair style, integrator, fix enforce2d):
    # plain LIGGGHTS is a standard 2D script (with fix enforce2d, as LIGGGHTS's 2D examples
    # have it); the project's DEM leaves it out, as its layer script has since the thirteenth
    # session (every force in-plane: it zeroes what is already zero); the other modes keep it,
    # so that their ratios compare with the earlier sessions' figures
    modes: dict[str, tuple[int | None, str, str, str, bool]] = {
        "plain LIGGGHTS": (None, "", "gran", "nve/sphere", True)}
    for k in args.every:
        for st in args.stress:
            modes[f"{st} every {k}"] = (k, f" stress {st}" if st == "own" else "",
                                        "gran/heleshaw" if st == "pair" else "gran", "nve/sphere", True)
        if "pair" in args.stress:
            modes[f"project's DEM every {k}"] = (k, "", "gran/heleshaw", "nve", False)
    if args.no_refresh:
        modes["no refresh (friction loop)"] = (1000000, "", "gran", "nve/sphere", True)
    if "pair" in args.stress:
        modes["gran/heleshaw, no fix"] = (None, "", "gran/heleshaw", "nve/sphere", True)
    times: dict[str, list[tuple[float, float]]] = {m: [] for m in modes}
    with open_scene(tmp, x, y, r, box=(-half, half, -half, half), kn_N_per_m=1000.0,
                    gamman_per_s=2e4, dt_s=5e-6, pair_style="gran") as lmp:
        n = lmp.natoms
        set_radial_pull(lmp, x, y)
        lmp.command("thermo_style custom step atoms")  # the layer script prints f_fric
        lmp.command("unfix fric")
        lmp.command("run 200")                          # warm-up: the grains come into contact
        # no spatial sort: it would reorder the atoms (and the sums of their forces) at
        # other steps of each run, and the runs' trajectories would part by round-off
        lmp.command("atom_modify sort 0 0.0")
        state = save_state(lmp)
        pair_now = "gran"
        e2d_now = False                                # the layer script has no fix enforce2d
        for _ in range(args.repeats):
            for mode, (every, stress, pair, integrator, e2d) in modes.items():
                if pair != pair_now:
                    lmp.commands(f"pair_style {pair} model hooke/stiffness tangential no_history\n"
                                 "pair_coeff * *")
                    pair_now = pair
                lmp.command("unfix integ")
                if e2d_now:
                    lmp.command("unfix e2d")
                if every is not None:
                    lmp.command(f"fix fric mobile plate_friction gamma {args.gamma} lambda 1.0 gap 0.001 "
                                f"every {every}{stress}")
                lmp.command(f"fix integ mobile {integrator}")
                if e2d:
                    lmp.command("fix e2d all enforce2d")
                e2d_now = e2d
                restore_state(lmp, state)              # every mode runs the same steps
                lmp.command("run 0")                   # re-init with the new fix list, new lists
                set_radial_pull(lmp, x, y)
                times[mode].append(time_run(lmp, args.steps))
                if every is not None:
                    lmp.command("unfix fric")          # deletes the default's compute too
    wall = {m: min(t[0] for t in ts) for m, ts in times.items()}
    cpu = {m: min(t[1] for t in ts) for m, ts in times.items()}
    # the ratio of each round (the modes run back to back, so a slow spell of the shared
    # machine that spans a round cancels), and its median over the rounds: steadier than
    # the ratio of the best times when the machine's speed drifts between rounds
    rounds = {m: [a[1] / b[1] for a, b in zip(ts, times["plain LIGGGHTS"])] for m, ts in times.items()}
    median = {m: float(np.median(v)) for m, v in rounds.items()}
    print(f"grains: {n}, steps per run: {args.steps}, rounds: {args.repeats}, "
          f"plate friction gamma {args.gamma}")
    print(f"{'run':<32}{'wall s':>9}{'cpu s':>9}{'grain-steps/s':>15}{'ratio wall':>12}{'ratio cpu':>11}"
          f"{'median':>9}{'rounds min-max':>17}")
    for mode in times:
        rate = n * args.steps / cpu[mode]
        print(f"{mode:<32}{wall[mode]:>9.3f}{cpu[mode]:>9.3f}{rate:>15.3e}"
              f"{wall[mode] / wall['plain LIGGGHTS']:>12.3f}{cpu[mode] / cpu['plain LIGGGHTS']:>11.3f}"
              f"{median[mode]:>9.3f}{min(rounds[mode]):>9.3f}-{max(rounds[mode]):.3f}")
    print("(wall s, cpu s: best of the rounds; ratio wall, ratio cpu: of the best times; median: "
          "of the rounds' cpu ratios)")
    print(f"median cpu ratios ({' : '.join(times)}) = "
          + " : ".join(f"{median[m]:.3f}" for m in times))
    print("target (issue 11): the fix with its stress every step at most 1.15x plain LIGGGHTS")


if __name__ == "__main__":
    main()
