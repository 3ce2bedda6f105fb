"""The filling stress: the experiment's vertical filling, replayed on the cut packing.

In the experiment (paper II) the cell is filled standing up, the bottom closed and the
inlet plugged; the grains' weight is carried down to the bottom and, by the Janssen
effect, to the two plates, so that the friction between layer and plates is "polarized in
the opposite direction of the gravity field" (paper III.A). The cell is then laid flat, the
plug and the side boundary removed, and the valve opened: the layer starts with the
in-plane stress of its own weight, locked in by the static plate friction. The paper's
numerical preparation (IV.B: geometric stacking, cut, shrink) starts stress-free instead,
and a stress-free frictionless layer has nothing but its weight to resist the drag
(eq. 1 with P_par = 0), which the steady pressure field at 2 kPa exceeds out to r ~ 17 cm
(docs/validation.md).

``initial_stress = "filling"`` ([injection]) replays the filling on the run's own contacts
before the valve opens (the stress lives in the contact overlaps, so it must be made with
the run's stiffness):

1. the cut packing, the rim closed by a ring of frozen grains just outside r_out and the
   inlet plugged by frozen grains inside r_in, is loaded by gravity in the plane along the
   filling direction (-y, as every packing here is filled), growing from 0 to g over
   ``fill_ramp_s`` (a slow filling), with the plate friction of eq. 1 and no weight on the
   plates (they stand vertical), until the plate friction holds every grain (at most
   ``fill_s``);
2. the cell is laid flat: the in-plane gravity is removed and the column weight returns to
   the plates (eq. 1's rho g d);
3. the plug and the ring are removed (the open rim and the inlet hole of the injection);
   the driver's relaxation then lets the grains at the two free boundaries settle until the
   friction holds them all.

The saturated in-plane stress of step 1 is Janssen's: per grain, the weight m g held by
the friction gamma lambda P_par pi r^2, i.e. P_par ~ (2/3) rho_glass d g / (gamma lambda)
(about 70 Pa for gamma = 0.25, lambda = 1, column volume), reached within a few screening
lengths d / (gamma lambda) below the top of the packing.
"""

from __future__ import annotations

import math

import numpy as np

#: Type of the frozen grains of the ring and the plug (liggghts_inputs/hele_shaw_layer.in).
FROZEN_TYPE = 2


def wall_grains(r_in_m: float, r_out_m: float, r_wall_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x, y, r) [m] of the frozen grains that close the cell during the filling: one ring of
    radius-``r_wall_m`` discs touching the rim circle from outside, and the inlet hole filled
    with rings of them inside r_in (the outermost touching the inlet circle from inside).
    Neighbours along a ring overlap by 10 % of a diameter, so that no grain passes between.
    """
    if not (0 < r_wall_m and 0 < r_in_m < r_out_m):
        raise ValueError("wall_grains: need 0 < r_wall_m and 0 < r_in_m < r_out_m")
    xs, ys = [], []

    def ring(radius):
        if radius <= 0.5 * r_wall_m:
            xs.append(np.zeros(1))
            ys.append(np.zeros(1))
            return
        n = max(3, math.ceil(2 * math.pi * radius / (1.8 * r_wall_m)))
        a = 2 * math.pi * np.arange(n) / n
        xs.append(radius * np.cos(a))
        ys.append(radius * np.sin(a))

    ring(r_out_m + r_wall_m)
    radius = r_in_m - r_wall_m
    while radius > -0.5 * r_wall_m:
        ring(max(radius, 0.0))
        radius -= 1.8 * r_wall_m
    x = np.concatenate(xs)
    y = np.concatenate(ys)
    return x, y, np.full(x.size, float(r_wall_m))


def fill_commands(friction, gap_m: float, stage: str, start_step: int = 0, ramp_steps: int = 0) -> list[str]:
    """LIGGGHTS commands of one stage of the filling: "stand" (in-plane gravity along -y,
    plates vertical: no weight on them) or "lay" (gravity back normal to the plates).
    The plate friction must stay the last force fix, hence the re-created integrator.

    The in-plane gravity grows linearly from 0 at ``start_step`` to g after ``ramp_steps``
    steps: the cell fills slowly, so the friction is mobilised as the weight arrives and
    the stress is Janssen's, not the overshoot of a layer dropped all at once."""
    if stage not in ("stand", "lay"):
        raise ValueError(f"fill_commands: unknown stage {stage!r}")
    common = (f"gamma {friction.gamma!r} lambda {friction.janssen_lambda!r} gap {gap_m!r} "
              f"every {friction.stress_every} volume {friction.stress_volume}")
    out = ["unfix integ", "unfix fric"]
    if stage == "stand":
        g = f"{friction.gravity_m_s2!r}"
        n, s0 = max(1, int(ramp_steps)), int(start_step)
        # no min() in LIGGGHTS 3.8 formulas: the comparisons are 0 or 1
        ramp = f"{g}*((step-{s0})/{n}*((step-{s0})<{n})+((step-{s0})>={n}))" if ramp_steps > 0 else g
        out += [f'variable fill_g equal "{ramp}"',
                "fix fill_gravity mobile gravity v_fill_g vector 0.0 -1.0 0.0",
                f"fix fric mobile plate_friction {common} gravity 0.0"]
    else:
        out += ["unfix fill_gravity",
                f"fix fric mobile plate_friction {common} gravity {friction.gravity_m_s2!r}"]
    # the layer script's integrator (variable integrator: nve/sphere, or nve, injection.py)
    return out + ["fix integ mobile ${integrator}"]
