/* ----------------------------------------------------------------------
   pair_style gran/heleshaw (heleshaw project): see pair_gran_heleshaw.h.

   Why. fix plate_friction bounds each grain's friction by its in-plane contact
   stress (eq. 1, 5-6), which it needs on every step. With pair_style gran the
   only source is the per-atom virial: the pair style clears six columns of every
   owned and ghost atom and calls Pair::ev_tally_xyz on every contact, about 0.10
   of a plain LIGGGHTS step (40 000 grains, bench/bench_plate_friction.py), most of
   the fix's cost. This pair style is pair_style gran (PairGranProxy: the same
   settings, contact models, neighbour list, restart data) whose force loop, for
   the project's contact, also adds (1/2) r_ij,a F_ij,a (a = x, y) of each contact
   to two columns of the owned atoms, the operations Pair::ev_tally_xyz does for
   vatom[i][0..1], so that fix plate_friction reads the same bits it reads from
   vatom (tests/integration/test_pair_gran_heleshaw.py) at a fraction of the cost.

   The own loop runs when (init_style, for the whole run)
     - the settings are model hooke/stiffness tangential no_history with no
       keyword that changes the force law (absolute_damping, limitForce, energy
       or dissipation bookkeeping on: LIGGGHTS's loop), surface default, no
       cohesion, no rolling friction, no multicontact radius correction;
     - gammat is 0 for every type pair: the tangential model then adds a force
       and torque of exactly +-0 (gamma = gammat = 0 in tangential_model_no_history.h),
       which the loop leaves out; the project's contacts are frictionless;
     - newton pair off (the project's setting), atom_style sphere with rmass,
       no fix insert/stream/predefined, no coarse graining;
   and on each force computation that LIGGGHTS asks for the contact forces
   (computeflag), no compute pair/gran/local collects contacts, and no fix stores
   contact forces. A model with a contact history is an error (settings()).
   Otherwise LIGGGHTS's own loop (PairGranProxy::compute_force) runs, with
   nothing tallied here; fix plate_friction then falls back to the per-atom
   virial (at init) or stops with a message (a step without the tally).
   The own loop also keeps the deepest overlap of the step as a fraction of the
   smaller diameter, computed as the run's snapshot check computes it from the
   positions (hypot, libm's: the same bits), so that the check needs no search
   over all grains on rank 0 (coupling/run/observe.py).

   The forces are those of PairGranBase::compute_force with normal model
   hooke/stiffness (normal_model_hooke_stiffness.h) and surface model default
   (surface_model_default.h): the same operations in the same order, so the same
   bits:
     r = sqrt(rsq), rinv = 1/r, e_n = del rinv, m_eff = m_i m_j / (m_i + m_j)
       (rigid-body masses, frozen atoms as there),
     v_n = (v_i - v_j) . e_n, delta_n = r_i + r_j - r,
     F_n = -(m_eff gamma_n) v_n + (k_n / nktv2p) delta_n,
     dF_i = 0 + F_n e_n, dF_j = 0 - dF_i, f_i += relax_i dF_i, f_j += relax_j dF_j (j owned),
   and, when a compute or thermo asks for energy or virial on this step, the
   same Pair::ev_tally_xyz call.
------------------------------------------------------------------------- */

#include <math.h>
#include <string.h>
#include "pair_gran_heleshaw.h"
#include "atom.h"
#include "comm.h"
#include "error.h"
#include "force.h"
#include "memory.h"
#include "modify.h"
#include "neigh_list.h"
#include "update.h"
#include "gran_contact_params.h"

using namespace LAMMPS_NS;

PairGranHeleshaw::PairGranHeleshaw(LAMMPS *lmp) :
  PairGranProxy(lmp), plain_settings_(0), fast_(0), slow_reason_("not initialised"), ntypes_(0),
  kn_(NULL), gamman_(NULL), w_(NULL), nmax_w_(0), w_step_(-1), overlap_max_(0.0)
{
}

PairGranHeleshaw::~PairGranHeleshaw()
{
  delete [] kn_;
  delete [] gamman_;
  memory->destroy(w_);
}

/* ----------------------------------------------------------------------
   LIGGGHTS parses the settings (PairGranProxy); here only whether every keyword is
   one whose value leaves the force law of the own loop unchanged.
------------------------------------------------------------------------- */

