"""A synthetic run folder (no simulation): a hole opening into a finger that breaks through,
with a compacted ring ahead and a decompaction pocket at the rim. For tests, for looking at
the figures, and for trying ``heleshaw analyze/plot`` on a machine without a run.

The pressure field is the steady incompressible radial profile P - P_atm = dP ln(r_out/r)/
ln(r_out/r_f) outside the current front radius r_f and dP inside: only for the pictures.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from coupling.grid import CellGrid
from coupling.io.snapshots import P_ATM_PA, write_snapshot
from coupling.measure import synthetic as S
from coupling.measure.raster import disc_coverage


def demo_states(*, r_in_m: float = 3e-3, r_out_m: float = 40e-3, seed: int = 1) -> list[tuple[float, S.Packing]]:
    """(t_s, packing) pairs: untouched, growing compacted hole, finger, breakthrough."""
    p0 = S.random_packing(r_in_m=r_in_m, r_out_m=r_out_m, seed=seed)
    states = [(0.0, p0)]
    for t, R1, R2 in ((0.02, 5e-3, 12e-3), (0.04, 7e-3, 18e-3), (0.06, 8e-3, 22e-3)):
        states.append((t, S.compact_ring(p0, r_in_m=r_in_m, hole_radius_m=R1, front_radius_m=R2)))
    ring = states[-1][1]
    for t, L in ((0.08, 20e-3), (0.10, 30e-3)):
        q = S.carve_finger(ring, hole_radius_m=8e-3, finger_length_m=L, finger_half_width_m=1.5e-3, angle_rad=np.pi / 2)
        states.append((t, S.rim_pocket(q, r_out_m=r_out_m, depth_m=6e-3, half_angle_rad=0.35, angle_rad=np.pi / 2)))
    q = S.carve_channel(ring, r_out_m=r_out_m, half_width_m=1.5e-3, angle_rad=np.pi / 2)
    states.append((0.12, S.rim_pocket(q, r_out_m=r_out_m, depth_m=6e-3, half_angle_rad=0.35, angle_rad=np.pi / 2)))
    return states


def write_demo_run(run_dir: str | os.PathLike, *, r_in_m: float = 3e-3, r_out_m: float = 40e-3, h_m: float = 1e-3,
                   overpressure_pa: float = 3000.0, seed: int = 1) -> Path:
    run_dir = Path(run_dir)
    grid = CellGrid(r_in_m=r_in_m, r_out_m=r_out_m, h_m=h_m)
    r = np.maximum(grid.radius(), 1e-12)
    prev = None
    for idx, (t, p) in enumerate(demo_states(r_in_m=r_in_m, r_out_m=r_out_m, seed=seed)):
        rad = np.hypot(p.x_m, p.y_m)
        r_f = max(r_in_m, float(rad.min() - p.r_m[np.argmin(rad)]))
        dp = np.where(r < r_f, overpressure_pa, overpressure_pa * np.log(r_out_m / r) / np.log(r_out_m / r_f))
        dp = np.where(r > r_out_m, 0.0, dp)
        if prev is None:
            vx = vy = np.zeros(p.n)
        else:
            common, a, b = np.intersect1d(p.id, prev.id, return_indices=True)
            vx = np.zeros(p.n); vy = np.zeros(p.n)
            vx[a] = (p.x_m[a] - prev.x_m[b]) / 0.02
            vy[a] = (p.y_m[a] - prev.y_m[b]) / 0.02
        write_snapshot(run_dir, idx, t_s=t, x_m=p.x_m, y_m=p.y_m, r_m=p.r_m, vx_m_s=vx, vy_m_s=vy, id=p.id,
                       r_in_m=r_in_m, r_out_m=r_out_m, h_m=h_m, pressure_pa=P_ATM_PA + dp,
                       solid_fraction_2d=disc_coverage(grid, p.x_m, p.y_m, p.r_m), overpressure_pa=overpressure_pa,
                       p_par_pa=np.zeros(p.n), friction_N=np.zeros(p.n), sliding=(np.hypot(vx, vy) > 0).astype(np.int8))
        prev = p
    return run_dir
