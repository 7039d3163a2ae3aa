// Renderer parts that need no GL context.
#include "vlic/renderer/gl_object.h"
#include "vlic/renderer/renderer.h"
#include "vlic/renderer/slice_geometry.h"

#include <gtest/gtest.h>

#include <glm/geometric.hpp>

#include <type_traits>

using namespace vlic::renderer;

static_assert(!std::is_copy_constructible_v<GlTexture>);
static_assert(!std::is_copy_assignable_v<GlTexture>);
static_assert(std::is_nothrow_move_constructible_v<GlTexture>);
static_assert(std::is_nothrow_move_assignable_v<GlBuffer>);
static_assert(!std::is_default_constructible_v<GlProgram>);  // explicit NoCreate needed
static_assert(!std::is_constructible_v<GlTexture, unsigned>);  // adopt() only

namespace {
int deleted = 0;
void count_delete(unsigned) { ++deleted; }
using Counted = GlObject<count_delete>;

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
