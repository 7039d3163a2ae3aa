// Mesh files of scenes (scene/mesh_file.h): OBJ, PLY and STL through the contained Assimp
// import, the weld, the closed-mesh check, and the clear errors for bad files; the
// "meshes" entries of scene files; the example mesh against its script.
#include "vlic/scene/mesh_file.h"
#include "scene_error.h"

#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <string>

using namespace vlic;
namespace fs = std::filesystem;

namespace {

fs::path temp_dir() {
  const fs::path p = fs::temp_directory_path() / ("vlic-mesh-test-" + std::to_string(::getpid()));
  fs::create_directories(p);
  return p;
}

fs::path write(const std::string& name, const std::string& bytes) {
  const fs::path p = temp_dir() / name;
  std::ofstream(p, std::ios::binary) << bytes;
  return p;
}

std::string error_of(const fs::path& file) {
  try {
    (void)scene::read_mesh_file(file);
  } catch (const scene::SceneError& e) {
    return e.what();
  }
  return "";
}

// A unit cube as OBJ quads (faces wound outward), optionally without its top.
std::string cube_obj(bool open = false) {
  std::string s = "# cube\nmtllib ../../../../etc/passwd\n";
  for (int i = 0; i < 8; ++i) {
    s += "v " + std::to_string(i & 1) + " " + std::to_string((i >> 1) & 1) + " " + std::to_string((i >> 2) & 1) + "\n";
  }
  s += "f 1 3 4 2\nf 5 6 8 7\nf 1 2 6 5\nf 3 7 8 4\nf 1 5 7 3\n";
  if (!open) s += "f 2 4 8 6\n";
  return s;
}

// Binary STL of `n` copies of one triangle, with `count` in its header.
std::string binary_stl(std::uint32_t count, std::uint32_t n) {
  std::string s(80, ' ');
  s.append(reinterpret_cast<const char*>(&count), 4);
  for (std::uint32_t t = 0; t < n; ++t) {
    const float f[12] = {0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0};
    s.append(reinterpret_cast<const char*>(f), sizeof f);
    s.append(2, '\0');
  }
  return s;
}

double torus_volume(double ring, double tube) {
  return 2.0 * std::numbers::pi * std::numbers::pi * ring * tube * tube;
}

}  // namespace

TEST(MeshFile, ReadsTheExampleRingWeldedAndClosed) {
  long degenerate = -1;
  const flow::TriMesh m = scene::read_mesh_file(VLIC_SOURCE_DIR "/scenes/meshes/ring.stl", scene::kMaxMeshFileBytes,
                                                scene::kMaxMeshTriangles, &degenerate);
  EXPECT_EQ(m.triangles.size(), 2304u);
  EXPECT_EQ(m.positions.size(), 48u * 24u);  // STL repeats every vertex per triangle: welded
  EXPECT_EQ(degenerate, 0);
  const flow::WatertightReport w = flow::check_watertight(m);
  EXPECT_TRUE(w.watertight) << scene::why_not_closed(w);
  // Wound outward, enclosing the torus less what its flat facets cut (1.1% at 48 x 24).
  EXPECT_NEAR(w.signed_volume / torus_volume(0.28, 0.12), 0.989, 0.005);
}

TEST(MeshFile, ExampleRingIsTheScriptsOutput) {
  const fs::path out = temp_dir() / "ring-again.stl";
  const std::string cmd =
      "/usr/bin/python3 " VLIC_SOURCE_DIR "/scripts/make-example-mesh.py " + out.string() + " > /dev/null";
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  auto bytes = [](const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
  };
  EXPECT_EQ(bytes(out), bytes(VLIC_SOURCE_DIR "/scenes/meshes/ring.stl"));
}

