#include "vlic/renderer/renderer.h"
#include "vlic/scene/bundle.h"

#include <gtest/gtest.h>

#include <glm/vec4.hpp>

#include <algorithm>
#include <cmath>

namespace vlic::test {
extern renderer::EglContext* g_context;
}

using namespace vlic;

namespace {

struct Projected {
  double x0 = 1e30, y0 = 1e30, x1 = -1e30, y1 = -1e30;  // pixel AABB, y down
  double cx = 0, cy = 0;                                // the box centre
};

Projected project_box(const renderer::ViewState& v, const glm::dvec3& lo, const glm::dvec3& hi) {
  const auto m = renderer::frame_matrices(v.camera, double(v.width) / v.height, lo, hi);
  auto to_px = [&](const glm::dvec3& p, double& x, double& y) {
    const glm::dvec4 c = m.projection * m.view * glm::dvec4(p, 1.0);
    x = (c.x / c.w * 0.5 + 0.5) * v.width;
    y = (1.0 - (c.y / c.w * 0.5 + 0.5)) * v.height;
  };
  Projected r;
  for (int i = 0; i < 8; ++i) {
    double x, y;
    to_px({(i & 1) ? hi.x : lo.x, (i & 2) ? hi.y : lo.y, (i & 4) ? hi.z : lo.z}, x, y);
    r.x0 = std::min(r.x0, x);
    r.y0 = std::min(r.y0, y);
    r.x1 = std::max(r.x1, x);
    r.y1 = std::max(r.y1, y);
  }
  to_px(0.5 * (lo + hi), r.cx, r.cy);
  return r;
}

class GlRender : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_NE(test::g_context, nullptr);
    const scene::SceneDesc s =
        scene::parse_scene(R"({"name":"t","resolution":[32,32,32],"lic":{"length_voxels":4,"step_voxels":0.5}})");
    bundle_ = scene::bake(s);
  }
  scene::Bundle bundle_;
};

}  // namespace

TEST_F(GlRender, NonEmptyInsideProjectedBoxBackgroundOutside) {
  renderer::VolumeRenderer r(*test::g_context);
  const renderer::GpuVolume vol = r.upload(bundle_.lic8, bundle_.placement);
  renderer::ViewState v;
  v.width = 160;
  v.height = 100;
  const renderer::Image img = r.render(vol, v);
  ASSERT_EQ(img.width, 160);
  ASSERT_EQ(img.rgba.size(), 160u * 100u * 4u);

  const glm::dvec3 lo = bundle_.placement.origin;
  const glm::dvec3 hi = lo + glm::dvec3(32) * bundle_.placement.spacing;
  const Projected p = project_box(v, lo, hi);
  ASSERT_GT(p.x1 - p.x0, 20);  // the test view shows the box well inside the frame
  ASSERT_GT(p.x0, 1);
  ASSERT_LT(p.x1, v.width - 1);

  auto px = [&](int x, int y) {
    const std::uint8_t* q = &img.rgba[(std::size_t(y) * img.width + x) * 4];
    return glm::ivec4(q[0], q[1], q[2], q[3]);
  };
  // The clear colour, 8-bit: 0.08 * 255 = 20.4, 0.10 * 255 = 25.5 (rounding may go
  // either way at .5), alpha 1.
  const glm::ivec4 bg = px(0, 0);
  EXPECT_NEAR(bg.r, 20, 1);
  EXPECT_NEAR(bg.b, 26, 1);
  EXPECT_EQ(bg.a, 255);

  long outside_wrong = 0, inside = 0, inside_drawn = 0;
  double sum = 0, sum2 = 0;
  for (int y = 0; y < img.height; ++y) {
    for (int x = 0; x < img.width; ++x) {
      const glm::ivec4 c = px(x, y);
      EXPECT_EQ(c.a, 255);  // frames are opaque
      // One pixel of margin: rasterisation covers pixel centres inside the polygon.
      const bool out = x + 0.5 < p.x0 - 1 || x + 0.5 > p.x1 + 1 || y + 0.5 < p.y0 - 1 || y + 0.5 > p.y1 + 1;
      if (out) {
        outside_wrong += (c != bg);
      } else if (std::abs(x + 0.5 - p.cx) < 0.25 * (p.x1 - p.x0) && std::abs(y + 0.5 - p.cy) < 0.25 * (p.y1 - p.y0)) {
        // The middle half of the box's footprint is covered by the volume in this view.
        ++inside;
        inside_drawn += (c != bg);
        sum += c.r;
        sum2 += double(c.r) * c.r;
      }
    }
  }
  EXPECT_EQ(outside_wrong, 0);
  ASSERT_GT(inside, 100);
  EXPECT_EQ(inside_drawn, inside);
  // LIC, not a flat fill: the red channel varies (standard deviation over 10 of 255).
  const double mean = sum / inside;
  EXPECT_GT(std::sqrt(sum2 / inside - mean * mean), 10.0);

  // Same input twice: the same bytes.
  EXPECT_EQ(r.render(vol, v), img);
}

