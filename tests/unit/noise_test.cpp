// Property tests of the LIC's input textures (sparse noise, reduced gray levels) and of
// the quantisation window of a LIC of sparse noise.
#include "vlic/flow/noise.h"
#include "vlic/flow/quantize.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <map>
#include <vector>

using namespace vlic::flow;

namespace {

struct Centre {
  int i, j, k;
};

// The spot centres of a sparse noise: the voxels where the bump is exactly 1 (another
// spot's bump is below 1 everywhere but at its own centre).
std::vector<Centre> centres_of(const ScalarVolume& v) {
  std::vector<Centre> c;
  const Dims d = v.dims();
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 0; i < d.x; ++i)
        if (v.at(i, j, k) == 1.0f) c.push_back({i, j, k});
  return c;
}

}  // namespace

TEST(SparseNoise, CentresFollowTheDensityAndSpotsTheRadius) {
  const Dims d{48, 40, 36};
  const double n = double(d.x) * d.y * d.z;
  for (const double density : {0.001, 0.01, 0.05}) {
    for (const double radius : {0.5, 1.5, 3.0}) {
      SCOPED_TRACE("density " + std::to_string(density) + ", radius " + std::to_string(radius));
      const ScalarVolume v = sparse_noise(d, 7, density, radius);
      const std::vector<Centre> c = centres_of(v);
      // The count of centres is binomial(n, density): within 5 standard deviations.
      const double sd = std::sqrt(n * density * (1 - density));
      EXPECT_NEAR(double(c.size()), n * density, 5 * sd);
      // Every value is in [0, 1]; a voxel is non-zero exactly when a centre lies closer
      // than the radius, and its value is the largest bump (1 - d^2/r^2)^2 over them.
      ScalarVolume expect(d, 0.0f);
      const int r = static_cast<int>(std::ceil(radius));
      for (const Centre& s : c) {
        for (int k = std::max(0, s.k - r); k <= std::min(d.z - 1, s.k + r); ++k)
          for (int j = std::max(0, s.j - r); j <= std::min(d.y - 1, s.j + r); ++j)
            for (int i = std::max(0, s.i - r); i <= std::min(d.x - 1, s.i + r); ++i) {
              const double d2 = double(i - s.i) * (i - s.i) + double(j - s.j) * (j - s.j) + double(k - s.k) * (k - s.k);
              const double t = 1.0 - d2 / (radius * radius);
              if (t > 0) expect.at(i, j, k) = std::max(expect.at(i, j, k), static_cast<float>(t * t));
            }
      }
      std::size_t wrong = 0;
      for (std::size_t q = 0; q < v.size(); ++q) {
        EXPECT_GE(v.values()[q], 0.0f);
        EXPECT_LE(v.values()[q], 1.0f);
        if (std::abs(v.values()[q] - expect.values()[q]) > 1e-6f) ++wrong;
      }
      EXPECT_EQ(wrong, 0u);
      // The fraction of non-zero voxels is that of voxels with a centre within the radius.
      std::size_t ball = 0;  // lattice points strictly inside the radius
      for (int k = -r; k <= r; ++k)
        for (int j = -r; j <= r; ++j)
          for (int i = -r; i <= r; ++i) ball += (i * i + j * j + k * k < radius * radius) ? 1 : 0;
      const double p_covered = 1.0 - std::pow(1.0 - density, double(ball));
      double covered = 0;
      for (const float x : v.values()) covered += x > 0 ? 1 : 0;
      // Borders cut balls off, so the fraction is a little below; spots are not independent
      // either: a loose bound of 15% relative plus sampling noise.
      EXPECT_NEAR(covered / n, p_covered, 0.15 * p_covered + 5 * std::sqrt(p_covered / n));
    }
  }
  // Another seed places other spots; the same seed the same ones.
  EXPECT_NE(sparse_noise(d, 7, 0.01, 1.5).values(), sparse_noise(d, 8, 0.01, 1.5).values());
  EXPECT_EQ(sparse_noise(d, 7, 0.01, 1.5).values(), sparse_noise(d, 7, 0.01, 1.5).values());
  EXPECT_THROW((void)sparse_noise(d, 7, 0.0, 1.5), std::invalid_argument);
  EXPECT_THROW((void)sparse_noise(d, 7, 0.01, 0.4), std::invalid_argument);
}

