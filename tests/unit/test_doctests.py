"""The examples in the package's docstrings run as they are written (doctest)."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import coupling


def _modules_with_examples():
    names = []
    for info in pkgutil.walk_packages(coupling.__path__, "coupling."):
        try:
            mod = importlib.import_module(info.name)
        except Exception:          # modules needing the engine at import are not doc-tested
            continue
        finder = doctest.DocTestFinder()
        if any(t.examples for t in finder.find(mod)):
            names.append(info.name)
    return names


MODULES = _modules_with_examples()


def test_some_docstrings_have_examples():
    assert MODULES, "no doctest found: the collection is broken"


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed in {name}"
