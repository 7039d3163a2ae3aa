#include "vlic/flow/field.h"
#include "vlic/flow/internal/lanes.h"
#include "vlic/flow/lic.h"
#include "vlic/flow/noise.h"
#include "vlic/flow/quantize.h"
#include "vlic/flow/streamline.h"

#include <gtest/gtest.h>

#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <numeric>
#include <random>

using namespace vlic::flow;

namespace {

VectorVolume constant_field(Dims d, glm::vec3 v) {
  return VectorVolume(d, v);
}

double mean_abs_neighbour_diff(const ScalarVolume& v, int axis, int margin) {
  const Dims d = v.dims();
  double sum = 0;
  long n = 0;
  for (int k = margin; k < d.z - margin; ++k)
    for (int j = margin; j < d.y - margin; ++j)
      for (int i = margin; i < d.x - margin; ++i) {
        const int i2 = i + (axis == 0), j2 = j + (axis == 1), k2 = k + (axis == 2);
        if (i2 >= d.x - margin || j2 >= d.y - margin || k2 >= d.z - margin) continue;
        sum += std::abs(v.at(i, j, k) - v.at(i2, j2, k2));
        ++n;
      }
  return sum / n;
}

}  // namespace

TEST(Noise, ReproducibleFromSeed) {
  const Dims d{17, 9, 5};
  const ScalarVolume a = white_noise(d, 42), b = white_noise(d, 42), c = white_noise(d, 43);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  // Values are uniform in [0, 1): mean 1/2 and variance 1/12 within sampling error
  // (765 samples: standard error of the mean 0.0104, so 0.04 is about 4 sigma).
  double sum = 0, sum2 = 0;
  for (float v : a.values()) {
    ASSERT_GE(v, 0.0f);
    ASSERT_LT(v, 1.0f);
    sum += v;
    sum2 += v * v;
  }
  const double mean = sum / a.size();
  EXPECT_NEAR(mean, 0.5, 0.04);
  EXPECT_NEAR(sum2 / a.size() - mean * mean, 1.0 / 12.0, 0.015);
  // Neighbouring voxels are uncorrelated (lag-1 correlation about 0, sigma ~ 0.036).
  double cov = 0;
  for (std::size_t i = 0; i + 1 < a.size(); ++i) cov += (a.values()[i] - mean) * (a.values()[i + 1] - mean);
  EXPECT_LT(std::abs(cov / (a.size() - 1) / (1.0 / 12.0)), 0.15);
}

TEST(Lic, ConstantFieldIsExactMovingAverageAlongTheFlow) {
  // With the flow along +x and a step of one voxel the streamline samples land on voxel
  // centres, so the box-kernel LIC is exactly the moving average of the noise along x.
  const Dims d{40, 6, 5};
  const VectorVolume f = constant_field(d, {2.0f, 0.0f, 0.0f});
  const ScalarVolume noise = white_noise(d, 7);
  LicOptions opt;
  opt.length_voxels = 4.0f;
  opt.step_voxels = 1.0f;
  const ScalarVolume lic = lic_direct(f, noise, opt);
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 4; i < d.x - 4; ++i) {
        double s = 0;
        for (int t = -4; t <= 4; ++t) s += noise.at(i + t, j, k);
        ASSERT_NEAR(lic.at(i, j, k), s / 9.0, 1e-5) << i << "," << j << "," << k;
      }
  // Near the boundary the kernel is truncated and normalised by the points reached.
  double s = 0;
  for (int t = 0; t <= 4; ++t) s += noise.at(t, 2, 2);
  EXPECT_NEAR(lic.at(0, 2, 2), s / 5.0, 1e-5);
}

TEST(Lic, ConstantFieldVariesAcrossTheFlowNotAlongIt) {
  const Dims d{32, 32, 32};
  const VectorVolume f = constant_field(d, {0.0f, 0.0f, 1.0f});
  const ScalarVolume lic = lic_direct(f, white_noise(d, 3), LicOptions{8.0f, 0.5f});
  const double along = mean_abs_neighbour_diff(lic, 2, 9);
  const double across_x = mean_abs_neighbour_diff(lic, 0, 9);
  const double across_y = mean_abs_neighbour_diff(lic, 1, 9);
  // Along the flow neighbours share 31 of 33 samples: differences ~1/33 of the noise
  // range; across, they share none: ~ sqrt(2) sigma / sqrt(33)-ish. Expect a factor > 4.
  EXPECT_LT(along * 4.0, across_x);
  EXPECT_LT(along * 4.0, across_y);
  EXPECT_GT(across_x, 0.02);
}

