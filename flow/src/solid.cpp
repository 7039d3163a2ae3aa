#include "vlic/flow/solid.h"

#include "vlic/flow/subset.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace vlic::flow {

double point_triangle_distance(const glm::dvec3& p, const glm::dvec3& a, const glm::dvec3& b, const glm::dvec3& c) {
  // The closest point by the Voronoi regions of the triangle's vertices, edges and face
  // (barycentric coordinates from dot products; no division by a small area).
  const glm::dvec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = glm::dot(ab, ap), d2 = glm::dot(ac, ap);
  if (d1 <= 0.0 && d2 <= 0.0) return glm::length(ap);
  const glm::dvec3 bp = p - b;
  const double d3 = glm::dot(ab, bp), d4 = glm::dot(ac, bp);
  if (d3 >= 0.0 && d4 <= d3) return glm::length(bp);
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) {
    const double v = d1 / (d1 - d3);
    return glm::length(ap - v * ab);
  }
  const glm::dvec3 cp = p - c;
  const double d5 = glm::dot(ab, cp), d6 = glm::dot(ac, cp);
  if (d6 >= 0.0 && d5 <= d6) return glm::length(cp);
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) {
    const double w = d2 / (d2 - d6);
    return glm::length(ap - w * ac);
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    return glm::length(p - (b + w * (c - b)));
  }
  const double sum = va + vb + vc;
  if (!(sum > 0.0)) {
    // Degenerate (collinear or a point): the nearest of its three segments.
    auto seg = [&p](const glm::dvec3& s0, const glm::dvec3& s1) {
      const glm::dvec3 d = s1 - s0;
      const double len2 = glm::dot(d, d);
      const double t = len2 > 0.0 ? std::clamp(glm::dot(p - s0, d) / len2, 0.0, 1.0) : 0.0;
      return glm::length(p - (s0 + t * d));
    };
    return std::min({seg(a, b), seg(b, c), seg(c, a)});
  }
  const double v = vb / sum, w = vc / sum;
  return glm::length(ap - v * ab - w * ac);
}

