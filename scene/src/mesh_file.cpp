#include "vlic/scene/mesh_file.h"

#include "vlic/scene/internal/contained.h"

#include <assimp/postprocess.h>
#include <assimp/scene.h>
#include <assimp/IOSystem.hpp>
#include <assimp/Importer.hpp>

#include <glm/geometric.hpp>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstring>
#include <sstream>
#include <unordered_map>

namespace vlic::scene {

namespace {

// Assimp's view of the file system: nothing. The file's bytes come from memory
// (ReadFileFromMemory wraps this), and what a file names beside itself (an OBJ's mtllib)
// is not opened.
class NoFiles : public Assimp::IOSystem {
 public:
  bool Exists(const char*) const override { return false; }
  char getOsSeparator() const override { return '/'; }
  Assimp::IOStream* Open(const char*, const char*) override { return nullptr; }
  void Close(Assimp::IOStream*) override {}
};

std::string lower_extension(const std::filesystem::path& file) {
  std::string ext = file.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext.empty() ? ext : ext.substr(1);
}

// The counts a binary STL's or a PLY's header states, checked against the file's size
// and the triangle cap before any importer allocates by them.
void check_header(const std::string& bytes, const std::string& ext, const std::string& name, long max_triangles) {
  const auto size = static_cast<unsigned long long>(bytes.size());
  if (ext == "stl") {
    // ASCII STL starts with "solid" (a binary one may too: then its count decides); after
    // white space it is not a binary one's header either, and Assimp is left to refuse it.
    const std::size_t first = bytes.find_first_not_of(" \t\r\n");
    const bool ascii_start = first != std::string::npos && bytes.compare(first, 5, "solid") == 0;
    if (size < 84) {
      if (ascii_start) return;
      throw SceneError(name + ": truncated STL file (" + std::to_string(size) +
                       " bytes, a binary STL has at least 84)");
    }
    std::uint32_t n = 0;
    std::memcpy(&n, bytes.data() + 80, 4);
    const unsigned long long need = 84ull + 50ull * n;
    if (ascii_start && need != size) return;  // ASCII: counted after import
    if (n > static_cast<unsigned long long>(max_triangles)) {
      throw SceneError(name + ": its header counts " + std::to_string(n) + " triangles, more than the limit of " +
                       std::to_string(max_triangles));
    }
    if (need > size) {
      throw SceneError(name + ": truncated STL file: its header counts " + std::to_string(n) + " triangles (" +
                       std::to_string(need) + " bytes) and the file has " + std::to_string(size) + " bytes");
    }
    return;
  }
  if (ext != "ply") return;  // OBJ: what the importer holds grows with the file's bytes
  if (bytes.compare(0, 3, "ply") != 0) throw SceneError(name + ": not a PLY file (no \"ply\" at its start)");
  const std::size_t end = bytes.find("end_header");
  if (end == std::string::npos || end > 65536)
    throw SceneError(name + ": PLY header without end_header in its first 64 KiB");
  std::istringstream header(bytes.substr(0, end));
  std::string line;
  unsigned long long instances = 0;
  while (std::getline(header, line)) {
    std::istringstream words(line);
    std::string w, element;
    unsigned long long count = 0;
    if (!(words >> w) || w != "element") continue;
    if (!(words >> element >> count)) throw SceneError(name + ": PLY header: unreadable element line \"" + line + "\"");
    // Every instance takes at least one byte of the body (ASCII: a digit; binary: one
    // property of one byte at least).
    instances += count;
    if (count > size || instances > size) {
      throw SceneError(name + ": truncated PLY file: its header counts " + std::to_string(count) + " " + element +
                       " elements, more than its " + std::to_string(size) + " bytes can hold");
    }
    if (element == "face" && count > static_cast<unsigned long long>(max_triangles)) {
      throw SceneError(name + ": its header counts " + std::to_string(count) + " faces, more than the limit of " +
                       std::to_string(max_triangles) + " triangles");
    }
  }
}

}  // namespace

// The child's work (contained_reader_main): Assimp's import (points and lines are passed
// over below), flattened to "positions (3 floats each), then triangles (3 uint32 each)"
// after two uint64 counts.
std::string internal::mesh_flat(std::string_view bytes, const std::string& ext, const std::string& name,
                                long max_triangles) {
  Assimp::Importer importer;
  importer.SetIOHandler(new NoFiles);  // the importer owns it
  const aiScene* sc = importer.ReadFileFromMemory(
      bytes.data(), bytes.size(),
      aiProcess_Triangulate | aiProcess_PreTransformVertices | aiProcess_ValidateDataStructure, ext.c_str());
  if (!sc) throw SceneError(name + ": not a readable mesh file: " + importer.GetErrorString());
  unsigned long long nv = 0, nt = 0;
  for (unsigned m = 0; m < sc->mNumMeshes; ++m) {
    const aiMesh* mesh = sc->mMeshes[m];
    nv += mesh->mNumVertices;
    for (unsigned f = 0; f < mesh->mNumFaces; ++f) nt += mesh->mFaces[f].mNumIndices == 3 ? 1 : 0;
  }
  if (nt > static_cast<unsigned long long>(max_triangles)) {
    throw SceneError(name + ": " + std::to_string(nt) + " triangles, more than the limit of " +
                     std::to_string(max_triangles));
  }
  if (nv > 3ull * static_cast<unsigned long long>(max_triangles)) {
    throw SceneError(name + ": " + std::to_string(nv) + " vertices, more than three per triangle of the limit of " +
                     std::to_string(max_triangles));
  }
  std::string out(16 + 12 * nv + 12 * nt, '\0');
  char* p = out.data();
  std::memcpy(p, &nv, 8);
  std::memcpy(p + 8, &nt, 8);
  char* pos = p + 16;
  char* tri = pos + 12 * nv;
  std::uint32_t base = 0;
  for (unsigned m = 0; m < sc->mNumMeshes; ++m) {
    const aiMesh* mesh = sc->mMeshes[m];
    for (unsigned v = 0; v < mesh->mNumVertices; ++v) {
      const float xyz[3] = {mesh->mVertices[v].x, mesh->mVertices[v].y, mesh->mVertices[v].z};
      std::memcpy(pos, xyz, 12);
      pos += 12;
    }
    for (unsigned f = 0; f < mesh->mNumFaces; ++f) {
      const aiFace& face = mesh->mFaces[f];
      if (face.mNumIndices != 3) continue;
      const std::uint32_t idx[3] = {base + face.mIndices[0], base + face.mIndices[1], base + face.mIndices[2]};
      std::memcpy(tri, idx, 12);
      tri += 12;
    }
    base += mesh->mNumVertices;
  }
  return out;
}

flow::TriMesh read_mesh_file(const std::filesystem::path& file, std::uintmax_t max_bytes, long max_triangles,
                             long* degenerate) {
  const std::string name = file.string();
  const std::string ext = lower_extension(file);
  if (ext != "obj" && ext != "ply" && ext != "stl") {
    throw SceneError(name + ": not a mesh file vlic reads (.obj, .ply or .stl)");
  }
  const std::string bytes = internal::read_all(file, max_bytes);
  if (bytes.empty()) throw SceneError(name + ": empty file");
  check_header(bytes, ext, name, max_triangles);
  // The child's output: two counts, at most three vertices and one triangle of 12 bytes per
  // triangle of the limit.
  const std::uintmax_t max_output = 16 + 48 * static_cast<std::uintmax_t>(std::max(max_triangles, 0L));
  // Ten seconds and one per 4 MB (Assimp reads tens of MB a second): a file on which it
  // loops (a PLY whose body starts inside "end_header"'s line, found by fuzz_mesh) costs a
  // scene load that much, not the VDB reader's minute.
  const auto deadline = std::chrono::milliseconds(10000 + bytes.size() / 4000);
  const std::string flat = internal::run_contained(
      file, internal::SealedBytes::of_bytes(bytes, file), {"the mesh reader", "corrupt mesh file"},
      internal::ContainedWork::mesh_flat, {ext, std::to_string(max_triangles)}, max_output, deadline);
  // The child's arrays, trusted no more than the file.
  const auto bad = [&name](const std::string& what) {
    return SceneError(name + ": corrupt mesh reader output: " + what);
  };
  if (flat.size() < 16) throw bad("too short");
  unsigned long long nv = 0, nt = 0;
  std::memcpy(&nv, flat.data(), 8);
  std::memcpy(&nt, flat.data() + 8, 8);
  if (nt > static_cast<unsigned long long>(max_triangles) ||
      nv > 3ull * static_cast<unsigned long long>(max_triangles) || flat.size() != 16 + 12 * nv + 12 * nt) {
    throw bad("its counts do not match its size");
  }
  if (nt == 0) throw SceneError(name + ": no triangles in the file");
  // Welded by exact position: the first vertex at a position stands for all of them.
  std::vector<std::uint32_t> remap(nv);
  flow::TriMesh mesh;
  struct Hash {
    std::size_t operator()(const std::array<float, 3>& v) const {
      std::uint32_t b[3];
      std::memcpy(b, v.data(), 12);
      return (std::size_t{b[0]} * 73856093u) ^ (std::size_t{b[1]} * 19349663u) ^ (std::size_t{b[2]} * 83492791u);
    }
  };
  std::unordered_map<std::array<float, 3>, std::uint32_t, Hash> at;
  at.reserve(nv);
  for (unsigned long long v = 0; v < nv; ++v) {
    std::array<float, 3> p;
    std::memcpy(p.data(), flat.data() + 16 + 12 * v, 12);
    if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2])) {
      throw SceneError(name + ": vertex " + std::to_string(v) + " is not finite");
    }
    for (float& c : p) c = c == 0.0f ? 0.0f : c;  // -0 and +0 weld
    const auto [it, added] = at.try_emplace(p, static_cast<std::uint32_t>(mesh.positions.size()));
    if (added) mesh.positions.emplace_back(p[0], p[1], p[2]);
    remap[v] = it->second;
  }
  long dropped = 0;
  mesh.triangles.reserve(nt);
  const char* tri = flat.data() + 16 + 12 * nv;
  for (unsigned long long t = 0; t < nt; ++t) {
    std::uint32_t idx[3];
    std::memcpy(idx, tri + 12 * t, 12);
    if (idx[0] >= nv || idx[1] >= nv || idx[2] >= nv) throw bad("a triangle's index is out of range");
    const std::array<std::uint32_t, 3> w{remap[idx[0]], remap[idx[1]], remap[idx[2]]};
    if (w[0] == w[1] || w[1] == w[2] || w[2] == w[0]) {
      ++dropped;
      continue;
    }
    mesh.triangles.push_back(w);
  }
  if (mesh.triangles.empty()) throw SceneError(name + ": every triangle is degenerate (a line or a point)");
  if (degenerate) *degenerate = dropped;
  return mesh;
}

