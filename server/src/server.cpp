#include "vlic/server/server.h"

#include "vlic/client_web/assets.h"
#include "vlic/frame/view_translate.h"
#include "vlic/server/log_text.h"
#include "vlic/server/metrics.h"
#include "vlic/server/scene_registry.h"
#include "vlic/server/token.h"

#include <spdlog/spdlog.h>
#include <boost/asio/dispatch.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/signal_set.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

#include <fcntl.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <deque>
#include <list>
#include <unordered_map>

namespace vlic::server {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;

namespace {
class WsSession;
class HttpSession;
constexpr const char* kServerName = "vlic-server 0.1";

// The request's Host header when it is a plain host[:port] (the only ones a browser
// sends), else empty: it goes into the answer's Content-Security-Policy.
std::string http_host(const http::request<http::string_body>& req) {
  const auto h = req.find(http::field::host);
  if (h == req.end()) return {};
  const std::string_view v(h->value().data(), h->value().size());
  const bool plain = !v.empty() && v.size() <= 255 && std::all_of(v.begin(), v.end(), [](unsigned char c) {
    return std::isalnum(c) || c == '.' || c == '-' || c == ':' || c == '[' || c == ']';
  });
  return plain ? std::string(v) : std::string();
}
// Messages above the protocol's limit are still read (up to this factor more) so that
// they can be answered with a precise too_large error; beyond it Beast closes the
// connection with close code 1009 (message too big).
constexpr std::size_t kHardReadFactor = 16;
}  // namespace

struct Server::Impl {
  ServerOptions opt;
  // Declared before the I/O objects so that it outlives them: destroying the io_context
  // destroys pending handlers, whose sessions unregister themselves from this map.
  std::unordered_map<frame::SessionId, std::weak_ptr<WsSession>> sessions;  // I/O thread only
  Metrics metrics;                                                          // I/O thread only
  SteadyClock clock;
  SessionContext ctx;  // I/O thread only
  // Connections (I/O thread only), before the I/O objects too: the sessions that hold
  // them go when the io_context does. How many are held, the cap, and those waiting for a
  // request, oldest first, with their count per address.
  std::size_t connections = 0;
  std::size_t connection_cap = 0;
  std::list<std::weak_ptr<HttpSession>> waiting;
  std::unordered_map<std::string, std::size_t> waiting_by_address;
  int reserve_fd = -1;  // given up for a moment when accept finds no descriptor left
  std::chrono::steady_clock::time_point last_refusal_log{};
  std::uint64_t refusals_unlogged = 0;
  // Wrong tokens by client address: how many in a row, and until when its upgrades wait.
  struct WrongTokens {
    int count = 0;
    std::chrono::steady_clock::time_point until{};
  };
  std::unordered_map<std::string, WrongTokens> wrong_tokens;
  std::chrono::steady_clock::time_point last_wrong_token_log{};
  std::uint64_t wrong_tokens_unlogged = 0;
  net::io_context ioc{1};
  tcp::acceptor acceptor{ioc};
  net::signal_set signals{ioc, SIGINT, SIGTERM};
  net::steady_timer stop_timer{ioc};
  net::steady_timer accept_timer{ioc};
  frame::SessionId next_session = 1;
  bool stopping = false;

