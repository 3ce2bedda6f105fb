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

   The operations of plate_friction_apply() are, in the same order, those of
   the loop that FixPlateFriction::apply() of the LIGGGHTS fix had before it
   was moved here: the coupled LIGGGHTS runs stay the same to the last bit
   (tests/integration/test_run_golden.py). Change them only with that test.
------------------------------------------------------------------------- */

#ifndef HELESHAW_PLATE_FRICTION_LAW_H
#define HELESHAW_PLATE_FRICTION_LAW_H

#include <math.h>
#include <stdlib.h>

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

/* One step of the friction on the owned atoms 0 .. nlocal-1 of the group.

   v, f: in-plane components [i][0], [i][1] are read and overwritten (v is the
     half-step velocity v(n-1/2) of velocity Verlet, f the force f(n) of all
     other contributions); radius, rmass, mask: the engine's per-atom arrays.
   s: per-atom pair stress x volume, s[i][0], s[i][1] = -nktv2p sum_j (1/2)
     r_ij,a F_ij,a (a = x, y) over the contacts of i (compute stress/atom, or
     the own pass of the LIGGGHTS fix); NULL between refreshes (keyword every):
     each grain's last P_par, kept in peratom[i][COL_PPAR], is used.
   peratom: NCOLS columns per atom, written for every i < nlocal (zeros outside
     the group).
   dt_kick: the time of the kick that follows (dt in post_force, dt/2 in setup).
   totals: the NTOTALS local sums of this step, written. */
inline void plate_friction_apply(double **v, double **f, const double *radius, const double *rmass,
                                 const int *mask, int groupbit, int nlocal, double **s,
                                 double **peratom, const PlateFrictionParams &p, double dt_kick,
                                 double *totals)
{
  const double gamma = p.gamma;
  const double lambda = p.lambda;
  const double gap = p.gap;
  const double gravity = p.gravity;
  const int sphere = p.sphere;
  const double inv_dt = 1.0 / dt_kick;

  // sums in locals: the compiler cannot keep a value behind a pointer in a register
  // across the stores to f and v (they might alias), which chained every iteration
  double n_sliding = 0.0, n_stuck = 0.0, sum_friction = 0.0, sum_bound = 0.0;

  for (int i = 0; i < nlocal; i++) {
    double *out = peratom[i];
    if (!(mask[i] & groupbit)) {
      for (int k = 0; k < NCOLS; k++) out[k] = 0.0;
      continue;
    }
    const double r = radius[i];
    const double m = rmass[i];

    // eq. (5)-(6): stress x volume of the contacts; only compression loads the plates.
    // Between refreshes (keyword every) the last value, kept in the per-atom output
    // that migrates with the atom, is used.
    const double vol = sphere ? 4.0 / 3.0 * kPi * r * r * r : kPi * r * r * gap;   // V_a, eq. (5)
    double svol;
    if (s) {
      svol = -0.5 * (s[i][0] + s[i][1]);
      if (svol < 0.0) svol = 0.0;
    } else {
      svol = out[COL_PPAR] * vol;
    }
    // P_par times the column's plate area pi r^2 (for a column: S / d)
    const double stress_force = sphere ? svol * 0.75 / r : svol / gap;
    const double bound = gamma * (lambda * stress_force + m * gravity);   // eq. (1)

    // force that brings the grain to rest at the next half step
    const double sx = f[i][0] + m * v[i][0] * inv_dt;
    const double sy = f[i][1] + m * v[i][1] * inv_dt;
    const double sn = sqrt(sx * sx + sy * sy);

    double ffx, ffy, fmag;
    if (sn <= bound) {
      // static: the grain is (brought) at rest. Setting v = 0 and the net in-plane
      // force to 0 is what v(n+1/2) = 0 means, without the round-off residue that
      // v + dt (F_o + F_fric)/m would leave (a denormal of either sign).
      ffx = -sx;
      ffy = -sy;
      fmag = sn;                       // = sqrt(ffx^2 + ffy^2), to the bit
      f[i][0] = 0.0;
      f[i][1] = 0.0;
      v[i][0] = 0.0;
      v[i][1] = 0.0;
      n_stuck += 1.0;
      out[COL_SLIDING] = 0.0;
    } else {                           // sliding: full bound against the trial velocity
      ffx = -bound * sx / sn;
      ffy = -bound * sy / sn;
      fmag = sqrt(ffx * ffx + ffy * ffy);
      f[i][0] += ffx;
      f[i][1] += ffy;
      n_sliding += 1.0;
      out[COL_SLIDING] = 1.0;
    }
    out[COL_PPAR] = svol / vol;
    out[COL_FX] = ffx;
    out[COL_FY] = ffy;
    out[COL_BOUND] = bound;
    sum_friction += fmag;
    sum_bound += bound;
  }
  totals[TOT_SLIDING] = n_sliding;
  totals[TOT_STUCK] = n_stuck;
  totals[TOT_FRICTION] = sum_friction;
  totals[TOT_BOUND] = sum_bound;
}

/* The xx, yy columns that compute stress/atom ... pair gives the owned atoms 0 .. nlocal-1
   with newton off (its stress array cleared, the pair style's per-atom virial vatom added,
   nothing reverse-communicated, then scaled by -nktv2p), with the same operations so that
   the bits are the same, signed zeros included: out[i][a] = (0.0 + vatom[i][a]) * scale,
   scale = -nktv2p. Both fixes read their default stress this way (pair_virial_direct). */
inline void pair_virial_xx_yy(double **vatom, double scale, int nlocal, double **out)
{
  for (int i = 0; i < nlocal; i++) {
    double sxx = 0.0;
    double syy = 0.0;
    sxx += vatom[i][0];
    syy += vatom[i][1];
    sxx *= scale;
    syy *= scale;
    out[i][0] = sxx;
    out[i][1] = syy;
  }
}

}  // namespace heleshaw

#endif
