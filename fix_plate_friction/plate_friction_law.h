/* ----------------------------------------------------------------------
   fix plate_friction (heleshaw project): the force law, shared by the two
   engines' fixes, fix_plate_friction.cpp (LIGGGHTS-PUBLIC 3.8) and
   lammps/fix_plate_friction.cpp (LAMMPS, tested with 29 Sep 2021).

   Engine-independent and header-only: plain arrays in, no LAMMPS or LIGGGHTS
   header, no class of theirs. Each fix reads its command line, finds its
   stress, and calls plate_friction_apply() with the engine's per-atom arrays;
   what the numbers mean (eq. 1, 5, 6 of the paper, the implicit stick/slide
   update) is in the header comment of fix_plate_friction.cpp and in
   doc/fix_plate_friction.txt.

   The operations of friction_one() are, in the same order, those of the loop
   that FixPlateFriction::apply() of the LIGGGHTS fix had before it was moved
   here, and plate_friction_apply() (two atoms per packed operation) gives
   its results to the bit: the coupled LIGGGHTS runs stay the same to the last
   bit (tests/integration/test_run_golden.py, tests/unit/test_friction_law.py).
   Change them only with those tests.
------------------------------------------------------------------------- */

#ifndef HELESHAW_PLATE_FRICTION_LAW_H
#define HELESHAW_PLATE_FRICTION_LAW_H

#include <math.h>
#include <stdlib.h>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace heleshaw {

// per-atom output columns (1-based in dumps: f_ID[1] ... f_ID[5])
enum PeratomColumn { COL_PPAR = 0, COL_FX, COL_FY, COL_BOUND, COL_SLIDING, NCOLS };
// global vector entries (f_ID[1] ... f_ID[4]); the scalar is TOT_SLIDING
enum Total { TOT_SLIDING = 0, TOT_STUCK, TOT_FRICTION, TOT_BOUND, NTOTALS };

// the same value as glibc's M_PI (which strict ISO modes do not define)
const double kPi = 3.14159265358979323846;

/* A keyword's number, strictly: a decimal floating-point literal (digits,
   sign, point, exponent) that strtod reads to its end and that is finite.
   strtod alone also takes hexadecimal ("0x10" = 16), "inf", "nan" and
   "infinity", none of which a user means as a friction coefficient or a gap.
   True and the number in *out, or false (*out = 0): the fix then stops with
   a message that names the keyword. */
inline bool parse_decimal(const char *value, double *out)
{
  int decimal = value[0] != '\0';
  for (const char *c = value; *c; c++)
    if (!((*c >= '0' && *c <= '9') || *c == '+' || *c == '-' || *c == '.' || *c == 'e' || *c == 'E'))
      decimal = 0;
  char *end = NULL;
  double d = decimal ? strtod(value, &end) : 0.0;
  if (!decimal || end == value || *end != '\0' || !(d == d) || fabs(d) > 1e300) {
    *out = 0.0;
    return false;
  }
  *out = d;
  return true;
}

/* Keyword every: a decimal integer from 1 to 1000000, read to its end. */
inline bool parse_every(const char *value, int *out)
{
  char *end = NULL;
  long n = strtol(value, &end, 10);
  if (end == value || *end != '\0' || n < 1 || n > 1000000) return false;
  *out = (int) n;
  return true;
}

struct PlateFrictionParams {
  double gamma;     // Coulomb coefficient grain/plate [-]
  double lambda;    // Janssen ratio normal/in-plane stress [-]
  double gap;       // plate gap d [length]
  double gravity;   // gravity normal to the plates [length/time^2]
  int sphere;       // V_a of eq. (5): 0 column pi r^2 d, 1 sphere (4/3) pi r^3
};

/* Where the loop reads the in-plane pair stress x volume s_xx, s_yy of atom i.

   rows NULL: no fresh stress on this step (keyword every): each grain's last P_par, kept
     in its per-atom output column COL_PPAR, is used.
   virial 0: rows[i][0], rows[i][1] are s_xx, s_yy = -nktv2p sum_j (1/2) r_ij,a F_ij,a
     over the contacts of i (a compute stress/atom, or the own pass of the LIGGGHTS fix).
   virial 1: rows is the pair style's per-atom virial Pair::vatom (6 columns) and
     s_aa = (0.0 + rows[i][a]) * scale with scale = -nktv2p: the operations of compute
     stress/atom ... pair with newton off (its array cleared, vatom added, nothing
     reverse-communicated, scaled), so the bits are those of the compute, signed zeros
     included, without a pass that copies them out first (pair_virial_direct of both
     fixes).
   The loop reads the rows through one pointer and a stride: the engines' per-atom arrays
   (Memory::create / grow) are one block, row i at rows[0] + i * stride. */