  Impl(const ServerOptions& o, frame::RenderBackend& r) : opt(o) {
    ctx.options = o.session;
    ctx.options.server_name = kServerName;
    ctx.render = &r;
    ctx.scenes = o.scenes;
    ctx.first_scene = o.scene;
    ctx.clock = &clock;
    ctx.metrics = &metrics;
    ctx.sessions_open = [this] { return static_cast<std::uint64_t>(sessions.size()); };
    ctx.admit = [this] { return authenticated_sessions() < opt.max_sessions; };
  }
  ~Impl() {
    if (reserve_fd >= 0) ::close(reserve_fd);
  }
  void do_accept();
  // The host memory of the scenes in memory: the first scene and the registry's.
  std::vector<SceneMemory> scene_memory() const {
    std::vector<std::shared_ptr<const frame::LoadedScene>> scenes;
    if (ctx.scenes) scenes = ctx.scenes->loaded_scenes();
    if (ctx.first_scene &&
        std::none_of(scenes.begin(), scenes.end(), [&](const auto& s) { return s->name == ctx.first_scene->name; })) {
      scenes.insert(scenes.begin(), ctx.first_scene);
    }
    std::vector<SceneMemory> out;
    for (const auto& s : scenes) out.push_back({s->name, frame::host_memory(*s)});
    return out;
  }
  void on_accept(tcp::socket socket);
  void accept_without_descriptors();
  void shutdown();
  [[nodiscard]] std::size_t authenticated_sessions() const;
  // Closes the oldest connection waiting for a request (of `address` only, when given);
  // false when there is none.
  bool evict_waiting(const std::string* address);
  // Closes the oldest WebSocket that has not said hello (of `address` only, when given).
  bool evict_preauth(const std::string* address);
  void log_refusal(const std::string& why);
  void note_wrong_token(const std::string& address);
  // Whether an HTTP request's Host names this server: loopback, the listen address, or a
  // host of --allow-origin (any, when it listens on a wildcard address).
  [[nodiscard]] bool host_allowed(std::string_view host) const;
  // Seconds an upgrade from `address` must still wait (0: none).
  [[nodiscard]] long wrong_token_wait(const std::string& address);
};

namespace {

// One held TCP connection, counted while it lives; the HTTP session hands it to the
// WebSocket session it upgrades to.
struct ConnectionSlot {
  explicit ConnectionSlot(Server::Impl& s) : srv(s) { srv.metrics.connections_open = ++srv.connections; }
  ~ConnectionSlot() { srv.metrics.connections_open = --srv.connections; }
  ConnectionSlot(const ConnectionSlot&) = delete;
  ConnectionSlot& operator=(const ConnectionSlot&) = delete;
  Server::Impl& srv;
};

std::string address_of(const tcp::socket& s) {
  beast::error_code ec;
  const auto ep = s.remote_endpoint(ec);
  return ec ? std::string("?") : ep.address().to_string();
}

// The WebSocket transport of one Session: reads, the bounded write queue, timers, close.
class WsSession : public std::enable_shared_from_this<WsSession>, public SessionPort {
 public:
  WsSession(tcp::socket&& socket, Server::Impl& srv, frame::SessionId id, std::shared_ptr<ConnectionSlot> slot,
            std::string address)
      : ws_(std::move(socket)),
        srv_(srv),
        id_(id),
        slot_(std::move(slot)),
        address_(std::move(address)),
        logic_(id, srv.ctx, *this) {}

  [[nodiscard]] bool authenticated() const { return logic_.authenticated(); }
  [[nodiscard]] const std::string& address() const { return address_; }
  [[nodiscard]] frame::SessionId id() const { return id_; }

  /// Closes a session that has not said hello, to make room for a newer connection.
  void evict() {
    spdlog::info("session {}: closed before hello to make room for a newer connection", id_);
    ++srv_.metrics.connections_evicted;
    logic_.closed();
    close(CloseReason::kPolicy);
    beast::get_lowest_layer(ws_).cancel();
  }

  ~WsSession() override {
    srv_.sessions.erase(id_);
    srv_.metrics.sessions_open = srv_.sessions.size();
    spdlog::info("session {} closed", id_);
  }

  void run(http::request<http::string_body> req) {
    auto t = websocket::stream_base::timeout::suggested(beast::role_type::server);
    // The idle timeout is the session's own (idle_timer_): Beast's drops the TCP connection
    // with no close frame, and the client cannot tell an idle close from a network fault.
    // No keep-alive pings either: a pong would reset the timer, and a silent client that
    // answers pings (every browser does) would never be closed.
    t.idle_timeout = websocket::stream_base::none();
    t.keep_alive_pings = false;
    // The opening handshake is one write (the request is read), and a closing one waits
    // on the client's answer: 5 s for either, not Beast's 30.
    t.handshake_timeout = std::chrono::seconds(5);
    ws_.set_option(t);
    // Before hello, nothing larger than a message may be: an unauthenticated connection
    // holds no more than that.
    ws_.read_message_max(srv_.opt.session.limits.max_message_bytes);
    ws_.set_option(websocket::stream_base::decorator(
        [](websocket::response_type& res) { res.set(http::field::server, kServerName); }));
    ws_.async_accept(req, beast::bind_front_handler(&WsSession::on_accept, shared_from_this()));
  }

  /// Server shutdown: an authenticated session is told bye first.
  void shut_down() {
    if (!closing_ && !closed_) close_reason_ = "server shutting down";  // not over an idle close's
    logic_.shut_down();
  }

  // ---- SessionPort ----
  void send_text(std::string text, bool replaceable) override {
    auto bytes = std::make_shared<std::vector<std::uint8_t>>(text.begin(), text.end());
    // The last message waiting (not the one being written) gives way to a newer one.
    if (replaceable && out_.size() > (writing_ ? 1u : 0u) && out_.back().replaceable) {
      out_.back().bytes = std::move(bytes);
      return;
    }
    enqueue(Out{false, std::move(bytes), replaceable});
  }
  void send_binary(std::shared_ptr<std::vector<std::uint8_t>> bytes) override { enqueue(Out{true, std::move(bytes)}); }
  [[nodiscard]] bool frames_unwritten() const override {
    return std::any_of(out_.begin(), out_.end(), [](const Out& o) { return o.binary; });
  }

