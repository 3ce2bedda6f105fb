/* ----------------------------------------------------------------------
   fix plate_friction (heleshaw project) -- see fix_plate_friction.h and
   doc/fix_plate_friction.txt.

   Per grain i, with the in-plane stress of eq. (5)-(6) of the paper
   (Eriksen et al., air injection in a radial Hele-Shaw cell):

     S_i     = -(s_xx + s_yy)/2        pair (contact) part of the per-atom
                                       stress x volume, >= 0 when the grain
                                       is compressed: s_aa = -sum_j (1/2)
                                       r_ij,a F_ij,a over the grain's contacts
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

   Stress. By default (no keyword stress) the fix creates its own compute
   stress/atom with keyword pair (ID: fix-ID_stress) and asks for the per-atom
   virial on every step with a fresh stress (keyword every): the pair style
   then tallies it in its force loop (Pair::ev_tally_xyz). With keyword
   stress ID the named compute stress/atom is used instead. Either works with
   any pair style. With pair_style gran/heleshaw (pair_gran_heleshaw.cpp, the
   project's layer script) running its own loop, the default reads the xx, yy
   sums that loop tallies on every step instead (pair_stress_): the same bits,
   no per-atom virial.

   With keyword 'stress own' (so a user compute cannot be called 'own') the
   fix accumulates s_xx and s_yy itself instead, in one pass over the
   granular pair style's neighbour list (a copy of it: requested in init(),
   no extra build), re-evaluating the contact force of pair_style gran model
   hooke/stiffness tangential no_history as LIGGGHTS does
   (normal_model_hooke_stiffness.h, tangential_model_no_history.h,
   surface_model_default.h, pair_gran_base.h):

     F_n = k_n delta_n - gamma_n m_eff v_n,   delta_n = r_i + r_j - |r_ij|
     F_t = -g v_t,r, g = min(gamma_t m_eff, mu |F_n| / |v_t,r|)   (0 if gamma_t = 0)
     F_ij = F_n e_n + F_t,  s_aa,i += -(1/2) r_ij,a F_ij,a  for i and j

   (k_n, gamma_n, gamma_t, mu from the fix property/global kn, gamman, gammat,
   coefficientFriction; m_eff as the pair style: frozen and rigid bodies
   included), with the same operations in the same order as the pair style's
   per-atom virial tally followed by compute stress/atom, so that both give
   the same bits (tests/integration/test_fix_own_virial.py): an independent
   check of the compute's numbers. With newton pair on, the ghost atoms' sums
   go back to their owners by reverse communication. With 'stress own',
   another contact model (or cohesion, rolling friction, a hybrid pair style)
   is an error in init(); model settings that change the force law but
   cannot be queried (absolute_damping, limitForce, tangential_damping off)
   are not supported. Cost (bench/bench_plate_friction.py, 40 000 grains in
   contact, every 1, gamma 0 so that every run follows plain LIGGGHTS's steps,
   CPU time, median of 9 rounds): plain LIGGGHTS 1.00, the friction loop alone
   (no stress refresh) 1.06-1.08 (1.11 before the loop took two atoms per packed
   division and square root, read flat arrays and left its totals until they are
   asked for: heleshaw::plate_friction_apply), the default 1.17 (1.23-1.24 before;
   1.33 before it read Pair::vatom directly, see pair_virial_direct), 'stress own'
   1.39 -- the own pass is a second walk through the neighbour list and costs
   more than the tally inside the pair style's walk, and it supports one contact
   model only: which is why it is not the default. Of the default's 0.17, about
   0.10 is the pair style's own per-atom virial (Pair::ev_setup clearing six
   columns, Pair::ev_tally_xyz on every contact), which only a pair style of our
   own could avoid. Keyword every makes the fix cheaper still.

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
#include "neighbor.h"
#include "neigh_list.h"
#include "neigh_request.h"
#include "pair_gran.h"
#include "fix_property_global.h"
#include "pair_gran_heleshaw.h"
#include "gran_contact_params.h"

using namespace LAMMPS_NS;
using namespace FixConst;

// per-atom output columns COL_*, NCOLS, global vector entries TOT_*: plate_friction_law.h
using heleshaw::NCOLS;
using heleshaw::NTOTALS;
using heleshaw::TOT_SLIDING;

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
    error->fix_error(FLERR, this, msg);
  }
  given = 1;
  if (iarg + 1 >= narg) {
    snprintf(msg, sizeof(msg), "keyword '%s' needs a value", arg[iarg]);
    error->fix_error(FLERR, this, msg);
  }
  return arg[iarg + 1];
}

/* A keyword's number, strictly (heleshaw::parse_decimal: a finite decimal
   floating-point literal, no hexadecimal, inf or nan); LAMMPS's own
   Force::numeric() checks the same character set, but stops with a message
   that does not name the fix or the keyword. */
