#include "vlic/server/scene_registry.h"

#include "vlic/frame/aux_volume.h"
#include "vlic/renderer/transfer_function.h"
#include "vlic/scene/field_source.h"
#include "vlic/server/log_text.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <optional>
#include <stdexcept>

namespace vlic::server {

namespace fs = std::filesystem;

SceneRegistry::SceneRegistry(fs::path scenes_dir, fs::path cache, std::size_t keep_loaded)
    : scenes_dir_(std::move(scenes_dir)),
      cache_(std::move(cache)),
      keep_loaded_(std::max<std::size_t>(1, keep_loaded)) {
  for (const auto& p : scene::remove_orphaned_partials(cache_)) {
    spdlog::info("scenes: removed {}, the partial bundle of a process that is gone", p.string());
  }
  worker_ = std::thread([this] { work(); });
  lister_ = std::thread([this] { list_work(); });
}

SceneRegistry::~SceneRegistry() {
  stop();
}

void SceneRegistry::stop() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
    waiting_.clear();
    todo_.clear();
    list_todo_.clear();
  }
  cv_.notify_all();
  list_cv_.notify_all();
  if (worker_.joinable()) worker_.join();
  if (lister_.joinable()) lister_.join();
}

void SceneRegistry::list_async(std::function<void(std::vector<protocol::SceneEntry>)> done) {
  {
    std::lock_guard lock(mutex_);
    if (stop_) return;
    list_todo_.push_back([this, done = std::move(done)] { done(list()); });
  }
  list_cv_.notify_one();
}

void SceneRegistry::list_work() {
  for (;;) {
    std::function<void()> task;
    {
      std::unique_lock lock(mutex_);
      list_cv_.wait(lock, [&] { return stop_ || !list_todo_.empty(); });
      if (stop_) return;
      task = std::move(list_todo_.front());
      list_todo_.pop_front();
    }
    try {
      task();
    } catch (const std::exception& e) {  // a task answers its own errors; this is a bug's last stop
      spdlog::error("scenes: {}", e.what());
    }
  }
}

fs::path SceneRegistry::check_inside(const fs::path& file) const {
  // A client picks a scene by name; the name must reach only what the operator put in the
  // scenes directory. A link inside it to another scene file there is an alias and
  // allowed; a link to a file elsewhere (a writable directory's file, another user's) is
  // refused. The field files a scene names may be anywhere: the operator wrote the scene.
  std::error_code ec, dir_ec;
  const fs::path real = fs::canonical(file, ec);
  const fs::path dir = fs::canonical(scenes_dir_, dir_ec);
  if (ec || dir_ec)
    throw scene::SceneError(file.filename().string() + ": cannot resolve: " + (ec ? ec : dir_ec).message());
  if (real.parent_path() != dir) {
    spdlog::warn("scenes: {} is a link to {}, outside {}; refused", printable(file.string()), printable(real.string()),
                 printable(scenes_dir_.string()));
    throw scene::SceneError(file.filename().string() + " is a link to a file outside the scenes directory " +
                            "(a scene file there may only link to another file there)");
  }
  return real;
}

scene::SceneDesc SceneRegistry::find(const std::string& name) const {
  if (!scene::is_valid_scene_name(name)) {
    throw scene::SceneError("scene name \"" + name + "\" must match [A-Za-z0-9_-]{1,64}");
  }
  const fs::path file = scenes_dir_ / (name + ".json");
  std::error_code ec;
  if (!fs::is_regular_file(file, ec)) {
    // The names only (no scene file is read): the error must not cost a scan.
    std::vector<std::string> all;
    for (fs::directory_iterator it(scenes_dir_, ec), end; !ec && it != end; it.increment(ec)) {
      const fs::path& p = it->path();
      if (p.extension() == ".json" && scene::is_valid_scene_name(p.stem().string())) all.push_back(p.stem().string());
    }
    std::sort(all.begin(), all.end());
    std::string names;
    for (const auto& n : all) names += (names.empty() ? "" : ", ") + n;
    throw scene::SceneError("no scene \"" + name + "\" in " + scenes_dir_.string() +
                            (names.empty() ? " (it has none)" : " (it has " + names + ")"));
  }
  // The resolved file is read, not the name again: a link swapped meanwhile is not followed.
  scene::SceneDesc d = scene::load_scene_file(check_inside(file));
  // The file's name is the scene's name for clients, whatever its "name" field says.
  d.name = name;
  return d;
}

