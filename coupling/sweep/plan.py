"""A sweep's arguments, its folder and the command of each run.

The sweep folder::

    sweep.json          the arguments (a restart with other ones is refused)
    cases/NAME_seedS/   the resolved case of each packing seed (--set applied), its packing
    runs/pPRESSURE_sS/  one ``heleshaw run`` folder per overpressure and seed
    tasks.txt           the command of each run, one per line (what the Slurm array runs)
    sweep.csv, thresholds.json, regime_diagram.png, r_i_t.png, A_i_t.png

Each run is ``heleshaw run cases/NAME_seedS --out runs/ID --set injection.overpressure_pa=P``
(under ``mpirun -np K`` with ``--ranks K``), the same line locally and in the array.
"""

from __future__ import annotations

import hashlib
import json
import math
import shlex
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path

from coupling.errors import UserError
from coupling.sweep.thresholds import quantize


def parse_pressures(text: str) -> list[float]:
    """``200,400,600`` or ``LO:HI:STEP`` (HI included) [Pa] -> strictly increasing pressures."""
    text = (text or "").strip()
    if not text:
        raise UserError("--overpressure-pa is empty; give P1,P2,... or LO:HI:STEP in Pa")
    try:
        if ":" in text:
            parts = [float(x) for x in text.split(":")]
            if len(parts) != 3:
                raise ValueError
            lo, hi, step = parts
            if not step > 0:
                raise UserError(f"--overpressure-pa {text}: the step must be > 0")
            if hi < lo:
                raise UserError(f"--overpressure-pa {text}: decreasing range (HI < LO)")
            n = int(math.floor((hi - lo) / step + 1e-9)) + 1
            values = [lo + i * step for i in range(n)]
        else:
            values = [float(x) for x in text.split(",")]
    except ValueError:
        raise UserError(f"--overpressure-pa {text!r}: expected P1,P2,... or LO:HI:STEP (numbers, Pa)") from None
    values = [quantize(v) for v in values]
    if any(not math.isfinite(v) or v <= 0 for v in values):
        raise UserError(f"--overpressure-pa {text}: every overpressure must be a finite number > 0 Pa")
    if any(b <= a for a, b in zip(values, values[1:])):
        raise UserError(f"--overpressure-pa {text}: pressures must increase strictly")
    return values


def parse_seeds(text: str) -> list[int]:
    try:
        seeds = [int(x) for x in str(text).split(",") if x.strip()]
    except ValueError:
        raise UserError(f"--seeds {text!r}: expected integers, e.g. 1,2,3") from None
    if not seeds or len(set(seeds)) != len(seeds) or min(seeds) < 0:
        raise UserError(f"--seeds {text!r}: expected distinct non-negative integers, e.g. 1,2,3")
    return seeds


@dataclass
class SweepSpec:
    """What decides a sweep's results (the folder refuses to mix different ones); --jobs does not."""
    case: str                              # the case file, resolved
    case_sha256: str                       # of its text: an edited case is another sweep
    pressures_pa: list[float]
    seeds: list[int]
    sets: list[str] = field(default_factory=list)
    ranks: int = 1
    find_thresholds: bool = False
    resolution_pa: float | None = None

    def digest(self) -> str:
        return hashlib.sha256(json.dumps(asdict(self), sort_keys=True).encode()).hexdigest()[:10]


def run_id(p_pa: float, seed: int) -> str:
    return f"p{quantize(p_pa):g}_s{seed}"


class SweepFolder:
    """The sweep folder of ``spec`` at ``root`` (created, or checked against its sweep.json)."""

    def __init__(self, root: Path, spec: SweepSpec, case_name: str):
        self.root, self.spec, self.case_name = Path(root), spec, case_name

    def check_or_create(self) -> None:
        meta = self.root / "sweep.json"
        if meta.is_file():
            try:
                old = json.loads(meta.read_text())
            except (OSError, ValueError) as exc:
                raise UserError(f"{meta}: unreadable ({exc}); choose another --out") from None
            new = asdict(self.spec)
            diff = [k for k in new if old.get(k) != new[k]]
            if diff:
                raise UserError(f"sweep folder {self.root} was made with other arguments "
                                f"({', '.join(diff)} differ); give the same ones to resume, or another --out")
        elif self.root.exists() and any(self.root.iterdir()):
            raise UserError(f"{self.root} exists, is not empty and is no sweep folder; choose another --out")
        else:
            try:
                self.root.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise UserError(f"cannot create the sweep folder {self.root}: {exc.strerror}") from None
            from coupling.io import write_json_atomic
            write_json_atomic(meta, asdict(self.spec))

    def case_dir(self, seed: int) -> Path:
        return self.root / "cases" / f"{self.case_name}_seed{seed}"

    def run_dir(self, p_pa: float, seed: int) -> Path:
        return self.root / "runs" / run_id(p_pa, seed)

    def write_cases(self, overrides: dict) -> None:
        """The resolved case of each seed (the user's --set applied), once."""
        from coupling.run.case import load_case
        for seed in self.spec.seeds:
            d = self.case_dir(seed)
            if (d / "case.toml").is_file():
                continue
            case = load_case(self.spec.case, {**overrides, "packing": {**overrides.get("packing", {}), "seed": seed}})
            d.mkdir(parents=True, exist_ok=True)
            (d / "case.toml").write_text(case.to_toml())

    def python(self) -> list[str]:
        return [sys.executable, "-m", "coupling.cli"]

    def prepare_command(self, seed: int) -> list[str]:
        return [*self.python(), "prepare", str(self.case_dir(seed))]

    def run_command(self, p_pa: float, seed: int) -> list[str]:
        cmd = [*self.python(), "run", str(self.case_dir(seed)), "--out", str(self.run_dir(p_pa, seed)),
               "--set", f"injection.overpressure_pa={quantize(p_pa)!r}", "--set", "output.progress=false"]
        if self.spec.ranks > 1:
            cmd = ["mpirun", "-np", str(self.spec.ranks), *cmd]
        return cmd

    @staticmethod
    def line(cmd: list[str]) -> str:
        return shlex.join(cmd)

    def run_state(self, p_pa: float, seed: int) -> str:
        """"complete" (summary written), "failed" (the run said why), or "todo"."""
        d = self.run_dir(p_pa, seed)
        try:
            status = json.loads((d / "status.json").read_text()).get("status")
        except (OSError, ValueError):
            return "todo"
        if status == "complete" and (d / "summary.json").is_file():
            return "complete"
        return "failed" if status == "failed" else "todo"
