/* ----------------------------------------------------------------------
   fix plate_friction for LAMMPS (heleshaw project) -- see fix_plate_friction.h
   beside this file and ../doc/fix_plate_friction.txt.

   The physics, the stress protocol and the time stepping are those of the
   LIGGGHTS fix, explained in the header comment of ../fix_plate_friction.cpp;
   the per-grain loop is ../plate_friction_law.h, shared by both. In short,
   per grain i of the group:

     S_i     = -(s_xx + s_yy)/2    pair part of the per-atom stress x volume
                                   (compute stress/atom NULL pair), >= 0
     P_par_i = S_i / V_i           V_i = pi r_i^2 d (volume column, default)
                                   or (4/3) pi r_i^3 (volume sphere)
     B_i     = gamma (lambda P_par_i + m_i g / (pi r_i^2)) pi r_i^2   eq. (1)

   and the friction is applied implicitly in the half-step velocity of velocity
   Verlet (stick: v = 0 and net in-plane force 0; slide: -B w/|w| against the
   trial velocity w = v + dt F_o/m), with dt/2 in setup().

   What is LAMMPS's here: the compute stress/atom takes a temperature ID
   (NULL: none, the pair part only), the fix is registered by the plugin
   library's heleshaw_lammps_register_fixes() (Modify::fix_map is public in
   LAMMPS), and messages go through Error::all with the prefix LIGGGHTS's
   Error::fix_error prints. Keyword 'stress own' is LIGGGHTS's only.
------------------------------------------------------------------------- */

#include "fix_plate_friction.h"

#include "atom.h"
#include "compute.h"
#include "domain.h"
#include "error.h"
#include "force.h"
#include "pair.h"
#include "memory.h"
#include "modify.h"
#include "update.h"

#include <cstdio>
#include <cstring>
#include <string>

using namespace LAMMPS_NS;
using namespace FixConst;

// per-atom output columns COL_*, NCOLS, global vector entries TOT_*: plate_friction_law.h
using heleshaw::NCOLS;
using heleshaw::NTOTALS;
using heleshaw::TOT_SLIDING;

/* ----------------------------------------------------------------------
   messages: "Fix plate_friction (id ID): text", as LIGGGHTS's fix_error
   prints them (only the std::string overload of Error::all: see
   compat/fmt/format.h)
------------------------------------------------------------------------- */

void FixPlateFriction::fix_error(const char *file, int line, const std::string &text)
{
  error->all(file, line, std::string("Fix ") + style + " (id " + id + "): " + text);
}

/* ----------------------------------------------------------------------
   keyword parsing helpers (each stops with a message naming the keyword)
------------------------------------------------------------------------- */

/* The value of the keyword at arg[iarg]; a keyword given twice is an error, not
   "the last one wins": in a generated command line a repeated keyword is a bug that
   would silently change the physics. */
const char *FixPlateFriction::keyword_value(int narg, char **arg, int iarg, int &given)
{
  char msg[256];
  if (given) {
    snprintf(msg, sizeof(msg), "keyword '%s' given twice", arg[iarg]);
    fix_error(FLERR, msg);
  }
  given = 1;
  if (iarg + 1 >= narg) {
    snprintf(msg, sizeof(msg), "keyword '%s' needs a value", arg[iarg]);
    fix_error(FLERR, msg);
  }
  return arg[iarg + 1];
}

/* A keyword's number, strictly (heleshaw::parse_decimal: a finite decimal
   floating-point literal, no hexadecimal, inf or nan). */
double FixPlateFriction::parse_number(const char *key, const char *value)
{
  double d;
  if (!heleshaw::parse_decimal(value, &d)) {
    char msg[256];
    snprintf(msg, sizeof(msg), "value of '%s' must be a number (decimal), got '%s'", key, value);
    fix_error(FLERR, msg);
  }
  return d;
}

double FixPlateFriction::parse_nonnegative(const char *key, const char *value)
{
  const double d = parse_number(key, value);
  if (d < 0.0) {
    char msg[256];
    snprintf(msg, sizeof(msg), "'%s' must be >= 0, got %s", key, value);
    fix_error(FLERR, msg);
  }
  return d;
}

/* ---------------------------------------------------------------------- */