TEST(Lic, ScaleInvariantFrom1eMinus30To1e30) {
  const Dims d{16, 16, 16};
  VectorVolume f(d);
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 0; i < d.x; ++i) f.at(i, j, k) = {-(j - 7.5f), i - 7.5f, 0.3f};
  const ScalarVolume noise = white_noise(d, 5);
  const LicOptions opt{5.0f, 0.5f};
  const ScalarVolume ref = lic_direct(f, noise, opt);
  for (const float scale : {1e-30f, 1e30f}) {
    VectorVolume g = f;
    for (auto& v : g.values()) v *= scale;
    const ScalarVolume lic = lic_direct(g, noise, opt);
    for (std::size_t n = 0; n < ref.size(); ++n) {
      ASSERT_NEAR(lic.values()[n], ref.values()[n], 1e-5) << "scale " << scale << " voxel " << n;
    }
  }
}

TEST(Streamline, StatusesOfKnownCases) {
  const Dims d{10, 10, 10};
  const VectorVolume fx = constant_field(d, {1, 0, 0});
  const DirectionField dx(fx, 1.0f);
  // A straight line: exact positions, then the boundary.
  Streamline s = trace_streamline(dx, {2, 5, 5}, +1, {0.5f, 3.0f, 1000});
  EXPECT_EQ(s.status, StreamlineStatus::kOk);
  ASSERT_EQ(s.points.size(), 7u);
  EXPECT_NEAR(s.points.back().x, 5.0f, 1e-6);
  s = trace_streamline(dx, {7, 5, 5}, +1, {0.5f, 10.0f, 1000});
  EXPECT_EQ(s.status, StreamlineStatus::kLeftDomain);
  EXPECT_LE(s.points.back().x, 9.5f);
  s = trace_streamline(dx, {2, 5, 5}, +1, {0.5f, 10.0f, 3});
  EXPECT_EQ(s.status, StreamlineStatus::kStepLimit);

  const VectorVolume zero = constant_field(d, {0, 0, 0});
  s = trace_streamline(DirectionField(zero, 0.0f), {5, 5, 5}, +1, {});
  EXPECT_EQ(s.status, StreamlineStatus::kCriticalPoint);
  EXPECT_EQ(s.points.size(), 1u);

  VectorVolume nan = fx;
  nan.at(5, 5, 5) = {std::numeric_limits<float>::quiet_NaN(), 0, 0};
  s = trace_streamline(DirectionField(nan, 1.0f), {3, 5, 5}, +1, {0.5f, 5.0f, 100});
  EXPECT_EQ(s.status, StreamlineStatus::kNonFinite);
  for (const auto& p : s.points) EXPECT_TRUE(std::isfinite(p.x));
}

namespace {

std::array<std::uint32_t, 3> bits(const glm::vec3& v) {
  return {std::bit_cast<std::uint32_t>(v.x), std::bit_cast<std::uint32_t>(v.y), std::bit_cast<std::uint32_t>(v.z)};
}

// A 12 x 9 x 7 field that exercises every path of direction(): smooth rotation, a zero
// patch (critical points), NaN and infinity (non-finite), and vectors near 1e30 and
// 1e-30 whose |v|^2 leaves float range (the scale-invariant fallback).
VectorVolume awkward_field() {
  const Dims d{12, 9, 7};
  VectorVolume f(d);
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 0; i < d.x; ++i) f.at(i, j, k) = {-(j - 4.2f), i - 5.1f, 0.4f + 0.1f * k};
  for (int k = 0; k < 3; ++k) f.at(2, 2, k) = {0, 0, 0};
  f.at(8, 6, 3) = {std::numeric_limits<float>::quiet_NaN(), 0, 0};
  f.at(9, 2, 5) = {std::numeric_limits<float>::infinity(), 1, 0};
  // Non-finite values right after the end of a row and of a plane in memory.
  f.at(0, 4, 2) = {0, std::numeric_limits<float>::infinity(), 0};
  for (int i = 4; i < 7; ++i) f.at(i, 0, 4) = {std::numeric_limits<float>::quiet_NaN(), 0, 0};
  for (int i = 0; i < 4; ++i) f.at(i, 7, 6) = {3e30f, -2e30f, 1e30f};
  for (int i = 6; i < 10; ++i) f.at(i, 0, 0) = {2e-30f, 1e-30f, -3e-30f};
  return f;
}

}  // namespace

