// Scene descriptions: scene.json parsed into plain structs. Nothing here allocates volumes.
#pragma once

#include "vlic/flow/lic.h"
#include "vlic/flow/subset.h"
#include "vlic/flow/time_surface.h"
#include "vlic/flow/volume.h"

#include <glm/vec3.hpp>

#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace vlic::scene {

/// A scene file or bundle that cannot be used; the message says what and where.
class SceneError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// How many scalar grids a scene may name (with the speed they fill the renderer's aux slots).
inline constexpr int kMaxScalarGrids = 7;

struct FieldDesc {
  std::string kind = "analytic";  // "analytic" or "vdb"
  // analytic:
  std::string name = "cavity";           // see flow::analytic_field_names()
  std::map<std::string, double> params;  // field parameters, see docs/fields.md
  // vdb:
  std::filesystem::path file;  // resolved against the scene file's directory
  std::string grid;            // Vec3s or Vec3d grid of velocities (world units)
  std::string voi_grid;        // optional float grid: > 0.5 is inside the VOI
  // Float grids shown beside the LIC (not baked): the render-time VOI and fusion each pick
  // one of them or the speed. JSON "scalar_grids": [names], or "scalar_grid": one name;
  // at most kMaxScalarGrids, distinct.
  std::vector<std::string> scalar_grids;
  std::optional<double> undefined_value;  // a fill value marking undefined vectors
  friend bool operator==(const FieldDesc&, const FieldDesc&) = default;
};

struct NoiseDesc {
  std::string kind = "white";  // "white" or "sparse"
  std::uint64_t seed = 1;
  double density = 0.01;     // sparse: spot centres per voxel, (0, 1]
  double spot_radius = 1.5;  // sparse: voxels, [0.5, 16]
  int levels = 0;            // 0: full range; else gray levels in [2, 256] (paper §8)
  friend bool operator==(const NoiseDesc&, const NoiseDesc&) = default;
};

/// A volume of interest from a scalar range, applied to the field before LIC (paper §5).
struct VoiDesc {
  std::string scalar;  // "" (none), "speed", or a float grid of the VDB field's file
  double min = 0.0;
  double max = 1e300;
  friend bool operator==(const VoiDesc&, const VoiDesc&) = default;
};

struct LicDesc {
  std::string method = "direct";  // "direct" (reference) or "fast" (FastLIC)
  flow::LicOptions options;
};

/// Time surfaces for animation (paper §6, §7): present only in scenes that animate; a
/// scene without this section bakes, loads and renders none of it. JSON section
/// "time_surfaces":
///   {"seed": {"shape": "rectangle", "centre": [x,y,z], "normal": [x,y,z], "u_axis": [x,y,z],
///             "extent": [w,h], "resolution": [ru,rv]}
///          | {"shape": "sphere", "centre": [x,y,z], "radius": r, "subdivisions": n}
///          | {"shape": "box", "centre": [x,y,z], "size": [su,sw,sn], "normal": [..],
///             "u_axis": [..], "resolution": r}   (closed; default axis-aligned, r = 8)
///          | {"shape": "auto", "point": [x,y,z], "resolution": n},
///    "dt": 0.05, "steps": 16, "substeps": 4, "max_edge": 0.05, "bits": 3,
///    "subsets": "eulerian" | "lagrangian", "simplify": 0.002,
///    "priority": "earliest" | "latest" | {"first": [k, ...], "then": "earliest" | "latest"}}
/// "seed" and its "shape" are required; every other key defaults to the value below (the
/// seed's to flow::SeedShape's). "max_edge" absent parses as 0: four voxels of the bake
/// grid's smallest spacing, resolved at bake. "priority" (Lagrangian subsets only; default
/// "earliest"): which closed time volume takes a voxel where several overlap
/// (flow::SubsetPriority; volume k lies between surfaces k and k + 1).
struct TimeSurfacesDesc {
  flow::SeedShape seed;  // for "auto": filled in at bake through seed_through()
  bool seed_auto = false;
  glm::dvec3 seed_point{0.5};        // "auto": the point the seed passes through
  int seed_resolution = 16;          // "auto": quads per side, [1, 1024]
  flow::TimeSurfaceOptions options;  // dt, steps (<= 254), substeps, max_edge (world units; 0: auto)
  int bits = 3;                      // subset index bits of the colour-table animation, [1, 5] (paper: 3 or 4)
  bool lagrangian_subsets = false;   // subsets from the closed volumes instead of tau
  flow::SubsetPriority priority;     // where Lagrangian volumes overlap (default: earliest wins)
  double simplify = 0.002;           // closed meshes: simplification error, fraction of the box diagonal, [0, 0.1]
  friend bool operator==(const TimeSurfacesDesc&, const TimeSurfacesDesc&) = default;
};

