// Shared by the fuzz targets: a property that must hold for every input. A failure
// aborts, which libFuzzer reports as a crash and saves the input as an artifact.
#pragma once

#include <sanitizer/common_interface_defs.h>
#include <signal.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <initializer_list>

namespace vlic::fuzz {

// For the targets whose reader forks a checking child (fuzz_vdb, fuzz_mesh), run in the
// child at the fork (pthread_atfork): a sanitizer report or a deadly signal there is the
// child's end (contained, seen by the parent), not a crash of this process. The
// sanitizer's death callback and libFuzzer's signal handlers, inherited at the fork,
// would save the input as this process's crash, from inside the child.
inline void in_checking_child() {
  __sanitizer_set_death_callback(+[] { ::_exit(86); });
  for (const int sig : {SIGSEGV, SIGBUS, SIGABRT, SIGFPE, SIGILL}) ::signal(sig, SIG_DFL);
}

// Not assert(): it must also hold in a build with NDEBUG.
inline void check(bool ok, const char* what) {
  if (!ok) {
    std::fprintf(stderr, "fuzz property failed: %s\n", what);
    std::abort();
  }
}

}  // namespace vlic::fuzz
