#include "vlic/protocol/codec.h"

#include <gtest/gtest.h>

#include <iterator>
#include <utility>

using namespace vlic::protocol;

namespace {

DecodeError error_of(std::string_view text, const Limits& lim = {}) {
  auto r = decode_request(text, lim);
  if (auto* e = std::get_if<DecodeError>(&r)) return *e;
  ADD_FAILURE() << "decoded without error: " << text;
  return {};
}

// Type T is named `name`, and a message of that type with no fields decodes to a T or is
// refused by T's own reader (the refusal's path starts with the name), never unknown_type.
template <class T>
void expect_type_named(const std::string& name) {
  EXPECT_EQ(request_type(T{}), name);
  const auto d = decode_request(R"({"v":1,"id":1,"type":")" + name + "\"}");
  if (const auto* e = std::get_if<DecodeError>(&d)) {
    EXPECT_NE(e->code, code::kUnknownType) << name;
    EXPECT_TRUE(e->message.starts_with(name + ".") || e->message.starts_with(name + ":")) << e->message;
  } else {
    EXPECT_TRUE(std::holds_alternative<T>(std::get<Request>(d).body)) << name;
  }
}

template <std::size_t... I>
void expect_types_named(const char* const (&names)[sizeof...(I)], std::index_sequence<I...>) {
  (expect_type_named<std::variant_alternative_t<I, RequestBody>>(names[I]), ...);
}

}  // namespace

TEST(Codec, RequestsRoundTrip) {
  const Request reqs[] = {
      {1, Hello{"00ff", "cli", 1}},
      {2, CameraCmd{Vec3{1, 2, 3}, Vec3{0.5, 0.5, 0.5}, Vec3{0, 0, 1}, 45.0}},
      {4, CameraCmd{Vec3{1, 2, 3}, std::nullopt, std::nullopt, std::nullopt}},
      {5, CameraCmd{std::nullopt, std::nullopt, std::nullopt, std::nullopt, true, 2.5}},
      {3, RenderCmd{320, 200, ImageFormat::kJpeg, 75}},
      {6, SceneInfoCmd{}},
      {7, RenderCmd{64, 48, ImageFormat::kPng, 90, RenderMethod::kRayCasting, 0.5}},
      {28, RenderCmd{640, 400, ImageFormat::kJpeg, 60, std::nullopt, std::nullopt, 4}},
      {29, RenderCmd{64, 48, ImageFormat::kPng, 90, std::nullopt, std::nullopt, 1, Vec3{1.0, 0.5, 0.0}}},
      {8, TransferFunctionCmd{std::string("semi-transparent"), {}, {}}},
      {9, TransferFunctionCmd{std::nullopt, {{0, {0, 0, 0}}, {255, {1, 0.5, 0.25}}}, {{10, 0}, {10, 0.5}, {200, 1}}}},
      {10, LutShiftCmd{-37}},
      {11, ClipPlaneCmd{{{Vec3{1, 0, 0}, 0.5}, {Vec3{0, -1, 2}, -1e3}}}},
      {12, ClipPlaneCmd{}},
      {13, VectorPlaneCmd{true, Vec3{0.5, 0.4, 0.3}, Vec3{0, 1, 0}, 2, 3, 0.5, 6.0, 0.25, 2.0}},
      {14, VectorPlaneCmd{false}},
      {15, VoiCmd{true, "speed", 0.25, 0.75}},
      {16, VoiCmd{false, "speed", 0.0, 1e300}},
      {17, FusionCmd{true, "speed", TransferFunctionCmd{std::string("opaque"), {}, {}}}},
      {18, FusionCmd{true, "speed", TransferFunctionCmd{std::nullopt, {{0, {1, 0, 0}}}, {{0, 0}, {255, 0.5}}}}},
      {19, FusionCmd{false, "speed", {}}},
      {20, SurfaceCmd{true, {0.2, 0.4, 0.6}}},
      {21, ClipGeometryCmd{true, ClipMethod::kStencil, false, 3, 2}},
      {22, ClipGeometryCmd{false}},
      {31, ClipGeometryCmd{true, ClipMethod::kStencil, true, 5, 1, true}},
      {40, ClipGeometryCmd{true, ClipMethod::kTexture, false, 0, 1, false, "ring"}},
      {41, MeshCmd{"casing", true, std::array<double, 3>{0.1, 0.2, 0.3}, 0.5}},
      {42, MeshCmd{"casing", false, std::nullopt, std::nullopt}},
      {23, AnimationCmd{AnimationMode::kClip, 7, false}},
      {24, AnimationCmd{AnimationMode::kLut, 0, true}},
      {25, AnimationCmd{AnimationMode::kOff, 0, false}},
      {33, AnimationCmd{AnimationMode::kArrows, 41, false, 12}},
      {34, AnimationCmd{AnimationMode::kSurfaces, 5, false}},
      {35, TimeGeometryCmd{}},
      {36, TimeGeometryCmd{true, false, {0, 4, 2}, 0, 1, false, std::array<double, 3>{0.1, 0.2, 0.3}, 0.5}},
      {37, TimeGeometryCmd{true, true, {}, 3, 2, false, std::nullopt, 1.0}},
      {38, TimeGeometryCmd{true, true, {}, 6, 1, true, std::nullopt, 0.25}},
      {39, TimeGeometryCmd{false}},
      {26, StatsCmd{}},
      {27, ByeCmd{}},
      {29, SceneListCmd{}},
      {30, LoadSceneCmd{"disk_2-B"}},
      {32,
       CameraCmd{std::nullopt, std::nullopt, Vec3{0, 0, 1}, std::nullopt, std::nullopt, std::nullopt, CameraFit::kBox}},
      {33, CameraCmd{std::nullopt, std::nullopt, std::nullopt, std::nullopt, std::nullopt, std::nullopt,
                     CameraFit::kScene}},
  };
  for (const auto& r : reqs) {
    auto d = decode_request(encode_request(r));
    ASSERT_TRUE(std::holds_alternative<Request>(d)) << std::get<DecodeError>(d).message;
    EXPECT_EQ(std::get<Request>(d), r);
  }
}

