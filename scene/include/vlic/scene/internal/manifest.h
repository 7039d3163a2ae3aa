// A bundle's manifest.json as plain data (scene/src/bundle_io.cpp). Private to scene/ and
// its tests. Parsing and checking the manifest is kept apart from reading the bundle's
// files so that it can be tested, and fuzzed (tests/fuzz/fuzz_manifest.cpp), from bytes.
#pragma once

#include "vlic/scene/bundle.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace vlic::scene::internal {

inline constexpr std::uintmax_t kMaxManifestBytes = 1 << 20;  // read_bundle refuses larger files

/// What read_bundle takes from a manifest, checked. The volumes come from the files it
/// names, read only after their sizes and digests match these.
struct Manifest {
  std::string scene_name;
  std::string hash;  // bake_hash() of the scene the bundle was baked from
  flow::Dims dims;   // passed flow::check_dims
  flow::Placement placement;
  flow::QuantizeWindow window;  // finite, lo < hi
  std::vector<StageTiming> timings;
  flow::LicStats lic_stats;
  bool has_mask = false;               // a "voi" grid is listed
  std::uintmax_t lic_bytes = 0;        // lic.vdb's size, bytes
  std::string lic_digest;              // lic.vdb's FNV-1a 64, hex (file_digest)
  nlohmann::json files;                // the "files" object, for read_time_data
  std::optional<nlohmann::json> time;  // the "time" section; read_time_data checks it
};

/// Parses and checks manifest text read from `dir`/manifest.json. Throws SceneError only,
/// with read_bundle's messages: "<dir>/manifest.json: not valid JSON: ...",
/// "<dir>: manifest.dims: out of range", "<dir>/manifest.json: malformed manifest: ...".
/// Touches no file; linear in the text's size.
[[nodiscard]] Manifest parse_manifest(std::string_view text, const std::filesystem::path& dir);

}  // namespace vlic::scene::internal
