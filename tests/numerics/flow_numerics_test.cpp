// Convergence and stability of the flow core, with asserted orders and bounds.
#include "vlic/flow/field.h"
#include "vlic/flow/lic.h"
#include "vlic/flow/noise.h"
#include "vlic/flow/streamline.h"
#include "vlic/scene/bundle.h"

#include <gtest/gtest.h>

#include <tbb/global_control.h>
#include <cstdio>

#include <cmath>
#include <numbers>

using namespace vlic;
using namespace vlic::flow;

namespace {

// A rotation about the z axis through the centre of a 64^3 grid of unit voxels.
AnalyticDirectionField rotation_field() {
  const Dims d{64, 64, 64};
  const Placement pl{glm::dvec3(0.0), glm::dvec3(1.0)};
  return AnalyticDirectionField(*analytic_field("rotation", {}, glm::dvec3(0.0), glm::dvec3(64.0)), d, pl);
}

// Position error after arc length S from a point at radius r0 in the rotation field.
double circle_error(const StreamlineOptions& opt, double r0, long* evals = nullptr) {
  const auto f = rotation_field();
  const glm::dvec3 c = f.to_voxel(glm::dvec3(32.0));
  const glm::dvec3 seed = c + glm::dvec3(r0, 0.0, 0.0);
  const auto line = trace(f, seed, +1, opt);
  EXPECT_EQ(line.status, StreamlineStatus::kOk);
  const double S = opt.length_voxels;
  // Counter-clockwise (omega = 1 > 0): angle S / r0.
  const glm::dvec3 exact = c + r0 * glm::dvec3(std::cos(S / r0), std::sin(S / r0), 0.0);
  if (evals) *evals = line.evaluations;
  return glm::length(line.points.back() - exact);
}

double rms_diff(const ScalarVolume& a, const ScalarVolume& b) {
  double s = 0;
  for (std::size_t i = 0; i < a.size(); ++i)
    s += double(a.values()[i] - b.values()[i]) * (a.values()[i] - b.values()[i]);
  return std::sqrt(s / a.size());
}

double stddev(const ScalarVolume& a) {
  double m = 0, m2 = 0;
  for (float v : a.values()) m += v, m2 += double(v) * v;
  m /= a.size();
  return std::sqrt(m2 / a.size() - m * m);
}

}  // namespace

TEST(Rk4, ObservedOrderIsFour) {
  // Arc length 40 on a circle of radius 20 (two radians): errors e(h) for h = 2 .. 0.25;
  // the observed order log2(e(h) / e(h/2)) of a fourth-order method lies in [3.7, 4.3]
  // (the issue's acceptance band) once h is in the asymptotic range.
  StreamlineOptions opt;
  opt.length_voxels = 40.0f;
  double prev = 0;
  for (const float h : {2.0f, 1.0f, 0.5f, 0.25f}) {
    opt.step_voxels = h;
    const double e = circle_error(opt, 20.0);
    if (prev > 0) {
      const double order = std::log2(prev / e);
      EXPECT_GE(order, 3.7) << "h = " << h;
      EXPECT_LE(order, 4.3) << "h = " << h;
    }
    prev = e;
  }
  EXPECT_LT(prev, 1e-7);  // h = 0.25: e ~ S h^4 / (c r^3) is far below a voxel
}

TEST(Dp54, MeetsItsTolerance) {
  StreamlineOptions opt;
  opt.integrator = Integrator::kDp54;
  opt.length_voxels = 60.0f;
  opt.step_voxels = 60.0f;  // one output point at the end: the controller picks every step
  opt.dp54.h_max = 30.0;    // and no step bound below what the tolerance allows
  double prev = 1e9;
  for (const double tol : {1e-4, 1e-6, 1e-8, 1e-10}) {
    opt.dp54.atol = opt.dp54.rtol = tol;
    long evals = 0;
    const double e = circle_error(opt, 15.0, &evals);
    // Local error per step is held below tol (relative to positions ~ 50 voxels) and
    // accumulates over the steps: bound the global error by 100 tol * S (margin ~10).
    EXPECT_LT(e, 100.0 * tol * 60.0) << "tol " << tol;
    EXPECT_LT(e, prev) << "tol " << tol;  // tighter tolerance, smaller error
    prev = e;
  }
}

