// Several sessions of the real server at once: each gets the frames of its own view,
// render requests coalesce latest-wins, and clients that vanish or stop reading harm no
// one else.
#include "server_fixture.h"

#include <array>
#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <vector>

using namespace vlic;
using namespace vlic::itest;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

namespace {

// A server of its own: these tests count the server's sessions and watch its memory.
class SessionsTest : public ServerFixture {
 protected:
  static void SetUpTestSuite() {
    // A client that stops reading is dropped when a message to it stays unwritten this
    // long (the queue behind it is bounded in bytes, so its memory is bounded meanwhile).
    extra_args_ = {"--write-timeout", "3"};
    ServerFixture::SetUpTestSuite();
  }
};

// SO_RCVBUF for a client that stops reading: the kernel doubles it and keeps at least
// its minimum, a few KB in all, so that a frame of about a MB cannot fit.
constexpr int kSmallReceiveBuffer = 4096;

std::string render_msg(std::int64_t id, int width, int height) {
  return R"({"v":1,"id":)" + std::to_string(id) + R"(,"type":"render","width":)" + std::to_string(width) +
         R"(,"height":)" + std::to_string(height) + "}";
}

// The fraction of pixels in which some channel differs by more than `tolerance`.
double differing_fraction(const std::vector<std::uint8_t>& a, const std::vector<std::uint8_t>& b, int tolerance) {
  if (a.size() != b.size() || a.empty()) return 1.0;
  constexpr std::size_t kChannels = 4;  // frames are RGBA
  std::size_t differ = 0;
  for (std::size_t p = 0; p < a.size(); p += kChannels) {
    for (std::size_t c = 0; c < kChannels; ++c) {
      if (std::abs(int(a[p + c]) - int(b[p + c])) > tolerance) {
        ++differ;
        break;
      }
    }
  }
  return double(differ) / double(a.size() / kChannels);
}

// Resident memory of process `pid` in KiB (VmRSS), or -1.
long vm_rss_kib(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string key;
  while (in >> key) {
    if (key == "VmRSS:") {
      long kib = -1;
      in >> kib;
      return kib;
    }
    in.ignore(1 << 12, '\n');
  }
  return -1;
}

// The frame of `c`'s last message; fails the test when it is none.
protocol::FrameHeader frame_header(const RawClient& c, const std::string& message) {
  const auto f = c.frame();
  EXPECT_TRUE(f) << "not a frame: " << message;
  return f ? f->header : protocol::FrameHeader{};
}

}  // namespace

TEST_F(SessionsTest, ConcurrentClientsGetTheFramesOfTheirOwnViews) {
  // Three views: another camera each, one semi-transparent, one cut open.
  const std::array<std::vector<std::string>, 3> views = {{
      {R"({"v":1,"id":1,"type":"camera","eye":[2.2,1.6,2.6],"target":[0.5,0.5,0.5],"up":[0,1,0]})"},
      {R"({"v":1,"id":1,"type":"camera","eye":[0.5,3,0.5],"target":[0.5,0.5,0.5],"up":[0,0,1]})",
       R"({"v":1,"id":2,"type":"transfer_function","preset":"semi-transparent"})"},
      {R"({"v":1,"id":1,"type":"camera","eye":[-1.6,0.9,0.2],"target":[0.5,0.5,0.5],"up":[0,1,0]})",
       R"({"v":1,"id":2,"type":"clip_plane","planes":[{"normal":[1,0,0],"offset":0.5}]})"},
  }};
  constexpr int kWidth = 96, kHeight = 72;
  std::vector<std::unique_ptr<RawClient>> clients;
  for (const auto& view : views) {
    clients.push_back(std::make_unique<RawClient>(port_));
    clients.back()->hello(token_);
    for (const auto& m : view) {
      clients.back()->send(m);
      ASSERT_EQ(reply_type(clients.back()->read()), "ok") << m;
    }
  }

  // Every client asks before any reads: the three sessions' jobs wait in the render
  // queue together and are rendered in turn, each with its own view.
  constexpr int kRounds = 3;
  std::array<std::vector<std::vector<std::uint8_t>>, 3> together;
  for (int r = 0; r < kRounds; ++r) {
    for (auto& c : clients) c->send(render_msg(10 + r, kWidth, kHeight));
    for (std::size_t i = 0; i < clients.size(); ++i) {
      const std::string m = clients[i]->read();
      const auto f = clients[i]->frame();
      ASSERT_TRUE(f) << "client " << i << ": " << m;
      EXPECT_EQ(f->header.id, 10 + r) << "client " << i;
      EXPECT_EQ(f->header.seq, std::uint64_t(r + 1)) << "client " << i;
      int w = 0, hgt = 0;
      together[i].push_back(decode_image(f->image, w, hgt));
      EXPECT_EQ(w, kWidth);
      EXPECT_EQ(hgt, kHeight);
    }
  }

  // Each client alone, the others idle: the same view gives the same frame.
  std::array<std::vector<std::uint8_t>, 3> alone;
  for (std::size_t i = 0; i < clients.size(); ++i) {
    clients[i]->send(render_msg(20, kWidth, kHeight));
    int w = 0, hgt = 0;
    alone[i] = read_frame_pixels(*clients[i], w, hgt);
    ASSERT_EQ(alone[i].size(), std::size_t(kWidth) * kHeight * 4) << "client " << i;
    for (int r = 0; r < kRounds; ++r) {
      EXPECT_TRUE(together[i][r] == alone[i])
          << "client " << i << ", round " << r << ": " << differing_fraction(together[i][r], alone[i], 0)
          << " of the pixels differ";
    }
  }

  // And the three views look different.
  for (std::size_t i = 0; i < alone.size(); ++i) {
    for (std::size_t j = i + 1; j < alone.size(); ++j) {
      // 0.2: the views share no viewpoint, so much of the frame differs (measured 0.44 to
      // 0.49 at this tolerance); 16 of 255 counts no slight change of shading.
      EXPECT_GT(differing_fraction(alone[i], alone[j], 16), 0.2) << "views " << i << " and " << j;
    }
  }
}

