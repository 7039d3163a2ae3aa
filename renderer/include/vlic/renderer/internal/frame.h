// What the renderer works out for a frame on the CPU, beside check_view() and
// frame_matrices() (renderer.h): no GL, so that tests can call it without a context.
#pragma once

#include "vlic/renderer/renderer.h"

#include <glm/vec3.hpp>
#include <glm/vec4.hpp>

namespace vlic::renderer {

[[nodiscard]] bool finite3(const glm::dvec3& v);

/// A bound of the mesh shader's u_slab that no depth reaches: (-kNoSlabDepth, kNoSlabDepth)
/// draws a mesh whole.
inline constexpr float kNoSlabDepth = 3.0e38f;

/// The pixel rectangle [x0, x1) x [y0, y1) (x, y, z, w) covering the box [lo, hi] on a
/// w x h screen, a pixel of margin around it, or the whole viewport where a corner is not
/// in front of the eye.
[[nodiscard]] glm::ivec4 screen_rect(const FrameMatrices& m, const glm::dvec3& lo, const glm::dvec3& hi, int w, int h);

/// Whether a frame reads the packed volume: only the colour-table animation and texture
/// clipping need its arrival times; every other frame of a packed volume reads `unpacked`.
[[nodiscard]] bool reads_packed(const GpuVolume& vol, const ViewState& view);

}  // namespace vlic::renderer
