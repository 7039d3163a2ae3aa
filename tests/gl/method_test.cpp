// Both GL methods against the CPU reference renderer, clip planes, empty-space skipping,
// the table shift and extreme views.
#include "vlic/flow/volume.h"
#include "vlic/renderer/cpu_reference.h"
#include "vlic/renderer/renderer.h"
#include "vlic/renderer/transfer_function.h"
#include "vlic/scene/bundle.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>

namespace vlic::test {
extern renderer::EglContext* g_context;
}

using namespace vlic;
using renderer::RenderMethod;

namespace {

// One small baked LIC shared by the tests of this file (baking takes a moment).
const scene::Bundle& bundle() {
  static const scene::Bundle b = scene::bake(
      scene::parse_scene(R"({"name":"m","resolution":[40,32,36],"lic":{"length_voxels":4,"step_voxels":0.5}})"));
  return b;
}

renderer::ViewState small_view(RenderMethod method) {
  renderer::ViewState v;
  v.method = method;
  v.width = 96;
  v.height = 64;
  return v;
}

class Methods : public ::testing::TestWithParam<RenderMethod> {
 protected:
  void SetUp() override {
    ASSERT_NE(test::g_context, nullptr);
    r_ = std::make_unique<renderer::VolumeRenderer>(*test::g_context);
    vol_ = r_->upload(bundle().lic8, bundle().placement);
  }
  renderer::ImageF reference(const renderer::ViewState& v, double step = 0.05) {
    return renderer::render_reference(bundle().lic8, bundle().placement, v, {}, {step});
  }
  std::unique_ptr<renderer::VolumeRenderer> r_;
  renderer::GpuVolume vol_;
};

std::string name(const ::testing::TestParamInfo<RenderMethod>& p) {
  return p.param == RenderMethod::kSlicing ? "Slicing" : "RayCasting";
}

// Two 8-bit images of one size: the largest channel difference in levels and the RMS
// difference in units of full scale.
struct LevelDiff {
  int max = 0;
  double rms = 0.0;
};
LevelDiff level_diff(const renderer::Image& a, const renderer::Image& b) {
  LevelDiff d;
  double sq = 0.0;
  for (std::size_t i = 0; i < a.rgba.size(); ++i) {
    const int e = std::abs(int(a.rgba[i]) - int(b.rgba[i]));
    d.max = std::max(d.max, e);
    sq += double(e) * e;
  }
  d.rms = std::sqrt(sq / static_cast<double>(std::max<std::size_t>(a.rgba.size(), 1))) / 255.0;
  return d;
}

// The view of the mesh tests: from beyond the volume's top face (z), a little off its axis.
struct AboveView {
  renderer::ViewState v;
  glm::dvec3 lo, hi, c;  // the box and its centre
};
AboveView view_from_above(RenderMethod method) {
  AboveView a{small_view(method), bundle().placement.origin, {}, {}};
  a.hi = a.lo + glm::dvec3(bundle().lic8.dims().vec()) * bundle().placement.spacing;
  a.c = 0.5 * (a.lo + a.hi);
  a.v.camera.eye = {a.c.x + 0.3, a.c.y + 0.2, a.hi.z + 2.0};
  a.v.camera.target = a.c;
  a.v.slice_spacing_voxels = 0.5f;
  return a;
}

// A flat quad at height z in one colour, larger than the view.
std::vector<renderer::MeshVertex> z_quad(float z, const glm::vec3& col) {
  return {{{-5, -5, z}, {0, 0, 1}, col},
          {{6, -5, z}, {0, 0, 1}, col},
          {{6, 6, z}, {0, 0, 1}, col},
          {{-5, 6, z}, {0, 0, 1}, col}};
}
const std::vector<std::uint32_t> kQuadIndices = {0, 1, 2, 0, 2, 3};

}  // namespace

TEST_P(Methods, AgreesWithCpuReferenceAndConvergesAsSamplesGrow) {
  renderer::ViewState v = small_view(GetParam());
  const renderer::ImageF ref = reference(v);
  double last_rmse = 1.0;
  for (const float spacing : {2.0f, 1.0f, 0.5f, 0.25f}) {
    v.slice_spacing_voxels = spacing;
    const renderer::ImageError e = renderer::compare(r_->render(vol_, v), ref);
    std::printf("%s spacing %.2f: RMSE %.5f PSNR %.2f dB max %.4f over-8 %.4f\n", renderer::to_string(GetParam()),
                spacing, e.rmse, e.psnr_db, e.max_abs, e.frac_over);
    // Bounds with margin over what llvmpipe gives (printed above), in the manner of a
    // golden-image test: PSNR, the fraction of pixels off by more than 8 levels (the
    // box's silhouette aliases differently at each spacing) and a hard maximum.
    if (spacing <= 0.5f) {
      EXPECT_GT(e.psnr_db, 39.0) << spacing;
      EXPECT_LT(e.frac_over, 0.03) << spacing;
      EXPECT_LT(e.max_abs, 0.3) << spacing;
    } else if (spacing <= 1.0f) {
      EXPECT_GT(e.psnr_db, 33.0) << spacing;
      EXPECT_LT(e.frac_over, 0.10) << spacing;
    }
    if (spacing >= 0.5f) {
      EXPECT_LT(e.rmse, last_rmse) << spacing;
    } else {
      EXPECT_LT(e.rmse, 1.2 * last_rmse + 0.5 / 255.0) << spacing;  // at the floor: no worse
    }
    last_rmse = e.rmse;
  }
}

TEST_P(Methods, ClipPlanesKeepTheirSideAndMatchTheReference) {
  renderer::ViewState v = small_view(GetParam());
  v.slice_spacing_voxels = 0.5f;
  const glm::dvec3 lo = bundle().placement.origin;
  const glm::dvec3 hi = lo + glm::dvec3(bundle().lic8.dims().vec()) * bundle().placement.spacing;
  const glm::dvec3 c = 0.5 * (lo + hi);
  // Keep x >= centre, and cut a corner off with an oblique plane.
  v.clip_planes = {{{1, 0, 0}, c.x}, {{-1, -1, -1}, -(c.x + c.y + c.z) - 0.3}};
  const renderer::Image img = r_->render(vol_, v);
  const renderer::ImageError e = renderer::compare(img, reference(v));
  std::printf("%s clipped: RMSE %.5f PSNR %.2f max %.4f over-8 %.4f\n", renderer::to_string(GetParam()), e.rmse,
              e.psnr_db, e.max_abs, e.frac_over);
  EXPECT_GT(e.psnr_db, 33.0);
  EXPECT_LT(e.frac_over, 0.03);  // plane edges may differ by a pixel
  // The clip really removed something: the image differs from the unclipped one in many
  // pixels, and the kept side is drawn.
  renderer::ViewState u = v;
  u.clip_planes.clear();
  const renderer::Image full = r_->render(vol_, u);
  long differ = 0;
  for (std::size_t i = 0; i < img.rgba.size(); i += 4) differ += img.rgba[i] != full.rgba[i];
  EXPECT_GT(differ, 300);
  // Keeping both sides of one plane leaves nothing.
  v.clip_planes = {{{0, 1, 0}, c.y}, {{0, -1, 0}, -c.y + 1e-3}};  // y >= c.y and y <= c.y - 1e-3
  const renderer::Image none = r_->render(vol_, v);
  for (std::size_t i = 0; i < none.rgba.size(); i += 4) ASSERT_EQ(none.rgba[i], none.rgba[0]);
}

