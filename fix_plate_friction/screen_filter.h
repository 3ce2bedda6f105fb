/* ----------------------------------------------------------------------
   The ERROR-line filter both plugin shims give an engine whose screen
   output is off (heleshaw project): LIGGGHTS and LAMMPS end the process on
   an input error after writing "ERROR ..." to their screen stream (and
   Error::one to the screen only, not to the log), so without a screen the
   message would be lost. error_filter_stream() is an unbuffered stream
   (glibc fopencookie) that writes each ERROR line to stderr at once, with
   the engine's name in front, and drops every other line (they stay in the
   log file). Engine-independent: each shim sets it as its instance's screen.
------------------------------------------------------------------------- */

#ifndef HELESHAW_SCREEN_FILTER_H
#define HELESHAW_SCREEN_FILTER_H

#ifndef _GNU_SOURCE
#define _GNU_SOURCE 1   /* fopencookie */
#endif
#include <cstdio>
#include <string>
#include <unistd.h>

namespace heleshaw {

struct ErrorFilter {
  std::string prefix;   // "LIGGGHTS " or "LAMMPS "
  std::string line;
};

inline ssize_t error_filter_write(void *cookie, const char *buf, size_t size)
{
  ErrorFilter *state = static_cast<ErrorFilter *>(cookie);
  for (size_t k = 0; k < size; k++) {
    state->line.push_back(buf[k]);
    if (buf[k] == '\n') {
      if (state->line.compare(0, 5, "ERROR") == 0) {
        std::string out = state->prefix + state->line;
        ssize_t ignored = write(2, out.data(), out.size());
        (void) ignored;
      }
      state->line.clear();
    }
  }
  return (ssize_t) size;
}

inline int error_filter_close(void *cookie)
{
  delete static_cast<ErrorFilter *>(cookie);
  return 0;
}

/* A new unbuffered filter stream whose ERROR lines reach stderr as
   "<prefix>ERROR ..."; NULL if the stream cannot be made. fclose() frees it. */
inline FILE *error_filter_stream(const char *prefix)
{
  cookie_io_functions_t io;
  io.read = NULL;
  io.write = error_filter_write;
  io.seek = NULL;
  io.close = error_filter_close;
  ErrorFilter *state = new ErrorFilter;
  state->prefix = prefix;
  FILE *fp = fopencookie(state, "w", io);
  if (!fp) {
    delete state;
    return NULL;
  }
  setvbuf(fp, NULL, _IONBF, 0);
  return fp;
}

}  // namespace heleshaw

#endif
