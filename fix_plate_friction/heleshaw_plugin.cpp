#ifndef _GNU_SOURCE
#define _GNU_SOURCE 1   /* fopencookie */
#endif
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

   The same trick reaches the granular style tables (LIGGGHTS::Utils::
   AbstractFactory::styleTable and variantSelectorTable, private): LIGGGHTS 3.8
   fills these process-wide tables in the constructor of every LAMMPS instance
   (LAMMPS::LAMMPS: regGranStyles = new RegisterGranularStyles), not once per
   process, so from the second instance of a process on each of the ~120
   entries is a "duplicate" and AbstractFactory::addStyle prints a WARNING on
   std::cerr for it (a prepare then a run, the filling then the injection: about
   240 lines). heleshaw_granular_styles_before_open() puts the tables back to
   what they held before the first instance, so that every constructor
   registers into the state the first one found; the binding calls it before
   each lammps_open.

   Everything here is extern "C" so that Python's ctypes can call it; the
   binding declares every signature once (coupling/engine/liggghts.py).
------------------------------------------------------------------------- */

#include <map>
#include <string>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <unistd.h>

#include "lammps.h"
#include "modify.h"
#include "fix.h"
#include "fix_external.h"
#include "atom.h"
#include "liggghts_granular_compat.h"
#include "granular_pair_style.h"
#include "granular_wall.h"
#include "fix_plate_friction.h"
#include "pair_gran_heleshaw.h"
#include "force.h"
#include "update.h"
#include "screen_filter.h"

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

// --- access to the private granular style tables of LIGGGHTS's factories ---
// The member types are spelled out as in utils.h (AbstractFactory's typedefs are
// private too); a mismatch would not compile.
template <typename Interface>
struct GranularTables {
  typedef LIGGGHTS::Utils::AbstractFactory<Interface> Factory;
  typedef Interface *(*Creator)(LAMMPS *, typename Interface::ParentType *, int64_t);
  typedef int64_t (*Selector)(int &, char **&, Custom_contact_models);
  typedef std::map<std::pair<std::string, int>, Creator> StyleTable;
  typedef std::map<std::string, Selector> SelectorTable;
};

typedef LIGGGHTS::PairStyles::IGranularPairStyle PairInterface;
typedef LIGGGHTS::Walls::IGranularWall WallInterface;
typedef GranularTables<PairInterface> PairTables;
typedef GranularTables<WallInterface> WallTables;

struct PairStylesTag {
  typedef PairTables::StyleTable PairTables::Factory::*type;
  friend type get_member(PairStylesTag);
};
struct PairSelectorsTag {
  typedef PairTables::SelectorTable PairTables::Factory::*type;
  friend type get_member(PairSelectorsTag);
};
struct WallStylesTag {
  typedef WallTables::StyleTable WallTables::Factory::*type;
  friend type get_member(WallStylesTag);
};
struct WallSelectorsTag {
  typedef WallTables::SelectorTable WallTables::Factory::*type;
  friend type get_member(WallSelectorsTag);
};

template struct MemberAccess<PairStylesTag, &PairTables::Factory::styleTable>;
template struct MemberAccess<PairSelectorsTag, &PairTables::Factory::variantSelectorTable>;
template struct MemberAccess<WallStylesTag, &WallTables::Factory::styleTable>;
template struct MemberAccess<WallSelectorsTag, &WallTables::Factory::variantSelectorTable>;

// The tables of one factory as they were before the first LAMMPS instance.
template <typename Tables, typename StylesTag, typename SelectorsTag>
struct TablesBaseline {
  int recorded;
  typename Tables::StyleTable styles;
  typename Tables::SelectorTable selectors;
  TablesBaseline() : recorded(0) {}

  // record on the first call, restore on every call; returns the entries removed
  int restore(typename Tables::Factory &factory)
  {
    typename Tables::StyleTable &st = factory.*get_member(StylesTag());
    typename Tables::SelectorTable &sel = factory.*get_member(SelectorsTag());
    if (!recorded) {
      styles = st;
      selectors = sel;
      recorded = 1;
      return 0;
    }
    int removed = (int) (st.size() - styles.size() + sel.size() - selectors.size());
    st = styles;
    sel = selectors;
    return removed;
  }
};

TablesBaseline<PairTables, PairStylesTag, PairSelectorsTag> g_pair_tables;
TablesBaseline<WallTables, WallStylesTag, WallSelectorsTag> g_wall_tables;

template <typename T>
Fix *create_fix(LAMMPS *lmp, int narg, char **arg) { return new T(lmp, narg, arg); }

template <typename T>
Pair *create_pair(LAMMPS *lmp) { return new T(lmp); }

