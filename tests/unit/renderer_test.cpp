// Renderer parts that need no GL context.
#include "vlic/renderer/renderer.h"
#include "vlic/renderer/classify.h"
#include "vlic/renderer/cpu_reference.h"
#include "vlic/renderer/gl_object.h"
#include "vlic/renderer/internal/frame.h"
#include "vlic/renderer/malloc_pages.h"
#include "vlic/renderer/slice_geometry.h"
#include "vlic/renderer/transfer_function.h"

#include <gtest/gtest.h>

#include <glm/geometric.hpp>
#include <glm/trigonometric.hpp>

#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <type_traits>

using namespace vlic::renderer;

static_assert(!std::is_copy_constructible_v<GlTexture>);
static_assert(!std::is_copy_assignable_v<GlTexture>);
static_assert(std::is_nothrow_move_constructible_v<GlTexture>);
static_assert(std::is_nothrow_move_assignable_v<GlBuffer>);
static_assert(!std::is_default_constructible_v<GlProgram>);    // explicit NoCreate needed
static_assert(!std::is_constructible_v<GlTexture, unsigned>);  // adopt() or create() only

namespace {
int deleted = 0;
unsigned last_deleted = 0;
void count_delete(unsigned id) {
  ++deleted;
  last_deleted = id;
}
unsigned next_id = 1;
unsigned created_kind = ~0u;
unsigned count_create(unsigned kind) {
  created_kind = kind;
  return next_id++;
}
using Counted = GlObject<count_create, count_delete>;

double polygon_area(const std::vector<glm::dvec3>& p) {
  glm::dvec3 s(0.0);
  for (std::size_t i = 0; i < p.size(); ++i) s += glm::cross(p[i], p[(i + 1) % p.size()]);
  return 0.5 * glm::length(s);
}
}  // namespace

TEST(GlObject, NoCreateHoldsNothingAndMovesTransferOwnership) {
  deleted = 0;
  {
    Counted none{NoCreate};
    EXPECT_EQ(none.id(), 0u);
    EXPECT_FALSE(none);
  }
  EXPECT_EQ(deleted, 0);  // id 0 is never deleted
  {
    Counted a = Counted::adopt(5);
    Counted b = std::move(a);
    EXPECT_EQ(a.id(), 0u);
    EXPECT_EQ(b.id(), 5u);
    Counted c = Counted::adopt(6);
    c = std::move(b);  // deletes 6
    EXPECT_EQ(deleted, 1);
    EXPECT_EQ(c.id(), 5u);
  }
  EXPECT_EQ(deleted, 2);
}

TEST(GlObject, CreateOwnsTheNewNameOfItsKind) {
  deleted = 0;
  next_id = 7;
  {
    const Counted texture = Counted::create(0x806F);  // GL_TEXTURE_3D
    EXPECT_EQ(created_kind, 0x806Fu);
    EXPECT_EQ(texture.id(), 7u);
    const Counted buffer = Counted::create();
    EXPECT_EQ(created_kind, 0u);
    EXPECT_EQ(buffer.id(), 8u);
    EXPECT_EQ(deleted, 0);
  }
  EXPECT_EQ(deleted, 2);
  EXPECT_EQ(last_deleted, 7u);  // destroyed in reverse order: the first one last
}

