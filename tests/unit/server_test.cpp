#include "vlic/frame/aux_volume.h"
#include "vlic/frame/image_encode.h"
#include "vlic/frame/png_write.h"
#include "vlic/frame/render_queue.h"
#include "vlic/frame/view_translate.h"
#include "vlic/server/token.h"

#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>
#include <gtest/gtest.h>
#include <zlib.h>

#include <sys/stat.h>

#include <filesystem>
#include <fstream>
#include <tuple>

using namespace vlic;
namespace fs = std::filesystem;

TEST(AuxVolume, AScalarSpansItsFiniteRangeAndUndefinedIsZero) {
  flow::ScalarVolume t(flow::Dims{4, 1, 1});
  t.values() = {300.0f, 500.0f, 400.0f, std::numeric_limits<float>::quiet_NaN()};
  const frame::AuxVolume a = frame::scalar_volume("Temp", t);
  EXPECT_EQ(a.name, "Temp");
  EXPECT_EQ(a.scale, (frame::AuxScale{300.0, 500.0, true}));
  // Defined values on 1..255, byte 0 for the undefined voxel only.
  EXPECT_EQ(std::vector<std::uint8_t>(a.bytes.values().begin(), a.bytes.values().end()),
            (std::vector<std::uint8_t>{1, 255, 128, 0}));
  EXPECT_EQ(a.undefined, 1u);
  EXPECT_EQ(a.histogram[0], 1u);
  EXPECT_EQ(a.histogram[1], 1u);
  // The scene's scalars: Temp (slot 0) and a speed over [0, 2] (slot 1).
  std::vector<frame::SceneScalar> sc;
  sc.push_back(frame::scene_scalar(a));
  sc.push_back({"speed", frame::AuxScale{0.0, 2.0, false}, std::vector<std::uint64_t>(256, 1)});
  EXPECT_EQ(frame::scalar_slot("voi", "speed", sc), 1);
  // The voi message's range is in the scalar's own units: [350, 450] is bytes 64.5..191.5.
  protocol::VoiCmd c;
  c.field = "Temp";
  c.min = 350.0;
  c.max = 450.0;
  const auto r = frame::aux_range(c, sc);
  ASSERT_TRUE(r.has_value());
  EXPECT_FLOAT_EQ(r->lo, 64.5f / 255.0f);
  EXPECT_FLOAT_EQ(r->hi, 191.5f / 255.0f);
  // From the smallest value on: byte 1 is in, the undefined byte 0 is not.
  c.min = 0.0;
  EXPECT_FLOAT_EQ(frame::aux_range(c, sc)->lo, 1.0f / 255.0f);
  // A range that misses every value keeps nothing (lo > hi), above or below.
  c.min = 600.0;
  c.max = 700.0;
  const auto none = frame::aux_range(c, sc);
  ASSERT_TRUE(none.has_value());
  EXPECT_GT(none->lo, none->hi);
  c.min = 0.0;
  c.max = 299.0;
  EXPECT_GT(frame::aux_range(c, sc)->lo, frame::aux_range(c, sc)->hi);
  EXPECT_EQ(frame::aux_range(c, sc)->aux, 0);
  // The speed, in its units, from slot 1.
  c.field = "speed";
  c.min = 0.5;
  c.max = 1.0;
  const auto sr = frame::aux_range(c, sc);
  ASSERT_TRUE(sr.has_value());
  EXPECT_EQ(sr->aux, 1);
  EXPECT_FLOAT_EQ(sr->lo, 0.25f);
  EXPECT_FLOAT_EQ(sr->hi, 0.5f);
  c.field = "pressure";  // not offered: the error names what is
  try {
    (void)frame::aux_range(c, sc);
    ADD_FAILURE() << "an unknown field was accepted";
  } catch (const frame::ViewError& e) {
    EXPECT_STREQ(e.what(), "voi.field: this scene offers \"Temp\", \"speed\", not \"pressure\"");
  }
  // Fusion shows byte 0 of a scalar grid never (undefined), of the speed like any value.
  protocol::FusionCmd f;
  f.field = "Temp";
  f.transfer_function.color = {{0, {1, 0, 0}}, {255, {1, 0, 0}}};
  f.transfer_function.alpha = {{0, 1}, {255, 1}};
  renderer::ViewState v;
  frame::apply_fusion(v, f, sc);
  ASSERT_TRUE(v.fusion_lut.has_value());
  EXPECT_EQ(v.fusion_aux, 0);
  EXPECT_EQ((*v.fusion_lut)[0].a, 0);
  EXPECT_GT((*v.fusion_lut)[1].a, 0);
  f.field = "speed";
  frame::apply_fusion(v, f, sc);
  EXPECT_EQ(v.fusion_aux, 1);
  EXPECT_GT((*v.fusion_lut)[0].a, 0);
  f.enabled = false;
  frame::apply_fusion(v, f, sc);
  EXPECT_FALSE(v.fusion_lut.has_value());
  f.enabled = true;
  f.field = "T";
  EXPECT_THROW(frame::apply_fusion(v, f, sc), frame::ViewError);
  // A constant scalar: an empty span, every defined byte 1.
  t.values() = {2.0f, 2.0f, 2.0f, 2.0f};
  const frame::AuxVolume k = frame::scalar_volume("k", t);
  EXPECT_EQ(k.scale, (frame::AuxScale{2.0, 2.0, true}));
  EXPECT_EQ(k.histogram[1], 4u);
}