TEST(Codec, EveryRequestTypeHasItsReader) {
  // docs/protocol.md's names, in RequestBody's order.
  const char* const names[] = {"hello",      "camera",        "render",        "scene_info", "transfer_function",
                               "lut_shift",  "clip_plane",    "vector_plane",  "voi",        "fusion",
                               "surface",    "clip_geometry", "animation",     "stats",      "bye",
                               "scene_list", "load_scene",    "time_geometry", "mesh"};
  static_assert(std::size(names) == std::variant_size_v<RequestBody>);
  expect_types_named(names, std::make_index_sequence<std::size(names)>{});
}

TEST(Codec, UnknownTypeIsRefusedBeforeItsFields) {
  auto e = error_of(R"({"v":1,"id":9,"type":"teleport","zoom":2})");
  EXPECT_EQ(e.code, code::kUnknownType);
  EXPECT_EQ(e.message, R"(message.type: unknown message type "teleport")");
  EXPECT_EQ(e.id, 9);
  EXPECT_EQ(error_of(R"({"v":1,"id":9,"type":"Camera"})").code, code::kUnknownType);  // names are exact
  e = error_of(R"({"v":1,"id":9,"type":")" + std::string(100, 'x') + "\"}");
  EXPECT_EQ(e.message, "message.type: unknown message type \"" + std::string(64, 'x') + "\"");
}

