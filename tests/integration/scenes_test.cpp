// Scenes by name over the socket (scene_list, load_scene with the bake's progress), the
// Origin allow list and the per-session request rate: the real server and the real CLI.
#include "server_fixture.h"

#include <chrono>
#include <string>
#include <vector>

using namespace vlic;
using namespace vlic::itest;

namespace {

// A server of its own with a low request rate, so that the limit is reached in a test.
class ScenesTest : public ServerFixture {
 protected:
  static void SetUpTestSuite() {
    // Two render threads on one device: sessions are spread over them (RenderPool).
    extra_args_ = {"--max-requests-per-second", "20", "--egl-devices",  "0,0",
                   "--write-timeout",           "2",  "--allow-origin", "https://viewer.example.org"};
    ServerFixture::SetUpTestSuite();
    // Scenes the server was not started with: the scenes directory is read per request.
    std::ofstream(dir_ / "scenes" / "small.json")
        << R"({"name":"small","resolution":[20,16,12],"lic":{"length_voxels":3,"method":"direct"}})";
    std::ofstream(dir_ / "scenes" / "broken.json") << R"({"name":"broken","resolution":[20,16]})";
  }
};

template <class T>
T reply_as(const std::string& s) {
  auto d = protocol::decode_reply(s);
  EXPECT_TRUE(std::holds_alternative<protocol::Reply>(d)) << s;
  if (!std::holds_alternative<protocol::Reply>(d)) return {};
  const auto& body = std::get<protocol::Reply>(d).body;
  EXPECT_TRUE(std::holds_alternative<T>(body)) << s;
  return std::holds_alternative<T>(body) ? std::get<T>(body) : T{};
}

template <class T>
bool holds(const std::string& s) {
  auto d = protocol::decode_reply(s);
  return std::holds_alternative<protocol::Reply>(d) && std::holds_alternative<T>(std::get<protocol::Reply>(d).body);
}

// Upgrade with an Origin header: the HTTP status of the answer.
int upgrade_status(int port, const std::string& origin) {
  net::io_context ioc;
  tcp::socket s(ioc);
  tcp::resolver r(ioc);
  net::connect(s, r.resolve("127.0.0.1", std::to_string(port)));
  http::request<http::empty_body> req{http::verb::get, "/ws", 11};
  req.set(http::field::host, "127.0.0.1");
  req.set(http::field::connection, "Upgrade");
  req.set(http::field::upgrade, "websocket");
  req.set(http::field::sec_websocket_version, "13");
  req.set(http::field::sec_websocket_key, "dGhlIHNhbXBsZSBub25jZQ==");
  req.set(http::field::origin, origin);
  http::write(s, req);
  beast::flat_buffer b;
  http::response_parser<http::empty_body> res;
  res.skip(true);  // a 101 has no body
  http::read_header(s, b, res);
  return static_cast<int>(res.get().result_int());
}

}  // namespace

TEST_F(ScenesTest, LoadSceneBakesWithProgressAndSwitchesOnlyThatSession) {
  RawClient a(port_), b(port_);
  a.hello(token_);
  b.hello(token_);
  a.send(R"({"v":1,"id":2,"type":"scene_list"})");
  auto list = reply_as<protocol::SceneList>(a.read());
  EXPECT_EQ(list.current, "tiny");
  ASSERT_EQ(list.scenes.size(), 2u);  // broken.json does not parse
  EXPECT_EQ(list.scenes[0], (protocol::SceneEntry{"small", false, false}));
  EXPECT_EQ(list.scenes[1], (protocol::SceneEntry{"tiny", true, true}));

  a.send(R"({"v":1,"id":3,"type":"load_scene","name":"small"})");
  int progress = 0;
  double last = -1.0;
  std::string stage, s;
  // The bake's stages in order. A progress message still waiting in the session's queue
  // is replaced by the next one, so a client that reads late (a busy machine) may see
  // fewer messages, but never a stage out of order or a fraction going back.
  const std::vector<std::string> order = {"field", "noise", "lic", "quantize"};
  std::size_t at = 0;
  for (;;) {
    s = a.read();
    if (!holds<protocol::Progress>(s)) break;
    const auto p = reply_as<protocol::Progress>(s);
    if (p.stage != stage) {
      last = -1.0, stage = p.stage;
      while (at < order.size() && order[at] != stage) ++at;
      EXPECT_LT(at, order.size()) << "stage \"" << stage << "\" unknown or out of order";
    }
    EXPECT_GE(p.fraction, last) << s;  // each stage counts up
    last = p.fraction;
    ++progress;
  }
  EXPECT_GE(progress, 1) << "a bake reports its progress";
  const auto info = reply_as<protocol::SceneInfo>(s);
  EXPECT_EQ(info.name, "small");
  EXPECT_EQ(info.dims, (std::array<int, 3>{20, 16, 12}));

  // Session a renders the new scene; b still views the first one.
  a.send(R"({"v":1,"id":4,"type":"render","width":40,"height":30})");
  int w = 0, h = 0;
  EXPECT_FALSE(read_frame_pixels(a, w, h).empty());
  EXPECT_EQ(w, 40);
  b.send(R"({"v":1,"id":5,"type":"scene_info"})");
  EXPECT_EQ(reply_as<protocol::SceneInfo>(b.read()).name, "tiny");

  // Now loaded: a second load (by b) has no progress and the same scene.
  b.send(R"({"v":1,"id":6,"type":"load_scene","name":"small"})");
  s = b.read();
  EXPECT_TRUE(holds<protocol::SceneInfo>(s)) << s;
  b.send(R"({"v":1,"id":7,"type":"scene_list"})");
  list = reply_as<protocol::SceneList>(b.read());
  EXPECT_EQ(list.current, "small");
  EXPECT_EQ(list.scenes[0], (protocol::SceneEntry{"small", true, true}));

  // Names only, never paths; unknown and broken scenes say what is wrong.
  a.send(R"({"v":1,"id":8,"type":"load_scene","name":"../tiny"})");
  EXPECT_EQ(a.read_error().code, "bad_message");
  a.send(R"({"v":1,"id":9,"type":"load_scene","name":"nope"})");
  auto e = a.read_error();
  EXPECT_EQ(e.code, "unknown_scene");
  // The names of the scene files there are (none is read to answer: a broken one too).
  EXPECT_NE(e.message.find("(it has broken, small, tiny)"), std::string::npos) << e.message;
  a.send(R"({"v":1,"id":10,"type":"load_scene","name":"broken"})");
  e = a.read_error();
  EXPECT_EQ(e.code, "bake_failed");
  EXPECT_NE(e.message.find("resolution"), std::string::npos) << e.message;
  // The session still views its scene.
  a.send(R"({"v":1,"id":11,"type":"scene_info"})");
  EXPECT_EQ(reply_as<protocol::SceneInfo>(a.read()).name, "small");
}

