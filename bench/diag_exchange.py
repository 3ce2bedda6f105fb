"""Diagnostic (issue 14, items 2-4): what the exchange's conventions do at the two circles.

On a snapshot of a run (default: the prepared packing, grains at rest), for each variant
of the grain -> grid exchange, this script deposits the grains, solves the steady gas
pressure of the frozen layer (``PressureSolver.steady``) and reports:

- the inflow through the inlet [normal m^3/s];
- the mean drag per grain [N] on the grains touching the inlet circle (centre within one
  diameter of r_in), touching the rim, and in the bulk between, and the total drag on the
  grains against the pressure drop force on the layer, d * h^2 * sum |grad P| over the
  layer's cells (the drag of eq. 4 hands the grains exactly that force where rho >= cutoff);
- with ``--snapshot`` of a moving layer: the gas source the carrier-velocity fade makes
  (item 3). The storage term of eq. 2 sees every change of solid fraction, the faded
  velocity carries only w rho u of it (w = min(1, rho / rho_cut)), so the pressure equation
  meets a source P * div((1 - w) rho_3D u) per unit volume that no solid motion made:
  summed as |.| over the layer, in normal m^3/s, against the inflow.

Variants: smoothing none / plain kernel (spreads solid into the hole and beyond the rim) /
confined to the layer; drag cutoff 0.375 (the permeability's) / none (eq. 4 as written).

    .venv/bin/python bench/diag_exchange.py cases/paper_2p34kPa --overpressure-pa 2000
    .venv/bin/python bench/diag_exchange.py cases/paper_2p34kPa --snapshot RUN/snapshots/snap_000020.npz
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from coupling.constants import RHO_MIN_2D  # noqa: E402
from coupling.exchange import (carrier_velocity, cell_pressure_gradient, deposit_sums,  # noqa: E402
                               drag_forces, effective_solid_fraction, fields_from_sums, grain_overlaps,
                               smooth_sums)
from coupling.geometry import domain_area_fraction  # noqa: E402
from coupling.grid import CellGrid  # noqa: E402
from coupling.pressure import PressureSolver  # noqa: E402
from coupling.run.case import load_case  # noqa: E402

VARIANTS = [  # name, smoothing passes, confined, drag cutoff
    ("exact areas, no smoothing", 0, False, RHO_MIN_2D),
    ("1 pass, plain kernel (before)", 1, False, RHO_MIN_2D),
    ("1 pass, confined to the layer", 1, True, RHO_MIN_2D),
    ("1 pass, confined, no drag cutoff", 1, True, 0.0),
]


def grains_of(case, snapshot: Path | None):
    if snapshot is not None:
        with np.load(snapshot) as z:
            return z["x_m"], z["y_m"], z["r_m"], z["vx_m_s"], z["vy_m_s"], float(z["t_s"])
    pk = np.load(case.packing_folder() / "packing.npz")
    z = np.zeros_like(pk["x_m"])
    return pk["x_m"], pk["y_m"], pk["r_m"], z, z, 0.0


def fade_source_m3_s(grid, rho2d, ux, uy, pressure, gap_m, p_atm, rho_cut):
    """|P div((1 - w) rho_3D u)| summed over the cells, as normal volume per second."""
    wx, wy = carrier_velocity(grid, rho2d, ux, uy, rho_cut)
    rho3 = (2.0 / 3.0) * effective_solid_fraction(grid, rho2d)
    mx, my = rho3 * (ux - wx), rho3 * (uy - wy)
    h = grid.h_m
    div = np.zeros(grid.shape)
    div[:, 1:-1] += (mx[:, 2:] - mx[:, :-2]) / (2 * h)
    div[1:-1, :] += (my[2:, :] - my[:-2, :]) / (2 * h)
    inside = domain_area_fraction(grid) > 0
    return float(np.sum(np.abs(pressure * div)[inside]) * h * h * gap_m / p_atm)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("case")
    ap.add_argument("--overpressure-pa", type=float, default=2000.0)
    ap.add_argument("--snapshot", type=Path, help="a run's snapshot (default: the prepared packing at rest)")
    args = ap.parse_args(argv)
    case = load_case(args.case, {"injection": {"overpressure_pa": args.overpressure_pa}})
    x, y, r, vx, vy, t = grains_of(case, args.snapshot)
    nm, cell = case.numerics, case.cell
    grid = CellGrid(r_in_m=cell.r_in_m, r_out_m=cell.r_out_m, h_m=nm.cell_size_m,
                    margin_m=float(r.max()) + nm.smoothing_passes * nm.cell_size_m)
    gas = case.gas_params()
    ov = grain_overlaps(grid, x, y, r)
    sums = deposit_sums(grid, x, y, r, vx, vy, overlaps=ov)
    dom = domain_area_fraction(grid)
    rr = np.hypot(x, y)
    d = 2 * r
    rings = {"inlet": rr - cell.r_in_m < d, "rim": cell.r_out_m - rr < d,
             "bulk": (rr > cell.r_in_m + 0.02) & (rr < cell.r_out_m - 0.02)}
    print(f"# {x.size} grains at t = {t:.3f} s, overpressure {args.overpressure_pa:g} Pa, grid {grid.n}^2, "
          f"h = {grid.h_m * 1e3:g} mm; steady pressure of the frozen layer")
    print("| variant | inflow [normal cm^3/s] | drag/grain inlet [uN] | rim [uN] | bulk [uN] | "
          "total drag / (d h^2 sum abs grad P) | fade source / inflow |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for name, passes, confined, cutoff in VARIANTS:
        area, ax_, ay_ = smooth_sums(grid, *sums, passes=passes, domain=dom if confined else None)
        rho2d, ux, uy = fields_from_sums(grid, area, ax_, ay_)
        solver = PressureSolver(grid, gas, case.solver)
        P = solver.steady(rho2d)
        inflow = solver.boundary_fluxes(P, rho2d).inlet_m3_s
        fx, fy = drag_forces(grid, P, rho2d, x, y, r, cell.gap_m, rho_min_2d=cutoff, overlaps=ov)
        f = np.hypot(fx, fy)
        gx, gy = cell_pressure_gradient(grid, P)
        act = solver.geometry.cell_of_unknown
        ref = cell.gap_m * grid.h_m ** 2 * float(np.sum(np.hypot(gx, gy).ravel()[act]))
        tot = float(np.hypot(fx.sum(), fy.sum()))
        tot_abs = float(np.sum(f))
        fade = (fade_source_m3_s(grid, rho2d, ux, uy, P, cell.gap_m, gas.p_atm_pa, nm.carrier_rho_cut_2d)
                if args.snapshot is not None else float("nan"))
        print(f"| {name} | {inflow * 1e6:.3f} | {f[rings['inlet']].mean() * 1e6:.3f} | "
              f"{f[rings['rim']].mean() * 1e6:.4f} | {f[rings['bulk']].mean() * 1e6:.4f} | "
              f"{tot_abs / ref:.4f} (net {tot * 1e6:.2f} uN) | "
              f"{fade / inflow if np.isfinite(fade) else float('nan'):.3g} |", flush=True)


if __name__ == "__main__":
    main()
