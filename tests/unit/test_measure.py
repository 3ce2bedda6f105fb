"""The paper's measures on synthetic packings whose answers are known by construction."""

import math

import numpy as np
import pytest

from coupling.errors import NumericalError, UserError
from coupling.grid import CellGrid
from coupling.measure import MeasureParams, Measurer, fraction_measures, measure_all
from coupling.measure import synthetic as S
from coupling.measure.raster import disc_blocked, disc_coverage

R_IN, R_OUT = 3e-3, 40e-3


def snap(p):
    return dict(x_m=p.x_m, y_m=p.y_m, r_m=p.r_m, id=p.id, r_in_m=R_IN, r_out_m=R_OUT)


@pytest.fixture(scope="module")
def raw():
    return S.random_packing(r_in_m=R_IN, r_out_m=R_OUT, seed=1)


@pytest.fixture(scope="module")
def lined(raw):
    """Initial packing whose inlet hole is lined: its empty region is exactly r < r_in."""
    return S.lined_hole(raw, radius_m=R_IN)


@pytest.fixture(scope="module")
def measurer_raw(raw):
    return Measurer(snap(raw))


# --- synthetic packing itself ---------------------------------------------------------
def test_packing_is_valid(raw):
    from scipy.spatial import cKDTree
    d = 2 * raw.r_m
    assert d.max() / d.min() == pytest.approx(2.0, rel=0.02)          # flat distribution, factor 2
    pairs = cKDTree(np.c_[raw.x_m, raw.y_m]).query_pairs(2 * raw.r_m.max(), output_type="ndarray")
    dist = np.hypot(*(np.c_[raw.x_m, raw.y_m][pairs[:, 0]] - np.c_[raw.x_m, raw.y_m][pairs[:, 1]]).T)
    assert np.all(dist >= raw.r_m[pairs[:, 0]] + raw.r_m[pairs[:, 1]])  # no overlap
    rad = np.hypot(raw.x_m, raw.y_m)
    assert np.all(rad - raw.r_m >= R_IN) and np.all(rad + raw.r_m <= R_OUT)
    frac = np.pi * np.sum(raw.r_m ** 2) / (np.pi * (R_OUT ** 2 - R_IN ** 2))
    assert frac == pytest.approx(0.75, abs=1e-12)
    again = S.random_packing(r_in_m=R_IN, r_out_m=R_OUT, seed=1)
    assert np.array_equal(again.x_m, raw.x_m)                          # seeded


# --- rasters ------------------------------------------------------------------------------
def test_exact_overlap_conserves_disc_area(raw):
    for h in (1e-3, 0.37e-3, 0.1e-3):
        g = CellGrid(r_in_m=R_IN, r_out_m=R_OUT, h_m=h)
        cov = disc_coverage(g, raw.x_m, raw.y_m, raw.r_m)
        assert cov.sum() * g.cell_area_m2 == pytest.approx(np.pi * np.sum(raw.r_m ** 2), rel=1e-12)
        assert cov.min() >= 0 and cov.max() <= 1 + 1e-12               # no overlaps in this packing


def test_exact_overlap_of_one_disc_against_fine_sampling():
    g = CellGrid(r_in_m=1e-3, r_out_m=4e-3, h_m=1e-3)
    cov = disc_coverage(g, [0.3e-3], [-0.45e-3], [0.8e-3])
    # Independent check: 2000x2000 sample points per cell of the 4 cells around the origin.
    s = (np.arange(2000) + 0.5) / 2000 * 1e-3
    for (j, i) in ((4, 4), (3, 4), (4, 3), (3, 3)):
        X, Y = np.meshgrid(g.edges[i] + s, g.edges[j] + s)
        frac = np.mean((X - 0.3e-3) ** 2 + (Y + 0.45e-3) ** 2 < 0.8e-3 ** 2)
        assert cov[j, i] == pytest.approx(frac, abs=2e-5)


def test_blocked_pixels_match_point_test():
    g = CellGrid(r_in_m=1e-3, r_out_m=4e-3, h_m=0.1e-3)
    b = disc_blocked(g, [0.33e-3], [0.1e-3], [0.5e-3], 0.2e-3)
    X, Y = g.centres()
    assert np.array_equal(b, (X - 0.33e-3) ** 2 + (Y - 0.1e-3) ** 2 < 0.7e-3 ** 2)


# --- known answers --------------------------------------------------------------------
def test_untouched_packing_is_regime_1_with_zero_areas(measurer_raw, raw):
    v = measurer_raw.measure(snap(raw))
    assert v["regime"] == 1 and not v["breakthrough"]
    assert v["A_i_m2"] == 0.0 and v["A_c_m2"] == 0.0
    assert math.isnan(v["r_d_m"]) and math.isnan(v["k"])
    assert v["max_displacement_m"] == 0.0 and v["n_removed"] == 0