// --- LIGGGHTS errors when its screen output is off ------------------------
// LIGGGHTS ends the process on an input error (Error::all: exit(1); Error::one:
// MPI_Abort) after writing "ERROR ..." to its screen stream -- and Error::one
// writes to the screen only, not to the log. A coupled run keeps the screen
// off, so the message would be lost. Instead of no screen we give LIGGGHTS an
// unbuffered stream (glibc fopencookie) that forwards its ERROR lines to
// stderr at once and drops the rest, which stays in the log file.

std::map<void *, FILE *> g_filters;

}  // namespace

extern "C" {

/* Register the project's fix and pair styles in this LIGGGHTS instance
   (Force::pair_map is public). Returns the number of styles registered. */
int heleshaw_register_fixes(void *handle)
{
  LAMMPS *lmp = static_cast<LAMMPS *>(handle);
  FixMap *map = lmp->modify->*get_member(ModifyFixMapTag());
  (*map)["plate_friction"] = &create_fix<FixPlateFriction>;
  (*lmp->force->pair_map)["gran/heleshaw"] = &create_pair<PairGranHeleshaw>;
  return 2;
}

/* Call before every lammps_open(): puts the process-wide granular pair and wall
   style tables back to their state before the first LAMMPS instance (recorded
   at the first call), so that the constructor of the new instance registers
   the granular styles into them without a collision (see the top of this file).
   Returns the number of entries removed (those an earlier instance registered). */
int heleshaw_granular_styles_before_open(void)
{
  return g_pair_tables.restore(LIGGGHTS::PairStyles::Factory::instance()) +
         g_wall_tables.restore(LIGGGHTS::Walls::Factory::instance());
}

/* 1 if a fix style of that name is known to this instance. */
int heleshaw_has_fix_style(void *handle, const char *style)
{
  LAMMPS *lmp = static_cast<LAMMPS *>(handle);
  FixMap *map = lmp->modify->*get_member(ModifyFixMapTag());
  return map->find(style) != map->end() ? 1 : 0;
}

/* Whether the pair style tallies the plate stress itself (pair_style gran/heleshaw,
   pair_gran_heleshaw.cpp) in this run: 1 its own loop runs, 0 it is gran/heleshaw but
   LIGGGHTS's loop runs (why: *reason, a static string), -1 another pair style or none.
   Valid once a run has been set up (init). */
int heleshaw_pair_stress(void *handle, const char **reason)
{
  LAMMPS *lmp = static_cast<LAMMPS *>(handle);
  PairGranHeleshaw *pair = dynamic_cast<PairGranHeleshaw *>(lmp->force->pair);
  if (reason) *reason = pair ? pair->slow_reason() : "not pair_style gran/heleshaw";
  if (!pair) return -1;
  return pair->fast() ? 1 : 0;
}

/* The largest contact overlap of this rank's contacts as a fraction of the smaller
   diameter (pair_style gran/heleshaw's own loop, pair_gran_heleshaw.h) into *out, from the
   force computation of the current step: returns 1, or 0 (nothing written) if the pair
   style's own loop did not run on this step. */
int heleshaw_pair_max_overlap(void *handle, double *out)
{
  LAMMPS *lmp = static_cast<LAMMPS *>(handle);
  PairGranHeleshaw *pair = dynamic_cast<PairGranHeleshaw *>(lmp->force->pair);
  if (!pair || !pair->fast() || pair->contact_virial_step() != lmp->update->ntimestep) return 0;
  *out = pair->max_overlap_fraction();
  return 1;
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

/* Replace the (absent) screen stream of this instance by one that forwards
   ERROR lines to stderr, and make its log line-buffered so that the log is
   complete even if LIGGGHTS aborts. Undo with heleshaw_screen_release(). */
int heleshaw_screen_errors_only(void *handle)
{
  LAMMPS *lmp = static_cast<LAMMPS *>(handle);
  if (lmp->screen) return 0;              // a real screen already shows errors
  FILE *fp = heleshaw::error_filter_stream("LIGGGHTS ");   // screen_filter.h
  if (!fp) return -1;
  lmp->screen = fp;
  g_filters[handle] = fp;
  if (lmp->logfile) setvbuf(lmp->logfile, NULL, _IOLBF, 0);
  return 1;
}

/* Call before lammps_close(): LIGGGHTS does not close a screen it did not open. */
void heleshaw_screen_release(void *handle)
{
  std::map<void *, FILE *>::iterator it = g_filters.find(handle);
  if (it == g_filters.end()) return;
  LAMMPS *lmp = static_cast<LAMMPS *>(handle);
  if (lmp->screen == it->second) lmp->screen = NULL;
  fclose(it->second);
  g_filters.erase(it);
}

const char *heleshaw_plugin_version(void)
{
  return "heleshaw-fixes 0.1.0 (LIGGGHTS-PUBLIC 3.8 ABI)";
}

}  // extern "C"
