"""What the pressure solver's tolerances cost and buy at full scale, on the Newton systems of a
real coupled run (issue 11: the solve is what keeps 2 ranks from being 1.7x faster than 1).

Two steps:

  capture   runs the case serially (numerics.overlap_pressure = false) for --duration-s and
            saves the inputs of every interval's gas step (pressure in, solid fraction at the
            start and end of the interval, solid velocity, interval length) to DIR/steps.npz
  replay    feeds those inputs, in order, to a fresh PressureSolver once per setting (the
            pressure chained from its own previous result, as the run does) and prints per
            setting: wall time per interval, Newton and CG iterations per interval, AMG
            builds, and the largest difference of its pressures from the reference setting
            (the first), in Pa and relative to the overpressure, and of the drag's input, the
            pressure gradient, relative to its largest value.

    .venv/bin/python bench/bench_solver_tolerance.py capture DIR [--case cases/paper_2p34kPa]
                     [--overpressure-pa 2000] [--duration-s 0.03] [--skip-s 0.0]
    .venv/bin/python bench/bench_solver_tolerance.py replay DIR
                     [--setting "tol_pa=0.1,linear_rtol=1e-4" ...] [--repeats 1]
    mpirun -np 2 .venv/bin/python bench/bench_solver_tolerance.py replay DIR ...

Under mpirun the replay's solver is shared by the ranks (PressureSolver(comm=...),
coupling/pressure/distributed.py: what ``mpirun -np 2 heleshaw run`` does on 2 cores); rank
0 prints.

Each --setting is one comma-separated list of SolverParams fields over the case's own
``[solver]`` (the paper cases: tol_pa = 0.1); the first setting is the reference (default:
the case's settings as they are); the word ``pyamg-gs`` in a setting smooths
with pyamg's gauss_seidel instead of coupling/pressure/_gs.c (the sweeps before issue 11's
eighth session). Settings run interleaved over the repeats (the machine's speed drifts);
the time printed is the median of the repeats.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _capture_child(case_dir: str, out: Path, p_pa: float, duration_s: float, skip_s: float) -> None:
    """Inside the capture run: wrap gas_step to record its inputs, then run the CLI."""
    import coupling.run.gas as gas_mod
    from coupling.cli import main

    rec: dict[str, list] = {k: [] for k in ("p_in", "rho", "ux", "uy", "rho_old", "dt", "t", "margin_m")}
    inner = gas_mod.gas_step
    clock = {"t": 0.0}

    def recording(solver, pressure, fields, fields_old, dt_s, solid_motion=True):
        if not rec["margin_m"]:
            rec["margin_m"].append(float(solver.grid.margin_m))
        if clock["t"] >= skip_s - 1e-12:
            rec["p_in"].append(np.asarray(pressure, dtype=np.float64).copy())
            rec["rho"].append(np.asarray(fields[0]).copy())
            rec["ux"].append(np.asarray(fields[1]).copy())
            rec["uy"].append(np.asarray(fields[2]).copy())
            rec["rho_old"].append(np.asarray(fields_old[0]).copy())
            rec["dt"].append(float(dt_s))
            rec["t"].append(clock["t"])
        clock["t"] += float(dt_s)
        return inner(solver, pressure, fields, fields_old, dt_s, solid_motion)

    gas_mod.gas_step = recording
    rc = main(["run", case_dir, "--out", str(out / "run"), "--set", f"injection.overpressure_pa={p_pa}",
               "--set", f"injection.duration_s={duration_s}", "--set", "output.vtk=false",
               "--set", "numerics.overlap_pressure=false"])
    np.savez(out / "steps.npz", **{k: np.asarray(v) for k, v in rec.items()})
    print(f"captured {len(rec['dt'])} gas steps into {out / 'steps.npz'} (run rc {rc})")


def capture(args) -> None:
    out = Path(args.dir)
    out.mkdir(parents=True, exist_ok=True)
    code = ("import sys; sys.path.insert(0, %r); import bench_solver_tolerance as b; "
            "b._capture_child(%r, b.Path(%r), %r, %r, %r)") % (
        str(Path(__file__).parent), args.case, str(out), args.overpressure_pa, args.duration_s, args.skip_s)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    subprocess.run([sys.executable, "-c", code], check=True, env=env, cwd=str(ROOT))


def _parse_setting(text: str) -> dict:
    from coupling.pressure import SolverParams
    fields = {f.name: f.type for f in dataclasses.fields(SolverParams)}
    out: dict = {}
    for item in filter(None, (s.strip() for s in text.split(","))):
        if item == "pyamg-gs":
            out["pyamg-gs"] = True
            continue
        key, _, val = item.partition("=")
        if key not in fields:
            raise SystemExit(f"bench_solver_tolerance: unknown SolverParams field {key!r}")
        out[key] = (int(val) if fields[key] in ("int", int) else val if fields[key] in ("str", str) else float(val))
    return out


class _PyamgSweeps:
    """pyamg's gauss_seidel behind the interface of coupling.pressure.linalg.GaussSeidel."""

    def forward(self, A, x, b):
        import pyamg
        pyamg.relaxation.relaxation.gauss_seidel(A, x, b, iterations=1, sweep="forward")

    def backward(self, A, x, b):
        import pyamg
        pyamg.relaxation.relaxation.gauss_seidel(A, x, b, iterations=1, sweep="backward")


def _comm():
    from mpi4py import MPI
    return MPI.COMM_WORLD if MPI.COMM_WORLD.Get_size() > 1 else None


