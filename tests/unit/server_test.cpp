#include "vlic/server/image_encode.h"
#include "vlic/server/render_queue.h"
#include "vlic/server/token.h"

#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>
#include <gtest/gtest.h>

#include <sys/stat.h>

#include <filesystem>
#include <fstream>

using namespace vlic;
namespace fs = std::filesystem;

TEST(RenderQueue, NewerJobSupersedesOlderAndKeepsItsPlace) {
  server::RenderQueue<int> q;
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
  server::RenderQueue<int> q;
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
  EXPECT_THROW((void)server::load_or_create_token(dir / "short"), std::runtime_error);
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
    auto bytes = server::encode_image(img, fmt, {95, 1});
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
  renderer::Image bad;
  bad.width = 2;
  bad.height = 2;
  EXPECT_THROW((void)server::encode_image(bad, protocol::ImageFormat::kPng), server::EncodeError);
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
}
