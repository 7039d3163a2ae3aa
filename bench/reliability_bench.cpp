// Reliability benchmark: the load and fault rows of the threat matrix measured against
// real vlic-server processes over loopback (64 concurrent sessions, a pipelined burst, a
// client that never reads beside one that does, connect/render/abort cycles, the idle
// timeout), the cost of reading VDB files in a contained child, and the fuzzing figures
// of scripts/fuzz.sh --summary. Writes docs/reliability.md whole, the threat matrix
// first; the tests of each row are under ctest label `reliability` (no test is timed).
// Rerun: build/bin/vlic-bench-reliability --fuzz-summary build-fuzz/summary.json
#include "timing.h"
#include "vlic/protocol/codec.h"
#include "vlic/scene/internal/vdb_io.h"

#include <openvdb/openvdb.h>
#include <CLI/CLI.hpp>
#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <nlohmann/json.hpp>

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <barrier>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <memory>
#include <mutex>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

extern char** environ;

using namespace vlic;
using namespace std::chrono_literals;
using clock_type = std::chrono::steady_clock;
namespace fs = std::filesystem;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
namespace http = beast::http;
namespace net = boost::asio;
using tcp = net::ip::tcp;

namespace {

using bench::median;
using bench::percentile;

double ms_between(clock_type::time_point a, clock_type::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

std::string fmt(const char* f, double x) {
  char b[64];
  std::snprintf(b, sizeof b, f, x);
  return b;
}

std::string holds(bool ok) {
  return ok ? "**holds**" : "**does not hold**";
}

// The first line of what `cmd` prints, or "unknown".
std::string first_line_of(const std::string& cmd) {
  FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) return "unknown";
  char buf[512];
  std::string s = std::fgets(buf, sizeof buf, p) ? buf : "";
  ::pclose(p);
  while (!s.empty() && (s.back() == '\n' || s.back() == '\r')) s.pop_back();
  return s.empty() ? "unknown" : s;
}

// /proc figures of a process: open descriptors and resident memory (KiB).
int open_fds(pid_t pid) {
  int n = 0;
  std::error_code ec;
  for (auto it = fs::directory_iterator("/proc/" + std::to_string(pid) + "/fd", ec);
       !ec && it != fs::directory_iterator(); it.increment(ec)) {
    ++n;
  }
  return n;
}

long vm_rss_kib(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  }
  return -1;
}

// ---- the server ---------------------------------------------------------------------

// One `vlic-server serve` on the 48^3 scene "tiny" and a free port, its stderr in a log
// file (the slow-reader row reads why and when it closed a session). All servers of the
// run share one scenes directory and bundle cache: the scene is baked once.
class Server {
 public:
  Server(const std::string& bin, const fs::path& dir, const std::vector<std::string>& flags) {
    static int serial = 0;
    const std::string name = "server-" + std::to_string(++serial);
    token_file_ = dir / (name + ".token");
    log_ = dir / (name + ".log");
    // The binary may be rebuilt under us (another build in the same tree): a start that
    // finds no port is tried again.
    for (int attempt = 0; attempt < 5 && port_ == 0; ++attempt) {
      if (attempt > 0) {
        std::fprintf(stderr, "reliability: the server did not start; trying again\n");
        std::this_thread::sleep_for(3s);
      }
      start(bin, dir, flags);
    }
    if (port_ == 0) throw std::runtime_error("vlic-server did not report its port (" + bin + ")");
    std::ifstream(token_file_) >> token_;
    if (token_.size() != 32) throw std::runtime_error("no token in " + token_file_.string());
  }
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  ~Server() { (void)stop(); }

  /// SIGTERM, and whether the server then exited 0 within 20 s (else it is killed).
  bool stop() {
    if (pid_ <= 0) return stopped_cleanly_;
    ::kill(pid_, SIGTERM);
    int status = 0;
    bool exited = false;
    for (int i = 0; i < 2000 && !exited; ++i) {
      exited = ::waitpid(pid_, &status, WNOHANG) == pid_;
      if (!exited) std::this_thread::sleep_for(10ms);
    }
    if (!exited) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, &status, 0);
    }
    stopped_cleanly_ = exited && WIFEXITED(status) && WEXITSTATUS(status) == 0;
    if (gl_renderer.empty()) {
      // "render thread 0: GL vendor "...", renderer "llvmpipe (...)", version ...": what drew the frames.
      std::ifstream in(log_);
      for (std::string line; std::getline(in, line);) {
        const auto at = line.find("renderer \"");
        if (line.find("GL vendor") == std::string::npos || at == std::string::npos) continue;
        const auto end = line.find('"', at + 10);
        if (end != std::string::npos) gl_renderer = line.substr(at + 10, end - at - 10);
        break;
      }
    }
    ++stops;
    clean_stops += stopped_cleanly_;
    pid_ = 0;
    if (stdout_) std::fclose(stdout_);
    stdout_ = nullptr;
    return stopped_cleanly_;
  }

  // Servers of the run stopped, and of those the ones that exited 0 on SIGTERM.
  static inline int stops = 0, clean_stops = 0;
  static inline std::string gl_renderer;  // the GL renderer the first server's log names

  int port() const { return port_; }
  pid_t pid() const { return pid_; }
  const std::string& token() const { return token_; }
  const fs::path& log() const { return log_; }

 private:
  void start(const std::string& bin, const fs::path& dir, const std::vector<std::string>& flags) {
    int out[2];
    if (::pipe(out) != 0) return;
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, out[1], STDOUT_FILENO);
    posix_spawn_file_actions_addclose(&fa, out[0]);
    posix_spawn_file_actions_addopen(&fa, STDERR_FILENO, log_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
    std::vector<std::string> args = {bin,
                                     "--cache",
                                     (dir / "cache").string(),
                                     "serve",
                                     "--scene",
                                     "tiny",
                                     "--scenes",
                                     (dir / "scenes").string(),
                                     "--listen",
                                     "127.0.0.1:0",
                                     "--token-file",
                                     token_file_.string()};
    args.insert(args.end(), flags.begin(), flags.end());
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    const int rc = posix_spawn(&pid_, argv[0], &fa, nullptr, argv.data(), environ);
    posix_spawn_file_actions_destroy(&fa);
    ::close(out[1]);
    if (rc != 0) {
      ::close(out[0]);
      pid_ = 0;
      return;
    }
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
    if (port_ == 0) {
      std::fclose(f);
      ::waitpid(pid_, nullptr, 0);
      pid_ = 0;
      return;
    }
    stdout_ = f;  // kept open so the server never writes into a closed pipe
  }

  fs::path token_file_, log_;
  std::string token_;
  pid_t pid_ = 0;
  int port_ = 0;
  FILE* stdout_ = nullptr;
  bool stopped_cleanly_ = false;
};

// ---- a client -----------------------------------------------------------------------

std::string render_msg(std::int64_t id, int w, int h) {
  return R"({"v":1,"id":)" + std::to_string(id) + R"(,"type":"render","width":)" + std::to_string(w) + R"(,"height":)" +
         std::to_string(h) + R"(,"format":"png"})";
}

// A WebSocket client with a deadline on every read: a server that stops answering fails
// the row, it does not hang the run.
struct Client {
  net::io_context ioc;
  websocket::stream<tcp::socket> ws{ioc};
  beast::flat_buffer buf;

