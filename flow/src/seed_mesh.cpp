// The seed surfaces of the time surfaces: rectangles, boxes and icospheres as triangle
// meshes, and the rectangle fitted through a point across the flow.
#include "vlic/flow/time_surface.h"

#include "time_surface_util.h"

#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <map>
#include <numbers>
#include <unordered_map>
#include <utility>
#include <vector>

namespace vlic::flow {

namespace {

using internal::bad;
using internal::edge_key;
using internal::finite;
using internal::Tri;

// ---- Seeds -------------------------------------------------------------------------------

TriMesh rectangle_mesh(const SeedShape& s) {
  const glm::dvec3 n = glm::normalize(s.normal);
  const glm::dvec3 u = glm::normalize(s.u_axis - glm::dot(s.u_axis, n) * n);
  const glm::dvec3 v = glm::cross(n, u);  // (u, v, n) right-handed: u -> v is CCW seen from n
  const int ru = s.resolution.x, rv = s.resolution.y;
  TriMesh m;
  m.positions.reserve(static_cast<std::size_t>(ru + 1) * (rv + 1));
  for (int j = 0; j <= rv; ++j) {
    for (int i = 0; i <= ru; ++i) {
      const double fu = static_cast<double>(i) / ru - 0.5, fv = static_cast<double>(j) / rv - 0.5;
      m.positions.push_back(s.centre + fu * s.extent.x * u + fv * s.extent.y * v);
    }
  }
  m.triangles.reserve(static_cast<std::size_t>(2) * ru * rv);
  const auto id = [ru](int i, int j) { return static_cast<std::uint32_t>(j * (ru + 1) + i); };
  for (int j = 0; j < rv; ++j) {
    for (int i = 0; i < ru; ++i) {
      m.triangles.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      m.triangles.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  }
  return m;
}

// The box's surface lattice points (i, j, k) in [0, r]^3 with one coordinate 0 or r, each
// once; quads of each face split in two, wound outwards.
TriMesh box_mesh(const SeedShape& s) {
  const glm::dvec3 n = glm::normalize(s.normal);
  const glm::dvec3 u = glm::normalize(s.u_axis - glm::dot(s.u_axis, n) * n);
  const glm::dvec3 w = glm::cross(n, u);
  const int r = s.resolution.x;
  TriMesh m;
  std::map<std::array<int, 3>, std::uint32_t> index;
  const auto vertex = [&](std::array<int, 3> ijk) {
    const auto [it, fresh] = index.try_emplace(ijk, static_cast<std::uint32_t>(m.positions.size()));
    if (fresh) {
      const glm::dvec3 f = glm::dvec3(ijk[0], ijk[1], ijk[2]) / static_cast<double>(r) - 0.5;
      m.positions.push_back(s.centre + f.x * s.size.x * u + f.y * s.size.y * w + f.z * s.size.z * n);
    }
    return it->second;
  };
  for (int axis = 0; axis < 3; ++axis) {
    const int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
    for (const int side : {0, r}) {
      for (int i = 0; i < r; ++i) {
        for (int j = 0; j < r; ++j) {
          std::array<int, 3> q[4];
          for (int c = 0; c < 4; ++c) {
            q[c][axis] = side;
            q[c][a1] = i + ((c == 1 || c == 2) ? 1 : 0);
            q[c][a2] = j + ((c >= 2) ? 1 : 0);
          }
          const std::uint32_t v0 = vertex(q[0]), v1 = vertex(q[1]), v2 = vertex(q[2]), v3 = vertex(q[3]);
          // (a1, a2, axis) is a cyclic, right-handed order: CCW seen from +axis.
          if (side == r) {
            m.triangles.push_back({v0, v1, v2});
            m.triangles.push_back({v0, v2, v3});
          } else {
            m.triangles.push_back({v0, v2, v1});
            m.triangles.push_back({v0, v3, v2});
          }
        }
      }
    }
  }
  return m;
}

TriMesh icosphere_mesh(const SeedShape& s) {
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<glm::dvec3> unit = {{-1, t, 0},  {1, t, 0},  {-1, -t, 0}, {1, -t, 0}, {0, -1, t},  {0, 1, t},
                                  {0, -1, -t}, {0, 1, -t}, {t, 0, -1},  {t, 0, 1},  {-t, 0, -1}, {-t, 0, 1}};
  for (auto& p : unit) p = glm::normalize(p);
  std::vector<Tri> tris = {{0, 11, 5},  {0, 5, 1},  {0, 1, 7},  {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
                           {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
                           {3, 8, 9},   {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  // Each level splits every face in four at its edges' midpoints, pushed out to the sphere
  // (normalize(a + b), as 0.5 (a + b) has the same direction exactly).
  TriMesh sphere{std::move(unit), std::move(tris)};
  for (int level = 0; level < s.subdivisions; ++level) {
    const std::size_t old = sphere.positions.size();
    sphere = subdivide_midpoint(sphere);
    for (std::size_t i = old; i < sphere.positions.size(); ++i)
      sphere.positions[i] = glm::normalize(sphere.positions[i]);
  }
  unit = std::move(sphere.positions);
  tris = std::move(sphere.triangles);
  // Outward winding whatever the table above says: the normal of each face points away
  // from the centre.
  for (Tri& f : tris) {
    const glm::dvec3 nrm = glm::cross(unit[f[1]] - unit[f[0]], unit[f[2]] - unit[f[0]]);
    if (glm::dot(nrm, unit[f[0]] + unit[f[1]] + unit[f[2]]) < 0) std::swap(f[1], f[2]);
  }
  TriMesh m;
  m.positions.reserve(unit.size());
  for (const auto& p : unit) m.positions.push_back(s.centre + s.radius * p);
  m.triangles = std::move(tris);
  return m;
}

}  // namespace

TriMesh subdivide_midpoint(const TriMesh& mesh) {
  const std::size_t n = mesh.positions.size();
  for (const Tri& f : mesh.triangles) {
    if (f[0] >= n || f[1] >= n || f[2] >= n) bad("subdivide_midpoint: triangle index out of range");
  }
  // At most three new vertices a triangle (a soup of separate triangles); a closed mesh
  // has about 1.5, every edge shared by two.
  if (n + 3 * mesh.triangles.size() > std::numeric_limits<std::uint32_t>::max()) {
    bad("subdivide_midpoint: the result could have too many vertices for 32-bit indices");
  }
  TriMesh out;
  out.positions = mesh.positions;
  out.positions.reserve(n + mesh.triangles.size() * 3 / 2 + 3);
  out.triangles.reserve(mesh.triangles.size() * 4);
  std::unordered_map<std::uint64_t, std::uint32_t> mid;
  mid.reserve(mesh.triangles.size() * 3 / 2 + 3);
  const auto midpoint = [&](std::uint32_t a, std::uint32_t b) {
    const auto [it, fresh] = mid.try_emplace(edge_key(a, b), static_cast<std::uint32_t>(out.positions.size()));
    if (fresh) out.positions.push_back(0.5 * (out.positions[a] + out.positions[b]));
    return it->second;
  };
  for (const Tri& f : mesh.triangles) {
    const std::uint32_t ab = midpoint(f[0], f[1]), bc = midpoint(f[1], f[2]), ca = midpoint(f[2], f[0]);
    out.triangles.push_back({f[0], ab, ca});
    out.triangles.push_back({f[1], bc, ab});
    out.triangles.push_back({f[2], ca, bc});
    out.triangles.push_back({ab, bc, ca});
  }
  return out;
}

TriMesh seed_mesh(const SeedShape& seed) {
  if (!finite(seed.centre)) bad("seed: centre is not finite");
  if (seed.kind == SeedShape::Kind::kRectangle) {
    if (!finite(seed.normal) || glm::length(seed.normal) == 0.0) bad("seed: normal is zero or not finite");
    if (!finite(seed.u_axis)) bad("seed: u_axis is not finite");
    const glm::dvec3 n = glm::normalize(seed.normal);
    const glm::dvec3 u = seed.u_axis - glm::dot(seed.u_axis, n) * n;
    if (!(glm::length(u) > 1e-9 * glm::length(seed.u_axis))) bad("seed: u_axis is zero or parallel to the normal");
    if (!(finite(seed.extent.x) && finite(seed.extent.y) && seed.extent.x > 0 && seed.extent.y > 0)) {
      bad("seed: extent must be finite and > 0");
    }
    if (seed.resolution.x < 1 || seed.resolution.x > 1024 || seed.resolution.y < 1 || seed.resolution.y > 1024) {
      bad("seed: resolution must be in [1, 1024]");
    }
    return rectangle_mesh(seed);
  }
  if (seed.kind == SeedShape::Kind::kSphere) {
    if (!(finite(seed.radius) && seed.radius > 0)) bad("seed: radius must be finite and > 0");
    if (seed.subdivisions < 0 || seed.subdivisions > 6) bad("seed: subdivisions must be in [0, 6]");
    return icosphere_mesh(seed);
  }
  if (seed.kind == SeedShape::Kind::kBox) {
    if (!(finite(seed.normal) && glm::length(seed.normal) > 0)) bad("seed: normal must be finite and non-zero");
    const glm::dvec3 n = glm::normalize(seed.normal);
    const glm::dvec3 u = seed.u_axis - glm::dot(seed.u_axis, n) * n;
    if (!finite(seed.u_axis) || !(glm::length(u) > 1e-9 * glm::length(seed.u_axis)))
      bad("seed: u_axis is zero or parallel to the normal");
    if (!(finite(seed.size) && seed.size.x > 0 && seed.size.y > 0 && seed.size.z > 0))
      bad("seed: box size must be finite and > 0");
    if (seed.resolution.x < 1 || seed.resolution.x > 256) bad("seed: box resolution must be in [1, 256]");
    return box_mesh(seed);
  }
  bad("seed: unknown kind");
}

SeedShape seed_through(const VelocityField& v, const glm::dvec3& point, const Box& box, int resolution) {
  if (resolution < 1 || resolution > 1024) bad("seed_through: resolution must be in [1, 1024]");
  if (!finite(point)) bad("seed_through: point is not finite");
  for (int a = 0; a < 3; ++a) {
    if (!(point[a] >= box.lo[a] && point[a] <= box.hi[a])) bad("seed_through: point is outside the box");
  }
  const glm::dvec3 vel = v(point);
  if (!finite(vel) || glm::length(vel) == 0.0) bad("seed_through: the flow at point is zero or not finite");
  const glm::dvec3 n = glm::normalize(vel);
  // A first in-plane axis from the coordinate axis least aligned with n.
  int least = 0;
  for (int a = 1; a < 3; ++a) least = std::abs(n[a]) < std::abs(n[least]) ? a : least;
  glm::dvec3 e(0.0);
  e[least] = 1.0;
  const glm::dvec3 u0 = glm::normalize(e - glm::dot(e, n) * n), v0 = glm::cross(n, u0);
  // The half side allowed at angle theta; a square repeats every quarter turn. Sampled at
  // 1/4 degree: the half side found is within 0.5% of the best.
  const auto half_side = [&](double theta) {
    const glm::dvec3 u = std::cos(theta) * u0 + std::sin(theta) * v0, w = glm::cross(n, u);
    double h = std::numeric_limits<double>::infinity();
    for (int a = 0; a < 3; ++a) {
      const double reach = std::abs(u[a]) + std::abs(w[a]);
      if (reach > 1e-12) h = std::min(h, std::min(box.hi[a] - point[a], point[a] - box.lo[a]) / reach);
    }
    return h;
  };
  double best = -1.0, best_theta = 0.0;
  constexpr int kAngles = 360;
  for (int i = 0; i < kAngles; ++i) {
    const double theta = 0.5 * std::numbers::pi * i / kAngles;
    const double h = half_side(theta);
    if (h > best) best = h, best_theta = theta;
  }
  if (!(best > 0) || !finite(best)) bad("seed_through: point lies on the box boundary: no room for a seed");
  SeedShape s;
  s.kind = SeedShape::Kind::kRectangle;
  s.centre = point;
  s.normal = n;
  s.u_axis = std::cos(best_theta) * u0 + std::sin(best_theta) * v0;
  s.extent = glm::dvec2(2.0 * best);
  s.resolution = glm::ivec2(resolution);
  return s;
}

}  // namespace vlic::flow