double FixPlateFriction::parse_number(const char *key, const char *value)
{
  double d;
  if (!heleshaw::parse_decimal(value, &d)) {
    char msg[256];
    snprintf(msg, sizeof(msg), "value of '%s' must be a number (decimal), got '%s'", key, value);
    error->fix_error(FLERR, this, msg);
  }
  return d;
}

double FixPlateFriction::parse_nonnegative(const char *key, const char *value)
{
  const double d = parse_number(key, value);
  if (d < 0.0) {
    char msg[256];
    snprintf(msg, sizeof(msg), "'%s' must be >= 0, got %s", key, value);
    error->fix_error(FLERR, this, msg);
  }
  return d;
}

/* ---------------------------------------------------------------------- */

FixPlateFriction::FixPlateFriction(LAMMPS *lmp, int narg, char **arg) :
  Fix(lmp, narg, arg),
  gravity_given_(0), every_(1),
  id_stress_(NULL), own_stress_(0), own_virial_(0), stress_(NULL),
  list_(NULL), pair_(NULL), pair_stress_(NULL), virial_(NULL), nmax_virial_(0),
  ntypes_(0), kn_(NULL), gamman_(NULL), gammat_(NULL), xmu_(NULL), tangential_(0), uniform_(0),
  peratom_(NULL), totals_reduced_(0)
{
  char msg[512];
  law_.gamma = law_.lambda = law_.gap = -1.0;
  law_.gravity = 9.81;
  law_.sphere = 0;
  if (domain->dimension != 2)
    error->fix_error(FLERR, this, "requires dimension 2 (plates normal to z)");

  // keyword/value pairs: one if/else-if chain, an unknown keyword at its end
  int given_gamma = 0, given_lambda = 0, given_gap = 0, given_stress = 0, given_every = 0, given_volume = 0;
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
        error->fix_error(FLERR, this, msg);
      }
    } else if (strcmp(key, "gravity") == 0) {
      law_.gravity = parse_nonnegative(key, keyword_value(narg, arg, iarg, gravity_given_));
    } else if (strcmp(key, "stress") == 0) {
      const char *value = keyword_value(narg, arg, iarg, given_stress);
      if (strcmp(value, "own") == 0) {
        own_virial_ = 1;            // the fix's own pass (compute_own_virial)
      } else {
        id_stress_ = new char[strlen(value) + 1];
        strcpy(id_stress_, value);
      }
    } else if (strcmp(key, "every") == 0) {
      const char *value = keyword_value(narg, arg, iarg, given_every);
      if (!heleshaw::parse_every(value, &every_)) {
        snprintf(msg, sizeof(msg), "'every' must be an integer >= 1, got '%s'", value);
        error->fix_error(FLERR, this, msg);
      }
    } else if (strcmp(key, "volume") == 0) {
      const char *value = keyword_value(narg, arg, iarg, given_volume);
      if (strcmp(value, "column") == 0) law_.sphere = 0;
      else if (strcmp(value, "sphere") == 0) law_.sphere = 1;
      else {
        snprintf(msg, sizeof(msg), "'volume' must be column or sphere, got '%s'", value);
        error->fix_error(FLERR, this, msg);
      }
    } else {
      snprintf(msg, sizeof(msg),
               "unknown keyword '%s' (expected gamma, lambda, gap, gravity, stress, every or volume)", key);
      error->fix_error(FLERR, this, msg);
    }
    iarg += 2;
  }
  if (law_.gamma < 0.0) error->fix_error(FLERR, this, "missing required keyword 'gamma'");
  if (law_.lambda < 0.0) error->fix_error(FLERR, this, "missing required keyword 'lambda'");
  if (law_.gap < 0.0) error->fix_error(FLERR, this, "missing required keyword 'gap'");

  if (!atom->radius_flag || !atom->rmass_flag)
    error->fix_error(FLERR, this, "requires atom attributes radius and rmass (atom_style sphere)");

  // Our own compute of the pair (contact) part of the per-atom stress, unless
  // the user named one or chose 'stress own': kinetic terms are not a stress
  // carried by contacts.
  if (id_stress_ == NULL && !own_virial_) {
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
  // 'stress own': the pair part accumulated by this fix (compute_own_virial);
  // ghost sums go to their owners (newton pair on): 2 values.
  if (own_virial_) comm_reverse = 2;

  scalar_flag = 1;          // number of sliding grains
  vector_flag = 1;
  size_vector = 4;          // sliding, stuck, sum |F_fric|, sum bound
  global_freq = 1;
  extscalar = 1;
  extvector = 1;
  peratom_flag = 1;
  size_peratom_cols = NCOLS;
  peratom_freq = 1;

  for (int k = 0; k < NTOTALS; k++) totals_[k] = totals_all_[k] = 0.0;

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
  memory->destroy(virial_);
  delete [] kn_;
  delete [] gamman_;
  delete [] gammat_;
  delete [] xmu_;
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
  pair_stress_ = NULL;
  if (!own_virial_) {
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
    // our compute and pair_style gran/heleshaw with its own loop (decided in the pair's
    // init_style, which runs before the fixes' init): the contact stress it tallies on
    // every step, without the per-atom virial (pair_gran_heleshaw.cpp)
    if (own_stress_) {
      pair_stress_ = dynamic_cast<PairGranHeleshaw *>(force->pair);
      if (pair_stress_ && !pair_stress_->fast()) pair_stress_ = NULL;
    }
  } else {
    stress_ = NULL;
    init_own_virial();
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

  // The default gravity is in m/s^2: with other units the weight term m g of the bound
  // would be wrong by the unit conversion, silently. Give it in the units of the run.
  if (!gravity_given_ && strcmp(update->unit_style, "si") != 0) {
    snprintf(msg, sizeof(msg), "the default gravity 9.81 is in m/s^2 (units si), but the units "
             "are '%s': give keyword gravity in length/time^2 of these units", update->unit_style);
    error->fix_error(FLERR, this, msg);
  }

  // The setup() force computation of this run needs the per-atom virial on this step:
  // Modify::init() asks for it itself (addstep_compute_all(ntimestep) once the fixes'
  // init() have run, for every compute that stores the steps it is called on).
}

/* ----------------------------------------------------------------------
   stress own: check the contact model, read its parameters, ask for a list
------------------------------------------------------------------------- */

void FixPlateFriction::init_own_virial()
{
  // The force law of compute_own_virial() is that of one contact model; with
  // 'stress own' anything else (another model, hybrid pair styles, cohesion, rolling
  // friction, the multicontact radius correction) would make the stress wrong, so it
  // is an error. The default (compute stress/atom) never comes here.
  PairGran *pg = NULL;
  if (force->pair && force->pair_style &&
      (strcmp(force->pair_style, "gran") == 0 || strcmp(force->pair_style, "gran/heleshaw") == 0))
    pg = dynamic_cast<PairGran *>(force->pair);
  if (!pg || !pg->contact_match("surface", "default") ||
      !pg->contact_match("normal", "hooke/stiffness") ||
      !pg->contact_match("tangential", "no_history") ||
      !pg->contact_match("cohesion", "off") ||
      !pg->contact_match("rolling_friction", "off") || pg->storeSumDelta())
    error->fix_error(FLERR, this,
                     "'stress own' computes the contact stress itself only for pair_style gran "
                     "model hooke/stiffness tangential no_history (no cohesion, no rolling "
                     "friction); for another pair style leave out keyword stress (the fix's "
                     "compute stress/atom) or use keyword 'stress ID' of a compute stress/atom");
  pair_ = pg;

  // per type pair parameters, as the contact model reads them (global_properties.cpp:
  // createKn, createGamman, createGammat, createCoeffFrict; hooke/stiffness refuses
  // coarse graining, so no cg factors)
  const int n = atom->ntypes;
  if (n != ntypes_ || !kn_) {
    delete [] kn_;
    delete [] gamman_;
    delete [] gammat_;
    delete [] xmu_;
    ntypes_ = n;
    const int size = (n + 1) * (n + 1);
    kn_ = new double[size];
    gamman_ = new double[size];
    gammat_ = new double[size];
    xmu_ = new double[size];
  }
  read_pair_property("kn", kn_);
  read_pair_property("gamman", gamman_);
  read_pair_property("gammat", gammat_);
  read_pair_property("coefficientFriction", xmu_);
  tangential_ = 0;
  uniform_ = 1;
  for (int k = 0; k < (n + 1) * (n + 1); k++) {
    kn_[k] /= force->nktv2p;          // as the model: kn /= force->nktv2p
    if (gammat_[k] != 0.0) tangential_ = 1;
  }
  for (int i = 1; i <= n; i++)
    for (int j = 1; j <= n; j++)
      if (kn_[i * (n + 1) + j] != kn_[(n + 1) + 1] || gamman_[i * (n + 1) + j] != gamman_[(n + 1) + 1])
        uniform_ = 0;

  // a perpetual granular list: Neighbor makes it a copy of the pair style's own
  int irequest = neighbor->request((void *) this);
  neighbor->requests[irequest]->half = 0;
  neighbor->requests[irequest]->gran = 1;
  neighbor->requests[irequest]->pair = 0;
  neighbor->requests[irequest]->fix = 1;
  neighbor->requests[irequest]->occasional = 0;
}

void FixPlateFriction::read_pair_property(const char *name, double *table)
{
  const int n = ntypes_;
  for (int k = 0; k < (n + 1) * (n + 1); k++) table[k] = 0.0;
  if (!heleshaw::read_type_pair_table(modify, name, n, table, style)) {
    char msg[256];
    snprintf(msg, sizeof(msg), "needs the contact parameter '%s' (fix property/global %s "
             "peratomtypepair) of model hooke/stiffness for 'stress own'", name, name);
    error->fix_error(FLERR, this, msg);
  }
}

void FixPlateFriction::init_list(int /*id*/, NeighList *ptr)
{
  list_ = ptr;
}

/* ---------------------------------------------------------------------- */

heleshaw::StressSource FixPlateFriction::refresh_stress()
{
  if (!stress_) {
    compute_own_virial();
    return heleshaw::stress_rows(virial_, 2);
  }
  if (pair_stress_) {
    // the pair style's contact virial xx, yy, accumulated as Pair::vatom[i][0..1] is:
    // read with the compute's operations (0.0 + v, * -nktv2p), the bits of the default
    if (pair_stress_->contact_virial_step() != update->ntimestep) {
      char msg[256], step[32];
      snprintf(step, sizeof(step), BIGINT_FORMAT, update->ntimestep);
      snprintf(msg, sizeof(msg), "pair_style gran/heleshaw did not tally the contact stress on step %s (%s)",
               step, "LIGGGHTS's own loop ran: a compute pair/gran/local or stored contact forces");
      error->fix_error(FLERR, this, msg);
    }
    heleshaw::StressSource s = {pair_stress_->contact_virial(), 2, 1, -force->nktv2p};
    return s;
  }
  // LIGGGHTS's protocol for a compute that a fix invokes (as fix ave/atom, ave/time do):
  // clear the computes' invoked flags, invoke it unless invoked already, then ask for the
  // next step on which it is needed. Pair styles tally the per-atom virial only on steps
  // a compute asked for; this tally is most of the cost of the fix, hence keyword every:
  // the next step asked for is the next one with a fresh stress.
  bigint next = update->ntimestep + 1;
  if (next % every_) next += every_ - next % every_;
  if (pair_virial_direct()) {
    stress_->addstep(next);         // the pair style tallies again on that step
    return heleshaw::pair_virial_rows(force->pair->vatom, -force->nktv2p);
  }
  modify->clearstep_compute();
  if (!(stress_->invoked_flag & INVOKED_PERATOM)) {
    stress_->compute_peratom();
    stress_->invoked_flag |= INVOKED_PERATOM;
  }
  modify->addstep_compute(next);
  return heleshaw::stress_rows(stress_->array_atom, stress_->size_peratom_cols);
}

/* ----------------------------------------------------------------------
   The fix's own compute stress/atom (group all, keyword pair) with newton off
   is, for the owned atoms, the pair style's per-atom virial tally times -nktv2p:
   it clears 6 columns of owned atoms, adds the pair's vatom, has nothing to
   reverse-communicate (newton off) and scales 6 columns. The fix reads only xx
   and yy, so its loop takes them straight from Pair::vatom with the same
   operations (0.0 + v, then * -nktv2p: the same bits, signed zeros included;
   heleshaw::pair_virial_rows) and skips the compute's three passes over six
   columns of every owned and ghost atom, and any copy of its own: about half
   the cost of the stress (bench/bench_plate_friction.py). Anything else (a
   user's compute, newton on, a step the pair did not tally) goes through the
   compute, which also reports an untallied step as before. Whether it is taken.
------------------------------------------------------------------------- */

bool FixPlateFriction::pair_virial_direct()
{
  if (!own_stress_ || force->newton || !force->pair || !force->pair->vatom) return false;
  return update->vflag_atom == update->ntimestep && force->pair->vflag_atom;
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
   s: where the per-atom pair stress x volume comes from (heleshaw::StressSource): the
   pair style's vatom, the compute stress/atom or the own pass; none between refreshes
   (keyword every): each grain's last P_par is used. The loop over the
   grains is heleshaw::plate_friction_apply (plate_friction_law.h, shared with the LAMMPS
   fix), the same operations in the same order as when it was written here.
------------------------------------------------------------------------- */

void FixPlateFriction::apply(double dt_kick, const heleshaw::StressSource &s)
{
  totals_reduced_ = 0;
  heleshaw::plate_friction_apply(atom->v, atom->f, atom->radius, atom->rmass, atom->mask, groupbit,
                                 atom->nlocal, s, peratom_, law_, dt_kick);
}

/* ----------------------------------------------------------------------
   stress own: per-atom pair virial (xx, yy) of the contacts in the pair style's list:
   the contact force of hooke/stiffness + tangential no_history re-evaluated
   with the operations of PairGranBase::compute_force(), then tallied as
   Pair::ev_tally_xyz() tallies vatom (1/2 r_ij,a F_ij,a to i and to j), in
   the same order, so that the sums equal those of compute stress/atom to the
   bit. Reads x, v, omega, radius, rmass of owned and ghost atoms: the same
   values the pair style used for this step's forces (post_force and setup
   come right after the force computation; ghost velocities are communicated,
   which pair gran requires). Ghost atoms' sums (newton pair on) go to their
   owners by reverse communication; the owned sums are then multiplied by
   -nktv2p as compute stress/atom does (stress x volume).
------------------------------------------------------------------------- */

void FixPlateFriction::compute_own_virial()
{
  const int nlocal = atom->nlocal;
  const int nall = nlocal + atom->nghost;
  const int newton_pair = force->newton_pair;
  if (atom->nmax > nmax_virial_) {
    memory->destroy(virial_);
    nmax_virial_ = atom->nmax;
    memory->create(virial_, nmax_virial_, 2, "plate_friction:virial");
  }
  if (!list_) error->fix_error(FLERR, this, "internal error: no neighbour list");
  if (nall == 0) return;
  // the per-atom arrays of LAMMPS (memory->create/grow) are contiguous: x[i][k] = x0[3 i + k]
  double *w = virial_[0];
  const int nclear = newton_pair ? nall : nlocal;
  memset(w, 0, 2 * (size_t) nclear * sizeof(double));

  const double *x = atom->x[0];
  const double *v = atom->v[0];
  const double *omega = atom->omega ? atom->omega[0] : NULL;
  const double *radius = atom->radius;
  const double *rmass = atom->rmass;
  const int *type = atom->type;
  const int *mask = atom->mask;
  const int freeze_bit = pair_->freeze_group_bit();
  const double *mass_rigid = pair_->fr_pair() ? pair_->mr_pair() : NULL;
  const int nt = ntypes_ + 1;
  const int tangential = tangential_ && omega;
  // one parameter set for all type pairs (the project's case): no type look-up
  const int uniform = uniform_;
  const double kn_all = kn_[nt + 1];
  const double gamman_all = gamman_[nt + 1];

  const int inum = list_->inum;
  const int *ilist = list_->ilist;
  const int *numneigh = list_->numneigh;
  int **firstneigh = list_->firstneigh;

  for (int ii = 0; ii < inum; ii++) {
    const int i = ilist[ii];
    const double xtmp = x[3 * i];
    const double ytmp = x[3 * i + 1];
    const double ztmp = x[3 * i + 2];
    const double vxi = v[3 * i];
    const double vyi = v[3 * i + 1];
    const double vzi = v[3 * i + 2];
    const double radi = radius[i];
    const int itype = type[i];
    const int *jlist = firstneigh[i];
    const int jnum = numneigh[i];
    // i's sums continue from what earlier atoms' pairs gave it, in list order (as vatom)
    double wxx = w[2 * i];
    double wyy = w[2 * i + 1];

    for (int jj = 0; jj < jnum; jj++) {
      const int j = jlist[jj] & NEIGHMASK;
      const double delx = xtmp - x[3 * j];
      const double dely = ytmp - x[3 * j + 1];
      const double delz = ztmp - x[3 * j + 2];
      const double rsq = delx * delx + dely * dely + delz * delz;
      const double radj = radius[j];
      const double radsum = radi + radj;
      if (!(rsq < radsum * radsum)) continue;

      const double r = sqrt(rsq);
      const double rinv = 1.0 / r;
      const double enx = delx * rinv;
      const double eny = dely * rinv;
      const double enz = delz * rinv;

      const double meff = heleshaw::contact_meff(i, j, rmass, mass_rigid, mask, freeze_bit);

      // surface model default
      const double vr1 = vxi - v[3 * j];
      const double vr2 = vyi - v[3 * j + 1];
      const double vr3 = vzi - v[3 * j + 2];
      const double vn = vr1 * enx + vr2 * eny + vr3 * enz;
      const double deltan = radsum - r;

      // normal model hooke/stiffness (absolute_damping off, limitForce off)
      const int k = uniform ? nt + 1 : itype * nt + type[j];
      const double gamman = meff * (uniform ? gamman_all : gamman_[k]);
      const double Fn_damping = -gamman * vn;
      const double Fn_contact = (uniform ? kn_all : kn_[k]) * deltan;
      const double Fn = Fn_damping + Fn_contact;
      double fx = Fn * enx;
      double fy = Fn * eny;

      // tangential model no_history (tangential_damping on): velocity damping
      // capped by Coulomb; zero when gammat = 0 (the project's frictionless contacts)
      if (tangential && gammat_[itype * nt + type[j]] != 0.0) {
        const int kt = itype * nt + type[j];
        const double vt1 = vr1 - vn * enx;
        const double vt2 = vr2 - vn * eny;
        const double vt3 = vr3 - vn * enz;
        const double cri = radi - 0.5 * deltan;
        const double crj = radj - 0.5 * deltan;
        const double *oi = omega + 3 * i;
        const double *oj = omega + 3 * j;
        const double wr1 = (cri * oi[0] + crj * oj[0]) * rinv;
        const double wr2 = (cri * oi[1] + crj * oj[1]) * rinv;
        const double wr3 = (cri * oi[2] + crj * oj[2]) * rinv;
        const double vtr1 = vt1 - (delz * wr2 - dely * wr3);
        const double vtr2 = vt2 - (delx * wr3 - delz * wr1);
        const double vtr3 = vt3 - (dely * wr1 - delx * wr2);
        const double vrel = sqrt(vtr1 * vtr1 + vtr2 * vtr2 + vtr3 * vtr3);
        const double Ft_friction = xmu_[kt] * fabs(Fn);
        const double gammat = meff * gammat_[kt];
        const double g = Ft_friction < gammat * vrel ? Ft_friction / vrel : gammat;
        fx += -g * vtr1;
        fy += -g * vtr2;
      }

      // Pair::ev_tally_xyz, vatom part: (1/2) del_a f_a to i and to j
      const double hxx = 0.5 * (delx * fx);
      const double hyy = 0.5 * (dely * fy);
      wxx += hxx;
      wyy += hyy;
      if (newton_pair || j < nlocal) {
        w[2 * j] += hxx;
        w[2 * j + 1] += hyy;
      }
    }
    w[2 * i] = wxx;
    w[2 * i + 1] = wyy;
  }

  if (newton_pair) comm->reverse_comm_fix(this);

  // as compute stress/atom: stress[i][k] = vatom[i][k] * (-nktv2p), the same product
  const double nktv2p = -force->nktv2p;
  for (int i = 0; i < nlocal; i++) {
    w[2 * i] *= nktv2p;
    w[2 * i + 1] *= nktv2p;
  }
}

int FixPlateFriction::pack_reverse_comm(int n, int first, double *buf)
{
  int m = 0;
  for (int i = first; i < first + n; i++) {
    buf[m++] = virial_[i][0];
    buf[m++] = virial_[i][1];
  }
  return 2;
}

void FixPlateFriction::unpack_reverse_comm(int n, int *list, double *buf)
{
  int m = 0;
  for (int k = 0; k < n; k++) {
    const int j = list[k];
    virial_[j][0] += buf[m++];
    virial_[j][1] += buf[m++];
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
  return (double) atom->nmax * NCOLS * sizeof(double) + (double) nmax_virial_ * 2 * sizeof(double);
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
