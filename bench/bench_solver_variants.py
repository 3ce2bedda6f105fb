"""Variants of the pressure solve's linear algebra, replayed on the Newton systems of a real
full-scale run (issue 11, thirteenth session: the solve is what keeps 2 ranks from 1.7x 1 rank;
docs/pressure.md, "What a full-scale interval's solve costs").

    .venv/bin/python bench/bench_solver_tolerance.py capture RUNS/cap --duration-s 0.02
    .venv/bin/python bench/bench_solver_variants.py RUNS/cap [--variants base gmres ...]

Each variant replays the captured intervals in order with a fresh PressureSolver (the pressure
chained from its own results, as the run does; serial) and prints the wall time per interval,
the V-cycles per interval, the AMG set-ups, and the largest pressure difference over all
intervals from a solve to 0.001 Pa (the paper cases' tolerance is 0.1 Pa). The variants are
set up here by replacing pieces of coupling.pressure for the replay only; none of them is the
product's:

  base            the solver as shipped (BiCGStab, one V-cycle of smoothed aggregation per
                  preconditioning, aggregates under strength theta = 0 kept, rebuilt when a
                  solve takes 12 V-cycles)
  gmres           right-preconditioned GMRES(30), one V-cycle per iteration (gmres_loop below),
                  the same stopping rules and error share as BiCGStab
  gmres-share0.5  the same, with 4x BiCGStab's share of tol_pa for the linear error estimate
  theta0.1        aggregation under symmetric strength theta = 0.1 (aggregates kept)
  fresh           an AMG set-up before every solve
  fresh-theta0.1  both
  drift8          rebuilt when a solve takes 8 V-cycles
  galerkin        the coarse operators recomputed from the current matrix with the kept
                  prolongators (scipy's products) before every solve
  wcycle          a W-cycle (two coarse visits per level) instead of the V-cycle
  sweeps2         two Gauss-Seidel sweeps before and two after the coarse correction on
                  every level (V(2,2)) instead of one (V(1,1))
  project8        each linear solve started from its Galerkin projection on the span of the
                  last 8 solutions (Fischer 1998's initial guess for a sequence of systems),
                  the Krylov solve then on the rest

The variants run one after another (not interleaved: the machine's speed drifts; repeat the
command to see the spread).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))       # bench_solver_tolerance: the capture and its replay

VARIANTS = ("base", "gmres", "gmres-share0.5", "theta0.1", "fresh", "fresh-theta0.1", "drift8", "galerkin",
            "wcycle", "sweeps2", "project8")


def gmres_loop(ops, b, rtol, maxiter, to_pa, error_tol_pa, first_tol_pa, restart=30):
    """Right-preconditioned GMRES(restart) on the system of ``ops`` (coupling.pressure.linalg's
    KrylovOps, serial), x0 = 0: classical Gram-Schmidt applied twice, Givens rotations, the
    iterate formed at every iteration for cg_loop's Pa stopping rules (the step's contraction
    the largest of the last two step ratios). Returns linalg.CGResult; iterations = V-cycles."""
    from coupling.pressure.linalg import CGResult
    x = np.zeros_like(b)
    bnorm = math.sqrt(ops.dot(b, b))
    if bnorm == 0.0:
        return CGResult(x, 0, True, 0.0, True, 0.0)
    m, n = restart, b.shape[0]
    V, Z, H = np.empty((m + 1, n)), np.empty((m, n)), np.zeros((m + 1, m))
    cs, sn = np.zeros(m), np.zeros(m)
    total, rel, prev, prev_ratio = 0, 1.0, math.inf, 0.0
    r, beta = b, bnorm
    while True:
        V[0] = r / beta
        g = np.zeros(m + 1)
        g[0] = beta
        y_prev = np.zeros(0)
        for k in range(m):
            total += 1
            Z[k] = ops.precondition(V[k])
            w = ops.matvec(Z[k])
            h = V[:k + 1] @ w
            w -= h @ V[:k + 1]
            h2 = V[:k + 1] @ w
            w -= h2 @ V[:k + 1]
            h += h2
            hn = math.sqrt(ops.dot(w, w))
            col = np.append(h, hn)
            for i in range(k):
                t = cs[i] * col[i] + sn[i] * col[i + 1]
                col[i + 1] = -sn[i] * col[i] + cs[i] * col[i + 1]
                col[i] = t
            d = math.hypot(col[k], col[k + 1])
            cs[k], sn[k] = (col[k] / d, col[k + 1] / d) if d > 0.0 else (1.0, 0.0)
            col[k], col[k + 1] = d, 0.0
            H[:k + 2, k] = col
            g[k + 1] = -sn[k] * g[k]
            g[k] = cs[k] * g[k]
            rel = abs(g[k + 1]) / bnorm
            y = np.zeros(k + 1)
            for i in range(k, -1, -1):
                y[i] = (g[i] - float(H[i, i + 1:k + 1] @ y[i + 1:])) / H[i, i]
            dy = y.copy()
            dy[:k] -= y_prev
            dx = dy @ Z[:k + 1]
            y_prev = y
            inc = ops.amax(np.abs(dx * to_pa))
            ratio = inc / prev if (total > 1 and prev > 0.0) else 0.5
            q = min(max(ratio, prev_ratio), 0.9)
            err = inc * q / (1.0 - q)
            x += dx
            if total == 1 and inc <= first_tol_pa:
                return CGResult(x, total, True, rel, True, err)
            if rel <= rtol or err <= error_tol_pa:
                return CGResult(x, total, True, rel, False, err)
            if total >= maxiter:
                return CGResult(x, total, False, rel, False, math.inf)
            prev, prev_ratio = inc, (ratio if total > 1 else 0.0)
            if hn == 0.0:
                return CGResult(x, total, True, rel, False, 0.0)
            V[k + 1] = w / hn
        r = b - ops.matvec(x)
        beta = math.sqrt(ops.dot(r, r))
        if beta == 0.0:
            return CGResult(x, total, True, 0.0, False, 0.0)


def mg_cycle(ml, lvl, x, b, sweeps=1, visits=1):
    """One multigrid cycle of the hierarchy on level ``lvl``, in place on x: linalg.vcycle with
    ``sweeps`` forward sweeps before the coarse correction and backward after, and ``visits``
    visits of each coarse level (1: a V-cycle, 2: a W-cycle). bench_vcycle_rate.py uses it too."""
    level = ml.levels[lvl]
    for _ in range(sweeps):
        level.smoother.forward(level.A, x, b)
    cb = level.R @ (b - level.A @ x)
    if lvl == len(ml.levels) - 2:
        cx = ml.coarse_solver(ml.levels[-1].A, cb)
    else:
        cx = np.zeros_like(cb)
        for _ in range(visits):
            mg_cycle(ml, lvl + 1, cx, cb, sweeps, visits)
    x += level.P @ cx
    for _ in range(sweeps):
        level.smoother.backward(level.A, x, b)


class TwoSweeps:
    """A level's smoother applied twice (V(2,2)); backward after forward stays symmetric."""

    def __init__(self, inner):
        self.inner = inner

    def forward(self, A, x, b):
        self.inner.forward(A, x, b)
        self.inner.forward(A, x, b)

    def backward(self, A, x, b):
        self.inner.backward(A, x, b)
        self.inner.backward(A, x, b)


