"""Threshold bisection and the sweep's argument checks, on synthetic classifiers (no simulation)."""

from __future__ import annotations

import math

import pytest

from coupling.errors import UserError
from coupling.sweep.plan import parse_pressures, parse_seeds
from coupling.sweep.thresholds import bracket, next_pressures, non_monotone, summarize


def classifier(p1, p2, p3):
    return lambda p: 1 + (p >= p1) + (p >= p2) + (p >= p3)


def bisect(f, coarse, resolution):
    results = {p: f(p) for p in coarse}
    runs = len(coarse)
    while True:
        more = next_pressures(results, resolution)
        if not more:
            return results, runs
        for p in more:
            results[p] = f(p)
        runs += len(more)


@pytest.mark.parametrize("true", [(230.0, 1930.0, 2410.0), (611.3, 1250.0, 2999.9)])
def test_bisection_finds_known_thresholds_to_the_resolution_in_log2_runs(true):
    f = classifier(*true)
    coarse = [100.0 * k for k in range(1, 31)]        # 100 .. 3000 Pa, step 100
    res, runs = bisect(f, coarse, 10.0)
    th = summarize({1: res})["thresholds"]
    for name, t in zip(("P1", "P2", "P3"), true):
        e = th[name]["seeds"]["1"]
        assert e["lo_pa"] < t <= e["hi_pa"]
        assert e["hi_pa"] - e["lo_pa"] <= 10.0
        assert abs(th[name]["mean_pa"] - t) <= 5.0
    # each 100 Pa bracket halves to <= 10 Pa in ceil(log2(100 / 10)) = 4 runs
    assert runs == len(coarse) + 3 * math.ceil(math.log2(100.0 / 10.0))


def test_a_jump_over_two_regimes_shares_its_bisection_runs():
    f = classifier(100.0, 1500.0, 1520.0)              # P2 and P3 in the same coarse bracket
    res, runs = bisect(f, [50.0, 1000.0, 2000.0], 50.0)
    th = summarize({1: res})["thresholds"]
    assert th["P2"]["seeds"]["1"]["lo_pa"] < 1500.0 <= th["P2"]["seeds"]["1"]["hi_pa"]
    assert th["P3"]["seeds"]["1"]["lo_pa"] < 1520.0 <= th["P3"]["seeds"]["1"]["hi_pa"]
    # P1: 950 Pa -> <= 50 Pa in 5 runs; P2 and P3 share their first mid-point (1500 Pa, which
    # splits them), then 500 Pa -> <= 50 Pa in 4 runs each: 17, not the 18 of separate searches
    assert runs == 3 + 5 + 1 + 4 + 4


def test_seeds_mean_spread_and_disagreement():
    res = {1: {100.0: 1, 200.0: 2, 300.0: 3}, 2: {100.0: 1, 200.0: 1, 300.0: 3}}
    out = summarize(res)
    p1 = out["thresholds"]["P1"]
    assert p1["seeds"]["1"]["value_pa"] == 150.0 and p1["seeds"]["2"]["value_pa"] == 250.0
    assert p1["mean_pa"] == 200.0 and p1["min_pa"] == 150.0 and p1["max_pa"] == 250.0
    assert out["disagree_pa"] == [200.0]
    assert out["thresholds"]["P3"]["mean_pa"] is None
    assert out["thresholds"]["P3"]["seeds"]["1"]["above_all"]


def test_non_monotone_regimes_are_reported():
    assert non_monotone({100.0: 2, 200.0: 3, 300.0: 2, 400.0: 3}) == [300.0]
    assert bracket({100.0: 2, 200.0: 3, 300.0: 2}, 3) == (100.0, 200.0)


def test_bisection_rejects_zero_resolution():
    with pytest.raises(ValueError):
        next_pressures({1.0: 1, 2.0: 2}, 0.0)


@pytest.mark.parametrize("text, message", [
    ("", "empty"), ("300:100:50", "decreasing"), ("100:300:0", "step must be > 0"),
    ("300,200", "increase strictly"), ("100,100", "increase strictly"), ("a,b", "expected"),
    ("-5,10", "> 0 Pa"), ("1:2", "expected"),
])
def test_bad_pressure_lists_are_refused(text, message):
    with pytest.raises(UserError, match=message):
        parse_pressures(text)


def test_pressure_ranges_include_their_end():
    assert parse_pressures("200:1000:200") == [200.0, 400.0, 600.0, 800.0, 1000.0]
    assert parse_pressures("150,300.25") == [150.0, 300.2] or parse_pressures("150,300.25") == [150.0, 300.3]


@pytest.mark.parametrize("text", ["", "1,1", "x", "-1"])
def test_bad_seeds_are_refused(text):
    with pytest.raises(UserError):
        parse_seeds(text)


def test_experiment_thresholds_scale_to_the_same_rim_gradient():
    from coupling.sweep.thresholds import experiment_scale
    assert experiment_scale(0.003, 0.225) == pytest.approx(1.0)
    # cases/small_2p34kPa: 2340 Pa at full scale is 582 Pa in the 7.5 cm cell
    assert 2340.0 * experiment_scale(0.003, 0.075) == pytest.approx(582.0, rel=2e-3)
    th = summarize({1: {100.0: 1, 1000.0: 3}}, scale=0.5)
    assert th["thresholds"]["P2"]["experiment_pa"] == 950.0 and th["experiment_scale"] == 0.5