  /// `receive_buffer_bytes` > 0 sets SO_RCVBUF before connecting: a small one makes the
  /// server's writes stall as soon as this client stops reading, whatever the host's
  /// TCP tuning.
  explicit Client(int port, int receive_buffer_bytes = 0) {
    const tcp::endpoint server(net::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port));
    ws.next_layer().open(server.protocol());
    if (receive_buffer_bytes > 0)
      ws.next_layer().set_option(net::socket_base::receive_buffer_size(receive_buffer_bytes));
    ws.next_layer().connect(server);
    ws.handshake("127.0.0.1", "/ws");
    ws.read_message_max(std::size_t{4096} * 4096 * 4 + 4096);
  }

  void send(const std::string& s) {
    ws.text(true);
    ws.write(net::buffer(s));
  }
  beast::error_code try_send(const std::string& s) {
    beast::error_code ec;
    ws.text(true);
    ws.write(net::buffer(s), ec);
    return ec;
  }

  /// The next message: its text, or "" for a binary one. `ec` says why none came
  /// (net::error::timed_out after `timeout`; the stream is then unusable).
  std::string read_for(std::chrono::milliseconds timeout, beast::error_code& ec) {
    buf.consume(buf.size());
    ec = {};
    bool done = false;
    ws.async_read(buf, [&](beast::error_code e, std::size_t) {
      ec = e;
      done = true;
    });
    ioc.restart();
    ioc.run_for(timeout);
    if (!done) {
      beast::error_code ignored;
      ws.next_layer().cancel(ignored);
      ioc.restart();
      ioc.run();
      ec = net::error::timed_out;
    }
    if (ec || ws.got_binary()) return {};
    return beast::buffers_to_string(buf.data());
  }
  std::string read(std::chrono::milliseconds timeout = 60s) {
    beast::error_code ec;
    std::string s = read_for(timeout, ec);
    if (ec) throw std::runtime_error("read: " + ec.message());
    return s;
  }

  void hello(const std::string& token) {
    send(R"({"v":1,"id":0,"type":"hello","token":")" + token + R"("})");
    const std::string s = read();
    if (s.find("\"welcome\"") == std::string::npos) throw std::runtime_error("hello answered " + s);
  }

  /// The last message was the frame of render `id`.
  bool got_frame(std::int64_t id) const {
    if (!ws.got_binary()) return false;
    const auto d = protocol::decode_frame(
        std::span<const std::uint8_t>(static_cast<const std::uint8_t*>(buf.data().data()), buf.size()));
    return std::holds_alternative<protocol::Frame>(d) && std::get<protocol::Frame>(d).header.id == id;
  }

  /// Render `id` and wait for its frame; the milliseconds from the request's write to
  /// the frame's arrival, or throws.
  double render(std::int64_t id, int w, int h) {
    const auto t0 = clock_type::now();
    send(render_msg(id, w, h));
    const std::string s = read();
    const double ms = ms_between(t0, clock_type::now());
    if (!got_frame(id)) throw std::runtime_error("render " + std::to_string(id) + " answered " + s.substr(0, 200));
    return ms;
  }

  /// Drops the connection with a TCP reset: no close handshake, no FIN.
  void abort() {
    beast::error_code ec;
    ws.next_layer().set_option(net::socket_base::linger(true, 0), ec);
    ws.next_layer().close(ec);
  }
};

std::string http_get(int port, const std::string& target) {
  net::io_context ioc;
  tcp::socket s(ioc);
  s.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)));
  http::request<http::empty_body> req{http::verb::get, target, 11};
  req.set(http::field::host, "127.0.0.1");
  http::write(s, req);
  beast::flat_buffer b;
  http::response<http::string_body> res;
  http::read(s, b, res);
  return res.body();
}

// The value of the unlabelled metric `name` in Prometheus text, or -1.
long metric(const std::string& text, const std::string& name) {
  const auto at = text.find("\n" + name + " ");
  if (at == std::string::npos) return -1;
  return std::stol(text.substr(at + name.size() + 2));
}

// ---- 1. concurrent sessions ---------------------------------------------------------

struct ConcurrentResult {
  int clients = 0, frames_each = 0, failed = 0;
  double frames_per_s = 0, p50_ms = 0, p99_ms = 0, max_ms = 0;
  double first_done_s = 0, last_done_s = 0;
  int window_min = 0, window_max = 0;  // frames per client until the first client finished
  bool ok() const { return failed == 0 && window_min >= 0.9 * window_max; }
};

ConcurrentResult concurrent_sessions(const std::string& bin, const fs::path& dir, int clients, int frames) {
  Server server(bin, dir, {});
  constexpr int kW = 320, kH = 200, kWarmup = 2;
  // Connected and authenticated one by one: at most 8 WebSockets of one address may wait
  // for hello, and 64 at once would make the server close the oldest (as it should).
  std::vector<std::unique_ptr<Client>> c;
  for (int i = 0; i < clients; ++i) {
    c.push_back(std::make_unique<Client>(server.port()));
    c.back()->hello(server.token());
  }
  ConcurrentResult r;
  r.clients = clients;
  r.frames_each = frames;
  std::vector<std::vector<double>> latency(clients);
  std::vector<std::vector<clock_type::time_point>> arrivals(clients);
  std::atomic<int> failed{0};
  clock_type::time_point start;
  // Every client has warmed up (its first frames allocate the server's buffers) before
  // the clock starts; the completion step stamps the start once.
  std::barrier sync(clients, [&]() noexcept { start = clock_type::now(); });
  std::vector<std::thread> threads;
  for (int i = 0; i < clients; ++i) {
    threads.emplace_back([&, i] {
      bool alive = true;
      try {
        for (int f = 0; f < kWarmup; ++f) (void)c[i]->render(f + 1, kW, kH);
      } catch (const std::exception& e) {
        std::fprintf(stderr, "reliability: client %d warm-up: %s\n", i, e.what());
        ++failed;
        alive = false;
      }
      sync.arrive_and_wait();
      for (int f = 0; f < frames && alive; ++f) {
        try {
          latency[i].push_back(c[i]->render(100 + f, kW, kH));
          arrivals[i].push_back(clock_type::now());
        } catch (const std::exception& e) {
          std::fprintf(stderr, "reliability: client %d frame %d: %s\n", i, f, e.what());
          ++failed;
          alive = false;
        }
      }
    });
  }
  for (auto& t : threads) t.join();
  r.failed = failed;
  std::vector<double> all;
  clock_type::time_point first_done = clock_type::time_point::max(), last_done = start;
  for (int i = 0; i < clients; ++i) {
    all.insert(all.end(), latency[i].begin(), latency[i].end());
    if (arrivals[i].empty()) continue;
    first_done = std::min(first_done, arrivals[i].back());
    last_done = std::max(last_done, arrivals[i].back());
  }
  r.frames_per_s = static_cast<double>(all.size()) / (ms_between(start, last_done) / 1000.0);
  r.p50_ms = percentile(all, 50);
  r.p99_ms = percentile(all, 99);
  r.max_ms = percentile(all, 100);
  r.first_done_s = ms_between(start, first_done) / 1000.0;
  r.last_done_s = ms_between(start, last_done) / 1000.0;
  r.window_min = frames;
  for (int i = 0; i < clients; ++i) {
    const int n = static_cast<int>(std::count_if(arrivals[i].begin(), arrivals[i].end(),
                                                 [&](clock_type::time_point t) { return t <= first_done; }));
    r.window_min = std::min(r.window_min, n);
    r.window_max = std::max(r.window_max, n);
  }
  server.stop();
  return r;
}

// ---- 2. pipelined burst -------------------------------------------------------------

struct BurstResult {
  int requests = 0, answered = 0, rate_limited = 0, other = 0;
  double all_answered_ms = 0;
  bool renders_after = false;
  std::string first_other;
  bool ok() const { return answered == requests && renders_after; }
};

BurstResult pipelined_burst(const std::string& bin, const fs::path& dir, int requests) {
  Server server(bin, dir, {});
  Client c(server.port());
  c.hello(server.token());
  // The hello took one token of the session's bucket (bursts of 500): a second refills it.
  std::this_thread::sleep_for(1100ms);
  BurstResult r;
  r.requests = requests;
  const auto t0 = clock_type::now();
  for (int i = 0; i < requests; ++i) c.send(R"({"v":1,"id":)" + std::to_string(1000 + i) + R"(,"type":"stats"})");
  try {
    for (int i = 0; i < requests; ++i) {
      const std::string s = c.read(30s);
      if (s.find(R"("type":"stats")") != std::string::npos &&
          s.find("\"id\":" + std::to_string(1000 + i)) != std::string::npos) {
        ++r.answered;
      } else if (s.find("rate_limited") != std::string::npos) {
        ++r.rate_limited;
      } else {
        if (r.other++ == 0) r.first_other = s.substr(0, 200);
      }
    }
    r.all_answered_ms = ms_between(t0, clock_type::now());
    (void)c.render(9, 320, 200);
    r.renders_after = true;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "reliability: burst: %s\n", e.what());
    r.first_other = e.what();
  }
  server.stop();
  return r;
}

// ---- 3. slow reader -----------------------------------------------------------------

// Watches a server's log for the line saying it closed a session that does not read.
class DropWatch {
 public:
  explicit DropWatch(fs::path log) : log_(std::move(log)), thread_([this] { run(); }) {}
  ~DropWatch() {
    stop_ = true;
    thread_.join();
  }
  /// Seconds after `since` at which the line was seen, and the line; nullopt before.
  std::optional<std::pair<double, std::string>> seen(clock_type::time_point since) {
    std::lock_guard lock(m_);
    if (line_.empty()) return std::nullopt;
    return std::make_pair(ms_between(since, at_) / 1000.0, line_);
  }

