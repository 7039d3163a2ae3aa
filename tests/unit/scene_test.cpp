#include "scene_error.h"
#include "vlic/flow/voi.h"
#include "vlic/scene/bundle.h"
#include "vlic/scene/field_source.h"
#include "vlic/scene/scene_desc.h"

#include <gtest/gtest.h>

#include <fcntl.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>

using namespace vlic;
namespace fs = std::filesystem;

namespace {

using test::scene_error_of;

fs::path temp_dir(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("vlic-scene-test-" + name + "-" + std::to_string(::getpid()));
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
  EXPECT_EQ(s.lic.options.deposit, flow::FastDeposit::kGradient);
  EXPECT_EQ(scene::parse_scene(R"({"name":"a","lic":{"method":"fast","deposit":"nearest"}})").lic.options.deposit,
            flow::FastDeposit::kNearest);
  const auto p = s.placement();
  EXPECT_DOUBLE_EQ(p.spacing.x, 2.0 / 64);
  EXPECT_DOUBLE_EQ(p.spacing.z, 1.0 / 16);
}

TEST(SceneDesc, ErrorsNameThePathAndReason) {
  EXPECT_EQ(scene_error_of(R"({"name":"a","lic":{"step_voxels":0}})"), "lic.step_voxels: is 0, must be in (0, 4]");
  EXPECT_EQ(scene_error_of(R"({"name":"a","resolution":[8,8,0]})"), "resolution[2]: is 0, must be in [1, 4096]");
  EXPECT_EQ(scene_error_of(R"({"name":"a","resolution":[4096,4096,4096]})").substr(0, 11), "resolution:");
  EXPECT_EQ(scene_error_of(R"({"name":"a","colour":1})"), "colour: unknown key");
  EXPECT_EQ(scene_error_of(R"({"name":"a","lic":{"deposit":"splat"}})"),
            "lic.deposit: must be \"gradient\" or \"nearest\"");
  EXPECT_EQ(scene_error_of(R"({"name":"../etc"})"), "name: must match [A-Za-z0-9_-]{1,64}");
  EXPECT_EQ(scene_error_of(R"({"name":"a","field":{"name":"nope"}})").substr(0, 35),
            "field.name: unknown analytic field ");
  EXPECT_EQ(scene_error_of(R"({"name":"a","view":{"eye":[1,2]}})"), "view.eye: must be an array of 3 numbers");
  EXPECT_EQ(scene_error_of(R"({"name":"a","view":{"preset":3}})"), "view.preset: must be a string");
  EXPECT_EQ(scene::parse_scene(R"({"name":"a","view":{"preset":"opaque"}})").view.preset, "opaque");
  EXPECT_EQ(scene::parse_scene(R"({"name":"a"})").view.preset, "");
  EXPECT_NE(scene_error_of("{not json").find("not valid JSON"), std::string::npos);
  EXPECT_EQ(scene_error_of(R"({"name":"a","field":{"scalar_grid":"T"}})"), "field.scalar_grid: only for kind \"vdb\"");
  EXPECT_EQ(scene_error_of(R"({"name":"a","field":{"kind":"vdb","file":"f","grid":"V","scalar_grid":"speed"}})"),
            "field.scalar_grid: must be a grid name of [A-Za-z0-9_-]{1,64} other than the volume names lic, voi, "
            "speed, subsets, arrival_time and surface");
}

TEST(SceneDesc, BakeHashCoversBakeInputsOnly) {
  auto a = tiny_scene();
  auto b = a;
  b.view.eye = {9, 9, 9};
  b.view.fov_deg = 50;
  b.view.preset = "semi-transparent";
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
  // FastLIC's deposit changes its bytes; the direct method has none.
  b = a;
  b.lic.method = "fast";
  auto c = b;
  c.lic.options.deposit = flow::FastDeposit::kNearest;
  EXPECT_NE(scene::bake_hash(b), scene::bake_hash(c));
  b.lic.method = c.lic.method = "direct";
  EXPECT_EQ(scene::bake_hash(b), scene::bake_hash(c));
}

TEST(Bake, SparseNoiseKeepsItsBackgroundAtTheBottomAndItsStreaksUnclipped) {
  // The shipped sparse scene at 48^3: its empty space is the window's floor (level 1) and
  // about one streak voxel in a thousand saturates. mean +- 2.5 sigma put the floor below
  // every value (no voxel at level 1) and flattened the brightest 2 to 5% at 255.
  // The repository's scenes/ folder, found from this file (CMake passes absolute paths).
  auto s =
      scene::load_scene_file(fs::path(__FILE__).parent_path().parent_path().parent_path() / "scenes" / "sparse.json");
  ASSERT_EQ(s.noise.kind, "sparse");
  s.resolution = {48, 48, 48};
  const scene::Bundle b = scene::bake(s);
  const auto& v = b.lic.values();
  const float lo = *std::min_element(v.begin(), v.end());
  EXPECT_EQ(b.window.lo, lo);
  std::uint64_t background = 0, above = 0;
  for (const float x : v) (x == lo ? background : above) += 1;
  EXPECT_GT(background, v.size() / 5);  // density 0.003: much of the volume is empty
  EXPECT_GE(b.histogram[1], background);
  EXPECT_LE(b.histogram[255], above / 500);
  EXPECT_GT(b.histogram[255], 0u);
  // The 254 levels are used: the streaks reach past level 200 in more than a few voxels.
  std::uint64_t bright = 0;
  for (int i = 200; i < 256; ++i) bright += b.histogram[static_cast<std::size_t>(i)];
  EXPECT_GT(bright, above / 1000);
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
  EXPECT_EQ(r.lic, b.lic);  // float values bit for bit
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

// Issue 20, defect 7: a kill -9 between writing a bundle and renaming it into place left a
// .tmp-PID folder that nothing removed, and a corrupt cached bundle was baked again with
// no word of why.
TEST(Bundle, OrphanedPartialsGoAndARebakeSaysWhy) {
  const fs::path dir = temp_dir("orphans");
  const fs::path cache = dir / "cache";
  // A process that has ended: its pid is free (and not reused this soon).
  const pid_t child = ::fork();
  if (child == 0) ::_exit(0);
  ASSERT_GT(child, 0);
  ::waitpid(child, nullptr, 0);
  const fs::path dead = cache / ("tiny-0123.tmp-" + std::to_string(child));
  const fs::path mine = cache / ("tiny-0123.tmp-" + std::to_string(::getpid()));
  const fs::path init = cache / "tiny-0123.tmp-1";  // pid 1 always runs
  const fs::path dead_old = cache / ("tiny-0123.old-" + std::to_string(child));
  for (const auto& p : {dead, mine, init, dead_old}) fs::create_directories(p / "inner");
  auto removed = scene::remove_orphaned_partials(cache);
  std::sort(removed.begin(), removed.end());
  ASSERT_EQ(removed.size(), 2u);
  EXPECT_EQ(removed[0], dead_old);
  EXPECT_EQ(removed[1], dead);
  EXPECT_FALSE(fs::exists(dead));
  EXPECT_TRUE(fs::exists(mine));
  EXPECT_TRUE(fs::exists(init));

  const auto s = tiny_scene();
  bool baked = false;
  std::string why;
  (void)scene::load_or_bake(s, cache, {}, &baked, nullptr, &why);
  EXPECT_TRUE(baked);
  EXPECT_EQ(why, "");  // nothing was there
  std::ofstream(scene::bundle_dir(cache, s) / "manifest.json") << "{ not json";
  (void)scene::load_or_bake(s, cache, {}, &baked, nullptr, &why);
  EXPECT_TRUE(baked);
  EXPECT_NE(why.find("manifest"), std::string::npos) << why;
  // The rebuilt bundle took the corrupt one's place: it loads, and nothing of the swap
  // (the new one's .tmp-, the old one's .old-) is left beside it.
  (void)scene::load_or_bake(s, cache, {}, &baked, nullptr, &why);
  EXPECT_FALSE(baked);
  for (const auto& e : fs::directory_iterator(cache)) {
    if (e.path() == mine || e.path() == init) continue;  // the partials made above
    const std::string n = e.path().filename().string();
    EXPECT_TRUE(n.find(".tmp-" + std::to_string(::getpid())) == std::string::npos &&
                n.find(".old-") == std::string::npos)
        << n;
  }
  fs::remove_all(dir);
}

// Issue 20: the parser accepts up to 2^31 voxels (24 GiB for the field alone); a bake that
// cannot fit is refused with its figure before anything is allocated.
TEST(Bake, MemoryIsEstimatedAndCheckedBeforeAnything) {
  auto s = tiny_scene();
  s.resolution = {1024, 1024, 1024};
  EXPECT_EQ(scene::bake_memory_bytes(s), (std::uint64_t{1} << 30) * 23);  // analytic field
  s.time_surfaces = scene::TimeSurfacesDesc{};
  EXPECT_EQ(scene::bake_memory_bytes(s), (std::uint64_t{1} << 30) * 31);
  try {
    scene::check_bake_memory(s, std::uint64_t{24} << 30);
    ADD_FAILURE() << "a 31 GiB bake passed in 24 GiB";
  } catch (const scene::SceneError& e) {
    EXPECT_NE(std::string(e.what()).find("1024x1024x1024 voxels needs about 31.0 GiB, more than the 24.0 GiB"),
              std::string::npos)
        << e.what();
  }
  EXPECT_NO_THROW(scene::check_bake_memory(s, std::uint64_t{32} << 30));
  EXPECT_GT(scene::available_memory_bytes(), 0u);  // Linux: /proc/meminfo
  // bake() itself refuses, at once, what this machine cannot hold (2^31 voxels: 46 GiB;
  // with time surfaces, which cannot go by slabs).
  auto huge = tiny_scene();
  huge.resolution = {2048, 2048, 512};
  huge.time_surfaces = scene::TimeSurfacesDesc{};
  if (scene::available_memory_bytes() >= scene::bake_memory_bytes(huge)) GTEST_SKIP() << "a machine that could bake it";
  EXPECT_THROW((void)scene::bake(huge), scene::SceneError);
}

// Issue 21, part 2: a bake by slabs holds a window of the field and the noise, and makes
// the whole bake's bytes: LIC floats, 8-bit LIC, window, histogram, mask and statistics.
// Both methods, white and sparse noise with gray levels, a speed VOI; slabs of 16 planes,
// then as many as a memory limit allows.
TEST(Bake, BySlabsMakesTheWholeBakesBytes) {
  const char* scenes[] = {
      R"({"name":"a","resolution":[24,20,56],"lic":{"length_voxels":4}})",
      R"({"name":"b","resolution":[24,20,56],"lic":{"method":"fast","length_voxels":4},
          "noise":{"kind":"sparse","density":0.05,"levels":16}})",
      // DP5(4)'s window is wider (its stages may lie 25 h away): more planes, so that a slab
      // holds less than the whole.
      R"({"name":"c","resolution":[16,12,120],"lic":{"length_voxels":4,"integrator":"dp54"},
          "voi":{"scalar":"speed","min":0.3,"max":10}})",
  };
  for (const char* text : scenes) {
    scene::SceneDesc s = scene::parse_scene(text);
    s.lic.options.block_voxels = 8;  // FastLIC's slabs start on its blocks: several here
    const scene::Bundle whole = scene::bake(s);
    ASSERT_EQ(whole.slab_planes, 0) << s.name;
    auto same = [&](const scene::Bundle& b) {
      EXPECT_EQ(std::memcmp(b.lic.data(), whole.lic.data(), whole.lic.size() * sizeof(float)), 0) << s.name;
      EXPECT_TRUE(b.lic8 == whole.lic8) << s.name;
      EXPECT_EQ(b.window.lo, whole.window.lo);
      EXPECT_EQ(b.window.hi, whole.window.hi);
      EXPECT_EQ(b.histogram, whole.histogram);
      EXPECT_EQ(b.mask, whole.mask) << s.name;
      EXPECT_EQ(b.lic_stats.streamlines, whole.lic_stats.streamlines);
      EXPECT_EQ(b.lic_stats.steps, whole.lic_stats.steps) << s.name;
      EXPECT_EQ(b.lic_stats.min_hits, whole.lic_stats.min_hits);
      EXPECT_DOUBLE_EQ(b.lic_stats.mean_hits, whole.lic_stats.mean_hits);
    };
    scene::BakeOptions opt;
    opt.slab_planes = 16;
    const scene::Bundle slabs = scene::bake(s, {}, nullptr, opt);
    EXPECT_EQ(slabs.slab_planes, 16);
    same(slabs);
    // A limit below the whole bake's estimate: the most planes that fit, the same bytes.
    opt = {};
    opt.memory_limit = scene::slab_bake_memory_bytes(s, 16);
    ASSERT_LT(opt.memory_limit, scene::bake_memory_bytes(s)) << s.name;
    const scene::Bundle limited = scene::bake(s, {}, nullptr, opt);
    EXPECT_GE(limited.slab_planes, 16) << s.name;
    EXPECT_LT(limited.slab_planes, s.resolution.z) << s.name;
    EXPECT_LE(scene::slab_bake_memory_bytes(s, limited.slab_planes), opt.memory_limit);
    same(limited);
  }
  // Refused before it starts, with the figure it would need.
  scene::SceneDesc s = scene::parse_scene(scenes[0]);
  scene::BakeOptions opt;
  opt.memory_limit = scene::slab_bake_memory_bytes(s, 1) - 1;
  try {
    (void)scene::bake(s, {}, nullptr, opt);
    ADD_FAILURE() << "a bake over its limit even by slabs ran";
  } catch (const scene::SceneError& e) {
    EXPECT_NE(std::string(e.what()).find("24x20x56 voxels needs about 0.3 MiB even by slabs of 1 plane, more than the "
                                         "0.3 MiB of its memory limit"),
              std::string::npos)
        << e.what();
  }
  s.time_surfaces = scene::TimeSurfacesDesc{};
  opt.memory_limit = scene::bake_memory_bytes(s) - 1;
  try {
    (void)scene::bake(s, {}, nullptr, opt);
    ADD_FAILURE() << "a bake with time surfaces over its limit ran";
  } catch (const scene::SceneError& e) {
    EXPECT_NE(std::string(e.what()).find("cannot go by slabs (time surfaces need the whole field)"), std::string::npos)
        << e.what();
  }
  // Nor when slabs are asked for: a bundle without its time data would be cached.
  opt = {};
  opt.slab_planes = 16;
  try {
    (void)scene::bake(s, {}, nullptr, opt);
    ADD_FAILURE() << "a bake with time surfaces went by slabs";
  } catch (const scene::SceneError& e) {
    EXPECT_NE(std::string(e.what()).find("cannot bake by slabs (time surfaces need the whole field)"),
              std::string::npos)
        << e.what();
  }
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

