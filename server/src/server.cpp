#include "vlic/server/server.h"

#include "vlic/renderer/renderer.h"
#include "vlic/server/metrics.h"
#include "vlic/server/token.h"
#include "vlic/server/view_translate.h"

#include <boost/asio/dispatch.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/signal_set.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <spdlog/spdlog.h>

#include <deque>
#include <unordered_map>

namespace vlic::server {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;

namespace {
class WsSession;
constexpr const char* kServerName = "vlic-server 0.1";
// Messages above the protocol's limit are still read (up to this factor more) so that
// they can be answered with a precise too_large error; beyond it Beast closes the
// connection with close code 1009 (message too big).
constexpr std::size_t kHardReadFactor = 16;
}  // namespace

struct Server::Impl {
  ServerOptions opt;
  RenderService& render;
  // Declared before the I/O objects so that it outlives them: destroying the io_context
  // destroys pending handlers, whose sessions unregister themselves from this map.
  std::unordered_map<SessionId, std::weak_ptr<WsSession>> sessions;  // I/O thread only
  Metrics metrics;                                                   // I/O thread only
  net::io_context ioc{1};
  tcp::acceptor acceptor{ioc};
  net::signal_set signals{ioc, SIGINT, SIGTERM};
  net::steady_timer stop_timer{ioc};
  net::steady_timer accept_timer{ioc};
  SessionId next_session = 1;
  bool stopping = false;

  Impl(const ServerOptions& o, RenderService& r) : opt(o), render(r) {}
  void do_accept();
  void shutdown();
};

namespace {

class WsSession : public std::enable_shared_from_this<WsSession> {
 public:
  WsSession(tcp::socket&& socket, Server::Impl& srv, SessionId id)
      : ws_(std::move(socket)), srv_(srv), id_(id) {
    view_.camera = srv.opt.initial_camera;
  }

  ~WsSession() {
    srv_.render.drop(id_);
    srv_.sessions.erase(id_);
    srv_.metrics.sessions_open = srv_.sessions.size();
    spdlog::info("session {} closed", id_);
  }

  void run(http::request<http::string_body> req) {
    auto t = websocket::stream_base::timeout::suggested(beast::role_type::server);
    t.idle_timeout = srv_.opt.idle_timeout;
    // No keep-alive pings: a pong would reset the idle timer, and a silent client that
    // answers pings (every browser does) would never be closed.
    t.keep_alive_pings = false;
    ws_.set_option(t);
    ws_.read_message_max(srv_.opt.limits.max_message_bytes * kHardReadFactor);
    ws_.set_option(websocket::stream_base::decorator(
        [](websocket::response_type& res) { res.set(http::field::server, kServerName); }));
    ws_.async_accept(req, beast::bind_front_handler(&WsSession::on_accept, shared_from_this()));
  }

  /// Server shutdown: an authenticated session is told bye first.
  void shut_down() {
    if (authed_ && !closed_ && !closing_) send_reply({std::nullopt, protocol::Bye{"shutdown"}});
    close(websocket::close_code::going_away);
  }

  void close(websocket::close_code why) {
    if (closed_) return;
    still_timer_.cancel();
    closing_ = true;
    close_code_ = why;
    if (!writing_) do_close(why);
  }

 private:
  void on_accept(beast::error_code ec) {
    if (ec) return;
    ++srv_.metrics.sessions_opened;
    srv_.metrics.sessions_open = srv_.sessions.size();
    spdlog::info("session {} opened from {}", id_, remote());
    // A session must say hello in time: unauthenticated connections must not hold
    // session slots.
    hello_timer_.expires_after(srv_.opt.hello_timeout);
    hello_timer_.async_wait([weak = weak_from_this()](beast::error_code timer_ec) {
      auto self = weak.lock();
      if (timer_ec || !self || self->authed_) return;
      spdlog::warn("session {}: no hello within the deadline; closing", self->id_);
      self->close(websocket::close_code::policy_error);
      beast::get_lowest_layer(self->ws_).cancel();
    });
    do_read();
  }