TEST_P(Methods, EmptySpaceSkippingChangesNoPixelAndSkipsTransparentBricks) {
  // A volume of interest: only a ball in the middle holds values; the rest is 0, which
  // every table leaves transparent.
  flow::ByteVolume ball = bundle().lic8;
  const flow::Dims d = ball.dims();
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 0; i < d.x; ++i) {
        const double x = (i - d.x / 2.0) / d.x, y = (j - d.y / 2.0) / d.y, z = (k - d.z / 2.0) / d.z;
        if (x * x + y * y + z * z > 0.09) ball.at(i, j, k) = 0;
      }
  const renderer::GpuVolume gv = r_->upload(ball, bundle().placement);
  renderer::ViewState v = small_view(GetParam());
  v.empty_space_skipping = false;
  const renderer::Image plain = r_->render(gv, v);
  EXPECT_FALSE(r_->last_stats().skipped);
  v.empty_space_skipping = true;
  const renderer::Image skipped = r_->render(gv, v);
  EXPECT_TRUE(r_->last_stats().skipped);
  EXPECT_LT(r_->last_stats().occupied_fraction, 0.6);
  EXPECT_EQ(skipped, plain);
  // A small ball off to a corner: rays run only through its bricks' box (ray casting) or
  // slices fill only that box (slicing); seen from outside, orthographically, and with the
  // eye inside the volume beside the ball, no pixel changes.
  flow::ByteVolume corner = bundle().lic8;
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 0; i < d.x; ++i) {
        const double x = (i + 0.5) / d.x - 0.72, y = (j + 0.5) / d.y - 0.7, z = (k + 0.5) / d.z - 0.3;
        if (x * x + y * y + z * z > 0.15 * 0.15) corner.at(i, j, k) = 0;
      }
  const renderer::GpuVolume gc = r_->upload(corner, bundle().placement);
  const glm::dvec3 lo = bundle().placement.origin, size = glm::dvec3(d.vec()) * bundle().placement.spacing;
  for (int view_case = 0; view_case < 3; ++view_case) {
    SCOPED_TRACE(view_case);
    renderer::ViewState w = small_view(GetParam());
    if (view_case == 1) {
      w.camera.projection = renderer::Projection::kOrthographic;
      w.camera.ortho_height = 1.4 * size.y;
    }
    if (view_case == 2) {
      w.camera.eye = lo + size * glm::dvec3(0.3, 0.45, 0.6);
      w.camera.target = lo + size * glm::dvec3(0.72, 0.7, 0.3);
      w.camera.fov_deg = 70.0;
    }
    w.empty_space_skipping = false;
    const renderer::Image a = r_->render(gc, w);
    w.empty_space_skipping = true;
    const renderer::Image b = r_->render(gc, w);
    EXPECT_TRUE(r_->last_stats().skipped);
    EXPECT_LT(r_->last_stats().occupied_fraction, 0.25);  // 0.15: bricks of 8 voxels around a ball of 1.4%
    EXPECT_EQ(a, b);
    std::uint64_t lit = 0;
    for (std::size_t i = 0; i < a.rgba.size(); i += 4) lit += a.rgba[i] + a.rgba[i + 1] + a.rgba[i + 2] > 30;
    EXPECT_GT(lit, 20u);  // the ball is in the picture
  }
  // The semi-transparent preset leaves more bricks empty (those whose range stays below
  // the peak); the picture still matches the reference.
  v.lut =
      renderer::make_lut(renderer::preset_transfer_function(renderer::TfPreset::kSemiTransparent, bundle().histogram));
  v.slice_spacing_voxels = 0.5f;
  const renderer::ImageError e =
      renderer::compare(r_->render(gv, v), renderer::render_reference(ball, bundle().placement, v, {}, {0.05}));
  EXPECT_GT(e.psnr_db, 36.0);
}

TEST_P(Methods, LutShiftRotatesTheTable) {
  renderer::ViewState v = small_view(GetParam());
  const renderer::Image base = r_->render(vol_, v);
  v.lut_shift = 255;  // a whole turn
  EXPECT_EQ(r_->render(vol_, v), base);
  v.lut_shift = 40;
  const renderer::Image shifted = r_->render(vol_, v);
  EXPECT_NE(shifted, base);
  const renderer::ImageError e = renderer::compare(shifted, reference(v));
  EXPECT_GT(e.psnr_db, 28.0);
  // Same input twice: the same bytes.
  EXPECT_EQ(r_->render(vol_, v), shifted);
}

TEST_P(Methods, ExtremeViewsRenderSensibly) {
  renderer::ViewState v = small_view(GetParam());
  const glm::dvec3 lo = bundle().placement.origin;
  const glm::dvec3 hi = lo + glm::dvec3(bundle().lic8.dims().vec()) * bundle().placement.spacing;
  const glm::dvec3 c = 0.5 * (lo + hi);
  auto check = [&](const renderer::ViewState& view, double min_psnr, const char* what) {
    const renderer::Image img = r_->render(*&vol_, view);
    ASSERT_EQ(img.rgba.size(), std::size_t(view.width) * view.height * 4) << what;
    const renderer::ImageError e = renderer::compare(img, reference(view, 0.1));
    std::printf("%s %s: PSNR %.2f max %.4f\n", renderer::to_string(GetParam()), what, e.psnr_db, e.max_abs);
    EXPECT_GT(e.psnr_db, min_psnr) << what;
  };
  // Camera inside the volume: the near plane cuts it.
  v.camera.eye = c;
  v.camera.target = c + glm::dvec3(0.1, 0.05, -1.0);
  check(v, 26.0, "eye inside");
  // Looking exactly along an axis, up along another: slice planes and faces coincide.
  v = small_view(GetParam());
  v.camera.eye = {c.x, c.y, hi.z + 2.0};
  v.camera.target = c;
  check(v, 26.0, "along z");
  // Eye exactly on the plane of a face.
  v.camera.eye = {lo.x, c.y, hi.z + 2.0};
  check(v, 26.0, "eye on face plane");
  // Extreme aspect ratios.
  v = small_view(GetParam());
  v.width = 1;
  v.height = 4096;
  check(v, 24.0, "1x4096");
  v.width = 4096;
  v.height = 1;
  check(v, 24.0, "4096x1");
  // Table all zero: background only, to the 8-bit rounding of the clear colour.
  v = small_view(GetParam());
  for (auto& e : v.lut) e = {0, 0, 0, 0};
  check(v, 50.0, "table zero");
  EXPECT_LT(renderer::compare(r_->render(vol_, v), reference(v, 0.1)).max_abs, 1.0 / 255);
  // Table all one: an opaque white box; only its silhouette may alias.
  for (auto& e : v.lut) e = {255, 255, 255, 255};
  check(v, 20.0, "table one");
  const renderer::Image white = r_->render(vol_, v);
  const std::size_t mid = (std::size_t(v.height / 2) * v.width + v.width / 2) * 4;
  EXPECT_EQ(white.rgba[mid], 255);
  EXPECT_LT(renderer::compare(white, reference(v, 0.1)).frac_over, 0.06);
  // A far camera with a narrow field of view, and a very wide one.
  v = small_view(GetParam());
  v.camera.eye = c + glm::dvec3(0, 0, 1e4);
  v.camera.target = c;
  v.camera.fov_deg = 0.01;
  check(v, 26.0, "far narrow");
  v = small_view(GetParam());
  v.camera.fov_deg = 170.0;
  check(v, 26.0, "wide");
  // Orthographic, oblique and along an axis; and with the eye plane cutting the volume.
  v = small_view(GetParam());
  v.camera.projection = renderer::Projection::kOrthographic;
  v.camera.ortho_height = 1.6;
  check(v, 30.0, "orthographic");
  v.camera.eye = {c.x, c.y, hi.z + 2.0};
  v.camera.target = c;
  check(v, 30.0, "orthographic along z");
  v.camera.eye = {c.x, c.y, c.z + 0.1};
  check(v, 28.0, "orthographic eye plane inside");
}

