// Scene descriptions: scene.json parsed into plain structs. Nothing here allocates volumes.
#pragma once

#include "vlic/flow/lic.h"
#include "vlic/flow/volume.h"

#include <glm/vec3.hpp>

#include <cstdint>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <string_view>

namespace vlic::scene {

/// A scene file or bundle that cannot be used; the message says what and where.
class SceneError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct FieldDesc {
  std::string kind = "analytic";  // "analytic"
  std::string name = "cavity";    // analytic field name, see flow::analytic_field_names()
  friend bool operator==(const FieldDesc&, const FieldDesc&) = default;
};

struct NoiseDesc {
  std::string kind = "white";  // "white"
  std::uint64_t seed = 1;
  friend bool operator==(const NoiseDesc&, const NoiseDesc&) = default;
};

/// The initial camera of every session that opens the scene (world units).
struct ViewDesc {
  glm::dvec3 eye{2.2, 1.6, 2.6};
  glm::dvec3 target{0.5, 0.5, 0.5};
  glm::dvec3 up{0.0, 1.0, 0.0};
  double fov_deg = 30.0;  // vertical field of view, degrees, (0, 180)
  friend bool operator==(const ViewDesc&, const ViewDesc&) = default;
};

struct SceneDesc {
  std::string name;                      // [A-Za-z0-9_-]{1,64}
  FieldDesc field;
  flow::Dims resolution{128, 128, 128};  // voxels of the LIC volume
  glm::dvec3 box_min{0.0};               // world-space domain of the field
  glm::dvec3 box_max{1.0};
  flow::LicOptions lic;
  NoiseDesc noise;
  ViewDesc view;

  /// World placement of the LIC volume's voxels.
  [[nodiscard]] flow::Placement placement() const;
};

/// Limits on scene files, checked before anything is allocated.
inline constexpr std::size_t kMaxSceneFileBytes = 1 << 20;

/// Parses scene JSON text. Throws SceneError naming the JSON path and what is wrong
/// (`"lic.step_voxels: must be in (0, 4]"`). Unknown keys are rejected.
[[nodiscard]] SceneDesc parse_scene(std::string_view json_text, std::string_view origin = "scene");

/// Reads and parses a scene file.
[[nodiscard]] SceneDesc load_scene_file(const std::filesystem::path& file);

/// True for a name a client may use: [A-Za-z0-9_-]{1,64}; never a path.
[[nodiscard]] bool is_valid_scene_name(std::string_view name);

/// Hex digest of everything that affects the bake (field, resolution, box, LIC and noise
/// parameters, bake format version) and nothing else: a scene that changes only its
/// view keeps its hash.
[[nodiscard]] std::string bake_hash(const SceneDesc& s);

}  // namespace vlic::scene