  std::string remote() {
    beast::error_code ec;
    const auto ep = beast::get_lowest_layer(ws_).socket().remote_endpoint(ec);
    return ec ? "?" : ep.address().to_string() + ":" + std::to_string(ep.port());
  }

  void do_read() {
    ws_.async_read(buffer_, beast::bind_front_handler(&WsSession::on_read, shared_from_this()));
  }

  void on_read(beast::error_code ec, std::size_t) {
    if (ec) {
      if (ec != websocket::error::closed && ec != net::error::operation_aborted) {
        spdlog::info("session {}: read ended: {}", id_, ec.message());
      }
      return;  // the session ends when the last handler releases it
    }
    if (!ws_.got_text()) {
      buffer_.consume(buffer_.size());
      reply_error(std::nullopt, protocol::code::kBadMessage,
                  "message: binary messages are not accepted; send JSON text");
      if (!authed_) close(websocket::close_code::policy_error);
    } else {
      const std::string text = beast::buffers_to_string(buffer_.data());
      buffer_.consume(buffer_.size());
      handle(text);
    }
    if (!closing_) do_read();
  }

  void handle(const std::string& text) {
    auto decoded = protocol::decode_request(text, srv_.opt.limits);
    if (auto* err = std::get_if<protocol::DecodeError>(&decoded)) {
      reply_error(err->id, err->code, err->message);
      if (!authed_) close(websocket::close_code::policy_error);
      return;
    }
    const auto& req = std::get<protocol::Request>(decoded);
    if (!authed_) {
      const auto* hello = std::get_if<protocol::Hello>(&req.body);
      if (!hello) {
        reply_error(req.id, protocol::code::kNotAuthenticated,
                    "the first message must be hello with the access token");
        close(websocket::close_code::policy_error);
        return;
      }
      if (!constant_time_equal(hello->token, srv_.opt.token)) {
        spdlog::warn("session {} from {}: wrong access token", id_, remote());
        reply_error(req.id, protocol::code::kBadToken, "hello.token: wrong access token");
        close(websocket::close_code::policy_error);
        return;
      }
      authed_ = true;
      hello_timer_.cancel();
      spdlog::info("session {}: hello from client \"{}\"", id_, hello->client);
      send_reply({req.id, protocol::Welcome{protocol::kProtocolVersion, kServerName,
                                            srv_.opt.scene_name}});
      return;
    }
    std::visit([&](const auto& body) { on_command(req.id, body); }, req.body);
  }

  void on_command(std::int64_t id, const protocol::Hello&) {
    reply_error(id, protocol::code::kBadMessage, "hello: this session is already authenticated");
  }

  void on_command(std::int64_t id, const protocol::SceneInfoCmd&) {
    send_reply({id, srv_.opt.scene_info});
  }

  // Applies `edit` to a copy of the view and keeps it only when the result is valid.
  template <class Edit>
  void update_view(std::int64_t id, Edit&& edit) {
    renderer::ViewState next = view_;
    try {
      edit(next);
      renderer::check_view(next, {srv_.opt.limits.max_image_size});
    } catch (const renderer::RendererError& e) {
      reply_error(id, protocol::code::kBadView, e.what());
      return;
    }
    view_ = std::move(next);
    send_reply({id, protocol::Ok{}});
  }

  void on_command(std::int64_t id, const protocol::CameraCmd& c) {
    update_view(id, [&](renderer::ViewState& v) { apply_camera(v.camera, c); });
  }

  void on_command(std::int64_t id, const protocol::TransferFunctionCmd& c) {
    update_view(id, [&](renderer::ViewState& v) { v.lut = transfer_function_lut(c, srv_.opt.scene_info.histogram); });
  }

  void on_command(std::int64_t id, const protocol::LutShiftCmd& c) {
    update_view(id, [&](renderer::ViewState& v) { v.lut_shift = c.shift; });
  }

