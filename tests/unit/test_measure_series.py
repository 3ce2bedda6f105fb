"""Growth-stop, breakthrough and front-at-rim times from a series of measures."""

import math

import numpy as np
import pytest

from coupling.errors import UserError
from coupling.measure import MeasureParams, summarize_series
from coupling.measure.series import growth_stop_time

P = MeasureParams()


def test_growth_stop_of_saturating_curve():
    t = np.linspace(0, 1, 201)
    r = 0.02 * (1 - np.exp(-t / 0.05))
    A = np.pi * r ** 2
    ts = growth_stop_time(t, r, A, P)
    # r_final - r(t) = 0.02 exp(-t/0.05) <= tol  and  A criterion: both hold from about here:
    t_r = -0.05 * math.log(P.growth_tolerance_m / 0.02)
    t_a = -0.05 * math.log(1 - math.sqrt(1 - P.growth_tolerance_rel))
    assert ts == pytest.approx(max(t_r, t_a), abs=t[1] - t[0])


def test_no_growth_stop_if_still_growing():
    t = np.linspace(0, 0.3, 31)
    assert math.isnan(growth_stop_time(t, 0.1 * t, t, P))


def test_no_growth_stop_too_close_to_the_end():
    t = np.linspace(0, 0.1, 11)
    r = np.r_[np.linspace(0, 0.01, 9), 0.01, 0.01]       # stops at t = 0.08, run ends at 0.1 < window
    assert math.isnan(growth_stop_time(t, r, r, MeasureParams(stable_window_s=0.05)))
    assert growth_stop_time(t, r, r, MeasureParams(stable_window_s=0.01)) == pytest.approx(0.08)


def test_summary_breakthrough_and_front_times():
    rows = [dict(t_s=0.01 * i, r_i_m=0.001 * i, A_i_m2=1e-5 * i, regime=2 if i < 7 else 4,
                 breakthrough=i >= 7, r_front_m=min(0.005 * i, 0.04)) for i in range(10)]
    s = summarize_series(rows, P, r_out_m=0.04)
    assert s["regime"] == 4
    assert s["t_breakthrough_s"] == pytest.approx(0.07)
    assert s["t_front_at_rim_s"] == pytest.approx(0.08)     # 0.005*8 = 0.04 >= 0.04 - 2 mm (0.038 at i=8)


def test_bad_series():
    with pytest.raises(UserError):
        summarize_series([], P, 0.04)
    with pytest.raises(UserError, match="increasing"):
        growth_stop_time([0, 0.2, 0.1], [0, 0, 0], [0, 0, 0], P)
