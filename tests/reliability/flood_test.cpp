// Connections that never authenticate, or never send a byte, must not lock anyone else
// out (issue 20, defects 1 and 2): the real server under a descriptor limit of 256.
#include "server_fixture.h"

#include <sys/resource.h>
#include <sys/stat.h>

#include <memory>

namespace vlic::itest {
namespace {

// The test itself holds hundreds of sockets.
void raise_own_descriptor_limit() {
  rlimit rl{};
  ASSERT_EQ(::getrlimit(RLIMIT_NOFILE, &rl), 0);
  rl.rlim_cur = rl.rlim_max;
  ASSERT_EQ(::setrlimit(RLIMIT_NOFILE, &rl), 0);
  ASSERT_GE(rl.rlim_cur, 2048u) << "the test needs 2048 descriptors";
}

// GET /healthz on a fresh connection, giving up after `deadline`: the status, or 0.
int healthz_within(int port, std::chrono::seconds deadline) {
  net::io_context ioc;
  beast::tcp_stream s(ioc);
  s.expires_after(deadline);
  http::request<http::empty_body> req{http::verb::get, "/healthz", 11};
  req.set(http::field::host, "127.0.0.1");
  beast::flat_buffer b;
  http::response<http::string_body> res;
  int status = 0;
  s.async_connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)),
                  [&](beast::error_code ec) {
                    if (ec) return;
                    http::async_write(s, req, [&](beast::error_code wec, std::size_t) {
                      if (wec) return;
                      http::async_read(s, b, res, [&](beast::error_code rec, std::size_t) {
                        if (!rec) status = static_cast<int>(res.result_int());
                      });
                    });
                  });
  ioc.run();
  return status;
}

}  // namespace

class FloodTest : public ServerFixture {
 protected:
  static void SetUpTestSuite() {
    // 256 descriptors: before the connection cap, 300 silent sockets made accept fail
    // ("Too many open files") until they timed out.
    prefix_args_ = {"/usr/bin/prlimit", "--nofile=256:256", "--"};
    ServerFixture::SetUpTestSuite();
  }
};

// WebSockets that never say hello counted toward --max-sessions (64): 100 of them locked
// every client out. Now they have a pool of their own whose oldest give way.
TEST_F(FloodTest, UnauthenticatedWebSocketsHoldNoSessionSlots) {
  raise_own_descriptor_limit();
  std::vector<std::unique_ptr<RawClient>> silent;
  for (int i = 0; i < 100; ++i) silent.push_back(std::make_unique<RawClient>(port_));
  RawClient c(port_);
  c.hello(token_);
  c.send(R"({"v":1,"id":2,"type":"render","width":32,"height":24})");
  EXPECT_EQ(c.read().rfind("<binary ", 0), 0u);
  const auto m = http_get(port_, "/metrics").body();
  EXPECT_GE(metric(m, "vlic_connections_evicted_total"), 100 - 8) << m;  // 8 of one address may wait
}

// Silent TCP connections beyond the descriptor limit: the oldest give way, so /healthz and
// a WebSocket client are served at once, and accept never fails for long.
TEST_F(FloodTest, SilentSocketsBeyondTheDescriptorLimitLockNobodyOut) {
  raise_own_descriptor_limit();
  net::io_context ioc;
  std::vector<tcp::socket> silent;
  const tcp::endpoint server(net::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port_));
  for (int i = 0; i < 600; ++i) {
    silent.emplace_back(ioc);
    silent.back().connect(server);
  }
  EXPECT_EQ(healthz_within(port_, std::chrono::seconds(10)), 200);
  RawClient c(port_);
  c.hello(token_);
  c.send(R"({"v":1,"id":2,"type":"render","width":32,"height":24})");
  EXPECT_EQ(c.read().rfind("<binary ", 0), 0u);
  const auto m = http_get(port_, "/metrics").body();
  // Under the cap: 256 descriptors less the reserve.
  EXPECT_LE(metric(m, "vlic_connections_open"), 256 - 64) << m;
  EXPECT_GT(metric(m, "vlic_connections_evicted_total"), 0) << m;
}

}  // namespace vlic::itest

