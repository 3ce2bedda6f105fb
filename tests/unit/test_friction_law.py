"""The force law of fix plate_friction (``fix_plate_friction/plate_friction_law.h``) on its
own, compiled with the C++ compiler that builds the plugin: the loop that takes two atoms
per packed SSE2 operation (plate_friction_apply) gives the one-atom reference
(friction_one, the operations of the loop before it was paired; the coupled runs of the
golden test are bit for bit those of before) to the last bit, in every column it writes:
v, f and the five per-atom output columns, for stuck and sliding grains side by side,
grains exactly at their bound, grains at rest, an odd count (the tail), atoms outside the
group (the group's edges inside a pair), every stress source (the pair style's vatom with
its scale, 2- and 6-column rows, none fresh) and both volumes. The totals
(plate_friction_totals, now computed from the per-atom output when they are asked for)
equal the sums the loop used to make, in atom order: count of sliding and stuck grains,
the sum of |F_fric| (for a stuck grain the length of its (s_x, s_y)), the sum of the bounds.
Fixed seeds; a mismatch prints the first differing atom.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

PLUGIN = Path(__file__).resolve().parents[2] / "fix_plate_friction"

PROGRAM = r"""
#include "plate_friction_law.h"
#include <cmath>
#include <cstdio>
#include <cstring>
#include <vector>
#include <random>
using namespace heleshaw;

static std::vector<double *> rows(std::vector<double> &b, int n, int c)
{
  std::vector<double *> r(n > 0 ? n : 1);
  for (int i = 0; i < n; i++) r[i] = &b[(size_t) i * c];
  if (n == 0) r[0] = b.data();
  return r;
}

static bool same(double a, double b) { return std::memcmp(&a, &b, sizeof(double)) == 0; }

