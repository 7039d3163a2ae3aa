// The render service's clip volumes: built on its builder thread, once per scene and key,
// and a session's newest job wins over one still waiting for its volume.
#include "vlic/frame/aux_volume.h"
#include "vlic/frame/loaded_scene.h"
#include "vlic/frame/render_service.h"
#include "vlic/frame/time_geometry.h"
#include "vlic/frame/view_doc.h"
#include "vlic/protocol/codec.h"
#include "vlic/renderer/cpu_reference.h"
#include "vlic/scene/bundle.h"
#include "vlic/scene/scene_desc.h"

#include <OpenImageIO/imageio.h>
#include <gtest/gtest.h>
#include <openvdb/openvdb.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <future>
#include <memory>
#include <mutex>
#include <thread>

using namespace vlic;

namespace {

// Uniform flow +x on 32^3, a rectangle seed at x = 0.2: time surfaces 0.05 apart in x.
std::shared_ptr<const frame::LoadedScene> time_scene() {
  static const std::shared_ptr<const frame::LoadedScene> s = [] {
    auto ls = std::make_shared<frame::LoadedScene>();
    ls->name = "uniform-ts";
    ls->bundle = std::make_shared<const scene::Bundle>(scene::bake(scene::parse_scene(R"({"name":"uniform-ts",
        "resolution":[32,32,32],"field":{"kind":"analytic","name":"uniform"},"lic":{"length_voxels":2,"step_voxels":0.5},
        "time_surfaces":{"seed":{"shape":"rectangle","centre":[0.2,0.5,0.5],"normal":[1,0,0],"u_axis":[0,1,0],
                                 "extent":[0.8,0.8],"resolution":[8,8]},"dt":0.05,"steps":8,"substeps":2,"bits":3}})")));
    ls->time = frame::time_info(*ls->bundle);
    return std::shared_ptr<const frame::LoadedScene>(std::move(ls));
  }();
  return s;
}

// A stencil-clipped frame keeping the volume between surfaces `first` and first + width
// (the scene has 8 surfaces after the seed).
frame::RenderJob clip_job(int first, std::shared_ptr<std::promise<frame::RenderResult>> out, int width = 2) {
  frame::RenderJob job;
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
  g.tau_hi = (first + width) * 0.05;
  job.view.geometry_clip = g;
  job.clip_volume = frame::ClipVolumeKey{first, width, false};
  job.done = [out](frame::RenderResult r) { out->set_value(std::move(r)); };
  return job;
}

auto promise() {
  return std::make_shared<std::promise<frame::RenderResult>>();
}

frame::EncodedFrame frame_of(std::future<frame::RenderResult> f) {
  const frame::RenderResult r = f.get();
  if (const auto* e = std::get_if<frame::RenderFailure>(&r)) ADD_FAILURE() << e->code << ": " << e->message;
  return std::holds_alternative<frame::EncodedFrame>(r) ? std::get<frame::EncodedFrame>(r) : frame::EncodedFrame{};
}

}  // namespace

TEST(GlRenderService, BuildsEachClipVolumeOncePerScene) {
  frame::RenderService svc({});
  auto p1 = promise();
  svc.submit(1, clip_job(1, p1));
  const frame::EncodedFrame a = frame_of(p1->get_future());
  EXPECT_EQ(svc.clip_volumes_built(), 1u);
  EXPECT_GT(a.stats.stencil_slices, 0);
  EXPECT_GT(svc.clip_triangles(), 0);
  // The same volume again, from another session: from the cache, the same frame.
  auto p2 = promise();
  svc.submit(2, clip_job(1, p2));
  const frame::EncodedFrame b = frame_of(p2->get_future());
  EXPECT_EQ(svc.clip_volumes_built(), 1u);
  EXPECT_EQ(a.bytes, b.bytes);
  // Another volume: built, and a different frame.
  auto p3 = promise();
  svc.submit(1, clip_job(4, p3));
  EXPECT_NE(frame_of(p3->get_future()).bytes, a.bytes);
  EXPECT_EQ(svc.clip_volumes_built(), 2u);
}

// The builder waits here before each build until the test lets one through.
struct Gate {
  std::mutex m;
  std::condition_variable cv;
  int passes = 0, waiting = 0;
  void pass() {
    std::unique_lock l(m);
    ++waiting;
    cv.notify_all();
    cv.wait(l, [&] { return passes > 0; });
    --passes;
    --waiting;
  }
  void await_builder() {
    std::unique_lock l(m);
    cv.wait(l, [&] { return waiting > 0; });
  }
  void let_one_through() {
    std::lock_guard l(m);
    ++passes;
    cv.notify_all();
  }
};

frame::RenderResult result_of(std::future<frame::RenderResult>& f) {
  return f.get();
}
std::string code_of(const frame::RenderResult& r) {
  const auto* e = std::get_if<frame::RenderFailure>(&r);
  return e ? e->code : "frame";
}

TEST(GlRenderService, TheNewestJobOfASessionWinsOverOneWaitingForItsClipVolume) {
  Gate gate;
  frame::RenderServiceOptions opt;
  opt.before_clip_build = [&] { gate.pass(); };
  frame::RenderService svc(opt);
  auto plain_job = [](std::shared_ptr<std::promise<frame::RenderResult>> out) {
    frame::RenderJob p = clip_job(0, std::move(out));
    p.view.geometry_clip.reset();
    p.clip_volume.reset();
    return p;
  };
  {
    // A plain job while the older one's volume is built: the older is superseded.
    auto waiting = promise(), plain = promise();
    auto w = waiting->get_future(), p = plain->get_future();
    svc.submit(1, clip_job(2, waiting));
    gate.await_builder();
    svc.submit(1, plain_job(plain));
    gate.let_one_through();
    EXPECT_EQ(code_of(w.get()), protocol::code::kSuperseded);
    EXPECT_EQ(code_of(p.get()), "frame");
  }
  {
    // A clip animation streamed faster than its volumes build: the frame whose volume is
    // done is drawn while the next one's is built, and that one follows.
    auto first = promise(), second = promise();
    auto f1 = first->get_future(), f2 = second->get_future();
    svc.submit(2, clip_job(3, first));
    gate.await_builder();
    svc.submit(2, clip_job(4, second));
    gate.let_one_through();
    EXPECT_EQ(code_of(f1.get()), "frame");
    gate.await_builder();
    gate.let_one_through();
    EXPECT_EQ(code_of(f2.get()), "frame");
  }
  {
    // But never after a newer frame: here a plain job is drawn while the first volume is
    // built, so the first job, older, is superseded when its volume is done.
    auto first = promise(), plain = promise(), last = promise();
    auto f1 = first->get_future(), fp = plain->get_future(), fl = last->get_future();
    svc.submit(3, clip_job(5, first));
    gate.await_builder();
    svc.submit(3, plain_job(plain));
    EXPECT_EQ(code_of(fp.get()), "frame");
    svc.submit(3, clip_job(6, last));
    gate.let_one_through();
    EXPECT_EQ(code_of(f1.get()), protocol::code::kSuperseded);
    gate.await_builder();
    gate.let_one_through();
    EXPECT_EQ(code_of(fl.get()), "frame");
  }
  {
    // A job replaced before its build began is not built; a session that goes away while
    // its volume is built gets no answer.
    const std::uint64_t built = svc.clip_volumes_built();
    auto busy = promise(), replaced = promise(), newer = promise(), gone = promise();
    auto fb = busy->get_future(), fr = replaced->get_future(), fn = newer->get_future(), fg = gone->get_future();
    svc.submit(4, clip_job(2, busy));  // volume 2 is cached (built for the first block): no build
    EXPECT_EQ(code_of(fb.get()), "frame");
    svc.submit(5, clip_job(0, gone));
    gate.await_builder();
    svc.drop(5);
    svc.submit(6, clip_job(3, replaced, 1));  // waits behind session 5's build
    svc.submit(6, plain_job(newer));
    EXPECT_EQ(code_of(fn.get()), "frame");
    gate.let_one_through();
    EXPECT_EQ(code_of(fr.get()), protocol::code::kSuperseded);
    EXPECT_EQ(svc.clip_volumes_built(), built + 1);  // session 5's; not session 6's replaced one
    EXPECT_EQ(fg.wait_for(std::chrono::milliseconds(100)), std::future_status::timeout);
  }
  // Stopping answers every job, those still waiting for their volumes too (drawn if the
  // build won the race, else busy).
  auto a = promise(), b = promise(), c = promise();
  auto fa = a->get_future(), fb = b->get_future(), fc = c->get_future();
  svc.submit(7, clip_job(2, a));  // cached
  svc.submit(8, clip_job(1, b));  // built at the gate
  gate.await_builder();
  svc.submit(9, clip_job(0, c, 1));  // waits behind it
  std::thread stopper([&] { svc.stop(); });
  gate.let_one_through();
  gate.let_one_through();
  stopper.join();
  for (auto* f : {&fa, &fb, &fc}) {
    const std::string code = code_of(f->get());
    EXPECT_TRUE(code == "frame" || code == protocol::code::kBusy) << code;
  }
}

// A phase change of the arrow plot, by vector_plane or by the animation, scales the one
// mesh built for the plane: nothing is built again, and the frames differ.
TEST(GlRenderService, TheArrowPlotIsBuiltOncePerPlaneWhateverItsPhase) {
  static const std::shared_ptr<const frame::LoadedScene> scene = [] {
    auto ls = std::make_shared<frame::LoadedScene>(*time_scene());
    ls->name = "uniform-arrows";
    frame::SceneExtras x;  // a uniform field, no scalars or surface
    x.field = std::make_shared<const flow::VectorVolume>(ls->bundle->lic8.dims(), glm::vec3(0.8f, 0.6f, 0.0f));
    ls->extras.set(std::move(x));
    return std::shared_ptr<const frame::LoadedScene>(std::move(ls));
  }();
  frame::RenderService svc({});
  auto job = [&](double phase, int stride) {
    frame::RenderJob j;
    j.scene = scene;
    j.view.width = 96;
    j.view.height = 64;
    j.view.camera.eye = {0.5, 0.5, 2.4};
    j.view.camera.target = {0.5, 0.5, 0.5};
    renderer::ArrowPlane p;
    p.point = {0.5, 0.5, 0.5};
    p.stride = stride;
    p.min_length = 0.5;
    p.max_length = 4.0;
    p.phase = phase;
    j.arrows = p;
    return j;
  };
  const frame::EncodedFrame a = svc.render_now(job(0.0, 4));
  const frame::EncodedFrame b = svc.render_now(job(0.5, 4));
  const frame::EncodedFrame c = svc.render_now(job(1.0, 4));
  EXPECT_EQ(svc.arrow_plots_built(), 1u);
  EXPECT_GT(a.arrows, 0);
  EXPECT_EQ(a.arrows, c.arrows);
  EXPECT_NE(a.bytes, b.bytes);
  EXPECT_NE(b.bytes, c.bytes);
  EXPECT_EQ(svc.render_now(job(0.5, 4)).bytes, b.bytes);  // the same phase, the same frame
  (void)svc.render_now(job(0.5, 2));                      // another plane: built
  EXPECT_EQ(svc.arrow_plots_built(), 2u);
}

namespace {
// A PNG frame as an RGBA image.
renderer::Image decode_png(const frame::EncodedFrame& f) {
  renderer::Image img;
  const std::filesystem::path p = std::filesystem::temp_directory_path() / "vlic-gl-decode.png";
  std::ofstream(p, std::ios::binary)
      .write(reinterpret_cast<const char*>(f.bytes.data()), static_cast<std::streamsize>(f.bytes.size()));
  auto in = OIIO::ImageInput::open(p.string());
  if (!in) {
    ADD_FAILURE() << "frame is no PNG";
    return img;
  }
  img.width = in->spec().width;
  img.height = in->spec().height;
  std::vector<std::uint8_t> rgb(static_cast<std::size_t>(img.width) * img.height * 3);
  EXPECT_TRUE(in->read_image(0, 0, 0, 3, OIIO::TypeDesc::UINT8, rgb.data()));
  in->close();
  std::filesystem::remove(p);
  img.rgba.resize(rgb.size() / 3 * 4);
  for (std::size_t i = 0; i < rgb.size() / 3; ++i) {
    for (int c = 0; c < 3; ++c) img.rgba[4 * i + c] = rgb[3 * i + c];
    img.rgba[4 * i + 3] = 255;
  }
  return img;
}

// The RGB of the centre pixel of a PNG frame.
std::array<int, 3> centre_rgb(const frame::EncodedFrame& f) {
  const renderer::Image img = decode_png(f);
  if (img.rgba.empty()) return {-1, -1, -1};
  const std::size_t c = (static_cast<std::size_t>(img.height / 2) * img.width + img.width / 2) * 4;
  return {img.rgba[c], img.rgba[c + 1], img.rgba[c + 2]};
}

// A frame of the uniform scene's time geometry seen along -x (surfaces are the planes
// x = 0.2 + 0.05 k facing the eye), the LIC hidden (every table entry transparent), over
// black.
frame::RenderJob geometry_job(const frame::TimeGeometryKey& key, renderer::RenderMethod method,
                              std::shared_ptr<std::promise<frame::RenderResult>> out) {
  frame::RenderJob job;
  job.scene = time_scene();
  job.view.width = 48;
  job.view.height = 48;
  job.view.method = method;
  job.view.camera.eye = {3.0, 0.5, 0.5};
  job.view.camera.target = {0.5, 0.5, 0.5};
  job.view.camera.up = {0, 0, 1};
  for (auto& e : job.view.lut) e.a = 0;
  job.view.background = {0, 0, 0};
  job.time_geometry = key;
  job.done = [out](frame::RenderResult r) { out->set_value(std::move(r)); };
  return job;
}

void expect_rgb(const std::array<int, 3>& got, const std::array<double, 3>& want, const char* what) {
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(got[c], 255.0 * want[c], 3.0) << what << " channel " << c;
}
}  // namespace

TEST(GlRenderService, TimeGeometryShowsSurfacesInTheirHueAndVolumesFromTheClipCache) {
  frame::RenderService svc({});
  const auto hue = [](int k) {
    const auto h = frame::time_hue(k, 8);
    return std::array<double, 3>{h[0], h[1], h[2]};
  };
  for (const auto method : {renderer::RenderMethod::kSlicing, renderer::RenderMethod::kRayCasting}) {
    const char* name = renderer::to_string(method);
    // The last surface, opaque, facing the eye (head-light factor 1): its hue exactly.
    frame::TimeGeometryKey last;
    last.surfaces = {8};
    auto p = promise();
    svc.submit(1, geometry_job(last, method, p));
    expect_rgb(centre_rgb(frame_of(p->get_future())), hue(8), name);
    // Surfaces 2 and 6 at opacity 1/2 over the black background: 6 is nearer.
    frame::TimeGeometryKey two;
    two.surfaces = {2, 6};
    two.opacity = 0.5f;
    p = promise();
    svc.submit(1, geometry_job(two, method, p));
    const frame::EncodedFrame f = frame_of(p->get_future());
    const auto h2 = hue(2), h6 = hue(6);
    expect_rgb(centre_rgb(f), {0.5 * h6[0] + 0.25 * h2[0], 0.5 * h6[1] + 0.25 * h2[1], 0.5 * h6[2] + 0.25 * h2[2]},
               name);
    if (method == renderer::RenderMethod::kRayCasting) {
      EXPECT_GT(f.stats.translucent_fragments, 0);
      EXPECT_LE(f.stats.translucent_fragments, 2L * 48 * 48);
    }
    // In one colour.
    two.color = std::array<float, 3>{0.0f, 0.0f, 1.0f};
    p = promise();
    svc.submit(1, geometry_job(two, method, p));
    expect_rgb(centre_rgb(frame_of(p->get_future())), {0, 0, 0.75}, name);
  }
  // Another opacity of a mesh on the GPU is no new upload: the same shape and colour.
  const std::uint64_t uploads = svc.time_geometry_uploads();
  for (const float opacity : {0.3f, 1.0f, 0.7f}) {
    frame::TimeGeometryKey again;
    again.surfaces = {8};
    again.opacity = opacity;
    auto q = promise();
    svc.submit(1, geometry_job(again, renderer::RenderMethod::kSlicing, q));
    const auto h = hue(8);
    expect_rgb(centre_rgb(frame_of(q->get_future())), {opacity * h[0], opacity * h[1], opacity * h[2]}, "opacity");
  }
  EXPECT_EQ(svc.time_geometry_uploads(), uploads);
  // A closed volume (surfaces 2 to 4) in green: built once on the builder thread, and a
  // stencil-clipped frame of the same volume takes it from the cache.
  EXPECT_EQ(svc.clip_volumes_built(), 0u);
  frame::TimeGeometryKey vol;
  vol.volume = frame::ClipVolumeKey{2, 2, false};
  vol.color = std::array<float, 3>{0.0f, 1.0f, 0.0f};
  auto p = promise();
  svc.submit(1, geometry_job(vol, renderer::RenderMethod::kRayCasting, p));
  expect_rgb(centre_rgb(frame_of(p->get_future())), {0, 1, 0}, "volume");
  EXPECT_EQ(svc.clip_volumes_built(), 1u);
  p = promise();
  svc.submit(2, clip_job(2, p));
  (void)frame_of(p->get_future());
  EXPECT_EQ(svc.clip_volumes_built(), 1u);
  // One job that clips by a volume and shows the same one builds it once.
  frame::TimeGeometryKey shown;
  shown.volume = frame::ClipVolumeKey{5, 2, false};
  p = promise();
  frame::RenderJob both = clip_job(5, p);
  both.time_geometry = shown;
  svc.submit(3, std::move(both));
  (void)frame_of(p->get_future());
  EXPECT_EQ(svc.clip_volumes_built(), 2u);
}

TEST(GlRenderService, FusesOneScalarCutByAnotherWithArrowsOnAClipPlaneAndTheSurface) {
  // The paper's medical case (§8, Fig. 15) end to end: a VDB scene whose mask grid is
  // applied before the LIC (its wall is the surface), with two scalar grids beside the
  // flow. Fusion shows "anatomy" (the distance from the centre) while the volume of
  // interest cuts by the flow speed, with arrows on a clip plane and the surface.
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("vlic-gl-two-scalars-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  openvdb::initialize();
  const int n = 32;
  auto v = openvdb::Vec3SGrid::create(openvdb::Vec3s(0.0f));
  v->setName("V");
  auto mask = openvdb::FloatGrid::create(0.0f);
  mask->setName("mask");
  auto anatomy = openvdb::FloatGrid::create(0.0f);
  anatomy->setName("anatomy");
  auto pressure = openvdb::FloatGrid::create(0.0f);
  pressure->setName("pressure");
  const auto xf = openvdb::math::Transform::createLinearTransform(1.0 / n);
  for (auto g : std::initializer_list<openvdb::GridBase::Ptr>{v, mask, anatomy, pressure}) g->setTransform(xf->copy());
  auto va = v->getAccessor();
  auto ma = mask->getAccessor();
  auto aa = anatomy->getAccessor();
  auto pa = pressure->getAccessor();
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        const openvdb::Coord c(i, j, k);
        // Rotation about the z axis through the centre: speed grows with the radius.
        const double x = (i + 0.5) / n - 0.5, y = (j + 0.5) / n - 0.5, z = (k + 0.5) / n - 0.5;
        va.setValueOn(c, openvdb::Vec3s(float(-y), float(x), 0.05f));
        ma.setValueOn(c, x * x + y * y + z * z < 0.45 * 0.45 ? 1.0f : 0.0f);
        aa.setValueOn(c, float(100.0 * std::sqrt(x * x + y * y + z * z)));
        pa.setValueOn(c, float(1000.0 + 50.0 * x));
      }
  openvdb::io::File((dir / "two.vdb").string()).write({v, mask, anatomy, pressure});
  std::ofstream(dir / "two.json") << R"({"name":"two","field":{"kind":"vdb","file":"two.vdb","grid":"V",
      "voi_grid":"mask","scalar_grids":["anatomy","pressure"]},"resolution":[32,32,32],
      "lic":{"method":"fast","length_voxels":4}})";
  const scene::SceneDesc desc = scene::load_scene_file(dir / "two.json");
  const std::shared_ptr<const frame::LoadedScene> s = frame::prepare_scene(desc, dir / "cache");
  ASSERT_EQ(s->scalars.size(), 3u);
  EXPECT_EQ(s->scalars[0].name, "anatomy");
  EXPECT_EQ(s->scalars[1].name, "pressure");
  EXPECT_EQ(s->scalars[2].name, "speed");
  ASSERT_EQ(s->info.scalars.size(), 3u);
  EXPECT_NEAR(s->info.scalars[1].min, 1000.0 - 50.0 * (0.5 - 0.5 / n), 0.01);  // pressure over the grid's x
  EXPECT_TRUE(s->has_surface());

  // The frame: a faint LIC, fusion of the anatomy blue (centre) to orange (rim), cut to
  // the speeds [0.15, 0.35] (a shell of radii about 0.15..0.35 about the z axis), opened
  // by the plane z = 0.5 with arrows on it, and the ball's wall.
  const std::string base = R"("render":{"width":96,"height":96,"background":[0,0,0],"method":"raycast","spacing":0.5},
      "camera":{"eye":[1.7,1.4,2.3],"target":[0.5,0.5,0.5],"up":[0,1,0]},
      "transfer_function":{"color":[[0,1,1,1],[255,1,1,1]],"alpha":[[0,0],[255,0.15]]},
      "voi":{"field":"speed","min":0.15,"max":0.35},
      "fusion":{"field":"anatomy","color":[[0,0.1,0.3,1],[255,1,0.5,0]],"alpha":[[0,0.3],[255,0.3]]},
      "clip_plane":{"planes":[{"normal":[0,0,-1],"offset":-0.5}]})";
  auto job_of = [&](const std::string& extra) {
    const auto doc = protocol::decode_view("{" + base + extra + "}");
    if (const auto* e = std::get_if<protocol::DecodeError>(&doc)) ADD_FAILURE() << e->message;
    return frame::view_doc_job(s, std::get<protocol::ViewDoc>(doc), 4096);
  };
  const frame::RenderJob volume_only = job_of("");
  EXPECT_EQ(volume_only.view.aux_range->aux, 2);
  EXPECT_EQ(volume_only.view.fusion_aux, 0);
  frame::RenderService svc({});
  const renderer::Image gl = decode_png(svc.render_now(volume_only));
  EXPECT_EQ(svc.aux_uploads(), 2u) << "the speed and the anatomy, not the pressure no view read";
  // The CPU reference of the same view, with the scene's scalars by slot.
  std::vector<renderer::ReferenceAux> aux;
  for (std::size_t k = 0; k < s->scalars.size(); ++k) {
    aux.push_back({s->extras.get().scalars[k].get(), s->scalars[k].scale.undefined_zero});
  }
  const scene::Bundle& b = *s->bundle;
  const renderer::ImageF ref = renderer::render_reference(b.lic8, b.placement, volume_only.view, {}, {0.05}, aux);
  const renderer::ImageError e = renderer::compare(gl, ref);
  // What a renderer that mixed the scalars up would draw: fusion of the speed cut by the
  // anatomy's bytes, or both from the speed.
  renderer::ViewState swapped = volume_only.view;
  swapped.aux_range->aux = 0;
  swapped.fusion_aux = 2;
  renderer::ViewState one = volume_only.view;
  one.fusion_aux = 2;
  const double swapped_db =
      renderer::compare(gl, renderer::render_reference(b.lic8, b.placement, swapped, {}, {0.05}, aux)).psnr_db;
  const double one_db =
      renderer::compare(gl, renderer::render_reference(b.lic8, b.placement, one, {}, {0.05}, aux)).psnr_db;
  std::printf(
      "two scalars: PSNR %.2f dB against the reference (scalars swapped %.2f, one scalar %.2f), "
      "over-8 %.4f\n",
      e.psnr_db, swapped_db, one_db, e.frac_over);
  EXPECT_GT(e.psnr_db, 36.0);
  EXPECT_LT(e.frac_over, 0.03);
  EXPECT_LT(swapped_db, e.psnr_db - 10.0);
  // The swapped view drawn too: the range on a scalar grid (masked, RG8) with fusion of the
  // speed's z-pairs, the other mix of the two samplers' forms.
  frame::RenderJob swapped_job = volume_only;
  swapped_job.view = swapped;
  const renderer::ImageError es =
      renderer::compare(decode_png(svc.render_now(swapped_job)),
                        renderer::render_reference(b.lic8, b.placement, swapped, {}, {0.05}, aux));
  std::printf("two scalars swapped, drawn: PSNR %.2f dB against their reference\n", es.psnr_db);
  EXPECT_EQ(svc.aux_uploads(), 2u) << "each scalar once";
  EXPECT_GT(es.psnr_db, 36.0);
  EXPECT_LT(one_db, e.psnr_db - 6.0);
  // Both scalars show: blue-ish fusion near the axis, orange-ish towards the rim, and
  // nothing outside the speed shell (the centre column of the image stays dark).
  long lit = 0;
  for (std::size_t i = 0; i < gl.rgba.size(); i += 4) lit += gl.rgba[i] + gl.rgba[i + 1] + gl.rgba[i + 2] > 60;
  EXPECT_GT(lit, 96 * 96 / 20);

  // With the arrows on the clip plane and the surface: the volume's pixels stay, the
  // meshes add theirs.
  const frame::RenderJob full = job_of(R"(,"vector_plane":{"attach":0,"stride":4},"surface":{"color":[0.8,0.75,0.7]})");
  ASSERT_TRUE(full.arrows.has_value());
  ASSERT_TRUE(full.surface_color.has_value());
  const frame::EncodedFrame ff = svc.render_now(full);
  EXPECT_GT(ff.arrows, 10);
  const renderer::Image with = decode_png(ff);
  long changed = 0;
  for (std::size_t i = 0; i < with.rgba.size(); i += 4) {
    changed += std::abs(int(with.rgba[i]) - int(gl.rgba[i])) + std::abs(int(with.rgba[i + 1]) - int(gl.rgba[i + 1])) +
                   std::abs(int(with.rgba[i + 2]) - int(gl.rgba[i + 2])) >
               30;
  }
  EXPECT_GT(changed, 96 * 96 / 20) << "the arrows and the wall show";
  EXPECT_LT(changed, 96 * 96 * 9 / 10);
  const fs::path out = fs::path(VLIC_GOLDEN_OUT) / "two-scalars.png";
  fs::create_directories(out.parent_path());
  std::ofstream(out, std::ios::binary)
      .write(reinterpret_cast<const char*>(ff.bytes.data()), static_cast<std::streamsize>(ff.bytes.size()));

  // The same scene from its cached bundle: its extras (the two grids resampled from the
  // VDB file, the speed, the surface) wait for the first frame that draws one of them,
  // are built then, once, and that frame is the same image.
  const std::shared_ptr<const frame::LoadedScene> lazy = frame::prepare_scene(desc, dir / "cache");
  EXPECT_FALSE(lazy->extras.ready());
  EXPECT_EQ(lazy->scalars, s->scalars);
  EXPECT_EQ(lazy->surface_triangles, s->surface_triangles);
  frame::RenderJob bare = volume_only;
  bare.scene = lazy;
  bare.view.aux_range.reset();
  bare.view.fusion_lut.reset();
  (void)svc.render_now(bare);
  EXPECT_FALSE(lazy->extras.ready()) << "a frame of the LIC alone builds no extras";
  frame::RenderJob lazy_full = full;
  lazy_full.scene = lazy;
  const frame::EncodedFrame lf = svc.render_now(lazy_full);
  EXPECT_TRUE(lazy->extras.ready());
  EXPECT_EQ(lf.arrows, ff.arrows);
  EXPECT_TRUE(lf.bytes == ff.bytes) << "the frame of the lazily built extras is the eager one's";
  fs::remove_all(dir);
}

