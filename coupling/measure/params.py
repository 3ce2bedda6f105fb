"""Thresholds and resolutions of the paper's measures (section V-VI), with their units.

Every number that decides what the measures report is a field of :class:`MeasureParams`;
nothing is hidden in the code. The defaults are the paper's thresholds where the paper
gives one (2 % compaction, porosity 0.49, solid fraction 0.5, r_max/r_min = 2) and, for the
choices the paper leaves open (how "empty" and "locally averaged" are decided from discrete
grains), values tuned for numerical grains of diameter about the plate gap (1 mm); see
docs/measures.md for the reasoning and the convergence evidence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any, Mapping

from coupling.errors import UserError


@dataclass(frozen=True, kw_only=True)
class MeasureParams:
    """Parameters of the measures. Lengths in m, areas in m^2, times in s.

    Empty region (A_i, r_i, r_min, r_max, breakthrough)
    ----------------------------------------------------
    empty_probe_radius_m : float
        A point is *empty of grains* if a probe disc of this radius [m] that contains it can
        be placed touching no grain (morphological opening of the pore space). Pores of the
        packing (smaller than the probe) are therefore not "empty". Default 0.25e-3 m, half
        the mean radius of 1 mm grains.
    empty_h_m : float
        Largest pixel size [m] of the raster on which the probe test is done (pixel centres
        are tested exactly against the discs). The pixel used is empty_probe_radius_m / n
        with n the smallest whole number giving a pixel <= empty_h_m: a probe radius that is
        a whole number of pixels avoids a quantisation error of the dilation (see
        docs/measures.md). Default 0.125e-3 m (n = 2).

    Solid fraction fields (A_c, r_c, r_d, k)
    ----------------------------------------
    fraction_h_m : float
        Pixel size [m] of the raster on which the 2D solid fraction is computed from the
        discs by exact disc/pixel overlap. Default 0.25e-3 m.
    porosity_smoothing_m : float
        Standard deviation [m] of the Gaussian that turns the pixel solid fraction into the
        "locally averaged" fraction used by r_c and r_d. Default 1.0e-3 m (one grain).
    compaction_smoothing_m : float
        Standard deviation [m] of the Gaussian used for the compaction test (A_c, k). Larger
        values average away grain-scale noise but shift the edges of the compacted zone
        (bias ~ sigma x perimeter); 1.0e-3 m minimised the error of A_c and k on the
        synthetic compacted ring (docs/measures.md). Default 1.0e-3 m.
    compaction_rel : float
        A_c counts points whose averaged solid fraction exceeds the initial one by more than
        this fraction of the initial one [1]. Paper: 0.02.
    compaction_min_initial : float
        Points whose initial averaged solid fraction is below this [1] are never counted as
        compacted (the inlet edge and the rim, where the "initial" fraction is mostly gap).
        Default 0.3.
    central_porosity : float
        r_c: the central zone is connected to the inlet through points whose averaged 2D
        porosity (1 - solid fraction) exceeds this [1]. Paper: 0.49.
    decompaction_fraction : float
        r_d: pockets where the averaged solid fraction is below this [1], not connected to
        the central zone, and not already below it initially. Paper: 0.5.
    pocket_min_area_m2 : float
        Decompaction pockets smaller than this [m^2] are ignored (noise). Default 1.0e-6 m^2
        (about one grain).

    Regime and time series
    ----------------------
    displacement_threshold_m : float
        Regime 1 ("no grain displaced"): every grain still in the cell moved less than this
        [m] from its initial position and none left the cell. Default 1.0e-4 m (a tenth of a
        grain diameter; elastic contact adjustments are micrometres).
    ratio_threshold : float
        Regime 3 when r_max / r_min of the empty region exceeds this [1]. Paper: 2.
    growth_tolerance_m : float
        Growth stop: the structure has stopped growing at time t if r_i grows by less than
        this [m] from t to the end of the series. Default 0.5e-3 m (half a grain).
    growth_tolerance_rel : float
        ... and A_i grows by less than this fraction of its final value [1]. Default 0.02.
    stable_window_s : float
        A growth stop is only reported if the series continues at least this long [s] after
        it, so that a run ended mid-growth does not look stable. Default 0.05 s.
    rim_tolerance_m : float
        The compacted front "reaches the rim" when its radius is within this [m] of r_out.
        Default 2.0e-3 m.
    """

    empty_probe_radius_m: float = 0.25e-3
    empty_h_m: float = 0.125e-3
    fraction_h_m: float = 0.25e-3
    porosity_smoothing_m: float = 1.0e-3
    compaction_smoothing_m: float = 1.0e-3
    compaction_rel: float = 0.02
    compaction_min_initial: float = 0.3
    central_porosity: float = 0.49
    decompaction_fraction: float = 0.5
    pocket_min_area_m2: float = 1.0e-6
    displacement_threshold_m: float = 1.0e-4
    ratio_threshold: float = 2.0
    growth_tolerance_m: float = 0.5e-3
    growth_tolerance_rel: float = 0.02
    stable_window_s: float = 0.05
    rim_tolerance_m: float = 2.0e-3

    def __post_init__(self) -> None:
        positive = ("empty_probe_radius_m", "empty_h_m", "fraction_h_m", "porosity_smoothing_m",
                    "compaction_smoothing_m", "displacement_threshold_m", "growth_tolerance_m",
                    "rim_tolerance_m")
        non_negative = ("compaction_rel", "compaction_min_initial", "pocket_min_area_m2",
                        "growth_tolerance_rel", "stable_window_s")
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise UserError(f"MeasureParams: {f.name} must be a finite number, got {v!r}")
        for name in positive:
            if getattr(self, name) <= 0:
                raise UserError(f"MeasureParams: {name} must be > 0, got {getattr(self, name)!r}")
        for name in non_negative:
            if getattr(self, name) < 0:
                raise UserError(f"MeasureParams: {name} must be >= 0, got {getattr(self, name)!r}")
        for name in ("central_porosity", "decompaction_fraction", "compaction_min_initial"):
            if not 0 < getattr(self, name) < 1:
                raise UserError(f"MeasureParams: {name} must lie in (0, 1), got {getattr(self, name)!r}")
        if self.ratio_threshold <= 1:
            raise UserError(f"MeasureParams: ratio_threshold must be > 1, got {self.ratio_threshold!r}")
        # The probe must be resolved by the raster, else the opening degenerates.
        if self.empty_h_m > self.empty_probe_radius_m:
            raise UserError(
                f"MeasureParams: empty_h_m={self.empty_h_m} must not exceed empty_probe_radius_m="
                f"{self.empty_probe_radius_m} (the probe must span at least one pixel)")

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> "MeasureParams":
        """Build from a mapping (e.g. a case file's ``[measure]`` table); unknown keys refused."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise UserError(f"MeasureParams: unknown key(s) {', '.join(unknown)}; "
                            f"known: {', '.join(sorted(known))}")
        return cls(**dict(values))

    @classmethod
    def for_grain_radius(cls, mean_radius_m: float, **overrides: Any) -> "MeasureParams":
        """Defaults rescaled to grains of mean radius ``mean_radius_m`` [m] (defaults assume 0.5 mm).

        Rescales the grain-scale lengths (probe, pixels, smoothing, tolerances, pocket area);
        the dimensionless thresholds keep the paper's values.
        """
        if not (isinstance(mean_radius_m, (int, float)) and math.isfinite(mean_radius_m) and mean_radius_m > 0):
            raise UserError(f"MeasureParams.for_grain_radius: mean_radius_m must be > 0, got {mean_radius_m!r}")
        s = mean_radius_m / 0.5e-3
        base = cls()
        scaled = replace(
            base,
            empty_probe_radius_m=base.empty_probe_radius_m * s, empty_h_m=base.empty_h_m * s,
            fraction_h_m=base.fraction_h_m * s, porosity_smoothing_m=base.porosity_smoothing_m * s,
            compaction_smoothing_m=base.compaction_smoothing_m * s,
            pocket_min_area_m2=base.pocket_min_area_m2 * s * s,
            displacement_threshold_m=base.displacement_threshold_m * s,
            growth_tolerance_m=base.growth_tolerance_m * s)
        return replace(scaled, **overrides) if overrides else scaled

    def to_dict(self) -> dict[str, float]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @property
    def empty_pixel_m(self) -> float:
        """The empty raster's actual pixel [m]: the probe radius over a whole number."""
        return self.empty_probe_radius_m / math.ceil(self.empty_probe_radius_m / self.empty_h_m - 1e-9)
