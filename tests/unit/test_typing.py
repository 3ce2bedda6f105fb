"""The typed kernels (grid, geometry, pressure, exchange, measure) are clean under mypy.

Runs mypy in-process with the ``[tool.mypy]`` configuration of pyproject.toml, on the same
paths as the command given there. Skipped when mypy is not installed (it is in the ``test``
extra: ``pip install -e ".[test]"``). A few seconds with a cold cache.
"""

from __future__ import annotations

from pathlib import Path

import pytest

mypy_api = pytest.importorskip(
    "mypy.api", reason="mypy is not installed (it is in the test extra: pip install -e '.[test]')")

ROOT = Path(__file__).resolve().parents[2]
TYPED_PATHS = ("coupling/grid.py", "coupling/geometry.py", "coupling/pressure", "coupling/exchange.py",
               "coupling/measure")


def test_typed_kernels_pass_mypy(request: pytest.FixtureRequest, tmp_path: Path) -> None:
    # mypy's cache in pytest's (git-ignored) cache folder, so that reruns are fast and
    # nothing is written into the checkout.
    pytest_cache = getattr(request.config, "cache", None)      # None with -p no:cacheprovider
    cache = pytest_cache.mkdir("mypy") if pytest_cache is not None else tmp_path
    stdout, stderr, status = mypy_api.run(
        ["--config-file", str(ROOT / "pyproject.toml"), "--cache-dir", str(cache), "--no-error-summary",
         *(str(ROOT / p) for p in TYPED_PATHS)])
    assert status == 0, f"mypy found typing errors (exit status {status}):\n{stdout}{stderr}"