struct StressSource {
  double **rows;
  int stride;       // doubles per row: 6 for vatom and compute stress/atom, 2 for the own pass
  int virial;
  double scale;
};

inline StressSource no_fresh_stress()
{
  StressSource s = {NULL, 0, 0, 0.0};
  return s;
}

inline StressSource stress_rows(double **rows, int stride)
{
  StressSource s = {rows, stride, 0, 0.0};
  return s;
}

inline StressSource pair_virial_rows(double **vatom, double scale)
{
  StressSource s = {vatom, 6, 1, scale};
  return s;
}

/* The per-atom arrays of one step, as flat blocks (see StressSource): v, f 3 per atom,
   out NCOLS per atom, s the stress rows (NULL: none fresh). */
struct FrictionArrays {
  double *v, *f, *out;
  const double *radius, *rmass;
  const int *mask;
  const double *s;
  int s_stride, s_virial;
  double s_scale;
};

/* The grain volume V_a of eq. (5) of atom i and its stress x volume S_i (eq. 5-6). */
inline double stress_volume(int i, const FrictionArrays &a, const PlateFrictionParams &p, double *vol)
{
  const double r = a.radius[i];
  // V_a, eq. (5)
  *vol = p.sphere ? 4.0 / 3.0 * kPi * r * r * r : kPi * r * r * p.gap;
  // eq. (5)-(6): stress x volume of the contacts; only compression loads the plates.
  // Between refreshes (keyword every) the last value, kept in the per-atom output
  // that migrates with the atom, is used.
  double svol;
  if (a.s) {
    const double *si = a.s + (size_t) i * a.s_stride;
    double sxx, syy;
    if (a.s_virial) {
      sxx = 0.0;
      syy = 0.0;
      sxx += si[0];
      syy += si[1];
      sxx *= a.s_scale;
      syy *= a.s_scale;
    } else {
      sxx = si[0];
      syy = si[1];
    }
    svol = -0.5 * (sxx + syy);
    if (svol < 0.0) svol = 0.0;
  } else {
    svol = a.out[(size_t) i * NCOLS + COL_PPAR] * *vol;
  }
  return svol;
}

/* The friction bound of eq. (1) of atom i and its P_par (eq. 5-6). */
inline double friction_bound(int i, const FrictionArrays &a, const PlateFrictionParams &p, double *ppar)
{
  double vol;
  const double svol = stress_volume(i, a, p, &vol);
  // P_par times the column's plate area pi r^2 (for a column: S / d)
  const double stress_force = p.sphere ? svol * 0.75 / a.radius[i] : svol / p.gap;
  *ppar = svol / vol;
  return p.gamma * (p.lambda * stress_force + a.rmass[i] * p.gravity);   // eq. (1)
}

/* The five per-atom output columns of atom i. */
inline void store_out(double *out, double ppar, double fx, double fy, double bound, double sliding)
{
  out[COL_PPAR] = ppar;
  out[COL_FX] = fx;
  out[COL_FY] = fy;
  out[COL_BOUND] = bound;
  out[COL_SLIDING] = sliding;
}

/* Atom i stuck: brought to rest with zero net in-plane force. sx, sy: the force that brings
   it to rest at the next half step (its length sn <= bound). */
inline void stick(int i, const FrictionArrays &a, double sx, double sy, double bound, double ppar)
{
  double *vi = a.v + 3 * (size_t) i, *fi = a.f + 3 * (size_t) i, *out = a.out + (size_t) i * NCOLS;
  // Setting v = 0 and the net in-plane force to 0 is what v(n+1/2) = 0 means, without
  // the round-off residue that v + dt (F_o + F_fric)/m would leave (a denormal of
  // either sign).
  fi[0] = 0.0;
  fi[1] = 0.0;
  vi[0] = 0.0;
  vi[1] = 0.0;
  store_out(out, ppar, -sx, -sy, bound, 0.0);
}

/* Atom i sliding: the full bound against the trial velocity, friction force (ffx, ffy) =
   -bound (sx, sy) / sn. */
inline void slide(int i, const FrictionArrays &a, double ffx, double ffy, double bound, double ppar)
{
  double *fi = a.f + 3 * (size_t) i, *out = a.out + (size_t) i * NCOLS;
  fi[0] += ffx;
  fi[1] += ffy;
  store_out(out, ppar, ffx, ffy, bound, 1.0);
}