TEST(SliceGeometry, PlaneThroughCubeGivesKnownPolygons) {
  const glm::dvec3 lo(0.0), hi(1.0);
  // Axis-aligned: a unit square.
  auto p = clip_plane_to_box(lo, hi, {0, 0, 1}, 0.5);
  ASSERT_EQ(p.size(), 4u);
  EXPECT_NEAR(polygon_area(p), 1.0, 1e-12);
  // Through the centre perpendicular to the diagonal: a regular hexagon of side 1/sqrt(2),
  // area (3 sqrt 3 / 2) s^2 = 3 sqrt(3) / 4.
  const glm::dvec3 n = glm::normalize(glm::dvec3(1, 1, 1));
  p = clip_plane_to_box(lo, hi, n, glm::dot(n, glm::dvec3(0.5)));
  ASSERT_EQ(p.size(), 6u);
  EXPECT_NEAR(polygon_area(p), 3.0 * std::sqrt(3.0) / 4.0, 1e-12);
  // Near a corner: a triangle. Outside: nothing.
  p = clip_plane_to_box(lo, hi, n, 0.1);
  EXPECT_EQ(p.size(), 3u);
  EXPECT_TRUE(clip_plane_to_box(lo, hi, n, 2.0).empty());
  // Ordered: consecutive cross products all point the same way (convex, no crossing).
  p = clip_plane_to_box(lo, hi, glm::normalize(glm::dvec3(0.3, 1, 0.2)), 0.6);
  for (std::size_t i = 0; i < p.size(); ++i) {
    const auto a = p[(i + 1) % p.size()] - p[i], b = p[(i + 2) % p.size()] - p[(i + 1) % p.size()];
    const auto c = p[1] - p[0], d = p[2] - p[1];
    EXPECT_GT(glm::dot(glm::cross(a, b), glm::cross(c, d)), 0.0);
  }
}

TEST(SliceGeometry, SlicesRunBackToFrontAndCoverTheDepth) {
  const glm::dvec3 eye(0.5, 0.5, 4.0), fwd(0, 0, -1);
  const auto tris = build_slices(glm::dvec3(0.0), glm::dvec3(1.0), eye, fwd, 0.1, 0.01);
  // Depths 3.0 .. 4.0 from the eye (box z in [0, 1]); slices at t = 3.9, 3.8, ..., 3.1 and
  // possibly 4.0: 9 or 10 squares, 2 triangles each.
  ASSERT_GE(tris.size(), 9u * 6u);
  ASSERT_LE(tris.size(), 10u * 6u);
  for (std::size_t i = 3; i < tris.size(); i += 3) {
    EXPECT_GE(tris[i].z, tris[i - 3].z - 1e-6);  // z rises: nearer to the eye
  }
  // Slices nearer than the near plane are dropped.
  EXPECT_TRUE(build_slices(glm::dvec3(0.0), glm::dvec3(1.0), eye, fwd, 0.1, 5.0).empty());
}

TEST(View, CheckViewRefusesWhatCannotBeRendered) {
  ViewState v;
  const RendererOptions opt;
  EXPECT_NO_THROW(check_view(v, opt));
  v.width = 0;
  EXPECT_THROW(check_view(v, opt), RendererError);
  v = {};
  v.height = 5000;
  EXPECT_THROW(check_view(v, opt), RendererError);
  v = {};
  v.camera.target = v.camera.eye;
  EXPECT_THROW(check_view(v, opt), RendererError);
  v = {};
  v.camera.up = v.camera.target - v.camera.eye;
  EXPECT_THROW(check_view(v, opt), RendererError);
  v = {};
  v.camera.eye.x = NAN;
  EXPECT_THROW(check_view(v, opt), RendererError);
}

TEST(View, FrameMatricesBracketTheBox) {
  Camera c;
  c.eye = {0.5, 0.5, 3.0};
  c.target = {0.5, 0.5, 0.5};
  const auto m = frame_matrices(c, 1.6, glm::dvec3(0.0), glm::dvec3(1.0));
  EXPECT_NEAR(m.near_dist, 2.0 * 0.99, 1e-12);
  EXPECT_NEAR(m.far_dist, 3.0 * 1.01, 1e-12);
  // Eye inside the box: near stays positive and small.
  c.eye = {0.5, 0.5, 0.6};
  const auto n = frame_matrices(c, 1.0, glm::dvec3(0.0), glm::dvec3(1.0));
  EXPECT_GT(n.near_dist, 0.0);
  EXPECT_LT(n.near_dist, 1e-3);
}