TEST_P(Methods, OneVoxelThickVolume) {
  flow::ByteVolume thin(flow::Dims{1, 24, 24});
  for (int k = 0; k < 24; ++k)
    for (int j = 0; j < 24; ++j) thin.at(0, j, k) = static_cast<std::uint8_t>(1 + (j * 7 + k * 13) % 255);
  flow::Placement pl;
  pl.spacing = glm::dvec3(1.0 / 24);
  const renderer::GpuVolume gv = r_->upload(thin, pl);
  renderer::ViewState v = small_view(GetParam());
  v.camera.eye = {2.0, 0.5, 0.6};
  v.camera.target = {0.02, 0.5, 0.5};
  const renderer::Image img = r_->render(gv, v);
  const renderer::ImageError e = renderer::compare(img, renderer::render_reference(thin, pl, v, {}, {0.05}));
  EXPECT_GT(e.psnr_db, 26.0);
  long drawn = 0;
  for (std::size_t i = 0; i < img.rgba.size(); i += 4) drawn += img.rgba[i] != img.rgba[0];
  EXPECT_GT(drawn, 100);
}

TEST_P(Methods, OpaqueMeshHidesTheVolumeBehindIt) {
  // A flat green quad through the middle of the volume, larger than the view: in front of
  // it the volume is composited over green; behind it nothing shows. The reference is the
  // volume clipped to the front half over a green background.
  const AboveView above = view_from_above(GetParam());
  const renderer::ViewState& v = above.v;
  const glm::dvec3 c = above.c;
  const glm::vec3 green(0.1f, 0.8f, 0.2f);
  const std::vector<renderer::MeshVertex> quad = z_quad(static_cast<float>(c.z), green);
  const std::vector<std::uint32_t>& idx = kQuadIndices;
  const renderer::GpuMesh mesh = r_->upload_mesh(quad, idx, /*lit=*/false);
  const renderer::GpuMesh* meshes[] = {&mesh};
  const renderer::Image img = r_->render(vol_, v, meshes);
  renderer::ViewState ref_view = v;
  ref_view.background = green;
  ref_view.clip_planes = {{{0, 0, 1}, c.z}};
  const renderer::ImageError e = renderer::compare(img, reference(ref_view));
  std::printf("%s mesh: PSNR %.2f max %.4f over-8 %.4f\n", renderer::to_string(GetParam()), e.psnr_db, e.max_abs,
              e.frac_over);
  EXPECT_GT(e.psnr_db, 36.0);
  EXPECT_LT(e.frac_over, 0.02);
  // Without the mesh the picture differs (the back half shows).
  EXPECT_NE(r_->render(vol_, v), img);
  // A clipped mesh is cut by the clip planes like the volume; an unclipped one is not. A
  // plane keeping z > c + 0.01 removes the quad entirely when the quad is clipped.
  const renderer::GpuMesh cut = r_->upload_mesh(quad, idx, /*lit=*/false, /*clipped=*/true);
  const renderer::GpuMesh* cut_meshes[] = {&cut};
  renderer::ViewState front = v;
  front.clip_planes = {{{0, 0, 1}, c.z + 0.01}};
  EXPECT_EQ(r_->render(vol_, front, cut_meshes), r_->render(vol_, front));
  {
    const renderer::Image a = r_->render(vol_, front, meshes), b = r_->render(vol_, front);
    long differ = 0;
    for (std::size_t i = 0; i < a.rgba.size(); i += 4) differ += a.rgba[i + 1] != b.rgba[i + 1];
    std::printf("unclipped quad behind a clip plane: %ld pixels differ; corner %d,%d,%d\n", differ, a.rgba[0],
                a.rgba[1], a.rgba[2]);
    EXPECT_GT(differ, 100);
  }
  // Bad meshes are refused before upload.
  const std::vector<std::uint32_t> bad = {0, 1, 9};
  EXPECT_THROW((void)r_->upload_mesh(quad, bad), renderer::RendererError);
}

TEST_P(Methods, TranslucentMeshesCompositeAtTheirDepthInTheVolume) {
  // Two translucent quads: one through the middle of the volume (green, opacity a), one in
  // front of the box (red, opacity b). Each pixel must be red over the volume's front half
  // over green over its back half over the background. From the CPU reference: F (the
  // front half over black), its transmittance T (over white minus over black), and the
  // back half over the background; expected = b red + (1 - b) (F + T (a green + (1 - a) B)).
  // Compositing a quad at the wrong depth (over or under all of the volume) misses by far.
  AboveView above = view_from_above(GetParam());
  renderer::ViewState& v = above.v;
  const glm::dvec3 c = above.c, hi = above.hi;
  v.background = {0.2f, 0.3f, 0.9f};
  // An eighth of the default table's opacity, so that both halves of the volume show
  // through (the default leaves the front half nearly opaque).
  for (auto& entry : v.lut) entry.a = static_cast<std::uint8_t>(entry.a / 8);
  const glm::vec3 green(0.1f, 0.8f, 0.2f), red(0.9f, 0.1f, 0.1f);
  const float a = 0.6f, b = 0.3f;
  const auto& quad = z_quad;
  const std::vector<std::uint32_t>& idx = kQuadIndices;
  const renderer::GpuMesh mid = r_->upload_mesh(quad(static_cast<float>(c.z), green), idx, false, false, a);
  const renderer::GpuMesh front = r_->upload_mesh(quad(static_cast<float>(hi.z + 0.5), red), idx, false, false, b);
  EXPECT_EQ(mid.cpu_indices.size(), idx.size());  // kept for slicing's slabs
  const renderer::GpuMesh* meshes[] = {&front, &mid};
  const renderer::Image img = r_->render(vol_, v, meshes);
  const renderer::FrameStats st = r_->last_stats();

  renderer::ViewState fv = v;
  fv.clip_planes = {{{0, 0, 1}, c.z}};
  fv.background = {0, 0, 0};
  const renderer::ImageF f_black = reference(fv);
  fv.background = {1, 1, 1};
  const renderer::ImageF f_white = reference(fv);
  renderer::ViewState bv = v;
  bv.clip_planes = {{{0, 0, -1}, -c.z}};
  const renderer::ImageF back = reference(bv);
  renderer::ImageF want = f_black;
  for (std::size_t i = 0; i < want.rgb.size(); ++i) {
    const glm::dvec3 t = f_white.rgb[i] - f_black.rgb[i];
    const glm::dvec3 mid_over = double(a) * glm::dvec3(green) + (1.0 - a) * back.rgb[i];
    want.rgb[i] = double(b) * glm::dvec3(red) + (1.0 - b) * (f_black.rgb[i] + t * mid_over);
  }
  const renderer::ImageError e = renderer::compare(img, want);
  // The two wrong orders: the green quad over the whole volume, or under all of it.
  renderer::ViewState whole = v;
  whole.background = {0, 0, 0};
  const renderer::ImageF v_black = reference(whole);
  whole.background = {1, 1, 1};
  const renderer::ImageF v_white = reference(whole);
  renderer::ImageF over = want, under = want;
  for (std::size_t i = 0; i < want.rgb.size(); ++i) {
    const glm::dvec3 t = v_white.rgb[i] - v_black.rgb[i];
    const glm::dvec3 bg(v.background);
    over.rgb[i] = double(b) * glm::dvec3(red) +
                  (1.0 - b) * (double(a) * glm::dvec3(green) + (1.0 - a) * (v_black.rgb[i] + t * bg));
    under.rgb[i] = double(b) * glm::dvec3(red) +
                   (1.0 - b) * (v_black.rgb[i] + t * (double(a) * glm::dvec3(green) + (1.0 - a) * bg));
  }
  const double psnr_over = renderer::compare(img, over).psnr_db, psnr_under = renderer::compare(img, under).psnr_db;
  std::printf("%s translucent: PSNR %.2f max %.4f over-8 %.4f (wrong orders: %.2f, %.2f); fragments %ld slabs %d\n",
              renderer::to_string(GetParam()), e.psnr_db, e.max_abs, e.frac_over, psnr_over, psnr_under,
              st.translucent_fragments, st.translucent_slabs);
  EXPECT_GT(e.psnr_db, 40.0);
  EXPECT_LT(e.frac_over, 0.01);
  EXPECT_LT(psnr_over, e.psnr_db - 10.0);
  EXPECT_LT(psnr_under, e.psnr_db - 10.0);
  if (GetParam() == RenderMethod::kRayCasting) {
    EXPECT_EQ(st.translucent_fragments, 2L * v.width * v.height);  // both quads cover every pixel
  } else {
    EXPECT_GE(st.translucent_slabs, 2);  // the front slab and the one at the middle quad
  }

  // With nothing of the volume visible (every entry transparent, so skipping draws no
  // volume) the quads still show: red over green over the background.
  renderer::ViewState empty = v;
  for (auto& entry : empty.lut) entry.a = 0;
  const renderer::Image alone = r_->render(vol_, empty, meshes);
  const glm::dvec3 bg(v.background);
  const glm::dvec3 expect = double(b) * glm::dvec3(red) + (1.0 - b) * (double(a) * glm::dvec3(green) + (1.0 - a) * bg);
  const std::size_t centre = 4 * (static_cast<std::size_t>(v.height / 2) * v.width + v.width / 2);
  for (int ch = 0; ch < 3; ++ch) EXPECT_NEAR(alone.rgba[centre + ch] / 255.0, expect[ch], 2.5 / 255.0) << ch;

  // Refused: opacity outside (0, 1]; translucent meshes with stencil clipping.
  EXPECT_THROW((void)r_->upload_mesh(quad(0.0f, red), idx, false, false, 0.0f), renderer::RendererError);
  EXPECT_THROW((void)r_->upload_mesh(quad(0.0f, red), idx, false, false, 1.5f), renderer::RendererError);
  if (GetParam() == RenderMethod::kSlicing) {
    renderer::ViewState st_view = v;
    st_view.geometry_clip = renderer::ViewState::GeometryClip{};
    st_view.geometry_clip->method = renderer::ViewState::GeometryClipMethod::kStencil;
    const renderer::GpuMesh* one[] = {&mid};
    try {
      (void)r_->render(vol_, st_view, one, &mid);
      ADD_FAILURE() << "translucent meshes with stencil clipping were drawn";
    } catch (const renderer::RendererError& refused) {
      EXPECT_NE(std::string(refused.what()).find("translucent meshes and stencil clipping"), std::string::npos)
          << refused.what();
    }
  }
}

