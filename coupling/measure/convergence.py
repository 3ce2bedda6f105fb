"""Convergence of the measures under raster refinement, on synthetic packings with known answers.

Run: ``python3 -m coupling.measure.convergence`` (about 1-2 minutes here). Prints two tables:

1. empty raster (pixel = probe radius / n): A_i, r_i, r_min of a hole of radius R lined so
   that its empty region is exactly the disc r < R, against the exact values;
2. solid-fraction raster (pixel h): A_c, k, r_front, r_c, r_d of a uniformly compacted ring
   with a rim pocket, against the finest raster (no closed form with smoothing), with the
   observed order p = log2(|e(2h)| / |e(h)|), and the construction's values for reference.
"""

from __future__ import annotations

import math
import time
from typing import Any, Sequence

import numpy as np

from coupling.measure import MeasureParams, Measurer
from coupling.measure import synthetic as S

R_IN, R_OUT = 3e-3, 40e-3


def _snap(p: S.Packing) -> dict[str, Any]:
    return dict(x_m=p.x_m, y_m=p.y_m, r_m=p.r_m, id=p.id, r_in_m=R_IN, r_out_m=R_OUT)


def empty_study(ns: Sequence[int] = (1, 2, 3, 4, 6, 8), R: float = 15e-3, seed: int = 1) -> list[dict[str, Any]]:
    p0 = S.lined_hole(S.random_packing(r_in_m=R_IN, r_out_m=R_OUT, seed=seed), radius_m=R_IN)
    q = S.lined_hole(p0, radius_m=R)
    exact = math.pi * (R ** 2 - R_IN ** 2)
    out = []
    for n in ns:
        prm = MeasureParams(empty_h_m=0.25e-3 / n)
        t = time.perf_counter()
        v = Measurer(_snap(p0), prm).measure(_snap(q))
        out.append(dict(n=n, h_m=prm.empty_pixel_m, A_rel_err=v["A_i_m2"] / exact - 1, r_i_err_m=v["r_i_m"] - R,
                        r_min_err_m=v["r_min_m"] - R, ratio=v["ratio"], regime=v["regime"],
                        seconds=time.perf_counter() - t))
    return out


def fraction_study(hs: Sequence[float] = (1e-3, 0.5e-3, 0.25e-3, 0.125e-3), seed: int = 1, R1: float = 8e-3,
                   R2: float = 25e-3) -> tuple[list[dict[str, Any]], dict[str, float]]:
    p0 = S.random_packing(r_in_m=R_IN, r_out_m=R_OUT, seed=seed)
    q = S.compact_ring(p0, r_in_m=R_IN, hole_radius_m=R1, front_radius_m=R2)
    q = S.rim_pocket(q, r_out_m=R_OUT, depth_m=8e-3, half_angle_rad=0.4)
    keys = ("A_c_m2", "k", "r_front_m", "r_c_m", "r_d_m")
    vals: list[dict[str, Any]] = []
    for h in hs:
        prm = MeasureParams(fraction_h_m=h)
        t = time.perf_counter()
        v = Measurer(_snap(p0), prm).measure(_snap(q))
        vals.append({k: v[k] for k in keys} | {"h_m": h, "seconds": time.perf_counter() - t})
    ref = vals[-1]
    for i, row in enumerate(vals):
        row["err"] = {k: row[k] - ref[k] for k in keys}
        if 0 < i < len(vals) - 1:
            row["order"] = {k: (math.log2(abs(vals[i - 1]["err"][k]) / abs(row["err"][k]))
                                if row["err"][k] != 0 and vals[i - 1]["err"][k] != 0 else float("nan")) for k in keys}
    construction = {"A_c_m2": math.pi * (R2 ** 2 - R1 ** 2), "k": (R1 ** 2 - R_IN ** 2) / (R2 ** 2 - R1 ** 2),
                    "r_front_m": R2, "r_d_m": R_OUT - 8e-3}
    return vals, construction


