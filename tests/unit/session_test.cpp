// The session logic against a fake transport, a fake render backend and an injected
// clock: no socket, no GPU, no sleep.
#include "vlic/server/session.h"
#include "vlic/frame/render_pool.h"
#include "vlic/frame/render_queue.h"
#include "vlic/protocol/codec.h"
#include "vlic/scene/field_source.h"
#include "vlic/server/log_text.h"
#include "vlic/server/scene_registry.h"
#include "vlic/server/server.h"

#include <gtest/gtest.h>
#include <spdlog/sinks/ostream_sink.h>
#include <spdlog/spdlog.h>
#include <unistd.h>
#include <glm/geometric.hpp>
#include <glm/trigonometric.hpp>
#include <nlohmann/json.hpp>

#include <atomic>
#include <condition_variable>
#include <deque>
#include <filesystem>
#include <fstream>
#include <functional>
#include <future>
#include <mutex>

using namespace vlic;
using namespace vlic::server;
using namespace vlic::frame;
namespace pr = vlic::protocol;
namespace fs = std::filesystem;

namespace {

class FakeClock final : public Clock {
 public:
  [[nodiscard]] time_point now() const override { return t_; }
  void advance(std::chrono::microseconds d) { t_ += d; }

 private:
  time_point t_{std::chrono::seconds(1000)};
};

// Keeps jobs as RenderService's queue does (one per session, newer supersedes older)
// and renders them only when the test says so.
class FakeBackend final : public RenderBackend {
 public:
  void submit(SessionId s, RenderJob job) override {
    if (auto old = queue.push(s, std::move(job))) {
      old->done(RenderFailure{pr::code::kSuperseded, "a newer render request of this session replaced it"});
    }
  }
  [[nodiscard]] std::vector<protocol::SceneMemory> gpu_memory() const override { return memory; }
  std::vector<protocol::SceneMemory> memory;  // what gpu_memory answers
  void drop(SessionId s) override {
    queue.drop(s);
    ++drops;
  }
  // Renders the next job as a frame of its view's size whose bytes say its width.
  bool render_next() {
    auto j = queue.pop();
    if (!j) return false;
    last_job = j->second;
    EncodedFrame f;
    f.width = j->second.view.width;
    f.height = j->second.view.height;
    f.format = j->second.format;
    f.bytes = {1, 2, 3};
    f.render_ms = 4.0;
    f.encode_ms = 0.5;
    f.still = j->second.still;
    f.gpu_memory = {{"volume", 512}};
    j->second.done(f);
    return true;
  }
  bool fail_next(const std::string& why) {
    auto j = queue.pop();
    if (!j) return false;
    j->second.done(RenderFailure{pr::code::kRenderFailed, why});
    return true;
  }
  RenderQueue<RenderJob> queue;
  RenderJob last_job;
  int drops = 0;
};

// The transport: records what the session sends; posted callbacks run when pumped.
class FakePort final : public SessionPort {
 public:
  struct Sent {
    std::optional<pr::Reply> reply;
    std::optional<pr::FrameHeader> frame;
  };
  void send_text(std::string text, bool /*replaceable*/) override {
    auto d = pr::decode_reply(text);
    ASSERT_TRUE(std::holds_alternative<pr::Reply>(d)) << text;
    sent.push_back({std::get<pr::Reply>(d), std::nullopt});
  }
  void send_binary(std::shared_ptr<std::vector<std::uint8_t>> bytes) override {
    auto d = pr::decode_frame(*bytes);
    ASSERT_TRUE(std::holds_alternative<pr::Frame>(d));
    sent.push_back({std::nullopt, std::get<pr::Frame>(d).header});
  }
  void close(CloseReason why) override { closed = why; }
  [[nodiscard]] bool frames_unwritten() const override { return unwritten; }
  void arm_still_timer(std::chrono::milliseconds d) override { still_armed = d; }
  void cancel_still_timer() override { still_armed.reset(); }
  Poster poster() override {
    return [this](std::function<void(Session&)> fn) {
      std::lock_guard lock(mutex);
      posted.push_back(std::move(fn));
      cv.notify_all();
    };
  }
  // Runs posted callbacks until `done` holds (or fails after 60 s: a bake that hangs).
  void pump_until(Session& s, const std::function<bool()>& done) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (!done()) {
      std::function<void(Session&)> fn;
      {
        std::unique_lock lock(mutex);
        if (!cv.wait_until(lock, deadline, [&] { return !posted.empty(); })) {
          FAIL() << "nothing was posted within 60 s";
        }
        fn = std::move(posted.front());
        posted.pop_front();
      }
      fn(s);
    }
  }
  void pump(Session& s) {
    for (;;) {
      std::function<void(Session&)> fn;
      {
        std::lock_guard lock(mutex);
        if (posted.empty()) return;
        fn = std::move(posted.front());
        posted.pop_front();
      }
      fn(s);
    }
  }
  template <class T>
  const T* reply_body(std::size_t i) const {
    if (i >= sent.size() || !sent[i].reply) return nullptr;
    return std::get_if<T>(&sent[i].reply->body);
  }
  std::string error_code(std::size_t i) const {
    const auto* e = reply_body<pr::ErrorReply>(i);
    return e ? e->code : "";
  }

  std::vector<Sent> sent;
  bool unwritten = false;  // a frame "sent" that the client has not taken yet
  std::optional<CloseReason> closed;
  std::optional<std::chrono::milliseconds> still_armed;
  std::mutex mutex;
  std::condition_variable cv;
  std::deque<std::function<void(Session&)>> posted;
};

std::shared_ptr<const LoadedScene> fake_scene(const std::string& name, int time_volumes = 0) {
  auto s = std::make_shared<LoadedScene>();
  s->name = name;
  s->info.name = name;
  s->info.dims = {8, 8, 8};
  s->info.spacing = {0.125, 0.125, 0.125};  // the unit cube
  s->info.histogram.assign(256, 1);
  s->initial_camera = {{2, 2, 2}, {0.5, 0.5, 0.5}, {0, 1, 0}, 30};
  s->scalars.push_back({"speed", frame::AuxScale{0.0, 2.0, false}, std::vector<std::uint64_t>(256, 1)});
  s->time = {time_volumes, 0.1, 3};
  s->info.time_volumes = time_volumes;
  return s;
}

std::string msg(const pr::RequestBody& b, std::int64_t id) {
  return pr::encode_request({id, b});
}

struct Harness {
  FakeClock clock;
  FakeBackend backend;
  Metrics metrics;
  SessionContext ctx;
  FakePort port;
  std::unique_ptr<Session> session;

  explicit Harness(double rate = 1000.0, SceneRegistry* scenes = nullptr) {
    ctx.options.token = "secret-token-0123";
    ctx.options.max_requests_per_second = rate;
    ctx.options.still_delay = std::chrono::milliseconds(250);
    ctx.render = &backend;
    ctx.scenes = scenes;
    ctx.first_scene = fake_scene("first", 4);
    ctx.clock = &clock;
    ctx.metrics = &metrics;
    session = std::make_unique<Session>(7, ctx, port);
  }
  void hello() {
    session->on_text(msg(pr::Hello{ctx.options.token, "test"}, 1));
    ASSERT_NE(port.reply_body<pr::Welcome>(port.sent.size() - 1), nullptr);
  }
};

}  // namespace