namespace {
// The box's corners in normalised device coordinates of the renderer's own matrices.
std::vector<glm::dvec3> projected_corners(const Camera& c, double aspect, const glm::dvec3& lo, const glm::dvec3& hi) {
  const auto m = frame_matrices(c, aspect, lo, hi);
  std::vector<glm::dvec3> out;
  for (int i = 0; i < 8; ++i) {
    const glm::dvec3 p((i & 1) ? hi.x : lo.x, (i & 2) ? hi.y : lo.y, (i & 4) ? hi.z : lo.z);
    const glm::dvec4 q = m.projection * m.view * glm::dvec4(p, 1.0);
    out.emplace_back(glm::dvec3(q) / q.w);
  }
  return out;
}
}  // namespace

// A data set in world units (origin far from 0, spacing 1.6, as a user's VDB file is): the
// framed camera sees every corner, and the box fills a good part of the view.
TEST(View, ScreenRectCoversTheBoxWithAPixelOfMargin) {
  Camera cam;
  cam.projection = Projection::kOrthographic;
  cam.eye = {0.5, 0.5, 5.0};
  cam.target = {0.5, 0.5, 0.5};
  cam.up = {0.0, 1.0, 0.0};
  cam.ortho_height = 2.0;  // 2 x 4 world units on a 200 x 100 screen: 50 pixels a unit
  const glm::dvec3 lo(0.0), hi(1.0);
  const FrameMatrices m = frame_matrices(cam, 2.0, lo, hi);
  // x: pixels [75, 125) for the box, y: [25, 75); one more on each side.
  EXPECT_EQ(screen_rect(m, lo, hi, 200, 100), glm::ivec4(74, 24, 126, 76));
  // A box wider than the screen is clamped to it.
  EXPECT_EQ(screen_rect(m, glm::dvec3(-10.0, 0.0, 0.0), glm::dvec3(10.0, 1.0, 1.0), 200, 100),
            glm::ivec4(0, 24, 200, 76));
}

TEST(View, ScreenRectIsTheViewportWhereACornerIsBehindTheEye) {
  Camera cam;
  cam.eye = {0.5, 0.5, 0.6};  // inside the box
  cam.target = {0.5, 0.5, 0.0};
  const glm::dvec3 lo(0.0), hi(1.0);
  const FrameMatrices m = frame_matrices(cam, 1.0, lo, hi);
  EXPECT_EQ(screen_rect(m, lo, hi, 64, 48), glm::ivec4(0, 0, 64, 48));
}

TEST(View, FrameBoxSeesTheWholeBoxInWorldUnits) {
  const glm::dvec3 lo(1000.0, -250.0, 40.0), hi(1000.0 + 64 * 1.6, -250.0 + 48 * 1.6, 40.0 + 112 * 1.6);
  for (const double fov : {10.0, 30.0, 90.0}) {
    Camera like;  // the default camera aims at the unit cube, far outside this box
    like.fov_deg = fov;
    const Camera c = frame_box(lo, hi, like);
    EXPECT_EQ(c.target, 0.5 * (lo + hi));
    // The default camera's direction is kept.
    EXPECT_NEAR(glm::dot(glm::normalize(c.eye - c.target), glm::normalize(like.eye - like.target)), 1.0, 1e-12);
    const double r = 0.5 * glm::length(hi - lo);
    EXPECT_NEAR(glm::length(c.eye - c.target), r / std::sin(glm::radians(fov / 2)), 1e-9 * r);
    double extent = 0.0;
    for (const auto& q : projected_corners(c, 1.0, lo, hi)) {
      EXPECT_LE(std::abs(q.x), 1.0) << fov;
      EXPECT_LE(std::abs(q.y), 1.0) << fov;
      EXPECT_GT(q.z, -1.0);
      EXPECT_LT(q.z, 1.0);
      extent = std::max({extent, std::abs(q.x), std::abs(q.y)});
    }
    // Not lost in the middle: the sphere's fit leaves the box at least half the view.
    EXPECT_GT(extent, 0.5) << fov;
  }
  // Orthographic: the visible height is the bounding sphere's diameter.
  Camera ortho;
  ortho.projection = Projection::kOrthographic;
  const Camera o = frame_box(lo, hi, ortho);
  EXPECT_DOUBLE_EQ(o.ortho_height, glm::length(hi - lo));
  for (const auto& q : projected_corners(o, 1.0, lo, hi)) {
    EXPECT_LE(std::abs(q.x), 1.0);
    EXPECT_LE(std::abs(q.y), 1.0);
  }
}

