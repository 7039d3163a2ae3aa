// Time surfaces in scenes and bundles: the "time_surfaces" section of a scene file, the
// bake stage, the bundle's time files, and the simplified clip volumes (paper §6, §7).
#include "scene_error.h"
#include "vlic/scene/bundle.h"
#include "vlic/scene/internal/time_data.h"
#include "vlic/scene/scene_desc.h"
#include "vlic/scene/time_volume.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <set>
#include <string>
#include <utility>
#include <vector>

using namespace vlic;
namespace fs = std::filesystem;

namespace {

// The repository's scenes/ folder, found from this file (CMake passes absolute paths).
fs::path scenes_dir() {
  return fs::path(__FILE__).parent_path().parent_path().parent_path() / "scenes";
}

using test::scene_error_of;

// A scene with a time_surfaces section whose inside is `ts` (JSON object members).
std::string with_ts(const std::string& ts) {
  return R"({"name":"a","time_surfaces":{)" + ts + "}}";
}

// `seed` with the default rest.
std::string with_seed(const std::string& seed) {
  return with_ts(R"("seed":{)" + seed + "}");
}

fs::path temp_dir(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("vlic-time-scene-test-" + name + "-" + std::to_string(::getpid()));
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

std::string read_all(const fs::path& f) {
  std::ifstream in(f, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void write_all(const fs::path& f, const std::string& s) {
  std::ofstream out(f, std::ios::binary | std::ios::trunc);
  out.write(s.data(), static_cast<std::streamsize>(s.size()));
}

template <class T>
void poke(std::string& s, std::size_t offset, T v) {
  std::memcpy(s.data() + offset, &v, sizeof v);
}

// Uniform flow +x at unit speed on 32^3 of the unit cube, a rectangle seed across it at
// x = 0.2: the surfaces are the planes x = 0.2 + k dt, exactly (RK4 on a constant field).
scene::SceneDesc uniform_scene(int n = 32) {
  return scene::parse_scene(R"({"name":"uniform-ts","resolution":[)" + std::to_string(n) + "," + std::to_string(n) +
                            "," + std::to_string(n) + R"(],
      "field":{"kind":"analytic","name":"uniform"},
      "lic":{"length_voxels":2,"step_voxels":0.5},
      "time_surfaces":{"seed":{"shape":"rectangle","centre":[0.2,0.5,0.5],"normal":[1,0,0],
                               "u_axis":[0,1,0],"extent":[0.8,0.8],"resolution":[8,8]},
                       "dt":0.05,"steps":8,"substeps":2,"bits":3}})");
}

// Time data of a fine flat seed in uniform flow, without a bake.
scene::TimeData uniform_time_data(int resolution, double simplify) {
  flow::SeedShape seed;
  seed.centre = {0.2, 0.5, 0.5};
  seed.extent = {0.8, 0.8};
  seed.resolution = {resolution, resolution};
  flow::TimeSurfaceOptions opt;
  opt.dt = 0.05;
  opt.steps = 8;
  opt.substeps = 1;
  opt.max_edge = 0.5;  // nothing stretches in uniform flow
  const flow::VelocityField v = [](const glm::dvec3&) { return glm::dvec3(1.0, 0.0, 0.0); };
  scene::TimeData t;
  t.surfaces = flow::advect_time_surfaces(flow::seed_mesh(seed), v, flow::Box{}, opt);
  t.simplify = simplify;
  return t;
}

// One bake of the uniform scene, shared by the tests that only read it (bakes cost), with
// both subset forms compared.
const scene::Bundle& uniform_bundle() {
  static const scene::Bundle b = scene::bake(uniform_scene(), {}, nullptr, {.compare_subsets = true});
  return b;
}

}  // namespace

// ---- Parsing -------------------------------------------------------------------------

TEST(TimeSceneDesc, AbsentSectionMeansNoTimeSurfaces) {
  EXPECT_FALSE(scene::parse_scene(R"({"name":"a"})").time_surfaces.has_value());
  EXPECT_FALSE(scene::load_scene_file(scenes_dir() / "cavity.json").time_surfaces.has_value());
}

TEST(TimeSceneDesc, Defaults) {
  const auto s = scene::parse_scene(with_seed(R"("shape":"auto")"));
  ASSERT_TRUE(s.time_surfaces);
  const scene::TimeSurfacesDesc& t = *s.time_surfaces;
  EXPECT_TRUE(t.seed_auto);
  EXPECT_EQ(t.seed_point, glm::dvec3(0.5));
  EXPECT_EQ(t.seed_resolution, 16);
  EXPECT_EQ(t.options.dt, 0.05);
  EXPECT_EQ(t.options.steps, 16);
  EXPECT_EQ(t.options.substeps, 4);
  EXPECT_EQ(t.options.max_edge, 0.0);  // auto: 4 voxels of the smallest spacing, at bake
  EXPECT_EQ(t.bits, 3);
  EXPECT_FALSE(t.lagrangian_subsets);
  EXPECT_EQ(t.simplify, 0.002);
}

// Equality compares the seed and the options too (it was defaulted but deleted, since
// neither had an operator==): the same text parses equal, any one change differs.
TEST(TimeSceneDesc, EqualityComparesTheSeedAndTheOptions) {
  const std::string seed = R"("seed":{"shape":"rectangle","centre":[0.1,0.2,0.3],"normal":[0,0,1]},)";
  const auto parsed = [&](const std::string& rest) { return *scene::parse_scene(with_ts(seed + rest)).time_surfaces; };
  const scene::TimeSurfacesDesc a = parsed(R"("dt":0.1)");
  EXPECT_TRUE(a == parsed(R"("dt":0.1)"));
  EXPECT_FALSE(a == parsed(R"("dt":0.2)"));
  EXPECT_FALSE(a == parsed(R"("dt":0.1,"substeps":2)"));
  scene::TimeSurfacesDesc b = a;
  b.seed.centre.z = 0.31;
  EXPECT_FALSE(a == b);
  b = a;
  b.seed.resolution.y += 1;
  EXPECT_FALSE(a == b);
  b = a;
  b.options.stall_fraction = 0.5;
  EXPECT_FALSE(a == b);
}

TEST(TimeSceneDesc, ParsesEveryShapeAndOption) {
  const auto r = scene::parse_scene(with_ts(R"("seed":{"shape":"rectangle","centre":[0.1,0.2,0.3],
      "normal":[0,0,2],"u_axis":[3,0,0],"extent":[0.5,0.25],"resolution":[4,5]},
      "dt":0.1,"steps":254,"substeps":1024,"max_edge":0.02,"bits":5,"subsets":"lagrangian","simplify":0.1)"));
  const scene::TimeSurfacesDesc& t = *r.time_surfaces;
  EXPECT_FALSE(t.seed_auto);
  EXPECT_EQ(t.seed.kind, flow::SeedShape::Kind::kRectangle);
  EXPECT_EQ(t.seed.centre, glm::dvec3(0.1, 0.2, 0.3));
  EXPECT_EQ(t.seed.normal, glm::dvec3(0, 0, 1));  // normalised
  EXPECT_EQ(t.seed.u_axis, glm::dvec3(1, 0, 0));
  EXPECT_EQ(t.seed.extent, glm::dvec2(0.5, 0.25));
  EXPECT_EQ(t.seed.resolution, glm::ivec2(4, 5));
  EXPECT_EQ(t.options.dt, 0.1);
  EXPECT_EQ(t.options.steps, 254);
  EXPECT_EQ(t.options.substeps, 1024);
  EXPECT_EQ(t.options.max_edge, 0.02);
  EXPECT_EQ(t.bits, 5);
  EXPECT_TRUE(t.lagrangian_subsets);
  EXPECT_EQ(t.simplify, 0.1);

  const auto s =
      scene::parse_scene(with_seed(R"("shape":"sphere","centre":[0.4,0.5,0.6],"radius":0.2,"subdivisions":6)"));
  EXPECT_EQ(s.time_surfaces->seed.kind, flow::SeedShape::Kind::kSphere);
  EXPECT_EQ(s.time_surfaces->seed.centre, glm::dvec3(0.4, 0.5, 0.6));
  EXPECT_EQ(s.time_surfaces->seed.radius, 0.2);
  EXPECT_EQ(s.time_surfaces->seed.subdivisions, 6);

  const auto bx = scene::parse_scene(with_seed(
      R"("shape":"box","centre":[0.4,0.5,0.6],"size":[0.1,0.2,0.3],"normal":[0,1,0],"u_axis":[0,0,1],"resolution":3)"));
  const flow::SeedShape& bs = bx.time_surfaces->seed;
  EXPECT_EQ(bs.kind, flow::SeedShape::Kind::kBox);
  EXPECT_TRUE(bs.closed());
  EXPECT_EQ(bs.size, glm::dvec3(0.1, 0.2, 0.3));
  EXPECT_EQ(bs.normal, glm::dvec3(0, 1, 0));
  EXPECT_EQ(bs.resolution.x, 3);
  const auto bd = scene::parse_scene(with_seed(R"("shape":"box")"));
  EXPECT_EQ(bd.time_surfaces->seed.normal, glm::dvec3(0, 0, 1));  // axis-aligned by default
  EXPECT_EQ(bd.time_surfaces->seed.resolution.x, 8);

  const auto a = scene::parse_scene(with_seed(R"("shape":"auto","point":[0.3,0.4,0.5],"resolution":1024)"));
  EXPECT_EQ(a.time_surfaces->seed_point, glm::dvec3(0.3, 0.4, 0.5));
  EXPECT_EQ(a.time_surfaces->seed_resolution, 1024);
  EXPECT_FALSE(
      scene::parse_scene(with_ts(R"("seed":{"shape":"auto"},"subsets":"eulerian")")).time_surfaces->lagrangian_subsets);
}

TEST(TimeSceneDesc, ErrorsNameThePathAndReason) {
  const std::string a = R"("seed":{"shape":"auto"},)";
  const std::vector<std::pair<std::string, std::string>> cases = {
      {R"({"name":"a","time_surfaces":3})", "time_surfaces: must be an object"},
      {with_ts(R"("colour":1)"), "time_surfaces.colour: unknown key"},
      {with_ts(R"("dt":0.1)"), "time_surfaces.seed: missing"},
      {with_ts(R"("seed":[1])"), "time_surfaces.seed: must be an object"},
      {with_seed(R"("centre":[0,0,0])"), "time_surfaces.seed.shape: missing"},
      {with_seed(R"("shape":1)"), "time_surfaces.seed.shape: must be a string"},
      {with_seed(R"("shape":"cube")"), R"(time_surfaces.seed.shape: must be "rectangle", "sphere", "box" or "auto")"},
      {with_seed(R"("shape":"box","radius":0.2)"), "time_surfaces.seed.radius: unknown key"},
      {with_seed(R"("shape":"box","size":[0.1,0,0.1])"), "time_surfaces.seed.size[1]: is 0, must be > 0"},
      {with_seed(R"("shape":"box","size":[0.1,0.1])"), "time_surfaces.seed.size: must be an array of 3 numbers"},
      {with_seed(R"("shape":"box","resolution":257)"), "time_surfaces.seed.resolution: is 257, must be in [1, 256]"},
      {with_seed(R"("shape":"box","normal":[0,0,2],"u_axis":[0,0,1])"),
       "time_surfaces.seed.u_axis: must not be parallel to normal"},
      // Keys of another shape.
      {with_seed(R"("shape":"rectangle","radius":1)"), "time_surfaces.seed.radius: unknown key"},
      {with_seed(R"("shape":"sphere","normal":[1,0,0])"), "time_surfaces.seed.normal: unknown key"},
      {with_seed(R"("shape":"auto","extent":[1,1])"), "time_surfaces.seed.extent: unknown key"},
      // Rectangle.
      {with_seed(R"("shape":"rectangle","centre":[0,0])"), "time_surfaces.seed.centre: must be an array of 3 numbers"},
      {with_seed(R"("shape":"rectangle","centre":[0,"x",0])"), "time_surfaces.seed.centre[1]: must be a number"},
      {with_seed(R"("shape":"rectangle","normal":[0,0,0])"), "time_surfaces.seed.normal: must not be the zero vector"},
      {with_seed(R"("shape":"rectangle","u_axis":[0,0,0])"), "time_surfaces.seed.u_axis: must not be the zero vector"},
      {with_seed(R"("shape":"rectangle","normal":[0,1,0])"),
       "time_surfaces.seed.u_axis: must not be parallel to normal"},
      {with_seed(R"("shape":"rectangle","extent":[1])"), "time_surfaces.seed.extent: must be an array of 2 numbers"},
      {with_seed(R"("shape":"rectangle","extent":[1,0])"), "time_surfaces.seed.extent[1]: is 0, must be > 0"},
      {with_seed(R"("shape":"rectangle","extent":[-1,1])"), "time_surfaces.seed.extent[0]: is -1, must be > 0"},
      {with_seed(R"("shape":"rectangle","resolution":4)"),
       "time_surfaces.seed.resolution: must be an array of 2 integers"},
      {with_seed(R"("shape":"rectangle","resolution":[0,4])"),
       "time_surfaces.seed.resolution[0]: is 0, must be in [1, 1024]"},
      {with_seed(R"("shape":"rectangle","resolution":[4,1025])"),
       "time_surfaces.seed.resolution[1]: is 1025, must be in [1, 1024]"},
      {with_seed(R"("shape":"rectangle","resolution":[4,2.5])"),
       "time_surfaces.seed.resolution[1]: must be an integer"},
      // Sphere.
      {with_seed(R"("shape":"sphere","radius":0)"), "time_surfaces.seed.radius: is 0, must be > 0"},
      {with_seed(R"("shape":"sphere","radius":"big")"), "time_surfaces.seed.radius: must be a number"},
      {with_seed(R"("shape":"sphere","subdivisions":7)"), "time_surfaces.seed.subdivisions: is 7, must be in [0, 6]"},
      {with_seed(R"("shape":"sphere","subdivisions":-1)"), "time_surfaces.seed.subdivisions: is -1, must be in [0, 6]"},
      // Auto.
      {with_seed(R"("shape":"auto","point":1)"), "time_surfaces.seed.point: must be an array of 3 numbers"},
      {with_seed(R"("shape":"auto","resolution":0)"), "time_surfaces.seed.resolution: is 0, must be in [1, 1024]"},
      {with_seed(R"("shape":"auto","resolution":[4,4])"), "time_surfaces.seed.resolution: must be an integer"},
      // Options.
      {with_ts(a + R"("dt":0)"), "time_surfaces.dt: is 0, must be > 0"},
      {with_ts(a + R"("dt":-0.5)"), "time_surfaces.dt: is -0.5, must be > 0"},
      {with_ts(a + R"("dt":"0.1")"), "time_surfaces.dt: must be a number"},
      {with_ts(a + R"("steps":0)"), "time_surfaces.steps: is 0, must be in [1, 254]"},
      {with_ts(a + R"("steps":255)"), "time_surfaces.steps: is 255, must be in [1, 254]"},
      {with_ts(a + R"("steps":1.5)"), "time_surfaces.steps: must be an integer"},
      {with_ts(a + R"("substeps":0)"), "time_surfaces.substeps: is 0, must be in [1, 1024]"},
      {with_ts(a + R"("substeps":1025)"), "time_surfaces.substeps: is 1025, must be in [1, 1024]"},
      {with_ts(a + R"("max_edge":0)"), "time_surfaces.max_edge: is 0, must be > 0"},
      {with_ts(a + R"("max_edge":-1)"), "time_surfaces.max_edge: is -1, must be > 0"},
      {with_ts(a + R"("bits":0)"), "time_surfaces.bits: is 0, must be in [1, 5]"},
      {with_ts(a + R"("bits":6)"), "time_surfaces.bits: is 6, must be in [1, 5]"},
      {with_ts(a + R"("subsets":"both")"), R"(time_surfaces.subsets: must be "eulerian" or "lagrangian")"},
      {with_ts(a + R"("subsets":1)"), "time_surfaces.subsets: must be a string"},
      {with_ts(a + R"("simplify":-0.001)"), "time_surfaces.simplify: is -0.001, must be in [0, 0.1]"},
      {with_ts(a + R"("simplify":0.2)"), "time_surfaces.simplify: is 0.2, must be in [0, 0.1]"},
  };
  for (const auto& [json, message] : cases) EXPECT_EQ(scene_error_of(json), message) << json;
  // Numbers JSON cannot hold are a SceneError too, from the JSON reader.
  EXPECT_EQ(scene_error_of(with_ts(a + R"("dt":1e999)")).rfind("scene: not valid JSON: ", 0), 0u);
}

TEST(TimeSceneDesc, HashUnchangedWithoutTheSectionAndChangedByEveryField) {
  // Literals from bake_hash() as it was before time surfaces existed (same kBakeFormat):
  // a scene without the section keeps its cache. Bumping kBakeFormat changes them.
  const auto tiny =
      scene::parse_scene(R"({"name":"tiny","resolution":[12,10,8],"lic":{"length_voxels":3,"step_voxels":0.5}})");
  EXPECT_EQ(scene::bake_hash(tiny), "91eeaa0c874f516f");
  EXPECT_EQ(scene::bake_hash(scene::load_scene_file(scenes_dir() / "cavity.json")), "ff8cf374737f4aa0");
  // And a scene with the section, pinned as it is now: its bundles in users' caches stay
  // valid while this holds (a change to the bake's output must bump kBakeFormat and this).
  EXPECT_EQ(scene::bake_hash(scene::load_scene_file(scenes_dir() / "cavity-animated.json")), "84cb4bc39b19ce88");

  const std::string base = R"("seed":{"shape":"rectangle","centre":[0.2,0.5,0.5],"normal":[1,0,0],
      "u_axis":[0,1,0],"extent":[0.8,0.8],"resolution":[8,8]},"dt":0.05,"steps":8)";
  const std::string h0 = scene::bake_hash(scene::parse_scene(with_ts(base)));
  EXPECT_NE(h0, scene::bake_hash(scene::parse_scene(R"({"name":"a"})")));
  EXPECT_EQ(h0, scene::bake_hash(scene::parse_scene(with_ts(base))));
  // A view change keeps it.
  EXPECT_EQ(
      h0, scene::bake_hash(scene::parse_scene(R"({"name":"a","view":{"fov_deg":40},"time_surfaces":{)" + base + "}}")));
  const std::vector<std::string> variants = {
      R"("seed":{"shape":"rectangle","centre":[0.3,0.5,0.5],"normal":[1,0,0],"u_axis":[0,1,0],"extent":[0.8,0.8],"resolution":[8,8]},"dt":0.05,"steps":8)",
      R"("seed":{"shape":"rectangle","centre":[0.2,0.5,0.5],"normal":[1,1,0],"u_axis":[0,0,1],"extent":[0.8,0.8],"resolution":[8,8]},"dt":0.05,"steps":8)",
      R"("seed":{"shape":"rectangle","centre":[0.2,0.5,0.5],"normal":[1,0,0],"u_axis":[0,1,0],"extent":[0.8,0.7],"resolution":[8,8]},"dt":0.05,"steps":8)",
      R"("seed":{"shape":"rectangle","centre":[0.2,0.5,0.5],"normal":[1,0,0],"u_axis":[0,1,0],"extent":[0.8,0.8],"resolution":[8,9]},"dt":0.05,"steps":8)",
      R"("seed":{"shape":"sphere"},"dt":0.05,"steps":8)",
      R"("seed":{"shape":"sphere","radius":0.2},"dt":0.05,"steps":8)",
      R"("seed":{"shape":"box"},"dt":0.05,"steps":8)",
      R"("seed":{"shape":"box","size":[0.2,0.2,0.3]},"dt":0.05,"steps":8)",
      R"("seed":{"shape":"box","resolution":4},"dt":0.05,"steps":8)",
      R"("seed":{"shape":"auto"},"dt":0.05,"steps":8)",
      R"("seed":{"shape":"auto","point":[0.5,0.5,0.4]},"dt":0.05,"steps":8)",
      base + R"(,"dt":0.06)",
      base + R"(,"steps":9)",
      base + R"(,"substeps":5)",
      base + R"(,"max_edge":0.1)",
      base + R"(,"bits":4)",
      base + R"(,"subsets":"lagrangian")",
      base + R"(,"simplify":0.01)",
  };
  for (const auto& v : variants) {
    // JSON objects keep the last of repeated keys (nlohmann): base + override works.
    EXPECT_NE(h0, scene::bake_hash(scene::parse_scene(with_ts(v)))) << v;
  }
}

