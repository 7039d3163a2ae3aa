#include "vlic/protocol/codec.h"

#include <gtest/gtest.h>

using namespace vlic::protocol;

namespace {

DecodeError error_of(std::string_view text, const Limits& lim = {}) {
  auto r = decode_request(text, lim);
  if (auto* e = std::get_if<DecodeError>(&r)) return *e;
  ADD_FAILURE() << "decoded without error: " << text;
  return {};
}

}  // namespace

TEST(Codec, RequestsRoundTrip) {
  const Request reqs[] = {
      {1, Hello{"00ff", "cli", 1}},
      {2, CameraCmd{Vec3{1, 2, 3}, Vec3{0.5, 0.5, 0.5}, Vec3{0, 0, 1}, 45.0}},
      {4, CameraCmd{Vec3{1, 2, 3}, std::nullopt, std::nullopt, std::nullopt}},
      {3, RenderCmd{320, 200, ImageFormat::kJpeg, 75}},
      {6, SceneInfoCmd{}},
  };
  for (const auto& r : reqs) {
    auto d = decode_request(encode_request(r));
    ASSERT_TRUE(std::holds_alternative<Request>(d)) << std::get<DecodeError>(d).message;
    EXPECT_EQ(std::get<Request>(d), r);
  }
}

TEST(Codec, RepliesRoundTrip) {
  const Reply reps[] = {
      {1, Welcome{1, "vlic-server", "cavity"}},
      {2, Ok{}},
      {std::nullopt, ErrorReply{"bad_json", "not valid JSON"}},
      {5, SceneInfo{"cavity", {128, 64, 32}, {0, 0, 0}, {0.25, 0.5, 1.0}, {"lic", "voi"}, 0, {3, 0, 7}}},
  };
  for (const auto& r : reps) {
    auto d = decode_reply(encode_reply(r));
    ASSERT_TRUE(std::holds_alternative<Reply>(d));
    EXPECT_EQ(std::get<Reply>(d), r);
  }
}

TEST(Codec, DefaultsFillMissingFields) {
  auto d = decode_request(R"({"v":1,"id":7,"type":"render"})");
  ASSERT_TRUE(std::holds_alternative<Request>(d));
  EXPECT_EQ(std::get<RenderCmd>(std::get<Request>(d).body), RenderCmd{});
}

TEST(Codec, EveryErrorCodeWithPathAndReason) {
  auto e = error_of(R"({"v":1,"id":4,"type":"camera","eye":[0,0,1e999]})");
  // nlohmann refuses the overflowing literal itself.
  EXPECT_EQ(e.code, code::kBadJson);

  e = error_of(R"({"v":1,"id":4,"type":"camera","eye":[0,0,"x"]})");
  EXPECT_EQ(e.code, code::kBadMessage);
  EXPECT_EQ(e.message, "camera.eye[2]: not a number");
  EXPECT_EQ(e.id, 4);

  e = error_of(R"({"v":1,"id":5,"type":"camera","eye":[0,0]})");
  EXPECT_EQ(e.message, "camera.eye: not an array of 3 numbers");

  e = error_of(R"({"v":1,"id":6,"type":"render","width":0})");
  EXPECT_EQ(e.code, code::kBadMessage);
  EXPECT_EQ(e.message, "render.width: out of range: 0 not in [1, 4096]");
  e = error_of(R"({"v":1,"id":6,"type":"render","height":100000})");
  EXPECT_EQ(e.message, "render.height: out of range: 100000 not in [1, 4096]");
  e = error_of(R"({"v":1,"id":6,"type":"render","format":"gif"})");
  EXPECT_EQ(e.message, "render.format: must be \"png\" or \"jpeg\"");

  e = error_of(R"({"v":1,"id":8,"type":"camera","zoom":2})");
  EXPECT_EQ(e.message, "camera.zoom: unknown field");

  e = error_of(R"({"v":1,"id":9,"type":"teleport"})");
  EXPECT_EQ(e.code, code::kUnknownType);
  EXPECT_EQ(e.id, 9);

  e = error_of(R"({"v":2,"id":10,"type":"hello","token":"x"})");
  EXPECT_EQ(e.code, code::kUnsupportedVersion);
  e = error_of(R"({"v":1,"id":10,"type":"hello","token":"x","protocol":3})");
  EXPECT_EQ(e.code, code::kUnsupportedVersion);

  e = error_of(R"({"v":1,"type":"render"})");
  EXPECT_EQ(e.message, "message.id: missing");
  EXPECT_FALSE(e.id.has_value());

  e = error_of(R"([1,2])");
  EXPECT_EQ(e.code, code::kBadMessage);
  e = error_of("{\"v\":1,");
  EXPECT_EQ(e.code, code::kBadJson);
  e = error_of(R"({"v":1,"id":-3,"type":"ok"})");
  EXPECT_EQ(e.message, "message.id: out of range: -3 not in [0, 9007199254740992]");
}