TEST_F(SessionsTest, TheLatestRenderRequestWins) {
  RawClient c(port_);
  c.hello(token_);
  // A large frame first keeps the render thread busy for hundreds of milliseconds, while
  // the nine small requests after it arrive within microseconds: each of them finds its
  // predecessor still queued (or, for the second, perhaps being rendered) and replaces
  // it, so at least requests 2 to 9 are superseded and only the last is rendered late.
  constexpr int kRequests = 10;
  c.send(render_msg(1, 1024, 1024));
  for (int id = 2; id <= kRequests; ++id) c.send(render_msg(id, 64, 48));

  std::map<std::int64_t, std::string> outcome;  // id -> "frame" or "superseded"
  int frames = 0, superseded = 0;
  std::int64_t last_id = 0;
  std::uint64_t last_seq = 0;
  for (int k = 0; k < kRequests; ++k) {
    beast::error_code ec;
    const std::string m = c.read_for(60s, ec);
    ASSERT_FALSE(ec) << ec.message() << " after " << k << " replies";
    std::int64_t id = 0;
    if (m.rfind("<binary ", 0) == 0) {
      const protocol::FrameHeader h = frame_header(c, m);
      id = h.id;
      EXPECT_GT(h.seq, last_seq) << "frames out of order";
      last_seq = h.seq;
      ++frames;
      EXPECT_TRUE(outcome.emplace(id, "frame").second) << "a second reply for id " << id;
    } else {
      auto d = protocol::decode_reply(m);
      ASSERT_TRUE(std::holds_alternative<protocol::Reply>(d)) << m;
      const auto& reply = std::get<protocol::Reply>(d);
      const auto* e = std::get_if<protocol::ErrorReply>(&reply.body);
      ASSERT_TRUE(e && reply.id) << m;
      EXPECT_EQ(e->code, "superseded") << m;
      id = *reply.id;
      ++superseded;
      EXPECT_TRUE(outcome.emplace(id, "superseded").second) << "a second reply for id " << id;
    }
    last_id = id;
  }
  EXPECT_EQ(outcome.size(), std::size_t(kRequests));
  EXPECT_EQ(outcome.begin()->first, 1);
  EXPECT_EQ(outcome.rbegin()->first, kRequests);
  EXPECT_EQ(frames + superseded, kRequests);
  EXPECT_GE(superseded, 1);
  EXPECT_EQ(outcome[kRequests], "frame");
  EXPECT_EQ(last_id, kRequests) << "the newest request's frame comes last";
  // Nothing else follows: the next message answers the next request.
  c.send(R"({"v":1,"id":11,"type":"stats"})");
  beast::error_code ec;
  const std::string st = c.read_for(10s, ec);
  ASSERT_FALSE(ec) << ec.message();
  EXPECT_NE(st.find("\"type\":\"stats\""), std::string::npos) << st;
  EXPECT_NE(st.find("\"id\":11"), std::string::npos) << st;
}