// "priority" (paper §6: the user sets which volume wins where they overlap): a rule, or
// volumes first and then a rule; only for Lagrangian subsets, each volume in range once.
TEST(TimeSceneDesc, PriorityParsesForLagrangianSubsetsOnly) {
  const std::string base = R"("seed":{"shape":"auto"},"steps":8,"subsets":"lagrangian")";
  const auto priority = [&](const std::string& p) {
    return scene::parse_scene(with_ts(base + R"(,"priority":)" + p)).time_surfaces->priority;
  };
  EXPECT_EQ(scene::parse_scene(with_ts(base)).time_surfaces->priority, flow::SubsetPriority{});
  EXPECT_EQ(priority(R"("earliest")"), flow::SubsetPriority{});
  EXPECT_EQ(priority(R"("latest")").rule, flow::SubsetPriority::Rule::kLatest);
  const flow::SubsetPriority p = priority(R"({"first":[5,0,7],"then":"latest"})");
  EXPECT_EQ(p.first, (std::vector<int>{5, 0, 7}));
  EXPECT_EQ(p.rule, flow::SubsetPriority::Rule::kLatest);
  EXPECT_EQ(priority(R"({"first":[2]})").rule, flow::SubsetPriority::Rule::kEarliest);

  const std::vector<std::pair<std::string, std::string>> cases = {
      {with_ts(R"("seed":{"shape":"auto"},"priority":"latest")"),
       "time_surfaces.priority: only with \"subsets\": \"lagrangian\" (Eulerian subsets cannot overlap: one arrival "
       "time per voxel)"},
      {with_ts(base + R"(,"priority":"first")"), "time_surfaces.priority: must be \"earliest\" or \"latest\""},
      {with_ts(base + R"(,"priority":3)"),
       "time_surfaces.priority: must be \"earliest\", \"latest\" or an object {\"first\": [...], \"then\": ...}"},
      {with_ts(base + R"(,"priority":{"then":"last"})"),
       "time_surfaces.priority.then: must be \"earliest\" or \"latest\""},
      {with_ts(base + R"(,"priority":{"order":[1]})"), "time_surfaces.priority.order: unknown key"},
      {with_ts(base + R"(,"priority":{"first":1})"),
       "time_surfaces.priority.first: must be an array of volume indices"},
      {with_ts(base + R"(,"priority":{"first":[8]})"), "time_surfaces.priority.first[0]: is 8, must be in [0, 7]"},
      {with_ts(base + R"(,"priority":{"first":[1,-1]})"), "time_surfaces.priority.first[1]: is -1, must be in [0, 7]"},
      {with_ts(base + R"(,"priority":{"first":[3,4,3]})"), "time_surfaces.priority.first[2]: volume 3 listed twice"},
      {with_ts(base + R"(,"priority":{"first":[0,1,2,3,4,5,6,7,0]})"),
       "time_surfaces.priority.first: lists more volumes than the 8 steps"},
  };
  for (const auto& [json, want] : cases) {
    const std::string got = scene_error_of(json);
    EXPECT_NE(got.find(want), std::string::npos) << json << "\n got: " << got;
  }
  // The bake hash: "earliest" is the default (the same subsets), anything else changes it.
  const std::string h = scene::bake_hash(scene::parse_scene(with_ts(base)));
  EXPECT_EQ(h, scene::bake_hash(scene::parse_scene(with_ts(base + R"(,"priority":"earliest")"))));
  std::set<std::string> hashes = {h};
  for (const char* q : {R"("latest")", R"({"first":[1]})", R"({"first":[2]})", R"({"first":[1,2]})",
                        R"({"first":[2,1]})", R"({"first":[1],"then":"latest"})"}) {
    EXPECT_TRUE(hashes.insert(scene::bake_hash(scene::parse_scene(with_ts(base + R"(,"priority":)" + q)))).second) << q;
  }
}

