/* ----------------------------------------------------------------------
   Stand-in for LAMMPS's bundled {fmt} header (heleshaw project).

   Debian 12's liblammps-dev (LAMMPS 20220106) installs pointers.h, utils.h and
   error.h, which include "fmt/format.h", but not that header: LAMMPS builds
   {fmt} 7 into liblammps.so under the namespace fmt::v7_lmp and its headers
   stay in the source tree. Those three headers only name fmt::string_view,
   fmt::format_args and fmt::make_args_checked, in declarations and in the
   templates of the fmt-style overloads of Error::all/one/warning and
   utils::logmesg. Declaring the names suffices for them to compile.

   The fix therefore calls only the std::string overloads (Error::all(file,
   line, const std::string &) etc.). A call that selects an fmt-style overload
   (a string literal or a char array as the message, or format arguments)
   instantiates a template on the incomplete types below and does not compile:
   it cannot link against the library's fmt by mistake.

   The Makefile puts this directory after LAMMPS_INC, so a LAMMPS source tree
   that has the real header uses it instead.
------------------------------------------------------------------------- */

#ifndef HELESHAW_LAMMPS_FMT_COMPAT_H
#define HELESHAW_LAMMPS_FMT_COMPAT_H

namespace fmt {
inline namespace v7_lmp {
class string_view;
class format_args;
template <typename... Args, typename S> void make_args_checked(const S &, const Args &...);
}  // namespace v7_lmp
}  // namespace fmt

#endif
