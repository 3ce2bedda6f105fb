"""The ``engine`` parameter of the integration tests: each test that takes it runs on
LIGGGHTS and on LAMMPS, from one test body.

LIGGGHTS and LAMMPS export the same C++ symbols, so one process can load only one of them
(coupling/engine/base.claim_process). The test process loads LIGGGHTS; a test item with
``engine = "lammps"`` is run by a child pytest (the same node ID, with
``HELESHAW_TEST_CHILD_ENGINE=lammps``), whose outcome is the item's. In the child the item
runs as written.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ENGINES = ("liggghts", "lammps")
CHILD_ENV = "HELESHAW_TEST_CHILD_ENGINE"
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(params=ENGINES)
def engine(request) -> str:
    """The DEM engine of this test item ("liggghts" or "lammps")."""
    return request.param


def _item_engine(item) -> str | None:
    callspec = getattr(item, "callspec", None)
    return callspec.params.get("engine") if callspec is not None else None


def pytest_collection_modifyitems(config, items):
    # in a child: only the items of its engine (the node ID selects one; a class or module
    # node ID would select the other engine's items too)
    child = os.environ.get(CHILD_ENV)
    if child:
        keep = [it for it in items if _item_engine(it) in (None, child)]
        if len(keep) != len(items):
            config.hook.pytest_deselected(items=[it for it in items if it not in keep])
            items[:] = keep


@pytest.hookimpl(tryfirst=True)
def pytest_pyfunc_call(pyfuncitem):
    eng = _item_engine(pyfuncitem)
    if eng is None or eng == "liggghts" or os.environ.get(CHILD_ENV) == eng:
        return None                      # run here, as usual
    env = dict(os.environ, **{CHILD_ENV: eng})
    cmd = [sys.executable, "-m", "pytest", "-q", "-x", "--no-header", "-p", "no:cacheprovider",
           "-W", "ignore::pytest.PytestUnraisableExceptionWarning", pyfuncitem.nodeid]
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, errors="replace",
                          timeout=900)
    out = proc.stdout + proc.stderr
    if proc.returncode == 0 and " skipped" in out and " passed" not in out:
        pytest.skip(f"skipped in the {eng} child process: {out.strip().splitlines()[-1]}")
    if proc.returncode != 0 or " passed" not in out:
        pytest.fail(f"{eng} child process (exit {proc.returncode}):\n{out[-6000:]}", pytrace=False)
    return True
