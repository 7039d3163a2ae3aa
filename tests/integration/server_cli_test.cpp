// The real server and the real CLI over loopback.
#include "server_fixture.h"

#include <openvdb/openvdb.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

using namespace vlic;
using namespace vlic::itest;

TEST_F(ServerFixture, CliFetchesAPngOfTheVolume) {
  const std::string out = (dir_ / "frame.png").string();
  std::string log;
  const int rc =
      run_process({VLIC_CLI_BIN, "frame", "--url", url(), "--token-file", token_file_, "--eye", "2.2,1.6,2.6",
                   "--target", "0.5,0.5,0.5", "--up", "0,1,0", "--size", "640x400", "--format", "png", "-o", out},
                  &log);
  ASSERT_EQ(rc, 0) << log;
  auto in = OIIO::ImageInput::open(out);
  ASSERT_TRUE(in) << OIIO::geterror();
  EXPECT_EQ(in->spec().width, 640);
  EXPECT_EQ(in->spec().height, 400);
  std::vector<std::uint8_t> px(640 * 400 * 4, 255);  // RGBA; an opaque frame is an RGB PNG
  ASSERT_TRUE(in->read_image(0, 0, 0, std::min(4, in->spec().nchannels), OIIO::TypeDesc::UINT8, px.data(), 4));
  // Not uniform: the volume covers a good part of the frame and differs from the corner.
  long differ = 0;
  for (std::size_t i = 0; i < px.size(); i += 4) differ += px[i] != px[0];
  EXPECT_GT(differ, 640 * 400 / 10);

  // JPEG too.
  const std::string jpg = (dir_ / "frame.jpg").string();
  ASSERT_EQ(run_process({VLIC_CLI_BIN, "frame", "--url", url(), "--token-file", token_file_, "--size", "320x200",
                         "--format", "jpeg", "-o", jpg},
                        &log),
            0)
      << log;
  auto j = OIIO::ImageInput::open(jpg);
  ASSERT_TRUE(j);
  EXPECT_EQ(j->spec().width, 320);

  // Every view option of the protocol.
  std::ofstream(dir_ / "tf.json") << R"({"color":[[0,0,0,1],[255,1,1,0]],"alpha":[[0,0.1],[255,0.9]]})";
  ASSERT_EQ(run_process({VLIC_CLI_BIN,
                         "frame",
                         "--url",
                         url(),
                         "--token-file",
                         token_file_,
                         "--size",
                         "96x64",
                         "--method",
                         "raycast",
                         "--spacing",
                         "0.5",
                         "--preset",
                         "semi-transparent",
                         "--tf",
                         (dir_ / "tf.json").string(),
                         "--lut-shift",
                         "7",
                         "--clip",
                         "1,0,0,0.4",
                         "--clip",
                         "0,-1,0,-0.8",
                         "--projection",
                         "orthographic",
                         "--ortho-height",
                         "1.5",
                         "-o",
                         (dir_ / "opts.png").string()},
                        &log),
            0)
      << log;
  // A bad transfer function file fails locally (exit 1) with the protocol's path; a view
  // the server refuses gives exit 4.
  std::ofstream(dir_ / "bad-tf.json") << R"({"color":[[0,0,0,2]],"alpha":[[0,1]]})";
  EXPECT_EQ(run_process({VLIC_CLI_BIN, "frame", "--url", url(), "--token-file", token_file_, "--tf",
                         (dir_ / "bad-tf.json").string(), "-o", (dir_ / "x.png").string()},
                        &log),
            1);
  EXPECT_NE(log.find("transfer_function.color[0][3]"), std::string::npos) << log;
  EXPECT_EQ(run_process({VLIC_CLI_BIN, "frame", "--url", url(), "--token-file", token_file_, "--up", "0,0,0", "-o",
                         (dir_ / "x.png").string()},
                        &log),
            4);
  EXPECT_NE(log.find("bad_view"), std::string::npos) << log;

  // --voi, --fusion, --surface: a speed range above every speed keeps nothing but the
  // background; fusion of the speed through a table file shows its red where the LIC's
  // table is transparent; a scalar the scene lacks is refused, naming what it offers.
  auto pixels = [&](const std::string& file) {
    std::vector<std::uint8_t> rgb(96 * 64 * 3, 0);
    auto png = OIIO::ImageInput::open(file);
    EXPECT_TRUE(png && png->read_image(0, 0, 0, 3, OIIO::TypeDesc::UINT8, rgb.data())) << file;
    return rgb;
  };
  const std::vector<std::string> small = {"--url", url(), "--token-file", token_file_, "--size", "96x64"};
  auto frame = [&](std::vector<std::string> extra, const std::string& file) {
    std::vector<std::string> args = {VLIC_CLI_BIN, "frame"};
    args.insert(args.end(), small.begin(), small.end());
    args.insert(args.end(), extra.begin(), extra.end());
    args.insert(args.end(), {"-o", (dir_ / file).string()});
    return run_process(args, &log);
  };
  ASSERT_EQ(frame({"--voi", "speed,1e6,2e6"}, "voi-none.png"), 0) << log;
  const auto none = pixels((dir_ / "voi-none.png").string());
  for (std::size_t i = 3; i < none.size(); ++i) ASSERT_EQ(none[i], none[i % 3]) << "one colour, the background's";
  std::ofstream(dir_ / "red.json") << R"({"color":[[0,1,0,0],[255,1,0,0]],"alpha":[[0,1],[255,1]]})";
  std::ofstream(dir_ / "clear.json") << R"({"color":[[0,1,1,1],[255,1,1,1]],"alpha":[[0,0],[255,0]]})";
  ASSERT_EQ(
      frame({"--tf", (dir_ / "clear.json").string(), "--fusion", "speed," + (dir_ / "red.json").string()}, "fused.png"),
      0)
      << log;
  const auto fused = pixels((dir_ / "fused.png").string());
  long red = 0;
  for (std::size_t i = 0; i < fused.size(); i += 3) red += fused[i] > 200 && fused[i + 1] < 40 && fused[i + 2] < 40;
  EXPECT_GT(red, 96 * 64 / 10) << "fusion's red shows";
  EXPECT_EQ(frame({"--voi", "pressure,0,1"}, "x.png"), 4);
  EXPECT_NE(log.find("voi.field: this scene offers \"speed\", not \"pressure\""), std::string::npos) << log;
  EXPECT_EQ(frame({"--voi", "speed,1"}, "x.png"), 1);
  EXPECT_NE(log.find("--voi must be FIELD,MIN,MAX"), std::string::npos) << log;
  EXPECT_EQ(frame({"--fusion", "speed,no-such-file.json"}, "x.png"), 1);
  EXPECT_NE(log.find("is neither a preset nor a readable file"), std::string::npos) << log;
  // The scene has no surface: refused by the server.
  EXPECT_EQ(frame({"--surface", "1,0,0"}, "x.png"), 4);
  EXPECT_NE(log.find("this scene has no surface"), std::string::npos) << log;
}

TEST_F(ServerFixture, WrongTokenGetsErrorAndNoFrame) {
  const fs::path bad = dir_ / "bad-token";
  std::ofstream(bad) << "0123456789abcdef0123456789abcdef\n";
  const fs::path out = dir_ / "never.png";
  std::string log;
  const int rc =
      run_process({VLIC_CLI_BIN, "frame", "--url", url(), "--token-file", bad.string(), "-o", out.string()}, &log);
  EXPECT_EQ(rc, 4) << log;  // 4: the server refused
  EXPECT_NE(log.find("bad_token"), std::string::npos) << log;
  EXPECT_FALSE(fs::exists(out));

  RawClient c(port_);
  c.send(R"({"v":1,"id":1,"type":"hello","token":"nope"})");
  const auto e = c.read_error();
  EXPECT_EQ(e.code, "bad_token");
  // The server closes the session after the refusal.
  beast::error_code ec;
  c.buf.consume(c.buf.size());
  c.ws.read(c.buf, ec);
  EXPECT_TRUE(ec) << "session stayed open after a wrong token";
}

TEST_F(ServerFixture, MessagesBeforeHelloAreRefused) {
  RawClient c(port_);
  c.send(R"({"v":1,"id":1,"type":"render"})");
  EXPECT_EQ(c.read_error().code, "not_authenticated");
}

