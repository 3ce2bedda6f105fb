"""Full-scale preparation: the experiment's cell (r_out = 0.225 m, gap 1 mm, ~150 000 grains).

    python3 bench/prepare_full_scale.py [--np 2] [--method rain|geometric] [--out DIR] [--seed N]

Prints the timings, the packing's figures and the 2D fraction profile of the pile versus
height (before the cut). Target (issue 4): under 30 minutes on the 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from coupling.prepare.driver import prepare_packing  # noqa: E402
from coupling.prepare.params import CellParams, PackingParams  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--np", type=int, default=2)
    ap.add_argument("--method", default="rain")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default="/tmp/heleshaw_full_scale_packing")
    ap.add_argument("--r-out", type=float, default=0.225, help="rim radius [m] (smaller for a dry run)")
    args = ap.parse_args()
    cell = CellParams(r_in_m=3e-3, r_out_m=args.r_out, gap_m=1e-3)
    packing = PackingParams(seed=args.seed, method=args.method, target_fraction_2d=0.75)
    t0 = time.perf_counter()
    res = prepare_packing(cell, packing, args.out, nprocs=args.np, force=True)
    wall = time.perf_counter() - t0
    s = res.summary
    r = dict(s.get("pile", {}))
    r.update(s.get("dem", {}))
    rows = [
        ("method", s["method"]),
        ("ranks", r.get("nprocs", 1)),
        ("grains in the pile", r.get("n_grains")),
        ("pile wall time [s]", f"{r['wall_time_s']:.1f}"),
        ("grains in the cell", s["n_grains"]),
        ("DEM wall time [s]", f"{r['dem_wall_time_s']:.1f}" if "dem_wall_time_s" in r else "-"),
        ("DEM steps", r.get("steps", "-")),
        ("DEM physical time [s]", f"{r['physical_time_s']:.3f}" if "physical_time_s" in r else "-"),
        ("prepare wall time [s]", f"{wall:.1f}"),
        ("bulk fraction of the pile", f"{r.get('bulk_fraction_2d', float('nan')):.4f}"),
        ("fraction after the cut", f"{s['packing_fraction_2d_before_shrink']:.4f}"),
        ("fraction after the shrink", f"{s['packing_fraction_2d']:.6f}"),
        ("shrink factor", f"{s['shrink_factor']:.5f}"),
        ("max overlap / smaller d (pile)", f"{r.get('overlap_max_over_smaller_d', float('nan')):.4f}"),
        ("mean overlap / smaller d (pile)", f"{r.get('overlap_mean_over_smaller_d', float('nan')):.5f}"),
        ("contacts per grain (pile)", f"{r.get('contacts_per_grain', float('nan')):.3f}"),
        ("d_min .. d_max [mm]", f"{1e3 * s['d_min_m']:.4f} .. {1e3 * s['d_max_m']:.4f}"),
    ]
    w = max(len(k) for k, _ in rows)
    print(f"\nfull-scale preparation, r_out = {cell.r_out_m} m, folder {res.folder}")
    for k, v in rows:
        print(f"  {k:<{w}}  {v}")
    y = r.get("profile_y_mid_m", [])
    f = r.get("profile_fraction_2d", [])
    if y:
        print(f"\n  2D fraction of the pile versus height (bins of {1e3 * r['profile_bin_m']:.2f} mm)")
        print("  height [m]   fraction")
        for yy, ff in zip(y, f):
            print(f"  {yy:9.4f}   {ff:.4f}")
    (Path(args.out) / "bench_table.json").write_text(json.dumps(dict(rows), indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
