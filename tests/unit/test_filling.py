"""The frozen ring and plug that close the cell while it stands (coupling/run/filling.py)."""

from __future__ import annotations

import numpy as np
import pytest

from coupling.run.filling import fill_commands, wall_grains


def test_ring_touches_the_rim_from_outside_and_the_plug_fills_the_inlet():
    r_in, r_out, rw = 3e-3, 0.035, 0.45e-3
    x, y, r = wall_grains(r_in, r_out, rw)
    rr = np.hypot(x, y)
    ring = rr > r_out
    # the ring: centres one wall radius outside the rim, so its discs touch the circle
    np.testing.assert_allclose(rr[ring], r_out + rw, rtol=1e-12)
    # neighbours overlap: the widest gap between ring discs is below zero (no gap at all)
    a = np.sort(np.arctan2(y[ring], x[ring]))
    chord = 2 * (r_out + rw) * np.sin(0.5 * np.diff(np.append(a, a[0] + 2 * np.pi)))
    assert chord.max() < 2 * rw
    # the plug: all inside the inlet, the outermost ring touching it, no disc beyond it
    plug = ~ring
    assert np.all(rr[plug] + rw <= r_in + 1e-15)
    assert abs((rr[plug] + rw).max() - r_in) < 1e-12
    assert np.all(r == rw)


def test_bad_wall_arguments_and_stage_are_refused():
    with pytest.raises(ValueError):
        wall_grains(0.01, 0.005, 1e-4)
    with pytest.raises(ValueError):
        fill_commands(None, 1e-3, "upside-down")