void PairGranHeleshaw::settings(int narg, char **arg)
{
  PairGranProxy::settings(narg, arg);
  // LIGGGHTS's classes for the contact history (fix contact/history, its neighbour list)
  // find their pair style by the name gran: with a history model (tangential history, ...)
  // LIGGGHTS's own loop crashes under another name
  if (is_history())
    error->all(FLERR, "pair_style gran/heleshaw: this contact model keeps a contact history "
               "(e.g. tangential history), which gran/heleshaw does not support: use pair_style gran");
  // keyword, value pairs; each (keyword, value) the own loop reproduces
  static const char *const plain[][2] = {
    {"model", "hooke/stiffness"}, {"tangential", "no_history"}, {"surface", "default"},
    {"cohesion", "off"}, {"rolling_friction", "off"}, {"tangential_damping", "on"},
    {"tangential_damping", "off"}, {"absolute_damping", "off"}, {"limitForce", "off"},
    {"computeElasticPotential", "off"}, {"computeDissipatedEnergy", "off"}};
  const int nplain = (int) (sizeof(plain) / sizeof(plain[0]));
  int ok = (narg % 2 == 0), model = 0, tangential = 0;
  for (int k = 0; ok && k + 1 < narg; k += 2) {
    int found = 0;
    for (int p = 0; p < nplain && !found; p++)
      found = strcmp(arg[k], plain[p][0]) == 0 && strcmp(arg[k + 1], plain[p][1]) == 0;
    ok = found;
    if (strcmp(arg[k], "model") == 0) model = 1;
    if (strcmp(arg[k], "tangential") == 0) tangential = 1;
  }
  plain_settings_ = ok && model && tangential;
}

/* ---------------------------------------------------------------------- */

void PairGranHeleshaw::init_style()
{
  PairGranProxy::init_style();
  fast_ = 0;
  slow_reason_ = NULL;
  if (!plain_settings_ || !contact_match("surface", "default") || !contact_match("normal", "hooke/stiffness") ||
      !contact_match("tangential", "no_history") || !contact_match("cohesion", "off") ||
      !contact_match("rolling_friction", "off") || storeSumDelta())
    slow_reason_ = "the contact model is not hooke/stiffness tangential no_history with its default settings";
  else if (force->newton_pair)
    slow_reason_ = "newton pair is on";
  else if (!atom->rmass_flag || !atom->sphere_flag)
    slow_reason_ = "atom_style is not sphere";
  else if (force->cg_active())
    slow_reason_ = "coarse graining is on";
  else if (modify->n_fixes_style("insert/stream/predefined") > 0)
    slow_reason_ = "a fix insert/stream/predefined is defined";
  if (slow_reason_) return;

  // kn, gamman and gammat per type pair, read as the model reads them (fix property/global
  // peratomtypepair, global_properties.cpp)
  const int n = atom->ntypes;
  if (n != ntypes_ || !kn_) {
    delete [] kn_;
    delete [] gamman_;
    ntypes_ = n;
    kn_ = new double[(n + 1) * (n + 1)];
    gamman_ = new double[(n + 1) * (n + 1)];
  }
  const char *names[3] = {"kn", "gamman", "gammat"};
  double *gammat = new double[(n + 1) * (n + 1)];
  double *tables[3] = {kn_, gamman_, gammat};
  // (LIGGGHTS's own init has already stopped on a missing kn or gamman; no gammat: 0)
  for (int t = 0; t < 3; t++)
    heleshaw::read_type_pair_table(modify, names[t], n, tables[t], "pair gran/heleshaw");
  int frictionless = 1;
  for (int k = 0; k < (n + 1) * (n + 1); k++)
    if (gammat[k] != 0.0) frictionless = 0;
  delete [] gammat;
  if (!frictionless) {
    slow_reason_ = "gammat is not 0 (a tangential force)";
    return;
  }
  fast_ = 1;
}

/* The conditions that LIGGGHTS's loop checks on every call (see the file's head). */
bool PairGranHeleshaw::per_call_fast()
{
  return fast_ && computeflag() && !cpl() && !storeContactForces() && !storeContactForcesStress() &&
         !store_sum_normal_force() && !listgranhistory;
}

void PairGranHeleshaw::compute_force(int eflag, int vflag, int addflag)
{
  if (per_call_fast()) {
    compute_own(eflag, vflag);
    return;
  }
  PairGranProxy::compute_force(eflag, vflag, addflag);
}

/* ---------------------------------------------------------------------- */

