// Scene meshes in a view (frame/view_translate.h): the mesh state a session keeps, the
// clip solid a clip_geometry names, and their refusals; a view document with both.
#include "vlic/frame/loaded_scene.h"
#include "vlic/frame/view_doc.h"
#include "vlic/frame/view_translate.h"

#include <gtest/gtest.h>

#include <future>
#include <memory>
#include <stdexcept>
#include <thread>

using namespace vlic;

namespace {

// Three meshes: context geometry, then two clip solids (solid slots 0 and 1).
std::vector<protocol::MeshInfo> three_meshes() {
  return {{"casing", 500, false, false, true, {0.8, 0.75, 0.7}, {}, {}},
          {"ring", 2304, true, true, false, {0.85, 0.55, 0.3}, {}, {}},
          {"probe", 80, true, true, true, {0.2, 0.3, 0.9}, {}, {}}};
}

std::string view_error(const std::function<void()>& f) {
  try {
    f();
  } catch (const frame::ViewError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(MeshView, StateStartsAsTheSceneShowsAndTakesMessages) {
  const auto meshes = three_meshes();
  EXPECT_EQ(frame::solid_slot(meshes, 0), -1);
  EXPECT_EQ(frame::solid_slot(meshes, 1), 0);
  EXPECT_EQ(frame::solid_slot(meshes, 2), 1);
  EXPECT_EQ(frame::solid_slot(meshes, 3), -1);
  std::vector<protocol::MeshCmd> state = frame::initial_meshes(meshes);
  std::vector<frame::MeshDraw> draws = frame::mesh_draws(state);
  ASSERT_EQ(draws.size(), 2u);  // the ring is not shown at the start
  EXPECT_EQ(draws[0], (frame::MeshDraw{0, {0.8f, 0.75f, 0.7f}, 1.0f}));
  EXPECT_EQ(draws[1], (frame::MeshDraw{2, {0.2f, 0.3f, 0.9f}, 1.0f}));
  // Present fields replace, absent ones stay.
  frame::apply_mesh(state, {"ring", true, std::nullopt, 0.5}, meshes);
  frame::apply_mesh(state, {"casing", false, std::array<double, 3>{1, 0, 0}, std::nullopt}, meshes);
  draws = frame::mesh_draws(state);
  ASSERT_EQ(draws.size(), 2u);
  EXPECT_EQ(draws[0], (frame::MeshDraw{1, {0.85f, 0.55f, 0.3f}, 0.5f}));
  frame::apply_mesh(state, {"casing", true, std::nullopt, std::nullopt}, meshes);
  EXPECT_EQ(frame::mesh_draws(state)[0], (frame::MeshDraw{0, {1.0f, 0.0f, 0.0f}, 1.0f}));
  EXPECT_EQ(view_error([&] {
              frame::apply_mesh(state, {"wheel", true, std::nullopt, std::nullopt}, meshes);
            }),
            "mesh.name: this scene has no mesh \"wheel\" (it has casing, ring, probe)");
  EXPECT_EQ(view_error([&] {
              frame::apply_mesh(state, {"wheel", true, std::nullopt, std::nullopt}, {});
            }),
            "mesh.name: this scene has no mesh \"wheel\" (it has none)");
  // Translucent meshes and stencil clipping are refused together.
  EXPECT_NE(view_error([&] {
              frame::check_meshes_with_clip(frame::mesh_draws(state), true);
            }).find("translucent meshes and stencil clipping do not go together"),
            std::string::npos);
  EXPECT_EQ(view_error([&] { frame::check_meshes_with_clip(frame::mesh_draws(state), false); }), "");
}

TEST(MeshView, ClipGeometryNamesAClipSolid) {
  const auto meshes = three_meshes();
  renderer::ViewState v;
  protocol::ClipGeometryCmd c;
  c.mesh = "probe";
  c.keep_inside = false;
  // Texture: the solid's slot, no stencil mesh.
  EXPECT_FALSE(frame::apply_mesh_clip(v, std::nullopt, c, meshes).has_value());
  ASSERT_TRUE(v.geometry_clip.has_value());
  EXPECT_EQ(v.geometry_clip->solid, 1);
  EXPECT_FALSE(v.geometry_clip->keep_inside);
  EXPECT_EQ(v.geometry_clip->method, renderer::ViewState::GeometryClipMethod::kTexture);
  // apply_time leaves a mesh clip alone, in a scene without time surfaces too.
  renderer::ViewState t;
  EXPECT_FALSE(frame::apply_time(t, std::nullopt, c, frame::TimeInfo{}).has_value());
  EXPECT_FALSE(t.geometry_clip.has_value());
  // Stencil: the mesh's index, with slicing only.
  c.method = protocol::ClipMethod::kStencil;
  c.mesh = "ring";
  EXPECT_NE(view_error([&] {
              (void)frame::apply_mesh_clip(v, std::nullopt, c, meshes);
            }).find("stencil clipping works per slice"),
            std::string::npos);
  EXPECT_EQ(frame::apply_mesh_clip(v, std::nullopt, c, meshes, /*for_frame=*/false), 1);
  v.method = renderer::RenderMethod::kSlicing;
  EXPECT_EQ(frame::apply_mesh_clip(v, std::nullopt, c, meshes), 1);
  EXPECT_EQ(v.geometry_clip->solid, 0);
  // Refusals.
  c.mesh = "casing";
  EXPECT_EQ(view_error([&] { (void)frame::apply_mesh_clip(v, std::nullopt, c, meshes); }),
            "clip_geometry.mesh: \"casing\" is context geometry; a scene marks its clip solids with \"clip\": true");
  c.mesh = "hub";
  EXPECT_EQ(view_error([&] { (void)frame::apply_mesh_clip(v, std::nullopt, c, meshes); }),
            "clip_geometry.mesh: this scene has no mesh \"hub\" (it has casing, ring, probe)");
  c.mesh = "ring";
  const protocol::AnimationCmd moving{protocol::AnimationMode::kClip, 3};
  EXPECT_NE(view_error([&] { (void)frame::apply_mesh_clip(v, moving, c, meshes); }).find("moves a time volume"),
            std::string::npos);
  // Disabled: nothing.
  c.enabled = false;
  renderer::ViewState off;
  EXPECT_FALSE(frame::apply_mesh_clip(off, std::nullopt, c, meshes).has_value());
  EXPECT_FALSE(off.geometry_clip.has_value());
}

TEST(MeshView, ViewDocumentDrawsAndClipsByMeshes) {
  auto s = std::make_shared<frame::LoadedScene>();
  s->name = "hand";
  s->info.dims = {10, 20, 40};
  s->info.origin = {1.0, 2.0, 3.0};
  s->info.spacing = {0.5, 0.5, 0.5};
  s->info.histogram.assign(256, 1);
  s->info.meshes = three_meshes();
  s->initial_camera = renderer::Camera{{3.5, 7.0, 40.0}, {3.5, 7.0, 13.0}, {0.0, 1.0, 0.0}, 30.0};
  protocol::ViewDoc d;
  d.render.method = protocol::RenderMethod::kSlicing;
  d.meshes = {{"ring", true, std::nullopt, std::nullopt}, {"probe", false, std::nullopt, std::nullopt}};
  d.clip_geometry = protocol::ClipGeometryCmd{};
  d.clip_geometry->method = protocol::ClipMethod::kStencil;
  d.clip_geometry->mesh = "probe";
  const frame::RenderJob job = frame::view_doc_job(s, d, 4096);
  ASSERT_EQ(job.meshes.size(), 2u);
  EXPECT_EQ(job.meshes[0].mesh, 0);
  EXPECT_EQ(job.meshes[1].mesh, 1);
  EXPECT_EQ(job.clip_scene_mesh, 2);
  EXPECT_FALSE(job.clip_volume.has_value());
  EXPECT_EQ(job.view.geometry_clip->solid, 1);
  d.meshes.push_back({"casing", true, std::nullopt, 0.5});
  EXPECT_THROW((void)frame::view_doc_job(s, d, 4096), frame::ViewError);
}

TEST(MeshView, HostMemoryCountsEachPartTheSceneHolds) {
  // A scene made by hand: its 8-bit volume (4x5x6), a scalar, a mesh of 2 triangles with
  // its solid, and a clip solid's volume.
  auto s = std::make_shared<frame::LoadedScene>();
  auto b = std::make_shared<scene::Bundle>();
  b->lic = flow::ScalarVolume({4, 5, 6});
  b->lic8 = flow::ByteVolume({4, 5, 6});
  s->bundle = b;
  s->scalars.push_back({"speed", {}, {}});
  // Its extras count once built; a scene whose extras wait shows none of them.
  s->extras.set_build([] { return frame::SceneExtras{}; });
  EXPECT_EQ(frame::host_memory(*s).size(), 2u);  // lic_float, lic8
  // A build that fails is tried once: later calls throw its message without building.
  {
    frame::LazyExtras x;
    EXPECT_FALSE(x.available());
    EXPECT_THROW((void)x.get(), std::logic_error);
    int builds = 0;
    x.set_build([&builds]() -> frame::SceneExtras {
      ++builds;
      throw std::runtime_error("no field file");
    });
    EXPECT_TRUE(x.available());
    for (int i = 0; i < 3; ++i) EXPECT_THROW((void)x.get(), std::runtime_error);
    EXPECT_EQ(builds, 1);
    EXPECT_FALSE(x.ready());
  }
  // ready() does not wait for a build in progress (the I/O thread asks it for every render
  // it submits): asked while the build is held, it answers (a lock would hang here).
  {
    frame::LazyExtras x;
    std::promise<void> started, release;
    std::shared_future<void> go = release.get_future().share();
    x.set_build([&started, go] {
      started.set_value();
      go.wait();
      return frame::SceneExtras{std::make_shared<const flow::VectorVolume>(flow::Dims{2, 2, 2}), {}, nullptr};
    });
    std::thread builder([&x] { (void)x.get(); });
    started.get_future().wait();
    EXPECT_FALSE(x.ready());
    release.set_value();
    builder.join();
    EXPECT_TRUE(x.ready());
    EXPECT_EQ(x.get().field->dims().x, 2);
  }
  s->extras.set({std::make_shared<const flow::VectorVolume>(flow::Dims{4, 5, 6}),
                 {std::make_shared<const flow::ByteVolume>(flow::Dims{4, 5, 6})},
                 nullptr});
  auto m = std::make_shared<scene::SceneMesh>();
  m->draw.positions.assign(4, glm::vec3(0.0f));
  m->draw.normals.assign(4, glm::vec3(0.0f));
  m->draw.indices = {0, 1, 2, 0, 2, 3};
  m->solid.positions.assign(4, glm::dvec3(0.0));
  m->solid.triangles = {{0, 1, 2}, {0, 2, 3}};
  s->meshes.push_back(m);
  s->solids.push_back(std::make_shared<const flow::ByteVolume>(flow::Dims{4, 5, 6}));
  const std::vector<protocol::MemoryPart> parts = frame::host_memory(*s);
  const std::vector<protocol::MemoryPart> want = {
      {"lic_float", 480}, {"lic8", 120}, {"field", 1440}, {"scalars", 120}, {"meshes", 4 * 12 * 2 + 24 + 4 * 24 + 24},
      {"solids", 120}};
  EXPECT_EQ(parts, want);
}