  void close(CloseReason why) override {
    if (closed_) return;
    still_timer_.cancel();
    closing_ = true;
    close_code_ = why == CloseReason::kNormal      ? websocket::close_code::normal
                  : why == CloseReason::kGoingAway ? websocket::close_code::going_away
                                                   : websocket::close_code::policy_error;
    if (!writing_) do_close(close_code_);
  }

  void arm_still_timer(std::chrono::milliseconds delay) override {
    still_timer_.expires_after(delay);
    still_timer_.async_wait([weak = weak_from_this()](beast::error_code ec) {
      auto self = weak.lock();
      if (ec || !self || self->closing_ || self->closed_) return;
      self->logic_.on_still_timer();
    });
  }
  void cancel_still_timer() override { still_timer_.cancel(); }
  void wrong_token() override { srv_.note_wrong_token(address_); }
  void right_token() override { srv_.wrong_tokens.erase(address_); }

  Poster poster() override {
    return [weak = weak_from_this(), ex = ws_.get_executor()](std::function<void(Session&)> fn) {
      net::post(ex, [weak, fn = std::move(fn)] {
        if (auto self = weak.lock()) fn(self->logic_);
      });
    };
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
      if (timer_ec || !self || self->logic_.authenticated() || self->closing_ || self->closed_) return;
      spdlog::warn("session {}: no hello within the deadline; closing", self->id_);
      // A close frame that says why; the closing handshake is bounded (handshake_timeout).
      self->close_reason_ = "no hello within " + std::to_string(self->srv_.opt.hello_timeout.count()) + " s";
      self->logic_.closed();
      self->close(CloseReason::kPolicy);
    });
    heard_ = std::chrono::steady_clock::now();
    arm_idle_timer();
    do_read();
  }

  // Closes the session, with a close frame saying why, once the client has sent nothing
  // for the idle timeout. Frames the server sends do not count: a client must talk.
  void arm_idle_timer() {
    idle_timer_.expires_at(heard_ + srv_.opt.idle_timeout);
    idle_timer_.async_wait([weak = weak_from_this()](beast::error_code ec) {
      auto self = weak.lock();
      if (ec || !self || self->closing_ || self->closed_) return;
      if (std::chrono::steady_clock::now() < self->heard_ + self->srv_.opt.idle_timeout) {
        self->arm_idle_timer();  // heard from since the timer was set
        return;
      }
      spdlog::info("session {}: silent for {} s; closing", self->id_, self->srv_.opt.idle_timeout.count());
      self->close_reason_ = "idle for " + std::to_string(self->srv_.opt.idle_timeout.count()) + " s";
      self->logic_.shut_down("idle");  // bye, then the close frame
    });
  }

  std::string remote() {
    beast::error_code ec;
    const auto ep = beast::get_lowest_layer(ws_).socket().remote_endpoint(ec);
    return ec ? "?" : ep.address().to_string() + ":" + std::to_string(ep.port());
  }

  void do_read() { ws_.async_read(buffer_, beast::bind_front_handler(&WsSession::on_read, shared_from_this())); }

  void on_read(beast::error_code ec, std::size_t) {
    if (ec) {
      if (ec != websocket::error::closed && ec != net::error::operation_aborted) {
        spdlog::info("session {}: read ended: {}", id_, ec.message());
      }
      return;  // the session ends when the last handler releases it
    }
    heard_ = std::chrono::steady_clock::now();
    const bool was_authed = logic_.authenticated();
    try {
      if (!ws_.got_text()) {
        buffer_.consume(buffer_.size());
        logic_.on_binary();
      } else {
        const std::string text = beast::buffers_to_string(buffer_.data());
        buffer_.consume(buffer_.size());
        logic_.on_text(text);
      }
    } catch (const std::exception& e) {
      // One session's failure (out of memory, a bug) closes that session, not the server.
      spdlog::error("session {}: {}; closing it", id_, e.what());
      logic_.closed();
      close(CloseReason::kPolicy);
      return;
    }
    // A large message's buffer is not kept for the session's life.
    if (buffer_.capacity() > 2 * srv_.opt.session.limits.max_message_bytes) buffer_.shrink_to_fit();
    if (!was_authed && logic_.authenticated()) {
      hello_timer_.cancel();
      // Messages above the protocol's limit are read (up to kHardReadFactor times more)
      // to be answered with a precise too_large error.
      ws_.read_message_max(srv_.opt.session.limits.max_message_bytes * kHardReadFactor);
    }
    if (!closing_) do_read();
  }

  struct Out {
    bool binary = false;
    std::shared_ptr<std::vector<std::uint8_t>> bytes;
    bool replaceable = false;
  };