namespace {

struct LaneCounts {
  std::map<StreamlineStatus, int> seen;
  int refined_ok = 0, refined_failed = 0;
  int unstable_only = 0;  // steps cut by the stability test alone (no stage folded)
};

// rk4_lanes_step (the AVX2 path where the CPU has it) and its portable template against
// rk4_step, lane by lane, bit for bit, on random points and steps of `f` (y within
// `y_band` of the middle when that is given, else anywhere).
void compare_lanes(const VectorVolume& f, float field_scale, float critical_rel, LaneCounts& n, float y_band = 0) {
  const Dims d = f.dims();
  std::mt19937 rng(7);
  const float mid = 0.5f * static_cast<float>(d.y - 1);
  std::uniform_real_distribution<float> ux(-0.5f, d.x - 0.5f), uz(-0.5f, d.z - 0.5f);
  std::uniform_real_distribution<float> uy(y_band > 0 ? mid - y_band : -0.5f, y_band > 0 ? mid + y_band : d.y - 0.5f);
  const float steps[] = {0.5f, -0.5f, 1.3f, -2.0f, 0.0f, 4.0f};
  for (const glm::vec3 scale : {glm::vec3(1.0f), glm::vec3(1.0f, 0.5f, 0.25f)}) {
    const DirectionField df(f, field_scale, critical_rel, scale);
    for (int batch = 0; batch < 4000; ++batch) {
      glm::vec3 start[kRk4Lanes], p[kRk4Lanes], q[kRk4Lanes];
      float h[kRk4Lanes];
      for (int l = 0; l < kRk4Lanes; ++l) {
        start[l] = {ux(rng), uy(rng), uz(rng)};
        // Points in the last cell and on the last voxel of an axis, where corners coincide.
        if (rng() % 5 == 0) start[l].x = static_cast<float>(d.x - 1) + 0.3f * static_cast<float>(rng() % 2);
        if (rng() % 5 == 0) start[l].y = static_cast<float>(d.y - 1);
        if (rng() % 5 == 0) start[l].z = static_cast<float>(d.z - 1) + 0.2f;
        h[l] = steps[rng() % 6];
        p[l] = q[l] = start[l];
      }
      StreamlineStatus st[kRk4Lanes], st_t[kRk4Lanes];
      rk4_lanes_step(df, p, h, st);
      rk4_lanes_step<DirectionField>(df, q, h, st_t);
      for (int l = 0; l < kRk4Lanes; ++l) {
        glm::vec3 r = start[l];
        const StreamlineStatus s = rk4_step(df, r, h[l]);
        ++n.seen[s];
        // Steps whose single RK4 step folds or is unstable, and which the substeps then
        // complete or end; and those that only the stability test cut.
        glm::vec3 once = start[l], again = start[l];
        bool folded = false, fold_alone = false;
        (void)detail::rk4_single(df, once, h[l], nullptr, folded);
        (void)detail::rk4_single(df, again, h[l], nullptr, fold_alone, /*check_stable=*/false);
        n.refined_ok += folded && s == StreamlineStatus::kOk;
        n.refined_failed += folded && s != StreamlineStatus::kOk;
        n.unstable_only += folded && !fold_alone;
        ASSERT_EQ(st[l], s) << "lane " << l << " batch " << batch;
        ASSERT_EQ(st_t[l], s) << "lane " << l << " batch " << batch;
        ASSERT_EQ(bits(p[l]), bits(r)) << "lane " << l << " batch " << batch;
        ASSERT_EQ(bits(q[l]), bits(r)) << "lane " << l << " batch " << batch;
      }
    }
  }
}

}  // namespace

