// Baking a scene into a bundle, and the bundle on disk: the LIC volume as an OpenVDB
// grid (`lic.vdb`, FloatGrid "lic") plus `manifest.json`.
#pragma once

#include "vlic/flow/lic.h"
#include "vlic/flow/quantize.h"
#include "vlic/flow/subset.h"
#include "vlic/flow/time_surface.h"
#include "vlic/flow/volume.h"
#include "vlic/scene/scene_desc.h"

#include <array>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace vlic::scene {

struct StageTiming {
  std::string stage;
  double seconds = 0.0;
};

/// The animation data of a scene with time surfaces (SceneDesc::time_surfaces).
struct TimeData {
  flow::TimeSurfaces surfaces;  // surfaces 0..K, every vertex at every step
  flow::ScalarVolume tau;       // arrival time per voxel (flow::kNotReached where none)
  flow::ByteVolume subsets;     // the scene's subsets (Eulerian or Lagrangian), 0 = none
  bool lagrangian = false;      // `subsets` are the Lagrangian ones (else floor(tau / dt) + 1)
  int bits = 3;                 // subset index bits of the colour-table animation
  double simplify = 0.002;      // closed meshes' simplification error, fraction of the box diagonal
  // Lagrangian against Eulerian subsets, made only by a bake asked for it
  // (BakeOptions::compare_subsets): serving needs one form, the scene's.
  std::optional<flow::SubsetAgreement> agreement;
};

/// A baked scene in memory: everything the renderer needs, nothing it does not.
struct Bundle {
  std::string scene_name;
  std::string hash;  // bake_hash() of the scene it was baked from
  flow::Placement placement;
  flow::ScalarVolume lic;                      // float LIC, as baked
  std::optional<flow::ByteVolume> mask;        // volume of interest (1 inside), when the scene has one or
                                               // the field has undefined (non-finite) vectors
  flow::QuantizeWindow window;                 // contrast window of the 8-bit volume (inside the mask)
  flow::ByteVolume lic8;                       // quantize(lic, window, mask): 0 = outside the VOI
  std::array<std::uint64_t, 256> histogram{};  // of lic8
  std::vector<StageTiming> timings;            // of the bake
  flow::LicStats lic_stats;                    // of the bake
  std::optional<TimeData> time;                // only scenes with time surfaces
  int slab_planes = 0;  // planes a slab of the bake that made it here (0: the whole volume at once); not stored
};

/// Progress of a bake: the stage's name and the fraction of it done, in [0, 1].
using BakeProgress = std::function<void(std::string_view stage, double fraction)>;

/// An estimate, from the volumes it allocates, of the host memory a bake of `s` holds at
/// its peak, bytes (checked once: `vlic-server bake` of the cavity at 256^3 peaked 353 MB,
/// 21 bytes a voxel, above its 135 MB without a bake; this says 23): per
/// voxel of the output grid, the sampled field (3 floats), the noise and the float LIC (a
/// float each), the 8-bit LIC and two masks; a VDB field's dense read beside its resampled copy (3 floats more);
/// time surfaces' arrival time, subsets and packed volume (8 bytes). Scalar grids are not
/// loaded by a bake (only their names and types are checked).
[[nodiscard]] std::uint64_t bake_memory_bytes(const SceneDesc& s);

/// Throws SceneError with both figures when bake_memory_bytes(s) exceeds `available`
/// bytes. bake() calls it with the machine's MemAvailable, when that is known (non-zero),
/// before it allocates any volume.
void check_bake_memory(const SceneDesc& s, std::uint64_t available);

/// The machine's available memory (MemAvailable of /proc/meminfo), bytes; 0 when unknown.
[[nodiscard]] std::uint64_t available_memory_bytes();