  void enqueue(Out o) {
    if (closed_) return;
    // A client that stops reading must not grow the server's memory. Bounded by bytes,
    // not by messages (counting replies as messages closed a session that sent a burst of
    // 34 small requests and read every answer): at most max_queued_text_bytes of replies
    // and max_queued_writes frames wait, and frames of max_queued_bytes in all, unless
    // the frame is the only one waiting (a 4096 x 4096 PNG alone is a reader's right).
    std::size_t frames = 0, text = 0, frame_bytes = 0;
    for (std::size_t i = writing_ ? 1 : 0; i < out_.size(); ++i) {
      if (out_[i].binary) {
        ++frames;
        frame_bytes += out_[i].bytes->size();
      } else {
        text += out_[i].bytes->size();
      }
    }
    const bool over = o.binary ? frames >= srv_.opt.max_queued_writes ||
                                     (frames > 0 && frame_bytes + o.bytes->size() > srv_.opt.max_queued_bytes)
                               : text + o.bytes->size() > srv_.opt.max_queued_text_bytes;
    if (over) {
      spdlog::warn("session {}: {} frames and {} bytes of replies queued unread; closing", id_, frames, text);
      // Keep the message being written: its buffer is in use until on_write.
      out_.erase(out_.begin() + (writing_ ? 1 : 0), out_.end());
      closing_ = true;
      aborting_ = true;  // no close handshake: it would wait on a client that does not read
      logic_.closed();
      beast::get_lowest_layer(ws_).cancel();
      return;
    }
    out_.push_back(std::move(o));
    if (!writing_) do_write();
  }

  void do_write() {
    writing_ = true;
    // A client that reads too slowly to take one message in time is dropped.
    write_timer_.expires_after(srv_.opt.write_timeout);
    write_timer_.async_wait([weak = weak_from_this()](beast::error_code ec) {
      auto self = weak.lock();
      if (ec || !self || !self->writing_) return;
      spdlog::warn("session {}: a message unwritten after {} s; closing", self->id_,
                   self->srv_.opt.write_timeout.count());
      self->closing_ = true;
      self->aborting_ = true;
      self->logic_.closed();
      beast::get_lowest_layer(self->ws_).cancel();
    });
    ws_.binary(out_.front().binary);
    ws_.async_write(net::buffer(*out_.front().bytes),
                    beast::bind_front_handler(&WsSession::on_write, shared_from_this()));
  }

  void on_write(beast::error_code ec, std::size_t) {
    writing_ = false;
    write_timer_.cancel();
    if (ec || aborting_) {
      if (aborting_) beast::get_lowest_layer(ws_).close();
      closed_ = true;
      out_.clear();
      logic_.closed();
      return;
    }
    const bool wrote_frame = !out_.empty() && out_.front().binary;
    if (!out_.empty()) out_.pop_front();
    // A render held back may start now. The render service never calls back at once (its
    // answers are posted), so nothing is sent from inside this call while writing_ is false.
    if (wrote_frame && !closing_ && !frames_unwritten()) logic_.on_frames_written();
    if (!out_.empty() && !closed_) {
      do_write();
    } else if (closing_) {
      do_close(close_code_);
    }
  }

  void do_close(websocket::close_code why) {
    if (closed_) return;
    closed_ = true;
    idle_timer_.cancel();
    ws_.async_close(websocket::close_reason(why, close_reason_), [self = shared_from_this()](beast::error_code) {});
  }

  websocket::stream<beast::tcp_stream> ws_;
  beast::flat_buffer buffer_;
  Server::Impl& srv_;
  frame::SessionId id_;
  std::shared_ptr<ConnectionSlot> slot_;
  std::string address_;
  bool closing_ = false;  // no more reads; close once the queue is written
  bool closed_ = false;   // close sent or connection failed
  bool writing_ = false;
  bool aborting_ = false;  // the client stopped reading: the connection is dropped
  websocket::close_code close_code_ = websocket::close_code::policy_error;
  std::string close_reason_;                     // the close frame's reason text, when it has one
  std::chrono::steady_clock::time_point heard_;  // the client's last message
  net::steady_timer hello_timer_{ws_.get_executor()};
  net::steady_timer still_timer_{ws_.get_executor()};  // the still frame after interactive ones
  net::steady_timer write_timer_{ws_.get_executor()};  // the message being written must go in time
  net::steady_timer idle_timer_{ws_.get_executor()};   // closes a session the client left silent
  std::deque<Out> out_;
  Session logic_;  // last: destroyed first, while the transport it names still exists
};

// Every HTTP answer carries these: the page may load only its own files and open only
// its own WebSocket, never be framed, never have its type sniffed, never leak its URL.
void set_security_headers(http::response<http::string_body>& res, const http::request<http::string_body>& req) {
  res.set("Content-Security-Policy", content_security_policy(http_host(req)));
  res.set("X-Content-Type-Options", "nosniff");
  res.set("Referrer-Policy", "no-referrer");
  res.set("X-Frame-Options", "DENY");
  res.set("Cross-Origin-Opener-Policy", "same-origin");
}