TEST(Codec, RepliesRoundTrip) {
  const Reply reps[] = {
      {1, Welcome{1, "vlic-server", "cavity"}},
      {2, Ok{}},
      {std::nullopt, ErrorReply{"bad_json", "not valid JSON"}},
      {5, SceneInfo{"cavity", {128, 64, 32}, {0, 0, 0}, {0.25, 0.5, 1.0}, {"lic", "voi"}, 0, {3, 0, 7}}},
      {5, SceneInfo{"disk",
                    {4, 4, 4},
                    {0, 0, 0},
                    {1, 1, 1},
                    {"lic", "Temp", "speed"},
                    0,
                    {},
                    {ScalarInfo{"Temp", 293.5, 912.25, {7, 0, 3}}, ScalarInfo{"speed", 0, 2.5, {1, 2}}},
                    ScalarInfo{"Temp", 293.5, 912.25, {}}}},
      {6, Stats{12, 34567, 18.5, 1.25, 220, 0.75, 40, 269, 99, 3, 21.5}},
      {6, Stats{12, 34567, 18.5, 1.25, 220, 0.75, 40, 269, 99, 3, 21.5, {{"volume", 2097152}, {"ray_pairs", 4194304}}}},
      {7, Bye{"client"}},
      {8, SceneList{{{"cavity", true, true}, {"disk", false, false}}, "cavity"}},
      {8, SceneList{}},
      {9, Progress{"lic", 0.25}},
      {10, Ok{CameraState{{1, 2, 3}, {0.5, 0.5, 0.5}, {0, 0, 1}, 45, true, 2.5}}},
  };
  for (const auto& r : reps) {
    auto d = decode_reply(encode_reply(r));
    ASSERT_TRUE(std::holds_alternative<Reply>(d));
    EXPECT_EQ(std::get<Reply>(d), r);
  }
}

// A tests/fuzz/fuzz_request finding: the 64-byte cut of the client name could split a
// character, and encode_request then threw on the invalid UTF-8.
TEST(Codec, ClientNameIsCutAtACharacterBoundary) {
  const std::string name = std::string(63, 'a') + "\u00e9\u00e9";  // é is 2 bytes, at 63 and 65
  auto d = decode_request(R"({"v":1,"id":1,"type":"hello","token":"ab","client":")" + name + "\"}");
  ASSERT_TRUE(std::holds_alternative<Request>(d));
  const auto& req = std::get<Request>(d);
  EXPECT_EQ(std::get<Hello>(req.body).client, std::string(63, 'a'));
  auto again = decode_request(encode_request(req));
  ASSERT_TRUE(std::holds_alternative<Request>(again));
  EXPECT_EQ(std::get<Request>(again), req);
}

// A tests/fuzz/fuzz_reply finding: a count above INT_MAX was converted to int (undefined).
TEST(Codec, StatsCountsBeyondIntAreRefused) {
  auto d = decode_reply(R"({"v":1,"id":1,"type":"stats","last_frame":{"slices":1e10}})");
  ASSERT_TRUE(std::holds_alternative<DecodeError>(d));
  EXPECT_EQ(std::get<DecodeError>(d).message, "reply.last_frame.slices: out of range");
  auto ok = decode_reply(R"({"v":1,"id":1,"type":"stats","last_frame":{"clip_triangles":2147483647}})");
  ASSERT_TRUE(std::holds_alternative<Reply>(ok));
  EXPECT_EQ(std::get<Stats>(std::get<Reply>(ok).body).last_clip_triangles, 2147483647);
}

TEST(Codec, ClipGeometryJoin) {
  EXPECT_EQ(error_of(R"({"v":1,"id":3,"type":"clip_geometry","join":"sphere"})").message,
            R"(clip_geometry.join: must be "surfaces" or "box")");
  EXPECT_EQ(error_of(R"({"v":1,"id":3,"type":"clip_geometry","join":"box","width":2})").message,
            R"(clip_geometry.width: must be 1 with join "box" (one surface joined with the box))");
}

