"""The DEM rain (paper IV.B, first stage): numerics of the soft contacts and the LIGGGHTS run.

The pile is built in its own frame: x across the periodic box [0, 2 r_out), y up from the
frictionless floor at y = 0, gravity along -y. The square [0, 2 r_out] x [0, 2 r_out] at the
bottom of the pile is the cell (its centre, (r_out, r_out), becomes the inlet).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coupling.engine.datafile import write_data
from coupling.errors import NumericalError
from coupling.prepare import kernels
from coupling.prepare.params import G_M_S2, CellParams, GrainSizes, PackingParams
from coupling.prepare.runner import result_line, run_executable, run_library, script_path

SCRIPT = "prepare_rain.in"

#: Solid fraction assumed to size the number of raining grains. Soft frictionless polydisperse
#: discs rained here settle at about 0.83-0.84 in the bulk (measured, see docs/preparation.md);
#: a pile made with this estimate reaches at least the planned height.
FILL_FRACTION_ESTIMATE = 0.87


@dataclass(frozen=True, kw_only=True)
class RainNumerics:
    """Everything the rain script needs, derived from the parameters (SI units)."""

    n_grains: int
    width_m: float          # periodic box width = 2 r_out
    fill_height_m: float    # planned pile height = 2 r_out + top margin
    kn_n_m: float           # normal stiffness [N/m]
    gamman_per_s: float     # normal damping [1/s], force = gamman m_eff v_n
    dt_s: float
    min_steps: int          # the fall
    check_every: int
    max_steps: int          # the fall and the settling, at most
    ke_mean_max_j: float    # rest threshold, mean kinetic energy per grain [J]
    skin_m: float
    settle_gamma_n_s_m: float  # background drag after the fall [N s/m]


def rain_numerics(cell: CellParams, packing: PackingParams, sizes: GrainSizes) -> RainNumerics:
    """Stiffness, damping, time step and step counts of the rain.

    - kn: the hydrostatic load per grain on the floor, rho_2D g H d_mean (rho_2D: areal mass of
      the pile, fraction x density), compresses a contact by overlap_ratio * d_mean.
    - gamman: restitution ``packing.restitution`` for the pair of two mean-area grains
      (linear spring-dashpot: e = exp(-pi beta / sqrt(omega0^2 - beta^2)), beta = gamman / 2).
    - dt: pi / omega0 of the lightest pair (two d_min grains) / steps_per_collision.
    """
    width = 2.0 * cell.r_out_m
    d_mean = sizes.d_mean_m
    fill_height = 2.0 * cell.r_out_m + packing.top_margin_d * d_mean
    n = int(math.ceil(width * fill_height * FILL_FRACTION_ESTIMATE / sizes.mean_area_m2))
    rho = cell.density_2d
    m_mean = rho * sizes.mean_area_m2
    m_min = rho * math.pi * sizes.d_min_m ** 2 / 4.0
    kn = FILL_FRACTION_ESTIMATE * rho * G_M_S2 * fill_height / packing.overlap_ratio
    omega_max = math.sqrt(kn / (0.5 * m_min))
    dt = math.pi / omega_max / packing.steps_per_collision
    q = -math.log(packing.restitution) / math.pi
    omega_mean = math.sqrt(kn / (0.5 * m_mean))
    gamman = 2.0 * omega_mean * q / math.sqrt(1.0 + q * q)
    # The fall: the cloud (rain_cloud, about 0.55 solid fraction) is about 0.85/0.55 times as
    # high as the pile, its top falls the difference; rain() recomputes this from the actual cloud.
    min_steps = fall_steps(fill_height * (FILL_FRACTION_ESTIMATE / 0.55 - 1.0), dt)
    check_every = max(100, int(math.ceil(0.005 / dt)))
    max_steps = int(math.ceil(packing.max_settle_time_s / dt))
    ke_max = packing.settle_ke_ratio * m_mean * G_M_S2 * d_mean
    # drag time m_mean / gamma = the time to fall one diameter, sqrt(d/g): slow modes are
    # damped within a few of these, while the pile's weight is still carried by contacts.
    settle_gamma = m_mean / math.sqrt(d_mean / G_M_S2) if packing.settle_drag else 0.0
    return RainNumerics(n_grains=n, width_m=width, fill_height_m=fill_height, kn_n_m=kn,
                        gamman_per_s=gamman, dt_s=dt, min_steps=min_steps, check_every=check_every,
                        max_steps=max_steps, ke_mean_max_j=ke_max, skin_m=0.25 * sizes.d_min_m,
                        settle_gamma_n_s_m=settle_gamma)


def fall_steps(fall_height_m: float, dt_s: float) -> int:
    """Steps for a grain at rest to fall ``fall_height_m`` freely (the first rest check comes after)."""
    return int(math.ceil(math.sqrt(2.0 * max(fall_height_m, 0.0) / G_M_S2) / dt_s)) + 1


def read_dump(path: Path) -> dict[str, np.ndarray]:
    """A text dump written by ``write_dump ... custom`` (one snapshot), columns by name."""
    with open(path) as fh:
        lines = fh.readlines()
    for k, ln in enumerate(lines):
        if ln.startswith("ITEM: ATOMS"):
            names = ln.split()[2:]
            data = np.loadtxt(lines[k + 1:], ndmin=2)
            return {name: data[:, c] for c, name in enumerate(names)}
    raise NumericalError(f"{path}: not a LIGGGHTS dump (no ITEM: ATOMS)")


@dataclass(frozen=True, kw_only=True)
class Pile:
    """The settled pile in its own frame (x periodic in [0, width), y up from the floor)."""

    x_m: np.ndarray
    y_m: np.ndarray
    r_m: np.ndarray
    width_m: float
    steps: int
    ke_mean_j: float
    wall_time_s: float
    numerics: RainNumerics


def rain(cell: CellParams, packing: PackingParams, sizes: GrainSizes, workdir: Path,
         nprocs: int = 1, engine: str = "executable") -> Pile:
    """Draw the grains, rain them with LIGGGHTS in ``workdir``, return the settled pile."""
    num = rain_numerics(cell, packing, sizes)
    rng = np.random.default_rng(packing.seed)
    d = kernels.draw_diameters(num.n_grains, sizes.d_min_m, sizes.d_max_m, rng)
    x, y = kernels.rain_cloud(d, num.width_m, clearance_m=0.02 * sizes.d_mean_m, rng=rng)
    top = float((y + 0.5 * d).max()) + sizes.d_max_m
    min_steps = fall_steps(top - num.fill_height_m, num.dt_s)
    num = dataclasses.replace(num, min_steps=min_steps,
                              max_steps=max(num.max_steps, min_steps + num.check_every))
    # one atom type: prepare_rain.in gives its per-type properties for one
    write_data(workdir / "cloud.data", x, y, 0.5 * d, cell.density_2d, box_m=(0.0, num.width_m, 0.0, top),
               z_half_m=0.5 * sizes.d_max_m, atom_types=1, title="LIGGGHTS data file: rain cloud")
    variables = {
        "data_in": "cloud.data", "dump_out": "pile.dump",
        "kn": num.kn_n_m, "gamman": num.gamman_per_s, "dt": num.dt_s, "gravity": G_M_S2,
        "skin": num.skin_m, "min_steps": num.min_steps, "check_every": num.check_every,
        "max_steps": num.max_steps, "ke_mean_max": num.ke_mean_max_j,
        "thermo_every": num.check_every, "settle_gamma": num.settle_gamma_n_s_m,
    }
    t0 = time.perf_counter()
    script = script_path(SCRIPT)
    if engine == "library":
        log = run_library(script, variables, workdir)
    else:
        log = run_executable(script, variables, workdir, nprocs=nprocs)
    wall = time.perf_counter() - t0
    res = result_line(log, "RAIN_RESULT")
    if res.get("settled") != "1":
        try:
            ke = f"{float(res.get('ke_mean')):.3g}"
        except (TypeError, ValueError):
            ke = str(res.get("ke_mean"))
        raise NumericalError(
            f"the pile did not come to rest within max_settle_time_s={packing.max_settle_time_s} s: "
            f"mean kinetic energy per grain {ke} J > {num.ke_mean_max_j:.3g} J "
            f"after {res.get('step')} steps (log: {log}); raise [packing] max_settle_time_s")
    dump = read_dump(workdir / "pile.dump")
    if dump["x"].size != num.n_grains:
        raise NumericalError(f"{num.n_grains - dump['x'].size} grains were lost during the rain")
    return Pile(x_m=dump["x"], y_m=dump["y"], r_m=dump["radius"], width_m=num.width_m,
                steps=int(res["step"]), ke_mean_j=float(res["ke_mean"]), wall_time_s=wall,
                numerics=num)