std::vector<std::shared_ptr<const frame::LoadedScene>> SceneRegistry::loaded_scenes() const {
  std::vector<std::shared_ptr<const frame::LoadedScene>> out;
  std::lock_guard lock(mutex_);
  for (const auto& [name, weak] : loaded_) {
    if (auto s = weak.lock()) out.push_back(std::move(s));
  }
  return out;
}

std::vector<protocol::SceneEntry> SceneRegistry::list() const {
  std::vector<protocol::SceneEntry> out;
  std::error_code ec;
  for (fs::directory_iterator it(scenes_dir_, ec), end; !ec && it != end; it.increment(ec)) {
    const fs::path& p = it->path();
    if (p.extension() != ".json" || !scene::is_valid_scene_name(p.stem().string())) continue;
    protocol::SceneEntry e;
    e.name = p.stem().string();
    // Whether it is baked needs the bake hash, which reads a VDB field's whole file: known
    // once per version of the scene file (its time and size), and set by every load.
    std::error_code sec;
    const auto when = fs::last_write_time(p, sec);
    const auto size = fs::file_size(p, sec);
    std::optional<ListEntry> known;
    {
      std::lock_guard lock(mutex_);
      const auto c = listed_.find(e.name);
      if (c != listed_.end() && c->second.when == when && c->second.size == size) known = c->second;
    }
    if (!known) {
      ListEntry le{when, size, false, true};
      try {
        scene::SceneDesc d = scene::load_scene_file(check_inside(p));
        d.name = e.name;
        le.baked = fs::exists(scene::bundle_dir(cache_, d) / "manifest.json");
      } catch (const std::exception& ex) {
        spdlog::warn("scenes: {} left out of the list: {}", p.string(), ex.what());
        le.parses = false;
      }
      std::lock_guard lock(mutex_);
      known = listed_[e.name] = le;
    }
    if (!known->parses) continue;
    e.baked = known->baked;
    {
      std::lock_guard lock(mutex_);
      const auto l = loaded_.find(e.name);
      e.loaded = l != loaded_.end() && !l->second.expired();
    }
    out.push_back(std::move(e));
  }
  std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a.name < b.name; });
  return out;
}

std::shared_ptr<const frame::LoadedScene> SceneRegistry::cached(const std::string& name) {
  std::lock_guard lock(mutex_);
  const auto it = loaded_.find(name);
  std::shared_ptr<const frame::LoadedScene> s = it == loaded_.end() ? nullptr : it->second.lock();
  if (s && s->extras.failed()) {
    // Its extras could not be built (they did not match its note, which is gone now): a
    // load prepares the scene again rather than hand out the one that keeps refusing.
    loaded_.erase(it);
    recent_.erase(std::remove(recent_.begin(), recent_.end(), s), recent_.end());
    return nullptr;
  }
  return s;
}

void SceneRegistry::remember(const std::shared_ptr<const frame::LoadedScene>& s) {
  std::lock_guard lock(mutex_);
  loaded_[s->name] = s;
  if (auto l = listed_.find(s->name); l != listed_.end()) l->second.baked = true;
  recent_.erase(std::remove(recent_.begin(), recent_.end(), s), recent_.end());
  recent_.push_front(s);
  while (recent_.size() > keep_loaded_) recent_.pop_back();
  for (auto it = loaded_.begin(); it != loaded_.end();) it = it->second.expired() ? loaded_.erase(it) : std::next(it);
}

std::shared_ptr<const frame::LoadedScene> SceneRegistry::load_now(const std::string& name,
                                                                  const scene::BakeProgress& progress) {
  if (auto s = cached(name)) return s;
  auto s = frame::prepare_scene(find(name), cache_, progress);
  remember(s);
  return s;
}

