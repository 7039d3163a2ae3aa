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
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace vlic::frame {

/// Everything the server holds for one scene; immutable once made and shared by every
/// session viewing it (the render thread keeps its GPU copy while one holds it).
struct LoadedScene {
  std::string name;
  std::shared_ptr<const scene::Bundle> bundle;
  std::shared_ptr<const flow::VectorVolume> field;        // for arrow plots
  std::shared_ptr<const scene::TriangleMesh> surface;     // may be empty
  protocol::SceneInfo info;                               // answered to scene_info
  renderer::Camera initial_camera;                        // every session starts here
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
  [[nodiscard]] bool has_surface() const { return surface && !surface->indices.empty(); }
};

/// The host memory `s` holds, by part, in bytes (the volumes' and meshes' arrays; parts it
/// does not hold are left out): the bundle's float LIC, 8-bit LIC, mask and time data,
/// the vector field, the scalars, the surface, the meshes and the clip solids.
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
  // The vector field and what comes from it: the aux volume (voi, fusion), arrow plots and
  // the surface. Without it those stay null and the scene_info does not name them; a
  // one-frame render that needs none of them loads no field (a VDB file's resample).
  bool field = true;
};

/// Loads the bundle of `desc` from `cache` (baking it when there is none; `baked` tells
/// which) and derives what serving needs: the field, the aux volume, the surface, the
/// scene_info. Logs what it found. Throws scene::SceneError and the bake's errors.
[[nodiscard]] std::shared_ptr<const LoadedScene> prepare_scene(const scene::SceneDesc& desc,
                                                               const std::filesystem::path& cache,
                                                               const scene::BakeProgress& progress = {},
                                                               bool* baked = nullptr, const PrepareOptions& opt = {});

}  // namespace vlic::frame