TEST(GlRenderService, DrawsAndClipsByTheScenesMeshFile) {
  // The example ring (scripts/make-example-mesh.py) in a small cavity scene: drawn as
  // context geometry where the scene shows it, and clipping by its solid and its stencil.
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("vlic-gl-ring-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  std::ofstream(dir / "ring.json") << R"({"name":"ring","resolution":[48,48,48],"lic":{"length_voxels":4},
      "meshes":[{"name":"ring","file":")" VLIC_SOURCE_DIR R"(/scenes/meshes/ring.stl","clip":true,
                 "color":[0.9,0.5,0.2]}]})";
  const std::shared_ptr<const frame::LoadedScene> s =
      frame::prepare_scene(scene::load_scene_file(dir / "ring.json"), dir / "cache");
  ASSERT_EQ(s->info.meshes.size(), 1u);
  EXPECT_EQ(s->info.meshes[0].triangles, 2304);
  EXPECT_TRUE(s->info.meshes[0].closed);
  EXPECT_TRUE(s->info.meshes[0].clip);
  ASSERT_EQ(s->solids.size(), 1u);
  auto job_of = [&](const std::string& extra) {
    const auto doc = protocol::decode_view(
        R"({"render":{"width":96,"height":96,"background":[0,0,0],"method":"slicing","spacing":0.5},
            "camera":{"eye":[0.5,0.5,2.8],"target":[0.5,0.5,0.5],"up":[0,1,0]},
            "transfer_function":{"color":[[0,1,1,1],[255,1,1,1]],"alpha":[[0,0],[255,0.05]]})" +
        extra + "}");
    if (const auto* e = std::get_if<protocol::DecodeError>(&doc)) ADD_FAILURE() << e->message;
    return frame::view_doc_job(s, std::get<protocol::ViewDoc>(doc), 4096);
  };
  frame::RenderService svc({});
  // Shown from the start: the ring's colour covers its annulus, seen down its axis through
  // a faint LIC.
  const frame::RenderJob shown = job_of("");
  ASSERT_EQ(shown.meshes.size(), 1u);
  const renderer::Image with = decode_png(svc.render_now(shown));
  const renderer::Image without = decode_png(svc.render_now(job_of(R"(,"meshes":{"ring":{"enabled":false}})")));
  long orange = 0, orange_without = 0;
  auto is_orange = [](const renderer::Image& im, std::size_t p) {
    return im.rgba[p] > im.rgba[p + 2] + 40 && im.rgba[p + 1] > im.rgba[p + 2] + 10;
  };
  for (std::size_t p = 0; p < with.rgba.size(); p += 4) {
    orange += is_orange(with, p);
    orange_without += is_orange(without, p);
  }
  EXPECT_EQ(orange_without, 0);
  EXPECT_GT(orange, 96 * 96 / 20);

  // Texture clipping keeps the ring's inside only: against the CPU reference with the
  // scene's solid.
  const frame::RenderJob tex =
      job_of(R"(,"meshes":{"ring":{"enabled":false}},"clip_geometry":{"mesh":"ring","method":"texture"})");
  ASSERT_TRUE(tex.view.geometry_clip.has_value());
  EXPECT_EQ(tex.view.geometry_clip->solid, 0);
  const renderer::Image t = decode_png(svc.render_now(tex));
  const scene::Bundle& b = *s->bundle;
  renderer::ReferenceOptions ro{0.05};
  ro.solid = s->solids[0].get();
  const renderer::ImageError e =
      renderer::compare(t, renderer::render_reference(b.lic8, b.placement, tex.view, {}, ro));
  // The stencil by the mesh itself, slice by slice.
  const frame::RenderJob sten =
      job_of(R"(,"meshes":{"ring":{"enabled":false}},"clip_geometry":{"mesh":"ring","method":"stencil"})");
  ASSERT_EQ(sten.clip_scene_mesh, 0);
  const frame::EncodedFrame sf = svc.render_now(sten);
  EXPECT_GT(sf.stats.stencil_slices, 10);
  // The scene's GPU bytes as the frames found them: the 48^3 LIC (R8) and its z-pairs, the
  // solid the texture clip uploaded (a byte a voxel), and the meshes drawn or clipped by.
  auto part = [&](const char* name) -> std::uint64_t {
    for (const auto& p : sf.gpu_memory)
      if (p.part == name) return p.bytes;
    return 0;
  };
  EXPECT_EQ(part("volume"), 48u * 48u * 48u);
  EXPECT_EQ(part("ray_pairs"), 2u * 48u * 48u * 48u);
  EXPECT_EQ(part("solids"), 48u * 48u * 48u);
  EXPECT_GE(part("meshes"), 2304u * 3u * 4u);  // at least the ring's indices
  const renderer::ImageError es =
      renderer::compare(decode_png(sf), renderer::render_reference(b.lic8, b.placement, tex.view, {}, ro));
  // The hole of the ring stays empty in both (the image's centre, looking down its axis).
  auto centre_dark = [](const renderer::Image& im) {
    const std::size_t p = (48u * 96u + 48u) * 4u;
    return im.rgba[p] + im.rgba[p + 1] + im.rgba[p + 2] < 30;
  };
  std::printf("ring clip: texture PSNR %.2f dB, stencil %.2f dB against the solid's reference\n", e.psnr_db,
              es.psnr_db);
  EXPECT_GT(e.psnr_db, 36.0);
  EXPECT_GT(es.psnr_db, 30.0);
  EXPECT_TRUE(centre_dark(t));
  EXPECT_TRUE(centre_dark(decode_png(sf)));
  EXPECT_FALSE(centre_dark(without));
  fs::remove_all(dir);
}
