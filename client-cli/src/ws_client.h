// A blocking WebSocket client of Protocol v1 for the CLI (Boost.Beast, one connection).
#pragma once

#include "vlic/protocol/codec.h"

#include <chrono>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace vlic::cli {

/// The connection failed or timed out.
class ConnectError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// The server answered with an error reply.
class ServerError : public std::runtime_error {
 public:
  ServerError(std::string code, const std::string& message)
      : std::runtime_error(code + ": " + message), code_(std::move(code)) {}
  [[nodiscard]] const std::string& code() const { return code_; }

 private:
  std::string code_;
};

/// The server sent something this client cannot read.
class ProtocolViolation : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct Url {
  std::string host;
  std::string port;
  std::string path;
};

/// Parses ws://HOST:PORT/PATH (port defaults to 80, path to /ws). Throws std::invalid_argument.
[[nodiscard]] Url parse_url(const std::string& url);

class WsClient {
 public:
  WsClient(const Url& url, std::chrono::milliseconds timeout);
  ~WsClient();
  WsClient(const WsClient&) = delete;
  WsClient& operator=(const WsClient&) = delete;

  /// Sends a request and waits for its text reply; throws ServerError for an error reply.
  /// Progress messages of the request (load_scene's bake) go to `on_progress`.
  protocol::Reply call(const protocol::Request& req,
                       const std::function<void(const protocol::Progress&)>& on_progress = {});
  /// Sends a render request and waits for its frame (the image bytes) or error reply.
  std::vector<std::uint8_t> render(const protocol::Request& req, protocol::FrameHeader& header);
  /// Bytes of the binary message of the frame render() last returned (length prefix,
  /// header and image); 0 before the first frame.
  [[nodiscard]] std::size_t last_frame_bytes() const;
  /// Closes the WebSocket politely.
  void close();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// A connected, greeted session with a view applied: the client, the id its next request
/// takes, and the render request that view asks for.
struct Session {
  std::unique_ptr<WsClient> client;
  std::int64_t next_id = 1;
  protocol::RenderCmd rc;
};

}  // namespace vlic::cli
