#!/usr/bin/env bash
# Installs everything heleshaw needs, idempotently:
#   1. system packages (Debian/Ubuntu): LIGGGHTS-PUBLIC 3.8 library + headers, LAMMPS
#      (7 Jan 2022, the second engine) library + headers, Open MPI, a C++ compiler, make,
#      Python venv support;
#   2. a virtual environment .venv/ with the project and its Python dependencies
#      (numpy, scipy, pyamg, mpi4py, meshio, matplotlib, pytest), and the C extensions
#      coupling/pressure/_gs (the pressure solver's sweeps) and coupling/_overlaps (the
#      disc/cell overlaps) (built in place by the editable install; need gcc and python3-dev);
#   3. the fix plugins fix_plate_friction/build/libheleshaw_fixes.so (LIGGGHTS) and
#      libheleshaw_lammps_fixes.so (LAMMPS) (the editable install builds them; step 3
#      rebuilds them when their sources changed since).
# Usage: ./install.sh            (as root, or with sudo available)
# Re-running it only does what is missing.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
cd "$here"

say() { printf '[install] %s\n' "$*"; }

apt_packages=(liggghts libliggghts-dev lammps liblammps-dev libopenmpi-dev openmpi-bin g++ gcc make python3 python3-venv python3-dev)

# --- 1. system packages ---------------------------------------------------------------
missing=()
if command -v dpkg-query >/dev/null 2>&1; then
  for p in "${apt_packages[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  if [ ${#missing[@]} -gt 0 ]; then
    sudo=""
    if [ "$(id -u)" -ne 0 ]; then
      if command -v sudo >/dev/null 2>&1; then sudo="sudo"; else
        say "missing packages: ${missing[*]}; run as root: apt-get install ${missing[*]}"; exit 1
      fi
    fi
    say "installing system packages: ${missing[*]}"
    $sudo apt-get update -q
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q --no-install-recommends "${missing[@]}"
  else
    say "system packages present"
  fi
else
  if [ ! -e /usr/include/liggghts/fix.h ] || ! command -v mpicxx >/dev/null 2>&1; then
    say "no apt here. Install by hand: LIGGGHTS-PUBLIC 3.8 built as a shared library (libliggghts.so)"
    say "with its headers (set HELESHAW_LIGGGHTS_LIBRARY and LIGGGHTS_INC), Open MPI with mpicxx,"
    say "make, and Python >= 3.10 with venv; then re-run this script."
    exit 1
  fi
fi

# --- 2. Python environment -------------------------------------------------------------
py="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  say "creating virtual environment .venv (with $($py --version 2>&1))"
  "$py" -m venv .venv
fi
if ! .venv/bin/python -c "import coupling, coupling.pressure._gs, coupling._overlaps, numpy, scipy, pyamg, mpi4py, meshio, matplotlib, pytest" >/dev/null 2>&1 \
   || [ pyproject.toml -nt .venv/.installed ] || [ setup.py -nt .venv/.installed ] \
   || [ coupling/pressure/_gs.c -nt .venv/.installed ] || [ coupling/_overlaps.c -nt .venv/.installed ]; then
  say "installing the project and its Python dependencies into .venv"
  # setuptools >= 77 in the environment too: tests/integration/test_install.py builds without isolation
  .venv/bin/python -m pip install -q --upgrade pip "setuptools>=77"
  .venv/bin/python -m pip install -q -e ".[test]"
  touch .venv/.installed
else
  say "Python environment up to date"
fi

# --- 3. the fix plugin -----------------------------------------------------------------
make -s -C fix_plate_friction
.venv/bin/python -c "from coupling.engine import Liggghts; print('[install] LIGGGHTS engine OK:', Liggghts.plugin_version())"
.venv/bin/python -c "from coupling.engine import Lammps; print('[install] LAMMPS engine OK:', Lammps.plugin_version())"
say "done. Tests: .venv/bin/python -m pytest    CLI: .venv/bin/heleshaw --help"