// ---- VDB field input ------------------------------------------------------------------

#include <openvdb/openvdb.h>

namespace {

// Writes a Vec3s grid "V" of nx*ny*nz voxels with an anisotropic transform, the value
// v(i,j,k) from `fn`, and a float grid "mask".
template <class Fn>
void write_field_vdb(const fs::path& file, int nx, int ny, int nz, Fn fn, bool with_mask = true) {
  openvdb::initialize();
  auto g = openvdb::Vec3SGrid::create(openvdb::Vec3s(0.0f));
  g->setName("V");
  auto m = openvdb::FloatGrid::create(0.0f);
  m->setName("mask");
  auto xf = std::make_shared<openvdb::math::Transform>(std::make_shared<openvdb::math::ScaleTranslateMap>(
      openvdb::Vec3d(0.5, 0.25, 2.0), openvdb::Vec3d(10.0, 20.0, 30.0)));
  g->setTransform(xf);
  m->setTransform(xf->copy());
  auto a = g->getAccessor();
  auto b = m->getAccessor();
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i) {
        const openvdb::Coord c(i, j, k);
        a.setValueOn(c, fn(i, j, k));
        b.setValueOn(c, (i == 0 && j == 0) ? 0.0f : 1.0f);
      }
  openvdb::GridPtrVec grids{g};
  if (with_mask) grids.push_back(m);
  openvdb::io::File(file.string()).write(grids);
}

