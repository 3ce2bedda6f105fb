"""Where the package's data files are: the one module that knows.

The data files are the engines' input scripts (``liggghts_inputs/``, ``lammps_inputs/``),
the fix plugins (``fix_plate_friction/``: sources, doc page and the compiled
``build/libheleshaw_fixes.so`` for LIGGGHTS, ``build/libheleshaw_lammps_fixes.so`` for
LAMMPS) and the shipped cases (``cases/<name>/case.toml``). They are found in ``coupling/data/``,
laid out as the repository's top level, in every way the package is used:

- in a checkout (and so in an editable install, ``pip install -e .``),
  ``coupling/data/liggghts_inputs``, ``.../lammps_inputs``, ``.../fix_plate_friction`` and
  ``.../cases`` are
  symlinks to the top-level folders, the sources of truth;
- in an installed package (``pip install .``) they are copies, package data that the build
  (``setup.py``) put in the wheel after compiling the plugin with ``make``.

Nothing here runs ``make``: a plugin that is missing, or in a checkout older than its
sources, is a one-line error naming the command that builds it. ``HELESHAW_PLUGIN_LIBRARY``
overrides the plugin's path (used as given: no staleness check).
"""

from __future__ import annotations

import os
from pathlib import Path
from types import ModuleType

from coupling.errors import UserError

#: The folder holding liggghts_inputs/, fix_plate_friction/ and cases/ (symlinks in a checkout).
DATA = Path(__file__).resolve().parent / "data"

#: Environment variable with the full path of the heleshaw plugin library.
ENV_PLUGIN = "HELESHAW_PLUGIN_LIBRARY"

PLUGIN_LIBRARY = Path("build") / "libheleshaw_fixes.so"   # relative to the plugin folder
#: per engine: its plugin library (relative to the plugin folder), what that library is
#: built from (globs in the plugin folder: the prerequisites of its make rule, the shared
#: force law plate_friction_law.h among them), the variable that overrides its path, the
#: Debian package of its headers, its input-script folder and how messages name it
PLUGIN_LIBRARIES = {"liggghts": PLUGIN_LIBRARY, "lammps": Path("build") / "libheleshaw_lammps_fixes.so"}
PLUGIN_SOURCES = {"liggghts": ("*.cpp", "*.h"),
                  "lammps": ("lammps/*.cpp", "lammps/*.h", "lammps/compat/*/*.h", "plate_friction_law.h",
                             "screen_filter.h")}
PLUGIN_ENV = {"liggghts": ENV_PLUGIN, "lammps": "HELESHAW_LAMMPS_PLUGIN_LIBRARY"}
DEV_PACKAGES = {"liggghts": "libliggghts-dev", "lammps": "liblammps-dev"}
INPUT_FOLDERS = {"liggghts": "liggghts_inputs", "lammps": "lammps_inputs"}
ENGINE_LABELS = {"liggghts": "LIGGGHTS", "lammps": "LAMMPS"}


class ResourceMissing(UserError):
    """A data file of the package is not where it should be (or is out of date)."""


def in_checkout() -> bool:
    """True when the data are the checkout's top-level folders (coupling/data/* are symlinks)."""
    return (DATA / "fix_plate_friction").is_symlink()


def inputs_dir(engine: str = "liggghts") -> Path:
    """The folder of an engine's input scripts (LIGGGHTS by default)."""
    return (DATA / INPUT_FOLDERS[engine]).resolve()


def input_script(name: str, engine: str = "liggghts") -> Path:
    """The input script ``name`` (e.g. ``"hele_shaw_layer.in"``) of an engine."""
    p = inputs_dir(engine) / name
    if not p.is_file():
        raise ResourceMissing(f"{ENGINE_LABELS[engine]} input script not found: {p}")
    return p


def plugin_dir() -> Path:
    """The folder of the fix plugin: its Makefile, sources, doc/ and build/."""
    return (DATA / "fix_plate_friction").resolve()