def test_displacement_threshold_decides_regime_1(measurer_raw, raw):
    thr = MeasureParams().displacement_threshold_m
    for shift, regime1 in ((0.5 * thr, True), (1.5 * thr, False)):
        x = raw.x_m.copy()
        x[100] += shift
        v = measurer_raw.measure(snap(raw.moved(x, raw.y_m)))
        assert (v["regime"] == 1) is regime1


@pytest.mark.parametrize("R", [10e-3, 20e-3])
def test_circular_hole_exact(lined, R):
    """Lined hole of radius R: A_i = pi (R^2 - r_in^2), r_i = R, ratio 1, regime 2."""
    m = Measurer(snap(lined))
    v = m.measure(snap(S.lined_hole(lined, radius_m=R)))
    h = m.empty_grid.h_m
    # Pixel-centre sets: the boundary may shift by a fraction of a pixel (<= h/4 measured).
    assert abs(v["A_i_m2"] - np.pi * (R ** 2 - R_IN ** 2)) <= 2 * np.pi * R * h / 4
    assert abs(v["r_i_m"] - R) < 0.25 * h
    assert abs(v["r_min_m"] - R) < 0.6 * h
    assert v["ratio"] == pytest.approx(1.0, abs=0.01)
    assert v["regime"] == 2


def test_carved_hole_within_ragged_edge(measurer_raw, raw):
    """Deleting the grains that touch r < R leaves a ragged edge up to a grain deep: the
    measures bracket R from the known side."""
    R = 15e-3
    v = measurer_raw.measure(snap(S.carve_hole(raw, R)))
    exact = np.pi * (R ** 2 - R_IN ** 2)
    d_mean = 2 * raw.r_m.mean()
    assert exact <= v["A_i_m2"] <= exact + 2 * np.pi * R * d_mean
    assert R <= v["r_i_m"] <= R + 2 * d_mean
    assert R - 0.2e-3 <= v["r_min_m"] <= R + 0.5e-3
    assert v["regime"] == 2 and v["ratio"] < 1.2
    assert R <= v["r_c_m"] <= R + 2.5e-3          # porosity > 0.49 reaches just past the hole


def test_finger_is_regime_3(measurer_raw, raw):
    q = S.carve_finger(raw, hole_radius_m=8e-3, finger_length_m=30e-3, finger_half_width_m=2e-3, angle_rad=0.7)
    v = measurer_raw.measure(snap(q))
    assert v["regime"] == 3 and not v["breakthrough"]
    assert v["ratio"] > 2
    assert 30e-3 <= v["r_i_m"] <= 30e-3 + 2 * 2 * raw.r_m.max()
    assert 8e-3 - 0.2e-3 <= v["r_min_m"] <= 8.5e-3


def test_channel_to_rim_is_regime_4(measurer_raw, raw):
    q = S.carve_channel(S.carve_hole(raw, 6e-3), r_out_m=R_OUT, half_width_m=1.5e-3, angle_rad=-2.0)
    v = measurer_raw.measure(snap(q))
    assert v["breakthrough"] and v["regime"] == 4
    assert v["r_i_m"] == R_OUT
    # The empty region stays inside the cell: hole + channel plus their ragged edges (at most
    # a grain diameter deep along the cut), not the gaps along the whole rim.
    L = R_OUT - 6e-3
    expected = np.pi * (6e-3 ** 2 - R_IN ** 2) + 2 * 1.5e-3 * L
    ragged = (2 * np.pi * 6e-3 + 2 * L) * 2 * raw.r_m.mean()
    assert expected - 0.05 * expected <= v["A_i_m2"] <= expected + ragged


def test_finger_short_of_rim_is_not_breakthrough(measurer_raw, raw):
    q = S.carve_finger(raw, hole_radius_m=6e-3, finger_length_m=R_OUT - 3e-3, finger_half_width_m=1.5e-3)
    assert not measurer_raw.measure(snap(q))["breakthrough"]


def test_compacted_ring_area_and_k(measurer_raw, raw):
    """Grains of r < R2 squeezed into R1 < r < R2: A_c = pi (R2^2 - R1^2), k = A1/A2 = drho/rho0."""
    R1, R2 = 8e-3, 25e-3
    v = measurer_raw.measure(snap(S.compact_ring(raw, r_in_m=R_IN, hole_radius_m=R1, front_radius_m=R2)))
    k_exact = (R1 ** 2 - R_IN ** 2) / (R2 ** 2 - R1 ** 2)
    assert v["A_c_m2"] == pytest.approx(np.pi * (R2 ** 2 - R1 ** 2), rel=0.04)
    assert v["k"] == pytest.approx(k_exact, rel=0.05)
    assert v["k_density"] == pytest.approx(k_exact, rel=0.10)
    assert R2 <= v["r_front_m"] <= R2 + 2e-3
    assert v["A_i_m2"] == pytest.approx(np.pi * (R1 ** 2 - R_IN ** 2), rel=0.05)


