"""The preparation driver: rain -> cut the crown -> shrink -> write (paper section IV.B).

Entry point for other stages: :func:`prepare_packing`. A packing folder holds

- ``packing.data``  LIGGGHTS data file (atom_style sphere, dimension 2, SI units, one atom type,
  ``id type diameter density x y z``, coordinates centred on the inlet, box
  [-(r_out + d_max), r_out + d_max]^2, z in [-gap/2, gap/2]; no velocities: grains at rest);
- ``packing.npz``   arrays ``x_m, y_m, r_m``; ``packing.csv`` the same as text;
- ``summary.json``  what the packing is (n_grains, packing_fraction_2d, ..., ``params_hash``);
- ``packing.png``   picture; ``pile_raw.npz`` the whole settled pile (pile frame), ``log.liggghts``.

The folder is written atomically: everything goes to a temporary sibling folder which is
renamed into place at the end, so a failed prepare leaves the previous state untouched.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from coupling.config import to_table
from coupling.errors import NumericalError, UserError
from coupling.prepare import kernels, output
from coupling.prepare.params import CellParams, GrainSizes, PackingParams, grain_sizes
from coupling.prepare.geometric import geometric_deposition
from coupling.prepare.rain import FILL_FRACTION_ESTIMATE, Pile, RainNumerics, rain, rain_numerics
from coupling.prepare.runner import script_path

#: Bump when the algorithm changes in a way that changes packings for the same parameters.
ALGORITHM_VERSION = 1

#: Lowest bulk 2D fraction each method has given (measured, docs/preparation.md): used to
#: refuse, before anything runs, a target the raw packing cannot reach.
RAW_FRACTION_FLOOR = {"rain": 0.84, "geometric": 0.80}

#: Largest number of grains a prepare accepts (memory and time guard).
MAX_GRAINS = 2_000_000

#: Gravity direction of the filling in the final (inlet-centred) frame.
FILLING_DIRECTION = "-y"


@dataclass(frozen=True, kw_only=True)
class PreparedPacking:
    """A packing folder, as returned by :func:`prepare_packing`.

    ``x_m, y_m, r_m``: grain centres [m] (inlet at the origin) and radii [m], arrays of n_grains.
    ``summary``: the content of summary.json. ``reused``: True if the folder was up to date.
    """

    folder: Path
    data_file: Path
    x_m: np.ndarray
    y_m: np.ndarray
    r_m: np.ndarray
    summary: dict[str, Any]
    reused: bool


def params_hash(cell: CellParams, packing: PackingParams) -> str:
    """Hash of everything that determines the packing: parameters, script text, algorithm."""
    script = script_path("prepare_rain.in").read_bytes()
    blob = json.dumps({"cell": to_table(cell), "packing": to_table(packing),
                       "algorithm": ALGORITHM_VERSION,
                       "script_sha256": hashlib.sha256(script).hexdigest()},
                      sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def expected_cut_fraction(cell: CellParams, packing: PackingParams) -> float:
    """A lower estimate of the 2D fraction left after the cut, known before anything runs.

    The bulk fraction (RAW_FRACTION_FLOOR) less the grains crossing the two circles: along a
    circle, the grains whose centre lies within one radius of it are removed, a band about
    d_mean/2 wide on average (paper IV.B, Fig. 7b).
    """
    sizes = grain_sizes(cell, packing)
    band = 0.5 * sizes.d_mean_m * 2.0 * math.pi * (cell.r_out_m + cell.r_in_m)
    return RAW_FRACTION_FLOOR[packing.method] * max(0.0, 1.0 - band / cell.annulus_area_m2)


def check_feasible(cell: CellParams, packing: PackingParams) -> None:
    """Refuse, before anything runs, parameters that cannot give a packing (one-line UserError)."""
    sizes = grain_sizes(cell, packing)
    if cell.r_out_m - cell.r_in_m < sizes.d_max_m:
        raise UserError(
            f"[cell] is too small for one grain: the annulus width r_out_m - r_in_m = "
            f"{cell.r_out_m - cell.r_in_m:.4g} m is below the largest grain diameter d_max = {sizes.d_max_m:.4g} m")
    num = rain_numerics(cell, packing, sizes)
    if num.n_grains > MAX_GRAINS:
        raise UserError(f"[packing] the pile would need {num.n_grains} grains (limit {MAX_GRAINS}); "
                        f"use larger grains (d_mean_m) or a smaller cell")
    if packing.shrink and packing.close_packed_deviation is None:
        reach = expected_cut_fraction(cell, packing)
        if packing.target_fraction_2d > reach:
            raise UserError(
                f"[packing] target_fraction_2d = {packing.target_fraction_2d} is above what the raw packing "
                f"reaches in this cell (about {reach:.3f} after the cut); the shrink can only lower it")


def deposit_geometric(cell: CellParams, packing: PackingParams, sizes: GrainSizes,
                      num: RainNumerics) -> Pile:
    """The paper's stacking rule (coupling.prepare.geometric) into the same box as the rain.

    Discs are drawn as for the rain (same seed, same flat distribution) and dropped until the
    pile covers the planned height everywhere.
    """
    rng = np.random.default_rng(packing.seed)
    # the geometric pile is looser (about 0.81) than the DEM one: draw enough discs
    n_max = int(math.ceil(num.n_grains * FILL_FRACTION_ESTIMATE / 0.75))
    d = kernels.draw_diameters(n_max, sizes.d_min_m, sizes.d_max_m, rng)
    t0 = time.perf_counter()
    x, y, n = geometric_deposition(d, num.width_m, rng, fill_height_m=num.fill_height_m)
    wall = time.perf_counter() - t0
    if n == n_max:
        raise NumericalError(f"the geometric pile used all {n_max} discs drawn without reaching "
                             f"{num.fill_height_m:.4g} m")
    return Pile(x_m=x, y_m=y, r_m=0.5 * d[:n], width_m=num.width_m, steps=0, ke_mean_j=0.0,
                wall_time_s=wall, numerics=num)


def _geometry_from_pile(cell: CellParams, x: np.ndarray, y: np.ndarray, r: np.ndarray):
    """Move the pile to the cell frame (centre of the bottom square) and cut the crown."""
    xc = x - cell.r_out_m
    yc = y - cell.r_out_m
    keep = kernels.annulus_mask(xc, yc, r, cell.r_in_m, cell.r_out_m)
    return xc[keep], yc[keep], r[keep]


def check_pile_covers_cell(cell: CellParams, width_m: float, x: np.ndarray, y: np.ndarray,
                           r: np.ndarray, d_max_m: float) -> float:
    """The settled pile must cover the square [0, 2 r_out]^2 with bulk packing, not surface.

    In columns of width 4 d_max, the highest grain top must be at least 2 d_max above the
    square. Returns the lowest column top [m].
    """
    ncol = max(1, int(width_m / (4.0 * d_max_m)))
    col = np.minimum((np.mod(x, width_m) / width_m * ncol).astype(int), ncol - 1)
    tops = np.full(ncol, -np.inf)
    np.maximum.at(tops, col, y + r)
    lowest = float(tops.min())
    if lowest < 2.0 * cell.r_out_m + 2.0 * d_max_m:
        raise NumericalError(
            f"the settled pile is too low: its surface reaches {lowest:.4g} m, the cell needs "
            f"{2.0 * cell.r_out_m + 2.0 * d_max_m:.4g} m (pile denser than the planned "
            f"{FILL_FRACTION_ESTIMATE}? raise top_margin_d)")
    return lowest


def _complete(folder: Path, want_hash: str) -> dict[str, Any] | None:
    summary = output.read_summary(folder)
    if summary is None or summary.get("params_hash") != want_hash:
        return None
    if not all((folder / f).is_file() for f in output.FILES):
        return None
    return summary


def _load(folder: Path, summary: dict[str, Any], reused: bool) -> PreparedPacking:
    with np.load(folder / output.NPZ_FILE) as z:
        x, y, r = z["x_m"], z["y_m"], z["r_m"]
    return PreparedPacking(folder=folder, data_file=folder / output.DATA_FILE, x_m=x, y_m=y, r_m=r,
                           summary=summary, reused=reused)


def find_prepared(cell: CellParams, packing: PackingParams, folder: str | Path) -> PreparedPacking | None:
    """The packing in ``folder`` if it is complete and was made for these parameters (same
    parameters' hash), else None; makes nothing (e.g. for ranks that cannot run the rain)."""
    folder = Path(folder)
    summary = _complete(folder, params_hash(cell, packing))
    return None if summary is None else _load(folder, summary, reused=True)


def load_prepared(folder: str | Path) -> PreparedPacking:
    """Open an existing packing folder (written by :func:`prepare_packing`) without checking
    its parameters; a missing or incomplete folder is a UserError."""
    folder = Path(folder)
    summary = output.read_summary(folder)
    missing = [f for f in output.FILES if not (folder / f).is_file()]
    if summary is None or missing:
        raise UserError(f"{folder} is not a complete packing folder (missing: "
                        f"{', '.join(missing) or output.SUMMARY_FILE}); run 'heleshaw prepare' first")
    return _load(folder, summary, reused=True)


def prepare_packing(cell: CellParams, packing: PackingParams, folder: str | Path, *,
                    nprocs: int = 1, engine: str = "auto", force: bool = False,
                    log=print) -> PreparedPacking:
    """Make (or reuse) the packing for these parameters in ``folder``.

    Parameters
    ----------
    cell, packing : the ``[cell]`` and ``[packing]`` tables of the case.
    folder : the packing folder (e.g. ``cases/<name>/packing``).
    nprocs : MPI ranks for the DEM rain (> 1 runs ``mpirun -np nprocs liggghts``).
    engine : ``"library"`` (in process, coupling.engine), ``"executable"`` (child process) or
        ``"auto"`` (library when serial, executable under mpirun when nprocs > 1).
    force : rebuild even if the folder holds a packing with the same parameters' hash.
    log : callable taking one string (progress messages); ``None`` for silence.

    Returns
    -------
    PreparedPacking; the run starts from its ``x_m, y_m, r_m`` (it writes a data file of its
    own); ``data_file`` (packing.data) is for LIGGGHTS scripts of one's own (``read_data``).
    """
    say = log or (lambda _msg: None)
    if not isinstance(nprocs, int) or nprocs < 1:
        raise UserError(f"nprocs must be a positive integer, got {nprocs!r}")
    if engine not in ("auto", "library", "executable"):
        raise UserError(f"engine must be auto, library or executable, got {engine!r}")
    if any(int(os.environ.get(v, "1") or 1) > 1 for v in ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE")):
        raise UserError("prepare runs LIGGGHTS itself: start it without mpirun and give the number "
                        "of ranks with --np N")
    if engine == "auto":
        engine = "library" if nprocs == 1 else "executable"
    if engine == "library" and nprocs > 1:
        raise UserError("engine 'library' is serial here; use engine 'executable' with nprocs > 1")
    check_feasible(cell, packing)
    folder = Path(folder)
    want = params_hash(cell, packing)
    if not force:
        found = find_prepared(cell, packing, folder)
        if found is not None:
            say(f"prepare: reusing {folder} (parameters' hash {want})")
            return found

    if folder.exists() and (not folder.is_dir() or
                            (any(folder.iterdir()) and not (folder / output.SUMMARY_FILE).is_file())):
        raise UserError(f"{folder} exists and is not a packing folder (no {output.SUMMARY_FILE}); "
                        f"refusing to replace it, choose another --out")
    sizes = grain_sizes(cell, packing)
    try:
        folder.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.tmp-", dir=folder.parent))
    except OSError as exc:
        raise UserError(f"cannot create the packing folder {folder}: {exc.strerror or exc}") from None
    # mkdtemp makes its folder private (0700) and the rename keeps that: give the packing
    # the mode of any folder the user makes, so that others (a cluster's group) can read it
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)
    try:
        t0 = time.perf_counter()
        work = tmp / "work"
        work.mkdir()
        num = rain_numerics(cell, packing, sizes)
        dem: dict[str, Any] | None = None
        if packing.method == "rain":
            say(f"prepare: raining {num.n_grains} grains (d {sizes.d_min_m:.3g}-{sizes.d_max_m:.3g} m) into a "
                f"{num.width_m:.3g} m wide periodic box, kn {num.kn_n_m:.4g} N/m, dt {num.dt_s:.3g} s, "
                f"{nprocs} rank(s), engine {engine}")
            pile = rain(cell, packing, sizes, work, nprocs=nprocs, engine=engine)
            num = pile.numerics
            say(f"prepare: pile at rest after {pile.steps} steps ({pile.steps * num.dt_s:.3g} s), "
                f"DEM wall time {pile.wall_time_s:.1f} s")
            dem = {
                "kn_n_m": num.kn_n_m,
                "gamman_per_s": num.gamman_per_s,
                "restitution_mean_pair": packing.restitution,
                "dt_s": num.dt_s,
                "fall_steps": num.min_steps,
                "steps": pile.steps,
                "physical_time_s": pile.steps * num.dt_s,
                "ke_mean_final_j": pile.ke_mean_j,
                "ke_mean_threshold_j": num.ke_mean_max_j,
                "settle_gamma_n_s_m": num.settle_gamma_n_s_m,
                "nprocs": nprocs,
                "engine": engine,
                "dem_wall_time_s": pile.wall_time_s,
            }
            shutil.move(str(work / "log.liggghts"), str(tmp / "log.liggghts"))
        else:
            say(f"prepare: dropping grains one by one (geometric rule, paper IV.B) into a "
                f"{num.width_m:.3g} m wide periodic box until the pile is {num.fill_height_m:.3g} m high")
            pile = deposit_geometric(cell, packing, sizes, num)
            say(f"prepare: {pile.x_m.size} grains stacked in {pile.wall_time_s:.1f} s")
        shutil.rmtree(work)
        lowest_top = check_pile_covers_cell(cell, pile.width_m, pile.x_m, pile.y_m, pile.r_m, sizes.d_max_m)

        # Settled pile: overlaps (the soft contacts) and the fraction profile versus height.
        ov, dsmall = kernels.overlaps(pile.x_m, pile.y_m, pile.r_m, period_x_m=pile.width_m)
        rel = ov / dsmall if ov.size else np.zeros(1)
        # contacts: pairs closer than touching + 1e-9 of the smaller diameter (the geometric
        # rule makes exact contacts, equal to rounding)
        n_contacts = kernels.overlaps(pile.x_m, pile.y_m, pile.r_m * (1.0 + 1e-9), period_x_m=pile.width_m)[0].size
        bin_h = 4.0 * sizes.d_max_m
        edges = np.arange(0.0, lowest_top + 1e-12, bin_h)
        profile = kernels.fraction_profile(pile.y_m, pile.r_m, pile.width_m, edges)
        in_square = (edges[1:] <= 2.0 * cell.r_out_m) & (edges[:-1] >= 2.0 * bin_h)
        bulk = float(profile[in_square].mean()) if in_square.any() else float("nan")

        # Cut the crown (paper IV.B, Fig. 7b) and shrink (eq. 7, Fig. 7c).
        x, y, r = _geometry_from_pile(cell, pile.x_m, pile.y_m, pile.r_m)
        if x.size == 0:
            raise NumericalError("no grain lies entirely inside the annulus")
        phi_cut = kernels.fraction_2d(r, cell.r_in_m, cell.r_out_m)
        s = 1.0
        if packing.shrink:
            target = packing.target_fraction_2d
            if packing.close_packed_deviation is not None:      # eq. 7 against the stacking's own
                target = (1.0 - packing.close_packed_deviation) * phi_cut
            elif target > phi_cut:
                raise UserError(
                    f"[packing] target_fraction_2d = {packing.target_fraction_2d} is above the fraction "
                    f"{phi_cut:.4f} the raw packing reached after the cut; lower it")
            s = kernels.shrink_factor(r, cell.r_in_m, cell.r_out_m, target)
            r = r * s
        phi = kernels.fraction_2d(r, cell.r_in_m, cell.r_out_m)

        half = cell.r_out_m + sizes.d_max_m
        output.write_packing_files(tmp, x, y, r, cell.density_2d, half, 0.5 * cell.gap_m)
        np.savez_compressed(tmp / output.RAW_PILE_FILE, x_m=pile.x_m, y_m=pile.y_m, r_m=pile.r_m,
                            width_m=pile.width_m)
        summary: dict[str, Any] = {
            "n_grains": int(x.size),
            "packing_fraction_2d": phi,
            "packing_fraction_2d_definition": "total disc area / annulus area pi (r_out^2 - r_in^2)",
            "packing_fraction_2d_before_shrink": phi_cut,
            "shrink_factor": s,
            "d_min_m": float(2 * r.min()),
            "d_max_m": float(2 * r.max()),
            "d_mean_m": float(2 * r.mean()),
            "d_min_drawn_m": sizes.d_min_m * s,
            "d_max_drawn_m": sizes.d_max_m * s,
            "d_distribution": "flat (uniform) on [d_min_drawn_m, d_max_drawn_m] before the cut",
            "r_in_m": cell.r_in_m,
            "r_out_m": cell.r_out_m,
            "gap_m": cell.gap_m,
            "seed": packing.seed,
            "method": packing.method,
            "filling_direction": FILLING_DIRECTION,
            "frame": ("origin = inlet = centre of the square [0, 2 r_out]^2 cut from the bottom of "
                      "the pile; gravity pointed along -y during the filling"),
            "data_file": output.DATA_FILE,
            "data_file_format": ("LIGGGHTS data, atom_style sphere, dimension 2, units si, 1 atom type; "
                                 "columns id type diameter density x y z"),
            "density_2d": cell.density_2d,
            "density_2d_definition": "(2/3) rho_glass gap: LIGGGHTS 2D mass = pi r^2 density",
            "params_hash": want,
            "params": {"cell": to_table(cell), "packing": to_table(packing)},
            "pile": {
                "n_grains": int(pile.x_m.size),
                "box_width_m": pile.width_m,
                "lateral_boundary": "periodic",
                "floor": "flat, frictionless, at y = 0 (the bottom edge of the square cut out)",
                "overlap_max_over_smaller_d": float(rel.max()),
                "overlap_mean_over_smaller_d": float(rel.mean()),
                "overlap_p999_over_smaller_d": float(np.quantile(rel, 0.999)),
                "contacts_per_grain": float(2.0 * n_contacts / pile.x_m.size),
                "bulk_fraction_2d": bulk,
                "profile_bin_m": bin_h,
                "profile_y_mid_m": list(map(float, 0.5 * (edges[1:] + edges[:-1]))),
                "profile_fraction_2d": list(map(float, profile)),
                "wall_time_s": pile.wall_time_s,
            },
        }
        if dem is not None:
            summary["dem"] = dem
        output.write_picture(tmp, x, y, r, cell.r_in_m, cell.r_out_m,
                             0.5 * (edges[1:] + edges[:-1]), profile,
                             f"{x.size} grains, 2D fraction {phi:.4f}, seed {packing.seed}, filled along -y")
        summary["wall_time_s"] = time.perf_counter() - t0
        output.write_summary(tmp, summary)
        _replace_folder(tmp, folder)
        (folder.parent / f"{folder.name}.failed.log").unlink(missing_ok=True)
    except NumericalError as exc:
        # keep the LIGGGHTS log of a failed rain beside the folder (it says why); no packing
        failed_log = folder.parent / f"{folder.name}.failed.log"
        log_file = tmp / "work" / "log.liggghts"
        if log_file.is_file():
            shutil.move(str(log_file), str(failed_log))
        shutil.rmtree(tmp, ignore_errors=True)
        raise NumericalError(str(exc).replace(str(log_file), str(failed_log))) from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    say(f"prepare: {summary['n_grains']} grains, 2D fraction {phi:.4f} (before shrink {phi_cut:.4f}), "
        f"written to {folder} in {summary['wall_time_s']:.1f} s")
    return _load(folder, summary, reused=False)


def _replace_folder(tmp: Path, folder: Path) -> None:
    """Put ``tmp`` in place of ``folder``: the old folder is renamed away first, then removed."""
    old = None
    if folder.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{folder.name}.old-", dir=folder.parent))
        os.rmdir(old)
        os.rename(folder, old)
    os.rename(tmp, folder)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