TEST(Codec, SceneNamesAreNeverPaths) {
  for (const char* bad : {"../etc/passwd", "a/b", "", "with space", "x.json"}) {
    const DecodeError e = error_of(std::string(R"({"v":1,"id":3,"type":"load_scene","name":")") + bad + "\"}");
    EXPECT_EQ(e.code, code::kBadMessage) << bad;
    EXPECT_EQ(e.message, "load_scene.name: must match [A-Za-z0-9_-]{1,64} (a scene name, never a path)") << bad;
  }
  EXPECT_EQ(error_of(R"({"v":1,"id":3,"type":"load_scene"})").message, "load_scene.name: missing");
  EXPECT_EQ(error_of(std::string(R"({"v":1,"id":3,"type":"load_scene","name":")") + std::string(65, 'a') + "\"}").code,
            code::kBadMessage);
  EXPECT_EQ(error_of(R"({"v":1,"id":3,"type":"scene_list","name":"x"})").message, "scene_list.name: unknown field");
  auto s = decode_reply(R"({"v":1,"id":3,"type":"scene_info","scalar":{"name":"T","min":"low","max":2}})");
  ASSERT_TRUE(std::holds_alternative<DecodeError>(s));
  EXPECT_EQ(std::get<DecodeError>(s).message, "reply.scalar: not an object of a name and numbers min and max");
  // A progress fraction outside [0, 1] is a broken server.
  auto d = decode_reply(R"({"v":1,"id":3,"type":"progress","stage":"lic","fraction":1.5})");
  ASSERT_TRUE(std::holds_alternative<DecodeError>(d));
  EXPECT_EQ(std::get<DecodeError>(d).message, "reply.fraction: out of range: 1.5 not in [0, 1]");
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

TEST(Codec, ViewMessagesAreValidatedWithPaths) {
  auto bad = [](std::string_view body, std::string_view path, const char* code = "bad_message") {
    const std::string text = std::string(R"({"v":1,"id":1,)") + std::string(body) + "}";
    const DecodeError e = error_of(text);
    EXPECT_EQ(e.code, code) << text;
    EXPECT_NE(e.message.find(path), std::string::npos) << e.message;
  };
  bad(R"("type":"transfer_function","preset":"glow")", "transfer_function.preset: must be");
  bad(R"("type":"transfer_function","preset":"opaque","alpha":[[0,1]])", "not both");
  bad(R"("type":"transfer_function","color":[[0,0,0,0]])", "both color and alpha");
  bad(R"("type":"transfer_function","color":[[0,0,0,0]],"alpha":[])", "transfer_function.alpha: needs 1 to 256");
  bad(R"("type":"transfer_function","color":[[0,0,0]],"alpha":[[0,1]])",
      "transfer_function.color[0]: not an array of 4");
  bad(R"("type":"transfer_function","color":[[0,0,0,2]],"alpha":[[0,1]])",
      "transfer_function.color[0][3]: out of range");
  bad(R"("type":"transfer_function","color":[[300,0,0,0]],"alpha":[[0,1]])",
      "transfer_function.color[0][0]: out of range");
  bad(R"("type":"transfer_function","color":[[0,0,0,0]],"alpha":[[50,1],[20,0]])",
      "transfer_function.alpha[1][0]: below the x");
  bad(R"("type":"transfer_function","color":[[0,0,0,0]],"alpha":[[0,"a"]])",
      "transfer_function.alpha[0][1]: not a number");
  std::string many = R"("type":"transfer_function","color":[[0,0,0,0]],"alpha":[)";
  for (int i = 0; i < 257; ++i) many += std::string(i ? "," : "") + "[0,0]";
  bad(many + "]", "needs 1 to 256 points, has 257", "too_large");
  bad(R"("type":"lut_shift")", "lut_shift.shift: missing");
  bad(R"("type":"lut_shift","shift":2.5)", "lut_shift.shift: not an integer");
  bad(R"("type":"lut_shift","shift":10000000)", "lut_shift.shift: out of range");
  bad(R"("type":"clip_plane")", "clip_plane.planes: missing");
  bad(R"("type":"clip_plane","planes":[{"normal":[0,0,0],"offset":1}])", "clip_plane.planes[0].normal: is zero");
  bad(R"("type":"clip_plane","planes":[{"normal":[1,0,0]}])", "clip_plane.planes[0].offset: missing");
  bad(R"("type":"clip_plane","planes":[{"normal":[1,0,0],"offset":0,"side":1}])",
      "clip_plane.planes[0].side: unknown field");
  bad(R"("type":"clip_plane","planes":[{},{},{},{},{},{},{}])", "7 planes, at most 6", "too_large");
  bad(R"("type":"render","method":"splat")", "render.method: must be");
  bad(R"("type":"render","reduction":9)", "render.reduction: out of range");
  bad(R"("type":"camera","projection":"fisheye")", "camera.projection: must be");
  bad(R"("type":"vector_plane","normal":[0,0,0])", "vector_plane.normal: is zero");
  bad(R"("type":"voi","min":1)", "voi: needs min and max");
  bad(R"("type":"surface","color":[0,2,0])", "surface.color[1]: not in [0, 1]");
  bad(R"("type":"clip_geometry","method":"scissor")", "clip_geometry.method: must be");
  bad(R"("type":"clip_geometry","keep":"both")", "clip_geometry.keep: must be");
  bad(R"("type":"clip_geometry","width":0)", "clip_geometry.width: out of range");
  bad(R"("type":"clip_geometry","volume":-1)", "clip_geometry.volume: out of range");
  bad(R"("type":"clip_geometry","mesh":"ring","volume":2)", "clip_geometry.volume: not with \"mesh\"");
  bad(R"("type":"clip_geometry","mesh":"ring","join":"box")", "clip_geometry.join: not with \"mesh\"");
  bad(R"("type":"clip_geometry","mesh":"")", "clip_geometry.mesh: must be a mesh's name");
  bad(R"("type":"mesh")", "mesh.name: missing");
  bad(R"("type":"mesh","name":"../x")", "mesh.name: a mesh's name must match");
  bad(R"("type":"mesh","name":"ring","opacity":0)", "mesh.opacity: must be in (0, 1]");
  bad(R"("type":"mesh","name":"ring","opacity":2)", "mesh.opacity: out of range");
  bad(R"("type":"mesh","name":"ring","color":[0,0,9])", "mesh.color[2]: not in [0, 1]");
  bad(R"("type":"mesh","name":"ring","file":"x.stl")", "mesh.file: unknown field");
  bad(R"("type":"time_geometry","show":"both")", "time_geometry.show: must be");
  bad(R"("type":"time_geometry","surfaces":[0,1025])", "time_geometry.surfaces[1]: not in [0, 1024]");
  bad(R"("type":"time_geometry","surfaces":[0,-1])", "time_geometry.surfaces[1]: not in [0, 1024]");
  bad(R"("type":"time_geometry","surfaces":[3,3])", "time_geometry.surfaces[1]: repeats surface 3");
  bad(R"("type":"time_geometry","surfaces":[1.5])", "time_geometry.surfaces[0]: not an integer");
  bad(R"("type":"time_geometry","surfaces":3)", "time_geometry.surfaces: not an array");
  bad(R"("type":"time_geometry","show":"volume","surfaces":[1])", "time_geometry.surfaces: only with show");
  bad(R"("type":"time_geometry","volume":2)", "time_geometry: volume, width and join need show");
  bad(R"("type":"time_geometry","show":"volume","join":"box","width":2)", "time_geometry.width: must be 1");
  bad(R"("type":"time_geometry","show":"volume","join":"cone")", "time_geometry.join: must be");
  bad(R"("type":"time_geometry","opacity":0)", "time_geometry.opacity: must be above 0");
  bad(R"("type":"time_geometry","opacity":1.5)", "time_geometry.opacity: out of range");
  bad(R"("type":"time_geometry","color":[0,0,-1])", "time_geometry.color[2]: not in [0, 1]");
  bad(R"("type":"time_geometry","shade":1)", "time_geometry.shade: unknown field");
  {
    std::string list = R"("type":"time_geometry","surfaces":[0)";
    for (int k = 1; k < 1026; ++k) {
      list += ',';
      list += std::to_string(k % 1025);
    }
    bad(list + "]", "1026 surfaces, at most 1025", "too_large");
  }
  bad(R"("type":"animation","frame":1)", "animation.mode: missing");
  bad(R"("type":"animation","mode":"loop")", "animation.mode: must be");
  bad(R"("type":"animation","mode":"lut","frame":1.5)", "animation.frame: not an integer");
  bad(R"("type":"animation","mode":"lut","style":"hue")", "animation.style: must be");
  bad(R"("type":"animation","mode":"lut","speed":2)", "animation.speed: unknown field");
  bad(R"("type":"animation","mode":"arrows","period":1)", "animation.period: out of range");
  bad(R"("type":"animation","mode":"arrows","period":1001)", "animation.period: out of range");
  bad(R"("type":"animation","mode":"arrows","period":8.5)", "animation.period: not an integer");
  bad(R"("type":"animation","mode":"lut","period":5)", "animation.period: only for mode \"arrows\"");
  bad(R"("type":"voi","min":2,"max":1)", "voi.max: is below min");
  bad(R"("type":"voi","min":0,"max":1,"limit":3)", "voi.limit: unknown field");
  bad(R"("type":"fusion","preset":"glow")", "fusion.preset: must be");
  bad(R"("type":"fusion","color":[[0,0,0,0]],"alpha":[[0,9]])", "fusion.alpha[0][1]: out of range");
  bad(R"("type":"vector_plane","stride":0)", "vector_plane.stride: out of range");
  bad(R"("type":"vector_plane","min_length":5,"max_length":2)", "vector_plane.max_length: is below min_length");
  bad(R"("type":"vector_plane","phase":1.5)", "vector_plane.phase: out of range");
  bad(R"("type":"vector_plane","attach":6)", "vector_plane.attach: out of range");
  bad(R"("type":"vector_plane","enabled":"yes")", "vector_plane.enabled: not true or false");
  bad(R"("type":"camera","ortho_height":0)", "camera.ortho_height: out of range");
  bad(R"("type":"render","spacing":0.01)", "render.spacing: out of range");
  bad(R"("type":"render","background":[0,0,1.5])", "render.background[2]: out of range: 1.5 not in [0, 1]");
  bad(R"("type":"render","background":[0,0])", "render.background: not an array of 3 numbers");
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
  FrameHeader still = h;
  still.still = true;
  auto ds = decode_frame(encode_frame(still, img));
  ASSERT_TRUE(std::holds_alternative<Frame>(ds));
  EXPECT_TRUE(std::get<Frame>(ds).header.still);

  auto bad = bytes;
  bad[0] = 0xff;
  bad[1] = 0xff;
  EXPECT_TRUE(std::holds_alternative<DecodeError>(decode_frame(bad)));
  bad = bytes;
  bad.pop_back();  // header's byte count no longer matches
  EXPECT_EQ(std::get<DecodeError>(decode_frame(bad)).message.substr(0, 12), "frame.bytes:");
  EXPECT_TRUE(std::holds_alternative<DecodeError>(decode_frame(std::vector<std::uint8_t>{1, 0})));
}

TEST(ViewFile, CarriesTransferFunctionShiftAndClipPlanes) {
  auto d = decode_view(R"({"transfer_function":{"preset":"opaque"},"lut_shift":{"shift":5},
                           "clip_plane":{"planes":[{"normal":[1,0,0],"offset":0.5}]},
                           "render":{"method":"raycast","spacing":0.5}})");
  ASSERT_TRUE(std::holds_alternative<ViewDoc>(d)) << std::get<DecodeError>(d).message;
  const ViewDoc& v = std::get<ViewDoc>(d);
  EXPECT_EQ(v.transfer_function->preset, "opaque");
  EXPECT_EQ(v.lut_shift->shift, 5);
  ASSERT_EQ(v.clip_plane->planes.size(), 1u);
  EXPECT_EQ(v.clip_plane->planes[0].offset, 0.5);
  EXPECT_EQ(v.render.method, RenderMethod::kRayCasting);
  auto e = decode_view(R"({"clip_plane":{"planes":[{"normal":[0,0,0],"offset":0}]}})");
  ASSERT_TRUE(std::holds_alternative<DecodeError>(e));
  EXPECT_NE(std::get<DecodeError>(e).message.find("clip_plane.planes[0].normal"), std::string::npos);
}