TEST_P(Methods, RangeAndFusionReadTheirOwnAuxVolumes) {
  // Paper §8, Fig. 15: fusion shows one scalar while the volume of interest cuts by
  // another. Slot 0: height along y; slot 1: a ramp along x, in both forms (plain: the ray
  // caster reads its z-pairs; with byte 0 undefined on the slab i < x / 4: RG8).
  const flow::Dims d = bundle().lic8.dims();
  flow::ByteVolume height(d), ramp(d), holes(d);
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 0; i < d.x; ++i) {
        height.at(i, j, k) = static_cast<std::uint8_t>(std::lround(255.0 * j / (d.y - 1)));
        ramp.at(i, j, k) = static_cast<std::uint8_t>(std::lround(255.0 * i / (d.x - 1)));
        holes.at(i, j, k) = i < d.x / 4 ? 0 : static_cast<std::uint8_t>(1 + std::lround(254.0 * i / (d.x - 1)));
      }
  renderer::ViewState v = small_view(GetParam());
  v.slice_spacing_voxels = 0.5f;
  v.aux_range = renderer::ViewState::AuxRange{0.3f, 0.7f, 0};
  // The LIC's table faint, fusion's red (low x) to blue (high x) and strong.
  for (auto& e : v.lut) e[3] = static_cast<std::uint8_t>(e[3] / 4);
  renderer::Lut rb{};
  for (int i = 0; i < 256; ++i) {
    rb[i] = {static_cast<std::uint8_t>(255 - i), 30, static_cast<std::uint8_t>(i),
             static_cast<std::uint8_t>(i ? 40 : 0)};
  }
  v.fusion_lut = rb;
  v.fusion_aux = 1;
  for (const bool undefined : {false, true}) {
    const flow::ByteVolume& second = undefined ? holes : ramp;
    renderer::GpuVolume gv = r_->upload(bundle().lic8, bundle().placement);
    r_->upload_aux(gv, height);
    EXPECT_THROW((void)r_->render(gv, v), renderer::RendererError) << "slot 1 is empty";
    r_->upload_aux(gv, second, undefined, 1);
    ASSERT_EQ(gv.aux.size(), 2u);
    EXPECT_EQ(static_cast<bool>(gv.aux[1].pairs), !undefined);
    const renderer::Image img = r_->render(gv, v);
    const std::array aux{renderer::ReferenceAux{&height, false}, renderer::ReferenceAux{&second, undefined}};
    const renderer::ImageError e =
        renderer::compare(img, renderer::render_reference(bundle().lic8, bundle().placement, v, {}, {0.05}, aux));
    // The slots swapped, and both reading one slot: what a renderer that ignored the
    // slots would draw.
    renderer::ViewState swapped = v;
    swapped.aux_range->aux = 1;
    swapped.fusion_aux = 0;
    renderer::ViewState one = v;
    one.fusion_aux = 0;
    const renderer::ImageError es =
        renderer::compare(img, renderer::render_reference(bundle().lic8, bundle().placement, swapped, {}, {0.05}, aux));
    const renderer::ImageError eo =
        renderer::compare(img, renderer::render_reference(bundle().lic8, bundle().placement, one, {}, {0.05}, aux));
    std::printf("%s two aux volumes%s: PSNR %.2f (slots swapped %.2f, one slot %.2f) over-8 %.4f\n",
                renderer::to_string(GetParam()), undefined ? " (second with undefined voxels)" : "", e.psnr_db,
                es.psnr_db, eo.psnr_db, e.frac_over);
    EXPECT_GT(e.psnr_db, 36.0);
    EXPECT_LT(e.frac_over, 0.03);
    EXPECT_LT(es.psnr_db, e.psnr_db - 10.0);
    EXPECT_LT(eo.psnr_db, e.psnr_db - 10.0);
    renderer::ViewState off = v;
    off.empty_space_skipping = false;
    {
      // Rays run through the occupied bricks' box exactly; slices are cut to it, and
      // where the box's faces cross the strong fusion colour a few pixels of the slice
      // polygons' edges round differently (7 and 3 pixels of 6400, by 3 levels, measured).
      const renderer::Image o = r_->render(gv, off);
      long differ = 0;
      int most = 0;
      for (std::size_t i = 0; i < o.rgba.size(); ++i) {
        differ += o.rgba[i] != img.rgba[i];
        most = std::max(most, std::abs(int(o.rgba[i]) - int(img.rgba[i])));
      }
      if (GetParam() == renderer::RenderMethod::kRayCasting) {
        EXPECT_EQ(differ, 0) << "skipping by both aux volumes changes no pixel";
      } else {
        EXPECT_LE(differ, 20) << "skipping by both aux volumes changes a few edge pixels at most";
        EXPECT_LE(most, 4);
      }
      (void)r_->render(gv, v);
      EXPECT_TRUE(r_->last_stats().skipped);
      EXPECT_LT(r_->last_stats().occupied_fraction, 0.6) << "the range's aux volume cuts the bricks";
    }
    // Fusion alone reads its slot through the first sampler.
    renderer::ViewState fusion_only = v;
    fusion_only.aux_range.reset();
    const renderer::ImageError ef =
        renderer::compare(r_->render(gv, fusion_only),
                          renderer::render_reference(bundle().lic8, bundle().placement, fusion_only, {}, {0.05}, aux));
    EXPECT_GT(ef.psnr_db, 36.0);
  }
  v.fusion_aux = renderer::kMaxAuxVolumes;
  renderer::GpuVolume gv = r_->upload(bundle().lic8, bundle().placement);
  r_->upload_aux(gv, height);
  EXPECT_THROW((void)r_->render(gv, v), renderer::RendererError);
  EXPECT_THROW(r_->upload_aux(gv, height, false, renderer::kMaxAuxVolumes), renderer::RendererError);
  EXPECT_THROW(r_->upload_aux(gv, height, false, -1), renderer::RendererError);
}

