"""Parameters of the preparation stage (paper section IV.B), read from the case file.

Two tables of ``cases/<name>/case.toml`` belong here:

- ``[cell]``    -> :class:`CellParams`    (the Hele-Shaw cell: inlet, rim, plate gap);
- ``[packing]`` -> :class:`PackingParams` (grains, raining, settling, shrink).

Other tables of the case file belong to other stages and are not read here. All lengths in
metres, times in seconds, energies in joules (of the grain *column*, see common conventions).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional

from coupling.config import CASE_TABLES, from_table, read_toml, require_positive
from coupling.errors import UserError
from coupling.constants import RHO_GLASS_KG_M3

#: Density of the glass beads [kg/m^3] (common conventions).
#: Standard gravity [m/s^2].
G_M_S2 = 9.81

METHODS = ("rain", "geometric")


@dataclass(frozen=True, kw_only=True)
class CellParams:
    """The radial Hele-Shaw cell (``[cell]`` table).

    Parameters
    ----------
    r_in_m : float
        Radius of the inlet hole [m] (experiment: 3e-3).
    r_out_m : float
        Radius of the open outer rim [m] (experiment: 0.225).
    gap_m : float
        Plate separation d [m] (experiment: 1e-3); sets the mean grain diameter and the
        grain mass (m_i = (2/3) rho_glass d pi r_i^2).
    """

    r_in_m: float = 3e-3
    r_out_m: float = 0.225
    gap_m: float = 1e-3

    def __post_init__(self) -> None:
        require_positive(self, "r_in_m", "r_out_m", "gap_m")
        if self.r_in_m >= self.r_out_m:
            raise ValueError(f"r_in_m={self.r_in_m} must be smaller than r_out_m={self.r_out_m}")

    @property
    def annulus_area_m2(self) -> float:
        """pi (r_out^2 - r_in^2) [m^2]: the area the 2D packing fraction is measured on."""
        return math.pi * (self.r_out_m ** 2 - self.r_in_m ** 2)

    @property
    def density_2d(self) -> float:
        """LIGGGHTS ``density`` for ``dimension 2`` (mass = pi r^2 density) [kg/m^2 per column].

        (2/3) rho_glass d: the mass of the column of real beads a numerical disc stands for
        (common conventions; rho_3D = (2/3) rho_2D, paper IV.A).
        """
        return (2.0 / 3.0) * RHO_GLASS_KG_M3 * self.gap_m


@dataclass(frozen=True, kw_only=True)
class PackingParams:
    """How the packing is made (``[packing]`` table).

    Parameters
    ----------
    seed : int
        Seed of every random draw (diameters, positions of the raining grains). >= 0.
    method : str
        ``"rain"`` (default): DEM raining of soft frictionless discs with LIGGGHTS under gravity.
        ``"geometric"``: the paper's rule (IV.B): discs dropped one by one fall vertically and
        roll without friction on the pile to the first geometrically stable position.
    d_mean_m : float or None
        Mean grain diameter [m]; None (key omitted) means the plate gap (paper IV.A).
    d_ratio : float
        d_max / d_min of the flat diameter distribution (paper: 2). >= 1.
    shrink : bool
        Shrink all radii by one factor after the cut to reach ``target_fraction_2d`` (eq. 7).
    target_fraction_2d : float
        Target 2D packing fraction after the shrink: total disc area / annulus area
        pi (r_out^2 - r_in^2) (paper: about 0.75). In (0, 1).
    close_packed_deviation : float or None
        Eq. 7 read literally: shrink to (1 - this) times the fraction the stacking reached
        (after the cut), rho_0 = (1 - dev) rho_c, so that the packing is as far below its own
        close packing as the experiment's (paper: 0.032). Replaces target_fraction_2d when
        set; None (default) keeps target_fraction_2d. The paper quotes both 0.032 and "about
        0.75", which for the stacking here (0.806) disagree: 0.78 against 0.75.
    restitution : float
        Normal coefficient of restitution of grain-grain contacts during the DEM rain, for the
        mean pair (the paper's rule is perfectly inelastic; a small value stands for that).
    overlap_ratio : float
        Stiffness rule: kn is set so that the floor's hydrostatic load per grain,
        rho_2D g H_pile d_mean (rho_2D: areal mass), compresses a contact by this fraction
        of d_mean. Overlaps in the settled pile are reported (summary.json).
    steps_per_collision : float
        Time step = pi / omega_0 of the lightest pair divided by this (>= 5).
    settle_ke_ratio : float
        The pile is at rest when the mean kinetic energy per grain is below
        settle_ke_ratio * m_mean g d_mean (m_mean: mass of the mean-area grain).
    settle_drag : bool
        After the fall, a weak background drag (time m_mean/gamma = sqrt(d_mean/g)) helps the
        frictionless pile come to rest; it does not act while the grains fall and land.
    max_settle_time_s : float
        Physical time allowed for the fall and the settling; beyond it the rain fails.
    top_margin_d : float
        The pile is filled this many mean diameters above the top of the square that is cut
        out (the loose surface layer stays out of the cell).
    """

    seed: int = 1
    method: str = "rain"
    d_mean_m: Optional[float] = None
    d_ratio: float = 2.0
    shrink: bool = True
    target_fraction_2d: float = 0.75
    close_packed_deviation: Optional[float] = None
    restitution: float = 0.1
    overlap_ratio: float = 0.008
    steps_per_collision: float = 8.0
    settle_ke_ratio: float = 1e-5
    settle_drag: bool = True
    max_settle_time_s: float = 2.0
    top_margin_d: float = 4.0

    def __post_init__(self) -> None:
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        if self.d_mean_m is not None:
            require_positive(self, "d_mean_m")
        require_positive(self, "d_ratio", "target_fraction_2d", "restitution", "overlap_ratio",
                  "steps_per_collision", "settle_ke_ratio", "max_settle_time_s", "top_margin_d")
        if self.d_ratio < 1.0:
            raise ValueError(f"d_ratio = d_max/d_min must be >= 1, got {self.d_ratio!r}")
        if self.close_packed_deviation is not None and not 0.0 < self.close_packed_deviation < 1.0:
            raise ValueError(f"close_packed_deviation must be in (0, 1), got {self.close_packed_deviation!r}")
        if not self.target_fraction_2d < 1.0:
            raise ValueError(f"target_fraction_2d must be in (0, 1), got {self.target_fraction_2d!r}")
        if not self.restitution < 1.0:
            raise ValueError(f"restitution must be in (0, 1), got {self.restitution!r}")
        if not self.overlap_ratio <= 0.05:
            raise ValueError(f"overlap_ratio must be <= 0.05 (grains must stay nearly rigid), "
                             f"got {self.overlap_ratio!r}")
        if self.steps_per_collision < 5.0:
            raise ValueError(f"steps_per_collision must be >= 5, got {self.steps_per_collision!r}")


@dataclass(frozen=True, kw_only=True)
class GrainSizes:
    """Resolved flat diameter distribution [m]: uniform on [d_min_m, d_max_m]."""

    d_min_m: float
    d_max_m: float

    @property
    def d_mean_m(self) -> float:
        return 0.5 * (self.d_min_m + self.d_max_m)

    @property
    def mean_area_m2(self) -> float:
        """E[pi d^2 / 4] for d uniform on [d_min, d_max]."""
        a, b = self.d_min_m, self.d_max_m
        return math.pi / 4.0 * (a * a + a * b + b * b) / 3.0


def grain_sizes(cell: CellParams, packing: PackingParams) -> GrainSizes:
    """Bounds of the flat distribution: mean d_mean (default: the gap), d_max = d_ratio d_min."""
    d_mean = cell.gap_m if packing.d_mean_m is None else packing.d_mean_m
    d_min = 2.0 * d_mean / (1.0 + packing.d_ratio)
    return GrainSizes(d_min_m=d_min, d_max_m=packing.d_ratio * d_min)


def load_case(path: str | Path) -> tuple[CellParams, PackingParams]:
    """Read ``[cell]`` and ``[packing]`` of a case file (or case folder), strictly.

    The other tables are left to their owners (not read), but a table no stage knows is
    refused here as well: a misspelt ``[pakcing]`` would otherwise make the packing with
    every default, without a word.
    """
    p = Path(path)
    if p.is_dir():
        p = p / "case.toml"
    data: Mapping[str, Any] = read_toml(p)
    for name in data:
        if name not in CASE_TABLES:
            raise UserError(f"{p}: unknown table [{name}] (valid: {', '.join(CASE_TABLES)})")
    for name in ("cell", "packing"):
        if name in data and not isinstance(data[name], dict):
            raise UserError(f"{p}: [{name}] must be a table")
    cell = from_table(CellParams, data.get("cell"), f"{p} [cell]")
    packing = from_table(PackingParams, data.get("packing"), f"{p} [packing]")
    return cell, packing
