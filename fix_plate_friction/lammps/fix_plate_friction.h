/* ----------------------------------------------------------------------
   fix plate_friction for LAMMPS (heleshaw project): the friction of the two
   confining plates of a Hele-Shaw cell on a 2D layer of grains.

   The same fix as ../fix_plate_friction.h/.cpp (LIGGGHTS-PUBLIC 3.8), for
   modern LAMMPS (tested with 29 Sep 2021, Debian 12's liblammps): the same syntax,
   output and messages, and the same force law, ../plate_friction_law.h,
   which both call. Not here: keyword 'stress own' (the LIGGGHTS fix's own
   contact virial of pair gran hooke/stiffness), an error with LAMMPS.
   Built as the heleshaw LAMMPS plugin library (heleshaw_lammps_plugin.cpp
   registers it at run time), or, with plate_friction_law.h beside it,
   compiled into a LAMMPS src/ tree.
   Documentation: ../doc/fix_plate_friction.txt.
------------------------------------------------------------------------- */

#ifdef FIX_CLASS
// clang-format off
FixStyle(plate_friction,FixPlateFriction);
// clang-format on
#else

#ifndef LMP_FIX_PLATE_FRICTION_H
#define LMP_FIX_PLATE_FRICTION_H

#include "fix.h"
#include "plate_friction_law.h"

#include <string>

namespace LAMMPS_NS {

class FixPlateFriction : public Fix {
 public:
  FixPlateFriction(class LAMMPS *, int, char **);
  ~FixPlateFriction() override;
  int setmask() override;
  void init() override;
  void setup(int) override;
  void post_force(int) override;
  double compute_scalar() override;
  double compute_vector(int) override;
  double memory_usage() override;

  void grow_arrays(int) override;
  void copy_arrays(int, int, int) override;
  void set_arrays(int) override;
  int pack_exchange(int, double *) override;
  int unpack_exchange(int, double *) override;

 private:
  // parameters of eq. (1): F <= gamma (lambda P_par + rho g d) per unit plate area:
  // gamma, lambda, gap, gravity and V_a (column or sphere), see plate_friction_law.h
  heleshaw::PlateFrictionParams law_;
  int gravity_given_;   // 1 if keyword gravity was given (else 9.81, units si only)
  int every_;           // refresh the stress every this many steps

  // In-plane stress from a compute stress/atom NULL pair that the fix creates
  // (ID fix-ID_stress), or with keyword stress ID from the named one.
  char *id_stress_;
  int own_stress_;      // 1 if this fix created that compute
  class Compute *stress_;

  double **peratom_;    // per-atom output, heleshaw::NCOLS columns (plate_friction_law.h)
  double totals_[heleshaw::NTOTALS];      // local sums of the last step
  double totals_all_[heleshaw::NTOTALS];
  int totals_reduced_;

  [[noreturn]] void fix_error(const char *file, int line, const std::string &text);
  const char *keyword_value(int narg, char **arg, int iarg, int &given);
  double parse_number(const char *key, const char *value);
  double parse_nonnegative(const char *key, const char *value);
  heleshaw::StressSource refresh_stress();
  bool pair_virial_direct();
  void apply(double dt_kick, const heleshaw::StressSource &s);

};

}    // namespace LAMMPS_NS

#endif
#endif

/* ERROR/WARNING messages:

Every message is printed as "ERROR: Fix plate_friction (id ID): " followed by the
text below (FixPlateFriction::fix_error, as LIGGGHTS's Error::fix_error prints the
messages of the LIGGGHTS fix), in which %s stands for the value named: the keyword,
the value given, a compute or fix ID, a style. The list is the .cpp's, message for
message (tests/unit/test_fix_messages.py fails when the two drift apart). They are
the LIGGGHTS fix's messages, less those of 'stress own', plus the one below that
says 'stress own' is LIGGGHTS's.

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

E: 'stress own' is implemented for LIGGGHTS's pair gran hooke/stiffness only; with LAMMPS leave out keyword stress or name a compute stress/atom

The LIGGGHTS fix can compute the contact virial itself for one contact model of
LIGGGHTS; this LAMMPS fix takes the stress from a compute stress/atom only: its
own (no keyword stress) or the one named by keyword stress ID, defined as
"compute ID all stress/atom NULL pair".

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

*/
