// The scalar volumes a scene offers the renderer (render-time volume of interest and
// fusion, each picking one): the scene's own scalar grids (`field.scalar_grids`: an
// anatomy, a temperature) and the flow speed, each quantised linearly to 8 bits.
#pragma once

#include "vlic/flow/time_surface.h"
#include "vlic/flow/volume.h"
#include "vlic/frame/view_translate.h"
#include "vlic/renderer/renderer.h"
#include "vlic/scene/bundle.h"
#include "vlic/scene/field_source.h"
#include "vlic/scene/surface.h"
#include "vlic/scene/time_volume.h"

#include <array>
#include <cstdint>
#include <string>

namespace vlic::frame {

struct AuxVolume {
  std::string name = "speed";
  // The speed: round(255 t), t = (value - lo) / (hi - lo); a scalar grid: 1 + round(254 t)
  // and 0 for undefined (non-finite) voxels only (AuxScale::undefined_zero).
  flow::ByteVolume bytes;
  AuxScale scale;
  std::array<std::uint64_t, 256> histogram{};
  std::size_t undefined = 0;  // non-finite voxels
};

/// |v| of every voxel over [0, the largest speed]; non-finite vectors count as speed 0
/// (outside any range above 0).
[[nodiscard]] AuxVolume speed_volume(const flow::VectorVolume& field);

/// A scalar volume named `name` over [its smallest, its largest finite value] on bytes
/// 1..255; non-finite values (undefined, such as a grid's NaN voxels) and only they map
/// to 0, which no voi range and no fusion table shows.
[[nodiscard]] AuxVolume scalar_volume(std::string name, const flow::ScalarVolume& scalar);

/// The scene's scalar of `a`: its name, scale and histogram (its bytes stay in `a`).
[[nodiscard]] SceneScalar scene_scalar(const AuxVolume& a);

/// The surface a scene shows with its volume: the wall of its volume of interest when it
/// has one, else the boundary of the voxels where the flow is exactly zero (an obstacle,
/// such as the `cylinder` field's) when there are at least 8 of them; else empty.
[[nodiscard]] scene::TriangleMesh scene_surface(const scene::Bundle& bundle, const flow::VectorVolume& field);

/// The scene's volume on the GPU: with Eulerian subsets and at most 32 steps, packed with
/// its arrival times (VolumeRenderer::upload_packed: animation and time windows cost no
/// fetch of their own); otherwise with time surfaces, the LIC plus the subset and
/// arrival-time textures; else the LIC alone.
/// Call on the thread where the renderer's context is current.
[[nodiscard]] renderer::GpuVolume upload_scene_volume(renderer::VolumeRenderer& r, const scene::Bundle& b);

/// The closed time volume `key` of `bundle` (scene::clip_volume or box_clip_volume:
/// joined, checked and simplified, with its figures). Throws ViewError when the bundle has
/// no time surfaces.
[[nodiscard]] scene::ClipVolume clip_volume_of(const scene::Bundle& bundle, const ClipVolumeKey& key);

/// A closed time volume uploaded for stencil clipping (with its CPU copy, for slab sorting).
[[nodiscard]] renderer::GpuMesh upload_clip_volume(renderer::VolumeRenderer& r, const flow::TriMesh& mesh);

/// What the bundle offers for animation: its time surfaces' count, step and subset bits
/// (volumes 0 when it has none).
[[nodiscard]] inline TimeInfo time_info(const scene::Bundle& b) {
  if (!b.time) return {};
  return {b.time->surfaces.steps(), b.time->surfaces.dt, b.time->bits};
}

}  // namespace vlic::frame