TEST(ReduceLevels, EquallySpacedLevelsEquallyFilledAndOrderKept) {
  const Dims d{64, 64, 32};
  const ScalarVolume white = white_noise(d, 3);
  for (const int levels : {2, 3, 8, 32, 256}) {
    SCOPED_TRACE("levels " + std::to_string(levels));
    const ScalarVolume r = reduce_levels(white, levels);
    std::map<float, std::size_t> count;
    for (const float x : r.values()) ++count[x];
    ASSERT_EQ(count.size(), std::size_t(levels));
    int k = 0;
    const double per = double(r.size()) / levels, sd = std::sqrt(per * (1.0 - 1.0 / levels));
    for (const auto& [value, c] : count) {
      EXPECT_FLOAT_EQ(value, float(k) / float(levels - 1));
      EXPECT_NEAR(double(c), per, 5 * sd) << "level " << k;
      ++k;
    }
    // Order is kept: a larger input never gets a smaller level.
    std::vector<std::size_t> order(r.size());
    for (std::size_t q = 0; q < order.size(); ++q) order[q] = q;
    std::sort(order.begin(), order.end(),
              [&](std::size_t a, std::size_t b) { return white.values()[a] < white.values()[b]; });
    for (std::size_t q = 1; q < order.size(); ++q) ASSERT_LE(r.values()[order[q - 1]], r.values()[order[q]]);
  }
  // Sparse noise keeps its background at 0 and its centres at 1.
  const ScalarVolume sparse = sparse_noise({32, 32, 32}, 5, 0.01, 2.0);
  const ScalarVolume two = reduce_levels(sparse, 2);
  for (std::size_t q = 0; q < sparse.size(); ++q) {
    if (sparse.values()[q] == 0.0f) {
      EXPECT_EQ(two.values()[q], 0.0f);
    }
    if (sparse.values()[q] == 1.0f) {
      EXPECT_EQ(two.values()[q], 1.0f);
    }
  }
  EXPECT_THROW((void)reduce_levels(white, 1), std::invalid_argument);
  EXPECT_THROW((void)reduce_levels(white, 257), std::invalid_argument);
}

TEST(Quantize, TailWindowKeepsTheBackgroundAtTheBottomAndTheStreaksUnclipped) {
  // 16004 voxels: a tail of 4000 values 0.5 + 0.001 m (m = 1..4000), a background of
  // 12002 at 0.5, a NaN, and a voxel outside the mask at 100.
  ScalarVolume v({4001, 4, 1}, 0.5f);
  for (int m = 1; m <= 4000; ++m) v.values()[static_cast<std::size_t>(m - 1)] = 0.5f + 0.001f * m;
  v.values()[16002] = NAN;
  v.values()[16003] = 100.0f;
  ByteVolume mask(v.dims(), 1);
  mask.values()[16003] = 0;
  const QuantizeWindow w = tail_window(v, 0.999, &mask);
  // The background is the window's floor, quantised to 1.
  EXPECT_EQ(w.lo, 0.5f);
  // The tail's 99.9% point: value 0.5 + 0.001 * 3996, within 1/4096 of the range above.
  EXPECT_NEAR(w.hi, 0.5f + 3.996f, 4.0f / 4096 + 1e-4f);
  EXPECT_GE(w.hi, 0.5f + 3.996f - 1e-4f);
  const ByteVolume q = quantize(v, w, &mask);
  const auto h = histogram(q);
  // The background and the 7 tail values within half a level (3.996 / 254 / 2) of it.
  EXPECT_NEAR(double(h[1]), 12009.0, 1.0);
  // Level 255: the 4 tail values above the 99.9% point and the 8 within half a level of it.
  EXPECT_LE(h[255], 13u);
  EXPECT_EQ(h[0], 2u);  // the NaN and the masked voxel
  // mean +- 2.5 sigma wastes the levels below the background and clips the tail.
  const QuantizeWindow g = contrast_window(v, 2.5f, &mask);
  EXPECT_LT(g.lo, w.lo);
  EXPECT_GT(histogram(quantize(v, g, &mask))[255], 100u);
  // Without the mask the 100 is part of the tail (the range above grows to 99.5, so the
  // bins to 0.024); a constant volume gets width 1, or wider where 0.5 would round away.
  EXPECT_NEAR(tail_window(v).hi, 0.5f + 3.996f, 0.03f);
  EXPECT_EQ(tail_window(ScalarVolume({4, 4, 4}, 3.0f)), (QuantizeWindow{2.5f, 3.5f}));
  const QuantizeWindow big = tail_window(ScalarVolume({4, 4, 4}, 3e30f));
  EXPECT_LT(big.lo, 3e30f);
  EXPECT_GT(big.hi, 3e30f);
  EXPECT_EQ(tail_window(ScalarVolume({2, 2, 2}, NAN)), (QuantizeWindow{0.0f, 1.0f}));
  EXPECT_THROW((void)tail_window(v, 0.0), std::invalid_argument);
}
