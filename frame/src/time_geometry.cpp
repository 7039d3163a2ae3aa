#include "vlic/frame/time_geometry.h"

#include <glm/geometric.hpp>

#include <cmath>
#include <string>

namespace vlic::frame {

std::vector<glm::vec3> vertex_normals(const flow::TriMesh& mesh) {
  std::vector<glm::dvec3> sum(mesh.positions.size(), glm::dvec3(0.0));
  for (const auto& t : mesh.triangles) {
    const glm::dvec3 &a = mesh.positions[t[0]], &b = mesh.positions[t[1]], &c = mesh.positions[t[2]];
    const glm::dvec3 n = glm::cross(b - a, c - a);  // twice the area, along the normal
    for (const std::uint32_t v : t) sum[v] += n;
  }
  std::vector<glm::vec3> out(sum.size());
  for (std::size_t i = 0; i < sum.size(); ++i) {
    const double len = glm::length(sum[i]);
    out[i] = len > 0.0 && std::isfinite(len) ? glm::vec3(sum[i] / len) : glm::vec3(0.0f, 0.0f, 1.0f);
  }
  return out;
}

namespace {
// Appends `mesh` in `color` to `out`.
void append(TimeGeometryMesh& out, const flow::TriMesh& mesh, const glm::vec3& color) {
  const auto base = static_cast<std::uint32_t>(out.vertices.size());
  const std::vector<glm::vec3> normals = vertex_normals(mesh);
  for (std::size_t i = 0; i < mesh.positions.size(); ++i) {
    out.vertices.push_back({glm::vec3(mesh.positions[i]), normals[i], color});
  }
  for (const auto& t : mesh.triangles) {
    for (const std::uint32_t v : t) out.indices.push_back(base + v);
  }
}
}  // namespace

TimeGeometryMesh time_geometry_mesh(const scene::Bundle& bundle, const TimeGeometryKey& key,
                                    const flow::TriMesh* volume) {
  if (!bundle.time) throw ViewError("time_geometry: this scene has no time surfaces");
  const flow::TimeSurfaces& ts = bundle.time->surfaces;
  auto color_of = [&](int k) {
    const std::array<float, 3> c = key.color ? *key.color : time_hue(k, ts.steps());
    return glm::vec3(c[0], c[1], c[2]);
  };
  TimeGeometryMesh out;
  if (key.volume) {
    if (!volume) throw ViewError("time_geometry: the closed time volume's mesh is missing");
    append(out, *volume, color_of(key.volume->first));
    return out;
  }
  for (const int k : key.surfaces) {
    if (k < 0 || k > ts.steps()) {
      throw ViewError("time_geometry: surface " + std::to_string(k) + " is not in [0, " + std::to_string(ts.steps()) +
                      "]");
    }
    append(out, ts.surface(k), color_of(k));
  }
  return out;
}

std::optional<TimeGeometryKey> scene_time_geometry(const LoadedScene& scene,
                                                   const std::optional<protocol::AnimationCmd>& anim,
                                                   const std::optional<protocol::TimeGeometryCmd>& g) {
  const scene::Bundle* b = scene.bundle.get();
  return apply_time_geometry(anim, g, scene.time, [b](int k) {
    return b && b->time ? static_cast<long>(b->time->surfaces.triangles.at(static_cast<std::size_t>(k)).size()) : 0L;
  });
}

void check_time_geometry_with_clip(const std::optional<TimeGeometryKey>& geometry, bool stencil) {
  if (geometry && geometry->opacity < 1.0f && stencil) {
    throw ViewError(
        "time_geometry.opacity: translucent time geometry and stencil clipping do not go together (both order the "
        "slices' drawing); use clip_geometry's texture method, or opacity 1");
  }
}

}  // namespace vlic::frame
