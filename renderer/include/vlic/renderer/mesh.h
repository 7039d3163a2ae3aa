// The vertex of opaque triangle geometry drawn with the volume: arrow plots (paper §5,
// Fig. 14) and fused surfaces such as an obstacle or a vessel wall (paper §8, Fig. 15).
// Pure data; no GL.
#pragma once

#include <glm/vec3.hpp>

namespace vlic::renderer {

struct MeshVertex {
  glm::vec3 position;  // world units
  glm::vec3 normal;    // unit length, outward; used for a head-light when the mesh is lit
  glm::vec3 color;     // linear RGB, [0, 1] each
  friend bool operator==(const MeshVertex&, const MeshVertex&) = default;
};
static_assert(sizeof(MeshVertex) == 36, "MeshVertex is uploaded as 9 packed floats");

}  // namespace vlic::renderer