TEST(ViewFile, CarriesMeshesByName) {
  auto d = decode_view(R"({"meshes":{"ring":{"color":[1,0,0],"opacity":0.5},"casing":{"enabled":false}},
                           "clip_geometry":{"mesh":"ring","method":"stencil","keep":"outside"}})");
  ASSERT_TRUE(std::holds_alternative<ViewDoc>(d)) << std::get<DecodeError>(d).message;
  const ViewDoc& v = std::get<ViewDoc>(d);
  ASSERT_EQ(v.meshes.size(), 2u);
  // nlohmann's objects iterate by key.
  EXPECT_EQ(v.meshes[0], (MeshCmd{"casing", false, std::nullopt, std::nullopt}));
  EXPECT_EQ(v.meshes[1], (MeshCmd{"ring", true, std::array<double, 3>{1, 0, 0}, 0.5}));
  EXPECT_EQ(v.clip_geometry->mesh, "ring");
  auto e = std::get<DecodeError>(decode_view(R"({"meshes":{"ring":{"name":"other"}}})"));
  EXPECT_EQ(e.message, "view.meshes.ring.name: unknown field");
  e = std::get<DecodeError>(decode_view(R"({"meshes":{"ring":3}})"));
  EXPECT_EQ(e.message, "view.meshes.ring: not an object");
  e = std::get<DecodeError>(decode_view(R"({"meshes":{"a/b":{}}})"));
  EXPECT_EQ(e.message, "view.meshes.a/b: a mesh's name must match [A-Za-z0-9_-]{1,64}");
  e = std::get<DecodeError>(decode_view(R"({"meshes":{"ring":{"opacity":0}}})"));
  EXPECT_EQ(e.message, "view.meshes.ring.opacity: must be in (0, 1]");
  std::string nine = "{";
  for (int i = 0; i < 9; ++i) nine += std::string(i ? "," : "") + "\"m" + std::to_string(i) + "\":{}";
  e = std::get<DecodeError>(decode_view(R"({"meshes":)" + nine + "}}"));
  EXPECT_EQ(e.message, "view.meshes: more than 8 meshes");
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
  EXPECT_EQ(e.message,
            "view.lights: unknown field (camera, render, transfer_function, lut_shift, clip_plane, vector_plane, voi, "
            "fusion, surface, clip_geometry, animation, time_geometry, meshes)");
  EXPECT_TRUE(std::holds_alternative<ViewDoc>(decode_view("{}")));
}