// one case: returns 0 if the paired loop equals the one-atom reference to the bit
static int run_case(int n, unsigned seed, int source, int sphere, double gamma, int groups)
{
  std::mt19937_64 g(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const int scol = source == 2 ? 2 : 6;
  std::vector<double> vb(3 * n + 3), fb(3 * n + 3), sb(scol * n + scol), ob(NCOLS * n + NCOLS);
  std::vector<double> rad(n + 1), rm(n + 1);
  std::vector<int> mask(n + 1, 1);
  PlateFrictionParams p;
  p.gamma = gamma; p.lambda = 0.7; p.gap = 1.0e-3; p.gravity = 9.81; p.sphere = sphere;
  const double dt = 5e-6;
  for (int i = 0; i < n; i++) {
    rad[i] = 5e-4 * (1.0 + 0.04 * u(g));
    rm[i] = 2500.0 * 3.14159 * rad[i] * rad[i] * 1e-3;
    const int kind = (int) (g() % 6);
    for (int k = 0; k < 3; k++) {
      vb[3 * i + k] = kind == 0 ? 0.0 : 1e-3 * u(g);
      fb[3 * i + k] = kind == 0 ? 0.0 : 1e-5 * u(g);
    }
    for (int k = 0; k < scol; k++) sb[scol * i + k] = (kind == 1 ? 1e-9 : -2e-9) * (1.0 + u(g));
    for (int k = 0; k < NCOLS; k++) ob[NCOLS * i + k] = 1e3 * (1.0 + u(g));   // last P_par
    if (groups && g() % 5 == 0) mask[i] = 2;                                // outside the group
    if (kind == 2 && source != 3) {
      // exactly at its bound: sn = sqrt(bound^2) = bound (IEEE), the stick side of the test
      std::vector<double *> sr = rows(sb, n, scol);
      StressSource s = source == 0 ? pair_virial_rows(sr.data(), -1.0)
                                   : stress_rows(sr.data(), scol);
      double *vv = vb.data(), *ff = fb.data();
      FrictionArrays a = {vv, ff, ob.data(), rad.data(), rm.data(), mask.data(), s.rows[0],
                          s.stride, s.virial, s.scale};
      double ppar;
      const double bound = friction_bound(i, a, p, &ppar);
      vb[3 * i] = 0.0; vb[3 * i + 1] = 0.0;
      fb[3 * i] = bound; fb[3 * i + 1] = 0.0;
    }
  }
  std::vector<double> v1(vb), f1(fb), o1(ob), v2(vb), f2(fb), o2(ob);
  std::vector<double> s_copy(sb);
  std::vector<double *> v1r = rows(v1, n, 3), f1r = rows(f1, n, 3), o1r = rows(o1, n, NCOLS);
  std::vector<double *> v2r = rows(v2, n, 3), f2r = rows(f2, n, 3), o2r = rows(o2, n, NCOLS);
  std::vector<double *> sr = rows(s_copy, n, scol);
  StressSource s = source == 0 ? pair_virial_rows(sr.data(), -1.0)
                 : source == 3 ? no_fresh_stress() : stress_rows(sr.data(), scol);

  // the reference: one atom at a time
  if (n > 0) {
    FrictionArrays a = {v1r[0], f1r[0], o1r[0], rad.data(), rm.data(), mask.data(),
                        s.rows ? s.rows[0] : NULL, s.stride, s.virial, s.scale};
    for (int i = 0; i < n; i++) friction_one(i, a, 1, p, 1.0 / dt);
  }
  // the loop the fixes call
  plate_friction_apply(v2r.data(), f2r.data(), rad.data(), rm.data(), mask.data(), 1, n, s, o2r.data(), p, dt);

  for (int i = 0; i < n; i++) {
    for (int k = 0; k < 3; k++)
      if (!same(v1[3 * i + k], v2[3 * i + k]) || !same(f1[3 * i + k], f2[3 * i + k])) {
        std::printf("case n=%d seed=%u source=%d sphere=%d: atom %d v/f[%d] differ: %.17g %.17g / %.17g %.17g\n",
                    n, seed, source, sphere, i, k, v1[3 * i + k], v2[3 * i + k], f1[3 * i + k], f2[3 * i + k]);
        return 1;
      }
    for (int k = 0; k < NCOLS; k++)
      if (!same(o1[NCOLS * i + k], o2[NCOLS * i + k])) {
        std::printf("case n=%d seed=%u source=%d sphere=%d: atom %d column %d differs: %.17g %.17g\n",
                    n, seed, source, sphere, i, k, o1[NCOLS * i + k], o2[NCOLS * i + k]);
        return 1;
      }
  }

  // totals from the output against the sums the loop used to make (in atom order)
  double tot[NTOTALS];
  plate_friction_totals(o2r.data(), mask.data(), 1, n, tot);
  double ns = 0.0, nst = 0.0, fr = 0.0, bo = 0.0;
  int n_stuck = 0, n_slide = 0;
  for (int i = 0; i < n; i++) {
    if (!(mask[i] & 1)) continue;
    const double *o = &o2[NCOLS * i];
    if (o[COL_SLIDING] != 0.0) { ns += 1.0; n_slide++; } else { nst += 1.0; n_stuck++; }
    fr += std::sqrt(o[COL_FX] * o[COL_FX] + o[COL_FY] * o[COL_FY]);
    bo += o[COL_BOUND];
  }
  if (!same(tot[TOT_SLIDING], ns) || !same(tot[TOT_STUCK], nst) || !same(tot[TOT_FRICTION], fr) ||
      !same(tot[TOT_BOUND], bo)) {
    std::printf("case n=%d seed=%u: totals differ\n", n, seed);
    return 1;
  }
  std::printf("ok n=%d seed=%u source=%d sphere=%d gamma=%g groups=%d stuck=%d sliding=%d\n",
              n, seed, source, sphere, gamma, groups, n_stuck, n_slide);
  return 0;
}

int main()
{
  int bad = 0;
  const int sizes[] = {0, 1, 2, 3, 7, 1000, 1001};
  unsigned seed = 11;
  for (int n : sizes)
    for (int source = 0; source < 4; source++)
      for (int sphere = 0; sphere < 2; sphere++)
        for (int groups = 0; groups < 2; groups++)
          for (double gamma : {0.0, 0.3, 50.0})
            bad += run_case(n, seed++, source, sphere, gamma, groups);
  std::printf("%s\n", bad ? "MISMATCH" : "ALL SAME");
  return bad ? 1 : 0;
}
"""


def _compiler() -> str | None:
    for name in ("mpicxx", "g++", "c++"):
        if shutil.which(name):
            return name
    return None


def test_paired_loop_is_the_one_atom_loop_to_the_bit(tmp_path: Path) -> None:
    cxx = _compiler()
    if cxx is None:
        pytest.skip("no C++ compiler (mpicxx, g++ or c++): the plugin cannot be built here either")
    src = tmp_path / "law.cpp"
    src.write_text(PROGRAM)
    exe = tmp_path / "law"
    # the plugin's own flags (fix_plate_friction/Makefile): -O2, x86-64's baseline SSE2
    subprocess.run([cxx, "-O2", "-Wall", "-I", str(PLUGIN), str(src), "-o", str(exe)], check=True,
                   capture_output=True, text=True)
    out = subprocess.run([str(exe)], capture_output=True, text=True)
    lines = out.stdout.splitlines()
    assert out.returncode == 0 and lines[-1] == "ALL SAME", "\n".join(l for l in lines if not l.startswith("ok"))
    # the cases are not all one branch: stuck and sliding grains both occur, side by side
    stuck = sum(int(l.split("stuck=")[1].split()[0]) for l in lines if l.startswith("ok"))
    sliding = sum(int(l.split("sliding=")[1].split()[0]) for l in lines if l.startswith("ok"))
    assert stuck > 1000 and sliding > 1000, (stuck, sliding)