// A portrait view (aspect 0.4): the narrower horizontal field of view decides.
TEST(View, FrameBoxFitsTheNarrowerSide) {
  const glm::dvec3 lo(0.0), hi(2.0, 1.0, 3.0);
  for (const auto projection : {Projection::kPerspective, Projection::kOrthographic}) {
    Camera like;
    like.projection = projection;
    for (const double aspect : {0.4, 1.0, 2.5}) {
      const Camera c = frame_box(lo, hi, like, aspect);
      for (const auto& q : projected_corners(c, aspect, lo, hi)) {
        EXPECT_LE(std::abs(q.x), 1.0) << aspect;
        EXPECT_LE(std::abs(q.y), 1.0) << aspect;
      }
    }
  }
}

TEST(View, FrameBoxMendsADegenerateDirectionAndUp) {
  Camera like;
  like.eye = like.target;  // no direction: the default camera's
  Camera c = frame_box(glm::dvec3(0.0), glm::dvec3(1.0), like);
  EXPECT_NO_THROW((void)frame_matrices(c, 1.6, glm::dvec3(0.0), glm::dvec3(1.0)));
  like = Camera{};
  like.eye = {0.5, 5.0, 0.5};  // looking straight down +y with up +y
  c = frame_box(glm::dvec3(0.0), glm::dvec3(1.0), like);
  EXPECT_LT(std::abs(glm::dot(glm::normalize(c.up), glm::normalize(c.eye - c.target))), 0.999);
  EXPECT_NO_THROW((void)frame_matrices(c, 1.6, glm::dvec3(0.0), glm::dvec3(1.0)));
}

TEST(Lut, DefaultTableIsItsPoints) {
  EXPECT_EQ(make_lut(default_transfer_function()), default_lut());
}

TEST(Lut, DefaultRampIsMonotoneAndNotTransparent) {
  const Lut lut = default_lut();
  for (int i = 1; i < 256; ++i) {
    EXPECT_GE(lut[i].r, lut[i - 1].r);
    if (i > 1) {
      EXPECT_GE(lut[i].a, lut[i - 1].a);
    }
  }
  EXPECT_EQ(lut[0].r, 0);
  EXPECT_EQ(lut[255].r, 255);
  EXPECT_EQ(lut[0].a, 0);  // outside the volume of interest
  EXPECT_GT(lut[1].a, 40);
}

TEST(Lut, ShiftRotatesEntriesOneTo255AndKeepsZero) {
  Lut lut{};
  for (int i = 0; i < 256; ++i) lut[i] = {static_cast<std::uint8_t>(i), 0, 0, 255};
  const Lut s = shift_lut(lut, 10);
  EXPECT_EQ(s[0].r, 0);
  EXPECT_EQ(s[11].r, 1);    // entry 11 shows what entry 1 held
  EXPECT_EQ(s[10].r, 255);  // wraps within 1..255
  EXPECT_EQ(s[255].r, 245);
  EXPECT_EQ(shift_lut(lut, 255), lut);
  EXPECT_EQ(shift_lut(lut, -245), s);  // -245 = 10 modulo 255
  EXPECT_EQ(shift_lut(lut, std::numeric_limits<int>::min())[0].r, 0);
}

