"""Calibrate the plate friction gamma at full scale as the paper did (section IV.B), by bisection.

    .venv/bin/python bench/calibrate_gamma.py [--lo 0.75] [--hi 1.0] [--steps 3]
        [--runs-dir DIR] [--jobs 2] [--low-pa 2000] [--high-pa 3000] [--seed 1]

The paper's stress-free preparation (geometric rule shrunk to a 2D fraction of 0.75, no
filling stress) with the new exchange defaults; gamma is the one free parameter. A gamma
*passes* when the layer does what the paper's simulation does at both pressures:

- at ``--low-pa`` (2 kPa): the cavity stops growing by 0.13 s (the paper's "about 60 ms",
  the issue's 0.1 s, and the paper's own 30 % on times: 0.13 s; the measures' growth test,
  confirmed over the rest of the 0.15 s run), in regime 2, with no grain pushed out of the
  rim and at most 1 % of the grains moving (faster than 1 mm/s) at the end;
- at ``--high-pa`` (3 kPa): a finger breaks through (regime 4) within 0.35 s (paper ~0.3 s).

Too weak a friction fails the low pressure (the layer creeps or slides out: raise gamma), or
the high one by a runaway instead of a finger (more than 1 % of the grains pushed out of
the rim, or most of the layer still moving, without a breakthrough: raise gamma); too strong
a one fails the high pressure by a round cavity that stops (lower gamma). The bracket
[lo, hi] must have lo too weak and hi too strong (checked first, from earlier runs if they
are in RUNS_DIR); each step runs the midpoint's two runs at once (``--jobs 2``) and halves
the bracket. If a midpoint fails both ways, no gamma passes (the criteria conflict) and the
search stops and says so. Every run is a plain ``heleshaw run`` folder ``g<gamma>_<P>``
in RUNS_DIR; a killed search started again reuses the finished runs. Writes
RUNS_DIR/calibration.json (every gamma tried, its verdicts, the final bracket).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "bench"))
sys.path.insert(0, str(REPO))

from validation import LONG, NEW_EXCHANGE, NO_FILL, PAPER_PREP, Run, case_folder  # noqa: E402

SETTLE_S = 0.15          # the low pressure must have settled by then
BREAK_S = 0.35           # the high pressure must have broken through by then


def run_name(gamma: float, p_pa: float, seed: int) -> str:
    return f"g{gamma:.4f}_{int(round(p_pa))}" + (f"_s{seed}" if seed != 1 else "")


STOPPED = "calibration_stop.json"   # a runaway this script stopped early (what it had measured)


def summary(runs_dir: Path, name: str) -> dict | None:
    d = runs_dir / name
    st, sm = d / "status.json", d / "summary.json"
    if st.is_file() and json.loads(st.read_text()).get("status") == "complete" and sm.is_file():
        return json.loads(sm.read_text())
    if (d / STOPPED).is_file():
        return json.loads((d / STOPPED).read_text())
    return None


def runaway(out: Path) -> dict | None:
    """A run whose layer is running away (more than RUNAWAY_REMOVED of the grains out of the
    rim, no breakthrough): the last row as a summary, so that it can be stopped early."""
    from coupling.io import read_timeseries
    f = out / "timeseries.csv"
    if not f.is_file():
        return None
    try:
        ts = read_timeseries(f)
    except Exception:
        return None
    if ts["t_s"].size == 0:
        return None
    n0 = float(ts["n_grains"][0] + ts["n_removed"][0])
    removed = float(ts["n_removed"][-1])
    if removed <= RUNAWAY_REMOVED * n0 or int(ts["regime"][-1]) == 4:
        return None
    return {"regime": int(ts["regime"][-1]), "r_i_m": float(ts["r_i_m"][-1]), "t_stable_s": None,
            "t_breakthrough_s": None, "n_grains_removed": int(removed), "n_grains_initial": int(n0),
            "end_reason": f"runaway: stopped by calibrate_gamma at t = {float(ts['t_s'][-1]):.3f} s",
            "simulated_s": float(ts["t_s"][-1])}


def _stop_if_runaway(out: Path, pid: int) -> bool:
    s = runaway(out)
    if s is None:
        return False
    (out / STOPPED).write_text(json.dumps(s, indent=1))
    try:
        os.kill(pid, 15)
    except OSError:
        pass
    print(f"{out.name}: {s['end_reason']} ({s['n_grains_removed']} grains out)", flush=True)
    return True


def _live_pid(out: Path) -> int | None:
    """The pid of a run still running in ``out`` (status incomplete, its process alive)."""
    st = out / "status.json"
    if not st.is_file():
        return None
    info = json.loads(st.read_text())
    pid = info.get("pid")
    if info.get("status") != "incomplete" or not pid:
        return None
    try:
        os.kill(int(pid), 0)
    except OSError:
        return None
    return int(pid)


def do_run(runs_dir: Path, gamma: float, p_pa: float, seed: int, duration_s: float) -> dict:
    name = run_name(gamma, p_pa, seed)
    done = summary(runs_dir, name)
    if done is not None:
        return done
    packing = {**PAPER_PREP, **({"seed": seed} if seed != 1 else {})}
    folder = case_folder(runs_dir, Run(name, "", p_pa, packing))
    out = runs_dir / name
    live = _live_pid(out)
    if live:                                  # started by an earlier search that was stopped
        import time
        print(f"waiting for {name} (pid {live}), started earlier", flush=True)
        while _live_pid(out):
            if _stop_if_runaway(out, live):
                break
            time.sleep(20)
        done = summary(runs_dir, name)
        if done is not None:
            return done
    if out.exists():                          # an unfinished run: start it again
        import shutil
        shutil.rmtree(out)
    sets = {**LONG, **NO_FILL, **NEW_EXCHANGE, "friction.gamma": gamma,
            "injection.overpressure_pa": p_pa, "injection.duration_s": duration_s}
    cmd = [str(REPO / ".venv" / "bin" / "heleshaw"), "run", str(folder), "--out", str(out)]
    for k, v in sets.items():
        text = ("true" if v else "false") if isinstance(v, bool) else (f'"{v}"' if isinstance(v, str) else repr(v))
        cmd += ["--set", f"{k}={text}"]
    print("$ " + " ".join(cmd), flush=True)
    env = {**os.environ, "OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1"}
    import time
    with open(runs_dir / f"{name}.log", "w") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env)
        while proc.poll() is None:
            if _stop_if_runaway(out, proc.pid):
                proc.wait()
                break
            time.sleep(20)
        rc = 0 if (out / STOPPED).is_file() else proc.returncode
    s = summary(runs_dir, name)
    if rc != 0 or s is None:
        raise SystemExit(f"calibrate_gamma: run {name} failed (exit {rc}); see {runs_dir / (name + '.log')}")
    return s


MOVING_MAX = 0.01       # fraction of the grains still moving at the end of the low-pressure run


def moving_fraction(runs_dir: Path, name: str) -> float:
    from coupling.io import read_timeseries
    ts = read_timeseries(runs_dir / name / "timeseries.csv")
    return float(ts["n_moving"][-1] / max(1.0, ts["n_grains"][-1]))


STOP_BY_S = 0.13 + 1e-6    # the low-pressure cavity must have stopped growing by then
CONFIRM_S = 0.02 - 1e-6     # ... and stay so for at least this long (the rest of the run)
# (the 1e-6 s: snapshot times are sums of time steps, 0.15 - 0.13 comes out 0.019999...)


def stop_time(runs_dir: Path, name: str) -> float:
    """When the cavity stopped growing (coupling.measure.series.growth_stop_time with a
    confirmation window of CONFIRM_S instead of the measures' default), NaN if it did not."""
    from dataclasses import replace

    from coupling.io import read_timeseries
    from coupling.measure import MeasureParams
    from coupling.measure.series import growth_stop_time
    ts = read_timeseries(runs_dir / name / "timeseries.csv")
    params = replace(MeasureParams(), stable_window_s=CONFIRM_S)
    return float(growth_stop_time(ts["t_s"], ts["r_i_m"], ts["A_i_m2"], params))


def verdict_low(s: dict, moving: float, t_stop: float) -> str:
    """'ok' (the cavity stopped by STOP_BY_S, no grain out, the layer at rest), else 'weak'."""
    stopped = t_stop <= STOP_BY_S          # False for NaN
    ok = stopped and s.get("regime") == 2 and s.get("n_grains_removed", 1) == 0 and moving <= MOVING_MAX
    return "ok" if ok else "weak"


RUNAWAY_REMOVED = 0.01   # fraction of the grains pushed out of the rim: the layer runs away
RUNAWAY_MOVING = 0.5     # fraction still moving at the end without a breakthrough: the same


def verdict_high(s: dict, moving: float) -> str:
    """'ok' (broke through); 'weak' (the layer runs away as a whole); else 'strong'."""
    if s.get("regime") == 4:
        return "ok"
    removed = s.get("n_grains_removed", 0) / max(1, s.get("n_grains_initial", 1))
    return "weak" if removed > RUNAWAY_REMOVED or moving > RUNAWAY_MOVING else "strong"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lo", type=float, default=0.75)
    ap.add_argument("--hi", type=float, default=1.0)
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--low-pa", type=float, default=2000.0)
    ap.add_argument("--high-pa", type=float, default=3000.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--runs-dir", default=str(REPO / "bench" / "validation_runs"))
    args = ap.parse_args(argv)
    runs_dir = Path(args.runs_dir).resolve()
    runs_dir.mkdir(parents=True, exist_ok=True)
    record_file = runs_dir / "calibration.json"
    record = json.loads(record_file.read_text()) if record_file.is_file() else {"tried": {}}

    def evaluate(gamma: float) -> tuple[str, str]:
        with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as ex:
            lo_f = ex.submit(do_run, runs_dir, gamma, args.low_pa, args.seed, SETTLE_S)
            hi_f = ex.submit(do_run, runs_dir, gamma, args.high_pa, args.seed, BREAK_S)
            s_lo, s_hi = lo_f.result(), hi_f.result()
        moving = moving_fraction(runs_dir, run_name(gamma, args.low_pa, args.seed))
        moving_hi = moving_fraction(runs_dir, run_name(gamma, args.high_pa, args.seed))
        t_stop = stop_time(runs_dir, run_name(gamma, args.low_pa, args.seed))
        v = (verdict_low(s_lo, moving, t_stop), verdict_high(s_hi, moving_hi))
        record["tried"][f"{gamma:.4f}"] = {
            "low": {"p_pa": args.low_pa, "verdict": v[0], "regime": s_lo.get("regime"),
                    "end_reason": s_lo.get("end_reason"), "r_i_m": s_lo.get("r_i_m"),
                    "t_stable_s": s_lo.get("t_stable_s"), "removed": s_lo.get("n_grains_removed"),
                    "moving_fraction_end": moving, "t_stop_s": None if t_stop != t_stop else t_stop},
            "high": {"p_pa": args.high_pa, "verdict": v[1], "regime": s_hi.get("regime"),
                     "end_reason": s_hi.get("end_reason"), "r_i_m": s_hi.get("r_i_m"),
                     "t_breakthrough_s": s_hi.get("t_breakthrough_s"), "removed": s_hi.get("n_grains_removed"),
                     "moving_fraction_end": moving_hi}}
        record_file.write_text(json.dumps(record, indent=1))
        print(f"gamma {gamma:.4f}: {args.low_pa:g} Pa {v[0]}, {args.high_pa:g} Pa {v[1]}", flush=True)
        return v

    lo, hi = args.lo, args.hi
    for step in range(args.steps):
        mid = 0.5 * (lo + hi)
        v_lo, v_hi = evaluate(mid)
        if v_lo == "ok" and v_hi == "ok":
            record["result"] = {"gamma": mid, "bracket": [lo, hi], "passes": True}
            lo = hi = mid
            break
        if v_lo == "weak" and v_hi == "strong":
            record["result"] = {"gamma": None, "bracket": [lo, hi], "passes": False,
                                "why": f"gamma {mid:.4f} is too weak at {args.low_pa:g} Pa and too strong "
                                       f"at {args.high_pa:g} Pa: no gamma meets both criteria"}
            break
        if "weak" in (v_lo, v_hi):
            lo = mid               # too weak at one pressure (and not too strong at the other)
        else:
            hi = mid               # holds at the low pressure, a round cavity at the high one
        record["result"] = {"gamma": None, "bracket": [lo, hi], "passes": None}
        record_file.write_text(json.dumps(record, indent=1))
    record_file.write_text(json.dumps(record, indent=1))
    print(json.dumps(record.get("result"), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