TEST_F(ServerFixture, BadMessagesGetPreciseErrorsAndTheSessionGoesOn) {
  RawClient c(port_);
  c.send(R"({"v":1,"id":1,"type":"hello","token":")" + token_ + R"(","client":"test"})");
  EXPECT_NE(c.read().find("\"welcome\""), std::string::npos);

  c.send("{this is not json");
  EXPECT_EQ(c.read_error().code, "bad_json");
  c.send(R"({"v":1,"id":2,"type":"warp"})");
  EXPECT_EQ(c.read_error().code, "unknown_type");
  c.send(R"({"v":1,"id":3,"type":"render","width":100000,"height":10})");
  auto e = c.read_error();
  EXPECT_EQ(e.code, "bad_message");
  EXPECT_NE(e.message.find("render.width"), std::string::npos) << e.message;
  c.send(R"({"v":1,"id":4,"type":"camera","eye":[0.5,0.5,0.5],"target":[0.5,0.5,0.5]})");
  e = c.read_error();
  EXPECT_NE(e.message.find("coincide"), std::string::npos) << e.message;
  c.send(std::string(70 * 1024, ' '));  // over the 64 KiB message limit
  EXPECT_EQ(c.read_error().code, "too_large");

  // scene_info: the tiny scene's size and a histogram over every voxel.
  c.send(R"({"v":1,"id":40,"type":"scene_info"})");
  {
    const std::string txt = c.read();
    auto d = protocol::decode_reply(txt);
    ASSERT_TRUE(std::holds_alternative<protocol::Reply>(d)) << txt;
    const auto* si = std::get_if<protocol::SceneInfo>(&std::get<protocol::Reply>(d).body);
    ASSERT_NE(si, nullptr) << txt;
    EXPECT_EQ(si->name, "tiny");
    EXPECT_EQ(si->dims, (std::array<int, 3>{48, 48, 48}));
    EXPECT_NEAR(si->spacing[0], 1.0 / 48, 1e-12);
    ASSERT_EQ(si->histogram.size(), 256u);
    std::uint64_t total = 0;
    for (auto n : si->histogram) total += n;
    EXPECT_EQ(total, 48u * 48u * 48u);
    EXPECT_NE(std::find(si->fields.begin(), si->fields.end(), "speed"), si->fields.end());
  }

  // Still serving this session ...
  c.send(R"({"v":1,"id":5,"type":"render","width":64,"height":40})");
  const std::string frame = c.read();
  ASSERT_EQ(frame.rfind("<binary ", 0), 0u) << frame;
  auto d = protocol::decode_frame(
      std::span<const std::uint8_t>(static_cast<const std::uint8_t*>(c.buf.data().data()), c.buf.size()));
  ASSERT_TRUE(std::holds_alternative<protocol::Frame>(d));
  EXPECT_EQ(std::get<protocol::Frame>(d).header.id, 5);
  EXPECT_EQ(std::get<protocol::Frame>(d).header.width, 64);

  // ... and everyone else.
  std::string log;
  EXPECT_EQ(run_process({VLIC_CLI_BIN, "frame", "--url", url(), "--token-file", token_file_, "--size", "32x32", "-o",
                         (dir_ / "other.png").string()},
                        &log),
            0)
      << log;
}

TEST_F(ServerFixture, ViewMessagesChangeTheFrameAndBadViewsAreRefused) {
  RawClient c(port_);
  c.send(R"({"v":1,"id":1,"type":"hello","token":")" + token_ + R"("})");
  EXPECT_NE(c.read().find("\"welcome\""), std::string::npos);
  int w = 0, h = 0;
  c.send(R"({"v":1,"id":2,"type":"render","width":64,"height":48,"method":"slicing"})");
  const auto base = read_frame_pixels(c, w, h);
  ASSERT_EQ(w, 64);
  // Each change gives a different frame; going back gives the first frame again.
  const char* changes[] = {
      R"({"v":1,"id":3,"type":"transfer_function","preset":"semi-transparent"})",
      R"({"v":1,"id":4,"type":"lut_shift","shift":60})",
      R"({"v":1,"id":5,"type":"clip_plane","planes":[{"normal":[1,0,0],"offset":0.5}]})",
      R"({"v":1,"id":5,"type":"vector_plane","attach":0,"stride":3,"phase":0.5})",
      R"({"v":1,"id":5,"type":"vector_plane","attach":0,"stride":3,"phase":1.0})",
      R"({"v":1,"id":5,"type":"fusion","preset":"semi-transparent"})",
      R"({"v":1,"id":5,"type":"voi","field":"speed","min":0.0,"max":0.05})",
  };
  std::vector<std::uint8_t> last = base;
  for (const char* m : changes) {
    c.send(m);
    EXPECT_EQ(reply_type(c.read()), "ok") << m;
    c.send(R"({"v":1,"id":6,"type":"render","width":64,"height":48})");
    const auto px = read_frame_pixels(c, w, h);
    EXPECT_NE(px, last) << m;
    last = px;
  }
  // Ray casting of the same view: close to slicing, not equal.
  c.send(R"({"v":1,"id":7,"type":"render","width":64,"height":48,"method":"raycast"})");
  const auto ray = read_frame_pixels(c, w, h);
  ASSERT_EQ(ray.size(), last.size());
  double diff = 0;
  for (std::size_t i = 0; i < ray.size(); ++i) diff += std::abs(int(ray[i]) - int(last[i]));
  EXPECT_LT(diff / ray.size(), 6.0);
  // Back to the start: the same pixels as the first frame.
  c.send(
      R"({"v":1,"id":8,"type":"transfer_function","color":[[48,0,0,0],[208,1,0.97,0.9]],"alpha":[[0,0.2],[48,0.2],[208,0.35]]})");
  EXPECT_EQ(reply_type(c.read()), "ok");
  c.send(R"({"v":1,"id":9,"type":"lut_shift","shift":0})");
  EXPECT_EQ(reply_type(c.read()), "ok");
  // Removing the clip plane the arrows are attached to is refused while they are.
  c.send(R"({"v":1,"id":10,"type":"clip_plane","planes":[]})");
  EXPECT_EQ(reply_type(c.read()).rfind("error bad_view: vector_plane.attach: clip plane 0 does not exist", 0), 0u);
  c.send(R"({"v":1,"id":10,"type":"vector_plane","attach":3})");
  EXPECT_EQ(reply_type(c.read()).rfind("error bad_view: vector_plane.attach", 0), 0u);
  c.send(R"({"v":1,"id":10,"type":"vector_plane","enabled":false})");
  EXPECT_EQ(reply_type(c.read()), "ok");
  // The cavity has neither a volume of interest nor an obstacle: no surface to show.
  c.send(R"({"v":1,"id":10,"type":"surface","color":[1,0,0]})");
  EXPECT_EQ(reply_type(c.read()), "error bad_view: surface: this scene has no surface");
  c.send(R"({"v":1,"id":10,"type":"voi","field":"pressure","min":0,"max":1})");
  EXPECT_EQ(reply_type(c.read()).rfind("error bad_view: voi.field: this scene offers \"speed\"", 0), 0u);
  c.send(R"({"v":1,"id":10,"type":"voi","enabled":false})");
  EXPECT_EQ(reply_type(c.read()), "ok");
  c.send(R"({"v":1,"id":10,"type":"fusion","enabled":false})");
  EXPECT_EQ(reply_type(c.read()), "ok");
  c.send(R"({"v":1,"id":10,"type":"clip_plane","planes":[]})");
  EXPECT_EQ(reply_type(c.read()), "ok");
  c.send(R"({"v":1,"id":11,"type":"render","width":64,"height":48,"method":"slicing"})");
  const auto again = read_frame_pixels(c, w, h);
  double back = 0;
  for (std::size_t i = 0; i < again.size(); ++i) back += std::abs(int(again[i]) - int(base[i]));
  EXPECT_LT(back / again.size(), 1.0);  // the point list re-creates the default table to rounding
  // A camera that cannot be rendered is refused, and the session keeps its last view.
  c.send(R"({"v":1,"id":12,"type":"camera","up":[0,0,0]})");
  EXPECT_EQ(reply_type(c.read()).rfind("error bad_view: camera: up", 0), 0u);
  c.send(R"({"v":1,"id":13,"type":"render","width":64,"height":48})");
  EXPECT_EQ(read_frame_pixels(c, w, h), again);
}

