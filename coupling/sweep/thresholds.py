"""Regime thresholds from runs at several overpressures (pure functions of the results).

The paper (section III) names three thresholds: P1 (regime 1 -> 2: the first grains move),
P2 (2 -> 3: the circular empty zone fingers) and P3 (3 -> 4: a finger breaks through). Here
P_t is the lowest overpressure at which the regime is at least t, for t = 2, 3, 4; with runs
at a set of pressures it is bracketed by the highest pressure below it with a lower regime
and the lowest pressure with regime >= t, and bisection halves the bracket until it is no
wider than the requested resolution.
"""

from __future__ import annotations

import math
from typing import Mapping

#: threshold name -> the regime it leads to (paper III)
THRESHOLDS = {"P1": 2, "P2": 3, "P3": 4}
#: the experiment's values [Pa] and their uncertainty (paper III)
EXPERIMENT_PA = {"P1": (200.0, None), "P2": (1900.0, 100.0), "P3": (2400.0, 100.0)}
#: The experiment's cell (paper II): inlet and rim radii [m].
EXPERIMENT_R_IN_M, EXPERIMENT_R_OUT_M = 0.003, 0.225


def experiment_scale(r_in_m: float, r_out_m: float) -> float:
    """Factor on the experiment's thresholds for a cell of other radii: the overpressure that
    gives the same steady radial gradient at the open rim, dP / (r_out ln(r_out / r_in)) (the
    scaling of cases/small_*; 1 for the experiment's cell)."""
    import math as _m
    return (r_out_m * _m.log(r_out_m / r_in_m)) / (EXPERIMENT_R_OUT_M * _m.log(EXPERIMENT_R_OUT_M / EXPERIMENT_R_IN_M))


#: pressures are run on a grid of this spacing [Pa] (folder names, repeatable mid-points)
PRESSURE_QUANTUM_PA = 0.1


def quantize(p_pa: float) -> float:
    return round(round(p_pa / PRESSURE_QUANTUM_PA) * PRESSURE_QUANTUM_PA, 6)


def bracket(results: Mapping[float, int], regime: int) -> tuple[float | None, float | None]:
    """(lo, hi): ``hi`` the lowest pressure with regime >= ``regime``, ``lo`` the highest
    pressure below ``hi`` with a lower regime (None where no run tells)."""
    above = [p for p, r in results.items() if r is not None and r >= regime]
    hi = min(above) if above else None
    below = [p for p, r in results.items() if r is not None and r < regime and (hi is None or p < hi)]
    lo = max(below) if below else None
    return lo, hi


def next_pressures(results: Mapping[float, int], resolution_pa: float) -> list[float]:
    """The mid-points to run next so that every bracketed threshold shrinks toward
    ``resolution_pa`` (one run per bracket and round; brackets shared by two thresholds
    are run once)."""
    if not resolution_pa > 0:
        raise ValueError("resolution_pa must be > 0")
    mids = set()
    for regime in THRESHOLDS.values():
        lo, hi = bracket(results, regime)
        if lo is None or hi is None or hi - lo <= resolution_pa:
            continue
        mid = quantize(0.5 * (lo + hi))
        if mid not in results and lo < mid < hi:
            mids.add(mid)
    return sorted(mids)


def non_monotone(results: Mapping[float, int]) -> list[float]:
    """Pressures whose regime is lower than at some lower pressure."""
    out, best = [], -math.inf
    for p in sorted(results):
        r = results[p]
        if r is None:
            continue
        if r < best:
            out.append(p)
        best = max(best, r)
    return out


def estimate(results: Mapping[float, int], regime: int) -> dict:
    """One seed's threshold: the bracket, its mid-point and half-width [Pa] (None when the
    runs do not bracket it: ``below_all`` or ``above_all`` says on which side it lies)."""
    lo, hi = bracket(results, regime)
    out = {"lo_pa": lo, "hi_pa": hi, "value_pa": None, "half_width_pa": None}
    if lo is not None and hi is not None:
        out.update(value_pa=0.5 * (lo + hi), half_width_pa=0.5 * (hi - lo))
    elif hi is not None:
        out["below_all"] = True          # already reached at the lowest pressure run
    elif results:
        out["above_all"] = True          # not reached at the highest pressure run
    return out


def summarize(per_seed: Mapping[int, Mapping[float, int]], scale: float = 1.0) -> dict:
    """thresholds.json: per threshold, each seed's estimate, the mean over the seeds that
    bracket it, their spread (standard deviation, min, max), and the pressures where seeds
    disagree on the regime; the experiment's values beside them, times ``scale`` for a cell
    of other size (``experiment_scale``)."""
    out: dict = {"thresholds": {}, "non_monotone_pa": {}, "disagree_pa": [], "experiment_scale": scale}
    for name, regime in THRESHOLDS.items():
        seeds = {int(s): estimate(res, regime) for s, res in sorted(per_seed.items())}
        vals = [e["value_pa"] for e in seeds.values() if e["value_pa"] is not None]
        entry = {"regime": regime, "seeds": {str(s): e for s, e in seeds.items()},
                 "experiment_pa": scale * EXPERIMENT_PA[name][0],
                 "experiment_uncertainty_pa": None if EXPERIMENT_PA[name][1] is None else scale * EXPERIMENT_PA[name][1],
                 "mean_pa": None, "std_pa": None, "min_pa": None, "max_pa": None, "n_seeds": len(vals)}
        if vals:
            mean = sum(vals) / len(vals)
            entry.update(mean_pa=mean, min_pa=min(vals), max_pa=max(vals),
                         std_pa=math.sqrt(sum((v - mean) ** 2 for v in vals) / len(vals)))
            exp = scale * EXPERIMENT_PA[name][0]
            entry["relative_error"] = (mean - exp) / exp
        out["thresholds"][name] = entry
    for s, res in sorted(per_seed.items()):
        bad = non_monotone(res)
        if bad:
            out["non_monotone_pa"][str(s)] = bad
    pressures = sorted({p for res in per_seed.values() for p in res})
    for p in pressures:
        regimes = {res[p] for res in per_seed.values() if p in res and res[p] is not None}
        if len(regimes) > 1:
            out["disagree_pa"].append(p)
    return out