TEST_F(SessionsTest, ClientsThatVanishMidFrameLeaveTheServerServing) {
  const long frames_before = metric(http_get(port_, "/metrics").body(), "vlic_frames_sent_total");
  ASSERT_GE(frames_before, 0);
  {
    // Mid-frame: the first bytes of a large frame have come, the rest (about a MB) is
    // still being written, held up by the small receive buffer.
    RawClient x(port_, kSmallReceiveBuffer);
    x.hello(token_);
    x.send(render_msg(1, 1024, 1024));
    ASSERT_TRUE(x.await_bytes(60s)) << "the frame never began";
    x.abort();
  }
  {
    // Before the frame: its render is queued or running when the connection goes.
    RawClient y(port_);
    y.hello(token_);
    y.send(render_msg(1, 512, 512));
    y.abort();
  }
  {
    // Mid-request: half a WebSocket frame, then gone.
    RawClient z(port_);
    z.hello(token_);
    const std::uint8_t half[] = {0x81, 0xfe, 0x01};  // text, masked, 16-bit length cut short
    net::write(z.ws.next_layer(), net::buffer(half));
    z.abort();
  }

  RawClient w(port_);
  w.hello(token_);
  w.send(render_msg(7, 64, 48));
  beast::error_code ec;
  const std::string m = w.read_for(60s, ec);
  ASSERT_FALSE(ec) << ec.message();
  const protocol::FrameHeader h = frame_header(w, m);
  EXPECT_EQ(h.id, 7);
  EXPECT_EQ(h.width, 64);

  // The vanished sessions are gone from the server's books, and it still answers HTTP.
  EXPECT_TRUE(wait_for_sessions_open(port_, 1, 10s)) << http_get(port_, "/metrics").body();
  const auto res = http_get(port_, "/metrics");
  EXPECT_EQ(res.result(), http::status::ok);
  // x's frame was sent (in part) and w's in full.
  EXPECT_GE(metric(res.body(), "vlic_frames_sent_total"), frames_before + 2) << res.body();
  EXPECT_EQ(http_get(port_, "/healthz").body(), "ok\n");
}

TEST_F(SessionsTest, AClientThatNeverReadsDoesNotHoldUpAnother) {
  RawClient b(port_);
  b.hello(token_);
  RawClient a(port_, kSmallReceiveBuffer);
  a.hello(token_);  // A reads its welcome, then nothing more
  // The renderer's buffers for both sizes exist before the baseline is taken.
  constexpr int kBig = 2048;  // several MB a frame: more than the kernel's socket buffers hold
  b.send(render_msg(1, kBig, kBig));
  (void)b.read();
  b.send(render_msg(2, 64, 48));
  (void)b.read();
  const long rss_before = vm_rss_kib(server_pid_);
  ASSERT_GT(rss_before, 0);
  const long frames_before = metric(http_get(port_, "/metrics").body(), "vlic_frames_sent_total");

  // Each round A asks for ten large frames (the newest waits, the others are superseded),
  // and B for one small frame it waits for. A's first large frames (over a MB each) fill
  // the socket buffers; after them nothing more is rendered for A.
  // (With small frames among them, the kernel's buffers alone held all A got in some runs:
  // the server then held nothing for A and rightly did not close it.)
  constexpr int kRounds = 20, kPerRound = 10;
  std::int64_t a_id = 100;
  int a_sent = 0, b_frames = 0;
  bool a_open = true;
  for (int i = 0; i < kRounds; ++i) {
    for (int k = 0; k < kPerRound && a_open; ++k) {
      const int size = kBig;
      a_open = !a.try_send(render_msg(a_id++, size, size));
      a_sent += a_open;
    }
    b.send(render_msg(1000 + i, 64, 48));
    beast::error_code ec;
    // 10 s: far above a frame's time even on a loaded machine; no tighter timing here.
    const std::string m = b.read_for(10s, ec);
    ASSERT_FALSE(ec) << "B's frame " << i << ": " << ec.message();
    const protocol::FrameHeader h = frame_header(b, m);
    EXPECT_EQ(h.id, 1000 + i);
    EXPECT_EQ(h.width, 64);
    ++b_frames;
  }
  EXPECT_EQ(b_frames, kRounds);

  // 200 MiB: a generous bound (allocator noise included) on what the server may hold
  // for A, whose queue has at most 16 frames, 8 MiB beyond the first, and 1 MiB of replies.
  const long rss_after = vm_rss_kib(server_pid_);
  EXPECT_LT(rss_after - rss_before, 200L * 1024) << "KiB before " << rss_before << ", after " << rss_after;

  // The server drops A once a frame has stayed unwritten for the write timeout (3 s here),
  // without A reading anything meanwhile (a client that reads again in time is only slow).
  // It rendered only the frames that A's socket took, and the one stuck behind them: no
  // render starts for a session while one of its frames is unwritten (it rendered one per
  // round, up to its queue's bounds, before).
  EXPECT_TRUE(wait_for_sessions_open(port_, 1, 15s)) << http_get(port_, "/metrics").body();
  const long a_frames = metric(http_get(port_, "/metrics").body(), "vlic_frames_sent_total") - frames_before - b_frames;
  EXPECT_LE(a_frames, 4) << "frames rendered for a client that reads nothing";
  EXPECT_GE(a_frames, 1);

  // What reaches A ends with the connection, it does not wait.
  beast::error_code ec;
  const std::size_t a_bytes = a.drain_for(30s, ec);
  EXPECT_TRUE(ec == net::error::eof || ec == net::error::connection_reset)
      << "A's connection " << (ec == net::error::timed_out ? "stayed open" : "ended with " + ec.message()) << " after "
      << a_bytes << " bytes; A sent " << a_sent << " requests";
  // B goes on.
  b.send(render_msg(2000, 64, 48));
  EXPECT_EQ(frame_header(b, b.read()).id, 2000);
}