TEST(Dp54, HillVortexStreamFunctionIsConserved) {
  // psi is constant along streamlines of Hill's vortex: its drift is the exact error.
  const Dims d{64, 64, 64};
  const Placement pl{glm::dvec3(0.0), glm::dvec3(1.0 / 64)};
  const auto fn = *analytic_field("hill");
  const AnalyticDirectionField f(fn, d, pl);
  const glm::dvec3 c(0.5), seedw(0.62, 0.5, 0.45);  // inside the vortex (radius 0.35)
  const double a = 0.35;
  StreamlineOptions opt;
  opt.integrator = Integrator::kDp54;
  opt.length_voxels = 80.0f;
  opt.dp54.atol = opt.dp54.rtol = 1e-9;
  const auto line = trace(f, f.to_voxel(seedw), +1, opt);
  ASSERT_EQ(line.status, StreamlineStatus::kOk);
  const double psi0 = hill_stream_function(seedw, c, a, 1.0);
  double worst = 0;
  for (const auto& p : line.points)
    worst = std::max(worst, std::abs(hill_stream_function(f.to_world(p), c, a, 1.0) - psi0));
  EXPECT_LT(worst / std::abs(psi0), 1e-6);
}

TEST(Integrators, StiffFieldStaysFiniteAndCollapsesOntoTheAxis) {
  // v = (1, -k (y - cy), 0) with k = 1000 per unit on a unit box of 64 voxels: the
  // direction turns over 1/k = 0.064 voxel. Both integrators must stay finite and
  // end (no endless loop), and DP5(4) must land on the axis y = cy.
  const Dims d{64, 64, 8};
  const Placement pl{glm::dvec3(0.0), glm::dvec3(1.0 / 64)};
  const AnalyticDirectionField f(*analytic_field("stiff"), d, pl);
  const glm::dvec3 seed = f.to_voxel({0.1, 0.7, 0.06});  // z inside the 8-voxel slab
  for (const auto integ : {Integrator::kRk4, Integrator::kDp54}) {
    StreamlineOptions opt;
    opt.integrator = integ;
    opt.length_voxels = 30.0f;
    opt.max_steps = 200000;
    const auto line = trace(f, seed, +1, opt);
    for (const auto& p : line.points) ASSERT_TRUE(std::isfinite(p.x + p.y + p.z));
    if (integ == Integrator::kDp54) {
      ASSERT_EQ(line.status, StreamlineStatus::kOk);
      EXPECT_NEAR(f.to_world(line.points.back()).y, 0.5, 1e-3);
    }
  }
}

// Issue 19, defect 1: at the default step of 0.5 voxel RK4 folded across the attracting
// line of the stiff field (h lambda beyond its stability bound) and ended the line as a
// "critical point" after 28 of its 61 points, at full speed. A folding step is now cut into
// substeps: the line runs its whole length, on the DP5(4) line within a small distance;
// and a real critical point (a sink) still ends a line.
TEST(Integrators, Rk4ReachesFullLengthOnAStiffFieldAndStopsOnlyAtRealCriticalPoints) {
  const Dims d{64, 64, 8};
  const Placement pl{glm::dvec3(0.0), glm::dvec3(1.0 / 64)};
  for (const double k : {1000.0, 5000.0}) {
    const AnalyticDirectionField f(*analytic_field("stiff", {{"k", k}}, glm::dvec3(0.0), glm::dvec3(1.0)), d, pl);
    const glm::dvec3 seed = f.to_voxel({0.1, 0.7, 0.06});
    StreamlineOptions opt;
    opt.length_voxels = 30.0f;
    const auto rk4 = trace(f, seed, +1, opt);
    EXPECT_EQ(rk4.status, StreamlineStatus::kOk)
        << "k " << k << ": " << to_string(rk4.status) << " after " << rk4.points.size() << " points";
    ASSERT_EQ(rk4.points.size(), 61u) << "k " << k;
    StreamlineOptions ref = opt;
    ref.integrator = Integrator::kDp54;
    ref.dp54.atol = ref.dp54.rtol = 1e-10;
    ref.max_steps = 1000000;
    const auto dp = trace(f, seed, +1, ref);
    ASSERT_EQ(dp.points.size(), 61u) << "k " << k;
    double worst = 0;
    for (std::size_t i = 0; i < rk4.points.size(); ++i)
      worst = std::max(worst, glm::length(rk4.points[i] - dp.points[i]));
    EXPECT_LT(worst, 0.05) << "k " << k << ": RK4's line is off the DP5(4) line by " << worst << " voxels";
  }
  // A sink (v = -(p - c)): lines that reach the centre end there, as critical points.
  const AnalyticField sink = [](const glm::dvec3& w) { return -(w - glm::dvec3(0.5, 0.5, 0.06)); };
  const AnalyticDirectionField g(sink, d, pl, 1e-6);
  StreamlineOptions opt;
  opt.length_voxels = 40.0f;
  const auto line = trace(g, g.to_voxel({0.5 + 10.0 / 64, 0.5, 0.06}), +1, opt);
  EXPECT_EQ(line.status, StreamlineStatus::kCriticalPoint);
  EXPECT_LT(glm::length(g.to_world(line.points.back()) - glm::dvec3(0.5, 0.5, 0.06)) * 64, 1.0)
      << "the line ended a voxel or more from the sink";
}