 private:
  void run() {
    std::string text;
    std::streamoff read = 0;
    while (!stop_) {
      std::ifstream in(log_);
      in.seekg(read);
      std::string more((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
      read += static_cast<std::streamoff>(more.size());
      text += more;
      for (const char* key : {"queued unread; closing", "unwritten after"}) {
        const auto at = text.find(key);
        if (at == std::string::npos) continue;
        const auto b = text.rfind('\n', at);
        const auto e = text.find('\n', at);
        std::lock_guard lock(m_);
        if (line_.empty()) {
          at_ = clock_type::now();
          line_ =
              text.substr(b == std::string::npos ? 0 : b + 1, e == std::string::npos ? std::string::npos : e - b - 1);
        }
      }
      std::this_thread::sleep_for(5ms);  // polling interval of the log, not synchronisation
    }
  }
  fs::path log_;
  std::atomic<bool> stop_{false};
  std::mutex m_;
  clock_type::time_point at_;
  std::string line_;
  std::thread thread_;
};

struct SlowReaderResult {
  int frames = 0;
  double base_p50 = 0, base_p99 = 0;  // B alone
  int a_requests = 0;
  std::optional<double> a_dropped_s;  // after A's first request, from the server's log
  std::string a_drop_line;
  std::optional<double> a_send_failed_s;  // A's own first failed write
  // B's frames that arrived while A was connected (all of B's loop when A was not
  // dropped), and those after.
  int with_frames = 0, after_frames = 0;
  long a_frames_rendered = 0;  // frames the server rendered for A (its frame count less B's)
  double with_p50 = 0, with_p99 = 0, after_p50 = 0, after_p99 = 0;
  double after_slowest_at_s = 0;  // when B's slowest frame after the drop arrived, after the drop
  // The control: B beside a client C that asks for the same 1024x1024 frames and reads
  // them, for as long as A lived: what the shared renderer costs B without a slow reader.
  int control_frames = 0, control_c_frames = 0;
  double control_p50 = 0, control_p99 = 0;
  bool ok() const { return a_dropped_s && with_p99 <= 1.10 * base_p99; }
};

SlowReaderResult slow_reader(const std::string& bin, const fs::path& dir, int frames) {
  Server server(bin, dir, {"--write-timeout", "3"});
  constexpr int kW = 320, kH = 200, kBig = 1024;
  SlowReaderResult r;
  r.frames = frames;
  Client b(server.port());
  b.hello(server.token());
  // The renderer's buffers for both sizes exist before the baseline is taken.
  (void)b.render(1, kBig, kBig);
  for (int i = 0; i < 5; ++i) (void)b.render(2 + i, kW, kH);
  std::vector<double> base;
  for (int i = 0; i < frames; ++i) base.push_back(b.render(100 + i, kW, kH));
  r.base_p50 = percentile(base, 50);
  r.base_p99 = percentile(base, 99);

  DropWatch watch(server.log());
  Client a(server.port(), 4096);
  a.hello(server.token());  // A reads its welcome, then nothing more
  std::atomic<bool> a_stop{false};
  const auto a_start = clock_type::now();
  std::optional<clock_type::time_point> a_failed;
  int a_sent = 0;
  // A asks for a large frame every 50 ms (a newer render of a session replaces one
  // queued behind another, so the rate sets how often the server renders for A, not how
  // much it holds) until its write fails or the row is over.
  std::thread a_thread([&] {
    for (std::int64_t id = 10000; !a_stop; ++id) {
      if (a.try_send(render_msg(id, kBig, kBig))) {
        a_failed = clock_type::now();
        break;
      }
      ++a_sent;
      std::this_thread::sleep_for(50ms);
    }
  });
  // B renders for as long as A is connected (A is dropped at its bounds or after the
  // write timeout, 3 s; at most 15 s), then `frames` more: its p99 is over every frame A
  // could have delayed, not over a window shorter than A's life.
  const long frames_before = metric(http_get(server.port(), "/metrics"), "vlic_frames_sent_total");
  std::vector<double> with, after, after_at;
  for (int i = 0; !watch.seen(a_start) && clock_type::now() - a_start < 15s; ++i) {
    const double ms = b.render(1000 + i, kW, kH);
    (watch.seen(a_start) ? after : with).push_back(ms);
  }
  for (int i = 0; i < frames; ++i) {
    const double ms = b.render(200000 + i, kW, kH);
    const auto seen = watch.seen(a_start);
    after.push_back(ms);
    if (seen) after_at.push_back(ms_between(a_start, clock_type::now()) / 1000.0 - seen->first);
  }
  r.a_frames_rendered = metric(http_get(server.port(), "/metrics"), "vlic_frames_sent_total") - frames_before -
                        static_cast<long>(with.size() + after.size());
  a_stop = true;
  a_thread.join();
  a.abort();
  r.a_requests = a_sent;
  if (const auto s = watch.seen(a_start)) {
    r.a_dropped_s = s->first;
    r.a_drop_line = s->second;
  }
  if (a_failed) r.a_send_failed_s = ms_between(a_start, *a_failed) / 1000.0;
  r.with_frames = static_cast<int>(with.size());
  r.with_p50 = percentile(with, 50);
  r.with_p99 = percentile(with, 99);
  r.after_frames = static_cast<int>(after.size());
  r.after_p50 = percentile(after, 50);
  r.after_p99 = percentile(after, 99);
  if (!after.empty()) r.after_slowest_at_s = after_at[std::max_element(after.begin(), after.end()) - after.begin()];

  // The control, for A's lifetime (at least 2 s).
  const auto span = std::chrono::duration<double>(std::max(2.0, r.a_dropped_s.value_or(2.0)));
  Client c(server.port());
  c.hello(server.token());
  std::atomic<bool> c_stop{false};
  std::thread c_thread([&] {
    for (std::int64_t id = 20000; !c_stop; ++id) {
      try {
        (void)c.render(id, kBig, kBig);
        ++r.control_c_frames;
      } catch (const std::exception& e) {
        std::fprintf(stderr, "reliability: control client: %s\n", e.what());
        break;
      }
    }
  });
  std::vector<double> control;
  const auto c_start = clock_type::now();
  for (int i = 0; clock_type::now() - c_start < span; ++i) control.push_back(b.render(3000 + i, kW, kH));
  c_stop = true;
  c_thread.join();
  r.control_frames = static_cast<int>(control.size());
  r.control_p50 = percentile(control, 50);
  r.control_p99 = percentile(control, 99);
  server.stop();
  return r;
}

// ---- 4. connect/render/abort cycles -------------------------------------------------

struct CycleResult {
  int cycles = 0, failed = 0;
  double cycles_per_s = 0;
  int fds_base = 0, fds_after = 0, fds_settled = 0;
  long rss_base = 0, rss_after = 0, rss_settled = 0;
  long sessions_open_settled = -1;
  bool ok() const {
    return failed == 0 && fds_settled == fds_base && rss_settled <= rss_base * 11 / 10 && sessions_open_settled == 0;
  }
};

CycleResult connect_abort_cycles(const std::string& bin, const fs::path& dir, int cycles) {
  Server server(bin, dir, {});
  CycleResult r;
  r.cycles = cycles;
  auto cycle = [&](std::int64_t i) {
    try {
      Client c(server.port());
      c.hello(server.token());
      (void)c.render(i, 32, 24);
      c.abort();
    } catch (const std::exception& e) {
      if (r.failed++ == 0) std::fprintf(stderr, "reliability: cycle %lld: %s\n", static_cast<long long>(i), e.what());
    }
  };
  // The warm-up's cycles allocate what the server keeps for later sessions (the frame's
  // buffers, the allocator's arenas); the baseline is taken after they are gone.
  for (int i = 0; i < 50; ++i) cycle(i);
  std::this_thread::sleep_for(2s);
  r.failed = 0;
  r.fds_base = open_fds(server.pid());
  r.rss_base = vm_rss_kib(server.pid());
  const auto t0 = clock_type::now();
  for (int i = 0; i < cycles; ++i) cycle(100 + i);
  r.cycles_per_s = cycles / (ms_between(t0, clock_type::now()) / 1000.0);
  r.fds_after = open_fds(server.pid());
  r.rss_after = vm_rss_kib(server.pid());
  std::this_thread::sleep_for(2s);
  r.fds_settled = open_fds(server.pid());
  r.rss_settled = vm_rss_kib(server.pid());
  r.sessions_open_settled = metric(http_get(server.port(), "/metrics"), "vlic_sessions_open");
  server.stop();
  return r;
}

// ---- 5. idle timeout ----------------------------------------------------------------

struct IdleResult {
  int runs = 0, byes = 0, closes_as_expected = 0;
  double median_bye_s = 0, median_close_s = 0, min_close_s = 0, max_close_s = 0;
  std::string seen;  // the close code and reason of the last run
  bool ok() const { return byes == runs && closes_as_expected == runs && min_close_s >= 2.0 && max_close_s < 3.0; }
};

IdleResult idle_timeout(const std::string& bin, const fs::path& dir, int runs) {
  Server server(bin, dir, {"--idle-timeout", "2"});
  IdleResult r;
  r.runs = runs;
  std::vector<double> bye_s, close_s;
  for (int i = 0; i < runs; ++i) {
    Client c(server.port());
    const auto t0 = clock_type::now();
    c.hello(server.token());
    beast::error_code ec;
    const std::string bye = c.read_for(10s, ec);
    if (!ec && bye.find(R"("type":"bye")") != std::string::npos &&
        bye.find(R"("reason":"idle")") != std::string::npos) {
      ++r.byes;
      bye_s.push_back(ms_between(t0, clock_type::now()) / 1000.0);
    }
    (void)c.read_for(10s, ec);
    const double s = ms_between(t0, clock_type::now()) / 1000.0;
    const websocket::close_reason why = c.ws.reason();
    r.seen = ec == websocket::error::closed
                 ? "close " + std::to_string(why.code) + " \"" + std::string(why.reason.c_str()) + "\""
                 : "no close frame (" + ec.message() + ")";
    if (ec == websocket::error::closed) {
      close_s.push_back(s);
      r.closes_as_expected +=
          why.code == websocket::close_code::going_away && std::string(why.reason.c_str()) == "idle for 2 s";
    }
  }
  r.median_bye_s = median(bye_s);
  r.median_close_s = median(close_s);
  if (!close_s.empty()) {
    r.min_close_s = *std::min_element(close_s.begin(), close_s.end());
    r.max_close_s = *std::max_element(close_s.begin(), close_s.end());
  }
  server.stop();
  return r;
}

// ---- 6. VDB containment -------------------------------------------------------------

struct VdbRow {
  int n = 0;
  std::uintmax_t file_bytes = 0;
  double contained_ms = 0, in_process_ms = 0;
  bool same = false;  // both reads gave the grid with the file's voxels and a sample value
};

// A dense n^3 Vec3s grid "v" of varying values (a constant one would compress to nothing).
fs::path write_dense_vdb(const fs::path& dir, int n) {
  auto g = openvdb::Vec3SGrid::create(openvdb::Vec3s(0.0f));
  g->setName("v");
  auto acc = g->getAccessor();
  for (int x = 0; x < n; ++x) {
    for (int y = 0; y < n; ++y) {
      for (int z = 0; z < n; ++z) {
        acc.setValue(openvdb::Coord(x, y, z), openvdb::Vec3s(std::sin(0.11f * x) + 0.001f * z,
                                                             std::cos(0.07f * y) - 0.002f * x, 0.01f * (z % 17)));
      }
    }
  }
  const fs::path file = dir / ("dense-" + std::to_string(n) + ".vdb");
  openvdb::io::File(file.string()).write({g});
  return file;
}

VdbRow vdb_containment(const fs::path& dir, int n, int repeats) {
  VdbRow r;
  r.n = n;
  const fs::path file = write_dense_vdb(dir, n);
  r.file_bytes = fs::file_size(file);
  const openvdb::Coord probe(n / 2, n / 3, n - 1);
  auto read = [&](bool contained, bool& same) {
    scene::internal::set_vdb_containment(contained);
    const auto t0 = clock_type::now();
    const auto grids = scene::internal::read_vdb_file(file);
    const double ms = ms_between(t0, clock_type::now());
    const auto g = openvdb::gridPtrCast<openvdb::Vec3SGrid>(scene::internal::find_grid(*grids, "v"));
    same = g && g->activeVoxelCount() == openvdb::Index64(n) * n * n &&
           g->tree().getValue(probe) == openvdb::Vec3s(std::sin(0.11f * probe.x()) + 0.001f * probe.z(),
                                                       std::cos(0.07f * probe.y()) - 0.002f * probe.x(),
                                                       0.01f * (probe.z() % 17));
    return ms;
  };
  bool same = true, s = false;
  (void)read(false, s);  // the file in the page cache, OpenVDB's registries set up
  std::vector<double> contained, in_process;
  for (int i = 0; i < repeats; ++i) {  // interleaved: both see the same machine
    contained.push_back(read(true, s));
    same = same && s;
    in_process.push_back(read(false, s));
    same = same && s;
  }
  scene::internal::set_vdb_containment(true);
  r.contained_ms = median(contained);
  r.in_process_ms = median(in_process);
  r.same = same;
  fs::remove(file);
  return r;
}

// ---- the document -------------------------------------------------------------------

std::string utc_date() {
  const std::time_t t = std::time(nullptr);
  char b[32];
  std::strftime(b, sizeof b, "%Y-%m-%d %H:%M UTC", std::gmtime(&t));
  return b;
}

std::string fuzz_section(const std::vector<std::string>& summary_files) {
  std::ostringstream md;
  md << "## 7. Fuzzing\n\n";
  md << "Targets (`tests/fuzz`, built by `scripts/fuzz.sh` with clang under AddressSanitizer and "
        "UndefinedBehaviorSanitizer, seeds in `tests/fuzz/corpus`): `fuzz_request`, `fuzz_reply` and `fuzz_frame` "
        "decode, encode and decode again to an equal value; `fuzz_view` decodes view documents; `fuzz_scene` and "
        "`fuzz_manifest` may throw only SceneError; `fuzz_vdb` reads VDB files through the contained reader of "
        "section 6, and a crash of its checking child is contained, not a crash (this process must never crash); "
        "`fuzz_mesh` reads OBJ, PLY and STL files through the contained mesh reader the same way, and checks what it "
        "returns (finite vertices, indices in range, no degenerate triangle). "
        "A crash, leak, timeout or out-of-memory input of the fuzzing process counts as a crash. CI runs every "
        "target for 30 s, two at once (`fuzz_smoke`, label `fuzz`), on the targets built at -O0 in the sanitizer "
        "build of `scripts/sanitize.sh`; the figures below are from `scripts/fuzz.sh`'s own -O1 tree, and longer "
        "runs.\n\n";
  if (summary_files.empty()) {
    md << "The fuzz figures were not measured in this run. To produce them: `scripts/fuzz.sh --seconds 600 "
          "--summary build-fuzz/summary.json`, then rerun this bench with `--fuzz-summary "
          "build-fuzz/summary.json`.\n\n";
    return md.str();
  }
  md << "| target | executions | seconds | processes | exec/s | crashes | peak RSS (MB) |\n"
        "|---|---:|---:|---:|---:|---:|---:|\n";
  std::ostringstream from;
  long total_crashes = 0, request_execs = -1, vdb_execs = -1;
  for (const auto& file : summary_files) {
    nlohmann::json j;
    try {
      std::ifstream in(file);
      j = nlohmann::json::parse(in);
    } catch (const std::exception& e) {
      from << "- `" << file << "` could not be read (" << e.what() << ").\n";
      continue;
    }
    const int workers = j.value("workers_per_target", 1);
    const long runs = j.value("runs_per_target", 0L);
    from << "- `" << file << "`: `scripts/fuzz.sh --seconds " << j.value("seconds_per_target", 0)
         << (runs > 0 ? " --runs " + std::to_string(runs) : std::string())
         << (workers > 1 ? " --workers " + std::to_string(workers) : std::string()) << "`, "
         << j.value("date", std::string("?")) << ", commit `" << j.value("commit", std::string("?")) << "`, "
         << j.value("clang", std::string("?")) << ", " << j.value("cores", 0) << " cores.\n";
    for (const auto& t : j.value("targets", nlohmann::json::array())) {
      const std::string name = t.value("target", std::string("?"));
      const long execs = t.value("executions", 0L);
      total_crashes += t.value("crashes", 0L) + (t.value("exit_status", 0) != 0 ? 1 : 0);
      if (name == "fuzz_request") request_execs = std::max(request_execs, execs);
      if (name == "fuzz_vdb") vdb_execs = std::max(vdb_execs, execs);
      md << "| `" << name << "` | " << execs << " | " << fmt("%.0f", t.value("seconds", 0.0)) << " | " << workers
         << " | " << t.value("exec_per_s", 0L) << " | " << t.value("crashes", 0L) << " | " << t.value("peak_rss_mb", 0L)
         << " |\n";
    }
  }
  md << "\nFrom:\n" << from.str() << "\n";
  const auto aim = [&](const char* name, long got, long want) {
    md << "- `" << name << "`: " << (got < 0 ? std::string("not run") : std::to_string(got)) << " executions, aim "
       << want << ": " << holds(got >= want) << ".\n";
  };
  md << "Must hold: no crash in any target (" << holds(total_crashes == 0) << ", " << total_crashes
     << " in all), and the issue's aims:\n\n";
  aim("fuzz_request", request_execs, 1000000);
  aim("fuzz_vdb", vdb_execs, 100000);
  md << "\nFound and fixed:\n\n"
        "- `hello.client` was cut at 64 bytes, possibly inside a UTF-8 character: encoding the request again threw, "
        "and the log got broken text (`Codec.ClientNameIsCutAtACharacterBoundary`; seed "
        "`corpus/fuzz_request/hello-client-cut-in-a-character.json`).\n"
        "- `decode_reply` converted stats counts up to 2^53 to `int`, undefined behaviour above INT_MAX "
        "(`Codec.StatsCountsBeyondIntAreRefused`; seed `corpus/fuzz_reply/stats-count-beyond-int.json`).\n"
        "- Both were found while writing the round-trip checks and reproduced with the targets, not by random "
        "inputs; random inputs found no crash in the project's own parsers.\n"
        "- OpenVDB 10's reader: with the child's check off (`VLIC_FUZZ_VDB_IN_PROCESS=1`), `fuzz_vdb` met a "
        "heap-buffer-overflow after 27 inputs (kept as `tests/unit/data/openvdb10-heap-overflow.vdb`, read by "
        "`VdbContainment.AFileThatOverflowsOpenVdbsReaderNeverReachesThisProcesssParser`) and a leak in its "
        "error path. These are Debian's library's, not fixed here: contained (section 6).\n\n";
  return md.str();
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"vlic reliability benchmark: writes docs/reliability.md"};
  std::string server_bin = "build/bin/vlic-server";
  std::vector<std::string> fuzz_summaries;
  std::string out = "docs/reliability.md";
  bool quick = false;
  app.add_option("--server", server_bin, "vlic-server binary")->capture_default_str();
  app.add_option("--fuzz-summary", fuzz_summaries, "JSON written by scripts/fuzz.sh --summary FILE (repeatable)");
  app.add_option("--out", out, "the Markdown file to write")->capture_default_str();
  app.add_flag("--quick", quick, "smaller counts (a smoke run)");
  CLI11_PARSE(app, argc, argv);
  ::signal(SIGPIPE, SIG_IGN);  // a write to a server that closed the connection is an error, not death
  server_bin = fs::absolute(server_bin).string();

  const fs::path dir = fs::temp_directory_path() / ("vlic-bench-reliability-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir / "scenes");
  std::ofstream(dir / "scenes" / "tiny.json")
      << R"({"name":"tiny","resolution":[48,48,48],"lic":{"length_voxels":5,"step_voxels":0.5}})";

  const int clients = 64, frames_each = quick ? 10 : 40;
  const int burst = 500, slow_frames = quick ? 50 : 150, cycles = quick ? 200 : 1000, idle_runs = quick ? 3 : 5;
  const int vdb_repeats = quick ? 3 : 5;
  const std::vector<int> vdb_sizes = quick ? std::vector<int>{64, 128} : std::vector<int>{64, 128, 256};
  const auto run_start = clock_type::now();

  std::fprintf(stderr, "reliability: 1/6 %d concurrent sessions, %d frames each\n", clients, frames_each);
  const ConcurrentResult conc = concurrent_sessions(server_bin, dir, clients, frames_each);
  std::fprintf(stderr, "  %.1f frames/s, p50 %.0f ms, p99 %.0f ms, %d failed\n", conc.frames_per_s, conc.p50_ms,
               conc.p99_ms, conc.failed);
  std::fprintf(stderr, "reliability: 2/6 a pipelined burst of %d requests\n", burst);
  const BurstResult bur = pipelined_burst(server_bin, dir, burst);
  std::fprintf(stderr, "  %d/%d answered in %.0f ms\n", bur.answered, bur.requests, bur.all_answered_ms);
  std::fprintf(stderr, "reliability: 3/6 a slow reader beside a client that reads (%d frames)\n", slow_frames);
  const SlowReaderResult slow = slow_reader(server_bin, dir, slow_frames);
  std::fprintf(stderr, "  B p99 %.1f ms alone, %.1f ms with A (%d frames), %.1f ms with C; A dropped: %s\n",
               slow.base_p99, slow.with_p99, slow.with_frames, slow.control_p99,
               slow.a_drop_line.empty() ? "no" : slow.a_drop_line.c_str());
  std::fprintf(stderr, "reliability: 4/6 %d connect/render/abort cycles\n", cycles);
  const CycleResult cyc = connect_abort_cycles(server_bin, dir, cycles);
  std::fprintf(stderr, "  fds %d -> %d -> %d, RSS %ld -> %ld -> %ld KiB\n", cyc.fds_base, cyc.fds_after,
               cyc.fds_settled, cyc.rss_base, cyc.rss_after, cyc.rss_settled);
  std::fprintf(stderr, "reliability: 5/6 the idle timeout (%d sessions)\n", idle_runs);
  const IdleResult idle = idle_timeout(server_bin, dir, idle_runs);
  std::fprintf(stderr, "  closed after %.2f s (median): %s\n", idle.median_close_s, idle.seen.c_str());
  std::fprintf(stderr, "reliability: 6/6 VDB reads, contained and in-process\n");
  openvdb::initialize();
  std::vector<VdbRow> vdb;
  for (const int n : vdb_sizes) {
    vdb.push_back(vdb_containment(dir, n, vdb_repeats));
    std::fprintf(stderr, "  %d^3: %.0f ms contained, %.0f ms in-process\n", n, vdb.back().contained_ms,
                 vdb.back().in_process_ms);
  }
  const double run_s = ms_between(run_start, clock_type::now()) / 1000.0;
  fs::remove_all(dir);

  // ---- the document ----
  std::string commit = first_line_of("git rev-parse --short HEAD 2>/dev/null");
  if (first_line_of("git status --porcelain --untracked-files=no 2>/dev/null") != "unknown") {
    commit += " with uncommitted changes";
  }
  const std::string quick_note = quick ? " (`--quick`: smaller counts, a smoke run)" : "";
  std::string fuzz_args;
  for (const auto& f : fuzz_summaries) fuzz_args += " --fuzz-summary " + f;
  std::ostringstream md;
  md << "# Reliability\n\n";
  md << "Written by `build/bin/vlic-bench-reliability" << (quick ? " --quick" : "") << fuzz_args
     << "` (source `bench/reliability_bench.cpp`) on " << utc_date() << " at commit `" << commit
     << "`, on this machine: " << bench::cpu_model() << ", " << std::thread::hardware_concurrency()
     << " hardware threads, the servers rendering with GL renderer \""
     << (Server::gl_renderer.empty() ? std::string("unknown") : Server::gl_renderer) << "\"" << quick_note
     << ". Every figure below was measured in this one run (" << fmt("%.0f", run_s)
     << " s of measuring) except where a line says otherwise (earlier figures quoted as such; the fuzzing "
        "figures, read from scripts/fuzz.sh's summaries; section 6 reads VDB files in the bench's own process). "
        "The load and fault rows ran against `vlic-server` processes it started on loopback, each serving the 48³ "
        "scene "
        "`tiny` (`{\"name\":\"tiny\",\"resolution\":[48,48,48],\"lic\":{\"length_voxels\":5,\"step_voxels\":0.5}}`); "
        "the bench's clients ran on the same cores as the server. "
     << Server::clean_stops << " of the " << Server::stops
     << " servers exited 0 on SIGTERM at the end of their "
        "row. Latencies are from the request's write to the "
        "whole frame's arrival at the client; percentiles are nearest-rank over the frames measured.\n\n";

  // The threat matrix.
  const std::string conc_fig =
      fmt("%.1f frames/s", conc.frames_per_s) + ", p99 " + fmt("%.0f ms", conc.p99_ms) + " (§1)";
  const std::string burst_fig = std::to_string(bur.answered) + "/" + std::to_string(bur.requests) + " answered in " +
                                fmt("%.0f ms", bur.all_answered_ms) + " (§2)";
  const std::string slow_fig =
      "B's p99 " + fmt("%.1f", slow.base_p99) + " ms alone, " + fmt("%.1f ms", slow.with_p99) + " beside A" +
      (slow.a_dropped_s ? ", A dropped after " + fmt("%.1f s", *slow.a_dropped_s) : ", A not dropped") + " (§3)";
  const std::string cyc_fig =
      "fds " + std::to_string(cyc.fds_base) + " → " + std::to_string(cyc.fds_settled) + ", RSS " +
      fmt("%+.1f%%", 100.0 * (cyc.rss_settled - cyc.rss_base) / std::max(1L, cyc.rss_base)) + " (§4)";
  const std::string idle_fig = "closed after " + fmt("%.2f s", idle.median_close_s) + ": " + idle.seen + " (§5)";
  std::string vdb_fig = "—";
  if (!vdb.empty()) {
    const VdbRow& v = vdb.back();
    vdb_fig =
        std::to_string(v.n) + "³: " + fmt("%.2f×", v.contained_ms / v.in_process_ms) + " the in-process read (§6)";
  }
  const std::string fuzz_fig = fuzz_summaries.empty() ? "not measured in this run (§7)" : "§7";

  md << "## Threat matrix\n\n";
  md << "One row per threat: what a hostile or broken client, scene file or machine tries, and what must hold. "
        "The tests run the real server (`ctest -L reliability` runs the executable `reliability_server`, "
        "tests/reliability/threat_test.cpp and flood_test.cpp); a row whose test is in `integration_server` "
        "(label `integration`) or `unit_scene` (label `unit`) names it. No test is timed: the figures come from "
        "the sections below, measured in this run.\n\n";
  md << "| threat | what is tried | what must hold | test | figure |\n|---|---|---|---|---|\n";
  struct Row {
    const char* group;
    const char* threat;
    const char* tried;
    const char* hold;
    std::string test;
    std::string figure;
  };
  const std::string rel = " (`reliability_server`)";
  const std::string integ = " (`integration_server`)";
  const std::vector<Row> rows = {
      {"auth", "session limit", "a third session while `--max-sessions 2` are open",
       "refused at the upgrade (503); a slot freed by `bye` is taken again",
       "`AuthTest.TheSessionLimitRefusesAtTheUpgradeAndFreesOnClose`" + rel, "—"},
      {"auth", "hello deadline", "a WebSocket that never says hello",
       "closed after 5 s with close 1008 \"no hello within 5 s\", holding no session slot meanwhile",
       "`AuthTest.AConnectionThatNeverSaysHelloIsClosedAtTheDeadline`" + rel, "—"},
      {"auth", "unauthenticated WebSockets", "100 WebSockets that never say hello, then a client that does",
       "the client is served; the oldest silent ones give way (at most 8 of one address wait)",
       "`FloodTest.UnauthenticatedWebSocketsHoldNoSessionSlots`" + rel, "—"},
      {"auth", "wrong tokens", "20 wrong-token hellos in a row from one address",
       "5 answered `bad_token`, the sixth starts a pause: the rest get 429; the right token gets in after it",
       "`FloodTest.WrongTokensFromOneAddressAreSlowedDown`" + rel, "—"},
      {"auth", "the token in the log", "right and wrong tokens, renders, a second hello",
       "the server's log holds neither token", "`AuthTest.TheTokenNeverReachesTheLog`" + rel, "—"},
      {"auth", "token-file ownership", "a 0644 token file, a symlink in its place, a 0777 directory, a 1777 parent",
       "the first three refused with the reason (a file another user owns is refused alike); the 1777 parent keeps "
       "its mode; directories the server makes are 0700",
       "`Token.RefusesTokenFilesOthersCouldKnowAndLeavesForeignDirectoriesAlone` (`unit_server`)", "—"},
      {"framing", "binary frames", "a binary WebSocket message", "answered `bad_message`; the session goes on",
       "`InputTest.BinaryMessagesAreRefusedAndTheSessionGoesOn`" + rel, "—"},
      {"framing", "invalid UTF-8", "a text frame that is not UTF-8",
       "closed with 1007 (RFC 6455); other sessions go on", "`InputTest.InvalidUtf8TextIsClosedWithItsCode`" + rel,
       "—"},
      {"framing", "huge messages", "a 512 KiB message, then one over 1 MiB",
       "`too_large` and the session renders; over 1 MiB closed with 1009 without reading the rest",
       "`InputTest.MessagesBeyondOneMebibyteAreClosedWith1009`" + rel, "—"},
      {"numbers", "tiny fov and ortho height", "`fov_deg` 1e-10, `ortho_height` 1e-9, an eye at 1e300",
       "`bad_view` when set; the session keeps rendering its last good view",
       "`InputTest.CamerasThatCannotRenderAreRefusedWhenSet`" + rel, "—"},
      {"numbers", "quality bounds", "JPEG `quality` 0, 101, -5, 1e9, 50.5, a string; `reduction` 0",
       "`bad_message` naming `render.quality`; the session renders",
       "`InputTest.QualityAndReductionOutsideTheirRangesAreRefused`" + rel, "—"},
      {"paths", "names with NUL", "a token and a scene name ending in `\\u0000`",
       "`bad_token`; `load_scene` refused naming `[A-Za-z0-9_-]`; never a shorter name on disk",
       "`InputTest.NamesWithNulAreRefused`" + rel, "—"},
      {"paths", "symlinks in the scenes directory", "a scene file linking outside the directory, and an alias inside",
       "the outside link is neither listed nor loaded (`unknown_scene`, not naming its target); the alias loads",
       "`InputTest.SceneLinksMayNotLeaveTheScenesDirectory`" + rel, "—"},
      {"HTTP", "404s and traversal", "`/nope`, `/../../etc/passwd`, `%2e%2e`, `/app.js/x`, `//etc/passwd`",
       "404 each; `/healthz` 200", "`InputTest.UnknownPathsAre404AndTraversalFindsNothing`" + rel, "—"},
      {"HTTP", "slow-loris", "a request dribbled a byte per 100 ms",
       "cut off at the 5 s first-request deadline (under 9 s); `/healthz` answered meanwhile",
       "`InputTest.ASlowLorisRequestIsCutOffAtItsDeadline`" + rel, "—"},
      {"HTTP", "malformed requests", "9000 bytes of header, `HTTP/9.9`, a control byte in the method",
       "431, 400, 400; the server goes on serving", "`FloodTest.MalformedHttpIsAnsweredWithItsStatus`" + rel, "—"},
      {"load", "silent sockets beyond the descriptor limit",
       "600 silent TCP connections to a server limited to 256 descriptors",
       "`/healthz` and a WebSocket client served at once; connections held under the cap",
       "`FloodTest.SilentSocketsBeyondTheDescriptorLimitLockNobodyOut`" + rel, "—"},
      {"load", "64 concurrent sessions", "64 clients rendering 320×200 PNG in a closed loop",
       "every frame arrives; fair shares (§1)", "— (bench only)", conc_fig},
      {"load", "a pipelined burst", "500 `stats` requests written before reading any",
       "all answered; the session renders after",
       "`FloodTest.ABurstOfSmallRequestsIsAnsweredWhole`" + rel + " (200 requests)", burst_fig},
      {"load", "a client that never reads", "1024×1024 frames asked for and never read, beside a client that reads",
       "the reader's p99 within 10% of its own baseline; the non-reader dropped (write timeout or queue bounds)",
       "`SessionsTest.AClientThatNeverReadsDoesNotHoldUpAnother`" + integ, slow_fig},
      {"load", "clients that vanish", "connect, hello, render, TCP reset, 1000 times",
       "descriptors back to baseline, memory within 10%, no session left open",
       "`SessionsTest.ClientsThatVanishMidFrameLeaveTheServerServing`" + integ, cyc_fig},
      {"load", "the idle timeout", "a session that says hello and then nothing",
       "bye \"idle\", then close 1001 \"idle for N s\"; a session that talks stays open",
       "`IdleTest.ASilentSessionIsToldWhyItIsClosed`, `IdleTest.ATalkingSessionStaysOpen`" + rel, idle_fig},
      {"faults", "kill -9 mid-bake and mid-commit",
       "the server killed at 20% of a bake; a half-written bundle directory",
       "the next run bakes from the start: one bundle, no partial one",
       "`FaultTest.AKilledBakeLeavesNoPartialBundle`" + rel, "—"},
      {"faults", "a scene naming a huge file, a FIFO or /dev/zero", "`scene_list` and `load_scene` of such scenes",
       "another session's frame does not wait for the list; the FIFO and /dev/zero are left out and refused "
       "(`bake_failed`: not a regular file); SIGTERM still stops the server",
       "`FloodTest.ScenesThatNameDevicesOrHugeFilesStallNobody`" + rel, "—"},
      {"faults", "corrupt VDB files", "truncated, garbage and reader-overflowing files (found by `fuzz_vdb`)",
       "a SceneError, never a crash of the server; the parsing is contained in a child",
       "`VdbContainment.*` (`unit_scene`)", vdb_fig},
      {"faults", "bad mesh files",
       "truncated and absurd-count STL and PLY headers, garbage, NaN vertices, open and non-manifold clip solids, a "
       "scene whose mesh is truncated",
       "a SceneError naming the file and what is wrong, before any import where a header's count is at fault; the "
       "import contained in a child; the scene does not load and the server serves the next request",
       "`MeshFile.*` (`unit_scene`), `ServerFixture.CliShowsAndClipsByTheScenesMeshAndBadMeshFilesAreRefused` "
       "(`integration_server`)",
       "—"},
      {"faults", "EGL failures", "no usable EGL (`__EGL_VENDOR_LIBRARY_FILENAMES` naming nothing)",
       "says why (EGL) and exits 1: no signal, no core, never \"listening\"",
       "`FaultTest.NoEglIsAClearErrorAndExitOne`" + rel, "—"},
      {"faults", "out of memory", "a 4096×4096 frame under an address-space limit 160 MiB above the server's size",
       "that frame fails alone (`render_failed`, \"out of memory\"); the session and others render",
       "`MemoryTest.AFrameTooLargeForTheMemoryLimitFailsAlone`" + rel, "—"},
      {"faults", "hostile input at large",
       "libFuzzer on the request, reply, frame, view, manifest, scene, VDB and mesh readers",
       "no crash, leak, timeout or out-of-memory input", "`fuzz_smoke` (label `fuzz`)", fuzz_fig},
  };
  for (const Row& row : rows) {
    md << "| " << row.group << ": " << row.threat << " | " << row.tried << " | " << row.hold << " | " << row.test
       << " | " << row.figure << " |\n";
  }
  md << "\n";

  // 1.
  md << "## 1. 64 concurrent sessions\n\n";
  md << "Tried: " << conc.clients << " clients, one thread each, connected and authenticated one after another, each "
     << "rendering 320×200 PNG in a closed loop (the next request once its frame has come): 2 warm-up frames, then, "
     << "all starting together, " << conc.frames_each << " measured frames each. Must hold: every frame arrives, and "
     << "fairness, measured as frames per client up to the moment the first client finished its " << conc.frames_each
     << ": the fewest at least 90% of the most.\n\n";
  md << "| clients | frames in all | frames/s in all | p50 | p99 | slowest | first / last client done | frames per "
        "client "
        "when the first was done (min–max) | failed |\n|---:|---:|---:|---:|---:|---:|---|---|---:|\n";
  md << "| " << conc.clients << " | " << conc.clients * conc.frames_each - conc.failed << " | "
     << fmt("%.1f", conc.frames_per_s) << " | " << fmt("%.0f ms", conc.p50_ms) << " | " << fmt("%.0f ms", conc.p99_ms)
     << " | " << fmt("%.0f ms", conc.max_ms) << " | " << fmt("%.2f s", conc.first_done_s) << " / "
     << fmt("%.2f s", conc.last_done_s) << " | " << conc.window_min << "–" << conc.window_max << " | " << conc.failed
     << " |\n\n";
  md << "Result: " << holds(conc.ok()) << ".\n\n";
  md << "Earlier figures (measured before this work on the same machine kind, not in this run, so not a comparison): "
        "\"at 640x400 PNG: 76.8 frames/s in all, p50 814 ms, p99 917 ms, 115–116 frames per client at 320x200\".\n\n";

  // 2.
  md << "## 2. A pipelined burst\n\n";
  md << "Tried: one client, a second after its hello (the hello took one request of the session's bucket of 500), "
     << "writes " << bur.requests << " `stats` requests back to back without reading, then reads. Must hold: every "
     << "request answered with its `stats` in order (the rate limit allows bursts of 500, and the server's bound on "
     << "replies waiting is 1 MiB), then a 320×200 frame.\n\n";
  md << "| requests | answered `stats` | `rate_limited` | other | first write to last answer | renders after |\n"
        "|---:|---:|---:|---:|---:|---|\n";
  md << "| " << bur.requests << " | " << bur.answered << " | " << bur.rate_limited << " | " << bur.other << " | "
     << fmt("%.0f ms", bur.all_answered_ms) << " | " << (bur.renders_after ? "yes" : "no") << " |\n\n";
  if (!bur.first_other.empty()) md << "First other answer: `" << bur.first_other << "`.\n\n";
  md << "Result: " << holds(bur.ok()) << ".\n\n";

  // 3.
  md << "## 3. A client that never reads beside one that does\n\n";
  md << "Tried (server started with `--write-timeout 3`): client B alone renders " << slow.frames
     << " frames of 320×200 in a closed loop (baseline; after a 1024×1024 frame and 5 small ones so the renderer's "
        "buffers exist). Then client A, with a 4096-byte receive buffer (SO_RCVBUF before connecting), says hello and "
        "asks for a 1024×1024 frame every 50 ms without ever reading, while B renders in its loop for as long as A is "
        "connected (its p99 is over every frame A could delay), then "
     << slow.frames
     << " frames more. Must hold (issue 20): B's p99 with A within 10% of its baseline p99; the server drops "
        "A (at its queue bounds, or when one message stays unwritten for the write timeout).\n\n";
  md << "| B beside | B's frames | p50 | p99 | p99 ÷ baseline p99 |\n|---|---:|---:|---:|---:|\n";
  md << "| nobody (baseline) | " << slow.frames << " | " << fmt("%.1f ms", slow.base_p50) << " | "
     << fmt("%.1f ms", slow.base_p99) << " | 1.00 |\n";
  md << "| A, while A was connected | " << slow.with_frames << " | " << fmt("%.1f ms", slow.with_p50) << " | "
     << fmt("%.1f ms", slow.with_p99) << " | " << fmt("%.2f", slow.with_p99 / std::max(1e-9, slow.base_p99)) << " |\n";
  if (slow.after_frames > 0) {
    md << "| nobody, after A was dropped | " << slow.after_frames << " | " << fmt("%.1f ms", slow.after_p50) << " | "
       << fmt("%.1f ms", slow.after_p99) << " | " << fmt("%.2f", slow.after_p99 / std::max(1e-9, slow.base_p99))
       << " |\n";
  }
  md << "| C, reading its 1024×1024 frames in a closed loop (control) | " << slow.control_frames << " | "
     << fmt("%.1f ms", slow.control_p50) << " | " << fmt("%.1f ms", slow.control_p99) << " | "
     << fmt("%.2f", slow.control_p99 / std::max(1e-9, slow.base_p99)) << " |\n\n";
  if (slow.a_dropped_s) {
    md << "A was dropped " << fmt("%.2f s", *slow.a_dropped_s) << " after its first request (" << slow.a_requests
       << " requests written in all; the time is when the bench saw the server's log line): `" << slow.a_drop_line
       << "`. The server sent (queued) " << slow.a_frames_rendered
       << " frames for A in all: it starts no new render for a session while one of its frames is unwritten "
          "(before that change, not in this run: about 13 frames for A, and B's p99 rose from 6 to 130 ms). ";
    if (slow.after_frames > 0) {
      md << "The slowest of B's frames after the drop arrived " << fmt("%.0f ms", 1000.0 * slow.after_slowest_at_s)
         << " after the log line. ";
    }
    if (slow.a_send_failed_s)
      md << "A's own first failing write came " << fmt("%.2f s", *slow.a_send_failed_s) << " after its first request. ";
  } else {
    md << "A was not dropped within 15 s after B's loop (" << slow.a_requests << " requests written). ";
  }
  md << "The control ran for as long as A lived (at least 2 s), C getting " << slow.control_c_frames << " frames. ";
  // What the control says, from the figures: whether B loses as much beside a client
  // that reads the same frames (the shared renderer's time) as beside A.
  if (slow.with_p99 <= 1.10 * slow.base_p99) {
    md << "Beside A, B lost nothing beyond the aim's 10%; beside C, which reads its frames, B's p99 is "
       << fmt("%.1f", slow.control_p99 / std::max(1e-9, slow.base_p99))
       << " times its baseline: the shared renderer's time on 1024×1024 frames, which any client that reads may "
          "ask for (sharing the renderer fairly between sessions is another matter than dropping a client).\n\n";
  } else if (slow.control_p99 >= 0.75 * slow.with_p99) {
    md << "B's p99 beside C is " << fmt("%.0f%%", 100.0 * slow.control_p99 / std::max(1e-9, slow.with_p99))
       << " of its p99 beside A: what B loses beside A is mostly the renderer's time on 1024×1024 frames, which a "
          "client "
          "that reads costs too, not a stall of B's own writes.\n\n";
  } else {
    md << "B's p99 beside C is only " << fmt("%.0f%%", 100.0 * slow.control_p99 / std::max(1e-9, slow.with_p99))
       << " of its p99 beside A: the client that does not read cost B more than one that reads the same frames.\n\n";
  }
  md << "Result: " << holds(slow.ok()) << " (B's p99 while A was connected " << fmt("%.1f ms", slow.with_p99)
     << ", against the aim of at most " << fmt("%.1f ms", 1.10 * slow.base_p99)
     << "; A dropped: " << (slow.a_dropped_s ? "yes" : "no") << ").\n\n";

  // 4.
  md << "## 4. Clients that vanish\n\n";
  md << "Tried: " << cyc.cycles << " cycles, one after another, each a new connection: WebSocket upgrade, hello, one "
     << "32×24 frame read, then a TCP reset (SO_LINGER 0, close). The baseline is taken after 50 such cycles of "
     << "warm-up and 2 s, from the server's /proc/PID/fd and VmRSS. Must hold: every cycle gets its frame; after 2 s "
        "the descriptors are back to the baseline count, VmRSS is within +10% of the baseline, and `/metrics` counts "
        "no session open.\n\n";
  md << "| cycles | cycles/s | failed | open fds: baseline / after / after 2 s | VmRSS KiB: baseline / after / after 2 "
        "s "
        "| sessions open after 2 s |\n|---:|---:|---:|---|---|---:|\n";
  md << "| " << cyc.cycles << " | " << fmt("%.0f", cyc.cycles_per_s) << " | " << cyc.failed << " | " << cyc.fds_base
     << " / " << cyc.fds_after << " / " << cyc.fds_settled << " | " << cyc.rss_base << " / " << cyc.rss_after << " / "
     << cyc.rss_settled << " (" << fmt("%+.1f%%", 100.0 * (cyc.rss_settled - cyc.rss_base) / std::max(1L, cyc.rss_base))
     << ") | " << cyc.sessions_open_settled << " |\n\n";
  md << "Result: " << holds(cyc.ok()) << ".\n\n";

  // 5.
  md << "## 5. The idle timeout\n\n";
  md << "Tried (server started with `--idle-timeout 2`): " << idle.runs << " sessions, one after another, each saying "
     << "hello and then nothing. Must hold: each is told `{\"type\":\"bye\",\"reason\":\"idle\"}`, then gets a "
        "WebSocket close frame with code 1001 and reason \"idle for 2 s\", between 2 and 3 s after its hello was "
        "written.\n\n";
  md << "| sessions | told bye \"idle\" | close 1001 \"idle for 2 s\" | hello to bye (median) | hello to close frame "
        "(median, min–max) | seen last |\n|---:|---:|---:|---:|---|---|\n";
  md << "| " << idle.runs << " | " << idle.byes << " | " << idle.closes_as_expected << " | "
     << fmt("%.3f s", idle.median_bye_s) << " | " << fmt("%.3f s", idle.median_close_s) << " ("
     << fmt("%.3f", idle.min_close_s) << "–" << fmt("%.3f s", idle.max_close_s) << ") | " << idle.seen << " |\n\n";
  md << "Result: " << holds(idle.ok()) << ".\n\n";

  // 6.
  md << "## 6. The cost of containing the VDB reader\n\n";
  md << "Containment: `read_vdb_file` reads the file's bytes once (into a sealed memfd), has a child process "
        "(`vlic-reader`, started by `posix_spawn`) parse them (and visit every node) under an address-space limit (16 "
        "times the file and 1 GiB beyond the child's size at its start) and a deadline (a minute and a second per 20 "
        "MB), the child writes the grids again with OpenVDB's writer, and this process parses only that "
        "output, so that a file that crashes or overflows Debian's OpenVDB 10 reader never reaches the server's own "
        "parser. Tried: files written by `openvdb::io::File::write` holding one dense Vec3s grid (every voxel active, "
        "varying values), each read once to warm the page cache, then "
     << vdb_repeats << " times contained and " << vdb_repeats
     << " times in-process (`set_vdb_containment(false)`), interleaved. Must hold: both reads give the file's "
        "grid (its voxel count and a sampled value); the cost is a figure, not an aim.\n\n";
  md << "| grid | file size | contained (median) | in-process (median) | contained ÷ in-process | same grid |\n"
        "|---|---:|---:|---:|---:|---|\n";
  bool vdb_ok = true;
  for (const VdbRow& v : vdb) {
    vdb_ok = vdb_ok && v.same;
    md << "| " << v.n << "³ | " << fmt("%.1f MB", v.file_bytes / 1e6) << " | " << fmt("%.0f ms", v.contained_ms)
       << " | " << fmt("%.0f ms", v.in_process_ms) << " | "
       << fmt("%.2f", v.contained_ms / std::max(1e-9, v.in_process_ms)) << " | " << (v.same ? "yes" : "no") << " |\n";
  }
  md << "\nResult: " << holds(vdb_ok) << ".\n\n";
  md << "Why a child and not a check of the headers: the overflow `fuzz_vdb` found (section 7) is in "
        "`io::bloscFromStream`, called from `InternalNode::readTopology` while it reads an internal node's "
        "compressed tile values: a corrupt length deep inside a grid's topology, past every header a check before "
        "OpenVDB could read (file magic, version, grid descriptors, metadata, transform). Checking those would have "
        "let this file through, and OpenVDB's format cannot be checked further without writing a second reader. "
        "Why the child writes the grids again rather than only validating: without AddressSanitizer the overflow "
        "need not crash the child, and parsing the same bytes in the server would then corrupt its heap. The "
        "price is the factor above, paid once per bake or scene load of a VDB field (a cached bundle's own file, "
        "checksummed first, goes through the same path).\n\n";

  // 7.
  md << fuzz_section(fuzz_summaries);

  md << "## How to rerun\n\n";
  md << "- `build/bin/vlic-bench-reliability" << fuzz_args << "` rewrites this file (this run measured for "
     << fmt("%.0f s", run_s)
     << "; `--quick` for a smoke run, `--out FILE` to write elsewhere); `bench/run.sh` runs "
        "it too, with every `build-fuzz/summary*.json` there is.\n";
  md << "- The fuzz figures: `scripts/fuzz.sh --seconds 60 --summary build-fuzz/summary-json.json --target "
        "fuzz_request "
        "...` for the six fast targets, `scripts/fuzz.sh --seconds 7800 --runs 100000 --workers 2 --target fuzz_vdb "
        "--summary build-fuzz/summary-vdb.json` for the VDB reader, which stops at the aim of 10^5 executions (a "
        "child process per input, so far slower than the others: its exec/s and seconds are in the table above).\n";
  md << "- `ctest -L reliability` runs the threat matrix's tests (`reliability_server`); `ctest -L integration` and "
        "`ctest -L unit` the rows named from `integration_server` and `unit_scene`.\n";

  const std::string tmp = out + ".tmp";
  {
    std::ofstream f(tmp);
    f << md.str();
    if (!f) {
      std::fprintf(stderr, "reliability: cannot write %s\n", tmp.c_str());
      return 1;
    }
  }
  fs::rename(tmp, out);
  std::fprintf(stderr, "reliability: wrote %s (%.0f s of measuring)\n", out.c_str(), run_s);
  return 0;
}