std::string bake_error(const std::string& json, const fs::path& dir) {
  try {
    (void)scene::bake(scene::parse_scene(json, "test", dir));
  } catch (const scene::SceneError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

// Issue 20, defect 3: listing scenes or loading one read a 2 GiB field file whole at every
// request. The digest is kept per version of the file (device, inode, size, mtime).
TEST(VdbField, BakeHashReadsAFieldFileOncePerVersion) {
  const fs::path dir = temp_dir("vdbdigest");
  write_field_vdb(dir / "f.vdb", 12, 10, 6, [](int, int, int) { return openvdb::Vec3s(1.0f, 0.5f, 0.0f); });
  const auto s = scene::parse_scene(
      R"({"name":"v","field":{"kind":"vdb","file":"f.vdb","grid":"V"},"resolution":[12,10,6]})", "test", dir);
  const scene::FieldDigestStats before = scene::field_digest_stats();
  const std::string h1 = scene::bake_hash(s);
  const std::string h2 = scene::bake_hash(s);
  const std::string h3 = scene::bake_hash(s);
  scene::FieldDigestStats now = scene::field_digest_stats();
  EXPECT_EQ(h1, h2);
  EXPECT_EQ(h1, h3);
  EXPECT_EQ(now.reads - before.reads, 1u);
  EXPECT_EQ(now.hits - before.hits, 2u);
  // Another field in the file (a new version: size or time differ) is read and hashed anew.
  write_field_vdb(dir / "f.vdb", 12, 10, 6, [](int, int, int) { return openvdb::Vec3s(0.0f, 1.0f, 0.0f); });
  struct timespec times[2] = {{0, UTIME_OMIT}, {2000000000, 123456789}};  // a distinct mtime
  ASSERT_EQ(::utimensat(AT_FDCWD, (dir / "f.vdb").c_str(), times, 0), 0);
  const std::string h4 = scene::bake_hash(s);
  now = scene::field_digest_stats();
  EXPECT_NE(h4, h1);
  EXPECT_EQ(now.reads - before.reads, 2u);
  // The same scene through another parse (the server parses per request) hits the cache.
  const auto again = scene::parse_scene(
      R"({"name":"w","field":{"kind":"vdb","file":"f.vdb","grid":"V"},"resolution":[12,10,6]})", "test", dir);
  EXPECT_EQ(scene::bake_hash(again), h4);
  EXPECT_EQ(scene::field_digest_stats().reads - before.reads, 2u);
}

TEST(VdbField, ResamplesWithItsTransformAndMasks) {
  const fs::path dir = temp_dir("vdbfield");
  write_field_vdb(dir / "f.vdb", 12, 10, 6, [](int, int, int) { return openvdb::Vec3s(1.0f, 0.5f, 0.0f); });
  const auto s = scene::parse_scene(
      R"({"name":"v","field":{"kind":"vdb","file":"f.vdb","grid":"V","voi_grid":"mask"},
          "resolution":[12,10,6],"lic":{"length_voxels":3}})",
      "test", dir);
  const scene::Bundle b = scene::bake(s);
  // The box is the grid's voxel-edge box through its anisotropic transform.
  EXPECT_NEAR(b.placement.origin.x, 10.0 - 0.25, 1e-9);
  EXPECT_NEAR(b.placement.origin.y, 20.0 - 0.125, 1e-9);
  EXPECT_NEAR(b.placement.origin.z, 30.0 - 1.0, 1e-9);
  EXPECT_NEAR(b.placement.spacing.x, 0.5, 1e-9);
  EXPECT_NEAR(b.placement.spacing.z, 2.0, 1e-9);
  ASSERT_TRUE(b.mask.has_value());
  EXPECT_EQ(b.mask->at(0, 0, 3), 0);  // the mask grid's 0 column
  EXPECT_EQ(b.mask->at(5, 5, 3), 1);
  EXPECT_EQ(b.lic8.at(0, 0, 3), 0);  // outside the VOI: 8-bit 0
  EXPECT_GE(b.lic8.at(5, 5, 3), 1);
  fs::remove_all(dir);
}

