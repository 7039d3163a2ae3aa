#include "vlic/flow/quantize.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

namespace vlic::flow {

namespace {
struct Moments {
  double n = 0, sum = 0, sum2 = 0;
};

struct Range {
  float lo = std::numeric_limits<float>::infinity();
  float hi = -std::numeric_limits<float>::infinity();
};

constexpr int kTailBins = 4096;

// Whether voxel i counts: finite and inside the mask.
bool counted(const float* x, const ByteVolume* mask, std::size_t i) {
  return std::isfinite(x[i]) && !(mask && !mask->values()[i]);
}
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

QuantizeWindow tail_window(const ScalarVolume& v, double quantile, const ByteVolume* mask) {
  if (!(quantile > 0.0 && quantile <= 1.0)) throw std::invalid_argument("tail_window: quantile must be in (0, 1]");
  const float* x = v.data();
  const std::size_t n = v.size();
  const Range range = tbb::parallel_reduce(
      tbb::blocked_range<std::size_t>(0, n, 1 << 14), Range{},
      [&](const tbb::blocked_range<std::size_t>& r, Range acc) {
        for (std::size_t i = r.begin(); i != r.end(); ++i) {
          if (!counted(x, mask, i)) continue;
          acc.lo = std::min(acc.lo, x[i]);
          acc.hi = std::max(acc.hi, x[i]);
        }
        return acc;
      },
      [](Range a, const Range& b) {
        return Range{std::min(a.lo, b.lo), std::max(a.hi, b.hi)};
      });
  if (!(range.lo <= range.hi)) return {0.0f, 1.0f};  // no finite value counted
  if (!(range.hi > range.lo)) {
    // Width 1, or wider where the value is so large that +- 0.5 would round back to it.
    const float half = std::max(0.5f, std::abs(range.lo) * 0x1p-20f);
    return {range.lo - half, range.lo + half};
  }
  // Counts of the values above the background (the smallest value) in kTailBins equal
  // bins over [lo, hi]; the quantile is the upper edge of the bin where the running count
  // reaches it (never below the true quantile).
  const double width = (static_cast<double>(range.hi) - range.lo) / kTailBins;
  using Counts = std::vector<std::uint64_t>;
  const Counts counts = tbb::parallel_reduce(
      tbb::blocked_range<std::size_t>(0, n, 1 << 16), Counts(kTailBins, 0),
      [&](const tbb::blocked_range<std::size_t>& r, Counts acc) {
        for (std::size_t i = r.begin(); i != r.end(); ++i) {
          if (!counted(x, mask, i) || x[i] == range.lo) continue;
          const auto b = static_cast<int>((static_cast<double>(x[i]) - range.lo) / width);
          ++acc[static_cast<std::size_t>(std::min(b, kTailBins - 1))];
        }
        return acc;
      },
      [](Counts a, const Counts& b) {
        for (std::size_t i = 0; i < a.size(); ++i) a[i] += b[i];
        return a;
      });
  std::uint64_t total = 0;
  for (const std::uint64_t c : counts) total += c;
  const auto want = static_cast<std::uint64_t>(std::ceil(quantile * static_cast<double>(total)));
  std::uint64_t seen = 0;
  int bin = 0;
  for (; bin < kTailBins - 1; ++bin) {
    seen += counts[static_cast<std::size_t>(bin)];
    if (seen >= want) break;
  }
  const float hi = bin == kTailBins - 1 ? range.hi : static_cast<float>(range.lo + (bin + 1) * width);
  return {range.lo, std::clamp(hi, std::nextafter(range.lo, range.hi), range.hi)};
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
                        o[i] = std::isnan(t) ? 0 : static_cast<std::uint8_t>(std::lround(std::clamp(t, base, 255.0f)));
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