def build_command() -> str:
    """The shell command that (re)builds the plugin where this package looks for it."""
    return f"make -C {plugin_dir()}"


def fix_doc() -> Path:
    """The doc page of ``fix plate_friction`` (LIGGGHTS's format)."""
    return plugin_dir() / "doc" / "fix_plate_friction.txt"


def _plugin_sources(folder: Path, engine: str = "liggghts") -> list[Path]:
    """What an engine's plugin is built from (the prerequisites of its make rule)."""
    files = [f for pattern in PLUGIN_SOURCES[engine] for f in folder.glob(pattern)]
    return [p for p in (*files, folder / "Makefile") if p.is_file()]


def plugin_library(engine: str = "liggghts") -> Path:
    """Path of an engine's plugin library to load.

    ``$HELESHAW_PLUGIN_LIBRARY`` (LIGGGHTS; ``$HELESHAW_LAMMPS_PLUGIN_LIBRARY`` for LAMMPS)
    if set (it must exist); else the package's own ``fix_plate_friction/build/
    libheleshaw_fixes.so`` (``libheleshaw_lammps_fixes.so``), which must exist and, in a
    checkout, be newer than its sources. ResourceMissing (one line, naming the build
    command) otherwise.
    """
    var = PLUGIN_ENV[engine]
    env = os.environ.get(var)
    if env:
        if not Path(env).is_file():
            raise ResourceMissing(f"{var}={env} does not exist: unset it, or build the plugin "
                                  f"with '{build_command()}' and point it there")
        return Path(env)
    path = plugin_dir() / PLUGIN_LIBRARIES[engine]
    if not path.is_file():
        raise ResourceMissing(f"fix plugin not found at {path}: build it with '{build_command()}' "
                              f"(needs g++, libopenmpi-dev, {DEV_PACKAGES[engine]}; ./install.sh does it all)")
    if in_checkout():
        # an installed copy is not checked: its files all carry the time they were unpacked
        mtime = path.stat().st_mtime
        newer = sorted(p.name for p in _plugin_sources(plugin_dir(), engine) if p.stat().st_mtime > mtime)
        if newer:
            raise ResourceMissing(f"fix plugin {path} is older than its sources ({', '.join(newer)}): "
                                  f"rebuild it with '{build_command()}'")
    return path


def require_extension(module: ModuleType | None, name: str, what: str) -> None:
    """ResourceMissing (one line, naming the command that builds it) when the C extension
    ``name`` (``module``, None when its import failed) is not built or, in a checkout, older
    than the C source beside it; ``what`` says what it is ("the disc/cell overlap kernel")."""
    build = "run 'pip install -e .' in the checkout (needs gcc and python3-dev)"
    if module is None:
        raise ResourceMissing(f"{what} {name} is not built: {build}")
    lib = Path(module.__file__ or "")
    src = lib.with_name(name.rpartition(".")[2] + ".c")
    # 2 s of slack: the build copies the library with its mtime cut to whole seconds
    if src.is_file() and lib.is_file() and src.stat().st_mtime > lib.stat().st_mtime + 2.0:
        raise ResourceMissing(f"{what} {lib.name} is older than {src.name}: {build}")


def cases_dir() -> Path:
    """The folder of the shipped cases."""
    return (DATA / "cases").resolve()


def shipped_cases() -> list[str]:
    """Names of the shipped cases (folders of cases/ with a case.toml)."""
    folder = cases_dir()
    if not folder.is_dir():
        return []
    return sorted(p.name for p in folder.iterdir() if (p / "case.toml").is_file())


def shipped_case(name: str) -> Path:
    """The case file ``cases/<name>/case.toml`` of the shipped case ``name``; ResourceMissing
    if there is none (a name with a path separator is no shipped case's name)."""
    file = cases_dir() / name / "case.toml"
    if not name or "/" in name or os.sep in name or name in (".", "..") or not file.is_file():
        known = ", ".join(shipped_cases()) or "none"
        raise ResourceMissing(f"no shipped case {name!r} (no {file}; shipped: {known})")
    return file