/// What a bake makes beyond what serving needs, and the memory it may hold.
struct BakeOptions {
  // Both subset forms of a scene with time surfaces, and how far they agree
  // (TimeData::agreement; tests and benchmarks): the Lagrangian form costs a voxelisation
  // of every closed time volume, which a scene of Eulerian subsets does not need.
  bool compare_subsets = false;
  // The most host memory the bake's volumes may hold, bytes (the process's libraries and
  // the bundle's write come on top); 0: the machine's available memory. A bake whose
  // whole-volume estimate (bake_memory_bytes) is over it goes by slabs of planes where it
  // can (by default slabs that take at most three quarters of the available memory), else
  // it is refused with both figures before it allocates.
  std::uint64_t memory_limit = 0;
  // Slabs of this many planes whatever the memory (tests, benchmarks; FastLIC's rounded up
  // to its blocks); 0: whole, unless the limit asks for slabs.
  int slab_planes = 0;
};

/// A bake by slabs: an analytic field without time surfaces. Planes k0 <= k < k1 of the
/// LIC need the field and the noise only within flow::lic_reach_planes of them, so a
/// slab holds that window of both; the float LIC, the 8-bit LIC and the masks are held
/// whole (6 bytes a voxel). The result has the same bits as the whole bake's.
[[nodiscard]] bool bakes_by_slabs(const SceneDesc& s);

/// The host memory a bake of `s` by slabs of `planes` planes holds at its peak, bytes.
[[nodiscard]] std::uint64_t slab_bake_memory_bytes(const SceneDesc& s, int planes);

/// Runs the bake pipeline: sample the field, make the noise, LIC, quantise, and the time
/// data for a scene with time surfaces (its own subset form only, unless `opt` asks for
/// both). `field_out`, when given, receives the sampled field (load_field's, without the
/// scalar grid), so that a caller who needs it too does not sample or resample it again;
/// a bake by slabs never holds the whole field, and leaves it empty. By slabs when
/// `opt.slab_planes` says so, or when the whole bake would exceed `opt.memory_limit` (or
/// the available memory) and the scene bakes_by_slabs: the most planes a slab that fits.
/// Throws SceneError before any allocation when neither fits.
[[nodiscard]] Bundle bake(const SceneDesc& s, const BakeProgress& progress = {},
                          flow::VectorVolume* field_out = nullptr, const BakeOptions& opt = {});

/// Writes `b` to directory `dir` through a temporary sibling and a rename, so that `dir`
/// never holds a partial bundle; an existing `dir` is removed just before the rename, so
/// for that moment there is none.
void write_bundle(const Bundle& b, const std::filesystem::path& dir);

/// Reads a bundle directory. Throws SceneError saying what is wrong (missing file,
/// malformed manifest, absurd size, grid of the wrong type or size).
[[nodiscard]] Bundle read_bundle(const std::filesystem::path& dir);

/// Where the bundle of `s` lives under a cache root: `<root>/<name>-<bake hash>`.
[[nodiscard]] std::filesystem::path bundle_dir(const std::filesystem::path& cache_root, const SceneDesc& s);

/// Loads the cached bundle of `s`, or bakes and writes it when there is none (or the
/// cached one cannot be read). `baked`, when given, tells which happened; `field_out`
/// receives the sampled field when it baked (see bake) and is left alone otherwise;
/// `rebaked_why` receives why a cached bundle that exists could not be used (empty when
/// none existed or it was used); a bake is made with `opt`. Before a bake, the partial bundles of dead processes
/// under `cache_root` are removed (remove_orphaned_partials).
[[nodiscard]] Bundle load_or_bake(const SceneDesc& s, const std::filesystem::path& cache_root,
                                  const BakeProgress& progress = {}, bool* baked = nullptr,
                                  flow::VectorVolume* field_out = nullptr, std::string* rebaked_why = nullptr,
                                  const BakeOptions& opt = {});

/// Removes the partial bundles (`NAME-HASH.tmp-PID`, written before the rename that
/// commits a bundle) and the old bundles moved aside for a new one (`NAME-HASH.old-PID`)
/// under `cache_root` whose process no longer runs: a kill -9 between the write and the
/// renames left them for ever. Returns the folders removed.
std::vector<std::filesystem::path> remove_orphaned_partials(const std::filesystem::path& cache_root);

}  // namespace vlic::scene