TEST(Rk4Lanes, SameBitsAndStatusesAsRk4Step) {
  // Whichever lanes fail and how.
  LaneCounts n;
  compare_lanes(awkward_field(), 5.0f, 0.02f, n);
  EXPECT_GT(n.seen[StreamlineStatus::kOk], 1000);
  EXPECT_GT(n.seen[StreamlineStatus::kLeftDomain], 10);
  EXPECT_GT(n.seen[StreamlineStatus::kCriticalPoint], 10);
  EXPECT_GT(n.seen[StreamlineStatus::kNonFinite], 10);
  // Both ends of the substep path are exercised, so the lanes' refinement is compared too.
  EXPECT_GT(n.refined_ok, 10);
  EXPECT_GT(n.refined_failed, 10);
}

TEST(Rk4Lanes, SameBitsWhereTheStabilityTestCutsSteps) {
  // The stiff field, k = 60 on 24 voxels of the unit box (lambda = 2.5 per voxel: h lambda
  // 1.25 at h = 0.5, 3.25 to 10 at the longer steps): steps beyond RK4's stability bound
  // that start near the attracting line (within 0.3 voxel, where the points are drawn) do
  // not fold, and are cut by rk4_unstable alone.
  const Dims d{24, 24, 6};
  const VectorVolume f = sample_field(*analytic_field("stiff", {{"k", 60.0}}, glm::dvec3(0.0), glm::dvec3(1.0)), d,
                                      {glm::dvec3(0.0), glm::dvec3(1.0 / 24)});
  LaneCounts n;
  compare_lanes(f, max_speed(f), 1e-6f, n, /*y_band=*/0.3f);
  std::printf("stiff field: %d steps cut by the stability test alone, %d cut steps completed\n", n.unstable_only,
              n.refined_ok);
  EXPECT_GT(n.unstable_only, 100);
  EXPECT_GT(n.refined_ok, 1000);
}

TEST(SampleLanes, SameBitsAsSampleTrilinear) {
  // The noise lookups of the LIC, eight at a time, including the last voxel (whose
  // neighbour in memory does not exist) and non-finite values: infinity right after the
  // last voxel of a row, which a sample on that row's x = nx - 1 must not touch.
  const Dims d{9, 5, 4};
  ScalarVolume v = white_noise(d, 3);
  v.at(0, 3, 1) = std::numeric_limits<float>::infinity();
  v.at(8, 4, 3) = std::numeric_limits<float>::quiet_NaN();  // the last voxel
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> ux(-0.5f, d.x - 0.5f), uy(-0.5f, d.y - 0.5f), uz(-0.5f, d.z - 0.5f);
  for (int batch = 0; batch < 4000; ++batch) {
    glm::vec3 p[kRk4Lanes];
    for (int l = 0; l < kRk4Lanes; ++l) {
      p[l] = {ux(rng), uy(rng), uz(rng)};
      if (rng() % 4 == 0) p[l].x = static_cast<float>(d.x - 1);
      if (rng() % 4 == 0) p[l].y = static_cast<float>(d.y - 1) + 0.25f;
      if (rng() % 4 == 0) p[l].z = static_cast<float>(d.z - 1);
    }
    float t[kRk4Lanes];
    internal::sample_trilinear_lanes(v, p, t);
    for (int l = 0; l < kRk4Lanes; ++l) {
      ASSERT_EQ(std::bit_cast<std::uint32_t>(t[l]), std::bit_cast<std::uint32_t>(sample_trilinear(v, p[l])))
          << "lane " << l << " batch " << batch;
    }
  }
}