/* The one-atom step of atom i: the reference that the paired loop reproduces. */
inline void friction_one(int i, const FrictionArrays &a, int groupbit, const PlateFrictionParams &p,
                         double inv_dt)
{
  if (!(a.mask[i] & groupbit)) {
    double *out = a.out + (size_t) i * NCOLS;
    for (int k = 0; k < NCOLS; k++) out[k] = 0.0;
    return;
  }
  const double m = a.rmass[i];
  double ppar;
  const double bound = friction_bound(i, a, p, &ppar);

  // force that brings the grain to rest at the next half step
  const double *vi = a.v + 3 * (size_t) i, *fi = a.f + 3 * (size_t) i;
  const double sx = fi[0] + m * vi[0] * inv_dt;
  const double sy = fi[1] + m * vi[1] * inv_dt;
  const double sn = sqrt(sx * sx + sy * sy);

  if (sn <= bound) {
    stick(i, a, sx, sy, bound, ppar);
  } else {                             // sliding: full bound against the trial velocity
    const double ffx = -bound * sx / sn;
    const double ffy = -bound * sy / sn;
    slide(i, a, ffx, ffy, bound, ppar);
  }
}

/* One step of the friction on the owned atoms 0 .. nlocal-1 of the group.

   v, f: in-plane components [i][0], [i][1] are read and overwritten (v is the
     half-step velocity v(n-1/2) of velocity Verlet, f the force f(n) of all
     other contributions); radius, rmass, mask: the engine's per-atom arrays.
   s: where the per-atom pair stress x volume comes from (StressSource above).
   peratom: NCOLS columns per atom, written for every i < nlocal (zeros outside
     the group).
   dt_kick: the time of the kick that follows (dt in post_force, dt/2 in setup).
   The step's totals: plate_friction_totals(), from peratom, when they are asked for.
   v, f, peratom and the stress rows are read as flat blocks (see StressSource): one
   pointer per array instead of a row pointer per atom and array, a sixth of what the
   loop moves through the caches.

   Cost: the divider (square roots and divisions, 15-20 cycles each) and memory traffic.
   With SSE2 (every x86-64) two atoms share one packed square root of their |s| and one
   packed division for each of the two in friction_bound(), and two sliding atoms one
   packed division per component of F_fric: IEEE division and square root are correctly
   rounded in each lane, and every other operation is the same in the same order, so the
   result is that of the one-atom loop (the fallback, and the tail) to the last bit
   (tests/unit/test_friction_law.py; tests/integration/test_run_golden.py). In place the
   loop is then bound by memory: two divisions fewer per pair (other bits) gave the same
   ratio to plain LIGGGHTS (bench/bench_plate_friction.py). */
