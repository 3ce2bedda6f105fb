"""coupling.resources: the one place that finds the package's data files, in a checkout
(coupling/data/* symlinks to the top-level folders) and in an installed package (copies);
a missing or stale plugin is a one-line error naming the make command, never a build."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from coupling import resources
from coupling.engine import EngineNotFound
from coupling.engine.liggghts import plugin_path

REPO = Path(__file__).resolve().parents[2]


def test_checkout_resolves_to_the_top_level_folders(monkeypatch):
    monkeypatch.delenv(resources.ENV_PLUGIN, raising=False)
    assert resources.in_checkout()
    assert resources.inputs_dir() == REPO / "liggghts_inputs"
    assert resources.input_script("hele_shaw_layer.in") == REPO / "liggghts_inputs" / "hele_shaw_layer.in"
    assert resources.plugin_dir() == REPO / "fix_plate_friction"
    assert resources.build_command() == f"make -C {REPO / 'fix_plate_friction'}"
    assert resources.fix_doc().is_file()
    assert resources.shipped_case("quickstart") == REPO / "cases" / "quickstart" / "case.toml"
    assert "quickstart" in resources.shipped_cases()


@pytest.mark.parametrize("name", ["no_such_case", "", "..", "quickstart/../quickstart", "/etc"])
def test_unknown_shipped_case(name):
    with pytest.raises(resources.ResourceMissing, match="no shipped case .*shipped: .*quickstart"):
        resources.shipped_case(name)


def test_missing_input_script():
    with pytest.raises(resources.ResourceMissing, match="LIGGGHTS input script not found: .*nope.in"):
        resources.input_script("nope.in")


def _plugin_tree(tmp_path: Path, checkout: bool) -> Path:
    """A data folder with a plugin: a symlink to a top-level folder (checkout) or a copy."""
    top = tmp_path / ("fix_plate_friction" if checkout else "data/fix_plate_friction")
    (top / "build").mkdir(parents=True)
    for name in ("Makefile", "fix_plate_friction.cpp", "fix_plate_friction.h"):
        (top / name).write_text("x")
    lib = top / "build" / "libheleshaw_fixes.so"
    lib.write_text("lib")
    old = time.time() - 100
    for p in top.rglob("*"):
        os.utime(p, (old, old))
    os.utime(lib, (old + 10, old + 10))      # built after its sources
    data = tmp_path / "data"
    data.mkdir(exist_ok=True)
    if checkout:
        (data / "fix_plate_friction").symlink_to("../fix_plate_friction")
    return data


@pytest.mark.parametrize("checkout", [True, False])
def test_current_plugin_is_found(tmp_path, monkeypatch, checkout):
    monkeypatch.delenv(resources.ENV_PLUGIN, raising=False)
    monkeypatch.setattr(resources, "DATA", _plugin_tree(tmp_path, checkout))
    assert resources.in_checkout() is checkout
    want = (tmp_path / ("" if checkout else "data") / "fix_plate_friction" / "build" / "libheleshaw_fixes.so")
    assert resources.plugin_library() == want.resolve()


def test_stale_plugin_in_a_checkout_names_the_command(tmp_path, monkeypatch):
    monkeypatch.delenv(resources.ENV_PLUGIN, raising=False)
    monkeypatch.setattr(resources, "DATA", _plugin_tree(tmp_path, checkout=True))
    (tmp_path / "fix_plate_friction" / "fix_plate_friction.cpp").write_text("edited")
    with pytest.raises(EngineNotFound) as err:          # what the binding raises
        plugin_path()
    msg = str(err.value)
    assert "\n" not in msg and "older than its sources (fix_plate_friction.cpp)" in msg
    assert f"'make -C {(tmp_path / 'fix_plate_friction').resolve()}'" in msg


def test_installed_copy_is_not_checked_for_staleness(tmp_path, monkeypatch):
    """pip gives every unpacked file the time it was written: no order to trust there."""
    monkeypatch.delenv(resources.ENV_PLUGIN, raising=False)
    data = _plugin_tree(tmp_path, checkout=False)
    monkeypatch.setattr(resources, "DATA", data)
    (data / "fix_plate_friction" / "fix_plate_friction.cpp").write_text("unpacked later")
    assert resources.plugin_library().is_file()


@pytest.mark.parametrize("checkout", [True, False])
def test_missing_plugin_names_the_command(tmp_path, monkeypatch, checkout):
    monkeypatch.delenv(resources.ENV_PLUGIN, raising=False)
    data = _plugin_tree(tmp_path, checkout)
    (data / "fix_plate_friction" / "build" / "libheleshaw_fixes.so").unlink()
    monkeypatch.setattr(resources, "DATA", data)
    with pytest.raises(resources.ResourceMissing, match=r"fix plugin not found at .*: build it with 'make -C "):
        resources.plugin_library()


def test_environment_override(tmp_path, monkeypatch):
    lib = tmp_path / "other.so"
    monkeypatch.setenv(resources.ENV_PLUGIN, str(lib))
    with pytest.raises(resources.ResourceMissing, match=f"{resources.ENV_PLUGIN}=.*other.so does not exist"):
        resources.plugin_library()
    lib.write_text("lib")
    assert resources.plugin_library() == lib


def test_nothing_runs_make_at_run_time():
    """The binding and the resources only look for the plugin; building is install's job."""
    for mod in ("coupling/engine/liggghts.py", "coupling/resources.py"):
        text = (REPO / mod).read_text()
        assert "subprocess" not in text, mod


def test_one_place_computes_where_the_data_are():
    hits = [str(p.relative_to(REPO)) for p in (REPO / "coupling").rglob("*.py")
            if "parents[" in p.read_text()]
    assert hits == []