TEST_F(ServerFixture, AnimationAndTimeVolumeClippingChangeTheFrame) {
  RawClient c(port_);
  c.send(R"({"v":1,"id":1,"type":"hello","token":")" + token_ + R"("})");
  EXPECT_NE(c.read().find("\"welcome\""), std::string::npos);
  c.send(R"({"v":1,"id":2,"type":"scene_info"})");
  EXPECT_NE(c.read().find("\"time_volumes\":8"), std::string::npos);
  int w = 0, h = 0;
  // Semi-transparent and cut open at z = 0.5, so that the swept region shows.
  c.send(R"({"v":1,"id":3,"type":"transfer_function","preset":"semi-transparent"})");
  EXPECT_EQ(reply_type(c.read()), "ok");
  c.send(R"({"v":1,"id":3,"type":"clip_plane","planes":[{"normal":[0,0,-1],"offset":-0.5}]})");
  EXPECT_EQ(reply_type(c.read()), "ok");
  c.send(R"({"v":1,"id":4,"type":"render","width":64,"height":48,"method":"slicing"})");
  const auto base = read_frame_pixels(c, w, h);
  ASSERT_EQ(w, 64);
  std::vector<std::vector<std::uint8_t>> frames;
  for (int k = 0; k < 3; ++k) {
    c.send(R"({"v":1,"id":5,"type":"animation","mode":"lut","frame":)" + std::to_string(k) + "}");
    EXPECT_EQ(reply_type(c.read()), "ok");
    c.send(R"({"v":1,"id":6,"type":"render","width":64,"height":48})");
    frames.push_back(read_frame_pixels(c, w, h));
    EXPECT_NE(frames.back(), base) << k;
  }
  EXPECT_NE(frames[0], frames[1]);
  EXPECT_NE(frames[1], frames[2]);
  // Frame 8 is frame 0 again (8 subsets of 3 bits).
  c.send(R"({"v":1,"id":7,"type":"animation","mode":"lut","frame":8})");
  EXPECT_EQ(reply_type(c.read()), "ok");
  c.send(R"({"v":1,"id":8,"type":"render","width":64,"height":48})");
  EXPECT_EQ(read_frame_pixels(c, w, h), frames[0]);
  // Stencil and texture clipping by the volume between surfaces 2 and 5.
  c.send(R"({"v":1,"id":9,"type":"animation","mode":"off"})");
  EXPECT_EQ(reply_type(c.read()), "ok");
  c.send(R"({"v":1,"id":10,"type":"clip_geometry","method":"stencil","keep":"inside","volume":2,"width":3})");
  EXPECT_EQ(reply_type(c.read()), "ok");
  c.send(R"({"v":1,"id":11,"type":"render","width":64,"height":48})");
  const auto stencil = read_frame_pixels(c, w, h);
  EXPECT_NE(stencil, base);
  c.send(R"({"v":1,"id":12,"type":"stats"})");
  const std::string st = c.read();
  EXPECT_NE(st.find("\"type\":\"stats\""), std::string::npos) << st;
  EXPECT_EQ(st.find("\"stencil_slices\":0"), std::string::npos) << st;
  EXPECT_EQ(st.find("\"clip_triangles\":0"), std::string::npos) << st;
  c.send(R"({"v":1,"id":13,"type":"clip_geometry","method":"texture","keep":"inside","volume":2,"width":3})");
  EXPECT_EQ(reply_type(c.read()), "ok");
  c.send(R"({"v":1,"id":14,"type":"render","width":64,"height":48})");
  const auto texture = read_frame_pixels(c, w, h);
  ASSERT_EQ(texture.size(), stencil.size());
  double d = 0;
  for (std::size_t i = 0; i < texture.size(); ++i) d += std::abs(int(texture[i]) - int(stencil[i]));
  EXPECT_LT(d / texture.size(), 3.0);  // the two methods agree
  // Refused: stencil with ray casting, a volume past the last surface.
  c.send(R"({"v":1,"id":15,"type":"clip_geometry","method":"stencil","volume":0,"width":1})");
  EXPECT_EQ(reply_type(c.read()), "ok");
  c.send(R"({"v":1,"id":16,"type":"render","width":64,"height":48,"method":"raycast"})");
  EXPECT_EQ(reply_type(c.read()).rfind("error bad_view: clip_geometry.method: stencil clipping works per slice", 0),
            0u);
  c.send(R"({"v":1,"id":17,"type":"clip_geometry","volume":7,"width":2})");
  EXPECT_EQ(reply_type(c.read()).rfind("error bad_view: clip_geometry.volume: 7 + width 2 passes the last surface", 0),
            0u);
  // One surface joined with the box (paper Fig. 8): more of the box behind a later
  // surface, so more of the frame differs from the empty background; the seed's own box
  // (surface 0) is the smallest.
  std::vector<long> drawn;
  for (const int k : {0, 4, 8}) {
    c.send(R"({"v":1,"id":21,"type":"clip_geometry","method":"stencil","join":"box","volume":)" + std::to_string(k) +
           "}");
    EXPECT_EQ(reply_type(c.read()), "ok");
    c.send(R"({"v":1,"id":22,"type":"render","width":64,"height":48,"method":"slicing"})");
    const auto px = read_frame_pixels(c, w, h);
    long n = 0;
    for (std::size_t i = 0; i < px.size(); i += 4) n += px[i] != px[0] || px[i + 1] != px[1] || px[i + 2] != px[2];
    drawn.push_back(n);
  }
  EXPECT_LT(drawn[0], drawn[1]);
  EXPECT_LT(drawn[1], drawn[2]);
  c.send(R"({"v":1,"id":23,"type":"clip_geometry","method":"texture","join":"box","volume":2})");
  EXPECT_EQ(
      reply_type(c.read()).rfind("error bad_view: clip_geometry.join: \"box\" is a mesh for the stencil method", 0),
      0u);
  // Everything off: the first frame again.
  c.send(R"({"v":1,"id":18,"type":"clip_geometry","enabled":false})");
  EXPECT_EQ(reply_type(c.read()), "ok");
  c.send(R"({"v":1,"id":19,"type":"render","width":64,"height":48,"method":"slicing"})");
  EXPECT_EQ(read_frame_pixels(c, w, h), base);
  c.send(R"({"v":1,"id":20,"type":"bye"})");
  EXPECT_NE(c.read().find("\"type\":\"bye\""), std::string::npos);
}

TEST_F(ServerFixture, InteractiveFramesAreFollowedByTheStillFrame) {
  RawClient c(port_);
  c.send(R"({"v":1,"id":1,"type":"hello","token":")" + token_ + R"("})");
  EXPECT_NE(c.read().find("\"welcome\""), std::string::npos);
  auto header = [&] {
    auto d = protocol::decode_frame(
        std::span<const std::uint8_t>(static_cast<const std::uint8_t*>(c.buf.data().data()), c.buf.size()));
    EXPECT_TRUE(std::holds_alternative<protocol::Frame>(d));
    return std::holds_alternative<protocol::Frame>(d) ? std::get<protocol::Frame>(d).header : protocol::FrameHeader{};
  };
  int w = 0, h = 0;
  // Two interactive frames in a row: only the second is followed by a still frame.
  c.send(R"({"v":1,"id":2,"type":"render","width":64,"height":48,"format":"jpeg","quality":50,"reduction":4})");
  c.send(R"({"v":1,"id":3,"type":"render","width":64,"height":48,"format":"jpeg","quality":50,"reduction":4})");
  std::vector<std::int64_t> ids;
  for (;;) {
    const std::string m = c.read();
    if (m.rfind("<binary ", 0) != 0) {
      // The first request may be superseded by the second before it is rendered.
      EXPECT_NE(m.find("\"superseded\""), std::string::npos) << m;
      continue;
    }
    const protocol::FrameHeader fh = header();
    if (fh.still) {
      EXPECT_EQ(fh.id, 3);
      EXPECT_EQ(fh.width, 64);
      EXPECT_EQ(fh.height, 48);
      break;
    }
    EXPECT_EQ(fh.width, 16);
    EXPECT_EQ(fh.height, 12);
    ids.push_back(fh.id);
    ASSERT_LT(ids.size(), 3u);
  }
  // The first may have been superseded by the second, and on a loaded machine even the
  // second by the still frame; what arrived interactive arrived reduced and in order.
  if (!ids.empty()) {
    EXPECT_EQ(ids.back(), 3);
  }
  // A full-size request sends no still frame after it: the next message is the reply to
  // the next request.
  c.send(R"({"v":1,"id":4,"type":"render","width":32,"height":24})");
  (void)read_frame_pixels(c, w, h);
  EXPECT_EQ(w, 32);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  c.send(R"({"v":1,"id":5,"type":"stats"})");
  EXPECT_NE(c.read().find("\"type\":\"stats\""), std::string::npos);
}

