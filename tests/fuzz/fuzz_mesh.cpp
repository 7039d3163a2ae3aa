// A scene's mesh file, read as serving reads it: read_mesh_file, whose Assimp import runs
// in the child process vlic-reader (a crash there is contained). The first byte picks the format (its
// value mod 3: OBJ, PLY, STL), the rest is the file. What must hold: this process never
// crashes, read_mesh_file returns a mesh or throws SceneError, and a mesh it returns has
// finite vertices, indices in range and no degenerate triangle.
#include "fuzz_check.h"
#include "vlic/scene/mesh_file.h"

#include <unistd.h>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>

namespace {

std::string g_base;
unsigned long g_contained_crashes = 0;  // children that died on an input (contained)

void report() {
  std::fprintf(stderr, "fuzz_mesh: %lu inputs crashed the importing child (contained)\n", g_contained_crashes);
  for (const char* ext : {".obj", ".ply", ".stl"}) ::unlink((g_base + ext).c_str());
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  g_base = "/tmp/vlic-fuzz-mesh-" + std::to_string(::getpid());
  std::atexit(report);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  static const char* const kExt[] = {".obj", ".ply", ".stl"};
  const std::string path = g_base + kExt[data[0] % 3];
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data + 1), static_cast<std::streamsize>(size - 1));
  }
  try {
    // A small triangle cap: the fuzzer's inputs are small, the cap's checks are what count.
    const vlic::flow::TriMesh m = vlic::scene::read_mesh_file(path, 1 << 20, 100000);
    for (const auto& p : m.positions) {
      vlic::fuzz::check(std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z), "finite vertices");
    }
    for (const auto& t : m.triangles) {
      for (const std::uint32_t i : t) vlic::fuzz::check(i < m.positions.size(), "indices in range");
      vlic::fuzz::check(t[0] != t[1] && t[1] != t[2] && t[2] != t[0], "no degenerate triangle");
    }
  } catch (const vlic::scene::SceneError& e) {
    const std::string what = e.what();
    if (what.find("in a child process") != std::string::npos || what.find("did not finish") != std::string::npos) {
      ++g_contained_crashes;
    }
  }
  return 0;
}