TEST(TimeSceneDesc, AnimatedCavitySceneParses) {
  const auto s = scene::load_scene_file(scenes_dir() / "cavity-animated.json");
  ASSERT_TRUE(s.time_surfaces);
  EXPECT_EQ(s.resolution, (flow::Dims{128, 128, 128}));
  EXPECT_EQ(s.time_surfaces->options.steps, 16);
  EXPECT_EQ(s.time_surfaces->bits, 3);
  EXPECT_NE(scene::bake_hash(s), scene::bake_hash(scene::load_scene_file(scenes_dir() / "cavity.json")));
}

// ---- Bake ----------------------------------------------------------------------------

TEST(TimeBake, NoTimeDataWithoutTheSection) {
  const auto s = scene::parse_scene(R"({"name":"tiny","resolution":[12,10,8],"lic":{"length_voxels":3}})");
  const scene::Bundle b = scene::bake(s);
  EXPECT_FALSE(b.time);
  for (const auto& t : b.timings) EXPECT_EQ(t.stage.rfind("time_surfaces", 0), std::string::npos) << t.stage;
}

TEST(TimeBake, UniformFlowGivesPlanesArrivalTimeAndSubsets) {
  const scene::Bundle& b = uniform_bundle();
  ASSERT_TRUE(b.time);
  const scene::TimeData& t = *b.time;
  EXPECT_EQ(t.bits, 3);
  EXPECT_EQ(t.simplify, 0.002);
  ASSERT_EQ(t.surfaces.steps(), 8);
  EXPECT_EQ(t.surfaces.dt, 0.05);
  EXPECT_FALSE(t.surfaces.closed_seed);
  // Surface k is the plane x = 0.2 + k dt (RK4 is exact on a constant field; 1e-9 is
  // round-off over 16 steps).
  for (int k = 0; k <= 8; ++k) {
    for (const glm::dvec3& p : t.surfaces.positions[static_cast<std::size_t>(k)]) {
      EXPECT_NEAR(p.x, 0.2 + 0.05 * k, 1e-9) << "step " << k;
    }
  }
  // The stage and its parts are timed, after "lic".
  std::vector<std::string> stages;
  for (const auto& s : b.timings) stages.push_back(s.stage);
  const auto at = [&](const std::string& n) { return std::find(stages.begin(), stages.end(), n) - stages.begin(); };
  EXPECT_LT(at("lic"), at("time_surfaces"));
  EXPECT_LT(at("time_surfaces"), static_cast<long>(stages.size()));
  for (const char* p : {"time_surfaces.advect", "time_surfaces.arrival_time", "time_surfaces.lagrangian_subsets"}) {
    EXPECT_LT(at(p), static_cast<long>(stages.size())) << p;
  }

  const flow::Dims d = t.tau.dims();
  ASSERT_EQ(d, (flow::Dims{32, 32, 32}));
  ASSERT_EQ(t.subsets.dims(), d);
  const flow::Placement pl = b.placement;
  long reached = 0, with_subset = 0;
  for (int k = 0; k < d.z; ++k)
    for (int j = 0; j < d.y; ++j)
      for (int i = 0; i < d.x; ++i) {
        const glm::dvec3 c = pl.origin + (glm::dvec3(i, j, k) + 0.5) * pl.spacing;
        const float tau = t.tau.at(i, j, k);
        const int sub = t.subsets.at(i, j, k);
        // Well inside the swept slab x in [0.2, 0.6], y, z in [0.1, 0.9]: tau = x - 0.2
        // (1e-4: float storage and the crossing's linear interpolation on a straight line).
        const bool inside = c.x > 0.2 + 1e-3 && c.x < 0.6 - 1e-3 && std::abs(c.y - 0.5) < 0.4 - 1e-3 &&
                            std::abs(c.z - 0.5) < 0.4 - 1e-3;
        if (inside) {
          ++reached;
          ASSERT_TRUE(std::isfinite(tau)) << i << " " << j << " " << k;
          EXPECT_NEAR(tau, c.x - 0.2, 1e-4);
          EXPECT_EQ(sub, static_cast<int>(std::floor((c.x - 0.2) / 0.05)) + 1) << i << " " << j << " " << k;
        }
        if (c.x < 0.2 - 1e-3 || std::abs(c.y - 0.5) > 0.4 + 1e-3) {
          // Upstream of the seed or beside it: never reached.
          EXPECT_EQ(tau, flow::kNotReached);
          EXPECT_EQ(sub, flow::kNoSubset);
        }
        if (sub != flow::kNoSubset) {
          ++with_subset;
          EXPECT_LE(sub, 8);
        }
      }
  EXPECT_GT(reached, 0);
  EXPECT_GE(with_subset, reached);
  // Both subset forms agree but for voxels a rounding apart (the seed's border, a surface
  // through a centre): none are that close here, 1 % is ample.
  ASSERT_TRUE(t.agreement.has_value());
  EXPECT_GT(t.agreement->voxels, 0);
  EXPECT_LT(t.agreement->disagree_fraction(), 0.01) << t.agreement->disagree << " of " << t.agreement->voxels;
}