TEST(Session, HelloFirstWithTheRightTokenElseClosed) {
  {
    Harness h;
    h.session->on_text(msg(pr::CameraCmd{}, 3));
    EXPECT_EQ(h.port.error_code(0), pr::code::kNotAuthenticated);
    EXPECT_EQ(h.port.closed, CloseReason::kPolicy);
    h.session->on_text(msg(pr::Hello{h.ctx.options.token, "late"}, 4));  // after the refusal: nothing
    EXPECT_EQ(h.port.sent.size(), 1u);
  }
  {
    Harness h;
    h.session->on_text(msg(pr::Hello{"secret-token-0124", "x"}, 1));
    EXPECT_EQ(h.port.error_code(0), pr::code::kBadToken);
    EXPECT_EQ(h.port.closed, CloseReason::kPolicy);
    EXPECT_FALSE(h.session->authenticated());
  }
  {
    Harness h;
    h.hello();
    const auto* w = h.port.reply_body<pr::Welcome>(0);
    EXPECT_EQ(w->scene, "first");
    EXPECT_EQ(h.port.sent[0].reply->id, 1);
    h.session->on_text(msg(pr::Hello{h.ctx.options.token, "again"}, 2));
    EXPECT_EQ(h.port.error_code(1), pr::code::kBadMessage);
    EXPECT_FALSE(h.port.closed.has_value());
  }
}

TEST(Session, NewerRenderSupersedesTheQueuedOneAndFramesCountUp) {
  Harness h;
  h.hello();
  h.session->on_text(msg(pr::RenderCmd{64, 32, pr::ImageFormat::kPng, 90}, 10));
  h.session->on_text(msg(pr::RenderCmd{80, 40, pr::ImageFormat::kPng, 90}, 11));
  h.session->on_text(msg(pr::RenderCmd{96, 48, pr::ImageFormat::kJpeg, 70}, 12));
  h.port.pump(*h.session);
  ASSERT_EQ(h.port.sent.size(), 3u);
  EXPECT_EQ(h.port.error_code(1), pr::code::kSuperseded);
  EXPECT_EQ(h.port.sent[1].reply->id, 10);
  EXPECT_EQ(h.port.error_code(2), pr::code::kSuperseded);
  EXPECT_EQ(h.port.sent[2].reply->id, 11);
  ASSERT_TRUE(h.backend.render_next());
  EXPECT_FALSE(h.backend.render_next());  // one job left: the newest
  h.port.pump(*h.session);
  ASSERT_EQ(h.port.sent.size(), 4u);
  ASSERT_TRUE(h.port.sent[3].frame);
  EXPECT_EQ(h.port.sent[3].frame->id, 12);
  EXPECT_EQ(h.port.sent[3].frame->seq, 1u);
  EXPECT_EQ(h.port.sent[3].frame->width, 96);
  EXPECT_EQ(h.port.sent[3].frame->format, pr::ImageFormat::kJpeg);
  h.session->on_text(msg(pr::RenderCmd{20, 10, pr::ImageFormat::kPng, 90}, 13));
  h.backend.render_next();
  h.port.pump(*h.session);
  EXPECT_EQ(h.port.sent.back().frame->seq, 2u);
  EXPECT_EQ(h.metrics.frames_sent, 2u);
  EXPECT_EQ(h.metrics.errors_by_code[pr::code::kSuperseded], 2u);
  // A failed render is answered as an error with the request's id.
  h.session->on_text(msg(pr::RenderCmd{}, 14));
  h.backend.fail_next("out of GPU memory");
  h.port.pump(*h.session);
  EXPECT_EQ(h.port.error_code(h.port.sent.size() - 1), pr::code::kRenderFailed);
  EXPECT_EQ(h.port.sent.back().reply->id, 14);
}

// Issue 20, defect 4's aim: a client asking for 1024^2 frames every 50 ms and reading
// none had 13 frames rendered for it before it was dropped, while another client's p99 went
// from 6 to 130 ms. Now no render starts while a frame of the session is unwritten; the
// newest request waits (an older waiting one is superseded) and starts once it is written.
TEST(Session, NoRenderStartsWhileAFrameOfTheSessionIsUnwritten) {
  Harness h;
  h.hello();
  h.session->on_text(msg(pr::RenderCmd{64, 32, pr::ImageFormat::kPng, 90}, 10));
  ASSERT_TRUE(h.backend.render_next());
  h.port.pump(*h.session);
  ASSERT_TRUE(h.port.sent.back().frame);
  h.port.unwritten = true;  // the client does not read it
  h.session->on_text(msg(pr::RenderCmd{80, 40, pr::ImageFormat::kPng, 90}, 11));
  h.session->on_text(msg(pr::RenderCmd{96, 48, pr::ImageFormat::kPng, 90}, 12));
  EXPECT_FALSE(h.backend.render_next()) << "a render started for a client that reads nothing";
  h.port.pump(*h.session);
  EXPECT_EQ(h.port.error_code(h.port.sent.size() - 1), pr::code::kSuperseded);
  EXPECT_EQ(h.port.sent.back().reply->id, 11);
  // The frame is taken: the newest request is drawn, and only it.
  h.port.unwritten = false;
  h.session->on_frames_written();
  ASSERT_TRUE(h.backend.render_next());
  EXPECT_FALSE(h.backend.render_next());
  h.port.pump(*h.session);
  ASSERT_TRUE(h.port.sent.back().frame);
  EXPECT_EQ(h.port.sent.back().frame->id, 12);
  EXPECT_EQ(h.port.sent.back().frame->width, 96);
  h.session->on_frames_written();  // nothing held: nothing starts
  EXPECT_FALSE(h.backend.render_next());
}

// The session limit counts authenticated sessions: it is checked at a right hello.
TEST(Session, HelloBeyondTheSessionLimitIsRefusedAndClosed) {
  Harness h;
  h.ctx.admit = [] { return false; };
  h.session->on_text(msg(pr::Hello{h.ctx.options.token, "test"}, 1));
  EXPECT_EQ(h.port.error_code(0), pr::code::kTooManySessions);
  EXPECT_FALSE(h.session->authenticated());
  EXPECT_EQ(h.port.closed, CloseReason::kGoingAway);
}

// Issue 20, defect 8: a client name with a newline and a terminal escape forged a log line.
TEST(Session, ClientStringsCannotForgeLogLines) {
  std::ostringstream log;
  auto logger = std::make_shared<spdlog::logger>("capture", std::make_shared<spdlog::sinks::ostream_sink_st>(log));
  logger->set_pattern("%v");
  const auto previous = spdlog::default_logger();
  spdlog::set_default_logger(logger);
  Harness h;
  h.session->on_text(msg(pr::Hello{h.ctx.options.token, "cli\n2026-01-01 info session 1: \x1b[31mforged\"\\"}, 1));
  spdlog::set_default_logger(previous);
  const std::string text = log.str();
  EXPECT_NE(text.find(R"(hello from client "cli\x0a2026-01-01 info session 1: \x1b[31mforged\x22\x5c")"),
            std::string::npos)
      << text;
  EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 1) << text;  // one line, its own
  EXPECT_EQ(text.find('\x1b'), std::string::npos);
  EXPECT_EQ(printable(std::string(300, 'a'), 200), std::string(200, 'a') + "...");
}

// The arrows animation needs an arrow plot when it comes, and then sets each job's phase.
TEST(Session, ArrowAnimationNeedsAVectorPlaneAndStepsTheJobsPhase) {
  Harness h;
  h.hello();
  h.session->on_text(msg(pr::AnimationCmd{pr::AnimationMode::kArrows, 1, false, 5}, 2));
  EXPECT_EQ(h.port.error_code(1), pr::code::kBadView);
  pr::VectorPlaneCmd vp;
  vp.phase = 0.5;
  h.session->on_text(msg(vp, 3));
  EXPECT_NE(h.port.reply_body<pr::Ok>(2), nullptr);
  h.session->on_text(msg(pr::AnimationCmd{pr::AnimationMode::kArrows, 3, false, 5}, 4));
  EXPECT_NE(h.port.reply_body<pr::Ok>(3), nullptr);
  h.session->on_text(msg(pr::RenderCmd{64, 32, pr::ImageFormat::kPng, 90}, 5));
  h.backend.render_next();
  ASSERT_TRUE(h.backend.last_job.arrows.has_value());
  EXPECT_DOUBLE_EQ(h.backend.last_job.arrows->phase, 0.75);  // frame 3 of 5: 3 / 4
  EXPECT_FALSE(h.backend.last_job.view.subset_animation.has_value());
  // Removing the arrows the animation animates is refused: every frame would fail.
  h.session->on_text(msg(pr::VectorPlaneCmd{false}, 6));
  EXPECT_EQ(h.port.error_code(h.port.sent.size() - 1), pr::code::kBadView);
  h.session->on_text(msg(pr::AnimationCmd{pr::AnimationMode::kOff, 0, false}, 7));
  EXPECT_NE(h.port.reply_body<pr::Ok>(h.port.sent.size() - 1), nullptr);
  h.session->on_text(msg(pr::VectorPlaneCmd{false}, 8));
  EXPECT_NE(h.port.reply_body<pr::Ok>(h.port.sent.size() - 1), nullptr);
}

