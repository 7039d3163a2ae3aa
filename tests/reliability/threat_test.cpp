// The threat matrix of docs/reliability.md, row by row: what a hostile or broken client,
// scene file or machine tries, against the real server. Each test names its row. The
// load rows' figures come from bench/reliability_bench, not from here: no test is timed.
#include "server_fixture.h"

#include <sys/resource.h>
#include <sys/stat.h>

#include <cerrno>
#include <cstring>

#include <memory>

namespace vlic::itest {
namespace {

// The next message after a close frame is expected: the read fails with `closed` and the
// close frame's code and reason are kept.
websocket::close_reason read_close(RawClient& c, std::chrono::milliseconds within) {
  beast::error_code ec;
  (void)c.read_for(within, ec);
  EXPECT_EQ(ec, websocket::error::closed) << "no close frame: " << ec.message();
  return c.ws.reason();
}

bool renders(RawClient& c, int id) {
  c.send(R"({"v":1,"id":)" + std::to_string(id) + R"(,"type":"render","width":32,"height":24})");
  return c.read().rfind("<binary ", 0) == 0;
}

}  // namespace

// ---- auth ----------------------------------------------------------------------------

class AuthTest : public ServerFixture {
 protected:
  static void SetUpTestSuite() {
    extra_args_ = {"--max-sessions", "2"};
    capture_log_ = true;
    ServerFixture::SetUpTestSuite();
  }
};

// Row "auth: session limit": with two sessions open a third is refused (503) at the
// upgrade, and a slot freed is a slot taken again.
TEST_F(AuthTest, TheSessionLimitRefusesAtTheUpgradeAndFreesOnClose) {
  auto a = std::make_unique<RawClient>(port_);
  a->hello(token_);
  RawClient b(port_);
  b.hello(token_);
  // Refused at the upgrade, before any WebSocket exists (a race of hellos past it is
  // answered too_many_sessions, as the unit tests of Session check).
  EXPECT_EQ(http_status_line(port_,
                             "GET /ws HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\n"
                             "Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                             "Sec-WebSocket-Version: 13\r\n\r\n"),
            "HTTP/1.1 503 Service Unavailable");
  a->send(R"({"v":1,"id":9,"type":"bye"})");
  EXPECT_NE(a->read().find("\"bye\""), std::string::npos);
  a.reset();
  // The server frees the slot when the session's last handler is done: poll for it.
  bool in = false;
  for (int i = 0; i < 50 && !in; ++i) {
    try {
      RawClient c(port_);
      c.send(R"({"v":1,"id":1,"type":"hello","token":")" + token_ + R"("})");
      in = c.read().find("\"welcome\"") != std::string::npos;
    } catch (const beast::system_error&) {  // 503 until the slot is free
    }
    if (!in) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_TRUE(in) << "the freed slot was not given to a new session";
}

// Row "auth: hello deadline": a WebSocket that never says hello is closed with a policy
// close frame after the 5 s deadline, holding no session slot meanwhile.
TEST_F(AuthTest, AConnectionThatNeverSaysHelloIsClosedAtTheDeadline) {
  RawClient silent(port_);
  RawClient a(port_);
  a.hello(token_);
  RawClient b(port_);
  b.hello(token_);  // both slots taken while the silent one waits: it holds none
  const auto why = read_close(silent, std::chrono::seconds(10));
  EXPECT_EQ(why.code, websocket::close_code::policy_error);
  EXPECT_EQ(std::string(why.reason.c_str()), "no hello within 5 s");
}

// Row "auth: the token never in the log": after right and wrong tokens, renders and a
// token-like client name, the log holds neither token.
TEST_F(AuthTest, TheTokenNeverReachesTheLog) {
  std::string wrong = token_;
  wrong[0] = wrong[0] == 'a' ? 'b' : 'a';
  {
    RawClient c(port_);
    c.send(R"({"v":1,"id":1,"type":"hello","token":")" + wrong + R"("})");
    EXPECT_EQ(c.read_error().code, "bad_token");
  }
  {
    RawClient c(port_);
    c.send(R"({"v":1,"id":1,"type":"hello","token":")" + token_ + R"(","client":"probe"})");
    EXPECT_NE(c.read().find("\"welcome\""), std::string::npos);
    EXPECT_TRUE(renders(c, 2));
    c.send(R"({"v":1,"id":3,"type":"hello","token":")" + token_ + R"("})");  // a second hello
    (void)c.read();
  }
  const std::string log = server_log();
  EXPECT_NE(log.find("session"), std::string::npos) << "the log was not captured";
  EXPECT_EQ(log.find(token_), std::string::npos) << log;
  EXPECT_EQ(log.find(wrong), std::string::npos) << log;
}

// ---- framing, numbers, paths -----------------------------------------------------------

class InputTest : public ServerFixture {};

// Row "framing: binary frames": refused with bad_message; the session goes on.
TEST_F(InputTest, BinaryMessagesAreRefusedAndTheSessionGoesOn) {
  RawClient c(port_);
  c.hello(token_);
  const std::uint8_t bytes[] = {0x00, 0xff, 0x10, 0x7b};
  c.ws.binary(true);
  c.ws.write(net::buffer(bytes));
  const auto e = c.read_error();
  EXPECT_EQ(e.code, "bad_message");
  EXPECT_NE(e.message.find("binary"), std::string::npos) << e.message;
  EXPECT_TRUE(renders(c, 2));
}

// Row "framing: invalid UTF-8": a text frame that is not UTF-8 is closed with 1007, as
// RFC 6455 says; other sessions go on.
TEST_F(InputTest, InvalidUtf8TextIsClosedWithItsCode) {
  RawClient other(port_);
  other.hello(token_);
  RawClient c(port_);
  c.hello(token_);
  c.send(std::string("{\"v\":1,\"id\":2,\"type\":\"stats\",\"x\":\"\xc3\x28\"}"));
  EXPECT_EQ(read_close(c, std::chrono::seconds(10)).code, websocket::close_code::bad_payload);
  EXPECT_TRUE(renders(other, 3));
}

// Row "framing: the 1 MiB close": messages over the 64 KiB limit are answered too_large
// up to 1 MiB (read, then dropped); beyond that the connection is closed with 1009 without
// reading the rest.
TEST_F(InputTest, MessagesBeyondOneMebibyteAreClosedWith1009) {
  RawClient c(port_);
  c.hello(token_);
  c.send(std::string(512 * 1024, ' '));
  EXPECT_EQ(c.read_error().code, "too_large");
  EXPECT_TRUE(renders(c, 2));
  c.send(std::string((1 << 20) + 1024, ' '));
  EXPECT_EQ(read_close(c, std::chrono::seconds(10)).code, websocket::close_code::too_big);
  RawClient next(port_);
  next.hello(token_);
  EXPECT_TRUE(renders(next, 3));
}

// Row "numbers: tiny fov and ortho height" (defect 5): views that cannot be rendered are
// refused when they are set, and the session keeps rendering its last good view.
TEST_F(InputTest, CamerasThatCannotRenderAreRefusedWhenSet) {
  RawClient c(port_);
  c.hello(token_);
  c.send(R"({"v":1,"id":2,"type":"camera","eye":[0.5,0.5,3],"target":[0.5,0.5,0.5],"fov_deg":1e-10})");
  EXPECT_EQ(c.read_error().code, "bad_view");
  c.send(R"({"v":1,"id":3,"type":"camera","eye":[0.5,0.5,3],"target":[0.5,0.5,0.5],"projection":"orthographic",)"
         R"("ortho_height":1e-9})");
  EXPECT_EQ(c.read_error().code, "bad_view");
  c.send(R"({"v":1,"id":4,"type":"camera","eye":[1e300,0.5,3],"target":[0.5,0.5,0.5]})");
  const auto far = c.read_error();
  EXPECT_EQ(far.code, "bad_view");
  EXPECT_EQ(far.message.find("parallel"), std::string::npos) << far.message;
  EXPECT_TRUE(renders(c, 5));
}

// Row "numbers: quality bounds": JPEG quality and reduction outside their ranges.
TEST_F(InputTest, QualityAndReductionOutsideTheirRangesAreRefused) {
  RawClient c(port_);
  c.hello(token_);
  for (const char* q : {"0", "101", "-5", "1e9", "50.5", "\"high\""}) {
    c.send(std::string(R"({"v":1,"id":2,"type":"render","width":32,"height":24,"format":"jpeg","quality":)") + q + "}");
    const auto e = c.read_error();
    EXPECT_EQ(e.code, "bad_message") << q;
    EXPECT_NE(e.message.find("render.quality"), std::string::npos) << q << ": " << e.message;
  }
  c.send(R"({"v":1,"id":3,"type":"render","width":32,"height":24,"reduction":0})");
  EXPECT_EQ(c.read_error().code, "bad_message");
  EXPECT_TRUE(renders(c, 4));
}

// Row "paths: names with NUL": a scene name or token holding NUL (valid JSON: \u0000)
// never reaches the filesystem as a shorter name.
TEST_F(InputTest, NamesWithNulAreRefused) {
  RawClient c(port_);
  c.send(R"({"v":1,"id":1,"type":"hello","token":")" + token_ + R"(\u0000"})");
  EXPECT_EQ(c.read_error().code, "bad_token");
  RawClient d(port_);
  d.hello(token_);
  d.send(R"({"v":1,"id":2,"type":"load_scene","name":"tiny\u0000"})");
  const auto e = d.read_error();
  EXPECT_TRUE(e.code == "bad_message" || e.code == "unknown_scene") << e.code;
  EXPECT_NE(e.message.find("[A-Za-z0-9_-]"), std::string::npos) << e.message;
  EXPECT_TRUE(renders(d, 3));
}

// Row "paths: symlinks in the scenes directory": a scene file may be a link to another
// scene file in the directory (an alias), never to a file outside it.
TEST_F(InputTest, SceneLinksMayNotLeaveTheScenesDirectory) {
  const fs::path scenes = dir_ / "scenes";
  fs::create_directories(dir_ / "elsewhere");
  fs::copy_file(scenes / "tiny.json", dir_ / "elsewhere" / "outside.json");
  fs::create_symlink(dir_ / "elsewhere" / "outside.json", scenes / "outside.json");
  fs::create_symlink("tiny.json", scenes / "alias.json");
  RawClient c(port_);
  c.hello(token_);
  c.send(R"({"v":1,"id":2,"type":"scene_list"})");
  const std::string list = c.read();
  EXPECT_NE(list.find(R"("name":"alias")"), std::string::npos) << list;
  EXPECT_EQ(list.find(R"("name":"outside")"), std::string::npos) << list;
  c.send(R"({"v":1,"id":3,"type":"load_scene","name":"outside"})");
  const auto e = c.read_error();
  EXPECT_EQ(e.code, "unknown_scene");
  EXPECT_NE(e.message.find("outside the scenes directory"), std::string::npos) << e.message;
  EXPECT_EQ(e.message.find("elsewhere"), std::string::npos) << "the error names where the link points";
  c.send(R"({"v":1,"id":4,"type":"load_scene","name":"alias"})");
  std::string m;
  do m = c.read();  // progress, then the scene's info
  while (m.find("\"progress\"") != std::string::npos);
  EXPECT_NE(m.find("scene_info"), std::string::npos) << m;
  fs::remove(scenes / "outside.json");
  fs::remove(scenes / "alias.json");
}

// ---- HTTP ------------------------------------------------------------------------------

// Row "HTTP: 404s": unknown paths, traversal and absolute-form targets.
TEST_F(InputTest, UnknownPathsAre404AndTraversalFindsNothing) {
  for (const char* target : {"/nope", "/../../etc/passwd", "/%2e%2e/%2e%2e/etc/passwd", "/app.js/x", "//etc/passwd"}) {
    EXPECT_EQ(http_status_line(
                  port_, std::string("GET ") + target + " HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n"),
              "HTTP/1.1 404 Not Found")
        << target;
  }
  EXPECT_EQ(http_status_line(port_, "GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n"),
            "HTTP/1.1 200 OK");
}

// Row "HTTP: slow-loris": a client that dribbles its request line and headers a byte at a
// time is cut off at the first-request deadline (5 s), while /healthz is answered.
TEST_F(InputTest, ASlowLorisRequestIsCutOffAtItsDeadline) {
  net::io_context ioc;
  tcp::socket s(ioc);
  s.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port_)));
  const std::string request = "GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: " + std::string(100, 'a');
  const auto start = std::chrono::steady_clock::now();
  bool cut = false;
  for (std::size_t i = 0; i < request.size() && !cut; ++i) {
    beast::error_code ec;
    net::write(s, net::buffer(&request[i], 1), ec);
    cut = static_cast<bool>(ec);
    if (i == 20) {
      EXPECT_EQ(http_status_line(port_, "GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n"),
                "HTTP/1.1 200 OK");
    }
    // Is the connection closed yet? (a closed socket reads EOF at once)
    s.non_blocking(true);
    char b;
    s.read_some(net::buffer(&b, 1), ec);
    s.non_blocking(false);
    if (ec && ec != net::error::would_block) cut = true;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_TRUE(cut) << "a 10-second dribble was served to the end";
  EXPECT_LT(seconds, 9.0);
}

// ---- idle timeout ------------------------------------------------------------------------

class IdleTest : public ServerFixture {
 protected:
  static void SetUpTestSuite() {
    extra_args_ = {"--idle-timeout", "2"};
    ServerFixture::SetUpTestSuite();
  }
};

// Row "load: the idle timeout": a silent session is told bye "idle" and gets a close frame
// (1001, "idle for 2 s"); it used to be dropped with no close frame at all.
TEST_F(IdleTest, ASilentSessionIsToldWhyItIsClosed) {
  RawClient c(port_);
  c.hello(token_);
  beast::error_code ec;
  const std::string bye = c.read_for(std::chrono::seconds(10), ec);
  ASSERT_FALSE(ec) << ec.message();
  EXPECT_NE(bye.find(R"("type":"bye")"), std::string::npos) << bye;
  EXPECT_NE(bye.find(R"("reason":"idle")"), std::string::npos) << bye;
  const auto why = read_close(c, std::chrono::seconds(10));
  EXPECT_EQ(why.code, websocket::close_code::going_away);
  EXPECT_EQ(std::string(why.reason.c_str()), "idle for 2 s");
}

// A session that keeps talking is never idle, though each message is far apart from the
// hello: the timer counts from the last message.
TEST_F(IdleTest, ATalkingSessionStaysOpen) {
  RawClient c(port_);
  c.hello(token_);
  for (int i = 0; i < 8; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(500));  // 4 s in all, each gap a quarter of the timeout
    c.send(R"({"v":1,"id":)" + std::to_string(10 + i) + R"(,"type":"stats"})");
    EXPECT_NE(c.read().find(R"("type":"stats")"), std::string::npos) << "closed after " << i << " messages";
  }
}

