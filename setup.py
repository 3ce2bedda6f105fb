"""The build steps pyproject.toml cannot declare: compiling the fix plugin, and the C extensions
coupling.pressure._gs (the pressure solver's Gauss-Seidel sweeps, coupling/pressure/_gs.c) and
coupling._overlaps (the disc/cell overlap areas, coupling/_overlaps.c).

The package data (pyproject.toml, ``[tool.setuptools.package-data]``) live in
``coupling/data/``: in a checkout its ``liggghts_inputs``, ``fix_plate_friction`` and
``cases`` are symlinks to the top-level folders, which setuptools follows when it copies
them into the wheel (see coupling/resources.py). Before build_py copies them it runs
``make`` on the plugin, so that the library it copies is there and current: ``pip install .``
installs a compiled plugin, and ``pip install -e .`` builds it in the checkout. At run time
nothing runs make.
"""

import subprocess
import sys
from pathlib import Path

from setuptools import Distribution, Extension, setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent
PLUGIN = HERE / "coupling" / "data" / "fix_plate_friction"
NEEDS = ("needs make, mpicxx and the LIGGGHTS and LAMMPS headers: "
         "apt-get install make g++ libopenmpi-dev libliggghts-dev liblammps-dev")


def build_plugin() -> None:
    """make -C coupling/data/fix_plate_friction (the top-level fix_plate_friction/ in a checkout)."""
    if not (PLUGIN / "Makefile").is_file():
        sys.exit(f"heleshaw: fix plugin sources not found in {PLUGIN}")
    try:
        proc = subprocess.run(["make", "-C", str(PLUGIN)], capture_output=True, text=True)
    except FileNotFoundError:
        sys.exit(f"heleshaw: building the fix plugin: no 'make' ({NEEDS})")
    print(proc.stdout, end="")
    if proc.returncode != 0:
        print(proc.stderr, end="", file=sys.stderr)
        last = (proc.stdout + proc.stderr).strip().splitlines()[-1:] or ["?"]
        sys.exit(f"heleshaw: building the fix plugin failed (make -C {PLUGIN}): {last[0]} -- {NEEDS}")


class BuildPyWithPlugin(build_py):
    def run(self):
        build_plugin()
        self.__dict__.pop("data_files", None)   # listed anew: now with the library
        super().run()


class PlatformDistribution(Distribution):
    """The wheel carries a compiled library: a platform wheel, not a pure one."""

    def has_ext_modules(self):
        return True


# -O2 without -ffast-math: the sweeps' rounding is IEEE's, the same on every machine
GS = Extension("coupling.pressure._gs", ["coupling/pressure/_gs.c"], extra_compile_args=["-O2", "-std=c99"])
# the overlaps' operations must be numpy's one by one: no fused multiply-adds
OVERLAPS = Extension("coupling._overlaps", ["coupling/_overlaps.c"],
                     extra_compile_args=["-O2", "-std=c99", "-ffp-contract=off"], libraries=["m"])

setup(cmdclass={"build_py": BuildPyWithPlugin}, distclass=PlatformDistribution, ext_modules=[GS, OVERLAPS])
