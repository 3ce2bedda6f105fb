"""Diagnostic (issue 14): is the filling stress converged, and is it Janssen's?

``initial_stress = "filling"`` stands the cell, ramps the in-plane gravity up over
``fill_ramp_s`` and stops at ``fill_s`` or when 99 % of the grains are slower than 1 mm/s.
The stress it leaves in the layer is what holds the layer against the gas, so it must not
depend on how fast the numerical filling was done. The fully mobilised Janssen stress of
the standing cell (no weight on the vertical plates) is, per grain, m g = gamma lambda
P_par A_plate, i.e. P_par_J = rho_glass (m / (rho_glass A_plate)) g / (gamma lambda)
(about 70 Pa for the column volume, gamma 0.25, lambda 1); a layer whose friction is
everywhere at its bound carries exactly that, and a layer at rest carries at most the
stress the friction can still hold.

This script replays the standing stage on a case's packing (the same LIGGGHTS set-up as a
run: ``InjectionRun`` with no gas and no observer) for several (fill_ramp_s, fill_s) and
prints, every ``--every-s``, the q99 grain speed, the grains at the friction bound, the
top gap and the mean P_par in height bands of the standing cell.

    .venv/bin/python bench/diag_filling.py CASE --ramps-s 0.03,0.1 --fill-s 0.3
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from coupling.run.case import load_case  # noqa: E402
from coupling.run.cli import get_packing  # noqa: E402
from coupling.run.filling import fill_commands  # noqa: E402
from coupling.run.injection import InjectionRun  # noqa: E402


def janssen_p_par_pa(case, r_m: np.ndarray) -> float:
    """Mean fully-mobilised Janssen stress [Pa] of the standing cell: per grain m g held by
    gamma lambda P_par times its plate area pi r^2 (the fix's bound, eq. 1 without weight)."""
    m = case.grains.liggghts_density(case.cell.gap_m) * np.pi * r_m ** 2   # LIGGGHTS 2D mass [kg]
    g = case.friction.gravity_m_s2
    return float(np.mean(m * g / (case.friction.gamma * case.friction.janssen_lambda * np.pi * r_m ** 2)))


def stand(case, packing, ramp_s: float, fill_s: float, every_s: float, bands: int, out=print) -> list[dict]:
    from mpi4py import MPI
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        run = InjectionRun(case, packing, Path(tmp), comm=MPI.COMM_SELF, pressure=None, observer=None)
        lmp = run._open_engine(run.data_file, "log.fill.liggghts")
        nm = case.numerics
        lmp.external_forces("drag")[:, :] = 0.0
        ramp = int(round(ramp_s / nm.dt_s))
        lmp.commands(fill_commands(case.friction, case.cell.gap_m, "stand", lmp.ntimestep, ramp))
        chunk = max(1, int(round(every_s / nm.dt_s)))
        total = int(round(fill_s / nm.dt_s))
        r_out = case.cell.r_out_m
        edges = np.linspace(-r_out, r_out, bands + 1)
        steps, first = 0, True
        pj = janssen_p_par_pa(case, np.asarray(packing.r_m))
        while steps < total:
            lmp.command(f"run {chunk}" + ("" if first else " pre no post no"))
            first = False
            steps += chunk
            mob = lmp.type == 1
            v = lmp.v[mob]
            speed = np.hypot(v[:, 0], v[:, 1])
            y = lmp.x[mob, 1]
            top = float(np.max(y + lmp.radius[mob]))
            ppar = lmp.fix_peratom("fric")[mob, 0]
            idx = np.clip(np.digitize(y, edges) - 1, 0, bands - 1)
            band = [float(np.mean(ppar[idx == b])) if np.any(idx == b) else float("nan") for b in range(bands)]
            row = {"ramp_s": ramp_s, "t_s": steps * nm.dt_s, "q99_speed_m_s": float(np.quantile(speed, 0.99)),
                   "median_speed_m_s": float(np.median(speed)), "at_bound": int(lmp.fix_scalar("fric")),
                   "top_gap_m": r_out - top, "mean_p_par_pa": float(np.mean(ppar)),
                   "median_p_par_pa": float(np.median(ppar)), "band_p_par_pa": band, "janssen_pa": pj}
            rows.append(row)
            out(f"ramp {ramp_s:5.3f} s  t {row['t_s']:6.3f} s  q99 {row['q99_speed_m_s']*1e3:7.2f} mm/s  "
                f"median {row['median_speed_m_s']*1e3:6.2f} mm/s  at bound {row['at_bound']:6d}  "
                f"top gap {row['top_gap_m']*1e3:5.2f} mm  P_par mean {row['mean_p_par_pa']:6.1f} "
                f"median {row['median_p_par_pa']:6.1f} Pa (Janssen {pj:5.1f})  bands (bottom->top) "
                + " ".join(f"{b:6.1f}" for b in band))
        lmp.close()
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("case")
    ap.add_argument("--set", action="append", default=[], metavar="TABLE.KEY=VALUE")
    ap.add_argument("--ramps-s", default="0.03,0.1")
    ap.add_argument("--fill-s", type=float, default=0.3)
    ap.add_argument("--every-s", type=float, default=0.01)
    ap.add_argument("--bands", type=int, default=6)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    from mpi4py import MPI
    from coupling.run.cli import parse_overrides
    case = load_case(args.case, parse_overrides(args.set))
    packing = get_packing(case, MPI.COMM_WORLD)
    rows = []
    for ramp in (float(s) for s in args.ramps_s.split(",")):
        rows += stand(case, packing, ramp, max(args.fill_s, ramp), args.every_s, args.bands)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