TEST(ViewFile, EveryKeyIsReadIntoItsMember) {
  auto d = decode_view(R"({"camera":{"fov_deg":20},"render":{"width":8},"transfer_function":{"preset":"opaque"},
                           "lut_shift":{"shift":3},"clip_plane":{"planes":[]},"vector_plane":{"stride":2},
                           "voi":{"enabled":false},"fusion":{"enabled":false},"surface":{"enabled":false},
                           "clip_geometry":{"volume":2},"animation":{"mode":"off"},
                           "time_geometry":{"surfaces":[1]}})");
  ASSERT_TRUE(std::holds_alternative<ViewDoc>(d)) << std::get<DecodeError>(d).message;
  ViewDoc want;
  want.camera = CameraCmd{};
  want.camera->fov_deg = 20;
  want.render.width = 8;
  want.transfer_function = TransferFunctionCmd{std::string("opaque"), {}, {}};
  want.lut_shift = LutShiftCmd{3};
  want.clip_plane = ClipPlaneCmd{};
  want.vector_plane = VectorPlaneCmd{};
  want.vector_plane->stride = 2;
  want.voi = VoiCmd{false};
  want.fusion = FusionCmd{false};
  want.surface = SurfaceCmd{false};
  want.clip_geometry = ClipGeometryCmd{};
  want.clip_geometry->volume = 2;
  want.animation = AnimationCmd{AnimationMode::kOff};
  want.time_geometry = TimeGeometryCmd{};
  want.time_geometry->surfaces = {1};
  EXPECT_EQ(std::get<ViewDoc>(d), want);
}

