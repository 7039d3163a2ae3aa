// Stencil clipping's sorting of the clip mesh's triangles into the slabs between
// consecutive slices (VolumeRenderer::render with GeometryClipMethod::kStencil): plain CPU
// code, so that it can be tested without GL.
#pragma once

#include <glm/vec3.hpp>

#include <cstdint>
#include <span>
#include <vector>

namespace vlic::renderer {

/// Triangles by slab: slab k holds indices[3 * first[k], 3 * first[k + 1]), whole
/// triangles (3 indices each) in the mesh's order.
struct SlabBins {
  std::vector<std::uint32_t> first;  // planes.size() + 1 entries, first[0] = 0
  std::vector<std::uint32_t> indices;
};

/// Sorts the triangles `indices` (3 a triangle, into `positions`) into the slabs between
/// `planes`, depths along `forward` that descend (back to front): slab k is
/// [planes[k], planes[k - 1]), slab 0 reaching to infinity; below the last plane there is
/// none. A triangle goes into every slab that its depth range, widened by `pad` plus a
/// millionth of its depths' magnitude, reaches.
[[nodiscard]] SlabBins bin_into_slabs(std::span<const glm::vec3> positions, std::span<const std::uint32_t> indices,
                                      const glm::vec3& forward, std::span<const float> planes, float pad);

}  // namespace vlic::renderer