TEST_F(GlRender, TransparentLutShowsOnlyBackground) {
  renderer::VolumeRenderer r(*test::g_context);
  const renderer::GpuVolume vol = r.upload(bundle_.lic8, bundle_.placement);
  renderer::ViewState v;
  v.width = 64;
  v.height = 48;
  for (auto& e : v.lut) e.a = 0;
  const renderer::Image img = r.render(vol, v);
  for (std::size_t i = 0; i < img.rgba.size(); i += 4) {
    ASSERT_EQ(img.rgba[i], img.rgba[0]);
    ASSERT_EQ(img.rgba[i + 2], img.rgba[2]);
  }
}

TEST_F(GlRender, InvalidViewThrowsBeforeRendering) {
  renderer::VolumeRenderer r(*test::g_context);
  const renderer::GpuVolume vol = r.upload(bundle_.lic8, bundle_.placement);
  renderer::ViewState v;
  v.width = 5000;
  EXPECT_THROW((void)r.render(vol, v), renderer::RendererError);
  v = {};
  v.camera.eye = {0.5, 0.5, 0.5};  // inside the volume: renders, no NaN, no crash
  v.camera.target = {0.5, 0.5, 0.0};
  const auto img = r.render(vol, v);
  EXPECT_EQ(img.width, v.width);
}

// The arrows' length animation: the full-length mesh, scaled about its anchors in the
// vertex shader, draws what a mesh built at that length draws (float rounding apart);
// scale 1 draws the mesh as uploaded; and the scale changes the frame.
TEST_F(GlRender, ArrowLengthScaleDrawsTheArrowsOfThatLength) {
  renderer::VolumeRenderer r(*test::g_context);
  const renderer::GpuVolume vol = r.upload(bundle_.lic8, bundle_.placement);
  flow::VectorVolume field(bundle_.lic8.dims(), glm::vec3(0.0f));
  for (int k = 0; k < 32; ++k)
    for (int j = 0; j < 32; ++j)
      for (int i = 0; i < 32; ++i) field.at(i, j, k) = glm::vec3(-(j - 15.5f), i - 15.5f, 3.0f);  // a swirl
  renderer::ArrowPlane plane;
  plane.point = {0.5, 0.5, 0.5};
  plane.normal = {0.0, 0.0, 1.0};
  plane.stride = 2;
  plane.min_length = 0.5;
  plane.max_length = 3.0;
  plane.phase = 0.4;
  const renderer::GpuMesh full =
      r.upload_arrows(renderer::build_arrows(field, bundle_.placement, renderer::at_full_length(plane)));
  const renderer::ArrowMesh at_phase = renderer::build_arrows(field, bundle_.placement, plane);
  const renderer::GpuMesh built = r.upload_mesh(at_phase.vertices, at_phase.indices);
  renderer::ViewState v;
  v.width = 160;
  v.height = 120;
  v.camera.eye = {0.5, 0.5, 2.2};
  v.camera.target = {0.5, 0.5, 0.5};
  v.lut = renderer::Lut{};  // transparent volume: the arrows alone
  v.background = {0.0f, 0.0f, 0.0f};
  const renderer::GpuMesh* with_full[] = {&full};
  const renderer::GpuMesh* with_built[] = {&built};
  const renderer::Image at_one = r.render(vol, v, with_full);
  v.arrow_length_scale = renderer::arrow_length(plane) / renderer::arrow_length(renderer::at_full_length(plane));
  const renderer::Image scaled = r.render(vol, v, with_full);
  const renderer::Image reference = r.render(vol, v, with_built);  // the scale touches no mesh without anchors
  ASSERT_EQ(scaled.rgba.size(), reference.rgba.size());
  std::size_t lit = 0, differ = 0, changed = 0;
  for (std::size_t i = 0; i < scaled.rgba.size(); i += 4) {
    const bool on = scaled.rgba[i] + scaled.rgba[i + 1] + scaled.rgba[i + 2] > 0;
    lit += on;
    for (int c = 0; c < 3; ++c) {
      differ += std::abs(int(scaled.rgba[i + c]) - int(reference.rgba[i + c])) > 8;
      changed += scaled.rgba[i + c] != at_one.rgba[i + c];
    }
  }
  EXPECT_GT(lit, 800u);          // the arrows fill part of the frame
  EXPECT_LE(differ, lit / 100);  // edge pixels at most, from rounding
  EXPECT_GT(changed, lit / 4);   // shorter arrows: a different frame
  // Scale 1 is the uploaded mesh, bit for bit.
  v.arrow_length_scale = 1.0;
  const renderer::ArrowMesh full_mesh =
      renderer::build_arrows(field, bundle_.placement, renderer::at_full_length(plane));
  const renderer::GpuMesh plain = r.upload_mesh(full_mesh.vertices, full_mesh.indices);
  const renderer::GpuMesh* with_plain[] = {&plain};
  EXPECT_EQ(r.render(vol, v, with_plain).rgba, at_one.rgba);
  v.arrow_length_scale = 0.0;
  EXPECT_THROW((void)r.render(vol, v, with_full), renderer::RendererError);
}
