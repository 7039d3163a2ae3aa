#include "vlic/renderer/internal/slab_bins.h"

#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <functional>
#include <utility>

namespace vlic::renderer {

SlabBins bin_into_slabs(std::span<const glm::vec3> pos, std::span<const std::uint32_t> idx, const glm::vec3& f,
                        std::span<const float> planes, float pad) {
  SlabBins bins;
  bins.first.assign(planes.size() + 1, 0);
  const std::size_t n_tri = idx.size() / 3;
  std::vector<std::pair<std::uint32_t, std::uint32_t>> range(n_tri);  // slabs [a, b) per triangle
  // The first slab whose plane lies at or below the triangle's top, to the first whose
  // upper plane is at or below its bottom.
  const auto slab_of = [&](float d) {  // the slab that holds depth d
    return static_cast<std::uint32_t>(std::lower_bound(planes.begin(), planes.end(), d, std::greater<float>()) -
                                      planes.begin());
  };
  for (std::size_t t = 0; t < n_tri; ++t) {
    float near_d = INFINITY, far_d = -INFINITY;
    for (int c = 0; c < 3; ++c) {
      const float d = glm::dot(f, pos[idx[3 * t + c]]);
      near_d = std::min(near_d, d);
      far_d = std::max(far_d, d);
    }
    // Widened far beyond the float error of the dot products: a triangle drawn in a slab
    // it misses costs only time, one missing from a slab it reaches would break the parity.
    const float widen = pad + 1e-6f * (std::abs(far_d) + std::abs(near_d));
    const std::uint32_t a = slab_of(far_d + widen),
                        b = std::min<std::uint32_t>(slab_of(near_d - widen) + 1, planes.size());
    range[t] = {a, std::max(a, b)};
    for (std::uint32_t k = range[t].first; k < range[t].second; ++k) ++bins.first[k + 1];
  }
  for (std::size_t k = 0; k < planes.size(); ++k) bins.first[k + 1] += bins.first[k];
  bins.indices.resize(static_cast<std::size_t>(bins.first.back()) * 3);
  std::vector<std::uint32_t> fill(bins.first.begin(), bins.first.end() - 1);
  for (std::size_t t = 0; t < n_tri; ++t) {
    for (std::uint32_t k = range[t].first; k < range[t].second; ++k) {
      std::copy_n(idx.begin() + static_cast<std::ptrdiff_t>(3 * t), 3, bins.indices.begin() + 3 * fill[k]++);
    }
  }
  return bins;
}

}  // namespace vlic::renderer