// View files were once decoded as requests, with the envelope's fields set over the
// entry's: an entry's own v, id and type are passed over, and a refusal has no id.
TEST(ViewFile, EntriesPassOverEnvelopeFields) {
  auto d = decode_view(R"({"camera":{"v":2,"id":"x","type":"render","eye":[1,2,3]}})");
  ASSERT_TRUE(std::holds_alternative<ViewDoc>(d)) << std::get<DecodeError>(d).message;
  EXPECT_EQ(std::get<ViewDoc>(d).camera->eye, (Vec3{1, 2, 3}));
  auto e = std::get<DecodeError>(decode_view(R"({"render":{"id":3,"width":0}})"));
  EXPECT_EQ(e.message, "render.width: out of range: 0 not in [1, 4096]");
  EXPECT_FALSE(e.id.has_value());
  e = std::get<DecodeError>(decode_view(R"({"voi":[1]})"));
  EXPECT_EQ(e.code, code::kBadMessage);
  EXPECT_EQ(e.message, "view.voi: not an object");
}

// What a viewer needs of a scene: its first camera, its first table and the presets as
// points, so that an editor can start from them.
TEST(Codec, SceneInfoCarriesCameraAndTables) {
  SceneInfo si{"disk", {64, 64, 112}, {-10, -10, -5}, {0.3125, 0.3125, 0.125}, {"lic"}, 0, {1, 2, 3}};
  si.camera = CameraState{{34.3, -41.1, 15.5}, {0, 0, 0.08}, {0, 0, 1}, 30, false, 1};
  si.transfer_function =
      TransferFunctionCmd{std::nullopt, {{48, {0, 0, 0}}, {208, {1, 0.97, 0.9}}}, {{48, 0.2}, {208, 0.35}}};
  si.presets = {{"opaque", TransferFunctionCmd{std::nullopt, {{10, {0, 0, 0}}}, {{10, 0.25}, {90, 0.6}}}},
                {"semi-transparent", TransferFunctionCmd{std::nullopt, {{0, {1, 1, 1}}}, {{50, 0}, {255, 0.35}}}}};
  si.host_memory = {{"lic_float", 1u << 20}, {"lic8", 262144}, {"field", 3u << 20}};
  si.meshes = {{"casing", 5000, false, false, true, {0.8, 0.75, 0.7}, {-1, -2, -3}, {1, 2, 3}},
               {"ring", 2304, true, true, false, {0.85, 0.55, 0.3}, {0.1, 0.1, 0.3}, {0.9, 0.9, 0.7}}};
  const std::string text = encode_reply({5, si});
  EXPECT_NE(text.find(R"("camera":{"eye":[34.3,-41.1,15.5])"), std::string::npos) << text;
  EXPECT_NE(text.find(R"({"clip":true,"closed":true,"color":[0.85,0.55,0.3],"hi":[0.9,0.9,0.7],)"), std::string::npos)
      << text;
  EXPECT_NE(text.find(R"("host_memory":[{"bytes":1048576,"part":"lic_float"},{"bytes":262144,"part":"lic8"},)"),
            std::string::npos)
      << text;
  EXPECT_NE(text.find(R"("presets":{"opaque":{"alpha":[[10.0,0.25],[90.0,0.6]])"), std::string::npos) << text;
  auto d = decode_reply(text);
  ASSERT_TRUE(std::holds_alternative<Reply>(d)) << std::get<DecodeError>(d).message;
  EXPECT_EQ(std::get<SceneInfo>(std::get<Reply>(d).body), si);
}