TEST_P(Methods, AuxRangeAndFusionMatchTheReference) {
  // The aux volume: height along y, 0 at the bottom to 255 at the top.
  const flow::Dims d = bundle().lic8.dims();
  flow::ByteVolume aux(d);
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 0; i < d.x; ++i) aux.at(i, j, k) = static_cast<std::uint8_t>(std::lround(255.0 * j / (d.y - 1)));
  // The LIC inside a ball only (0 outside), so that fusion shows where the LIC does not.
  flow::ByteVolume ball = bundle().lic8;
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 0; i < d.x; ++i) {
        const double x = (i - d.x / 2.0) / d.x, y = (j - d.y / 2.0) / d.y, z = (k - d.z / 2.0) / d.z;
        if (x * x + y * y + z * z > 0.1) ball.at(i, j, k) = 0;
      }
  renderer::GpuVolume gv = r_->upload(ball, bundle().placement);
  renderer::ViewState v = small_view(GetParam());
  v.slice_spacing_voxels = 0.5f;
  v.aux_range = renderer::ViewState::AuxRange{0.3f, 0.7f};
  EXPECT_THROW((void)r_->render(gv, v), renderer::RendererError);  // no aux volume yet
  r_->upload_aux(gv, aux);
  auto check = [&](const char* what, double min_psnr) {
    const renderer::Image img = r_->render(gv, v);
    const renderer::ImageError e =
        renderer::compare(img, renderer::render_reference(ball, bundle().placement, v, {}, {0.05},
                                                          std::array{renderer::ReferenceAux{&aux, false}}));
    std::printf("%s %s: PSNR %.2f max %.4f over-8 %.4f\n", renderer::to_string(GetParam()), what, e.psnr_db, e.max_abs,
                e.frac_over);
    EXPECT_GT(e.psnr_db, min_psnr) << what;
    EXPECT_LT(e.frac_over, 0.03) << what;
    // Skipping (now also by the aux range and the fusion table) changes no pixel.
    renderer::ViewState off = v;
    off.empty_space_skipping = false;
    EXPECT_EQ(r_->render(gv, off), img) << what;
    return img;
  };
  const renderer::Image ranged = check("aux range", 36.0);
  (void)r_->render(gv, v);
  EXPECT_TRUE(r_->last_stats().skipped);
  EXPECT_LT(r_->last_stats().occupied_fraction, 0.5);
  renderer::ViewState all = v;
  all.aux_range.reset();
  EXPECT_NE(r_->render(gv, all), ranged);
  // Fusion: a faint red table on the aux volume; it shows outside the LIC's ball too.
  renderer::Lut red{};
  for (int i = 0; i < 256; ++i) red[i] = {255, 40, 40, static_cast<std::uint8_t>(i > 128 ? 30 : 0)};
  v.fusion_lut = red;
  v.aux_range.reset();
  const renderer::Image fused = check("fusion", 36.0);
  v.aux_range = renderer::ViewState::AuxRange{0.0f, 0.6f};
  (void)check("fusion with aux range", 36.0);
  EXPECT_NE(fused, r_->render(gv, all));
  // lo > hi keeps nothing: only the background is left.
  v.aux_range = renderer::ViewState::AuxRange{0.8f, 0.2f};
  v.fusion_lut.reset();
  renderer::ViewState none = v;
  none.aux_range.reset();
  const renderer::Image empty = r_->render(gv, v);
  for (std::size_t i = 0; i + 3 < empty.rgba.size(); i += 4) {
    ASSERT_EQ(empty.rgba[i], empty.rgba[0]);  // one colour, the background's
  }
  EXPECT_NE(empty, r_->render(gv, none));
  v.aux_range = renderer::ViewState::AuxRange{1.5f, 0.2f};
  EXPECT_THROW((void)r_->render(gv, v), renderer::RendererError);

  // An aux volume whose byte 0 means undefined (a scalar grid's NaN voxels): undefined on
  // the slab i < x / 3, so a range starting at the lowest byte and fusion's entry 0 show
  // nothing there, and the border interpolates over defined voxels only; as the reference.
  flow::ByteVolume holes = aux;
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 0; i < d.x; ++i) holes.at(i, j, k) = i < d.x / 3 ? 0 : std::max<std::uint8_t>(1, aux.at(i, j, k));
  renderer::GpuVolume gh = r_->upload(ball, bundle().placement);
  r_->upload_aux(gh, holes, /*zero_undefined=*/true);
  for (int i = 0; i < 256; ++i) red[i] = {255, 40, 40, 60};  // every entry visible, 0 included
  v.fusion_lut = red;
  v.aux_range = renderer::ViewState::AuxRange{0.0f, 1.0f};
  const renderer::Image img = r_->render(gh, v);
  const renderer::ImageError e = renderer::compare(
      img, renderer::render_reference(ball, bundle().placement, v, {}, {0.05},
                                      std::array{renderer::ReferenceAux{&holes, /*zero_undefined=*/true}}));
  std::printf("%s undefined aux: PSNR %.2f max %.4f over-8 %.4f\n", renderer::to_string(GetParam()), e.psnr_db,
              e.max_abs, e.frac_over);
  EXPECT_GT(e.psnr_db, 36.0);
  EXPECT_LT(e.frac_over, 0.03);
  // Read as a plain aux volume instead, the undefined slab would show (byte 0 is in range).
  renderer::GpuVolume gp = r_->upload(ball, bundle().placement);
  r_->upload_aux(gp, holes);
  EXPECT_NE(r_->render(gp, v), img);
}