void SceneRegistry::load(const std::string& name, ProgressFn progress, DoneFn done) {
  if (auto s = cached(name)) {
    remember(s);
    done(s, "", "");
    return;
  }
  {
    std::lock_guard lock(mutex_);
    if (!stop_) {
      list_todo_.push_back([this, name, progress = std::move(progress), done = std::move(done)]() mutable {
        queue_load(name, std::move(progress), std::move(done));
      });
      list_cv_.notify_one();
      return;
    }
  }
  done(nullptr, protocol::code::kBusy, "load_scene: the server is shutting down");
}

void SceneRegistry::queue_load(const std::string& name, ProgressFn progress, DoneFn done) {
  std::error_code ec;
  if (!scene::is_valid_scene_name(name) || !fs::is_regular_file(scenes_dir_ / (name + ".json"), ec)) {
    try {
      (void)find(name);  // throws the message that names the scenes there are
    } catch (const std::exception& e) {
      done(nullptr, protocol::code::kUnknownScene, std::string("load_scene.name: ") + e.what());
    }
    return;
  }
  try {
    (void)check_inside(scenes_dir_ / (name + ".json"));
  } catch (const std::exception& e) {
    done(nullptr, protocol::code::kUnknownScene, std::string("load_scene.name: ") + e.what());
    return;
  }
  scene::SceneDesc desc;
  try {
    desc = find(name);
  } catch (const std::exception& e) {  // a scene file that does not parse
    done(nullptr, protocol::code::kBakeFailed, "load_scene: scene \"" + name + "\": " + e.what());
    return;
  }
  {
    std::unique_lock lock(mutex_);
    // Loaded since the check above (the worker remembers a scene before it lets its
    // waiters go): answer with it rather than load it twice.
    if (const auto l = loaded_.find(name); l != loaded_.end()) {
      if (auto sc = l->second.lock()) {
        lock.unlock();
        done(sc, "", "");
        return;
      }
    }
    auto& w = waiting_[name];
    w.push_back({std::move(progress), std::move(done)});
    if (w.size() > 1) return;  // already queued: this one rides along
    todo_.emplace_back(name, std::move(desc));
  }
  cv_.notify_one();
}

void SceneRegistry::work() {
  for (;;) {
    std::pair<std::string, scene::SceneDesc> job;
    {
      std::unique_lock lock(mutex_);
      cv_.wait(lock, [&] { return stop_ || !todo_.empty(); });
      if (stop_) return;
      job = std::move(todo_.front());
      todo_.pop_front();
    }
    const std::string& name = job.first;
    // Tells every waiter, at most every 1% of a stage (and at each stage's start and end).
    std::string last_stage;
    double last_fraction = -1.0;
    auto progress = [&](std::string_view stage, double f) {
      {
        std::lock_guard lock(mutex_);
        if (stop_) throw std::runtime_error("cancelled: the server is shutting down");
      }
      if (!std::isfinite(f)) return;
      f = std::clamp(f, 0.0, 1.0);
      if (stage == last_stage && f < 1.0 && f - last_fraction < 0.01) return;
      last_stage = stage;
      last_fraction = f;
      std::vector<ProgressFn> to;
      {
        std::lock_guard lock(mutex_);
        for (const auto& w : waiting_[name]) to.push_back(w.progress);
      }
      for (const auto& p : to) {
        if (p) p(last_stage, f);
      }
    };
    std::shared_ptr<const frame::LoadedScene> scene;
    std::string code, message;
    try {
      scene = frame::prepare_scene(job.second, cache_, progress);
      remember(scene);
    } catch (const std::exception& e) {
      code = protocol::code::kBakeFailed;
      message = "load_scene: scene \"" + name + "\": " + e.what();
      spdlog::error("{}", message);
    }
    std::vector<Waiter> done;
    {
      std::lock_guard lock(mutex_);
      done = std::move(waiting_[name]);
      waiting_.erase(name);
    }
    // The last waiter gets the worker's own reference: once it returns, the worker holds
    // none, so that a scene its clients have dropped expires at once (not when the worker
    // next wakes).
    for (std::size_t i = 0; i < done.size(); ++i) {
      if (i + 1 < done.size())
        done[i].done(scene, code, message);
      else
        done[i].done(std::move(scene), code, message);
    }
  }
}

}  // namespace vlic::server