TEST(VdbField, VoiFromARangeOfAScalarGridBesideTheField) {
  const fs::path dir = temp_dir("voiscalar");
  write_field_vdb(dir / "f.vdb", 12, 10, 6, [](int, int, int) { return openvdb::Vec3s(1.0f, 0.5f, 0.0f); });
  // The file's "mask" grid is 0 on the column i = j = 0 and 1 elsewhere: keep [0.5, 2].
  const auto s = scene::parse_scene(
      R"({"name":"v","field":{"kind":"vdb","file":"f.vdb","grid":"V"},"voi":{"scalar":"mask","min":0.5,"max":2},
          "resolution":[12,10,6],"lic":{"length_voxels":3}})",
      "test", dir);
  const scene::Bundle b = scene::bake(s);
  ASSERT_TRUE(b.mask.has_value());
  EXPECT_EQ(b.mask->at(0, 0, 2), 0);
  EXPECT_EQ(b.mask->at(3, 4, 2), 1);
  EXPECT_EQ(flow::mask_count(*b.mask), std::size_t(12 * 10 * 6 - 6));
  const std::string e = bake_error(
      R"({"name":"v","field":{"kind":"vdb","file":"f.vdb","grid":"V"},"voi":{"scalar":"pressure"},"resolution":[12,10,6]})",
      dir);
  EXPECT_NE(e.find("no grid named \"pressure\" (voi.scalar"), std::string::npos) << e;
  fs::remove_all(dir);
}

