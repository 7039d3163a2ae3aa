#include "vlic/renderer/arrow_plot.h"

#include "vlic/renderer/error.h"

#include <glm/geometric.hpp>

#include <meshoptimizer.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <string>

namespace vlic::renderer {

static_assert(sizeof(ArrowVertex) == 9 * sizeof(float),
              "ArrowVertex must have no padding (uploaded and hashed as bytes)");

namespace {

bool finite(const glm::dvec3& v) {
  return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z);
}

std::string num(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", x);
  return buf;
}

void check_placement(const flow::Placement& pl) {
  if (!finite(pl.origin)) throw RendererError("arrow plot: placement.origin is not finite");
  for (int m = 0; m < 3; ++m) {
    if (!(std::isfinite(pl.spacing[m]) && pl.spacing[m] > 0.0)) {
      throw RendererError("arrow plot: placement.spacing must be finite and > 0");
    }
  }
}

void check_grid(const flow::Dims& d) {
  for (int m = 0; m < 3; ++m) {
    const int n = d.vec()[m];
    if (n < 1 || n > flow::kMaxAxisVoxels) {
      throw RendererError("arrow plot: dims must be in [1, " + std::to_string(flow::kMaxAxisVoxels) +
                          "] per axis, axis " + std::to_string(m) + " is " + std::to_string(n));
    }
  }
}

// The scan conversion, set up once: in voxel coordinates c (voxel k's centre at c = k) the
// plane is dot(n_vox, c) = d, with n_vox = unit world normal * spacing.
struct Scan {
  int a = 2, u = 0, v = 1;  // dominant axis and the two in-plane axes (u < v)
  glm::ivec3 dims{1};
  glm::dvec3 n_vox{0.0, 0.0, 1.0};
  double d = 0.0;
  int stride = 1;
};

Scan make_scan(const flow::Dims& dims, const flow::Placement& pl, const ArrowPlane& plane) {
  check_arrow_plane(plane);
  check_grid(dims);
  check_placement(pl);
  Scan s;
  s.dims = dims.vec();
  s.stride = plane.stride;
  // Scale by the largest component before normalising so that no square overflows.
  const double big = std::max({std::abs(plane.normal.x), std::abs(plane.normal.y), std::abs(plane.normal.z)});
  const glm::dvec3 n = glm::normalize(plane.normal / big);
  // world p = origin + (c + 0.5) * spacing, so dot(n, p - point) = 0 becomes
  // dot(n * spacing, c) = dot(n, point - origin - 0.5 * spacing).
  s.n_vox = n * pl.spacing;
  s.d = glm::dot(n, plane.point - pl.origin - 0.5 * pl.spacing);
  s.a = 0;
  for (int m = 1; m < 3; ++m) {
    if (std::abs(s.n_vox[m]) > std::abs(s.n_vox[s.a])) s.a = m;
  }
  s.u = s.a == 0 ? 1 : 0;
  s.v = s.a == 2 ? 1 : 2;
  return s;
}

// Calls f(ivec3 index) for each scan-converted position, v outer, u inner.
template <class F>
void for_each_position(const Scan& s, F&& f) {
  const double na = s.n_vox[s.a];
  const double da = static_cast<double>(s.dims[s.a]);
  for (int v = 0; v < s.dims[s.v]; v += s.stride) {
    for (int u = 0; u < s.dims[s.u]; u += s.stride) {
      const double c = (s.d - s.n_vox[s.u] * u - s.n_vox[s.v] * v) / na;
      const double r = std::floor(c + 0.5);  // nearest index, halves upwards
      if (!(r >= 0.0 && r < da)) continue;   // outside, or not a number (an overflowed plane)
      glm::ivec3 p;
      p[s.a] = static_cast<int>(r);
      p[s.u] = u;
      p[s.v] = v;
      f(p);
    }
  }
}

constexpr int kSoupPerArrow = 3 * kArrowTriangles;  // vertices before deduplication
constexpr std::size_t kBatchArrows = 128;           // arrows deduplicated and optimised together

// Appends the 26 triangles of one arrow, unindexed, to `soup`.
void append_arrow(std::vector<ArrowVertex>& soup, const glm::dvec3& start, const glm::dvec3& dir, double length,
                  const glm::vec3& color) {
  // An orthonormal basis (e1, e2, dir), right-handed: e1 x e2 = dir.
  int helper = 0;
  for (int m = 1; m < 3; ++m) {
    if (std::abs(dir[m]) < std::abs(dir[helper])) helper = m;
  }
  glm::dvec3 axis(0.0);
  axis[helper] = 1.0;
  const glm::dvec3 e1 = glm::normalize(glm::cross(dir, axis));
  const glm::dvec3 e2 = glm::cross(dir, e1);

  const double head_len = kArrowHeadLength * length;
  const glm::dvec3 neck = start + (length - head_len) * dir;
  const glm::dvec3 tip = start + length * dir;
  const double rs = kArrowShaftRadius * length;
  const double rh = kArrowHeadRadius * length;

  std::array<glm::vec3, kArrowSides> radial{}, cone_n{}, apex_n{}, sb{}, st{}, hb{};
  for (int k = 0; k < kArrowSides; ++k) {
    const double th = 2.0 * std::numbers::pi * k / kArrowSides;
    const double tm = 2.0 * std::numbers::pi * (k + 0.5) / kArrowSides;
    const glm::dvec3 r = std::cos(th) * e1 + std::sin(th) * e2;
    const glm::dvec3 rm = std::cos(tm) * e1 + std::sin(tm) * e2;
    radial[k] = glm::vec3(r);
    // The cone's outward normal: perpendicular to its slant (-rh along r, head_len along dir).
    cone_n[k] = glm::vec3(glm::normalize(kArrowHeadLength * r + kArrowHeadRadius * dir));
    apex_n[k] = glm::vec3(glm::normalize(kArrowHeadLength * rm + kArrowHeadRadius * dir));
    sb[k] = glm::vec3(start + rs * r);
    st[k] = glm::vec3(neck + rs * r);
    hb[k] = glm::vec3(neck + rh * r);
  }
  const glm::vec3 back = glm::vec3(-dir);
  const glm::vec3 tipf = glm::vec3(tip);
  auto put = [&](const glm::vec3& p, const glm::vec3& n) { soup.push_back({p, n, color}); };

  for (int k = 1; k + 1 < kArrowSides; ++k) {  // shaft cap, facing back
    put(sb[0], back);
    put(sb[k + 1], back);
    put(sb[k], back);
  }
  for (int k = 0; k < kArrowSides; ++k) {  // shaft side
    const int k1 = (k + 1) % kArrowSides;
    put(sb[k], radial[k]);
    put(sb[k1], radial[k1]);
    put(st[k1], radial[k1]);
    put(sb[k], radial[k]);
    put(st[k1], radial[k1]);
    put(st[k], radial[k]);
  }
  for (int k = 1; k + 1 < kArrowSides; ++k) {  // head base, facing back
    put(hb[0], back);
    put(hb[k + 1], back);
    put(hb[k], back);
  }
  for (int k = 0; k < kArrowSides; ++k) {  // head side
    const int k1 = (k + 1) % kArrowSides;
    put(hb[k], cone_n[k]);
    put(hb[k1], cone_n[k1]);
    put(tipf, apex_n[k]);
  }
}

// Buffers of one batch, kept from batch to batch.
struct Scratch {
  std::vector<ArrowVertex> soup;        // unindexed triangles
  std::vector<glm::vec3> soup_anchors;  // per soup vertex: its arrow's start
  std::vector<unsigned int> remap;
  std::vector<unsigned int> indices;
  std::vector<ArrowVertex> unique;
  std::vector<glm::vec3> unique_anchors;
};

// Deduplicates and orders one batch of unindexed triangles and appends it to `mesh`. A
// vertex is a duplicate only with the same anchor too, so that no two arrows share one.
void flush_batch(Scratch& s, ArrowMesh& mesh) {
  if (s.soup.empty()) return;
  const std::size_t n = s.soup.size();
  s.remap.resize(n);
  const meshopt_Stream streams[2] = {{s.soup.data(), sizeof(ArrowVertex), sizeof(ArrowVertex)},
                                     {s.soup_anchors.data(), sizeof(glm::vec3), sizeof(glm::vec3)}};
  const std::size_t unique = meshopt_generateVertexRemapMulti(s.remap.data(), nullptr, n, n, streams, 2);
  s.indices.resize(n);
  meshopt_remapIndexBuffer(s.indices.data(), nullptr, n, s.remap.data());
  s.unique.resize(unique);
  s.unique_anchors.resize(unique);
  meshopt_remapVertexBuffer(s.unique.data(), s.soup.data(), n, sizeof(ArrowVertex), s.remap.data());
  meshopt_remapVertexBuffer(s.unique_anchors.data(), s.soup_anchors.data(), n, sizeof(glm::vec3), s.remap.data());
  // Straight into the mesh: triangles ordered for the vertex cache, then vertices in the
  // order of first use (which renumbers the indices), the anchors alike.
  const std::size_t base_index = mesh.indices.size();
  const std::size_t base_vertex = mesh.vertices.size();
  mesh.indices.resize(base_index + n);
  std::uint32_t* out = mesh.indices.data() + base_index;
  meshopt_optimizeVertexCache(out, s.indices.data(), n, unique);
  const std::size_t used = meshopt_optimizeVertexFetchRemap(s.remap.data(), out, n, unique);
  meshopt_remapIndexBuffer(out, out, n, s.remap.data());
  mesh.vertices.resize(base_vertex + used);  // every vertex is used: used == unique
  mesh.anchors.resize(base_vertex + used);
  meshopt_remapVertexBuffer(mesh.vertices.data() + base_vertex, s.unique.data(), unique, sizeof(ArrowVertex),
                            s.remap.data());
  meshopt_remapVertexBuffer(mesh.anchors.data() + base_vertex, s.unique_anchors.data(), unique, sizeof(glm::vec3),
                            s.remap.data());
  const auto base = static_cast<std::uint32_t>(base_vertex);
  for (std::size_t i = 0; i < n; ++i) out[i] += base;
  s.soup.clear();
  s.soup_anchors.clear();
}

}  // namespace