TEST(MeshFile, ReadsObjPlyAndAsciiStlAlike) {
  const flow::TriMesh obj = scene::read_mesh_file(write("cube.OBJ", cube_obj()));
  EXPECT_EQ(obj.triangles.size(), 12u);  // quads split in two
  EXPECT_EQ(obj.positions.size(), 8u);
  EXPECT_TRUE(flow::check_watertight(obj).watertight);
  EXPECT_NEAR(flow::check_watertight(obj).signed_volume, 1.0, 1e-9);

  std::string ply =
      "ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float y\nproperty float z\n"
      "element face 6\nproperty list uchar int vertex_indices\nend_header\n";
  for (int i = 0; i < 8; ++i) {
    ply += std::to_string(i & 1) + " " + std::to_string((i >> 1) & 1) + " " + std::to_string((i >> 2) & 1) + "\n";
  }
  ply += "4 0 2 3 1\n4 4 5 7 6\n4 0 1 5 4\n4 2 6 7 3\n4 0 4 6 2\n4 1 3 7 5\n";
  const flow::TriMesh p = scene::read_mesh_file(write("cube.ply", ply));
  EXPECT_EQ(p.triangles.size(), 12u);
  EXPECT_NEAR(flow::check_watertight(p).signed_volume, 1.0, 1e-9);

  const std::string stl =
      "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\n"
      "endsolid t\n";
  const flow::TriMesh s = scene::read_mesh_file(write("tri.stl", stl));
  EXPECT_EQ(s.triangles.size(), 1u);
  EXPECT_FALSE(flow::check_watertight(s).watertight);
}

