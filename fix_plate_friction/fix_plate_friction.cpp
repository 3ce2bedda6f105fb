/* ----------------------------------------------------------------------
   fix plate_friction (heleshaw project) -- see fix_plate_friction.h and
   doc/fix_plate_friction.txt.

   Per grain i, with the in-plane stress of eq. (5)-(6) of the paper
   (Eriksen et al., air injection in a radial Hele-Shaw cell):

     S_i     = -(s_xx + s_yy)/2        from compute stress/atom (pair part),
                                       units of stress x volume, >= 0 when
                                       the grain is compressed
     P_par_i = S_i / V_i               mean in-plane pressure over the grain
                                       volume V_a of eq. (5): keyword volume,
                                       'column' V_i = pi r_i^2 d (default) or
                                       'sphere' V_i = (4/3) pi r_i^3
     B_i     = gamma (lambda P_par_i + m_i g / (pi r_i^2)) * pi r_i^2  eq. (1)

   i.e. eq. (1) per unit plate area times the plate area pi r_i^2 that the
   grain's column covers. With 'column' the area cancels, B_i = gamma
   (lambda S_i / d + m_i g); 'sphere' (the literal "grain volume" of a grain
   of diameter d) gives the stress term 3 d / (4 r_i) times that, 1.5x for
   r_i = d/2. The paper leaves V_a open; the continuum Janssen reading (plate
   stress lambda times the in-plane stress of the layer) is 'column'.

   Time stepping. LIGGGHTS integrates with velocity Verlet: in post_force
   the velocity is the half-step v(n-1/2) and the force f(n) set here moves
   it to v(n+1/2) = v(n-1/2) + dt f(n)/m. The friction is applied
   implicitly in that velocity (backward-Euler Coulomb law):

     w   = v + dt F_o/m           trial velocity without friction
     if  |m w/dt| <= B  : stick,  F_fric = -(F_o + m v/dt), so v(n+1/2) = 0
                          (applied as v = 0 and net in-plane force 0: exact)
     else               : slide,  F_fric = -B w/|w|,
                          v(n+1/2) = w (1 - B dt/(m |w|))

   A grain at rest whose other forces stay below B therefore gets exactly
   zero net force and does not move (no creep), a sliding grain decelerates
   at B/m, and friction can only shorten the trial velocity, never reverse
   it. In setup() the velocity is the full-step v(n) and only the half kick
   v(n+1/2) = v(n) + dt f/(2m) follows, hence dt/2 there.
------------------------------------------------------------------------- */

#include <math.h>
#include <string.h>
#include <stdlib.h>
#include "fix_plate_friction.h"
#include "atom.h"
#include "update.h"
#include "modify.h"
#include "domain.h"
#include "compute.h"
#include "memory.h"
#include "error.h"
#include "force.h"
#include "comm.h"

using namespace LAMMPS_NS;
using namespace FixConst;

// per-atom output columns (1-based in dumps: f_ID[1] ... f_ID[5])
enum { COL_PPAR = 0, COL_FX, COL_FY, COL_BOUND, COL_SLIDING, NCOLS };
// global vector entries
enum { TOT_SLIDING = 0, TOT_STUCK, TOT_FRICTION, TOT_BOUND };

/* ---------------------------------------------------------------------- */

/* A keyword's number, strictly: a decimal floating-point literal (digits,
   sign, point, exponent) that strtod reads to its end and that is finite.
   strtod alone also takes hexadecimal ("0x10" = 16), "inf", "nan" and
   "infinity", none of which a user means as a friction coefficient or a
   gap; LAMMPS's own Force::numeric() checks the same character set, but
   stops with a message that does not name the fix or the keyword. */
static double parse_number(Error *error, Fix *fix, const char *key, const char *value)
{
  int decimal = value[0] != '\0';
  for (const char *c = value; *c; c++)
    if (!((*c >= '0' && *c <= '9') || *c == '+' || *c == '-' || *c == '.' || *c == 'e' || *c == 'E'))
      decimal = 0;
  char *end = NULL;
  double d = decimal ? strtod(value, &end) : 0.0;
  if (!decimal || end == value || *end != '\0' || !(d == d) || fabs(d) > 1e300) {
    char msg[256];
    snprintf(msg, sizeof(msg), "value of '%s' must be a number (decimal), got '%s'", key, value);
    error->fix_error(FLERR, fix, msg);
  }
  return d;
}