double arrow_length(const ArrowPlane& p) {
  return p.min_length + (p.max_length - p.min_length) * p.phase;
}

ArrowPlane at_full_length(ArrowPlane p) {
  p.phase = 1.0;
  return p;
}

void check_arrow_plane(const ArrowPlane& p) {
  if (!finite(p.point)) throw RendererError("arrow plane: point is not finite");
  if (!finite(p.normal)) throw RendererError("arrow plane: normal is not finite");
  if (p.normal == glm::dvec3(0.0)) throw RendererError("arrow plane: normal is zero");
  if (p.stride < 1 || p.stride > 64) {
    throw RendererError("arrow plane: stride must be in [1, 64], is " + std::to_string(p.stride));
  }
  if (!(std::isfinite(p.min_length) && p.min_length > 0.0 && p.min_length <= 64.0)) {
    throw RendererError("arrow plane: min_length must be a number in (0, 64] voxels, is " + num(p.min_length));
  }
  if (!(std::isfinite(p.max_length) && p.max_length >= p.min_length && p.max_length <= 64.0)) {
    throw RendererError("arrow plane: max_length must be a number in [min_length, 64] voxels, is " + num(p.max_length));
  }
  if (!(std::isfinite(p.phase) && p.phase >= 0.0 && p.phase <= 1.0)) {
    throw RendererError("arrow plane: phase must be a number in [0, 1], is " + num(p.phase));
  }
  if (!(std::isfinite(p.speed_max) && p.speed_max >= 0.0)) {
    throw RendererError("arrow plane: speed_max must be a finite number >= 0, is " + num(p.speed_max));
  }
}