TEST_F(ServerFixture, CliAnimatesAndReportsTheScene) {
  const fs::path out = dir_ / "anim";
  std::string log;
  ASSERT_EQ(run_process(
                {VLIC_CLI_BIN, "animate", "--url", url(), "--token-file", token_file_, "--mode", "lut", "--frames", "3",
                 "--size", "64x48", "--preset", "semi-transparent", "--clip", "0,0,-1,-0.5", "--out", out.string()},
                &log),
            0)
      << log;
  std::vector<std::string> bytes;
  for (int k = 0; k < 3; ++k) {
    std::ifstream in(out / ("frame_000" + std::to_string(k) + ".png"), std::ios::binary);
    ASSERT_TRUE(in) << k;
    bytes.emplace_back(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  EXPECT_NE(bytes[0], bytes[1]);
  EXPECT_NE(bytes[1], bytes[2]);
  ASSERT_EQ(run_process({VLIC_CLI_BIN, "animate", "--url", url(), "--token-file", token_file_, "--mode", "clip",
                         "--clip-geometry", "stencil,inside,0,2", "--method", "slicing", "--frames", "2", "--size",
                         "64x48", "--out", (dir_ / "clip").string()},
                        &log),
            0)
      << log;
  EXPECT_TRUE(fs::exists(dir_ / "clip" / "frame_0001.png"));
  // The arrows' length, on any scene: the frames differ as the arrows grow over the period;
  // without an arrow plot the CLI refuses before connecting (exit 1).
  ASSERT_EQ(run_process({VLIC_CLI_BIN, "animate", "--url", url(), "--token-file", token_file_, "--mode", "arrows",
                         "--arrows", "0.5,0.5,0.5,0,0,1,4,0.5,4", "--period", "3", "--frames", "3", "--size", "64x48",
                         "--out", (dir_ / "arrows").string()},
                        &log),
            0)
      << log;
  std::vector<std::string> arrows;
  for (int k = 0; k < 3; ++k) {
    std::ifstream in(dir_ / "arrows" / ("frame_000" + std::to_string(k) + ".png"), std::ios::binary);
    ASSERT_TRUE(in) << k;
    arrows.emplace_back(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  EXPECT_NE(arrows[0], arrows[1]);
  EXPECT_NE(arrows[1], arrows[2]);
  // One frame of it: `vlic frame --animation arrows,FRAME,PERIOD` is the sequence's frame
  // FRAME; another period gives other arrows, and one out of [2, 1000] is the server's
  // bad_view (exit 4).
  auto arrow_frame = [&](const std::string& animation, const fs::path& file) {
    return run_process(
        {VLIC_CLI_BIN, "frame", "--url", url(), "--token-file", token_file_, "--arrows", "0.5,0.5,0.5,0,0,1,4,0.5,4",
         "--animation", animation, "--size", "64x48", "--out", file.string()},
        &log);
  };
  ASSERT_EQ(arrow_frame("arrows,1,3", dir_ / "a13.png"), 0) << log;
  ASSERT_EQ(arrow_frame("arrows,1,16", dir_ / "a116.png"), 0) << log;
  auto bytes_of = [](const fs::path& f) {
    std::ifstream in(f, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  };
  EXPECT_EQ(bytes_of(dir_ / "a13.png"), arrows[1]);
  EXPECT_NE(bytes_of(dir_ / "a116.png"), arrows[1]);
  EXPECT_EQ(arrow_frame("arrows,1,1", dir_ / "a11.png"), 4) << log;
  EXPECT_EQ(arrow_frame("lut,1,3", dir_ / "l13.png"), 1) << log;
  EXPECT_EQ(run_process({VLIC_CLI_BIN, "animate", "--url", url(), "--token-file", token_file_, "--mode", "arrows",
                         "--frames", "1", "--out", (dir_ / "no-arrows").string()},
                        &log),
            1)
      << log;
  // Time surfaces as geometry: the surfaces animation steps through them (each frame
  // another), translucent or not; `vlic frame --time-geometry` draws one the same; a
  // surface past the last is the server's bad_view, a malformed option the CLI's.
  ASSERT_EQ(run_process({VLIC_CLI_BIN, "animate", "--url", url(), "--token-file", token_file_, "--mode", "surfaces",
                         "--time-geometry", "surfaces,0.6", "--frames", "3", "--size", "64x48", "--out",
                         (dir_ / "surfaces").string()},
                        &log),
            0)
      << log;
  std::vector<std::string> surfaces;
  for (int k = 0; k < 3; ++k)
    surfaces.push_back(bytes_of(dir_ / "surfaces" / ("frame_000" + std::to_string(k) + ".png")));
  EXPECT_FALSE(surfaces[0].empty());
  EXPECT_NE(surfaces[0], surfaces[1]);
  EXPECT_NE(surfaces[1], surfaces[2]);
  auto geometry_frame = [&](const std::vector<std::string>& extra, const fs::path& file) {
    std::vector<std::string> args = {VLIC_CLI_BIN, "frame",  "--url", url(),   "--token-file",
                                     token_file_,  "--size", "64x48", "--out", file.string()};
    args.insert(args.end(), extra.begin(), extra.end());
    return run_process(args, &log);
  };
  ASSERT_EQ(geometry_frame({"--time-geometry", "surfaces,0.6,1"}, dir_ / "s1.png"), 0) << log;
  EXPECT_EQ(bytes_of(dir_ / "s1.png"), surfaces[1]);
  ASSERT_EQ(
      geometry_frame({"--time-geometry", "volume,1,0,2", "--time-color", "0.2,0.9,0.3", "--preset", "semi-transparent"},
                     dir_ / "v.png"),
      0)
      << log;
  ASSERT_EQ(geometry_frame({"--preset", "semi-transparent"}, dir_ / "plain.png"), 0) << log;
  // The volume shows in its colour through the semi-transparent table: green pixels (the
  // LIC is grey) where none were.
  auto green_pixels = [](const fs::path& f) {
    auto in = OIIO::ImageInput::open(f.string());
    if (!in) return -1L;
    const int n = in->spec().nchannels;
    std::vector<std::uint8_t> px(static_cast<std::size_t>(in->spec().width) * in->spec().height * n);
    if (!in->read_image(0, 0, 0, n, OIIO::TypeDesc::UINT8, px.data())) return -1L;
    long green = 0;
    for (std::size_t i = 0; i + 2 < px.size(); i += n) green += px[i + 1] > px[i] + 60 && px[i + 1] > px[i + 2] + 60;
    return green;
  };
  EXPECT_GT(green_pixels(dir_ / "v.png"), 64 * 48 / 100);  // 73 here: the volume lies inside the LIC
  EXPECT_EQ(green_pixels(dir_ / "plain.png"), 0);
  EXPECT_EQ(geometry_frame({"--time-geometry", "surfaces,1,99"}, dir_ / "bad.png"), 4) << log;
  EXPECT_NE(log.find("time_geometry.surfaces[0]"), std::string::npos) << log;
  EXPECT_EQ(geometry_frame({"--time-geometry", "cones"}, dir_ / "bad.png"), 1) << log;
  EXPECT_EQ(geometry_frame({"--time-color", "1,0,0"}, dir_ / "bad.png"), 1) << log;
  // Stencil clipping with ray casting is refused by the server: exit 4.
  EXPECT_EQ(run_process({VLIC_CLI_BIN, "animate", "--url", url(), "--token-file", token_file_, "--mode", "clip",
                         "--clip-geometry", "stencil", "--method", "raycast", "--frames", "1", "--out",
                         (dir_ / "bad").string()},
                        &log),
            4);
  // A script: messages in order, every frame saved; a bad line is refused before sending.
  std::ofstream(dir_ / "run.jsonl") << "# orbit and animate\n"
                                       R"({"type":"camera","eye":[2,1.5,2.5]})"
                                       "\n"
                                       R"({"type":"render","width":48,"height":32})"
                                       "\n\n"
                                       R"({"type":"animation","mode":"lut","frame":2})"
                                       "\n"
                                       R"({"type":"render","width":48,"height":32,"format":"jpeg"})"
                                       "\n";
  ASSERT_EQ(run_process({VLIC_CLI_BIN, "script", (dir_ / "run.jsonl").string(), "--url", url(), "--token-file",
                         token_file_, "--out", (dir_ / "script").string()},
                        &log),
            0)
      << log;
  EXPECT_TRUE(fs::exists(dir_ / "script" / "frame_0001.png"));
  EXPECT_TRUE(fs::exists(dir_ / "script" / "frame_0002.jpg"));
  std::ofstream(dir_ / "bad.jsonl") << R"({"type":"render","width":48,"height":32})"
                                       "\n"
                                       R"({"type":"camera","eye":[0,0,"x"]})"
                                       "\n";
  EXPECT_EQ(run_process({VLIC_CLI_BIN, "script", (dir_ / "bad.jsonl").string(), "--url", url(), "--token-file",
                         token_file_, "--out", (dir_ / "bad-script").string()},
                        &log),
            1);
  EXPECT_NE(log.find("bad.jsonl:2: bad_message: camera.eye[2]: not a number"), std::string::npos) << log;
  EXPECT_FALSE(fs::exists(dir_ / "bad-script" / "frame_0001.png"));  // nothing was sent
  ASSERT_EQ(run_process({VLIC_CLI_BIN, "info", "--url", url(), "--token-file", token_file_, "--json"}, &log), 0) << log;
  EXPECT_NE(log.find("\"time_volumes\":8"), std::string::npos) << log;
  EXPECT_NE(log.find("\"type\":\"stats\""), std::string::npos) << log;
  EXPECT_NE(log.find("\"scalars\":[{\"histogram\":["), std::string::npos) << log;
  // Without --json: each histogram as a line of 32 columns, the speed's among the scalars.
  ASSERT_EQ(run_process({VLIC_CLI_BIN, "info", "--url", url(), "--token-file", token_file_}, &log), 0) << log;
  EXPECT_NE(log.find("scalar   speed over [0, "), std::string::npos) << log;
  const std::size_t lic = log.find("lic      |");
  ASSERT_NE(lic, std::string::npos) << log;
  const std::size_t bar_end = log.find('|', lic + 10);
  ASSERT_NE(bar_end, std::string::npos);
  EXPECT_EQ(bar_end - (lic + 10), 32u) << log;
  EXPECT_NE(log.find("| bins 0..255, log scale; fullest bin ", lic), std::string::npos) << log;
  EXPECT_NE(log.find("         |", lic), std::string::npos) << "the speed's histogram line: " << log;
}

TEST_F(ServerFixture, OfflineRenderWritesTheRequestedFrame) {
  // `vlic-server render` uses the bundle the server baked (same cache), no socket.
  std::ofstream(dir_ / "view.json")
      << R"({"camera":{"eye":[0.5,3,0.5],"up":[0,0,1]},"render":{"width":200,"height":120}})";
  const std::string out = (dir_ / "offline.png").string();
  std::string log;
  ASSERT_EQ(run_process({VLIC_SERVER_BIN, "--cache", (dir_ / "cache").string(), "render",
                         (dir_ / "scenes" / "tiny.json").string(), "--view", (dir_ / "view.json").string(), "-o", out},
                        &log),
            0)
      << log;
  EXPECT_EQ(log.find("bake stage"), std::string::npos) << "re-baked instead of using the cache";
  auto in = OIIO::ImageInput::open(out);
  ASSERT_TRUE(in);
  EXPECT_EQ(in->spec().width, 200);
  EXPECT_EQ(in->spec().height, 120);
  in->close();
  // The same view asked of the server comes out the same, pixel for pixel: `render` and
  // `serve` share one path from a scene and a view to an encoded frame.
  std::ofstream(dir_ / "same.jsonl") << R"({"type":"camera","eye":[0.5,3,0.5],"up":[0,0,1]})"
                                        "\n"
                                        R"({"type":"render","width":200,"height":120})"
                                        "\n";
  ASSERT_EQ(run_process({VLIC_CLI_BIN, "script", (dir_ / "same.jsonl").string(), "--url", url(), "--token-file",
                         token_file_, "--out", (dir_ / "same").string()},
                        &log),
            0)
      << log;
  auto pixels = [](const std::string& file) {
    std::vector<std::uint8_t> px;
    auto img = OIIO::ImageInput::open(file);
    if (!img) return px;
    px.resize(static_cast<std::size_t>(img->spec().image_bytes()));
    if (!img->read_image(0, 0, 0, -1, OIIO::TypeDesc::UINT8, px.data())) px.clear();
    return px;
  };
  const auto offline = pixels(out), served = pixels((dir_ / "same" / "frame_0001.png").string());
  ASSERT_EQ(offline.size(), 200u * 120u * 3u);  // an opaque frame is an RGB PNG
  EXPECT_TRUE(offline == served) << "the offline frame differs from the served one";
  // Both ways of reading the tables give the same frame to a level; a third is refused.
  std::vector<std::vector<std::uint8_t>> by_fetch;
  for (const char* fetch : {"filtered", "texel"}) {
    const std::string f = (dir_ / (std::string("fetch_") + fetch + ".png")).string();
    ASSERT_EQ(run_process({VLIC_SERVER_BIN, "--cache", (dir_ / "cache").string(), "render",
                           (dir_ / "scenes" / "tiny.json").string(), "--view", (dir_ / "view.json").string(),
                           "--table-fetch", fetch, "-o", f},
                          &log),
              0)
        << log;
    auto img = OIIO::ImageInput::open(f);
    ASSERT_TRUE(img);
    std::vector<std::uint8_t> px(static_cast<std::size_t>(img->spec().image_bytes()));
    ASSERT_TRUE(img->read_image(0, 0, 0, -1, OIIO::TypeDesc::UINT8, px.data()));
    by_fetch.push_back(std::move(px));
  }
  ASSERT_EQ(by_fetch[0].size(), by_fetch[1].size());
  int worst = 0;
  for (std::size_t i = 0; i < by_fetch[0].size(); ++i)
    worst = std::max(worst, std::abs(by_fetch[0][i] - by_fetch[1][i]));
  EXPECT_LE(worst, 2);
  EXPECT_EQ(run_process({VLIC_SERVER_BIN, "--cache", (dir_ / "cache").string(), "render",
                         (dir_ / "scenes" / "tiny.json").string(), "--table-fetch", "nearest", "-o", out},
                        &log),
            1);
  EXPECT_NE(log.find("--table-fetch"), std::string::npos) << log;
  // serve's --ray-volume-layout takes pairs or 3d; anything else is refused before a scene loads.
  EXPECT_EQ(run_process({VLIC_SERVER_BIN, "serve", "--ray-volume-layout", "2d", "--listen", "127.0.0.1:0"}, &log), 1);
  EXPECT_NE(log.find("--ray-volume-layout"), std::string::npos) << log;
  EXPECT_NE(log.find("pairs"), std::string::npos) << log;  // names the values it takes
  // Every view setting of the protocol works offline too.
  std::ofstream(dir_ / "full.json") << R"({"render":{"width":80,"height":60,"method":"raycast","spacing":0.5},
      "transfer_function":{"preset":"opaque"},"lut_shift":{"shift":9},
      "clip_plane":{"planes":[{"normal":[0,1,0],"offset":0.4}]},
      "vector_plane":{"attach":0,"stride":4},
      "voi":{"min":0.01,"max":1e9},"fusion":{"preset":"opaque"}})";
  ASSERT_EQ(run_process({VLIC_SERVER_BIN, "--cache", (dir_ / "cache").string(), "render",
                         (dir_ / "scenes" / "tiny.json").string(), "--view", (dir_ / "full.json").string(), "-o",
                         (dir_ / "full.png").string()},
                        &log),
            0)
      << log;
  EXPECT_NE(log.find("arrow plot: "), std::string::npos) << log;
  EXPECT_EQ(log.find("arrow plot: 0 arrows"), std::string::npos) << log;
  std::ofstream(dir_ / "bad.json") << R"({"camera":{"eye":[0,0,"x"]}})";
  EXPECT_EQ(run_process({VLIC_SERVER_BIN, "--cache", (dir_ / "cache").string(), "render",
                         (dir_ / "scenes" / "tiny.json").string(), "--view", (dir_ / "bad.json").string(), "-o",
                         (dir_ / "bad.png").string()},
                        &log),
            1);
  EXPECT_NE(log.find("camera.eye[2]: not a number"), std::string::npos) << log;
}

TEST_F(ServerFixture, OfflineRenderShowsAnObstacleSurface) {
  // The cylinder field is zero inside its obstacle: the surface is that boundary, and
  // it hides the volume behind it.
  std::ofstream(dir_ / "cyl.json") << R"({"name":"cyl","field":{"kind":"analytic","name":"cylinder"},
      "resolution":[40,40,20],"lic":{"method":"fast","length_voxels":4}})";
  std::ofstream(dir_ / "cylview.json") << R"({"render":{"width":120,"height":80},"surface":{"color":[1,0,0]}})";
  std::ofstream(dir_ / "plain.json") << R"({"render":{"width":120,"height":80}})";
  std::string log;
  for (const char* v : {"cylview", "plain"}) {
    ASSERT_EQ(run_process({VLIC_SERVER_BIN, "--cache", (dir_ / "cache").string(), "render",
                           (dir_ / "cyl.json").string(), "--view", (dir_ / (std::string(v) + ".json")).string(), "-o",
                           (dir_ / (std::string(v) + ".png")).string()},
                          &log),
              0)
        << log;
  }
  auto load = [&](const char* v) {
    auto in = OIIO::ImageInput::open((dir_ / (std::string(v) + ".png")).string());
    std::vector<std::uint8_t> px(120 * 80 * 4, 255);  // RGBA; an opaque frame is an RGB PNG
    EXPECT_TRUE(in && in->read_image(0, 0, 0, std::min(4, in->spec().nchannels), OIIO::TypeDesc::UINT8, px.data(), 4));
    return px;
  };
  // The cylinder scene has no time surfaces: animating it is refused before any GL.
  std::ofstream(dir_ / "cylanim.json") << R"({"animation":{"mode":"lut","frame":1}})";
  EXPECT_EQ(run_process({VLIC_SERVER_BIN, "--cache", (dir_ / "cache").string(), "render", (dir_ / "cyl.json").string(),
                         "--view", (dir_ / "cylanim.json").string(), "-o", (dir_ / "cylanim.png").string()},
                        &log),
            1);
  EXPECT_NE(log.find("animation: this scene has no time surfaces"), std::string::npos) << log;
  const auto with = load("cylview"), without = load("plain");
  long reddish = 0;
  for (std::size_t i = 0; i < with.size(); i += 4) reddish += with[i] > with[i + 1] + 60 && with[i] != without[i];
  EXPECT_GT(reddish, 50);  // the red obstacle shows through the volume's near half
}

TEST_F(ServerFixture, CliShowsAndClipsByTheScenesMeshAndBadMeshFilesAreRefused) {
  // The example ring (scenes/meshes/ring.stl) in a scene of the served directory, loaded by
  // name: vlic info lists it, vlic frame shows it and clips by it; a scene whose mesh file
  // is truncated fails to load with the reason, and the server goes on serving.
  const std::string ring = VLIC_SOURCE_DIR "/scenes/meshes/ring.stl";
  std::ofstream(dir_ / "scenes" / "ringy.json") << R"({"name":"ringy","resolution":[32,32,32],
      "lic":{"method":"fast","length_voxels":3},
      "meshes":[{"name":"ring","file":")" + ring + R"(","clip":true,"show":false,"color":[1,0,0]}]})";
  {
    std::ifstream in(ring, std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), {});
    std::ofstream(dir_ / "scenes" / "cut.stl", std::ios::binary) << bytes.substr(0, bytes.size() / 2);
  }
  std::ofstream(dir_ / "scenes" / "cutring.json") << R"({"name":"cutring","resolution":[16,16,16],
      "lic":{"length_voxels":3},"meshes":[{"name":"ring","file":"cut.stl"}]})";
  std::string log;
  ASSERT_EQ(run_process({VLIC_CLI_BIN, "info", "--url", url(), "--token-file", token_file_, "--scene", "ringy"}, &log),
            0)
      << log;
  EXPECT_NE(log.find("mesh     ring: 2304 triangles, closed, a clip solid, hidden, box (0.1"), std::string::npos)
      << log;
  // Its host memory by part, in scene_info and /metrics: the clip solid is a byte a voxel.
  EXPECT_NE(log.find("memory   "), std::string::npos) << log;
  EXPECT_NE(log.find("solids 0.0"), std::string::npos) << log;
  const std::string metrics = http_get(port_, "/metrics").body();
  EXPECT_NE(metrics.find("vlic_scene_host_bytes{scene=\"ringy\",part=\"solids\"} 32768\n"), std::string::npos)
      << metrics;
  EXPECT_NE(metrics.find("vlic_scene_host_bytes{scene=\"ringy\",part=\"lic8\"} 32768\n"), std::string::npos);
  auto frame = [&](std::vector<std::string> extra, const std::string& file) {
    std::vector<std::string> args = {VLIC_CLI_BIN, "frame",       "--url",    url(),        "--token-file",
                                     token_file_,  "--scene",     "ringy",    "--size",     "64x64",
                                     "--eye",      "0.5,0.5,2.8", "--target", "0.5,0.5,0.5"};
    args.insert(args.end(), extra.begin(), extra.end());
    args.insert(args.end(), {"-o", (dir_ / file).string()});
    return run_process(args, &log);
  };
  auto pixels = [&](const std::string& file) {
    std::vector<std::uint8_t> rgb(64 * 64 * 3, 0);
    auto png = OIIO::ImageInput::open((dir_ / file).string());
    EXPECT_TRUE(png && png->read_image(0, 0, 0, 3, OIIO::TypeDesc::UINT8, rgb.data())) << file;
    return rgb;
  };
  std::ofstream(dir_ / "faint.json") << R"({"color":[[0,1,1,1],[255,1,1,1]],"alpha":[[0,0],[255,0.05]]})";
  const std::string faint = (dir_ / "faint.json").string();
  ASSERT_EQ(frame({"--tf", faint}, "plain.png"), 0) << log;
  ASSERT_EQ(frame({"--tf", faint, "--mesh", "ring,1,0,0"}, "shown.png"), 0) << log;
  ASSERT_EQ(frame({"--clip-mesh", "ring,texture,inside"}, "inside.png"), 0) << log;
  ASSERT_EQ(frame({"--clip-mesh", "ring,stencil,outside", "--method", "slicing"}, "outside.png"), 0) << log;
  const auto plain = pixels("plain.png"), shown = pixels("shown.png"), inside = pixels("inside.png");
  long red = 0;
  for (std::size_t i = 0; i < shown.size(); i += 3) red += shown[i] > shown[i + 1] + 60 && plain[i] < plain[i + 1] + 30;
  EXPECT_GT(red, 64 * 64 / 20) << "the ring shows in red";
  // Kept inside the ring: its hole, the image's centre, is the background.
  const std::size_t centre = (32 * 64 + 32) * 3;
  EXPECT_LT(inside[centre] + inside[centre + 1] + inside[centre + 2], 3 * 40);
  EXPECT_GT(plain[centre] + plain[centre + 1] + plain[centre + 2], 3 * 40);
  // Refusals, by the server: no such mesh, a stencil with ray casting.
  EXPECT_EQ(frame({"--clip-mesh", "hub"}, "x.png"), 4);
  EXPECT_NE(log.find("clip_geometry.mesh: this scene has no mesh \"hub\" (it has ring)"), std::string::npos) << log;
  EXPECT_EQ(frame({"--clip-mesh", "ring,stencil"}, "x.png"), 4);
  EXPECT_NE(log.find("stencil clipping works per slice"), std::string::npos) << log;
  EXPECT_EQ(frame({"--mesh", "ring,1,0"}, "x.png"), 1);
  EXPECT_NE(log.find("--mesh must be NAME[,R,G,B[,OPACITY]] or NAME,off"), std::string::npos) << log;
  // The truncated mesh: the scene does not load, and says why.
  EXPECT_EQ(
      run_process({VLIC_CLI_BIN, "info", "--url", url(), "--token-file", token_file_, "--scene", "cutring"}, &log), 4);
  EXPECT_NE(log.find("cut.stl: truncated STL file: its header counts 2304 triangles"), std::string::npos) << log;
  ASSERT_EQ(frame({}, "again.png"), 0) << log;
  // Its GPU memory by part in /metrics: the LIC a byte a voxel and, since the texture clip
  // above, its clip solid a byte a voxel (the render thread notes them after each job, so
  // the figures may trail the frame by a moment).
  std::string gpu;
  for (int i = 0; i < 100 && gpu.find("part=\"solids\"") == std::string::npos; ++i) {
    if (i) std::this_thread::sleep_for(std::chrono::milliseconds(50));
    gpu = http_get(port_, "/metrics").body();
  }
  EXPECT_NE(gpu.find("# TYPE vlic_scene_gpu_bytes gauge\n"), std::string::npos) << gpu;
  EXPECT_NE(gpu.find("vlic_scene_gpu_bytes{scene=\"ringy\",part=\"volume\"} 32768\n"), std::string::npos) << gpu;
  EXPECT_NE(gpu.find("vlic_scene_gpu_bytes{scene=\"ringy\",part=\"solids\"} 32768\n"), std::string::npos) << gpu;
}

