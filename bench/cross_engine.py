"""The same cases on both engines (issue 13): LIGGGHTS and LAMMPS, three packing seeds.

    .venv/bin/python bench/cross_engine.py [--out DIR] [--cases quickstart,small_2p34kPa]
                                           [--seeds 1,2,3] [--set TABLE.KEY=VALUE ...]

For each case and seed: one packing (prepared by the first run, reused by the second), then
``heleshaw run`` with ``[engine] name = "liggghts"`` and with ``"lammps"`` on it. Prints and
writes OUT/cross_engine.md: regime, r_i, A_i, t_stable, grains removed and wall time per
run, and per case the spread over the seeds of one engine beside the difference between the
engines (the agreement asked for: the engines' difference within the seeds' spread).
Resumable: finished runs (status complete) are kept.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from coupling.config import dump_toml, read_toml  # noqa: E402

ENGINES = ("liggghts", "lammps")


def case_copy(out: Path, case: str, seed: int) -> Path:
    folder = out / "cases" / f"{case}_s{seed}"
    if not (folder / "case.toml").is_file():
        data = read_toml(REPO / "cases" / case / "case.toml")
        data.setdefault("packing", {})["seed"] = seed
        data.setdefault("output", {}).update({"vtk": False, "figures": False, "progress": False})
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "case.toml").write_text(f"# cases/{case} with packing seed {seed} (bench/cross_engine.py)\n"
                                          + dump_toml(data))
    return folder


def run(out: Path, case: str, seed: int, engine: str, sets: list[str]) -> dict:
    d = out / "runs" / f"{case}_s{seed}_{engine}"
    st = d / "status.json"
    if st.is_file() and json.loads(st.read_text()).get("status") == "complete":
        return json.loads((d / "summary.json").read_text())
    if d.exists():
        import shutil
        shutil.rmtree(d)
    cmd = [sys.executable, "-m", "coupling.cli", "run", str(case_copy(out, case, seed)), "--out", str(d),
           "--set", f'engine.name="{engine}"']
    for s in sets:
        cmd += ["--set", s]
    print("$ " + " ".join(cmd), flush=True)
    env = {**os.environ, "OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1"}
    proc = subprocess.run(cmd, capture_output=True, text=True, errors="replace", env=env)
    if proc.returncode != 0:
        raise SystemExit(f"cross_engine: {d.name} failed: {proc.stderr.strip().splitlines()[-1:]}")
    return json.loads((d / "summary.json").read_text())


def _mm(v):
    return "-" if v is None else f"{1e3 * v:.2f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(REPO / "bench" / "cross_engine_runs"))
    ap.add_argument("--cases", default="quickstart")
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--set", action="append", default=[])
    args = ap.parse_args(argv)
    out = Path(args.out).resolve()
    seeds = [int(s) for s in args.seeds.split(",")]
    lines = ["# The same cases on LIGGGHTS and on LAMMPS", "",
             f"`.venv/bin/python bench/cross_engine.py --cases {args.cases} --seeds {args.seeds}"
             + "".join(f" --set {s}" for s in args.set) + "`", ""]
    for case in args.cases.split(","):
        res = {(s, e): run(out, case, s, e, args.set) for s in seeds for e in ENGINES}
        lines += [f"## {case}", "", "| seed | engine | regime | r_i [mm] | A_i [cm^2] | t_stable [s] | removed | wall [s] |",
                  "|---|---|---|---|---|---|---|---|"]
        for s in seeds:
            for e in ENGINES:
                r = res[(s, e)]
                ts = r.get("t_stable_s")
                lines.append(f"| {s} | {e} | {r['regime']} | {_mm(r['r_i_m'])} | {1e4 * (r['A_i_m2'] or 0):.2f} | "
                             f"{'-' if ts is None else f'{ts:.3f}'} | {r['n_grains_removed']} | {r['wall_time_s']:.0f} |")
        lines += ["", "| quantity | spread over seeds, LIGGGHTS (max - min) | spread over seeds, LAMMPS | "
                      "largest engine difference at one seed | within the spread |", "|---|---|---|---|---|"]
        for key, scale, unit in (("r_i_m", 1e3, "mm"), ("A_i_m2", 1e4, "cm^2")):
            vals = {e: np.array([res[(s, e)][key] or 0.0 for s in seeds]) * scale for e in ENGINES}
            spread = {e: float(np.ptp(v)) for e, v in vals.items()}
            diff = float(np.max(np.abs(vals["liggghts"] - vals["lammps"])))
            ok = diff <= max(spread.values())
            lines.append(f"| {key} [{unit}] | {spread['liggghts']:.3g} | {spread['lammps']:.3g} | {diff:.3g} | "
                         f"{'yes' if ok else 'no'} |")
        same = all(res[(s, 'liggghts')]['regime'] == res[(s, 'lammps')]['regime'] for s in seeds)
        lines += ["", f"Same regime on both engines at every seed: {'yes' if same else 'no'}.", ""]
    text = "\n".join(lines) + "\n"
    (out / "cross_engine.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
