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

#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <span>
#include <string>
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
inline int run_process(const std::vector<std::string>& args, std::string* output = nullptr) {
  int pipefd[2];
  if (::pipe(pipefd) != 0) return -1;
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_adddup2(&fa, pipefd[1], STDERR_FILENO);
  posix_spawn_file_actions_adddup2(&fa, pipefd[1], STDOUT_FILENO);  // vlic info prints to stdout
  posix_spawn_file_actions_addclose(&fa, pipefd[0]);
  std::vector<char*> argv;
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  pid_t pid = 0;
  const int rc = posix_spawn(&pid, argv[0], &fa, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  ::close(pipefd[1]);
  std::string out;
  char buf[4096];
  ssize_t n;
  while ((n = ::read(pipefd[0], buf, sizeof buf)) > 0) out.append(buf, n);
  ::close(pipefd[0]);
  if (rc != 0) return -1;
  int status = 0;
  ::waitpid(pid, &status, 0);
  if (output) *output = out;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

/// One `vlic-server serve` for the test suite, on the 48^3 scene "tiny" and a free port.
class ServerFixture : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = fs::temp_directory_path() / ("vlic-integration-" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "scenes");
    std::ofstream(dir_ / "scenes" / "tiny.json")
        << R"({"name":"tiny","resolution":[48,48,48],"lic":{"length_voxels":5,"step_voxels":0.5},
               "time_surfaces":{"seed":{"shape":"rectangle","centre":[0.5,0.275,0.5],"normal":[1,0,0],
                 "u_axis":[0,1,0],"extent":[0.45,0.9],"resolution":[4,8]},"dt":0.08,"steps":8,"substeps":1}})";
    token_file_ = (dir_ / "token").string();

    int out[2];
    ASSERT_EQ(::pipe(out), 0);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, out[1], STDOUT_FILENO);
    posix_spawn_file_actions_addclose(&fa, out[0]);
    const std::vector<std::string> args = {
        VLIC_SERVER_BIN, "--cache",  (dir_ / "cache").string(),  "serve",    "--scene",
        "tiny",          "--scenes", (dir_ / "scenes").string(), "--listen", "127.0.0.1:0",
        "--token-file",  token_file_};
    std::vector<char*> argv;
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    ASSERT_EQ(posix_spawn(&server_pid_, argv[0], &fa, nullptr, argv.data(), environ), 0);
    posix_spawn_file_actions_destroy(&fa);
    ::close(out[1]);
    // Wait for "listening on http://127.0.0.1:PORT" (the bake of 48^3 takes a second).
    FILE* f = ::fdopen(out[0], "r");
    char line[1024];
    while (std::fgets(line, sizeof line, f)) {
      const std::string s(line);
      const auto at = s.find("listening on http://127.0.0.1:");
      if (at != std::string::npos) {
        port_ = std::stoi(s.substr(at + 30));
        break;
      }
    }
    server_stdout_ = f;  // kept open so the server never writes into a closed pipe
    ASSERT_GT(port_, 0) << "server did not report its port";
    std::ifstream(token_file_) >> token_;
    ASSERT_EQ(token_.size(), 32u);
  }

  static void TearDownTestSuite() {
    if (server_pid_ > 0) {
      ::kill(server_pid_, SIGTERM);
      int status = 0;
      ::waitpid(server_pid_, &status, 0);
      EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "server did not stop cleanly";
    }
    if (server_stdout_) std::fclose(server_stdout_);
    fs::remove_all(dir_);
  }

  static std::string url() { return "ws://127.0.0.1:" + std::to_string(port_) + "/ws"; }

  static inline fs::path dir_;
  static inline std::string token_file_;
  static inline std::string token_;
  static inline pid_t server_pid_ = 0;
  static inline int port_ = 0;
  static inline FILE* server_stdout_ = nullptr;
};

/// A raw WebSocket client for sending what the CLI never would.
struct RawClient {
  net::io_context ioc;
  websocket::stream<tcp::socket> ws{ioc};
  beast::flat_buffer buf;

  explicit RawClient(int port) {
    tcp::resolver r(ioc);
    net::connect(ws.next_layer(), r.resolve("127.0.0.1", std::to_string(port)));
    ws.handshake("127.0.0.1", "/ws");
  }
  void send(const std::string& s) {
    ws.text(true);
    ws.write(net::buffer(s));
  }
  // Next message: text (returned) or binary (returns "<binary N>").
  std::string read() {
    buf.consume(buf.size());
    ws.read(buf);
    if (ws.got_binary()) return "<binary " + std::to_string(buf.size()) + ">";
    return beast::buffers_to_string(buf.data());
  }
  protocol::ErrorReply read_error() {
    const std::string s = read();
    auto d = protocol::decode_reply(s);
    EXPECT_TRUE(std::holds_alternative<protocol::Reply>(d)) << s;
    if (!std::holds_alternative<protocol::Reply>(d)) return {};
    auto& rep = std::get<protocol::Reply>(d);
    EXPECT_TRUE(std::holds_alternative<protocol::ErrorReply>(rep.body)) << s;
    if (!std::holds_alternative<protocol::ErrorReply>(rep.body)) return {};
    return std::get<protocol::ErrorReply>(rep.body);
  }
};

/// The image of the next binary frame of `c`, decoded to RGBA.
inline std::vector<std::uint8_t> read_frame_pixels(RawClient& c, int& w, int& h) {
  const std::string s = c.read();
  EXPECT_EQ(s.rfind("<binary ", 0), 0u) << s;
  auto d = protocol::decode_frame(std::span<const std::uint8_t>(
      static_cast<const std::uint8_t*>(c.buf.data().data()), c.buf.size()));
  if (!std::holds_alternative<protocol::Frame>(d)) return {};
  const auto img = std::get<protocol::Frame>(d).image;
  OIIO::Filesystem::IOMemReader mem(img.data(), img.size());
  auto in = OIIO::ImageInput::open("frame.png", nullptr, &mem);
  if (!in) return {};
  w = in->spec().width;
  h = in->spec().height;
  std::vector<std::uint8_t> px(std::size_t(w) * h * in->spec().nchannels);
  in->read_image(0, 0, 0, -1, OIIO::TypeDesc::UINT8, px.data());
  return px;
}

/// "ok", "error CODE: MESSAGE", "other" or "undecodable" for a text reply.
inline std::string reply_type(const std::string& s) {
  auto d = protocol::decode_reply(s);
  if (!std::holds_alternative<protocol::Reply>(d)) return "undecodable";
  return std::visit(
      [](const auto& b) -> std::string {
        using T = std::decay_t<decltype(b)>;
        if constexpr (std::is_same_v<T, protocol::Ok>)
          return "ok";
        else if constexpr (std::is_same_v<T, protocol::ErrorReply>)
          return "error " + b.code + ": " + b.message;
        else
          return "other";
      },
      std::get<protocol::Reply>(d).body);
}

}  // namespace vlic::itest