TEST(Session, ViewCommandsChangeTheJobAndBadOnesKeepTheLastView) {
  Harness h;
  h.hello();
  pr::CameraCmd cam;
  cam.eye = pr::Vec3{3, 0.5, 0.5};
  h.session->on_text(msg(cam, 2));
  EXPECT_NE(h.port.reply_body<pr::Ok>(1), nullptr);
  pr::CameraCmd bad;
  bad.eye = pr::Vec3{0.5, 0.5, 0.5};  // == target
  h.session->on_text(msg(bad, 3));
  EXPECT_EQ(h.port.error_code(2), pr::code::kBadView);
  EXPECT_EQ(h.session->view().camera.eye, glm::dvec3(3, 0.5, 0.5));
  h.session->on_text(msg(pr::LutShiftCmd{17}, 4));
  h.session->on_text(msg(pr::AnimationCmd{pr::AnimationMode::kLut, 2, false}, 5));
  h.session->on_text(msg(pr::RenderCmd{64, 32, pr::ImageFormat::kPng, 90}, 6));
  h.backend.render_next();
  const RenderJob& j = h.backend.last_job;
  EXPECT_EQ(j.scene->name, "first");
  EXPECT_EQ(j.view.camera.eye, glm::dvec3(3, 0.5, 0.5));
  EXPECT_EQ(j.view.lut_shift, 17);
  ASSERT_TRUE(j.view.subset_animation.has_value());
  // Animation frames beyond what the scene has are refused before any job.
  pr::ClipGeometryCmd clip;
  clip.volume = 9;  // the scene has 4
  h.session->on_text(msg(clip, 7));
  EXPECT_EQ(h.port.error_code(h.port.sent.size() - 1), pr::code::kBadView);
  // A surface the scene lacks.
  h.session->on_text(msg(pr::SurfaceCmd{}, 8));
  EXPECT_EQ(h.port.error_code(h.port.sent.size() - 1), pr::code::kBadView);
}

// camera's reply states the camera; "fit" places it: "box" frames the scene's box along
// the view direction, "scene" returns to the scene's first camera.
TEST(Session, CameraRepliesWithTheCameraAndFitsTheBoxOrTheScene) {
  Harness h;
  auto scene = std::const_pointer_cast<LoadedScene>(h.ctx.first_scene);
  scene->info.origin = {100, 200, -50};
  scene->info.spacing = {2, 2, 2};  // the box [100, 116] x [200, 216] x [-50, -34]
  h.session = std::make_unique<Session>(8, h.ctx, h.port);
  h.hello();
  pr::CameraCmd fit;
  fit.eye = pr::Vec3{0.5, 0.5, 10};  // looking along -z at the unit cube
  fit.target = pr::Vec3{0.5, 0.5, 0.5};
  fit.fit = pr::CameraFit::kBox;
  h.session->on_text(msg(fit, 2));
  const auto* ok = h.port.reply_body<pr::Ok>(1);
  ASSERT_NE(ok, nullptr);
  ASSERT_TRUE(ok->camera.has_value());
  EXPECT_EQ(ok->camera->target, (pr::Vec3{108, 208, -42}));
  const double d = std::sqrt(3.0 * 16 * 16) / 2 / std::sin(glm::radians(15.0));  // fov 30
  EXPECT_NEAR(ok->camera->eye[2], -42 + d, 1e-9);
  EXPECT_NEAR(ok->camera->eye[0], 108, 1e-9);
  EXPECT_EQ(h.session->view().camera.target, glm::dvec3(108, 208, -42));
  // A plain camera message is answered with the merged camera too.
  pr::CameraCmd zoom;
  zoom.fov_deg = 20;
  h.session->on_text(msg(zoom, 3));
  ok = h.port.reply_body<pr::Ok>(2);
  ASSERT_NE(ok, nullptr);
  EXPECT_EQ(ok->camera->fov_deg, 20);
  EXPECT_EQ(ok->camera->target, (pr::Vec3{108, 208, -42}));
  // Back to the scene's own camera; other fields of the message apply on top.
  pr::CameraCmd reset;
  reset.fit = pr::CameraFit::kScene;
  reset.fov_deg = 40;
  h.session->on_text(msg(reset, 4));
  ok = h.port.reply_body<pr::Ok>(3);
  ASSERT_NE(ok, nullptr);
  EXPECT_EQ(ok->camera->eye, (pr::Vec3{2, 2, 2}));
  EXPECT_EQ(ok->camera->fov_deg, 40);
}

// Cameras the codec accepts but whose frames could never render (issue 20, defect 5) are
// refused when they are set, naming the field; the session keeps its last good view and
// its next frame renders.
TEST(Session, CamerasThatCannotResolveTheVolumeAreRefusedWhenSet) {
  Harness h;
  h.hello();
  const glm::dvec3 good = h.session->view().camera.eye;
  struct Case {
    pr::CameraCmd cmd;
    const char* field;
  };
  std::vector<Case> cases(4);
  cases[0].cmd.fov_deg = 1e-10;
  cases[0].field = "camera.fov_deg";
  cases[1].cmd.orthographic = true;
  cases[1].cmd.ortho_height = 1e-9;
  cases[1].field = "camera.ortho_height";
  cases[2].cmd.eye = pr::Vec3{1e300, 0, 0};
  cases[2].field = "camera.eye";
  cases[3].cmd.orthographic = true;
  cases[3].cmd.ortho_height = 1e9;
  cases[3].field = "camera.ortho_height";
  std::int64_t id = 2;
  for (const auto& c : cases) {
    h.session->on_text(msg(c.cmd, id));
    ASSERT_EQ(h.port.error_code(h.port.sent.size() - 1), pr::code::kBadView) << c.field;
    const auto* e = h.port.reply_body<pr::ErrorReply>(h.port.sent.size() - 1);
    EXPECT_EQ(e->message.rfind(c.field, 0), 0u) << e->message;
    EXPECT_EQ(h.session->view().camera.eye, good);
    EXPECT_EQ(h.session->view().camera.projection, vlic::renderer::Projection::kPerspective);
    ++id;
  }
  // The smallest field of view allowed still frames a finite, invertible projection.
  pr::CameraCmd narrow;
  narrow.fov_deg = 1e-3;
  h.session->on_text(msg(narrow, id++));
  EXPECT_NE(h.port.reply_body<pr::Ok>(h.port.sent.size() - 1), nullptr);
  h.session->on_text(msg(pr::RenderCmd{64, 32, pr::ImageFormat::kPng, 90}, id++));
  h.backend.render_next();
  EXPECT_EQ(h.backend.last_job.view.camera.fov_deg, 1e-3);
}