inline void plate_friction_apply(double **v, double **f, const double *radius, const double *rmass,
                                 const int *mask, int groupbit, int nlocal, const StressSource &s,
                                 double **peratom, const PlateFrictionParams &p, double dt_kick)
{
  if (nlocal > 0) {
    const FrictionArrays a = {v[0], f[0], peratom[0], radius, rmass, mask,
                              s.rows ? s.rows[0] : NULL, s.stride, s.virial, s.scale};
    const double inv_dt = 1.0 / dt_kick;
    int i = 0;
#if defined(__SSE2__)
    for (; i + 1 < nlocal; i += 2) {
      const int j = i + 1;
      if (!(mask[i] & groupbit) || !(mask[j] & groupbit)) {   // the group's edge: i alone
        friction_one(i, a, groupbit, p, inv_dt);
        i -= 1;                                                 // then j with j + 1
        continue;
      }
      // friction_bound() of both atoms, the two divisions of each shared
      // (pairs of scalars go into a register with _mm_set_pd: two 8-byte stores read back as
      // one 16-byte load would stall the store forwarding)
      double vol_i, vol_j, bound[2], ppar[2];
      const double svol_i = stress_volume(i, a, p, &vol_i);
      const double svol_j = stress_volume(j, a, p, &vol_j);
      const __m128d svol2 = _mm_set_pd(svol_j, svol_i);
      const __m128d m2 = _mm_set_pd(rmass[j], rmass[i]);
      const __m128d sf2 = p.sphere ? _mm_div_pd(_mm_mul_pd(svol2, _mm_set1_pd(0.75)), _mm_set_pd(radius[j], radius[i]))
                                   : _mm_div_pd(svol2, _mm_set1_pd(p.gap));
      _mm_storeu_pd(ppar, _mm_div_pd(svol2, _mm_set_pd(vol_j, vol_i)));
      _mm_storeu_pd(bound, _mm_mul_pd(_mm_set1_pd(p.gamma),
                                      _mm_add_pd(_mm_mul_pd(_mm_set1_pd(p.lambda), sf2),
                                                 _mm_mul_pd(m2, _mm_set1_pd(p.gravity)))));
      const double bound_i = bound[0], bound_j = bound[1], ppar_i = ppar[0], ppar_j = ppar[1];

      // force that brings each grain to rest at the next half step (lane 0: i, lane 1: j)
      const double *vi = a.v + 3 * (size_t) i, *fi = a.f + 3 * (size_t) i;
      const __m128d idt = _mm_set1_pd(inv_dt);
      const __m128d sx2 = _mm_add_pd(_mm_set_pd(fi[3], fi[0]),
                                     _mm_mul_pd(_mm_mul_pd(m2, _mm_set_pd(vi[3], vi[0])), idt));
      const __m128d sy2 = _mm_add_pd(_mm_set_pd(fi[4], fi[1]),
                                     _mm_mul_pd(_mm_mul_pd(m2, _mm_set_pd(vi[4], vi[1])), idt));
      const __m128d sn2 = _mm_sqrt_pd(_mm_add_pd(_mm_mul_pd(sx2, sx2), _mm_mul_pd(sy2, sy2)));
      double sx[2], sy[2], sn[2];
      _mm_storeu_pd(sx, sx2);
      _mm_storeu_pd(sy, sy2);
      _mm_storeu_pd(sn, sn2);
      const int stuck_i = sn[0] <= bound_i;
      const int stuck_j = sn[1] <= bound_j;

      if (!stuck_i && !stuck_j) {
        // both slide: ffa = (-bound sa) / sn, two atoms per operation
        const __m128d nb2 = _mm_set_pd(-bound_j, -bound_i);
        double ffx[2], ffy[2];
        _mm_storeu_pd(ffx, _mm_div_pd(_mm_mul_pd(nb2, sx2), sn2));
        _mm_storeu_pd(ffy, _mm_div_pd(_mm_mul_pd(nb2, sy2), sn2));
        slide(i, a, ffx[0], ffy[0], bound_i, ppar_i);
        slide(j, a, ffx[1], ffy[1], bound_j, ppar_j);
        continue;
      }
      // one or both stuck: a sliding one divides its two components in one operation
      const int stuck[2] = {stuck_i, stuck_j};
      for (int l = 0; l < 2; l++) {
        if (stuck[l]) {
          stick(i + l, a, sx[l], sy[l], bound[l], ppar[l]);
        } else {
          const __m128d ff = _mm_div_pd(_mm_mul_pd(_mm_set1_pd(-bound[l]), _mm_set_pd(sy[l], sx[l])),
                                        _mm_set1_pd(sn[l]));
          double fxy[2];
          _mm_storeu_pd(fxy, ff);
          slide(i + l, a, fxy[0], fxy[1], bound[l], ppar[l]);
        }
      }
    }
#endif
    for (; i < nlocal; i++) friction_one(i, a, groupbit, p, inv_dt);
  }
}

/* The NTOTALS local sums of the last step, in atom order, from the per-atom output that
   plate_friction_apply() wrote (the fixes call it only when a total is asked for, e.g. by
   thermo output at the end of a run, so a step pays nothing for them): the sliding and
   the stuck grains of the group, the sum of |F_fric| (sqrt(F_x^2 + F_y^2) of the stored
   components: for a stuck grain the length of (-s_x, -s_y), for a sliding one of
   -bound (s_x, s_y) / |s|), the sum of the bounds. */
inline void plate_friction_totals(double **peratom, const int *mask, int groupbit, int nlocal, double *totals)
{
  // sums in locals, not behind the pointer: see plate_friction_apply
  double n_sliding = 0.0, n_stuck = 0.0, sum_friction = 0.0, sum_bound = 0.0;
  for (int i = 0; i < nlocal; i++) {
    if (!(mask[i] & groupbit)) continue;
    const double *out = peratom[i];
    if (out[COL_SLIDING] != 0.0) n_sliding += 1.0;
    else n_stuck += 1.0;
    sum_friction += sqrt(out[COL_FX] * out[COL_FX] + out[COL_FY] * out[COL_FY]);
    sum_bound += out[COL_BOUND];
  }
  totals[TOT_SLIDING] = n_sliding;
  totals[TOT_STUCK] = n_stuck;
  totals[TOT_FRICTION] = sum_friction;
  totals[TOT_BOUND] = sum_bound;
}

}  // namespace heleshaw

#endif