TEST_P(Methods, TexelFetchedTablesMatchFilteredTables) {
  // TableFetch::kTexel reads entry round(255 v) without the filter: the same colour where
  // the filtered LIC sample is on the 8-bit grid (llvmpipe's 8-bit sampler: slicing), the
  // nearest entry where it is not (its float sampler: the ray caster; GPUs).
  const bool quantised = renderer::filtered_r8_is_quantised();
  if (test::g_context->info().renderer.find("llvmpipe") != std::string::npos) {
    EXPECT_TRUE(quantised);
  }
  EXPECT_EQ(r_->texel_table_fetch(), quantised);  // kAuto follows the probe
  renderer::RendererOptions fo, to;
  fo.table_fetch = renderer::TableFetch::kFiltered;
  to.table_fetch = renderer::TableFetch::kTexel;
  renderer::VolumeRenderer filtered(*test::g_context, fo), texel(*test::g_context, to);
  EXPECT_FALSE(filtered.texel_table_fetch());
  EXPECT_TRUE(texel.texel_table_fetch());

  const flow::ByteVolume& lic = bundle().lic8;
  const flow::Dims d = lic.dims();
  // Subsets: slabs 4 voxels thick along x, none in the first 6 (the base table there);
  // arrival times the same slabs' continuous form, not reached in the last 5 voxels.
  flow::ByteVolume subsets(d);
  flow::ScalarVolume tau(d);
  const double dt = 0.1, tau_max = 1.0;
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 0; i < d.x; ++i) {
        subsets.at(i, j, k) = static_cast<std::uint8_t>(i < 6 ? 0 : (i - 6) / 4 + 1);
        tau.at(i, j, k) = i >= d.x - 5 ? -1.0f : static_cast<float>(i * 0.025 + 0.002 * j);
      }
  renderer::GpuVolume fs = filtered.upload(lic, bundle().placement), ts = texel.upload(lic, bundle().placement);
  filtered.upload_subsets(fs, subsets);
  texel.upload_subsets(ts, subsets);
  const renderer::GpuVolume fp = filtered.upload_packed(lic, bundle().placement, tau, tau_max, dt);
  const renderer::GpuVolume tp = texel.upload_packed(lic, bundle().placement, tau, tau_max, dt);

  renderer::ViewState v = small_view(GetParam());
  const renderer::Lut semi =
      renderer::make_lut(renderer::preset_transfer_function(renderer::TfPreset::kSemiTransparent, bundle().histogram));
  int worst = 0;
  double worst_rms = 0.0;
  auto compare = [&](const renderer::GpuVolume& a, const renderer::GpuVolume& b, const char* what) {
    const renderer::Image ia = filtered.render(a, v), ib = texel.render(b, v);
    ASSERT_EQ(ia.rgba.size(), ib.rgba.size());
    const auto [m, rms] = level_diff(ia, ib);
    std::printf("%s %s: max %d levels, RMS %.5f\n", renderer::to_string(GetParam()), what, m, rms);
    worst = std::max(worst, m);
    worst_rms = std::max(worst_rms, rms);
    EXPECT_NE(ia, renderer::Image{}) << what;
  };
  // Plain volumes (with subsets) and packed ones: two tables, two animation frames.
  const renderer::ViewState v0 = v;
  auto compare_all = [&](const renderer::GpuVolume& fa, const renderer::GpuVolume& ta, const renderer::GpuVolume& fpk,
                         const renderer::GpuVolume& tpk, const std::string& prefix) {
    v = v0;
    compare(fa, ta, (prefix + "default table").c_str());
    v.lut = semi;
    compare(fa, ta, (prefix + "semi-transparent").c_str());
    v.subset_animation = renderer::ViewState::SubsetAnimation{
        renderer::make_animation_table(semi, 3, renderer::AnimationStyle::kColour), 3};
    compare(fa, ta, (prefix + "colour animation, subset texture").c_str());
    compare(fpk, tpk, (prefix + "colour animation, packed").c_str());
    v.subset_animation->table = renderer::animation_table(v.subset_animation->table, 3, 5);
    compare(fpk, tpk, (prefix + "colour animation, packed, frame 5").c_str());
  };
  compare_all(fs, ts, fp, tp, "");
  // Fusion's table is read like the LIC's: an aux ramp along x, red where it is high.
  {
    flow::ByteVolume ramp(d);
    for (int k = 0; k < d.z; ++k)
      for (int j = 0; j < d.y; ++j)
        for (int i = 0; i < d.x; ++i) ramp.at(i, j, k) = static_cast<std::uint8_t>(1 + (i * 7 + j * 3) % 255);
    renderer::GpuVolume fa = filtered.upload(lic, bundle().placement), ta = texel.upload(lic, bundle().placement);
    filtered.upload_aux(fa, ramp);
    texel.upload_aux(ta, ramp);
    v = v0;
    v.lut = semi;
    v.fusion_lut.emplace();
    // A ramp, as the presets are (at a step in the table the nearest entry and the filtered
    // one differ by the step where a sample falls between its two entries).
    for (int i = 0; i < 256; ++i)
      (*v.fusion_lut)[i] = {255, 40, 40, static_cast<std::uint8_t>(std::max(0, i - 100) / 3)};
    compare(fa, ta, "fusion");
    v.aux_range = renderer::ViewState::AuxRange{0.2f, 0.8f};
    compare(fa, ta, "fusion, aux range");
  }
  if (quantised && GetParam() == RenderMethod::kSlicing) {
    EXPECT_LE(worst, 2);  // measured 1 on llvmpipe: float rounding of the filter's weights
  } else {
    EXPECT_LT(worst_rms, 0.01);
    if (quantised) {
      EXPECT_LE(worst, 4);  // llvmpipe's float sampler (ray casting): measured 2, RMS 0.001
    }
  }

  // A masked volume (byte 0 outside; a slab and a ball cut out): its sample is the ratio
  // R / G, on no grid, so the texel path reads the nearest entry with either sampler.
  flow::ByteVolume holes = lic;
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 0; i < d.x; ++i) {
        const double x = i - 0.6 * d.x, y = j - 0.5 * d.y, z = k - 0.5 * d.z;
        if (i < d.x / 5 || x * x + y * y + z * z < 0.04 * d.x * d.x) holes.at(i, j, k) = 0;
      }
  renderer::GpuVolume fm = filtered.upload(holes, bundle().placement), tm = texel.upload(holes, bundle().placement);
  ASSERT_TRUE(fm.masked);
  filtered.upload_subsets(fm, subsets);
  texel.upload_subsets(tm, subsets);
  const renderer::GpuVolume fpm = filtered.upload_packed(holes, bundle().placement, tau, tau_max, dt);
  const renderer::GpuVolume tpm = texel.upload_packed(holes, bundle().placement, tau, tau_max, dt);
  worst = 0;
  worst_rms = 0.0;
  compare_all(fm, tm, fpm, tpm, "masked, ");
  EXPECT_LT(worst_rms, 0.01);
  if (quantised) {
    EXPECT_LE(worst, 4);
    EXPECT_LT(worst_rms, 0.003);
  }
}

TEST(GlRayVolumeWrap, MirrorClampSamplesTheTexelsOfClampToEdge) {
  // The ray caster's sampler wraps by mirror-clamp-to-edge (llvmpipe then filters in float)
  // or clamp-to-edge (its 8-bit sampler): for coordinates in [0, 1] the same texels, so the
  // same image up to the 8-bit sampler's rounding, also at the faces where the rays enter.
  // Tables filtered in both, so that only the volume's sampler differs.
  renderer::RendererOptions mo, co;
  mo.table_fetch = co.table_fetch = renderer::TableFetch::kFiltered;
  co.ray_volume_wrap = renderer::VolumeWrap::kClampToEdge;
  renderer::VolumeRenderer mirror(*test::g_context, mo), clamp(*test::g_context, co);
  const flow::ByteVolume& lic = bundle().lic8;
  const renderer::GpuVolume mv = mirror.upload(lic, bundle().placement), cv = clamp.upload(lic, bundle().placement);
  renderer::ViewState v = small_view(RenderMethod::kRayCasting);
  v.lut =
      renderer::make_lut(renderer::preset_transfer_function(renderer::TfPreset::kSemiTransparent, bundle().histogram));
  for (const bool ortho : {false, true}) {
    SCOPED_TRACE(ortho ? "orthographic" : "perspective");
    v.camera.projection = ortho ? renderer::Projection::kOrthographic : renderer::Projection::kPerspective;
    v.camera.ortho_height = 1.6;
    const renderer::Image a = mirror.render(mv, v), b = clamp.render(cv, v);
    ASSERT_EQ(a.rgba.size(), b.rgba.size());
    const auto [m, rms] = level_diff(a, b);
    std::printf("mirror-clamp against clamp-to-edge (%s): max %d levels, RMS %.5f\n", ortho ? "ortho" : "persp", m,
                rms);
    EXPECT_LE(m, 4);
    EXPECT_LT(rms, 0.003);
    if (renderer::filtered_r8_is_quantised()) {
      // llvmpipe: the two samplers round differently, so the bytes differ somewhere; equal
      // bytes would mean the ray pass never bound its sampler.
      EXPECT_GT(m, 0);
    }
    std::uint64_t lit = 0;
    for (std::size_t i = 0; i < a.rgba.size(); i += 4) lit += a.rgba[i] + a.rgba[i + 1] + a.rgba[i + 2] > 30;
    EXPECT_GT(lit, a.rgba.size() / 4 / 10);  // the volume fills a good part of the frame
  }
}