namespace vlic::itest {

// Issue 20, defect 3: scene_list hashed every scene's VDB field file on the network thread.
// A 2 GiB file froze every session for 5.9 s, and a scene naming /dev/zero hung the server
// for good (SIGTERM ignored). Now lists are made on the registry's lister thread, and only
// regular files of a sane size are read.
TEST_F(FloodTest, ScenesThatNameDevicesOrHugeFilesStallNobody) {
  const fs::path scenes = dir_ / "scenes";
  auto vdb_scene = [&](const std::string& name, const fs::path& file) {
    std::ofstream(scenes / (name + ".json")) << R"({"name":")" << name << R"(","field":{"kind":"vdb","file":")"
                                             << file.string() << R"(","grid":"v"},"resolution":[8,8,8]})";
  };
  vdb_scene("zero", "/dev/zero");
  const fs::path fifo = dir_ / "field.fifo";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  vdb_scene("fifo", fifo);
  const fs::path big = dir_ / "big.vdb";  // 1 GiB, sparse: no disk is used
  { std::ofstream(big).put('\0'); }
  fs::resize_file(big, std::uintmax_t{1} << 30);
  vdb_scene("big", big);

  RawClient lister(port_);
  lister.hello(token_);
  lister.send(R"({"v":1,"id":5,"type":"scene_list"})");
  // Meanwhile another session is served: its hello and frame do not wait for the list.
  RawClient other(port_);
  other.hello(token_);
  other.send(R"({"v":1,"id":2,"type":"render","width":32,"height":24})");
  EXPECT_EQ(other.read().rfind("<binary ", 0), 0u);
  const auto frame_at = std::chrono::steady_clock::now();
  const std::string list = lister.read();
  const auto list_at = std::chrono::steady_clock::now();
  EXPECT_LT(frame_at, list_at) << "the frame waited for the list";
  EXPECT_NE(list.find(R"("name":"big")"), std::string::npos) << list;  // hashed, in its turn
  EXPECT_EQ(list.find(R"("name":"zero")"), std::string::npos) << list;
  EXPECT_EQ(list.find(R"("name":"fifo")"), std::string::npos) << list;
  // Loading one is refused with the reason, at once.
  lister.send(R"({"v":1,"id":6,"type":"load_scene","name":"zero"})");
  const std::string refused = lister.read();
  EXPECT_NE(refused.find("bake_failed"), std::string::npos) << refused;
  EXPECT_NE(refused.find("/dev/zero is not a regular file"), std::string::npos) << refused;
  // (TearDownTestSuite then checks that SIGTERM stops the server cleanly.)
}

}  // namespace vlic::itest

namespace vlic::itest {

// Issue 20, defect 9: one client made 898 wrong-token attempts a second (2700 log lines a
// second). After 5 wrong tokens an address waits: 1 s, then twice as long each time.
TEST_F(FloodTest, WrongTokensFromOneAddressAreSlowedDown) {
  int wrong = 0, paused = 0;
  for (int i = 0; i < 20; ++i) {
    try {
      RawClient c(port_);
      c.send(R"({"v":1,"id":1,"type":"hello","token":"00000000000000000000000000000000"})");
      wrong += c.read().find("bad_token") != std::string::npos;
    } catch (const beast::system_error&) {
      ++paused;  // the upgrade was answered 429
    }
  }
  EXPECT_EQ(wrong, 6);  // 5 free, and the sixth that starts the pause
  EXPECT_EQ(paused, 14);
  EXPECT_GE(metric(http_get(port_, "/metrics").body(), "vlic_wrong_token_pauses_total"), 14);
  // Once the pause is over, the right token gets in, and the address starts afresh.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  std::unique_ptr<RawClient> ok;
  while (!ok && std::chrono::steady_clock::now() < deadline) {
    try {
      ok = std::make_unique<RawClient>(port_);
    } catch (const beast::system_error&) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));  // polling, not synchronisation
    }
  }
  ASSERT_TRUE(ok) << "still refused after 10 s";
  ok->hello(token_);
  RawClient again(port_);
  again.send(R"({"v":1,"id":1,"type":"hello","token":"00000000000000000000000000000000"})");
  EXPECT_NE(again.read().find("bad_token"), std::string::npos);
}

}  // namespace vlic::itest

namespace vlic::itest {

// Issue 20, defect 4: 34 small requests in one burst closed the session ("16 messages
// queued unread") although the client was reading; the rate limit allows bursts of 500.
TEST_F(FloodTest, ABurstOfSmallRequestsIsAnsweredWhole) {
  RawClient c(port_);
  c.hello(token_);
  std::string burst;
  constexpr int kRequests = 200;
  for (int i = 0; i < kRequests; ++i) c.send(R"({"v":1,"id":)" + std::to_string(100 + i) + R"(,"type":"stats"})");
  int answered = 0;
  for (int i = 0; i < kRequests; ++i) answered += c.read().find(R"("type":"stats")") != std::string::npos;
  EXPECT_EQ(answered, kRequests);
  c.send(R"({"v":1,"id":9,"type":"render","width":32,"height":24})");
  EXPECT_EQ(c.read().rfind("<binary ", 0), 0u);  // and the session goes on
}

}  // namespace vlic::itest

namespace vlic::itest {

// Issue 20, smaller points: malformed HTTP got no status at all, the connection just closed.
TEST_F(FloodTest, MalformedHttpIsAnsweredWithItsStatus) {
  auto raw = [&](const std::string& request) { return http_status_line(port_, request); };
  EXPECT_EQ(raw("GET / HTTP/1.1\r\nHost: x\r\nX-Big: " + std::string(9000, 'a') + "\r\n\r\n"),
            "HTTP/1.1 431 Request Header Fields Too Large");
  EXPECT_EQ(raw("GET / HTTP/9.9\r\n\r\n"), "HTTP/1.1 400 Bad Request");
  EXPECT_EQ(raw("G\x01T / HTTP/1.1\r\n\r\n"), "HTTP/1.1 400 Bad Request");
  EXPECT_EQ(healthz_within(port_, std::chrono::seconds(10)), 200);  // and it goes on serving
}

}  // namespace vlic::itest