// A scene file without a view frames its box (world units, far from the unit cube).
TEST(SceneRegistry, InitialCameraFramesTheBoxWithoutAView) {
  const std::pair<glm::dvec3, glm::dvec3> box{{-10, -10, -5}, {10, 10, 9}};
  vlic::scene::ViewDesc v;  // nothing given
  const auto c = initial_camera(v, box);
  EXPECT_EQ(c.target, glm::dvec3(0, 0, 2));
  EXPECT_NEAR(glm::length(c.eye - c.target), 0.5 * glm::length(box.second - box.first) / std::sin(glm::radians(15.0)),
              1e-9);
  v.target = {1, 2, 3};
  v.target_given = true;
  const auto t = initial_camera(v, box);
  EXPECT_EQ(t.target, glm::dvec3(1, 2, 3));
  // Along the default view's direction, whatever the target.
  const vlic::scene::ViewDesc standard;
  EXPECT_NEAR(glm::dot(glm::normalize(t.eye - t.target), glm::normalize(standard.eye - standard.target)), 1.0, 1e-12);
  v = {};
  v.eye = {0, 0, 50};
  v.eye_given = true;
  const auto e = initial_camera(v, box);
  EXPECT_EQ(e.eye, glm::dvec3(0, 0, 50));
  EXPECT_EQ(e.target, glm::dvec3(0, 0, 2));  // the box's centre
  v.target_given = true;                     // both given: the file's view as it is
  EXPECT_EQ(initial_camera(v, box).target, glm::dvec3(0.5, 0.5, 0.5));
}

TEST(Session, ClipByOneSurfaceJoinedWithTheBox) {
  Harness h;  // the fake scene has 4 time volumes
  h.hello();
  pr::ClipGeometryCmd c;
  c.method = pr::ClipMethod::kStencil;
  c.join_box = true;
  c.volume = 4;  // the last surface: allowed with join box
  h.session->on_text(msg(c, 2));
  EXPECT_NE(h.port.reply_body<pr::Ok>(1), nullptr);
  pr::RenderCmd r{64, 32, pr::ImageFormat::kPng, 90};
  r.method = pr::RenderMethod::kSlicing;
  h.session->on_text(msg(r, 3));
  ASSERT_TRUE(h.backend.render_next());
  ASSERT_TRUE(h.backend.last_job.clip_volume);
  EXPECT_TRUE(h.backend.last_job.clip_volume->box);
  EXPECT_EQ(h.backend.last_job.clip_volume->first, 4);
  // Animation steps the surface through 0..4.
  h.session->on_text(msg(pr::AnimationCmd{pr::AnimationMode::kClip, 7, false}, 4));
  h.session->on_text(msg(r, 5));
  ASSERT_TRUE(h.backend.render_next());
  EXPECT_EQ(h.backend.last_job.clip_volume->first, 7 % 5);
  c.volume = 5;
  h.session->on_text(msg(pr::AnimationCmd{pr::AnimationMode::kOff, 0, false}, 6));
  h.session->on_text(msg(c, 7));
  EXPECT_EQ(h.port.error_code(h.port.sent.size() - 1), pr::code::kBadView);
  c.volume = 1;
  c.method = pr::ClipMethod::kTexture;
  h.session->on_text(msg(c, 8));
  EXPECT_EQ(h.port.error_code(h.port.sent.size() - 1), pr::code::kBadView);
  EXPECT_NE(h.port.reply_body<pr::ErrorReply>(h.port.sent.size() - 1)->message.find("stencil"), std::string::npos);
}

TEST(Session, TimeGeometryIsCheckedAgainstTheSceneAndStepsWithTheSurfacesAnimation) {
  Harness h;  // the fake scene has 4 time volumes
  h.hello();
  pr::TimeGeometryCmd g;
  g.surfaces = {0, 3};
  g.opacity = 0.5;
  h.session->on_text(msg(g, 2));
  EXPECT_NE(h.port.reply_body<pr::Ok>(1), nullptr);
  const pr::RenderCmd r{64, 32, pr::ImageFormat::kPng, 90};
  h.session->on_text(msg(r, 3));
  ASSERT_TRUE(h.backend.render_next());
  ASSERT_TRUE(h.backend.last_job.time_geometry);
  EXPECT_EQ(h.backend.last_job.time_geometry->surfaces, (std::vector<int>{0, 3}));
  EXPECT_EQ(h.backend.last_job.time_geometry->opacity, 0.5f);
  EXPECT_FALSE(h.backend.last_job.time_geometry->color);
  // The surfaces animation shows one surface at a time, frame mod 5, with g's opacity.
  h.session->on_text(msg(pr::AnimationCmd{pr::AnimationMode::kSurfaces, 7, false}, 4));
  EXPECT_NE(h.port.reply_body<pr::Ok>(h.port.sent.size() - 1), nullptr);
  h.session->on_text(msg(r, 5));
  ASSERT_TRUE(h.backend.render_next());
  EXPECT_EQ(h.backend.last_job.time_geometry->surfaces, (std::vector<int>{2}));
  EXPECT_EQ(h.backend.last_job.time_geometry->opacity, 0.5f);
  // A surface or volume the scene lacks is refused, and the state stays.
  pr::TimeGeometryCmd past;
  past.surfaces = {5};
  h.session->on_text(msg(past, 6));
  EXPECT_EQ(h.port.error_code(h.port.sent.size() - 1), pr::code::kBadView);
  EXPECT_NE(h.port.reply_body<pr::ErrorReply>(h.port.sent.size() - 1)->message.find("surfaces[0]"), std::string::npos);
  pr::TimeGeometryCmd vol;
  vol.show_volume = true;
  vol.volume = 3;
  vol.width = 2;
  h.session->on_text(msg(vol, 7));
  EXPECT_EQ(h.port.error_code(h.port.sent.size() - 1), pr::code::kBadView);
  vol.volume = 2;
  h.session->on_text(msg(vol, 8));
  EXPECT_NE(h.port.reply_body<pr::Ok>(h.port.sent.size() - 1), nullptr);
  h.session->on_text(msg(pr::AnimationCmd{pr::AnimationMode::kOff, 0, false}, 9));
  h.session->on_text(msg(r, 10));
  ASSERT_TRUE(h.backend.render_next());
  ASSERT_TRUE(h.backend.last_job.time_geometry);
  ASSERT_TRUE(h.backend.last_job.time_geometry->volume);
  EXPECT_EQ(*h.backend.last_job.time_geometry->volume, (frame::ClipVolumeKey{2, 2, false}));
  // Translucent with stencil clipping is refused, either way round.
  vol.opacity = 0.5;
  h.session->on_text(msg(vol, 20));
  EXPECT_NE(h.port.reply_body<pr::Ok>(h.port.sent.size() - 1), nullptr);
  pr::ClipGeometryCmd stencil;
  stencil.method = pr::ClipMethod::kStencil;
  h.session->on_text(msg(stencil, 21));
  EXPECT_EQ(h.port.error_code(h.port.sent.size() - 1), pr::code::kBadView);
  EXPECT_NE(h.port.reply_body<pr::ErrorReply>(h.port.sent.size() - 1)->message.find("time_geometry.opacity"),
            std::string::npos);
  vol.opacity = 1.0;
  h.session->on_text(msg(vol, 22));
  h.session->on_text(msg(stencil, 23));
  EXPECT_NE(h.port.reply_body<pr::Ok>(h.port.sent.size() - 1), nullptr);
  vol.opacity = 0.5;
  h.session->on_text(msg(vol, 24));
  EXPECT_EQ(h.port.error_code(h.port.sent.size() - 1), pr::code::kBadView);
  h.session->on_text(msg(pr::ClipGeometryCmd{false}, 25));
  // Off again.
  h.session->on_text(msg(pr::TimeGeometryCmd{false}, 11));
  h.session->on_text(msg(r, 12));
  ASSERT_TRUE(h.backend.render_next());
  EXPECT_FALSE(h.backend.last_job.time_geometry);
}