TEST(VdbField, ScalarGridIsResampledBesideTheFieldAndNotBaked) {
  const fs::path dir = temp_dir("scalargrid");
  write_field_vdb(dir / "f.vdb", 12, 10, 6, [](int, int, int) { return openvdb::Vec3s(1.0f, 0.5f, 0.0f); });
  const std::string with = R"({"name":"v","field":{"kind":"vdb","file":"f.vdb","grid":"V","scalar_grid":"mask"},
                               "resolution":[12,10,6]})";
  const auto s = scene::parse_scene(with, "test", dir);
  EXPECT_EQ(s.field.scalar_grids, std::vector<std::string>{"mask"});
  const scene::FieldSource src = scene::load_field(s);
  ASSERT_EQ(src.scalars.size(), 1u);
  EXPECT_EQ(src.scalars[0].first, "mask");
  EXPECT_FALSE(src.voi_scalar.has_value());
  EXPECT_FALSE(src.mask.has_value() && flow::mask_count(*src.mask) != src.mask->size());  // no VOI from it
  // The dense grid matches the file's voxels one to one here: the values come through.
  EXPECT_FLOAT_EQ(src.scalars[0].second.at(0, 0, 3), 0.0f);
  EXPECT_FLOAT_EQ(src.scalars[0].second.at(5, 5, 3), 1.0f);
  // With a sink each grid goes there as it is resampled, and none is kept.
  std::vector<std::string> sunk;
  const scene::FieldSource streamed = scene::load_field(s, true, [&](const std::string& name, flow::ScalarVolume&& v) {
    sunk.push_back(name);
    EXPECT_FLOAT_EQ(v.at(5, 5, 3), 1.0f);
  });
  EXPECT_EQ(sunk, std::vector<std::string>{"mask"});
  EXPECT_TRUE(streamed.scalars.empty());
  // The list form, and what it refuses.
  const auto listed = scene::parse_scene(
      R"({"name":"v","field":{"kind":"vdb","file":"f.vdb","grid":"V","scalar_grids":["mask","T2"]}})", "test", dir);
  EXPECT_EQ(listed.field.scalar_grids, (std::vector<std::string>{"mask", "T2"}));
  auto parse_error = [&](const std::string& field) {
    try {
      (void)scene::parse_scene(R"({"name":"v","field":{"kind":"vdb","file":"f.vdb","grid":"V",)" + field + "}}", "test",
                               dir);
    } catch (const scene::SceneError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(parse_error(R"("scalar_grids":["a","a"])").find("field.scalar_grids[1]: \"a\" is named twice"),
            std::string::npos);
  EXPECT_NE(parse_error(R"("scalar_grids":["a","b","c","d","e","f","g","h"])").find("at most 7 grid names"),
            std::string::npos);
  EXPECT_NE(parse_error(R"("scalar_grid":"a","scalar_grids":["b"])").find("not both"), std::string::npos);
  EXPECT_NE(parse_error(R"("scalar_grids":["speed"])").find("field.scalar_grids[0]: must be a grid name"),
            std::string::npos);
  EXPECT_NE(parse_error(R"("scalar_grids":"a")").find("must be an array"), std::string::npos);
  // Shown beside the LIC, not baked into it: the same bake hash as without it.
  const auto without = scene::parse_scene(
      R"({"name":"v","field":{"kind":"vdb","file":"f.vdb","grid":"V"},"resolution":[12,10,6]})", "test", dir);
  EXPECT_EQ(scene::bake_hash(s), scene::bake_hash(without));
  // A grid that is not there, or not float, says so.
  const auto missing = scene::parse_scene(
      R"({"name":"v","field":{"kind":"vdb","file":"f.vdb","grid":"V","scalar_grid":"Temp"},"resolution":[12,10,6]})",
      "test", dir);
  auto load_error = [](const scene::SceneDesc& d) {
    try {
      (void)scene::load_field(d);
    } catch (const scene::SceneError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(load_error(missing).find("no grid named \"Temp\" (scalar_grid"), std::string::npos) << load_error(missing);
  // The bake, which does not resample it, still refuses a wrong name (before caching a bundle).
  const std::string e = bake_error(
      R"({"name":"v","field":{"kind":"vdb","file":"f.vdb","grid":"V","scalar_grid":"Temp"},"resolution":[12,10,6]})",
      dir);
  EXPECT_NE(e.find("no grid named \"Temp\" (scalar_grid"), std::string::npos) << e;
  const auto vector = scene::parse_scene(
      R"({"name":"v","field":{"kind":"vdb","file":"f.vdb","grid":"V","scalar_grid":"V"},"resolution":[12,10,6]})",
      "test", dir);
  EXPECT_NE(load_error(vector).find("scalar_grid grid \"V\" is vec3s, expected float"), std::string::npos)
      << load_error(vector);
  fs::remove_all(dir);
}

TEST(VdbField, FillValuesBecomeAMaskedRegionNotStreaks) {
  // GrADS-style undefined value: a block of voxels holds -2.56e33.
  const fs::path dir = temp_dir("fill");
  const float fill = -2.56e33f;
  write_field_vdb(
      dir / "f.vdb", 16, 16, 4,
      [&](int i, int j, int) {
        return (i >= 6 && i < 10 && j >= 6 && j < 10) ? openvdb::Vec3s(fill, fill, 0.0f) : openvdb::Vec3s(1, 0.2f, 0);
      },
      false);
  const auto s = scene::parse_scene(
      R"({"name":"f","field":{"kind":"vdb","file":"f.vdb","grid":"V","undefined_value":-2.56e33},
          "resolution":[16,16,4],"lic":{"length_voxels":4}})",
      "test", dir);
  const scene::Bundle b = scene::bake(s);
  ASSERT_TRUE(b.mask.has_value());
  EXPECT_EQ(b.mask->at(7, 7, 1), 0);
  EXPECT_EQ(b.mask->at(2, 2, 1), 1);
  for (float v : b.lic.values()) ASSERT_TRUE(std::isfinite(v) && v >= 0.0f && v <= 1.0f) << v;
  fs::remove_all(dir);
}

// Issue 19, defect 3: resample_scalar blended a fill value such as -2.56e33 into the
// neighbouring voxels, so the aux volume's range spanned it and squeezed every real value
// into one byte. A scalar grid's undefined values are now NaN, as the vector field's are
// masked; the VOI drops them and the range is that of the real values.
TEST(VdbField, ScalarGridsTreatFillValuesAsUndefined) {
  const fs::path dir = temp_dir("scalarfill");
  const float fill = -2.56e33f;
  write_field_vdb(
      dir / "f.vdb", 16, 16, 4, [](int, int, int) { return openvdb::Vec3s(1, 0.2f, 0); }, false);
  {
    // The file again, with a float grid T = 10 + i holding the fill in a block.
    openvdb::io::File in((dir / "f.vdb").string());
    in.open();
    openvdb::GridPtrVec grids = *in.getGrids();
    in.close();
    auto t = openvdb::FloatGrid::create(0.0f);
    t->setName("T");
    t->setTransform(grids[0]->transform().copy());
    auto a = t->getAccessor();
    for (int k = 0; k < 4; ++k)
      for (int j = 0; j < 16; ++j)
        for (int i = 0; i < 16; ++i) {
          a.setValueOn(openvdb::Coord(i, j, k), (i >= 6 && i < 10 && j >= 6 && j < 10) ? fill : 10.0f + float(i));
        }
    grids.push_back(t);
    openvdb::io::File((dir / "f.vdb").string()).write(grids);
  }
  const auto s = scene::parse_scene(
      R"({"name":"f","field":{"kind":"vdb","file":"f.vdb","grid":"V","scalar_grid":"T","undefined_value":-2.56e33},
          "voi":{"scalar":"T","min":0,"max":100},"resolution":[16,16,4]})",
      "test", dir);
  const scene::FieldSource src = scene::load_field(s);
  ASSERT_EQ(src.scalars.size(), 1u);
  ASSERT_TRUE(src.voi_scalar.has_value());
  for (const auto* v : {&src.scalars[0].second, &*src.voi_scalar}) {
    EXPECT_TRUE(std::isnan(v->at(7, 7, 1)));
    EXPECT_FLOAT_EQ(v->at(2, 2, 1), 12.0f);
    EXPECT_FLOAT_EQ(v->at(13, 12, 2), 23.0f);
    float lo = 1e30f, hi = -1e30f;
    int undefined = 0;
    for (const float x : v->values()) {
      if (std::isnan(x)) {
        ++undefined;
        continue;
      }
      lo = std::min(lo, x);
      hi = std::max(hi, x);
    }
    EXPECT_GE(lo, 10.0f);  // the fill reached no real value
    EXPECT_LE(hi, 25.0f);
    // The block, and at most a ring around it (a neighbour whose interpolation touches it).
    EXPECT_GE(undefined, 4 * 4 * 4);
    EXPECT_LE(undefined, 6 * 6 * 4);
  }
  fs::remove_all(dir);
}