// ---- faults --------------------------------------------------------------------------

// Row "faults: EGL failures": without a usable EGL the server says why and exits 1, no
// signal, no core.
TEST(FaultTest, NoEglIsAClearErrorAndExitOne) {
  const fs::path dir = fs::temp_directory_path() / ("vlic-egl-" + std::to_string(::getpid()));
  fs::create_directories(dir / "scenes");
  std::ofstream(dir / "scenes" / "t.json") << R"({"name":"t","resolution":[16,16,16],"lic":{"length_voxels":3}})";
  std::string log;
  ::setenv("__EGL_VENDOR_LIBRARY_FILENAMES", (dir / "none.json").c_str(), 1);
  const int rc =
      run_process({VLIC_SERVER_BIN, "--cache", (dir / "cache").string(), "serve", "--scene", "t", "--scenes",
                   (dir / "scenes").string(), "--listen", "127.0.0.1:0", "--token-file", (dir / "token").string()},
                  &log);
  ::unsetenv("__EGL_VENDOR_LIBRARY_FILENAMES");
  EXPECT_EQ(rc, 1) << log;
  EXPECT_NE(log.find("EGL"), std::string::npos) << log;
  EXPECT_EQ(log.find("listening on"), std::string::npos) << log;
  fs::remove_all(dir);
}

