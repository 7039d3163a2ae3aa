// Scenes by name: the scenes directory (`--scenes DIR`, files NAME.json; a client names a
// scene, never a path), the scenes loaded in memory and shared by every session that views
// them, and loading on a worker thread with progress (baking when the cache has no bundle).
#pragma once

#include "vlic/flow/volume.h"
#include "vlic/protocol/messages.h"
#include "vlic/renderer/transfer_function.h"
#include "vlic/renderer/view_state.h"
#include "vlic/scene/bundle.h"
#include "vlic/scene/scene_desc.h"
#include "vlic/scene/surface.h"
#include "vlic/server/view_translate.h"

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

namespace vlic::server {

/// Everything the server holds for one scene; immutable once made and shared by every
/// session viewing it (the render thread keeps its GPU copy while one holds it).
struct LoadedScene {
  std::string name;
  std::shared_ptr<const scene::Bundle> bundle;
  std::shared_ptr<const flow::VectorVolume> field;        // for arrow plots
  std::shared_ptr<const flow::ByteVolume> aux;            // the second volume of voi and fusion
  std::shared_ptr<const scene::TriangleMesh> surface;     // may be empty
  protocol::SceneInfo info;                               // answered to scene_info
  renderer::Camera initial_camera;                        // every session starts here
  renderer::Lut initial_lut = renderer::ViewState{}.lut;  // and with this table (the scene's view.preset)
  std::string aux_name;                                   // "speed", or the scene's scalar grid
  AuxScale aux_scale;                                     // how the aux volume's bytes map to its values
  std::vector<std::uint64_t> aux_histogram;               // 256 bins, for fusion presets
  TimeInfo time;                                          // time surfaces (volumes 0: none)
  [[nodiscard]] bool has_surface() const { return surface && !surface->indices.empty(); }
};

/// The camera every session of a scene starts with: the scene file's view, framing the
/// box `box` (world units) where the view names no eye (renderer::frame_box), aimed at
/// the box's centre where it names no target.
[[nodiscard]] renderer::Camera initial_camera(const scene::ViewDesc& view,
                                              const std::pair<glm::dvec3, glm::dvec3>& box);

/// The preset a scene's `view.preset` names (none when empty). Throws scene::SceneError
/// for an unknown name, so that it is refused before anything is baked.
[[nodiscard]] std::optional<renderer::TfPreset> view_preset(const scene::SceneDesc& desc);

/// Loads the bundle of `desc` from `cache` (baking it when there is none; `baked` tells
/// which) and derives what serving needs: the field, the aux volume, the surface, the
/// scene_info. Logs what it found. Throws scene::SceneError and the bake's errors.
[[nodiscard]] std::shared_ptr<const LoadedScene> prepare_scene(const scene::SceneDesc& desc,
                                                               const std::filesystem::path& cache,
                                                               const scene::BakeProgress& progress = {},
                                                               bool* baked = nullptr);

class SceneRegistry {
 public:
  /// Progress of a load: the bake's stage and the fraction done, at most about a hundred
  /// calls per stage. Called on the registry's worker thread.
  using ProgressFn = std::function<void(const std::string& stage, double fraction)>;
  /// The end of a load: the scene, or a null one with an error code (protocol::code::*) and
  /// message. Called on the worker or the lister thread, or on the calling thread when the
  /// scene was already in memory or the registry has stopped.
  using DoneFn =
      std::function<void(std::shared_ptr<const LoadedScene>, const std::string& code, const std::string& message)>;

  /// `keep_loaded`: scenes kept in memory when no session views them (most recent first).
  SceneRegistry(std::filesystem::path scenes_dir, std::filesystem::path cache, std::size_t keep_loaded = 4);
  ~SceneRegistry();  // stop()
  SceneRegistry(const SceneRegistry&) = delete;
  SceneRegistry& operator=(const SceneRegistry&) = delete;

  /// The scene files of the directory with a valid name, sorted; whether each is baked
  /// (its bundle is in the cache: looked up once per version, time and size, of the scene
  /// file, and set by a load, so a bundle removed or a field file changed since is not
  /// seen) and loaded. Files that do not parse are left out (and logged).
  [[nodiscard]] std::vector<protocol::SceneEntry> list() const;

  /// list() on the registry's lister thread, `done` called there: the network thread reads
  /// no file (a scene's bake hash reads its VDB field file, gigabytes maybe).
  void list_async(std::function<void(std::vector<protocol::SceneEntry>)> done);

  /// Loads on the calling thread (the server's start).
  [[nodiscard]] std::shared_ptr<const LoadedScene> load_now(const std::string& name,
                                                            const scene::BakeProgress& progress = {});

  /// Loads: the scene file is read and checked on the lister thread, the bake runs on the
  /// worker thread; the calling thread reads nothing. Two loads of one scene bake it once;
  /// both get its progress and result.
  void load(const std::string& name, ProgressFn progress, DoneFn done);

  /// Cancels the bake in flight (at its next progress step) and joins the worker and the
  /// lister; no callback of a load already asked for is called after it returns (a load
  /// asked for later is answered on the calling thread at once). Call it before destroying
  /// what the callbacks post to. Idempotent.
  void stop();

 private:
  struct Waiter {
    ProgressFn progress;
    DoneFn done;
  };
  [[nodiscard]] scene::SceneDesc find(const std::string& name) const;
  // The file `file` (a scene file in the scenes directory) is, links resolved; throws
  // unless that lies directly in the directory.
  [[nodiscard]] std::filesystem::path check_inside(const std::filesystem::path& file) const;
  void queue_load(const std::string& name, ProgressFn progress, DoneFn done);  // on the lister thread
  void list_work();
  [[nodiscard]] std::shared_ptr<const LoadedScene> cached(const std::string& name);
  void remember(const std::shared_ptr<const LoadedScene>& s);
  void work();

  std::filesystem::path scenes_dir_;
  std::filesystem::path cache_;
  std::size_t keep_loaded_;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::map<std::string, std::weak_ptr<const LoadedScene>> loaded_;
  struct ListEntry {
    std::filesystem::file_time_type when{};
    std::uintmax_t size = 0;
    bool baked = false;
    bool parses = true;
  };
  mutable std::map<std::string, ListEntry> listed_;            // list()'s findings per scene file version
  std::deque<std::shared_ptr<const LoadedScene>> recent_;      // kept alive, most recent first
  std::map<std::string, std::vector<Waiter>> waiting_;         // loads asked for, by scene
  std::deque<std::pair<std::string, scene::SceneDesc>> todo_;  // the worker's queue
  bool stop_ = false;
  std::deque<std::function<void()>> list_todo_;  // the lister's queue: lists, scene-file reads
  std::condition_variable list_cv_;
  std::thread worker_;
  std::thread lister_;
};

}  // namespace vlic::server