std::string why_not_closed(const flow::WatertightReport& w) {
  if (w.watertight) return {};
  std::string s;
  auto add = [&s](long n, const char* what) {
    if (n == 0) return;
    s += (s.empty() ? "" : ", ") + std::to_string(n) + " " + what + (n == 1 ? "" : "s");
  };
  add(w.boundary_edges, "boundary edge");
  add(w.non_manifold_edges, "non-manifold edge");
  add(w.misoriented_edges, "edge used twice in one direction");
  add(w.degenerate_triangles, "degenerate triangle");
  return s.empty() ? "no triangles" : s;
}

SceneMesh load_scene_mesh(const MeshDesc& desc, const std::string& where) {
  SceneMesh out;
  out.name = desc.name;
  out.clip = desc.clip;
  out.show = desc.show;
  out.color = desc.color;
  flow::TriMesh mesh;
  try {
    mesh = read_mesh_file(desc.file, kMaxMeshFileBytes, kMaxMeshTriangles, &out.degenerate);
  } catch (const SceneError& e) {
    throw SceneError(where + ": " + e.what());
  }
  for (auto& p : mesh.positions) p = p * desc.scale + desc.translate;
  out.lo = glm::dvec3(INFINITY);
  out.hi = glm::dvec3(-INFINITY);
  for (const auto& p : mesh.positions) {
    out.lo = glm::min(out.lo, p);
    out.hi = glm::max(out.hi, p);
  }
  // Drawn in float: every coordinate within float's range, with room for the products of
  // normals and depth ranges.
  for (int a = 0; a < 3; ++a) {
    if (!(std::abs(out.lo[a]) <= 1e30 && std::abs(out.hi[a]) <= 1e30)) {
      throw SceneError(where + ": " + desc.file.string() + ": beyond 1e30 world units once scaled and placed");
    }
  }
  out.watertight = flow::check_watertight(mesh);
  if (out.watertight.watertight && out.watertight.signed_volume < 0.0) {
    for (auto& t : mesh.triangles) std::swap(t[1], t[2]);
    out.watertight.signed_volume = -out.watertight.signed_volume;
  }
  if (desc.clip && !out.watertight.watertight) {
    throw SceneError(where + ": " + desc.file.string() + " is not closed (" + why_not_closed(out.watertight) +
                     "), and a clip solid must be");
  }
  // For drawing: float positions and area-weighted vertex normals.
  TriangleMesh& d = out.draw;
  d.positions.assign(mesh.positions.begin(), mesh.positions.end());
  d.indices.reserve(3 * mesh.triangles.size());
  for (const auto& t : mesh.triangles) d.indices.insert(d.indices.end(), {t[0], t[1], t[2]});
  set_vertex_normals(d);
  if (desc.clip) out.solid = std::move(mesh);  // only a clip solid needs its double copy
  return out;
}

}  // namespace vlic::scene