TEST(Codec, LimitsBeforeParsing) {
  Limits lim;
  lim.max_message_bytes = 100;
  auto e = error_of(std::string(200, ' '), lim);
  EXPECT_EQ(e.code, code::kTooLarge);
  lim = {};
  lim.max_depth = 4;
  e = error_of(R"({"v":1,"id":1,"type":"camera","eye":[[[[1]]]]})", lim);
  EXPECT_EQ(e.code, code::kTooDeep);
  EXPECT_EQ(json_depth(R"({"a":"[[[[{{"})"), 1);  // brackets inside strings do not count
  EXPECT_EQ(json_depth(R"({"a":"\"[[["})"), 1);
  lim = {};
  lim.max_string_bytes = 8;
  e = error_of(R"({"v":1,"id":1,"type":"hello","token":"0123456789"})", lim);
  EXPECT_EQ(e.code, code::kTooLarge);
  EXPECT_EQ(e.message, "hello.token: longer than 8 bytes");
}

TEST(Frame, EncodeDecode) {
  const std::vector<std::uint8_t> img = {1, 2, 3, 250};
  FrameHeader h{12, 3, ImageFormat::kPng, 640, 400, 1.5, 0.25};
  const auto bytes = encode_frame(h, img);
  // 4-byte little-endian length of the JSON header comes first.
  const std::uint32_t n = bytes[0] | bytes[1] << 8 | bytes[2] << 16 | bytes[3] << 24;
  EXPECT_EQ(bytes.size(), 4 + n + img.size());
  EXPECT_EQ(bytes[4], '{');
  auto d = decode_frame(bytes);
  ASSERT_TRUE(std::holds_alternative<Frame>(d));
  const Frame& f = std::get<Frame>(d);
  EXPECT_EQ(f.header, h);
  EXPECT_EQ(std::vector<std::uint8_t>(f.image.begin(), f.image.end()), img);

  auto bad = bytes;
  bad[0] = 0xff;
  bad[1] = 0xff;
  EXPECT_TRUE(std::holds_alternative<DecodeError>(decode_frame(bad)));
  bad = bytes;
  bad.pop_back();  // header's byte count no longer matches
  EXPECT_EQ(std::get<DecodeError>(decode_frame(bad)).message.substr(0, 12), "frame.bytes:");
  EXPECT_TRUE(std::holds_alternative<DecodeError>(decode_frame(std::vector<std::uint8_t>{1, 0})));
}

TEST(ViewFile, DecodesWithTheMessagesRules) {
  auto d = decode_view(R"({"camera":{"eye":[1,2,3],"up":[0,0,1]},"render":{"width":320,"height":200}})");
  ASSERT_TRUE(std::holds_alternative<ViewDoc>(d));
  const ViewDoc& v = std::get<ViewDoc>(d);
  ASSERT_TRUE(v.camera.has_value());
  EXPECT_EQ(v.camera->eye, (Vec3{1, 2, 3}));
  EXPECT_FALSE(v.camera->target.has_value());  // absent: the scene's view fills it in
  EXPECT_EQ(v.render.width, 320);
  auto e = std::get<DecodeError>(decode_view(R"({"camera":{"eye":[0,0,"x"]}})"));
  EXPECT_EQ(e.message, "camera.eye[2]: not a number");
  e = std::get<DecodeError>(decode_view(R"({"render":{"width":0}})"));
  EXPECT_EQ(e.message, "render.width: out of range: 0 not in [1, 4096]");
  e = std::get<DecodeError>(decode_view(R"({"lights":{}})"));
  EXPECT_EQ(e.message, "view.lights: unknown field (camera, render)");
  EXPECT_TRUE(std::holds_alternative<ViewDoc>(decode_view("{}")));
}