TEST(TimeBake, APlainBakeMakesOnlyTheScenesSubsetForm) {
  // Serving needs one form: the Lagrangian voxelisation and the comparison are left out of
  // an Eulerian scene's bake, and its bundle carries no agreement; the subsets are the same.
  const scene::Bundle plain = scene::bake(uniform_scene());
  ASSERT_TRUE(plain.time);
  EXPECT_FALSE(plain.time->agreement.has_value());
  for (const auto& t : plain.timings) {
    EXPECT_NE(t.stage, "time_surfaces.lagrangian_subsets");
    EXPECT_NE(t.stage, "time_surfaces.compare_subsets");
  }
  EXPECT_TRUE(plain.time->subsets == uniform_bundle().time->subsets);
  bool compared = false;
  for (const auto& t : uniform_bundle().timings) compared |= t.stage == "time_surfaces.compare_subsets";
  EXPECT_TRUE(compared);
  // Written and read again without one.
  const fs::path dir = temp_dir("plain-agreement") / "bundle";
  scene::write_bundle(plain, dir);
  EXPECT_FALSE(scene::read_bundle(dir).time->agreement.has_value());
}

TEST(TimeBake, AutoSeedFollowsTheFlow) {
  auto s = scene::parse_scene(R"({"name":"auto-ts","resolution":[16,16,16],
      "field":{"kind":"analytic","name":"uniform","params":{"vx":0,"vy":1,"vz":0}},
      "lic":{"length_voxels":2},
      "time_surfaces":{"seed":{"shape":"auto","point":[0.5,0.3,0.5],"resolution":4},"dt":0.05,"steps":4,
                       "subsets":"lagrangian"}})");
  const scene::Bundle b = scene::bake(s);
  ASSERT_TRUE(b.time);
  // seed_through() puts the seed across the flow (+y) through the point.
  for (int k = 0; k <= 4; ++k) {
    for (const glm::dvec3& p : b.time->surfaces.positions[static_cast<std::size_t>(k)]) {
      EXPECT_NEAR(p.y, 0.3 + 0.05 * k, 1e-9);
    }
  }
  // Lagrangian subsets were asked for: the voxel at y = 0.40625 (between surfaces 2
  // and 3, x = z = 0.46875 on the seed) is in subset 3.
  EXPECT_EQ(b.time->subsets.at(7, 6, 7), 3);
}