void PairGranHeleshaw::compute_own(int eflag, int vflag)
{
  if (eflag || vflag)
    ev_setup(eflag, vflag);
  else
    evflag = vflag_fdotr = 0;

  const int nlocal = atom->nlocal;
  if (atom->nmax > nmax_w_) {
    memory->destroy(w_);
    nmax_w_ = atom->nmax;
    memory->create(w_, nmax_w_, 2, "pair:heleshaw_contact_virial");
  }
  w_step_ = update->ntimestep;
  if (nlocal > 0) memset(w_[0], 0, 2 * (size_t) nlocal * sizeof(double));

  double **x = atom->x;
  double **v = atom->v;
  double **f = atom->f;
  const double *radius = atom->radius;
  const double *rmass = atom->rmass;
  const int *type = atom->type;
  const int *mask = atom->mask;
  const int freeze_bit = freeze_group_bit();
  const double *mass_rigid = fr_pair() ? mr_pair() : NULL;
  const double nktv2p = force->nktv2p;
  const int nt = ntypes_ + 1;
  double *w = w_[0];
  // the deepest overlap, for the run's check at each snapshot (coupling/run/observe.py):
  // screened with r = sqrt(rsq) and the running maximum, then taken exactly as the
  // snapshot's check takes it from the positions (hypot, libm's), so the same bits
  double ovmax = 0.0;
  const double screen = 1.0 - 1e-9;

  const int inum = list->inum;
  const int *ilist = list->ilist;
  const int *numneigh = list->numneigh;
  int **firstneigh = list->firstneigh;

  for (int ii = 0; ii < inum; ii++) {
    const int i = ilist[ii];
    const double xtmp = x[i][0];
    const double ytmp = x[i][1];
    const double ztmp = x[i][2];
    const double radi = radius[i];
    const int itype = type[i];
    const int *jlist = firstneigh[i];
    const int jnum = numneigh[i];
    const double *vi = v[i];

    for (int jj = 0; jj < jnum; jj++) {
      const int j = jlist[jj] & NEIGHMASK;
      const double delx = xtmp - x[j][0];
      const double dely = ytmp - x[j][1];
      const double delz = ztmp - x[j][2];
      const double rsq = delx * delx + dely * dely + delz * delz;
      const double radsum = radi + radius[j];
      if (!(rsq < radsum * radsum)) continue;

      const double r = sqrt(rsq);
      const double rinv = 1.0 / r;
      const double enx = delx * rinv;
      const double eny = dely * rinv;
      const double enz = delz * rinv;

      const double meff = heleshaw::contact_meff(i, j, rmass, mass_rigid, mask, freeze_bit);

      // surface model default
      const double *vj = v[j];
      const double vr1 = vi[0] - vj[0];
      const double vr2 = vi[1] - vj[1];
      const double vr3 = vi[2] - vj[2];
      const double vn = vr1 * enx + vr2 * eny + vr3 * enz;
      const double deltan = radsum - r;
      {
        const double dmin = 2.0 * (radi < radius[j] ? radi : radius[j]);
        if (deltan > screen * ovmax * dmin) {
          const double frac = (radsum - hypot(delx, dely)) / dmin;
          if (frac > ovmax) ovmax = frac;
        }
      }

      // normal model hooke/stiffness
      const int k = itype * nt + type[j];
      const double gamman = meff * gamman_[k];
      const double kn = kn_[k] / nktv2p;
      const double Fn_damping = -gamman * vn;
      const double Fn_contact = kn * deltan;
      const double Fn = Fn_damping + Fn_contact;
      double dF[3] = {0.0, 0.0, 0.0};
      dF[0] += Fn * enx;
      dF[1] += Fn * eny;
      dF[2] += Fn * enz;

      // PairGranBase::force_update (the torque gets relax x (+-0): left out)
      const double relax_i = relax(i);
      f[i][0] += relax_i * dF[0];
      f[i][1] += relax_i * dF[1];
      f[i][2] += relax_i * dF[2];
      const double hxx = 0.5 * (delx * dF[0]);   // as Pair::ev_tally_xyz: 0.5 * v[0]
      const double hyy = 0.5 * (dely * dF[1]);
      w[2 * i] += hxx;
      w[2 * i + 1] += hyy;
      if (j < nlocal) {
        double dFj[3] = {0.0, 0.0, 0.0};
        dFj[0] += -dF[0];
        dFj[1] += -dF[1];
        dFj[2] += -dF[2];
        const double relax_j = relax(j);
        f[j][0] += relax_j * dFj[0];
        f[j][1] += relax_j * dFj[1];
        f[j][2] += relax_j * dFj[2];
        w[2 * j] += hxx;
        w[2 * j + 1] += hyy;
      }
      if (evflag)
        ev_tally_xyz(i, j, nlocal, 0, 0.0, 0.0, dF[0], dF[1], dF[2], delx, dely, delz);
    }
  }
  overlap_max_ = ovmax;
}

double PairGranHeleshaw::memory_usage()
{
  return Pair::memory_usage() + (double) nmax_w_ * 2 * sizeof(double);
}