def test_rim_pocket_gives_r_d(measurer_raw, raw):
    depth = 8e-3
    v = measurer_raw.measure(snap(S.rim_pocket(raw, r_out_m=R_OUT, depth_m=depth, half_angle_rad=0.4)))
    assert v["r_d_m"] == pytest.approx(R_OUT - depth, abs=1e-3)
    assert v["A_i_m2"] == 0.0                       # the pocket is not connected to the inlet


def test_thresholds_are_used(measurer_raw, raw):
    """A stricter compaction threshold shrinks A_c; a huge one removes it."""
    q = snap(S.compact_ring(raw, r_in_m=R_IN, hole_radius_m=8e-3, front_radius_m=25e-3))
    a = Measurer(snap(raw), MeasureParams(compaction_rel=0.02)).measure(q)["A_c_m2"]
    b = Measurer(snap(raw), MeasureParams(compaction_rel=0.06)).measure(q)["A_c_m2"]
    c = Measurer(snap(raw), MeasureParams(compaction_rel=0.5)).measure(q)["A_c_m2"]
    assert a > b > c == 0.0


# --- convergence under refinement --------------------------------------------------------
def test_empty_measures_converge(lined):
    R = 15e-3
    q = S.lined_hole(lined, radius_m=R)
    errs = []
    for n in (1, 2, 4):
        prm = MeasureParams(empty_h_m=0.25e-3 / n)
        v = Measurer(snap(lined), prm).measure(snap(q))
        errs.append((abs(v["A_i_m2"] - np.pi * (R ** 2 - R_IN ** 2)), abs(v["r_i_m"] - R), prm.empty_pixel_m))
    # First-order bounds: the boundary shifts by at most h/4, so errors vanish as h -> 0.
    for a_err, r_err, h in errs:
        assert a_err <= 2 * np.pi * R * h / 4 and r_err < 0.25 * h


def test_fraction_measures_converge(raw):
    q = snap(S.rim_pocket(S.compact_ring(raw, r_in_m=R_IN, hole_radius_m=8e-3, front_radius_m=25e-3),
                          r_out_m=R_OUT, depth_m=8e-3, half_angle_rad=0.4))
    vals = [Measurer(snap(raw), MeasureParams(fraction_h_m=h)).measure(q) for h in (1e-3, 0.5e-3, 0.25e-3)]
    ref = vals[-1]
    for v, h in zip(vals, (1e-3, 0.5e-3)):
        assert abs(v["A_c_m2"] / ref["A_c_m2"] - 1) < 5e-3
        for key in ("r_front_m", "r_c_m", "r_d_m"):
            assert abs(v[key] - ref[key]) <= h


def test_smoothed_fraction_converges_second_order():
    from coupling.measure.convergence import smoothed_field_study
    hs, diffs, orders = smoothed_field_study(hs=(1e-3, 0.5e-3, 0.25e-3))
    assert diffs[-1] < 0.01
    assert orders[0] > 1.8


# --- field-level API and bad input -----------------------------------------------------
def test_fraction_measures_on_pressure_grid(raw):
    """The field-level API on a coarse grid (1 mm cells) agrees with the fine raster."""
    g = CellGrid(r_in_m=R_IN, r_out_m=R_OUT, h_m=1e-3)
    q = S.compact_ring(raw, r_in_m=R_IN, hole_radius_m=8e-3, front_radius_m=25e-3)
    out = fraction_measures(g, disc_coverage(g, q.x_m, q.y_m, q.r_m), disc_coverage(g, raw.x_m, raw.y_m, raw.r_m))
    assert out["A_c_m2"] == pytest.approx(np.pi * (25e-3 ** 2 - 8e-3 ** 2), rel=0.06)