FixPlateFriction::FixPlateFriction(LAMMPS *lmp, int narg, char **arg) :
    Fix(lmp, narg, arg), gravity_given_(0), every_(1), id_stress_(nullptr), own_stress_(0),
    stress_(nullptr), peratom_(nullptr), totals_reduced_(0)
{
  char msg[512];
  law_.gamma = law_.lambda = law_.gap = -1.0;
  law_.gravity = 9.81;
  law_.sphere = 0;
  if (domain->dimension != 2) fix_error(FLERR, "requires dimension 2 (plates normal to z)");

  // keyword/value pairs: one if/else-if chain, an unknown keyword at its end
  int given_gamma = 0, given_lambda = 0, given_gap = 0, given_stress = 0, given_every = 0,
      given_volume = 0;
  int iarg = 3;
  while (iarg < narg) {
    const char *key = arg[iarg];
    if (strcmp(key, "gamma") == 0) {
      law_.gamma = parse_nonnegative(key, keyword_value(narg, arg, iarg, given_gamma));
    } else if (strcmp(key, "lambda") == 0) {
      law_.lambda = parse_nonnegative(key, keyword_value(narg, arg, iarg, given_lambda));
    } else if (strcmp(key, "gap") == 0) {
      const char *value = keyword_value(narg, arg, iarg, given_gap);
      law_.gap = parse_number(key, value);
      if (!(law_.gap > 0.0)) {
        snprintf(msg, sizeof(msg), "'gap' must be > 0, got %s", value);
        fix_error(FLERR, msg);
      }
    } else if (strcmp(key, "gravity") == 0) {
      law_.gravity = parse_nonnegative(key, keyword_value(narg, arg, iarg, gravity_given_));
    } else if (strcmp(key, "stress") == 0) {
      const char *value = keyword_value(narg, arg, iarg, given_stress);
      if (strcmp(value, "own") == 0)
        fix_error(FLERR,
                  "'stress own' is implemented for LIGGGHTS's pair gran hooke/stiffness only; "
                  "with LAMMPS leave out keyword stress or name a compute stress/atom");
      delete[] id_stress_;
      id_stress_ = utils::strdup(value);
    } else if (strcmp(key, "every") == 0) {
      const char *value = keyword_value(narg, arg, iarg, given_every);
      if (!heleshaw::parse_every(value, &every_)) {
        snprintf(msg, sizeof(msg), "'every' must be an integer >= 1, got '%s'", value);
        fix_error(FLERR, msg);
      }
    } else if (strcmp(key, "volume") == 0) {
      const char *value = keyword_value(narg, arg, iarg, given_volume);
      if (strcmp(value, "column") == 0)
        law_.sphere = 0;
      else if (strcmp(value, "sphere") == 0)
        law_.sphere = 1;
      else {
        snprintf(msg, sizeof(msg), "'volume' must be column or sphere, got '%s'", value);
        fix_error(FLERR, msg);
      }
    } else {
      snprintf(msg, sizeof(msg),
               "unknown keyword '%s' (expected gamma, lambda, gap, gravity, stress, every or volume)",
               key);
      fix_error(FLERR, msg);
    }
    iarg += 2;
  }
  if (law_.gamma < 0.0) fix_error(FLERR, "missing required keyword 'gamma'");
  if (law_.lambda < 0.0) fix_error(FLERR, "missing required keyword 'lambda'");
  if (law_.gap < 0.0) fix_error(FLERR, "missing required keyword 'gap'");

  if (!atom->radius_flag || !atom->rmass_flag)
    fix_error(FLERR, "requires atom attributes radius and rmass (atom_style sphere)");

  // Our own compute of the pair (contact) part of the per-atom stress, unless the user
  // named one: kinetic terms are not a stress carried by contacts. LAMMPS's compute
  // stress/atom takes a temperature compute first: NULL, none.
  if (id_stress_ == nullptr) {
    id_stress_ = utils::strdup(std::string(id) + "_stress");
    modify->add_compute(std::string(id_stress_) + " all stress/atom NULL pair");
    own_stress_ = 1;
  }

  scalar_flag = 1;    // number of sliding grains
  vector_flag = 1;
  size_vector = NTOTALS;    // sliding, stuck, sum |F_fric|, sum bound
  global_freq = 1;
  extscalar = 1;
  extvector = 1;
  peratom_flag = 1;
  size_peratom_cols = NCOLS;
  peratom_freq = 1;
  maxexchange = NCOLS;      // values per atom in pack_exchange (Comm's buffer size)
  create_attribute = 1;     // set_arrays() for atoms created during a run

  for (int k = 0; k < NTOTALS; k++) totals_[k] = totals_all_[k] = 0.0;

  grow_arrays(atom->nmax);
  atom->add_callback(Atom::GROW);
  for (int i = 0; i < atom->nmax; i++)
    for (int k = 0; k < NCOLS; k++) peratom_[i][k] = 0.0;
}

/* ---------------------------------------------------------------------- */