// Between RK4's stability bound (h lambda = 2.785) and the first fold, a step does not fold
// at once: the line drifted off the attracting line until a stage turned by 45 degrees, and
// stayed 0.38-0.52 voxel off it in the three cases below (measured before the fix). The stages' estimate of
// h rho (rk4_unstable) now cuts such steps into substeps, where a stable step is left
// alone: the line stays on the DP5(4) line.
TEST(Integrators, Rk4JustBeyondItsStabilityBoundStaysOnTheAttractingLine) {
  const Dims d{64, 64, 8};
  const Placement pl{glm::dvec3(0.0), glm::dvec3(1.0 / 64)};
  struct Case {
    double k;
    float h;  // h lambda = h k / 64
  };
  for (const Case c : {Case{1000.0, 0.25f}, Case{500.0, 0.5f}, Case{300.0, 1.0f}}) {
    SCOPED_TRACE("k " + std::to_string(c.k) + ", h " + std::to_string(c.h));
    const AnalyticDirectionField f(*analytic_field("stiff", {{"k", c.k}}, glm::dvec3(0.0), glm::dvec3(1.0)), d, pl);
    StreamlineOptions opt;
    opt.step_voxels = c.h;
    opt.length_voxels = 40.0f;
    StreamlineOptions ref = opt;
    ref.integrator = Integrator::kDp54;
    ref.dp54.atol = ref.dp54.rtol = 1e-10;
    ref.max_steps = 1000000;
    // The approach to the line (its first half) carries RK4's large local error at h lambda
    // near 2.5, and shifts the later points along the line; across it (in y), the second
    // half shows whether the steps drift off.
    double worst = 0, settled = 0;
    for (const double y0 : {0.3, 0.52, 0.7}) {
      const glm::dvec3 seed = f.to_voxel({0.1, y0, 0.06});
      const auto rk4 = trace(f, seed, +1, opt);
      const auto dp = trace(f, seed, +1, ref);
      ASSERT_EQ(rk4.status, StreamlineStatus::kOk);
      ASSERT_EQ(rk4.points.size(), dp.points.size());
      for (std::size_t i = 0; i < rk4.points.size(); ++i) {
        const double e = glm::length(rk4.points[i] - dp.points[i]);
        worst = std::max(worst, e);
        if (2 * i >= rk4.points.size()) settled = std::max(settled, std::abs(rk4.points[i].y - dp.points[i].y));
      }
    }
    std::printf(
        "k %.0f, h %.2f (h lambda %.2f): RK4 off the DP5(4) line by at most %.2e voxels, %.2e across it "
        "on its second half\n",
        c.k, c.h, c.h * c.k / 64, worst, settled);
    EXPECT_LT(settled, 1e-3);
    EXPECT_LT(worst, 0.05);
  }
  // A stable step (h lambda = 1.56) is not cut: 4 evaluations a step, as before.
  const AnalyticDirectionField f(*analytic_field("stiff", {{"k", 200.0}}, glm::dvec3(0.0), glm::dvec3(1.0)), d, pl);
  StreamlineOptions opt;
  opt.length_voxels = 20.0f;
  const auto line = trace(f, f.to_voxel({0.1, 0.52, 0.06}), +1, opt);
  EXPECT_EQ(line.evaluations, 4 * long(line.points.size() - 1));
}

