// The second volume a scene offers the renderer (render-time volume of interest and
// fusion): the flow speed, quantised linearly from 0 to the field's largest speed.
#pragma once

#include "vlic/flow/time_surface.h"
#include "vlic/flow/volume.h"
#include "vlic/renderer/renderer.h"
#include "vlic/scene/bundle.h"
#include "vlic/scene/surface.h"
#include "vlic/server/view_translate.h"

#include <array>
#include <cstdint>
#include <string>

namespace vlic::server {

struct AuxVolume {
  std::string name = "speed";
  flow::ByteVolume bytes;                 // round(255 * speed / scale)
  double scale = 0.0;                     // the speed that maps to 255 (the largest); 0: all zero
  std::array<std::uint64_t, 256> histogram{};
};

/// |v| of every voxel; non-finite vectors count as speed 0 (outside any range above 0).
[[nodiscard]] AuxVolume speed_volume(const flow::VectorVolume& field);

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

/// A closed time volume uploaded for stencil clipping (with its CPU copy, for slab sorting).
[[nodiscard]] renderer::GpuMesh upload_clip_volume(renderer::VolumeRenderer& r, const flow::TriMesh& mesh);

/// What the bundle offers for animation: its time surfaces' count, step and subset bits
/// (volumes 0 when it has none).
[[nodiscard]] inline TimeInfo time_info(const scene::Bundle& b) {
  if (!b.time) return {};
  return {b.time->surfaces.steps(), b.time->surfaces.dt, b.time->bits};
}

}  // namespace vlic::server