ByteVolume solid_volume(const TriMesh& closed, Dims dims, const Placement& placement, double band) {
  if (!(band >= 0.5 && band <= 16.0)) throw std::invalid_argument("solid_volume: band outside [0.5, 16] voxels");
  // The side of every voxel centre (and the checks of the mesh, dims and placement).
  ByteVolume out = voxelize_closed(closed, dims, placement);
  std::uint8_t* data = out.data();
  const std::size_t count = dims.count();
  for (std::size_t n = 0; n < count; ++n) data[n] = data[n] ? 255 : 0;

  // Vertices in grid units (voxel centres at whole numbers).
  std::vector<glm::dvec3> g(closed.positions.size());
  for (std::size_t n = 0; n < g.size(); ++n) g[n] = (closed.positions[n] - placement.origin) / placement.spacing - 0.5;

  // Triangles by brick of 8^3 voxels, each listed where its box widened by the band
  // overlaps the brick and the brick's centre lies within reach of it.
  constexpr int kB = 8;
  const glm::ivec3 bd{(dims.x + kB - 1) / kB, (dims.y + kB - 1) / kB, (dims.z + kB - 1) / kB};
  const std::size_t bricks = static_cast<std::size_t>(bd.x) * bd.y * bd.z;
  std::vector<std::vector<std::uint32_t>> lists(bricks);
  const double reach = band + std::sqrt(3.0) * 0.5 * kB;
  // The voxels of a triangle's widened box within brick [v0, v1], clamped in double before
  // any conversion (a vertex far outside the grid must not overflow int).
  auto box_in = [band](const glm::dvec3& a, const glm::dvec3& b, const glm::dvec3& c, const glm::ivec3& v0,
                       const glm::ivec3& v1, glm::ivec3& i0, glm::ivec3& i1) {
    const glm::dvec3 lo = glm::min(a, glm::min(b, c)) - band, hi = glm::max(a, glm::max(b, c)) + band;
    for (int ax = 0; ax < 3; ++ax) {
      i0[ax] = static_cast<int>(std::clamp(std::ceil(lo[ax]), double(v0[ax]), double(v1[ax]) + 1.0));
      i1[ax] = static_cast<int>(std::clamp(std::floor(hi[ax]), double(v0[ax]) - 1.0, double(v1[ax])));
    }
  };
  // The work is bounded before it starts: a mesh whose triangles reach too many bricks, or
  // too many voxels within them (large triangles crossing the whole grid), is refused.
  std::size_t entries = 0;
  double work = 0.0;
  const glm::ivec3 last = dims.vec() - 1;
  for (std::size_t t = 0; t < closed.triangles.size(); ++t) {
    const auto& tri = closed.triangles[t];
    const glm::dvec3 &a = g[tri[0]], &b = g[tri[1]], &c = g[tri[2]];
    glm::ivec3 i0, i1;
    box_in(a, b, c, glm::ivec3(0), last, i0, i1);
    if (i0.x > i1.x || i0.y > i1.y || i0.z > i1.z) continue;  // beyond the grid and its band
    const glm::ivec3 b0 = i0 / kB, b1 = i1 / kB;
    const bool small = b0 == b1;
    for (int bz = b0.z; bz <= b1.z; ++bz)
      for (int by = b0.y; by <= b1.y; ++by)
        for (int bx = b0.x; bx <= b1.x; ++bx) {
          const glm::dvec3 centre = glm::dvec3(bx, by, bz) * double(kB) + (kB - 1) * 0.5;
          if (!small && point_triangle_distance(centre, a, b, c) > reach) continue;
          lists[(static_cast<std::size_t>(bz) * bd.y + by) * bd.x + bx].push_back(static_cast<std::uint32_t>(t));
          const glm::ivec3 v0 = glm::ivec3(bx, by, bz) * kB;
          glm::ivec3 j0, j1;
          box_in(a, b, c, v0, glm::min(v0 + kB, dims.vec()) - 1, j0, j1);
          work += double(j1.x - j0.x + 1) * double(j1.y - j0.y + 1) * double(j1.z - j0.z + 1);
          if (++entries > kSolidMaxEntries || work > kSolidMaxDistances) {
            throw std::invalid_argument(
                "solid_volume: the mesh's triangles reach more than " +
                std::to_string(entries > kSolidMaxEntries ? kSolidMaxEntries : std::size_t(kSolidMaxDistances)) +
                (entries > kSolidMaxEntries ? " brick lists" : " voxel distances") +
                " on this grid (large triangles across the volume, or a very fine mesh): simplify the mesh or "
                "coarsen the grid");
          }
        }
  }

  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, bricks, 1), [&](const tbb::blocked_range<std::size_t>& r) {
    float dist[kB * kB * kB];
    for (std::size_t o = r.begin(); o != r.end(); ++o) {
      if (lists[o].empty()) continue;
      const int bx = static_cast<int>(o % bd.x), by = static_cast<int>((o / bd.x) % bd.y),
                bz = static_cast<int>(o / (static_cast<std::size_t>(bd.x) * bd.y));
      const glm::ivec3 v0{bx * kB, by * kB, bz * kB};
      const glm::ivec3 v1 = glm::min(v0 + kB, dims.vec()) - 1;
      std::fill(std::begin(dist), std::end(dist), static_cast<float>(band));
      for (const std::uint32_t t : lists[o]) {
        const auto& tri = closed.triangles[t];
        const glm::dvec3 &a = g[tri[0]], &b = g[tri[1]], &c = g[tri[2]];
        glm::ivec3 i0, i1;
        box_in(a, b, c, v0, v1, i0, i1);
        for (int k = i0.z; k <= i1.z; ++k)
          for (int j = i0.y; j <= i1.y; ++j)
            for (int i = i0.x; i <= i1.x; ++i) {
              float& d = dist[((k - v0.z) * kB + (j - v0.y)) * kB + (i - v0.x)];
              d = std::min(d, static_cast<float>(point_triangle_distance(glm::dvec3(i, j, k), a, b, c)));
            }
      }
      for (int k = v0.z; k <= v1.z; ++k)
        for (int j = v0.y; j <= v1.y; ++j)
          for (int i = v0.x; i <= v1.x; ++i) {
            const double d = dist[((k - v0.z) * kB + (j - v0.y)) * kB + (i - v0.x)];
            if (d >= band) continue;
            std::uint8_t& byte = out.at(i, j, k);
            const double s = byte ? d : -d;
            byte = static_cast<std::uint8_t>(std::lround(255.0 * std::clamp(0.5 + s / (2.0 * band), 0.0, 1.0)));
          }
    }
  });
  return out;
}

}  // namespace vlic::flow
