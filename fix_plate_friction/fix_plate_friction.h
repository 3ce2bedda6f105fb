/* ----------------------------------------------------------------------
   fix plate_friction: Janssen/Coulomb friction of the two confining plates
   of a Hele-Shaw cell on a 2D layer of grains (heleshaw project).

   Written in LIGGGHTS's own fix form, so that this .h/.cpp pair (with
   plate_friction_law.h) can be dropped into a LIGGGHTS source tree (src/)
   and compiled in, or built as the heleshaw plugin library against the
   installed headers. The force law (the per-grain loop) is
   plate_friction_law.h, shared with the LAMMPS fix in lammps/.
   Documentation: doc/fix_plate_friction.txt beside this file.
------------------------------------------------------------------------- */

#ifdef FIX_CLASS

FixStyle(plate_friction,FixPlateFriction)

#else

#ifndef LMP_FIX_PLATE_FRICTION_H
#define LMP_FIX_PLATE_FRICTION_H

#include "fix.h"
#include "plate_friction_law.h"

namespace LAMMPS_NS {

class FixPlateFriction : public Fix {
 public:
  FixPlateFriction(class LAMMPS *, int, char **);
  ~FixPlateFriction();
  int setmask();
  void init();
  void init_list(int, class NeighList *);
  void setup(int);
  void post_force(int);
  double compute_scalar();
  double compute_vector(int);
  double memory_usage();

  void grow_arrays(int);
  void copy_arrays(int, int, int);
  int pack_exchange(int, double *);
  int unpack_exchange(int, double *);
  int pack_reverse_comm(int, int, double *);
  void unpack_reverse_comm(int, int *, double *);

 private:
  // parameters of eq. (1): F <= gamma (lambda P_par + rho g d) per unit plate area:
  // gamma, lambda, gap, gravity and V_a (column or sphere), see plate_friction_law.h
  heleshaw::PlateFrictionParams law_;
  int gravity_given_;   // 1 if keyword gravity was given (else 9.81, units si only)
  int every_;           // refresh the stress every this many steps

  // In-plane stress: by default from a compute stress/atom pair that the fix
  // creates (ID fix-ID_stress), with keyword stress ID from the named one; with
  // 'stress own' accumulated here (own pass over the pair's neighbour list,
  // force law of hooke/stiffness tangential no_history).
  char *id_stress_;     // compute stress/atom used for P_par (NULL with stress own)
  int own_stress_;      // 1 if this fix created that compute
  int own_virial_;      // 1 with 'stress own'
  class Compute *stress_;
  class NeighList *list_;     // copy of the granular pair's list (stress own)
  class PairGran *pair_;
  // pair_style gran/heleshaw with its own loop: the contact virial it tallies on every step
  // (default path only: no keyword stress), read instead of the pair's per-atom virial
  class PairGranHeleshaw *pair_stress_;
  double **virial_;     // own per-atom pair virial xx, yy (owned + ghosts), 'stress own'
  int nmax_virial_;
  int ntypes_;          // contact parameters per type pair, (ntypes_+1)^2, row-major
  double *kn_, *gamman_, *gammat_, *xmu_;
  int tangential_;      // 1 if any type pair has gammat > 0
  int uniform_;         // 1 if kn and gamman are the same for all type pairs

  double **peratom_;    // per-atom output, heleshaw::NCOLS columns (plate_friction_law.h)
  double totals_[heleshaw::NTOTALS];      // local sums of the last step
  double totals_all_[heleshaw::NTOTALS];
  int totals_reduced_;

  const char *keyword_value(int narg, char **arg, int iarg, int &given);
  double parse_number(const char *key, const char *value);
  double parse_nonnegative(const char *key, const char *value);
  heleshaw::StressSource refresh_stress();
  bool pair_virial_direct();
  void apply(double dt_kick, const heleshaw::StressSource &s);
  void init_own_virial();
  void read_pair_property(const char *name, double *table);
  void compute_own_virial();
};

}

#endif
#endif

/* ERROR/WARNING messages:

Every message is printed as "ERROR: Fix plate_friction (id ID): " followed by the
text below (error->fix_error), in which %s stands for the value named: the keyword,
the value given, a compute or fix ID, a style. The list is the .cpp's, message for
message (tests/unit/test_fix_messages.py fails when the two drift apart).

E: requires dimension 2 (plates normal to z)

The friction acts in the x-y plane of a 2D layer between plates normal to z.

E: unknown keyword '%s' (expected gamma, lambda, gap, gravity, stress, every or volume)

E: keyword '%s' given twice

A repeated keyword is an error, not "the last one wins": in a generated command
line it is a bug that would silently change the physics.

E: keyword '%s' needs a value

E: value of '%s' must be a number (decimal), got '%s'

gamma, lambda, gap and gravity are read strictly: digits, sign, point and exponent
only (0.25, 1e-3), so that 0x10, inf or nan is this error, not 16 or infinity.

E: '%s' must be >= 0, got %s

For gamma, lambda and gravity.

E: 'gap' must be > 0, got %s

E: 'every' must be an integer >= 1, got '%s'

E: 'volume' must be column or sphere, got '%s'

E: missing required keyword 'gamma'

E: missing required keyword 'lambda'

E: missing required keyword 'gap'

gamma, lambda and gap have no default.

E: requires atom attributes radius and rmass (atom_style sphere)

E: stress compute '%s' does not exist

The compute named with keyword stress is not defined (checked at the start of
every run).

E: compute '%s' must be of style stress/atom, not %s

E: must be the last fix that adds forces, but fix '%s' (style %s) is defined after it; define fix plate_friction after it

The friction is the last force on the grain: it bounds the sum of all other
in-plane forces. Define it after fix wall/gran, fix addforce, fix external, ...;
only fix enforce2d may follow it.

E: the default gravity 9.81 is in m/s^2 (units si), but the units are '%s': give keyword gravity in length/time^2 of these units

Without keyword gravity the weight term of the bound uses 9.81, which is right only
with units si (m/s^2); with any other units give the component of gravity normal to
the plates explicitly, in length/time^2 of those units (0.0 for plates standing
vertical).

E: 'stress own' computes the contact stress itself only for pair_style gran model hooke/stiffness tangential no_history (no cohesion, no rolling friction); for another pair style leave out keyword stress (the fix's compute stress/atom) or use keyword 'stress ID' of a compute stress/atom

With 'stress own' the fix computes the contact virial itself with the force law of
that contact model. With any other pair style leave out keyword stress (the fix then
creates its own compute stress/atom pair) or use keyword stress ID of a compute
stress/atom.

E: needs the contact parameter '%s' (fix property/global %s peratomtypepair) of model hooke/stiffness for 'stress own'

'stress own' reads kn, gamman, gammat and coefficientFriction from their fix
property/global peratomtypepair.

E: pair_style gran/heleshaw did not tally the contact stress on step %s (%s)

With pair_style gran/heleshaw and no keyword stress the fix reads the contact stress
that the pair style's own loop tallies on every step. On this step LIGGGHTS's loop ran
instead: something asked for per-contact data after the run was set up (a compute
pair/gran/local, stored contact forces). Use pair_style gran with it (the fix then
takes the per-atom virial), or leave that out.

E: internal error: no neighbour list

'stress own' was evaluated before LIGGGHTS gave the fix its neighbour list: a bug,
not an input error.

*/