// Row "faults: kill -9 mid-bake and mid-commit" (defect 7): a bake killed at any point
// leaves no partial bundle once the server runs again, and the bake completes.
TEST(FaultTest, AKilledBakeLeavesNoPartialBundle) {
  const fs::path dir = fs::temp_directory_path() / ("vlic-kill-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir / "scenes");
  fs::create_directories(dir / "cache");
  std::ofstream(dir / "scenes" / "k.json") << R"({"name":"k","resolution":[96,96,96],"lic":{"length_voxels":12}})";
  // Mid-commit: the partial bundle of a process that died while writing it.
  fs::create_directories(dir / "cache" / "k-0000000000000000.tmp-999999999");
  std::ofstream(dir / "cache" / "k-0000000000000000.tmp-999999999" / "lic.vdb") << "half a file";
  // Mid-bake: killed once it reports progress.
  std::vector<std::string> args = {VLIC_SERVER_BIN,
                                   "--cache",
                                   (dir / "cache").string(),
                                   "serve",
                                   "--scene",
                                   "k",
                                   "--scenes",
                                   (dir / "scenes").string(),
                                   "--listen",
                                   "127.0.0.1:0",
                                   "--token-file",
                                   (dir / "token").string()};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  int err[2];
  ASSERT_EQ(::pipe(err), 0);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_adddup2(&fa, err[1], STDERR_FILENO);
  posix_spawn_file_actions_addclose(&fa, err[0]);
  pid_t pid = 0;
  ASSERT_EQ(posix_spawn(&pid, argv[0], &fa, nullptr, argv.data(), environ), 0);
  posix_spawn_file_actions_destroy(&fa);
  ::close(err[1]);
  std::string seen;
  char buf[512];
  for (ssize_t n; seen.find("bake lic: 20%") == std::string::npos && (n = ::read(err[0], buf, sizeof buf)) > 0;) {
    seen.append(buf, static_cast<std::size_t>(n));
  }
  ::kill(pid, SIGKILL);
  int status = 0;
  ::waitpid(pid, &status, 0);
  ::close(err[0]);
  ASSERT_NE(seen.find("bake lic: 20%"), std::string::npos) << seen;
  // The next run bakes from the start and tidies up: one bundle, no partial one.
  std::string log;
  ASSERT_EQ(
      run_process({VLIC_SERVER_BIN, "--cache", (dir / "cache").string(), "bake", (dir / "scenes" / "k.json").string()},
                  &log),
      0)
      << log;
  int bundles = 0, partial = 0;
  for (const auto& e : fs::directory_iterator(dir / "cache")) {
    const std::string n = e.path().filename().string();
    partial += n.find(".tmp-") != std::string::npos;
    bundles += n.find(".tmp-") == std::string::npos && fs::exists(e.path() / "manifest.json");
  }
  EXPECT_EQ(partial, 0) << log;
  EXPECT_EQ(bundles, 1) << log;
  fs::remove_all(dir);
}

// Row "faults: out of memory": under an address-space limit (ulimit -v) a frame too large
// for it fails alone, saying so, and the session and the server go on.
class MemoryTest : public ServerFixture {};

TEST_F(MemoryTest, AFrameTooLargeForTheMemoryLimitFailsAlone) {
  // The limit is set on the running server, 160 MiB above what it holds at rest (its
  // thread stacks and llvmpipe's vary with the machine's cores): a 4096 x 4096 frame
  // needs 192 MiB of colour and depth alone.
  std::ifstream status("/proc/" + std::to_string(server_pid_) + "/status");
  std::string line;
  long vm_kib = 0;
  while (std::getline(status, line)) {
    if (line.rfind("VmSize:", 0) == 0) vm_kib = std::stol(line.substr(7));
  }
  ASSERT_GT(vm_kib, 0);
  const rlimit limit{static_cast<rlim_t>(vm_kib + 160 * 1024) * 1024, static_cast<rlim_t>(vm_kib + 160 * 1024) * 1024};
  ASSERT_EQ(::prlimit(server_pid_, RLIMIT_AS, &limit, nullptr), 0) << std::strerror(errno);
  RawClient c(port_);
  c.hello(token_);
  c.send(R"({"v":1,"id":2,"type":"render","width":4096,"height":4096})");
  const auto e = c.read_error();
  EXPECT_EQ(e.code, "render_failed");
  EXPECT_NE(e.message.find("out of memory"), std::string::npos) << e.message;
  EXPECT_TRUE(renders(c, 3));
  RawClient other(port_);
  other.hello(token_);
  EXPECT_TRUE(renders(other, 4));
}

}  // namespace vlic::itest