TEST(Lic, FastLicAgreesWithDirect) {
  const Dims d{48, 48, 48};
  const Placement pl{glm::dvec3(0.0), glm::dvec3(1.0 / 48)};
  const VectorVolume f = sample_field(*analytic_field("cavity"), d, pl);
  const ScalarVolume noise = white_noise(d, 11);
  LicOptions opt;
  opt.length_voxels = 6.0f;
  const LicInput in{&f, &noise, nullptr, glm::vec3(1.0f)};
  LicStats sd, sf, sn;
  const ScalarVolume direct = lic_direct(in, opt, {}, &sd);
  ASSERT_EQ(opt.deposit, FastDeposit::kGradient);  // the default
  const ScalarVolume fast = lic_fast(in, opt, {}, &sf);
  LicOptions nearest = opt;
  nearest.deposit = FastDeposit::kNearest;
  const ScalarVolume plain = lic_fast(in, nearest, {}, &sn);
  // FastLIC computes the kernel mean at streamline points up to half a voxel from the
  // voxel centre. Deposited as it is (nearest), it differs from the direct value by about
  // the change of the LIC across half a voxel: measured 0.39 of the LIC's standard
  // deviation with 32³ blocks (0.38 with 64³, 0.37 with the former one-line-at-a-time
  // seeding); bound 0.45. Moved to the centre by the noise gradient (gradient, the
  // default): measured 0.25; bound 0.3, and at most 0.7 of the nearest deposit's error,
  // which a wrong sign or offset of the correction (0.39 or worse) would fail.
  const double sigma = stddev(direct);
  const double e_fast = rms_diff(direct, fast), e_plain = rms_diff(direct, plain);
  std::printf("FastLIC vs direct: gradient deposit RMS %.4f = %.3f sigma, nearest %.3f sigma, %.2f hits per voxel\n",
              e_fast, e_fast / sigma, e_plain / sigma, sf.mean_hits);
  EXPECT_LT(e_plain, 0.45 * sigma);
  EXPECT_LT(e_fast, 0.3 * sigma);
  EXPECT_LT(e_fast, 0.7 * e_plain);
  EXPECT_GE(sf.min_hits, 1.0);
  EXPECT_EQ(sf.steps, sn.steps);        // the same lines: the deposit alone differs
  EXPECT_LT(sf.steps, 0.4 * sd.steps);  // and it does far less work
}

