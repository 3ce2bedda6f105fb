"""Diagnostic (issue 14): the gas pressure on a FROZEN packing, against a uniform bed.

The coupled 2 kPa run showed a mid-radius overpressure three times what a motionless bed
reaches. This script separates the two possible sources: the discretisation of the real
packing (deposit + smoothing on the 1 mm grid, grains fixed) and the compaction of the
moving grains (absent here). It advances the same PressureSolver with the same interval
(0.4 ms) and zero solid velocity, on (a) the packing's own solid-fraction field as the
driver deposits it and (b) a uniform bed of the packing's mean fraction, and prints the
mean overpressure on rings of radius r at the requested times.

    .venv/bin/python bench/diag_frozen_bed.py cases/paper_2p34kPa --overpressure-pa 2000
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from coupling.exchange import deposit_sums, fields_from_sums, smooth_sums  # noqa: E402
from coupling.grid import CellGrid  # noqa: E402
from coupling.pressure import PressureSolver  # noqa: E402
from coupling.run.case import load_case  # noqa: E402


def ring_means(grid, field, radii_m, width_m):
    x = grid.x0_m + (np.arange(grid.n) + 0.5) * grid.h_m
    X, Y = np.meshgrid(x, x)
    R = np.hypot(X, Y)
    return [float(field[np.abs(R - r) < 0.5 * width_m].mean()) for r in radii_m]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("case")
    ap.add_argument("--overpressure-pa", type=float, default=2000.0)
    ap.add_argument("--times-s", default="0.005,0.01,0.02,0.03,0.06")
    ap.add_argument("--interval-s", type=float, default=4e-4)
    args = ap.parse_args(argv)
    case = load_case(args.case, {"injection": {"overpressure_pa": args.overpressure_pa}})
    pk = np.load(case.packing_folder() / "packing.npz")
    x, y, r = pk["x_m"], pk["y_m"], pk["r_m"]
    nm = case.numerics
    grid = CellGrid(r_in_m=case.cell.r_in_m, r_out_m=case.cell.r_out_m, h_m=nm.cell_size_m,
                    margin_m=float(r.max()) + nm.smoothing_passes * nm.cell_size_m)
    sums = deposit_sums(grid, x, y, r, np.zeros_like(x), np.zeros_like(x))
    area, ax, ay = smooth_sums(grid, *sums, passes=nm.smoothing_passes)
    rho, _, _ = fields_from_sums(grid, area, ax, ay)
    R = np.hypot(*np.meshgrid(grid.x0_m + (np.arange(grid.n) + 0.5) * grid.h_m,
                              grid.x0_m + (np.arange(grid.n) + 0.5) * grid.h_m))
    inside = (R > case.cell.r_in_m + 2e-3) & (R < case.cell.r_out_m - 2e-3)
    uniform = np.where(R <= case.cell.r_out_m + 1e-3, float(rho[inside].mean()), 0.0)
    times = [float(t) for t in args.times_s.split(",")]
    radii = [0.02, 0.05, 0.08, 0.11, 0.15, 0.2]
    zero = np.zeros(grid.shape)
    print(f"# frozen bed, {x.size} grains, mean 2D fraction {rho[inside].mean():.4f}, "
          f"overpressure {args.overpressure_pa:g} Pa, interval {args.interval_s:g} s")
    print("# bed      t_s    " + "  ".join(f"dP(r={1e3 * rr:.0f}mm)" for rr in radii) + "  [Pa]")
    for name, field in (("packing", rho), ("uniform", uniform)):
        solver = PressureSolver(grid, case.gas_params(), case.solver)
        P = solver.initial_pressure()
        t = 0.0
        for t_out in times:
            while t < t_out - 1e-12:
                P = solver.step(P, field, zero, zero, args.interval_s)
                t += args.interval_s
            dp = [v - case.injection.p_atm_pa for v in ring_means(grid, P, radii, 2e-3)]
            print(f"{name:8s} {t:7.4f}  " + "  ".join(f"{v:12.1f}" for v in dp), flush=True)
        Ps = solver.steady(field)
        dp = [v - case.injection.p_atm_pa for v in ring_means(grid, Ps, radii, 2e-3)]
        print(f"{name:8s} steady   " + "  ".join(f"{v:12.1f}" for v in dp), flush=True)


if __name__ == "__main__":
    main()
