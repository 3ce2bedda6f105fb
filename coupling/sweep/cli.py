"""``heleshaw sweep``: a case at several overpressures and packing seeds, the regime diagram.

    heleshaw sweep CASE --overpressure-pa 200,400,800|LO:HI:STEP [--seeds 1,2] [--jobs N]
                   [--ranks K] [--out DIR] [--set TABLE.KEY=VALUE ...]
                   [--find-thresholds [--resolution-pa R]] [--emit slurm]
    heleshaw sweep --collect DIR

One packing per seed, prepared once; ``--jobs`` runs at a time (each serial, or under
``mpirun -np K`` with ``--ranks K``); each run ends itself when its pattern is stable or a
finger breaks through (``[injection] stop_when_settled``). Restarted with the same arguments
(and the same ``--out``), a sweep skips the runs that completed and redoes the others; the
folder refuses other arguments. ``--find-thresholds`` bisects each regime change (P1: 1|2,
P2: 2|3, P3: 3|4) per seed after the coarse pass, to ``--resolution-pa``. ``--emit slurm``
writes the job-array script instead of running (the coarse pass; collect it afterwards with
``--collect``). Writes sweep.csv, thresholds.json, regime_diagram.png, r_i_t.png, A_i_t.png.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import shlex
import shutil
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

from coupling.errors import UserError
from coupling.sweep.plan import SweepFolder, SweepSpec, parse_pressures, parse_seeds
from coupling.sweep.thresholds import next_pressures


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("sweep", help="run a case at several overpressures and seeds: the regime diagram",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("case", nargs="?", help="case folder or case file")
    p.add_argument("--overpressure-pa", metavar="P1,P2,...|LO:HI:STEP")
    p.add_argument("--seeds", default="1", metavar="S1,S2,...", help="packing seeds (default 1)")
    p.add_argument("--jobs", type=int, default=1, metavar="N", help="runs at a time on this machine")
    p.add_argument("--ranks", type=int, default=1, metavar="K", help="MPI ranks of each run (mpirun -np K)")
    p.add_argument("--out", metavar="DIR", help="sweep folder (default: CASE/sweeps/NAME_<hash of the arguments>)")
    p.add_argument("--set", action="append", default=[], metavar="TABLE.KEY=VALUE")
    p.add_argument("--find-thresholds", action="store_true", help="bisect each regime change after the coarse pass")
    p.add_argument("--resolution-pa", type=float, metavar="R", help="bisection resolution [Pa] (default: step / 8)")
    p.add_argument("--emit", choices=("slurm",), help="write a Slurm job-array script instead of running")
    p.add_argument("--collect", metavar="DIR", help="build sweep.csv, thresholds.json and figures from run folders")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from coupling.sweep.collect import collect_rows, write_outputs
    if args.collect:
        root = Path(args.collect)
        rows = collect_rows(root)
        if not rows:
            raise UserError(f"--collect {root}: no finished run folder (status.json complete or failed) under it")
        th = write_outputs(root, rows)
        _print_thresholds(th, len(rows), root)
        return 0
    folder, overrides = _plan(args)
    folder.write_cases(overrides)
    if args.emit == "slurm":
        emit_slurm(folder)
        return 0
    runner = LocalRunner(folder, args.jobs)
    runner.prepare()
    spec = folder.spec
    pending = [(p, s) for s in spec.seeds for p in spec.pressures_pa]

    def stop(signum, _frame):          # Ctrl-C / SIGTERM: the runs checkpoint and stop too
        runner.stop_children()
        raise KeyboardInterrupt(signal.Signals(signum).name)

    old = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        failed = _run_passes(runner, folder, pending)
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
    rows = collect_rows(folder.root)
    th = write_outputs(folder.root, rows)
    _print_thresholds(th, len(rows), folder.root, wall_s=time.perf_counter() - runner.t0)
    if failed:
        print(f"heleshaw sweep: {failed} run(s) failed; see their status.json and log", file=sys.stderr)
        return 3
    return 0


def _run_passes(runner, folder, pending) -> int:
    """The coarse pass, then (--find-thresholds) the bisection passes; the failed runs."""
    from coupling.sweep.collect import collect_rows, per_seed_regimes
    spec = folder.spec
    failed = runner.run_all(pending)
    if spec.find_thresholds:
        while True:
            regimes = per_seed_regimes(collect_rows(folder.root))
            more = [(p, s) for s in spec.seeds for p in next_pressures(regimes.get(s, {}), spec.resolution_pa)]
            if not more:
                break
            failed += runner.run_all(more)
    return failed


def _plan(args) -> tuple[SweepFolder, dict]:
    """Validate every argument before anything is written; the sweep folder, checked."""
    from coupling.run.case import load_case
    from coupling.run.cli import parse_overrides
    if not args.case:
        raise UserError("give a CASE (or --collect DIR)")
    if args.overpressure_pa is None:
        raise UserError("--overpressure-pa is required (P1,P2,... or LO:HI:STEP, Pa)")
    pressures = parse_pressures(args.overpressure_pa)
    seeds = parse_seeds(args.seeds)
    if args.jobs < 1:
        raise UserError(f"--jobs {args.jobs}: must be at least 1")
    if args.ranks < 1:
        raise UserError(f"--ranks {args.ranks}: must be at least 1")
    overrides = parse_overrides(args.set)
    if "overpressure_pa" in overrides.get("injection", {}) or "seed" in overrides.get("packing", {}):
        raise UserError("--set injection.overpressure_pa / packing.seed: the sweep sets these (--overpressure-pa, --seeds)")
    if "packing_dir" in overrides.get("injection", {}):
        raise UserError("--set injection.packing_dir: a sweep prepares one packing per seed itself")
    case = load_case(args.case, overrides)                  # validates the case and the --set
    if case.injection.packing_dir is not None:
        raise UserError(f"{case.path}: [injection] packing_dir is set; a sweep prepares one packing per seed itself")
    resolution = None
    if args.find_thresholds:
        if args.emit:
            raise UserError("--find-thresholds with --emit: the bisection needs the coarse results; emit the "
                            "coarse pass, --collect it, and run the bisection locally")
        if len(pressures) < 2:
            raise UserError("--find-thresholds needs at least two coarse overpressures")
        resolution = args.resolution_pa
        if resolution is None:
            resolution = min(b - a for a, b in zip(pressures, pressures[1:])) / 8.0
        if not resolution > 0:
            raise UserError(f"--resolution-pa {args.resolution_pa}: must be > 0")
    elif args.resolution_pa is not None:
        raise UserError("--resolution-pa needs --find-thresholds")
    text = case.path.read_bytes()
    spec = SweepSpec(case=str(case.path.resolve()), case_sha256=hashlib.sha256(text).hexdigest(),
                     pressures_pa=pressures, seeds=seeds, sets=list(args.set), ranks=args.ranks,
                     find_thresholds=bool(args.find_thresholds), resolution_pa=resolution)
    out = Path(args.out) if args.out else case.folder / "sweeps" / f"{case.name}_{spec.digest()}"
    folder = SweepFolder(out.resolve(), spec, case.name)
    folder.check_or_create()
    return folder, overrides


class LocalRunner:
    """Runs the sweep's commands on this machine, ``jobs`` at a time, with a progress line."""

    def __init__(self, folder: SweepFolder, jobs: int):
        self.folder, self.jobs = folder, jobs
        self.t0 = time.perf_counter()
        self.done = self.skipped = self.running = 0
        self.total = 0
        self.run_wall: list[float] = []
        self.children: set[subprocess.Popen] = set()
        self.lock = threading.Lock()
        self.stopping = False

    def prepare(self) -> None:
        for seed in self.folder.spec.seeds:
            cmd = self.folder.prepare_command(seed)
            log = self.folder.case_dir(seed) / "prepare.log"
            with open(log, "w") as fh:
                rc = subprocess.call(cmd, stdout=fh, stderr=subprocess.STDOUT, env=_env())
            if rc != 0:
                raise UserError(f"preparing the packing of seed {seed} failed (exit {rc}); see {log}")

    def run_all(self, todo: list[tuple[float, int]]) -> int:
        """Run what is not complete; the number of failed runs."""
        f = self.folder
        work = []
        for p, s in todo:
            state = f.run_state(p, s)
            if state == "complete":
                self.skipped += 1
                continue
            if state == "failed":         # the run said why; running it again gives the same
                self.skipped += 1
                continue
            work.append((p, s))
        self.total += len(work)
        failed = 0
        with ThreadPoolExecutor(max_workers=self.jobs) as ex:
            futs = {ex.submit(self._one, p, s): (p, s) for p, s in work}
            self.running = min(self.jobs, len(work))
            for fut in as_completed(futs):
                rc, wall = fut.result()
                self.done += 1
                self.run_wall.append(wall)
                failed += rc != 0
                self._progress()
        return failed

    def _one(self, p: float, s: int) -> tuple[int, float]:
        if self.stopping:                  # the sweep was stopped: start nothing more
            return 130, 0.0
        d = self.folder.run_dir(p, s)
        cmd = self.folder.run_command(p, s)
        if (d / "checkpoint.npz").is_file() and (d / "config.toml").is_file():
            # an unfinished run with a checkpoint (killed, or stopped with the sweep): continue
            # it, with the numbers a fresh run would give (coupling/run/checkpoint.py)
            cmd = [*self.folder.python(), "run", "--resume", str(d)]
            if self.folder.spec.ranks > 1:
                cmd = ["mpirun", "-np", str(self.folder.spec.ranks), *cmd]
        elif d.exists():                   # an unfinished run without one: start it again
            shutil.rmtree(d)
        d.parent.mkdir(parents=True, exist_ok=True)
        t = time.perf_counter()
        with open(d.parent / f"{d.name}.log", "a") as fh:
            with self.lock:
                if self.stopping:
                    return 130, 0.0
                proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=_env())
                self.children.add(proc)
            try:
                rc = proc.wait()
            finally:
                with self.lock:
                    self.children.discard(proc)
        return rc, time.perf_counter() - t

    def stop_children(self) -> None:
        """SIGTERM to the runs under way: each ends its interval, writes a checkpoint and
        stops (status interrupted); the sweep started again continues them."""
        with self.lock:
            self.stopping = True
            children = list(self.children)
        for proc in children:
            proc.send_signal(signal.SIGTERM)
        for proc in children:
            proc.wait()

    def _progress(self) -> None:
        left = self.total - self.done
        running = min(self.jobs, left)
        mean = sum(self.run_wall) / len(self.run_wall) if self.run_wall else float("nan")
        eta = mean * left / max(1, self.jobs)
        print(f"heleshaw sweep: {self.done}/{self.total} runs done ({self.skipped} already complete), "
              f"{running} running, ETA {eta:.0f} s (this pass)", file=sys.stderr, flush=True)