TEST(GlRayVolumeLayout, ZPairsSampleAsThe3DTexture) {
  // The ray caster reads plain volumes as z-pairs (a 2D array, one bilinear fetch and a
  // mix in z) instead of the 3D texture: the same trilinear sample, so the same image up
  // to the filter's rounding. Volumes: the LIC; white noise (every voxel independent, so
  // that a layer read one off in z or a pair in the wrong order shows); one and two voxels
  // deep. A masked volume keeps the 3D texture.
  renderer::RendererOptions po, to;
  to.ray_volume_layout = renderer::RayVolumeLayout::k3D;
  renderer::VolumeRenderer pr(*test::g_context, po), tr(*test::g_context, to);
  flow::ByteVolume noise(flow::Dims{17, 13, 11});
  std::uint32_t h = 12345u;
  for (std::uint8_t& b : noise.values()) {
    h = h * 1664525u + 1013904223u;
    b = static_cast<std::uint8_t>(1 + (h >> 24) % 255);
  }
  flow::ByteVolume holes = noise;
  holes.at(3, 4, 5) = 0;
  const flow::Placement unit{{0.0, 0.0, 0.0}, glm::dvec3(1.0 / 17)};
  EXPECT_FALSE(pr.upload(holes, unit).ray_pairs);
  flow::ByteVolume one(flow::Dims{9, 8, 1}), two(flow::Dims{9, 8, 2});
  for (std::size_t i = 0; i < one.values().size(); ++i) one.values()[i] = noise.values()[i];
  for (std::size_t i = 0; i < two.values().size(); ++i) two.values()[i] = noise.values()[i];
  struct Case {
    const char* what;
    const flow::ByteVolume* vol;
    flow::Placement pl;
  };
  const Case cases[] = {{"LIC", &bundle().lic8, bundle().placement},
                        {"noise", &noise, unit},
                        {"one voxel deep", &one, unit},
                        {"two voxels deep", &two, unit}};
  const renderer::Lut semi =
      renderer::make_lut(renderer::preset_transfer_function(renderer::TfPreset::kSemiTransparent, bundle().histogram));
  for (const Case& c : cases) {
    const renderer::GpuVolume pv = pr.upload(*c.vol, c.pl), tv = tr.upload(*c.vol, c.pl);
    EXPECT_TRUE(pv.ray_pairs) << c.what;
    EXPECT_FALSE(tv.ray_pairs) << c.what;
    const glm::dvec3 size = glm::dvec3(c.vol->dims().vec()) * c.pl.spacing, mid = c.pl.origin + 0.5 * size;
    renderer::ViewState v = small_view(RenderMethod::kRayCasting);
    v.lut = semi;
    v.camera.target = mid;
    // Oblique; straight down z both ways (rays along the pairs); from inside; orthographic.
    const glm::dvec3 eyes[] = {mid + glm::dvec3(1.3, 0.8, 1.1) * glm::length(size),
                               mid + glm::dvec3(0.0, 0.0, 2.0) * glm::length(size),
                               mid - glm::dvec3(0.0, 0.0, 2.0) * glm::length(size), mid + 0.1 * size};
    int view_index = 0;
    for (const glm::dvec3& eye : eyes) {
      for (const bool ortho : {false, true}) {
        SCOPED_TRACE(std::string(c.what) + ", view " + std::to_string(view_index) + (ortho ? " ortho" : ""));
        v.camera.eye = eye;
        v.camera.up =
            std::abs(eye.z - mid.z) > 0.9 * glm::length(eye - mid) ? glm::dvec3(0, 1, 0) : glm::dvec3(0, 0, 1);
        if (eye == mid + 0.1 * size)
          v.camera.target = mid + size;  // from inside, looking out
        else
          v.camera.target = mid;
        v.camera.projection = ortho ? renderer::Projection::kOrthographic : renderer::Projection::kPerspective;
        v.camera.ortho_height = 1.2 * glm::length(size);
        const renderer::Image a = pr.render(pv, v), b = tr.render(tv, v);
        ASSERT_EQ(a.rgba.size(), b.rgba.size());
        const auto [m, rms] = level_diff(a, b);
        // llvmpipe filters both in float, in the same order: measured 0. A GPU filters z
        // with its fixed-point weights in the 3D texture and in float in the mix.
        EXPECT_LE(m, renderer::filtered_r8_is_quantised() ? 1 : 3);
        EXPECT_LT(rms, 0.002);
        std::uint64_t lit = 0;
        for (std::size_t i = 0; i < a.rgba.size(); i += 4) lit += a.rgba[i] + a.rgba[i + 1] + a.rgba[i + 2] > 30;
        EXPECT_GT(lit, 50u);  // something drawn to compare
      }
      ++view_index;
    }
  }
}