FixPlateFriction::FixPlateFriction(LAMMPS *lmp, int narg, char **arg) :
  Fix(lmp, narg, arg),
  gamma_(-1.0), lambda_(-1.0), gap_(-1.0), gravity_(9.81), every_(1), sphere_(0),
  id_stress_(NULL), own_stress_(0), stress_(NULL), peratom_(NULL),
  totals_reduced_(0)
{
  char msg[512];
  if (domain->dimension != 2)
    error->fix_error(FLERR, this, "requires dimension 2 (plates normal to z)");

  // A keyword given twice is an error, not "the last one wins": in a generated
  // command line a repeated keyword is a bug that would silently change the physics.
  static const char *keywords[] = {"gamma", "lambda", "gap", "gravity", "stress", "every", "volume"};
  const int nkeywords = (int) (sizeof(keywords) / sizeof(keywords[0]));
  int seen[sizeof(keywords) / sizeof(keywords[0])] = {0};
  int iarg = 3;
  while (iarg < narg) {
    const char *key = arg[iarg];
    int ikey = 0;
    while (ikey < nkeywords && strcmp(key, keywords[ikey]) != 0) ikey++;
    if (ikey == nkeywords) {
      snprintf(msg, sizeof(msg),
               "unknown keyword '%s' (expected gamma, lambda, gap, gravity, stress, every or volume)", key);
      error->fix_error(FLERR, this, msg);
    }
    if (seen[ikey]) {
      snprintf(msg, sizeof(msg), "keyword '%s' given twice", key);
      error->fix_error(FLERR, this, msg);
    }
    seen[ikey] = 1;
    if (iarg + 1 >= narg) {
      snprintf(msg, sizeof(msg), "keyword '%s' needs a value", key);
      error->fix_error(FLERR, this, msg);
    }
    const char *value = arg[iarg + 1];
    if (strcmp(key, "every") == 0) {
      char *end = NULL;
      long n = strtol(value, &end, 10);
      if (end == value || *end != '\0' || n < 1 || n > 1000000) {
        snprintf(msg, sizeof(msg), "'every' must be an integer >= 1, got '%s'", value);
        error->fix_error(FLERR, this, msg);
      }
      every_ = (int) n;
    } else if (strcmp(key, "volume") == 0) {
      if (strcmp(value, "column") == 0) sphere_ = 0;
      else if (strcmp(value, "sphere") == 0) sphere_ = 1;
      else {
        snprintf(msg, sizeof(msg), "'volume' must be column or sphere, got '%s'", value);
        error->fix_error(FLERR, this, msg);
      }
    } else if (strcmp(key, "stress") == 0) {
      delete [] id_stress_;
      id_stress_ = new char[strlen(value) + 1];
      strcpy(id_stress_, value);
    } else {
      double d = parse_number(error, this, key, value);
      if (strcmp(key, "gamma") == 0) gamma_ = d;
      else if (strcmp(key, "lambda") == 0) lambda_ = d;
      else if (strcmp(key, "gap") == 0) gap_ = d;
      else gravity_ = d;
      if (d < 0.0 || (strcmp(key, "gap") == 0 && d == 0.0)) {
        snprintf(msg, sizeof(msg), "'%s' must be %s, got %s", key,
                 strcmp(key, "gap") == 0 ? "> 0" : ">= 0", value);
        error->fix_error(FLERR, this, msg);
      }
    }
    iarg += 2;
  }
  if (gamma_ < 0.0) error->fix_error(FLERR, this, "missing required keyword 'gamma'");
  if (lambda_ < 0.0) error->fix_error(FLERR, this, "missing required keyword 'lambda'");
  if (gap_ < 0.0) error->fix_error(FLERR, this, "missing required keyword 'gap'");

  if (!atom->radius_flag || !atom->rmass_flag)
    error->fix_error(FLERR, this, "requires atom attributes radius and rmass (atom_style sphere)");

  // Our own compute of the pair (contact) part of the per-atom stress, unless
  // the user named one: kinetic terms are not a stress carried by contacts.
  if (id_stress_ == NULL) {
    const char *suffix = "_stress";
    id_stress_ = new char[strlen(id) + strlen(suffix) + 1];
    strcpy(id_stress_, id);
    strcat(id_stress_, suffix);
    char *carg[4];
    carg[0] = id_stress_;
    carg[1] = (char *) "all";
    carg[2] = (char *) "stress/atom";
    carg[3] = (char *) "pair";
    modify->add_compute(4, carg);
    own_stress_ = 1;
  }

  scalar_flag = 1;          // number of sliding grains
  vector_flag = 1;
  size_vector = 4;          // sliding, stuck, sum |F_fric|, sum bound
  global_freq = 1;
  extscalar = 1;
  extvector = 1;
  peratom_flag = 1;
  size_peratom_cols = NCOLS;
  peratom_freq = 1;

  for (int k = 0; k < 4; k++) totals_[k] = totals_all_[k] = 0.0;

  grow_arrays(atom->nmax);
  atom->add_callback(0);
  for (int i = 0; i < atom->nmax; i++)
    for (int k = 0; k < NCOLS; k++) peratom_[i][k] = 0.0;
}