TEST(Codec, CameraFitIsBoxOrScene) {
  const auto e = error_of(R"({"v":1,"id":3,"type":"camera","fit":"sphere"})");
  EXPECT_EQ(e.code, code::kBadMessage);
  EXPECT_EQ(e.message, R"(camera.fit: must be "box" or "scene")");
  EXPECT_EQ(error_of(R"({"v":1,"id":3,"type":"camera","fit":1})").code, code::kBadMessage);
}

// Issue 20: duplicate keys were accepted, the last one winning.
TEST(Codec, DuplicateKeysAreRefused) {
  const auto e = error_of(R"({"v":1,"id":3,"type":"camera","fov_deg":20,"fov_deg":40})");
  EXPECT_EQ(e.code, code::kBadMessage);
  EXPECT_EQ(e.message, R"(message: the key "fov_deg" appears twice in one object)");
  // In a nested object too; the same key in two objects is fine.
  EXPECT_EQ(error_of(R"({"v":1,"id":4,"type":"clip_plane","planes":[{"normal":[1,0,0],"offset":0,"offset":1}]})").code,
            code::kBadMessage);
  auto ok = decode_request(
      R"({"v":1,"id":5,"type":"clip_plane","planes":[{"normal":[1,0,0],"offset":0},{"normal":[0,1,0],"offset":1}]})");
  EXPECT_TRUE(std::holds_alternative<Request>(ok));
}
