// A bundle's manifest.json, as read_bundle checks it before it opens any other file of
// the bundle (a cache folder is writable by whoever can write the cache). parse_manifest
// must return a Manifest or throw SceneError.
#include "vlic/scene/internal/manifest.h"

#include <cstddef>
#include <cstdint>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  // read_bundle reads no larger manifest.
  if (size > vlic::scene::internal::kMaxManifestBytes) return 0;
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    (void)vlic::scene::internal::parse_manifest(text, "/nonexistent/bundle");
  } catch (const vlic::scene::SceneError&) {
  }
  return 0;
}