TEST(GlRayVolumeLayout, AuxZPairsSampleAsThe3DTexture) {
  // The aux volume of the volume of interest and of fusion is read as z-pairs too: white
  // noise (a layer read one off in z shows) against the 3D texture, through an aux range
  // and a fusion table, from an oblique view and straight down z both ways. A masked aux
  // volume (byte 0 undefined) keeps the 3D texture.
  renderer::RendererOptions po, to;
  to.ray_volume_layout = renderer::RayVolumeLayout::k3D;
  renderer::VolumeRenderer pr(*test::g_context, po), tr(*test::g_context, to);
  const flow::ByteVolume& lic = bundle().lic8;
  flow::ByteVolume noise(lic.dims());
  std::uint32_t h = 777u;
  for (std::uint8_t& b : noise.values()) {
    h = h * 1664525u + 1013904223u;
    b = static_cast<std::uint8_t>(1 + (h >> 24) % 255);
  }
  // The LIC plain (read as z-pairs as well) and masked (a VOI of its own: a 3D RG8 texture
  // beside the aux volume's pairs).
  flow::ByteVolume holes = lic;
  for (int k = 0; k < lic.dims().z; ++k)
    for (int j = 0; j < lic.dims().y / 4; ++j)
      for (int i = 0; i < lic.dims().x; ++i) holes.at(i, j, k) = 0;
  renderer::GpuVolume pv = pr.upload(lic, bundle().placement), tv = tr.upload(lic, bundle().placement);
  renderer::GpuVolume pm = pr.upload(holes, bundle().placement), tm = tr.upload(holes, bundle().placement);
  for (renderer::GpuVolume* g : {&pv, &pm}) pr.upload_aux(*g, noise);
  for (renderer::GpuVolume* g : {&tv, &tm}) tr.upload_aux(*g, noise);
  EXPECT_TRUE(pv.aux.at(0).pairs);
  EXPECT_TRUE(pm.aux.at(0).pairs);
  EXPECT_TRUE(pm.masked);
  EXPECT_FALSE(tv.aux.at(0).pairs);
  // A masked aux volume keeps its 3D texture, beside the LIC's pairs.
  renderer::GpuVolume masked = pr.upload(lic, bundle().placement), masked3 = tr.upload(lic, bundle().placement);
  pr.upload_aux(masked, noise, /*zero_undefined=*/true);
  tr.upload_aux(masked3, noise, /*zero_undefined=*/true);
  EXPECT_FALSE(masked.aux.at(0).pairs);
  renderer::Lut red{};
  for (int i = 0; i < 256; ++i) red[i] = {255, 40, 40, static_cast<std::uint8_t>(i > 128 ? 60 : 0)};
  const glm::dvec3 size = glm::dvec3(lic.dims().vec()) * bundle().placement.spacing;
  const glm::dvec3 mid = bundle().placement.origin + 0.5 * size;
  renderer::ViewState v = small_view(RenderMethod::kRayCasting);
  v.camera.target = mid;
  const glm::dvec3 eyes[] = {mid + glm::dvec3(1.3, 0.8, 1.1) * glm::length(size),
                             mid + glm::dvec3(0.0, 0.0, 2.0) * glm::length(size),
                             mid - glm::dvec3(0.0, 0.0, 2.0) * glm::length(size)};
  for (int mode = 0; mode < 3; ++mode) {
    v.aux_range.reset();
    v.fusion_lut.reset();
    if (mode != 1) v.aux_range = renderer::ViewState::AuxRange{0.35f, 0.65f};
    if (mode != 0) v.fusion_lut = red;
    for (const glm::dvec3& eye : eyes) {
      SCOPED_TRACE("mode " + std::to_string(mode) + ", eye z " + std::to_string(eye.z));
      v.camera.eye = eye;
      v.camera.up = std::abs(eye.z - mid.z) > 0.9 * glm::length(eye - mid) ? glm::dvec3(0, 1, 0) : glm::dvec3(0, 0, 1);
      for (const bool lic_masked : {false, true}) {
        SCOPED_TRACE(lic_masked ? "masked LIC" : "plain LIC");
        const renderer::Image a = pr.render(lic_masked ? pm : pv, v);
        EXPECT_TRUE(pr.last_stats().read_aux_pairs);
        EXPECT_EQ(pr.last_stats().read_pairs, !lic_masked);
        const renderer::Image b = tr.render(lic_masked ? tm : tv, v);
        EXPECT_FALSE(tr.last_stats().read_aux_pairs);
        const auto [m, rms] = level_diff(a, b);
        EXPECT_LE(m, renderer::filtered_r8_is_quantised() ? 1 : 3);  // llvmpipe: measured 0
        EXPECT_LT(rms, 0.002);
        std::uint64_t lit = 0;
        for (std::size_t i = 0; i < a.rgba.size(); i += 4) lit += a.rgba[i] + a.rgba[i + 1] + a.rgba[i + 2] > 30;
        EXPECT_GT(lit, 200u);  // something drawn to compare
      }
      const renderer::Image a = pr.render(masked, v);
      EXPECT_FALSE(pr.last_stats().read_aux_pairs);
      EXPECT_TRUE(pr.last_stats().read_pairs);
      const auto [m, rms] = level_diff(a, tr.render(masked3, v));
      EXPECT_LE(m, renderer::filtered_r8_is_quantised() ? 1 : 3);
      EXPECT_LT(rms, 0.002);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Gl, Methods, ::testing::Values(RenderMethod::kSlicing, RenderMethod::kRayCasting), name);

TEST(GlViews, InvalidViewsAreRefusedBeforeGlWork) {
  renderer::VolumeRenderer r(*test::g_context);
  const renderer::GpuVolume vol = r.upload(bundle().lic8, bundle().placement);
  // A frame of another size first: a refused view must leave its target as it was (no
  // target of the refused view's size is allocated).
  renderer::ViewState first = small_view(RenderMethod::kRayCasting);
  first.width = 24;
  first.height = 16;
  (void)r.render(vol, first);
  ASSERT_EQ(r.target_size(), glm::ivec2(24, 16));
  auto refused = [&](auto edit, const char* what) {
    renderer::ViewState v = small_view(RenderMethod::kRayCasting);
    edit(v);
    try {
      (void)r.render(vol, v);
      ADD_FAILURE() << what << " was rendered";
    } catch (const renderer::RendererError& e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
    EXPECT_EQ(r.target_size(), glm::ivec2(24, 16)) << what;
  };
  refused([](auto& v) { v.camera.eye.x = NAN; }, "finite");
  refused([](auto& v) { v.camera.up = {0, 0, 0}; }, "up");
  refused([](auto& v) { v.camera.fov_deg = 0; }, "fov_deg");
  refused([](auto& v) { v.width = 0; }, "width");
  refused([](auto& v) { v.height = 4097; }, "height");
  refused([](auto& v) { v.clip_planes.resize(7); }, "at most 6");
  refused([](auto& v) { v.clip_planes = {{{0, 0, 0}, 1}}; }, "clip_planes[0]: normal is zero");
  refused([](auto& v) { v.clip_planes = {{{0, INFINITY, 0}, 1}}; }, "clip_planes[0]");
  refused([](auto& v) { v.clip_planes = {{{1e200, 1e200, 0}, 1}}; }, "clip_planes[0]: normal is too large");
  refused([](auto& v) { v.camera.eye = {1e9, 0, 0}; }, "sample steps from the volume");
  refused([](auto& v) { v.aux_range = renderer::ViewState::AuxRange{0.2f, 0.8f}; }, "aux volume");
}

namespace {

// Mean absolute error over RGB, in 8-bit levels, of the w x h patch at (x0, y0).
double patch_error(const renderer::Image& img, const renderer::ImageF& ref, int x0, int y0, int w, int h) {
  double sum = 0.0;
  for (int y = y0; y < y0 + h; ++y)
    for (int x = x0; x < x0 + w; ++x)
      for (int c = 0; c < 3; ++c) {
        const std::size_t i = static_cast<std::size_t>(y) * img.width + x;
        sum += std::abs(img.rgba[4 * i + c] - 255.0 * ref.rgb[i][c]);
      }
  return sum / (3.0 * w * h);
}

}  // namespace

TEST(GlOffAxis, PerspectiveSlicingCorrectsOpacityForTheLongerPathBetweenSlices) {
  // Semi-transparent material of constant opacity (the value, a gentle ramp along x, only
  // tints it) filling the whole frame of a 90-degree perspective view: the eye is 0.3 in
  // front of a 2 x 1.5 x 2 box. In the corners (3:2 frame) the rays run at up to 61 degrees
  // to the view axis and cross the planar slices up to 2.06 spacings apart; without the
  // correction they come out too transparent (darker here).
  const flow::Dims d{32, 24, 32};
  flow::ByteVolume vol(d);
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 0; i < d.x; ++i) vol.at(i, j, k) = static_cast<std::uint8_t>(80 + 4 * i);
  const flow::Placement pl{{0.0, 0.0, 0.0}, glm::dvec3(1.0 / 16)};
  renderer::VolumeRenderer r(*test::g_context);
  const renderer::GpuVolume gv = r.upload(vol, pl);
  renderer::ViewState v = small_view(RenderMethod::kSlicing);
  v.camera.eye = {1.0, 0.75, 2.3};
  v.camera.target = {1.0, 0.75, 1.0};
  v.camera.fov_deg = 90.0;
  v.slice_spacing_voxels = 0.5f;
  for (int i = 0; i < 256; ++i) {
    const auto l = static_cast<std::uint8_t>(i);
    v.lut[i] = {l, l, 255, 10};  // opacity 10/255 per voxel length
  }
  const int pw = 12, ph = 8;  // corner and centre patches
  auto errors = [&](const renderer::ViewState& view) {
    const renderer::Image img = r.render(gv, view);
    const renderer::ImageF ref = renderer::render_reference(vol, pl, view, {}, {0.05});
    const int w = view.width, h = view.height;
    const double corners =
        0.25 * (patch_error(img, ref, 0, 0, pw, ph) + patch_error(img, ref, w - pw, 0, pw, ph) +
                patch_error(img, ref, 0, h - ph, pw, ph) + patch_error(img, ref, w - pw, h - ph, pw, ph));
    const double centre = patch_error(img, ref, (w - pw) / 2, (h - ph) / 2, pw, ph);
    return std::pair<double, double>(corners, centre);
  };
  auto report = [](const char* what, std::pair<double, double> e) {
    std::printf("off-axis %s: mean error corners %.2f, centre %.2f levels\n", what, e.first, e.second);
  };
  // Measured on llvmpipe (LLVM 15), mean errors in levels, corners / centre: perspective
  // slicing 0.95 / 1.22 with the correction and 25.9 / 1.83 without it; ray casting 0.74 /
  // 0.49; orthographic slicing 1.50 / 1.42. The bound of 5 levels lies between the two
  // with a factor of 5 either way.
  constexpr double kCornerBound = 5.0;
  const auto persp = errors(v);
  report("perspective slicing", persp);
  EXPECT_LT(persp.first, kCornerBound);
  EXPECT_LT(persp.second, 3.0);  // on axis the correction is 1: 1.22 as without it (1.83)
  // The ray caster samples at equal distances along each ray, as the reference does.
  renderer::ViewState rays = v;
  rays.method = RenderMethod::kRayCasting;
  const auto ray = errors(rays);
  report("perspective ray casting", ray);
  EXPECT_LT(ray.first, kCornerBound);
  EXPECT_LT(ray.second, 3.0);
  // Orthographic rays all run along the view axis: no correction, no off-axis error.
  renderer::ViewState ortho = v;
  ortho.camera.projection = renderer::Projection::kOrthographic;
  ortho.camera.ortho_height = 1.2;
  const auto orth = errors(ortho);
  report("orthographic slicing", orth);
  EXPECT_LT(orth.first, kCornerBound);
  EXPECT_LT(orth.second, 3.0);
}
