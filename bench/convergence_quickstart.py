"""Results that must not hinge on numerics (issue 6): the quickstart run with the contact
stiffness x 5 (the paper's own check, dt scaled to keep the contact resolved), with the time
step and the coupling interval halved, and with the pressure grid refined, side by side.

    .venv/bin/python bench/convergence_quickstart.py [--case cases/quickstart] [--duration S]

Also the adaptive coupling interval: 4x the allowed grain travel per interval, and fixed
25-step intervals. Prints r_i, r_c, A_i, A_c, regime, grains removed at the end of each run,
each variant's relative change of r_i from the reference, and the number of intervals.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

from mpi4py import MPI

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from coupling.run.case import load_case  # noqa: E402
from coupling.run.cli import get_packing  # noqa: E402
from coupling.run.driver import run_injection  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", default=str(Path(__file__).resolve().parents[1] / "cases" / "quickstart"))
    ap.add_argument("--duration", type=float, default=None, help="simulated time [s] (default: the case's)")
    ap.add_argument("--overpressure-pa", type=float, default=None, help="inlet overpressure [Pa] (default: the case's)")
    args = ap.parse_args()
    inj = {} if args.overpressure_pa is None else {"overpressure_pa": args.overpressure_pa}
    base = load_case(args.case, {"injection": inj})
    nm = base.numerics
    s5 = math.sqrt(5.0)
    variants = {
        "reference": {},
        "kn x 5": {"kn_N_per_m": 5 * nm.kn_N_per_m, "dt_s": nm.dt_s / s5,
                   "steps_per_coupling": int(round(nm.steps_per_coupling * s5))},
        "dt / 2, interval / 2": {"dt_s": nm.dt_s / 2},
        "grid h / 2": {"cell_size_m": nm.cell_size_m / 2},
        "travel x 4 (intervals)": {"max_travel_per_coupling": 4 * nm.max_travel_per_coupling},
        "fixed 25-step intervals": {"steps_per_coupling": 25, "min_steps_per_coupling": 25},
    }
    out = {"output": {"vtk": False, "figures": False, "progress": False}, "injection": dict(inj)}
    if args.duration is not None:
        out["injection"]["duration_s"] = args.duration
    packing = None
    rows = []
    for name, numerics in variants.items():
        case = load_case(args.case, {**out, "numerics": numerics})
        packing = packing or get_packing(case, MPI.COMM_WORLD)
        run_dir = Path(tempfile.mkdtemp(prefix="conv-"))
        res = run_injection(case, packing, run_dir)
        s = res.summary
        rows.append((name, case.numerics, s))
        print(f"done: {name} ({s['wall_time_s']} s)", file=sys.stderr, flush=True)
    ref = rows[0][2]["r_i_m"]
    duration = base.injection.duration_s if args.duration is None else args.duration
    print(f"case {base.name}, t = {duration} s, overpressure {base.injection.overpressure_pa} Pa")
    print(f"{'variant':<24}{'kn N/m':>8}{'dt s':>10}{'max int. s':>12}{'h mm':>6}{'travel':>7}{'regime':>7}"
          f"{'r_i mm':>8}{'dr_i/r_i':>9}{'r_c mm':>8}{'A_i cm2':>9}{'A_c cm2':>9}{'removed':>8}{'intervals':>10}{'wall s':>8}")
    for name, n, s in rows:
        print(f"{name:<24}{n.kn_N_per_m:>8.0f}{n.dt_s:>10.2e}{n.coupling_interval_s:>12.2e}{1e3 * n.cell_size_m:>6.2f}"
              f"{n.max_travel_per_coupling:>7.2f}"
              f"{s['regime']:>7}{1e3 * s['r_i_m']:>8.2f}{(s['r_i_m'] - ref) / ref:>9.3f}{1e3 * s['r_c_m']:>8.2f}"
              f"{1e4 * s['A_i_m2']:>9.2f}{1e4 * s['A_c_m2']:>9.2f}{s['n_grains_removed']:>8}"
              f"{s['wall_time_breakdown_s']['intervals']:>10}{s['wall_time_s']:>8.1f}")


if __name__ == "__main__":
    main()
