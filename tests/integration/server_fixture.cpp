// The integration tests' shared code, compiled once: the server fixture, the raw
// WebSocket client and the HTTP helpers (server_fixture.h).
#include "server_fixture.h"

namespace vlic::itest {

int run_process(const std::vector<std::string>& args, std::string* output) {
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

void ServerFixture::SetUpTestSuite() {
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
  if (capture_log_) {
    posix_spawn_file_actions_addopen(&fa, STDERR_FILENO, (dir_ / "server.log").c_str(), O_WRONLY | O_CREAT | O_TRUNC,
                                     0600);
  }
  std::vector<std::string> args = {VLIC_SERVER_BIN, "--cache",  (dir_ / "cache").string(),  "serve",    "--scene",
                                   "tiny",          "--scenes", (dir_ / "scenes").string(), "--listen", "127.0.0.1:0",
                                   "--token-file",  token_file_};
  args.insert(args.end(), extra_args_.begin(), extra_args_.end());
  args.insert(args.begin(), prefix_args_.begin(), prefix_args_.end());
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
  // Then the CLI's and the browser's lines (printed at once after it).
  for (int i = 0; i < 2 && std::fgets(line, sizeof line, f); ++i) {
    std::string s(line);
    if (!s.empty() && s.back() == '\n') s.pop_back();
    if (s.rfind("vlic-server: open ", 0) == 0) viewer_line_ = s;
  }
  server_stdout_ = f;  // kept open so the server never writes into a closed pipe
  ASSERT_GT(port_, 0) << "server did not report its port";
  std::ifstream(token_file_) >> token_;
  ASSERT_EQ(token_.size(), 32u);
}

void ServerFixture::TearDownTestSuite() {
  if (server_pid_ > 0) {
    ::kill(server_pid_, SIGTERM);
    int status = 0;
    ::waitpid(server_pid_, &status, 0);
    EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "server did not stop cleanly";
  }
  if (server_stdout_) std::fclose(server_stdout_);
  fs::remove_all(dir_);
  // The next suite starts its own server from nothing.
  server_pid_ = 0;
  server_stdout_ = nullptr;
  port_ = 0;
  token_.clear();
  extra_args_.clear();
  prefix_args_.clear();
  capture_log_ = false;
}

std::string ServerFixture::server_log() {
  std::ifstream in(dir_ / "server.log");
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

RawClient::RawClient(int port, int receive_buffer_bytes) {
  tcp::resolver r(ioc);
  const auto endpoints = r.resolve("127.0.0.1", std::to_string(port));
  if (receive_buffer_bytes > 0) {
    ws.next_layer().open(endpoints.begin()->endpoint().protocol());
    ws.next_layer().set_option(net::socket_base::receive_buffer_size(receive_buffer_bytes));
    ws.next_layer().connect(*endpoints.begin());
  } else {
    net::connect(ws.next_layer(), endpoints);
  }
  ws.handshake("127.0.0.1", "/ws");
  // Beast's 16 MB default would refuse a large PNG; the server allows 4096 x 4096.
  ws.read_message_max(std::size_t{4096} * 4096 * 4 + 4096);
}
void RawClient::send(const std::string& s) {
  ws.text(true);
  ws.write(net::buffer(s));
}
beast::error_code RawClient::try_send(const std::string& s) {
  beast::error_code ec;
  ws.text(true);
  ws.write(net::buffer(s), ec);
  return ec;
}
void RawClient::hello(const std::string& token) {
  send(R"({"v":1,"id":0,"type":"hello","token":")" + token + R"("})");
  const std::string s = read();
  EXPECT_NE(s.find("\"welcome\""), std::string::npos) << s;
}
std::string RawClient::read() {
  buf.consume(buf.size());
  ws.read(buf);
  return message();
}
std::string RawClient::read_for(std::chrono::milliseconds timeout, beast::error_code& ec) {
  buf.consume(buf.size());
  ec = {};
  bool done = false;
  ws.async_read(buf, [&](beast::error_code e, std::size_t) {
    ec = e;
    done = true;
  });
  if (!run_for(timeout, done)) ec = net::error::timed_out;
  return ec ? std::string() : message();
}
bool RawClient::await_bytes(std::chrono::milliseconds timeout) {
  std::uint8_t b[256];
  beast::error_code ec;
  bool done = false;
  ws.next_layer().async_read_some(net::buffer(b), [&](beast::error_code e, std::size_t) {
    ec = e;
    done = true;
  });
  return run_for(timeout, done) && !ec;
}
std::size_t RawClient::drain_for(std::chrono::milliseconds timeout, beast::error_code& ec) {
  std::vector<std::uint8_t> scratch(std::size_t{1} << 16);
  std::size_t total = 0;
  bool done = false;
  std::function<void()> next;
  auto on_read = [&](beast::error_code e, std::size_t n) {
    total += n;
    if (!e) return next();
    ec = e;
    done = true;
  };
  next = [&] { ws.next_layer().async_read_some(net::buffer(scratch), on_read); };
  next();
  if (!run_for(timeout, done)) ec = net::error::timed_out;
  return total;
}
void RawClient::abort() {
  beast::error_code ec;
  ws.next_layer().set_option(net::socket_base::linger(true, 0), ec);
  ws.next_layer().close(ec);
}
protocol::ErrorReply RawClient::read_error() {
  const std::string s = read();
  auto d = protocol::decode_reply(s);
  EXPECT_TRUE(std::holds_alternative<protocol::Reply>(d)) << s;
  if (!std::holds_alternative<protocol::Reply>(d)) return {};
  auto& rep = std::get<protocol::Reply>(d);
  EXPECT_TRUE(std::holds_alternative<protocol::ErrorReply>(rep.body)) << s;
  if (!std::holds_alternative<protocol::ErrorReply>(rep.body)) return {};
  return std::get<protocol::ErrorReply>(rep.body);
}
std::optional<protocol::Frame> RawClient::frame() const {
  if (!ws.got_binary()) return std::nullopt;
  auto d = protocol::decode_frame(
      std::span<const std::uint8_t>(static_cast<const std::uint8_t*>(buf.data().data()), buf.size()));
  if (!std::holds_alternative<protocol::Frame>(d)) return std::nullopt;
  return std::get<protocol::Frame>(d);
}

std::string RawClient::message() const {
  if (ws.got_binary()) return "<binary " + std::to_string(buf.size()) + ">";
  return beast::buffers_to_string(buf.data());
}
bool RawClient::run_for(std::chrono::milliseconds timeout, const bool& done) {
  ioc.restart();
  ioc.run_for(timeout);
  if (done) return true;
  beast::error_code ignored;
  ws.next_layer().cancel(ignored);  // completes the operation with operation_aborted
  ioc.restart();
  ioc.run();
  return false;
}

/// A PNG decoded to 8 bits per channel (all its channels); empty when undecodable.
std::vector<std::uint8_t> decode_image(std::span<const std::uint8_t> bytes, int& w, int& h) {
  OIIO::Filesystem::IOMemReader mem(bytes.data(), bytes.size());
  auto in = OIIO::ImageInput::open("frame.png", nullptr, &mem);
  if (!in) return {};
  w = in->spec().width;
  h = in->spec().height;
  // RGBA whatever the file holds (opaque frames come as RGB PNG): alpha 255 where absent.
  std::vector<std::uint8_t> px(std::size_t(w) * h * 4, 255);
  const int nc = std::min(in->spec().nchannels, 4);
  in->read_image(0, 0, 0, nc, OIIO::TypeDesc::UINT8, px.data(), 4);
  return px;
}

/// The image of the next binary frame of `c`, decoded to RGBA.
std::vector<std::uint8_t> read_frame_pixels(RawClient& c, int& w, int& h) {
  const std::string s = c.read();
  EXPECT_EQ(s.rfind("<binary ", 0), 0u) << s;
  const auto f = c.frame();
  if (!f) return {};
  return decode_image(f->image, w, h);
}

/// "ok", "error CODE: MESSAGE", "other" or "undecodable" for a text reply.
std::string reply_type(const std::string& s) {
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

/// GET `target` from the server on a fresh connection.
http::response<http::string_body> http_get(int port, const std::string& target) {
  net::io_context ioc;
  tcp::socket s(ioc);
  tcp::resolver r(ioc);
  net::connect(s, r.resolve("127.0.0.1", std::to_string(port)));
  http::request<http::empty_body> req{http::verb::get, target, 11};
  req.set(http::field::host, "127.0.0.1");
  http::write(s, req);
  beast::flat_buffer b;
  http::response<http::string_body> res;
  http::read(s, b, res);
  return res;
}

/// Writes `request` as it is on a fresh connection and reads until the server closes it:
/// the status line of the answer ("" when none came).
std::string http_status_line(int port, const std::string& request) {
  net::io_context ioc;
  tcp::socket s(ioc);
  s.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)));
  net::write(s, net::buffer(request));
  std::string reply;
  beast::error_code ec;
  char buf[4096];
  for (std::size_t n; (n = s.read_some(net::buffer(buf), ec)) > 0 || !ec;) reply.append(buf, n);
  return reply.substr(0, reply.find("\r\n"));
}

// The value of the unlabelled metric `name` in Prometheus text, or -1.
long metric(const std::string& text, const std::string& name) {
  const auto at = text.find("\n" + name + " ");
  if (at == std::string::npos) return -1;
  return std::stol(text.substr(at + name.size() + 2));
}

// Waits until the server counts `n` open sessions: it closes them asynchronously, after
// the connection has gone.
bool wait_for_sessions_open(int port, long n, std::chrono::seconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    if (metric(http_get(port, "/metrics").body(), "vlic_sessions_open") == n) return true;
    if (std::chrono::steady_clock::now() > deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));  // polling interval, not synchronisation
  }
}

}  // namespace vlic::itest