/* ---------------------------------------------------------------------- */

FixPlateFriction::~FixPlateFriction()
{
  atom->delete_callback(id, 0);
  memory->destroy(peratom_);
  if (own_stress_ && modify->find_compute(id_stress_) >= 0)
    modify->delete_compute(id_stress_);
  delete [] id_stress_;
}

/* ---------------------------------------------------------------------- */

int FixPlateFriction::setmask()
{
  int mask = 0;
  mask |= POST_FORCE;
  return mask;
}

/* ---------------------------------------------------------------------- */

void FixPlateFriction::init()
{
  char msg[512];
  int icompute = modify->find_compute(id_stress_);
  if (icompute < 0) {
    snprintf(msg, sizeof(msg), "stress compute '%s' does not exist", id_stress_);
    error->fix_error(FLERR, this, msg);
  }
  stress_ = modify->compute[icompute];
  if (strcmp(stress_->style, "stress/atom") != 0) {
    snprintf(msg, sizeof(msg), "compute '%s' must be of style stress/atom, not %s",
             id_stress_, stress_->style);
    error->fix_error(FLERR, this, msg);
  }

  // The bound applies to the sum of all other in-plane forces, so this fix
  // must run after every fix that adds force. enforce2d only clears z.
  int me = modify->my_index(this);
  for (int k = me + 1; k < modify->nfix; k++) {
    Fix *other = modify->fix[k];
    if ((modify->fmask[k] & POST_FORCE) && strcmp(other->style, "enforce2d") != 0) {
      snprintf(msg, sizeof(msg),
               "must be the last fix that adds forces, but fix '%s' (style %s) is defined "
               "after it; define fix plate_friction after it", other->id, other->style);
      error->fix_error(FLERR, this, msg);
    }
  }

  // the setup() force computation of this run needs the per-atom virial
  request_virial_on(update->ntimestep);
}

/* ---------------------------------------------------------------------- */

void FixPlateFriction::request_virial_on(bigint step)
{
  // Pair styles tally the per-atom virial only on steps a compute asked for. This
  // tally is the main cost of the fix, hence keyword every: ask for the next step
  // on which the stress is refreshed.
  if (step % every_) step += every_ - step % every_;
  stress_->addstep(step);
}

/* ---------------------------------------------------------------------- */

void FixPlateFriction::setup(int /*vflag*/)
{
  apply(0.5 * update->dt, 1);
  request_virial_on(update->ntimestep + 1);
}

/* ---------------------------------------------------------------------- */

void FixPlateFriction::post_force(int /*vflag*/)
{
  apply(update->dt, update->ntimestep % every_ == 0);
  request_virial_on(update->ntimestep + 1);
}

/* ---------------------------------------------------------------------- */