TEST(Session, StillFrameFollowsInteractiveFramesOnlyAfterThePause) {
  Harness h;
  h.hello();
  pr::RenderCmd inter{640, 400, pr::ImageFormat::kJpeg, 60};
  inter.reduction = 4;
  h.session->on_text(msg(inter, 20));
  // The pause counts from the interactive frame's delivery, not from the request: a slow
  // frame must not be replaced by its own still frame.
  EXPECT_FALSE(h.port.still_armed.has_value());
  h.backend.render_next();
  EXPECT_EQ(h.backend.last_job.view.width, 160);
  EXPECT_EQ(h.backend.last_job.view.height, 100);
  EXPECT_FALSE(h.backend.last_job.still);
  h.port.pump(*h.session);
  EXPECT_EQ(h.port.still_armed, std::chrono::milliseconds(250));
  // A newer request before the pause ends cancels it; its own frame arms it again.
  h.session->on_text(msg(inter, 21));
  EXPECT_FALSE(h.port.still_armed.has_value());
  h.backend.render_next();
  h.port.pump(*h.session);
  EXPECT_TRUE(h.port.still_armed.has_value());
  // A full-size request cancels it.
  h.session->on_text(msg(pr::RenderCmd{640, 400, pr::ImageFormat::kPng, 90}, 22));
  EXPECT_FALSE(h.port.still_armed.has_value());
  h.session->on_still_timer();  // a timer that fired anyway sends nothing
  h.backend.render_next();
  EXPECT_FALSE(h.backend.render_next());
  // Interactive again, then the pause: the still frame at full size, quality >= 95.
  h.session->on_text(msg(inter, 23));
  h.backend.render_next();
  h.port.pump(*h.session);
  h.session->on_still_timer();
  ASSERT_TRUE(h.backend.render_next());
  EXPECT_TRUE(h.backend.last_job.still);
  EXPECT_EQ(h.backend.last_job.view.width, 640);
  EXPECT_EQ(h.backend.last_job.quality, 95);
  h.port.pump(*h.session);
  const auto& last = h.port.sent.back();
  ASSERT_TRUE(last.frame);
  EXPECT_TRUE(last.frame->still);
  EXPECT_EQ(last.frame->id, 23);
  EXPECT_EQ(last.frame->width, 640);
  h.session->on_still_timer();  // only once
  EXPECT_FALSE(h.backend.render_next());

  // A still frame that does not come (a newer request supersedes it in the queue) is no
  // second reply to its request.
  h.session->on_text(msg(inter, 30));
  h.backend.render_next();
  h.port.pump(*h.session);
  h.session->on_still_timer();  // the still job of 30 is queued ...
  const std::size_t before = h.port.sent.size();
  h.session->on_text(msg(pr::RenderCmd{64, 32, pr::ImageFormat::kPng, 90}, 31));  // ... and replaced
  h.backend.render_next();
  h.port.pump(*h.session);
  ASSERT_EQ(h.port.sent.size(), before + 1);
  ASSERT_TRUE(h.port.sent.back().frame);
  EXPECT_EQ(h.port.sent.back().frame->id, 31);
}

TEST(Session, RequestRateIsLimitedPerSessionByTheClock) {
  Harness h(/*rate=*/5.0);
  h.hello();  // hello is not counted
  for (int i = 0; i < 5; ++i) h.session->on_text(msg(pr::LutShiftCmd{i}, 100 + i));
  for (int i = 1; i <= 5; ++i) EXPECT_NE(h.port.reply_body<pr::Ok>(i), nullptr) << i;
  h.session->on_text(msg(pr::LutShiftCmd{9}, 200));
  EXPECT_EQ(h.port.error_code(6), pr::code::kRateLimited);
  EXPECT_EQ(h.port.sent[6].reply->id, 200);
  EXPECT_EQ(h.port.reply_body<pr::ErrorReply>(6)->message,
            "lut_shift: refused: this session sent more than 5 requests per second; slow down");
  EXPECT_EQ(h.session->view().lut_shift, 4);  // the refused one changed nothing
  h.clock.advance(std::chrono::milliseconds(199));
  h.session->on_text(msg(pr::LutShiftCmd{10}, 201));
  EXPECT_EQ(h.port.error_code(7), pr::code::kRateLimited);
  h.clock.advance(std::chrono::milliseconds(2));  // 201 ms: one token back
  h.session->on_text(msg(pr::LutShiftCmd{11}, 202));
  EXPECT_NE(h.port.reply_body<pr::Ok>(8), nullptr);
  EXPECT_FALSE(h.port.closed.has_value());  // refused, never closed
  // Malformed messages and binary ones count too.
  h.clock.advance(std::chrono::seconds(100));
  for (int i = 0; i < 5; ++i) h.session->on_text("{not json");
  h.session->on_binary();
  EXPECT_EQ(h.port.error_code(h.port.sent.size() - 1), pr::code::kRateLimited);
  h.session->on_text(msg(pr::LutShiftCmd{1}, 203));
  EXPECT_EQ(h.port.error_code(h.port.sent.size() - 1), pr::code::kRateLimited);
  // A long pause refills only up to the burst.
  h.clock.advance(std::chrono::seconds(100));
  int ok = 0;
  for (int i = 0; i < 8; ++i) {
    h.session->on_text(msg(pr::LutShiftCmd{i}, 300 + i));
    ok += h.port.reply_body<pr::Ok>(h.port.sent.size() - 1) != nullptr;
  }
  EXPECT_EQ(ok, 5);
}

TEST(Session, ByeEndsTheSessionAndNoFrameFollows) {
  Harness h;
  h.hello();
  h.session->on_text(msg(pr::RenderCmd{}, 5));
  h.session->on_text(msg(pr::ByeCmd{}, 6));
  EXPECT_NE(h.port.reply_body<pr::Bye>(1), nullptr);
  EXPECT_EQ(h.port.closed, CloseReason::kNormal);
  h.backend.render_next();
  h.port.pump(*h.session);
  EXPECT_EQ(h.port.sent.size(), 2u);  // the frame of request 5 is not sent
  h.session.reset();
  EXPECT_EQ(h.backend.drops, 1);  // a session that goes drops its pending job
}

TEST(Session, ShutdownSaysByeOnlyToAuthenticatedSessions) {
  Harness a;
  a.hello();
  a.session->shut_down();
  EXPECT_EQ(a.port.reply_body<pr::Bye>(1)->reason, "shutdown");
  EXPECT_EQ(a.port.closed, CloseReason::kGoingAway);
  Harness b;
  b.session->shut_down();
  EXPECT_TRUE(b.port.sent.empty());
  EXPECT_EQ(b.port.closed, CloseReason::kGoingAway);
}

TEST(Session, WithoutARegistryOnlyTheFirstSceneIsListedAndLoaded) {
  Harness h;
  h.hello();
  h.session->on_text(msg(pr::SceneListCmd{}, 2));
  const auto* l = h.port.reply_body<pr::SceneList>(1);
  ASSERT_NE(l, nullptr);
  ASSERT_EQ(l->scenes.size(), 1u);
  EXPECT_EQ(l->scenes[0], (pr::SceneEntry{"first", true, true}));
  EXPECT_EQ(l->current, "first");
  h.session->on_text(msg(pr::LoadSceneCmd{"other"}, 3));
  EXPECT_EQ(h.port.error_code(2), pr::code::kUnknownScene);
}

// ---- scenes by name, with real (tiny) bakes -------------------------------------------

namespace {

struct ScenesDir {
  fs::path dir = fs::temp_directory_path() / ("vlic-registry-" + std::to_string(::getpid()));
  ScenesDir() {
    fs::remove_all(dir);
    fs::create_directories(dir / "scenes");
    std::ofstream(dir / "scenes" / "small.json")
        << R"({"name":"small","resolution":[12,12,12],"lic":{"length_voxels":2,"step_voxels":0.5}})";
    std::ofstream(dir / "scenes" / "other.json")
        << R"({"name":"other","field":{"name":"rotation"},"resolution":[10,12,14],"lic":{"length_voxels":2}})";
    std::ofstream(dir / "scenes" / "broken.json") << R"({"name":"broken","resolution":[0,12,12]})";
    std::ofstream(dir / "scenes" / "not a name.json") << "{}";
    std::ofstream(dir / "scenes" / "notes.txt") << "not a scene";
  }
  ~ScenesDir() { fs::remove_all(dir); }
};

}  // namespace

