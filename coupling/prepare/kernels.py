"""Pure array kernels of the preparation stage (paper section IV.B).

No files, no MPI, no LIGGGHTS here: numpy arrays in, numpy arrays out. Lengths in metres.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree


def draw_diameters(n: int, d_min_m: float, d_max_m: float, rng: np.random.Generator) -> np.ndarray:
    """``n`` diameters [m] from the flat distribution on [d_min_m, d_max_m] (paper IV.B)."""
    if n < 0 or not (0.0 < d_min_m <= d_max_m):
        raise ValueError(f"draw_diameters: need n >= 0 and 0 < d_min_m <= d_max_m, got {n}, {d_min_m}, {d_max_m}")
    return rng.uniform(d_min_m, d_max_m, size=n)


def rain_cloud(diameters_m: np.ndarray, width_m: float, clearance_m: float,
               rng: np.random.Generator, row_slack: float = 1.05) -> tuple[np.ndarray, np.ndarray]:
    """Initial positions of the raining grains: loose horizontal rows above the floor, no overlap.

    Grains are taken in order and put in rows across the periodic width: a row takes grains while
    the sum of their diameters stays below ``width_m / row_slack``; the free length is shared out
    among the gaps at random (Dirichlet weights) and the row is shifted by a random offset. Each
    row is a band as high as its largest grain; a grain sits at a random height inside its band.
    Bands are ``clearance_m`` apart, the first one ``clearance_m`` above the floor y = 0.

    Returns the centre coordinates (x in [0, width_m), y > 0). Since everything falls with the
    same acceleration, the cloud keeps its shape until it lands: the rows rain onto the pile
    one after the other.
    """
    d = np.asarray(diameters_m, dtype=float)
    n = d.size
    if n and d.max() * row_slack > width_m:
        raise ValueError(f"rain_cloud: the box width {width_m} m is too small for grains of {d.max()} m")
    x = np.empty(n)
    y = np.empty(n)
    limit = width_m / row_slack
    per_row_max = int(width_m / max(d.min(), 1e-300)) + 2 if n else 0
    i = 0
    y_base = clearance_m
    while i < n:
        cs = np.cumsum(d[i:i + per_row_max])
        k = max(1, int(np.searchsorted(cs, limit, side="right")))
        row = d[i:i + k]
        free = width_m - row.sum()
        gaps = rng.dirichlet(np.ones(k)) * free
        offset = rng.uniform(0.0, width_m)
        # centre j = offset + sum_{l<j} (d_l + g_l) + d_j/2: neighbours (and the wrap-around
        # pair) are d_j/2 + g_j + d_{j+1}/2 apart, never closer than touching.
        left = offset + np.concatenate(([0.0], np.cumsum(row + gaps)[:-1]))
        x[i:i + k] = np.mod(left + 0.5 * row, width_m)
        band = row.max()
        y[i:i + k] = y_base + 0.5 * band + rng.uniform(-1.0, 1.0, k) * 0.5 * (band - row)
        y_base += band + clearance_m
        i += k
    return x, y


def annulus_mask(x_m: np.ndarray, y_m: np.ndarray, r_m: np.ndarray,
                 r_in_m: float, r_out_m: float) -> np.ndarray:
    """Grains entirely inside the annulus r_in < |x| < r_out (disc centred on the origin).

    A disc of radius r at distance rho from the centre is kept when rho - r >= r_in and
    rho + r <= r_out (paper IV.B: "remove the particles which are not entirely in the cell").
    """
    rho = np.hypot(x_m, y_m)
    return (rho - r_m >= r_in_m) & (rho + r_m <= r_out_m)


def fraction_2d(r_m: np.ndarray, r_in_m: float, r_out_m: float) -> float:
    """2D packing fraction: total disc area / annulus area pi (r_out^2 - r_in^2)."""
    return float(np.sum(np.pi * np.asarray(r_m) ** 2) / (math.pi * (r_out_m ** 2 - r_in_m ** 2)))


def shrink_factor(r_m: np.ndarray, r_in_m: float, r_out_m: float, target_fraction_2d: float) -> float:
    """The factor s <= 1 such that radii s r_i give the target 2D fraction (paper eq. 7).

    The fraction scales as s^2, so s = sqrt(target / current). Growing is refused: the
    packing cannot be made denser than it was raining.
    """
    current = fraction_2d(r_m, r_in_m, r_out_m)
    if current <= 0.0:
        raise ValueError("shrink_factor: no grains")
    s = math.sqrt(target_fraction_2d / current)
    if s > 1.0:
        raise ValueError(f"shrink_factor: target fraction {target_fraction_2d} is above the raw "
                         f"fraction {current:.4f} of the cut packing")
    return s


def _area_below(line_y: float, y_m: np.ndarray, r_m: np.ndarray) -> float:
    """Total area of the discs below the horizontal line y = line_y (exact circular segments)."""
    h = np.clip((line_y - y_m) / r_m, -1.0, 1.0)
    return float(np.sum(r_m ** 2 * (np.arcsin(h) + h * np.sqrt(1.0 - h * h) + 0.5 * np.pi)))


def fraction_profile(y_m: np.ndarray, r_m: np.ndarray, width_m: float,
                     edges_m: np.ndarray) -> np.ndarray:
    """2D solid fraction in horizontal slabs [edges[k], edges[k+1]] of a box ``width_m`` wide.

    Exact disc/slab overlap areas (circular segments), so that the profile integrates to the
    total disc area. Returns len(edges) - 1 values.
    """
    y = np.asarray(y_m, dtype=float)
    r = np.asarray(r_m, dtype=float)
    edges = np.asarray(edges_m, dtype=float)
    below = np.array([_area_below(e, y, r) for e in edges])
    return np.diff(below) / (width_m * np.diff(edges))


def overlaps(x_m: np.ndarray, y_m: np.ndarray, r_m: np.ndarray,
             period_x_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Overlaps between touching discs: (overlap_m, smaller_diameter_m) for every pair in contact.

    ``period_x_m``: the box is periodic in x with this period (then x must lie in [0, period)).
    """
    x = np.asarray(x_m, dtype=float)
    y = np.asarray(y_m, dtype=float)
    r = np.asarray(r_m, dtype=float)
    if x.size < 2:
        return np.zeros(0), np.zeros(0)
    pts = np.column_stack([x, y - y.min()])
    if period_x_m is not None:
        pts[:, 0] = np.mod(pts[:, 0], period_x_m)
        box = [period_x_m, 2.0 * (pts[:, 1].max() + 1.0)]
        tree = cKDTree(pts, boxsize=box)
    else:
        tree = cKDTree(pts)
    pairs = tree.query_pairs(2.0 * r.max(), output_type="ndarray")
    if pairs.size == 0:
        return np.zeros(0), np.zeros(0)
    i, j = pairs[:, 0], pairs[:, 1]
    dx = pts[i, 0] - pts[j, 0]
    if period_x_m is not None:
        dx -= period_x_m * np.round(dx / period_x_m)
    dist = np.hypot(dx, pts[i, 1] - pts[j, 1])
    ov = r[i] + r[j] - dist
    touching = ov > 0.0
    return ov[touching], 2.0 * np.minimum(r[i], r[j])[touching]