FixPlateFriction::~FixPlateFriction()
{
  atom->delete_callback(id, Atom::GROW);
  memory->destroy(peratom_);
  if (own_stress_ && id_stress_ && modify->find_compute(id_stress_) >= 0)
    modify->delete_compute(id_stress_);
  delete[] id_stress_;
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
    fix_error(FLERR, msg);
  }
  stress_ = modify->compute[icompute];
  if (strcmp(stress_->style, "stress/atom") != 0) {
    snprintf(msg, sizeof(msg), "compute '%s' must be of style stress/atom, not %s", id_stress_,
             stress_->style);
    fix_error(FLERR, msg);
  }

  // The bound applies to the sum of all other in-plane forces, so this fix
  // must run after every fix that adds force. enforce2d only clears z.
  int me = -1;
  for (int k = 0; k < modify->nfix; k++)
    if (modify->fix[k] == this) me = k;
  for (int k = me + 1; k < modify->nfix; k++) {
    Fix *other = modify->fix[k];
    if ((modify->fmask[k] & POST_FORCE) && strcmp(other->style, "enforce2d") != 0) {
      snprintf(msg, sizeof(msg),
               "must be the last fix that adds forces, but fix '%s' (style %s) is defined "
               "after it; define fix plate_friction after it",
               other->id, other->style);
      fix_error(FLERR, msg);
    }
  }

  // The default gravity is in m/s^2: with other units the weight term m g of the bound
  // would be wrong by the unit conversion, silently. Give it in the units of the run.
  if (!gravity_given_ && strcmp(update->unit_style, "si") != 0) {
    snprintf(msg, sizeof(msg),
             "the default gravity 9.81 is in m/s^2 (units si), but the units "
             "are '%s': give keyword gravity in length/time^2 of these units",
             update->unit_style);
    fix_error(FLERR, msg);
  }

  // The setup() force computation of this run needs the per-atom virial on this step:
  // Modify::init() asks for it itself (addstep_compute_all(ntimestep) once the fixes'
  // init() have run, for every compute that stores the steps it is called on).
}

/* ---------------------------------------------------------------------- */

heleshaw::StressSource FixPlateFriction::refresh_stress()
{
  // LAMMPS's protocol for a compute that a fix invokes (as fix ave/atom does): clear
  // the computes' invoked flags, invoke it unless invoked already, then ask for the
  // next step on which it is needed. Pair styles tally the per-atom virial only on
  // steps a compute asked for (compute stress/atom stops with "Per-atom virial was not
  // tallied on needed timestep" otherwise); the next step asked for is the next one
  // with a fresh stress (keyword every).
  bigint next = update->ntimestep + 1;
  if (next % every_) next += every_ - next % every_;
  if (pair_virial_direct()) {
    stress_->addstep(next);         // the pair style tallies again on that step
    return heleshaw::pair_virial_rows(force->pair->vatom, -force->nktv2p);
  }
  modify->clearstep_compute();
  if (!(stress_->invoked_flag & Compute::INVOKED_PERATOM)) {
    stress_->compute_peratom();
    stress_->invoked_flag |= Compute::INVOKED_PERATOM;
  }
  modify->addstep_compute(next);
  return heleshaw::stress_rows(stress_->array_atom, stress_->size_peratom_cols);
}

/* ----------------------------------------------------------------------
   As in the LIGGGHTS fix: the fix's own compute stress/atom (group all, NULL
   pair) with newton off gives the owned atoms the pair style's per-atom virial
   tally times -nktv2p (cleared columns, + vatom, no reverse communication, the
   scaling); the loop reads xx and yy from Pair::vatom directly with the same
   operations (the same bits; heleshaw::pair_virial_rows), which skips the
   compute's passes over six columns of every atom and any copy. Anything else
   goes through the compute. Whether it is taken.
------------------------------------------------------------------------- */

bool FixPlateFriction::pair_virial_direct()
{
  Pair *pair = force->pair;
  if (!own_stress_ || force->newton || !pair || !pair->compute_flag || !pair->vatom) return false;
  return update->vflag_atom == update->ntimestep && pair->vflag_atom;
}

/* ---------------------------------------------------------------------- */

void FixPlateFriction::setup(int /*vflag*/)
{
  apply(0.5 * update->dt, refresh_stress());
}

/* ---------------------------------------------------------------------- */

void FixPlateFriction::post_force(int /*vflag*/)
{
  apply(update->dt, update->ntimestep % every_ == 0 ? refresh_stress() : heleshaw::no_fresh_stress());
}

/* ----------------------------------------------------------------------
   s: where the per-atom pair stress x volume comes from (the pair style's vatom or
   the compute stress/atom), none between refreshes (keyword every): see
   heleshaw::StressSource
------------------------------------------------------------------------- */

void FixPlateFriction::apply(double dt_kick, const heleshaw::StressSource &s)
{
  totals_reduced_ = 0;
  heleshaw::plate_friction_apply(atom->v, atom->f, atom->radius, atom->rmass, atom->mask, groupbit,
                                 atom->nlocal, s, peratom_, law_, dt_kick);
}

/* ---------------------------------------------------------------------- */

double FixPlateFriction::compute_scalar()
{
  return compute_vector(TOT_SLIDING);
}

double FixPlateFriction::compute_vector(int n)
{
  if (!totals_reduced_) {
    // the sums of the last step, from its per-atom output (not paid for on every step)
    heleshaw::plate_friction_totals(peratom_, atom->mask, groupbit, atom->nlocal, totals_);
    MPI_Allreduce(totals_, totals_all_, NTOTALS, MPI_DOUBLE, MPI_SUM, world);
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

void FixPlateFriction::set_arrays(int i)
{
  for (int k = 0; k < NCOLS; k++) peratom_[i][k] = 0.0;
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