  void on_command(std::int64_t id, const protocol::ClipPlaneCmd& c) {
    update_view(id, [&](renderer::ViewState& v) {
      apply_clip_planes(v, c);
      if (vector_plane_) (void)arrow_plane(*vector_plane_, v.clip_planes);  // an attached plane must stay valid
    });
  }

  void on_command(std::int64_t id, const protocol::VoiCmd& c) {
    update_view(id, [&](renderer::ViewState& v) { v.aux_range = aux_range(c, srv_.opt.aux_name, srv_.opt.aux_scale); });
  }

  void on_command(std::int64_t id, const protocol::FusionCmd& c) {
    update_view(id, [&](renderer::ViewState& v) {
      v.fusion_lut = fusion_lut(c, srv_.opt.aux_name, srv_.opt.aux_histogram);
    });
  }

  void on_command(std::int64_t id, const protocol::SurfaceCmd& c) {
    if (c.enabled && !srv_.opt.has_surface) {
      reply_error(id, protocol::code::kBadView, "surface: this scene has no surface");
      return;
    }
    surface_ = c.enabled ? std::optional<glm::vec3>(glm::dvec3(c.color[0], c.color[1], c.color[2])) : std::nullopt;
    send_reply({id, protocol::Ok{}});
  }

  void on_command(std::int64_t id, const protocol::VectorPlaneCmd& c) {
    try {
      (void)arrow_plane(c, view_.clip_planes);
    } catch (const renderer::RendererError& e) {
      reply_error(id, protocol::code::kBadView, e.what());
      return;
    }
    vector_plane_ = c;
    send_reply({id, protocol::Ok{}});
  }

  void on_command(std::int64_t id, const protocol::StatsCmd&) {
    protocol::Stats st;
    st.session_frames = seq_;
    st.session_bytes = bytes_sent_;
    st.last_render_ms = last_.render_ms;
    st.last_encode_ms = last_.encode_ms;
    st.last_slices = last_.stats.slices;
    st.last_occupied_fraction = last_.stats.occupied_fraction;
    st.last_stencil_slices = last_.stats.stencil_slices;
    st.last_clip_triangles = last_.stats.stencil_triangles;
    st.server_frames = srv_.metrics.frames_sent;
    st.sessions_open = srv_.metrics.sessions_open;
    const auto n = srv_.metrics.render_ms.count();
    st.server_render_ms_mean = n ? srv_.metrics.render_ms.sum() / static_cast<double>(n) : 0.0;
    send_reply({id, st});
  }

  void on_command(std::int64_t id, const protocol::ByeCmd&) {
    spdlog::info("session {}: bye", id_);
    send_reply({id, protocol::Bye{"client"}});
    close(websocket::close_code::normal);
  }

  // Keeps a new animation and clip_geometry state only when the scene and view can use it.
  void update_time(std::int64_t id, const std::optional<protocol::AnimationCmd>& anim,
                   const std::optional<protocol::ClipGeometryCmd>& clip) {
    try {
      renderer::ViewState probe = view_;
      (void)apply_time(probe, anim, clip, srv_.opt.time, /*for_frame=*/false);
    } catch (const renderer::RendererError& e) {
      reply_error(id, protocol::code::kBadView, e.what());
      return;
    }
    animation_ = anim;
    clip_geometry_ = clip;
    send_reply({id, protocol::Ok{}});
  }

  void on_command(std::int64_t id, const protocol::ClipGeometryCmd& c) { update_time(id, animation_, c); }
  void on_command(std::int64_t id, const protocol::AnimationCmd& c) { update_time(id, c, clip_geometry_); }

  void on_command(std::int64_t id, const protocol::RenderCmd& c) {
    still_timer_.cancel();  // a newer request: the still frame waits for the next pause
    if (!submit_render(id, c, false)) return;
    if (c.reduction > 1) {
      // Interactive: the still frame of the latest view follows after a pause.
      still_timer_.expires_after(srv_.opt.still_delay);
      still_timer_.async_wait([weak = weak_from_this(), id, c](beast::error_code ec) {
        auto self = weak.lock();
        if (ec || !self || self->closing_ || self->closed_) return;
        protocol::RenderCmd full = c;
        full.reduction = 1;
        full.method.reset();  // the session's lasting settings, as they are now
        full.spacing.reset();
        if (full.format == protocol::ImageFormat::kJpeg) full.quality = std::max(full.quality, 95);
        (void)self->submit_render(id, full, true);
      });
    }
  }

