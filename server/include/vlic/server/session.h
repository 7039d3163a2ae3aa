// One client session of Protocol v1, apart from any socket: authentication, the view
// state, render requests and their frames, the still frame, scene loading and the request
// rate limit. The transport (server.cpp: a Beast WebSocket) feeds it messages and gives it
// a SessionPort; tests feed it directly, with a fake render backend and an injected clock.
// Everything runs on the session's thread, except frame::RenderJob::done and the callbacks of
// scene loads and scene listing, which come back through SessionPort::poster().
#pragma once

#include "vlic/frame/render_job.h"
#include "vlic/protocol/codec.h"
#include "vlic/renderer/view_state.h"
#include "vlic/server/metrics.h"
#include "vlic/server/scene_registry.h"

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace vlic::server {

class Clock {
 public:
  using time_point = std::chrono::steady_clock::time_point;
  virtual ~Clock() = default;
  [[nodiscard]] virtual time_point now() const = 0;
};

class SteadyClock final : public Clock {
 public:
  [[nodiscard]] time_point now() const override { return std::chrono::steady_clock::now(); }
};

/// A token bucket: `rate` requests per second on average, bursts of `burst`.
class RateLimiter {
 public:
  RateLimiter(double rate, double burst, Clock::time_point now) : rate_(rate), burst_(burst), tokens_(burst), t_(now) {}
  /// Takes one token; false when there is none (the request is refused).
  bool take(Clock::time_point now) {
    const double dt = std::chrono::duration<double>(now - t_).count();
    t_ = now;
    if (dt > 0.0) tokens_ = std::min(burst_, tokens_ + dt * rate_);
    if (tokens_ < 1.0) return false;
    tokens_ -= 1.0;
    return true;
  }

 private:
  double rate_, burst_, tokens_;
  Clock::time_point t_;
};

struct SessionOptions {
  std::string server_name = "vlic-server";
  std::string token;  // the access token every hello must carry
  protocol::Limits limits;
  // After an interactive (reduced) frame, a session that asks for no newer frame this long
  // gets the full-size still frame of its latest view by itself.
  std::chrono::milliseconds still_delay{300};
  // Every message of an authenticated session counts (hello does not); bursts of one
  // second's worth (at least 1).
  double max_requests_per_second = 500.0;
};

/// What a session shares with the others (owned by the server; session thread only).
struct SessionContext {
  SessionOptions options;
  frame::RenderBackend* render = nullptr;
  SceneRegistry* scenes = nullptr;  // null: scene_list names only the scene, load_scene refuses others
  std::shared_ptr<const frame::LoadedScene> first_scene;  // every session starts here
  const Clock* clock = nullptr;
  Metrics* metrics = nullptr;
  std::function<std::uint64_t()> sessions_open;  // for stats
  // At a right hello: whether one more authenticated session may open (the server's
  // --max-sessions); null: always.
  std::function<bool()> admit;
};

enum class CloseReason { kNormal, kPolicy, kGoingAway };

class Session;

/// What the transport does for a session.
class SessionPort {
 public:
  virtual ~SessionPort() = default;
  /// `replaceable` (progress): while it waits to be written, a newer replaceable message
  /// takes its place, so that a burst of progress never fills the outgoing queue.
  virtual void send_text(std::string text, bool replaceable = false) = 0;
  virtual void send_binary(std::shared_ptr<std::vector<std::uint8_t>> bytes) = 0;
  /// Whether a frame sent is not yet written to the socket (being written or waiting). A
  /// session starts no render while one is: a client that stops reading gets at most the
  /// frames already asked of the renderer, not one per request. The transport calls
  /// Session::on_frames_written once none is left.
  [[nodiscard]] virtual bool frames_unwritten() const { return false; }
  /// Ends the session once what is queued is written; reads stop at once.
  virtual void close(CloseReason why) = 0;
  /// A hello with a wrong token was refused (the transport knows the client's address).
  virtual void wrong_token() {}
  /// A hello with the right token was accepted.
  virtual void right_token() {}
  /// After `delay`, calls Session::on_still_timer (unless cancelled or re-armed).
  virtual void arm_still_timer(std::chrono::milliseconds delay) = 0;
  virtual void cancel_still_timer() = 0;
  /// A callable, safe to copy and call from any thread, that runs a function on the
  /// session's thread with the session, if it still exists then.
  using Poster = std::function<void(std::function<void(Session&)>)>;
  [[nodiscard]] virtual Poster poster() = 0;
};

class Session {
 public:
  Session(frame::SessionId id, SessionContext& ctx, SessionPort& port);
  ~Session();  // drops the session's pending render job

  /// A text message from the client.
  void on_text(std::string_view text);
  /// A binary message from the client (never valid).
  void on_binary();
  /// The still timer fired.
  void on_still_timer();
  /// Every frame sent has been written: a render held back meanwhile starts now.
  void on_frames_written();
  /// The server shuts down (`why` "shutdown") or the client stayed silent for the idle
  /// timeout ("idle"): an authenticated session is told bye with that reason, then closed.
  void shut_down(const char* why = "shutdown");
  /// The transport closed the session by itself (a client that stopped reading): no frame
  /// or reply follows.
  void closed() { closing_ = true; }

  [[nodiscard]] bool authenticated() const { return authed_; }
  [[nodiscard]] const renderer::ViewState& view() const { return view_; }
  [[nodiscard]] const std::string& scene_name() const { return scene_->name; }
  [[nodiscard]] frame::SessionId id() const { return id_; }

 private:
  template <class Body>
  void on_command(std::int64_t id, const Body& body);
  template <class Edit>
  void update_view(std::int64_t id, Edit&& edit);
  template <class Edit, class Reply>
  void update_view(std::int64_t id, Edit&& edit, Reply&& reply);
  void update_time(std::int64_t id, const std::optional<protocol::AnimationCmd>& anim,
                   const std::optional<protocol::ClipGeometryCmd>& clip,
                   const std::optional<protocol::TimeGeometryCmd>& geometry,
                   const std::vector<protocol::MeshCmd>& meshes);
  bool submit_render(std::int64_t id, const protocol::RenderCmd& c, bool still);
  void on_rendered(std::int64_t id, bool still, frame::RenderResult r);
  void on_scene_loaded(std::int64_t id, std::shared_ptr<const frame::LoadedScene> s, const std::string& code,
                       const std::string& message);
  void reply_error(std::optional<std::int64_t> id, const std::string& code, const std::string& msg);
  void refuse_rate(std::optional<std::int64_t> id, const char* what);
  void send_reply(const protocol::Reply& r);
  void close(CloseReason why);
  void reset_view();
  void check_renderable(const renderer::ViewState& v) const;
  void send_scene_list(std::int64_t id, std::vector<protocol::SceneEntry> scenes);

  frame::SessionId id_;
  SessionContext& ctx_;
  SessionPort& port_;
  RateLimiter limiter_;
  bool authed_ = false;
  bool closing_ = false;  // after bye, a refusal or a shutdown: no frame follows
  std::shared_ptr<const frame::LoadedScene> scene_;
  std::optional<std::int64_t> loading_;  // id of the load_scene in flight
  std::uint64_t seq_ = 0;
  std::uint64_t bytes_sent_ = 0;
  frame::EncodedFrame last_;  // the last frame's figures (no image bytes)
  renderer::ViewState view_;
  std::optional<protocol::VectorPlaneCmd> vector_plane_;  // the arrow plot, resolved per frame
  std::optional<glm::vec3> surface_;                      // the scene's surface, in this colour
  std::optional<protocol::AnimationCmd> animation_;       // resolved per frame against the view's table
  std::optional<protocol::ClipGeometryCmd> clip_geometry_;
  std::optional<protocol::TimeGeometryCmd> time_geometry_;  // time surfaces shown as geometry
  std::vector<protocol::MeshCmd> meshes_;                   // each scene mesh's state (frame::initial_meshes)
  // The still frame due after the interactive frame of this request id (the timer is armed
  // once that frame has been sent).
  std::optional<std::pair<std::int64_t, protocol::RenderCmd>> still_;
  // The newest render, held back while a frame of this session is unwritten (a newer one
  // supersedes it, as in the render queue).
  std::optional<frame::RenderJob> held_;
};

}  // namespace vlic::server