TEST(SampleLanes, GradientIsTheTrilinearInterpolantsAndTheLanesGiveItsBits) {
  // The value has sample_trilinear's bits; the gradient is the interpolant's derivative:
  // exact on a linear volume, equal to a difference quotient inside a cell (trilinear is
  // linear along each axis there), and 0 on an axis where the sampler clamps.
  const Dims d{9, 5, 4};
  ScalarVolume lin(d);
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 0; i < d.x; ++i) lin.at(i, j, k) = 0.25f * i - 0.5f * j + 2.0f * k;
  const ScalarVolume v = white_noise(d, 3);
  std::mt19937 rng(12);
  std::uniform_real_distribution<float> ux(-0.5f, d.x - 0.5f), uy(-0.5f, d.y - 0.5f), uz(-0.5f, d.z - 0.5f);
  std::uniform_real_distribution<float> frac(0.2f, 0.8f);
  for (int batch = 0; batch < 2000; ++batch) {
    glm::vec3 p[kRk4Lanes], g[kRk4Lanes];
    float t[kRk4Lanes];
    for (int l = 0; l < kRk4Lanes; ++l) {
      p[l] = {ux(rng), uy(rng), uz(rng)};
      if (rng() % 4 == 0) p[l].x = static_cast<float>(d.x - 1);
      if (rng() % 8 == 0) p[l].y = -0.25f;
    }
    internal::sample_trilinear_gradient_lanes(v, p, t, g);
    for (int l = 0; l < kRk4Lanes; ++l) {
      glm::vec3 gs;
      const float ts = internal::sample_trilinear_gradient(v, p[l], gs);
      ASSERT_EQ(std::bit_cast<std::uint32_t>(ts), std::bit_cast<std::uint32_t>(sample_trilinear(v, p[l])));
      ASSERT_EQ(std::bit_cast<std::uint32_t>(t[l]), std::bit_cast<std::uint32_t>(ts)) << "lane " << l;
      for (int a = 0; a < 3; ++a) {
        ASSERT_EQ(std::bit_cast<std::uint32_t>(g[l][a]), std::bit_cast<std::uint32_t>(gs[a])) << "lane " << l;
      }
      if (p[l].y < 0.0f) {
        EXPECT_EQ(gs.y, 0.0f);
      }
      if (p[l].x == static_cast<float>(d.x - 1)) {
        EXPECT_EQ(gs.x, 0.0f);  // the last x: no cell beyond
      }
    }
  }
  for (int trial = 0; trial < 500; ++trial) {
    // A point well inside a cell, and a step that stays in it.
    const glm::vec3 p(static_cast<float>(rng() % 8) + frac(rng), static_cast<float>(rng() % 4) + frac(rng),
                      static_cast<float>(rng() % 3) + frac(rng));
    glm::vec3 g;
    (void)internal::sample_trilinear_gradient(lin, p, g);
    EXPECT_NEAR(g.x, 0.25f, 1e-5f);
    EXPECT_NEAR(g.y, -0.5f, 1e-5f);
    EXPECT_NEAR(g.z, 2.0f, 1e-5f);
    (void)internal::sample_trilinear_gradient(v, p, g);
    const float e = 0.1f;
    for (int a = 0; a < 3; ++a) {
      glm::vec3 hi = p, lo = p;
      hi[a] += e;
      lo[a] -= e;
      EXPECT_NEAR(g[a], (sample_trilinear(v, hi) - sample_trilinear(v, lo)) / (2 * e), 2e-5f) << "axis " << a;
    }
  }
}

TEST(Lic, NonFiniteAndZeroInputsGiveFiniteOutput) {
  const Dims d{12, 12, 12};
  VectorVolume f = constant_field(d, {0, 1, 0});
  f.at(6, 6, 6) = {INFINITY, 0, 0};
  f.at(3, 3, 3) = {NAN, NAN, NAN};
  for (int i = 0; i < 12; ++i) f.at(i, 9, 9) = {0, 0, 0};
  const ScalarVolume lic = lic_direct(f, white_noise(d, 1), {});
  for (float v : lic.values()) ASSERT_TRUE(std::isfinite(v));
}

TEST(Cavity, DivergenceFreeAndNoFlowThroughWalls) {
  // Central differences of the analytic field: divergence vanishes to O(h^2).
  const double h = 1e-5;
  for (double x : {0.1, 0.37, 0.5, 0.81})
    for (double y : {0.2, 0.5, 0.93})
      for (double z : {0.05, 0.6}) {
        const auto dxv = cavity_velocity({x + h, y, z}) - cavity_velocity({x - h, y, z});
        const auto dyv = cavity_velocity({x, y + h, z}) - cavity_velocity({x, y - h, z});
        const auto dzv = cavity_velocity({x, y, z + h}) - cavity_velocity({x, y, z - h});
        EXPECT_NEAR((dxv.x + dyv.y + dzv.z) / (2 * h), 0.0, 1e-6);
      }
  for (double a : {0.13, 0.5, 0.77})
    for (double b : {0.21, 0.64}) {
      EXPECT_NEAR(cavity_velocity({0, a, b}).x, 0.0, 1e-12);
      EXPECT_NEAR(cavity_velocity({1, a, b}).x, 0.0, 1e-12);
      EXPECT_NEAR(cavity_velocity({a, 0, b}).y, 0.0, 1e-12);
      EXPECT_NEAR(cavity_velocity({a, 1, b}).y, 0.0, 1e-12);
      EXPECT_NEAR(cavity_velocity({a, b, 0}).z, 0.0, 1e-12);
      EXPECT_NEAR(cavity_velocity({a, b, 1}).z, 0.0, 1e-12);
    }
  // It recirculates: the primary cell turns counter-clockwise about the z axis.
  EXPECT_GT(cavity_velocity({0.5, 0.1, 0.5}).x, 0.5);
  EXPECT_LT(cavity_velocity({0.5, 0.9, 0.5}).x, -0.5);
}