TEST_F(ScenesTest, CliListsScenesAndRendersOneByName) {
  std::string out;
  ASSERT_EQ(run_process({VLIC_CLI_BIN, "scenes", "--url", url(), "--token-file", token_file_, "--json"}, &out), 0)
      << out;
  EXPECT_NE(out.find(R"("name":"small")"), std::string::npos) << out;
  const std::string png = (dir_ / "small.png").string();
  ASSERT_EQ(run_process({VLIC_CLI_BIN, "frame", "--url", url(), "--token-file", token_file_, "--scene", "small",
                         "--size", "64x48", "-o", png},
                        &out),
            0)
      << out;
  EXPECT_TRUE(fs::exists(png));
  EXPECT_EQ(
      run_process({VLIC_CLI_BIN, "frame", "--url", url(), "--token-file", token_file_, "--scene", "nope", "-o", png},
                  &out),
      4)
      << out;
  EXPECT_NE(out.find("unknown_scene"), std::string::npos) << out;
}

TEST_F(ScenesTest, BrowsersOnlyFromAllowedOrigins) {
  EXPECT_EQ(upgrade_status(port_, "http://evil.example"), 403);
  EXPECT_EQ(upgrade_status(port_, "http://127.0.0.1:" + std::to_string(port_ + 1)), 403);
  EXPECT_EQ(upgrade_status(port_, "null"), 403);
  EXPECT_EQ(upgrade_status(port_, "http://127.0.0.1:" + std::to_string(port_)), 101);
  EXPECT_EQ(upgrade_status(port_, "http://localhost:" + std::to_string(port_)), 101);
  // --allow-origin adds to the server's own pages: its printed viewer keeps working.
  EXPECT_EQ(upgrade_status(port_, "https://viewer.example.org"), 101);
  EXPECT_EQ(upgrade_status(port_, "http://viewer.example.org"), 403);
  const auto m = http_get(port_, "/metrics");
  EXPECT_NE(m.body().find(R"(vlic_errors_total{code="forbidden_origin"} 4)"), std::string::npos) << m.body();
}

TEST_F(ScenesTest, RequestsBeyondTheSessionsRateAreRefusedAndTheSessionGoesOn) {
  RawClient c(port_);
  c.hello(token_);
  // 40 requests in batches of 10, each batch's replies read before the next: far faster
  // than the 20 per second (bursts of 20) this server allows.
  int ok = 0, limited = 0;
  for (int batch = 0; batch < 4; ++batch) {
    for (int i = 0; i < 10; ++i) {
      c.send(R"({"v":1,"id":)" + std::to_string(100 + batch * 10 + i) + R"(,"type":"lut_shift","shift":3})");
    }
    for (int i = 0; i < 10; ++i) {
      const std::string s = c.read();
      if (reply_type(s) == "ok")
        ++ok;
      else if (s.find(R"("code":"rate_limited")") != std::string::npos)
        ++limited;
      else
        ADD_FAILURE() << s;
    }
  }
  EXPECT_EQ(ok + limited, 40);
  EXPECT_GE(ok, 20);       // the burst
  EXPECT_GE(limited, 10);  // unless the 40 took over a second
  // Another session has its own budget.
  RawClient d(port_);
  d.hello(token_);
  d.send(R"({"v":1,"id":1,"type":"lut_shift","shift":1})");
  EXPECT_EQ(reply_type(d.read()), "ok");
}

TEST_F(ScenesTest, AClientTooSlowToTakeOneFrameIsDroppedAfterTheWriteTimeout) {
  ASSERT_TRUE(wait_for_sessions_open(port_, 0, std::chrono::seconds(10)));
  // A receive buffer of a few KB and no reads: one 4096^2 PNG (tens of MB, beyond any
  // socket buffers) never goes.
  RawClient slow(port_, 4096);
  slow.hello(token_);
  slow.send(R"({"v":1,"id":2,"type":"render","width":4096,"height":4096})");
  // The server drops it once that write has waited 2 s (--write-timeout 2), though the
  // session sent nothing wrong and its queue holds one message.
  EXPECT_TRUE(wait_for_sessions_open(port_, 0, std::chrono::seconds(20)));
  RawClient ok(port_);
  ok.hello(token_);
  ok.send(R"({"v":1,"id":3,"type":"render","width":32,"height":24})");
  int w = 0, h = 0;
  EXPECT_FALSE(read_frame_pixels(ok, w, h).empty());
}