def projected(inner, keep=8):
    """A Krylov solve (bicgstab's signature) started from the Galerkin projection of A x = b on
    the span X of the last ``keep`` solutions: x0 = X (X^T A X)^-1 X^T b, then the solve of the
    rest A y = b - A x0 and x = x0 + y. The stopping rules see only y."""
    from coupling.pressure.linalg import CGResult
    history: list = []

    def krylov(A, b, ml, rtol, maxiter, to_pa, etol, ftol):
        if history:
            X = np.array(history).T
            W = A @ X
            c = np.linalg.solve(X.T @ W, X.T @ b)
            res = inner(A, b - W @ c, ml, rtol, maxiter, to_pa, etol, ftol)
            res = CGResult(X @ c + res[0], *res[1:])
        else:
            res = inner(A, b, ml, rtol, maxiter, to_pa, etol, ftol)
        history.append(res[0].copy())
        del history[:-keep]
        return res
    return krylov


def replay(case, grid, steps, variant: str, **settings):
    """(wall s per interval, V-cycles per interval, set-ups, pressures) of one variant, by
    bench_solver_tolerance's replay with the variant's pieces put in for its duration."""
    import pyamg

    import coupling.pressure.linalg as linalg
    import coupling.pressure.solver as solver_mod
    from bench_solver_tolerance import _replay_once

    saved = (solver_mod.bicgstab, linalg._aggregate, solver_mod.pcg, solver_mod.build_hierarchy)
    try:
        if "theta0.1" in variant:
            linalg._aggregate = lambda A: pyamg.aggregation.standard_aggregation(
                pyamg.strength.symmetric_strength_of_connection(A, 0.1))[0].tocsr()
        if variant.startswith("gmres"):
            def krylov(A, b, ml, rtol, maxiter, to_pa, etol, ftol):
                share = 4.0 if variant == "gmres-share0.5" else 1.0
                return gmres_loop(linalg.serial_ops(A, ml), b, rtol, maxiter, to_pa, share * etol, ftol)
            solver_mod.bicgstab = krylov
        elif variant == "galerkin":
            def krylov(A, b, ml, rtol, maxiter, to_pa, etol, ftol):
                ml.levels[0].A = A
                for k in range(len(ml.levels) - 1):
                    lv = ml.levels[k]
                    Ac = (lv.R @ lv.A @ lv.P).tocsr()
                    Ac.sort_indices()
                    ml.levels[k + 1].A = Ac
                if hasattr(ml.coarse_solver, "P"):
                    del ml.coarse_solver.P        # pyamg's pinv of the coarsest matrix
                return saved[0](A, b, ml, rtol, maxiter, to_pa, etol, ftol)
            solver_mod.bicgstab = krylov
        elif variant == "wcycle":
            def krylov(A, b, ml, rtol, maxiter, to_pa, etol, ftol):
                def precondition(r):
                    z = np.zeros_like(r)
                    mg_cycle(ml, 0, z, r, visits=2)
                    return z
                ops = linalg.serial_ops(A, ml)._replace(precondition=precondition)
                return linalg.bicgstab_loop(ops, b, rtol, maxiter, to_pa, etol, ftol)
            solver_mod.bicgstab = krylov
        elif variant == "project8":
            solver_mod.bicgstab, solver_mod.pcg = projected(saved[0]), projected(saved[2])
        if variant.startswith("fresh"):
            settings["amg_rebuild_diagonal_change"] = 1e-12

        def prepare(solver):
            if variant == "sweeps2":
                build = solver_mod.build_hierarchy

                def build_twice(A, aggregation=None):
                    ml = build(A, aggregation)
                    for level in ml.levels[:-1]:
                        level.smoother = TwoSweeps(level.smoother)
                    return ml
                solver_mod.build_hierarchy = build_twice
            if variant == "drift8":
                inner = solver._linear_solve

                def linear_solve(*args, **kw):
                    out = inner(*args, **kw)
                    if out[1] >= 8:
                        solver._rebuild_next = True
                    return out
                solver._linear_solve = linear_solve

        wall, _, cycles, builds, P = _replay_once(case, grid, steps, settings, prepare)
        n = steps["dt"].size
        return wall / n, cycles / n, builds, P
    finally:
        solver_mod.bicgstab, linalg._aggregate, solver_mod.pcg, solver_mod.build_hierarchy = saved


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dir", help="a folder made by bench_solver_tolerance.py capture")
    ap.add_argument("--case", default=str(ROOT / "cases" / "paper_2p34kPa"))
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS)
    args = ap.parse_args()
    from bench_solver_tolerance import load_captured

    case, grid, steps = load_captured(args.case, args.dir)
    ref = replay(case, grid, steps, "base", tol_pa=0.001)[3]
    print(f"{steps['dt'].size} intervals of {args.dir}; error against a 0.001 Pa solve")
    print(f"{'variant':16s} {'ms/interval':>11s} {'V-cycles':>9s} {'set-ups':>8s} {'error Pa':>9s}")
    for v in args.variants:
        wall, cycles, builds, P = replay(case, grid, steps, v)
        print(f"{v:16s} {wall * 1e3:11.1f} {cycles:9.2f} {builds:8d} {float(np.max(np.abs(P - ref))):9.4f}")


if __name__ == "__main__":
    main()
