// The one-frame path's translation (frame/view_doc.h) on a scene made by hand: no bundle,
// no GL. `vlic-server render` runs it end to end in tests/integration.
#include "vlic/frame/view_doc.h"
#include "vlic/frame/image_encode.h"
#include "vlic/renderer/error.h"

#include <gtest/gtest.h>

#include <memory>

using namespace vlic;

namespace {

// A 10x20x40-voxel scene of spacing 0.5 at (1, 2, 3), with the speed as its aux volume
// over [0, 2] and no surface or time surfaces.
std::shared_ptr<const frame::LoadedScene> hand_scene() {
  auto s = std::make_shared<frame::LoadedScene>();
  s->name = "hand";
  s->info.dims = {10, 20, 40};
  s->info.origin = {1.0, 2.0, 3.0};
  s->info.spacing = {0.5, 0.5, 0.5};
  s->info.histogram.assign(256, 1);
  s->initial_camera = renderer::Camera{{3.5, 7.0, 40.0}, {3.5, 7.0, 13.0}, {0.0, 1.0, 0.0}, 30.0};
  s->scalars.push_back({"speed", frame::AuxScale{0.0, 2.0, false}, std::vector<std::uint64_t>(256, 1)});
  return s;
}

}  // namespace

TEST(ViewDoc, NeedsTheFieldOnlyForArrowsAuxAndSurface) {
  protocol::ViewDoc d;
  EXPECT_FALSE(frame::view_doc_needs_field(d));
  d.camera = protocol::CameraCmd{};
  d.clip_plane = protocol::ClipPlaneCmd{};
  d.surface = protocol::SurfaceCmd{};
  d.surface->enabled = false;
  EXPECT_FALSE(frame::view_doc_needs_field(d));
  d.surface->enabled = true;
  EXPECT_TRUE(frame::view_doc_needs_field(d));
  for (int k = 0; k < 3; ++k) {
    protocol::ViewDoc e;
    if (k == 0) e.voi = protocol::VoiCmd{};
    if (k == 1) e.fusion = protocol::FusionCmd{};
    if (k == 2) e.vector_plane = protocol::VectorPlaneCmd{};
    EXPECT_TRUE(frame::view_doc_needs_field(e)) << k;
    // Switched off, none of them needs it (a VDB scene's field is a resample of seconds).
    if (k == 0) e.voi->enabled = false;
    if (k == 1) e.fusion->enabled = false;
    if (k == 2) e.vector_plane->enabled = false;
    EXPECT_FALSE(frame::view_doc_needs_field(e)) << k;
  }
}

TEST(ViewDoc, StartsFromTheScenesViewAndAppliesEachEntry) {
  const auto scene = hand_scene();
  protocol::ViewDoc d;
  d.render.width = 200;
  d.render.height = 100;
  d.render.format = protocol::ImageFormat::kJpeg;
  d.render.quality = 70;
  frame::RenderJob plain = frame::view_doc_job(scene, d, 4096);
  EXPECT_EQ(plain.scene, scene);
  EXPECT_EQ(plain.view.width, 200);
  EXPECT_EQ(plain.view.height, 100);
  EXPECT_EQ(plain.view.camera.eye, scene->initial_camera.eye);
  EXPECT_EQ(plain.format, protocol::ImageFormat::kJpeg);
  EXPECT_EQ(plain.quality, 70);
  EXPECT_FALSE(plain.arrows || plain.surface_color || plain.clip_volume);

  // A fit to the box frames [1, 6] x [2, 12] x [3, 23] for the 2:1 frame, aimed at its centre.
  d.camera = protocol::CameraCmd{};
  d.camera->fit = protocol::CameraFit::kBox;
  d.voi = protocol::VoiCmd{};
  d.voi->field = "speed";
  d.voi->min = 0.5;
  d.voi->max = 1.0;
  d.clip_plane = protocol::ClipPlaneCmd{};
  d.clip_plane->planes.push_back({{1.0, 0.0, 0.0}, 2.5});
  const frame::RenderJob j = frame::view_doc_job(scene, d, 4096);
  EXPECT_NEAR(j.view.camera.target.x, 3.5, 1e-9);
  EXPECT_NEAR(j.view.camera.target.y, 7.0, 1e-9);
  EXPECT_NEAR(j.view.camera.target.z, 13.0, 1e-9);
  const auto box = frame::scene_box(scene->info);
  EXPECT_EQ(j.view.camera.eye, renderer::frame_box(box.first, box.second, scene->initial_camera, 2.0).eye);
  ASSERT_TRUE(j.view.aux_range.has_value());
  EXPECT_FLOAT_EQ(j.view.aux_range->lo, 0.25f);  // speed 0.5 of [0, 2]
  EXPECT_FLOAT_EQ(j.view.aux_range->hi, 0.5f);
  ASSERT_EQ(j.view.clip_planes.size(), 1u);
  EXPECT_EQ(j.view.clip_planes[0].offset, 2.5);
}

