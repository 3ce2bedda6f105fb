"""Diagnostic (issue 14): what moves the layer, as profiles against radius and a gas budget.

For each snapshot of one or more run folders, on rings of the cell:
- dP: mean overpressure [Pa]; dP_frozen: the same solver on the frozen initial packing
  (bench/diag_frozen_bed.py's reference, recomputed here at the snapshot times);
- drho: change of the mean 2D solid fraction since t = 0 (compaction > 0);
- G: |d<P>/dr| of the ring means [Pa/m] against the weight-only friction threshold
  G_w = gamma (2/3) rho_2D rho_glass g (eq. 1 with P_par = 0; drag = -grad P / n, eq. 4);
- noise: RMS over the ring of |grad P| minus the ring mean of its radial part [Pa/m]: the
  grid-scale pressure fluctuation the moving grains make through the storage term;
- sliding: fraction of the ring's grains that slide; ppar: their median P_par [Pa];
- |v|: median grain speed [m/s].
Then the gas budget over the run: gas stored in the layer (sum phi P h^2 d / P_atm, as
volume at P_atm), and the gas that came in at the inlet and left at the rim (time-series
rows, trapezoid rule), so that stored - (in - out) says what the discretisation lost.

    .venv/bin/python bench/diag_profiles.py RUN_DIR [RUN_DIR ...] [--no-frozen]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from coupling.io import read_timeseries  # noqa: E402
from coupling.io.snapshots import read_snapshots  # noqa: E402
from coupling.pressure import PressureSolver  # noqa: E402
from coupling.run.case import load_case  # noqa: E402
from coupling.exchange import cell_pressure_gradient  # noqa: E402

RINGS_M = (0.01, 0.03, 0.05, 0.08, 0.11, 0.15, 0.19, 0.215)
WIDTH_M = 0.01


def profiles(run_dir, frozen=True):
    run_dir = Path(run_dir)
    case = load_case(run_dir / "config.toml")
    gamma = case.friction.gamma
    snaps = list(read_snapshots(run_dir))
    s0 = snaps[0]
    grid = s0.grid
    xc = grid.x0_m + (np.arange(grid.n) + 0.5) * grid.h_m
    X, Y = np.meshgrid(xc, xc)
    R = np.hypot(X, Y)
    rho0 = s0.solid_fraction_2d
    solver = PressureSolver(grid, case.gas_params(), case.solver)
    Pf = solver.initial_pressure()
    tf = 0.0
    zero = np.zeros(grid.shape)
    out = []
    p_atm = case.injection.p_atm_pa
    for s in snaps:
        t = float(s.t_s)
        if frozen:
            while tf < t - 1e-12:
                Pf = solver.step(Pf, rho0, zero, zero, 4e-4)
                tf += 4e-4
        P = s.pressure_pa
        gx, gy = cell_pressure_gradient(grid, P)
        rg = np.hypot(s.x_m, s.y_m)
        v = np.hypot(s.vx_m_s, s.vy_m_s)
        rows = []
        means = []
        for r in RINGS_M:
            ring = np.abs(R - r) < 0.5 * WIDTH_M
            means.append(float(P[ring].mean()))
        for k, r in enumerate(RINGS_M):
            ring = np.abs(R - r) < 0.5 * WIDTH_M
            g_ring = np.hypot(gx[ring], gy[ring])
            k0, k1 = max(0, k - 1), min(len(RINGS_M) - 1, k + 1)
            G = abs(means[k1] - means[k0]) / (RINGS_M[k1] - RINGS_M[k0])
            sel = np.abs(rg - r) < 0.5 * WIDTH_M
            rho_ring = float(rho0[ring].mean())
            Gw = gamma * (2 / 3) * rho_ring * case.grains.rho_glass_kg_m3 * case.friction.gravity_m_s2
            sl = s.sliding[sel] > 0 if sel.any() else np.zeros(0, bool)
            rows.append({
                "r_m": r, "dP": means[k] - p_atm, "dP_frozen": float(Pf[ring].mean()) - p_atm if frozen else np.nan,
                "drho": float(s.solid_fraction_2d[ring].mean() - rho0[ring].mean()), "G": G, "G_w": Gw,
                "noise": float(np.sqrt(np.mean((g_ring - G) ** 2))),
                "sliding": float(sl.mean()) if sl.size else np.nan,
                "ppar": float(np.median(s.p_par_pa[sel])) if sel.any() else np.nan,
                "v": float(np.median(v[sel])) if sel.any() else np.nan,
            })
        stored = solver.gas_content_m3(P, s.solid_fraction_2d)
        out.append((t, rows, stored))
    return case, out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--no-frozen", action="store_true")
    args = ap.parse_args(argv)
    for run in args.runs:
        case, out = profiles(run, frozen=not args.no_frozen)
        print(f"## {run}  ({case.injection.overpressure_pa:g} Pa)")
        for t, rows, _ in out:
            print(f"t = {t:.3f} s")
            print("  r_mm    dP  dP_frozen   drho      G     G_w   noise  sliding  ppar_med  v_med")
            for r in rows:
                print(f"  {1e3 * r['r_m']:4.0f} {r['dP']:6.0f} {r['dP_frozen']:9.0f} {r['drho']:+.4f} {r['G']:6.0f} "
                      f"{r['G_w']:6.0f} {r['noise']:7.0f} {r['sliding']:7.2f} {r['ppar']:8.1f} {r['v']:.4f}")
        ts = read_timeseries(Path(run) / "timeseries.csv")
        t, q_in, q_out = ts["t_s"], ts["gas_in_m3_s"], ts["gas_out_m3_s"]
        st0 = out[0][2]
        print("  gas budget (volume at P_atm) [1e-6 m^3]:  t   stored   in   out   stored-(in-out)")
        for (tt, _, st) in out:
            m = t <= tt + 1e-12
            vin = float(np.trapezoid(q_in[m], t[m])) if m.sum() > 1 else 0.0
            vout = float(np.trapezoid(q_out[m], t[m])) if m.sum() > 1 else 0.0
            print(f"  {tt:.3f} {1e6 * (st - st0):8.3f} {1e6 * vin:8.3f} {1e6 * vout:8.3f} "
                  f"{1e6 * (st - st0 - vin + vout):8.3f}")


if __name__ == "__main__":
    main()
