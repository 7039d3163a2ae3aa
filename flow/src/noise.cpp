#include "vlic/flow/noise.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace vlic::flow {

namespace {
// SplitMix64 finaliser (Steele, Lea, Flood 2014): a bijective 64-bit mix whose outputs
// for consecutive inputs pass BigCrush.
std::uint64_t splitmix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}
}  // namespace

float noise_value(std::uint64_t seed, std::uint64_t index) {
  const std::uint64_t h = splitmix64(splitmix64(seed) ^ index);
  return static_cast<float>(h >> 40) * (1.0f / 16777216.0f);  // top 24 bits: exact in float
}

void white_noise_planes(std::uint64_t seed, int k0, int k1, ScalarVolume& out) {
  if (k0 < 0 || k1 > out.dims().z || k0 > k1) throw std::invalid_argument("white_noise_planes: planes out of range");
  const std::size_t plane = static_cast<std::size_t>(out.dims().x) * out.dims().y;
  float* v = out.data();
  tbb::parallel_for(tbb::blocked_range<std::size_t>(plane * k0, plane * k1, 1 << 14),
                    [&](const tbb::blocked_range<std::size_t>& r) {
                      for (std::size_t n = r.begin(); n != r.end(); ++n) v[n] = noise_value(seed, n);
                    });
}

ScalarVolume white_noise(Dims dims, std::uint64_t seed) {
  ScalarVolume out(dims);
  white_noise_planes(seed, 0, dims.z, out);
  return out;
}

void sparse_noise_planes(std::uint64_t seed, double density, double spot_radius, int k0, int k1, ScalarVolume& out) {
  if (!(density > 0.0 && density <= 1.0)) throw std::invalid_argument("noise.density must be in (0, 1]");
  if (!(spot_radius >= 0.5 && spot_radius <= 16.0)) {
    throw std::invalid_argument("noise.spot_radius must be in [0.5, 16] voxels");
  }
  const Dims dims = out.dims();
  if (k0 < 0 || k1 > dims.z || k0 > k1) throw std::invalid_argument("sparse_noise_planes: planes out of range");
  const int r = static_cast<int>(std::ceil(spot_radius));
  const double r2 = spot_radius * spot_radius;
  // A voxel is a spot centre when its second hash stream falls below the density.
  const std::uint64_t centre_seed = seed ^ 0x5bd1e9955bd1e995ull;
  auto is_centre = [&](int i, int j, int k) {
    const std::uint64_t idx = (static_cast<std::uint64_t>(k) * dims.y + j) * dims.x + i;
    return noise_value(centre_seed, idx) < density;
  };
  tbb::parallel_for(tbb::blocked_range<int>(k0, k1), [&](const tbb::blocked_range<int>& rz) {
    for (int k = rz.begin(); k != rz.end(); ++k)
      for (int j = 0; j < dims.y; ++j)
        for (int i = 0; i < dims.x; ++i) {
          float v = 0.0f;
          for (int c = std::max(0, k - r); c <= std::min(dims.z - 1, k + r); ++c)
            for (int b = std::max(0, j - r); b <= std::min(dims.y - 1, j + r); ++b)
              for (int a = std::max(0, i - r); a <= std::min(dims.x - 1, i + r); ++a) {
                const double d2 = double(a - i) * (a - i) + double(b - j) * (b - j) + double(c - k) * (c - k);
                if (d2 > r2 || !is_centre(a, b, c)) continue;
                const double t = 1.0 - d2 / r2;  // smooth bump (1 - d^2/r^2)^2
                v = std::max(v, static_cast<float>(t * t));
              }
          out.at(i, j, k) = v;
        }
  });
}

ScalarVolume sparse_noise(Dims dims, std::uint64_t seed, double density, double spot_radius) {
  ScalarVolume out(dims);
  sparse_noise_planes(seed, density, spot_radius, 0, dims.z, out);
  return out;
}

void reduce_levels_planes(int levels, int k0, int k1, ScalarVolume& noise) {
  if (levels < 2 || levels > 256) throw std::invalid_argument("noise.levels must be in [2, 256]");
  if (k0 < 0 || k1 > noise.dims().z || k0 > k1)
    throw std::invalid_argument("reduce_levels_planes: planes out of range");
  const std::size_t plane = static_cast<std::size_t>(noise.dims().x) * noise.dims().y;
  const float L = static_cast<float>(levels);
  for (std::size_t n = plane * k0; n < plane * k1; ++n) {
    float& v = noise.values()[n];
    const float q = std::floor(std::clamp(v, 0.0f, 1.0f) * L);
    v = std::min(q, L - 1.0f) / (L - 1.0f);
  }
}

ScalarVolume reduce_levels(const ScalarVolume& noise, int levels) {
  if (levels < 2 || levels > 256) throw std::invalid_argument("noise.levels must be in [2, 256]");
  ScalarVolume out = noise;
  reduce_levels_planes(levels, 0, out.dims().z, out);
  return out;
}

}  // namespace vlic::flow
