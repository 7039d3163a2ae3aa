// The render thread's GPU residency: each scene's volume, its last arrow plot and surface
// mesh, and its closed time volumes for stencil clipping, uploaded on first use and
// released once nobody holds the scene. Private to frame/; used only on the render thread,
// with the renderer's context current.
#pragma once

#include "vlic/frame/loaded_scene.h"
#include "vlic/frame/view_translate.h"
#include "vlic/renderer/arrow_plot.h"
#include "vlic/renderer/renderer.h"

#include <glm/vec3.hpp>

#include <cstdint>
#include <map>
#include <memory>
#include <optional>

namespace vlic::frame {

class GpuScenes {
 public:
  /// How many closed time volumes a scene keeps on the GPU; the least recently used goes.
  static constexpr std::size_t kMaxClipMeshes = 64;

  /// One scene on the GPU.
  struct Scene {
    std::weak_ptr<const LoadedScene> owner;  // tells a live scene from a new one at the same address
    renderer::GpuVolume volume{};
    // The last arrow plot, at full length: rebuilt only when its plane changes, not its
    // phase (at_full_length).
    std::optional<renderer::ArrowPlane> arrow_plane;
    renderer::GpuMesh arrow_mesh;
    int arrows = 0;
    // The scene's surface, uploaded again when its colour changes.
    std::optional<glm::vec3> surface_color;
    renderer::GpuMesh surface_mesh;
    struct ClipMesh {
      renderer::GpuMesh mesh;
      std::uint64_t used = 0;  // `clip_clock` at its last use
    };
    std::map<ClipVolumeKey, ClipMesh> clip_meshes;
    std::uint64_t clip_clock = 0;
    // Time geometry by what it shows and its colour (its opacity set per frame; an
    // animation steps through a few), least recently used going first beyond
    // kMaxClipMeshes meshes or kMaxTimeGeometryTriangles triangles in all; used ticks
    // share clip_clock.
    std::map<TimeGeometryKey, ClipMesh> time_meshes;
    // The scene's mesh files by index: drawn (uploaded again when the colour changes; the
    // opacity is set per frame), and, for a clip solid, its stencil mesh.
    struct SceneMeshGpu {
      std::optional<std::array<float, 3>> color;
      renderer::GpuMesh mesh;
      renderer::GpuMesh clip;
    };
    std::vector<SceneMeshGpu> meshes;
  };

  explicit GpuScenes(renderer::VolumeRenderer& r) : r_(r) {}

  /// `scene` on the GPU: its volume uploaded when it is not yet (its scalars wait for a
  /// view that reads them: view_scalars). Scenes that nobody holds any more are released
  /// first, so that they leave before another comes.
  Scene& acquire(const std::shared_ptr<const LoadedScene>& scene);

  /// Uploads the scalars `view`'s volume of interest and fusion read into their aux slots,
  /// those not on the GPU yet: a scene pays for a scalar only once a view uses it.
  void view_scalars(Scene& g, const LoadedScene& s, const renderer::ViewState& view);

  /// The arrow plot of `plane` (built and uploaded when the plane changed). Throws
  /// ViewError when the scene has no field loaded.
  const renderer::GpuMesh& arrows(Scene& g, const LoadedScene& s, const renderer::ArrowPlane& plane);

  /// The surface in `color` (uploaded again when the colour changed). Throws ViewError
  /// when the scene has none.
  const renderer::GpuMesh& surface(Scene& g, const LoadedScene& s, const glm::vec3& color);

  /// Scene mesh `draw.mesh` in its colour and opacity (uploaded when the colour changed).
  /// Throws ViewError when the scene has no such mesh.
  const renderer::GpuMesh& scene_mesh(Scene& g, const LoadedScene& s, const MeshDraw& draw);

  /// The stencil mesh of clip solid `index` (a scene mesh), uploaded at its first use.
  /// Throws ViewError when the mesh is not a clip solid.
  const renderer::GpuMesh& scene_clip_mesh(Scene& g, const LoadedScene& s, int index);

  /// Uploads the solid `view`'s texture clipping by a clip solid reads, when it is not on
  /// the GPU yet (a scene pays for a solid only once a view clips by it).
  void view_solids(Scene& g, const LoadedScene& s, const renderer::ViewState& view);

  /// The closed time volume `key`: `mesh` uploaded when it is not on the GPU yet, or, when
  /// `mesh` is null, built here first. Throws ViewError when the scene has no time surfaces.
  const renderer::GpuMesh& clip_volume(Scene& g, const LoadedScene& s, const ClipVolumeKey& key,
                                       const std::shared_ptr<const flow::TriMesh>& mesh);

  /// The time geometry `key` (time_geometry_mesh, uploaded when it is not on the GPU yet;
  /// `volume`: the closed time volume's mesh, built here when null), at key.opacity.
  /// Throws ViewError when the scene has no time surfaces.
  const renderer::GpuMesh& time_geometry(Scene& g, const LoadedScene& s, const TimeGeometryKey& key,
                                         const std::shared_ptr<const flow::TriMesh>& volume);

  /// The GPU bytes of scene `g` by part: its volume's textures (renderer::gpu_bytes) and
  /// "meshes" (every mesh it holds: 36 bytes a vertex, 4 an index).
  [[nodiscard]] static std::vector<protocol::MemoryPart> gpu_memory(const Scene& g);

  /// gpu_memory of every scene held whose LoadedScene is still alive, by scene name (two
  /// copies of one name, an old and a reloaded one, are summed), in name order. (A scene
  /// let go is left out: its GPU objects go at the next acquire.)
  [[nodiscard]] std::vector<protocol::SceneMemory> memory() const;

  /// Releases every GPU object (with the context still current).
  void clear() { scenes_.clear(); }

  /// Arrow plots built and uploaded so far.
  [[nodiscard]] std::uint64_t arrow_builds() const { return arrow_builds_; }
  /// Time geometry meshes built and uploaded so far.
  [[nodiscard]] std::uint64_t time_geometry_uploads() const { return time_uploads_; }
  /// Scalars uploaded into aux slots so far.
  [[nodiscard]] std::uint64_t aux_uploads() const { return aux_uploads_; }

 private:
  renderer::VolumeRenderer& r_;
  std::uint64_t arrow_builds_ = 0;
  std::uint64_t time_uploads_ = 0;
  std::uint64_t aux_uploads_ = 0;
  std::map<const LoadedScene*, Scene> scenes_;
};

/// The closed time volume `key` of `bundle` (scene::clip_volume: joined, checked,
/// simplified). Throws ViewError when the bundle has no time surfaces.
[[nodiscard]] std::shared_ptr<const flow::TriMesh> build_clip_mesh(const scene::Bundle& bundle,
                                                                   const ClipVolumeKey& key);

}  // namespace vlic::frame
