// The network front: HTTP and WebSocket on one port (Boost.Beast). GET /healthz, and the
// Protocol v1 WebSocket on /ws. One I/O thread; rendering happens on RenderService's thread.
#pragma once

#include "vlic/protocol/codec.h"
#include "vlic/renderer/view_state.h"
#include "vlic/server/render_service.h"

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace vlic::server {

struct ServerOptions {
  std::string host = "127.0.0.1";
  std::uint16_t port = 8765;         // 0 picks a free port; see Server::port()
  std::string token;                 // the access token every hello must carry
  protocol::Limits limits;
  std::size_t max_sessions = 64;     // WebSocket sessions at once, >= 1
  std::size_t max_queued_writes = 16;  // outgoing messages per session before it is closed
  std::chrono::seconds idle_timeout{300};  // a session silent this long is closed
  std::chrono::seconds hello_timeout{10};  // a session without hello this long is closed
  // After an interactive (reduced) frame, a session that asks for no newer frame this long
  // gets the full-size still frame of its latest view by itself.
  std::chrono::milliseconds still_delay{300};
  std::string scene_name;            // reported in welcome
  protocol::SceneInfo scene_info;    // answered to scene_info
  renderer::Camera initial_camera;   // every session starts here
  std::string aux_name;              // the scalar of voi and fusion ("speed"); empty: none
  double aux_scale = 0.0;            // its value at 1 (255) of the normalised aux volume
  std::vector<std::uint64_t> aux_histogram;  // 256 bins, for fusion presets
  bool has_surface = false;          // the scene has a surface to show
  TimeInfo time;                     // the scene's time surfaces (volumes 0: none)
};

class Server {
 public:
  /// Binds and listens; throws std::system_error when the address cannot be bound.
  Server(const ServerOptions& opt, RenderService& render);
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
