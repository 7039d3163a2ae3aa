// The vector field a bake starts from: an analytic field sampled on the scene's grid, or
// a grid read from an OpenVDB file and resampled onto it.
#pragma once

#include "vlic/flow/volume.h"
#include "vlic/scene/scene_desc.h"

#include <optional>

namespace vlic::scene {

struct FieldSource {
  flow::VectorVolume field;  // world units per unit time, at the voxel centres
  flow::Placement placement;
  std::optional<flow::ByteVolume> mask;          // 1 where the field is defined / inside the VOI grid
  std::optional<flow::ScalarVolume> voi_scalar;  // the scene's voi.scalar grid, resampled
  std::optional<flow::ScalarVolume> scalar;      // the scene's field.scalar_grid, resampled
};

/// Builds the scene's field at `s.resolution`. For a VDB field: the grid named
/// `s.field.grid` (Vec3s or Vec3d) is resampled trilinearly in its own index space; a
/// dense voxel whose interpolation would touch an undefined (fill-valued or non-finite)
/// voxel is itself undefined and masked, so fill values never leak into the field; the
/// box is the grid's active voxel-edge box unless the scene gives one. Throws SceneError
/// naming the file and the problem (missing file or grid, wrong type, corrupt file,
/// absurd size); all but the vector grid's type are checked before the dense volumes are
/// allocated (the file itself, at most 2 GiB, is read first). When the scene's
/// `voi.scalar` names a grid (anything but "speed"), that float grid of the same file is
/// resampled trilinearly into `voi_scalar`; `field.scalar_grid` likewise into `scalar`
/// unless `with_scalar` is false (the bake does not need it; the grid is checked anyway).
/// In both, a voxel whose interpolation touches an undefined value (non-finite, or
/// `field.undefined_value`) is NaN.
[[nodiscard]] FieldSource load_field(const SceneDesc& s, bool with_scalar = true);

}  // namespace vlic::scene
