/* ----------------------------------------------------------------------
   pair_style gran/heleshaw (heleshaw project) -- LIGGGHTS's pair_style gran
   (the same syntax, the same contact models, the same forces to the bit) that
   also tallies, in its own walk of the contacts, the in-plane contact stress
   that fix plate_friction needs on every step (eq. 5-6 of the paper), so that
   the pair style need not tally the whole per-atom virial for it.

   pair_style gran/heleshaw model hooke/stiffness tangential no_history [keyword on/off ...]
   pair_coeff * *

   See pair_gran_heleshaw.cpp for when its own loop runs (the frictionless
   hooke/stiffness contact of the project) and doc/fix_plate_friction.txt.
------------------------------------------------------------------------- */

#ifndef HELESHAW_PAIR_GRAN_HELESHAW_H
#define HELESHAW_PAIR_GRAN_HELESHAW_H

#include "liggghts_granular_compat.h"
#include "pair_gran_proxy.h"
#include "lmptype.h"

namespace LAMMPS_NS {

class PairGranHeleshaw : public PairGranProxy {
 public:
  PairGranHeleshaw(class LAMMPS *);
  ~PairGranHeleshaw();
  void settings(int, char **);
  void init_style();
  void compute_force(int eflag, int vflag, int addflag);
  double memory_usage();

  /* For fix plate_friction. fast(): the own loop runs on every step of this run (decided
     in init_style(), before the fixes' init()). contact_virial(): per owned atom i, the xx
     and yy of sum over i's contacts of (1/2) r_ij,a F_ij,a, accumulated as Pair::vatom is
     (the same bits), on step contact_virial_step(). */
  bool fast() const { return fast_ != 0; }
  double **contact_virial() const { return w_; }
  bigint contact_virial_step() const { return w_step_; }
  /* The largest contact overlap of the last own loop (on step contact_virial_step()) as a
     fraction of the smaller diameter of the pair, (r_i + r_j - hypot(dx, dy)) / (2 min(r_i,
     r_j)), over this rank's contacts; 0 without contacts. */
  double max_overlap_fraction() const { return overlap_max_; }
  /* Why the own loop does not run (a static string), NULL when it does. */
  const char *slow_reason() const { return slow_reason_; }

 private:
  int plain_settings_;   // only settings whose force law the own loop reproduces
  int fast_;
  const char *slow_reason_;
  int ntypes_;
  double *kn_, *gamman_;  // per type pair, (ntypes_+1)^2, row-major, as the model reads them
  double **w_;            // contact virial xx, yy of the owned atoms
  int nmax_w_;
  bigint w_step_;
  double overlap_max_;

  bool per_call_fast();
  void compute_own(int eflag, int vflag);
};

}

#endif
