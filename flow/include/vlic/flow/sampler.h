// Trilinear sampling of dense volumes in voxel coordinates.
#pragma once

#include "vlic/flow/volume.h"

#include <glm/geometric.hpp>
#include <glm/vec3.hpp>

#include <algorithm>
#include <cmath>

namespace vlic::flow {

/// The trilinear cell of voxel coordinate `p` in a grid of `d` voxels: its corners on each
/// axis (i1 = i0 on the last voxel) and the weights, with p clamped to [0, n - 1].
struct TrilinearCell {
  int i0, j0, k0, i1, j1, k1;
  float tx, ty, tz;
};

[[nodiscard]] inline TrilinearCell trilinear_cell(const Dims& d, glm::vec3 p) {
  const float fx = std::clamp(p.x, 0.0f, static_cast<float>(d.x - 1));
  const float fy = std::clamp(p.y, 0.0f, static_cast<float>(d.y - 1));
  const float fz = std::clamp(p.z, 0.0f, static_cast<float>(d.z - 1));
  TrilinearCell c;
  c.i0 = std::min(static_cast<int>(fx), d.x - 1);
  c.j0 = std::min(static_cast<int>(fy), d.y - 1);
  c.k0 = std::min(static_cast<int>(fz), d.z - 1);
  c.i1 = std::min(c.i0 + 1, d.x - 1);
  c.j1 = std::min(c.j0 + 1, d.y - 1);
  c.k1 = std::min(c.k0 + 1, d.z - 1);
  c.tx = fx - static_cast<float>(c.i0);
  c.ty = fy - static_cast<float>(c.j0);
  c.tz = fz - static_cast<float>(c.k0);
  return c;
}

/// Samples `vol` at voxel coordinate `p` (voxel (i,j,k) centre is at (i,j,k)) with
/// trilinear interpolation; coordinates outside [0, n-1] are clamped to the edge voxels.
/// Cost: 8 loads. Callers make sure `p` is finite.
template <class T>
[[nodiscard]] inline T sample_trilinear(const Volume<T>& vol, glm::vec3 p) {
  const auto [i0, j0, k0, i1, j1, k1, tx, ty, tz] = trilinear_cell(vol.dims(), p);
  auto lerp = [](const T& a, const T& b, float t) { return a + (b - a) * t; };
  const T c00 = lerp(vol.at(i0, j0, k0), vol.at(i1, j0, k0), tx);
  const T c10 = lerp(vol.at(i0, j1, k0), vol.at(i1, j1, k0), tx);
  const T c01 = lerp(vol.at(i0, j0, k1), vol.at(i1, j0, k1), tx);
  const T c11 = lerp(vol.at(i0, j1, k1), vol.at(i1, j1, k1), tx);
  return lerp(lerp(c00, c10, ty), lerp(c01, c11, ty), tz);
}

}  // namespace vlic::flow
