// The network front: HTTP and WebSocket on one port (Boost.Beast). GET /healthz,
// GET /metrics, the web viewer's files (GET /, GET /NAME), and the Protocol v1 WebSocket
// on /ws. One I/O thread; rendering happens on frame::RenderService's thread.
#pragma once

#include "vlic/frame/render_job.h"
#include "vlic/protocol/codec.h"
#include "vlic/renderer/view_state.h"
#include "vlic/server/scene_registry.h"
#include "vlic/server/session.h"

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

namespace vlic::server {

struct ServerOptions {
  std::string host = "127.0.0.1";
  std::uint16_t port = 8765;      // 0 picks a free port; see Server::port()
  SessionOptions session;         // token, limits, still delay, request rate
  std::size_t max_sessions = 64;  // authenticated WebSocket sessions at once, >= 1
  // WebSockets that have not said hello yet hold no session slot: at most this many at
  // once, of one client address at most `max_preauth_per_address`; beyond, the oldest of
  // that address (when it is at its limit), else the oldest of all, is closed to make room.
  std::size_t max_preauth = 32;
  std::size_t max_preauth_per_address = 8;
  // TCP connections at once (HTTP and WebSocket): 0 takes RLIMIT_NOFILE (raised to its hard
  // limit, at most 2^20, where allowed) less a reserve for the server's own files, so that
  // accept never runs out of descriptors; a larger value is lowered to that. At the cap,
  // the oldest connection waiting for a request (or for hello) is closed to make room; one
  // address holds at most `max_waiting_per_address` connections waiting for a request.
  std::size_t max_connections = 0;
  std::size_t max_waiting_per_address = 32;
  std::chrono::seconds first_request_timeout{5};  // a new connection must send its request by then
  // Wrong tokens: after `free_wrong_tokens` of one address, its WebSocket upgrades are
  // answered 429 for a pause that doubles with each further one (1 s, 2 s, ... up to
  // `max_wrong_token_pause`). A right hello from the address forgets them.
  int free_wrong_tokens = 5;
  std::chrono::seconds max_wrong_token_pause{60};
  std::size_t max_queued_writes = 16;                        // outgoing frames waiting per session before it is closed
  std::size_t max_queued_text_bytes = std::size_t{1} << 20;  // and bytes of text replies waiting
  std::size_t max_queued_bytes = std::size_t{8} << 20;       // and bytes of frames, beyond the first
  std::chrono::seconds idle_timeout{300};                    // a session silent this long is closed
  std::chrono::seconds hello_timeout{5};                     // a session without hello this long is closed
  std::chrono::seconds write_timeout{30};  // one outgoing message unwritten this long: the session is dropped
  // Browsers send Origin with a WebSocket upgrade: one that is not this server's own page
  // (http://127.0.0.1:PORT, http://localhost:PORT, http://[::1]:PORT and, unless it is a
  // wildcard, http://HOST:PORT of the listen address) nor in this list is refused (403).
  // Clients that send no Origin (the CLI, scripts) are not affected.
  std::vector<std::string> allowed_origins;
  std::shared_ptr<const frame::LoadedScene> scene;  // every session starts with it
  SceneRegistry* scenes = nullptr;                  // load_scene and scene_list; null: only `scene`
};

/// Whether a WebSocket upgrade with this Origin header value may go on: one equal to an
/// allowed origin (compared case-insensitively, trailing slashes ignored). An upgrade
/// with no Origin header (not a browser) goes on without this check.
[[nodiscard]] bool origin_allowed(std::string_view origin, const std::vector<std::string>& allowed);

/// The Content-Security-Policy of every HTTP answer to a request that parses: scripts and
/// styles of the server's own origin only, images of it and of blob: and data: URLs, and
/// WebSockets to it (`host`: the request's Host header when it is a plain host[:port], or
/// empty); no frames, forms, plugins or other origins.
[[nodiscard]] std::string content_security_policy(std::string_view host);

class Server {
 public:
  /// Binds and listens; throws std::system_error when the address cannot be bound.
  Server(const ServerOptions& opt, frame::RenderBackend& render);
  ~Server();
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  [[nodiscard]] std::uint16_t port() const;
  /// Serves until stop() or SIGINT/SIGTERM. Blocks the calling thread.
  void run();
  /// Stops accepting, closes every session; safe from any thread.
  void stop();

  struct Impl;  // opaque; public only so that the sessions in server.cpp can name it

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace vlic::server