def _env() -> dict:
    env = dict(os.environ)
    env.setdefault("OMPI_MCA_rmaps_base_oversubscribe", "1")
    return env


def emit_slurm(folder: SweepFolder) -> None:
    """tasks.txt (one command per run), prepare.txt, sweep.slurm (the array), prepare.slurm and
    submit.sh (the array after the packings)."""
    spec, root = folder.spec, folder.root
    tasks = [folder.line(folder.run_command(p, s)) for s in spec.seeds for p in spec.pressures_pa]
    (root / "tasks.txt").write_text("\n".join(tasks) + "\n")
    prep = [folder.line(folder.prepare_command(s)) for s in spec.seeds]
    (root / "prepare.txt").write_text("\n".join(prep) + "\n")
    q = shlex.quote
    (root / "prepare.slurm").write_text(
        "#!/bin/bash\n#SBATCH --job-name=heleshaw-prepare\n#SBATCH --ntasks=1\n"
        f"#SBATCH --output={q(str(root))}/prepare-%j.log\nset -euo pipefail\n"
        f"bash {q(str(root / 'prepare.txt'))}\n")
    (root / "sweep.slurm").write_text(
        "#!/bin/bash\n#SBATCH --job-name=heleshaw-sweep\n"
        f"#SBATCH --array=1-{len(tasks)}\n#SBATCH --ntasks={spec.ranks}\n"
        f"#SBATCH --output={q(str(root))}/runs/slurm-%A_%a.log\nset -euo pipefail\n"
        f"mkdir -p {q(str(root / 'runs'))}\n"
        f"line=$(sed -n \"${{SLURM_ARRAY_TASK_ID}}p\" {q(str(root / 'tasks.txt'))})\n"
        "eval \"$line\"\n")
    (root / "submit.sh").write_text(
        "#!/bin/bash\n# the packings first, then one array task per run; afterwards:\n"
        f"#   heleshaw sweep --collect {q(str(root))}\nset -euo pipefail\n"
        f"jid=$(sbatch --parsable {q(str(root / 'prepare.slurm'))})\n"
        f"sbatch --dependency=afterok:$jid {q(str(root / 'sweep.slurm'))}\n")
    (root / "submit.sh").chmod(0o755)
    print(f"heleshaw sweep: {len(tasks)} runs in {root / 'tasks.txt'}; submit with {root / 'submit.sh'}; "
          f"then heleshaw sweep --collect {root}", file=sys.stderr)


def _print_thresholds(th: dict, n_runs: int, root: Path, wall_s: float | None = None) -> None:
    parts = []
    for name, e in th["thresholds"].items():
        if e["mean_pa"] is None:
            side = ("below the lowest" if any(v.get("below_all") for v in e["seeds"].values())
                    else "above the highest")
            parts.append(f"{name} {side} pressure run")
        else:
            parts.append(f"{name} = {e['mean_pa']:.0f} Pa (seeds {e['min_pa']:.0f}-{e['max_pa']:.0f}, "
                         f"exp. {e['experiment_pa']:.0f})")
    wall = f", wall {wall_s:.0f} s" if wall_s is not None else ""
    print(f"heleshaw sweep: {n_runs} runs{wall}: " + "; ".join(parts), file=sys.stderr)
    print(f"heleshaw sweep: results in {root} (sweep.csv, thresholds.json, regime_diagram.png)", file=sys.stderr)
