#include "vlic/scene/surface.h"

#include "vlic/scene/internal/vdb_transform.h"

#include <openvdb/openvdb.h>
#include <openvdb/tools/VolumeToMesh.h>

#include <glm/geometric.hpp>

#include <algorithm>
#include <stdexcept>

namespace vlic::scene {

void set_vertex_normals(TriangleMesh& m) {
  // Area-weighted (the cross product's length is twice the area).
  m.normals.assign(m.positions.size(), glm::vec3(0.0f));
  for (std::size_t t = 0; t + 2 < m.indices.size(); t += 3) {
    const glm::vec3 &a = m.positions[m.indices[t]], &b = m.positions[m.indices[t + 1]],
                    &c = m.positions[m.indices[t + 2]];
    const glm::vec3 n = glm::cross(b - a, c - a);
    for (int v = 0; v < 3; ++v) m.normals[m.indices[t + v]] += n;
  }
  for (auto& n : m.normals) {
    const float len = glm::length(n);
    n = len > 0.0f ? n / len : glm::vec3(0.0f, 0.0f, 1.0f);
  }
}

TriangleMesh region_surface(const flow::ByteVolume& region, const flow::Placement& pl, double adaptivity) {
  if (!(adaptivity >= 0.0 && adaptivity <= 1.0)) throw std::invalid_argument("surface: adaptivity must be in [0, 1]");
  openvdb::initialize();
  auto grid = openvdb::FloatGrid::create(0.0f);
  // Index space is voxel space; the transform puts voxel centres where the placement does.
  grid->setTransform(internal::voxel_centre_transform(pl));
  auto acc = grid->getAccessor();
  const flow::Dims d = region.dims();
  bool any = false;
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 0; i < d.x; ++i) {
        if (region.at(i, j, k)) {
          acc.setValue(openvdb::Coord(i, j, k), 1.0f);
          any = true;
        }
      }
  TriangleMesh m;
  if (!any) return m;
  // A region that reaches the box's faces continues beyond them (one shell of clamped
  // copies), so that its surface does not close with caps lying on the faces, which would
  // hide everything inside; what lies outside the box is dropped below.
  auto clamp_at = [&](int i, int j, int k) {
    return region.at(std::clamp(i, 0, d.x - 1), std::clamp(j, 0, d.y - 1), std::clamp(k, 0, d.z - 1));
  };
  for (int k = -1; k <= d.z; ++k)
    for (int j = -1; j <= d.y; ++j)
      for (int i = -1; i <= d.x; ++i) {
        const bool shell = i < 0 || j < 0 || k < 0 || i >= d.x || j >= d.y || k >= d.z;
        if (shell && clamp_at(i, j, k)) acc.setValue(openvdb::Coord(i, j, k), 1.0f);
        if (!shell && i == 0 && i + 1 < d.x) i = d.x - 1;  // skip the interior of each row
      }
  std::vector<openvdb::Vec3s> points;
  std::vector<openvdb::Vec3I> tris;
  std::vector<openvdb::Vec4I> quads;
  openvdb::tools::volumeToMesh(*grid, points, tris, quads, 0.5, adaptivity);
  m.positions.reserve(points.size());
  for (const auto& p : points) m.positions.emplace_back(p.x(), p.y(), p.z());
  m.indices.reserve(3 * tris.size() + 6 * quads.size());
  // Keep the faces inside the box (with a tenth of a voxel of slack).
  const glm::dvec3 lo = pl.origin - 0.1 * pl.spacing;
  const glm::dvec3 hi = pl.origin + (glm::dvec3(d.vec()) + 0.1) * pl.spacing;
  auto inside = [&](std::uint32_t v) {
    const glm::dvec3 p(m.positions[v]);
    return p.x >= lo.x && p.y >= lo.y && p.z >= lo.z && p.x <= hi.x && p.y <= hi.y && p.z <= hi.z;
  };
  auto add = [&](std::uint32_t a, std::uint32_t b, std::uint32_t c) {
    if (inside(a) && inside(b) && inside(c)) m.indices.insert(m.indices.end(), {a, b, c});
  };
  for (const auto& t : tris) add(t[0], t[1], t[2]);
  for (const auto& q : quads) {
    add(q[0], q[1], q[2]);
    add(q[0], q[2], q[3]);
  }
  set_vertex_normals(m);
  return m;
}

}  // namespace vlic::scene
