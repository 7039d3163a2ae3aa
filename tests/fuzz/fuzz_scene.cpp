// Scene files (scenes/*.json, and load_scene's choice among them): parse_scene must return
// a SceneDesc or throw SceneError. Any other exception escapes and libFuzzer reports it.
// parse_scene touches no file (relative paths are only resolved), so nothing is read here.
#include "vlic/scene/scene_desc.h"

#include <cstddef>
#include <cstdint>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    (void)vlic::scene::parse_scene(text, "fuzz", "/nonexistent");
  } catch (const vlic::scene::SceneError&) {
  }
  return 0;
}
