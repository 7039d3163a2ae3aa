// The render service's clip volumes: built on its builder thread, once per scene and key,
// and a session's newest job wins over one still waiting for its volume.
#include "vlic/scene/bundle.h"
#include "vlic/scene/scene_desc.h"
#include "vlic/server/aux_volume.h"
#include "vlic/server/render_service.h"

#include <gtest/gtest.h>

#include <chrono>
#include <future>
#include <memory>

using namespace vlic;

namespace {

// Uniform flow +x on 32^3, a rectangle seed at x = 0.2: time surfaces 0.05 apart in x.
std::shared_ptr<const server::LoadedScene> time_scene() {
  static const std::shared_ptr<const server::LoadedScene> s = [] {
    auto ls = std::make_shared<server::LoadedScene>();
    ls->name = "uniform-ts";
    ls->bundle = std::make_shared<const scene::Bundle>(scene::bake(scene::parse_scene(R"({"name":"uniform-ts",
        "resolution":[32,32,32],"field":{"kind":"analytic","name":"uniform"},"lic":{"length_voxels":2,"step_voxels":0.5},
        "time_surfaces":{"seed":{"shape":"rectangle","centre":[0.2,0.5,0.5],"normal":[1,0,0],"u_axis":[0,1,0],
                                 "extent":[0.8,0.8],"resolution":[8,8]},"dt":0.05,"steps":8,"substeps":2,"bits":3}})")));
    ls->time = server::time_info(*ls->bundle);
    return std::shared_ptr<const server::LoadedScene>(std::move(ls));
  }();
  return s;
}

// A stencil-clipped frame keeping the volume between surfaces `first` and first + 2.
server::RenderJob clip_job(int first, std::shared_ptr<std::promise<server::RenderResult>> out) {
  server::RenderJob job;
  job.scene = time_scene();
  job.view.width = 64;
  job.view.height = 48;
  job.view.method = renderer::RenderMethod::kSlicing;
  job.view.camera.eye = {2.0, 1.5, 2.5};
  job.view.camera.target = {0.5, 0.5, 0.5};
  renderer::ViewState::GeometryClip g;
  g.method = renderer::ViewState::GeometryClipMethod::kStencil;
  g.keep_inside = true;
  g.tau_lo = first * 0.05;
  g.tau_hi = (first + 2) * 0.05;
  job.view.geometry_clip = g;
  job.clip_volume = server::ClipVolumeKey{first, 2, false};
  job.done = [out](server::RenderResult r) { out->set_value(std::move(r)); };
  return job;
}

auto promise() { return std::make_shared<std::promise<server::RenderResult>>(); }

server::EncodedFrame frame_of(std::future<server::RenderResult> f) {
  const server::RenderResult r = f.get();
  if (const auto* e = std::get_if<server::RenderFailure>(&r)) ADD_FAILURE() << e->code << ": " << e->message;
  return std::holds_alternative<server::EncodedFrame>(r) ? std::get<server::EncodedFrame>(r) : server::EncodedFrame{};
}

}  // namespace

TEST(GlRenderService, BuildsEachClipVolumeOncePerScene) {
  server::RenderService svc({});
  auto p1 = promise();
  svc.submit(1, clip_job(1, p1));
  const server::EncodedFrame a = frame_of(p1->get_future());
  EXPECT_EQ(svc.clip_volumes_built(), 1u);
  EXPECT_GT(a.stats.stencil_slices, 0);
  EXPECT_GT(svc.clip_triangles(), 0);
  // The same volume again, from another session: from the cache, the same frame.
  auto p2 = promise();
  svc.submit(2, clip_job(1, p2));
  const server::EncodedFrame b = frame_of(p2->get_future());
  EXPECT_EQ(svc.clip_volumes_built(), 1u);
  EXPECT_EQ(a.bytes, b.bytes);
  // Another volume: built, and a different frame.
  auto p3 = promise();
  svc.submit(1, clip_job(4, p3));
  EXPECT_NE(frame_of(p3->get_future()).bytes, a.bytes);
  EXPECT_EQ(svc.clip_volumes_built(), 2u);
}

TEST(GlRenderService, TheNewestJobOfASessionWinsOverOneWaitingForItsClipVolume) {
  server::RenderService svc({});
  // Session 1 asks for a frame that needs a new volume, then at once for a plain one: the
  // first is superseded (whether or not its volume was built yet), the second drawn.
  auto waiting = promise(), plain = promise();
  svc.submit(1, clip_job(2, waiting));
  server::RenderJob p = clip_job(2, plain);
  p.view.geometry_clip.reset();
  p.clip_volume.reset();
  svc.submit(1, std::move(p));
  const server::RenderResult w = waiting->get_future().get();
  ASSERT_TRUE(std::holds_alternative<server::RenderFailure>(w));
  EXPECT_EQ(std::get<server::RenderFailure>(w).code, protocol::code::kSuperseded);
  EXPECT_FALSE(frame_of(plain->get_future()).bytes.empty());
  // A session that goes away while its volume is built gets no answer; the next session's
  // volume, queued after it, still comes.
  auto gone = promise(), next = promise();
  auto gone_result = gone->get_future();
  svc.submit(3, clip_job(3, gone));
  svc.drop(3);
  svc.submit(4, clip_job(5, next));
  EXPECT_FALSE(frame_of(next->get_future()).bytes.empty());
  EXPECT_EQ(gone_result.wait_for(std::chrono::milliseconds(200)), std::future_status::timeout);
  // Stopping answers a job still waiting for its volume.
  auto last = promise();
  auto last_result = last->get_future();
  svc.submit(5, clip_job(0, last));
  svc.stop();
  const server::RenderResult l = last_result.get();
  if (const auto* f = std::get_if<server::RenderFailure>(&l)) {
    EXPECT_EQ(f->code, protocol::code::kBusy);  // else its volume came first and it was drawn
  }
}
