/* ----------------------------------------------------------------------
   fix plate_friction: Janssen/Coulomb friction of the two confining plates
   of a Hele-Shaw cell on a 2D layer of grains (heleshaw project).

   Written in LIGGGHTS's own fix form, so that this .h/.cpp pair can be
   dropped into a LIGGGHTS source tree (src/) and compiled in, or built as
   the heleshaw plugin library against the installed headers.
   Documentation: doc/fix_plate_friction.txt beside this file.
------------------------------------------------------------------------- */

#ifdef FIX_CLASS

FixStyle(plate_friction,FixPlateFriction)

#else

#ifndef LMP_FIX_PLATE_FRICTION_H
#define LMP_FIX_PLATE_FRICTION_H

#include "fix.h"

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
  // parameters of eq. (1): F <= gamma (lambda P_par + rho g d) per unit plate area
  double gamma_;        // Coulomb coefficient grain/plate [-]
  double lambda_;       // Janssen ratio normal/in-plane stress [-]
  double gap_;          // plate gap d [length]
  double gravity_;      // gravity normal to the plates [length/time^2]
  int every_;           // refresh the stress every this many steps
  int sphere_;          // V_a of eq. (5): 0 column pi r^2 d, 1 sphere (4/3) pi r^3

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
  double **virial_;     // own per-atom pair virial xx, yy (owned + ghosts)
  int nmax_virial_;
  int ntypes_;          // contact parameters per type pair, (ntypes_+1)^2, row-major
  double *kn_, *gamman_, *gammat_, *xmu_;
  int tangential_;      // 1 if any type pair has gammat > 0
  int uniform_;         // 1 if kn and gamman are the same for all type pairs

  double **peratom_;    // per-atom output, see NCOLS in the .cpp
  double totals_[4];    // local sums of the last step
  double totals_all_[4];
  int totals_reduced_;

  void apply(double dt_kick, int fresh_stress);
  void request_virial_on(bigint step);
  void init_own_virial();
  void read_pair_property(const char *name, double *table);
  void compute_own_virial();
};

}

#endif
#endif

/* ERROR/WARNING messages:

E: Illegal fix plate_friction command

An argument is missing or malformed; the message names it.

E: Fix plate_friction requires dimension 2

The friction acts in the x-y plane of a 2D layer between plates normal to z.

E: Fix plate_friction requires atom attributes radius, rmass

Use atom_style sphere.

E: Fix plate_friction must come after every other fix that adds forces

It is the last force on the grain: it bounds the sum of all other in-plane
forces. Define it after fix wall/gran, fix addforce, fix external, ...

E: Could not find fix plate_friction stress compute ID

The compute named with keyword stress does not exist.

E: Fix plate_friction stress compute must be of style stress/atom

E: Fix plate_friction: 'stress own' computes the contact stress itself only for pair_style gran model hooke/stiffness tangential no_history

With 'stress own' the fix computes the contact virial itself with the force
law of that contact model (no cohesion, no rolling friction). With any other
pair style leave out keyword stress (the fix then creates its own compute
stress/atom pair) or use keyword stress ID of a compute stress/atom.

E: Fix plate_friction needs the contact parameter ... of model hooke/stiffness for 'stress own'

'stress own' reads kn, gamman, gammat and coefficientFriction from their
fix property/global peratomtypepair.

*/