TEST_F(ServerFixture, OfflineRenderFusesAndClipsByTheScenesOwnScalarGrid) {
  // A VDB scene whose file holds a temperature-like float grid T = 300 + 10 i beside the
  // flow, undefined (NaN) on the slab i >= 20: the render-time VOI and fusion read T, in
  // T's own units, and never show the undefined slab.
  openvdb::initialize();
  const int n = 24;
  auto v = openvdb::Vec3SGrid::create(openvdb::Vec3s(0.0f));
  v->setName("V");
  auto t = openvdb::FloatGrid::create(0.0f);
  t->setName("T");
  const auto xf = openvdb::math::Transform::createLinearTransform(1.0 / n);
  v->setTransform(xf);
  t->setTransform(xf->copy());
  auto va = v->getAccessor();
  auto ta = t->getAccessor();
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        va.setValueOn(openvdb::Coord(i, j, k), openvdb::Vec3s(1.0f, 0.3f, 0.1f));
        ta.setValueOn(openvdb::Coord(i, j, k), i < 20 ? 300.0f + 10.0f * float(i) : std::nanf(""));
      }
  openvdb::io::File((dir_ / "t.vdb").string()).write({v, t});
  std::ofstream(dir_ / "t.json") << R"({"name":"t","field":{"kind":"vdb","file":"t.vdb","grid":"V","scalar_grid":"T"},
      "resolution":[24,24,24],"lic":{"method":"fast","length_voxels":3},
      "view":{"eye":[0.48,0.48,3.2],"target":[0.48,0.48,0.48],"up":[0,1,0]}})";
  const std::string frame =
      R"("render":{"width":96,"height":96,"background":[0,0,0]},"transfer_function":{"preset":"opaque"})";
  std::ofstream(dir_ / "all.json") << "{" << frame << R"(,"voi":{"field":"T","min":300,"max":1000}})";
  std::ofstream(dir_ / "cold.json") << "{" << frame << R"(,"voi":{"field":"T","min":300,"max":355}})";
  std::ofstream(dir_ / "speed.json") << "{" << frame << R"(,"voi":{"field":"speed","min":0,"max":9}})";
  std::ofstream(dir_ / "pressure.json") << "{" << frame << R"(,"voi":{"field":"pressure","min":0,"max":9}})";
  std::ofstream(dir_ / "above.json") << "{" << frame << R"(,"voi":{"field":"T","min":2000,"max":3000}})";
  // Fusion alone (the LIC's table transparent): cold red, hot blue.
  std::ofstream(dir_ / "fused.json") << R"({"render":{"width":96,"height":96,"background":[0,0,0]},
             "transfer_function":{"color":[[0,1,1,1],[255,1,1,1]],"alpha":[[0,0],[255,0]]},
             "fusion":{"field":"T","color":[[0,1,0,0],[255,0,0,1]],"alpha":[[0,1],[255,1]]}})";
  std::string log;
  auto render = [&](const char* view) {
    const int rc = run_process(
        {VLIC_SERVER_BIN, "--cache", (dir_ / "cache").string(), "render", (dir_ / "t.json").string(), "--view",
         (dir_ / (std::string(view) + ".json")).string(), "-o", (dir_ / (std::string(view) + ".png")).string()},
        &log);
    std::vector<std::uint8_t> px(96 * 96 * 3, 0);
    if (rc == 0) {
      auto in = OIIO::ImageInput::open((dir_ / (std::string(view) + ".png")).string());
      EXPECT_TRUE(in && in->read_image(0, 0, 0, 3, OIIO::TypeDesc::UINT8, px.data())) << view;
    }
    return std::make_pair(rc, px);
  };
  const auto [rc_all, all] = render("all");
  ASSERT_EQ(rc_all, 0) << log;
  const auto [rc_cold, cold] = render("cold");
  ASSERT_EQ(rc_cold, 0) << log;
  // Lit pixels (not the black background; 30 of 765 is well above the JPEG-free PNG's
  // exact black and well below the dimmest LIC) per image column band: T <= 355 keeps the
  // voxels i <= 5 of 24, the left quarter of the box; the undefined slab i >= 20 (the
  // right sixth, columns past about 80 of 96) shows under no range.
  auto lit = [](const std::vector<std::uint8_t>& px, int x0, int x1) {
    long c = 0;
    for (int y = 0; y < 96; ++y)
      for (int x = x0; x < x1; ++x) {
        const std::size_t o = (std::size_t(y) * 96 + x) * 3;
        c += px[o] + px[o + 1] + px[o + 2] > 30;
      }
    return c;
  };
  const long all_lit = lit(all, 0, 96), cold_lit = lit(cold, 0, 96);
  ASSERT_GT(all_lit, 96 * 96 / 3) << "the defined part of the box should show";
  // The box spans columns of about 8..88; a quarter of it is 6 of 24 voxels, 20 of them defined.
  EXPECT_GT(cold_lit, all_lit / 10);
  EXPECT_LT(cold_lit, all_lit * 2 / 5);
  EXPECT_GT(lit(cold, 0, 48), 20 * lit(cold, 48, 96) + 1) << "what is kept lies on the cold (low i) side";
  EXPECT_GT(lit(all, 40, 60), 20 * lit(all, 86, 96) + 1) << "the undefined slab must not show";
  const auto [rc_above, above] = render("above");
  ASSERT_EQ(rc_above, 0) << log;
  EXPECT_EQ(lit(above, 0, 96), 0) << "a range above every value keeps nothing";
  // The scene offers T and the speed (the same everywhere here, inside [0, 9]: all of the
  // box shows), nothing else: said before any GL work.
  const auto [rc_speed, speed] = render("speed");
  ASSERT_EQ(rc_speed, 0) << log;
  EXPECT_GT(lit(speed, 80, 96), lit(all, 80, 96) + 50) << "the speed's range keeps T's undefined slab";
  EXPECT_EQ(render("pressure").first, 1);
  EXPECT_NE(log.find("voi.field: this scene offers \"T\", \"speed\", not \"pressure\""), std::string::npos) << log;
  // Fusion by T (the speed is the same everywhere here): red on the cold left, blue on
  // the hot right.
  const auto fused_frame = render("fused");
  ASSERT_EQ(fused_frame.first, 0) << log;
  // Not a structured binding: clang 14 (the sanitizer build) cannot capture one.
  const auto& fused = fused_frame.second;
  auto redder = [&](int x0, int x1) {
    long r = 0, b = 0;
    for (int y = 0; y < 96; ++y)
      for (int x = x0; x < x1; ++x) {
        const std::size_t o = (std::size_t(y) * 96 + x) * 3;
        r += fused[o] > fused[o + 2] + 40;
        b += fused[o + 2] > fused[o] + 40;
      }
    return std::make_pair(r, b);
  };
  const auto [left_red, left_blue] = redder(0, 32);
  EXPECT_GT(left_red, 20 * left_blue + 50);
  const auto [mid_red, mid_blue] = redder(56, 76);  // hot but defined (i of about 13..19)
  EXPECT_GT(mid_blue, 20 * mid_red + 50);
  const auto [nan_red, nan_blue] = redder(86, 96);  // undefined: the fusion table shows nothing
  EXPECT_EQ(nan_red + nan_blue, 0);
}

