// The vector field a bake starts from: an analytic field sampled on the scene's grid, or
// a grid read from an OpenVDB file and resampled onto it.
#pragma once

#include "vlic/flow/volume.h"
#include "vlic/scene/scene_desc.h"

#include <functional>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace vlic::scene {

struct FieldSource {
  flow::VectorVolume field;  // world units per unit time, at the voxel centres
  flow::Placement placement;
  std::optional<flow::ByteVolume> mask;          // 1 where the field is defined / inside the VOI grid
  std::optional<flow::ScalarVolume> voi_scalar;  // the scene's voi.scalar grid, resampled
  // The scene's field.scalar_grids, resampled, in their order (none with a ScalarSink).
  std::vector<std::pair<std::string, flow::ScalarVolume>> scalars;
};

/// Takes each scalar grid as soon as it is resampled (its name and values), so that only
/// one of them is held as floats at a time.
using ScalarSink = std::function<void(const std::string& name, flow::ScalarVolume&& values)>;

/// Builds the scene's field at `s.resolution`. For a VDB field: the grid named
/// `s.field.grid` (Vec3s or Vec3d) is resampled trilinearly in its own index space; a
/// dense voxel whose interpolation would touch an undefined (fill-valued or non-finite)
/// voxel is itself undefined and masked, so fill values never leak into the field; the
/// box is the grid's active voxel-edge box unless the scene gives one. Throws SceneError
/// naming the file and the problem (missing file or grid, wrong type, corrupt file,
/// absurd size); all but the vector grid's type are checked before the dense volumes are
/// allocated (the file itself, at most 2 GiB, is read first). When the scene's
/// `voi.scalar` names a grid (anything but "speed"), that float grid of the same file is
/// resampled trilinearly into `voi_scalar`; each of `field.scalar_grids` likewise into
/// `scalars`, or handed to `sink` when one is given, unless `with_scalar` is false (the
/// bake does not need them; the grids are checked anyway). In all, a voxel whose
/// interpolation touches an undefined value (non-finite, or `field.undefined_value`) is NaN.
[[nodiscard]] FieldSource load_field(const SceneDesc& s, bool with_scalar = true, const ScalarSink& sink = {});

}  // namespace vlic::scene
