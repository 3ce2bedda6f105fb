/* ----------------------------------------------------------------------
   heleshaw plugin library: makes the project's fixes available to a stock
   LIGGGHTS-PUBLIC 3.8 shared library, and gives the Python binding the few
   things the C library interface (library.h) lacks.

   LIGGGHTS 3.8 has no plugin command, and the style table Modify::fix_map
   is private. C++ lets an explicit template instantiation name a private
   member ([temp.explicit]/12: access checking does not apply to the names
   in an explicit instantiation), which yields a pointer-to-member to
   fix_map; inserting a creator there is what the FixStyle() macro does at
   compile time in a LIGGGHTS source tree. No LIGGGHTS rebuild is needed.

   Everything here is extern "C" so that Python's ctypes can call it; the
   binding declares every signature once (coupling/engine/liggghts.py).
------------------------------------------------------------------------- */

#include <map>
#include <string>
#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "lammps.h"
#include "modify.h"
#include "fix.h"
#include "fix_external.h"
#include "atom.h"
#include "fix_plate_friction.h"

using namespace LAMMPS_NS;

namespace {

typedef Fix *(*FixCreator)(LAMMPS *, int, char **);
typedef std::map<std::string, FixCreator> FixMap;

// --- access to the private Modify::fix_map -------------------------------
struct ModifyFixMapTag {
  typedef FixMap *Modify::*type;
  friend type get_member(ModifyFixMapTag);
};

template <typename Tag, typename Tag::type Member>
struct MemberAccess {
  friend typename Tag::type get_member(Tag) { return Member; }
};

template struct MemberAccess<ModifyFixMapTag, &Modify::fix_map>;

template <typename T>
Fix *create_fix(LAMMPS *lmp, int narg, char **arg) { return new T(lmp, narg, arg); }

// --- echo of LIGGGHTS errors when its screen output is off ---------------
// LIGGGHTS ends the process with exit(1) on an input error after writing
// "ERROR: ..." to screen and log. A coupled run keeps the screen off, so the
// message would only be in the log: an atexit hook copies those lines to
// stderr, where the user sees them.
char g_error_log[4096] = "";
bool g_echo_registered = false;

void echo_errors_at_exit()
{
  if (!g_error_log[0]) return;
  FILE *fp = fopen(g_error_log, "r");
  if (!fp) return;
  char line[4096];
  bool printed = false;
  while (fgets(line, sizeof(line), fp)) {
    if (strncmp(line, "ERROR", 5) == 0 || (printed && line[0] == ' ')) {
      fprintf(stderr, "LIGGGHTS %s", line);
      printed = true;
    }
  }
  fclose(fp);
  fflush(stderr);
}

}  // namespace

extern "C" {

/* Register the project's fix styles in this LIGGGHTS instance.
   Returns the number of styles registered. */
int heleshaw_register_fixes(void *handle)
{
  LAMMPS *lmp = static_cast<LAMMPS *>(handle);
  FixMap *map = lmp->modify->*get_member(ModifyFixMapTag());
  (*map)["plate_friction"] = &create_fix<FixPlateFriction>;
  return 1;
}

/* 1 if a fix style of that name is known to this instance. */
int heleshaw_has_fix_style(void *handle, const char *style)
{
  LAMMPS *lmp = static_cast<LAMMPS *>(handle);
  FixMap *map = lmp->modify->*get_member(ModifyFixMapTag());
  return map->find(style) != map->end() ? 1 : 0;
}

/* The per-atom force array of a "fix external pf/array" (rows = local
   atoms, 3 columns, contiguous), or NULL if there is no such fix. The
   pointer changes when LIGGGHTS grows its arrays: fetch it anew after
   every run. */
double *heleshaw_fix_external_forces(void *handle, const char *fix_id)
{
  LAMMPS *lmp = static_cast<LAMMPS *>(handle);
  int ifix = lmp->modify->find_fix(fix_id);
  if (ifix < 0) return NULL;
  Fix *fix = lmp->modify->fix[ifix];
  if (strcmp(fix->style, "external") != 0) return NULL;
  FixExternal *ext = static_cast<FixExternal *>(fix);
  if (!ext->fexternal) return NULL;
  return &ext->fexternal[0][0];
}

/* Per-atom array of a fix (array_atom), its column count in *ncols, or NULL. */
double *heleshaw_fix_peratom_array(void *handle, const char *fix_id, int *ncols)
{
  LAMMPS *lmp = static_cast<LAMMPS *>(handle);
  int ifix = lmp->modify->find_fix(fix_id);
  *ncols = 0;
  if (ifix < 0) return NULL;
  Fix *fix = lmp->modify->fix[ifix];
  if (!fix->peratom_flag || fix->size_peratom_cols == 0 || !fix->array_atom) return NULL;
  *ncols = fix->size_peratom_cols;
  return &fix->array_atom[0][0];
}

/* Copy the ERROR lines of this log file to stderr when the process exits. */
void heleshaw_echo_errors_from(const char *log_path)
{
  if (!log_path) { g_error_log[0] = '\0'; return; }
  strncpy(g_error_log, log_path, sizeof(g_error_log) - 1);
  g_error_log[sizeof(g_error_log) - 1] = '\0';
  if (!g_echo_registered) {
    atexit(echo_errors_at_exit);
    g_echo_registered = true;
  }
}

/* Stop echoing (normal close: the log may be kept, but nothing failed). */
void heleshaw_echo_errors_off(void)
{
  g_error_log[0] = '\0';
}

const char *heleshaw_plugin_version(void)
{
  return "heleshaw-fixes 0.1.0 (LIGGGHTS-PUBLIC 3.8 ABI)";
}

}  // extern "C"