  // Queues the frame of `c` for the session's view; false when the view is refused (the
  // error is answered).
  bool submit_render(std::int64_t id, const protocol::RenderCmd& c, bool still) {
    RenderJob job;
    renderer::ViewState lasting = view_;
    apply_render_settings(lasting, c);
    job.view = lasting;
    apply_render(job.view, c);
    job.view.width = std::max(1, c.width / c.reduction);
    job.view.height = std::max(1, c.height / c.reduction);
    job.format = c.format;
    job.quality = c.quality;
    job.still = still;
    job.surface_color = surface_;
    try {
      if (vector_plane_) job.arrows = arrow_plane(*vector_plane_, job.view.clip_planes);
      job.clip_volume = apply_time(job.view, animation_, clip_geometry_, srv_.opt.time);
      renderer::check_view(job.view, {srv_.opt.limits.max_image_size});
    } catch (const renderer::RendererError& e) {
      reply_error(id, protocol::code::kBadView, e.what());
      return false;
    }
    view_ = std::move(lasting);
    auto weak = weak_from_this();
    auto ex = ws_.get_executor();
    job.done = [weak, ex, id](RenderResult r) {
      net::post(ex, [weak, id, r = std::move(r)]() mutable {
        if (auto self = weak.lock()) self->on_rendered(id, std::move(r));
      });
    };
    srv_.render.submit(id_, std::move(job));
    return true;
  }

  void on_rendered(std::int64_t id, RenderResult r) {
    if (closing_) return;  // after bye (or a shutdown) no frame follows
    if (auto* fail = std::get_if<RenderFailure>(&r)) {
      reply_error(id, fail->code, fail->message);
      return;
    }
    auto& f = std::get<EncodedFrame>(r);
    protocol::FrameHeader h;
    h.id = id;
    h.seq = ++seq_;
    h.format = f.format;
    h.width = f.width;
    h.height = f.height;
    h.render_ms = f.render_ms;
    h.encode_ms = f.encode_ms;
    h.still = f.still;
    auto bytes = std::make_shared<std::vector<std::uint8_t>>(protocol::encode_frame(h, f.bytes));
    bytes_sent_ += bytes->size();
    last_ = {{}, f.format, f.width, f.height, f.render_ms, f.encode_ms, f.stats};
    ++srv_.metrics.frames_sent;
    srv_.metrics.frame_bytes_sent += bytes->size();
    srv_.metrics.render_ms.observe(f.render_ms);
    srv_.metrics.encode_ms.observe(f.encode_ms);
    enqueue(Out{true, std::move(bytes)});
  }

  void reply_error(std::optional<std::int64_t> id, const std::string& code, const std::string& msg) {
    ++srv_.metrics.errors_by_code[code];
    send_reply({id, protocol::ErrorReply{code, msg}});
  }

  void send_reply(const protocol::Reply& r) {
    const std::string s = protocol::encode_reply(r);
    enqueue(Out{false, std::make_shared<std::vector<std::uint8_t>>(s.begin(), s.end())});
  }

  struct Out {
    bool binary = false;
    std::shared_ptr<std::vector<std::uint8_t>> bytes;
  };

  void enqueue(Out o) {
    if (closed_) return;
    if (out_.size() >= srv_.opt.max_queued_writes) {
      // A client that stops reading must not grow the server's memory.
      spdlog::warn("session {}: {} messages queued unread; closing", id_, out_.size());
      // Keep the message being written: its buffer is in use until on_write.
      out_.erase(out_.begin() + (writing_ ? 1 : 0), out_.end());
      closing_ = true;
      beast::get_lowest_layer(ws_).cancel();
      return;
    }
    out_.push_back(std::move(o));
    if (!writing_) do_write();
  }

