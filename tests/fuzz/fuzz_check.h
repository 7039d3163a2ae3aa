// Shared by the fuzz targets: a property that must hold for every input. A failure
// aborts, which libFuzzer reports as a crash and saves the input as an artifact.
#pragma once

#include <cstdio>
#include <cstdlib>

namespace vlic::fuzz {

// Not assert(): it must also hold in a build with NDEBUG.
inline void check(bool ok, const char* what) {
  if (!ok) {
    std::fprintf(stderr, "fuzz property failed: %s\n", what);
    std::abort();
  }
}

}  // namespace vlic::fuzz
