#include "vlic/renderer/classify.h"

#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>

namespace vlic::renderer {

ClassifiedLut classified_lut(const Lut& lut_in, int shift, double spacing_voxels) {
  const Lut lut = shift_lut(lut_in, shift);
  ClassifiedLut out{};
  for (int i = 0; i < 256; ++i) {
    const double a = lut[i].a / 255.0;
    const double ac = std::clamp(1.0 - std::pow(1.0 - a, spacing_voxels), 0.0, 1.0);
    out[i] = glm::vec4(glm::dvec4(lut[i].r / 255.0 * ac, lut[i].g / 255.0 * ac, lut[i].b / 255.0 * ac, ac));
  }
  return out;
}

ClassifiedLut animation_occupancy_lut(const ClassifiedLut& base, const ClassifiedLut& anim, int bits) {
  const int segments = 1 << bits, width = 256 >> bits;
  ClassifiedLut out = base;
  for (int v = 0; v < 256; ++v) {
    // Samples of value in [v, v + 1] / 255 read entries i0 .. i1 of each segment.
    const int i0 = std::min(width - 1, v * (width - 1) / 255);
    const int i1 = std::min(width - 1, std::min(255, v + 1) * (width - 1) / 255 + 1);
    float a = out[v].a;
    for (int j = 0; j < segments; ++j)
      for (int i = i0; i <= i1; ++i) a = std::max(a, anim[j * width + i].a);
    out[v].a = a;
  }
  return out;
}

RayInterval ray_interval(const glm::dvec3& eye, const glm::dvec3& dir, const glm::dvec3& lo, const glm::dvec3& hi,
                         const glm::dvec3& forward, double near_dist, const std::vector<ClipPlane>& planes) {
  RayInterval r{-INFINITY, INFINITY};
  for (int a = 0; a < 3; ++a) {
    if (dir[a] == 0.0) {
      if (eye[a] < lo[a] || eye[a] > hi[a]) return {};
      continue;
    }
    double ta = (lo[a] - eye[a]) / dir[a], tb = (hi[a] - eye[a]) / dir[a];
    if (ta > tb) std::swap(ta, tb);
    r.t0 = std::max(r.t0, ta);
    r.t1 = std::min(r.t1, tb);
  }
  const double cf = glm::dot(dir, forward);
  if (!(cf > 0.0)) return {};  // behind the camera's half space
  r.t0 = std::max(r.t0, near_dist / cf);
  for (const ClipPlane& p : planes) {
    const double s = glm::dot(p.normal, eye) - p.offset;  // >= 0: the eye is on the kept side
    const double v = glm::dot(p.normal, dir);
    if (v == 0.0) {
      if (s < 0.0) return {};
      continue;
    }
    const double t = -s / v;
    if (v > 0.0) {
      r.t0 = std::max(r.t0, t);
    } else {
      r.t1 = std::min(r.t1, t);
    }
  }
  return r;
}

BrickGrid make_brick_grid(const flow::ByteVolume& vol, int brick) {
  BrickGrid g;
  g.brick = brick;
  const flow::Dims d = vol.dims();
  g.dims = {(d.x + brick - 1) / brick, (d.y + brick - 1) / brick, (d.z + brick - 1) / brick};
  const std::size_t n = g.dims.count();
  g.min.assign(n, 255);
  g.max.assign(n, 0);
  // Each voxel widens every brick whose one-voxel apron contains it.
  for (int k = 0; k < d.z; ++k) {
    const int bz0 = std::max(0, (k - 1) / brick), bz1 = std::min(g.dims.z - 1, (k + 1) / brick);
    for (int j = 0; j < d.y; ++j) {
      const int by0 = std::max(0, (j - 1) / brick), by1 = std::min(g.dims.y - 1, (j + 1) / brick);
      for (int i = 0; i < d.x; ++i) {
        const std::uint8_t v = vol.at(i, j, k);
        const int bx0 = std::max(0, (i - 1) / brick), bx1 = std::min(g.dims.x - 1, (i + 1) / brick);
        for (int bz = bz0; bz <= bz1; ++bz)
          for (int by = by0; by <= by1; ++by)
            for (int bx = bx0; bx <= bx1; ++bx) {
              const std::size_t o = (static_cast<std::size_t>(bz) * g.dims.y + by) * g.dims.x + bx;
              g.min[o] = std::min(g.min[o], v);
              g.max[o] = std::max(g.max[o], v);
            }
      }
    }
  }
  return g;
}

std::vector<std::uint8_t> brick_occupancy(const BrickGrid& grid, const ClassifiedLut& lut) {
  // Prefix count of visible entries: a brick is occupied when its range holds one.
  int visible[257] = {0};
  for (int i = 0; i < 256; ++i) visible[i + 1] = visible[i] + (lut[i].a > 0.0f ? 1 : 0);
  std::vector<std::uint8_t> occ(grid.min.size(), 0);
  for (std::size_t o = 0; o < occ.size(); ++o) {
    if (grid.min[o] > grid.max[o]) continue;  // no voxel (cannot happen for a non-empty volume)
    occ[o] = visible[grid.max[o] + 1] - visible[grid.min[o]] > 0 ? 1 : 0;
  }
  return occ;
}

std::vector<std::uint8_t> brick_occupancy(const BrickGrid& grid, const ClassifiedLut& lut, const BrickGrid* range_aux,
                                          const ViewState::AuxRange* range, const BrickGrid* fusion_aux,
                                          const ClassifiedLut* fusion) {
  std::vector<std::uint8_t> occ = brick_occupancy(grid, lut);
  if (fusion_aux && fusion) {
    const std::vector<std::uint8_t> f = brick_occupancy(*fusion_aux, *fusion);
    for (std::size_t o = 0; o < occ.size(); ++o) occ[o] |= f[o];
  }
  if (range_aux && range) {
    // 8-bit bounds that contain [lo, hi] (a sample's aux value lies within its brick's range).
    const double lo = std::floor(range->lo * 255.0), hi = std::ceil(range->hi * 255.0);
    for (std::size_t o = 0; o < occ.size(); ++o) {
      if (range_aux->max[o] < lo || range_aux->min[o] > hi) occ[o] = 0;
    }
  }
  return occ;
}

flow::ByteVolume arrival_bytes(const flow::ScalarVolume& tau, double tau_max) {
  flow::ByteVolume b(tau.dims(), 255);
  for (std::size_t i = 0; i < tau.values().size(); ++i) {
    const double t = tau.values()[i];
    if (t >= 0.0 && t <= tau_max) {
      b.values()[i] = static_cast<std::uint8_t>(std::min(254.0, std::floor(254.0 * t / tau_max)));
    }
  }
  return b;
}

std::vector<std::uint8_t> arrival_occupancy(const BrickGrid& g, double lo, double hi, bool keep_inside) {
  // A voxel of byte q has tau in [q, q + 1) * tau_max / 254 (q = 254: tau_max itself);
  // samples interpolate between the voxels of a brick and its apron, within [min, max].
  // The GPU holds tau to 1/255 (packed) or 1/65535 of tau_max and the window in float:
  // every test keeps one more byte of margin on each side, more than those errors.
  const double qlo = 254.0 * lo, qhi = 254.0 * hi;
  std::vector<std::uint8_t> occ(g.min.size(), 1);
  for (std::size_t o = 0; o < occ.size(); ++o) {
    const int mn = g.min[o], mx = g.max[o];
    if (keep_inside) {
      // Nothing reached, or every reached value below the window or above it.
      const int top = mx == 255 ? 254 : mx;  // the largest reached byte (when mn <= 254)
      if (mn == 255 || top + 2 < qlo || mn - 1 > qhi) occ[o] = 0;
    } else {
      // Everything reached and well inside the window: all of it is clipped away.
      if (mx != 255 && mn - 1 >= qlo && mx + 2 <= qhi) occ[o] = 0;
    }
  }
  return occ;
}

std::vector<std::uint8_t> solid_occupancy(const BrickGrid& g, bool keep_inside) {
  std::vector<std::uint8_t> occ(g.min.size(), 1);
  for (std::size_t o = 0; o < occ.size(); ++o) {
    if (keep_inside ? g.max[o] < 127 : g.min[o] > 128) occ[o] = 0;
  }
  return occ;
}

VoxelBox occupied_box(const BrickGrid& grid, const std::vector<std::uint8_t>& occupancy, const flow::Dims& d) {
  glm::ivec3 lo(INT32_MAX), hi(INT32_MIN);
  for (int bz = 0; bz < grid.dims.z; ++bz)
    for (int by = 0; by < grid.dims.y; ++by)
      for (int bx = 0; bx < grid.dims.x; ++bx) {
        if (!occupancy[(static_cast<std::size_t>(bz) * grid.dims.y + by) * grid.dims.x + bx]) continue;
        lo = glm::min(lo, glm::ivec3(bx, by, bz));
        hi = glm::max(hi, glm::ivec3(bx, by, bz));
      }
  VoxelBox box;
  if (lo.x == INT32_MAX) return box;
  // One voxel of margin: a sample just outside a brick still reads its voxels.
  box.lo = glm::max(lo * grid.brick - 1, glm::ivec3(0));
  box.hi = glm::min((hi + 1) * grid.brick + 1, glm::ivec3(d.x, d.y, d.z));
  return box;
}

}  // namespace vlic::renderer