/// The initial camera of every session that opens the scene (world units). Without an
/// `eye` the server frames the scene's box (renderer::frame_box, along eye - target of
/// these defaults); without a `target` it aims at the box's centre.
struct ViewDesc {
  glm::dvec3 eye{2.2, 1.6, 2.6};
  glm::dvec3 target{0.5, 0.5, 0.5};
  bool eye_given = false;     // the scene file names "eye"
  bool target_given = false;  // ... and "target"
  glm::dvec3 up{0.0, 1.0, 0.0};
  double fov_deg = 30.0;  // vertical field of view, degrees, (0, 179]
  // The first transfer function of a session: a preset's name ("opaque",
  // "semi-transparent"; the server checks it when it loads the scene), placed from the
  // scene's histogram; empty: the renderer's default table.
  std::string preset;
  friend bool operator==(const ViewDesc&, const ViewDesc&) = default;
};

/// How many meshes a scene may name, and how many of them may clip (each clip solid keeps
/// a byte per voxel of the LIC volume).
inline constexpr int kMaxSceneMeshes = 8;
inline constexpr int kMaxClipMeshes = 4;

/// A mesh file shown with the volume or clipping it (paper §5, §7, §8). JSON, in the list
/// "meshes": {"name": "casing", "file": "casing.stl", "scale": 1, "translate": [x,y,z],
/// "clip": false, "show": true, "color": [r,g,b]}. Not part of the bake: a scene that
/// changes only its meshes keeps its hash.
struct MeshDesc {
  std::string name;                  // [A-Za-z0-9_-]{1,64}, distinct within the scene
  std::filesystem::path file;        // .obj, .ply or .stl, resolved against the scene file's directory
  double scale = 1.0;                // file units to world units, > 0
  glm::dvec3 translate{0.0};         // world units, added after scaling
  bool clip = false;                 // a clip solid: must be closed (checked at load)
  bool show = true;                  // drawn from a session's start
  glm::dvec3 color{0.8, 0.75, 0.7};  // linear RGB, [0, 1]: its colour until a view sets one
  friend bool operator==(const MeshDesc&, const MeshDesc&) = default;
};

struct SceneDesc {
  std::string name;  // [A-Za-z0-9_-]{1,64}
  FieldDesc field;
  flow::Dims resolution{128, 128, 128};  // voxels of the LIC volume
  glm::dvec3 box_min{0.0};               // world-space domain of the field
  glm::dvec3 box_max{1.0};
  bool box_given = false;  // else a VDB field's own box
  LicDesc lic;
  NoiseDesc noise;
  VoiDesc voi;
  ViewDesc view;
  std::optional<TimeSurfacesDesc> time_surfaces;  // only scenes that animate
  std::vector<MeshDesc> meshes;                   // at most kMaxSceneMeshes
  std::filesystem::path base_dir = ".";           // directory of the scene file

  /// World placement of the LIC volume's voxels.
  [[nodiscard]] flow::Placement placement() const;
};

/// Limits on scene files, checked before anything is allocated.
inline constexpr std::size_t kMaxSceneFileBytes = 1 << 20;
/// A VDB field file larger than this is refused, by bake_hash (which reads every byte of
/// it) before any byte is read, and by load_field (the limit of its read_vdb_file).
inline constexpr std::uintmax_t kMaxFieldFileBytes = std::uintmax_t{2} << 30;

/// Parses scene JSON text; relative paths resolve against `base_dir`. Throws SceneError naming the
/// JSON path and what is wrong (`"lic.step_voxels: must be in (0, 4]"`). Unknown keys are rejected.
[[nodiscard]] SceneDesc parse_scene(std::string_view json_text, std::string_view origin = "scene",
                                    const std::filesystem::path& base_dir = ".");

/// Reads and parses a scene file.
[[nodiscard]] SceneDesc load_scene_file(const std::filesystem::path& file);

/// True for a name a client may use: [A-Za-z0-9_-]{1,64}; never a path.
[[nodiscard]] bool is_valid_scene_name(std::string_view name);

/// Hex digest of everything that affects the bake (field and its parameters, the bytes of
/// a VDB field file, resolution, box, VOI, LIC and noise parameters, time surfaces, bake
/// format version) and nothing else: a scene that changes only its view keeps its hash.
///
/// A VDB field file's bytes are read once per version of the file: the process keeps the
/// digest of each file (the last 1024) by its device, inode, size, modification and
/// status-change times (nanoseconds), so listing or loading a scene of a 2 GiB field
/// reads it once, not at every request. Any write or rename changes the status-change
/// time, which no tool can set back.
[[nodiscard]] std::string bake_hash(const SceneDesc& s);

/// How often bake_hash read a field file's bytes, and how often its cache answered.
struct FieldDigestStats {
  std::uint64_t reads = 0;
  std::uint64_t hits = 0;
};
[[nodiscard]] FieldDigestStats field_digest_stats();

}  // namespace vlic::scene