TEST(Lic, FastLicAgreesWithDirectInsideAMask) {
  // A spherical volume of interest: both methods give exactly 0 outside it, and inside
  // FastLIC stays close to the direct method.
  const Dims d{40, 40, 40};
  const Placement pl{glm::dvec3(0.0), glm::dvec3(1.0 / 40)};
  const VectorVolume f = sample_field(*analytic_field("cavity"), d, pl);
  const ScalarVolume noise = white_noise(d, 5);
  ByteVolume mask(d);
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 0; i < d.x; ++i) {
        const double r2 = (i - 19.5) * (i - 19.5) + (j - 19.5) * (j - 19.5) + (k - 19.5) * (k - 19.5);
        mask.at(i, j, k) = r2 < 16.0 * 16.0;
      }
  LicOptions opt;
  opt.length_voxels = 6.0f;
  const LicInput in{&f, &noise, &mask, glm::vec3(1.0f)};
  LicStats sf;
  const ScalarVolume direct = lic_direct(in, opt);
  const ScalarVolume fast = lic_fast(in, opt, {}, &sf);
  double s = 0, m = 0, m2 = 0;
  long count = 0;
  for (std::size_t o = 0; o < mask.size(); ++o) {
    if (!mask.values()[o]) {
      ASSERT_EQ(direct.values()[o], 0.0f);
      ASSERT_EQ(fast.values()[o], 0.0f);
      continue;
    }
    const double a = direct.values()[o], b = fast.values()[o];
    s += (a - b) * (a - b);
    m += a;
    m2 += a * a;
    ++count;
  }
  m /= count;
  const double sigma = std::sqrt(m2 / count - m * m);
  // Streamlines end at the VOI's border, where kernels are cut short and FastLIC's
  // off-centre deposits differ most from the direct value. RMS difference with the
  // nearest deposit: 0.41 to 0.43 of the LIC's standard deviation (noise seeds 5 and 6),
  // against 0.3 to 0.4 without a mask; with the gradient deposit (the default): 0.26
  // (seed 5). 0.35 leaves room for spread and fails a mask leak or a misplaced deposit
  // (O(1) sigma), and the nearest deposit.
  std::printf("FastLIC vs direct inside a mask: %.3f sigma\n", std::sqrt(s / count) / sigma);
  EXPECT_LT(std::sqrt(s / count), 0.35 * sigma);
  EXPECT_GE(sf.min_hits, 1.0);
  // The mean is over the voxels in the mask, as the fewest is: never below it, and of the
  // order of the unmasked run's (it was divided by all voxels, 3.7 times as many here).
  EXPECT_GE(sf.mean_hits, sf.min_hits);
  LicStats all;
  (void)lic_fast(LicInput{&f, &noise, nullptr, glm::vec3(1.0f)}, opt, {}, &all);
  EXPECT_GT(sf.mean_hits, 0.5 * all.mean_hits);
  EXPECT_LT(sf.mean_hits, 2.0 * all.mean_hits);
}

TEST(Lic, ThreadCountDoesNotChangeTheBytes) {
  const Dims d{40, 36, 28};
  const Placement pl{glm::dvec3(0.0), glm::dvec3(1.0 / 40, 1.0 / 36, 1.0 / 28)};
  const VectorVolume f = sample_field(*analytic_field("abc"), d, pl);
  const ScalarVolume noise = white_noise(d, 2);
  LicOptions opt;
  opt.length_voxels = 5.0f;
  opt.block_voxels = 16;
  const LicInput in{&f, &noise, nullptr, glm::vec3(1.0f)};
  ScalarVolume d1, f1, d2, f2;
  {
    tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
    d1 = lic_direct(in, opt);
    f1 = lic_fast(in, opt);
  }
  {
    tbb::global_control two(tbb::global_control::max_allowed_parallelism, 2);
    d2 = lic_direct(in, opt);
    f2 = lic_fast(in, opt);
  }
  EXPECT_EQ(d1, d2);
  EXPECT_EQ(f1, f2);
}

TEST(Lic, ScaleInvarianceForBothMethods) {
  const Dims d{24, 24, 24};
  const Placement pl{glm::dvec3(0.0), glm::dvec3(1.0 / 24)};
  const VectorVolume f = sample_field(*analytic_field("tornado"), d, pl);
  const ScalarVolume noise = white_noise(d, 4);
  LicOptions opt;
  opt.length_voxels = 4.0f;
  for (const bool fast : {false, true}) {
    const LicInput in{&f, &noise, nullptr, glm::vec3(1.0f)};
    const ScalarVolume ref = fast ? lic_fast(in, opt) : lic_direct(in, opt);
    for (const float s : {1e-30f, 1e30f}) {
      VectorVolume g = f;
      for (auto& v : g.values()) v *= s;
      const LicInput gi{&g, &noise, nullptr, glm::vec3(1.0f)};
      const ScalarVolume r = fast ? lic_fast(gi, opt) : lic_direct(gi, opt);
      // Scaling by a non-power of two rounds each component once (relative 6e-8); the
      // directions agree to that, and so do the streamlines over 8 steps: 1e-5 leaves
      // two orders of margin, while a failed normalisation gives O(1) differences.
      double worst = 0;
      for (std::size_t i = 0; i < r.size(); ++i)
        worst = std::max(worst, double(std::abs(r.values()[i] - ref.values()[i])));
      EXPECT_LT(worst, 1e-5) << (fast ? "fast" : "direct") << " scale " << s;
    }
  }
}

