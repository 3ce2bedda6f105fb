"""``heleshaw analyze RUN_DIR`` and ``heleshaw plot RUN_DIR``: the measures and figures of a
run folder. ``analyze`` recomputes the measures from its saved snapshots, with other thresholds
if asked; ``plot`` draws from the measures the run recorded (timeseries.csv) and the snapshots
the maps show, and measures every snapshot again only with thresholds other than the run's.

Thresholds come, in increasing priority, from the defaults of MeasureParams, the run's
``config.toml`` table ``[measure]`` (if any), ``--params FILE.toml`` (a ``[measure]`` table
or top-level keys), and ``--set NAME=VALUE`` options.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import fields
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover  (Python 3.10, declared in pyproject.toml)
    import tomli as tomllib

from coupling.errors import UserError
from coupling.io.folders import check_creatable
from coupling.measure import MeasureParams


def _read_toml(path: Path) -> dict:
    """A TOML file as a dict; malformed, not UTF-8 (a binary file) or unreadable: one UserError."""
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{path}: not valid TOML ({exc})") from None
    except UnicodeDecodeError as exc:
        raise UserError(f"{path}: not valid TOML (not UTF-8 text: byte 0x{exc.object[exc.start]:02x} "
                        f"at offset {exc.start})") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read: {exc.strerror or exc}") from None


def resolve_params(run_dir: Path, params_file: str | None, sets: list[str]) -> MeasureParams:
    values: dict = {}
    cfg = run_dir / "config.toml"
    if cfg.is_file():
        measure = _read_toml(cfg).get("measure", {}) or {}
        if not isinstance(measure, dict):
            raise UserError(f"{cfg}: 'measure' must be a table [measure]")
        values |= measure
    if params_file:
        p = Path(params_file)
        if not p.is_file():
            raise UserError(f"--params: no such file {p}")
        d = _read_toml(p)
        measure = d.get("measure", d)
        if not isinstance(measure, dict):
            raise UserError(f"--params {p}: 'measure' must be a table [measure]")
        values |= measure
    known = {f.name for f in fields(MeasureParams)}
    for s in sets:
        name, sep, val = s.partition("=")
        name = name.strip()
        if not sep or name not in known:
            raise UserError(f"--set {s!r}: expected NAME=VALUE with NAME one of {', '.join(sorted(known))}")
        try:
            values[name] = float(val)
        except ValueError:
            raise UserError(f"--set {s!r}: {val!r} is not a number") from None
    return MeasureParams.from_mapping(values)


def _run_dir(arg: str) -> Path:
    d = Path(arg)
    if not d.is_dir():
        raise UserError(f"{d}: no such run folder")
    return d


def _note_if_incomplete(run_dir: Path, command: str) -> None:
    """After the work: if the run's status.json does not say ``complete``, one line on stderr
    says so (the measures cover the snapshots written so far, not a whole run). Said at the
    end, so that an error stays the only line of a command that fails."""
    status_file = run_dir / "status.json"
    if not status_file.is_file():
        return                                # not written by heleshaw run (e.g. a demo folder)
    try:
        status = json.loads(status_file.read_text())
    except (OSError, ValueError):
        status = None
    state = status.get("status") if isinstance(status, dict) else "unreadable"
    if state != "complete":
        why = status.get("reason") if isinstance(status, dict) else None
        print(f"heleshaw {command}: note: {run_dir} is not a complete run (status {state!r}"
              f"{': ' + str(why) if why else ''}); the snapshots written so far were used", file=sys.stderr)


def _fmt(v) -> str:
    if isinstance(v, float):
        return "nan" if not math.isfinite(v) else f"{v:.6g}"
    return str(v)


def cmd_analyze(args: argparse.Namespace) -> int:
    from coupling.io.run import analyze_run
    run_dir = _run_dir(args.run_dir)
    params = resolve_params(run_dir, args.params, args.set or [])
    out = Path(args.out) if args.out else run_dir / "analysis"
    check_creatable(out, "--out")              # before the snapshots are read
    rows, summary, _ = analyze_run(run_dir, params, out_dir=out)
    if args.json:
        print(json.dumps({k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                          for k, v in summary.items() if k != "params"}, indent=2))
    else:
        for k, v in summary.items():
            if k != "params":
                print(f"{k:18s} {_fmt(v)}")
        print(f"wrote {out / 'measures.csv'} and {out / 'measures.json'}")
    _note_if_incomplete(run_dir, "analyze")
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from coupling.io.run import plot_run
    view = args.view_radius_m
    if view is not None and not (math.isfinite(view) and view > 0):
        # checked before anything is read or drawn: a bad radius used to overwrite the run's
        # figures with empty panels
        raise UserError(f"--view-radius-m must be a positive number of metres, got {view!r}")
    run_dir = _run_dir(args.run_dir)
    params = resolve_params(run_dir, args.params, args.set or [])
    check_creatable(run_dir / "figures", "figures folder")
    for p in plot_run(run_dir, params, view_radius_m=view):
        print(p)
    _note_if_incomplete(run_dir, "plot")
    return 0


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("run_dir", metavar="RUN_DIR", help="run folder with snapshots/snap_NNNNNN.npz")
    p.add_argument("--params", metavar="FILE", help="TOML file with measure thresholds ([measure] table)")
    p.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="override one threshold, e.g. --set compaction_rel=0.03 (repeatable; "
                        "names and units: see docs/measures.md)")


def add_parser(subparsers) -> None:
    a = subparsers.add_parser("analyze", help="recompute the measures (r_i, r_c, r_d, A_i, A_c, k, regime) "
                                              "from a run folder's snapshots",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    _common(a)
    a.add_argument("--out", metavar="DIR", help="output folder (default RUN_DIR/analysis)")
    a.add_argument("--json", action="store_true", help="print the summary as JSON")
    a.set_defaults(func=cmd_analyze)
    p = subparsers.add_parser("plot", help="redraw the figures (paper Fig. 8-17 style) of a run folder",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    _common(p)
    p.add_argument("--view-radius-m", type=float, default=None, help="half width of the map panels [m]")
    p.set_defaults(func=cmd_plot)