class HttpSession : public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(tcp::socket&& socket, Server::Impl& srv, std::string address)
      : stream_(std::move(socket)),
        srv_(srv),
        slot_(std::make_shared<ConnectionSlot>(srv)),
        address_(std::move(address)) {}
  ~HttpSession() { stop_waiting(); }

  void run() {
    net::dispatch(stream_.get_executor(), beast::bind_front_handler(&HttpSession::do_read, shared_from_this()));
  }

  [[nodiscard]] const std::string& address() const { return address_; }

  /// Closes a connection waiting for a request, to make room for a newer one.
  void evict() {
    stop_waiting();
    ++srv_.metrics.connections_evicted;
    beast::error_code ec;
    stream_.socket().close(ec);  // the pending read ends with operation_aborted
  }

 private:
  void do_read() {
    parser_.emplace();
    parser_->header_limit(8 * 1024);
    parser_->body_limit(8 * 1024);
    // A new connection must send its request soon; a kept-alive one may wait longer. Both
    // may give way to newer connections while they wait.
    stream_.expires_after(first_ ? std::chrono::seconds(srv_.opt.first_request_timeout) : std::chrono::seconds(30));
    first_ = false;
    srv_.waiting.push_back(weak_from_this());
    waiting_ = std::prev(srv_.waiting.end());
    ++srv_.waiting_by_address[address_];
    http::async_read(stream_, buffer_, *parser_, beast::bind_front_handler(&HttpSession::on_read, shared_from_this()));
  }

  void stop_waiting() {
    if (!waiting_) return;
    srv_.waiting.erase(*waiting_);
    waiting_.reset();
    const auto it = srv_.waiting_by_address.find(address_);
    if (it != srv_.waiting_by_address.end() && --it->second == 0) srv_.waiting_by_address.erase(it);
  }

  void on_read(beast::error_code ec, std::size_t) {
    stop_waiting();
    if (ec == http::error::end_of_stream) {
      stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
      return;
    }
    // A request that does not parse is told so (then the connection closes); a timeout
    // or a closed socket has no one to tell.
    if (ec && ec.category() == beast::error_code(http::error::header_limit).category()) {  // a parse error
      const bool headers = ec == http::error::header_limit;
      const bool body = ec == http::error::body_limit;
      return respond_malformed(headers ? http::status::request_header_fields_too_large
                               : body  ? http::status::payload_too_large
                                       : http::status::bad_request,
                               headers ? "request headers over 8 KiB\n"
                               : body  ? "request body over 8 KiB\n"
                                       : "malformed HTTP request: " + ec.message() + "\n");
    }
    if (ec) return;
    auto& req = parser_->get();
    if (websocket::is_upgrade(req)) {
      if (req.target() != "/ws") return respond(http::status::not_found, "WebSocket lives at /ws\n");
      if (srv_.stopping) return respond(http::status::service_unavailable, "shutting down\n");
      if (const auto origin = req.find(http::field::origin); origin != req.end()) {
        const std::string_view o(origin->value().data(), origin->value().size());
        if (!origin_allowed(o, srv_.opt.allowed_origins)) {
          spdlog::warn("refusing a WebSocket from origin \"{}\": not in the allowed origins (--allow-origin)",
                       printable(o));
          ++srv_.metrics.errors_by_code["forbidden_origin"];
          return respond(http::status::forbidden, "origin not allowed\n");
        }
      }
      if (const long wait = srv_.wrong_token_wait(address_); wait > 0) {
        ++srv_.metrics.wrong_token_pauses;
        return respond(http::status::too_many_requests,
                       "too many wrong tokens from this address; try again in " + std::to_string(wait) + " s\n");
      }
      if (srv_.authenticated_sessions() >= srv_.opt.max_sessions) {
        spdlog::warn("refusing a session: {} authenticated sessions open (limit)", srv_.authenticated_sessions());
        return respond(http::status::service_unavailable, "too many sessions\n");
      }
      // Sessions that have not said hello hold no session slot; they have a small pool of
      // their own, of which one address takes a few, the oldest giving way to the newest.
      std::size_t preauth = 0, preauth_here = 0;
      for (const auto& [sid, weak] : srv_.sessions) {
        const auto ws = weak.lock();
        if (!ws || ws->authenticated()) continue;
        ++preauth;
        preauth_here += ws->address() == address_;
      }
      if (preauth_here >= srv_.opt.max_preauth_per_address) {
        srv_.evict_preauth(&address_);
      } else if (preauth >= srv_.opt.max_preauth) {
        srv_.evict_preauth(nullptr);
      }
      stream_.expires_never();
      const frame::SessionId id = srv_.next_session++;
      auto s = std::make_shared<WsSession>(stream_.release_socket(), srv_, id, slot_, address_);
      srv_.sessions[id] = s;
      s->run(parser_->release());
      return;
    }
    if (req.method() != http::verb::get && req.method() != http::verb::head) {
      return respond(http::status::method_not_allowed, "only GET\n");
    }
    if (req.target() == "/healthz") return respond(http::status::ok, "ok\n");
    // A page of another site whose name was made to resolve to this address (DNS
    // rebinding) sends its own Host: it gets neither the counters nor the viewer.
    if (const auto host = req.find(http::field::host);
        host != req.end() && !srv_.host_allowed(std::string_view(host->value().data(), host->value().size()))) {
      return respond(http::status::misdirected_request, "this server does not answer to that Host\n");
    }
    if (req.target() == "/metrics") {
      return respond(http::status::ok, to_prometheus(srv_.metrics, srv_.scene_memory(), srv_.ctx.render->gpu_memory()),
                     "text/plain; version=0.0.4");
    }
    const std::string_view target(req.target().data(), req.target().size());
    if (const client_web::Asset* a = client_web::find_asset(target)) return serve_asset(*a);
    respond(http::status::not_found, "not found\n");
  }

  // A file of the web viewer. Its ETag is a digest of its bytes: a browser revalidates on
  // every load (no-cache) and gets 304 without a body while the server binary is the same.
  void serve_asset(const client_web::Asset& a) {
    const auto& req = parser_->get();
    if (const auto inm = req.find(http::field::if_none_match); inm != req.end()) {
      const std::string_view v(inm->value().data(), inm->value().size());
      if (v.find(a.etag) != std::string_view::npos || v == "*") {
        return respond(http::status::not_modified, "", nullptr, &a);
      }
    }
    respond(http::status::ok, std::string(reinterpret_cast<const char*>(a.bytes.data()), a.bytes.size()),
            std::string(a.content_type).c_str(), &a);
  }

  void respond_malformed(http::status status, std::string body) {
    auto res = std::make_shared<http::response<http::string_body>>(status, 11);
    res->set(http::field::server, kServerName);
    res->set(http::field::content_type, "text/plain; charset=utf-8");
    res->set(http::field::cache_control, "no-store");
    res->set("X-Content-Type-Options", "nosniff");
    res->keep_alive(false);
    res->body() = std::move(body);
    res->prepare_payload();
    stream_.expires_after(std::chrono::seconds(5));
    http::async_write(stream_, *res, [self = shared_from_this(), res](beast::error_code ec, std::size_t) {
      self->stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
    });
  }

  void respond(http::status status, std::string body, const char* content_type = "text/plain; charset=utf-8",
               const client_web::Asset* asset = nullptr) {
    auto res = std::make_shared<http::response<http::string_body>>(status, parser_->get().version());
    res->set(http::field::server, kServerName);
    if (content_type) res->set(http::field::content_type, content_type);
    set_security_headers(*res, parser_->get());
    if (asset) {
      res->set(http::field::etag, std::string(asset->etag));
      res->set(http::field::cache_control, "no-cache");
    } else {
      res->set(http::field::cache_control, "no-store");
    }
    res->keep_alive(parser_->get().keep_alive() && status != http::status::service_unavailable);
    res->body() = std::move(body);
    if (status == http::status::not_modified) {
      res->content_length(boost::none);  // a 304 has no body and names no length
    } else {
      res->prepare_payload();
    }
    if (parser_->get().method() == http::verb::head) res->body().clear();  // length stays
    http::async_write(stream_, *res, [self = shared_from_this(), res](beast::error_code ec, std::size_t) {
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
  std::shared_ptr<ConnectionSlot> slot_;
  std::string address_;
  bool first_ = true;
  std::optional<std::list<std::weak_ptr<HttpSession>>::iterator> waiting_;  // in srv_.waiting
};

}  // namespace

void Server::Impl::do_accept() {
  acceptor.async_accept(net::make_strand(ioc), [this](beast::error_code ec, tcp::socket socket) {
    if (!acceptor.is_open()) return;
    if (ec == net::error::no_descriptors || ec.value() == ENFILE) {
      accept_without_descriptors();
      do_accept();
      return;
    }
    if (ec) {
      // Anything else: retry after a pause rather than spin.
      spdlog::warn("accept: {}; retrying in 100 ms", ec.message());
      accept_timer.expires_after(std::chrono::milliseconds(100));
      accept_timer.async_wait([this](beast::error_code e) {
        if (!e) do_accept();
      });
      return;
    }
    on_accept(std::move(socket));
    do_accept();
  });
}

void Server::Impl::on_accept(tcp::socket socket) {
  std::string address = address_of(socket);
  // At the cap, the oldest connection that waits (for a request, or for hello) gives way:
  // idle sockets cannot keep the port from those that talk.
  if (connections >= connection_cap && !evict_waiting(nullptr) && !evict_preauth(nullptr)) {
    ++metrics.connections_refused;
    log_refusal(std::to_string(connections) + " connections open, the cap, and none waiting");
    return;  // the socket closes here
  }
  if (const auto it = waiting_by_address.find(address);
      it != waiting_by_address.end() && it->second >= opt.max_waiting_per_address) {
    evict_waiting(&address);
  }
  // Frames and replies are written whole, one message at a time: without TCP_NODELAY,
  // Nagle's algorithm held a frame's last segment until the client's delayed ACK, about
  // 40 ms a JPEG frame over loopback (development runs of bench/latency_bench.sh; see
  // docs/design.md, "Serving").
  beast::error_code nodelay_ec;
  socket.set_option(tcp::no_delay(true), nodelay_ec);  // a failure only costs latency
  std::make_shared<HttpSession>(std::move(socket), *this, std::move(address))->run();
}

// No descriptor left for the connection the kernel holds: free the reserve, take the
// connection and close it at once (else accept fails again at once, and the port answers
// nobody), then hold the reserve again.
void Server::Impl::accept_without_descriptors() {
  ++metrics.connections_refused;
  if (reserve_fd >= 0) {
    ::close(reserve_fd);
    const int fd = ::accept4(acceptor.native_handle(), nullptr, nullptr, SOCK_NONBLOCK | SOCK_CLOEXEC);
    if (fd >= 0) ::close(fd);
    reserve_fd = ::open("/dev/null", O_RDONLY | O_CLOEXEC);
  }
  log_refusal("no file descriptor left (RLIMIT_NOFILE)");
}

void Server::Impl::log_refusal(const std::string& why) {
  // One line a second at most, with the count since the last: a flood must not flood the log.
  const auto now = std::chrono::steady_clock::now();
  ++refusals_unlogged;
  if (now - last_refusal_log < std::chrono::seconds(1)) return;
  spdlog::warn("refused {} connection(s): {}", refusals_unlogged, why);
  refusals_unlogged = 0;
  last_refusal_log = now;
}

bool Server::Impl::host_allowed(std::string_view host) const {
  if (opt.host == "0.0.0.0" || opt.host == "::" || opt.host.empty()) return true;
  std::string h(host);
  std::transform(h.begin(), h.end(), h.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  // Without its port: the port a client reached is this one whatever it says.
  if (!h.empty() && h.front() == '[') {
    const auto close = h.find(']');
    h = close == std::string::npos ? h : h.substr(0, close + 1);
  } else if (const auto colon = h.rfind(':'); colon != std::string::npos) {
    h = h.substr(0, colon);
  }
  if (h == "127.0.0.1" || h == "localhost" || h == "[::1]") return true;
  std::string listen = opt.host;
  if (listen.find(':') != std::string::npos && listen.front() != '[') listen = "[" + listen + "]";
  if (h == listen) return true;
  return std::any_of(opt.allowed_origins.begin(), opt.allowed_origins.end(), [&](const std::string& origin) {
    std::string o = origin;
    std::transform(o.begin(), o.end(), o.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    const auto scheme = o.find("://");
    o = scheme == std::string::npos ? o : o.substr(scheme + 3);
    o = o.substr(0, o.find('/'));
    if (!o.empty() && o.front() == '[') return o.substr(0, o.find(']') + 1) == h;
    return o.substr(0, o.rfind(':') == std::string::npos ? o.size() : o.rfind(':')) == h;
  });
}

void Server::Impl::note_wrong_token(const std::string& address) {
  const auto now = std::chrono::steady_clock::now();
  if (wrong_tokens.size() > 100000) wrong_tokens.clear();  // a bound on memory, whatever the addresses
  WrongTokens& w = wrong_tokens[address];
  ++w.count;
  if (w.count > opt.free_wrong_tokens) {
    const int doublings = std::min(w.count - opt.free_wrong_tokens - 1, 30);
    const auto pause =
        std::min<std::chrono::seconds>(std::chrono::seconds(std::int64_t{1} << doublings), opt.max_wrong_token_pause);
    w.until = now + pause;
  }
  // One line a second at most: a guessing client must not flood the log either.
  ++wrong_tokens_unlogged;
  if (now - last_wrong_token_log >= std::chrono::seconds(1)) {
    spdlog::warn("{} hello(s) with a wrong access token; the last from {} ({} in a row)", wrong_tokens_unlogged,
                 address, w.count);
    wrong_tokens_unlogged = 0;
    last_wrong_token_log = now;
  }
}

long Server::Impl::wrong_token_wait(const std::string& address) {
  const auto it = wrong_tokens.find(address);
  if (it == wrong_tokens.end()) return 0;
  const auto left = it->second.until - std::chrono::steady_clock::now();
  if (left <= std::chrono::steady_clock::duration::zero()) return 0;
  return std::max<long>(1, static_cast<long>(std::chrono::ceil<std::chrono::seconds>(left).count()));
}

std::size_t Server::Impl::authenticated_sessions() const {
  std::size_t n = 0;
  for (const auto& [id, weak] : sessions) {
    const auto s = weak.lock();
    n += s && s->authenticated();
  }
  return n;
}

bool Server::Impl::evict_waiting(const std::string* address) {
  for (auto it = waiting.begin(); it != waiting.end();) {
    const auto s = it->lock();
    if (!s) {
      it = waiting.erase(it);
      continue;
    }
    if (!address || s->address() == *address) {
      s->evict();
      return true;
    }
    ++it;
  }
  return false;
}

bool Server::Impl::evict_preauth(const std::string* address) {
  std::shared_ptr<WsSession> oldest;
  for (const auto& [id, weak] : sessions) {
    const auto s = weak.lock();
    if (!s || s->authenticated() || (address && s->address() != *address)) continue;
    if (!oldest || s->id() < oldest->id()) oldest = s;
  }
  if (!oldest) return false;
  oldest->evict();
  return true;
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

Server::Server(const ServerOptions& opt, frame::RenderBackend& render) : impl_(std::make_unique<Impl>(opt, render)) {
  // Names such as "localhost" resolve; the first address is used.
  tcp::resolver resolver(impl_->ioc);
  const auto results =
      resolver.resolve(opt.host, std::to_string(opt.port), tcp::resolver::passive | tcp::resolver::numeric_service);
  if (results.empty()) throw std::runtime_error("--listen: cannot resolve " + opt.host);
  const tcp::endpoint ep = results.begin()->endpoint();
  impl_->acceptor.open(ep.protocol());
  impl_->acceptor.set_option(net::socket_base::reuse_address(true));
  impl_->acceptor.bind(ep);
  impl_->acceptor.listen(net::socket_base::max_listen_connections);
  // Descriptors: raise the soft limit to the hard one, keep a reserve for the server's own
  // files (scenes, bundles, EGL, logs) and one spare, and cap the connections below it.
  rlimit rl{};
  std::size_t soft = 1024;
  if (::getrlimit(RLIMIT_NOFILE, &rl) == 0) {
    if (rl.rlim_cur < rl.rlim_max) {
      rlimit raised = rl;
      raised.rlim_cur = std::min<rlim_t>(rl.rlim_max, rlim_t{1} << 20);
      if (::setrlimit(RLIMIT_NOFILE, &raised) == 0) rl = raised;
    }
    soft = rl.rlim_cur == RLIM_INFINITY ? std::size_t{1} << 20 : static_cast<std::size_t>(rl.rlim_cur);
  }
  const std::size_t reserve = std::max<std::size_t>(64, soft / 8);
  impl_->connection_cap = soft > reserve + 16 ? soft - reserve : 16;
  if (opt.max_connections > 0) impl_->connection_cap = std::min(impl_->connection_cap, opt.max_connections);
  impl_->reserve_fd = ::open("/dev/null", O_RDONLY | O_CLOEXEC);
  spdlog::info("connections: at most {} at once (file descriptors: {})", impl_->connection_cap, soft);
  // The server's own pages are always let in: over loopback, and at the address it
  // listens on (the one it prints for the viewer); --allow-origin adds to them.
  const std::string p = std::to_string(port());
  auto& allowed = impl_->opt.allowed_origins;
  for (std::string h : {std::string("127.0.0.1"), std::string("localhost"), std::string("[::1]"), opt.host}) {
    if (h == "0.0.0.0" || h == "::" || h.empty()) continue;
    if (h.find(':') != std::string::npos && h.front() != '[') h = "[" + h + "]";
    allowed.push_back("http://" + h + ":" + p);
  }
}

Server::~Server() = default;

std::string content_security_policy(std::string_view host) {
  // CSP Level 3 browsers let 'self' cover ws: and wss: of the page's own host; the
  // explicit ws:// source is for the others.
  std::string connect = "'self'";
  if (!host.empty()) connect += " ws://" + std::string(host);
  return "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' blob: data:; connect-src " + connect +
         "; base-uri 'none'; form-action 'none'; frame-ancestors 'none'";
}

bool origin_allowed(std::string_view origin, const std::vector<std::string>& allowed) {
  auto norm = [](std::string_view s) {
    while (!s.empty() && s.back() == '/') s.remove_suffix(1);
    std::string out(s);
    // Scheme and host are case-insensitive; an origin has no path.
    std::transform(out.begin(), out.end(), out.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    return out;
  };
  const std::string o = norm(origin);
  return std::any_of(allowed.begin(), allowed.end(), [&](const std::string& a) { return norm(a) == o; });
}

std::uint16_t Server::port() const {
  return impl_->acceptor.local_endpoint().port();
}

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