TEST_F(ServerFixture, JsonLogLinesAreJsonObjects) {
  std::string log;
  // The error names the file in quotes: they must come out escaped.
  EXPECT_EQ(run_process({VLIC_SERVER_BIN, "--log-json", "render", (dir_ / "no \"such\".json").string(), "-o",
                         (dir_ / "x.png").string()},
                        &log),
            1);
  std::istringstream lines(log);
  int seen = 0;
  for (std::string line; std::getline(lines, line);) {
    ASSERT_EQ(line.rfind(R"({"time":")", 0), 0u) << line;
    ASSERT_EQ(line.back(), '}') << line;
    if (line.find(R"("level":"error")") != std::string::npos) {
      EXPECT_NE(line.find(R"(no \"such\".json)"), std::string::npos) << line;
      ++seen;
    }
  }
  EXPECT_EQ(seen, 1) << log;
}

TEST_F(ServerFixture, HealthzAnswers) {
  const auto res = http_get(port_, "/healthz");
  EXPECT_EQ(res.result(), http::status::ok);
  EXPECT_EQ(res.body(), "ok\n");

  // /metrics on a fresh connection: the frames of the other tests are counted.
  const auto m = http_get(port_, "/metrics");
  EXPECT_EQ(m.result(), http::status::ok);
  EXPECT_NE(m.body().find("vlic_frames_sent_total "), std::string::npos) << m.body();
  EXPECT_NE(m.body().find("vlic_render_ms_bucket{le=\"+Inf\"}"), std::string::npos);
  EXPECT_EQ(m.body().find(token_), std::string::npos);  // the token never appears
}

// The web viewer's files: GET / is the page, each file with its type, a digest ETag that
// answers a revalidation with 304, and the security headers on every answer.
TEST_F(ServerFixture, ServesTheWebViewerWithSecurityHeaders) {
  const auto page = http_get(port_, "/");
  ASSERT_EQ(page.result(), http::status::ok);
  EXPECT_EQ(page[http::field::content_type], "text/html; charset=utf-8");
  EXPECT_NE(page.body().find("<script type=\"module\" src=\"app.js\">"), std::string::npos) << page.body();
  EXPECT_EQ(page.body().find(token_), std::string::npos);
  const std::string csp(page["Content-Security-Policy"]);
  EXPECT_NE(csp.find("default-src 'none'"), std::string::npos) << csp;
  EXPECT_NE(csp.find("script-src 'self';"), std::string::npos) << csp;
  EXPECT_NE(csp.find("connect-src 'self' ws://127.0.0.1;"), std::string::npos) << csp;
  EXPECT_NE(csp.find("frame-ancestors 'none'"), std::string::npos) << csp;
  EXPECT_EQ(page["X-Content-Type-Options"], "nosniff");
  EXPECT_EQ(page["Referrer-Policy"], "no-referrer");
  EXPECT_EQ(page[http::field::cache_control], "no-cache");
  const std::string etag(page[http::field::etag]);
  ASSERT_EQ(etag.size(), 18u) << etag;  // "16 hex digits"
  EXPECT_EQ(http_get(port_, "/index.html").body(), page.body());

  const auto js = http_get(port_, "/app.js?v=2");  // a query string names the same file
  ASSERT_EQ(js.result(), http::status::ok);
  EXPECT_EQ(js[http::field::content_type], "text/javascript; charset=utf-8");
  EXPECT_EQ(js["X-Content-Type-Options"], "nosniff");
  EXPECT_NE(std::string(js[http::field::etag]), etag);

  // Revalidation: the same ETag is not modified and sends no body; another one is.
  auto get_if = [&](const std::string& target, const std::string& inm) {
    net::io_context ioc;
    tcp::socket s(ioc);
    tcp::resolver r(ioc);
    net::connect(s, r.resolve("127.0.0.1", std::to_string(port_)));
    http::request<http::empty_body> req{http::verb::get, target, 11};
    req.set(http::field::host, "127.0.0.1:" + std::to_string(port_));
    req.set(http::field::if_none_match, inm);
    http::write(s, req);
    beast::flat_buffer b;
    http::response_parser<http::string_body> p;
    p.skip(false);
    http::read(s, b, p);
    return p.release();
  };
  const auto same = get_if("/", etag);
  EXPECT_EQ(same.result(), http::status::not_modified);
  EXPECT_TRUE(same.body().empty());
  EXPECT_EQ(std::string(same[http::field::etag]), etag);
  EXPECT_NE(std::string(same["Content-Security-Policy"]).find("ws://127.0.0.1:" + std::to_string(port_)),
            std::string::npos);
  EXPECT_EQ(get_if("/", "\"0000000000000000\"").result(), http::status::ok);

  // A Host that is not a plain host[:port] never reaches the policy: 'self' only.
  {
    net::io_context ioc;
    tcp::socket s(ioc);
    tcp::resolver r(ioc);
    net::connect(s, r.resolve("127.0.0.1", std::to_string(port_)));
    http::request<http::empty_body> req{http::verb::head, "/", 11};
    req.set(http::field::host, "x; script-src *");  // not a host of this server either: 421
    http::write(s, req);
    beast::flat_buffer b;
    http::response_parser<http::empty_body> p;
    p.skip(true);  // HEAD: a length but no body
    http::read(s, b, p);
    const auto res = p.release();
    EXPECT_EQ(res.result(), http::status::misdirected_request);
    const std::string hostile(res["Content-Security-Policy"]);
    EXPECT_NE(hostile.find("connect-src 'self';"), std::string::npos) << hostile;
    EXPECT_EQ(hostile.find("script-src *"), std::string::npos) << hostile;
  }

  // HEAD: the length of the page, no body.
  {
    net::io_context ioc;
    tcp::socket s(ioc);
    net::connect(s, tcp::resolver(ioc).resolve("127.0.0.1", std::to_string(port_)));
    http::request<http::empty_body> req{http::verb::head, "/", 11};
    req.set(http::field::host, "localhost:" + std::to_string(port_));
    http::write(s, req);
    beast::flat_buffer b;
    http::response_parser<http::empty_body> p;
    p.skip(true);
    http::read(s, b, p);
    EXPECT_EQ(p.get().result(), http::status::ok);
    EXPECT_EQ(std::string(p.get()[http::field::content_length]), std::to_string(page.body().size()));
  }
  // DNS rebinding: another site's name for this address gets neither counters nor pages;
  // /healthz answers any Host (probes).
  for (const char* target : {"/metrics", "/", "/healthz"}) {
    net::io_context ioc;
    tcp::socket s(ioc);
    net::connect(s, tcp::resolver(ioc).resolve("127.0.0.1", std::to_string(port_)));
    http::request<http::empty_body> req{http::verb::get, target, 11};
    req.set(http::field::host, "rebound.example.com:" + std::to_string(port_));
    http::write(s, req);
    beast::flat_buffer b;
    http::response<http::string_body> res;
    http::read(s, b, res);
    EXPECT_EQ(res.result(), std::string(target) == "/healthz" ? http::status::ok : http::status::misdirected_request)
        << target;
    EXPECT_EQ(res.body().find("vlic_"), std::string::npos) << target;
  }

  const auto missing = http_get(port_, "/../CMakeLists.txt");
  EXPECT_EQ(missing.result(), http::status::not_found);
  EXPECT_EQ(missing["X-Content-Type-Options"], "nosniff");
  EXPECT_EQ(http_get(port_, "/nothing.js").result(), http::status::not_found);
}

// The address the server prints for the browser carries the token in the fragment only.
TEST_F(ServerFixture, PrintsTheViewerUrlWithTheTokenInTheFragment) {
  EXPECT_EQ(viewer_line_, "vlic-server: open http://127.0.0.1:" + std::to_string(port_) + "/#token=" + token_);
}
