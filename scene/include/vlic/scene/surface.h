// Opaque geometry a scene can show with its volume (paper §8, Fig. 15): the boundary of
// a region of voxels, such as the volume of interest's wall or an obstacle, extracted
// with OpenVDB's volume-to-mesh. Triangles in world units.
#pragma once

#include "vlic/flow/volume.h"

#include <glm/vec3.hpp>

#include <cstdint>
#include <vector>

namespace vlic::scene {

struct TriangleMesh {
  std::vector<glm::vec3> positions;    // world units
  std::vector<glm::vec3> normals;      // unit, per vertex (area-weighted face normals)
  std::vector<std::uint32_t> indices;  // three per triangle
};

/// Sets `m.normals` from its positions and indices: per vertex, the sum of its triangles'
/// face normals weighted by their area, made unit (+z where that sum is zero).
void set_vertex_normals(TriangleMesh& m);

/// The iso-surface at 1/2 of `region` (non-zero voxels inside), placed by `placement`
/// (voxel centres at origin + (i + 0.5) * spacing). Closed where the region lies inside
/// the box; where it reaches a face of the box it stays open there (no caps on the faces,
/// which would hide the inside). `adaptivity` in [0, 1] merges coplanar faces (OpenVDB's
/// adaptive meshing; 0 keeps every face). Empty for an empty region.
[[nodiscard]] TriangleMesh region_surface(const flow::ByteVolume& region, const flow::Placement& placement,
                                          double adaptivity = 0.0);

}  // namespace vlic::scene