def smoothed_field_study(hs: Sequence[float] = (1e-3, 0.5e-3, 0.25e-3, 0.125e-3), sigma_m: float = 1e-3,
                         seed: int = 1) -> tuple[Sequence[float], list[float], list[float]]:
    """Max difference of the averaged solid fraction between rasters h and h/2 (the fine one
    averaged over the 2x2 pixels of each coarse pixel), inside r_in + 3 sigma < r < r_out - 3 sigma,
    and the observed order from successive differences."""
    from coupling.grid import CellGrid
    from coupling.measure.raster import disc_coverage, smoothed_fraction
    p = S.random_packing(r_in_m=R_IN, r_out_m=R_OUT, seed=seed)
    fields = []
    for h in hs:
        g = CellGrid(r_in_m=R_IN, r_out_m=R_OUT, h_m=h)
        rr = g.radius()
        sup = (rr >= R_IN) & (rr <= R_OUT)
        fields.append((g, smoothed_fraction(g, disc_coverage(g, p.x_m, p.y_m, p.r_m), sup, sigma_m)))
    diffs = []
    for (gc, fc), (gf, ff) in zip(fields[:-1], fields[1:]):
        # coarse pixel k covers fine pixels 2k + o and 2k + o + 1 (o may be negative): pad.
        o = int(round((gc.x0_m - gf.x0_m) / gf.h_m))
        pad = 4
        fp = np.pad(ff, pad, constant_values=np.nan)
        blk = fp[o + pad:o + pad + 2 * gc.n, o + pad:o + pad + 2 * gc.n]
        coarse_of_fine = 0.25 * (blk[0::2, 0::2] + blk[1::2, 0::2] + blk[0::2, 1::2] + blk[1::2, 1::2])
        rr = gc.radius()
        inner = (rr > R_IN + 3 * sigma_m) & (rr < R_OUT - 3 * sigma_m)
        diffs.append(float(np.nanmax(np.abs(fc - coarse_of_fine)[inner])))
    orders = [math.log2(a / b) for a, b in zip(diffs[:-1], diffs[1:])]
    return hs, diffs, orders


def main() -> None:
    print("1. empty raster, lined hole R = 15 mm (exact: A_i = pi (R^2 - r_in^2), r_i = r_min = R)")
    print(f"{'n':>3} {'pixel_um':>9} {'A_i rel err':>12} {'r_i err um':>11} {'r_min err um':>13} {'ratio':>7} {'s':>6}")
    for r in empty_study():
        print(f"{r['n']:>3} {1e6 * r['h_m']:9.1f} {r['A_rel_err']:+12.2e} {1e6 * r['r_i_err_m']:+11.1f} "
              f"{1e6 * r['r_min_err_m']:+13.1f} {r['ratio']:7.4f} {r['seconds']:6.2f}")
    vals, cons = fraction_study()
    print("\n2. solid-fraction raster, compacted ring 8-25 mm + rim pocket from 32 mm "
          "(errors against the finest raster; p = observed order)")
    keys = ("A_c_m2", "k", "r_front_m", "r_c_m", "r_d_m")
    print(f"{'h_mm':>6} " + " ".join(f"{k:>22}" for k in keys) + f" {'s':>6}")
    for row in vals:
        cells = []
        for k in keys:
            e = row["err"][k]
            p = row.get("order", {}).get(k)
            cells.append(f"{row[k]:10.5g} {e:+8.1e}" + (f" p{p:3.1f}" if p is not None and math.isfinite(p) else "     "))
        print(f"{1e3 * row['h_m']:6.3f} " + " ".join(f"{c:>22}" for c in cells) + f" {row['seconds']:6.2f}")
    print("construction: " + ", ".join(f"{k} = {v:.5g}" for k, v in cons.items()))
    hs, diffs, orders = smoothed_field_study()
    print("\n3. averaged solid fraction (sigma = 1 mm): max |rho_bar(h) - rho_bar(h/2)| in the bulk")
    for i, d in enumerate(diffs):
        p = f"   p = {orders[i - 1]:.2f}" if i > 0 else ""
        print(f"h = {1e3 * hs[i]:5.3f} mm vs {1e3 * hs[i + 1]:5.3f} mm: {d:.2e}{p}")


if __name__ == "__main__":
    main()
