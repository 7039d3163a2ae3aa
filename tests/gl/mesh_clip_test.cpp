// Clipping by a clip solid (a closed mesh): texture clipping by its solid volume in both
// methods against the CPU reference, and stencil clipping by the mesh itself against it.
#include "vlic/flow/solid.h"
#include "vlic/renderer/cpu_reference.h"
#include "vlic/renderer/renderer.h"
#include "vlic/scene/bundle.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <vector>

namespace vlic::test {
extern renderer::EglContext* g_context;
}

using namespace vlic;
using renderer::RenderMethod;
using renderer::ViewState;

namespace {

const scene::Bundle& bundle() {
  static const scene::Bundle b = scene::bake(
      scene::parse_scene(R"({"name":"m","resolution":[40,32,36],"lic":{"length_voxels":4,"step_voxels":0.5}})"));
  return b;
}

// A ball off the box's centre, crossing none of its faces.
flow::TriMesh ball() {
  flow::SeedShape s;
  s.kind = flow::SeedShape::Kind::kSphere;
  s.centre = {0.46, 0.53, 0.5};
  s.radius = 0.3;
  s.subdivisions = 4;
  return flow::seed_mesh(s);
}

ViewState clipped_view(RenderMethod method, bool keep_inside) {
  ViewState v;
  v.method = method;
  v.width = 96;
  v.height = 80;
  v.slice_spacing_voxels = 0.5f;
  v.geometry_clip = ViewState::GeometryClip{ViewState::GeometryClipMethod::kTexture, keep_inside, 0.0, 0.0, 0};
  // Cut open along z = 0.5, through the ball: with the outside kept, its hollow shows.
  v.clip_planes = {renderer::ClipPlane{{0.0, 0.0, -1.0}, -0.5}};
  return v;
}

class SolidClip : public ::testing::TestWithParam<RenderMethod> {
 protected:
  void SetUp() override {
    ASSERT_NE(test::g_context, nullptr);
    r_ = std::make_unique<renderer::VolumeRenderer>(*test::g_context);
  }
  std::unique_ptr<renderer::VolumeRenderer> r_;
};

std::string name(const ::testing::TestParamInfo<RenderMethod>& p) {
  return p.param == RenderMethod::kSlicing ? "Slicing" : "RayCasting";
}

}  // namespace

TEST_P(SolidClip, TextureClippingBySolidMatchesTheReference) {
  const scene::Bundle& b = bundle();
  const flow::ByteVolume solid = flow::solid_volume(ball(), b.lic8.dims(), b.placement);
  renderer::GpuVolume gv = r_->upload(b.lic8, b.placement);
  ViewState v = clipped_view(GetParam(), true);
  EXPECT_THROW((void)r_->render(gv, v), renderer::RendererError) << "no solid uploaded";
  r_->upload_solid(gv, solid, 0);
  EXPECT_THROW(r_->upload_solid(gv, solid, renderer::kMaxSolids), renderer::RendererError);
  EXPECT_THROW(r_->upload_solid(gv, flow::ByteVolume({4, 4, 4}), 1), renderer::RendererError);
  for (const bool inside : {true, false}) {
    v = clipped_view(GetParam(), inside);
    const renderer::Image img = r_->render(gv, v);
    renderer::ReferenceOptions ro{0.05};
    ro.solid = &solid;
    const renderer::ImageError e = renderer::compare(img, renderer::render_reference(b.lic8, b.placement, v, {}, ro));
    // The other side, and no clipping: what a renderer that ignored the solid or its side
    // would draw.
    ViewState other = v;
    other.geometry_clip->keep_inside = !inside;
    ViewState none = v;
    none.geometry_clip.reset();
    const double other_db =
        renderer::compare(img, renderer::render_reference(b.lic8, b.placement, other, {}, ro)).psnr_db;
    const double none_db =
        renderer::compare(img, renderer::render_reference(b.lic8, b.placement, none, {}, ro)).psnr_db;
    std::printf("%s solid clip (keep %s): PSNR %.2f dB (other side %.2f, unclipped %.2f), over-8 %.4f, occupied %.3f\n",
                renderer::to_string(GetParam()), inside ? "inside" : "outside", e.psnr_db, other_db, none_db,
                e.frac_over, r_->last_stats().occupied_fraction);
    EXPECT_GT(e.psnr_db, 36.0);
    EXPECT_LT(e.frac_over, 0.03);
    EXPECT_LT(other_db, e.psnr_db - 10.0);
    EXPECT_LT(none_db, e.psnr_db - 6.0);
    // Empty-space skipping leaves out the bricks the solid clips away (keep inside: those
    // beyond the ball), and changes no pixel of the ray caster's frame.
    if (inside) {
      EXPECT_LT(r_->last_stats().occupied_fraction, 0.8);
    }
    ViewState off = v;
    off.empty_space_skipping = false;
    const renderer::Image o = r_->render(gv, off);
    if (GetParam() == RenderMethod::kRayCasting) {
      EXPECT_EQ(o.rgba, img.rgba);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Both, SolidClip, ::testing::Values(RenderMethod::kSlicing, RenderMethod::kRayCasting), name);

TEST(SolidClipStencil, StencilByTheMeshCutsWhatItsSolidCuts) {
  ASSERT_NE(test::g_context, nullptr);
  renderer::VolumeRenderer r(*test::g_context);
  const scene::Bundle& b = bundle();
  const flow::TriMesh m = ball();
  const flow::ByteVolume solid = flow::solid_volume(m, b.lic8.dims(), b.placement);
  renderer::GpuVolume gv = r.upload(b.lic8, b.placement);
  std::vector<glm::vec3> positions(m.positions.begin(), m.positions.end());
  std::vector<std::uint32_t> indices;
  for (const auto& t : m.triangles) indices.insert(indices.end(), t.begin(), t.end());
  const renderer::GpuMesh clip = r.upload_clip_mesh(positions, indices);
  for (const bool inside : {true, false}) {
    ViewState v = clipped_view(RenderMethod::kSlicing, inside);
    v.geometry_clip->method = ViewState::GeometryClipMethod::kStencil;
    const renderer::Image img = r.render(gv, v, {}, &clip);
    EXPECT_GT(r.last_stats().stencil_slices, 10);
    renderer::ReferenceOptions ro{0.05};
    ro.solid = &solid;
    ViewState tex = v;
    tex.geometry_clip->method = ViewState::GeometryClipMethod::kTexture;
    const renderer::ImageError e = renderer::compare(img, renderer::render_reference(b.lic8, b.placement, tex, {}, ro));
    ViewState other = tex;
    other.geometry_clip->keep_inside = !inside;
    const double other_db =
        renderer::compare(img, renderer::render_reference(b.lic8, b.placement, other, {}, ro)).psnr_db;
    std::printf("stencil by the mesh (keep %s): PSNR %.2f dB against the solid's reference (other side %.2f)\n",
                inside ? "inside" : "outside", e.psnr_db, other_db);
    // The stencil cuts each slice at the mesh exactly, the reference's samples at the
    // solid's surface: both the ball, a few hundredths of a voxel apart.
    EXPECT_GT(e.psnr_db, 30.0);
    EXPECT_LT(other_db, e.psnr_db - 10.0);
  }
}
