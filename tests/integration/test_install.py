"""A plain (non-editable) install works on its own: ``pip install --target`` of a copy of
the checkout, then, from a folder outside it, the resources resolve inside the installed
package and ``heleshaw run`` of the tiny case (a DEM rain, then the coupled run) works with
the installed scripts and the plugin compiled at install. About 10 s (make included).

The copy holds what a fresh clone holds (git's tracked and untracked-not-ignored files), so
the build's ``make`` never touches the checkout's own plugin.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
TINY = REPO / "tests" / "integration" / "cases" / "tiny" / "case.toml"
#: what the build reads (pyproject.toml names README.md)
PACKAGE_PATHS = ("pyproject.toml", "setup.py", "MANIFEST.in", "README.md",
                 "coupling/", "liggghts_inputs/", "fix_plate_friction/", "cases/")


def _copy_source_tree(dest: Path) -> None:
    """The package's files as a fresh clone has them (symlinks kept as symlinks)."""
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("needs the git checkout to list its files")
    out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                         cwd=REPO, capture_output=True, check=True).stdout
    for rel in sorted(set(out.decode().split("\0")) - {""}):
        if not rel.startswith(PACKAGE_PATHS):
            continue
        src, dst = REPO / rel, dest / rel
        if not (src.exists() or src.is_symlink()):
            continue                              # deleted in the work tree
        dst.parent.mkdir(parents=True, exist_ok=True)
        if src.is_symlink():
            os.symlink(os.readlink(src), dst)
        else:
            shutil.copy2(src, dst)


def _offline_build_possible() -> bool:
    """setuptools can make a wheel without downloading anything (wheel, or setuptools >= 70.1)."""
    code = ("import importlib.util, setuptools\n"
            "v = tuple(int(x) for x in setuptools.__version__.split('.')[:2])\n"
            "print(importlib.util.find_spec('wheel') is not None or v >= (70, 1))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    return proc.stdout.strip() == "True"


CHECK = r"""
import json, os, sys
from coupling import resources
from coupling.cli import main
rc = main(sys.argv[2:])
own = os.path.join(sys.argv[1], "coupling")      # the checkout's package (the venv may be in it)
mods = [m.__file__ for m in list(sys.modules.values()) if getattr(m, "__file__", None)]
print(json.dumps({
    "rc": rc,
    "coupling": __import__("coupling").__file__,
    "in_checkout": resources.in_checkout(),
    "paths": [str(p) for p in (resources.input_script("hele_shaw_layer.in"),
                                resources.input_script("prepare_rain.in"),
                                resources.plugin_library(), resources.fix_doc(),
                                resources.shipped_case("quickstart"))],
    "from_checkout": [m for m in mods if m.startswith(own)],
}))
"""


def test_plain_install_runs_outside_the_checkout(tmp_path):
    src, target, work = tmp_path / "src", tmp_path / "site", tmp_path / "work"
    _copy_source_tree(src)
    assert (src / "coupling" / "data" / "liggghts_inputs").is_symlink()
    cmd = [sys.executable, "-m", "pip", "install", "--no-deps", "--no-cache-dir", "--quiet",
           "--disable-pip-version-check", "--target", str(target), str(src)]
    if _offline_build_possible():
        cmd.insert(4, "--no-build-isolation")
    env = {k: v for k, v in os.environ.items() if k != "HELESHAW_PLUGIN_LIBRARY"}
    proc = subprocess.run(cmd, capture_output=True, text=True, errors="replace", cwd=tmp_path,
                          env=env, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]

    pkg = target / "coupling"
    data = pkg / "data"
    for rel in ("liggghts_inputs/hele_shaw_layer.in", "liggghts_inputs/prepare_rain.in",
                "fix_plate_friction/build/libheleshaw_fixes.so", "fix_plate_friction/doc/fix_plate_friction.txt",
                "cases/quickstart/case.toml"):
        assert (data / rel).is_file() and not (data / rel).is_symlink(), rel
    assert not any(p.is_symlink() for p in data.rglob("*"))
    assert not list(data.glob("cases/*/packing")) and not list(data.glob("cases/*/runs"))

    work.mkdir()
    (work / "tiny").mkdir()
    shutil.copy(TINY, work / "tiny" / "case.toml")
    env["PYTHONPATH"] = str(target)              # before the editable checkout of this venv
    proc = subprocess.run([sys.executable, "-c", CHECK, str(REPO), "run", "tiny", "--out", "run1"],
                          capture_output=True, text=True, errors="replace", cwd=work, env=env, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got["rc"] == 0, proc.stderr[-3000:]
    assert Path(got["coupling"]).resolve() == (pkg / "__init__.py").resolve()
    assert got["in_checkout"] is False
    for p in got["paths"]:
        assert Path(p).resolve().is_relative_to(pkg.resolve()), p
    assert got["from_checkout"] == []
    summary = json.loads((work / "run1" / "summary.json").read_text())
    assert summary["regime"] in (1, 2, 3)