TEST(VdbField, BadFilesGiveClearErrorsQuickly) {
  const fs::path dir = temp_dir("badvdb");
  write_field_vdb(dir / "f.vdb", 8, 8, 8, [](int, int, int) { return openvdb::Vec3s(1, 0, 0); });
  auto scene_for = [](const char* file, const char* grid) {
    return std::string(R"({"name":"b","field":{"kind":"vdb","file":")") + file + R"(","grid":")" + grid +
           R"("},"resolution":[8,8,8]})";
  };
  EXPECT_NE(bake_error(scene_for("missing.vdb", "V"), dir).find("missing.vdb"), std::string::npos);
  std::string e = bake_error(scene_for("f.vdb", "U"), dir);
  EXPECT_NE(e.find("no grid named \"U\" (grids: V, mask)"), std::string::npos) << e;
  e = bake_error(scene_for("f.vdb", "mask"), dir);
  EXPECT_NE(e.find("expected vec3s or vec3d"), std::string::npos) << e;
  fs::copy_file(dir / "f.vdb", dir / "t.vdb");
  fs::resize_file(dir / "t.vdb", fs::file_size(dir / "t.vdb") / 2);
  e = bake_error(scene_for("t.vdb", "V"), dir);
  EXPECT_NE(e.find("truncated or corrupt"), std::string::npos) << e;
  std::ofstream(dir / "junk.vdb") << "this is not a vdb file at all";
  e = bake_error(scene_for("junk.vdb", "V"), dir);
  EXPECT_NE(e.find("junk.vdb"), std::string::npos) << e;
  // A file past the limit (sparse: no disk taken) is refused by the bake hash before it
  // reads a byte, with the limit the load itself applies.
  std::ofstream(dir / "huge.vdb") << "x";
  fs::resize_file(dir / "huge.vdb", scene::kMaxFieldFileBytes + 1);
  const auto huge = scene::parse_scene(scene_for("huge.vdb", "V"), "test", dir);
  const scene::FieldDigestStats before = scene::field_digest_stats();
  try {
    (void)scene::bake_hash(huge);
    ADD_FAILURE() << "a field file past the limit was hashed";
  } catch (const scene::SceneError& err) {
    EXPECT_NE(std::string(err.what()).find("is larger than 2 GiB"), std::string::npos) << err.what();
  }
  EXPECT_EQ(scene::field_digest_stats().reads, before.reads);
  e = bake_error(scene_for("huge.vdb", "V"), dir);
  EXPECT_NE(e.find("huge.vdb"), std::string::npos) << e;
  fs::remove_all(dir);
}
