"""How fast one V-cycle of the pressure solve's AMG hierarchy converges on a full-scale system,
and on the same grid with a uniform bed (issue 11, fourteenth session: is the solve's cost set by
the layer's coefficients or by the hierarchy?).

    .venv/bin/python bench/bench_solver_tolerance.py capture RUNS/cap --duration-s 0.02
    .venv/bin/python bench/bench_vcycle_rate.py RUNS/cap

The captured run's first intervals are replayed by the shipped solver; the symmetric part of
the Jacobian of the third interval's first Newton iteration (what the AMG set-up is built
from) and its right-hand side are taken, and a uniform bed's (every cell at the bed's median
solid fraction, no solid motion) is formed on the same grid. For each hierarchy the
stationary iteration x <- x + V(b - A x) runs 14 cycles from x = 0 and prints the asymptotic
residual contraction per cycle (the geometric mean over cycles 5-14), the wall time per cycle
(the residual and its norm included, the same for every row), and the time per decimal digit
of residual reduction (ms / -log10(rate)), the figure that compares hierarchies:

  shipped          the solver's smoothed-aggregation hierarchy (coupling/pressure/linalg.py):
                   one forward Gauss-Seidel sweep before the coarse correction, one backward
                   after (V(1,1))
  shipped V(2,2)   the same hierarchy, two sweeps before and two after
  SA energy        pyamg's smoothed aggregation with energy-minimising prolongators
  SA naive         pyamg's smoothed aggregation with naive aggregation (larger stencils)
  RS classical     pyamg's Ruge-Stueben hierarchy (classical strength, direct interpolation)

All with the project's Gauss-Seidel sweeps (coupling/pressure/_gs.c) and the dense coarsest
solve. Serial; one run (the times drift with the machine by 10-20 %, the rates do not).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))


def systems(case, grid, steps):
    """[(label, A, b)]: the captured system and the uniform bed's."""
    import coupling.pressure.solver as solver_mod
    from coupling.pressure import PressureSolver

    caught = []
    inner = solver_mod.PressureSolver._linear_solve

    def spy(self, J, diag, b, stats, to_pa, full_jacobian=None, symmetric=True):
        caught.append((full_jacobian().tocsr(), b.copy()))
        return inner(self, J, diag, b, stats, to_pa, full_jacobian, symmetric)

    solver_mod.PressureSolver._linear_solve = spy
    try:
        solver = PressureSolver(grid, case.gas_params(), case.solver)
        P = steps["p_in"][0]
        for k in range(min(3, steps["dt"].size)):
            P = solver.step(P, steps["rho"][k], steps["ux"][k], steps["uy"][k], float(steps["dt"][k]),
                            solid_fraction_old_2d=steps["rho_old"][k])
        out = [("captured interval (2 kPa run)", *caught[-1])]
        rho = steps["rho"][min(2, steps["dt"].size - 1)]
        act = solver.geometry.active
        bed = rho[act]
        uniform = np.full_like(rho, float(np.median(bed[bed > 0.5])))
        zero = np.zeros_like(rho)
        caught.clear()
        PressureSolver(grid, case.gas_params(), case.solver).step(steps["p_in"][0], uniform, zero, zero,
                                                                  float(steps["dt"][0]))
        out.append(("uniform bed, no motion", *caught[-1]))
        return out
    finally:
        solver_mod.PressureSolver._linear_solve = inner


def with_sweeps(ml):
    """ml's levels as CSR with the project's sweeps (pyamg's hierarchies come as BSR)."""
    from coupling.pressure.linalg import FINEST_CHAINS, GaussSeidel
    for k, level in enumerate(ml.levels[:-1]):
        level.A, level.P, level.R = level.A.tocsr(), level.P.tocsr(), level.R.tocsr()
        level.A.sort_indices()
        level.smoother = GaussSeidel(FINEST_CHAINS if k == 0 else 1)
    ml.levels[-1].A = ml.levels[-1].A.tocsr()
    return ml


def cycle(ml, sweeps: int):
    """The preconditioner z = V(r) with ``sweeps`` forward sweeps before and backward after
    (bench_solver_variants.mg_cycle)."""
    from bench_solver_variants import mg_cycle

    def apply(r):
        z = np.zeros_like(r)
        mg_cycle(ml, 0, z, r, sweeps)
        return z
    return apply


def rate(A, b, apply, cycles: int = 14, skip: int = 4) -> tuple[float, float]:
    """(asymptotic contraction per cycle, s per cycle) of x <- x + V(b - A x) from x = 0."""
    x = np.zeros_like(b)
    res = [float(np.linalg.norm(b))]
    t0 = time.perf_counter()
    for _ in range(cycles):
        x += apply(b - A @ x)
        res.append(float(np.linalg.norm(b - A @ x)))
    wall = (time.perf_counter() - t0) / cycles
    return (res[-1] / res[skip]) ** (1.0 / (cycles - skip)), wall


def main() -> None:
    import pyamg

    from bench_solver_tolerance import load_captured
    from coupling.pressure.linalg import build_hierarchy

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dir", help="a folder made by bench_solver_tolerance.py capture")
    ap.add_argument("--case", default=str(ROOT / "cases" / "paper_2p34kPa"))
    args = ap.parse_args()
    case, grid, steps = load_captured(args.case, args.dir)
    for label, A, b in systems(case, grid, steps):
        print(f"{label}: {A.shape[0]} unknowns")
        print(f"  {'hierarchy':16s} {'levels':>6s} {'op. cx':>6s} {'rate':>6s} {'ms/cycle':>8s} {'ms/digit':>8s}")
        ones = np.ones((A.shape[0], 1))
        rows = [("shipped", build_hierarchy(A), 1), ("shipped V(2,2)", None, 2),
                ("SA energy", with_sweeps(pyamg.smoothed_aggregation_solver(A, B=ones, smooth="energy",
                                                                             max_coarse=100)), 1),
                ("SA naive", with_sweeps(pyamg.smoothed_aggregation_solver(A, B=ones, aggregate="naive",
                                                                            max_coarse=100)), 1),
                ("RS classical", with_sweeps(pyamg.ruge_stuben_solver(A, max_coarse=100)), 1)]
        for name, ml, sweeps in rows:
            ml = rows[0][1] if ml is None else ml
            q, wall = rate(A, b, cycle(ml, sweeps))
            cx = sum(level.A.nnz for level in ml.levels) / A.nnz
            print(f"  {name:16s} {len(ml.levels):6d} {cx:6.2f} {q:6.3f} {wall * 1e3:8.2f} "
                  f"{wall * 1e3 / -math.log10(q):8.2f}")


if __name__ == "__main__":
    main()
