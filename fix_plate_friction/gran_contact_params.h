/* ----------------------------------------------------------------------
   heleshaw project: what fix plate_friction's 'stress own' pass and pair_style
   gran/heleshaw's own loop share about LIGGGHTS's hooke/stiffness contact: its
   per-type-pair parameters as the model reads them, and the effective mass of a
   pair as PairGranBase::compute_force computes it (the same operations: the
   same bits).
------------------------------------------------------------------------- */

#ifndef HELESHAW_GRAN_CONTACT_PARAMS_H
#define HELESHAW_GRAN_CONTACT_PARAMS_H

#include "modify.h"
#include "fix_property_global.h"

namespace heleshaw {

/* table[i * (n + 1) + j] for types i, j = 1..n of the fix property/global NAME
   peratomtypepair (global_properties.cpp: createKn, createGamman, ...), 0 elsewhere;
   types the matrix does not cover cannot be in contact (the pair style stops first).
   Returns false (table all 0) if there is no such property. */
inline bool read_type_pair_table(LAMMPS_NS::Modify *modify, const char *name, int n, double *table,
                                 const char *caller)
{
  for (int k = 0; k < (n + 1) * (n + 1); k++) table[k] = 0.0;
  LAMMPS_NS::Fix *fix = modify->find_fix_property(name, "property/global", "peratomtypepair", 0, 0,
                                                  caller, false);
  if (!fix) return false;
  LAMMPS_NS::FixPropertyGlobal *prop = static_cast<LAMMPS_NS::FixPropertyGlobal *>(fix);
  const int rows = prop->size_array_rows < n ? prop->size_array_rows : n;
  const int cols = prop->size_array_cols < n ? prop->size_array_cols : n;
  for (int i = 1; i <= rows; i++)
    for (int j = 1; j <= cols; j++)
      table[i * (n + 1) + j] = prop->compute_array(i - 1, j - 1);
  return true;
}

/* m_eff of atoms i and j: m_i m_j / (m_i + m_j) with rigid bodies' masses (mass_rigid,
   NULL without fix rigid), the other atom's mass if one is frozen (freeze_bit). */
inline double contact_meff(int i, int j, const double *rmass, const double *mass_rigid, const int *mask,
                           int freeze_bit)
{
  double mi = rmass[i];
  double mj = rmass[j];
  if (mass_rigid) {
    if (mass_rigid[i] > 0.0) mi = mass_rigid[i];
    if (mass_rigid[j] > 0.0) mj = mass_rigid[j];
  }
  double meff = mi * mj / (mi + mj);
  if (mask[i] & freeze_bit) meff = mj;
  if (mask[j] & freeze_bit) meff = mi;
  return meff;
}

}

#endif
