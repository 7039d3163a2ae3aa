#include "vlic/server/session.h"

#include "vlic/frame/time_geometry.h"
#include "vlic/frame/view_translate.h"
#include "vlic/renderer/error.h"
#include "vlic/server/log_text.h"
#include "vlic/server/token.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <sstream>

namespace vlic::server {

namespace pr = protocol;

Session::Session(frame::SessionId id, SessionContext& ctx, SessionPort& port)
    : id_(id),
      ctx_(ctx),
      port_(port),
      limiter_(ctx.options.max_requests_per_second, std::max(1.0, ctx.options.max_requests_per_second),
               ctx.clock->now()),
      scene_(ctx.first_scene) {
  reset_view();
}

Session::~Session() {
  ctx_.render->drop(id_);
}

void Session::reset_view() {
  view_ = renderer::ViewState{};
  view_.camera = scene_->initial_camera;
  view_.lut = scene_->initial_lut;
  vector_plane_.reset();
  surface_.reset();
  animation_.reset();
  clip_geometry_.reset();
  time_geometry_.reset();
  meshes_ = frame::initial_meshes(scene_->info.meshes);
  still_.reset();
  port_.cancel_still_timer();
}

void Session::close(CloseReason why) {
  closing_ = true;
  still_.reset();
  port_.cancel_still_timer();
  port_.close(why);
}

void Session::shut_down(const char* why) {
  if (authed_ && !closing_) send_reply({std::nullopt, pr::Bye{why}});
  close(CloseReason::kGoingAway);
}

void Session::reply_error(std::optional<std::int64_t> id, const std::string& code, const std::string& msg) {
  ++ctx_.metrics->errors_by_code[code];
  send_reply({id, pr::ErrorReply{code, msg}});
}

void Session::send_reply(const pr::Reply& r) {
  port_.send_text(pr::encode_reply(r));
}

void Session::refuse_rate(std::optional<std::int64_t> id, const char* what) {
  std::ostringstream why;
  why << what << ": refused: this session sent more than " << ctx_.options.max_requests_per_second
      << " requests per second; slow down";
  reply_error(id, pr::code::kRateLimited, why.str());
}

void Session::on_binary() {
  if (closing_) return;
  if (authed_ && !limiter_.take(ctx_.clock->now())) {
    refuse_rate(std::nullopt, "message");
    return;
  }
  reply_error(std::nullopt, pr::code::kBadMessage, "message: binary messages are not accepted; send JSON text");
  if (!authed_) close(CloseReason::kPolicy);
}

template <>
void Session::on_command(std::int64_t id, const pr::Hello&) {
  reply_error(id, pr::code::kBadMessage, "hello: this session is already authenticated");
}

namespace {
// The scene's info with its host memory as of now (its extras may have been built since
// it loaded).
pr::SceneInfo info_now(const frame::LoadedScene& s) {
  pr::SceneInfo info = s.info;
  info.host_memory = frame::host_memory(s);
  return info;
}
}  // namespace

template <>
void Session::on_command(std::int64_t id, const pr::SceneInfoCmd&) {
  send_reply({id, info_now(*scene_)});
}

template <>
void Session::on_command(std::int64_t id, const pr::SceneListCmd&) {
  if (!ctx_.scenes) {
    send_scene_list(id, {});
    return;
  }
  // Listed on the registry's lister thread: a scene's bake hash reads its whole VDB field
  // file, which must not stall the network thread that serves every session.
  const SessionPort::Poster post = port_.poster();
  ctx_.scenes->list_async([post, id](std::vector<pr::SceneEntry> scenes) {
    post([id, scenes = std::move(scenes)](Session& s) mutable { s.send_scene_list(id, std::move(scenes)); });
  });
}

void Session::send_scene_list(std::int64_t id, std::vector<pr::SceneEntry> scenes) {
  if (closing_) return;
  pr::SceneList l;
  l.current = scene_->name;
  l.scenes = std::move(scenes);
  if (std::none_of(l.scenes.begin(), l.scenes.end(), [&](const auto& e) { return e.name == scene_->name; })) {
    l.scenes.insert(l.scenes.begin(), pr::SceneEntry{scene_->name, true, true});
  }
  send_reply({id, l});
}

template <>
void Session::on_command(std::int64_t id, const pr::LoadSceneCmd& c) {
  if (loading_) {
    reply_error(id, pr::code::kBusy,
                "load_scene: request " + std::to_string(*loading_) + " of this session is still loading a scene");
    return;
  }
  if (!ctx_.scenes) {
    if (c.name == scene_->name) {
      on_scene_loaded(id, scene_, "", "");
    } else {
      reply_error(id, pr::code::kUnknownScene, "load_scene.name: this server serves only \"" + scene_->name + "\"");
    }
    return;
  }
  loading_ = id;
  spdlog::info("session {}: load_scene \"{}\"", id_, c.name);
  const SessionPort::Poster post = port_.poster();
  ctx_.scenes->load(
      c.name,
      [post, id](const std::string& stage, double f) {
        post([id, stage, f](Session& s) {
          if (!s.closing_) s.port_.send_text(pr::encode_reply({id, pr::Progress{stage, f}}), /*replaceable=*/true);
        });
      },
      [post, id](std::shared_ptr<const frame::LoadedScene> scene, const std::string& code, const std::string& message) {
        post(
            [id, scene = std::move(scene), code, message](Session& s) { s.on_scene_loaded(id, scene, code, message); });
      });
}

void Session::on_scene_loaded(std::int64_t id, std::shared_ptr<const frame::LoadedScene> s, const std::string& code,
                              const std::string& message) {
  loading_.reset();
  if (closing_) return;
  if (!s) {
    reply_error(id, code, message);
    return;
  }
  scene_ = std::move(s);
  reset_view();
  spdlog::info("session {}: views scene \"{}\"", id_, scene_->name);
  send_reply({id, info_now(*scene_)});
}

namespace {
// Runs `f`; the message of a view that the scene (frame::ViewError) or the renderer's own
// checks (renderer::RendererError) refuse, or none when it passes.
template <class F>
std::optional<std::string> view_refusal(F&& f) {
  try {
    f();
  } catch (const frame::ViewError& e) {
    return e.what();
  } catch (const renderer::RendererError& e) {
    return e.what();
  }
  return std::nullopt;
}
}  // namespace

// Throws renderer::RendererError when `v` cannot be rendered, or its camera cannot resolve the
// session's scene (so that a view that would fail every frame is refused when it is set).
void Session::check_renderable(const renderer::ViewState& v) const {
  frame::check_renderable(v, scene_->info, ctx_.options.limits.max_image_size);
}

// Applies `edit` to a copy of the view and keeps it only when the result is valid; the
// reply is `ok`, with what `reply` adds to it.
template <class Edit, class Reply>
void Session::update_view(std::int64_t id, Edit&& edit, Reply&& reply) {
  renderer::ViewState next = view_;
  if (const auto why = view_refusal([&] {
        edit(next);
        check_renderable(next);
      })) {
    reply_error(id, pr::code::kBadView, *why);
    return;
  }
  view_ = std::move(next);
  pr::Ok ok;
  reply(ok);
  send_reply({id, ok});
}

template <class Edit>
void Session::update_view(std::int64_t id, Edit&& edit) {
  update_view(id, std::forward<Edit>(edit), [](pr::Ok&) {});
}

template <>
void Session::on_command(std::int64_t id, const pr::CameraCmd& c) {
  update_view(
      id,
      [&](renderer::ViewState& v) {
        frame::apply_camera_fit(v.camera, c, scene_->initial_camera, frame::scene_box(scene_->info),
                                static_cast<double>(v.width) / v.height);  // the last frame's aspect
      },
      // The camera the session now has: a client that asked for a fit, or sent only some
      // fields, learns where it stands.
      [&](pr::Ok& ok) { ok.camera = frame::camera_state(view_.camera); });
}

template <>
void Session::on_command(std::int64_t id, const pr::TransferFunctionCmd& c) {
  update_view(id, [&](renderer::ViewState& v) { v.lut = frame::transfer_function_lut(c, scene_->info.histogram); });
}

template <>
void Session::on_command(std::int64_t id, const pr::LutShiftCmd& c) {
  update_view(id, [&](renderer::ViewState& v) { v.lut_shift = c.shift; });
}

template <>
void Session::on_command(std::int64_t id, const pr::ClipPlaneCmd& c) {
  update_view(id, [&](renderer::ViewState& v) {
    frame::apply_clip_planes(v, c);
    if (vector_plane_) (void)frame::arrow_plane(*vector_plane_, v.clip_planes);  // an attached plane must stay valid
  });
}

template <>
void Session::on_command(std::int64_t id, const pr::VoiCmd& c) {
  update_view(id, [&](renderer::ViewState& v) { v.aux_range = frame::aux_range(c, scene_->scalars); });
}

template <>
void Session::on_command(std::int64_t id, const pr::FusionCmd& c) {
  update_view(id, [&](renderer::ViewState& v) { frame::apply_fusion(v, c, scene_->scalars); });
}

template <>
void Session::on_command(std::int64_t id, const pr::SurfaceCmd& c) {
  if (c.enabled && !scene_->has_surface()) {
    reply_error(id, pr::code::kBadView, "surface: this scene has no surface");
    return;
  }
  surface_ = c.enabled ? std::optional<glm::vec3>(glm::dvec3(c.color[0], c.color[1], c.color[2])) : std::nullopt;
  send_reply({id, pr::Ok{}});
}

template <>
void Session::on_command(std::int64_t id, const pr::VectorPlaneCmd& c) {
  if (const auto why = view_refusal([&] {
        (void)frame::arrow_plane(c, view_.clip_planes);
        // Without its arrows the arrows animation would fail every frame.
        if (!c.enabled && animation_ && animation_->mode == pr::AnimationMode::kArrows) {
          throw frame::ViewError(
              "vector_plane: the arrows animation animates this arrow plot; set animation off first");
        }
      })) {
    reply_error(id, pr::code::kBadView, *why);
    return;
  }
  vector_plane_ = c;
  send_reply({id, pr::Ok{}});
}

template <>
void Session::on_command(std::int64_t id, const pr::StatsCmd&) {
  const Metrics& m = *ctx_.metrics;
  pr::Stats st;
  st.session_frames = seq_;
  st.session_bytes = bytes_sent_;
  st.last_render_ms = last_.render_ms;
  st.last_encode_ms = last_.encode_ms;
  st.last_slices = last_.stats.slices;
  st.last_occupied_fraction = last_.stats.occupied_fraction;
  st.last_stencil_slices = last_.stats.stencil_slices;
  st.last_clip_triangles = last_.stats.stencil_triangles;
  st.server_frames = m.frames_sent;
  st.sessions_open = ctx_.sessions_open ? ctx_.sessions_open() : m.sessions_open;
  const auto n = m.render_ms.count();
  st.server_render_ms_mean = n ? m.render_ms.sum() / static_cast<double>(n) : 0.0;
  st.gpu_memory = last_.gpu_memory;
  send_reply({id, st});
}

template <>
void Session::on_command(std::int64_t id, const pr::ByeCmd&) {
  spdlog::info("session {}: bye", id_);
  send_reply({id, pr::Bye{"client"}});
  close(CloseReason::kNormal);
}

// Keeps a new animation, clip_geometry, time_geometry and mesh state only when the scene
// and view can use it.
void Session::update_time(std::int64_t id, const std::optional<pr::AnimationCmd>& anim,
                          const std::optional<pr::ClipGeometryCmd>& clip,
                          const std::optional<pr::TimeGeometryCmd>& geometry, const std::vector<pr::MeshCmd>& meshes) {
  if (const auto why = view_refusal([&] {
        renderer::ViewState probe = view_;
        const bool stencil = frame::apply_time(probe, anim, clip, scene_->time, /*for_frame=*/false).has_value() ||
                             frame::apply_mesh_clip(probe, anim, clip, scene_->info.meshes, false).has_value();
        frame::check_time_geometry_with_clip(frame::scene_time_geometry(*scene_, anim, geometry), stencil);
        frame::check_meshes_with_clip(frame::mesh_draws(meshes), stencil);
        std::optional<renderer::ArrowPlane> arrows;
        if (vector_plane_) arrows = frame::arrow_plane(*vector_plane_, probe.clip_planes);
        frame::apply_arrow_animation(arrows, anim);
      })) {
    reply_error(id, pr::code::kBadView, *why);
    return;
  }
  animation_ = anim;
  clip_geometry_ = clip;
  time_geometry_ = geometry;
  meshes_ = meshes;
  send_reply({id, pr::Ok{}});
}

template <>
void Session::on_command(std::int64_t id, const pr::ClipGeometryCmd& c) {
  update_time(id, animation_, c, time_geometry_, meshes_);
}

template <>
void Session::on_command(std::int64_t id, const pr::AnimationCmd& c) {
  update_time(id, c, clip_geometry_, time_geometry_, meshes_);
}

template <>
void Session::on_command(std::int64_t id, const pr::TimeGeometryCmd& c) {
  update_time(id, animation_, clip_geometry_, c, meshes_);
}

template <>
void Session::on_command(std::int64_t id, const pr::MeshCmd& c) {
  std::vector<pr::MeshCmd> meshes = meshes_;
  if (const auto why = view_refusal([&] { frame::apply_mesh(meshes, c, scene_->info.meshes); })) {
    reply_error(id, pr::code::kBadView, *why);
    return;
  }
  update_time(id, animation_, clip_geometry_, time_geometry_, meshes);
}

template <>
void Session::on_command(std::int64_t id, const pr::RenderCmd& c) {
  still_.reset();  // a newer request: the still frame waits for the next pause
  port_.cancel_still_timer();
  if (!submit_render(id, c, false)) return;
  if (c.reduction > 1) {
    // Interactive: the still frame of the latest view follows after a pause.
    pr::RenderCmd full = c;
    full.reduction = 1;
    full.method.reset();  // the session's lasting settings, as they are then
    full.spacing.reset();
    if (full.format == pr::ImageFormat::kJpeg) full.quality = std::max(full.quality, 95);
    // The pause is counted from when this frame has gone out (on_rendered), so that a
    // slow frame is not replaced by its own still frame.
    still_.emplace(id, full);
  }
}

void Session::on_still_timer() {
  if (closing_ || !still_) return;
  const auto [id, c] = *still_;
  still_.reset();
  (void)submit_render(id, c, true);
}

// Queues the frame of `c` for the session's view; false when the view is refused (the
// error is answered, except for a still frame: its request has had its reply, the
// interactive frame, and nothing else may follow it).
bool Session::submit_render(std::int64_t id, const pr::RenderCmd& c, bool still) {
  frame::RenderJob job;
  renderer::ViewState lasting = view_;
  frame::apply_render_settings(lasting, c);
  lasting.width = c.width;  // the view's shape, for a later camera fit
  lasting.height = c.height;
  job.view = lasting;
  frame::apply_render(job.view, c);
  job.view.width = std::max(1, c.width / c.reduction);
  job.view.height = std::max(1, c.height / c.reduction);
  job.scene = scene_;
  job.format = c.format;
  job.quality = c.quality;
  job.still = still;
  job.surface_color = surface_;
  if (const auto why = view_refusal([&] {
        if (vector_plane_) job.arrows = frame::arrow_plane(*vector_plane_, job.view.clip_planes);
        frame::apply_arrow_animation(job.arrows, animation_);
        job.clip_volume = frame::apply_time(job.view, animation_, clip_geometry_, scene_->time);
        job.clip_scene_mesh = frame::apply_mesh_clip(job.view, animation_, clip_geometry_, scene_->info.meshes);
        job.meshes = frame::mesh_draws(meshes_);
        job.time_geometry = frame::scene_time_geometry(*scene_, animation_, time_geometry_);
        const bool stencil = job.clip_volume || job.clip_scene_mesh;
        frame::check_time_geometry_with_clip(job.time_geometry, stencil);
        frame::check_meshes_with_clip(job.meshes, stencil);
        check_renderable(job.view);
      })) {
    if (still) {
      spdlog::info("session {}: no still frame for request {}: {}", id_, id, *why);
    } else {
      reply_error(id, pr::code::kBadView, *why);
    }
    return false;
  }
  view_ = std::move(lasting);
  const SessionPort::Poster post = port_.poster();
  job.done = [post, id, still](frame::RenderResult r) {
    auto shared = std::make_shared<frame::RenderResult>(std::move(r));
    post([id, still, shared](Session& s) { s.on_rendered(id, still, std::move(*shared)); });
  };
  if (port_.frames_unwritten()) {
    // The client has not taken the last frame yet: this one waits for it, and replaces
    // any that waited before (answered superseded, as the render queue would).
    std::optional<frame::RenderJob> old = std::exchange(held_, std::move(job));
    if (old && old->done) {
      old->done(frame::superseded_failure());
    }
    return true;
  }
  ctx_.render->submit(id_, std::move(job));
  return true;
}

void Session::on_frames_written() {
  if (closing_ || !held_) return;
  frame::RenderJob job = std::move(*held_);
  held_.reset();
  ctx_.render->submit(id_, std::move(job));
}

void Session::on_rendered(std::int64_t id, bool still, frame::RenderResult r) {
  if (closing_) return;  // after bye (or a shutdown) no frame follows
  if (auto* fail = std::get_if<frame::RenderFailure>(&r)) {
    // A still frame that did not come (superseded by a newer request, or failed) is no
    // reply of its own: its request had the interactive frame.
    if (still) {
      spdlog::info("session {}: no still frame for request {}: {}", id_, id, fail->message);
    } else {
      reply_error(id, fail->code, fail->message);
    }
    return;
  }
  auto& f = std::get<frame::EncodedFrame>(r);
  pr::FrameHeader h;
  h.id = id;
  h.seq = ++seq_;
  h.format = f.format;
  h.width = f.width;
  h.height = f.height;
  h.render_ms = f.render_ms;
  h.encode_ms = f.encode_ms;
  h.still = f.still;
  auto bytes = std::make_shared<std::vector<std::uint8_t>>(pr::encode_frame(h, f.bytes));
  bytes_sent_ += bytes->size();
  last_ = {{}, f.format, f.width, f.height, f.render_ms, f.encode_ms, f.stats};
  last_.gpu_memory = f.gpu_memory;
  Metrics& m = *ctx_.metrics;
  ++m.frames_sent;
  m.frame_bytes_sent += bytes->size();
  m.render_ms.observe(f.render_ms);
  m.encode_ms.observe(f.encode_ms);
  port_.send_binary(std::move(bytes));
  // The interactive frame is out: the still frame follows unless a request comes first.
  if (!still && still_ && still_->first == id) port_.arm_still_timer(ctx_.options.still_delay);
}

// Defined after every on_command specialisation, which std::visit instantiates here.
void Session::on_text(std::string_view text) {
  if (closing_) return;
  auto decoded = pr::decode_request(text, ctx_.options.limits);
  // Once authenticated every message counts against the rate, malformed ones too.
  if (authed_ && !limiter_.take(ctx_.clock->now())) {
    const auto* req = std::get_if<pr::Request>(&decoded);
    refuse_rate(req ? std::optional(req->id) : std::get<pr::DecodeError>(decoded).id,
                req ? pr::request_type(req->body) : "message");
    return;
  }
  if (auto* err = std::get_if<pr::DecodeError>(&decoded)) {
    reply_error(err->id, err->code, err->message);
    if (!authed_) close(CloseReason::kPolicy);
    return;
  }
  const auto& req = std::get<pr::Request>(decoded);
  if (!authed_) {
    const auto* hello = std::get_if<pr::Hello>(&req.body);
    if (!hello) {
      reply_error(req.id, pr::code::kNotAuthenticated, "the first message must be hello with the access token");
      close(CloseReason::kPolicy);
      return;
    }
    if (!constant_time_equal(hello->token, ctx_.options.token)) {
      port_.wrong_token();  // logs (at most once a second) and slows the address down
      reply_error(req.id, pr::code::kBadToken, "hello.token: wrong access token");
      close(CloseReason::kPolicy);
      return;
    }
    if (ctx_.admit && !ctx_.admit()) {
      spdlog::warn("session {}: refused: the server has its limit of sessions open", id_);
      reply_error(req.id, pr::code::kTooManySessions,
                  "hello: the server has its limit of sessions open; try again later");
      close(CloseReason::kGoingAway);
      return;
    }
    authed_ = true;
    port_.right_token();
    spdlog::info("session {}: hello from client \"{}\"", id_, printable(hello->client));
    send_reply({req.id, pr::Welcome{pr::kProtocolVersion, ctx_.options.server_name, scene_->name}});
    return;
  }
  std::visit([&](const auto& body) { on_command(req.id, body); }, req.body);
}

}  // namespace vlic::server
