#include "vlic/flow/quantize.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>

namespace vlic::flow {

namespace {
struct Moments {
  double n = 0, sum = 0, sum2 = 0;
};
}  // namespace

QuantizeWindow contrast_window(const ScalarVolume& v, float k_sigma, const ByteVolume* mask) {
  const auto& x = v.values();
  const Moments m = tbb::parallel_reduce(
      tbb::blocked_range<std::size_t>(0, x.size(), 1 << 14), Moments{},
      [&](const tbb::blocked_range<std::size_t>& r, Moments acc) {
        for (std::size_t i = r.begin(); i != r.end(); ++i) {
          if (!std::isfinite(x[i]) || (mask && !mask->values()[i])) continue;
          acc.n += 1;
          acc.sum += x[i];
          acc.sum2 += static_cast<double>(x[i]) * x[i];
        }
        return acc;
      },
      [](Moments a, const Moments& b) {
        a.n += b.n;
        a.sum += b.sum;
        a.sum2 += b.sum2;
        return a;
      });
  if (m.n == 0) return {0.0f, 1.0f};
  const double mean = m.sum / m.n;
  const double var = std::max(0.0, m.sum2 / m.n - mean * mean);
  const double half = k_sigma * std::sqrt(var);
  if (!(half > 1e-12 * std::max(1.0, std::abs(mean)))) {
    return {static_cast<float>(mean - 0.5), static_cast<float>(mean + 0.5)};
  }
  return {static_cast<float>(mean - half), static_cast<float>(mean + half)};
}

ByteVolume quantize(const ScalarVolume& v, const QuantizeWindow& w, const ByteVolume* mask) {
  ByteVolume out(v.dims());
  // Values map onto [1, 255]; 0 is kept for "outside the volume of interest" (masked
  // or non-finite), which transfer functions keep transparent.
  const float base = 1.0f;
  const float scale = (255.0f - base) / (w.hi - w.lo);
  const float* in = v.data();
  std::uint8_t* o = out.data();
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, v.size(), 1 << 14),
                    [&](const tbb::blocked_range<std::size_t>& r) {
                      for (std::size_t i = r.begin(); i != r.end(); ++i) {
                        if (mask && !mask->values()[i]) {
                          o[i] = 0;
                          continue;
                        }
                        const float t = base + (in[i] - w.lo) * scale;
                        // NaN fails both comparisons of clamp's ordering; test it first.
                        o[i] = std::isnan(t) ? 0
                                             : static_cast<std::uint8_t>(
                                                   std::lround(std::clamp(t, base, 255.0f)));
                      }
                    });
  return out;
}

std::array<std::uint64_t, 256> histogram(const ByteVolume& v) {
  std::array<std::uint64_t, 256> h{};
  for (const std::uint8_t b : v.values()) ++h[b];
  return h;
}

}  // namespace vlic::flow
