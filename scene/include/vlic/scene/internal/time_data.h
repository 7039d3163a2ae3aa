// The bundle's time data on disk (scene/src/time_data.cpp). Private to scene/ and its
// tests; write_bundle() and read_bundle() call the two bundle-level functions.
//
// time.bin, the time surfaces, little-endian, no padding:
//   offset  bytes        field
//   0       8            magic "VLICTSF\0"
//   8       4            u32 version (1)
//   12      4            u32 flags: bit 0 = closed seed, other bits 0
//   16      8            f64 dt, finite, > 0
//   24      4            u32 steps K, [1, kMaxTimeSteps]
//   28      4            u32 vertices V, [1, kMaxTimeVertices]
//   32      64           8 x i64 TimeSurfaceReport: splits, swaps, left_domain, stalled,
//                        non_finite, vertex_limit_reached (0/1), vertices, triangles; all >= 0
//   96      4 (K+1)      u32 triangles per step T_k, [0, kMaxTimeTriangles]
//   ...     4 V          i32 born[v], [0, K]
//   ...     V            u8 state[v], a flow::VertexState
//   ...     24 V (K+1)   f64 positions, step-major then vertex, x y z; all finite
//   ...     12 sum T_k   u32 triangle indices, step-major; each < V
// The file's size must be exactly what the header implies; it is checked, with the
// counts' limits, before anything is allocated.
//
// time.vdb: FloatGrid "tau" (arrival time, +inf where not reached) and Int32Grid
// "subsets" ([0, K]), dense on the bundle's voxel grid with the same transform as lic.vdb.
#pragma once

#include "vlic/flow/time_surface.h"
#include "vlic/scene/bundle.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <filesystem>

namespace vlic::scene::internal {

inline constexpr const char* kTimeSurfacesFile = "time.bin";
inline constexpr const char* kTimeVolumesFile = "time.vdb";
inline constexpr std::uint32_t kTimeFileVersion = 1;
inline constexpr std::uint32_t kMaxTimeSteps = 1024;          // TimeSurfaceOptions::steps' range
inline constexpr std::uint32_t kMaxTimeVertices = 1u << 24;   // 16x the default vertex limit
inline constexpr std::uint32_t kMaxTimeTriangles = 1u << 25;  // per step
inline constexpr std::uintmax_t kMaxTimeFileBytes = std::uintmax_t{2} << 30;

/// Writes `ts` as time.bin (format above). Throws SceneError when it cannot, or when `ts`
/// is inconsistent (a step with a different vertex count, born/state of the wrong size).
void write_time_surfaces(const flow::TimeSurfaces& ts, const std::filesystem::path& file);

/// Reads and checks a time.bin. Throws SceneError naming the file and what is wrong
/// (truncated, bad magic or version, a count out of range, a non-finite position, an
/// index out of range, ...). TimeSurfaces::report is restored as written.
[[nodiscard]] flow::TimeSurfaces read_time_surfaces(const std::filesystem::path& file);

/// Writes time.bin and time.vdb of `t` into `dir`, adds their sizes and digests to
/// `files` (the manifest's "files" object) and returns the manifest's "time" section.
[[nodiscard]] nlohmann::json write_time_data(const TimeData& t, const flow::Placement& placement,
                                             const std::filesystem::path& dir, nlohmann::json& files);

/// Reads the time data a manifest's "time" section describes, after checking each file's
/// size and digest against `files`. `dims` are the bundle's (already checked).
[[nodiscard]] TimeData read_time_data(const nlohmann::json& section, const nlohmann::json& files,
                                      const std::filesystem::path& dir, const flow::Dims& dims);

}  // namespace vlic::scene::internal
