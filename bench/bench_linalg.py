"""The pressure solver's own CG + V-cycle against pyamg.krylov.cg with the same hierarchy as
preconditioner (issue 9: is the hand-written CG still worth it?), side by side in one run.

    .venv/bin/python bench/bench_linalg.py [--r-out-m 0.225] [--h-m 0.001] [--repeats 3]

The matrices and right-hand sides are those the Newton iteration of PressureSolver builds on
the full-scale grid (uniform 2D fraction 0.75, the first implicit interval after the valve
opens, and a steady solve), captured as the solver runs. Both CG variants run to the same
relative residual (SolverParams.linear_rtol) from x0 = 0; printed: wall time (best of the
repeats), iterations, and the largest difference of the two solutions in Pa.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import coupling  # noqa: E402,F401  (thread pins)
from coupling.grid import CellGrid  # noqa: E402
from coupling.pressure import GasParams, PressureSolver  # noqa: E402
from coupling.pressure.linalg import build_hierarchy, pcg  # noqa: E402


def capture(r_out_m: float, h_m: float):
    grid = CellGrid(r_in_m=0.003, r_out_m=r_out_m, h_m=h_m)
    solver = PressureSolver(grid, GasParams(overpressure_pa=2000.0))
    systems = []
    original = solver._linear_solve

    def spy(J, b, stats, to_pa):
        systems.append((J.copy(), b.copy(), np.array(to_pa, copy=True)))
        return original(J, b, stats, to_pa)

    solver._linear_solve = spy
    rho = np.full(grid.shape, 0.75)
    zero = np.zeros(grid.shape)
    P = solver.step(solver.initial_pressure(), rho, zero, zero, 4e-4)
    solver.steady(rho, pressure_guess_pa=P)
    return solver, systems


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--r-out-m", type=float, default=0.225)
    ap.add_argument("--h-m", type=float, default=0.001)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    import pyamg
    solver, systems = capture(args.r_out_m, args.h_m)
    rtol = solver.solver_params.linear_rtol
    print(f"grid {solver.grid.n}x{solver.grid.n}, {systems[0][0].shape[0]} unknowns, {len(systems)} linear systems "
          f"of the Newton iterations, rtol {rtol:g}")
    tot = {"own": 0.0, "pyamg": 0.0}
    for i, (J, b, to_pa) in enumerate(systems):
        ml = build_hierarchy(J)
        best = {"own": np.inf, "pyamg": np.inf}
        for _ in range(args.repeats):
            t = time.perf_counter()
            r1 = pcg(J, b, ml, rtol, 500, to_pa, 0.0, -1.0)        # residual rule only
            best["own"] = min(best["own"], time.perf_counter() - t)
            its = []
            t = time.perf_counter()
            x2, info = pyamg.krylov.cg(J, b, x0=np.zeros_like(b), tol=rtol, maxiter=500, M=ml.aspreconditioner(cycle="V"),
                                       callback=lambda xk: its.append(1))
            best["pyamg"] = min(best["pyamg"], time.perf_counter() - t)
        diff = float(np.max(np.abs((r1.x - x2) * to_pa)))
        tot["own"] += best["own"]
        tot["pyamg"] += best["pyamg"]
        print(f"  system {i}: own CG {1e3 * best['own']:7.1f} ms ({r1.iterations} it)   pyamg cg "
              f"{1e3 * best['pyamg']:7.1f} ms ({len(its)} it, info {info})   max |dx| {diff:.2e} Pa")
    print(f"total: own {tot['own']:.3f} s, pyamg {tot['pyamg']:.3f} s, ratio pyamg/own {tot['pyamg'] / tot['own']:.2f}")


if __name__ == "__main__":
    main()