TEST(Bake, ExtremeInputsBakeWithoutNaNOrHang) {
  const char* scenes[] = {
      // one-voxel-thick domain
      R"({"name":"thin","field":{"name":"rotation"},"resolution":[1,24,24],"lic":{"length_voxels":4}})",
      // non-cubic dimensions with anisotropic spacing
      R"({"name":"aniso","field":{"name":"abc"},"resolution":[40,24,16],"box":{"min":[0,0,0],"max":[2,1,0.5]},"lic":{"length_voxels":4,"method":"fast"}})",
      // all-zero field
      R"({"name":"zero","field":{"name":"uniform","params":{"vx":0,"vy":0,"vz":0}},"resolution":[16,16,16]})",
      // critical point in the middle, DP5(4)
      R"({"name":"saddle","field":{"name":"saddle"},"resolution":[20,20,20],"lic":{"integrator":"dp54","tolerance":1e-5,"length_voxels":3}})",
      // obstacle inside the domain, sparse noise with few gray levels
      R"({"name":"cyl","field":{"name":"cylinder"},"resolution":[32,32,4],"noise":{"kind":"sparse","density":0.02,"spot_radius":1.5,"levels":16}})",
      // stiff field
      R"({"name":"stiff","field":{"name":"stiff","params":{"k":5000}},"resolution":[32,32,4],"lic":{"method":"fast"}})",
  };
  for (const char* text : scenes) {
    const auto s = scene::parse_scene(text);
    const scene::Bundle b = scene::bake(s);
    for (float v : b.lic.values()) ASSERT_TRUE(std::isfinite(v)) << s.name;
    // A LIC is a mean of noise values in [0, 1]: anything outside is an artefact.
    for (float v : b.lic.values()) ASSERT_TRUE(v >= 0.0f && v <= 1.0f) << s.name << " " << v;
    EXPECT_GT(b.window.hi, b.window.lo) << s.name;
  }
}

// Issue 19, defect 5: this test was named for a bake's mask but called lic_direct alone
// and checked only the value range. What it shows now: NaN and Inf cells in the field
// (no mask) end the streamlines that reach them, every value stays finite and in the noise
// range, and voxels whose kernels cannot reach them keep exactly the clean field's value.
TEST(Lic, NonFiniteCellsEndStreamlinesAndChangeNothingOutOfTheirReach) {
  const Dims d{20, 20, 20};
  const VectorVolume clean(d, glm::vec3(1, 0.3f, 0));
  VectorVolume f = clean;
  const glm::ivec3 bad[] = {{10, 10, 10}, {5, 6, 7}};
  f.at(bad[0].x, bad[0].y, bad[0].z) = {NAN, 0, 0};
  f.at(bad[1].x, bad[1].y, bad[1].z) = {INFINITY, 1, 0};
  const ScalarVolume noise = white_noise(d, 9);
  LicOptions opt;
  opt.length_voxels = 4.0f;  // short kernels: most of the box lies out of the bad cells' reach
  const ScalarVolume lic = lic_direct(f, noise, opt);
  const ScalarVolume ref = lic_direct(clean, noise, opt);
  int far = 0, changed_near = 0;
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 0; i < d.x; ++i) {
        const float v = lic.at(i, j, k);
        ASSERT_TRUE(std::isfinite(v) && v >= 0.0f && v <= 1.0f) << i << " " << j << " " << k << ": " << v;
        double reach = 1e9;  // voxels to the nearest bad cell
        for (const auto& b : bad) reach = std::min(reach, glm::length(glm::dvec3(glm::ivec3(i, j, k) - b)));
        if (reach > opt.length_voxels + 2.0) {
          ++far;
          EXPECT_EQ(v, ref.at(i, j, k)) << i << " " << j << " " << k;
        } else {
          changed_near += v != ref.at(i, j, k);
        }
      }
  EXPECT_GT(far, 1000);
  EXPECT_GT(changed_near, 0) << "the bad cells changed nothing: were they read at all?";
}