TEST(SceneRegistry, AFreshBakeHandsItsFieldOverAndACachedLoadSamplesTheSame) {
  ScenesDir d;
  const scene::SceneDesc desc = scene::load_scene_file(d.dir / "scenes" / "other.json");
  bool baked = false;
  const auto fresh = prepare_scene(desc, d.dir / "cache", {}, &baked);
  ASSERT_TRUE(baked);
  const auto cached = prepare_scene(desc, d.dir / "cache", {}, &baked);
  ASSERT_FALSE(baked);
  const flow::VectorVolume field = scene::load_field(desc).field;
  // The bake built its extras from its own field; the cached load's wait for a session
  // (its extras note tells the scene_info what they give), with the same scene_info.
  EXPECT_TRUE(fresh->extras.ready());
  EXPECT_FALSE(cached->extras.ready());
  auto info_of = [](const frame::LoadedScene& s) {
    protocol::SceneInfo i = s.info;
    i.host_memory.clear();  // as of each load: the fresh one holds its extras
    return i;
  };
  EXPECT_EQ(info_of(*cached), info_of(*fresh));
  EXPECT_FALSE(cached->has_surface());  // the rotation has no still voxels
  auto parts = [](const frame::LoadedScene& s) {
    std::vector<std::string> out;
    for (const auto& p : frame::host_memory(s)) out.push_back(p.part);
    return out;
  };
  // Neither keeps the float LIC: serving reads its 8-bit form.
  EXPECT_EQ(parts(*cached), (std::vector<std::string>{"lic8"}));
  EXPECT_EQ(parts(*fresh), (std::vector<std::string>{"lic8", "field", "scalars"}));
  EXPECT_TRUE(*fresh->extras.get().field == field);  // the bake's own field, not an empty hand-over
  EXPECT_TRUE(*cached->extras.get().field == field);
  EXPECT_TRUE(cached->extras.ready());
  EXPECT_EQ(parts(*cached), parts(*fresh));
  ASSERT_EQ(fresh->scalars.size(), 1u);
  ASSERT_EQ(cached->scalars.size(), 1u);
  EXPECT_EQ(fresh->scalars[0], cached->scalars[0]);
  EXPECT_TRUE(*fresh->extras.get().scalars[0] == *cached->extras.get().scalars[0]);
  EXPECT_GT(fresh->scalars[0].scale.hi, 0.0);
  ASSERT_TRUE(fresh->info.scalar.has_value());
  EXPECT_EQ(fresh->info.scalar->name, "speed");
  EXPECT_DOUBLE_EQ(fresh->info.scalar->max, fresh->scalars[0].scale.hi);
  ASSERT_EQ(fresh->info.scalars.size(), 1u);
  EXPECT_EQ(fresh->info.scalars[0].histogram, fresh->scalars[0].histogram);
  std::uint64_t voxels = 0;
  for (const std::uint64_t b : fresh->info.scalars[0].histogram) voxels += b;
  EXPECT_EQ(voxels, fresh->extras.get().scalars[0]->size());
}

TEST(SceneRegistry, ABadOrWrongExtrasNoteIsNotTrusted) {
  ScenesDir d;
  const scene::SceneDesc desc = scene::load_scene_file(d.dir / "scenes" / "other.json");
  const auto fresh = prepare_scene(desc, d.dir / "cache");
  const fs::path note = frame::extras_note_path(d.dir / "cache", desc);
  ASSERT_TRUE(fs::exists(note));
  auto text = [&] {
    std::ifstream in(note);
    return std::string((std::istreambuf_iterator<char>(in)), {});
  };
  const std::string good = text();
  // A torn note: the load builds the extras at once and writes the note again.
  std::ofstream(note, std::ios::trunc) << good.substr(0, good.size() / 2);
  auto s = prepare_scene(desc, d.dir / "cache");
  EXPECT_TRUE(s->extras.ready());
  EXPECT_EQ(text(), good);
  EXPECT_FALSE(prepare_scene(desc, d.dir / "cache")->extras.ready());
  // A note for other scalar grids, and one too large to be a note: not used either.
  auto j = nlohmann::json::parse(good);
  j["scalar_grids"] = {"T"};
  std::ofstream(note, std::ios::trunc) << j.dump();
  EXPECT_TRUE(prepare_scene(desc, d.dir / "cache")->extras.ready());
  std::ofstream(note, std::ios::trunc) << std::string(2 << 20, ' ');
  EXPECT_TRUE(prepare_scene(desc, d.dir / "cache")->extras.ready());
  // A note that tells another range than the field gives: the load trusts it, but the
  // build refuses, removes the note, and the next load builds at once.
  j = nlohmann::json::parse(good);
  j["scalars"][0]["hi"] = j["scalars"][0]["hi"].get<double>() * 2.0;
  std::ofstream(note, std::ios::trunc) << j.dump();
  s = prepare_scene(desc, d.dir / "cache");
  ASSERT_FALSE(s->extras.ready());
  EXPECT_DOUBLE_EQ(s->scalars[0].scale.hi, 2.0 * fresh->scalars[0].scale.hi);
  try {
    (void)s->extras.get();
    ADD_FAILURE() << "built against a wrong note";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("differ from its extras note: load the scene again"), std::string::npos)
        << e.what();
  }
  EXPECT_FALSE(s->extras.ready());
  EXPECT_FALSE(fs::exists(note));
  // Not built again for every frame that asks: the same refusal at once.
  EXPECT_THROW((void)s->extras.get(), std::runtime_error);
  s = prepare_scene(desc, d.dir / "cache");
  EXPECT_TRUE(s->extras.ready());
  EXPECT_EQ(s->scalars, fresh->scalars);

  // The registry does not hand out a scene whose extras failed: the next load prepares it
  // again (the note gone, with its extras built at once).
  std::ofstream(note, std::ios::trunc) << j.dump();  // the wrong range again
  SceneRegistry reg(d.dir / "scenes", d.dir / "cache");
  const auto first = reg.load_now("other");
  ASSERT_FALSE(first->extras.ready());
  EXPECT_THROW((void)first->extras.get(), std::runtime_error);
  EXPECT_TRUE(first->extras.failed());
  const auto again = reg.load_now("other");
  EXPECT_NE(again, first);
  EXPECT_TRUE(again->extras.ready());
  EXPECT_FALSE(again->extras.failed());
  EXPECT_EQ(again->scalars, fresh->scalars);
  EXPECT_EQ(reg.load_now("other"), again);  // and kept, as any loaded scene
}

TEST(SceneRegistry, TheScenesViewPresetIsTheFirstTableAndAnUnknownOneIsRefusedBeforeTheBake) {
  ScenesDir d;
  scene::SceneDesc desc = scene::load_scene_file(d.dir / "scenes" / "small.json");
  const auto plain = prepare_scene(desc, d.dir / "cache");
  EXPECT_EQ(plain->initial_lut, renderer::ViewState{}.lut);
  desc.view.preset = "semi-transparent";
  const auto semi = prepare_scene(desc, d.dir / "cache");
  EXPECT_EQ(semi->initial_lut, renderer::make_lut(renderer::preset_transfer_function(
                                   renderer::TfPreset::kSemiTransparent, semi->bundle->histogram)));
  EXPECT_NE(semi->initial_lut, plain->initial_lut);
  desc.view.preset = "glowing";
  desc.name = "never-baked";
  try {
    (void)prepare_scene(desc, d.dir / "cache");
    ADD_FAILURE() << "an unknown preset was taken";
  } catch (const scene::SceneError& e) {
    EXPECT_STREQ(e.what(), "scene never-baked: view.preset: unknown preset \"glowing\" (opaque or semi-transparent)");
  }
  EXPECT_FALSE(fs::exists(scene::bundle_dir(d.dir / "cache", desc)));  // nothing baked for it
  // A session starts with the scene's table.
  Harness h;
  auto with_table = std::make_shared<LoadedScene>(*fake_scene("table", 4));
  with_table->initial_lut = semi->initial_lut;
  h.ctx.first_scene = with_table;
  Session s(8, h.ctx, h.port);
  s.on_text(msg(pr::Hello{h.ctx.options.token, "test"}, 1));
  s.on_text(msg(pr::RenderCmd{64, 32, pr::ImageFormat::kPng, 90}, 2));
  ASSERT_TRUE(h.backend.render_next());
  EXPECT_EQ(h.backend.last_job.view.lut, semi->initial_lut);
}