TEST(AuxVolume, SpeedSpansZeroToTheLargest) {
  flow::VectorVolume v(flow::Dims{3, 1, 1});
  v.values() = {glm::vec3(0.0f), glm::vec3(3.0f, 4.0f, 0.0f), glm::vec3(0.0f, 0.0f, 2.5f)};
  const frame::AuxVolume a = frame::speed_volume(v);
  EXPECT_EQ(a.name, "speed");
  EXPECT_EQ(a.scale, (frame::AuxScale{0.0, 5.0, false}));
  EXPECT_EQ(std::vector<std::uint8_t>(a.bytes.values().begin(), a.bytes.values().end()),
            (std::vector<std::uint8_t>{0, 255, 128}));
}

TEST(RenderQueue, NewerJobSupersedesOlderAndKeepsItsPlace) {
  frame::RenderQueue<int> q;
  EXPECT_FALSE(q.push(1, 10).has_value());
  EXPECT_FALSE(q.push(2, 20).has_value());
  const auto old = q.push(1, 11);  // session 1 again: 10 is superseded
  ASSERT_TRUE(old.has_value());
  EXPECT_EQ(*old, 10);
  EXPECT_EQ(q.size(), 2u);
  auto a = q.pop();
  ASSERT_TRUE(a);
  EXPECT_EQ(a->first, 1u);
  EXPECT_EQ(a->second, 11);  // latest wins, in the older one's turn
  auto b = q.pop();
  EXPECT_EQ(b->first, 2u);
  EXPECT_FALSE(q.pop());
}

TEST(RenderQueue, FairBetweenSessions) {
  frame::RenderQueue<int> q;
  q.push(1, 1);
  q.push(2, 2);
  q.push(3, 3);
  EXPECT_EQ(q.pop()->first, 1u);
  q.push(1, 4);  // session 1 queues again: it goes behind 2 and 3
  EXPECT_EQ(q.pop()->first, 2u);
  EXPECT_EQ(q.pop()->first, 3u);
  EXPECT_EQ(q.pop()->first, 1u);
  q.push(5, 5);
  EXPECT_EQ(q.drop(5), 5);
  EXPECT_FALSE(q.pop());
  EXPECT_TRUE(q.empty());
}

TEST(Token, RandomHexAndConstantTimeCompare) {
  const std::string a = server::generate_token(), b = server::generate_token();
  EXPECT_EQ(a.size(), 32u);
  EXPECT_NE(a, b);
  EXPECT_EQ(a.find_first_not_of("0123456789abcdef"), std::string::npos);
  EXPECT_TRUE(server::constant_time_equal(a, a));
  EXPECT_FALSE(server::constant_time_equal(a, b));
  EXPECT_FALSE(server::constant_time_equal(a, a.substr(1)));
}

