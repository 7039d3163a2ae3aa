#include "vlic/scene/bundle.h"
#include "vlic/scene/scene_desc.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

using namespace vlic;
namespace fs = std::filesystem;

namespace {

std::string error_of(const std::string& json) {
  try {
    (void)scene::parse_scene(json);
  } catch (const scene::SceneError& e) {
    return e.what();
  }
  return "";
}

fs::path temp_dir(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("vlic-scene-test-" + name + "-" +
                                                  std::to_string(::getpid()));
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

scene::SceneDesc tiny_scene() {
  scene::SceneDesc s = scene::parse_scene(R"({"name":"tiny","resolution":[12,10,8],
                                            "lic":{"length_voxels":3,"step_voxels":0.5}})");
  return s;
}

}  // namespace

TEST(SceneDesc, ParsesDefaultsAndValues) {
  const auto s = scene::parse_scene(R"({"name":"cavity","resolution":[64,32,16],
      "box":{"min":[0,0,0],"max":[2,1,1]},"lic":{"length_voxels":7.5},"noise":{"seed":9}})");
  EXPECT_EQ(s.name, "cavity");
  EXPECT_EQ(s.resolution, (flow::Dims{64, 32, 16}));
  EXPECT_FLOAT_EQ(s.lic.options.length_voxels, 7.5f);
  EXPECT_FLOAT_EQ(s.lic.options.step_voxels, 0.5f);
  EXPECT_EQ(s.noise.seed, 9u);
  const auto p = s.placement();
  EXPECT_DOUBLE_EQ(p.spacing.x, 2.0 / 64);
  EXPECT_DOUBLE_EQ(p.spacing.z, 1.0 / 16);
}

TEST(SceneDesc, ErrorsNameThePathAndReason) {
  EXPECT_EQ(error_of(R"({"name":"a","lic":{"step_voxels":0}})"),
            "lic.step_voxels: is 0, must be in (0, 4]");
  EXPECT_EQ(error_of(R"({"name":"a","resolution":[8,8,0]})"),
            "resolution[2]: is 0, must be in [1, 4096]");
  EXPECT_EQ(error_of(R"({"name":"a","resolution":[4096,4096,4096]})").substr(0, 11), "resolution:");
  EXPECT_EQ(error_of(R"({"name":"a","colour":1})"), "colour: unknown key");
  EXPECT_EQ(error_of(R"({"name":"../etc"})"), "name: must match [A-Za-z0-9_-]{1,64}");
  EXPECT_EQ(error_of(R"({"name":"a","field":{"name":"nope"}})").substr(0, 35),
            "field.name: unknown analytic field ");
  EXPECT_EQ(error_of(R"({"name":"a","view":{"eye":[1,2]}})"), "view.eye: must be an array of 3 numbers");
  EXPECT_NE(error_of("{not json").find("not valid JSON"), std::string::npos);
}

TEST(SceneDesc, BakeHashCoversBakeInputsOnly) {
  auto a = tiny_scene();
  auto b = a;
  b.view.eye = {9, 9, 9};
  b.view.fov_deg = 50;
  EXPECT_EQ(scene::bake_hash(a), scene::bake_hash(b));
  b = a;
  b.noise.seed = 2;
  EXPECT_NE(scene::bake_hash(a), scene::bake_hash(b));
  b = a;
  b.lic.options.length_voxels = 3.5f;
  EXPECT_NE(scene::bake_hash(a), scene::bake_hash(b));
  b = a;
  b.resolution.z = 9;
  EXPECT_NE(scene::bake_hash(a), scene::bake_hash(b));
}

TEST(Bundle, RoundTripsThroughOpenVdbAndManifest) {
  const fs::path dir = temp_dir("roundtrip");
  const auto s = tiny_scene();
  const scene::Bundle b = scene::bake(s);
  scene::write_bundle(b, dir / "tiny");
  const scene::Bundle r = scene::read_bundle(dir / "tiny");
  EXPECT_EQ(r.hash, b.hash);
  EXPECT_EQ(r.placement, b.placement);
  EXPECT_EQ(r.window, b.window);
  EXPECT_EQ(r.lic, b.lic);    // float values bit for bit
  EXPECT_EQ(r.lic8, b.lic8);
  EXPECT_EQ(r.histogram, b.histogram);
  // load_or_bake finds it in the cache the second time.
  bool baked = false;
  (void)scene::load_or_bake(s, dir / "cache", {}, &baked);
  EXPECT_TRUE(baked);
  const scene::Bundle again = scene::load_or_bake(s, dir / "cache", {}, &baked);
  EXPECT_FALSE(baked);
  EXPECT_EQ(again.lic8, b.lic8);
  fs::remove_all(dir);
}

TEST(Bundle, CorruptFilesGiveClearErrors) {
  const fs::path dir = temp_dir("corrupt");
  scene::write_bundle(scene::bake(tiny_scene()), dir / "b");
  auto expect_error = [&](const char* needle) {
    try {
      (void)scene::read_bundle(dir / "b");
      ADD_FAILURE() << "no error, expected one containing " << needle;
    } catch (const scene::SceneError& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  // A truncated VDB file.
  fs::resize_file(dir / "b" / "lic.vdb", 100);
  expect_error("lic.vdb");
  // Absurd dimensions are refused before anything is allocated.
  std::string manifest;
  {
    std::ifstream in(dir / "b" / "manifest.json");
    manifest.assign(std::istreambuf_iterator<char>(in), {});
  }
  const auto pos = manifest.find("\"dims\"");
  ASSERT_NE(pos, std::string::npos);
  const auto end = manifest.find(']', pos);
  std::ofstream(dir / "b" / "manifest.json")
      << manifest.substr(0, pos) << "\"dims\": [100000, 2, 2" << manifest.substr(end);
  expect_error("manifest.dims");
  std::ofstream(dir / "b" / "manifest.json") << "{ broken";
  expect_error("not valid JSON");
  fs::remove(dir / "b" / "manifest.json");
  expect_error("cannot read");
  fs::remove_all(dir);
}
