"""Issue 12, items 2-8: every bad input of the hostile campaign gets one clear line.

Each case runs the real command line (``python -m coupling.cli ...``) and must end with exit
code 2 (bad input) or 3 (numerical failure), exactly one line ``heleshaw <cmd>: error: ...``
on stderr naming what is wrong (besides the ``[prepare]`` progress lines of a run that
prepares its packing), no traceback, nothing half-written and nothing already written lost.
Every case takes a few seconds at most: the packing is the tiny case's (~660 grains),
prepared once, and the run folders are a synthetic one (coupling.io.demo).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
TINY = HERE / "cases" / "tiny"
ROOT = os.geteuid() == 0
#: a time step between what the case check allows (drawn diameters) and what the tiny
#: packing's smallest, shrunk grain needs: passes load_case, fails the per-packing check
DT_FAILS_ON_THE_PACKING_S = 5.43e-6


def cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "coupling.cli", *map(str, args)], capture_output=True,
                          text=True, errors="replace", cwd=cwd, timeout=300)


def assert_one_line(proc, command: str, code: int, message: str) -> None:
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip() and not ln.startswith("[prepare]")]
    assert proc.returncode == code, (proc.returncode, proc.stderr)
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"heleshaw {command}: error: "), lines[0]
    assert message in lines[0], (message, lines[0])


def tree_digest(folder: Path) -> dict[str, str]:
    """Every file under folder with the hash of its bytes (to tell that nothing changed)."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def tiny_packing(tmp_path_factory) -> Path:
    """A prepared tiny packing folder (rain, cut, shrink), made once for the module."""
    folder = tmp_path_factory.mktemp("tiny_packing")
    shutil.copy(TINY / "case.toml", folder / "case.toml")
    proc = cli("prepare", folder)
    assert proc.returncode == 0, proc.stderr
    return folder / "packing"


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory) -> Path:
    from coupling.io.demo import write_demo_run
    run = write_demo_run(tmp_path_factory.mktemp("demo") / "run")
    (run / "figures").mkdir()
    (run / "figures" / "fig08_pressure.png").write_bytes(b"a figure already drawn")
    return run


def _case(tmp_path: Path, text: str | bytes | None = None, packing_dir: Path | None = None,
          edit: tuple[str, str] | None = None) -> Path:
    folder = tmp_path / "case"
    folder.mkdir()
    if text is None:
        text = (TINY / "case.toml").read_text()
        if edit:
            assert edit[0] in text
            text = text.replace(edit[0], edit[1], 1)
        if packing_dir is not None:
            text = text.replace("[injection]", f"[injection]\npacking_dir = \"{packing_dir}\"", 1)
    (folder / "case.toml").write_bytes(text.encode() if isinstance(text, str) else text)
    return folder


PNG = b"\x89PNG\r\n\x1a\n" + bytes(range(256))


def _file(path: Path, data: bytes = b"x") -> Path:
    path.write_bytes(data)
    return path


# name: (command, exit code, message, how to set it up) -- the set-up gets (tmp_path, packing
# folder) and returns the arguments after the command
RUN_CASES = {
    "grid too fine for the memory": (2, "makes a pressure grid of", lambda t, pk: [
        _case(t), "--set", "numerics.cell_size_m=2e-6"]),
    "damping too strong for the time step": (2, "too strong a damping", lambda t, pk: [
        _case(t), "--set", "numerics.gamman_per_s=1e6"]),
    "failed rain": (3, "numerical failure: the pile did not come to rest", lambda t, pk: [
        _case(t), "--set", "packing.max_settle_time_s=0.01"]),
    "packing_dir with another [packing]": (2, "target_fraction_2d = 0.95 (the packing's: 0.75)", lambda t, pk: [
        _case(t, packing_dir=pk, edit=("target_fraction_2d = 0.75", "target_fraction_2d = 0.95"))]),
    "packing_dir with another gap": (2, "was made for [cell] gap_m = 0.001", lambda t, pk: [
        _case(t, packing_dir=pk, edit=("gap_m = 0.001", "gap_m = 0.0012"))]),
    "time step too long for the packing's grains": (2, "smallest grains of this packing", lambda t, pk: [
        _case(t, packing_dir=pk), "--set", f"numerics.dt_s={DT_FAILS_ON_THE_PACKING_S}"]),
    "binary case file": (2, "not valid TOML: not UTF-8", lambda t, pk: [
        _case(t, text=bytes(range(256)) * 4)]),
    "Latin-1 comment": (2, "not valid TOML: not UTF-8", lambda t, pk: [
        _case(t, text=(TINY / "case.toml").read_bytes() + "# café\n".encode("latin-1"))]),
    "a picture as the case": (2, "not valid TOML: not UTF-8", lambda t, pk: [
        _file(t / "picture.png", PNG)]),
    "packing_dir = 5": (2, "key 'packing_dir' must be str or absent, got 5", lambda t, pk: [
        _case(t, edit=("[injection]", "[injection]\npacking_dir = 5"))]),
    "--out in /proc": (2, "--out /proc/heleshaw-run: cannot create this folder", lambda t, pk: [
        _case(t), "--out", "/proc/heleshaw-run"]),
    "--out under a file": (2, "is a file, not a folder", lambda t, pk: [
        _case(t), "--out", _file(t / "a_file") / "sub"]),
    "--out is a file": (2, "exists and is not a folder", lambda t, pk: [
        _case(t), "--out", _file(t / "a_file")]),
}
PREPARE_CASES = {
    "unknown table": (2, "unknown table [pakcing]", lambda t, pk: [
        _case(t, edit=("[packing]", "[pakcing]\nseed = 4\n\n[packing]"))]),
    "failed rain": (3, "numerical failure: the pile did not come to rest", lambda t, pk: [
        _case(t, edit=("[packing]", "[packing]\nmax_settle_time_s = 0.01"))]),
    "--out in /proc": (2, "--out /proc/heleshaw-packing: cannot create", lambda t, pk: [
        _case(t), "--out", "/proc/heleshaw-packing"]),
    "a picture as the case": (2, "picture.png: not valid TOML: not UTF-8", lambda t, pk: [
        _case(t) and _file(t / "case" / "picture.png", PNG)]),
}