TEST(TimeBake, BoxSeedGivesClosedSurfacesAndBothSubsetForms) {
  // A box moving along +x at speed 1: the subsets behind its +x face are slabs of dt.
  auto s = scene::parse_scene(R"({"name":"box-ts","resolution":[24,16,16],"box":{"min":[0,0,0],"max":[1.5,1,1]},
      "field":{"kind":"analytic","name":"uniform","params":{"vx":1,"vy":0,"vz":0}},
      "lic":{"length_voxels":2},
      "time_surfaces":{"seed":{"shape":"box","centre":[0.3,0.5,0.5],"size":[0.2,0.5,0.5],"resolution":2},
                       "dt":0.1,"steps":6,"subsets":"eulerian"}})");
  const scene::Bundle b = scene::bake(s, {}, nullptr, {.compare_subsets = true});
  ASSERT_TRUE(b.time);
  EXPECT_TRUE(b.time->surfaces.closed_seed);
  for (int k = 0; k <= 6; ++k) {
    EXPECT_TRUE(flow::check_watertight(b.time->surfaces.surface(k)).watertight) << k;
  }
  // Voxel (i, 8, 8): x = (i + 0.5) / 16; the box's +x face at 0.4: tau = x - 0.4, subset
  // floor(tau / 0.1) + 1; inside the box 0 (subset 1).
  EXPECT_EQ(b.time->subsets.at(5, 8, 8), 1);   // x = 0.344, inside
  EXPECT_EQ(b.time->subsets.at(7, 8, 8), 1);   // x = 0.469, tau 0.069
  EXPECT_EQ(b.time->subsets.at(9, 8, 8), 2);   // x = 0.594, tau 0.194
  EXPECT_EQ(b.time->subsets.at(12, 8, 8), 4);  // x = 0.781, tau 0.381
  EXPECT_EQ(b.time->subsets.at(2, 8, 8), 0);   // x = 0.156, upstream: never reached
  // The Lagrangian form (voxelised closed volumes) differs only at the surfaces, which on
  // this coarse grid touch many voxels.
  ASSERT_TRUE(b.time->agreement.has_value());
  EXPECT_LT(b.time->agreement->disagree_fraction(), 0.1);
}

TEST(TimeBake, BadSeedIsASceneError) {
  auto s = scene::parse_scene(R"({"name":"bad-ts","resolution":[8,8,8],"lic":{"length_voxels":2},
      "field":{"kind":"analytic","name":"uniform"},
      "time_surfaces":{"seed":{"shape":"auto","point":[2,0.5,0.5]}}})");
  try {
    (void)scene::bake(s);
    FAIL() << "no error";
  } catch (const scene::SceneError& e) {
    EXPECT_EQ(std::string(e.what()).rfind("bad-ts: time_surfaces: ", 0), 0u) << e.what();
  }
}

// ---- Bundle I/O ----------------------------------------------------------------------

TEST(TimeBundle, RoundTripIsExact) {
  const scene::Bundle& b = uniform_bundle();
  const fs::path dir = temp_dir("roundtrip") / "bundle";
  scene::write_bundle(b, dir);
  EXPECT_TRUE(fs::exists(dir / "time.bin"));
  EXPECT_TRUE(fs::exists(dir / "time.vdb"));
  const scene::Bundle r = scene::read_bundle(dir);
  ASSERT_TRUE(r.time);
  const scene::TimeData& a = *b.time;
  const scene::TimeData& c = *r.time;
  EXPECT_EQ(c.surfaces.positions, a.surfaces.positions);
  EXPECT_EQ(c.surfaces.triangles, a.surfaces.triangles);
  EXPECT_EQ(c.surfaces.born, a.surfaces.born);
  EXPECT_EQ(c.surfaces.state, a.surfaces.state);
  EXPECT_EQ(c.surfaces.closed_seed, a.surfaces.closed_seed);
  EXPECT_EQ(c.surfaces.dt, a.surfaces.dt);
  EXPECT_EQ(c.surfaces.report.splits, a.surfaces.report.splits);
  EXPECT_EQ(c.surfaces.report.left_domain, a.surfaces.report.left_domain);
  EXPECT_EQ(c.surfaces.report.vertices, a.surfaces.report.vertices);
  EXPECT_EQ(c.surfaces.report.triangles, a.surfaces.report.triangles);
  EXPECT_TRUE(c.tau == a.tau);  // +inf compares equal to itself
  EXPECT_TRUE(c.subsets == a.subsets);
  EXPECT_EQ(c.bits, a.bits);
  EXPECT_EQ(c.simplify, a.simplify);
  ASSERT_TRUE(c.agreement.has_value());
  EXPECT_EQ(c.agreement->voxels, a.agreement->voxels);
  EXPECT_EQ(c.agreement->disagree, a.agreement->disagree);
  EXPECT_EQ(c.agreement->near_surface, a.agreement->near_surface);
  EXPECT_EQ(c.agreement->only_lagrangian, a.agreement->only_lagrangian);
  EXPECT_EQ(c.agreement->only_eulerian, a.agreement->only_eulerian);
  EXPECT_TRUE(r.lic == b.lic);

  // The manifest describes it.
  const auto m = nlohmann::json::parse(read_all(dir / "manifest.json"));
  EXPECT_EQ(m.at("time").at("steps"), 8);
  EXPECT_EQ(m.at("time").at("bits"), 3);
  EXPECT_EQ(m.at("files").at("time.bin").at("bytes"), fs::file_size(dir / "time.bin"));
  EXPECT_EQ(m.at("files").at("time.vdb").at("bytes"), fs::file_size(dir / "time.vdb"));
  EXPECT_TRUE(m.at("files").at("time.bin").contains("fnv1a64"));
  fs::remove_all(dir.parent_path());
}

