#include "vlic/flow/noise.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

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

ScalarVolume white_noise(Dims dims, std::uint64_t seed) {
  ScalarVolume out(dims);
  float* v = out.data();
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, out.size(), 1 << 14),
                    [&](const tbb::blocked_range<std::size_t>& r) {
                      for (std::size_t n = r.begin(); n != r.end(); ++n) v[n] = noise_value(seed, n);
                    });
  return out;
}

}  // namespace vlic::flow