def _replay_once(case, grid, steps, settings: dict, prepare=None):
    """Replay the captured intervals with a fresh solver of ``settings``: (wall s in all,
    Newton iterations, V-cycles, AMG set-ups, the pressures). ``prepare(solver)``, if given,
    is called on the new solver before the first interval (bench_solver_variants.py)."""
    import coupling.pressure.solver as solver_mod
    from coupling.pressure import PressureSolver
    from coupling.pressure.linalg import build_hierarchy

    settings = dict(settings)
    if settings.pop("pyamg-gs", False):
        def build(A):
            ml = build_hierarchy(A)
            for level in ml.levels[:-1]:
                level.smoother = _PyamgSweeps()
            return ml
        solver_mod.build_hierarchy = build
    else:
        solver_mod.build_hierarchy = build_hierarchy
    solver = PressureSolver(grid, case.gas_params(), dataclasses.replace(case.solver, **settings), comm=_comm())
    if prepare is not None:
        prepare(solver)
    P = steps["p_in"][0]
    out, newton, cg = [], 0, 0
    t0 = time.perf_counter()
    for k in range(steps["dt"].size):
        P = solver.step(P, steps["rho"][k], steps["ux"][k], steps["uy"][k], float(steps["dt"][k]),
                        solid_fraction_old_2d=steps["rho_old"][k])
        newton += solver.stats.newton_iterations
        cg += solver.stats.total_linear_iterations
        out.append(P)
    wall = time.perf_counter() - t0
    if _comm() is not None:
        wall = _comm().allreduce(wall, op=__import__("mpi4py").MPI.MAX)
    builds = solver._builds
    return wall, newton, cg, builds, np.asarray(out)


def load_captured(case_dir: str, capture_dir: str):
    """(case, grid, steps) of a ``capture`` folder: the case, the run's grid, the inputs."""
    import coupling  # noqa: F401  (thread pins)
    from coupling.grid import CellGrid
    from coupling.run.case import load_case

    case = load_case(case_dir)
    nm, cell = case.numerics, case.cell
    with np.load(Path(capture_dir) / "steps.npz") as z:
        steps = {k: z[k] for k in z.files}
    n_side = steps["p_in"].shape[-1]
    # the run's grid: its margin holds the grains' radius and the smoothing (injection.py)
    margin_m = (float(steps["margin_m"][0]) if steps.get("margin_m", np.empty(0)).size
                else (n_side / 2 - 1.5) * nm.cell_size_m - cell.r_out_m)
    grid = CellGrid(r_in_m=cell.r_in_m, r_out_m=cell.r_out_m, h_m=nm.cell_size_m, margin_m=margin_m)
    assert grid.shape == steps["p_in"].shape[1:], (grid.shape, steps["p_in"].shape)
    return case, grid, steps


def replay(args) -> None:
    case, grid, steps = load_captured(args.case, args.dir)
    n = steps["dt"].size
    p_atm = case.gas_params().p_atm_pa
    dp = float(np.max(steps["p_in"][0]) - p_atm)
    settings = [_parse_setting(s) for s in (args.setting or [""])]
    times: list[list[float]] = [[] for _ in settings]
    res = [None] * len(settings)
    for _ in range(args.repeats):
        for i, s in enumerate(settings):
            wall, newton, cg, builds, P = _replay_once(case, grid, steps, s)
            times[i].append(wall)
            res[i] = (newton, cg, builds, P)
    if _comm() is not None and _comm().Get_rank() != 0:
        return
    ref = res[0][3]
    h = grid.h_m
    gref = np.hypot(*np.gradient(ref, h, axis=(1, 2)))
    gscale = float(np.max(gref))
    ranks = _comm().Get_size() if _comm() is not None else 1
    print(f"{n} intervals from {args.dir} (t = {steps['t'][0]:.4f} .. {steps['t'][-1]:.4f} s), "
          f"overpressure {dp:.0f} Pa, {args.repeats} repeat(s), {ranks} rank(s)")
    print(f"{'setting':42s} {'s/interval':>10s} {'ratio':>6s} {'newton':>7s} {'cg':>6s} {'builds':>6s} "
          f"{'max|dP| Pa':>11s} {'/overp':>8s} {'max|d grad P|/max':>17s}")
    t_ref = float(np.median(times[0]))
    for i, s in enumerate(settings):
        newton, cg, builds, P = res[i]
        t = float(np.median(times[i]))
        dP = float(np.max(np.abs(P - ref)))
        g = np.hypot(*np.gradient(P, h, axis=(1, 2)))
        dg = float(np.max(np.abs(g - gref))) / gscale
        label = ",".join(f"{k}={v}" for k, v in s.items()) or "(the case's [solver])"
        print(f"{label:42s} {t / n:10.4f} {t / t_ref:6.3f} {newton / n:7.2f} {cg / n:6.2f} {builds:6d} "
              f"{dP:11.3g} {dP / dp:8.1e} {dg:17.2e}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("capture")
    c.add_argument("dir")
    c.add_argument("--case", default=str(ROOT / "cases" / "paper_2p34kPa"))
    c.add_argument("--overpressure-pa", type=float, default=2000.0)
    c.add_argument("--duration-s", type=float, default=0.03)
    c.add_argument("--skip-s", type=float, default=0.0, help="record only from this time on [s]")
    c.set_defaults(func=capture)
    r = sub.add_parser("replay")
    r.add_argument("dir")
    r.add_argument("--case", default=str(ROOT / "cases" / "paper_2p34kPa"))
    r.add_argument("--setting", action="append", help="comma-separated SolverParams fields (first: reference)")
    r.add_argument("--repeats", type=int, default=1)
    r.set_defaults(func=replay)
    args = ap.parse_args()
    args.func(args)


if __name__ == "__main__":
    main()
