"""Synthetic packings with exactly known structure, for tests, demos and convergence studies.

Not a physical preparation (that is ``heleshaw prepare``): a dense random packing of
non-overlapping discs made by jittering a triangular lattice, relaxing overlaps by pairwise
push-apart, and scaling radii so that no overlap remains. Then structures are carved by
deleting grains (hole, finger, channel) or by moving them (compacted ring, rim pocket), so
the expected measures are known from the construction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree


@dataclass(frozen=True)
class Packing:
    """Grains of a synthetic packing: centres x_m, y_m [m], radii r_m [m], ids (int64)."""
    x_m: NDArray[np.float64]
    y_m: NDArray[np.float64]
    r_m: NDArray[np.float64]
    id: NDArray[np.int64]

    def select(self, keep: np.ndarray) -> "Packing":
        return Packing(self.x_m[keep], self.y_m[keep], self.r_m[keep], self.id[keep])

    def moved(self, x_m: ArrayLike, y_m: ArrayLike) -> "Packing":
        return Packing(np.asarray(x_m, float), np.asarray(y_m, float), self.r_m, self.id)

    @property
    def n(self) -> int:
        return int(self.x_m.size)


def random_packing(*, r_in_m: float = 3e-3, r_out_m: float = 40e-3, d_min_m: float = 2e-3 / 3,
                   d_max_m: float = 4e-3 / 3, fraction: float = 0.75, seed: int = 1) -> Packing:
    """Dense random packing of the annulus r_in < r < r_out (every grain entirely inside).

    Diameters are drawn uniformly in [d_min_m, d_max_m] (then scaled by one common factor,
    close to 1, so that no two discs overlap and the annulus reaches the 2D packing fraction
    ``fraction``, measured as disc area / annulus area). Reproducible for a given seed.
    """
    rng = np.random.default_rng(seed)
    d_mean = 0.5 * (d_min_m + d_max_m)
    L = r_out_m + 2 * d_max_m
    # Lattice spacing for a pre-relaxation fraction of about 0.80 (mean disc area pi E[d^2]/4
    # over the triangular cell area s^2 sqrt(3)/2): below jamming, so relaxation converges.
    mean_area = np.pi / 12 * (d_max_m ** 3 - d_min_m ** 3) / (d_max_m - d_min_m)
    s = np.sqrt(mean_area / (0.80 * np.sqrt(3) / 2))
    rows = int(np.ceil(2 * L / (s * np.sqrt(3) / 2))) + 1
    cols = int(np.ceil(2 * L / s)) + 1
    jj, ii = np.mgrid[0:rows, 0:cols]
    x = -L + ii * s + 0.5 * s * (jj % 2)
    y = -L + jj * s * np.sqrt(3) / 2
    x = x.ravel() + rng.uniform(-0.15, 0.15, x.size) * s
    y = y.ravel() + rng.uniform(-0.15, 0.15, y.size) * s
    r = 0.5 * rng.uniform(d_min_m, d_max_m, x.size)
    # Push overlapping pairs apart (half the overlap each, along the line of centres).
    for _ in range(400):
        pairs = cKDTree(np.c_[x, y]).query_pairs(2 * r.max(), output_type="ndarray")
        a, b = pairs[:, 0], pairs[:, 1]
        dx, dy = x[b] - x[a], y[b] - y[a]
        dist = np.hypot(dx, dy)
        ov = r[a] + r[b] - dist
        hit = ov > 0
        if not hit.any():
            break
        a, b, dx, dy, dist, ov = a[hit], b[hit], dx[hit], dy[hit], dist[hit], ov[hit]
        px, py = 0.5 * 1.01 * ov * dx / dist, 0.5 * 1.01 * ov * dy / dist
        np.add.at(x, a, -px); np.add.at(y, a, -py)
        np.add.at(x, b, px); np.add.at(y, b, py)
    pairs = cKDTree(np.c_[x, y]).query_pairs(2 * r.max(), output_type="ndarray")
    dist = np.hypot(x[pairs[:, 1]] - x[pairs[:, 0]], y[pairs[:, 1]] - y[pairs[:, 0]])
    r *= min(1.0, float(np.min(dist / (r[pairs[:, 0]] + r[pairs[:, 1]])))) * (1 - 1e-9)
    # Cut the crown, then shrink to the target fraction (shrinking keeps the grains inside).
    rad = np.hypot(x, y)
    keep = (rad - r >= r_in_m) & (rad + r <= r_out_m)
    x, y, r = x[keep], y[keep], r[keep]
    now = np.pi * np.sum(r * r) / (np.pi * (r_out_m ** 2 - r_in_m ** 2))
    if fraction > now:
        raise ValueError(f"random_packing: fraction={fraction} above what the packing reaches ({now:.3f})")
    r = r * np.sqrt(fraction / now)
    return Packing(x, y, r, np.arange(x.size, dtype=np.int64))


def polar(p: Packing) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    return np.hypot(p.x_m, p.y_m), np.arctan2(p.y_m, p.x_m)


def carve_hole(p: Packing, radius_m: float) -> Packing:
    """Delete every grain that intersects the disc r < radius_m: that disc is then empty."""
    rad, _ = polar(p)
    return p.select(rad - p.r_m >= radius_m)


def _segment_distance(p: Packing, x0: float, y0: float, x1: float, y1: float) -> NDArray[np.float64]:
    ax, ay = p.x_m - x0, p.y_m - y0
    bx, by = x1 - x0, y1 - y0
    t = np.clip((ax * bx + ay * by) / (bx * bx + by * by), 0.0, 1.0)
    return np.hypot(ax - t * bx, ay - t * by)


def carve_finger(p: Packing, *, hole_radius_m: float, finger_length_m: float, finger_half_width_m: float,
                 angle_rad: float = 0.0) -> Packing:
    """Hole of radius hole_radius_m plus one straight finger reaching r = finger_length_m.

    The finger is the set of points within finger_half_width_m of the segment from the
    origin to radius (finger_length_m - finger_half_width_m) at angle_rad, so its tip
    reaches exactly finger_length_m. Grains intersecting either are deleted.
    """
    q = carve_hole(p, hole_radius_m)
    L = finger_length_m - finger_half_width_m
    d = _segment_distance(q, 0.0, 0.0, L * np.cos(angle_rad), L * np.sin(angle_rad))
    return q.select(d - q.r_m >= finger_half_width_m)


def carve_channel(p: Packing, *, r_out_m: float, half_width_m: float, angle_rad: float = 0.0) -> Packing:
    """A straight channel of half width half_width_m from the inlet out past the rim."""
    L = 1.1 * r_out_m
    d = _segment_distance(p, 0.0, 0.0, L * np.cos(angle_rad), L * np.sin(angle_rad))
    return p.select(d - p.r_m >= half_width_m)


def compact_ring(p: Packing, *, r_in_m: float, hole_radius_m: float, front_radius_m: float) -> Packing:
    """Push the grains out of r < hole_radius_m into a uniformly compacted ring.

    Centres with r < front_radius_m are moved radially by the area-preserving-in-ratio map
    r' = sqrt(R1^2 + (r^2 - r_in^2) (R2^2 - R1^2) / (R2^2 - r_in^2)) (R1 = hole, R2 = front):
    every area element of the annulus r_in < r < R2 shrinks by the same factor
    c = (R2^2 - R1^2) / (R2^2 - r_in^2), so the ring R1 < r < R2 holds the solid fraction
    rho_0 / c and, by eq. 8-9, k = A1 / A2 = (R1^2 - r_in^2) / (R2^2 - R1^2) = 1/c - 1.
    Grains keep their radii, so some overlap: the solid fraction counts overlap twice.
    """
    R1, R2 = hole_radius_m, front_radius_m
    rad, th = polar(p)
    inside = rad < R2
    new = rad.copy()
    new[inside] = np.sqrt(R1 ** 2 + (rad[inside] ** 2 - r_in_m ** 2) * (R2 ** 2 - R1 ** 2) / (R2 ** 2 - r_in_m ** 2))
    return p.moved(new * np.cos(th), new * np.sin(th))


def rim_pocket(p: Packing, *, r_out_m: float, depth_m: float, half_angle_rad: float, angle_rad: float = 0.0,
               keep_fraction: float = 0.4, seed: int = 2) -> Packing:
    """A decompacted pocket at the rim: in the sector |theta - angle| < half_angle and
    r > r_out - depth, keep only a random ``keep_fraction`` of the grains (solid fraction
    falls to about keep_fraction * rho_0). The pocket's inner radius is r_out - depth_m.
    """
    rng = np.random.default_rng(seed)
    rad, th = polar(p)
    dth = np.angle(np.exp(1j * (th - angle_rad)))
    inpocket = (rad > r_out_m - depth_m) & (np.abs(dth) < half_angle_rad)
    keep = ~inpocket | (rng.random(p.n) < keep_fraction)
    return p.select(keep)


def lined_hole(p: Packing, *, radius_m: float, wall_radius_m: float = 0.3e-3, spacing_m: float | None = None,
               first_id: int | None = None) -> Packing:
    """A hole whose empty region is exactly the disc r < radius_m.

    Deletes every grain within radius_m + 2 wall_radius_m of the centre, then lines the
    hole with a wall of overlapping discs of radius wall_radius_m centred on the circle
    radius_m + wall_radius_m, spaced ``spacing_m`` apart along it (default wall_radius/4),
    so the cusps between wall discs are far smaller than any probe: a probe from inside
    sees a circle of radius radius_m (cusp depth ~ spacing^2 / (8 wall_radius)).
    """
    a = wall_radius_m
    s = a / 4 if spacing_m is None else spacing_m
    rad, _ = polar(p)
    q = p.select(rad - p.r_m >= radius_m + 2 * a)
    n = int(np.ceil(2 * np.pi * (radius_m + a) / s))
    th = 2 * np.pi * np.arange(n) / n
    start = (int(p.id.max()) + 1 if p.n else 0) if first_id is None else first_id
    return Packing(np.r_[q.x_m, (radius_m + a) * np.cos(th)], np.r_[q.y_m, (radius_m + a) * np.sin(th)],
                   np.r_[q.r_m, np.full(n, a)], np.r_[q.id, start + np.arange(n, dtype=np.int64)])