def test_bad_input_errors(raw, measurer_raw):
    empty = dict(x_m=[], y_m=[], r_m=[], r_in_m=R_IN, r_out_m=R_OUT)
    with pytest.raises(UserError, match="empty"):
        Measurer(empty)
    with pytest.raises(UserError, match="empty"):
        measure_all(empty, snap(raw))
    bad = snap(raw)
    bad["x_m"] = raw.x_m.copy()
    bad["x_m"][3] = np.nan
    with pytest.raises(NumericalError, match="x_m"):
        measurer_raw.measure(bad)
    mm = dict(snap(raw), x_m=raw.x_m * 1e3, y_m=raw.y_m * 1e3, r_m=raw.r_m * 1e3)   # millimetres
    with pytest.raises(UserError, match="does not cover"):
        Measurer(mm)
    g = CellGrid(r_in_m=R_IN, r_out_m=R_OUT, h_m=1e-3)
    with pytest.raises(UserError, match="does not cover"):
        fraction_measures(g, np.zeros((10, 10)), np.zeros((10, 10)))
    f = np.full(g.shape, 0.7)
    f[g.shape[0] // 2 + 10, g.shape[0] // 2] = np.nan
    with pytest.raises(NumericalError, match="NaN"):
        fraction_measures(g, f, np.full(g.shape, 0.7))
    with pytest.raises(UserError, match="differs"):
        measurer_raw.measure(dict(snap(raw), r_out_m=50e-3))
    with pytest.raises(UserError, match="compaction_rel"):
        MeasureParams(compaction_rel=-0.1)
    with pytest.raises(UserError, match="unknown"):
        MeasureParams.from_mapping({"compaction": 0.02})


# --- the empty region on a growing window: the whole raster's pixels ------------------------
@pytest.mark.parametrize("shape", ["untouched", "hole", "finger", "channel", "pocket"])
@pytest.mark.parametrize("start_half_px", [0, 40, 10_000])
def test_grown_window_gives_the_whole_rasters_empty_region(raw, shape, start_half_px):
    """regions.empty_region_grown (what the Measurer uses: a window about the axis that grows
    until the inlet's free component stays inside it) gives the pixels of regions.empty_region
    on the whole raster, for cavities small and large, a finger that crosses the first
    windows, a channel to the rim (breakthrough), and a pocket at the rim that the inlet does
    not reach; windows from the inlet's size to larger than the raster; and disc_blocked on a
    window is the whole raster's blocked pixels there."""
    from coupling.measure import regions
    q = {"untouched": raw,
         "hole": S.carve_hole(raw, 6e-3),
         "finger": S.carve_finger(raw, hole_radius_m=5e-3, finger_length_m=30e-3, finger_half_width_m=1.5e-3,
                                  angle_rad=2.3),
         "channel": S.carve_channel(S.carve_hole(raw, 6e-3), r_out_m=R_OUT, half_width_m=1.5e-3, angle_rad=-2.0),
         "pocket": S.rim_pocket(S.carve_hole(raw, 5e-3), r_out_m=R_OUT, depth_m=6e-3, half_angle_rad=0.3),
         }[shape]
    p = MeasureParams()
    eg = Measurer(snap(raw)).empty_grid
    probe = p.empty_probe_radius_m
    blocked = disc_blocked(eg, q.x_m, q.y_m, q.r_m, probe)
    want, want_bt = regions.empty_region(eg, blocked, probe)
    calls = []

    def blocked_in(window):
        calls.append(window)
        return disc_blocked(eg, q.x_m, q.y_m, q.r_m, probe, window=window)

    got, got_bt, half, box = regions.empty_region_grown(eg, blocked_in, probe, start_half_px)
    assert got_bt == want_bt and np.array_equal(got, want)
    # the box holds every empty pixel, two pixels from its edge where it is not the raster's;
    # boundary_radii on it gives the whole raster's values
    outside = want.copy()
    outside[box] = False
    assert not outside.any()
    for sl, nn in zip(box, eg.shape):
        lines = np.flatnonzero(want.any(axis=1) if sl is box[0] else want.any(axis=0))
        assert sl.start == 0 or lines[0] - sl.start >= 2
        assert sl.stop == nn or sl.stop - 1 - lines[-1] >= 2
    assert regions.boundary_radii(eg, want, box) == regions.boundary_radii(eg, want) == _whole_raster_radii(eg, want)
    assert want_bt == (shape == "channel")
    for w in calls:
        if w is not None:
            j0, j1, i0, i1 = w
            assert np.array_equal(disc_blocked(eg, q.x_m, q.y_m, q.r_m, probe, window=w), blocked[j0:j1, i0:i1])
    # small cavities stay in a window smaller than the raster; the channel needs all of it
    if shape in ("untouched", "hole") and start_half_px < eg.n // 2:
        assert calls[-1] is not None and half < eg.n // 2
    if shape == "channel":
        assert calls[-1] is None or (calls[-1][1] - calls[-1][0]) >= 2 * R_OUT / eg.h_m


def _whole_raster_radii(grid, region):
    """regions.boundary_radii's definition on the whole raster (ndimage, no boxes)."""
    from scipy import ndimage
    four = ndimage.generate_binary_structure(2, 1)
    r = grid.radius()
    filled = ndimage.binary_fill_holes(region, structure=four)
    inside = filled & (r <= grid.r_out_m)
    r_max = min(float(r[inside].max()), grid.r_out_m)
    edge = ndimage.binary_dilation(filled, structure=four) & ~filled
    r_min = float(r[edge].min()) if edge.any() else grid.r_out_m
    return max(r_min, 0.0), r_max
