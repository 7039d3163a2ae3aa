// A scene made ready to serve: its bundle (loaded from the cache or baked), the field,
// aux volume and surface derived from it, and what a session starts with.
#pragma once

#include "vlic/flow/volume.h"
#include "vlic/frame/view_translate.h"
#include "vlic/protocol/messages.h"
#include "vlic/renderer/transfer_function.h"
#include "vlic/renderer/view_state.h"
#include "vlic/scene/bundle.h"
#include "vlic/scene/mesh_file.h"
#include "vlic/scene/scene_desc.h"
#include "vlic/scene/surface.h"

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace vlic::frame {

/// What a scene derives from its vector field for the sessions that ask for it: the field
/// (arrow plots), the 8-bit volume of each scalar (voi, fusion) and the surface.
struct SceneExtras {
  std::shared_ptr<const flow::VectorVolume> field;
  std::vector<std::shared_ptr<const flow::ByteVolume>> scalars;  // by slot (LoadedScene::scalars)
  std::shared_ptr<const scene::TriangleMesh> surface;            // may be empty
};

/// A scene's extras, built when first asked for (a cached bundle's load reads no field)
/// and kept after that. Thread-safe; copies share one state.
class LazyExtras {
 public:
  using Build = std::function<SceneExtras()>;
  LazyExtras() = default;
  /// Built by `build` on the first get().
  void set_build(Build build);
  /// Built already.
  void set(SceneExtras extras);
  /// Whether there are extras, built or to build (none: a scene prepared without them).
  [[nodiscard]] bool available() const;
  /// Whether they are built (never waits for a build in progress).
  [[nodiscard]] bool ready() const;
  /// Whether their build failed (never waits either): the scene must be prepared again.
  [[nodiscard]] bool failed() const;
  /// The extras, built now when they are not yet (other callers wait for that build).
  /// Throws std::logic_error when there are none, and what the build throws; a build that
  /// failed is not tried again (each later call throws its message).
  [[nodiscard]] const SceneExtras& get() const;

 private:
  struct State;
  std::shared_ptr<State> state_;
};

/// Everything the server holds for one scene, shared by every session viewing it (the
/// render thread keeps its GPU copy while one holds it). Immutable once made but for
/// `extras`, built once when a session first needs them.
struct LoadedScene {
  std::string name;
  std::shared_ptr<const scene::Bundle> bundle;
  LazyExtras extras;                // the field, the scalars' volumes and the surface
  long surface_triangles = 0;       // of extras' surface (0: none), known before it is built
  protocol::SceneInfo info;         // answered to scene_info (its host_memory as of the load: host_memory() is now's)
  renderer::Camera initial_camera;  // every session starts here
  renderer::Lut initial_lut = renderer::ViewState{}.lut;  // and with this table (the scene's view.preset)
  // The scalars of voi and fusion: the scene's scalar grids in their order, then the
  // speed; each one's index is its aux slot on the GPU. Empty without the field.
  std::vector<SceneScalar> scalars;
  TimeInfo time;  // time surfaces (volumes 0: none)
  // The scene's mesh files in its order (info.meshes names them), and the solid of each
  // clip mesh on the LIC's grid (flow::solid_volume), by solid slot: the k-th clip mesh
  // has slot k (solid_slot).
  std::vector<std::shared_ptr<const scene::SceneMesh>> meshes;
  std::vector<std::shared_ptr<const flow::ByteVolume>> solids;
  [[nodiscard]] bool has_surface() const { return surface_triangles > 0; }
};

/// The host memory `s` holds now, by part, in bytes (the volumes' and meshes' arrays;
/// parts it does not hold are left out): the bundle's float LIC (prepare_scene drops it),
/// 8-bit LIC, mask and time data, the vector field, the scalars, the surface (these three once built), the meshes
/// and the clip solids.
[[nodiscard]] std::vector<protocol::MemoryPart> host_memory(const LoadedScene& s);

/// The camera every session of a scene starts with: the scene file's view, framing the
/// box `box` (world units) where the view names no eye (renderer::frame_box), aimed at
/// the box's centre where it names no target.
[[nodiscard]] renderer::Camera initial_camera(const scene::ViewDesc& view,
                                              const std::pair<glm::dvec3, glm::dvec3>& box);

/// The preset a scene's `view.preset` names (none when empty). Throws scene::SceneError
/// for an unknown name, so that it is refused before anything is baked.
[[nodiscard]] std::optional<renderer::TfPreset> view_preset(const scene::SceneDesc& desc);

/// What prepare_scene derives beside the bundle.
struct PrepareOptions {
  // The vector field and what comes from it: the scalars (voi, fusion), arrow plots and
  // the surface. Without it there are no extras and the scene_info does not name them; a
  // one-frame render that needs none of them loads no field (a VDB file's resample).
  bool field = true;
  // Build the extras now even where the bundle's extras note would let them wait.
  bool eager_extras = false;
};

/// The file beside a bundle's own that notes what its extras give the scene_info (the
/// scalars' names, ranges and histograms, the surface's triangles), so that a later load
/// of the cached bundle builds them only when a session asks.
[[nodiscard]] std::filesystem::path extras_note_path(const std::filesystem::path& cache, const scene::SceneDesc& desc);

/// Loads the bundle of `desc` from `cache` (baking it when there is none; `baked` tells
/// which) and derives what serving needs: the scene_info and the extras (LazyExtras).
/// A bake's extras are built at once (its field is in hand), as are those of a cached
/// bundle without an extras note; with a note that matches the scene they wait for their
/// first use. Logs what it found. Throws scene::SceneError and the bake's errors.
[[nodiscard]] std::shared_ptr<const LoadedScene> prepare_scene(const scene::SceneDesc& desc,
                                                               const std::filesystem::path& cache,
                                                               const scene::BakeProgress& progress = {},
                                                               bool* baked = nullptr, const PrepareOptions& opt = {});

}  // namespace vlic::frame