TEST(SceneRegistry, ListsScenesByNameAndBakesOnceForTwoLoads) {
  ScenesDir d;
  SceneRegistry reg(d.dir / "scenes", d.dir / "cache", 1);
  auto names = reg.list();
  ASSERT_EQ(names.size(), 2u);  // broken does not parse; "not a name" and notes.txt are no scene names
  EXPECT_EQ(names[0], (pr::SceneEntry{"other", false, false}));
  EXPECT_EQ(names[1], (pr::SceneEntry{"small", false, false}));

  std::mutex m;
  std::condition_variable cv;
  std::vector<std::shared_ptr<const LoadedScene>> got;
  std::vector<std::string> stages;
  auto progress = [&](const std::string& stage, double f) {
    std::lock_guard lock(m);
    EXPECT_GE(f, 0.0);
    EXPECT_LE(f, 1.0);
    if (stages.empty() || stages.back() != stage) stages.push_back(stage);
  };
  auto done = [&](std::shared_ptr<const LoadedScene> s, const std::string& code, const std::string& message) {
    std::lock_guard lock(m);
    EXPECT_TRUE(s) << code << ": " << message;
    got.push_back(std::move(s));
    cv.notify_all();
  };
  reg.load("small", progress, done);
  reg.load("small", nullptr, done);
  {
    std::unique_lock lock(m);
    ASSERT_TRUE(cv.wait_for(lock, std::chrono::seconds(60), [&] { return got.size() == 2; }));
  }
  ASSERT_TRUE(got[0] && got[1]);
  EXPECT_EQ(got[0], got[1]);  // one bake, one scene for both
  EXPECT_EQ(got[0]->info.dims, (std::array<int, 3>{12, 12, 12}));
  EXPECT_EQ(got[0]->name, "small");
  EXPECT_NE(std::find(stages.begin(), stages.end(), "lic"), stages.end());
  names = reg.list();
  EXPECT_EQ(names[1], (pr::SceneEntry{"small", true, true}));
  // Loaded: answered at once, on the calling thread.
  bool now = false;
  reg.load("small", nullptr,
           [&](std::shared_ptr<const LoadedScene> s, const std::string&, const std::string&) { now = s == got[0]; });
  EXPECT_TRUE(now);

  // A scene nobody holds stays only while it is among the `keep_loaded` most recent.
  std::weak_ptr<const LoadedScene> weak = got[0];
  got.clear();
  auto other = reg.load_now("other");
  EXPECT_EQ(other->info.dims, (std::array<int, 3>{10, 12, 14}));
  EXPECT_TRUE(weak.expired());
  EXPECT_EQ(reg.list()[1], (pr::SceneEntry{"small", true, false}));
}

TEST(SceneRegistry, UnknownAndBrokenScenesAreAnsweredWithCodes) {
  ScenesDir d;
  SceneRegistry reg(d.dir / "scenes", d.dir / "cache");
  // Answered from the lister thread: the caller's thread reads no scene file.
  auto answer = [&](const std::string& name) {
    auto p = std::make_shared<std::promise<std::pair<std::string, std::string>>>();
    auto f = p->get_future();
    reg.load(name, nullptr, [p](std::shared_ptr<const LoadedScene> s, const std::string& c, const std::string& m) {
      EXPECT_FALSE(s);
      p->set_value({c, m});
    });
    EXPECT_EQ(f.wait_for(std::chrono::seconds(30)), std::future_status::ready);
    return f.get();
  };
  auto [code, message] = answer("missing");
  EXPECT_EQ(code, pr::code::kUnknownScene);
  EXPECT_NE(message.find("it has broken, other, small"), std::string::npos) << message;
  EXPECT_EQ(answer("../scenes/small").first, pr::code::kUnknownScene);
  std::tie(code, message) = answer("broken");
  EXPECT_EQ(code, pr::code::kBakeFailed);
  EXPECT_NE(message.find("resolution"), std::string::npos) << message;
}

TEST(Session, LoadSceneStreamsProgressThenSwitchesTheSessionsScene) {
  ScenesDir d;
  SceneRegistry reg(d.dir / "scenes", d.dir / "cache");
  Harness h(1000.0, &reg);
  h.hello();
  h.session->on_text(msg(pr::LutShiftCmd{5}, 2));
  h.session->on_text(msg(pr::LoadSceneCmd{"small"}, 3));
  h.session->on_text(msg(pr::LoadSceneCmd{"other"}, 4));  // one load at a time per session
  EXPECT_EQ(h.port.error_code(2), pr::code::kBusy);
  h.port.pump_until(*h.session, [&] { return h.port.reply_body<pr::SceneInfo>(h.port.sent.size() - 1) != nullptr; });
  const auto* si = h.port.reply_body<pr::SceneInfo>(h.port.sent.size() - 1);
  EXPECT_EQ(si->name, "small");
  EXPECT_EQ(h.port.sent.back().reply->id, 3);
  int progress = 0;
  for (std::size_t i = 3; i + 1 < h.port.sent.size(); ++i) {
    const auto* p = h.port.reply_body<pr::Progress>(i);
    ASSERT_NE(p, nullptr) << i;
    EXPECT_EQ(h.port.sent[i].reply->id, 3);
    ++progress;
  }
  EXPECT_GE(progress, 3);  // at least the start and end of a stage and more
  EXPECT_EQ(h.session->scene_name(), "small");
  EXPECT_EQ(h.session->view().lut_shift, 0);  // the view starts again from the scene's
  h.session->on_text(msg(pr::RenderCmd{32, 16, pr::ImageFormat::kPng, 90}, 5));
  h.backend.render_next();
  EXPECT_EQ(h.backend.last_job.scene->name, "small");
  EXPECT_EQ(h.backend.last_job.scene->bundle->lic8.dims().x, 12);
  // Lists and unknown names are answered from the registry's lister thread, through the
  // poster, as every load is.
  h.session->on_text(msg(pr::SceneListCmd{}, 6));
  h.port.pump_until(*h.session, [&] { return h.port.reply_body<pr::SceneList>(h.port.sent.size() - 1) != nullptr; });
  const auto* l = h.port.reply_body<pr::SceneList>(h.port.sent.size() - 1);
  EXPECT_EQ(l->current, "small");
  EXPECT_EQ(h.port.sent.back().reply->id, 6);
  h.session->on_text(msg(pr::LoadSceneCmd{"nope"}, 7));
  h.port.pump_until(*h.session, [&] { return !h.port.error_code(h.port.sent.size() - 1).empty(); });
  EXPECT_EQ(h.port.error_code(h.port.sent.size() - 1), pr::code::kUnknownScene);
  EXPECT_EQ(h.session->scene_name(), "small");
}

TEST(SceneRegistry, StopCancelsABakeAndNoCallbackFollows) {
  ScenesDir d;
  std::ofstream(d.dir / "scenes" / "big.json")
      << R"({"name":"big","resolution":[96,96,96],"lic":{"length_voxels":20,"method":"direct"}})";
  std::atomic<int> calls_after{0};
  std::atomic<bool> stopped{false};
  std::mutex m;
  std::condition_variable cv;
  bool started = false;
  {
    SceneRegistry reg(d.dir / "scenes", d.dir / "cache");
    reg.load(
        "big",
        [&](const std::string& stage, double) {
          if (stopped) ++calls_after;
          if (stage == "lic") {
            std::lock_guard lock(m);
            started = true;
            cv.notify_all();
          }
        },
        [&](std::shared_ptr<const LoadedScene>, const std::string&, const std::string&) {
          if (stopped) ++calls_after;
        });
    std::unique_lock lock(m);
    ASSERT_TRUE(cv.wait_for(lock, std::chrono::seconds(60), [&] { return started; }));
    lock.unlock();
    reg.stop();
    stopped = true;
  }
  EXPECT_EQ(calls_after, 0);
  // The bake ended before its bundle was written (a bake that ran on would write it).
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(d.dir / "cache", ec)) {
    EXPECT_FALSE(fs::exists(e.path() / "manifest.json")) << e.path();
  }
}

