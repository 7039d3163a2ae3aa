// A scene's VDB field file, read as the bake reads it: read_vdb_file, which parses the
// bytes in the child process vlic-reader first (Debian's OpenVDB 10 crashes on some invalid files). What
// must hold here is that this process never crashes: the input is written to a file, and
// read_vdb_file returns grids or throws SceneError, whatever the child met.
//
// VLIC_FUZZ_VDB_IN_PROCESS=1 turns the child off, to see OpenVDB's own crashes (which
// libFuzzer then reports, and which the contained run must survive).
#include "fuzz_check.h"
#include "vlic/scene/internal/vdb_io.h"
#include "vlic/scene/scene_desc.h"

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>

namespace {

std::string g_path;
unsigned long g_contained_crashes = 0;  // children that died on an input (contained)

void report() {
  std::fprintf(stderr, "fuzz_vdb: %lu inputs crashed the checking child (contained)\n", g_contained_crashes);
  ::unlink(g_path.c_str());
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  g_path = "/tmp/vlic-fuzz-vdb-" + std::to_string(::getpid()) + ".vdb";
  const char* in_process = std::getenv("VLIC_FUZZ_VDB_IN_PROCESS");
  vlic::scene::internal::set_vdb_containment(!(in_process && std::string(in_process) == "1"));
  std::atexit(report);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  {
    std::ofstream out(g_path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  }
  try {
    (void)vlic::scene::internal::read_vdb_file(g_path);
  } catch (const vlic::scene::SceneError& e) {
    const std::string what = e.what();
    if (what.find("in a child process") != std::string::npos || what.find("did not finish") != std::string::npos) {
      ++g_contained_crashes;
    }
  }
  return 0;
}