@pytest.mark.parametrize("name", list(RUN_CASES))
def test_run_refuses_with_one_line_and_writes_nothing(tmp_path, tiny_packing, name):
    code, message, setup = RUN_CASES[name]
    before = tree_digest(tiny_packing)
    args = setup(tmp_path, tiny_packing)
    out = tmp_path / "out"
    if "--out" not in map(str, args):
        args += ["--out", out]
    proc = cli("run", *args)
    assert_one_line(proc, "run", code, message)
    assert not out.exists()
    assert not (tmp_path / "case" / "runs").exists()
    assert not (tmp_path / "case" / "packing").exists()
    assert tree_digest(tiny_packing) == before                 # the given packing untouched


@pytest.mark.parametrize("name", list(PREPARE_CASES))
def test_prepare_refuses_with_one_line_and_writes_nothing(tmp_path, name):
    code, message, setup = PREPARE_CASES[name]
    proc = cli("prepare", *setup(tmp_path, None))
    assert_one_line(proc, "prepare", code, message)
    assert not (tmp_path / "case" / "packing").exists()
    assert not [p for p in (tmp_path / "case").iterdir() if p.name.startswith(".packing")]


def _snapshot(run: Path, index: int) -> Path:
    return run / "snapshots" / f"snap_{index:06d}.npz"


def _rewrite(path: Path, **changes) -> None:
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays.update(changes)
    with open(path, "wb") as f:
        np.savez_compressed(f, **arrays)


def _nan_position(run):
    p = _snapshot(run, 2)
    with np.load(p) as z:
        x = z["x_m"].copy()
    x[5] = np.nan
    _rewrite(p, x_m=x)


def _wrong_pressure_shape(run):
    p = _snapshot(run, 3)
    with np.load(p) as z:
        pressure = z["pressure_pa"][:-1, :]
    _rewrite(p, pressure_pa=pressure)


