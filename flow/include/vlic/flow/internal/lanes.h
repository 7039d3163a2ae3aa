// Private to flow: what FastLIC computes at each new point of its kRk4Lanes lanes, at
// once: the trilinear noise (with its gradient, for the gradient deposit) and the nearest
// voxel of the block with its tent weight (defined in lanes.cpp).
#pragma once

#include "vlic/flow/sampler.h"
#include "vlic/flow/streamline.h"
#include "vlic/flow/volume.h"

#include <glm/vec3.hpp>

#include <cmath>

namespace vlic::flow::internal {

/// A block of voxels [i0, i1) x [j0, j1) x [k0, k1), at most 2^31 voxels.
struct LaneBox {
  int i0, j0, k0, i1, j1, k1;
};

/// std::lround of a coordinate inside the domain (|x| < 2^23), without the libm call:
/// halves round away from zero. x - trunc(x) is exact in float.
[[nodiscard]] inline int nearest(float x) {
  const int t = static_cast<int>(x);
  const float f = x - static_cast<float>(t);
  return t + static_cast<int>(f >= 0.5f) - static_cast<int>(f <= -0.5f);
}

/// The index, x-fastest within `b`, of the voxel nearest to p (nearest() on each axis),
/// or -1 when that voxel lies outside b; w gets the tent weight at it,
/// (1 - 2|x - i|)(1 - 2|y - j|)(1 - 2|z - k|): 1 at the centre, 0 on the faces.
[[nodiscard]] inline int locate(const LaneBox& b, const glm::vec3& p, float& w) {
  const int i = nearest(p.x), j = nearest(p.y), k = nearest(p.z);
  if (i < b.i0 || i >= b.i1 || j < b.j0 || j >= b.j1 || k < b.k0 || k >= b.k1) return -1;
  w = (1.0f - 2.0f * std::abs(p.x - static_cast<float>(i))) * (1.0f - 2.0f * std::abs(p.y - static_cast<float>(j))) *
      (1.0f - 2.0f * std::abs(p.z - static_cast<float>(k)));
  return ((k - b.k0) * (b.j1 - b.j0) + (j - b.j0)) * (b.i1 - b.i0) + (i - b.i0);
}

/// locate() for every lane, with the same results (w is meaningful only where
/// voxel[l] >= 0; the AVX2 path sets it for every lane, the scalar one only there). AVX2
/// where available.
void locate_lanes(const LaneBox& b, const glm::vec3 (&p)[kRk4Lanes], int (&voxel)[kRk4Lanes], float (&w)[kRk4Lanes]);

/// out[l] = sample_trilinear(vol, p[l]) for every lane, with the same bits. On x86-64 CPUs
/// with AVX2 (checked at run time) the lanes share registers; elsewhere, and for volumes
/// of more than 2^31 voxels, one after the other. Every p[l] must be finite.
void sample_trilinear_lanes(const ScalarVolume& vol, const glm::vec3 (&p)[kRk4Lanes], float (&out)[kRk4Lanes]);

/// sample_trilinear(vol, p), with the same bits, and in `g` the gradient of that trilinear
/// interpolant in voxel units: its derivative along each axis inside the cell, from the
/// same eight voxels. On an axis where p lies outside [0, n - 1] (the sampler clamps, so the
/// value is constant there) or the grid is one voxel thick, that component is 0. Every
/// coordinate of p must be finite.
[[nodiscard]] inline float sample_trilinear_gradient(const ScalarVolume& vol, glm::vec3 p, glm::vec3& g) {
  const auto [i0, j0, k0, i1, j1, k1, tx, ty, tz] = trilinear_cell(vol.dims(), p);
  auto lerp = [](float a, float b, float t) { return a + (b - a) * t; };
  // Rows (j0,k0) (j1,k0) (j0,k1) (j1,k1): their x differences and values at tx.
  const float a00 = vol.at(i0, j0, k0), a10 = vol.at(i0, j1, k0), a01 = vol.at(i0, j0, k1), a11 = vol.at(i0, j1, k1);
  const float d00 = vol.at(i1, j0, k0) - a00, d10 = vol.at(i1, j1, k0) - a10;
  const float d01 = vol.at(i1, j0, k1) - a01, d11 = vol.at(i1, j1, k1) - a11;
  const float c00 = a00 + d00 * tx, c10 = a10 + d10 * tx, c01 = a01 + d01 * tx, c11 = a11 + d11 * tx;
  const float y0 = lerp(c00, c10, ty), y1 = lerp(c01, c11, ty);
  g.x = p.x < 0.0f ? 0.0f : lerp(lerp(d00, d10, ty), lerp(d01, d11, ty), tz);
  g.y = p.y < 0.0f ? 0.0f : lerp(c10 - c00, c11 - c01, tz);
  g.z = p.z < 0.0f ? 0.0f : y1 - y0;
  return lerp(y0, y1, tz);
}

/// sample_trilinear_gradient for every lane, with the same bits: AVX2 where
/// sample_trilinear_lanes uses it, one lane after the other elsewhere.
void sample_trilinear_gradient_lanes(const ScalarVolume& vol, const glm::vec3 (&p)[kRk4Lanes], float (&out)[kRk4Lanes],
                                     glm::vec3 (&g)[kRk4Lanes]);

}  // namespace vlic::flow::internal