TEST(Token, FileIsCreatedPrivateThenRead) {
  const fs::path dir = fs::temp_directory_path() / ("vlic-token-test-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  bool created = false;
  const std::string t = server::load_or_create_token(dir / "tok", &created);
  EXPECT_TRUE(created);
  struct stat st {};
  ASSERT_EQ(::stat((dir / "tok").c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u);
  EXPECT_EQ(server::load_or_create_token(dir / "tok", &created), t);
  EXPECT_FALSE(created);
  std::ofstream(dir / "short") << "abc\n";
  fs::permissions(dir / "short", fs::perms::owner_read | fs::perms::owner_write);
  EXPECT_THROW((void)server::load_or_create_token(dir / "short"), std::runtime_error);
  fs::remove_all(dir);
}

// Issue 20, defect 6: a token file others could read or have chosen is refused, and the
// server never changes the mode of a directory it did not make.
TEST(Token, RefusesTokenFilesOthersCouldKnowAndLeavesForeignDirectoriesAlone) {
  const fs::path dir = fs::temp_directory_path() / ("vlic-token-perm-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir / "shared");
  fs::permissions(dir / "shared", fs::perms::all | fs::perms::sticky_bit);  // 1777, like /tmp
  // Created in a sticky shared directory: the directory keeps its mode.
  (void)server::load_or_create_token(dir / "shared" / "tok");
  struct stat st {};
  ASSERT_EQ(::stat((dir / "shared").c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 07777, 01777u);
  // A readable token file (mode 0644, as another user's chosen token would be) is refused.
  std::ofstream(dir / "readable") << "0123456789abcdef0123\n";
  fs::permissions(dir / "readable",
                  fs::perms::owner_read | fs::perms::owner_write | fs::perms::group_read | fs::perms::others_read);
  try {
    (void)server::load_or_create_token(dir / "readable");
    ADD_FAILURE() << "a 0644 token file was used";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("open to other users (mode 644)"), std::string::npos) << e.what();
  }
  // A symbolic link is refused, whatever it points at.
  fs::create_symlink(dir / "shared" / "tok", dir / "link");
  EXPECT_THROW((void)server::load_or_create_token(dir / "link"), std::runtime_error);
  // A directory others may write without the sticky bit is refused.
  fs::create_directories(dir / "open");
  fs::permissions(dir / "open", fs::perms::all);  // 0777
  EXPECT_THROW((void)server::load_or_create_token(dir / "open" / "tok"), std::runtime_error);
  // New directories are made 0700.
  (void)server::load_or_create_token(dir / "new" / "sub" / "tok");
  ASSERT_EQ(::stat((dir / "new" / "sub").c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0700u);
  fs::remove_all(dir);
}

TEST(Encode, PngRoundTripsPixelsAndJpegIsSmallAndClose) {
  renderer::Image img;
  img.width = 37;
  img.height = 11;
  img.rgba.resize(37 * 11 * 4);
  for (std::size_t i = 0; i < img.rgba.size(); ++i) {
    img.rgba[i] = (i % 4 == 3) ? 255 : static_cast<std::uint8_t>((i * 7) / 13 % 256);
  }
  for (const auto fmt : {protocol::ImageFormat::kPng, protocol::ImageFormat::kJpeg}) {
    auto bytes = frame::encode_image(img, fmt, {95, 1});
    ASSERT_GT(bytes.size(), 16u);
    std::vector<unsigned char> buf(bytes.begin(), bytes.end());
    OIIO::Filesystem::IOMemReader mem(buf.data(), buf.size());
    const char* name = fmt == protocol::ImageFormat::kPng ? "x.png" : "x.jpg";
    auto in = OIIO::ImageInput::open(name, nullptr, &mem);
    ASSERT_TRUE(in) << OIIO::geterror();
    const auto& spec = in->spec();
    EXPECT_EQ(spec.width, 37);
    EXPECT_EQ(spec.height, 11);
    std::vector<std::uint8_t> px(37 * 11 * 4);
    ASSERT_TRUE(in->read_image(0, 0, 0, 3, OIIO::TypeDesc::UINT8, px.data(), 4));
    if (fmt == protocol::ImageFormat::kPng) {
      for (std::size_t i = 0; i < px.size(); ++i) {
        if (i % 4 != 3) {
          ASSERT_EQ(px[i], img.rgba[i]) << i;  // lossless
        }
      }
    }
  }
  // Opaque: RGB; one pixel not opaque: RGBA, alpha kept exactly.
  auto channels_of = [](const std::vector<std::uint8_t>& bytes, std::vector<std::uint8_t>* alpha) {
    std::vector<unsigned char> buf(bytes.begin(), bytes.end());
    OIIO::Filesystem::IOMemReader mem(buf.data(), buf.size());
    auto in = OIIO::ImageInput::open("x.png", nullptr, &mem);
    const int nc = in ? in->spec().nchannels : 0;
    if (alpha && nc == 4) {
      std::vector<std::uint8_t> px(std::size_t(in->spec().width) * in->spec().height * 4);
      in->read_image(0, 0, 0, 4, OIIO::TypeDesc::UINT8, px.data());
      for (std::size_t i = 3; i < px.size(); i += 4) alpha->push_back(px[i]);
    }
    return nc;
  };
  EXPECT_EQ(channels_of(frame::encode_image(img, protocol::ImageFormat::kPng), nullptr), 3);
  img.rgba[4 * 100 + 3] = 17;
  std::vector<std::uint8_t> alpha;
  EXPECT_EQ(channels_of(frame::encode_image(img, protocol::ImageFormat::kPng), &alpha), 4);
  ASSERT_EQ(alpha.size(), 37u * 11);
  EXPECT_EQ(alpha[100], 17);
  EXPECT_EQ(std::count(alpha.begin(), alpha.end(), 255), 37 * 11 - 1);

  renderer::Image bad;
  bad.width = 2;
  bad.height = 2;
  EXPECT_THROW((void)frame::encode_image(bad, protocol::ImageFormat::kPng), frame::EncodeError);
}

#include "vlic/server/metrics.h"

TEST(Metrics, PrometheusTextHasCountersAndCumulativeBuckets) {
  server::Metrics m;
  m.frames_sent = 3;
  m.frame_bytes_sent = 1234;
  m.sessions_open = 2;
  m.errors_by_code["bad_json"] = 4;
  m.render_ms.observe(0.5);   // <= 1
  m.render_ms.observe(7.0);   // <= 10
  m.render_ms.observe(9000);  // only +Inf
  const std::string t = server::to_prometheus(m);
  EXPECT_NE(t.find("vlic_frames_sent_total 3\n"), std::string::npos);
  EXPECT_NE(t.find("vlic_frame_bytes_sent_total 1234\n"), std::string::npos);
  EXPECT_NE(t.find("vlic_sessions_open 2\n"), std::string::npos);
  EXPECT_NE(t.find("vlic_errors_total{code=\"bad_json\"} 4\n"), std::string::npos);
  EXPECT_NE(t.find("vlic_render_ms_bucket{le=\"1\"} 1\n"), std::string::npos);
  EXPECT_NE(t.find("vlic_render_ms_bucket{le=\"5\"} 1\n"), std::string::npos);
  EXPECT_NE(t.find("vlic_render_ms_bucket{le=\"10\"} 2\n"), std::string::npos);
  EXPECT_NE(t.find("vlic_render_ms_bucket{le=\"5000\"} 2\n"), std::string::npos);
  EXPECT_NE(t.find("vlic_render_ms_bucket{le=\"+Inf\"} 3\n"), std::string::npos);
  EXPECT_NE(t.find("vlic_render_ms_count 3\n"), std::string::npos);
  EXPECT_NE(t.find("# TYPE vlic_encode_ms histogram\n"), std::string::npos);
  EXPECT_NE(t.find("# TYPE vlic_scene_gpu_bytes gauge\n"), std::string::npos);
  EXPECT_EQ(t.find("vlic_scene_gpu_bytes{"), std::string::npos);  // no scene on the GPU
  // Host and GPU memory, each scene by part, under its own name.
  const std::string w = server::to_prometheus(m, {{"cyl", {{"lic8", 4096}, {"field", 49152}}}},
                                              {{"cyl", {{"volume", 4096}, {"ray_pairs", 8192}}}, {"abc", {}}});
  EXPECT_NE(w.find("vlic_scene_host_bytes{scene=\"cyl\",part=\"field\"} 49152\n"), std::string::npos) << w;
  EXPECT_NE(w.find("vlic_scene_gpu_bytes{scene=\"cyl\",part=\"volume\"} 4096\n"), std::string::npos) << w;
  EXPECT_NE(w.find("vlic_scene_gpu_bytes{scene=\"cyl\",part=\"ray_pairs\"} 8192\n"), std::string::npos) << w;
  EXPECT_EQ(w.find("vlic_scene_gpu_bytes{scene=\"cyl\",part=\"lic8\"}"), std::string::npos) << w;
  EXPECT_EQ(w.find("scene=\"abc\""), std::string::npos) << w;
}

namespace {
// The IDAT data of a PNG (one chunk, as write_png makes it), or empty.
std::vector<std::uint8_t> idat_of(const std::vector<std::uint8_t>& png) {
  std::size_t at = 8;
  while (at + 12 <= png.size()) {
    const std::uint32_t len = (std::uint32_t(png[at]) << 24) | (png[at + 1] << 16) | (png[at + 2] << 8) | png[at + 3];
    if (std::string(png.begin() + at + 4, png.begin() + at + 8) == "IDAT") {
      return {png.begin() + at + 8, png.begin() + at + 8 + len};
    }
    at += 12 + len;
  }
  return {};
}
}  // namespace

TEST(Encode, ParallelPngStripsJoinIntoOneValidStream) {
  std::uint32_t seed = 12345;
  auto next = [&] { return seed = seed * 1664525u + 1013904223u; };
  for (const auto& [w, h, ch, strips] :
       {std::tuple{1, 1, 3, 4}, std::tuple{37, 11, 4, 4}, std::tuple{640, 400, 3, 4}, std::tuple{640, 400, 4, 7},
        std::tuple{1, 4096, 3, 64}, std::tuple{300, 77, 3, 1}}) {
    std::vector<std::uint8_t> px(std::size_t(w) * h * ch);
    // Smooth plus noise, as a LIC frame is: the "up" filter and the strips both matter.
    for (std::size_t i = 0; i < px.size(); ++i) px[i] = static_cast<std::uint8_t>((i / (w * ch)) + (next() >> 29));
    for (const int level : {0, 1, 6}) {
      const auto png = frame::write_png(px.data(), w, h, ch, level, strips);
      // zlib itself checks the joined stream's Adler-32 (libpng may not).
      const auto idat = idat_of(png);
      std::vector<std::uint8_t> raw(std::size_t(h) * (std::size_t(w) * ch + 1));
      uLongf raw_len = raw.size();
      ASSERT_EQ(uncompress(raw.data(), &raw_len, idat.data(), idat.size()), Z_OK)
          << w << "x" << h << " level " << level;
      ASSERT_EQ(raw_len, raw.size());
      // And the decoder gives back every byte.
      std::vector<unsigned char> buf(png.begin(), png.end());
      OIIO::Filesystem::IOMemReader mem(buf.data(), buf.size());
      OIIO::ImageSpec config;
      config.attribute("oiio:UnassociatedAlpha", 1);  // the bytes as stored, not premultiplied
      void* proxy = &mem;                             // with a config, the proxy goes in it
      config.attribute("oiio:ioproxy", OIIO::TypeDesc::PTR, &proxy);
      auto in = OIIO::ImageInput::open("x.png", &config);
      ASSERT_TRUE(in) << OIIO::geterror();
      ASSERT_EQ(in->spec().nchannels, ch);
      std::vector<std::uint8_t> back(px.size());
      ASSERT_TRUE(in->read_image(0, 0, 0, ch, OIIO::TypeDesc::UINT8, back.data()));
      ASSERT_EQ(back, px) << w << "x" << h << " ch " << ch << " strips " << strips << " level " << level;
    }
  }
  const std::uint8_t one[3] = {1, 2, 3};
  EXPECT_THROW((void)frame::write_png(one, 1, 1, 2), std::invalid_argument);
  EXPECT_THROW((void)frame::write_png(one, 0, 1, 3), std::invalid_argument);
}