TEST(Field, SampleFieldPlacesVoxelCentres) {
  const Placement p{{1.0, 2.0, 3.0}, {0.5, 0.25, 2.0}};
  const VectorVolume v = sample_field([](const glm::dvec3& x) { return x; }, {4, 3, 2}, p);
  EXPECT_FLOAT_EQ(v.at(0, 0, 0).x, 1.25f);
  EXPECT_FLOAT_EQ(v.at(3, 2, 1).x, 2.75f);
  EXPECT_FLOAT_EQ(v.at(3, 2, 1).y, 2.625f);
  EXPECT_FLOAT_EQ(v.at(3, 2, 1).z, 6.0f);
  EXPECT_FLOAT_EQ(max_speed(VectorVolume({2, 1, 1}, {3e30f, 4e30f, 0})), 5e30f);
}

TEST(Quantize, WindowAndRounding) {
  ScalarVolume v({4, 1, 1});
  v.values() = {0.0f, 0.5f, 1.0f, NAN};
  const ByteVolume q = quantize(v, {0.0f, 1.0f});
  // [lo, hi] onto [1, 255]: 0.5 -> 1 + 127 = 128; NaN -> 0 (outside).
  EXPECT_EQ(std::vector<std::uint8_t>(q.values().begin(), q.values().end()),
            (std::vector<std::uint8_t>{1, 128, 255, 0}));
  EXPECT_EQ(quantize(v, {0.25f, 0.75f}).values()[0], 1);
  EXPECT_EQ(quantize(v, {0.25f, 0.75f}).values()[2], 255);
  // Window of a known distribution: values 0 and 2 alternating: mean 1, sigma 1.
  ScalarVolume w({10, 1, 1});
  for (int i = 0; i < 10; ++i) w.values()[i] = (i % 2) ? 2.0f : 0.0f;
  const QuantizeWindow win = contrast_window(w, 2.5f);
  EXPECT_NEAR(win.lo, -1.5f, 1e-6);
  EXPECT_NEAR(win.hi, 3.5f, 1e-6);
  const ScalarVolume c({3, 3, 3}, 7.0f);
  EXPECT_EQ(contrast_window(c).lo, 6.5f);
  const auto h = histogram(q);
  EXPECT_EQ(h[0], 1u);
  EXPECT_EQ(h[1], 1u);
  EXPECT_EQ(h[128], 1u);
  EXPECT_EQ(std::accumulate(h.begin(), h.end(), std::uint64_t{0}), 4u);
}

TEST(Volume, RefusesAbsurdSizesBeforeAllocating) {
  EXPECT_THROW(check_dims({0, 1, 1}), std::invalid_argument);
  EXPECT_THROW(check_dims({5000, 1, 1}), std::invalid_argument);
  EXPECT_THROW(check_dims({4096, 4096, 4096}), std::invalid_argument);
  EXPECT_THROW(ScalarVolume({4096, 4096, 200}), std::invalid_argument);
  EXPECT_NO_THROW(check_dims({1, 1, 4096}));
}