TEST(Origin, OnlyListedOriginsMayOpenAWebSocket) {
  const std::vector<std::string> allowed = {"http://127.0.0.1:8765", "https://Viewer.Example.org/"};
  EXPECT_TRUE(origin_allowed("http://127.0.0.1:8765", allowed));
  EXPECT_TRUE(origin_allowed("HTTP://127.0.0.1:8765/", allowed));
  EXPECT_TRUE(origin_allowed("https://viewer.example.org", allowed));
  EXPECT_FALSE(origin_allowed("http://127.0.0.1:8766", allowed));      // another port: another origin
  EXPECT_FALSE(origin_allowed("http://viewer.example.org", allowed));  // another scheme
  EXPECT_FALSE(origin_allowed("https://viewer.example.org.evil.io", allowed));
  EXPECT_FALSE(origin_allowed("null", allowed));  // sandboxed pages, files
  EXPECT_FALSE(origin_allowed("", allowed));
  EXPECT_FALSE(origin_allowed("http://127.0.0.1:8765", {}));
}

TEST(RenderPool, SessionsGoToTheLeastLoadedBackendAndStayThere) {
  FakeBackend b0, b1, b2;
  RenderPool pool({&b0, &b1, &b2});
  auto job = [] {
    RenderJob j;
    j.done = [](RenderResult) {};
    return j;
  };
  for (SessionId s = 1; s <= 4; ++s) pool.submit(s, job());
  EXPECT_EQ(pool.backend_of(1), 0);
  EXPECT_EQ(pool.backend_of(2), 1);
  EXPECT_EQ(pool.backend_of(3), 2);
  EXPECT_EQ(pool.backend_of(4), 0);
  EXPECT_EQ(pool.load(), (std::vector<std::size_t>{2, 1, 1}));
  pool.submit(2, job());  // a session's next job goes where its first went
  EXPECT_EQ(b1.queue.size(), 1u);
  pool.drop(2);
  EXPECT_EQ(b1.drops, 1);
  EXPECT_EQ(pool.backend_of(2), -1);
  pool.submit(5, job());  // backend 1 is the least loaded again
  EXPECT_EQ(pool.backend_of(5), 1);
  pool.drop(99);  // never rendered: nothing to drop
  EXPECT_EQ(b0.drops + b1.drops + b2.drops, 1);
  EXPECT_THROW(RenderPool({}), std::invalid_argument);
}

TEST(RenderPool, GpuMemoryIsEveryBackendsSummedByScene) {
  FakeBackend b0, b1;
  RenderPool pool({&b0, &b1});
  EXPECT_TRUE(pool.gpu_memory().empty());
  b0.memory = {{"cyl", {{"volume", 100}}}, {"none", {}}};
  b1.memory = {{"cyl", {{"volume", 100}, {"ray_pairs", 200}}}, {"abc", {{"volume", 8}}}};
  const std::vector<protocol::SceneMemory> want = {{"abc", {{"volume", 8}}},
                                                   {"cyl", {{"ray_pairs", 200}, {"volume", 200}}}};
  EXPECT_EQ(pool.gpu_memory(), want);
  // In name and part order.
  EXPECT_EQ(sum_by_scene(b1.memory), (std::vector<protocol::SceneMemory>{
                                         {"abc", {{"volume", 8}}}, {"cyl", {{"ray_pairs", 200}, {"volume", 100}}}}));
}

TEST(Origin, ThePagePolicyAllowsOnlyItsOwnOriginAndWebSocket) {
  const std::string p = content_security_policy("127.0.0.1:8765");
  EXPECT_EQ(p,
            "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' blob: data:; "
            "connect-src 'self' ws://127.0.0.1:8765; base-uri 'none'; form-action 'none'; frame-ancestors 'none'");
  // Without a usable Host only 'self'.
  EXPECT_NE(content_security_policy("").find("connect-src 'self';"), std::string::npos);
}

TEST(Session, MeshesStartAsTheSceneShowsThemAndClipByTheirSolid) {
  Harness h;
  auto scene = std::const_pointer_cast<LoadedScene>(h.ctx.first_scene);
  scene->info.meshes = {{"casing", 12, false, false, true, {0.8, 0.75, 0.7}, {}, {}},
                        {"ring", 48, true, true, false, {0.9, 0.5, 0.2}, {}, {}}};
  h.session = std::make_unique<Session>(7, h.ctx, h.port);  // a session of the scene with meshes
  h.hello();
  pr::RenderCmd r{64, 32, pr::ImageFormat::kPng, 90};
  h.session->on_text(msg(r, 2));
  ASSERT_TRUE(h.backend.render_next());
  ASSERT_EQ(h.backend.last_job.meshes.size(), 1u);  // the casing only: the ring is hidden at first
  EXPECT_EQ(h.backend.last_job.meshes[0].mesh, 0);
  // Shown translucent, the casing hidden; then a texture clip by the ring's solid.
  h.session->on_text(msg(pr::MeshCmd{"ring", true, std::nullopt, 0.5}, 3));
  h.session->on_text(msg(pr::MeshCmd{"casing", false, std::nullopt, std::nullopt}, 4));
  pr::ClipGeometryCmd c;
  c.mesh = "ring";
  h.session->on_text(msg(c, 5));
  h.session->on_text(msg(r, 6));
  ASSERT_TRUE(h.backend.render_next());
  const frame::RenderJob j = h.backend.last_job;
  ASSERT_EQ(j.meshes.size(), 1u);
  EXPECT_EQ(j.meshes[0], (frame::MeshDraw{1, {0.9f, 0.5f, 0.2f}, 0.5f}));
  ASSERT_TRUE(j.view.geometry_clip.has_value());
  EXPECT_EQ(j.view.geometry_clip->solid, 0);
  EXPECT_FALSE(j.clip_scene_mesh.has_value());
  // Refused, each keeping the session's state: the stencil beside the translucent ring, a
  // mesh the scene lacks, context geometry as a clip solid.
  c.method = pr::ClipMethod::kStencil;
  h.session->on_text(msg(c, 7));
  EXPECT_EQ(h.port.error_code(h.port.sent.size() - 1), pr::code::kBadView);
  EXPECT_NE(h.port.reply_body<pr::ErrorReply>(h.port.sent.size() - 1)->message.find("translucent meshes"),
            std::string::npos);
  h.session->on_text(msg(pr::MeshCmd{"hub", true, std::nullopt, std::nullopt}, 8));
  EXPECT_EQ(h.port.error_code(h.port.sent.size() - 1), pr::code::kBadView);
  c.method = pr::ClipMethod::kTexture;
  c.mesh = "casing";
  h.session->on_text(msg(c, 9));
  EXPECT_EQ(h.port.error_code(h.port.sent.size() - 1), pr::code::kBadView);
  h.session->on_text(msg(r, 10));
  ASSERT_TRUE(h.backend.render_next());
  EXPECT_EQ(h.backend.last_job.view.geometry_clip->solid, 0);
  EXPECT_EQ(h.backend.last_job.meshes, j.meshes);
  // stats carries the GPU memory of the scene as the last frame found it.
  h.port.pump(*h.session);  // the frames' callbacks
  h.session->on_text(msg(pr::StatsCmd{}, 11));
  const auto* st = h.port.reply_body<pr::Stats>(h.port.sent.size() - 1);
  ASSERT_NE(st, nullptr);
  EXPECT_EQ(st->gpu_memory, (std::vector<pr::MemoryPart>{{"volume", 512}}));
}
