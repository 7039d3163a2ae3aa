// Mesh files a scene names (paper §5, §7, §8: context geometry such as a wheel casing,
// and clip solids): OBJ, PLY or STL read with Assimp in a contained child, checked, welded
// and placed in world units.
#pragma once

#include "vlic/flow/time_surface.h"
#include "vlic/scene/scene_desc.h"
#include "vlic/scene/surface.h"

#include <cstdint>
#include <filesystem>
#include <string>

namespace vlic::scene {

/// A mesh file larger than this is refused before any byte is read.
inline constexpr std::uintmax_t kMaxMeshFileBytes = std::uintmax_t{64} << 20;
/// A mesh of more triangles is refused: by the file's own count (binary STL, PLY) before
/// it is imported, and by the imported count (after polygons are split) before it is
/// copied out of the importer.
inline constexpr long kMaxMeshTriangles = 2'000'000;

/// Reads the triangles of an OBJ, PLY or STL file (chosen by the extension, any case):
/// every mesh of the file, polygons split into triangles, points and lines left out,
/// node transforms applied, in the file's units. Vertices at the same position are
/// welded into one (STL repeats them per triangle), and triangles that weld into a line
/// or a point are dropped (`degenerate`: how many). Throws SceneError naming the file:
/// not a regular file, over `max_bytes`, another extension, a header whose counts the
/// file cannot hold (truncated) or that exceed `max_triangles`, what Assimp refuses, no
/// triangles, more than `max_triangles`, a vertex that is not finite.
///
/// Contained: Assimp parses the file's bytes (read once) in the child process vlic-reader
/// under the memory limits of the VDB reader (docs/architecture.md) and a deadline of 10 s
/// and 1 s per 4 MB, and is given no file system (an OBJ's "mtllib" opens nothing). The child sends back plain arrays,
/// checked again here, so a crash or an overflow in the importer cannot reach this process.
[[nodiscard]] flow::TriMesh read_mesh_file(const std::filesystem::path& file,
                                           std::uintmax_t max_bytes = kMaxMeshFileBytes,
                                           long max_triangles = kMaxMeshTriangles, long* degenerate = nullptr);

/// A scene's mesh as served: placed in world units, its triangles for drawing and, for a
/// closed one, for clipping.
struct SceneMesh {
  std::string name;
  TriangleMesh draw;                  // world units, area-weighted vertex normals
  flow::TriMesh solid;                // world units, outward; empty unless a clip solid
  flow::WatertightReport watertight;  // of the welded mesh
  long degenerate = 0;                // triangles dropped by the weld
  bool clip = false;                  // MeshDesc::clip: closed (checked)
  bool show = true;                   // MeshDesc::show
  glm::dvec3 color{0.8, 0.75, 0.7};   // MeshDesc::color
  glm::dvec3 lo{0.0}, hi{0.0};        // bounding box, world units
  [[nodiscard]] bool closed() const { return watertight.watertight; }
  [[nodiscard]] long triangles() const { return static_cast<long>(draw.indices.size() / 3); }
};

/// Why `m` cannot clip ("3 boundary edges, 1 non-manifold edge"), empty when it can.
[[nodiscard]] std::string why_not_closed(const flow::WatertightReport& w);

/// Reads `desc.file` (read_mesh_file) and places it: p * scale + translate. A closed mesh
/// is turned outward (its triangles' order reversed where it encloses a negative volume).
/// Throws SceneError naming the scene's "meshes[i]" entry `where`: a file error, a mesh
/// that `clip` asks to be closed and is not (what is open), or one whose placed box
/// reaches beyond 1e30 world units (it is drawn in float).
[[nodiscard]] SceneMesh load_scene_mesh(const MeshDesc& desc, const std::string& where);

}  // namespace vlic::scene
