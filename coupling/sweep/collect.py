"""sweep.csv, thresholds.json and the figures from finished run folders, wherever they ran.

A run folder counts when its status.json says ``complete`` (or ``failed``: a row with the
reason and no regime); its overpressure and packing seed are read from its config.toml.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

from coupling.config import read_toml
from coupling.errors import UserError
from coupling.sweep.thresholds import experiment_scale, summarize

COLUMNS = ["overpressure_pa", "seed", "regime", "r_i_m", "r_c_m", "A_i_m2", "A_c_m2", "k", "t_stable_s",
           "t_breakthrough_s", "n_grains_removed", "end_reason", "status", "wall_s", "run"]


def find_runs(root: Path) -> list[Path]:
    """Run folders under ``root`` (those with a status.json), sorted."""
    return sorted(p.parent for p in Path(root).rglob("status.json"))


def run_row(run_dir: Path, root: Path) -> dict[str, Any] | None:
    try:
        status = json.loads((run_dir / "status.json").read_text())
        config = read_toml(run_dir / "config.toml")
    except (OSError, ValueError, UserError):
        return None
    state = status.get("status")
    if state not in ("complete", "failed"):
        return None
    row: dict[str, Any] = {k: None for k in COLUMNS}
    row.update(overpressure_pa=float(config["injection"]["overpressure_pa"]), seed=int(config["packing"]["seed"]),
               _cell=(float(config["cell"]["r_in_m"]), float(config["cell"]["r_out_m"])),
               status=state, run=str(run_dir.relative_to(root)) if run_dir.is_relative_to(root) else str(run_dir))
    if state == "complete":
        try:
            s = json.loads((run_dir / "summary.json").read_text())
        except (OSError, ValueError):
            return None
        for k in ("regime", "r_i_m", "r_c_m", "A_i_m2", "A_c_m2", "k", "t_stable_s", "t_breakthrough_s",
                  "n_grains_removed", "end_reason"):
            row[k] = s.get(k)
        row["wall_s"] = s.get("wall_time_s")
    else:
        row["end_reason"] = status.get("reason", "failed")
    return row


def collect_rows(root: Path) -> list[dict[str, Any]]:
    root = Path(root)
    if not root.is_dir():
        raise UserError(f"--collect {root}: no such folder")
    rows = [r for r in (run_row(d, root) for d in find_runs(root)) if r is not None]
    return sorted(rows, key=lambda r: (r["overpressure_pa"], r["seed"], r["run"]))


def csv_text(rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for r in rows:
        w.writerow(["" if r[c] is None else (repr(r[c]) if isinstance(r[c], float) else r[c]) for c in COLUMNS])
    return buf.getvalue()


def per_seed_regimes(rows) -> dict[int, dict[float, int]]:
    out: dict[int, dict[float, int]] = {}
    for r in rows:
        if r["regime"] is not None:
            out.setdefault(int(r["seed"]), {})[float(r["overpressure_pa"])] = int(r["regime"])
    return out


def write_outputs(root: Path, rows: list[dict[str, Any]], *, figures: bool = True) -> dict:
    """sweep.csv, thresholds.json and (``figures``) the PNGs into ``root``; the thresholds."""
    from coupling.io import write_json_atomic, write_text_atomic
    root = Path(root)
    write_text_atomic(root / "sweep.csv", csv_text(rows))
    cells = {r["_cell"] for r in rows if r.get("_cell")}
    scale = experiment_scale(*cells.pop()) if len(cells) == 1 else 1.0
    th = summarize(per_seed_regimes(rows), scale)
    th["runs"] = len(rows)
    write_json_atomic(root / "thresholds.json", th)
    if figures and rows:
        regime_diagram(rows, th, root / "regime_diagram.png")
        time_series_figure(root, rows, "r_i_m", 1e3, "r_i [mm]", root / "r_i_t.png")
        time_series_figure(root, rows, "A_i_m2", 1e4, "A_i [cm$^2$]", root / "A_i_t.png")
    return th


def regime_diagram(rows, th, path: Path) -> None:
    """Regime against overpressure, one marker per run (seeds side by side), the thresholds
    found with their spread, the experiment's P1, P2, P3 beside (paper III)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    seeds = sorted({int(r["seed"]) for r in rows})
    fig, ax = plt.subplots(figsize=(7, 3.8))
    for i, s in enumerate(seeds):
        pts = [(r["overpressure_pa"], r["regime"]) for r in rows if r["seed"] == s and r["regime"] is not None]
        if pts:
            x, y = zip(*pts)
            ax.plot([1e-3 * v for v in x], [v + 0.08 * (i - (len(seeds) - 1) / 2) for v in y], "o", ms=5,
                    label=f"seed {s}")
    scaled = th.get("experiment_scale", 1.0) != 1.0
    for name, e in th["thresholds"].items():
        p, dp = e["experiment_pa"], e["experiment_uncertainty_pa"]
        ax.axvline(1e-3 * p, color="0.4", ls="--", lw=1)
        if dp:
            ax.axvspan(1e-3 * (p - dp), 1e-3 * (p + dp), color="0.85", zorder=0)
        ax.text(1e-3 * p, 4.35, f"{name} exp." + (" (scaled)" if scaled else ""), ha="center", fontsize=8, color="0.3")
    for name, e in th["thresholds"].items():
        if e["mean_pa"] is not None:
            ax.axvline(1e-3 * e["mean_pa"], color="C3", lw=1.2)
            if e["max_pa"] > e["min_pa"]:
                ax.axvspan(1e-3 * e["min_pa"], 1e-3 * e["max_pa"], color="C3", alpha=0.15, zorder=0)
            ax.text(1e-3 * e["mean_pa"], 0.62, name, ha="center", fontsize=8, color="C3")
    ax.set_yticks([1, 2, 3, 4])
    ax.set_ylim(0.5, 4.6)
    ax.set_xlabel("injection overpressure [kPa]")
    ax.set_ylabel("regime")
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title("regimes (markers), thresholds found (red: spread over seeds), experiment (grey"
                 + (f" x {th['experiment_scale']:.3g}: same rim gradient)" if scaled else ")"), fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def time_series_figure(root: Path, rows, column: str, scale: float, label: str, path: Path) -> None:
    """``column`` against time for every run of the sweep on shared axes (paper Fig. 13, 17),
    coloured by overpressure, one line style per seed."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from coupling.io import read_timeseries
    done = [r for r in rows if r["status"] == "complete"]
    if not done:
        return
    ps = sorted({r["overpressure_pa"] for r in done})
    cmap = plt.get_cmap("viridis")
    styles = ["-", "--", ":", "-."]
    seeds = sorted({r["seed"] for r in done})
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for r in done:
        try:
            ts = read_timeseries(root / r["run"] / "timeseries.csv")
        except UserError:
            continue
        if column not in ts:
            continue
        c = cmap(ps.index(r["overpressure_pa"]) / max(1, len(ps) - 1))
        ax.plot(ts["t_s"], scale * ts[column], styles[seeds.index(r["seed"]) % 4], color=c, lw=1.2,
                label=f"{r['overpressure_pa']:g} Pa, seed {r['seed']}")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(label)
    if len(done) <= 16:
        ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
