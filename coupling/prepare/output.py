"""Files of a packing folder: LIGGGHTS data file, portable copies, summary, picture.

Only the driver calls these (rank 0, one process); nothing here computes physics.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from coupling.engine.datafile import write_data

DATA_FILE = "packing.data"
NPZ_FILE = "packing.npz"
CSV_FILE = "packing.csv"
SUMMARY_FILE = "summary.json"
PICTURE_FILE = "packing.png"
RAW_PILE_FILE = "pile_raw.npz"
FILES = (DATA_FILE, NPZ_FILE, CSV_FILE, SUMMARY_FILE, PICTURE_FILE)


def write_packing_files(folder: Path, x_m: np.ndarray, y_m: np.ndarray, r_m: np.ndarray,
                        density: float, half_width_m: float, z_half_m: float) -> None:
    """packing.data (atom_style sphere, 2D, one type), packing.npz and packing.csv.

    Coordinates are centred on the inlet (origin). The data file's box is the square
    [-half_width_m, half_width_m]^2, z in [-z_half_m, z_half_m] (2D: all z = 0).
    """
    write_data(folder / DATA_FILE, x_m, y_m, r_m, density,
               box_m=(-half_width_m, half_width_m, -half_width_m, half_width_m), z_half_m=z_half_m,
               atom_types=1, title="LIGGGHTS data file: heleshaw packing (atom_style sphere, dimension 2, SI units)")
    np.savez(folder / NPZ_FILE, x_m=x_m, y_m=y_m, r_m=r_m)
    np.savetxt(folder / CSV_FILE, np.column_stack([x_m, y_m, r_m]), delimiter=",",
               fmt="%.17g", header="x_m,y_m,r_m", comments="")


def write_summary(folder: Path, summary: Mapping[str, Any]) -> None:
    with open(folder / SUMMARY_FILE, "w") as fh:
        json.dump(summary, fh, indent=2, sort_keys=False)
        fh.write("\n")


def read_summary(folder: Path) -> dict[str, Any] | None:
    p = folder / SUMMARY_FILE
    if not p.is_file():
        return None
    try:
        with open(p) as fh:
            return json.load(fh)
    except (OSError, json.JSONDecodeError):
        return None


def write_picture(folder: Path, x_m: np.ndarray, y_m: np.ndarray, r_m: np.ndarray,
                  r_in_m: float, r_out_m: float, profile_y_m: np.ndarray | None,
                  profile: np.ndarray | None, title: str) -> None:
    """packing.png: the discs (left) and the pile's 2D fraction versus height (right)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import EllipseCollection
    from matplotlib.ticker import FuncFormatter

    d_mean = 2.0 * float(np.mean(r_m)) if r_m.size else r_out_m / 10
    zoom = min(r_out_m, 20.0 * d_mean)       # side of the close-up window [m]
    fig, axes = plt.subplots(1, 3, figsize=(15, 5.6), gridspec_kw={"width_ratios": [1.6, 1, 0.9]})
    ax, axz, ax2 = axes
    offsets = np.column_stack([x_m, y_m])
    for a in (ax, axz):
        a.add_collection(EllipseCollection(2 * r_m, 2 * r_m, np.zeros_like(r_m), units="xy",
                                           offsets=offsets, offset_transform=a.transData,
                                           facecolors="0.35", edgecolors="none"))
        a.set_aspect("equal")
        a.set_xlabel("x [m]")
    t = np.linspace(0, 2 * np.pi, 400)
    for rad in (r_in_m, r_out_m):
        for a in (ax, axz):
            a.plot(rad * np.cos(t), rad * np.sin(t), color="tab:red", lw=0.6)
    # gravity during the filling, drawn in the empty top-left corner (outside the rim)
    ax.annotate("", xy=(-0.93 * r_out_m, 0.68 * r_out_m), xytext=(-0.93 * r_out_m, 0.98 * r_out_m),
                arrowprops=dict(arrowstyle="->", color="tab:blue"))
    ax.text(-0.9 * r_out_m, 0.9 * r_out_m, "g (filling)", color="tab:blue", fontsize=8)
    lim = 1.02 * r_out_m
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_ylabel("y [m]")
    ax.set_title(title, fontsize=9)
    ax.add_patch(plt.Rectangle((-0.5 * zoom, -0.5 * zoom), zoom, zoom, fill=False, ec="tab:orange", lw=0.8))
    axz.set_xlim(-0.5 * zoom, 0.5 * zoom)
    axz.set_ylim(-0.5 * zoom, 0.5 * zoom)
    axz.set_title("close-up around the inlet (orange square)", fontsize=9)
    mm = FuncFormatter(lambda v, _pos: f"{1e3 * v:.4g}")
    axz.xaxis.set_major_formatter(mm)
    axz.yaxis.set_major_formatter(mm)
    axz.set_xlabel("x [mm]")
    axz.set_ylabel("y [mm]")
    if profile is not None:
        ax2.plot(profile, profile_y_m, ".-", ms=3)
        ax2.axhline(2 * r_out_m, color="tab:red", lw=0.6)
        ax2.set_xlabel("2D solid fraction of the pile")
        ax2.set_ylabel("height above the floor [m]")
        ax2.set_title("raw pile versus height, before the cut", fontsize=9)
        ax2.set_xlim(0.7, 0.9)
        ax2.grid(alpha=0.3)
    else:
        ax2.axis("off")
    fig.tight_layout()
    fig.savefig(folder / PICTURE_FILE, dpi=150)
    plt.close(fig)
