// Scenes by name: the scenes directory (`--scenes DIR`, files NAME.json; a client names a
// scene, never a path), the scenes loaded in memory and shared by every session that views
// them, and loading on a worker thread with progress (baking when the cache has no bundle).
#pragma once

#include "vlic/frame/loaded_scene.h"
#include "vlic/protocol/messages.h"
#include "vlic/scene/bundle.h"
#include "vlic/scene/scene_desc.h"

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

class SceneRegistry {
 public:
  /// Progress of a load: the bake's stage and the fraction done, at most about a hundred
  /// calls per stage. Called on the registry's worker thread.
  using ProgressFn = std::function<void(const std::string& stage, double fraction)>;
  /// The end of a load: the scene, or a null one with an error code (protocol::code::*) and
  /// message. Called on the worker or the lister thread, or on the calling thread when the
  /// scene was already in memory or the registry has stopped.
  using DoneFn = std::function<void(std::shared_ptr<const frame::LoadedScene>, const std::string& code,
                                    const std::string& message)>;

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

  /// The scenes in memory now (those a session, a job or the keep list holds), by name.
  [[nodiscard]] std::vector<std::shared_ptr<const frame::LoadedScene>> loaded_scenes() const;

  /// list() on the registry's lister thread, `done` called there: the network thread reads
  /// no file (a scene's bake hash reads its VDB field file, gigabytes maybe).
  void list_async(std::function<void(std::vector<protocol::SceneEntry>)> done);

  /// Loads on the calling thread (the server's start).
  [[nodiscard]] std::shared_ptr<const frame::LoadedScene> load_now(const std::string& name,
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
  [[nodiscard]] std::shared_ptr<const frame::LoadedScene> cached(const std::string& name);
  void remember(const std::shared_ptr<const frame::LoadedScene>& s);
  void work();

  std::filesystem::path scenes_dir_;
  std::filesystem::path cache_;
  std::size_t keep_loaded_;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::map<std::string, std::weak_ptr<const frame::LoadedScene>> loaded_;
  struct ListEntry {
    std::filesystem::file_time_type when{};
    std::uintmax_t size = 0;
    bool baked = false;
    bool parses = true;
  };
  mutable std::map<std::string, ListEntry> listed_;               // list()'s findings per scene file version
  std::deque<std::shared_ptr<const frame::LoadedScene>> recent_;  // kept alive, most recent first
  std::map<std::string, std::vector<Waiter>> waiting_;            // loads asked for, by scene
  std::deque<std::pair<std::string, scene::SceneDesc>> todo_;     // the worker's queue
  bool stop_ = false;
  std::deque<std::function<void()>> list_todo_;  // the lister's queue: lists, scene-file reads
  std::condition_variable list_cv_;
  std::thread worker_;
  std::thread lister_;
};

}  // namespace vlic::server
