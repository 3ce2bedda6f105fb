"""Unit tests of the paper's geometric stacking rule (coupling.prepare.geometric)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from coupling.prepare import kernels
from coupling.prepare.geometric import geometric_deposition

D_MIN, D_MAX = 2e-3 / 3, 4e-3 / 3
WIDTH = 0.03


@pytest.fixture(scope="module")
def pile():
    rng = np.random.default_rng(21)
    d = kernels.draw_diameters(2500, D_MIN, D_MAX, rng)
    x, y, n = geometric_deposition(d, WIDTH, rng)
    assert n == d.size
    return x, y, 0.5 * d


def _earlier_contacts(x, y, r, tol):
    """For each disc, the earlier discs it touches (gap < tol), periodic in x."""
    pts = np.column_stack([np.mod(x, WIDTH), y])
    tree = cKDTree(pts, boxsize=[WIDTH, 1e3])
    out = [[] for _ in range(x.size)]
    for i, j in tree.query_pairs(2 * r.max() + tol):
        dx = pts[j, 0] - pts[i, 0]
        dx -= WIDTH * np.round(dx / WIDTH)
        gap = np.hypot(dx, pts[j, 1] - pts[i, 1]) - r[i] - r[j]
        if gap < tol:
            a, b = max(i, j), min(i, j)
            out[a].append((b, -dx if a == j else dx))   # (earlier disc, its x minus the later's x)
    return out


def test_no_overlap_and_exact_contacts(pile):
    x, y, r = pile
    assert np.all((x >= 0) & (x < WIDTH)) and np.all(y - r >= -1e-15)
    ov, dsm = kernels.overlaps(x, y, r, period_x_m=WIDTH)
    assert ov.size == 0 or (ov / dsm).max() < 1e-12
    # isostatic frictionless packing: about 4 contacts per disc (2 supports each + floor)
    n_contacts = kernels.overlaps(x, y, r * (1 + 1e-9), period_x_m=WIDTH)[0].size
    assert 3.8 < 2 * n_contacts / x.size <= 4.0


def _held(normals):
    """Do two of these contact normals (support -> centre) carry gravity with forces >= 0?"""
    for p in range(len(normals)):
        for q in range(p + 1, len(normals)):
            (ax, ay), (bx, by) = normals[p], normals[q]
            det = ax * by - bx * ay
            if det != 0.0 and -bx / det >= -1e-12 and ax / det >= -1e-12:
                return True
    return False


def test_every_disc_rests_on_the_floor_or_is_held_by_two_earlier_discs(pile):
    x, y, r = pile
    contacts = _earlier_contacts(x, y, r, tol=1e-12)
    n_unsupported = 0
    for i in range(x.size):
        if abs(y[i] - r[i]) < 1e-15:
            continue                                   # on the floor
        normals = [(-dx, y[i] - y[k]) for k, dx in contacts[i]]
        n_unsupported += not _held(normals)
    assert n_unsupported == 0
    # the rule must be able to fail this check: a disc on top of one disc is not held
    assert not _held([(1e-5, 1.0)]) and not _held([(1e-5, 1.0), (2e-5, 1.0)])
    assert _held([(0.5, 1.0), (-0.5, 1.0)])


def test_fraction_and_reproducibility(pile):
    x, y, r = pile
    top = (y + r).max()
    edges = np.linspace(4 * D_MAX, top - 6 * D_MAX, 6)
    prof = kernels.fraction_profile(y, r, WIDTH, edges)
    # random sequential deposition of frictionless polydisperse discs: about 0.81
    assert np.all((prof > 0.77) & (prof < 0.84))
    rng = np.random.default_rng(21)
    d = kernels.draw_diameters(2500, D_MIN, D_MAX, rng)
    x2, y2, _ = geometric_deposition(d, WIDTH, rng)
    assert np.array_equal(x2, x) and np.array_equal(y2, y)


def test_stops_at_the_fill_height():
    rng = np.random.default_rng(4)
    d = kernels.draw_diameters(5000, D_MIN, D_MAX, rng)
    x, y, n = geometric_deposition(d, WIDTH, rng, fill_height_m=0.01)
    assert n < 5000 and x.size == n
    top = (y + d[:n] / 2)
    cols = (x / (WIDTH / 22)).astype(int)          # 22 columns >= d_max wide
    assert min(top[cols == c].max() for c in range(22)) >= 0.01


def test_single_discs_on_the_floor_and_toppling():
    rng = np.random.default_rng(0)
    # two equal discs: the second lands on the first unless it misses it; it must end on the floor
    # (one support is never stable) and touch the first one or lie apart from it
    for _ in range(20):
        d = np.array([1e-3, 1e-3])
        x, y, _ = geometric_deposition(d, 0.01, rng)
        assert y == pytest.approx([5e-4, 5e-4], abs=1e-15)
        dx = abs(x[1] - x[0])
        dx = min(dx, 0.01 - dx)
        assert dx >= 1e-3 * (1 - 1e-12)


def test_no_overlap_across_the_period_in_a_narrow_box():
    # a box only 4 d_max wide: most discs see the periodic seam (a wrong column for x < 0
    # once gave overlaps of 0.99 d here)
    width = 4 * D_MAX * 1.01
    for seed in range(3):
        rng = np.random.default_rng(seed)
        d = kernels.draw_diameters(2000, D_MIN, D_MAX, rng)
        x, y, _ = geometric_deposition(d, width, rng)
        ov, dsm = kernels.overlaps(x, y, d / 2, period_x_m=width)
        assert ov.size == 0 or (ov / dsm).max() < 1e-12