def _truncate(run):
    p = _snapshot(run, 4)
    data = p.read_bytes()
    p.write_bytes(data[:len(data) // 2])


def _corrupt(run):
    p = _snapshot(run, 4)
    data = bytearray(p.read_bytes())
    mid = len(data) // 2
    data[mid:mid + 200] = bytes(200)
    p.write_bytes(bytes(data))


# name: (command, extra arguments, what breaks the run folder (or None), message)
RUN_DIR_CASES = {
    "plot --view-radius-m -1": ("plot", ["--view-radius-m", "-1"], None, "--view-radius-m must be a positive"),
    "plot --view-radius-m nan": ("plot", ["--view-radius-m", "nan"], None, "--view-radius-m must be a positive"),
    "pressure of the wrong shape": ("analyze", [], _wrong_pressure_shape, "pressure_pa has shape (81, 82)"),
    "pressure of the wrong shape (plot)": ("plot", [], _wrong_pressure_shape, "pressure_pa has shape (81, 82)"),
    "truncated snapshot": ("analyze", [], _truncate, "snap_000004.npz: unreadable snapshot"),
    "empty snapshot": ("analyze", [], lambda r: _snapshot(r, 1).write_bytes(b""),
                       "snap_000001.npz: unreadable snapshot (empty file)"),
    "corrupt snapshot": ("analyze", [], _corrupt, "snap_000004.npz: unreadable snapshot"),
    "snapshot that is not an archive": ("analyze", [], lambda r: _snapshot(r, 1).write_text("x,y\n1,2\n"),
                                        "not an .npz archive"),
    "NaN positions": ("analyze", [], _nan_position, "x_m has 1 non-finite value(s)"),
    "binary config.toml": ("analyze", [], lambda r: (r / "config.toml").write_bytes(bytes(range(256))),
                           "config.toml: not valid TOML (not UTF-8"),
    "binary --params": ("analyze", ["--params", "{run}/../params.toml"],
                        lambda r: (r.parent / "params.toml").write_bytes(PNG), "params.toml: not valid TOML (not UTF-8"),
    "analyze --out in /proc": ("analyze", ["--out", "/proc/heleshaw-analysis"], None,
                               "--out /proc/heleshaw-analysis: cannot create"),
}


@pytest.mark.parametrize("name", list(RUN_DIR_CASES))
def test_analyze_and_plot_refuse_with_one_line_and_keep_what_is_there(tmp_path, demo_run, name):
    command, extra, breaks, message = RUN_DIR_CASES[name]
    run = tmp_path / "run"
    shutil.copytree(demo_run, run)
    if breaks is not None:
        breaks(run)
    before = tree_digest(run)
    proc = cli(command, run, *[a.format(run=run) for a in extra])
    assert_one_line(proc, command, 2, message)
    assert tree_digest(run) == before                           # figures and all kept
    assert not (run / "analysis").exists()


def test_analyze_says_when_a_run_is_incomplete(tmp_path, demo_run):
    run = tmp_path / "run"
    shutil.copytree(demo_run, run)
    (run / "status.json").write_text(json.dumps({"status": "incomplete", "reason": "running, or killed"}))
    proc = cli("analyze", run)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        f"heleshaw analyze: note: {run} is not a complete run (status 'incomplete': running, or killed); "
        f"the snapshots written so far were used"]


@pytest.mark.skipif(ROOT, reason="file permissions do not bind root")
def test_unreadable_case_and_unwritable_out_for_a_user(tmp_path):
    case = _case(tmp_path)
    (case / "case.toml").chmod(0)
    assert_one_line(cli("run", case, "--out", tmp_path / "out"), "run", 2, "cannot read")
    (case / "case.toml").chmod(0o644)
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    assert_one_line(cli("run", case, "--out", locked / "out"), "run", 2, "cannot create this folder")
    assert_one_line(cli("run", case, "--out", locked), "run", 2, "cannot write in this folder")


def test_a_given_packing_is_recorded_as_it_was_made(tmp_path, tiny_packing):
    """With packing_dir and no [packing] table the defaults (seed 1, ...) are not what was
    used: config.toml records the packing's own table (seed 3); status.json names the
    process and the host; the packing folder is readable by others (not mkdtemp's 0700)."""
    text = (TINY / "case.toml").read_text()
    head, rest = text.split("[packing]", 1)
    text = head + rest.split("\n\n", 1)[1]          # drop the whole [packing] table
    case = _case(tmp_path, text=text.replace("[injection]", f"[injection]\npacking_dir = \"{tiny_packing}\"", 1))
    out = tmp_path / "out"
    proc = cli("run", case, "--out", out, "--set", "injection.duration_s=0.002",
               "--set", "output.snapshot_every_s=0.001", "--set", "numerics.relax_s=0.0")
    assert proc.returncode == 0, proc.stderr
    assert "collision" not in proc.stderr.lower()
    import tomllib
    recorded = tomllib.loads((out / "config.toml").read_text())["packing"]
    made = json.loads((tiny_packing / "summary.json").read_text())["params"]["packing"]
    assert recorded == made and recorded["seed"] == 3
    status = json.loads((out / "status.json").read_text())
    assert status["status"] == "complete" and status["pid"] > 0 and status["host"]
    assert tiny_packing.stat().st_mode & 0o055 == 0o055 & ~_umask()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_two_runs_started_in_the_same_second_get_two_folders(tmp_path):
    from coupling.run.cli import claim_run_dir
    base = tmp_path / "runs" / "20260101-120000"
    a = claim_run_dir(base, numbered=True)
    b = claim_run_dir(base, numbered=True)
    assert a == base and b == base.with_name(base.name + "-2")
    for d in (a, b):
        assert json.loads((d / "status.json").read_text())["status"] == "incomplete"
    from coupling.errors import UserError
    out = tmp_path / "out"
    claim_run_dir(out, numbered=False)
    with pytest.raises(UserError, match="taken by another run"):
        claim_run_dir(out, numbered=False)


def test_second_engine_instance_registers_the_granular_styles_without_collisions(tmp_path):
    """Issue 12, item 8: LIGGGHTS fills its process-wide granular style tables in the
    constructor of every instance; the second instance of a process (a prepare then a run,
    the filling then the injection) printed ~240 'Style collision detected' warnings. Three
    instances in one process now print none, and each still finds the granular pair style."""
    code = textwrap.dedent("""
        from coupling.engine import Liggghts
        for k in range(3):
            with Liggghts(screen=False) as lmp:
                lmp.commands('''units si
        atom_style sphere
        dimension 2
        boundary f f p
        region b block 0 1 0 1 -0.5 0.5
        create_box 1 b
        pair_style gran model hooke
        pair_coeff * *
        ''')
            print("instance", k, flush=True)
        """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, errors="replace",
                          cwd=tmp_path, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["instance", "0", "instance", "1", "instance", "2"]
    assert "collision" not in proc.stderr.lower(), proc.stderr[:2000]
