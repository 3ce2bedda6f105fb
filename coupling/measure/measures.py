"""The paper's measures from grains (and the initial state): A_i, r_i, r_min, r_max, A_c,
r_c, r_d, k, the compacted front, and the regime (section III, V, VI; eq. 8-9).

How the measures are decided from discrete grains (details and convergence evidence in
docs/measures.md):

- *Empty* (A_i, r_i, r_min, r_max, breakthrough): a point is empty if a probe disc of radius
  ``empty_probe_radius_m`` containing it touches no grain; the empty region is the part of
  that set reachable from the inlet hole by moving the probe. Tested exactly at the pixel
  centres of a raster of pixel ``empty_h_m``.
- *Solid fraction* (A_c, r_c, r_d, k): exact disc/pixel overlap on a raster of pixel
  ``fraction_h_m``, then a Gaussian average normalised on the annulus (std
  ``porosity_smoothing_m`` for r_c/r_d, ``compaction_smoothing_m`` for A_c); compared with
  the same computed on the initial grains.

Use :class:`Measurer` in a time loop (it caches the initial state's rasters);
:func:`measure_all` is the one-shot form.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np
from numpy.typing import NDArray

from coupling.errors import NumericalError, UserError
from coupling.grid import CellGrid
from coupling.measure import regions
from coupling.measure.params import MeasureParams
from coupling.measure.raster import check_grains, disc_blocked, disc_coverage, smoothed_fraction, support_weight

#: Keys of the dict returned by :meth:`Measurer.measure` (the names used in summary.json
#: and timeseries.csv), with units.
MEASURE_UNITS: dict[str, str] = {
    "regime": "1", "breakthrough": "bool",
    "r_i_m": "m", "r_min_m": "m", "r_max_m": "m", "ratio": "1",
    "A_i_m2": "m^2", "A_c_m2": "m^2", "k": "1", "k_density": "1",
    "r_c_m": "m", "r_d_m": "m", "r_front_m": "m",
    "max_displacement_m": "m", "n_grains": "1", "n_removed": "1",
}


def _get(snap: Any, key: str, default: Any = None) -> Any:
    if isinstance(snap, Mapping):
        return snap.get(key, default)
    return getattr(snap, key, default)


def _geometry(snap: Any) -> tuple[float, float]:
    try:
        r_in, r_out = float(_get(snap, "r_in_m")), float(_get(snap, "r_out_m"))
    except (TypeError, ValueError):
        raise UserError("snapshot: r_in_m and r_out_m (cell geometry, m) are required") from None
    return r_in, r_out


@dataclass
class MeasureFields:
    """Everything a measurement decided, for figures and debugging (rasters indexed [j, i])."""
    empty_grid: CellGrid
    fraction_grid: CellGrid
    empty: np.ndarray              # bool, on empty_grid: the empty region connected to the inlet
    coverage: np.ndarray           # pixel 2D solid fraction (exact overlap), on fraction_grid
    rho_porosity: np.ndarray       # averaged fraction for r_c / r_d (NaN off the annulus)
    rho_compaction: np.ndarray     # averaged fraction for A_c
    central: np.ndarray            # bool: zone of porosity > threshold connected to the inlet
    pockets: np.ndarray            # bool: decompaction pockets (r_d)
    compacted: np.ndarray          # bool: solid fraction up by more than compaction_rel (A_c)
    front: np.ndarray              # bool: the compacted zone connected to the centre
    front_outline: list[np.ndarray] = field(default_factory=list)  # (N, 2) polylines [m]
    values: dict[str, Any] = field(default_factory=dict)


class Measurer:
    """Measures of successive snapshots against one initial state.

    Parameters
    ----------
    initial : snapshot or mapping
        The initial state: ``x_m, y_m, r_m`` [m], optional ``id`` (int, to match grains; by
        index otherwise), ``r_in_m, r_out_m`` [m].
    params : MeasureParams
    """

    def __init__(self, initial: Any, params: MeasureParams | None = None) -> None:
        self.params = params if params is not None else MeasureParams()
        if not isinstance(self.params, MeasureParams):
            raise UserError(f"Measurer: params must be MeasureParams, got {type(self.params).__name__}")
        p = self.params
        self.r_in_m, self.r_out_m = _geometry(initial)
        x0, y0, r0 = check_grains(_get(initial, "x_m"), _get(initial, "y_m"), _get(initial, "r_m"),
                                  what="initial packing")
        # the rasters hold whole grains whose centres are inside the rim
        margin = float(r0.max())
        try:
            self.empty_grid = CellGrid(r_in_m=self.r_in_m, r_out_m=self.r_out_m, h_m=p.empty_pixel_m,
                                       margin_m=margin)
            self.fraction_grid = CellGrid(r_in_m=self.r_in_m, r_out_m=self.r_out_m, h_m=p.fraction_h_m,
                                          margin_m=margin)
        except ValueError as exc:
            raise UserError(f"Measurer: {exc}") from None
        self._x0, self._y0, self._r0 = x0, y0, r0
        self._id0 = self._ids(initial, x0.size)
        # The solid-fraction reference (support, initial coverage and its two smoothings) is
        # formed at its first use: only measure_fraction needs it, which a run calls on its
        # writer thread, so the run's own thread does not pay it at the first snapshot (at
        # full scale 0.8 of the 1.1 s this constructor took there, issue 11).
        self._fraction_lock = threading.Lock()
        self._fraction_ref: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[float, np.ndarray]] | None = None
        # The initial empty region by the same rule: its area (hole plus the ragged pockets
        # the crown cut leaves at the inlet) is what A_i subtracts, so A_i(t=0) = 0.
        eg = self.empty_grid
        er = eg.radius()
        self.annulus_e = (er >= self.r_in_m) & (er <= self.r_out_m)
        self._half_px = 0          # the empty region's window (regions.empty_region_grown)
        empty0, _, box = self._empty_region(x0, y0, r0)
        self.A_i0_m2 = float(np.count_nonzero(empty0[box] & self.annulus_e[box])) * eg.cell_area_m2

    def _fraction_reference(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[float, np.ndarray]]:
        """(support, coverage0, rho_p0, rho_c0, the support's weights by smoothing length) on
        the fraction raster, formed once (any thread)."""
        with self._fraction_lock:
            if self._fraction_ref is None:
                p, g = self.params, self.fraction_grid
                rr = g.radius()
                support = (rr >= self.r_in_m) & (rr <= self.r_out_m)
                coverage0 = disc_coverage(g, self._x0, self._y0, self._r0)
                weights: dict[float, np.ndarray] = {}
                rho_p0, rho_c0 = _smoothed_pair(g, coverage0, support, p, weights)
                self._fraction_ref = (support, coverage0, rho_p0, rho_c0, weights)
            return self._fraction_ref

    @staticmethod
    def _ids(snap: Any, n: int) -> np.ndarray | None:
        ids = _get(snap, "id")
        if ids is None:
            return None
        ids = np.asarray(ids).ravel()
        if ids.size != n:
            raise UserError(f"snapshot: id has {ids.size} entries for {n} grains")
        return ids.astype(np.int64)

    def _displacement(self, x: NDArray[np.float64], y: NDArray[np.float64],
                      ids: NDArray[np.int64] | None) -> tuple[float, int]:
        """Largest displacement [m] of grains present in both states, and initial grains gone."""
        if ids is None or self._id0 is None:
            if x.size != self._x0.size:
                raise UserError("snapshot: grain count changed and no grain ids given; "
                                "cannot match grains to the initial state (store 'id')")
            return float(np.max(np.hypot(x - self._x0, y - self._y0))), 0
        order = np.argsort(self._id0)
        pos = np.searchsorted(self._id0, ids, sorter=order)
        pos = np.clip(pos, 0, self._id0.size - 1)
        k = order[pos]
        found = self._id0[k] == ids
        # A grain unknown to the initial state (none in a normal run) counts as displaced.
        d = np.where(found, np.hypot(x - self._x0[k], y - self._y0[k]), np.inf)
        n_gone = int(self._id0.size - np.count_nonzero(found))
        return (float(d.max()) if d.size else 0.0), n_gone

    def fields(self, snap: Any) -> MeasureFields:
        """All regions and measures of one snapshot (see MeasureFields)."""
        values, empty, eg = self._empty_part(snap)
        g, cov, out = self._fraction_part(snap)
        fr = out.pop("_fields")
        values = merge_values(values, self._fraction_values(values["A_i_m2"], out))
        return MeasureFields(empty_grid=eg, fraction_grid=g, empty=empty, coverage=cov,
                             front_outline=regions.front_outline(g, fr["front"]), values=values, **fr)

    def measure(self, snap: Any) -> dict[str, Any]:
        """The measures of one snapshot as a dict (keys: MEASURE_UNITS, plus t_s if given)."""
        return merge_values(self.measure_empty(snap), self.measure_fraction(snap, None))

    def measure_empty(self, snap: Any) -> dict[str, Any]:
        """The measures of the empty structure and the grains (regime, breakthrough, r_i, r_min,
        r_max, ratio, A_i, max_displacement, n_grains, n_removed; t_s if given): what a run
        needs to decide whether it stops at this snapshot. The rest is measure_fraction's."""
        return self._empty_part(snap)[0]

    def measure_fraction(self, snap: Any, A_i_m2: float | None) -> dict[str, Any]:
        """The solid-fraction measures of one snapshot (A_c, k, k_density, r_c, r_d, r_front);
        ``A_i_m2`` (from measure_empty) gives k = A_i / A_c (None: measured here again).
        Reads only the snapshot and this Measurer's initial state: a run may compute it on
        another thread while it goes on (coupling/run/observe.py)."""
        if A_i_m2 is None:
            A_i_m2 = self._empty_part(snap)[0]["A_i_m2"]
        out = self._fraction_part(snap)[2]
        out.pop("_fields")
        return self._fraction_values(A_i_m2, out)

    def _checked_grains(self, snap: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r_in, r_out = _geometry(snap)
        if not (math.isclose(r_in, self.r_in_m) and math.isclose(r_out, self.r_out_m)):
            raise UserError(f"snapshot: cell geometry (r_in {r_in}, r_out {r_out}) differs from the "
                            f"initial state's ({self.r_in_m}, {self.r_out_m})")
        return check_grains(_get(snap, "x_m"), _get(snap, "y_m"), _get(snap, "r_m"), what="snapshot")

    def _empty_region(self, x: np.ndarray, y: np.ndarray, r: np.ndarray
                      ) -> tuple[np.ndarray, bool, tuple[slice, slice]]:
        """regions.empty_region of these grains on the empty raster, on a window that starts as
        large as the last snapshot's needed (cavities grow; the pixels are the same anyway),
        and the box outside which it is empty (regions.empty_region_grown)."""
        eg, probe = self.empty_grid, self.params.empty_probe_radius_m
        empty, breakthrough, self._half_px, box = regions.empty_region_grown(
            eg, lambda window: disc_blocked(eg, x, y, r, probe, window=window), probe, self._half_px)
        return empty, breakthrough, box

    def _empty_part(self, snap: Any) -> tuple[dict[str, Any], np.ndarray, CellGrid]:
        p = self.params
        r_out = self.r_out_m
        x, y, r = self._checked_grains(snap)
        ids = self._ids(snap, x.size)
        max_disp, n_removed = self._displacement(x, y, ids)

        # Empty region (A_i, r_i, r_min, r_max, breakthrough).
        eg = self.empty_grid
        empty, breakthrough, box = self._empty_region(x, y, r)
        # on the box of the empty pixels: the whole raster's counts (issue 11)
        A_i = float(np.count_nonzero(empty[box] & self.annulus_e[box])) * eg.cell_area_m2 - self.A_i0_m2
        r_min, r_max = regions.boundary_radii(eg, empty, box)
        if breakthrough:
            r_max = r_out

        ratio = r_max / r_min if r_min > 0 else float("inf")
        if max_disp < p.displacement_threshold_m and n_removed == 0:
            regime = 1
        elif breakthrough:
            regime = 4
        elif ratio > p.ratio_threshold:
            regime = 3
        else:
            regime = 2
        values = {
            "regime": regime, "breakthrough": breakthrough,
            "r_i_m": r_max, "r_min_m": r_min, "r_max_m": r_max, "ratio": ratio,
            "A_i_m2": A_i, "max_displacement_m": max_disp, "n_grains": int(x.size), "n_removed": n_removed,
        }
        t = _get(snap, "t_s")
        if t is not None:
            values = {"t_s": float(np.asarray(t))} | values
        return values, empty, eg

    def _fraction_part(self, snap: Any) -> tuple[CellGrid, np.ndarray, dict[str, Any]]:
        # Solid-fraction measures (A_c, r_c, r_d, k).
        x, y, r = self._checked_grains(snap)
        g = self.fraction_grid
        support, coverage0, rho_p0, rho_c0, weights = self._fraction_reference()
        cov = disc_coverage(g, x, y, r)
        out = fraction_measures_on(g, cov, coverage0, self.params, support=support,
                                   rho_p0=rho_p0, rho_c0=rho_c0, weights=weights)
        return g, cov, out

    @staticmethod
    def _fraction_values(A_i_m2: float, out: dict[str, Any]) -> dict[str, Any]:
        A_c = out["A_c_m2"]
        return {"A_c_m2": A_c, "k": A_i_m2 / A_c if A_c > 0 else float("nan"), "k_density": out["k_density"],
                "r_c_m": out["r_c_m"], "r_d_m": out["r_d_m"], "r_front_m": out["r_front_m"]}


def merge_values(empty: dict[str, Any], fraction: dict[str, Any]) -> dict[str, Any]:
    """measure_empty's and measure_fraction's values as one dict in MEASURE_UNITS order (t_s
    first if given): the columns of timeseries.csv."""
    both = {**empty, **fraction}
    head = {"t_s": both["t_s"]} if "t_s" in both else {}
    return head | {k: both[k] for k in MEASURE_UNITS if k in both}


def measure_all(snapshot: Any, initial_snapshot: Any, params: MeasureParams | None = None) -> dict[str, Any]:
    """One-shot measures of ``snapshot`` against ``initial_snapshot`` (see Measurer)."""
    return Measurer(initial_snapshot, params).measure(snapshot)


def _check_field(grid: CellGrid, a: Any, name: str, support: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.shape != grid.shape:
        raise UserError(f"{name}: shape {a.shape} does not match the grid {grid.shape}: the grid does "
                        f"not cover the cell as the field was computed (r_out {grid.r_out_m} m, h {grid.h_m} m)")
    bad = ~np.isfinite(a) & support
    if bad.any():
        raise NumericalError(f"{name}: {int(bad.sum())} non-finite value(s) (NaN/inf) inside the cell")
    if (a[support] < 0).any():
        raise UserError(f"{name}: negative solid fraction inside the cell (min {a[support].min():.3g})")
    return a


def _smoothed_pair(grid: CellGrid, rho: np.ndarray, support: np.ndarray, params: MeasureParams,
                   weights: dict[float, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(porosity-smoothed, compaction-smoothed) ``rho`` on ``support``, with the support's
    weights by smoothing length (``weights``, filled here where missing); one smoothing when
    the two lengths are equal (the defaults): the same numbers."""
    sp, sc = params.porosity_smoothing_m, params.compaction_smoothing_m
    for sigma in (sp, sc):
        if sigma not in weights:
            weights[sigma] = support_weight(grid, support, sigma)
    rho_p = smoothed_fraction(grid, rho, support, sp, weight=weights[sp])
    rho_c = rho_p if sc == sp else smoothed_fraction(grid, rho, support, sc, weight=weights[sc])
    return rho_p, rho_c


def fraction_measures_on(grid: CellGrid, rho: Any, rho0: Any, params: MeasureParams, *,
                         support: np.ndarray | None = None, rho_p0: np.ndarray | None = None,
                         rho_c0: np.ndarray | None = None,
                         weights: dict[float, np.ndarray] | None = None) -> dict[str, Any]:
    """A_c, r_c, r_d, r_front and k_density from a gridded 2D solid fraction and its initial one.

    Works on any CellGrid: the fine measurement raster (what Measurer uses) or the pressure
    grid's ``solid_fraction_2d`` (coarser; the smoothing lengths are in metres either way).
    Returns a dict with A_c_m2 [m^2], r_c_m, r_d_m, r_front_m [m] (NaN when absent),
    k_density [1] (eq. 9: mean relative rise of the solid fraction in the compacted front
    zone), and '_fields' (the masks, used by Measurer). ``weights``: the support's
    ``support_weight`` by smoothing length, kept by a caller that measures many snapshots on
    one support (filled here when missing). When the porosity and compaction smoothing
    lengths are equal (the defaults) the field is smoothed once for both: the same numbers.
    """
    p = params
    if support is None:
        rr = grid.radius()
        support = (rr >= grid.r_in_m) & (rr <= grid.r_out_m)
    rho = _check_field(grid, rho, "solid_fraction_2d", support)
    rho0 = _check_field(grid, rho0, "initial solid_fraction_2d", support)
    weights = {} if weights is None else weights
    if rho_p0 is None or rho_c0 is None:
        p0, c0 = _smoothed_pair(grid, rho0, support, p, weights)
        rho_p0 = p0 if rho_p0 is None else rho_p0
        rho_c0 = c0 if rho_c0 is None else rho_c0
    if not (rho0[support] > 0).any():
        raise UserError("initial solid fraction is zero everywhere in the cell: empty initial packing")
    rho_p, rho_c = _smoothed_pair(grid, rho, support, p, weights)
    central = regions.central_zone(grid, rho_p, p.central_porosity)
    pockets = regions.decompaction_pockets(grid, rho_p, rho_p0, central, p.decompaction_fraction,
                                           p.pocket_min_area_m2)
    compacted = regions.compacted_region(rho_c, rho_c0, p.compaction_rel, p.compaction_min_initial) & support
    # 3 sigma: the Gaussian's reach, beyond the ~1.5 sigma band that smoothing leaves
    # between the emptied zone and the first compacted pixel.
    front = regions.front_zone(grid, compacted, central, 3.0 * p.compaction_smoothing_m)
    s0 = float(rho0[front].sum())
    k_density = float(rho[front].sum() - s0) / s0 if s0 > 0 else float("nan")
    return {
        "A_c_m2": float(np.count_nonzero(compacted)) * grid.cell_area_m2,
        "r_c_m": regions.outer_radius(grid, central),
        "r_d_m": regions.inner_radius(grid, pockets),
        "r_front_m": regions.outer_radius(grid, front),
        "k_density": k_density,
        "_fields": {"rho_porosity": rho_p, "rho_compaction": rho_c, "central": central,
                    "pockets": pockets, "compacted": compacted, "front": front},
    }


def fraction_measures(grid: CellGrid, solid_fraction_2d: Any, initial_solid_fraction_2d: Any,
                      params: MeasureParams | None = None) -> dict[str, float]:
    """Public form of :func:`fraction_measures_on` without the masks."""
    out = fraction_measures_on(grid, solid_fraction_2d, initial_solid_fraction_2d, params or MeasureParams())
    out.pop("_fields")
    return out