std::vector<glm::ivec3> scan_convert_plane(const flow::Dims& dims, const flow::Placement& placement,
                                           const ArrowPlane& plane) {
  const Scan s = make_scan(dims, placement, plane);
  std::vector<glm::ivec3> out;
  for_each_position(s, [&](const glm::ivec3& p) { out.push_back(p); });
  return out;
}

glm::vec3 arrow_color(double t) {
  if (!std::isfinite(t)) t = 0.0;
  t = std::clamp(t, 0.0, 1.0);
  if (t <= 0.5) {
    const auto w = static_cast<float>(2.0 * t);
    return {w, w, 1.0f};
  }
  const auto w = static_cast<float>(2.0 - 2.0 * t);
  return {1.0f, w, w};
}

ArrowMesh build_arrows(const flow::VectorVolume& field, const flow::Placement& placement, const ArrowPlane& plane,
                       const flow::ByteVolume* mask, std::size_t max_arrows) {
  const flow::Dims& dims = field.dims();
  if (field.size() != dims.count()) throw RendererError("arrow plot: the field holds no voxels");
  if (mask != nullptr && (!(mask->dims() == dims) || mask->size() != dims.count())) {
    throw RendererError("arrow plot: the mask's dims differ from the field's");
  }
  const Scan s = make_scan(dims, placement, plane);
  // Every position written lies within the box grown by the longest arrow: refuse a
  // placement whose floats would overflow there (an infinity in the mesh).
  for (int m = 0; m < 3; ++m) {
    const double reach = std::abs(placement.origin[m]) + (dims.vec()[m] + 2.0 * 64.0) * placement.spacing[m];
    if (!(reach < 1e37)) throw RendererError("arrow plot: placement does not fit in single precision");
  }

  // The field's own vector at a position, and whether it gets an arrow.
  auto speed_at = [&](const glm::ivec3& p, glm::dvec3& vec) {
    if (mask != nullptr && mask->at(p.x, p.y, p.z) == 0) return 0.0;
    vec = glm::dvec3(field.at(p.x, p.y, p.z));
    if (!finite(vec)) return 0.0;
    const double len = glm::length(vec);  // doubles: no float component squares to infinity
    return std::isfinite(len) ? len : 0.0;
  };

  // Pass 1: count, so that a refusal comes before any allocation.
  std::size_t count = 0;
  double fastest = 0.0;
  for_each_position(s, [&](const glm::ivec3& p) {
    glm::dvec3 vec(0.0);
    const double speed = speed_at(p, vec);
    if (speed > 0.0) {
      ++count;
      fastest = std::max(fastest, speed);
    }
  });
  if (count > max_arrows) {
    throw RendererError("arrow plot: " + std::to_string(count) + " arrows would be made, more than the cap of " +
                        std::to_string(max_arrows));
  }
  constexpr std::size_t kMaxIndexable = std::numeric_limits<std::uint32_t>::max() / kArrowVertices;
  if (count > kMaxIndexable) {
    throw RendererError("arrow plot: " + std::to_string(count) +
                        " arrows would be made, more than 32-bit indices reach (" + std::to_string(kMaxIndexable) +
                        ")");
  }

  ArrowMesh mesh;
  if (count == 0) return mesh;
  mesh.vertices.reserve(count * kArrowVertices);
  mesh.anchors.reserve(count * kArrowVertices);
  mesh.indices.reserve(count * kSoupPerArrow);
  const double side = std::min({placement.spacing.x, placement.spacing.y, placement.spacing.z});
  const double length = arrow_length(plane) * side;
  const double speed_max = plane.speed_max > 0.0 ? plane.speed_max : fastest;

  Scratch scratch;
  scratch.soup.reserve(std::min(count, kBatchArrows) * kSoupPerArrow);
  scratch.soup_anchors.reserve(std::min(count, kBatchArrows) * kSoupPerArrow);
  std::size_t in_batch = 0;
  for_each_position(s, [&](const glm::ivec3& p) {
    glm::dvec3 vec(0.0);
    const double speed = speed_at(p, vec);
    if (!(speed > 0.0)) return;
    const glm::dvec3 start = placement.origin + (glm::dvec3(p) + 0.5) * placement.spacing;
    append_arrow(scratch.soup, start, vec / speed, length, arrow_color(speed / speed_max));
    scratch.soup_anchors.resize(scratch.soup.size(), glm::vec3(start));
    ++mesh.arrows;
    if (++in_batch == kBatchArrows) {
      flush_batch(scratch, mesh);
      in_batch = 0;
    }
  });
  flush_batch(scratch, mesh);
  return mesh;
}

}  // namespace vlic::renderer
