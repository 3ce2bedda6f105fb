"""Unit tests of the preparation kernels and parameters (no LIGGGHTS)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from coupling.errors import UserError
from coupling.prepare import kernels
from coupling.prepare.driver import check_feasible, expected_cut_fraction, params_hash
from coupling.prepare.params import CellParams, PackingParams, grain_sizes, load_case
from coupling.prepare.rain import rain_numerics


# --- diameters ----------------------------------------------------------------------------
def test_diameters_flat_with_requested_bounds():
    cell = CellParams(r_in_m=3e-3, r_out_m=0.05, gap_m=1e-3)
    sizes = grain_sizes(cell, PackingParams(d_ratio=2.0))
    # mean = gap and factor 2: [2/3, 4/3] mm
    assert sizes.d_min_m == pytest.approx(2e-3 / 3, rel=1e-12)
    assert sizes.d_max_m == pytest.approx(4e-3 / 3, rel=1e-12)
    d = kernels.draw_diameters(50_000, sizes.d_min_m, sizes.d_max_m, np.random.default_rng(7))
    assert d.min() >= sizes.d_min_m and d.max() <= sizes.d_max_m
    span = sizes.d_max_m - sizes.d_min_m
    # with 50 000 draws the extremes lie within 1e-3 of the span from the bounds (p ~ 1e-22 otherwise)
    assert d.min() - sizes.d_min_m < 1e-3 * span and sizes.d_max_m - d.max() < 1e-3 * span
    ks = stats.kstest(d, stats.uniform(loc=sizes.d_min_m, scale=span).cdf)
    assert ks.pvalue > 0.01
    # a distribution that is not flat must fail the same test (the test can fail)
    tri = np.random.default_rng(7).triangular(sizes.d_min_m, sizes.d_mean_m, sizes.d_max_m, 50_000)
    assert stats.kstest(tri, stats.uniform(loc=sizes.d_min_m, scale=span).cdf).pvalue < 1e-6
    assert sizes.mean_area_m2 == pytest.approx(np.mean(np.pi * d ** 2 / 4), rel=5e-3)


def test_d_mean_overrides_gap():
    sizes = grain_sizes(CellParams(gap_m=1e-3), PackingParams(d_mean_m=2e-3, d_ratio=3.0))
    assert sizes.d_mean_m == pytest.approx(2e-3)
    assert sizes.d_max_m / sizes.d_min_m == pytest.approx(3.0)


# --- cloud -----------------------------------------------------------------------------------
def test_rain_cloud_has_no_overlap_and_stays_in_box():
    rng = np.random.default_rng(3)
    d = kernels.draw_diameters(3000, 2e-3 / 3, 4e-3 / 3, rng)
    width = 0.04
    x, y = kernels.rain_cloud(d, width, clearance_m=2e-5, rng=rng)
    assert np.all((x >= 0) & (x < width))
    assert np.all(y - d / 2 >= 2e-5 - 1e-15)
    ov, _ = kernels.overlaps(x, y, d / 2, period_x_m=width)
    assert ov.size == 0 or ov.max() <= 1e-12
    area = np.sum(np.pi * d ** 2 / 4)
    height = (y + d / 2).max()
    assert 0.5 < area / (width * height) < 0.65   # loose cloud, documented as about 0.55


# --- cut ---------------------------------------------------------------------------------------
def test_annulus_mask_keeps_only_discs_entirely_inside():
    r_in, r_out = 3e-3, 0.02
    rng = np.random.default_rng(11)
    n = 20000
    x = rng.uniform(-0.025, 0.025, n)
    y = rng.uniform(-0.025, 0.025, n)
    r = rng.uniform(3e-4, 7e-4, n)
    keep = kernels.annulus_mask(x, y, r, r_in, r_out)
    rho = np.hypot(x, y)
    assert np.all(rho[keep] - r[keep] >= r_in) and np.all(rho[keep] + r[keep] <= r_out)
    # every disc left out touches a circle or lies outside the annulus
    out = ~keep
    assert np.all((rho[out] - r[out] < r_in) | (rho[out] + r[out] > r_out))
    # exact cases: tangent to the rim from inside is kept, crossing by 1e-9 m is not
    assert kernels.annulus_mask(np.array([0.019]), np.array([0.0]), np.array([1e-3]), r_in, r_out)[0]
    assert not kernels.annulus_mask(np.array([0.019 + 1e-9]), np.array([0.0]), np.array([1e-3]), r_in, r_out)[0]
    assert not kernels.annulus_mask(np.array([0.0035]), np.array([0.0]), np.array([1e-3]), r_in, r_out)[0]


# --- shrink (eq. 7) ----------------------------------------------------------------------------
def test_shrink_reaches_target():
    r_in, r_out = 3e-3, 0.02
    rng = np.random.default_rng(5)
    r = rng.uniform(1 / 3 * 1e-3, 2 / 3 * 1e-3, 1000)
    phi0 = kernels.fraction_2d(r, r_in, r_out)
    assert phi0 == pytest.approx(np.sum(np.pi * r ** 2) / (np.pi * (r_out ** 2 - r_in ** 2)))
    for target in (0.5 * phi0, 0.9 * phi0, phi0):
        s = kernels.shrink_factor(r, r_in, r_out, target)
        assert abs(kernels.fraction_2d(s * r, r_in, r_out) - target) < 1e-12   # spec: 1e-3
    with pytest.raises(ValueError, match="above the raw"):
        kernels.shrink_factor(r, r_in, r_out, phi0 * 1.001)


# --- fraction profile ----------------------------------------------------------------------------
def test_fraction_profile_exact_segments_and_conservation():
    # one disc of radius 1 at y = 0 in a box of width 10: halves in [-1, 0] and [0, 1]
    prof = kernels.fraction_profile(np.array([0.0]), np.array([1.0]), 10.0, np.array([-1.0, 0.0, 1.0]))
    assert prof == pytest.approx([np.pi / 20, np.pi / 20], rel=1e-12)
    # the slab [0.5, 1] holds the circular segment of height 0.5: r^2 (theta - sin theta)/2, theta = 2 pi/3
    seg = (2 * np.pi / 3 - np.sin(2 * np.pi / 3)) / 2
    prof = kernels.fraction_profile(np.array([0.0]), np.array([1.0]), 1.0, np.array([0.5, 1.0]))
    assert prof[0] * 0.5 == pytest.approx(seg, rel=1e-12)
    # conservation: the profile integrates to the total disc area
    rng = np.random.default_rng(2)
    y = rng.uniform(0, 1, 500)
    r = rng.uniform(0.005, 0.02, 500)
    edges = np.linspace(-0.05, 1.05, 23)
    prof = kernels.fraction_profile(y, r, 0.3, edges)
    assert np.sum(prof * 0.3 * np.diff(edges)) == pytest.approx(np.sum(np.pi * r ** 2), rel=1e-12)


# --- overlaps -----------------------------------------------------------------------------------
def test_overlaps_direct_and_across_the_period():
    x = np.array([0.1, 0.3, 9.95])
    y = np.array([0.0, 0.0, 0.0])
    r = np.array([0.12, 0.1, 0.1])
    ov, dsm = kernels.overlaps(x, y, r, period_x_m=10.0)
    # pairs (0,1): 0.22 - 0.2 = 0.02; (0,2) across the period: 0.22 - 0.15 = 0.07
    assert sorted(np.round(ov, 12)) == pytest.approx([0.02, 0.07])
    assert np.all(dsm == pytest.approx(0.2))
    ov, _ = kernels.overlaps(x, y, r)   # not periodic: only the direct pair
    assert ov == pytest.approx([0.02])


# --- parameters, feasibility --------------------------------------------------------------------
def test_cell_and_packing_validation_messages_name_the_field():
    with pytest.raises(ValueError, match="r_in_m=0.03 must be smaller than r_out_m=0.02"):
        CellParams(r_in_m=0.03, r_out_m=0.02)
    with pytest.raises(ValueError, match="method"):
        PackingParams(method="pour")
    with pytest.raises(ValueError, match="d_ratio"):
        PackingParams(d_ratio=0.5)
    with pytest.raises(ValueError, match="target_fraction_2d"):
        PackingParams(target_fraction_2d=1.2)
    with pytest.raises(ValueError, match="seed"):
        PackingParams(seed=-1)


def test_feasibility_refuses_bad_input_before_running():
    with pytest.raises(UserError, match="too small for one grain"):
        check_feasible(CellParams(r_in_m=3e-3, r_out_m=4e-3, gap_m=1e-3), PackingParams())
    with pytest.raises(UserError, match="above what the raw packing reaches"):
        check_feasible(CellParams(r_out_m=0.05), PackingParams(target_fraction_2d=0.9))
    check_feasible(CellParams(r_out_m=0.05), PackingParams(target_fraction_2d=0.75))
    check_feasible(CellParams(r_out_m=0.05), PackingParams(target_fraction_2d=0.9, shrink=False))
    # the pre-run bound shrinks with the cell: the grains along the two circles are cut
    assert expected_cut_fraction(CellParams(r_out_m=0.01), PackingParams()) < \
        expected_cut_fraction(CellParams(r_out_m=0.225), PackingParams()) < 0.845


def test_load_case_reads_only_its_tables(tmp_path):
    p = tmp_path / "case.toml"
    p.write_text("[cell]\nr_in_m = 0.003\nr_out_m = 0.03\ngap_m = 0.001\n"
                 "[packing]\nseed = 4\ntarget_fraction_2d = 0.7\n"
                 "[injection]\noverpressure_pa = 1e4\nwhatever = 1\n")
    cell, packing = load_case(tmp_path)
    assert cell.r_out_m == 0.03 and packing.seed == 4 and packing.target_fraction_2d == 0.7
    p.write_text("[cell]\nr_out_mm = 30\n")
    with pytest.raises(UserError, match="unknown key 'r_out_mm'.*r_out_m"):
        load_case(p)
    p.write_text("[cell]\nr_in_m = 0.05\nr_out_m = 0.03\n")
    with pytest.raises(UserError, match=r"\[cell\].*r_in_m=0.05 must be smaller"):
        load_case(p)


def test_params_hash_changes_with_any_parameter():
    cell, pk = CellParams(r_out_m=0.03), PackingParams(seed=1)
    h = params_hash(cell, pk)
    assert h == params_hash(CellParams(r_out_m=0.03), PackingParams(seed=1))
    assert h != params_hash(cell, PackingParams(seed=2))
    assert h != params_hash(CellParams(r_out_m=0.031), pk)
    assert h != params_hash(cell, PackingParams(seed=1, target_fraction_2d=0.74))


def test_rain_numerics_stiffness_and_time_step():
    cell, pk = CellParams(r_out_m=0.1), PackingParams(restitution=0.2, overlap_ratio=0.005,
                                                       steps_per_collision=10.0)
    sizes = grain_sizes(cell, pk)
    num = rain_numerics(cell, pk, sizes)
    rho = cell.density_2d
    assert rho == pytest.approx(2 / 3 * 2600 * 1e-3)
    # hydrostatic load per floor grain / kn = overlap_ratio * d_mean
    load = 0.87 * rho * 9.81 * num.fill_height_m * sizes.d_mean_m
    assert load / num.kn_n_m == pytest.approx(0.005 * sizes.d_mean_m, rel=1e-12)
    # restitution of the mean pair from the linear spring-dashpot solution
    m_eff = 0.5 * rho * sizes.mean_area_m2
    w0 = math.sqrt(num.kn_n_m / m_eff)
    beta = 0.5 * num.gamman_per_s
    assert math.exp(-math.pi * beta / math.sqrt(w0 ** 2 - beta ** 2)) == pytest.approx(0.2, rel=1e-10)
    m_min = rho * math.pi * sizes.d_min_m ** 2 / 4
    assert num.dt_s == pytest.approx(math.pi * math.sqrt(0.5 * m_min / num.kn_n_m) / 10.0, rel=1e-12)