  void do_write() {
    writing_ = true;
    ws_.binary(out_.front().binary);
    ws_.async_write(net::buffer(*out_.front().bytes),
                    beast::bind_front_handler(&WsSession::on_write, shared_from_this()));
  }

  void on_write(beast::error_code ec, std::size_t) {
    writing_ = false;
    if (ec) {
      closed_ = true;
      out_.clear();
      return;
    }
    if (!out_.empty()) out_.pop_front();
    if (!out_.empty() && !closed_) {
      do_write();
    } else if (closing_) {
      do_close(close_code_);
    }
  }

  void do_close(websocket::close_code why) {
    if (closed_) return;
    closed_ = true;
    ws_.async_close(why, [self = shared_from_this()](beast::error_code) {});
  }

  websocket::stream<beast::tcp_stream> ws_;
  beast::flat_buffer buffer_;
  Server::Impl& srv_;
  SessionId id_;
  bool authed_ = false;
  bool closing_ = false;  // no more reads; close once the queue is written
  bool closed_ = false;   // close sent or connection failed
  bool writing_ = false;
  websocket::close_code close_code_ = websocket::close_code::policy_error;
  net::steady_timer hello_timer_{ws_.get_executor()};
  net::steady_timer still_timer_{ws_.get_executor()};  // the still frame after interactive ones
  std::uint64_t seq_ = 0;
  std::uint64_t bytes_sent_ = 0;
  EncodedFrame last_;  // the last frame's figures (no image bytes)
  renderer::ViewState view_;
  std::optional<protocol::VectorPlaneCmd> vector_plane_;  // the arrow plot, resolved per frame
  std::optional<glm::vec3> surface_;                       // the scene's surface, in this colour
  std::optional<protocol::AnimationCmd> animation_;        // resolved per frame against the view's table
  std::optional<protocol::ClipGeometryCmd> clip_geometry_;
  std::deque<Out> out_;
};

class HttpSession : public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(tcp::socket&& socket, Server::Impl& srv) : stream_(std::move(socket)), srv_(srv) {}

  void run() {
    net::dispatch(stream_.get_executor(),
                  beast::bind_front_handler(&HttpSession::do_read, shared_from_this()));
  }

 private:
  void do_read() {
    parser_.emplace();
    parser_->header_limit(8 * 1024);
    parser_->body_limit(8 * 1024);
    stream_.expires_after(std::chrono::seconds(30));
    http::async_read(stream_, buffer_, *parser_,
                     beast::bind_front_handler(&HttpSession::on_read, shared_from_this()));
  }

  void on_read(beast::error_code ec, std::size_t) {
    if (ec == http::error::end_of_stream) {
      stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
      return;
    }
    if (ec) return;
    auto& req = parser_->get();
    if (websocket::is_upgrade(req)) {
      if (req.target() != "/ws") return respond(http::status::not_found, "WebSocket lives at /ws\n");
      if (srv_.stopping) return respond(http::status::service_unavailable, "shutting down\n");
      if (srv_.sessions.size() >= srv_.opt.max_sessions) {
        spdlog::warn("refusing a session: {} sessions open (limit)", srv_.sessions.size());
        return respond(http::status::service_unavailable, "too many sessions\n");
      }
      stream_.expires_never();
      const SessionId id = srv_.next_session++;
      auto s = std::make_shared<WsSession>(stream_.release_socket(), srv_, id);
      srv_.sessions[id] = s;
      s->run(parser_->release());
      return;
    }
    if (req.method() != http::verb::get && req.method() != http::verb::head) {
      return respond(http::status::method_not_allowed, "only GET\n");
    }
    if (req.target() == "/healthz") return respond(http::status::ok, "ok\n");
    if (req.target() == "/metrics") {
      return respond(http::status::ok, to_prometheus(srv_.metrics), "text/plain; version=0.0.4");
    }
    if (req.target() == "/") {
      return respond(http::status::ok,
                     "vlic server: Protocol v1 over WebSocket at /ws; GET /healthz, GET /metrics\n");
    }
    respond(http::status::not_found, "not found\n");
  }