TEST(MeshFile, BadFilesGetClearErrors) {
  // Truncated: the header counts 1000 triangles, the file holds 10.
  EXPECT_NE(error_of(write("short.stl", binary_stl(1000, 10))).find("truncated STL file"), std::string::npos);
  // An absurd count is refused by the header, before any import.
  const std::string absurd = error_of(write("absurd.stl", binary_stl(4000000000u, 1)));
  EXPECT_NE(absurd.find("4000000000 triangles, more than the limit of 2000000"), std::string::npos) << absurd;
  const std::string ply_absurd = error_of(
      write("absurd.ply",
            "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
            "property float z\nelement face 3000000000\nproperty list uchar int vertex_indices\nend_header\n"));
  EXPECT_NE(ply_absurd.find("truncated PLY file"), std::string::npos) << ply_absurd;
  // A header this process cannot read.
  const std::string header = error_of(write("noise.ply", "ply\nformat ascii 1.0\nelement vertex x\nend_header\n"));
  EXPECT_NE(header.find("noise.ply: PLY header: unreadable element line"), std::string::npos) << header;
  // What the importer refuses, in the child: a body that is not numbers.
  const std::string body =
      error_of(write("body.ply",
                     "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                     "element face 1\nproperty list uchar int vertex_indices\nend_header\nzz yy\n"));
  EXPECT_NE(body.find("body.ply: not a readable mesh file: "), std::string::npos) << body;
  // An ASCII STL after white space is not taken for a binary one's header (Assimp refuses
  // it: it wants "solid" first).
  const std::string spaced = error_of(write("spaced.stl",
                                            "  \n solid t\nfacet normal 0 0 1\nouter loop\n"
                                            "vertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\n"
                                            "endsolid t\n"));
  EXPECT_NE(spaced.find("spaced.stl: not a readable mesh file"), std::string::npos) << spaced;
  const std::string junk = error_of(write("junk.obj", std::string("\x01\x02\x03 not a mesh \xff\xfe")));
  EXPECT_NE(junk.find("junk.obj"), std::string::npos);
  EXPECT_FALSE(junk.empty());
  // A vertex that is not finite.
  const std::string nan = error_of(write("nan.obj", "v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n"));
  EXPECT_NE(nan.find("not finite"), std::string::npos) << nan;
  // Nothing to draw.
  EXPECT_NE(error_of(write("lines.obj", "v 0 0 0\nv 1 0 0\nl 1 2\n")).find("no triangles"), std::string::npos);
  EXPECT_NE(error_of(write("flat.obj", "v 0 0 0\nv 1 0 0\nv 0 0 0\nf 1 2 3\n")).find("degenerate"), std::string::npos);
  EXPECT_NE(error_of(write("empty.stl", "")).find("empty file"), std::string::npos);
  // Formats and files it does not read.
  EXPECT_NE(error_of(write("cube.dae", cube_obj())).find(".obj, .ply or .stl"), std::string::npos);
  EXPECT_NE(error_of(temp_dir() / "missing.obj").find("cannot read"), std::string::npos);
  fs::create_directories(temp_dir() / "dir.obj");
  EXPECT_NE(error_of(temp_dir() / "dir.obj").find("not a regular file"), std::string::npos);
  // Over the size limit, before reading.
  try {
    (void)scene::read_mesh_file(write("big.obj", cube_obj()), 16);
    ADD_FAILURE() << "a file over the limit was read";
  } catch (const scene::SceneError& e) {
    EXPECT_NE(std::string(e.what()).find("over the limit of 16"), std::string::npos) << e.what();
  }
  // Over the triangle limit after import (12 triangles, limit 11).
  try {
    (void)scene::read_mesh_file(write("cube2.obj", cube_obj()), scene::kMaxMeshFileBytes, 11);
    ADD_FAILURE() << "a mesh over the triangle limit was read";
  } catch (const scene::SceneError& e) {
    EXPECT_NE(std::string(e.what()).find("12 triangles, more than the limit of 11"), std::string::npos) << e.what();
  }
}

TEST(MeshFile, ImporterCrashesAndLoopsStayInTheChild) {
  // Two PLY files found by fuzz_mesh: one on which Debian's Assimp 5.2 aborts (an assert in
  // its triangulation), one on which it loops. Both end the child, not this process: a
  // crash at once, a loop at the mesh reader's deadline (10 s for a small file).
  const std::string abort = error_of(VLIC_TEST_DATA_DIR "/assimp-ply-abort.ply");
  EXPECT_NE(abort.find("corrupt mesh file: the mesh reader crashed on it (signal"), std::string::npos) << abort;
  EXPECT_NE(abort.find("in a child process; nothing was loaded"), std::string::npos) << abort;
  const std::string loop = error_of(VLIC_TEST_DATA_DIR "/assimp-ply-loop.ply");
  EXPECT_NE(loop.find("the mesh reader did not finish in time"), std::string::npos) << loop;
}

TEST(MeshFile, ClipSolidsMustBeClosedAndAreTurnedOutward) {
  scene::MeshDesc d;
  d.name = "box";
  d.file = write("open.obj", cube_obj(/*open=*/true));
  d.scale = 2.0;
  d.translate = {1.0, 0.0, 0.0};
  // Context geometry may be open.
  const scene::SceneMesh open = scene::load_scene_mesh(d, "meshes[0]");
  EXPECT_FALSE(open.closed());
  EXPECT_EQ(open.watertight.boundary_edges, 4);
  EXPECT_TRUE(open.solid.triangles.empty());
  EXPECT_EQ(open.triangles(), 10);
  EXPECT_EQ(open.lo, glm::dvec3(1.0, 0.0, 0.0));
  EXPECT_EQ(open.hi, glm::dvec3(3.0, 2.0, 2.0));
  // Drawn in float: a placement beyond 1e30 is refused.
  scene::MeshDesc huge = d;
  huge.scale = 1e39;
  try {
    (void)scene::load_scene_mesh(huge, "meshes[0]");
    ADD_FAILURE() << "a mesh beyond float's range was accepted";
  } catch (const scene::SceneError& e) {
    EXPECT_NE(std::string(e.what()).find("beyond 1e30 world units once scaled and placed"), std::string::npos)
        << e.what();
  }
  // A clip solid may not.
  d.clip = true;
  try {
    (void)scene::load_scene_mesh(d, "meshes[0]");
    ADD_FAILURE() << "an open clip solid was accepted";
  } catch (const scene::SceneError& e) {
    EXPECT_NE(std::string(e.what()).find("meshes[0]: "), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("is not closed (4 boundary edges), and a clip solid must be"),
              std::string::npos)
        << e.what();
  }
  // Non-manifold: a face twice.
  d.file = write("twice.obj", cube_obj() + "f 2 4 8 6\n");
  try {
    (void)scene::load_scene_mesh(d, "meshes[0]");
    ADD_FAILURE() << "a non-manifold clip solid was accepted";
  } catch (const scene::SceneError& e) {
    EXPECT_NE(std::string(e.what()).find("non-manifold edge"), std::string::npos) << e.what();
  }
  // Wound inward: turned outward, placed, with outward normals for lighting.
  std::string inward = cube_obj();
  for (const char* f : {"f 1 3 4 2", "f 5 6 8 7", "f 1 2 6 5", "f 3 7 8 4", "f 1 5 7 3", "f 2 4 8 6"}) {
    const std::string s(f);
    const std::size_t at = inward.find(s);
    std::string rev = "f " + s.substr(8, 1) + " " + s.substr(6, 1) + " " + s.substr(4, 1) + " " + s.substr(2, 1);
    inward.replace(at, s.size(), rev);
  }
  d.file = write("inward.obj", inward);
  const scene::SceneMesh m = scene::load_scene_mesh(d, "meshes[0]");
  EXPECT_TRUE(m.closed());
  EXPECT_NEAR(m.watertight.signed_volume, 8.0, 1e-9);  // scaled by 2
  EXPECT_NEAR(flow::check_watertight(m.solid).signed_volume, 8.0, 1e-9);
  // The vertex at the box's low corner has a normal pointing out of the box.
  for (std::size_t v = 0; v < m.draw.positions.size(); ++v) {
    if (m.draw.positions[v] == glm::vec3(1.0f, 0.0f, 0.0f)) {
      EXPECT_LT(m.draw.normals[v].x + m.draw.normals[v].y + m.draw.normals[v].z, -1.0f);
    }
  }
}

TEST(MeshFile, SceneMeshEntriesAreChecked) {
  using test::scene_error_of;
  const std::string head = R"({"name":"m","meshes":)";
  const scene::SceneDesc s = scene::parse_scene(
      head + R"([{"name":"ring","file":"meshes/ring.stl","clip":true,"show":false,"scale":2,"translate":[1,2,3],
                 "color":[0.1,0.2,0.3]}]})",
      "scene", "/base");
  ASSERT_EQ(s.meshes.size(), 1u);
  EXPECT_EQ(s.meshes[0].file, fs::path("/base/meshes/ring.stl"));
  EXPECT_TRUE(s.meshes[0].clip);
  EXPECT_FALSE(s.meshes[0].show);
  EXPECT_EQ(s.meshes[0].scale, 2.0);
  EXPECT_EQ(s.meshes[0].translate, glm::dvec3(1, 2, 3));
  EXPECT_EQ(s.meshes[0].color, glm::dvec3(0.1, 0.2, 0.3));
  EXPECT_EQ(scene_error_of(head + R"([{"name":"a","file":"a.stl","size":1}]})"), "meshes[0].size: unknown key");
  EXPECT_EQ(scene_error_of(head + R"([{"name":"a","file":"a.stl"},{"name":"a","file":"b.stl"}]})"),
            "meshes[1].name: \"a\" is named twice");
  EXPECT_EQ(scene_error_of(head + R"([{"name":"a","file":"a.3ds"}]})"),
            "meshes[0].file: must be an .obj, .ply or .stl file");
  EXPECT_EQ(scene_error_of(head + R"([{"name":"a/b","file":"a.stl"}]})"),
            "meshes[0].name: must match [A-Za-z0-9_-]{1,64}");
  EXPECT_EQ(scene_error_of(head + R"([{"name":"a","file":"a.stl","scale":0}]})"), "meshes[0].scale: is 0, must be > 0");
  EXPECT_EQ(scene_error_of(head + R"([{"name":"a","file":"a.stl","color":[2,0,0]}]})"),
            "meshes[0].color: each component must be in [0, 1]");
  EXPECT_EQ(scene_error_of(head + R"([{"name":"a"}]})"), "meshes[0].file: missing");
  std::string five = "[";
  for (int i = 0; i < 5; ++i)
    five += std::string(i ? "," : "") + R"({"name":"m)" + std::to_string(i) + R"(","file":"a.stl","clip":true})";
  EXPECT_EQ(scene_error_of(head + five + "]}"), "meshes[4].clip: at most 4 meshes of a scene may clip");
  std::string nine = "[";
  for (int i = 0; i < 9; ++i)
    nine += std::string(i ? "," : "") + R"({"name":"m)" + std::to_string(i) + R"(","file":"a.stl"})";
  EXPECT_EQ(scene_error_of(head + nine + "]}"), "meshes: must be an array of at most 8 meshes");
  // Meshes are not baked: they leave the bake hash alone.
  EXPECT_EQ(scene::bake_hash(scene::parse_scene(R"({"name":"m"})")), scene::bake_hash(s));
}