// Animation mode "arrows" steps the arrow plot's phase as a sawtooth over `period` frames,
// on a scene without time surfaces, and refuses a view without an arrow plot.
TEST(ViewDoc, ArrowAnimationStepsThePhaseWithoutTimeSurfaces) {
  const auto scene = hand_scene();
  protocol::ViewDoc d;
  d.animation = protocol::AnimationCmd{protocol::AnimationMode::kArrows, 0, false, 4};
  EXPECT_THROW((void)frame::view_doc_job(scene, d, 4096), frame::ViewError);  // no arrow plot
  d.vector_plane = protocol::VectorPlaneCmd{};
  d.vector_plane->min_length = 1.0;
  d.vector_plane->max_length = 7.0;
  d.vector_plane->phase = 0.5;  // the animation's phase wins
  const double want[] = {0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0, 0.0, 1.0 / 3.0};
  for (int k = 0; k < 6; ++k) {
    d.animation->frame = k;
    const frame::RenderJob j = frame::view_doc_job(scene, d, 4096);
    ASSERT_TRUE(j.arrows.has_value());
    EXPECT_DOUBLE_EQ(j.arrows->phase, want[k]) << k;
    EXPECT_FALSE(j.clip_volume.has_value());
    EXPECT_FALSE(j.view.subset_animation.has_value());
  }
  // Another mode leaves the vector_plane's own phase.
  d.animation->mode = protocol::AnimationMode::kOff;
  EXPECT_DOUBLE_EQ(frame::view_doc_job(scene, d, 4096).arrows->phase, 0.5);
}

TEST(ViewDoc, RefusesWhatTheSceneOrRendererCannotDrawBeforeAnyGl) {
  const auto scene = hand_scene();
  auto refusal = [&](const protocol::ViewDoc& d, int max_size = 4096) -> std::string {
    try {
      (void)frame::view_doc_job(scene, d, max_size);
    } catch (const frame::ViewError& e) {
      return std::string("view: ") + e.what();
    } catch (const renderer::RendererError& e) {
      return std::string("renderer: ") + e.what();
    }
    return "";
  };
  protocol::ViewDoc surface;
  surface.surface = protocol::SurfaceCmd{};
  surface.surface->enabled = true;
  EXPECT_EQ(refusal(surface), "view: surface: this scene has no surface");
  protocol::ViewDoc voi;
  voi.voi = protocol::VoiCmd{};
  voi.voi->field = "temperature";
  EXPECT_EQ(refusal(voi), "view: voi.field: this scene offers \"speed\", not \"temperature\"");
  protocol::ViewDoc anim;
  anim.animation = protocol::AnimationCmd{};
  anim.animation->mode = protocol::AnimationMode::kLut;
  EXPECT_NE(refusal(anim).find("view: animation: this scene has no time surfaces"), std::string::npos);
  protocol::ViewDoc big;
  big.render.width = 3000;
  EXPECT_EQ(refusal(big, 4096), "");
  EXPECT_EQ(refusal(big, 2048).rfind("renderer: ", 0), 0u);
  protocol::ViewDoc inside;  // an eye inside the box is fine; one at the target is not
  inside.camera = protocol::CameraCmd{};
  inside.camera->eye = protocol::Vec3{3.5, 7.0, 13.0};
  EXPECT_EQ(refusal(inside).rfind("renderer: ", 0), 0u);
}

TEST(ImageFormat, FromTheFileExtensionInAnyCase) {
  EXPECT_EQ(frame::image_format_of("a/b.png"), protocol::ImageFormat::kPng);
  EXPECT_EQ(frame::image_format_of("x.JPG"), protocol::ImageFormat::kJpeg);
  EXPECT_EQ(frame::image_format_of("x.v2.jpeg"), protocol::ImageFormat::kJpeg);
  EXPECT_THROW((void)frame::image_format_of("x.tif"), frame::EncodeError);
  EXPECT_THROW((void)frame::image_format_of("png"), frame::EncodeError);
}
