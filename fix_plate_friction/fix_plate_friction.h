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
  void setup(int);
  void post_force(int);
  double compute_scalar();
  double compute_vector(int);
  double memory_usage();

  void grow_arrays(int);
  void copy_arrays(int, int, int);
  int pack_exchange(int, double *);
  int unpack_exchange(int, double *);

 private:
  // parameters of eq. (1): F <= gamma (lambda P_par + rho g d) per unit plate area
  double gamma_;        // Coulomb coefficient grain/plate [-]
  double lambda_;       // Janssen ratio normal/in-plane stress [-]
  double gap_;          // plate gap d [length]
  double gravity_;      // gravity normal to the plates [length/time^2]
  int every_;           // refresh the stress every this many steps
  int sphere_;          // V_a of eq. (5): 0 column pi r^2 d, 1 sphere (4/3) pi r^3

  char *id_stress_;     // compute stress/atom used for P_par
  int own_stress_;      // 1 if this fix created that compute
  class Compute *stress_;

  double **peratom_;    // per-atom output, see NCOLS in the .cpp
  double totals_[4];    // local sums of the last step
  double totals_all_[4];
  int totals_reduced_;

  void apply(double dt_kick, int fresh_stress);
  void request_virial_on(bigint step);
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

*/
