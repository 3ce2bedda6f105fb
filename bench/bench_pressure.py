"""Benchmark of the gas-pressure solver and the grain/grid exchange (issue 3).

Not a test: prints tables. Three parts:

A. Solver cost versus grid size at the paper's resolution (h = 1 mm; the cell radius grows):
   about 1e4, 5e4, 2e5 and 8e5 grid cells. For each: the steady solve (with AMG setup), then
   coupling intervals of dt = 1e-4 s with a moving bed re-deposited every interval, in two
   phases: "switch-on" (the first intervals after the inlet opens, a fast pressure front) and
   "developed" (starting from the steady state). Mean wall and CPU time per interval, Newton
   and CG iterations, AMG rebuilds; fitted growth exponent time ~ N^p.
B. Exchange cost versus grain count (1e4 ... 2e5 grains on a 524 x 524 grid of 1 mm cells):
   exact overlaps, deposit and drag; fitted exponent.
C. One coupling interval at full scale (452 x 452 cells, ~150 000 grains): overlaps + deposit +
   pressure step + drag, against the DEM time of the interval (20 steps x 150 000 grains at
   8.4 M grain-steps/s = 0.36 s, DESIGN.md).
D. Accuracy of the steady radial flow at the paper's cell (r_in = 3 mm, r_out = 0.225 m) for
   h = 1 and 0.5 mm: what the circle representation costs at the production resolution.

Grains: a jittered square lattice of discs, mean diameter 1 mm (diameters 0.85-1.15 mm), 2D
solid fraction about 0.75, moving radially outwards at 1 cm/s near the inlet (decaying over
2 cm), i.e. the speeds of the paper. The machine is shared: wall times depend on its load,
which is printed; CPU time of this process is printed beside them.

Run:  python3 bench/bench_pressure.py            (about 3-5 minutes here)
      python3 bench/bench_pressure.py --quick    (smaller sizes, under a minute)
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from coupling import exchange  # noqa: E402
from coupling.grid import CellGrid  # noqa: E402
from coupling.pressure import GasParams, PressureSolver, SolverParams  # noqa: E402

H = 1e-3
R_IN = 3e-3
DT = 1e-4
DEM_BUDGET_S = 20 * 150_000 / 8.4e6


def bed(r_out, n_target=None, seed=0):
    """Jittered lattice of discs filling r_in < r < r_out (or the smallest annulus holding
    about ``n_target`` grains)."""
    rng = np.random.default_rng(seed)
    rm = 0.5e-3
    s = math.sqrt(math.pi * rm * rm / 0.75)
    if n_target is not None:
        r_out = math.sqrt(n_target * s * s / math.pi + R_IN ** 2)
    xs = np.arange(-r_out, r_out, s)
    X, Y = np.meshgrid(xs, xs)
    X = X.ravel() + rng.uniform(-0.05, 0.05, X.size) * s
    Y = Y.ravel() + rng.uniform(-0.05, 0.05, Y.size) * s
    rad = rng.uniform(0.85, 1.15, X.size) * rm
    rr = np.hypot(X, Y)
    keep = (rr - rad > R_IN) & (rr + rad < r_out)
    return X[keep], Y[keep], rad[keep]


def velocity(x, y):
    r = np.hypot(x, y)
    v = 0.01 * np.exp(-(r - R_IN) / 0.02)
    return v * x / r, v * y / r


def fit_exponent(n, t):
    return float(np.polyfit(np.log(n), np.log(t), 1)[0])


def timed(fn, *a, **k):
    w, c = time.perf_counter(), time.process_time()
    out = fn(*a, **k)
    return out, time.perf_counter() - w, time.process_time() - c


def run_intervals(solver, grid, x, y, r, P, steps, measure_exchange=False):
    rows = []
    for _ in range(steps):
        vx, vy = velocity(x, y)
        x = x + vx * DT
        y = y + vy * DT
        ov, tw_o, tc_o = timed(exchange.grain_overlaps, grid, x, y, r)
        (rho, ux, uy), tw_d, tc_d = timed(exchange.deposit, grid, x, y, r, vx, vy, overlaps=ov)
        P, tw_s, tc_s = timed(solver.step, P, rho, ux, uy, DT)
        st = solver.stats
        (fx, fy), tw_f, tc_f = timed(exchange.drag_forces, grid, P, rho, x, y, r, 1e-3, overlaps=ov)
        rows.append(dict(solve_w=tw_s, solve_c=tc_s, newton=st.newton_iterations,
                         cg=st.total_linear_iterations, rebuilt=st.hierarchy_rebuilt,
                         setup=st.setup_time_s, exch_w=tw_o + tw_d + tw_f, exch_c=tc_o + tc_d + tc_f,
                         ov_w=tw_o, dep_w=tw_d, drag_w=tw_f, imb=abs(st.mass_imbalance)))
    return P, x, y, rows


def summarise(rows, skip_first=False):
    rr = rows[1:] if skip_first else rows
    m = lambda k: float(np.mean([q[k] for q in rr]))
    return dict(solve_w=m("solve_w"), solve_c=m("solve_c"), newton=m("newton"), cg=m("cg"),
                rebuilds=sum(q["rebuilt"] for q in rows), exch_w=m("exch_w"), exch_c=m("exch_c"),
                ov_w=m("ov_w"), dep_w=m("dep_w"), drag_w=m("drag_w"), imb=max(q["imb"] for q in rows),
                total_w=m("solve_w") + m("exch_w"))


def part_a(radii, steps, sparams):
    print("\nA. Pressure solver versus grid size (h = 1 mm, dt = 1e-4 s, overpressure 2 kPa)")
    hdr = (f"{'cells':>8} {'unknowns':>9} {'grains':>7} | {'steady s':>8} {'setup s':>7} | "
           f"{'phase':>9} {'step wall s':>11} {'step cpu s':>10} {'Newton':>6} {'CG':>5} {'rebuilds':>8} {'imbalance':>9}")
    print(hdr)
    print("-" * len(hdr))
    res = []
    for R in radii:
        grid = CellGrid(r_in_m=R_IN, r_out_m=R, h_m=H)
        x, y, r = bed(R)
        solver = PressureSolver(grid, GasParams(overpressure_pa=2000.0), sparams)
        vx, vy = velocity(x, y)
        rho, ux, uy = exchange.deposit(grid, x, y, r, vx, vy)
        P0, tw_st, _ = timed(solver.steady, rho)
        setup = solver.stats.setup_time_s
        # switch-on: the inlet opens on air at rest (a fresh solver: no hierarchy yet)
        solver = PressureSolver(grid, GasParams(overpressure_pa=2000.0), sparams)
        _, _, _, rows_on = run_intervals(solver, grid, x, y, r, solver.initial_pressure(), steps)
        on = summarise(rows_on, skip_first=True)
        # developed: from the steady state, hierarchy reused
        _, _, _, rows_dev = run_intervals(solver, grid, x, y, r, P0, steps)
        dev = summarise(rows_dev)
        cells = grid.n * grid.n
        for name, s in (("switch-on", on), ("developed", dev)):
            lead = (f"{cells:>8d} {solver.geometry.n_unknowns:>9d} {x.size:>7d} | {tw_st:>8.3f} {setup:>7.3f} |"
                    if name == "switch-on" else " " * 27 + "|" + " " * 17 + "|")
            print(f"{lead} {name:>9} {s['solve_w']:>11.4f} {s['solve_c']:>10.4f} {s['newton']:>6.2f} "
                  f"{s['cg']:>5.1f} {s['rebuilds']:>8d} {s['imb']:>9.1e}")
        res.append((cells, solver.geometry.n_unknowns, on, dev, tw_st, setup))
        sys.stdout.flush()
    n = np.array([q[1] for q in res], float)
    for key, label in (("developed", 3), ("switch-on", 2)):
        t = np.array([q[label]["solve_c"] for q in res])
        tw = np.array([q[label]["solve_w"] for q in res])
        print(f"growth exponent of the step time vs unknowns ({key}): cpu N^{fit_exponent(n, t):.2f}, "
              f"wall N^{fit_exponent(n, tw):.2f}")
    print(f"growth exponent of the AMG setup vs unknowns: N^{fit_exponent(n, np.array([q[5] for q in res])):.2f}")
    return res


def part_b(counts):
    print("\nB. Grain/grid exchange versus grain count (h = 1 mm; 524 x 524 grid, r_out = 0.26 m, so "
          "that 2e5 grains at solid fraction 0.75 fit)")
    grid = CellGrid(r_in_m=R_IN, r_out_m=0.26, h_m=H)
    hdr = f"{'grains':>7} | {'overlaps s':>10} {'deposit s':>9} {'drag s':>7} {'total s':>8} {'total cpu s':>11} | {'area error':>10}"
    print(hdr)
    print("-" * len(hdr))
    X, Yy = grid.centres()
    P = 101325.0 + 2000.0 * np.exp(-np.hypot(X, Yy) / 0.05)
    tot = []
    ns = []
    for n in counts:
        x, y, r = bed(None, n_target=n)
        vx, vy = velocity(x, y)
        best = None
        for _ in range(3):
            ov, t_o, c_o = timed(exchange.grain_overlaps, grid, x, y, r)
            (rho, _, _), t_d, c_d = timed(exchange.deposit, grid, x, y, r, vx, vy, overlaps=ov)
            _, t_f, c_f = timed(exchange.drag_forces, grid, P, rho, x, y, r, 1e-3, overlaps=ov)
            cand = (t_o + t_d + t_f, t_o, t_d, t_f, c_o + c_d + c_f)
            best = cand if best is None or cand[0] < best[0] else best
        err = abs(rho.sum() * grid.cell_area_m2 / np.sum(np.pi * r * r) - 1.0)
        print(f"{x.size:>7d} | {best[1]:>10.4f} {best[2]:>9.4f} {best[3]:>7.4f} {best[0]:>8.4f} {best[4]:>11.4f} | {err:>10.1e}")
        tot.append(best[0])
        ns.append(x.size)
        sys.stdout.flush()
    print(f"growth exponent of the exchange time vs grains: N^{fit_exponent(np.array(ns, float), np.array(tot)):.2f}"
          " (best of 3 runs each)")


def part_c(steps, sparams):
    print("\nC. One coupling interval at full scale (452 x 452 cells, h = 1 mm, dt = 1e-4 s)")
    grid = CellGrid(r_in_m=R_IN, r_out_m=0.225, h_m=H)
    x, y, r = bed(0.225)
    solver = PressureSolver(grid, GasParams(overpressure_pa=2000.0), sparams)
    _, _, _, rows_on = run_intervals(solver, grid, x, y, r, solver.initial_pressure(), steps)
    vx, vy = velocity(x, y)
    rho, _, _ = exchange.deposit(grid, x, y, r, vx, vy)
    P0 = solver.steady(rho)
    _, _, _, rows_dev = run_intervals(solver, grid, x, y, r, P0, steps)
    print(f"grains {x.size}, unknowns {solver.geometry.n_unknowns}; DEM time of the interval "
          f"(20 steps x 150 000 grains at 8.4 M grain-steps/s): {DEM_BUDGET_S:.3f} s")
    hdr = (f"{'phase':>9} | {'overlaps':>8} {'deposit':>7} {'solve':>7} {'drag':>7} | {'total wall':>10} "
           f"{'total cpu':>9} {'/ DEM':>6} | {'Newton':>6} {'CG':>5} {'max wall':>8}")
    print(hdr)
    print("-" * len(hdr))
    for name, rows, skip in (("switch-on", rows_on, True), ("developed", rows_dev, False)):
        s = summarise(rows, skip_first=skip)
        tot_c = s["solve_c"] + s["exch_c"]
        mx = max(q["solve_w"] + q["exch_w"] for q in (rows[1:] if skip else rows))
        print(f"{name:>9} | {s['ov_w']:>8.4f} {s['dep_w']:>7.4f} {s['solve_w']:>7.4f} {s['drag_w']:>7.4f} | "
              f"{s['total_w']:>10.4f} {tot_c:>9.4f} {s['total_w'] / DEM_BUDGET_S:>6.2f} | {s['newton']:>6.2f} "
              f"{s['cg']:>5.1f} {mx:>8.4f}")
    first = rows_on[0]
    print(f"first interval after switch-on (includes the AMG setup {first['setup']:.3f} s): "
          f"{first['solve_w'] + first['exch_w']:.3f} s wall")


def part_d():
    print("\nD. Accuracy at the paper's cell: steady radial flow in a uniform bed (rho_2d = 0.75), 2 kPa")
    from coupling.pressure import permeability_from_solid_fraction_2d
    from coupling.geometry import domain_area_fraction
    prm = GasParams(overpressure_pa=2000.0)
    hdr = f"{'h mm':>5} | {'max err/dP':>10} {'rms err/dP':>10} | {'flow err in':>11} {'flow err out':>12} | {'P(r_out/2)-Patm':>15} {'exact':>8}"
    print(hdr)
    print("-" * len(hdr))
    for h in (1e-3, 0.5e-3):
        grid = CellGrid(r_in_m=R_IN, r_out_m=0.225, h_m=h)
        solver = PressureSolver(grid, prm, SolverParams(tol_pa=1e-6, linear_rtol=1e-10))
        P = solver.steady(0.75 * domain_area_fraction(grid))
        act = solver.geometry.active
        r = np.where(act, grid.radius(), R_IN)
        L = math.log(0.225 / R_IN)
        q = lambda rr: prm.p_inlet_pa ** 2 + (prm.p_atm_pa ** 2 - prm.p_inlet_pa ** 2) * np.log(rr / R_IN) / L
        e = np.abs(P - np.sqrt(q(r)))[act] / prm.overpressure_pa
        k = float(permeability_from_solid_fraction_2d(0.75, prm.bead_radius_m))
        flow = math.pi * k * prm.gap_m * (prm.p_inlet_pa ** 2 - prm.p_atm_pa ** 2) / (prm.viscosity_pa_s * L * prm.p_atm_pa)
        f = solver.stats.flux
        mid = solver.pressure_at_radius(P, 0.1125) - prm.p_atm_pa
        print(f"{h * 1e3:>5.2f} | {e.max():>10.2e} {math.sqrt(np.mean(e ** 2)):>10.2e} | {f.inlet_m3_s / flow - 1:>11.2e} "
              f"{f.rim_m3_s / flow - 1:>12.2e} | {mid:>15.3f} {math.sqrt(q(np.array(0.1125))) - prm.p_atm_pa:>8.3f}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="smaller sizes and fewer intervals")
    ap.add_argument("--steps", type=int, default=None, help="coupling intervals per phase")
    ap.add_argument("--tol-pa", type=float, default=None, help="SolverParams.tol_pa (default: the default)")
    ap.add_argument("--part", default="ABCD", help="which parts to run, e.g. AC")
    args = ap.parse_args()
    sparams = SolverParams() if args.tol_pa is None else SolverParams(tol_pa=args.tol_pa)
    steps = args.steps or (8 if args.quick else 20)
    print(f"bench_pressure: {time.strftime('%Y-%m-%d %H:%M')}, load average {os.getloadavg()[0]:.2f} "
          f"on {os.cpu_count()} cores, tol_pa={sparams.tol_pa}, linear_rtol={sparams.linear_rtol}, "
          f"{steps} intervals per phase; OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}")
    if "A" in args.part:
        part_a((0.05, 0.11) if args.quick else (0.05, 0.11, 0.225, 0.45), steps, sparams)
    if "B" in args.part:
        part_b((10_000, 50_000) if args.quick else (10_000, 20_000, 50_000, 100_000, 200_000))
    if "C" in args.part:
        part_c(steps, sparams)
    if "D" in args.part:
        part_d()
    print(f"\nload average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