  void respond(http::status status, std::string body,
               const char* content_type = "text/plain; charset=utf-8") {
    auto res = std::make_shared<http::response<http::string_body>>(status, parser_->get().version());
    res->set(http::field::server, kServerName);
    res->set(http::field::content_type, content_type);
    res->keep_alive(parser_->get().keep_alive() && status != http::status::service_unavailable);
    res->body() = std::move(body);
    res->prepare_payload();
    if (parser_->get().method() == http::verb::head) res->body().clear();  // length stays
    http::async_write(stream_, *res,
                      [self = shared_from_this(), res](beast::error_code ec, std::size_t) {
                        if (ec) return;
                        if (!res->keep_alive()) {
                          self->stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
                          return;
                        }
                        self->do_read();
                      });
  }

  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  Server::Impl& srv_;
};

}  // namespace

void Server::Impl::do_accept() {
  acceptor.async_accept(net::make_strand(ioc), [this](beast::error_code ec, tcp::socket socket) {
    if (!acceptor.is_open()) return;
    if (ec) {
      // Out of descriptors and the like: retry after a pause rather than spin.
      spdlog::warn("accept: {}; retrying in 100 ms", ec.message());
      accept_timer.expires_after(std::chrono::milliseconds(100));
      accept_timer.async_wait([this](beast::error_code e) {
        if (!e) do_accept();
      });
      return;
    }
    // Frames and replies are written whole, one message at a time: without TCP_NODELAY,
    // Nagle's algorithm held a frame's last segment until the client's delayed ACK, about
    // 40 ms a JPEG frame over loopback (measured with `vlic bench`, docs/performance.md).
    beast::error_code nodelay_ec;
    socket.set_option(tcp::no_delay(true), nodelay_ec);  // a failure only costs latency
    std::make_shared<HttpSession>(std::move(socket), *this)->run();
    do_accept();
  });
}

void Server::Impl::shutdown() {
  if (stopping) return;
  stopping = true;
  spdlog::info("shutting down: closing {} sessions", sessions.size());
  beast::error_code ec;
  acceptor.close(ec);
  accept_timer.cancel();
  signals.cancel(ec);
  for (auto& [id, weak] : sessions) {
    if (auto s = weak.lock()) s->shut_down();
  }
  // Give the close handshakes a moment, then stop whatever is left.
  stop_timer.expires_after(std::chrono::milliseconds(500));
  stop_timer.async_wait([this](beast::error_code) { ioc.stop(); });
}

Server::Server(const ServerOptions& opt, RenderService& render)
    : impl_(std::make_unique<Impl>(opt, render)) {
  // Names such as "localhost" resolve; the first address is used.
  tcp::resolver resolver(impl_->ioc);
  const auto results = resolver.resolve(opt.host, std::to_string(opt.port),
                                        tcp::resolver::passive | tcp::resolver::numeric_service);
  if (results.empty()) throw std::runtime_error("--listen: cannot resolve " + opt.host);
  const tcp::endpoint ep = results.begin()->endpoint();
  impl_->acceptor.open(ep.protocol());
  impl_->acceptor.set_option(net::socket_base::reuse_address(true));
  impl_->acceptor.bind(ep);
  impl_->acceptor.listen(net::socket_base::max_listen_connections);
}

Server::~Server() = default;

std::uint16_t Server::port() const { return impl_->acceptor.local_endpoint().port(); }

void Server::run() {
  impl_->signals.async_wait([this](beast::error_code ec, int sig) {
    if (!ec) {
      spdlog::info("signal {} received", sig);
      impl_->shutdown();
    }
  });
  impl_->do_accept();
  impl_->ioc.run();
}

void Server::stop() {
  net::post(impl_->ioc, [this] { impl_->shutdown(); });
}

}  // namespace vlic::server
