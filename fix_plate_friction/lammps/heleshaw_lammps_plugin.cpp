#ifndef _GNU_SOURCE
#define _GNU_SOURCE 1   /* fopencookie */
#endif
/* ----------------------------------------------------------------------
   heleshaw LAMMPS plugin library: makes the project's fixes available to a
   stock LAMMPS shared library (Debian 12's liblammps.so.0, LAMMPS 29 Sep 2021), the
   counterpart of ../heleshaw_plugin.cpp for LIGGGHTS.

   Debian's LAMMPS has no PLUGIN package (no "plugin load" command), but its
   style table Modify::fix_map is public: registering a fix style is inserting
   its creator there, which is what the FixStyle() macro does at compile time
   in a LAMMPS source tree. Call heleshaw_lammps_register_fixes() with the
   handle of every instance, after lammps_open*() and before the first fix
   command. No LAMMPS rebuild is needed.

   The fix external force array needs nothing of this library: LAMMPS's own
   lammps_fix_external_get_force() (library.h) returns it.

   Errors. Debian's liblammps is built without LAMMPS_EXCEPTIONS
   (lammps_config_has_exceptions() is 0): an input error ends the process
   (Error::all: exit(1); Error::one: MPI_Abort) after writing "ERROR: ..." to
   the instance's screen and log, and lammps_get_last_error_message() has
   nothing to give. With the screen off (-screen none) the message would be
   lost; heleshaw_lammps_screen_errors_only() gives the instance a screen
   stream that forwards its ERROR lines to stderr at once and drops the rest,
   as heleshaw_screen_errors_only() does for LIGGGHTS.

   Load liblammps with RTLD_GLOBAL before this library, and never in a process
   that has loaded libliggghts (the two define the same C++ symbols).
   Everything here is extern "C" so that Python's ctypes can call it.
------------------------------------------------------------------------- */

#include "fix.h"
#include "fix_plate_friction.h"
#include "screen_filter.h"
#include "lammps.h"
#include "modify.h"

#include <cstdio>
#include <cstring>
#include <map>
#include <string>
#include <unistd.h>

using namespace LAMMPS_NS;

namespace {

template <typename T> Fix *create_fix(LAMMPS *lmp, int narg, char **arg)
{
  return new T(lmp, narg, arg);
}

Modify::FixCreatorMap *fix_map_of(void *handle)
{
  LAMMPS *lmp = static_cast<LAMMPS *>(handle);
  if (!lmp || !lmp->modify) return nullptr;
  return lmp->modify->fix_map;
}

// --- LAMMPS errors when its screen output is off ---------------------------

std::map<void *, FILE *> g_filters;

}    // namespace

extern "C" {

/* Register the project's fix styles (plate_friction) in this LAMMPS instance.
   Returns 0, or -1 if the handle has no style table. */
int heleshaw_lammps_register_fixes(void *handle)
{
  Modify::FixCreatorMap *map = fix_map_of(handle);
  if (!map) return -1;
  (*map)["plate_friction"] = &create_fix<FixPlateFriction>;
  return 0;
}

/* 1 if a fix style of that name is known to this instance, else 0. */
int heleshaw_lammps_has_fix_style(void *handle, const char *style)
{
  Modify::FixCreatorMap *map = fix_map_of(handle);
  if (!map || !style) return 0;
  return map->find(style) != map->end() ? 1 : 0;
}

/* Per-atom array of a fix (array_atom: rows = local atoms, contiguous), its
   column count in *ncols, or NULL (and *ncols = 0) if there is no such fix or
   it has no per-atom array. The pointer changes when LAMMPS grows its arrays:
   fetch it anew after every run. (lammps_extract_fix(handle, id,
   LMP_STYLE_ATOM, LMP_TYPE_ARRAY, 0, 0) gives the same rows as a double **,
   without the column count.) */
double *heleshaw_lammps_fix_peratom_array(void *handle, const char *fix_id, int *ncols)
{
  *ncols = 0;
  LAMMPS *lmp = static_cast<LAMMPS *>(handle);
  if (!lmp || !lmp->modify || !fix_id) return nullptr;
  int ifix = lmp->modify->find_fix(fix_id);
  if (ifix < 0) return nullptr;
  Fix *fix = lmp->modify->fix[ifix];
  if (!fix->peratom_flag || fix->size_peratom_cols == 0 || !fix->array_atom) return nullptr;
  *ncols = fix->size_peratom_cols;
  return &fix->array_atom[0][0];
}

/* Column count of a fix's per-atom array (size_peratom_cols), which library.h
   does not give: for the rows of lammps_extract_fix(handle, id, LMP_STYLE_ATOM,
   LMP_TYPE_ARRAY, 0, 0). 0 if there is no such fix, or its per-atom data is a
   vector or absent. */
int heleshaw_lammps_fix_peratom_cols(void *handle, const char *fix_id)
{
  LAMMPS *lmp = static_cast<LAMMPS *>(handle);
  if (!lmp || !lmp->modify || !fix_id) return 0;
  int ifix = lmp->modify->find_fix(fix_id);
  if (ifix < 0) return 0;
  Fix *fix = lmp->modify->fix[ifix];
  return fix->peratom_flag ? fix->size_peratom_cols : 0;
}

/* Replace the (absent) screen stream of this instance by one that forwards
   ERROR lines to stderr ("LAMMPS ERROR: ..."), and make its log, if any,
   line-buffered so that the log is complete even if LAMMPS aborts. Call it on
   every rank (Error::one writes on the failing rank only). Returns 1, 0 if the
   instance has a screen already (which shows errors), -1 on failure. Undo with
   heleshaw_lammps_screen_release() before lammps_close(). */
int heleshaw_lammps_screen_errors_only(void *handle)
{
  LAMMPS *lmp = static_cast<LAMMPS *>(handle);
  if (!lmp) return -1;
  if (lmp->screen) return 0;
  FILE *fp = heleshaw::error_filter_stream("LAMMPS ");   // screen_filter.h
  if (!fp) return -1;
  lmp->screen = fp;
  g_filters[handle] = fp;
  if (lmp->logfile) setvbuf(lmp->logfile, nullptr, _IOLBF, 0);
  return 1;
}

/* Call before lammps_close(): LAMMPS would fclose() a screen that is not stdout,
   but the filter is this library's to close. */
void heleshaw_lammps_screen_release(void *handle)
{
  std::map<void *, FILE *>::iterator it = g_filters.find(handle);
  if (it == g_filters.end()) return;
  LAMMPS *lmp = static_cast<LAMMPS *>(handle);
  if (lmp->screen == it->second) lmp->screen = nullptr;
  fclose(it->second);
  g_filters.erase(it);
}

const char *heleshaw_lammps_plugin_version(void)
{
  return "heleshaw-fixes 0.1.0 (LAMMPS 29Sep2021 ABI)";
}

}    // extern "C"
