"""PNG figures in the manner of the paper (matplotlib, Agg backend).

- ``fig08_pressure.png``   (Fig. 8/11): overpressure map, green at 0 to red at half the
  inlet overpressure and above, grains in black; four times of the run.
- ``fig09_permeability.png`` (Fig. 9): (1-rho)^3/rho^2 (proportional to kappa, eq. 3) from
  blue (0) to red (2.67, i.e. rho_2D = 0.5), black above; white line: compacted front.
- ``fig10_areas.png``      (Fig. 10): a) the empty region A_i (blue) b) the compacted
  region A_c (red), over the grains, at the last snapshot.
- ``fig12_radii.png``      (Fig. 12): permeability map with the circles r_i, r_c, r_d.
- ``fig13_radii.png``      (Fig. 13-14): r_i, r_c, r_d and the compacted front radius
  against time, with the times at which the front reaches the rim, growth stops and the
  finger breaks through.
- ``fig17_areas.png``      (Fig. 17): A_i and k A_c against time.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.collections import EllipseCollection  # noqa: E402
from matplotlib.colors import LinearSegmentedColormap, ListedColormap  # noqa: E402

import numpy as np  # noqa: E402

from coupling.io.atomic import atomic_path  # noqa: E402
from coupling.io.snapshots import Snapshot  # noqa: E402
from coupling.io.vtk import permeability_factor  # noqa: E402
from coupling.measure import MeasureFields  # noqa: E402

PRESSURE_CMAP = LinearSegmentedColormap.from_list("green_red", ["#1a9e1a", "#f0e020", "#e01010"])
PERM_CMAP = plt.get_cmap("jet").with_extremes(over="black")
PERM_MAX = float(permeability_factor(np.array(0.5)))     # rho_2D = 0.5 -> 2.67


def _save(fig, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return path


def _finite(v: Any) -> bool:
    return v is not None and isinstance(v, (int, float, np.floating, np.integer)) and math.isfinite(float(v))


def _draw_grains(ax, snap: Snapshot, color="black", alpha=1.0) -> None:
    d = 2 * np.asarray(snap.r_m)
    ax.add_collection(EllipseCollection(d, d, np.zeros_like(d), units="xy", offsets=np.c_[snap.x_m, snap.y_m],
                                        offset_transform=ax.transData, facecolors=color, edgecolors="none",
                                        alpha=alpha))


def _frame(ax, snap: Snapshot, view_m: float, title: str) -> None:
    th = np.linspace(0, 2 * np.pi, 400)
    for r in (snap.r_in_m, snap.r_out_m):
        ax.plot(r * np.cos(th), r * np.sin(th), color="0.3", lw=0.6)
    ax.set_xlim(-view_m, view_m)
    ax.set_ylim(-view_m, view_m)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x [m]", fontsize=8)
    ax.set_ylabel("y [m]", fontsize=8)
    ax.tick_params(labelsize=7)


def _extent(grid) -> list[float]:
    e = grid.edges
    return [e[0], e[-1], e[0], e[-1]]


def _in_cell(grid, a: np.ndarray) -> np.ndarray:
    return np.ma.masked_where(grid.outside_mask(), a)


def _overpressure_scale(snap: Snapshot) -> float:
    dp = snap.get("overpressure_pa")
    if dp is None:
        dp = float(np.nanmax(snap.pressure_pa)) - snap.p_atm
    return max(0.5 * float(dp), 1e-9)


def pressure_maps(path: Path, snaps: Sequence[Snapshot], view_m: float) -> Path:
    fig, axes = plt.subplots(2, 2, figsize=(9, 8.4), constrained_layout=True)
    for ax, s, lab in zip(axes.flat, snaps, "abcd"):
        g = s.grid
        vmax = _overpressure_scale(s)
        im = ax.imshow(_in_cell(g, s.pressure_pa - s.p_atm), origin="lower", extent=_extent(g), cmap=PRESSURE_CMAP,
                       vmin=0.0, vmax=vmax, interpolation="nearest")
        _draw_grains(ax, s)
        _frame(ax, s, view_m, f"{lab}) t = {1e3 * s.t_s:.1f} ms")
    for ax in list(axes.flat)[len(snaps):]:
        ax.axis("off")
    fig.colorbar(im, ax=axes, shrink=0.8, label="overpressure [Pa] (red: >= half the inlet overpressure)")
    return _save(fig, path)


def _perm_panel(ax, s: Snapshot):
    g = s.grid
    return ax.imshow(_in_cell(g, permeability_factor(s.solid_fraction_2d)), origin="lower", extent=_extent(g),
                     cmap=PERM_CMAP, vmin=0.0, vmax=PERM_MAX, interpolation="nearest")


def permeability_maps(path: Path, snaps: Sequence[Snapshot], mfields: Sequence[MeasureFields], view_m: float) -> Path:
    fig, axes = plt.subplots(2, 2, figsize=(9, 8.4), constrained_layout=True)
    for ax, s, mf, lab in zip(axes.flat, snaps, mfields, "abcd"):
        im = _perm_panel(ax, s)
        for k, line in enumerate(mf.front_outline[:1]):
            ax.plot(line[:, 0], line[:, 1], color="white", lw=1.2, label="compacted front" if k == 0 else None)
        _frame(ax, s, view_m, f"{lab}) t = {1e3 * s.t_s:.1f} ms")
        if mf.front_outline:
            ax.legend(loc="upper right", fontsize=7, facecolor="0.6")
    for ax in list(axes.flat)[len(snaps):]:
        ax.axis("off")
    fig.colorbar(im, ax=axes, shrink=0.8, extend="max",
                 label=r"$(1-\rho)^3/\rho^2 \propto \kappa$, $\rho=\frac{2}{3}\rho_{2D}$ (black: $\rho_{2D}<0.5$)")
    return _save(fig, path)


def area_maps(path: Path, s: Snapshot, mf: MeasureFields, view_m: float) -> Path:
    fig, axes = plt.subplots(1, 2, figsize=(11, 5.4), constrained_layout=True)
    v = mf.values
    eg, fg = mf.empty_grid, mf.fraction_grid
    blue = ListedColormap(["#2060ff"])
    red = ListedColormap(["#e02020"])
    for ax, (mask, grid, cmap, title) in zip(axes, (
            (mf.empty & (eg.radius() >= eg.r_in_m), eg, blue, f"a) empty region, A_i = {1e4 * v['A_i_m2']:.3g} cm$^2$"),
            (mf.compacted, fg, red, f"b) compacted region, A_c = {1e4 * v['A_c_m2']:.3g} cm$^2$"))):
        _draw_grains(ax, s, color="0.55")
        ax.imshow(np.ma.masked_where(~mask, mask.astype(float)), origin="lower", extent=_extent(grid), cmap=cmap,
                  vmin=0, vmax=1, alpha=0.6, interpolation="nearest", zorder=3)
        _frame(ax, s, view_m, f"{title}   (t = {1e3 * s.t_s:.1f} ms)")
    return _save(fig, path)


def radii_map(path: Path, s: Snapshot, mf: MeasureFields, view_m: float) -> Path:
    fig, ax = plt.subplots(figsize=(7.5, 6.6), constrained_layout=True)
    im = _perm_panel(ax, s)
    th = np.linspace(0, 2 * np.pi, 400)
    v = mf.values
    for key, style, col in (("r_i_m", "-", "white"), ("r_c_m", "--", "magenta"), ("r_d_m", ":", "cyan")):
        if _finite(v.get(key)):
            r = float(v[key])
            ax.plot(r * np.cos(th), r * np.sin(th), style, color=col, lw=1.5, label=f"{key[:3]} = {1e3 * r:.1f} mm")
        else:
            ax.plot([], [], style, color=col, label=f"{key[:3]}: none")
    _frame(ax, s, view_m, f"t = {1e3 * s.t_s:.1f} ms, regime {v['regime']}")
    ax.legend(loc="upper right", fontsize=8, facecolor="0.6")
    fig.colorbar(im, ax=ax, shrink=0.8, extend="max", label=r"$(1-\rho)^3/\rho^2 \propto \kappa$")
    return _save(fig, path)


def _col(rows: Sequence[Mapping[str, Any]], key: str) -> np.ndarray:
    return np.array([np.nan if r.get(key) is None else float(r.get(key)) for r in rows], dtype=float)


def _vlines(ax, summary: Mapping[str, Any]) -> None:
    for key, col, lab in (("t_front_at_rim_s", "tab:blue", "front reaches rim"),
                          ("t_stable_s", "0.4", "growth stops"), ("t_breakthrough_s", "tab:red", "breakthrough")):
        if _finite(summary.get(key)):
            ax.axvline(float(summary[key]), color=col, ls="--", lw=1, label=f"{lab} ({summary[key]:.3g} s)")


def radii_series(path: Path, rows: Sequence[Mapping[str, Any]], summary: Mapping[str, Any], r_out_m: float) -> Path:
    t = _col(rows, "t_s")
    fig, ax = plt.subplots(figsize=(7.5, 4.8), constrained_layout=True)
    for key, style, lab in (("r_i_m", "o-", "$r_i$ (empty)"), ("r_c_m", "s-", "$r_c$ (porosity > 0.49)"),
                            ("r_d_m", "v-", "$r_d$ (decompaction)"), ("r_front_m", "^-", "compacted front")):
        ax.plot(t, 1e3 * _col(rows, key), style, ms=3, lw=1, label=lab)
    ax.axhline(1e3 * r_out_m, color="k", lw=0.8, label="rim")
    _vlines(ax, summary)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("radius [mm]")
    ax.set_title(f"radii against time (regime {summary.get('regime')})")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def area_series(path: Path, rows: Sequence[Mapping[str, Any]], summary: Mapping[str, Any]) -> Path:
    t = _col(rows, "t_s")
    A_i, A_c, k = _col(rows, "A_i_m2"), _col(rows, "A_c_m2"), _col(rows, "k")
    # k of eq. 9 is a property of the stopped structure: the median over the snapshots before
    # any breakthrough (after it the finger's erosion inflates A_i).
    before = ~(np.nan_to_num(_col(rows, "breakthrough"), nan=0.0) > 0)
    before &= np.cumsum(~before) == 0
    good = np.isfinite(k) & before & (A_c > 0)
    k_ref = float(np.median(k[good])) if good.any() else float("nan")
    fig, ax = plt.subplots(figsize=(7.5, 4.8), constrained_layout=True)
    ax.plot(t, 1e4 * A_i, "o-", ms=3, label="$A_i$ (empty)")
    ax.plot(t, 1e4 * k_ref * A_c, "s-", ms=3, label=f"$k A_c$, k = {k_ref:.3g} (median before breakthrough)")
    ax.plot(t, 1e4 * A_c, ":", color="0.5", label="$A_c$ (compacted)")
    _vlines(ax, summary)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("area [cm$^2$]")
    ax.set_title("empty area and scaled compacted area (eq. 8-9)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def view_radius(rows: Sequence[Mapping[str, Any]], r_in_m: float, r_out_m: float) -> float:
    """Half width of the map panels [m]: the whole cell if decompaction pockets or a
    breakthrough exist, else three times the largest structure (at least 8 r_in)."""
    last = rows[-1]
    if _finite(last.get("r_d_m")) or last.get("breakthrough"):
        return 1.02 * r_out_m
    big = max([float(last[k]) for k in ("r_i_m", "r_c_m", "r_front_m") if _finite(last.get(k))] + [r_in_m])
    return min(1.02 * r_out_m, max(3.0 * big, 8.0 * r_in_m))


def write_figures(run_dir: str | os.PathLike, snaps: Sequence[Snapshot], mfields: Sequence[MeasureFields],
                  rows: Sequence[Mapping[str, Any]], summary: Mapping[str, Any],
                  view_radius_m: float | None = None) -> list[Path]:
    """Write the six figures into RUN_DIR/figures/.

    ``snaps``/``mfields``: up to four snapshots (time order) and their MeasureFields for
    the maps (the last is used for Fig. 10 and 12); ``rows``: the measures of every
    snapshot (dicts as from Measurer.measure, with t_s); ``summary``: summarize_series.
    """
    fdir = Path(run_dir) / "figures"
    s_last, m_last = snaps[-1], mfields[-1]
    view = view_radius_m if view_radius_m else view_radius(rows, s_last.r_in_m, s_last.r_out_m)
    return [
        pressure_maps(fdir / "fig08_pressure.png", snaps, view),
        permeability_maps(fdir / "fig09_permeability.png", snaps, mfields, view),
        area_maps(fdir / "fig10_areas.png", s_last, m_last, view),
        radii_map(fdir / "fig12_radii.png", s_last, m_last, view),
        radii_series(fdir / "fig13_radii.png", rows, summary, s_last.r_out_m),
        area_series(fdir / "fig17_areas.png", rows, summary),
    ]
