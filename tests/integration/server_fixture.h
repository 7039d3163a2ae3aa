// What the integration tests share: the real `vlic-server serve` on a tiny scene over
// loopback, a raw WebSocket client, and helpers to run the CLI and read frames.
#pragma once

#include "vlic/protocol/codec.h"

#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>
#include <gtest/gtest.h>
#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <optional>
#include <span>
#include <sstream>
#include <string>
#include <thread>
#include <variant>
#include <vector>

extern char** environ;

namespace vlic::itest {

namespace fs = std::filesystem;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
namespace http = beast::http;
namespace net = boost::asio;
using tcp = net::ip::tcp;

/// Runs `args` (args[0] a path) to completion; its stdout and stderr go to `output`.
/// Returns the exit status, or -1 when it could not be started or did not exit.
int run_process(const std::vector<std::string>& args, std::string* output = nullptr);

/// One `vlic-server serve` per test suite, on the 48^3 scene "tiny" and a free port. A
/// suite that wants a server of its own derives from this class.
class ServerFixture : public ::testing::Test {
 protected:
  static void SetUpTestSuite();

  static void TearDownTestSuite();

  /// The server's log so far (its stderr), when capture_log_ was set.
  static std::string server_log();

  static std::string url() { return "ws://127.0.0.1:" + std::to_string(port_) + "/ws"; }

  static inline fs::path dir_;
  static inline std::string token_file_;
  static inline std::string token_;
  static inline pid_t server_pid_ = 0;
  static inline int port_ = 0;
  static inline FILE* server_stdout_ = nullptr;
  static inline std::string viewer_line_;              // "vlic-server: open http://...#token=..."
  static inline std::vector<std::string> extra_args_;  // more `serve` flags, set before SetUpTestSuite
  // A command the server runs under (its path first), e.g. prlimit: set before SetUpTestSuite.
  static inline std::vector<std::string> prefix_args_;
  // The server's stderr goes to dir_/server.log (server_log()): set before SetUpTestSuite.
  static inline bool capture_log_ = false;
};

/// A raw WebSocket client for sending what the CLI never would.
struct RawClient {
  net::io_context ioc;
  websocket::stream<tcp::socket> ws{ioc};
  beast::flat_buffer buf;

  /// `receive_buffer_bytes` > 0 sets the socket's receive buffer (SO_RCVBUF) before it
  /// connects: a small one makes the server's writes stall as soon as the client stops
  /// reading, whatever the host's TCP tuning.
  explicit RawClient(int port, int receive_buffer_bytes = 0);
  void send(const std::string& s);
  /// send() for a peer that may have gone: a failure is returned, not thrown.
  beast::error_code try_send(const std::string& s);
  /// hello with `token`, expecting welcome.
  void hello(const std::string& token);
  // Next message: text (returned) or binary (returns "<binary N>").
  std::string read();
  /// read(), waiting at most `timeout`: `ec` is set when the read failed, and is
  /// net::error::timed_out when no whole message came in time (the stream is then
  /// unusable).
  std::string read_for(std::chrono::milliseconds timeout, beast::error_code& ec);
  /// Waits at most `timeout` for the first bytes of the next WebSocket frame to arrive
  /// and leaves the rest unread; false when nothing came.
  bool await_bytes(std::chrono::milliseconds timeout);
  /// Reads and discards raw bytes, past any WebSocket framing, until the connection ends
  /// (`ec` says how) or `timeout` passes (`ec` is net::error::timed_out); returns the
  /// number of bytes read.
  std::size_t drain_for(std::chrono::milliseconds timeout, beast::error_code& ec);
  /// Drops the connection with a TCP reset: no close handshake, no FIN.
  void abort();
  protocol::ErrorReply read_error();
  /// The binary frame read last, decoded (its image points into `buf`).
  std::optional<protocol::Frame> frame() const;

 private:
  std::string message() const;
  // Runs the pending operation until `done` or `timeout`; a late one is cancelled.
  bool run_for(std::chrono::milliseconds timeout, const bool& done);
};

/// A PNG decoded to 8 bits per channel (all its channels); empty when undecodable.
std::vector<std::uint8_t> decode_image(std::span<const std::uint8_t> bytes, int& w, int& h);

/// The image of the next binary frame of `c`, decoded to RGBA.
std::vector<std::uint8_t> read_frame_pixels(RawClient& c, int& w, int& h);

/// "ok", "error CODE: MESSAGE", "other" or "undecodable" for a text reply.
std::string reply_type(const std::string& s);

/// GET `target` from the server on a fresh connection.
http::response<http::string_body> http_get(int port, const std::string& target);

/// Writes `request` as it is on a fresh connection and reads until the server closes it:
/// the status line of the answer ("" when none came).
std::string http_status_line(int port, const std::string& request);

// The value of the unlabelled metric `name` in Prometheus text, or -1.
long metric(const std::string& text, const std::string& name);

// Waits until the server counts `n` open sessions: it closes them asynchronously, after
// the connection has gone.
bool wait_for_sessions_open(int port, long n, std::chrono::seconds timeout);

}  // namespace vlic::itest