TEST(TimeBundle, BundleWithoutTimeHasNoTimeFiles) {
  const auto s = scene::parse_scene(R"({"name":"tiny","resolution":[12,10,8],"lic":{"length_voxels":3}})");
  const fs::path dir = temp_dir("notime") / "bundle";
  scene::write_bundle(scene::bake(s), dir);
  EXPECT_FALSE(fs::exists(dir / "time.bin"));
  EXPECT_FALSE(nlohmann::json::parse(read_all(dir / "manifest.json")).contains("time"));
  EXPECT_FALSE(scene::read_bundle(dir).time);
  fs::remove_all(dir.parent_path());
}

TEST(TimeBundle, DamagedTimeFilesAreRejected) {
  const fs::path root = temp_dir("damaged");
  const fs::path good = root / "good";
  scene::write_bundle(uniform_bundle(), good);
  auto error_after = [&](const char* name, auto&& damage) {
    const fs::path dir = root / name;
    fs::remove_all(dir);
    fs::copy(good, dir);
    damage(dir);
    try {
      (void)scene::read_bundle(dir);
    } catch (const scene::SceneError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  const std::string truncated = error_after(
      "truncated", [](const fs::path& d) { fs::resize_file(d / "time.bin", fs::file_size(d / "time.bin") - 1); });
  EXPECT_NE(truncated.find("time.bin: "), std::string::npos) << truncated;
  EXPECT_NE(truncated.find("(truncated or replaced)"), std::string::npos) << truncated;
  const std::string flipped = error_after("flipped", [](const fs::path& d) {
    std::string s = read_all(d / "time.vdb");
    s[s.size() / 2] = static_cast<char>(s[s.size() / 2] ^ 0x40);
    write_all(d / "time.vdb", s);
  });
  EXPECT_NE(flipped.find("time.vdb: checksum differs from the manifest's (corrupt)"), std::string::npos) << flipped;
  const std::string missing = error_after("missing", [](const fs::path& d) { fs::remove(d / "time.bin"); });
  EXPECT_NE(missing.find("time.bin: cannot read"), std::string::npos) << missing;
  auto edit_manifest = [](const fs::path& d, auto&& edit) {
    auto m = nlohmann::json::parse(read_all(d / "manifest.json"));
    edit(m);
    write_all(d / "manifest.json", m.dump());
  };
  const std::string bits = error_after(
      "bits", [&](const fs::path& d) { edit_manifest(d, [](nlohmann::json& m) { m["time"]["bits"] = 9; }); });
  EXPECT_NE(bits.find("manifest.time.bits: must be an integer in [1, 5]"), std::string::npos) << bits;
  const std::string steps = error_after(
      "steps", [&](const fs::path& d) { edit_manifest(d, [](nlohmann::json& m) { m["time"]["steps"] = 7; }); });
  EXPECT_NE(steps.find("time.bin: 8 steps, manifest says 7"), std::string::npos) << steps;
  const std::string entry = error_after(
      "entry", [&](const fs::path& d) { edit_manifest(d, [](nlohmann::json& m) { m["files"].erase("time.vdb"); }); });
  EXPECT_NE(entry.find("manifest.files: no entry for time.vdb"), std::string::npos) << entry;
  // A consistent manifest over a bad file (both re-digested): the file's own checks.
  const std::string subsets = error_after("subsets", [&](const fs::path& d) {
    auto t = *uniform_bundle().time;
    t.subsets.values()[5] = 200;
    nlohmann::json files = nlohmann::json::object();
    const auto section = scene::internal::write_time_data(t, uniform_bundle().placement, d, files);
    edit_manifest(d, [&](nlohmann::json& m) {
      m["files"]["time.vdb"] = files["time.vdb"];
      m["time"] = section;
    });
  });
  EXPECT_NE(subsets.find("grid \"subsets\": voxel 5 is 200, outside [0, 8]"), std::string::npos) << subsets;
  fs::remove_all(root);
}

TEST(TimeBundle, TimeSurfaceFileChecksEveryField) {
  const fs::path root = temp_dir("timebin");
  const flow::TimeSurfaces& ts = uniform_bundle().time->surfaces;
  const fs::path file = root / "time.bin";
  scene::internal::write_time_surfaces(ts, file);
  EXPECT_EQ(scene::internal::read_time_surfaces(file).positions, ts.positions);
  const std::string good = read_all(file);
  const std::size_t steps1 = ts.positions.size(), nv = ts.born.size();
  const std::size_t born_at = 96 + 4 * steps1, state_at = born_at + 4 * nv, pos_at = state_at + nv,
                    tri_at = pos_at + 24 * nv * steps1;
  ASSERT_GT(ts.triangles[3].size(), 0u);
  const std::size_t tri3_at = tri_at + 12 * (ts.triangles[0].size() + ts.triangles[1].size() + ts.triangles[2].size());
  auto error_of_file = [&](auto&& damage) {
    std::string s = good;
    damage(s);
    write_all(file, s);
    try {
      (void)scene::internal::read_time_surfaces(file);
    } catch (const scene::SceneError& e) {
      const std::string m = e.what();
      return m.rfind(file.string() + ": ", 0) == 0 ? m.substr(file.string().size() + 2) : "not naming the file: " + m;
    }
    return std::string("no error");
  };
  const std::string full = std::to_string(good.size());
  EXPECT_EQ(error_of_file([](std::string& s) { s.resize(40); }), "truncated (40 bytes, shorter than the header)");
  EXPECT_EQ(error_of_file([](std::string& s) { s.pop_back(); }),
            "truncated (" + std::to_string(good.size() - 1) + " bytes, the header says " + full + ")");
  EXPECT_EQ(error_of_file([](std::string& s) { s += 'x'; }),
            "corrupt (" + std::to_string(good.size() + 1) + " bytes, the header says " + full + ")");
  EXPECT_EQ(error_of_file([](std::string& s) { s[0] = 'X'; }), "not a vlic time-surface file (bad magic)");
  EXPECT_EQ(error_of_file([](std::string& s) { poke<std::uint32_t>(s, 8, 2); }), "unsupported version 2 (expected 1)");
  EXPECT_EQ(error_of_file([](std::string& s) { poke<std::uint32_t>(s, 12, 6); }), "unknown flags 6");
  EXPECT_EQ(error_of_file([](std::string& s) { poke<double>(s, 16, -1.0); }), "dt must be finite and > 0");
  EXPECT_EQ(error_of_file([](std::string& s) { poke<double>(s, 16, std::nan("")); }), "dt must be finite and > 0");
  EXPECT_EQ(error_of_file([](std::string& s) { poke<std::uint32_t>(s, 24, 0); }), "steps 0 out of range [1, 1024]");
  // Absurd counts are refused before anything is allocated.
  EXPECT_EQ(error_of_file([](std::string& s) { poke<std::uint32_t>(s, 24, 0xffffffffu); }),
            "steps 4294967295 out of range [1, 1024]");
  EXPECT_EQ(error_of_file([](std::string& s) { poke<std::uint32_t>(s, 28, 0x40000000u); }),
            "vertex count 1073741824 out of range [1, 16777216]");
  EXPECT_EQ(error_of_file([](std::string& s) { poke<std::uint32_t>(s, 28, 0); }),
            "vertex count 0 out of range [1, 16777216]");
  EXPECT_EQ(error_of_file([](std::string& s) { s.resize(100); }),
            "truncated (100 bytes, the header needs at least " + std::to_string(96 + 4 * 9) + ")");
  EXPECT_EQ(error_of_file([](std::string& s) { poke<std::uint32_t>(s, 96 + 4, 0xffffffffu); }),
            "step 1: 4294967295 triangles, over the limit of 33554432");
  EXPECT_EQ(error_of_file([](std::string& s) { poke<std::uint32_t>(s, 96 + 4, 1u << 20); }),
            "truncated (" + full + " bytes, the header says " +
                std::to_string(good.size() + 12 * ((std::size_t{1} << 20) - ts.triangles[1].size())) + ")");
  EXPECT_EQ(error_of_file([](std::string& s) { poke<std::int64_t>(s, 32, -1); }), "negative count in the report");
  EXPECT_EQ(error_of_file([](std::string& s) { poke<std::int64_t>(s, 32 + 40, 2); }),
            "report's vertex_limit_reached must be 0 or 1");
  EXPECT_EQ(error_of_file([&](std::string& s) { poke<std::int32_t>(s, born_at + 4 * 3, 9); }),
            "vertex 3 born at step 9, outside [0, 8]");
  EXPECT_EQ(error_of_file([&](std::string& s) { poke<std::int32_t>(s, born_at, -1); }),
            "vertex 0 born at step -1, outside [0, 8]");
  EXPECT_EQ(error_of_file([&](std::string& s) { poke<std::uint8_t>(s, state_at + 2, 7); }),
            "vertex 2 has unknown state 7");
  EXPECT_EQ(error_of_file([&](std::string& s) { poke<double>(s, pos_at + 24 * (2 * nv + 5) + 8, INFINITY); }),
            "step 2: vertex 5 is not finite");
  EXPECT_EQ(error_of_file([&](std::string& s) { poke<double>(s, pos_at, std::nan("")); }),
            "step 0: vertex 0 is not finite");
  EXPECT_EQ(error_of_file([&](std::string& s) { poke<std::uint32_t>(s, tri3_at + 12 + 4, std::uint32_t(nv)); }),
            "step 3: triangle 1 uses vertex " + std::to_string(nv) + " of " + std::to_string(nv));
  fs::remove(file);
  try {
    (void)scene::internal::read_time_surfaces(file);
    ADD_FAILURE() << "no error for a missing file";
  } catch (const scene::SceneError& e) {
    EXPECT_NE(std::string(e.what()).find("cannot read"), std::string::npos) << e.what();
  }
  fs::remove_all(root);
}

// ---- Clip volumes --------------------------------------------------------------------

TEST(ClipVolume, FlatSeedSimplifiesToFewTrianglesWithinTheBound) {
  const scene::TimeData t = uniform_time_data(32, 0.002);
  const double diagonal = std::sqrt(3.0);
  const scene::ClipVolume c = scene::clip_volume(t, 0, 4, diagonal);
  // The slab x in [0.2, 0.4], y, z in [0.1, 0.9].
  EXPECT_TRUE(c.simplified);
  EXPECT_TRUE(c.watertight.watertight) << c.watertight.describe();
  EXPECT_EQ(c.triangles_before,
            2 * 2 * 32 * 32 + 4 * 32 * 4 * 2);            // two faces, four strips of four steps
  EXPECT_LT(c.triangles_after, c.triangles_before / 20);  // flat faces need few triangles
  EXPECT_EQ(c.triangles_after, static_cast<long>(c.mesh.triangles.size()));
  EXPECT_GE(c.error, 0.0);
  // The bound, with float round-off of meshoptimizer's relative error (1e-6 of the box).
  EXPECT_LE(c.error, 0.002 * diagonal + 1e-6);
  // Volume 0.2 x 0.8 x 0.8; a flat box loses nothing to collapses along its faces (1e-9:
  // round-off of the divergence sum).
  EXPECT_NEAR(c.watertight.signed_volume, 0.2 * 0.8 * 0.8, 1e-9);
  // Every vertex is used: compacted.
  std::vector<bool> used(c.mesh.positions.size(), false);
  for (const auto& tri : c.mesh.triangles)
    for (const auto i : tri) used[i] = true;
  EXPECT_TRUE(std::all_of(used.begin(), used.end(), [](bool u) { return u; }));
}

TEST(ClipVolume, WidthIsClampedAndRangesChecked) {
  const scene::TimeData t = uniform_time_data(4, 0.002);
  const scene::ClipVolume c = scene::clip_volume(t, 6, 10, 1.0);  // surfaces 6..8
  EXPECT_TRUE(c.watertight.watertight);
  EXPECT_NEAR(c.watertight.signed_volume, 0.1 * 0.8 * 0.8, 1e-9);
  auto error_of_clip = [&](int first, int width, double diagonal) {
    try {
      (void)scene::clip_volume(t, first, width, diagonal);
    } catch (const scene::SceneError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(error_of_clip(-1, 1, 1.0), "clip_volume: first surface -1 outside [0, 7]");
  EXPECT_EQ(error_of_clip(8, 1, 1.0), "clip_volume: first surface 8 outside [0, 7]");
  EXPECT_EQ(error_of_clip(0, 0, 1.0), "clip_volume: width 0 must be >= 1");
  EXPECT_EQ(error_of_clip(0, -3, 1.0), "clip_volume: width -3 must be >= 1");
  EXPECT_EQ(error_of_clip(0, 1, 0.0), "clip_volume: the diagonal must be finite and > 0");
  EXPECT_EQ(error_of_clip(0, 1, INFINITY), "clip_volume: the diagonal must be finite and > 0");
  EXPECT_EQ(error_of_clip(7, 1 << 30, 1.0), "no error");
}

TEST(ClipVolume, ZeroErrorKeepsTheMesh) {
  const scene::TimeData t = uniform_time_data(8, 0.0);
  const scene::ClipVolume c = scene::clip_volume(t, 2, 3, 1.0);
  EXPECT_FALSE(c.simplified);
  EXPECT_EQ(c.triangles_after, c.triangles_before);
  EXPECT_EQ(c.error, 0.0);
  EXPECT_TRUE(c.watertight.watertight);
  const flow::TriMesh full = flow::closed_time_volume(t.surfaces, 2, 5);
  double achieved = -1.0;
  const flow::TriMesh same = scene::simplify_closed(full, 0.0, &achieved);
  EXPECT_EQ(same.positions, full.positions);
  EXPECT_EQ(same.triangles, full.triangles);
  EXPECT_EQ(achieved, 0.0);
}

// The bound given at the call replaces the time data's own: 0 keeps the full mesh of a
// data set that simplifies, a coarser bound gives no more triangles than a finer one.
TEST(ClipVolume, ExplicitBoundReplacesTheTimeDatasOwn) {
  const scene::TimeData t = uniform_time_data(32, 0.002);
  const double diagonal = std::sqrt(3.0);
  const scene::ClipVolume own = scene::clip_volume(t, 0, 4, diagonal);
  const scene::ClipVolume same = scene::clip_volume(t, 0, 4, diagonal, 0.002);
  EXPECT_EQ(same.mesh.triangles, own.mesh.triangles);
  const scene::ClipVolume full = scene::clip_volume(t, 0, 4, diagonal, 0.0);
  EXPECT_FALSE(full.simplified);
  EXPECT_EQ(full.triangles_after, full.triangles_before);
  EXPECT_EQ(full.triangles_before, own.triangles_before);
  EXPECT_LT(own.triangles_after, full.triangles_after / 20);
  EXPECT_LE(scene::clip_volume(t, 0, 4, diagonal, 0.008).triangles_after, own.triangles_after);
  EXPECT_TRUE(full.watertight.watertight);
  EXPECT_NEAR(full.watertight.signed_volume, own.watertight.signed_volume, 1e-9);
  for (const double bad : {-1e-3, double(NAN), double(INFINITY)}) {
    try {
      (void)scene::clip_volume(t, 0, 4, diagonal, bad);
      ADD_FAILURE() << "no error for the bound " << bad;
    } catch (const scene::SceneError& e) {
      EXPECT_EQ(std::string(e.what()), "clip_volume: the simplification bound must be finite and >= 0");
    }
  }
}

TEST(ClipVolume, OpenMeshIsReturnedUnchanged) {
  // A single surface is not closed: the simplified one cannot be watertight either.
  const scene::TimeData t = uniform_time_data(8, 0.002);
  const flow::TriMesh open = t.surfaces.surface(0);
  double achieved = -1.0;
  const flow::TriMesh r = scene::simplify_closed(open, 0.01, &achieved);
  EXPECT_EQ(r.triangles, open.triangles);
  EXPECT_EQ(achieved, 0.0);
}

// The cost of the animated cavity's time stage at 128^3 (scenes/cavity-animated.json) and
// the sizes of its clip volumes. Slow (a full bake): run with
// --gtest_also_run_disabled_tests --gtest_filter='*CavityAnimated*'.
TEST(TimeBake, DISABLED_CavityAnimated128) {
  const auto s = scene::load_scene_file(scenes_dir() / "cavity-animated.json");
  const scene::Bundle b = scene::bake(s, {}, nullptr, {.compare_subsets = true});
  for (const auto& t : b.timings) std::printf("stage %-34s %8.3f s\n", t.stage.c_str(), t.seconds);
  ASSERT_TRUE(b.time);
  const scene::TimeData& t = *b.time;
  const auto& r = t.surfaces.report;
  std::printf(
      "surfaces: %d steps, %zu vertices, %ld triangles at the end, %ld splits, %ld swaps, "
      "%ld left, %ld stalled, %ld non-finite%s\n",
      t.surfaces.steps(), t.surfaces.born.size(), r.triangles, r.splits, r.swaps, r.left_domain, r.stalled,
      r.non_finite, r.vertex_limit_reached ? " (vertex limit)" : "");
  long reached = 0, with_subset = 0;
  for (std::size_t i = 0; i < t.tau.size(); ++i) {
    reached += std::isfinite(t.tau.values()[i]);
    with_subset += t.subsets.values()[i] != flow::kNoSubset;
  }
  std::printf(
      "voxels reached %.3f, with subset %.3f; disagree %ld of %ld (%.4f), near surface %ld, "
      "only lagrangian %ld, only eulerian %ld\n",
      double(reached) / double(t.tau.size()), double(with_subset) / double(t.tau.size()), t.agreement->disagree,
      t.agreement->voxels, t.agreement->disagree_fraction(), t.agreement->near_surface, t.agreement->only_lagrangian,
      t.agreement->only_eulerian);
  const double diagonal = std::sqrt(3.0);
  std::vector<std::pair<int, int>> clips;
  for (int k = 0; k < t.surfaces.steps(); ++k) clips.emplace_back(k, 1);
  for (const auto& w : std::vector<std::pair<int, int>>{{0, 4}, {4, 4}, {8, 8}, {0, 16}}) clips.push_back(w);
  for (const auto& [first, width] : clips) {
    const auto t0 = std::chrono::steady_clock::now();
    const scene::ClipVolume c = scene::clip_volume(t, first, width, diagonal);
    EXPECT_TRUE(c.watertight.watertight);
    EXPECT_LE(c.error, t.simplify * diagonal + 1e-6);
    const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const double v0 =
        flow::check_watertight(flow::closed_time_volume(t.surfaces, first, std::min(first + width, t.surfaces.steps())))
            .signed_volume;
    std::printf(
        "clip %2d+%-2d: %6ld -> %5ld triangles, error %.5f (bound %.5f), simplified %d, watertight "
        "%d, "
        "volume %.5f -> %.5f, %.3f s\n",
        first, width, c.triangles_before, c.triangles_after, c.error, t.simplify * diagonal, c.simplified,
        c.watertight.watertight, v0, c.watertight.signed_volume, sec);
  }
  const fs::path dir = temp_dir("cavity128") / "bundle";
  scene::write_bundle(b, dir);
  for (const char* f : {"lic.vdb", "time.bin", "time.vdb"}) {
    std::printf("%s: %ju bytes\n", f, static_cast<std::uintmax_t>(fs::file_size(dir / f)));
  }
  const auto t0 = std::chrono::steady_clock::now();
  const scene::Bundle back = scene::read_bundle(dir);
  std::printf("read_bundle: %.3f s\n", std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  EXPECT_TRUE(back.time->subsets == t.subsets);
  fs::remove_all(dir.parent_path());
}

TEST(TimeVolume, BoxJoinedVolumeIsTheBoxBehindTheSurface) {
  // Uniform flow along +x through a seed across the whole box at x = 0.3: surface k lies
  // at x = 0.3 + 0.1 k, and the box behind it is [0, 0.3 + 0.1 k] x [0, 1]^2.
  auto s = scene::parse_scene(R"({"name":"boxjoin","resolution":[24,16,16],"box":{"min":[0,0,0],"max":[1.5,1,1]},
      "field":{"kind":"analytic","name":"uniform","params":{"vx":1,"vy":0,"vz":0}},
      "lic":{"length_voxels":2},
      "time_surfaces":{"seed":{"shape":"rectangle","centre":[0.3,0.5,0.5],"normal":[1,0,0],"u_axis":[0,1,0],
                               "extent":[1,1],"resolution":[2,2]},"dt":0.1,"steps":6}})");
  const scene::Bundle b = scene::bake(s);
  ASSERT_TRUE(b.time);
  const double diagonal = std::sqrt(1.5 * 1.5 + 2.0);
  const double voxel = 1.5 / 24;
  for (const int k : {0, 2, 4, 6}) {
    const scene::ClipVolume cv = scene::box_clip_volume(*b.time, k, b.placement, diagonal);
    EXPECT_TRUE(cv.watertight.watertight) << k << ": " << cv.watertight.describe();
    EXPECT_EQ(cv.watertight.misoriented_edges, 0);
    EXPECT_GT(cv.triangles_before, 10 * cv.triangles_after);  // flat faces simplify well
    double lo = 1e9, hi = -1e9;
    for (const auto& p : cv.mesh.positions) lo = std::min(lo, p.x), hi = std::max(hi, p.x);
    EXPECT_NEAR(lo, 0.0, 1e-6);  // closed by the box's face upstream
    // tau is linear in x, so between two reached voxels the iso-surface is the plane
    // itself; next to the seed (tau unknown behind it) and at the last surface (tau is
    // traced only that far) it lies within a voxel.
    const bool exact = k != 0 && k != 6;
    EXPECT_NEAR(hi, 0.3 + 0.1 * k, exact ? 1e-3 : voxel) << k;
    // Less the corners volume-to-mesh rounds off along the box's edges.
    EXPECT_NEAR(cv.watertight.signed_volume, 0.3 + 0.1 * k, exact ? 0.03 * (0.3 + 0.1 * k) : voxel) << k;
  }
  EXPECT_THROW((void)scene::box_clip_volume(*b.time, 7, b.placement, diagonal), scene::SceneError);
  EXPECT_THROW((void)scene::box_clip_volume(*b.time, -1, b.placement, diagonal), scene::SceneError);
}