// A LIC by slabs (a bake that holds only a window of the field at a time) gives the whole
// LIC's bits, plane for plane: both methods, both integrators, with and without a mask,
// on an anisotropic grid. Outside each slab's window of lic_reach_planes the field and
// the noise are NaN and the mask 0, so any read beyond it would change the result (shown
// by a window half that wide). A flow along z (its lines reach furthest across the slabs)
// and the cavity.
TEST(Lic, BySlabsGivesTheWholeLicsBitsFromAWindowOfTheField) {
  const Dims d{10, 8, 46};
  Placement pl;
  pl.spacing = {1.0 / 10, 1.5 / 8, 2.0 / 46};
  const glm::dvec3 lo(0.0), hi(1.0, 1.5, 2.0);
  const glm::dvec3 inv = 1.0 / pl.spacing;
  const glm::vec3 scale(inv / std::max({inv.x, inv.y, inv.z}));
  const ScalarVolume noise = white_noise(d, 7);
  ByteVolume mask(d, 1);
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 0; i < d.x; ++i)
        if ((i * 7 + j * 3 + k) % 13 == 0 || (i > 6 && j < 3)) mask.at(i, j, k) = 0;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  auto windowed = [&](const auto& whole, auto poison, int lo_k, int hi_k) {
    auto w = whole;
    for (int k = 0; k < d.z; ++k)
      if (k < lo_k || k >= hi_k)
        for (int j = 0; j < d.y; ++j)
          for (int i = 0; i < d.x; ++i) w.at(i, j, k) = poison;
    return w;
  };
  int cases = 0;
  for (const char* name : {"uniform", "cavity"}) {
    const FieldParams params =
        std::string(name) == "uniform" ? FieldParams{{"vx", 0.1}, {"vy", 0.05}, {"vz", 1.0}} : FieldParams{};
    const VectorVolume field = sample_field(*analytic_field(name, params, lo, hi), d, pl);
    for (const bool fast : {false, true})
      for (const Integrator integ : {Integrator::kRk4, Integrator::kDp54})
        for (const bool masked : {false, true}) {
          LicOptions opt;
          opt.length_voxels = 4.0f;
          opt.block_voxels = 8;
          opt.integrator = integ;
          const LicInput in{&field, &noise, masked ? &mask : nullptr, scale};
          const ScalarVolume whole = fast ? lic_fast(in, opt) : lic_direct(in, opt);
          const int reach = lic_reach_planes(opt, fast);
          auto by_slabs = [&](int window) {
            ScalarVolume out(d, -1.0f);
            for (int k0 = 0; k0 < d.z; k0 += 16) {
              const int k1 = std::min(k0 + 16, d.z), wlo = std::max(0, k0 - window), whi = std::min(d.z, k1 + window);
              const VectorVolume wf = windowed(field, glm::vec3(nan), wlo, whi);
              const ScalarVolume wn = windowed(noise, nan, wlo, whi);
              const ByteVolume wm = windowed(mask, std::uint8_t{0}, wlo, whi);
              const LicInput win{&wf, &wn, masked ? &wm : nullptr, scale, max_speed(field)};
              lic_planes(win, opt, fast, k0, k1, out);
            }
            long differ = 0;
            for (std::size_t q = 0; q < out.size(); ++q)
              differ +=
                  std::bit_cast<std::uint32_t>(out.values()[q]) != std::bit_cast<std::uint32_t>(whole.values()[q]);
            return differ;
          };
          const std::string what = std::string(name) + (fast ? " fast" : " direct") +
                                   (integ == Integrator::kRk4 ? " rk4" : " dp54") + (masked ? " masked" : "");
          EXPECT_EQ(by_slabs(reach), 0) << what << ", reach " << reach;
          if (integ == Integrator::kRk4 && std::string(name) == "uniform") {
            EXPECT_GT(by_slabs(reach / 2), 0) << what << ": a window of half the reach went unnoticed";
          }
          ++cases;
        }
  }
  EXPECT_EQ(cases, 16);
  // A range FastLIC's blocks would straddle, or outside the field, is refused.
  LicOptions opt;
  opt.block_voxels = 8;
  ScalarVolume out(d);
  const VectorVolume field = sample_field(*analytic_field("cavity"), d, pl);
  const LicInput in{&field, &noise, nullptr, scale};
  EXPECT_THROW(lic_planes(in, opt, true, 4, 16, out), std::invalid_argument);
  EXPECT_THROW(lic_planes(in, opt, false, 40, 50, out), std::invalid_argument);
  EXPECT_NO_THROW(lic_planes(in, opt, true, 40, 46, out));  // the last block may be short
}