void FixPlateFriction::apply(double dt_kick, int fresh_stress)
{
  double **s = NULL;
  if (fresh_stress) {
    if (stress_->invoked_peratom != update->ntimestep) stress_->compute_peratom();
    s = stress_->array_atom;
  }

  double **v = atom->v;
  double **f = atom->f;
  double *radius = atom->radius;
  double *rmass = atom->rmass;
  int *mask = atom->mask;
  const int nlocal = atom->nlocal;
  const double inv_dt = 1.0 / dt_kick;

  for (int k = 0; k < 4; k++) totals_[k] = 0.0;
  totals_reduced_ = 0;

  for (int i = 0; i < nlocal; i++) {
    double *out = peratom_[i];
    if (!(mask[i] & groupbit)) {
      for (int k = 0; k < NCOLS; k++) out[k] = 0.0;
      continue;
    }
    const double r = radius[i];
    const double m = rmass[i];

    // eq. (5)-(6): stress x volume of the contacts; only compression loads the plates.
    // Between refreshes (keyword every) the last value, kept in the per-atom output
    // that migrates with the atom, is used.
    const double vol = sphere_ ? 4.0 / 3.0 * M_PI * r * r * r : M_PI * r * r * gap_;   // V_a, eq. (5)
    double svol;
    if (s) {
      svol = -0.5 * (s[i][0] + s[i][1]);
      if (svol < 0.0) svol = 0.0;
    } else {
      svol = out[COL_PPAR] * vol;
    }
    // P_par times the column's plate area pi r^2 (for a column: S / d)
    const double stress_force = sphere_ ? svol * 0.75 / r : svol / gap_;
    const double bound = gamma_ * (lambda_ * stress_force + m * gravity_);   // eq. (1)

    // force that brings the grain to rest at the next half step
    const double sx = f[i][0] + m * v[i][0] * inv_dt;
    const double sy = f[i][1] + m * v[i][1] * inv_dt;
    const double sn = sqrt(sx * sx + sy * sy);

    double ffx, ffy, sliding;
    if (sn <= bound) {
      // static: the grain is (brought) at rest. Setting v = 0 and the net in-plane
      // force to 0 is what v(n+1/2) = 0 means, without the round-off residue that
      // v + dt (F_o + F_fric)/m would leave (a denormal of either sign).
      ffx = -sx;
      ffy = -sy;
      f[i][0] = 0.0;
      f[i][1] = 0.0;
      v[i][0] = 0.0;
      v[i][1] = 0.0;
      sliding = 0.0;
    } else {                           // sliding: full bound against the trial velocity
      ffx = -bound * sx / sn;
      ffy = -bound * sy / sn;
      f[i][0] += ffx;
      f[i][1] += ffy;
      sliding = 1.0;
    }

    out[COL_PPAR] = svol / vol;
    out[COL_FX] = ffx;
    out[COL_FY] = ffy;
    out[COL_BOUND] = bound;
    out[COL_SLIDING] = sliding;
    totals_[sliding > 0.0 ? TOT_SLIDING : TOT_STUCK] += 1.0;
    totals_[TOT_FRICTION] += sqrt(ffx * ffx + ffy * ffy);
    totals_[TOT_BOUND] += bound;
  }
}

/* ---------------------------------------------------------------------- */

double FixPlateFriction::compute_scalar()
{
  return compute_vector(TOT_SLIDING);
}

double FixPlateFriction::compute_vector(int n)
{
  if (!totals_reduced_) {
    MPI_Allreduce(totals_, totals_all_, 4, MPI_DOUBLE, MPI_SUM, world);
    totals_reduced_ = 1;
  }
  return totals_all_[n];
}

/* ---------------------------------------------------------------------- */

double FixPlateFriction::memory_usage()
{
  return (double) atom->nmax * NCOLS * sizeof(double);
}

void FixPlateFriction::grow_arrays(int nmax)
{
  memory->grow(peratom_, nmax, NCOLS, "plate_friction:peratom");
  array_atom = peratom_;
}

void FixPlateFriction::copy_arrays(int i, int j, int /*delflag*/)
{
  for (int k = 0; k < NCOLS; k++) peratom_[j][k] = peratom_[i][k];
}

int FixPlateFriction::pack_exchange(int i, double *buf)
{
  for (int k = 0; k < NCOLS; k++) buf[k] = peratom_[i][k];
  return NCOLS;
}

int FixPlateFriction::unpack_exchange(int nlocal, double *buf)
{
  for (int k = 0; k < NCOLS; k++) peratom_[nlocal][k] = buf[k];
  return NCOLS;
}