TEST(TransferFunction, PiecewiseLinearWithStepsAndHeldEnds) {
  TransferFunction tf;
  tf.color = {{50, {0, 0, 0}}, {150, {1, 0.5, 0}}};
  tf.alpha = {{100, 0.0}, {100, 0.4}, {200, 0.8}};  // a step at 100
  const Lut lut = make_lut(tf);
  EXPECT_EQ(lut[10].r, 0);     // held before the first point
  EXPECT_EQ(lut[100].r, 128);  // halfway: 127.5 rounds up
  EXPECT_EQ(lut[100].g, 64);
  EXPECT_EQ(lut[250].r, 255);  // held after the last
  EXPECT_EQ(lut[99].a, 0);
  EXPECT_EQ(lut[100].a, 102);  // the step takes the later point: 0.4 * 255
  EXPECT_EQ(lut[150].a, 153);  // 0.6
  EXPECT_EQ(lut[255].a, 204);
  EXPECT_EQ(lut[0].a, 0);  // outside the volume of interest
  tf.alpha = {{0, 1.0}};
  EXPECT_EQ(make_lut(tf)[0].a, 0);
  tf.show_outside = true;
  EXPECT_EQ(make_lut(tf)[0].a, 255);
}

TEST(TransferFunction, InvalidPointsAreNamed) {
  auto msg = [](TransferFunction tf) {
    try {
      (void)make_lut(tf);
    } catch (const RendererError& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  TransferFunction ok;
  ok.color = {{0, {0, 0, 0}}};
  ok.alpha = {{0, 0.5}};
  EXPECT_EQ(msg(ok).find("accepted"), 0u);
  TransferFunction t = ok;
  t.alpha.clear();
  EXPECT_NE(msg(t).find("alpha needs 1 to 256 points"), std::string::npos);
  t = ok;
  t.alpha = {{10, 0.1}, {5, 0.2}};
  EXPECT_NE(msg(t).find("alpha[1].x is below"), std::string::npos);
  t = ok;
  t.color[0].rgb.g = NAN;
  EXPECT_NE(msg(t).find("color[0].rgb"), std::string::npos);
  t = ok;
  t.alpha[0].x = 256;
  EXPECT_NE(msg(t).find("alpha[0].x must be"), std::string::npos);
  t = ok;
  t.alpha[0].alpha = 1.5;
  EXPECT_NE(msg(t).find("alpha[0].alpha"), std::string::npos);
}

TEST(TransferFunction, PresetsFollowTheHistogramPeak) {
  // A Gaussian peak at 90 with sigma 12: half width at half maximum 1.1774 sigma = 14.
  std::vector<std::uint64_t> h(256, 0);
  h[0] = 1000000;  // outside the volume of interest: ignored
  for (int i = 1; i < 256; ++i) h[i] = static_cast<std::uint64_t>(1e5 * std::exp(-0.5 * std::pow((i - 90) / 12.0, 2)));
  const HistogramPeak p = find_peak(h);
  EXPECT_EQ(p.centre, 90);
  EXPECT_NEAR(p.left, 14, 1.5);
  EXPECT_NEAR(p.right, 14, 1.5);
  const Lut opaque = make_lut(preset_transfer_function(TfPreset::kOpaque, h));
  const Lut semi = make_lut(preset_transfer_function(TfPreset::kSemiTransparent, h));
  // Opaque: dense across the peak. Semi-transparent: clear up to the peak, rising after.
  EXPECT_GE(opaque[90 - 14].a, 64);
  EXPECT_GE(opaque[90].a, 90);
  EXPECT_EQ(semi[80].a, 0);
  EXPECT_EQ(semi[90].a, 0);
  EXPECT_GT(semi[110].a, 20);
  EXPECT_GT(semi[130].a, semi[110].a);
  // The colour ramp spans the peak: dark below, bright above.
  EXPECT_LT(opaque[62].r, 10);
  EXPECT_GT(opaque[118].r, 245);
  EXPECT_NEAR(opaque[90].r, 128, 3);
  // A shifted peak moves the ramps with it.
  std::rotate(h.begin() + 1, h.begin() + 41, h.end());  // peak now at 50
  EXPECT_EQ(find_peak(h).centre, 50);
  EXPECT_EQ(make_lut(preset_transfer_function(TfPreset::kSemiTransparent, h))[50].a, 0);
  EXPECT_GT(make_lut(preset_transfer_function(TfPreset::kSemiTransparent, h))[75].a, 20);
  TfPreset pr;
  EXPECT_TRUE(parse_preset("semi-transparent", pr));
  EXPECT_EQ(pr, TfPreset::kSemiTransparent);
  EXPECT_FALSE(parse_preset("solid", pr));
}

TEST(TransferFunction, PresetsOfABackgroundHistogramOpenOnlyTheStreaks) {
  // A LIC of sparse noise as tail_window quantises it: 40% empty space at 1, then streaks
  // falling off as exp(-(i - 1) / 40) up to 255.
  std::vector<std::uint64_t> h(256, 0);
  h[1] = 400000;
  double tail = 0;
  for (int i = 2; i < 256; ++i) {
    h[i] = static_cast<std::uint64_t>(15000 * std::exp(-(i - 1) / 40.0));
    tail += static_cast<double>(h[i]);
  }
  const HistogramPeak p = find_peak(h);
  EXPECT_TRUE(is_background_peak(h, p));
  const Lut semi = make_lut(preset_transfer_function(TfPreset::kSemiTransparent, h));
  const Lut opaque = make_lut(preset_transfer_function(TfPreset::kOpaque, h));
  // Semi-transparent: the background and the fainter half of the streaks are clear, the
  // brightest percent at full 0.35 (the peak rule opened every streak voxel: a white block).
  double open = 0;
  for (int i = 2; i < 256; ++i) open += semi[i].a > 0 ? static_cast<double>(h[i]) : 0.0;
  EXPECT_EQ(semi[1].a, 0);
  EXPECT_LE(open / tail, 0.52);
  EXPECT_GE(open / tail, 0.40);
  // The streaks' quantiles as the presets take them: over the bins beyond the peak's half
  // width.
  const int from = static_cast<int>(p.centre + p.right + 1);
  double streaks = 0;
  for (int i = from; i < 256; ++i) streaks += static_cast<double>(h[i]);
  const auto quantile = [&](double q) {
    int b = from;
    for (double seen = static_cast<double>(h[from]); seen < q * streaks; seen += static_cast<double>(h[++b])) {
    }
    return b;
  };
  EXPECT_EQ(semi[quantile(0.99)].a, std::lround(0.35 * 255));
  EXPECT_EQ(semi[quantile(0.5)].a, 0);
  EXPECT_GT(semi[quantile(0.5) + 5].a, 0);
  // Both: dark background, the streaks brightening to white at their 90% point.
  EXPECT_LT(opaque[1].r, 5);
  const int t90 = quantile(0.9);
  EXPECT_GE(opaque[t90].r, 254);
  EXPECT_LT(opaque[t90 / 2].r, 160);
  EXPECT_EQ(semi[t90].r, opaque[t90].r);
  // Opaque keeps every voxel dense, background included.
  EXPECT_GE(opaque[1].a, 63);
  // A central (Gaussian) peak is not a background; nor is a histogram with nothing in
  // 1..255 (every voxel outside the VOI), whose presets keep the design peak 128 +- 32.
  std::vector<std::uint64_t> g(256, 0);
  for (int i = 1; i < 256; ++i) g[i] = static_cast<std::uint64_t>(1e5 * std::exp(-0.5 * std::pow((i - 128) / 30.0, 2)));
  EXPECT_FALSE(is_background_peak(g, find_peak(g)));
  std::vector<std::uint64_t> empty(256, 0);
  empty[0] = 1000;
  EXPECT_FALSE(is_background_peak(empty, find_peak(empty)));
  const TransferFunction e = preset_transfer_function(TfPreset::kSemiTransparent, empty);
  EXPECT_EQ(e.alpha.front().x, 128.0);
  EXPECT_EQ(e.alpha.back().x, 128.0 + 2.5 * 32);
}

TEST(Classify, OpacityCorrectionAndPremultiplication) {
  Lut lut{};
  lut[7] = {255, 128, 0, 128};
  const ClassifiedLut one = classified_lut(lut, 0, 1.0);
  EXPECT_NEAR(one[7].a, 128 / 255.0, 1e-6);
  EXPECT_NEAR(one[7].r, 128 / 255.0, 1e-6);
  EXPECT_NEAR(one[7].g, (128 / 255.0) * (128 / 255.0), 1e-6);
  const ClassifiedLut half = classified_lut(lut, 0, 0.5);
  // Two half steps make one full step: (1 - a_half)^2 = 1 - a.
  EXPECT_NEAR((1 - half[7].a) * (1 - half[7].a), 1 - one[7].a, 1e-6);
  EXPECT_NEAR(classified_lut(lut, 3, 1.0)[10].a, one[7].a, 1e-7);  // the shift applies
}

TEST(Classify, RayIntervalHonoursBoxNearPlaneAndClipPlanes) {
  const glm::dvec3 lo(0.0), hi(1.0), eye(0.5, 0.5, 3.0), fwd(0, 0, -1);
  RayInterval r = ray_interval(eye, fwd, lo, hi, fwd, 0.1, {});
  EXPECT_DOUBLE_EQ(r.t0, 2.0);
  EXPECT_DOUBLE_EQ(r.t1, 3.0);
  r = ray_interval(eye, fwd, lo, hi, fwd, 2.5, {});  // near plane inside the box
  EXPECT_DOUBLE_EQ(r.t0, 2.5);
  r = ray_interval(eye, fwd, lo, hi, fwd, 0.1, {{{0, 0, 1}, 0.25}});  // keep z >= 0.25
  EXPECT_DOUBLE_EQ(r.t1, 2.75);
  r = ray_interval(eye, fwd, lo, hi, fwd, 0.1, {{{0, 0, -2}, -1.5}});  // keep z <= 0.75
  EXPECT_DOUBLE_EQ(r.t0, 2.25);
  EXPECT_TRUE(ray_interval(eye, fwd, lo, hi, fwd, 0.1, {{{0, 0, 1}, 2.0}}).empty());
  // A ray parallel to a face and outside it misses; parallel to a clip plane on the
  // dropped side misses.
  EXPECT_TRUE(ray_interval({1.5, 0.5, 3}, fwd, lo, hi, fwd, 0.1, {}).empty());
  EXPECT_TRUE(ray_interval(eye, fwd, lo, hi, fwd, 0.1, {{{1, 0, 0}, 0.7}}).empty());
  EXPECT_FALSE(ray_interval(eye, fwd, lo, hi, fwd, 0.1, {{{1, 0, 0}, 0.3}}).empty());
}

TEST(Classify, BricksCoverTheirAprons) {
  vlic::flow::ByteVolume v(vlic::flow::Dims{20, 16, 16});
  v.at(8, 3, 3) = 200;  // first voxel of brick x = 1; also in the apron of brick x = 0
  const BrickGrid g = make_brick_grid(v, 8);
  EXPECT_EQ(g.dims.x, 3);
  EXPECT_EQ(g.max[0], 200);
  EXPECT_EQ(g.max[1], 200);
  EXPECT_EQ(g.max[2], 0);
  EXPECT_EQ(g.min[0], 0);
  Lut lut{};
  lut[200].a = 10;
  std::vector<std::uint8_t> occ = brick_occupancy(g, classified_lut(lut, 0, 1.0));
  EXPECT_EQ(std::count(occ.begin(), occ.end(), 1), 2);
  const VoxelBox box = occupied_box(g, occ, v.dims());
  EXPECT_EQ(box.lo, glm::ivec3(0));
  EXPECT_EQ(box.hi, glm::ivec3(17, 9, 9));
  lut[200].a = 0;
  occ = brick_occupancy(g, classified_lut(lut, 0, 1.0));
  EXPECT_TRUE(occupied_box(g, occ, v.dims()).empty());
}

TEST(CpuReference, UniformSlabHasTheClosedFormColour) {
  // A box of constant value seen face-on through its depth of 10 voxels with opacity a
  // per voxel: alpha = 1 - (1 - a)^10, colour premultiplied, over a black background.
  vlic::flow::ByteVolume v(vlic::flow::Dims{10, 10, 10});
  for (auto& b : v.values()) b = 100;
  vlic::flow::Placement pl;
  pl.spacing = glm::dvec3(0.1);
  ViewState view;
  view.width = 9;
  view.height = 9;
  view.background = glm::vec3(0.0f);
  view.camera.eye = {0.5, 0.5, 5.0};
  view.camera.target = {0.5, 0.5, 0.5};
  view.camera.fov_deg = 2.0;                     // nearly parallel rays: depth 10 voxels for every pixel
  for (auto& e : view.lut) e = {255, 0, 0, 51};  // a = 0.2
  const ImageF img = render_reference(v, pl, view, {}, {0.01});
  const double expect = 1.0 - std::pow(0.8, 10.0);
  EXPECT_NEAR(img.rgb[4 * 9 + 4].r, expect, 2e-3);
  EXPECT_NEAR(img.rgb[4 * 9 + 4].g, 0.0, 1e-12);
  const ImageError e = compare(to_image(img), img);
  EXPECT_LT(e.max_abs, 0.5 / 255 + 1e-9);
}

// restart_with_huge_page_malloc, run in fresh copies of this test program (one thread, so
// setenv and execv are safe): stage "call" calls it and exits 7 if it returned; stage
// "restarted" (what execv started) exits 0 when its environment is the expected one.
namespace {
constexpr const char* kMallocTest = "MallocPages.RestartsOnceWithTheTunableUnlessTold";

int run_stage(const std::vector<std::string>& env) {
  std::vector<std::string> args = {"/proc/self/exe", std::string("--gtest_filter=") + kMallocTest};
  std::vector<char*> argv, envp;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  std::vector<std::string> e = env;
  for (auto& x : e) envp.push_back(x.data());
  envp.push_back(nullptr);
  pid_t pid = 0;
  if (::posix_spawn(&pid, "/proc/self/exe", nullptr, nullptr, argv.data(), envp.data()) != 0) return -1;
  int status = 0;
  if (::waitpid(pid, &status, 0) != pid || !WIFEXITED(status)) return -1;
  return WEXITSTATUS(status);
}
}  // namespace

TEST(MallocPages, RestartsOnceWithTheTunableUnlessTold) {
  if (const char* stage = std::getenv("VLIC_TEST_MALLOC_STAGE"); stage && *stage) {
    const std::string st = stage;
    if (st == "call") {
      ::setenv("VLIC_TEST_MALLOC_STAGE", "restarted", 1);
      std::vector<std::string> args = {"/proc/self/exe", std::string("--gtest_filter=") + kMallocTest};
      std::vector<char*> argv;
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      vlic::renderer::restart_with_huge_page_malloc(argv.data());
      std::_Exit(7);  // no restart
    }
    const char* want = std::getenv("VLIC_TEST_MALLOC_WANT");
    const char* got = std::getenv("GLIBC_TUNABLES");
    const char* as_is = std::getenv("VLIC_MALLOC_AS_IS");
    const bool ok = want && got && std::string(got) == want && as_is && std::string(as_is) == "1";
    std::_Exit(ok ? 0 : 3);
  }
  const std::string call = "VLIC_TEST_MALLOC_STAGE=call";
  // No tunables: restarted with the one tunable.
  EXPECT_EQ(run_stage({call, "VLIC_TEST_MALLOC_WANT=glibc.malloc.hugetlb=1"}), 0);
  // Others of the caller's: kept, the tunable after them.
  EXPECT_EQ(run_stage({call, "GLIBC_TUNABLES=glibc.malloc.tcache_count=8",
                       "VLIC_TEST_MALLOC_WANT=glibc.malloc.tcache_count=8:glibc.malloc.hugetlb=1"}),
            0);
  // The caller's own choice of it, or VLIC_MALLOC_AS_IS: no restart.
  EXPECT_EQ(run_stage({call, "GLIBC_TUNABLES=glibc.malloc.hugetlb=0"}), 7);
  EXPECT_EQ(run_stage({call, "VLIC_MALLOC_AS_IS=1"}), 7);
}
